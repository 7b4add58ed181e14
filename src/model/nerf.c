/* nerf.c - the vanilla NeRF model (nerf-pytorch run_nerf_helpers.py NeRF):
 * positional encoding, a D x W ReLU trunk with the input concatenated after every
 * layer listed in `skips`, sigma / feature / view-branch / rgb heads (or one
 * output_linear without view directions), coarse + fine networks, hierarchical
 * sampling and volume rendering. Every per-sample operation runs in kernels; this
 * file lays out the parameters (nerf-pytorch's tensor names and shapes) and
 * orchestrates forward, backward and Adam per chunk of rays.
 *
 * Chunking: a step's N_rand rays are processed in chunks of `chunk_rays` rays so
 * that chunk_rays * (N_samples + N_importance) <= netchunk samples are alive at
 * once. The loss is a mean over all rays, so per-chunk gradients scaled by
 * R_chunk / R accumulate (in a fixed order) into exactly the full-batch gradient. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"
#include "mlp.h"
#include "model.h"
#include "ops.h"

#define MAXD 16

// ----------------------------------------------------------------------------
// parameter layout

typedef struct Layer {
    int k1, k2, out;   /* input = [k1 | k2] (k2 = 0: no concatenation) */
    size_t w, b;       /* offsets in floats */
    int relu;
} Layer;

typedef struct Net {
    int D, W, in_ch, in_views, use_viewdirs;
    int skip_after[MAXD]; /* 1: the input is concatenated to layer i's output */
    Layer pts[MAXD];
    Layer alpha, feature, views, rgb, output;
} Net;

typedef struct Acts {
    int Nmax;
    cl_mem xenc, venc, H[MAXD], sigma, feat, hv, rgbraw, out4;
    cl_mem dA, dB, dsigma, dfeat, dhv, drgb, dout4;
} Acts;

typedef struct Nerf {
    Net net[2];     /* 0: coarse (network_fn), 1: fine (network_fine) */
    Acts act[2];
    int nnets;
    int Sc, NI, Sf; /* coarse samples, importance samples, fine samples per ray */
    int chunk_rays;
    /* per-chunk ray buffers */
    cl_mem o, d, vd, near, far, target;
    cl_mem zc, wc, zf, wf;
    cl_mem rgb[2], dep[2], acc[2], disp[2], drgb[2];
    cl_mem partial;
} Nerf;

static void add_tensor(Model *m, int *cap, const char *prefix, const char *name, int ndim, int s0, int s1,
                       size_t *off) {
    if (m->ntensors == *cap) {
        *cap = *cap ? 2 * *cap : 64;
        m->tensors = cn_realloc(m->tensors, (size_t)*cap * sizeof *m->tensors);
    }
    ModelTensor *t = &m->tensors[m->ntensors++];
    memset(t, 0, sizeof *t);
    snprintf(t->name, sizeof t->name, "%s.%s", prefix, name);
    t->ndim = ndim;
    t->shape[0] = s0;
    t->shape[1] = s1;
    t->n = (size_t)s0 * (ndim > 1 ? (size_t)s1 : 1);
    t->off = *off;
    *off += t->n;
}

static void add_linear(Model *m, int *cap, const char *prefix, const char *name, Layer *L, int k1, int k2, int out,
                       int relu, size_t *off) {
    char n[96];
    L->k1 = k1; L->k2 = k2; L->out = out; L->relu = relu;
    snprintf(n, sizeof n, "%s.weight", name);
    L->w = *off;
    add_tensor(m, cap, prefix, n, 2, out, k1 + k2, off);
    snprintf(n, sizeof n, "%s.bias", name);
    L->b = *off;
    add_tensor(m, cap, prefix, n, 1, out, 0, off);
}

/* nerf-pytorch: pts_linears[0] = Linear(input_ch, W); pts_linears[i+1] takes W + input_ch
 * when i in skips (the concatenation cat([input_pts, h]) follows layer i). */
