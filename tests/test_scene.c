/* test_scene.c - the dataset loaders: lego_400 (Blender) cameras and --downscale,
 * the real KLEVR metadata (cameras only), small KLEVR and transforms.json scenes
 * written here (tiny PNGs), format detection, the packed camera records and
 * `clnerf info` (with --cameras).
 * TH_NO_OCLGRIND (no kernels; runs the CLI in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"
#include "img/image.h"
#include "scene/scene.h"
#include "util/util.h"

static char out[1 << 16];

// --- helpers -----------------------------------------------------------------------------
static const char *sub_dir(const char *name) {
    static char buf[4][2048];
    static int k;
    char *b = buf[k++ & 3];
    snprintf(b, 2048, "%s/%s", th_tmpdir(), name);
    assert_int_equal(cn_mkdirs(b), 0);
    return b;
}

static void write_text(const char *dir, const char *name, const char *text) {
    char p[2300];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    assert_int_equal(cn_write_atomic(p, text, strlen(text)), 0);
}

/* A w x h x c PNG with values (seed-dependent) on the 8-bit grid. */
static void write_png(const char *dir, const char *name, int w, int h, int c, uint32_t seed, float *keep) {
    char p[2300];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    float *px = malloc(sizeof(float) * w * h * c);
    for (int i = 0; i < w * h * c; i++) px[i] = (float)(cn_rng_u32(seed, 1, (uint32_t)i) % 256) / 255.0f;
    assert_int_equal(img_write_png(p, w, h, c, px), 0);
    if (keep) memcpy(keep, px, sizeof(float) * w * h * c);
    free(px);
}

static const Camera *find_cam(const Scene *s, int split, int frame) {
    for (int i = 0; i < s->ncam; i++)
        if (s->cams[i].split == split && s->cams[i].frame == frame) return &s->cams[i];
    fail_msg("no camera split %d frame %d", split, frame);
    return NULL;
}

// --- Blender: lego_400 ----------------------------------------------------------------------
static void test_lego_cameras(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(dir, "nerf_synthetic/lego_400");
    assert_string_equal(scene_detect(dir), "blender");
    SceneOpts o;
    scene_opts_default(&o);
    o.load_images = 0;
    Scene s;
    if (scene_load(&s, dir, &o)) fail_msg("%s", cn_errmsg());
    assert_string_equal(s.format, "blender");
    assert_int_equal(s.count[SPLIT_TRAIN], 100);
    assert_int_equal(s.count[SPLIT_VAL], 100);
    assert_int_equal(s.count[SPLIT_TEST], 200);
    assert_int_equal(s.ncam, 400);
    const Camera *c = &s.cams[0];
    assert_int_equal(c->w, 400);
    assert_int_equal(c->h, 400);
    assert_true(fabsf(c->fx - 555.555f) < 0.01f && fabsf(c->fy - 555.555f) < 0.01f);
    assert_true(c->cx == 200.0f && c->cy == 200.0f);
    assert_string_equal(c->name, "r_0.png");
    assert_non_null(strstr(c->file, "train/r_0.png"));
    assert_null(c->rgb);
    assert_true(s.near == 2.0f && s.far == 6.0f && c->near == 2.0f && c->far == 6.0f);
    assert_int_equal(s.pixel_offset, 0);
    assert_int_equal(s.normalize_dirs, 0);
    assert_int_equal(s.ray_box, 0);
    assert_true(s.box_min[0] == -1.5f && s.box_max[2] == 1.5f);
    /* frame 0 of the train file; no normalisation: c2w is c2w_orig's top 3 rows */
    assert_true(fabs(c->c2w_orig[0] - -0.9999021887779236) < 1e-12);
    assert_true(fabs(c->c2w_orig[7] - 3.845470428466797) < 1e-12);
    for (int i = 0; i < s.ncam; i++)
        for (int k = 0; k < 12; k++) assert_true(s.cams[i].c2w[k] == (float)s.cams[i].c2w_orig[k]);
    const Camera *t = find_cam(&s, SPLIT_TEST, 0);
    assert_string_equal(t->name, "r_0.png"); /* not r_0_depth_0001.png */
    scene_free(&s);
}

