/* lpips.c - see lpips.h: the trunk tables, the weights file, and the host side of
 * kernels/lpips.cl (one pass of the trunk over the image pair as a batch of two). */
#define _POSIX_C_SOURCE 200809L
#include "lpips.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../train/safetensors.h"
#include "../util/util.h"
#include "metrics.h"

#define STR_(x) #x
#define STR(x) STR_(x)
#define CONV_OCT 8 /* output channels per work-item in conv2d_relu (float8) */
/* Fixed work-group sizes: PoCL compiles a work-group function per local size, so letting
 * it choose (NULL) would compile anew for every layer shape. The conv's dimension 2 (the
 * image and output-channel group, N * OC / 8) is always a multiple of 8. */
static const size_t k_local2d[3] = {16, 4, 1}, k_local_conv[3] = {1, 1, 8};

// --- the two trunks ---------------------------------------------------------------------

#define CONV(f, i, o, k, s, p) {LP_CONV, f, i, o, k, s, p, -1}
#define POOL(k, s) {LP_POOL, -1, 0, 0, k, s, 0, -1}
#define TAP(t) {LP_TAP, -1, 0, 0, 0, 0, 0, t}

/* torchvision alexnet().features[0..11] (relu1..relu5) */
static const LpipsOp alex_ops[] = {
    CONV(0, 3, 64, 11, 4, 2), TAP(0), POOL(3, 2),
    CONV(3, 64, 192, 5, 1, 2), TAP(1), POOL(3, 2),
    CONV(6, 192, 384, 3, 1, 1), TAP(2),
    CONV(8, 384, 256, 3, 1, 1), TAP(3),
    CONV(10, 256, 256, 3, 1, 1), TAP(4),
};
/* torchvision vgg16().features[0..29] (relu1_2, relu2_2, relu3_3, relu4_3, relu5_3) */
static const LpipsOp vgg_ops[] = {
    CONV(0, 3, 64, 3, 1, 1), CONV(2, 64, 64, 3, 1, 1), TAP(0), POOL(2, 2),
    CONV(5, 64, 128, 3, 1, 1), CONV(7, 128, 128, 3, 1, 1), TAP(1), POOL(2, 2),
    CONV(10, 128, 256, 3, 1, 1), CONV(12, 256, 256, 3, 1, 1), CONV(14, 256, 256, 3, 1, 1), TAP(2), POOL(2, 2),
    CONV(17, 256, 512, 3, 1, 1), CONV(19, 512, 512, 3, 1, 1), CONV(21, 512, 512, 3, 1, 1), TAP(3), POOL(2, 2),
    CONV(24, 512, 512, 3, 1, 1), CONV(26, 512, 512, 3, 1, 1), CONV(28, 512, 512, 3, 1, 1), TAP(4),
};
static const int alex_taps[LPIPS_TAPS] = {64, 192, 384, 256, 256};
static const int vgg_taps[LPIPS_TAPS] = {64, 128, 256, 512, 512};

const LpipsOp *lpips_ops(int net, int *nops) {
    if (net == LPIPS_ALEX) { *nops = (int)(sizeof alex_ops / sizeof alex_ops[0]); return alex_ops; }
    *nops = (int)(sizeof vgg_ops / sizeof vgg_ops[0]);
    return vgg_ops;
}
const int *lpips_tap_channels(int net) { return net == LPIPS_ALEX ? alex_taps : vgg_taps; }
const char *lpips_net_name(int net) { return net == LPIPS_ALEX ? "alex" : "vgg"; }
int lpips_net_parse(const char *s) {
    if (!strcmp(s, "alex")) return LPIPS_ALEX;
    if (!strcmp(s, "vgg")) return LPIPS_VGG;
    return -1;
}

int lpips_out_side(int n, int k, int stride, int pad) {
    int span = n + 2 * pad - k;
    return span < 0 ? 0 : span / stride + 1;
}

/* Side of every tap for an input side n (0 where the net does not fit). */
static int trunk_fits(int net, int n) {
    int nops;
    const LpipsOp *ops = lpips_ops(net, &nops);
    for (int i = 0; i < nops; i++) {
        if (ops[i].kind == LP_CONV) n = lpips_out_side(n, ops[i].k, ops[i].stride, ops[i].pad);
        else if (ops[i].kind == LP_POOL) n = lpips_out_side(n, ops[i].k, ops[i].stride, 0);
        if (n <= 0) return 0;
    }
    return 1;
}

int lpips_min_side(int net) {
    int n = 1;
    while (!trunk_fits(net, n)) n++;
    return n;
}

// --- weights -------------------------------------------------------------------------------

