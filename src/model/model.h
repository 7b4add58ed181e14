/* model.h - the interface every model (vanilla NeRF: nerf.c; fast mode: ngp.c)
 * gives the training loop, the renderer, checkpoints and bench. A model owns one
 * flat parameter buffer with its gradients and Adam moments in the same layout;
 * `tensors` names slices of it (nerf-pytorch names for the vanilla model), which
 * is what checkpoints and --init-weights read and write. */
#ifndef CLNERF_MODEL_H
#define CLNERF_MODEL_H

#include "../cl/clx.h"
#include "../scene/scene.h"
#include "../train/config.h"

struct View;

typedef struct ModelTensor {
    char name[96];
    int ndim;
    int shape[4];
    size_t off;  /* offset in floats into the parameter buffer */
    size_t n;    /* element count */
} ModelTensor;

/* A batch of rays on the device (R rays): origins, directions (scene convention),
 * unit view directions, bounds, and for training the target colours (R x 3). */
typedef struct RayBatch {
    int R;
    cl_mem o, d, vd, near, far;
    cl_mem target; /* NULL when rendering */
    cl_mem alpha;  /* training, images with alpha and random_bkgd: R opacities (target composited on
                    * white_bkgd's colour); else NULL */
} RayBatch;

/* Per-ray outputs (device buffers of R, or R*3 for rgb); the *0 ones are the coarse
 * network's (NULL when the model has none). */
typedef struct RenderOut {
    cl_mem rgb, depth, acc, disp;
    cl_mem rgb0, depth0, acc0, disp0;
} RenderOut;

typedef struct StepStats {
    float loss;      /* total loss (coarse + fine) */
    float mse;       /* fine (final) MSE, for train PSNR */
    float mse0;      /* coarse MSE (0 if none) */
    double flops;    /* model FLOPs of this step (for utilisation) */
    long samples;    /* samples evaluated */
    long rays_used;  /* fast mode: rays trained (those within the sample budget) */
    long samples_used; /* fast mode: their samples through the whole network */
} StepStats;

typedef struct Model {
    const char *type;      /* "nerf" or "ngp" */
    Clx *c;
    NerfConfig cfg;        /* copy */
    int ntensors;
    ModelTensor *tensors;
    size_t nparams;
    cl_mem params, grads, adam_m, adam_v;
    int adam_t;            /* Adam steps taken */
    int skip_update;       /* tests and bench: train_step leaves the gradients in grads, no Adam */
    /* Data parallel (src/mpi): the batch given to train_step is rays [shard_base, shard_base + R)
     * of a step's shard_total (0: the batch is the whole step's), so that the loss is a mean
     * over shard_total rays and random numbers follow the rays' places in the whole batch.
     * A batch may only be split at multiples of shard_unit (0: anywhere), which the model
     * sets (vanilla: its chunk of rays, each of which draws its own random numbers; the fast
     * mode reads neither field: each rank's share is a batch of its own, see src/train/train.c). */
    int shard_unit, shard_base, shard_total;
    /* Rays per render call that the model renders fastest in (what render_view's callers
     * batch by when not told: vanilla 4096, its samples' activations take the memory;
     * the fast mode 32768, its rounds of marching then fill the sample budget, with
     * fewer, larger rounds: a trained lego view 10 % faster than in batches of 4096).
     * The pixels do not depend on it. */
    int render_rays;
    /* What train_step does last unless skip_update: Adam with lr on grads (then zeroed).
     * NULL: the model cannot be updated apart from train_step. */
    void (*update)(struct Model *m, double lr);
    void *impl;
    /* One training step on a batch: forward, loss, backward, Adam with lr. */
    int (*train_step)(struct Model *m, const RayBatch *b, int step, double lr, StepStats *st);
    /* Eval-mode render (no perturb, no noise, deterministic pdf), chunked by cfg.chunk;
     * out buffers are allocated by the caller with R (or R*3) floats; rgb is required,
     * the others may be NULL (not wanted). */
    void (*render)(struct Model *m, const RayBatch *b, RenderOut *out);
    /* Optional: renders camera `cam` of s whole (a model that rasterizes views rather than
     * marching rays: the splats, src/splat/splat_model.c); render_view and the viewer call it
     * instead of batching rays through `render`, which such a model leaves NULL. Fills every
     * plane of the View (see src/render/render.h); 0 or an error code with a recorded message. */
    int (*render_view)(struct Model *m, const Scene *s, int cam, struct View *v);
    /* Optional: per-step scene-dependent state (occupancy grid...) saved with checkpoints
     * as extra tensors: the model lists them in tensors with names starting "state.". */
    void (*destroy)(struct Model *m);
} Model;

/* Creates the model given by cfg->model ("nerf" or "ngp") with seeded init.
 * Returns NULL with a recorded error (CN_EINPUT for a bad architecture). */
Model *model_create(Clx *c, const NerfConfig *cfg, const Scene *s);
void model_destroy(Model *m);
const ModelTensor *model_tensor(const Model *m, const char *name);

/* Constructors (model.c dispatches on cfg->model). */
Model *nerf_model_create(Clx *c, const NerfConfig *cfg, const Scene *s);
Model *ngp_model_create(Clx *c, const NerfConfig *cfg, const Scene *s);

/* Helpers for implementations: allocate the parameters (zeroed) after the tensor
 * table is filled. */
void model_alloc_params(Model *m);

/* The gradient and Adam's moments (zeroed), allocated at their first need: a model
 * that only renders (render, eval) holds the parameters alone (a fast-mode model:
 * 3 x 52.6 MB less to allocate and zero-fill). Every train_step and update calls it,
 * and so must anything else that reads or writes grads, adam_m or adam_v. */
void model_train_bufs(Model *m);

#endif

/* Weights as safetensors with the model's tensor names (nerf-pytorch's for the
 * vanilla model). Loading checks every name and shape: a missing tensor or another
 * architecture is CN_EINPUT naming the tensor and both shapes. "state." tensors
 * are optional on load. */
int model_load_weights(Model *m, const char *path);
/* Host copy of the parameters (nparams floats, malloc'd). */
float *model_download(Model *m, cl_mem which);
/* Uploads host tensors by name from an open safetensors file into `which`
 * (params, adam_m or adam_v); `suffix` is appended to each name (".exp_avg"). */
typedef struct St St;
int model_upload_from(Model *m, const St *st, const char *file, const char *suffix, cl_mem which);
