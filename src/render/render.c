/* render.c - whole views, camera paths, depth pictures and comparison sheets. */
#include "render.h"

#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "../img/image.h"
#include "../scene/distort.h"
#include "../scene/rays.h"
#include "../scene/scene_int.h" /* scene_camera_bounds, scene_check_pose, sj_*: path cameras as loaded ones */
#include "../train/plot.h"
#include "../train/progress.h"
#include "../train/train.h"
#include "../util/util.h"

// ----------------------------------------------------------------------------
// views

void view_alloc(View *v, int w, int h) {
    size_t np = (size_t)w * h, f = sizeof(float);
    memset(v, 0, sizeof *v);
    v->w = w;
    v->h = h;
    v->rgb = cn_malloc(np * 3 * f);
    v->depth = cn_malloc(np * f);
    v->zdepth = cn_malloc(np * f);
    v->acc = cn_malloc(np * f);
    v->disp = cn_malloc(np * f);
}

void render_view(Model *m, Batcher *bt, const Scene *s, int cam, View *v, void (*progress)(double f, void *arg),
                 void *arg) {
    if (m->render_view) { /* a model that renders whole views (splats) */
        if (m->render_view(m, s, cam, v)) cn_die_last(CN_ERUNTIME);
        if (progress) progress(1.0, arg);
        return;
    }
    Clx *c = m->c;
    const Camera *cm = &s->cams[cam];
    size_t np = (size_t)cm->w * cm->h, f = sizeof(float);
    view_alloc(v, cm->w, cm->h);
    int cap = bt->cap;
    uint32_t *ids = cn_malloc((size_t)cap * 2 * sizeof(uint32_t));
    RenderOut out;
    memset(&out, 0, sizeof out);
    out.rgb = clx_alloc(c, (size_t)cap * 3 * f);
    out.depth = clx_alloc(c, (size_t)cap * f);
    out.acc = clx_alloc(c, (size_t)cap * f);
    out.disp = clx_alloc(c, (size_t)cap * f);
    float *dh = cn_malloc((size_t)cap * 3 * f);
    for (long start = 0; start < (long)np; start += cap) {
        int n = rays_camera_ids(s, cam, start, cap, ids);
        if (n <= 0) break;
        batcher_make(bt, ids, n);
        m->render(m, &bt->b, &out);
        clx_read(c, out.rgb, v->rgb + start * 3, (size_t)n * 3 * f);
        clx_read(c, out.acc, v->acc + start, (size_t)n * f);
        clx_read(c, out.disp, v->disp + start, (size_t)n * f);
        /* depth is the ray parameter t: a distance when directions are unit, else the
         * camera z (nerf-pytorch's d has camera z = 1); |d| converts between them */
        clx_read(c, out.depth, v->depth + start, (size_t)n * f);
        clx_read(c, bt->b.d, dh, (size_t)n * 3 * f);
        for (int i = 0; i < n; i++) {
            long p = start + i;
            int x = (int)(p % cm->w), y = (int)(p / cm->w);
            float off = s->pixel_offset ? 0.5f : 0.0f;
            float dx = (x + off - cm->cx) / cm->fx, dy = (y + off - cm->cy) / cm->fy;
            float dnorm = sqrtf(dh[3 * i] * dh[3 * i] + dh[3 * i + 1] * dh[3 * i + 1] + dh[3 * i + 2] * dh[3 * i + 2]);
            float dist = v->depth[p] * dnorm;
            v->depth[p] = dist;
            if (cm->dist_model != CAM_DIST_NONE) {
                /* the undistorted ray's cosine to the axis (as kernels/rays.cl undistorts) */
                double dc[3];
                dist_direction(cm->dist_model, cm->dist, dx, dy, dc);
                double cs = -dc[2] / sqrt(dc[0] * dc[0] + dc[1] * dc[1] + dc[2] * dc[2]);
                v->zdepth[p] = (float)(dist * cs);
            } else {
                v->zdepth[p] = dist / sqrtf(dx * dx + dy * dy + 1.0f);
            }
        }
        if (progress) progress((double)(start + n) / (double)np, arg);
    }
    free(dh);
    free(ids);
    clx_free(c, out.rgb); clx_free(c, out.depth); clx_free(c, out.acc); clx_free(c, out.disp);
}

void view_free(View *v) {
    free(v->rgb); free(v->depth); free(v->zdepth); free(v->acc); free(v->disp);
    memset(v, 0, sizeof *v);
}

// ----------------------------------------------------------------------------
// colour maps (polynomial fits: turbo by Google, viridis by matplotlib's data)

static float clamp01(float x) { return x < 0 ? 0 : (x > 1 ? 1 : x); }

void colormap_turbo(float t, float rgb[3]) {
    t = clamp01(t);
    const float r4[6] = {0.13572138f, 4.61539260f, -42.66032258f, 132.13108234f, -152.94239396f, 59.28637943f};
    const float g4[6] = {0.09140261f, 2.19418839f, 4.84296658f, -14.18503333f, 4.27729857f, 2.82956604f};
    const float b4[6] = {0.10667330f, 12.64194608f, -60.58204836f, 110.36276771f, -89.90310912f, 27.34824973f};
    float p = 1, r = 0, g = 0, b = 0;
    for (int i = 0; i < 6; i++) {
        r += r4[i] * p; g += g4[i] * p; b += b4[i] * p;
        p *= t;
    }
    rgb[0] = clamp01(r); rgb[1] = clamp01(g); rgb[2] = clamp01(b);
}

void colormap_viridis(float t, float rgb[3]) {
    t = clamp01(t);
    const float c0[3] = {0.2777273272234177f, 0.005407344544966578f, 0.3340998053353061f};
    const float c1[3] = {0.1050930431085774f, 1.404613529898575f, 1.384590162594685f};
    const float c2[3] = {-0.3308618287255563f, 0.214847559468213f, 0.09509516302823659f};
    const float c3[3] = {-4.634230498983486f, -5.799100973351585f, -19.33244095627987f};
    const float c4[3] = {6.228269936347081f, 14.17993336680509f, 56.69055260068105f};
    const float c5[3] = {4.776384997670288f, -13.74514537774601f, -65.35303263337234f};
    const float c6[3] = {-5.435455855934631f, 4.645852612178535f, 26.3124352495832f};
    for (int i = 0; i < 3; i++)
        rgb[i] = clamp01(c0[i] + t * (c1[i] + t * (c2[i] + t * (c3[i] + t * (c4[i] + t * (c5[i] + t * c6[i]))))));
}

