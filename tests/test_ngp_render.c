/* test_ngp_render.c - kernels/ngp_render.cl against tests/ref/ngp_ref.c: volume
 * rendering over compacted per-ray segments (training: colour, squared error and the
 * gradients of raw density and colour logits; rendering: colour, depth, opacity,
 * disparity), the reference's gradients against central finite differences in double,
 * and Adam. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ngp_ops.h"
#include "ref/ngp_ref.h"
#include "util/util.h"

/* Zeroes a buffer by a write from the host (Oclgrind mistracks clEnqueueFillBuffer). */
static void zero_buf(Clx *c, cl_mem m, size_t bytes) {
    void *z = calloc(bytes ? bytes : 1, 1);
    clx_write(c, m, z, bytes);
    free(z);
}

static NgpOps *ops(void) {
    static NgpOps o;
    static int ready;
    if (!ready) {
        NgpGrid g;
        assert_int_equal(ngp_grid_init(&g, 2, 2, 8, 4, 8), 0);
        assert_int_equal(ngp_ops_init(&o, th_cl(), &g, NGP_BWD_OWNER, 0), 0);
        ready = 1;
    }
    return &o;
}

typedef struct Seg {
    int R, M, ld;
    uint32_t *offs;
    float *raw, *rgb, *s, *target, *d;
} Seg;

/* R rays with 0..39 samples each; densities from empty to opaque. */
static void seg_make(Seg *t, int R, uint32_t seed) {
    t->R = R;
    t->offs = malloc(((size_t)R + 1) * 4);
    t->offs[0] = 0;
    for (int r = 0; r < R; r++) t->offs[r + 1] = t->offs[r] + (r == 1 ? 0 : cn_rng_u32(seed, 0, (uint32_t)r) % 40);
    t->M = (int)t->offs[R];
    t->ld = (int)ngp_ld((size_t)t->M);
    t->raw = calloc((size_t)t->ld, 4);
    t->rgb = calloc((size_t)t->ld * 3, 4);
    t->s = calloc((size_t)t->ld, 4);
    t->target = malloc((size_t)R * 12);
    t->d = malloc((size_t)R * 12);
    for (int q = 0; q < t->M; q++) {
        t->raw[q] = 9.0f * cn_rng_uniform(seed, 1, (uint32_t)q) - 3.0f;
        for (int k = 0; k < 3; k++) t->rgb[(size_t)k * t->ld + q] = 0.05f + 0.9f * cn_rng_uniform(seed, 2 + k, (uint32_t)q);
    }
    for (int r = 0; r < R; r++) {
        for (uint32_t q = t->offs[r]; q < t->offs[r + 1]; q++) t->s[q] = 2.0f + 0.01f * (float)(q - t->offs[r]);
        for (int k = 0; k < 3; k++) {
            t->target[3 * r + k] = cn_rng_uniform(seed, 6 + k, (uint32_t)r);
            t->d[3 * r + k] = cn_rng_uniform(seed, 9 + k, (uint32_t)r) - 0.5f;
        }
    }
}

static void seg_free(Seg *t) { free(t->offs); free(t->raw); free(t->rgb); free(t->s); free(t->target); free(t->d); }

/* One ray's inputs in double, rgb as n x 3. */
static void ray_inputs(const Seg *t, int r, double *raw, double *rgb) {
    for (uint32_t q = t->offs[r]; q < t->offs[r + 1]; q++) {
        int i = (int)(q - t->offs[r]);
        raw[i] = t->raw[q];
        for (int k = 0; k < 3; k++) rgb[3 * i + k] = t->rgb[(size_t)k * t->ld + q];
    }
}

/* Sample steps as the kernels take them: max(dt, cone * s). */
static void ray_steps(const Seg *t, int r, float dt, float cone, double *dts) {
    for (uint32_t q = t->offs[r]; q < t->offs[r + 1]; q++) dts[q - t->offs[r]] = fmaxf(dt, cone * t->s[q]);
}

/* cone = 0: constant steps; cone > 0: exponential stepping (steps max(dt, cone s));
 * per_ray: a background colour per ray (random_bkgd), else white for all */
