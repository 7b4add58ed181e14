/* mlp.cl - fused MLP layers (src/model/mlp.h): register-tiled GEMM + bias + ReLU
 * forward, the input gradient and the weight/bias gradient.
 *
 * A work-item holds a register tile acc[TR][NV] of VW-wide vectors (TR rows times
 * NV*VW columns) and runs acc[i][v] += A(i, p) * B(p, cols of v) over the reduction
 * index p: A is read as scalars (broadcast), B as vectors along the columns.
 *   forward  rows n, columns m, p = k:  A = X = [X1 | X2],  B = W^T (mlp_transpose)
 *   dX       rows n, columns k, p = m:  A = dZ = dY * (Y > 0),  B = W
 *   dW^T     rows k, columns m, p = n:  A = X,  B = dZ, summed per chunk of samples
 *            into partial tiles that mlp_dw_reduce adds in chunk order (no atomics)
 * Edges: rows past the end read the last row and are not stored; the last vector of
 * a row of C >= VW columns is shifted left to end at column C (lanes that belong to
 * the previous vector are not stored), so every load stays in bounds. Rows narrower
 * than VW use guarded loads; layers with M < VW (the sigma and rgb heads) have their
 * own forward (dot products per sample) and weight gradient (vectors along k).
 *
 * With MLP_STAGE (CPU) the masked dZ is staged once in private memory and each
 * work-item loops over all column tiles of its rows; without it (GPU) a work-item
 * computes one tile and masks inline. Every sum runs in a fixed order. */

#ifndef MLP_VW
#define MLP_VW 16     /* vector width: 2, 4, 8 or 16 */
#endif
#ifndef MLP_TR
#define MLP_TR 6      /* rows of a register tile */
#endif
#ifndef MLP_NV
#define MLP_NV 4      /* vectors per tile row: a tile is TR x NV*VW */
#endif
#ifndef MLP_STAGE
#define MLP_STAGE 1   /* 1: stage dZ in private memory, loop over column tiles (CPU) */
#endif
#ifndef MLP_PB
#define MLP_PB 256    /* dX: staged block of the reduction (a multiple of VW) */
#endif
#ifndef MLP_NB
#define MLP_NB 64     /* dW: staged block of samples */
#endif

#define MLP_CAT_(a, b) a##b
#define MLP_CAT(a, b) MLP_CAT_(a, b)
#define VECF MLP_CAT(float, MLP_VW)
#define VLOAD MLP_CAT(vload, MLP_VW)
#define VSTORE MLP_CAT(vstore, MLP_VW)
#define TCW (MLP_NV * MLP_VW)
#define VZERO ((VECF)(0.0f))
#define UNROLL _Pragma("unroll")

// ----------------------------------------------------------------------------
// helpers

/* First column of vector v of the tile starting at c0, in a row of C columns. */
inline int vec_start(int c0, int v, int C) { return C >= MLP_VW ? min(c0 + v * MLP_VW, C - MLP_VW) : 0; }

/* p[0 .. VW), lanes at or past n read as 0 (rows narrower than VW). */
inline VECF vload_n(const __global float *p, int n) {
    float t[MLP_VW];
    for (int j = 0; j < MLP_VW; j++) t[j] = j < n ? p[j] : 0.0f;
    return VLOAD(0, t);
}

/* Lanes of columns s .. s+VW of row that lie in [lo, C); the others read as 0. */
inline VECF vload_cols(const __global float *row, int s, int lo, int C) {
    if (s == lo && lo + MLP_VW <= C) return VLOAD(0, row + s);
    float t[MLP_VW];
    for (int j = 0; j < MLP_VW; j++) t[j] = (s + j >= lo && s + j < C) ? row[s + j] : 0.0f;
    return VLOAD(0, t);
}

/* Stores the lanes of val (columns s .. s+VW) that lie in [lo, C). */
inline void vstore_cols(VECF val, __global float *row, int s, int lo, int C) {
    if (s == lo && lo + MLP_VW <= C) {
        VSTORE(val, 0, row + s);
        return;
    }
    float t[MLP_VW];
    VSTORE(val, 0, t);
    for (int j = 0; j < MLP_VW; j++)
        if (s + j >= lo && s + j < C) row[s + j] = t[j];
}

/* dZ = dY where Y > 0 (mask), else dY */
inline VECF masked(VECF d, const __global float *y, int mask) {
    return mask ? select(VZERO, d, VLOAD(0, y) > VZERO) : d;
}