const char *lpips_tensor_name(char *buf, size_t n, int feat, const char *part) {
    snprintf(buf, n, "features.%d.%s", feat, part);
    return buf;
}
const char *lpips_lin_name(char *buf, size_t n, int tap) {
    snprintf(buf, n, "lin%d.model.1.weight", tap);
    return buf;
}

static void shape_text(char *buf, size_t n, const int64_t *shape, int ndim) {
    size_t k = (size_t)snprintf(buf, n, "[");
    for (int i = 0; i < ndim && k < n; i++) k += (size_t)snprintf(buf + k, n - k, "%s%lld", i ? ", " : "", (long long)shape[i]);
    if (k < n) snprintf(buf + k, n - k, "]");
}

/* Looks up a tensor and checks its shape against want[0..ndim). */
static const float *get_checked(const St *st, const char *path, const char *name, int net, int ndim, const int64_t *want) {
    const int64_t *shape;
    int nd;
    const float *p = st_get(st, name, &shape, &nd);
    if (!p) {
        cn_err(CN_EINPUT, "%s: tensor %s: missing (not an LPIPS %s weights file; make one with tools/lpips_weights.py --net %s)",
               path, name, lpips_net_name(net), lpips_net_name(net));
        return NULL;
    }
    int ok = nd == ndim;
    for (int i = 0; ok && i < nd; i++) ok = shape[i] == want[i];
    if (!ok) {
        char got[96], exp[96];
        shape_text(got, sizeof got, shape, nd);
        shape_text(exp, sizeof exp, want, ndim);
        cn_err(CN_EINPUT, "%s: tensor %s: shape %s, but LPIPS %s needs %s", path, name, got, lpips_net_name(net), exp);
        return NULL;
    }
    return p;
}

/* The net a file holds: its "net" metadata, else the names present. */
static int file_net(const St *st, const char *path) {
    const char *m = st_meta(st, "net");
    if (m) {
        int net = lpips_net_parse(m);
        if (net < 0) cn_err(CN_EINPUT, "%s: metadata net: '%s' (expected alex or vgg)", path, m);
        return net;
    }
    if (st_get(st, "features.28.weight", NULL, NULL)) return LPIPS_VGG;
    if (st_get(st, "features.10.weight", NULL, NULL)) return LPIPS_ALEX;
    cn_err(CN_EINPUT, "%s: no features.*.weight tensors: not an LPIPS weights file (make one with tools/lpips_weights.py)", path);
    return -1;
}

int lpips_weights_load(LpipsWeights *lw, const char *path, int net) {
    memset(lw, 0, sizeof *lw);
    St *st = st_open(path);
    if (!st) return CN_EINPUT;
    int fnet = file_net(st, path);
    if (fnet < 0) { st_close(st); return CN_EINPUT; }
    if (net >= 0 && fnet != net) {
        st_close(st);
        return cn_err(CN_EINPUT, "%s: holds LPIPS %s weights, but --lpips-net is %s", path, lpips_net_name(fnet), lpips_net_name(net));
    }
    lw->net = fnet;
    lw->st = st;
    snprintf(lw->path, sizeof lw->path, "%s", path);
    int nops;
    const LpipsOp *ops = lpips_ops(fnet, &nops);
    char name[64];
    for (int i = 0; i < nops; i++) {
        const LpipsOp *o = &ops[i];
        if (o->kind == LP_CONV) {
            int64_t ws[4] = {o->oc, o->ic, o->k, o->k}, bs[1] = {o->oc};
            lw->w[lw->nconv] = get_checked(st, path, lpips_tensor_name(name, sizeof name, o->feat, "weight"), fnet, 4, ws);
            if (!lw->w[lw->nconv]) goto bad;
            lw->b[lw->nconv] = get_checked(st, path, lpips_tensor_name(name, sizeof name, o->feat, "bias"), fnet, 1, bs);
            if (!lw->b[lw->nconv]) goto bad;
            lw->nconv++;
        } else if (o->kind == LP_TAP) {
            int64_t ls[4] = {1, lpips_tap_channels(fnet)[o->tap], 1, 1};
            lw->lin[o->tap] = get_checked(st, path, lpips_lin_name(name, sizeof name, o->tap), fnet, 4, ls);
            if (!lw->lin[o->tap]) goto bad;
        }
    }
    return 0;
bad:
    lpips_weights_free(lw);
    return CN_EINPUT;
}

void lpips_weights_free(LpipsWeights *lw) {
    if (lw->st) st_close((St *)lw->st);
    memset(lw, 0, sizeof *lw);
}

