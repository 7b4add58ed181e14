/* scene_out.c - what `clnerf prepare` writes from a COLMAP model: transforms.json in
 * nerfstudio's fields, oriented and scaled as instant-ngp's colmap2nerf.py does, and
 * the downscaled image folders. */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../img/image.h"
#include "../scene/colmap.h"
#include "../scene/scene.h"
#include "../util/util.h"
#include "prepare.h"

// ---------------------------------------------------------------------------
// small 3-vector helpers (double)

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void cross3(const double *a, const double *b, double *o) {
    double r[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(o, r, sizeof r);
}
static double norm3(const double *a) { return sqrt(dot3(a, a)); }
static double det3(const double *a, const double *b, const double *c) {
    double x[3];
    cross3(b, c, x);
    return dot3(a, x);
}

/* The rotation taking unit vector a onto unit vector b (colmap2nerf's rotmat; for
 * a = -b, the half turn about x). */
static void rot_onto(const double *a, const double *b, double R[9]) {
    double v[3], c = dot3(a, b);
    cross3(a, b, v);
    if (c < -1 + 1e-10) {
        double h[9] = {1, 0, 0, 0, -1, 0, 0, 0, -1};
        memcpy(R, h, sizeof h);
        return;
    }
    double s2 = dot3(v, v), K[9] = {0, -v[2], v[1], v[2], 0, -v[0], -v[1], v[0], 0}, K2[9];
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) {
            K2[3 * r + k] = 0;
            for (int j = 0; j < 3; j++) K2[3 * r + k] += K[3 * r + j] * K[3 * j + k];
        }
    double f = (1 - c) / (s2 + 1e-10);
    for (int i = 0; i < 9; i++) R[i] = (i % 4 == 0) + K[i] + f * K2[i];
}

/* colmap2nerf's closest_point_2_lines: the midpoint of the closest points of two
 * lines (each parameter clamped to <= 0: in front of the OpenGL camera), and the
 * weight |da x db|^2. */
static double closest_2_lines(const double *oa, const double *da0, const double *ob, const double *db0, double *p) {
    double da[3], db[3], c[3], t[3];
    double la = norm3(da0), lb = norm3(db0);
    for (int k = 0; k < 3; k++) { da[k] = da0[k] / la; db[k] = db0[k] / lb; t[k] = ob[k] - oa[k]; }
    cross3(da, db, c);
    double denom = dot3(c, c);
    double ta = det3(t, db, c) / (denom + 1e-10), tb = det3(t, da, c) / (denom + 1e-10);
    if (ta > 0) ta = 0;
    if (tb > 0) tb = 0;
    for (int k = 0; k < 3; k++) p[k] = 0.5 * (oa[k] + ta * da[k] + ob[k] + tb * db[k]);
    return denom;
}

static json_t *jmat(const double *m, int rows, int cols) {
    json_t *a = json_array();
    for (int r = 0; r < rows; r++) {
        json_t *row = json_array();
        for (int k = 0; k < cols; k++) json_array_append_new(row, json_real(m[r * cols + k]));
        json_array_append_new(a, row);
    }
    return a;
}

static int dump(FILE *f, void *arg) {
    if (json_dumpf((json_t *)arg, f, JSON_INDENT(2) | JSON_REAL_PRECISION(17))) return CN_ERUNTIME;
    return fputc('\n', f) == EOF ? CN_ERUNTIME : 0;
}

static double sharpness_of(const PrepStats *st, const char *name) {
    if (!st->sharpness) return NAN;
    for (int i = 0; i < st->nnames; i++)
        if (!strcmp(st->names[i], name)) return st->sharpness[i];
    return NAN;
}

// ---------------------------------------------------------------------------

