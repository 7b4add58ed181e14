/* test_splat_raster.c - kernels/splat.cl (src/splat/raster.c) against tests/ref/splat_ref.c,
 * stage by stage: the projection (culling, EWA covariance, conic, radius, tiles, SH colour and
 * its clamp, opacity), the keys, the radix sort (and against qsort of random keys: stable), the
 * tile ranges, the blend (colour, depth, alpha, T and the last Gaussian blended); whole frames
 * on cameras of sizes that are not multiples of 16 with an off-centre principal point; the
 * same bits run to run and across the tunables; edge cases (Gaussians behind the camera, at
 * the near plane, far off-screen, huge, tiny, no visible one, an empty set); and the fixture
 * of tests/fixtures/make_splat_fixture.py (a dense float64 render by the reference's rules). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "ref/splat_ref.h"
#include "ref/splat_scene.h"
#include "splat/raster.h"
#include "util/util.h"

/* Tolerances: the kernels and references do the same float operations in the same order
 * (contraction off) except exp, log and sqrt, whose last bits may differ; so positions and
 * depths are exact, conics, opacities and colours within a few ulps, images within 1e-5. */
#define TOL_PROJ_ATOL 1e-6
#define TOL_PROJ_RTOL 1e-5
#define TOL_IMG 1e-5
#define TOL_FIXTURE 1e-4

/* the test process's rasterizer on the device under test (built at the first call) */
#define raster splat_scene_raster

// ----------------------------------------------------------------------------
// scenes

static const float EYE[3] = {0.3f, -4.0f, 0.8f}, AT[3] = {0, 0, 0};

/* fy = 1.02 fx: the tests' cameras are not square */
static void look_at(SplatCamera *cam, const float eye[3], const float at[3], int w, int h, float fx, float cx,
                    float cy) {
    splat_scene_look_at(cam, eye, at, w, h, fx, fx * 1.02f, cx, cy);
}

static void cam_main(SplatCamera *cam, int w, int h) {
    look_at(cam, EYE, AT, w, h, 1.1f * (float)w, 0.5f * (float)w, 0.5f * (float)h);
}

#define U splat_scene_uniform

/* A point at view depth d (along the main camera's axis) with lateral offsets (ox, oy) in
 * units of d. */
static void view_point(float *p, float d, float ox, float oy) { splat_scene_view_point(EYE, AT, p, d, ox, oy); }

enum { SPECIAL = 14 };

/* n Gaussians of degree deg around the origin, the first SPECIAL of them edge cases for the
 * main camera: behind it, at the near plane (just in front of and just behind 0.2), far off
 * screen (small, and huge: its rectangle reaches the image), huge (covering the image), tiny,
 * invisible (alpha < 1/255), nearly opaque, and two pairs at equal depths. */
static void make_set(Splats *s, int n, int deg, uint32_t seed) {
    assert_int_equal(splats_alloc(s, n, deg), 0);
    int K = SPLAT_REST_PER_CHANNEL(deg);
    for (int i = 0; i < n; i++) {
        uint32_t u = (uint32_t)i;
        for (int k = 0; k < 3; k++) {
            s->xyz[3 * i + k] = U(seed, 1 + k, u, -1.0f, 1.0f);
            s->scale[3 * i + k] = U(seed, 4 + k, u, logf(0.01f), logf(0.25f));
            s->f_dc[3 * i + k] = U(seed, 7 + k, u, -1.6f, 1.6f);
        }
        for (int j = 0; j < 3 * K; j++) s->f_rest[(size_t)i * 3 * K + j] = U(seed, 20 + j, u, -0.4f, 0.4f);
        for (int k = 0; k < 4; k++) s->rot[4 * i + k] = U(seed, 10 + k, u, -1.0f, 1.0f);
        s->rot[4 * i] += 0.2f; /* never a zero quaternion */
        s->opacity[i] = U(seed, 14, u, -3.0f, 4.0f);
    }
    if (n < SPECIAL) return;
    float *p = s->xyz;
    view_point(p + 0, -1.0f, 0.0f, 0.0f);          /* 0: behind the camera */
    view_point(p + 3, 0.19f, 0.01f, 0.0f);         /* 1: just behind the near plane */
    view_point(p + 6, 0.2101f, -0.02f, 0.01f);     /* 2: just in front of it */
    view_point(p + 9, 3.0f, 30.0f, 0.0f);          /* 3: far off screen, small */
    view_point(p + 12, 3.0f, -12.0f, 4.0f);        /* 4: far off screen, huge */
    for (int k = 0; k < 3; k++) s->scale[12 + k] = logf(30.0f);
    view_point(p + 15, 4.0f, 0.02f, -0.01f);       /* 5: huge, covering the image */
    for (int k = 0; k < 3; k++) s->scale[15 + k] = logf(3.0f);
    s->opacity[5] = -1.5f;
    view_point(p + 18, 3.5f, 0.05f, 0.03f);        /* 6: tiny */
    for (int k = 0; k < 3; k++) s->scale[18 + k] = logf(1e-4f);
    s->opacity[6] = 6.0f;
    s->opacity[7] = -9.0f;                         /* 7: never reaches alpha 1/255 */
    s->opacity[8] = 9.0f;                          /* 8: alpha capped at 0.99 */
    memcpy(p + 27, p + 30, 12);                    /* 9 and 10: the same depth (and place) */
    memcpy(p + 33, p + 36, 12);                    /* 11 and 12 */
    s->opacity[11] = s->opacity[12] = 5.0f;
    view_point(p + 39, 0.2f, 0.0f, 0.0f);          /* 13: on the near plane (about) */
    for (int k = 0; k < 3; k++) s->scale[39 + k] = logf(0.05f);
}

