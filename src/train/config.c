/* config.c - the training configuration table: nerf-pytorch's option names and
 * defaults (run_nerf.py config_parser @63a5a63) plus clnerf's own keys, their
 * ranges and help, and the cross-field checks no single row can express. */
#include "config.h"

#include <string.h>

#include "../util/util.h"

#define NC NerfConfig
#define BIG 1e9

// ---------------------------------------------------------------------------
// the table

const OptDef nerf_config_defs[] = {
    /* experiment and data */
    OPT_S(NC, expname, "expname", "", "experiment name: the run directory is basedir/expname"),
    OPT_S(NC, basedir, "basedir", "./logs/", "where run directories (checkpoints, logs) are stored"),
    OPT_S(NC, datadir, "datadir", "./data/llff/fern", "input data directory"),
    OPT_S(NC, dataset_type, "dataset_type", "llff", "blender, klevr, transforms, colmap, llff (its poses_bounds.npy is detected anyway) or auto (deepvoxels: nerf-pytorch only)"),
    /* network */
    OPT_I(NC, netdepth, "netdepth", "8", 1, 64, "layers in the coarse network's trunk"),
    OPT_I(NC, netwidth, "netwidth", "256", 1, 4096, "channels per layer (coarse network)"),
    OPT_I(NC, netdepth_fine, "netdepth_fine", "8", 0, 64, "layers in the fine network's trunk (0: no fine network)"),
    OPT_I(NC, netwidth_fine, "netwidth_fine", "256", 1, 4096, "channels per layer (fine network)"),
    OPT_L(NC, skips, "skips", "[4]", 0, 63, "trunk layers whose output is concatenated with the encoded input, e.g. [4] or 2,5"),
    /* optimisation */
    OPT_I(NC, N_rand, "N_rand", "4096", 1, 1 << 24, "batch size: random rays per gradient step"),
    OPT_FA(NC, lrate, "lrate", "5e-4", "ngp: 1e-2", 0, 10, "learning rate"),
    OPT_IA(NC, lrate_decay, "lrate_decay", "250", "ngp: 20", 1, BIG, "exponential decay: lr = lrate * 0.1^(step / (lrate_decay*1000))"),
    OPT_S(NC, lrate_schedule, "lrate_schedule", "exp", "exp (nerf-pytorch: lrate_decay) or multistep (nerfacc's instant-ngp: x0.33 at 1/2, 3/4 and 9/10 of N_iters)"),
    OPT_I(NC, lrate_warmup, "lrate_warmup", "0", 0, BIG, "steps of linear warm-up from 0.01 lrate (nerfacc: 100)"),
    OPT_I(NC, chunk, "chunk", "32768", 1, 1 << 28, "rays processed in parallel (memory; smaller if out of memory)"),
    OPT_I(NC, netchunk, "netchunk", "65536", 1, 1 << 28, "points sent through the network in parallel (memory)"),
    OPT_B(NC, no_batching, "no_batching", "False", "take each step's rays from one random image only"),
    OPT_B(NC, no_reload, "no_reload", "False", "do not resume from the run directory's checkpoint"),
    OPT_S(NC, ft_path, "ft_path", "", "checkpoint (run directory) to load the coarse network from"),
    OPT_I(NC, N_iters, "N_iters", "200000", 1, BIG, "gradient steps to train (nerf-pytorch hard-codes 200000)"),
    OPT_F(NC, adam_beta1, "adam_beta1", "0.9", 0, 1, "Adam beta1"),
    OPT_FA(NC, adam_beta2, "adam_beta2", "0.999", "ngp: 0.99", 0, 1, "Adam beta2"),
    OPT_FA(NC, adam_eps, "adam_eps", "1e-8", "ngp: 1e-15", 0, 1, "Adam epsilon (PyTorch default; TensorFlow's was 1e-7)"),
    OPT_I(NC, seed, "seed", "0", 0, 2147483647, "random seed (ray batches, stratified jitter, noise, init)"),
    /* rendering */
    OPT_I(NC, N_samples, "N_samples", "64", 2, 4096, "coarse samples per ray"),
    OPT_I(NC, N_importance, "N_importance", "0", 0, 4096, "additional fine samples per ray (importance sampling)"),
    OPT_F(NC, perturb, "perturb", "1.0", 0, 1, "stratified sampling jitter: 0 none, 1 full"),
    OPT_B(NC, use_viewdirs, "use_viewdirs", "False", "feed the view direction to the network (5D input)"),
    OPT_I(NC, i_embed, "i_embed", "0", -1, 0, "encoding: 0 positional (sin/cos), -1 none"),
    OPT_I(NC, multires, "multires", "10", 0, 20, "log2 of the max positional-encoding frequency (points)"),
    OPT_I(NC, multires_views, "multires_views", "4", 0, 20, "log2 of the max positional-encoding frequency (view directions)"),
    OPT_F(NC, raw_noise_std, "raw_noise_std", "0", 0, 1e3, "std of the Gaussian noise added to raw density while training"),
    OPT_B(NC, render_only, "render_only", "False", "do not train: render the render poses (or the test set)"),
    OPT_B(NC, render_test, "render_test", "False", "render the test set instead of the render poses"),
    OPT_I(NC, render_factor, "render_factor", "0", 0, 64, "downsampling factor for faster preview renders (0: none)"),
    /* training options */
    OPT_I(NC, precrop_iters, "precrop_iters", "0", 0, BIG, "steps to train on central crops first"),
    OPT_F(NC, precrop_frac, "precrop_frac", "0.5", 0, 1, "fraction of the image taken by the central crop"),
    /* dataset options */
    OPT_I(NC, testskip, "testskip", "8", 0, 1000000, "load 1/N of the val/test images (0 or 1: all)"),
    OPT_S(NC, shape, "shape", "greek", "deepvoxels shape: armchair, cube, greek, vase"),
    OPT_B(NC, white_bkgd, "white_bkgd", "False", "composite onto a white background (Blender RGBA)"),
    OPT_B(NC, half_res, "half_res", "False", "load images at half resolution (the same as downscale 2)"),
    OPT_I(NC, downscale, "downscale", "1", 1, 64, "integer area-filter downscale of the images (half_res means 2)"),
    OPT_B(NC, skip_missing, "skip_missing", "False", "drop the frames whose image file is missing, with a count (instant-ngp drops them silently); else such a frame is an error naming it"),
    OPT_I(NC, factor, "factor", "8", 1, 64, "LLFF image downsample factor"),
    OPT_B(NC, no_ndc, "no_ndc", "False", "LLFF: do not use normalized device coordinates"),
    OPT_B(NC, lindisp, "lindisp", "False", "sample linearly in disparity rather than depth"),
    OPT_B(NC, spherify, "spherify", "False", "LLFF: 360-degree scene"),
    OPT_I(NC, llffhold, "llffhold", "8", 0, 1000000, "LLFF: every Nth image is a test image"),
    /* model */
    OPT_S(NC, model, "model", "nerf", "nerf (vanilla MLP) or ngp (fast mode: hash grid)"),
    OPT_S(NC, unbounded, "unbounded", "auto", "fast mode: True contracts the space outside the scene box (nerfacto's scene contraction) so backgrounds are learned; auto: True for captures without a given extent (COLMAP, LLFF without NDC, photos without alpha unless instant-ngp's aabb_scale box holds them)"),
    OPT_I(NC, target_sample_batch_size, "target_sample_batch_size", "0", 0, 1 << 24, "fast mode: 0 trains N_rand rays every step; > 0 adapts each step's rays so that about this many samples are trained (instant-ngp's and nerfacc's batch sizing: 262144 = 2^18; N_rand is the first step's, at most 2^18 rays a step)"),
    OPT_A(NC, pixel_offset, "pixel_offset", "auto", "rays through pixel centres (+0.5: instant-ngp, nerfacc, nerfstudio, COLMAP, and where Blender renders) rather than pixel corners (nerf-pytorch's Blender and LLFF rays, bmild/nerf issue 24). auto: True for model = ngp, else the dataset's convention (False for Blender and LLFF, True for KLEVR, transforms.json and COLMAP)"),
    OPT_A(NC, random_bkgd, "random_bkgd", "False", "fast mode, images with alpha: every training ray is composited onto its own random background colour (instant-ngp), so empty space must stay empty; renders and evaluation use white_bkgd's. Off by default: on lego_400 it cost 0.4-1.0 dB from 10 minutes of training on (white-background test views). auto: True for model = ngp when the training images have alpha (Blender / NeRF-synthetic RGBA), else False"),
    OPT_F(NC, cone_angle, "cone_angle", "-1", -1, 1, "fast mode: steps grow as max(dt, cone_angle * distance) (instant-ngp's cone_angle); -1: 1/256 when unbounded or aabb_scale > 1 (instant-ngp), else 0"),
    OPT_F(NC, render_early_stop_eps, "render_early_stop_eps", "1e-3", 0, 1, "fast mode, rendering: a ray stops when its transmittance falls below this (training stops at 1e-4, nerfacc's early_stop_eps); the light left goes to the background; 0: as training. 1e-3 renders lego_400 and the fox 12-20 % faster than 1e-4 at the same PSNR to 0.01 dB"),
    OPT_F(NC, render_min_weight, "render_min_weight", "1e-3", 0, 1, "fast mode, rendering (the kept-samples renderer, see render_rounds_samples): a ray's samples skip the colour net while their summed weight (transmittance x alpha) stays below this; their weight goes to the mean colour of the ray's other samples (depth and opacity keep it), so a pixel moves by at most this; 0: every sample coloured. 1e-3: the trained lego_400 colours 22 % fewer samples, 9 % less CPU, 0.001 dB lower"),
    OPT_I(NC, render_rounds_samples, "render_rounds_samples", "32", 0, 1 << 20, "fast mode, rendering: when the training's estimate of live samples per ray is at least this (early training's haze, real captures), rays render in rounds through the whole network (the fox's views 15 % faster); below it pass A keeps the densities and the colour net sees only the samples that show (trained objects: lego 7 samples a ray); 0: never rounds"),
    OPT_I(NC, render_samples, "render_samples", "64", 0, 4096, "fast mode, rendering before the occupancy grid has pruned (the haze of early training, hundreds of samples a ray): steps are stretched so that a ray takes about this many samples (by the training's live-samples estimate); trained models render at the trained step. Lower is faster and coarser (a preview: 32 halves an early view's time); 0: never stretch"),
    OPT_I(NC, n_levels, "n_levels", "8", 1, 32, "fast mode: hash-grid levels (tiny-cuda-nn's n_levels; instant-ngp's base.json since 2023: 8); n_levels x n_features_per_level is the density net's input width"),
    OPT_I(NC, n_features_per_level, "n_features_per_level", "4", 2, 4, "fast mode: features per hash-grid level, 2 or 4 (tiny-cuda-nn's n_features_per_level; 16 levels x 2 is the original layout of 32 inputs)"),
    /* logging */
    OPT_I(NC, i_print, "i_print", "100", 0, BIG, "steps between printed lines (and log flushes; 0: never)"),
    OPT_I(NC, i_img, "i_img", "500", 0, BIG, "steps between validation image renders (0: never)"),
    OPT_I(NC, i_weights, "i_weights", "10000", 0, BIG, "steps between checkpoints (0: only at the end)"),
    OPT_I(NC, i_testset, "i_testset", "50000", 0, BIG, "steps between test-set renders (0: never)"),
    OPT_I(NC, i_video, "i_video", "50000", 0, BIG, "steps between render-path videos (0: never)"),
    OPT_END,
};

