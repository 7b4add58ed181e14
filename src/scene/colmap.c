/* colmap.c - the COLMAP sparse-model loader: cameras, images and points3D, binary
 * (.bin, little-endian, as colmap doc/format.rst and scripts/python/read_write_model.py)
 * or text (.txt); .bin wins when the model folder holds cameras.bin.
 * - Model folder: DIR/sparse/0, DIR/colmap/sparse/0 or DIR/sparse (colmap_model_dir);
 *   images in DIR/images/NAME (--downscale area-filters them in scene_finish).
 * - Camera models SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV,
 *   OPENCV_FISHEYE (ids 0..5), one camera per image by its CAMERA_ID. The lens goes to
 *   Camera.dist_model/dist: SIMPLE_RADIAL (k) and RADIAL (k1 k2) as OPENCV k1 k2,
 *   OPENCV (k1 k2 p1 p2) as is, all of them CAM_DIST_NONE when the coefficients are 0;
 *   OPENCV_FISHEYE (k1 k2 k3 k4) is CAM_DIST_FISHEYE even with k = 0 (rays undistort:
 *   kernels/rays.cl; scene_finish checks the inverse over the image).
 * - Pose: COLMAP's world-to-camera (Hamilton qw qx qy qz, t), so c2w = inv([R|t]) with
 *   columns 1 and 2 negated (OpenCV -> OpenGL axes). The world is not normalised.
 *   Pixel centres at +0.5, camera-z = 1 directions, no ray box.
 * - Bounds: per image, the camera-z depths of the 3D points it sees (tracks in
 *   points3D, and its own 2D points' POINT3D_IDs), in front of it:
 *   near = max(0.9 * 1st percentile, 1e-3 * the scene box diagonal), far = 1.1 * 99th
 *   percentile (numpy's linear percentile); an image that sees no point gets those
 *   of all images' depths pooled (and when no image sees any, every point in front
 *   of each camera is used). Scene box: the 1st..99th percentile box of the points
 *   per axis, 10% larger per axis.
 * - Splits: images sorted by NAME; index % test_every == 0 to test, the rest to train.
 * Bad input (truncated or oversized records, unknown models, dangling ids, bad
 * quaternions, malformed lines) is CN_EINPUT naming the file and the record or line;
 * a missing image is scene_finish's "PATH: image file not found". */
#include "colmap.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"
#include "scene.h"
#include "scene_int.h"

// --- camera models ---------------------------------------------------------------------
typedef struct {
    const char *name;
    int np;        /* parameter count */
    int supported; /* 1: ids 0..5 */
    int single_f;  /* f cx cy ... (fx = fy = f) */
    int dist0;     /* index of the first distortion parameter (np: none) */
    int fisheye;   /* not a pinhole projection even without distortion */
} CmModel;

static const CmModel models[] = {
    {"SIMPLE_PINHOLE", 3, 1, 1, 3, 0},
    {"PINHOLE", 4, 1, 0, 4, 0},
    {"SIMPLE_RADIAL", 4, 1, 1, 3, 0},
    {"RADIAL", 5, 1, 1, 3, 0},
    {"OPENCV", 8, 1, 0, 4, 0},
    {"OPENCV_FISHEYE", 8, 1, 0, 4, 1},
    {"FULL_OPENCV", 12, 0, 0, 4, 0},
    {"FOV", 5, 0, 0, 4, 0},
    {"SIMPLE_RADIAL_FISHEYE", 4, 0, 1, 3, 1},
    {"RADIAL_FISHEYE", 5, 0, 1, 3, 1},
    {"THIN_PRISM_FISHEYE", 12, 0, 0, 4, 1},
    {"RAD_TAN_THIN_PRISM_FISHEYE", 16, 0, 0, 4, 1},
};
#define NMODELS ((int)(sizeof models / sizeof *models))
#define MAXPARAMS 16
#define SUPPORTED "SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV, OPENCV_FISHEYE"

// --- the model in memory ---------------------------------------------------------------
typedef struct {
    int64_t id;
    int model, w, h;
    double p[MAXPARAMS];
} CmCam;

typedef struct {
    int64_t id, cam;
    double q[4], t[3];
    char *name;
    int64_t *p3d; /* the POINT3D_IDs of its 2D points (valid ones only) */
    size_t np3d;
    char where[40]; /* "line 12" / "image record 3" */
} CmImg;

typedef struct {
    int64_t id;
    double x[3];
    unsigned char rgb[3];
} CmPt;

typedef struct {
    int64_t img;
    size_t pt; /* index into pts (resolved after sorting), first the id */
    int64_t pid;
} CmObs;

typedef struct {
    CmCam *cams;
    size_t ncam;
    CmImg *imgs;
    size_t nimg;
    CmPt *pts;
    size_t npts;
    CmObs *obs;
    size_t nobs;
    char fcam[2080], fimg[2080], fpts[2080]; /* the three files */
} Model;

static void model_free(Model *m) {
    for (size_t i = 0; i < m->nimg; i++) {
        free(m->imgs[i].name);
        free(m->imgs[i].p3d);
    }
    free(m->cams);
    free(m->imgs);
    free(m->pts);
    free(m->obs);
}

static void *grow(void *p, size_t *cap, size_t need, size_t sz) {
    if (need <= *cap) return p;
    size_t c = *cap ? *cap : 16;
    while (c < need) c *= 2;
    *cap = c;
    return cn_realloc(p, c * sz);
}

