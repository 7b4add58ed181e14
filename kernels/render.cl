/* render.cl - nerf-pytorch raw2outputs: volume rendering of per-sample density
 * and colour logits into per-ray colour, depth, opacity and disparity, and its
 * backward to the raw density and the logits. One work-item per ray r < R,
 * walking its S samples n = r*S + s in order (O(S) forward and backward).
 *   sigma_n = sigma_raw[n] + N(0,1) * noise_std   (noise: Box-Muller of the
 *             counter RNG at indices 2n, 2n+1; regenerated identically in bwd)
 *   dist_s  = (z[s+1] - z[s]) * |d_r|, the last 1e10 * |d_r|
 *   alpha_s = 1 - exp(-relu(sigma_s) * dist_s)
 *   T_s     = prod_{j<s} (1 - alpha_j + 1e-10),  w_s = alpha_s * T_s
 *   c_s     = sigmoid(logits_s)
 *   rgb = sum w c (+ 1 - acc with white_bkgd), depth = sum w z, acc = sum w,
 *   disp = 1 / max(1e-10, depth / acc)   (an empty ray, 0/0, gives 1e10; torch gives NaN) */
#pragma OPENCL FP_CONTRACT OFF

// ----------------------------------------------------------------------------
// helpers

/* N(0,1) for sample n: Box-Muller of U1 = rng(2n), U2 = rng(2n+1); 1 - U1 is in (0, 1]. */
inline float rnd_normal(uint seed, uint stream, uint n) {
    float u1 = cn_rng_uniform(seed, stream, 2u * n), u2 = cn_rng_uniform(seed, stream, 2u * n + 1u);
    return sqrt(-2.0f * log(1.0f - u1)) * cos(6.2831853f * u2);
}

inline float sigmoid_f(float x) { return 1.0f / (1.0f + exp(-x)); }

inline float ray_norm(__global const float *d, uint r) {
    float a = d[3 * r], b = d[3 * r + 1], c = d[3 * r + 2];
    return sqrt(a * a + b * b + c * c);
}

// ----------------------------------------------------------------------------
// forward

/* Per ray r < R: rgb[3r..3r+2], depth[r], acc[r], disp[r]; weights[n] per sample.
 * sigma of sample n at sg[so + n*lds], logits at cl[co + n*ldc + {0,1,2}]. */
__kernel void render_fwd(__global const float *sg, const uint so, const uint lds, __global const float *cl,
                         const uint co, const uint ldc, __global const float *z, __global const float *d,
                         const float noise_std, const uint seed, const uint stream, const int white,
                         __global float *rgb, __global float *depth, __global float *acc, __global float *disp,
                         __global float *weights, const uint R, const uint S) {
    uint r = get_global_id(0);
    if (r >= R) return;
    const float dn = ray_norm(d, r);
    const uint n0 = r * S;
    float T = 1.0f, c0 = 0.0f, c1 = 0.0f, c2 = 0.0f, dep = 0.0f, ac = 0.0f;
    float zc = z[n0];
    for (uint s = 0; s < S; s++) {
        uint n = n0 + s;
        float zn = s + 1 < S ? z[n + 1] : 0.0f;
        float dist = (s + 1 < S ? zn - zc : 1e10f) * dn;
        float sig = sg[so + n * lds];
        if (noise_std > 0.0f) sig += rnd_normal(seed, stream, n) * noise_std;
        float alpha = 1.0f - exp(-(fmax(sig, 0.0f) * dist));
        float wt = alpha * T;
        T = T * (1.0f - alpha + 1e-10f);
        uint cb = co + n * ldc;
        c0 += wt * sigmoid_f(cl[cb]);
        c1 += wt * sigmoid_f(cl[cb + 1]);
        c2 += wt * sigmoid_f(cl[cb + 2]);
        dep += wt * zc;
        ac += wt;
        weights[n] = wt;
        zc = zn;
    }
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

// ----------------------------------------------------------------------------
// backward

/* Given g = drgb[3r..] = dL/d rgb_map and rgb_map from the forward:
 *   e_s = g . c_s - white * (g0 + g1 + g2)                (dL/dw_s)
 *   dL/dlogit_s = w_s * g * c_s * (1 - c_s)
 *   dL/dalpha_s = e_s T_s - (sum_{i>s} e_i w_i) / (1 - alpha_s + 1e-10)
 *   dL/dsigma_raw_s = [sigma_s > 0] * dL/dalpha_s * exp(-relu(sigma_s) dist_s) * dist_s
 * with the suffix sum_{i>s} e_i w_i = E - sum_{i<=s} e_i w_i streamed from
 * E = sum_i e_i w_i = g . rgb_map - white * (g0 + g1 + g2) (the last sample's suffix is 0).
 * Writes dsigma at dsg[dso + n*ldds], dlogits at dcl[dco + n*lddc + {0,1,2}]. */
__kernel void render_bwd(__global const float *sg, const uint so, const uint lds, __global const float *cl,
                         const uint co, const uint ldc, __global const float *z, __global const float *d,
                         const float noise_std, const uint seed, const uint stream, const int white,
                         __global const float *rgb, __global const float *drgb, __global float *dsg,
                         const uint dso, const uint ldds, __global float *dcl, const uint dco, const uint lddc,
                         const uint R, const uint S) {
    uint r = get_global_id(0);
    if (r >= R) return;
    const float dn = ray_norm(d, r);
    const uint n0 = r * S;
    const float g0 = drgb[3 * r], g1 = drgb[3 * r + 1], g2 = drgb[3 * r + 2];
    const float gw = white ? g0 + g1 + g2 : 0.0f;
    const float E = g0 * rgb[3 * r] + g1 * rgb[3 * r + 1] + g2 * rgb[3 * r + 2] - gw;
    float T = 1.0f, P = 0.0f;
    float zc = z[n0];
    for (uint s = 0; s < S; s++) {
        uint n = n0 + s;
        float zn = s + 1 < S ? z[n + 1] : 0.0f;
        float dist = (s + 1 < S ? zn - zc : 1e10f) * dn;
        float sig = sg[so + n * lds];
        if (noise_std > 0.0f) sig += rnd_normal(seed, stream, n) * noise_std;
        float ex = exp(-(fmax(sig, 0.0f) * dist));
        float alpha = 1.0f - ex;
        float wt = alpha * T;
        uint cb = co + n * ldc;
        float k0 = sigmoid_f(cl[cb]), k1 = sigmoid_f(cl[cb + 1]), k2 = sigmoid_f(cl[cb + 2]);
        float e = g0 * k0 + g1 * k1 + g2 * k2 - gw;
        P += e * wt;
        float suffix = s + 1 < S ? E - P : 0.0f;
        float trans = 1.0f - alpha + 1e-10f;
        float dalpha = e * T - suffix / trans;
        dsg[dso + n * ldds] = sig > 0.0f ? dalpha * ex * dist : 0.0f;
        uint db = dco + n * lddc;
        dcl[db] = wt * g0 * k0 * (1.0f - k0);
        dcl[db + 1] = wt * g1 * k1 * (1.0f - k1);
        dcl[db + 2] = wt * g2 * k2 * (1.0f - k2);
        T = T * trans;
        zc = zn;
    }
}
