/* mlp.c - host side of the fused MLP layers (kernels/mlp.cl): tile sizes per device
 * type (overridable with mlp_configure or $CLNERF_MLP_OPTS), scratch buffers, and
 * the launches of the forward, input-gradient and weight-gradient products. */
#include "mlp.h"

#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"

// ----------------------------------------------------------------------------
// tunables

/* One row per tunable: its -D name, where it lives in MlpTune, and its range. */
typedef struct { const char *name; size_t off; int lo, hi; int kernel; } TuneDef;
static const TuneDef tune_defs[] = {
    {"MLP_VW", offsetof(MlpTune, vw), 2, 16, 1},
    {"MLP_TR", offsetof(MlpTune, tr), 1, 16, 1},
    {"MLP_NV", offsetof(MlpTune, nv), 1, 8, 1},
    {"MLP_STAGE", offsetof(MlpTune, stage), 0, 1, 1},
    {"MLP_PB", offsetof(MlpTune, pb), 2, 4096, 1},
    {"MLP_NB", offsetof(MlpTune, nb), 1, 4096, 1},
    {"MLP_LR", offsetof(MlpTune, lr), 1, 1024, 0},
    {"MLP_CHUNK", offsetof(MlpTune, chunk), 1, 1 << 24, 0},
};
#define NTUNE ((int)(sizeof tune_defs / sizeof tune_defs[0]))

static int *tune_field(MlpTune *t, int i) { return (int *)((char *)t + tune_defs[i].off); }

MlpTune mlp_tune_default(const Clx *c) {
    MlpTune t;
    if (c->is_cpu && c->native_vec_float >= 16) /* AVX-512 PoCL (32 registers): 6 x 64 tiles, dZ staged */
        t = (MlpTune){.vw = 16, .tr = 6, .nv = 4, .stage = 1, .pb = 256, .nb = 64, .lr = 16, .chunk = 4096};
    else if (c->is_cpu) /* AVX2 and narrower (16 registers): 6 x 16 tiles; the AVX-512 tile spills here (0.42x) */
        t = (MlpTune){.vw = 8, .tr = 6, .nv = 2, .stage = 1, .pb = 256, .nb = 64, .lr = 16, .chunk = 4096};
    else /* GPUs: small tiles, one tile per work-item, many chunks for parallelism */
        t = (MlpTune){.vw = 4, .tr = 4, .nv = 2, .stage = 0, .pb = 256, .nb = 64, .lr = 64, .chunk = 512};
    return t;
}

static int tune_check(const MlpTune *t, const char *where) {
    if (t->vw != 2 && t->vw != 4 && t->vw != 8 && t->vw != 16)
        return cn_err(CN_EINPUT, "%s: MLP_VW=%d: the vector width must be 2, 4, 8 or 16", where, t->vw);
    if (t->pb % t->vw)
        return cn_err(CN_EINPUT, "%s: MLP_PB=%d is not a multiple of MLP_VW=%d: use a multiple, e.g. %d", where,
                      t->pb, t->vw, (t->pb / t->vw + 1) * t->vw);
    if (t->chunk % t->nb)
        return cn_err(CN_EINPUT, "%s: MLP_CHUNK=%d is not a multiple of MLP_NB=%d: use a multiple, e.g. %d", where,
                      t->chunk, t->nb, (t->chunk / t->nb + 1) * t->nb);
    if (t->tr * t->nv > 64)
        return cn_err(CN_EINPUT, "%s: MLP_TR=%d x MLP_NV=%d vectors exceed 64 registers of tile: make them smaller",
                      where, t->tr, t->nv);
    size_t priv = t->stage ? 4 * ((size_t)t->tr * t->pb + (size_t)t->nb * t->nv * t->vw) : 0;
    if (priv > 64 * 1024)
        return cn_err(CN_EINPUT, "%s: the staged blocks take %zu bytes of private memory (MLP_TR*MLP_PB + "
                      "MLP_NB*MLP_NV*MLP_VW floats), over 64 KiB: lower MLP_PB or MLP_NB", where, priv);
    return 0;
}

