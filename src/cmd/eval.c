/* eval.c - `clnerf eval`: scores a directory of rendered views against a scene's ground
 * truth (PSNR, SSIM, LPIPS; depth errors where both sides have depth), scores a run's
 * renders (--run), or prints the markdown table comparing runs (--table). The scoring is
 * src/eval/eval.h. */
#include <stdlib.h>
#include <string.h>

#include "../cl/clx.h"
#include "../cli/opt.h"
#include "../eval/eval.h"
#include "../eval/lpips.h"
#include "../render/render.h"
#include "../train/train.h"
#include "../scene/scene.h"
#include "../util/util.h"
#include "cmd.h"
#include "../mpi/par.h"
#include "../mpi/views.h"

typedef struct {
    char pred[OPT_STRLEN], gt[OPT_STRLEN], split[OPT_STRLEN], json[OPT_STRLEN], csv[OPT_STRLEN];
    char lpips_net[OPT_STRLEN], lpips_weights[OPT_STRLEN], device[OPT_STRLEN], run[OPT_STRLEN], data[OPT_STRLEN];
    char dataset_type[OPT_STRLEN];
    int every, white_bkgd, downscale, test_every, quiet, rerender, partial;
} EvalCli;

static const OptDef eval_defs[] = {
    OPT_S(EvalCli, pred, "pred", "", "directory of predictions: one image per view named like its ground truth (r_0.png)"),
    OPT_S(EvalCli, gt, "gt", "", "the scene directory holding the ground truth"),
    OPT_S(EvalCli, split, "split", "test", "split to score: test, val or train"),
    OPT_I(EvalCli, every, "every", "1", 1, 1e6, "score every K-th view of the split"),
    OPT_S(EvalCli, json, "json", "", "write per-image and mean scores to this JSON file"),
    OPT_S(EvalCli, csv, "csv", "", "write per-image and mean scores to this CSV file"),
    OPT_S(EvalCli, lpips_net, "lpips-net", "vgg", "LPIPS trunk: vgg (the paper's), alex, or none"),
    OPT_S(EvalCli, lpips_weights, "lpips-weights", "",
          "LPIPS weights (safetensors; tools/lpips_weights.py); default $" LPIPS_ENV
          ", ~/.cache/clnerf/lpips_NET.safetensors, /usr/share/clnerf/lpips_NET.safetensors"),
    OPT_S(EvalCli, device, "device", "auto", "OpenCL device: auto, cpu, gpu, accelerator, P:D or part of a name"),
    OPT_S(EvalCli, run, "run", "", "score a run's renders (RUN/render_SPLIT) and write RUN/" EVAL_JSON),
    OPT_B(EvalCli, rerender, "rerender", "false", "with --run: render the split again even if RUN/render_SPLIT exists"),
    OPT_S(EvalCli, data, "data", "", "with --run: the scene directory to use instead of the run's datadir"),
    OPT_S(EvalCli, dataset_type, "dataset_type", "auto", "auto, blender, klevr or transforms"),
    OPT_B(EvalCli, white_bkgd, "white_bkgd", "true", "composite RGBA ground truth (and RGBA predictions) onto white, else black"),
    OPT_I(EvalCli, downscale, "downscale", "1", 1, 64, "integer area-filter factor of the ground truth"),
    OPT_I(EvalCli, test_every, "test_every", "8", 0, 1000000, "transforms.json without splits: every Nth frame is a test view"),
    OPT_B(EvalCli, quiet, "quiet", "false", "no progress line per view"),
    OPT_B(EvalCli, partial, "partial", "false", "score the views that have a ground-truth image and leave out the others "
          "(without it, a missing ground-truth image is an error)"),
    OPT_END,
};

static EvalCli g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"eval options", eval_defs, &g_o, g_given}};

void help_eval(FILE *f) {
    opt_help(f,
             "usage: clnerf eval --pred DIR --gt DATA [--split test] [--every K] [--json FILE] [--csv FILE]\n"
             "                   [--lpips-net vgg|alex|none] [--lpips-weights FILE] [--device SPEC]\n"
             "       clnerf eval --run RUN [--split test]     (scores RUN/render_SPLIT, writes RUN/" EVAL_JSON ")\n"
             "       clnerf eval --table RUN1 RUN2 ...        (markdown table: the differing config keys, PSNR, SSIM, LPIPS)\n"
             "Scores 8-bit predictions against the 8-bit ground truth composited per --white_bkgd: PSNR (inf for\n"
             "identical images), SSIM (tf.image.ssim: 11x11 Gaussian, sigma 1.5, valid), LPIPS v0.1; and depth RMSE\n"
             "and mean absolute relative error where DIR holds <view>_depth.exr and the scene has ground-truth depth.\n"
             "Without an LPIPS weights file, PSNR and SSIM are still scored and the table says why LPIPS was skipped.\n"
             "JSON: {\"images\": {VIEW: {\"psnr\", \"ssim\", \"lpips\", ...}}, \"mean\": {...}}; an infinite PSNR is null\n"
             "with \"psnr_inf\": true beside it.",
             groups, 1);
}

static int split_index(const char *name) {
    for (int k = 0; k < NSPLIT; k++)
        if (!strcmp(name, split_names[k])) return k;
    return -1;
}

/* --table RUN...: the runs are every argument after --table up to the next option. */
static int table_mode(int argc, char **argv, int at) {
    int n = 0;
    while (at + 1 + n < argc && strncmp(argv[at + 1 + n], "--", 2)) n++;
    if (n == 0) {
        cn_err(CN_EINPUT, "--table: give one or more run directories");
        cn_report();
        return CN_EINPUT;
    }
    for (int i = 0; i < argc; i++)
        if (i != at && (i < at + 1 || i > at + n) && strcmp(argv[i], "--table")) {
            cn_err(CN_EINPUT, "--table takes only run directories (got '%s')", argv[i]);
            cn_report();
            return CN_EINPUT;
        }
    int rc = eval_table(stdout, argv + at + 1, n);
    if (rc) cn_report();
    return rc;
}

