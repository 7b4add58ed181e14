/* test_render.c - kernels/render.cl (op_render_fwd, op_render_bwd): forward and
 * backward against the plain-C references (float), the backward against central
 * finite differences of the double reference, noise on/off x white background
 * on/off, interleaved and separate input layouts, hand-worked rays, PyTorch's
 * values and autograd gradients (tests/fixtures/ops_torch.txt), and bit-for-bit reruns. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ops.h"
#include "ref/ops_ref.h"
#include "util/util.h"

/* Tolerances. Kernel vs float reference: the same formulas, exp/log/cos differ by
 * ulps and the backward's prefix-sum suffix (E - P) against the reference's
 * reverse recursion. Finite differences: central, h = 1e-6 in double. */
#define FWD_ATOL 1e-6
#define FWD_RTOL 1e-5
#define BWD_ATOL 1e-6
#define BWD_RTOL 1e-4
#define FD_ATOL 3e-7
#define FD_RTOL 1e-3
#define FD_H 1e-6

// ----------------------------------------------------------------------------
// a batch of rays with their raw network outputs

typedef struct Batch {
    int R, S, interleaved; /* interleaved: one N x 4 buffer [r, g, b, sigma] (nerf-pytorch raw) */
    float *z, *d, *sig, *cl, *drgb; /* sig[n], cl[n*3 + k] (compact host copies) */
} Batch;

/* Rays of different opacity: sigma_raw in [-2, 2 + scale*(r % 4)), logits in [-3, 3);
 * |sigma + noise| >= 1e-2 so that finite differences never straddle the ReLU kink. */
static Batch make_batch_scaled(int R, int S, int interleaved, float noise_std, uint32_t seed, uint32_t stream,
                               float scale) {
    Batch b = {R, S, interleaved, malloc((size_t)R * S * 4), malloc((size_t)R * 12), malloc((size_t)R * S * 4),
               malloc((size_t)R * S * 12), malloc((size_t)R * 12)};
    float *near = malloc((size_t)R * 4), *far = malloc((size_t)R * 4);
    th_fill_uniform(near, (size_t)R, 51, 2, 2.5f);
    th_fill_uniform(far, (size_t)R, 52, 5, 6);
    ref_sample_stratified(R, S, near, far, 0, 1, 53, 0, b.z);
    th_fill_uniform(b.d, (size_t)R * 3, 54, -1.2f, 1.2f);
    th_fill_uniform(b.sig, (size_t)R * S, 55, 0, 1);
    th_fill_uniform(b.cl, (size_t)R * S * 3, 56, -3, 3);
    th_fill_uniform(b.drgb, (size_t)R * 3, 57, -1, 1);
    for (int r = 0; r < R; r++)
        for (int s = 0; s < S; s++) {
            size_t n = (size_t)r * S + s;
            float v = -2.0f + (4.0f + scale * (float)(r % 4)) * b.sig[n];
            float nz = noise_std > 0 ? ref_normal(seed, stream, (uint32_t)n) * noise_std : 0.0f;
            if (fabsf(v + nz) < 1e-2f) v += 2e-2f;
            b.sig[n] = v;
        }
    free(near); free(far);
    return b;
}

static Batch make_batch(int R, int S, int interleaved, float noise_std, uint32_t seed, uint32_t stream) {
    return make_batch_scaled(R, S, interleaved, noise_std, seed, stream, 30.0f);
}

static void free_batch(Batch *b) { free(b->z); free(b->d); free(b->sig); free(b->cl); free(b->drgb); }

/* Device buffers of one layout: sigma and logits, interleaved (ld 4) or separate
 * with offsets (ld 1 at off 5, ld 3 at off 2). */
typedef struct Dev {
    cl_mem a, b; /* b NULL when interleaved */
    RenderBufs rb;
} Dev;

