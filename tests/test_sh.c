/* test_sh.c - kernels/sh.cl against tests/ref/ngp_ref.c: degree-4 spherical
 * harmonics of unit directions, per sample through a ray index and per ray; and two
 * properties of the reference (band 0 is constant, and the sum of squares of each
 * band l is (2l+1)/(4 pi): the addition theorem). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ngp_ops.h"
#include "ref/ngp_ref.h"
#include "util/util.h"

/* Zeroes a buffer by a write from the host (Oclgrind mistracks clEnqueueFillBuffer). */
static void zero_buf(Clx *c, cl_mem m, size_t bytes) {
    void *z = calloc(bytes ? bytes : 1, 1);
    clx_write(c, m, z, bytes);
    free(z);
}

static void unit_dirs(float *vd, int R, uint32_t seed) {
    th_fill_uniform(vd, (size_t)R * 3, seed, -1, 1);
    for (int r = 0; r < R; r++) {
        float *v = vd + 3 * r, l = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (l < 1e-3f) { v[0] = 1; v[1] = 0; v[2] = 0; l = 1; }
        for (int a = 0; a < 3; a++) v[a] /= l;
    }
}

static void test_reference_properties(void **state) {
    (void)state;
    float vd[3 * 50];
    unit_dirs(vd, 50, 3);
    for (int r = 0; r < 50; r++) {
        double o[16];
        ref_ngp_sh(vd[3 * r], vd[3 * r + 1], vd[3 * r + 2], o);
        assert_true(fabs(o[0] - 0.5 / sqrt(M_PI)) < 1e-12);
        int first = 0;
        for (int l = 0; l < 4; l++) {
            double s = 0;
            for (int k = first; k < first + 2 * l + 1; k++) s += o[k] * o[k];
            assert_true(fabs(s - (2 * l + 1) / (4 * M_PI)) < 1e-6);
            first += 2 * l + 1;
        }
    }
}

static void test_sh_kernel(void **state) {
    (void)state;
    Clx *c = th_cl();
    NgpGrid g;
    assert_int_equal(ngp_grid_init(&g, 2, 2, 8, 4, 8), 0);
    NgpOps o;
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 0), 0);
    int R = th_small() ? 16 : 500, N = th_small() ? 40 : 3000, ld = (int)ngp_ld((size_t)N), row0 = 5;
    float *vd = malloc((size_t)R * 3 * 4);
    unit_dirs(vd, R, 9);
    uint32_t *ids = malloc((size_t)N * 4);
    for (int n = 0; n < N; n++) ids[n] = cn_rng_u32(4, 0, (uint32_t)n) % (uint32_t)R;
    size_t rows = (size_t)row0 + 16;
    cl_mem bvd = clx_alloc_copy(c, vd, (size_t)R * 12), bid = clx_alloc_copy(c, ids, (size_t)N * 4);
    cl_mem out = clx_alloc(c, rows * ld * 4);
    zero_buf(c, out, rows * ld * 4);
    float *got = malloc(rows * ld * 4), *a = malloc((size_t)N * 16 * 4), *b = malloc((size_t)N * 16 * 4);
    for (int mode = 0; mode < 2; mode++) { /* 0: through ray ids; 1: sample n of ray ray_base + n */
        int n_s = mode ? R - 3 : N, base = 3;
        ngp_sh_fwd(&o, n_s, ld, mode ? NULL : bid, base, bvd, out, row0);
        clx_read(c, out, got, rows * ld * 4);
        for (int n = 0; n < n_s; n++) {
            int r = mode ? base + n : (int)ids[n];
            double ref[16];
            ref_ngp_sh(vd[3 * r], vd[3 * r + 1], vd[3 * r + 2], ref);
            for (int k = 0; k < 16; k++) {
                a[(size_t)n * 16 + k] = got[(size_t)(row0 + k) * ld + n];
                b[(size_t)n * 16 + k] = (float)ref[k];
            }
        }
        assert_true(th_allclose(mode ? "sh per ray" : "sh by ray id", a, b, (size_t)n_s * 16, 1e-6, 1e-5));
    }
    /* rows below row0 untouched */
    for (size_t i = 0; i < (size_t)row0 * ld; i++) assert_true(got[i] == 0.0f);
    clx_free(c, bvd); clx_free(c, bid); clx_free(c, out);
    free(vd); free(ids); free(got); free(a); free(b);
    ngp_ops_free(&o);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reference_properties),
        cmocka_unit_test(test_sh_kernel),
    };
    return cmocka_run_group_tests_name("sh", tests, NULL, NULL);
}
