/* scene_int.h - what the per-format loaders share (scene.c): JSON reading with
 * errors that name the file and the field, pose validation, the camera list, and
 * scene_finish (downscale, normalised poses, image decoding) that every loader
 * ends with. Not for use outside src/scene/. */
#ifndef CLNERF_SCENE_INT_H
#define CLNERF_SCENE_INT_H

#include <jansson.h>

#include "../img/image.h"
#include "scene.h"

// --- JSON ----------------------------------------------------------------------
/* Loads a JSON file; NULL with CN_EINPUT recorded ("PATH: malformed JSON at line L
 * column C: ...", "PATH: file not found"). */
json_t *sj_load(const char *path);
/* The member `key` of object `obj` as a finite number. Missing: returns 1 and leaves
 * *out untouched when !required, else CN_EINPUT naming "file: ctx.key". Returns 0 when set. */
int sj_num(const json_t *obj, const char *key, double *out, int required, const char *file, const char *ctx);
/* v as an array of n finite numbers. */
int sj_vec(const json_t *v, double *out, int n, const char *file, const char *field);
/* v as a 4x4 (row-major) or 3x4 matrix of finite numbers; a 3x4 gets [0 0 0 1]. */
int sj_mat4(const json_t *v, double out[16], const char *file, const char *field);

// --- the scene -------------------------------------------------------------------
/* Zeroes s and sets what every loader starts from: format, dir, source (the file read,
 * or dir), white_bkgd from o, the ray conventions given, no world normalisation,
 * aabb_scale 1, and nerf-pytorch's Blender defaults near 2, far 6, box [-1.5, 1.5]^3
 * (SCENE_BOUNDS_FIXED), which a loader overrides where its format says otherwise. */
void scene_init(Scene *s, const char *format, const char *dir, const char *source, const SceneOpts *o,
                int pixel_offset, int normalize_dirs, int ray_box);

// --- cameras -------------------------------------------------------------------
/* Appends a zeroed camera (split and frame set) and returns it. */
Camera *scene_add_camera(Scene *s, int split, int frame);
/* Sets c->file (and c->name, the base name) from dir and a relative path. */
void scene_set_file(Camera *c, const char *dir, const char *rel);
/* Finite, rigid (R orthonormal within 1e-3, det +1), bottom row 0 0 0 1, and
 * representable in float. Returns 0 or CN_EINPUT "file: field: ...". */
int scene_check_pose(const double c2w[16], const char *file, const char *field);
/* Bounds from the box [bmin, bmax] seen from o: near = entry distance of the nearest
 * box point (>= near_min), far = distance to the farthest corner. */
void scene_box_bounds(const float o[3], const float bmin[3], const float bmax[3], float near_min,
                      float *near, float *far);

/* Shared end of every loader: o->frame adopted (the run's world), per-camera bounds
 * (scene_camera_bounds), no_image marks (o->images_optional), consistent sizes, --downscale (divisible sizes,
 * fx fy cx cy divided), normalised c2w from c2w_orig and norm_scale/offset, split
 * counts (an empty train split is an error), and the images when o->load_images.
 * use_alpha: composite RGBA onto white/black per s->white_bkgd (Blender, transforms);
 * 0: RGB as stored (KLEVR). Alpha is kept in Camera.alpha either way. */
int scene_finish(Scene *s, const SceneOpts *o, int use_alpha);
/* Per-camera near/far from s->bounds (SCENE_BOUNDS_*), the box and the normalisation;
 * s->near/far become their min/max (FIXED: every camera gets s->near/far). */
void scene_camera_bounds(Scene *s);
/* The loaders behind scene_load and scene_load_poses: dir holds the images, path/file
 * the pose file (NULL: the format's usual files in dir); `split` is where the frames
 * of a single file go when it assigns none. */
int klevr_load(Scene *s, const char *dir, const char *path, const SceneOpts *o);
int blender_load(Scene *s, const char *dir, const char *file, int split, const SceneOpts *o);
int transforms_load(Scene *s, const char *dir, const char *file, int split, const SceneOpts *o);
/* Should the images of split `split` be decoded? */
int scene_wants_images(const SceneOpts *o, int split);
/* Reads a depth image for camera c (file at full resolution, then box-averaged by
 * factor): 1 when the file is absent (nothing read), 0 with *out filled (c->w x c->h),
 * or CN_EINPUT naming the file. */
int scene_read_depth(const char *path, const Camera *c, int factor, Image *out);

#endif