static Dev dev_upload(Clx *c, const Batch *bt, const float *sig, const float *cl) {
    size_t N = (size_t)bt->R * bt->S;
    Dev v;
    memset(&v, 0, sizeof v);
    if (bt->interleaved) {
        float *h = malloc(N * 16);
        for (size_t n = 0; n < N; n++) {
            for (int k = 0; k < 3; k++) h[n * 4 + k] = cl ? cl[n * 3 + k] : 0.0f;
            h[n * 4 + 3] = sig ? sig[n] : 0.0f;
        }
        v.a = clx_alloc_copy(c, h, N * 16);
        v.rb.sigma = dp(v.a, 3); v.rb.ld_sigma = 4;
        v.rb.rgb = dp(v.a, 0); v.rb.ld_rgb = 4;
        free(h);
    } else {
        float *hs = calloc(N + 5, 4), *hc = calloc(N * 3 + 2, 4);
        if (sig) memcpy(hs + 5, sig, N * 4);
        if (cl) memcpy(hc + 2, cl, N * 12);
        v.a = clx_alloc_copy(c, hs, (N + 5) * 4);
        v.b = clx_alloc_copy(c, hc, (N * 3 + 2) * 4);
        v.rb.sigma = dp(v.a, 5); v.rb.ld_sigma = 1;
        v.rb.rgb = dp(v.b, 2); v.rb.ld_rgb = 3;
        free(hs); free(hc);
    }
    return v;
}

/* Back to compact sig[n], cl[n*3 + k]. */
static void dev_download(Clx *c, const Batch *bt, const Dev *v, float *sig, float *cl) {
    size_t N = (size_t)bt->R * bt->S;
    if (bt->interleaved) {
        float *h = malloc(N * 16);
        clx_read(c, v->a, h, N * 16);
        for (size_t n = 0; n < N; n++) {
            for (int k = 0; k < 3; k++) cl[n * 3 + k] = h[n * 4 + k];
            sig[n] = h[n * 4 + 3];
        }
        free(h);
    } else {
        clx_read_at(c, v->a, 5 * 4, sig, N * 4);
        clx_read_at(c, v->b, 2 * 4, cl, N * 12);
    }
}

static void dev_free(Clx *c, Dev *v) { clx_free(c, v->a); clx_free(c, v->b); }

typedef struct Out {
    float *rgb, *depth, *acc, *disp, *w, *dsig, *dcl;
} Out;

static Out out_alloc(int R, int S) {
    size_t N = (size_t)R * S;
    Out o = {malloc((size_t)R * 12), malloc((size_t)R * 4), malloc((size_t)R * 4), malloc((size_t)R * 4),
             malloc(N * 4), malloc(N * 4), malloc(N * 12)};
    return o;
}

static void out_free(Out *o) {
    free(o->rgb); free(o->depth); free(o->acc); free(o->disp); free(o->w); free(o->dsig); free(o->dcl);
}

/* Forward then backward on the device (the backward given the device forward's rgb). */
static void run_device(Clx *c, const Batch *bt, float noise, uint32_t seed, uint32_t stream, int white, Out *o) {
    int R = bt->R, S = bt->S;
    size_t N = (size_t)R * S;
    Dev in = dev_upload(c, bt, bt->sig, bt->cl), gr = dev_upload(c, bt, NULL, NULL);
    cl_mem z = clx_alloc_copy(c, bt->z, N * 4), d = clx_alloc_copy(c, bt->d, (size_t)R * 12);
    cl_mem drgb = clx_alloc_copy(c, bt->drgb, (size_t)R * 12);
    cl_mem rgb = clx_alloc(c, (size_t)R * 12), dep = clx_alloc(c, (size_t)R * 4), acc = clx_alloc(c, (size_t)R * 4);
    cl_mem disp = clx_alloc(c, (size_t)R * 4), w = clx_alloc(c, N * 4);
    op_render_fwd(c, R, S, in.rb, z, d, noise, seed, stream, white, rgb, dep, acc, disp, w);
    op_render_bwd(c, R, S, in.rb, z, d, noise, seed, stream, white, rgb, drgb, gr.rb);
    clx_read(c, rgb, o->rgb, (size_t)R * 12);
    clx_read(c, dep, o->depth, (size_t)R * 4);
    clx_read(c, acc, o->acc, (size_t)R * 4);
    clx_read(c, disp, o->disp, (size_t)R * 4);
    clx_read(c, w, o->w, N * 4);
    dev_download(c, bt, &gr, o->dsig, o->dcl);
    dev_free(c, &in); dev_free(c, &gr);
    clx_free(c, z); clx_free(c, d); clx_free(c, drgb); clx_free(c, rgb); clx_free(c, dep); clx_free(c, acc);
    clx_free(c, disp); clx_free(c, w);
}

