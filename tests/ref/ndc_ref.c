/* ndc_ref.c - plain-C reference of kernels/ndc.cl (same operation order, float). */
#include "ndc_ref.h"

#include <stddef.h>

#include "scene/scene.h"

void ref_rays_ndc(const float *cams, const uint32_t *ids, int n, float *o, float *d, float *near, float *far) {
    for (int i = 0; i < n; i++) {
        const float *cam = cams + (size_t)ids[2 * i] * CAM_FLOATS;
        if (cam[30] == 0.0f) continue;
        float nn = cam[31];
        float ax = -1.0f / (cam[18] / (2.0f * cam[0]));
        float ay = -1.0f / (cam[19] / (2.0f * cam[1]));
        float *oi = o + 3 * i, *di = d + 3 * i;
        float t = -(nn + oi[2]) / di[2];
        float o0 = oi[0] + t * di[0], o1 = oi[1] + t * di[1], o2 = oi[2] + t * di[2];
        float qx = o0 / o2, qy = o1 / o2;
        float d0 = di[0], d1 = di[1], d2 = di[2];
        oi[0] = ax * qx;
        oi[1] = ay * qy;
        oi[2] = 1.0f + 2.0f * nn / o2;
        di[0] = ax * (d0 / d2 - qx);
        di[1] = ay * (d1 / d2 - qy);
        di[2] = -2.0f * nn / o2;
        near[i] = 0.0f;
        far[i] = 1.0f;
    }
}