// ----------------------------------------------------------------------------
// helpers

static void read_proj(SplatRaster *r, RefSplatProj *p) {
    Clx *c = r->c;
    size_t n = (size_t)r->n;
    float *xy = malloc(n * 16 + 16), *co = malloc(n * 16 + 16), *rgb = malloc(n * 16 + 16);
    int *rad = malloc(n * 4 + 4);
    uint32_t *tl = malloc(n * 4 + 4);
    uint8_t *cl = malloc(n + 1);
    clx_read(c, r->g_xy.m, xy, n * 16);
    clx_read(c, r->g_conic.m, co, n * 16);
    clx_read(c, r->g_rgb.m, rgb, n * 16);
    clx_read(c, r->radii.m, rad, n * 4);
    clx_read(c, r->tiles.m, tl, n * 4);
    clx_read(c, r->clamped.m, cl, n);
    for (size_t i = 0; i < n; i++) {
        RefSplatProj *o = &p[i];
        o->mx = xy[4 * i]; o->my = xy[4 * i + 1]; o->depth = xy[4 * i + 2]; o->opacity = xy[4 * i + 3];
        for (int k = 0; k < 3; k++) { o->conic[k] = co[4 * i + k]; o->rgb[k] = rgb[4 * i + k]; }
        o->radius = rad[i];
        o->tiles = tl[i];
        o->clamped = cl[i];
    }
    free(xy); free(co); free(rgb); free(rad); free(tl); free(cl);
}

/* Compares the device's projection with the reference's field by field; returns the number
 * of visible Gaussians. */
static int check_proj(const RefSplatProj *got, const RefSplatProj *ref, int n) {
    float *g = malloc((size_t)n * 11 * 4 + 4), *e = malloc((size_t)n * 11 * 4 + 4);
    int vis = 0, bad = 0;
    for (int i = 0; i < n; i++) {
        if (got[i].radius != ref[i].radius || got[i].tiles != ref[i].tiles || got[i].clamped != ref[i].clamped) {
            if (bad++ < 5)
                print_error("Gaussian %d: radius %d / %d, tiles %u / %u, clamp %d / %d (device / reference)\n", i,
                            got[i].radius, ref[i].radius, got[i].tiles, ref[i].tiles, got[i].clamped, ref[i].clamped);
        }
        vis += ref[i].tiles > 0;
        const RefSplatProj *q[2] = {&got[i], &ref[i]};
        float *dst[2] = {g + 11 * i, e + 11 * i};
        for (int s = 0; s < 2; s++) {
            float v[11] = {q[s]->mx, q[s]->my, q[s]->depth, q[s]->opacity, q[s]->conic[0], q[s]->conic[1],
                           q[s]->conic[2], q[s]->rgb[0], q[s]->rgb[1], q[s]->rgb[2], 0};
            memcpy(dst[s], v, sizeof v);
        }
        /* positions and depths: the same operations, exact */
        if (memcmp(g + 11 * i, e + 11 * i, 3 * 4) && bad++ < 5)
            print_error("Gaussian %d: mean/depth %.9g %.9g %.9g, reference %.9g %.9g %.9g\n", i, g[11 * i],
                        g[11 * i + 1], g[11 * i + 2], e[11 * i], e[11 * i + 1], e[11 * i + 2]);
    }
    assert_int_equal(bad, 0);
    assert_true(th_allclose("projection (mean, depth, opacity, conic, rgb)", g, e, (size_t)n * 11, TOL_PROJ_ATOL,
                            TOL_PROJ_RTOL));
    free(g); free(e);
    return vis;
}