static void composite_train_case(float cone, int per_ray) {
    Clx *c = th_cl();
    Seg t;
    seg_make(&t, th_small() ? 12 : 400, 3);
    float dt = 0.02f, scale = 2.0f / (3.0f * t.R);
    float *bgs = malloc((size_t)t.R * 12);
    for (int i = 0; i < 3 * t.R; i++) bgs[i] = per_ray ? cn_rng_uniform(77, 3, (uint32_t)i) : 1.0f;
    cl_mem bbg = clx_alloc_copy(c, bgs, (size_t)t.R * 12);
    NgpStep st = {dt, cone};
    size_t L = (size_t)t.ld;
    cl_mem bs = clx_alloc_copy(c, t.s, L * 4);
    cl_mem bo = clx_alloc_copy(c, t.offs, ((size_t)t.R + 1) * 4), braw = clx_alloc_copy(c, t.raw, L * 4);
    cl_mem brgb = clx_alloc_copy(c, t.rgb, L * 12), btg = clx_alloc_copy(c, t.target, (size_t)t.R * 12);
    cl_mem bdl = clx_alloc(c, L * 12), bds = clx_alloc(c, L * 4), berr = clx_alloc(c, (size_t)t.R * 4);
    zero_buf(c, bdl, L * 12); zero_buf(c, bds, L * 4);
    ngp_composite_train(ops(), t.R, bo, t.ld, braw, brgb, bs, st, btg, bbg, per_ray ? 3 : 0, scale, bdl, bds, berr);
    float *dl = malloc(L * 12), *ds = malloc(L * 4), *err = malloc((size_t)t.R * 4);
    clx_read(c, bdl, dl, L * 12); clx_read(c, bds, ds, L * 4); clx_read(c, berr, err, (size_t)t.R * 4);
    float *rdl = calloc(L * 3, 4), *rds = calloc(L, 4), *rerr = malloc((size_t)t.R * 4), *gdl = calloc(L * 3, 4);
    double raw[40], rgb[120], C[3], dC[3], draw[40], dlog[120], bgd[3] = {1, 1, 1}, dts[40];
    for (int r = 0; r < t.R; r++) {
        int n = (int)(t.offs[r + 1] - t.offs[r]);
        ray_inputs(&t, r, raw, rgb);
        ray_steps(&t, r, dt, cone, dts);
        for (int k = 0; k < 3; k++) bgd[k] = bgs[3 * r + k];
        ref_ngp_composite(n, raw, rgb, dts, bgd, C, NULL, NULL, NULL);
        double e2 = 0;
        for (int k = 0; k < 3; k++) {
            double e = C[k] - t.target[3 * r + k];
            e2 += e * e;
            dC[k] = scale * e;
        }
        rerr[r] = (float)e2;
        ref_ngp_composite(n, raw, rgb, dts, bgd, C, dC, draw, dlog);
        for (int i = 0; i < n; i++) {
            uint32_t q = t.offs[r] + (uint32_t)i;
            rds[q] = (float)draw[i];
            for (int k = 0; k < 3; k++) {
                rdl[(size_t)k * t.M + q] = (float)dlog[3 * i + k];
                gdl[(size_t)k * t.M + q] = dl[(size_t)k * t.ld + q];
            }
        }
    }
    assert_true(th_allclose("ray squared error", err, rerr, (size_t)t.R, 1e-6, 1e-4));
    /* C - P cancels: absolute slack of 1e-7 (the values are up to about 1e-2) */
    assert_true(th_allclose("d raw", ds, rds, (size_t)t.M, 1e-7, 2e-3));
    assert_true(th_allclose("d logit", gdl, rdl, (size_t)t.M * 3, 1e-8, 1e-3));

    /* the reference against central differences of L = sum_k dC_k C_k (double) */
    double worst = 0;
    for (int r = 0; r < t.R && r < 6; r++) {
        int n = (int)(t.offs[r + 1] - t.offs[r]);
        ray_inputs(&t, r, raw, rgb);
        ray_steps(&t, r, dt, cone, dts);
        for (int k = 0; k < 3; k++) bgd[k] = bgs[3 * r + k];
        for (int k = 0; k < 3; k++) dC[k] = 0.3 + 0.2 * k;
        ref_ngp_composite(n, raw, rgb, dts, bgd, C, dC, draw, dlog);
        for (int i = 0; i < n; i++) {
            double h = 1e-5, Cp[3], Cm[3], keep = raw[i];
            raw[i] = keep + h; ref_ngp_composite(n, raw, rgb, dts, bgd, Cp, NULL, NULL, NULL);
            raw[i] = keep - h; ref_ngp_composite(n, raw, rgb, dts, bgd, Cm, NULL, NULL, NULL);
            raw[i] = keep;
            double fd = 0;
            for (int k = 0; k < 3; k++) fd += dC[k] * (Cp[k] - Cm[k]) / (2 * h);
            double d = fabs(fd - draw[i]);
            if (d > worst) worst = d;
            assert_true(d <= 1e-8 + 1e-5 * fabs(fd));
            /* colour: dC/dc_i = w_i; dlogit = w_i dC c (1 - c) */
            for (int k = 0; k < 3; k++) {
                double kc = rgb[3 * i + k];
                rgb[3 * i + k] = kc + h; ref_ngp_composite(n, raw, rgb, dts, bgd, Cp, NULL, NULL, NULL);
                rgb[3 * i + k] = kc - h; ref_ngp_composite(n, raw, rgb, dts, bgd, Cm, NULL, NULL, NULL);
                rgb[3 * i + k] = kc;
                double fdc = dC[k] * (Cp[k] - Cm[k]) / (2 * h) * kc * (1 - kc);
                assert_true(fabs(fdc - dlog[3 * i + k]) <= 1e-9 + 1e-6 * fabs(fdc));
            }
        }
    }
    print_message("composite (cone %g%s) reference vs finite differences: worst |d| %.3g\n", cone,
                  per_ray ? ", a background per ray" : "", worst);
    clx_free(c, bs); clx_free(c, bbg); free(bgs);
    clx_free(c, bo); clx_free(c, braw); clx_free(c, brgb); clx_free(c, btg); clx_free(c, bdl); clx_free(c, bds);
    clx_free(c, berr);
    free(dl); free(ds); free(err); free(rdl); free(rds); free(rerr); free(gdl);
    seg_free(&t);
}

