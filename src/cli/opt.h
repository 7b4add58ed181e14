/* opt.h - the option table: one row per option (name, type, default, range, help,
 * field offset) drives command-line parsing, config files, validation, --help and
 * the printed effective configuration (as redis config.c does). */
#ifndef CLNERF_OPT_H
#define CLNERF_OPT_H

#include <stddef.h>
#include <stdio.h>

#define OPT_STRLEN 512
#define OPT_LISTMAX 16

/* OPT_AUTO: a boolean that may also be auto (an int field: -1 auto, 0 False, 1 True),
 * resolved by whoever knows what auto means (e.g. from the scene) */
typedef enum { OPT_STR, OPT_INT, OPT_FLOAT, OPT_BOOL, OPT_INTLIST, OPT_AUTO } OptType;

typedef struct { int n; int v[OPT_LISTMAX]; } IntList;

typedef struct OptDef {
    const char *name;
    OptType type;
    const char *def;  /* default, as text ("" for an empty string or list) */
    size_t off;       /* offset of the field in its struct */
    double min, max;  /* inclusive range for numbers (and list items); min > max: unchecked */
    const char *help;
    const char *alt;  /* other defaults that depend on another option's value, as text
                       * ("ngp: 1e-2"; pairs separated by "; "), NULL if none: --help
                       * prints them after the default, and whoever knows that value
                       * applies them to the keys not given (the training config: per
                       * model, nerf_config_model_defaults) */
} OptDef;

/* The most rows of a table whose 'given' flags are tracked. */
#define OPT_MAXROWS 128

/* A set of tables parsed together, each filling its own struct. */
typedef struct OptGroup {
    const char *title;
    const OptDef *defs; /* terminated by a row with name == NULL */
    void *base;
    /* one flag per row of defs (OPT_MAXROWS at most), or NULL (not tracked: opt_was_set
     * is then 0): 1 when the option was given (set by opt_set: the command line, a
     * config file), 0 when it holds its default. opt_defaults clears them. Kept beside
     * the struct it describes (e.g. in it: NerfConfig.given), so copies keep it. */
    unsigned char *given;
} OptGroup;

#define OPT_S(st, field, name, def, help) {name, OPT_STR, def, offsetof(st, field), 1, 0, help, NULL}
#define OPT_I(st, field, name, def, lo, hi, help) {name, OPT_INT, def, offsetof(st, field), lo, hi, help, NULL}
#define OPT_F(st, field, name, def, lo, hi, help) {name, OPT_FLOAT, def, offsetof(st, field), lo, hi, help, NULL}
#define OPT_B(st, field, name, def, help) {name, OPT_BOOL, def, offsetof(st, field), 1, 0, help, NULL}
#define OPT_A(st, field, name, def, help) {name, OPT_AUTO, def, offsetof(st, field), 1, 0, help, NULL}
#define OPT_L(st, field, name, def, lo, hi, help) {name, OPT_INTLIST, def, offsetof(st, field), lo, hi, help, NULL}
/* with other defaults (OptDef.alt) */
#define OPT_IA(st, field, name, def, alt, lo, hi, help) {name, OPT_INT, def, offsetof(st, field), lo, hi, help, alt}
#define OPT_FA(st, field, name, def, alt, lo, hi, help) {name, OPT_FLOAT, def, offsetof(st, field), lo, hi, help, alt}
#define OPT_END {NULL, OPT_STR, NULL, 0, 0, 0, NULL, NULL}

/* Applies every default; no option is given after it. */
void opt_defaults(const OptGroup *g, int ng);
/* Sets one option from text and marks it given; `where` names the source for errors
 * ("command line", "configs/x.txt:12"). Returns 0 or CN_EINPUT with a recorded error. */
int opt_set(const OptGroup *g, int ng, const char *key, const char *val, const char *where);
/* Sets one option to another default (e.g. one of OptDef.alt's) without marking it
 * given. Returns 0 or CN_EINPUT with a recorded error. */
int opt_set_default(const OptGroup *g, int ng, const char *key, const char *val);
/* Marks every option of the groups given (a source that holds them all, such as a
 * run's config.txt, whose missing keys stand for the values of before the key). */
void opt_mark_all_given(const OptGroup *g, int ng);
const OptDef *opt_find(const OptGroup *g, int ng, const char *key, void **base);
/* Parses argv[0..argc) ("--key value", "--key=value", "--flag"). Positional
 * arguments are an error. Returns 0, CN_EINPUT, or -1 when --help/-h was given. */
int opt_parse_argv(const OptGroup *g, int ng, int argc, char **argv);
/* Reads a nerf-pytorch style "key = value" file (# comments, blank lines). */
int opt_parse_file(const OptGroup *g, int ng, const char *path);
/* Was the option given (opt_set: command line or file) rather than left at its
 * default since the last opt_defaults? 0 also for groups that track nothing. */
int opt_was_set(const OptGroup *g, int ng, const char *key);
void opt_help(FILE *f, const char *usage, const OptGroup *g, int ng);
/* Prints "key = value" for every option of the groups (the effective configuration). */
void opt_print(FILE *f, const OptGroup *g, int ng);
/* Formats one option's current value. */
const char *opt_format(const OptDef *d, const void *base, char *buf, size_t n);

#endif
