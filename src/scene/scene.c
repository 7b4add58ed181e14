/* scene.c - what every dataset format shares: format detection and dispatch,
 * JSON helpers whose errors name the file and field, pose validation, --downscale,
 * the normalised poses, image decoding and compositing, and the packed camera
 * records for kernels/rays.cl. Conventions: ../shared/docs/nerf-reference.md §1. */
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../img/image.h"
#include "../util/util.h"
#include "colmap.h"
#include "llff.h"
#include "distort.h"
#include "scene.h"
#include "scene_int.h"

const char *const split_names[NSPLIT] = {"train", "val", "test"};

void scene_opts_default(SceneOpts *o) {
    memset(o, 0, sizeof *o);
    o->dataset_type = NULL;
    o->white_bkgd = 1;
    o->downscale = 1;
    o->load_images = 1;
    o->splits_mask = 0;
    o->test_every = 8;
    o->pixel_offset = -1;
    o->pick_split = -1;
}

// --- JSON ------------------------------------------------------------------------
json_t *sj_load(const char *path) {
    if (cn_is_dir(path)) { cn_err(CN_EINPUT, "%s: is a directory, not a JSON file", path); return NULL; }
    if (!cn_file_exists(path)) { cn_err(CN_EINPUT, "%s: file not found", path); return NULL; }
    json_error_t e;
    json_t *j = json_load_file(path, JSON_REJECT_DUPLICATES, &e);
    if (!j) {
        if (e.line > 0)
            cn_err(CN_EINPUT, "%s: malformed JSON at line %d column %d: %s", path, e.line, e.column, e.text);
        else
            cn_err(CN_EINPUT, "%s: cannot read JSON: %s", path, e.text);
        return NULL;
    }
    if (!json_is_object(j)) {
        json_decref(j);
        cn_err(CN_EINPUT, "%s: the top level is not a JSON object", path);
        return NULL;
    }
    return j;
}

static const char *field_name(char *buf, size_t n, const char *ctx, const char *key) {
    if (ctx && *ctx) snprintf(buf, n, "%s.%s", ctx, key);
    else snprintf(buf, n, "%s", key);
    return buf;
}

int sj_num(const json_t *obj, const char *key, double *out, int required, const char *file, const char *ctx) {
    char f[256];
    json_t *v = json_object_get(obj, key);
    if (!v) {
        if (!required) return 1;
        return cn_err(CN_EINPUT, "%s: %s: missing", file, field_name(f, sizeof f, ctx, key));
    }
    if (!json_is_number(v))
        return cn_err(CN_EINPUT, "%s: %s: expected a number", file, field_name(f, sizeof f, ctx, key));
    double x = json_number_value(v);
    if (!isfinite(x)) return cn_err(CN_EINPUT, "%s: %s: not finite", file, field_name(f, sizeof f, ctx, key));
    *out = x;
    return 0;
}

int sj_vec(const json_t *v, double *out, int n, const char *file, const char *field) {
    if (!json_is_array(v) || (int)json_array_size(v) != n)
        return cn_err(CN_EINPUT, "%s: %s: expected an array of %d numbers", file, field, n);
    for (int i = 0; i < n; i++) {
        json_t *x = json_array_get(v, i);
        if (!json_is_number(x))
            return cn_err(CN_EINPUT, "%s: %s[%d]: expected a number", file, field, i);
        out[i] = json_number_value(x);
        if (!isfinite(out[i])) return cn_err(CN_EINPUT, "%s: %s[%d]: not finite", file, field, i);
    }
    return 0;
}

int sj_mat4(const json_t *v, double out[16], const char *file, const char *field) {
    size_t rows = json_is_array(v) ? json_array_size(v) : 0;
    if (rows != 4 && rows != 3)
        return cn_err(CN_EINPUT, "%s: %s: expected a 4x4 (or 3x4) matrix", file, field);
    char f[300];
    for (size_t r = 0; r < rows; r++) {
        snprintf(f, sizeof f, "%s[%zu]", field, r);
        int rc = sj_vec(json_array_get(v, r), out + 4 * r, 4, file, f);
        if (rc) return rc;
    }
    if (rows == 3) { out[12] = out[13] = out[14] = 0; out[15] = 1; }
    return 0;
}

