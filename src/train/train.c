/* train.c - `clnerf train`: the loop (rays -> model step -> Adam), the run
 * directory, checkpoints every i_weights steps, at the end and on SIGINT/SIGTERM,
 * resume, progress, the CSV log and the curve plot; and run_open for render/eval. */
#define _POSIX_C_SOURCE 200809L
#include "train.h"

#include <assert.h>
#include <math.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "../mpi/par.h"
#include "../scene/rays.h"
#include "../scene/synth.h"
#include "../util/util.h"
#include "../model/ngp_ops.h"
#include "../model/ops.h"
#include "batch.h"
#include "checkpoint.h"
#include "plot.h"
#include "progress.h"
#include "runlock.h"

#define TO TrainOpts
const OptDef train_cli_defs[] = {
    OPT_S(TO, data, "data", "", "scene directory (Blender, KLEVR or transforms.json); none: the built-in scene"),
    OPT_S(TO, out, "out", "", "run directory (default: basedir/expname)"),
    OPT_S(TO, config, "config", "", "config file in nerf-pytorch's key = value format"),
    OPT_S(TO, device, "device", "auto", "OpenCL device: auto, cpu, gpu, accelerator, P:D, N or part of a name"),
    OPT_S(TO, init_weights, "init-weights", "", "start from these weights (safetensors with the model's tensor names)"),
    OPT_I(TO, iters, "iters", "-1", -1, 1e9, "total gradient steps (-1: N_iters; 0: only write the run); with --resume, the step to reach"),
    OPT_F(TO, time_limit, "time-limit", "0", 0, 1e9, "stop after this many seconds of training (0: no limit)"),
    OPT_B(TO, resume, "resume", "false", "continue the run in --out from its newest checkpoint"),
    OPT_I(TO, test_views, "test-views", "0", 0, 100000, "at the end, render this many test views and print their PSNR"),
    OPT_F(TO, test_every, "test-every", "0", 0, 1e9,
          "also every this many seconds of training (eval time not counted): test PSNR of --test-views views "
          "(25 if unset) into RUN/test.csv and RUN/test_curve.png"),
    OPT_L(TO, test_steps, "test-steps", "", 1, 1000000000,
          "also after these steps, e.g. 1000,2000,5000 (as --test-every: RUN/test.csv)"),
    OPT_END,
};

static volatile sig_atomic_t g_stop;
static void on_signal(int sig) { g_stop = sig; }

void scene_opts_from_config(SceneOpts *so, const NerfConfig *cfg) {
    scene_opts_default(so);
    so->white_bkgd = cfg->white_bkgd;
    so->skip_missing = cfg->skip_missing;
    so->downscale = cfg->downscale > 1 ? cfg->downscale : (cfg->half_res ? 2 : 1);
    so->pixel_offset = cfg->pixel_offset >= 0 ? cfg->pixel_offset : -1;
    if (!strcmp(cfg->dataset_type, "blender") || !strcmp(cfg->dataset_type, "klevr") ||
        !strcmp(cfg->dataset_type, "transforms") || !strcmp(cfg->dataset_type, "colmap"))
        so->dataset_type = cfg->dataset_type;
    else /* auto, and nerf-pytorch's default "llff" (detected by its poses_bounds.npy) */
        so->dataset_type = "auto";
    /* an LLFF scene takes nerf-pytorch's llff keys: factor (images_K) unless downscale or
     * half_res says otherwise, llffhold, no_ndc */
    const char *fmt = strcmp(so->dataset_type, "auto") ? so->dataset_type : scene_detect(cfg->datadir);
    if (fmt && !strcmp(fmt, "llff")) {
        if (cfg->downscale <= 1 && !cfg->half_res) so->downscale = cfg->factor;
        so->test_every = cfg->llffhold;
        so->no_ndc = cfg->no_ndc;
    }
}

// ----------------------------------------------------------------------------
// checkpoints of a model

typedef struct HostState {
    float *p, *m, *v;
    CkptTensor *t;
} HostState;

/* The host side of a checkpoint: the parameters, and Adam's moments when optim. */
static void host_state(Model *m, HostState *h, int download, int optim) {
    h->p = download ? model_download(m, m->params) : cn_calloc(m->nparams, sizeof(float));
    h->m = h->v = NULL;
    if (optim) {
        model_train_bufs(m);
        h->m = download ? model_download(m, m->adam_m) : cn_calloc(m->nparams, sizeof(float));
        h->v = download ? model_download(m, m->adam_v) : cn_calloc(m->nparams, sizeof(float));
    }
    h->t = cn_calloc((size_t)m->ntensors, sizeof *h->t);
    for (int i = 0; i < m->ntensors; i++) {
        const ModelTensor *T = &m->tensors[i];
        CkptTensor *c = &h->t[i];
        c->name = T->name;
        c->ndim = T->ndim;
        for (int k = 0; k < T->ndim; k++) c->shape[k] = T->shape[k];
        c->data = h->p + T->off;
        c->exp_avg = h->m ? h->m + T->off : NULL;
        c->exp_avg_sq = h->v ? h->v + T->off : NULL;
    }
}

static void host_state_free(HostState *h) {
    free(h->p); free(h->m); free(h->v); free(h->t);
}

