/* distort.c - see distort.h. The iterations here are kernels/rays.cl's (and
 * tests/ref/rays_ref.c's) in double: the same start, step, guard and stopping rule. */
#include "distort.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"
#include "colmap.h"

#define PI 3.14159265358979323846

// --- OPENCV ---------------------------------------------------------------------------
void dist_opencv_forward(const float k[8], double x, double y, double *xd, double *yd) {
    double k1 = k[0], k2 = k[1], k3 = k[2], k4 = k[3], p1 = k[4], p2 = k[5];
    double r = x * x + y * y;
    double d = 1.0 + r * (k1 + r * (k2 + r * (k3 + r * k4)));
    *xd = d * x + 2 * p1 * x * y + p2 * (r + 2 * x * x);
    *yd = d * y + 2 * p2 * x * y + p1 * (r + 2 * y * y);
}

/* Residual of the forward model at (x, y) against (xd, yd) and its Jacobian. */
static void opencv_residual(const float k[8], double x, double y, double xd, double yd, double *fx, double *fy,
                            double *fx_x, double *fx_y, double *fy_x, double *fy_y) {
    double k1 = k[0], k2 = k[1], k3 = k[2], k4 = k[3], p1 = k[4], p2 = k[5];
    double r = x * x + y * y;
    double d = 1.0 + r * (k1 + r * (k2 + r * (k3 + r * k4)));
    *fx = d * x + 2 * p1 * x * y + p2 * (r + 2 * x * x) - xd;
    *fy = d * y + 2 * p2 * x * y + p1 * (r + 2 * y * y) - yd;
    double d_r = k1 + r * (2 * k2 + r * (3 * k3 + r * 4 * k4));
    double d_x = 2 * x * d_r, d_y = 2 * y * d_r;
    *fx_x = d + d_x * x + 2 * p1 * y + 6 * p2 * x;
    *fx_y = d_x * y + 2 * p1 * x + 2 * p2 * y;
    *fy_x = d_y * x + 2 * p2 * y + 2 * p1 * x;
    *fy_y = d + d_y * y + 2 * p2 * x + 6 * p1 * y;
}

int dist_opencv_undistort(const float k[8], double xd, double yd, double stop, double *xo, double *yo) {
    double x = xd, y = yd;
    int n = -1;
    for (int it = 0; it < DIST_ITERS; it++) {
        double fx, fy, fx_x, fx_y, fy_x, fy_y;
        opencv_residual(k, x, y, xd, yd, &fx, &fy, &fx_x, &fx_y, &fy_x, &fy_y);
        double den = fy_x * fx_y - fx_x * fy_y;
        double sx = fabs(den) > DIST_DET_EPS ? (fx * fy_y - fy * fx_y) / den : 0.0;
        double sy = fabs(den) > DIST_DET_EPS ? (fy * fx_x - fx * fy_x) / den : 0.0;
        x += sx;
        y += sy;
        if (!isfinite(x) || !isfinite(y)) break;
        if (sx * sx + sy * sy < stop) { n = it + 1; break; }
    }
    *xo = x;
    *yo = y;
    return n;
}

// --- FISHEYE ------------------------------------------------------------------------------
double dist_fisheye_forward(const float k[8], double th) {
    double t2 = th * th;
    return th * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))));
}

/* d theta_d / d theta */
static double fisheye_slope(const float k[8], double th) {
    double t2 = th * th;
    return 1.0 + t2 * (3 * (double)k[0] + t2 * (5 * (double)k[1] + t2 * (7 * (double)k[2] + t2 * 9 * (double)k[3])));
}

int dist_fisheye_undistort(const float k[8], double rd, double stop, double *out) {
    double th = rd;
    int n = -1;
    for (int it = 0; it < DIST_ITERS; it++) {
        double f = dist_fisheye_forward(k, th) - rd, fp = fisheye_slope(k, th);
        double st = fabs(fp) > DIST_DET_EPS ? f / fp : 0.0;
        th -= st;
        if (!isfinite(th)) break;
        if (st * st < stop) { n = it + 1; break; }
    }
    *out = th;
    return n;
}

// --- directions ---------------------------------------------------------------------------
int dist_direction(int model, const float k[8], double xd, double yd, double d[3]) {
    if (model == CAM_DIST_FISHEYE) {
        double rd = sqrt(xd * xd + yd * yd), th;
        int n = dist_fisheye_undistort(k, rd, DIST_STOP, &th);
        double s = rd > 1e-12 ? sin(th) / rd : 1.0;
        d[0] = s * xd;
        d[1] = -(s * yd);
        d[2] = -cos(th);
        return n < 0 ? -1 : 0;
    }
    double x = xd, y = yd;
    int n = 0;
    if (model == CAM_DIST_OPENCV) n = dist_opencv_undistort(k, xd, yd, DIST_STOP, &x, &y);
    d[0] = x;
    d[1] = -y;
    d[2] = -1;
    return n < 0 ? -1 : 0;
}