static void test_composite_train(void **state) {
    (void)state;
    composite_train_case(0.0f, 0);
}

/* random_bkgd: a background colour per ray */
static void test_composite_train_bg_per_ray(void **state) {
    (void)state;
    composite_train_case(0.0f, 1);
}

/* random_bg: each ray's colours from (seed, stream, 3r + k), its target recomposited over them */
static void test_random_bg(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = th_small() ? 37 : 3000;
    float *al = malloc((size_t)R * 4), *tg = malloc((size_t)R * 12), bgc[3] = {1, 1, 1};
    for (int r = 0; r < R; r++) {
        al[r] = r % 5 == 0 ? 1.0f : r % 7 == 0 ? 0.0f : cn_rng_uniform(5, 1, (uint32_t)r);
        for (int k = 0; k < 3; k++) { /* rgb over white: v a + 1 - a */
            float v = cn_rng_uniform(5, 2, (uint32_t)(3 * r + k));
            tg[3 * r + k] = v * al[r] + (1.0f - al[r]);
        }
    }
    cl_mem ba = clx_alloc_copy(c, al, (size_t)R * 4), bt = clx_alloc_copy(c, tg, (size_t)R * 12);
    cl_mem bb = clx_alloc(c, (size_t)R * 12), bo = clx_alloc(c, (size_t)R * 12);
    ngp_random_bg(ops(), R, 123u, 45u, ba, bt, bgc, bb, bo);
    float *gb = malloc((size_t)R * 12), *go = malloc((size_t)R * 12), *rb = malloc((size_t)R * 12), *ro = malloc((size_t)R * 12);
    clx_read(c, bb, gb, (size_t)R * 12);
    clx_read(c, bo, go, (size_t)R * 12);
    double lo = 1, hi = 0, mean = 0;
    for (int r = 0; r < R; r++)
        for (int k = 0; k < 3; k++) {
            int i = 3 * r + k;
            rb[i] = cn_rng_uniform(123u, 45u, (uint32_t)i);
            ro[i] = tg[i] + (1.0f - al[r]) * (rb[i] - bgc[k]);
            lo = fmin(lo, rb[i]); hi = fmax(hi, rb[i]); mean += rb[i];
            if (al[r] == 1.0f) assert_true(go[i] == tg[i]); /* opaque pixels keep their colour */
        }
    assert_true(th_allclose("random background", gb, rb, (size_t)R * 3, 0, 0));
    assert_true(th_allclose("target over it", go, ro, (size_t)R * 3, 1e-7, 1e-6));
    if (!th_small()) { /* uniform in [0, 1) */
        mean /= 3.0 * R;
        assert_true(lo >= 0 && hi < 1 && lo < 0.01 && hi > 0.99 && fabs(mean - 0.5) < 0.02);
    }
    clx_free(c, ba); clx_free(c, bt); clx_free(c, bb); clx_free(c, bo);
    free(al); free(tg); free(gb); free(go); free(rb); free(ro);
}

