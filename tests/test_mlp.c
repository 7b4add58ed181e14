/* test_mlp.c - kernels/mlp.cl (src/model/mlp.h) against the double-accumulated
 * plain-C reference: forward, input gradient and weight/bias gradient for the
 * vanilla model's layer shapes and odd ones (edges, narrow heads, concatenation,
 * offsets and padded leading dimensions, masks, accumulate), under the device's
 * tunables and the CPU-style, GPU-style and small-block ones; a finite-difference
 * check of the backward in double; bit-identical repeats; bad tunables.
 *
 * Tolerance (every product): |got - ref| <= 1e-4 + 1e-4 |ref| (float sums of up to
 * 319 terms for forward/dX, up to 9000 for dW, against double sums). Whole buffers are
 * compared, so padding and data before the offsets must stay untouched. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/mlp.h"
#include "ref/mlp_ref.h"
#include "util/util.h"

#define ATOL 1e-4
#define RTOL 1e-4

typedef struct Case {
    const char *name;
    int N, k1, k2, M, relu;
} Case;

/* Full-size cases (PoCL) and their shrunken versions (Oclgrind). */
static const Case cases_full[] = {
    {"layer0 63->256", 1000, 63, 0, 256, 1},
    {"skip 63+256->256", 1000, 63, 256, 256, 1},
    {"feature 256->256 linear", 1000, 256, 0, 256, 0},
    {"views 256+27->128", 1000, 256, 27, 128, 1},
    {"sigma 256->1", 1000, 256, 0, 1, 0},
    {"rgb 128->3", 1000, 128, 0, 3, 0},
    {"odd 5+3->17", 37, 5, 3, 17, 1},
    {"tiny 3->1", 1, 3, 0, 1, 1},
    {"narrow 20->15", 130, 20, 0, 15, 1},
    {"chunks 40->33", 9000, 40, 0, 33, 1},
};
static const Case cases_small[] = {
    {"layer0 63->70", 37, 63, 0, 70, 1},
    {"skip 20+33->70", 19, 20, 33, 70, 1},
    {"views 40+27->17 linear", 11, 40, 27, 17, 0},
    {"sigma 40->1", 23, 40, 0, 1, 0},
    {"rgb 20->3", 23, 20, 0, 3, 0},
    {"odd 5+3->17", 13, 5, 3, 17, 1},
    {"tiny 3->1", 1, 3, 0, 1, 1},
    {"narrow 20->15", 9, 20, 0, 15, 1},
};

static const Case *cases(int *n, int small) {
    if (small || th_small()) {
        *n = (int)(sizeof cases_small / sizeof cases_small[0]);
        return cases_small;
    }
    *n = (int)(sizeof cases_full / sizeof cases_full[0]);
    return cases_full;
}

// ----------------------------------------------------------------------------
// host copies of one layer's operands, with offsets and padded leading dims

typedef struct Layer {
    Case cs;
    int K, ld1, ld2, ldy, ldx1, ldx2;
    size_t o1, o2, ow, ob, oy, odx1, odx2, odw, odb; /* offsets in floats */
    size_t n1, n2, np, ny, ndx1, ndx2, ng;           /* buffer lengths in floats */
    float *x1, *x2, *P, *Y, *dY, *G;                 /* P: W and b; G: dW and db */
} Layer;

static float *alloc_fill(size_t n, uint32_t seed, float lo, float hi) {
    float *p = cn_malloc(n * sizeof *p);
    th_fill_uniform(p, n, seed, lo, hi);
    return p;
}

