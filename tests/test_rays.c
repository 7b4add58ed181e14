/* test_rays.c - kernels/rays.cl against the plain-C reference for the three ray
 * conventions (nerf-pytorch Blender, KLEVR/jax3d with the box, transforms.json),
 * the scene_pack_cameras layout against the formula in double, and the host-side
 * (camera, pixel) id draws of src/scene/rays.c. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "ref/rays_ref.h"
#include "scene/rays.h"
#include "util/util.h"

// ---------------------------------------------------------------------------
// Helpers

/* A rotation from a seeded random unit quaternion (w, x, y, z), row-major 3x3. */
static void random_rotation(uint32_t seed, double R[9]) {
    double q[4], n = 0;
    for (int i = 0; i < 4; i++) { q[i] = 2.0 * cn_rng_uniform(seed, 5, (uint32_t)i) - 1.0; n += q[i] * q[i]; }
    n = sqrt(n);
    double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
    double m[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                   2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                   2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
    memcpy(R, m, sizeof m);
}

/* A rotation whose camera -z axis points from pos to at (z up; OpenGL axes). */
static void look_at(const float pos[3], const float at[3], double R[9]) {
    double f[3], n = 0, x[3], y[3];
    for (int i = 0; i < 3; i++) { f[i] = at[i] - pos[i]; n += f[i] * f[i]; }
    for (int i = 0; i < 3; i++) f[i] /= sqrt(n);
    x[0] = f[1]; x[1] = -f[0]; x[2] = 0; /* f x (0, 0, 1) */
    n = sqrt(x[0] * x[0] + x[1] * x[1]);
    x[0] /= n; x[1] /= n;
    y[0] = x[1] * f[2] - x[2] * f[1]; y[1] = x[2] * f[0] - x[0] * f[2]; y[2] = x[0] * f[1] - x[1] * f[0];
    for (int r = 0; r < 3; r++) { R[3 * r] = x[r]; R[3 * r + 1] = y[r]; R[3 * r + 2] = -f[r]; }
}

/* One packed camera: w x h, fx != fy, an off-centre principal point, looking at `at`
 * (or a seeded random rotation when at is NULL). */
static void pack_camera(float *cam, uint32_t seed, int w, int h, int offset, int normalize, int box,
                        const float pos[3], const float *at) {
    memset(cam, 0, CAM_FLOATS * sizeof *cam);
    double R[9];
    if (at) look_at(pos, at, R);
    else random_rotation(seed, R);
    cam[0] = 0.9f * (float)w; cam[1] = 1.1f * (float)w;
    cam[2] = 0.5f * (float)w + 1.25f; cam[3] = 0.5f * (float)h - 0.75f;
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) cam[4 + 4 * r + k] = (float)R[3 * r + k];
        cam[4 + 4 * r + 3] = pos[r];
    }
    cam[16] = 2.0f; cam[17] = 6.0f;
    cam[18] = (float)w; cam[19] = (float)h;
    cam[20] = (float)offset; cam[21] = (float)normalize; cam[22] = (float)box;
    for (int k = 0; k < 3; k++) { cam[24 + k] = -1.0f; cam[27 + k] = 1.0f; }
}

typedef struct {
    float *o, *d, *vd, *near, *far;
} RaysHost;

static void rays_host_alloc(RaysHost *r, int n) {
    r->o = calloc((size_t)n * 3, 4); r->d = calloc((size_t)n * 3, 4); r->vd = calloc((size_t)n * 3, 4);
    r->near = calloc((size_t)n, 4); r->far = calloc((size_t)n, 4);
}
static void rays_host_free(RaysHost *r) { free(r->o); free(r->d); free(r->vd); free(r->near); free(r->far); }

/* Runs the kernel over ids on packed cameras. */
static void run_kernel(cl_mem bcams, const uint32_t *ids, int n, RaysHost *got) {
    Clx *c = th_cl();
    cl_mem bids = clx_alloc_copy(c, ids, (size_t)n * 8);
    cl_mem bo = clx_alloc(c, (size_t)n * 12), bd = clx_alloc(c, (size_t)n * 12), bv = clx_alloc(c, (size_t)n * 12);
    cl_mem bn = clx_alloc(c, (size_t)n * 4), bf = clx_alloc(c, (size_t)n * 4);
    rays_generate(c, bcams, bids, n, bo, bd, bv, bn, bf);
    clx_read(c, bo, got->o, (size_t)n * 12); clx_read(c, bd, got->d, (size_t)n * 12);
    clx_read(c, bv, got->vd, (size_t)n * 12);
    clx_read(c, bn, got->near, (size_t)n * 4); clx_read(c, bf, got->far, (size_t)n * 4);
    clx_free(c, bids); clx_free(c, bo); clx_free(c, bd); clx_free(c, bv); clx_free(c, bn); clx_free(c, bf);
}

