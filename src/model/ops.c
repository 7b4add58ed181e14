/* ops.c - host wrappers of the per-sample NeRF kernels (see ops.h): check the
 * sizes, set the arguments, choose the work sizes and enqueue. Nothing is read
 * back except op_mse's partial sums. */
#include "ops.h"

#include <stdio.h>
#include <stdlib.h>

#include "../util/util.h"

#define OPS_WG 64        /* work-group size of the 1-D kernels */
#define OPS_LOSS_WG 64   /* LOSS_WG of loss.cl */
#define OPS_LOSS_GROUPS 256 /* at most this many partial sums (the size of `partial`) */
#define OPS_ENC_ROWS 4   /* rows per work-group of the encoders (local size W x rows) */
#define OPS_RENDER_TS 64  /* RENDER_TS of render.cl: samples per tile */
#define OPS_RENDER_RAYS 2 /* RENDER_RAYS of render.cl: rays per work-group */

// ----------------------------------------------------------------------------
// checks

/* Index arithmetic in the kernels is 32-bit: every element index must fit. */
static void check_u32(double v, const char *op, const char *what) {
    if (v >= 4294967296.0)
        cn_die(CN_EINPUT, "%s: %s = %.0f exceeds 2^32 elements: use a smaller chunk or N_rand", op, what, v);
}

static void check_pos(int v, const char *op, const char *what) {
    if (v < 0) cn_die(CN_ERUNTIME, "%s: %s = %d is negative", op, what, v);
}

// ----------------------------------------------------------------------------
// sample.cl

void op_sample_stratified(Clx *c, int R, int S, cl_mem near, cl_mem far, int lindisp, int perturb,
                          cl_uint seed, cl_uint stream, cl_mem z) {
    check_pos(R, "sample_stratified", "rays");
    if (S < 1) cn_die(CN_EINPUT, "sample_stratified: N_samples = %d must be at least 1", S);
    check_u32((double)R * S, "sample_stratified", "rays x N_samples");
    if (R == 0) return;
    cl_kernel k = clx_kernel(c, "sample.cl", "sample_stratified", "");
    cl_uint uS = (cl_uint)S;
    cl_int ld = lindisp != 0, pt = perturb != 0;
    CLX_ARG(k, 0, near); CLX_ARG(k, 1, far); CLX_ARG(k, 2, z); CLX_ARG(k, 3, uS); CLX_ARG(k, 4, ld);
    CLX_ARG(k, 5, pt); CLX_ARG(k, 6, seed); CLX_ARG(k, 7, stream);
    size_t g[2] = {(size_t)S, (size_t)R}, l[2] = {S >= OPS_WG ? OPS_WG : (size_t)S, 1};
    clx_run(c, k, 2, g, l);
}

void op_sample_pdf_merge(Clx *c, int R, int S, cl_mem z, cl_mem w, int NI, int det, cl_uint seed,
                         cl_uint stream, cl_mem z_new, cl_mem z_all) {
    check_pos(R, "sample_pdf", "rays");
    if (S < 2) cn_die(CN_EINPUT, "sample_pdf: N_samples = %d must be at least 2 when N_importance > 0", S);
    if (NI < 1 || NI > OPS_MAX_NI)
        cn_die(CN_EINPUT, "sample_pdf: N_importance = %d must be in [1, %d] (kernels/sample.cl keeps them per ray)",
               NI, OPS_MAX_NI);
    check_u32((double)R * (S + NI), "sample_pdf", "rays x (N_samples + N_importance)");
    if (R == 0) return;
    int cap = 64;
    while (cap < NI) cap *= 2;
    char opts[64];
    snprintf(opts, sizeof opts, "-DPDF_MAX_NI=%d", cap);
    cl_kernel k = clx_kernel(c, "sample.cl", "sample_pdf_merge", opts);
    cl_uint uR = (cl_uint)R, uS = (cl_uint)S, uNI = (cl_uint)NI;
    cl_int dt = det != 0, keep = z_new != NULL;
    cl_mem zn = z_new ? z_new : z_all; /* never written when !keep */
    CLX_ARG(k, 0, z); CLX_ARG(k, 1, w); CLX_ARG(k, 2, zn); CLX_ARG(k, 3, z_all); CLX_ARG(k, 4, uR);
    CLX_ARG(k, 5, uS); CLX_ARG(k, 6, uNI); CLX_ARG(k, 7, dt); CLX_ARG(k, 8, keep); CLX_ARG(k, 9, seed);
    CLX_ARG(k, 10, stream);
    /* private arrays of 6 bytes per possible sample: smaller groups for large NI */
    clx_run1(c, k, (size_t)R, cap > 256 ? 16 : 32);
}

