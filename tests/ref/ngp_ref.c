/* ngp_ref.c - see ngp_ref.h. */
#include "ngp_ref.h"

#include <math.h>
#include <string.h>

#include "util/util.h"

// ---------------------------------------------------------------------------
// hash grid

static float clamp01f(float v) { return fminf(fmaxf(v, 0.0f), 1.0f); }

static uint32_t corner_index(const NgpGrid *g, int l, uint32_t x, uint32_t y, uint32_t z) {
    uint32_t size = g->size[l], res = g->res[l];
    if (g->dense[l]) {
        uint32_t i = x + y * res + z * res * res;
        return i >= size ? i - size : i;
    }
    return (x ^ (y * 2654435761u) ^ (z * 805459861u)) & (size - 1u);
}

/* The 8 corners of point n at level l: entry indices and weights (float, as the kernel). */
static void corners(const NgpGrid *g, int l, int ld, const float *x01, int n, uint32_t *idx, double *w) {
    float p[3] = {clamp01f(x01[n]), clamp01f(x01[ld + n]), clamp01f(x01[2 * ld + n])};
    float f[3];
    uint32_t c[3];
    for (int a = 0; a < 3; a++) {
        float v = fmaf(p[a], g->scale[l], 0.5f), fl = floorf(v);
        f[a] = v - fl;
        c[a] = (uint32_t)(int)fl;
    }
    for (int k = 0; k < 8; k++) {
        float wk = 1.0f;
        uint32_t q[3];
        for (int a = 0; a < 3; a++) {
            if (k & (1 << a)) { wk *= f[a]; q[a] = c[a] + 1; }
            else { wk *= 1.0f - f[a]; q[a] = c[a]; }
        }
        idx[k] = g->off[l] + corner_index(g, l, q[0], q[1], q[2]);
        w[k] = wk;
    }
}

void ref_ngp_hash_fwd(const NgpGrid *g, int N, int ld, const float *x01, const double *table, double *enc) {
    size_t F = (size_t)g->F;
    for (int n = 0; n < N; n++)
        for (int l = 0; l < g->L; l++) {
            uint32_t idx[8];
            double w[8];
            corners(g, l, ld, x01, n, idx, w);
            for (size_t f = 0; f < F; f++) {
                double a = 0;
                for (int k = 0; k < 8; k++) a += w[k] * table[F * idx[k] + f];
                enc[(F * l + f) * ld + n] = a;
            }
        }
}

void ref_ngp_hash_bwd(const NgpGrid *g, int N, int ld, const float *x01, const double *denc, double *gtable) {
    size_t F = (size_t)g->F;
    for (int n = 0; n < N; n++)
        for (int l = 0; l < g->L; l++) {
            uint32_t idx[8];
            double w[8];
            corners(g, l, ld, x01, n, idx, w);
            for (size_t f = 0; f < F; f++) {
                double e = denc[(F * l + f) * ld + n];
                for (int k = 0; k < 8; k++) gtable[F * idx[k] + f] += w[k] * e;
            }
        }
}

/* The lines of 16 floats of the table's gradient that the backward of samples n < N
 * adds to: map[F*entry / 16] = 1 (the owner backward's marks for Adam). */
void ref_ngp_hash_lines(const NgpGrid *g, int N, int ld, const float *x01, unsigned char *map) {
    for (int n = 0; n < N; n++)
        for (int l = 0; l < g->L; l++) {
            uint32_t idx[8];
            double w[8];
            corners(g, l, ld, x01, n, idx, w);
            for (int k = 0; k < 8; k++) map[(size_t)g->F * idx[k] / 16] = 1;
        }
}

// ---------------------------------------------------------------------------
// spherical harmonics (tiny-cuda-nn's degree-4 table)