// --- the scene -------------------------------------------------------------------
void scene_init(Scene *s, const char *format, const char *dir, const char *source, const SceneOpts *o,
                int pixel_offset, int normalize_dirs, int ray_box) {
    memset(s, 0, sizeof *s);
    snprintf(s->format, sizeof s->format, "%s", format);
    snprintf(s->dir, sizeof s->dir, "%s", dir);
    snprintf(s->source, sizeof s->source, "%s", source ? source : dir);
    s->white_bkgd = o->white_bkgd;
    s->pixel_offset = o->pixel_offset >= 0 ? o->pixel_offset : pixel_offset;
    s->normalize_dirs = normalize_dirs;
    s->ray_box = ray_box;
    s->aabb_scale = 1.0f;
    s->bounds = SCENE_BOUNDS_FIXED;
    s->near = 2.0f;
    s->far = 6.0f;
    for (int k = 0; k < 3; k++) {
        s->box_min[k] = -1.5f;
        s->box_max[k] = 1.5f;
        s->norm_scale[k] = 1.0f;
        s->norm_offset[k] = 0.0f;
    }
}

// --- cameras -------------------------------------------------------------------
Camera *scene_add_camera(Scene *s, int split, int frame) {
    s->cams = cn_realloc(s->cams, sizeof(Camera) * (size_t)(s->ncam + 1));
    Camera *c = &s->cams[s->ncam++];
    memset(c, 0, sizeof *c);
    c->split = split;
    c->frame = frame;
    return c;
}

void scene_set_file(Camera *c, const char *dir, const char *rel) {
    while (rel[0] == '.' && rel[1] == '/') rel += 2;
    if (rel[0] == '/') snprintf(c->file, sizeof c->file, "%s", rel);
    else cn_path_join(c->file, sizeof c->file, dir, rel);
    const char *b = strrchr(c->file, '/');
    b = b ? b + 1 : c->file;
    size_t n = strlen(b) < sizeof c->name ? strlen(b) : sizeof c->name - 1;
    memcpy(c->name, b, n);
    c->name[n] = 0;
}

int scene_check_pose(const double m[16], const char *file, const char *field) {
    for (int i = 0; i < 16; i++) {
        if (!isfinite(m[i]))
            return cn_err(CN_EINPUT, "%s: %s: element %d is not finite", file, field, i);
        if (fabs(m[i]) > 1e30)
            return cn_err(CN_EINPUT, "%s: %s: element %d (%g) is beyond single precision", file, field, i, m[i]);
    }
    if (fabs(m[12]) > 1e-4 || fabs(m[13]) > 1e-4 || fabs(m[14]) > 1e-4 || fabs(m[15] - 1) > 1e-4)
        return cn_err(CN_EINPUT, "%s: %s: bottom row is %g %g %g %g, not 0 0 0 1", file, field, m[12], m[13],
                      m[14], m[15]);
    double worst = 0; /* max |R^T R - I| */
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) {
            double d = 0;
            for (int r = 0; r < 3; r++) d += m[r * 4 + a] * m[r * 4 + b];
            d -= a == b;
            if (fabs(d) > worst) worst = fabs(d);
        }
    if (worst > 1e-3)
        return cn_err(CN_EINPUT, "%s: %s: rotation is not orthonormal (max |R^T R - I| = %.3g > 1e-3)", file,
                      field, worst);
    double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                 m[2] * (m[4] * m[9] - m[5] * m[8]);
    if (fabs(det - 1) > 1e-3)
        return cn_err(CN_EINPUT, "%s: %s: rotation has determinant %.4g, not +1 (a reflection)", file, field, det);
    return 0;
}

