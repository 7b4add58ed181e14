/* synth.c - the built-in procedural scene: analytic ray tracer, cameras, and the
 * KLEVR / Blender writers (see synth.h). Host C: this is data generation. */
#define _XOPEN_SOURCE 700 /* nftw */
#include "synth.h"

#include <errno.h>
#include <stdarg.h>
#include <ftw.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "../img/image.h"
#include "../util/util.h"
#include "distort.h"
#include "scene.h"

#define PI 3.14159265358979323846

// ---------------------------------------------------------------------------
// Small vector helpers (double, 3-vectors)

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void norm3(double *a) {
    double n = sqrt(dot3(a, a));
    if (n > 0) { a[0] /= n; a[1] /= n; a[2] /= n; }
}
static void cross3(const double *a, const double *b, double *out) {
    double r[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(out, r, sizeof r);
}
static double clampd(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }
/* Uniform in [-1, 1) from the counter RNG. */
static double urand(uint32_t seed, uint32_t stream, uint32_t idx) { return 2.0 * cn_rng_uniform(seed, stream, idx) - 1.0; }

// ---------------------------------------------------------------------------
// The default scene (canonical units)

static const double canon_min[3] = {-1.5, -1.5, -0.6}, canon_max[3] = {1.5, 1.5, 0.8};

static SynthObj make_obj(const char *name, int kind, double cx, double cy, double cz, double s0, double s1,
                         double s2, double yaw, const float c0[3], const float c1[3], double f0, double f1,
                         float spec, float shin) {
    SynthObj o;
    memset(&o, 0, sizeof o);
    snprintf(o.name, sizeof o.name, "%s", name);
    o.kind = kind;
    o.c[0] = cx; o.c[1] = cy; o.c[2] = cz;
    o.size[0] = s0; o.size[1] = s1; o.size[2] = s2;
    o.yaw = yaw;
    memcpy(o.col0, c0, sizeof o.col0);
    memcpy(o.col1, c1, sizeof o.col1);
    o.f0 = f0; o.f1 = f1;
    o.spec = spec; o.shininess = shin;
    return o;
}

void synth_scene_default(SynthScene *sc, uint32_t seed) {
    memset(sc, 0, sizeof *sc);
    static const float cream[3] = {0.86f, 0.80f, 0.68f}, slate[3] = {0.22f, 0.27f, 0.36f};
    static const float red[3] = {0.85f, 0.18f, 0.12f}, yellow[3] = {0.96f, 0.82f, 0.22f};
    static const float blue[3] = {0.14f, 0.33f, 0.86f}, white[3] = {0.92f, 0.92f, 0.95f};
    static const float green[3] = {0.20f, 0.70f, 0.30f}, dkgreen[3] = {0.08f, 0.24f, 0.12f};
    static const float purple[3] = {0.58f, 0.22f, 0.75f}, pink[3] = {0.97f, 0.62f, 0.82f};
    static const float orange[3] = {0.96f, 0.55f, 0.10f}, brown[3] = {0.38f, 0.19f, 0.05f};
    /* floor: checker cells of 0.4 under stripes of period 1/6 */
    sc->obj[sc->nobj++] = make_obj("", SYN_FLOOR, 0, 0, -0.5, 1.4, 0, 0, 0, cream, slate, 2.5, 6.0, 0.08f, 8);
    /* sphere: 12 x 6 checker in longitude/latitude, fine stripes at 36 per turn */
    sc->obj[sc->nobj++] = make_obj("Sphere", SYN_SPHERE, 0.5, 0.35, -0.05, 0.45, 0, 0, 0, red, yellow, 12, 36, 0.7f, 60);
    /* cube: 3-D checker of 0.2 cells, stripes of period 1/12 */
    sc->obj[sc->nobj++] = make_obj("Cube", SYN_BOX, -0.55, 0.45, -0.2, 0.3, 0.3, 0.3, 0.5, blue, white, 5, 12, 0.3f, 20);
    /* cylinder: 16 stripes per turn, rings of period 1/6 */
    sc->obj[sc->nobj++] = make_obj("Cylinder", SYN_CYLINDER, -0.15, -0.65, -0.15, 0.28, 0.35, 0, 0, green, dkgreen, 16, 6, 0.5f, 40);
    /* small glossy sphere: 16 x 8 checker */
    sc->obj[sc->nobj++] = make_obj("SmallSphere", SYN_SPHERE, 0.75, -0.55, -0.3, 0.2, 0, 0, 0, purple, pink, 16, 48, 0.9f, 120);
    /* pillar: a tall box with rings of period 1/10 */
    sc->obj[sc->nobj++] = make_obj("Pillar", SYN_BOX, 0.05, 0.95, -0.05, 0.12, 0.12, 0.45, 0.2, orange, brown, 8, 10, 0.4f, 30);
    /* the seed: move objects in x, y and tint colours */
    for (int i = 1; i < sc->nobj; i++) {
        SynthObj *o = &sc->obj[i];
        o->c[0] += 0.06 * urand(seed, 101, (uint32_t)(2 * i));
        o->c[1] += 0.06 * urand(seed, 101, (uint32_t)(2 * i + 1));
        for (int k = 0; k < 3; k++) {
            o->col0[k] = (float)clampd(o->col0[k] + 0.05 * urand(seed, 102, (uint32_t)(6 * i + k)), 0, 1);
            o->col1[k] = (float)clampd(o->col1[k] + 0.05 * urand(seed, 102, (uint32_t)(6 * i + 3 + k)), 0, 1);
        }
    }
    sc->light[0] = 0.5; sc->light[1] = -0.4; sc->light[2] = 1.0;
    norm3(sc->light);
    sc->ambient = 0.25f;
    sc->scale = 1;
    memcpy(sc->box_min, canon_min, sizeof sc->box_min);
    memcpy(sc->box_max, canon_max, sizeof sc->box_max);
}

void synth_scene_unbounded(SynthScene *sc, uint32_t seed) {
    synth_scene_default(sc, seed);
    /* sky-blue and sand checker, 48 x 24 cells in longitude/latitude (about 2.6 units, 10
     * pixels of a 64 px view), with stripes at 144 per turn: detail the model must learn */
    static const float sky[3] = {0.35f, 0.55f, 0.85f}, sand[3] = {0.90f, 0.78f, 0.55f};
    SynthObj *o = &sc->obj[sc->nobj++];
    *o = make_obj("", SYN_BACKGROUND, 0, 0, -0.15, SYNTH_BG_RADIUS, 0, 0, 0, sky, sand, 48, 144, 0, 1);
    for (int k = 0; k < 3; k++) { /* the seed tints it as the objects */
        o->col0[k] = (float)clampd(o->col0[k] + 0.05 * urand(seed, 104, (uint32_t)k), 0, 1);
        o->col1[k] = (float)clampd(o->col1[k] + 0.05 * urand(seed, 104, (uint32_t)(3 + k)), 0, 1);
    }
}

void synth_scene_fit(SynthScene *sc, const double bmin[3], const double bmax[3]) {
    double s = INFINITY;
    for (int k = 0; k < 3; k++) s = fmin(s, (bmax[k] - bmin[k]) / (canon_max[k] - canon_min[k]));
    sc->scale = s;
    for (int k = 0; k < 2; k++) sc->offset[k] = 0.5 * (bmin[k] + bmax[k]) - s * 0.5 * (canon_min[k] + canon_max[k]);
    sc->offset[2] = bmin[2] - s * canon_min[2];
    memcpy(sc->box_min, bmin, sizeof sc->box_min);
    memcpy(sc->box_max, bmax, sizeof sc->box_max);
}

// ---------------------------------------------------------------------------
// Intersections (canonical units). Each returns t > tmin or INFINITY, the outward
// normal n and the hit point in the object's local frame lp.

static void rot_z(const double *v, double yaw, double *out) {
    double c = cos(yaw), s = sin(yaw);
    double r[3] = {c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]};
    memcpy(out, r, sizeof r);
}

static double hit_sphere(const SynthObj *ob, const double *o, const double *d, double tmin, double *n, double *lp) {
    double oc[3] = {o[0] - ob->c[0], o[1] - ob->c[1], o[2] - ob->c[2]}, r = ob->size[0];
    double a = dot3(d, d), b = dot3(oc, d), cc = dot3(oc, oc) - r * r;
    double disc = b * b - a * cc;
    if (disc < 0) return INFINITY;
    double sq = sqrt(disc), t = (-b - sq) / a;
    if (!(t > tmin)) t = (-b + sq) / a;
    if (!(t > tmin)) return INFINITY;
    for (int k = 0; k < 3; k++) { lp[k] = oc[k] + t * d[k]; n[k] = lp[k] / r; }
    return t;
}

static double hit_box(const SynthObj *ob, const double *o, const double *d, double tmin, double *n, double *lp) {
    double oc[3] = {o[0] - ob->c[0], o[1] - ob->c[1], o[2] - ob->c[2]}, lo[3], ld[3];
    rot_z(oc, -ob->yaw, lo);
    rot_z(d, -ob->yaw, ld);
    double tin = -INFINITY, tout = INFINITY;
    for (int k = 0; k < 3; k++) {
        double h = ob->size[k];
        if (ld[k] == 0) {
            if (fabs(lo[k]) > h) return INFINITY;
            continue;
        }
        double t0 = (-h - lo[k]) / ld[k], t1 = (h - lo[k]) / ld[k];
        tin = fmax(tin, fmin(t0, t1));
        tout = fmin(tout, fmax(t0, t1));
    }
    if (tout < tin) return INFINITY;
    double t = tin > tmin ? tin : tout;
    if (!(t > tmin)) return INFINITY;
    int ax = 0;
    double best = -1;
    for (int k = 0; k < 3; k++) {
        lp[k] = lo[k] + t * ld[k];
        double q = fabs(lp[k]) / ob->size[k];
        if (q > best) { best = q; ax = k; }
    }
    double ln[3] = {0, 0, 0};
    ln[ax] = lp[ax] > 0 ? 1 : -1;
    rot_z(ln, ob->yaw, n);
    return t;
}

