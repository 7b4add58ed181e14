/* sh.cl - spherical-harmonics encoding of view directions, degree 4 (16 real
 * coefficients, bands 0..3), with tiny-cuda-nn's constants and signs
 * (encodings/spherical_harmonics.h; instant-ngp feeds it the unit direction).
 * Directions carry no gradient, so there is no backward.
 *
 * sh_fwd: sample n of ray ray_id[n] (ray_base + n when ray_id is not used) reads
 * vd[3*ray] and writes rows row0..row0+15 of out (feature-major, leading dim ld). */

inline void sh_eval(float x, float y, float z, float *o) {
    float xy = x * y, xz = x * z, yz = y * z, x2 = x * x, y2 = y * y, z2 = z * z;
    o[0] = 0.28209479177387814f;
    o[1] = -0.48860251190291987f * y;
    o[2] = 0.48860251190291987f * z;
    o[3] = -0.48860251190291987f * x;
    o[4] = 1.0925484305920792f * xy;
    o[5] = -1.0925484305920792f * yz;
    o[6] = 0.94617469575755997f * z2 - 0.31539156525251999f;
    o[7] = -1.0925484305920792f * xz;
    o[8] = 0.54627421529603959f * x2 - 0.54627421529603959f * y2;
    o[9] = 0.59004358992664352f * y * (-3.0f * x2 + y2);
    o[10] = 2.8906114426405538f * xy * z;
    o[11] = 0.45704579946446572f * y * (1.0f - 5.0f * z2);
    o[12] = 0.3731763325901154f * z * (5.0f * z2 - 3.0f);
    o[13] = 0.45704579946446572f * x * (1.0f - 5.0f * z2);
    o[14] = 1.4453057213202769f * z * (x2 - y2);
    o[15] = 0.59004358992664352f * x * (-x2 + 3.0f * y2);
}

__kernel void sh_fwd(const uint N, const uint ld, __global const uint *restrict ray_id, const uint use_ids,
                     const uint ray_base, __global const float *restrict vd, __global float *restrict out,
                     const uint row0) {
    uint n = get_global_id(0);
    if (n >= N) return;
    uint r = use_ids ? ray_id[n] : ray_base + n;
    float o[16];
    sh_eval(vd[3 * r], vd[3 * r + 1], vd[3 * r + 2], o);
    for (int k = 0; k < 16; k++) out[(row0 + k) * ld + n] = o[k];
}
