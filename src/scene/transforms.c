/* transforms.c - the nerfstudio / instant-ngp transforms.json loader.
 * Intrinsics fl_x fl_y cx cy w h, globally or per frame (a frame's value wins);
 * without fl_x, camera_angle_x (and camera_angle_y) give the focal; fy defaults to
 * fx, cx/cy to the image centre, w/h to the image's own size (probed). Lens
 * distortion, globally or per frame too (a frame's value wins, field by field):
 * k1 k2 k3 k4 p1 p2 and "camera_model" (OPENCV, OPENCV_FISHEYE, PINHOLE; nerfstudio's
 * SIMPLE_PINHOLE, SIMPLE_RADIAL, RADIAL are perspective as PINHOLE; anything else is an
 * error naming the field) or instant-ngp's "is_fisheye": a fisheye gets
 * CAM_DIST_FISHEYE with k1..k4 (p1/p2 must be 0), a perspective camera CAM_DIST_OPENCV
 * with k1 k2 k3 k4 p1 p2 (as nerfstudio, the coefficients apply whatever its
 * camera_model says), CAM_DIST_NONE when they are all 0; rays undistort them
 * (kernels/rays.cl, src/scene/distort.c). frames[].file_path is relative to the json's
 * directory, with or without an extension (.png, .jpg, .jpeg, .exr tried in turn).
 * Splits: "train_filenames" / "val_filenames" / "test_filenames" lists (frames in no
 * list are unused); else, when there is no transforms.json, the Blender-style files
 * transforms_{train,val,test}.json in this format; else frame index % test_every == 0
 * goes to test, the rest to train. OpenGL camera axes as Blender, pixel centres
 * +0.5, camera-z = 1 directions, no world normalisation.
 * Bounds: "near" and "far" when given; else a scene box, from "aabb" ([[min xyz],
 * [max xyz]] in the dataset's world) or from instant-ngp's aabb_scale k (its unit cube
 * inflated to 0.5 +- k/2, mapped back through "scale" (0.33) and "offset" (0.5) and
 * its axis order ngp (x, y, z) = ours (y, z, x)), gives each camera near = its
 * distance to the box times the cosine of the widest pixel angle (so it bounds the
 * camera-z of every ray; at least 1e-3 of the box diagonal) and far = its distance
 * to the farthest box corner; with neither, nerf-pytorch's 2 and 6 and the Blender
 * box [-1.5, 1.5]^3. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../img/image.h"
#include "../util/util.h"
#include "scene.h"
#include "scene_int.h"

// --- intrinsics -------------------------------------------------------------------
enum { I_FX, I_FY, I_CX, I_CY, I_W, I_H, I_AX, I_AY, I_K1, I_K2, I_K3, I_K4, I_P1, I_P2, NI };
static const char *const intr_keys[NI] = {"fl_x", "fl_y", "cx", "cy", "w", "h", "camera_angle_x", "camera_angle_y",
                                          "k1", "k2", "k3", "k4", "p1", "p2"};

/* camera_model values: 0 perspective (pinhole + OPENCV distortion), 1 fisheye */
static const struct { const char *name; int fisheye; } cam_models[] = {
    {"PINHOLE", 0}, {"OPENCV", 0}, {"OPENCV_FISHEYE", 1}, {"SIMPLE_PINHOLE", 0}, {"SIMPLE_RADIAL", 0}, {"RADIAL", 0},
};

typedef struct {
    double v[NI];
    int has[NI];
    int model;       /* index into cam_models, -1 when not given */
    int is_fisheye;  /* instant-ngp's flag: -1 not given, 0, 1 */
    char where_model[80], where_fish[80]; /* the field that set them ("camera_model", "frames[3].is_fisheye") */
    char where_k[6][80];                  /* the same for k1 k2 k3 k4 p1 p2 */
} Intr;

