/* test_synth.c - the procedural scene end to end with the loaders and the rays kernel:
 * the tracer's primitives, written depth = traced hit distance of every pixel's kernel
 * ray after scene_load (KLEVR and Blender: loader and ray conventions together), the
 * same rays from both formats of one scene, --format transforms with and without a lens
 * (--distortion, --fisheye: the undistorted rays hit where the distorted render's depth
 * says; read as a pinhole they miss), rendering at the poses of the shared
 * KLEVR metadata.json, determinism, and the cached default scene. */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "img/image.h"
#include "scene/rays.h"
#include "scene/scene.h"
#include "scene/synth.h"
#include "util/util.h"

// ---------------------------------------------------------------------------
// Helpers

/* The lens of the next make_synth (--distortion / --fisheye values, "" for none). */
static const char *g_distortion = "", *g_fisheye = "";

/* Writes a synth dataset (1 sample per pixel) into th_tmpdir()/name = dir; returns dir. */
static const char *make_synth(const char *name, const char *format, int size, int views, int seed,
                              const char *cameras, char *dir, size_t n) {
    SynthOpts o;
    synth_opts_default(&o);
    snprintf(o.distortion, sizeof o.distortion, "%s", g_distortion);
    snprintf(o.fisheye, sizeof o.fisheye, "%s", g_fisheye);
    snprintf(dir, n, "%s/%s", th_tmpdir(), name);
    snprintf(o.out, sizeof o.out, "%s", dir);
    snprintf(o.format, sizeof o.format, "%s", format);
    snprintf(o.cameras, sizeof o.cameras, "%s", cameras ? cameras : "");
    o.size = size;
    o.views = views;
    o.seed = seed;
    o.supersample = 1;
    o.quiet = 1;
    if (synth_generate(&o)) { cn_report(); fail_msg("synth_generate %s failed", name); }
    return dir;
}

static void load(Scene *s, const char *dir, int images) {
    SceneOpts so;
    scene_opts_default(&so);
    so.load_images = images;
    if (scene_load(s, dir, &so)) { cn_report(); fail_msg("scene_load %s failed", dir); }
}

/* Kernel rays for every pixel of every camera: n = sum w*h; arrays n x 3 and n. */
typedef struct {
    int n;
    uint32_t *ids;
    float *o, *d, *vd, *near, *far;
} AllRays;

static void all_rays(const Scene *s, AllRays *r) {
    Clx *c = th_cl();
    r->n = 0;
    for (int k = 0; k < s->ncam; k++) r->n += s->cams[k].w * s->cams[k].h;
    int n = r->n;
    r->ids = malloc((size_t)n * 8);
    for (int k = 0, at = 0; k < s->ncam; k++) at += rays_camera_ids(s, k, 0, s->cams[k].w * s->cams[k].h, r->ids + 2 * at);
    r->o = malloc((size_t)n * 12); r->d = malloc((size_t)n * 12); r->vd = malloc((size_t)n * 12);
    r->near = malloc((size_t)n * 4); r->far = malloc((size_t)n * 4);
    cl_mem bc = rays_upload_cameras(c, s), bi = clx_alloc_copy(c, r->ids, (size_t)n * 8);
    cl_mem bo = clx_alloc(c, (size_t)n * 12), bd = clx_alloc(c, (size_t)n * 12), bv = clx_alloc(c, (size_t)n * 12);
    cl_mem bn = clx_alloc(c, (size_t)n * 4), bf = clx_alloc(c, (size_t)n * 4);
    rays_generate(c, bc, bi, n, bo, bd, bv, bn, bf);
    clx_read(c, bo, r->o, (size_t)n * 12); clx_read(c, bd, r->d, (size_t)n * 12); clx_read(c, bv, r->vd, (size_t)n * 12);
    clx_read(c, bn, r->near, (size_t)n * 4); clx_read(c, bf, r->far, (size_t)n * 4);
    clx_free(c, bc); clx_free(c, bi); clx_free(c, bo); clx_free(c, bd); clx_free(c, bv); clx_free(c, bn); clx_free(c, bf);
}