static double hit_cylinder(const SynthObj *ob, const double *o, const double *d, double tmin, double *n, double *lp) {
    double oc[3] = {o[0] - ob->c[0], o[1] - ob->c[1], o[2] - ob->c[2]}, r = ob->size[0], hh = ob->size[1];
    double best = INFINITY;
    int side = 0;
    double a = d[0] * d[0] + d[1] * d[1];
    if (a > 0) {
        double b = oc[0] * d[0] + oc[1] * d[1], cc = oc[0] * oc[0] + oc[1] * oc[1] - r * r;
        double disc = b * b - a * cc;
        if (disc >= 0) {
            double sq = sqrt(disc);
            for (int s = -1; s <= 1; s += 2) {
                double t = (-b + s * sq) / a;
                if (t > tmin && t < best && fabs(oc[2] + t * d[2]) <= hh) { best = t; side = 1; }
            }
        }
    }
    if (d[2] != 0)
        for (int s = -1; s <= 1; s += 2) {
            double t = (s * hh - oc[2]) / d[2];
            double x = oc[0] + t * d[0], y = oc[1] + t * d[1];
            if (t > tmin && t < best && x * x + y * y <= r * r) { best = t; side = 0; }
        }
    if (best == INFINITY) return INFINITY;
    for (int k = 0; k < 3; k++) lp[k] = oc[k] + best * d[k];
    if (side) { n[0] = lp[0] / r; n[1] = lp[1] / r; n[2] = 0; }
    else { n[0] = 0; n[1] = 0; n[2] = lp[2] > 0 ? 1 : -1; }
    return best;
}

static double hit_floor(const SynthObj *ob, const double *o, const double *d, double tmin, double *n, double *lp) {
    if (d[2] == 0) return INFINITY;
    double t = (ob->c[2] - o[2]) / d[2];
    if (!(t > tmin)) return INFINITY;
    lp[0] = o[0] + t * d[0] - ob->c[0];
    lp[1] = o[1] + t * d[1] - ob->c[1];
    lp[2] = 0;
    if (lp[0] * lp[0] + lp[1] * lp[1] > ob->size[0] * ob->size[0]) return INFINITY;
    n[0] = 0; n[1] = 0; n[2] = d[2] < 0 ? 1 : -1; /* faces the ray */
    return t;
}

static double hit_obj(const SynthObj *ob, const double *o, const double *d, double tmin, double *n, double *lp) {
    switch (ob->kind) {
    case SYN_SPHERE:
    case SYN_BACKGROUND: return hit_sphere(ob, o, d, tmin, n, lp);
    case SYN_BOX: return hit_box(ob, o, d, tmin, n, lp);
    case SYN_CYLINDER: return hit_cylinder(ob, o, d, tmin, n, lp);
    default: return hit_floor(ob, o, d, tmin, n, lp);
    }
}

/* Nearest hit of a canonical ray; obj, n, lp of that hit. no_bg: the background is
 * transparent (shadow rays). */
static double trace_canon_bg(const SynthScene *sc, const double *o, const double *d, int *obj, double *n, double *lp,
                             int no_bg) {
    double best = INFINITY, tn[3], tlp[3];
    *obj = -1;
    for (int i = 0; i < sc->nobj; i++) {
        if (no_bg && sc->obj[i].kind == SYN_BACKGROUND) continue;
        double t = hit_obj(&sc->obj[i], o, d, 1e-12, tn, tlp);
        if (t < best) {
            best = t;
            *obj = i;
            memcpy(n, tn, sizeof tn);
            memcpy(lp, tlp, sizeof tlp);
        }
    }
    return best;
}

static double trace_canon(const SynthScene *sc, const double *o, const double *d, int *obj, double *n, double *lp) {
    return trace_canon_bg(sc, o, d, obj, n, lp, 0);
}

static void to_canon(const SynthScene *sc, const double *o, const double *d, double *oc, double *dc) {
    for (int k = 0; k < 3; k++) {
        oc[k] = (o[k] - sc->offset[k]) / sc->scale;
        dc[k] = d[k] / sc->scale;
    }
}

double synth_trace(const SynthScene *sc, const double o[3], const double d[3], int *obj) {
    double oc[3], dc[3], n[3], lp[3];
    int k;
    to_canon(sc, o, d, oc, dc);
    double t = trace_canon(sc, oc, dc, &k, n, lp);
    if (obj) *obj = k;
    return t;
}

// ---------------------------------------------------------------------------
// Textures and shading

static int checker(double a, double b, double c) { return (int)(((long long)floor(a) + (long long)floor(b) + (long long)floor(c)) & 1); }
static double stripes(double u) { return 0.5 + 0.5 * sin(2 * PI * u); }

/* Texture mix value in [0, 1] at local point lp of object ob. */
static double texture(const SynthObj *ob, const double *lp) {
    switch (ob->kind) {
    case SYN_BACKGROUND: {
        double r = ob->size[0];
        double lon = atan2(lp[1], lp[0]) / (2 * PI) + 0.5, lat = asin(clampd(lp[2] / r, -1, 1)) / PI + 0.5;
        return 0.65 * checker(lon * ob->f0, lat * ob->f0 * 0.5, 0) + 0.35 * stripes(lon * ob->f1 + lat * ob->f1 * 0.25);
    }
    case SYN_SPHERE: {
        double r = ob->size[0];
        double lon = atan2(lp[1], lp[0]) / (2 * PI) + 0.5, lat = asin(clampd(lp[2] / r, -1, 1)) / PI + 0.5;
        return 0.75 * checker(lon * ob->f0, lat * ob->f0 * 0.5, 0) + 0.25 * stripes(lon * ob->f1);
    }
    case SYN_BOX: {
        double b = ob->size[0] + ob->size[1] + ob->size[2]; /* shift so cells do not straddle 0 */
        return 0.7 * checker((lp[0] + b) * ob->f0, (lp[1] + b) * ob->f0, (lp[2] + b) * ob->f0) +
               0.3 * stripes(lp[2] * ob->f1);
    }
    case SYN_CYLINDER: {
        double ang = atan2(lp[1], lp[0]) / (2 * PI) + 0.5;
        return 0.6 * checker(ang * ob->f0, 0, 0) + 0.4 * stripes(lp[2] * ob->f1);
    }
    default:
        return 0.7 * checker(lp[0] * ob->f0, lp[1] * ob->f0, 0) + 0.3 * stripes((lp[0] + lp[1]) * 0.7071 * ob->f1);
    }
}

int synth_shade(const SynthScene *sc, const double o[3], const double d[3], float rgb[3]) {
    double oc[3], dc[3], n[3], lp[3];
    int k;
    to_canon(sc, o, d, oc, dc);
    double t = trace_canon(sc, oc, dc, &k, n, lp);
    if (k < 0) return 0;
    const SynthObj *ob = &sc->obj[k];
    if (ob->kind == SYN_BACKGROUND) { /* unlit: the texture, darker towards the bottom */
        double m = texture(ob, lp), lat = clampd(lp[2] / ob->size[0], -1, 1);
        for (int i = 0; i < 3; i++)
            rgb[i] = (float)clampd((ob->col0[i] * (1 - m) + ob->col1[i] * m) * (0.8 + 0.2 * lat), 0, 1);
        return 1;
    }
    double p[3], v[3] = {-dc[0], -dc[1], -dc[2]};
    norm3(v);
    for (int i = 0; i < 3; i++) p[i] = oc[i] + t * dc[i];
    double ndl = dot3(n, sc->light), vis = 0;
    if (ndl > 0) {
        double so[3], sn[3], slp[3];
        int sk;
        for (int i = 0; i < 3; i++) so[i] = p[i] + 1e-6 * n[i];
        vis = trace_canon_bg(sc, so, sc->light, &sk, sn, slp, 1) == INFINITY ? 1 : 0;
    }
    double m = texture(ob, lp), h[3] = {sc->light[0] + v[0], sc->light[1] + v[1], sc->light[2] + v[2]};
    norm3(h);
    double spec = ndl > 0 ? ob->spec * pow(fmax(dot3(n, h), 0), ob->shininess) * vis : 0;
    double diff = sc->ambient + (1 - sc->ambient) * fmax(ndl, 0) * vis;
    for (int i = 0; i < 3; i++) {
        double alb = ob->col0[i] * (1 - m) + ob->col1[i] * m;
        rgb[i] = (float)clampd(alb * diff + spec, 0, 1);
    }
    return 1;
}

// ---------------------------------------------------------------------------
// Cameras

