/* render.c - whole views, camera paths, depth pictures and comparison sheets. */
#include "render.h"

#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../img/image.h"
#include "../scene/distort.h"
#include "../scene/rays.h"
#include "../train/plot.h"
#include "../train/progress.h"
#include "../train/train.h"
#include "../util/util.h"

// ----------------------------------------------------------------------------
// views

void render_view(Model *m, Batcher *bt, const Scene *s, int cam, View *v, void (*progress)(double f, void *arg),
                 void *arg) {
    Clx *c = m->c;
    const Camera *cm = &s->cams[cam];
    size_t np = (size_t)cm->w * cm->h, f = sizeof(float);
    memset(v, 0, sizeof *v);
    v->w = cm->w;
    v->h = cm->h;
    v->rgb = cn_malloc(np * 3 * f);
    v->depth = cn_malloc(np * f);
    v->zdepth = cn_malloc(np * f);
    v->acc = cn_malloc(np * f);
    v->disp = cn_malloc(np * f);
    int cap = bt->cap;
    uint32_t *ids = cn_malloc((size_t)cap * 2 * sizeof(uint32_t));
    RenderOut out;
    memset(&out, 0, sizeof out);
    out.rgb = clx_alloc(c, (size_t)cap * 3 * f);
    out.depth = clx_alloc(c, (size_t)cap * f);
    out.acc = clx_alloc(c, (size_t)cap * f);
    out.disp = clx_alloc(c, (size_t)cap * f);
    float *dh = cn_malloc((size_t)cap * 3 * f);
    for (long start = 0; start < (long)np; start += cap) {
        int n = rays_camera_ids(s, cam, start, cap, ids);
        if (n <= 0) break;
        batcher_make(bt, ids, n);
        m->render(m, &bt->b, &out);
        clx_read(c, out.rgb, v->rgb + start * 3, (size_t)n * 3 * f);
        clx_read(c, out.acc, v->acc + start, (size_t)n * f);
        clx_read(c, out.disp, v->disp + start, (size_t)n * f);
        /* depth is the ray parameter t: a distance when directions are unit, else the
         * camera z (nerf-pytorch's d has camera z = 1); |d| converts between them */
        clx_read(c, out.depth, v->depth + start, (size_t)n * f);
        clx_read(c, bt->b.d, dh, (size_t)n * 3 * f);
        for (int i = 0; i < n; i++) {
            long p = start + i;
            int x = (int)(p % cm->w), y = (int)(p / cm->w);
            float off = s->pixel_offset ? 0.5f : 0.0f;
            float dx = (x + off - cm->cx) / cm->fx, dy = (y + off - cm->cy) / cm->fy;
            float dnorm = sqrtf(dh[3 * i] * dh[3 * i] + dh[3 * i + 1] * dh[3 * i + 1] + dh[3 * i + 2] * dh[3 * i + 2]);
            float dist = v->depth[p] * dnorm;
            v->depth[p] = dist;
            if (cm->dist_model != CAM_DIST_NONE) {
                /* the undistorted ray's cosine to the axis (as kernels/rays.cl undistorts) */
                double dc[3];
                dist_direction(cm->dist_model, cm->dist, dx, dy, dc);
                double cs = -dc[2] / sqrt(dc[0] * dc[0] + dc[1] * dc[1] + dc[2] * dc[2]);
                v->zdepth[p] = (float)(dist * cs);
            } else {
                v->zdepth[p] = dist / sqrtf(dx * dx + dy * dy + 1.0f);
            }
        }
        if (progress) progress((double)(start + n) / (double)np, arg);
    }
    free(dh);
    free(ids);
    clx_free(c, out.rgb); clx_free(c, out.depth); clx_free(c, out.acc); clx_free(c, out.disp);
}

void view_free(View *v) {
    free(v->rgb); free(v->depth); free(v->zdepth); free(v->acc); free(v->disp);
    memset(v, 0, sizeof *v);
}

