/* test_paths.c - camera paths for `clnerf render --path`: the LLFF spiral against
 * nerf-pytorch's render_poses (tests/fixtures/make_spiral_fixture.py), the capture orbit
 * on cameras with a known centre, up and radius, camera path files (interpolation with
 * known answers, the run's normalisation, round trip of camera_path.json, bad files as
 * one-line errors), and the CLI end to end on tiny runs (a written camera_path.json
 * renders the same images as the built-in path). TH_NO_OCLGRIND (the device work runs
 * in clnerf subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "img/image.h"
#include "render/render.h"
#include "scene/scene.h"
#include "util/util.h"

#define FIX "tests/fixtures/llff_small"

static char g_out[32768];

static void write_file(const char *path, const char *text) { assert_int_equal(cn_write_atomic(path, text, strlen(text)), 0); }

// ---------------------------------------------------------------------------
// In-memory scenes

static void rot_axis(const double *axis0, double ang, double *R) {
    double a[3] = {axis0[0], axis0[1], axis0[2]}, n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    for (int k = 0; k < 3; k++) a[k] /= n;
    double c = cos(ang), s = sin(ang), t = 1 - c;
    double M[9] = {c + a[0] * a[0] * t, a[0] * a[1] * t - a[2] * s, a[0] * a[2] * t + a[1] * s,
                   a[1] * a[0] * t + a[2] * s, c + a[1] * a[1] * t, a[1] * a[2] * t - a[0] * s,
                   a[2] * a[0] * t - a[1] * s, a[2] * a[1] * t + a[0] * s, c + a[2] * a[2] * t};
    memcpy(R, M, sizeof M);
}

static void cross(const double *a, const double *b, double *o) {
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}
static void unit(double *a) {
    double n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    for (int k = 0; k < 3; k++) a[k] /= n;
}
static double dot(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* A scene of n cameras, pose i at c2w_orig P (row-major 4x4), normalised by scale/offset. */
static void mem_scene(Scene *s, const char *format, int n, const double *P, const float scale[3], const float off[3]) {
    memset(s, 0, sizeof *s);
    snprintf(s->format, sizeof s->format, "%s", format);
    snprintf(s->dir, sizeof s->dir, "memory");
    s->ncam = n;
    s->cams = calloc((size_t)n, sizeof(Camera));
    s->bounds = SCENE_BOUNDS_BOX;
    s->pixel_offset = 1;
    for (int k = 0; k < 3; k++) {
        s->norm_scale[k] = scale[k];
        s->norm_offset[k] = off[k];
        s->box_min[k] = -1;
        s->box_max[k] = 1;
    }
    for (int i = 0; i < n; i++) {
        Camera *c = &s->cams[i];
        c->split = i % 4 == 0 ? SPLIT_TEST : SPLIT_TRAIN;
        c->w = 40;
        c->h = 30;
        c->fx = c->fy = 35;
        c->cx = 20;
        c->cy = 15;
        memcpy(c->c2w_orig, P + 16 * i, sizeof c->c2w_orig);
        for (int r = 0; r < 3; r++) {
            for (int k = 0; k < 3; k++) c->c2w[4 * r + k] = (float)(scale[r] * P[16 * i + 4 * r + k]);
            c->c2w[4 * r + 3] = (float)(scale[r] * P[16 * i + 4 * r + 3] + off[r]);
        }
        s->count[c->split]++;
    }
}

static void look(const double *pos, const double *tgt, const double *up, double *P) {
    double f[3] = {tgt[0] - pos[0], tgt[1] - pos[1], tgt[2] - pos[2]}, x[3], y[3];
    unit(f);
    cross(f, up, x);
    unit(x);
    cross(x, f, y);
    memset(P, 0, 16 * sizeof *P);
    for (int r = 0; r < 3; r++) {
        P[4 * r] = x[r];
        P[4 * r + 1] = y[r];
        P[4 * r + 2] = -f[r];
        P[4 * r + 3] = pos[r];
    }
    P[15] = 1;
}

// ---------------------------------------------------------------------------
// The capture orbit

/* Cameras on a circle of radius 3 at height 0.5 above centre C in the plane perpendicular
 * to a tilted up u, looking at C, evenly spaced: the fitted orbit is that circle, centred
 * on C, with up u. */
