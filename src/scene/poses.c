/* poses.c - cameras without images, for rendering novel views from poses alone: one
 * pose file of any supported kind (scene_load_poses), and the run's world that such
 * poses are placed in (SceneFrame: RUN/scene.json, written by train). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"
#include "scene.h"
#include "scene_int.h"

// --- the frame of a scene ---------------------------------------------------------
void scene_frame_of(const Scene *s, int downscale, SceneFrame *f) {
    memset(f, 0, sizeof *f);
    snprintf(f->format, sizeof f->format, "%s", s->format);
    memcpy(f->norm_scale, s->norm_scale, sizeof f->norm_scale);
    memcpy(f->norm_offset, s->norm_offset, sizeof f->norm_offset);
    memcpy(f->box_min, s->box_min, sizeof f->box_min);
    memcpy(f->box_max, s->box_max, sizeof f->box_max);
    f->bounds = s->bounds;
    /* FIXED bounds are the scene's own; the others follow from the box per camera */
    f->near = s->near;
    f->far = s->far;
    f->pixel_offset = s->pixel_offset;
    f->normalize_dirs = s->normalize_dirs;
    f->ray_box = s->ray_box;
    f->aabb_scale = s->aabb_scale > 0 ? s->aabb_scale : 1.0f;
    int k = downscale > 1 ? downscale : 1;
    if (s->ncam > 0) {
        f->width = s->cams[0].w * k;
        f->height = s->cams[0].h * k;
    }
}

static json_t *vec3(const float *v) {
    json_t *a = json_array();
    for (int k = 0; k < 3; k++) json_array_append_new(a, json_real(v[k]));
    return a;
}

static int dump(FILE *f, void *arg) {
    if (json_dumpf((json_t *)arg, f, JSON_INDENT(1) | JSON_REAL_PRECISION(9))) return CN_ERUNTIME;
    return fputc('\n', f) == EOF ? CN_ERUNTIME : 0;
}

int scene_frame_write(const char *path, const SceneFrame *f) {
    json_t *j = json_object();
    json_object_set_new(j, "format", json_string(f->format));
    json_object_set_new(j, "norm_scale", vec3(f->norm_scale));
    json_object_set_new(j, "norm_offset", vec3(f->norm_offset));
    json_object_set_new(j, "box_min", vec3(f->box_min));
    json_object_set_new(j, "box_max", vec3(f->box_max));
    json_object_set_new(j, "bounds", json_integer(f->bounds));
    json_object_set_new(j, "near", json_real(f->near));
    json_object_set_new(j, "far", json_real(f->far));
    json_object_set_new(j, "pixel_offset", json_integer(f->pixel_offset));
    json_object_set_new(j, "normalize_dirs", json_integer(f->normalize_dirs));
    json_object_set_new(j, "ray_box", json_integer(f->ray_box));
    json_object_set_new(j, "width", json_integer(f->width));
    json_object_set_new(j, "height", json_integer(f->height));
    json_object_set_new(j, "aabb_scale", json_real(f->aabb_scale > 0 ? f->aabb_scale : 1.0));
    int rc = cn_write_atomic_fn(path, dump, j);
    json_decref(j);
    return rc;
}

static int fvec3(const json_t *j, const char *key, float *out, const char *path) {
    double v[3];
    int rc = sj_vec(json_object_get(j, key), v, 3, path, key);
    for (int k = 0; !rc && k < 3; k++) out[k] = (float)v[k];
    return rc;
}

static int flag(const json_t *j, const char *key, int lo, int hi, int *out, const char *path) {
    double v;
    int rc = sj_num(j, key, &v, 1, path, "");
    if (rc) return rc;
    if (v != floor(v) || v < lo || v > hi) return cn_err(CN_EINPUT, "%s: %s: %g is not an integer in %d..%d", path, key, v, lo, hi);
    *out = (int)v;
    return 0;
}

