/* test_ngp_train.c - the fast mode end to end (TH_NO_OCLGRIND: training): on a small
 * built-in synthetic Blender scene (src/scene/synth.c), a few hundred steps must raise
 * the test view's PSNR by several dB; the same seed gives the same losses bit for bit;
 * the model's tensors (occupancy grid included) are as documented; rendering fills
 * depth, opacity and disparity. */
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
    h->log2T = 15;
    h->nmax = 256;
    h->grid = 32;
    h->steps = 384;
    h->budget = 1 << 15;
    h->round_budget = 1 << 15;
    h->occ_warmup = 64;
}

static Model *make_model_ex(const Scene *s, int seed, int two_pass) {
    NerfConfig cfg;
    nerf_config_defaults(&cfg);
    snprintf(cfg.model, sizeof cfg.model, "ngp");
    cfg.white_bkgd = 1;
    cfg.seed = seed;
    cfg.adam_beta1 = 0.9; cfg.adam_beta2 = 0.99; cfg.adam_eps = 1e-15;
    NgpHyper h;
    small_hyper(&h);
    h.render_two_pass = two_pass;
    Model *m = ngp_model_create_ex(th_cl(), &cfg, s, &h);
    if (!m) { cn_report(); fail_msg("ngp_model_create_ex failed"); }
    return m;
}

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

/* Trains `steps` steps with 1024 rays; losses (may be NULL) get each step's MSE. */
static void train(Model *m, const Scene *s, int steps, float *losses, double *seconds) {
    Clx *c = th_cl();
    RaySampler rs;
    assert_int_equal(rays_sampler_init(&rs, s, SPLIT_TRAIN), 0);
    int R = 1024;
    Batcher bt;
    batcher_init(&bt, c, s, R, 1, SPLIT_TRAIN);
    uint32_t *ids = malloc((size_t)R * 8);
    double t0 = cn_now();
    for (int step = 1; step <= steps; step++) {
        rays_sample_ids(&rs, (uint32_t)m->cfg.seed, step, R, 0, 0, 0.5f, ids);
        batcher_make(&bt, ids, R);
        StepStats st;
        assert_int_equal(m->train_step(m, &bt.b, step, 1e-2, &st), 0);
        assert_true(isfinite(st.mse) && st.samples > 0);
        if (losses) losses[step - 1] = st.mse;
    }
    if (seconds) *seconds = cn_now() - t0;
    batcher_free(&bt);
    rays_sampler_free(&rs);
    free(ids);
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
    for (int mode = 1; mode <= 2; mode++) {
        Model *m2 = make_model_ex(s, 3, mode);
        clx_copy(th_cl(), m2->params, m->params, m->nparams * sizeof(float));
        view_psnr_rgb(m2, s, cam, &amin, &amax, b);
        if (mode == 1) assert_memory_equal(a, b, (size_t)n * 12);
        else assert_true(th_allclose("render rounds vs kept samples", a, b, (size_t)n * 3, 2e-3, 0));
        model_destroy(m2);
    }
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
    };
    return cmocka_run_group_tests_name("ngp_train", tests, NULL, teardown);
}