static void all_rays_free(AllRays *r) { free(r->ids); free(r->o); free(r->d); free(r->vd); free(r->near); free(r->far); }

static double box_diag(const SynthScene *sc) {
    double s = 0;
    for (int k = 0; k < 3; k++) s += (sc->box_max[k] - sc->box_min[k]) * (sc->box_max[k] - sc->box_min[k]);
    return sqrt(s);
}

/* Every pixel's kernel ray, taken back to the dataset's world, hits the analytic scene
 * at the distance written in the depth file (and in Camera.depth when loaded). Pixels
 * whose float ray grazes a silhouette may flip object: at most 1 % of them (max_bad_frac;
 * a negative value asks for at least that fraction off instead). */
static void check_depth_frac(const Scene *s, const SynthScene *sc, const char *what, double max_bad_frac) {
    AllRays r;
    all_rays(s, &r);
    double tol = 1e-3 * box_diag(sc), worst = 0;
    int bad = 0, hits = 0, at = 0;
    for (int k = 0; k < s->ncam; k++) {
        const Camera *cm = &s->cams[k];
        char dpath[1100];
        if (!strcmp(s->format, "klevr")) {
            const char *slash = strrchr(cm->file, '/');
            snprintf(dpath, sizeof dpath, "%.*s/depth_%05d.tiff", (int)(slash - cm->file), cm->file, cm->frame);
        } else {
            snprintf(dpath, sizeof dpath, "%.*s_depth.exr", (int)(strlen(cm->file) - 4), cm->file);
        }
        Image dep;
        if (img_read(dpath, &dep)) { cn_report(); fail_msg("%s: cannot read %s", what, dpath); }
        assert_int_equal(dep.w, cm->w);
        assert_int_equal(dep.h, cm->h);
        for (int p = 0; p < cm->w * cm->h; p++, at++) {
            double o[3], d[3], dn2 = 0, dw2 = 0;
            for (int q = 0; q < 3; q++) {
                o[q] = (r.o[3 * at + q] - s->norm_offset[q]) / s->norm_scale[q];
                d[q] = r.d[3 * at + q] / s->norm_scale[q];
                dn2 += (double)r.d[3 * at + q] * r.d[3 * at + q];
                dw2 += d[q] * d[q];
            }
            int obj;
            double t = synth_trace(sc, o, d, &obj);
            double file_t = dep.px[(size_t)p * dep.c], want = obj >= 0 ? t * sqrt(dw2) : 0;
            double err = fabs(file_t - want);
            if (obj >= 0) hits++;
            if (cm->depth) {
                double lt = obj >= 0 ? t * sqrt(dn2) : 0; /* normalised-world distance */
                err = fmax(err, fabs(cm->depth[p] - lt) * sqrt(dw2 / dn2));
            }
            if (cm->alpha && (file_t > 0) != (cm->alpha[p] > 0.5f)) err = INFINITY; /* coverage = hit */
            if (err > tol) bad++;
            else worst = fmax(worst, err);
        }
        img_free(&dep);
    }
    print_message("%s: %d rays, %d hit the scene, %d off by more than %.2g (silhouettes), worst of the rest %.3g\n",
                  what, r.n, hits, bad, tol, worst);
    assert_true(hits > r.n / 20);
    if (max_bad_frac >= 0) assert_true(bad <= r.n * max_bad_frac);
    else assert_true(bad >= r.n * -max_bad_frac);
    all_rays_free(&r);
}

static void check_depth(const Scene *s, const SynthScene *sc, const char *what) { check_depth_frac(s, sc, what, 0.01); }

// ---------------------------------------------------------------------------
// Tracer