/* exponential stepping: the steps of these samples (s in 2..2.4) are cone * s = 0.04.. */
static void test_composite_train_cone(void **state) {
    (void)state;
    composite_train_case(0.02f, 0);
}

static void composite_render_case(float cone) {
    Clx *c = th_cl();
    Seg t;
    seg_make(&t, th_small() ? 12 : 400, 4);
    int base = 2, R = t.R - base, Rall = t.R; /* rays base.. of the batch; offsets relative */
    float dt = 0.02f, bg[3] = {0, 0, 0};
    NgpStep st = {dt, cone};
    size_t L = (size_t)t.ld;
    /* offsets of rays base.. relative to the first */
    uint32_t *offs = malloc(((size_t)R + 1) * 4);
    for (int i = 0; i <= R; i++) offs[i] = t.offs[base + i] - t.offs[base];
    size_t s0 = t.offs[base];
    cl_mem bo = clx_alloc_copy(c, offs, ((size_t)R + 1) * 4);
    /* sample arrays starting at ray base's first sample */
    float *raw = calloc(L, 4), *rgb = calloc(L * 3, 4), *s = calloc(L, 4);
    for (size_t q = s0; q < (size_t)t.M; q++) {
        raw[q - s0] = t.raw[q]; s[q - s0] = t.s[q];
        for (int k = 0; k < 3; k++) rgb[(size_t)k * L + q - s0] = t.rgb[(size_t)k * L + q];
    }
    cl_mem braw = clx_alloc_copy(c, raw, L * 4), brgb = clx_alloc_copy(c, rgb, L * 12), bs = clx_alloc_copy(c, s, L * 4);
    cl_mem bd = clx_alloc_copy(c, t.d, (size_t)Rall * 12);
    cl_mem out[4];
    for (int i = 0; i < 4; i++) { out[i] = clx_alloc(c, (size_t)Rall * 12); zero_buf(c, out[i], (size_t)Rall * 12); }
    ngp_composite_render(ops(), R, base, bo, t.ld, braw, brgb, bs, st, bd, bg, out[0], out[1], out[2], out[3]);
    float *g[4], *ref[4];
    for (int i = 0; i < 4; i++) {
        g[i] = malloc((size_t)Rall * 12);
        ref[i] = calloc((size_t)Rall * 3, 4);
        clx_read(c, out[i], g[i], (size_t)Rall * 12);
    }
    double rr[40], rc[120], ss[40], dts[40], C[3], D, A, bgd[3] = {0, 0, 0};
    for (int r = base; r < Rall; r++) {
        int n = (int)(t.offs[r + 1] - t.offs[r]);
        ray_inputs(&t, r, rr, rc);
        for (int i = 0; i < n; i++) ss[i] = t.s[t.offs[r] + (uint32_t)i];
        ray_steps(&t, r, dt, cone, dts);
        double dl = sqrt((double)t.d[3 * r] * t.d[3 * r] + (double)t.d[3 * r + 1] * t.d[3 * r + 1] +
                         (double)t.d[3 * r + 2] * t.d[3 * r + 2]);
        ref_ngp_composite_render(n, rr, rc, ss, dts, dl, bgd, C, &D, &A);
        for (int k = 0; k < 3; k++) ref[0][3 * r + k] = (float)C[k];
        ref[1][r] = (float)D;
        ref[2][r] = (float)A;
        ref[3][r] = (float)(1.0 / fmax(1e-10, D / fmax(A, 1e-10)));
    }
    assert_true(th_allclose("render rgb", g[0], ref[0], (size_t)Rall * 3, 1e-5, 1e-4));
    assert_true(th_allclose("render depth", g[1], ref[1], (size_t)Rall, 1e-5, 1e-4));
    assert_true(th_allclose("render acc", g[2], ref[2], (size_t)Rall, 1e-5, 1e-4));
    assert_true(th_allclose("render disp", g[3], ref[3], (size_t)Rall, 1e-5, 1e-3));
    for (int i = 0; i < 4; i++) { clx_free(c, out[i]); free(g[i]); free(ref[i]); }
    clx_free(c, bo); clx_free(c, braw); clx_free(c, brgb); clx_free(c, bs); clx_free(c, bd);
    free(offs); free(raw); free(rgb); free(s);
    seg_free(&t);
}

