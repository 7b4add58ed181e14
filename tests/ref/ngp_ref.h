/* ngp_ref.h - plain-C references of the fast-mode kernels (kernels/hashgrid.cl,
 * sh.cl, tinymlp.cl, occgrid.cl, ngp_render.cl), in double where a test takes
 * finite differences. Layouts as src/model/ngp_ops.h (feature-major, leading dim ld). */
#ifndef CLNERF_NGP_REF_H
#define CLNERF_NGP_REF_H

#include <stddef.h>
#include <stdint.h>

#include "model/ngp_ops.h"

// ---------------------------------------------------------------------------
// hash grid (table: n_entries x F, enc: F*L x ld, row F*l+f; F = g->F)
void ref_ngp_hash_fwd(const NgpGrid *g, int N, int ld, const float *x01, const double *table, double *enc);
/* f rounded to the nearest half-precision value, ties to even (what vstore_half_rte
 * stores), as a float; and a half's bits as a float (exact). */
float ref_half_round(float f);
float ref_half_to_float(uint16_t h);
/* gtable (F*n_entries) += backward of denc (F*L x ld) */
void ref_ngp_hash_bwd(const NgpGrid *g, int N, int ld, const float *x01, const double *denc, double *gtable);
/* Lines of 16 floats (F*entry / 16) the backward of samples n < N adds to: map[line] = 1. */
void ref_ngp_hash_lines(const NgpGrid *g, int N, int ld, const float *x01, unsigned char *map);

// ---------------------------------------------------------------------------
// spherical harmonics of a unit direction (16 values)
void ref_ngp_sh(double x, double y, double z, double *out);

// ---------------------------------------------------------------------------
// MLPs on one sample (weights row-major (out, in), no biases); din = F*L
void ref_ngp_dens_fwd(int din, const double *x, const double *W0, const double *W1, double *h, double *y);
/* dy (16) -> dh (64, masked), dx (din); dW0, dW1 accumulated (+=) */
void ref_ngp_dens_bwd(int din, const double *x, const double *dy, const double *h, const double *W0, const double *W1,
                  double *dh, double *dx, double *dW0, double *dW1);
void ref_ngp_col_fwd(const double *x, const double *W0, const double *W1, const double *W2, double *h1, double *h2,
                 double *rgb);
/* dlogit (3) -> dx (32), dW0..2 accumulated (+=) */
void ref_ngp_col_bwd(const double *x, const double *dlogit, const double *h1, const double *h2, const double *W0,
                 const double *W1, const double *W2, double *dh1, double *dh2, double *dx, double *dW0,
                 double *dW1, double *dW2);

// ---------------------------------------------------------------------------
// marching (float arithmetic as the kernel's, so the samples agree)
typedef struct RefMarch {
    const float *o, *d, *near, *far;
    float bmin[3], bmax[3];
    int G;
    const uint32_t *bits;
    float dt, cone;  /* steps max(dt, cone * s) (cone = ln(1 + cone_angle)) */
    int contract;    /* scene contraction outside the box */
    float far_min;   /* contract: rays go at least this far */
    uint32_t seed, stream;
    int jitter;
    long *walks;           /* when not NULL: counts the cell walks (march_dda) */
} RefMarch;
/* Samples of ray r from step k0 below kstop, at most maxemit: writes k and s of each
 * (when not NULL) and returns the count; *knext = the step after the last, or K_END.
 * Empty cells are walked as the kernel's march_dda walks them. */
int ref_ngp_march_ray(const RefMarch *m, uint32_t r, uint32_t k0, uint32_t kstop, int maxemit, uint32_t *ks,
                  float *ss, float *u01, uint32_t *knext);
/* Every step of ray r tested against the grid, no skipping (what the skips must give). */
int ref_ngp_march_ray_all(const RefMarch *m, uint32_t r, int maxemit, uint32_t *ks);

// ---------------------------------------------------------------------------
// volume rendering of one ray: raw (n), rgb (n x 3, after the sigmoid)
/* Sample i's step is dts[i] (the kernels' max(dt, cone * s_i)).
 * C (3) and, when dC (3) is given, draw (n) = dL/draw and dlogit (n x 3) for dL/dC = dC. */
void ref_ngp_composite(int n, const double *raw, const double *rgb, const double *dts, const double bg[3], double *C,
                   const double *dC, double *draw, double *dlogit);
void ref_ngp_composite_render(int n, const double *raw, const double *rgb, const double *s, const double *dts,
                          double dlen, const double bg[3], double *C, double *depth, double *acc);
/* Rendering from coloured samples' weights w (n, rgb interleaved) and the sums over all
 * the ray's samples (acc_a = sum w, acc_d = sum w s, T the light left): colour
 * sum w c * acc_a / sum w (0 when no sample) + T bg, depth acc_d / dlen. */
void ref_ngp_composite_weighted(int n, const double *w, const double *rgb, double acc_a, double acc_d, double T,
                                double dlen, const double bg[3], double *C, double *depth);

// ---------------------------------------------------------------------------
// occupancy grid: occ = max(decay*occ, new); bits from occ > min(thresh, mean)
void ref_ngp_occ_bits(int ncell, const float *occ, float thresh, uint32_t *bits);

// ---------------------------------------------------------------------------
// Adam as PyTorch's; entries i < nsparse with a zero gradient are skipped
void ref_ngp_adam(size_t n, size_t nsparse, float *p, float *g, float *m, float *v, float lr, float b1, float b2,
                  float eps, int t);

#endif
