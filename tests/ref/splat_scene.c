/* splat_scene.c - see splat_scene.h. */
#include "splat_scene.h"

#include <math.h>
#include <string.h>

#include "harness.h"
#include "util/util.h"

static void normalize3(float *v) {
    float l = sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int k = 0; k < 3; k++) v[k] /= l;
}

void splat_scene_axes(const float eye[3], const float at[3], float x[3], float y[3], float z[3]) {
    float up[3] = {0, 0, 1};
    for (int k = 0; k < 3; k++) z[k] = at[k] - eye[k];
    normalize3(z);
    x[0] = z[1] * up[2] - z[2] * up[1]; x[1] = z[2] * up[0] - z[0] * up[2]; x[2] = z[0] * up[1] - z[1] * up[0];
    normalize3(x);
    y[0] = z[1] * x[2] - z[2] * x[1]; y[1] = z[2] * x[0] - z[0] * x[2]; y[2] = z[0] * x[1] - z[1] * x[0];
}

void splat_scene_look_at(SplatCamera *cam, const float eye[3], const float at[3], int w, int h, float fx, float fy,
                         float cx, float cy) {
    float x[3], y[3], z[3];
    splat_scene_axes(eye, at, x, y, z);
    const float *rows[3] = {x, y, z};
    memset(cam, 0, sizeof *cam);
    cam->w = w; cam->h = h;
    cam->fx = fx; cam->fy = fy; cam->cx = cx; cam->cy = cy;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) cam->w2c[4 * i + j] = rows[i][j];
        cam->w2c[4 * i + 3] = -(rows[i][0] * eye[0] + rows[i][1] * eye[1] + rows[i][2] * eye[2]);
    }
}

void splat_scene_view_point(const float eye[3], const float at[3], float *p, float d, float ox, float oy) {
    float x[3], y[3], z[3];
    splat_scene_axes(eye, at, x, y, z);
    for (int k = 0; k < 3; k++) p[k] = eye[k] + d * (z[k] + ox * x[k] + oy * y[k]);
}

float splat_scene_uniform(uint32_t seed, uint32_t stream, uint32_t i, float lo, float hi) {
    return lo + (hi - lo) * cn_rng_uniform(seed, stream, i);
}

SplatRaster *splat_scene_raster(void) {
    static SplatRaster r;
    static int ready;
    if (!ready) {
        if (splat_raster_init(&r, th_cl()) != 0) {
            cn_report();
            fail_msg("splat_raster_init failed");
        }
        ready = 1;
    }
    return &r;
}
