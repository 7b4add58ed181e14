/* test_unbounded.c - the fast mode on an unbounded scene (issue 14): `clnerf synth --scene
 * unbounded` (the objects inside a distant textured sphere, opaque photos, the objects' box
 * as aabb) trains with the space outside the box contracted (unbounded = auto resolves to
 * True and is written to the run's config; the box grows to hold the cameras and
 * RUN/scene.json keeps it), and learns the background that a bounded run cannot: a higher
 * test PSNR after the same steps. Renders from poses alone equal the split's renders byte
 * for byte (the run's world is kept), a resumed unbounded run equals an uninterrupted one,
 * cone_angle's default resolves to instant-ngp's 1/256 where space is large and is kept,
 * and bad values of the new keys are exit-2 errors naming them.
 * TH_NO_OCLGRIND (runs the binary in subprocesses; the kernels are checked in test_occgrid
 * and test_ngp_render). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

#include "harness.h"
#include "util/util.h"

static char out[1 << 16];
static char scene[700], run_u[700], run_b[700];

#define run(...) th_run_clif(out, sizeof out, __VA_ARGS__)
#define sh th_sh
/* instant-ngp's optimiser settings (configs/capture_ngp.txt), a small batch */
#define NGP "--model ngp --use_viewdirs True --lrate 1e-2 --adam_beta2 0.99 --adam_eps 1e-15 --N_rand 512 --i_print 1000"
#define STEPS 40

static int setup(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    snprintf(scene, sizeof scene, "%s/unbounded", t);
    snprintf(run_u, sizeof run_u, "%s/run_unbounded", t);
    snprintf(run_b, sizeof run_b, "%s/run_bounded", t);
    if (run("synth --out %s --scene unbounded --size 40 --views 36 --supersample 1 --quiet", scene)) return -1;
    if (run("train --data %s --out %s " NGP " --iters %d", scene, run_u, STEPS)) return -1;
    if (!strstr(out, "unbounded scene")) { print_error("no 'unbounded scene' line:\n%s\n", out); return -1; }
    if (run("train --data %s --out %s " NGP " --iters %d --unbounded False", scene, run_b, STEPS)) return -1;
    return 0;
}

static double mean_psnr(const char *runp) {
    char js[800];
    snprintf(js, sizeof js, "%s/eval_test.json", runp);
    if (run("eval --run %s --split test --json %s", runp, js)) fail_msg("eval %s:\n%s", runp, out);
    return th_json_psnr(js);
}

static void box_of(const char *runp, double lo[3], double hi[3]) {
    char p[800];
    snprintf(p, sizeof p, "%s/scene.json", runp);
    json_error_t e;
    json_t *j = json_load_file(p, 0, &e);
    if (!j) fail_msg("%s: %s", p, e.text);
    for (int k = 0; k < 3; k++) {
        lo[k] = json_number_value(json_array_get(json_object_get(j, "box_min"), (size_t)k));
        hi[k] = json_number_value(json_array_get(json_object_get(j, "box_max"), (size_t)k));
    }
    json_decref(j);
}

static void test_learns_the_background(void **state) {
    (void)state;
    char cfg[800];
    snprintf(cfg, sizeof cfg, "%s/config.txt", run_u);
    assert_int_equal(sh("grep -q '^unbounded = True' '%s'", cfg), 0);
    snprintf(cfg, sizeof cfg, "%s/config.txt", run_b);
    assert_int_equal(sh("grep -q '^unbounded = False' '%s'", cfg), 0);
    /* the box grew from the objects' (about 3 x 3 x 1.4) to hold the cameras (radius 4) */
    double ulo[3], uhi[3], blo[3], bhi[3];
    box_of(run_u, ulo, uhi);
    box_of(run_b, blo, bhi);
    for (int k = 0; k < 2; k++) {
        assert_true(uhi[k] - ulo[k] > 7.0);
        assert_true(bhi[k] - blo[k] < 3.5);
    }
    double pu = mean_psnr(run_u), pb = mean_psnr(run_b);
    print_message("test PSNR after %d steps: unbounded %.2f dB, bounded %.2f dB\n", STEPS, pu, pb);
    assert_true(isfinite(pu) && isfinite(pb));
    assert_true(pu > pb + 2.0);
}

/* poses alone (the scene's transforms.json without images) render the test views
 * exactly as the split does: the run's grown box comes from RUN/scene.json */
