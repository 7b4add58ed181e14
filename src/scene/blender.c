/* blender.c - the NeRF-synthetic (Blender) loader: transforms_{train,val,test}.json
 * with camera_angle_x and per-frame file_path + transform_matrix (camera-to-world,
 * OpenGL axes). As nerf-pytorch: near 2, far 6, no pixel-centre offset, camera-z = 1
 * ray directions, no world normalisation, RGBA composited onto white or black
 * (after the area downscale). The test split's r_N_depth_0001.png are 8-bit
 * visualisations and are not loaded. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "../img/image.h"
#include "../util/util.h"
#include "scene.h"
#include "scene_int.h"

// --- one split file ---------------------------------------------------------------
static int has_ext(const char *p) {
    const char *b = strrchr(p, '/');
    b = b ? b + 1 : p;
    const char *dot = strrchr(b, '.');
    return dot && dot != b && strlen(dot) >= 2 && strlen(dot) <= 5;
}

/* The size of a view whose image is absent (rendering from poses): w/h of the frame or
 * the file when given, else the run's training images'. */
static int pose_size(Camera *c, const json_t *root, const json_t *fr, const SceneOpts *o, const char *path, int idx) {
    double w = 0, h = 0;
    char ctx[32];
    snprintf(ctx, sizeof ctx, "frames[%d]", idx);
    const json_t *src = json_object_get(fr, "w") ? fr : root;
    int a = sj_num(src, "w", &w, 0, path, src == fr ? ctx : ""), b = sj_num(src, "h", &h, 0, path, src == fr ? ctx : "");
    if (a > 1 || b > 1) return CN_EINPUT;
    if (a == 0 && b == 0) {
        if (w != floor(w) || h != floor(h) || w < 1 || h < 1 || w > 16384 || h > 16384)
            return cn_err(CN_EINPUT, "%s: %s w/h: %gx%g is not an image size in 1..16384", path, src == fr ? ctx : "", w, h);
        c->w = (int)w;
        c->h = (int)h;
        return 0;
    }
    if (o->frame && o->frame->width > 0) {
        c->w = o->frame->width;
        c->h = o->frame->height;
        return 0;
    }
    return cn_err(CN_EINPUT, "%s: %s: the image %s is absent and the file gives no w/h for its size", path, ctx, c->file);
}

static int load_frame(Scene *s, const char *dir, const char *path, const json_t *root, json_t *fr, int split, int idx,
                      double angle, const SceneOpts *o) {
    char field[96];
    if (!json_is_object(fr)) return cn_err(CN_EINPUT, "%s: frames[%d]: expected an object", path, idx);
    json_t *fp = json_object_get(fr, "file_path");
    if (!json_is_string(fp) || !*json_string_value(fp))
        return cn_err(CN_EINPUT, "%s: frames[%d].file_path: missing or not a string", path, idx);
    Camera *c = scene_add_camera(s, split, idx);
    char rel[1024];
    const char *fv = json_string_value(fp);
    snprintf(rel, sizeof rel, "%s%s", fv, has_ext(fv) ? "" : ".png");
    scene_set_file(c, dir, rel);
    snprintf(field, sizeof field, "frames[%d].transform_matrix", idx);
    int rc = sj_mat4(json_object_get(fr, "transform_matrix"), c->c2w_orig, path, field);
    if (!rc) rc = scene_check_pose(c->c2w_orig, path, field);
    if (!rc && o->images_optional && !cn_file_exists(c->file)) rc = pose_size(c, root, fr, o, path, idx);
    else if (!rc && (rc = img_probe(c->file, &c->w, &c->h, NULL)) == 0) c->header_read = 1;
    if (rc) return rc;
    double focal = 0.5 * c->w / tan(0.5 * angle);
    c->fx = c->fy = (float)focal;
    c->cx = 0.5f * (float)c->w;
    c->cy = 0.5f * (float)c->h;
    c->near = s->near;
    c->far = s->far;
    return 0;
}

