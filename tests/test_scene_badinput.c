/* test_scene_badinput.c - broken datasets, one per row of a table, built in a temp
 * dir: each must make scene_load return CN_EINPUT with a one-line message naming
 * the file and the field (asserted by fragments), never crash; some rows also
 * run `clnerf info` on the broken scene, which must exit 2 with that line.
 * TH_NO_OCLGRIND (no kernels; runs the CLI in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "img/image.h"
#include "scene/scene.h"
#include "th_png.h"
#include "util/util.h"

// --- scene writers -------------------------------------------------------------------------
static void put(const char *dir, const char *name, const char *text) {
    char p[2300];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    char *slash = strrchr(p, '/');
    *slash = 0;
    assert_int_equal(cn_mkdirs(p), 0);
    *slash = '/';
    assert_int_equal(cn_write_atomic(p, text, strlen(text)), 0);
}

static void png(const char *dir, const char *name, int w, int h, int c) {
    char p[2300];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    char *slash = strrchr(p, '/');
    *slash = 0;
    assert_int_equal(cn_mkdirs(p), 0);
    *slash = '/';
    float *px = malloc(sizeof(float) * w * h * c);
    th_fill_uniform(px, (size_t)w * h * c, 5, 0, 1);
    assert_int_equal(img_write_png(p, w, h, c, px), 0);
    free(px);
}

static void garbage(const char *dir, const char *name) {
    char p[2300], junk[200];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    for (int i = 0; i < 200; i++) junk[i] = (char)(i * 131 + 17);
    assert_int_equal(th_write_bytes(p, junk, sizeof junk), 0);
}

#define ID "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]"

/* transforms_train.json with two frames (the second's matrix given), images 4x4 RGBA. */
static void blender2(const char *d, const char *m1) {
    char js[2048];
    snprintf(js, sizeof js,
             "{\"camera_angle_x\": 0.69,\n \"frames\": [\n"
             "  {\"file_path\": \"./train/r_0\", \"transform_matrix\": " ID "},\n"
             "  {\"file_path\": \"./train/r_1\", \"transform_matrix\": %s}]}\n", m1);
    put(d, "transforms_train.json", js);
    png(d, "train/r_0.png", 4, 4, 4);
    png(d, "train/r_1.png", 4, 4, 4);
}

/* metadata.json with 3 frames 8x6; split_ids and quaternion 2 given. */
static void klevr3(const char *d, const char *splits, const char *q2) {
    char js[4096];
    snprintf(js, sizeof js,
             "{\"metadata\": {\"width\": 8, \"height\": 6, \"num_frames\": 3},\n"
             " \"camera\": {\"focal_length\": 35, \"sensor_width\": 32,\n"
             "  \"positions\": [[0, 0, 3], [1, 0, 3], [0, 1, 3]],\n"
             "  \"quaternions\": [[1, 0, 0, 0], [1, 0, 0, 0], %s]},\n"
             " \"scene_boundaries\": {\"min\": [-1, -1, -1], \"max\": [1, 1, 1]},\n"
             " \"split_ids\": %s}\n", q2, splits);
    put(d, "metadata.json", js);
}
#define KSPLITS "{\"train\": [0, 1], \"test\": [2]}"
#define KQ "[1, 0, 0, 0]"

static void klevr_images(const char *d) {
    for (int i = 0; i < 3; i++) {
        char n[32];
        snprintf(n, sizeof n, "rgba_%05d.png", i);
        png(d, n, 8, 6, 4);
    }
}

