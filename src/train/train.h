/* train.h - the training loop and the run directory it writes: config.txt,
 * checkpoint.json + weights/optimizer safetensors, log.csv, curve.png. Also the
 * loading of a run for render and eval. */
#ifndef CLNERF_TRAIN_H
#define CLNERF_TRAIN_H

#include "../cli/opt.h"
#include "../model/model.h"
#include "../scene/scene.h"
#include "config.h"

/* What a step hook sees (TrainOpts.step_hook): the model and scene being trained, and
 * the step just taken. */
typedef struct TrainHookInfo {
    Model *m;
    const Scene *scene;
    long step, iters;
    double loss, psnr, seconds;
    int final;            /* 1: the last call, after training, before the model is freed */
} TrainHookInfo;

typedef struct TrainOpts {
    char data[OPT_STRLEN], out[OPT_STRLEN], config[OPT_STRLEN], device[OPT_STRLEN];
    char init_weights[OPT_STRLEN];
    int iters;            /* total steps (-1: N_iters of the config) */
    double time_limit;    /* seconds of training in this invocation (0: none) */
    int resume;
    int test_views;       /* at the end: render this many test views and print their PSNR (0: none) */
    double test_every;    /* also every this many seconds of training (eval time excluded): test PSNR
                           * into RUN/test.csv and RUN/test_curve.png (0: none) */
    IntList test_steps;   /* and after these steps */
    int skip_update;      /* tests: compute gradients but do not apply them */
    /* Optional, on the training thread: after every step, and once at the end (the live
     * viewer, src/view/live.c). NULL: none. */
    void (*step_hook)(void *arg, const TrainHookInfo *info);
    void *hook_arg;
} TrainOpts;

extern const OptDef train_cli_defs[];

/* Runs `clnerf train` with parsed options; returns the exit code. */
int train_main(TrainOpts *o, NerfConfig *cfg);

/* A loaded run for render/eval: its config, scene (cameras; images when asked),
 * device and model with the newest checkpoint's weights. */
typedef struct Run Run;
struct Run {
    char dir[OPT_STRLEN];
    NerfConfig cfg;
    Scene scene;
    Clx cl;
    Model *model;
    int step;
};

/* Where a run's views come from. Their world (normalisation, box, bounds, ray
 * conventions) is always the run's training scene's: RUN/scene.json, or for runs
 * older than that file the cameras of the run's datadir. Absent images are fine
 * (rendering from poses: Camera.no_image). */
typedef struct RunSource {
    const char *data;  /* scene directory; NULL or "": the run's datadir */
    const char *poses; /* a pose file instead of a directory (scene_load_poses), or NULL */
    int split;         /* with poses: the split taken from the file */
    int downscale;     /* 0: the run's */
    int every, max_views; /* > 0: the pixels of every K-th camera of a split, at most this many (the
                             views a render takes; SceneOpts.pick_every, pick_max) */
} RunSource;
#define RUN_SCENE_JSON "scene.json"

/* images_mask: load the pixels of these splits (bit 1<<SPLIT_*; -1 all; 0 cameras only).
 * src may be NULL (the run's own scene). */
int run_open(Run *r, const char *dir, const RunSource *src, const char *device, int images_mask);
void run_close(Run *r);

/* The scene options a config implies (white_bkgd, downscale / half_res, dataset_type). */
void scene_opts_from_config(SceneOpts *so, const NerfConfig *cfg);

#endif
