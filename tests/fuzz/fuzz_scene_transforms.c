/* fuzz_scene_transforms.c - libFuzzer target: the transforms scene loader on an arbitrary
 * transforms.json (fixture images beside it; see fuzz_scene.h). */
#include "fuzz_scene.h"

static char fz_transforms_dir[1024];

static int fuzz_scene_transforms(const uint8_t *d, size_t n) {
    if (!fz_transforms_dir[0]) {
        fz_subdir("scene_transforms", fz_transforms_dir, sizeof fz_transforms_dir);
        fz_scene_fixture(fz_transforms_dir, "transforms");
    }
    return fz_scene_run(fz_transforms_dir, "transforms.json", "transforms", d, n);
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_scene_transforms(d, n); }
#endif
