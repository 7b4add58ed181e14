/* raster.c - see raster.h; the kernels are kernels/splat.cl. */
#include "raster.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../util/util.h"

#define PLANES_BASE 14 /* xyz, f_dc, opacity, scale, rot */
#define SCAN_B 512     /* kernels/splat.cl's default */

static int planes(int deg) { return PLANES_BASE + 3 * SPLAT_REST_PER_CHANNEL(deg); }

// ----------------------------------------------------------------------------
// buffers: grow by doubling, never shrink

void splat_buf_need(Clx *c, SplatBuf *b, size_t bytes, size_t *held) {
    if (b->cap >= bytes && b->m) return;
    size_t cap = b->cap ? b->cap : 256;
    while (cap < bytes) cap *= 2;
    if (b->m) {
        clx_free(c, b->m);
        *held -= b->cap;
    }
    b->m = clx_alloc(c, cap);
    b->cap = cap;
    *held += cap;
}

static void buf_need(SplatRaster *r, SplatBuf *b, size_t bytes) {
    splat_buf_need(r->c, b, bytes, &r->bytes);
    if (r->bytes > r->peak_bytes) r->peak_bytes = r->bytes;
}

static void buf_free(SplatRaster *r, SplatBuf *b) {
    if (b->m) clx_free(r->c, b->m);
    b->m = NULL;
    b->cap = 0;
}

size_t splat_raster_bytes_per_gaussian(int sh_degree) {
    /* parameters (planes), g_xy + g_conic + g_rgb + g_box, radius, tiles, clamp bits */
    return (size_t)planes(sh_degree) * 4 + 4 * 16 + 4 + 4 + 1;
}
size_t splat_raster_bytes_per_key(void) { return 2 * (8 + 4); /* key + value, ping-pong */ }
size_t splat_raster_bytes_per_pixel(void) { return 12 + 4 + 4 + 4 + 4; /* rgb, depth, alpha, T, last */ }

// ----------------------------------------------------------------------------
// init

static int opt_int(const char *opts, const char *name, int def) {
    const char *p = opts ? strstr(opts, name) : NULL;
    if (!p || p[strlen(name)] != '=') return def;
    return atoi(p + strlen(name) + 1);
}

static size_t kernel_wg(Clx *c, cl_kernel k) {
    size_t wg = 0;
    CL_CHECK(clGetKernelWorkGroupInfo(k, c->device, CL_KERNEL_WORK_GROUP_SIZE, sizeof wg, &wg, NULL));
    return wg;
}

static cl_kernel kern(SplatRaster *r, const char *name) { return clx_kernel(r->c, "splat.cl", name, r->opts); }

