/* colmap.h - the COLMAP sparse-model loader (cameras, images, points3D in the
 * binary .bin or the text .txt format of colmap doc/format.rst). Conventions:
 * ../shared/docs/nerf-reference.md §7 "COLMAP models". */
#ifndef CLNERF_COLMAP_H
#define CLNERF_COLMAP_H

#include <stddef.h>

#include "scene.h"

/* The model folder under dir: dir/sparse/0, dir/colmap/sparse/0, or dir/sparse
 * itself, the first that holds cameras.bin or cameras.txt, written into out (n
 * bytes) and returned; NULL when there is none. */
const char *colmap_model_dir(const char *dir, char *out, size_t n);

/* Loads the COLMAP model under dir (colmap_model_dir) with its images in
 * dir/images/NAME. Returns 0, or CN_EINPUT with a one-line error naming the file
 * and the record or line. */
int scene_load_colmap(Scene *s, const char *dir, const SceneOpts *o);

/* The sparse points of the COLMAP model under dir (colmap_model_dir), in COLMAP's world (which
 * is the scene's dataset world), with their colours, in POINT3D_ID order: *xyz n*3, *rgb n*3
 * (malloc'd; the caller frees). 0, or CN_EINPUT naming the file and record. */
int colmap_read_points(const char *dir, float **xyz, unsigned char **rgb, int *n);

#endif