static void quat_to_rot(const double *q, double *R /* 3x3 */) {
    double w = q[0], x = q[1], y = q[2], z = q[3], n = sqrt(w * w + x * x + y * y + z * z);
    w /= n; x /= n; y /= n; z /= n;
    double m[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                   2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                   2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
    memcpy(R, m, sizeof m);
}

/* Rotation matrix (row-major 3x3) to a unit quaternion (w, x, y, z), w >= 0. */
static void rot_to_quat(const double *R, double *q) {
    double tr = R[0] + R[4] + R[8];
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
    if (q[0] < 0)
        for (int k = 0; k < 4; k++) q[k] = -q[k];
}

static void cams_alloc(SynthCams *cm, int n) {
    cm->n = n;
    cm->pos = cn_calloc((size_t)n * 3, sizeof(double));
    cm->quat = cn_calloc((size_t)n * 4, sizeof(double));
    cm->c2w = cn_calloc((size_t)n * 16, sizeof(double));
    cm->split = cn_calloc((size_t)n, sizeof(int));
    for (int s = 0; s < NSPLIT; s++) cm->ids[s] = cn_calloc((size_t)n, sizeof(int));
}

void synth_cameras_free(SynthCams *cm) {
    free(cm->pos); free(cm->quat); free(cm->c2w); free(cm->split);
    for (int s = 0; s < NSPLIT; s++) free(cm->ids[s]);
    memset(cm, 0, sizeof *cm);
}

/* c2w of view v from its position and quaternion. */
static void cams_pose(SynthCams *cm, int v) {
    double R[9], *M = cm->c2w + 16 * v;
    quat_to_rot(cm->quat + 4 * v, R);
    memset(M, 0, 16 * sizeof *M);
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) M[4 * r + k] = R[3 * r + k];
        M[4 * r + 3] = cm->pos[3 * v + r];
    }
    M[15] = 1;
}

int synth_cameras_orbit(SynthCams *cm, const SynthScene *sc, int size, int views, uint32_t seed) {
    memset(cm, 0, sizeof *cm);
    if (size < 8 || views < 3) return cn_err(CN_EINPUT, "synth: --size must be >= 8 and --views >= 3");
    cams_alloc(cm, views);
    cm->w = cm->h = size;
    cm->fx = cm->fy = 0.5 * size / tan(0.5 * 45.0 * PI / 180.0);
    cm->cx = cm->cy = 0.5 * size;
    cm->focal_length = 35.0;
    cm->sensor_width = cm->focal_length * size / cm->fx;
    memcpy(cm->box_min, sc->box_min, sizeof cm->box_min);
    memcpy(cm->box_max, sc->box_max, sizeof cm->box_max);
    const double radius = 4.0, target[3] = {0, 0, -0.15}, up[3] = {0, 0, 1};
    double z0 = sin(12.0 * PI / 180), z1 = sin(65.0 * PI / 180);
    double phase = 2 * PI * cn_rng_uniform(seed, 201, 0);
    for (int v = 0; v < views; v++) {
        double u = (v + 0.5) / views + 0.3 / views * urand(seed, 202, (uint32_t)v);
        double el = asin(z0 + clampd(u, 0, 1) * (z1 - z0));
        double az = phase + v * 2.399963229728653; /* golden angle */
        double *p = cm->pos + 3 * v;
        p[0] = radius * cos(el) * cos(az);
        p[1] = radius * cos(el) * sin(az);
        p[2] = radius * sin(el);
        double f[3] = {target[0] - p[0], target[1] - p[1], target[2] - p[2]}, x[3], y[3], R[9];
        norm3(f);
        cross3(f, up, x);
        norm3(x);
        cross3(x, f, y);
        for (int r = 0; r < 3; r++) { R[3 * r] = x[r]; R[3 * r + 1] = y[r]; R[3 * r + 2] = -f[r]; }
        rot_to_quat(R, cm->quat + 4 * v);
        cams_pose(cm, v);
    }
    /* splits: a seeded shuffle, then 70 / 10 / 20 % */
    int *perm = cn_malloc((size_t)views * sizeof *perm);
    for (int v = 0; v < views; v++) perm[v] = v;
    for (int v = views - 1; v > 0; v--) {
        int j = (int)(((uint64_t)cn_rng_u32(seed, 203, (uint32_t)v) * (uint64_t)(v + 1)) >> 32);
        int t = perm[v]; perm[v] = perm[j]; perm[j] = t;
    }
    int nval = (int)lround(0.1 * views), ntest = (int)lround(0.2 * views);
    if (nval < 1) nval = 1;
    if (ntest < 1) ntest = 1;
    int ntrain = views - nval - ntest;
    for (int i = 0; i < views; i++) {
        int s = i < ntrain ? SPLIT_TRAIN : i < ntrain + nval ? SPLIT_VAL : SPLIT_TEST;
        cm->split[perm[i]] = s;
        cm->ids[s][cm->nsplit[s]++] = perm[i];
    }
    free(perm);
    return 0;
}

/* Test views as a loader that takes every k-th view by index (LLFF's llffhold, COLMAP's
 * every 8th image by name) sees them; the rest train. */
static void cams_split_every(SynthCams *cm, int k) {
    memset(cm->nsplit, 0, sizeof cm->nsplit);
    for (int v = 0; v < cm->n; v++) {
        int s = v % k == 0 ? SPLIT_TEST : SPLIT_TRAIN;
        cm->split[v] = s;
        cm->ids[s][cm->nsplit[s]++] = v;
    }
}

int synth_cameras_forward(SynthCams *cm, const SynthScene *sc, int size, int views, uint32_t seed) {
    memset(cm, 0, sizeof *cm);
    if (size < 8 || views < 3) return cn_err(CN_EINPUT, "synth: --size must be >= 8 and --views >= 3");
    cams_alloc(cm, views);
    cm->w = size;
    cm->h = (int)lround(0.75 * size);
    cm->fx = cm->fy = 0.5 * size / tan(0.5 * 50.0 * PI / 180.0);
    cm->cx = 0.5 * cm->w;
    cm->cy = 0.5 * cm->h;
    cm->focal_length = 35.0;
    cm->sensor_width = cm->focal_length * size / cm->fx;
    memcpy(cm->box_min, sc->box_min, sizeof cm->box_min);
    memcpy(cm->box_max, sc->box_max, sizeof cm->box_max);
    /* canonical: the patch's centre 4 units from the target, 20 degrees up, due -y */
    const double target[3] = {0, 0, -0.15}, up[3] = {0, 0, 1}, el = 20.0 * PI / 180;
    double c0[3] = {target[0], target[1] - 4 * cos(el), target[2] + 4 * sin(el)};
    double f0[3] = {target[0] - c0[0], target[1] - c0[1], target[2] - c0[2]}, r0[3], u0[3];
    norm3(f0);
    cross3(f0, up, r0);
    norm3(r0);
    cross3(r0, f0, u0);
    int nx = (int)ceil(sqrt(views * 1.6)), ny = (views + nx - 1) / nx;
    for (int v = 0; v < views; v++) {
        int ix = v % nx, iy = v / nx;
        double a = (nx > 1 ? (double)ix / (nx - 1) - 0.5 : 0) * 1.2 + 0.05 * urand(seed, 211, (uint32_t)v);
        double b = (ny > 1 ? (double)iy / (ny - 1) - 0.5 : 0) * 0.7 + 0.05 * urand(seed, 212, (uint32_t)v);
        double *p = cm->pos + 3 * v, tgt[3];
        for (int k = 0; k < 3; k++) {
            double pc = c0[k] + a * r0[k] + b * u0[k];
            p[k] = pc * sc->scale + sc->offset[k];
            /* each looks at the target moved by up to 0.12: roughly the same way */
            tgt[k] = (target[k] + 0.12 * urand(seed, 213 + (uint32_t)k, (uint32_t)v)) * sc->scale + sc->offset[k];
        }
        double f[3] = {tgt[0] - p[0], tgt[1] - p[1], tgt[2] - p[2]}, x[3], y[3], R[9];
        norm3(f);
        cross3(f, up, x);
        norm3(x);
        cross3(x, f, y);
        for (int r = 0; r < 3; r++) { R[3 * r] = x[r]; R[3 * r + 1] = y[r]; R[3 * r + 2] = -f[r]; }
        rot_to_quat(R, cm->quat + 4 * v);
        cams_pose(cm, v);
    }
    cams_split_every(cm, 8);
    return 0;
}

// ---------------------------------------------------------------------------
// KLEVR metadata as a camera source

static int jnum(json_t *j, double *out) {
    if (!json_is_number(j)) return 0;
    *out = json_number_value(j);
    return 1;
}

/* Reads an array of n numbers at j into out. */
static int jvec(json_t *j, int n, double *out) {
    if (!json_is_array(j) || (int)json_array_size(j) != n) return 0;
    for (int i = 0; i < n; i++)
        if (!jnum(json_array_get(j, (size_t)i), &out[i])) return 0;
    return 1;
}