void scene_box_bounds(const float o[3], const float bmin[3], const float bmax[3], float near_min, float *near,
                      float *far) {
    double in2 = 0, out2 = 0;
    for (int k = 0; k < 3; k++) {
        double q = o[k] < bmin[k] ? bmin[k] : o[k] > bmax[k] ? bmax[k] : o[k];
        in2 += (o[k] - q) * (o[k] - q);
        double a = fabs(o[k] - bmin[k]), b = fabs(o[k] - bmax[k]);
        out2 += (a > b ? a : b) * (a > b ? a : b);
    }
    float n = (float)sqrt(in2), f = (float)sqrt(out2);
    *near = n > near_min ? n : near_min;
    *far = f > *near ? f : *near * 2;
}

int scene_pick(const Scene *s, int split, int every, int most, int *idx) {
    if (every < 1) every = 1;
    int n = 0;
    for (int i = 0, k = 0; i < s->ncam && (most <= 0 || n < most); i++) {
        if (split >= 0 && s->cams[i].split != split) continue;
        if (k++ % every) continue;
        if (idx) idx[n] = i;
        n++;
    }
    return n;
}

int scene_spread(int n, int views) { return views > 0 && n > views ? n / views : 1; }

int scene_wants_images(const SceneOpts *o, int split) {
    return o->load_images && (o->splits_mask == 0 || (o->splits_mask >> split) & 1);
}

// --- finishing: sizes, downscale, normalised poses, pixels ---------------------
static int check_sizes(const Scene *s) {
    const Camera *c0 = &s->cams[0];
    for (int i = 0; i < s->ncam; i++) {
        const Camera *c = &s->cams[i];
        if (c->w <= 0 || c->h <= 0 || c->w > 16384 || c->h > 16384)
            return cn_err(CN_EINPUT, "%s: image size %dx%d is outside 1..16384", c->file, c->w, c->h);
        if (c->w != c0->w || c->h != c0->h)
            return cn_err(CN_EINPUT, "%s: image is %dx%d but %s is %dx%d (all images must have one size)", c->file,
                          c->w, c->h, c0->name, c0->w, c0->h);
        if (!(c->fx > 0) || !(c->fy > 0) || !isfinite(c->fx) || !isfinite(c->fy) || !isfinite(c->cx) ||
            !isfinite(c->cy))
            return cn_err(CN_EINPUT, "%s: intrinsics fx %g fy %g cx %g cy %g are not valid", c->file, c->fx, c->fy,
                          c->cx, c->cy);
        if (!(c->near > 0) || !(c->far > c->near) || !isfinite(c->far))
            return cn_err(CN_EINPUT, "%s: bounds near %g far %g are not valid (0 < near < far)", c->file, c->near,
                          c->far);
    }
    return 0;
}

static int normalise_pose(const Scene *s, Camera *c) {
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) c->c2w[r * 4 + k] = (float)(s->norm_scale[r] * c->c2w_orig[r * 4 + k]);
        c->c2w[r * 4 + 3] = (float)(s->norm_scale[r] * c->c2w_orig[r * 4 + 3] + s->norm_offset[r]);
    }
    for (int i = 0; i < 12; i++)
        if (!isfinite(c->c2w[i])) return cn_err(CN_EINPUT, "%s: normalised pose is not finite", c->file);
    return 0;
}

#define IMAGE_SIZE_FMT "image is %dx%d, the cameras say %dx%d"

/* 0 when the file (w x h) is the camera's size times factor, else CN_EINPUT "<path>: " and
 * what_fmt's text (the file's size, then the expected one). */
static int size_check(const char *path, int w, int h, const Camera *c, int factor, const char *what_fmt) {
    if (w == c->w * factor && h == c->h * factor) return 0;
    char what[160];
    snprintf(what, sizeof what, what_fmt, w, h, c->w * factor, c->h * factor);
    return cn_err(CN_EINPUT, "%s: %s", path, what);
}