static uint64_t varying_bits(const uint64_t *k, size_t n) {
    uint64_t v = 0;
    for (size_t i = 1; i < n; i++) v |= k[i] ^ k[0];
    return v;
}

// ----------------------------------------------------------------------------
// stage by stage

static void stages_one(const Splats *s, const SplatCamera *cam, const float bg[3]) {
    SplatRaster *r = raster();
    Clx *c = r->c;
    int n = s->n, tx = (cam->w + 15) / 16, ty = (cam->h + 15) / 16, nt = tx * ty;
    assert_int_equal(splat_raster_upload(r, s), 0);
    assert_int_equal(splat_project(r, cam), 0);
    RefSplatProj *got = calloc((size_t)n + 1, sizeof *got), *ref = calloc((size_t)n + 1, sizeof *ref);
    read_proj(r, got);
    ref_splat_project(s, s->sh_degree, cam, ref);
    int vis = check_proj(got, ref, n);
    assert_true(vis > 0);

    /* keys from the device's projection, before the sort */
    long nk = splat_bin(r);
    size_t nref = ref_splat_keys(got, n, tx, ty, NULL, NULL);
    assert_int_equal(nk, (long)nref);
    uint64_t *k = malloc(nref * 8 + 8), *ke = malloc(nref * 8 + 8);
    uint32_t *v = malloc(nref * 4 + 4), *ve = malloc(nref * 4 + 4);
    ref_splat_keys(got, n, tx, ty, ke, ve);
    clx_read(c, r->keys[0].m, k, nref * 8);
    clx_read(c, r->vals[0].m, v, nref * 4);
    assert_memory_equal(k, ke, nref * 8);
    assert_memory_equal(v, ve, nref * 4);
    /* the bits the sort skips are equal in every key */
    assert_int_equal(varying_bits(ke, nref) & ~r->varying, 0);

    splat_sort(r, (int)nk, r->varying);
    ref_splat_sort(ke, ve, nref);
    clx_read(c, r->keys[r->sorted].m, k, nref * 8);
    clx_read(c, r->vals[r->sorted].m, v, nref * 4);
    assert_memory_equal(k, ke, nref * 8);
    assert_memory_equal(v, ve, nref * 4);

    splat_ranges(r);
    uint32_t *rg = malloc((size_t)nt * 8), *rge = malloc((size_t)nt * 8);
    ref_splat_ranges(ke, nref, nt, rge);
    clx_read(c, r->ranges.m, rg, (size_t)nt * 8);
    assert_memory_equal(rg, rge, (size_t)nt * 8);

    /* the blend from the device's projection and lists */
    splat_blend(r, bg);
    size_t np = (size_t)cam->w * cam->h;
    float *img = malloc(np * 12), *imge = malloc(np * 12), *d = malloc(np * 4), *de = malloc(np * 4);
    float *a = malloc(np * 4), *ae = malloc(np * 4), *T = malloc(np * 4), *Te = malloc(np * 4);
    uint32_t *l = malloc(np * 4), *le = malloc(np * 4);
    ref_splat_blend(cam->w, cam->h, rge, ve, got, bg, imge, de, ae, Te, le);
    clx_read(c, r->out_rgb.m, img, np * 12);
    clx_read(c, r->out_depth.m, d, np * 4);
    clx_read(c, r->out_alpha.m, a, np * 4);
    clx_read(c, r->out_T.m, T, np * 4);
    clx_read(c, r->out_last.m, l, np * 4);
    assert_true(th_allclose("blend rgb", img, imge, np * 3, TOL_IMG, 0));
    assert_true(th_allclose("blend depth", d, de, np, TOL_IMG, TOL_IMG));
    assert_true(th_allclose("blend alpha", a, ae, np, TOL_IMG, 0));
    assert_true(th_allclose("blend T", T, Te, np, TOL_IMG, 0));
    assert_memory_equal(l, le, np * 4);
    free(got); free(ref); free(k); free(ke); free(v); free(ve); free(rg); free(rge);
    free(img); free(imge); free(d); free(de); free(a); free(ae); free(T); free(Te); free(l); free(le);
}