static void layer_init(Layer *L, const Case *cs, uint32_t seed) {
    memset(L, 0, sizeof *L);
    L->cs = *cs;
    int N = cs->N, M = cs->M;
    L->K = cs->k1 + cs->k2;
    L->ld1 = cs->k1 + 3; L->ld2 = cs->k2 + 1; L->ldy = M + 2; L->ldx1 = cs->k1 + 1; L->ldx2 = cs->k2 + 2;
    L->o1 = 5; L->o2 = 7; L->ow = 11; L->ob = L->ow + (size_t)M * L->K + 2; L->oy = 3;
    L->odx1 = 2; L->odx2 = 4; L->odw = 6; L->odb = L->odw + (size_t)M * L->K + 1;
    L->n1 = L->o1 + (size_t)N * L->ld1 + 4;
    L->n2 = L->o2 + (size_t)N * L->ld2 + 4;
    L->np = L->ob + M + 3;
    L->ny = L->oy + (size_t)N * L->ldy + 4;
    L->ndx1 = L->odx1 + (size_t)N * L->ldx1 + 4;
    L->ndx2 = L->odx2 + (size_t)N * L->ldx2 + 4;
    L->ng = L->odb + M + 3;
    float wb = 1.0f / sqrtf((float)L->K);
    L->x1 = alloc_fill(L->n1, seed + 1, -1, 1);
    L->x2 = alloc_fill(L->n2, seed + 2, -1, 1);
    L->P = alloc_fill(L->np, seed + 3, -wb, wb);
    L->dY = alloc_fill(L->ny, seed + 4, -1, 1);
    L->G = alloc_fill(L->ng, seed + 5, -1, 1);
    /* Y for the backward masks: the reference forward (exact zeros where ReLU clamps) */
    L->Y = alloc_fill(L->ny, seed + 6, -1, 1);
    ref_mlp_fwd(N, L->x1 + L->o1, L->ld1, cs->k1, L->x2 + L->o2, L->ld2, cs->k2, L->P + L->ow, L->P + L->ob, M,
                L->Y + L->oy, L->ldy, 1);
}

static void layer_free(Layer *L) {
    free(L->x1); free(L->x2); free(L->P); free(L->Y); free(L->dY); free(L->G);
}

static cl_mem upload(Clx *c, const float *h, size_t n) { return clx_alloc_copy(c, h, n * sizeof *h); }

static float *download(Clx *c, cl_mem m, size_t n) {
    float *h = cn_malloc(n * sizeof *h);
    clx_read(c, m, h, n * sizeof *h);
    return h;
}

static MlpIn layer_in(const Layer *L, cl_mem x1, cl_mem x2) {
    MlpIn in = {dp(x1, L->o1), L->cs.k1, L->ld1, L->cs.k2 ? dp(x2, L->o2) : dp_null(), L->cs.k2, L->ld2};
    return in;
}

// ----------------------------------------------------------------------------
// the three products of one layer against the reference

static int check_fwd(Clx *c, const Layer *L) {
    const Case *cs = &L->cs;
    cl_mem x1 = upload(c, L->x1, L->n1), x2 = upload(c, L->x2, L->n2), P = upload(c, L->P, L->np);
    float *ref = alloc_fill(L->ny, 99, -9, 9);
    cl_mem Y = upload(c, ref, L->ny);
    mlp_fwd(c, cs->N, layer_in(L, x1, x2), dp(P, L->ow), dp(P, L->ob), cs->M, dp(Y, L->oy), L->ldy, cs->relu);
    float *got = download(c, Y, L->ny);
    ref_mlp_fwd(cs->N, L->x1 + L->o1, L->ld1, cs->k1, L->x2 + L->o2, L->ld2, cs->k2, L->P + L->ow, L->P + L->ob,
                cs->M, ref + L->oy, L->ldy, cs->relu);
    char what[128];
    snprintf(what, sizeof what, "forward %s", cs->name);
    int ok = th_allclose(what, got, ref, L->ny, ATOL, RTOL);
    clx_free(c, x1); clx_free(c, x2); clx_free(c, P); clx_free(c, Y);
    free(ref); free(got);
    return ok;
}