int mlp_tune_parse(MlpTune *t, const char *opts, const char *where) {
    const char *p = opts ? opts : "";
    while (*p) {
        while (*p == ' ' || *p == '\t') p++;
        if (!*p) break;
        const char *tok = p;
        while (*p && *p != ' ' && *p != '\t') p++;
        int len = (int)(p - tok);
        if (len < 3 || strncmp(tok, "-D", 2))
            return cn_err(CN_EINPUT, "%s: '%.*s': expected -DNAME=VALUE", where, len, tok);
        const char *eq = memchr(tok, '=', (size_t)len);
        if (!eq) return cn_err(CN_EINPUT, "%s: '%.*s': expected -DNAME=VALUE", where, len, tok);
        int nlen = (int)(eq - tok - 2), i;
        for (i = 0; i < NTUNE; i++)
            if ((int)strlen(tune_defs[i].name) == nlen && !strncmp(tok + 2, tune_defs[i].name, (size_t)nlen)) break;
        if (i == NTUNE)
            return cn_err(CN_EINPUT, "%s: unknown tunable '%.*s' (known: MLP_VW MLP_TR MLP_NV MLP_STAGE MLP_PB MLP_NB "
                          "MLP_LR MLP_CHUNK)", where, nlen, tok + 2);
        char *end;
        long v = strtol(eq + 1, &end, 10);
        if (end != p || v < tune_defs[i].lo || v > tune_defs[i].hi)
            return cn_err(CN_EINPUT, "%s: %s='%.*s': expected an integer in [%d, %d]", where, tune_defs[i].name,
                          (int)(p - eq - 1), eq + 1, tune_defs[i].lo, tune_defs[i].hi);
        *tune_field(t, i) = (int)v;
    }
    return tune_check(t, where);
}

const char *mlp_tune_str(const MlpTune *t, char *buf, size_t n, int kernel_only) {
    size_t used = 0;
    buf[0] = 0;
    for (int i = 0; i < NTUNE; i++) {
        if (kernel_only && !tune_defs[i].kernel) continue;
        int w = snprintf(buf + used, n - used, "%s-D%s=%d", used ? " " : "", tune_defs[i].name, *tune_field((MlpTune *)t, i));
        if (w < 0 || (size_t)w >= n - used) break;
        used += (size_t)w;
    }
    return buf;
}

// ----------------------------------------------------------------------------
// per-device state: the tunables and scratch buffers (one in-order queue, so the
// scratch is reused by consecutive launches)

typedef struct MlpState {
    cl_context ctx;
    MlpTune t;
    char opts[256];
    cl_mem wt, part, pack;
    size_t wt_bytes, part_bytes, pack_bytes;
} MlpState;

static MlpState g_states[8];

static MlpState *state_find(Clx *c) {
    for (int i = 0; i < 8; i++)
        if (g_states[i].ctx == c->ctx) return &g_states[i];
    return NULL;
}

/* A free slot, else the oldest one (its buffers keep their closed context alive until released). */
static MlpState *state_new(Clx *c) {
    static int next_evict;
    MlpState *s = NULL;
    for (int i = 0; i < 8 && !s; i++)
        if (!g_states[i].ctx) s = &g_states[i];
    if (!s) {
        s = &g_states[next_evict++ % 8];
        if (s->wt) clReleaseMemObject(s->wt);
        if (s->part) clReleaseMemObject(s->part);
        if (s->pack) clReleaseMemObject(s->pack);
        memset(s, 0, sizeof *s);
    }
    s->ctx = c->ctx;
    return s;
}

static int configure_from(Clx *c, const char *opts, const char *where) {
    MlpTune t = mlp_tune_default(c);
    int rc = mlp_tune_parse(&t, opts, where);
    if (rc) return rc;
    MlpState *s = state_find(c);
    if (!s) s = state_new(c);
    s->t = t;
    mlp_tune_str(&t, s->opts, sizeof s->opts, 1);
    return 0;
}

int mlp_configure(Clx *c, const char *opts) { return configure_from(c, opts, "MLP tunables"); }

static MlpState *state_get(Clx *c) {
    MlpState *s = state_find(c);
    if (s) return s;
    if (configure_from(c, getenv("CLNERF_MLP_OPTS"), "$CLNERF_MLP_OPTS") != 0) cn_die_last(CN_EINPUT);
    return state_find(c);
}

MlpTune mlp_tune(Clx *c) { return state_get(c)->t; }

void mlp_release(Clx *c) {
    MlpState *s = state_find(c);
    if (!s) return;
    clx_free(c, s->wt);
    clx_free(c, s->part);
    clx_free(c, s->pack);
    memset(s, 0, sizeof *s);
}