static void test_stages(void **state) {
    (void)state;
    int n = th_small() ? 200 : 3000;
    Splats s;
    make_set(&s, n, 3, 11);
    SplatCamera cam;
    float bg[3] = {0.1f, 0.5f, 0.9f};
    cam_main(&cam, 64, 48);
    stages_one(&s, &cam, bg);
    /* not a multiple of 16, off-centre principal point, another side */
    float eye[3] = {-3.0f, 2.5f, 1.5f};
    look_at(&cam, eye, AT, 61, 45, 70.0f, 27.0f, 25.5f);
    stages_one(&s, &cam, bg);
    splats_free(&s);
}

// ----------------------------------------------------------------------------
// the sort against qsort

static void sort_case(SplatRaster *r, size_t n, uint32_t seed, int tiles, uint32_t dmask, int distinct) {
    Clx *c = r->c;
    uint64_t *k = malloc(n * 8 + 8), *ke = malloc(n * 8 + 8);
    uint32_t *v = malloc(n * 4 + 4), *ve = malloc(n * 4 + 4);
    for (size_t i = 0; i < n; i++) {
        uint32_t j = distinct ? (uint32_t)i : cn_rng_u32(seed, 3, (uint32_t)i) % 97; /* many equal keys */
        uint64_t t = cn_rng_u32(seed, 1, j) % (uint32_t)tiles;
        uint32_t d = 0x40000000u | (cn_rng_u32(seed, 2, j) & dmask);
        ke[i] = t << 32 | d;
        ve[i] = (uint32_t)i;
    }
    splat_raster_reserve_keys(r, n);
    if (n) {
        clx_write(c, r->keys[0].m, ke, n * 8);
        clx_write(c, r->vals[0].m, ve, n * 4);
    }
    uint64_t var = varying_bits(ke, n);
    splat_sort(r, (int)n, var);
    ref_splat_sort(ke, ve, n);
    if (n) {
        clx_read(c, r->keys[r->sorted].m, k, n * 8);
        clx_read(c, r->vals[r->sorted].m, v, n * 4);
    }
    assert_memory_equal(k, ke, n * 8);
    assert_memory_equal(v, ve, n * 4); /* stable: equal keys keep their order */
    /* passes only over fields with varying bits */
    int bits = 0;
    for (int b = 0; b < 64; b++) bits += (int)((var >> b) & 1);
    assert_true(r->npasses <= (bits + r->sort_bits - 1) / r->sort_bits + 2);
    free(k); free(ke); free(v); free(ve);
}

static void test_sort(void **state) {
    (void)state;
    int small = th_small();
    /* a rasterizer of its own: under Oclgrind 21.10, key buffers filled from the host here and
     * later rewritten by splat_duplicate in another test were reported as uninitialised reads
     * (PoCL shows every key written, poisoned buffers included) */
    SplatRaster r;
    assert_int_equal(splat_raster_init(&r, th_cl()), 0);
    sort_case(&r, 0, 1, 1, 0, 1);
    sort_case(&r, 1, 2, 1, 0xffff, 1);
    sort_case(&r, 2, 3, 4, 0xff, 1);
    sort_case(&r, small ? 700 : 20000, 4, 1000, 0x00ffffff, 1);
    sort_case(&r, small ? 900 : 70001, 5, 8160, 0x3fffffff, 0);  /* 1080p's tiles, duplicates */
    sort_case(&r, small ? 500 : 9000, 6, 1, 0x000fff0f, 0);      /* one tile, gaps in the depth bits */
    sort_case(&r, small ? 300 : 5000, 7, 3, 0, 0);               /* depths all equal */
    splat_raster_free(&r);
}

// ----------------------------------------------------------------------------
// whole frames

static void frame_case(SplatRaster *r, const Splats *s, int deg, const SplatCamera *cam, const float bg[3]) {
    size_t np = (size_t)cam->w * cam->h;
    float *img = malloc(np * 12), *imge = malloc(np * 12), *d = malloc(np * 4), *de = malloc(np * 4);
    float *a = malloc(np * 4), *ae = malloc(np * 4);
    r->deg = deg;
    assert_int_equal(splat_render(r, cam, bg, img, d, a), 0);
    ref_splat_render(s, deg, cam, bg, imge, de, ae, NULL, NULL);
    assert_true(th_allclose("frame rgb", img, imge, np * 3, TOL_IMG, 0));
    assert_true(th_allclose("frame depth", d, de, np, TOL_IMG, TOL_IMG));
    assert_true(th_allclose("frame alpha", a, ae, np, TOL_IMG, 0));
    free(img); free(imge); free(d); free(de); free(a); free(ae);
}

