/* metrics_ref.c - see metrics_ref.h. Straight from the definitions, in double. */
#include "metrics_ref.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eval/metrics.h"
#include "train/safetensors.h"
#include "util/util.h"

// --- metrics.cl -----------------------------------------------------------------------

double ref_sqdiff_sum(const float *a, const float *b, size_t n) {
    double s = 0;
    for (size_t i = 0; i < n; i++) {
        double d = (double)a[i] - b[i];
        s += d * d;
    }
    return s;
}

void ref_ssim_map(const float *a, const float *b, int w, int h, double *out) {
    double g[SSIM_WIN];
    metrics_gauss_taps(g);
    const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
    int wv = w - SSIM_WIN + 1, hv = h - SSIM_WIN + 1;
    for (int y = 0; y < hv; y++)
        for (int x = 0; x < wv; x++) {
            double ma = 0, mb = 0, saa = 0, sbb = 0, sab = 0;
            for (int ky = 0; ky < SSIM_WIN; ky++)
                for (int kx = 0; kx < SSIM_WIN; kx++) {
                    double wt = g[ky] * g[kx];
                    ma += wt * a[(y + ky) * w + x + kx];
                    mb += wt * b[(y + ky) * w + x + kx];
                }
            for (int ky = 0; ky < SSIM_WIN; ky++)
                for (int kx = 0; kx < SSIM_WIN; kx++) {
                    double wt = g[ky] * g[kx];
                    double da = a[(y + ky) * w + x + kx] - ma, db = b[(y + ky) * w + x + kx] - mb;
                    saa += wt * da * da;
                    sbb += wt * db * db;
                    sab += wt * da * db;
                }
            out[y * wv + x] = ((2 * ma * mb + c1) * (2 * sab + c2)) / ((ma * ma + mb * mb + c1) * (saa + sbb + c2));
        }
}

double ref_ssim(const float *a, const float *b, int w, int h, int ch, double *ch_out) {
    int wv = w - SSIM_WIN + 1, hv = h - SSIM_WIN + 1;
    float *pa = malloc((size_t)w * h * sizeof *pa), *pb = malloc((size_t)w * h * sizeof *pb);
    double *map = malloc((size_t)wv * hv * sizeof *map), mean = 0;
    for (int c = 0; c < ch; c++) {
        for (int i = 0; i < w * h; i++) { pa[i] = a[(size_t)i * ch + c]; pb[i] = b[(size_t)i * ch + c]; }
        ref_ssim_map(pa, pb, w, h, map);
        double s = 0;
        for (int i = 0; i < wv * hv; i++) s += map[i];
        s /= (double)wv * hv;
        if (ch_out) ch_out[c] = s;
        mean += s;
    }
    free(pa); free(pb); free(map);
    return mean / ch;
}

// --- lpips.cl -------------------------------------------------------------------------

void ref_lpips_prep(const float *x, int w, int h, float *out) {
    const float shift[3] = {-0.030f, -0.088f, -0.188f}, scale[3] = {0.458f, 0.448f, 0.450f};
    for (int c = 0; c < 3; c++)
        for (int i = 0; i < w * h; i++) out[(size_t)c * w * h + i] = (2.0f * x[(size_t)i * 3 + c] - 1.0f - shift[c]) / scale[c];
}

void ref_conv2d_relu(const float *in, int ic, int ih, int iw, const float *w, const float *b, int oc, int k,
                     int s, int p, float *out, int oh, int ow) {
    for (int o = 0; o < oc; o++)
        for (int y = 0; y < oh; y++)
            for (int x = 0; x < ow; x++) {
                double acc = b[o];
                for (int i = 0; i < ic; i++)
                    for (int ky = 0; ky < k; ky++) {
                        int iy = y * s - p + ky;
                        if (iy < 0 || iy >= ih) continue;
                        for (int kx = 0; kx < k; kx++) {
                            int ix = x * s - p + kx;
                            if (ix < 0 || ix >= iw) continue;
                            acc += (double)w[(((size_t)o * ic + i) * k + ky) * k + kx] * in[((size_t)i * ih + iy) * iw + ix];
                        }
                    }
                out[((size_t)o * oh + y) * ow + x] = acc > 0 ? (float)acc : 0.0f;
            }
}

