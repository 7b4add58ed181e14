/* rays.c - see rays.h. */
#include "rays.h"

#include <stdlib.h>
#include <string.h>

#include "../util/util.h"

/* Salt mixed into the seed so ray ids do not share RNG values with the other users
 * of the same seed (sample perturbation, noise). */
#define RAYS_SALT 0x52415953U /* "RAYS" */

// ---------------------------------------------------------------------------
// Device side

cl_mem rays_upload_cameras(Clx *c, const Scene *s) {
    size_t bytes = (size_t)(s->ncam > 0 ? s->ncam : 1) * CAM_FLOATS * sizeof(float);
    float *buf = cn_calloc(1, bytes);
    scene_pack_cameras(s, buf);
    cl_mem m = clx_alloc_copy(c, buf, bytes);
    free(buf);
    return m;
}

void rays_generate(Clx *c, cl_mem cams, cl_mem ids, int n, cl_mem o, cl_mem d, cl_mem vd,
                   cl_mem near, cl_mem far) {
    if (n <= 0) return;
    char opts[64];
    snprintf(opts, sizeof opts, "-DCAM_FLOATS=%d", CAM_FLOATS);
    cl_kernel k = clx_kernel(c, "rays.cl", "rays_gen", opts);
    cl_uint nn = (cl_uint)n;
    CLX_ARG(k, 0, cams); CLX_ARG(k, 1, ids); CLX_ARG(k, 2, nn);
    CLX_ARG(k, 3, o); CLX_ARG(k, 4, d); CLX_ARG(k, 5, vd);
    CLX_ARG(k, 6, near); CLX_ARG(k, 7, far);
    clx_run1(c, k, (size_t)n, 64);
    /* NDC (LLFF): in place, for the rays of cameras whose record has [30] set; the
     * others are left alone, so one launch serves every scene */
    cl_kernel kn = clx_kernel(c, "ndc.cl", "rays_ndc", opts);
    CLX_ARG(kn, 0, cams); CLX_ARG(kn, 1, ids); CLX_ARG(kn, 2, nn);
    CLX_ARG(kn, 3, o); CLX_ARG(kn, 4, d); CLX_ARG(kn, 5, near); CLX_ARG(kn, 6, far);
    clx_run1(c, kn, (size_t)n, 64);
}

// ---------------------------------------------------------------------------
// Ids

int rays_sampler_init(RaySampler *rs, const Scene *s, int split) {
    memset(rs, 0, sizeof *rs);
    int n = 0;
    for (int i = 0; i < s->ncam; i++) n += s->cams[i].split == split;
    if (n == 0)
        return cn_err(CN_EINPUT, "%s: no %s cameras", s->dir, split >= 0 && split < NSPLIT ? split_names[split] : "?");
    rs->ncam = n;
    rs->cam = cn_malloc((size_t)n * sizeof *rs->cam);
    rs->w = cn_malloc((size_t)n * sizeof *rs->w);
    rs->h = cn_malloc((size_t)n * sizeof *rs->h);
    rs->start = cn_malloc((size_t)(n + 1) * sizeof *rs->start);
    int k = 0;
    rs->start[0] = 0;
    for (int i = 0; i < s->ncam; i++) {
        if (s->cams[i].split != split) continue;
        rs->cam[k] = i;
        rs->w[k] = s->cams[i].w;
        rs->h[k] = s->cams[i].h;
        rs->start[k + 1] = rs->start[k] + (uint64_t)s->cams[i].w * (uint64_t)s->cams[i].h;
        k++;
    }
    rs->total = rs->start[n];
    return 0;
}

void rays_sampler_free(RaySampler *rs) {
    free(rs->cam); free(rs->w); free(rs->h); free(rs->start);
    memset(rs, 0, sizeof *rs);
}

/* floor(u * n) for a uniform 32-bit u: an index in [0, n) without modulo bias steps. */
static uint64_t scale_u32(uint32_t u, uint64_t n) { return ((uint64_t)u * n) >> 32; }

/* A pixel of camera k (sampler index) drawn with rng values ur (row) and uc (column),
 * inside the central crop when crop is set. */
static uint32_t draw_pixel(const RaySampler *rs, int k, int crop, float frac, uint32_t ur, uint32_t uc) {
    int w = rs->w[k], h = rs->h[k];
    int r0 = 0, nr = h, c0 = 0, nc = w;
    if (crop) {
        int dh = (int)((h / 2) * frac), dw = (int)((w / 2) * frac);
        if (dh >= 1 && dw >= 1) { r0 = h / 2 - dh; nr = 2 * dh; c0 = w / 2 - dw; nc = 2 * dw; }
    }
    uint32_t row = (uint32_t)r0 + (uint32_t)scale_u32(ur, (uint64_t)nr);
    uint32_t col = (uint32_t)c0 + (uint32_t)scale_u32(uc, (uint64_t)nc);
    return row * (uint32_t)w + col;
}

int rays_sample_ids(const RaySampler *rs, uint32_t seed, int step, int n_rand, int no_batching,
                    int precrop_iters, float precrop_frac, uint32_t *ids) {
    uint32_t sd = seed ^ RAYS_SALT, st = (uint32_t)step;
    int crop = step < precrop_iters && precrop_frac > 0 && precrop_frac < 1;
    int one = -1;
    if (no_batching) one = (int)scale_u32(cn_rng_u32(sd, st, 0xffffffffU), (uint64_t)rs->ncam);
    for (int i = 0; i < n_rand; i++) {
        uint32_t u0 = cn_rng_u32(sd, st, 2 * (uint32_t)i), u1 = cn_rng_u32(sd, st, 2 * (uint32_t)i + 1);
        int k;
        uint32_t pix;
        if (no_batching || crop) {
            k = one >= 0 ? one : (int)scale_u32(cn_rng_u32(sd, st ^ 0x80000000U, (uint32_t)i), (uint64_t)rs->ncam);
            pix = draw_pixel(rs, k, crop, precrop_frac, u0, u1);
        } else {
            /* uniform over every pixel of every image: one draw, then its image */
            uint64_t g = scale_u32(u0, rs->total);
            int lo = 0, hi = rs->ncam - 1;
            while (lo < hi) {
                int mid = (lo + hi + 1) / 2;
                if (rs->start[mid] <= g) lo = mid; else hi = mid - 1;
            }
            k = lo;
            pix = (uint32_t)(g - rs->start[k]);
        }
        ids[2 * i] = (uint32_t)rs->cam[k];
        ids[2 * i + 1] = pix;
    }
    return no_batching ? rs->cam[one] : -1;
}

int rays_camera_ids(const Scene *s, int cam, long start, int n, uint32_t *ids) {
    if (cam < 0 || cam >= s->ncam || start < 0) return 0;
    long npx = (long)s->cams[cam].w * s->cams[cam].h;
    int m = 0;
    for (long p = start; p < npx && m < n; p++, m++) {
        ids[2 * m] = (uint32_t)cam;
        ids[2 * m + 1] = (uint32_t)p;
    }
    return m;
}
