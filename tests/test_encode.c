/* test_encode.c - kernels/encode.cl (op_encode_points, op_encode_dirs) against the
 * plain-C transcription of nerf-pytorch's Embedder, written into a wider matrix
 * (leading dim and offset) whose other cells must stay untouched, a hand-checked
 * row, PyTorch's values (tests/fixtures/ops_torch.txt), and bit-for-bit reruns. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ops.h"
#include "ref/ops_ref.h"
#include "util/util.h"

#define SENTINEL (-12345.0f)

/* encode.cl's own sin/cos are within 4e-7 absolute for |2^l x| <= 12868 (the
 * reference uses libm sinf/cosf); the x columns are exact. */
#define ENC_ATOL 5e-7
#define ENC_RTOL 1e-6

typedef struct Rays {
    int R, S;
    float *o, *d, *vd, *z;
} Rays;

/* Origins in [-span, span)^3 (points up to about span + 9 per axis). */
static Rays make_rays_span(int R, int S, float span) {
    Rays a = {R, S, malloc((size_t)R * 12), malloc((size_t)R * 12), malloc((size_t)R * 12), malloc((size_t)R * S * 4)};
    th_fill_uniform(a.o, (size_t)R * 3, 41, -span, span);
    th_fill_uniform(a.d, (size_t)R * 3, 42, -1.5f, 1.5f);
    th_fill_uniform(a.vd, (size_t)R * 3, 43, -1, 1);
    th_fill_uniform(a.z, (size_t)R * S, 44, 2, 6);
    return a;
}

static Rays make_rays(int R, int S) { return make_rays_span(R, S, 4); }

static void free_rays(Rays *a) { free(a->o); free(a->d); free(a->vd); free(a->z); }

/* Runs one encoder into an N x ld matrix at offset off (pre-filled with SENTINEL). */
static void run_encode(Clx *c, const Rays *a, int dirs, int L, int inc, int ld, int off, float *out) {
    size_t N = (size_t)a->R * a->S, tot = off + N * ld;
    for (size_t i = 0; i < tot; i++) out[i] = SENTINEL;
    cl_mem bo = clx_alloc_copy(c, a->o, (size_t)a->R * 12), bd = clx_alloc_copy(c, a->d, (size_t)a->R * 12);
    cl_mem bv = clx_alloc_copy(c, a->vd, (size_t)a->R * 12), bz = clx_alloc_copy(c, a->z, N * 4);
    cl_mem bout = clx_alloc_copy(c, out, tot * 4);
    if (dirs) op_encode_dirs(c, a->R, a->S, bv, L, inc, dp(bout, (size_t)off), ld);
    else op_encode_points(c, a->R, a->S, bo, bd, bz, L, inc, dp(bout, (size_t)off), ld);
    clx_read(c, bout, out, tot * 4);
    clx_free(c, bo); clx_free(c, bd); clx_free(c, bv); clx_free(c, bz); clx_free(c, bout);
}

static void check_encoder(int dirs, int L, int inc, float span) {
    Clx *c = th_cl();
    int R = th_small() ? 4 : 256, S = th_small() ? 8 : 64;
    Rays a = make_rays_span(R, S, span);
    int W = enc_width(L, inc), ld = W + 5, off = 7;
    size_t N = (size_t)R * S, tot = off + N * ld;
    float *got = malloc(tot * 4), *ref = malloc(N * ld * 4), *g = malloc(N * W * 4), *rf = malloc(N * W * 4);
    run_encode(c, &a, dirs, L, inc, ld, off, got);
    if (dirs) ref_encode_dirs(R, S, a.vd, L, inc, ref, ld);
    else ref_encode_points(R, S, a.o, a.d, a.z, L, inc, ref, ld);
    for (int i = 0; i < off; i++) assert_true(got[i] == SENTINEL);
    for (size_t n = 0; n < N; n++) {
        memcpy(g + n * W, got + off + n * ld, (size_t)W * 4);
        memcpy(rf + n * W, ref + n * ld, (size_t)W * 4);
        for (int j = W; j < ld; j++) assert_true(got[off + n * ld + j] == SENTINEL);
    }
    char what[64];
    snprintf(what, sizeof what, "%s L=%d inc=%d span %g", dirs ? "dirs" : "points", L, inc, span);
    assert_true(th_allclose(what, g, rf, N * W, ENC_ATOL, ENC_RTOL));
    free(got); free(ref); free(g); free(rf);
    free_rays(&a);
}

