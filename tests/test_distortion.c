/* test_distortion.c - lens distortion on camera rays (issue 14): kernels/rays.cl's
 * undistortion (OPENCV radial-tangential, OPENCV_FISHEYE) against the plain-C reference
 * (tests/ref/rays_ref.c) and the double-precision host model (src/scene/distort.c);
 * the round trip (a ray's direction distorted by the forward model lands back on its
 * pixel centre); OpenCV's cv2.undistortPoints / cv2.fisheye.undistortPoints at 50
 * pixels of the fox's 1080x1920 camera (tests/fixtures/distortion_opencv.json, made by
 * make_distortion_fixture.py); dist_model 0 giving the same bits as the formula without
 * a lens; a lens that cannot be inverted (a clean CN_EINPUT at load time, and finite rays
 * from the kernel even so); the transforms.json fields (global and per frame,
 * camera_model, is_fisheye) and their errors; the fox capture; `clnerf info` and its
 * --cameras JSON read back as a pose file. */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "ref/rays_ref.h"
#include "scene/distort.h"
#include "scene/rays.h"
#include "scene/scene.h"
#include "util/util.h"

#define FIXTURE "tests/fixtures/distortion_opencv.json"

static char out[1 << 16];

// --- helpers ---------------------------------------------------------------------------------
/* A rotation from a seeded random unit quaternion, row-major 3x3 (identity for seed 0). */
static void rotation(uint32_t seed, double R[9]) {
    if (!seed) {
        static const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        memcpy(R, I, sizeof I);
        return;
    }
    double q[4], n = 0;
    for (int i = 0; i < 4; i++) { q[i] = 2.0 * cn_rng_uniform(seed, 5, (uint32_t)i) - 1.0; n += q[i] * q[i]; }
    n = sqrt(n);
    double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
    double m[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                   2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                   2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
    memcpy(R, m, sizeof m);
}

typedef struct {
    int w, h, offset, normalize, model;
    float fx, fy, cx, cy;
    float k[8];
    uint32_t rot; /* 0: identity */
} Lens;

static void pack(float *cam, const Lens *L) {
    memset(cam, 0, CAM_FLOATS * sizeof *cam);
    double R[9];
    rotation(L->rot, R);
    cam[0] = L->fx; cam[1] = L->fy; cam[2] = L->cx; cam[3] = L->cy;
    const float pos[3] = {0.25f, -1.5f, 0.75f};
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) cam[4 + 4 * r + k] = (float)R[3 * r + k];
        cam[4 + 4 * r + 3] = pos[r];
    }
    cam[16] = 2.0f; cam[17] = 6.0f;
    cam[18] = (float)L->w; cam[19] = (float)L->h;
    cam[20] = (float)L->offset; cam[21] = (float)L->normalize;
    for (int k = 0; k < 3; k++) { cam[24 + k] = -1.0f; cam[27 + k] = 1.0f; }
    cam[32] = (float)L->model;
    memcpy(cam + 33, L->k, sizeof L->k);
}

typedef struct {
    float *o, *d, *vd, *near, *far;
} RaysHost;

static void rays_alloc(RaysHost *r, int n) {
    r->o = calloc((size_t)n * 3, 4); r->d = calloc((size_t)n * 3, 4); r->vd = calloc((size_t)n * 3, 4);
    r->near = calloc((size_t)n, 4); r->far = calloc((size_t)n, 4);
}
static void rays_free(RaysHost *r) { free(r->o); free(r->d); free(r->vd); free(r->near); free(r->far); }

static void run_kernel(const float *cams, int ncam, const uint32_t *ids, int n, RaysHost *got) {
    Clx *c = th_cl();
    cl_mem bc = clx_alloc_copy(c, cams, (size_t)ncam * CAM_FLOATS * sizeof(float));
    cl_mem bids = clx_alloc_copy(c, ids, (size_t)n * 8);
    cl_mem bo = clx_alloc(c, (size_t)n * 12), bd = clx_alloc(c, (size_t)n * 12), bv = clx_alloc(c, (size_t)n * 12);
    cl_mem bn = clx_alloc(c, (size_t)n * 4), bf = clx_alloc(c, (size_t)n * 4);
    rays_generate(c, bc, bids, n, bo, bd, bv, bn, bf);
    clx_read(c, bo, got->o, (size_t)n * 12); clx_read(c, bd, got->d, (size_t)n * 12);
    clx_read(c, bv, got->vd, (size_t)n * 12);
    clx_read(c, bn, got->near, (size_t)n * 4); clx_read(c, bf, got->far, (size_t)n * 4);
    clx_free(c, bc); clx_free(c, bids); clx_free(c, bo); clx_free(c, bd); clx_free(c, bv); clx_free(c, bn);
    clx_free(c, bf);
}