// --- the cases --------------------------------------------------------------------------------
static void b_malformed(const char *d) {
    put(d, "transforms_train.json", "{\n  \"camera_angle_x\": 0.69,\n    \"frames\": [ }\n");
}
static void b_overflow(const char *d) {
    blender2(d, "[[1, 0, 0, 1e999], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]");
}
static void b_missing_image(const char *d) {
    blender2(d, ID);
    char p[2300];
    snprintf(p, sizeof p, "%s/train/r_1.png", d);
    remove(p);
}
static void b_sizes(const char *d) {
    blender2(d, ID);
    png(d, "train/r_1.png", 6, 4, 4);
}
static void b_nonfinite(const char *d) { blender2(d, "[[1, 0, 0, 1e300], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]"); }
static void b_nonrigid(const char *d) { blender2(d, "[[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]"); }
static void b_reflect(const char *d) { blender2(d, "[[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 0, 1]]"); }
static void b_bottom(const char *d) { blender2(d, "[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 4], [0, 0, 1, 1]]"); }
static void b_no_matrix(const char *d) { blender2(d, "[[1, 0, 0]]"); }
static void b_empty_val(const char *d) {
    blender2(d, ID);
    put(d, "transforms_val.json", "{\"camera_angle_x\": 0.69, \"frames\": []}");
}
static void b_no_angle(const char *d) {
    blender2(d, ID);
    put(d, "transforms_train.json", "{\"frames\": [{\"file_path\": \"./train/r_0\", \"transform_matrix\": " ID "}]}");
}
static void b_garbage(const char *d) {
    blender2(d, ID);
    garbage(d, "train/r_0.png");
}
static void b_huge(const char *d) {
    blender2(d, ID);
    char p[2300];
    snprintf(p, sizeof p, "%s/train/r_0.png", d);
    assert_int_equal(th_png_write_liar(p, 20000, 20000), 0);
}
static void b_downscale(const char *d) { blender2(d, ID); }
static void k_empty(const char *d) { klevr3(d, "{\"train\": [0, 1], \"test\": []}", KQ); }
static void k_unknown(const char *d) { klevr3(d, "{\"train\": [0, 1], \"test\": [2], \"holdout\": [1]}", KQ); }
static void k_outside(const char *d) { klevr3(d, "{\"train\": [0, 7], \"test\": [2]}", KQ); }
static void k_quat(const char *d) { klevr3(d, KSPLITS, "[2, 0, 0, 0]"); }
static void k_missing(const char *d) { klevr3(d, KSPLITS, KQ); }
static void k_garbage(const char *d) {
    klevr3(d, KSPLITS, KQ);
    klevr_images(d);
    garbage(d, "rgba_00001.png");
}
static void k_size(const char *d) {
    klevr3(d, KSPLITS, KQ);
    klevr_images(d);
    png(d, "rgba_00002.png", 4, 4, 4);
}
static void k_depth(const char *d) {
    klevr3(d, KSPLITS, KQ);
    klevr_images(d);
    garbage(d, "depth_00000.tiff");
}
static void k_positions(const char *d) {
    put(d, "metadata.json",
        "{\"metadata\": {\"width\": 8, \"height\": 6},\n \"camera\": {\"focal_length\": 35, \"sensor_width\": 32,\n"
        "  \"positions\": [[0, 0, 3], [1, 0]], \"quaternions\": [[1, 0, 0, 0], [1, 0, 0, 0]]},\n"
        " \"scene_boundaries\": {\"min\": [-1, -1, -1], \"max\": [1, 1, 1]},\n \"split_ids\": {\"train\": [0, 1], \"test\": [0]}}");
}
static void k_box(const char *d) {
    put(d, "metadata.json",
        "{\"metadata\": {\"width\": 8, \"height\": 6},\n \"camera\": {\"focal_length\": 35, \"sensor_width\": 32,\n"
        "  \"positions\": [[0, 0, 3]], \"quaternions\": [[1, 0, 0, 0]]},\n"
        " \"scene_boundaries\": {\"min\": [-1, -1, 1], \"max\": [1, 1, 1]},\n \"split_ids\": {\"train\": [0], \"test\": [0]}}");
}
static void k_toplevel(const char *d) { put(d, "metadata.json", "[1, 2, 3]\n"); }
static void t_nofocal(const char *d) {
    put(d, "transforms.json", "{\"w\": 4, \"h\": 4, \"frames\": [{\"file_path\": \"a.png\", \"transform_matrix\": " ID "}]}");
    png(d, "a.png", 4, 4, 3);
}
static void t_nomatch(const char *d) {
    put(d, "transforms.json",
        "{\"fl_x\": 5, \"frames\": [{\"file_path\": \"a.png\", \"transform_matrix\": " ID "}],\n"
        " \"train_filenames\": [\"a.png\"], \"test_filenames\": [\"nope.png\"]}");
    png(d, "a.png", 4, 4, 3);
}
static void t_missing(const char *d) {
    put(d, "transforms.json", "{\"fl_x\": 5, \"frames\": [{\"file_path\": \"images/gone\", \"transform_matrix\": " ID "}]}");
}
static void n_noformat(const char *d) { put(d, "README.txt", "not a dataset\n"); }
static void n_nothing(const char *d) { (void)d; }

