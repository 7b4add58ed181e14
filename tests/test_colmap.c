/* test_colmap.c - the COLMAP sparse-model loader (src/scene/colmap.c): models written
 * here in both formats (.bin and .txt) from known look-at poses, every supported camera
 * model, several cameras, tiny PNGs; poses back to 1e-9, intrinsics, the split by
 * NAME, near/far from the points, .bin == .txt, the model folder layouts, --downscale,
 * the ray convention (a point on a pixel's ray projects with COLMAP's intrinsics and
 * pose, intrinsics and lens onto that pixel's centre), the lens of each model, and bad input: every prefix
 * of each .bin file, unknown or unsupported models, dangling ids, bad quaternions,
 * absurd counts, malformed text lines, missing images.
 * TH_NO_OCLGRIND (no kernels). */
#define _POSIX_C_SOURCE 200809L
#include <fcntl.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"
#include "img/image.h"
#include "ref/rays_ref.h"
#include "scene/colmap.h"
#include "scene/scene.h"
#include "th_png.h"
#include "util/util.h"

// --- a model in memory -------------------------------------------------------------------------
#define MAXI 24
#define MAXP 320
#define W 16
#define H 12

typedef struct {
    int id, model, w, h, np;
    double p[12];
} TCam;

typedef struct {
    int id, cam;
    double q[4], t[3];
    double R[9];      /* world-to-camera rotation (the truth, before the quaternion) */
    double c2w[16];   /* the expected c2w_orig (OpenGL axes) */
    char name[64];
    int n2;           /* 2D points */
    double xy[MAXP][2];
    long long p3d[MAXP];
} TImg;

typedef struct {
    long long id;
    double x[3];
    int nt;
    int timg[MAXI], tidx[MAXI];
} TPt;

typedef struct {
    TCam cams[8];
    int ncam;
    TImg imgs[MAXI];
    int nimg;
    TPt pts[MAXP];
    int npts;
} TModel;

static const int model_np[] = {3, 4, 4, 5, 8, 8, 12, 5, 4, 5, 12};
static const char *const model_names[] = {"SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL",
                                          "OPENCV", "OPENCV_FISHEYE", "FULL_OPENCV", "FOV",
                                          "SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE", "THIN_PRISM_FISHEYE"};

static double urand(uint32_t seed, uint32_t i) { return cn_rng_uniform(seed, 7, i); }

/* Row-major 3x3 rotation -> unit Hamilton quaternion (w, x, y, z). */
static void rot_to_quat(const double R[9], double q[4]) {
    double tr = R[0] + R[4] + R[8], S;
    if (tr > 0) {
        S = sqrt(tr + 1.0) * 2;
        q[0] = 0.25 * S; q[1] = (R[7] - R[5]) / S; q[2] = (R[2] - R[6]) / S; q[3] = (R[3] - R[1]) / S;
    } else if (R[0] > R[4] && R[0] > R[8]) {
        S = sqrt(1.0 + R[0] - R[4] - R[8]) * 2;
        q[0] = (R[7] - R[5]) / S; q[1] = 0.25 * S; q[2] = (R[1] + R[3]) / S; q[3] = (R[2] + R[6]) / S;
    } else if (R[4] > R[8]) {
        S = sqrt(1.0 + R[4] - R[0] - R[8]) * 2;
        q[0] = (R[2] - R[6]) / S; q[1] = (R[1] + R[3]) / S; q[2] = 0.25 * S; q[3] = (R[5] + R[7]) / S;
    } else {
        S = sqrt(1.0 + R[8] - R[0] - R[4]) * 2;
        q[0] = (R[3] - R[1]) / S; q[1] = (R[2] + R[6]) / S; q[2] = (R[5] + R[7]) / S; q[3] = 0.25 * S;
    }
}

static void normalize3(double v[3]) {
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    for (int k = 0; k < 3; k++) v[k] /= n;
}
static void cross3(const double a[3], const double b[3], double c[3]) {
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* Image k: an OpenGL look-at c2w from pos towards target with a random roll, and the
 * COLMAP world-to-camera it becomes: R = (c2w rotation with columns 1, 2 negated)^T,
 * t = -R C; the quaternion's sign flipped for every third image (q and -q: one rotation). */
static void set_pose(TImg *im, const double pos[3], const double target[3], double roll) {
    double z[3] = {pos[0] - target[0], pos[1] - target[1], pos[2] - target[2]}, up[3], x[3], y[3];
    normalize3(z);
    double up0[3] = {0, 0, 1}, a[3];
    if (fabs(z[2]) > 0.95) { up0[0] = 1; up0[2] = 0; }
    cross3(up0, z, a);
    normalize3(a);
    double b[3];
    cross3(z, a, b); /* a, b: an orthonormal frame orthogonal to z */
    for (int k = 0; k < 3; k++) up[k] = cos(roll) * b[k] + sin(roll) * a[k];
    cross3(up, z, x);
    normalize3(x);
    cross3(z, x, y);
    double *M = im->c2w;
    for (int r = 0; r < 3; r++) {
        M[r * 4 + 0] = x[r];
        M[r * 4 + 1] = y[r];
        M[r * 4 + 2] = z[r];
        M[r * 4 + 3] = pos[r];
    }
    M[12] = M[13] = M[14] = 0;
    M[15] = 1;
    static const double sgn[3] = {1, -1, -1};
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) im->R[r * 3 + k] = M[k * 4 + r] * sgn[r]; /* R = (M3 diag(sgn))^T */
    for (int r = 0; r < 3; r++) im->t[r] = -(im->R[r * 3] * pos[0] + im->R[r * 3 + 1] * pos[1] + im->R[r * 3 + 2] * pos[2]);
    rot_to_quat(im->R, im->q);
    if (im->id % 3 == 0)
        for (int k = 0; k < 4; k++) im->q[k] = -im->q[k];
}

/* Pinhole part of camera c. */
static void pinhole(const TCam *c, double *fx, double *fy, double *cx, double *cy) {
    int sf = c->model == 0 || c->model == 2 || c->model == 3;
    *fx = c->p[0];
    *fy = sf ? c->p[0] : c->p[1];
    *cx = c->p[sf ? 1 : 2];
    *cy = c->p[sf ? 2 : 3];
}

static const TCam *tcam(const TModel *m, int id) {
    for (int i = 0; i < m->ncam; i++)
        if (m->cams[i].id == id) return &m->cams[i];
    return NULL;
}

/* COLMAP's distortion of normalised (x, y) by camera c (colmap src/base/camera_models.h:
 * SIMPLE_RADIAL, RADIAL, OPENCV radial-tangential; OPENCV_FISHEYE on theta = atan(r)). */
static void distort(const TCam *c, double x, double y, double *xd, double *yd) {
    double k1 = 0, k2 = 0, p1 = 0, p2 = 0, r2 = x * x + y * y;
    *xd = x;
    *yd = y;
    if (c->model == 5) {
        double r = sqrt(r2), th = atan(r), t2 = th * th;
        if (r < 1e-15) return;
        double td = th * (1 + c->p[4] * t2 + c->p[5] * t2 * t2 + c->p[6] * t2 * t2 * t2 + c->p[7] * t2 * t2 * t2 * t2);
        *xd = x * td / r;
        *yd = y * td / r;
        return;
    }
    if (c->model == 2) k1 = c->p[3];
    else if (c->model == 3) { k1 = c->p[3]; k2 = c->p[4]; }
    else if (c->model == 4) { k1 = c->p[4]; k2 = c->p[5]; p1 = c->p[6]; p2 = c->p[7]; }
    else return;
    double rad = k1 * r2 + k2 * r2 * r2;
    *xd = x + x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
    *yd = y + y * rad + 2 * p2 * x * y + p1 * (r2 + 2 * y * y);
}