int scene_frame_read(const char *path, SceneFrame *f) {
    memset(f, 0, sizeof *f);
    if (!cn_file_exists(path)) return 1;
    json_t *j = sj_load(path);
    if (!j) return CN_EINPUT;
    int rc = 0;
    json_t *fmt = json_object_get(j, "format");
    if (!json_is_string(fmt)) rc = cn_err(CN_EINPUT, "%s: format: missing or not a string", path);
    else snprintf(f->format, sizeof f->format, "%s", json_string_value(fmt));
    if (!rc) rc = fvec3(j, "norm_scale", f->norm_scale, path);
    if (!rc) rc = fvec3(j, "norm_offset", f->norm_offset, path);
    if (!rc) rc = fvec3(j, "box_min", f->box_min, path);
    if (!rc) rc = fvec3(j, "box_max", f->box_max, path);
    if (!rc) rc = flag(j, "bounds", 0, 3, &f->bounds, path);
    if (!rc) rc = flag(j, "pixel_offset", 0, 1, &f->pixel_offset, path);
    if (!rc) rc = flag(j, "normalize_dirs", 0, 1, &f->normalize_dirs, path);
    if (!rc) rc = flag(j, "ray_box", 0, 1, &f->ray_box, path);
    if (!rc) rc = flag(j, "width", 0, 16384, &f->width, path);
    if (!rc) rc = flag(j, "height", 0, 16384, &f->height, path);
    double nr = 0, fr = 0, ab = 1;
    if (!rc && sj_num(j, "aabb_scale", &ab, 0, path, "") > 1) rc = CN_EINPUT; /* optional: older runs lack it */
    if (!rc && !(ab > 0 && isfinite(ab))) rc = cn_err(CN_EINPUT, "%s: aabb_scale: %g must be positive", path, ab);
    f->aabb_scale = (float)ab;
    if (!rc) rc = sj_num(j, "near", &nr, 1, path, "");
    if (!rc) rc = sj_num(j, "far", &fr, 1, path, "");
    for (int k = 0; !rc && k < 3; k++) {
        if (!(f->norm_scale[k] != 0) || !isfinite(f->norm_scale[k]))
            rc = cn_err(CN_EINPUT, "%s: norm_scale[%d]: %g is not a usable scale", path, k, f->norm_scale[k]);
        else if (!(f->box_max[k] > f->box_min[k]))
            rc = cn_err(CN_EINPUT, "%s: box_max[%d] %g is not above box_min[%d] %g", path, k, f->box_max[k], k, f->box_min[k]);
    }
    if (!rc && !(nr > 0 && fr > nr)) rc = cn_err(CN_EINPUT, "%s: near/far: %g %g is not 0 < near < far", path, nr, fr);
    f->near = (float)nr;
    f->far = (float)fr;
    json_decref(j);
    return rc;
}

// --- `clnerf info --cameras` files ---------------------------------------------------
static int info_conventions(Scene *s, const char *path) {
    if (!strcmp(s->format, "klevr")) {
        s->pixel_offset = 1; s->normalize_dirs = 1; s->ray_box = 1; s->bounds = SCENE_BOUNDS_RAYBOX;
        for (int k = 0; k < 3; k++) { s->box_min[k] = -1; s->box_max[k] = 1; }
    } else if (!strcmp(s->format, "colmap")) { /* per-camera bounds as written */
        s->pixel_offset = 1; s->normalize_dirs = 0; s->ray_box = 0; s->bounds = SCENE_BOUNDS_CAMERA;
        for (int k = 0; k < 3; k++) { s->box_min[k] = -1.5f; s->box_max[k] = 1.5f; }
    } else if (!strcmp(s->format, "blender") || !strcmp(s->format, "transforms")) {
        s->pixel_offset = !strcmp(s->format, "transforms"); s->normalize_dirs = 0; s->ray_box = 0;
        s->bounds = SCENE_BOUNDS_FIXED;
        for (int k = 0; k < 3; k++) { s->box_min[k] = -1.5f; s->box_max[k] = 1.5f; }
    } else if (!strcmp(s->format, "llff")) { /* load_llff's recentred world; NDC set by scene_load_poses */
        s->pixel_offset = 0; s->normalize_dirs = 0; s->ray_box = 0; s->bounds = SCENE_BOUNDS_FIXED;
        for (int k = 0; k < 3; k++) { s->box_min[k] = -1; s->box_max[k] = 1; }
    } else {
        return cn_err(CN_EINPUT, "%s: format: '%s' is not klevr, blender, transforms, colmap or llff", path, s->format);
    }
    return 0;
}

/* The lens of a camera in the file (as `clnerf info --cameras` writes it: camera_model
 * and k1 k2 k3 k4 p1 p2 as transforms.json names them; none without camera_model). */