// ---------------------------------------------------------------------------
// Kernel against the reference

static void test_rays_kernel_vs_ref(void **state) {
    (void)state;
    Clx *c = th_cl();
    enum { NC = 4 };
    int w = th_small() ? 13 : 37, h = th_small() ? 9 : 23;
    /* 0: nerf-pytorch Blender (no offset, camera-z = 1); 1: KLEVR (offset, unit, box), outside
     * the box; 2: KLEVR inside the box (near clamps to 1e-10); 3: transforms.json (offset, unit) */
    const float pos[NC][3] = {{0.3f, -4.0f, 1.5f}, {2.5f, 1.7f, 0.9f}, {0.2f, -0.3f, 0.1f}, {-1.0f, 3.0f, 2.0f}};
    const int flags[NC][3] = {{0, 0, 0}, {1, 1, 1}, {1, 1, 1}, {1, 1, 0}};
    const float at1[3] = {1.2f, 1.4f, 0.0f}; /* camera 1 sees the box's edge: hits and misses */
    float cams[NC * CAM_FLOATS];
    for (int k = 0; k < NC; k++)
        pack_camera(cams + k * CAM_FLOATS, 11 + (uint32_t)k, w, h, flags[k][0], flags[k][1], flags[k][2], pos[k], k == 1 ? at1 : NULL);
    int n = NC * w * h;
    uint32_t *ids = malloc((size_t)n * 8);
    /* every pixel of every camera, in a shuffled order */
    for (int i = 0; i < n; i++) {
        int j = (int)((uint64_t)i * 7919 % (uint64_t)n);
        ids[2 * i] = (uint32_t)(j / (w * h));
        ids[2 * i + 1] = (uint32_t)(j % (w * h));
    }
    RaysHost got, ref;
    rays_host_alloc(&got, n);
    rays_host_alloc(&ref, n);
    ref_rays_gen(cams, ids, n, ref.o, ref.d, ref.vd, ref.near, ref.far);
    cl_mem bc = clx_alloc_copy(c, cams, sizeof cams);
    run_kernel(bc, ids, n, &got);
    clx_free(c, bc);
    assert_true(th_allclose("rays o", got.o, ref.o, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("rays d", got.d, ref.d, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("rays vd", got.vd, ref.vd, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("rays near", got.near, ref.near, (size_t)n, 1e-6, 1e-5));
    assert_true(th_allclose("rays far", got.far, ref.far, (size_t)n, 1e-6, 1e-5));
    /* the reference itself: the conventions, checked in double per ray */
    int miss = 0, hit = 0, hit1 = 0;
    for (int i = 0; i < n; i++) {
        const float *cam = cams + ids[2 * i] * CAM_FLOATS;
        int k = (int)ids[2 * i], x = (int)(ids[2 * i + 1] % (uint32_t)w), y = (int)(ids[2 * i + 1] / (uint32_t)w);
        double off = flags[k][0] ? 0.5 : 0.0;
        double dc[3] = {(x + off - cam[2]) / cam[0], -(y + off - cam[3]) / cam[1], -1}, dd[3], len = 0;
        for (int r = 0; r < 3; r++) {
            dd[r] = cam[4 + 4 * r] * dc[0] + cam[5 + 4 * r] * dc[1] + cam[6 + 4 * r] * dc[2];
            len += dd[r] * dd[r];
        }
        len = sqrt(len);
        for (int r = 0; r < 3; r++) {
            double want = flags[k][1] ? dd[r] / len : dd[r];
            if (fabs(ref.d[3 * i + r] - want) > 1e-5 * (1 + fabs(want))) fail_msg("ray %d d[%d] %g, want %g", i, r, ref.d[3 * i + r], want);
            if (fabs(ref.vd[3 * i + r] - dd[r] / len) > 1e-5) fail_msg("ray %d vd[%d]", i, r);
            if (ref.o[3 * i + r] != pos[k][r]) fail_msg("ray %d o[%d]", i, r);
        }
        if (!flags[k][2]) {
            assert_true(ref.near[i] == 2.0f && ref.far[i] == 6.0f);
        } else if (ref.near[i] == 1e-10f && ref.far[i] == 2e-10f) {
            miss++;
        } else {
            hit++;
            hit1 += k == 1;
            /* both ends lie on the box surface, the entry no nearer than the origin */
            for (int e = 0; e < 2; e++) {
                double t = e ? ref.far[i] : ref.near[i], m = 0;
                if (k == 2 && !e) { assert_true(ref.near[i] == 1e-10f); continue; }
                for (int r = 0; r < 3; r++) m = fmax(m, fabs(pos[k][r] + t * ref.d[3 * i + r]));
                if (fabs(m - 1) > 1e-4) fail_msg("ray %d camera %d: box %s point at max-norm %g, not 1", i, k, e ? "exit" : "entry", m);
            }
        }
    }
    print_message("KLEVR camera rays: %d hit the box (%d from outside), %d miss\n", hit, hit1, miss);
    assert_true(hit1 > 0 && miss > 0);
    rays_host_free(&got);
    rays_host_free(&ref);
    free(ids);
}

/* Rays through scene_pack_cameras + rays_upload_cameras equal the formula applied
 * to the Camera fields in double: the packed layout is what the kernel reads. */
static void test_rays_pack_layout(void **state) {
    (void)state;
    Clx *c = th_cl();
    Scene s;
    memset(&s, 0, sizeof s);
    s.ncam = 2;
    s.cams = calloc(2, sizeof(Camera));
    s.pixel_offset = 1; s.normalize_dirs = 1; s.ray_box = 1;
    s.near = 2; s.far = 6;
    for (int k = 0; k < 3; k++) { s.box_min[k] = -1; s.box_max[k] = 1; }
    int w = 8, h = 6;
    for (int k = 0; k < 2; k++) {
        Camera *cm = &s.cams[k];
        cm->w = w; cm->h = h;
        cm->fx = 7.5f + k; cm->fy = 8.25f; cm->cx = 4.1f; cm->cy = 2.9f;
        double R[9];
        random_rotation(40 + (uint32_t)k, R);
        for (int r = 0; r < 3; r++) {
            for (int q = 0; q < 3; q++) cm->c2w[4 * r + q] = (float)R[3 * r + q];
            cm->c2w[4 * r + 3] = 0.5f * (float)(r + 1) - (float)k;
        }
        cm->near = 2; cm->far = 6;
    }
    int n = 2 * w * h;
    uint32_t *ids = malloc((size_t)n * 8);
    for (int k = 0; k < 2; k++) assert_int_equal(rays_camera_ids(&s, k, 0, w * h, ids + 2 * k * w * h), w * h);
    RaysHost got;
    rays_host_alloc(&got, n);
    cl_mem bc = rays_upload_cameras(c, &s);
    run_kernel(bc, ids, n, &got);
    clx_free(c, bc);
    for (int i = 0; i < n; i++) {
        const Camera *cm = &s.cams[ids[2 * i]];
        int x = (int)(ids[2 * i + 1] % (uint32_t)w), y = (int)(ids[2 * i + 1] / (uint32_t)w);
        double dc[3] = {(x + 0.5 - cm->cx) / cm->fx, -(y + 0.5 - cm->cy) / cm->fy, -1}, dd[3], len = 0;
        for (int r = 0; r < 3; r++) {
            dd[r] = cm->c2w[4 * r] * dc[0] + cm->c2w[4 * r + 1] * dc[1] + cm->c2w[4 * r + 2] * dc[2];
            len += dd[r] * dd[r];
        }
        len = sqrt(len);
        for (int r = 0; r < 3; r++) {
            if (fabs(got.d[3 * i + r] - dd[r] / len) > 1e-5) fail_msg("ray %d: d[%d] %g, want %g", i, r, got.d[3 * i + r], dd[r] / len);
            if (fabs(got.o[3 * i + r] - cm->c2w[4 * r + 3]) > 0) fail_msg("ray %d: o[%d]", i, r);
        }
    }
    rays_host_free(&got);
    free(ids);
    free(s.cams);
}

// ---------------------------------------------------------------------------
// Host-side ids

/* A scene of cameras only: 3 train (sizes differ), 1 val. */
static void id_scene(Scene *s) {
    memset(s, 0, sizeof *s);
    s->ncam = 4;
    s->cams = calloc(4, sizeof(Camera));
    const int sz[4][2] = {{20, 10}, {16, 16}, {30, 8}, {12, 12}};
    for (int k = 0; k < 4; k++) {
        s->cams[k].w = sz[k][0]; s->cams[k].h = sz[k][1];
        s->cams[k].split = k == 2 ? SPLIT_VAL : SPLIT_TRAIN;
    }
}

static void test_sample_ids(void **state) {
    (void)state;
    Scene s;
    id_scene(&s);
    RaySampler rs;
    assert_int_equal(rays_sampler_init(&rs, &s, SPLIT_TRAIN), 0);
    assert_int_equal(rs.ncam, 3);
    assert_int_equal((int)rs.total, 200 + 256 + 144);
    enum { N = 4096 };
    uint32_t *a = malloc(N * 8), *b = malloc(N * 8);
    /* reproducible; another step gives other ids */
    rays_sample_ids(&rs, 7, 3, N, 0, 0, 0.5f, a);
    rays_sample_ids(&rs, 7, 3, N, 0, 0, 0.5f, b);
    assert_memory_equal(a, b, N * 8);
    rays_sample_ids(&rs, 7, 4, N, 0, 0, 0.5f, b);
    assert_true(memcmp(a, b, N * 8) != 0);
    /* batching: every train camera, in proportion to its pixels; never the val camera */
    int per[4] = {0};
    for (int i = 0; i < N; i++) {
        assert_true(a[2 * i] != 2 && a[2 * i] < 4);
        assert_true(a[2 * i + 1] < (uint32_t)(s.cams[a[2 * i]].w * s.cams[a[2 * i]].h));
        per[a[2 * i]]++;
    }
    for (int k = 0; k < 4; k++) {
        if (k == 2) continue;
        double want = N * (double)(s.cams[k].w * s.cams[k].h) / 600.0;
        if (fabs(per[k] - want) > 5 * sqrt(want)) fail_msg("camera %d drawn %d times, expected about %.0f", k, per[k], want);
    }
    /* no_batching: one camera per step, and several cameras over steps */
    int seen[4] = {0};
    for (int step = 0; step < 40; step++) {
        int k = rays_sample_ids(&rs, 7, step, 64, 1, 0, 0.5f, a);
        assert_true(k >= 0 && k != 2 && k < 4);
        seen[k] = 1;
        for (int i = 0; i < 64; i++) assert_int_equal(a[2 * i], (uint32_t)k);
    }
    assert_true(seen[0] && seen[1] && seen[3]);
    /* precrop: rows H/2-dH .. H/2+dH-1 (both modes), and every such pixel reachable */
    for (int nb = 0; nb < 2; nb++) {
        rays_sample_ids(&rs, 9, 10, N, nb, 500, 0.5f, a);
        int hitc[8][8] = {{0}};
        for (int i = 0; i < N; i++) {
            const Camera *cm = &s.cams[a[2 * i]];
            int x = (int)(a[2 * i + 1] % (uint32_t)cm->w), y = (int)(a[2 * i + 1] / (uint32_t)cm->w);
            int dh = (int)((cm->h / 2) * 0.5f), dw = (int)((cm->w / 2) * 0.5f);
            if (y < cm->h / 2 - dh || y >= cm->h / 2 + dh || x < cm->w / 2 - dw || x >= cm->w / 2 + dw)
                fail_msg("precrop pixel (%d, %d) of camera %u outside the crop", x, y, a[2 * i]);
            if (cm->w == 16) hitc[y - 4][x - 4]++;
        }
        if (!nb || a[0] == 1)
            for (int y = 0; y < 8; y++)
                for (int x = 0; x < 8; x++) assert_true(hitc[y][x] > 0);
    }
    /* the crop ends after precrop_iters */
    rays_sample_ids(&rs, 9, 500, N, 1, 500, 0.5f, a);
    int outside = 0;
    for (int i = 0; i < N; i++) {
        const Camera *cm = &s.cams[a[2 * i]];
        int y = (int)(a[2 * i + 1] / (uint32_t)cm->w);
        outside += y < cm->h / 4 || y >= cm->h - cm->h / 4;
    }
    assert_true(outside > 0);
    rays_sampler_free(&rs);
    assert_int_equal(rays_sampler_init(&rs, &s, SPLIT_TEST), CN_EINPUT);
    free(a); free(b);
    free(s.cams);
}

static void test_camera_ids(void **state) {
    (void)state;
    Scene s;
    id_scene(&s);
    uint32_t ids[2 * 64];
    long start = 0;
    int total = 0, m;
    while ((m = rays_camera_ids(&s, 2, start, 64, ids)) > 0) {
        for (int i = 0; i < m; i++) {
            assert_int_equal(ids[2 * i], 2u);
            assert_int_equal(ids[2 * i + 1], (uint32_t)(start + i));
        }
        start += m;
        total += m;
    }
    assert_int_equal(total, 30 * 8);
    assert_int_equal(rays_camera_ids(&s, 9, 0, 64, ids), 0);
    free(s.cams);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rays_kernel_vs_ref),
        cmocka_unit_test(test_rays_pack_layout),
        cmocka_unit_test(test_sample_ids),
        cmocka_unit_test(test_camera_ids),
    };
    return cmocka_run_group_tests_name("rays", tests, NULL, NULL);
}