/* The camera-axes direction of world direction d of packed camera cam (R^T d). */
static void to_camera(const float *cam, const float *d, double dc[3]) {
    for (int k = 0; k < 3; k++) dc[k] = cam[4 + k] * (double)d[0] + cam[8 + k] * (double)d[1] + cam[12 + k] * (double)d[2];
}

/* The lenses under test: fox-like OPENCV (mild), a strong OPENCV with k3 and
 * tangential terms on a wide image, two fisheyes (one past 90 degrees at the corners). */
static const Lens lenses[] = {
    {37, 23, 1, 0, CAM_DIST_OPENCV, 30.0f, 29.5f, 18.1f, 11.9f, {0.0578421f, -0.0805099f, 0, 0, -0.000980296f, 0.00015575f}, 0},
    {37, 23, 1, 1, CAM_DIST_OPENCV, 22.0f, 23.0f, 19.3f, 10.6f, {-0.28f, 0.09f, -0.012f, 0, 0.004f, -0.003f}, 31},
    {37, 23, 0, 0, CAM_DIST_FISHEYE, 14.0f, 14.2f, 18.4f, 11.3f, {0.0465f, -0.0143f, 0.0068f, -0.0014f}, 32},
    {37, 23, 1, 1, CAM_DIST_FISHEYE, 9.0f, 9.1f, 18.6f, 11.6f, {-0.02f, 0.004f, 0, 0}, 0},
};
#define NLENS ((int)(sizeof lenses / sizeof *lenses))

/* Every pixel of every lens (smaller under Oclgrind). */
static int all_ids(const Lens *L, int nl, uint32_t **ids) {
    int n = 0;
    for (int k = 0; k < nl; k++) n += L[k].w * L[k].h;
    *ids = malloc((size_t)n * 8);
    int m = 0;
    for (int k = 0; k < nl; k++)
        for (int p = 0; p < L[k].w * L[k].h; p++) {
            (*ids)[2 * m] = (uint32_t)k;
            (*ids)[2 * m + 1] = (uint32_t)p;
            m++;
        }
    return n;
}

static void small_lenses(Lens *L) {
    memcpy(L, lenses, sizeof lenses);
    if (!th_small()) return;
    for (int k = 0; k < NLENS; k++) {
        /* 13 x 9 with the same field of view */
        float s = 13.0f / (float)L[k].w;
        L[k].w = 13; L[k].h = 9;
        L[k].fx *= s; L[k].fy *= s; L[k].cx *= s; L[k].cy *= s;
    }
}