static void layout_net(Model *m, int *cap, Net *n, const char *prefix, int D, int W, const IntList *skips,
                       int in_ch, int in_views, int use_viewdirs, size_t *off) {
    memset(n, 0, sizeof *n);
    n->D = D; n->W = W; n->in_ch = in_ch; n->in_views = in_views; n->use_viewdirs = use_viewdirs;
    for (int i = 0; i < skips->n; i++) n->skip_after[skips->v[i]] = 1;
    char name[64];
    for (int i = 0; i < D; i++) {
        snprintf(name, sizeof name, "pts_linears.%d", i);
        if (i == 0) add_linear(m, cap, prefix, name, &n->pts[i], in_ch, 0, W, 1, off);
        else if (n->skip_after[i - 1]) add_linear(m, cap, prefix, name, &n->pts[i], in_ch, W, W, 1, off);
        else add_linear(m, cap, prefix, name, &n->pts[i], W, 0, W, 1, off);
    }
    if (use_viewdirs) {
        add_linear(m, cap, prefix, "views_linears.0", &n->views, W, in_views, W / 2, 1, off);
        add_linear(m, cap, prefix, "feature_linear", &n->feature, W, 0, W, 0, off);
        add_linear(m, cap, prefix, "alpha_linear", &n->alpha, W, 0, 1, 0, off);
        add_linear(m, cap, prefix, "rgb_linear", &n->rgb, W / 2, 0, 3, 0, off);
    } else {
        add_linear(m, cap, prefix, "output_linear", &n->output, W, 0, 4, 0, off);
    }
}

/* PyTorch nn.Linear default init: weight and bias U(-1/sqrt(in), 1/sqrt(in))
 * (kaiming_uniform with a = sqrt(5)), from the counter RNG: stream = tensor index. */
static void init_params(Model *m, uint32_t seed) {
    float *h = cn_malloc(m->nparams * sizeof(float));
    for (int t = 0; t < m->ntensors; t++) {
        const ModelTensor *T = &m->tensors[t];
        /* fan_in: a weight's second dim; a bias's fan_in is its weight's (the tensor before). */
        int fan_in = T->ndim == 2 ? T->shape[1] : m->tensors[t - 1].shape[1];
        float bound = 1.0f / sqrtf((float)fan_in);
        for (size_t i = 0; i < T->n; i++)
            h[T->off + i] = bound * (2.0f * cn_rng_uniform(seed, 1000u + (uint32_t)t, (uint32_t)i) - 1.0f);
    }
    clx_write(m->c, m->params, h, m->nparams * sizeof(float));
    free(h);
}

// ----------------------------------------------------------------------------
// activations

static cl_mem alloc_f(Clx *c, size_t n) { return clx_alloc(c, n * sizeof(float)); }

static void acts_alloc(Clx *c, Acts *a, const Net *n, int Nmax, int training) {
    memset(a, 0, sizeof *a);
    a->Nmax = Nmax;
    size_t N = (size_t)Nmax;
    a->xenc = alloc_f(c, N * n->in_ch);
    for (int i = 0; i < n->D; i++) a->H[i] = alloc_f(c, N * n->W);
    if (n->use_viewdirs) {
        a->venc = alloc_f(c, N * n->in_views);
        a->sigma = alloc_f(c, N);
        a->feat = alloc_f(c, N * n->W);
        a->hv = alloc_f(c, N * (n->W / 2));
        a->rgbraw = alloc_f(c, N * 3);
    } else {
        a->out4 = alloc_f(c, N * 4);
    }
    if (!training) return;
    a->dA = alloc_f(c, N * n->W);
    a->dB = alloc_f(c, N * n->W);
    if (n->use_viewdirs) {
        a->dsigma = alloc_f(c, N);
        a->dfeat = alloc_f(c, N * n->W);
        a->dhv = alloc_f(c, N * (n->W / 2));
        a->drgb = alloc_f(c, N * 3);
    } else {
        a->dout4 = alloc_f(c, N * 4);
    }
}

