/* ngp_render.cl - volume rendering over compacted samples (each ray's samples are
 * one contiguous segment [offs[r], offs[r+1])), the loss and its gradient, and Adam.
 *
 * Per sample q: raw[q] = log-density (sigma = exp(raw), gradient through
 * exp(clamp(raw, -15, 15)) as trunc_exp), rgb rows 0..2 of a 3 x ld array
 * (sigmoid already applied), step length dt_q = max(dt, cone * s_q) (s_q the sample's
 * distance; cone = 0: the constant dt; kernels/occgrid.cl's exponential stepping):
 *   alpha = 1 - exp(-sigma dt_q), w = T alpha, T *= 1 - alpha,
 *   C = sum w c + T_end bg, depth = sum w s/|d|, acc = sum w, disp = 1/max(1e-10, depth/acc).
 * Backward (instant-ngp): dC/dsigma_q = dt_q (T_{q+1} c_q - (C - sum_{i<=q} w_i c_i)). */

// ---------------------------------------------------------------------------
// random backgrounds (random_bkgd, instant-ngp): ray r gets colour bg[3r + k] uniform in
// [0, 1) from (seed, stream, 3r + k), and its target, composited over the loader's colour
// bgc by opacity alpha[r], is composited over bg instead: out = target + (1 - alpha) (bg - bgc).
__kernel void random_bg(const uint R, const uint seed, const uint stream, __global const float *restrict alpha,
                        __global const float *restrict target, const float bgc0, const float bgc1, const float bgc2,
                        __global float *restrict bg, __global float *restrict out) {
    uint r = get_global_id(0);
    if (r >= R) return;
    float t = 1.0f - alpha[r];
    float u0 = cn_rng_uniform(seed, stream, 3 * r), u1 = cn_rng_uniform(seed, stream, 3 * r + 1);
    float u2 = cn_rng_uniform(seed, stream, 3 * r + 2);
    bg[3 * r] = u0; bg[3 * r + 1] = u1; bg[3 * r + 2] = u2;
    out[3 * r] = target[3 * r] + t * (u0 - bgc0);
    out[3 * r + 1] = target[3 * r + 1] + t * (u1 - bgc1);
    out[3 * r + 2] = target[3 * r + 2] + t * (u2 - bgc2);
}

// training: per ray the squared error over 3 channels (ray_err), and given
// dL/dC = scale * (C - target) (scale = 2/(3R) for the MSE over R rays) the
// gradients dlogit (3 x ld, dL/d rgb logit) and dsig (dL/d raw). Ray r's background
// colour is bg[bg_stride * r + k] (bg_stride 0: one colour for all, 3: one per ray).
__kernel void composite_train(const uint R, __global const uint *restrict offs, const uint ld,
                              __global const float *restrict raw, __global const float *restrict rgb,
                              __global const float *restrict samp_s, const float dt, const float cone,
                              __global const float *restrict target, __global const float *restrict bg,
                              const uint bg_stride, const float scale, __global float *restrict dlogit, __global float *restrict dsig,
                              __global float *restrict ray_err) {
    /* scalar code: Oclgrind's uninitialised-value plugin crashes on float3 here */
    uint r = get_global_id(0);
    if (r >= R) return;
    uint q0 = offs[r], q1 = offs[r + 1];
    float T = 1.0f, C0 = 0.0f, C1 = 0.0f, C2 = 0.0f;
    for (uint q = q0; q < q1; q++) {
        float sigma = exp(fmin(raw[q], 80.0f));
        float dq = fmax(dt, cone * samp_s[q]);
        float a = 1.0f - exp(-sigma * dq), w = T * a;
        C0 += w * rgb[q];
        C1 += w * rgb[ld + q];
        C2 += w * rgb[2 * ld + q];
        T *= 1.0f - a;
    }
    C0 += T * bg[bg_stride * r]; C1 += T * bg[bg_stride * r + 1]; C2 += T * bg[bg_stride * r + 2];
    float e0 = C0 - target[3 * r], e1 = C1 - target[3 * r + 1], e2 = C2 - target[3 * r + 2];
    ray_err[r] = e0 * e0 + e1 * e1 + e2 * e2;
    float g0 = scale * e0, g1 = scale * e1, g2 = scale * e2;
    float P0 = 0.0f, P1 = 0.0f, P2 = 0.0f;
    T = 1.0f;
    for (uint q = q0; q < q1; q++) {
        float rq = raw[q];
        float sigma = exp(fmin(rq, 80.0f));
        float dq = fmax(dt, cone * samp_s[q]);
        float a = 1.0f - exp(-sigma * dq), w = T * a, Tn = T * (1.0f - a);
        float c0 = rgb[q], c1 = rgb[ld + q], c2 = rgb[2 * ld + q];
        P0 += w * c0; P1 += w * c1; P2 += w * c2;
        dlogit[q] = w * g0 * c0 * (1.0f - c0);
        dlogit[ld + q] = w * g1 * c1 * (1.0f - c1);
        dlogit[2 * ld + q] = w * g2 * c2 * (1.0f - c2);
        float ds = g0 * (Tn * c0 - (C0 - P0)) + g1 * (Tn * c1 - (C1 - P1)) + g2 * (Tn * c2 - (C2 - P2));
        dsig[q] = dq * ds * exp(clamp(rq, -15.0f, 15.0f));
        T = Tn;
    }
}