static void test_trace_primitives(void **state) {
    (void)state;
    SynthScene sc;
    synth_scene_default(&sc, 0);
    /* straight down onto a bare part of the floor (z = -0.5) from z = 2 */
    double o[3] = {-0.9, -0.9, 2.0}, d[3] = {0, 0, -2.0};
    int obj;
    double t = synth_trace(&sc, o, d, &obj);
    assert_int_equal(obj, 0);
    assert_true(fabs(t * 2.0 - 2.5) < 1e-12);
    /* horizontally into each sphere's centre: distance - radius */
    for (int i = 0; i < sc.nobj; i++) {
        const SynthObj *ob = &sc.obj[i];
        if (ob->kind != SYN_SPHERE) continue;
        double oo[3] = {ob->c[0] + 3.0, ob->c[1], ob->c[2]}, dd[3] = {-1, 0, 0};
        t = synth_trace(&sc, oo, dd, &obj);
        assert_int_equal(obj, i);
        assert_true(fabs(t - (3.0 - ob->size[0])) < 1e-9);
    }
    /* a ray away from everything misses */
    double up[3] = {0, 0, 1};
    assert_true(isinf(synth_trace(&sc, o, up, &obj)));
    assert_int_equal(obj, -1);
    /* fitting into a box: the same canonical ray at scale and offset gives the same t */
    SynthScene fit = sc;
    const double bmin[3] = {-3.1, -3.1, -0.1}, bmax[3] = {3.1, 3.1, 3.1};
    synth_scene_fit(&fit, bmin, bmax);
    assert_true(fit.scale > 1.5);
    double ow[3], dw[3];
    for (int k = 0; k < 3; k++) { ow[k] = o[k] * fit.scale + fit.offset[k]; dw[k] = d[k] * fit.scale; }
    t = synth_trace(&fit, ow, dw, &obj);
    assert_int_equal(obj, 0);
    assert_true(fabs(t * 2.0 - 2.5) < 1e-9);
    /* the fitted scene rests on the box floor and stays inside the box */
    assert_true(fabs(-0.6 * fit.scale + fit.offset[2] - bmin[2]) < 1e-12);
    for (int k = 0; k < 3; k++) {
        assert_true(-1.5 * fit.scale + fit.offset[k] >= bmin[k] - 1e-9 || k == 2);
        assert_true((k == 2 ? 0.8 : 1.5) * fit.scale + fit.offset[k] <= bmax[k] + 1e-9);
    }
    /* shading: a lit floor point has a colour, a miss has none */
    float rgb[3];
    assert_int_equal(synth_shade(&sc, o, d, rgb), 1);
    assert_true(rgb[0] > 0 && rgb[0] <= 1);
    assert_int_equal(synth_shade(&sc, o, up, rgb), 0);
}

// ---------------------------------------------------------------------------
// Datasets through the loaders

static void test_depth_matches_trace(void **state) {
    (void)state;
    int size = th_small() ? 16 : 32, views = th_small() ? 3 : 5;
    SynthScene sc;
    synth_scene_default(&sc, 3);
    const char *fmts[2] = {"klevr", "blender"};
    for (int f = 0; f < 2; f++) {
        char dir[1024], name[32];
        snprintf(name, sizeof name, "depth_%s", fmts[f]);
        make_synth(name, fmts[f], size, views, 3, NULL, dir, sizeof dir);
        Scene s;
        load(&s, dir, 1);
        assert_string_equal(s.format, fmts[f]);
        assert_int_equal(s.ncam, views);
        if (!strcmp(fmts[f], "klevr")) assert_non_null(s.cams[0].depth);
        /* Blender images are rendered at pixel centres (as Blender renders them); the
         * loader's own rays are nerf-pytorch's pixel corners unless pixel_offset says so */
        if (!strcmp(fmts[f], "blender")) {
            assert_int_equal(s.pixel_offset, 0);
            s.pixel_offset = 1;
        }
        check_depth(&s, &sc, fmts[f]);
        scene_free(&s);
    }
}

/* --format transforms, without and through a lens (--distortion, --fisheye): the loaded
 * scene's kernel rays, undistorted, hit the scene where the tracer's distorted render put
 * its depth; the same files with the lens dropped (pinhole rays) miss by far. */
