/* fuzz_scene_klevr.c - libFuzzer target: the klevr scene loader on an arbitrary
 * metadata.json (fixture images beside it; see fuzz_scene.h). */
#include "fuzz_scene.h"

static char fz_klevr_dir[1024];

static int fuzz_scene_klevr(const uint8_t *d, size_t n) {
    if (!fz_klevr_dir[0]) {
        fz_subdir("scene_klevr", fz_klevr_dir, sizeof fz_klevr_dir);
        fz_scene_fixture(fz_klevr_dir, "klevr");
    }
    return fz_scene_run(fz_klevr_dir, "metadata.json", "klevr", d, n);
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_scene_klevr(d, n); }
#endif