// --- kernel against the reference and the double model -----------------------------------------------
static void test_kernel_vs_ref(void **state) {
    (void)state;
    Lens L[NLENS];
    small_lenses(L);
    float cams[NLENS * CAM_FLOATS];
    for (int k = 0; k < NLENS; k++) pack(cams + k * CAM_FLOATS, &L[k]);
    uint32_t *ids;
    int n = all_ids(L, NLENS, &ids);
    RaysHost got, ref;
    rays_alloc(&got, n);
    rays_alloc(&ref, n);
    ref_rays_gen(cams, ids, n, ref.o, ref.d, ref.vd, ref.near, ref.far);
    run_kernel(cams, NLENS, ids, n, &got);
    /* float against float, the same operations: 1e-5 relative (+1e-6) */
    assert_true(th_allclose("lens rays o", got.o, ref.o, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("lens rays d", got.d, ref.d, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("lens rays vd", got.vd, ref.vd, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("lens rays near", got.near, ref.near, (size_t)n, 1e-6, 1e-5));
    assert_true(th_allclose("lens rays far", got.far, ref.far, (size_t)n, 1e-6, 1e-5));
    /* the reference against the double model (distort.c): camera-axes directions */
    double worst = 0;
    for (int i = 0; i < n; i++) {
        const Lens *l = &L[ids[2 * i]];
        const float *cam = cams + ids[2 * i] * CAM_FLOATS;
        int x = (int)(ids[2 * i + 1] % (uint32_t)l->w), y = (int)(ids[2 * i + 1] / (uint32_t)l->w);
        double off = l->offset ? 0.5 : 0, want[3], dc[3], len = 0;
        assert_int_equal(dist_direction(l->model, l->k, (x + off - l->cx) / l->fx, (y + off - l->cy) / l->fy, want), 0);
        for (int r = 0; r < 3; r++) len += want[r] * want[r];
        len = sqrt(len);
        to_camera(cam, ref.d + 3 * i, dc);
        for (int r = 0; r < 3; r++) {
            double w = l->normalize ? want[r] / len : want[r], e = fabs(dc[r] - w) / (1 + fabs(w));
            if (e > worst) worst = e;
            if (e > 1e-5) fail_msg("lens %d pixel (%d, %d) d_cam[%d] %.8g, double model %.8g", (int)ids[2 * i], x, y, r, dc[r], w);
            if (!isfinite(got.d[3 * i + r])) fail_msg("non-finite ray");
        }
    }
    print_message("reference vs double model: worst %.2g (relative)\n", worst);
    rays_free(&got);
    rays_free(&ref);
    free(ids);
}

// --- the round trip ---------------------------------------------------------------------------------
/* The kernel's ray through pixel (x, y), taken to camera axes and through the forward model
 * (distort.c dist_project), lands on (x + off, y + off): to 1e-4 px for each small lens and
 * for the fox's camera at --downscale 4 (270x480, fx 344); at its full 1080x1920 (fx 1375)
 * a float ulp of a normalised coordinate is already 8e-5 px, so there to 3e-4 px, and the
 * double model (distort.c) to 1e-6 px. Corners, the border and a grid of the fox. */
static void round_trip(int ds, double tol) {
    Lens L[NLENS + 1];
    small_lenses(L);
    L[NLENS] = (Lens){1080 / ds, 1920 / ds, 1, 0, CAM_DIST_OPENCV, 1375.52f / ds, 1374.49f / ds, 554.558f / ds,
                      965.268f / ds, {0.0578421f, -0.0805099f, 0, 0, -0.000980296f, 0.00015575f}, 0};
    const int FW = 1080 / ds, FH = 1920 / ds;
    float cams[(NLENS + 1) * CAM_FLOATS];
    for (int k = 0; k <= NLENS; k++) pack(cams + k * CAM_FLOATS, &L[k]);
    uint32_t *ids0;
    int n0 = all_ids(L, NLENS, &ids0);
    /* the fox: 4 corners, the border every 7 px, a grid */
    int g = th_small() ? 6 : 40, nf = 4 + (2 * FW + 2 * FH) / 7 + 2 + g * g + 8;
    uint32_t *ids = malloc((size_t)(n0 + nf) * 8);
    memcpy(ids, ids0, (size_t)n0 * 8);
    free(ids0);
    int n = n0;
#define FOXPX(c, r) do { ids[2 * n] = NLENS; ids[2 * n + 1] = (uint32_t)((r) * FW + (c)); n++; } while (0)
    FOXPX(0, 0); FOXPX(FW - 1, 0); FOXPX(0, FH - 1); FOXPX(FW - 1, FH - 1);
    for (int c = 0; c < FW; c += 7) { FOXPX(c, 0); FOXPX(c, FH - 1); }
    for (int r = 0; r < FH; r += 7) { FOXPX(0, r); FOXPX(FW - 1, r); }
    for (int a = 0; a < g; a++)
        for (int b = 0; b < g; b++) FOXPX(a * (FW - 1) / (g - 1), b * (FH - 1) / (g - 1));
#undef FOXPX
    assert_true(n <= n0 + nf);
    RaysHost got;
    rays_alloc(&got, n);
    run_kernel(cams, NLENS + 1, ids, n, &got);
    double worst[2] = {0, 0}, worst_host = 0;
    for (int i = 0; i < n; i++) {
        const Lens *l = &L[ids[2 * i]];
        int x = (int)(ids[2 * i + 1] % (uint32_t)l->w), y = (int)(ids[2 * i + 1] / (uint32_t)l->w);
        double dc[3], xd, yd, off = l->offset ? 0.5 : 0;
        to_camera(cams + ids[2 * i] * CAM_FLOATS, got.d + 3 * i, dc);
        assert_int_equal(dist_project(l->model, l->k, dc, &xd, &yd), 0);
        double u = xd * l->fx + l->cx - off, v = yd * l->fy + l->cy - off;
        double e = fmax(fabs(u - x), fabs(v - y));
        int fox = ids[2 * i] == NLENS;
        if (e > worst[fox]) worst[fox] = e;
        if (e > (fox ? tol : 1e-4))
            fail_msg("lens %d pixel (%d, %d): the ray projects to (%.6f, %.6f)", (int)ids[2 * i], x, y, u, v);
        /* the same in double */
        double dd[3];
        assert_int_equal(dist_direction(l->model, l->k, (x + off - l->cx) / l->fx, (y + off - l->cy) / l->fy, dd), 0);
        assert_int_equal(dist_project(l->model, l->k, dd, &xd, &yd), 0);
        e = fmax(fabs(xd * l->fx + l->cx - off - x), fabs(yd * l->fy + l->cy - off - y));
        worst_host = fmax(worst_host, e);
        if (e > 1e-6) fail_msg("lens %d pixel (%d, %d): the double model's round trip is off by %.3g px", (int)ids[2 * i], x, y, e);
    }
    print_message("round trip: worst %.2g px (small lenses), %.2g px (fox %dx%d), double model %.2g px\n", worst[0],
                  worst[1], FW, FH, worst_host);
    rays_free(&got);
    free(ids);
}

static void test_round_trip(void **state) {
    (void)state;
    round_trip(4, 1e-4);
    round_trip(1, 3e-4);
}

// --- OpenCV ---------------------------------------------------------------------------------------------
static double jnum(const json_t *o, const char *k) {
    json_t *v = json_object_get(o, k);
    if (!json_is_number(v)) fail_msg(FIXTURE ": %s: missing", k);
    return json_number_value(v);
}

static void test_opencv_fixture(void **state) {
    (void)state;
    json_error_t e;
    json_t *j = json_load_file(FIXTURE, 0, &e);
    if (!j) fail_msg(FIXTURE ": %s (run from the repository root)", e.text);
    json_t *cases = json_object_get(j, "cases");
    assert_int_equal(json_array_size(cases), 2);
    for (size_t ci = 0; ci < 2; ci++) {
        json_t *c = json_array_get(cases, ci), *pts = json_object_get(c, "points");
        const char *model = json_string_value(json_object_get(c, "model"));
        Lens l = {(int)jnum(c, "w"), (int)jnum(c, "h"), 1, 0, !strcmp(model, "OPENCV_FISHEYE") ? CAM_DIST_FISHEYE : CAM_DIST_OPENCV,
                  (float)jnum(c, "fx"), (float)jnum(c, "fy"), (float)jnum(c, "cx"), (float)jnum(c, "cy"), {0}, 0};
        if (l.model == CAM_DIST_OPENCV) {
            static const char *const ks[6] = {"k1", "k2", "k3", "k4", "p1", "p2"};
            for (int k = 0; k < 6; k++) l.k[k] = (float)jnum(c, ks[k]);
        } else {
            static const char *const ks[4] = {"k1", "k2", "k3", "k4"};
            for (int k = 0; k < 4; k++) l.k[k] = (float)jnum(c, ks[k]);
        }
        int n = (int)json_array_size(pts);
        assert_true(n >= 50);
        float cam[CAM_FLOATS];
        pack(cam, &l);
        uint32_t *ids = malloc((size_t)n * 8);
        double *want = malloc(sizeof(double) * 2 * n), *kern = malloc(sizeof(double) * 2 * n),
               *host = malloc(sizeof(double) * 2 * n);
        int corners = 0;
        for (int i = 0; i < n; i++) {
            json_t *p = json_array_get(pts, (size_t)i);
            int x = (int)json_number_value(json_array_get(p, 0)), y = (int)json_number_value(json_array_get(p, 1));
            ids[2 * i] = 0;
            ids[2 * i + 1] = (uint32_t)(y * l.w + x);
            want[2 * i] = json_number_value(json_array_get(p, 2));
            want[2 * i + 1] = json_number_value(json_array_get(p, 3));
            corners += (x == 0 || x == l.w - 1) && (y == 0 || y == l.h - 1);
            /* the double model, with the float coefficients the kernel sees */
            double d[3];
            assert_int_equal(dist_direction(l.model, l.k, (x + 0.5 - l.cx) / l.fx, (y + 0.5 - l.cy) / l.fy, d), 0);
            host[2 * i] = d[0] / -d[2];
            host[2 * i + 1] = d[1] / d[2];
        }
        assert_int_equal(corners, 4);
        RaysHost got;
        rays_alloc(&got, n);
        run_kernel(cam, 1, ids, n, &got);
        for (int i = 0; i < n; i++) {
            const float *d = got.d + 3 * i; /* identity rotation: camera axes */
            kern[2 * i] = (double)d[0] / -(double)d[2];
            kern[2 * i + 1] = (double)d[1] / (double)d[2]; /* image y (down) */
        }
        char what[64];
        snprintf(what, sizeof what, "%s kernel vs OpenCV", model);
        assert_true(th_allclose_d(what, kern, want, (size_t)2 * n, 1e-5, 0));
        /* the double model differs from OpenCV's only by the coefficients' float rounding */
        snprintf(what, sizeof what, "%s double model vs OpenCV", model);
        assert_true(th_allclose_d(what, host, want, (size_t)2 * n, 2e-6, 0));
        double wk = 0;
        for (int i = 0; i < 2 * n; i++) wk = fmax(wk, fabs(kern[i] - want[i]));
        print_message("%s: %d pixels, kernel vs OpenCV worst %.2g (normalised)\n", model, n, wk);
        rays_free(&got);
        free(ids); free(want); free(kern); free(host);
    }
    json_decref(j);
}

// --- no lens: the same bits -------------------------------------------------------------------------------
/* dist_model 0 ignores whatever stands in the coefficient slots, and gives the bits of the
 * lens-free formula (kernels/rays.cl before lenses, as the reference computes it). */
static void test_no_lens_bits(void **state) {
    (void)state;
    Lens L[2];
    small_lenses(L);
    L[0].model = CAM_DIST_NONE;
    L[1] = L[0];
    for (int k = 0; k < 8; k++) L[1].k[k] = 0.5f + (float)k; /* junk, ignored */
    L[1].rot = L[0].rot = 9;
    float cams[2 * CAM_FLOATS];
    for (int k = 0; k < 2; k++) pack(cams + k * CAM_FLOATS, &L[k]);
    uint32_t *ids;
    int n = all_ids(L, 2, &ids);
    RaysHost got, ref;
    rays_alloc(&got, n);
    rays_alloc(&ref, n);
    run_kernel(cams, 2, ids, n, &got);
    int half = n / 2;
    assert_memory_equal(got.d, got.d + 3 * half, (size_t)half * 12);
    assert_memory_equal(got.vd, got.vd + 3 * half, (size_t)half * 12);
    /* the lens-free formula, float, the kernel's operation order */
    for (int i = 0; i < half; i++) {
        const float *cam = cams;
        uint32_t pix = ids[2 * i + 1], w = (uint32_t)cam[18];
        float x = (float)(pix % w), y = (float)(pix / w), off = 0.5f;
        float dc0 = (x + off - cam[2]) / cam[0], dc1 = -((y + off - cam[3]) / cam[1]), dc2 = -1.0f;
        const float *m = cam + 4;
        for (int r = 0; r < 3; r++) {
            float a = m[4 * r] * dc0, b = m[4 * r + 1] * dc1, c = m[4 * r + 2] * dc2;
            ref.d[3 * i + r] = (a + b) + c;
        }
    }
    assert_memory_equal(got.d, ref.d, (size_t)half * 12);
    rays_free(&got);
    rays_free(&ref);
    free(ids);
}

// --- a lens that cannot be inverted --------------------------------------------------------------------------
static const char *sub_dir(const char *name) {
    static char buf[4][2048];
    static int k;
    char *b = buf[k++ & 3];
    snprintf(b, 2048, "%s/%s", th_tmpdir(), name);
    assert_int_equal(cn_mkdirs(b), 0);
    return b;
}

/* A transforms.json of 3 frames (w x h, fl 0.6 w) with `glob` (JSON members, may be "")
 * at the top and frames[1] carrying `frame1` (may be ""). */
static const char *write_transforms(const char *name, int w, int h, const char *glob, const char *frame1) {
    const char *dir = sub_dir(name);
    char text[8192], path[2300];
    int n = snprintf(text, sizeof text, "{\"fl_x\": %g, \"fl_y\": %g, \"w\": %d, \"h\": %d,%s%s \"frames\": [", 0.6 * w,
                     0.62 * w, w, h, glob, *glob ? "," : "");
    for (int f = 0; f < 3; f++)
        n += snprintf(text + n, sizeof text - (size_t)n,
                      "%s{\"file_path\": \"images/f%d.png\",%s%s \"transform_matrix\": [[1,0,0,%d],[0,1,0,0],[0,0,1,3],[0,0,0,1]]}",
                      f ? ", " : "", f, f == 1 ? frame1 : "", f == 1 && *frame1 ? "," : "", f);
    snprintf(text + n, sizeof text - (size_t)n, "]}\n");
    snprintf(path, sizeof path, "%s/transforms.json", dir);
    assert_int_equal(cn_write_atomic(path, text, strlen(text)), 0);
    return dir;
}

static int load(Scene *s, const char *dir) {
    SceneOpts o;
    scene_opts_default(&o);
    o.load_images = 0;
    o.test_every = 0;
    cn_errclear();
    return scene_load(s, dir, &o);
}

static void load_bad(const char *dir, const char *frag1, const char *frag2) {
    Scene s;
    int rc = load(&s, dir);
    if (rc == 0) scene_free(&s);
    if (rc != CN_EINPUT) fail_msg("%s: expected CN_EINPUT, got %d (%s)", dir, rc, cn_errmsg());
    const char *e = cn_errmsg();
    if (strchr(e, '\n')) fail_msg("message is not one line: %s", e);
    if (frag1 && !strstr(e, frag1)) fail_msg("message lacks '%s': %s", frag1, e);
    if (frag2 && !strstr(e, frag2)) fail_msg("message lacks '%s': %s", frag2, e);
    print_message("as expected: %s\n", e);
}

static void test_not_invertible(void **state) {
    (void)state;
    char want[2300];
    /* k1 = -2 on a wide image: the distorted radius peaks at r = 0.41 and the corners lie beyond it */
    const char *dir = write_transforms("fold", 64, 48, "\"k1\": -2.0", "");
    snprintf(want, sizeof want, "%s/transforms.json: k1..: the lens distortion cannot be inverted over the image (pixel ", dir);
    load_bad(dir, want, "OPENCV k1 -2");
    /* the radius falls and rises again inside the image (k2 > 0): roots past the fold */
    dir = write_transforms("fold2", 64, 48, "\"k1\": -0.305, \"k2\": 0.0345", "");
    load_bad(dir, "k1..: the lens distortion cannot be inverted over the image", NULL);
    /* a fisheye whose angle folds */
    dir = write_transforms("fold_fish", 64, 48, "\"camera_model\": \"OPENCV_FISHEYE\", \"k1\": -0.5", "");
    load_bad(dir, "k1..: the lens distortion cannot be inverted over the image", "OPENCV_FISHEYE k1 -0.5");
    /* only one frame's lens is bad: still an error, naming the file */
    dir = write_transforms("fold_frame", 64, 48, "\"k1\": 0.01", "\"k1\": -3");
    load_bad(dir, "transforms.json: k1..: the lens distortion cannot be inverted", "k1 -3");
    /* and with --downscale (the check runs on the downscaled camera) */
    {
        Scene s;
        SceneOpts o;
        scene_opts_default(&o);
        o.load_images = 0;
        o.downscale = 2;
        dir = write_transforms("fold_ds", 64, 48, "\"k1\": -2.0", "");
        assert_int_equal(scene_load(&s, dir, &o), CN_EINPUT);
        assert_non_null(strstr(cn_errmsg(), "cannot be inverted"));
    }
    /* the kernel never gives NaN, even for a camera that skipped the check */
    Lens l = {th_small() ? 16 : 64, th_small() ? 12 : 48, 1, 1, CAM_DIST_OPENCV, 38.4f, 38.4f, 32, 24, {-2.0f, 0, 0, 0, 0, 0}, 3};
    if (th_small()) { l.fx = l.fy = 9.6f; l.cx = 8; l.cy = 6; }
    Lens f = l;
    f.model = CAM_DIST_FISHEYE;
    f.k[0] = -0.5f;
    float cams[2 * CAM_FLOATS];
    pack(cams, &l);
    pack(cams + CAM_FLOATS, &f);
    Lens both[2] = {l, f};
    uint32_t *ids;
    int n = all_ids(both, 2, &ids);
    RaysHost got;
    rays_alloc(&got, n);
    run_kernel(cams, 2, ids, n, &got);
    for (int i = 0; i < 3 * n; i++)
        if (!isfinite(got.d[i]) || !isfinite(got.vd[i]) || !isfinite(got.o[i])) fail_msg("ray %d: not finite", i / 3);
    rays_free(&got);
    free(ids);
}

// --- transforms.json ----------------------------------------------------------------------------------------------
static void test_transforms_fields(void **state) {
    (void)state;
    Scene s;
    /* global OPENCV fields (the fox's), no camera_model */
    const char *dir = write_transforms("t_glob", 40, 30, "\"k1\": 0.0578421, \"k2\": -0.0805099, \"p1\": -0.000980296, \"p2\": 0.00015575", "");
    assert_int_equal(load(&s, dir), 0);
    assert_int_equal(s.ncam, 3);
    for (int i = 0; i < 3; i++) {
        assert_int_equal(s.cams[i].dist_model, CAM_DIST_OPENCV);
        const float *k = s.cams[i].dist;
        assert_true(k[0] == 0.0578421f && k[1] == -0.0805099f && k[2] == 0 && k[3] == 0 && k[4] == -0.000980296f &&
                    k[5] == 0.00015575f && k[6] == 0 && k[7] == 0);
    }
    /* packed for the kernel */
    float cams[3 * CAM_FLOATS];
    scene_pack_cameras(&s, cams);
    assert_true(cams[32] == 1.0f && cams[33] == 0.0578421f && cams[37] == -0.000980296f && cams[38] == 0.00015575f);
    scene_free(&s);
    /* per frame: a frame's value wins, field by field; a frame can drop the lens */
    dir = write_transforms("t_frame", 40, 30, "\"camera_model\": \"OPENCV\", \"k1\": 0.05, \"k3\": 0.001",
                           "\"k1\": -0.02, \"p2\": 0.001");
    assert_int_equal(load(&s, dir), 0);
    assert_true(s.cams[0].dist[0] == 0.05f && s.cams[0].dist[2] == 0.001f && s.cams[0].dist[5] == 0);
    assert_true(s.cams[1].dist[0] == -0.02f && s.cams[1].dist[2] == 0.001f && s.cams[1].dist[5] == 0.001f);
    scene_free(&s);
    dir = write_transforms("t_frame0", 40, 30, "\"k1\": 0.05", "\"k1\": 0");
    assert_int_equal(load(&s, dir), 0);
    assert_int_equal(s.cams[0].dist_model, CAM_DIST_OPENCV);
    assert_int_equal(s.cams[1].dist_model, CAM_DIST_NONE);
    scene_free(&s);
    /* all zero, or PINHOLE: no lens */
    dir = write_transforms("t_zero", 40, 30, "\"camera_model\": \"PINHOLE\", \"k1\": 0, \"k2\": 0, \"p1\": 0, \"p2\": 0", "");
    assert_int_equal(load(&s, dir), 0);
    for (int i = 0; i < 3; i++) assert_int_equal(s.cams[i].dist_model, CAM_DIST_NONE);
    scene_free(&s);
    /* OPENCV_FISHEYE: k1..k4; a fisheye even with no coefficients */
    dir = write_transforms("t_fish", 40, 30, "\"camera_model\": \"OPENCV_FISHEYE\", \"k1\": 0.04, \"k2\": -0.01, \"k3\": 0.002, \"k4\": -0.0005", "");
    assert_int_equal(load(&s, dir), 0);
    for (int i = 0; i < 3; i++) {
        assert_int_equal(s.cams[i].dist_model, CAM_DIST_FISHEYE);
        assert_true(s.cams[i].dist[0] == 0.04f && s.cams[i].dist[1] == -0.01f && s.cams[i].dist[2] == 0.002f &&
                    s.cams[i].dist[3] == -0.0005f && s.cams[i].dist[4] == 0);
    }
    scene_free(&s);
    dir = write_transforms("t_fish0", 40, 30, "\"camera_model\": \"OPENCV_FISHEYE\"", "");
    assert_int_equal(load(&s, dir), 0);
    assert_int_equal(s.cams[2].dist_model, CAM_DIST_FISHEYE);
    scene_free(&s);
    /* instant-ngp's is_fisheye, global and per frame */
    dir = write_transforms("t_ngpfish", 40, 30, "\"is_fisheye\": true, \"k1\": 0.03", "\"is_fisheye\": false");
    assert_int_equal(load(&s, dir), 0);
    assert_int_equal(s.cams[0].dist_model, CAM_DIST_FISHEYE);
    assert_true(s.cams[0].dist[0] == 0.03f);
    assert_int_equal(s.cams[1].dist_model, CAM_DIST_OPENCV);
    assert_true(s.cams[1].dist[0] == 0.03f);
    scene_free(&s);
    dir = write_transforms("t_ngpfish2", 40, 30, "", "\"is_fisheye\": true");
    assert_int_equal(load(&s, dir), 0);
    assert_int_equal(s.cams[0].dist_model, CAM_DIST_NONE);
    assert_int_equal(s.cams[1].dist_model, CAM_DIST_FISHEYE);
    scene_free(&s);
    /* the box bounds: near from the widest undistorted ray (barrel: wider than the pinhole's) */
    dir = write_transforms("t_box", 40, 30, "\"k1\": -0.1, \"aabb\": [[-1,-1,-1],[1,1,1]]", "\"k1\": 0");
    assert_int_equal(load(&s, dir), 0);
    assert_int_equal(s.bounds, SCENE_BOUNDS_BOX);
    assert_true(s.cams[0].near < s.cams[1].near * 0.99); /* frames 0 and 1 share the distance to the box */
    scene_free(&s);
}

static void test_transforms_errors(void **state) {
    (void)state;
    const char *dir = write_transforms("e_model", 40, 30, "\"camera_model\": \"EQUIRECTANGULAR\"", "");
    load_bad(dir, "transforms.json: camera_model: 'EQUIRECTANGULAR' is not supported", NULL);
    dir = write_transforms("e_model_frame", 40, 30, "", "\"camera_model\": 7");
    load_bad(dir, "transforms.json: frames[1].camera_model: expected a string", NULL);
    dir = write_transforms("e_k1", 40, 30, "\"k1\": \"big\"", "");
    load_bad(dir, "transforms.json: k1: expected a number", NULL);
    dir = write_transforms("e_k2_frame", 40, 30, "", "\"k2\": [1]");
    load_bad(dir, "transforms.json: frames[1].k2: expected a number", NULL);
    dir = write_transforms("e_fish", 40, 30, "\"is_fisheye\": \"yes\"", "");
    load_bad(dir, "transforms.json: is_fisheye: expected true or false", NULL);
    dir = write_transforms("e_fish_p", 40, 30, "\"camera_model\": \"OPENCV_FISHEYE\", \"p1\": 0.01", "");
    load_bad(dir, "transforms.json: p1: 0.01: a fisheye camera (OPENCV_FISHEYE) has no tangential terms", NULL);
    dir = write_transforms("e_conflict", 40, 30, "\"camera_model\": \"OPENCV\"", "\"is_fisheye\": true");
    load_bad(dir, "frames[1].is_fisheye: is_fisheye is true but camera_model is OPENCV", NULL);
    dir = write_transforms("e_big", 40, 30, "\"k1\": 1e300", "");
    load_bad(dir, "transforms.json: k1: 1e+300 is beyond single precision", NULL);
    dir = write_transforms("e_big_frame", 40, 30, "", "\"p2\": -1e35");
    load_bad(dir, "transforms.json: frames[1].p2: -1e+35 is beyond single precision", NULL);
}

// --- the fox ----------------------------------------------------------------------------------------------------
static void test_fox(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(dir, "fox");
    Scene s;
    for (int ds = 1; ds <= 4; ds *= 4) {
        SceneOpts o;
        scene_opts_default(&o);
        o.load_images = 0;
        o.downscale = ds;
        assert_int_equal(scene_load(&s, dir, &o), 0);
        assert_int_equal(s.ncam, 50);
        for (int i = 0; i < s.ncam; i++) {
            const Camera *c = &s.cams[i];
            assert_int_equal(c->dist_model, CAM_DIST_OPENCV);
            assert_true(c->dist[0] == 0.0578421f && c->dist[1] == -0.0805099f && c->dist[4] == -0.000980296f &&
                        c->dist[5] == 0.00015575f);
            assert_int_equal(c->w, 1080 / ds);
        }
        scene_free(&s);
    }
}

// --- clnerf info and its cameras JSON ----------------------------------------------------------------------------------
static void test_info_cameras(void **state) {
    (void)state;
    const char *dir = write_transforms("info", 40, 30, "\"k1\": 0.0578421, \"k2\": -0.0805099, \"p1\": -0.000980296, \"p2\": 0.00015575",
                                       "\"camera_model\": \"OPENCV_FISHEYE\", \"k1\": 0.04, \"k2\": -0.01, \"p1\": 0, \"p2\": 0");
    char cams[2300];
    snprintf(cams, sizeof cams, "%s/cams.json", dir);
    assert_int_equal(th_run_clif(out, sizeof out, "info --data '%s' --test_every 0 --cameras '%s'", dir, cams), 0);
    print_message("%s", out);
    assert_non_null(strstr(out, "lens           2 distinct; the first camera's: OPENCV k1 0.0578421 k2 -0.0805099 k3 0 k4 0 "
                                "p1 -0.000980296 p2 0.00015575\n"));
    /* the JSON holds the lens as transforms.json names it */
    json_error_t e;
    json_t *j = json_load_file(cams, 0, &e);
    assert_non_null(j);
    json_t *c0 = json_array_get(json_object_get(j, "cameras"), 0), *c1 = json_array_get(json_object_get(j, "cameras"), 1);
    assert_string_equal(json_string_value(json_object_get(c0, "camera_model")), "OPENCV");
    assert_true(json_real_value(json_object_get(c0, "k1")) == 0.0578421);
    assert_true(json_real_value(json_object_get(c0, "p2")) == 0.00015575);
    assert_string_equal(json_string_value(json_object_get(c1, "camera_model")), "OPENCV_FISHEYE");
    assert_null(json_object_get(c1, "p1"));
    json_decref(j);
    /* and it reads back as a pose file, lens and all */
    Scene a, b;
    assert_int_equal(load(&a, dir), 0);
    SceneOpts o;
    scene_opts_default(&o);
    assert_int_equal(scene_load_poses(&b, cams, SPLIT_TRAIN, &o), 0);
    assert_int_equal(b.ncam, 3);
    for (int i = 0; i < 3; i++) {
        assert_int_equal(b.cams[i].dist_model, a.cams[i].dist_model);
        assert_memory_equal(b.cams[i].dist, a.cams[i].dist, sizeof a.cams[i].dist);
    }
    scene_free(&a);
    scene_free(&b);
    /* a scene without a lens says so */
    dir = write_transforms("info0", 40, 30, "", "");
    assert_int_equal(th_run_clif(out, sizeof out, "info --data '%s'", dir), 0);
    assert_non_null(strstr(out, "lens           pinhole (no distortion)\n"));
    /* a lens that cannot be inverted: exit 2, one line */
    dir = write_transforms("info_bad", 64, 48, "\"k1\": -2.0", "");
    char args[2300];
    snprintf(args, sizeof args, "info --data '%s'", dir);
    assert_int_equal(th_run_cli(args, out, sizeof out), 2);
    assert_non_null(strstr(out, "k1..: the lens distortion cannot be inverted over the image (pixel "));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kernel_vs_ref),
        cmocka_unit_test(test_round_trip),
        cmocka_unit_test(test_opencv_fixture),
        cmocka_unit_test(test_no_lens_bits),
        cmocka_unit_test(test_not_invertible),
        cmocka_unit_test(test_transforms_fields),
        cmocka_unit_test(test_transforms_errors),
        cmocka_unit_test(test_fox),
        cmocka_unit_test(test_info_cameras),
    };
    return cmocka_run_group_tests_name("distortion", tests, NULL, NULL);
}