/* Reads path, checks it is the camera's size times factor (else CN_EINPUT with
 * what_fmt: "<what> is %dx%d, ... %dx%d", the file's then the expected size) and
 * box-downscales it by factor. */
static int read_scaled(const char *path, const Camera *c, int factor, const char *what_fmt, Image *out) {
    Image im, sm;
    int rc = img_read(path, &im);
    if (rc) return rc;
    if ((rc = size_check(path, im.w, im.h, c, factor, what_fmt)) != 0) {
        img_free(&im);
        return rc;
    }
    if (factor > 1) {
        rc = img_downscale(&im, factor, &sm);
        img_free(&im);
        if (rc) return rc;
        im = sm;
    }
    *out = im;
    return 0;
}

/* A camera whose pixels are not decoded (SceneOpts.probe_rest): its file's header, and
 * the size check of read_scaled. */
static int probe_pixels(const Camera *c, int factor) {
    int w, h, ch, rc = img_probe(c->file, &w, &h, &ch);
    return rc ? rc : size_check(c->file, w, h, c, factor, IMAGE_SIZE_FMT);
}

/* Decodes one camera's image: full size check, area downscale of all channels
 * (RGBA before compositing), then RGB (+ alpha). */
static int load_pixels(const Scene *s, Camera *c, int factor, int use_alpha) {
    Image im;
    int rc = read_scaled(c->file, c, factor, IMAGE_SIZE_FMT, &im);
    if (rc) return rc;
    size_t n = (size_t)c->w * c->h;
    int ch = im.c, grey = ch < 3, ac = ch == 2 ? 1 : ch >= 4 ? 3 : -1;
    c->rgb = cn_malloc(n * 3 * sizeof(float));
    if (ac >= 0) c->alpha = cn_malloc(n * sizeof(float));
    float bg = s->white_bkgd ? 1.0f : 0.0f;
    for (size_t p = 0; p < n; p++) {
        const float *q = im.px + p * ch;
        float a = ac >= 0 ? q[ac] : 1.0f;
        for (int k = 0; k < 3; k++) {
            float v = q[grey ? 0 : k];
            c->rgb[p * 3 + k] = use_alpha && ac >= 0 ? v * a + bg * (1.0f - a) : v;
        }
        if (ac >= 0) c->alpha[p] = a;
    }
    img_free(&im);
    return 0;
}

/* The cameras' images, decoded by up to one thread a core (PNG/JPEG decoding is
 * most of a scene's load: 3.3 s for lego_400's 138 images on one core). The cameras are
 * handed out in order from one counter; after a failure no new one is taken, so every
 * camera before it has been loaded and the error reported is the first camera's that
 * fails, as a serial loop would report (errors are per thread: util.c). */
typedef struct {
    Scene *s;
    const SceneOpts *o;
    int factor, use_alpha;
    atomic_int next, failed;
    int *rc;     /* per camera */
    char **msg;  /* per camera, the error's text */
    unsigned char *skip; /* per camera: not picked (SceneOpts.pick_every, pick_max) */
} PixelJobs;

static void *pixel_worker(void *arg) {
    PixelJobs *J = arg;
    for (;;) {
        if (atomic_load(&J->failed)) break;
        int i = atomic_fetch_add(&J->next, 1);
        if (i >= J->s->ncam) break;
        Camera *c = &J->s->cams[i];
        if (c->no_image) continue;
        int decode = scene_wants_images(J->o, c->split) && !J->skip[i];
        if (!decode && (c->header_read || !(J->o->probe_rest && J->o->load_images))) continue;
        int rc = decode ? load_pixels(J->s, c, J->factor, J->use_alpha) : probe_pixels(c, J->factor);
        if (rc) {
            J->rc[i] = rc;
            J->msg[i] = strdup(cn_errmsg());
            cn_errclear();
            atomic_store(&J->failed, 1);
        }
    }
    return NULL;
}

