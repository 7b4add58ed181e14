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

// ---------------------------------------------------------------------------
// --format llff

/* Camera-z depths of every pixel-centre ray (pixel + off) of view v, traced; *n hits. */
static double *trace_z(const SynthScene *sc, const SynthCams *cm, int v, double off, int *n) {
    double *z = malloc(sizeof(double) * (size_t)cm->w * cm->h);
    const double *M = cm->c2w + 16 * v;
    *n = 0;
    for (int y = 0; y < cm->h; y++)
        for (int x = 0; x < cm->w; x++) {
            double dc[3] = {(x + off - cm->cx) / cm->fx, -(y + off - cm->cy) / cm->fy, -1}, o[3], d[3];
            for (int r = 0; r < 3; r++) {
                d[r] = M[4 * r] * dc[0] + M[4 * r + 1] * dc[1] + M[4 * r + 2] * dc[2];
                o[r] = M[4 * r + 3];
            }
            int obj;
            double t = synth_trace(sc, o, d, &obj);
            if (obj >= 0) z[(*n)++] = t; /* camera-z = 1 directions: t is the z-depth */
        }
    return z;
}

static int cmpd(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static void norm3(double *v) {
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int k = 0; k < 3; k++) v[k] /= n;
}
static void cross3(const double *a, const double *b, double *c) {
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* nerf-pytorch load_llff_data on the generated OpenGL poses (reorder is the identity on
 * them): translations times sc, then recenter_poses (inverse of poses_avg). out: n x 16. */
static void llff_reference(const SynthCams *cm, double sc, double *out) {
    double ctr[3] = {0, 0, 0}, z[3] = {0, 0, 0}, up[3] = {0, 0, 0}, x[3], y[3];
    for (int v = 0; v < cm->n; v++)
        for (int r = 0; r < 3; r++) {
            const double *M = cm->c2w + 16 * v;
            ctr[r] += M[4 * r + 3] * sc / cm->n;
            z[r] += M[4 * r + 2];
            up[r] += M[4 * r + 1];
        }
    norm3(z);
    cross3(up, z, x);
    norm3(x);
    cross3(z, x, y);
    norm3(y);
    double A[3][3] = {{x[0], y[0], z[0]}, {x[1], y[1], z[1]}, {x[2], y[2], z[2]}}; /* columns x y z */
    for (int v = 0; v < cm->n; v++) {
        const double *M = cm->c2w + 16 * v;
        double *O = out + 16 * v;
        memset(O, 0, 16 * sizeof *O);
        for (int r = 0; r < 3; r++) {
            for (int k = 0; k < 3; k++)
                for (int j = 0; j < 3; j++) O[4 * r + k] += A[j][r] * M[4 * j + k];
            for (int j = 0; j < 3; j++) O[4 * r + 3] += A[j][r] * (M[4 * j + 3] * sc - ctr[j]);
        }
        O[15] = 1;
    }
}

static void test_llff(void **state) {
    (void)state;
    char dir[1024];
    int size = 64, views = 12;
    SynthOpts o = synth_opts("llff", "llff", "objects", size, views, dir, sizeof dir);
    generate(&o);
    SynthScene sc;
    SynthCams cm;
    synth_scene_default(&sc, 5);
    assert_int_equal(synth_cameras_forward(&cm, &sc, size, views, 5), 0);
    assert_int_equal(cm.h, 48);
    /* forward-facing: every view within 25 degrees of the first's direction */
    for (int v = 0; v < views; v++) {
        const double *a = cm.c2w, *b = cm.c2w + 16 * v;
        assert_true(a[2] * b[2] + a[6] * b[6] + a[10] * b[10] > cos(25.0 * M_PI / 180));
    }
    /* bounds: the exact z-depths of each view's pixel rays */
    double bmin = INFINITY, bmax = 0;
    for (int v = 0; v < views; v++) {
        int n;
        double *z = trace_z(&sc, &cm, v, 0.0, &n);
        assert_true(n > 0);
        for (int i = 0; i < n; i++) { bmin = fmin(bmin, z[i]); bmax = fmax(bmax, z[i]); }
        free(z);
    }
    double scl = 1.0 / (0.75 * bmin), *want = malloc(sizeof(double) * 16 * (size_t)views);
    llff_reference(&cm, scl, want);
    Scene s;
    load(&s, dir, 1, 1);
    assert_string_equal(s.format, "llff");
    assert_int_equal(s.ncam, views);
    assert_true(s.ndc);
    double worst = 0;
    for (int v = 0; v < views; v++) {
        const Camera *c = &s.cams[v];
        assert_int_equal(c->split, v % 8 == 0 ? SPLIT_TEST : SPLIT_TRAIN);
        assert_int_equal(c->w, size);
        assert_int_equal(c->h, 48);
        assert_true(fabs(c->fx - cm.fx) < 1e-4 && fabs(c->cx - cm.cx) < 1e-6 && fabs(c->cy - cm.cy) < 1e-6);
        worst = fmax(worst, maxdiff16(c->c2w_orig, want + 16 * v));
    }
    print_message("llff: poses within %.3g of load_llff on the generated ones; bounds %.4f..%.4f\n", worst, bmin, bmax);
    assert_true(worst < 1e-5);
    assert_true(fabs(s.near - 0.9 * bmin * scl) < 1e-5);
    assert_true(fabs(s.far - bmax * scl) < 1e-5 * bmax * scl);
    /* the images match the cameras: a test view's pixels equal a fresh render */
    {
        size_t np = (size_t)cm.w * cm.h;
        float *rgba = malloc(np * 16), *dep = malloc(np * 4);
        synth_render_view(&sc, &cm, 3, 0.0, 1, 0, rgba, dep, NULL);
        double e = 0;
        for (size_t i = 0; i < np; i++)
            for (int k = 0; k < 3; k++) e = fmax(e, fabs(s.cams[3].rgb[3 * i + k] - rgba[4 * i + k]));
        assert_true(e <= 0.5 / 255 + 1e-6);
        free(rgba);
        free(dep);
    }
    scene_free(&s);
    /* images_4: the loader's factor 4 takes them as written, focal / 4 */
    char p[1200];
    snprintf(p, sizeof p, "%s/images_4/img_0000.png", dir);
    int w, h, c;
    assert_int_equal(img_probe(p, &w, &h, &c), 0);
    assert_int_equal(w, 16);
    assert_int_equal(h, 12);
    load(&s, dir, 0, 4);
    assert_non_null(strstr(s.cams[0].file, "images_4"));
    assert_true(fabs(s.cams[0].fx - cm.fx / 4) < 1e-4);
    for (int v = 0; v < views; v++) assert_true(maxdiff16(s.cams[v].c2w_orig, want + 16 * v) < 1e-5);
    scene_free(&s);
    free(want);
    synth_cameras_free(&cm);
    /* bad combinations are one-line errors */
    SynthOpts bad = synth_opts("llff_bad", "llff", "objects", size, views, dir, sizeof dir);
    snprintf(bad.rig, sizeof bad.rig, "orbit");
    assert_int_equal(synth_generate(&bad), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "--rig"));
    cn_errclear();
    bad = synth_opts("llff_bad", "llff", "objects", size, views, dir, sizeof dir);
    snprintf(bad.distortion, sizeof bad.distortion, "0.01,0,0,0");
    assert_int_equal(synth_generate(&bad), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "--distortion"));
    cn_errclear();
}

