/* test_render_idx.c - a render's coloured samples read in place in the pass-A store:
 * kernels/occgrid.cl live_index against tests/ref/render_idx_ref.c (exact), and
 * kernels/ngp_render.cl composite_weighted through idx against the same kernel on the
 * samples laid out per ray (bit for bit: the same sums in the same order). The model's
 * renders through this path against its other renderers: test_ngp_train. */
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ngp_ops.h"
#include "ref/render_idx_ref.h"
#include "util/util.h"

static NgpOps *ops(void) {
    static NgpOps o;
    static int ready;
    if (!ready) {
        NgpGrid g;
        assert_int_equal(ngp_grid_init(&g, 2, 2, 8, 4, 8), 0);
        assert_int_equal(ngp_ops_init(&o, th_cl(), &g, NGP_BWD_OWNER, 0), 0);
        ready = 1;
    }
    return &o;
}

/* A store of n rows: the samples j = 0..cnt[r]-1 of rays base..base+R-1 at rows of a
 * fixed random permutation, the other rows not kept (K_END) or of rays outside the range
 * (one before, one after); offs the rays' segment starts. */
typedef struct Store {
    int n, R, base, N;
    uint32_t *j, *ray, *offs, *perm; /* perm[p]: the row of the p-th kept sample (ray order) */
} Store;

static void store_make(Store *t, int R, uint32_t seed) {
    t->R = R;
    t->base = 3;
    t->offs = malloc(((size_t)R + 1) * 4);
    t->offs[0] = 0;
    for (int r = 0; r < R; r++) t->offs[r + 1] = t->offs[r] + (r == 1 ? 0 : cn_rng_u32(seed, 0, (uint32_t)r) % 13);
    t->N = (int)t->offs[R];
    t->n = t->N + t->N / 3 + 7;
    t->j = malloc((size_t)t->n * 4);
    t->ray = malloc((size_t)t->n * 4);
    t->perm = malloc((size_t)t->n * 4);
    uint32_t *rows = malloc((size_t)t->n * 4);
    for (int q = 0; q < t->n; q++) rows[q] = (uint32_t)q;
    for (int q = t->n - 1; q > 0; q--) { /* Fisher-Yates */
        uint32_t k = cn_rng_u32(seed, 1, (uint32_t)q) % (uint32_t)(q + 1), x = rows[q];
        rows[q] = rows[k];
        rows[k] = x;
    }
    int p = 0;
    for (int r = 0; r < R; r++)
        for (uint32_t i = t->offs[r]; i < t->offs[r + 1]; i++, p++) {
            uint32_t q = rows[p];
            t->perm[p] = q;
            t->j[q] = i - t->offs[r];
            t->ray[q] = (uint32_t)(t->base + r);
        }
    for (; p < t->n; p++) { /* not kept, or of a ray outside the range */
        uint32_t q = rows[p], kind = (uint32_t)p % 3;
        t->j[q] = kind == 0 ? NGP_K_END : 0;
        t->ray[q] = kind == 1 ? (uint32_t)(t->base - 1) : kind == 2 ? (uint32_t)(t->base + R) : (uint32_t)t->base;
    }
    free(rows);
}

static void store_free(Store *t) { free(t->j); free(t->ray); free(t->offs); free(t->perm); }

static void test_live_index(void **state) {
    (void)state;
    Clx *c = th_cl();
    Store t;
    store_make(&t, th_small() ? 9 : 500, 7);
    size_t nb = (size_t)(t.N ? t.N : 1) * 4;
    uint32_t *ref = malloc(nb), *got = malloc(nb);
    for (int i = 0; i < t.N; i++) ref[i] = 0xdeadbeefu;
    ref_live_index(t.n, (uint32_t)t.base, (uint32_t)t.R, t.j, t.ray, t.offs, ref);
    for (int p = 0; p < t.N; p++) assert_int_equal(ref[p], t.perm[p]); /* every kept sample found, in ray order */
    cl_mem bj = clx_alloc_copy(c, t.j, (size_t)t.n * 4), br = clx_alloc_copy(c, t.ray, (size_t)t.n * 4);
    cl_mem bo = clx_alloc_copy(c, t.offs, ((size_t)t.R + 1) * 4), bi = clx_alloc(c, nb);
    for (int i = 0; i < t.N; i++) got[i] = 0xdeadbeefu;
    clx_write(c, bi, got, nb);
    ngp_live_index(ops(), t.n, t.base, t.R, bj, br, bo, bi);
    clx_read(c, bi, got, nb);
    assert_memory_equal(got, ref, (size_t)t.N * 4);
    clx_free(c, bj); clx_free(c, br); clx_free(c, bo); clx_free(c, bi);
    free(ref); free(got);
    store_free(&t);
}