// ----------------------------------------------------------------------------
// forward: Y = act([X1 | X2] W^T + b)

/* wt[k*M + m] = w[m*K + k] (W is M x K) */
__kernel void mlp_transpose(__global const float *w, const uint woff, __global float *wt, const int M, const int K) {
    int m = get_global_id(0), k = get_global_id(1);
    if (m < M && k < K) wt[k * M + m] = w[woff + m * K + k];
}

/* acc += X[rows r0.., p] * WT[p, cols s] for p < K (one part of the concatenation);
 * a macro, so that acc stays in registers */
#define FWD_PART(X, LD, K, WT)                                                              \
    {                                                                                       \
        const __global float *xr[MLP_TR];                                                   \
        UNROLL for (int i = 0; i < MLP_TR; i++) xr[i] = (X) + min(r0 + i, N - 1) * (LD);    \
        for (int p = 0; p < (K); p++) {                                                     \
            VECF bv[MLP_NV];                                                                \
            UNROLL for (int v = 0; v < MLP_NV; v++) bv[v] = VLOAD(0, (WT) + p * M + s[v]);  \
            UNROLL for (int i = 0; i < MLP_TR; i++) {                                       \
                VECF a = (VECF)(xr[i][p]);                                                  \
                UNROLL for (int v = 0; v < MLP_NV; v++) acc[i][v] = fma(a, bv[v], acc[i][v]); \
            }                                                                               \
        }                                                                                   \
    }

/* global (ceil(N/TR), ceil(M/TCW)); M >= VW. wt is (k1+k2) x M. */
__kernel void mlp_fwd(__global const float *x1, const uint x1off, const int ld1, const int k1,
                      __global const float *x2, const uint x2off, const int ld2, const int k2,
                      __global const float *wt, __global const float *b, const uint boff,
                      __global float *y, const uint yoff, const int ldy,
                      const int N, const int M, const int relu) {
    const int r0 = get_global_id(0) * MLP_TR, c0 = get_global_id(1) * TCW;
    if (r0 >= N || c0 >= M) return;
    VECF acc[MLP_TR][MLP_NV];
    int s[MLP_NV];
    UNROLL for (int v = 0; v < MLP_NV; v++) s[v] = vec_start(c0, v, M);
    UNROLL for (int i = 0; i < MLP_TR; i++) UNROLL for (int v = 0; v < MLP_NV; v++) acc[i][v] = VZERO;
    FWD_PART(x1 + x1off, ld1, k1, wt)
    if (k2 > 0) FWD_PART(x2 + x2off, ld2, k2, wt + k1 * M)
    VECF bias[MLP_NV];
    UNROLL for (int v = 0; v < MLP_NV; v++) bias[v] = VLOAD(0, b + boff + s[v]);
    UNROLL for (int i = 0; i < MLP_TR; i++)
        if (r0 + i < N) {
            __global float *yr = y + yoff + (r0 + i) * ldy;
            UNROLL for (int v = 0; v < MLP_NV; v++) {
                VECF z = acc[i][v] + bias[v];
                if (relu) z = fmax(z, VZERO);
                vstore_cols(z, yr, s[v], c0 + v * MLP_VW, M);
            }
        }
}

inline float hsum(VECF v) {
    float t[MLP_VW];
    VSTORE(v, 0, t);
    float s = 0.0f;
    for (int j = 0; j < MLP_VW; j++) s += t[j];
    return s;
}

/* x . w over K values, in VW-wide pieces then the tail */
inline float dot_part(const __global float *x, const __global float *w, int K) {
    VECF a = VZERO;
    int k = 0;
    for (; k + MLP_VW <= K; k += MLP_VW) a = fma(VLOAD(0, x + k), VLOAD(0, w + k), a);
    float s = hsum(a);
    for (; k < K; k++) s = fma(x[k], w[k], s);
    return s;
}

/* Narrow layers (M < VW: the sigma and rgb heads): one work-item per sample, global N.
 * w is the original M x (k1+k2). */
__kernel void mlp_fwd_narrow(__global const float *x1, const uint x1off, const int ld1, const int k1,
                             __global const float *x2, const uint x2off, const int ld2, const int k2,
                             __global const float *w, const uint woff, __global const float *b, const uint boff,
                             __global float *y, const uint yoff, const int ldy,
                             const int N, const int M, const int relu) {
    const int n = get_global_id(0);
    if (n >= N) return;
    const int K = k1 + k2;
    for (int m = 0; m < M; m++) {
        const __global float *wr = w + woff + m * K;
        float z = dot_part(x1 + x1off + n * ld1, wr, k1);
        if (k2 > 0) z += dot_part(x2 + x2off + n * ld2, wr + k1, k2);
        z += b[boff + m];
        y[yoff + n * ldy + m] = relu ? fmax(z, 0.0f) : z;
    }
}