static void acts_free(Clx *c, Acts *a) {
    cl_mem *all[] = {&a->xenc, &a->venc, &a->sigma, &a->feat, &a->hv, &a->rgbraw, &a->out4,
                     &a->dA, &a->dB, &a->dsigma, &a->dfeat, &a->dhv, &a->drgb, &a->dout4};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) { clx_free(c, *all[i]); *all[i] = NULL; }
    for (int i = 0; i < MAXD; i++) { clx_free(c, a->H[i]); a->H[i] = NULL; }
}

// ----------------------------------------------------------------------------
// network forward / backward over N samples whose encodings are in a->xenc/venc

static MlpIn layer_in(const Net *n, const Acts *a, int i) {
    MlpIn in;
    memset(&in, 0, sizeof in);
    if (i == 0) {
        in.x1 = dp(a->xenc, 0); in.k1 = n->in_ch; in.ld1 = n->in_ch;
    } else if (n->skip_after[i - 1]) {
        in.x1 = dp(a->xenc, 0); in.k1 = n->in_ch; in.ld1 = n->in_ch;
        in.x2 = dp(a->H[i - 1], 0); in.k2 = n->W; in.ld2 = n->W;
    } else {
        in.x1 = dp(a->H[i - 1], 0); in.k1 = n->W; in.ld1 = n->W;
    }
    return in;
}

static MlpIn single_in(cl_mem x, int k) {
    MlpIn in;
    memset(&in, 0, sizeof in);
    in.x1 = dp(x, 0); in.k1 = k; in.ld1 = k;
    return in;
}

static RenderBufs net_outputs(const Net *n, const Acts *a, int grad) {
    RenderBufs r;
    if (n->use_viewdirs) {
        r.sigma = dp(grad ? a->dsigma : a->sigma, 0); r.ld_sigma = 1;
        r.rgb = dp(grad ? a->drgb : a->rgbraw, 0); r.ld_rgb = 3;
    } else { /* output_linear: [rgb(3), sigma(1)] per sample, as nerf-pytorch's raw */
        cl_mem b = grad ? a->dout4 : a->out4;
        r.sigma = dp(b, 3); r.ld_sigma = 4;
        r.rgb = dp(b, 0); r.ld_rgb = 4;
    }
    return r;
}

static void net_forward(Model *m, const Net *n, Acts *a, int N) {
    Clx *c = m->c;
    cl_mem P = m->params;
    for (int i = 0; i < n->D; i++) {
        const Layer *L = &n->pts[i];
        mlp_fwd(c, N, layer_in(n, a, i), dp(P, L->w), dp(P, L->b), L->out, dp(a->H[i], 0), L->out, 1);
    }
    cl_mem h = a->H[n->D - 1];
    if (n->use_viewdirs) {
        mlp_fwd(c, N, single_in(h, n->W), dp(P, n->alpha.w), dp(P, n->alpha.b), 1, dp(a->sigma, 0), 1, 0);
        mlp_fwd(c, N, single_in(h, n->W), dp(P, n->feature.w), dp(P, n->feature.b), n->W, dp(a->feat, 0), n->W, 0);
        MlpIn vin;
        memset(&vin, 0, sizeof vin);
        vin.x1 = dp(a->feat, 0); vin.k1 = n->W; vin.ld1 = n->W;
        vin.x2 = dp(a->venc, 0); vin.k2 = n->in_views; vin.ld2 = n->in_views;
        mlp_fwd(c, N, vin, dp(P, n->views.w), dp(P, n->views.b), n->W / 2, dp(a->hv, 0), n->W / 2, 1);
        mlp_fwd(c, N, single_in(a->hv, n->W / 2), dp(P, n->rgb.w), dp(P, n->rgb.b), 3, dp(a->rgbraw, 0), 3, 0);
    } else {
        mlp_fwd(c, N, single_in(h, n->W), dp(P, n->output.w), dp(P, n->output.b), 4, dp(a->out4, 0), 4, 0);
    }
}

