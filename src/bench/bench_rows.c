/* bench_rows.c - the row functions of `clnerf bench`: OpenBLAS sgemm, the device
 * copy kernel, the MLP products (kernels/mlp.cl), the bandwidth-bound per-sample
 * kernels (src/model/ops.h) and the peak memory. Each row states its limit. */
#define _POSIX_C_SOURCE 200809L
#include <cblas.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include "../model/mlp.h"
#include "../model/ops.h"
#include "../util/util.h"
#include "bench.h"

static void pause_ms(int ms) {
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

static float *host_random(size_t n, unsigned seed, float lo, float hi) {
    float *h = cn_malloc(n * sizeof *h);
    for (size_t i = 0; i < n; i++) h[i] = lo + (hi - lo) * cn_rng_uniform(seed, 1, (uint32_t)i);
    return h;
}

static const char *const prod_names[3] = {"fwd", "dX", "dW"};

// ----------------------------------------------------------------------------
// OpenBLAS sgemm: 2048^3, and each MLP layer shape for the three products

typedef struct BlasArg {
    int prod, N, K, M, n;
    const float *X, *W, *Y;
    float *out;
} BlasArg;

static void run_sgemm(void *arg) {
    BlasArg *a = arg;
    int N = a->N, K = a->K, M = a->M;
    if (a->prod == 0) /* Y = X W^T */
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasTrans, N, M, K, 1.0f, a->X, K, a->W, K, 0.0f, a->out, M);
    else if (a->prod == 1) /* dX = dY W */
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, N, K, M, 1.0f, a->Y, M, a->W, K, 0.0f, a->out, K);
    else if (a->prod == 2) /* dW = dY^T X */
        cblas_sgemm(CblasRowMajor, CblasTrans, CblasNoTrans, M, K, N, 1.0f, a->Y, M, a->X, K, 0.0f, a->out, K);
    else /* square n^3 */
        cblas_sgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, a->n, a->n, a->n, 1.0f, a->X, a->n, a->W, a->n, 0.0f,
                    a->out, a->n);
}

void bench_rows_blas(Bench *b) {
    int n = b->quick ? 1024 : 2048;
    char shape[48];
    BlasArg a = {.prod = 3, .n = n};
    float *A = host_random((size_t)n * n, 1, -1, 1), *B = host_random((size_t)n * n, 2, -1, 1);
    float *C = cn_malloc((size_t)n * n * sizeof *C);
    a.X = A; a.W = B; a.out = C;
    double t = bench_time(b, run_sgemm, &a);
    b->sgemm_peak = 2.0 * n * n * n / t * 1e-9;
    snprintf(shape, sizeof shape, "n=%d", n);
    bench_add(b, "blas", "sgemm n^3", shape, b->sgemm_peak, "GFLOP/s", b->sgemm_peak, "itself (the reference)");
    free(A); free(B); free(C);
    pause_ms(200); /* let OpenBLAS's spinning threads go to sleep before device timings */
}

// ----------------------------------------------------------------------------
// copy kernel bandwidth (kernels/blas1.cl copy_f32x4) vs host memcpy

typedef struct CopyArg { Clx *c; cl_kernel k; size_t n4; void *hd, *hs; size_t bytes; } CopyArg;

static void run_copy(void *arg) {
    CopyArg *a = arg;
    clx_run1(a->c, a->k, a->n4, 64);
}

static void run_memcpy(void *arg) {
    CopyArg *a = arg;
    memcpy(a->hd, a->hs, a->bytes);
}

/* GB/s of the copy kernel moving `bytes` in all (bytes/2 read, bytes/2 written). */
static double copy_gbs_at(Bench *b, size_t bytes) {
    size_t n4 = bytes / 32 ? bytes / 32 : 1;
    CopyArg a = {.c = b->c, .n4 = n4};
    cl_mem src = clx_alloc(b->c, n4 * 16), dst = clx_alloc(b->c, n4 * 16);
    clx_fill0(b->c, src, n4 * 16);
    a.k = clx_kernel(b->c, "blas1.cl", "copy_f32x4", "");
    cl_uint un4 = (cl_uint)n4;
    CLX_ARG(a.k, 0, dst); CLX_ARG(a.k, 1, src); CLX_ARG(a.k, 2, un4);
    double t = bench_time(b, run_copy, &a);
    clx_free(b->c, src);
    clx_free(b->c, dst);
    return 2.0 * n4 * 16 / t * 1e-9;
}