/* COLMAP projection of world point X by image im: (u, v) pixels and camera-z. */
static void project(const TModel *m, const TImg *im, const double X[3], double *u, double *v, double *z) {
    double c[3];
    for (int r = 0; r < 3; r++) c[r] = im->R[r * 3] * X[0] + im->R[r * 3 + 1] * X[1] + im->R[r * 3 + 2] * X[2] + im->t[r];
    double fx, fy, cx, cy, xd, yd;
    const TCam *tc = tcam(m, im->cam);
    pinhole(tc, &fx, &fy, &cx, &cy);
    distort(tc, c[0] / c[2], c[1] / c[2], &xd, &yd);
    *u = fx * xd + cx;
    *v = fy * yd + cy;
    *z = c[2];
}

static void add_cam(TModel *m, int id, int model, const double *p) {
    TCam *c = &m->cams[m->ncam++];
    memset(c, 0, sizeof *c);
    c->id = id;
    c->model = model;
    c->w = W;
    c->h = H;
    c->np = model_np[model];
    memcpy(c->p, p, sizeof(double) * (size_t)c->np);
}

/* Tracks and 2D points of every point seen inside an image (plus one unmatched 2D point
 * per image, POINT3D_ID -1); skip2d: an image index whose 2D points are left out (its
 * visibility then comes from the tracks only). */
static void observe(TModel *m, int skip2d) {
    for (int i = 0; i < m->nimg; i++) m->imgs[i].n2 = 0;
    for (int p = 0; p < m->npts; p++) {
        TPt *pt = &m->pts[p];
        pt->nt = 0;
        for (int i = 0; i < m->nimg; i++) {
            TImg *im = &m->imgs[i];
            double u, v, z;
            project(m, im, pt->x, &u, &v, &z);
            if (!(z > 0 && u >= 0 && u < W && v >= 0 && v < H)) continue;
            pt->timg[pt->nt] = im->id;
            pt->tidx[pt->nt++] = i == skip2d ? 0 : im->n2;
            if (i == skip2d) continue;
            im->xy[im->n2][0] = u;
            im->xy[im->n2][1] = v;
            im->p3d[im->n2++] = pt->id;
        }
    }
    for (int i = 0; i < m->nimg; i++) {
        TImg *im = &m->imgs[i];
        if (i == skip2d) continue;
        im->xy[im->n2][0] = 1.5;
        im->xy[im->n2][1] = 2.5;
        im->p3d[im->n2++] = -1;
    }
}

/* The main model: nimg look-at views of the origin region from radius 3.5..4.5 with
 * roll, IMAGE_IDs a permutation of the name order, cameras of the given models
 * (ids 10, 13, 16, ...) used round-robin, and 150 points in [-1, 1]^3. */
static TModel *make_model(int nimg, const int *cmodels, int ncm) {
    TModel *m = calloc(1, sizeof *m);
    static const double P[6][8] = {
        {14.0, 8.0, 6.0},
        {15.0, 13.0, 7.5, 6.25},
        {14.5, 8.1, 5.9, 0.01},
        {13.5, 7.9, 6.1, 0.02, -0.003},
        {14.2, 14.8, 8.2, 5.8, 0.03, -0.01, 0.001, -0.002},
        {12.5, 12.0, 7.7, 6.3, 0.02, -0.005, 0.001, 0.0},
    };
    for (int k = 0; k < ncm; k++) add_cam(m, 10 + 3 * k, cmodels[k], P[cmodels[k]]);
    m->nimg = nimg;
    for (int i = 0; i < nimg; i++) {
        TImg *im = &m->imgs[i];
        im->id = (i * 7) % nimg + 1;
        im->cam = m->cams[i % ncm].id;
        snprintf(im->name, sizeof im->name, "frame_%03d.png", i);
        double az = 2 * M_PI * urand(1, (uint32_t)i), el = (urand(2, (uint32_t)i) - 0.3) * 1.2,
               r = 3.5 + urand(3, (uint32_t)i);
        double pos[3] = {r * cos(el) * cos(az), r * cos(el) * sin(az), r * sin(el)};
        double tgt[3] = {0.3 * (urand(4, (uint32_t)i) - 0.5), 0.3 * (urand(5, (uint32_t)i) - 0.5), 0};
        set_pose(im, pos, tgt, (urand(6, (uint32_t)i) - 0.5) * 2.0);
    }
    m->npts = 150;
    for (int p = 0; p < m->npts; p++) {
        m->pts[p].id = 1000 + 3 * p;
        for (int k = 0; k < 3; k++) m->pts[p].x[k] = 2 * urand(10 + (uint32_t)k, (uint32_t)p) - 1;
    }
    observe(m, nimg > 3 ? 3 : -1);
    return m;
}

// --- writers -------------------------------------------------------------------------------------------
typedef struct {
    unsigned char *b;
    size_t n, cap;
} Buf;

