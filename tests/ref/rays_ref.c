/* rays_ref.c - plain-C reference of kernels/rays.cl (same operation order). */
#include "rays_ref.h"

#include <math.h>
#include <stddef.h>

#include "scene/scene.h"

void ref_rays_gen(const float *cams, const uint32_t *ids, int n, float *o, float *d, float *vd,
                  float *near, float *far) {
    for (int i = 0; i < n; i++) {
        const float *cam = cams + (size_t)ids[2 * i] * CAM_FLOATS;
        uint32_t pix = ids[2 * i + 1], w = (uint32_t)cam[18];
        float x = (float)(pix % w), y = (float)(pix / w);
        float off = cam[20] != 0.0f ? 0.5f : 0.0f;
        float dc[3] = {(x + off - cam[2]) / cam[0], -((y + off - cam[3]) / cam[1]), -1.0f};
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
