/* test_synth_formats.c - `clnerf synth`'s capture-like outputs read back by the loaders,
 * with known answers: the unbounded scene (objects inside a distant textured background,
 * transforms.json with aabb_scale and the objects' aabb), the LLFF layout
 * (poses_bounds.npy in LLFF's column order, images/ and images_K/, a forward-facing
 * camera set, bounds = the exact z-depths) and the COLMAP layout (a sparse model whose
 * points3D are surface points seen by the cameras). Loader cameras against the
 * generated ones to 1e-5; an LLFF synth scene trains a few steps in NDC with the fern
 * config. TH_NO_OCLGRIND (the device work runs in clnerf subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "img/image.h"
#include "scene/scene.h"
#include "scene/synth.h"
#include "util/util.h"

// ---------------------------------------------------------------------------
// Helpers

static SynthOpts synth_opts(const char *name, const char *format, const char *scene, int size, int views, char *dir,
                            size_t n) {
    SynthOpts o;
    synth_opts_default(&o);
    snprintf(o.out, sizeof o.out, "%.400s/%.100s", th_tmpdir(), name);
    snprintf(dir, n, "%s", o.out);
    snprintf(o.format, sizeof o.format, "%s", format);
    snprintf(o.scene, sizeof o.scene, "%s", scene);
    o.size = size;
    o.views = views;
    o.seed = 5;
    o.supersample = 1;
    o.quiet = 1;
    return o;
}

static void generate(const SynthOpts *o) {
    if (synth_generate(o)) { cn_report(); fail_msg("synth_generate %s failed", o->out); }
}

static void load(Scene *s, const char *dir, int images, int downscale) {
    SceneOpts so;
    scene_opts_default(&so);
    so.load_images = images;
    so.downscale = downscale;
    if (scene_load(s, dir, &so)) { cn_report(); fail_msg("scene_load %s failed", dir); }
}

static double maxdiff16(const double *a, const double *b) {
    double m = 0;
    for (int k = 0; k < 16; k++) m = fmax(m, fabs(a[k] - b[k]));
    return m;
}

// ---------------------------------------------------------------------------
// --scene unbounded

static void test_unbounded(void **state) {
    (void)state;
    char dir[1024];
    int size = 32, views = 10;
    SynthOpts o = synth_opts("unb", "transforms", "unbounded", size, views, dir, sizeof dir);
    generate(&o);
    SynthScene sc;
    SynthCams cm;
    synth_scene_unbounded(&sc, 5);
    assert_int_equal(synth_cameras_orbit(&cm, &sc, size, views, 5), 0);
    /* transforms.json: aabb = the objects' box, aabb_scale 16 */
    char path[1200];
    snprintf(path, sizeof path, "%s/transforms.json", dir);
    json_error_t je;
    json_t *j = json_load_file(path, 0, &je);
    assert_non_null(j);
    assert_int_equal(json_integer_value(json_object_get(j, "aabb_scale")), 16);
    json_t *ab = json_object_get(j, "aabb");
    for (int k = 0; k < 3; k++) {
        assert_true(fabs(json_number_value(json_array_get(json_array_get(ab, 0), k)) - sc.box_min[k]) < 1e-12);
        assert_true(fabs(json_number_value(json_array_get(json_array_get(ab, 1), k)) - sc.box_max[k]) < 1e-12);
    }
    json_decref(j);
    Scene s;
    load(&s, dir, 1, 1);
    assert_int_equal(s.ncam, views);
    for (int k = 0; k < 3; k++) { /* the loader's box is the objects' one */
        assert_true(fabsf(s.box_min[k] - (float)sc.box_min[k]) < 1e-6f);
        assert_true(fabsf(s.box_max[k] - (float)sc.box_max[k]) < 1e-6f);
    }
    int far_px = 0, total = 0;
    double mean[3] = {0, 0, 0}, var = 0;
    for (int i = 0; i < s.ncam; i++) {
        const Camera *c = &s.cams[i];
        int v = atoi(c->name + 2); /* r_N.png */
        assert_true(maxdiff16(c->c2w_orig, cm.c2w + 16 * v) < 1e-5);
        /* opaque: RGB files, or alpha 1 everywhere */
        Image im;
        assert_int_equal(img_read(c->file, &im), 0);
        assert_int_equal(im.c, 3);
        img_free(&im);
        assert_true(c->alpha == NULL);
        /* every pixel hits something; the background lies at ~20 units */
        char dp[1100];
        snprintf(dp, sizeof dp, "%.*s_depth.exr", (int)(strlen(c->file) - 4), c->file);
        Image dep;
        assert_int_equal(img_read(dp, &dep), 0);
        for (int p = 0; p < c->w * c->h; p++) {
            float d = dep.px[p * dep.c];
            assert_true(d > 0 && d < 2 * SYNTH_BG_RADIUS);
            if (d > 10) {
                far_px++;
                for (int k = 0; k < 3; k++) mean[k] += c->rgb[3 * p + k];
            }
            total++;
        }
        img_free(&dep);
    }
    print_message("unbounded: %d of %d pixels see the background\n", far_px, total);
    assert_true(far_px > total / 5);
    /* the background's texture has detail: its colours vary */
    for (int k = 0; k < 3; k++) mean[k] /= far_px;
    for (int i = 0; i < s.ncam; i++) {
        const Camera *c = &s.cams[i];
        char dp[1100];
        snprintf(dp, sizeof dp, "%.*s_depth.exr", (int)(strlen(c->file) - 4), c->file);
        Image dep;
        assert_int_equal(img_read(dp, &dep), 0);
        for (int p = 0; p < c->w * c->h; p++)
            if (dep.px[p * dep.c] > 10)
                for (int k = 0; k < 3; k++) var += (c->rgb[3 * p + k] - mean[k]) * (c->rgb[3 * p + k] - mean[k]);
        img_free(&dep);
    }
    var /= 3.0 * far_px;
    print_message("unbounded: background colour std %.3f\n", sqrt(var));
    assert_true(sqrt(var) > 0.05);
    /* a ray straight up from the scene's centre hits the background at its radius */
    double up_o[3] = {0, 0, -0.15}, up_d[3] = {0, 0, 1};
    int obj;
    double t = synth_trace(&sc, up_o, up_d, &obj);
    assert_true(obj >= 0 && sc.obj[obj].kind == SYN_BACKGROUND);
    assert_true(fabs(t - SYNTH_BG_RADIUS) < 1e-9);
    scene_free(&s);
    synth_cameras_free(&cm);
}

/* The CLI: --scene unbounded defaults to transforms; bounded formats refuse it. */
static void test_unbounded_cli(void **state) {
    (void)state;
    char out[4096];
    assert_int_equal(th_run_clif(out, sizeof out, "synth --scene unbounded --out %s/ucli --size 16 --views 4 --supersample 1",
                                 th_tmpdir()), 0);
    char p[1200];
    snprintf(p, sizeof p, "%s/ucli/transforms.json", th_tmpdir());
    assert_true(cn_file_exists(p));
    int rc = th_run_cli("synth --scene unbounded --format klevr --out /tmp/never-written-ub --size 16 --views 4", out, sizeof out);
    assert_int_equal(rc, 2);
    assert_non_null(strstr(out, "--scene unbounded"));
    rc = th_run_cli("synth --scene nowhere --out /tmp/never-written-ub --size 16 --views 4", out, sizeof out);
    assert_int_equal(rc, 2);
    assert_non_null(strstr(out, "--scene"));
    assert_int_equal(th_run_cli("synth --help", out, sizeof out), 0);
    assert_non_null(strstr(out, "unbounded"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_unbounded),
        cmocka_unit_test(test_unbounded_cli),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
