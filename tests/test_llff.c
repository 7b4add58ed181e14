/* test_llff.c - the LLFF loader (src/scene/llff.c) against nerf-pytorch's semantics
 * as tests/fixtures/make_llff_fixture.py re-implements them (numpy, float64): the
 * fixture's poses_bounds.npy with PNGs written here (32x24 in images/, 16x12 in
 * images_2/). Checked: the recentred, rescaled poses (1e-9 absolute), the no_ndc
 * bounds (1e-6 relative), intrinsics at factors 1 and 2 (images_2/, or images/
 * area-filtered), the llffhold splits, the NDC rays of 36 pixels through the
 * project's float pipeline (rays_ref + ndc_ref on scene_pack_cameras, and the device
 * kernels through rays_generate) to 1e-6 absolute + 1e-6 relative; .npy versions 1.0,
 * 2.0, 3.0 and '<f4'; bad input: every way poses_bounds.npy can be wrong (shape, dtype,
 * order, truncation, trailing bytes, header syntax, NaN/inf, bounds, focal, a non-rigid
 * pose), missing image folders, image counts other than N. And `clnerf train` for 20
 * steps on a forward-facing LLFF scene made from `clnerf synth` cameras (skipped while
 * scene_load does not dispatch to the LLFF loader).
 * TH_NO_OCLGRIND (runs the binary; the NDC kernel's Oclgrind test is test_ndc.c). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include <jansson.h>

#include "harness.h"
#include "img/image.h"
#include "ref/ndc_ref.h"
#include "ref/rays_ref.h"
#include "scene/llff.h"
#include "scene/rays.h"
#include "scene/scene.h"
#include "util/util.h"

#define FIX "tests/fixtures/llff_small"
#define N 10
#define W1 32
#define H1 24

static json_t *g_exp;
static double g_rows[N * 17]; /* the fixture's array */

static int setup(void **state) {
    (void)state;
    json_error_t e;
    g_exp = json_load_file(FIX "/expected.json", 0, &e);
    if (!g_exp) {
        print_error("%s/expected.json: %s\n", FIX, e.text);
        return -1;
    }
    double *v;
    int rows, cols;
    if (llff_read_npy(FIX "/poses_bounds.npy", &v, &rows, &cols) || rows != N || cols != 17) {
        print_error("%s\n", cn_errmsg());
        return -1;
    }
    memcpy(g_rows, v, sizeof g_rows);
    free(v);
    return 0;
}
static int teardown(void **state) {
    (void)state;
    json_decref(g_exp);
    return 0;
}

static double jnum(const json_t *o, const char *k) { return json_number_value(json_object_get(o, k)); }
static double jat(const json_t *a, size_t i) { return json_number_value(json_array_get(a, i)); }

// --- files --------------------------------------------------------------------------
static void mkdir_p(const char *p) { assert_int_equal(cn_mkdirs(p), 0); }

static void write_bytes(const char *path, const void *b, size_t n) {
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    if (n) assert_int_equal(fwrite(b, 1, n, f), n);
    fclose(f);
}

/* An .npy file: magic, version, the header dict (padded to 64 bytes as numpy does,
 * unless pad = 0), then nbytes of data. */
static void write_npy(const char *path, int major, const char *dict, int pad, const void *data, size_t nbytes) {
    size_t pre = major == 1 ? 10 : 12, hl = strlen(dict) + 1;
    if (pad) hl += (64 - (pre + hl) % 64) % 64;
    unsigned char *b = calloc(1, pre + hl + nbytes + 1);
    memcpy(b, "\x93NUMPY", 6);
    b[6] = (unsigned char)major;
    b[7] = 0;
    if (major == 1) {
        b[8] = (unsigned char)(hl & 255);
        b[9] = (unsigned char)(hl >> 8);
    } else {
        for (int k = 0; k < 4; k++) b[8 + k] = (unsigned char)(hl >> (8 * k));
    }
    memset(b + pre, ' ', hl);
    memcpy(b + pre, dict, strlen(dict));
    b[pre + hl - 1] = '\n';
    if (nbytes) memcpy(b + pre + hl, data, nbytes);
    write_bytes(path, b, pre + hl + nbytes);
    free(b);
}

static void write_f8(const char *path, const double *v, int rows, int cols) {
    char dict[128];
    snprintf(dict, sizeof dict, "{'descr': '<f8', 'fortran_order': False, 'shape': (%d, %d), }", rows, cols);
    write_npy(path, 1, dict, 1, v, sizeof(double) * (size_t)rows * (size_t)cols);
}

