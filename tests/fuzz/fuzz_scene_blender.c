/* fuzz_scene_blender.c - libFuzzer target: the blender scene loader on an arbitrary
 * transforms_train.json (fixture images beside it; see fuzz_scene.h). */
#include "fuzz_scene.h"

static char fz_blender_dir[1024];

static int fuzz_scene_blender(const uint8_t *d, size_t n) {
    if (!fz_blender_dir[0]) {
        fz_subdir("scene_blender", fz_blender_dir, sizeof fz_blender_dir);
        fz_scene_fixture(fz_blender_dir, "blender");
    }
    return fz_scene_run(fz_blender_dir, "transforms_train.json", "blender", d, n);
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_scene_blender(d, n); }
#endif
