/* opt.c - parsing, validation, help and printing driven by the option tables. */
#define _POSIX_C_SOURCE 200809L
#include "opt.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"

/* Names compare with '-' and '_' as the same (--skip-missing is skip_missing). */
static int same_name(const char *a, const char *b) {
    for (; *a && *b; a++, b++)
        if (*a != *b && !((*a == '-' || *a == '_') && (*b == '-' || *b == '_'))) return 0;
    return *a == *b;
}

/* The row named key and its group's index. */
static const OptDef *find_row(const OptGroup *g, int ng, const char *key, int *gi) {
    for (int pass = 0; pass < 2; pass++) /* exact names first */
        for (int i = 0; i < ng; i++)
            for (const OptDef *d = g[i].defs; d->name; d++)
                if (pass ? same_name(d->name, key) : !strcmp(d->name, key)) {
                    *gi = i;
                    return d;
                }
    return NULL;
}

const OptDef *opt_find(const OptGroup *g, int ng, const char *key, void **base) {
    int gi;
    const OptDef *d = find_row(g, ng, key, &gi);
    if (d && base) *base = g[gi].base;
    return d;
}

/* The row's 'given' flag in its group, or NULL where the group tracks none. */
static unsigned char *given_flag(const OptGroup *g, const OptDef *d) {
    ptrdiff_t r = d - g->defs;
    return g->given && r >= 0 && r < OPT_MAXROWS ? &g->given[r] : NULL;
}

int opt_was_set(const OptGroup *g, int ng, const char *key) {
    int gi;
    const OptDef *d = find_row(g, ng, key, &gi);
    unsigned char *f = d ? given_flag(&g[gi], d) : NULL;
    return f && *f;
}

void opt_mark_all_given(const OptGroup *g, int ng) {
    for (int i = 0; i < ng; i++)
        for (const OptDef *d = g[i].defs; d->name; d++) {
            unsigned char *f = given_flag(&g[i], d);
            if (f) *f = 1;
        }
}

static int parse_bool(const char *v, int *out) {
    if (!strcasecmp(v, "1") || !strcasecmp(v, "true") || !strcasecmp(v, "yes") || !strcasecmp(v, "on")) { *out = 1; return 0; }
    if (!strcasecmp(v, "0") || !strcasecmp(v, "false") || !strcasecmp(v, "no") || !strcasecmp(v, "off")) { *out = 0; return 0; }
    return -1;
}

static int range_ok(const OptDef *d, double x) { return d->min > d->max || (x >= d->min && x <= d->max); }

static int set_one(const OptDef *d, void *base, const char *val, const char *where) {
    char *field = (char *)base + d->off;
    char *end;
    switch (d->type) {
    case OPT_STR:
        if (strlen(val) >= OPT_STRLEN) return cn_err(CN_EINPUT, "%s: value of '%s' is too long", where, d->name);
        strcpy(field, val);
        return 0;
    case OPT_INT: {
        errno = 0;
        long x = strtol(val, &end, 10);
        if (errno || end == val || *end) return cn_err(CN_EINPUT, "%s: '%s' expects an integer, got '%s'", where, d->name, val);
        if (!range_ok(d, (double)x)) return cn_err(CN_EINPUT, "%s: '%s' = %ld is out of range [%g, %g]", where, d->name, x, d->min, d->max);
        *(int *)field = (int)x;
        return 0;
    }
    case OPT_FLOAT: {
        errno = 0;
        double x = strtod(val, &end);
        if (errno || end == val || *end || !isfinite(x)) return cn_err(CN_EINPUT, "%s: '%s' expects a finite number, got '%s'", where, d->name, val);
        if (!range_ok(d, x)) return cn_err(CN_EINPUT, "%s: '%s' = %g is out of range [%g, %g]", where, d->name, x, d->min, d->max);
        *(double *)field = x;
        return 0;
    }
    case OPT_BOOL: {
        int b;
        if (parse_bool(val, &b)) return cn_err(CN_EINPUT, "%s: '%s' expects true or false, got '%s'", where, d->name, val);
        *(int *)field = b;
        return 0;
    }
    case OPT_AUTO: {
        int b;
        if (!strcasecmp(val, "auto")) b = -1;
        else if (parse_bool(val, &b)) return cn_err(CN_EINPUT, "%s: '%s' expects auto, true or false, got '%s'", where, d->name, val);
        *(int *)field = b;
        return 0;
    }
    case OPT_INTLIST: {
        IntList l = {0, {0}};
        const char *p = val;
        while (*p) {
            while (*p == ' ' || *p == '[' || *p == ']' || *p == ',' || *p == '\t') p++;
            if (!*p) break;
            errno = 0;
            long x = strtol(p, &end, 10);
            if (errno || end == p) return cn_err(CN_EINPUT, "%s: '%s' expects a list of integers like [4] or 2,5, got '%s'", where, d->name, val);
            if (!range_ok(d, (double)x)) return cn_err(CN_EINPUT, "%s: '%s' item %ld is out of range [%g, %g]", where, d->name, x, d->min, d->max);
            if (l.n >= OPT_LISTMAX) return cn_err(CN_EINPUT, "%s: '%s' has more than %d items", where, d->name, OPT_LISTMAX);
            l.v[l.n++] = (int)x;
            p = end;
        }
        *(IntList *)field = l;
        return 0;
    }
    }
    return cn_err(CN_EINPUT, "%s: bad option type", where);
}