/* composite_weighted (renders with render_min_weight): rays base.. of the batch whose
 * coloured samples are those of weight >= min_w among the segment's samples (the kernel
 * does not choose them: march_absorb does, test_occgrid; here any subset will do; weights
 * from the reference's transmittance), with acc_a, acc_d and T over all samples: against
 * the reference; and with min_w = 0 (every sample coloured) against composite_render's
 * reference. Rays with no coloured sample get T bg. */
static void composite_weighted_case(double min_w) {
    Clx *c = th_cl();
    Seg t;
    seg_make(&t, th_small() ? 12 : 400, 5);
    int base = 2, Rall = t.R, R = Rall - base;
    float dt = 0.02f, bgf[3] = {0.25f, 0.5f, 1.0f};
    double bgd[3] = {0.25, 0.5, 1.0};
    size_t L = (size_t)t.ld;
    uint32_t *offs = malloc(((size_t)R + 1) * 4);
    float *w = calloc(L, 4), *rgb = calloc(3 * L, 4), *Tr = calloc((size_t)Rall, 4), *aa = calloc((size_t)Rall, 4);
    float *ad = calloc((size_t)Rall, 4);
    float *ref[4], *g[4];
    for (int i = 0; i < 4; i++) ref[i] = calloc((size_t)Rall * 3, 4);
    double rr[40], rc[120], dts[40], wc[40], cc[120], C[3], D;
    size_t n = 0;
    int skipped = 0, empty = 0;
    offs[0] = 0;
    for (int r = base; r < Rall; r++) {
        int ns = (int)(t.offs[r + 1] - t.offs[r]), k = 0;
        ray_inputs(&t, r, rr, rc);
        ray_steps(&t, r, dt, 0.0f, dts);
        double T = 1, A = 0, Ds = 0;
        for (int i = 0; i < ns; i++) {
            double a = 1 - exp(-exp(rr[i]) * dts[i]), wi = T * a;
            A += wi;
            Ds += wi * t.s[t.offs[r] + (uint32_t)i];
            T *= 1 - a;
            if (wi < min_w) { skipped++; continue; }
            wc[k] = (float)wi;
            w[n] = (float)wi;
            for (int q = 0; q < 3; q++) { cc[3 * k + q] = rc[3 * i + q]; rgb[(size_t)q * L + n] = (float)rc[3 * i + q]; }
            k++;
            n++;
        }
        empty += k == 0;
        offs[r - base + 1] = (uint32_t)n;
        Tr[r] = (float)T; aa[r] = (float)A; ad[r] = (float)Ds;
        double dl = sqrt((double)t.d[3 * r] * t.d[3 * r] + (double)t.d[3 * r + 1] * t.d[3 * r + 1] +
                         (double)t.d[3 * r + 2] * t.d[3 * r + 2]);
        ref_ngp_composite_weighted(k, wc, cc, aa[r], ad[r], Tr[r], dl, bgd, C, &D);
        if (min_w == 0) { /* all coloured: composite_render's reference */
            double C2[3], D2, A2, ss[40];
            for (int i = 0; i < ns; i++) ss[i] = t.s[t.offs[r] + (uint32_t)i];
            ref_ngp_composite_render(ns, rr, rc, ss, dts, dl, bgd, C2, &D2, &A2);
            for (int q = 0; q < 3; q++) assert_true(fabs(C2[q] - C[q]) <= 1e-5);
            assert_true(fabs(D2 - D) <= 1e-5 * (1 + D2));
        }
        for (int q = 0; q < 3; q++) ref[0][3 * r + q] = (float)C[q];
        ref[1][r] = (float)D;
        ref[2][r] = aa[r];
        ref[3][r] = (float)(1.0 / fmax(1e-10, D / fmax(aa[r], 1e-10)));
    }
    if (min_w > 0) assert_true(skipped > 0 && empty > 0 && n > 0); /* the cases were there */
    cl_mem bo = clx_alloc_copy(c, offs, ((size_t)R + 1) * 4), bw = clx_alloc_copy(c, w, L * 4);
    cl_mem brgb = clx_alloc_copy(c, rgb, 3 * L * 4), bT = clx_alloc_copy(c, Tr, (size_t)Rall * 4);
    cl_mem baa = clx_alloc_copy(c, aa, (size_t)Rall * 4), bad = clx_alloc_copy(c, ad, (size_t)Rall * 4);
    cl_mem bd = clx_alloc_copy(c, t.d, (size_t)Rall * 12);
    cl_mem out[4];
    for (int i = 0; i < 4; i++) { out[i] = clx_alloc(c, (size_t)Rall * 12); zero_buf(c, out[i], (size_t)Rall * 12); }
    ngp_composite_weighted(ops(), R, base, bo, t.ld, bw, brgb, bT, baa, bad, bd, bgf, out[0], out[1], out[2], out[3]);
    for (int i = 0; i < 4; i++) {
        g[i] = malloc((size_t)Rall * 12);
        clx_read(c, out[i], g[i], (size_t)Rall * 12);
    }
    assert_true(th_allclose("weighted rgb", g[0], ref[0], (size_t)Rall * 3, 1e-5, 1e-4));
    assert_true(th_allclose("weighted depth", g[1], ref[1], (size_t)Rall, 1e-5, 1e-4));
    assert_true(th_allclose("weighted acc", g[2], ref[2], (size_t)Rall, 1e-6, 0));
    assert_true(th_allclose("weighted disp", g[3], ref[3], (size_t)Rall, 1e-5, 1e-3));
    for (int i = 0; i < 4; i++) { clx_free(c, out[i]); free(g[i]); free(ref[i]); }
    clx_free(c, bo); clx_free(c, bw); clx_free(c, brgb); clx_free(c, bT); clx_free(c, baa); clx_free(c, bad);
    clx_free(c, bd);
    free(offs); free(w); free(rgb); free(Tr); free(aa); free(ad);
    seg_free(&t);
}