static void test_lego_downscale(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(dir, "nerf_synthetic/lego_400");
    SceneOpts o;
    scene_opts_default(&o);
    o.downscale = 2;
    o.splits_mask = 1 << SPLIT_VAL;
    o.white_bkgd = 1;
    Scene s;
    double t0 = cn_now();
    if (scene_load(&s, dir, &o)) fail_msg("%s", cn_errmsg());
    print_message("lego_400 val split, downscale 2: loaded in %.2f s\n", cn_now() - t0);
    const Camera *c = find_cam(&s, SPLIT_VAL, 3);
    assert_int_equal(c->w, 200);
    assert_int_equal(c->h, 200);
    assert_true(fabsf(c->fx - 277.7775f) < 0.01f);
    assert_true(c->cx == 100.0f && c->cy == 100.0f);
    assert_null(find_cam(&s, SPLIT_TRAIN, 0)->rgb);
    assert_non_null(c->rgb);
    assert_non_null(c->alpha);
    /* the reference: area-average the RGBA, then composite onto white */
    Image im, sm;
    assert_int_equal(img_read(c->file, &im), 0);
    assert_int_equal(im.c, 4);
    assert_int_equal(img_downscale(&im, 2, &sm), 0);
    float *want = malloc(sizeof(float) * 200 * 200 * 3), *wa = malloc(sizeof(float) * 200 * 200);
    for (int p = 0; p < 200 * 200; p++) {
        float a = sm.px[p * 4 + 3];
        wa[p] = a;
        for (int k = 0; k < 3; k++) want[p * 3 + k] = sm.px[p * 4 + k] * a + (1.0f - a);
    }
    assert_true(th_allclose("lego rgb", c->rgb, want, 200 * 200 * 3, 1e-6, 0));
    assert_true(th_allclose("lego alpha", c->alpha, wa, 200 * 200, 0, 0));
    free(want); free(wa);
    img_free(&im); img_free(&sm);
    scene_free(&s);
}

// --- KLEVR: the real metadata (no images) -----------------------------------------------------
static void test_klevr_real_metadata(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(dir, "klevr");
    assert_string_equal(scene_detect(dir), "klevr");
    SceneOpts o;
    scene_opts_default(&o);
    o.load_images = 0;
    Scene s;
    if (scene_load(&s, dir, &o)) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.ncam, 301);
    assert_int_equal(s.count[SPLIT_TRAIN], 81);
    assert_int_equal(s.count[SPLIT_VAL], 20);
    assert_int_equal(s.count[SPLIT_TEST], 200);
    assert_int_equal(s.pixel_offset, 1);
    assert_int_equal(s.normalize_dirs, 1);
    assert_int_equal(s.ray_box, 1);
    char p[2048];
    json_error_t e;
    json_t *j = json_load_file(cn_path_join(p, sizeof p, dir, "metadata.json"), 0, &e);
    assert_non_null(j);
    json_t *cam = json_object_get(j, "camera"), *R = json_object_get(cam, "R");
    json_t *P = json_object_get(cam, "positions");
    /* camera.R is frame 0's camera-to-world 4x4 (its translation is positions[0]) */
    const Camera *c0 = find_cam(&s, SPLIT_TEST, 0);
    double want[16], got[16];
    for (int r = 0; r < 4; r++)
        for (int k = 0; k < 4; k++) want[r * 4 + k] = json_real_value(json_array_get(json_array_get(R, r), k));
    memcpy(got, c0->c2w_orig, sizeof got);
    assert_true(th_allclose_d("frame 0 c2w vs camera.R", got, want, 16, 1e-6, 0));
    for (int i = 0; i < s.ncam; i++) {
        const Camera *c = &s.cams[i];
        assert_int_equal(c->w, 256);
        assert_int_equal(c->h, 256);
        assert_true(fabsf(c->fx - 280.0f) < 1e-4f && c->fx == c->fy && c->cx == 128.0f && c->cy == 128.0f);
        char nm[32];
        snprintf(nm, sizeof nm, "rgba_%05d.png", c->frame);
        assert_string_equal(c->name, nm);
        json_t *pos = json_array_get(P, c->frame);
        for (int k = 0; k < 3; k++) {
            double pk = json_number_value(json_array_get(pos, k));
            assert_true(c->c2w_orig[k * 4 + 3] == pk);
            /* normalised: rows of diag(scale) R and scale * pos + offset */
            assert_true(fabsf(c->c2w[k * 4 + 3] - (float)(s.norm_scale[k] * pk + s.norm_offset[k])) < 1e-5f);
            for (int m = 0; m < 3; m++)
                assert_true(fabsf(c->c2w[k * 4 + m] - (float)(s.norm_scale[k] * c->c2w_orig[k * 4 + m])) < 1e-6f);
        }
        assert_true(c->near > 0 && c->far > c->near);
    }
    /* scene_boundaries [-3.1, 3.1]^2 x [-0.1, 3.1] -> [-1, 1]^3 */
    float ws[3] = {2 / 6.2f, 2 / 6.2f, 2 / 3.2f}, wo[3] = {0, 0, -3.0f / 3.2f};
    assert_true(th_allclose("norm_scale", s.norm_scale, ws, 3, 1e-6, 1e-6));
    assert_true(th_allclose("norm_offset", s.norm_offset, wo, 3, 1e-6, 1e-6));
    json_decref(j);
    scene_free(&s);
    /* with images requested, the first missing image is a clean error naming it */
    o.load_images = 1;
    assert_int_equal(scene_load(&s, dir, &o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "rgba_00"));
    assert_non_null(strstr(cn_errmsg(), "not found"));
}