static void test_transforms_lens(void **state) {
    (void)state;
    int size = th_small() ? 16 : 40, views = th_small() ? 3 : 5;
    SynthScene sc;
    synth_scene_default(&sc, 4);
    static const char *const lens[3][3] = {{"plain", "", ""}, {"opencv", "-0.3,0.08,0.004,-0.003", ""},
                                           {"fisheye", "", "0.05,-0.02,0.004,-0.001"}};
    for (int l = 0; l < 3; l++) {
        char dir[1024], name[32];
        snprintf(name, sizeof name, "tf_%s", lens[l][0]);
        g_distortion = lens[l][1];
        g_fisheye = lens[l][2];
        make_synth(name, "transforms", size, views, 4, NULL, dir, sizeof dir);
        g_distortion = g_fisheye = "";
        Scene s;
        load(&s, dir, 1);
        assert_string_equal(s.format, "transforms");
        assert_int_equal(s.ncam, views);
        assert_int_equal(s.cams[0].dist_model, l == 0 ? CAM_DIST_NONE : l == 1 ? CAM_DIST_OPENCV : CAM_DIST_FISHEYE);
        if (l == 1) assert_true(s.cams[0].dist[0] == -0.3f && s.cams[0].dist[1] == 0.08f && s.cams[0].dist[4] == 0.004f &&
                                s.cams[0].dist[5] == -0.003f);
        if (l == 2) assert_true(s.cams[0].dist[0] == 0.05f && s.cams[0].dist[3] == -0.001f);
        assert_int_equal(s.count[SPLIT_TRAIN] + s.count[SPLIT_VAL] + s.count[SPLIT_TEST], views);
        assert_true(s.count[SPLIT_TEST] >= 1);
        check_depth(&s, &sc, lens[l][0]);
        if (l) {
            for (int i = 0; i < s.ncam; i++) s.cams[i].dist_model = CAM_DIST_NONE;
            char what[64];
            snprintf(what, sizeof what, "%s read as a pinhole", lens[l][0]);
            check_depth_frac(&s, &sc, what, -0.02);
        }
        scene_free(&s);
    }
    /* bad lens options */
    SynthOpts o;
    synth_opts_default(&o);
    o.quiet = 1;
    snprintf(o.out, sizeof o.out, "%s/tf_bad", th_tmpdir());
    snprintf(o.distortion, sizeof o.distortion, "-0.1,0,0");
    assert_int_equal(synth_generate(&o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "--distortion: needs --format transforms"));
    snprintf(o.format, sizeof o.format, "transforms");
    assert_int_equal(synth_generate(&o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "synth: --distortion: '-0.1,0,0' is not k1,k2,p1,p2"));
    snprintf(o.distortion, sizeof o.distortion, "-3,0,0,0");
    assert_int_equal(synth_generate(&o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "synth: --distortion: k1..: the lens distortion cannot be inverted"));
    snprintf(o.fisheye, sizeof o.fisheye, "0,0,0,0");
    assert_int_equal(synth_generate(&o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "give one lens"));
    assert_false(cn_is_dir(o.out));
    cn_errclear();
}

