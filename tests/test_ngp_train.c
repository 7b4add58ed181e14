/* test_ngp_train.c - the fast mode end to end (TH_NO_OCLGRIND: training): on a small
 * built-in synthetic Blender scene (src/scene/synth.c), a few hundred steps must raise
 * the test view's PSNR by several dB; the same seed gives the same losses bit for bit;
 * the model's tensors (occupancy grid included) are as documented; rendering fills
 * depth, opacity and disparity. The 4-features-per-level layout: its tensors, a few
 * steps that learn, determinism, a checkpoint resume equal to the uninterrupted run,
 * and the clear shape error when its checkpoint is loaded into the 2-feature layout. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/model.h"
#include "model/ngp_ops.h"
#include "scene/rays.h"
#include "scene/scene.h"
#include "scene/synth.h"
#include "train/batch.h"
#include "train/checkpoint.h"
#include "train/config.h"
#include "util/util.h"

#define STEPS 200

static Scene g_scene;
static int g_loaded;

static const Scene *scene(void) {
    if (g_loaded) return &g_scene;
    SynthOpts so;
    synth_opts_default(&so);
    snprintf(so.out, sizeof so.out, "%s/synth_blender", th_tmpdir());
    snprintf(so.format, sizeof so.format, "blender");
    so.size = 40;
    so.views = 24;
    so.supersample = 1;
    so.quiet = 1;
    if (synth_generate(&so)) { cn_report(); fail_msg("synth_generate failed"); }
    SceneOpts o;
    scene_opts_default(&o);
    o.white_bkgd = 1;
    if (scene_load(&g_scene, so.out, &o)) { cn_report(); fail_msg("scene_load failed"); }
    g_loaded = 1;
    return &g_scene;
}

static void small_hyper(NgpHyper *h) {
    ngp_hyper_default(h);
    h->levels = 8;
    h->features = 2; /* the tests' layout (16 inputs; the default is 8 x 4) */
    h->log2T = 15;
    h->nmax = 256;
    h->grid = 32;
    h->steps = 384;
    h->budget = 1 << 15;
    h->round_budget = 1 << 15;
    h->occ_warmup = 64;
}

/* The fast mode with instant-ngp's Adam on s, white background, hyper-parameters h. */
static Model *make_model_h(const Scene *s, int seed, const NgpHyper *h) {
    NerfConfig cfg;
    nerf_config_defaults(&cfg);
    snprintf(cfg.model, sizeof cfg.model, "ngp");
    cfg.white_bkgd = 1;
    cfg.seed = seed;
    cfg.adam_beta1 = 0.9; cfg.adam_beta2 = 0.99; cfg.adam_eps = 1e-15;
    Model *m = ngp_model_create_ex(th_cl(), &cfg, s, h);
    if (!m) { cn_report(); fail_msg("ngp_model_create_ex failed"); }
    return m;
}

/* levels x features (0 x 0: small_hyper's 8 x 2) */
static Model *make_model_lf(const Scene *s, int seed, int two_pass, int levels, int features) {
    NgpHyper h;
    small_hyper(&h);
    h.render_two_pass = two_pass;
    if (levels) { h.levels = levels; h.features = features; }
    return make_model_h(s, seed, &h);
}

static Model *make_model_ex(const Scene *s, int seed, int two_pass) { return make_model_lf(s, seed, two_pass, 0, 0); }

static Model *make_model(const Scene *s, int seed) { return make_model_ex(s, seed, 0); }

/* A batch (bt, initialised here) of every ray of camera cam; returns their count. */
static int camera_batch(const Scene *s, int cam, Batcher *bt) {
    int n = s->cams[cam].w * s->cams[cam].h;
    batcher_init(bt, th_cl(), s, n, 0, -1);
    uint32_t *ids = malloc((size_t)n * 8);
    assert_int_equal(rays_camera_ids(s, cam, 0, n, ids), n);
    batcher_make(bt, ids, n);
    free(ids);
    return n;
}

/* PSNR of the model's render of camera cam against its image; rgb_out (may be NULL)
 * gets the render. */