static int cmp_float(const void *a, const void *b) {
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

void depth_range(const float *depth, const float *acc, int n, float *near, float *far) {
    float *v = cn_malloc((size_t)(n ? n : 1) * sizeof(float));
    int k = 0;
    for (int i = 0; i < n; i++)
        if ((!acc || acc[i] >= 0.5f) && isfinite(depth[i])) v[k++] = depth[i];
    if (k >= 16) {
        qsort(v, (size_t)k, sizeof(float), cmp_float);
        float lo = v[k / 50], hi = v[k - 1 - k / 50];
        if (hi > lo) { *near = lo; *far = hi; }
    }
    free(v);
}

float *depth_picture(const float *depth, const float *acc, int w, int h, float near, float far, int viridis,
                     int *out_h) {
    int bar = 24, H = h + bar;
    float *px = cn_malloc((size_t)w * H * 3 * sizeof(float));
    float span = far > near ? far - near : 1.0f;
    for (int i = 0; i < w * h; i++) {
        float *o = px + 3 * i;
        if (acc && acc[i] < 0.5f) { o[0] = o[1] = o[2] = 1.0f; continue; }
        float t = (depth[i] - near) / span;
        if (viridis) colormap_viridis(t, o); else colormap_turbo(t, o);
    }
    /* colour bar: a gradient strip, then the near and far values as text */
    for (int y = h; y < H; y++)
        for (int x = 0; x < w; x++) {
            float *o = px + 3 * ((size_t)y * w + x);
            if (y < h + 8) {
                float t = (float)x / (float)(w > 1 ? w - 1 : 1);
                if (viridis) colormap_viridis(t, o); else colormap_turbo(t, o);
            } else {
                o[0] = o[1] = o[2] = 1.0f;
            }
        }
    char lo[32], hi[32];
    snprintf(lo, sizeof lo, "%.2f", near);
    snprintf(hi, sizeof hi, "%.2f", far);
    const float black[3] = {0, 0, 0};
    plot_text(px, w, H, 2, h + 11, lo, black);
    plot_text(px, w, H, w - 2 - plot_text_width(hi), h + 11, hi, black);
    *out_h = H;
    return px;
}

int write_sheet(const char *path, const float *gt, const float *rgb, const float *depth_rgb, int w, int h,
                int depth_h) {
    int panels = gt ? 4 : 2, gap = 4;
    int W = panels * w + (panels - 1) * gap, H = depth_h > h ? depth_h : h;
    float *px = cn_malloc((size_t)W * H * 3 * sizeof(float));
    for (size_t i = 0; i < (size_t)W * H * 3; i++) px[i] = 1.0f;
    int col = 0;
    const float *panel_src[4];
    int np = 0;
    if (gt) panel_src[np++] = gt;
    panel_src[np++] = rgb;
    for (int p = 0; p < np; p++, col++)
        for (int y = 0; y < h; y++)
            memcpy(px + ((size_t)y * W + col * (w + gap)) * 3, panel_src[p] + (size_t)y * w * 3, (size_t)w * 3 * sizeof(float));
    if (gt) { /* |error| heat map, mean over channels, scaled so 0.25 is the top of the map */
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++) {
                size_t i = ((size_t)y * w + x) * 3;
                float e = (fabsf(gt[i] - rgb[i]) + fabsf(gt[i + 1] - rgb[i + 1]) + fabsf(gt[i + 2] - rgb[i + 2])) / 3.0f;
                colormap_turbo(e * 4.0f, px + ((size_t)y * W + col * (w + gap) + x) * 3);
            }
        col++;
    }
    for (int y = 0; y < depth_h; y++)
        memcpy(px + ((size_t)y * W + col * (w + gap)) * 3, depth_rgb + (size_t)y * w * 3, (size_t)w * 3 * sizeof(float));
    int rc = img_write_png(path, W, H, 3, px);
    free(px);
    return rc;
}

// ----------------------------------------------------------------------------
// camera paths

// ----------------------------------------------------------------------------
// camera paths

static double d3dot(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void d3norm(double *a) {
    double n = sqrt(d3dot(a, a));
    if (n > 0) { a[0] /= n; a[1] /= n; a[2] /= n; }
}
static void d3cross(const double *a, const double *b, double *o) {
    double r[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(o, r, sizeof r);
}

/* out: s's settings (world, conventions, NDC) with n cameras, each a copy of ref without
 * pixels, split test, named path_NNNN.png. */
static void path_alloc(const Scene *s, const Camera *ref, int n, Scene *out) {
    *out = *s;
    out->cams = cn_calloc((size_t)n, sizeof(Camera));
    out->ncam = n;
    out->nmissing = n;
    memset(out->count, 0, sizeof out->count);
    out->count[SPLIT_TEST] = n;
    for (int i = 0; i < n; i++) {
        Camera *cm = &out->cams[i];
        *cm = *ref;
        cm->rgb = cm->alpha = cm->depth = NULL;
        cm->no_image = 1;
        cm->split = SPLIT_TEST;
        cm->frame = i;
        cm->file[0] = 0;
        snprintf(cm->name, sizeof cm->name, "path_%04d.png", i);
    }
}

/* Camera c at the run's-world pose M (3x4 row-major, OpenGL axes); c2w_orig is the
 * dataset-world pose: the per-axis normalisation undone. */
static void path_pose(const Scene *s, Camera *c, const double *M) {
    for (int i = 0; i < 12; i++) c->c2w[i] = (float)M[i];
    memset(c->c2w_orig, 0, sizeof c->c2w_orig);
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) c->c2w_orig[4 * r + k] = c->c2w[4 * r + k] / s->norm_scale[r];
        c->c2w_orig[4 * r + 3] = (c->c2w[4 * r + 3] - s->norm_offset[r]) / s->norm_scale[r];
    }
    c->c2w_orig[15] = 1;
}

/* The pose at pos looking at target with world up `up` (OpenGL: x right, y up, -z forward). */
static void look_at(const double *pos, const double *target, const double *up, double *M) {
    double f[3] = {target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]}, x[3], y[3];
    d3norm(f);
    d3cross(f, up, x);
    if (d3dot(x, x) < 1e-12) { /* looking along up: any right */
        double alt[3] = {up[1], up[2], up[0]};
        d3cross(f, alt, x);
    }
    d3norm(x);
    d3cross(x, f, y);
    for (int r = 0; r < 3; r++) {
        M[4 * r] = x[r];
        M[4 * r + 1] = y[r];
        M[4 * r + 2] = -f[r];
        M[4 * r + 3] = pos[r];
    }
}

/* Per-camera bounds of a path (a COLMAP run's per-camera bounds become the box's). */
static void path_bounds(Scene *out) {
    int b = out->bounds;
    if (b == SCENE_BOUNDS_CAMERA) out->bounds = SCENE_BOUNDS_BOX;
    scene_camera_bounds(out);
    out->bounds = b;
}

/* Blender, KLEVR: a circle at the mean camera height and radius around the box centre,
 * world up +z (spiral: rising from half to 1.5 times the mean height). */
