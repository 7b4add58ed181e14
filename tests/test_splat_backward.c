/* test_splat_backward.c - kernels/splat_bwd.cl (src/splat/backward.c) against
 * tests/ref/splat_bwd_ref.c kernel by kernel (the blend's per-entry sums from the device's
 * forward buffers; the projection's backward from the device's per-entry sums), and against
 * central finite differences of a float64 forward of the frame's loss L = sum(w rgb) +
 * sum(wa alpha) (random w, wa) for every parameter group of every Gaussian, on a 32 x 24
 * frame of SH degree 3 whose set holds: Gaussians straddling tiles, a stack of opaque ones
 * whose pixels hit the T < 1e-4 stop, one held by the 0.99 alpha cap, one with its Jacobian
 * clamped (far off the side, reaching the image), one with an SH channel clamped at 0; the
 * same bits run to run; the PyTorch autograd fixture of tests/fixtures/make_splat_grad_fixture.py. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "ref/splat_bwd_ref.h"
#include "ref/splat_ref.h"
#include "ref/splat_scene.h"
#include "splat/backward.h"
#include "splat/raster.h"
#include "util/util.h"

/* Tolerances. Kernel vs reference: the same float operations in the same order (contraction
 * off) but exp / sqrt, whose last bits may differ, so a few ulps, relative to the largest value
 * of the compared array (sums of many terms). Against finite differences of the float64 loss
 * (central, step 1e-6): the float32 gradient, per parameter group, within TOL_FD_REL of the
 * group's largest |gradient| plus TOL_FD_REL of the value itself. */
#define TOL_REF_REL 1e-5
#define TOL_FD_REL 1e-4
#define FD_STEP 1e-6

/* the test process's rasterizer on the device under test (built at the first call) */
#define raster splat_scene_raster

static SplatBackward *bwd(void) {
    static SplatBackward b;
    static int ready;
    if (!ready) {
        if (splat_backward_init(&b, th_cl()) != 0) {
            cn_report();
            fail_msg("splat_backward_init failed");
        }
        ready = 1;
    }
    return &b;
}

// ----------------------------------------------------------------------------
// the scene

static const float EYE[3] = {0.3f, -4.0f, 0.8f}, AT[3] = {0, 0, 0};

static void cam_main(SplatCamera *cam, int w, int h) {
    splat_scene_look_at(cam, EYE, AT, w, h, 1.1f * (float)w, 1.12f * (float)w, 0.5f * (float)w + 0.7f,
                        0.5f * (float)h - 0.4f);
}

static void view_point(float *p, float d, float ox, float oy) { splat_scene_view_point(EYE, AT, p, d, ox, oy); }

#define U splat_scene_uniform

enum { STACK0 = 0, NSTACK = 5, CAPPED = 5, JCLAMP = 6, SHCLAMP = 7, NSPECIAL = 8 };

static void make_scene(Splats *s, int n, uint32_t seed) {
    assert_int_equal(splats_alloc(s, n, 3), 0);
    int K = SPLAT_REST_PER_CHANNEL(3);
    for (int i = 0; i < n; i++) {
        uint32_t u = (uint32_t)i;
        for (int k = 0; k < 3; k++) {
            s->xyz[3 * i + k] = U(seed, 1 + k, u, -0.9f, 0.9f);
            s->scale[3 * i + k] = U(seed, 4 + k, u, logf(0.06f), logf(0.3f));
            s->f_dc[3 * i + k] = U(seed, 7 + k, u, -1.2f, 1.2f);
        }
        for (int j = 0; j < 3 * K; j++) s->f_rest[(size_t)i * 3 * K + j] = U(seed, 20 + j, u, -0.3f, 0.3f);
        for (int k = 0; k < 4; k++) s->rot[4 * i + k] = U(seed, 10 + k, u, -1.0f, 1.0f);
        s->rot[4 * i] += 0.3f;
        s->opacity[i] = U(seed, 14, u, -2.0f, 2.5f);
    }
    /* a stack of opaque ones on one line of sight: its pixels stop at T < 1e-4 */
    for (int j = 0; j < NSTACK; j++) {
        view_point(s->xyz + 3 * (STACK0 + j), 3.2f + 0.15f * (float)j, 0.05f + 0.01f * (float)j, -0.03f);
        for (int k = 0; k < 3; k++) s->scale[3 * (STACK0 + j) + k] = logf(0.25f + 0.02f * (float)k);
        s->opacity[STACK0 + j] = 3.2f;
    }
    view_point(s->xyz + 3 * CAPPED, 3.0f, -0.2f, 0.15f); /* alpha capped at 0.99 near its centre */
    s->opacity[CAPPED] = 7.0f;
    view_point(s->xyz + 3 * JCLAMP, 3.0f, 0.72f, 0.1f); /* t.x / t.z beyond the clamp, reaching the image */
    for (int k = 0; k < 3; k++) s->scale[3 * JCLAMP + k] = logf(0.5f);
    s->opacity[JCLAMP] = 1.0f;
    s->f_dc[3 * SHCLAMP] = -3.0f; /* red clamped at 0 */
    s->opacity[SHCLAMP] = 2.0f;
}