static double view_psnr_rgb(Model *m, const Scene *s, int cam, float *acc_min, float *acc_max, float *rgb_out) {
    Clx *c = th_cl();
    const Camera *cm = &s->cams[cam];
    Batcher bt;
    int n = camera_batch(s, cam, &bt);
    RenderOut out;
    memset(&out, 0, sizeof out);
    out.rgb = clx_alloc(c, (size_t)n * 12);
    out.depth = clx_alloc(c, (size_t)n * 4);
    out.acc = clx_alloc(c, (size_t)n * 4);
    out.disp = clx_alloc(c, (size_t)n * 4);
    m->render(m, &bt.b, &out);
    float *rgb = malloc((size_t)n * 12), *acc = malloc((size_t)n * 4), *depth = malloc((size_t)n * 4);
    clx_read(c, out.rgb, rgb, (size_t)n * 12);
    clx_read(c, out.acc, acc, (size_t)n * 4);
    clx_read(c, out.depth, depth, (size_t)n * 4);
    double se = 0;
    *acc_min = 1e30f; *acc_max = -1e30f;
    for (int i = 0; i < n * 3; i++) {
        double d = (double)rgb[i] - cm->rgb[i];
        se += d * d;
        assert_true(isfinite(rgb[i]));
    }
    for (int i = 0; i < n; i++) {
        if (acc[i] < *acc_min) *acc_min = acc[i];
        if (acc[i] > *acc_max) *acc_max = acc[i];
        assert_true(isfinite(depth[i]) && depth[i] >= 0);
    }
    if (rgb_out) memcpy(rgb_out, rgb, (size_t)n * 12);
    clx_free(c, out.rgb); clx_free(c, out.depth); clx_free(c, out.acc); clx_free(c, out.disp);
    batcher_free(&bt);
    free(rgb); free(acc); free(depth);
    return -10.0 * log10(se / (3.0 * n));
}

static double view_psnr(Model *m, const Scene *s, int cam, float *acc_min, float *acc_max) {
    return view_psnr_rgb(m, s, cam, acc_min, acc_max, NULL);
}

static int first_test_camera(const Scene *s) {
    for (int i = 0; i < s->ncam; i++)
        if (s->cams[i].split == SPLIT_TEST) return i;
    return 0;
}

/* Trains steps first .. last with 1024 rays; losses (may be NULL) get each step's MSE
 * (losses[0]: step first). */
static void train_steps(Model *m, const Scene *s, int first, int last, float *losses, double *seconds) {
    Clx *c = th_cl();
    RaySampler rs;
    assert_int_equal(rays_sampler_init(&rs, s, SPLIT_TRAIN), 0);
    int R = 1024;
    Batcher bt;
    batcher_init(&bt, c, s, R, 1, SPLIT_TRAIN);
    uint32_t *ids = malloc((size_t)R * 8);
    double t0 = cn_now();
    for (int step = first; step <= last; step++) {
        rays_sample_ids(&rs, (uint32_t)m->cfg.seed, step, R, 0, 0, 0.5f, ids);
        batcher_make(&bt, ids, R);
        StepStats st;
        assert_int_equal(m->train_step(m, &bt.b, step, 1e-2, &st), 0);
        assert_true(isfinite(st.mse) && st.samples > 0);
        if (losses) losses[step - first] = st.mse;
    }
    if (seconds) *seconds = cn_now() - t0;
    batcher_free(&bt);
    rays_sampler_free(&rs);
    free(ids);
}

/* Trains `steps` steps with 1024 rays; losses (may be NULL) get each step's MSE. */
static void train(Model *m, const Scene *s, int steps, float *losses, double *seconds) {
    train_steps(m, s, 1, steps, losses, seconds);
}

// ---------------------------------------------------------------------------

static void test_tensors(void **state) {
    (void)state;
    Model *m = make_model(scene(), 1);
    const char *names[] = {"hash_grid.table", "density_net.0.weight", "density_net.1.weight", "color_net.0.weight",
                           "color_net.1.weight", "color_net.2.weight", "state.occupancy", "state.live_per_ray"};
    size_t total = 0;
    for (int i = 0; i < 8; i++) {
        const ModelTensor *t = model_tensor(m, names[i]);
        assert_non_null(t);
        assert_int_equal(t->off, total);
        total += t->n;
    }
    assert_int_equal(total, m->nparams);
    assert_int_equal(model_tensor(m, "density_net.0.weight")->shape[1], 16); /* 2 x 8 levels */
    assert_int_equal(model_tensor(m, "state.occupancy")->n, 32 * 32 * 32);
    /* the table starts in U(-1e-4, 1e-4) */
    const ModelTensor *t = model_tensor(m, "hash_grid.table");
    float *p = model_download(m, m->params);
    for (size_t i = 0; i < t->n; i++) assert_true(fabsf(p[i]) <= 1e-4f);
    free(p);
    model_destroy(m);
}

