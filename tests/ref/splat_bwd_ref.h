/* splat_bwd_ref.h - plain-C references of kernels/splat_bwd.cl (the 3DGS rasterizer's backward:
 * ../shared/docs/splat-reference.md §2-3), in float with the kernels' order of operations, and a
 * float64 forward of the whole frame (its loss) for finite differences. */
#ifndef CLNERF_SPLAT_BWD_REF_H
#define CLNERF_SPLAT_BWD_REF_H

#include <stddef.h>
#include <stdint.h>

#include "splat/splat.h"

#define REF_BWD_EG 9 /* per list entry: dL/d rgb 0-2, opacity 3, conic a b c 4-6, mean x y 7-8 */

/* The blend's backward from the forward's per-Gaussian float4s as the kernels hold them (xy:
 * mean x, y, depth, opacity; conic: a, b, c, thr; rgb), the tile ranges and sorted values, the
 * final T and last per pixel. dL_drgb h*w*3 interleaved, dL_dalpha h*w or NULL. Out: eg,
 * REF_BWD_EG floats per sorted key (nkeys), each pixel's contributions added in row-major order. */
void ref_splat_blend_bwd(int W, int H, const uint32_t *ranges, const uint32_t *vals, const float *xy,
                         const float *conic, const float *rgb, const float *T, const uint32_t *last, const float bg[3],
                         const float *dL_drgb, const float *dL_dalpha, size_t nkeys, float *eg);

/* Per Gaussian: its entries summed in tile order (found by a scan of each tile's range), then
 * the projection's backward to the stored parameters. grads: n rows of 14 + 3K floats (the
 * planes' order: xyz, f_dc, opacity, log scale, quaternion, f_rest channel-major); g2d, vis as
 * splat_backward. xy, radii, tiles, clamped: the forward's. */
void ref_splat_project_bwd(const Splats *s, int deg, const SplatCamera *cam, const float *xy, const int *radii,
                           const uint32_t *tiles, const uint8_t *clamped, const uint64_t *keys, const uint32_t *vals,
                           const uint32_t *ranges, const float *eg, float *grads, float *g2d, uint8_t *vis);

/* The float64 frame of a set given as P (n rows of 14 + 3K doubles in the order above, K of
 * sh_degree), SH degree deg evaluated, by the forward's rules (tile rectangles, depth order
 * stable by index, skips, the 0.99 clamp, the T < 1e-4 stop), and its loss
 * sum(wrgb * rgb) + sum(walpha * alpha) (walpha may be NULL). rgb / alpha out may be NULL. */
double ref_splat_loss_d(int n, int sh_degree, int deg, const double *P, const SplatCamera *cam, const float bg[3],
                        const double *wrgb, const double *walpha, double *rgb, double *alpha);

#endif
