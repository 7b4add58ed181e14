/* metrics.c - see metrics.h: host side of kernels/metrics.cl. */
#include "metrics.h"

#include <math.h>
#include <string.h>

#include "../util/util.h"

#define STR_(x) #x
#define STR(x) STR_(x)
/* Fixed work-group sizes (PoCL compiles a work-group function per local size). */
static const size_t k_local2d[3] = {16, 4, 1};
static const char *const k_opts = "-DMETRICS_WG=" STR(METRICS_WG) " -DMETRICS_GROUPS=" STR(METRICS_GROUPS);

// --- set-up ---------------------------------------------------------------------------

void metrics_gauss_taps(double g[SSIM_WIN]) {
    double s = 0;
    for (int i = 0; i < SSIM_WIN; i++) {
        double x = i - (SSIM_WIN - 1) / 2;
        g[i] = exp(-x * x / (2 * 1.5 * 1.5));
        s += g[i];
    }
    for (int i = 0; i < SSIM_WIN; i++) g[i] /= s;
}

void metrics_init(Metrics *m, Clx *c) {
    memset(m, 0, sizeof *m);
    m->c = c;
    m->k_sqdiff = clx_kernel(c, "metrics.cl", "sqdiff_partial", k_opts);
    m->k_sum = clx_kernel(c, "metrics.cl", "sum_partial", k_opts);
    m->k_planar = clx_kernel(c, "metrics.cl", "hwc_to_chw", k_opts);
    m->k_blur_h = clx_kernel(c, "metrics.cl", "ssim_blur_h", k_opts);
    m->k_blur_v = clx_kernel(c, "metrics.cl", "ssim_blur_v", k_opts);
    m->k_map = clx_kernel(c, "metrics.cl", "ssim_map", k_opts);
    double g[SSIM_WIN];
    float gf[SSIM_WIN];
    metrics_gauss_taps(g);
    for (int i = 0; i < SSIM_WIN; i++) gf[i] = (float)g[i];
    m->gauss = clx_alloc_copy(c, gf, sizeof gf);
    m->partial = clx_alloc(c, SSIM_MAXC * METRICS_GROUPS * sizeof(float));
}

static void free_images(Metrics *m) {
    cl_mem *bufs[] = {&m->a, &m->b, &m->pa, &m->pb, &m->ta, &m->tb, &m->mua, &m->mub, &m->map};
    for (size_t i = 0; i < sizeof bufs / sizeof bufs[0]; i++) {
        clx_free(m->c, *bufs[i]);
        *bufs[i] = NULL;
    }
    m->w = m->h = m->ch = 0;
}

void metrics_free(Metrics *m) {
    if (!m->c) return;
    free_images(m);
    clx_free(m->c, m->gauss);
    clx_free(m->c, m->partial);
    memset(m, 0, sizeof *m);
}

/* (Re)allocates the per-image buffers for w x h x ch. */
static void ensure_images(Metrics *m, int w, int h, int ch) {
    if (m->w == w && m->h == h && m->ch == ch) return;
    free_images(m);
    size_t n = (size_t)w * h * ch * sizeof(float);
    size_t nh = (size_t)(w - SSIM_WIN + 1) * h * ch * sizeof(float);
    size_t nv = (size_t)(w - SSIM_WIN + 1) * (h - SSIM_WIN + 1) * ch * sizeof(float);
    m->a = clx_alloc(m->c, n); m->b = clx_alloc(m->c, n);
    m->pa = clx_alloc(m->c, n); m->pb = clx_alloc(m->c, n);
    m->ta = clx_alloc(m->c, nh); m->tb = clx_alloc(m->c, nh);
    m->mua = clx_alloc(m->c, nv); m->mub = clx_alloc(m->c, nv);
    m->map = clx_alloc(m->c, nv);
    m->w = w; m->h = h; m->ch = ch;
}

// --- reductions -----------------------------------------------------------------------

static double sum_partials(const float *p) {
    double s = 0;
    for (int g = 0; g < METRICS_GROUPS; g++) s += p[g];
    return s;
}

double metrics_sqdiff_sum(Metrics *m, cl_mem a, cl_mem b, size_t n) {
    CN_ASSERT(n < 0xffffffffu);
    cl_uint nn = (cl_uint)n;
    CLX_ARG(m->k_sqdiff, 0, a); CLX_ARG(m->k_sqdiff, 1, b); CLX_ARG(m->k_sqdiff, 2, nn);
    CLX_ARG(m->k_sqdiff, 3, m->partial);
    size_t g = METRICS_GROUPS * METRICS_WG, l = METRICS_WG;
    clx_run(m->c, m->k_sqdiff, 1, &g, &l);
    float p[METRICS_GROUPS];
    clx_read(m->c, m->partial, p, sizeof p);
    return sum_partials(p);
}

