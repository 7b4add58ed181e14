/* render.h - rendering whole views and camera paths with a trained model, and the
 * pictures made from them: colour-mapped depth with a colour bar, opacity, error
 * heat maps and comparison sheets. */
#ifndef CLNERF_RENDER_H
#define CLNERF_RENDER_H

#include "../model/model.h"
#include "../scene/scene.h"
#include "../train/batch.h"

typedef struct View {
    int w, h;
    float *rgb;    /* h*w*3 */
    float *depth;  /* h*w: expected termination distance along the ray (world units of the scene) */
    float *zdepth; /* h*w: camera z-depth */
    float *acc;    /* h*w: opacity */
    float *disp;   /* h*w */
} View;

/* Renders every pixel of camera `cam` of s (cameras uploaded in bt) in chunks of
 * bt->cap rays; `progress` (may be NULL) is called with the fraction done. */
void render_view(Model *m, Batcher *bt, const Scene *s, int cam, View *v, void (*progress)(double f, void *arg),
                 void *arg);
void view_free(View *v);

/* Colour maps: t in [0,1] -> rgb. */
void colormap_turbo(float t, float rgb[3]);
void colormap_viridis(float t, float rgb[3]);
/* Depth to an RGB picture (h x w) with a colour bar below it labelled near/far:
 * the output is (h + bar) x w, its height returned in *out_h. Transparent pixels
 * (acc < 0.5, when acc given) are drawn white. */
/* The 2nd..98th percentile of depth over pixels with acc >= 0.5 (acc may be NULL);
 * near/far are left as given when fewer than 16 pixels qualify. */
void depth_range(const float *depth, const float *acc, int n, float *near, float *far);
float *depth_picture(const float *depth, const float *acc, int w, int h, float near, float far, int viridis,
                     int *out_h);
/* The comparison sheet: ground truth | render | |error| heat map | depth, side by side. */
int write_sheet(const char *path, const float *gt, const float *rgb, const float *depth_rgb, int w, int h,
                int depth_h);

/* A camera path around the scene: orbit (a circle at the mean camera elevation and
 * radius, looking at the scene centre) or spiral (a rising circle), n frames, with
 * the intrinsics of the first test (else train) camera. Returns a scene holding only
 * those cameras (split SPLIT_TEST). */
int render_path_scene(const Scene *s, const char *kind, int n, Scene *out);

/* What render_views writes (see `clnerf render --help`). */
typedef struct RenderSettings {
    const char *split;  /* with_gt: the split to render */
    int every, max_views, chunk;
    int zdepth;         /* EXR holds camera z-depth instead of the distance along the ray */
    int viridis;        /* depth colour map: viridis (else turbo) */
} RenderSettings;

struct Run;
/* Renders the views of s (with_gt: of split rs->split, with comparison sheets against the
 * ground truth) into outdir: NAME.png, NAME_depth.exr, NAME_depth.png, NAME_opacity.png,
 * NAME_sheet.png. 0 or an error code with a recorded message. */
int render_views(struct Run *r, const Scene *s, const char *outdir, int with_gt, const RenderSettings *rs);

#endif
