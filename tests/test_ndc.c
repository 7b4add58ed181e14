/* test_ndc.c - kernels/ndc.cl (NDC rays for LLFF, run by rays_generate after rays_gen)
 * against the plain-C reference tests/ref/ndc_ref.c; the reference against the NDC
 * projection in double (a world point on the ray maps onto the NDC ray, at NDC t in
 * [0, 1), the origin onto the near plane z' = -1, infinity onto z' = 1); rays of cameras
 * without the flag untouched; the camera record slots [30] [31] from
 * scene_pack_cameras; the stratified sampler on NDC's near 0, far 1. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ops.h"
#include "ref/ndc_ref.h"
#include "ref/rays_ref.h"
#include "scene/rays.h"
#include "util/util.h"

/* A forward-facing camera (OpenGL axes, looking down about -z, tilted a little) at pos,
 * w x h, focal f; NDC with near plane nn when ndc. */
static void pack_ff_camera(float *cam, uint32_t seed, int w, int h, float f, const float pos[3], int ndc, float nn) {
    memset(cam, 0, CAM_FLOATS * sizeof *cam);
    double a = 0.15 * (cn_rng_uniform(seed, 1, 0) - 0.5), b = 0.15 * (cn_rng_uniform(seed, 1, 1) - 0.5);
    double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b);
    /* R = Rx(a) Ry(b) */
    double R[9] = {cb, 0, sb, sa * sb, ca, -sa * cb, -ca * sb, sa, ca * cb};
    cam[0] = f; cam[1] = f;
    cam[2] = 0.5f * (float)w; cam[3] = 0.5f * (float)h;
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) cam[4 + 4 * r + k] = (float)R[3 * r + k];
        cam[4 + 4 * r + 3] = pos[r];
    }
    cam[16] = 1.2f; cam[17] = 7.5f;
    cam[18] = (float)w; cam[19] = (float)h;
    cam[30] = ndc ? 1.0f : 0.0f;
    cam[31] = ndc ? nn : 0.0f;
}

typedef struct {
    float *o, *d, *vd, *near, *far;
} Rays;

static void rays_alloc(Rays *r, int n) {
    r->o = calloc((size_t)n * 3, 4); r->d = calloc((size_t)n * 3, 4); r->vd = calloc((size_t)n * 3, 4);
    r->near = calloc((size_t)n, 4); r->far = calloc((size_t)n, 4);
}
static void rays_release(Rays *r) { free(r->o); free(r->d); free(r->vd); free(r->near); free(r->far); }

enum { NC = 3 };
static const float POS[NC][3] = {{0.1f, -0.05f, 0.02f}, {-0.3f, 0.2f, -0.1f}, {0.25f, 0.1f, 0.3f}};
static const int NDC[NC] = {1, 0, 1};
static const float NEAR_PLANE[NC] = {1.0f, 0.0f, 0.5f};

static void make_cams(float *cams, int w, int h) {
    for (int k = 0; k < NC; k++)
        pack_ff_camera(cams + k * CAM_FLOATS, 30 + (uint32_t)k, w, h, 0.9f * (float)w, POS[k], NDC[k], NEAR_PLANE[k]);
}

/* ids: every pixel of every camera, shuffled */
static uint32_t *all_ids(int w, int h, int *n) {
    *n = NC * w * h;
    uint32_t *ids = malloc((size_t)*n * 8);
    for (int i = 0; i < *n; i++) {
        int j = (int)((uint64_t)i * 7919 % (uint64_t)*n);
        ids[2 * i] = (uint32_t)(j / (w * h));
        ids[2 * i + 1] = (uint32_t)(j % (w * h));
    }
    return ids;
}

