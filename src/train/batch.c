/* batch.c - see batch.h. */
#include "batch.h"

#include <stdlib.h>
#include <string.h>

#include "../scene/rays.h"
#include "../util/util.h"

void batcher_init(Batcher *bt, Clx *c, const Scene *s, int cap, int with_images, int split) {
    memset(bt, 0, sizeof *bt);
    bt->c = c;
    bt->cap = cap;
    bt->cams = rays_upload_cameras(c, s);
    size_t f = sizeof(float), R = (size_t)cap;
    bt->ids = clx_alloc(c, R * 2 * sizeof(uint32_t));
    bt->b.o = clx_alloc(c, R * 3 * f);
    bt->b.d = clx_alloc(c, R * 3 * f);
    bt->b.vd = clx_alloc(c, R * 3 * f);
    bt->b.near = clx_alloc(c, R * f);
    bt->b.far = clx_alloc(c, R * f);
    if (!with_images) return;
    uint64_t *off = cn_calloc((size_t)s->ncam, sizeof *off);
    uint64_t total = 0;
    for (int i = 0; i < s->ncam; i++) {
        const Camera *cm = &s->cams[i];
        off[i] = total;
        if (cm->rgb && (split < 0 || cm->split == split)) total += (uint64_t)cm->w * cm->h * 3;
    }
    bt->images = clx_alloc(c, (size_t)(total ? total : 1) * f);
    for (int i = 0; i < s->ncam; i++) {
        const Camera *cm = &s->cams[i];
        if (cm->rgb && (split < 0 || cm->split == split))
            clx_write_at(c, bt->images, (size_t)off[i] * f, cm->rgb, (size_t)cm->w * cm->h * 3 * f);
    }
    bt->offsets = clx_alloc_copy(c, off, (size_t)s->ncam * sizeof *off);
    free(off);
    bt->b.target = clx_alloc(c, R * 3 * f);
}

int batch_scene_has_alpha(const Scene *s, int split) {
    if (!s->rgb_over_alpha) return 0;
    for (int i = 0; i < s->ncam; i++) {
        const Camera *cm = &s->cams[i];
        if (cm->rgb && cm->alpha && (split < 0 || cm->split == split)) return 1;
    }
    return 0;
}

int batcher_add_alpha(Batcher *bt, const Scene *s, int split) {
    if (!batch_scene_has_alpha(s, split) || !bt->images || bt->alphas) return bt->alphas != NULL;
    Clx *c = bt->c;
    uint64_t *off = cn_calloc((size_t)s->ncam, sizeof *off);
    uint64_t total = 0;
    for (int i = 0; i < s->ncam; i++) {
        const Camera *cm = &s->cams[i];
        off[i] = total;
        if (cm->rgb && cm->alpha && (split < 0 || cm->split == split)) total += (uint64_t)cm->w * cm->h;
    }
    if (total) {
        /* cameras of the split without alpha read opacity 1 (their pixel offsets are 0) */
        bt->alphas = clx_alloc(c, (size_t)total * sizeof(float));
        for (int i = 0; i < s->ncam; i++) {
            const Camera *cm = &s->cams[i];
            if (cm->rgb && cm->alpha && (split < 0 || cm->split == split))
                clx_write_at(c, bt->alphas, (size_t)off[i] * sizeof(float), cm->alpha, (size_t)cm->w * cm->h * sizeof(float));
            else off[i] = UINT64_MAX;
        }
        bt->aoffsets = clx_alloc_copy(c, off, (size_t)s->ncam * sizeof *off);
        bt->b.alpha = clx_alloc(c, (size_t)bt->cap * sizeof(float));
    }
    free(off);
    return bt->alphas != NULL;
}

/* kernels/gather.cl: per ray of bt->ids, its pixel's values from src (offsets per camera) into out. */
static void gather(Batcher *bt, const char *kernel, cl_mem src, cl_mem offsets, int n, cl_mem out) {
    cl_kernel k = clx_kernel(bt->c, "gather.cl", kernel, "");
    cl_uint nn = (cl_uint)n;
    CLX_ARG(k, 0, src); CLX_ARG(k, 1, offsets); CLX_ARG(k, 2, bt->ids);
    CLX_ARG(k, 3, nn); CLX_ARG(k, 4, out);
    clx_run1(bt->c, k, (size_t)n, 64);
}

void batcher_make(Batcher *bt, const uint32_t *ids, int n) {
    CN_ASSERT(n <= bt->cap);
    Clx *c = bt->c;
    clx_write(c, bt->ids, ids, (size_t)n * 2 * sizeof(uint32_t));
    rays_generate(c, bt->cams, bt->ids, n, bt->b.o, bt->b.d, bt->b.vd, bt->b.near, bt->b.far);
    bt->b.R = n;
    if (bt->images) gather(bt, "gather_rgb", bt->images, bt->offsets, n, bt->b.target);
    if (bt->alphas) gather(bt, "gather_alpha", bt->alphas, bt->aoffsets, n, bt->b.alpha);
}

void batcher_free(Batcher *bt) {
    Clx *c = bt->c;
    if (!c) return;
    clx_free(c, bt->cams); clx_free(c, bt->images); clx_free(c, bt->offsets); clx_free(c, bt->ids);
    clx_free(c, bt->b.o); clx_free(c, bt->b.d); clx_free(c, bt->b.vd); clx_free(c, bt->b.near);
    clx_free(c, bt->b.far); clx_free(c, bt->b.target);
    clx_free(c, bt->alphas); clx_free(c, bt->aoffsets); clx_free(c, bt->b.alpha);
    memset(bt, 0, sizeof *bt);
}
