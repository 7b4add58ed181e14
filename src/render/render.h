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
/* Allocates every plane of a w x h view (uninitialised); view_free releases them. */
void view_alloc(View *v, int w, int h);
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

/* A built-in camera path, n frames, with the intrinsics of the first test (else train)
 * camera, pinhole; returns a scene holding only those cameras (split SPLIT_TEST, named
 * path_NNNN.png) in s's world and conventions (NDC too), bounds per camera as loaded:
 * - orbit, Blender and KLEVR: a circle at the mean camera height and radius around the
 *   box centre, world up +z; other formats (transforms.json, COLMAP captures): around the
 *   centre of attention (the point nearest every optical axis), in the plane perpendicular
 *   to the mean camera up, radius and height following the cameras' (render_path_orbit_frame);
 * - spiral, LLFF: nerf-pytorch's render_poses (render_path_spiral of poses_avg, focus
 *   depth from the bounds, radii the 90th percentile of |t|, N_rots 2, zrate 0.5);
 *   other formats: the box orbit rising from half to 1.5 times the mean height. */
int render_path_scene(const Scene *s, const char *kind, int n, Scene *out);

/* The orbit of a 360 capture: centre, mean camera up, the plane's axes (e1 towards the
 * first camera) and Fourier coefficients (1, cos, sin, cos 2a, sin 2a; nterms of them)
 * of the radius and height (along up) as functions of the angle a, fitted to the cameras. */
typedef struct PathOrbit {
    double centre[3], up[3], e1[3], e2[3];
    int nterms;
    double rho[5], height[5], min_rho;
} PathOrbit;
void render_path_orbit_frame(const Scene *s, PathOrbit *po);

/* A camera path file {"format": "clnerf-camera-path", "version": 1, "keyframes": B,
 * "frames": [{"c2w": 4x4 (dataset world, OpenGL axes), "w", "h", "fl_x", "fl_y", "cx",
 * "cy"}, ...]} as the scene of its views in s's world (its normalisation applied, as a
 * loader does). keyframes true: n frames interpolated through them (positions uniform
 * Catmull-Rom with reflected ends, rotations slerp, intrinsics linear); false: the
 * frames as given. Every frame renders at frames[0]'s size (others' intrinsics scaled per
 * axis, with a note). CN_EINPUT naming the file and field. */
int render_path_file(const Scene *s, const char *file, int n, Scene *out);
/* Writes the cameras of a path scene as such a file (keyframes false, c2w_orig), atomically. */
int render_path_write(const Scene *ps, const char *path);
/* The interpolants, for tests: slerp of unit quaternions (w, x, y, z) at u in [0, 1] (the
 * short way); uniform Catmull-Rom between p1 and p2 at u. */
void render_slerp(const double *a, const double *b, double u, double *out);
void render_catmull_rom(const double *p0, const double *p1, const double *p2, const double *p3, double u, double *out);

/* What render_views writes (see `clnerf render --help`). */
typedef struct RenderSettings {
    const char *split;  /* with_gt: the split to render */
    int every, max_views, chunk; /* chunk: rays per render call (0: the model's render_rays) */
    int zdepth;         /* EXR holds camera z-depth instead of the distance along the ray */
    int viridis;        /* depth colour map: viridis (else turbo) */
} RenderSettings;

struct Run;
/* Renders the views of s (with_gt: of split rs->split, with comparison sheets against the
 * ground truth) into outdir: NAME.png, NAME_depth.exr, NAME_depth.png, NAME_opacity.png,
 * NAME_sheet.png. 0 or an error code with a recorded message. */
int render_views(struct Run *r, const Scene *s, const char *outdir, int with_gt, const RenderSettings *rs);

#endif