/* Image k of the fixture: a pattern of exact 8-bit values; `tag` shifts it (images_2/
 * gets its own, so the test sees which folder was read). */
static float pix(int k, int x, int y, int c, int tag) {
    int v = c == 0 ? x * 7 + k * 3 + tag : c == 1 ? y * 11 + k + 2 * tag : (x + y) * 5 + 40 * tag;
    return (float)(v % 256) / 255.0f;
}

static void write_image(const char *path, int k, int w, int h, int tag) {
    float *px = malloc(sizeof(float) * 3 * (size_t)w * (size_t)h);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < 3; c++) px[(y * w + x) * 3 + c] = pix(k, x, y, c, tag);
    assert_int_equal(img_write_png(path, w, h, 3, px), 0);
    free(px);
}

enum { WITH_IMAGES = 1, WITH_IMAGES2 = 2 };

/* A scene folder under the temp dir: the fixture's npy (unless npy = 0) and n images
 * per folder, named so that sorting matters (and two files load_llff ignores). */
static const char *scene_dir(const char *name, int npy, int folders, int nimg) {
    static char dir[1024];
    snprintf(dir, sizeof dir, "%s/%s", th_tmpdir(), name);
    mkdir_p(dir);
    char p[1200];
    if (npy) {
        snprintf(p, sizeof p, "%s/poses_bounds.npy", dir);
        write_f8(p, g_rows, N, 17);
    }
    for (int f = 0; f < 2; f++) {
        if (!(folders & (1 << f))) continue;
        int w = f ? W1 / 2 : W1, h = f ? H1 / 2 : H1;
        snprintf(p, sizeof p, "%s/%s", dir, f ? "images_2" : "images");
        mkdir_p(p);
        for (int k = 0; k < nimg; k++) {
            /* names sort as the index: IMG_0099 < IMG_0100 < ... */
            snprintf(p, sizeof p, "%s/%s/IMG_%04d.png", dir, f ? "images_2" : "images", 99 + k);
            write_image(p, k, w, h, f);
        }
        snprintf(p, sizeof p, "%s/%s/notes.txt", dir, f ? "images_2" : "images");
        write_bytes(p, "x", 1);
        snprintf(p, sizeof p, "%s/%s/thumb.PNG", dir, f ? "images_2" : "images"); /* load_llff: not an image */
        write_bytes(p, "x", 1);
    }
    return dir;
}

static SceneOpts opts(int downscale, int test_every) {
    SceneOpts o;
    scene_opts_default(&o);
    o.white_bkgd = 0;
    o.downscale = downscale;
    o.test_every = test_every;
    return o;
}

static void load_ok(Scene *s, const char *dir, const SceneOpts *o) {
    int rc = scene_load_llff(s, dir, o);
    if (rc) fail_msg("scene_load_llff(%s): %d: %s", dir, rc, cn_errmsg());
}

// --- poses, bounds, intrinsics, splits ------------------------------------------------------
static void check_poses(const Scene *s) {
    const json_t *P = json_object_get(g_exp, "poses");
    double worst = 0;
    for (int i = 0; i < N; i++) {
        const Camera *c = &s->cams[i];
        for (int k = 0; k < 12; k++) {
            double want = jat(json_array_get(P, (size_t)i), (size_t)k);
            double e = fabs(c->c2w_orig[k] - want);
            worst = fmax(worst, e);
            if (e > 1e-9) fail_msg("camera %d c2w_orig[%d] = %.12g, want %.12g", i, k, c->c2w_orig[k], want);
            if (fabs(c->c2w[k] - want) > 1e-6 * (1 + fabs(want))) fail_msg("camera %d c2w[%d] (float)", i, k);
        }
        assert_true(c->c2w_orig[12] == 0 && c->c2w_orig[13] == 0 && c->c2w_orig[14] == 0 && c->c2w_orig[15] == 1);
    }
    print_message("poses: worst |c2w_orig - nerf-pytorch (float64)| = %.2g\n", worst);
}