static void path_box_orbit(const Scene *s, int spiral, Scene *out) {
    float ctr[3], rad = 0, hz = 0;
    int n = out->ncam;
    for (int k = 0; k < 3; k++) ctr[k] = 0.5f * (s->box_min[k] + s->box_max[k]);
    for (int i = 0; i < s->ncam; i++) {
        const float *M = s->cams[i].c2w;
        float dx = M[3] - ctr[0], dy = M[7] - ctr[1], dz = M[11] - ctr[2];
        rad += sqrtf(dx * dx + dy * dy);
        hz += dz;
    }
    rad /= (float)s->ncam;
    hz /= (float)s->ncam;
    for (int i = 0; i < n; i++) {
        float th = 2.0f * (float)M_PI * (float)i / (float)n;
        float z = spiral ? hz * (0.5f + (float)i / (float)(n > 1 ? n - 1 : 1)) : hz;
        double pos[3] = {ctr[0] + rad * cosf(th), ctr[1] + rad * sinf(th), ctr[2] + z};
        double tgt[3] = {ctr[0], ctr[1], ctr[2]}, up[3] = {0, 0, 1}, M[12];
        look_at(pos, tgt, up, M);
        path_pose(s, &out->cams[i], M);
    }
}

/* numpy.percentile(v, q) (linear) of v[0..n), sorting v. */
static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}
static double percentile(double *v, int n, double q) {
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    double pos = q / 100.0 * (n - 1);
    int lo = (int)floor(pos), hi = lo + 1 < n ? lo + 1 : lo;
    return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

/* nerf-pytorch's viewmatrix(z, up, pos): [normalize(up x z'), z' x x, z' = normalize(z), pos]. */
static void viewmatrix(const double *z, const double *up, const double *pos, double *M) {
    double v2[3] = {z[0], z[1], z[2]}, v0[3], v1[3];
    d3norm(v2);
    d3cross(up, v2, v0);
    d3norm(v0);
    d3cross(v2, v0, v1);
    d3norm(v1);
    for (int r = 0; r < 3; r++) {
        M[4 * r] = v0[r];
        M[4 * r + 1] = v1[r];
        M[4 * r + 2] = v2[r];
        M[4 * r + 3] = pos[r];
    }
}

/* LLFF: nerf-pytorch load_llff_data's render_poses (spherify off): c2w = poses_avg of
 * every camera, up = normalize(sum of y axes), close_depth = 0.9 min(bds) (the scene's
 * near), inf_depth = 5 max(bds) (5 x far), focal = 1 / (0.25 / close + 0.75 / inf),
 * rads = the 90th percentile of |t| per axis, then render_path_spiral with zrate 0.5
 * and N_rots 2 over n frames. In the loader's world (recentred, bd_factor-scaled). */
static void path_llff_spiral(const Scene *s, Scene *out) {
    int nc = s->ncam, n = out->ncam;
    double ctr[3] = {0, 0, 0}, zs[3] = {0, 0, 0}, ys[3] = {0, 0, 0}, A[12], rads[3];
    double *t = cn_malloc(sizeof(double) * (size_t)nc);
    for (int i = 0; i < nc; i++) {
        const double *P = s->cams[i].c2w_orig;
        for (int r = 0; r < 3; r++) {
            ctr[r] += P[4 * r + 3] / nc;
            zs[r] += P[4 * r + 2];
            ys[r] += P[4 * r + 1];
        }
    }
    viewmatrix(zs, ys, ctr, A);
    double up[3] = {ys[0], ys[1], ys[2]};
    d3norm(up);
    for (int k = 0; k < 3; k++) {
        for (int i = 0; i < nc; i++) t[i] = fabs(s->cams[i].c2w_orig[4 * k + 3]);
        rads[k] = percentile(t, nc, 90);
    }
    free(t);
    double close = s->near, inf = 5.0 * s->far, dt = 0.75, focal = 1.0 / ((1.0 - dt) / close + dt / inf);
    const double zrate = 0.5, rots = 2;
    for (int i = 0; i < n; i++) {
        double th = 2.0 * M_PI * rots * i / n; /* np.linspace(0, 2 pi rots, N + 1)[:-1] */
        double v[4] = {cos(th) * rads[0], -sin(th) * rads[1], -sin(th * zrate) * rads[2], 1}, c[3], f[3], z[3], M[12];
        double fv[4] = {0, 0, -focal, 1};
        for (int r = 0; r < 3; r++) {
            c[r] = f[r] = 0;
            for (int k = 0; k < 4; k++) {
                c[r] += A[4 * r + k] * v[k];
                f[r] += A[4 * r + k] * fv[k];
            }
            z[r] = c[r] - f[r];
        }
        viewmatrix(z, up, c, M);
        /* the dataset world of an LLFF scene is the loader's: c2w = c2w_orig (norm 1, 0) */
        double W[12];
        for (int r = 0; r < 3; r++)
            for (int k = 0; k < 4; k++) W[4 * r + k] = s->norm_scale[r] * M[4 * r + k] + (k == 3 ? s->norm_offset[r] : 0);
        path_pose(s, &out->cams[i], W);
    }
}

/* Solves the k x k system A x = b in place (partial pivoting); 0 when singular. */
static int solve(double *A, double *b, int k) {
    for (int c = 0; c < k; c++) {
        int p = c;
        for (int r = c + 1; r < k; r++)
            if (fabs(A[r * k + c]) > fabs(A[p * k + c])) p = r;
        if (fabs(A[p * k + c]) < 1e-12) return 0;
        for (int j = 0; j < k; j++) { double tmp = A[c * k + j]; A[c * k + j] = A[p * k + j]; A[p * k + j] = tmp; }
        double tb = b[c]; b[c] = b[p]; b[p] = tb;
        for (int r = 0; r < k; r++) {
            if (r == c) continue;
            double f = A[r * k + c] / A[c * k + c];
            for (int j = c; j < k; j++) A[r * k + j] -= f * A[c * k + j];
            b[r] -= f * b[c];
        }
    }
    for (int c = 0; c < k; c++) b[c] /= A[c * k + c];
    return 1;
}

/* Fourier terms 1, cos a, sin a, cos 2a, sin 2a (the first m of them). */
static void fourier(double a, int m, double *f) {
    double all[5] = {1, cos(a), sin(a), cos(2 * a), sin(2 * a)};
    memcpy(f, all, sizeof(double) * (size_t)m);
}

void render_path_orbit_frame(const Scene *s, PathOrbit *po) {
    int nc = s->ncam;
    memset(po, 0, sizeof *po);
    /* the mean camera up */
    for (int i = 0; i < nc; i++)
        for (int r = 0; r < 3; r++) po->up[r] += s->cams[i].c2w[4 * r + 1];
    d3norm(po->up);
    /* the centre of attention: the point nearest every optical axis (least squares) */
    double A[9] = {0}, b[3] = {0}, mean[3] = {0};
    for (int i = 0; i < nc; i++) {
        const float *M = s->cams[i].c2w;
        double d[3] = {-M[2], -M[6], -M[10]}, o[3] = {M[3], M[7], M[11]};
        d3norm(d);
        for (int r = 0; r < 3; r++) {
            mean[r] += o[r] / nc;
            for (int k = 0; k < 3; k++) {
                double p = (r == k) - d[r] * d[k];
                A[3 * r + k] += p;
                b[r] += p * o[k];
            }
        }
    }
    double spread = 0;
    for (int i = 0; i < nc; i++) {
        const float *M = s->cams[i].c2w;
        double dx = M[3] - mean[0], dy = M[7] - mean[1], dz = M[11] - mean[2];
        spread += sqrt(dx * dx + dy * dy + dz * dz) / nc;
    }
    double A0[9];
    memcpy(A0, A, sizeof A0);
    int ok = solve(A0, b, 3);
    double cd[3] = {b[0] - mean[0], b[1] - mean[1], b[2] - mean[2]};
    if (!ok || !(sqrt(d3dot(cd, cd)) < 10 * spread + 1e-9)) /* parallel axes: the box centre */
        for (int k = 0; k < 3; k++) b[k] = 0.5 * (s->box_min[k] + s->box_max[k]);
    memcpy(po->centre, b, sizeof po->centre);
    /* the plane perpendicular to up: angle 0 at the first camera */
    const float *M0 = s->cams[0].c2w;
    double rel0[3] = {M0[3] - b[0], M0[7] - b[1], M0[11] - b[2]};
    double h0 = d3dot(rel0, po->up);
    for (int k = 0; k < 3; k++) po->e1[k] = rel0[k] - h0 * po->up[k];
    if (d3dot(po->e1, po->e1) < 1e-12) { double alt[3] = {po->up[1], po->up[2], po->up[0]}; d3cross(po->up, alt, po->e1); }
    d3norm(po->e1);
    d3cross(po->up, po->e1, po->e2);
    /* radius and height as smooth functions of the angle: Fourier series (order 2 with
     * 12 or more cameras, 1 with 6 or more, else constant) fitted by ridge least squares */
    int m = nc >= 12 ? 5 : nc >= 6 ? 3 : 1;
    double N[25] = {0}, br[5] = {0}, bh[5] = {0}, f[5];
    for (int i = 0; i < nc; i++) {
        const float *M = s->cams[i].c2w;
        double rel[3] = {M[3] - b[0], M[7] - b[1], M[11] - b[2]};
        double h = d3dot(rel, po->up), x = d3dot(rel, po->e1), y = d3dot(rel, po->e2);
        double a = atan2(y, x), rho = sqrt(x * x + y * y);
        fourier(a, m, f);
        for (int r = 0; r < m; r++) {
            br[r] += f[r] * rho;
            bh[r] += f[r] * h;
            for (int k = 0; k < m; k++) N[r * m + k] += f[r] * f[k];
        }
    }
    for (int r = 1; r < m; r++) N[r * m + r] += 0.05 * nc; /* ridge: gaps in the angles stay smooth */
    double N2[25];
    memcpy(N2, N, sizeof N2);
    if (!solve(N, br, m) || !solve(N2, bh, m)) { m = 1; br[0] = 1; bh[0] = 0; }
    po->nterms = m;
    memcpy(po->rho, br, sizeof po->rho);
    memcpy(po->height, bh, sizeof po->height);
    double mr = 0;
    for (int i = 0; i < nc; i++) {
        const float *M = s->cams[i].c2w;
        double rel[3] = {M[3] - b[0], M[7] - b[1], M[11] - b[2]}, h = d3dot(rel, po->up);
        for (int k = 0; k < 3; k++) rel[k] -= h * po->up[k];
        mr += sqrt(d3dot(rel, rel)) / nc;
    }
    po->min_rho = 0.25 * mr;
}

/* 360 captures (transforms.json, COLMAP): an orbit around the centre of attention in the
 * plane perpendicular to the mean camera up, its radius and height following the
 * cameras' (render_path_orbit_frame), looking at the centre. */
static void path_capture_orbit(const Scene *s, Scene *out) {
    PathOrbit po;
    render_path_orbit_frame(s, &po);
    for (int i = 0; i < out->ncam; i++) {
        double a = 2.0 * M_PI * i / out->ncam, f[5], rho = 0, h = 0, pos[3], M[12];
        fourier(a, po.nterms, f);
        for (int k = 0; k < po.nterms; k++) { rho += po.rho[k] * f[k]; h += po.height[k] * f[k]; }
        if (rho < po.min_rho) rho = po.min_rho;
        for (int r = 0; r < 3; r++) pos[r] = po.centre[r] + rho * (cos(a) * po.e1[r] + sin(a) * po.e2[r]) + h * po.up[r];
        look_at(pos, po.centre, po.up, M);
        path_pose(s, &out->cams[i], M);
    }
}

int render_path_scene(const Scene *s, const char *kind, int n, Scene *out) {
    int spiral = !strcmp(kind, "spiral");
    memset(out, 0, sizeof *out);
    if (!spiral && strcmp(kind, "orbit")) return cn_err(CN_EINPUT, "--path: unknown path '%s' (use orbit or spiral)", kind);
    if (n < 1) return cn_err(CN_EINPUT, "--frames: needs at least 1 frame, got %d", n);
    if (s->ncam < 1) return cn_err(CN_EINPUT, "%s: no cameras to place a path around", s->dir);
    const Camera *ref = &s->cams[0];
    for (int i = 0; i < s->ncam; i++) {
        if (s->cams[i].split == SPLIT_TEST) { ref = &s->cams[i]; break; }
    }
    path_alloc(s, ref, n, out);
    for (int i = 0; i < n; i++) { /* paths are pinhole views */
        out->cams[i].dist_model = CAM_DIST_NONE;
        memset(out->cams[i].dist, 0, sizeof out->cams[i].dist);
    }
    int box = !strcmp(s->format, "blender") || !strcmp(s->format, "klevr");
    if (spiral && !strcmp(s->format, "llff")) path_llff_spiral(s, out);
    else if (box || spiral) path_box_orbit(s, spiral, out);
    else path_capture_orbit(s, out);
    path_bounds(out);
    return 0;
}

// ----------------------------------------------------------------------------
// camera path files ({"format": "clnerf-camera-path", "version": 1, ...})

typedef struct {
    double c2w[16];
    double fx, fy, cx, cy;
    int w, h;
} PathKey;

static int key_read(const json_t *f, int i, const char *file, PathKey *k) {
    char ctx[48], field[64];
    snprintf(ctx, sizeof ctx, "frames[%d]", i);
    if (!json_is_object(f)) return cn_err(CN_EINPUT, "%s: %s: expected an object", file, ctx);
    snprintf(field, sizeof field, "%s.c2w", ctx);
    int rc = sj_mat4(json_object_get(f, "c2w"), k->c2w, file, field);
    if (!rc) rc = scene_check_pose(k->c2w, file, field);
    if (rc) return rc;
    static const char *const keys[6] = {"w", "h", "fl_x", "fl_y", "cx", "cy"};
    double v[6];
    for (int q = 0; q < 6; q++)
        if ((rc = sj_num(f, keys[q], &v[q], 1, file, ctx)) != 0) return rc;
    for (int q = 0; q < 2; q++)
        if (v[q] != floor(v[q]) || v[q] < 1 || v[q] > 16384)
            return cn_err(CN_EINPUT, "%s: %s.%s: %g is not an image size in 1..16384", file, ctx, keys[q], v[q]);
    for (int q = 2; q < 4; q++)
        if (!(v[q] > 0) || v[q] > 1e7) return cn_err(CN_EINPUT, "%s: %s.%s: %g is not a focal length in pixels", file, ctx, keys[q], v[q]);
    for (int q = 4; q < 6; q++)
        if (fabs(v[q]) > 1e7) return cn_err(CN_EINPUT, "%s: %s.%s: %g is not a principal point in pixels", file, ctx, keys[q], v[q]);
    k->w = (int)v[0];
    k->h = (int)v[1];
    k->fx = v[2];
    k->fy = v[3];
    k->cx = v[4];
    k->cy = v[5];
    return 0;
}

/* Unit quaternion (w, x, y, z) of the rotation part of a row-major 4x4. */
static void mat_to_quat(const double *M, double *q) {
    double R[9] = {M[0], M[1], M[2], M[4], M[5], M[6], M[8], M[9], M[10]}, tr = R[0] + R[4] + R[8];
    if (tr > 0) {
        double s = 2 * sqrt(tr + 1);
        q[0] = 0.25 * s; q[1] = (R[7] - R[5]) / s; q[2] = (R[2] - R[6]) / s; q[3] = (R[3] - R[1]) / s;
    } else if (R[0] > R[4] && R[0] > R[8]) {
        double s = 2 * sqrt(1 + R[0] - R[4] - R[8]);
        q[0] = (R[7] - R[5]) / s; q[1] = 0.25 * s; q[2] = (R[1] + R[3]) / s; q[3] = (R[2] + R[6]) / s;
    } else if (R[4] > R[8]) {
        double s = 2 * sqrt(1 + R[4] - R[0] - R[8]);
        q[0] = (R[2] - R[6]) / s; q[1] = (R[1] + R[3]) / s; q[2] = 0.25 * s; q[3] = (R[5] + R[7]) / s;
    } else {
        double s = 2 * sqrt(1 + R[8] - R[0] - R[4]);
        q[0] = (R[3] - R[1]) / s; q[1] = (R[2] + R[6]) / s; q[2] = (R[5] + R[7]) / s; q[3] = 0.25 * s;
    }
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int k = 0; k < 4; k++) q[k] /= n;
}