static void test_points(void **state) {
    (void)state;
    check_encoder(0, 10, 1, 4);
    check_encoder(0, 10, 0, 4);
    check_encoder(0, 1, 1, 4);
    check_encoder(0, 10, 1, 16); /* |x| up to 25: 2^9 x up to the 12868 of the accurate range */
}

static void test_dirs(void **state) {
    (void)state;
    check_encoder(1, 4, 1, 4);
    check_encoder(1, 4, 0, 4);
}

/* One point worked by hand: x = o + d z = (0.5, -1, 2) with L = 2:
 * [x, sin x, cos x, sin 2x, cos 2x], each computed in double. */
static void test_points_hand_row(void **state) {
    (void)state;
    Clx *c = th_cl();
    Rays a = make_rays(1, 1);
    a.o[0] = 0.5f; a.o[1] = -1.0f; a.o[2] = 1.0f;
    a.d[0] = 0.0f; a.d[1] = 0.0f; a.d[2] = 0.25f;
    a.z[0] = 4.0f;
    float got[15 + 1];
    run_encode(c, &a, 0, 2, 1, 15, 1, got);
    const double x[3] = {0.5, -1.0, 2.0};
    float want[15];
    for (int k = 0; k < 3; k++) {
        want[k] = (float)x[k];
        want[3 + k] = (float)sin(x[k]);
        want[6 + k] = (float)cos(x[k]);
        want[9 + k] = (float)sin(2 * x[k]);
        want[12 + k] = (float)cos(2 * x[k]);
    }
    assert_true(th_allclose("hand row", got + 1, want, 15, ENC_ATOL, ENC_RTOL));
    free_rays(&a);
}

/* nerf-pytorch's Embedder in torch (tests/fixtures/ops_torch.txt): 2 rays x 3 samples. */
static void test_torch_fixture(void **state) {
    (void)state;
    Clx *c = th_cl();
    Rays a = make_rays(2, 3);
    assert_int_equal(ref_fixture("enc_o", a.o, 6), 0);
    assert_int_equal(ref_fixture("enc_d", a.d, 6), 0);
    assert_int_equal(ref_fixture("enc_vd", a.vd, 6), 0);
    assert_int_equal(ref_fixture("enc_z", a.z, 6), 0);
    float got[6 * 63], want[6 * 63];
    run_encode(c, &a, 0, 10, 1, 63, 0, got);
    assert_int_equal(ref_fixture("enc_points", want, 6 * 63), 0);
    assert_true(th_allclose("torch points L=10", got, want, 6 * 63, ENC_ATOL, ENC_RTOL));
    run_encode(c, &a, 1, 4, 1, 27, 0, got);
    assert_int_equal(ref_fixture("enc_dirs", want, 6 * 27), 0);
    assert_true(th_allclose("torch dirs L=4", got, want, 6 * 27, ENC_ATOL, ENC_RTOL));
    free_rays(&a);
}

static void test_encode_bitwise_rerun(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = th_small() ? 4 : 256, S = th_small() ? 8 : 64;
    Rays a = make_rays(R, S);
    for (int dirs = 0; dirs < 2; dirs++) {
        int W = enc_width(dirs ? 4 : 10, 1);
        size_t tot = (size_t)R * S * W;
        float *o1 = malloc(tot * 4), *o2 = malloc(tot * 4);
        run_encode(c, &a, dirs, dirs ? 4 : 10, 1, W, 0, o1);
        run_encode(c, &a, dirs, dirs ? 4 : 10, 1, W, 0, o2);
        assert_memory_equal(o1, o2, tot * 4);
        free(o1); free(o2);
    }
    free_rays(&a);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_points),
        cmocka_unit_test(test_dirs),
        cmocka_unit_test(test_points_hand_row),
        cmocka_unit_test(test_torch_fixture),
        cmocka_unit_test(test_encode_bitwise_rerun),
    };
    return cmocka_run_group_tests_name("encode", tests, NULL, NULL);
}