void ref_maxpool(const float *in, int c, int ih, int iw, int k, int s, float *out, int oh, int ow) {
    for (int z = 0; z < c; z++)
        for (int y = 0; y < oh; y++)
            for (int x = 0; x < ow; x++) {
                float m = -INFINITY;
                for (int ky = 0; ky < k; ky++)
                    for (int kx = 0; kx < k; kx++) {
                        float v = in[((size_t)z * ih + y * s + ky) * iw + x * s + kx];
                        if (v > m) m = v;
                    }
                out[((size_t)z * oh + y) * ow + x] = m;
            }
}

void ref_lpips_tap(const float *f0, const float *f1, int c, int hw, const float *lin, double *d) {
    for (int p = 0; p < hw; p++) {
        double s0 = 0, s1 = 0;
        for (int i = 0; i < c; i++) {
            s0 += (double)f0[(size_t)i * hw + p] * f0[(size_t)i * hw + p];
            s1 += (double)f1[(size_t)i * hw + p] * f1[(size_t)i * hw + p];
        }
        double n0 = sqrt(s0) + 1e-10, n1 = sqrt(s1) + 1e-10, s = 0;
        for (int i = 0; i < c; i++) {
            double t = f0[(size_t)i * hw + p] / n0 - f1[(size_t)i * hw + p] / n1;
            s += lin[i] * t * t;
        }
        d[p] = s;
    }
}

/* The five tap activations of one image: taps[t] (C_t, th[t], tw[t]), malloc'd. */
static void ref_trunk(const LpipsWeights *lw, const float *x, int w, int h, float *taps[LPIPS_TAPS], int *th, int *tw) {
    int nops, ci = 0, ch = 3, ih = h, iw = w;
    const LpipsOp *ops = lpips_ops(lw->net, &nops);
    float *cur = malloc((size_t)3 * w * h * sizeof *cur);
    ref_lpips_prep(x, w, h, cur);
    for (int i = 0; i < nops; i++) {
        const LpipsOp *o = &ops[i];
        if (o->kind == LP_TAP) {
            size_t n = (size_t)ch * ih * iw * sizeof(float);
            taps[o->tap] = malloc(n);
            memcpy(taps[o->tap], cur, n);
            th[o->tap] = ih; tw[o->tap] = iw;
            continue;
        }
        int pad = o->kind == LP_CONV ? o->pad : 0;
        int oh = lpips_out_side(ih, o->k, o->stride, pad), ow = lpips_out_side(iw, o->k, o->stride, pad);
        int och = o->kind == LP_CONV ? o->oc : ch;
        float *nxt = malloc((size_t)och * oh * ow * sizeof *nxt);
        if (o->kind == LP_CONV) {
            ref_conv2d_relu(cur, ch, ih, iw, lw->w[ci], lw->b[ci], o->oc, o->k, o->stride, o->pad, nxt, oh, ow);
            ci++;
        } else {
            ref_maxpool(cur, ch, ih, iw, o->k, o->stride, nxt, oh, ow);
        }
        free(cur);
        cur = nxt; ch = och; ih = oh; iw = ow;
    }
    free(cur);
}

double ref_lpips(const LpipsWeights *lw, const float *a, const float *b, int w, int h, double *taps) {
    float *ta[LPIPS_TAPS], *tb[LPIPS_TAPS];
    int th[LPIPS_TAPS], tw[LPIPS_TAPS];
    ref_trunk(lw, a, w, h, ta, th, tw);
    ref_trunk(lw, b, w, h, tb, th, tw);
    double total = 0;
    for (int t = 0; t < LPIPS_TAPS; t++) {
        int hw = th[t] * tw[t], c = lpips_tap_channels(lw->net)[t];
        double *d = malloc((size_t)hw * sizeof *d), s = 0;
        ref_lpips_tap(ta[t], tb[t], c, hw, lw->lin[t], d);
        for (int p = 0; p < hw; p++) s += d[p];
        s /= hw;
        if (taps) taps[t] = s;
        total += s;
        free(d); free(ta[t]); free(tb[t]);
    }
    return total;
}

// --- weights for the tests ---------------------------------------------------------------