/* Given the render backward's gradients (a->dsigma/drgb or a->dout4), accumulates
 * every weight and bias gradient of the network into m->grads. */
static void net_backward(Model *m, const Net *n, Acts *a, int N) {
    Clx *c = m->c;
    cl_mem P = m->params, G = m->grads;
    int W = n->W, W2 = n->W / 2;
    cl_mem h = a->H[n->D - 1];
    cl_mem dh = a->dA, dnext = a->dB;
    if (n->use_viewdirs) {
        /* rgb_linear (linear): dW, db; dhv = drgb W */
        mlp_bwd_weights(c, N, dp(a->drgb, 0), 3, dp_null(), 3, single_in(a->hv, W2), dp(G, n->rgb.w), dp(G, n->rgb.b), 1);
        mlp_bwd_data(c, N, dp(a->drgb, 0), 3, dp_null(), 3, dp(P, n->rgb.w), W2, 0, dp(a->dhv, 0), W2, dp_null(), 0, 0);
        /* views_linears.0 (ReLU) on [feat | venc]: dfeat = dZ W[:, :W] */
        MlpIn vin;
        memset(&vin, 0, sizeof vin);
        vin.x1 = dp(a->feat, 0); vin.k1 = W; vin.ld1 = W;
        vin.x2 = dp(a->venc, 0); vin.k2 = n->in_views; vin.ld2 = n->in_views;
        mlp_bwd_weights(c, N, dp(a->dhv, 0), W2, dp(a->hv, 0), W2, vin, dp(G, n->views.w), dp(G, n->views.b), 1);
        mlp_bwd_data(c, N, dp(a->dhv, 0), W2, dp(a->hv, 0), W2, dp(P, n->views.w), W, n->in_views, dp(a->dfeat, 0), W,
                     dp_null(), 0, 0);
        /* feature_linear and alpha_linear both read h: dh = dfeat Wf + dsigma Wa */
        mlp_bwd_weights(c, N, dp(a->dfeat, 0), W, dp_null(), W, single_in(h, W), dp(G, n->feature.w), dp(G, n->feature.b), 1);
        mlp_bwd_data(c, N, dp(a->dfeat, 0), W, dp_null(), W, dp(P, n->feature.w), W, 0, dp(dh, 0), W, dp_null(), 0, 0);
        mlp_bwd_weights(c, N, dp(a->dsigma, 0), 1, dp_null(), 1, single_in(h, W), dp(G, n->alpha.w), dp(G, n->alpha.b), 1);
        mlp_bwd_data(c, N, dp(a->dsigma, 0), 1, dp_null(), 1, dp(P, n->alpha.w), W, 0, dp(dh, 0), W, dp_null(), 0, 1);
    } else {
        mlp_bwd_weights(c, N, dp(a->dout4, 0), 4, dp_null(), 4, single_in(h, W), dp(G, n->output.w), dp(G, n->output.b), 1);
        mlp_bwd_data(c, N, dp(a->dout4, 0), 4, dp_null(), 4, dp(P, n->output.w), W, 0, dp(dh, 0), W, dp_null(), 0, 0);
    }
    for (int i = n->D - 1; i >= 0; i--) {
        const Layer *L = &n->pts[i];
        MlpIn in = layer_in(n, a, i);
        mlp_bwd_weights(c, N, dp(dh, 0), W, dp(a->H[i], 0), W, in, dp(G, L->w), dp(G, L->b), 1);
        if (i == 0) break;
        if (in.x2.buf) /* [xenc | H[i-1]]: only the H part carries gradient */
            mlp_bwd_data(c, N, dp(dh, 0), W, dp(a->H[i], 0), W, dp(P, L->w), in.k1, in.k2, dp_null(), 0, dp(dnext, 0), W, 0);
        else
            mlp_bwd_data(c, N, dp(dh, 0), W, dp(a->H[i], 0), W, dp(P, L->w), in.k1, 0, dp(dnext, 0), W, dp_null(), 0, 0);
        cl_mem t = dh; dh = dnext; dnext = t;
    }
}

