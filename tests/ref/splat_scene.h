/* splat_scene.h - the cameras and points the splat tests place their scenes with (OpenCV axes:
 * z forward, x right, y down; world up +z). Shared by test_splat_raster and test_splat_backward. */
#ifndef CLNERF_SPLAT_SCENE_H
#define CLNERF_SPLAT_SCENE_H

#include <stdint.h>

#include "splat/raster.h"
#include "splat/splat.h"

/* The camera axes of an eye looking at `at`: rows of the world-to-camera rotation. */
void splat_scene_axes(const float eye[3], const float at[3], float x[3], float y[3], float z[3]);
/* A pinhole camera at eye looking at `at`. */
void splat_scene_look_at(SplatCamera *cam, const float eye[3], const float at[3], int w, int h, float fx, float fy,
                         float cx, float cy);
/* The point at view depth d along that camera's axis, offset laterally by (ox, oy) in units of d. */
void splat_scene_view_point(const float eye[3], const float at[3], float *p, float d, float ox, float oy);
/* One rasterizer per test process on the device under test (th_cl()), built at the first call;
 * a failure fails the test. */
SplatRaster *splat_scene_raster(void);
/* Uniform in [lo, hi) from the counter-based RNG. */
float splat_scene_uniform(uint32_t seed, uint32_t stream, uint32_t i, float lo, float hi);

#endif
