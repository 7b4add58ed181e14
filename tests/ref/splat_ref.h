/* splat_ref.h - plain-C references of kernels/splat.cl (the 3DGS rasterizer's forward:
 * ../shared/docs/splat-reference.md §2-3), straightforward loops in float with the kernels'
 * order of operations, on the set as stored (src/splat/splat.h). */
#ifndef CLNERF_SPLAT_REF_H
#define CLNERF_SPLAT_REF_H

#include <stddef.h>
#include <stdint.h>

#include "splat/splat.h"

/* One Gaussian's projection (all zero when culled: radius 0). */
typedef struct RefSplatProj {
    float mx, my, depth, opacity; /* mean in pixels (pixel centres at integers), view z, sigmoid */
    float conic[3];               /* a, b, c of the inverse 2D covariance */
    float rgb[3];                 /* SH + 0.5, clamped at 0 */
    int radius;
    uint32_t tiles;               /* tiles its rectangle touches */
    uint8_t clamped;              /* bit c: channel c was clamped */
} RefSplatProj;

/* Gaussian i seen by cam with SH degree deg (<= s->sh_degree). */
void ref_splat_project(const Splats *s, int deg, const SplatCamera *cam, RefSplatProj *out);
/* The tile rectangle [x0, x1) x [y0, y1) of a mean and radius (tiles_x x tiles_y grid). */
void ref_splat_rect(float mx, float my, int radius, int tiles_x, int tiles_y, int rect[4]);
/* Keys (tile << 32 | depth bits) and values (Gaussian) in Gaussian order, each Gaussian's tiles
 * row by row; returns the count (keys / vals hold at least that many when not NULL). */
size_t ref_splat_keys(const RefSplatProj *p, int n, int tiles_x, int tiles_y, uint64_t *keys, uint32_t *vals);
/* Stable sort of (key, value) pairs by key. */
void ref_splat_sort(uint64_t *keys, uint32_t *vals, size_t n);
/* ranges[2t], ranges[2t + 1]: tile t's [first, last) in sorted keys (0, 0 when empty). */
void ref_splat_ranges(const uint64_t *keys, size_t n, int ntiles, uint32_t *ranges);
/* Blends each pixel front to back over its tile's list. rgb interleaved (C + T bg), depth
 * (sum w z / sum w, 0 where sum w = 0), alpha (1 - T), T, last (1-based position in the tile's
 * list of the last Gaussian blended); any output may be NULL. */
void ref_splat_blend(int W, int H, const uint32_t *ranges, const uint32_t *vals, const RefSplatProj *p,
                     const float bg[3], float *rgb, float *depth, float *alpha, float *T, uint32_t *last);
/* The whole frame from the set (project, keys, sort, ranges, blend). */
void ref_splat_render(const Splats *s, int deg, const SplatCamera *cam, const float bg[3], float *rgb, float *depth,
                      float *alpha, float *T, uint32_t *last);

#endif