#undef NC

_Static_assert(sizeof nerf_config_defs / sizeof nerf_config_defs[0] <= OPT_MAXROWS + 1,
               "NerfConfig.given holds OPT_MAXROWS flags");

void nerf_config_group(NerfConfig *cfg, OptGroup *g) {
    g->title = "training configuration (nerf-pytorch keys; config file 'key = value' or --key value; "
               "\"ngp: X\": the default for model = ngp)";
    g->defs = nerf_config_defs;
    g->base = cfg;
    g->given = cfg->given;
}

int nerf_config_model_defaults(NerfConfig *cfg) {
    OptGroup g;
    nerf_config_group(cfg, &g);
    for (const OptDef *d = nerf_config_defs; d->name; d++) {
        if (!d->alt || opt_was_set(&g, 1, d->name)) continue;
        for (const char *p = d->alt; *p;) { /* "model: value; model: value" */
            const char *colon = strchr(p, ':'), *end = strchr(p, ';');
            if (!end) end = p + strlen(p);
            if (!colon || colon > end) return cn_err(CN_EINPUT, "'%s': bad per-model default '%s'", d->name, d->alt);
            while (*p == ' ') p++;
            const char *v = colon + 1;
            while (*v == ' ') v++;
            if ((size_t)(colon - p) == strlen(cfg->model) && !strncmp(p, cfg->model, (size_t)(colon - p))) {
                char val[64];
                if ((size_t)(end - v) >= sizeof val) return cn_err(CN_EINPUT, "'%s': per-model default too long", d->name);
                memcpy(val, v, (size_t)(end - v));
                val[end - v] = 0;
                int rc = opt_set_default(&g, 1, d->name, val);
                if (rc) return rc;
                break;
            }
            p = *end ? end + 1 : end;
        }
    }
    return 0;
}