int splat_raster_init(SplatRaster *r, Clx *c) {
    memset(r, 0, sizeof *r);
    r->c = c;
    const char *env = getenv("CLNERF_SPLAT_OPTS");
    /* CPU (PoCL): 8 pixels a work-item (one AVX2 register; AVX-512 also runs float8 well), 8-bit
     * digits over blocks of 8192 keys; GPU: one pixel a work-item, the reference's layout */
    /* CPU (PoCL): one work-item a tile of 16 rows x 16 pixels (a float16 each), batches of 64;
     * GPU: a work-item a pixel, batches of 256 (the reference's layout) */
    r->blend_vw = opt_int(env, "-DBLEND_VW", c->is_cpu ? 16 : 1);
    r->blend_rows = opt_int(env, "-DBLEND_ROWS", c->is_cpu ? 16 : 1);
    r->blend_batch = opt_int(env, "-DBLEND_BATCH", c->is_cpu ? 64 : 256);
    /* projection: 8 (AVX2) or 16 (AVX-512) Gaussians a work-item on CPUs; one under Oclgrind,
     * whose float8 builtins gave wrong clamp bits and false uninitialised reports here (21.10) */
    r->proj_vw = opt_int(env, "-DPROJ_VW", c->is_cpu && !c->is_oclgrind ? (c->native_vec_float >= 16 ? 16 : 8) : 1);
    r->sort_bits = opt_int(env, "-DSORT_BITS", 8);
    r->sort_chunk = opt_int(env, "-DSORT_CHUNK", c->is_cpu ? 32768 : 1024); /* 1080p capture: 8192: sort 102 ms CPU, 32768: 91 */
    if (c->is_oclgrind) r->sort_chunk = 256; /* small tests still run several blocks */
    int vw = r->blend_vw, rows = r->blend_rows;
    int vw_ok = vw >= 1 && vw <= 16 && !(vw & (vw - 1)) && rows >= 1 && rows <= 16 && !(rows & (rows - 1));
    vw_ok &= r->blend_batch >= 1 && r->blend_batch <= 1024;
    vw_ok &= r->proj_vw == 1 || r->proj_vw == 4 || r->proj_vw == 8 || r->proj_vw == 16;
    if (!vw_ok || r->sort_bits < 1 || r->sort_bits > 12 || r->sort_chunk < 1)
        return cn_err(CN_ERUNTIME,
                      "CLNERF_SPLAT_OPTS: BLEND_VW and BLEND_ROWS must be 1, 2, 4, 8 or 16, BLEND_BATCH 1..1024, "
                      "PROJ_VW 1, 4, 8 or 16, SORT_BITS 1..12, SORT_CHUNK >= 1 (got %d, %d, %d, %d, %d, %d)",
                      r->blend_vw, r->blend_rows, r->blend_batch, r->proj_vw, r->sort_bits, r->sort_chunk);
    /* other -D options of CLNERF_SPLAT_OPTS go to the build as they are */
    char extra[96] = "";
    if (c->is_oclgrind) strcpy(extra, " -DBLEND_BUILTIN_ANY"); /* see kernels/splat.cl */
    for (const char *p = env ? env : ""; *p;) {
        while (*p == ' ') p++;
        size_t len = strcspn(p, " ");
        int ours = !strncmp(p, "-DBLEND_VW=", 11) || !strncmp(p, "-DBLEND_ROWS=", 13) || !strncmp(p, "-DPROJ_VW=", 10) || !strncmp(p, "-DBLEND_BATCH=", 14) || !strncmp(p, "-DSORT_BITS=", 12) || !strncmp(p, "-DSORT_CHUNK=", 13);
        if (len && !ours && strlen(extra) + len + 2 < sizeof extra) {
            strncat(extra, " ", sizeof extra - strlen(extra) - 1);
            strncat(extra, p, len);
        }
        p += len;
    }
    for (;;) {
        snprintf(r->opts, sizeof r->opts,
                 "-DBLEND_VW=%d -DBLEND_ROWS=%d -DBLEND_BATCH=%d -DPROJ_VW=%d -DSORT_BITS=%d -DSCAN_B=%d%s", r->blend_vw,
                 r->blend_rows, r->blend_batch, r->proj_vw, r->sort_bits, SCAN_B, extra);
        if (!clx_program_try(c, "splat.cl", r->opts)) return CN_ERUNTIME;
        r->k_blend = kern(r, "splat_blend");
        if (kernel_wg(c, r->k_blend) >= (size_t)(256 / (r->blend_vw * r->blend_rows))) break;
        /* fewer work-items: more rows each, then wider vectors */
        if (r->blend_rows < 16) r->blend_rows *= 2;
        else if (r->blend_vw < 16) r->blend_vw *= 2;
        else return cn_err(CN_ERUNTIME, "splat_blend: the device cannot run its kernel in a work-group of 1");
    }
    r->k_project = kern(r, "splat_project");
    r->k_scan_blocks = kern(r, "splat_scan_blocks");
    r->k_scan_top = kern(r, "splat_scan_top");
    r->k_duplicate = kern(r, "splat_duplicate");
    r->k_hist = kern(r, "splat_radix_hist");
    r->k_scan_digits = kern(r, "splat_radix_scan_digits");
    r->k_scan_dtop = kern(r, "splat_radix_scan_top");
    r->k_scatter = kern(r, "splat_radix_scatter");
    r->k_fill = kern(r, "splat_fill_u32");
    r->k_ranges = kern(r, "splat_ranges");
    size_t wg = kernel_wg(c, r->k_project), want = c->is_cpu ? 8 : 64;
    r->project_wg = (int)(wg >= want ? want : wg);
    return 0;
}

void splat_raster_free(SplatRaster *r) {
    SplatBuf *all[] = {&r->params, &r->g_xy, &r->g_conic, &r->g_rgb, &r->g_box, &r->radii, &r->tiles, &r->clamped,
                       &r->bsum, &r->bbits, &r->info, &r->keys[0], &r->keys[1], &r->vals[0], &r->vals[1],
                       &r->hist, &r->dsum, &r->ranges, &r->out_rgb, &r->out_depth, &r->out_alpha, &r->out_T,
                       &r->out_last};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) buf_free(r, all[i]);
    r->bytes = 0;
}

