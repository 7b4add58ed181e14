/* engine.c - see engine.h. */
#include "engine.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../render/render.h"
#include "../scene/rays.h"
#include "../scene/scene_int.h" /* scene_box_bounds: the loaders' near/far rule */
#include "../util/util.h"

unsigned char vw_u8(float v) {
    v = v > 0.0f ? (v < 1.0f ? v : 1.0f) : 0.0f; /* NaN -> 0 */
    return (unsigned char)lrintf(v * 255.0f);
}

/* The scene box's centre (normalised world) and the cameras' mean distance to it. */
static void box_centre(const Scene *s, float ctr[3]) {
    for (int k = 0; k < 3; k++) ctr[k] = 0.5f * (s->box_min[k] + s->box_max[k]);
}

static float mean_camera_distance(const Scene *s) {
    float ctr[3];
    box_centre(s, ctr);
    double sum = 0;
    for (int i = 0; i < s->ncam; i++) {
        const float *m = s->cams[i].c2w;
        double d2 = 0;
        for (int k = 0; k < 3; k++) d2 += (m[k * 4 + 3] - ctr[k]) * (m[k * 4 + 3] - ctr[k]);
        sum += sqrt(d2);
    }
    return s->ncam ? (float)(sum / s->ncam) : 0.0f;
}

void vw_engine_camera(const Scene *s, float ref_dist, const VwCamera *vc, Camera *c) {
    memset(c, 0, sizeof *c);
    c->split = SPLIT_TEST;
    c->no_image = 1;
    snprintf(c->name, sizeof c->name, "view");
    snprintf(c->file, sizeof c->file, "view");
    c->w = vc->w;
    c->h = vc->h;
    c->fx = (float)vc->fx;
    c->fy = (float)vc->fy;
    c->cx = (float)vc->cx;
    c->cy = (float)vc->cy;
    memcpy(c->c2w_orig, vc->c2w, sizeof c->c2w_orig);
    for (int r = 0; r < 3; r++) { /* as the loaders normalise a pose */
        for (int k = 0; k < 3; k++) c->c2w[r * 4 + k] = (float)(s->norm_scale[r] * c->c2w_orig[r * 4 + k]);
        c->c2w[r * 4 + 3] = (float)(s->norm_scale[r] * c->c2w_orig[r * 4 + 3] + s->norm_offset[r]);
    }
    float org[3];
    for (int k = 0; k < 3; k++) org[k] = (float)(s->norm_scale[k] * c->c2w_orig[k * 4 + 3] + s->norm_offset[k]);
    switch (s->bounds) {
    case SCENE_BOUNDS_RAYBOX: /* per ray in the kernel; the camera's from its centre */
        scene_box_bounds(org, s->box_min, s->box_max, 1e-10f, &c->near, &c->far);
        break;
    case SCENE_BOUNDS_BOX: { /* camera-z bound: the box distance times the widest pixel's cosine */
        double diag = 0;
        for (int k = 0; k < 3; k++) diag += (s->box_max[k] - s->box_min[k]) * (s->box_max[k] - s->box_min[k]);
        float nmin = (float)(1e-3 * sqrt(diag));
        scene_box_bounds(org, s->box_min, s->box_max, nmin, &c->near, &c->far);
        double tx = fmax(c->cx, c->w - c->cx) / c->fx, ty = fmax(c->cy, c->h - c->cy) / c->fy;
        float nz = (float)(c->near / sqrt(1 + tx * tx + ty * ty));
        c->near = nz > nmin ? nz : nmin;
        break;
    }
    default: { /* FIXED; CAMERA (a novel view has no points of its own): the scene's, */
        c->near = s->near;
        c->far = s->far;
        /* moved with the camera once it is more than 10% nearer or farther than the dataset's
         * cameras (zoomed out, a Blender scene's 2..6 would cut it away) */
        float ctr[3];
        box_centre(s, ctr);
        double d2 = 0;
        for (int k = 0; k < 3; k++) d2 += (org[k] - ctr[k]) * (org[k] - ctr[k]);
        double d = sqrt(d2), off = d - ref_dist, tol = 0.1 * ref_dist;
        if (ref_dist > 0 && fabs(off) > tol) {
            double sh = off > 0 ? off - tol : off + tol;
            double nr = c->near + sh, fr = c->far + sh;
            c->near = (float)(nr > 1e-3 * c->near ? nr : 1e-3 * c->near);
            c->far = (float)(fr > c->near ? fr : c->near * 2);
        }
        break;
    }
    }
}

void vw_engine_init(VwEngine *e, Model *m, const Scene *s, int cap) {
    memset(e, 0, sizeof *e);
    e->m = m;
    e->s = s;
    e->cap = cap;
    e->one = *s;
    e->ref_dist = mean_camera_distance(s);
    VwCamera vc = {{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 4, 0, 0, 0, 1}, 8, 8, 8, 8, 4, 4};
    vw_engine_camera(s, e->ref_dist, &vc, &e->cam);
    e->one.ncam = 1;
    e->one.cams = &e->cam;
    memset(e->one.count, 0, sizeof e->one.count);
    e->one.count[SPLIT_TEST] = 1;
    e->one.nmissing = 1;
    batcher_init(&e->bt, m->c, &e->one, cap, 0, -1);
    size_t f = sizeof(float);
    e->out.rgb = clx_alloc(m->c, (size_t)cap * 3 * f);
    e->out.depth = clx_alloc(m->c, (size_t)cap * f);
    e->out.acc = clx_alloc(m->c, (size_t)cap * f);
    e->dh = cn_malloc((size_t)cap * 3 * f);
    e->ids = cn_malloc((size_t)cap * 2 * sizeof(uint32_t));
}

