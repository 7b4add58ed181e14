/* test_info_rays.c - `clnerf info --rays VIEW --json OUT [--stride K]` (issue 33): the rays of one
 * view's pixels, made by the training's ray code on the device, in the dataset's own world,
 * checked through the CLI binary against sources that do not share its code:
 *  - OpenCV (tests/fixtures/info_rays_opencv.json, made by make_info_rays_fixture.py with
 *    cv2.undistortPoints / cv2.fisheye.undistortPoints) for a transforms.json camera with an
 *    OPENCV lens (k1 k2 k3 p1 p2) and one with OPENCV_FISHEYE (k1..k4), each with a rotated and
 *    translated c2w: directions within 2e-6 rad, origins within 1e-6;
 *  - COLMAP (--distortion) and transforms.json (--fisheye) synth scenes: each ray, taken to the
 *    camera's axes and through the lens's forward model (src/scene/distort.c), lands on its pixel;
 *  - LLFF with --no_ndc and with NDC: world rays = the pinhole model of the --cameras poses
 *    through pixel corners, near/far = the bounds along the ray; the ndc block = nerf-pytorch's
 *    ndc_rays (tests/ref/ndc_ref.c) of the world rays;
 *  - Blender (its transforms_test.json read here: camera_angle_x, transform_matrix) through
 *    pixel corners and, with --pixel_offset true, centres; KLEVR (its metadata.json read here:
 *    quaternions, positions, focal_length / sensor_width, scene_boundaries) through centres, in
 *    the world before clnerf's [-1, 1]^3 normalisation, near/far on the box's faces;
 *  - bad input: one line, exit 2, nothing written or overwritten.
 * TH_NO_OCLGRIND (runs the binary in subprocesses; kernels/rays.cl and ndc.cl have their own
 * kernel tests under Oclgrind: test_rays, test_distortion, test_ndc). */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "ref/ndc_ref.h"
#include "scene/distort.h"
#include "scene/scene.h"
#include "util/util.h"

#define FIXTURE "tests/fixtures/info_rays_opencv.json"

static char out[1 << 16];

// --- helpers ---------------------------------------------------------------------------------
static const char *sub_dir(const char *name) {
    static char p[2][2048];
    static int k;
    k ^= 1;
    snprintf(p[k], sizeof p[k], "%s/%s", th_tmpdir(), name);
    assert_int_equal(cn_mkdirs(p[k]), 0);
    return p[k];
}

static double num(const json_t *o, const char *k) {
    json_t *v = json_object_get(o, k);
    if (!json_is_number(v)) fail_msg("JSON: '%s' is missing or not a number", k);
    return json_number_value(v);
}

/* One --rays file, read back. */
typedef struct {
    json_t *j;
    int w, h, stride, n, pixel_offset;
    double *px, *o, *d, *near, *far; /* n x 2, n x 3, n x 3, n, n (near/far NULL when absent) */
    double *no, *nd, near_plane;     /* the ndc block, or NULL */
} Rays;

static double *rows(const json_t *a, int n, int dim, const char *what) {
    if (!json_is_array(a) || (int)json_array_size(a) != n) fail_msg("JSON: %s: not an array of %d", what, n);
    double *x = malloc(sizeof(double) * (size_t)n * (size_t)dim);
    for (int i = 0; i < n; i++) {
        const json_t *r = json_array_get(a, (size_t)i);
        if (dim == 1) {
            if (!json_is_number(r)) fail_msg("JSON: %s[%d] is not a number", what, i);
            x[i] = json_number_value(r);
            continue;
        }
        if (!json_is_array(r) || (int)json_array_size(r) != dim) fail_msg("JSON: %s[%d] is not %d numbers", what, i, dim);
        for (int k = 0; k < dim; k++) {
            const json_t *v = json_array_get(r, (size_t)k);
            if (!json_is_number(v)) fail_msg("JSON: %s[%d][%d] is not a number", what, i, k);
            x[i * dim + k] = json_number_value(v);
        }
    }
    return x;
}

