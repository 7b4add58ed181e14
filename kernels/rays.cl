/* rays.cl - camera rays for a batch of (camera, pixel) ids.
 * Cameras are packed by scene_pack_cameras (src/scene/scene.h), CAM_FLOATS floats each:
 *   [0..3] fx fy cx cy, [4..15] c2w 3x4 row-major, [16] near [17] far [18] w [19] h,
 *   [20] pixel_offset [21] normalize_dirs [22] ray_box, [24..29] box min xyz, max xyz,
 *   [32] lens model (0 none, 1 OPENCV, 2 OPENCV_FISHEYE), [33..40] its coefficients
 *   (OPENCV k1 k2 k3 k4 p1 p2; FISHEYE k1 k2 k3 k4).
 * Per ray (conventions: ../shared/docs/nerf-reference.md §1, §7 for the lens):
 *   d_cam = ((x + off - cx)/fx, -(y + off - cy)/fy, -1), off = 0.5 when pixel_offset;
 *   with a lens, (xd, yd) = ((x + off - cx)/fx, (y + off - cy)/fy) are undistorted
 *   first (undistort_opencv / undistort_fisheye below; src/scene/distort.c is the same
 *   in double, and checks at load time that it converges over the whole image);
 *   d = M3 d_cam (normalised when normalize_dirs), o = M[:,3], vd = d/|d|;
 *   near/far = the camera's, or (ray_box) the slab intersection with the box:
 *   near = max(1e-10, entry), far = exit; a miss gives near 1e-10, far 2e-10.
 * Contraction is off so the plain-C reference (tests/ref/rays_ref.c) matches closely. */
#pragma OPENCL FP_CONTRACT OFF

#ifndef CAM_FLOATS
#define CAM_FLOATS 48
#endif

/* Newton's method on the OPENCV forward model (nerfstudio radial_and_tangential_undistort:
 *   xd = x (1 + k1 r2 + k2 r2^2 + k3 r2^3 + k4 r2^4) + 2 p1 x y + p2 (r2 + 2 x^2), yd likewise),
 * from (xd, yd), analytic Jacobian; stops at step^2 < 1e-10, at most 20 steps; a step
 * is 0 where |det J| <= 1e-6. A non-finite result (never for a camera that passed the
 * load-time check) falls back to (xd, yd). */
inline void undistort_opencv(__global const float *k, float xd, float yd, float *xo, float *yo) {
    float k1 = k[0], k2 = k[1], k3 = k[2], k4 = k[3], p1 = k[4], p2 = k[5];
    float x = xd, y = yd;
    for (int it = 0; it < 20; it++) {
        float r = x * x + y * y;
        float d = 1.0f + r * (k1 + r * (k2 + r * (k3 + r * k4)));
        float fx = d * x + 2.0f * p1 * x * y + p2 * (r + 2.0f * x * x) - xd;
        float fy = d * y + 2.0f * p2 * x * y + p1 * (r + 2.0f * y * y) - yd;
        float d_r = k1 + r * (2.0f * k2 + r * (3.0f * k3 + r * 4.0f * k4));
        float d_x = 2.0f * x * d_r, d_y = 2.0f * y * d_r;
        float fx_x = d + d_x * x + 2.0f * p1 * y + 6.0f * p2 * x;
        float fx_y = d_x * y + 2.0f * p1 * x + 2.0f * p2 * y;
        float fy_x = d_y * x + 2.0f * p2 * y + 2.0f * p1 * x;
        float fy_y = d + d_y * y + 2.0f * p2 * x + 6.0f * p1 * y;
        float den = fy_x * fx_y - fx_x * fy_y;
        int ok = fabs(den) > 1e-6f;
        float sx = ok ? (fx * fy_y - fy * fx_y) / den : 0.0f;
        float sy = ok ? (fy * fx_x - fx * fy_x) / den : 0.0f;
        x = x + sx;
        y = y + sy;
        if (!(sx * sx + sy * sy >= 1e-10f)) break; /* converged, or NaN */
    }
    if (!(isfinite(x) && isfinite(y))) { x = xd; y = yd; }
    *xo = x;
    *yo = y;
}

/* theta of theta_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8), Newton from theta_d
 * (same rule as above); non-finite falls back to theta_d. */
inline float undistort_fisheye(__global const float *k, float td) {
    float k1 = k[0], k2 = k[1], k3 = k[2], k4 = k[3];
    float th = td;
    for (int it = 0; it < 20; it++) {
        float t2 = th * th;
        float f = th * (1.0f + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - td;
        float fp = 1.0f + t2 * (3.0f * k1 + t2 * (5.0f * k2 + t2 * (7.0f * k3 + t2 * 9.0f * k4)));
        float st = fabs(fp) > 1e-6f ? f / fp : 0.0f;
        th = th - st;
        if (!(st * st >= 1e-10f)) break;
    }
    return isfinite(th) ? th : td;
}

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
    float lens = cam[32];
    if (lens != 0.0f) {
        float xd = dc0, yd = (y + off - cam[3]) / cam[1];
        if (lens == 2.0f) {
            /* fisheye: a unit direction at angle theta to the axis */
            float rd = sqrt(xd * xd + yd * yd);
            float th = undistort_fisheye(cam + 33, rd);
            float s = rd > 1e-12f ? sin(th) / rd : 1.0f;
            dc0 = s * xd;
            dc1 = -(s * yd);
            dc2 = -cos(th);
        } else {
            float ux, uy;
            undistort_opencv(cam + 33, xd, yd, &ux, &uy);
            dc0 = ux;
            dc1 = -uy;
        }
    }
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