// ----------------------------------------------------------------------------
// upload

int splat_raster_upload(SplatRaster *r, const Splats *s) {
    if (s->n < 0 || s->sh_degree < 0 || s->sh_degree > SPLAT_MAX_SH_DEGREE)
        return cn_err(CN_EINPUT, "splat upload: %d Gaussians of SH degree %d (degree 0..%d)", s->n, s->sh_degree,
                      SPLAT_MAX_SH_DEGREE);
    int K = SPLAT_REST_PER_CHANNEL(s->sh_degree), np = planes(s->sh_degree);
    size_t n = (size_t)s->n, ld = (n + 15) / 16 * 16;
    if (ld == 0) ld = 16;
    float *h = cn_calloc((size_t)np * ld, sizeof(float));
    /* transposed in blocks of 256 Gaussians, whose rows stay in the cache across the planes */
    for (size_t i0 = 0; i0 < n; i0 += 256) {
        size_t i1 = i0 + 256 < n ? i0 + 256 : n;
        for (int k = 0; k < 3; k++)
            for (size_t i = i0; i < i1; i++) {
                h[k * ld + i] = s->xyz[3 * i + k];
                h[(3 + k) * ld + i] = s->f_dc[3 * i + k];
                h[(7 + k) * ld + i] = s->scale[3 * i + k];
            }
        for (size_t i = i0; i < i1; i++) h[6 * ld + i] = s->opacity[i];
        for (int k = 0; k < 4; k++)
            for (size_t i = i0; i < i1; i++) h[(10 + k) * ld + i] = s->rot[4 * i + k];
        for (int j = 0; j < 3 * K; j++)
            for (size_t i = i0; i < i1; i++) h[(PLANES_BASE + j) * ld + i] = s->f_rest[i * 3 * K + j];
    }
    buf_need(r, &r->params, (size_t)np * ld * sizeof(float));
    clx_write(r->c, r->params.m, h, (size_t)np * ld * sizeof(float));
    free(h);
    r->n = s->n;
    r->ld = (int)ld;
    r->sh_degree = r->deg = s->sh_degree;
    buf_need(r, &r->g_xy, ld * 16);
    buf_need(r, &r->g_conic, ld * 16);
    buf_need(r, &r->g_rgb, ld * 16);
    buf_need(r, &r->g_box, ld * 16);
    buf_need(r, &r->radii, ld * 4);
    buf_need(r, &r->tiles, ld * 4);
    buf_need(r, &r->clamped, ld);
    size_t nb = (ld + SCAN_B - 1) / SCAN_B;
    buf_need(r, &r->bsum, (nb + 1) * 4);
    buf_need(r, &r->bbits, 2 * (nb + 1) * 4);
    buf_need(r, &r->info, 16);
    return 0;
}

// ----------------------------------------------------------------------------
// stages

void splat_camera_limits(const SplatCamera *cam, float lim[4]) {
    float tfx = 0.5f * (float)cam->w / cam->fx, tfy = 0.5f * (float)cam->h / cam->fy;
    lim[0] = cam->cx / cam->fx + 0.3f * tfx;
    lim[1] = ((float)cam->w - cam->cx) / cam->fx + 0.3f * tfx;
    lim[2] = cam->cy / cam->fy + 0.3f * tfy;
    lim[3] = ((float)cam->h - cam->cy) / cam->fy + 0.3f * tfy;
}

/* process CPU seconds (the host thread and the runtime's worker threads) */
static double cpu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double stage_mark(SplatRaster *r, double *acc, double t0) {
    if (!r->profile) return t0;
    clx_finish(r->c);
    double t = cn_now(), u = cpu_now();
    *acc += t - t0;
    /* the same stage's CPU time: acc's offset in r->t is its offset in r->cpu */
    double *cacc = (double *)((char *)&r->cpu + ((char *)acc - (char *)&r->t));
    *cacc += u - r->cpu_mark;
    r->cpu_mark = u;
    return t;
}