static int save_model(const char *dir, Model *m, long step, double seconds, double loss, double psnr, long rays) {
    HostState h;
    host_state(m, &h, 1, 1);
    CkptState s;
    memset(&s, 0, sizeof s);
    s.step = step;
    snprintf(s.model, sizeof s.model, "%s", m->type);
    s.seed = (uint32_t)m->cfg.seed;
    s.rng[0] = (uint64_t)m->adam_t; /* the counter RNG has no state beyond (seed, step); keep Adam's t */
    s.seconds = seconds;
    s.loss = loss;
    s.psnr = psnr;
    s.rays = rays;
    int rc = ckpt_save(dir, &s, &m->cfg, h.t, m->ntensors);
    host_state_free(&h);
    return rc;
}

/* The checkpoint's weights, and its optimizer state when optim (resuming: a render
 * needs the weights alone, and skips reading the moments, twice the weights' bytes). */
static int load_model(const char *dir, Model *m, CkptState *s, int optim) {
    HostState h;
    host_state(m, &h, 0, optim);
    int rc = ckpt_load(dir, s, h.t, m->ntensors);
    if (rc == 0) {
        size_t bytes = m->nparams * sizeof(float);
        clx_write(m->c, m->params, h.p, bytes);
        if (optim) {
            clx_write(m->c, m->adam_m, h.m, bytes);
            clx_write(m->c, m->adam_v, h.v, bytes);
        }
        m->adam_t = (int)s->rng[0];
    }
    host_state_free(&h);
    return rc;
}

// ----------------------------------------------------------------------------
// scene

static int resolve_data(const TrainOpts *o, const NerfConfig *cfg, char *dir, size_t n) {
    if (o->data[0]) {
        snprintf(dir, n, "%s", o->data);
        return 0;
    }
    if (cfg->datadir[0] && cn_is_dir(cfg->datadir)) {
        snprintf(dir, n, "%s", cfg->datadir);
        return 0;
    }
    printf("no --data given: training on the built-in synthetic scene\n");
    return synth_default_scene(dir, n);
}

static double test_psnr(Model *m, Batcher *bt, const Scene *s, int nviews, int *counted);
/* The test views the test log and the last test PSNR score: --test-views, else 25. */
static int test_view_count(const TrainOpts *o) { return o->test_views > 0 ? o->test_views : 25; }

/* CPU seconds of this process (all its threads: PoCL's workers too). */
static double cpu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

// ----------------------------------------------------------------------------
// data parallel (mpirun -n K clnerf train; src/mpi/par.h): every rank draws the whole
// step's ray ids from the seed, trains its share of them (whole chunks of the model's
// shard_unit, so every ray keeps its random numbers), the gradients are summed in rank
// order on rank 0 and sent back, and every rank applies the same Adam step. Rank 0 owns
// the run directory: config, checkpoints, logs, progress.

/* What every rank must agree on: the effective config (but datadir, which may be
 * another path on another host) and the scene (cameras, bounds, pixels). */
static uint64_t config_sum(const NerfConfig *cfg) {
    NerfConfig c = *cfg;
    c.datadir[0] = 0;
    OptGroup g;
    nerf_config_group(&c, &g);
    char *text = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&text, &len);
    if (!f) return 0;
    opt_print(f, &g, 1);
    fclose(f);
    uint64_t h = par_hash(PAR_HASH_INIT, text, len);
    free(text);
    return h;
}

static uint64_t scene_sum(const Scene *s) {
    uint64_t h = par_hash(PAR_HASH_INIT, &s->ncam, sizeof s->ncam);
    h = par_hash(h, s->box_min, sizeof s->box_min);
    h = par_hash(h, s->box_max, sizeof s->box_max);
    for (int i = 0; i < s->ncam; i++) {
        const Camera *c = &s->cams[i];
        int iv[4] = {c->split, c->w, c->h, c->dist_model};
        float fv[4] = {c->fx, c->fy, c->cx, c->cy}, nf[2] = {c->near, c->far};
        h = par_hash(h, iv, sizeof iv);
        h = par_hash(h, fv, sizeof fv);
        h = par_hash(h, c->c2w, sizeof c->c2w);
        h = par_hash(h, nf, sizeof nf);
        h = par_hash(h, c->dist, sizeof c->dist);
        if (c->rgb) h = par_hash(h, c->rgb, (size_t)c->w * c->h * 3 * sizeof(float));
    }
    return h;
}

/* This rank's rays [lo, hi) of a step's N_rand: whole shard_units, shared out in rank order. */
static void shard_of(const Model *m, int nrand, long *lo, long *hi) {
    int K = par_size();
    if (K <= 1) { *lo = 0; *hi = nrand; return; }
    long unit = m->shard_unit > 0 ? m->shard_unit : 1, units = (nrand + unit - 1) / unit, a, b;
    par_share(units, par_rank(), K, &a, &b);
    *lo = a * unit < nrand ? a * unit : nrand;
    *hi = b * unit < nrand ? b * unit : nrand;
}

#define TRAIN_MAX_RAYS (1L << 18)

/* The learning rate of step i (0-based): lrate_schedule with lrate_warmup. */
static double train_lr(const NerfConfig *cfg, long i) {
    if (!strcmp(cfg->lrate_schedule, "multistep")) return cfg->lrate * lr_multistep_factor(cfg->lrate_warmup, cfg->N_iters, i);
    return lr_schedule(cfg->lrate, cfg->lrate_decay, (int)i) * lr_warmup_factor(cfg->lrate_warmup, i);
}

/* The next step's rays (instant-ngp's batch sizing): this step's rays_used (those that fit
 * the sample budget) scaled by target / their samples, up to a multiple of 256, in
 * [256, max_rays]. Every rank computes it from the same (summed) figures. */
