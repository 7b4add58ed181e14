/* splat_model.h - a set of Gaussians behind the Model interface (src/model/model.h), so that
 * render, eval, paths, poses alone and the viewer take splats as they take a trained run: the
 * model renders whole views (Model.render_view) through the rasterizer (raster.h).
 *
 * Worlds: a .ply is in its dataset's own world, as the reference trains it: COLMAP's world for
 * COLMAP scenes, the c2w of transforms*.json as written (Blender, nerfstudio, instant-ngp,
 * `clnerf prepare`), KLEVR's metadata world, LLFF's load_llff world. clnerf's cameras keep that
 * pose (Camera.c2w_orig, OpenGL camera axes: x right, y up, looking down -z); the rasterizer
 * takes the reference's OpenCV axes (x right, y down, looking down +z), so the camera's y and z
 * axes are negated: w2c = diag(1, -1, -1) R^T [I | -o]. */
#ifndef CLNERF_SPLAT_MODEL_H
#define CLNERF_SPLAT_MODEL_H

#include "../model/model.h"
#include "../train/train.h"
#include "splat.h"

/* The rasterizer's camera for a clnerf camera (its c2w_orig and intrinsics; pinhole: a lens's
 * distortion is not applied, as the reference rasterizes undistorted images). */
void splat_camera_from(const Camera *cm, SplatCamera *sc);

/* A model over a set (uploaded; the caller may free s afterwards). bg: the background colour.
 * NULL with an error recorded and its code in *rc (CN_EINPUT: more Gaussians than the device
 * holds; CN_ERUNTIME: the kernels). `name` names the set in messages (its file). */
Model *splat_model_create(Clx *c, const Splats *s, const float bg[3], const char *name, int *rc);
/* Seconds per stage of the model's last view (raster.h). */
struct SplatTiming;
const struct SplatTiming *splat_model_timing(const Model *m);

/* Opens a .ply as a run: r->model renders it, r->scene holds the cameras of src (a --data DIR or
 * a --poses FILE; neither: no camera, for a camera path file), r->dir the .ply's path without
 * ".ply". bg: "auto" (white for Blender scenes, whose images are composited on white, else
 * black), "white", "black" or "R,G,B" in [0, 1]. Returns 0 or an error code (recorded). */
int splat_run_open(Run *r, const char *ply, const RunSource *src, const char *device, int images_mask, const char *bg);

#endif
