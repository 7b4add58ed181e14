/* splat_model.c - see splat_model.h. */
#define _POSIX_C_SOURCE 200809L
#include "splat_model.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../render/render.h"
#include "../util/util.h"
#include "raster.h"

typedef struct SplatImpl {
    SplatRaster r;
    float bg[3];
    int warned_lens;
} SplatImpl;

void splat_camera_from(const Camera *cm, SplatCamera *sc) {
    memset(sc, 0, sizeof *sc);
    sc->w = cm->w;
    sc->h = cm->h;
    sc->fx = cm->fx;
    sc->fy = cm->fy;
    sc->cx = cm->cx;
    sc->cy = cm->cy;
    const double *m = cm->c2w_orig; /* 4x4 row-major, OpenGL camera axes */
    const double flip[3] = {1, -1, -1};
    for (int r = 0; r < 3; r++) {
        double t = 0;
        for (int k = 0; k < 3; k++) {
            double v = flip[r] * m[k * 4 + r]; /* row r of diag(flip) R^T */
            sc->w2c[r * 4 + k] = (float)v;
            t -= v * m[k * 4 + 3];
        }
        sc->w2c[r * 4 + 3] = (float)t;
    }
}

static int splat_render_view(Model *m, const Scene *s, int cam, View *v) {
    SplatImpl *im = m->impl;
    const Camera *cm = &s->cams[cam];
    if (cm->dist_model != CAM_DIST_NONE && !im->warned_lens) {
        fprintf(stderr, "clnerf: note: %s: the camera's lens distortion is not applied to splats (rasterized as a pinhole, "
                "as the reference renders undistorted images)\n", cm->name);
        im->warned_lens = 1;
    }
    view_alloc(v, cm->w, cm->h);
    SplatCamera sc;
    splat_camera_from(cm, &sc);
    int rc = splat_render(&im->r, &sc, im->bg, v->rgb, v->zdepth, v->acc);
    if (rc) return rc;
    for (int y = 0; y < cm->h; y++)
        for (int x = 0; x < cm->w; x++) {
            size_t p = (size_t)y * cm->w + x;
            /* the view depth is camera z; the distance along the pixel's ray is z |d| with d_z = 1 */
            float dx = (x + 0.5f - cm->cx) / cm->fx, dy = (y + 0.5f - cm->cy) / cm->fy, z = v->zdepth[p];
            v->depth[p] = z * sqrtf(dx * dx + dy * dy + 1.0f);
            v->disp[p] = z > 0 ? 1.0f / z : 0.0f;
        }
    return 0;
}

static void splat_destroy(Model *m) {
    SplatImpl *im = m->impl;
    if (!im) return;
    splat_raster_free(&im->r);
    free(im);
    m->impl = NULL;
}

Model *splat_model_create(Clx *c, const Splats *s, const float bg[3], const char *name, int *rc) {
    /* the set, its projection and a key for each of the (about 4) tiles a Gaussian touches */
    double extra = (double)splat_raster_bytes_per_gaussian(s->sh_degree) + 4.0 * splat_raster_bytes_per_key();
    if ((*rc = splats_check_fits(name, s->n, s->sh_degree, c->global_mem, c->max_alloc, extra)) != 0) return NULL;
    Model *m = cn_calloc(1, sizeof *m);
    SplatImpl *im = cn_calloc(1, sizeof *im);
    m->type = "splat";
    m->c = c;
    m->impl = im;
    m->render_rays = 4096; /* callers that batch rays size their batchers by it; never used to render */
    m->render_view = splat_render_view;
    m->destroy = splat_destroy;
    memcpy(im->bg, bg, sizeof im->bg);
    if ((*rc = splat_raster_init(&im->r, c)) != 0 || (*rc = splat_raster_upload(&im->r, s)) != 0) {
        model_destroy(m);
        return NULL;
    }
    return m;
}

const struct SplatTiming *splat_model_timing(const Model *m) {
    return m && m->impl && !strcmp(m->type, "splat") ? &((const SplatImpl *)m->impl)->r.t : NULL;
}

