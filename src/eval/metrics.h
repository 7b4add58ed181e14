/* metrics.h - PSNR and SSIM on the OpenCL device (kernels/metrics.cl), as the NeRF
 * paper scored them (../shared/docs/nerf-reference.md §4):
 *   PSNR = -10 log10(MSE) over every pixel and channel, images in [0, 1]; identical
 *          images give +INFINITY.
 *   SSIM = tf.image.ssim: 11x11 Gaussian (sigma 1.5), K1 0.01, K2 0.03, data range 1,
 *          'valid' map of (H-10) x (W-10), population (co)variances, mean over the map
 *          per channel, then over the channels (= scikit-image structural_similarity with
 *          gaussian_weights=True, use_sample_covariance=False, data_range=1, channel_axis=-1).
 * Sums are reduced per work-group in a fixed order (METRICS_GROUPS partials, summed in
 * double on the host), so the numbers do not depend on the device's scheduling. */
#ifndef CLNERF_METRICS_H
#define CLNERF_METRICS_H

#include <stddef.h>

#include "../cl/clx.h"

#define METRICS_WG 64
#define METRICS_GROUPS 64
#define SSIM_WIN 11
#define SSIM_MAXC 4

typedef struct Metrics {
    Clx *c;
    cl_kernel k_sqdiff, k_sum, k_planar, k_blur_h, k_blur_v, k_map;
    cl_mem gauss;                       /* 11 taps */
    cl_mem partial;                     /* SSIM_MAXC * METRICS_GROUPS */
    int w, h, ch;                       /* size the image buffers below were made for */
    cl_mem a, b, pa, pb, ta, tb, mua, mub, map;
} Metrics;

typedef struct ImageScores {
    double mse, psnr;                   /* psnr = +INFINITY when mse == 0 */
    double ssim, ssim_ch[SSIM_MAXC];
} ImageScores;

/* Builds the kernels. Never fails on a working device (build errors exit 1). */
void metrics_init(Metrics *m, Clx *c);
void metrics_free(Metrics *m);

/* Scores a against b: h*w*ch interleaved (top row first), values in [0, 1], ch 1..4.
 * Returns 0, or CN_EINPUT when the image is smaller than 11x11 (no SSIM window fits). */
int metrics_image(Metrics *m, const float *a, const float *b, int w, int h, int ch, ImageScores *out);

/* Device-side pieces, for callers whose data is already on the device.
 * Sum of (a[i] - b[i])^2 over n floats. */
double metrics_sqdiff_sum(Metrics *m, cl_mem a, cl_mem b, size_t n);
/* Per-segment sums: out[j] = sum of x[off + j*n .. off + (j+1)*n), j < nseg. */
void metrics_sum_segments(Metrics *m, cl_mem x, size_t off, size_t n, int nseg, double *out);
/* SSIM of planar (ch, h, w) device images; per-channel means in ch_out. Needs w, h >= 11. */
double metrics_ssim_planar(Metrics *m, cl_mem a, cl_mem b, int w, int h, int ch, double *ch_out);

double metrics_psnr_from_mse(double mse);
/* The 11 normalised Gaussian taps (sigma 1.5) in double. */
void metrics_gauss_taps(double g[SSIM_WIN]);

#endif
