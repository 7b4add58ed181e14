/* tinymlp.cl - the fast mode's tiny fused MLPs (64 neurons, no biases, as
 * tiny-cuda-nn's FullyFusedMLP): forward and input-gradient backward with every
 * activation of a sample kept in registers, and the weight gradients as a chunked
 * GEMM with fixed-order sums (deterministic). The host (ngp_mlp_bwd) runs the
 * backward's kernels chunk by chunk over the samples (base: the chunk's first sample),
 * with the intermediate gradients in chunk-sized scratch rows (leading dim lds) that
 * stay in the caches between the kernels.
 *
 *   density net: enc (DIN = 2L) -> 64 ReLU -> 16 linear   (out row 0 = log-density)
 *   colour net:  cin (32 = 16 geo + 16 SH) -> 64 ReLU -> 64 ReLU -> 3 linear (logits)
 * Weights are row-major (out, in) slices of the parameter buffer at P + offset.
 *
 * Layouts (feature-major): row f of sample n at buf[f*ld + n]. A work-item takes
 * VW consecutive samples as one vector (VW = 16 on a CPU, 1 on a GPU); N is padded
 * to a multiple of VW by the caller and every row below it must hold finite values.
 * Vectors are accessed through aligned pointers (vload16/vstore16 are split into
 * 128-bit pieces by PoCL): buffers start at offset 0 and ld is a multiple of 64. */

#ifndef VW
#define VW 16
#endif
#ifndef DIN
#define DIN 32
#endif
#define HID 64
#define DOUT 16
#define CIN 32
#define GEO 16
#define COUT 3
#ifndef JB
#define JB 4 /* outputs computed together (register blocking) */
#endif
#ifndef NS
#define NS 1 /* vectors of samples per work-item, one after another */
#endif
/* n: the first sample of each of the work-item's NS vectors below N */
#define SAMPLE_LOOP for (uint s_ = 0, n; s_ < NS && (n = (get_global_id(0) * NS + s_) * VW) < N; s_++)

#if VW == 1
typedef float vf;
typedef int vi;
typedef uint vu;
#define LANES 0
#define VLD(p) (*(p))
#define VST(v, p) (*(p) = (v))
inline float vsum(vf v) { return v; }
#elif VW == 4
typedef float4 vf;
typedef int4 vi;
typedef uint4 vu;
#define LANES ((int4)(0, 1, 2, 3))
#define VLD(p) (*(__global const vf *)(p))
#define VST(v, p) (*(__global vf *)(p) = (v))
inline float vsum(vf v) { float t[4]; vstore4(v, 0, t); return ((t[0] + t[1]) + t[2]) + t[3]; }
#elif VW == 8
typedef float8 vf;
typedef int8 vi;
typedef uint8 vu;
#define LANES ((int8)(0, 1, 2, 3, 4, 5, 6, 7))
#define VLD(p) (*(__global const vf *)(p))
#define VST(v, p) (*(__global vf *)(p) = (v))
inline float vsum(vf v) {
    float t[8], s = 0.0f;
    vstore8(v, 0, t);
    for (int i = 0; i < 8; i++) s += t[i];
    return s;
}
#elif VW == 16
typedef float16 vf;
typedef int16 vi;
typedef uint16 vu;
#define LANES ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define VLD(p) (*(__global const vf *)(p))
#define VST(v, p) (*(__global vf *)(p) = (v))
inline float vsum(vf v) { /* lanes in order (swizzles of float16 crash Oclgrind) */
    float t[16], s = 0.0f;
    vstore16(v, 0, t);
    for (int i = 0; i < 16; i++) s += t[i];
    return s;
}
#else
#error "VW must be 1, 4, 8 or 16"
#endif

/* VSTO: the stores of whole rows of outputs. On x86 (PoCL) non-temporal: at 2^18
 * samples the outputs (tens of MB) do not stay in the caches anyway, and an ordinary
 * store that misses first reads its line (the read-for-ownership doubles the traffic
 * and stalls the store buffer). Every kernel that uses them ends its work-item with
 * an sfence (the non-temporal stores are weakly ordered: the fence orders them
 * before whatever tells another thread that the work-item is done). NT_STORE=0
 * turns them off; elsewhere (GPUs, Oclgrind) they are ordinary stores. */