// ----------------------------------------------------------------------------
// colour maps (polynomial fits: turbo by Google, viridis by matplotlib's data)

static float clamp01(float x) { return x < 0 ? 0 : (x > 1 ? 1 : x); }

void colormap_turbo(float t, float rgb[3]) {
    t = clamp01(t);
    const float r4[6] = {0.13572138f, 4.61539260f, -42.66032258f, 132.13108234f, -152.94239396f, 59.28637943f};
    const float g4[6] = {0.09140261f, 2.19418839f, 4.84296658f, -14.18503333f, 4.27729857f, 2.82956604f};
    const float b4[6] = {0.10667330f, 12.64194608f, -60.58204836f, 110.36276771f, -89.90310912f, 27.34824973f};
    float p = 1, r = 0, g = 0, b = 0;
    for (int i = 0; i < 6; i++) {
        r += r4[i] * p; g += g4[i] * p; b += b4[i] * p;
        p *= t;
    }
    rgb[0] = clamp01(r); rgb[1] = clamp01(g); rgb[2] = clamp01(b);
}

void colormap_viridis(float t, float rgb[3]) {
    t = clamp01(t);
    const float c0[3] = {0.2777273272234177f, 0.005407344544966578f, 0.3340998053353061f};
    const float c1[3] = {0.1050930431085774f, 1.404613529898575f, 1.384590162594685f};
    const float c2[3] = {-0.3308618287255563f, 0.214847559468213f, 0.09509516302823659f};
    const float c3[3] = {-4.634230498983486f, -5.799100973351585f, -19.33244095627987f};
    const float c4[3] = {6.228269936347081f, 14.17993336680509f, 56.69055260068105f};
    const float c5[3] = {4.776384997670288f, -13.74514537774601f, -65.35303263337234f};
    const float c6[3] = {-5.435455855934631f, 4.645852612178535f, 26.3124352495832f};
    for (int i = 0; i < 3; i++)
        rgb[i] = clamp01(c0[i] + t * (c1[i] + t * (c2[i] + t * (c3[i] + t * (c4[i] + t * (c5[i] + t * c6[i]))))));
}

