/* encode.cl - nerf-pytorch positional encoding of sample points (x = o + d*z)
 * and of view directions (broadcast to the S samples of each ray):
 * [x (if include_input), sin(2^0 x), cos(2^0 x), ..., sin(2^(L-1) x), cos(2^(L-1) x)],
 * each a 3-vector, written as row n = r*S + s of a matrix with leading dim ld
 * (straight into an MLP input). No backward: the inputs (rays, samples) carry
 * no gradient in the vanilla model.
 * Launch: 2-D, dim 0 = column j < W = 3*(include_input + 2L) (contiguous
 * stores), dim 1 = row n < N; the host picks local (W, rows). */
#pragma OPENCL FP_CONTRACT OFF

/* Column j of the encoding of x3 (x3[c], c = j % 3). */
inline float enc_col(uint j, float x, int inc) {
    uint g = j / 3;
    if (inc) {
        if (g == 0) return x;
        g -= 1;
    }
    float y = x * (float)(1u << (g >> 1)); /* exact: a power of two */
    return (g & 1) ? cos(y) : sin(y);
}

/* out[off + n*ld + j] for n < N = R*S, j < W: point x = o_r + d_r * z_n. */
__kernel void encode_points(__global const float *o, __global const float *d, __global const float *z,
                            __global float *out, const uint off, const uint ld, const uint N, const uint S,
                            const uint W, const int inc) {
    uint j = get_global_id(0), n = get_global_id(1);
    if (j >= W || n >= N) return;
    uint r = n / S, c = j % 3;
    float x = o[3 * r + c] + d[3 * r + c] * z[n];
    out[off + n * ld + j] = enc_col(j, x, inc);
}

/* out[off + n*ld + j] for n < N = R*S, j < W: direction vd_r of the ray of row n. */
__kernel void encode_dirs(__global const float *vd, __global float *out, const uint off, const uint ld,
                          const uint N, const uint S, const uint W, const int inc) {
    uint j = get_global_id(0), n = get_global_id(1);
    if (j >= W || n >= N) return;
    uint r = n / S, c = j % 3;
    out[off + n * ld + j] = enc_col(j, vd[3 * r + c], inc);
}