void bench_rows_copy(Bench *b) {
    size_t n = (size_t)(b->quick ? 4 : 16) << 20, bytes = n * sizeof(float);
    CopyArg a = {.c = b->c, .n4 = n / 4, .bytes = bytes};
    a.hs = host_random(n, 6, 0, 1);
    a.hd = cn_malloc(bytes);
    double th = bench_time(b, run_memcpy, &a);
    cl_mem src = clx_alloc_copy(b->c, a.hs, bytes), dst = clx_alloc(b->c, bytes);
    a.k = clx_kernel(b->c, "blas1.cl", "copy_f32x4", "");
    cl_uint n4 = (cl_uint)a.n4;
    CLX_ARG(a.k, 0, dst); CLX_ARG(a.k, 1, src); CLX_ARG(a.k, 2, n4);
    double td = bench_time(b, run_copy, &a);
    char shape[48];
    snprintf(shape, sizeof shape, "%zu MiB", bytes >> 20);
    double host = 2.0 * bytes / th * 1e-9;
    b->copy_gbs = 2.0 * bytes / td * 1e-9;
    bench_add(b, "copy", "device copy_f32x4", shape, b->copy_gbs, "GB/s", host, "host memcpy (1 thread)");
    clx_free(b->c, src); clx_free(b->c, dst);
    free(a.hs); free(a.hd);
}

// ----------------------------------------------------------------------------
// MLP products (kernels/mlp.cl) at N samples, against OpenBLAS on the same shape

typedef struct MlpArg {
    Clx *c;
    const BenchLayer *L;
    int N, prod;
    cl_mem x1, x2, W, Y, dY, dX1, dX2, dW;
} MlpArg;

static void run_mlp(void *arg) {
    MlpArg *a = arg;
    const BenchLayer *L = a->L;
    int N = a->N, K = L->k1 + L->k2, M = L->M;
    MlpIn in = {dp(a->x1, 0), L->k1, L->k1, L->k2 ? dp(a->x2, 0) : dp_null(), L->k2, L->k2};
    DevPtr mask = L->relu ? dp(a->Y, 0) : dp_null();
    if (a->prod == 0)
        mlp_fwd(a->c, N, in, dp(a->W, 0), dp(a->W, (size_t)M * K), M, dp(a->Y, 0), M, L->relu);
    else if (a->prod == 1)
        mlp_bwd_data(a->c, N, dp(a->dY, 0), M, mask, M, dp(a->W, 0), L->k1, L->k2, dp(a->dX1, 0), L->k1,
                     L->k2 ? dp(a->dX2, 0) : dp_null(), L->k2, 0);
    else
        mlp_bwd_weights(a->c, N, dp(a->dY, 0), M, mask, M, in, dp(a->dW, 0), dp(a->dW, (size_t)M * K), 0);
}

void bench_rows_mlp(Bench *b) {
    Clx *c = b->c;
    int N = b->N;
    size_t wide = (size_t)N * 256;
    MlpArg a = {.c = c, .N = N};
    a.x1 = bench_random_buffer(b, wide, 11, -1, 1);
    a.x2 = bench_random_buffer(b, wide, 12, 0, 1);
    a.W = bench_random_buffer(b, 320 * 256 + 256, 13, -0.06f, 0.06f);
    a.dY = bench_random_buffer(b, wide, 14, -1e-3f, 1e-3f);
    a.Y = clx_alloc(c, wide * sizeof(float));
    a.dX1 = clx_alloc(c, wide * sizeof(float));
    a.dX2 = clx_alloc(c, wide * sizeof(float));
    a.dW = clx_alloc(c, (320 * 256 + 256) * sizeof(float));
    /* host operands of OpenBLAS on the same shapes (K <= 319, M <= 256) */
    float *X = host_random((size_t)N * 320, 3, -1, 1), *W = host_random(320 * 256, 4, -0.06f, 0.06f);
    float *Y = host_random(wide, 5, -1, 1), *out = cn_malloc((size_t)N * 320 * sizeof *out);
    char name[80], shape[48];
    double flops = 0, t_ours = 0, t_blas = 0; /* one network's MLP work (all three products) */
    for (int l = 0; l < bench_nlayers; l++) {
        a.L = &bench_layers[l];
        int K = a.L->k1 + a.L->k2, M = a.L->M;
        BlasArg s = {.N = N, .K = K, .M = M, .X = X, .W = W, .Y = Y, .out = out};
        snprintf(shape, sizeof shape, "N=%d K=%d M=%d", N, K, M);
        for (int p = 0; p < 3; p++) { /* fwd first: it leaves Y, the ReLU mask of the backward */
            a.prod = s.prod = p;
            double tb, t;
            bench_time_pair(b, run_sgemm, &s, run_mlp, &a, &tb, &t, b->quick ? 50 : 120);
            double f = mlp_flops(N, K, M);
            snprintf(name, sizeof name, "sgemm %s %s", a.L->name, prod_names[p]);
            bench_add(b, "blas", name, shape, f / tb * 1e-9, "GFLOP/s", b->sgemm_peak > 0 ? b->sgemm_peak : f / tb * 1e-9,
                      b->sgemm_peak > 0 ? "OpenBLAS sgemm n^3" : "itself (no n^3 row)");
            snprintf(name, sizeof name, "mlp %s %s", a.L->name, prod_names[p]);
            bench_add(b, "mlp", name, shape, f / t * 1e-9, "GFLOP/s", f / tb * 1e-9, "OpenBLAS sgemm (same shape)");
            flops += a.L->count * f;
            t_ours += a.L->count * t;
            t_blas += a.L->count * tb;
        }
    }
    snprintf(shape, sizeof shape, "N=%d, D=8 W=256 skip 4", N);
    bench_add(b, "mlp", "mlp vanilla network", shape, flops / t_ours * 1e-9, "GFLOP/s", flops / t_blas * 1e-9,
              "OpenBLAS sgemm (same products)");
    clx_free(c, a.x1); clx_free(c, a.x2); clx_free(c, a.W); clx_free(c, a.dY); clx_free(c, a.Y);
    clx_free(c, a.dX1); clx_free(c, a.dX2); clx_free(c, a.dW);
    free(X); free(W); free(Y); free(out);
}