static double net_flops(const Net *n, double N) {
    double f = 0;
    for (int i = 0; i < n->D; i++) f += mlp_flops(N, n->pts[i].k1 + n->pts[i].k2, n->pts[i].out);
    if (n->use_viewdirs)
        f += mlp_flops(N, n->W, 1) + mlp_flops(N, n->W, n->W) + mlp_flops(N, n->W + n->in_views, n->W / 2) +
             mlp_flops(N, n->W / 2, 3);
    else
        f += mlp_flops(N, n->W, 4);
    return f;
}

// ----------------------------------------------------------------------------
// a chunk of rays: coarse pass, importance sampling, fine pass

typedef struct Pass {
    int train;
    cl_uint seed, step;
    float noise;
} Pass;

static void encode(Model *m, const Net *n, Acts *a, int R, int S, cl_mem z) {
    Nerf *nf = m->impl;
    const NerfConfig *cfg = &m->cfg;
    op_encode_points(m->c, R, S, nf->o, nf->d, z, cfg->multires, 1, dp(a->xenc, 0), n->in_ch);
    if (n->use_viewdirs) op_encode_dirs(m->c, R, S, nf->vd, cfg->multires_views, 1, dp(a->venc, 0), n->in_views);
}

/* Forward of one chunk of R rays already in nf->o/d/vd/near/far. */
static void chunk_forward(Model *m, int R, const Pass *p) {
    Nerf *nf = m->impl;
    const NerfConfig *cfg = &m->cfg;
    Clx *c = m->c;
    cl_uint st = p->step * OPS_NSTREAM;
    int perturb = p->train && cfg->perturb > 0;
    op_sample_stratified(c, R, nf->Sc, nf->near, nf->far, cfg->lindisp, perturb, p->seed, st + RNG_PERTURB, nf->zc);
    const Net *n0 = &nf->net[0];
    encode(m, n0, &nf->act[0], R, nf->Sc, nf->zc);
    net_forward(m, n0, &nf->act[0], R * nf->Sc);
    op_render_fwd(c, R, nf->Sc, net_outputs(n0, &nf->act[0], 0), nf->zc, nf->d, p->train ? p->noise : 0.0f, p->seed,
                  st + RNG_NOISE_C, cfg->white_bkgd, nf->rgb[0], nf->dep[0], nf->acc[0], nf->disp[0], nf->wc);
    if (nf->NI <= 0) return;
    op_sample_pdf_merge(c, R, nf->Sc, nf->zc, nf->wc, nf->NI, !perturb, p->seed, st + RNG_PDF, NULL, nf->zf);
    const Net *n1 = &nf->net[nf->nnets - 1];
    Acts *a1 = &nf->act[1];
    encode(m, n1, a1, R, nf->Sf, nf->zf);
    net_forward(m, n1, a1, R * nf->Sf);
    op_render_fwd(c, R, nf->Sf, net_outputs(n1, a1, 0), nf->zf, nf->d, p->train ? p->noise : 0.0f, p->seed,
                  st + RNG_NOISE_F, cfg->white_bkgd, nf->rgb[1], nf->dep[1], nf->acc[1], nf->disp[1], nf->wf);
}