/* Rendering with the weights of pass A (march_absorb's min_w): rays ray_base + r, whose
 * coloured samples are [offs[r], offs[r+1]) with weights w[q] and colours rgb; acc_a,
 * acc_d and T (per ray) are those of all its samples (the uncoloured ones' weight too):
 * the colour is sum w c scaled to the whole weight acc_a (the weight of samples below
 * min_w goes to the mean colour of the others), plus T bg; depth acc_d / |d|.
 * use_idx: sample q's weight and colour are at row idx[q] (render_store's samples in
 * the pass-A store's order, kernels/occgrid.cl live_index), the same sums in the same
 * order. */
__kernel void composite_weighted(const uint R, const uint ray_base, __global const uint *restrict offs,
                                 const uint ld, __global const float *restrict w, __global const float *restrict rgb,
                                 __global const float *restrict T, __global const float *restrict acc_a,
                                 __global const float *restrict acc_d, __global const float *restrict d,
                                 const float4 bg, __global float *restrict out_rgb, __global float *restrict out_depth,
                                 __global float *restrict out_acc, __global float *restrict out_disp,
                                 __global const uint *restrict idx, const uint use_idx) {
    uint r = get_global_id(0);
    if (r >= R) return;
    uint ray = ray_base + r;
    float dl = sqrt(d[3 * ray] * d[3 * ray] + d[3 * ray + 1] * d[3 * ray + 1] + d[3 * ray + 2] * d[3 * ray + 2]);
    float W = 0.0f, C0 = 0.0f, C1 = 0.0f, C2 = 0.0f;
    for (uint p = offs[r]; p < offs[r + 1]; p++) {
        uint q = use_idx ? idx[p] : p;
        float wq = w[q];
        C0 += wq * rgb[q];
        C1 += wq * rgb[ld + q];
        C2 += wq * rgb[2 * ld + q];
        W += wq;
    }
    float A = acc_a[ray], t = T[ray], f = W > 0.0f ? A / W : 0.0f;
    float D = acc_d[ray] / dl;
    out_rgb[3 * ray] = C0 * f + t * bg.x;
    out_rgb[3 * ray + 1] = C1 * f + t * bg.y;
    out_rgb[3 * ray + 2] = C2 * f + t * bg.z;
    out_depth[ray] = D;
    out_acc[ray] = A;
    out_disp[ray] = 1.0f / fmax(1e-10f, D / fmax(A, 1e-10f));
}