int dist_project(int model, const float k[8], const double d[3], double *xd, double *yd) {
    if (model == CAM_DIST_FISHEYE) {
        double r = sqrt(d[0] * d[0] + d[1] * d[1]), th = atan2(r, -d[2]);
        if (r == 0) {
            *xd = *yd = 0;
            return th == 0 ? 0 : -1;
        }
        double td = dist_fisheye_forward(k, th);
        *xd = td * d[0] / r;
        *yd = td * -d[1] / r;
        return 0;
    }
    if (!(d[2] < 0)) return -1;
    double x = d[0] / -d[2], y = -d[1] / -d[2];
    if (model == CAM_DIST_OPENCV) dist_opencv_forward(k, x, y, xd, yd);
    else { *xd = x; *yd = y; }
    return 0;
}

double dist_min_cos(const Camera *c, double off) {
    double worst = 1;
    enum { NS = 64 };
    for (int e = 0; e < 4; e++)
        for (int i = 0; i <= NS; i++) {
            double t = (double)i / NS, u, v;
            if (e < 2) { u = t * (c->w - 1); v = e ? c->h - 1 : 0; }
            else { v = t * (c->h - 1); u = e == 3 ? c->w - 1 : 0; }
            double d[3];
            if (dist_direction(c->dist_model, c->dist, (u + off - c->cx) / c->fx, (v + off - c->cy) / c->fy, d))
                return -1;
            double cs = -d[2] / sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            if (!(cs < worst)) continue;
            worst = cs;
        }
    return worst;
}

// --- descriptions ------------------------------------------------------------------------
const char *dist_model_name(int model) {
    return model == CAM_DIST_OPENCV ? "OPENCV" : model == CAM_DIST_FISHEYE ? "OPENCV_FISHEYE" : "PINHOLE";
}

double dist_short(float v) {
    char b[32];
    for (int p = 6; p < 9; p++) {
        snprintf(b, sizeof b, "%.*g", p, (double)v);
        if ((float)strtod(b, NULL) == v) return strtod(b, NULL);
    }
    return v;
}

const char *dist_describe(int model, const float k[8], char *buf, size_t n) {
    static const char *const names[6] = {"k1", "k2", "k3", "k4", "p1", "p2"};
    int nk = model == CAM_DIST_OPENCV ? 6 : model == CAM_DIST_FISHEYE ? 4 : 0;
    size_t at = (size_t)snprintf(buf, n, "%s", nk ? dist_model_name(model) : "none");
    for (int i = 0; i < nk && at < n; i++) at += (size_t)snprintf(buf + at, n - at, " %s %.9g", names[i], dist_short(k[i]));
    return buf;
}

// --- the load-time check -------------------------------------------------------------------
static int same_lens(const Camera *a, const Camera *b) {
    return a->w == b->w && a->h == b->h && a->fx == b->fx && a->fy == b->fy && a->cx == b->cx && a->cy == b->cy &&
           a->dist_model == b->dist_model && !memcmp(a->dist, b->dist, sizeof a->dist);
}

/* The file to name: the pose file; for a dataset directory, its transforms.json or
 * COLMAP cameras file; else the camera's image. */
static const char *source_name(const Scene *s, const Camera *c, char *buf, size_t n) {
    if (s->source[0] && cn_file_exists(s->source) && !cn_is_dir(s->source)) return s->source;
    if (s->source[0] && cn_is_dir(s->source)) {
        char md[2048], p[2100];
        if (!strcmp(s->format, "transforms") &&
            cn_file_exists(cn_path_join(buf, n, s->source, "transforms.json")))
            return buf;
        if (!strcmp(s->format, "colmap") && colmap_model_dir(s->source, md, sizeof md)) {
            if (cn_file_exists(cn_path_join(p, sizeof p, md, "cameras.bin"))) return cn_path_join(buf, n, md, "cameras.bin");
            return cn_path_join(buf, n, md, "cameras.txt");
        }
    }
    return c->file;
}

