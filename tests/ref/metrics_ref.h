/* metrics_ref.h - plain-C references of kernels/metrics.cl and kernels/lpips.cl (in double),
 * and the seeded random LPIPS trunk shared with tools/lpips_weights.py --random-trunk. */
#ifndef CLNERF_METRICS_REF_H
#define CLNERF_METRICS_REF_H

#include <stddef.h>
#include <stdint.h>

#include "eval/lpips.h"

// --- metrics.cl -----------------------------------------------------------------------
double ref_sqdiff_sum(const float *a, const float *b, size_t n);
/* tf.image.ssim of interleaved (h, w, ch) images, straight from the definition: per output
 * pixel of the 'valid' map, 11x11 Gaussian-weighted means and (co)variances. ch_out: the
 * per-channel means (may be NULL). */
double ref_ssim(const float *a, const float *b, int w, int h, int ch, double *ch_out);
/* The SSIM map of one planar channel: out (h-10) x (w-10). */
void ref_ssim_map(const float *a, const float *b, int w, int h, double *out);

// --- lpips.cl -------------------------------------------------------------------------
/* in (3, h, w) planar of the interleaved image x (h, w, 3) through the scaling layer. */
void ref_lpips_prep(const float *x, int w, int h, float *out);
/* out (oc, oh, ow) = relu(b + conv(in (ic, ih, iw), w (oc, ic, k, k))), stride s, zero pad p. */
void ref_conv2d_relu(const float *in, int ic, int ih, int iw, const float *w, const float *b, int oc, int k,
                     int s, int p, float *out, int oh, int ow);
void ref_maxpool(const float *in, int c, int ih, int iw, int k, int s, float *out, int oh, int ow);
/* Per-pixel tap distances of f0, f1 (c, hw): d (hw). */
void ref_lpips_tap(const float *f0, const float *f1, int c, int hw, const float *lin, double *d);
/* The whole distance (per-tap terms in taps, may be NULL), one image at a time through the trunk. */
double ref_lpips(const LpipsWeights *lw, const float *a, const float *b, int w, int h, double *taps);

// --- weights for the tests ---------------------------------------------------------------
/* The random trunk of tools/lpips_weights.py: w = (2u - 1) * float(sqrt(6 / fan_in)),
 * b = (2u - 1) * 0.1, u = cn_rng_uniform(seed, 2*feat (+1 for the bias), index). */
void ref_lpips_random_conv(uint32_t seed, int feat, int ic, int oc, int k, float *w, float *b);
/* Reads a *_lin.txt file (a line per tap: name, then the values) into lin[t] (malloc'd).
 * Returns 0, or -1 with a message on stderr. */
int ref_read_lin_txt(const char *path, int net, float *lin[LPIPS_TAPS]);
/* Writes a weights file: the random trunk of `seed` and the lin weights from lin_txt. 0 or -1. */
int ref_lpips_write_random(const char *path, int net, uint32_t seed, const char *lin_txt);

#endif
