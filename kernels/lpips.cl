/* lpips.cl - the layers of LPIPS v0.1 (../shared/docs/nerf-reference.md §4, src/eval/lpips.h):
 * the input scaling layer, zero padding, 2-D convolution with stride fused with its bias
 * and ReLU, max-pooling (no padding, floor), and the per-pixel tap distance (channel
 * unit-normalisation, squared difference, the 1x1 "lin" weights). Activations are planar
 * (N, C, H, W) with N = 2: the image pair goes through the trunk as one batch. The spatial
 * mean uses sum_partial of kernels/metrics.cl. */

#ifndef CONV_K
#define CONV_K 3   /* kernel side (alex: 11, 5, 3; vgg: 3) */
#endif
#ifndef CONV_S
#define CONV_S 1   /* stride (alex's first conv: 4) */
#endif
#ifndef CONV_PX
#define CONV_PX 8  /* adjacent output pixels per work-item: 1, 2, 4 or 8 */
#endif
#define CONV_OCT 8 /* output channels per work-item (float8 accumulators) */

/* out (N, 3, H, W) = ((2 x - 1) - shift[c]) / scale[c] of in (N, H, W, 3) in [0, 1].
 * Global (W, H, N). */
__kernel void lpips_prep(__global const float *in, __global float *out, const int W, const int H) {
    int x = get_global_id(0), y = get_global_id(1), n = get_global_id(2);
    if (x >= W || y >= H) return;
    const float shift[3] = {-0.030f, -0.088f, -0.188f}, scale[3] = {0.458f, 0.448f, 0.450f};
    size_t hw = (size_t)W * H, p = (size_t)y * W + x;
    for (int c = 0; c < 3; c++) {
        float v = 2.0f * in[(n * hw + p) * 3 + c] - 1.0f;
        out[(n * 3 + c) * hw + p] = (v - shift[c]) / scale[c];
    }
}

/* out (NC, PH, PW) = in (NC, IH, IW) placed at (P, P) in zeros: the padded input of a
 * convolution, wide enough that every pixel tile of conv2d_relu reads inside it.
 * Global (PW, PH, NC). */
__kernel void pad_input(__global const float *in, __global float *out, const int IH, const int IW,
                        const int PH, const int PW, const int P) {
    int x = get_global_id(0), y = get_global_id(1), z = get_global_id(2);
    if (x >= PW || y >= PH) return;
    int ix = x - P, iy = y - P;
    int inside = ix >= 0 && ix < IW && iy >= 0 && iy < IH;
    float v = in[((size_t)z * IH + clamp(iy, 0, IH - 1)) * IW + clamp(ix, 0, IW - 1)];
    out[((size_t)z * PH + y) * PW + x] = inside ? v : 0.0f;
}

/* The pixel tile, unrolled by hand (no private arrays: cheap for interpreters too). */
#if CONV_PX == 8
#define CONV_TILE(M) M(0) M(1) M(2) M(3) M(4) M(5) M(6) M(7)
#elif CONV_PX == 4
#define CONV_TILE(M) M(0) M(1) M(2) M(3)
#elif CONV_PX == 2
#define CONV_TILE(M) M(0) M(1)
#elif CONV_PX == 1
#define CONV_TILE(M) M(0)
#else
#error "CONV_PX must be 1, 2, 4 or 8"
#endif
#define CONV_DECL(j) float8 acc##j = b;
#define CONV_FMA(j) acc##j = fma((float8)(row[(j) * CONV_S + kx]), w, acc##j);
#define CONV_STORE(j) if (ox0 + (j) < OW) store_relu8(dst + (j), ohw, acc##j);

/* dst[k * stride] = max(v.sk, 0) for k < 8 */
inline void store_relu8(__global float *dst, size_t stride, float8 v) {
    v = fmax(v, (float8)(0.0f));
    dst[0] = v.s0; dst[stride] = v.s1; dst[2 * stride] = v.s2; dst[3 * stride] = v.s3;
    dst[4 * stride] = v.s4; dst[5 * stride] = v.s5; dst[6 * stride] = v.s6; dst[7 * stride] = v.s7;
}

