/* sample.cl - samples along rays (nerf-pytorch render_rays / sample_pdf):
 * stratified samples with optional jitter and lindisp, and importance samples
 * drawn from the coarse weights merged with the coarse samples into one sorted
 * list per ray. Layout: z[r*S + s], w[r*S + s]; near[r], far[r].
 * The new samples carry no gradient: there is no backward here. */
#pragma OPENCL FP_CONTRACT OFF

/* Helpers are forced inline: PoCL's inliner otherwise leaves calls that stop it
 * vectorising across work-items (see render.cl). */
#define OPS_INLINE inline __attribute__((always_inline))

/* Per-ray private arrays of sample_pdf_merge: at least N_importance (the host
 * passes the next power of two >= N_importance, at least 64). */
#ifndef PDF_MAX_NI
#define PDF_MAX_NI 256
#endif

// ----------------------------------------------------------------------------
// helpers

/* torch.linspace(0, 1, n)[i] in float: the symmetric formula of PyTorch's
 * (CUDA and scalar CPU) kernel: start + step*i below n/2, end - step*(n-1-i) above. */
OPS_INLINE float lin01(uint i, uint n) {
    if (n < 2) return 0.0f;
    float step = 1.0f / (float)(n - 1);
    return (i < n / 2) ? step * (float)i : 1.0f - step * (float)(n - 1 - i);
}

/* The unjittered sample s of S on [zn, zf]: linear in depth or in disparity. */
OPS_INLINE float zlin(float zn, float zf, uint s, uint S, int lindisp) {
    float t = lin01(s, S);
    if (lindisp) return 1.0f / (1.0f / zn * (1.0f - t) + 1.0f / zf * t);
    return zn * (1.0f - t) + zf * t;
}

// ----------------------------------------------------------------------------
// stratified samples: one work-item per sample, range (S, R) (coalesced writes)

/* z[r*S + s]: the unjittered sample, or with perturb lower + (upper - lower) * U[0,1),
 * U = cn_rng_uniform(seed, stream, r*S + s), lower/upper the mids between neighbours
 * (the end samples at the ends). */
__kernel void sample_stratified(__global const float *restrict near, __global const float *restrict far,
                                __global float *restrict z, const uint S, const int lindisp, const int perturb,
                                const uint seed, const uint stream) {
    uint s = get_global_id(0), r = get_global_id(1);
    if (s >= S) return;
    uint n = r * S + s;
    float zn = near[r], zf = far[r];
    float zc = zlin(zn, zf, s, S, lindisp);
    if (perturb) {
        float lower = s > 0 ? 0.5f * (zc + zlin(zn, zf, s - 1, S, lindisp)) : zc;
        float upper = s + 1 < S ? 0.5f * (zlin(zn, zf, s + 1, S, lindisp) + zc) : zc;
        zc = lower + (upper - lower) * cn_rng_uniform(seed, stream, n);
    }
    z[n] = zc;
}

// ----------------------------------------------------------------------------
// importance samples + merge: one work-item per ray

/* Appends v at out[base + *pos], keeping out[base ..] sorted ascending: a plain
 * store when v >= the last value (the normal case: both inputs arrive sorted),
 * otherwise an insertion that shifts the larger values up (float rounding can
 * leave a sample an ulp out of order; this makes the result a true sort). */
inline void emit_sorted(__global float *out, uint base, uint *pos, float *last, float v) {
    uint p = *pos;
    if (p == 0 || v >= *last) {
        out[base + p] = v;
        *last = v;
    } else {
        while (p > 0 && out[base + p - 1] > v) {
            out[base + p] = out[base + p - 1];
            p--;
        }
        out[base + p] = v;
    }
    *pos += 1;
}

/* The NI values of u for ray r, ascending, into us[]: random U[0,1) values
 * cn_rng_uniform(seed, stream, r*NI + j), j < NI, sorted by a bucket pass
 * (bucket floor(u*NI), monotone in u) and an insertion pass inside buckets. */