void nerf_config_defaults(NerfConfig *cfg) {
    OptGroup g;
    memset(cfg, 0, sizeof *cfg);
    nerf_config_group(cfg, &g);
    opt_defaults(&g, 1);
}

int nerf_config_downscale(const NerfConfig *cfg) { return cfg->half_res && cfg->downscale == 1 ? 2 : cfg->downscale; }

// ---------------------------------------------------------------------------
// cross-field checks

static int one_of(const char *v, const char *const *names) {
    for (int i = 0; names[i]; i++)
        if (!strcmp(v, names[i])) return 1;
    return 0;
}

/* Skip indices must leave the last trunk layer feeding the heads: 0..depth-2. */
static int check_skips(const IntList *s, int depth, const char *depthkey, const char *where) {
    for (int i = 0; i < s->n; i++) {
        if (s->v[i] < 0 || s->v[i] > depth - 2)
            return cn_err(CN_EINPUT, "%s: 'skips' item %d is out of range for %s = %d (allowed 0..%d: the last layer feeds the heads)",
                          where, s->v[i], depthkey, depth, depth - 2);
        for (int j = 0; j < i; j++)
            if (s->v[j] == s->v[i]) return cn_err(CN_EINPUT, "%s: 'skips' lists layer %d twice", where, s->v[i]);
    }
    return 0;
}