/* Pinhole intrinsics and size checks shared by both formats. */
static int check_cam(const CmCam *c, const char *file, const char *ctx) {
    const CmModel *md = &models[c->model];
    for (int k = 0; k < md->np; k++)
        if (!isfinite(c->p[k])) return cn_err(CN_EINPUT, "%s: %s: PARAMS[%d] is not finite", file, ctx, k);
    double fx = c->p[0], fy = md->single_f ? c->p[0] : c->p[1];
    if (!(fx > 0) || !(fy > 0))
        return cn_err(CN_EINPUT, "%s: %s: focal length %g %g must be positive", file, ctx, fx, fy);
    if (fabs(fx) > 1e30 || fabs(fy) > 1e30 || fabs(c->p[md->single_f ? 1 : 2]) > 1e30 ||
        fabs(c->p[md->single_f ? 2 : 3]) > 1e30)
        return cn_err(CN_EINPUT, "%s: %s: intrinsics are beyond single precision", file, ctx);
    return 0;
}

static int model_by_id(int64_t id, const char *file, const char *ctx) {
    if (id < 0 || id >= NMODELS)
        return -cn_err(CN_EINPUT, "%s: %s: unknown camera MODEL_ID %lld (supported: 0..5 = " SUPPORTED ")",
                       file, ctx, (long long)id);
    if (!models[id].supported)
        return -cn_err(CN_EINPUT, "%s: %s: camera model %s (MODEL_ID %lld) is not supported (" SUPPORTED ")",
                       file, ctx, models[id].name, (long long)id);
    return (int)id;
}

static int size_ok(int64_t w, int64_t h, const char *file, const char *ctx) {
    if (w < 1 || h < 1 || w > 16384 || h > 16384)
        return cn_err(CN_EINPUT, "%s: %s: WIDTH x HEIGHT %lld x %lld is not an image size in 1..16384", file, ctx,
                      (long long)w, (long long)h);
    return 0;
}

// --- binary reading ----------------------------------------------------------------------
typedef struct {
    const unsigned char *b;
    size_t n, at;
    const char *file;
} Bin;

static int bin_need(const Bin *r, size_t k, const char *ctx) {
    if (r->n - r->at < k)
        return cn_err(CN_EINPUT, "%s: %s: file truncated (%zu bytes needed at offset %zu, the file has %zu)",
                      r->file, ctx, k, r->at, r->n);
    return 0;
}

static uint64_t get_u64(Bin *r) {
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = v << 8 | r->b[r->at + i];
    r->at += 8;
    return v;
}
static uint32_t get_u32(Bin *r) {
    uint32_t v = 0;
    for (int i = 3; i >= 0; i--) v = v << 8 | r->b[r->at + i];
    r->at += 4;
    return v;
}
static int32_t get_i32(Bin *r) {
    uint32_t u = get_u32(r);
    int32_t v;
    memcpy(&v, &u, sizeof v);
    return v;
}
static int64_t get_i64(Bin *r) {
    uint64_t u = get_u64(r);
    int64_t v;
    memcpy(&v, &u, sizeof v);
    return v;
}
static double get_f64(Bin *r) {
    uint64_t u = get_u64(r);
    double v;
    memcpy(&v, &u, sizeof v);
    return v;
}

/* A record count, checked against the bytes left (min_each bytes per record at least). */
static int bin_count(Bin *r, size_t min_each, const char *what, const char *ctx, uint64_t *count) {
    int rc = bin_need(r, 8, ctx);
    if (rc) return rc;
    uint64_t c = get_u64(r);
    if (c > (r->n - r->at) / min_each)
        return cn_err(CN_EINPUT,
                      "%s: %s: %llu %s cannot fit in the remaining %zu bytes (%zu bytes each at least): truncated "
                      "or corrupt",
                      r->file, ctx, (unsigned long long)c, what, r->n - r->at, min_each);
    *count = c;
    return 0;
}

static int bin_end(const Bin *r) {
    if (r->at != r->n)
        return cn_err(CN_EINPUT, "%s: %zu unexpected bytes after the last record (offset %zu)", r->file,
                      r->n - r->at, r->at);
    return 0;
}

static int read_cameras_bin(Model *m, Bin *r) {
    uint64_t n;
    int rc = bin_count(r, 24 + 3 * 8, "cameras", "header (num_cameras)", &n);
    if (rc) return rc;
    m->cams = cn_calloc(n + 1, sizeof(CmCam));
    for (uint64_t i = 0; i < n; i++) {
        char ctx[96];
        snprintf(ctx, sizeof ctx, "camera record %llu of %llu", (unsigned long long)i, (unsigned long long)n);
        if ((rc = bin_need(r, 24, ctx))) return rc;
        CmCam *c = &m->cams[m->ncam];
        c->id = get_u32(r);
        int64_t mid = get_i32(r);
        uint64_t w = get_u64(r), h = get_u64(r);
        snprintf(ctx, sizeof ctx, "camera record %llu (CAMERA_ID %lld)", (unsigned long long)i, (long long)c->id);
        int md = model_by_id(mid, r->file, ctx);
        if (md < 0) return -md;
        c->model = md;
        if (w > 16384 || h > 16384 || w < 1 || h < 1)
            return cn_err(CN_EINPUT, "%s: %s: WIDTH x HEIGHT %llu x %llu is not an image size in 1..16384", r->file,
                          ctx, (unsigned long long)w, (unsigned long long)h);
        c->w = (int)w;
        c->h = (int)h;
        if ((rc = bin_need(r, (size_t)models[md].np * 8, ctx))) return rc;
        for (int k = 0; k < models[md].np; k++) c->p[k] = get_f64(r);
        if ((rc = check_cam(c, r->file, ctx))) return rc;
        m->ncam++;
    }
    return bin_end(r);
}