int synth_cameras_klevr(SynthCams *cm, const char *path, int size, int views) {
    memset(cm, 0, sizeof *cm);
    json_error_t err;
    json_t *root = json_load_file(path, 0, &err);
    if (!root) {
        if (err.line <= 0) return cn_err(CN_EINPUT, "%s: cannot read the camera file: %s", path, err.text);
        return cn_err(CN_EINPUT, "%s: malformed JSON at line %d: %s", path, err.line, err.text);
    }
    int rc = 0;
    const char *field = NULL;
    json_t *meta = json_object_get(root, "metadata"), *cam = json_object_get(root, "camera");
    json_t *box = json_object_get(root, "scene_boundaries"), *spl = json_object_get(root, "split_ids");
    double w = 0, h = 0, fl = 0, sw = 0;
    json_t *P = cam ? json_object_get(cam, "positions") : NULL, *Q = cam ? json_object_get(cam, "quaternions") : NULL;
    if (!meta || !jnum(json_object_get(meta, "width"), &w) || w < 1 || w > 16384) field = "metadata.width";
    else if (!jnum(json_object_get(meta, "height"), &h) || h < 1 || h > 16384) field = "metadata.height";
    else if (!cam || !jnum(json_object_get(cam, "focal_length"), &fl) || fl <= 0) field = "camera.focal_length";
    else if (!jnum(json_object_get(cam, "sensor_width"), &sw) || sw <= 0) field = "camera.sensor_width";
    else if (!json_is_array(P) || json_array_size(P) == 0) field = "camera.positions";
    else if (!json_is_array(Q) || json_array_size(Q) != json_array_size(P)) field = "camera.quaternions";
    else if (!box || !jvec(json_object_get(box, "min"), 3, cm->box_min)) field = "scene_boundaries.min";
    else if (!jvec(json_object_get(box, "max"), 3, cm->box_max)) field = "scene_boundaries.max";
    else if (!json_is_object(spl)) field = "split_ids";
    if (field) { rc = cn_err(CN_EINPUT, "%s: %s: missing or invalid", path, field); goto done; }
    int n = (int)json_array_size(P);
    if (views > 0 && views < n) n = views;
    cams_alloc(cm, n);
    for (int v = 0; v < n; v++) {
        if (!jvec(json_array_get(P, (size_t)v), 3, cm->pos + 3 * v)) {
            rc = cn_err(CN_EINPUT, "%s: camera.positions[%d]: not 3 numbers", path, v);
            goto done;
        }
        if (!jvec(json_array_get(Q, (size_t)v), 4, cm->quat + 4 * v)) {
            rc = cn_err(CN_EINPUT, "%s: camera.quaternions[%d]: not 4 numbers", path, v);
            goto done;
        }
        cm->split[v] = -1;
        cams_pose(cm, v);
    }
    for (int s = 0; s < NSPLIT; s++) {
        json_t *a = json_object_get(spl, split_names[s]);
        if (!a) continue;
        if (!json_is_array(a)) { rc = cn_err(CN_EINPUT, "%s: split_ids.%s: not an array", path, split_names[s]); goto done; }
        for (size_t i = 0; i < json_array_size(a); i++) {
            json_t *e = json_array_get(a, i);
            if (!json_is_integer(e)) { rc = cn_err(CN_EINPUT, "%s: split_ids.%s[%zu]: not an integer", path, split_names[s], i); goto done; }
            long long id = json_integer_value(e);
            if (id < 0 || id >= (long long)json_array_size(P)) {
                rc = cn_err(CN_EINPUT, "%s: split_ids.%s[%zu]: frame %lld out of range", path, split_names[s], i, id);
                goto done;
            }
            if (id >= n) continue; /* beyond --views */
            if (cm->split[id] >= 0) { rc = cn_err(CN_EINPUT, "%s: split_ids.%s: frame %lld listed twice", path, split_names[s], id); goto done; }
            cm->split[id] = s;
            cm->ids[s][cm->nsplit[s]++] = (int)id;
        }
    }
    /* frames in no split go to train, as the loaders would not see them otherwise */
    for (int v = 0; v < n; v++)
        if (cm->split[v] < 0) { cm->split[v] = SPLIT_TRAIN; cm->ids[SPLIT_TRAIN][cm->nsplit[SPLIT_TRAIN]++] = v; }
    double scale = size > 0 ? size / w : 1.0;
    cm->w = (int)lround(w * scale);
    cm->h = (int)lround(h * scale);
    if (cm->w < 1 || cm->h < 1) { rc = cn_err(CN_EINPUT, "synth: --size %d is too small for %s", size, path); goto done; }
    if (cm->w > 16384 || cm->h > 16384) {
        rc = cn_err(CN_EINPUT, "synth: --size %d makes %s's images %dx%d, beyond 16384 pixels per side", size, path, cm->w, cm->h);
        goto done;
    }
    cm->focal_length = fl;
    cm->sensor_width = sw;
    cm->fx = cm->fy = fl * cm->w / sw;
    cm->cx = 0.5 * cm->w;
    cm->cy = 0.5 * cm->h;
done:
    json_decref(root);
    if (rc) synth_cameras_free(cm);
    return rc;
}

// ---------------------------------------------------------------------------
// Rendering

/* World ray through image point (px, py) of view v (unnormalised, camera z = -1; with a
 * lens, the undistorted direction: kernels/rays.cl's in double). */
static void pixel_ray(const SynthCams *cm, int v, double px, double py, double *o, double *d) {
    const double *M = cm->c2w + 16 * v;
    double dc[3] = {(px - cm->cx) / cm->fx, -(py - cm->cy) / cm->fy, -1};
    if (cm->dist_model != CAM_DIST_NONE)
        dist_direction(cm->dist_model, cm->dist, (px - cm->cx) / cm->fx, (py - cm->cy) / cm->fy, dc);
    for (int r = 0; r < 3; r++) {
        d[r] = M[4 * r] * dc[0] + M[4 * r + 1] * dc[1] + M[4 * r + 2] * dc[2];
        o[r] = M[4 * r + 3];
    }
}

void synth_render_view(const SynthScene *sc, const SynthCams *cm, int v, double off, int ss, int white,
                       float *rgba, float *depth, float *seg) {
    int w = cm->w, h = cm->h;
    double inv = 1.0 / (ss * ss), bg = white ? 1.0 : 0.0;
    /* segmentation ids: objects with a name, 1-based, in scene order */
    int label[SYNTH_MAXOBJ], nl = 0;
    for (int i = 0; i < sc->nobj; i++) label[i] = sc->obj[i].name[0] ? ++nl : 0;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            double acc[3] = {0, 0, 0}, o[3], d[3];
            int nhit = 0;
            for (int sy = 0; sy < ss; sy++)
                for (int sx = 0; sx < ss; sx++) {
                    float c[3];
                    pixel_ray(cm, v, x + off - 0.5 + (sx + 0.5) / ss, y + off - 0.5 + (sy + 0.5) / ss, o, d);
                    if (synth_shade(sc, o, d, c)) {
                        nhit++;
                        for (int k = 0; k < 3; k++) acc[k] += c[k];
                    }
                }
            float *px = rgba + 4 * ((size_t)y * w + x);
            for (int k = 0; k < 3; k++)
                px[k] = (float)(white ? (acc[k] + (ss * ss - nhit) * bg) * inv : nhit ? acc[k] / nhit : 0);
            px[3] = (float)(nhit * inv);
            int obj;
            pixel_ray(cm, v, x + off, y + off, o, d);
            double t = synth_trace(sc, o, d, &obj);
            depth[(size_t)y * w + x] = obj >= 0 ? (float)(t * sqrt(dot3(d, d))) : 0.0f;
            if (seg) seg[(size_t)y * w + x] = obj >= 0 ? (float)label[obj] / 255.0f : 0.0f;
        }
}

// ---------------------------------------------------------------------------
// Writers

static json_t *jarr(const double *v, int n) {
    json_t *a = json_array();
    for (int i = 0; i < n; i++) json_array_append_new(a, json_real(v[i]));
    return a;
}

static json_t *jmat(const double *m, int rows, int cols) {
    json_t *a = json_array();
    for (int r = 0; r < rows; r++) json_array_append_new(a, jarr(m + r * cols, cols));
    return a;
}

static int write_json(const char *path, json_t *j) {
    char *s = json_dumps(j, JSON_INDENT(1) | JSON_REAL_PRECISION(17));
    if (!s) return cn_err(CN_ERUNTIME, "%s: cannot format JSON", path);
    int rc = cn_write_atomic(path, s, strlen(s));
    free(s);
    return rc;
}

static int write_klevr_meta(const SynthScene *sc, const SynthCams *cm, const char *dir, uint32_t seed) {
    json_t *root = json_object(), *meta = json_object(), *cam = json_object(), *box = json_object(), *spl = json_object();
    json_object_set_new(meta, "width", json_integer(cm->w));
    json_object_set_new(meta, "height", json_integer(cm->h));
    json_object_set_new(meta, "num_frames", json_integer(cm->n));
    json_object_set_new(meta, "seed", json_integer(seed));
    json_object_set_new(meta, "generator", json_string("clnerf synth " SYNTH_VERSION));
    json_object_set_new(root, "metadata", meta);
    json_object_set_new(cam, "focal_length", json_real(cm->focal_length));
    json_object_set_new(cam, "sensor_width", json_real(cm->sensor_width));
    json_object_set_new(cam, "field_of_view", json_real(2 * atan(0.5 * cm->sensor_width / cm->focal_length)));
    json_object_set_new(cam, "positions", jmat(cm->pos, cm->n, 3));
    json_object_set_new(cam, "quaternions", jmat(cm->quat, cm->n, 4));
    double K[9] = {cm->fx / cm->w, 0, -cm->cx / cm->w, 0, -cm->fy / cm->h, -cm->cy / cm->h, 0, 0, -1};
    json_object_set_new(cam, "K", jmat(K, 3, 3));
    json_object_set_new(cam, "R", jmat(cm->c2w, 4, 4)); /* frame 0's camera-to-world, as Kubric writes it */
    json_object_set_new(cam, "width", json_integer(cm->w));
    json_object_set_new(cam, "height", json_integer(cm->h));
    json_object_set_new(root, "camera", cam);
    json_t *labels = json_array();
    for (int i = 0; i < sc->nobj; i++)
        if (sc->obj[i].name[0]) json_array_append_new(labels, json_string(sc->obj[i].name));
    json_object_set_new(root, "segmentation_labels", labels);
    json_object_set_new(box, "min", jarr(cm->box_min, 3));
    json_object_set_new(box, "max", jarr(cm->box_max, 3));
    json_object_set_new(root, "scene_boundaries", box);
    for (int s = 0; s < NSPLIT; s++) {
        if (cm->nsplit[s] == 0) continue; /* only val can be empty: the loaders reject an empty list */
        json_t *a = json_array();
        for (int i = 0; i < cm->nsplit[s]; i++) json_array_append_new(a, json_integer(cm->ids[s][i]));
        json_object_set_new(spl, split_names[s], a);
    }
    json_object_set_new(root, "split_ids", spl);
    char path[2048];
    int rc = write_json(cn_path_join(path, sizeof path, dir, "metadata.json"), root);
    json_decref(root);
    return rc;
}