static void put(Buf *b, const void *p, size_t n) {
    if (b->n + n > b->cap) {
        b->cap = (b->n + n) * 2 + 64;
        b->b = realloc(b->b, b->cap);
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
static void patch_le(Buf *b, size_t at, uint64_t v, int bytes) {
    for (int i = 0; i < bytes; i++) b->b[at + i] = (unsigned char)(v >> (8 * i));
}

static void bin_cameras(const TModel *m, Buf *b) {
    put_le(b, (uint64_t)m->ncam, 8);
    for (int i = 0; i < m->ncam; i++) {
        const TCam *c = &m->cams[i];
        put_le(b, (uint32_t)c->id, 4);
        put_le(b, (uint32_t)c->model, 4);
        put_le(b, (uint64_t)c->w, 8);
        put_le(b, (uint64_t)c->h, 8);
        for (int k = 0; k < c->np; k++) put_f64(b, c->p[k]);
    }
}

/* Records in IMAGE_ID order (not the name order). */
static void bin_images(const TModel *m, Buf *b) {
    put_le(b, (uint64_t)m->nimg, 8);
    for (int id = 0; id <= 1000; id++)
        for (int i = 0; i < m->nimg; i++) {
            const TImg *im = &m->imgs[i];
            if (im->id != id) continue;
            put_le(b, (uint32_t)im->id, 4);
            for (int k = 0; k < 4; k++) put_f64(b, im->q[k]);
            for (int k = 0; k < 3; k++) put_f64(b, im->t[k]);
            put_le(b, (uint32_t)im->cam, 4);
            put(b, im->name, strlen(im->name) + 1);
            put_le(b, (uint64_t)im->n2, 8);
            for (int k = 0; k < im->n2; k++) {
                put_f64(b, im->xy[k][0]);
                put_f64(b, im->xy[k][1]);
                put_le(b, (uint64_t)im->p3d[k], 8);
            }
        }
}

static void bin_points(const TModel *m, Buf *b) {
    put_le(b, (uint64_t)m->npts, 8);
    for (int p = 0; p < m->npts; p++) {
        const TPt *pt = &m->pts[p];
        put_le(b, (uint64_t)pt->id, 8);
        for (int k = 0; k < 3; k++) put_f64(b, pt->x[k]);
        unsigned char rgb[3] = {10, 20, 30};
        put(b, rgb, 3);
        put_f64(b, 0.5);
        put_le(b, (uint64_t)pt->nt, 8);
        for (int k = 0; k < pt->nt; k++) {
            put_le(b, (uint32_t)pt->timg[k], 4);
            put_le(b, (uint32_t)pt->tidx[k], 4);
        }
    }
}

static void write_buf(const char *dir, const char *name, const Buf *b) {
    char p[2300];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    assert_int_equal(th_write_bytes(p, b->b, b->n), 0);
}

static void write_str(const char *dir, const char *name, const char *s) {
    char p[2300];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    assert_int_equal(th_write_bytes(p, s, strlen(s)), 0);
}

typedef struct {
    char *s;
    size_t n, cap;
} Str;
static void sput(Str *s, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void sput(Str *s, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    if (s->n + (size_t)k + 1 > s->cap) {
        s->cap = (s->n + (size_t)k + 1) * 2;
        s->s = realloc(s->s, s->cap);
    }
    va_start(ap, fmt);
    vsnprintf(s->s + s->n, (size_t)k + 1, fmt, ap);
    va_end(ap);
    s->n += (size_t)k;
}

static char *txt_cameras(const TModel *m) {
    Str s = {0, 0, 0};
    sput(&s, "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
             "# Number of cameras: %d\n", m->ncam);
    for (int i = 0; i < m->ncam; i++) {
        const TCam *c = &m->cams[i];
        sput(&s, "%d %s %d %d", c->id, c->model < 11 ? model_names[c->model] : "NO_SUCH_MODEL", c->w, c->h);
        for (int k = 0; k < c->np; k++) sput(&s, " %.17g", c->p[k]);
        sput(&s, "\n");
    }
    return s.s;
}

static char *txt_images(const TModel *m) {
    Str s = {0, 0, 0};
    sput(&s, "# Image list with two lines of data per image:\n"
             "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
             "#   POINTS2D[] as (X, Y, POINT3D_ID)\n# Number of images: %d, mean observations per image: 1\n",
         m->nimg);
    for (int i = m->nimg - 1; i >= 0; i--) {
        const TImg *im = &m->imgs[i];
        sput(&s, "%d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %d %s\n", im->id, im->q[0], im->q[1], im->q[2],
             im->q[3], im->t[0], im->t[1], im->t[2], im->cam, im->name);
        for (int k = 0; k < im->n2; k++)
            sput(&s, "%s%.17g %.17g %lld", k ? " " : "", im->xy[k][0], im->xy[k][1], im->p3d[k]);
        sput(&s, "\n");
    }
    return s.s;
}

static char *txt_points(const TModel *m) {
    Str s = {0, 0, 0};
    sput(&s, "# 3D point list with one line of data per point:\n"
             "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
             "# Number of points: %d, mean track length: 2\n", m->npts);
    for (int p = 0; p < m->npts; p++) {
        const TPt *pt = &m->pts[p];
        sput(&s, "%lld %.17g %.17g %.17g 10 20 30 0.5", pt->id, pt->x[0], pt->x[1], pt->x[2]);
        for (int k = 0; k < pt->nt; k++) sput(&s, " %d %d", pt->timg[k], pt->tidx[k]);
        sput(&s, "\n");
    }
    if (!s.s) sput(&s, "%s", "");
    return s.s;
}

/* th_tmpdir()/name, created. */
static const char *sub_dir(const char *name, char *buf, size_t n) {
    snprintf(buf, n, "%s/%s", th_tmpdir(), name);
    assert_int_equal(cn_mkdirs(buf), 0);
    return buf;
}

/* Writes the model into DIR/<model> (bin or txt) and, with images, DIR/images/NAME. */
static void write_model(const TModel *m, const char *dir, const char *model, int bin, int images) {
    char md[2300];
    snprintf(md, sizeof md, "%s/%s", dir, model);
    assert_int_equal(cn_mkdirs(md), 0);
    if (bin) {
        Buf b = {0, 0, 0};
        bin_cameras(m, &b);
        write_buf(md, "cameras.bin", &b);
        b.n = 0;
        bin_images(m, &b);
        write_buf(md, "images.bin", &b);
        b.n = 0;
        bin_points(m, &b);
        write_buf(md, "points3D.bin", &b);
        free(b.b);
    } else {
        char *s = txt_cameras(m);
        write_str(md, "cameras.txt", s);
        free(s);
        write_str(md, "images.txt", s = txt_images(m));
        free(s);
        write_str(md, "points3D.txt", s = txt_points(m));
        free(s);
    }
    if (images) {
        char id[2300], p[2400];
        snprintf(id, sizeof id, "%s/images", dir);
        assert_int_equal(cn_mkdirs(id), 0);
        float px[W * H * 3];
        for (int i = 0; i < m->nimg; i++) {
            for (int k = 0; k < W * H * 3; k++) px[k] = (float)(cn_rng_u32((uint32_t)m->imgs[i].id, 3, (uint32_t)k) % 256) / 255.0f;
            snprintf(p, sizeof p, "%s/%s", id, m->imgs[i].name);
            assert_int_equal(img_write_png(p, W, H, 3, px), 0);
        }
    }
}

static SceneOpts opts(int images) {
    SceneOpts o;
    scene_opts_default(&o);
    o.load_images = images;
    return o;
}

static void load_ok(Scene *s, const char *dir, const SceneOpts *o) {
    if (scene_load_colmap(s, dir, o)) fail_msg("scene_load_colmap %s: %s", dir, cn_errmsg());
}

/* Loading must fail with CN_EINPUT, a one-line message holding each fragment. */
static void load_bad(const char *dir, int images, const char *frag1, const char *frag2) {
    SceneOpts o = opts(images);
    Scene s;
    cn_errclear();
    int rc = scene_load_colmap(&s, dir, &o);
    if (rc != CN_EINPUT) {
        if (rc == 0) scene_free(&s);
        fail_msg("%s: expected CN_EINPUT, got %d (%s)", dir, rc, cn_errmsg());
    }
    const char *e = cn_errmsg();
    if (strchr(e, '\n')) fail_msg("message is not one line: %s", e);
    if (frag1 && !strstr(e, frag1)) fail_msg("message lacks '%s': %s", frag1, e);
    if (frag2 && !strstr(e, frag2)) fail_msg("message lacks '%s': %s", frag2, e);
    assert_int_equal(s.ncam, 0);
}

/* The sorted-name index of image id. */
static const TImg *timg_by_id(const TModel *m, int id) {
    for (int i = 0; i < m->nimg; i++)
        if (m->imgs[i].id == id) return &m->imgs[i];
    fail_msg("no image %d", id);
    return NULL;
}

// --- percentiles (numpy's linear) for the expected bounds ---------------------------------------------
static int cmpd(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
static double npct(double *v, int n, double p) {
    qsort(v, (size_t)n, sizeof *v, cmpd);
    double pos = p / 100 * (n - 1);
    int i = (int)floor(pos);
    if (i >= n - 1) return v[n - 1];
    return v[i] + (pos - i) * (v[i + 1] - v[i]);
}

// --- poses, intrinsics, splits ------------------------------------------------------------------------
static void check_scene(const TModel *m, const Scene *s) {
    assert_string_equal(s->format, "colmap");
    assert_int_equal(s->ncam, m->nimg);
    assert_int_equal(s->pixel_offset, 1);
    assert_int_equal(s->normalize_dirs, 0);
    assert_int_equal(s->ray_box, 0);
    for (int k = 0; k < 3; k++) assert_true(s->norm_scale[k] == 1.0f && s->norm_offset[k] == 0.0f);
    int ntest = 0;
    for (int i = 0; i < s->ncam; i++) {
        const Camera *c = &s->cams[i];
        char want[64];
        snprintf(want, sizeof want, "frame_%03d.png", i); /* sorted by NAME */
        assert_string_equal(c->name, want);
        assert_non_null(strstr(c->file, "/images/frame_"));
        assert_int_equal(c->split, i % 8 == 0 ? SPLIT_TEST : SPLIT_TRAIN);
        ntest += c->split == SPLIT_TEST;
        const TImg *im = &m->imgs[i];
        assert_int_equal(c->frame, im->id);
        if (!th_allclose_d("c2w_orig", c->c2w_orig, im->c2w, 16, 1e-9, 0)) fail_msg("pose of %s", c->name);
        double fx, fy, cx, cy;
        pinhole(tcam(m, im->cam), &fx, &fy, &cx, &cy);
        assert_true(c->fx == (float)fx && c->fy == (float)fy && c->cx == (float)cx && c->cy == (float)cy);
        assert_int_equal(c->w, W);
        assert_int_equal(c->h, H);
        assert_true(c->near > 0 && c->far > c->near);
        assert_true(c->near >= s->near && c->far <= s->far);
        for (int r = 0; r < 3; r++)
            for (int k = 0; k < 4; k++) assert_true(fabs(c->c2w[r * 4 + k] - im->c2w[r * 4 + k]) < 1e-6);
    }
    assert_int_equal(s->count[SPLIT_TEST], ntest);
    assert_int_equal(s->count[SPLIT_TRAIN], s->ncam - ntest);
}

static void test_poses_and_models(void **state) {
    (void)state;
    static const int all[6] = {0, 1, 2, 3, 4, 5};
    TModel *m = make_model(17, all, 6);
    char dir[2048];
    for (int bin = 0; bin < 2; bin++) {
        sub_dir(bin ? "all_bin" : "all_txt", dir, sizeof dir);
        write_model(m, dir, "sparse/0", bin, 1);
        SceneOpts o = opts(1);
        Scene s;
        load_ok(&s, dir, &o);
        check_scene(m, &s);
        assert_int_equal(s.count[SPLIT_TEST], 3); /* names 0, 8, 16 */
        for (int i = 0; i < s.ncam; i++) assert_non_null(s.cams[i].rgb);
        /* the pixels of one image as written */
        const Camera *c = &s.cams[5];
        for (int k = 0; k < W * H * 3; k++)
            assert_true(fabsf(c->rgb[k] - (float)(cn_rng_u32((uint32_t)c->frame, 3, (uint32_t)k) % 256) / 255.0f) < 1e-6f);
        scene_free(&s);
    }
    free(m);
}

/* A hand-computed pose: q = (cos 45, 0, 0, sin 45) (90 degrees about z, Hamilton),
 * t = (1, 2, 3): R = [[0 -1 0] [1 0 0] [0 0 1]], centre -R^T t = (-2, 1, -3),
 * c2w = R^T with columns 1 and 2 negated. Anchors the quaternion convention. */
static void test_known_pose(void **state) {
    (void)state;
    TModel *m = calloc(1, sizeof *m);
    static const double p[3] = {10, 8, 6};
    add_cam(m, 1, 0, p);
    m->nimg = 2;
    for (int i = 0; i < 2; i++) {
        TImg *im = &m->imgs[i];
        im->id = i + 1;
        im->cam = 1;
        snprintf(im->name, sizeof im->name, "v%d.png", i);
        double h = sqrt(0.5);
        double q[4] = {h, 0, 0, h}, t[3] = {1, 2, 3};
        memcpy(im->q, q, sizeof q);
        memcpy(im->t, t, sizeof t);
    }
    m->npts = 1;
    m->pts[0].id = 1;
    m->pts[0].x[2] = 0; /* camera-z 3 for both */
    m->pts[0].nt = 2;
    m->pts[0].timg[0] = 1;
    m->pts[0].timg[1] = 2;
    char dir[2048];
    sub_dir("known", dir, sizeof dir);
    write_model(m, dir, "sparse/0", 1, 0);
    SceneOpts o = opts(0);
    Scene s;
    load_ok(&s, dir, &o);
    static const double want[16] = {0, -1, 0, -2, -1, 0, 0, 1, 0, 0, -1, -3, 0, 0, 0, 1};
    assert_true(th_allclose_d("c2w", s.cams[1].c2w_orig, want, 16, 1e-12, 0));
    /* one point at depth 3: near 0.9 * 3, far 1.1 * 3 */
    assert_true(fabsf(s.cams[1].near - 2.7f) < 1e-6f && fabsf(s.cams[1].far - 3.3f) < 1e-6f);
    scene_free(&s);
    free(m);
}

static void cmp_scenes(const Scene *a, const Scene *b) {
    assert_int_equal(a->ncam, b->ncam);
    assert_true(a->near == b->near && a->far == b->far);
    assert_memory_equal(a->box_min, b->box_min, sizeof a->box_min);
    assert_memory_equal(a->box_max, b->box_max, sizeof a->box_max);
    assert_memory_equal(a->count, b->count, sizeof a->count);
    for (int i = 0; i < a->ncam; i++) {
        const Camera *x = &a->cams[i], *y = &b->cams[i];
        assert_string_equal(x->name, y->name);
        assert_int_equal(x->split, y->split);
        assert_int_equal(x->frame, y->frame);
        assert_true(x->w == y->w && x->h == y->h && x->fx == y->fx && x->fy == y->fy && x->cx == y->cx &&
                    x->cy == y->cy && x->near == y->near && x->far == y->far);
        assert_true(th_allclose_d("c2w_orig bin vs txt", x->c2w_orig, y->c2w_orig, 16, 1e-12, 0));
        assert_true(th_allclose("c2w bin vs txt", x->c2w, y->c2w, 12, 1e-7, 0));
        assert_true((x->rgb == NULL) == (y->rgb == NULL));
        if (x->rgb) assert_memory_equal(x->rgb, y->rgb, sizeof(float) * 3 * x->w * x->h);
    }
}

static void test_bin_equals_txt(void **state) {
    (void)state;
    static const int mods[3] = {1, 0, 4};
    TModel *m = make_model(11, mods, 3);
    char db[2048], dt[2048];
    sub_dir("eq_bin", db, sizeof db);
    sub_dir("eq_txt", dt, sizeof dt);
    write_model(m, db, "sparse/0", 1, 1);
    write_model(m, dt, "sparse/0", 0, 1);
    SceneOpts o = opts(1);
    Scene a, b;
    load_ok(&a, db, &o);
    load_ok(&b, dt, &o);
    check_scene(m, &a);
    cmp_scenes(&a, &b);
    scene_free(&a);
    scene_free(&b);
    /* both formats in one folder: .bin is read (the .txt copy is broken) */
    write_model(m, db, "sparse/0", 0, 0);
    write_str(db, "sparse/0/images.txt", "garbage\n");
    load_ok(&a, db, &o);
    scene_free(&a);
    /* test_every 5 */
    o.test_every = 5;
    load_ok(&a, dt, &o);
    for (int i = 0; i < a.ncam; i++) assert_int_equal(a.cams[i].split, i % 5 == 0 ? SPLIT_TEST : SPLIT_TRAIN);
    scene_free(&a);
    free(m);
}

static void test_downscale(void **state) {
    (void)state;
    static const int mods[2] = {1, 0};
    TModel *m = make_model(9, mods, 2);
    char dir[2048];
    sub_dir("down", dir, sizeof dir);
    write_model(m, dir, "sparse/0", 1, 1);
    SceneOpts o = opts(1);
    o.downscale = 2;
    Scene s;
    load_ok(&s, dir, &o);
    for (int i = 0; i < s.ncam; i++) {
        const Camera *c = &s.cams[i];
        double fx, fy, cx, cy;
        pinhole(tcam(m, m->imgs[i].cam), &fx, &fy, &cx, &cy);
        assert_int_equal(c->w, W / 2);
        assert_int_equal(c->h, H / 2);
        assert_true(fabs(c->fx - fx / 2) < 1e-5 && fabs(c->fy - fy / 2) < 1e-5 && fabs(c->cx - cx / 2) < 1e-5 &&
                    fabs(c->cy - cy / 2) < 1e-5);
        assert_non_null(c->rgb);
    }
    scene_free(&s);
    free(m);
}

// --- near / far / box ------------------------------------------------------------------------------
/* Image A (R = I, t = 0) sees 101 points at depths 2.00..3.00 through the tracks only;
 * image B (R = I, centre z = 10) sees 101 at depths 4.00..6.00 through its 2D points
 * only; image C sees nothing and gets the pooled values. */
static void test_near_far(void **state) {
    (void)state;
    TModel *m = calloc(1, sizeof *m);
    static const double p[4] = {10, 10, 8, 6};
    add_cam(m, 5, 1, p);
    m->nimg = 3;
    const double tz[3] = {0, -10, 5};
    for (int i = 0; i < 3; i++) {
        TImg *im = &m->imgs[i];
        im->id = 3 - i;
        im->cam = 5;
        snprintf(im->name, sizeof im->name, "%c.png", 'a' + i);
        im->q[0] = 1;
        im->t[2] = tz[i];
    }
    double dA[101], dB[101], pool[202], xs[3][202];
    for (int k = 0; k < 101; k++) {
        TPt *a = &m->pts[k], *b = &m->pts[101 + k];
        a->id = 5 + k;
        a->x[0] = -0.5 + 0.01 * k;
        a->x[1] = 0.3 - 0.004 * k;
        a->x[2] = 2 + 0.01 * k;
        a->nt = 1;
        a->timg[0] = m->imgs[0].id;
        b->id = 500 + 2 * k;
        b->x[0] = 0.2 * sin(k);
        b->x[1] = 0.1 * cos(k);
        b->x[2] = 14 + 0.02 * k;
        TImg *B = &m->imgs[1];
        B->xy[B->n2][0] = B->xy[B->n2][1] = 1;
        B->p3d[B->n2++] = b->id;
        dA[k] = pool[k] = a->x[2];
        dB[k] = pool[101 + k] = b->x[2] - 10;
        for (int j = 0; j < 3; j++) {
            xs[j][k] = a->x[j];
            xs[j][101 + k] = b->x[j];
        }
    }
    m->npts = 202;
    char dir[2048];
    for (int bin = 0; bin < 2; bin++) {
        sub_dir(bin ? "nf_bin" : "nf_txt", dir, sizeof dir);
        write_model(m, dir, "sparse/0", bin, 0);
        SceneOpts o = opts(0);
        o.test_every = 0; /* all three to train */
        Scene s;
        load_ok(&s, dir, &o);
        assert_int_equal(s.count[SPLIT_TRAIN], 3);
        double want[3][2] = {{0.9 * npct(dA, 101, 1), 1.1 * npct(dA, 101, 99)},
                             {0.9 * npct(dB, 101, 1), 1.1 * npct(dB, 101, 99)},
                             {0.9 * npct(pool, 202, 1), 1.1 * npct(pool, 202, 99)}};
        assert_true(fabs(want[0][0] - 0.9 * 2.01) < 1e-12 && fabs(want[1][1] - 1.1 * 5.98) < 1e-12);
        for (int i = 0; i < 3; i++) {
            const Camera *c = &s.cams[i];
            assert_int_equal(c->frame, m->imgs[i].id);
            if (fabs(c->near - want[i][0]) > 1e-5 || fabs(c->far - want[i][1]) > 1e-5)
                fail_msg("%s: near/far %.7g %.7g, want %.7g %.7g", c->name, c->near, c->far, want[i][0], want[i][1]);
        }
        assert_true(s.near == s.cams[0].near && s.far == s.cams[1].far);
        for (int j = 0; j < 3; j++) {
            double lo = npct(xs[j], 202, 1), hi = npct(xs[j], 202, 99), c = (lo + hi) / 2, h = 0.55 * (hi - lo);
            if (fabs(s.box_min[j] - (c - h)) > 1e-5 || fabs(s.box_max[j] - (c + h)) > 1e-5)
                fail_msg("box axis %d: %g..%g, want %g..%g", j, s.box_min[j], s.box_max[j], c - h, c + h);
        }
        scene_free(&s);
    }
    /* no image sees a point: each camera's bounds from all the points in front of it */
    m->pts[0].nt = 0;
    for (int k = 0; k < 101; k++) m->pts[k].nt = 0;
    m->imgs[1].n2 = 0;
    sub_dir("nf_none", dir, sizeof dir);
    write_model(m, dir, "sparse/0", 1, 0);
    SceneOpts o = opts(0);
    o.test_every = 0;
    Scene s;
    load_ok(&s, dir, &o);
    double dall[202];
    for (int k = 0; k < 202; k++) dall[k] = m->pts[k].x[2]; /* image A: R = I, t = 0 */
    assert_true(fabs(s.cams[0].near - 0.9 * npct(dall, 202, 1)) < 1e-5);
    assert_true(fabs(s.cams[0].far - 1.1 * npct(dall, 202, 99)) < 1e-5);
    scene_free(&s);
    /* no points at all */
    m->npts = 0;
    sub_dir("nf_empty", dir, sizeof dir);
    write_model(m, dir, "sparse/0", 0, 0);
    load_bad(dir, 0, "points3D.txt", "no 3D points");
    free(m);
}

// --- rays ------------------------------------------------------------------------------------------
/* A point on a pixel's ray (the project's rays, tests/ref/rays_ref.c) projects with COLMAP's
 * pose, intrinsics and distortion (every supported model) onto that pixel's centre
 * (x + 0.5, y + 0.5), at camera-z = t (a fisheye's unit directions: t times the
 * direction's camera z). */
static void test_rays(void **state) {
    (void)state;
    static const int mods[6] = {1, 0, 2, 4, 3, 5};
    TModel *m = make_model(12, mods, 6);
    char dir[2048];
    sub_dir("rays", dir, sizeof dir);
    write_model(m, dir, "sparse/0", 1, 0);
    SceneOpts o = opts(0);
    Scene s;
    load_ok(&s, dir, &o);
    float *cams = malloc(sizeof(float) * CAM_FLOATS * (size_t)s.ncam);
    scene_pack_cameras(&s, cams);
    static const int px[5][2] = {{0, 0}, {W - 1, 0}, {0, H - 1}, {W - 1, H - 1}, {7, 5}};
    double worst = 0;
    for (int i = 0; i < s.ncam; i++)
        for (int k = 0; k < 5; k++) {
            uint32_t ids[2] = {(uint32_t)i, (uint32_t)(px[k][1] * W + px[k][0])};
            float ro[3], rd[3], vd[3], nr, fr;
            ref_rays_gen(cams, ids, 1, ro, rd, vd, &nr, &fr);
            assert_true(nr == s.cams[i].near && fr == s.cams[i].far);
            const double *R = m->imgs[i].R;
            double zc = R[6] * rd[0] + R[7] * rd[1] + R[8] * rd[2]; /* the direction's camera z */
            if (s.cams[i].dist_model != CAM_DIST_FISHEYE) assert_true(fabs(zc - 1) < 1e-5);
            for (double t = 1.5; t < 6; t += 2) {
                double X[3] = {ro[0] + t * rd[0], ro[1] + t * rd[1], ro[2] + t * rd[2]}, u, v, z;
                project(m, &m->imgs[i], X, &u, &v, &z);
                double e = fmax(fabs(u - (px[k][0] + 0.5)), fabs(v - (px[k][1] + 0.5)));
                if (e > worst) worst = e;
                if (e > 1e-3 || fabs(z - t * zc) > 1e-5)
                    fail_msg("camera %d pixel (%d, %d) t %g: projects to (%.5f, %.5f) at z %.6f", i, px[k][0],
                             px[k][1], t, u, v, z);
            }
        }
    print_message("rays: worst reprojection error %.2g px\n", worst);
    free(cams);
    scene_free(&s);
    free(m);
}

// --- layouts and the warning ------------------------------------------------------------------------
static void test_model_dir(void **state) {
    (void)state;
    static const int mods[1] = {1};
    TModel *m = make_model(9, mods, 1);
    char dir[2048], out[2048], want[2300];
    const char *layouts[3] = {"sparse/0", "colmap/sparse/0", "sparse"};
    for (int l = 0; l < 3; l++) {
        char name[32];
        snprintf(name, sizeof name, "layout%d", l);
        sub_dir(name, dir, sizeof dir);
        write_model(m, dir, layouts[l], l != 1, 1);
        snprintf(want, sizeof want, "%s/%s", dir, layouts[l]);
        assert_non_null(colmap_model_dir(dir, out, sizeof out));
        assert_string_equal(out, want);
        SceneOpts o = opts(1);
        Scene s;
        load_ok(&s, dir, &o);
        check_scene(m, &s);
        scene_free(&s);
    }
    /* sparse/0 wins over sparse */
    snprintf(want, sizeof want, "%s/layout2/sparse/0", th_tmpdir());
    write_model(m, dir, "sparse/0", 1, 0);
    assert_string_equal(colmap_model_dir(dir, out, sizeof out), want);
    /* none: an empty sparse/, or nothing */
    sub_dir("layout_none/sparse/0", dir, sizeof dir);
    snprintf(dir, sizeof dir, "%s/layout_none", th_tmpdir());
    assert_null(colmap_model_dir(dir, out, sizeof out));
    load_bad(dir, 0, "layout_none", "no COLMAP model");
    assert_null(colmap_model_dir("/nonexistent/clnerf", out, sizeof out));
    free(m);
}

/* stderr of scene_load_colmap(dir), into buf. */
static int load_capture(const char *dir, char *buf, size_t n) {
    char p[2300];
    snprintf(p, sizeof p, "%s/stderr.txt", th_tmpdir());
    fflush(stderr);
    int saved = dup(2), fd = open(p, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    assert_true(saved >= 0 && fd >= 0);
    dup2(fd, 2);
    close(fd);
    SceneOpts o = opts(0);
    Scene s;
    int rc = scene_load_colmap(&s, dir, &o);
    fflush(stderr);
    dup2(saved, 2);
    close(saved);
    if (!rc) scene_free(&s);
    size_t len = 0;
    char *t = cn_read_file(p, &len);
    assert_non_null(t);
    snprintf(buf, n, "%s", t);
    free(t);
    return rc;
}

/* The lens of every model into Camera.dist_model/dist (SIMPLE_RADIAL k and RADIAL k1 k2
 * as OPENCV k1 k2, OPENCV k1 k2 p1 p2, OPENCV_FISHEYE k1..k4; zero coefficients: none,
 * but a fisheye stays one), and no warning on stderr any more. */
static void test_distortion_lens(void **state) {
    (void)state;
    char dir[2048], err[4096];
    static const int pin[2] = {0, 1}, dist[5] = {1, 2, 4, 3, 5};
    TModel *m = make_model(8, pin, 2);
    sub_dir("warn_none", dir, sizeof dir);
    write_model(m, dir, "sparse/0", 1, 0);
    assert_int_equal(load_capture(dir, err, sizeof err), 0);
    assert_string_equal(err, "");
    free(m);
    m = make_model(10, dist, 5);
    for (int txt = 0; txt < 2; txt++) {
        sub_dir(txt ? "lens_txt" : "lens_bin", dir, sizeof dir);
        write_model(m, dir, "sparse/0", !txt, 0);
        assert_int_equal(load_capture(dir, err, sizeof err), 0);
        assert_string_equal(err, "");
        SceneOpts o = opts(0);
        Scene s;
        load_ok(&s, dir, &o);
        for (int i = 0; i < s.ncam; i++) {
            const TImg *im = NULL;
            for (int k = 0; k < m->nimg; k++)
                if (!strcmp(m->imgs[k].name, s.cams[i].name)) im = &m->imgs[k];
            assert_non_null(im);
            const TCam *tc = tcam(m, im->cam);
            const float *d = s.cams[i].dist;
            switch (tc->model) {
            case 1:
                assert_int_equal(s.cams[i].dist_model, CAM_DIST_NONE);
                for (int k = 0; k < 8; k++) assert_true(d[k] == 0);
                break;
            case 2:
                assert_int_equal(s.cams[i].dist_model, CAM_DIST_OPENCV);
                assert_true(d[0] == (float)tc->p[3] && d[1] == 0 && d[4] == 0 && d[5] == 0);
                break;
            case 3:
                assert_int_equal(s.cams[i].dist_model, CAM_DIST_OPENCV);
                assert_true(d[0] == (float)tc->p[3] && d[1] == (float)tc->p[4] && d[2] == 0 && d[4] == 0);
                break;
            case 4:
                assert_int_equal(s.cams[i].dist_model, CAM_DIST_OPENCV);
                assert_true(d[0] == (float)tc->p[4] && d[1] == (float)tc->p[5] && d[2] == 0 && d[3] == 0 &&
                            d[4] == (float)tc->p[6] && d[5] == (float)tc->p[7]);
                break;
            case 5:
                assert_int_equal(s.cams[i].dist_model, CAM_DIST_FISHEYE);
                for (int k = 0; k < 4; k++) assert_true(d[k] == (float)tc->p[4 + k]);
                assert_true(d[4] == 0 && d[5] == 0);
                break;
            default: fail();
            }
        }
        scene_free(&s);
    }
    /* zero coefficients: no lens, except the fisheye (an equidistant projection) */
    m->cams[1].p[3] = 0;
    m->cams[2].p[4] = m->cams[2].p[5] = m->cams[2].p[6] = m->cams[2].p[7] = 0;
    m->cams[3].p[3] = m->cams[3].p[4] = 0;
    m->cams[4].p[4] = m->cams[4].p[5] = m->cams[4].p[6] = m->cams[4].p[7] = 0;
    write_model(m, dir, "sparse/0", 0, 0);
    SceneOpts o = opts(0);
    Scene s;
    load_ok(&s, dir, &o);
    int nfish = 0;
    for (int i = 0; i < s.ncam; i++) {
        nfish += s.cams[i].dist_model == CAM_DIST_FISHEYE;
        assert_true(s.cams[i].dist_model == CAM_DIST_NONE || s.cams[i].dist_model == CAM_DIST_FISHEYE);
        for (int k = 0; k < 8; k++) assert_true(s.cams[i].dist[k] == 0);
    }
    assert_int_equal(nfish, 2); /* images 4 and 9 use the fisheye camera */
    scene_free(&s);
    /* a lens that does not invert over the image: one line naming the cameras file */
    m->cams[2].p[4] = -2.0; /* OPENCV k1 = -2: the radius folds back inside the image */
    write_model(m, dir, "sparse/0", 0, 0);
    char want[2300];
    snprintf(want, sizeof want, "%s/sparse/0/cameras.txt: k1..: the lens distortion cannot be inverted", dir);
    load_bad(dir, 0, want, "OPENCV k1 -2");
    free(m);
}

// --- bad input ---------------------------------------------------------------------------------------
/* A small model (2 cameras, 3 images, 150 points) in .bin; returns its three files' bytes. */
static TModel *small_model(void) {
    static const int mods[2] = {4, 0};
    TModel *m = make_model(3, mods, 2);
    /* keep few 2D points and track elements so the prefix loop stays quick */
    m->npts = 6;
    observe(m, -1);
    return m;
}

static void test_truncated_bin(void **state) {
    (void)state;
    TModel *m = small_model();
    char dir[2048], md[2300];
    sub_dir("trunc", dir, sizeof dir);
    write_model(m, dir, "sparse/0", 1, 0);
    snprintf(md, sizeof md, "%s/sparse/0", dir);
    SceneOpts o = opts(0);
    Scene s;
    load_ok(&s, dir, &o);
    scene_free(&s);
    const char *files[3] = {"cameras.bin", "images.bin", "points3D.bin"};
    int tested = 0;
    for (int f = 0; f < 3; f++) {
        Buf b = {0, 0, 0};
        if (f == 0) bin_cameras(m, &b);
        else if (f == 1) bin_images(m, &b);
        else bin_points(m, &b);
        for (size_t len = 0; len < b.n; len++) {
            Buf p = {b.b, len, len};
            write_buf(md, files[f], &p);
            load_bad(dir, 0, files[f], NULL);
            tested++;
        }
        /* one byte too many */
        put_le(&b, 0, 1);
        write_buf(md, files[f], &b);
        load_bad(dir, 0, files[f], "unexpected bytes");
        b.n--;
        write_buf(md, files[f], &b);
        free(b.b);
    }
    print_message("truncated: %d prefixes rejected\n", tested);
    load_ok(&s, dir, &o);
    scene_free(&s);
    free(m);
}

static void test_bad_bin(void **state) {
    (void)state;
    TModel *m = small_model();
    char dir[2048], md[2300];
    sub_dir("badbin", dir, sizeof dir);
    snprintf(md, sizeof md, "%s/sparse/0", dir);
    write_model(m, dir, "sparse/0", 1, 1);
    Buf b = {0, 0, 0};
    /* unknown model id, unsupported model, bad sizes, bad focal, absurd camera count */
    bin_cameras(m, &b);
    patch_le(&b, 12, 99, 4);
    write_buf(md, "cameras.bin", &b);
    load_bad(dir, 0, "cameras.bin", "unknown camera MODEL_ID 99");
    patch_le(&b, 12, 6, 4);
    write_buf(md, "cameras.bin", &b);
    load_bad(dir, 0, "cameras.bin", "FULL_OPENCV (MODEL_ID 6) is not supported");
    patch_le(&b, 12, (uint64_t)-1, 4);
    write_buf(md, "cameras.bin", &b);
    load_bad(dir, 0, "cameras.bin", "MODEL_ID -1");
    patch_le(&b, 12, 4, 4);
    patch_le(&b, 16, 1ull << 40, 8);
    write_buf(md, "cameras.bin", &b);
    load_bad(dir, 0, "cameras.bin", "not an image size");
    patch_le(&b, 16, W, 8);
    double negf = -3;
    uint64_t u;
    memcpy(&u, &negf, 8);
    patch_le(&b, 32, u, 8);
    write_buf(md, "cameras.bin", &b);
    load_bad(dir, 0, "cameras.bin", "focal length");
    double nan = NAN;
    memcpy(&u, &nan, 8);
    patch_le(&b, 48, u, 8);
    write_buf(md, "cameras.bin", &b);
    load_bad(dir, 0, "cameras.bin", "not finite");
    patch_le(&b, 0, 1ull << 62, 8);
    write_buf(md, "cameras.bin", &b);
    load_bad(dir, 0, "cameras.bin", "cannot fit");
    b.n = 0;
    bin_cameras(m, &b);
    write_buf(md, "cameras.bin", &b);
    /* duplicate camera id */
    m->cams[1].id = m->cams[0].id;
    b.n = 0;
    bin_cameras(m, &b);
    write_buf(md, "cameras.bin", &b);
    load_bad(dir, 0, "cameras.bin", "appears twice");
    m->cams[1].id = 13;
    b.n = 0;
    bin_cameras(m, &b);
    write_buf(md, "cameras.bin", &b);
    /* images: absurd counts, no NUL in the name */
    b.n = 0;
    bin_images(m, &b);
    patch_le(&b, 0, 1ull << 61, 8);
    write_buf(md, "images.bin", &b);
    load_bad(dir, 0, "images.bin", "cannot fit");
    patch_le(&b, 0, (uint64_t)m->nimg, 8);
    size_t name_at = 8 + 64, np_at = name_at + strlen(timg_by_id(m, 1)->name) + 1;
    patch_le(&b, np_at, 1ull << 59, 8);
    write_buf(md, "images.bin", &b);
    load_bad(dir, 0, "images.bin", "points2D cannot fit");
    patch_le(&b, 0, 1, 8); /* one record, so the count fits and the name is read */
    Buf nonul = {b.b, np_at - 1, 0};
    write_buf(md, "images.bin", &nonul);
    load_bad(dir, 0, "images.bin", "NUL");
    /* points: absurd track length, NaN coordinate */
    b.n = 0;
    bin_images(m, &b);
    write_buf(md, "images.bin", &b);
    b.n = 0;
    bin_points(m, &b);
    patch_le(&b, 8 + 43, 1ull << 60, 8);
    write_buf(md, "points3D.bin", &b);
    load_bad(dir, 0, "points3D.bin", "track elements cannot fit");
    b.n = 0;
    bin_points(m, &b);
    patch_le(&b, 8 + 8 + 8, u, 8);
    write_buf(md, "points3D.bin", &b);
    load_bad(dir, 0, "points3D.bin", "XYZ[1]");
    b.n = 0;
    bin_points(m, &b);
    write_buf(md, "points3D.bin", &b);
    free(b.b);
    SceneOpts o = opts(1);
    Scene s;
    load_ok(&s, dir, &o);
    scene_free(&s);
    free(m);
}

/* Rewrites the model (bin or txt) after a change to it, expects an error. */
static void model_bad(const TModel *m, const char *dir, int bin, int images, const char *f1, const char *f2) {
    write_model(m, dir, "sparse/0", bin, 0);
    load_bad(dir, images, f1, f2);
}

static void test_bad_model(void **state) {
    (void)state;
    TModel *m = small_model();
    char dir[2048];
    for (int bin = 0; bin < 2; bin++) {
        sub_dir(bin ? "badm_bin" : "badm_txt", dir, sizeof dir);
        const char *fi = bin ? "images.bin" : "images.txt";
        write_model(m, dir, "sparse/0", bin, 1);
        TImg *im = &m->imgs[1], save = *im;
        /* a camera id that does not exist */
        im->cam = 77;
        model_bad(m, dir, bin, 0, fi, "CAMERA_ID 77 is not in");
        *im = save;
        /* NaN in the pose */
        im->q[1] = NAN;
        model_bad(m, dir, bin, 0, fi, "QX is not finite");
        *im = save;
        im->t[2] = INFINITY;
        model_bad(m, dir, bin, 0, fi, "TZ");
        *im = save;
        /* not a unit quaternion; within 1e-3 of one it is normalised */
        for (int k = 0; k < 4; k++) im->q[k] *= 1.5;
        model_bad(m, dir, bin, 0, fi, "not a unit quaternion (norm 1.5)");
        for (int k = 0; k < 4; k++) im->q[k] = save.q[k] * 1.0008;
        write_model(m, dir, "sparse/0", bin, 0);
        SceneOpts o = opts(1);
        Scene s;
        load_ok(&s, dir, &o);
        int found = 0;
        for (int i = 0; i < s.ncam; i++)
            if (s.cams[i].frame == im->id) {
                found = 1;
                assert_true(th_allclose_d("normalised q", s.cams[i].c2w_orig, im->c2w, 16, 1e-9, 0));
            }
        assert_true(found);
        scene_free(&s);
        *im = save;
        /* duplicate ids, duplicate names */
        im->id = m->imgs[0].id;
        model_bad(m, dir, bin, 0, fi, "appears twice");
        *im = save;
        snprintf(im->name, sizeof im->name, "%s", m->imgs[0].name);
        model_bad(m, dir, bin, 0, fi, "appears twice");
        *im = save;
        /* a missing image; fine without images */
        write_model(m, dir, "sparse/0", bin, 0);
        char p[2300];
        snprintf(p, sizeof p, "%s/images/%s", dir, im->name);
        assert_int_equal(remove(p), 0);
        load_bad(dir, 1, p, "not found");
        o = opts(0);
        load_ok(&s, dir, &o);
        scene_free(&s);
        /* only the test split's images wanted: the missing train image does not matter */
        o = opts(1);
        o.splits_mask = 1 << SPLIT_TEST;
        load_ok(&s, dir, &o);
        assert_int_equal(s.cams[1].split, SPLIT_TRAIN);
        assert_null(s.cams[1].rgb);
        assert_non_null(s.cams[0].rgb);
        scene_free(&s);
        /* a missing file of the model */
        char q[2300];
        snprintf(q, sizeof q, "%s/sparse/0/points3D.%s", dir, bin ? "bin" : "txt");
        assert_int_equal(remove(q), 0);
        load_bad(dir, 0, q, NULL);
    }
    free(m);
}

static void test_bad_txt(void **state) {
    (void)state;
    TModel *m = small_model();
    char dir[2048], md[2300];
    sub_dir("badtxt", dir, sizeof dir);
    snprintf(md, sizeof md, "%s/sparse/0", dir);
    write_model(m, dir, "sparse/0", 0, 0);
    SceneOpts o = opts(0);
    Scene s;
    load_ok(&s, dir, &o);
    scene_free(&s);
    char *cams = txt_cameras(m), *imgs = txt_images(m), *pts = txt_points(m);
    static const struct {
        int file; /* 0 cameras 1 images 2 points */
        const char *text, *f1, *f2;
    } rows[] = {
        {0, "# c\n10 PINHOLE 16 12 10 10 8\n", "line 2", "PARAMS[3] (PINHOLE has 4): missing"},
        {0, "10 PINHOLE 16 12 10 10 8 6 1\n", "line 1", "unexpected '1' after the 4 PARAMS of PINHOLE"},
        {0, "\n\n10 FISHY 16 12 10 10 8 6\n", "line 3", "unknown camera model 'FISHY'"},
        {0, "10 FOV 16 12 10 10 8 6 0.1\n", "line 1", "FOV (MODEL_ID 7) is not supported"},
        {0, "10 PINHOLE 16 twelve 10 10 8 6\n", "line 1", "HEIGHT: expected an integer, got 'twelve'"},
        {0, "10 PINHOLE 16 0 10 10 8 6\n", "line 1", "not an image size"},
        {0, "10 PINHOLE 16 12 10 nan 8 6\n", "line 1", "PARAMS[1] is not finite"},
        {0, "-4 PINHOLE 16 12 10 10 8 6\n", "line 1", "CAMERA_ID: -4 is outside"},
        {0, "10 PINHOLE 16 12 10 10 8 6\n10 PINHOLE 16 12 10 10 8 6\n", "cameras.txt", "appears twice"},
        {0, "10 PINHOLE 16 12 10 10 8 6\0junk\n", "line 1", "NUL byte"},
        {1, "# x\n1 1 0 0 0 0 0 1 10\n\n", "line 2", "NAME is empty"},
        {1, "1 1 0 zero 0 0 0 1 10 a.png\n\n", "line 1", "QY: expected a number, got 'zero'"},
        {1, "1 1 0 0 0 0 0 1 10 a.png\n1.0 2.0\n", "line 2", "POINTS2D POINT3D_ID: missing"},
        {1, "1 1 0 0 0 0 0 1 10 a.png\n1.0 2.0 x\n", "line 2", "expected an integer, got 'x'"},
        {1, "1 1 0 0 0 0 0 1\n", "line 1", "CAMERA_ID: missing"},
        {0, "# no cameras\n", "images.txt", "is not in"},
        {1, "# no images\n", "images.txt", "no images"},
        {2, "", "points3D.txt", "no 3D points"},
        {2, "1 0 0 0 1 2 3 0.5 1\n", "line 1", "TRACK POINT2D_IDX: missing"},
        {2, "# p\n1 0 0 0 1 2 3\n", "line 2", "ERROR: missing"},
        {2, "1 0 0 inf 1 2 3 0.5\n", "line 1", "Z: inf is not a finite coordinate"},
        {2, "1 0 0 0 1 2 3 0.5\n1 1 1 1 1 2 3 0.5\n", "points3D.txt", "POINT3D_ID 1 appears twice"},
    };
    const char *names[3] = {"cameras.txt", "images.txt", "points3D.txt"};
    for (size_t r = 0; r < sizeof rows / sizeof *rows; r++) {
        char p[2400];
        snprintf(p, sizeof p, "%s/%s", md, names[rows[r].file]);
        size_t len = strlen(rows[r].text);
        if (strstr(rows[r].f2, "NUL")) len += 6; /* the row with a NUL byte inside */
        assert_int_equal(th_write_bytes(p, rows[r].text, len), 0);
        load_bad(dir, 0, rows[r].f1, rows[r].f2);
        if (!strstr(cn_errmsg(), names[rows[r].file])) fail_msg("message lacks %s: %s", names[rows[r].file], cn_errmsg());
        write_str(md, "cameras.txt", cams);
        write_str(md, "images.txt", imgs);
        write_str(md, "points3D.txt", pts);
    }
    /* CRLF line ends, a name with a space, an image whose POINTS2D line is the file's end */
    Str t = {0, 0, 0};
    for (const char *c = imgs; *c; c++) sput(&t, *c == '\n' ? "\r\n" : "%c", *c);
    write_str(md, "images.txt", t.s);
    load_ok(&s, dir, &o);
    scene_free(&s);
    free(t.s);
    char one[512];
    snprintf(one, sizeof one, "%d %.17g %.17g %.17g %.17g 0 0 5 %d my image.png", m->imgs[0].id, 1.0, 0.0, 0.0, 0.0,
             m->cams[0].id);
    write_str(md, "images.txt", one);
    write_str(md, "points3D.txt", "7 0 0 0 1 2 3 0.5\n");
    o.test_every = 0;
    load_ok(&s, dir, &o);
    assert_int_equal(s.ncam, 1);
    assert_string_equal(s.cams[0].name, "my image.png");
    assert_true(fabsf(s.cams[0].near - 4.5f) < 1e-6f); /* the point at depth 5 */
    scene_free(&s);
    free(cams);
    free(imgs);
    free(pts);
    free(m);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_poses_and_models),
        cmocka_unit_test(test_known_pose),
        cmocka_unit_test(test_bin_equals_txt),
        cmocka_unit_test(test_downscale),
        cmocka_unit_test(test_near_far),
        cmocka_unit_test(test_rays),
        cmocka_unit_test(test_model_dir),
        cmocka_unit_test(test_distortion_lens),
        cmocka_unit_test(test_truncated_bin),
        cmocka_unit_test(test_bad_bin),
        cmocka_unit_test(test_bad_model),
        cmocka_unit_test(test_bad_txt),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
