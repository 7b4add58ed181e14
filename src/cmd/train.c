/* train.c - `clnerf train`: options = the command's own table + the training
 * config table (nerf-pytorch keys), applied in order: defaults, the run's saved
 * config (with --resume), --config FILE, then --KEY VALUE on the command line; then
 * the keys given by none of them take the chosen model's defaults. */
#include <stdio.h>
#include <string.h>

#include "../cli/opt.h"
#include "../train/checkpoint.h"
#include "../train/config.h"
#include "../train/runlock.h"
#include "../train/train.h"
#include "../util/util.h"
#include "../view/live.h"
#include "cmd.h"

static TrainOpts g_o;
static NerfConfig g_cfg;

/* the live viewer (src/view/): off unless --view */
typedef struct TrainViewOpts {
    int view, port;
    char host[OPT_STRLEN];
    double share;
} TrainViewOpts;
static TrainViewOpts g_v;
#define TV TrainViewOpts
static const OptDef train_view_defs[] = {
    OPT_B(TV, view, "view", "false", "serve the live viewer in the browser while training (see clnerf view --help)"),
    OPT_I(TV, port, "port", "7007", 0, 65535, "viewer port (0: any free port; the URL printed says which)"),
    OPT_S(TV, host, "host", "127.0.0.1", "viewer address; any but loopback makes every request need the printed token"),
    OPT_F(TV, share, "view-share", "0.12", 0.01, 0.5, "the most of the training time the viewer's rendering may take"),
    OPT_END,
};
#undef TV
#define NGROUPS 3

static void groups(OptGroup g[NGROUPS]) {
    g[0].title = "train options";
    g[0].defs = train_cli_defs;
    g[0].base = &g_o;
    nerf_config_group(&g_cfg, &g[1]);
    g[2].title = "viewer options";
    g[2].defs = train_view_defs;
    g[2].base = &g_v;
    g[0].given = g[2].given = NULL; /* the config's (g[1]) are tracked: NerfConfig.given */
}

void help_train(FILE *f) {
    OptGroup g[NGROUPS];
    groups(g);
    opt_help(f,
             "usage: clnerf train [--data DIR] [--out RUN] [--config FILE] [--iters N] [--time-limit SEC]\n"
             "                    [--resume] [--device SPEC] [--KEY VALUE ...]\n"
             "Trains a NeRF. Config keys are nerf-pytorch's (a nerf-pytorch config file runs unchanged);\n"
             "any key can be given on the command line as --KEY VALUE and overrides the file.\n"
             "A key given in neither takes its default, or with \"ngp: X\" X for --model ngp (instant-ngp's);\n"
             "config.txt records the values trained, so --resume, render and eval read them back.\n"
             "The run directory gets config.txt, checkpoint.json + safetensors weights, log.csv, curve.png.",
             g, NGROUPS);
}

int cmd_train(int argc, char **argv) {
    OptGroup g[NGROUPS];
    groups(g);
    opt_defaults(g, NGROUPS);
    CMD_PARSE(g, NGROUPS, argc, argv, help_train);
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
    if ((rc = opt_parse_argv(g, NGROUPS, argc, argv)) != 0) { cn_report(); return rc; }
    /* the model is known: the keys given nowhere take its defaults (lrate 1e-2 ... for
     * ngp); train_main writes the result to the run's config.txt */
    if ((rc = nerf_config_model_defaults(&g_cfg)) != 0) { cn_report(); return rc; }
    if (!g_cfg.expname[0]) { /* name the experiment after the run directory */
        const char *b = g_o.out[0] ? strrchr(g_o.out, '/') : NULL;
        snprintf(g_cfg.expname, sizeof g_cfg.expname, "%s", g_o.out[0] ? (b && b[1] ? b + 1 : g_o.out) : "clnerf");
    }
    char dir[2 * OPT_STRLEN + 8]; /* the run directory, as train_main names it */
    if (g_o.out[0]) snprintf(dir, sizeof dir, "%s", g_o.out);
    else snprintf(dir, sizeof dir, "%s/%s", g_cfg.basedir, g_cfg.expname[0] ? g_cfg.expname : "clnerf");
    /* one writer per run directory: a second one stops here, before its viewer starts or
     * anything is written (train_main holds the lock too; taken here it counts twice) */
    if ((rc = runlock_take_job(dir)) != 0) return rc;
    if (!g_v.view) {
        rc = train_main(&g_o, &g_cfg);
        runlock_release_job(dir);
        return rc;
    }
    VwServerOpts so = {g_v.host, g_v.port, dir, 1, 0, 0};
    VwLive *lv;
    if ((rc = vw_live_start(&lv, &so, g_v.share)) != 0) { cn_report(); runlock_release_job(dir); return rc; }
    g_o.step_hook = vw_live_hook;
    g_o.hook_arg = lv;
    rc = train_main(&g_o, &g_cfg);
    vw_live_stop(lv);
    runlock_release_job(dir);
    return rc;
}
