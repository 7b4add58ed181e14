/* metrics.cl - image metrics (../shared/docs/nerf-reference.md §4): squared-error and
 * plain sums reduced per work-group in a fixed order (PSNR, means of maps), the
 * interleaved-to-planar layout change, and SSIM as tf.image.ssim defines it: an 11x11
 * Gaussian (separable) for the means, 'valid' filtering, population (co)variances.
 * The (co)variances are computed exactly centred, sum_k w_k (a_k - mu_a)(b_k - mu_b),
 * rather than E[ab] - mu_a mu_b, which cancels catastrophically in float on flat
 * regions (white backgrounds); the two are equal in exact arithmetic (sum w = 1). */

#ifndef METRICS_WG
#define METRICS_WG 64     /* work-group size of the reductions (a power of two) */
#endif
#ifndef METRICS_GROUPS
#define METRICS_GROUPS 64 /* partial sums per segment: fixes the summation order on every device */
#endif
#define SSIM_K 11          /* window taps (sigma 1.5, truncated at radius 5) */
#define SSIM_C1 0.0001f    /* (K1 * L)^2, K1 = 0.01, L = 1 */
#define SSIM_C2 0.0009f    /* (K2 * L)^2, K2 = 0.03 */

// --- fixed-order reductions ------------------------------------------------------

/* Tree sum of one value per work-item; item 0 writes the group's result. */
inline void group_sum_store(__local float *s, float v, __global float *dst) {
    uint l = get_local_id(0);
    s[l] = v;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint h = METRICS_WG / 2; h > 0; h >>= 1) {
        if (l < h) s[l] += s[l + h];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (l == 0) *dst = s[0];
}

/* partial[g] = sum of (a[i] - b[i])^2 over i = g*WG + l + k*WG*GROUPS < n, g < GROUPS.
 * Each item sums its elements with Kahan compensation. Global GROUPS*WG, local WG. */
__kernel __attribute__((reqd_work_group_size(METRICS_WG, 1, 1)))
void sqdiff_partial(__global const float *a, __global const float *b, const uint n, __global float *partial) {
    __local float s[METRICS_WG];
    float sum = 0.0f, comp = 0.0f;
    for (uint i = get_global_id(0); i < n; i += METRICS_WG * METRICS_GROUPS) {
        float d = a[i] - b[i];
        float y = d * d - comp;
        float t = sum + y;
        comp = (t - sum) - y;
        sum = t;
    }
    group_sum_store(s, sum - comp, partial + get_group_id(0));
}

/* Segment sums: segment j = get_group_id(1) covers x[x_off + j*n .. + n);
 * partial[p_off + j*GROUPS + g] as in sqdiff_partial. Global (GROUPS*WG, segments). */
__kernel __attribute__((reqd_work_group_size(METRICS_WG, 1, 1)))
void sum_partial(__global const float *x, const uint x_off, const uint n, __global float *partial, const uint p_off) {
    __local float s[METRICS_WG];
    __global const float *seg = x + x_off + (size_t)get_group_id(1) * n;
    float sum = 0.0f, comp = 0.0f;
    for (uint i = get_global_id(0); i < n; i += METRICS_WG * METRICS_GROUPS) {
        float y = seg[i] - comp;
        float t = sum + y;
        comp = (t - sum) - y;
        sum = t;
    }
    group_sum_store(s, sum - comp, partial + p_off + get_group_id(1) * METRICS_GROUPS + get_group_id(0));
}

// --- layout -------------------------------------------------------------------------

/* out[c][y][x] = in[(y*W + x)*C + c]: interleaved (H, W, C) to planar (C, H, W).
 * Global (W, H). */
__kernel void hwc_to_chw(__global const float *in, __global float *out, const int W, const int H, const int C) {
    int x = get_global_id(0), y = get_global_id(1);
    if (x >= W || y >= H) return;
    for (int c = 0; c < C; c++) out[((size_t)c * H + y) * W + x] = in[((size_t)y * W + x) * C + c];
}

// --- SSIM ---------------------------------------------------------------------------

/* Horizontal 'valid' pass of the Gaussian: in (C, H, W) -> out (C, H, W-10).
 * g: the 11 normalised taps. Global (W-10, H, C). */
__kernel void ssim_blur_h(__global const float *in, __global float *out, const int W, const int H,
                          __constant float *g) {
    int x = get_global_id(0), y = get_global_id(1), c = get_global_id(2);
    int Wv = W - (SSIM_K - 1);
    if (x >= Wv || y >= H) return;
    __global const float *row = in + ((size_t)c * H + y) * W + x;
    float s = 0.0f;
    for (int k = 0; k < SSIM_K; k++) s = fma(g[k], row[k], s);
    out[((size_t)c * H + y) * Wv + x] = s;
}

/* Vertical 'valid' pass: in (C, H, Wv) -> out (C, H-10, Wv). Global (Wv, H-10, C). */
__kernel void ssim_blur_v(__global const float *in, __global float *out, const int Wv, const int H,
                          __constant float *g) {
    int x = get_global_id(0), y = get_global_id(1), c = get_global_id(2);
    int Hv = H - (SSIM_K - 1);
    if (x >= Wv || y >= Hv) return;
    __global const float *col = in + ((size_t)c * H + y) * Wv + x;
    float s = 0.0f;
    for (int k = 0; k < SSIM_K; k++) s = fma(g[k], col[(size_t)k * Wv], s);
    out[((size_t)c * Hv + y) * Wv + x] = s;
}

/* The SSIM map: a, b (C, H, W) planar; mu_a, mu_b (C, Hv, Wv) their Gaussian means;
 * out (C, Hv, Wv) = ((2 ma mb + C1)(2 sab + C2)) / ((ma^2 + mb^2 + C1)(saa + sbb + C2))
 * with s.. the centred Gaussian-weighted (co)variances of the 11x11 window at (x, y).
 * Global (Wv, Hv, C). */
__kernel void ssim_map(__global const float *a, __global const float *b, __global const float *mu_a,
                       __global const float *mu_b, const int W, const int H, __constant float *g,
                       __global float *out) {
    int x = get_global_id(0), y = get_global_id(1), c = get_global_id(2);
    int Wv = W - (SSIM_K - 1), Hv = H - (SSIM_K - 1);
    if (x >= Wv || y >= Hv) return;
    size_t o = ((size_t)c * Hv + y) * Wv + x;
    float ma = mu_a[o], mb = mu_b[o];
    float saa = 0.0f, sbb = 0.0f, sab = 0.0f;
    size_t base = ((size_t)c * H + y) * W + x;
    for (int ky = 0; ky < SSIM_K; ky++) {
        __global const float *ra = a + base + (size_t)ky * W, *rb = b + base + (size_t)ky * W;
        float gy = g[ky];
        for (int kx = 0; kx < SSIM_K; kx++) {
            float w = gy * g[kx];
            float da = ra[kx] - ma, db = rb[kx] - mb;
            float wa = w * da;
            saa = fma(wa, da, saa);
            sab = fma(wa, db, sab);
            sbb = fma(w * db, db, sbb);
        }
    }
    float num = (2.0f * ma * mb + SSIM_C1) * (2.0f * sab + SSIM_C2);
    float den = (ma * ma + mb * mb + SSIM_C1) * (saa + sbb + SSIM_C2);
    out[o] = num / den;
}