static void test_frames(void **state) {
    (void)state;
    SplatRaster *r = raster();
    int small = th_small();
    float bg[3] = {1, 1, 1};
    const int sizes[][2] = {{17, 9}, {64, 48}, {1, 1}, {33, 70}, {160, 120}};
    int nsizes = small ? 3 : 5;
    for (int deg = 0; deg <= 3; deg++) {
        if (small && deg != 1 && deg != 3) continue;
        Splats s;
        make_set(&s, small ? 150 : 2000, deg, 20 + (uint32_t)deg);
        assert_int_equal(splat_raster_upload(r, &s), 0);
        for (int i = 0; i < nsizes; i++) {
            SplatCamera cam;
            int w = sizes[i][0], h = sizes[i][1];
            look_at(&cam, EYE, AT, w, h, 1.2f * (float)w, 0.45f * (float)w, 0.55f * (float)h);
            frame_case(r, &s, deg, &cam, bg);
        }
        if (deg > 0) { /* a lower degree than stored (training's SH schedule) */
            SplatCamera cam;
            cam_main(&cam, 40, 30);
            frame_case(r, &s, deg - 1, &cam, bg);
        }
        splats_free(&s);
    }
}

/* The same bits run to run, from a fresh rasterizer, and with other sort tunables (blocks,
 * digit width: the sort is exact); other blend layouts (vector width, rows, work-group size,
 * batch) within the image tolerance (a vector exp may round its last bit otherwise). */
static void test_bits(void **state) {
    (void)state;
    Clx *c = th_cl();
    int small = th_small();
    Splats s;
    make_set(&s, small ? 200 : 5000, 3, 31);
    SplatCamera cam;
    cam_main(&cam, small ? 64 : 200, small ? 48 : 150);
    size_t np = (size_t)cam.w * cam.h;
    float bg[3] = {0, 0, 0};
    const struct { const char *opts; int same; } cfg[] = {
        {NULL, 1},
        {NULL, 1},
        {"-DBLEND_VW=8 -DBLEND_ROWS=4 -DBLEND_BATCH=16", 0}, /* 8 work-items a tile, small batches */
        {"-DSORT_CHUNK=300 -DSORT_BITS=5", 1},
        {"-DBLEND_VW=16 -DBLEND_ROWS=4 -DSORT_BITS=11", 0},
        {"-DBLEND_VW=1 -DBLEND_ROWS=1 -DBLEND_BATCH=256 -DPROJ_VW=1 -DSORT_CHUNK=1000", 0},
    };
    int ncfg = small ? 3 : 6;
    float *img[6], *dep[6], *alp[6];
    for (int o = 0; o < ncfg; o++) {
        SplatRaster r;
        if (cfg[o].opts) setenv("CLNERF_SPLAT_OPTS", cfg[o].opts, 1);
        assert_int_equal(splat_raster_init(&r, c), 0);
        unsetenv("CLNERF_SPLAT_OPTS");
        assert_int_equal(splat_raster_upload(&r, &s), 0);
        img[o] = malloc(np * 12); dep[o] = malloc(np * 4); alp[o] = malloc(np * 4);
        assert_int_equal(splat_render(&r, &cam, bg, img[o], dep[o], alp[o]), 0);
        if (o == 0) { /* twice on one rasterizer */
            float *again = malloc(np * 12);
            assert_int_equal(splat_render(&r, &cam, bg, again, NULL, NULL), 0);
            assert_memory_equal(again, img[0], np * 12);
            free(again);
        }
        splat_raster_free(&r);
        if (o == 0) continue;
        if (cfg[o].same) {
            assert_memory_equal(img[o], img[0], np * 12);
            assert_memory_equal(dep[o], dep[0], np * 4);
            assert_memory_equal(alp[o], alp[0], np * 4);
        } else {
            assert_true(th_allclose("other blend layout rgb", img[o], img[0], np * 3, TOL_IMG, 0));
            assert_true(th_allclose("other blend layout depth", dep[o], dep[0], np, TOL_IMG, TOL_IMG));
            assert_true(th_allclose("other blend layout alpha", alp[o], alp[0], np, TOL_IMG, 0));
        }
    }
    for (int o = 0; o < ncfg; o++) { free(img[o]); free(dep[o]); free(alp[o]); }
    splats_free(&s);
}