#ifndef NT_STORE
#define NT_STORE 1
#endif
#if NT_STORE && VW > 1 && defined(__clang__) && defined(__x86_64__)
#define VSTO(v, p) __builtin_nontemporal_store((v), (__global vf *)(p))
#define NT_FENCE() __builtin_ia32_sfence()
#else
#define VSTO(v, p) VST(v, p)
#define NT_FENCE()
#endif

/* The ReLU's derivative works on the bits with integer ops (-bits(h) >> 31 is all
 * ones iff h > 0, h >= +0: the forward adds +0 to fmax's result), not a compare, fmin
 * or select: PoCL splits those into 128-bit pieces for float16. */
#if VW == 1
#define VMASK(c) (-(int)(c))
#define AS_VF as_float
#define AS_VI as_int
#define AS_VU as_uint
#else
#define VMASK(c) (c)
#define AS_VF CN_CAT(as_float, VW)
#define AS_VI CN_CAT(as_int, VW)
#define AS_VU CN_CAT(as_uint, VW)
#endif
#define CN_CAT_(a, b) a##b
#define CN_CAT(a, b) CN_CAT_(a, b)
/* v where the lane's sample index is below nreal, else 0 */
#define LANE_MASK(v, n, nreal) AS_VF(AS_VI(v) & VMASK((vi)(LANES + (int)(n)) < (vi)(int)(nreal)))

/* The ReLU masks: a kept activation (hid, h1, h2: rows 0..63 the values) has two more
 * rows, 64 and 65, whose lanes hold the bits (h > 0) of units 0..31 and 32..63 (bit
 * j & 31), written by the forward with the values. The backward's data kernels read
 * these 2 rows instead of 64: far fewer rows streaming in from memory at once.
 * MASK_ACC: mb |= (h > 0) << (i & 31) for unit i (as min(bits(h), 1): one op where the
 * sign test takes two, a 3-8 % faster forward); after units 31 and 63 the row goes to
 * dst and mb starts again. MASK_GRAD: a where bit j & 31 of the mask row mr is set,
 * else 0 (what the unit's value would give: the same bits). */
#define MASK_ACC(mb, h, i, dst)                                              \
    do {                                                                     \
        mb |= AS_VI(min(AS_VU(h), (vu)1u) << ((i) & 31));                    \
        if (((i) & 31) == 31) { VSTO(AS_VF(mb), dst); mb = (vi)0; }          \
    } while (0)
#define MASK_GRAD(a, mr, j) AS_VF(AS_VI(a) & (AS_VI(AS_VU(mr) << (31 - ((j) & 31))) >> 31))

// ---------------------------------------------------------------------------
// The forward kernels store each block of JB outputs as soon as it is final (EPI(i)
// after output i; NO_EPI: nothing), with the store condition outside the layer: the
// stores, which miss the caches, drain behind the next block's FMAs instead of
// filling the store buffer in one burst at the end (AVX2, 2^18 samples: 10-15 %
// less time). In the backward kernels the same spreading was slower (col_bwd +10 %),
// so they keep their stores after the layer.
#define NO_EPI(i)

/* KUNROLL: the inner (reduction) loop of a layer. Fully unrolled, LLVM's scheduler
 * (PoCL, AVX2) reordered the JB independent sums into one chain after another, each
 * FMA waiting on the last (4 cycles); kept as a loop, every iteration issues the JB x 2
 * independent FMAs of its k (CPU: dens_geo 5 %, col_fwd 13 % less time, the same ops
 * in the same order: the same bits). On a GPU (VW 1) the loops are unrolled so that
 * the per-sample arrays stay in registers. */
#ifndef KUNROLL
#if VW == 1
#define KUNROLL "unroll"
#else
#define KUNROLL "unroll 1"
#endif
#endif

// y[j] = act(sum_k W[j*K + k] x[k]) for j < M (M a multiple of JB), then EPI(j)
#define DENSE_FWD(y, W, x, M, K, RELU, EPI)                                  \
    for (int j = 0; j < (M); j += JB) {                                      \
        vf acc[JB];                                                          \
        _Pragma("unroll") for (int u = 0; u < JB; u++) acc[u] = (vf)0.0f;    \
        _Pragma(KUNROLL) for (int k = 0; k < (K); k++) {                    \
            vf xk_ = (x)[k];                                                 \
            _Pragma("unroll") for (int u = 0; u < JB; u++) acc[u] = fma((vf)((W)[(j + u) * (K) + k]), xk_, acc[u]); \
        }                                                                    \
        _Pragma("unroll") for (int u = 0; u < JB; u++) {                     \
            (y)[j + u] = (RELU) ? fmax(acc[u], (vf)0.0f) + 0.0f : acc[u];    \
            EPI(j + u);                                                      \
        }                                                                    \
    }