/* One split file at path: every frame to `split`. */
static int load_split_file(Scene *s, const char *dir, const char *path, int split, const SceneOpts *o) {
    json_t *j = sj_load(path);
    if (!j) return CN_EINPUT;
    double angle = 0;
    int rc = sj_num(j, "camera_angle_x", &angle, 1, path, "");
    if (!rc && !(angle > 1e-6 && angle < M_PI - 1e-6))
        rc = cn_err(CN_EINPUT, "%s: camera_angle_x: %g is not a field of view in (0, pi)", path, angle);
    json_t *frames = json_object_get(j, "frames");
    if (!rc && !json_is_array(frames)) rc = cn_err(CN_EINPUT, "%s: frames: missing or not an array", path);
    if (!rc && json_array_size(frames) == 0)
        rc = cn_err(CN_EINPUT, "%s: frames: the %s split is empty", path, split_names[split]);
    for (size_t i = 0; !rc && i < json_array_size(frames); i++)
        rc = load_frame(s, dir, path, j, json_array_get(frames, i), split, (int)i, angle, o);
    json_decref(j);
    return rc;
}

static int load_split(Scene *s, const char *dir, int split, const SceneOpts *o) {
    char name[64], path[2048];
    snprintf(name, sizeof name, "transforms_%s.json", split_names[split]);
    cn_path_join(path, sizeof path, dir, name);
    /* val and test are optional; train too when rendering from poses */
    if ((split != SPLIT_TRAIN || o->images_optional) && !cn_file_exists(path)) return 0;
    return load_split_file(s, dir, path, split, o);
}

// --- depth -------------------------------------------------------------------------
/* Optional metric depth beside an image: <image stem>_depth.exr (as clnerf synth
 * writes it), float distance along the ray in world units, 0 where nothing is hit.
 * The published NeRF-synthetic r_N_depth_0001.png are 8-bit visualisations and are
 * not read. Downscaling box-averages the full-resolution distances. */
static int load_depth(Camera *c, int factor) {
    char p[sizeof c->file + 16];
    snprintf(p, sizeof p, "%s", c->file);
    char *dot = strrchr(p, '.'), *slash = strrchr(p, '/');
    if (dot && (!slash || dot > slash)) *dot = 0;
    strcat(p, "_depth.exr");
    Image im;
    int rc = scene_read_depth(p, c, factor, &im);
    if (rc) return rc == 1 ? 0 : rc;
    c->depth = cn_malloc(sizeof(float) * (size_t)c->w * c->h);
    for (size_t i = 0; i < (size_t)c->w * c->h; i++) c->depth[i] = im.px[i * im.c];
    img_free(&im);
    return 0;
}

// --- the loader --------------------------------------------------------------------
/* file: one split file (a pose file, every frame to `split`), or NULL for the
 * transforms_{train,val,test}.json of dir. */
int blender_load(Scene *s, const char *dir, const char *file, int split, const SceneOpts *o) {
    scene_init(s, "blender", dir, file, o, 0, 0, 0); /* near 2, far 6, box [-1.5, 1.5]^3 */
    int rc = 0;
    if (file) rc = load_split_file(s, dir, file, split, o);
    for (int sp = 0; !file && sp < NSPLIT && !rc; sp++) rc = load_split(s, dir, sp, o);
    if (!rc && s->ncam == 0) rc = cn_err(CN_EINPUT, "%s: no transforms_{train,val,test}.json with frames", dir);
    if (!rc) rc = scene_finish(s, o, 1);
    for (int i = 0; !rc && i < s->ncam; i++)
        if (scene_wants_images(o, s->cams[i].split) && !s->cams[i].no_image)
            rc = load_depth(&s->cams[i], o->downscale > 1 ? o->downscale : 1);
    if (rc) scene_free(s);
    return rc;
}

int scene_load_blender(Scene *s, const char *dir, const SceneOpts *o) { return blender_load(s, dir, NULL, 0, o); }
