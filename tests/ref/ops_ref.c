/* ops_ref.c - plain-C references of the per-sample kernels (see ops_ref.h). */
#include "ops_ref.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "util/util.h"

// ----------------------------------------------------------------------------
// helpers

float ref_lin01(int i, int n) {
    if (n < 2) return 0.0f;
    float step = 1.0f / (float)(n - 1);
    return (i < n / 2) ? step * (float)i : 1.0f - step * (float)(n - 1 - i);
}

float ref_normal(uint32_t seed, uint32_t stream, uint32_t n) {
    float u1 = cn_rng_uniform(seed, stream, 2u * n), u2 = cn_rng_uniform(seed, stream, 2u * n + 1u);
    return sqrtf(-2.0f * logf(1.0f - u1)) * cosf(6.2831853f * u2);
}

double ref_normal_d(uint32_t seed, uint32_t stream, uint32_t n) {
    double u1 = cn_rng_uniform(seed, stream, 2u * n), u2 = cn_rng_uniform(seed, stream, 2u * n + 1u);
    return sqrt(-2.0 * log(1.0 - u1)) * cos(6.2831853 * u2);
}

static int cmp_float(const void *a, const void *b) {
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

static float sigmoidf_(float x) { return 1.0f / (1.0f + expf(-x)); }

// ----------------------------------------------------------------------------
// sample.cl

void ref_sample_stratified(int R, int S, const float *near, const float *far, int lindisp, int perturb,
                           uint32_t seed, uint32_t stream, float *z) {
    float *zl = malloc((size_t)S * sizeof *zl);
    for (int r = 0; r < R; r++) {
        for (int s = 0; s < S; s++) {
            float t = ref_lin01(s, S);
            zl[s] = lindisp ? 1.0f / (1.0f / near[r] * (1.0f - t) + 1.0f / far[r] * t)
                            : near[r] * (1.0f - t) + far[r] * t;
        }
        for (int s = 0; s < S; s++) {
            float v = zl[s];
            if (perturb) {
                /* mids = .5*(z[1:] + z[:-1]); upper = [mids, z[-1]]; lower = [z[0], mids] */
                float upper = s + 1 < S ? 0.5f * (zl[s + 1] + zl[s]) : zl[S - 1];
                float lower = s > 0 ? 0.5f * (zl[s] + zl[s - 1]) : zl[0];
                v = lower + (upper - lower) * cn_rng_uniform(seed, stream, (uint32_t)(r * S + s));
            }
            z[(size_t)r * S + s] = v;
        }
    }
    free(zl);
}

/* torch.searchsorted(cdf, u, right=True): the first index with cdf[i] > u. */
static int searchsorted_right(const float *cdf, int n, float u) {
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (cdf[mid] <= u) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

void ref_sample_pdf_merge(int R, int S, const float *z, const float *w, int NI, int det, uint32_t seed,
                          uint32_t stream, float *z_new, float *z_all) {
    int len = S - 1;
    float *bins = malloc((size_t)len * sizeof *bins), *cdf = malloc((size_t)len * sizeof *cdf);
    float *pdf = malloc((size_t)(len > 1 ? len - 1 : 1) * sizeof *pdf), *smp = malloc((size_t)NI * sizeof *smp);
    for (int r = 0; r < R; r++) {
        const float *zr = z + (size_t)r * S, *wr = w + (size_t)r * S;
        for (int q = 0; q < len; q++) bins[q] = 0.5f * (zr[q + 1] + zr[q]);
        /* weights = weights[..., 1:-1] + 1e-5; pdf = weights / sum; cdf = [0, cumsum(pdf)] */
        float sum = 0.0f;
        for (int p = 0; p < len - 1; p++) {
            pdf[p] = wr[p + 1] + 1e-5f;
            sum += pdf[p];
        }
        for (int p = 0; p < len - 1; p++) pdf[p] = pdf[p] / sum;
        cdf[0] = 0.0f;
        for (int q = 1; q < len; q++) cdf[q] = cdf[q - 1] + pdf[q - 1];
        for (int j = 0; j < NI; j++) {
            float u = det ? ref_lin01(j, NI) : cn_rng_uniform(seed, stream, (uint32_t)(r * NI + j));
            int inds = searchsorted_right(cdf, len, u);
            int below = inds - 1 > 0 ? inds - 1 : 0, above = inds < len - 1 ? inds : len - 1;
            float denom = cdf[above] - cdf[below];
            if (denom < 1e-5f) denom = 1.0f;
            float t = (u - cdf[below]) / denom;
            smp[j] = bins[below] + t * (bins[above] - bins[below]);
        }
        float *out = z_all + (size_t)r * (S + NI);
        memcpy(out, zr, (size_t)S * sizeof *out);
        memcpy(out + S, smp, (size_t)NI * sizeof *out);
        qsort(out, (size_t)(S + NI), sizeof *out, cmp_float);
        if (z_new) {
            qsort(smp, (size_t)NI, sizeof *smp, cmp_float);
            memcpy(z_new + (size_t)r * NI, smp, (size_t)NI * sizeof *smp);
        }
    }
    free(bins); free(cdf); free(pdf); free(smp);
}

// ----------------------------------------------------------------------------
// encode.cl

/* Embedder: [x, sin(x*2^0), cos(x*2^0), ..., sin(x*2^(L-1)), cos(x*2^(L-1))] */
static void embed(const float x[3], int L, int inc, float *out) {
    int j = 0;
    if (inc)
        for (int c = 0; c < 3; c++) out[j++] = x[c];
    for (int l = 0; l < L; l++) {
        float f = ldexpf(1.0f, l);
        for (int c = 0; c < 3; c++) out[j++] = sinf(x[c] * f);
        for (int c = 0; c < 3; c++) out[j++] = cosf(x[c] * f);
    }
}

void ref_encode_points(int R, int S, const float *o, const float *d, const float *z, int L, int inc, float *out,
                       int ld) {
    for (int r = 0; r < R; r++)
        for (int s = 0; s < S; s++) {
            size_t n = (size_t)r * S + s;
            float x[3];
            for (int c = 0; c < 3; c++) x[c] = o[3 * r + c] + d[3 * r + c] * z[n];
            embed(x, L, inc, out + n * ld);
        }
}

void ref_encode_dirs(int R, int S, const float *vd, int L, int inc, float *out, int ld) {
    for (int r = 0; r < R; r++)
        for (int s = 0; s < S; s++) embed(vd + 3 * r, L, inc, out + ((size_t)r * S + s) * ld);
}

// ----------------------------------------------------------------------------
// render.cl

static float norm3f(const float *d) { return sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]); }