static int load_all_pixels(Scene *s, const SceneOpts *o, int factor, int use_alpha) {
    PixelJobs J = {.s = s, .o = o, .factor = factor, .use_alpha = use_alpha};
    atomic_init(&J.next, 0);
    atomic_init(&J.failed, 0);
    J.rc = cn_calloc((size_t)s->ncam, sizeof *J.rc);
    J.msg = cn_calloc((size_t)s->ncam, sizeof *J.msg);
    J.skip = cn_calloc((size_t)s->ncam, 1);
    int *idx = cn_malloc((size_t)s->ncam * sizeof *idx);
    for (int sp = 0; sp < NSPLIT; sp++) {
        int pv = o->pick_views, every = pv > 0 ? scene_spread(s->count[sp], pv) : o->pick_every;
        int most = pv > 0 ? pv : o->pick_max;
        if ((o->pick_split >= 0 && o->pick_split != sp) || (every <= 1 && most <= 0)) continue;
        for (int i = 0; i < s->ncam; i++) J.skip[i] |= s->cams[i].split == sp;
        for (int k = 0, n = scene_pick(s, sp, every, most, idx); k < n; k++) J.skip[idx[k]] = 0;
    }
    free(idx);
    long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
    int nt = ncpu < 1 ? 1 : ncpu > 16 ? 16 : (int)ncpu;
    if (nt > s->ncam) nt = s->ncam;
    pthread_t th[16];
    int started = 0;
    for (int t = 1; t < nt; t++) {
        if (pthread_create(&th[started], NULL, pixel_worker, &J) != 0) break;
        started++;
    }
    pixel_worker(&J);
    for (int t = 0; t < started; t++) pthread_join(th[t], NULL);
    int rc = 0;
    for (int i = 0; i < s->ncam; i++) {
        if (J.rc[i] && !rc) rc = cn_err(J.rc[i], "%s", J.msg[i] ? J.msg[i] : "cannot load the image");
        free(J.msg[i]);
    }
    free(J.rc);
    free(J.msg);
    free(J.skip);
    return rc;
}

void scene_camera_bounds(Scene *s) {
    if (s->bounds == SCENE_BOUNDS_FIXED) {
        for (int i = 0; i < s->ncam; i++) {
            s->cams[i].near = s->near;
            s->cams[i].far = s->far;
        }
        return;
    }
    if (s->bounds == SCENE_BOUNDS_CAMERA) { /* the loader's own per camera: only the scene's min/max */
        s->near = INFINITY;
        s->far = 0;
        for (int i = 0; i < s->ncam; i++) {
            s->near = fminf(s->near, s->cams[i].near);
            s->far = fmaxf(s->far, s->cams[i].far);
        }
        return;
    }
    double diag = 0;
    for (int k = 0; k < 3; k++) diag += (s->box_max[k] - s->box_min[k]) * (s->box_max[k] - s->box_min[k]);
    float nmin = (float)(1e-3 * sqrt(diag));
    for (int i = 0; i < s->ncam; i++) {
        Camera *c = &s->cams[i];
        float org[3];
        for (int k = 0; k < 3; k++) org[k] = (float)(s->norm_scale[k] * c->c2w_orig[k * 4 + 3] + s->norm_offset[k]);
        if (s->bounds == SCENE_BOUNDS_RAYBOX) {
            /* the box seen from the camera's centre (each ray gets its own by slab) */
            scene_box_bounds(org, s->box_min, s->box_max, 1e-10f, &c->near, &c->far);
        } else {
            /* near bounds the camera-z of every ray: the distance to the box times the
             * cosine of the widest pixel angle (at least 1e-3 of the box diagonal) */
            scene_box_bounds(org, s->box_min, s->box_max, nmin, &c->near, &c->far);
            double tx = fmax(c->cx, c->w - c->cx) / c->fx, ty = fmax(c->cy, c->h - c->cy) / c->fy;
            float nz = (float)(c->near / sqrt(1 + tx * tx + ty * ty));
            if (c->dist_model != CAM_DIST_NONE) {
                /* a lens: the widest ray of the image border, undistorted (a little margin
                 * for the sampling); a lens that does not invert fails in scene_finish */
                double dc = dist_min_cos(c, s->pixel_offset ? 0.5 : 0.0);
                if (dc > -1) nz = (float)(dc > 0 ? c->near * 0.99 * dc : 0);
            }
            c->near = nz > nmin ? nz : nmin;
        }
    }
    s->near = INFINITY;
    s->far = 0;
    for (int i = 0; i < s->ncam; i++) {
        s->near = fminf(s->near, s->cams[i].near);
        s->far = fmaxf(s->far, s->cams[i].far);
    }
}