void ref_ngp_sh(double x, double y, double z, double *o) {
    double xy = x * y, xz = x * z, yz = y * z, x2 = x * x, y2 = y * y, z2 = z * z;
    o[0] = 0.28209479177387814;
    o[1] = -0.48860251190291987 * y;
    o[2] = 0.48860251190291987 * z;
    o[3] = -0.48860251190291987 * x;
    o[4] = 1.0925484305920792 * xy;
    o[5] = -1.0925484305920792 * yz;
    o[6] = 0.94617469575755997 * z2 - 0.31539156525251999;
    o[7] = -1.0925484305920792 * xz;
    o[8] = 0.54627421529603959 * x2 - 0.54627421529603959 * y2;
    o[9] = 0.59004358992664352 * y * (-3.0 * x2 + y2);
    o[10] = 2.8906114426405538 * xy * z;
    o[11] = 0.45704579946446572 * y * (1.0 - 5.0 * z2);
    o[12] = 0.3731763325901154 * z * (5.0 * z2 - 3.0);
    o[13] = 0.45704579946446572 * x * (1.0 - 5.0 * z2);
    o[14] = 1.4453057213202769 * z * (x2 - y2);
    o[15] = 0.59004358992664352 * x * (-x2 + 3.0 * y2);
}

// ---------------------------------------------------------------------------
// MLPs

static void dense(int M, int K, const double *W, const double *x, double *y, int relu) {
    for (int j = 0; j < M; j++) {
        double a = 0;
        for (int k = 0; k < K; k++) a += W[j * K + k] * x[k];
        y[j] = relu && a < 0 ? 0 : a;
    }
}
/* dx = W^T dy; dW += dy x^T */
static void dense_bwd(int M, int K, const double *W, const double *x, const double *dy, double *dx, double *dW) {
    if (dx)
        for (int k = 0; k < K; k++) {
            double a = 0;
            for (int j = 0; j < M; j++) a += W[j * K + k] * dy[j];
            dx[k] = a;
        }
    if (dW)
        for (int j = 0; j < M; j++)
            for (int k = 0; k < K; k++) dW[j * K + k] += dy[j] * x[k];
}

void ref_ngp_dens_fwd(int din, const double *x, const double *W0, const double *W1, double *h, double *y) {
    dense(NGP_HID, din, W0, x, h, 1);
    dense(16, NGP_HID, W1, h, y, 0);
}

void ref_ngp_dens_bwd(int din, const double *x, const double *dy, const double *h, const double *W0, const double *W1,
                  double *dh, double *dx, double *dW0, double *dW1) {
    dense_bwd(16, NGP_HID, W1, h, dy, dh, dW1);
    for (int j = 0; j < NGP_HID; j++)
        if (!(h[j] > 0)) dh[j] = 0;
    dense_bwd(NGP_HID, din, W0, x, dh, dx, dW0);
}

void ref_ngp_col_fwd(const double *x, const double *W0, const double *W1, const double *W2, double *h1, double *h2,
                 double *rgb) {
    double z[3];
    dense(NGP_HID, NGP_CIN, W0, x, h1, 1);
    dense(NGP_HID, NGP_HID, W1, h1, h2, 1);
    dense(3, NGP_HID, W2, h2, z, 0);
    for (int o = 0; o < 3; o++) rgb[o] = 1.0 / (1.0 + exp(-z[o]));
}

void ref_ngp_col_bwd(const double *x, const double *dlogit, const double *h1, const double *h2, const double *W0,
                 const double *W1, const double *W2, double *dh1, double *dh2, double *dx, double *dW0,
                 double *dW1, double *dW2) {
    dense_bwd(3, NGP_HID, W2, h2, dlogit, dh2, dW2);
    for (int j = 0; j < NGP_HID; j++)
        if (!(h2[j] > 0)) dh2[j] = 0;
    dense_bwd(NGP_HID, NGP_HID, W1, h1, dh2, dh1, dW1);
    for (int j = 0; j < NGP_HID; j++)
        if (!(h1[j] > 0)) dh1[j] = 0;
    dense_bwd(NGP_HID, NGP_CIN, W0, x, dh1, dx, dW0);
}

// ---------------------------------------------------------------------------
// marching (the kernel's float operations in the same order)

typedef struct { float u0[3], du[3], s0, s1, j, sb, kb; } MRay;