static cl_mem scratch(Clx *c, cl_mem *m, size_t *have, size_t bytes) {
    if (bytes > *have) {
        clx_free(c, *m);
        /* initialised (the compiler may speculate loads of partial tiles not yet
         * written) with a write: Oclgrind 21.10 keeps filled memory "uninitialised" */
        void *zero = cn_calloc(1, bytes);
        *m = clx_alloc_copy(c, zero, bytes);
        free(zero);
        *have = bytes;
    }
    return *m;
}

// ----------------------------------------------------------------------------
// launches

static cl_kernel kern(Clx *c, MlpState *s, const char *name) { return clx_kernel(c, "mlp.cl", name, s->opts); }

/* Indices inside the kernels are 32-bit ints: every row-major operand must fit. */
static void check_extent(const char *what, int N, int ld, DevPtr p) {
    if (N > 0 && (double)N * ld + p.off >= (double)INT_MAX)
        cn_die(CN_EINPUT, "mlp: %s: %d rows x leading dimension %d exceed 2^31 elements: use a smaller --chunk/--netchunk",
               what, N, ld);
}

static void fill0(Clx *c, DevPtr p, size_t n) {
    float zero = 0.0f;
    if (p.buf && n)
        CL_CHECK(clEnqueueFillBuffer(c->q, p.buf, &zero, sizeof zero, (size_t)p.off * sizeof zero, n * sizeof zero, 0, NULL, NULL));
}

static cl_mem buf_or(DevPtr p, cl_mem other) { return p.buf ? p.buf : other; }

void mlp_fwd(Clx *c, int N, MlpIn in, DevPtr W, DevPtr b, int M, DevPtr Y, int ldy, int relu) {
    if (N <= 0 || M <= 0) return;
    MlpState *s = state_get(c);
    const MlpTune *t = &s->t;
    int k2 = in.x2.buf ? in.k2 : 0, K = in.k1 + k2;
    CN_ASSERT(in.k1 > 0 && in.ld1 >= in.k1 && (k2 == 0 || in.ld2 >= k2) && ldy >= M);
    check_extent("X1", N, in.ld1, in.x1);
    if (k2) check_extent("X2", N, in.ld2, in.x2);
    check_extent("Y", N, ldy, Y);
    cl_mem x2 = buf_or(in.x2, in.x1.buf);
    cl_uint x2off = in.x2.buf ? in.x2.off : 0;
    if (M < t->vw) {
        cl_kernel k = kern(c, s, "mlp_fwd_narrow");
        CLX_ARG(k, 0, in.x1.buf); CLX_ARG(k, 1, in.x1.off); CLX_ARG(k, 2, in.ld1); CLX_ARG(k, 3, in.k1);
        CLX_ARG(k, 4, x2); CLX_ARG(k, 5, x2off); CLX_ARG(k, 6, in.ld2); CLX_ARG(k, 7, k2);
        CLX_ARG(k, 8, W.buf); CLX_ARG(k, 9, W.off); CLX_ARG(k, 10, b.buf); CLX_ARG(k, 11, b.off);
        CLX_ARG(k, 12, Y.buf); CLX_ARG(k, 13, Y.off); CLX_ARG(k, 14, ldy);
        CLX_ARG(k, 15, N); CLX_ARG(k, 16, M); CLX_ARG(k, 17, relu);
        clx_run1(c, k, (size_t)N, 64);
        return;
    }
    cl_mem wt = scratch(c, &s->wt, &s->wt_bytes, (size_t)K * M * sizeof(float));
    cl_kernel kt = kern(c, s, "mlp_transpose");
    CLX_ARG(kt, 0, W.buf); CLX_ARG(kt, 1, W.off); CLX_ARG(kt, 2, wt); CLX_ARG(kt, 3, M); CLX_ARG(kt, 4, K);
    size_t gt[2] = {(size_t)M, (size_t)K}, lt[2] = {16, 16};
    clx_run(c, kt, 2, gt, lt);

    cl_kernel k = kern(c, s, "mlp_fwd");
    CLX_ARG(k, 0, in.x1.buf); CLX_ARG(k, 1, in.x1.off); CLX_ARG(k, 2, in.ld1); CLX_ARG(k, 3, in.k1);
    CLX_ARG(k, 4, x2); CLX_ARG(k, 5, x2off); CLX_ARG(k, 6, in.ld2); CLX_ARG(k, 7, k2);
    CLX_ARG(k, 8, wt); CLX_ARG(k, 9, b.buf); CLX_ARG(k, 10, b.off);
    CLX_ARG(k, 11, Y.buf); CLX_ARG(k, 12, Y.off); CLX_ARG(k, 13, ldy);
    CLX_ARG(k, 14, N); CLX_ARG(k, 15, M); CLX_ARG(k, 16, relu);
    size_t tcw = (size_t)t->nv * t->vw, nct = (M + tcw - 1) / tcw, nrb = ((size_t)N + t->tr - 1) / t->tr;
    size_t lr = (size_t)t->lr < nrb ? (size_t)t->lr : nrb;
    /* CPU: a work-group runs lr row blocks against every column tile (X stays in cache) */
    size_t g[2] = {nrb, nct}, l[2] = {lr, t->stage && lr * nct <= c->max_wg ? nct : 1};
    clx_run(c, k, 2, g, l);
}