static void quat_to_mat(const double *q, double *M) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                   2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                   2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) M[4 * r + k] = R[3 * r + k];
}

void render_slerp(const double *a, const double *b0, double u, double *out) {
    double b[4] = {b0[0], b0[1], b0[2], b0[3]}, d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    if (d < 0) { /* the short way round */
        d = -d;
        for (int k = 0; k < 4; k++) b[k] = -b[k];
    }
    double wa, wb;
    if (d > 0.9995) { wa = 1 - u; wb = u; }
    else {
        double th = acos(d), st = sin(th);
        wa = sin((1 - u) * th) / st;
        wb = sin(u * th) / st;
    }
    double n = 0;
    for (int k = 0; k < 4; k++) { out[k] = wa * a[k] + wb * b[k]; n += out[k] * out[k]; }
    n = sqrt(n);
    for (int k = 0; k < 4; k++) out[k] /= n;
}

void render_catmull_rom(const double *p0, const double *p1, const double *p2, const double *p3, double u, double *out) {
    double u2 = u * u, u3 = u2 * u;
    for (int k = 0; k < 3; k++)
        out[k] = 0.5 * (2 * p1[k] + (-p0[k] + p2[k]) * u + (2 * p0[k] - 5 * p1[k] + 4 * p2[k] - p3[k]) * u2 +
                        (-p0[k] + 3 * p1[k] - 3 * p2[k] + p3[k]) * u3);
}