int scene_box_fit_cameras(Scene *s) {
    float lo[3], hi[3];
    memcpy(lo, s->box_min, sizeof lo);
    memcpy(hi, s->box_max, sizeof hi);
    for (int i = 0; i < s->ncam; i++)
        for (int k = 0; k < 3; k++) {
            float p = s->cams[i].c2w[4 * k + 3];
            lo[k] = fminf(lo[k], p);
            hi[k] = fmaxf(hi[k], p);
        }
    int grew = 0;
    for (int k = 0; k < 3; k++) {
        if (lo[k] == s->box_min[k] && hi[k] == s->box_max[k]) continue;
        float pad = 0.05f * (hi[k] - lo[k]);
        s->box_min[k] = lo[k] < s->box_min[k] ? lo[k] - pad : s->box_min[k];
        s->box_max[k] = hi[k] > s->box_max[k] ? hi[k] + pad : s->box_max[k];
        grew = 1;
    }
    if (grew) scene_camera_bounds(s);
    return grew;
}

/* The box in the dataset's own world: (box - offset) / scale per axis. */
static void box_in_dataset(const float *scale, const float *offset, const float *bmin, const float *bmax, double *lo,
                           double *hi) {
    for (int k = 0; k < 3; k++) {
        lo[k] = ((double)bmin[k] - offset[k]) / scale[k];
        hi[k] = ((double)bmax[k] - offset[k]) / scale[k];
    }
}

static int differs(float a, float b) { return fabsf(a - b) > 1e-6f * (1.0f + fabsf(b)); }

/* Poses for a run: its normalisation, box, bounds and ray conventions replace the
 * file's, with a note when they differ. */
static void adopt_frame(Scene *s, const SceneFrame *f) {
    /* a box the run grew to hold its cameras (unbounded fast mode) holds the file's own */
    int d = 0;
    for (int k = 0; k < 3; k++)
        d |= differs(s->norm_scale[k], f->norm_scale[k]) | differs(s->norm_offset[k], f->norm_offset[k]) |
             (differs(s->box_min[k], f->box_min[k]) && s->box_min[k] < f->box_min[k]) |
             (differs(s->box_max[k], f->box_max[k]) && s->box_max[k] > f->box_max[k]);
    if (d && s->bounds != SCENE_BOUNDS_FIXED) {
        double a0[3], a1[3], b0[3], b1[3];
        box_in_dataset(s->norm_scale, s->norm_offset, s->box_min, s->box_max, a0, a1);
        box_in_dataset(f->norm_scale, f->norm_offset, f->box_min, f->box_max, b0, b1);
        fprintf(stderr,
                "clnerf: note: %s: its scene box [%g %g %g]..[%g %g %g] differs from the run's training scene "
                "[%g %g %g]..[%g %g %g]; using the run's\n",
                s->source[0] ? s->source : s->dir, a0[0], a0[1], a0[2], a1[0], a1[1], a1[2], b0[0], b0[1], b0[2], b1[0], b1[1], b1[2]);
    }
    if (f->format[0] && strcmp(s->format, f->format))
        fprintf(stderr, "clnerf: note: %s: %s poses for a run trained on a %s scene: using the run's world and ray conventions\n",
                s->source[0] ? s->source : s->dir, s->format, f->format);
    memcpy(s->norm_scale, f->norm_scale, sizeof s->norm_scale);
    memcpy(s->norm_offset, f->norm_offset, sizeof s->norm_offset);
    memcpy(s->box_min, f->box_min, sizeof s->box_min);
    memcpy(s->box_max, f->box_max, sizeof s->box_max);
    s->bounds = f->bounds;
    s->near = f->near;
    s->far = f->far;
    s->pixel_offset = f->pixel_offset;
    s->normalize_dirs = f->normalize_dirs;
    s->ray_box = f->ray_box;
    if (f->aabb_scale > 0) s->aabb_scale = f->aabb_scale;
}

