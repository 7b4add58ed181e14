/* render_idx_ref.c - see render_idx_ref.h. */
#include "render_idx_ref.h"

void ref_live_index(int n, uint32_t ray_base, uint32_t nrays, const uint32_t *samp_j, const uint32_t *ray_in,
                    const uint32_t *offs, uint32_t *idx) {
    for (int q = 0; q < n; q++) {
        uint32_t j = samp_j[q], r = ray_in[q];
        if (j == 0xffffffffu || r < ray_base || r - ray_base >= nrays) continue;
        idx[offs[r - ray_base] + j] = (uint32_t)q;
    }
}
