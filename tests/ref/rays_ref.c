/* rays_ref.c - plain-C reference of kernels/rays.cl (same operation order, float,
 * the lens undistortion's Newton iterations included). */
#include "rays_ref.h"

#include <math.h>
#include <stddef.h>

#include "scene/scene.h"

static void undistort_opencv(const float *k, float xd, float yd, float *xo, float *yo) {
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
        int ok = fabsf(den) > 1e-6f;
        float sx = ok ? (fx * fy_y - fy * fx_y) / den : 0.0f;
        float sy = ok ? (fy * fx_x - fx * fy_x) / den : 0.0f;
        x = x + sx;
        y = y + sy;
        if (!(sx * sx + sy * sy >= 1e-10f)) break;
    }
    if (!(isfinite(x) && isfinite(y))) { x = xd; y = yd; }
    *xo = x;
    *yo = y;
}

static float undistort_fisheye(const float *k, float td) {
    float k1 = k[0], k2 = k[1], k3 = k[2], k4 = k[3];
    float th = td;
    for (int it = 0; it < 20; it++) {
        float t2 = th * th;
        float f = th * (1.0f + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - td;
        float fp = 1.0f + t2 * (3.0f * k1 + t2 * (5.0f * k2 + t2 * (7.0f * k3 + t2 * 9.0f * k4)));
        float st = fabsf(fp) > 1e-6f ? f / fp : 0.0f;
        th = th - st;
        if (!(st * st >= 1e-10f)) break;
    }
    return isfinite(th) ? th : td;
}

void ref_rays_gen(const float *cams, const uint32_t *ids, int n, float *o, float *d, float *vd,
                  float *near, float *far) {
    for (int i = 0; i < n; i++) {
        const float *cam = cams + (size_t)ids[2 * i] * CAM_FLOATS;
        uint32_t pix = ids[2 * i + 1], w = (uint32_t)cam[18];
        float x = (float)(pix % w), y = (float)(pix / w);
        float off = cam[20] != 0.0f ? 0.5f : 0.0f;
        float dc[3] = {(x + off - cam[2]) / cam[0], -((y + off - cam[3]) / cam[1]), -1.0f};
        if (cam[32] != 0.0f) {
            float xd = dc[0], yd = (y + off - cam[3]) / cam[1];
            if (cam[32] == 2.0f) {
                float rd = sqrtf(xd * xd + yd * yd);
                float th = undistort_fisheye(cam + 33, rd);
                float sc = rd > 1e-12f ? sinf(th) / rd : 1.0f;
                dc[0] = sc * xd;
                dc[1] = -(sc * yd);
                dc[2] = -cosf(th);
            } else {
                float ux, uy;
                undistort_opencv(cam + 33, xd, yd, &ux, &uy);
                dc[0] = ux;
                dc[1] = -uy;
            }
        }
        const float *m = cam + 4;
        float dd[3], v[3];
        for (int r = 0; r < 3; r++) {
            float a = m[4 * r] * dc[0];
            float b = m[4 * r + 1] * dc[1];
            float c = m[4 * r + 2] * dc[2];
            dd[r] = (a + b) + c;
        }
        float len = sqrtf((dd[0] * dd[0] + dd[1] * dd[1]) + dd[2] * dd[2]);
        for (int r = 0; r < 3; r++) v[r] = dd[r] / len;
        if (cam[21] != 0.0f)
            for (int r = 0; r < 3; r++) dd[r] = v[r];
        float tn = cam[16], tf = cam[17];
        if (cam[22] != 0.0f) {
            float lo[3], hi[3];
            for (int r = 0; r < 3; r++) {
                float t0 = (cam[24 + r] - m[4 * r + 3]) / dd[r];
                float t1 = (cam[27 + r] - m[4 * r + 3]) / dd[r];
                lo[r] = fminf(t0, t1);
                hi[r] = fmaxf(t0, t1);
            }
            float t_in = fmaxf(fmaxf(lo[0], lo[1]), lo[2]);
            float t_out = fminf(fminf(hi[0], hi[1]), hi[2]);
            if (t_out > t_in && t_out > 0.0f) {
                tn = fmaxf(1e-10f, t_in);
                tf = t_out;
            } else {
                tn = 1e-10f;
                tf = 2e-10f;
            }
        }
        for (int r = 0; r < 3; r++) {
            o[3 * i + r] = m[4 * r + 3];
            d[3 * i + r] = dd[r];
            vd[3 * i + r] = v[r];
        }
        near[i] = tn;
        far[i] = tf;
    }
}