void opt_defaults(const OptGroup *g, int ng) {
    for (int i = 0; i < ng; i++) {
        for (const OptDef *d = g[i].defs; d->name; d++)
            if (set_one(d, g[i].base, d->def, "default") != 0) cn_die_last(CN_ERUNTIME);
        if (g[i].given) {
            ptrdiff_t rows = 0;
            while (g[i].defs[rows].name) rows++;
            if (rows > OPT_MAXROWS) cn_die(CN_ERUNTIME, "%s: %td options, more than OPT_MAXROWS (%d)", g[i].title, rows, OPT_MAXROWS);
            memset(g[i].given, 0, (size_t)rows);
        }
    }
}

/* opt_set (given = 1) and opt_set_default (given = 0). */
static int set_key(const OptGroup *g, int ng, const char *key, const char *val, const char *where, int given) {
    int gi;
    const OptDef *d = find_row(g, ng, key, &gi);
    if (!d) return cn_err(CN_EINPUT, "%s: unknown option '%s' (see --help)", where, key);
    int rc = set_one(d, g[gi].base, val, where);
    unsigned char *f = given_flag(&g[gi], d);
    if (rc == 0 && f) *f = (unsigned char)given;
    return rc;
}

int opt_set(const OptGroup *g, int ng, const char *key, const char *val, const char *where) {
    return set_key(g, ng, key, val, where, 1);
}

int opt_set_default(const OptGroup *g, int ng, const char *key, const char *val) {
    return set_key(g, ng, key, val, "default", 0);
}

int opt_parse_argv(const OptGroup *g, int ng, int argc, char **argv) {
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) return -1;
        if (strncmp(a, "--", 2) != 0 || !a[2])
            return cn_err(CN_EINPUT, "command line: unexpected argument '%s' (options are --name value)", a);
        char key[256];
        const char *val = NULL;
        const char *eq = strchr(a + 2, '=');
        if (eq) {
            size_t n = (size_t)(eq - (a + 2));
            if (n >= sizeof key) n = sizeof key - 1;
            memcpy(key, a + 2, n);
            key[n] = 0;
            val = eq + 1;
        } else {
            snprintf(key, sizeof key, "%s", a + 2);
        }
        void *base;
        const OptDef *d = opt_find(g, ng, key, &base);
        if (!d) return cn_err(CN_EINPUT, "command line: unknown option '--%s' (see --help)", key);
        if (!val) {
            int b;
            int flag = d->type == OPT_BOOL || d->type == OPT_AUTO; /* --flag alone: true */
            if (flag && (i + 1 >= argc || (parse_bool(argv[i + 1], &b) != 0 &&
                                           (d->type != OPT_AUTO || strcasecmp(argv[i + 1], "auto")))))
                val = "true";
            else if (i + 1 >= argc) return cn_err(CN_EINPUT, "command line: option '--%s' needs a value", key);
            else val = argv[++i];
        }
        int rc = opt_set(g, ng, key, val, "command line");
        if (rc) return rc;
    }
    return 0;
}

static char *trim(char *s) {
    while (isspace((unsigned char)*s)) s++;
    char *e = s + strlen(s);
    while (e > s && isspace((unsigned char)e[-1])) *--e = 0;
    return s;
}