// ----------------------------------------------------------------------------
// encode.cl

static void encode_launch(Clx *c, cl_kernel k, int R, int S, int W) {
    size_t rows = OPS_ENC_ROWS, wg = clx_kernel_wg(c, k); /* the kernel's limit, not the device's */
    while (rows > 1 && (size_t)W * rows > wg) rows /= 2;
    size_t g[3] = {(size_t)W, (size_t)S, (size_t)R}, l[3] = {(size_t)W, rows, 1};
    /* a row wider than the kernel's work-group limit: let the driver choose */
    clx_run(c, k, 3, g, (size_t)W <= wg && (size_t)W <= c->max_items[0] ? l : NULL);
}

static void encode_check(const char *op, int R, int S, int L, int include_input, DevPtr out, int ld) {
    check_pos(R, op, "rays");
    check_pos(S, op, "samples");
    int W = enc_width(L, include_input);
    if (L < 0 || L > 30 || W == 0) cn_die(CN_EINPUT, "%s: multires = %d must be in [0, 30] with some output", op, L);
    if (ld < W) cn_die(CN_ERUNTIME, "%s: leading dimension %d is below the encoding width %d", op, ld, W);
    check_u32((double)out.off + (double)R * S * ld, op, "output index");
}

void op_encode_points(Clx *c, int R, int S, cl_mem o, cl_mem d, cl_mem z, int L, int include_input,
                      DevPtr out, int ld) {
    encode_check("encode_points", R, S, L, include_input, out, ld);
    if (R == 0 || S == 0) return;
    cl_kernel k = clx_kernel(c, "encode.cl", "encode_points", "");
    cl_uint off = out.off, uld = (cl_uint)ld, uS = (cl_uint)S, W = (cl_uint)enc_width(L, include_input);
    cl_int inc = include_input != 0;
    CLX_ARG(k, 0, o); CLX_ARG(k, 1, d); CLX_ARG(k, 2, z); CLX_ARG(k, 3, out.buf); CLX_ARG(k, 4, off);
    CLX_ARG(k, 5, uld); CLX_ARG(k, 6, uS); CLX_ARG(k, 7, W); CLX_ARG(k, 8, inc);
    encode_launch(c, k, R, S, (int)W);
}

void op_encode_dirs(Clx *c, int R, int S, cl_mem vd, int L, int include_input, DevPtr out, int ld) {
    encode_check("encode_dirs", R, S, L, include_input, out, ld);
    if (R == 0 || S == 0) return;
    cl_kernel k = clx_kernel(c, "encode.cl", "encode_dirs", "");
    cl_uint off = out.off, uld = (cl_uint)ld, uS = (cl_uint)S, W = (cl_uint)enc_width(L, include_input);
    cl_int inc = include_input != 0;
    CLX_ARG(k, 0, vd); CLX_ARG(k, 1, out.buf); CLX_ARG(k, 2, off); CLX_ARG(k, 3, uld); CLX_ARG(k, 4, uS);
    CLX_ARG(k, 5, W); CLX_ARG(k, 6, inc);
    encode_launch(c, k, R, S, (int)W);
}

// ----------------------------------------------------------------------------
// render.cl