static void test_poses_bounds(void **state) {
    (void)state;
    const char *dir = scene_dir("main", 1, WITH_IMAGES, N);
    SceneOpts o = opts(1, 8);
    Scene s;
    load_ok(&s, dir, &o);
    assert_string_equal(s.format, "llff");
    assert_int_equal(s.ncam, N);
    check_poses(&s);
    double nr = jnum(g_exp, "near_no_ndc"), fr = jnum(g_exp, "far_no_ndc");
    assert_true(fabs(s.near - nr) <= 1e-6 * nr && fabs(s.far - fr) <= 1e-6 * fr);
    assert_true(s.ndc == 1 && s.ndc_near == 1.0f);
    assert_true(s.pixel_offset == 0 && s.normalize_dirs == 0 && s.ray_box == 0 && s.bounds == SCENE_BOUNDS_FIXED);
    for (int k = 0; k < 3; k++) assert_true(s.norm_scale[k] == 1.0f && s.norm_offset[k] == 0.0f);
    const json_t *sz = json_object_get(json_object_get(g_exp, "sizes"), "1");
    for (int i = 0; i < N; i++) {
        const Camera *c = &s.cams[i];
        char want[32];
        snprintf(want, sizeof want, "IMG_%04d.png", 99 + i);
        assert_string_equal(c->name, want);
        assert_int_equal(c->frame, i);
        assert_int_equal(c->w, (int)jnum(sz, "W"));
        assert_int_equal(c->h, (int)jnum(sz, "H"));
        assert_true(c->fx == (float)jnum(sz, "focal") && c->fy == c->fx);
        assert_true(c->cx == 16.0f && c->cy == 12.0f);
        assert_true(c->near == s.near && c->far == s.far);
        assert_non_null(c->rgb);
        assert_null(c->alpha);
        /* RGB as stored */
        assert_true(fabsf(c->rgb[(5 * W1 + 7) * 3 + 1] - pix(i, 7, 5, 1, 0)) < 1e-6f);
    }
    /* llffhold 8: 0 and 8 to test */
    const json_t *t8 = json_object_get(json_object_get(g_exp, "test_ids"), "8");
    for (int i = 0; i < N; i++) {
        int want = 0;
        for (size_t k = 0; k < json_array_size(t8); k++) want |= (int)jat(t8, k) == i;
        assert_int_equal(s.cams[i].split, want ? SPLIT_TEST : SPLIT_TRAIN);
    }
    assert_int_equal(s.count[SPLIT_TEST], (int)json_array_size(t8));
    assert_int_equal(s.count[SPLIT_VAL], 0);
    scene_free(&s);
}

static void test_splits(void **state) {
    (void)state;
    const char *dir = scene_dir("splits", 1, WITH_IMAGES, N);
    const char *keys[2] = {"3", "0"};
    for (int q = 0; q < 2; q++) {
        SceneOpts o = opts(1, atoi(keys[q]));
        o.load_images = 0;
        Scene s;
        load_ok(&s, dir, &o);
        const json_t *t = json_object_get(json_object_get(g_exp, "test_ids"), keys[q]);
        for (int i = 0; i < N; i++) {
            int want = 0;
            for (size_t k = 0; k < json_array_size(t); k++) want |= (int)jat(t, k) == i;
            if (s.cams[i].split != (want ? SPLIT_TEST : SPLIT_TRAIN))
                fail_msg("llffhold %s: image %d in split %d", keys[q], i, s.cams[i].split);
        }
        assert_null(s.cams[0].rgb);
        scene_free(&s);
    }
}

/* Factor 2: images_2/ when present (its own pixels, focal / 2), else images/ area-filtered. */
static void test_factor(void **state) {
    (void)state;
    const json_t *sz = json_object_get(json_object_get(g_exp, "sizes"), "2");
    for (int pre = 0; pre < 2; pre++) {
        const char *dir = scene_dir(pre ? "f2_pre" : "f2_filter", 1, pre ? WITH_IMAGES | WITH_IMAGES2 : WITH_IMAGES, N);
        SceneOpts o = opts(2, 8);
        Scene s;
        load_ok(&s, dir, &o);
        check_poses(&s);
        for (int i = 0; i < N; i++) {
            const Camera *c = &s.cams[i];
            assert_int_equal(c->w, (int)jnum(sz, "W"));
            assert_int_equal(c->h, (int)jnum(sz, "H"));
            assert_true(fabsf(c->fx - (float)jnum(sz, "focal")) <= 1e-6f * c->fx && c->fy == c->fx);
            assert_true(c->cx == 8.0f && c->cy == 6.0f);
            assert_non_null(strstr(c->file, pre ? "/images_2/" : "/images/"));
            int x = 3, y = 2;
            for (int ch = 0; ch < 3; ch++) {
                float want = pre ? pix(i, x, y, ch, 1)
                                 : 0.25f * (pix(i, 2 * x, 2 * y, ch, 0) + pix(i, 2 * x + 1, 2 * y, ch, 0) +
                                            pix(i, 2 * x, 2 * y + 1, ch, 0) + pix(i, 2 * x + 1, 2 * y + 1, ch, 0));
                float got = c->rgb[(y * c->w + x) * 3 + ch];
                if (fabsf(got - want) > 1e-5f) fail_msg("%s image %d channel %d: %g, want %g", dir, i, ch, got, want);
            }
        }
        scene_free(&s);
    }
}

