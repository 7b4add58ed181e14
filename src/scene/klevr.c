/* klevr.c - the KLEVR loader (jax3d nesf metadata.json): focal = focal_length * W /
 * sensor_width, c2w = [R(q) | position] with q = (w, x, y, z) and OpenGL axes,
 * frames by split_ids, and the scene box scene_boundaries mapped per axis onto
 * [-1, 1]^3 (norm_scale, norm_offset). Rays as jax3d: +0.5 pixel centres, unit
 * directions, near/far per ray from the box. Images rgba_%05d.png (or %05d.png),
 * optional depth_%05d.tiff. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../img/image.h"
#include "../util/util.h"
#include "scene.h"
#include "scene_int.h"

// --- poses -------------------------------------------------------------------------
/* Rotation of the unit quaternion (w, x, y, z), row-major into a 4x4's 3x3 block. */
static void quat_to_c2w(const double q[4], const double t[3], double m[16]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                   2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                   2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
    for (int r = 0; r < 3; r++) {
        for (int k = 0; k < 3; k++) m[r * 4 + k] = R[r * 3 + k];
        m[r * 4 + 3] = t[r];
    }
    m[12] = m[13] = m[14] = 0;
    m[15] = 1;
}

static int frame_pose(const json_t *cam, int id, double m[16], const char *path) {
    char f[96];
    double pos[3], q[4];
    snprintf(f, sizeof f, "camera.positions[%d]", id);
    int rc = sj_vec(json_array_get(json_object_get(cam, "positions"), id), pos, 3, path, f);
    if (rc) return rc;
    snprintf(f, sizeof f, "camera.quaternions[%d]", id);
    if ((rc = sj_vec(json_array_get(json_object_get(cam, "quaternions"), id), q, 4, path, f)) != 0) return rc;
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(fabs(n - 1) <= 1e-3))
        return cn_err(CN_EINPUT, "%s: %s: not a unit quaternion (norm %.6g): the pose would not be rigid", path,
                      f, n);
    for (int k = 0; k < 4; k++) q[k] /= n;
    quat_to_c2w(q, pos, m);
    return scene_check_pose(m, path, f);
}

// --- metadata ------------------------------------------------------------------------
typedef struct {
    int w, h, n;
    double focal;
} KlevrMeta;

static int read_meta(Scene *s, const json_t *j, const char *path, KlevrMeta *km) {
    json_t *meta = json_object_get(j, "metadata"), *cam = json_object_get(j, "camera");
    if (!json_is_object(cam)) return cn_err(CN_EINPUT, "%s: camera: missing or not an object", path);
    double w = 0, h = 0, fl, sw;
    int rc = 0;
    const json_t *wh = json_is_object(meta) && json_object_get(meta, "width") ? meta : cam;
    const char *whn = wh == meta ? "metadata" : "camera";
    if ((rc = sj_num(wh, "width", &w, 1, path, whn)) || (rc = sj_num(wh, "height", &h, 1, path, whn))) return rc;
    if (w != floor(w) || h != floor(h) || w < 1 || h < 1 || w > 16384 || h > 16384)
        return cn_err(CN_EINPUT, "%s: %s.width/height: %gx%g is not an image size in 1..16384", path, whn, w, h);
    if ((rc = sj_num(cam, "focal_length", &fl, 1, path, "camera")) ||
        (rc = sj_num(cam, "sensor_width", &sw, 1, path, "camera")))
        return rc;
    if (!(fl > 0) || !(sw > 0))
        return cn_err(CN_EINPUT, "%s: camera.focal_length/sensor_width: %g / %g must be positive", path, fl, sw);
    json_t *P = json_object_get(cam, "positions"), *Q = json_object_get(cam, "quaternions");
    if (!json_is_array(P) || json_array_size(P) == 0)
        return cn_err(CN_EINPUT, "%s: camera.positions: missing or empty", path);
    if (!json_is_array(Q) || json_array_size(Q) != json_array_size(P))
        return cn_err(CN_EINPUT, "%s: camera.quaternions: missing or not one per position (%zu)", path,
                      json_array_size(P));
    km->w = (int)w;
    km->h = (int)h;
    km->n = (int)json_array_size(P);
    km->focal = fl * w / sw;
    double nf;
    int rn = json_is_object(meta) ? sj_num(meta, "num_frames", &nf, 0, path, "metadata") : 1;
    if (rn > 1) return rn; /* present but not a finite number */
    if (rn == 0 && nf != (double)km->n) /* compared as doubles: (int) of 1e30 is undefined */
        return cn_err(CN_EINPUT, "%s: metadata.num_frames: %g, but camera.positions has %d", path, nf, km->n);
    /* scene box -> [-1, 1]^3 per axis: x' = x * 2/(max-min) - (max+min)/(max-min) */
    json_t *b = json_object_get(j, "scene_boundaries");
    double lo[3], hi[3];
    if (!json_is_object(b)) return cn_err(CN_EINPUT, "%s: scene_boundaries: missing or not an object", path);
    if ((rc = sj_vec(json_object_get(b, "min"), lo, 3, path, "scene_boundaries.min")) ||
        (rc = sj_vec(json_object_get(b, "max"), hi, 3, path, "scene_boundaries.max")))
        return rc;
    for (int k = 0; k < 3; k++) {
        if (!(hi[k] > lo[k]))
            return cn_err(CN_EINPUT, "%s: scene_boundaries: max[%d] %g is not above min[%d] %g", path, k, hi[k], k,
                          lo[k]);
        s->norm_scale[k] = (float)(2.0 / (hi[k] - lo[k]));
        s->norm_offset[k] = (float)(-(hi[k] + lo[k]) / (hi[k] - lo[k])) + 0.0f; /* no -0 */
        s->box_min[k] = -1.0f;
        s->box_max[k] = 1.0f;
    }
    return 0;
}

