/* gather.cl - training targets: the colours of a batch of (camera, pixel) ids,
 * gathered from every training image resident on the device. */

/* ids: n x (camera, pixel); offsets[camera]: float offset of that camera's RGB image
 * in images (h*w*3, row-major); out: n x 3. */
__kernel void gather_rgb(__global const float *images, __global const ulong *offsets,
                         __global const uint *ids, const uint n, __global float *out) {
    uint i = get_global_id(0);
    if (i >= n) return;
    uint cam = ids[2 * i], pix = ids[2 * i + 1];
    ulong base = offsets[cam] + (ulong)pix * 3;
    out[3 * i + 0] = images[base + 0];
    out[3 * i + 1] = images[base + 1];
    out[3 * i + 2] = images[base + 2];
}

/* The same for opacities (h*w per camera); offsets[camera] = ULONG_MAX: the camera has no
 * alpha, its pixels read 1. */
__kernel void gather_alpha(__global const float *alphas, __global const ulong *offsets,
                           __global const uint *ids, const uint n, __global float *out) {
    uint i = get_global_id(0);
    if (i >= n) return;
    ulong base = offsets[ids[2 * i]];
    out[i] = base == (ulong)ULONG_MAX ? 1.0f : alphas[base + ids[2 * i + 1]];
}