static void test_deterministic(void **state) {
    (void)state;
    const Scene *s = scene();
    float a[20], b[20];
    Model *m = make_model(s, 7);
    train(m, s, 20, a, NULL);
    model_destroy(m);
    m = make_model(s, 7);
    train(m, s, 20, b, NULL);
    model_destroy(m);
    assert_memory_equal(a, b, sizeof a);
}

static void test_learns(void **state) {
    (void)state;
    const Scene *s = scene();
    Model *m = make_model(s, 3);
    int cam = first_test_camera(s);
    float amin, amax;
    double p0 = view_psnr(m, s, cam, &amin, &amax), sec = 0;
    float losses[STEPS];
    train(m, s, STEPS, losses, &sec);
    double p1 = view_psnr(m, s, cam, &amin, &amax);
    print_message("ngp on synth 40x40: test view PSNR %.2f -> %.2f dB after %d steps (%.1f s, train loss %.4f -> %.4f), "
                  "opacity %.2f..%.2f\n", p0, p1, STEPS, sec, losses[0], losses[STEPS - 1], amin, amax);
    assert_true(p1 > p0 + 6.0);
    assert_true(losses[STEPS - 1] < 0.5f * losses[0]);
    assert_true(amin >= -1e-4f && amax <= 1.0f + 1e-4f && amax > 0.5f);
    /* the three renderers agree: kept pass-A samples (the default) and pass A + a second
     * march, bit for bit; rounds through the whole network within 2e-3 (T is a product
     * of (1 - alpha) there, of exp(-sigma dt) in pass A) */
    int n = s->cams[cam].w * s->cams[cam].h;
    float *a = malloc((size_t)n * 12), *b = malloc((size_t)n * 12);
    view_psnr_rgb(m, s, cam, &amin, &amax, a);
    float *r2 = malloc((size_t)n * 12);
    for (int mode = 1; mode <= 2; mode++) {
        Model *m2 = make_model_ex(s, 3, mode);
        clx_copy(th_cl(), m2->params, m->params, m->nparams * sizeof(float));
        view_psnr_rgb(m2, s, cam, &amin, &amax, b);
        if (mode == 1) assert_memory_equal(a, b, (size_t)n * 12);
        else assert_true(th_allclose("render rounds vs kept samples", a, b, (size_t)n * 3, 2e-3, 0));
        if (mode == 2) memcpy(r2, b, (size_t)n * 12);
        model_destroy(m2);
    }
    /* render_rounds_lpr: the default renderer renders in rounds when the training's live
     * samples per ray (in the parameters) are at least it: the bits of rounds asked for
     * at 1 sample, those of the kept samples at 1e9 */
    for (int k = 0; k < 2; k++) {
        NgpHyper h;
        small_hyper(&h);
        h.render_rounds_lpr = k ? 1e9f : 1.0f;
        Model *m2 = make_model_h(s, 3, &h);
        clx_copy(th_cl(), m2->params, m->params, m->nparams * sizeof(float));
        view_psnr_rgb(m2, s, cam, &amin, &amax, b);
        assert_int_equal(ngp_profile(m2)->render_mode, k ? 0 : 2);
        assert_memory_equal(b, k ? a : r2, (size_t)n * 12);
        model_destroy(m2);
    }
    free(r2);
    /* only rgb wanted (depth, acc and disp NULL, as train's --test-views asks): the
     * same pixels, and no write through the missing buffers */
    {
        Clx *c = th_cl();
        Batcher bt;
        camera_batch(s, cam, &bt);
        RenderOut out;
        memset(&out, 0, sizeof out);
        out.rgb = clx_alloc(c, (size_t)n * 12);
        m->render(m, &bt.b, &out);
        clx_read(c, out.rgb, b, (size_t)n * 12);
        assert_memory_equal(a, b, (size_t)n * 12);
        clx_free(c, out.rgb);
        batcher_free(&bt);
    }
    free(a); free(b);
    model_destroy(m);
}

