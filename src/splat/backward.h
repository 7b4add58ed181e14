/* backward.h - the 3D Gaussian splatting rasterizer's backward pass (kernels/splat_bwd.cl,
 * ../shared/docs/splat-reference.md §2-3): after a forward frame of a SplatRaster (splat_render,
 * or its stages up to splat_blend), the gradients of a loss of the frame's images with respect
 * to every stored parameter, and the densification statistic.
 *
 * Reduction without float atomics, in a fixed order: a work-item per tile walks its list back to
 * front holding its 256 pixels' state, and per entry sums the contributions of the pixels of
 * the Gaussian's box in row-major order into the entry's sums, written once at its sorted-key
 * position (the tile owns those positions); then each sorted position is written into its
 * Gaussian's slots (an exclusive scan of the tiles each touched gives every Gaussian a run of
 * slots, one per tile of its rectangle, row-major), and a work-item per Gaussian sums its
 * entries in slot order, then goes back through the projection. Same bits run to run.
 * Device buffers grow by doubling and are kept between frames. */
#ifndef CLNERF_SPLAT_BACKWARD_H
#define CLNERF_SPLAT_BACKWARD_H

#include "../cl/clx.h"
#include "raster.h"
#include "splat.h"

#define SPLAT_BWD_EG 9 /* sums per list entry: dL/d rgb (3), opacity, conic a b c, mean x y (pixels) */

typedef struct SplatBackward {
    Clx *c;
    cl_kernel k_blend_bwd, k_blend_bwd_scalar, k_project_bwd, k_off_blocks, k_off_top, k_off, k_slots;
    int scalar; /* the blend's backward a pixel at a time (set under Oclgrind, whose check of
                   uninitialised values could not run the float8 kernel); else float8 halves of rows */
    SplatBuf eg;           /* SPLAT_BWD_EG floats per sorted key */
    SplatBuf off, obsum;   /* per Gaussian its first slot; per block of the scan its sum */
    SplatBuf slot;         /* per key: the sorted positions of each Gaussian's entries, tile order */
    size_t bytes;
    double t_blend, t_project;     /* wall seconds of the last call's stages (when profile is set) */
    double cpu_blend, cpu_project; /* and process CPU seconds */
    int profile;
} SplatBackward;

int splat_backward_init(SplatBackward *b, Clx *c);
void splat_backward_free(SplatBackward *b);

/* The backward of r's last frame, seen by cam (the camera of that frame) over background bg.
 * dL_drgb: h*w*3 floats interleaved as r->out_rgb; dL_dalpha: h*w floats (the alpha image
 * 1 - T), or NULL; the depth image has no gradient. Out (device buffers the caller holds):
 * grads, the planes layout of r->params (r->ld floats a plane, 14 + 3K planes, K the stored
 * degree's rest per channel: every plane written, 0 for culled Gaussians and for the SH above
 * r->deg); g2d, n floats: |dL/d mean2D| in NDC units (the pixel gradient times W/2 and H/2);
 * vis, n bytes: 1 where the Gaussian's radius > 0. Gradients are of the stored values: xyz,
 * f_dc, logit opacity, log scale, raw quaternion, f_rest; no gradient through a clamped SH
 * channel, through alpha where o exp(power) > 0.99 (the 0.99 clamp), nor through t.x / t.z
 * (t.y / t.z) where the Jacobian's clamp holds it. 0, or CN_EINPUT (camera not the frame's size),
 * CN_ERUNTIME (no forward frame). */
int splat_backward(SplatRaster *r, SplatBackward *b, const SplatCamera *cam, const float bg[3], cl_mem dL_drgb,
                   cl_mem dL_dalpha, cl_mem grads, cl_mem g2d, cl_mem vis);

/* Floats of the grads buffer splat_backward writes for r's set (planes x ld). */
size_t splat_backward_grad_floats(const SplatRaster *r);

#endif