// dx[k] = sum_j W[j*K + k] dy[j] for k < K (K a multiple of JB), then EPI(k)
#define DENSE_BWD(dx, W, dy, M, K, EPI)                                      \
    for (int k = 0; k < (K); k += JB) {                                      \
        vf acc[JB];                                                          \
        _Pragma("unroll") for (int u = 0; u < JB; u++) acc[u] = (vf)0.0f;    \
        _Pragma(KUNROLL) for (int j = 0; j < (M); j++) {                    \
            vf dyj_ = (dy)[j];                                               \
            _Pragma("unroll") for (int u = 0; u < JB; u++) acc[u] = fma((vf)((W)[j * (K) + k + u]), dyj_, acc[u]); \
        }                                                                    \
        _Pragma("unroll") for (int u = 0; u < JB; u++) {                     \
            (dx)[k + u] = acc[u];                                            \
            EPI(k + u);                                                      \
        }                                                                    \
    }

// ---------------------------------------------------------------------------
// density net forward: out (16 x ld) = W1 relu(W0 enc); hid (64 x ld) kept when store
__kernel void dens_fwd(const uint N, const uint ld, __global const float *restrict enc,
                       __global const float *restrict P, const uint w0, const uint w1,
                       __global float *restrict hid, const uint store, __global float *restrict out) {
    SAMPLE_LOOP {
        vf x[DIN], h[HID], y[DOUT];
#pragma unroll
        for (int k = 0; k < DIN; k++) x[k] = VLD(enc + k * ld + n);
        vi mb = (vi)0;
#define EPI_H(i) VSTO(h[i], hid + (i) * ld + n); MASK_ACC(mb, h[i], i, hid + (HID + ((i) >> 5)) * ld + n)
#define EPI_Y(i) VSTO(y[i], out + (i) * ld + n)
        if (store) {
            DENSE_FWD(h, P + w0, x, HID, DIN, 1, EPI_H);
        } else {
            DENSE_FWD(h, P + w0, x, HID, DIN, 1, NO_EPI);
        }
        DENSE_FWD(y, P + w1, h, DOUT, HID, 0, EPI_Y);
#undef EPI_H
#undef EPI_Y
    }
    NT_FENCE();
}

// the log-density alone (row 0 of the density net's output) of samples base + n,
// n < N (base a multiple of 16), from their features at rows eb + n of enc (DIN x eld;
// eb a multiple of 16): marching and the occupancy grid need nothing else
__kernel void dens_sigma(const uint N, const uint base, const uint ld, __global const float *restrict enc,
                         __global const float *restrict P, const uint w0, const uint w1,
                         __global float *restrict out, const uint eb, const uint eld) {
    SAMPLE_LOOP {
        uint m = n + base;
        vf x[DIN], h[HID];
#pragma unroll
        for (int k = 0; k < DIN; k++) x[k] = VLD(enc + k * eld + eb + n);
        DENSE_FWD(h, P + w0, x, HID, DIN, 1, NO_EPI);
#if VW == 1
        __global const float *W1 = P + w1;
        vf acc = (vf)0.0f;
#pragma unroll
        for (int j = 0; j < HID; j++) acc = fma((vf)W1[j], h[j], acc);
        VST(acc, out + m);
#else
        /* outputs 0..JB-1 as dens_fwd computes them (row 0 kept): JB independent sums
         * instead of one chain of 64 dependent FMAs */
        vf y[JB];
        DENSE_FWD(y, P + w1, h, JB, HID, 0, NO_EPI);
        VST(y[0], out + m);
#endif
    }
}