static void image_file(Camera *c, const char *dir, int id) {
    char rel[64], p[2048];
    snprintf(rel, sizeof rel, "rgba_%05d.png", id);
    if (!cn_file_exists(cn_path_join(p, sizeof p, dir, rel))) {
        char alt[64];
        snprintf(alt, sizeof alt, "%05d.png", id);
        if (cn_file_exists(cn_path_join(p, sizeof p, dir, alt))) snprintf(rel, sizeof rel, "%s", alt);
    }
    scene_set_file(c, dir, rel);
}

/* One camera of frame id. */
static int add_frame(Scene *s, const json_t *cam, const char *dir, const char *path, const KlevrMeta *km, int split,
                     int id) {
    Camera *c = scene_add_camera(s, split, id);
    image_file(c, dir, id);
    c->w = km->w;
    c->h = km->h;
    c->fx = c->fy = (float)km->focal;
    c->cx = 0.5f * (float)km->w;
    c->cy = 0.5f * (float)km->h;
    return frame_pose(cam, id, c->c2w_orig, path);
}

/* Cameras by split_ids. poses_only (rendering from poses): a missing split is left
 * out, and without split_ids every frame is a test view. */
static int read_splits(Scene *s, const json_t *j, const char *dir, const char *path, const KlevrMeta *km,
                       int poses_only) {
    json_t *sp = json_object_get(j, "split_ids");
    json_t *cam = json_object_get(j, "camera");
    if (!sp && poses_only) {
        for (int id = 0; id < km->n; id++) {
            int rc = add_frame(s, cam, dir, path, km, SPLIT_TEST, id);
            if (rc) return rc;
        }
        return 0;
    }
    if (!json_is_object(sp)) return cn_err(CN_EINPUT, "%s: split_ids: missing or not an object", path);
    const char *key;
    json_t *v;
    json_object_foreach(sp, key, v) {
        int known = 0;
        for (int k = 0; k < NSPLIT; k++) known |= !strcmp(key, split_names[k]);
        if (!known) return cn_err(CN_EINPUT, "%s: split_ids.%s: unknown split (train, val, test)", path, key);
    }
    for (int split = 0; split < NSPLIT; split++) {
        json_t *ids = json_object_get(sp, split_names[split]);
        if (!ids && (split == SPLIT_VAL || poses_only)) continue;
        if (!json_is_array(ids)) return cn_err(CN_EINPUT, "%s: split_ids.%s: missing or not an array", path, split_names[split]);
        if (json_array_size(ids) == 0) return cn_err(CN_EINPUT, "%s: split_ids.%s: the split is empty", path, split_names[split]);
        for (size_t i = 0; i < json_array_size(ids); i++) {
            json_t *x = json_array_get(ids, i);
            if (!json_is_integer(x))
                return cn_err(CN_EINPUT, "%s: split_ids.%s[%zu]: not an integer frame id", path, split_names[split], i);
            json_int_t id = json_integer_value(x);
            if (id < 0 || id >= km->n)
                return cn_err(CN_EINPUT, "%s: split_ids.%s[%zu]: frame id %lld is outside the frame list 0..%d", path,
                              split_names[split], i, (long long)id, km->n - 1);
            int rc = add_frame(s, cam, dir, path, km, split, (int)id);
            if (rc) return rc;
        }
    }
    return 0;
}

