/* ops_ref.h - plain-C references of the per-sample kernels (kernels/sample.cl,
 * encode.cl, render.cl, loss.cl, adam.cl), written as literal transcriptions of
 * nerf-pytorch (run_nerf.py render_rays / raw2outputs, run_nerf_helpers.py
 * sample_pdf / Embedder) and torch.optim.Adam, in float; render also in double
 * for finite differences. Layouts as in src/model/ops.h. */
#ifndef CLNERF_OPS_REF_H
#define CLNERF_OPS_REF_H

#include <stddef.h>
#include <stdint.h>

/* torch.linspace(0, 1, n)[i] in float (the symmetric formula). */
float ref_lin01(int i, int n);
/* Box-Muller N(0,1) of sample n (indices 2n, 2n+1), float and double. */
float ref_normal(uint32_t seed, uint32_t stream, uint32_t n);
double ref_normal_d(uint32_t seed, uint32_t stream, uint32_t n);

/* sample.cl ----------------------------------------------------------------- */
/* z: R x S. */
void ref_sample_stratified(int R, int S, const float *near, const float *far, int lindisp, int perturb,
                           uint32_t seed, uint32_t stream, float *z);
/* z, w: R x S; z_new: R x NI (each ray's samples sorted ascending; may be NULL);
 * z_all: R x (S+NI) = sort(z ∪ samples). u in generation order, searchsorted by bisection. */
void ref_sample_pdf_merge(int R, int S, const float *z, const float *w, int NI, int det, uint32_t seed,
                          uint32_t stream, float *z_new, float *z_all);

/* encode.cl ----------------------------------------------------------------- */
/* out[n*ld + j], n < R*S, j < 3*(inc + 2L). */
void ref_encode_points(int R, int S, const float *o, const float *d, const float *z, int L, int inc, float *out,
                       int ld);
void ref_encode_dirs(int R, int S, const float *vd, int L, int inc, float *out, int ld);

/* render.cl ----------------------------------------------------------------- */
/* sigma of sample n at sig[n*lds], logits at cl[n*ldc + {0,1,2}]. */
void ref_render_fwd(int R, int S, const float *sig, int lds, const float *cl, int ldc, const float *z,
                    const float *d, float noise_std, uint32_t seed, uint32_t stream, int white, float *rgb,
                    float *depth, float *acc, float *disp, float *weights);
/* Backward by the reverse recursion S_s = e_{s+1} a_{s+1} + (1 - a_{s+1} + 1e-10) S_{s+1},
 * dL/dalpha_s = T_s (e_s - S_s) (an independent formulation from the kernel's prefix sums). */
void ref_render_bwd(int R, int S, const float *sig, int lds, const float *cl, int ldc, const float *z,
                    const float *d, float noise_std, uint32_t seed, uint32_t stream, int white, const float *drgb,
                    float *dsig, int ldds, float *dcl, int lddc);
/* Double forward of one ray r (sigma/logits of that ray: sig[s], cl[s*3 + c]); rgb[3]. */
void ref_render_ray_d(int S, const double *sig, const double *cl, const double *z, const double *d, double noise_std,
                      uint32_t seed, uint32_t stream, uint32_t n0, int white, double *rgb);

/* loss.cl ------------------------------------------------------------------- */
/* Returns mean (pred-target)^2 over n; dpred = 2 (pred-target) / n * scale (may be NULL). */
double ref_mse(size_t n, const float *pred, const float *target, float *dpred, float scale);

/* adam.cl ------------------------------------------------------------------- */
void ref_adam(size_t n, float *p, float *g, float *m, float *v, float lr, float b1, float b2, float eps, int t);

/* tests/fixtures/ops_torch.txt (made by make_ops_fixture.py from PyTorch) --- */
/* Reads the array `name` (exactly n values) from the fixture, relative to the
 * repository root (the tests' working directory). Returns 0, or -1 with a message. */
int ref_fixture(const char *name, float *out, size_t n);

#endif