/* render_early_stop_eps (NgpHyper.render_t_thresh): renders end rays below it instead
 * of training's t_thresh, so they take fewer samples, and the pixels move by about the
 * light left (< the threshold); 0 and t_thresh itself render the same bits; training
 * steps between renders are unchanged (the threshold is put back). */
static Model *make_model_render(const Scene *s, int seed, float tt, float mw) {
    NgpHyper h;
    small_hyper(&h);
    h.render_t_thresh = tt;
    h.render_min_w = mw;
    return make_model_h(s, seed, &h);
}

static void test_render_early_stop(void **state) {
    (void)state;
    const Scene *s = scene();
    int cam = first_test_camera(s), n = s->cams[cam].w * s->cams[cam].h;
    float amin, amax, la[90], lb[90];
    Model *m0 = make_model_render(s, 4, 0, 0), *m1 = make_model_render(s, 4, 1e-2f, 0);
    Model *me = make_model_render(s, 4, 1e-4f, 0);
    train_steps(m0, s, 1, 80, la, NULL);
    train_steps(m1, s, 1, 80, lb, NULL);
    float *a = malloc((size_t)n * 12), *b = malloc((size_t)n * 12);
    double p0 = view_psnr_rgb(m0, s, cam, &amin, &amax, a);
    long sa0 = ngp_profile(m0)->samples_a;
    double p1 = view_psnr_rgb(m1, s, cam, &amin, &amax, b);
    long sa1 = ngp_profile(m1)->samples_a;
    print_message("render early stop 1e-4 -> 1e-2: pass-A samples %ld -> %ld, PSNR %.3f -> %.3f dB\n", sa0, sa1, p0,
                  p1);
    assert_true(sa1 < sa0);
    assert_true(fabs(p1 - p0) < 0.2);
    assert_true(th_allclose("early stop 1e-2 vs 1e-4", b, a, (size_t)n * 3, 1.5e-2, 0));
    int differ = memcmp(a, b, (size_t)n * 12) != 0;
    assert_true(differ);
    /* the threshold is put back: the steps after a render are those of the model without it */
    train_steps(m0, s, 81, 90, la + 80, NULL);
    train_steps(m1, s, 81, 90, lb + 80, NULL);
    assert_memory_equal(la, lb, sizeof la);
    /* 1e-4 given is training's own: the same bits as 0 */
    clx_copy(th_cl(), me->params, m0->params, m0->nparams * sizeof(float));
    view_psnr_rgb(m0, s, cam, &amin, &amax, a);
    view_psnr_rgb(me, s, cam, &amin, &amax, b);
    assert_memory_equal(a, b, (size_t)n * 12);
    free(a); free(b);
    model_destroy(m0); model_destroy(m1); model_destroy(me);
}

/* render_min_weight (NgpHyper.render_min_w): a ray's samples skip the colour net while
 * their summed weight stays below it, so pass B takes fewer samples than are live; a
 * pixel moves by at most that weight (the skipped weight times a difference of colours
 * in [0, 1]); the same pass A;
 * training steps after such renders are those of a model without them (pass A's store
 * rows the weights overwrite are rewritten by the next step). */