static void run_ref(const Batch *bt, float noise, uint32_t seed, uint32_t stream, int white, Out *o) {
    ref_render_fwd(bt->R, bt->S, bt->sig, 1, bt->cl, 3, bt->z, bt->d, noise, seed, stream, white, o->rgb, o->depth,
                   o->acc, o->disp, o->w);
    ref_render_bwd(bt->R, bt->S, bt->sig, 1, bt->cl, 3, bt->z, bt->d, noise, seed, stream, white, bt->drgb, o->dsig,
                   1, o->dcl, 3);
}

// ----------------------------------------------------------------------------
// kernel vs float reference

static void check_vs_ref(int interleaved, float noise, int white, float scale) {
    Clx *c = th_cl();
    int R = th_small() ? 8 : 256, S = th_small() ? 16 : 64;
    size_t N = (size_t)R * S;
    Batch bt = make_batch_scaled(R, S, interleaved, noise, 61, 2, scale);
    Out g = out_alloc(R, S), f = out_alloc(R, S);
    run_device(c, &bt, noise, 61, 2, white, &g);
    run_ref(&bt, noise, 61, 2, white, &f);
    char w[96];
#define CHECK(name, a, b, n, at, rt)                                                                     \
    snprintf(w, sizeof w, "%s (noise %g, white %d, interleaved %d)", name, noise, white, interleaved); \
    assert_true(th_allclose(w, a, b, n, at, rt))
    CHECK("rgb", g.rgb, f.rgb, (size_t)R * 3, FWD_ATOL, FWD_RTOL);
    CHECK("depth", g.depth, f.depth, (size_t)R, FWD_ATOL, FWD_RTOL);
    CHECK("acc", g.acc, f.acc, (size_t)R, FWD_ATOL, FWD_RTOL);
    CHECK("disp", g.disp, f.disp, (size_t)R, FWD_ATOL, 1e-4); /* 1/(depth/acc): acc may be small */
    CHECK("weights", g.w, f.w, N, FWD_ATOL, FWD_RTOL);
    CHECK("dsigma_raw", g.dsig, f.dsig, N, BWD_ATOL, BWD_RTOL);
    CHECK("dlogits", g.dcl, f.dcl, N * 3, BWD_ATOL, BWD_RTOL);
#undef CHECK
    out_free(&g); out_free(&f);
    free_batch(&bt);
}

static void test_vs_ref(void **state) {
    (void)state;
    for (int noise = 0; noise < 2; noise++)
        for (int white = 0; white < 2; white++)
            for (int il = 0; il < 2; il++) check_vs_ref(il, noise ? 1.0f : 0.0f, white, 30.0f);
}

/* Nearly opaque rays (sigma up to ~3000: alpha rounds to 1, T underflows), where
 * the kernel's streamed suffix E - P cancels (and is clamped to its bound). */
static void test_opaque_rays(void **state) {
    (void)state;
    check_vs_ref(0, 0.0f, 0, 1000.0f);
    check_vs_ref(1, 1.0f, 1, 1000.0f);
}

/* Every sample's dL/dw_s = g . c_s < 0 (g < 0, no white background): the suffix sums
 * E - P are all negative, so the backward's clamp to [-max|e| T, max|e| T] must keep its
 * lower bound, in every work-item's ray. Intel's OpenCL CPU compiler once read the
 * lower bound -B from another work-item (the B of work-item 0 only, hoisted and negated
 * across the tile loop's barriers) and clamped each negative suffix to -0. */