// ----------------------------------------------------------------------------
// input gradient: dX = dZ W (columns of part 1 then part 2)

/* acc += A(i, q) * W[pb + q, cols s] for q < len; A(i, q) = AVAL(i, q). narrow: C < VW. */
#define DX_LOOP(AVAL, narrow)                                                               \
    for (int q = 0; q < len; q++) {                                                         \
        const __global float *wr = wp + (pb + q) * ldw;                                     \
        VECF bv[MLP_NV];                                                                    \
        UNROLL for (int v = 0; v < MLP_NV; v++) bv[v] = narrow ? vload_n(wr, C) : VLOAD(0, wr + s[v]); \
        UNROLL for (int i = 0; i < MLP_TR; i++) {                                           \
            VECF a = (VECF)(AVAL(i, q));                                                    \
            UNROLL for (int v = 0; v < MLP_NV; v++) acc[i][v] = fma(a, bv[v], acc[i][v]);   \
        }                                                                                   \
    }

#define DX_STAGED(i, q) az[i][q]
#define DX_INLINE(i, q) (mask ? (yv[ro[i] + pb + (q)] > 0.0f ? dy[ro[i] + pb + (q)] : 0.0f) : dy[ro[i] + pb + (q)])

/* Global (ceil(N/TR), G): a work-item takes column tiles t = gid1, gid1 + G, ... of
 * nt1 + nt2 (CPU: G = 1). W is M x (k1+k2); a part whose has flag is 0 is skipped. */
__kernel void mlp_dx(__global const float *dy, const uint dyoff, const int ldy,
                     __global const float *yv, const uint yvoff, const int mask,
                     __global const float *w, const uint woff, const int k1, const int k2, const int M,
                     __global float *dx1, const uint dx1off, const int ld1, const int has1,
                     __global float *dx2, const uint dx2off, const int ld2, const int has2,
                     const int N, const int accumulate) {
    const int r0 = get_global_id(0) * MLP_TR;
    if (r0 >= N) return;
    dy += dyoff; yv += yvoff;
    const int ldw = k1 + k2;
    const int nt1 = has1 ? (k1 + TCW - 1) / TCW : 0, nt2 = has2 ? (k2 + TCW - 1) / TCW : 0;
    int ro[MLP_TR];
    UNROLL for (int i = 0; i < MLP_TR; i++) ro[i] = min(r0 + i, N - 1) * ldy;
#if MLP_STAGE
    float az[MLP_TR][MLP_PB];
#endif
    for (int pb = 0; pb < M; pb += MLP_STAGE ? MLP_PB : M) {
        const int len = MLP_STAGE ? min(MLP_PB, M - pb) : M;
#if MLP_STAGE
        UNROLL for (int i = 0; i < MLP_TR; i++) {
            int q = 0;
            for (; q + MLP_VW <= len; q += MLP_VW)
                VSTORE(masked(VLOAD(0, dy + ro[i] + pb + q), yv + ro[i] + pb + q, mask), 0, az[i] + q);
            for (; q < len; q++) az[i][q] = DX_INLINE(i, q);
        }
#endif
        for (int t = get_global_id(1); t < nt1 + nt2; t += get_global_size(1)) {
            const int second = t >= nt1;
            const int c0 = (second ? t - nt1 : t) * TCW, C = second ? k2 : k1;
            const __global float *wp = w + woff + (second ? k1 : 0);
            __global float *xb = second ? dx2 + dx2off : dx1 + dx1off;
            const int ldx = second ? ld2 : ld1;
            int s[MLP_NV];
            UNROLL for (int v = 0; v < MLP_NV; v++) s[v] = vec_start(c0, v, C);
            VECF acc[MLP_TR][MLP_NV];
            const int load = accumulate || pb > 0;
            UNROLL for (int i = 0; i < MLP_TR; i++) {
                const __global float *xr = xb + min(r0 + i, N - 1) * ldx;
                UNROLL for (int v = 0; v < MLP_NV; v++)
                    acc[i][v] = (load && r0 + i < N) ? vload_cols(xr, s[v], c0 + v * MLP_VW, C) : VZERO;
            }
#if MLP_STAGE
            if (C >= MLP_VW) { DX_LOOP(DX_STAGED, 0) } else { DX_LOOP(DX_STAGED, 1) }
#else
            if (C >= MLP_VW) { DX_LOOP(DX_INLINE, 0) } else { DX_LOOP(DX_INLINE, 1) }
#endif
            UNROLL for (int i = 0; i < MLP_TR; i++)
                if (r0 + i < N) {
                    __global float *xr = xb + (r0 + i) * ldx;
                    UNROLL for (int v = 0; v < MLP_NV; v++) vstore_cols(acc[i][v], xr, s[v], c0 + v * MLP_VW, C);
                }
        }
    }
}