static int check_bwd_data(Clx *c, const Layer *L, int has1, int has2, int accumulate) {
    const Case *cs = &L->cs;
    const float *Ym = cs->relu ? L->Y + L->oy : NULL;
    cl_mem dY = upload(c, L->dY, L->ny), Y = upload(c, L->Y, L->ny), P = upload(c, L->P, L->np);
    float *r1 = alloc_fill(L->ndx1, 7, -1, 1), *r2 = alloc_fill(L->ndx2, 8, -1, 1);
    cl_mem dx1 = upload(c, r1, L->ndx1), dx2 = upload(c, r2, L->ndx2);
    mlp_bwd_data(c, cs->N, dp(dY, L->oy), L->ldy, cs->relu ? dp(Y, L->oy) : dp_null(), cs->M, dp(P, L->ow), cs->k1,
                 cs->k2, has1 ? dp(dx1, L->odx1) : dp_null(), L->ldx1, has2 ? dp(dx2, L->odx2) : dp_null(), L->ldx2,
                 accumulate);
    float *g1 = download(c, dx1, L->ndx1), *g2 = download(c, dx2, L->ndx2);
    ref_mlp_bwd_data(cs->N, L->dY + L->oy, L->ldy, Ym, cs->M, L->P + L->ow, cs->k1, cs->k2,
                     has1 ? r1 + L->odx1 : NULL, L->ldx1, has2 ? r2 + L->odx2 : NULL, L->ldx2, accumulate);
    char what[160];
    snprintf(what, sizeof what, "dX1 %s (dX1 %d dX2 %d accumulate %d)", cs->name, has1, has2, accumulate);
    int ok = th_allclose(what, g1, r1, L->ndx1, ATOL, RTOL);
    snprintf(what, sizeof what, "dX2 %s (dX1 %d dX2 %d accumulate %d)", cs->name, has1, has2, accumulate);
    ok &= th_allclose(what, g2, r2, L->ndx2, ATOL, RTOL);
    clx_free(c, dY); clx_free(c, Y); clx_free(c, P); clx_free(c, dx1); clx_free(c, dx2);
    free(r1); free(r2); free(g1); free(g2);
    return ok;
}

static int check_bwd_weights(Clx *c, const Layer *L, int accumulate) {
    const Case *cs = &L->cs;
    const float *Ym = cs->relu ? L->Y + L->oy : NULL;
    cl_mem dY = upload(c, L->dY, L->ny), Y = upload(c, L->Y, L->ny);
    cl_mem x1 = upload(c, L->x1, L->n1), x2 = upload(c, L->x2, L->n2), G = upload(c, L->G, L->ng);
    mlp_bwd_weights(c, cs->N, dp(dY, L->oy), L->ldy, cs->relu ? dp(Y, L->oy) : dp_null(), cs->M, layer_in(L, x1, x2),
                    dp(G, L->odw), dp(G, L->odb), accumulate);
    float *got = download(c, G, L->ng), *ref = cn_malloc(L->ng * sizeof *ref);
    memcpy(ref, L->G, L->ng * sizeof *ref);
    ref_mlp_bwd_weights(cs->N, L->dY + L->oy, L->ldy, Ym, cs->M, L->x1 + L->o1, L->ld1, cs->k1, L->x2 + L->o2,
                        L->ld2, cs->k2, ref + L->odw, ref + L->odb, accumulate);
    char what[128];
    snprintf(what, sizeof what, "dW, db %s (accumulate %d)", cs->name, accumulate);
    int ok = th_allclose(what, got, ref, L->ng, ATOL, RTOL);
    clx_free(c, dY); clx_free(c, Y); clx_free(c, x1); clx_free(c, x2); clx_free(c, G);
    free(got); free(ref);
    return ok;
}

/* Every product of every case; returns the number of failed checks. */
static int check_all(Clx *c, int products, int small) {
    int n, bad = 0;
    const Case *cs = cases(&n, small);
    for (int i = 0; i < n; i++) {
        Layer L;
        layer_init(&L, &cs[i], 100 + 10 * (uint32_t)i);
        if (products & 1) bad += !check_fwd(c, &L);
        if (products & 2) {
            bad += !check_bwd_data(c, &L, 1, L.cs.k2 > 0, 0);
            bad += !check_bwd_data(c, &L, L.cs.k2 == 0, L.cs.k2 > 0, 1);
        }
        if (products & 4) {
            bad += !check_bwd_weights(c, &L, 0);
            bad += !check_bwd_weights(c, &L, 1);
        }
        layer_free(&L);
    }
    return bad;
}