static int check_name(const char *name, size_t len, const char *file, const char *ctx) {
    if (len == 0) return cn_err(CN_EINPUT, "%s: %s: NAME is empty", file, ctx);
    if (len > 900) return cn_err(CN_EINPUT, "%s: %s: NAME is %zu characters long (900 at most)", file, ctx, len);
    (void)name;
    return 0;
}

static int read_images_bin(Model *m, Bin *r) {
    uint64_t n;
    int rc = bin_count(r, 64 + 1 + 8, "images", "header (num_reg_images)", &n);
    if (rc) return rc;
    m->imgs = cn_calloc(n + 1, sizeof(CmImg));
    for (uint64_t i = 0; i < n; i++) {
        char ctx[96];
        snprintf(ctx, sizeof ctx, "image record %llu of %llu", (unsigned long long)i, (unsigned long long)n);
        if ((rc = bin_need(r, 64, ctx))) return rc;
        CmImg *im = &m->imgs[m->nimg++];
        snprintf(im->where, sizeof im->where, "image record %llu", (unsigned long long)i);
        im->id = get_u32(r);
        for (int k = 0; k < 4; k++) im->q[k] = get_f64(r);
        for (int k = 0; k < 3; k++) im->t[k] = get_f64(r);
        im->cam = get_u32(r);
        snprintf(ctx, sizeof ctx, "image record %llu (IMAGE_ID %lld)", (unsigned long long)i, (long long)im->id);
        const unsigned char *z = memchr(r->b + r->at, 0, r->n - r->at);
        if (!z)
            return cn_err(CN_EINPUT, "%s: %s: NAME: file truncated (no terminating NUL byte after offset %zu)",
                          r->file, ctx, r->at);
        size_t len = (size_t)(z - (r->b + r->at));
        if ((rc = check_name((const char *)r->b + r->at, len, r->file, ctx))) return rc;
        im->name = cn_malloc(len + 1);
        memcpy(im->name, r->b + r->at, len + 1);
        r->at += len + 1;
        uint64_t np;
        if ((rc = bin_count(r, 24, "points2D", ctx, &np))) return rc;
        im->p3d = cn_malloc(sizeof(int64_t) * (np + 1));
        for (uint64_t k = 0; k < np; k++) {
            r->at += 16; /* x, y (the count check covered the bytes) */
            int64_t id = get_i64(r);
            if (id >= 0) im->p3d[im->np3d++] = id;
        }
    }
    return bin_end(r);
}

static int read_points_bin(Model *m, Bin *r) {
    uint64_t n;
    int rc = bin_count(r, 43 + 8, "points", "header (num_points)", &n);
    if (rc) return rc;
    m->pts = cn_calloc(n + 1, sizeof(CmPt));
    size_t cap = 0;
    for (uint64_t i = 0; i < n; i++) {
        char ctx[96];
        snprintf(ctx, sizeof ctx, "point record %llu of %llu", (unsigned long long)i, (unsigned long long)n);
        if ((rc = bin_need(r, 43, ctx))) return rc;
        CmPt *p = &m->pts[m->npts];
        uint64_t id = get_u64(r);
        for (int k = 0; k < 3; k++) p->x[k] = get_f64(r);
        for (int k = 0; k < 3; k++) p->rgb[k] = r->b[r->at++];
        r->at += 8; /* error */
        snprintf(ctx, sizeof ctx, "point record %llu (POINT3D_ID %llu)", (unsigned long long)i,
                 (unsigned long long)id);
        if (id > (uint64_t)INT64_MAX) return cn_err(CN_EINPUT, "%s: %s: POINT3D_ID is out of range", r->file, ctx);
        p->id = (int64_t)id;
        for (int k = 0; k < 3; k++)
            if (!isfinite(p->x[k]) || fabs(p->x[k]) > 1e30)
                return cn_err(CN_EINPUT, "%s: %s: XYZ[%d] %g is not a finite coordinate", r->file, ctx, k, p->x[k]);
        uint64_t nt;
        if ((rc = bin_count(r, 8, "track elements", ctx, &nt))) return rc;
        m->obs = grow(m->obs, &cap, m->nobs + nt + 1, sizeof(CmObs));
        for (uint64_t k = 0; k < nt; k++) {
            CmObs *ob = &m->obs[m->nobs++];
            ob->img = get_u32(r);
            (void)get_u32(r); /* POINT2D_IDX */
            ob->pid = p->id;
        }
        m->npts++;
    }
    return bin_end(r);
}

// --- text reading --------------------------------------------------------------------------
typedef struct {
    char *p; /* the rest of the buffer */
    int line;
    const char *file;
} Txt;

/* The next line (NUL-terminated in place, '\r' stripped), or NULL at the end. */
static char *next_line(Txt *t) {
    if (!*t->p) return NULL;
    char *s = t->p, *e = strchr(s, '\n');
    if (e) {
        *e = 0;
        t->p = e + 1;
    } else
        t->p = s + strlen(s);
    size_t n = strlen(s);
    if (n && s[n - 1] == '\r') s[n - 1] = 0;
    t->line++;
    return s;
}

static char *skip_ws(char *s) {
    while (*s == ' ' || *s == '\t') s++;
    return s;
}

/* Next whitespace-separated token (NUL-terminated in place) or NULL. */
static char *tok(char **s) {
    char *a = skip_ws(*s);
    if (!*a) { *s = a; return NULL; }
    char *b = a;
    while (*b && *b != ' ' && *b != '\t') b++;
    if (*b) *b++ = 0;
    *s = b;
    return a;
}