static MRay mray(const RefMarch *m, uint32_t r) {
    MRay q;
    float ro[3], rd[3], dn[3];
    for (int a = 0; a < 3; a++) { ro[a] = m->o[3 * r + a]; rd[a] = m->d[3 * r + a]; }
    float len = sqrtf(rd[0] * rd[0] + rd[1] * rd[1] + rd[2] * rd[2]);
    float smin = -INFINITY, smax = INFINITY;
    for (int a = 0; a < 3; a++) {
        dn[a] = rd[a] / len;
        float inv = 1.0f / (m->bmax[a] - m->bmin[a]);
        float ta = (m->bmin[a] - ro[a]) / dn[a], tb = (m->bmax[a] - ro[a]) / dn[a];
        float lo = fminf(ta, tb), hi = fmaxf(ta, tb);
        smin = a == 0 ? lo : fmaxf(smin, lo);
        smax = a == 0 ? hi : fminf(smax, hi);
        q.u0[a] = (ro[a] - m->bmin[a]) * inv;
        q.du[a] = dn[a] * inv;
    }
    q.s0 = m->contract ? m->near[r] * len : fmaxf(m->near[r] * len, smin);
    q.s1 = m->contract ? fmaxf(m->far[r] * len, m->far_min) : fminf(m->far[r] * len, smax);
    q.j = m->jitter ? cn_rng_uniform(m->seed, m->stream, r) : 0.5f;
    q.sb = m->cone > 0 ? fmaxf(q.s0, m->dt / m->cone) : INFINITY;
    q.kb = m->cone > 0 ? (q.sb - q.s0) / m->dt : INFINITY;
    return q;
}

/* step position u = k + j -> distance, and back (uniform, then geometric) */
static float step_s(const MRay *q, float u, const RefMarch *m) {
    return u <= q->kb ? q->s0 + u * m->dt : q->sb * expf((u - q->kb) * m->cone);
}
static float step_u(const MRay *q, float s, const RefMarch *m) {
    return s <= q->sb ? (s - q->s0) / m->dt : q->kb + logf(s / q->sb) / m->cone;
}

/* nerfacto's L-inf contraction of box-unit point u to the grids' unit cube */
static void contract_x(const float *u, int contract, float *x) {
    float y[3], n = 0;
    for (int a = 0; a < 3; a++) {
        if (!contract) { x[a] = u[a]; continue; }
        y[a] = 2.0f * u[a] - 1.0f;
        n = fmaxf(n, fabsf(y[a]));
    }
    if (!contract) return;
    float f = n > 1.0f ? (2.0f - 1.0f / n) / n : 1.0f;
    for (int a = 0; a < 3; a++) x[a] = (y[a] * f + 2.0f) * 0.25f;
}

static uint32_t cell_of(const float *u, int G) {
    float g = (float)G;
    uint32_t c[3];
    for (int a = 0; a < 3; a++) {
        uint32_t v = (uint32_t)(fmaxf(u[a], 0.0f) * g);
        c[a] = v < (uint32_t)G - 1 ? v : (uint32_t)G - 1;
    }
    return c[0] + c[1] * (uint32_t)G + c[2] * (uint32_t)G * (uint32_t)G;
}

/* the kernel's march_dda: the cells along the ray (contracted: of the inner region) to
 * the first occupied one; the step before its entry face (at least k + 1), or past the exit */
static uint32_t dda_skip(const MRay *q, const float *u, const float *x, float s, uint32_t k, const RefMarch *m) {
    float g = (float)m->G, ka = m->contract ? 2.0f : 1.0f, kb = m->contract ? -0.5f : 0.0f;
    int n = m->G, lo = m->contract ? n / 4 : 0, hi = m->contract ? 3 * n / 4 : n, c[3], sg[3];
    float t[3], dl[3];
    for (int a = 0; a < 3; a++) {
        uint32_t v = (uint32_t)(fmaxf(x[a], 0.0f) * g);
        c[a] = (int)(v < (uint32_t)n - 1 ? v : (uint32_t)n - 1);
        sg[a] = q->du[a] > 0.0f ? 1 : -1;
        float nb = (float)(sg[a] > 0 ? c[a] + 1 : c[a]) / g;
        if (m->contract) nb = ka * nb + kb;
        t[a] = q->du[a] != 0.0f ? (nb - u[a]) / q->du[a] : INFINITY;
        dl[a] = q->du[a] != 0.0f ? ka / (g * fabsf(q->du[a])) : INFINITY;
    }
    float se = s;
    int hit = 0;
    for (int it = 0; it < 3 * (hi - lo) + 3; it++) {
        int a = t[0] <= t[1] && t[0] <= t[2] ? 0 : t[1] <= t[2] ? 1 : 2;
        se = s + t[a];
        c[a] += sg[a];
        t[a] += dl[a];
        if (c[a] < lo || c[a] >= hi) break;
        if (!(se < q->s1)) break;
        uint32_t ci = (uint32_t)c[0] + ((uint32_t)c[1] + (uint32_t)c[2] * (uint32_t)n) * (uint32_t)n;
        if ((m->bits[ci >> 5] >> (ci & 31u)) & 1u) { hit = 1; break; }
    }
    if (m->walks) (*m->walks)++;
    float kf = ceilf(step_u(q, se, m) - q->j) - (hit ? 1.0f : 0.0f);
    uint32_t kn = kf < 4.0e9f ? (uint32_t)fmaxf(kf, 0.0f) : NGP_K_END;
    return kn > k + 1 ? kn : k + 1;
}