// --- depth -----------------------------------------------------------------------------
/* depth_%05d.tiff holds the distance t along the unit ray direction d in the original
 * world. A point o + t d maps to S(o + t d) + b = o' + t S d, so along the unit
 * normalised-world direction d' = S d / |S d| its distance is t |S d|. d is the
 * pixel's ray as the rays kernel builds it (pixel centres +0.5, after --downscale);
 * the downscaled depth is the box average of the full-resolution distances. */
static int load_depth(const Scene *s, Camera *c, const char *dir, int factor) {
    char rel[64], p[2048];
    snprintf(rel, sizeof rel, "depth_%05d.tiff", c->frame);
    cn_path_join(p, sizeof p, dir, rel);
    Image im;
    int rc = scene_read_depth(p, c, factor, &im);
    if (rc) return rc == 1 ? 0 : rc;
    c->depth = cn_malloc(sizeof(float) * (size_t)c->w * c->h);
    const double *M = c->c2w_orig;
    for (int y = 0; y < c->h; y++)
        for (int x = 0; x < c->w; x++) {
            double dc[3] = {(x + 0.5 - c->cx) / c->fx, -(y + 0.5 - c->cy) / c->fy, -1.0};
            double d[3], n2 = 0, s2 = 0;
            for (int r = 0; r < 3; r++) {
                d[r] = M[r * 4] * dc[0] + M[r * 4 + 1] * dc[1] + M[r * 4 + 2] * dc[2];
                n2 += d[r] * d[r];
            }
            for (int r = 0; r < 3; r++) s2 += (s->norm_scale[r] * d[r]) * (s->norm_scale[r] * d[r]);
            size_t i = (size_t)y * c->w + x;
            c->depth[i] = (float)(im.px[i * im.c] * sqrt(s2 / n2));
        }
    img_free(&im);
    return 0;
}

// --- the loader ------------------------------------------------------------------------
int klevr_load(Scene *s, const char *dir, const char *path, const SceneOpts *o) {
    scene_init(s, "klevr", dir, path, o, 1, 1, 1); /* read_meta sets the box mapping */
    json_t *j = sj_load(path);
    if (!j) return CN_EINPUT;
    KlevrMeta km = {0, 0, 0, 0};
    int rc = read_meta(s, j, path, &km);
    if (!rc) rc = read_splits(s, j, dir, path, &km, o->images_optional);
    json_decref(j);
    /* per camera: bounds of the normalised box seen from its centre (rays get theirs by slab) */
    s->bounds = SCENE_BOUNDS_RAYBOX;
    if (!rc) rc = scene_finish(s, o, 0);
    for (int i = 0; !rc && i < s->ncam; i++)
        if (scene_wants_images(o, s->cams[i].split) && !s->cams[i].no_image)
            rc = load_depth(s, &s->cams[i], dir, o->downscale);
    if (rc) scene_free(s);
    return rc;
}

int scene_load_klevr(Scene *s, const char *dir, const SceneOpts *o) {
    char path[2048];
    return klevr_load(s, dir, cn_path_join(path, sizeof path, dir, "metadata.json"), o);
}