static int write_blender_meta(const SynthCams *cm, const char *dir) {
    for (int s = 0; s < NSPLIT; s++) {
        if (cm->nsplit[s] == 0) continue;
        json_t *root = json_object(), *frames = json_array();
        json_object_set_new(root, "camera_angle_x", json_real(2 * atan(0.5 * cm->w / cm->fx)));
        for (int i = 0; i < cm->nsplit[s]; i++) {
            json_t *f = json_object();
            char fp[64];
            snprintf(fp, sizeof fp, "./%s/r_%d", split_names[s], i);
            json_object_set_new(f, "file_path", json_string(fp));
            json_object_set_new(f, "rotation", json_real(0.0));
            json_object_set_new(f, "transform_matrix", jmat(cm->c2w + 16 * cm->ids[s][i], 4, 4));
            json_array_append_new(frames, f);
        }
        json_object_set_new(root, "frames", frames);
        char name[64], path[2048];
        snprintf(name, sizeof name, "transforms_%s.json", split_names[s]);
        int rc = write_json(cn_path_join(path, sizeof path, dir, name), root);
        json_decref(root);
        if (rc) return rc;
    }
    return 0;
}

/* nerfstudio transforms.json: one intrinsic and lens for all frames, split lists. */
static int write_transforms_meta(const SynthCams *cm, const char *dir, int unbounded) {
    json_t *root = json_object(), *frames = json_array(), *lists[NSPLIT];
    json_object_set_new(root, "camera_model", json_string(dist_model_name(cm->dist_model)));
    json_object_set_new(root, "fl_x", json_real(cm->fx));
    json_object_set_new(root, "fl_y", json_real(cm->fy));
    json_object_set_new(root, "cx", json_real(cm->cx));
    json_object_set_new(root, "cy", json_real(cm->cy));
    json_object_set_new(root, "w", json_integer(cm->w));
    json_object_set_new(root, "h", json_integer(cm->h));
    static const char *const kn[6] = {"k1", "k2", "k3", "k4", "p1", "p2"};
    static const int ocv[4] = {0, 1, 4, 5}; /* k1 k2 p1 p2 */
    for (int i = 0; i < 4 && cm->dist_model != CAM_DIST_NONE; i++) {
        int k = cm->dist_model == CAM_DIST_OPENCV ? ocv[i] : i;
        json_object_set_new(root, kn[k], json_real(dist_short(cm->dist[k]))); /* reads back as the same float */
    }
    json_t *aabb = json_array();
    json_array_append_new(aabb, jarr(cm->box_min, 3));
    json_array_append_new(aabb, jarr(cm->box_max, 3));
    json_object_set_new(root, "aabb", aabb);
    if (unbounded) json_object_set_new(root, "aabb_scale", json_integer(16));
    for (int s = 0; s < NSPLIT; s++) lists[s] = json_array();
    for (int v = 0; v < cm->n; v++) {
        json_t *f = json_object();
        char fp[64];
        snprintf(fp, sizeof fp, "images/r_%d.png", v);
        json_object_set_new(f, "file_path", json_string(fp));
        json_object_set_new(f, "transform_matrix", jmat(cm->c2w + 16 * v, 4, 4));
        json_array_append_new(frames, f);
        json_array_append_new(lists[cm->split[v]], json_string(fp));
    }
    json_object_set_new(root, "frames", frames);
    for (int s = 0; s < NSPLIT; s++) {
        char key[32];
        snprintf(key, sizeof key, "%s_filenames", split_names[s]);
        if (json_array_size(lists[s])) json_object_set_new(root, key, lists[s]); /* an empty list is an error */
        else json_decref(lists[s]);
    }
    char path[2048];
    int rc = write_json(cn_path_join(path, sizeof path, dir, "transforms.json"), root);
    json_decref(root);
    return rc;
}

/* Renders and writes every view's images (fmt 0 klevr, 1 blender, 2 transforms). */
static int write_views(const SynthScene *sc, const SynthCams *cm, const char *dir, int fmt, int ss, int rgb_only) {
    int blender = fmt == 1, nch = rgb_only ? 3 : 4;
    size_t np = (size_t)cm->w * cm->h;
    float *rgba = cn_malloc(np * 4 * sizeof(float)), *depth = cn_malloc(np * sizeof(float)), *seg = cn_malloc(np * sizeof(float));
    int rc = 0;
    char path[2048], name[256];
    for (int s = 0; s < NSPLIT && !rc; s++)
        for (int i = 0; i < cm->nsplit[s] && !rc; i++) {
            int v = cm->ids[s][i];
            /* pixel centres at +0.5 in every format, as Blender renders the NeRF-synthetic
             * images (nerf-pytorch's Blender loader traces the corners: pixel_offset) */
            synth_render_view(sc, cm, v, 0.5, ss, fmt == 0, rgba, depth, fmt ? NULL : seg);
            if (fmt == 2) {
                snprintf(name, sizeof name, "images/r_%d.png", v);
                if (rgb_only)
                    for (size_t i = 0; i < np; i++) memmove(rgba + 3 * i, rgba + 4 * i, 3 * sizeof(float));
                rc = img_write_png(cn_path_join(path, sizeof path, dir, name), cm->w, cm->h, nch, rgba);
                snprintf(name, sizeof name, "images/r_%d_depth.exr", v);
                if (!rc) rc = img_write_float(cn_path_join(path, sizeof path, dir, name), cm->w, cm->h, 1, depth);
            } else if (blender) {
                snprintf(name, sizeof name, "%s/r_%d.png", split_names[s], i);
                rc = img_write_png(cn_path_join(path, sizeof path, dir, name), cm->w, cm->h, 4, rgba);
                snprintf(name, sizeof name, "%s/r_%d_depth.exr", split_names[s], i);
                if (!rc) rc = img_write_float(cn_path_join(path, sizeof path, dir, name), cm->w, cm->h, 1, depth);
            } else {
                snprintf(name, sizeof name, "rgba_%05d.png", v);
                rc = img_write_png(cn_path_join(path, sizeof path, dir, name), cm->w, cm->h, 4, rgba);
                snprintf(name, sizeof name, "depth_%05d.tiff", v);
                if (!rc) rc = img_write_float(cn_path_join(path, sizeof path, dir, name), cm->w, cm->h, 1, depth);
                snprintf(name, sizeof name, "segmentation_%05d.png", v);
                if (!rc) rc = img_write_png(cn_path_join(path, sizeof path, dir, name), cm->w, cm->h, 1, seg);
            }
        }
    free(rgba); free(depth); free(seg);
    return rc;
}

// ---------------------------------------------------------------------------
// Capture layouts: LLFF (poses_bounds.npy) and COLMAP (a sparse model)

typedef struct {
    unsigned char *b;
    size_t n, cap;
} Buf;