static int t_f64(Txt *t, char **s, const char *field, double *v) {
    char *a = tok(s), *end;
    if (!a) return cn_err(CN_EINPUT, "%s: line %d: %s: missing", t->file, t->line, field);
    *v = strtod(a, &end);
    if (end == a || *end)
        return cn_err(CN_EINPUT, "%s: line %d: %s: expected a number, got '%.40s'", t->file, t->line, field, a);
    return 0;
}

static int t_int(Txt *t, char **s, const char *field, long long lo, long long hi, int64_t *v) {
    char *a = tok(s), *end;
    if (!a) return cn_err(CN_EINPUT, "%s: line %d: %s: missing", t->file, t->line, field);
    errno = 0;
    long long x = strtoll(a, &end, 10);
    if (end == a || *end)
        return cn_err(CN_EINPUT, "%s: line %d: %s: expected an integer, got '%.40s'", t->file, t->line, field, a);
    if (errno || x < lo || x > hi)
        return cn_err(CN_EINPUT, "%s: line %d: %s: %.40s is outside %lld..%lld", t->file, t->line, field, a, lo, hi);
    *v = x;
    return 0;
}

static int t_end(Txt *t, char **s, const char *what) {
    char *a = tok(s);
    if (a) return cn_err(CN_EINPUT, "%s: line %d: unexpected '%.40s' after %s", t->file, t->line, a, what);
    return 0;
}

/* A data line: not empty, not a comment. */
static int is_data(const char *s) {
    s = skip_ws((char *)s);
    return *s && *s != '#';
}

#define ID32 4294967295LL

static int read_cameras_txt(Model *m, Txt *t) {
    size_t cap = 0;
    char *ln;
    while ((ln = next_line(t)) != NULL) {
        if (!is_data(ln)) continue;
        m->cams = grow(m->cams, &cap, m->ncam + 1, sizeof(CmCam));
        CmCam *c = &m->cams[m->ncam];
        memset(c, 0, sizeof *c);
        int64_t w, h;
        int rc = t_int(t, &ln, "CAMERA_ID", 0, ID32, &c->id);
        if (rc) return rc;
        char *mn = tok(&ln), ctx[64];
        if (!mn) return cn_err(CN_EINPUT, "%s: line %d: MODEL: missing", t->file, t->line);
        snprintf(ctx, sizeof ctx, "line %d", t->line);
        int md = -1;
        for (int k = 0; k < NMODELS; k++)
            if (!strcmp(mn, models[k].name)) md = k;
        if (md < 0) {
            char *end;
            long v = strtol(mn, &end, 10); /* a model id in place of the name */
            if (end != mn && !*end && v >= 0 && v < NMODELS) md = (int)v;
        }
        if (md < 0)
            return cn_err(CN_EINPUT, "%s: line %d: MODEL: unknown camera model '%.40s' (supported: " SUPPORTED ")",
                          t->file, t->line, mn);
        if ((md = model_by_id(md, t->file, ctx)) < 0) return -md;
        c->model = md;
        if ((rc = t_int(t, &ln, "WIDTH", 0, LLONG_MAX, &w)) || (rc = t_int(t, &ln, "HEIGHT", 0, LLONG_MAX, &h)))
            return rc;
        if ((rc = size_ok(w, h, t->file, ctx))) return rc;
        c->w = (int)w;
        c->h = (int)h;
        for (int k = 0; k < models[md].np; k++) {
            char f[48];
            snprintf(f, sizeof f, "PARAMS[%d] (%s has %d)", k, models[md].name, models[md].np);
            if ((rc = t_f64(t, &ln, f, &c->p[k]))) return rc;
        }
        char what[64];
        snprintf(what, sizeof what, "the %d PARAMS of %s", models[md].np, models[md].name);
        if ((rc = t_end(t, &ln, what)) || (rc = check_cam(c, t->file, ctx))) return rc;
        m->ncam++;
    }
    return 0;
}

static int read_images_txt(Model *m, Txt *t) {
    size_t cap = 0;
    char *ln;
    static const char *const qt[7] = {"QW", "QX", "QY", "QZ", "TX", "TY", "TZ"};
    while ((ln = next_line(t)) != NULL) {
        if (!is_data(ln)) continue;
        m->imgs = grow(m->imgs, &cap, m->nimg + 1, sizeof(CmImg));
        CmImg *im = &m->imgs[m->nimg++];
        memset(im, 0, sizeof *im);
        snprintf(im->where, sizeof im->where, "line %d", t->line);
        int rc = t_int(t, &ln, "IMAGE_ID", 0, ID32, &im->id);
        for (int k = 0; !rc && k < 7; k++) rc = t_f64(t, &ln, qt[k], k < 4 ? &im->q[k] : &im->t[k - 4]);
        if (!rc) rc = t_int(t, &ln, "CAMERA_ID", 0, ID32, &im->cam);
        if (rc) return rc;
        /* NAME: the rest of the line (names may hold spaces), trimmed */
        char *nm = skip_ws(ln), ctx[64];
        size_t len = strlen(nm);
        while (len && (nm[len - 1] == ' ' || nm[len - 1] == '\t')) nm[--len] = 0;
        snprintf(ctx, sizeof ctx, "line %d", t->line);
        if ((rc = check_name(nm, len, t->file, ctx))) return rc;
        im->name = cn_strdup(nm);
        /* the POINTS2D line follows (empty when the image has none) */
        char *pl = next_line(t);
        if (!pl) break;
        size_t pcap = 0;
        for (;;) {
            double xy;
            int64_t id;
            char *a = skip_ws(pl);
            if (!*a) break;
            if ((rc = t_f64(t, &pl, "POINTS2D X", &xy)) || (rc = t_f64(t, &pl, "POINTS2D Y", &xy)) ||
                (rc = t_int(t, &pl, "POINTS2D POINT3D_ID", LLONG_MIN, LLONG_MAX, &id)))
                return rc;
            if (id >= 0) {
                im->p3d = grow(im->p3d, &pcap, im->np3d + 1, sizeof(int64_t));
                im->p3d[im->np3d++] = id;
            }
        }
    }
    return 0;
}