static int parse_bg(const char *bg, int white_default, float out[3]) {
    if (!bg || !bg[0] || !strcmp(bg, "auto")) {
        out[0] = out[1] = out[2] = white_default ? 1.0f : 0.0f;
        return 0;
    }
    if (!strcmp(bg, "white") || !strcmp(bg, "black")) {
        out[0] = out[1] = out[2] = bg[0] == 'w' ? 1.0f : 0.0f;
        return 0;
    }
    char tail;
    if (sscanf(bg, "%f,%f,%f%c", &out[0], &out[1], &out[2], &tail) == 3) {
        int ok = 1;
        for (int k = 0; k < 3; k++) ok &= isfinite(out[k]) && out[k] >= 0 && out[k] <= 1;
        if (ok) return 0;
    }
    return cn_err(CN_EINPUT, "--bg: '%s' is not auto, white, black or R,G,B with each in [0, 1]", bg);
}

int splat_run_open(Run *r, const char *ply, const RunSource *src, const char *device, int images_mask, const char *bg) {
    memset(r, 0, sizeof *r);
    snprintf(r->dir, sizeof r->dir, "%s", ply);
    size_t n = strlen(r->dir);
    if (n > 4 && !strcmp(r->dir + n - 4, ".ply")) r->dir[n - 4] = 0;
    nerf_config_defaults(&r->cfg);
    snprintf(r->cfg.model, sizeof r->cfg.model, "splat");
    Splats sp;
    int rc = splats_read_ply(ply, &sp);
    if (rc) return rc;
    /* the background: Blender scenes' ground truth is composited on white */
    const char *fmt = src && src->data && src->data[0] ? scene_detect(src->data) : NULL;
    float bgc[3];
    if ((rc = parse_bg(bg, fmt && !strcmp(fmt, "blender"), bgc)) != 0) { splats_free(&sp); return rc; }
    int white = bgc[0] == 1 && bgc[1] == 1 && bgc[2] == 1;
    r->cfg.white_bkgd = white;
    SceneOpts so;
    scene_opts_default(&so);
    so.white_bkgd = white;
    so.load_images = images_mask != 0;
    so.splits_mask = images_mask > 0 ? images_mask : 0;
    so.images_optional = 1;
    if (src && src->downscale > 0) so.downscale = src->downscale;
    if (src) {
        so.pick_every = src->every;
        so.pick_max = src->max_views;
    }
    if (src && src->poses) rc = scene_load_poses(&r->scene, src->poses, src->split, &so);
    else if (src && src->data && src->data[0]) rc = scene_load(&r->scene, src->data, &so);
    else { /* no cameras: a camera path file gives them, in the .ply's world as is */
        snprintf(r->scene.format, sizeof r->scene.format, "splats");
        snprintf(r->scene.dir, sizeof r->scene.dir, "%s", ply);
        for (int k = 0; k < 3; k++) {
            r->scene.norm_scale[k] = 1;
            r->scene.box_min[k] = -1;
            r->scene.box_max[k] = 1;
        }
        r->scene.near = 0.01f;
        r->scene.far = 100;
        r->scene.pixel_offset = 1;
        r->scene.normalize_dirs = 1;
        r->scene.aabb_scale = 1;
        r->scene.white_bkgd = white;
        /* one placeholder camera: the template a path file's frames are made from */
        r->scene.ncam = 1;
        r->scene.cams = cn_calloc(1, sizeof(Camera));
        Camera *c = &r->scene.cams[0];
        c->split = SPLIT_TEST;
        c->w = c->h = 1;
        c->fx = c->fy = 1;
        c->cx = c->cy = 0.5f;
        c->c2w_orig[0] = c->c2w_orig[5] = c->c2w_orig[10] = c->c2w_orig[15] = 1;
        c->c2w[0] = c->c2w[5] = c->c2w[10] = 1;
        c->near = r->scene.near;
        c->far = r->scene.far;
        c->no_image = 1;
        snprintf(c->name, sizeof c->name, "none");
        r->scene.count[SPLIT_TEST] = 1;
        r->scene.nmissing = 1;
    }
    if (!rc) rc = clx_open(&r->cl, device);
    if (!rc) {
        r->model = splat_model_create(&r->cl, &sp, bgc, ply, &rc);
    }
    splats_free(&sp);
    if (rc) {
        if (r->cl.ctx) clx_close(&r->cl);
        scene_free(&r->scene);
        memset(&r->cl, 0, sizeof r->cl);
    }
    return rc;
}