static cl_kernel render_kernel(Clx *c, const char *name) {
    char opts[64];
    snprintf(opts, sizeof opts, "-DRENDER_TS=%d -DRENDER_RAYS=%d", OPS_RENDER_TS, OPS_RENDER_RAYS);
    return clx_kernel(c, "render.cl", name, opts);
}

static void render_launch(Clx *c, cl_kernel k, int R) {
    size_t g[2] = {OPS_RENDER_TS, (size_t)R}, l[2] = {OPS_RENDER_TS, OPS_RENDER_RAYS};
    clx_run(c, k, 2, g, l);
}

static void render_check(const char *op, int R, int S, RenderBufs b) {
    check_pos(R, op, "rays");
    if (S < 1) cn_die(CN_EINPUT, "%s: samples per ray = %d must be at least 1", op, S);
    /* 2n+1 (the noise index) must fit too */
    check_u32(2.0 * R * S + 2, op, "noise index");
    check_u32((double)b.sigma.off + (double)R * S * b.ld_sigma, op, "sigma index");
    check_u32((double)b.rgb.off + (double)R * S * b.ld_rgb + 3, op, "rgb index");
    if (b.ld_sigma < 1 || b.ld_rgb < 3) cn_die(CN_ERUNTIME, "%s: ld_sigma %d / ld_rgb %d too small", op, b.ld_sigma, b.ld_rgb);
}

void op_render_fwd(Clx *c, int R, int S, RenderBufs in, cl_mem z, cl_mem d, float noise_std, cl_uint seed,
                   cl_uint stream, int white_bkgd, cl_mem rgb, cl_mem depth, cl_mem acc, cl_mem disp,
                   cl_mem weights) {
    render_check("render_fwd", R, S, in);
    if (R == 0) return;
    cl_kernel k = render_kernel(c, "render_fwd");
    cl_uint so = in.sigma.off, lds = (cl_uint)in.ld_sigma, co = in.rgb.off, ldc = (cl_uint)in.ld_rgb;
    cl_uint uR = (cl_uint)R, uS = (cl_uint)S;
    cl_int wh = white_bkgd != 0;
    CLX_ARG(k, 0, in.sigma.buf); CLX_ARG(k, 1, so); CLX_ARG(k, 2, lds); CLX_ARG(k, 3, in.rgb.buf);
    CLX_ARG(k, 4, co); CLX_ARG(k, 5, ldc); CLX_ARG(k, 6, z); CLX_ARG(k, 7, d); CLX_ARG(k, 8, noise_std);
    CLX_ARG(k, 9, seed); CLX_ARG(k, 10, stream); CLX_ARG(k, 11, wh); CLX_ARG(k, 12, rgb); CLX_ARG(k, 13, depth);
    CLX_ARG(k, 14, acc); CLX_ARG(k, 15, disp); CLX_ARG(k, 16, weights); CLX_ARG(k, 17, uR); CLX_ARG(k, 18, uS);
    render_launch(c, k, R);
}

void op_render_bwd(Clx *c, int R, int S, RenderBufs in, cl_mem z, cl_mem d, float noise_std, cl_uint seed,
                   cl_uint stream, int white_bkgd, cl_mem rgb_map, cl_mem drgb, RenderBufs grad_out) {
    render_check("render_bwd", R, S, in);
    render_check("render_bwd (gradient)", R, S, grad_out);
    if (R == 0) return;
    cl_kernel k = render_kernel(c, "render_bwd");
    cl_uint so = in.sigma.off, lds = (cl_uint)in.ld_sigma, co = in.rgb.off, ldc = (cl_uint)in.ld_rgb;
    cl_uint dso = grad_out.sigma.off, ldds = (cl_uint)grad_out.ld_sigma;
    cl_uint dco = grad_out.rgb.off, lddc = (cl_uint)grad_out.ld_rgb;
    cl_uint uR = (cl_uint)R, uS = (cl_uint)S;
    cl_int wh = white_bkgd != 0;
    CLX_ARG(k, 0, in.sigma.buf); CLX_ARG(k, 1, so); CLX_ARG(k, 2, lds); CLX_ARG(k, 3, in.rgb.buf);
    CLX_ARG(k, 4, co); CLX_ARG(k, 5, ldc); CLX_ARG(k, 6, z); CLX_ARG(k, 7, d); CLX_ARG(k, 8, noise_std);
    CLX_ARG(k, 9, seed); CLX_ARG(k, 10, stream); CLX_ARG(k, 11, wh); CLX_ARG(k, 12, rgb_map);
    CLX_ARG(k, 13, drgb); CLX_ARG(k, 14, grad_out.sigma.buf); CLX_ARG(k, 15, dso); CLX_ARG(k, 16, ldds);
    CLX_ARG(k, 17, grad_out.rgb.buf); CLX_ARG(k, 18, dco); CLX_ARG(k, 19, lddc); CLX_ARG(k, 20, uR);
    CLX_ARG(k, 21, uS);
    render_launch(c, k, R);
}

