/* test_splat_cli.c - a standard .ply through the commands (issue 35): `clnerf render --splats`
 * from a dataset's cameras (--data, images present or not), from a pose file (--poses), along a
 * camera path file and a scene's orbit, then `clnerf eval` of the renders; the outputs are those of
 * other runs (RGB named as the ground truth, depth EXR + colour map, opacity, sheets, camera_path.json),
 * the same bytes run to run, and bad input is one line with exit 2.
 *
 * The set: Gaussians made from the sparse points of a synth COLMAP scene (splats_from_points, the
 * reference's initialisation, at opacity 0.95), so the renders must resemble the scene's images:
 * their PSNR must beat the background alone by a margin. `clnerf view --splats` in headless Chromium
 * (tests/view_browser.py: frames equal to `clnerf render --splats`, modes, touch, a click on a camera,
 * snapshot, keyframes rendered as a path). TH_NO_OCLGRIND (runs the binary). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "harness.h"
#include "scene/colmap.h"
#include "splat/splat.h"
#include "util/util.h"

static char out[1 << 16];
static char scene[700], ply[700], ply_black[700], tmp[600];

#define run(...) th_run_clif(out, sizeof out, __VA_ARGS__)

static int file_same(const char *a, const char *b) {
    size_t na, nb;
    char *x = cn_read_file(a, &na), *y = cn_read_file(b, &nb);
    int same = x && y && na == nb && !memcmp(x, y, na);
    free(x);
    free(y);
    return same;
}

static int setup(void **state) {
    (void)state;
    snprintf(tmp, sizeof tmp, "%s", th_tmpdir());
    snprintf(scene, sizeof scene, "%s/scene", tmp);
    snprintf(ply, sizeof ply, "%s/points.ply", tmp);
    snprintf(ply_black, sizeof ply_black, "%s/nothing.ply", tmp);
    if (run("synth --out %s --format colmap --size 48 --views 16 --supersample 1 --quiet", scene)) return -1;
    float *xyz;
    unsigned char *rgb;
    int n;
    if (colmap_read_points(scene, &xyz, &rgb, &n)) return -1;
    Splats s;
    int rc = splats_from_points(&s, xyz, rgb, n, 3, 0.95f);
    if (!rc) rc = splats_write_ply(ply, &s);
    /* a set whose single Gaussian is behind every camera: renders the background alone */
    Splats e;
    if (!rc) rc = splats_alloc(&e, 1, 0);
    if (!rc) {
        e.xyz[2] = 1e4f;
        e.rot[0] = 1;
        rc = splats_write_ply(ply_black, &e);
        splats_free(&e);
    }
    free(xyz);
    free(rgb);
    splats_free(&s);
    print_message("%d Gaussians from the synth scene's points\n", n);
    return rc ? -1 : 0;
}

static double eval_psnr(const char *pred) {
    char js[800];
    snprintf(js, sizeof js, "%s/eval.json", pred);
    if (run("eval --pred %s --gt %s --split test --json %s", pred, scene, js)) return -1;
    return th_json_psnr(js);
}

static void test_render_data_and_eval(void **state) {
    (void)state;
    char o1[800], o2[800], p[900];
    snprintf(o1, sizeof o1, "%s/r1", tmp);
    snprintf(o2, sizeof o2, "%s/r2", tmp);
    assert_int_equal(run("render --splats %s --data %s --split test --out %s", ply, scene, o1), 0);
    assert_int_equal(run("render --splats %s --data %s --split test --out %s", ply, scene, o2), 0);
    /* the synth COLMAP scene holds out every 8th image: 2 test views, named as their images */
    const char *names[] = {"img_0000.png", "img_0000_depth.exr", "img_0000_depth.png", "img_0000_opacity.png",
                           "img_0000_sheet.png", "img_0008.png"};
    for (size_t i = 0; i < sizeof names / sizeof *names; i++) {
        char a[1000], b[1000];
        snprintf(a, sizeof a, "%s/%s", o1, names[i]);
        snprintf(b, sizeof b, "%s/%s", o2, names[i]);
        assert_true(cn_file_exists(a));
        assert_true(file_same(a, b)); /* the same bits run to run */
    }
    double psnr = eval_psnr(o1);
    char ob[800];
    snprintf(ob, sizeof ob, "%s/black", tmp);
    assert_int_equal(run("render --splats %s --data %s --split test --out %s", ply_black, scene, ob), 0);
    double base = eval_psnr(ob);
    print_message("PSNR of the points' Gaussians %.2f dB, of the background alone %.2f dB\n", psnr, base);
    assert_true(psnr > base + 2.0); /* 14.7 against 11.7 dB when written */
    /* the default output directory: beside the .ply */
    assert_int_equal(run("render --splats %s --data %s --split test --max-views 1", ply, scene), 0);
    snprintf(p, sizeof p, "%s/points_render_test/img_0000.png", tmp);
    assert_true(cn_file_exists(p));
}

