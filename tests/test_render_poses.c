/* test_render_poses.c - novel views from poses alone (the seed report's task, issue 18):
 * `clnerf render --data DIR` where DIR holds only a pose file (the real KLEVR
 * metadata.json: 200 test poses; a Blender transforms_test.json), a Blender scene whose
 * test images were removed, `--poses FILE` (metadata.json, transforms_test.json, the
 * JSON of `clnerf info --cameras`). Checked: names, sizes and count of the written views;
 * renders equal to those made with the images present, byte for byte; the run's world
 * (RUN/scene.json) wins over the pose file's box (with a note); `clnerf eval` names the
 * missing ground truth (exit 2) and `--partial` scores the rest; bad pose files.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <jansson.h>

#include "harness.h"
#include "img/image.h"
#include "util/util.h"

static char out[1 << 17];
static char syn_k[700], syn_b[700], run_k[700], run_kv[700], run_b[700], meta_shared[700];

#define run(...) th_run_clif(out, sizeof out, __VA_ARGS__)
/* a tiny vanilla model: rendering 200 views takes seconds */
#define TINY "--netdepth 2 --netwidth 16 --netdepth_fine 2 --netwidth_fine 16 --skips [] --N_samples 8 " \
             "--N_importance 0 --N_rand 256 --i_print 1000"
#define NGP "--model ngp --N_rand 512 --i_print 1000"

#define sh th_sh

static int setup(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    snprintf(syn_k, sizeof syn_k, "%s/syn_klevr", t);
    snprintf(syn_b, sizeof syn_b, "%s/syn_blender", t);
    snprintf(run_k, sizeof run_k, "%s/run_klevr", t);
    snprintf(run_kv, sizeof run_kv, "%s/run_klevr_vanilla", t);
    snprintf(run_b, sizeof run_b, "%s/run_blender", t);
    const char *m = th_shared("klevr/metadata.json");
    if (!m) {
        if (th_is_ci()) { print_error("../shared/data/klevr/metadata.json is missing (required under CI)\n"); return -1; }
        meta_shared[0] = 0;
        return 0; /* the tests skip */
    }
    snprintf(meta_shared, sizeof meta_shared, "%s", m);
    /* the synth scene at the real KLEVR poses (301 frames, 16 px), and a small Blender one */
    if (run("synth --out %s --cameras %s --size 16 --supersample 1 --quiet", syn_k, meta_shared)) return -1;
    if (run("synth --out %s --format blender --size 16 --views 20 --supersample 1 --quiet", syn_b)) return -1;
    if (run("train --data %s --out %s " NGP " --iters 6", syn_k, run_k)) return -1;
    if (run("train --data %s --out %s " TINY " --iters 4", syn_k, run_kv)) return -1;
    if (run("train --data %s --out %s " NGP " --iters 6", syn_b, run_b)) return -1;
    return 0;
}

#define NEED_SHARED()                                                                 \
    do {                                                                              \
        if (!meta_shared[0]) {                                                        \
            print_message("SKIP: ../shared/data/klevr/metadata.json not found\n");   \
            skip();                                                                   \
        }                                                                             \
    } while (0)

/* A fresh directory under the test's tmp dir holding copies of the given files. */
static const char *pose_dir(const char *name, const char *file1, const char *file2, char *dir, size_t n) {
    snprintf(dir, n, "%s/%s", th_tmpdir(), name);
    if (sh("rm -rf '%s' && mkdir -p '%s'", dir, dir)) fail_msg("mkdir %s", dir);
    if (file1 && sh("cp '%s' '%s/'", file1, dir)) fail_msg("cp %s", file1);
    if (file2 && sh("cp '%s' '%s/'", file2, dir)) fail_msg("cp %s", file2);
    return dir;
}

/* The test ids of a KLEVR metadata.json. */
static int test_ids(const char *meta, int *ids, int cap) {
    json_error_t e;
    json_t *j = json_load_file(meta, 0, &e);
    if (!j) fail_msg("%s: %s", meta, e.text);
    json_t *a = json_object_get(json_object_get(j, "split_ids"), "test");
    int n = 0;
    for (size_t i = 0; i < json_array_size(a) && n < cap; i++) ids[n++] = (int)json_integer_value(json_array_get(a, i));
    json_decref(j);
    return n;
}