static double *params_d(const Splats *s) {
    int K = SPLAT_REST_PER_CHANNEL(s->sh_degree), np = 14 + 3 * K;
    double *P = malloc((size_t)s->n * np * sizeof *P);
    for (int i = 0; i < s->n; i++) {
        double *g = &P[(size_t)i * np];
        for (int k = 0; k < 3; k++) {
            g[k] = s->xyz[3 * i + k];
            g[3 + k] = s->f_dc[3 * i + k];
            g[7 + k] = s->scale[3 * i + k];
        }
        g[6] = s->opacity[i];
        for (int k = 0; k < 4; k++) g[10 + k] = s->rot[4 * i + k];
        for (int j = 0; j < 3 * K; j++) g[14 + j] = s->f_rest[(size_t)i * 3 * K + j];
    }
    return P;
}

/* The frame's forward then backward on the device; grads as rows of np (from the planes). */
typedef struct Run {
    int n, np, nkeys;
    float *grads, *g2d, *eg;
    uint8_t *vis;
} Run;

static void run_free(Run *u) {
    free(u->grads); free(u->g2d); free(u->eg); free(u->vis);
    memset(u, 0, sizeof *u);
}

static int g_deg = -1; /* the SH degree the next device_run evaluates (-1: the set's) */

static void device_run(const Splats *s, const SplatCamera *cam, const float bg[3], const float *w, const float *wa,
                       Run *u) {
    SplatRaster *r = raster();
    SplatBackward *b = bwd();
    Clx *c = r->c;
    assert_int_equal(splat_raster_upload(r, s), 0);
    if (g_deg >= 0) r->deg = g_deg;
    assert_int_equal(splat_render(r, cam, bg, NULL, NULL, NULL), 0);
    size_t npx = (size_t)cam->w * cam->h;
    cl_mem dw = clx_alloc_copy(c, w, npx * 12), dwa = wa ? clx_alloc_copy(c, wa, npx * 4) : NULL;
    size_t nf = splat_backward_grad_floats(r);
    cl_mem dg = clx_alloc(c, nf * 4), d2 = clx_alloc(c, (size_t)r->ld * 4), dv = clx_alloc(c, (size_t)r->ld);
    assert_int_equal(splat_backward(r, b, cam, bg, dw, dwa, dg, d2, dv), 0);
    u->n = s->n;
    u->np = (int)(nf / (size_t)r->ld);
    u->nkeys = r->nkeys;
    float *planes = malloc(nf * 4);
    clx_read(c, dg, planes, nf * 4);
    u->grads = malloc((size_t)u->n * u->np * 4 + 4);
    for (int i = 0; i < u->n; i++)
        for (int q = 0; q < u->np; q++) u->grads[(size_t)i * u->np + q] = planes[(size_t)q * r->ld + i];
    free(planes);
    u->g2d = malloc((size_t)u->n * 4 + 4);
    u->vis = malloc((size_t)u->n + 1);
    clx_read(c, d2, u->g2d, (size_t)u->n * 4);
    clx_read(c, dv, u->vis, (size_t)u->n);
    u->eg = malloc((size_t)(u->nkeys + 1) * REF_BWD_EG * 4);
    if (u->nkeys) clx_read(c, b->eg.m, u->eg, (size_t)u->nkeys * REF_BWD_EG * 4);
    clx_free(c, dw);
    if (dwa) clx_free(c, dwa);
    clx_free(c, dg); clx_free(c, d2); clx_free(c, dv);
}