static void test_negative_suffix(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = th_small() ? 4 : 64, S = 64; /* a whole tile: RENDER_TS work-items a ray */
    size_t N = (size_t)R * S;
    Batch bt = make_batch_scaled(R, S, 0, 0.0f, 91, 4, 5.0f);
    for (int r = 0; r < R; r++)
        for (int k = 0; k < 3; k++) bt.drgb[3 * r + k] = -(0.2f + 0.1f * (float)((r + k) % 5));
    Out g = out_alloc(R, S), f = out_alloc(R, S);
    run_device(c, &bt, 0.0f, 91, 4, 0, &g);
    run_ref(&bt, 0.0f, 91, 4, 0, &f);
    assert_true(th_allclose("weights (negative suffix)", g.w, f.w, N, FWD_ATOL, FWD_RTOL));
    assert_true(th_allclose("dsigma_raw (negative suffix)", g.dsig, f.dsig, N, BWD_ATOL, BWD_RTOL));
    assert_true(th_allclose("dlogits (negative suffix)", g.dcl, f.dcl, N * 3, BWD_ATOL, BWD_RTOL));
    out_free(&g); out_free(&f);
    free_batch(&bt);
}

// ----------------------------------------------------------------------------
// backward vs finite differences (double)

/* L = sum_r drgb_r . rgb_r of ray r, in double, with x perturbed at sample s (what:
 * 0 sigma, 1..3 logit k-1). */
static double ray_loss_d(const Batch *bt, int r, float noise, uint32_t seed, uint32_t stream, int white, int s,
                         int what, double h) {
    int S = bt->S;
    double *sig = malloc((size_t)S * 8), *cl = malloc((size_t)S * 24), *z = malloc((size_t)S * 8), d[3], rgb[3];
    for (int i = 0; i < S; i++) {
        size_t n = (size_t)r * S + i;
        sig[i] = bt->sig[n];
        z[i] = bt->z[n];
        for (int k = 0; k < 3; k++) cl[3 * i + k] = bt->cl[n * 3 + k];
    }
    for (int k = 0; k < 3; k++) d[k] = bt->d[3 * r + k];
    if (what == 0) sig[s] += h;
    else cl[3 * s + what - 1] += h;
    ref_render_ray_d(S, sig, cl, z, d, noise, seed, stream, (uint32_t)(r * S), white, rgb);
    double L = 0;
    for (int k = 0; k < 3; k++) L += bt->drgb[3 * r + k] * rgb[k];
    free(sig); free(cl); free(z);
    return L;
}

static void check_fd(float noise, int white, float scale) {
    Clx *c = th_cl();
    int R = th_small() ? 4 : 32, S = th_small() ? 12 : 64;
    size_t N = (size_t)R * S;
    Batch bt = make_batch_scaled(R, S, 0, noise, 71, 6, scale);
    Out g = out_alloc(R, S);
    run_device(c, &bt, noise, 71, 6, white, &g);
    float *fs = malloc(N * 4), *fc = malloc(N * 12);
    for (int r = 0; r < R; r++)
        for (int s = 0; s < S; s++) {
            size_t n = (size_t)r * S + s;
            for (int what = 0; what < 4; what++) {
                double fd = (ray_loss_d(&bt, r, noise, 71, 6, white, s, what, FD_H) -
                             ray_loss_d(&bt, r, noise, 71, 6, white, s, what, -FD_H)) / (2 * FD_H);
                if (what == 0) fs[n] = (float)fd;
                else fc[n * 3 + what - 1] = (float)fd;
            }
        }
    char w[96];
    snprintf(w, sizeof w, "dsigma_raw vs FD (noise %g, white %d, sigma scale %g)", noise, white, scale);
    assert_true(th_allclose(w, g.dsig, fs, N, FD_ATOL, FD_RTOL));
    snprintf(w, sizeof w, "dlogits vs FD (noise %g, white %d, sigma scale %g)", noise, white, scale);
    assert_true(th_allclose(w, g.dcl, fc, N * 3, FD_ATOL, FD_RTOL));
    free(fs); free(fc);
    out_free(&g);
    free_batch(&bt);
}