/* Slices rays [r0, r0+R) of the batch into the chunk buffers. */
static void load_chunk(Model *m, const RayBatch *b, int r0, int R) {
    Nerf *nf = m->impl;
    Clx *c = m->c;
    size_t f = sizeof(float);
    clx_copy_region(c, nf->o, 0, b->o, (size_t)r0 * 3 * f, (size_t)R * 3 * f);
    clx_copy_region(c, nf->d, 0, b->d, (size_t)r0 * 3 * f, (size_t)R * 3 * f);
    clx_copy_region(c, nf->vd, 0, b->vd, (size_t)r0 * 3 * f, (size_t)R * 3 * f);
    clx_copy_region(c, nf->near, 0, b->near, (size_t)r0 * f, (size_t)R * f);
    clx_copy_region(c, nf->far, 0, b->far, (size_t)r0 * f, (size_t)R * f);
    if (b->target) clx_copy_region(c, nf->target, 0, b->target, (size_t)r0 * 3 * f, (size_t)R * 3 * f);
}

static void nerf_update(Model *m, double lr) {
    const NerfConfig *cfg = &m->cfg;
    model_train_bufs(m);
    m->adam_t++;
    op_adam(m->c, m->nparams, m->params, m->grads, m->adam_m, m->adam_v, (float)lr, (float)cfg->adam_beta1,
            (float)cfg->adam_beta2, (float)cfg->adam_eps, m->adam_t);
}

static int nerf_train_step(Model *m, const RayBatch *b, int step, double lr, StepStats *stats) {
    Nerf *nf = m->impl;
    model_train_bufs(m);
    const NerfConfig *cfg = &m->cfg;
    Clx *c = m->c;
    Pass p = {1, (cl_uint)cfg->seed, (cl_uint)step, (float)cfg->raw_noise_std};
    double loss = 0, mse_f = 0, mse_c = 0;
    int fine = nf->NI > 0;
    for (int r0 = 0; r0 < b->R; r0 += nf->chunk_rays) {
        int R = b->R - r0 < nf->chunk_rays ? b->R - r0 : nf->chunk_rays;
        float scale = (float)R / (float)(m->shard_total > 0 ? m->shard_total : b->R);
        /* each chunk draws its own random numbers: fold the chunk index (in the whole
         * step's batch, which a data-parallel rank holds a share of) into the seed */
        p.seed = cn_hash32((cl_uint)cfg->seed ^ (0x85ebca6bU * (cl_uint)((m->shard_base + r0) / nf->chunk_rays + 1)));
        load_chunk(m, b, r0, R);
        chunk_forward(m, R, &p);
        cl_uint st = p.step * OPS_NSTREAM;
        /* coarse loss always; fine loss when there is a fine network (loss = coarse + fine) */
        float lc = op_mse(c, R, nf->rgb[0], nf->target, nf->drgb[0], scale, nf->partial);
        mse_c += lc * scale;
        loss += lc * scale;
        if (fine) {
            float lf = op_mse(c, R, nf->rgb[1], nf->target, nf->drgb[1], scale, nf->partial);
            mse_f += lf * scale;
            loss += lf * scale;
            const Net *n1 = &nf->net[nf->nnets - 1];
            Acts *a1 = &nf->act[1];
            op_render_bwd(c, R, nf->Sf, net_outputs(n1, a1, 0), nf->zf, nf->d, p.noise, p.seed, st + RNG_NOISE_F,
                          cfg->white_bkgd, nf->rgb[1], nf->drgb[1], net_outputs(n1, a1, 1));
            /* shared weights when N_importance > 0 but netdepth_fine = 0 are not nerf-pytorch's layout */
            net_backward(m, n1, a1, R * nf->Sf);
        }
        const Net *n0 = &nf->net[0];
        op_render_bwd(c, R, nf->Sc, net_outputs(n0, &nf->act[0], 0), nf->zc, nf->d, p.noise, p.seed, st + RNG_NOISE_C,
                      cfg->white_bkgd, nf->rgb[0], nf->drgb[0], net_outputs(n0, &nf->act[0], 1));
        net_backward(m, n0, &nf->act[0], R * nf->Sc);
    }
    if (!isfinite(loss)) {
        stats->loss = (float)loss;
        return cn_err(CN_ERUNTIME, "the loss became %s at step %d (lower lrate, or check the data)",
                      isnan(loss) ? "NaN" : "infinite", step);
    }
    if (!m->skip_update) nerf_update(m, lr);
    stats->loss = (float)loss;
    stats->mse = (float)(fine ? mse_f : mse_c);
    stats->mse0 = (float)mse_c;
    double Nc = (double)b->R * nf->Sc, Nf = (double)b->R * nf->Sf;
    stats->flops = 3.0 * (net_flops(&nf->net[0], Nc) + (fine ? net_flops(&nf->net[nf->nnets - 1], Nf) : 0));
    stats->samples = (long)(Nc + (fine ? Nf : 0));
    return 0;
}

