/* fuzz_scene.h - the scene-loader fuzzing shared by fuzz_scene_{blender,klevr,
 * transforms}.c: one fixture directory per format with small real images (the
 * names the seeds refer to), the input written as the format's JSON file, then
 * scene_load forced to that format at downscale 1 and, when that loads, 2. */
#ifndef CLNERF_FUZZ_SCENE_H
#define CLNERF_FUZZ_SCENE_H

#include "fuzz_common.h"
#include "scene/scene.h"

/* Fixture images of every kind the loaders meet: RGBA, RGB, grey, grey+alpha,
 * a size that differs, float EXR/TIFF (depth), JPEG. */
static inline void fz_scene_fixture(const char *dir, const char *format) {
    char sub[1024];
    if (!strcmp(format, "blender")) {
        for (int i = 0; i < 3; i++) {
            char nm[32];
            snprintf(nm, sizeof nm, "r_%d.png", i);
            fz_image(dir, nm, 4, 4, 4, 0);
        }
        fz_image(dir, "r_3.png", 8, 8, 4, 0);
        fz_image(dir, "grey.png", 4, 4, 1, 0);
        fz_image(dir, "rgb.jpg", 4, 4, 3, 0);
    } else if (!strcmp(format, "klevr")) {
        for (int i = 0; i < 4; i++) {
            char nm[32];
            snprintf(nm, sizeof nm, "rgba_%05d.png", i);
            fz_image(dir, nm, 4, 4, 4, 0);
        }
        fz_image(dir, "00004.png", 4, 4, 3, 0);
        fz_image(dir, "rgba_00005.png", 8, 8, 4, 0);
        fz_image(dir, "rgba_00006.png", 4, 4, 4, 0);
        fz_image(dir, "depth_00000.tiff", 4, 4, 1, 1);
        fz_image(dir, "depth_00006.tiff", 2, 2, 1, 1);
    } else {
        snprintf(sub, sizeof sub, "%s/images", dir);
        if (cn_mkdirs(sub) != 0) abort();
        for (int i = 0; i < 3; i++) {
            char nm[32];
            snprintf(nm, sizeof nm, "f_%d.png", i);
            fz_image(sub, nm, 4, 4, 4, 0);
        }
        fz_image(sub, "f_3.jpg", 4, 4, 3, 0);
        fz_image(sub, "f_4.exr", 4, 4, 3, 1);
        fz_image(sub, "f_5.tif", 4, 4, 2, 1);
    }
}

/* One input: dir/jsonname := d, then load. Always returns 0 (libFuzzer's contract). */
static inline int fz_scene_run(const char *dir, const char *jsonname, const char *format, const uint8_t *d, size_t n) {
    fz_write_in(dir, jsonname, d, n);
    for (int f = 1; f <= 2; f++) {
        SceneOpts o;
        scene_opts_default(&o);
        o.dataset_type = format;
        o.downscale = f;
        o.white_bkgd = (int)(n & 1);
        Scene s;
        int rc = scene_load(&s, dir, &o);
        fz_note(format, rc);
        if (rc == 0) {
            /* what the trainer does next with a loaded scene */
            float *cams = cn_malloc((size_t)s.ncam * CAM_FLOATS * sizeof(float));
            scene_pack_cameras(&s, cams);
            free(cams);
        } else if (rc != CN_EINPUT || !cn_errmsg()[0]) {
            fprintf(stderr, "fuzz: scene_load returned %d with message '%s' (want CN_EINPUT with a message)\n", rc,
                    cn_errmsg());
            abort();
        }
        scene_free(&s);
        cn_errclear();
        if (rc) break;
    }
    return 0;
}

#endif