static void test_composite_weighted(void **state) {
    (void)state;
    composite_weighted_case(0.0);
    composite_weighted_case(0.02);
}

static void test_composite_render(void **state) {
    (void)state;
    composite_render_case(0.0f);
}

static void test_composite_render_cone(void **state) {
    (void)state;
    composite_render_case(0.02f);
}

/* Adam with the table's lines (nsparse of them floats, n / 2: a partial last line and
 * the dense rest per float): without a map, and with a map of the lines holding a
 * non-zero gradient plus some all-zero ones (as the backward marks them): the same bits,
 * the reference's values, the gradient zeroed and the map cleared. */
static void test_adam(void **state) {
    (void)state;
    Clx *c = th_cl();
    size_t n = th_small() ? 300 : 100001, ns = n / 2, nl = ns / 16, mb = (nl + 3) / 4 * 4;
    float *p = malloc(n * 4), *g = malloc(n * 4), *m = calloc(n, 4), *v = calloc(n, 4);
    unsigned char *map = calloc(mb, 1);
    th_fill_uniform(p, n, 1, -1, 1);
    cl_mem bp[2], bm[2], bv[2], bg = clx_alloc(c, n * 4), bmap = clx_alloc(c, mb);
    for (int k = 0; k < 2; k++) {
        bp[k] = clx_alloc_copy(c, p, n * 4); bm[k] = clx_alloc_copy(c, m, n * 4); bv[k] = clx_alloc_copy(c, v, n * 4);
    }
    for (int t = 1; t <= 3; t++) {
        th_fill_uniform(g, n, 10 + (uint32_t)t, -1e-3f, 1e-3f);
        for (size_t i = 0; i < n; i += 97) g[i] = 0; /* untouched entries: skipped below n/2 */
        for (size_t l = (size_t)t; l < nl; l += 3) /* untouched lines (every third) */
            for (size_t i = 16 * l; i < 16 * l + 16; i++) g[i] = 0;
        for (size_t l = 0; l < nl; l++) {
            int any = 0;
            for (size_t i = 16 * l; i < 16 * l + 16; i++) any |= g[i] != 0;
            map[l] = any || l % 7 == 0; /* the marked lines, some of them all zero */
        }
        clx_write(c, bmap, map, mb);
        for (int k = 0; k < 2; k++) {
            clx_write(c, bg, g, n * 4);
            ngp_adam(ops(), n, ns, bp[k], bg, bm[k], bv[k], 1e-2f, 0.9f, 0.99f, 1e-15f, t, k ? bmap : NULL);
            float *gg = malloc(n * 4);
            clx_read(c, bg, gg, n * 4);
            for (size_t i = 0; i < n; i++) assert_true(gg[i] == 0.0f);
            free(gg);
        }
        clx_read(c, bmap, map, mb);
        for (size_t l = 0; l < nl; l++) assert_int_equal(map[l], 0);
        ref_ngp_adam(n, ns, p, g, m, v, 1e-2f, 0.9f, 0.99f, 1e-15f, t);
    }
    float *gp[2] = {malloc(n * 4), malloc(n * 4)}, *gm[2] = {malloc(n * 4), malloc(n * 4)};
    for (int k = 0; k < 2; k++) {
        clx_read(c, bp[k], gp[k], n * 4);
        clx_read(c, bm[k], gm[k], n * 4);
    }
    assert_true(th_allclose("adam params", gp[0], p, n, 1e-6, 1e-5));
    assert_true(th_allclose("adam first moments", gm[0], m, n, 1e-9, 1e-5));
    assert_memory_equal(gp[0], gp[1], n * 4);
    assert_memory_equal(gm[0], gm[1], n * 4);
    for (int k = 0; k < 2; k++) {
        clx_free(c, bp[k]); clx_free(c, bm[k]); clx_free(c, bv[k]);
        free(gp[k]); free(gm[k]);
    }
    clx_free(c, bg); clx_free(c, bmap);
    free(p); free(g); free(m); free(v); free(map);
}

static int teardown(void **state) {
    (void)state;
    ngp_ops_free(ops());
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_composite_train),
        cmocka_unit_test(test_composite_train_cone),
        cmocka_unit_test(test_composite_train_bg_per_ray),
        cmocka_unit_test(test_random_bg),
        cmocka_unit_test(test_composite_render),
        cmocka_unit_test(test_composite_weighted),
        cmocka_unit_test(test_composite_render_cone),
        cmocka_unit_test(test_adam),
    };
    return cmocka_run_group_tests_name("ngp_render", tests, NULL, teardown);
}