/* composite_weighted over the samples in ray order (rows 0..N-1) and over the same
 * samples at the store's rows perm[] read through idx: equal bits. */
static void test_composite_weighted_idx(void **state) {
    (void)state;
    Clx *c = th_cl();
    Store t;
    store_make(&t, th_small() ? 9 : 500, 11);
    int Rall = t.base + t.R + 1;
    size_t L = ngp_ld((size_t)t.n), nr = (size_t)Rall;
    float *w = calloc(L, 4), *rgb = calloc(3 * L, 4), *w2 = calloc(L, 4), *rgb2 = calloc(3 * L, 4);
    float *T = malloc(nr * 4), *aa = malloc(nr * 4), *ad = malloc(nr * 4), *d = malloc(nr * 12), bg[3] = {0.25f, 0.5f, 1};
    for (int p = 0; p < t.N; p++) {
        w[p] = 0.1f * cn_rng_uniform(13, 0, (uint32_t)p);
        for (int k = 0; k < 3; k++) rgb[(size_t)k * L + p] = cn_rng_uniform(13, 1 + (uint32_t)k, (uint32_t)p);
        uint32_t q = t.perm[p];
        w2[q] = w[p];
        for (int k = 0; k < 3; k++) rgb2[(size_t)k * L + q] = rgb[(size_t)k * L + p];
    }
    for (int r = 0; r < Rall; r++) {
        T[r] = cn_rng_uniform(13, 5, (uint32_t)r);
        aa[r] = 1.0f - T[r];
        ad[r] = 3.0f * aa[r];
        for (int k = 0; k < 3; k++) d[3 * r + k] = 2.0f * cn_rng_uniform(13, 6 + (uint32_t)k, (uint32_t)r) - 1.0f;
    }
    cl_mem bo = clx_alloc_copy(c, t.offs, ((size_t)t.R + 1) * 4), bi = clx_alloc_copy(c, t.perm, (size_t)t.n * 4);
    cl_mem bw = clx_alloc_copy(c, w, L * 4), brgb = clx_alloc_copy(c, rgb, 3 * L * 4);
    cl_mem bw2 = clx_alloc_copy(c, w2, L * 4), brgb2 = clx_alloc_copy(c, rgb2, 3 * L * 4);
    cl_mem bT = clx_alloc_copy(c, T, nr * 4), baa = clx_alloc_copy(c, aa, nr * 4), bad = clx_alloc_copy(c, ad, nr * 4);
    cl_mem bd = clx_alloc_copy(c, d, nr * 12);
    float *z = calloc(nr * 3, 4), *g[2][4];
    cl_mem out[2][4];
    for (int v = 0; v < 2; v++)
        for (int i = 0; i < 4; i++) out[v][i] = clx_alloc_copy(c, z, nr * 12);
    ngp_composite_weighted(ops(), t.R, t.base, bo, (int)L, bw, brgb, bT, baa, bad, bd, bg, out[0][0], out[0][1],
                           out[0][2], out[0][3]);
    ngp_composite_weighted_idx(ops(), t.R, t.base, bo, (int)L, bw2, brgb2, bT, baa, bad, bd, bg, out[1][0], out[1][1],
                               out[1][2], out[1][3], bi);
    for (int v = 0; v < 2; v++)
        for (int i = 0; i < 4; i++) {
            g[v][i] = malloc(nr * 12);
            clx_read(c, out[v][i], g[v][i], nr * 12);
        }
    assert_memory_equal(g[0][0], g[1][0], nr * 12);
    for (int i = 1; i < 4; i++) assert_memory_equal(g[0][i], g[1][i], nr * 4);
    int coloured = 0; /* the case was there: rays with samples got their colour from them */
    for (int r = 0; r < t.R; r++) coloured += t.offs[r + 1] > t.offs[r] && g[0][0][3 * (t.base + r)] != T[t.base + r] * bg[0];
    assert_true(coloured > 0);
    for (int v = 0; v < 2; v++)
        for (int i = 0; i < 4; i++) { clx_free(c, out[v][i]); free(g[v][i]); }
    clx_free(c, bo); clx_free(c, bi); clx_free(c, bw); clx_free(c, brgb); clx_free(c, bw2); clx_free(c, brgb2);
    clx_free(c, bT); clx_free(c, baa); clx_free(c, bad); clx_free(c, bd);
    free(w); free(rgb); free(w2); free(rgb2); free(T); free(aa); free(ad); free(d); free(z);
    store_free(&t);
}

static int teardown(void **state) {
    (void)state;
    ngp_ops_free(ops());
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_live_index),
        cmocka_unit_test(test_composite_weighted_idx),
    };
    return cmocka_run_group_tests_name("render_idx", tests, NULL, teardown);
}