// --- NDC rays ----------------------------------------------------------------------------------
static double g_ray_worst;

static void check_ray(const char *what, int idx, const float *got, const json_t *want) {
    for (int k = 0; k < 3; k++) {
        double w = jat(want, (size_t)k), e = fabs(got[k] - w);
        g_ray_worst = fmax(g_ray_worst, e / (1 + fabs(w)));
        if (e > 1e-6 + 1e-6 * fabs(w)) fail_msg("ray %d %s[%d] = %.9g, want %.9g (error %.2g)", idx, what, k, got[k], w, e);
    }
}

static void test_ndc_rays(void **state) {
    (void)state;
    Clx *cl = th_cl();
    const json_t *rays = json_object_get(g_exp, "rays");
    g_ray_worst = 0;
    for (int factor = 1; factor <= 2; factor++) {
        const char *dir = scene_dir(factor == 1 ? "rays1" : "rays2", 1, WITH_IMAGES, N);
        SceneOpts o = opts(factor, 8);
        o.load_images = 0;
        Scene s;
        load_ok(&s, dir, &o);
        float *cams = malloc(sizeof(float) * CAM_FLOATS * N);
        scene_pack_cameras(&s, cams);
        int n = 0;
        uint32_t ids[2 * 64];
        const json_t *sel[64];
        for (size_t r = 0; r < json_array_size(rays); r++) {
            const json_t *ry = json_array_get(rays, r);
            if ((int)jnum(ry, "factor") != factor) continue;
            ids[2 * n] = (uint32_t)jnum(ry, "cam");
            ids[2 * n + 1] = (uint32_t)(jnum(ry, "row") * s.cams[0].w + jnum(ry, "col"));
            sel[n++] = ry;
        }
        assert_true(n >= 18);
        float o_[64 * 3], d_[64 * 3], v_[64 * 3], nr[64], fr[64];
        /* the plain-C pipeline: rays before NDC, then NDC */
        ref_rays_gen(cams, ids, n, o_, d_, v_, nr, fr);
        for (int i = 0; i < n; i++) {
            check_ray("rays_o", i, o_ + 3 * i, json_object_get(sel[i], "rays_o"));
            check_ray("rays_d", i, d_ + 3 * i, json_object_get(sel[i], "rays_d"));
        }
        ref_rays_ndc(cams, ids, n, o_, d_, nr, fr);
        for (int i = 0; i < n; i++) {
            check_ray("ndc_o", i, o_ + 3 * i, json_object_get(sel[i], "ndc_o"));
            check_ray("ndc_d", i, d_ + 3 * i, json_object_get(sel[i], "ndc_d"));
            check_ray("viewdir", i, v_ + 3 * i, json_object_get(sel[i], "viewdir"));
            assert_true(nr[i] == 0.0f && fr[i] == 1.0f);
        }
        /* the device: rays_upload_cameras + rays_generate */
        cl_mem bc = rays_upload_cameras(cl, &s), bi = clx_alloc_copy(cl, ids, (size_t)n * 8);
        cl_mem bo = clx_alloc(cl, (size_t)n * 12), bd = clx_alloc(cl, (size_t)n * 12), bv = clx_alloc(cl, (size_t)n * 12);
        cl_mem bn = clx_alloc(cl, (size_t)n * 4), bf = clx_alloc(cl, (size_t)n * 4);
        rays_generate(cl, bc, bi, n, bo, bd, bv, bn, bf);
        clx_read(cl, bo, o_, (size_t)n * 12); clx_read(cl, bd, d_, (size_t)n * 12); clx_read(cl, bv, v_, (size_t)n * 12);
        clx_read(cl, bn, nr, (size_t)n * 4); clx_read(cl, bf, fr, (size_t)n * 4);
        clx_free(cl, bc); clx_free(cl, bi); clx_free(cl, bo); clx_free(cl, bd); clx_free(cl, bv); clx_free(cl, bn);
        clx_free(cl, bf);
        for (int i = 0; i < n; i++) {
            check_ray("device ndc_o", i, o_ + 3 * i, json_object_get(sel[i], "ndc_o"));
            check_ray("device ndc_d", i, d_ + 3 * i, json_object_get(sel[i], "ndc_d"));
            check_ray("device viewdir", i, v_ + 3 * i, json_object_get(sel[i], "viewdir"));
            assert_true(nr[i] == 0.0f && fr[i] == 1.0f);
        }
        free(cams);
        scene_free(&s);
    }
    print_message("NDC rays: worst error / (1 + |want|) = %.2g\n", g_ray_worst);
}