/* out (N, OC, OH, OW) = relu(bias[oc] + sum_{ic, ky, kx} w[oc][ic][ky][kx] *
 *                       pin[n][ic][oy*S + ky][ox*S + kx])
 * with pin (N, IC, PH, PW) the zero-padded input (pad_input). wt is repacked as
 * (IC, K, K, OC); OC % 8 == 0. A work-item computes 8 output channels (a float8) for
 * CONV_PX adjacent pixels of one row. Global (ceil(OW / CONV_PX), OH, N * OC / 8). */
__kernel void conv2d_relu(__global const float *pin, __global const float *wt, __global const float *bias,
                          __global float *out, const int IC, const int PH, const int PW, const int OC,
                          const int OH, const int OW) {
    int tx = get_global_id(0), oy = get_global_id(1), z = get_global_id(2);
    int ox0 = tx * CONV_PX;
    if (ox0 >= OW || oy >= OH) return;
    int ngrp = OC / CONV_OCT, n = z / ngrp, oc0 = (z - n * ngrp) * CONV_OCT;
    float8 b = vload8(0, bias + oc0);
    CONV_TILE(CONV_DECL)
    size_t plane = (size_t)PH * PW;
    __global const float *src = pin + (size_t)n * IC * plane + (size_t)(oy * CONV_S) * PW + ox0 * CONV_S;
    __global const float *wp = wt + oc0;
    for (int ic = 0; ic < IC; ic++, src += plane) {
        for (int ky = 0; ky < CONV_K; ky++) {
            __global const float *row = src + ky * PW;
            for (int kx = 0; kx < CONV_K; kx++, wp += OC) {
                float8 w = vload8(0, wp);
                CONV_TILE(CONV_FMA)
            }
        }
    }
    size_t ohw = (size_t)OH * OW;
    __global float *dst = out + ((size_t)n * OC + oc0) * ohw + (size_t)oy * OW + ox0;
    CONV_TILE(CONV_STORE)
}

/* out (NC, OH, OW) = max over the K x K window at (oy*S, ox*S) of in (NC, IH, IW).
 * Global (OW, OH, NC). */
__kernel void maxpool(__global const float *in, __global float *out, const int IH, const int IW,
                      const int OH, const int OW, const int K, const int S) {
    int ox = get_global_id(0), oy = get_global_id(1), z = get_global_id(2);
    if (ox >= OW || oy >= OH) return;
    __global const float *src = in + (size_t)z * IH * IW + (size_t)(oy * S) * IW + ox * S;
    float m = src[0];
    for (int ky = 0; ky < K; ky++)
        for (int kx = 0; kx < K; kx++) m = fmax(m, src[ky * IW + kx]);
    out[((size_t)z * OH + oy) * OW + ox] = m;
}

/* The tap distance per pixel p < HW of the pair f (2, C, HW):
 * d[p] = sum_c lin[c] * (f0[c][p] / (|f0[:, p]| + 1e-10) - f1[c][p] / (|f1[:, p]| + 1e-10))^2.
 * Global (HW). */
__kernel void lpips_tap(__global const float *f, __global const float *lin, const int C, const int HW,
                        __global float *d) {
    int p = get_global_id(0);
    if (p >= HW) return;
    __global const float *f0 = f + p, *f1 = f + (size_t)C * HW + p;
    float s0 = 0.0f, s1 = 0.0f;
    for (int c = 0; c < C; c++) {
        float a = f0[(size_t)c * HW], b = f1[(size_t)c * HW];
        s0 = fma(a, a, s0);
        s1 = fma(b, b, s1);
    }
    float n0 = sqrt(s0) + 1e-10f, n1 = sqrt(s1) + 1e-10f;
    float s = 0.0f;
    for (int c = 0; c < C; c++) {
        float t = f0[(size_t)c * HW] / n0 - f1[(size_t)c * HW] / n1;
        s = fma(lin[c], t * t, s);
    }
    d[p] = s;
}