void ref_lpips_random_conv(uint32_t seed, int feat, int ic, int oc, int k, float *w, float *b) {
    float bound = (float)sqrt(6.0 / ((double)ic * k * k));
    size_t n = (size_t)oc * ic * k * k;
    for (size_t i = 0; i < n; i++) w[i] = (2.0f * cn_rng_uniform(seed, 2u * (uint32_t)feat, (uint32_t)i) - 1.0f) * bound;
    for (int i = 0; i < oc; i++) b[i] = (2.0f * cn_rng_uniform(seed, 2u * (uint32_t)feat + 1u, (uint32_t)i) - 1.0f) * 0.1f;
}

int ref_read_lin_txt(const char *path, int net, float *lin[LPIPS_TAPS]) {
    FILE *f = fopen(path, "r");
    if (!f) { fprintf(stderr, "%s: cannot open\n", path); return -1; }
    for (int t = 0; t < LPIPS_TAPS; t++) lin[t] = NULL;
    char name[64];
    int rc = 0;
    for (int t = 0; t < LPIPS_TAPS && rc == 0; t++) {
        int c = lpips_tap_channels(net)[t];
        char want[64];
        lpips_lin_name(want, sizeof want, t);
        if (fscanf(f, "%63s", name) != 1 || strcmp(name, want)) { fprintf(stderr, "%s: expected %s\n", path, want); rc = -1; break; }
        lin[t] = malloc((size_t)c * sizeof(float));
        for (int i = 0; i < c; i++) {
            double v;
            if (fscanf(f, "%lf", &v) != 1) { fprintf(stderr, "%s: %s: too few values\n", path, want); rc = -1; break; }
            lin[t][i] = (float)v;
        }
    }
    fclose(f);
    if (rc)
        for (int t = 0; t < LPIPS_TAPS; t++) { free(lin[t]); lin[t] = NULL; }
    return rc;
}

int ref_lpips_write_random(const char *path, int net, uint32_t seed, const char *lin_txt) {
    float *lin[LPIPS_TAPS], *ws[LPIPS_MAXCONV] = {0}, *bs[LPIPS_MAXCONV] = {0};
    if (ref_read_lin_txt(lin_txt, net, lin)) return -1;
    StWriter *wr = st_writer_new();
    char names[2 * LPIPS_MAXCONV + LPIPS_TAPS][64];
    int nops, ci = 0, rc = 0, ni = 0;
    const LpipsOp *ops = lpips_ops(net, &nops);
    for (int i = 0; i < nops; i++) {
        const LpipsOp *o = &ops[i];
        if (o->kind != LP_CONV) continue;
        ws[ci] = malloc((size_t)o->oc * o->ic * o->k * o->k * sizeof(float));
        bs[ci] = malloc((size_t)o->oc * sizeof(float));
        ref_lpips_random_conv(seed, o->feat, o->ic, o->oc, o->k, ws[ci], bs[ci]);
        int64_t wsh[4] = {o->oc, o->ic, o->k, o->k}, bsh[1] = {o->oc};
        rc |= st_writer_add(wr, lpips_tensor_name(names[ni++], 64, o->feat, "weight"), 4, wsh, ws[ci]);
        rc |= st_writer_add(wr, lpips_tensor_name(names[ni++], 64, o->feat, "bias"), 1, bsh, bs[ci]);
        ci++;
    }
    for (int t = 0; t < LPIPS_TAPS; t++) {
        int64_t lsh[4] = {1, lpips_tap_channels(net)[t], 1, 1};
        rc |= st_writer_add(wr, lpips_lin_name(names[ni++], 64, t), 4, lsh, lin[t]);
    }
    char trunk[64];
    snprintf(trunk, sizeof trunk, "random seed %u", seed);
    rc |= st_writer_meta(wr, "format", "clnerf-lpips");
    rc |= st_writer_meta(wr, "net", lpips_net_name(net));
    rc |= st_writer_meta(wr, "version", "0.1");
    rc |= st_writer_meta(wr, "trunk", trunk);
    if (!rc) rc = st_write(path, wr);
    st_writer_free(wr);
    for (int i = 0; i < LPIPS_MAXCONV; i++) { free(ws[i]); free(bs[i]); }
    for (int t = 0; t < LPIPS_TAPS; t++) free(lin[t]);
    return rc ? -1 : 0;
}