const char *lpips_find_weights(int net, char *buf, size_t n, char *why, size_t whyn) {
    const char *env = getenv(LPIPS_ENV), *home = getenv("HOME"), *name = lpips_net_name(net);
    char cands[3][1024];
    int nc = 0;
    if (env && *env) snprintf(cands[nc++], sizeof cands[0], "%s", env);
    if (home && *home) snprintf(cands[nc++], sizeof cands[0], "%s/.cache/clnerf/lpips_%s.safetensors", home, name);
    snprintf(cands[nc++], sizeof cands[0], "/usr/share/clnerf/lpips_%s.safetensors", name);
    for (int i = 0; i < nc; i++)
        if (cn_file_exists(cands[i]) && !cn_is_dir(cands[i])) {
            snprintf(buf, n, "%s", cands[i]);
            return buf;
        }
    size_t k = (size_t)snprintf(why, whyn, "no LPIPS %s weights file: looked at $%s%s%s", name, LPIPS_ENV,
                                env && *env ? "=" : " (unset)", env && *env ? env : "");
    for (int i = env && *env ? 1 : 0; i < nc && k < whyn; i++) k += (size_t)snprintf(why + k, whyn - k, ", %s", cands[i]);
    if (k < whyn)
        snprintf(why + k, whyn - k, "; make one with tools/lpips_weights.py --net %s, or pass --lpips-weights FILE", name);
    return NULL;
}

// --- device set-up ---------------------------------------------------------------------------

const char *lpips_conv_opts(char *buf, size_t n, int k, int s, int px) {
    snprintf(buf, n, "-DCONV_K=%d -DCONV_S=%d -DCONV_PX=%d -DMETRICS_WG=" STR(METRICS_WG) " -DMETRICS_GROUPS=" STR(METRICS_GROUPS),
             k, s, px);
    return buf;
}

int lpips_conv_px(int ow) { return ow >= 8 ? 8 : ow >= 3 ? 4 : 1; }

void lpips_conv_geometry(int ih, int iw, int k, int s, int p, int px, int *oh, int *ow, int *ph, int *pw) {
    *oh = lpips_out_side(ih, k, s, p);
    *ow = lpips_out_side(iw, k, s, p);
    *ph = ih + 2 * p;
    int tiles = (*ow + px - 1) / px, need = (tiles * px - 1) * s + k;
    *pw = iw + 2 * p > need ? iw + 2 * p : need;
}

void lpips_repack_conv(const float *w, int oc, int ic, int k, float *out) {
    size_t r = (size_t)ic * k * k;
    for (int o = 0; o < oc; o++)
        for (size_t i = 0; i < r; i++) out[i * oc + o] = w[(size_t)o * r + i];
}

void lpips_init(Lpips *l, Clx *c, const LpipsWeights *lw) {
    memset(l, 0, sizeof *l);
    l->c = c;
    l->net = lw->net;
    l->ops = lpips_ops(lw->net, &l->nops);
    char opts[256];
    int ci = 0;
    for (int i = 0; i < l->nops; i++) {
        const LpipsOp *o = &l->ops[i];
        if (o->kind == LP_TAP) {
            int ch = lpips_tap_channels(l->net)[o->tap];
            l->lin[o->tap] = clx_alloc_copy(c, lw->lin[o->tap], (size_t)ch * sizeof(float));
        }
        if (o->kind != LP_CONV) continue;
        CN_ASSERT(o->oc % CONV_OCT == 0);
        /* the work-item's 8 output channels adjacent */
        size_t n = (size_t)o->oc * o->ic * o->k * o->k;
        float *t = cn_malloc(n * sizeof *t);
        lpips_repack_conv(lw->w[ci], o->oc, o->ic, o->k, t);
        l->wt[ci] = clx_alloc_copy(c, t, n * sizeof *t);
        free(t);
        l->bias[ci] = clx_alloc_copy(c, lw->b[ci], (size_t)o->oc * sizeof(float));
        ci++;
    }
    lpips_conv_opts(opts, sizeof opts, 3, 1, 8);
    l->k_pool = clx_kernel(c, "lpips.cl", "maxpool", opts);
    l->k_pad = clx_kernel(c, "lpips.cl", "pad_input", opts);
    l->k_prep = clx_kernel(c, "lpips.cl", "lpips_prep", opts);
    l->k_tap = clx_kernel(c, "lpips.cl", "lpips_tap", opts);
    l->k_sum = clx_kernel(c, "metrics.cl", "sum_partial", "-DMETRICS_WG=" STR(METRICS_WG) " -DMETRICS_GROUPS=" STR(METRICS_GROUPS));
    l->partial = clx_alloc(c, (size_t)LPIPS_TAPS * METRICS_GROUPS * sizeof(float));
}