// --- KLEVR: a small scene written here ------------------------------------------------------------
static void test_klevr_small(void **state) {
    (void)state;
    const char *d = sub_dir("klevr_small");
    /* frame 0: at (1, 2, 3) turned 90 degrees about z; frame 1: identity at (0, 0, 2);
     * frame 2: identity at (0.5, 0, 2); frame 3: 180 degrees about x at (0, 0, -1) */
    const double h = sqrt(0.5);
    char meta[4096];
    snprintf(meta, sizeof meta,
             "{\"metadata\": {\"width\": 8, \"height\": 6, \"num_frames\": 4},\n"
             " \"camera\": {\"focal_length\": 35.0, \"sensor_width\": 32.0,\n"
             "   \"positions\": [[1, 2, 3], [0, 0, 2], [0.5, 0, 2], [0, 0, -1]],\n"
             "   \"quaternions\": [[%.17g, 0, 0, %.17g], [1, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0]]},\n"
             " \"scene_boundaries\": {\"min\": [-2, -1, 0], \"max\": [2, 3, 1]},\n"
             " \"split_ids\": {\"train\": [0, 1, 2], \"test\": [3]}}\n",
             h, h);
    write_text(d, "metadata.json", meta);
    float px0[8 * 6 * 4], px3[8 * 6 * 3];
    write_png(d, "rgba_00000.png", 8, 6, 4, 10, px0);
    write_png(d, "rgba_00001.png", 8, 6, 4, 11, NULL);
    write_png(d, "rgba_00002.png", 8, 6, 4, 12, NULL);
    write_png(d, "00003.png", 8, 6, 3, 13, px3); /* the course copies' naming */
    float dep[8 * 6];
    for (int i = 0; i < 48; i++) dep[i] = 1.0f + 0.01f * (float)i;
    char p[2300];
    snprintf(p, sizeof p, "%s/depth_00001.tiff", d);
    assert_int_equal(img_write_float(p, 8, 6, 1, dep), 0);

    SceneOpts o;
    scene_opts_default(&o);
    Scene s;
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    assert_string_equal(s.format, "klevr");
    assert_int_equal(s.ncam, 4);
    assert_int_equal(s.count[SPLIT_TRAIN], 3);
    assert_int_equal(s.count[SPLIT_VAL], 0);
    assert_int_equal(s.count[SPLIT_TEST], 1);
    const Camera *c0 = find_cam(&s, SPLIT_TRAIN, 0), *c1 = find_cam(&s, SPLIT_TRAIN, 1);
    const Camera *c3 = find_cam(&s, SPLIT_TEST, 3);
    assert_true(fabsf(c0->fx - 8.75f) < 1e-5f); /* 35 * 8 / 32 */
    assert_string_equal(c3->name, "00003.png");
    /* 90 degrees about z: x -> y, y -> -x */
    double Rz[16] = {0, -1, 0, 1, 1, 0, 0, 2, 0, 0, 1, 3, 0, 0, 0, 1};
    assert_true(th_allclose_d("quaternion (w,x,y,z) -> c2w", c0->c2w_orig, Rz, 16, 1e-12, 0));
    double Rx[16] = {1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, -1, 0, 0, 0, 1};
    assert_true(th_allclose_d("180 about x", c3->c2w_orig, Rx, 16, 1e-12, 0));
    /* box [-2,2] x [-1,3] x [0,1] -> scale (0.5, 0.5, 2), offset (0, -0.5, -1) */
    float ws[3] = {0.5f, 0.5f, 2.0f}, wo[3] = {0.0f, -0.5f, -1.0f};
    assert_true(th_allclose("scale", s.norm_scale, ws, 3, 1e-7, 0));
    assert_true(th_allclose("offset", s.norm_offset, wo, 3, 1e-7, 0));
    float c2w0[12] = {0, -0.5f, 0, 0.5f, 0.5f, 0, 0, 0.5f, 0, 0, 2, 5};
    assert_true(th_allclose("normalised c2w", c0->c2w, c2w0, 12, 1e-6, 0));
    /* KLEVR ignores alpha: rgb is channels 0-2 as stored; alpha kept */
    float rgb0[48 * 3], a0[48];
    for (int i = 0; i < 48; i++) {
        for (int k = 0; k < 3; k++) rgb0[i * 3 + k] = px0[i * 4 + k];
        a0[i] = px0[i * 4 + 3];
    }
    assert_true(th_allclose("klevr rgb", c0->rgb, rgb0, 48 * 3, 1e-6, 0));
    assert_true(th_allclose("klevr alpha", c0->alpha, a0, 48, 1e-6, 0));
    assert_true(th_allclose("klevr rgb (3 channels)", c3->rgb, px3, 48 * 3, 1e-6, 0));
    assert_null(c3->alpha);
    /* depth: distance t along the unit ray in the original world -> t |S d| / |d| */
    assert_null(c0->depth);
    assert_non_null(c1->depth);
    for (int y = 0; y < 6; y++)
        for (int x = 0; x < 8; x++) {
            double dc[3] = {(x + 0.5 - c1->cx) / c1->fx, -(y + 0.5 - c1->cy) / c1->fy, -1};
            double dn = sqrt(dc[0] * dc[0] + dc[1] * dc[1] + dc[2] * dc[2]); /* R = I */
            double sd = sqrt(0.25 * dc[0] * dc[0] + 0.25 * dc[1] * dc[1] + 4 * dc[2] * dc[2]);
            float want = (float)(dep[y * 8 + x] * sd / dn);
            if (fabsf(c1->depth[y * 8 + x] - want) > 1e-5f * want)
                fail_msg("depth (%d, %d): %g, want %g", x, y, c1->depth[y * 8 + x], want);
        }
    /* camera 1 sits at normalised (0, -0.5, 3): outside the box, near = 2 (to z = 1) */
    assert_true(fabsf(c1->near - 2.0f) < 1e-5f);
    scene_free(&s);

    /* --downscale 2: 4x3, focal halved, depth box-averaged */
    o.downscale = 2;
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    c1 = find_cam(&s, SPLIT_TRAIN, 1);
    assert_int_equal(c1->w, 4);
    assert_int_equal(c1->h, 3);
    assert_true(fabsf(c1->fx - 4.375f) < 1e-5f && c1->cx == 2.0f && c1->cy == 1.5f);
    assert_non_null(c1->depth);
    scene_free(&s);
}