inline void sorted_uniforms(uint r, uint NI, uint seed, uint stream, float *us) {
    ushort cnt[PDF_MAX_NI];
    for (uint b = 0; b < NI; b++) cnt[b] = 0;
    for (uint j = 0; j < NI; j++) {
        float u = cn_rng_uniform(seed, stream, r * NI + j);
        cnt[min((uint)(u * (float)NI), NI - 1)]++;
    }
    uint start = 0;
    for (uint b = 0; b < NI; b++) {
        uint c = cnt[b];
        cnt[b] = (ushort)start;
        start += c;
    }
    for (uint j = 0; j < NI; j++) {
        float u = cn_rng_uniform(seed, stream, r * NI + j);
        uint b = min((uint)(u * (float)NI), NI - 1);
        us[cnt[b]] = u;
        cnt[b]++;
    }
    for (uint j = 1; j < NI; j++) {
        float v = us[j];
        uint p = j;
        while (p > 0 && us[p - 1] > v) {
            us[p] = us[p - 1];
            p--;
        }
        us[p] = v;
    }
}

/* Per ray r < R: bins = mids of z (S-1 values), pdf = (w[1:-1] + 1e-5) / sum,
 * cdf = [0, cumsum(pdf)] (sequential float sums); u = linspace(0,1,NI) when det,
 * else sorted U[0,1); inds = searchsorted(cdf, u, right), below = max(inds-1, 0),
 * above = min(inds, S-2), denom = cdf[above] - cdf[below] (1 where < 1e-5),
 * s = bins[below] + (u - cdf[below]) / denom * (bins[above] - bins[below]).
 * Because u arrives ascending, inds only grows: the cdf is built while walking it.
 * Writes z_new[r*NI + j] (the samples ascending; when keep_new) and
 * z_all[r*(S+NI) ..] = sort(z_r ∪ samples). S >= 2. */
__kernel void sample_pdf_merge(__global const float *z, __global const float *w, __global float *z_new,
                               __global float *z_all, const uint R, const uint S, const uint NI, const int det,
                               const int keep_new, const uint seed, const uint stream) {
    uint r = get_global_id(0);
    if (r >= R) return;
    const uint zb = r * S, ob = r * (S + NI), len = S - 1;
    float sum = 0.0f;
    for (uint q = 1; q + 1 < S; q++) sum += w[zb + q] + 1e-5f;

    float us[PDF_MAX_NI];
    if (!det) sorted_uniforms(r, NI, seed, stream, us);

    uint k = 1;            /* inds: cdf[0] = 0 <= u always */
    float cprev = 0.0f;    /* cdf[k-1] */
    float ck = len > 1 ? (w[zb + 1] + 1e-5f) / sum : 0.0f; /* cdf[k] when k < len */
    uint i = 0, pos = 0;   /* next z to merge, next output slot */
    float last = 0.0f, zi = z[zb];
    for (uint j = 0; j < NI; j++) {
        float u = det ? lin01(j, NI) : us[j];
        while (k < len && ck <= u) {
            cprev = ck;
            k++;
            if (k < len) ck = ck + (w[zb + k] + 1e-5f) / sum;
        }
        uint below = k - 1, above = k < len ? k : len - 1;
        float cabove = k < len ? ck : cprev;
        float denom = cabove - cprev;
        if (denom < 1e-5f) denom = 1.0f;
        float t = (u - cprev) / denom;
        float bb = 0.5f * (z[zb + below + 1] + z[zb + below]);
        float ba = 0.5f * (z[zb + above + 1] + z[zb + above]);
        float smp = bb + t * (ba - bb);
        if (keep_new) z_new[r * NI + j] = smp;
        while (i < S && zi <= smp) {
            emit_sorted(z_all, ob, &pos, &last, zi);
            i++;
            if (i < S) zi = z[zb + i];
        }
        emit_sorted(z_all, ob, &pos, &last, smp);
    }
    while (i < S) {
        emit_sorted(z_all, ob, &pos, &last, zi);
        i++;
        if (i < S) zi = z[zb + i];
    }
}