static float *weights(size_t n, uint32_t seed) {
    float *w = malloc(n * 4);
    th_fill_uniform(w, n, seed, -1.0f, 1.0f);
    return w;
}

static float max_abs(const float *x, size_t n) {
    float m = 0;
    for (size_t i = 0; i < n; i++) m = fmaxf(m, fabsf(x[i]));
    return m;
}

// ----------------------------------------------------------------------------
// kernel by kernel against the references

static void vs_ref_one(void);

/* Both layouts of the blend's backward (the float8 one cannot run under Oclgrind's check). */
static void test_vs_ref(void **state) {
    (void)state;
    SplatBackward *b = bwd();
    int def = b->scalar;
    for (int v = th_small() ? 1 : 0; v < 2; v++) {
        b->scalar = v;
        print_message("blend backward %s\n", v ? "a pixel at a time" : "float8 halves of rows");
        vs_ref_one();
    }
    b->scalar = def;
}

static void vs_ref_one(void) {
    SplatRaster *r = raster();
    Clx *c = r->c;
    Splats s;
    make_scene(&s, th_small() ? 16 : 40, 7);
    SplatCamera cam;
    cam_main(&cam, 32, 24);
    const float bg[3] = {0.2f, 0.5f, 0.9f};
    size_t npx = 32 * 24;
    float *w = weights(npx * 3, 11), *wa = weights(npx, 12);
    Run u;
    device_run(&s, &cam, bg, w, wa, &u);
    /* the forward's buffers as the kernels read them */
    size_t n = (size_t)s.n, nk = (size_t)r->nkeys, nt = (size_t)r->tiles_x * r->tiles_y;
    float *xy = malloc(n * 16), *co = malloc(n * 16), *rgb = malloc(n * 16), *T = malloc(npx * 4);
    uint32_t *last = malloc(npx * 4), *ranges = malloc(nt * 8), *vals = malloc(nk * 4 + 4), *tl = malloc(n * 4);
    uint64_t *keys = malloc(nk * 8 + 8);
    int *rad = malloc(n * 4);
    uint8_t *cl = malloc(n);
    clx_read(c, r->g_xy.m, xy, n * 16);
    clx_read(c, r->g_conic.m, co, n * 16);
    clx_read(c, r->g_rgb.m, rgb, n * 16);
    clx_read(c, r->out_T.m, T, npx * 4);
    clx_read(c, r->out_last.m, last, npx * 4);
    clx_read(c, r->ranges.m, ranges, nt * 8);
    clx_read(c, r->vals[r->sorted].m, vals, nk * 4);
    clx_read(c, r->keys[r->sorted].m, keys, nk * 8);
    clx_read(c, r->radii.m, rad, n * 4);
    clx_read(c, r->tiles.m, tl, n * 4);
    clx_read(c, r->clamped.m, cl, n);
    float *eg = malloc((nk + 1) * REF_BWD_EG * 4);
    ref_splat_blend_bwd(32, 24, ranges, vals, xy, co, rgb, T, last, bg, w, wa, nk, eg);
    float m = max_abs(eg, nk * REF_BWD_EG);
    assert_true(m > 0);
    assert_true(th_allclose("blend backward per-entry sums", u.eg, eg, nk * REF_BWD_EG, TOL_REF_REL * m, TOL_REF_REL));
    int np = u.np;
    float *gr = malloc(n * np * 4), *g2d = malloc(n * 4);
    uint8_t *vis = malloc(n);
    /* from the device's per-entry sums: the projection's backward alone */
    ref_splat_project_bwd(&s, 3, &cam, xy, rad, tl, cl, keys, vals, ranges, u.eg, gr, g2d, vis);
    assert_memory_equal(u.vis, vis, n);
    for (int q = 0; q < np; q++) {
        float a[64], e[64];
        float *ga = malloc(n * 4), *ge = malloc(n * 4);
        for (size_t i = 0; i < n; i++) { ga[i] = u.grads[i * np + q]; ge[i] = gr[i * np + q]; }
        (void)a; (void)e;
        char what[64];
        snprintf(what, sizeof what, "projection backward, plane %d", q);
        float mq = max_abs(ge, n);
        assert_true(th_allclose(what, ga, ge, n, TOL_REF_REL * mq + 1e-30, 1e-4));
        free(ga); free(ge);
    }
    assert_true(th_allclose("densification statistic", u.g2d, g2d, n, TOL_REF_REL * max_abs(g2d, n), 1e-4));
    free(gr); free(g2d); free(vis);
    free(xy); free(co); free(rgb); free(T); free(last); free(ranges); free(vals); free(tl); free(keys); free(rad);
    free(cl); free(eg); free(w); free(wa);
    run_free(&u);
    splats_free(&s);
}