// --- transforms.json: small scenes written here ------------------------------------------------------
static void frame_json(char *buf, size_t n, const char *file_path, double tx, const char *extra) {
    snprintf(buf, n,
             "{\"file_path\": \"%s\", %s\"transform_matrix\": [[1, 0, 0, %g], [0, 0, -1, -4], [0, 1, 0, 0.5], "
             "[0, 0, 0, 1]]}",
             file_path, extra, tx);
}

static void test_transforms_every_8th(void **state) {
    (void)state;
    const char *d = sub_dir("tf_every8");
    assert_int_equal(cn_mkdirs(sub_dir("tf_every8/images")), 0);
    char js[16384] = "{\"fl_x\": 20.5, \"fl_y\": 21.0, \"cx\": 7.5, \"frames\": [\n";
    for (int i = 0; i < 10; i++) {
        char name[64], fr[512];
        snprintf(name, sizeof name, i == 3 ? "images/frame_%02d.jpg" : "images/frame_%02d.png", i);
        write_png(d, name, 16, 12, 3, (uint32_t)i, NULL); /* .jpg: an 8-bit JPEG */
        snprintf(name, sizeof name, i % 2 ? "./images/frame_%02d" : "images/frame_%02d.png", i);
        frame_json(fr, sizeof fr, name, 0.1 * i, "");
        strcat(js, fr);
        strcat(js, i < 9 ? ",\n" : "\n]}\n");
    }
    write_text(d, "transforms.json", js);
    assert_string_equal(scene_detect(d), "transforms");
    SceneOpts o;
    scene_opts_default(&o);
    o.load_images = 0;
    Scene s;
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    assert_string_equal(s.format, "transforms");
    assert_int_equal(s.count[SPLIT_TRAIN], 8);
    assert_int_equal(s.count[SPLIT_TEST], 2);
    assert_int_equal(s.count[SPLIT_VAL], 0);
    const Camera *t8 = find_cam(&s, SPLIT_TEST, 8), *c5 = find_cam(&s, SPLIT_TRAIN, 5);
    assert_string_equal(t8->name, "frame_08.png");
    assert_string_equal(c5->name, "frame_05.png"); /* extension found on disk */
    assert_string_equal(find_cam(&s, SPLIT_TRAIN, 3)->name, "frame_03.jpg");
    assert_int_equal(c5->w, 16);                   /* probed */
    assert_int_equal(c5->h, 12);
    assert_true(c5->fx == 20.5f && c5->fy == 21.0f && c5->cx == 7.5f && c5->cy == 6.0f);
    assert_true(c5->near == 2.0f && c5->far == 6.0f);
    assert_true(fabs(c5->c2w_orig[3] - 0.5) < 1e-12 && c5->c2w[7] == -4.0f);
    assert_int_equal(s.pixel_offset, 1);
    assert_int_equal(s.normalize_dirs, 0);
    scene_free(&s);
    o.test_every = 0; /* no test split; decode every image (the JPEG too) */
    o.load_images = 1;
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.count[SPLIT_TRAIN], 10);
    scene_free(&s);
}


/* SUB/transforms.json listing n frames SUB/images/PREFIX_NN.png (w x h RGB, seeds seed +
 * i; their values into keep, w*h*3 floats a frame), one pose apart each; returns SUB's path. */
