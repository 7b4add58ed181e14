/* ops.h - host wrappers of the per-sample NeRF kernels (kernels/sample.cl,
 * encode.cl, render.cl, loss.cl, adam.cl). Every wrapper only enqueues: nothing
 * is read back except where a function says so.
 *
 * Layouts (float32, row-major): per ray r in [0, R): o[r*3], d[r*3] (as the scene's
 * convention gives: unnormalised for Blender, unit for KLEVR), vd[r*3] (unit view
 * direction), near[r], far[r]; per sample (r, s): z[r*S + s]; sample rows n = r*S + s.
 * Randomness comes from the counter RNG (seed, stream, index) in common.clh, so the
 * same (seed, step) gives the same numbers in forward and backward and across runs. */
#ifndef CLNERF_OPS_H
#define CLNERF_OPS_H

#include <math.h>

#include "devptr.h"

/* RNG streams: stream = step * OPS_NSTREAM + purpose. */
enum { RNG_PERTURB = 0, RNG_PDF = 1, RNG_NOISE_C = 2, RNG_NOISE_F = 3, RNG_RAYS = 4, OPS_NSTREAM = 8 };

/* sample.cl --------------------------------------------------------------- */
/* z = near*(1-t) + far*t (lindisp: 1/(1/near*(1-t) + 1/far*t)), t = linspace(0,1,S);
 * perturb: stratified jitter within [mid_{i-1}, mid_i]. */
void op_sample_stratified(Clx *c, int R, int S, cl_mem near, cl_mem far, int lindisp, int perturb,
                          cl_uint seed, cl_uint stream, cl_mem z);
/* sample_pdf on bins = mids of z (S-1), weights w[:,1:-1] + 1e-5; u = linspace(0,1,NI)
 * when det else U[0,1) (cn_rng_uniform(seed, stream, r*NI + j)); then the sorted merge
 * of z (S) and the new samples (NI): z_all is R x (S+NI), sorted per ray. z_new may be
 * NULL (not kept); it holds each ray's NI samples in ascending u order (so ascending).
 * S >= 2 and NI <= OPS_MAX_NI, else exits with CN_EINPUT naming N_samples/N_importance. */
enum { OPS_MAX_NI = 4096 };
void op_sample_pdf_merge(Clx *c, int R, int S, cl_mem z, cl_mem w, int NI, int det, cl_uint seed,
                         cl_uint stream, cl_mem z_new, cl_mem z_all);

/* encode.cl --------------------------------------------------------------- */
/* Row n = r*S+s of out (leading dim ld): x = o_r + d_r * z_n, then
 * [x (if include_input), sin(2^0 x), cos(2^0 x), ..., sin(2^(L-1) x), cos(2^(L-1) x)]
 * (each a 3-vector, nerf-pytorch order); width 3*(include_input + 2L). sin/cos are
 * encode.cl's own (abs error <= 1e-7 while |2^l x| <= 12868). No backward: the
 * inputs carry no gradient. */
void op_encode_points(Clx *c, int R, int S, cl_mem o, cl_mem d, cl_mem z, int L, int include_input,
                      DevPtr out, int ld);
/* The same encoding of vd_r, broadcast to the S rows of ray r. */
void op_encode_dirs(Clx *c, int R, int S, cl_mem vd, int L, int include_input, DevPtr out, int ld);
static inline int enc_width(int L, int include_input) { return 3 * (include_input + 2 * L); }

/* render.cl --------------------------------------------------------------- */
/* Inputs per sample: sigma_raw[n] (ld 1), rgb_raw[n*3] (logits; sigmoid applied here).
 * noise_std > 0 adds N(0,1)*noise_std to sigma_raw (training only), regenerated in bwd.
 * dists = z[i+1]-z[i], last 1e10, times |d_r|. Outputs per ray: rgb[r*3], depth[r],
 * acc[r], disp[r] (an empty ray, acc = 0, gets disp 1e10 where torch gives NaN);
 * per sample: weights[n] (needed by sample_pdf). */
typedef struct RenderBufs {
    DevPtr sigma; int ld_sigma; /* sigma_raw of sample n at sigma.off + n*ld_sigma */
    DevPtr rgb; int ld_rgb;     /* rgb logits of sample n at rgb.off + n*ld_rgb + {0,1,2} */
} RenderBufs;
void op_render_fwd(Clx *c, int R, int S, RenderBufs in, cl_mem z, cl_mem d, float noise_std, cl_uint seed,
                   cl_uint stream, int white_bkgd, cl_mem rgb, cl_mem depth, cl_mem acc, cl_mem disp,
                   cl_mem weights);
/* Given drgb[r*3] = dL/d rgb_map and rgb_map (op_render_fwd's rgb: the backward streams
 * its suffix sums from it), writes dsigma_raw and drgb_logits (same layout as in). */
void op_render_bwd(Clx *c, int R, int S, RenderBufs in, cl_mem z, cl_mem d, float noise_std, cl_uint seed,
                   cl_uint stream, int white_bkgd, cl_mem rgb_map, cl_mem drgb, RenderBufs grad_out);

/* loss.cl ----------------------------------------------------------------- */
/* MSE over R rays x 3 channels; writes dpred = 2(pred-target)/(3R) * scale (dpred may be
 * NULL: no gradient, or pred itself) and returns (reads back) the loss, reduced in a
 * fixed order. partial: >= 256 floats scratch. */
float op_mse(Clx *c, int R, cl_mem pred, cl_mem target, cl_mem dpred, float scale, cl_mem partial);
/* PSNR in dB of a mean squared error of values in [0, 1] (host side). */
static inline double psnr_from_mse(double mse) { return -10.0 * log10(mse); }

/* adam.cl ------------------------------------------------------------------ */
/* Bias-corrected Adam over n parameters: m = b1 m + (1-b1) g; v = b2 v + (1-b2) g^2;
 * p -= lr * (m / (1-b1^t)) / (sqrt(v / (1-b2^t)) + eps); t >= 1. Zeroes g after.
 * Evaluated as PyTorch: (lr/(1-b1^t)) * m / (sqrt(v)/sqrt(1-b2^t) + eps). */
void op_adam(Clx *c, size_t n, cl_mem p, cl_mem g, cl_mem m, cl_mem v, float lr, float b1, float b2, float eps,
             int t);
/* The learning rate of step `step` (nerf-pytorch): lrate * 0.1^(step / (lrate_decay * 1000)),
 * computed on the host and passed to op_adam as lr. */
static inline double lr_schedule(double lrate, int lrate_decay, int step) {
    return lrate * pow(0.1, (double)step / ((double)lrate_decay * 1000.0));
}
/* PyTorch's LinearLR(start_factor 0.01, total_iters warmup): the factor of step `step`;
 * nerfacc's instant-ngp schedule (PyTorch ChainedScheduler of LinearLR(start_factor 0.01,
 * total_iters warmup) and MultiStepLR(milestones total/2, total*3/4, total*9/10, gamma 0.33)):
 * the factor of step `step` (0-based). */
static inline double lr_warmup_factor(int warmup, long step) {
    return warmup > 0 && step < warmup ? 0.01 + 0.99 * (double)step / warmup : 1.0;
}
static inline double lr_multistep_factor(int warmup, long total, long step) {
    double f = lr_warmup_factor(warmup, step);
    long ms[3] = {total / 2, total * 3 / 4, total * 9 / 10};
    for (int i = 0; i < 3; i++)
        if (step >= ms[i]) f *= 0.33;
    return f;
}

#endif