// ----------------------------------------------------------------------------
// finite differences

static const char *const GROUP[6] = {"xyz", "f_dc", "opacity", "scale", "rot", "f_rest"};
static int group_of(int q) { return q < 3 ? 0 : q < 6 ? 1 : q < 7 ? 2 : q < 10 ? 3 : q < 14 ? 4 : 5; }

/* Central differences of ref_splat_loss_d at every stored parameter (n rows of 14 + 3K). */
static float *fd_grads(const Splats *s, int deg, const SplatCamera *cam, const float bg[3], const float *w,
                       const float *wa) {
    int n = s->n, np = 14 + 3 * SPLAT_REST_PER_CHANNEL(s->sh_degree);
    size_t npx = (size_t)cam->w * cam->h, tot = (size_t)n * np;
    double *P = params_d(s), *wd = malloc(npx * 3 * 8), *wad = malloc(npx * 8);
    for (size_t i = 0; i < npx * 3; i++) wd[i] = w[i];
    for (size_t i = 0; i < npx; i++) wad[i] = wa ? wa[i] : 0.0;
    float *fd = malloc(tot * 4);
    for (size_t j = 0; j < tot; j++) {
        double v = P[j];
        P[j] = v + FD_STEP;
        double lpv = ref_splat_loss_d(n, s->sh_degree, deg, P, cam, bg, wd, wad, NULL, NULL);
        P[j] = v - FD_STEP;
        double lmv = ref_splat_loss_d(n, s->sh_degree, deg, P, cam, bg, wd, wad, NULL, NULL);
        P[j] = v;
        fd[j] = (float)((lpv - lmv) / (2 * FD_STEP));
    }
    free(P); free(wd); free(wad);
    return fd;
}

/* The device's gradients against fd, group by group, each within TOL_FD_REL of the group's
 * largest |difference| plus TOL_FD_REL relative. Returns 1 when all are close. */
static int fd_compare(const Run *u, const float *fd, int n, int np) {
    size_t tot = (size_t)n * np;
    int ok = 1;
    float *a = malloc(tot * 4), *e = malloc(tot * 4);
    for (int gi = 0; gi < 6; gi++) {
        size_t m = 0;
        for (int i = 0; i < n; i++)
            for (int q = 0; q < np; q++)
                if (group_of(q) == gi) {
                    a[m] = u->grads[(size_t)i * np + q];
                    e[m] = fd[(size_t)i * np + q];
                    m++;
                }
        float me = max_abs(e, m);
        double worst = 0;
        for (size_t k = 0; k < m; k++) worst = fmax(worst, fabs(a[k] - e[k]) / (me > 0 ? me : 1));
        char what[96];
        snprintf(what, sizeof what, "finite differences, %s (worst |err| / max|g| %.2e, max|g| %.3g)", GROUP[gi], worst,
                 me);
        print_message("%s\n", what);
        assert_true(me > 0);
        ok &= th_allclose(what, a, e, m, TOL_FD_REL * me, TOL_FD_REL);
    }
    free(a); free(e);
    return ok;
}

/* SH degree 1 evaluated on a degree-3 set, no alpha term, black background: the higher f_rest
 * get exactly 0. */
static void test_fd_deg1(void **state) {
    (void)state;
    if (th_small()) {
        print_message("SKIP under Oclgrind: finite differences are host-only float64 work\n");
        skip();
    }
    Splats s;
    make_scene(&s, 24, 21);
    SplatCamera cam;
    cam_main(&cam, 32, 24);
    const float bg[3] = {0, 0, 0};
    float *w = weights(32 * 24 * 3, 22);
    Run u;
    g_deg = 1;
    device_run(&s, &cam, bg, w, NULL, &u);
    g_deg = -1;
    float *fd = fd_grads(&s, 1, &cam, bg, w, NULL);
    assert_true(fd_compare(&u, fd, s.n, u.np));
    int K = SPLAT_REST_PER_CHANNEL(3);
    for (int i = 0; i < s.n; i++)
        for (int c = 0; c < 3; c++)
            for (int k = 3; k < K; k++) assert_true(u.grads[(size_t)i * u.np + 14 + c * K + k] == 0.0f);
    free(fd); free(w);
    run_free(&u);
    splats_free(&s);
}