int ref_ngp_march_ray(const RefMarch *m, uint32_t r, uint32_t k0, uint32_t kstop, int maxemit, uint32_t *ks,
                  float *ss, float *u01, uint32_t *knext) {
    MRay q = mray(m, r);
    uint32_t k = k0;
    int e = 0;
    while (e < maxemit) {
        if (k >= kstop) { k = NGP_K_END; break; }
        float s = step_s(&q, (float)k + q.j, m);
        if (!(s < q.s1)) { k = NGP_K_END; break; }
        float u[3], x[3];
        for (int a = 0; a < 3; a++) u[a] = q.u0[a] + s * q.du[a];
        contract_x(u, m->contract, x);
        uint32_t ci = cell_of(x, m->G);
        if ((m->bits[ci >> 5] >> (ci & 31u)) & 1u) {
            if (ks) ks[e] = k;
            if (ss) ss[e] = s;
            if (u01)
                for (int a = 0; a < 3; a++) u01[3 * e + a] = fminf(fmaxf(x[a], 0.0f), 1.0f);
            e++;
            k++;
        } else if (!m->contract || (x[0] >= 0.25f && x[0] < 0.75f && x[1] >= 0.25f && x[1] < 0.75f &&
                                    x[2] >= 0.25f && x[2] < 0.75f)) {
            k = dda_skip(&q, u, x, s, k, m);
        } else {
            k++; /* contracted, outside the inner region: one step at a time */
        }
    }
    if (knext) *knext = k;
    return e;
}

int ref_ngp_march_ray_all(const RefMarch *m, uint32_t r, int maxemit, uint32_t *ks) {
    MRay q = mray(m, r);
    int e = 0;
    for (uint32_t k = 0; e < maxemit && k < 100000000u; k++) {
        float s = step_s(&q, (float)k + q.j, m);
        if (!(s < q.s1)) break;
        float u[3], x[3];
        for (int a = 0; a < 3; a++) u[a] = q.u0[a] + s * q.du[a];
        contract_x(u, m->contract, x);
        uint32_t ci = cell_of(x, m->G);
        if ((m->bits[ci >> 5] >> (ci & 31u)) & 1u) ks[e++] = k;
    }
    return e;
}

// ---------------------------------------------------------------------------
// volume rendering

void ref_ngp_composite(int n, const double *raw, const double *rgb, const double *dts, const double bg[3], double *C,
                   const double *dC, double *draw, double *dlogit) {
    double T = 1, acc[3] = {0, 0, 0};
    for (int i = 0; i < n; i++) {
        double a = 1 - exp(-exp(raw[i]) * dts[i]);
        for (int c = 0; c < 3; c++) acc[c] += T * a * rgb[3 * i + c];
        T *= 1 - a;
    }
    for (int c = 0; c < 3; c++) C[c] = acc[c] + T * bg[c];
    if (!dC) return;
    double P[3] = {0, 0, 0};
    T = 1;
    for (int i = 0; i < n; i++) {
        double sig = exp(raw[i]), a = 1 - exp(-sig * dts[i]), w = T * a, Tn = T * (1 - a), ds = 0;
        for (int c = 0; c < 3; c++) {
            double col = rgb[3 * i + c];
            P[c] += w * col;
            dlogit[3 * i + c] = w * dC[c] * col * (1 - col);
            ds += dC[c] * (Tn * col - (C[c] - P[c]));
        }
        draw[i] = dts[i] * ds * sig;
        T = Tn;
    }
}

