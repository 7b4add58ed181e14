/* rays.cl - camera rays for a batch of (camera, pixel) ids.
 * Cameras are packed by scene_pack_cameras (src/scene/scene.h), CAM_FLOATS floats each:
 *   [0..3] fx fy cx cy, [4..15] c2w 3x4 row-major, [16] near [17] far [18] w [19] h,
 *   [20] pixel_offset [21] normalize_dirs [22] ray_box, [24..29] box min xyz, max xyz.
 * Per ray (conventions: ../shared/docs/nerf-reference.md §1):
 *   d_cam = ((x + off - cx)/fx, -(y + off - cy)/fy, -1), off = 0.5 when pixel_offset;
 *   d = M3 d_cam (normalised when normalize_dirs), o = M[:,3], vd = d/|d|;
 *   near/far = the camera's, or (ray_box) the slab intersection with the box:
 *   near = max(1e-10, entry), far = exit; a miss gives near 1e-10, far 2e-10.
 * Contraction is off so the plain-C reference (tests/ref/rays_ref.c) matches closely. */
#pragma OPENCL FP_CONTRACT OFF

#ifndef CAM_FLOATS
#define CAM_FLOATS 32
#endif

// ---------------------------------------------------------------------------
// ids: n x uint2 (camera, pixel = row*w + col)
// o, d, vd: n x 3 floats; near, far: n floats
__kernel void rays_gen(__global const float *cams, __global const uint *ids, const uint n,
                       __global float *o, __global float *d, __global float *vd,
                       __global float *near, __global float *far) {
    uint i = get_global_id(0);
    if (i >= n) return;
    __global const float *cam = cams + (size_t)ids[2 * i] * CAM_FLOATS;
    uint pix = ids[2 * i + 1];
    uint w = (uint)cam[18];
    uint row = pix / w;
    float x = (float)(pix - row * w), y = (float)row; /* no %: Oclgrind lacks the div/rem 'freeze' */
    float off = cam[20] != 0.0f ? 0.5f : 0.0f;
    float dc0 = (x + off - cam[2]) / cam[0];
    float dc1 = -((y + off - cam[3]) / cam[1]);
    float dc2 = -1.0f;
    __global const float *m = cam + 4;
    float d0 = m[0] * dc0 + m[1] * dc1 + m[2] * dc2;
    float d1 = m[4] * dc0 + m[5] * dc1 + m[6] * dc2;
    float d2 = m[8] * dc0 + m[9] * dc1 + m[10] * dc2;
    float len = sqrt(d0 * d0 + d1 * d1 + d2 * d2);
    float v0 = d0 / len, v1 = d1 / len, v2 = d2 / len;
    if (cam[21] != 0.0f) { d0 = v0; d1 = v1; d2 = v2; }
    float o0 = m[3], o1 = m[7], o2 = m[11];
    float tn = cam[16], tf = cam[17];
    if (cam[22] != 0.0f) {
        /* slab test; 1/0 = inf, and fmin/fmax skip the NaN of 0*inf */
        float t0x = (cam[24] - o0) / d0, t1x = (cam[27] - o0) / d0;
        float t0y = (cam[25] - o1) / d1, t1y = (cam[28] - o1) / d1;
        float t0z = (cam[26] - o2) / d2, t1z = (cam[29] - o2) / d2;
        float t_in = fmax(fmax(fmin(t0x, t1x), fmin(t0y, t1y)), fmin(t0z, t1z));
        float t_out = fmin(fmin(fmax(t0x, t1x), fmax(t0y, t1y)), fmax(t0z, t1z));
        if (t_out > t_in && t_out > 0.0f) {
            tn = fmax(1e-10f, t_in);
            tf = t_out;
        } else {
            tn = 1e-10f;
            tf = 2e-10f;
        }
    }
    o[3 * i] = o0; o[3 * i + 1] = o1; o[3 * i + 2] = o2;
    d[3 * i] = d0; d[3 * i + 1] = d1; d[3 * i + 2] = d2;
    vd[3 * i] = v0; vd[3 * i + 1] = v1; vd[3 * i + 2] = v2;
    near[i] = tn;
    far[i] = tf;
}