static int cmp_float(const void *a, const void *b) {
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

void depth_range(const float *depth, const float *acc, int n, float *near, float *far) {
    float *v = cn_malloc((size_t)(n ? n : 1) * sizeof(float));
    int k = 0;
    for (int i = 0; i < n; i++)
        if ((!acc || acc[i] >= 0.5f) && isfinite(depth[i])) v[k++] = depth[i];
    if (k >= 16) {
        qsort(v, (size_t)k, sizeof(float), cmp_float);
        float lo = v[k / 50], hi = v[k - 1 - k / 50];
        if (hi > lo) { *near = lo; *far = hi; }
    }
    free(v);
}

float *depth_picture(const float *depth, const float *acc, int w, int h, float near, float far, int viridis,
                     int *out_h) {
    int bar = 24, H = h + bar;
    float *px = cn_malloc((size_t)w * H * 3 * sizeof(float));
    float span = far > near ? far - near : 1.0f;
    for (int i = 0; i < w * h; i++) {
        float *o = px + 3 * i;
        if (acc && acc[i] < 0.5f) { o[0] = o[1] = o[2] = 1.0f; continue; }
        float t = (depth[i] - near) / span;
        if (viridis) colormap_viridis(t, o); else colormap_turbo(t, o);
    }
    /* colour bar: a gradient strip, then the near and far values as text */
    for (int y = h; y < H; y++)
        for (int x = 0; x < w; x++) {
            float *o = px + 3 * ((size_t)y * w + x);
            if (y < h + 8) {
                float t = (float)x / (float)(w > 1 ? w - 1 : 1);
                if (viridis) colormap_viridis(t, o); else colormap_turbo(t, o);
            } else {
                o[0] = o[1] = o[2] = 1.0f;
            }
        }
    char lo[32], hi[32];
    snprintf(lo, sizeof lo, "%.2f", near);
    snprintf(hi, sizeof hi, "%.2f", far);
    const float black[3] = {0, 0, 0};
    plot_text(px, w, H, 2, h + 11, lo, black);
    plot_text(px, w, H, w - 2 - plot_text_width(hi), h + 11, hi, black);
    *out_h = H;
    return px;
}

int write_sheet(const char *path, const float *gt, const float *rgb, const float *depth_rgb, int w, int h,
                int depth_h) {
    int panels = gt ? 4 : 2, gap = 4;
    int W = panels * w + (panels - 1) * gap, H = depth_h > h ? depth_h : h;
    float *px = cn_malloc((size_t)W * H * 3 * sizeof(float));
    for (size_t i = 0; i < (size_t)W * H * 3; i++) px[i] = 1.0f;
    int col = 0;
    const float *panel_src[4];
    int np = 0;
    if (gt) panel_src[np++] = gt;
    panel_src[np++] = rgb;
    for (int p = 0; p < np; p++, col++)
        for (int y = 0; y < h; y++)
            memcpy(px + ((size_t)y * W + col * (w + gap)) * 3, panel_src[p] + (size_t)y * w * 3, (size_t)w * 3 * sizeof(float));
    if (gt) { /* |error| heat map, mean over channels, scaled so 0.25 is the top of the map */
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++) {
                size_t i = ((size_t)y * w + x) * 3;
                float e = (fabsf(gt[i] - rgb[i]) + fabsf(gt[i + 1] - rgb[i + 1]) + fabsf(gt[i + 2] - rgb[i + 2])) / 3.0f;
                colormap_turbo(e * 4.0f, px + ((size_t)y * W + col * (w + gap) + x) * 3);
            }
        col++;
    }
    for (int y = 0; y < depth_h; y++)
        memcpy(px + ((size_t)y * W + col * (w + gap)) * 3, depth_rgb + (size_t)y * w * 3, (size_t)w * 3 * sizeof(float));
    int rc = img_write_png(path, W, H, 3, px);
    free(px);
    return rc;
}

// ----------------------------------------------------------------------------
// camera paths

