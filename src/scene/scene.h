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
    int no_image;            /* 1: the image file is absent (SceneOpts.images_optional): poses only */
    int header_read;         /* 1: the loader took w, h from the image's header (so the file opens,
                                is an image, and is its size: SceneOpts.probe_rest need not read it) */
    int dist_model;          /* lens distortion: CAM_DIST_NONE, CAM_DIST_OPENCV, CAM_DIST_FISHEYE */
    float dist[8];           /* OPENCV: k1 k2 k3 k4 p1 p2 (k4 unused: 0); FISHEYE: k1 k2 k3 k4 */
} Camera;

enum { CAM_DIST_NONE = 0, CAM_DIST_OPENCV = 1, CAM_DIST_FISHEYE = 2 };

/* How a scene's per-camera near/far follow from its box (scene_camera_bounds). */
enum {
    SCENE_BOUNDS_FIXED = 0,  /* every camera gets the scene's near/far */
    SCENE_BOUNDS_RAYBOX = 1, /* KLEVR: per ray by slab with the box; per camera from its centre */
    SCENE_BOUNDS_BOX = 2,    /* transforms.json with a box: per camera, its distance to the box */
    SCENE_BOUNDS_CAMERA = 3, /* COLMAP: each camera's own, from the loader (the points it sees) */
};

/* A run's world: how its training scene maps the dataset's world into clnerf's, and
 * the ray conventions the model was trained with. Poses rendered for a run (a pose
 * file, a split without images) take these instead of their own file's, so that they
 * land where training put them (scene_frame_of, SceneOpts.frame; RUN/scene.json). */
typedef struct SceneFrame {
    char format[16];
    float norm_scale[3], norm_offset[3];
    float box_min[3], box_max[3];  /* normalised world */
    float near, far;
    int bounds;                    /* SCENE_BOUNDS_* */
    int pixel_offset, normalize_dirs, ray_box;
    int width, height;             /* the training images at full resolution */
    float aabb_scale;              /* instant-ngp's aabb_scale (1 when absent): the fast mode's inner box */
} SceneFrame;

typedef struct Scene {
    char format[16];         /* "blender", "klevr", "transforms" */
    char dir[1024];
    char source[1024];       /* the pose file read (metadata.json, transforms*.json) or dir */
    int ncam;
    Camera *cams;
    int count[NSPLIT];
    int white_bkgd;
    int rgb_over_alpha;      /* 1: the loader composited RGBA images over white_bkgd's colour (cams' alpha kept) */
    /* Ray conventions */
    int pixel_offset;        /* 1: pixel centres at +0.5 (KLEVR/jax3d, transforms.json); 0: none (nerf-pytorch Blender) */
    int normalize_dirs;      /* 1: unit ray directions (KLEVR, nerf_pl); 0: camera-z = 1 (nerf-pytorch) */
    int ray_box;             /* 1: near/far per ray by slab intersection with box (KLEVR) */
    float near, far;         /* default bounds */
    float box_min[3], box_max[3]; /* scene box in the normalised world (KLEVR: [-1,1]^3; Blender: [-1.5,1.5]^3) */
    /* world_norm = world_orig * norm_scale + norm_offset, per axis */
    float norm_scale[3], norm_offset[3];
    float aabb_scale;        /* transforms.json aabb_scale (1 when absent) */
    int bounds;              /* SCENE_BOUNDS_* */
    int nmissing;            /* cameras with no_image set */
    /* LLFF forward-facing scenes: rays in normalised device coordinates (nerf-pytorch
     * ndc_rays with near plane ndc_near, focal and size of the first camera) */
    int ndc;
    float ndc_near;
} Scene;

