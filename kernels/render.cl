/* render.cl - nerf-pytorch raw2outputs: volume rendering of per-sample density
 * and colour logits into per-ray colour, depth, opacity and disparity, and its
 * backward to the raw density and the logits, O(S) per ray.
 * Work-groups: RENDER_TS samples x RENDER_RAYS rays; the samples of each ray are
 * taken in tiles of RENDER_TS: every work-item computes one sample's exp/sigmoid
 * (vectorised, coalesced), then one work-item per ray walks the tile in order
 * (the transmittance product and the sums: the same order as the reference).
 *   sigma_n = sigma_raw[n] + N(0,1) * noise_std   (noise: Box-Muller of the
 *             counter RNG at indices 2n, 2n+1; regenerated identically in bwd)
 *   dist_s  = (z[s+1] - z[s]) * |d_r|, the last 1e10 * |d_r|
 *   alpha_s = 1 - exp(-relu(sigma_s) * dist_s)
 *   T_s     = prod_{j<s} (1 - alpha_j + 1e-10),  w_s = alpha_s * T_s
 *   c_s     = sigmoid(logits_s)
 *   rgb = sum w c (+ 1 - acc with white_bkgd), depth = sum w z, acc = sum w,
 *   disp = 1 / max(1e-10, depth / acc)   (an empty ray, 0/0, gives 1e10; torch gives NaN) */
#pragma OPENCL FP_CONTRACT OFF

/* Helpers are forced inline: PoCL's inliner otherwise leaves calls that stop it
 * vectorising across work-items (measured: Box-Muller noise 8x slower). */
#define OPS_INLINE inline __attribute__((always_inline))

#ifndef RENDER_TS
#define RENDER_TS 64 /* samples per tile: dim 0 of the work-group */
#endif
#ifndef RENDER_RAYS
#define RENDER_RAYS 2 /* rays per work-group: dim 1 */
#endif

// ----------------------------------------------------------------------------
// helpers

/* cos(y) for |y| <= 2 pi without branches (it vectorises; PoCL's cos does not):
 * Cody-Waite reduction by multiples of pi/4, Cephes' minimax polynomials; absolute
 * error <= 1e-7 (the same code as encode.cl's enc_sin). */
OPS_INLINE float cw_cos(float y) {
    float ay = fabs(y);
    uint j = convert_uint_sat(ay * 1.27323954f);
    j += j & 1u;
    float fj = (float)j;
    float r = (((ay - fj * 0.78515625f) - fj * 2.4199485778808594e-4f) + fj * 8.149072527885437e-8f) -
              fj * 3.038550314138355e-11f;
    uint q = (j >> 1) + 1u;
    float z = r * r;
    float sp = ((-1.9515295891e-4f * z + 8.3321608736e-3f) * z - 1.6666654611e-1f) * z * r + r;
    float cp = ((2.443315711809948e-5f * z - 1.388731625493765e-3f) * z + 4.166664568298827e-2f) * z * z -
               0.5f * z + 1.0f;
    float v = (q & 1u) ? cp : sp;
    return (q & 2u) ? -v : v;
}

/* log(x) for a positive normal x without branches (PoCL's log does not vectorise):
 * x = m 2^e with m in [sqrt(1/2), sqrt(2)), Cephes' logf polynomial in m - 1;
 * within 1 ulp on all 2^24 values 1 - U of Box-Muller (checked exhaustively). */
OPS_INLINE float cw_log(float x) {
    int ix = as_int(x);
    int e = ((ix >> 23) & 0xff) - 126;
    float m = as_float((ix & 0x007fffff) | 0x3f000000); /* [0.5, 1) */
    int lo = m < 0.70710678f;
    e -= lo;
    float f = lo ? m + m - 1.0f : m - 1.0f;
    float z = f * f, fe = (float)e;
    float y = ((((((((7.0376836292e-2f * f - 1.1514610310e-1f) * f + 1.1676998740e-1f) * f - 1.2420140846e-1f) * f +
                   1.4249322787e-1f) * f - 1.6668057665e-1f) * f + 2.0000714765e-1f) * f - 2.4999993993e-1f) * f +
               3.3333331174e-1f) * f * z;
    y += -2.12194440e-4f * fe;
    y += -0.5f * z;
    return (f + y) + 0.693359375f * fe;
}

/* N(0,1) for sample n: Box-Muller of U1 = rng(2n), U2 = rng(2n+1); 1 - U1 is in (0, 1]. */
OPS_INLINE float rnd_normal(uint seed, uint stream, uint n) {
    float u1 = cn_rng_uniform(seed, stream, 2u * n), u2 = cn_rng_uniform(seed, stream, 2u * n + 1u);
    return sqrt(-2.0f * cw_log(1.0f - u1)) * cw_cos(6.2831853f * u2);
}

OPS_INLINE float sigmoid_f(float x) { return 1.0f / (1.0f + exp(-x)); }