int render_path_scene(const Scene *s, const char *kind, int n, Scene *out) {
    int spiral = !strcmp(kind, "spiral");
    if (!spiral && strcmp(kind, "orbit")) return cn_err(CN_EINPUT, "--path: unknown path '%s' (use orbit or spiral)", kind);
    if (n < 1) return cn_err(CN_EINPUT, "--frames: needs at least 1 frame, got %d", n);
    if (s->ncam < 1) return cn_err(CN_EINPUT, "%s: no cameras to place a path around", s->dir);
    /* centre of the scene box; mean radius and height of the cameras around it */
    float ctr[3], rad = 0, hz = 0;
    for (int k = 0; k < 3; k++) ctr[k] = 0.5f * (s->box_min[k] + s->box_max[k]);
    const Camera *ref = &s->cams[0];
    for (int i = 0; i < s->ncam; i++) {
        if (s->cams[i].split == SPLIT_TEST) { ref = &s->cams[i]; break; }
    }
    for (int i = 0; i < s->ncam; i++) {
        const float *M = s->cams[i].c2w;
        float dx = M[3] - ctr[0], dy = M[7] - ctr[1], dz = M[11] - ctr[2];
        rad += sqrtf(dx * dx + dy * dy);
        hz += dz;
    }
    rad /= (float)s->ncam;
    hz /= (float)s->ncam;
    *out = *s;
    out->cams = cn_calloc((size_t)n, sizeof(Camera));
    out->ncam = n;
    memset(out->count, 0, sizeof out->count);
    out->count[SPLIT_TEST] = n;
    for (int i = 0; i < n; i++) {
        Camera *cm = &out->cams[i];
        *cm = *ref;
        cm->rgb = cm->alpha = cm->depth = NULL;
        cm->split = SPLIT_TEST;
        cm->frame = i;
        snprintf(cm->name, sizeof cm->name, "path_%04d.png", i);
        float th = 2.0f * (float)M_PI * (float)i / (float)n;
        float z = spiral ? hz * (0.5f + (float)i / (float)(n > 1 ? n - 1 : 1)) : hz;
        float pos[3] = {ctr[0] + rad * cosf(th), ctr[1] + rad * sinf(th), ctr[2] + z};
        /* OpenGL camera: looks down -z, y up; world up is +z */
        float fwd[3] = {ctr[0] - pos[0], ctr[1] - pos[1], ctr[2] - pos[2]};
        float fl = sqrtf(fwd[0] * fwd[0] + fwd[1] * fwd[1] + fwd[2] * fwd[2]);
        for (int k = 0; k < 3; k++) fwd[k] /= fl;
        float up[3] = {0, 0, 1};
        float right[3] = {fwd[1] * up[2] - fwd[2] * up[1], fwd[2] * up[0] - fwd[0] * up[2], fwd[0] * up[1] - fwd[1] * up[0]};
        float rl = sqrtf(right[0] * right[0] + right[1] * right[1] + right[2] * right[2]);
        if (rl < 1e-6f) { right[0] = 1; right[1] = 0; right[2] = 0; rl = 1; }
        for (int k = 0; k < 3; k++) right[k] /= rl;
        float cup[3] = {right[1] * fwd[2] - right[2] * fwd[1], right[2] * fwd[0] - right[0] * fwd[2], right[0] * fwd[1] - right[1] * fwd[0]};
        for (int r = 0; r < 3; r++) {
            cm->c2w[4 * r + 0] = right[r];
            cm->c2w[4 * r + 1] = cup[r];
            cm->c2w[4 * r + 2] = -fwd[r];
            cm->c2w[4 * r + 3] = pos[r];
        }
        /* the dataset-world pose: undo the per-axis normalisation */
        memset(cm->c2w_orig, 0, sizeof cm->c2w_orig);
        for (int r = 0; r < 3; r++) {
            for (int k = 0; k < 3; k++) cm->c2w_orig[4 * r + k] = cm->c2w[4 * r + k] / s->norm_scale[r];
            cm->c2w_orig[4 * r + 3] = (cm->c2w[4 * r + 3] - s->norm_offset[r]) / s->norm_scale[r];
        }
        cm->c2w_orig[15] = 1;
    }
    return 0;
}

// ----------------------------------------------------------------------------
// a split or a path of a run, to files

static void bar(double f, void *arg) {
    const char *label = arg;
    if (!isatty(1)) return;
    int n = (int)(f * 30);
    printf("\r%s [", label);
    for (int i = 0; i < 30; i++) putchar(i < n ? '#' : '.');
    printf("] %3.0f%%", f * 100);
    fflush(stdout);
}

static void stem_of(const char *name, char *stem, size_t n) {
    snprintf(stem, n, "%s", name);
    char *dot = strrchr(stem, '.');
    if (dot) *dot = 0;
}

