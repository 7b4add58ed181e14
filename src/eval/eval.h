/* eval.h - scoring rendered views against a scene's ground truth (`clnerf eval`):
 * per-image and mean PSNR, SSIM and LPIPS (src/eval/metrics.h, lpips.h), depth RMSE and
 * mean absolute relative error where both sides have depth, the printed table, JSON and
 * CSV; and the markdown table that compares runs.
 *
 * The prediction directory holds one image per view, named like the view's ground-truth
 * file (Camera.name: r_12.png, rgba_00042.png), and optionally <stem>_depth.exr (r_12_depth.exr:
 * the same quantity as Camera.depth, distance along the ray). Other files are ignored.
 * Both sides are scored as 8-bit images: the prediction quantised to 8 bits (RGBA is
 * composited per the scene's white_bkgd), the ground truth composited per white_bkgd
 * (the scene loader) then quantised to 8 bits.
 *
 * JSON (--json FILE, and RUN/eval.json):
 *   {"split": "test", "count": N, "every": K, "pred": DIR, "gt": DATA,
 *    "lpips_net": "vgg", "lpips_weights": FILE | null, "lpips_skipped": WHY | null,
 *    "images": {"r_0.png": {"psnr": 31.2, "ssim": 0.96, "lpips": 0.05,
 *                           "depth_rmse": 0.01, "depth_absrel": 0.002}, ...},
 *    "mean": {"psnr": ..., "ssim": ..., "lpips": ... | null, "depth_rmse", "depth_absrel", "depth_count"}}
 * An infinite PSNR (identical images) is written as "psnr": null with "psnr_inf": true beside
 * it (JSON has no infinity); the mean PSNR is infinite when any image's is. "lpips" is null when
 * LPIPS was skipped; the depth keys appear only where depth was scored.
 * CSV (--csv FILE): view,psnr,ssim,lpips,depth_rmse,depth_absrel; "inf" for an infinite PSNR,
 * empty for a value not computed; the last row is "mean". */
#ifndef CLNERF_EVAL_H
#define CLNERF_EVAL_H

#include <stdio.h>

#include "../cl/clx.h"
#include "../scene/scene.h"

#define EVAL_JSON "eval.json"             /* RUN/eval.json: written by eval --run, read by --table */
#define EVAL_RENDER_DIR "render_%s"       /* RUN/render_<split>/: what `clnerf render --run RUN` writes */
#define EVAL_CHECKPOINT "checkpoint.json" /* a run directory is one that holds this */
#define EVAL_CONFIG "config.txt"          /* RUN/config.txt: key = value lines */

typedef struct EvalOpts {
    int every;               /* score every K-th view of the split (1: all) */
    char lpips_net[16];      /* "vgg", "alex" or "none" */
    int lpips_net_given;     /* 0: a --lpips-weights file's own net is used */
    char lpips_weights[1024];/* the weights file; "" = lpips_find_weights() */
    int progress;            /* a progress line per image on stderr */
    int partial;             /* score only the views whose ground truth exists (else a missing one is an error) */
    int shared;              /* under mpirun (src/mpi/par.h): every rank calls eval_score_dir / eval_run, scores its
                              * contiguous share of the views and gets every rank's scores in view order, so the
                              * result (and the JSON, written by rank 0 alone) equals one rank's */
} EvalOpts;

typedef struct EvalImage {
    char name[128];
    double psnr, ssim;
    double lpips;                     /* NAN when skipped */
    double depth_rmse, depth_absrel;  /* NAN when not scored */
} EvalImage;

typedef struct EvalResult {
    char split[16];
    char pred_dir[1024], gt_dir[1024];
    int every, n;
    int n_no_gt;             /* views left out for want of a ground-truth image (EvalOpts.partial) */
    EvalImage *img;
    double mean_psnr, mean_ssim, mean_lpips;          /* mean_lpips NAN when skipped */
    double mean_depth_rmse, mean_depth_absrel;        /* over the n_depth images with depth */
    int n_depth;
    char lpips_net[16], lpips_weights[1024];
    char lpips_skipped[1024];                         /* "" when computed, else why not */
    double seconds;
} EvalResult;

void eval_opts_default(EvalOpts *o);

/* Scores pred_dir against the views of `split` of s (its images for that split loaded).
 * Everything about the inputs is checked before any scoring: a missing view, a size that
 * differs, a weights file that cannot be used (CN_EINPUT, one line naming the file). With no
 * weights file found, LPIPS is skipped and r->lpips_skipped says why. */
int eval_score_dir(Clx *c, const Scene *s, int split, const char *pred_dir, const EvalOpts *o, EvalResult *r);
void eval_result_free(EvalResult *r);

/* The per-image table and the means. */
void eval_print(FILE *f, const EvalResult *r);
int eval_write_json(const char *path, const EvalResult *r);
int eval_write_csv(const char *path, const EvalResult *r);

/* 0 when run is a run directory (holds checkpoint.json), else CN_EINPUT with a message. */
int eval_check_run(const char *run);
/* eval --run: loads the scene named by RUN/config.txt (datadir, dataset_type, white_bkgd,
 * half_res / downscale; `data` overrides datadir when non-empty), scores RUN/render_<split>/
 * and writes RUN/eval.json. */
int eval_run(Clx *c, const char *run, const char *data, int split, const EvalOpts *o, EvalResult *r);

/* eval --table: the markdown table of runs[0..n): | setting | PSNR | SSIM | LPIPS |, the
 * setting being the config.txt keys whose values differ between the runs (expname and
 * basedir left out; the directory name when nothing differs), the scores from RUN/eval.json. */
int eval_table(FILE *f, char *const *runs, int n);

#endif