/* Keyframe j's position, the ends reflected (P[-1] = 2 P[0] - P[1]). */
static void key_pos(const PathKey *k, int nk, int j, double *p) {
    if (j < 0 || j >= nk) {
        int e = j < 0 ? 0 : nk - 1, in = j < 0 ? 1 : nk - 2;
        if (in < 0 || in >= nk) in = e;
        for (int r = 0; r < 3; r++) p[r] = 2 * k[e].c2w[4 * r + 3] - k[in].c2w[4 * r + 3];
        return;
    }
    for (int r = 0; r < 3; r++) p[r] = k[j].c2w[4 * r + 3];
}

int render_path_file(const Scene *s, const char *file, int n, Scene *out) {
    memset(out, 0, sizeof *out);
    if (s->ncam < 1) return cn_err(CN_EINPUT, "%s: the run's scene has no cameras", s->dir);
    if (cn_is_dir(file)) return cn_err(CN_EINPUT, "--path: %s is a directory, not a camera path file", file);
    json_t *j = sj_load(file);
    if (!j) return CN_EINPUT;
    int rc = 0, nk = 0;
    PathKey *keys = NULL;
    json_t *fmt = json_object_get(j, "format"), *ver = json_object_get(j, "version"), *kf = json_object_get(j, "keyframes");
    json_t *frames = json_object_get(j, "frames");
    if (!json_is_object(j)) rc = cn_err(CN_EINPUT, "%s: expected a JSON object (a clnerf-camera-path file)", file);
    else if (!json_is_string(fmt) || strcmp(json_string_value(fmt), "clnerf-camera-path"))
        rc = cn_err(CN_EINPUT, "%s: format: expected \"clnerf-camera-path\"", file);
    else if (!json_is_integer(ver) || json_integer_value(ver) != 1)
        rc = cn_err(CN_EINPUT, "%s: version: expected 1 (the version this clnerf reads)", file);
    else if (!json_is_boolean(kf)) rc = cn_err(CN_EINPUT, "%s: keyframes: expected true or false", file);
    else if (!json_is_array(frames) || json_array_size(frames) == 0)
        rc = cn_err(CN_EINPUT, "%s: frames: missing, empty or not an array", file);
    else if (json_array_size(frames) > 100000) rc = cn_err(CN_EINPUT, "%s: frames: more than 100000", file);
    if (!rc) {
        nk = (int)json_array_size(frames);
        keys = cn_calloc((size_t)nk, sizeof *keys);
        for (int i = 0; i < nk && !rc; i++) {
            rc = key_read(json_array_get(frames, (size_t)i), i, file, &keys[i]);
        }
        /* one size for the whole path (a video): frames of another size (a browser window
         * resized between keyframes) are scaled to frames[0]'s, intrinsics per axis */
        int resized = 0;
        for (int i = 1; i < nk && !rc; i++) {
            PathKey *k = &keys[i];
            if (k->w == keys[0].w && k->h == keys[0].h) continue;
            double sx = (double)keys[0].w / k->w, sy = (double)keys[0].h / k->h;
            k->fx *= sx; k->cx *= sx; k->fy *= sy; k->cy *= sy;
            k->w = keys[0].w;
            k->h = keys[0].h;
            resized++;
        }
        if (resized)
            fprintf(stderr, "clnerf: note: %s: %d frames are not frames[0]'s size %dx%d: rendered at that size (intrinsics scaled)\n",
                    file, resized, keys[0].w, keys[0].h);
    }
    int interp = !rc && json_is_true(kf);
    json_decref(j);
    if (rc) { free(keys); return rc; }
    if (interp && n < 1) { free(keys); return cn_err(CN_EINPUT, "--frames: needs at least 1 frame, got %d", n); }
    int nf = interp ? n : nk;
    path_alloc(s, &s->cams[0], nf, out);
    for (int i = 0; i < nf; i++) {
        PathKey k;
        if (!interp) {
            k = keys[i];
        } else {
            /* frame i at keyframe parameter i (nk - 1) / (nf - 1): positions Catmull-Rom,
             * rotations slerp, intrinsics linear */
            double t = nf > 1 ? (double)i * (nk - 1) / (nf - 1) : 0;
            int a = nk > 1 ? (int)floor(t) : 0;
            if (a > nk - 2) a = nk > 1 ? nk - 2 : 0;
            double u = nk > 1 ? t - a : 0;
            int b = nk > 1 ? a + 1 : 0;
            k = keys[a];
            double p0[3], p1[3], p2[3], p3[3], p[3], qa[4], qb[4], q[4];
            key_pos(keys, nk, a - 1, p0);
            key_pos(keys, nk, a, p1);
            key_pos(keys, nk, b, p2);
            key_pos(keys, nk, b + 1, p3);
            if (nk > 1) render_catmull_rom(p0, p1, p2, p3, u, p);
            else memcpy(p, p1, sizeof p);
            mat_to_quat(keys[a].c2w, qa);
            mat_to_quat(keys[b].c2w, qb);
            render_slerp(qa, qb, u, q);
            quat_to_mat(q, k.c2w);
            for (int r = 0; r < 3; r++) k.c2w[4 * r + 3] = p[r];
            k.fx = (1 - u) * keys[a].fx + u * keys[b].fx;
            k.fy = (1 - u) * keys[a].fy + u * keys[b].fy;
            k.cx = (1 - u) * keys[a].cx + u * keys[b].cx;
            k.cy = (1 - u) * keys[a].cy + u * keys[b].cy;
        }
        Camera *c = &out->cams[i];
        c->w = k.w;
        c->h = k.h;
        c->fx = (float)k.fx;
        c->fy = (float)k.fy;
        c->cx = (float)k.cx;
        c->cy = (float)k.cy;
        c->dist_model = CAM_DIST_NONE;
        memset(c->dist, 0, sizeof c->dist);
        /* the dataset's world into the run's, as scene_finish normalises a pose */
        memcpy(c->c2w_orig, k.c2w, sizeof c->c2w_orig);
        for (int r = 0; r < 3; r++) {
            for (int q = 0; q < 3; q++) c->c2w[4 * r + q] = (float)(s->norm_scale[r] * k.c2w[4 * r + q]);
            c->c2w[4 * r + 3] = (float)(s->norm_scale[r] * k.c2w[4 * r + 3] + s->norm_offset[r]);
        }
        for (int q = 0; q < 12; q++)
            if (!isfinite(c->c2w[q])) {
                free(keys);
                scene_free(out);
                return cn_err(CN_EINPUT, "%s: frames[%d].c2w: not finite in the run's world", file, interp ? 0 : i);
            }
    }
    free(keys);
    path_bounds(out);
    return 0;
}