int render_views(Run *r, const Scene *s, const char *outdir, int with_gt, const RenderSettings *o) {
    int split = -1;
    if (!s->ncam) return cn_err(CN_EINPUT, "nothing to render");
    for (int k = 0; k < NSPLIT; k++) if (!strcmp(o->split, split_names[k])) split = k;
    if (with_gt && split < 0) return cn_err(CN_EINPUT, "--split: unknown split '%s' (test, val or train)", o->split);
    if (with_gt && s->count[split] == 0) return cn_err(CN_EINPUT, "%s: the scene has no %s split", s->dir, o->split);
    int viridis = o->viridis, zk = o->zdepth;
    int rc = cn_mkdirs(outdir);
    if (rc) return rc;
    Batcher bt;
    batcher_init(&bt, &r->cl, s, o->chunk, 0, -1);
    int k = 0, done = 0, total = 0;
    for (int i = 0; i < s->ncam; i++) if (!with_gt || s->cams[i].split == split) total++;
    int want = (total + o->every - 1) / o->every;
    if (o->max_views > 0 && want > o->max_views) want = o->max_views;
    int nogt = 0;
    for (int i = 0, kk = 0, d = 0; with_gt && i < s->ncam && d < want; i++) {
        if (s->cams[i].split != split || kk++ % o->every) continue;
        d++;
        nogt += s->cams[i].no_image;
    }
    if (nogt)
        printf("%d of the %d %s views have no ground-truth image: rendering them from their poses alone\n", nogt, want,
               o->split);
    double t0 = cn_now();
    for (int i = 0; i < s->ncam && done < want; i++) {
        const Camera *cm = &s->cams[i];
        if (with_gt && cm->split != split) continue;
        if (k++ % o->every) continue;
        char label[200], stem[128], path[2 * OPT_STRLEN + 200], eta[32];
        /* ETA from the mean time per view so far */
        double el = cn_now() - t0;
        progress_hms(done ? el / done * (want - done) : -1, eta, sizeof eta);
        snprintf(label, sizeof label, "view %d/%d %s (ETA %s)", done + 1, want, cm->name, eta);
        View v;
        double tv = cn_now();
        render_view(r->model, &bt, s, i, &v, bar, label);
        double took = cn_now() - tv;
        stem_of(cm->name, stem, sizeof stem);
        int w = v.w, h = v.h;
        rc = img_write_png(cn_path_join(path, sizeof path, outdir, cm->name), w, h, 3, v.rgb);
        char fname[200];
        snprintf(fname, sizeof fname, "%s_depth.exr", stem);
        if (!rc) rc = img_write_float(cn_path_join(path, sizeof path, outdir, fname), w, h, 1, zk ? v.zdepth : v.depth);
        snprintf(fname, sizeof fname, "%s_opacity.png", stem);
        if (!rc) rc = img_write_png(cn_path_join(path, sizeof path, outdir, fname), w, h, 1, v.acc);
        /* colour-map range: the 2nd..98th percentile of the opaque pixels' depth
         * (the camera's near/far when too few pixels are opaque) */
        const float *dk0 = zk ? v.zdepth : v.depth;
        float nearv = cm->near, farv = cm->far;
        depth_range(dk0, v.acc, w * h, &nearv, &farv);
        const float *dk = zk ? v.zdepth : v.depth;
        int dh = 0;
        float *dpic = depth_picture(dk, v.acc, w, h, nearv, farv, viridis, &dh);
        snprintf(fname, sizeof fname, "%s_depth.png", stem);
        if (!rc) rc = img_write_png(cn_path_join(path, sizeof path, outdir, fname), w, dh, 3, dpic);
        snprintf(fname, sizeof fname, "%s_sheet.png", stem);
        /* no ground-truth panel for a view rendered from its pose alone */
        if (!rc) rc = write_sheet(cn_path_join(path, sizeof path, outdir, fname), with_gt ? cm->rgb : NULL, v.rgb, dpic, w, h, dh);
        free(dpic);
        view_free(&v);
        if (rc) break;
        done++;
        if (isatty(1)) printf("\r");
        el = cn_now() - t0;
        printf("rendered %d/%d %s (%dx%d) in %.2f s, ETA %s -> %s\n", done, want, cm->name, w, h, took,
               progress_hms(el / done * (want - done), eta, sizeof eta), outdir);
        fflush(stdout); /* the line now, also into a pipe or a log file */
    }
    batcher_free(&bt);
    if (!rc) printf("%d views in %.1f s written to %s\n", done, cn_now() - t0, outdir);
    return rc;
}