static void nerf_render(Model *m, const RayBatch *b, RenderOut *out) {
    Nerf *nf = m->impl;
    Clx *c = m->c;
    Pass p = {0, (cl_uint)m->cfg.seed, 0, 0.0f};
    size_t f = sizeof(float);
    int fine = nf->NI > 0;
    for (int r0 = 0; r0 < b->R; r0 += nf->chunk_rays) {
        int R = b->R - r0 < nf->chunk_rays ? b->R - r0 : nf->chunk_rays;
        load_chunk(m, b, r0, R);
        chunk_forward(m, R, &p);
        int k = fine ? 1 : 0;
        size_t o1 = (size_t)r0 * f, o3 = (size_t)r0 * 3 * f;
        if (out->rgb) clx_copy_region(c, out->rgb, o3, nf->rgb[k], 0, (size_t)R * 3 * f);
        if (out->depth) clx_copy_region(c, out->depth, o1, nf->dep[k], 0, (size_t)R * f);
        if (out->acc) clx_copy_region(c, out->acc, o1, nf->acc[k], 0, (size_t)R * f);
        if (out->disp) clx_copy_region(c, out->disp, o1, nf->disp[k], 0, (size_t)R * f);
        if (out->rgb0) clx_copy_region(c, out->rgb0, o3, nf->rgb[0], 0, (size_t)R * 3 * f);
        if (out->depth0) clx_copy_region(c, out->depth0, o1, nf->dep[0], 0, (size_t)R * f);
        if (out->acc0) clx_copy_region(c, out->acc0, o1, nf->acc[0], 0, (size_t)R * f);
        if (out->disp0) clx_copy_region(c, out->disp0, o1, nf->disp[0], 0, (size_t)R * f);
    }
}

static void nerf_destroy(Model *m) {
    Nerf *nf = m->impl;
    if (!nf) return;
    Clx *c = m->c;
    for (int i = 0; i < 2; i++) acts_free(c, &nf->act[i]);
    cl_mem *all[] = {&nf->o, &nf->d, &nf->vd, &nf->near, &nf->far, &nf->target, &nf->zc, &nf->wc, &nf->zf,
                     &nf->wf, &nf->partial};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++) clx_free(c, *all[i]);
    for (int i = 0; i < 2; i++) {
        clx_free(c, nf->rgb[i]); clx_free(c, nf->dep[i]); clx_free(c, nf->acc[i]);
        clx_free(c, nf->disp[i]); clx_free(c, nf->drgb[i]);
    }
    free(nf);
    m->impl = NULL;
}

// ----------------------------------------------------------------------------
// construction