// rendering: rays ray_base + r get rgb (3 floats), depth, acc, disp
__kernel void composite_render(const uint R, const uint ray_base, __global const uint *restrict offs,
                               const uint ld, __global const float *restrict raw,
                               __global const float *restrict rgb, __global const float *restrict samp_s,
                               const float dt, const float cone, __global const float *restrict d, const float4 bg,
                               __global float *restrict out_rgb, __global float *restrict out_depth,
                               __global float *restrict out_acc, __global float *restrict out_disp) {
    uint r = get_global_id(0);
    if (r >= R) return;
    uint ray = ray_base + r;
    float dl = sqrt(d[3 * ray] * d[3 * ray] + d[3 * ray + 1] * d[3 * ray + 1] + d[3 * ray + 2] * d[3 * ray + 2]);
    float T = 1.0f, D = 0.0f, A = 0.0f, C0 = 0.0f, C1 = 0.0f, C2 = 0.0f;
    for (uint q = offs[r]; q < offs[r + 1]; q++) {
        float sigma = exp(fmin(raw[q], 80.0f));
        float dq = fmax(dt, cone * samp_s[q]);
        float a = 1.0f - exp(-sigma * dq), w = T * a;
        C0 += w * rgb[q];
        C1 += w * rgb[ld + q];
        C2 += w * rgb[2 * ld + q];
        D += w * (samp_s[q] / dl);
        A += w;
        T *= 1.0f - a;
    }
    out_rgb[3 * ray] = C0 + T * bg.x;
    out_rgb[3 * ray + 1] = C1 + T * bg.y;
    out_rgb[3 * ray + 2] = C2 + T * bg.z;
    out_depth[ray] = D;
    out_acc[ray] = A;
    out_disp[ray] = 1.0f / fmax(1e-10f, D / fmax(A, 1e-10f));
}

// ---------------------------------------------------------------------------
// Adam (bias-corrected, PyTorch's form) over n parameters; zeroes g.
// c1 = 1/(1 - b1^t), c2 = 1/(1 - b2^t). Parameters i < nsparse (the hash table) are
// left alone, moments included, when their gradient is exactly 0 (tiny-cuda-nn's Adam
// does the same for encoding parameters: a step only touches the entries it used).
__kernel void ngp_adam(const uint n, const uint nsparse, __global float *restrict p, __global float *restrict g,
                       __global float *restrict m, __global float *restrict v, const float lr, const float b1,
                       const float b2, const float eps, const float c1, const float c2, const uint base) {
    uint i = base + get_global_id(0);
    if (i >= n) return;
    float gi = g[i];
    if (i < nsparse && gi == 0.0f) return;
    float mi = b1 * m[i] + (1.0f - b1) * gi;
    float vi = b2 * v[i] + (1.0f - b2) * gi * gi;
    m[i] = mi;
    v[i] = vi;
    p[i] -= lr * (mi * c1) / (sqrt(vi * c2) + eps);
    g[i] = 0.0f;
}

/* The same on the hash table's part, one work-item per line of 16 floats: with use_map,
 * only the lines whose byte in gmap is set (the hash-grid backward marks the lines it
 * adds to; here they are cleared), the rest are all-zero gradients that ngp_adam would
 * skip anyway; within a line the entries whose gradient is zero keep their values
 * (select), the others get ngp_adam's update, the same ops: the same bits. A trained
 * step touches about 40 % of the lines (lego, 4096 rays), so most of the table's
 * gradient, moments and values are not read at all. */
__kernel void ngp_adam_lines(const uint nlines, __global uchar *restrict gmap, const uint use_map,
                             __global float *restrict p, __global float *restrict g, __global float *restrict m,
                             __global float *restrict v, const float lr, const float b1, const float b2,
                             const float eps, const float c1, const float c2) {
    uint li = get_global_id(0);
    if (li >= nlines) return;
    if (use_map) {
        if (!gmap[li]) return;
        gmap[li] = 0;
    }
    float16 gi = vload16(li, g);
    int16 nz = gi != 0.0f;
    if (!any(nz)) return;
    float16 m0 = vload16(li, m), v0 = vload16(li, v), p0 = vload16(li, p);
    float16 mi = b1 * m0 + (1.0f - b1) * gi;
    float16 vi = b2 * v0 + (1.0f - b2) * gi * gi;
    float16 pn = p0 - lr * (mi * c1) / (sqrt(vi * c2) + eps);
    vstore16(select(m0, mi, nz), li, m);
    vstore16(select(v0, vi, nz), li, v);
    vstore16(select(p0, pn, nz), li, p);
    vstore16((float16)0.0f, li, g);
}