static int read_intr(const json_t *obj, Intr *in, const char *file, const char *ctx) {
    for (int k = 0; k < NI; k++) {
        int rc = sj_num(obj, intr_keys[k], &in->v[k], 0, file, ctx);
        if (rc == 0) in->has[k] = 1;
        else if (rc != 1) return rc;
    }
    const char *dot = ctx && *ctx ? "." : "";
    for (int k = I_K1; k <= I_P2; k++) {
        if (!in->has[k] || json_object_get(obj, intr_keys[k]) == NULL) continue;
        snprintf(in->where_k[k - I_K1], sizeof in->where_k[0], "%s%s%s", ctx, dot, intr_keys[k]);
        if (fabs(in->v[k]) > 1e30)
            return cn_err(CN_EINPUT, "%s: %s: %g is beyond single precision", file, in->where_k[k - I_K1], in->v[k]);
    }
    json_t *m = json_object_get(obj, "camera_model");
    if (m) {
        if (!json_is_string(m)) return cn_err(CN_EINPUT, "%s: %s%scamera_model: expected a string", file, ctx, dot);
        int hit = -1;
        for (int k = 0; k < (int)(sizeof cam_models / sizeof *cam_models); k++)
            if (!strcmp(json_string_value(m), cam_models[k].name)) hit = k;
        if (hit < 0)
            return cn_err(CN_EINPUT, "%s: %s%scamera_model: '%.60s' is not supported (OPENCV, OPENCV_FISHEYE, PINHOLE)", file,
                          ctx, dot, json_string_value(m));
        in->model = hit;
        snprintf(in->where_model, sizeof in->where_model, "%s%scamera_model", ctx, dot);
    }
    json_t *f = json_object_get(obj, "is_fisheye");
    if (f) {
        if (json_is_boolean(f)) in->is_fisheye = json_is_true(f);
        else if (json_is_integer(f) && (json_integer_value(f) == 0 || json_integer_value(f) == 1))
            in->is_fisheye = (int)json_integer_value(f);
        else return cn_err(CN_EINPUT, "%s: %s%sis_fisheye: expected true or false", file, ctx, dot);
        snprintf(in->where_fish, sizeof in->where_fish, "%s%sis_fisheye", ctx, dot);
    }
    return 0;
}

static void intr_init(Intr *in) {
    memset(in, 0, sizeof *in);
    in->model = -1;
    in->is_fisheye = -1;
}

/* The lens of a camera from its (merged) fields. */
static int set_lens(Camera *c, const Intr *in, const char *file) {
    int fish_model = in->model >= 0 && cam_models[in->model].fisheye;
    if (in->is_fisheye == 1 && in->model >= 0 && !fish_model)
        return cn_err(CN_EINPUT, "%s: %s: is_fisheye is true but camera_model is %s", file, in->where_fish,
                      cam_models[in->model].name);
    if (in->is_fisheye == 0 && fish_model)
        return cn_err(CN_EINPUT, "%s: %s: is_fisheye is false but camera_model is OPENCV_FISHEYE", file, in->where_fish);
    double k[6];
    for (int i = 0; i < 6; i++) k[i] = in->has[I_K1 + i] ? in->v[I_K1 + i] : 0.0;
    memset(c->dist, 0, sizeof c->dist);
    if (fish_model || in->is_fisheye == 1) {
        if (k[4] != 0 || k[5] != 0)
            return cn_err(CN_EINPUT, "%s: %s: %g: a fisheye camera (OPENCV_FISHEYE) has no tangential terms (p1, p2)",
                          file, in->where_k[k[4] != 0 ? 4 : 5], k[k[4] != 0 ? 4 : 5]);
        c->dist_model = CAM_DIST_FISHEYE; /* an equidistant projection even with k = 0 */
        for (int i = 0; i < 4; i++) c->dist[i] = (float)k[i];
        return 0;
    }
    int any = 0;
    for (int i = 0; i < 6; i++) {
        c->dist[i] = (float)k[i];
        any |= k[i] != 0;
    }
    c->dist_model = any ? CAM_DIST_OPENCV : CAM_DIST_NONE;
    if (!any) memset(c->dist, 0, sizeof c->dist);
    return 0;
}

