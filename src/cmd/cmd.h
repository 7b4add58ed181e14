/* cmd.h - the subcommands. Each lives in its own file with its own option table;
 * cmd_X parses argv (after the subcommand name) and returns the exit code,
 * help_X prints the usage and every option with its default. */
#ifndef CLNERF_CMD_H
#define CLNERF_CMD_H

#include <stdio.h>

#define CLNERF_VERSION "0.1.0"

typedef struct Command {
    const char *name;
    const char *summary;
    int (*run)(int argc, char **argv);
    void (*help)(FILE *f);
} Command;

#define DECLARE_CMD(x) int cmd_##x(int argc, char **argv); void help_##x(FILE *f);
DECLARE_CMD(train)
DECLARE_CMD(render)
DECLARE_CMD(eval)
DECLARE_CMD(bench)
DECLARE_CMD(info)
DECLARE_CMD(synth)
DECLARE_CMD(prepare)
DECLARE_CMD(devices)
DECLARE_CMD(view)
#undef DECLARE_CMD

/* Shared handling of opt_parse_argv's result: -1 (help) prints help and returns 0. */
#define CMD_PARSE(groups, ng, argc, argv, helpfn)                            \
    do {                                                                     \
        int rc_ = opt_parse_argv((groups), (ng), (argc), (argv));            \
        if (rc_ == -1) { helpfn(stdout); return 0; }                         \
        if (rc_) { cn_report(); return rc_; }                                \
    } while (0)

#endif