/* Pixels whose list holds, past the last Gaussian blended, one that passes the skips: the
 * forward stopped there (T (1 - alpha) < 1e-4). From the reference forward. */
static int count_stopped(const Splats *s, const SplatCamera *cam, const RefSplatProj *p) {
    int tx = (cam->w + 15) / 16, ty = (cam->h + 15) / 16, W = cam->w, H = cam->h;
    size_t nk = ref_splat_keys(p, s->n, tx, ty, NULL, NULL);
    uint64_t *keys = malloc((nk + 1) * 8);
    uint32_t *vals = malloc((nk + 1) * 4), *ranges = malloc((size_t)tx * ty * 8), *last = malloc((size_t)W * H * 4);
    ref_splat_keys(p, s->n, tx, ty, keys, vals);
    ref_splat_sort(keys, vals, nk);
    ref_splat_ranges(keys, nk, tx * ty, ranges);
    const float bg[3] = {0, 0, 0};
    ref_splat_blend(W, H, ranges, vals, p, bg, NULL, NULL, NULL, NULL, last);
    int stopped = 0;
    for (int py = 0; py < H; py++)
        for (int px = 0; px < W; px++) {
            int t = (py / 16) * tx + px / 16;
            for (uint32_t j = ranges[2 * t] + last[py * W + px]; j < ranges[2 * t + 1]; j++) {
                const RefSplatProj *g = &p[vals[j]];
                float dx = g->mx - (float)px, dy = g->my - (float)py;
                float power = -0.5f * (g->conic[0] * dx * dx + g->conic[2] * dy * dy) - g->conic[1] * dx * dy;
                if (power <= 0.0f && fminf(0.99f, g->opacity * expf(power)) >= 1.0f / 255.0f) {
                    stopped++;
                    break;
                }
            }
        }
    free(keys); free(vals); free(ranges); free(last);
    return stopped;
}

static void test_fd(void **state) {
    (void)state;
    if (th_small()) {
        print_message("SKIP under Oclgrind: finite differences are host-only float64 work (test_vs_ref runs the kernels)\n");
        skip();
    }
    Splats s;
    int n = 40;
    make_scene(&s, n, 7);
    SplatCamera cam;
    cam_main(&cam, 32, 24);
    const float bg[3] = {0.2f, 0.5f, 0.9f};
    size_t npx = 32 * 24;
    float *w = weights(npx * 3, 11), *wa = weights(npx, 12);
    Run u;
    device_run(&s, &cam, bg, w, wa, &u);
    int np = u.np;
    /* the scene's cases are there */
    SplatRaster *r = raster();
    float *T = malloc(npx * 4);
    clx_read(r->c, r->out_T.m, T, npx * 4);
    RefSplatProj *pr = malloc((size_t)n * sizeof *pr);
    ref_splat_project(&s, 3, &cam, pr);
    int stopped = count_stopped(&s, &cam, pr), straddle = 0;
    for (int i = 0; i < n; i++) straddle += pr[i].tiles >= 2;
    print_message("scene: %d pixels stop at T < 1e-4, %d Gaussians straddle tiles\n", stopped, straddle);
    assert_true(stopped > 0);
    assert_true(straddle >= 3);
    /* t.x / t.z beyond the clamp, and visible */
    float lim[4];
    splat_camera_limits(&cam, lim);
    const float *g = s.xyz + 3 * JCLAMP, *R = cam.w2c;
    float tx = R[0] * g[0] + R[1] * g[1] + R[2] * g[2] + R[3], tz = R[8] * g[0] + R[9] * g[1] + R[10] * g[2] + R[11];
    assert_true(tx / tz > lim[1] && pr[JCLAMP].tiles > 0 && u.vis[JCLAMP]);
    assert_true(pr[SHCLAMP].tiles > 0 && (pr[SHCLAMP].clamped & 1));
    assert_true(pr[CAPPED].tiles > 0 && pr[CAPPED].opacity > 0.995f);
    float *fd = fd_grads(&s, 3, &cam, bg, w, wa);
    int ok = fd_compare(&u, fd, n, np);
    /* the special cases' own gradients, at their own scale */
    int special[3] = {JCLAMP, SHCLAMP, CAPPED};
    for (int k = 0; k < 3; k++) {
        int i = special[k];
        float me = max_abs(fd + (size_t)i * np, (size_t)np);
        char what[64];
        snprintf(what, sizeof what, "finite differences, Gaussian %d", i);
        ok &= th_allclose(what, u.grads + (size_t)i * np, fd + (size_t)i * np, (size_t)np, TOL_FD_REL * me, TOL_FD_REL);
    }
    /* no gradient through the clamped red channel */
    assert_true(u.grads[(size_t)SHCLAMP * np + 3] == 0.0f);
    assert_true(ok);
    free(fd); free(T); free(pr); free(w); free(wa);
    run_free(&u);
    splats_free(&s);
}