static void test_capture_orbit(void **state) {
    (void)state;
    const int n = 14;
    const double C[3] = {1, 2, 3}, R = 3, H = 0.5;
    double u[3] = {0.3, -0.2, 1}, e1[3], e2[3], tmp[3] = {1, 0, 0};
    unit(u);
    cross(u, tmp, e1);
    unit(e1);
    cross(u, e1, e2);
    double *P = malloc(sizeof(double) * 16 * n);
    for (int i = 0; i < n; i++) {
        double a = 2 * M_PI * (i + 0.25) / n, pos[3]; /* evenly: the mean up is u exactly */
        for (int k = 0; k < 3; k++) pos[k] = C[k] + R * (cos(a) * e1[k] + sin(a) * e2[k]) + H * u[k];
        look(pos, C, u, P + 16 * i);
    }
    const float one[3] = {1, 1, 1}, zero[3] = {0, 0, 0};
    Scene s, ps;
    mem_scene(&s, "colmap", n, P, one, zero);
    PathOrbit po;
    render_path_orbit_frame(&s, &po);
    double dc = 0;
    for (int k = 0; k < 3; k++) dc = fmax(dc, fabs(po.centre[k] - C[k]));
    print_message("orbit: centre off by %.3g, up . u = %.9f, %d terms, rho0 %.6f height0 %.6f\n", dc, dot(po.up, u),
                  po.nterms, po.rho[0], po.height[0]);
    assert_true(dc < 1e-5);
    assert_true(dot(po.up, u) > 1 - 1e-9);
    assert_int_equal(render_path_scene(&s, "orbit", 30, &ps), 0);
    assert_int_equal(ps.ncam, 30);
    double prev[3], step_min = INFINITY, step_max = 0;
    for (int i = 0; i < ps.ncam; i++) {
        const Camera *c = &ps.cams[i];
        double pos[3] = {c->c2w[3], c->c2w[7], c->c2w[11]}, rel[3], fwd[3] = {-c->c2w[2], -c->c2w[6], -c->c2w[10]};
        for (int k = 0; k < 3; k++) rel[k] = pos[k] - C[k];
        double h = dot(rel, u), rho2 = dot(rel, rel) - h * h;
        assert_true(fabs(h - H) < 1e-4);
        assert_true(fabs(sqrt(rho2) - R) < 1e-4);
        double to[3] = {-rel[0], -rel[1], -rel[2]};
        unit(to);
        assert_true(dot(fwd, to) > 1 - 1e-6); /* looking at the centre */
        assert_int_equal(c->w, 40); /* the test camera's intrinsics */
        assert_true(c->near > 0 && c->far > c->near);
        if (i) {
            double d[3] = {pos[0] - prev[0], pos[1] - prev[1], pos[2] - prev[2]}, st = sqrt(dot(d, d));
            step_min = fmin(step_min, st);
            step_max = fmax(step_max, st);
        }
        memcpy(prev, pos, sizeof prev);
    }
    assert_true(step_max < 1.01 * step_min); /* even steps round the circle */
    free(ps.cams);
    /* Blender and KLEVR keep the box orbit: world up +z round the box centre */
    snprintf(s.format, sizeof s.format, "blender");
    assert_int_equal(render_path_scene(&s, "orbit", 8, &ps), 0);
    for (int i = 0; i < ps.ncam; i++) assert_true(fabsf(ps.cams[i].c2w[8]) < 1e-6f); /* x axis horizontal */
    free(ps.cams);
    assert_int_equal(render_path_scene(&s, "zigzag", 8, &ps), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "zigzag"));
    cn_errclear();
    scene_free(&s);
    free(P);
}

/* The orbit of a synth 360 scene (transforms.json, every camera looking at (0, 0, -0.15)):
 * centred there, radius and height within the cameras'. */