static int count_files(const char *dir, const char *suffix) {
    DIR *d = opendir(dir);
    if (!d) fail_msg("cannot open %s", dir);
    int n = 0;
    struct dirent *e;
    size_t ls = strlen(suffix);
    while ((e = readdir(d)) != NULL) {
        size_t l = strlen(e->d_name);
        if (l > ls && !strcmp(e->d_name + l - ls, suffix)) n++;
    }
    closedir(d);
    return n;
}

/* Every file of a (sheets aside) equals b's of the same name; returns how many. */
static int same_renders(const char *a, const char *b) {
    DIR *d = opendir(a);
    if (!d) fail_msg("cannot open %s", a);
    struct dirent *e;
    int n = 0;
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.' || strstr(e->d_name, "_sheet.png")) continue;
        char pa[2048], pb[2048];
        size_t na, nb;
        char *x = cn_read_file(cn_path_join(pa, sizeof pa, a, e->d_name), &na);
        char *y = cn_read_file(cn_path_join(pb, sizeof pb, b, e->d_name), &nb);
        if (!x || !y) fail_msg("%s or %s is missing", pa, pb);
        if (na != nb || memcmp(x, y, na)) fail_msg("%s differs from %s", pb, pa);
        free(x);
        free(y);
        n++;
    }
    closedir(d);
    return n;
}

static void probe(const char *dir, const char *name, int w, int h) {
    char p[2048];
    int iw, ih, ic;
    if (img_probe(cn_path_join(p, sizeof p, dir, name), &iw, &ih, &ic)) fail_msg("%s: %s", p, cn_errmsg());
    if (iw != w || ih != h) fail_msg("%s is %dx%d, expected %dx%d", p, iw, ih, w, h);
}

// ---------------------------------------------------------------------------
// the seed's task: the real KLEVR metadata.json alone

static void test_klevr_metadata_alone(void **state) {
    (void)state;
    NEED_SHARED();
    char pd[800], ro[800];
    pose_dir("klevr_poses", meta_shared, NULL, pd, sizeof pd);
    snprintf(ro, sizeof ro, "%s/seed_task", th_tmpdir());
    /* 256 px poses at --downscale 16: 16 px views, as the run was trained */
    assert_int_equal(run("render --run %s --data %s --split test --downscale 16 --out %s", run_kv, pd, ro), 0);
    assert_non_null(strstr(out, "200 of the 200 test views have no ground-truth image"));
    assert_non_null(strstr(out, "200 views in"));
    int ids[512], n = test_ids(meta_shared, ids, 512);
    assert_int_equal(n, 200);
    for (int i = 0; i < n; i++) {
        char name[64];
        snprintf(name, sizeof name, "rgba_%05d.png", ids[i]);
        probe(ro, name, 16, 16);
        snprintf(name, sizeof name, "rgba_%05d_depth.exr", ids[i]);
        probe(ro, name, 16, 16);
        snprintf(name, sizeof name, "rgba_%05d_opacity.png", ids[i]);
        probe(ro, name, 16, 16);
        /* the sheet has no ground-truth (nor error) panel: render | depth */
        snprintf(name, sizeof name, "rgba_%05d_sheet.png", ids[i]);
        char p[2048];
        int w, h, c;
        assert_int_equal(img_probe(cn_path_join(p, sizeof p, ro, name), &w, &h, &c), 0);
        assert_int_equal(w, 2 * 16 + 4);
    }
    assert_int_equal(count_files(ro, "_depth.exr"), 200);
    assert_int_equal(count_files(ro, "_opacity.png"), 200);
    assert_int_equal(count_files(ro, ".png"), 4 * 200);
    /* the same as one command on the pose file itself, at its own 256 px size scaled */
    char ro2[800];
    snprintf(ro2, sizeof ro2, "%s/seed_task_poses", th_tmpdir());
    assert_int_equal(run("render --run %s --poses %s --split test --downscale 16 --out %s", run_kv, meta_shared, ro2), 0);
    assert_int_equal(same_renders(ro, ro2), 4 * 200);
}