/* Anything at path (a directory or an unreadable file fails later with its own message). */
static int present(const char *path) { return cn_file_exists(path) || cn_is_dir(path); }

/* Cameras whose image file is absent: dropped with a note (skip_missing), else an
 * error naming the first (unless images are optional: rendering from poses). */
static int missing_images(Scene *s, const SceneOpts *o) {
    if (o->images_optional || !o->load_images) return 0;
    int n = 0, first = -1;
    for (int i = 0; i < s->ncam; i++)
        if ((o->skip_missing || o->probe_rest || scene_wants_images(o, s->cams[i].split)) && !present(s->cams[i].file)) {
            n++;
            if (first < 0) first = i;
        }
    if (!n) return 0;
    if (!o->skip_missing)
        return cn_err(CN_EINPUT, "%s: image file not found (%d of the %d frames listed in %s are missing; --skip-missing "
                      "drops them)", s->cams[first].file, n, s->ncam, s->source[0] ? s->source : s->dir);
    fprintf(stderr, "clnerf: note: %s: dropped %d of %d frames whose image is missing (first: %s)\n",
            s->source[0] ? s->source : s->dir, n, s->ncam, s->cams[first].file);
    int k = 0;
    for (int i = 0; i < s->ncam; i++)
        if (present(s->cams[i].file)) s->cams[k++] = s->cams[i];
    s->ncam = k;
    return 0;
}

int scene_finish(Scene *s, const SceneOpts *o, int use_alpha) {
    int mrc = missing_images(s, o);
    if (mrc) return mrc;
    if (s->ncam == 0) return cn_err(CN_EINPUT, "%s: no cameras found", s->dir);
    s->rgb_over_alpha = use_alpha;
    memset(s->count, 0, sizeof s->count);
    for (int i = 0; i < s->ncam; i++) s->count[s->cams[i].split]++;
    if (s->count[SPLIT_TRAIN] == 0 && !o->images_optional) return cn_err(CN_EINPUT, "%s: the train split is empty", s->dir);
    if (o->frame) adopt_frame(s, o->frame);
    scene_camera_bounds(s);
    s->nmissing = 0;
    for (int i = 0; i < s->ncam; i++) {
        Camera *c = &s->cams[i];
        c->no_image = o->images_optional && !cn_file_exists(c->file);
        s->nmissing += c->no_image;
    }
    int rc = check_sizes(s);
    if (rc) return rc;
    int f = o->downscale;
    if (f < 1) return cn_err(CN_EINPUT, "downscale: %d must be >= 1", f);
    if (s->cams[0].w % f || s->cams[0].h % f)
        return cn_err(CN_EINPUT, "%s: downscale: image size %dx%d is not divisible by %d", s->cams[0].file,
                      s->cams[0].w, s->cams[0].h, f);
    for (int i = 0; i < s->ncam; i++) {
        Camera *c = &s->cams[i];
        c->w /= f;
        c->h /= f;
        c->fx /= (float)f;
        c->fy /= (float)f;
        c->cx /= (float)f;
        c->cy /= (float)f;
        if ((rc = normalise_pose(s, c)) != 0) return rc;
    }
    if ((rc = dist_check_scene(s)) != 0) return rc;
    return load_all_pixels(s, o, f, use_alpha);
}

// --- detection and dispatch -------------------------------------------------------
static int has_file(const char *dir, const char *name) {
    char p[2048];
    cn_path_join(p, sizeof p, dir, name);
    return cn_file_exists(p) && !cn_is_dir(p);
}