typedef struct {
    const char *name;
    void (*build)(const char *dir);
    const char *sub;          /* what scene_load gets: "" = the dir, else dir/sub */
    int load_images, downscale;
    const char *dataset_type;
    const char *frag[3];      /* message fragments */
    const char *cli;          /* NULL: no CLI check; else extra `clnerf info` arguments */
} BadCase;

static const BadCase cases[] = {
    {"malformed JSON", b_malformed, "", 0, 1, NULL,
     {"transforms_train.json: malformed JSON at line 3 column 17", NULL}, ""},
    {"number overflow", b_overflow, "", 0, 1, NULL, {"transforms_train.json: malformed JSON at line 4 column 67", NULL}, NULL},
    {"missing image", b_missing_image, "", 0, 1, NULL, {"train/r_1.png", "not found"}, ""},
    {"differing sizes", b_sizes, "", 0, 1, NULL, {"r_1.png: image is 6x4 but r_0.png is 4x4", NULL}, ""},
    {"non-finite pose", b_nonfinite, "", 0, 1, NULL,
     {"transforms_train.json: frames[1].transform_matrix", "beyond single precision"}, ""},
    {"non-rigid pose", b_nonrigid, "", 0, 1, NULL,
     {"transforms_train.json: frames[1].transform_matrix", "not orthonormal"}, ""},
    {"reflection", b_reflect, "", 0, 1, NULL, {"frames[1].transform_matrix", "determinant -1"}, NULL},
    {"bottom row", b_bottom, "", 0, 1, NULL, {"frames[1].transform_matrix", "bottom row"}, NULL},
    {"bad matrix", b_no_matrix, "", 0, 1, NULL, {"frames[1].transform_matrix: expected a 4x4", NULL}, NULL},
    {"empty split (blender)", b_empty_val, "", 0, 1, NULL, {"transforms_val.json: frames: the val split is empty", NULL}, NULL},
    {"missing field", b_no_angle, "", 0, 1, NULL, {"transforms_train.json: camera_angle_x: missing", NULL}, NULL},
    {"garbage image (probe)", b_garbage, "", 0, 1, NULL, {"train/r_0.png: cannot read image", NULL}, ""},
    {"garbage image (decode)", b_garbage, "", 1, 1, NULL, {"train/r_0.png: cannot read image", NULL}, NULL},
    {"absurd dimensions", b_huge, "", 0, 1, NULL, {"r_0.png: image size 20000x20000 is outside", NULL}, ""},
    {"downscale not divisible", b_downscale, "", 0, 3, NULL, {"r_0.png: downscale", "not divisible by 3"}, "--downscale 3"},
    {"empty split (klevr)", k_empty, "", 0, 1, NULL, {"metadata.json: split_ids.test: the split is empty", NULL}, NULL},
    {"unknown split", k_unknown, "", 0, 1, NULL, {"metadata.json: split_ids.holdout: unknown split", NULL}, ""},
    {"split id outside", k_outside, "", 0, 1, NULL,
     {"metadata.json: split_ids.train[1]: frame id 7 is outside the frame list 0..2", NULL}, ""},
    {"non-unit quaternion", k_quat, "", 0, 1, NULL, {"metadata.json: camera.quaternions[2]", "not a unit quaternion"}, NULL},
    {"klevr missing image", k_missing, "", 1, 1, NULL, {"rgba_00000.png: image file not found", NULL}, "--images"},
    {"klevr garbage image", k_garbage, "", 1, 1, NULL, {"rgba_00001.png: cannot read image", NULL}, "--images"},
    {"klevr image size", k_size, "", 1, 1, NULL, {"rgba_00002.png: image is 4x4, the cameras say 8x6", NULL}, NULL},
    {"klevr garbage depth", k_depth, "", 1, 1, NULL, {"depth_00000.tiff: cannot read image", NULL}, NULL},
    {"klevr positions", k_positions, "", 0, 1, NULL, {"metadata.json: camera.positions[1]: expected an array of 3", NULL}, NULL},
    {"klevr box", k_box, "", 0, 1, NULL, {"metadata.json: scene_boundaries: max[2]", NULL}, NULL},
    {"klevr top level", k_toplevel, "", 0, 1, NULL, {"metadata.json: the top level is not a JSON object", NULL}, NULL},
    {"transforms no focal", t_nofocal, "", 0, 1, NULL, {"transforms.json: frames[0]: no focal length", NULL}, NULL},
    {"transforms no match", t_nomatch, "", 0, 1, NULL, {"transforms.json: test_filenames[0]: 'nope.png' matches no frame", NULL}, NULL},
    {"transforms missing image", t_missing, "", 0, 1, NULL, {"images/gone.png: image file not found", NULL}, NULL},
    {"no recognised format", n_noformat, "", 0, 1, NULL, {"no dataset found", NULL}, ""},
    {"a file, not a directory", n_noformat, "README.txt", 0, 1, NULL, {"README.txt: is a file, not a dataset directory", NULL}, ""},
    {"no such directory", n_nothing, "no/such/dir", 0, 1, NULL, {"no/such/dir: no such directory", NULL}, NULL},
    {"unknown dataset_type", n_noformat, "", 0, 1, "phototourism", {"dataset_type: unknown 'phototourism'", NULL}, NULL},
};
#define NCASES ((int)(sizeof cases / sizeof *cases))