void splat_camera_pack(const SplatCamera *cam, cl_float16 *cm, cl_float4 *cp, cl_float4 *lim) {
    const float *R = cam->w2c;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) cm->s[3 * i + j] = R[4 * i + j];
        cm->s[9 + i] = R[4 * i + 3];
    }
    cm->s[12] = cam->fx; cm->s[13] = cam->fy; cm->s[14] = cam->cx; cm->s[15] = cam->cy;
    /* camera centre -R^T t */
    cl_float4 c = {{-(R[0] * R[3] + R[4] * R[7] + R[8] * R[11]), -(R[1] * R[3] + R[5] * R[7] + R[9] * R[11]),
                    -(R[2] * R[3] + R[6] * R[7] + R[10] * R[11]), 0.0f}};
    *cp = c;
    splat_camera_limits(cam, lim->s);
}

int splat_project(SplatRaster *r, const SplatCamera *cam) {
    const float *R = cam->w2c;
    int ok = cam->w > 0 && cam->h > 0 && cam->w <= 65536 && cam->h <= 65536 && isfinite(cam->fx) &&
             isfinite(cam->fy) && isfinite(cam->cx) && isfinite(cam->cy) && cam->fx > 0 && cam->fy > 0;
    for (int i = 0; i < 12; i++) ok &= isfinite(R[i]) != 0;
    if (!ok)
        return cn_err(CN_EINPUT, "splat camera: size %dx%d, focal %g %g, centre %g %g (need a positive size up to "
                      "65536, positive finite focal lengths, a finite pose)", cam->w, cam->h, cam->fx, cam->fy,
                      cam->cx, cam->cy);
    r->w = cam->w;
    r->h = cam->h;
    r->tiles_x = (cam->w + SPLAT_TILE - 1) / SPLAT_TILE;
    r->tiles_y = (cam->h + SPLAT_TILE - 1) / SPLAT_TILE;
    cl_float16 cm;
    cl_float4 cp, lim;
    splat_camera_pack(cam, &cm, &cp, &lim);
    cl_int4 dims = {{cam->w, cam->h, r->tiles_x, r->tiles_y}};
    cl_int n = r->n, ld = r->ld, K = SPLAT_REST_PER_CHANNEL(r->sh_degree), deg = r->deg;
    cl_kernel k = r->k_project;
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, ld); CLX_ARG(k, 2, K); CLX_ARG(k, 3, deg); CLX_ARG(k, 4, r->params.m);
    CLX_ARG(k, 5, cm); CLX_ARG(k, 6, cp); CLX_ARG(k, 7, lim); CLX_ARG(k, 8, dims);
    CLX_ARG(k, 9, r->g_xy.m); CLX_ARG(k, 10, r->g_conic.m); CLX_ARG(k, 11, r->g_rgb.m);
    CLX_ARG(k, 12, r->g_box.m); CLX_ARG(k, 13, r->radii.m); CLX_ARG(k, 14, r->tiles.m); CLX_ARG(k, 15, r->clamped.m);
    if (r->n > 0) clx_run1(r->c, k, ((size_t)r->n + r->proj_vw - 1) / r->proj_vw, (size_t)r->project_wg);
    return 0;
}

void splat_raster_reserve_keys(SplatRaster *r, size_t n) {
    for (int i = 0; i < 2; i++) {
        buf_need(r, &r->keys[i], (n ? n : 1) * 8);
        buf_need(r, &r->vals[i], (n ? n : 1) * 4);
    }
}