// the density net's 16 outputs (row 0 the log-density, rows 1..15 geo features) of
// samples base + n, n < N (base a multiple of 16), into out (16 x ld at base + n), from
// their features at rows eb + n of enc (DIN x eld): the renderer's pass A keeps the
// outputs (its features are a round's scratch), so that its pass B runs only the colour
// net. The same ops as dens_fwd (and row 0 as dens_sigma): the same bits. Ordinary
// stores: the rows are read back soon (the round's absorb, then the gather of the live
// samples).
__kernel void dens_geo(const uint N, const uint base, const uint ld, __global const float *restrict enc,
                       __global const float *restrict P, const uint w0, const uint w1,
                       __global float *restrict out, const uint eb, const uint eld) {
    SAMPLE_LOOP {
        uint m = n + base;
        vf x[DIN], h[HID], y[DOUT];
#pragma unroll
        for (int k = 0; k < DIN; k++) x[k] = VLD(enc + k * eld + eb + n);
        DENSE_FWD(h, P + w0, x, HID, DIN, 1, NO_EPI);
#define EPI_G(i) VST(y[i], out + (i) * ld + m)
        DENSE_FWD(y, P + w1, h, DOUT, HID, 0, EPI_G);
#undef EPI_G
    }
}

// density net backward of samples base + n (n < N): dout (16 x lds, at n) -> dhid
// (64 x lds, at n, after the ReLU mask) and denc (DIN x ld, at base + n); hid (64 x ld,
// at base + n). dout and dhid are the backward's scratch rows (ordinary stores: a
// chunk of them stays in the caches for the weight gradients); denc goes to memory.
__kernel void dens_bwd(const uint N, const uint ld, const uint base, const uint lds,
                       __global const float *restrict dout, __global const float *restrict hid,
                       __global const float *restrict P, const uint w0, const uint w1,
                       __global float *restrict dhid, __global float *restrict denc) {
    SAMPLE_LOOP {
        uint m = n + base;
        vf g[DOUT], dh[HID], dx[DIN];
        vi mk[2] = {AS_VI(VLD(hid + HID * ld + m)), AS_VI(VLD(hid + (HID + 1) * ld + m))};
#pragma unroll
        for (int o = 0; o < DOUT; o++) g[o] = VLD(dout + o * lds + n);
        DENSE_BWD(dh, P + w1, g, DOUT, HID, NO_EPI);
#pragma unroll
        for (int j = 0; j < HID; j++) {
            dh[j] = MASK_GRAD(dh[j], mk[j >> 5], j);
            VST(dh[j], dhid + j * lds + n);
        }
        DENSE_BWD(dx, P + w0, dh, HID, DIN, NO_EPI);
#pragma unroll
        for (int k = 0; k < DIN; k++) VSTO(dx[k], denc + k * ld + m);
    }
    NT_FENCE();
}

// ---------------------------------------------------------------------------
// colour net forward: rgb (3 x ld) = sigmoid(W2 relu(W1 relu(W0 cin))); h1, h2 kept when store
__kernel void col_fwd(const uint N, const uint ld, __global const float *restrict cin,
                      __global const float *restrict P, const uint w0, const uint w1, const uint w2,
                      __global float *restrict h1, __global float *restrict h2, const uint store,
                      __global float *restrict rgb) {
    SAMPLE_LOOP {
        vf x[CIN], a[HID], b[HID];
#pragma unroll
        for (int k = 0; k < CIN; k++) x[k] = VLD(cin + k * ld + n);
        vi mb = (vi)0;
#define EPI_A(i) VSTO(a[i], h1 + (i) * ld + n); MASK_ACC(mb, a[i], i, h1 + (HID + ((i) >> 5)) * ld + n)
#define EPI_B(i) VSTO(b[i], h2 + (i) * ld + n); MASK_ACC(mb, b[i], i, h2 + (HID + ((i) >> 5)) * ld + n)
        if (store) {
            DENSE_FWD(a, P + w0, x, HID, CIN, 1, EPI_A);
            DENSE_FWD(b, P + w1, a, HID, HID, 1, EPI_B);
        } else {
            DENSE_FWD(a, P + w0, x, HID, CIN, 1, NO_EPI);
            DENSE_FWD(b, P + w1, a, HID, HID, 1, NO_EPI);
        }
#undef EPI_A
#undef EPI_B
        __global const float *W2 = P + w2;
        vf acc[COUT]; /* the 3 outputs together: 3 independent sums, not 3 chains in turn */
#pragma unroll
        for (int o = 0; o < COUT; o++) acc[o] = (vf)0.0f;
        _Pragma(KUNROLL) for (int j = 0; j < HID; j++) {
            vf bj = b[j];
#pragma unroll
            for (int o = 0; o < COUT; o++) acc[o] = fma((vf)W2[o * HID + j], bj, acc[o]);
        }
#pragma unroll
        for (int o = 0; o < COUT; o++) VSTO(1.0f / (1.0f + exp(-acc[o])), rgb + o * ld + n);
    }
    NT_FENCE();
}

