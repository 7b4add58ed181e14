/* blas1.cl - element-wise vector kernels: fill, axpy, copy (the copy kernel is the
 * bandwidth limit that bench compares the bandwidth-bound kernels with). */

/* x[i] = value, i < n */
__kernel void fill_f32(__global float *x, const float value, const uint n) {
    uint i = get_global_id(0);
    if (i < n) x[i] = value;
}

/* y[i] += a * x[i], i < n */
__kernel void axpy_f32(__global float *y, __global const float *x, const float a, const uint n) {
    uint i = get_global_id(0);
    if (i < n) y[i] = fma(a, x[i], y[i]);
}

/* dst[i] = src[i] as float4, i < n4 */
__kernel void copy_f32x4(__global float4 *dst, __global const float4 *src, const uint n4) {
    uint i = get_global_id(0);
    if (i < n4) dst[i] = src[i];
}