typedef struct SceneOpts {
    const char *dataset_type; /* NULL/"" or "auto": detect; "blender", "klevr", "transforms" */
    int white_bkgd;           /* composite RGBA onto white (1) or black (0) */
    int downscale;            /* integer area-filter factor, 1 = full resolution */
    int load_images;          /* 0: cameras only (info without decoding pixels) */
    int splits_mask;          /* bit per split to load images for; 0 = all */
    int pick_every, pick_max; /* > 0: of each split, the pixels of every pick_every-th camera only, and
                                 of at most pick_max of them (0: no limit): a render's --every and
                                 --max-views (cameras in the order of s->cams) */
    int pick_views;           /* > 0 (instead): of a split of n cameras, every max(1, n / pick_views)-th,
                                 at most pick_views: the training's test views */
    int pick_split;           /* -1 (default): pick in every split; else in this one only */
    int probe_rest;           /* 1: the cameras whose pixels are not decoded (other splits, not picked)
                                 are still checked: present, and an image of the cameras' size (its
                                 header read), with the errors a decode would give */
    int test_every;           /* transforms.json without split: every Nth frame to test (8) */
    /* Rendering from poses: an absent image file is not an error (the camera gets
     * no_image, its size from the file's metadata, else frame->width/height), splits
     * may be missing (an empty train split too), and Blender's transforms_train.json is
     * optional. */
    int images_optional;
    int skip_missing;         /* drop cameras whose image file is missing (a note with the count);
                                 else a missing image is an error naming it */
    int pixel_offset;         /* -1: the format's convention; 0 / 1: rays through pixel corners / centres (+0.5) */
    int no_ndc;               /* LLFF: world rays (near 0.9 min bound, far max bound) instead of NDC */
    const SceneFrame *frame;  /* non-NULL: use this normalisation, box, bounds and ray
                                 conventions instead of the file's (a note when they differ) */
} SceneOpts;

void scene_opts_default(SceneOpts *o);
/* Loads DIR. Returns 0, or CN_EINPUT with a one-line error naming the file and field. */
int scene_load(Scene *s, const char *dir, const SceneOpts *o);
/* Grows the box to hold every camera centre (5% margin) and recomputes the cameras'
 * near/far: the fast mode's unbounded scenes contract the space outside the box, and
 * a camera there would see its near space coarsely. Returns 1 when the box grew. */
int scene_box_fit_cameras(Scene *s);
void scene_free(Scene *s);
/* The one choice of views, in the order of s->cams: of the cameras of `split` (-1: every
 * camera), every `every`-th (< 1: each), at most `most` of them (<= 0: no limit). Their
 * indices go to idx (s->ncam entries; NULL: counted only); returns their number. render
 * --every / --max-views, eval --every, training's test views and SceneOpts' picking take it. */
int scene_pick(const Scene *s, int split, int every, int most, int *idx);
/* The `every` that spreads at most `views` over n cameras: max(1, n / views) (SceneOpts.pick_views). */
int scene_spread(int n, int views);
/* Format detected from the files present: "blender", "klevr", "transforms" or NULL. */
const char *scene_detect(const char *dir);
/* Loads the cameras of one pose file (a KLEVR metadata.json, a Blender or nerfstudio
 * transforms*.json, or the JSON of `clnerf info --cameras`): the frames of `split`
 * where the file assigns splits, else every frame, all as that split. Images beside
 * the file are loaded when present (o->images_optional is implied). */
int scene_load_poses(Scene *s, const char *file, int split, const SceneOpts *o);

/* The frame of a loaded scene (its normalisation, box, bounds and conventions; the
 * size of its first camera times downscale). */
void scene_frame_of(const Scene *s, int downscale, SceneFrame *f);
/* RUN/scene.json: write (atomically) and read a frame. read: 1 when the file is absent,
 * 0 when read, CN_EINPUT naming the file and field when malformed. */
int scene_frame_write(const char *path, const SceneFrame *f);
int scene_frame_read(const char *path, SceneFrame *f);

/* Per-format loaders (scene_load dispatches). */
int scene_load_blender(Scene *s, const char *dir, const SceneOpts *o);
int scene_load_klevr(Scene *s, const char *dir, const SceneOpts *o);
int scene_load_transforms(Scene *s, const char *dir, const SceneOpts *o);

/* Packed per-camera record consumed by kernels/rays.cl (CAM_FLOATS floats each):
 * [0..3] fx fy cx cy, [4..15] c2w 3x4, [16] near [17] far [18] w [19] h,
 * [20] pixel_offset [21] normalize_dirs [22] ray_box [23] unused,
 * the scene box in [24..29] (min xyz, max xyz), [30] ndc [31] ndc_near (kernels/ndc.cl),
 * [32] dist_model (CAM_DIST_*), [33..40] dist[0..7], [41..47] unused. */
#define CAM_FLOATS 48
void scene_pack_cameras(const Scene *s, float *out /* ncam*CAM_FLOATS */);

#endif