static void test_formats_same_rays(void **state) {
    (void)state;
    int size = th_small() ? 12 : 24, views = th_small() ? 3 : 6;
    char dk[1024], db[1024];
    make_synth("same_k", "klevr", size, views, 5, NULL, dk, sizeof dk);
    make_synth("same_b", "blender", size, views, 5, NULL, db, sizeof db);
    Scene sk, sb;
    load(&sk, dk, 0);
    load(&sb, db, 0);
    assert_int_equal(sk.ncam, sb.ncam);
    /* the frame ids the generator gave each split, in file order */
    SynthScene sc;
    SynthCams cm;
    synth_scene_default(&sc, 5);
    assert_int_equal(synth_cameras_orbit(&cm, &sc, size, views, 5), 0);
    int seen[NSPLIT] = {0};
    for (int k = 0; k < sb.ncam; k++) {
        int sp = sb.cams[k].split, j = sb.cams[k].frame;
        assert_int_equal(j, seen[sp]++);
        int kk = -1;
        for (int i = 0; i < sk.ncam; i++)
            if (sk.cams[i].split == sp && sk.cams[i].frame == cm.ids[sp][j]) kk = i;
        assert_true(kk >= 0);
        assert_true(fabs(sk.cams[kk].fx - sb.cams[k].fx) < 1e-4);
        assert_true(fabs(sk.cams[kk].cx - sb.cams[k].cx) < 1e-6);
        for (int q = 0; q < 16; q++) assert_true(fabs(sk.cams[kk].c2w_orig[q] - sb.cams[k].c2w_orig[q]) < 1e-12);
    }
    for (int sp = 0; sp < NSPLIT; sp++) assert_int_equal(seen[sp], cm.nsplit[sp]);
    /* the same pixel positions and unit directions in both; then compare in world units.
     * Cameras in both scenes are in the same split order (KLEVR by split_ids, Blender by frames). */
    sk.pixel_offset = sb.pixel_offset = 1;
    sk.normalize_dirs = sb.normalize_dirs = 1;
    sk.ray_box = sb.ray_box = 0;
    AllRays rk, rb;
    all_rays(&sk, &rk);
    all_rays(&sb, &rb);
    assert_int_equal(rk.n, rb.n);
    float *ow = malloc((size_t)rk.n * 12), *dw = malloc((size_t)rk.n * 12);
    for (int i = 0; i < rk.n; i++) {
        double d[3], n2 = 0;
        for (int q = 0; q < 3; q++) {
            ow[3 * i + q] = (float)((rk.o[3 * i + q] - sk.norm_offset[q]) / sk.norm_scale[q]);
            d[q] = rk.d[3 * i + q] / sk.norm_scale[q];
            n2 += d[q] * d[q];
        }
        for (int q = 0; q < 3; q++) dw[3 * i + q] = (float)(d[q] / sqrt(n2));
    }
    assert_true(th_allclose("klevr vs blender ray origins (world)", ow, rb.o, (size_t)rk.n * 3, 1e-5, 1e-5));
    assert_true(th_allclose("klevr vs blender ray directions (world)", dw, rb.d, (size_t)rk.n * 3, 1e-5, 1e-5));
    free(ow); free(dw);
    all_rays_free(&rk);
    all_rays_free(&rb);
    synth_cameras_free(&cm);
    scene_free(&sk);
    scene_free(&sb);
}

/* Rendering at the poses of the shared KLEVR metadata.json. Its camera.R is frame 0's
 * camera-to-world 4x4 (rotation R(q_0), translation positions[0]). */