void ref_render_fwd(int R, int S, const float *sig, int lds, const float *cl, int ldc, const float *z,
                    const float *d, float noise_std, uint32_t seed, uint32_t stream, int white, float *rgb,
                    float *depth, float *acc, float *disp, float *weights) {
    for (int r = 0; r < R; r++) {
        float dn = norm3f(d + 3 * r), T = 1.0f, c[3] = {0, 0, 0}, dep = 0.0f, ac = 0.0f;
        for (int s = 0; s < S; s++) {
            size_t n = (size_t)r * S + s;
            float dist = (s + 1 < S ? z[n + 1] - z[n] : 1e10f) * dn;
            float sg = sig[n * lds];
            if (noise_std > 0.0f) sg += ref_normal(seed, stream, (uint32_t)n) * noise_std;
            float alpha = 1.0f - expf(-(fmaxf(sg, 0.0f) * dist));
            float wt = alpha * T; /* alpha * cumprod([1, 1 - alpha + 1e-10])[:-1] */
            T = T * (1.0f - alpha + 1e-10f);
            for (int k = 0; k < 3; k++) c[k] += wt * sigmoidf_(cl[n * ldc + k]);
            dep += wt * z[n];
            ac += wt;
            weights[n] = wt;
        }
        for (int k = 0; k < 3; k++) rgb[3 * r + k] = white ? c[k] + (1.0f - ac) : c[k];
        depth[r] = dep;
        acc[r] = ac;
        float q = dep / ac;
        disp[r] = 1.0f / (q > 1e-10f ? q : 1e-10f);
    }
}

void ref_render_bwd(int R, int S, const float *sig, int lds, const float *cl, int ldc, const float *z,
                    const float *d, float noise_std, uint32_t seed, uint32_t stream, int white, const float *drgb,
                    float *dsig, int ldds, float *dcl, int lddc) {
    float *T = malloc((size_t)S * sizeof *T), *al = malloc((size_t)S * sizeof *al);
    float *e = malloc((size_t)S * sizeof *e), *dadsig = malloc((size_t)S * sizeof *dadsig);
    for (int r = 0; r < R; r++) {
        const float *g = drgb + 3 * r;
        float dn = norm3f(d + 3 * r), Tc = 1.0f, gw = white ? g[0] + g[1] + g[2] : 0.0f;
        for (int s = 0; s < S; s++) {
            size_t n = (size_t)r * S + s;
            float dist = (s + 1 < S ? z[n + 1] - z[n] : 1e10f) * dn;
            float sg = sig[n * lds];
            if (noise_std > 0.0f) sg += ref_normal(seed, stream, (uint32_t)n) * noise_std;
            float ex = expf(-(fmaxf(sg, 0.0f) * dist));
            al[s] = 1.0f - ex;
            T[s] = Tc;
            dadsig[s] = sg > 0.0f ? ex * dist : 0.0f; /* relu'(0) = 0 as torch */
            float wt = al[s] * Tc;
            e[s] = -gw;
            for (int k = 0; k < 3; k++) {
                float ck = sigmoidf_(cl[n * ldc + k]);
                e[s] += g[k] * ck;
                dcl[n * lddc + k] = wt * g[k] * ck * (1.0f - ck);
            }
            Tc = Tc * (1.0f - al[s] + 1e-10f);
        }
        float Ssuf = 0.0f;
        for (int s = S - 1; s >= 0; s--) {
            size_t n = (size_t)r * S + s;
            dsig[n * ldds] = T[s] * (e[s] - Ssuf) * dadsig[s];
            Ssuf = e[s] * al[s] + (1.0f - al[s] + 1e-10f) * Ssuf;
        }
    }
    free(T); free(al); free(e); free(dadsig);
}