// ----------------------------------------------------------------------------
// weight and bias gradients: dW^T = X^T dZ per chunk of samples, then the sum over chunks
//
// Partial tiles: part[((ch*nmt + mt)*(K+1) + k)*TCW + v*VW + lane] holds row k (K: the
// bias) of m-tile mt, vector v, as computed (lane j is column vec_start(mt*TCW, v, M) + j).

/* acc += A(q, i) * B(q)[v] for q < len; A(q, i) = AVAL(q, i), B(q)[v] = BVAL(q, v). */
#define DW_LOOP(AVAL, BVAL)                                                                 \
    for (int q = 0; q < len; q++) {                                                         \
        VECF bv[MLP_NV];                                                                    \
        UNROLL for (int v = 0; v < MLP_NV; v++) bv[v] = BVAL(q, v);                         \
        UNROLL for (int i = 0; i < MLP_TR; i++) {                                           \
            VECF a = (VECF)(AVAL(q, i));                                                    \
            UNROLL for (int v = 0; v < MLP_NV; v++) acc[i][v] = fma(a, bv[v], acc[i][v]);   \
        }                                                                                   \
    }

/* X[n0 + q, k-tile rows] read in place, or from the packed block (CPU) */
#define DW_X_INLINE(q, i) xp[(n0 + (q)) * ldp + ko[i]]
#define DW_X_PACKED(q, i) xt[(q) * MLP_TR + (i)]

/* dZ vector v of sample n (columns s[v]; narrow rows: lanes past M are 0) */
inline VECF dz_vec(const __global float *dy, const __global float *yv, int ldy, int n, int s, int M, int mask) {
    const __global float *d = dy + n * ldy + s;
    if (M < MLP_VW) {
        VECF z = vload_n(d, M);
        return mask ? select(VZERO, z, vload_n(yv + n * ldy + s, M) > VZERO) : z;
    }
    return masked(VLOAD(0, d), yv + n * ldy + s, mask);
}

#define DW_STAGED(q, v) stg[q][v]
#define DW_INLINE(q, v) dz_vec(dy, yv, ldy, n0 + (q), s[v], M, mask)

/* Global (G0, G1, nch): a work-item takes the k-tiles t = gid0, gid0 + G0, ... of the
 * nk1 + nk2 row tiles of X1 and X2 and the m-tiles gid1, gid1 + G1, ... over samples
 * [gid2*chunk, +chunk) (CPU: G0 = G1 = 1, so X is read once per chunk); the
 * work-items with gid0 = 0 also sum dZ for the bias.
 * MLP_STAGE: each block of NB samples of X is first packed k-tile by k-tile into
 * pack + gid2 * (nk1+nk2)*NB*TR ([t][q][i]): the tile loop then reads it in order
 * (X rows of a power-of-two length would otherwise collide in the L1 sets). */