static int read_points_txt(Model *m, Txt *t) {
    size_t cap = 0, ocap = 0;
    char *ln;
    static const char *const f[7] = {"X", "Y", "Z", "R", "G", "B", "ERROR"};
    while ((ln = next_line(t)) != NULL) {
        if (!is_data(ln)) continue;
        m->pts = grow(m->pts, &cap, m->npts + 1, sizeof(CmPt));
        CmPt *p = &m->pts[m->npts];
        int rc = t_int(t, &ln, "POINT3D_ID", 0, LLONG_MAX, &p->id);
        for (int k = 0; !rc && k < 7; k++) {
            double v;
            rc = t_f64(t, &ln, f[k], &v);
            if (!rc && k < 3) {
                if (!isfinite(v) || fabs(v) > 1e30)
                    return cn_err(CN_EINPUT, "%s: line %d: %s: %g is not a finite coordinate", t->file, t->line,
                                  f[k], v);
                p->x[k] = v;
            } else if (!rc && k < 6) {
                if (!(v >= 0 && v <= 255))
                    return cn_err(CN_EINPUT, "%s: line %d: %s: %g is not a colour in 0..255", t->file, t->line, f[k], v);
                p->rgb[k - 3] = (unsigned char)v;
            }
        }
        if (rc) return rc;
        for (;;) {
            int64_t img, idx;
            char *a = skip_ws(ln);
            if (!*a) break;
            if ((rc = t_int(t, &ln, "TRACK IMAGE_ID", 0, ID32, &img)) ||
                (rc = t_int(t, &ln, "TRACK POINT2D_IDX", 0, ID32, &idx)))
                return rc;
            m->obs = grow(m->obs, &ocap, m->nobs + 1, sizeof(CmObs));
            m->obs[m->nobs].img = img;
            m->obs[m->nobs++].pid = p->id;
        }
        m->npts++;
    }
    return 0;
}

// --- reading a model ---------------------------------------------------------------------------
typedef int (*BinFn)(Model *, Bin *);
typedef int (*TxtFn)(Model *, Txt *);

static int read_one(Model *m, const char *path, int bin, BinFn bf, TxtFn tf) {
    size_t len = 0;
    char *buf = cn_read_file(path, &len);
    if (!buf) return CN_EINPUT;
    int rc;
    if (bin) {
        Bin r = {(const unsigned char *)buf, len, 0, path};
        rc = bf(m, &r);
    } else {
        const char *z = memchr(buf, 0, len);
        if (z) {
            int line = 1;
            for (const char *q = buf; q < z; q++) line += *q == '\n';
            rc = cn_err(CN_EINPUT, "%s: line %d: a NUL byte: not a text file", path, line);
        } else {
            buf[len] = 0;
            Txt t = {buf, 0, path};
            rc = tf(m, &t);
        }
    }
    free(buf);
    return rc;
}

static int read_model(Model *m, const char *md) {
    char p[2048];
    int bin = cn_file_exists(cn_path_join(p, sizeof p, md, "cameras.bin"));
    const char *ext = bin ? ".bin" : ".txt";
    snprintf(m->fcam, sizeof m->fcam, "%s/cameras%s", md, ext);
    snprintf(m->fimg, sizeof m->fimg, "%s/images%s", md, ext);
    snprintf(m->fpts, sizeof m->fpts, "%s/points3D%s", md, ext);
    int rc = read_one(m, m->fcam, bin, read_cameras_bin, read_cameras_txt);
    if (!rc) rc = read_one(m, m->fimg, bin, read_images_bin, read_images_txt);
    if (!rc) rc = read_one(m, m->fpts, bin, read_points_bin, read_points_txt);
    return rc;
}

// --- ids, poses ------------------------------------------------------------------------------------
static int cmp_cam(const void *a, const void *b) {
    int64_t x = ((const CmCam *)a)->id, y = ((const CmCam *)b)->id;
    return (x > y) - (x < y);
}
static int cmp_img_id(const void *a, const void *b) {
    int64_t x = ((const CmImg *)a)->id, y = ((const CmImg *)b)->id;
    return (x > y) - (x < y);
}
static int cmp_img_name(const void *a, const void *b) {
    return strcmp(((const CmImg *)a)->name, ((const CmImg *)b)->name);
}
static int cmp_pt(const void *a, const void *b) {
    int64_t x = ((const CmPt *)a)->id, y = ((const CmPt *)b)->id;
    return (x > y) - (x < y);
}
static int cmp_obs(const void *a, const void *b) {
    int64_t x = ((const CmObs *)a)->img, y = ((const CmObs *)b)->img;
    return (x > y) - (x < y);
}

/* qsort, but never with a NULL base (an empty list: undefined behaviour). */
static void sort(void *p, size_t n, size_t sz, int (*cmp)(const void *, const void *)) {
    if (n > 1) qsort(p, n, sz, cmp);
}

static const CmCam *find_cam(const Model *m, int64_t id) {
    CmCam key;
    key.id = id;
    return m->ncam ? bsearch(&key, m->cams, m->ncam, sizeof(CmCam), cmp_cam) : NULL;
}

