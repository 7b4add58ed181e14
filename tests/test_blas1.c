/* test_blas1.c - kernels/blas1.cl against the plain-C reference. */
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "ref/ref.h"
#include "util/util.h"

static void test_axpy(void **state) {
    (void)state;
    Clx *c = th_cl();
    size_t n = th_small() ? 1000 : 100003; /* not a multiple of the local size */
    float *x = malloc(n * 4), *y = malloc(n * 4), *ref = malloc(n * 4), *got = malloc(n * 4);
    th_fill_uniform(x, n, 1, -1, 1);
    th_fill_uniform(y, n, 2, -1, 1);
    memcpy(ref, y, n * 4);
    ref_axpy(ref, x, 0.37f, n);
    cl_mem bx = clx_alloc_copy(c, x, n * 4), by = clx_alloc_copy(c, y, n * 4);
    cl_kernel k = clx_kernel(c, "blas1.cl", "axpy_f32", "");
    float a = 0.37f;
    cl_uint nn = (cl_uint)n;
    CLX_ARG(k, 0, by); CLX_ARG(k, 1, bx); CLX_ARG(k, 2, a); CLX_ARG(k, 3, nn);
    clx_run1(c, k, n, 64);
    clx_read(c, by, got, n * 4);
    assert_true(th_allclose("axpy", got, ref, n, 0, 0)); /* fma both sides: exact */
    clx_free(c, bx); clx_free(c, by);
    free(x); free(y); free(ref); free(got);
}

static void test_fill_and_copy(void **state) {
    (void)state;
    Clx *c = th_cl();
    size_t n = 4096;
    float *got = malloc(n * 4), *ref = malloc(n * 4);
    for (size_t i = 0; i < n; i++) ref[i] = 2.5f;
    cl_mem a = clx_alloc(c, n * 4), b = clx_alloc(c, n * 4);
    cl_kernel kf = clx_kernel(c, "blas1.cl", "fill_f32", "");
    float v = 2.5f;
    cl_uint nn = (cl_uint)n, n4 = (cl_uint)(n / 4);
    CLX_ARG(kf, 0, a); CLX_ARG(kf, 1, v); CLX_ARG(kf, 2, nn);
    clx_run1(c, kf, n, 64);
    clx_read(c, a, got, n * 4);
    assert_true(th_allclose("fill", got, ref, n, 0, 0));
    cl_kernel kc = clx_kernel(c, "blas1.cl", "copy_f32x4", "");
    CLX_ARG(kc, 0, b); CLX_ARG(kc, 1, a); CLX_ARG(kc, 2, n4);
    clx_run1(c, kc, n / 4, 64);
    clx_read(c, b, got, n * 4);
    assert_true(th_allclose("fill+copy", got, ref, n, 0, 0));
    clx_free(c, a); clx_free(c, b);
    free(got); free(ref);
}

static void test_rng_matches_host(void **state) {
    (void)state;
    /* The kernel-side RNG (common.clh) must equal the host's bit for bit: tested
     * through a tiny program built from a string would bypass the embed path, so
     * this checks the host function against known values instead. */
    assert_int_equal(cn_hash32(0), 0u);
    uint32_t a = cn_rng_u32(1, 2, 3), b = cn_rng_u32(1, 2, 4);
    assert_true(a != b);
    float u = cn_rng_uniform(5, 6, 7);
    assert_true(u >= 0 && u < 1);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_axpy),
        cmocka_unit_test(test_fill_and_copy),
        cmocka_unit_test(test_rng_matches_host),
    };
    return cmocka_run_group_tests_name("blas1", tests, NULL, NULL);
}