/* An LLFF synth scene trains in NDC with nerf-pytorch's fern config (small overrides). */
static void test_llff_trains(void **state) {
    (void)state;
    static char out[16384];
    char dir[1024], run[1100];
    SynthOpts o = synth_opts("llff_train", "llff", "unbounded", 64, 9, dir, sizeof dir);
    generate(&o);
    snprintf(run, sizeof run, "%s/llff_train_run", th_tmpdir());
    int rc = th_run_clif(out, sizeof out,
                         "train --config configs/llff_fern.txt --datadir %s --out %s --factor 4 --iters 4 --N_rand 128 "
                         "--N_samples 8 --N_importance 8 --netwidth 32 --netwidth_fine 32 --netdepth 2 --netdepth_fine 2 "
                         "--skips [0] --i_print 1",
                         dir, run);
    if (rc) fail_msg("train exited %d: %.3000s", rc, out);
    assert_non_null(strstr(out, "(llff)"));
    assert_non_null(strstr(out, "16x12"));
    char p[1200];
    snprintf(p, sizeof p, "%s/log.csv", run);
    size_t len;
    char *log = cn_read_file(p, &len);
    assert_non_null(log);
    int rows = 0;
    for (char *q = log; (q = strchr(q, '\n')) != NULL; q++) rows++;
    assert_true(rows >= 4);
    assert_null(strstr(log, "nan"));
    free(log);
}

// ---------------------------------------------------------------------------
// --format colmap