static void test_bwd_finite_differences(void **state) {
    (void)state;
    for (int noise = 0; noise < 2; noise++)
        for (int white = 0; white < 2; white++) check_fd(noise ? 1.0f : 0.0f, white, 30.0f);
    check_fd(1.0f, 1, 1000.0f); /* nearly opaque rays */
}

// ----------------------------------------------------------------------------
// hand-worked rays

/* z = [1, 2], d = (0, 0, 2): dist = [2, 2e10]; sigma0 = ln2 / 2 -> alpha0 = 1/2;
 * logits 0 -> c = 1/2. Ray 0: sigma1 = 1 (alpha1 = 1): w = [1/2, 1/2], rgb 1/2,
 * depth 1.5, acc 1, disp 2/3. Ray 1: sigma1 = -1 (alpha1 = 0): w = [1/2, 0],
 * rgb 1/4 (+ 1/2 white), depth 1/2, acc 1/2, disp 1. Ray 2: empty (sigma <= 0):
 * acc 0, disp 1e10 (0/0 treated as below 1e-10). */
static void test_hand_rays(void **state) {
    (void)state;
    Clx *c = th_cl();
    Batch bt = make_batch(3, 2, 0, 0, 1, 1);
    const float z[6] = {1, 2, 1, 2, 1, 2}, sig[6] = {0.34657359f, 1, 0.34657359f, -1, -1, 0};
    memcpy(bt.z, z, sizeof z);
    memcpy(bt.sig, sig, sizeof sig);
    for (int r = 0; r < 3; r++) { bt.d[3 * r] = 0; bt.d[3 * r + 1] = 0; bt.d[3 * r + 2] = 2; }
    memset(bt.cl, 0, 6 * 12);
    for (int white = 0; white < 2; white++) {
        Out g = out_alloc(3, 2);
        run_device(c, &bt, 0, 0, 0, white, &g);
        float wb = white ? 1.0f : 0.0f;
        const float rgb[9] = {0.5f, 0.5f, 0.5f, 0.25f + 0.5f * wb, 0.25f + 0.5f * wb, 0.25f + 0.5f * wb, wb, wb, wb};
        const float depth[3] = {1.5f, 0.5f, 0}, acc[3] = {1, 0.5f, 0}, disp[3] = {2.0f / 3.0f, 1, 1e10f};
        const float w[6] = {0.5f, 0.5f, 0.5f, 0, 0, 0};
        assert_true(th_allclose("hand rgb", g.rgb, rgb, 9, 1e-6, 1e-6));
        assert_true(th_allclose("hand depth", g.depth, depth, 3, 1e-6, 1e-6));
        assert_true(th_allclose("hand acc", g.acc, acc, 3, 1e-6, 1e-6));
        assert_true(th_allclose("hand disp", g.disp, disp, 3, 1e-6, 1e-6));
        assert_true(th_allclose("hand weights", g.w, w, 6, 1e-6, 1e-6));
        out_free(&g);
    }
    free_batch(&bt);
}

// ----------------------------------------------------------------------------
// PyTorch (tests/fixtures/ops_torch.txt)

/* nerf-pytorch raw2outputs (noise 0) and its autograd gradient of sum(g * rgb_map),
 * raw laid out as nerf-pytorch's [r, g, b, sigma] (the interleaved layout). */