static long next_rays(long rays_used, long samples_used, long target, long max_rays) {
    double r = samples_used > 0 ? (double)rays_used * (double)target / (double)samples_used : (double)max_rays;
    long n = r >= (double)max_rays ? max_rays : ((long)ceil(r) + 255) / 256 * 256;
    if (n < 256) n = 256;
    return n < max_rays ? n : max_rays;
}

/* Rank 0's parameters, Adam moments and step count to every rank. */
static int bcast_model(Model *m) {
    if (par_size() <= 1) return 0;
    model_train_bufs(m);
    cl_mem bufs[3] = {m->params, m->adam_m, m->adam_v};
    float *h = cn_malloc(m->nparams * sizeof(float) + 1);
    int rc = 0;
    for (int i = 0; i < 3 && !rc; i++) {
        if (par_rank() == 0) clx_read(m->c, bufs[i], h, m->nparams * sizeof(float));
        if ((rc = par_bcast(h, m->nparams * sizeof(float), "the model's start")) == 0 && par_rank() != 0)
            clx_write(m->c, bufs[i], h, m->nparams * sizeof(float));
    }
    free(h);
    if (!rc) rc = par_bcast(&m->adam_t, sizeof m->adam_t, "the model's start");
    return rc;
}

/* After a train_step with skip_update: the gradients summed over the ranks (in rank
 * order), the stats summed, then the Adam step.
 * Vanilla: each rank's gradient is already its share of the batch mean (shard_total), the
 * sum is dense. Fast mode: each rank trained its share of the rays as a batch of its own
 * (mean over the Rk rays that fit its budget / K), so its gradient is weighted by Rk / sum R
 * first: the sum is then the gradient of the mean over all the rays trained; the hash
 * table's gradient is mostly zeros, so only its non-zero entries travel. */
static int dp_reduce(Model *m, float *g, StepStats *st, double lr) {
    size_t bytes = m->nparams * sizeof(float);
    int ngp = !strcmp(m->type, "ngp"), rc;
    model_train_bufs(m);
    clx_read(m->c, m->grads, g, bytes);
    if (ngp) {
        double rays = ngp_profile(m)->rays, s[5] = {rays, rays * st->mse, (double)st->samples_used, st->flops, (double)st->samples};
        if ((rc = par_sum_doubles(s, 5, "the loss sum")) != 0) return rc;
        float w = (float)(rays / s[0]);
        for (size_t i = 0; i < m->nparams; i++) g[i] *= w;
        if ((rc = par_sum_sparse(g, m->nparams, "the gradient sum")) != 0) return rc;
        st->mse = st->loss = (float)(s[1] / s[0]); st->mse0 = 0; st->flops = s[3]; st->samples = (long)s[4];
        st->rays_used = (long)s[0]; st->samples_used = (long)s[2];
    } else {
        if ((rc = par_sum_floats(g, m->nparams, "the gradient sum")) != 0) return rc;
        double s[5] = {st->loss, st->mse, st->mse0, st->flops, (double)st->samples};
        if ((rc = par_sum_doubles(s, 5, "the loss sum")) != 0) return rc;
        st->loss = (float)s[0]; st->mse = (float)s[1]; st->mse0 = (float)s[2]; st->flops = s[3]; st->samples = (long)s[4];
    }
    clx_write(m->c, m->grads, g, bytes);
    m->update(m, lr);
    return 0;
}

/* The model; with K ranks, the fast mode's sample budget is shared out too (budget / K
 * each), so the job trains about the samples of one rank's step. */
static Model *dp_model_create(Clx *c, const NerfConfig *cfg, const Scene *s) {
    int K = par_size();
    if (K <= 1 || strcmp(cfg->model, "ngp")) return model_create(c, cfg, s);
    NgpHyper h;
    ngp_hyper_config(&h, cfg, s);
    h.budget = h.budget / K > 1 ? h.budget / K : 1;
    return ngp_model_create_ex(c, cfg, s, &h);
}

// ----------------------------------------------------------------------------
// test PSNR during training (--test-every): RUN/test.csv "seconds,step,test_psnr,views"
// (rewritten atomically at each point) and RUN/test_curve.png

#define TESTLOG_MAX 4096

typedef struct TestLog {
    int active;           /* --test-every or --test-steps */
    double every, next;   /* seconds of training between points (0: none); the next mark */
    IntList at;           /* --test-steps */
    int views;
    const Scene *s;
    Batcher bt;
    char csv[2 * OPT_STRLEN + 32], png[2 * OPT_STRLEN + 32];
    int n;
    double sec[TESTLOG_MAX], psnr[TESTLOG_MAX];
    long step[TESTLOG_MAX];
    int nviews[TESTLOG_MAX];
} TestLog;

static int testlog_write(FILE *f, void *arg) {
    const TestLog *t = arg;
    fprintf(f, "seconds,step,test_psnr,views\n");
    for (int i = 0; i < t->n; i++) fprintf(f, "%.3f,%ld,%.4f,%d\n", t->sec[i], t->step[i], t->psnr[i], t->nviews[i]);
    return ferror(f) ? -1 : 0;
}

/* Rays per render call for the test views: the model's render_rays, at most the
 * config's chunk (its memory bound). */
static int test_batch(const Model *m, const NerfConfig *cfg) {
    return cfg->chunk < m->render_rays ? cfg->chunk : m->render_rays;
}

/* every = 0 (nothing to do) unless --test-every and a test split; on resume, the
 * points already in RUN/test.csv are kept. */