// --- .npy variants -------------------------------------------------------------------------------
static void test_npy_variants(void **state) {
    (void)state;
    const char *dir = scene_dir("variants", 0, WITH_IMAGES, N);
    char p[1200];
    snprintf(p, sizeof p, "%s/poses_bounds.npy", dir);
    float f4[N * 17];
    for (int i = 0; i < N * 17; i++) f4[i] = (float)g_rows[i];
    struct {
        int major, pad, f4;
        const char *dict;
    } v[] = {
        {2, 1, 0, "{'descr': '<f8', 'fortran_order': False, 'shape': (10, 17), }"},
        {3, 1, 0, "{'descr': '<f8', 'fortran_order': False, 'shape': (10, 17), }"},
        {1, 0, 0, "{\"shape\":(10,17),\"fortran_order\":False,\"descr\":\"<f8\"}"},
        {1, 1, 1, "{'descr': '<f4', 'fortran_order': False, 'shape': (10, 17), }"},
    };
    for (size_t k = 0; k < sizeof v / sizeof *v; k++) {
        write_npy(p, v[k].major, v[k].dict, v[k].pad, v[k].f4 ? (const void *)f4 : (const void *)g_rows,
                  v[k].f4 ? sizeof f4 : sizeof g_rows);
        SceneOpts o = opts(1, 8);
        o.load_images = 0;
        Scene s;
        load_ok(&s, dir, &o);
        const json_t *P = json_object_get(g_exp, "poses");
        double tol = v[k].f4 ? 1e-5 : 1e-9;
        for (int i = 0; i < N; i++)
            for (int q = 0; q < 12; q++) {
                double want = jat(json_array_get(P, (size_t)i), (size_t)q);
                if (fabs(s.cams[i].c2w_orig[q] - want) > tol)
                    fail_msg("variant %zu: camera %d c2w[%d] %.9g, want %.9g", k, i, q, s.cams[i].c2w_orig[q], want);
            }
        scene_free(&s);
    }
}

// --- bad input -----------------------------------------------------------------------------------
static void load_bad(const char *dir, const SceneOpts *o, const char *file, const char *want) {
    Scene s;
    cn_errclear();
    int rc = scene_load_llff(&s, dir, o);
    if (rc != CN_EINPUT) fail_msg("%s: expected CN_EINPUT (%s), got %d", dir, want, rc);
    const char *m = cn_errmsg();
    if (!strstr(m, want) || (file && !strstr(m, file)) || strchr(m, '\n'))
        fail_msg("%s: error '%s' should name %s and say '%s' on one line", dir, m, file ? file : "-", want);
    print_message("  ok: %s\n", m);
    assert_int_equal(s.ncam, 0);
    assert_null(s.cams);
}