static int dump_path(FILE *f, void *arg) {
    if (json_dumpf((json_t *)arg, f, JSON_INDENT(1) | JSON_REAL_PRECISION(17))) return CN_ERUNTIME;
    return fputc('\n', f) == EOF ? CN_ERUNTIME : 0;
}

int render_path_write(const Scene *ps, const char *path) {
    json_t *root = json_object(), *frames = json_array();
    json_object_set_new(root, "format", json_string("clnerf-camera-path"));
    json_object_set_new(root, "version", json_integer(1));
    json_object_set_new(root, "keyframes", json_false());
    for (int i = 0; i < ps->ncam; i++) {
        const Camera *c = &ps->cams[i];
        json_t *f = json_object(), *m = json_array();
        for (int r = 0; r < 4; r++) {
            json_t *row = json_array();
            for (int k = 0; k < 4; k++) json_array_append_new(row, json_real(c->c2w_orig[4 * r + k]));
            json_array_append_new(m, row);
        }
        json_object_set_new(f, "c2w", m);
        json_object_set_new(f, "w", json_integer(c->w));
        json_object_set_new(f, "h", json_integer(c->h));
        json_object_set_new(f, "fl_x", json_real(c->fx));
        json_object_set_new(f, "fl_y", json_real(c->fy));
        json_object_set_new(f, "cx", json_real(c->cx));
        json_object_set_new(f, "cy", json_real(c->cy));
        json_array_append_new(frames, f);
    }
    json_object_set_new(root, "frames", frames);
    int rc = cn_write_atomic_fn(path, dump_path, root);
    json_decref(root);
    return rc;
}

// ----------------------------------------------------------------------------
// a split or a path of a run, to files
//
// The views are rendered on this thread and written on another: a view's five files
// (PNG, EXR, the depth picture, opacity, the sheet; each encoded, fsync'ed and renamed)
// are made while the device renders the next view. Writing took 20-30 ms of CPU a
// 256x256 view but 100-170 ms of wall at load 7-13 (the fsyncs), all of it added to the
// render's wall before; now it is hidden behind the next view's rendering. At most
// WRITE_QUEUE views wait for the writer (their host buffers only), and the files of
// every view are the same bytes as when written in turn.

static pthread_mutex_t g_print_mu = PTHREAD_MUTEX_INITIALIZER; /* the progress bar and the writer's lines */