static void configure(Clx *c, const char *opts) {
    if (mlp_configure(c, opts) != 0) fail_msg("mlp_configure(%s): %s", opts ? opts : "defaults", cn_errmsg());
}

// ----------------------------------------------------------------------------
// tests

static void test_forward(void **state) {
    (void)state;
    Clx *c = th_cl();
    configure(c, NULL);
    assert_int_equal(check_all(c, 1, 0), 0);
}

static void test_bwd_data(void **state) {
    (void)state;
    Clx *c = th_cl();
    configure(c, NULL);
    assert_int_equal(check_all(c, 2, 0), 0);
}

static void test_bwd_weights(void **state) {
    (void)state;
    Clx *c = th_cl();
    configure(c, NULL);
    assert_int_equal(check_all(c, 4, 0), 0);
}

/* The other code paths whatever the device: CPU style (staged dZ, loops over column
 * tiles), GPU style (a tile per work-item, inline masks, float4), small staged blocks
 * and chunks (several blocks per reduction, several partial sums); on the small cases. */
static void test_other_tunables(void **state) {
    (void)state;
    Clx *c = th_cl();
    const char *cfgs[] = {
        "-DMLP_STAGE=1 -DMLP_VW=16 -DMLP_TR=6 -DMLP_NV=4",
        "-DMLP_STAGE=0 -DMLP_VW=4 -DMLP_TR=4 -DMLP_NV=2 -DMLP_LR=8 -DMLP_NB=16 -DMLP_CHUNK=96",
        "-DMLP_STAGE=1 -DMLP_VW=8 -DMLP_TR=3 -DMLP_NV=2 -DMLP_PB=16 -DMLP_NB=4 -DMLP_CHUNK=12",
    };
    int bad = 0;
    for (int i = 0; i < 3; i++) {
        configure(c, cfgs[i]);
        int b = check_all(c, 7, 1);
        if (b) print_error("tunables '%s': %d checks failed\n", cfgs[i], b);
        bad += b;
    }
    configure(c, NULL);
    assert_int_equal(bad, 0);
}

/* Central differences of L = sum G .* Y in double on a tiny layer with a skip
 * concatenation: the reference backward (tolerance 1e-7 abs + 1e-6 rel), then the
 * kernels' float backward against the same differences (1e-4 abs + 1e-3 rel). */