static int info_lens(Camera *c, const json_t *cj, const char *path, const char *ctx) {
    json_t *m = json_object_get(cj, "camera_model");
    c->dist_model = CAM_DIST_NONE;
    memset(c->dist, 0, sizeof c->dist);
    if (!m) return 0;
    const char *name = json_is_string(m) ? json_string_value(m) : "";
    if (!strcmp(name, "OPENCV")) c->dist_model = CAM_DIST_OPENCV;
    else if (!strcmp(name, "OPENCV_FISHEYE")) c->dist_model = CAM_DIST_FISHEYE;
    else if (strcmp(name, "PINHOLE"))
        return cn_err(CN_EINPUT, "%s: %s.camera_model: expected PINHOLE, OPENCV or OPENCV_FISHEYE", path, ctx);
    static const char *const keys[6] = {"k1", "k2", "k3", "k4", "p1", "p2"};
    int nk = c->dist_model == CAM_DIST_FISHEYE ? 4 : c->dist_model == CAM_DIST_OPENCV ? 6 : 0;
    for (int k = 0; k < nk; k++) {
        double v = 0;
        int rc = sj_num(cj, keys[k], &v, 0, path, ctx);
        if (rc > 1) return rc;
        if (fabs(v) > 1e30) return cn_err(CN_EINPUT, "%s: %s.%s: %g is beyond single precision", path, ctx, keys[k], v);
        c->dist[k] = (float)v;
    }
    return 0;
}

static int info_camera(Scene *s, const json_t *cj, int idx, int split, const char *dir, const char *path) {
    char ctx[48], field[96];
    snprintf(ctx, sizeof ctx, "cameras[%d]", idx);
    if (!json_is_object(cj)) return cn_err(CN_EINPUT, "%s: %s: expected an object", path, ctx);
    double v[8];
    static const char *const keys[8] = {"width", "height", "fx", "fy", "cx", "cy", "frame", NULL};
    for (int k = 0; keys[k]; k++) {
        int rc = sj_num(cj, keys[k], &v[k], 1, path, ctx);
        if (rc) return rc;
    }
    if (v[0] != floor(v[0]) || v[1] != floor(v[1]) || v[0] < 1 || v[1] < 1 || v[0] > 16384 || v[1] > 16384)
        return cn_err(CN_EINPUT, "%s: %s.width/height: %gx%g is not an image size in 1..16384", path, ctx, v[0], v[1]);
    json_t *name = json_object_get(cj, "name");
    if (!json_is_string(name) || !*json_string_value(name) || strchr(json_string_value(name), '/'))
        return cn_err(CN_EINPUT, "%s: %s.name: missing, or not a plain file name", path, ctx);
    Camera *c = scene_add_camera(s, split, v[6] >= 0 && v[6] < 1e9 ? (int)v[6] : idx);
    scene_set_file(c, dir, json_string_value(name));
    c->w = (int)v[0];
    c->h = (int)v[1];
    c->fx = (float)v[2];
    c->fy = (float)v[3];
    c->cx = (float)v[4];
    c->cy = (float)v[5];
    int rc = info_lens(c, cj, path, ctx);
    if (rc) return rc;
    snprintf(field, sizeof field, "%s.c2w", ctx);
    rc = sj_mat4(json_object_get(cj, "c2w"), c->c2w_orig, path, field);
    if (!rc) rc = scene_check_pose(c->c2w_orig, path, field);
    double nr, fr;
    if (!rc && sj_num(cj, "near", &nr, 0, path, ctx) == 0 && sj_num(cj, "far", &fr, 0, path, ctx) == 0 &&
        nr > 0 && fr > nr) {
        c->near = (float)nr;
        c->far = (float)fr;
    }
    return rc;
}

static int load_info_file(Scene *s, const json_t *j, const char *dir, const char *path, int split, const SceneOpts *o) {
    json_t *fmt = json_object_get(j, "format");
    scene_init(s, json_is_string(fmt) ? json_string_value(fmt) : "", dir, path, o, 0, 0, 0);
    if (!json_is_string(fmt)) return cn_err(CN_EINPUT, "%s: format: missing or not a string", path);
    int rc = info_conventions(s, path);
    if (rc) return rc;
    json_t *nm = json_object_get(j, "normalization");
    if (nm) {
        if ((rc = fvec3(nm, "scale", s->norm_scale, path)) || (rc = fvec3(nm, "offset", s->norm_offset, path)))
            return rc;
        for (int k = 0; k < 3; k++)
            if (!(s->norm_scale[k] != 0))
                return cn_err(CN_EINPUT, "%s: normalization.scale[%d]: 0 is not a scale", path, k);
    }
    json_t *bx = json_object_get(j, "box");
    if (bx && ((rc = fvec3(bx, "min", s->box_min, path)) || (rc = fvec3(bx, "max", s->box_max, path)))) return rc;
    double b;
    if (sj_num(j, "bounds", &b, 0, path, "") == 0 && b >= 0 && b <= 3 && b == floor(b)) s->bounds = (int)b;
    double nr, fr;
    if (sj_num(j, "near", &nr, 0, path, "") == 0 && sj_num(j, "far", &fr, 0, path, "") == 0 && nr > 0 && fr > nr) {
        s->near = (float)nr;
        s->far = (float)fr;
    }
    json_t *cams = json_object_get(j, "cameras");
    if (!json_is_array(cams) || json_array_size(cams) == 0)
        return cn_err(CN_EINPUT, "%s: cameras: missing, empty or not an array", path);
    for (size_t i = 0; i < json_array_size(cams); i++) {
        json_t *cj = json_array_get(cams, i), *sp = json_object_get(cj, "split");
        int csplit = split;
        if (json_is_string(sp)) /* the file's split, if it names one */
            for (int k = 0; k < NSPLIT; k++)
                if (!strcmp(json_string_value(sp), split_names[k])) csplit = k;
        if ((rc = info_camera(s, cj, (int)i, csplit, dir, path)) != 0) return rc;
    }
    return scene_finish(s, o, 1);
}