void mlp_bwd_data(Clx *c, int N, DevPtr dY, int ldy, DevPtr Y, int M, DevPtr W, int k1, int k2,
                  DevPtr dX1, int ld1, DevPtr dX2, int ld2, int accumulate) {
    if (N <= 0 || M <= 0 || (!dX1.buf && !dX2.buf)) return;
    MlpState *s = state_get(c);
    const MlpTune *t = &s->t;
    int has1 = dX1.buf != NULL, has2 = dX2.buf != NULL && k2 > 0;
    CN_ASSERT(k1 > 0 && k2 >= 0 && ldy >= M && (!has1 || ld1 >= k1) && (!has2 || ld2 >= k2));
    if (!has1 && !has2) return;
    check_extent("dY", N, ldy, dY);
    if (has1) check_extent("dX1", N, ld1, dX1);
    if (has2) check_extent("dX2", N, ld2, dX2);
    int mask = Y.buf != NULL;
    cl_mem yv = buf_or(Y, dY.buf), x1 = buf_or(dX1, dX2.buf), x2 = buf_or(dX2, dX1.buf);
    cl_uint yoff = mask ? Y.off : 0;
    cl_kernel k = kern(c, s, "mlp_dx");
    CLX_ARG(k, 0, dY.buf); CLX_ARG(k, 1, dY.off); CLX_ARG(k, 2, ldy);
    CLX_ARG(k, 3, yv); CLX_ARG(k, 4, yoff); CLX_ARG(k, 5, mask);
    CLX_ARG(k, 6, W.buf); CLX_ARG(k, 7, W.off); CLX_ARG(k, 8, k1); CLX_ARG(k, 9, k2); CLX_ARG(k, 10, M);
    CLX_ARG(k, 11, x1); CLX_ARG(k, 12, dX1.off); CLX_ARG(k, 13, ld1); CLX_ARG(k, 14, has1);
    CLX_ARG(k, 15, x2); CLX_ARG(k, 16, dX2.off); CLX_ARG(k, 17, ld2); CLX_ARG(k, 18, has2);
    CLX_ARG(k, 19, N); CLX_ARG(k, 20, accumulate);
    size_t tcw = (size_t)t->nv * t->vw, nrb = ((size_t)N + t->tr - 1) / t->tr;
    size_t nt = (has1 ? (k1 + tcw - 1) / tcw : 0) + (has2 ? (k2 + tcw - 1) / tcw : 0);
    size_t lr = (size_t)t->lr < nrb ? (size_t)t->lr : nrb;
    size_t g[2] = {nrb, t->stage ? 1 : nt}, l[2] = {lr, 1};
    clx_run(c, k, 2, g, l);
}