// ----------------------------------------------------------------------------
// edge cases

static void test_edges(void **state) {
    (void)state;
    SplatRaster *r = raster();
    Clx *c = r->c;
    Splats s;
    make_set(&s, 40, 2, 41);
    SplatCamera cam;
    cam_main(&cam, 50, 37);
    assert_int_equal(splat_raster_upload(r, &s), 0);
    assert_int_equal(splat_project(r, &cam), 0);
    RefSplatProj p[40];
    read_proj(r, p);
    int tx = (cam.w + 15) / 16, ty = (cam.h + 15) / 16;
    assert_int_equal(p[0].radius, 0);                 /* behind */
    assert_int_equal(p[1].radius, 0);                 /* t.z = 0.19 */
    assert_true(p[2].radius > 0 && p[2].depth > 0.2f); /* t.z = 0.2101: kept */
    assert_int_equal(p[3].tiles, 0);                  /* far off screen */
    assert_true(p[4].tiles > 0);                      /* off screen but huge: touches the image */
    assert_int_equal(p[5].tiles, (uint32_t)(tx * ty)); /* covers every tile */
    assert_true(p[6].radius > 0 && p[6].radius <= 3); /* tiny: the 0.3 low-pass alone gives 3 px */
    assert_true(p[13].depth == 0.0f || p[13].depth > 0.2f);
    /* equal depths keep Gaussian order in the sorted lists */
    assert_true(p[9].depth == p[10].depth);
    long nk = splat_bin(r);
    assert_true(nk > 0);
    splat_sort(r, (int)nk, r->varying);
    uint32_t *v = malloc((size_t)nk * 4);
    clx_read(c, r->vals[r->sorted].m, v, (size_t)nk * 4);
    for (long i = 1; i < nk; i++)
        if (v[i - 1] == 10) assert_true(v[i] != 9);
    free(v);
    frame_case(r, &s, 2, &cam, (float[3]){0.2f, 0.3f, 0.4f});

    /* nothing visible: every Gaussian behind the camera */
    for (int i = 0; i < s.n; i++) view_point(s.xyz + 3 * i, -0.5f - 0.01f * (float)i, 0.0f, 0.0f);
    assert_int_equal(splat_raster_upload(r, &s), 0);
    size_t np = (size_t)cam.w * cam.h;
    float *img = malloc(np * 12), *d = malloc(np * 4), *a = malloc(np * 4);
    float bg[3] = {0.25f, 0.5f, 0.75f};
    assert_int_equal(splat_render(r, &cam, bg, img, d, a), 0);
    assert_int_equal(r->nkeys, 0);
    for (size_t i = 0; i < np; i++) {
        for (int k = 0; k < 3; k++) assert_true(img[3 * i + k] == bg[k]);
        assert_true(d[i] == 0.0f && a[i] == 0.0f);
    }
    splats_free(&s);

    /* an empty set */
    make_set(&s, 0, 0, 1);
    assert_int_equal(splat_raster_upload(r, &s), 0);
    assert_int_equal(splat_render(r, &cam, bg, img, d, a), 0);
    for (size_t i = 0; i < np; i++) assert_true(img[3 * i + 1] == bg[1] && a[i] == 0.0f);
    splats_free(&s);

    /* bad input */
    SplatCamera bad = cam;
    bad.w = 0;
    assert_int_equal(splat_render(r, &bad, bg, img, d, a), CN_EINPUT);
    bad = cam;
    bad.fx = NAN;
    assert_int_equal(splat_render(r, &bad, bg, img, d, a), CN_EINPUT);
    Splats wrong = {.n = 1, .sh_degree = 4};
    assert_int_equal(splat_raster_upload(r, &wrong), CN_EINPUT);
    SplatRaster fresh; /* nothing uploaded */
    assert_int_equal(splat_raster_init(&fresh, c), 0);
    assert_int_equal(splat_render(&fresh, &cam, bg, img, d, a), CN_ERUNTIME);
    splat_raster_free(&fresh);
    cn_errclear();
    free(img); free(d); free(a);
}