static void test_klevr_cameras_file(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(meta, "klevr/metadata.json");
    int nviews = th_small() ? 6 : 12; /* frames 0..5 hold train, val and test ids */
    char dir[1024];
    make_synth("cams", "klevr", 16, nviews, 0, meta, dir, sizeof dir);
    json_error_t err;
    json_t *j = json_load_file(meta, 0, &err);
    assert_non_null(j);
    json_t *cam = json_object_get(j, "camera"), *R = json_object_get(cam, "R");
    json_t *P = json_object_get(cam, "positions");
    Scene s;
    load(&s, dir, 1);
    assert_int_equal(s.ncam, nviews);
    int found0 = 0;
    for (int k = 0; k < s.ncam; k++) {
        const Camera *c = &s.cams[k];
        assert_int_equal(c->w, 16);
        assert_true(fabs(c->fx - 35.0 * 16 / 32.0) < 1e-4); /* 280 px at 256 */
        for (int q = 0; q < 3; q++) {
            double p = json_number_value(json_array_get(json_array_get(P, (size_t)c->frame), (size_t)q));
            if (fabs(c->c2w_orig[4 * q + 3] - p) > 1e-9) fail_msg("frame %d position[%d] %.9g, file %.9g", c->frame, q, c->c2w_orig[4 * q + 3], p);
        }
        if (c->frame == 0) {
            found0 = 1;
            for (int r = 0; r < 3; r++)
                for (int q = 0; q < 4; q++) {
                    double v = json_number_value(json_array_get(json_array_get(R, (size_t)r), (size_t)q));
                    if (fabs(c->c2w_orig[4 * r + q] - v) > 1e-5) fail_msg("frame 0 c2w[%d][%d] %.9g, camera.R %.9g", r, q, c->c2w_orig[4 * r + q], v);
                }
        }
    }
    assert_true(found0);
    /* the ray through each image centre enters the scene box */
    AllRays r;
    all_rays(&s, &r);
    for (int k = 0, at = 0; k < s.ncam; k++) {
        const Camera *c = &s.cams[k];
        int i = at + (c->h / 2) * c->w + c->w / 2;
        if (!(r.far[i] > r.near[i] && r.far[i] > 1e-6)) fail_msg("frame %d: the centre ray misses the box (near %g far %g)", c->frame, r.near[i], r.far[i]);
        at += c->w * c->h;
    }
    all_rays_free(&r);
    /* and the written depth is the fitted scene's */
    SynthScene sc;
    synth_scene_default(&sc, 0);
    double bmin[3], bmax[3];
    json_t *b = json_object_get(j, "scene_boundaries");
    for (int q = 0; q < 3; q++) {
        bmin[q] = json_number_value(json_array_get(json_object_get(b, "min"), (size_t)q));
        bmax[q] = json_number_value(json_array_get(json_object_get(b, "max"), (size_t)q));
    }
    synth_scene_fit(&sc, bmin, bmax);
    check_depth(&s, &sc, "klevr at the shared poses");
    scene_free(&s);
    json_decref(j);
}

// ---------------------------------------------------------------------------
// Determinism and the cached default scene

static char *slurp(const char *dir, const char *name, size_t *n) {
    char p[2048];
    char *s = cn_read_file(cn_path_join(p, sizeof p, dir, name), n);
    if (!s) fail_msg("cannot read %s", p);
    return s;
}

/* Every file under dir a equals the file of the same name under dir b, byte for byte.
 * Returns the number of files compared. */
static int same_tree(const char *a, const char *b) {
    int n = 0;
    DIR *d = opendir(a);
    assert_non_null(d);
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.') continue;
        char pa[2048], pb[2048];
        cn_path_join(pa, sizeof pa, a, e->d_name);
        cn_path_join(pb, sizeof pb, b, e->d_name);
        if (cn_is_dir(pa)) { n += same_tree(pa, pb); continue; }
        size_t na, nb2;
        char *x = slurp(a, e->d_name, &na), *y = slurp(b, e->d_name, &nb2);
        if (na != nb2 || memcmp(x, y, na) != 0) {
            size_t i = 0;
            while (i < na && i < nb2 && x[i] == y[i]) i++;
            fail_msg("%s differs from %s (sizes %zu, %zu; first difference at byte %zu)", pb, pa, na, nb2, i);
        }
        free(x); free(y);
        n++;
    }
    closedir(d);
    return n;
}

/* Issue 13: the same seed gives the same bytes in every file, also when the runs are
 * seconds apart (OpenImageIO used to stamp TIFF/EXR files with the time of writing,
 * which made this fail whenever two runs straddled a second, as they often do when the
 * machine is busy or the test runs under Oclgrind). */