static void test_render_min_weight(void **state) {
    (void)state;
    const Scene *s = scene();
    int cam = first_test_camera(s), n = s->cams[cam].w * s->cams[cam].h;
    float amin, amax, la[90], lb[90];
    Model *m0 = make_model_render(s, 4, 0, 0), *m1 = make_model_render(s, 4, 0, 1e-2f);
    train_steps(m0, s, 1, 80, la, NULL);
    train_steps(m1, s, 1, 80, lb, NULL);
    assert_memory_equal(la, lb, 80 * sizeof(float));
    float *a = malloc((size_t)n * 12), *b = malloc((size_t)n * 12);
    double p0 = view_psnr_rgb(m0, s, cam, &amin, &amax, a);
    NgpProfile f0 = *ngp_profile(m0);
    double p1 = view_psnr_rgb(m1, s, cam, &amin, &amax, b);
    NgpProfile f1 = *ngp_profile(m1);
    print_message("render_min_weight 0 -> 1e-2: coloured samples %ld -> %ld (of %ld live), PSNR %.3f -> %.3f dB\n",
                  f0.samples_b, f1.samples_b, f1.samples_live, p0, p1);
    assert_true(f0.samples_b == f0.samples_live && f1.samples_live == f0.samples_live);
    assert_true(f1.samples_b < f1.samples_live);
    assert_true(f1.samples_a == f0.samples_a);
    assert_true(fabs(p1 - p0) < 0.2);
    assert_true(th_allclose("min weight 1e-2 vs 0", b, a, (size_t)n * 3, 1e-2 + 1e-4, 0));
    assert_true(memcmp(a, b, (size_t)n * 12) != 0);
    /* the steps after a render are those of the model without min weight */
    train_steps(m0, s, 81, 90, la + 80, NULL);
    train_steps(m1, s, 81, 90, lb + 80, NULL);
    assert_memory_equal(la, lb, sizeof la);
    free(a); free(b);
    model_destroy(m0); model_destroy(m1);
}

// ---------------------------------------------------------------------------
// 4 features per level (tiny-cuda-nn's n_features_per_level = 4)

/* The model's tensors and Adam state as checkpoint tensors (as src/train/train.c). */
typedef struct Host {
    float *p, *m, *v;
    CkptTensor t[16];
} Host;

static void host_of(Model *m, Host *h, int download) {
    assert_true(m->ntensors <= 16);
    model_train_bufs(m);
    h->p = download ? model_download(m, m->params) : calloc(m->nparams, sizeof(float));
    h->m = download ? model_download(m, m->adam_m) : calloc(m->nparams, sizeof(float));
    h->v = download ? model_download(m, m->adam_v) : calloc(m->nparams, sizeof(float));
    for (int i = 0; i < m->ntensors; i++) {
        const ModelTensor *T = &m->tensors[i];
        CkptTensor *c = &h->t[i];
        memset(c, 0, sizeof *c);
        c->name = T->name;
        c->ndim = T->ndim;
        for (int k = 0; k < T->ndim; k++) c->shape[k] = T->shape[k];
        c->data = h->p + T->off;
        c->exp_avg = h->m + T->off;
        c->exp_avg_sq = h->v + T->off;
    }
}

static void host_free(Host *h) { free(h->p); free(h->m); free(h->v); }

static void save_ckpt(const char *dir, Model *m, long step) {
    Host h;
    host_of(m, &h, 1);
    CkptState st;
    memset(&st, 0, sizeof st);
    st.step = step;
    snprintf(st.model, sizeof st.model, "ngp");
    st.seed = (uint32_t)m->cfg.seed;
    st.rng[0] = (uint64_t)m->adam_t;
    st.loss = st.psnr = NAN;
    if (ckpt_save(dir, &st, &m->cfg, h.t, m->ntensors)) { cn_report(); fail_msg("ckpt_save failed"); }
    host_free(&h);
}

/* 0 or the error of ckpt_load (the model untouched then). */
static int load_ckpt(const char *dir, Model *m) {
    Host h;
    host_of(m, &h, 0);
    CkptState st;
    int rc = ckpt_load(dir, &st, h.t, m->ntensors);
    if (!rc) {
        size_t bytes = m->nparams * sizeof(float);
        clx_write(m->c, m->params, h.p, bytes);
        clx_write(m->c, m->adam_m, h.m, bytes);
        clx_write(m->c, m->adam_v, h.v, bytes);
        m->adam_t = (int)st.rng[0];
    }
    host_free(&h);
    return rc;
}

#define F4_STEPS 24
#define F4_SPLIT 9 /* resume after this step */