/* With the images present and without them (the synth scene's own metadata.json
 * alone, by --data and by --poses): the same bytes, fast mode. */
static void test_klevr_same_bytes(void **state) {
    (void)state;
    NEED_SHARED();
    char meta[800], pd[800], a[800], b[800], c[800];
    snprintf(meta, sizeof meta, "%s/metadata.json", syn_k);
    pose_dir("klevr_own_poses", meta, NULL, pd, sizeof pd);
    snprintf(a, sizeof a, "%s/k_with_images", th_tmpdir());
    snprintf(b, sizeof b, "%s/k_poses_data", th_tmpdir());
    snprintf(c, sizeof c, "%s/k_poses_file", th_tmpdir());
    assert_int_equal(run("render --run %s --split test --max-views 4 --out %s", run_k, a), 0);
    assert_null(strstr(out, "no ground-truth image"));
    assert_int_equal(run("render --run %s --data %s --split test --max-views 4 --out %s", run_k, pd, b), 0);
    assert_int_equal(run("render --run %s --poses %s --split test --max-views 4 --out %s", run_k, meta, c), 0);
    assert_int_equal(same_renders(a, b), 4 * 4);
    assert_int_equal(same_renders(a, c), 4 * 4);
    /* the sheets: ground truth | render | error | depth only where the images are */
    char p[2048];
    int w, h, ch;
    assert_int_equal(img_probe(cn_path_join(p, sizeof p, a, "rgba_00193_sheet.png"), &w, &h, &ch), 0);
    assert_int_equal(w, 4 * 16 + 3 * 4);
    assert_int_equal(img_probe(cn_path_join(p, sizeof p, b, "rgba_00193_sheet.png"), &w, &h, &ch), 0);
    assert_int_equal(w, 2 * 16 + 4);
}

/* A pose file whose scene box differs from the run's: one note, and the run's world
 * (the same renders as the unchanged file). Without RUN/scene.json (older runs) the
 * world comes from the run's datadir: again the same renders. */
static void test_run_world_wins(void **state) {
    (void)state;
    NEED_SHARED();
    char meta[800], moved[800], a[800], b[800];
    snprintf(meta, sizeof meta, "%s/metadata.json", syn_k);
    snprintf(moved, sizeof moved, "%s/moved_box.json", th_tmpdir());
    json_error_t e;
    json_t *j = json_load_file(meta, 0, &e);
    assert_non_null(j);
    json_t *mx = json_object_get(json_object_get(j, "scene_boundaries"), "max");
    json_array_set_new(mx, 2, json_real(json_number_value(json_array_get(mx, 2)) + 1.0));
    assert_int_equal(json_dump_file(j, moved, JSON_INDENT(1)), 0);
    json_decref(j);
    snprintf(a, sizeof a, "%s/w_ref", th_tmpdir());
    snprintf(b, sizeof b, "%s/w_moved", th_tmpdir());
    assert_int_equal(run("render --run %s --poses %s --max-views 3 --out %s", run_k, meta, a), 0);
    assert_null(strstr(out, "differs from the run's"));
    assert_int_equal(run("render --run %s --poses %s --max-views 3 --out %s", run_k, moved, b), 0);
    const char *note = strstr(out, "differs from the run's training scene");
    assert_non_null(note);
    assert_non_null(strstr(out, "moved_box.json"));
    assert_int_equal(same_renders(a, b), 3 * 4);
    /* an older run: no scene.json */
    char old[800], c[800], p[900];
    snprintf(old, sizeof old, "%s/run_klevr_old", th_tmpdir());
    assert_int_equal(sh("cp -r '%s' '%s'", run_k, old), 0);
    snprintf(p, sizeof p, "%s/scene.json", old);
    assert_int_equal(unlink(p), 0);
    snprintf(c, sizeof c, "%s/w_old", th_tmpdir());
    assert_int_equal(run("render --run %s --poses %s --max-views 3 --out %s", old, moved, c), 0);
    assert_int_equal(same_renders(a, c), 3 * 4);
    /* a damaged scene.json is an error naming it */
    snprintf(p, sizeof p, "%s/scene.json", old);
    FILE *f = fopen(p, "w");
    assert_non_null(f);
    fputs("{\"format\": \"klevr\", \"norm_scale\": [1, 1]}", f);
    fclose(f);
    assert_int_equal(run("render --run %s --poses %s --max-views 1 --out %s", old, moved, c), 2);
    assert_non_null(strstr(out, "scene.json: norm_scale"));
}