// ---------------------------------------------------------------------------
// rendering in rounds (one pass: the full network on each round's samples)
/* Ray r = alive[i] adds its round samples [offs[i], offs[i+1]) while its transmittance
 * T[r] >= thresh and live[r] < cap: colour (acc_rgb, 3 per ray), depth, opacity. It
 * stops at the first refused sample, or when it ran out of steps (kpos[r] == K_END);
 * flag[i] = 1 for rays still marching. */
__kernel void composite_round(const uint n, __global const uint *restrict alive, __global const uint *restrict offs,
                              const uint ld, __global const float *restrict raw, __global const float *restrict rgb,
                              __global const float *restrict samp_s, const float dt, const float cone,
                              __global const float *restrict d, const float thresh, const uint cap, __global const uint *restrict kpos,
                              __global float *restrict T, __global uint *restrict live,
                              __global float *restrict acc_rgb, __global float *restrict acc_d,
                              __global float *restrict acc_a, __global uint *restrict flag) {
    uint i = get_global_id(0);
    if (i >= n) return;
    uint r = alive[i];
    float dl = sqrt(d[3 * r] * d[3 * r] + d[3 * r + 1] * d[3 * r + 1] + d[3 * r + 2] * d[3 * r + 2]);
    float t = T[r], D = acc_d[r], A = acc_a[r];
    float C0 = acc_rgb[3 * r], C1 = acc_rgb[3 * r + 1], C2 = acc_rgb[3 * r + 2];
    uint nl = live[r], done = 0;
    for (uint q = offs[i]; q < offs[i + 1]; q++) {
        if (t < thresh || nl >= cap) { done = 1; break; }
        float sigma = exp(fmin(raw[q], 80.0f));
        float dq = fmax(dt, cone * samp_s[q]);
        float a = 1.0f - exp(-sigma * dq);
        float w = t * a;
        C0 += w * rgb[q];
        C1 += w * rgb[ld + q];
        C2 += w * rgb[2 * ld + q];
        D += w * (samp_s[q] / dl);
        A += w;
        t *= 1.0f - a;
        nl++;
    }
    if (kpos[r] == 0xffffffffu || t < thresh || nl >= cap) done = 1;
    T[r] = t; acc_d[r] = D; acc_a[r] = A; live[r] = nl;
    acc_rgb[3 * r] = C0; acc_rgb[3 * r + 1] = C1; acc_rgb[3 * r + 2] = C2;
    flag[i] = done ? 0u : 1u;
}

/* Rays ray_base + r, r < R: the outputs from the accumulators, background added. */
__kernel void render_finish(const uint R, const uint ray_base, __global const float *restrict T,
                            __global const float *restrict acc_rgb, __global const float *restrict acc_d,
                            __global const float *restrict acc_a, const float4 bg, __global float *restrict out_rgb,
                            __global float *restrict out_depth, __global float *restrict out_acc,
                            __global float *restrict out_disp) {
    uint r = get_global_id(0);
    if (r >= R) return;
    uint ray = ray_base + r;
    float t = T[ray], D = acc_d[ray], A = acc_a[ray];
    out_rgb[3 * ray] = acc_rgb[3 * ray] + t * bg.x;
    out_rgb[3 * ray + 1] = acc_rgb[3 * ray + 1] + t * bg.y;
    out_rgb[3 * ray + 2] = acc_rgb[3 * ray + 2] + t * bg.z;
    out_depth[ray] = D;
    out_acc[ray] = A;
    out_disp[ray] = 1.0f / fmax(1e-10f, D / fmax(A, 1e-10f));
}