long splat_bin(SplatRaster *r) {
    Clx *c = r->c;
    cl_int n = r->n, nb = (r->n + SCAN_B - 1) / SCAN_B;
    if (nb == 0) nb = 1;
    cl_kernel k = r->k_scan_blocks;
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, r->tiles.m); CLX_ARG(k, 2, r->g_xy.m); CLX_ARG(k, 3, r->bsum.m);
    CLX_ARG(k, 4, r->bbits.m);
    clx_run1(c, k, (size_t)nb, 1);
    k = r->k_scan_top;
    CLX_ARG(k, 0, nb); CLX_ARG(k, 1, r->bsum.m); CLX_ARG(k, 2, r->bbits.m); CLX_ARG(k, 3, r->info.m);
    clx_run1(c, k, 1, 1);
    cl_uint info[4];
    clx_read(c, r->info.m, info, sizeof info);
    uint64_t total = info[0] | (uint64_t)info[1] << 32;
    size_t most = (size_t)(c->max_alloc / 8);
    if (total > 0x7fffffffull || total > most) {
        cn_err(CN_ERUNTIME, "splat: the frame's Gaussians touch %llu tiles in all, more than a device buffer holds "
               "(%zu): render a smaller image or fewer Gaussians", (unsigned long long)total, most);
        return -1;
    }
    r->nkeys = (int)total;
    /* the bits that vary among the keys: the depth bits that differ, and every tile bit up
     * to the highest tile index */
    uint64_t tb = 0;
    for (int t = r->tiles_x * r->tiles_y - 1; t > 0; t >>= 1) tb = (tb << 1) | 1;
    r->varying = (tb << 32) | (info[2] ^ info[3]);
    if (total == 0) r->varying = 0;
    splat_raster_reserve_keys(r, (size_t)total);
    if (total > 0) {
        k = r->k_duplicate;
        cl_int tx = r->tiles_x, ty = r->tiles_y;
        CLX_ARG(k, 0, n); CLX_ARG(k, 1, r->tiles.m); CLX_ARG(k, 2, r->g_xy.m); CLX_ARG(k, 3, r->radii.m);
        CLX_ARG(k, 4, r->bsum.m); CLX_ARG(k, 5, tx); CLX_ARG(k, 6, ty); CLX_ARG(k, 7, r->keys[0].m);
        CLX_ARG(k, 8, r->vals[0].m);
        clx_run1(c, k, (size_t)nb, 1);
    }
    return (long)total;
}

void splat_sort(SplatRaster *r, int n, uint64_t varying) {
    Clx *c = r->c;
    r->sorted = 0;
    r->npasses = 0;
    if (n <= 1) return;
    cl_uint un = (cl_uint)n, chunk = (cl_uint)r->sort_chunk, nblk = (cl_uint)((n + chunk - 1) / chunk);
    buf_need(r, &r->hist, ((size_t)1 << r->sort_bits) * nblk * 4);
    buf_need(r, &r->dsum, ((size_t)1 << r->sort_bits) * 4);
    int pos = 0;
    while (pos < 64 && (varying >> pos)) {
        while (!((varying >> pos) & 1)) pos++;
        cl_uint shift = (cl_uint)pos, bits = (cl_uint)(64 - pos < r->sort_bits ? 64 - pos : r->sort_bits);
        cl_uint mask = (1u << bits) - 1, nbins = mask + 1;
        int in = r->sorted, out = 1 - in;
        cl_kernel k = r->k_hist;
        CLX_ARG(k, 0, un); CLX_ARG(k, 1, chunk); CLX_ARG(k, 2, nblk); CLX_ARG(k, 3, shift); CLX_ARG(k, 4, mask);
        CLX_ARG(k, 5, r->keys[in].m); CLX_ARG(k, 6, r->hist.m);
        clx_run1(c, k, nblk, 1);
        k = r->k_scan_digits;
        CLX_ARG(k, 0, nbins); CLX_ARG(k, 1, nblk); CLX_ARG(k, 2, r->hist.m); CLX_ARG(k, 3, r->dsum.m);
        clx_run1(c, k, nbins, nbins >= 16 ? 16 : 1);
        k = r->k_scan_dtop;
        CLX_ARG(k, 0, nbins); CLX_ARG(k, 1, r->dsum.m);
        clx_run1(c, k, 1, 1);
        k = r->k_scatter;
        CLX_ARG(k, 0, un); CLX_ARG(k, 1, chunk); CLX_ARG(k, 2, nblk); CLX_ARG(k, 3, shift); CLX_ARG(k, 4, mask);
        CLX_ARG(k, 5, r->keys[in].m); CLX_ARG(k, 6, r->vals[in].m); CLX_ARG(k, 7, r->hist.m);
        CLX_ARG(k, 8, r->dsum.m); CLX_ARG(k, 9, r->keys[out].m); CLX_ARG(k, 10, r->vals[out].m);
        clx_run1(c, k, nblk, 1);
        r->sorted = out;
        r->npasses++;
        pos += (int)bits;
    }
}

