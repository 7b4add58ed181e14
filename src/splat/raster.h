/* raster.h - the 3D Gaussian splatting rasterizer's host side (kernels/splat.cl): a set is
 * uploaded once, then each frame is projected, binned into 16 x 16 tiles, radix-sorted by
 * (tile, depth), split into per-tile ranges and blended (../shared/docs/splat-reference.md §2-3).
 *
 * Device buffers grow by doubling and are kept between frames. The stages are separate
 * functions (tests run them one by one); splat_render runs them all and reads the images back.
 * Every result is the same bits run to run. */
#ifndef CLNERF_SPLAT_RASTER_H
#define CLNERF_SPLAT_RASTER_H

#include <stdint.h>

#include "../cl/clx.h"
#include "splat.h"

#define SPLAT_TILE 16

/* Seconds per stage of the last frame (with r->profile set the queue is waited for after each
 * stage; otherwise only total is set). */
typedef struct SplatTiming {
    double project, bin, sort, ranges, blend, read, total;
} SplatTiming;

typedef struct SplatBuf {
    cl_mem m;
    size_t cap; /* bytes */
} SplatBuf;

/* b holds at least `bytes` (grown by doubling from 256, the old contents dropped); *held counts the
 * bytes of the buffers it serves. */
void splat_buf_need(Clx *c, SplatBuf *b, size_t bytes, size_t *held);

typedef struct SplatRaster {
    Clx *c;
    /* the uploaded set: planes of ld floats (see kernels/splat.cl) */
    int n, sh_degree, ld;
    int deg;          /* SH degree evaluated (<= sh_degree; set by upload to sh_degree) */
    SplatBuf params;
    /* projection, per Gaussian */
    SplatBuf g_xy, g_conic, g_rgb, g_box; /* float4 each (see kernels/splat.cl) */
    SplatBuf radii, tiles, clamped;
    /* bin */
    SplatBuf bsum, bbits, info;
    /* keys and values (ping-pong); sorted: which holds the sorted result */
    SplatBuf keys[2], vals[2];
    SplatBuf hist, dsum;
    int nkeys, sorted, npasses;
    uint64_t varying; /* the key bits the last sort ran over */
    /* per tile and per pixel of the last frame */
    SplatBuf ranges;                                      /* uint2 per tile */
    SplatBuf out_rgb, out_depth, out_alpha, out_T, out_last; /* per pixel; rgb interleaved */
    int w, h, tiles_x, tiles_y;
    /* tunables (chosen at init; see splat_raster_init) */
    int blend_vw, blend_rows, blend_batch, proj_vw, sort_bits, sort_chunk, project_wg;
    char opts[128];
    cl_kernel k_project, k_scan_blocks, k_scan_top, k_duplicate, k_hist, k_scan_digits, k_scan_dtop, k_scatter,
        k_fill, k_ranges, k_blend;
    int profile;
    SplatTiming t, cpu; /* wall and process CPU seconds (cpu: only with profile) */
    double cpu_mark;
    size_t bytes, peak_bytes; /* device bytes held by the rasterizer, now and at most */
} SplatRaster;

/* Builds the kernels. Tunables from $CLNERF_SPLAT_OPTS ("-DBLEND_VW=16 -DBLEND_ROWS=16
 * -DBLEND_BATCH=64 -DPROJ_VW=8 -DSORT_BITS=8 -DSORT_CHUNK=32768"; other -D options go to the
 * build), else per device type (see splat_raster_init);
 * the blend's work-group (256 / (VW * ROWS)) is checked against CL_KERNEL_WORK_GROUP_SIZE and
 * made smaller (more rows, then wider vectors per work-item) until it fits. 0, or CN_ERUNTIME. */
int splat_raster_init(SplatRaster *r, Clx *c);
void splat_raster_free(SplatRaster *r);

/* Uploads a set (transposed into planes). 0, or CN_EINPUT (degree out of range, n < 0). */
int splat_raster_upload(SplatRaster *r, const Splats *s);

/* The stages of one frame. splat_bin returns the number of keys (or -1 with CN_ERUNTIME
 * recorded: more keys than a device buffer can hold). */
int splat_project(SplatRaster *r, const SplatCamera *cam);
long splat_bin(SplatRaster *r);
/* Sorts keys[0] / vals[0] (n pairs) over the bit fields that hold the bits set in varying;
 * the result is in keys[r->sorted] / vals[r->sorted]. */
void splat_sort(SplatRaster *r, int n, uint64_t varying);
void splat_ranges(SplatRaster *r);
void splat_blend(SplatRaster *r, const float bg[3]);

/* A whole frame: the images (host, any may be NULL): rgb h*w*3 interleaved, depth h*w (the
 * alpha-weighted mean view depth, 0 where nothing was blended), alpha h*w (1 - T).
 * 0, or CN_EINPUT (a camera of size 0, or not finite) / CN_ERUNTIME recorded. */
int splat_render(SplatRaster *r, const SplatCamera *cam, const float bg[3], float *out_rgb, float *out_depth,
                 float *out_alpha);

/* Makes sure keys/vals hold n pairs (tests fill them to sort their own keys). */
void splat_raster_reserve_keys(SplatRaster *r, size_t n);

/* Device bytes a set needs per Gaussian (parameters and projection; sh_degree 0..3), per
 * key (a Gaussian makes one per tile it touches) and per pixel, for memory checks at load. */
size_t splat_raster_bytes_per_gaussian(int sh_degree);
size_t splat_raster_bytes_per_key(void);
size_t splat_raster_bytes_per_pixel(void);

/* The camera's Jacobian clamp: t.x/t.z to [-lim[0], lim[1]], t.y/t.z to [-lim[2], lim[3]]
 * (the reference's +-1.3 tan(fov/2) when the principal point is the image centre). */
void splat_camera_limits(const SplatCamera *cam, float lim[4]);
/* The camera as the kernels take it (splat_project, the backward): cm = R (9), t (3), fx fy cx cy;
 * cp = the camera centre -R^T t; lim = splat_camera_limits. */
void splat_camera_pack(const SplatCamera *cam, cl_float16 *cm, cl_float4 *cp, cl_float4 *lim);

#endif