static const char *frames_dir(const char *sub, const char *prefix, int n, int w, int h, uint32_t seed, float *keep) {
    static char dir[4][2048];
    static int next;
    char *d = dir[next++ % 4], imgs[1100];
    snprintf(d, sizeof dir[0], "%s", sub_dir(sub));
    snprintf(imgs, sizeof imgs, "%s/images", sub);
    assert_int_equal(cn_mkdirs(sub_dir(imgs)), 0);
    char js[32768] = "{\"fl_x\": 20.5, \"fl_y\": 21.0, \"frames\": [\n";
    for (int i = 0; i < n; i++) {
        char name[64], fr[512];
        snprintf(name, sizeof name, "images/%s_%02d.png", prefix, i);
        write_png(d, name, w, h, 3, seed + (uint32_t)i, keep + (size_t)i * w * h * 3);
        frame_json(fr, sizeof fr, name, 0.1 * i, "");
        strcat(js, fr);
        strcat(js, i < n - 1 ? ",\n" : "\n]}\n");
    }
    write_text(d, "transforms.json", js);
    return d;
}

/* Camera c's n pixel values are those written (within 1e-6). */
static void expect_pixels(const Camera *c, const float *keep, int n) {
    for (int p = 0; p < n; p++)
        if (fabsf(c->rgb[p] - keep[p]) > 1e-6f) fail_msg("%s: pixel value %d is %g, written %g", c->name, p, c->rgb[p], keep[p]);
}

/* The images are decoded by several threads (scene.c): each camera still gets its own
 * pixels, and of two images that cannot be decoded (a valid header, a truncated body)
 * the error names the first listed, whichever thread met it first. */
static void test_transforms_parallel_decode(void **state) {
    (void)state;
    enum { N = 24, W = 20, H = 14 };
    static float keep[N][W * H * 3];
    const char *d = frames_dir("tf_par", "f", N, W, H, 100, keep[0]);
    SceneOpts o;
    scene_opts_default(&o);
    o.test_every = 0;
    Scene s;
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.ncam, N);
    for (int i = 0; i < N; i++) {
        expect_pixels(find_cam(&s, SPLIT_TRAIN, i), keep[i], W * H * 3);
    }
    scene_free(&s);
    for (int i = 5; i < N; i += 12) { /* f_05 and f_17: cut after the header */
        char p[2300];
        snprintf(p, sizeof p, "%s/images/f_%02d.png", d, i);
        FILE *f = fopen(p, "r+b");
        assert_non_null(f);
        assert_int_equal(ftruncate(fileno(f), 120), 0);
        fclose(f);
    }
    for (int rep = 0; rep < 4; rep++) {
        cn_errclear();
        assert_int_equal(scene_load(&s, d, &o), CN_EINPUT);
        if (!strstr(cn_errmsg(), "f_05.png")) fail_msg("the error names another image: %s", cn_errmsg());
    }
}

/* pick_every / pick_max (a render's --every K --max-views M): of the wanted split only
 * the cameras render_views takes get pixels, the same as a full load's; the others keep
 * their size and pose, no pixels, and are not "without an image"; other splits none. */
static void test_transforms_pick(void **state) {
    (void)state;
    enum { N = 24, W = 12, H = 10 };
    static float keep[N][W * H * 3];
    const char *d = frames_dir("tf_pick", "p", N, W, H, 300, keep[0]);
    SceneOpts o;
    scene_opts_default(&o);
    o.test_every = 4; /* frames 0, 4, ..., 20 are the test split (6) */
    o.splits_mask = 1 << SPLIT_TEST;
    const int every[3] = {1, 2, 4}, maxv[3] = {0, 2, 0};
    for (int c = 0; c < 3; c++) {
        o.pick_every = every[c];
        o.pick_max = maxv[c];
        Scene s;
        if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
        assert_int_equal(s.count[SPLIT_TEST], 6);
        int k = 0, loaded = 0;
        for (int i = 0; i < s.ncam; i++) {
            const Camera *cm = &s.cams[i];
            assert_int_equal(cm->no_image, 0);
            assert_int_equal(cm->w, W);
            if (cm->split != SPLIT_TEST) { assert_null(cm->rgb); continue; }
            int want = k++ % every[c] == 0 && (maxv[c] == 0 || loaded < maxv[c]);
            if (!want) { assert_null(cm->rgb); continue; }
            assert_non_null(cm->rgb);
            loaded++;
            expect_pixels(cm, keep[cm->frame], W * H * 3);
        }
        assert_int_equal(loaded, c == 0 ? 6 : c == 1 ? 2 : 2);
        /* the consumers' choice (render_views, eval) is scene_pick's: the same cameras */
        int idx[N], n = scene_pick(&s, SPLIT_TEST, every[c], maxv[c], idx);
        assert_int_equal(n, loaded);
        for (int j = 0; j < n; j++) assert_non_null(s.cams[idx[j]].rgb);
        /* the loader read every header for the size (no w/h in the file): probe_rest reads none again */
        for (int i = 0; i < s.ncam; i++) assert_int_equal(s.cams[i].header_read, 1);
        scene_free(&s);
    }
    /* the training's choice: all of the train split, of the test split pick_views spread
     * over it (every 6 / 2 = 3rd, at most 2: test frames 0 and 12) */
    o.pick_every = o.pick_max = 0;
    o.splits_mask = 1 << SPLIT_TRAIN | 1 << SPLIT_TEST;
    o.pick_split = SPLIT_TEST;
    o.pick_views = 2;
    Scene s;
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    int ntrain = 0, ntest = 0;
    for (int i = 0; i < s.ncam; i++) {
        const Camera *cm = &s.cams[i];
        int want = cm->split == SPLIT_TRAIN || cm->frame == 0 || cm->frame == 12;
        if (!want) { assert_null(cm->rgb); continue; }
        assert_non_null(cm->rgb);
        expect_pixels(cm, keep[cm->frame], W * H * 3);
        ntrain += cm->split == SPLIT_TRAIN;
        ntest += cm->split == SPLIT_TEST;
    }
    assert_int_equal(ntrain, 18);
    assert_int_equal(ntest, 2);
    int idx[N];
    assert_int_equal(scene_pick(&s, SPLIT_TEST, scene_spread(s.count[SPLIT_TEST], 2), 2, idx), 2);
    assert_int_equal(s.cams[idx[0]].frame, 0);
    assert_int_equal(s.cams[idx[1]].frame, 12);
    scene_free(&s);
}