static void put(Buf *b, const void *p, size_t n) {
    if (b->n + n > b->cap) {
        b->cap = (b->n + n) * 2 + 256;
        b->b = cn_realloc(b->b, b->cap);
    }
    memcpy(b->b + b->n, p, n);
    b->n += n;
}
static void put_le(Buf *b, uint64_t v, int bytes) {
    unsigned char t[8];
    for (int i = 0; i < bytes; i++) t[i] = (unsigned char)(v >> (8 * i));
    put(b, t, (size_t)bytes);
}
static void put_f64(Buf *b, double d) {
    uint64_t u;
    memcpy(&u, &d, 8);
    put_le(b, u, 8);
}
static void putf(Buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void putf(Buf *b, const char *fmt, ...) {
    char tmp[512];
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    put(b, tmp, (size_t)(k < (int)sizeof tmp ? k : (int)sizeof tmp - 1));
}

static int write_buf(const char *dir, const char *name, Buf *b) {
    char path[2048];
    int rc = cn_write_atomic(cn_path_join(path, sizeof path, dir, name), b->b, b->n);
    b->n = 0;
    return rc;
}

/* Camera-z depth of view v's pixel ray through (px, py) whose hit lies `dist` along the
 * ray (as synth_render_view writes depth): dist / |d| with camera-z of d = 1. */
static double z_of_dist(const SynthCams *cm, double px, double py, double dist) {
    double x = (px - cm->cx) / cm->fx, y = (py - cm->cy) / cm->fy, d[3] = {x, -y, -1};
    if (cm->dist_model != CAM_DIST_NONE) dist_direction(cm->dist_model, cm->dist, x, y, d);
    return dist * -d[2] / sqrt(dot3(d, d));
}

/* One view's colour (rgb, 3 channels) and distance depth at camera cm; off is the pixel
 * centre convention. */
static void render_rgb(const SynthScene *sc, const SynthCams *cm, int v, double off, int ss, float *rgb, float *depth) {
    size_t np = (size_t)cm->w * cm->h;
    float *rgba = cn_malloc(np * 4 * sizeof(float));
    synth_render_view(sc, cm, v, off, ss, 0, rgba, depth, NULL);
    for (size_t i = 0; i < np; i++) memcpy(rgb + 3 * i, rgba + 4 * i, 3 * sizeof(float));
    free(rgba);
}

static void view_name(char *buf, size_t n, int v) { snprintf(buf, n, "img_%04d.png", v); }

/* LLFF: images/ (full size), images_K/ for K = 2, 4, 8 dividing the size (rendered at
 * that size with focal / K: the loader's cameras exactly), depth/NAME.exr (distance
 * along the ray) and poses_bounds.npy: per view the 3x5 [c2w | (H, W, focal)] with
 * rotation columns [down, right, back] (= [-y, x, z] of the OpenGL c2w), then near and
 * far = the least and greatest camera-z depth of the view's full-size pixel rays. */
static int write_llff(const SynthScene *sc, const SynthCams *cm, const char *dir, int ss) {
    size_t np = (size_t)cm->w * cm->h;
    float *rgb = cn_malloc(np * 3 * sizeof(float)), *depth = cn_malloc(np * sizeof(float));
    double *rows = cn_calloc((size_t)cm->n * 17, sizeof(double));
    char path[2048], name[64], sub[128];
    int rc = 0;
    static const int factors[3] = {2, 4, 8};
    for (int v = 0; v < cm->n && !rc; v++) {
        render_rgb(sc, cm, v, 0.0, ss, rgb, depth);
        view_name(name, sizeof name, v);
        snprintf(sub, sizeof sub, "images/%s", name);
        rc = img_write_png(cn_path_join(path, sizeof path, dir, sub), cm->w, cm->h, 3, rgb);
        snprintf(sub, sizeof sub, "depth/%.*s.exr", (int)strlen(name) - 4, name);
        if (!rc) rc = img_write_float(cn_path_join(path, sizeof path, dir, sub), cm->w, cm->h, 1, depth);
        double zn = INFINITY, zf = 0;
        for (int y = 0; y < cm->h; y++)
            for (int x = 0; x < cm->w; x++) {
                float d = depth[(size_t)y * cm->w + x];
                if (!(d > 0)) continue;
                double z = z_of_dist(cm, x, y, d);
                zn = fmin(zn, z);
                zf = fmax(zf, z);
            }
        if (!rc && !(zn > 0 && zf >= zn))
            rc = cn_err(CN_EINPUT, "synth: --format llff: view %d sees nothing of the scene (no depth bounds)", v);
        double *row = rows + (size_t)v * 17;
        const double *M = cm->c2w + 16 * v;
        const double hwf[3] = {cm->h, cm->w, cm->fx};
        for (int r = 0; r < 3; r++) {
            row[5 * r + 0] = -M[4 * r + 1];
            row[5 * r + 1] = M[4 * r + 0];
            row[5 * r + 2] = M[4 * r + 2];
            row[5 * r + 3] = M[4 * r + 3];
            row[5 * r + 4] = hwf[r];
        }
        row[15] = zn;
        row[16] = zf;
        for (int f = 0; f < 3 && !rc; f++) {
            int K = factors[f];
            if (cm->w % K || cm->h % K || cm->w / K < 4 || cm->h / K < 4) continue;
            SynthCams small = *cm;
            small.w = cm->w / K;
            small.h = cm->h / K;
            small.fx = cm->fx / K;
            small.fy = cm->fy / K;
            small.cx = 0.5 * small.w;
            small.cy = 0.5 * small.h;
            size_t ns = (size_t)small.w * small.h;
            float *srgb = cn_malloc(ns * 3 * sizeof(float)), *sd = cn_malloc(ns * sizeof(float));
            render_rgb(sc, &small, v, 0.0, ss, srgb, sd);
            snprintf(sub, sizeof sub, "images_%d", K);
            if (v == 0) rc = cn_mkdirs(cn_path_join(path, sizeof path, dir, sub));
            snprintf(sub, sizeof sub, "images_%d/%s", K, name);
            if (!rc) rc = img_write_png(cn_path_join(path, sizeof path, dir, sub), small.w, small.h, 3, srgb);
            free(srgb);
            free(sd);
        }
    }
    if (!rc) { /* .npy 1.0: magic, version, header length, a dict padded to 64 bytes, '\n' */
        Buf b = {0, 0, 0};
        char hdr[128];
        int hl = snprintf(hdr, sizeof hdr, "{'descr': '<f8', 'fortran_order': False, 'shape': (%d, 17), }", cm->n);
        int total = 10 + hl + 1, pad = (64 - total % 64) % 64;
        put(&b, "\x93NUMPY\x01\x00", 8);
        put_le(&b, (uint64_t)(hl + pad + 1), 2);
        put(&b, hdr, (size_t)hl);
        for (int i = 0; i < pad; i++) put(&b, " ", 1);
        put(&b, "\n", 1);
        for (size_t i = 0; i < (size_t)cm->n * 17; i++) put_f64(&b, rows[i]);
        rc = write_buf(dir, "poses_bounds.npy", &b);
        free(b.b);
    }
    free(rgb);
    free(depth);
    free(rows);
    return rc;
}

/* A 3-D point of the COLMAP model and its track (image index, 2-D point index). */
typedef struct {
    double x[3];
    unsigned char rgb[3];
    int nt, cap;
    int *timg, *tidx;
} SynPt;

typedef struct {
    int n, cap;
    double *xy;     /* 2 per point */
    long long *pid; /* POINT3D_ID */
} SynObs;

/* COLMAP world-to-camera (OpenCV axes) of view v: R (row-major) and t. */
static void w2c_of(const SynthCams *cm, int v, double R[9], double t[3]) {
    const double *M = cm->c2w + 16 * v;
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) R[3 * r + k] = M[4 * k + r] * (r == 0 ? 1 : -1); /* (Rgl diag(1,-1,-1))^T */
    for (int r = 0; r < 3; r++) t[r] = -(R[3 * r] * M[3] + R[3 * r + 1] * M[7] + R[3 * r + 2] * M[11]);
}

/* Pixel (u, v) (COLMAP's continuous coordinates: centres at +0.5) of world point X in
 * view w, when it is in front, inside the image and not hidden by the scene. */
static int sees(const SynthScene *sc, const SynthCams *cm, int w, const double X[3], double *u, double *v) {
    const double *M = cm->c2w + 16 * w;
    double rel[3] = {X[0] - M[3], X[1] - M[7], X[2] - M[11]}, dc[3], xd, yd;
    for (int k = 0; k < 3; k++) dc[k] = M[k] * rel[0] + M[4 + k] * rel[1] + M[8 + k] * rel[2];
    if (dist_project(cm->dist_model, cm->dist, dc, &xd, &yd)) return 0;
    if (cm->dist_model != CAM_DIST_FISHEYE && !(dc[2] < 0)) return 0;
    *u = cm->fx * xd + cm->cx;
    *v = cm->fy * yd + cm->cy;
    if (!(*u >= 0 && *u < cm->w && *v >= 0 && *v < cm->h)) return 0;
    int obj;
    double o[3] = {M[3], M[7], M[11]}, t = synth_trace(sc, o, rel, &obj);
    return obj >= 0 && t > 1 - 1e-6;
}

/* COLMAP: images/NAME (RGB, pixel centres at +0.5), depth/NAME.exr, and sparse/0/ with
 * cameras, images and points3D in both .bin and .txt (the loader reads .bin first): one
 * camera (PINHOLE, or OPENCV / OPENCV_FISHEYE with the lens), each view's pose as
 * world-to-camera, and points3D = surface points under a grid of each view's pixels
 * (about 300 a view, coloured as rendered), each tracked by every view that sees it
 * unoccluded (projected through the lens), with those 2-D observations in images. */