static void test_torch_fixture(void **state) {
    (void)state;
    Clx *c = th_cl();
    enum { R = 4, S = 16, N = R * S };
    Batch bt = make_batch(R, S, 1, 0, 0, 0);
    float raw[N * 4], draw[N * 4], want_dsig[N], want_dcl[N * 3], v[N];
    assert_int_equal(ref_fixture("ren_z", bt.z, N), 0);
    assert_int_equal(ref_fixture("ren_d", bt.d, R * 3), 0);
    assert_int_equal(ref_fixture("ren_raw", raw, N * 4), 0);
    assert_int_equal(ref_fixture("ren_g", bt.drgb, R * 3), 0);
    for (int n = 0; n < N; n++) {
        bt.sig[n] = raw[4 * n + 3];
        for (int k = 0; k < 3; k++) bt.cl[3 * n + k] = raw[4 * n + k];
    }
    for (int white = 0; white < 2; white++) {
        Out g = out_alloc(R, S);
        run_device(c, &bt, 0, 0, 0, white, &g);
        char name[32], what[48];
#define CHECK(key, got, cnt, at, rt)                                       \
    snprintf(name, sizeof name, "ren_%s_w%d", key, white);                \
    assert_int_equal(ref_fixture(name, v, cnt), 0);                       \
    snprintf(what, sizeof what, "torch %s (white %d)", key, white);       \
    assert_true(th_allclose(what, got, v, cnt, at, rt))
        CHECK("rgb", g.rgb, R * 3, FWD_ATOL, FWD_RTOL);
        CHECK("depth", g.depth, R, FWD_ATOL, FWD_RTOL);
        CHECK("acc", g.acc, R, FWD_ATOL, FWD_RTOL);
        CHECK("disp", g.disp, R, FWD_ATOL, 1e-4);
        CHECK("weights", g.w, N, FWD_ATOL, FWD_RTOL);
#undef CHECK
        snprintf(name, sizeof name, "ren_draw_w%d", white);
        assert_int_equal(ref_fixture(name, draw, N * 4), 0);
        for (int n = 0; n < N; n++) {
            want_dsig[n] = draw[4 * n + 3];
            for (int k = 0; k < 3; k++) want_dcl[3 * n + k] = draw[4 * n + k];
        }
        assert_true(th_allclose(white ? "torch dsigma_raw (white 1)" : "torch dsigma_raw (white 0)", g.dsig,
                                want_dsig, N, BWD_ATOL, BWD_RTOL));
        assert_true(th_allclose(white ? "torch dlogits (white 1)" : "torch dlogits (white 0)", g.dcl, want_dcl,
                                N * 3, BWD_ATOL, BWD_RTOL));
        out_free(&g);
    }
    free_batch(&bt);
}

// ----------------------------------------------------------------------------
// determinism

static void test_render_bitwise_rerun(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = th_small() ? 8 : 256, S = th_small() ? 16 : 64;
    size_t N = (size_t)R * S;
    Batch bt = make_batch(R, S, 1, 1.0f, 81, 3);
    Out a = out_alloc(R, S), b = out_alloc(R, S);
    run_device(c, &bt, 1.0f, 81, 3, 1, &a);
    run_device(c, &bt, 1.0f, 81, 3, 1, &b);
    assert_memory_equal(a.rgb, b.rgb, (size_t)R * 12);
    assert_memory_equal(a.depth, b.depth, (size_t)R * 4);
    assert_memory_equal(a.disp, b.disp, (size_t)R * 4);
    assert_memory_equal(a.w, b.w, N * 4);
    assert_memory_equal(a.dsig, b.dsig, N * 4);
    assert_memory_equal(a.dcl, b.dcl, N * 12);
    out_free(&a); out_free(&b);
    free_batch(&bt);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_vs_ref),
        cmocka_unit_test(test_opaque_rays),
        cmocka_unit_test(test_negative_suffix),
        cmocka_unit_test(test_bwd_finite_differences),
        cmocka_unit_test(test_hand_rays),
        cmocka_unit_test(test_torch_fixture),
        cmocka_unit_test(test_render_bitwise_rerun),
    };
    return cmocka_run_group_tests_name("render", tests, NULL, NULL);
}