/* A scene of n zeroed cameras (c, the caller's), the rest zero too. */
static Scene hand_scene(Camera *c, int n) {
    Scene s;
    memset(&s, 0, sizeof s);
    memset(c, 0, (size_t)n * sizeof *c);
    s.cams = c;
    s.ncam = n;
    return s;
}

/* scene_pick over a hand-made split pattern: every, most, one split or all, and the
 * counted-only form; scene_spread's max(1, n / views). */
static void test_scene_pick(void **state) {
    (void)state;
    Camera cams[10];
    Scene s = hand_scene(cams, 10);
    const int split[10] = {0, 2, 2, 0, 2, 1, 2, 2, 0, 2}; /* test cameras: 1 2 4 6 7 9 */
    for (int i = 0; i < 10; i++) cams[i].split = split[i];
    int idx[10];
    assert_int_equal(scene_pick(&s, SPLIT_TEST, 2, 0, idx), 3);
    assert_int_equal(idx[0], 1); assert_int_equal(idx[1], 4); assert_int_equal(idx[2], 7);
    assert_int_equal(scene_pick(&s, SPLIT_TEST, 2, 2, idx), 2);
    assert_int_equal(idx[1], 4);
    assert_int_equal(scene_pick(&s, SPLIT_TEST, 0, 0, NULL), 6); /* every < 1: each */
    assert_int_equal(scene_pick(&s, -1, 3, 0, idx), 4);            /* every camera: 0 3 6 9 */
    assert_int_equal(idx[0], 0); assert_int_equal(idx[1], 3); assert_int_equal(idx[3], 9);
    assert_int_equal(scene_pick(&s, SPLIT_VAL, 1, 5, idx), 1);
    assert_int_equal(idx[0], 5);
    assert_int_equal(scene_spread(200, 25), 8);
    assert_int_equal(scene_spread(30, 25), 1);
    assert_int_equal(scene_spread(6, 0), 1);
}

/* A listed image that is missing: an error naming it, or with skip_missing the frame
 * is dropped (instant-ngp drops such frames silently). */
static void test_transforms_skip_missing(void **state) {
    (void)state;
    const char *d = sub_dir("tf_missing");
    assert_int_equal(cn_mkdirs(sub_dir("tf_missing/images")), 0);
    char js[16384] = "{\"fl_x\": 20.5, \"fl_y\": 21.0, \"w\": 16, \"h\": 12, \"frames\": [\n";
    for (int i = 0; i < 10; i++) {
        char name[64], fr[512];
        snprintf(name, sizeof name, "images/frame_%02d.png", i);
        if (i != 4 && i != 7) write_png(d, name, 16, 12, 3, (uint32_t)i, NULL);
        frame_json(fr, sizeof fr, name, 0.1 * i, "");
        strcat(js, fr);
        strcat(js, i < 9 ? ",\n" : "\n]}\n");
    }
    write_text(d, "transforms.json", js);
    SceneOpts o;
    scene_opts_default(&o);
    Scene s;
    assert_int_equal(scene_load(&s, d, &o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "frame_04.png"));
    assert_non_null(strstr(cn_errmsg(), "2 of the 10"));
    cn_errclear();
    o.skip_missing = 1;
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.ncam, 8);
    for (int i = 0; i < s.ncam; i++) {
        assert_true(strstr(s.cams[i].name, "frame_04") == NULL && strstr(s.cams[i].name, "frame_07") == NULL);
        assert_non_null(s.cams[i].rgb);
    }
    scene_free(&s);
}