// ----------------------------------------------------------------------------
// bandwidth-bound per-sample kernels (src/model/ops.h): bytes read + written / time

enum { OPS_L_PTS = 10, OPS_L_DIRS = 4, OPS_NI = 128 };

typedef struct OpsArg {
    Clx *c;
    int R, S, which;
    size_t nparams;
    cl_mem o, d, vd, near, far, z, w, zall, enc, sigma, rgb, rgbmap, depth, acc, disp, weights, drgb, dsigma, drgbl;
    cl_mem p, g, m, v, partial, target, dpred;
} OpsArg;

static void run_op(void *arg) {
    OpsArg *a = arg;
    Clx *c = a->c;
    int R = a->R, S = a->S;
    RenderBufs in = {dp(a->sigma, 0), 1, dp(a->rgb, 0), 3}, gout = {dp(a->dsigma, 0), 1, dp(a->drgbl, 0), 3};
    switch (a->which) {
    case 0: op_encode_points(c, R, S, a->o, a->d, a->z, OPS_L_PTS, 1, dp(a->enc, 0), enc_width(OPS_L_PTS, 1)); break;
    case 1: op_encode_dirs(c, R, S, a->vd, OPS_L_DIRS, 1, dp(a->enc, 0), enc_width(OPS_L_DIRS, 1)); break;
    case 2: op_sample_stratified(c, R, S, a->near, a->far, 0, 1, 1, RNG_PERTURB, a->z); break;
    case 3: op_sample_pdf_merge(c, R, S, a->z, a->w, OPS_NI, 0, 1, RNG_PDF, NULL, a->zall); break;
    case 4:
        op_render_fwd(c, R, S, in, a->z, a->d, 1.0f, 1, RNG_NOISE_C, 1, a->rgbmap, a->depth, a->acc, a->disp,
                      a->weights);
        break;
    case 5: op_render_bwd(c, R, S, in, a->z, a->d, 1.0f, 1, RNG_NOISE_C, 1, a->rgbmap, a->drgb, gout); break;
    case 6: op_mse(c, R * S, a->rgb, a->target, a->dpred, 1.0f, a->partial); break;
    default: op_adam(c, a->nparams, a->p, a->g, a->m, a->v, 5e-4f, 0.9f, 0.999f, 1e-8f, 1); break;
    }
}