static void test_capture_orbit_synth(void **state) {
    (void)state;
    char dir[1200];
    snprintf(dir, sizeof dir, "%s/orbit_synth", th_tmpdir());
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "synth --format transforms --out %s --size 16 --views 24 --supersample 1 --quiet", dir), 0);
    SceneOpts so;
    scene_opts_default(&so);
    so.load_images = 0;
    Scene s, ps;
    if (scene_load(&s, dir, &so)) { cn_report(); fail(); }
    PathOrbit po;
    render_path_orbit_frame(&s, &po);
    const double T[3] = {0, 0, -0.15};
    for (int k = 0; k < 3; k++) assert_true(fabs(po.centre[k] - T[k]) < 1e-4);
    assert_true(po.up[2] > cos(10 * M_PI / 180));
    double rmin = INFINITY, rmax = 0, hmin = INFINITY, hmax = -INFINITY;
    for (int i = 0; i < s.ncam; i++) {
        const float *M = s.cams[i].c2w;
        double rel[3] = {M[3] - po.centre[0], M[7] - po.centre[1], M[11] - po.centre[2]}, h = dot(rel, po.up);
        rmin = fmin(rmin, sqrt(dot(rel, rel) - h * h));
        rmax = fmax(rmax, sqrt(dot(rel, rel) - h * h));
        hmin = fmin(hmin, h);
        hmax = fmax(hmax, h);
    }
    assert_int_equal(render_path_scene(&s, "orbit", 24, &ps), 0);
    for (int i = 0; i < ps.ncam; i++) {
        const float *M = ps.cams[i].c2w;
        double rel[3] = {M[3] - po.centre[0], M[7] - po.centre[1], M[11] - po.centre[2]}, h = dot(rel, po.up);
        double rho = sqrt(dot(rel, rel) - h * h);
        assert_true(rho >= rmin - 1e-6 && rho <= rmax + 1e-6);
        assert_true(h >= hmin - 1e-6 && h <= hmax + 1e-6);
    }
    free(ps.cams);
    scene_free(&s);
}

// ---------------------------------------------------------------------------
// The LLFF spiral: nerf-pytorch's render_poses

static void test_llff_spiral(void **state) {
    (void)state;
    char dir[1200], p[1300];
    snprintf(dir, sizeof dir, "%s/llff_spiral", th_tmpdir());
    assert_int_equal(th_sh("mkdir -p '%s/images' && cp " FIX "/poses_bounds.npy '%s/'", dir, dir), 0);
    float px[32 * 24 * 3];
    for (int k = 0; k < 32 * 24 * 3; k++) px[k] = (float)(k % 7) / 7.0f;
    for (int i = 0; i < 10; i++) {
        snprintf(p, sizeof p, "%s/images/IMG_%04d.png", dir, i);
        assert_int_equal(img_write_png(p, 32, 24, 3, px), 0);
    }
    SceneOpts so;
    scene_opts_default(&so);
    so.load_images = 0;
    Scene s, ps;
    if (scene_load(&s, dir, &so)) { cn_report(); fail(); }
    json_error_t je;
    json_t *j = json_load_file(FIX "/spiral_expected.json", 0, &je);
    if (!j) fail_msg("%s: %s", FIX "/spiral_expected.json", je.text);
    int n = (int)json_integer_value(json_object_get(j, "n"));
    json_t *rp = json_object_get(j, "render_poses");
    assert_int_equal(render_path_scene(&s, "spiral", n, &ps), 0);
    assert_int_equal(ps.ncam, n);
    assert_true(ps.ndc); /* the run's NDC rays */
    double worst = 0;
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 12; k++) {
            double want = json_number_value(json_array_get(json_array_get(rp, (size_t)i), (size_t)k));
            worst = fmax(worst, fabs(ps.cams[i].c2w[k] - want));
            worst = fmax(worst, fabs(ps.cams[i].c2w_orig[k] - want));
        }
    print_message("llff spiral: %d poses within %.3g of nerf-pytorch's render_poses\n", n, worst);
    assert_true(worst < 1e-5);
    assert_int_equal(ps.cams[0].w, 32);
    assert_true(fabsf(ps.cams[0].fx - s.cams[0].fx) < 1e-6f);
    json_decref(j);
    free(ps.cams);
    scene_free(&s);
}

// ---------------------------------------------------------------------------
// Camera path files

static void mat_json(char *buf, size_t n, const double *M) {
    snprintf(buf, n, "[[%.17g,%.17g,%.17g,%.17g],[%.17g,%.17g,%.17g,%.17g],[%.17g,%.17g,%.17g,%.17g],[0,0,0,1]]", M[0],
             M[1], M[2], M[3], M[4], M[5], M[6], M[7], M[8], M[9], M[10], M[11]);
}

/* Keyframes: positions evenly on a line (Catmull-Rom with reflected ends is then linear),
 * rotations about one axis by 0, 30, 60 degrees (slerp: 15-degree steps at 5 frames). */