void mlp_bwd_weights(Clx *c, int N, DevPtr dY, int ldy, DevPtr Y, int M, MlpIn in, DevPtr dW, DevPtr db,
                     int accumulate) {
    if (M <= 0) return;
    MlpState *s = state_get(c);
    const MlpTune *t = &s->t;
    int k2 = in.x2.buf ? in.k2 : 0, K = in.k1 + k2;
    CN_ASSERT(in.k1 > 0 && in.ld1 >= in.k1 && (k2 == 0 || in.ld2 >= k2) && ldy >= M);
    if (N <= 0) {
        if (!accumulate) {
            fill0(c, dW, (size_t)M * K);
            fill0(c, db, (size_t)M);
        }
        return;
    }
    check_extent("dY", N, ldy, dY);
    check_extent("X1", N, in.ld1, in.x1);
    if (k2) check_extent("X2", N, in.ld2, in.x2);
    int mask = Y.buf != NULL, narrow = M < t->vw;
    /* chunks of t->chunk samples; on the CPU (a work-item per chunk) smaller when N is
     * small, so that every compute unit gets about 4 (a function of N and the device
     * only: the sums stay reproducible) */
    int chunk = t->chunk;
    if (t->stage) {
        int per_cu = (int)((N + 4 * (int)c->compute_units - 1) / (4 * (int)c->compute_units));
        per_cu = (per_cu + t->nb - 1) / t->nb * t->nb;
        if (per_cu < chunk) chunk = per_cu;
    }
    size_t tcw = (size_t)t->nv * t->vw, nmt = (M + tcw - 1) / tcw, nch = ((size_t)N + chunk - 1) / chunk;
    size_t part_floats = nch * (narrow ? (size_t)M : nmt * tcw) * (K + 1);
    if ((double)part_floats >= (double)INT_MAX)
        cn_die(CN_EINPUT, "mlp: %zu weight-gradient partial sums exceed 2^31: raise MLP_CHUNK or lower N", part_floats);
    cl_mem part = scratch(c, &s->part, &s->part_bytes, part_floats * sizeof(float));
    cl_mem yv = buf_or(Y, dY.buf), x2 = buf_or(in.x2, in.x1.buf);
    cl_uint yoff = mask ? Y.off : 0, x2off = in.x2.buf ? in.x2.off : 0;

    cl_kernel k = kern(c, s, narrow ? "mlp_dw_narrow" : "mlp_dw");
    CLX_ARG(k, 0, dY.buf); CLX_ARG(k, 1, dY.off); CLX_ARG(k, 2, ldy);
    CLX_ARG(k, 3, yv); CLX_ARG(k, 4, yoff); CLX_ARG(k, 5, mask);
    CLX_ARG(k, 6, in.x1.buf); CLX_ARG(k, 7, in.x1.off); CLX_ARG(k, 8, in.ld1); CLX_ARG(k, 9, in.k1);
    CLX_ARG(k, 10, x2); CLX_ARG(k, 11, x2off); CLX_ARG(k, 12, in.ld2); CLX_ARG(k, 13, k2);
    CLX_ARG(k, 14, part);
    /* one work-item per work-group on the CPU: PoCL runs a group on one thread */
    size_t one[3] = {1, 1, 1};
    if (narrow) { /* heads: a work-item per column tile of X and chunk */
        CLX_ARG(k, 15, N); CLX_ARG(k, 16, M); CLX_ARG(k, 17, chunk);
        size_t g[2] = {(in.k1 + tcw - 1) / tcw + (k2 + tcw - 1) / tcw, nch};
        clx_run(c, k, 2, g, c->is_cpu ? one : NULL);
    } else { /* CPU: a work-item per chunk loops over the m-tiles and k-tiles */
        size_t nkt = (in.k1 + t->tr - 1) / t->tr + (k2 + t->tr - 1) / t->tr;
        cl_mem pack = t->stage ? scratch(c, &s->pack, &s->pack_bytes, nch * nkt * t->nb * t->tr * sizeof(float)) : part;
        CLX_ARG(k, 15, pack); CLX_ARG(k, 16, N); CLX_ARG(k, 17, M); CLX_ARG(k, 18, chunk);
        size_t g[3] = {t->stage ? 1 : nkt, t->stage ? 1 : nmt, nch};
        clx_run(c, k, 3, g, c->is_cpu ? one : NULL);
    }

    cl_kernel kr = kern(c, s, narrow ? "mlp_dw_reduce_narrow" : "mlp_dw_reduce");
    int inch = (int)nch;
    CLX_ARG(kr, 0, part); CLX_ARG(kr, 1, inch); CLX_ARG(kr, 2, K); CLX_ARG(kr, 3, M);
    CLX_ARG(kr, 4, dW.buf); CLX_ARG(kr, 5, dW.off); CLX_ARG(kr, 6, db.buf); CLX_ARG(kr, 7, db.off);
    CLX_ARG(kr, 8, accumulate);
    size_t gr[2] = {narrow ? (size_t)K + 1 : (size_t)M, narrow ? (size_t)M : (size_t)K + 1}, lr[2] = {16, 4};
    clx_run(c, kr, 2, gr, c->is_cpu ? lr : NULL);
}