static void test_transforms_lists_and_box(void **state) {
    (void)state;
    const char *d = sub_dir("tf_lists");
    char js[8192], fr[512];
    snprintf(js, sizeof js, "{\"camera_angle_x\": 1.0, \"w\": 10, \"h\": 8, \"aabb_scale\": 2, \"frames\": [\n");
    float px[4][10 * 8 * 4];
    for (int i = 0; i < 4; i++) {
        char name[64];
        snprintf(name, sizeof name, "v%d.png", i);
        write_png(d, name, 10, 8, 4, (uint32_t)(40 + i), px[i]);
        frame_json(fr, sizeof fr, name, 0.0, i == 2 ? "\"fl_x\": 30, " : "");
        strcat(js, fr);
        strcat(js, i < 3 ? ",\n" : "\n],\n");
    }
    strcat(js, "\"train_filenames\": [\"v0.png\", \"./v2.png\"], \"val_filenames\": [\"v1\"], "
               "\"test_filenames\": [\"v3.png\"]}\n");
    write_text(d, "transforms.json", js);
    SceneOpts o;
    scene_opts_default(&o);
    o.white_bkgd = 0;
    Scene s;
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.count[SPLIT_TRAIN], 2);
    assert_int_equal(s.count[SPLIT_VAL], 1);
    assert_int_equal(s.count[SPLIT_TEST], 1);
    const Camera *c0 = find_cam(&s, SPLIT_TRAIN, 0), *c2 = find_cam(&s, SPLIT_TRAIN, 2);
    find_cam(&s, SPLIT_VAL, 1);
    find_cam(&s, SPLIT_TEST, 3);
    float f = (float)(5.0 / tan(0.5));
    assert_true(fabsf(c0->fx - f) < 1e-4f && fabsf(c0->fy - f) < 1e-4f);
    assert_true(c2->fx == 30.0f && c2->fy == 30.0f); /* per-frame override, fy follows fx */
    /* aabb_scale 2: instant-ngp's cube [-0.5, 1.5]^3 mapped back by scale 0.33, offset 0.5 */
    float b = (float)(1.0 / 0.33);
    assert_true(fabsf(s.box_min[0] + b) < 1e-5f && fabsf(s.box_max[1] - b) < 1e-5f);
    assert_true(s.aabb_scale == 2.0f);
    /* camera at (0, -4, 0.5): distance to the box 4 - b, scaled by the corner ray's cosine */
    double tx = 5 / f, ty = 4 / f;
    float nz = (float)((4 - b) / sqrt(1 + tx * tx + ty * ty));
    assert_true(fabsf(c0->near - nz) < 1e-4f);
    assert_true(c0->far > 4 + b && c0->far < 4 + 2 * b);
    /* black background: rgb * alpha */
    float want[80 * 3];
    for (int p = 0; p < 80; p++)
        for (int k = 0; k < 3; k++) want[p * 3 + k] = px[0][p * 4 + k] * px[0][p * 4 + 3];
    assert_true(th_allclose("composited on black", c0->rgb, want, 80 * 3, 1e-6, 0));
    scene_free(&s);
}

static void test_transforms_split_files(void **state) {
    (void)state;
    const char *d = sub_dir("tf_splitfiles");
    char js[4096], fr[512];
    const char *sp[2] = {"train", "test"};
    for (int k = 0; k < 2; k++) {
        snprintf(js, sizeof js, "{\"fl_x\": 9, \"near\": 0.5, \"far\": 3.5, \"frames\": [");
        for (int i = 0; i < 2; i++) {
            char name[64];
            snprintf(name, sizeof name, "%s_%d.png", sp[k], i);
            write_png(d, name, 6, 6, 3, (uint32_t)(k * 10 + i), NULL);
            snprintf(name, sizeof name, "%s_%d", sp[k], i);
            frame_json(fr, sizeof fr, name, 0.0, "");
            strcat(js, fr);
            strcat(js, i ? "]}\n" : ",");
        }
        char fn[64];
        snprintf(fn, sizeof fn, "transforms_%s.json", sp[k]);
        write_text(d, fn, js);
    }
    assert_string_equal(scene_detect(d), "blender"); /* no camera_angle_x: Blender fails, transforms works */
    SceneOpts o;
    scene_opts_default(&o);
    o.load_images = 0;
    Scene s;
    assert_int_equal(scene_load(&s, d, &o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "camera_angle_x: missing"));
    o.dataset_type = "transforms";
    if (scene_load(&s, d, &o)) fail_msg("%s", cn_errmsg());
    assert_int_equal(s.count[SPLIT_TRAIN], 2);
    assert_int_equal(s.count[SPLIT_TEST], 2);
    assert_true(s.cams[0].near == 0.5f && s.cams[3].far == 3.5f && s.cams[2].fx == 9.0f);
    assert_string_equal(s.cams[3].name, "test_1.png");
    scene_free(&s);
}