static void test_finite_differences(void **state) {
    (void)state;
    Clx *c = th_cl();
    configure(c, NULL);
    enum { N = 3, K1 = 3, K2 = 2, K = K1 + K2, M = 5 };
    double X[N * K], W[M * K], b[M], G[N * M], Y[N * M];
    float xf[N * K], wf[M * K + M], gf[N * M];
    for (uint32_t seed = 1;; seed++) { /* no pre-activation within 0.02 of the ReLU kink */
        for (int i = 0; i < N * K; i++) X[i] = 2 * cn_rng_uniform(seed, 1, i) - 1;
        for (int i = 0; i < M * K; i++) W[i] = 2 * cn_rng_uniform(seed, 2, i) - 1;
        for (int i = 0; i < M; i++) b[i] = 2 * cn_rng_uniform(seed, 3, i) - 1;
        for (int i = 0; i < N * M; i++) G[i] = 2 * cn_rng_uniform(seed, 4, i) - 1;
        /* round to float so that the kernels see the same layer */
        for (int i = 0; i < N * K; i++) X[i] = xf[i] = (float)X[i];
        for (int i = 0; i < M * K; i++) W[i] = wf[i] = (float)W[i];
        for (int i = 0; i < M; i++) b[i] = wf[M * K + i] = (float)b[i];
        for (int i = 0; i < N * M; i++) G[i] = gf[i] = (float)G[i];
        ref_mlp_fwd_d(N, X, K, W, b, M, Y, 0);
        int near_kink = 0;
        for (int i = 0; i < N * M; i++) near_kink |= fabs(Y[i]) < 0.02;
        if (!near_kink) break;
    }
    double dX[N * K], dW[M * K], db[M], fd[N * K + M * K + M];
    ref_mlp_bwd_d(N, X, K, W, b, M, G, 1, dX, dW, db);
    double *params[3] = {X, W, b};
    int counts[3] = {N * K, M * K, M};
    const double h = 1e-6;
    int at = 0;
    for (int p = 0; p < 3; p++)
        for (int i = 0; i < counts[p]; i++, at++) {
            double keep = params[p][i], lp = 0, lm = 0;
            params[p][i] = keep + h;
            ref_mlp_fwd_d(N, X, K, W, b, M, Y, 1);
            for (int j = 0; j < N * M; j++) lp += G[j] * Y[j];
            params[p][i] = keep - h;
            ref_mlp_fwd_d(N, X, K, W, b, M, Y, 1);
            for (int j = 0; j < N * M; j++) lm += G[j] * Y[j];
            params[p][i] = keep;
            fd[at] = (lp - lm) / (2 * h);
        }
    double an[N * K + M * K + M];
    memcpy(an, dX, sizeof dX);
    memcpy(an + N * K, dW, sizeof dW);
    memcpy(an + N * K + M * K, db, sizeof db);
    assert_true(th_allclose_d("reference backward vs finite differences", an, fd, N * K + M * K + M, 1e-7, 1e-6));

    /* the kernels: X1 | X2 in separate buffers, mask from the kernels' own forward */
    float x1f[N * K1], x2f[N * K2];
    for (int n = 0; n < N; n++)
        for (int k = 0; k < K; k++) *(k < K1 ? &x1f[n * K1 + k] : &x2f[n * K2 + k - K1]) = xf[n * K + k];
    cl_mem bx1 = clx_alloc_copy(c, x1f, sizeof x1f), bx2 = clx_alloc_copy(c, x2f, sizeof x2f);
    cl_mem bp = clx_alloc_copy(c, wf, sizeof wf), by = clx_alloc(c, sizeof gf), bg = clx_alloc_copy(c, gf, sizeof gf);
    cl_mem bdx1 = clx_alloc(c, sizeof x1f), bdx2 = clx_alloc(c, sizeof x2f), bgw = clx_alloc(c, sizeof wf);
    MlpIn in = {dp(bx1, 0), K1, K1, dp(bx2, 0), K2, K2};
    mlp_fwd(c, N, in, dp(bp, 0), dp(bp, M * K), M, dp(by, 0), M, 1);
    mlp_bwd_data(c, N, dp(bg, 0), M, dp(by, 0), M, dp(bp, 0), K1, K2, dp(bdx1, 0), K1, dp(bdx2, 0), K2, 0);
    mlp_bwd_weights(c, N, dp(bg, 0), M, dp(by, 0), M, in, dp(bgw, 0), dp(bgw, M * K), 0);
    float gx1[N * K1], gx2[N * K2], gw[M * K + M];
    clx_read(c, bdx1, gx1, sizeof gx1);
    clx_read(c, bdx2, gx2, sizeof gx2);
    clx_read(c, bgw, gw, sizeof gw);
    double kern[N * K + M * K + M];
    for (int n = 0; n < N; n++)
        for (int k = 0; k < K; k++) kern[n * K + k] = k < K1 ? gx1[n * K1 + k] : gx2[n * K2 + k - K1];
    for (int i = 0; i < M * K + M; i++) kern[N * K + i] = gw[i];
    assert_true(th_allclose_d("kernel backward vs finite differences", kern, fd, N * K + M * K + M, 1e-4, 1e-3));
    clx_free(c, bx1); clx_free(c, bx2); clx_free(c, bp); clx_free(c, by); clx_free(c, bg);
    clx_free(c, bdx1); clx_free(c, bdx2); clx_free(c, bgw);
}