static void free_acts(Lpips *l) {
    clx_free(l->c, l->in);
    clx_free(l->c, l->map);
    clx_free(l->c, l->pad);
    for (int i = 0; i < 2; i++) clx_free(l->c, l->act[i]);
    l->in = l->map = l->pad = l->act[0] = l->act[1] = NULL;
    l->w = l->h = 0;
}

void lpips_free(Lpips *l) {
    if (!l->c) return;
    free_acts(l);
    for (int i = 0; i < LPIPS_MAXCONV; i++) { clx_free(l->c, l->wt[i]); clx_free(l->c, l->bias[i]); }
    for (int i = 0; i < LPIPS_TAPS; i++) clx_free(l->c, l->lin[i]);
    clx_free(l->c, l->partial);
    memset(l, 0, sizeof *l);
}

/* Activation buffers for a w x h pair: the largest (2, C, H, W) of any layer, and the
 * largest padded convolution input. */
static void ensure_acts(Lpips *l, int w, int h) {
    if (l->w == w && l->h == h) return;
    free_acts(l);
    size_t cap = (size_t)2 * 3 * w * h, mapcap = 1, padcap = 1;
    int cw = w, chh = h, ch = 3;
    for (int i = 0; i < l->nops; i++) {
        const LpipsOp *o = &l->ops[i];
        if (o->kind == LP_CONV) {
            int oh, ow, ph, pw;
            int px = lpips_conv_px(lpips_out_side(cw, o->k, o->stride, o->pad));
            lpips_conv_geometry(chh, cw, o->k, o->stride, o->pad, px, &oh, &ow, &ph, &pw);
            if ((size_t)2 * ch * ph * pw > padcap) padcap = (size_t)2 * ch * ph * pw;
            cw = ow; chh = oh; ch = o->oc;
            if ((size_t)2 * ch * cw * chh > cap) cap = (size_t)2 * ch * cw * chh;
            if ((size_t)cw * chh > mapcap) mapcap = (size_t)cw * chh;
        } else if (o->kind == LP_POOL) {
            cw = lpips_out_side(cw, o->k, o->stride, 0);
            chh = lpips_out_side(chh, o->k, o->stride, 0);
        }
    }
    l->in = clx_alloc(l->c, (size_t)2 * 3 * w * h * sizeof(float));
    for (int i = 0; i < 2; i++) l->act[i] = clx_alloc(l->c, cap * sizeof(float));
    l->pad = clx_alloc(l->c, padcap * sizeof(float));
    l->map = clx_alloc(l->c, mapcap * sizeof(float));
    l->actcap = cap;
    l->w = w;
    l->h = h;
}

// --- one distance --------------------------------------------------------------------------------

/* in (2, ic, ih, iw) -> out (2, oc, oh, ow) through the padded copy l->pad; the pixel tile
 * (a build option) fits the output width. */
static void run_conv(Lpips *l, int ci, const LpipsOp *o, cl_mem in, cl_mem out, int ih, int iw, int *oh, int *ow) {
    int ph, pw, px = lpips_conv_px(lpips_out_side(iw, o->k, o->stride, o->pad));
    lpips_conv_geometry(ih, iw, o->k, o->stride, o->pad, px, oh, ow, &ph, &pw);
    cl_kernel kp = l->k_pad;
    CLX_ARG(kp, 0, in); CLX_ARG(kp, 1, l->pad); CLX_ARG(kp, 2, ih); CLX_ARG(kp, 3, iw);
    CLX_ARG(kp, 4, ph); CLX_ARG(kp, 5, pw); CLX_ARG(kp, 6, o->pad);
    size_t gp[3] = {(size_t)pw, (size_t)ph, (size_t)2 * o->ic};
    clx_run(l->c, kp, 3, gp, k_local2d);
    char opts[160];
    cl_kernel k = clx_kernel(l->c, "lpips.cl", "conv2d_relu", lpips_conv_opts(opts, sizeof opts, o->k, o->stride, px));
    CLX_ARG(k, 0, l->pad); CLX_ARG(k, 1, l->wt[ci]); CLX_ARG(k, 2, l->bias[ci]); CLX_ARG(k, 3, out);
    CLX_ARG(k, 4, o->ic); CLX_ARG(k, 5, ph); CLX_ARG(k, 6, pw); CLX_ARG(k, 7, o->oc);
    CLX_ARG(k, 8, *oh); CLX_ARG(k, 9, *ow);
    size_t g[3] = {(size_t)(*ow + px - 1) / px, (size_t)*oh, (size_t)2 * o->oc / CONV_OCT};
    clx_run(l->c, k, 3, g, k_local_conv);
}