void metrics_sum_segments(Metrics *m, cl_mem x, size_t off, size_t n, int nseg, double *out) {
    CN_ASSERT(nseg >= 1 && nseg <= SSIM_MAXC && off + n * (size_t)nseg < 0xffffffffu);
    cl_uint o = (cl_uint)off, nn = (cl_uint)n, po = 0;
    CLX_ARG(m->k_sum, 0, x); CLX_ARG(m->k_sum, 1, o); CLX_ARG(m->k_sum, 2, nn);
    CLX_ARG(m->k_sum, 3, m->partial); CLX_ARG(m->k_sum, 4, po);
    size_t g[2] = {METRICS_GROUPS * METRICS_WG, (size_t)nseg}, l[2] = {METRICS_WG, 1};
    clx_run(m->c, m->k_sum, 2, g, l);
    float p[SSIM_MAXC * METRICS_GROUPS];
    clx_read(m->c, m->partial, p, (size_t)nseg * METRICS_GROUPS * sizeof(float));
    for (int j = 0; j < nseg; j++) out[j] = sum_partials(p + j * METRICS_GROUPS);
}

double metrics_psnr_from_mse(double mse) { return mse > 0 ? -10.0 * log10(mse) : INFINITY; }

// --- SSIM -------------------------------------------------------------------------------

/* in (ch, h, w) -> mu (ch, h-10, w-10) through tmp (ch, h, w-10). */
static void gauss_mean(Metrics *m, cl_mem in, cl_mem tmp, cl_mem mu, int w, int h, int ch) {
    int wv = w - SSIM_WIN + 1, hv = h - SSIM_WIN + 1;
    CLX_ARG(m->k_blur_h, 0, in); CLX_ARG(m->k_blur_h, 1, tmp); CLX_ARG(m->k_blur_h, 2, w);
    CLX_ARG(m->k_blur_h, 3, h); CLX_ARG(m->k_blur_h, 4, m->gauss);
    size_t gh[3] = {(size_t)wv, (size_t)h, (size_t)ch};
    clx_run(m->c, m->k_blur_h, 3, gh, k_local2d);
    CLX_ARG(m->k_blur_v, 0, tmp); CLX_ARG(m->k_blur_v, 1, mu); CLX_ARG(m->k_blur_v, 2, wv);
    CLX_ARG(m->k_blur_v, 3, h); CLX_ARG(m->k_blur_v, 4, m->gauss);
    size_t gv[3] = {(size_t)wv, (size_t)hv, (size_t)ch};
    clx_run(m->c, m->k_blur_v, 3, gv, k_local2d);
}

double metrics_ssim_planar(Metrics *m, cl_mem a, cl_mem b, int w, int h, int ch, double *ch_out) {
    CN_ASSERT(w >= SSIM_WIN && h >= SSIM_WIN && ch >= 1 && ch <= SSIM_MAXC);
    ensure_images(m, w, h, ch); /* the scratch buffers (a no-op when the size is unchanged) */
    int wv = w - SSIM_WIN + 1, hv = h - SSIM_WIN + 1;
    gauss_mean(m, a, m->ta, m->mua, w, h, ch);
    gauss_mean(m, b, m->tb, m->mub, w, h, ch);
    cl_kernel k = m->k_map;
    CLX_ARG(k, 0, a); CLX_ARG(k, 1, b); CLX_ARG(k, 2, m->mua); CLX_ARG(k, 3, m->mub);
    CLX_ARG(k, 4, w); CLX_ARG(k, 5, h); CLX_ARG(k, 6, m->gauss); CLX_ARG(k, 7, m->map);
    size_t g[3] = {(size_t)wv, (size_t)hv, (size_t)ch};
    clx_run(m->c, k, 3, g, k_local2d);
    double sums[SSIM_MAXC], mean = 0;
    metrics_sum_segments(m, m->map, 0, (size_t)wv * hv, ch, sums);
    for (int c = 0; c < ch; c++) {
        double v = sums[c] / ((double)wv * hv);
        if (ch_out) ch_out[c] = v;
        mean += v;
    }
    return mean / ch;
}

// --- one image pair ---------------------------------------------------------------------

static void to_planar(Metrics *m, cl_mem in, cl_mem out, int w, int h, int ch) {
    CLX_ARG(m->k_planar, 0, in); CLX_ARG(m->k_planar, 1, out); CLX_ARG(m->k_planar, 2, w);
    CLX_ARG(m->k_planar, 3, h); CLX_ARG(m->k_planar, 4, ch);
    size_t g[2] = {(size_t)w, (size_t)h};
    clx_run(m->c, m->k_planar, 2, g, k_local2d);
}

int metrics_image(Metrics *m, const float *a, const float *b, int w, int h, int ch, ImageScores *out) {
    memset(out, 0, sizeof *out);
    if (w < SSIM_WIN || h < SSIM_WIN)
        return cn_err(CN_EINPUT, "image is %dx%d: SSIM needs at least %dx%d pixels", w, h, SSIM_WIN, SSIM_WIN);
    if (ch < 1 || ch > SSIM_MAXC) return cn_err(CN_EINPUT, "image has %d channels: metrics take 1 to %d", ch, SSIM_MAXC);
    ensure_images(m, w, h, ch);
    size_t n = (size_t)w * h * ch;
    clx_write(m->c, m->a, a, n * sizeof(float));
    clx_write(m->c, m->b, b, n * sizeof(float));
    out->mse = metrics_sqdiff_sum(m, m->a, m->b, n) / (double)n;
    out->psnr = metrics_psnr_from_mse(out->mse);
    to_planar(m, m->a, m->pa, w, h, ch);
    to_planar(m, m->b, m->pb, w, h, ch);
    out->ssim = metrics_ssim_planar(m, m->pa, m->pb, w, h, ch, out->ssim_ch);
    return 0;
}