static void test_ndc_kernel_vs_ref(void **state) {
    (void)state;
    Clx *c = th_cl();
    int w = th_small() ? 11 : 40, h = th_small() ? 7 : 30, n;
    float cams[NC * CAM_FLOATS];
    make_cams(cams, w, h);
    uint32_t *ids = all_ids(w, h, &n);
    Rays got, ref, plain;
    rays_alloc(&got, n);
    rays_alloc(&ref, n);
    rays_alloc(&plain, n);
    ref_rays_gen(cams, ids, n, plain.o, plain.d, plain.vd, plain.near, plain.far);
    ref_rays_gen(cams, ids, n, ref.o, ref.d, ref.vd, ref.near, ref.far);
    ref_rays_ndc(cams, ids, n, ref.o, ref.d, ref.near, ref.far);

    cl_mem bc = clx_alloc_copy(c, cams, sizeof cams), bi = clx_alloc_copy(c, ids, (size_t)n * 8);
    cl_mem bo = clx_alloc(c, (size_t)n * 12), bd = clx_alloc(c, (size_t)n * 12), bv = clx_alloc(c, (size_t)n * 12);
    cl_mem bn = clx_alloc(c, (size_t)n * 4), bf = clx_alloc(c, (size_t)n * 4);
    rays_generate(c, bc, bi, n, bo, bd, bv, bn, bf);
    clx_read(c, bo, got.o, (size_t)n * 12); clx_read(c, bd, got.d, (size_t)n * 12);
    clx_read(c, bv, got.vd, (size_t)n * 12);
    clx_read(c, bn, got.near, (size_t)n * 4); clx_read(c, bf, got.far, (size_t)n * 4);
    clx_free(c, bc); clx_free(c, bi); clx_free(c, bo); clx_free(c, bd); clx_free(c, bv); clx_free(c, bn);
    clx_free(c, bf);

    assert_true(th_allclose("ndc o", got.o, ref.o, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("ndc d", got.d, ref.d, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("ndc vd", got.vd, ref.vd, (size_t)n * 3, 1e-6, 1e-5));
    assert_true(th_allclose("ndc near", got.near, ref.near, (size_t)n, 0, 0));
    assert_true(th_allclose("ndc far", got.far, ref.far, (size_t)n, 0, 0));
    int nndc = 0;
    for (int i = 0; i < n; i++) {
        int k = (int)ids[2 * i];
        /* vd is the world view direction either way */
        for (int r = 0; r < 3; r++) assert_true(ref.vd[3 * i + r] == plain.vd[3 * i + r]);
        if (!NDC[k]) { /* untouched */
            for (int r = 0; r < 3; r++)
                assert_true(ref.o[3 * i + r] == plain.o[3 * i + r] && ref.d[3 * i + r] == plain.d[3 * i + r]);
            assert_true(ref.near[i] == plain.near[i] && ref.far[i] == plain.far[i]);
            assert_true(got.near[i] == 1.2f && got.far[i] == 7.5f);
        } else {
            nndc++;
            assert_true(ref.near[i] == 0.0f && ref.far[i] == 1.0f);
        }
    }
    assert_true(nndc == 2 * w * h);
    rays_release(&got);
    rays_release(&ref);
    rays_release(&plain);
    free(ids);
}

/* The NDC projection of a world point (nerf-pytorch's, with fx for x and fy for y). */
static void ndc_point(const float *cam, const double X[3], double out[3]) {
    double nn = cam[31];
    out[0] = -2.0 * cam[0] / cam[18] * X[0] / X[2];
    out[1] = -2.0 * cam[1] / cam[19] * X[1] / X[2];
    out[2] = 1.0 + 2.0 * nn / X[2];
}

static void test_ndc_ref_projection(void **state) {
    (void)state;
    int w = 24, h = 18, n;
    float cams[NC * CAM_FLOATS];
    make_cams(cams, w, h);
    uint32_t *ids = all_ids(w, h, &n);
    Rays r, p;
    rays_alloc(&r, n);
    rays_alloc(&p, n);
    ref_rays_gen(cams, ids, n, p.o, p.d, p.vd, p.near, p.far);
    ref_rays_gen(cams, ids, n, r.o, r.d, r.vd, r.near, r.far);
    ref_rays_ndc(cams, ids, n, r.o, r.d, r.near, r.far);
    double worst = 0;
    for (int i = 0; i < n; i++) {
        const float *cam = cams + ids[2 * i] * CAM_FLOATS;
        if (cam[30] == 0.0f) continue;
        const float *o = p.o + 3 * i, *d = p.d + 3 * i, *on = r.o + 3 * i, *dn = r.d + 3 * i;
        double nn = cam[31];
        /* the origin on the near plane: z' = -1 */
        assert_true(fabs(on[2] + 1.0) < 1e-6);
        /* infinity along the ray: o' + d' = the vanishing point, z' = 1 */
        double vp[3] = {-2.0 * cam[0] / cam[18] * d[0] / d[2], -2.0 * cam[1] / cam[19] * d[1] / d[2], 1.0};
        for (int k = 0; k < 3; k++) worst = fmax(worst, fabs(on[k] + dn[k] - vp[k]));
        for (int k = 0; k < 3; k++)
            if (fabs(on[k] + dn[k] - vp[k]) > 1e-5 * (1 + fabs(vp[k])))
                fail_msg("ray %d: o' + d' [%d] = %g, the vanishing point %g", i, k, on[k] + dn[k], vp[k]);
        /* points beyond the near plane: NDC t in [0, 1), increasing with the depth */
        double t0 = -(nn + o[2]) / d[2], last = -1;
        for (double s = t0; s < t0 + 200; s = s * 2 + 0.5) {
            double X[3] = {o[0] + s * d[0], o[1] + s * d[1], o[2] + s * d[2]}, q[3];
            ndc_point(cam, X, q);
            double t = (q[2] - on[2]) / dn[2];
            if (!(t >= -1e-6 && t < 1 && t > last)) fail_msg("ray %d: depth %g has NDC t %g (last %g)", i, s, t, last);
            last = t;
            for (int k = 0; k < 2; k++) {
                double e = fabs(on[k] + t * dn[k] - q[k]);
                worst = fmax(worst, e);
                if (e > 1e-5 * (1 + fabs(q[k])))
                    fail_msg("ray %d depth %g: NDC point [%d] %g, on the NDC ray %g", i, s, k, q[k], on[k] + t * dn[k]);
            }
        }
    }
    print_message("NDC rays: worst deviation from the projection in double %.2g\n", worst);
    rays_release(&r);
    rays_release(&p);
    free(ids);
}

/* scene_pack_cameras: [30] = ndc, [31] = ndc_near (0 when ndc is off). */
static void test_pack_slots(void **state) {
    (void)state;
    Scene s;
    memset(&s, 0, sizeof s);
    s.ncam = 2;
    s.cams = calloc(2, sizeof(Camera));
    for (int k = 0; k < 2; k++) {
        s.cams[k].w = 8; s.cams[k].h = 6; s.cams[k].fx = s.cams[k].fy = 7;
    }
    float *r = calloc(2 * CAM_FLOATS, sizeof(float));
    s.ndc = 1;
    s.ndc_near = 1.0f;
    scene_pack_cameras(&s, r);
    for (int k = 0; k < 2; k++) assert_true(r[k * CAM_FLOATS + 30] == 1.0f && r[k * CAM_FLOATS + 31] == 1.0f);
    s.ndc = 0;
    scene_pack_cameras(&s, r);
    for (int k = 0; k < 2; k++) assert_true(r[k * CAM_FLOATS + 30] == 0.0f && r[k * CAM_FLOATS + 31] == 0.0f);
    free(r);
    free(s.cams);
}

/* The stratified sampler on near 0, far 1 (NDC; lindisp off): z = linspace(0, 1, S),
 * and jittered samples stay inside [0, 1] in order. */
static void test_sampler_near0(void **state) {
    (void)state;
    Clx *c = th_cl();
    enum { R = 5, S = 16 };
    float nr[R], fr[R], z[R * S];
    for (int i = 0; i < R; i++) { nr[i] = 0.0f; fr[i] = 1.0f; }
    cl_mem bn = clx_alloc_copy(c, nr, sizeof nr), bf = clx_alloc_copy(c, fr, sizeof fr), bz = clx_alloc(c, sizeof z);
    for (int perturb = 0; perturb < 2; perturb++) {
        op_sample_stratified(c, R, S, bn, bf, 0, perturb, 7, 3, bz);
        clx_read(c, bz, z, sizeof z);
        for (int i = 0; i < R; i++)
            for (int s = 0; s < S; s++) {
                float v = z[i * S + s], lin = (float)s / (S - 1);
                if (!perturb) assert_true(fabsf(v - lin) <= 1e-6f);
                assert_true(v >= 0.0f && v <= 1.0f && isfinite(v));
                if (s) assert_true(v >= z[i * S + s - 1]);
            }
    }
    clx_free(c, bn); clx_free(c, bf); clx_free(c, bz);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ndc_kernel_vs_ref),
        cmocka_unit_test(test_ndc_ref_projection),
        cmocka_unit_test(test_pack_slots),
        cmocka_unit_test(test_sampler_near0),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
