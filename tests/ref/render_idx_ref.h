/* render_idx_ref.h - plain-C reference of kernels/occgrid.cl live_index (where a
 * render's kept samples are in the pass-A store). */
#ifndef CLNERF_RENDER_IDX_REF_H
#define CLNERF_RENDER_IDX_REF_H

#include <stdint.h>

/* idx[offs[ray - ray_base] + samp_j[q]] = q for q < n with samp_j[q] != 0xffffffff and
 * ray_base <= ray_in[q] < ray_base + nrays; other entries of idx are left alone. */
void ref_live_index(int n, uint32_t ray_base, uint32_t nrays, const uint32_t *samp_j, const uint32_t *ray_in,
                    const uint32_t *offs, uint32_t *idx);

#endif