static void run_case(int i, const BadCase *bc) {
    char dir[2048], path[2300];
    snprintf(dir, sizeof dir, "%s/bad%02d", th_tmpdir(), i);
    assert_int_equal(cn_mkdirs(dir), 0);
    bc->build(dir);
    if (bc->sub[0]) snprintf(path, sizeof path, "%s/%s", dir, bc->sub);
    else snprintf(path, sizeof path, "%s", dir);
    SceneOpts o;
    scene_opts_default(&o);
    o.load_images = bc->load_images;
    o.downscale = bc->downscale;
    o.dataset_type = bc->dataset_type;
    Scene s;
    cn_errclear();
    int rc = scene_load(&s, path, &o);
    if (rc == 0) { scene_free(&s); fail_msg("case '%s': loaded without error", bc->name); }
    const char *m = cn_errmsg();
    print_message("%-26s -> %s\n", bc->name, m);
    if (rc != CN_EINPUT) fail_msg("case '%s': rc %d, want CN_EINPUT (%s)", bc->name, rc, m);
    if (strchr(m, '\n')) fail_msg("case '%s': message is not one line: %s", bc->name, m);
    for (int k = 0; k < 3 && bc->frag[k]; k++)
        if (!strstr(m, bc->frag[k])) fail_msg("case '%s': message lacks '%s': %s", bc->name, bc->frag[k], m);
    assert_int_equal(s.ncam, 0); /* freed on error */
    assert_null(s.cams);
    if (!bc->cli) return;
    char args[4800];
    static char out[1 << 14];
    snprintf(args, sizeof args, "info --data '%s' %s", path, bc->cli);
    int crc = th_run_cli(args, out, sizeof out);
    if (crc != 2) fail_msg("case '%s': clnerf info exited %d, want 2: %s", bc->name, crc, out);
    if (!strstr(out, bc->frag[0])) fail_msg("case '%s': clnerf info output lacks '%s': %s", bc->name, bc->frag[0], out);
}

static void test_bad_inputs(void **state) {
    (void)state;
    for (int i = 0; i < NCASES; i++) run_case(i, &cases[i]);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bad_inputs),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
