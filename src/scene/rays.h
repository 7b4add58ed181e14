/* rays.h - camera rays on the device (kernels/rays.cl) and the (camera, pixel) ids
 * they are made for: random batches for a training step, or every pixel of a camera
 * in chunks for rendering. Ids are pairs of uint32 (camera index into Scene.cams,
 * pixel = row*w + col), drawn on the host from the counter RNG (reproducible). */
#ifndef CLNERF_RAYS_H
#define CLNERF_RAYS_H

#include <stdint.h>

#include "../cl/clx.h"
#include "scene.h"

// ---------------------------------------------------------------------------
// Device side
/* A device buffer with scene_pack_cameras(s): ncam*CAM_FLOATS floats. */
cl_mem rays_upload_cameras(Clx *c, const Scene *s);
/* For ids[0..n) (n x uint2): o, d, vd (n x 3 floats), near, far (n floats). Queued, no wait.
 * Rays of NDC cameras (record slot [30], LLFF) are then moved to NDC (kernels/ndc.cl):
 * o, d in NDC, near 0, far 1, vd the world view direction. */
void rays_generate(Clx *c, cl_mem cams, cl_mem ids, int n, cl_mem o, cl_mem d, cl_mem vd,
                   cl_mem near, cl_mem far);

// ---------------------------------------------------------------------------
// Ids
typedef struct RaySampler {
    int ncam;          /* cameras of the split */
    int *cam;          /* their indices in Scene.cams */
    int *w, *h;
    uint64_t *start;   /* prefix sums of w*h (ncam + 1) */
    uint64_t total;    /* pixels over all of them */
} RaySampler;

/* The cameras of one split (SPLIT_TRAIN for training). CN_EINPUT when it has none. */
int rays_sampler_init(RaySampler *rs, const Scene *s, int split);
void rays_sampler_free(RaySampler *rs);

/* Draws n_rand ids for training step `step` into ids (n_rand x 2), a function of
 * (seed, step) only. no_batching: every ray from one image chosen at random (as
 * nerf-pytorch's Blender default); else uniform over all pixels of every image.
 * While step < precrop_iters, pixels come from the central crop of each image:
 * rows H/2 - dH .. H/2 + dH - 1, dH = (int)(H/2 * precrop_frac) (the same for columns),
 * from one image (no_batching) or from an image chosen per ray.
 * Returns the camera index used (no_batching), else -1. */
int rays_sample_ids(const RaySampler *rs, uint32_t seed, int step, int n_rand, int no_batching,
                    int precrop_iters, float precrop_frac, uint32_t *ids);

/* Ids of pixels [start, start + n) of camera `cam` (row-major) into ids; returns how
 * many there were (fewer than n at the end of the image, 0 past it). */
int rays_camera_ids(const Scene *s, int cam, long start, int n, uint32_t *ids);

#endif