// --- one pose file ---------------------------------------------------------------------
/* Keeps only the cameras of `split` (freeing the others' pixels). */
static void keep_split(Scene *s, int split) {
    int n = 0;
    for (int i = 0; i < s->ncam; i++) {
        Camera *c = &s->cams[i];
        if (c->split == split) {
            if (n != i) s->cams[n] = *c;
            n++;
        } else {
            free(c->rgb); free(c->alpha); free(c->depth);
        }
    }
    s->ncam = n;
    memset(s->count, 0, sizeof s->count);
    s->nmissing = 0;
    for (int i = 0; i < n; i++) {
        s->count[s->cams[i].split]++;
        s->nmissing += s->cams[i].no_image;
    }
}

int scene_load_poses(Scene *s, const char *file, int split, const SceneOpts *o) {
    memset(s, 0, sizeof *s);
    if (split < 0 || split >= NSPLIT) return cn_err(CN_EINPUT, "--split: split %d does not exist", split);
    if (cn_is_dir(file)) return cn_err(CN_EINPUT, "--poses: %s is a directory (give the pose file, or use --data DIR)", file);
    json_t *j = sj_load(file);
    if (!j) return CN_EINPUT;
    char dir[1024];
    snprintf(dir, sizeof dir, "%s", file);
    char *slash = strrchr(dir, '/');
    if (slash) *slash = 0;
    else snprintf(dir, sizeof dir, ".");
    SceneOpts po = *o;
    po.images_optional = 1;
    po.splits_mask = 1 << split;
    int rc, assigns = 1;
    if (json_is_array(json_object_get(j, "cameras"))) {
        rc = load_info_file(s, j, dir, file, split, &po);
    } else if (json_is_object(json_object_get(j, "camera"))) {
        assigns = json_object_get(j, "split_ids") != NULL;
        rc = klevr_load(s, dir, file, &po);
    } else if (json_is_array(json_object_get(j, "frames"))) {
        /* nerfstudio / instant-ngp intrinsics mark the transforms.json kind; camera_angle_x alone is Blender's */
        int ns = json_object_get(j, "fl_x") || json_object_get(j, "w") || json_object_get(j, "camera_model");
        json_t *f0 = json_array_get(json_object_get(j, "frames"), 0);
        ns |= f0 && json_object_get(f0, "fl_x");
        rc = ns ? transforms_load(s, dir, file, split, &po) : blender_load(s, dir, file, split, &po);
    } else {
        rc = cn_err(CN_EINPUT,
                    "%s: not a pose file (expected a KLEVR metadata.json with camera, a transforms*.json with frames, "
                    "or the cameras JSON of clnerf info --cameras)",
                    file);
    }
    json_decref(j);
    if (rc) return rc; /* the loaders free what they built */
    if (!assigns)
        for (int i = 0; i < s->ncam; i++) s->cams[i].split = split;
    /* a run trained on an LLFF scene in NDC (its RUN/scene.json's format, else the file's;
     * no_ndc from the run's config): these poses get the same NDC rays, as llff.c sets them */
    int llff = o->frame ? !strcmp(o->frame->format, "llff") : !strcmp(s->format, "llff");
    if (llff && !o->no_ndc) {
        s->ndc = 1;
        s->ndc_near = 1.0f;
    }
    keep_split(s, split);
    if (s->ncam == 0) {
        scene_free(s);
        return cn_err(CN_EINPUT, "%s: no %s frames in the file", file, split_names[split]);
    }
    return 0;
}