static int set_intrinsics(Camera *c, const Intr *in, const char *file, const char *ctx, const SceneOpts *o) {
    if (in->has[I_W] && in->has[I_H]) {
        if (in->v[I_W] != floor(in->v[I_W]) || in->v[I_H] != floor(in->v[I_H]) || in->v[I_W] < 1 ||
            in->v[I_H] < 1 || in->v[I_W] > 16384 || in->v[I_H] > 16384)
            return cn_err(CN_EINPUT, "%s: %s w/h: %gx%g is not an image size in 1..16384", file, ctx, in->v[I_W],
                          in->v[I_H]);
        c->w = (int)in->v[I_W];
        c->h = (int)in->v[I_H];
    } else if (o->images_optional && !cn_file_exists(c->file)) {
        /* poses alone: the run's training image size */
        if (!o->frame || o->frame->width < 1)
            return cn_err(CN_EINPUT, "%s: %s: the image %s is absent and the file gives no w/h for its size", file, ctx,
                          c->file);
        c->w = o->frame->width;
        c->h = o->frame->height;
    } else {
        int rc = img_probe(c->file, &c->w, &c->h, NULL);
        if (rc) return rc;
        c->header_read = 1;
    }
    double fx, fy;
    if (in->has[I_FX]) fx = in->v[I_FX];
    else if (in->has[I_AX]) fx = 0.5 * c->w / tan(0.5 * in->v[I_AX]);
    else return cn_err(CN_EINPUT, "%s: %s: no focal length (fl_x or camera_angle_x)", file, ctx);
    if (in->has[I_FY]) fy = in->v[I_FY];
    else if (in->has[I_AY]) fy = 0.5 * c->h / tan(0.5 * in->v[I_AY]);
    else fy = fx;
    if (!(fx > 0) || !(fy > 0) || !isfinite(fx) || !isfinite(fy))
        return cn_err(CN_EINPUT, "%s: %s: focal lengths fx %g fy %g must be positive", file, ctx, fx, fy);
    c->fx = (float)fx;
    c->fy = (float)fy;
    c->cx = in->has[I_CX] ? (float)in->v[I_CX] : 0.5f * (float)c->w;
    c->cy = in->has[I_CY] ? (float)in->v[I_CY] : 0.5f * (float)c->h;
    return 0;
}

// --- frames -------------------------------------------------------------------------
static int has_ext(const char *p) {
    const char *b = strrchr(p, '/');
    b = b ? b + 1 : p;
    const char *dot = strrchr(b, '.');
    return dot && dot != b && strlen(dot) >= 2 && strlen(dot) <= 5;
}

static void resolve_file(Camera *c, const char *dir, const char *fp) {
    if (has_ext(fp)) { scene_set_file(c, dir, fp); return; }
    static const char *const exts[] = {".png", ".jpg", ".jpeg", ".JPG", ".PNG", ".exr"};
    char rel[1024];
    for (size_t i = 0; i < sizeof exts / sizeof *exts; i++) {
        snprintf(rel, sizeof rel, "%s%s", fp, exts[i]);
        scene_set_file(c, dir, rel);
        if (cn_file_exists(c->file)) return;
    }
    snprintf(rel, sizeof rel, "%s.png", fp);
    scene_set_file(c, dir, rel);
}

static int add_frame(Scene *s, const char *dir, const char *file, const json_t *fr, int idx, int split,
                     const Intr *glob, const SceneOpts *o) {
    char ctx[64], field[96];
    snprintf(ctx, sizeof ctx, "frames[%d]", idx);
    json_t *fp = json_object_get(fr, "file_path");
    if (!json_is_string(fp) || !*json_string_value(fp))
        return cn_err(CN_EINPUT, "%s: %s.file_path: missing or not a string", file, ctx);
    Camera *c = scene_add_camera(s, split, idx);
    resolve_file(c, dir, json_string_value(fp));
    snprintf(field, sizeof field, "%s.transform_matrix", ctx);
    int rc = sj_mat4(json_object_get(fr, "transform_matrix"), c->c2w_orig, file, field);
    if (!rc) rc = scene_check_pose(c->c2w_orig, file, field);
    Intr in = *glob;
    if (!rc) rc = read_intr(fr, &in, file, ctx);
    if (!rc) rc = set_intrinsics(c, &in, file, ctx, o);
    if (!rc) rc = set_lens(c, &in, file);
    return rc;
}

/* "./images/a.png" -> "images/a.png"; with strip_ext also "images/a". */
static void norm_name(char *out, size_t n, const char *p, int strip_ext) {
    while (p[0] == '.' && p[1] == '/') p += 2;
    snprintf(out, n, "%s", p);
    if (strip_ext && has_ext(out)) *strrchr(out, '.') = 0;
}

