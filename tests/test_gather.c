/* test_gather.c - kernels/gather.cl (training targets) against a plain-C gather. */
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "util/util.h"

static void test_gather_rgb(void **state) {
    (void)state;
    Clx *c = th_cl();
    /* three "images" of different sizes packed back to back */
    int w[3] = {5, 7, 3}, h[3] = {4, 2, 6};
    uint64_t off[3], total = 0;
    for (int i = 0; i < 3; i++) { off[i] = total; total += (uint64_t)w[i] * h[i] * 3; }
    float *img = malloc(total * sizeof(float));
    th_fill_uniform(img, total, 3, 0, 1);
    int n = th_small() ? 40 : 1000;
    uint32_t *ids = malloc((size_t)n * 2 * sizeof(uint32_t));
    float *ref = malloc((size_t)n * 3 * sizeof(float)), *got = malloc((size_t)n * 3 * sizeof(float));
    for (int i = 0; i < n; i++) {
        uint32_t cam = cn_rng_u32(1, 2, (uint32_t)i) % 3, pix = cn_rng_u32(1, 3, (uint32_t)i) % (uint32_t)(w[cam] * h[cam]);
        ids[2 * i] = cam;
        ids[2 * i + 1] = pix;
        for (int k = 0; k < 3; k++) ref[3 * i + k] = img[off[cam] + (uint64_t)pix * 3 + k];
    }
    cl_mem bi = clx_alloc_copy(c, img, total * sizeof(float)), bo = clx_alloc_copy(c, off, sizeof off);
    cl_mem bid = clx_alloc_copy(c, ids, (size_t)n * 2 * sizeof(uint32_t)), bt = clx_alloc(c, (size_t)n * 3 * sizeof(float));
    cl_kernel k = clx_kernel(c, "gather.cl", "gather_rgb", "");
    cl_uint nn = (cl_uint)n;
    CLX_ARG(k, 0, bi); CLX_ARG(k, 1, bo); CLX_ARG(k, 2, bid); CLX_ARG(k, 3, nn); CLX_ARG(k, 4, bt);
    clx_run1(c, k, (size_t)n, 64);
    clx_read(c, bt, got, (size_t)n * 3 * sizeof(float));
    assert_true(th_allclose("gather_rgb", got, ref, (size_t)n * 3, 0, 0)); /* a copy: exact */
    clx_free(c, bi); clx_free(c, bo); clx_free(c, bid); clx_free(c, bt);
    free(img); free(ids); free(ref); free(got);
}

/* opacities (random_bkgd): camera 1 has none (offset ULONG_MAX: its pixels read 1) */
static void test_gather_alpha(void **state) {
    (void)state;
    Clx *c = th_cl();
    int w[3] = {5, 7, 3}, h[3] = {4, 2, 6};
    uint64_t off[3], total = 0;
    for (int i = 0; i < 3; i++) {
        off[i] = i == 1 ? UINT64_MAX : total;
        if (i != 1) total += (uint64_t)w[i] * h[i];
    }
    float *al = malloc(total * sizeof(float));
    th_fill_uniform(al, total, 4, 0, 1);
    int n = th_small() ? 40 : 1000;
    uint32_t *ids = malloc((size_t)n * 2 * sizeof(uint32_t));
    float *ref = malloc((size_t)n * sizeof(float)), *got = malloc((size_t)n * sizeof(float));
    for (int i = 0; i < n; i++) {
        uint32_t cam = cn_rng_u32(1, 2, (uint32_t)i) % 3, pix = cn_rng_u32(1, 3, (uint32_t)i) % (uint32_t)(w[cam] * h[cam]);
        ids[2 * i] = cam;
        ids[2 * i + 1] = pix;
        ref[i] = cam == 1 ? 1.0f : al[off[cam] + pix];
    }
    cl_mem ba = clx_alloc_copy(c, al, total * sizeof(float)), bo = clx_alloc_copy(c, off, sizeof off);
    cl_mem bid = clx_alloc_copy(c, ids, (size_t)n * 2 * sizeof(uint32_t)), bt = clx_alloc(c, (size_t)n * sizeof(float));
    cl_kernel k = clx_kernel(c, "gather.cl", "gather_alpha", "");
    cl_uint nn = (cl_uint)n;
    CLX_ARG(k, 0, ba); CLX_ARG(k, 1, bo); CLX_ARG(k, 2, bid); CLX_ARG(k, 3, nn); CLX_ARG(k, 4, bt);
    clx_run1(c, k, (size_t)n, 64);
    clx_read(c, bt, got, (size_t)n * sizeof(float));
    assert_true(th_allclose("gather_alpha", got, ref, (size_t)n, 0, 0));
    clx_free(c, ba); clx_free(c, bo); clx_free(c, bid); clx_free(c, bt);
    free(al); free(ids); free(ref); free(got);
}

int main(void) {
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_gather_rgb), cmocka_unit_test(test_gather_alpha)};
    return cmocka_run_group_tests_name("gather", tests, NULL, NULL);
}