// ----------------------------------------------------------------------------
// bits, culled, bad input (a camera of another size, no forward frame)

static void test_bits(void **state) {
    (void)state;
    Splats s;
    make_scene(&s, th_small() ? 16 : 60, 9);
    SplatCamera cam;
    cam_main(&cam, 37, 29);
    const float bg[3] = {1, 1, 1};
    size_t npx = 37 * 29;
    float *w = weights(npx * 3, 3);
    Run a, b;
    device_run(&s, &cam, bg, w, NULL, &a);
    device_run(&s, &cam, bg, w, NULL, &b);
    assert_memory_equal(a.grads, b.grads, (size_t)a.n * a.np * 4);
    assert_memory_equal(a.g2d, b.g2d, (size_t)a.n * 4);
    assert_memory_equal(a.vis, b.vis, (size_t)a.n);
    /* culled Gaussians: all zero */
    RefSplatProj *pr = malloc((size_t)s.n * sizeof *pr);
    ref_splat_project(&s, 3, &cam, pr);
    int culled = 0;
    for (int i = 0; i < s.n; i++)
        if (!a.vis[i]) {
            culled++;
            for (int q = 0; q < a.np; q++) assert_true(a.grads[(size_t)i * a.np + q] == 0.0f);
            assert_true(a.g2d[i] == 0.0f);
        }
    free(pr);
    (void)culled;
    /* a camera not of the frame's size */
    SplatCamera other;
    cam_main(&other, 36, 29);
    SplatRaster *r = raster();
    cl_mem dw = clx_alloc_copy(r->c, w, npx * 12), dg = clx_alloc(r->c, splat_backward_grad_floats(r) * 4),
           d2 = clx_alloc(r->c, (size_t)r->ld * 4), dv = clx_alloc(r->c, (size_t)r->ld);
    assert_int_equal(splat_backward(r, bwd(), &other, bg, dw, NULL, dg, d2, dv), CN_EINPUT);
    cn_errclear();
    /* no forward frame yet */
    SplatRaster fresh;
    assert_int_equal(splat_raster_init(&fresh, r->c), 0);
    assert_int_equal(splat_raster_upload(&fresh, &s), 0);
    assert_int_equal(splat_backward(&fresh, bwd(), &cam, bg, dw, NULL, dg, d2, dv), CN_ERUNTIME);
    cn_errclear();
    splat_raster_free(&fresh);
    clx_free(r->c, dw); clx_free(r->c, dg); clx_free(r->c, d2); clx_free(r->c, dv);
    free(w);
    run_free(&a); run_free(&b);
    splats_free(&s);
}


// ----------------------------------------------------------------------------
// the PyTorch autograd fixture (tests/fixtures/make_splat_grad_fixture.py)

/* |clnerf - autograd| <= TOL_FIX_REL |autograd| + TOL_FIX_FLOOR max|autograd of the group| */
#define TOL_FIX_REL 1e-4
#define TOL_FIX_FLOOR 1e-5

typedef struct Rd { const unsigned char *p; size_t left; } Rd;