/* Split of each frame from the *_filenames lists: -1 = unused. */
static int list_splits(const json_t *j, const json_t *frames, int *split_of, const char *file) {
    size_t nf = json_array_size(frames);
    for (size_t i = 0; i < nf; i++) split_of[i] = -1;
    for (int sp = 0; sp < NSPLIT; sp++) {
        char key[32];
        snprintf(key, sizeof key, "%s_filenames", split_names[sp]);
        json_t *l = json_object_get(j, key);
        if (!l) continue;
        if (!json_is_array(l)) return cn_err(CN_EINPUT, "%s: %s: expected an array of file names", file, key);
        if (json_array_size(l) == 0) return cn_err(CN_EINPUT, "%s: %s: the %s split is empty", file, key, split_names[sp]);
        for (size_t e = 0; e < json_array_size(l); e++) {
            json_t *v = json_array_get(l, e);
            if (!json_is_string(v)) return cn_err(CN_EINPUT, "%s: %s[%zu]: expected a file name", file, key, e);
            char want[1024], have[1024];
            norm_name(want, sizeof want, json_string_value(v), 1);
            size_t hit = nf;
            for (size_t i = 0; i < nf && hit == nf; i++) {
                json_t *fp = json_object_get(json_array_get(frames, i), "file_path");
                if (!json_is_string(fp)) continue;
                norm_name(have, sizeof have, json_string_value(fp), 1);
                if (!strcmp(want, have)) hit = i;
            }
            if (hit == nf)
                return cn_err(CN_EINPUT, "%s: %s[%zu]: '%s' matches no frame's file_path", file, key, e,
                              json_string_value(v));
            split_of[hit] = sp;
        }
    }
    return 0;
}

// --- bounds ---------------------------------------------------------------------------
/* *kind = 1 when the file gives explicit near/far, 2 for a scene box, 0 for neither.
 * Returns 0 or CN_EINPUT. */
static int read_bounds(Scene *s, const json_t *j, const char *file, int *kind) {
    double nr, fr, k;
    *kind = 0;
    int a = sj_num(j, "near", &nr, 0, file, ""), b = sj_num(j, "far", &fr, 0, file, "");
    if (a > 1 || b > 1) return CN_EINPUT;
    if (a == 0 || b == 0) {
        if (a || b) return cn_err(CN_EINPUT, "%s: near/far: give both or neither", file);
        if (!(nr > 0) || !(fr > nr)) return cn_err(CN_EINPUT, "%s: near/far: %g %g is not 0 < near < far", file, nr, fr);
        s->near = (float)nr;
        s->far = (float)fr;
        *kind = 1;
        return 0;
    }
    json_t *bx = json_object_get(j, "aabb");
    if (bx) {
        double lo[3], hi[3];
        if (!json_is_array(bx) || json_array_size(bx) != 2)
            return cn_err(CN_EINPUT, "%s: aabb: expected [[min x, y, z], [max x, y, z]]", file);
        if (sj_vec(json_array_get(bx, 0), lo, 3, file, "aabb[0]") || sj_vec(json_array_get(bx, 1), hi, 3, file, "aabb[1]"))
            return CN_EINPUT;
        for (int i = 0; i < 3; i++) {
            if (!(hi[i] > lo[i])) return cn_err(CN_EINPUT, "%s: aabb: max[%d] is not above min[%d]", file, i, i);
            s->box_min[i] = (float)lo[i];
            s->box_max[i] = (float)hi[i];
        }
        *kind = 2;
        return 0;
    }
    int rk = sj_num(j, "aabb_scale", &k, 0, file, "");
    if (rk > 1) return CN_EINPUT;
    if (rk == 1) return 0;
    if (!(k > 0)) return cn_err(CN_EINPUT, "%s: aabb_scale: %g must be positive", file, k);
    s->aabb_scale = (float)k;
    double scale = 0.33, off[3] = {0.5, 0.5, 0.5};
    if (sj_num(j, "scale", &scale, 0, file, "") > 1) return CN_EINPUT;
    if (!(scale > 0)) return cn_err(CN_EINPUT, "%s: scale: %g must be positive", file, scale);
    json_t *ov = json_object_get(j, "offset");
    if (ov && sj_vec(ov, off, 3, file, "offset")) return CN_EINPUT;
    double half = 0.5 * (k < 128 ? k : 128); /* instant-ngp caps the inflation at 2^(cascades-1) */
    for (int i = 0; i < 3; i++) {
        double o = off[(i + 2) % 3];
        s->box_min[i] = (float)((0.5 - half - o) / scale);
        s->box_max[i] = (float)((0.5 + half - o) / scale);
    }
    *kind = 2;
    return 0;
}