// ----------------------------------------------------------------------------
// loss.cl

float op_mse(Clx *c, int R, cl_mem pred, cl_mem target, cl_mem dpred, float scale, cl_mem partial) {
    check_pos(R, "mse", "rays");
    size_t n = (size_t)R * 3;
    check_u32((double)n, "mse", "rays x 3");
    if (n == 0) return 0.0f;
    char opts[32];
    snprintf(opts, sizeof opts, "-DLOSS_WG=%d", OPS_LOSS_WG);
    cl_kernel k = clx_kernel(c, "loss.cl", "mse_partial", opts);
    size_t groups = (n + OPS_LOSS_WG - 1) / OPS_LOSS_WG;
    if (groups > OPS_LOSS_GROUPS) groups = OPS_LOSS_GROUPS;
    cl_uint un = (cl_uint)n;
    float gscale = (float)(2.0 * (double)scale / (double)n);
    cl_int want = dpred != NULL;
    cl_mem dp_ = dpred ? dpred : partial; /* never written when !want */
    CLX_ARG(k, 0, pred); CLX_ARG(k, 1, target); CLX_ARG(k, 2, dp_); CLX_ARG(k, 3, partial); CLX_ARG(k, 4, un);
    CLX_ARG(k, 5, gscale); CLX_ARG(k, 6, want);
    clx_run1(c, k, groups * OPS_LOSS_WG, OPS_LOSS_WG);
    float part[OPS_LOSS_GROUPS];
    clx_read(c, partial, part, groups * sizeof(float));
    double s = 0;
    for (size_t i = 0; i < groups; i++) s += part[i]; /* fixed order */
    return (float)(s / (double)n);
}

// ----------------------------------------------------------------------------
// adam.cl

void op_adam(Clx *c, size_t n, cl_mem p, cl_mem g, cl_mem m, cl_mem v, float lr, float b1, float b2, float eps,
             int t) {
    if (t < 1) cn_die(CN_ERUNTIME, "adam: step t = %d must be at least 1", t);
    check_u32((double)n, "adam", "parameters");
    if (n == 0) return;
    cl_kernel k = clx_kernel(c, "adam.cl", "adam_f32", "");
    /* bias corrections in double, as PyTorch computes them (Python floats) */
    double bc1 = 1.0 - pow((double)b1, t), bc2 = 1.0 - pow((double)b2, t);
    float step_size = (float)((double)lr / bc1), bc2s = (float)sqrt(bc2);
    float omb1 = (float)(1.0 - (double)b1), omb2 = (float)(1.0 - (double)b2);
    cl_uint un = (cl_uint)n;
    CLX_ARG(k, 0, p); CLX_ARG(k, 1, g); CLX_ARG(k, 2, m); CLX_ARG(k, 3, v); CLX_ARG(k, 4, step_size);
    CLX_ARG(k, 5, bc2s); CLX_ARG(k, 6, b1); CLX_ARG(k, 7, omb1); CLX_ARG(k, 8, b2); CLX_ARG(k, 9, omb2);
    CLX_ARG(k, 10, eps); CLX_ARG(k, 11, un);
    clx_run1(c, k, n, OPS_WG);
}