static void testlog_open(TestLog *t, const char *run, const TrainOpts *o, Clx *c, const Scene *s, double trained_s,
                         int resumed, int rays) {
    memset(t, 0, sizeof *t);
    if (!(o->test_every > 0 || o->test_steps.n > 0) || s->count[SPLIT_TEST] == 0) return;
    t->active = 1;
    t->at = o->test_steps;
    t->every = o->test_every;
    t->views = test_view_count(o);
    t->s = s;
    t->next = (floor(trained_s / t->every + 1e-9) + 1) * t->every;
    snprintf(t->csv, sizeof t->csv, "%s/test.csv", run);
    snprintf(t->png, sizeof t->png, "%s/test_curve.png", run);
    batcher_init(&t->bt, c, s, rays, 0, SPLIT_TEST);
    if (!resumed) return;
    FILE *f = fopen(t->csv, "r");
    if (!f) return;
    char line[256];
    while (t->n < TESTLOG_MAX && fgets(line, sizeof line, f)) {
        double sec, p;
        long st;
        int nv;
        if (sscanf(line, "%lf,%ld,%lf,%d", &sec, &st, &p, &nv) == 4 && sec <= trained_s + 0.01) {
            t->sec[t->n] = sec; t->step[t->n] = st; t->psnr[t->n] = p; t->nviews[t->n] = nv;
            t->n++;
        }
    }
    fclose(f);
}

/* Scores the test views now (at sec seconds of training), records and reports it. */
static void testlog_point(TestLog *t, Model *m, long step, double sec, Progress *pg) {
    int counted = 0;
    double p = test_psnr(m, &t->bt, t->s, t->views, &counted);
    if (pg) progress_note(pg, "test PSNR over %d views at %.0f s (step %ld): %.2f dB", counted, sec, step, p);
    else printf("test PSNR over %d views: %.2f dB (at %.0f s of training, step %ld)\n", counted, p, sec, step);
    while (t->every > 0 && t->next <= sec + 1e-9) t->next += t->every;
    if (t->n == TESTLOG_MAX) return;
    t->sec[t->n] = sec; t->step[t->n] = step; t->psnr[t->n] = p; t->nviews[t->n] = counted;
    t->n++;
    if (cn_write_atomic_fn(t->csv, testlog_write, t) != 0) { cn_report(); return; }
    long xs[TESTLOG_MAX];
    for (int i = 0; i < t->n; i++) xs[i] = lround(t->sec[i]);
    if (plot_series(t->png, xs, t->psnr, t->n, "TEST PSNR (dB)", "SECONDS OF TRAINING") != 0) cn_report();
}

/* Whether step (steps completed) is one of --test-steps. */
static int testlog_step_due(const TestLog *t, long step) {
    for (int i = 0; i < t->at.n; i++)
        if (t->at.v[i] == step) return 1;
    return 0;
}

static void testlog_close(TestLog *t) {
    if (t->active) batcher_free(&t->bt);
}

// ----------------------------------------------------------------------------
// the loop

static int train_run(TrainOpts *o, NerfConfig *cfg, const char *run);

int train_main(TrainOpts *o, NerfConfig *cfg) {
    int rc = nerf_config_validate(cfg, "config");
    if (rc) { cn_report(); return rc; }
    char run[2 * OPT_STRLEN + 8];
    if (o->out[0]) snprintf(run, sizeof run, "%s", o->out);
    else snprintf(run, sizeof run, "%s/%s", cfg->basedir, cfg->expname[0] ? cfg->expname : "clnerf");
    /* one writer per run directory: rank 0 holds RUN/.lock before it reads or writes the
     * run, until it is done (a second writer is refused here, having written nothing) */
    if ((rc = runlock_take_job(run)) != 0) return rc;
    rc = train_run(o, cfg, run);
    runlock_release_job(run);
    return rc;
}