static void test_path_file_keyframes(void **state) {
    (void)state;
    const double axis[3] = {0.2, 1, 0.1};
    char path[1200], frames[8192] = "", m[1024];
    snprintf(path, sizeof path, "%s/keys.json", th_tmpdir());
    for (int i = 0; i < 3; i++) {
        double R[9], M[16];
        rot_axis(axis, i * 30 * M_PI / 180, R);
        for (int r = 0; r < 3; r++) {
            for (int k = 0; k < 3; k++) M[4 * r + k] = R[3 * r + k];
            M[4 * r + 3] = (r == 0 ? 1.0 : r == 1 ? -2.0 : 0.5) + i * (r == 0 ? 0.4 : r == 1 ? 0.1 : -0.2);
        }
        mat_json(m, sizeof m, M);
        size_t at = strlen(frames);
        snprintf(frames + at, sizeof frames - at, "%s{\"c2w\": %s, \"w\": 24, \"h\": 18, \"fl_x\": %d, \"fl_y\": %d, \"cx\": 12, \"cy\": 9}",
                 i ? ", " : "", m, 20 + 10 * i, 20 + 10 * i);
    }
    char text[10000];
    snprintf(text, sizeof text, "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": true, \"frames\": [%s]}", frames);
    write_file(path, text);
    /* a KLEVR-like normalisation: the file's world is the dataset's */
    double P[16 * 4];
    for (int i = 0; i < 4; i++) {
        double pos[3] = {3.0 * cos(i), 3.0 * sin(i), 1}, tgt[3] = {0, 0, 0}, up[3] = {0, 0, 1};
        look(pos, tgt, up, P + 16 * i);
    }
    const float scale[3] = {0.5f, 0.5f, 0.5f}, off[3] = {0.1f, -0.2f, 0.3f};
    Scene s, ps;
    mem_scene(&s, "klevr", 4, P, scale, off);
    assert_int_equal(render_path_file(&s, path, 5, &ps), 0);
    assert_int_equal(ps.ncam, 5);
    for (int i = 0; i < 5; i++) {
        const Camera *c = &ps.cams[i];
        double t = i * 0.5; /* keyframe parameter */
        double want_pos[3] = {1.0 + 0.4 * t, -2.0 + 0.1 * t, 0.5 - 0.2 * t}, R[9];
        rot_axis(axis, t * 30 * M_PI / 180, R);
        for (int r = 0; r < 3; r++) {
            assert_true(fabs(c->c2w_orig[4 * r + 3] - want_pos[r]) < 1e-9);
            assert_true(fabs(c->c2w[4 * r + 3] - (scale[r] * want_pos[r] + off[r])) < 1e-6);
            for (int k = 0; k < 3; k++) {
                assert_true(fabs(c->c2w_orig[4 * r + k] - R[3 * r + k]) < 1e-9);
                assert_true(fabs(c->c2w[4 * r + k] - scale[r] * R[3 * r + k]) < 1e-6);
            }
        }
        assert_true(fabsf(c->fx - (float)(20 + 5 * i)) < 1e-4f);
        assert_int_equal(c->w, 24);
        assert_int_equal(c->h, 18);
        assert_true(c->near > 0 && c->far > c->near);
    }
    /* camera_path.json of that path reads back as the same cameras (keyframes false) */
    char back[1200];
    snprintf(back, sizeof back, "%s/keys_back.json", th_tmpdir());
    assert_int_equal(render_path_write(&ps, back), 0);
    Scene ps2;
    assert_int_equal(render_path_file(&s, back, 99, &ps2), 0);
    assert_int_equal(ps2.ncam, 5);
    for (int i = 0; i < 5; i++) {
        assert_memory_equal(ps2.cams[i].c2w, ps.cams[i].c2w, sizeof ps.cams[i].c2w);
        assert_true(ps2.cams[i].fx == ps.cams[i].fx && ps2.cams[i].cx == ps.cams[i].cx);
    }
    free(ps.cams);
    free(ps2.cams);
    /* the interpolants on their own */
    double qa[4] = {1, 0, 0, 0}, qb[4] = {cos(M_PI / 4), 0, 0, sin(M_PI / 4)}, q[4];
    render_slerp(qa, qb, 0.5, q);
    assert_true(fabs(q[0] - cos(M_PI / 8)) < 1e-12 && fabs(q[3] - sin(M_PI / 8)) < 1e-12);
    double nb[4] = {-qb[0], -qb[1], -qb[2], -qb[3]};
    render_slerp(qa, nb, 0.5, q); /* the short way round either sign */
    assert_true(fabs(fabs(q[0]) - cos(M_PI / 8)) < 1e-12);
    double p0[3] = {0, 0, 0}, p1[3] = {1, 0, 0}, p2[3] = {1, 1, 0}, p3[3] = {0, 1, 0}, o[3];
    render_catmull_rom(p0, p1, p2, p3, 0, o);
    assert_true(fabs(o[0] - 1) < 1e-15 && fabs(o[1]) < 1e-15);
    render_catmull_rom(p0, p1, p2, p3, 1, o);
    assert_true(fabs(o[0] - 1) < 1e-15 && fabs(o[1] - 1) < 1e-15);
    render_catmull_rom(p0, p1, p2, p3, 0.5, o);
    assert_true(fabs(o[0] - 1.125) < 1e-12 && fabs(o[1] - 0.5) < 1e-12);
    scene_free(&s);
}