static void read_rays(Rays *r, const char *path) {
    memset(r, 0, sizeof *r);
    json_error_t e;
    r->j = json_load_file(path, 0, &e);
    if (!r->j) fail_msg("%s: %s (line %d)", path, e.text, e.line);
    r->w = (int)num(r->j, "width");
    r->h = (int)num(r->j, "height");
    r->stride = (int)num(r->j, "stride");
    r->pixel_offset = (int)num(r->j, "pixel_offset");
    r->n = ((r->w + r->stride - 1) / r->stride) * ((r->h + r->stride - 1) / r->stride);
    r->px = rows(json_object_get(r->j, "pixels"), r->n, 2, "pixels");
    r->o = rows(json_object_get(r->j, "origins"), r->n, 3, "origins");
    r->d = rows(json_object_get(r->j, "directions"), r->n, 3, "directions");
    if (json_object_get(r->j, "near")) {
        r->near = rows(json_object_get(r->j, "near"), r->n, 1, "near");
        r->far = rows(json_object_get(r->j, "far"), r->n, 1, "far");
    }
    json_t *nd = json_object_get(r->j, "ndc");
    if (nd) {
        r->near_plane = num(nd, "near_plane");
        r->no = rows(json_object_get(nd, "origins"), r->n, 3, "ndc.origins");
        r->nd = rows(json_object_get(nd, "directions"), r->n, 3, "ndc.directions");
    }
    /* the pixels: every stride-th column and row, row by row, at +0.5 or not; unit directions */
    double off = r->pixel_offset ? 0.5 : 0.0;
    int nx = (r->w + r->stride - 1) / r->stride;
    for (int p = 0; p < r->n; p++) {
        double u = (p % nx) * r->stride + off, v = (p / nx) * r->stride + off;
        if (r->px[2 * p] != u || r->px[2 * p + 1] != v)
            fail_msg("%s: pixels[%d] = (%g, %g), expected (%g, %g)", path, p, r->px[2 * p], r->px[2 * p + 1], u, v);
        double l = sqrt(r->d[3 * p] * r->d[3 * p] + r->d[3 * p + 1] * r->d[3 * p + 1] + r->d[3 * p + 2] * r->d[3 * p + 2]);
        if (fabs(l - 1) > 1e-8) fail_msg("%s: directions[%d] has length %.12g", path, p, l);
    }
}

static void free_rays(Rays *r) {
    json_decref(r->j);
    free(r->px); free(r->o); free(r->d); free(r->near); free(r->far); free(r->no); free(r->nd);
}