static void test_features4(void **state) {
    (void)state;
    const Scene *s = scene();
    /* 4 levels x 4 features: the density net takes 16 inputs, as small_hyper's 8 x 2 */
    Model *m = make_model_lf(s, 5, 0, 4, 4);
    const ModelTensor *tt = model_tensor(m, "hash_grid.table");
    assert_int_equal(tt->ndim, 2);
    assert_int_equal(tt->shape[1], 4);
    assert_int_equal(tt->n, (size_t)tt->shape[0] * 4);
    assert_int_equal(model_tensor(m, "density_net.0.weight")->shape[1], 16);
    float a[F4_STEPS], b[F4_STEPS], c2[F4_STEPS];
    train(m, s, F4_STEPS, a, NULL);
    print_message("ngp 4 x 4: train loss %.4f -> %.4f in %d steps\n", a[0], a[F4_STEPS - 1], F4_STEPS);
    assert_true(a[F4_STEPS - 1] < 0.7f * a[0]);
    float *pa = model_download(m, m->params);
    size_t np = m->nparams;
    model_destroy(m);

    /* same seed, same numbers */
    m = make_model_lf(s, 5, 0, 4, 4);
    train(m, s, F4_STEPS, b, NULL);
    assert_memory_equal(a, b, sizeof a);
    model_destroy(m);

    /* a checkpoint after F4_SPLIT steps, resumed by a fresh model: the same losses and weights */
    char dir[600];
    snprintf(dir, sizeof dir, "%s/ngp_f4_resume", th_tmpdir());
    m = make_model_lf(s, 5, 0, 4, 4);
    train_steps(m, s, 1, F4_SPLIT, c2, NULL);
    save_ckpt(dir, m, F4_SPLIT);
    model_destroy(m);
    m = make_model_lf(s, 5, 0, 4, 4);
    assert_int_equal(load_ckpt(dir, m), 0);
    train_steps(m, s, F4_SPLIT + 1, F4_STEPS, c2 + F4_SPLIT, NULL);
    for (int i = 0; i < F4_STEPS; i++)
        if (a[i] != c2[i]) fail_msg("step %d: loss %.9g (uninterrupted) != %.9g (resumed)", i + 1, a[i], c2[i]);
    assert_int_equal(m->nparams, np);
    float *pc = model_download(m, m->params);
    assert_memory_equal(pa, pc, np * sizeof(float));
    free(pc);
    model_destroy(m);
    free(pa);

    /* the 2-feature layout (8 x 2: the same MLP) refuses that checkpoint, naming the table */
    m = make_model(s, 5);
    assert_int_equal(load_ckpt(dir, m), CN_EINPUT);
    const char *msg = cn_errmsg();
    print_message("8 x 2 model, 4 x 4 checkpoint: %s\n", msg);
    assert_non_null(strstr(msg, "hash_grid.table"));
    assert_non_null(strstr(msg, "shape"));
    cn_errclear();
    model_destroy(m);
}

/* Layouts the model refuses, with a message naming the field; the config keys reach
 * the model. */
static void test_features_bad(void **state) {
    (void)state;
    const Scene *s = scene();
    NerfConfig cfg;
    nerf_config_defaults(&cfg);
    snprintf(cfg.model, sizeof cfg.model, "ngp");
    cfg.white_bkgd = 1;
    NgpHyper h;
    small_hyper(&h);
    h.features = 3;
    assert_null(ngp_model_create_ex(th_cl(), &cfg, s, &h));
    assert_non_null(strstr(cn_errmsg(), "features per level = 3"));
    cn_errclear();
    small_hyper(&h);
    h.levels = 3; /* 3 x 2 = 6 inputs: the density net takes a multiple of 4 */
    assert_null(ngp_model_create_ex(th_cl(), &cfg, s, &h));
    assert_non_null(strstr(cn_errmsg(), "multiple of 4"));
    cn_errclear();
    cfg.n_levels = 4;
    cfg.n_features_per_level = 4;
    Model *m = ngp_model_create(th_cl(), &cfg, s);
    if (!m) { cn_report(); fail_msg("ngp_model_create failed"); }
    assert_int_equal(model_tensor(m, "hash_grid.table")->shape[1], 4);
    assert_int_equal(model_tensor(m, "density_net.0.weight")->shape[1], 16);
    model_destroy(m);
}

static int teardown(void **state) {
    (void)state;
    if (g_loaded) scene_free(&g_scene);
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_tensors),
        cmocka_unit_test(test_deterministic),
        cmocka_unit_test(test_learns),
        cmocka_unit_test(test_render_early_stop),
        cmocka_unit_test(test_render_min_weight),
        cmocka_unit_test(test_features4),
        cmocka_unit_test(test_features_bad),
    };
    return cmocka_run_group_tests_name("ngp_train", tests, NULL, teardown);
}