// --- one file ----------------------------------------------------------------------------
/* split >= 0: every frame to that split; -1: lists, or every test_every-th frame. */
static int load_file(Scene *s, const char *dir, const char *file, int split, const SceneOpts *o, int *bounds) {
    json_t *j = sj_load(file);
    if (!j) return CN_EINPUT;
    Intr glob;
    intr_init(&glob);
    int rc = read_intr(j, &glob, file, "");
    json_t *frames = json_object_get(j, "frames");
    if (!rc && !json_is_array(frames)) rc = cn_err(CN_EINPUT, "%s: frames: missing or not an array", file);
    if (!rc && json_array_size(frames) == 0) rc = cn_err(CN_EINPUT, "%s: frames: empty", file);
    size_t nf = rc ? 0 : json_array_size(frames);
    int *split_of = cn_calloc(nf + 1, sizeof(int));
    int lists = split < 0 && (json_object_get(j, "train_filenames") || json_object_get(j, "val_filenames") ||
                              json_object_get(j, "test_filenames"));
    if (!rc && lists) rc = list_splits(j, frames, split_of, file);
    for (size_t i = 0; !rc && i < nf; i++) {
        int sp = split >= 0 ? split : lists ? split_of[i]
                 : (o->test_every > 0 && (int)i % o->test_every == 0) ? SPLIT_TEST : SPLIT_TRAIN;
        if (sp < 0) continue;
        json_t *fr = json_array_get(frames, i);
        if (!json_is_object(fr)) rc = cn_err(CN_EINPUT, "%s: frames[%zu]: expected an object", file, i);
        else rc = add_frame(s, dir, file, fr, (int)i, sp, &glob, o);
    }
    if (!rc && *bounds == 0) rc = read_bounds(s, j, file, bounds);
    free(split_of);
    json_decref(j);
    return rc;
}

// --- the loader ----------------------------------------------------------------------------
/* file: one file (a pose file: every frame to `split`, unless it lists splits), or
 * NULL for dir's transforms.json (else its transforms_{train,val,test}.json). */
int transforms_load(Scene *s, const char *dir, const char *file, int split, const SceneOpts *o) {
    scene_init(s, "transforms", dir, file, o, 1, 0, 0); /* read_bounds may replace the defaults */
    char path[2048];
    int rc = 0, bounds = 0;
    cn_path_join(path, sizeof path, dir, "transforms.json");
    if (file) {
        json_t *j = sj_load(file);
        int lists = j && (json_object_get(j, "train_filenames") || json_object_get(j, "val_filenames") ||
                          json_object_get(j, "test_filenames"));
        json_decref(j);
        rc = j ? load_file(s, dir, file, lists ? -1 : split, o, &bounds) : CN_EINPUT;
    } else if (cn_file_exists(path)) {
        rc = load_file(s, dir, path, -1, o, &bounds);
    } else {
        for (int sp = 0; sp < NSPLIT && !rc; sp++) {
            char name[64];
            snprintf(name, sizeof name, "transforms_%s.json", split_names[sp]);
            cn_path_join(path, sizeof path, dir, name);
            if (sp == SPLIT_TRAIN && !cn_file_exists(path) && !o->images_optional)
                rc = cn_err(CN_EINPUT, "%s: neither transforms.json nor transforms_train.json is present", dir);
            else if (cn_file_exists(path))
                rc = load_file(s, dir, path, sp, o, &bounds);
        }
    }
    s->bounds = bounds == 2 ? SCENE_BOUNDS_BOX : SCENE_BOUNDS_FIXED;
    if (!rc) rc = scene_finish(s, o, 1);
    if (rc) scene_free(s);
    return rc;
}

int scene_load_transforms(Scene *s, const char *dir, const SceneOpts *o) { return transforms_load(s, dir, NULL, 0, o); }
