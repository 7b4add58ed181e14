/* synth.h - clnerf's built-in procedural scene: spheres, boxes and a cylinder on a
 * floor disc, with fine checker/stripe textures (so positional encoding matters),
 * Blinn-Phong highlights (so view dependence matters), a directional light with
 * shadows, rendered by an analytic ray tracer on the host with exact per-pixel
 * depth, and written as a KLEVR, a Blender or a nerfstudio transforms.json dataset
 * laid out as the real ones (transforms.json also with a lens: --distortion, --fisheye).
 *
 * Geometry lives in canonical units (floor at z = -0.5, radius 1.4, inside the box
 * [-1.5, 1.5]^2 x [-0.6, 0.8]); the world is canonical * scale + offset (scale 1,
 * offset 0 for the default orbit cameras; --cameras fits the scene into that file's box). */
#ifndef CLNERF_SYNTH_H
#define CLNERF_SYNTH_H

#include <stddef.h>
#include <stdint.h>

#include "../cli/opt.h"

#define SYNTH_VERSION "synth-1" /* bump when the scene or the renderer changes (cache key) */
#define SYNTH_MAXOBJ 8

enum { SYN_FLOOR = 0, SYN_SPHERE = 1, SYN_BOX = 2, SYN_CYLINDER = 3, SYN_BACKGROUND = 4 };

/* The unbounded scene's background: a textured sphere seen from inside, centred on the
 * orbit's target (0, 0, -0.15), radius SYNTH_BG_RADIUS canonical units (about 14x the
 * floor's radius 1.4), unlit (its texture as is: no light, casts and takes no shadow). */
#define SYNTH_BG_RADIUS 20.0

typedef struct SynthObj {
    char name[32];         /* segmentation label ("" for the floor: label 0) */
    int kind;              /* SYN_* */
    double c[3];           /* centre (floor: centre of the disc, on its surface) */
    double size[3];        /* sphere: radius; box: half extents; cylinder: radius, half height; floor: radius */
    double yaw;            /* rotation about z, radians (boxes) */
    float col0[3], col1[3]; /* the texture's two colours */
    double f0, f1;         /* coarse and fine texture frequencies (cells or cycles per unit / per turn) */
    float spec, shininess; /* Blinn-Phong */
} SynthObj;

typedef struct SynthScene {
    int nobj;
    SynthObj obj[SYNTH_MAXOBJ];
    double light[3];       /* unit direction towards the light (canonical = world directions) */
    float ambient;
    double scale, offset[3]; /* world = canonical * scale + offset */
    double box_min[3], box_max[3]; /* scene box in world units */
} SynthScene;

/* A camera set: one intrinsic for all views, a pose per view, a split per view. */
typedef struct SynthCams {
    int n, w, h;
    double fx, fy, cx, cy;       /* pixels */
    double focal_length, sensor_width; /* mm, as KLEVR writes them */
    double *pos;                 /* n x 3 */
    double *quat;                /* n x 4 (w, x, y, z) */
    double *c2w;                 /* n x 16 row-major, OpenGL axes (x right, y up, looking down -z) */
    int *split;                  /* n, SPLIT_* */
    int nsplit[3];
    int *ids[3];                 /* frame ids per split, in file order */
    double box_min[3], box_max[3]; /* the scene box written to KLEVR metadata */
    int dist_model;              /* lens: CAM_DIST_* (src/scene/scene.h); the tracer casts each */
    float dist[8];               /* pixel's ray through its undistortion (src/scene/distort.c) */
} SynthCams;

// ---------------------------------------------------------------------------
// Scene and tracer
/* The default scene; the seed moves objects by up to 0.06 and tints their colours. */
void synth_scene_default(SynthScene *sc, uint32_t seed);
/* The default scene plus the distant textured background (SYN_BACKGROUND): every
 * ray hits something; the scene box stays the objects' box. */
void synth_scene_unbounded(SynthScene *sc, uint32_t seed);
/* Uniform scale + offset that puts the canonical box inside [bmin, bmax]: centred in
 * x and y, resting on bmin's z; the scene box becomes [bmin, bmax]. */
void synth_scene_fit(SynthScene *sc, const double bmin[3], const double bmax[3]);
/* First hit of the world ray o + t d (d of any length, t > 0) with the scene:
 * returns t (so the distance is t*|d|), INFINITY on a miss. obj (may be NULL)
 * gets the object index or -1. */
double synth_trace(const SynthScene *sc, const double o[3], const double d[3], int *obj);
/* Shaded colour of the world ray o + t d; returns 1 when it hit something
 * (rgb written), 0 otherwise. */
int synth_shade(const SynthScene *sc, const double o[3], const double d[3], float rgb[3]);

// ---------------------------------------------------------------------------
// Cameras
/* n views of size x size on an orbit of radius 4 (elevations 12..65 degrees, a
 * golden-angle spiral with a seeded phase) looking at (0, 0, -0.15), horizontal
 * field of view 45 degrees; split 70/10/20 % (at least one val and one test view)
 * by a seeded shuffle. */