void ref_ngp_composite_render(int n, const double *raw, const double *rgb, const double *s, const double *dts,
                          double dlen, const double bg[3], double *C, double *depth, double *acc) {
    double T = 1, D = 0, A = 0, c3[3] = {0, 0, 0};
    for (int i = 0; i < n; i++) {
        double a = 1 - exp(-exp(raw[i]) * dts[i]), w = T * a;
        for (int c = 0; c < 3; c++) c3[c] += w * rgb[3 * i + c];
        D += w * s[i] / dlen;
        A += w;
        T *= 1 - a;
    }
    for (int c = 0; c < 3; c++) C[c] = c3[c] + T * bg[c];
    *depth = D;
    *acc = A;
}

void ref_ngp_composite_weighted(int n, const double *w, const double *rgb, double acc_a, double acc_d, double T,
                                double dlen, const double bg[3], double *C, double *depth) {
    double W = 0, c3[3] = {0, 0, 0};
    for (int i = 0; i < n; i++) {
        for (int c = 0; c < 3; c++) c3[c] += w[i] * rgb[3 * i + c];
        W += w[i];
    }
    double f = W > 0 ? acc_a / W : 0;
    for (int c = 0; c < 3; c++) C[c] = c3[c] * f + T * bg[c];
    *depth = acc_d / dlen;
}

// ---------------------------------------------------------------------------
// occupancy bits (the kernel's blocked float sum)

void ref_ngp_occ_bits(int ncell, const float *occ, float thresh, uint32_t *bits) {
    float total = 0;
    for (int b = 0; b * 256 < ncell; b++) {
        float s = 0;
        for (int i = b * 256; i < ncell && i < (b + 1) * 256; i++) s += occ[i];
        total += s;
    }
    float t = fminf(thresh, total * (1.0f / (float)ncell));
    for (int w = 0; w < ncell / 32; w++) {
        uint32_t v = 0;
        for (int k = 0; k < 32; k++)
            if (occ[32 * w + k] > t || occ[32 * w + k] < 0.0f) v |= 1u << k;
        bits[w] = total == 0.0f ? 0xffffffffu : v;
    }
}

// ---------------------------------------------------------------------------
// Adam

void ref_ngp_adam(size_t n, size_t nsparse, float *p, float *g, float *m, float *v, float lr, float b1, float b2,
                  float eps, int t) {
    double c1 = 1.0 / (1.0 - pow(b1, t)), c2 = 1.0 / (1.0 - pow(b2, t));
    for (size_t i = 0; i < n; i++) {
        if (i < nsparse && g[i] == 0) continue;
        m[i] = b1 * m[i] + (1 - b1) * g[i];
        v[i] = b2 * v[i] + (1 - b2) * g[i] * g[i];
        p[i] -= (float)(lr * (m[i] * c1) / (sqrt(v[i] * c2) + eps));
        g[i] = 0;
    }
}

float ref_half_round(float f) {
    if (!isfinite(f) || f == 0.0f) return f;
    float a = fabsf(f);
    if (a >= 65520.0f) return copysignf(INFINITY, f); /* past 65504 and the tie above it */
    int e;
    frexpf(a, &e); /* a = m 2^e, m in [0.5, 1): halves there are 2^(e-11) apart, subnormals 2^-24 */
    int q = e - 11 < -24 ? -24 : e - 11;
    return copysignf(ldexpf(rintf(ldexpf(a, -q)), q), f); /* exact scalings; rintf: ties to even */
}

float ref_half_to_float(uint16_t h) {
    int e = (h >> 10) & 31, m = h & 1023;
    float v = e == 0 ? ldexpf((float)m, -24) : e == 31 ? (m ? NAN : INFINITY) : ldexpf((float)(m | 1024), e - 25);
    return (h & 0x8000) ? -v : v;
}