// colour net backward of samples base + n (n < N): dlogit (3 x ld), dsig (ld), h1, h2
// (64 x ld), all at base + n -> the scratch rows (lds, at n) dh2, dh1 (64, masked) and
// the geo gradient dgeo (16) = (W0^T dh1)[0..16) plus dsig on row 0 (log-density).
// Samples n >= nreal (the padding) get zero gradients whatever dlogit and dsig hold there.
// The scratch is stored with ordinary stores (see dens_bwd).
__kernel void col_bwd(const uint N, const uint nreal, const uint ld, const uint base,
                      __global const float *restrict dlogit, __global const float *restrict dsig,
                      __global const float *restrict h1, __global const float *restrict h2,
                      __global const float *restrict P, const uint w0, const uint w1, const uint w2,
                      const uint lds, __global float *restrict dh1, __global float *restrict dh2,
                      __global float *restrict dgeo) {
    SAMPLE_LOOP {
        uint m = n + base;
        vf g[4], db[HID], da[HID];
        vi m2[2] = {AS_VI(VLD(h2 + HID * ld + m)), AS_VI(VLD(h2 + (HID + 1) * ld + m))};
        vi m1[2] = {AS_VI(VLD(h1 + HID * ld + m)), AS_VI(VLD(h1 + (HID + 1) * ld + m))};
#pragma unroll
        for (int o = 0; o < COUT; o++) g[o] = LANE_MASK(VLD(dlogit + o * ld + m), n, nreal);
        g[3] = LANE_MASK(VLD(dsig + m), n, nreal);
        __global const float *W2 = P + w2;
#pragma unroll
        for (int j = 0; j < HID; j++) {
            vf acc = (vf)0.0f;
#pragma unroll
            for (int o = 0; o < COUT; o++) acc = fma((vf)W2[o * HID + j], g[o], acc);
            db[j] = MASK_GRAD(acc, m2[j >> 5], j);
            VST(db[j], dh2 + j * lds + n);
        }
        DENSE_BWD(da, P + w1, db, HID, HID, NO_EPI);
#pragma unroll
        for (int j = 0; j < HID; j++) {
            da[j] = MASK_GRAD(da[j], m1[j >> 5], j);
            VST(da[j], dh1 + j * lds + n);
        }
        __global const float *W0 = P + w0;
        for (int k = 0; k < GEO; k += JB) {
            vf acc[JB];
#pragma unroll
            for (int u = 0; u < JB; u++) acc[u] = (vf)0.0f;
            _Pragma(KUNROLL) for (int j = 0; j < HID; j++) {
#pragma unroll
                for (int u = 0; u < JB; u++) acc[u] = fma((vf)W0[j * CIN + k + u], da[j], acc[u]);
            }
            if (k == 0) acc[0] += g[3];
#pragma unroll
            for (int u = 0; u < JB; u++) VST(acc[u], dgeo + (k + u) * lds + n);
        }
    }
}

