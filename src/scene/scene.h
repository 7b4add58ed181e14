/* scene.h - one scene struct for every dataset format (Blender, KLEVR,
 * nerfstudio/instant-ngp transforms.json, and clnerf's own synth scenes).
 * Loaders know nothing of OpenCL. Conventions: ../shared/docs/nerf-reference.md §1. */
#ifndef CLNERF_SCENE_H
#define CLNERF_SCENE_H

#include <stddef.h>

enum { SPLIT_TRAIN = 0, SPLIT_VAL = 1, SPLIT_TEST = 2, NSPLIT = 3 };
extern const char *const split_names[NSPLIT]; /* "train", "val", "test" */

typedef struct Camera {
    int split;               /* SPLIT_* */
    int frame;               /* frame id in the dataset (KLEVR id, Blender index in its split file) */
    char file[1024];         /* image path as resolved on disk */
    char name[128];          /* view name: the image file's base name (r_12.png, rgba_00042.png) */
    int w, h;                /* after --downscale */
    float fx, fy, cx, cy;    /* pixels, after --downscale */
    double c2w_orig[16];     /* camera-to-world 4x4, row-major, in the dataset's own world */
    float c2w[12];           /* 3x4 row-major affine in clnerf's (normalised) world: d = M3 d_cam, o = M[:,3] */
    float near, far;         /* per camera (KLEVR: per ray from the box; these are the camera's bounds) */
    float *rgb;              /* h*w*3 in [0,1], composited per white_bkgd (NULL until loaded) */
    float *alpha;            /* h*w or NULL */
    float *depth;            /* h*w distance along the (normalised-world) ray, or NULL */
} Camera;

typedef struct Scene {
    char format[16];         /* "blender", "klevr", "transforms" */
    char dir[1024];
    int ncam;
    Camera *cams;
    int count[NSPLIT];
    int white_bkgd;
    /* Ray conventions */
    int pixel_offset;        /* 1: pixel centres at +0.5 (KLEVR/jax3d, transforms.json); 0: none (nerf-pytorch Blender) */
    int normalize_dirs;      /* 1: unit ray directions (KLEVR, nerf_pl); 0: camera-z = 1 (nerf-pytorch) */
    int ray_box;             /* 1: near/far per ray by slab intersection with box (KLEVR) */
    float near, far;         /* default bounds */
    float box_min[3], box_max[3]; /* scene box in the normalised world (KLEVR: [-1,1]^3; Blender: [-1.5,1.5]^3) */
    /* world_norm = world_orig * norm_scale + norm_offset, per axis */
    float norm_scale[3], norm_offset[3];
    float aabb_scale;        /* transforms.json aabb_scale (1 when absent) */
} Scene;

typedef struct SceneOpts {
    const char *dataset_type; /* NULL/"" or "auto": detect; "blender", "klevr", "transforms" */
    int white_bkgd;           /* composite RGBA onto white (1) or black (0) */
    int downscale;            /* integer area-filter factor, 1 = full resolution */
    int load_images;          /* 0: cameras only (info without decoding pixels) */
    int splits_mask;          /* bit per split to load images for; 0 = all */
    int test_every;           /* transforms.json without split: every Nth frame to test (8) */
} SceneOpts;

void scene_opts_default(SceneOpts *o);
/* Loads DIR. Returns 0, or CN_EINPUT with a one-line error naming the file and field. */
int scene_load(Scene *s, const char *dir, const SceneOpts *o);
void scene_free(Scene *s);
/* Format detected from the files present: "blender", "klevr", "transforms" or NULL. */
const char *scene_detect(const char *dir);

/* Per-format loaders (scene_load dispatches). */
int scene_load_blender(Scene *s, const char *dir, const SceneOpts *o);
int scene_load_klevr(Scene *s, const char *dir, const SceneOpts *o);
int scene_load_transforms(Scene *s, const char *dir, const SceneOpts *o);

/* Packed per-camera record consumed by kernels/rays.cl (CAM_FLOATS floats each):
 * [0..3] fx fy cx cy, [4..15] c2w 3x4, [16] near [17] far [18] w [19] h,
 * [20] pixel_offset [21] normalize_dirs [22] ray_box [23] unused,
 * and the scene box in [24..29] (min xyz, max xyz), [30..31] unused. */
#define CAM_FLOATS 32
void scene_pack_cameras(const Scene *s, float *out /* ncam*CAM_FLOATS */);

#endif
