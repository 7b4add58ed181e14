/* rays_ref.h - plain-C reference of kernels/rays.cl. */
#ifndef CLNERF_RAYS_REF_H
#define CLNERF_RAYS_REF_H

#include <stdint.h>

/* cams: packed cameras (CAM_FLOATS each); ids: n x (camera, pixel);
 * o, d, vd: n x 3; near, far: n. */
void ref_rays_gen(const float *cams, const uint32_t *ids, int n, float *o, float *d, float *vd,
                  float *near, float *far);

#endif
