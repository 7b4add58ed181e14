/* ndc_ref.h - plain-C reference of kernels/ndc.cl. */
#ifndef CLNERF_NDC_REF_H
#define CLNERF_NDC_REF_H

#include <stdint.h>

/* In place, after ref_rays_gen: the rays of cameras with cam[30] != 0 to NDC
 * (near plane cam[31]); near 0, far 1. cams: packed (CAM_FLOATS each); ids: n x
 * (camera, pixel); o, d: n x 3; near, far: n. */
void ref_rays_ndc(const float *cams, const uint32_t *ids, int n, float *o, float *d, float *near, float *far);

#endif