void ref_render_ray_d(int S, const double *sig, const double *cl, const double *z, const double *d, double noise_std,
                      uint32_t seed, uint32_t stream, uint32_t n0, int white, double *rgb) {
    double dn = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), T = 1.0, ac = 0.0;
    rgb[0] = rgb[1] = rgb[2] = 0.0;
    for (int s = 0; s < S; s++) {
        double dist = (s + 1 < S ? z[s + 1] - z[s] : 1e10) * dn;
        double sg = sig[s];
        if (noise_std > 0.0) sg += ref_normal_d(seed, stream, n0 + (uint32_t)s) * noise_std;
        double alpha = 1.0 - exp(-(fmax(sg, 0.0) * dist));
        double wt = alpha * T;
        T *= 1.0 - alpha + 1e-10;
        for (int k = 0; k < 3; k++) rgb[k] += wt / (1.0 + exp(-cl[3 * s + k]));
        ac += wt;
    }
    if (white)
        for (int k = 0; k < 3; k++) rgb[k] += 1.0 - ac;
}

// ----------------------------------------------------------------------------
// loss.cl

double ref_mse(size_t n, const float *pred, const float *target, float *dpred, float scale) {
    float gscale = (float)(2.0 * (double)scale / (double)n);
    double s = 0.0;
    for (size_t i = 0; i < n; i++) {
        float e = pred[i] - target[i];
        s += (double)e * e;
        if (dpred) dpred[i] = gscale * e;
    }
    return n ? s / (double)n : 0.0;
}

// ----------------------------------------------------------------------------
// adam.cl

void ref_adam(size_t n, float *p, float *g, float *m, float *v, float lr, float b1, float b2, float eps, int t) {
    /* torch.optim.Adam (_single_tensor_adam, no weight decay / amsgrad) */
    double bc1 = 1.0 - pow((double)b1, t), bc2 = 1.0 - pow((double)b2, t);
    float step_size = (float)((double)lr / bc1), bc2s = (float)sqrt(bc2);
    float omb1 = (float)(1.0 - (double)b1), omb2 = (float)(1.0 - (double)b2);
    for (size_t i = 0; i < n; i++) {
        m[i] = m[i] * b1 + omb1 * g[i];            /* exp_avg.mul_(b1).add_(grad, alpha=1-b1) */
        v[i] = v[i] * b2 + omb2 * g[i] * g[i];     /* exp_avg_sq.mul_(b2).addcmul_(g, g, value=1-b2) */
        float den = sqrtf(v[i]) / bc2s + eps;      /* (exp_avg_sq.sqrt() / sqrt(bc2)).add_(eps) */
        p[i] = p[i] + (-step_size) * (m[i] / den); /* param.addcdiv_(exp_avg, denom, value=-step_size) */
        g[i] = 0.0f;
    }
}

// ----------------------------------------------------------------------------
// the PyTorch fixture

int ref_fixture(const char *name, float *out, size_t n) {
    const char *path = "tests/fixtures/ops_torch.txt";
    size_t len = 0;
    char *text = cn_read_file(path, &len);
    if (!text) {
        fprintf(stderr, "ref_fixture: cannot read %s (run the tests from the repository root)\n", path);
        return -1;
    }
    int rc = -1;
    size_t nl = strlen(name);
    for (char *line = text; line && *line; line = strchr(line, '\n') ? strchr(line, '\n') + 1 : NULL) {
        if (strncmp(line, name, nl) != 0 || line[nl] != ' ') continue;
        char *p = line + nl, *end;
        unsigned long cnt = strtoul(p, &end, 10);
        if (cnt != n) {
            fprintf(stderr, "ref_fixture: %s: %s has %lu values, expected %zu\n", path, name, cnt, n);
            break;
        }
        p = end;
        size_t i = 0;
        for (; i < n; i++) {
            out[i] = strtof(p, &end);
            if (end == p) break;
            p = end;
        }
        if (i == n) rc = 0;
        else fprintf(stderr, "ref_fixture: %s: %s: value %zu is not a number\n", path, name, i);
        break;
    }
    if (rc && !strstr(text, name)) fprintf(stderr, "ref_fixture: %s: no array '%s'\n", path, name);
    free(text);
    return rc;
}
