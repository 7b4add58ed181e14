/* ndc.cl - rays to normalised device coordinates, in place, after rays_gen (rays.cl):
 * nerf-pytorch@63a5a63 run_nerf_helpers.py ndc_rays, for forward-facing (LLFF) scenes
 * (../shared/docs/nerf-reference.md §7 "LLFF"). Per ray of a camera whose packed record
 * (scene_pack_cameras) has [30] ndc != 0, with n = [31] ndc_near, W H = [18] [19] and the
 * focal fx fy = [0] [1] (nerf-pytorch's one focal: fx = fy):
 *   t = -(n + oz) / dz;  o = o + t d               (the origin onto the plane z = -n)
 *   o' = (-1/(W/(2 fx)) ox/oz, -1/(H/(2 fy)) oy/oz, 1 + 2n/oz)
 *   d' = (-1/(W/(2 fx)) (dx/dz - ox/oz), -1/(H/(2 fy)) (dy/dz - oy/oz), -2n/oz)
 *   near = 0, far = 1 (samples linear in t in [0, 1]).
 * vd (the unit world view direction of the original ray) is left as it is, as
 * nerf-pytorch takes viewdirs from rays_d before ndc_rays. Rays of cameras with
 * [30] = 0 are not touched. Contraction is off so that tests/ref/ndc_ref.c matches. */
#pragma OPENCL FP_CONTRACT OFF

#ifndef CAM_FLOATS
#define CAM_FLOATS 48 /* the host always passes -DCAM_FLOATS (src/scene/scene.h) */
#endif

// ids: n x uint2 (camera, pixel); o, d: n x 3 floats; near, far: n floats
__kernel void rays_ndc(__global const float *cams, __global const uint *ids, const uint n,
                       __global float *o, __global float *d, __global float *near, __global float *far) {
    uint i = get_global_id(0);
    if (i >= n) return;
    __global const float *cam = cams + (size_t)ids[2 * i] * CAM_FLOATS;
    if (cam[30] == 0.0f) return;
    float nn = cam[31];
    float ax = -1.0f / (cam[18] / (2.0f * cam[0]));
    float ay = -1.0f / (cam[19] / (2.0f * cam[1]));
    float o0 = o[3 * i], o1 = o[3 * i + 1], o2 = o[3 * i + 2];
    float d0 = d[3 * i], d1 = d[3 * i + 1], d2 = d[3 * i + 2];
    float t = -(nn + o2) / d2;
    o0 = o0 + t * d0;
    o1 = o1 + t * d1;
    o2 = o2 + t * d2;
    float qx = o0 / o2, qy = o1 / o2;
    o[3 * i] = ax * qx;
    o[3 * i + 1] = ay * qy;
    o[3 * i + 2] = 1.0f + 2.0f * nn / o2;
    d[3 * i] = ax * (d0 / d2 - qx);
    d[3 * i + 1] = ay * (d1 / d2 - qy);
    d[3 * i + 2] = -2.0f * nn / o2;
    near[i] = 0.0f;
    far[i] = 1.0f;
}