static int train_run(TrainOpts *o, NerfConfig *cfg, const char *run) {
    int rc;
    const int K = par_size(), root = par_rank() == 0;
    int have_ckpt = root ? ckpt_exists(run) : 0; /* rank 0 owns the run directory */
    if ((rc = par_bcast(&have_ckpt, sizeof have_ckpt, "the start")) != 0) { cn_report(); return rc; }
    if (have_ckpt && !o->resume) {
        cn_err(CN_EINPUT, "%s: already holds a checkpoint: continue it with --resume, or choose another --out", run);
        if (root) cn_report();
        return CN_EINPUT;
    }

    char data[OPT_STRLEN];
    if ((rc = resolve_data(o, cfg, data, sizeof data)) != 0) { cn_report(); return rc; }
    snprintf(cfg->datadir, sizeof cfg->datadir, "%s", data);

    Scene scene;
    SceneOpts so;
    /* pixel_offset = auto: pixel centres for the fast mode (as instant-ngp and nerfacc
     * trace them), else the dataset's convention; config.txt holds the resolved value */
    if (cfg->pixel_offset == -1 && !strcmp(cfg->model, "ngp")) cfg->pixel_offset = 1;
    scene_opts_from_config(&so, cfg);
    /* the pixels training uses: the train split's, and of the test split the views that the
     * test log or the last test PSNR scores (test_psnr's choice: test_views, 25 by
     * default, spread over the split); the val split's none (lego_400: 125 images decoded
     * of 400; the others' headers are read) */
    int want_test = o->test_every > 0 || o->test_steps.n > 0 || o->test_views > 0;
    so.splits_mask = (1 << SPLIT_TRAIN) | (want_test ? 1 << SPLIT_TEST : 0);
    so.pick_split = SPLIT_TEST;
    so.pick_views = test_view_count(o);
    so.probe_rest = 1; /* a broken image of any split still stops the run here, not at eval */
    double t0 = cn_now();
    rc = scene_load(&scene, data, &so);
    if (!rc) cfg->pixel_offset = scene.pixel_offset;
    if (rc) cn_report();
    if (K > 1 && (rc = par_max_int(rc, "the scene load")) != 0) {
        if (!cn_errmsg()[0]) fprintf(stderr, "clnerf: rank %d: stopping: another rank could not load the scene\n", par_rank());
        else scene_free(&scene);
        return rc;
    }
    if (rc) return rc;
    if (K > 1) { /* every rank must train the same thing */
        if ((rc = par_check_same(config_sum(cfg), "effective config")) != 0 ||
            (rc = par_check_same(scene_sum(&scene), "scene (cameras and images)")) != 0) {
            cn_report();
            scene_free(&scene);
            return rc;
        }
    }
    if (scene.count[SPLIT_TRAIN] == 0) {
        cn_err(CN_EINPUT, "%s: the scene has no train split", data);
        cn_report();
        scene_free(&scene);
        return CN_EINPUT;
    }
    printf("scene %s (%s): %d train / %d val / %d test views, %dx%d, loaded in %.1f s\n", data, scene.format,
           scene.count[SPLIT_TRAIN], scene.count[SPLIT_VAL], scene.count[SPLIT_TEST], scene.cams[0].w,
           scene.cams[0].h, cn_now() - t0);

    if (!strcmp(cfg->model, "ngp")) { /* resolved once, so the run's config.txt says what was trained */
        int ub = ngp_unbounded(cfg, &scene);
        snprintf(cfg->unbounded, sizeof cfg->unbounded, "%s", ub ? "True" : "False");
        if (ub) {
            int grew = scene_box_fit_cameras(&scene);
            printf("unbounded scene: the space outside the box [%g %g %g]..[%g %g %g]%s is contracted "
                   "(unbounded = True, cone_angle %s)\n", scene.box_min[0], scene.box_min[1], scene.box_min[2],
                   scene.box_max[0], scene.box_max[1], scene.box_max[2], grew ? " (grown to hold the cameras)" : "",
                   cfg->cone_angle < 0 ? "1/256" : "as set");
        }
        /* instant-ngp's exponential stepping where space is large: unbounded scenes and
         * boxes of aabb_scale > 1 (nerf-reference.md: cone angle 1/256 when aabb_scale > 1);
         * resolved here, so config.txt holds the value trained (a run whose config.txt
         * says -1, from before, renders as it was trained: 1/256 only if unbounded) */
        if (cfg->cone_angle < 0) cfg->cone_angle = ub || scene.aabb_scale > 1 ? 1.0 / 256 : 0.0;
    }
    /* random_bkgd = auto: instant-ngp's random backgrounds for the fast mode on images with
     * alpha; resolved here, so config.txt (what --resume and render read) holds True or False */
    const int rb_auto = cfg->random_bkgd < 0;
    if (rb_auto) cfg->random_bkgd = !strcmp(cfg->model, "ngp") && batch_scene_has_alpha(&scene, SPLIT_TRAIN);
    Clx cl;
    if ((rc = clx_open(&cl, o->device)) != 0) { cn_report(); scene_free(&scene); return rc; }
    printf("device %d:%d %s (%s)\n", cl.pidx, cl.didx, cl.name, cl.platform_name);
    if (K > 1) printf("data parallel: %d ranks (rank 0 shown), each on its own device\n", K);

    Model *m = dp_model_create(&cl, cfg, &scene);
    if (!m) { cn_report(); clx_close(&cl); scene_free(&scene); return CN_EINPUT; }
    if (K > 1 && !m->update) {
        cn_err(CN_EINPUT, "mpirun: the %s model cannot be trained data-parallel (no update hook)", m->type);
        if (root) cn_report();
        model_destroy(m); clx_close(&cl); scene_free(&scene);
        return CN_EINPUT;
    }
    long start = 0, rays = cfg->N_rand; /* rays: this step's (they adapt with target_sample_batch_size) */
    double trained_s = 0;
    /* instant-ngp's batch sizing: after each step, rays = rays trained x target / their samples,
     * in multiples of 256, at most 2^18 (or N_rand if larger) */
    const int adapt = !strcmp(m->type, "ngp") && cfg->target_sample_batch_size > 0;
    const long max_rays = adapt && cfg->N_rand < TRAIN_MAX_RAYS ? TRAIN_MAX_RAYS : cfg->N_rand;
    if (!root) {
    } else if (o->resume && have_ckpt) {
        CkptState s;
        if ((rc = load_model(run, m, &s, 1)) == 0) {
            start = s.step;
            trained_s = s.seconds;
            if (adapt && s.rays > 0) rays = s.rays < max_rays ? s.rays : max_rays;
            printf("resumed %s at step %ld (%.0f s trained)\n", run, start, trained_s);
        }
    } else if (o->init_weights[0]) {
        if ((rc = model_load_weights(m, o->init_weights)) == 0) printf("initial weights from %s\n", o->init_weights);
    }
    if (K > 1) { /* rank 0's start (checkpoint, init weights) to every rank */
        if (rc) cn_report();
        if ((rc = par_max_int(rc, "the start")) != 0) goto fail;
        if ((rc = par_bcast(&start, sizeof start, "the start")) != 0 || (rc = par_bcast(&trained_s, sizeof trained_s, "the start")) != 0 ||
            (rc = par_bcast(&rays, sizeof rays, "the start")) != 0 ||
            (rc = bcast_model(m)) != 0)
            goto fail;
    }
    if (rc) goto fail;
    long iters = o->iters >= 0 ? o->iters : cfg->N_iters;
    if (root && (rc = cn_mkdirs(run)) != 0) goto fail;
    if (root && (rc = ckpt_write_config(run, cfg)) != 0) goto fail;
    if (root) {   /* the world render puts poses in (clnerf render --poses, a split without images) */
        SceneFrame fr;
        char path[2 * OPT_STRLEN + 32];
        scene_frame_of(&scene, so.downscale, &fr);
        if ((rc = scene_frame_write(cn_path_join(path, sizeof path, run, RUN_SCENE_JSON), &fr)) != 0) goto fail;
    }
    if (start >= iters) {
        printf("the checkpoint is at step %ld, at or beyond --iters %ld: nothing to train\n", start, iters);
        if (root && !have_ckpt && (rc = save_model(run, m, start, trained_s, NAN, NAN, 0)) != 0) goto fail;
        goto done;
    }

    {
        RaySampler rs;
        if ((rc = rays_sampler_init(&rs, &scene, SPLIT_TRAIN)) != 0) goto fail;
        static TestLog tl; /* 112 KB: not on the stack; every = 0 until testlog_open */
        memset(&tl, 0, sizeof tl);
        Batcher bt;
        long sh_lo, sh_hi; /* this rank's rays of each step */
        shard_of(m, (int)rays, &sh_lo, &sh_hi);
        int bcap = adapt ? (int)max_rays : sh_hi > sh_lo ? (int)(sh_hi - sh_lo) : 1;
        batcher_init(&bt, &cl, &scene, bcap, 1, SPLIT_TRAIN);
        if (cfg->random_bkgd && batcher_add_alpha(&bt, &scene, SPLIT_TRAIN))
            printf("random_bkgd: every training ray is composited onto its own random background colour%s\n",
                   rb_auto ? " (auto: the images have alpha)" : "");
        else if (cfg->random_bkgd)
            printf("random_bkgd: the training images have no alpha: nothing to composite (the setting has no effect)\n");
        uint32_t *ids = cn_malloc((size_t)max_rays * 2 * sizeof(uint32_t));
        float *gsum = NULL;
        if (K > 1) {
            m->shard_base = (int)sh_lo;
            m->shard_total = cfg->N_rand;
            m->skip_update = 1; /* dp_reduce applies the summed gradients */
            gsum = cn_malloc(m->nparams * sizeof(float) + 1);
            if (sh_hi - sh_lo < cfg->N_rand / K)
                fprintf(stderr, "clnerf: note: rank %d trains %ld of the %d rays of a step (the batch splits into chunks of %d "
                        "rays: netchunk / samples per ray)\n", par_rank(), sh_hi - sh_lo, cfg->N_rand, m->shard_unit);
        }
        char csv[2 * OPT_STRLEN + 32], png[2 * OPT_STRLEN + 32];
        snprintf(csv, sizeof csv, "%s/log.csv", run);
        snprintf(png, sizeof png, "%s/curve.png", run);
        CsvLog log;
        memset(&log, 0, sizeof log);
        if (root && (rc = csvlog_open(&log, csv, (o->resume && have_ckpt) ? start : -1)) != 0) cn_report();
        if (K > 1 && (rc = par_max_int(rc, "the start")) != 0) goto loop_end;
        if (rc) goto loop_end;
        Progress pg;
        progress_init(&pg, stdout, start, iters, o->time_limit, cfg->i_print, cfg->N_rand);
        signal(SIGINT, on_signal);
        signal(SIGTERM, on_signal);
        double loop_t0 = cn_now(), last_loss = NAN, last_psnr = NAN, eval_s = 0;
        long step = start, last_ckpt = start;
        uint64_t bytes0 = par_bytes();
        double dp_time[4] = {0, 0, 0, 0}; /* this rank's step: CPU, wall; exchange + Adam: CPU, wall */
        const int dp_times = getenv("CLNERF_MPI_TIMES") != NULL;
        if (root) testlog_open(&tl, run, o, &cl, &scene, trained_s, o->resume && have_ckpt, test_batch(m, cfg));
        while (step < iters) {
            /* stop on a signal (any rank's) or the time limit (rank 0's clock) */
            int halt = g_stop ? 1 : 0;
            if (root && o->time_limit > 0 && cn_now() - loop_t0 - eval_s >= o->time_limit) halt = 2;
            if (K > 1) { /* the others wait here while rank 0 writes a checkpoint or scores test views: watched
                          * loosely (10 x); rank 0 waiting here means a rank is stuck (watched) */
                par_watch(root);
                int sig = par_max_int(g_stop ? (int)g_stop : 0, "the step start");
                if (sig) g_stop = sig;
                halt = par_max_int(halt, "the step start");
                par_watch(1);
            }
            if (g_stop || halt) break;
            if (tl.every > 0 && trained_s + (cn_now() - loop_t0 - eval_s) >= tl.next) {
                double te = cn_now();
                testlog_point(&tl, m, step, tl.next, &pg);
                eval_s += cn_now() - te;
            } else if (tl.active && step > start && testlog_step_due(&tl, step)) {
                double te = cn_now();
                testlog_point(&tl, m, step, trained_s + (te - loop_t0 - eval_s), &pg);
                eval_s += cn_now() - te;
            }
            long i = step; /* 0-based, as nerf-pytorch's loop index */
            double lr = train_lr(cfg, i);
            rays_sample_ids(&rs, (uint32_t)cfg->seed, (int)i, (int)rays, cfg->no_batching, cfg->precrop_iters,
                            (float)cfg->precrop_frac, ids);
            if (adapt) shard_of(m, (int)rays, &sh_lo, &sh_hi);
            if (sh_hi > sh_lo) batcher_make(&bt, ids + 2 * sh_lo, (int)(sh_hi - sh_lo));
            else bt.b.R = 0;
            StepStats st;
            memset(&st, 0, sizeof st);
            double c0 = cpu_now(), w0 = cn_now();
            int bad = m->train_step(m, &bt.b, (int)i + 1, lr, &st) != 0;
            if (dp_times) clFinish(cl.q); /* the step's kernels done: its time is its own */
            double c1 = cpu_now(), w1 = cn_now();
            if (K > 1 && !bad) bad = dp_reduce(m, gsum, &st, lr) != 0;
            dp_time[0] += c1 - c0; dp_time[1] += w1 - w0; dp_time[2] += cpu_now() - c1; dp_time[3] += cn_now() - w1;
            if (bad) {
                rc = CN_ERUNTIME;
                progress_end(&pg);
                cn_report();
                fprintf(stderr, "clnerf: the last good checkpoint in %s is kept (step %ld)\n", run, last_ckpt);
                csvlog_close(&log);
                goto loop_end;
            }
            step++;
            pg.rays_per_step = rays;
            if (adapt) rays = next_rays(st.rays_used, st.samples_used, cfg->target_sample_batch_size, max_rays);
            double psnr = st.mse > 0 ? -10.0 * log10(st.mse) : INFINITY;
            last_loss = st.loss;
            last_psnr = psnr;
            double elapsed = trained_s + (cn_now() - loop_t0 - eval_s);
            if (root) csvlog_append(&log, step, st.loss, psnr, lr, elapsed);
            progress_update(&pg, step, st.loss, psnr, lr);
            if (o->step_hook && root) {
                TrainHookInfo hi = {m, &scene, step, iters, st.loss, psnr, elapsed, 0};
                o->step_hook(o->hook_arg, &hi);
            }
            if (root && cfg->i_weights > 0 && step % cfg->i_weights == 0 && step < iters) {
                if ((rc = save_model(run, m, step, elapsed, st.loss, psnr, adapt ? rays : 0)) != 0) { cn_report(); csvlog_close(&log); goto loop_end; }
                last_ckpt = step;
                progress_note(&pg, "checkpoint at step %ld saved in %s", step, run);
                plot_log(csv, png);
            }
        }
        progress_end(&pg);
        double elapsed = trained_s + (cn_now() - loop_t0 - eval_s);
        if (step > start && dp_times) /* CLNERF_MPI_TIMES: where a rank's step time goes */
            fprintf(stderr, "clnerf: rank %d: per step %.3f s CPU / %.3f s wall training its rays, %.3f s CPU / %.3f s wall "
                    "exchanging (with the wait for the other ranks) and updating\n", par_rank(),
                    dp_time[0] / (double)(step - start), dp_time[1] / (double)(step - start),
                    dp_time[2] / (double)(step - start), dp_time[3] / (double)(step - start));
        if (root) csvlog_close(&log);
        if (!root) goto loop_end; /* rank 0 saves, reports and scores for the job */
        if ((rc = save_model(run, m, step, elapsed, last_loss, last_psnr, adapt ? rays : 0)) != 0) { cn_report(); goto loop_end; }
        plot_log(csv, png);
        double took = cn_now() - loop_t0;
        printf("trained steps %ld..%ld in %.1f s (%.2f it/s), final loss %.5f, train PSNR %.2f dB; run saved in %s\n",
               start, step, took, took > 0 ? (double)(step - start) / took : 0.0, last_loss, last_psnr, run);
        if (K > 1 && step > start)
            printf("data parallel: %d ranks, %.3f MB sent + received by rank 0 per step (gradients, losses, step agreement)\n",
                   K, (double)(par_bytes() - bytes0) / (double)(step - start) / 1e6);
        if (g_stop) {
            printf("interrupted by signal %d at step %ld: checkpoint saved; continue with --resume\n", (int)g_stop, step);
            rc = CN_ERUNTIME;
        }
        if (!g_stop && tl.active) {
            testlog_point(&tl, m, step, elapsed, NULL);
        } else if (!g_stop && o->test_views > 0 && scene.count[SPLIT_TEST] > 0) {
            batcher_free(&bt);
            batcher_init(&bt, &cl, &scene, test_batch(m, cfg), 0, SPLIT_TEST);
            int counted = 0;
            double p = test_psnr(m, &bt, &scene, o->test_views, &counted);
            printf("test PSNR over %d views: %.2f dB\n", counted, p);
        }
    loop_end:
        if (o->step_hook && root) {
            TrainHookInfo hi = {m, &scene, 0, iters, NAN, NAN, 0, 1};
            o->step_hook(o->hook_arg, &hi);
        }
        if (root) testlog_close(&tl);
        free(gsum);
        if (!root && g_stop) rc = CN_ERUNTIME;
        free(ids);
        batcher_free(&bt);
        rays_sampler_free(&rs);
    }
    if (rc) goto fail;
done:
    model_destroy(m);
    clx_close(&cl);
    scene_free(&scene);
    return rc;
fail:
    if (cn_errmsg()[0] && rc == CN_EINPUT) cn_report();
    model_destroy(m);
    clx_close(&cl);
    scene_free(&scene);
    return rc ? rc : CN_ERUNTIME;
}