int prep_write_transforms(const char *dir, const PrepStats *st) {
    Scene s;
    SceneOpts so;
    scene_opts_default(&so);
    so.load_images = 0;
    so.test_every = 8;
    int rc = scene_load_colmap(&s, dir, &so);
    if (rc) return rc;
    int n = s.ncam;
    /* the summed camera up (OpenGL +y column) onto +z */
    double up[3] = {0, 0, 0}, z[3] = {0, 0, 1}, R[9];
    for (int i = 0; i < n; i++)
        for (int r = 0; r < 3; r++) up[r] += s.cams[i].c2w_orig[4 * r + 1];
    double ul = norm3(up);
    if (!(ul > 0)) { up[0] = 0; up[1] = 0; up[2] = 1; ul = 1; }
    for (int r = 0; r < 3; r++) up[r] /= ul;
    rot_onto(up, z, R);
    double *M = cn_malloc(sizeof(double) * 16 * (size_t)n);
    for (int i = 0; i < n; i++) {
        const double *c = s.cams[i].c2w_orig;
        double *m = M + 16 * i;
        for (int r = 0; r < 3; r++)
            for (int k = 0; k < 4; k++) m[4 * r + k] = R[3 * r] * c[k] + R[3 * r + 1] * c[4 + k] + R[3 * r + 2] * c[8 + k];
        m[12] = m[13] = m[14] = 0;
        m[15] = 1;
    }
    /* the centre of attention: where the optical axes pass closest to each other */
    double tot[3] = {0, 0, 0}, totw = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) {
            const double *a = M + 16 * i, *b = M + 16 * j;
            double oa[3] = {a[3], a[7], a[11]}, da[3] = {a[2], a[6], a[10]};
            double ob[3] = {b[3], b[7], b[11]}, db[3] = {b[2], b[6], b[10]}, p[3];
            double w = closest_2_lines(oa, da, ob, db, p);
            if (w > 1e-5) {
                for (int k = 0; k < 3; k++) tot[k] += p[k] * w;
                totw += w;
            }
        }
    if (totw > 0) {
        for (int k = 0; k < 3; k++) tot[k] /= totw;
    } else { /* parallel axes (a forward-facing capture): the mean camera position */
        for (int i = 0; i < n; i++)
            for (int k = 0; k < 3; k++) tot[k] += M[16 * i + 4 * k + 3] / n;
    }
    double avg = 0;
    for (int i = 0; i < n; i++) {
        double t[3];
        for (int k = 0; k < 3; k++) t[k] = M[16 * i + 4 * k + 3] - tot[k];
        avg += norm3(t) / n;
    }
    double scale = avg > 0 ? 4.0 / avg : 1.0;
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) M[16 * i + 4 * k + 3] = (M[16 * i + 4 * k + 3] - tot[k]) * scale;
    /* world_new = scale * (R world_colmap - tot): the transform applied, 3x4 and the scale */
    double A[12];
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) A[4 * r + k] = R[3 * r + k];
        A[4 * r + 3] = -tot[r];
    }
    /* the sparse points' box (the loader's: 1st..99th percentiles, inflated) in the new world,
     * at most 2x the mean camera distance from the centre */
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int corner = 0; corner < 8; corner++) {
        double p[3], q[3];
        for (int k = 0; k < 3; k++) p[k] = (corner >> k) & 1 ? s.box_max[k] : s.box_min[k];
        for (int r = 0; r < 3; r++) {
            q[r] = scale * (R[3 * r] * p[0] + R[3 * r + 1] * p[1] + R[3 * r + 2] * p[2] - tot[r]);
            lo[r] = fmin(lo[r], q[r]);
            hi[r] = fmax(hi[r], q[r]);
        }
    }
    for (int k = 0; k < 3; k++) {
        lo[k] = fmax(lo[k], -8.0);
        hi[k] = fmin(hi[k], 8.0);
        if (!(hi[k] > lo[k])) { lo[k] = -8.0; hi[k] = 8.0; }
    }

    const Camera *c0 = &s.cams[0];
    json_t *j = json_object();
    const char *model = c0->dist_model == CAM_DIST_FISHEYE ? "OPENCV_FISHEYE" : c0->dist_model == CAM_DIST_OPENCV ? "OPENCV" : "PINHOLE";
    json_object_set_new(j, "camera_model", json_string(model));
    json_object_set_new(j, "fl_x", json_real(c0->fx));
    json_object_set_new(j, "fl_y", json_real(c0->fy));
    json_object_set_new(j, "cx", json_real(c0->cx));
    json_object_set_new(j, "cy", json_real(c0->cy));
    json_object_set_new(j, "w", json_integer(c0->w));
    json_object_set_new(j, "h", json_integer(c0->h));
    if (c0->dist_model == CAM_DIST_FISHEYE) {
        static const char *const kk[4] = {"k1", "k2", "k3", "k4"};
        for (int k = 0; k < 4; k++) json_object_set_new(j, kk[k], json_real(c0->dist[k]));
    } else if (c0->dist_model == CAM_DIST_OPENCV) {
        json_object_set_new(j, "k1", json_real(c0->dist[0]));
        json_object_set_new(j, "k2", json_real(c0->dist[1]));
        if (c0->dist[2] != 0) json_object_set_new(j, "k3", json_real(c0->dist[2]));
        json_object_set_new(j, "p1", json_real(c0->dist[4]));
        json_object_set_new(j, "p2", json_real(c0->dist[5]));
    }
    json_t *frames = json_array();
    int several = 0;
    for (int i = 0; i < n; i++) {
        const Camera *c = &s.cams[i];
        json_t *f = json_object();
        char fp[1200];
        snprintf(fp, sizeof fp, "images/%s", c->name);
        json_object_set_new(f, "file_path", json_string(fp));
        json_object_set_new(f, "transform_matrix", jmat(M + 16 * i, 4, 4));
        double sh = sharpness_of(st, c->name);
        if (isfinite(sh)) json_object_set_new(f, "sharpness", json_real(sh));
        /* a camera of its own (several COLMAP cameras): its intrinsics in the frame */
        if (c->fx != c0->fx || c->fy != c0->fy || c->cx != c0->cx || c->cy != c0->cy || c->dist_model != c0->dist_model ||
            memcmp(c->dist, c0->dist, sizeof c->dist)) {
            several = 1;
            json_object_set_new(f, "fl_x", json_real(c->fx));
            json_object_set_new(f, "fl_y", json_real(c->fy));
            json_object_set_new(f, "cx", json_real(c->cx));
            json_object_set_new(f, "cy", json_real(c->cy));
            if (c->dist_model == CAM_DIST_OPENCV) {
                json_object_set_new(f, "k1", json_real(c->dist[0]));
                json_object_set_new(f, "k2", json_real(c->dist[1]));
                json_object_set_new(f, "p1", json_real(c->dist[4]));
                json_object_set_new(f, "p2", json_real(c->dist[5]));
            }
        }
        json_array_append_new(frames, f);
    }
    json_object_set_new(j, "frames", frames);
    json_object_set_new(j, "applied_transform", jmat(A, 3, 4));
    json_object_set_new(j, "applied_scale", json_real(scale));
    json_t *aabb = json_array();
    json_array_append_new(aabb, json_pack("[fff]", lo[0], lo[1], lo[2]));
    json_array_append_new(aabb, json_pack("[fff]", hi[0], hi[1], hi[2]));
    json_object_set_new(j, "aabb", aabb);
    json_t *pr = json_object();
    json_object_set_new(pr, "registered", json_integer(st->registered));
    json_object_set_new(pr, "images", json_integer(st->total));
    json_object_set_new(pr, "points", json_integer(st->points));
    json_object_set_new(pr, "mapper_runs", json_integer(st->map_tries));
    json_object_set_new(pr, "mean_reprojection_error_px", json_real(st->reproj_px));
    json_object_set_new(pr, "matcher", json_string(st->matcher));
    json_object_set_new(pr, "colmap_camera_model", json_string(st->camera_model));
    json_object_set_new(pr, "max_image_size", json_integer(st->max_size));
    json_object_set_new(pr, "max_num_features", json_integer(st->features));
    json_object_set_new(pr, "several_cameras", json_boolean(several));
    json_object_set_new(pr, "normalization",
                        json_string("world = applied_scale * (applied_transform @ [colmap_world; 1]): summed camera up "
                                    "onto +z, centre of attention at 0, mean camera distance 4 (instant-ngp colmap2nerf)"));
    json_object_set_new(j, "clnerf_prepare", pr);
    char path[2048];
    rc = cn_write_atomic_fn(cn_path_join(path, sizeof path, dir, "transforms.json"), dump, j);
    json_decref(j);
    free(M);
    scene_free(&s);
    return rc;
}