void bench_rows_ops(Bench *b) {
    Clx *c = b->c;
    int R = b->quick ? 1024 : 4096, S = 64;
    size_t RS = (size_t)R * S;
    OpsArg a = {.c = c, .R = R, .S = S, .nparams = (size_t)(b->quick ? 1 : 2) * 595844};
    a.o = bench_random_buffer(b, 3 * (size_t)R, 21, -1, 1);
    a.d = bench_random_buffer(b, 3 * (size_t)R, 22, -1, 1);
    a.vd = bench_random_buffer(b, 3 * (size_t)R, 23, -0.57f, 0.57f);
    a.near = bench_random_buffer(b, (size_t)R, 24, 2, 2);
    a.far = bench_random_buffer(b, (size_t)R, 25, 6, 6);
    a.z = clx_alloc(c, RS * 4);
    op_sample_stratified(c, R, S, a.near, a.far, 0, 1, 1, RNG_PERTURB, a.z); /* sorted depths */
    a.w = bench_random_buffer(b, RS, 26, 0, 1);
    a.zall = clx_alloc(c, (size_t)R * (S + OPS_NI) * 4);
    a.enc = clx_alloc(c, RS * enc_width(OPS_L_PTS, 1) * 4);
    a.sigma = bench_random_buffer(b, RS, 27, -1, 4);
    a.rgb = bench_random_buffer(b, RS * 3, 28, -3, 3);
    a.target = bench_random_buffer(b, RS * 3, 29, 0, 1);
    a.drgb = bench_random_buffer(b, (size_t)R * 3, 30, -1, 1);
    a.rgbmap = clx_alloc(c, (size_t)R * 3 * 4);
    a.depth = clx_alloc(c, (size_t)R * 4);
    a.acc = clx_alloc(c, (size_t)R * 4);
    a.disp = clx_alloc(c, (size_t)R * 4);
    a.weights = clx_alloc(c, RS * 4);
    a.dsigma = clx_alloc(c, RS * 4);
    a.drgbl = clx_alloc(c, RS * 3 * 4);
    a.dpred = clx_alloc(c, RS * 3 * 4);
    a.partial = clx_alloc(c, 256 * 4);
    a.p = bench_random_buffer(b, a.nparams, 31, -0.1f, 0.1f);
    a.g = clx_alloc(c, a.nparams * 4);
    a.m = clx_alloc(c, a.nparams * 4);
    a.v = clx_alloc(c, a.nparams * 4);
    clx_fill0(c, a.g, a.nparams * 4);
    clx_fill0(c, a.m, a.nparams * 4);
    clx_fill0(c, a.v, a.nparams * 4);
    /* bytes each op must read and write at least */
    double f = sizeof(float);
    const struct { const char *name; double bytes; } rows[8] = {
        {"encode points (L=10)", RS * f * (1 + enc_width(OPS_L_PTS, 1)) + R * 6 * f},
        {"encode dirs (L=4)", RS * f * enc_width(OPS_L_DIRS, 1) + R * 3 * f},
        {"sample stratified", RS * f + R * 2 * f},
        {"sample pdf + merge (128)", (double)R * f * (2.0 * S + S + OPS_NI)},
        {"render fwd", RS * f * (1 + 3 + 1 + 1) + R * f * (3 + 3 + 3)},
        {"render bwd", RS * f * (1 + 3 + 1 + 1 + 3) + R * f * (3 + 3 + 3)},
        {"mse loss + gradient", RS * 3 * f * 3},
        {"adam", (double)a.nparams * f * 8},
    };
    char shape[48];
    for (a.which = 0; a.which < 8; a.which++) {
        double t = bench_time(b, run_op, &a);
        if (a.which == 7) snprintf(shape, sizeof shape, "%zu parameters", a.nparams);
        else if (a.which == 6) snprintf(shape, sizeof shape, "%zu rays", RS);
        else snprintf(shape, sizeof shape, "R=%d S=%d", R, S);
        bench_add(b, "ops", rows[a.which].name, shape, rows[a.which].bytes / t * 1e-9, "GB/s",
                  copy_gbs_at(b, (size_t)rows[a.which].bytes), "device copy kernel, same bytes");
    }
    cl_mem all[] = {a.o, a.d, a.vd, a.near, a.far, a.z, a.w, a.zall, a.enc, a.sigma, a.rgb, a.target, a.drgb,
                    a.rgbmap, a.depth, a.acc, a.disp, a.weights, a.dsigma, a.drgbl, a.dpred, a.partial, a.p,
                    a.g, a.m, a.v};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) clx_free(c, all[i]);
}

// ----------------------------------------------------------------------------
// peak memory

void bench_rows_memory(Bench *b) {
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    double phys = (double)sysconf(_SC_PHYS_PAGES) * (double)sysconf(_SC_PAGESIZE) / 1048576.0;
    bench_add(b, "memory", "peak resident memory", "getrusage ru_maxrss", ru.ru_maxrss / 1024.0, "MiB", phys,
              "physical memory");
}