void splat_ranges(SplatRaster *r) {
    Clx *c = r->c;
    cl_uint nt = (cl_uint)(r->tiles_x * r->tiles_y), zero = 0, two = 2 * nt, nk = (cl_uint)r->nkeys;
    buf_need(r, &r->ranges, (size_t)two * 4);
    cl_kernel k = r->k_fill;
    CLX_ARG(k, 0, two); CLX_ARG(k, 1, zero); CLX_ARG(k, 2, r->ranges.m);
    clx_run1(c, k, two, 64);
    if (nk == 0) return;
    /* blocks of 16384 keys on CPUs (Oclgrind: 64, several blocks in small tests), 32 on GPUs */
    cl_uint chunk = c->is_oclgrind ? 64 : c->is_cpu ? 16384 : 32, nblk = (nk + chunk - 1) / chunk;
    k = r->k_ranges;
    CLX_ARG(k, 0, nk); CLX_ARG(k, 1, chunk); CLX_ARG(k, 2, r->keys[r->sorted].m); CLX_ARG(k, 3, r->ranges.m);
    clx_run1(c, k, nblk, 1);
}

void splat_blend(SplatRaster *r, const float bg[3]) {
    Clx *c = r->c;
    size_t np = (size_t)r->w * r->h;
    buf_need(r, &r->out_rgb, np * 12);
    buf_need(r, &r->out_depth, np * 4);
    buf_need(r, &r->out_alpha, np * 4);
    buf_need(r, &r->out_T, np * 4);
    buf_need(r, &r->out_last, np * 4);
    /* a frame without keys still needs values bound */
    if (!r->vals[r->sorted].m) splat_raster_reserve_keys(r, 1);
    cl_int W = r->w, H = r->h, tx = r->tiles_x;
    cl_float4 b = {{bg[0], bg[1], bg[2], 0.0f}};
    cl_kernel k = r->k_blend;
    CLX_ARG(k, 0, W); CLX_ARG(k, 1, H); CLX_ARG(k, 2, tx); CLX_ARG(k, 3, r->ranges.m);
    CLX_ARG(k, 4, r->vals[r->sorted].m); CLX_ARG(k, 5, r->g_xy.m); CLX_ARG(k, 6, r->g_conic.m);
    CLX_ARG(k, 7, r->g_rgb.m); CLX_ARG(k, 8, r->g_box.m); CLX_ARG(k, 9, b); CLX_ARG(k, 10, r->out_rgb.m);
    CLX_ARG(k, 11, r->out_depth.m); CLX_ARG(k, 12, r->out_alpha.m); CLX_ARG(k, 13, r->out_T.m);
    CLX_ARG(k, 14, r->out_last.m);
    size_t wg = (size_t)(256 / (r->blend_vw * r->blend_rows));
    size_t global[2] = {(size_t)r->tiles_x * wg, (size_t)r->tiles_y}, local[2] = {wg, 1};
    clx_run(c, k, 2, global, local);
}

int splat_render(SplatRaster *r, const SplatCamera *cam, const float bg[3], float *out_rgb, float *out_depth,
                 float *out_alpha) {
    memset(&r->t, 0, sizeof r->t);
    memset(&r->cpu, 0, sizeof r->cpu);
    r->cpu_mark = r->profile ? cpu_now() : 0;
    if (!r->params.m) return cn_err(CN_ERUNTIME, "splat_render: no set uploaded (splat_raster_upload first)");
    double t0 = cn_now(), t = t0;
    int rc = splat_project(r, cam);
    if (rc) return rc;
    t = stage_mark(r, &r->t.project, t);
    long nk = splat_bin(r);
    if (nk < 0) return CN_ERUNTIME;
    t = stage_mark(r, &r->t.bin, t);
    splat_sort(r, (int)nk, r->varying);
    t = stage_mark(r, &r->t.sort, t);
    splat_ranges(r);
    t = stage_mark(r, &r->t.ranges, t);
    splat_blend(r, bg);
    t = stage_mark(r, &r->t.blend, t);
    size_t np = (size_t)r->w * r->h;
    if (out_rgb) clx_read(r->c, r->out_rgb.m, out_rgb, np * 12);
    if (out_depth) clx_read(r->c, r->out_depth.m, out_depth, np * 4);
    if (out_alpha) clx_read(r->c, r->out_alpha.m, out_alpha, np * 4);
    clx_finish(r->c);
    double t1 = cn_now();
    r->t.read = r->profile ? t1 - t : 0;
    r->t.total = t1 - t0;
    if (r->profile) {
        double u = cpu_now();
        r->cpu.read = u - r->cpu_mark;
        r->cpu.total = r->cpu.project + r->cpu.bin + r->cpu.sort + r->cpu.ranges + r->cpu.blend + r->cpu.read;
    }
    return 0;
}
