/* train.c - `clnerf train`: options = the command's own table + the training
 * config table (nerf-pytorch keys), applied in order: defaults, the run's saved
 * config (with --resume), --config FILE, then --KEY VALUE on the command line. */
#include <stdio.h>
#include <string.h>

#include "../cli/opt.h"
#include "../train/checkpoint.h"
#include "../train/config.h"
#include "../train/train.h"
#include "../util/util.h"
#include "cmd.h"

static TrainOpts g_o;
static NerfConfig g_cfg;

static void groups(OptGroup g[2]) {
    g[0].title = "train options";
    g[0].defs = train_cli_defs;
    g[0].base = &g_o;
    nerf_config_group(&g_cfg, &g[1]);
}

void help_train(FILE *f) {
    OptGroup g[2];
    groups(g);
    opt_help(f,
             "usage: clnerf train [--data DIR] [--out RUN] [--config FILE] [--iters N] [--time-limit SEC]\n"
             "                    [--resume] [--device SPEC] [--KEY VALUE ...]\n"
             "Trains a NeRF. Config keys are nerf-pytorch's (a nerf-pytorch config file runs unchanged);\n"
             "any key can be given on the command line as --KEY VALUE and overrides the file.\n"
             "The run directory gets config.txt, checkpoint.json + safetensors weights, log.csv, curve.png.",
             g, 2);
}

int cmd_train(int argc, char **argv) {
    OptGroup g[2];
    groups(g);
    opt_defaults(g, 2);
    CMD_PARSE(g, 2, argc, argv, help_train);
    /* second pass: rebuild the config in precedence order */
    TrainOpts o = g_o;
    nerf_config_defaults(&g_cfg);
    char run[OPT_STRLEN + 8];
    int rc;
    if (o.resume) {
        if (!o.out[0]) {
            cn_err(CN_EINPUT, "command line: --resume needs --out RUN (the run directory to continue)");
            cn_report();
            return CN_EINPUT;
        }
        snprintf(run, sizeof run, "%s", o.out);
        if (ckpt_exists(run) && (rc = ckpt_read_config(run, &g_cfg)) != 0) { cn_report(); return rc; }
    }
    if (o.config[0] && (rc = opt_parse_file(&g[1], 1, o.config)) != 0) { cn_report(); return rc; }
    if ((rc = opt_parse_argv(g, 2, argc, argv)) != 0) { cn_report(); return rc; }
    if (!g_cfg.expname[0]) { /* name the experiment after the run directory */
        const char *b = g_o.out[0] ? strrchr(g_o.out, '/') : NULL;
        snprintf(g_cfg.expname, sizeof g_cfg.expname, "%s", g_o.out[0] ? (b && b[1] ? b + 1 : g_o.out) : "clnerf");
    }
    return train_main(&g_o, &g_cfg);
}
