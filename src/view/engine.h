/* engine.h - renders the viewer's frames with a model, a slice of rays at a time, on
 * the one thread that owns the OpenCL objects (the training thread during `clnerf
 * train --view`, the main thread of `clnerf view`). A frame's camera comes in the
 * dataset's world (VwCamera) and is placed in the run's world exactly as a pose file's
 * camera is (norm_scale/offset, the scene's bounds rule and ray conventions), so a
 * frame equals `clnerf render --poses/--path` of the same camera (but see
 * vw_engine_camera for cameras far nearer or farther than the dataset's). */
#ifndef CLNERF_VIEW_ENGINE_H
#define CLNERF_VIEW_ENGINE_H

#include <stdint.h>

#include "../model/model.h"
#include "../scene/scene.h"
#include "../train/batch.h"
#include "query.h"

typedef struct VwEngine {
    Model *m;
    const Scene *s;      /* the run's scene (its world, bounds and ray conventions) */
    Scene one;           /* s's header holding the single camera being rendered */
    Camera cam;
    Batcher bt;          /* its own: never the training loop's */
    RenderOut out;
    float *dh;           /* cap x 3 ray directions read back (depth) */
    uint32_t *ids;
    int cap;             /* rays per slice at most */
    double rays_per_s;   /* measured over the slices so far (0: none yet) */
    float ref_dist;      /* the dataset cameras' mean distance to the scene box centre */
} VwEngine;

typedef struct VwFrame {
    VwCamera cam;        /* at the size rendered */
    int mode;            /* VW_MODE_* */
    long done, npx;      /* pixels rendered, pixels in all */
    float *rgb, *depth, *acc;
    double seconds;      /* spent rendering it */
} VwFrame;

void vw_engine_init(VwEngine *e, Model *m, const Scene *s, int cap);
void vw_engine_free(VwEngine *e);
/* The run's camera for a viewer camera: c2w normalised as the loaders do, near/far
 * from the scene's bounds rule (scene.h SCENE_BOUNDS_*). Fixed bounds (Blender's 2..6,
 * COLMAP's range) are the scene's for a camera within 10% of ref_dist (the dataset
 * cameras' mean distance to the box centre), as `clnerf render` has them; beyond that
 * they move with the camera's distance, so that zooming out does not cut the scene. */
void vw_engine_camera(const Scene *s, float ref_dist, const VwCamera *vc, Camera *out);

void vw_frame_begin(VwEngine *e, VwFrame *f, const VwCamera *cam, int mode);
/* Renders up to max_rays (<= e->cap; <= 0: e->cap) more pixels of f; 1 once f is complete. */
int vw_frame_step(VwEngine *e, VwFrame *f, int max_rays);
/* The finished frame as w*h*3 bytes of 8-bit RGB (rounded as img_write_png does):
 * RGB; depth colour-mapped (turbo) over its 2nd..98th percentile, written to
 * near/far, transparent pixels (opacity < 0.5) white; opacity as grey. malloc'd. */
unsigned char *vw_frame_picture(const VwFrame *f, float *near, float *far);
void vw_frame_free(VwFrame *f);

/* 8-bit value of a float as img_write_png writes it (clamped, NaN 0, lrintf). */
unsigned char vw_u8(float v);

#endif