/* Mean PSNR (of the mean MSE per view) over nviews test views spread over the split. */
static double test_psnr(Model *m, Batcher *bt, const Scene *s, int nviews, int *counted) {
    int *sel = cn_malloc((size_t)s->ncam * sizeof *sel);
    int nsel = scene_pick(s, SPLIT_TEST, scene_spread(s->count[SPLIT_TEST], nviews), nviews, sel);
    double sum = 0;
    *counted = 0;
    Clx *c = m->c;
    RenderOut out;
    memset(&out, 0, sizeof out);
    out.rgb = clx_alloc(c, (size_t)bt->cap * 3 * sizeof(float));
    float *h = cn_malloc((size_t)bt->cap * 3 * sizeof(float));
    uint32_t *ids = cn_malloc((size_t)bt->cap * 2 * sizeof(uint32_t));
    for (int v = 0; v < nsel; v++) {
        int i = sel[v];
        const Camera *cm = &s->cams[i];
        /* the scene decoded exactly these views' pixels (SceneOpts.pick_views, scene_pick) */
        assert(cm->rgb || cm->no_image);
        if (!cm->rgb) continue; /* a view without its image (rendered from its pose) is not scored */
        double se = 0;
        long np = (long)cm->w * cm->h;
        for (long st = 0; st < np; st += bt->cap) {
            int n = rays_camera_ids(s, i, st, bt->cap, ids);
            batcher_make(bt, ids, n);
            m->render(m, &bt->b, &out);
            clx_read(c, out.rgb, h, (size_t)n * 3 * sizeof(float));
            for (int j = 0; j < n * 3; j++) {
                /* 8-bit quantised, as scored by eval */
                float p = h[j] < 0 ? 0 : (h[j] > 1 ? 1 : h[j]);
                p = floorf(p * 255.0f + 0.5f) / 255.0f;
                float g = floorf(cm->rgb[st * 3 + j] * 255.0f + 0.5f) / 255.0f;
                se += (double)(p - g) * (p - g);
            }
        }
        double mse = se / ((double)np * 3);
        sum += -10.0 * log10(mse > 1e-12 ? mse : 1e-12);
        (*counted)++;
    }
    free(h);
    free(ids);
    free(sel);
    clx_free(c, out.rgb);
    return *counted ? sum / *counted : NAN;
}