void vw_engine_free(VwEngine *e) {
    if (!e->m) return;
    Clx *c = e->m->c;
    clx_free(c, e->out.rgb);
    clx_free(c, e->out.depth);
    clx_free(c, e->out.acc);
    batcher_free(&e->bt);
    free(e->dh);
    free(e->ids);
    memset(e, 0, sizeof *e);
}

void vw_frame_begin(VwEngine *e, VwFrame *f, const VwCamera *cam, int mode) {
    memset(f, 0, sizeof *f);
    f->cam = *cam;
    f->mode = mode;
    f->npx = (long)cam->w * cam->h;
    f->rgb = cn_malloc((size_t)f->npx * 3 * sizeof(float));
    if (mode != VW_MODE_RGB) f->acc = cn_malloc((size_t)f->npx * sizeof(float));
    if (mode == VW_MODE_DEPTH) f->depth = cn_malloc((size_t)f->npx * sizeof(float));
    /* the camera record on the device: the batcher holds one camera */
    vw_engine_camera(e->s, e->ref_dist, cam, &e->cam);
    float rec[CAM_FLOATS];
    scene_pack_cameras(&e->one, rec);
    clx_write(e->m->c, e->bt.cams, rec, sizeof rec);
}

int vw_frame_step(VwEngine *e, VwFrame *f, int max_rays) {
    if (f->done >= f->npx) return 1;
    double t0 = cn_now();
    if (e->m->render_view) { /* a model that renders whole views (splats): the frame at once */
        View v;
        if (e->m->render_view(e->m, &e->one, 0, &v)) cn_die_last(CN_ERUNTIME);
        memcpy(f->rgb, v.rgb, (size_t)f->npx * 3 * sizeof(float));
        if (f->acc) memcpy(f->acc, v.acc, (size_t)f->npx * sizeof(float));
        if (f->depth) memcpy(f->depth, v.depth, (size_t)f->npx * sizeof(float));
        view_free(&v);
        f->done = f->npx;
        double dt = cn_now() - t0;
        f->seconds += dt;
        if (dt > 0) e->rays_per_s = e->rays_per_s > 0 ? 0.7 * e->rays_per_s + 0.3 * f->npx / dt : f->npx / dt;
        return 1;
    }
    int want = max_rays > 0 && max_rays < e->cap ? max_rays : e->cap;
    Clx *c = e->m->c;
    size_t fl = sizeof(float);
    int n = rays_camera_ids(&e->one, 0, f->done, want, e->ids);
    if (n <= 0) {
        f->done = f->npx;
        return 1;
    }
    batcher_make(&e->bt, e->ids, n);
    RenderOut out;
    memset(&out, 0, sizeof out);
    out.rgb = e->out.rgb;
    out.acc = f->acc ? e->out.acc : NULL;
    out.depth = f->depth ? e->out.depth : NULL;
    e->m->render(e->m, &e->bt.b, &out);
    long st = f->done;
    clx_read(c, out.rgb, f->rgb + st * 3, (size_t)n * 3 * fl);
    if (f->acc) clx_read(c, out.acc, f->acc + st, (size_t)n * fl);
    if (f->depth) {
        /* the ray parameter t to a distance along the ray, as render_view does */
        clx_read(c, out.depth, f->depth + st, (size_t)n * fl);
        clx_read(c, e->bt.b.d, e->dh, (size_t)n * 3 * fl);
        for (int i = 0; i < n; i++) {
            const float *d = e->dh + 3 * i;
            f->depth[st + i] *= sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        }
    }
    f->done += n;
    double dt = cn_now() - t0;
    f->seconds += dt;
    if (dt > 0) {
        double rps = n / dt;
        e->rays_per_s = e->rays_per_s > 0 ? 0.7 * e->rays_per_s + 0.3 * rps : rps;
    }
    return f->done >= f->npx;
}

unsigned char *vw_frame_picture(const VwFrame *f, float *near, float *far) {
    long n = f->npx;
    unsigned char *px = cn_malloc((size_t)n * 3);
    *near = *far = 0;
    if (f->mode == VW_MODE_RGB) {
        for (long i = 0; i < n * 3; i++) px[i] = vw_u8(f->rgb[i]);
    } else if (f->mode == VW_MODE_OPACITY) {
        for (long i = 0; i < n; i++) px[3 * i] = px[3 * i + 1] = px[3 * i + 2] = vw_u8(f->acc[i]);
    } else {
        float lo = f->depth[0], hi = f->depth[0];
        for (long i = 1; i < n; i++) { /* the fallback range: every pixel's */
            if (isfinite(f->depth[i]) && f->depth[i] < lo) lo = f->depth[i];
            if (isfinite(f->depth[i]) && f->depth[i] > hi) hi = f->depth[i];
        }
        depth_range(f->depth, f->acc, (int)n, &lo, &hi);
        float span = hi > lo ? hi - lo : 1.0f;
        for (long i = 0; i < n; i++) {
            float rgb[3] = {1, 1, 1};
            if (f->acc[i] >= 0.5f) colormap_turbo((f->depth[i] - lo) / span, rgb);
            for (int k = 0; k < 3; k++) px[3 * i + k] = vw_u8(rgb[k]);
        }
        *near = lo;
        *far = hi;
    }
    return px;
}

void vw_frame_free(VwFrame *f) {
    free(f->rgb);
    free(f->depth);
    free(f->acc);
    memset(f, 0, sizeof *f);
}