/* Bad files: CN_EINPUT naming the file and the field. */
static void test_path_file_bad(void **state) {
    (void)state;
    double P[16];
    double pos[3] = {3, 0, 1}, tgt[3] = {0, 0, 0}, up[3] = {0, 0, 1};
    look(pos, tgt, up, P);
    const float one[3] = {1, 1, 1}, zero[3] = {0, 0, 0};
    Scene s, ps;
    mem_scene(&s, "transforms", 1, P, one, zero);
    static const char *good = "{\"c2w\": [[1,0,0,0],[0,1,0,0],[0,0,1,3],[0,0,0,1]], \"w\": 8, \"h\": 6, \"fl_x\": 9, \"fl_y\": 9, \"cx\": 4, \"cy\": 3}";
    char skew[600];
    snprintf(skew, sizeof skew, "%s", good);
    memcpy(strstr(skew, "[1,0,0,0]"), "[2,0,0,0]", 9);
    static const struct {
        const char *head, *frames, *want;
    } cases[] = {
        {"\"format\": \"nerfstudio\", \"version\": 1, \"keyframes\": false", "G", "format"},
        {"\"format\": \"clnerf-camera-path\", \"version\": 2, \"keyframes\": false", "G", "version"},
        {"\"format\": \"clnerf-camera-path\", \"version\": 1", "G", "keyframes"},
        {"\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": false", "", "frames"},
        {"\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": false", "G, S", "frames[1].c2w"},
        {"\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": false", "G, W0", "frames[1].w"},
        {"\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": false", "G, NF", "frames[1].fl_x"},
        {"\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": true", "G, NEG", "frames[1].fl_x"},
    };
    char path[1200], text[4096], fr[2048];
    snprintf(path, sizeof path, "%s/bad_path.json", th_tmpdir());
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        fr[0] = 0;
        for (const char *t = cases[c].frames; *t; t++) {
            size_t at = strlen(fr);
            if (*t == 'G') snprintf(fr + at, sizeof fr - at, "%s", good);
            else if (*t == 'S') snprintf(fr + at, sizeof fr - at, "%s", skew);
            else if (!strncmp(t, "W0", 2)) { snprintf(fr + at, sizeof fr - at, "%s", good); memcpy(strstr(fr + at, "\"w\": 8"), "\"w\": 0", 6); t++; }
            else if (!strncmp(t, "NF", 2)) {
                snprintf(fr + at, sizeof fr - at, "{\"c2w\": [[1,0,0,0],[0,1,0,0],[0,0,1,3],[0,0,0,1]], \"w\": 8, \"h\": 6, \"fl_y\": 9, \"cx\": 4, \"cy\": 3}");
                t++;
            } else if (!strncmp(t, "NEG", 3)) {
                snprintf(fr + at, sizeof fr - at, "%s", good);
                memcpy(strstr(fr + at, "\"fl_x\": 9"), "\"fl_x\":-9", 9);
                t += 2;
            } else if (*t == ',' || *t == ' ') { fr[at] = *t; fr[at + 1] = 0; }
        }
        snprintf(text, sizeof text, "{%s, \"frames\": [%s]}", cases[c].head, fr);
        write_file(path, text);
        int rc = render_path_file(&s, path, 10, &ps);
        if (rc != CN_EINPUT || !strstr(cn_errmsg(), "bad_path.json") || !strstr(cn_errmsg(), cases[c].want))
            fail_msg("case %zu: rc %d, message '%s' (wanted '%s')", c, rc, cn_errmsg(), cases[c].want);
        cn_errclear();
    }
    /* a frame of another size is scaled to frames[0]'s */
    char big[600];
    snprintf(big, sizeof big, "%s", good);
    memcpy(strstr(big, "\"w\": 8, \"h\": 6"), "\"w\":16, \"h\":12", 14);
    snprintf(text, sizeof text, "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": false, \"frames\": [%s, %s]}", good, big);
    write_file(path, text);
    assert_int_equal(render_path_file(&s, path, 10, &ps), 0);
    assert_int_equal(ps.cams[1].w, 8);
    assert_int_equal(ps.cams[1].h, 6);
    assert_true(fabsf(ps.cams[1].fx - 4.5f) < 1e-6f && fabsf(ps.cams[1].cy - 1.5f) < 1e-6f);
    free(ps.cams);
    write_file(path, "{\"format\": \"clnerf-camera-path\", ");
    assert_int_equal(render_path_file(&s, path, 10, &ps), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "bad_path.json"));
    cn_errclear();
    scene_free(&s);
}

// ---------------------------------------------------------------------------
// The CLI end to end

/* Every PNG of dir a has a byte-identical twin in b; returns how many. */
static int same_pngs(const char *a, const char *b) {
    DIR *d = opendir(a);
    assert_non_null(d);
    struct dirent *e;
    int n = 0;
    while ((e = readdir(d)) != NULL) {
        size_t l = strlen(e->d_name);
        if (l < 4 || strcmp(e->d_name + l - 4, ".png") || strncmp(e->d_name, "path_", 5)) continue;
        char pa[1400], pb[1400];
        size_t na, nb;
        snprintf(pa, sizeof pa, "%s/%s", a, e->d_name);
        snprintf(pb, sizeof pb, "%s/%s", b, e->d_name);
        char *x = cn_read_file(pa, &na), *y = cn_read_file(pb, &nb);
        if (!x || !y || na != nb || memcmp(x, y, na)) fail_msg("%s and %s differ", pa, pb);
        free(x);
        free(y);
        n++;
    }
    closedir(d);
    return n;
}

static int path_frames(const char *file) {
    json_error_t je;
    json_t *j = json_load_file(file, 0, &je);
    if (!j) fail_msg("%s: %s", file, je.text);
    assert_string_equal(json_string_value(json_object_get(j, "format")), "clnerf-camera-path");
    assert_int_equal(json_integer_value(json_object_get(j, "version")), 1);
    assert_true(json_is_false(json_object_get(j, "keyframes")));
    int n = (int)json_array_size(json_object_get(j, "frames"));
    json_decref(j);
    return n;
}

#define TINY "--netdepth 2 --netwidth 16 --netdepth_fine 2 --netwidth_fine 16 --skips [0] --N_samples 8 --N_importance 8 --N_rand 64 --i_print 100"

static void test_cli(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    /* an LLFF run (NDC) and a 360 transforms.json run */
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "synth --format llff --out %s/cl_llff --size 32 --views 9 --supersample 1 --quiet", t), 0);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "train --data %s/cl_llff --out %s/cl_llff_run --iters 2 --factor 1 " TINY, t, t), 0);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "render --run %s/cl_llff_run --path spiral --frames 4", t), 0);
    assert_non_null(strstr(g_out, "camera_path.json"));
    char cp[1400], a[1200], b[1200];
    snprintf(a, sizeof a, "%s/cl_llff_run/path_spiral", t);
    snprintf(cp, sizeof cp, "%s/camera_path.json", a);
    assert_int_equal(path_frames(cp), 4);
    /* the written file renders the same images */
    snprintf(b, sizeof b, "%s/cl_llff_again", t);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "render --run %s/cl_llff_run --path %s --out %s", t, cp, b), 0);
    assert_int_equal(same_pngs(a, b), 4 * 4); /* view, depth, opacity, sheet */
    /* the LLFF run from poses alone (NDC as trained): info --cameras, then --poses renders
     * the test views as --split test with the images does */
    snprintf(cp, sizeof cp, "%s/cl_llff_cams.json", t);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "info --data %s/cl_llff --cameras %s", t, cp), 0);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "render --run %s/cl_llff_run --split test", t), 0);
    snprintf(b, sizeof b, "%s/cl_llff_poses", t);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "render --run %s/cl_llff_run --poses %s --split test --out %s", t, cp, b), 0);
    for (int v = 0; v < 9; v += 8) {
        char pa[1400], pb[1400];
        Image ia, ib;
        snprintf(pa, sizeof pa, "%s/cl_llff_run/render_test/img_%04d.png", t, v);
        snprintf(pb, sizeof pb, "%s/img_%04d.png", b, v);
        assert_int_equal(img_read(pa, &ia), 0);
        assert_int_equal(img_read(pb, &ib), 0);
        assert_int_equal(ia.w, ib.w);
        assert_int_equal(ia.h, ib.h);
        double e = 0;
        for (int k = 0; k < ia.w * ia.h * 3; k++) e = fmax(e, fabs(ia.px[k] - ib.px[k]));
        print_message("llff test view %d: poses alone vs with images: max difference %.4f\n", v, e);
        assert_true(e <= 2.0 / 255);
        img_free(&ia);
        img_free(&ib);
    }
    /* orbit of a 360 capture, video when ffmpeg is here */
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "synth --format transforms --out %s/cl_tr --size 16 --views 12 --supersample 1 --quiet", t), 0);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "train --data %s/cl_tr --out %s/cl_tr_run --iters 2 " TINY, t, t), 0);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "render --run %s/cl_tr_run --path orbit --frames 3", t), 0);
    snprintf(cp, sizeof cp, "%s/cl_tr_run/path_orbit/camera_path.json", t);
    assert_int_equal(path_frames(cp), 3);
    if (th_sh("command -v ffmpeg >/dev/null 2>&1") == 0) {
        snprintf(cp, sizeof cp, "%s/cl_tr_run/path_orbit/video.mp4", t);
        assert_true(cn_file_exists(cp));
    }
    /* keyframes through the CLI: --frames of them, into RUN/path_STEM */
    snprintf(cp, sizeof cp, "%s/my_path.json", t);
    write_file(cp, "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": true, \"frames\": ["
                   "{\"c2w\": [[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]], \"w\": 12, \"h\": 10, \"fl_x\": 14, \"fl_y\": 14, \"cx\": 6, \"cy\": 5},"
                   "{\"c2w\": [[0,0,1,4],[0,1,0,0],[-1,0,0,0],[0,0,0,1]], \"w\": 12, \"h\": 10, \"fl_x\": 14, \"fl_y\": 14, \"cx\": 6, \"cy\": 5}]}");
    snprintf(b, sizeof b, "%s/cl_tr_run/path_my_path", t);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "render --run %s/cl_tr_run --path %s --frames 5 --out %s", t, cp, b), 0);
    snprintf(cp, sizeof cp, "%s/camera_path.json", b);
    assert_int_equal(path_frames(cp), 5);
    int w, h, c;
    snprintf(cp, sizeof cp, "%s/path_0004.png", b);
    assert_int_equal(img_probe(cp, &w, &h, &c), 0);
    assert_int_equal(w, 12);
    assert_int_equal(h, 10);
    /* bad input: exit 2, one line naming the file and the field */
    snprintf(cp, sizeof cp, "%s/bad_cli_path.json", t);
    write_file(cp, "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": false, \"frames\": [{\"c2w\": [[1,0,0,0]]}]}");
    char args[2600];
    snprintf(args, sizeof args, "render --run %s/cl_tr_run --path %s", t, cp);
    assert_int_equal(th_run_cli(args, g_out, sizeof g_out), 2);
    assert_non_null(strstr(g_out, "bad_cli_path.json"));
    assert_non_null(strstr(g_out, "frames[0].c2w"));
    snprintf(args, sizeof args, "render --run %s/cl_tr_run --path %s/no_such_path.json", t, t);
    assert_int_equal(th_run_cli(args, g_out, sizeof g_out), 2);
    assert_non_null(strstr(g_out, "no_such_path.json"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_capture_orbit),
        cmocka_unit_test(test_capture_orbit_synth),
        cmocka_unit_test(test_llff_spiral),
        cmocka_unit_test(test_path_file_keyframes),
        cmocka_unit_test(test_path_file_bad),
        cmocka_unit_test(test_cli),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