/* Forward and both gradients twice on the same inputs: the same bits. */
static void test_repeat_bit_identical(void **state) {
    (void)state;
    Clx *c = th_cl();
    configure(c, NULL);
    Case cs = th_small() ? (Case){"repeat", 40, 20, 33, 70, 1} : (Case){"repeat", 9000, 63, 256, 256, 1};
    Layer L;
    layer_init(&L, &cs, 7);
    cl_mem x1 = upload(c, L.x1, L.n1), x2 = upload(c, L.x2, L.n2), P = upload(c, L.P, L.np);
    cl_mem dY = upload(c, L.dY, L.ny), Y = clx_alloc(c, L.ny * 4), G = clx_alloc(c, L.ng * 4);
    cl_mem dx1 = clx_alloc(c, L.ndx1 * 4), dx2 = clx_alloc(c, L.ndx2 * 4);
    float *first[4] = {0}, *again[4] = {0};
    size_t sizes[4] = {L.ny, L.ng, L.ndx1, L.ndx2};
    cl_mem bufs[4] = {Y, G, dx1, dx2};
    for (int rep = 0; rep < 2; rep++) {
        /* zeros written, not filled: Oclgrind 21.10 keeps filled memory "uninitialised"
         * even after a kernel overwrites it */
        for (int j = 0; j < 4; j++) {
            float *zero = cn_calloc(sizes[j], sizeof(float));
            clx_write(c, bufs[j], zero, sizes[j] * sizeof(float));
            free(zero);
        }
        mlp_fwd(c, cs.N, layer_in(&L, x1, x2), dp(P, L.ow), dp(P, L.ob), cs.M, dp(Y, L.oy), L.ldy, 1);
        mlp_bwd_weights(c, cs.N, dp(dY, L.oy), L.ldy, dp(Y, L.oy), cs.M, layer_in(&L, x1, x2), dp(G, L.odw),
                        dp(G, L.odb), 0);
        mlp_bwd_data(c, cs.N, dp(dY, L.oy), L.ldy, dp(Y, L.oy), cs.M, dp(P, L.ow), cs.k1, cs.k2, dp(dx1, L.odx1),
                     L.ldx1, dp(dx2, L.odx2), L.ldx2, 0);
        for (int j = 0; j < 4; j++) (rep ? again : first)[j] = download(c, bufs[j], sizes[j]);
    }
    for (int j = 0; j < 4; j++) {
        assert_memory_equal(first[j], again[j], sizes[j] * 4);
        free(first[j]); free(again[j]);
    }
    clx_free(c, x1); clx_free(c, x2); clx_free(c, P); clx_free(c, dY); clx_free(c, Y); clx_free(c, G);
    clx_free(c, dx1); clx_free(c, dx2);
    layer_free(&L);
}

static void test_bad_tunables(void **state) {
    (void)state;
    Clx *c = th_cl();
    assert_int_equal(mlp_configure(c, "-DMLP_VW=16 -DMLP_PB=100"), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "MLP_PB=100 is not a multiple of MLP_VW=16"));
    assert_int_equal(mlp_configure(c, "-DMLP_NB=64 -DMLP_CHUNK=1000"), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "MLP_CHUNK=1000 is not a multiple of MLP_NB=64"));
    assert_int_equal(mlp_configure(c, "-DMLP_VW=3"), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "2, 4, 8 or 16"));
    assert_int_equal(mlp_configure(c, "-DMLP_TILE=3"), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "unknown tunable 'MLP_TILE'"));
    assert_int_equal(mlp_configure(c, "-DMLP_TR=x"), CN_EINPUT);
    assert_int_equal(mlp_configure(c, "MLP_TR=4"), CN_EINPUT);
    cn_errclear();
    configure(c, NULL);
    char buf[256];
    MlpTune t = mlp_tune(c);
    assert_non_null(strstr(mlp_tune_str(&t, buf, sizeof buf, 0), "-DMLP_CHUNK="));
    assert_null(strstr(mlp_tune_str(&t, buf, sizeof buf, 1), "MLP_CHUNK"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_forward),
        cmocka_unit_test(test_bwd_data),
        cmocka_unit_test(test_bwd_weights),
        cmocka_unit_test(test_other_tunables),
        cmocka_unit_test(test_finite_differences),
        cmocka_unit_test(test_repeat_bit_identical),
        cmocka_unit_test(test_bad_tunables),
    };
    return cmocka_run_group_tests_name("mlp", tests, NULL, NULL);
}