static void test_poses_alone_and_paths(void **state) {
    (void)state;
    char cams[800], o[800], od[800], p[1000], q[1000];
    snprintf(cams, sizeof cams, "%s/cams.json", tmp);
    snprintf(o, sizeof o, "%s/poses", tmp);
    snprintf(od, sizeof od, "%s/r_data", tmp);
    assert_int_equal(run("info --data %s --cameras %s", scene, cams), 0);
    assert_int_equal(run("render --splats %s --poses %s --split test --out %s", ply, cams, o), 0);
    assert_int_equal(run("render --splats %s --data %s --split test --out %s", ply, scene, od), 0);
    /* the same cameras from the pose file alone give the same images */
    snprintf(p, sizeof p, "%s/img_0008.png", o);
    snprintf(q, sizeof q, "%s/img_0008.png", od);
    assert_true(file_same(p, q));
    /* an orbit of the scene's cameras, then its camera_path.json alone (no scene) renders the same */
    char po[800], pf[800];
    snprintf(po, sizeof po, "%s/orbit", tmp);
    snprintf(pf, sizeof pf, "%s/fromfile", tmp);
    assert_int_equal(run("render --splats %s --data %s --path orbit --frames 3 --out %s", ply, scene, po), 0);
    snprintf(p, sizeof p, "%s/camera_path.json", po);
    assert_true(cn_file_exists(p));
    assert_int_equal(run("render --splats %s --path %s --out %s", ply, p, pf), 0);
    for (int i = 0; i < 3; i++) {
        char a[1000], b[1000];
        snprintf(a, sizeof a, "%s/path_%04d.png", po, i);
        snprintf(b, sizeof b, "%s/path_%04d.png", pf, i);
        assert_true(file_same(a, b));
    }
}

static void test_bad_input(void **state) {
    (void)state;
    char bad[800], trunc[800];
    snprintf(bad, sizeof bad, "%s/bad.ply", tmp);
    FILE *f = fopen(bad, "w");
    fputs("not a ply\n", f);
    fclose(f);
    /* a .ply cut in its body */
    size_t n;
    char *b = cn_read_file(ply, &n);
    snprintf(trunc, sizeof trunc, "%s/trunc.ply", tmp);
    assert_int_equal(cn_write_atomic(trunc, b, n - 100), 0);
    free(b);
    struct { const char *args, *msg; } cases[] = {
        {"render --splats %s --data %s", "bad.ply"},
        {"render --splats %s --data %s", "trunc.ply"},
        {"render --splats %s --run %s", "not both"},
        {"render --splats %s --rays %s", "--rays"},
    };
    const char *plys[] = {bad, trunc, ply, ply};
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        int rc = th_run_clif(out, sizeof out, cases[i].args, plys[i], scene);
        assert_int_equal(rc, 2);
        assert_non_null(strstr(out, cases[i].msg));
        assert_null(strchr(strchr(out, '\n') ? strchr(out, '\n') + 1 : "", '\n')); /* one line */
    }
    /* no cameras at all */
    assert_int_equal(run("render --splats %s --path orbit", ply), 2);
    assert_non_null(strstr(out, "--splats needs cameras"));
    assert_int_equal(run("render --splats %s --data %s --bg purple", ply, scene), 2);
    assert_non_null(strstr(out, "--bg"));
}

/* The viewer on the set, in headless Chromium (the checks of tests/view_browser.py). */
static void test_view_browser(void **state) {
    (void)state;
    int deps = access("/usr/bin/python3", X_OK) == 0 && th_sh("command -v chromium >/dev/null && command -v chromedriver "
                                                             ">/dev/null && /usr/bin/python3 -c 'import selenium' 2>/dev/null") == 0;
    if (!deps) {
        if (th_is_ci()) fail_msg("python3, chromium, chromium-driver or python3-selenium is missing (required under CI)");
        print_message("skipped: python3, chromium, chromium-driver or python3-selenium is missing\n");
        skip();
    }
    const char *build = getenv("BUILD"), *bin = getenv("CLNERF_BIN");
    char logdir[1024];
    snprintf(logdir, sizeof logdir, "%s/test-logs/test_splat_cli", build && build[0] ? build : "build");
    int rc = th_sh("/usr/bin/python3 tests/view_browser.py --bin '%s' --splats '%s' --data '%s' --out '%s' 2>&1",
                   bin ? bin : "./clnerf", ply, scene, logdir);
    assert_int_equal(WIFEXITED(rc) ? WEXITSTATUS(rc) : 128, 0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_render_data_and_eval),
        cmocka_unit_test(test_poses_alone_and_paths),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_view_browser),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