/* Index of point id in the sorted pts, or -1. */
static long find_pt(const Model *m, int64_t id) {
    size_t lo = 0, hi = m->npts;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (m->pts[mid].id < id) lo = mid + 1;
        else hi = mid;
    }
    return lo < m->npts && m->pts[lo].id == id ? (long)lo : -1;
}

static int sort_and_check_ids(Model *m) {
    sort(m->cams, m->ncam, sizeof(CmCam), cmp_cam);
    for (size_t i = 1; i < m->ncam; i++)
        if (m->cams[i].id == m->cams[i - 1].id)
            return cn_err(CN_EINPUT, "%s: CAMERA_ID %lld appears twice", m->fcam, (long long)m->cams[i].id);
    sort(m->imgs, m->nimg, sizeof(CmImg), cmp_img_id);
    for (size_t i = 1; i < m->nimg; i++)
        if (m->imgs[i].id == m->imgs[i - 1].id)
            return cn_err(CN_EINPUT, "%s: %s: IMAGE_ID %lld appears twice", m->fimg, m->imgs[i].where,
                          (long long)m->imgs[i].id);
    sort(m->imgs, m->nimg, sizeof(CmImg), cmp_img_name);
    for (size_t i = 1; i < m->nimg; i++)
        if (!strcmp(m->imgs[i].name, m->imgs[i - 1].name))
            return cn_err(CN_EINPUT, "%s: %s: NAME '%s' appears twice", m->fimg, m->imgs[i].where, m->imgs[i].name);
    sort(m->pts, m->npts, sizeof(CmPt), cmp_pt);
    for (size_t i = 1; i < m->npts; i++)
        if (m->pts[i].id == m->pts[i - 1].id)
            return cn_err(CN_EINPUT, "%s: POINT3D_ID %lld appears twice", m->fpts, (long long)m->pts[i].id);
    for (size_t i = 0; i < m->nobs; i++) {
        long k = find_pt(m, m->obs[i].pid);
        m->obs[i].pt = (size_t)(k < 0 ? 0 : k); /* always found: pid is its own point's */
    }
    sort(m->obs, m->nobs, sizeof(CmObs), cmp_obs);
    return 0;
}

/* World-to-camera rotation R (row-major) of COLMAP's unit Hamilton quaternion (w, x, y, z),
 * the quaternion checked and normalised first. */
static int img_rotation(CmImg *im, const char *file, double R[9]) {
    for (int k = 0; k < 4; k++)
        if (!isfinite(im->q[k]))
            return cn_err(CN_EINPUT, "%s: %s (IMAGE_ID %lld): Q%c is not finite", file, im->where, (long long)im->id,
                          "WXYZ"[k]);
    for (int k = 0; k < 3; k++)
        if (!isfinite(im->t[k]) || fabs(im->t[k]) > 1e30)
            return cn_err(CN_EINPUT, "%s: %s (IMAGE_ID %lld): T%c %g is not a finite translation", file, im->where,
                          (long long)im->id, "XYZ"[k], im->t[k]);
    double *q = im->q, n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(fabs(n - 1) <= 1e-3))
        return cn_err(CN_EINPUT, "%s: %s (IMAGE_ID %lld): QW QX QY QZ: not a unit quaternion (norm %.6g)", file,
                      im->where, (long long)im->id, n);
    for (int k = 0; k < 4; k++) q[k] /= n;
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double M[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                   2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                   2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
    memcpy(R, M, sizeof M);
    return 0;
}

/* c2w (OpenGL axes) = inv([R|t]) with columns 1 and 2 negated. */
static void colmap_c2w(const double R[9], const double t[3], double c2w[16]) {
    static const double sgn[3] = {1, -1, -1};
    for (int r = 0; r < 3; r++) {
        double c = 0;
        for (int k = 0; k < 3; k++) {
            c2w[r * 4 + k] = R[k * 3 + r] * sgn[k];
            c -= R[k * 3 + r] * t[k];
        }
        c2w[r * 4 + 3] = c;
    }
    c2w[12] = c2w[13] = c2w[14] = 0;
    c2w[15] = 1;
}