// ----------------------------------------------------------------------------
// the fixture: a dense float64 render of the reference's rules (make_splat_fixture.py)

typedef struct Rd { const unsigned char *p; size_t left; } Rd;

static void rd(Rd *r, void *dst, size_t n) {
    assert_true(r->left >= n);
    memcpy(dst, r->p, n);
    r->p += n;
    r->left -= n;
}

static void test_fixture(void **state) {
    (void)state;
    const char *path = "tests/fixtures/splat/splat_fixture.bin";
    size_t len = 0;
    char *buf = cn_read_file(path, &len);
    if (!buf) fail_msg("%s: %s (run the tests from the repository root)", path, cn_errmsg());
    Rd f = {(const unsigned char *)buf, len};
    char magic[8];
    int32_t hd[3];
    rd(&f, magic, 8);
    assert_memory_equal(magic, "SPLATFX1", 8);
    rd(&f, hd, sizeof hd);
    int n = hd[0], deg = hd[1], ncams = hd[2], K = SPLAT_REST_PER_CHANNEL(deg);
    Splats s;
    assert_int_equal(splats_alloc(&s, n, deg), 0);
    rd(&f, s.xyz, (size_t)n * 12);
    rd(&f, s.f_dc, (size_t)n * 12);
    rd(&f, s.f_rest, (size_t)n * 12 * K);
    rd(&f, s.opacity, (size_t)n * 4);
    rd(&f, s.scale, (size_t)n * 12);
    rd(&f, s.rot, (size_t)n * 16);
    SplatRaster *r = raster();
    assert_int_equal(splat_raster_upload(r, &s), 0);
    double worst = 0;
    for (int ci = 0; ci < ncams; ci++) {
        SplatCamera cam;
        int32_t wh[2];
        float cf[4], bg[3];
        rd(&f, wh, 8);
        rd(&f, cf, 16);
        memset(&cam, 0, sizeof cam);
        cam.w = wh[0]; cam.h = wh[1];
        cam.fx = cf[0]; cam.fy = cf[1]; cam.cx = cf[2]; cam.cy = cf[3];
        rd(&f, cam.w2c, 48);
        rd(&f, bg, 12);
        size_t np = (size_t)cam.w * cam.h;
        float *img = malloc(np * 12), *d = malloc(np * 4), *a = malloc(np * 4);
        float *ie = malloc(np * 12), *de = malloc(np * 4), *ae = malloc(np * 4);
        uint32_t *le = malloc(np * 4), *l = malloc(np * 4);
        rd(&f, ie, np * 12);
        rd(&f, de, np * 4);
        rd(&f, ae, np * 4);
        rd(&f, le, np * 4);
        assert_int_equal(splat_render(r, &cam, bg, img, d, a), 0);
        clx_read(r->c, r->out_last.m, l, np * 4);
        char what[64];
        snprintf(what, sizeof what, "fixture camera %d rgb", ci);
        assert_true(th_allclose(what, img, ie, np * 3, TOL_FIXTURE, 0));
        snprintf(what, sizeof what, "fixture camera %d depth", ci);
        assert_true(th_allclose(what, d, de, np, TOL_FIXTURE, TOL_FIXTURE));
        snprintf(what, sizeof what, "fixture camera %d alpha", ci);
        assert_true(th_allclose(what, a, ae, np, TOL_FIXTURE, 0));
        assert_memory_equal(l, le, np * 4);
        for (size_t i = 0; i < np * 3; i++) worst = fmax(worst, fabs((double)img[i] - ie[i]));
        for (size_t i = 0; i < np; i++) worst = fmax(worst, fabs((double)a[i] - ae[i]));
        free(img); free(d); free(a); free(ie); free(de); free(ae); free(le); free(l);
    }
    assert_int_equal(f.left, 0);
    print_message("fixture: %d Gaussians of degree %d, %d cameras: largest |rgb or alpha - float64| %.3g\n", n, deg,
                  ncams, worst);
    splats_free(&s);
    free(buf);
}

static int teardown(void **state) {
    (void)state;
    splat_raster_free(raster());
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_stages),
        cmocka_unit_test(test_sort),
        cmocka_unit_test(test_frames),
        cmocka_unit_test(test_bits),
        cmocka_unit_test(test_edges),
        cmocka_unit_test(test_fixture),
    };
    return cmocka_run_group_tests_name("splat_raster", tests, NULL, teardown);
}