__kernel void mlp_dw(__global const float *dy, const uint dyoff, const int ldy,
                     __global const float *yv, const uint yvoff, const int mask,
                     __global const float *x1, const uint x1off, const int ld1, const int k1,
                     __global const float *x2, const uint x2off, const int ld2, const int k2,
                     __global float *part, __global float *pack, const int N, const int M, const int chunk) {
    const int ch = get_global_id(2), nmt = (M + TCW - 1) / TCW, K = k1 + k2;
    if (ch * chunk >= N) return;
    dy += dyoff; yv += yvoff;
    const int nbeg = ch * chunk, nend = min(N, nbeg + chunk);
    const int nk1 = (k1 + MLP_TR - 1) / MLP_TR, nk2 = (k2 + MLP_TR - 1) / MLP_TR;
    const int bias = get_global_id(0) == 0;
#if MLP_STAGE
    VECF stg[MLP_NB][MLP_NV];
    __global float *xpack = pack + ch * (nk1 + nk2) * MLP_NB * MLP_TR;
    for (int n0 = nbeg; n0 < nend; n0 += MLP_NB) {
        const int len = min(MLP_NB, nend - n0);
        for (int q = 0; q < len; q++) { /* each X row read in order */
            const __global float *r1 = x1 + x1off + (n0 + q) * ld1, *r2 = x2 + x2off + (n0 + q) * ld2;
            for (int t = 0; t < nk1; t++)
                UNROLL for (int i = 0; i < MLP_TR; i++) xpack[(t * MLP_NB + q) * MLP_TR + i] = r1[min(t * MLP_TR + i, k1 - 1)];
            for (int t = 0; t < nk2; t++)
                UNROLL for (int i = 0; i < MLP_TR; i++)
                    xpack[((nk1 + t) * MLP_NB + q) * MLP_TR + i] = r2[min(t * MLP_TR + i, k2 - 1)];
        }
#else
    {
        const int n0 = nbeg, len = nend - nbeg;
#endif
        for (int mt = get_global_id(1); mt < nmt; mt += get_global_size(1)) {
            const int c0 = mt * TCW;
            __global float *pt = part + (ch * nmt + mt) * (K + 1) * TCW;
            int s[MLP_NV];
            UNROLL for (int v = 0; v < MLP_NV; v++) s[v] = vec_start(c0, v, M);
            if (bias) { /* partial row K: the column sums of dZ */
                VECF bacc[MLP_NV];
                UNROLL for (int v = 0; v < MLP_NV; v++) bacc[v] = n0 > nbeg ? VLOAD(0, pt + K * TCW + v * MLP_VW) : VZERO;
#if MLP_STAGE
                for (int q = 0; q < len; q++) UNROLL for (int v = 0; v < MLP_NV; v++) {
                    stg[q][v] = DW_INLINE(q, v);
                    bacc[v] += stg[q][v];
                }
#else
                for (int q = 0; q < len; q++) for (int v = 0; v < MLP_NV; v++) bacc[v] += DW_INLINE(q, v);
#endif
                UNROLL for (int v = 0; v < MLP_NV; v++) VSTORE(bacc[v], 0, pt + K * TCW + v * MLP_VW);
            }
#if MLP_STAGE
            else
                for (int q = 0; q < len; q++) UNROLL for (int v = 0; v < MLP_NV; v++) stg[q][v] = DW_INLINE(q, v);
#endif
            for (int t = get_global_id(0); t < nk1 + nk2; t += get_global_size(0)) {
                const int second = t >= nk1;
                const int r0 = (second ? t - nk1 : t) * MLP_TR, Kp = second ? k2 : k1;
                const __global float *xp = second ? x2 + x2off : x1 + x1off;
                const int ldp = second ? ld2 : ld1, kbase = second ? k1 : 0;
                int ko[MLP_TR];
                UNROLL for (int i = 0; i < MLP_TR; i++) ko[i] = min(r0 + i, Kp - 1);
#if MLP_STAGE
                const __global float *xt = xpack + t * MLP_NB * MLP_TR;
#endif
                VECF acc[MLP_TR][MLP_NV];
                UNROLL for (int i = 0; i < MLP_TR; i++) UNROLL for (int v = 0; v < MLP_NV; v++)
                    acc[i][v] = (n0 > nbeg && r0 + i < Kp) ? VLOAD(0, pt + (kbase + r0 + i) * TCW + v * MLP_VW) : VZERO;
#if MLP_STAGE
                DW_LOOP(DW_X_PACKED, DW_STAGED)
#else
                DW_LOOP(DW_X_INLINE, DW_INLINE)
#endif
                UNROLL for (int i = 0; i < MLP_TR; i++)
                    if (r0 + i < Kp)
                        UNROLL for (int v = 0; v < MLP_NV; v++) VSTORE(acc[i][v], 0, pt + (kbase + r0 + i) * TCW + v * MLP_VW);
            }
        }
    }
}

/* Narrow layers (M < VW: the sigma and rgb heads): vectors along k (rows of X), dZ
 * read as scalars. Global (nt1 + nt2, nch): column tile t of X1 then X2, samples
 * [gid1*chunk, +chunk). part[(ch*M + m)*(K+1) + k]; k = K holds the bias (tile 0). */
__kernel void mlp_dw_narrow(__global const float *dy, const uint dyoff, const int ldy,
                            __global const float *yv, const uint yvoff, const int mask,
                            __global const float *x1, const uint x1off, const int ld1, const int k1,
                            __global const float *x2, const uint x2off, const int ld2, const int k2,
                            __global float *part, const int N, const int M, const int chunk) {
    const int t = get_global_id(0), ch = get_global_id(1);
    const int nt1 = (k1 + TCW - 1) / TCW, nt2 = (k2 + TCW - 1) / TCW, K = k1 + k2;
    if (t >= nt1 + nt2 || ch * chunk >= N) return;
    dy += dyoff; yv += yvoff;
    const int second = t >= nt1, c0 = (second ? t - nt1 : t) * TCW, C = second ? k2 : k1;
    const __global float *xp = second ? x2 + x2off : x1 + x1off;
    const int ldp = second ? ld2 : ld1, kbase = second ? k1 : 0;
    const int nbeg = ch * chunk, nend = min(N, nbeg + chunk);
    int s[MLP_NV];
    UNROLL for (int v = 0; v < MLP_NV; v++) s[v] = vec_start(c0, v, C);
    for (int mb = 0; mb < M; mb += MLP_TR) {
        VECF acc[MLP_TR][MLP_NV];
        float sb[MLP_TR];
        UNROLL for (int i = 0; i < MLP_TR; i++) {
            sb[i] = 0.0f;
            UNROLL for (int v = 0; v < MLP_NV; v++) acc[i][v] = VZERO;
        }
        for (int n = nbeg; n < nend; n++) {
            const __global float *xr = xp + n * ldp;
            VECF xv[MLP_NV];
            UNROLL for (int v = 0; v < MLP_NV; v++) xv[v] = C < MLP_VW ? vload_n(xr, C) : VLOAD(0, xr + s[v]);
            UNROLL for (int i = 0; i < MLP_TR; i++)
                if (mb + i < M) { /* heads have 1 or 3 rows: skip the rest of the tile */
                    const int e = n * ldy + mb + i;
                    const float a = (mask && !(yv[e] > 0.0f)) ? 0.0f : dy[e];
                    sb[i] += a;
                    UNROLL for (int v = 0; v < MLP_NV; v++) acc[i][v] = fma((VECF)(a), xv[v], acc[i][v]);
                }
        }
        UNROLL for (int i = 0; i < MLP_TR; i++)
            if (mb + i < M) {
                __global float *row = part + (ch * M + mb + i) * (K + 1);
                UNROLL for (int v = 0; v < MLP_NV; v++) vstore_cols(acc[i][v], row + kbase, s[v], c0 + v * MLP_VW, C);
                if (t == 0) row[K] = sb[i];
            }
    }
}

/* dW[m*K + k] (+)= sum over chunks of mlp_dw_narrow's partials, in chunk order;
 * k = K is db[m]. Global (K+1, M). */
__kernel void mlp_dw_reduce_narrow(__global const float *part, const int nch, const int K, const int M,
                                   __global float *dw, const uint dwoff, __global float *db, const uint dboff,
                                   const int accumulate) {
    const int k = get_global_id(0), m = get_global_id(1);
    if (k > K || m >= M) return;
    float sum = 0.0f;
    for (int ch = 0; ch < nch; ch++) sum += part[(ch * M + m) * (K + 1) + k];
    __global float *o = k < K ? dw + dwoff + m * K + k : db + dboff + m;
    *o = accumulate ? *o + sum : sum;
}

/* dW[m*K + k] (+)= sum over chunks of the partial tiles, in chunk order; row k = K is
 * the bias db[m]. Global (M, K+1): consecutive work-items read consecutive slots. */
__kernel void mlp_dw_reduce(__global const float *part, const int nch, const int K, const int M,
                            __global float *dw, const uint dwoff, __global float *db, const uint dboff,
                            const int accumulate) {
    const int m = get_global_id(0), k = get_global_id(1);
    if (k > K || m >= M) return;
    const int nmt = (M + TCW - 1) / TCW, mt = m / TCW, v = (m - mt * TCW) / MLP_VW;
    const int slot = v * MLP_VW + m - vec_start(mt * TCW, v, M);
    float sum = 0.0f;
    for (int ch = 0; ch < nch; ch++) sum += part[((ch * nmt + mt) * (K + 1) + k) * TCW + slot];
    __global float *o = k < K ? dw + dwoff + m * K + k : db + dboff + m;
    *o = accumulate ? *o + sum : sum;
}