// --- packed records and the CLI ---------------------------------------------------------------------
static void test_pack_cameras(void **state) {
    (void)state;
    Camera c[2];
    Scene s = hand_scene(c, 2);
    s.pixel_offset = 1; s.normalize_dirs = 0; s.ray_box = 1;
    for (int k = 0; k < 3; k++) { s.box_min[k] = -1.0f - (float)k; s.box_max[k] = 1.0f + (float)k; }
    for (int i = 0; i < 2; i++) {
        c[i].fx = 10 + i; c[i].fy = 20 + i; c[i].cx = 3; c[i].cy = 4;
        for (int k = 0; k < 12; k++) c[i].c2w[k] = (float)(k + 100 * i);
        c[i].near = 0.5f; c[i].far = 7; c[i].w = 8; c[i].h = 6;
    }
    float r[2 * CAM_FLOATS];
    scene_pack_cameras(&s, r);
    float *q = r + CAM_FLOATS;
    assert_true(q[0] == 11 && q[1] == 21 && q[2] == 3 && q[3] == 4);
    for (int k = 0; k < 12; k++) assert_true(q[4 + k] == (float)(k + 100));
    assert_true(q[16] == 0.5f && q[17] == 7 && q[18] == 8 && q[19] == 6);
    assert_true(q[20] == 1 && q[21] == 0 && q[22] == 1 && q[23] == 0);
    assert_true(q[24] == -1 && q[26] == -3 && q[27] == 1 && q[29] == 3 && q[30] == 0 && q[31] == 0);
}

static void test_info_cli(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(dir, "nerf_synthetic/lego_400");
    char args[4096], cams[2200];
    snprintf(cams, sizeof cams, "%s/lego_cams.json", th_tmpdir());
    snprintf(args, sizeof args, "info --data '%s' --cameras '%s'", dir, cams);
    assert_int_equal(th_run_cli(args, out, sizeof out), 0);
    print_message("%s", out);
    assert_non_null(strstr(out, "format         blender"));
    assert_non_null(strstr(out, "train 100, val 100, test 200"));
    assert_non_null(strstr(out, "400x400"));
    assert_non_null(strstr(out, "fx 555.556"));
    assert_non_null(strstr(out, "near 2, far 6"));
    json_error_t e;
    json_t *j = json_load_file(cams, 0, &e);
    assert_non_null(j);
    json_t *cl = json_object_get(j, "cameras");
    assert_int_equal(json_array_size(cl), 400);
    json_t *c0 = json_array_get(cl, 0);
    assert_string_equal(json_string_value(json_object_get(c0, "split")), "train");
    assert_int_equal(json_integer_value(json_object_get(c0, "width")), 400);
    double m00 = json_real_value(json_array_get(json_array_get(json_object_get(c0, "c2w"), 0), 0));
    assert_true(fabs(m00 - -0.9999021887779236) < 1e-9);
    assert_int_equal(json_array_size(json_array_get(json_object_get(c0, "c2w"), 3)), 4);
    assert_non_null(json_object_get(json_object_get(j, "normalization"), "offset"));
    json_decref(j);
    snprintf(args, sizeof args, "info --data '%s' --downscale 2", dir);
    assert_int_equal(th_run_cli(args, out, sizeof out), 0);
    assert_non_null(strstr(out, "200x200"));
    assert_non_null(strstr(out, "fx 277.778"));
    assert_int_equal(th_run_cli("info --help", out, sizeof out), 0);
    assert_non_null(strstr(out, "--downscale"));
    assert_non_null(strstr(out, "--cameras"));
    assert_int_equal(th_run_cli("info", out, sizeof out), 2);
    assert_non_null(strstr(out, "--data"));
}

static void test_info_cli_klevr(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(dir, "klevr");
    char args[4096];
    snprintf(args, sizeof args, "info --data '%s'", dir);
    assert_int_equal(th_run_cli(args, out, sizeof out), 0);
    print_message("%s", out);
    assert_non_null(strstr(out, "format         klevr"));
    assert_non_null(strstr(out, "train 81, val 20, test 200"));
    assert_non_null(strstr(out, "256x256"));
    assert_non_null(strstr(out, "fx 280.000"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_lego_cameras),
        cmocka_unit_test(test_lego_downscale),
        cmocka_unit_test(test_klevr_real_metadata),
        cmocka_unit_test(test_klevr_small),
        cmocka_unit_test(test_transforms_every_8th),
        cmocka_unit_test(test_transforms_parallel_decode),
        cmocka_unit_test(test_transforms_pick),
        cmocka_unit_test(test_scene_pick),
        cmocka_unit_test(test_transforms_skip_missing),
        cmocka_unit_test(test_transforms_lists_and_box),
        cmocka_unit_test(test_transforms_split_files),
        cmocka_unit_test(test_pack_cameras),
        cmocka_unit_test(test_info_cli),
        cmocka_unit_test(test_info_cli_klevr),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