int nerf_config_validate(const NerfConfig *c, const char *where) {
    static const char *const models[] = {"nerf", "ngp", NULL};
    static const char *const datasets[] = {"auto", "blender", "klevr", "transforms", "colmap", "llff", "deepvoxels", NULL};
    if (!where) where = "config";
    if (strchr(c->expname, '/') || !strcmp(c->expname, ".."))
        return cn_err(CN_EINPUT, "%s: 'expname' = '%s' must be a plain name (no '/')", where, c->expname);
    if (!one_of(c->model, models))
        return cn_err(CN_EINPUT, "%s: 'model' = '%s' is not one of nerf, ngp", where, c->model);
    static const char *const tf[] = {"auto", "True", "False", "true", "false", "1", "0", NULL};
    if (!one_of(c->unbounded, tf))
        return cn_err(CN_EINPUT, "%s: 'unbounded' = '%s' is not one of auto, True, False", where, c->unbounded);
    if (c->target_sample_batch_size > 0 && strcmp(c->model, "ngp"))
        return cn_err(CN_EINPUT, "%s: 'target_sample_batch_size' = %d applies to model = ngp only (the vanilla model trains N_rand rays a step)",
                      where, c->target_sample_batch_size);
    if (c->random_bkgd == 1 && strcmp(c->model, "ngp")) /* auto: False for the vanilla model */
        return cn_err(CN_EINPUT, "%s: 'random_bkgd' = True applies to model = ngp only", where);
    if (!(c->cone_angle == -1 || c->cone_angle >= 0))
        return cn_err(CN_EINPUT, "%s: 'cone_angle' = %g must be -1 (auto) or >= 0", where, c->cone_angle);
    if (c->n_features_per_level != 2 && c->n_features_per_level != 4)
        return cn_err(CN_EINPUT, "%s: 'n_features_per_level' = %d must be 2 or 4", where, c->n_features_per_level);
    if (c->n_levels * c->n_features_per_level % 4)
        return cn_err(CN_EINPUT, "%s: 'n_levels' x 'n_features_per_level' = %d x %d must be a multiple of 4 (the density net's input width)",
                      where, c->n_levels, c->n_features_per_level);
    if (!one_of(c->dataset_type, datasets))
        return cn_err(CN_EINPUT, "%s: 'dataset_type' = '%s' is not one of blender, klevr, transforms, colmap, auto, llff, deepvoxels",
                      where, c->dataset_type);
    if (c->spherify)
        return cn_err(CN_EINPUT, "%s: 'spherify' = True: not supported yet (LLFF scenes load forward-facing, with NDC "
                      "unless no_ndc)", where);
    if (c->i_embed != 0)
        return cn_err(CN_EINPUT, "%s: 'i_embed' = %d: clnerf implements 0 (positional encoding) only; model = ngp selects the hash grid",
                      where, c->i_embed);
    static const char *const scheds[] = {"exp", "multistep", NULL};
    if (!one_of(c->lrate_schedule, scheds))
        return cn_err(CN_EINPUT, "%s: 'lrate_schedule' = '%s' is not one of exp, multistep", where, c->lrate_schedule);
    if (!(c->lrate > 0)) return cn_err(CN_EINPUT, "%s: 'lrate' = %g must be > 0", where, c->lrate);
    if (!(c->adam_beta1 < 1)) return cn_err(CN_EINPUT, "%s: 'adam_beta1' = %g must be < 1", where, c->adam_beta1);
    if (!(c->adam_beta2 < 1)) return cn_err(CN_EINPUT, "%s: 'adam_beta2' = %g must be < 1", where, c->adam_beta2);
    if (!(c->adam_eps > 0)) return cn_err(CN_EINPUT, "%s: 'adam_eps' = %g must be > 0", where, c->adam_eps);
    int rc = check_skips(&c->skips, c->netdepth, "netdepth", where);
    if (rc) return rc;
    if (c->N_importance > 0) {
        if (c->netdepth_fine == 0)
            return cn_err(CN_EINPUT, "%s: 'N_importance' = %d needs a fine network, but 'netdepth_fine' = 0", where, c->N_importance);
        if ((rc = check_skips(&c->skips, c->netdepth_fine, "netdepth_fine", where)) != 0) return rc;
        if (c->N_samples < 3)
            return cn_err(CN_EINPUT, "%s: 'N_samples' = %d: importance sampling needs at least 3 coarse samples", where, c->N_samples);
    }
    if (c->half_res && c->downscale != 1 && c->downscale != 2)
        return cn_err(CN_EINPUT, "%s: 'half_res' means 'downscale' = 2, but 'downscale' = %d", where, c->downscale);
    if (c->precrop_iters > 0 && !(c->precrop_frac > 0))
        return cn_err(CN_EINPUT, "%s: 'precrop_frac' = %g must be > 0 when 'precrop_iters' = %d", where, c->precrop_frac, c->precrop_iters);
    return 0;
}