static int check_camera(const Scene *s, const Camera *c) {
    double off = s->pixel_offset ? 0.5 : 0.0, rmax = 0, rmin = INFINITY;
    int fish = c->dist_model == CAM_DIST_FISHEYE, worst_u = 0, worst_v = 0;
    const char *why = NULL;
    char whybuf[160];
    int bu = 0, bv = 0;
    enum { G = 32 };
    /* every border pixel (nb of them), then a G+1 x G+1 grid */
    long nb = c->h > 1 ? 2L * c->w + 2L * (c->h - 2) : c->w, total = nb + (G + 1) * (G + 1);
    for (long i = 0; i < total && !why; i++) {
        int u, v;
        if (i < c->w) { u = (int)i; v = 0; }
        else if (i < nb && c->h > 1 && i < 2L * c->w) { u = (int)(i - c->w); v = c->h - 1; }
        else if (i < nb) {
            long j = i - 2L * c->w;
            u = j % 2 ? c->w - 1 : 0;
            v = 1 + (int)(j / 2);
        } else {
            long j = i - nb;
            u = (int)lround((double)(j % (G + 1)) * (c->w - 1) / G);
            v = (int)lround((double)(j / (G + 1)) * (c->h - 1) / G);
        }
        double xd = (u + off - c->cx) / c->fx, yd = (v + off - c->cy) / c->fy, r;
        bu = u; bv = v;
        if (fish) {
            double rd = sqrt(xd * xd + yd * yd), th;
            int n = dist_fisheye_undistort(c->dist, rd, DIST_STOP, &th);
            if (n < 0 || fabs(dist_fisheye_forward(c->dist, th) - rd) > 1e-8 * (1 + rd)) {
                why = "Newton's method does not converge";
            } else if (th < 0 || th >= PI) {
                snprintf(whybuf, sizeof whybuf, "the inverse gives an angle of %.4g rad to the axis, outside [0, pi)", th);
                why = whybuf;
            } else if (!(fisheye_slope(c->dist, th) > 0)) {
                why = "the distorted radius does not grow with the angle there";
            }
            r = th;
        } else {
            double x, y, ex, ey;
            int n = dist_opencv_undistort(c->dist, xd, yd, DIST_STOP, &x, &y);
            if (n >= 0) dist_opencv_forward(c->dist, x, y, &ex, &ey);
            if (n < 0 || fabs(ex - xd) > 1e-8 * (1 + fabs(xd)) || fabs(ey - yd) > 1e-8 * (1 + fabs(yd))) {
                why = "Newton's method does not converge";
            } else {
                double fx, fy, fx_x, fx_y, fy_x, fy_y;
                opencv_residual(c->dist, x, y, xd, yd, &fx, &fy, &fx_x, &fx_y, &fy_x, &fy_y);
                if (!(fx_x * fy_y - fx_y * fy_x > 0)) why = "the distortion's Jacobian is not positive there (the image folds)";
            }
            r = sqrt(x * x + y * y);
        }
        if (!why && r > rmax) { rmax = r; worst_u = u; worst_v = v; }
        if (!why && r < rmin) rmin = r;
    }
    /* the image's radii: from 0 when it holds the principal point, else from its border's
     * nearest (every border pixel is sampled) */
    if (c->cx >= 0 && c->cx <= c->w && c->cy >= 0 && c->cy <= c->h) rmin = 0;
    if (!why) {
        /* the distorted radius must grow with the radius over the image's radii */
        enum { NR = 2048 };
        for (int i = 0; i <= NR && !why; i++) {
            double rr = rmin + (rmax - rmin) * i / NR, t2 = rr * rr, g;
            if (fish) g = fisheye_slope(c->dist, rr);
            else g = 1.0 + t2 * (3 * (double)c->dist[0] + t2 * (5 * (double)c->dist[1] + t2 * (7 * (double)c->dist[2] + t2 * 9 * (double)c->dist[3])));
            if (!(g > 0)) {
                snprintf(whybuf, sizeof whybuf,
                         "the distorted radius decreases with the radius beyond %.4g (normalised%s), inside the image",
                         rr, fish ? " angle" : "");
                why = whybuf;
                bu = worst_u; bv = worst_v;
            }
        }
    }
    if (!why) return 0;
    char name[2200], desc[200];
    return cn_err(CN_EINPUT, "%s: k1..: the lens distortion cannot be inverted over the image (pixel %d,%d): %s (%s, %dx%d, fx %g fy %g cx %g cy %g)",
                  source_name(s, c, name, sizeof name), bu, bv, why, dist_describe(c->dist_model, c->dist, desc, sizeof desc),
                  c->w, c->h, c->fx, c->fy, c->cx, c->cy);
}

int dist_check_scene(const Scene *s) {
    int *seen = NULL, nseen = 0, rc = 0;
    for (int i = 0; i < s->ncam && !rc; i++) {
        const Camera *c = &s->cams[i];
        if (c->dist_model == CAM_DIST_NONE) continue;
        int dup = 0;
        for (int j = nseen - 1; j >= 0 && !dup; j--) dup = same_lens(c, &s->cams[seen[j]]);
        if (dup) continue;
        for (int k = 0; k < 8; k++)
            if (!isfinite(c->dist[k])) {
                char name[2200];
                rc = cn_err(CN_EINPUT, "%s: k1..: lens distortion coefficient %d is not finite", source_name(s, c, name, sizeof name), k);
            }
        if (!rc) rc = check_camera(s, c);
        seen = cn_realloc(seen, sizeof(int) * (size_t)(nseen + 1));
        seen[nseen++] = i;
    }
    free(seen);
    return rc;
}
