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
    RayBatch b;
} Batcher;

/* Uploads cameras and, when with_images, the RGB of every camera of `split`
 * (-1: of all cameras with pixels). */
void batcher_init(Batcher *bt, Clx *c, const Scene *s, int cap, int with_images, int split);
/* Fills bt->b for ids[0..n) (n <= cap): rays, and targets when images were uploaded. */
void batcher_make(Batcher *bt, const uint32_t *ids, int n);
void batcher_free(Batcher *bt);

#endif