static void test_deterministic(void **state) {
    (void)state;
    char a[1024], b[1024], c[1024];
    const char *fmts[] = {"klevr", "blender"};
    for (int f = 0; f < 2; f++) {
        char na_[32], nb_[32], nc_[32];
        snprintf(na_, sizeof na_, "det_a_%s", fmts[f]);
        snprintf(nb_, sizeof nb_, "det_b_%s", fmts[f]);
        snprintf(nc_, sizeof nc_, "det_c_%s", fmts[f]);
        make_synth(na_, fmts[f], 16, 4, 9, NULL, a, sizeof a);
        th_next_second();
        make_synth(nb_, fmts[f], 16, 4, 9, NULL, b, sizeof b);
        int n = same_tree(a, b);
        assert_true(n >= (f == 0 ? 1 + 3 * 4 : 2 + 2 * 4)); /* metadata + png, depth, seg per view */
        assert_int_equal(same_tree(b, a), n); /* and b holds no other files */
        make_synth(nc_, fmts[f], 16, 4, 10, NULL, c, sizeof c);
        const char *meta = f == 0 ? "metadata.json" : "transforms_train.json";
        size_t na, nc;
        char *x = slurp(a, meta, &na), *z = slurp(c, meta, &nc);
        assert_true(na != nc || memcmp(x, z, na) != 0);
        free(x); free(z);
    }
}

static void test_default_scene_cached(void **state) {
    (void)state;
    char cache[1024], dir[1024], dir2[1024];
    snprintf(cache, sizeof cache, "%s/cache", th_tmpdir());
    setenv("XDG_CACHE_HOME", cache, 1);
    double t0 = cn_now();
    assert_int_equal(synth_default_scene(dir, sizeof dir), 0);
    double t1 = cn_now();
    assert_int_equal(synth_default_scene(dir2, sizeof dir2), 0);
    double t2 = cn_now();
    unsetenv("XDG_CACHE_HOME");
    assert_string_equal(dir, dir2);
    assert_true(strncmp(dir, cache, strlen(cache)) == 0);
    assert_non_null(strstr(dir, SYNTH_VERSION));
    print_message("default scene: generated in %.2f s, found again in %.4f s: %s\n", t1 - t0, t2 - t1, dir);
    assert_true(t2 - t1 < 0.1);
    Scene s;
    load(&s, dir, 0);
    assert_string_equal(s.format, "klevr");
    assert_int_equal(s.count[SPLIT_TRAIN], 70);
    assert_int_equal(s.count[SPLIT_VAL], 10);
    assert_int_equal(s.count[SPLIT_TEST], 20);
    assert_int_equal(s.cams[0].w, 64);
    scene_free(&s);
}

/* Bad input: one-line errors naming the file and field, exit code CN_EINPUT. */
static void test_bad_inputs(void **state) {
    (void)state;
    SynthOpts o;
    synth_opts_default(&o);
    char *path = o.cameras, *dir = o.out;
    snprintf(o.cameras, sizeof o.cameras, "%s/bad_meta.json", th_tmpdir());
    snprintf(o.out, sizeof o.out, "%s/bad_out", th_tmpdir());
    const char *bad = "{\"metadata\": {\"width\": 64, \"height\": 64}, \"camera\": {\"focal_length\": 35, "
                      "\"sensor_width\": 32, \"quaternions\": [[1, 0, 0, 0]]}}";
    assert_int_equal(cn_write_atomic(path, bad, strlen(bad)), 0);
    o.quiet = 1;
    assert_int_equal(synth_generate(&o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "bad_meta.json"));
    assert_non_null(strstr(cn_errmsg(), "camera.positions"));
    snprintf(o.cameras, sizeof o.cameras, "%s/no_such.json", th_tmpdir());
    assert_int_equal(synth_generate(&o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "no_such.json"));
    o.cameras[0] = 0;
    snprintf(o.format, sizeof o.format, "nerfies"); /* not a format synth writes */
    assert_int_equal(synth_generate(&o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "--format"));
    assert_false(cn_is_dir(dir));
    o.out[0] = 0;
    assert_int_equal(synth_generate(&o), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "--out"));
    cn_errclear();
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_trace_primitives),
        cmocka_unit_test(test_depth_matches_trace),
        cmocka_unit_test(test_formats_same_rays),
        cmocka_unit_test(test_transforms_lens),
        cmocka_unit_test(test_klevr_cameras_file),
        cmocka_unit_test(test_deterministic),
        cmocka_unit_test(test_default_scene_cached),
        cmocka_unit_test(test_bad_inputs),
    };
    return cmocka_run_group_tests_name("synth", tests, NULL, NULL);
}