static void test_bad_npy(void **state) {
    (void)state;
    const char *dir0 = scene_dir("bad", 0, WITH_IMAGES, N);
    char dir[1024], p[1200];
    snprintf(dir, sizeof dir, "%s", dir0);
    snprintf(p, sizeof p, "%s/poses_bounds.npy", dir);
    SceneOpts o = opts(1, 8);
    o.load_images = 0;
    const char *F = "poses_bounds.npy";
    double buf[N * 17 + 20];
    memcpy(buf, g_rows, sizeof g_rows);
    size_t full = sizeof g_rows;

    load_bad(dir, &o, F, "file not found");
#define HDR(shape, descr, fo) "{'descr': '" descr "', 'fortran_order': " fo ", 'shape': " shape ", }"
    struct {
        int major;
        const char *dict;
        size_t nbytes;
        const char *want;
    } cases[] = {
        {1, HDR("(10, 16)", "<f8", "False"), 10 * 16 * 8, "shape (10, 16) is not (N, 17)"},
        {1, HDR("(170,)", "<f8", "False"), 170 * 8, "shape (170,) is not (N, 17)"},
        {1, HDR("(10, 17, 1)", "<f8", "False"), full, "shape (10, 17, 1) is not (N, 17)"},
        {1, HDR("(17, 10)", "<f8", "False"), full, "shape (17, 10) is not (N, 17)"},
        {1, HDR("(0, 17)", "<f8", "False"), 0, "N = 0 images"},
        {1, HDR("(10, 17)", "<i8", "False"), full, "dtype '<i8' is not float64 ('<f8') or float32 ('<f4')"},
        {1, HDR("(10, 17)", "<f2", "False"), full / 4, "dtype '<f2' is not float64"},
        {1, HDR("(10, 17)", ">f8", "False"), full, "big-endian"},
        {1, HDR("(10, 17)", "<f8", "True"), full, "fortran_order is True"},
        {1, HDR("(10, 17)", "<f8", "False"), full - 8, "data truncated: shape (10, 17) '<f8' needs 1360 bytes"},
        {1, HDR("(10, 17)", "<f8", "False"), 100, "data truncated"},
        {1, HDR("(10, 17)", "<f8", "False"), full + 16, "16 unexpected bytes after the data"},
        {1, HDR("(10, 17)", "<f4", "False"), full, "unexpected bytes after the data"},
        {1, "{'descr': '<f8', 'fortran_order': False}", full, "the .npy header has no 'shape'"},
        {1, "{'descr': '<f8', 'fortran_order': False, 'shape': (10, 17), 'extra': 1}", full, "unexpected key 'extra'"},
        {1, "{'descr': '<f8', 'fortran_order': False, 'shape': (10, 17)", full, "malformed .npy header"},
        {1, "{'descr': '<f8' 'fortran_order': False, 'shape': (10, 17)}", full, "malformed .npy header"},
        {1, "{'descr': '<f8', 'fortran_order': Maybe, 'shape': (10, 17)}", full, "True or False"},
        {1, "{'descr': [('a', '<f8')], 'fortran_order': False, 'shape': (10, 17)}", full, "structured dtype"},
        {1, "{'descr': '<f8', 'fortran_order': False, 'shape': (10, x)}", full, "malformed .npy header"},
        {1, "[1, 2]", full, "malformed .npy header: expected '{'"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof *cases; k++) {
        write_npy(p, cases[k].major, cases[k].dict, 1, buf, cases[k].nbytes);
        load_bad(dir, &o, F, cases[k].want);
    }
    /* raw bytes: magic, version, header length */
    write_bytes(p, "\x93NUMPX\x01\x00\x10\x00{}", 12);
    load_bad(dir, &o, F, "not a .npy file");
    write_bytes(p, "\x93NUM", 4);
    load_bad(dir, &o, F, "not a .npy file");
    write_bytes(p, "", 0);
    load_bad(dir, &o, F, "not a .npy file");
    write_bytes(p, "\x93NUMPY\x04\x00\x10\x00{}", 12);
    load_bad(dir, &o, F, "format version 4.0 is not 1.0, 2.0 or 3.0");
    write_bytes(p, "\x93NUMPY\x01\x00\xff\x00{'descr'", 18);
    load_bad(dir, &o, F, "truncated .npy header");
    write_bytes(p, "\x93NUMPY\x02\x00\x10\x00", 10);
    load_bad(dir, &o, F, "truncated .npy header");
    /* values */
    struct {
        int row, col;
        double v;
        const char *want;
    } vals[] = {
        {3, 7, NAN, "row 3: column 7 (c2w[1][2]) is not finite"},
        {0, 3, INFINITY, "row 0: column 3 (c2w[0][3]) is not finite"},
        {2, 15, INFINITY, "row 2: column 15 (near) is not finite"},
        {9, 16, -NAN, "row 9: column 16 (far) is not finite"},
        {4, 14, NAN, "row 4: column 14 (focal) is not finite"},
        {5, 8, 1e35, "row 5: column 8 (c2w[1][3]) = 1e+35 is beyond single precision"},
        {2, 15, 0.0, "row 2: bounds near 0"},
        {6, 15, -1.0, "row 6: bounds near -1"},
        {7, 16, 0.5, "row 7: bounds near"},
        {0, 14, -3.0, "row 0: column 14 (focal) = -3 must be positive"},
        {4, 0, 1.5, "row 4 (the recentred pose): rotation is not orthonormal"},
    };
    for (size_t k = 0; k < sizeof vals / sizeof *vals; k++) {
        memcpy(buf, g_rows, sizeof g_rows);
        buf[vals[k].row * 17 + vals[k].col] = vals[k].v;
        write_f8(p, buf, N, 17);
        load_bad(dir, &o, F, vals[k].want);
    }
    /* cameras that cancel out: no average viewing direction */
    memcpy(buf, g_rows, sizeof g_rows);
    for (int i = 0; i < N; i++) {
        double sg = i % 2 ? -1 : 1; /* half of them turned around (about the down axis) */
        for (int r = 0; r < 3; r++) {
            buf[i * 17 + r * 5 + 1] = sg * g_rows[r * 5 + 1];
            buf[i * 17 + r * 5 + 2] = sg * g_rows[r * 5 + 2];
            buf[i * 17 + r * 5 + 0] = g_rows[r * 5 + 0];
        }
    }
    write_f8(p, buf, N, 17);
    load_bad(dir, &o, F, "the average camera pose is undefined");
    /* a directory in its place */
    remove(p);
    mkdir_p(p);
    load_bad(dir, &o, F, "is a directory");
}

static void test_bad_images(void **state) {
    (void)state;
    SceneOpts o = opts(1, 8);
    load_bad(scene_dir("noimg", 1, 0, 0), &o, NULL, "no images/ directory beside poses_bounds.npy");
    SceneOpts o2 = opts(2, 8);
    load_bad(scene_dir("noimg2", 1, 0, 0), &o2, NULL, "no images_2/ or images/ directory");
    load_bad(scene_dir("nine", 1, WITH_IMAGES, N - 1), &o, "poses_bounds.npy", "9 images (names ending in JPG, jpg or png)");
    load_bad(scene_dir("eleven", 1, WITH_IMAGES, N + 1), &o, "/images", "11 images");
    load_bad(scene_dir("empty", 1, WITH_IMAGES, 0), &o, "/images", "0 images");
    /* images_2/ with the wrong count wins over a good images/ */
    const char *d = scene_dir("nine2", 1, WITH_IMAGES, N);
    char p[1200];
    snprintf(p, sizeof p, "%s/images_2", d);
    mkdir_p(p);
    for (int k = 0; k < N - 1; k++) {
        snprintf(p, sizeof p, "%s/images_2/a%02d.png", d, k);
        write_image(p, k, W1 / 2, H1 / 2, 1);
    }
    load_bad(d, &o2, "/images_2", "9 images");
    /* one image of another size */
    d = scene_dir("size", 1, WITH_IMAGES, N);
    snprintf(p, sizeof p, "%s/images/IMG_%04d.png", d, 99 + 4);
    write_image(p, 4, W1, H1 + 2, 0);
    load_bad(d, &o, "IMG_0103.png", "image is 32x26, the cameras say 32x24");
    /* images/ not divisible by the factor */
    d = scene_dir("odd", 1, 0, 0);
    snprintf(p, sizeof p, "%s/images", d);
    mkdir_p(p);
    for (int k = 0; k < N; k++) {
        snprintf(p, sizeof p, "%s/images/%02d.jpg", d, k);
        write_image(p, k, 34, 24, 0);
    }
    SceneOpts o3 = opts(3, 8);
    load_bad(d, &o3, "00.jpg", "not divisible by 3");
}

// --- end to end: a forward-facing scene from synth cameras --------------------------------------
static char g_out[1 << 16];

/* The synth Blender scene's views whose viewing direction is within 40 degrees of view 0's,
 * written as an LLFF capture: RGB PNGs (composited on white) and poses_bounds.npy. */
static int make_llff_from_synth(const char *syn, const char *dst) {
    SceneOpts o;
    scene_opts_default(&o);
    o.dataset_type = "blender";
    Scene s;
    int rc = scene_load(&s, syn, &o);
    if (rc) fail_msg("%s: %s", syn, cn_errmsg());
    char p[1200];
    snprintf(p, sizeof p, "%s/images", dst);
    mkdir_p(p);
    double *rows = calloc((size_t)s.ncam * 17, sizeof(double));
    const double *b0 = NULL;
    int n = 0;
    for (int i = 0; i < s.ncam && n < 14; i++) {
        const Camera *c = &s.cams[i];
        const double *M = c->c2w_orig;
        double back[3] = {M[2], M[6], M[10]};
        if (!b0) b0 = M;
        double cosang = back[0] * b0[2] + back[1] * b0[6] + back[2] * b0[10];
        if (cosang < cos(40.0 / 180.0 * 3.14159265358979)) continue;
        double *r = rows + (size_t)n * 17, dist = 0;
        for (int q = 0; q < 3; q++) {
            r[q * 5 + 0] = -M[q * 4 + 1]; /* down */
            r[q * 5 + 1] = M[q * 4 + 0];  /* right */
            r[q * 5 + 2] = M[q * 4 + 2];  /* back */
            r[q * 5 + 3] = M[q * 4 + 3];
            dist += M[q * 4 + 3] * M[q * 4 + 3];
        }
        r[4] = c->h;
        r[9] = c->w;
        r[14] = c->fx;
        dist = sqrt(dist); /* the scene lies within 2.6 of the origin */
        r[15] = fmax(0.5, dist - 2.6);
        r[16] = dist + 2.6;
        snprintf(p, sizeof p, "%s/images/view_%03d.png", dst, n);
        if (img_write_png(p, c->w, c->h, 3, c->rgb)) fail_msg("%s", cn_errmsg());
        n++;
    }
    snprintf(p, sizeof p, "%s/poses_bounds.npy", dst);
    write_f8(p, rows, n, 17);
    free(rows);
    scene_free(&s);
    return n;
}

static void test_train_synth_llff(void **state) {
    (void)state;
    char syn[1024], dst[1024], run[1024];
    snprintf(syn, sizeof syn, "%s/synth", th_tmpdir());
    snprintf(dst, sizeof dst, "%s/synth_llff", th_tmpdir());
    snprintf(run, sizeof run, "%s/synth_llff_run", th_tmpdir());
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "synth --out %s --format blender --size 32 --views 60 --quiet", syn), 0);
    int n = make_llff_from_synth(syn, dst);
    print_message("forward-facing views: %d\n", n);
    assert_true(n >= 8);
    /* the loader itself */
    SceneOpts o = opts(1, 8);
    Scene s;
    load_ok(&s, dst, &o);
    for (int i = 0; i < s.ncam; i++) assert_true(s.cams[i].c2w[10] > 0.7f); /* all look down about -z */
    scene_free(&s);
    /* scene_load detects it by its poses_bounds.npy */
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "info --data %s", dst), 0);
    assert_non_null(strstr(g_out, "llff"));
    print_message("%s\n", g_out);
    int rc = th_run_clif(g_out, sizeof g_out,
                         "train --data %s --out %s --iters 20 --netdepth 2 --netwidth 32 --netdepth_fine 2 "
                         "--netwidth_fine 32 --skips [0] --multires 4 --multires_views 2 --N_samples 16 --N_importance 16 "
                         "--N_rand 256 --use_viewdirs true --raw_noise_std 1 --i_print 10 --i_weights 100000",
                         dst, run);
    if (rc != 0) fail_msg("train exited %d: %.2000s", rc, g_out);
    print_message("%s\n", g_out);
    char p[1200];
    snprintf(p, sizeof p, "%s/log.csv", run);
    assert_true(cn_file_exists(p));
    /* nerf-pytorch's fern config unchanged (factor 8: the 32 px views at 4 px, llffhold 8,
     * NDC, the full 8x256 network): a few steps */
    char fern[1024];
    snprintf(fern, sizeof fern, "%s/fern_run", th_tmpdir());
    rc = th_run_clif(g_out, sizeof g_out, "train --config configs/llff_fern.txt --datadir %s --out %s --iters 2", dst, fern);
    if (rc != 0) fail_msg("train --config configs/llff_fern.txt exited %d: %.2000s", rc, g_out);
    assert_non_null(strstr(g_out, "(llff)"));
    assert_non_null(strstr(g_out, "4x4"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_poses_bounds),
        cmocka_unit_test(test_splits),
        cmocka_unit_test(test_factor),
        cmocka_unit_test(test_ndc_rays),
        cmocka_unit_test(test_npy_variants),
        cmocka_unit_test(test_bad_npy),
        cmocka_unit_test(test_bad_images),
        cmocka_unit_test(test_train_synth_llff),
    };
    return cmocka_run_group_tests_name("llff", tests, setup, teardown);
}