// ---------------------------------------------------------------------------
// Blender: test images removed; transforms_test.json alone; --poses; info --cameras

static void test_blender_without_images(void **state) {
    (void)state;
    char nogt[800], only[800], tt[800], ref[800], r1[800], r2[800], r3[800], r4[800], cams[800];
    snprintf(nogt, sizeof nogt, "%s/blender_no_test_images", th_tmpdir());
    assert_int_equal(sh("rm -rf '%s' && cp -r '%s' '%s'", nogt, syn_b, nogt), 0);
    assert_int_equal(sh("rm -f '%s'/test/*.png '%s'/test/*.exr", nogt, nogt), 0);
    snprintf(tt, sizeof tt, "%s/transforms_test.json", syn_b);
    pose_dir("blender_test_json_only", tt, NULL, only, sizeof only);
    snprintf(ref, sizeof ref, "%s/b_ref", th_tmpdir());
    snprintf(r1, sizeof r1, "%s/b_nogt", th_tmpdir());
    snprintf(r2, sizeof r2, "%s/b_only", th_tmpdir());
    snprintf(r3, sizeof r3, "%s/b_poses", th_tmpdir());
    snprintf(r4, sizeof r4, "%s/b_cams", th_tmpdir());
    snprintf(cams, sizeof cams, "%s/cameras.json", th_tmpdir());
    assert_int_equal(run("render --run %s --split test --out %s", run_b, ref), 0);
    int nview = count_files(ref, "_opacity.png");
    assert_true(nview >= 3);
    assert_int_equal(run("render --run %s --data %s --split test --out %s", run_b, nogt, r1), 0);
    assert_non_null(strstr(out, "have no ground-truth image"));
    /* transforms_test.json alone: the size comes from the run's training images */
    assert_int_equal(run("render --run %s --data %s --split test --out %s", run_b, only, r2), 0);
    assert_int_equal(run("render --run %s --poses %s --out %s", run_b, tt, r3), 0);
    assert_int_equal(run("info --data %s --cameras %s", syn_b, cams), 0);
    assert_int_equal(run("render --run %s --poses %s --split test --out %s", run_b, cams, r4), 0);
    const char *dirs[] = {r1, r2, r3, r4};
    for (int i = 0; i < 4; i++) assert_int_equal(same_renders(ref, dirs[i]), 4 * nview);
    for (int i = 0; i < nview; i++) {
        char name[64];
        snprintf(name, sizeof name, "r_%d.png", i);
        probe(r2, name, 16, 16);
    }
}

// ---------------------------------------------------------------------------
// eval without (some) ground truth

static double json_mean_count(const char *path, int *count, int *nogt) {
    json_error_t e;
    json_t *j = json_load_file(path, 0, &e);
    if (!j) fail_msg("%s: %s", path, e.text);
    *count = (int)json_integer_value(json_object_get(j, "count"));
    *nogt = (int)json_integer_value(json_object_get(j, "no_ground_truth"));
    double p = json_number_value(json_object_get(json_object_get(j, "mean"), "psnr"));
    json_decref(j);
    return p;
}