static int finish(int rc, EvalResult *r) {
    if (!rc && par_rank() == 0) { /* mpirun: rank 0 prints and writes for the job */
        eval_print(stdout, r);
        if (g_o.json[0] && (rc = eval_write_json(g_o.json, r)) == 0) printf("wrote %s\n", g_o.json);
        if (!rc && g_o.csv[0] && (rc = eval_write_csv(g_o.csv, r)) == 0) printf("wrote %s\n", g_o.csv);
    }
    if (rc) cn_report();
    eval_result_free(r);
    return rc;
}

/* eval --run: render the split first when RUN/render_SPLIT does not exist yet (or
 * --rerender), with the same --every, as `clnerf render --run RUN` would. */
static int ensure_renders(int split) {
    char dir[2 * OPT_STRLEN + 32], sub[64];
    snprintf(sub, sizeof sub, EVAL_RENDER_DIR, split_names[split]);
    cn_path_join(dir, sizeof dir, g_o.run, sub);
    int have = cn_is_dir(dir) && !g_o.rerender; /* rank 0's view of the run directory decides for the job */
    if (par_bcast(&have, sizeof have, "the renders' check") != 0) return CN_ERUNTIME;
    if (have) return 0;
    if (!g_o.quiet) printf("rendering the %s views of %s into %s\n", split_names[split], g_o.run, dir);
    Run run;
    RunSource src = {g_o.data, NULL, split, 0, g_o.every, 0};
    int rc = run_open(&run, g_o.run, &src, g_o.device, 1 << split);
    if (rc) return rc;
    RenderSettings rs = {split_names[split], g_o.every, 0, 0, 0, 0}; /* chunk 0: the model's */
    rc = par_render_views(&run, &run.scene, dir, 1, &rs); /* mpirun: the views shared over the ranks */
    run_close(&run);
    return rc;
}

int cmd_eval(int argc, char **argv) {
    for (int i = 0; i < argc; i++) {
        if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) { help_eval(stdout); return 0; }
        if (!strcmp(argv[i], "--table")) return table_mode(argc, argv, i);
    }
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_eval);
    int split = split_index(g_o.split), rc;
    if (split < 0) rc = cn_err(CN_EINPUT, "--split: unknown split '%s' (test, val or train)", g_o.split);
    else if (strcmp(g_o.lpips_net, "vgg") && strcmp(g_o.lpips_net, "alex") && strcmp(g_o.lpips_net, "none"))
        rc = cn_err(CN_EINPUT, "--lpips-net: '%s' is not vgg, alex or none", g_o.lpips_net);
    else if (g_o.run[0] && (g_o.pred[0] || g_o.gt[0]))
        rc = cn_err(CN_EINPUT, "give either --run RUN or --pred DIR --gt DATA, not both");
    else if (!g_o.run[0] && (!g_o.pred[0] || !g_o.gt[0]))
        rc = cn_err(CN_EINPUT, "--pred DIR and --gt DATA are required (or --run RUN, or --table RUN...; see --help)");
    else if (g_o.run[0]) rc = eval_check_run(g_o.run);
    else rc = 0;
    if (rc) { cn_report(); return rc; }

    EvalOpts eo;
    eval_opts_default(&eo);
    eo.every = g_o.every;
    eo.progress = !g_o.quiet;
    eo.partial = g_o.partial;
    eo.shared = par_size() > 1; /* mpirun: the views scored shared over the ranks too, gathered in view order */
    snprintf(eo.lpips_net, sizeof eo.lpips_net, "%.15s", g_o.lpips_net);
    eo.lpips_net_given = opt_was_set(groups, 1, "lpips-net");
    snprintf(eo.lpips_weights, sizeof eo.lpips_weights, "%s", g_o.lpips_weights);
    Clx c;
    if ((rc = clx_open(&c, g_o.device)) != 0) { cn_report(); return rc; }
    EvalResult r;
    memset(&r, 0, sizeof r);
    if (g_o.run[0]) { /* mpirun: every rank renders and scores its share; rank 0 writes */
        rc = ensure_renders(split);
        if (!rc) rc = eval_run(&c, g_o.run, g_o.data, split, &eo, &r);
        if (!rc) printf("wrote %s/%s\n", g_o.run, EVAL_JSON);
        if (!rc && eo.shared && par_rank() == 0) printf("%d views scored by %d ranks\n", r.n, par_size());
    } else {
        SceneOpts so;
        scene_opts_default(&so);
        so.dataset_type = strcmp(g_o.dataset_type, "auto") ? g_o.dataset_type : NULL;
        so.white_bkgd = g_o.white_bkgd;
        so.downscale = g_o.downscale;
        so.test_every = g_o.test_every;
        so.splits_mask = 1 << split;
        so.pick_every = g_o.every; /* the ground truth of the views scored only */
        so.images_optional = 1; /* absent ground truth is reported by eval_score_dir */
        Scene s;
        memset(&s, 0, sizeof s);
        rc = scene_load(&s, g_o.gt, &so);
        if (!rc) rc = eval_score_dir(&c, &s, split, g_o.pred, &eo, &r);
        if (!rc && eo.shared && par_rank() == 0) printf("%d views scored by %d ranks\n", r.n, par_size());
        scene_free(&s);
    }
    rc = finish(rc, &r);
    clx_close(&c);
    return rc;
}