int opt_parse_file(const OptGroup *g, int ng, const char *path) {
    size_t len;
    char *text = cn_read_file(path, &len);
    if (!text) return CN_EINPUT;
    if (strlen(text) != len) {
        free(text);
        return cn_err(CN_EINPUT, "%s: not a text config file (contains NUL bytes)", path);
    }
    int lineno = 0, rc = 0;
    char *save = NULL;
    for (char *line = text; line && !rc; line = save) {
        save = strchr(line, '\n');
        if (save) *save++ = 0;
        lineno++;
        /* a comment starts at a '#' at the line's start or after whitespace
         * (so a path like data/scene#2 survives), but not inside a value quoted
         * as "..." or '...' (opt_print quotes values that hold such a '#') */
        char *from = line, *eqq = strchr(line, '=');
        for (char *h = line; eqq && h < eqq; h++)
            if (*h == '#' && (h == line || isspace((unsigned char)h[-1]))) { eqq = NULL; break; }
        if (eqq) {
            char *v = eqq + 1;
            while (*v == ' ' || *v == '\t') v++;
            char *close = (*v == '"' || *v == '\'') ? strchr(v + 1, *v) : NULL;
            if (close) from = close + 1;
        }
        for (char *h = from; *h; h++)
            if (*h == '#' && (h == line || isspace((unsigned char)h[-1]))) { *h = 0; break; }
        char *l = trim(line);
        if (!*l) continue;
        char where[4200];
        snprintf(where, sizeof where, "%s:%d", path, lineno);
        char *eq = strchr(l, '=');
        if (!eq) {
            rc = cn_err(CN_EINPUT, "%s: expected 'key = value', got '%.60s'", where, l);
            break;
        }
        *eq = 0;
        char *key = trim(l), *val = trim(eq + 1);
        /* nerf-pytorch quotes nothing, but accept "value" */
        size_t vn = strlen(val);
        if (vn >= 2 && (val[0] == '"' || val[0] == '\'') && val[vn - 1] == val[0]) { val[vn - 1] = 0; val++; }
        if (!opt_find(g, ng, key, NULL)) {
            rc = cn_err(CN_EINPUT, "%s: unknown config key '%s'", where, key);
            break;
        }
        rc = opt_set(g, ng, key, val, where);
    }
    free(text);
    return rc;
}

static const char *type_word(OptType t) {
    switch (t) {
    case OPT_STR: return "TEXT";
    case OPT_INT: return "INT";
    case OPT_FLOAT: return "NUM";
    case OPT_BOOL: return "[BOOL]";
    case OPT_INTLIST: return "LIST";
    case OPT_AUTO: return "[BOOL|auto]";
    }
    return "";
}

void opt_help(FILE *f, const char *usage, const OptGroup *g, int ng) {
    fprintf(f, "%s\n", usage);
    for (int i = 0; i < ng; i++) {
        fprintf(f, "\n%s:\n", g[i].title);
        for (const OptDef *d = g[i].defs; d->name; d++) {
            char left[128];
            snprintf(left, sizeof left, "--%s %s", d->name, type_word(d->type));
            if (d->alt) fprintf(f, "  %-30s %s (default: %s; %s)\n", left, d->help, d->def[0] ? d->def : "none", d->alt);
            else fprintf(f, "  %-30s %s (default: %s)\n", left, d->help, d->def[0] ? d->def : "none");
        }
    }
}

const char *opt_format(const OptDef *d, const void *base, char *buf, size_t n) {
    const char *field = (const char *)base + d->off;
    switch (d->type) {
    case OPT_STR: snprintf(buf, n, "%s", field); break;
    case OPT_INT: snprintf(buf, n, "%d", *(const int *)field); break;
    case OPT_FLOAT: { /* the shortest form that reads back to the same double */
        double x = *(const double *)field;
        for (int prec = 6; prec <= 17; prec++) {
            snprintf(buf, n, "%.*g", prec, x);
            if (strtod(buf, NULL) == x) break;
        }
        break;
    }
    case OPT_BOOL: snprintf(buf, n, "%s", *(const int *)field ? "True" : "False"); break;
    case OPT_AUTO: {
        int v = *(const int *)field;
        snprintf(buf, n, "%s", v < 0 ? "auto" : v ? "True" : "False");
        break;
    }
    case OPT_INTLIST: {
        const IntList *l = (const IntList *)field;
        size_t k = 0;
        k += (size_t)snprintf(buf + k, n - k, "[");
        for (int i = 0; i < l->n && k < n; i++) k += (size_t)snprintf(buf + k, n - k, i ? ", %d" : "%d", l->v[i]);
        if (k < n) snprintf(buf + k, n - k, "]");
        break;
    }
    }
    return buf;
}

/* The quote character a text value needs to read back unchanged from a config file
 * (surrounding whitespace, a '#' that would start a comment, or quotes of its own
 * at both ends), or 0 when it needs none (or cannot be quoted: it holds both). */
static int quote_for(const char *s) {
    size_t n = strlen(s);
    int need = n && (isspace((unsigned char)s[0]) || isspace((unsigned char)s[n - 1]));
    need |= n >= 2 && (s[0] == '"' || s[0] == '\'') && s[n - 1] == s[0];
    for (size_t i = 0; i < n && !need; i++) need = s[i] == '#' && (i == 0 || isspace((unsigned char)s[i - 1]));
    if (!need) return 0;
    return !strchr(s, '"') ? '"' : !strchr(s, '\'') ? '\'' : 0;
}

void opt_print(FILE *f, const OptGroup *g, int ng) {
    char buf[OPT_STRLEN + 32];
    for (int i = 0; i < ng; i++)
        for (const OptDef *d = g[i].defs; d->name; d++) {
            opt_format(d, g[i].base, buf, sizeof buf);
            int q = d->type == OPT_STR ? quote_for(buf) : 0;
            if (q) fprintf(f, "%s = %c%s%c\n", d->name, q, buf, q);
            else fprintf(f, "%s = %s\n", d->name, buf);
        }
}