static void test_eval_missing_ground_truth(void **state) {
    (void)state;
    NEED_SHARED();
    char meta[800], pd[800], pr[800], part[800], js[800];
    snprintf(meta, sizeof meta, "%s/metadata.json", syn_k);
    pose_dir("eval_poses", meta, NULL, pd, sizeof pd);
    snprintf(pr, sizeof pr, "%s/eval_pred", th_tmpdir());
    assert_int_equal(run("render --run %s --data %s --split test --out %s", run_kv, pd, pr), 0);
    /* no ground truth at all: exit 2, naming a missing file and --partial */
    assert_int_equal(run("eval --pred %s --gt %s --split test --quiet", pr, pd), 2);
    assert_non_null(strstr(out, "200 of the 200 test views have no ground-truth image"));
    assert_non_null(strstr(out, "rgba_00193.png"));
    assert_non_null(strstr(out, "--partial"));
    assert_int_equal(run("eval --pred %s --gt %s --split test --quiet --partial", pr, pd), 2);
    assert_non_null(strstr(out, "none of the 200 test views has a ground-truth image"));
    /* two missing: exit 2 without --partial; with it, 198 scored */
    snprintf(part, sizeof part, "%s/eval_partial_gt", th_tmpdir());
    assert_int_equal(sh("rm -rf '%s' && cp -r '%s' '%s'", part, syn_k, part), 0);
    assert_int_equal(sh("rm '%s/rgba_00193.png' '%s/rgba_00058.png'", part, part), 0);
    assert_int_equal(run("eval --pred %s --gt %s --split test --quiet", pr, part), 2);
    assert_non_null(strstr(out, "2 of the 200 test views have no ground-truth image"));
    snprintf(js, sizeof js, "%s/partial.json", th_tmpdir());
    assert_int_equal(run("eval --pred %s --gt %s --split test --quiet --partial --json %s", pr, part, js), 0);
    assert_non_null(strstr(out, "2 views without ground truth left out"));
    int count, nogt;
    double p = json_mean_count(js, &count, &nogt);
    assert_int_equal(count, 198);
    assert_int_equal(nogt, 2);
    assert_true(isfinite(p));
}

// ---------------------------------------------------------------------------
// bad use

static void test_bad_pose_files(void **state) {
    (void)state;
    char p[800], q[800], ro[800];
    snprintf(ro, sizeof ro, "%s/bad_out", th_tmpdir());
    snprintf(p, sizeof p, "%s/no_such_poses.json", th_tmpdir());
    assert_int_equal(run("render --run %s --poses %s --out %s", run_b, p, ro), 2);
    assert_non_null(strstr(out, "no_such_poses.json: file not found"));
    snprintf(p, sizeof p, "%s/not_poses.json", th_tmpdir());
    FILE *f = fopen(p, "w");
    assert_non_null(f);
    fputs("{\"hello\": 1}", f);
    fclose(f);
    assert_int_equal(run("render --run %s --poses %s --out %s", run_b, p, ro), 2);
    assert_non_null(strstr(out, "not_poses.json: not a pose file"));
    assert_int_equal(run("render --run %s --poses %s --data %s --out %s", run_b, p, syn_b, ro), 2);
    assert_non_null(strstr(out, "not both"));
    /* a non-finite pose names the file and the field */
    snprintf(q, sizeof q, "%s/transforms_test.json", syn_b);
    json_error_t e;
    json_t *j = json_load_file(q, 0, &e);
    assert_non_null(j);
    json_t *m = json_object_get(json_array_get(json_object_get(j, "frames"), 1), "transform_matrix");
    json_array_set_new(json_array_get(m, 0), 3, json_string("NaN"));
    snprintf(p, sizeof p, "%s/nan_pose.json", th_tmpdir());
    assert_int_equal(json_dump_file(j, p, 0), 0);
    json_decref(j);
    assert_int_equal(run("render --run %s --poses %s --out %s", run_b, p, ro), 2);
    assert_non_null(strstr(out, "nan_pose.json: frames[1].transform_matrix[0][3]"));
    /* a split the pose file does not have */
    if (meta_shared[0]) {
        snprintf(q, sizeof q, "%s/no_val.json", th_tmpdir());
        j = json_load_file(meta_shared, 0, &e);
        assert_non_null(j);
        json_object_del(json_object_get(j, "split_ids"), "val");
        assert_int_equal(json_dump_file(j, q, 0), 0);
        json_decref(j);
        assert_int_equal(run("render --run %s --poses %s --split val --out %s", run_k, q, ro), 2);
        assert_non_null(strstr(out, "no_val.json: no val frames"));
    }
    /* nothing was written for any of these */
    assert_false(cn_is_dir(ro));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_klevr_metadata_alone),
        cmocka_unit_test(test_klevr_same_bytes),
        cmocka_unit_test(test_run_world_wins),
        cmocka_unit_test(test_blender_without_images),
        cmocka_unit_test(test_eval_missing_ground_truth),
        cmocka_unit_test(test_bad_pose_files),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
