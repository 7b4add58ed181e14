/* encode.cl - nerf-pytorch positional encoding of sample points (x = o + d*z)
 * and of view directions (broadcast to the S samples of each ray):
 * [x (if include_input), sin(2^0 x), cos(2^0 x), ..., sin(2^(L-1) x), cos(2^(L-1) x)],
 * each a 3-vector, written as row n = r*S + s of a matrix with leading dim ld
 * (straight into an MLP input). No backward: the inputs (rays, samples) carry
 * no gradient in the vanilla model.
 * Launch: 3-D, dim 0 = column j < W = 3*(include_input + 2L) (contiguous stores),
 * dim 1 = sample s < S, dim 2 = ray r (no integer division); local (W, rows, 1). */
#pragma OPENCL FP_CONTRACT OFF

/* Helpers are forced inline: PoCL's inliner otherwise leaves calls that stop it
 * vectorising across work-items (see render.cl). */
#define OPS_INLINE inline __attribute__((always_inline))

/* sin(y) (want_cos = 0) or cos(y) (1) without branches, so that it vectorises:
 * PoCL's built-in sin/cos run ~10x slower than this. Cody-Waite reduction by
 * multiples j of pi/4 (pi/4 = C1 + C2 + C3 + C4, C1 8 bits, C2 and C3 10 bits:
 * exact products for j < 2^14), then Cephes' minimax polynomials on [-pi/4, pi/4].
 * Absolute error (against double sin, scanned): <= 1e-7 for |y| <= 12868, <= 5e-7 for
 * |y| <= 51471 (|x| <= 100 at L = 10); larger arguments lose accuracy (0.03 by 1e6),
 * far outside any scene's coordinates. NaN gives NaN. */
OPS_INLINE float enc_sin(float y, uint want_cos) {
    float ay = fabs(y);
    uint j = convert_uint_sat(ay * 1.27323954f);
    j += j & 1u;
    float fj = (float)j;
    float r = (((ay - fj * 0.78515625f) - fj * 2.4199485778808594e-4f) + fj * 8.149072527885437e-8f) -
              fj * 3.038550314138355e-11f;
    uint q = (j >> 1) + want_cos; /* ay = r + (j/2) pi/2: quadrant; cos(y) = sin(|y| + pi/2) */
    float z = r * r;
    float sp = ((-1.9515295891e-4f * z + 8.3321608736e-3f) * z - 1.6666654611e-1f) * z * r + r;
    float cp = ((2.443315711809948e-5f * z - 1.388731625493765e-3f) * z + 4.166664568298827e-2f) * z * z -
               0.5f * z + 1.0f;
    float v = (q & 1u) ? cp : sp;
    v = (q & 2u) ? -v : v;
    return (!want_cos && y < 0.0f) ? -v : v;
}

/* Column j = 3g + c of the encoding of x3 (x = x3[c]). (g and c are computed once
 * by the caller: an x / 3 beside an x % 3 becomes an LLVM `freeze` that Oclgrind
 * cannot check.) */
OPS_INLINE float enc_col(uint g, float x, int inc) {
    uint k = inc ? g - 1u : g; /* k: index among the sin/cos groups */
    float y = x * (float)(1u << ((k >> 1) & 31u)); /* exact: a power of two */
    float v = enc_sin(y, k & 1u);
    return (inc && g == 0) ? x : v;
}

/* out[off + n*ld + j], n = r*S + s: point x = o_r + d_r * z_n. Range (W, S, R). */
__kernel void encode_points(__global const float *restrict o, __global const float *restrict d,
                            __global const float *restrict z, __global float *restrict out, const uint off,
                            const uint ld, const uint S, const uint W, const int inc) {
    uint j = get_global_id(0), s = get_global_id(1), r = get_global_id(2);
    if (j >= W || s >= S) return;
    uint n = r * S + s, g = j / 3, c = j - 3u * g;
    float x = o[3 * r + c] + d[3 * r + c] * z[n];
    out[off + n * ld + j] = enc_col(g, x, inc);
}

/* out[off + n*ld + j], n = r*S + s: direction vd_r. Range (W, S, R). */
__kernel void encode_dirs(__global const float *restrict vd, __global float *restrict out, const uint off,
                          const uint ld, const uint S, const uint W, const int inc) {
    uint j = get_global_id(0), s = get_global_id(1), r = get_global_id(2);
    if (j >= W || s >= S) return;
    uint g = j / 3, c = j - 3u * g;
    out[off + (r * S + s) * ld + j] = enc_col(g, vd[3 * r + c], inc);
}