// ---------------------------------------------------------------------------
// weight gradients: part[poff + (c*M + m)*K + k] = sum_{n in chunk c} A[abase + m*lda + n]
// B[bbase + k*ldb + n] (chunk c = samples [c*chunk, min(N, (c+1)*chunk)), chunk a
// multiple of WVW; N, abase and bbase multiples of WVW; A's samples >= nreal count as
// zero). Global size (ceil(K/WK), ceil(M/WM), chunks); a work-item owns a WM x WK tile of WVW-lane accumulators
// (summed lane by lane in order at the end): WM*WK + WM + 1 vectors must fit the
// registers (AVX2: 16 of 8 floats, hence WVW 8 and 4 x 2 or 3 x 4 on a CPU).
#ifndef WVW
#define WVW VW
#endif
#ifndef WM
#define WM 4
#endif
#ifndef WK
#define WK 4
#endif
#if WVW == 1
typedef float wf;
typedef int wi;
#define WLANES 0
#define WMASK(c) (-(int)(c))
#define AS_WF as_float
#define AS_WI as_int
inline float wsum_lanes(wf v) { return v; }
#else
#define wf CN_CAT(float, WVW)
#define wi CN_CAT(int, WVW)
#define WMASK(c) (c)
#define AS_WF CN_CAT(as_float, WVW)
#define AS_WI CN_CAT(as_int, WVW)
#if WVW == 4
#define WLANES ((int4)(0, 1, 2, 3))
#elif WVW == 8
#define WLANES ((int8)(0, 1, 2, 3, 4, 5, 6, 7))
#elif WVW == 16
#define WLANES ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#else
#error "WVW must be 1, 4, 8 or 16"
#endif
inline float wsum_lanes(wf v) { /* lanes in order */
    float t[WVW], s = 0.0f;
    CN_CAT(vstore, WVW)(v, 0, t);
    for (int i = 0; i < WVW; i++) s += t[i];
    return s;
}
#endif
#define WLD(p) (*(__global const wf *)(p))
#define WLANE_MASK(v, n, nreal) AS_WF(AS_WI(v) & WMASK((wi)(WLANES + (int)(n)) < (wi)(int)(nreal)))

__kernel void wgrad(const uint N, const uint nreal, const uint M, const uint K, __global const float *restrict A,
                    const uint lda, const uint abase, __global const float *restrict B, const uint ldb,
                    const uint bbase, const uint chunk, __global float *restrict part, const uint poff) {
    uint k0 = get_global_id(0) * WK, m0 = get_global_id(1) * WM, c = get_global_id(2);
    if (k0 >= K || m0 >= M) return;
    uint n0 = c * chunk, n1 = min(N, n0 + chunk);
    __global const float *a[WM], *b[WK];
#pragma unroll
    for (int u = 0; u < WM; u++) a[u] = A + abase + (size_t)min(m0 + u, M - 1) * lda;
#pragma unroll
    for (int u = 0; u < WK; u++) b[u] = B + bbase + (size_t)min(k0 + u, K - 1) * ldb;
    wf acc[WM][WK];
#pragma unroll
    for (int i = 0; i < WM; i++)
#pragma unroll
        for (int j = 0; j < WK; j++) acc[i][j] = (wf)0.0f;
    /* whole vectors of real samples first, then the one vector that straddles nreal */
    uint nfull = max(n0, min(n1, nreal / WVW * WVW));
    for (uint n = n0; n < nfull; n += WVW) {
        wf av[WM];
#pragma unroll
        for (int u = 0; u < WM; u++) av[u] = WLD(a[u] + n);
#pragma unroll
        for (int j = 0; j < WK; j++) {
            wf bv = WLD(b[j] + n);
#pragma unroll
            for (int i = 0; i < WM; i++) acc[i][j] = fma(av[i], bv, acc[i][j]);
        }
    }
    for (uint n = nfull; n < n1; n += WVW) {
        wf av[WM];
#pragma unroll
        for (int u = 0; u < WM; u++) av[u] = WLANE_MASK(WLD(a[u] + n), n, nreal);
#pragma unroll
        for (int j = 0; j < WK; j++) {
            wf bv = WLD(b[j] + n);
#pragma unroll
            for (int i = 0; i < WM; i++) acc[i][j] = fma(av[i], bv, acc[i][j]);
        }
    }
    __global float *p = part + poff + (size_t)c * M * K;
#pragma unroll
    for (int i = 0; i < WM; i++)
#pragma unroll
        for (int j = 0; j < WK; j++)
            if (m0 + i < M && k0 + j < K) p[(m0 + i) * K + k0 + j] = wsum_lanes(acc[i][j]);
}

// grad[goff + i] += sum_c part[poff + c*MK + i], c = 0, 1, ... in order
__kernel void wsum(const uint MK, const uint nchunks, __global const float *restrict part, const uint poff,
                   __global float *restrict grad, const uint goff) {
    uint i = get_global_id(0);
    if (i >= MK) return;
    float s = 0.0f;
    for (uint c = 0; c < nchunks; c++) s += part[poff + (size_t)c * MK + i];
    grad[goff + i] += s;
}