const char *scene_detect(const char *dir) {
    if (!cn_is_dir(dir)) return NULL;
    if (has_file(dir, "transforms.json")) return "transforms";
    if (has_file(dir, "transforms_train.json")) return "blender";
    if (has_file(dir, "metadata.json")) return "klevr";
    if (has_file(dir, "poses_bounds.npy")) return "llff"; /* before COLMAP: LLFF captures ship sparse/0 too */
    char md[2048];
    if (colmap_model_dir(dir, md, sizeof md)) return "colmap";
    /* poses alone: a Blender test (or val) split without its train file */
    if (has_file(dir, "transforms_test.json") || has_file(dir, "transforms_val.json")) return "blender";
    return NULL;
}

int scene_load(Scene *s, const char *dir, const SceneOpts *o) {
    memset(s, 0, sizeof *s);
    if (!cn_file_exists(dir) && !cn_is_dir(dir)) return cn_err(CN_EINPUT, "%s: no such directory", dir);
    if (!cn_is_dir(dir)) return cn_err(CN_EINPUT, "%s: is a file, not a dataset directory", dir);
    const char *t = o->dataset_type;
    if (!t || !*t || !strcmp(t, "auto")) {
        t = scene_detect(dir);
        if (!t)
            return cn_err(CN_EINPUT,
                          "%s: no dataset found (expected transforms_train.json for Blender, metadata.json for "
                          "KLEVR, transforms.json, poses_bounds.npy for LLFF, or sparse/0/cameras.bin|txt for COLMAP)",
                          dir);
    }
    if (!strcmp(t, "blender")) return scene_load_blender(s, dir, o);
    if (!strcmp(t, "klevr")) return scene_load_klevr(s, dir, o);
    if (!strcmp(t, "transforms")) return scene_load_transforms(s, dir, o);
    if (!strcmp(t, "colmap")) return scene_load_colmap(s, dir, o);
    if (!strcmp(t, "llff")) return scene_load_llff(s, dir, o);
    return cn_err(CN_EINPUT, "dataset_type: unknown '%s' (auto, blender, klevr, transforms, colmap, llff)", t);
}

void scene_free(Scene *s) {
    if (!s) return;
    for (int i = 0; i < s->ncam; i++) {
        free(s->cams[i].rgb);
        free(s->cams[i].alpha);
        free(s->cams[i].depth);
    }
    free(s->cams);
    memset(s, 0, sizeof *s);
}

// --- packed cameras for kernels/rays.cl ---------------------------------------------
void scene_pack_cameras(const Scene *s, float *out) {
    for (int i = 0; i < s->ncam; i++) {
        const Camera *c = &s->cams[i];
        float *r = out + (size_t)i * CAM_FLOATS;
        memset(r, 0, sizeof(float) * CAM_FLOATS);
        r[0] = c->fx; r[1] = c->fy; r[2] = c->cx; r[3] = c->cy;
        memcpy(r + 4, c->c2w, sizeof c->c2w);
        r[16] = c->near; r[17] = c->far;
        r[18] = (float)c->w; r[19] = (float)c->h;
        r[20] = (float)s->pixel_offset; r[21] = (float)s->normalize_dirs; r[22] = (float)s->ray_box;
        memcpy(r + 24, s->box_min, sizeof s->box_min);
        memcpy(r + 27, s->box_max, sizeof s->box_max);
        r[30] = s->ndc ? 1.0f : 0.0f; r[31] = s->ndc ? s->ndc_near : 0.0f; /* kernels/ndc.cl */
        r[32] = (float)c->dist_model;
        memcpy(r + 33, c->dist, sizeof c->dist);
    }
}

int scene_read_depth(const char *path, const Camera *c, int factor, Image *out) {
    if (!cn_file_exists(path)) return 1;
    return read_scaled(path, c, factor, "depth is %dx%d, the image is %dx%d", out);
}
