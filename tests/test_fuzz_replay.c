/* test_fuzz_replay.c - replays every committed fuzz input (tests/fuzz/corpus/<target>/
 * and tests/fuzz/regressions/<target>/) through the same entry points the libFuzzer
 * targets call, without libFuzzer: the target files are included here with
 * FUZZ_REPLAY defined. A target aborts on a broken property (a failure without a
 * message, a round trip that changes a value); under `make test SANITIZE=1` the
 * replay also runs under ASan/UBSan. No OpenCL device is used. */
#define _POSIX_C_SOURCE 200809L
#define FUZZ_REPLAY 1
#include <dirent.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"

#include "fuzz/fuzz_checkpoint.c"
#include "fuzz/fuzz_config.c"
#include "fuzz/fuzz_image.c"
#include "fuzz/fuzz_ply.c"
#include "fuzz/fuzz_safetensors.c"
#include "fuzz/fuzz_scene_blender.c"
#include "fuzz/fuzz_scene_klevr.c"
#include "fuzz/fuzz_scene_transforms.c"
#include "fuzz/fuzz_view_request.c"

typedef int (*FuzzFn)(const uint8_t *d, size_t n);

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

/* Runs fn on every file of dir (sorted); returns how many, -1 when dir is absent. */
static int replay_dir(const char *dir, FuzzFn fn) {
    DIR *d = opendir(dir);
    if (!d) return -1;
    char **names = NULL;
    int n = 0, cap = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.') continue;
        if (n == cap) {
            cap = cap ? 2 * cap : 64;
            names = realloc(names, (size_t)cap * sizeof *names);
        }
        names[n++] = strdup(e->d_name);
    }
    closedir(d);
    if (n > 1) qsort(names, (size_t)n, sizeof *names, cmp_str);
    int done = 0;
    for (int i = 0; i < n; i++) {
        char path[1024];
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        size_t len = 0;
        char *buf = cn_read_file(path, &len);
        if (!buf) {
            cn_errclear();
            continue; /* a sub-directory */
        }
        if (getenv("FUZZ_VERBOSE")) fprintf(stderr, "-- %s\n", path);
        fn((const uint8_t *)buf, len);
        free(buf);
        done++;
    }
    for (int i = 0; i < n; i++) free(names[i]);
    free(names);
    return done;
}

static void replay(const char *target, FuzzFn fn) {
    char dir[512];
    snprintf(dir, sizeof dir, "tests/fuzz/corpus/%s", target);
    int nc = replay_dir(dir, fn);
    snprintf(dir, sizeof dir, "tests/fuzz/regressions/%s", target);
    int nr = replay_dir(dir, fn);
    print_message("%s: %d corpus inputs, %d regression inputs replayed\n", target, nc, nr < 0 ? 0 : nr);
    if (nc <= 0) fail_msg("tests/fuzz/corpus/%s is missing or empty", target);
}

#define REPLAY_TEST(t) \
    static void test_##t(void **state) { (void)state; replay(#t, t); }
REPLAY_TEST(fuzz_scene_blender)
REPLAY_TEST(fuzz_scene_klevr)
REPLAY_TEST(fuzz_scene_transforms)
REPLAY_TEST(fuzz_config)
REPLAY_TEST(fuzz_safetensors)
REPLAY_TEST(fuzz_checkpoint)
REPLAY_TEST(fuzz_image)
REPLAY_TEST(fuzz_view_request)
REPLAY_TEST(fuzz_ply)

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fuzz_scene_blender),
        cmocka_unit_test(test_fuzz_scene_klevr),
        cmocka_unit_test(test_fuzz_scene_transforms),
        cmocka_unit_test(test_fuzz_config),
        cmocka_unit_test(test_fuzz_safetensors),
        cmocka_unit_test(test_fuzz_checkpoint),
        cmocka_unit_test(test_fuzz_image),
        cmocka_unit_test(test_fuzz_view_request),
        cmocka_unit_test(test_fuzz_ply),
    };
    return cmocka_run_group_tests_name("fuzz_replay", tests, NULL, NULL);
}
