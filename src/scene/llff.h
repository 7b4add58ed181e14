/* llff.h - the LLFF loader (poses_bounds.npy + images/ or images_K/) as nerf-pytorch's
 * load_llff.py reads it, for forward-facing captures with NDC rays. Conventions:
 * ../shared/docs/nerf-reference.md §7 "LLFF". */
#ifndef CLNERF_LLFF_H
#define CLNERF_LLFF_H

#include <stddef.h>

#include "scene.h"

/* Loads dir/poses_bounds.npy with its images (o->downscale K > 1: dir/images_K/ when it
 * exists, else dir/images/ area-filtered by K). Returns 0, or CN_EINPUT with a one-line
 * error naming the file and what is wrong. */
int scene_load_llff(Scene *s, const char *dir, const SceneOpts *o);

/* The .npy reader behind it: a 2-D little-endian float64 ('<f8') or float32 ('<f4')
 * C-order array, format version 1.0, 2.0 or 3.0. On success *data holds rows x cols
 * doubles (free it) and 0 is returned; else CN_EINPUT "path: what is wrong". */
int llff_read_npy(const char *path, double **data, int *rows, int *cols);

#endif