/* The angle between two directions (radians; robust near 0). */
static double angle(const double *a, const double *b) {
    double c[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    return atan2(sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
}

/* M (row-major 4x4 or 3x4, stride 4) times the camera-axes direction dc, normalised. */
static void world_dir(const double *M, const double dc[3], double d[3]) {
    double l = 0;
    for (int r = 0; r < 3; r++) {
        d[r] = M[4 * r] * dc[0] + M[4 * r + 1] * dc[1] + M[4 * r + 2] * dc[2];
        l += d[r] * d[r];
    }
    for (int r = 0; r < 3; r++) d[r] /= sqrt(l);
}

/* Every ray of r against the pinhole camera (f, cx, cy; c2w M): origin M's translation, direction
 * M3 ((u - cx)/fx, -(v - cy)/fy, -1) at the reported (u, v). Returns the worst angle. */
static double check_pinhole(const Rays *r, const double *M, double fx, double fy, double cx, double cy, double tol_rad,
                            double tol_o, const char *what) {
    double worst = 0;
    for (int p = 0; p < r->n; p++) {
        double u = r->px[2 * p], v = r->px[2 * p + 1];
        double dc[3] = {(u - cx) / fx, -(v - cy) / fy, -1.0}, want[3];
        world_dir(M, dc, want);
        double a = angle(r->d + 3 * p, want);
        worst = fmax(worst, a);
        if (a > tol_rad) fail_msg("%s: ray %d (pixel %g, %g): %.3g rad off the pinhole model", what, p, u, v, a);
        for (int k = 0; k < 3; k++)
            if (fabs(r->o[3 * p + k] - M[4 * k + 3]) > tol_o * (1 + fabs(M[4 * k + 3])))
                fail_msg("%s: ray %d: origin[%d] %.9g, the camera centre %.9g", what, p, k, r->o[3 * p + k], M[4 * k + 3]);
    }
    print_message("%s: %d rays, worst %.2g rad from the pinhole model\n", what, r->n, worst);
    return worst;
}

static void info_rays(const char *dir, const char *args, const char *json) {
    if (th_run_clif(out, sizeof out, "info --data '%s' %s --json '%s'", dir, args, json) != 0)
        fail_msg("info --rays failed: %s", out);
}

/* The camera of `name` in a `clnerf info --cameras` file. */
static const json_t *camera_named(const json_t *cams, const char *name) {
    json_t *a = json_object_get(cams, "cameras"), *c;
    size_t i;
    json_array_foreach(a, i, c) if (!strcmp(json_string_value(json_object_get(c, "name")), name)) return c;
    fail_msg("no camera %s in the --cameras file", name);
    return NULL;
}

static void c2w_of(const json_t *c, double M[16]) {
    json_t *m = json_object_get(c, "c2w");
    for (int r = 0; r < 4; r++)
        for (int k = 0; k < 4; k++) M[4 * r + k] = json_number_value(json_array_get(json_array_get(m, (size_t)r), (size_t)k));
}

// --- (1) OpenCV's undistortion ----------------------------------------------------------------
/* A transforms.json of one frame (images/NAME.png, not present: info reads the cameras alone)
 * with the fixture case's intrinsics, lens and c2w. */
static const char *write_case(const json_t *cs, const char *name) {
    const char *dir = sub_dir(name);
    json_t *m = json_object_get(cs, "c2w");
    char mat[1024];
    int n = 0;
    for (int r = 0; r < 4; r++) {
        json_t *row = json_array_get(m, (size_t)r);
        n += snprintf(mat + n, sizeof mat - (size_t)n, "%s[%.17g, %.17g, %.17g, %.17g]", r ? ", " : "",
                      json_number_value(json_array_get(row, 0)), json_number_value(json_array_get(row, 1)),
                      json_number_value(json_array_get(row, 2)), json_number_value(json_array_get(row, 3)));
    }
    char text[4096];
    const int fish = !strcmp(json_string_value(json_object_get(cs, "camera_model")), "OPENCV_FISHEYE");
    n = snprintf(text, sizeof text,
                 "{\"camera_model\": \"%s\", \"w\": %d, \"h\": %d, \"fl_x\": %.17g, \"fl_y\": %.17g, \"cx\": %.17g, "
                 "\"cy\": %.17g, \"k1\": %.17g, \"k2\": %.17g, \"k3\": %.17g, \"k4\": %.17g",
                 json_string_value(json_object_get(cs, "camera_model")), (int)num(cs, "w"), (int)num(cs, "h"),
                 num(cs, "fl_x"), num(cs, "fl_y"), num(cs, "cx"), num(cs, "cy"), num(cs, "k1"), num(cs, "k2"),
                 num(cs, "k3"), num(cs, "k4"));
    if (!fish) n += snprintf(text + n, sizeof text - (size_t)n, ", \"p1\": %.17g, \"p2\": %.17g", num(cs, "p1"), num(cs, "p2"));
    snprintf(text + n, sizeof text - (size_t)n,
             ", \"frames\": [{\"file_path\": \"images/%s.png\", \"transform_matrix\": [%s]}]}\n", name, mat);
    char path[2300];
    snprintf(path, sizeof path, "%s/transforms.json", dir);
    assert_int_equal(cn_write_atomic(path, text, strlen(text)), 0);
    return dir;
}

static void test_opencv_fixture(void **state) {
    (void)state;
    json_error_t e;
    json_t *fx = json_load_file(FIXTURE, 0, &e);
    if (!fx) fail_msg("%s: %s (run from the repository root)", FIXTURE, e.text);
    int stride = (int)num(fx, "stride");
    json_t *cases = json_object_get(fx, "cases"), *cs;
    size_t ci;
    json_array_foreach(cases, ci, cs) {
        const char *name = json_string_value(json_object_get(cs, "name"));
        const char *dir = write_case(cs, name);
        char json[2300], args[256];
        snprintf(json, sizeof json, "%s/rays.json", dir);
        /* the view by its name without the extension */
        snprintf(args, sizeof args, "--test_every 0 --rays %s --stride %d", name, stride);
        info_rays(dir, args, json);
        Rays r;
        read_rays(&r, json);
        assert_int_equal(r.w, (int)num(cs, "w"));
        assert_int_equal(r.h, (int)num(cs, "h"));
        assert_int_equal(r.stride, stride);
        assert_int_equal(r.pixel_offset, 1);
        json_t *pts = json_object_get(cs, "points");
        assert_int_equal((int)json_array_size(pts), r.n);
        double M[16];
        json_t *m = json_object_get(cs, "c2w");
        for (int a = 0; a < 4; a++)
            for (int b = 0; b < 4; b++) M[4 * a + b] = json_number_value(json_array_get(json_array_get(m, (size_t)a), (size_t)b));
        double worst = 0, worst_o = 0;
        for (int p = 0; p < r.n; p++) {
            json_t *pt = json_array_get(pts, (size_t)p);
            double i = json_number_value(json_array_get(pt, 0)), j = json_number_value(json_array_get(pt, 1));
            double x = json_number_value(json_array_get(pt, 2)), y = json_number_value(json_array_get(pt, 3));
            if (r.px[2 * p] != i + 0.5 || r.px[2 * p + 1] != j + 0.5)
                fail_msg("%s: pixels[%d] = (%g, %g), the fixture's pixel (%g, %g) + 0.5", name, p, r.px[2 * p], r.px[2 * p + 1], i, j);
            /* OpenCV's normalised pinhole (x, y) (image axes) -> OpenGL camera axes -> world */
            double dc[3] = {x, -y, -1.0}, want[3];
            world_dir(M, dc, want);
            double a = angle(r.d + 3 * p, want);
            worst = fmax(worst, a);
            if (a > 2e-6) fail_msg("%s: pixel (%g, %g): %.3g rad from OpenCV's ray", name, i, j, a);
            for (int k = 0; k < 3; k++) worst_o = fmax(worst_o, fabs(r.o[3 * p + k] - M[4 * k + 3]));
        }
        print_message("%s: %d rays, worst %.2g rad from OpenCV %s, origins within %.2g\n", name, r.n, worst,
                      json_string_value(json_object_get(fx, "opencv_version")), worst_o);
        assert_true(worst_o < 1e-6);
        free_rays(&r);
    }
    json_decref(fx);
}

// --- lenses of synth scenes: the forward model's round trip -----------------------------------------
/* Every ray of VIEW, taken to camera axes (R^T d) and through dist_project with the lens of the
 * --cameras file, lands on its reported pixel (u, v); origins = the c2w's centre. */
static void lens_round_trip(const char *synth_args, const char *name, const char *view) {
    const char *dir = sub_dir(name);
    assert_int_equal(th_run_clif(out, sizeof out, "synth --out '%s' --size 24 --views 4 %s", dir, synth_args), 0);
    char json[2300], cams[2300], args[2600];
    snprintf(json, sizeof json, "%s/rays.json", dir);
    snprintf(cams, sizeof cams, "%s/cams.json", dir);
    snprintf(args, sizeof args, "--cameras '%s' --rays %s --stride 3", cams, view);
    info_rays(dir, args, json);
    Rays r;
    read_rays(&r, json);
    json_error_t e;
    json_t *cj = json_load_file(cams, 0, &e);
    assert_non_null(cj);
    const json_t *c = camera_named(cj, json_string_value(json_object_get(r.j, "view")));
    const char *model = json_string_value(json_object_get(c, "camera_model"));
    assert_non_null(model);
    int dm = !strcmp(model, "OPENCV_FISHEYE") ? CAM_DIST_FISHEYE : CAM_DIST_OPENCV;
    float k[8] = {0};
    static const char *const kn[6] = {"k1", "k2", "k3", "k4", "p1", "p2"};
    for (int q = 0; q < 6; q++)
        if (json_object_get(c, kn[q])) k[q] = (float)num(c, kn[q]);
    double M[16];
    c2w_of(c, M);
    double fx = num(c, "fx"), fy = num(c, "fy"), cx = num(c, "cx"), cy = num(c, "cy"), worst = 0;
    assert_int_equal(r.pixel_offset, 1);
    for (int p = 0; p < r.n; p++) {
        double dc[3], xd, yd;
        for (int a = 0; a < 3; a++) dc[a] = M[a] * r.d[3 * p] + M[4 + a] * r.d[3 * p + 1] + M[8 + a] * r.d[3 * p + 2];
        assert_int_equal(dist_project(dm, k, dc, &xd, &yd), 0);
        double e2 = fmax(fabs(xd * fx + cx - r.px[2 * p]), fabs(yd * fy + cy - r.px[2 * p + 1]));
        worst = fmax(worst, e2);
        if (e2 > 1e-4) fail_msg("%s: ray %d projects %.3g px from its pixel (%g, %g)", name, p, e2, r.px[2 * p], r.px[2 * p + 1]);
        for (int a = 0; a < 3; a++)
            if (fabs(r.o[3 * p + a] - M[4 * a + 3]) > 1e-6 * (1 + fabs(M[4 * a + 3]))) fail_msg("%s: ray %d: origin off the camera centre", name, p);
    }
    print_message("%s (%s): %d rays, the forward model puts them within %.2g px of their pixels\n", name, model, r.n, worst);
    json_decref(cj);
    free_rays(&r);
}

static void test_lens_formats(void **state) {
    (void)state;
    lens_round_trip("--format colmap --distortion 0.05,-0.02,0.001,-0.0005", "colmap", "0");
    lens_round_trip("--format transforms --fisheye 0.04,-0.01,0.002,-0.0005", "fish", "r_1");
}

// --- (2) LLFF, with and without NDC ---------------------------------------------------------
static void test_llff(void **state) {
    (void)state;
    const char *dir = sub_dir("llff");
    assert_int_equal(th_run_clif(out, sizeof out, "synth --out '%s' --format llff --size 24 --views 5", dir), 0);
    char json[2300], cams[2300], args[2600];
    snprintf(cams, sizeof cams, "%s/cams.json", dir);
    snprintf(json, sizeof json, "%s/world.json", dir);
    snprintf(args, sizeof args, "--no_ndc --cameras '%s' --rays img_0002.png --stride 4", cams);
    info_rays(dir, args, json);
    json_error_t e;
    json_t *cj = json_load_file(cams, 0, &e);
    assert_non_null(cj);
    const json_t *c = camera_named(cj, "img_0002.png");
    double M[16];
    c2w_of(c, M);
    double fx = num(c, "fx"), fy = num(c, "fy"), cx = num(c, "cx"), cy = num(c, "cy");
    /* --no_ndc: world rays through pixel corners (nerf-pytorch's LLFF), near/far = the bounds
     * of camera-z along the ray */
    Rays w;
    read_rays(&w, json);
    assert_int_equal(w.pixel_offset, 0);
    assert_null(w.no);
    assert_non_null(w.near);
    check_pinhole(&w, M, fx, fy, cx, cy, 2e-6, 1e-6, "llff --no_ndc");
    double cn = num(c, "near"), cf = num(c, "far");
    for (int p = 0; p < w.n; p++) {
        /* t is camera-z (directions of camera-z 1): distance t |d_cam| */
        double u = w.px[2 * p], v = w.px[2 * p + 1], dx = (u - cx) / fx, dy = (v - cy) / fy, l = sqrt(dx * dx + dy * dy + 1);
        if (fabs(w.near[p] - cn * l) > 1e-5 * cn * l || fabs(w.far[p] - cf * l) > 1e-5 * cf * l)
            fail_msg("llff --no_ndc: ray %d: near/far %.7g %.7g, expected %.7g %.7g", p, w.near[p], w.far[p], cn * l, cf * l);
    }
    /* NDC: the same world rays, and the ndc block as nerf-pytorch's ndc_rays of them */
    snprintf(json, sizeof json, "%s/ndc.json", dir);
    info_rays(dir, "--rays img_0002 --stride 4", json);
    Rays r;
    read_rays(&r, json);
    assert_int_equal(r.pixel_offset, 0);
    assert_non_null(r.no);
    assert_null(r.near); /* NDC scenes: samples in NDC t in [0, 1], not world near/far */
    assert_true(r.near_plane == 1.0);
    check_pinhole(&r, M, fx, fy, cx, cy, 2e-6, 1e-6, "llff ndc world rays");
    float cam[CAM_FLOATS] = {0};
    cam[0] = (float)fx; cam[1] = (float)fy; cam[18] = (float)r.w; cam[19] = (float)r.h;
    cam[30] = 1.0f; cam[31] = (float)r.near_plane;
    float *o = malloc(sizeof(float) * 3 * (size_t)r.n), *d = malloc(sizeof(float) * 3 * (size_t)r.n);
    float *nn = malloc(sizeof(float) * (size_t)r.n), *ff = malloc(sizeof(float) * (size_t)r.n);
    float *go = malloc(sizeof(float) * 3 * (size_t)r.n), *gd = malloc(sizeof(float) * 3 * (size_t)r.n);
    uint32_t *ids = calloc((size_t)r.n * 2, sizeof *ids);
    for (int q = 0; q < 3 * r.n; q++) {
        o[q] = (float)r.o[q]; d[q] = (float)r.d[q];
        go[q] = (float)r.no[q]; gd[q] = (float)r.nd[q];
    }
    ref_rays_ndc(cam, ids, r.n, o, d, nn, ff);
    /* float in both; the device's d has camera-z 1, the reference gets the unit one (NDC does not
     * depend on |d|): 1e-5 + 1e-5 relative */
    assert_true(th_allclose("ndc origins", go, o, (size_t)r.n * 3, 1e-5, 1e-5));
    assert_true(th_allclose("ndc directions", gd, d, (size_t)r.n * 3, 1e-5, 1e-5));
    /* the NDC origins lie on the near plane's image, z = -1 */
    for (int p = 0; p < r.n; p++) assert_true(fabs(r.no[3 * p + 2] + 1) < 1e-5);
    free(o); free(d); free(nn); free(ff); free(go); free(gd); free(ids);
    free_rays(&w);
    free_rays(&r);
    json_decref(cj);
}

// --- (3) Blender and KLEVR, from their own files -------------------------------------------------
static void test_blender(void **state) {
    (void)state;
    const char *dir = sub_dir("blender");
    assert_int_equal(th_run_clif(out, sizeof out, "synth --out '%s' --format blender --size 20 --views 12", dir), 0);
    char path[2300], json[2300];
    snprintf(path, sizeof path, "%s/transforms_test.json", dir);
    json_error_t e;
    json_t *tj = json_load_file(path, 0, &e);
    assert_non_null(tj);
    json_t *frames = json_object_get(tj, "frames"), *fr = json_array_get(frames, json_array_size(frames) - 1);
    assert_non_null(fr);
    const char *fp = json_string_value(json_object_get(fr, "file_path")), *base = strrchr(fp, '/');
    base = base ? base + 1 : fp;
    double M[16];
    json_t *m = json_object_get(fr, "transform_matrix");
    for (int a = 0; a < 4; a++)
        for (int b = 0; b < 4; b++) M[4 * a + b] = json_number_value(json_array_get(json_array_get(m, (size_t)a), (size_t)b));
    double W = 20, H = 20, f = 0.5 * W / tan(0.5 * num(tj, "camera_angle_x"));
    char args[512];
    snprintf(json, sizeof json, "%s/corners.json", dir);
    snprintf(args, sizeof args, "--split test --rays %s --stride 3", base);
    info_rays(dir, args, json);
    Rays r;
    read_rays(&r, json);
    assert_int_equal(r.w, 20);
    assert_int_equal(r.pixel_offset, 0); /* nerf-pytorch's corners: u = i */
    assert_true(r.px[2] == 3.0 && r.px[3] == 0.0);
    check_pinhole(&r, M, f, f, 0.5 * W, 0.5 * H, 2e-6, 1e-6, "blender corners");
    /* near/far: nerf-pytorch's 2 and 6 of camera-z 1 directions */
    for (int p = 0; p < r.n; p++) {
        double dx = (r.px[2 * p] - 0.5 * W) / f, dy = (r.px[2 * p + 1] - 0.5 * H) / f, l = sqrt(dx * dx + dy * dy + 1);
        assert_true(fabs(r.near[p] - 2 * l) < 1e-5 && fabs(r.far[p] - 6 * l) < 1e-5);
    }
    free_rays(&r);
    /* --pixel_offset true: the centres, and the rays through them */
    snprintf(json, sizeof json, "%s/centres.json", dir);
    snprintf(args, sizeof args, "--split test --rays %s --stride 3 --pixel_offset true", base);
    info_rays(dir, args, json);
    read_rays(&r, json);
    assert_int_equal(r.pixel_offset, 1);
    assert_true(r.px[2] == 3.5 && r.px[3] == 0.5);
    check_pinhole(&r, M, f, f, 0.5 * W, 0.5 * H, 2e-6, 1e-6, "blender centres");
    free_rays(&r);
    json_decref(tj);
}

static void test_klevr(void **state) {
    (void)state;
    const char *dir = sub_dir("klevr");
    assert_int_equal(th_run_clif(out, sizeof out, "synth --out '%s' --format klevr --size 20 --views 5", dir), 0);
    char path[2300], json[2300];
    snprintf(path, sizeof path, "%s/metadata.json", dir);
    json_error_t e;
    json_t *mj = json_load_file(path, 0, &e);
    assert_non_null(mj);
    json_t *cam = json_object_get(mj, "camera");
    int id = (int)json_integer_value(json_array_get(json_object_get(json_object_get(mj, "split_ids"), "test"), 0));
    double pos[3], q[4], lo[3], hi[3];
    for (int k = 0; k < 3; k++) pos[k] = json_number_value(json_array_get(json_array_get(json_object_get(cam, "positions"), (size_t)id), (size_t)k));
    for (int k = 0; k < 4; k++) q[k] = json_number_value(json_array_get(json_array_get(json_object_get(cam, "quaternions"), (size_t)id), (size_t)k));
    json_t *b = json_object_get(mj, "scene_boundaries");
    for (int k = 0; k < 3; k++) {
        lo[k] = json_number_value(json_array_get(json_object_get(b, "min"), (size_t)k));
        hi[k] = json_number_value(json_array_get(json_object_get(b, "max"), (size_t)k));
    }
    double qn = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    double w = q[0] / qn, x = q[1] / qn, y = q[2] / qn, z = q[3] / qn;
    double M[16] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y), pos[0],
                    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x), pos[1],
                    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y), pos[2], 0, 0, 0, 1};
    double W = num(json_object_get(mj, "metadata"), "width"), H = num(json_object_get(mj, "metadata"), "height");
    double f = num(cam, "focal_length") * W / num(cam, "sensor_width");
    char args[256];
    snprintf(args, sizeof args, "--rays rgba_%05d.png --stride 2", id);
    snprintf(json, sizeof json, "%s/rays.json", dir);
    info_rays(dir, args, json);
    Rays r;
    read_rays(&r, json);
    assert_int_equal(r.pixel_offset, 1); /* jax3d: pixel centres */
    assert_true(r.px[0] == 0.5 && r.px[1] == 0.5);
    /* in the metadata's world (clnerf trains in the box mapped to [-1, 1]^3) */
    check_pinhole(&r, M, f, f, 0.5 * W, 0.5 * H, 2e-6, 1e-6, "klevr");
    /* near/far: the box's slab, so o + near d and o + far d lie on the box's faces */
    int hits = 0;
    for (int p = 0; p < r.n; p++) {
        if (!(r.far[p] > 1e-6)) continue; /* a miss: near 1e-10, far 2e-10 */
        hits++;
        for (int s = 0; s < 2; s++) {
            double t = s ? r.far[p] : r.near[p], face = 0;
            for (int k = 0; k < 3; k++) {
                double P = r.o[3 * p + k] + t * r.d[3 * p + k];
                face = fmax(face, fabs(2 * (P - lo[k]) / (hi[k] - lo[k]) - 1));
            }
            if (fabs(face - 1) > 1e-5) fail_msg("klevr: ray %d: the point at %s is %.7g box half-widths from the centre", p, s ? "far" : "near", face);
        }
    }
    print_message("klevr: %d of %d rays hit the box, their near/far points on its faces\n", hits, r.n);
    assert_true(hits > 0);
    free_rays(&r);
    json_decref(mj);
}