/* clamp(x, -b, b) for b >= 0, the same bits, with no negated operand. Not clamp(E - P,
 * -B * Tn, B * Tn) in render_bwd: there the compiler may hoist -B (B is loop-invariant)
 * out of the tile loop, and Intel's OpenCL CPU compiler (2026.2, optimised builds; with
 * -cl-opt-disable it is right) then keeps that hoisted value, live across the loop's
 * barriers, once per work-group instead of once per work-item: work-item 0, the only
 * one whose B is set, read another work-item's -B (-0, or the other ray's), and every
 * negative suffix was clamped to -0 (dsigma_raw wrong, test_render test_negative_suffix).
 * Keep negations of values that live across a barrier out of these loops. */
OPS_INLINE float clamp_abs(float x, float b) { return fabs(x) <= b ? x : copysign(b, x); }

OPS_INLINE float ray_norm(__global const float *d, uint r) {
    float a = d[3 * r], b = d[3 * r + 1], c = d[3 * r + 2];
    return sqrt(a * a + b * b + c * c);
}

/* sigma_raw (+ noise) of sample n, and dist_s, for sample s of S at n = r*S + s. */
OPS_INLINE float sample_sigma(__global const float *sg, uint so, uint lds, uint n, float noise_std, uint seed,
                          uint stream) {
    float sig = sg[so + n * lds];
    if (noise_std > 0.0f) sig += rnd_normal(seed, stream, n) * noise_std;
    return sig;
}

OPS_INLINE float sample_dist(__global const float *z, uint n, uint s, uint S, float dn) {
    return (s + 1 < S ? z[n + 1] - z[n] : 1e10f) * dn;
}

// ----------------------------------------------------------------------------
// forward

/* Per ray r < R: rgb[3r..3r+2], depth[r], acc[r], disp[r]; weights[n] per sample.
 * sigma of sample n at sg[so + n*lds], logits at cl[co + n*ldc + {0,1,2}].
 * Range (RENDER_TS, R), local (RENDER_TS, RENDER_RAYS). */
