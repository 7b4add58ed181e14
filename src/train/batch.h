/* batch.h - a step's rays on the device: the training images uploaded once, and for
 * a list of (camera, pixel) ids, the rays (kernels/rays.cl) and target colours
 * (kernels/gather.cl) in a RayBatch. */
#ifndef CLNERF_BATCH_H
#define CLNERF_BATCH_H

#include <stdint.h>

#include "../model/model.h"
#include "../scene/scene.h"

typedef struct Batcher {
    Clx *c;
    int cap;              /* rays per batch */
    cl_mem cams;          /* packed cameras */
    cl_mem images;        /* RGB of the cameras with pixels loaded (NULL: none) */
    cl_mem offsets;       /* per camera: float offset into images (ulong) */
    cl_mem ids;           /* cap x uint2 */
    cl_mem alphas;        /* batcher_add_alpha: the opacities of the cameras with images (NULL: none) */
    cl_mem aoffsets;      /* per camera: float offset into alphas (ulong) */
    RayBatch b;
} Batcher;

/* Uploads cameras and, when with_images, the RGB of every camera of `split`
 * (-1: of all cameras with pixels). */
void batcher_init(Batcher *bt, Clx *c, const Scene *s, int cap, int with_images, int split);
/* 1 when the scene's RGB was composited over alpha (Blender, transforms.json RGBA) and some
 * camera of `split` (-1: any) has loaded pixels with alpha: what random_bkgd composites. */
int batch_scene_has_alpha(const Scene *s, int split);
/* Also gathers each ray's opacity into bt->b.alpha (random_bkgd): returns 1 when the scene's
 * RGB was composited over alpha and some camera of `split` has alpha, else 0 (nothing kept). */
int batcher_add_alpha(Batcher *bt, const Scene *s, int split);
/* Fills bt->b for ids[0..n) (n <= cap): rays, and targets when images were uploaded. */
void batcher_make(Batcher *bt, const uint32_t *ids, int n);
void batcher_free(Batcher *bt);

#endif