static void test_colmap(void **state) {
    (void)state;
    char dir[1024];
    int size = 48, views = 10;
    SynthOpts o = synth_opts("colmap", "colmap", "objects", size, views, dir, sizeof dir);
    generate(&o);
    SynthScene sc;
    SynthCams cm;
    synth_scene_default(&sc, 5);
    assert_int_equal(synth_cameras_orbit(&cm, &sc, size, views, 5), 0);
    Scene s;
    load(&s, dir, 1, 1);
    assert_string_equal(s.format, "colmap");
    assert_int_equal(s.ncam, views);
    double worst = 0;
    for (int v = 0; v < views; v++) {
        const Camera *c = &s.cams[v];
        char nm[32];
        snprintf(nm, sizeof nm, "img_%04d.png", v);
        assert_string_equal(c->name, nm);
        assert_int_equal(c->split, v % 8 == 0 ? SPLIT_TEST : SPLIT_TRAIN);
        assert_true(fabs(c->fx - cm.fx) < 1e-4 && fabs(c->cx - cm.cx) < 1e-6);
        worst = fmax(worst, maxdiff16(c->c2w_orig, cm.c2w + 16 * v));
        /* near/far from the points it sees: around the exact depths of its pixels */
        int n;
        double *z = trace_z(&sc, &cm, v, 0.5, &n);
        qsort(z, (size_t)n, sizeof *z, cmpd);
        double zmin = z[0], zmax = z[n - 1], p10 = z[n / 10], p90 = z[n * 9 / 10];
        int inside = 0;
        for (int i = 0; i < n; i++) inside += z[i] >= c->near && z[i] <= c->far;
        if (v < 3)
            print_message("colmap view %d: near %.4f far %.4f; exact z %.4f..%.4f (10%% %.4f, 90%% %.4f)\n", v, c->near,
                          c->far, zmin, zmax, p10, p90);
        assert_true(c->near >= 0.9 * zmin * 0.98 && c->near <= 0.9 * p10);
        assert_true(c->far <= 1.1 * zmax * 1.02 && c->far >= 1.1 * p90);
        assert_true(inside >= n - n / 200); /* the loader takes the 1st..99th percentile of its points */
        free(z);
    }
    print_message("colmap: poses within %.3g of the generated ones\n", worst);
    assert_true(worst < 1e-5);
    /* the text model alone reads the same */
    char txt[1200];
    snprintf(txt, sizeof txt, "%s/colmap_txt", th_tmpdir());
    assert_int_equal(th_sh("cp -r '%s' '%s' && rm '%s'/sparse/0/*.bin", dir, txt, txt), 0);
    Scene t;
    load(&t, txt, 0, 1);
    assert_int_equal(t.ncam, views);
    for (int v = 0; v < views; v++) {
        assert_true(maxdiff16(t.cams[v].c2w_orig, s.cams[v].c2w_orig) < 1e-9);
        assert_true(fabsf(t.cams[v].near - s.cams[v].near) < 1e-6f && fabsf(t.cams[v].far - s.cams[v].far) < 1e-6f);
    }
    scene_free(&t);
    scene_free(&s);
    synth_cameras_free(&cm);
    /* a lens goes into the model (OPENCV) and the rays undistort it */
    o = synth_opts("colmap_lens", "colmap", "objects", size, 4, dir, sizeof dir);
    snprintf(o.distortion, sizeof o.distortion, "0.05,-0.02,0.001,0.0005");
    generate(&o);
    load(&s, dir, 0, 1);
    assert_int_equal(s.cams[0].dist_model, CAM_DIST_OPENCV);
    assert_true(fabsf(s.cams[0].dist[0] - 0.05f) < 1e-7f && fabsf(s.cams[0].dist[5] - 0.0005f) < 1e-8f);
    scene_free(&s);
    /* forward-facing COLMAP (--rig forward), and info through the CLI */
    o = synth_opts("colmap_fwd", "colmap", "unbounded", size, 9, dir, sizeof dir);
    snprintf(o.rig, sizeof o.rig, "forward");
    generate(&o);
    char out[8192];
    assert_int_equal(th_run_clif(out, sizeof out, "info --data %s", dir), 0);
    assert_non_null(strstr(out, "colmap"));
    assert_non_null(strstr(out, "48x36"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_unbounded),
        cmocka_unit_test(test_unbounded_cli),
        cmocka_unit_test(test_llff),
        cmocka_unit_test(test_llff_trains),
        cmocka_unit_test(test_colmap),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