// ----------------------------------------------------------------------------
// runs for render / eval

/* The run's world: RUN/scene.json, else (runs from before it) the frame of its
 * datadir's cameras. 0 when found, 1 when neither is there, else an error. */
static int run_frame(const char *dir, const NerfConfig *cfg, SceneFrame *f) {
    char path[OPT_STRLEN + 32];
    int rc = scene_frame_read(cn_path_join(path, sizeof path, dir, RUN_SCENE_JSON), f);
    if (rc != 1) return rc;
    if (!cfg->datadir[0] || !cn_is_dir(cfg->datadir)) return 1;
    SceneOpts so;
    scene_opts_from_config(&so, cfg);
    so.load_images = 0;
    so.images_optional = 1;
    Scene ts;
    if (scene_load(&ts, cfg->datadir, &so) != 0) { cn_errclear(); return 1; }
    scene_frame_of(&ts, so.downscale, f);
    scene_free(&ts);
    return 0;
}

int run_open(Run *r, const char *dir, const RunSource *src, const char *device, int images_mask) {
    memset(r, 0, sizeof *r);
    snprintf(r->dir, sizeof r->dir, "%s", dir);
    if (!cn_is_dir(dir)) return cn_err(CN_EINPUT, "%s: no such run directory", dir);
    if (!ckpt_exists(dir)) return cn_err(CN_EINPUT, "%s: no %s in the run directory (train first)", dir, CKPT_JSON);
    nerf_config_defaults(&r->cfg);
    int rc = ckpt_read_config(dir, &r->cfg);
    if (rc) return rc;
    RunSource none = {NULL, NULL, SPLIT_TEST, 0, 0, 0};
    if (!src) src = &none;
    const char *sd = src->data && src->data[0] ? src->data : r->cfg.datadir;
    SceneFrame fr;
    if ((rc = run_frame(dir, &r->cfg, &fr)) > 1) return rc;
    if (rc == 1 && (src->poses || strcmp(sd, r->cfg.datadir)))
        fprintf(stderr, "clnerf: note: %s has no %s and its datadir %s is not here: the poses keep their own file's world\n",
                dir, RUN_SCENE_JSON, r->cfg.datadir);
    SceneOpts so;
    scene_opts_from_config(&so, &r->cfg);
    so.load_images = images_mask != 0;
    so.splits_mask = images_mask > 0 ? images_mask : 0;
    so.images_optional = 1;
    so.frame = rc == 0 ? &fr : NULL;
    if (src->downscale > 0) so.downscale = src->downscale;
    so.pick_every = src->every;
    so.pick_max = src->max_views;
    rc = src->poses ? scene_load_poses(&r->scene, src->poses, src->split, &so) : scene_load(&r->scene, sd, &so);
    if (rc) return rc;
    if ((rc = clx_open(&r->cl, device)) != 0) { scene_free(&r->scene); return rc; }
    r->model = model_create(&r->cl, &r->cfg, &r->scene);
    if (!r->model) { clx_close(&r->cl); scene_free(&r->scene); return CN_EINPUT; }
    CkptState s;
    if ((rc = load_model(dir, r->model, &s, 0)) != 0) { run_close(r); return rc; }
    r->step = (int)s.step;
    return 0;
}

void run_close(Run *r) {
    model_destroy(r->model);
    r->model = NULL;
    clx_close(&r->cl);
    scene_free(&r->scene);
}
