/* config.h - the training configuration: nerf-pytorch's option names, in one
 * option table (config.c) used for config files, --KEY VALUE overrides, --help,
 * validation and the run directory's effective config. */
#ifndef CLNERF_CONFIG_H
#define CLNERF_CONFIG_H

#include "../cli/opt.h"

typedef struct NerfConfig {
    /* nerf-pytorch keys */
    char expname[OPT_STRLEN], basedir[OPT_STRLEN], datadir[OPT_STRLEN], dataset_type[OPT_STRLEN];
    int netdepth, netwidth, netdepth_fine, netwidth_fine;
    int N_rand;
    double lrate;
    int lrate_decay;
    char lrate_schedule[OPT_STRLEN]; /* "exp" (nerf-pytorch) or "multistep" (nerfacc) */
    int lrate_warmup;         /* linear warm-up steps from 0.01 lrate */
    int chunk, netchunk;
    int no_batching, no_reload;
    char ft_path[OPT_STRLEN];
    int N_samples, N_importance;
    double perturb;
    int use_viewdirs, i_embed, multires, multires_views;
    double raw_noise_std;
    int render_only, render_test;
    int render_factor;
    int precrop_iters;
    double precrop_frac;
    int testskip;
    int white_bkgd, half_res, lindisp, spherify, llffhold, no_ndc;
    char shape[OPT_STRLEN];
    int factor;
    int i_print, i_img, i_weights, i_testset, i_video;
    IntList skips;            /* not a nerf-pytorch flag (it hard-codes [4]); the seed varies it */
    /* clnerf keys */
    char model[OPT_STRLEN];   /* "nerf" (vanilla) or "ngp" (fast mode) */
    char unbounded[OPT_STRLEN]; /* fast mode: "auto", "True" or "False" (scene contraction) */
    double cone_angle;        /* fast mode: exponential stepping; -1 auto */
    int target_sample_batch_size; /* fast mode: rays per step adapt to train about this many samples (0: N_rand) */
    int random_bkgd;          /* fast mode: a random background colour per training ray (images with alpha);
                               * -1 auto until train_main resolves it (config.txt holds 0 or 1) */
    int pixel_offset;         /* rays through pixel centres (+0.5, 1) or corners (0); -1 auto until train_main
                               * resolves it: 1 for the fast mode, else the dataset's convention; -2 (a run's
                               * config.txt from before the key): the dataset's convention */
    double render_early_stop_eps; /* fast mode: rendering stops a ray below this transmittance */
    double render_min_weight;     /* fast mode: rendered samples of a smaller weight skip the colour net */
    int render_rounds_samples;    /* fast mode: renders in rounds from this many live samples a ray */
    int render_samples;       /* fast mode: rendering stretches steps to about this many samples a ray (0: never) */
    int n_levels;             /* fast mode: hash-grid levels (tiny-cuda-nn's name) */
    int n_features_per_level; /* fast mode: features per level, 2 or 4 (tiny-cuda-nn's name) */
    int N_iters;              /* nerf-pytorch's hard-coded 200000 + 1 as a key */
    int downscale;            /* integer area-filter factor (half_res is downscale 2) */
    int skip_missing;         /* drop frames whose image is missing (else an error) */
    double adam_beta1, adam_beta2, adam_eps;
    int seed;
    /* which keys were given (command line, config file, a run's config.txt) rather than
     * left at their default: one flag per nerf_config_defs row, filled by the parsers
     * (opt_set), cleared by nerf_config_defaults; what nerf_config_model_defaults reads */
    unsigned char given[OPT_MAXROWS];
} NerfConfig;

/* The option rows (terminated), and a group for opt_* functions. */
extern const OptDef nerf_config_defs[];
void nerf_config_group(NerfConfig *cfg, OptGroup *g);
void nerf_config_defaults(NerfConfig *cfg);
/* The keys not given take the chosen model's default where it has its own (a row's
 * OptDef.alt, "ngp: 1e-2": lrate, lrate_decay, adam_beta2, adam_eps for model = ngp,
 * instant-ngp's); a given key keeps its value, even one equal to the vanilla default.
 * Called once every source is parsed (train: before the config is validated and written
 * to the run's config.txt, which then holds the resolved values). 0, or CN_EINPUT for
 * an unreadable alt text (a table error). */
int nerf_config_model_defaults(NerfConfig *cfg);
/* Cross-field checks (skip index beyond depth, N_importance with no fine net, ...):
 * 0 or CN_EINPUT naming the key. `where` names the source. */
int nerf_config_validate(const NerfConfig *cfg, const char *where);
/* The image downscale factor to load with: 2 when half_res is set (and downscale is
 * left at 1), else downscale. */
int nerf_config_downscale(const NerfConfig *cfg);

#endif