static void bar(double f, void *arg) {
    const char *label = arg;
    if (!isatty(1)) return;
    int n = (int)(f * 30);
    pthread_mutex_lock(&g_print_mu);
    printf("\r%s [", label);
    for (int i = 0; i < 30; i++) putchar(i < n ? '#' : '.');
    printf("] %3.0f%%", f * 100);
    fflush(stdout);
    pthread_mutex_unlock(&g_print_mu);
}

static void stem_of(const char *name, char *stem, size_t n) {
    snprintf(stem, n, "%s", name);
    char *dot = strrchr(stem, '.');
    if (dot) *dot = 0;
}

/* $CLNERF_PROFILE=1 or $CLNERF_RENDER_TIMES=1 (which leaves the kernels unserialised):
 * the phases of render_views at the end, wall and CPU seconds. The model's CPU is the
 * process's (the device's threads) less the writer's own; the writer's phases are its
 * thread's CPU. */
enum { HP_MODEL, HP_RGB, HP_EXR, HP_ACC, HP_CMAP, HP_DPNG, HP_SHEET, HP_WAIT, HP_N };
typedef struct HostPhases { double wall[HP_N], cpu[HP_N], w0, c0; } HostPhases;

static double cpu_clock(clockid_t id) {
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void hp_mark(HostPhases *hp, int p, clockid_t id) {
    double w = cn_now(), c = cpu_clock(id);
    if (p >= 0) { hp->wall[p] += w - hp->w0; hp->cpu[p] += c - hp->c0; }
    hp->w0 = w;
    hp->c0 = c;
}

static int hp_wanted(void) {
    const char *a = getenv("CLNERF_PROFILE"), *b = getenv("CLNERF_RENDER_TIMES");
    return (a && a[0] == '1') || (b && b[0] == '1');
}

#define WRITE_QUEUE 2

typedef struct ViewJob {
    View v;
    int cam;     /* camera of s */
    double took; /* its render's seconds */
} ViewJob;

typedef struct Writer {
    const Scene *s;
    const char *outdir;
    int with_gt, zk, viridis, want;
    double t0;
    pthread_t th;
    int threaded;
    pthread_mutex_t mu;
    pthread_cond_t cv; /* a job queued or taken, the end asked for */
    ViewJob q[WRITE_QUEUE];
    int head, n, stop;
    int rc, done;      /* the first failure (its message in msg); views written */
    char msg[2048];
    HostPhases hp;     /* the writer's phases (thread CPU) */
} Writer;

/* Writes view job j's files (see `clnerf render --help`); 0 or an error code with a
 * recorded message (this thread's). */
static int write_view(Writer *wr, const ViewJob *j) {
    const Camera *cm = &wr->s->cams[j->cam];
    const View *v = &j->v;
    HostPhases *hp = &wr->hp;
    clockid_t ck = wr->threaded ? CLOCK_THREAD_CPUTIME_ID : CLOCK_PROCESS_CPUTIME_ID;
    char stem[128], fname[200], path[2 * OPT_STRLEN + 200];
    stem_of(cm->name, stem, sizeof stem);
    int w = v->w, h = v->h, rc;
    const float *dk = wr->zk ? v->zdepth : v->depth;
    hp_mark(hp, -1, ck);
    rc = img_write_png(cn_path_join(path, sizeof path, wr->outdir, cm->name), w, h, 3, v->rgb);
    hp_mark(hp, HP_RGB, ck);
    snprintf(fname, sizeof fname, "%s_depth.exr", stem);
    if (!rc) rc = img_write_float(cn_path_join(path, sizeof path, wr->outdir, fname), w, h, 1, dk);
    hp_mark(hp, HP_EXR, ck);
    snprintf(fname, sizeof fname, "%s_opacity.png", stem);
    if (!rc) rc = img_write_png(cn_path_join(path, sizeof path, wr->outdir, fname), w, h, 1, v->acc);
    hp_mark(hp, HP_ACC, ck);
    if (rc) return rc;
    /* colour-map range: the 2nd..98th percentile of the opaque pixels' depth
     * (the camera's near/far when too few pixels are opaque) */
    float nearv = cm->near, farv = cm->far;
    depth_range(dk, v->acc, w * h, &nearv, &farv);
    int dh = 0;
    float *dpic = depth_picture(dk, v->acc, w, h, nearv, farv, wr->viridis, &dh);
    hp_mark(hp, HP_CMAP, ck);
    snprintf(fname, sizeof fname, "%s_depth.png", stem);
    rc = img_write_png(cn_path_join(path, sizeof path, wr->outdir, fname), w, dh, 3, dpic);
    hp_mark(hp, HP_DPNG, ck);
    snprintf(fname, sizeof fname, "%s_sheet.png", stem);
    /* no ground-truth panel for a view rendered from its pose alone */
    if (!rc)
        rc = write_sheet(cn_path_join(path, sizeof path, wr->outdir, fname), wr->with_gt ? cm->rgb : NULL, v->rgb, dpic,
                         w, h, dh);
    hp_mark(hp, HP_SHEET, ck);
    free(dpic);
    return rc;
}

/* Job j written (or skipped after a failure), its line printed, its buffers freed. */
static void finish_job(Writer *wr, ViewJob *j) {
    int rc = wr->rc ? wr->rc : write_view(wr, j);
    if (rc && !wr->rc) {
        snprintf(wr->msg, sizeof wr->msg, "%s", cn_errmsg());
        wr->rc = rc;
    }
    if (!rc) {
        const Camera *cm = &wr->s->cams[j->cam];
        int done = ++wr->done;
        char eta[32];
        double el = cn_now() - wr->t0;
        pthread_mutex_lock(&g_print_mu);
        if (isatty(1)) printf("\r");
        printf("rendered %d/%d %s (%dx%d) in %.2f s, ETA %s -> %s\n", done, wr->want, cm->name, j->v.w, j->v.h, j->took,
               progress_hms(el / done * (wr->want - done), eta, sizeof eta), wr->outdir);
        fflush(stdout); /* the line now, also into a pipe or a log file */
        pthread_mutex_unlock(&g_print_mu);
    }
    view_free(&j->v);
}

static void *writer_main(void *arg) {
    Writer *wr = arg;
    pthread_mutex_lock(&wr->mu);
    for (;;) {
        while (!wr->n && !wr->stop) pthread_cond_wait(&wr->cv, &wr->mu);
        if (!wr->n) break;
        ViewJob j = wr->q[wr->head];
        pthread_mutex_unlock(&wr->mu);
        finish_job(wr, &j); /* (rc, done and hp are the writer's alone until it is joined) */
        pthread_mutex_lock(&wr->mu);
        wr->head = (wr->head + 1) % WRITE_QUEUE;
        wr->n--;
        pthread_cond_broadcast(&wr->cv);
    }
    pthread_mutex_unlock(&wr->mu);
    return NULL;
}

/* Hands job j to the writer (waits while the queue is full); without a thread, writes
 * it here. Nonzero once a write has failed (j is then freed, not written). */
static int writer_push(Writer *wr, ViewJob *j) {
    if (!wr->threaded) {
        finish_job(wr, j);
        return wr->rc;
    }
    pthread_mutex_lock(&wr->mu);
    while (wr->n == WRITE_QUEUE) pthread_cond_wait(&wr->cv, &wr->mu);
    wr->q[(wr->head + wr->n) % WRITE_QUEUE] = *j;
    wr->n++;
    pthread_cond_broadcast(&wr->cv);
    pthread_mutex_unlock(&wr->mu);
    return 0;
}

/* Whether a write has failed so far (the writer's rc, read under its lock). */
static int writer_failed(Writer *wr) {
    if (!wr->threaded) return wr->rc;
    pthread_mutex_lock(&wr->mu);
    int rc = wr->rc;
    pthread_mutex_unlock(&wr->mu);
    return rc;
}

/* Waits for the queued views' files; the writer's failure (its message in wr->msg) or 0. */
static int writer_end(Writer *wr) {
    if (wr->threaded) {
        pthread_mutex_lock(&wr->mu);
        wr->stop = 1;
        pthread_cond_broadcast(&wr->cv);
        pthread_mutex_unlock(&wr->mu);
        pthread_join(wr->th, NULL);
        pthread_cond_destroy(&wr->cv);
        pthread_mutex_destroy(&wr->mu);
    }
    return wr->rc;
}

int render_views(Run *r, const Scene *s, const char *outdir, int with_gt, const RenderSettings *o) {
    int split = -1;
    if (!s->ncam) return cn_err(CN_EINPUT, "nothing to render");
    for (int k = 0; k < NSPLIT; k++) if (!strcmp(o->split, split_names[k])) split = k;
    if (with_gt && split < 0) return cn_err(CN_EINPUT, "--split: unknown split '%s' (test, val or train)", o->split);
    if (with_gt && s->count[split] == 0) return cn_err(CN_EINPUT, "%s: the scene has no %s split", s->dir, o->split);
    int rc = cn_mkdirs(outdir);
    if (rc) return rc;
    Batcher bt;
    batcher_init(&bt, &r->cl, s, o->chunk > 0 ? o->chunk : r->model->render_rays, 0, -1);
    int *sel = cn_malloc((size_t)s->ncam * sizeof *sel), done = 0;
    int want = scene_pick(s, with_gt ? split : -1, o->every, o->max_views, sel);
    int nogt = 0;
    for (int d = 0; with_gt && d < want; d++) nogt += s->cams[sel[d]].no_image;
    if (nogt)
        printf("%d of the %d %s views have no ground-truth image: rendering them from their poses alone\n", nogt, want,
               o->split);
    double t0 = cn_now(), c0 = cpu_clock(CLOCK_PROCESS_CPUTIME_ID);
    Writer wr;
    memset(&wr, 0, sizeof wr);
    wr.s = s;
    wr.outdir = outdir;
    wr.with_gt = with_gt;
    wr.zk = o->zdepth;
    wr.viridis = o->viridis;
    wr.want = want;
    wr.t0 = t0;
    if (want > 1) { /* (one view: nothing to overlap) */
        pthread_mutex_init(&wr.mu, NULL);
        pthread_cond_init(&wr.cv, NULL);
        wr.threaded = pthread_create(&wr.th, NULL, writer_main, &wr) == 0;
        if (!wr.threaded) {
            pthread_cond_destroy(&wr.cv);
            pthread_mutex_destroy(&wr.mu);
        }
    }
    HostPhases hp; /* this thread's: the model, and waits for the writer */
    memset(&hp, 0, sizeof hp);
    while (done < want && !writer_failed(&wr)) {
        int i = sel[done];
        const Camera *cm = &s->cams[i];
        if (with_gt && !cm->no_image && !cm->rgb) { /* the run was opened with other views' pixels */
            rc = cn_err(CN_ERUNTIME, "%s: the ground-truth pixels of %s are not loaded", s->dir, cm->name);
            break;
        }
        char label[200], eta[32];
        /* ETA from the mean time per view so far */
        double el = cn_now() - t0;
        progress_hms(done ? el / done * (want - done) : -1, eta, sizeof eta);
        snprintf(label, sizeof label, "view %d/%d %s (ETA %s)", done + 1, want, cm->name, eta);
        ViewJob j;
        j.cam = i;
        hp_mark(&hp, -1, CLOCK_PROCESS_CPUTIME_ID);
        double tv = hp.w0;
        render_view(r->model, &bt, s, i, &j.v, bar, label);
        hp_mark(&hp, HP_MODEL, CLOCK_PROCESS_CPUTIME_ID);
        j.took = hp.w0 - tv;
        done++;
        writer_push(&wr, &j);
        hp_mark(&hp, HP_WAIT, CLOCK_PROCESS_CPUTIME_ID);
    }
    int wrc = writer_end(&wr);
    hp_mark(&hp, HP_WAIT, CLOCK_PROCESS_CPUTIME_ID);
    if (!rc && wrc) rc = cn_err(wrc, "%s", wr.msg); /* (the writer's message, recorded on this thread) */
    batcher_free(&bt);
    free(sel);
    if (hp_wanted()) {
        static const char *names[HP_N] = {"model (render_view)", "RGB PNG", "depth EXR", "opacity PNG",
                                          "depth range + picture", "depth PNG", "sheet PNG", "waits for the writer"};
        double wcpu = 0, wwall = 0;
        for (int p = 0; p < HP_N; p++)
            if (p != HP_MODEL && p != HP_WAIT) { wcpu += wr.hp.cpu[p]; wwall += wr.hp.wall[p]; }
        if (wr.threaded) {
            hp.cpu[HP_MODEL] -= wcpu; /* (the process's CPU while the writer ran beside it) */
        } else { /* the writes were this thread's */
            hp.wall[HP_WAIT] -= wwall;
            hp.cpu[HP_WAIT] -= wcpu;
        }
        fprintf(stderr, "render phases (%s writer thread):    wall s    CPU s\n", wr.threaded ? "a" : "no");
        for (int p = 0; p < HP_N; p++) {
            const HostPhases *ph = p == HP_MODEL || p == HP_WAIT ? &hp : &wr.hp;
            fprintf(stderr, "  %-32s %8.3f %8.3f\n", names[p], ph->wall[p], ph->cpu[p]);
        }
        fprintf(stderr, "  %-32s %8.3f %8.3f\n", "all views", cn_now() - t0, cpu_clock(CLOCK_PROCESS_CPUTIME_ID) - c0);
    }
    if (!rc) printf("%d views in %.1f s written to %s\n", wr.done, cn_now() - t0, outdir);
    return rc;
}