// --- bounds -----------------------------------------------------------------------------------------
static int cmp_d(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* numpy.percentile (linear) of sorted v[0..n), n > 0. */
static double pct(const double *v, size_t n, double p) {
    double pos = p / 100.0 * (double)(n - 1);
    size_t i = (size_t)floor(pos);
    if (i >= n - 1) return v[n - 1];
    double f = pos - (double)i;
    return v[i] + f * (v[i + 1] - v[i]);
}

static void depth_bounds(double *d, size_t n, double near_min, float *near, float *far) {
    sort(d, n, sizeof(double), cmp_d);
    double nr = 0.9 * pct(d, n, 1), fr = 1.1 * pct(d, n, 99);
    if (!(nr >= near_min)) nr = near_min;
    if (!(fr > nr)) fr = 2 * nr;
    *near = (float)nr;
    *far = (float)fr;
}

static int scene_box(Scene *s, const Model *m) {
    double *v = cn_malloc(sizeof(double) * (m->npts + 1)), lo[3], hi[3], e[3], emax = 0;
    for (int k = 0; k < 3; k++) {
        for (size_t i = 0; i < m->npts; i++) v[i] = m->pts[i].x[k];
        sort(v, m->npts, sizeof(double), cmp_d);
        lo[k] = pct(v, m->npts, 1);
        hi[k] = pct(v, m->npts, 99);
        e[k] = hi[k] - lo[k];
        if (e[k] > emax) emax = e[k];
    }
    free(v);
    if (!(emax > 0)) emax = 1; /* one point (or all equal): a unit box around it */
    for (int k = 0; k < 3; k++) {
        double ek = e[k] > 1e-3 * emax ? e[k] : 1e-3 * emax, c = 0.5 * (lo[k] + hi[k]);
        s->box_min[k] = (float)(c - 0.55 * ek);
        s->box_max[k] = (float)(c + 0.55 * ek);
    }
    return 0;
}

/* Per image near/far from the points it sees; rot/trans: w2c per image (sorted by name). */
static int bounds(Scene *s, const Model *m, const double *rot, const double *trans) {
    if (m->npts == 0)
        return cn_err(CN_EINPUT, "%s: no 3D points: the cameras' near/far cannot be set", m->fpts);
    scene_box(s, m);
    double diag = 0;
    for (int k = 0; k < 3; k++) diag += (double)(s->box_max[k] - s->box_min[k]) * (s->box_max[k] - s->box_min[k]);
    double near_min = 1e-3 * sqrt(diag);
    long *mark = cn_malloc(sizeof(long) * m->npts);
    double *d = cn_malloc(sizeof(double) * m->npts), *pool = NULL;
    size_t *nd = cn_calloc(m->nimg + 1, sizeof(size_t)), npool = 0, pcap = 0;
    int rc = 0;
    for (int all = 0; all < 2 && npool == 0; all++) {
        for (size_t p = 0; p < m->npts; p++) mark[p] = -1;
        for (size_t i = 0; i < m->nimg; i++) {
            const CmImg *im = &m->imgs[i];
            const double *R = rot + 9 * i, *t = trans + 3 * i;
            size_t n = 0;
#define ADD(P)                                                                                      \
    do {                                                                                            \
        size_t p_ = (P);                                                                            \
        if (mark[p_] == (long)i) break;                                                             \
        mark[p_] = (long)i;                                                                         \
        const double *X = m->pts[p_].x;                                                             \
        double z = R[6] * X[0] + R[7] * X[1] + R[8] * X[2] + t[2];                                  \
        if (z > 0 && isfinite(z)) d[n++] = z;                                                       \
    } while (0)
            if (all) {
                for (size_t p = 0; p < m->npts; p++) ADD(p);
            } else {
                for (size_t k = 0; k < im->np3d; k++) {
                    long p = find_pt(m, im->p3d[k]);
                    if (p >= 0) ADD((size_t)p);
                }
                size_t lo = 0, hi = m->nobs; /* first track element of this image */
                while (lo < hi) {
                    size_t mid = lo + (hi - lo) / 2;
                    if (m->obs[mid].img < im->id) lo = mid + 1;
                    else hi = mid;
                }
                for (size_t k = lo; k < m->nobs && m->obs[k].img == im->id; k++) ADD(m->obs[k].pt);
            }
#undef ADD
            nd[i] = n;
            if (n) {
                pool = grow(pool, &pcap, npool + n, sizeof(double));
                memcpy(pool + npool, d, n * sizeof(double));
                npool += n;
                depth_bounds(d, n, near_min, &s->cams[i].near, &s->cams[i].far);
            }
        }
    }
    if (npool == 0) {
        rc = cn_err(CN_EINPUT, "%s: no 3D point lies in front of any camera: near/far cannot be set", m->fpts);
    } else {
        float pn, pf;
        depth_bounds(pool, npool, near_min, &pn, &pf);
        s->near = INFINITY;
        s->far = 0;
        for (size_t i = 0; i < m->nimg; i++) {
            Camera *c = &s->cams[i];
            if (nd[i] == 0) {
                c->near = pn;
                c->far = pf;
            }
            s->near = fminf(s->near, c->near);
            s->far = fmaxf(s->far, c->far);
        }
    }
    free(mark);
    free(d);
    free(pool);
    free(nd);
    return rc;
}

// --- the scene -------------------------------------------------------------------------------------
/* The lens of COLMAP camera cm on c (see the header). */
static int set_lens(Camera *c, const CmCam *cm, const char *file) {
    const CmModel *md = &models[cm->model];
    memset(c->dist, 0, sizeof c->dist);
    c->dist_model = CAM_DIST_NONE;
    double k[6] = {0, 0, 0, 0, 0, 0}; /* OPENCV k1 k2 k3 k4 p1 p2, FISHEYE k1..k4 */
    const double *p = cm->p + md->dist0;
    if (!strcmp(md->name, "SIMPLE_RADIAL")) k[0] = p[0];
    else if (!strcmp(md->name, "RADIAL")) { k[0] = p[0]; k[1] = p[1]; }
    else if (!strcmp(md->name, "OPENCV")) { k[0] = p[0]; k[1] = p[1]; k[4] = p[2]; k[5] = p[3]; }
    else if (md->fisheye) for (int i = 0; i < 4; i++) k[i] = p[i];
    int any = md->fisheye;
    for (int i = 0; i < 6; i++) {
        if (fabs(k[i]) > 1e30)
            return cn_err(CN_EINPUT, "%s: camera %lld: the distortion PARAMS are beyond single precision", file,
                          (long long)cm->id);
        any |= k[i] != 0;
    }
    if (!any) return 0;
    c->dist_model = md->fisheye ? CAM_DIST_FISHEYE : CAM_DIST_OPENCV;
    for (int i = 0; i < 6; i++) c->dist[i] = (float)k[i];
    return 0;
}

/* The cameras of the model, sorted by NAME, with their bounds. (A missing image file is
 * scene_finish's error: "PATH: image file not found".) */
static int build(Scene *s, Model *m, const char *dir, const SceneOpts *o) {
    int rc = sort_and_check_ids(m);
    if (rc) return rc;
    if (m->nimg == 0) return cn_err(CN_EINPUT, "%s: no images", m->fimg);
    char imgdir[2048];
    cn_path_join(imgdir, sizeof imgdir, dir, "images");
    double *rot = cn_malloc(sizeof(double) * 9 * m->nimg), *trans = cn_malloc(sizeof(double) * 3 * m->nimg);
    for (size_t i = 0; !rc && i < m->nimg; i++) {
        CmImg *im = &m->imgs[i];
        char field[96];
        snprintf(field, sizeof field, "%s (IMAGE_ID %lld)", im->where, (long long)im->id);
        if (im->id > INT_MAX) {
            rc = cn_err(CN_EINPUT, "%s: %s: IMAGE_ID is beyond %d", m->fimg, field, INT_MAX);
            break;
        }
        const CmCam *cm = find_cam(m, im->cam);
        if (!cm) {
            rc = cn_err(CN_EINPUT, "%s: %s: CAMERA_ID %lld is not in %s", m->fimg, field, (long long)im->cam,
                        m->fcam);
            break;
        }
        if (strlen(imgdir) + 1 + strlen(im->name) >= sizeof s->cams[0].file) {
            rc = cn_err(CN_EINPUT, "%s: %s: the image path %s/%s is too long", m->fimg, field, imgdir, im->name);
            break;
        }
        int split = o->test_every > 0 && (int)(i % (size_t)o->test_every) == 0 ? SPLIT_TEST : SPLIT_TRAIN;
        Camera *c = scene_add_camera(s, split, (int)im->id);
        scene_set_file(c, imgdir, im->name);
        const CmModel *md = &models[cm->model];
        c->w = cm->w;
        c->h = cm->h;
        c->fx = (float)cm->p[0];
        c->fy = (float)(md->single_f ? cm->p[0] : cm->p[1]);
        c->cx = (float)cm->p[md->single_f ? 1 : 2];
        c->cy = (float)cm->p[md->single_f ? 2 : 3];
        if ((rc = set_lens(c, cm, m->fcam))) break;
        if ((rc = img_rotation(im, m->fimg, rot + 9 * i))) break;
        memcpy(trans + 3 * i, im->t, sizeof im->t);
        colmap_c2w(rot + 9 * i, im->t, c->c2w_orig);
        rc = scene_check_pose(c->c2w_orig, m->fimg, field);
    }
    if (!rc) rc = bounds(s, m, rot, trans);
    free(rot);
    free(trans);
    return rc;
}

const char *colmap_model_dir(const char *dir, char *out, size_t n) {
    static const char *const subs[] = {"sparse/0", "colmap/sparse/0", "sparse"};
    for (size_t i = 0; i < sizeof subs / sizeof *subs; i++) {
        char d[2048], p[2100];
        cn_path_join(d, sizeof d, dir, subs[i]);
        if (!cn_is_dir(d)) continue;
        if (!cn_file_exists(cn_path_join(p, sizeof p, d, "cameras.bin")) &&
            !cn_file_exists(cn_path_join(p, sizeof p, d, "cameras.txt")))
            continue;
        if ((size_t)snprintf(out, n, "%s", d) >= n) return NULL;
        return out;
    }
    return NULL;
}

int scene_load_colmap(Scene *s, const char *dir, const SceneOpts *o) {
    scene_init(s, "colmap", dir, NULL, o, 1, 0, 0); /* the box and bounds come from the points */
    char md[2048];
    if (!colmap_model_dir(dir, md, sizeof md))
        return cn_err(CN_EINPUT,
                      "%s: no COLMAP model (cameras.bin or cameras.txt in sparse/0, colmap/sparse/0 or sparse)", dir);
    Model m;
    memset(&m, 0, sizeof m);
    int rc = read_model(&m, md);
    if (!rc) rc = build(s, &m, dir, o);
    model_free(&m);
    /* the per-camera bounds from the points stay (scene_finish takes only their min/max) */
    s->bounds = SCENE_BOUNDS_CAMERA;
    if (!rc) rc = scene_finish(s, o, 1);
    if (rc) scene_free(s);
    return rc;
}

int colmap_read_points(const char *dir, float **xyz, unsigned char **rgb, int *n) {
    *xyz = NULL;
    *rgb = NULL;
    *n = 0;
    char md[2048];
    if (!colmap_model_dir(dir, md, sizeof md))
        return cn_err(CN_EINPUT, "%s: no COLMAP model (cameras.bin or cameras.txt in sparse/0, colmap/sparse/0 or sparse)", dir);
    Model m;
    memset(&m, 0, sizeof m);
    int rc = read_model(&m, md);
    if (!rc && m.npts > (size_t)INT32_MAX / 3) rc = cn_err(CN_EINPUT, "%s: %zu points are too many", m.fpts, m.npts);
    if (!rc) {
        /* in POINT3D_ID order, so that a model's points come out the same whatever its file's order */
        sort(m.pts, m.npts, sizeof *m.pts, cmp_pt);
        *n = (int)m.npts;
        *xyz = cn_malloc((m.npts + 1) * 3 * sizeof(float));
        *rgb = cn_malloc((m.npts + 1) * 3);
        for (size_t i = 0; i < m.npts; i++)
            for (int k = 0; k < 3; k++) {
                (*xyz)[3 * i + k] = (float)m.pts[i].x[k];
                (*rgb)[3 * i + k] = m.pts[i].rgb[k];
            }
    }
    model_free(&m);
    return rc;
}