static void run_pool(Lpips *l, const LpipsOp *o, cl_mem in, cl_mem out, int ch, int ih, int iw, int oh, int ow) {
    cl_kernel k = l->k_pool;
    CLX_ARG(k, 0, in); CLX_ARG(k, 1, out); CLX_ARG(k, 2, ih); CLX_ARG(k, 3, iw);
    CLX_ARG(k, 4, oh); CLX_ARG(k, 5, ow); CLX_ARG(k, 6, o->k); CLX_ARG(k, 7, o->stride);
    size_t g[3] = {(size_t)ow, (size_t)oh, (size_t)2 * ch};
    clx_run(l->c, k, 3, g, k_local2d);
}

/* map = per-pixel tap distance of the pair in f (2, ch, h*w); partial[t] its sum. */
static void run_tap(Lpips *l, int t, cl_mem f, int ch, int hw) {
    cl_kernel k = l->k_tap;
    CLX_ARG(k, 0, f); CLX_ARG(k, 1, l->lin[t]); CLX_ARG(k, 2, ch); CLX_ARG(k, 3, hw); CLX_ARG(k, 4, l->map);
    clx_run1(l->c, k, (size_t)hw, 64);
    cl_uint off = 0, n = (cl_uint)hw, poff = (cl_uint)(t * METRICS_GROUPS);
    cl_kernel s = l->k_sum;
    CLX_ARG(s, 0, l->map); CLX_ARG(s, 1, off); CLX_ARG(s, 2, n); CLX_ARG(s, 3, l->partial); CLX_ARG(s, 4, poff);
    size_t g[2] = {METRICS_GROUPS * METRICS_WG, 1}, lo[2] = {METRICS_WG, 1};
    clx_run(l->c, s, 2, g, lo);
}

int lpips_distance(Lpips *l, const float *a, const float *b, int w, int h, double *dist, double taps[LPIPS_TAPS]) {
    int ms = lpips_min_side(l->net);
    if (w < ms || h < ms)
        return cn_err(CN_EINPUT, "image is %dx%d: LPIPS %s needs at least %dx%d pixels", w, h, lpips_net_name(l->net), ms, ms);
    ensure_acts(l, w, h);
    size_t n = (size_t)w * h * 3;
    float *pair = cn_malloc(2 * n * sizeof *pair); /* one write: the pair as a batch (2, h, w, 3) */
    memcpy(pair, a, n * sizeof *pair);
    memcpy(pair + n, b, n * sizeof *pair);
    clx_write(l->c, l->in, pair, 2 * n * sizeof *pair);
    free(pair);
    CLX_ARG(l->k_prep, 0, l->in); CLX_ARG(l->k_prep, 1, l->act[0]); CLX_ARG(l->k_prep, 2, w); CLX_ARG(l->k_prep, 3, h);
    size_t g[3] = {(size_t)w, (size_t)h, 2};
    clx_run(l->c, l->k_prep, 3, g, k_local2d);
    int cur = 0, ch = 3, ih = h, iw = w, ci = 0, hw[LPIPS_TAPS] = {0};
    for (int i = 0; i < l->nops; i++) {
        const LpipsOp *o = &l->ops[i];
        int nxt = 1 - cur;
        if (o->kind == LP_CONV) {
            int oh, ow;
            run_conv(l, ci++, o, l->act[cur], l->act[nxt], ih, iw, &oh, &ow);
            ih = oh; iw = ow; ch = o->oc; cur = nxt;
        } else if (o->kind == LP_POOL) {
            int oh = lpips_out_side(ih, o->k, o->stride, 0), ow = lpips_out_side(iw, o->k, o->stride, 0);
            run_pool(l, o, l->act[cur], l->act[nxt], ch, ih, iw, oh, ow);
            ih = oh; iw = ow; cur = nxt;
        } else {
            run_tap(l, o->tap, l->act[cur], ch, ih * iw);
            hw[o->tap] = ih * iw;
        }
    }
    float p[LPIPS_TAPS * METRICS_GROUPS];
    clx_read(l->c, l->partial, p, sizeof p);
    double d = 0;
    for (int t = 0; t < LPIPS_TAPS; t++) {
        double s = 0;
        for (int j = 0; j < METRICS_GROUPS; j++) s += p[t * METRICS_GROUPS + j];
        double v = s / hw[t];
        if (taps) taps[t] = v;
        d += v;
    }
    *dist = d;
    return 0;
}