int synth_cameras_orbit(SynthCams *cm, const SynthScene *sc, int size, int views, uint32_t seed);
/* A forward-facing set (an LLFF capture): n views of size x round(0.75 size), horizontal
 * field of view 50 degrees, their centres on a jittered grid over a 1.2 x 0.7 patch of
 * the plane 4 units from (0, 0, -0.15) at 20 degrees elevation (facing +y), each looking
 * at that point moved by up to 0.12; view i % 8 == 0 to test (llffhold), the rest train. */
int synth_cameras_forward(SynthCams *cm, const SynthScene *sc, int size, int views, uint32_t seed);
/* The poses, intrinsics, split ids and scene box of a KLEVR metadata.json. size > 0
 * rescales the width to size (height and focal in proportion); views > 0 keeps
 * frames 0..views-1 only. CN_EINPUT naming the file and field on bad input. */
int synth_cameras_klevr(SynthCams *cm, const char *path, int size, int views);
void synth_cameras_free(SynthCams *cm);

/* Renders view v: rgba (h*w*4, straight alpha = coverage), depth (h*w, distance
 * along the pixel's ray, 0 where nothing is hit), seg (h*w label ids, may be NULL).
 * Pixel (x, y) is centred at (x + off, y + off); ss x ss samples per pixel for colour
 * and coverage; depth and seg come from the centre ray. white: background colour is
 * white (KLEVR, where loaders ignore alpha) or black (Blender). */
void synth_render_view(const SynthScene *sc, const SynthCams *cm, int v, double off, int ss, int white,
                       float *rgba, float *depth, float *seg);

// ---------------------------------------------------------------------------
// Datasets
typedef struct SynthOpts {
    char out[OPT_STRLEN];
    char format[OPT_STRLEN];   /* "klevr", "blender", "transforms", "llff" or "colmap" */
    char distortion[OPT_STRLEN]; /* "k1,k2,p1,p2" (OPENCV) or "" */
    char fisheye[OPT_STRLEN];    /* "k1,k2,k3,k4" (OPENCV_FISHEYE) or "" */
    char cameras[OPT_STRLEN];  /* KLEVR metadata.json to take cameras from, or "" */
    char scene[OPT_STRLEN];    /* "objects" (the default scene) or "unbounded" (plus the background) */
    char rig[OPT_STRLEN];      /* "orbit", "forward" or "" (the format's: forward for llff) */
    int size, views, seed, supersample;
    int quiet;
} SynthOpts;

/* The option table of `clnerf synth` (fields of SynthOpts). */
extern const OptDef synth_opt_defs[];
void synth_opts_default(SynthOpts *o);

/* Writes the dataset described by o. With o->cameras, size and views of 0 mean
 * the file's width and all its frames. KLEVR: metadata.json, rgba_%05d.png,
 * depth_%05d.tiff, segmentation_%05d.png (pixel centres at +0.5). Blender:
 * transforms_{train,val,test}.json, SPLIT/r_N.png (RGBA), SPLIT/r_N_depth.exr
 * (float distance along the ray; pixel centres at +0, as nerf-pytorch's rays).
 * transforms: transforms.json (fl_x fl_y cx cy w h, camera_model and its k1.. p1..,
 * aabb = the scene box, frames with file_path and transform_matrix, and
 * train/val/test_filenames), images/r_N.png (RGBA) and images/r_N_depth.exr (pixel
 * centres at +0.5). llff: poses_bounds.npy (N x 17 float64: LLFF's [down, right, back |
 * t | H W focal] rows, then near and far = the least and greatest exact camera-z depth of
 * the view), images/img_NNNN.png (RGB, no pixel offset), images_K/ for K = 2, 4, 8 dividing
 * the size (rendered at that size), depth/img_NNNN.exr. colmap: sparse/0/{cameras,images,
 * points3D}.{bin,txt} (points3D: surface points under a pixel grid of every view, tracked
 * by the views that see them), images/img_NNNN.png (RGB, pixel centres at +0.5),
 * depth/img_NNNN.exr. llff and colmap take view i % 8 == 0 to test, as their loaders. A
 * lens (--distortion, --fisheye) needs transforms or colmap. */
int synth_generate(const SynthOpts *o);
/* --scene unbounded: synth_scene_unbounded; transforms.json gets "aabb_scale" 16 (instant-ngp's
 * box around the background) beside "aabb" (the objects' box, which the loader uses) and
 * the images are RGB (opaque: every pixel sees the background). */

/* The default scene (KLEVR, 64 px, 100 views, seed 0), generated once under
 * $XDG_CACHE_HOME/clnerf or $HOME/.cache/clnerf, keyed by SYNTH_VERSION; its path into dir. */
int synth_default_scene(char *dir, size_t n);

#endif