static int write_colmap(const SynthScene *sc, const SynthCams *cm, const char *dir, int ss) {
    size_t np = (size_t)cm->w * cm->h;
    float *rgb = cn_malloc(np * 3 * sizeof(float)), *depth = cn_malloc(np * sizeof(float));
    SynPt *pts = NULL;
    int npts = 0, cpts = 0, rc = 0;
    SynObs *obs = cn_calloc((size_t)cm->n, sizeof(SynObs));
    char path[2048], name[64], sub[128];
    int stride = (int)ceil(sqrt((double)np / 300.0));
    if (stride < 1) stride = 1;
    for (int v = 0; v < cm->n && !rc; v++) {
        render_rgb(sc, cm, v, 0.5, ss, rgb, depth);
        view_name(name, sizeof name, v);
        snprintf(sub, sizeof sub, "images/%s", name);
        rc = img_write_png(cn_path_join(path, sizeof path, dir, sub), cm->w, cm->h, 3, rgb);
        snprintf(sub, sizeof sub, "depth/%.*s.exr", (int)strlen(name) - 4, name);
        if (!rc) rc = img_write_float(cn_path_join(path, sizeof path, dir, sub), cm->w, cm->h, 1, depth);
        for (int y = stride / 2; y < cm->h && !rc; y += stride)
            for (int x = stride / 2; x < cm->w; x += stride) {
                int obj;
                double o[3], d[3];
                pixel_ray(cm, v, x + 0.5, y + 0.5, o, d);
                double t = synth_trace(sc, o, d, &obj);
                if (obj < 0) continue;
                if (npts == cpts) {
                    cpts = cpts * 2 + 256;
                    pts = cn_realloc(pts, (size_t)cpts * sizeof *pts);
                }
                SynPt *P = &pts[npts];
                memset(P, 0, sizeof *P);
                for (int k = 0; k < 3; k++) {
                    P->x[k] = o[k] + t * d[k];
                    float c = rgb[3 * ((size_t)y * cm->w + x) + k];
                    P->rgb[k] = (unsigned char)lround(clampd(c, 0, 1) * 255);
                }
                for (int w = 0; w < cm->n; w++) {
                    double u, vv;
                    if (!sees(sc, cm, w, P->x, &u, &vv)) continue;
                    SynObs *ob = &obs[w];
                    if (ob->n == ob->cap) {
                        ob->cap = ob->cap * 2 + 64;
                        ob->xy = cn_realloc(ob->xy, (size_t)ob->cap * 2 * sizeof(double));
                        ob->pid = cn_realloc(ob->pid, (size_t)ob->cap * sizeof(long long));
                    }
                    ob->xy[2 * ob->n] = u;
                    ob->xy[2 * ob->n + 1] = vv;
                    ob->pid[ob->n] = npts + 1;
                    if (P->nt == P->cap) {
                        P->cap = P->cap * 2 + 8;
                        P->timg = cn_realloc(P->timg, (size_t)P->cap * sizeof(int));
                        P->tidx = cn_realloc(P->tidx, (size_t)P->cap * sizeof(int));
                    }
                    P->timg[P->nt] = w + 1;
                    P->tidx[P->nt] = ob->n;
                    P->nt++;
                    ob->n++;
                }
                if (P->nt == 0) { free(P->timg); free(P->tidx); continue; } /* grazing: seen by none */
                npts++;
            }
    }
    char md[2048];
    cn_path_join(md, sizeof md, dir, "sparse/0");
    if (!rc) rc = cn_mkdirs(md);
    if (!rc) {
        Buf b = {0, 0, 0};
        /* images */
        put_le(&b, (uint64_t)cm->n, 8);
        Buf t = {0, 0, 0};
        putf(&t, "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
                 "#   POINTS2D[] as (X, Y, POINT3D_ID)\n# Number of images: %d\n", cm->n);
        for (int v = 0; v < cm->n; v++) {
            double R[9], tv[3], q[4];
            w2c_of(cm, v, R, tv);
            rot_to_quat(R, q);
            view_name(name, sizeof name, v);
            put_le(&b, (uint64_t)(v + 1), 4);
            for (int k = 0; k < 4; k++) put_f64(&b, q[k]);
            for (int k = 0; k < 3; k++) put_f64(&b, tv[k]);
            put_le(&b, 1, 4);
            put(&b, name, strlen(name) + 1);
            put_le(&b, (uint64_t)obs[v].n, 8);
            putf(&t, "%d %.17g %.17g %.17g %.17g %.17g %.17g %.17g 1 %s\n", v + 1, q[0], q[1], q[2], q[3], tv[0], tv[1],
                 tv[2], name);
            for (int k = 0; k < obs[v].n; k++) {
                put_f64(&b, obs[v].xy[2 * k]);
                put_f64(&b, obs[v].xy[2 * k + 1]);
                put_le(&b, (uint64_t)obs[v].pid[k], 8);
                putf(&t, "%s%.17g %.17g %lld", k ? " " : "", obs[v].xy[2 * k], obs[v].xy[2 * k + 1], obs[v].pid[k]);
            }
            putf(&t, "\n");
        }
        if (!rc) rc = write_buf(md, "images.bin", &b);
        if (!rc) rc = write_buf(md, "images.txt", &t);
        /* points3D */
        put_le(&b, (uint64_t)npts, 8);
        putf(&t, "# 3D point list with one line of data per point:\n"
                 "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n# Number of points: %d\n", npts);
        for (int p = 0; p < npts; p++) {
            const SynPt *P = &pts[p];
            put_le(&b, (uint64_t)(p + 1), 8);
            for (int k = 0; k < 3; k++) put_f64(&b, P->x[k]);
            put(&b, P->rgb, 3);
            put_f64(&b, 0.0); /* exact points: no reprojection error */
            put_le(&b, (uint64_t)P->nt, 8);
            putf(&t, "%d %.17g %.17g %.17g %d %d %d 0", p + 1, P->x[0], P->x[1], P->x[2], P->rgb[0], P->rgb[1], P->rgb[2]);
            for (int k = 0; k < P->nt; k++) {
                put_le(&b, (uint32_t)P->timg[k], 4);
                put_le(&b, (uint32_t)P->tidx[k], 4);
                putf(&t, " %d %d", P->timg[k], P->tidx[k]);
            }
            putf(&t, "\n");
        }
        if (!rc) rc = write_buf(md, "points3D.bin", &b);
        if (!rc) rc = write_buf(md, "points3D.txt", &t);
        /* cameras last: the loader finds a model by its cameras file */
        int model = cm->dist_model == CAM_DIST_OPENCV ? 4 : cm->dist_model == CAM_DIST_FISHEYE ? 5 : 1;
        double par[8] = {cm->fx, cm->fy, cm->cx, cm->cy, 0, 0, 0, 0};
        int npar = model == 1 ? 4 : 8;
        if (model == 4) { par[4] = dist_short(cm->dist[0]); par[5] = dist_short(cm->dist[1]); par[6] = dist_short(cm->dist[4]); par[7] = dist_short(cm->dist[5]); }
        if (model == 5)
            for (int k = 0; k < 4; k++) par[4 + k] = dist_short(cm->dist[k]);
        put_le(&b, 1, 8);
        put_le(&b, 1, 4);
        put_le(&b, (uint64_t)model, 4);
        put_le(&b, (uint64_t)cm->w, 8);
        put_le(&b, (uint64_t)cm->h, 8);
        for (int k = 0; k < npar; k++) put_f64(&b, par[k]);
        if (!rc) rc = write_buf(md, "cameras.bin", &b);
        putf(&b, "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                 "# Number of cameras: 1\n1 %s %d %d", dist_model_name(cm->dist_model), cm->w, cm->h);
        for (int k = 0; k < npar; k++) putf(&b, " %.17g", par[k]);
        putf(&b, "\n");
        if (!rc) rc = write_buf(md, "cameras.txt", &b);
        free(b.b);
        free(t.b);
    }
    for (int p = 0; p < npts; p++) { free(pts[p].timg); free(pts[p].tidx); }
    for (int v = 0; v < cm->n; v++) { free(obs[v].xy); free(obs[v].pid); }
    free(pts);
    free(obs);
    free(rgb);
    free(depth);
    return rc;
}

// ---------------------------------------------------------------------------
// Options and the whole dataset

const OptDef synth_opt_defs[] = {
    OPT_S(SynthOpts, out, "out", "", "output directory (required)"),
    OPT_S(SynthOpts, format, "format", "klevr", "dataset layout: klevr, blender, transforms (nerfstudio transforms.json), "
          "llff (poses_bounds.npy, images_K) or colmap (a sparse model)"),
    OPT_S(SynthOpts, rig, "rig", "", "cameras: orbit (360 degrees around the scene) or forward (forward-facing, as an LLFF "
          "capture); default forward for llff, orbit otherwise"),
    OPT_S(SynthOpts, scene, "scene", "objects", "objects (on a floor, empty background) or unbounded (plus a distant textured "
          "background sphere: opaque RGB images, aabb_scale 16; default format transforms)"),
    OPT_S(SynthOpts, distortion, "distortion", "", "OPENCV lens k1,k2,p1,p2: renders distorted images (--format transforms or colmap)"),
    OPT_S(SynthOpts, fisheye, "fisheye", "", "OPENCV_FISHEYE lens k1,k2,k3,k4: renders fisheye images (--format transforms or colmap)"),
    OPT_I(SynthOpts, size, "size", "64", 8, 4096, "image width and height in pixels (with --cameras: width, intrinsics scaled; default the file's)"),
    OPT_I(SynthOpts, views, "views", "100", 3, 100000, "number of views, split 70/10/20 % train/val/test (with --cameras: the first N frames; default all)"),
    OPT_I(SynthOpts, seed, "seed", "0", 0, 2147483647, "seed for object placement, colours, camera orbit and splits"),
    OPT_I(SynthOpts, supersample, "supersample", "3", 1, 8, "colour samples per pixel side (anti-aliasing); depth uses the centre ray"),
    OPT_S(SynthOpts, cameras, "cameras", "", "KLEVR metadata.json: render at its poses, intrinsics, split ids and scene box"),
    OPT_B(SynthOpts, quiet, "quiet", "false", "print nothing on success"),
    OPT_END,
};

void synth_opts_default(SynthOpts *o) {
    OptGroup g = {"synth", synth_opt_defs, o, NULL};
    memset(o, 0, sizeof *o);
    opt_defaults(&g, 1);
}

/* "a,b,c,d" into k[4]. */
static int parse4(const char *s, double k[4], const char *opt, const char *names) {
    char *end;
    const char *p = s;
    for (int i = 0; i < 4; i++) {
        k[i] = strtod(p, &end);
        if (end == p || !isfinite(k[i]) || fabs(k[i]) > 1e30 || (i < 3 ? *end != ',' : *end != 0))
            return cn_err(CN_EINPUT, "synth: --%s: '%s' is not %s (4 numbers separated by commas)", opt, s, names);
        p = end + 1;
    }
    return 0;
}

/* The lens of o on cm, checked as a loader would check it. */
static int synth_lens(const SynthOpts *o, SynthCams *cm, int fmt) {
    double k[4];
    const char *opt = o->distortion[0] ? "distortion" : "fisheye";
    if (!o->distortion[0] && !o->fisheye[0]) return 0;
    if (o->distortion[0] && o->fisheye[0]) return cn_err(CN_EINPUT, "synth: --distortion and --fisheye: give one lens");
    if (fmt != 2 && fmt != 4)
        return cn_err(CN_EINPUT, "synth: --%s: needs --format transforms or colmap (KLEVR, Blender and LLFF files carry no lens)", opt);
    int rc = o->distortion[0] ? parse4(o->distortion, k, opt, "k1,k2,p1,p2") : parse4(o->fisheye, k, opt, "k1,k2,k3,k4");
    if (rc) return rc;
    memset(cm->dist, 0, sizeof cm->dist);
    if (o->distortion[0]) {
        cm->dist_model = CAM_DIST_OPENCV;
        cm->dist[0] = (float)k[0]; cm->dist[1] = (float)k[1]; cm->dist[4] = (float)k[2]; cm->dist[5] = (float)k[3];
        if (k[0] == 0 && k[1] == 0 && k[2] == 0 && k[3] == 0) cm->dist_model = CAM_DIST_NONE;
    } else {
        cm->dist_model = CAM_DIST_FISHEYE;
        for (int i = 0; i < 4; i++) cm->dist[i] = (float)k[i];
    }
    /* the loaders' check, on a scene of this one camera */
    Scene s;
    Camera c;
    memset(&s, 0, sizeof s);
    memset(&c, 0, sizeof c);
    c.w = cm->w; c.h = cm->h;
    c.fx = (float)cm->fx; c.fy = (float)cm->fy; c.cx = (float)cm->cx; c.cy = (float)cm->cy;
    c.dist_model = cm->dist_model;
    memcpy(c.dist, cm->dist, sizeof c.dist);
    snprintf(c.file, sizeof c.file, "synth: --%s", opt);
    snprintf(s.format, sizeof s.format, "transforms");
    s.ncam = 1;
    s.cams = &c;
    s.pixel_offset = 1;
    return dist_check_scene(&s);
}

int synth_generate(const SynthOpts *o) {
    if (!o->out[0]) return cn_err(CN_EINPUT, "synth: --out: an output directory is required");
    static const char *const fmts[5] = {"klevr", "blender", "transforms", "llff", "colmap"};
    int fmt = -1;
    for (int k = 0; k < 5; k++)
        if (!strcmp(o->format, fmts[k])) fmt = k;
    if (fmt < 0) return cn_err(CN_EINPUT, "synth: --format: '%s' is not klevr, blender, transforms, llff or colmap", o->format);
    int blender = fmt == 1, transforms = fmt == 2, llff = fmt == 3, colmap = fmt == 4;
    double t0 = cn_now();
    int unbounded = !strcmp(o->scene, "unbounded");
    if (!unbounded && strcmp(o->scene, "objects"))
        return cn_err(CN_EINPUT, "synth: --scene: '%s' is not objects or unbounded", o->scene);
    if (unbounded && fmt < 2)
        return cn_err(CN_EINPUT, "synth: --scene unbounded: needs --format transforms, llff or colmap (KLEVR and Blender "
                      "scenes are bounded)");
    int forward = llff;
    if (o->rig[0] && strcmp(o->rig, "orbit") && strcmp(o->rig, "forward"))
        return cn_err(CN_EINPUT, "synth: --rig: '%s' is not orbit or forward", o->rig);
    if (o->rig[0]) forward = !strcmp(o->rig, "forward");
    if (llff && !forward)
        return cn_err(CN_EINPUT, "synth: --rig orbit: an LLFF scene is forward-facing (load_llff recentres on the average "
                      "pose): use --rig forward or another --format");
    if (o->cameras[0] && (o->rig[0] || llff || colmap))
        return cn_err(CN_EINPUT, "synth: --cameras: takes the file's poses; not with --rig or --format %s", o->format);
    SynthScene sc;
    SynthCams cm;
    if (unbounded) synth_scene_unbounded(&sc, (uint32_t)o->seed);
    else synth_scene_default(&sc, (uint32_t)o->seed);
    int rc;
    if (o->cameras[0]) {
        rc = synth_cameras_klevr(&cm, o->cameras, o->size, o->views);
        if (!rc) synth_scene_fit(&sc, cm.box_min, cm.box_max);
    } else if (forward) {
        rc = synth_cameras_forward(&cm, &sc, o->size, o->views, (uint32_t)o->seed);
    } else {
        rc = synth_cameras_orbit(&cm, &sc, o->size, o->views, (uint32_t)o->seed);
    }
    if (rc) return rc;
    if (colmap) cams_split_every(&cm, 8); /* the COLMAP loader's split: every 8th image by name */
    if ((rc = synth_lens(o, &cm, fmt)) != 0) goto done;
    for (int s = 0; s < NSPLIT; s += 2)
        if (cm.nsplit[s] == 0) {
            rc = cn_err(CN_EINPUT, "synth: --views %d: no %s frame among the first %d of %s", o->views,
                        split_names[s], cm.n, o->cameras);
            goto done;
        }
    char sub[2048];
    if ((rc = cn_mkdirs(o->out)) != 0) goto done;
    for (int s = 0; blender && s < NSPLIT; s++)
        if ((rc = cn_mkdirs(cn_path_join(sub, sizeof sub, o->out, split_names[s]))) != 0) goto done;
    if ((transforms || llff || colmap) && (rc = cn_mkdirs(cn_path_join(sub, sizeof sub, o->out, "images"))) != 0) goto done;
    if ((llff || colmap) && (rc = cn_mkdirs(cn_path_join(sub, sizeof sub, o->out, "depth"))) != 0) goto done;
    /* metadata last: a directory with its metadata is complete */
    if (llff) rc = write_llff(&sc, &cm, o->out, o->supersample);
    else if (colmap) rc = write_colmap(&sc, &cm, o->out, o->supersample);
    else if ((rc = write_views(&sc, &cm, o->out, fmt, o->supersample, unbounded)) == 0)
        rc = blender ? write_blender_meta(&cm, o->out) : transforms ? write_transforms_meta(&cm, o->out, unbounded)
                                                                     : write_klevr_meta(&sc, &cm, o->out, (uint32_t)o->seed);
    if (!rc && !o->quiet) {
        char lens[200] = "";
        if (cm.dist_model != CAM_DIST_NONE) {
            char d[160];
            snprintf(lens, sizeof lens, ", lens %s", dist_describe(cm.dist_model, cm.dist, d, sizeof d));
        }
        printf("synth: %d views (%d train, %d val, %d test) of %dx%d, %s format%s%s, in %s (%.2f s)\n", cm.n,
               cm.nsplit[0], cm.nsplit[1], cm.nsplit[2], cm.w, cm.h, o->format, unbounded ? ", unbounded scene" : "",
               lens, o->out, cn_now() - t0);
    }
done:
    synth_cameras_free(&cm);
    return rc;
}

// ---------------------------------------------------------------------------
// The cached default scene

static int rm_entry(const char *path, const struct stat *st, int flag, struct FTW *ftw) {
    (void)st; (void)flag; (void)ftw;
    return remove(path);
}

static void rm_tree(const char *path) {
    if (cn_is_dir(path)) (void)nftw(path, rm_entry, 16, FTW_DEPTH | FTW_PHYS);
}

int synth_default_scene(char *dir, size_t n) {
    char base[1536], path[2048], meta[2100], tmp[2100];
    const char *xdg = getenv("XDG_CACHE_HOME"), *home = getenv("HOME");
    if (xdg && xdg[0]) snprintf(base, sizeof base, "%s/clnerf", xdg);
    else if (home && home[0]) snprintf(base, sizeof base, "%s/.cache/clnerf", home);
    else snprintf(base, sizeof base, "/tmp/clnerf-cache");
    snprintf(path, sizeof path, "%s/%s-klevr-64px-100v-s0", base, SYNTH_VERSION);
    snprintf(meta, sizeof meta, "%s/metadata.json", path);
    if ((size_t)snprintf(dir, n, "%s", path) >= n) return cn_err(CN_ERUNTIME, "synth: cache path %s is too long", path);
    if (cn_file_exists(meta)) return 0;
    int rc = cn_mkdirs(base);
    if (rc) return rc;
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld", path, (long)getpid());
    rm_tree(tmp);
    SynthOpts o;
    synth_opts_default(&o);
    size_t len = strlen(tmp);
    if (len >= sizeof o.out) return cn_err(CN_ERUNTIME, "synth: cache path %s is too long", tmp);
    memcpy(o.out, tmp, len + 1);
    o.quiet = 1;
    double t0 = cn_now();
    if ((rc = synth_generate(&o)) != 0) { rm_tree(tmp); return rc; }
    if (rename(tmp, path) != 0) {
        int e = errno;
        rm_tree(tmp);
        /* another process finished first: use its copy */
        if (!cn_file_exists(meta)) return cn_err(CN_ERUNTIME, "synth: cannot move %s to %s: %s", tmp, path, strerror(e));
    } else {
        fprintf(stderr, "clnerf: generated the built-in scene in %s (%.1f s)\n", path, cn_now() - t0);
    }
    return 0;
}