static void test_poses_alone_equal_split(void **state) {
    (void)state;
    char dir[800], a[900], b[900];
    snprintf(dir, sizeof dir, "%s/poses_only", th_tmpdir());
    assert_int_equal(sh("rm -rf '%s' && mkdir -p '%s' && cp '%s/transforms.json' '%s/'", dir, dir, scene, dir), 0);
    snprintf(a, sizeof a, "%s/split", th_tmpdir());
    snprintf(b, sizeof b, "%s/poses", th_tmpdir());
    assert_int_equal(run("render --run %s --split test --max-views 3 --out %s", run_u, a), 0);
    assert_int_equal(run("render --run %s --data %s --split test --max-views 3 --out %s", run_u, dir, b), 0);
    assert_int_equal(sh("cd '%s' && for f in *.png *.exr; do case $f in *_sheet.png) continue;; esac; "
                        "cmp -s \"$f\" '%s'/\"$f\" || exit 1; done", a, b),
                     0);
}

/* 6 + 6 resumed steps equal 12 uninterrupted ones, weights and optimiser state */
static void test_resume_is_exact(void **state) {
    (void)state;
    char r1[800], r2[800];
    snprintf(r1, sizeof r1, "%s/straight", th_tmpdir());
    snprintf(r2, sizeof r2, "%s/resumed", th_tmpdir());
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 256 --iters 12", scene, r1), 0);
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 256 --iters 6", scene, r2), 0);
    assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 256 --iters 12 --resume", scene, r2), 0);
    assert_true(th_same_checkpoint(r1, r2, 12));
}

/* cone_angle = -1 (auto) resolves to instant-ngp's 1/256 where space is large (unbounded,
 * or a transforms.json box of aabb_scale > 1) and 0 for a given box, and config.txt keeps
 * the value: a run of the resolved default equals one given --cone_angle 1/256 bit for
 * bit, and one given 0 differs. */
static void test_cone_angle_resolved(void **state) {
    (void)state;
    assert_string_equal(th_run_config(run_u, "cone_angle"), "0.00390625");
    assert_string_equal(th_run_config(run_b, "cone_angle"), "0");
    char dir[800], js[900], r[3][900];
    snprintf(dir, sizeof dir, "%s/aabb_scale", th_tmpdir());
    assert_int_equal(sh("rm -rf '%s' && mkdir -p '%s' && ln -s '%s/images' '%s/images'", dir, dir, scene, dir), 0);
    snprintf(js, sizeof js, "%s/transforms.json", scene);
    json_error_t e;
    json_t *j = json_load_file(js, 0, &e);
    if (!j) fail_msg("%s: %s", js, e.text);
    json_object_del(j, "aabb"); /* the box from aabb_scale 4 (the fox's): 12 units a side */
    json_object_set_new(j, "aabb_scale", json_integer(4));
    snprintf(js, sizeof js, "%s/transforms.json", dir);
    assert_int_equal(json_dump_file(j, js, JSON_INDENT(1)), 0);
    json_decref(j);
    const char *cone[3] = {"-1", "0.00390625", "0"};
    for (int k = 0; k < 3; k++) {
        snprintf(r[k], sizeof r[k], "%s/aabb_scale_run%d", th_tmpdir(), k);
        assert_int_equal(run("train --data %s --out %s " NGP " --N_rand 256 --iters 3 --cone_angle %s", dir, r[k], cone[k]),
                         0);
    }
    assert_string_equal(th_run_config(r[0], "unbounded"), "False");
    assert_string_equal(th_run_config(r[0], "cone_angle"), "0.00390625");
    assert_true(th_same_checkpoint(r[0], r[1], 3));
    assert_false(th_same_checkpoint(r[0], r[2], 3));
}

static void test_bad_keys(void **state) {
    (void)state;
    char o[800];
    snprintf(o, sizeof o, "%s/bad", th_tmpdir());
    assert_int_equal(run("train --data %s --out %s --model ngp --iters 1 --unbounded maybe", scene, o), 2);
    assert_non_null(strstr(out, "unbounded"));
    assert_int_equal(run("train --data %s --out %s --model ngp --iters 1 --cone_angle -0.5", scene, o), 2);
    assert_non_null(strstr(out, "cone_angle"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_learns_the_background),
        cmocka_unit_test(test_poses_alone_equal_split),
        cmocka_unit_test(test_resume_is_exact),
        cmocka_unit_test(test_cone_angle_resolved),
        cmocka_unit_test(test_bad_keys),
    };
    return cmocka_run_group_tests_name("unbounded", tests, setup, NULL);
}