// --- (4) bad input ------------------------------------------------------------------------------------
/* exit 2, one line naming `frag`, and the file at `keep` (if any) still holds "old" */
static void bad(const char *args, const char *frag, const char *keep) {
    char buf[8192];
    int rc = th_run_cli(args, buf, sizeof buf);
    if (rc != 2) fail_msg("'%s': exit %d, expected 2: %s", args, rc, buf);
    size_t n = strlen(buf);
    while (n && buf[n - 1] == '\n') buf[--n] = 0;
    if (strchr(buf, '\n')) fail_msg("'%s': more than one line: %s", args, buf);
    if (!strstr(buf, frag)) fail_msg("'%s': the message lacks '%s': %s", args, frag, buf);
    if (keep) {
        char *t = cn_read_file(keep, NULL);
        assert_non_null(t);
        assert_string_equal(t, "old");
        free(t);
    }
    print_message("as expected: %s\n", buf);
}

static void test_bad_input(void **state) {
    (void)state;
    const char *dir = sub_dir("bad");
    assert_int_equal(th_run_clif(out, sizeof out, "synth --out '%s' --format blender --size 8 --views 3", dir), 0);
    char keep[2300], a[4096];
    snprintf(keep, sizeof keep, "%s/keep.json", dir);
    assert_int_equal(cn_write_atomic(keep, "old", 3), 0);
    snprintf(a, sizeof a, "info --data '%s' --rays r_7 --split test --json '%s'", dir, keep);
    bad(a, "--rays 'r_7': no view of that name in split test, nor an index 0..0", keep);
    snprintf(a, sizeof a, "info --data '%s' --rays 5 --json '%s'", dir, keep);
    bad(a, "nor an index 0..2", keep);
    snprintf(a, sizeof a, "info --data '%s' --rays r_0 --json '%s'", dir, keep);
    bad(a, "3 views have that name (in train, val, test): give --split", keep);
    snprintf(a, sizeof a, "info --data '%s' --rays r_0 --split holdout --json '%s'", dir, keep);
    bad(a, "--split 'holdout': not a split", keep);
    snprintf(a, sizeof a, "info --data '%s' --rays 0 --stride 0 --json '%s'", dir, keep);
    bad(a, "'stride' = 0 is out of range", keep);
    snprintf(a, sizeof a, "info --data '%s' --rays 0 --stride -3 --json '%s'", dir, keep);
    bad(a, "'stride' = -3 is out of range", keep);
    snprintf(a, sizeof a, "info --data '%s' --rays 0", dir);
    bad(a, "--rays VIEW needs --json OUT", NULL);
    snprintf(a, sizeof a, "info --data '%s' --json '%s'", dir, keep);
    bad(a, "--json OUT needs --rays VIEW", keep);
    snprintf(a, sizeof a, "info --data '%s/nothing' --rays 0 --json '%s'", dir, keep);
    bad(a, "no such directory", keep);
    /* the index form works, and names the view */
    snprintf(a, sizeof a, "info --data '%s' --rays 0 --split val --stride 4 --json '%s'", dir, keep);
    assert_int_equal(th_run_cli(a, out, sizeof out), 0);
    Rays r;
    read_rays(&r, keep);
    assert_string_equal(json_string_value(json_object_get(r.j, "view")), "r_0.png");
    assert_string_equal(json_string_value(json_object_get(r.j, "split")), "val");
    assert_int_equal(r.n, 4);
    free_rays(&r);
    /* the help names the fields' meaning */
    assert_int_equal(th_run_cli("info --help", out, sizeof out), 0);
    assert_non_null(strstr(out, "the image coordinates the ray passes through"));
    assert_non_null(strstr(out, "a name is tried first"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_opencv_fixture),
        cmocka_unit_test(test_lens_formats),
        cmocka_unit_test(test_llff),
        cmocka_unit_test(test_blender),
        cmocka_unit_test(test_klevr),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests_name("info_rays", tests, NULL, NULL);
}