// ---------------------------------------------------------------------------

/* im cropped to a multiple of k on each side, then area-filtered by k. */
static int crop_down(const Image *im, int k, Image *out) {
    int w = im->w - im->w % k, h = im->h - im->h % k;
    if (w < k || h < k) return cn_err(CN_EINPUT, "image %dx%d is too small for a downscale by %d", im->w, im->h, k);
    Image c = {w, h, im->c, NULL};
    c.px = cn_malloc((size_t)w * h * im->c * sizeof(float));
    for (int y = 0; y < h; y++)
        memcpy(c.px + (size_t)y * w * im->c, im->px + (size_t)y * im->w * im->c, (size_t)w * im->c * sizeof(float));
    int rc = img_downscale(&c, k, out);
    img_free(&c);
    return rc;
}

int prep_downscales(const char *dir, char **names, int n, PrepBar *bar) {
    static const int ks[3] = {2, 4, 8};
    char sub[2048], path[4096];
    for (int q = 0; q < 3; q++) {
        char name[32];
        snprintf(name, sizeof name, "images_%d", ks[q]);
        if (cn_mkdirs(cn_path_join(sub, sizeof sub, dir, name))) return CN_ERUNTIME;
    }
    for (int i = 0; i < n; i++) {
        Image im;
        snprintf(path, sizeof path, "%s/images/%s", dir, names[i]);
        int rc = img_read(path, &im);
        if (rc) return rc;
        for (int q = 0; q < 3 && !rc; q++) {
            Image d;
            if ((rc = crop_down(&im, ks[q], &d)) != 0) break;
            snprintf(path, sizeof path, "%s/images_%d/%s", dir, ks[q], names[i]);
            rc = img_write_png(path, d.w, d.h, d.c, d.px);
            img_free(&d);
        }
        img_free(&im);
        if (rc) return rc;
        if (bar) prep_bar_set(bar, i + 1);
    }
    return 0;
}