__kernel __attribute__((reqd_work_group_size(RENDER_TS, RENDER_RAYS, 1)))
void render_fwd(__global const float *sg, const uint so, const uint lds, __global const float *cl, const uint co,
                const uint ldc, __global const float *z, __global const float *d, const float noise_std,
                const uint seed, const uint stream, const int white, __global float *rgb, __global float *depth,
                __global float *acc, __global float *disp, __global float *weights, const uint R, const uint S) {
    __local float l_alpha[RENDER_RAYS][RENDER_TS], l_tau[RENDER_RAYS][RENDER_TS];
    __local float l_c0[RENDER_RAYS][RENDER_TS], l_c1[RENDER_RAYS][RENDER_TS], l_c2[RENDER_RAYS][RENDER_TS];
    const uint i = get_local_id(0), y = get_local_id(1), r = get_global_id(1);
    const int live = r < R; /* padding rays still reach the barriers */
    const float dn = live ? ray_norm(d, r) : 0.0f;
    float T = 1.0f, c0 = 0.0f, c1 = 0.0f, c2 = 0.0f, dep = 0.0f, ac = 0.0f; /* work-item i == 0 */
    for (uint t0 = 0; t0 < S; t0 += RENDER_TS) {
        uint s = t0 + i, n = r * S + s;
        if (live && s < S) {
            float sig = sample_sigma(sg, so, lds, n, noise_std, seed, stream);
            float alpha = 1.0f - exp(-(fmax(sig, 0.0f) * sample_dist(z, n, s, S, dn)));
            uint cb = co + n * ldc;
            l_alpha[y][i] = alpha;
            l_tau[y][i] = 1.0f - alpha + 1e-10f;
            l_c0[y][i] = sigmoid_f(cl[cb]);
            l_c1[y][i] = sigmoid_f(cl[cb + 1]);
            l_c2[y][i] = sigmoid_f(cl[cb + 2]);
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        if (live && i == 0) {
            uint m = min((uint)RENDER_TS, S - t0);
            for (uint k = 0; k < m; k++) {
                uint nk = r * S + t0 + k;
                float wt = l_alpha[y][k] * T;
                T = T * l_tau[y][k];
                c0 += wt * l_c0[y][k];
                c1 += wt * l_c1[y][k];
                c2 += wt * l_c2[y][k];
                dep += wt * z[nk];
                ac += wt;
                weights[nk] = wt;
            }
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (live && i == 0) {
        if (white) {
            c0 += 1.0f - ac;
            c1 += 1.0f - ac;
            c2 += 1.0f - ac;
        }
        rgb[3 * r] = c0;
        rgb[3 * r + 1] = c1;
        rgb[3 * r + 2] = c2;
        depth[r] = dep;
        acc[r] = ac;
        float q = dep / ac;
        disp[r] = 1.0f / (q > 1e-10f ? q : 1e-10f);
    }
}

// ----------------------------------------------------------------------------
// backward

/* Given g = drgb[3r..] = dL/d rgb_map and rgb_map from the forward:
 *   e_s = g . c_s - white * (g0 + g1 + g2)                (dL/dw_s)
 *   dL/dlogit_s = w_s * g * c_s * (1 - c_s)
 *   dL/dalpha_s = e_s T_s - (sum_{i>s} e_i w_i) / (1 - alpha_s + 1e-10)
 *   dL/dsigma_raw_s = [sigma_s > 0] * dL/dalpha_s * exp(-relu(sigma_s) dist_s) * dist_s
 * with the suffix sum_{i>s} e_i w_i = E - sum_{i<=s} e_i w_i streamed from
 * E = sum_i e_i w_i = g . rgb_map - white * (g0 + g1 + g2) (the last sample's suffix is 0),
 * clamped to its bound |suffix| <= max|e| T_{s+1}.
 * Writes dsigma at dsg[dso + n*ldds], dlogits at dcl[dco + n*lddc + {0,1,2}].
 * Range (RENDER_TS, R), local (RENDER_TS, RENDER_RAYS). */
__kernel __attribute__((reqd_work_group_size(RENDER_TS, RENDER_RAYS, 1)))
void render_bwd(__global const float *sg, const uint so, const uint lds, __global const float *cl, const uint co,
                const uint ldc, __global const float *z, __global const float *d, const float noise_std,
                const uint seed, const uint stream, const int white, __global const float *rgb,
                __global const float *drgb, __global float *dsg, const uint dso, const uint ldds,
                __global float *dcl, const uint dco, const uint lddc, const uint R, const uint S) {
    __local float l_alpha[RENDER_RAYS][RENDER_TS], l_tau[RENDER_RAYS][RENDER_TS], l_e[RENDER_RAYS][RENDER_TS];
    __local float l_w[RENDER_RAYS][RENDER_TS], l_da[RENDER_RAYS][RENDER_TS];
    const uint i = get_local_id(0), y = get_local_id(1), r = get_global_id(1);
    const int live = r < R;
    const float dn = live ? ray_norm(d, r) : 0.0f;
    const float g0 = live ? drgb[3 * r] : 0.0f, g1 = live ? drgb[3 * r + 1] : 0.0f, g2 = live ? drgb[3 * r + 2] : 0.0f;
    const float gw = white ? g0 + g1 + g2 : 0.0f;
    float T = 1.0f, P = 0.0f, E = 0.0f, B = 0.0f; /* work-item i == 0 */
    if (live && i == 0) {
        E = g0 * rgb[3 * r] + g1 * rgb[3 * r + 1] + g2 * rgb[3 * r + 2] - gw;
        B = 1.001f * (fabs(g0) + fabs(g1) + fabs(g2) + fabs(gw)); /* >= |e_s| (c in [0, 1]) */
    }
    for (uint t0 = 0; t0 < S; t0 += RENDER_TS) {
        uint s = t0 + i, n = r * S + s;
        float k0 = 0.0f, k1 = 0.0f, k2 = 0.0f, dsdx = 0.0f; /* kept for the write below */
        if (live && s < S) {
            float sig = sample_sigma(sg, so, lds, n, noise_std, seed, stream);
            float dist = sample_dist(z, n, s, S, dn);
            float ex = exp(-(fmax(sig, 0.0f) * dist));
            float alpha = 1.0f - ex;
            uint cb = co + n * ldc;
            k0 = sigmoid_f(cl[cb]);
            k1 = sigmoid_f(cl[cb + 1]);
            k2 = sigmoid_f(cl[cb + 2]);
            dsdx = sig > 0.0f ? ex * dist : 0.0f; /* d alpha / d sigma_raw (relu'(0) = 0) */
            l_alpha[y][i] = alpha;
            l_tau[y][i] = 1.0f - alpha + 1e-10f;
            l_e[y][i] = g0 * k0 + g1 * k1 + g2 * k2 - gw;
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        if (live && i == 0) {
            uint m = min((uint)RENDER_TS, S - t0);
            for (uint k = 0; k < m; k++) {
                float e = l_e[y][k], trans = l_tau[y][k];
                float wt = l_alpha[y][k] * T, Tn = T * trans;
                P += e * wt;
                /* |suffix| <= max|e| * T_{s+1}: the clamp removes the cancellation noise of
                 * E - P once the ray is opaque (it can only move it towards the exact value) */
                float suffix = t0 + k + 1 < S ? clamp_abs(E - P, B * Tn) : 0.0f;
                l_w[y][k] = wt;
                l_da[y][k] = e * T - suffix / trans;
                T = Tn;
            }
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        if (live && s < S) {
            float wt = l_w[y][i];
            dsg[dso + n * ldds] = l_da[y][i] * dsdx;
            uint db = dco + n * lddc;
            dcl[db] = wt * g0 * k0 * (1.0f - k0);
            dcl[db + 1] = wt * g1 * k1 * (1.0f - k1);
            dcl[db + 2] = wt * g2 * k2 * (1.0f - k2);
        }
    }
}