Model *nerf_model_create(Clx *c, const NerfConfig *cfg, const Scene *s) {
    (void)s;
    if (cfg->netdepth < 1 || cfg->netdepth > MAXD)
        return cn_err(CN_EINPUT, "config: netdepth: %d is outside [1, %d]", cfg->netdepth, MAXD), NULL;
    if (cfg->N_importance > 0 && (cfg->netdepth_fine < 1 || cfg->netdepth_fine > MAXD))
        return cn_err(CN_EINPUT, "config: netdepth_fine: %d is outside [1, %d]", cfg->netdepth_fine, MAXD), NULL;
    for (int i = 0; i < cfg->skips.n; i++) {
        int k = cfg->skips.v[i];
        if (k < 0 || k >= cfg->netdepth - 1 || (cfg->N_importance > 0 && k >= cfg->netdepth_fine - 1))
            return cn_err(CN_EINPUT, "config: skips: layer %d is beyond the network depth (netdepth %d, netdepth_fine %d)",
                          k, cfg->netdepth, cfg->netdepth_fine), NULL;
    }
    if (cfg->N_samples < 2) return cn_err(CN_EINPUT, "config: N_samples: needs at least 2, got %d", cfg->N_samples), NULL;
    if (cfg->use_viewdirs && (cfg->netwidth % 2 || cfg->netwidth_fine % 2))
        return cn_err(CN_EINPUT, "config: netwidth: must be even with use_viewdirs (the view branch is W/2)"), NULL;

    Model *m = cn_calloc(1, sizeof *m);
    Nerf *nf = cn_calloc(1, sizeof *nf);
    m->type = "nerf";
    m->render_rays = 4096;
    m->c = c;
    m->cfg = *cfg;
    m->impl = nf;
    m->train_step = nerf_train_step;
    m->render = nerf_render;
    m->destroy = nerf_destroy;

    int in_ch = enc_width(cfg->multires, 1), in_views = cfg->use_viewdirs ? enc_width(cfg->multires_views, 1) : 0;
    int cap = 0;
    size_t off = 0;
    layout_net(m, &cap, &nf->net[0], "network_fn", cfg->netdepth, cfg->netwidth, &cfg->skips, in_ch, in_views,
               cfg->use_viewdirs, &off);
    nf->nnets = 1;
    nf->Sc = cfg->N_samples;
    nf->NI = cfg->N_importance;
    nf->Sf = nf->Sc + nf->NI;
    if (nf->NI > 0) {
        layout_net(m, &cap, &nf->net[1], "network_fine", cfg->netdepth_fine, cfg->netwidth_fine, &cfg->skips, in_ch,
                   in_views, cfg->use_viewdirs, &off);
        nf->nnets = 2;
    }
    m->nparams = off;
    model_alloc_params(m);
    init_params(m, (uint32_t)cfg->seed);

    /* chunk of rays: at most netchunk samples of the widest pass alive at once */
    int per_ray = nf->NI > 0 ? nf->Sf : nf->Sc;
    int chunk = cfg->netchunk / per_ray;
    if (chunk < 1) chunk = 1;
    if (chunk > cfg->N_rand && cfg->N_rand > 0) chunk = cfg->N_rand;
    if (chunk > cfg->chunk) chunk = cfg->chunk;
    nf->chunk_rays = chunk;
    m->shard_unit = chunk;
    m->update = nerf_update;
    size_t R = (size_t)chunk;
    acts_alloc(c, &nf->act[0], &nf->net[0], chunk * nf->Sc, 1);
    if (nf->NI > 0) acts_alloc(c, &nf->act[1], &nf->net[1], chunk * nf->Sf, 1);
    nf->o = alloc_f(c, R * 3); nf->d = alloc_f(c, R * 3); nf->vd = alloc_f(c, R * 3);
    nf->near = alloc_f(c, R); nf->far = alloc_f(c, R); nf->target = alloc_f(c, R * 3);
    nf->zc = alloc_f(c, R * nf->Sc); nf->wc = alloc_f(c, R * nf->Sc);
    nf->zf = alloc_f(c, R * nf->Sf); nf->wf = alloc_f(c, R * nf->Sf);
    for (int i = 0; i < 2; i++) {
        nf->rgb[i] = alloc_f(c, R * 3); nf->dep[i] = alloc_f(c, R); nf->acc[i] = alloc_f(c, R);
        nf->disp[i] = alloc_f(c, R); nf->drgb[i] = alloc_f(c, R * 3);
    }
    nf->partial = alloc_f(c, 4096);
    return m;
}