static void rd(Rd *r, void *dst, size_t n) {
    if (r->left < n) fail_msg("splat_grad_fixture.bin: truncated");
    memcpy(dst, r->p, n);
    r->p += n;
    r->left -= n;
}

static void test_fixture(void **state) {
    (void)state;
    const char *path = "tests/fixtures/splat/splat_grad_fixture.bin";
    size_t len = 0;
    char *buf = cn_read_file(path, &len);
    if (!buf) fail_msg("%s: %s (run the tests from the repository root)", path, cn_errmsg());
    Rd f = {(const unsigned char *)buf, len};
    char magic[8];
    int32_t hd[4];
    rd(&f, magic, 8);
    assert_memory_equal(magic, "SPLATGR1", 8);
    rd(&f, hd, sizeof hd);
    int n = hd[0], deg = hd[1], K = SPLAT_REST_PER_CHANNEL(deg), np = 14 + 3 * K;
    SplatCamera cam;
    memset(&cam, 0, sizeof cam);
    cam.w = hd[2]; cam.h = hd[3];
    float cf[4], bg[3];
    rd(&f, cf, 16);
    cam.fx = cf[0]; cam.fy = cf[1]; cam.cx = cf[2]; cam.cy = cf[3];
    rd(&f, cam.w2c, 48);
    rd(&f, bg, 12);
    Splats s;
    assert_int_equal(splats_alloc(&s, n, deg), 0);
    for (int i = 0; i < n; i++) {
        rd(&f, s.xyz + 3 * i, 12);
        rd(&f, s.f_dc + 3 * i, 12);
        rd(&f, s.f_rest + (size_t)i * 3 * K, (size_t)12 * K);
        rd(&f, s.opacity + i, 4);
        rd(&f, s.scale + 3 * i, 12);
        rd(&f, s.rot + 4 * i, 16);
    }
    size_t npx = (size_t)cam.w * cam.h;
    float *w = malloc(npx * 12), *wa = malloc(npx * 4);
    rd(&f, w, npx * 12);
    rd(&f, wa, npx * 4);
    double *ge = malloc((size_t)n * np * 8), *g2e = malloc((size_t)n * 8);
    uint8_t *ve = malloc((size_t)n);
    rd(&f, ge, (size_t)n * np * 8);
    rd(&f, g2e, (size_t)n * 8);
    rd(&f, ve, (size_t)n);
    assert_int_equal(f.left, 0);
    Run u;
    device_run(&s, &cam, bg, w, wa, &u);
    assert_int_equal(u.np, np);
    assert_memory_equal(u.vis, ve, (size_t)n);
    int ok = 1;
    double *a = malloc((size_t)n * np * 8), *e = malloc((size_t)n * np * 8);
    for (int gi = 0; gi < 6; gi++) {
        size_t m = 0;
        double me = 0, worst = 0;
        for (int i = 0; i < n; i++)
            for (int q = 0; q < np; q++)
                if (group_of(q) == gi) {
                    a[m] = u.grads[(size_t)i * np + q];
                    e[m] = ge[(size_t)i * np + q];
                    me = fmax(me, fabs(e[m]));
                    m++;
                }
        for (size_t k = 0; k < m; k++) worst = fmax(worst, fabs(a[k] - e[k]) / (fabs(e[k]) + me));
        char what[96];
        snprintf(what, sizeof what, "autograd fixture, %s (worst |err| / (|g| + max|g|) %.2e)", GROUP[gi], worst);
        print_message("%s\n", what);
        assert_true(me > 0);
        ok &= th_allclose_d(what, a, e, m, TOL_FIX_FLOOR * me, TOL_FIX_REL);
    }
    for (int i = 0; i < n; i++) a[i] = u.g2d[i];
    double m2 = 0;
    for (int i = 0; i < n; i++) m2 = fmax(m2, g2e[i]);
    ok &= th_allclose_d("autograd fixture, densification statistic", a, g2e, (size_t)n, TOL_FIX_FLOOR * m2, TOL_FIX_REL);
    assert_true(ok);
    free(a); free(e); free(ge); free(g2e); free(ve); free(w); free(wa); free(buf);
    run_free(&u);
    splats_free(&s);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_vs_ref),
        cmocka_unit_test(test_fd),
        cmocka_unit_test(test_fd_deg1),
        cmocka_unit_test(test_bits),
        cmocka_unit_test(test_fixture),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
