/* test_occgrid.c - kernels/occgrid.cl against tests/ref/ngp_ref.c and host loops:
 * prefix sums and compaction (exact), ray marching through an occupancy bitfield
 * (counts, steps, distances and points; in one pass and in rounds from saved step
 * positions), absorption with early stopping, and the occupancy update (points,
 * max-splat, decay, mean threshold, bits, occupied list); the march's walk through
 * empty cells on grids of many kinds, in one pass and in rounds, against the reference
 * and against every step tested. */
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

// ---------------------------------------------------------------------------
// scans

static void test_scan_compact(void **state) {
    (void)state;
    Clx *c = th_cl();
    int sizes[] = {0, 1, 255, 256, 257, 1000, th_small() ? 2000 : 100003};
    for (size_t t = 0; t < sizeof sizes / sizeof *sizes; t++) {
        int n = sizes[t];
        uint32_t *in = malloc(((size_t)n + 1) * 4), *out = malloc(((size_t)n + 1) * 4), *flag = malloc(((size_t)n + 1) * 4);
        for (int i = 0; i < n; i++) {
            in[i] = cn_rng_u32(1, (uint32_t)t, (uint32_t)i) % 17;
            flag[i] = in[i] > 8;
        }
        cl_mem bi = clx_alloc_copy(c, in, ((size_t)n + 1) * 4), bo = clx_alloc(c, ((size_t)n + 1) * 4);
        ngp_scan(ops(), n, bi, bo);
        clx_read(c, bo, out, ((size_t)n + 1) * 4);
        uint32_t s = 0;
        for (int i = 0; i < n; i++) {
            assert_int_equal(out[i], s);
            s += in[i];
        }
        assert_int_equal(out[n], s);
        assert_int_equal(ngp_scan_total(ops(), n, bo), s);
        /* compaction of the indices i with flag[i] */
        if (n > 0) {
            cl_mem bf = clx_alloc_copy(c, flag, (size_t)n * 4), bofs = clx_alloc(c, ((size_t)n + 1) * 4);
            uint32_t *ids = malloc((size_t)n * 4);
            for (int i = 0; i < n; i++) ids[i] = (uint32_t)(3 * i + 1);
            cl_mem bid = clx_alloc_copy(c, ids, (size_t)n * 4), bc = clx_alloc(c, (size_t)n * 4);
            zero_buf(c, bc, (size_t)n * 4);
            ngp_scan(ops(), n, bf, bofs);
            uint32_t m = ngp_scan_total(ops(), n, bofs);
            ngp_compact(ops(), n, bf, bofs, bid, bc);
            uint32_t *got = malloc((size_t)n * 4);
            clx_read(c, bc, got, (size_t)n * 4);
            uint32_t q = 0;
            for (int i = 0; i < n; i++)
                if (flag[i]) assert_int_equal(got[q++], ids[i]);
            assert_int_equal(q, m);
            clx_free(c, bf); clx_free(c, bofs); clx_free(c, bid); clx_free(c, bc);
            free(ids); free(got);
        }
        clx_free(c, bi); clx_free(c, bo);
        free(in); free(out); free(flag);
    }
}

// ---------------------------------------------------------------------------
// marching

typedef struct Rays {
    int R, G;
    float *o, *d, *near, *far;
    uint32_t *bits;
    cl_mem bo, bd, bn, bf, bbits;
} Rays;

/* Rays from a sphere of radius 4 towards the box (unnormalised d as Blender's), an
 * occupancy bitfield of a ball and a slab plus random cells. */
static void rays_make(Rays *t, int R, int G) {
    Clx *c = th_cl();
    t->R = R; t->G = G;
    t->o = malloc((size_t)R * 12); t->d = malloc((size_t)R * 12);
    t->near = malloc((size_t)R * 4); t->far = malloc((size_t)R * 4);
    for (int r = 0; r < R; r++) {
        float th = 6.2831853f * cn_rng_uniform(5, 0, (uint32_t)r), z = 2 * cn_rng_uniform(5, 1, (uint32_t)r) - 1;
        float rr = sqrtf(1 - z * z), p[3] = {4 * rr * cosf(th), 4 * rr * sinf(th), 4 * z}, q[3];
        for (int a = 0; a < 3; a++) q[a] = 1.2f * (2 * cn_rng_uniform(5, 2 + a, (uint32_t)r) - 1);
        float len = 0.5f + cn_rng_uniform(5, 9, (uint32_t)r); /* |d| != 1 */
        float dd[3], l = 0;
        for (int a = 0; a < 3; a++) { dd[a] = q[a] - p[a]; l += dd[a] * dd[a]; }
        l = sqrtf(l);
        for (int a = 0; a < 3; a++) { t->o[3 * r + a] = p[a]; t->d[3 * r + a] = dd[a] / l * len; }
        if (r % 7 == 0) t->d[3 * r] = 0; /* an axis-parallel component */
        t->near[r] = 2.0f / len;
        t->far[r] = 6.0f / len;
    }
    int nc = G * G * G;
    t->bits = calloc((size_t)nc / 32, 4);
    for (int z = 0; z < G; z++)
        for (int y = 0; y < G; y++)
            for (int x = 0; x < G; x++) {
                float u[3] = {(x + 0.5f) / G - 0.5f, (y + 0.5f) / G - 0.5f, (z + 0.5f) / G - 0.5f};
                int i = x + y * G + z * G * G;
                int on = u[0] * u[0] + u[1] * u[1] + u[2] * u[2] < 0.09f || fabsf(u[2] + 0.3f) < 0.05f ||
                         cn_rng_uniform(6, 0, (uint32_t)i) < 0.03f;
                if (on) t->bits[i >> 5] |= 1u << (i & 31);
            }
    t->bo = clx_alloc_copy(c, t->o, (size_t)R * 12);
    t->bd = clx_alloc_copy(c, t->d, (size_t)R * 12);
    t->bn = clx_alloc_copy(c, t->near, (size_t)R * 4);
    t->bf = clx_alloc_copy(c, t->far, (size_t)R * 4);
    t->bbits = clx_alloc_copy(c, t->bits, (size_t)nc / 8);
}

static void rays_free(Rays *t) {
    Clx *c = th_cl();
    clx_free(c, t->bo); clx_free(c, t->bd); clx_free(c, t->bn); clx_free(c, t->bf); clx_free(c, t->bbits);
    free(t->o); free(t->d); free(t->near); free(t->far); free(t->bits);
}

static NgpMarch margs(const Rays *t, int jitter) {
    NgpMarch m;
    m.o = t->bo; m.d = t->bd; m.near = t->bn; m.far = t->bf;
    for (int a = 0; a < 3; a++) { m.bmin[a] = -1.5f; m.bmax[a] = 1.5f; }
    m.G = t->G; m.bits = t->bbits; m.st.dt = sqrtf(27.0f) / 256; m.st.cone = 0;
    m.contract = 0;
    m.seed = 3; m.stream = 11; m.jitter = jitter;
    return m;
}

static RefMarch rargs(const Rays *t, int jitter) {
    RefMarch m;
    m.o = t->o; m.d = t->d; m.near = t->near; m.far = t->far;
    for (int a = 0; a < 3; a++) { m.bmin[a] = -1.5f; m.bmax[a] = 1.5f; }
    m.G = t->G; m.bits = t->bits; m.dt = sqrtf(27.0f) / 256; m.cone = 0; m.contract = 0;
    m.walks = NULL;
    m.seed = 3; m.stream = 11; m.jitter = jitter;
    return m;
}

/* 1 when ray r's n steps k are those of testing every step (ref_ngp_march_ray_all, at
 * most cap; scratch holds cap). */
static int as_every_step(const RefMarch *m, uint32_t r, int cap, const uint32_t *k, int n, uint32_t *scratch) {
    int e = ref_ngp_march_ray_all(m, r, cap, scratch), eq = e == n;
    for (int q = 0; eq && q < e; q++) eq = scratch[q] == k[q];
    return eq;
}

static void test_march(void **state) {
    (void)state;
    Clx *c = th_cl();
    Rays t;
    int R = th_small() ? 24 : 2000, base = 5, n = R - base, cap = 300;
    rays_make(&t, R, th_small() ? 16 : 64);
    for (int jitter = 0; jitter < 2; jitter++) {
        NgpMarch mp = margs(&t, jitter);
        RefMarch rm = rargs(&t, jitter);
        /* kstop on some rays */
        uint32_t *kstop = malloc((size_t)R * 4);
        for (int r = 0; r < R; r++) kstop[r] = r % 5 == 0 ? 40 + (uint32_t)r % 30 : NGP_K_END;
        cl_mem bks = clx_alloc_copy(c, kstop, (size_t)R * 4), bcnt = clx_alloc(c, ((size_t)n + 1) * 4);
        cl_mem boff = clx_alloc(c, ((size_t)n + 1) * 4);
        ngp_march(ops(), &mp, n, NULL, base, NULL, bks, cap, 0, bcnt, NULL, NULL, NULL, NULL, 0);
        ngp_scan(ops(), n, bcnt, boff);
        uint32_t M = ngp_scan_total(ops(), n, boff);
        int ld = (int)ngp_ld(M ? M : 1);
        cl_mem sr = clx_alloc(c, (size_t)ld * 4), sk = clx_alloc(c, (size_t)ld * 4), ss = clx_alloc(c, (size_t)ld * 4);
        cl_mem sx = clx_alloc(c, (size_t)ld * 12);
        ngp_march(ops(), &mp, n, NULL, base, NULL, bks, cap, 1, boff, sr, sk, ss, sx, ld);
        uint32_t *cnt = malloc((size_t)n * 4), *off = malloc(((size_t)n + 1) * 4);
        uint32_t *gr = malloc((size_t)ld * 4), *gk = malloc((size_t)ld * 4);
        float *gs = malloc((size_t)ld * 4), *gx = malloc((size_t)ld * 12);
        clx_read(c, bcnt, cnt, (size_t)n * 4);
        clx_read(c, boff, off, ((size_t)n + 1) * 4);
        if (M) {
            clx_read(c, sr, gr, M * 4); clx_read(c, sk, gk, M * 4); clx_read(c, ss, gs, M * 4);
            clx_read(c, sx, gx, (size_t)ld * 12);
        }
        uint32_t *rk = malloc((size_t)cap * 4);
        float *rs = malloc((size_t)cap * 4), *ru = malloc((size_t)cap * 12);
        long total = 0, hit = 0;
        for (int i = 0; i < n; i++) {
            uint32_t r = (uint32_t)(base + i), kn;
            int e = ref_ngp_march_ray(&rm, r, 0, kstop[r], cap, rk, rs, ru, &kn);
            assert_int_equal(cnt[i], (uint32_t)e);
            hit += e > 0;
            for (int q = 0; q < e; q++) {
                uint32_t j = off[i] + (uint32_t)q;
                assert_int_equal(gr[j], r);
                assert_int_equal(gk[j], rk[q]);
                assert_true(fabsf(gs[j] - rs[q]) <= 1e-6f * fabsf(rs[q]));
                for (int a = 0; a < 3; a++) assert_true(fabsf(gx[(size_t)a * ld + j] - ru[3 * q + a]) <= 1e-6f);
                if (kstop[r] != NGP_K_END) assert_true(rk[q] < kstop[r]);
            }
            total += e;
        }
        assert_int_equal(total, (long)M);
        assert_true(hit > n / 4); /* most rays cross something */
        /* in rounds of at most 3 samples from saved positions: the same samples */
        uint32_t *kpos = calloc((size_t)R, 4);
        cl_mem bkp = clx_alloc_copy(c, kpos, (size_t)R * 4), bal = clx_alloc(c, (size_t)R * 4);
        uint32_t *al = malloc((size_t)R * 4);
        for (int i = 0; i < n; i++) al[i] = (uint32_t)(base + n - 1 - i); /* reversed order */
        clx_write(c, bal, al, (size_t)n * 4);
        uint32_t *seen = calloc((size_t)R, 4);
        for (int round = 0; round < cap; round++) {
            ngp_march(ops(), &mp, n, bal, 0, bkp, bks, 3, 0, bcnt, NULL, NULL, NULL, NULL, 0);
            ngp_scan(ops(), n, bcnt, boff);
            uint32_t m = ngp_scan_total(ops(), n, boff);
            ngp_march(ops(), &mp, n, bal, 0, bkp, bks, 3, 1, boff, sr, sk, ss, sx, ld);
            if (!m) break; /* the write pass above marked the rays that ended */
            clx_read(c, boff, off, ((size_t)n + 1) * 4);
            clx_read(c, sr, gr, m * 4); clx_read(c, sk, gk, m * 4);
            for (int i = 0; i < n; i++) {
                uint32_t r = al[i];
                for (uint32_t j = off[i]; j < off[i + 1]; j++) {
                    uint32_t kn;
                    int e = ref_ngp_march_ray(&rm, r, 0, kstop[r], cap, rk, NULL, NULL, &kn);
                    assert_true((int)seen[r] < e);
                    assert_int_equal(gr[j], r);
                    assert_int_equal(gk[j], rk[seen[r]]);
                    seen[r]++;
                }
            }
        }
        for (int i = 0; i < n; i++) assert_int_equal(seen[base + i], cnt[i]);
        clx_read(c, bkp, kpos, (size_t)R * 4);
        for (int i = 0; i < n; i++) assert_int_equal(kpos[base + i], NGP_K_END);

        /* slots: 5 per ray from step 0, then compacted: the first 5 samples of each ray */
        int S = 5, qld = (int)ngp_ld((size_t)n * S);
        zero_buf(c, bkp, (size_t)R * 4);
        cl_mem qr = clx_alloc(c, (size_t)qld * 4), qk = clx_alloc(c, (size_t)qld * 4), qs = clx_alloc(c, (size_t)qld * 4);
        cl_mem qx = clx_alloc(c, (size_t)qld * 12);
        zero_buf(c, qx, (size_t)qld * 12);
        ngp_march(ops(), &mp, n, bal, 0, bkp, bks, S, 2, bcnt, qr, qk, qs, qx, qld);
        ngp_scan(ops(), n, bcnt, boff);
        uint32_t m5 = ngp_scan_total(ops(), n, boff);
        ngp_compact_slots(ops(), n, S, bcnt, boff, qr, qk, qs, qx, qld, sr, sk, ss, sx, ld);
        clx_read(c, boff, off, ((size_t)n + 1) * 4);
        if (m5) { clx_read(c, sr, gr, m5 * 4); clx_read(c, sk, gk, m5 * 4); clx_read(c, ss, gs, m5 * 4); }
        float *qxh = malloc((size_t)qld * 12);
        clx_read(c, qx, qxh, (size_t)qld * 12);
        for (int i = 0; i < n; i++) {
            uint32_t r = al[i], kn;
            int e = ref_ngp_march_ray(&rm, r, 0, kstop[r], S, rk, rs, NULL, &kn);
            assert_int_equal(off[i + 1] - off[i], (uint32_t)e);
            for (int q = 0; q < e; q++) {
                assert_int_equal(gr[off[i] + q], r);
                assert_int_equal(gk[off[i] + q], rk[q]);
                assert_true(fabsf(gs[off[i] + q] - rs[q]) <= 1e-6f * fabsf(rs[q]));
            }
            for (int q = e; q < S; q++) /* unused slots hold the cube's centre */
                for (int a = 0; a < 3; a++) assert_true(qxh[(size_t)a * qld + (size_t)i * S + q] == 0.5f);
        }
        free(qxh);
        /* the same compaction to rows 16 + offs: the same rows, shifted */
        if (m5) {
            int B = 16, ld2 = (int)ngp_ld((size_t)m5 + 16);
            cl_mem r2 = clx_alloc(c, (size_t)ld2 * 4), k2 = clx_alloc(c, (size_t)ld2 * 4), s2 = clx_alloc(c, (size_t)ld2 * 4);
            cl_mem x2 = clx_alloc(c, (size_t)ld2 * 12);
            ngp_compact_slots_at(ops(), n, S, bcnt, boff, qr, qk, qs, qx, qld, B, r2, k2, s2, x2, ld2);
            uint32_t *h2 = malloc((size_t)m5 * 4);
            float *f2 = malloc((size_t)m5 * 4), *fx = malloc((size_t)m5 * 4);
            clx_read_at(c, r2, (size_t)B * 4, h2, (size_t)m5 * 4);
            assert_memory_equal(h2, gr, (size_t)m5 * 4);
            clx_read_at(c, k2, (size_t)B * 4, h2, (size_t)m5 * 4);
            assert_memory_equal(h2, gk, (size_t)m5 * 4);
            clx_read_at(c, s2, (size_t)B * 4, f2, (size_t)m5 * 4);
            assert_memory_equal(f2, gs, (size_t)m5 * 4);
            for (int a = 0; a < 3; a++) {
                clx_read_at(c, x2, ((size_t)a * ld2 + B) * 4, f2, (size_t)m5 * 4);
                clx_read_at(c, sx, (size_t)a * ld * 4, fx, (size_t)m5 * 4);
                assert_memory_equal(f2, fx, (size_t)m5 * 4);
            }
            clx_free(c, r2); clx_free(c, k2); clx_free(c, s2); clx_free(c, x2);
            free(h2); free(f2); free(fx);
        }
        clx_free(c, qr); clx_free(c, qk); clx_free(c, qs); clx_free(c, qx);
        clx_free(c, bks); clx_free(c, bcnt); clx_free(c, boff); clx_free(c, sr); clx_free(c, sk); clx_free(c, ss);
        clx_free(c, sx); clx_free(c, bkp); clx_free(c, bal);
        free(kstop); free(cnt); free(off); free(gr); free(gk); free(gs); free(gx); free(rk); free(rs); free(ru);
        free(kpos); free(al); free(seen);
    }
    rays_free(&t);
}


/* Unbounded scenes: scene contraction outside the box [-1, 1]^3 and exponential
 * stepping, against the reference. The reference's expf/logf and the device's exp/log
 * may differ in the last bit, which can move a step across a cell face: at least 98%
 * of the rays must give the same steps (in practice all or nearly all), and those the
 * same distances and points. Rounds from saved step positions give exactly the
 * single pass's samples. */
static void test_march_unbounded(void **state) {
    (void)state;
    Clx *c = th_cl();
    int R = th_small() ? 40 : 1500, G = th_small() ? 16 : 64, cap = 4000;
    float *o = malloc((size_t)R * 12), *d = malloc((size_t)R * 12), *nr = malloc((size_t)R * 4), *fr = malloc((size_t)R * 4);
    for (int r = 0; r < R; r++) {
        float rad = r % 5 == 0 ? 0.5f : 3.0f; /* some rays start inside the box */
        float th = 6.2831853f * cn_rng_uniform(21, 0, (uint32_t)r), z = 2 * cn_rng_uniform(21, 1, (uint32_t)r) - 1;
        float rr = sqrtf(1 - z * z);
        float p[3] = {rad * rr * cosf(th), rad * rr * sinf(th), rad * z}, dd[3], l = 0;
        for (int a = 0; a < 3; a++) { dd[a] = 0.6f * (2 * cn_rng_uniform(21, 2 + a, (uint32_t)r) - 1) - p[a]; l += dd[a] * dd[a]; }
        l = sqrtf(l);
        float len = 0.5f + cn_rng_uniform(21, 9, (uint32_t)r);
        for (int a = 0; a < 3; a++) { o[3 * r + a] = p[a]; d[3 * r + a] = dd[a] / l * len; }
        if (r % 7 == 0) d[3 * r + 1] = 0;
        nr[r] = 0.05f / len;
        fr[r] = (r % 3 ? 200.0f : 400.0f) / len;
    }
    int nc = G * G * G;
    uint32_t *bits = calloc((size_t)nc / 32, 4);
    for (int i = 0; i < nc; i++) {
        float x[3] = {((i % G) + 0.5f) / G - 0.5f, ((i / G) % G + 0.5f) / G - 0.5f, (i / (G * G) + 0.5f) / G - 0.5f};
        float m = fmaxf(fmaxf(fabsf(x[0]), fabsf(x[1])), fabsf(x[2]));
        int on = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] < 0.15f * 0.15f || m > 0.45f ||
                 cn_rng_uniform(22, 0, (uint32_t)i) < 0.03f;
        if (on) bits[i >> 5] |= 1u << (i & 31);
    }
    cl_mem bo = clx_alloc_copy(c, o, (size_t)R * 12), bd = clx_alloc_copy(c, d, (size_t)R * 12);
    cl_mem bn = clx_alloc_copy(c, nr, (size_t)R * 4), bf = clx_alloc_copy(c, fr, (size_t)R * 4);
    cl_mem bb = clx_alloc_copy(c, bits, (size_t)nc / 8);
    float dt = 2.0f * sqrtf(3.0f) / 256, cone = log1pf(1.0f / 64);
    NgpMarch mp;
    memset(&mp, 0, sizeof mp);
    mp.o = bo; mp.d = bd; mp.near = bn; mp.far = bf;
    for (int a = 0; a < 3; a++) { mp.bmin[a] = -1; mp.bmax[a] = 1; }
    mp.G = G; mp.bits = bb; mp.st.dt = dt; mp.st.cone = cone; mp.contract = 1; mp.seed = 4; mp.stream = 2; mp.jitter = 1;
    mp.far_min = 300; /* beyond the rays' far for most of them */
    RefMarch rm;
    memset(&rm, 0, sizeof rm);
    rm.o = o; rm.d = d; rm.near = nr; rm.far = fr;
    for (int a = 0; a < 3; a++) { rm.bmin[a] = -1; rm.bmax[a] = 1; }
    rm.G = G; rm.bits = bits; rm.dt = dt; rm.cone = cone; rm.contract = 1; rm.seed = 4; rm.stream = 2; rm.jitter = 1;
    rm.far_min = 300;
    cl_mem bcnt = clx_alloc(c, ((size_t)R + 1) * 4), boff = clx_alloc(c, ((size_t)R + 1) * 4);
    ngp_march(ops(), &mp, R, NULL, 0, NULL, NULL, cap, 0, bcnt, NULL, NULL, NULL, NULL, 0);
    ngp_scan(ops(), R, bcnt, boff);
    uint32_t M = ngp_scan_total(ops(), R, boff);
    int ld = (int)ngp_ld(M ? M : 1);
    cl_mem sr = clx_alloc(c, (size_t)ld * 4), sk = clx_alloc(c, (size_t)ld * 4), ss = clx_alloc(c, (size_t)ld * 4);
    cl_mem sx = clx_alloc(c, (size_t)ld * 12);
    ngp_march(ops(), &mp, R, NULL, 0, NULL, NULL, cap, 1, boff, sr, sk, ss, sx, ld);
    uint32_t *off = malloc(((size_t)R + 1) * 4), *gk = malloc((size_t)ld * 4), *gr = malloc((size_t)ld * 4);
    float *gs = malloc((size_t)ld * 4), *gx = malloc((size_t)ld * 12);
    clx_read(c, boff, off, ((size_t)R + 1) * 4);
    assert_true(M > 0);
    clx_read(c, sk, gk, M * 4); clx_read(c, sr, gr, M * 4); clx_read(c, ss, gs, M * 4); clx_read(c, sx, gx, (size_t)ld * 12);
    uint32_t *rk = malloc((size_t)cap * 4);
    float *rs = malloc((size_t)cap * 4), *ru = malloc((size_t)cap * 12);
    int same = 0;
    long outer = 0, geometric = 0;
    for (int r = 0; r < R; r++) {
        uint32_t kn;
        int e = ref_ngp_march_ray(&rm, (uint32_t)r, 0, NGP_K_END, cap, rk, rs, ru, &kn);
        int n = (int)(off[r + 1] - off[r]), eq = n == e;
        for (int q = 0; eq && q < e; q++) eq = gk[off[r] + q] == rk[q];
        same += eq;
        for (int q = 0; q < n; q++) {
            uint32_t j = off[r] + (uint32_t)q;
            assert_int_equal(gr[j], (uint32_t)r);
            int out = 0;
            for (int a = 0; a < 3; a++) {
                float x = gx[(size_t)a * ld + j];
                assert_true(x >= 0.0f && x <= 1.0f);
                out |= !(x >= 0.25f && x < 0.75f);
                if (eq) assert_true(fabsf(x - ru[3 * q + a]) <= 1e-5f);
            }
            outer += out;
            if (eq) assert_true(fabsf(gs[j] - rs[q]) <= 1e-5f * fabsf(rs[q]));
            if (q > 0) {
                assert_true(gs[j] > gs[j - 1]);
                if (gk[j] == gk[j - 1] + 1) { /* one step: max(dt, cone s) long */
                    float step = gs[j] - gs[j - 1], want = fmaxf(dt, (expf(cone) - 1.0f) * gs[j - 1]);
                    assert_true(fabsf(step - want) <= 0.02f * want + 1e-5f);
                    geometric += step > 1.5f * dt;
                }
            }
        }
    }
    /* the skips never pass an occupied step: every step tested (no skipping) */
    uint32_t *ak = malloc((size_t)cap * 4);
    int brute_same = 0;
    for (int r = 0; r < R; r++) {
        brute_same += as_every_step(&rm, (uint32_t)r, cap, gk + off[r], (int)(off[r + 1] - off[r]), ak);
    }
    free(ak);
    print_message("unbounded march: %d of %d rays step as the reference, %d as every step tested; %u samples, %ld "
                  "outside the box, %ld geometric steps\n", same, R, brute_same, M, outer, geometric);
    assert_true(brute_same >= R - R / 50);
    assert_true(same >= R - R / 50);
    assert_true(outer > 0 && geometric > 0);
    /* in rounds of at most 3 samples from saved positions: exactly the single pass */
    uint32_t *kpos = calloc((size_t)R, 4), *seen = calloc((size_t)R, 4), *al = malloc((size_t)R * 4);
    for (int i = 0; i < R; i++) al[i] = (uint32_t)i;
    cl_mem bkp = clx_alloc_copy(c, kpos, (size_t)R * 4), bal = clx_alloc_copy(c, al, (size_t)R * 4);
    cl_mem tr = clx_alloc(c, (size_t)ld * 4), tk = clx_alloc(c, (size_t)ld * 4), ts = clx_alloc(c, (size_t)ld * 4);
    cl_mem tx = clx_alloc(c, (size_t)ld * 12);
    uint32_t *o2 = malloc(((size_t)R + 1) * 4), *k2 = malloc((size_t)ld * 4);
    float *s2 = malloc((size_t)ld * 4);
    for (int round = 0; round <= cap; round++) {
        ngp_march(ops(), &mp, R, bal, 0, bkp, NULL, 3, 0, bcnt, NULL, NULL, NULL, NULL, 0);
        ngp_scan(ops(), R, bcnt, boff);
        uint32_t m = ngp_scan_total(ops(), R, boff);
        ngp_march(ops(), &mp, R, bal, 0, bkp, NULL, 3, 1, boff, tr, tk, ts, tx, ld);
        if (!m) break;
        clx_read(c, boff, o2, ((size_t)R + 1) * 4);
        clx_read(c, tk, k2, m * 4); clx_read(c, ts, s2, m * 4);
        for (int r = 0; r < R; r++)
            for (uint32_t j = o2[r]; j < o2[r + 1]; j++) {
                assert_true(seen[r] < off[r + 1] - off[r]);
                assert_int_equal(k2[j], gk[off[r] + seen[r]]);
                assert_true(s2[j] == gs[off[r] + seen[r]]);
                seen[r]++;
            }
    }
    for (int r = 0; r < R; r++) assert_int_equal(seen[r], off[r + 1] - off[r]);
    clx_free(c, bo); clx_free(c, bd); clx_free(c, bn); clx_free(c, bf); clx_free(c, bb); clx_free(c, bcnt);
    clx_free(c, boff); clx_free(c, sr); clx_free(c, sk); clx_free(c, ss); clx_free(c, sx); clx_free(c, bkp);
    clx_free(c, bal); clx_free(c, tr); clx_free(c, tk); clx_free(c, ts); clx_free(c, tx);
    free(o); free(d); free(nr); free(fr); free(bits); free(off); free(gk); free(gr); free(gs); free(gx); free(rk);
    free(rs); free(ru); free(kpos); free(seen); free(al); free(o2); free(k2); free(s2);
}

// ---------------------------------------------------------------------------
// absorption

/* cone > 0: exponential stepping, sample q's step max(dt, cone * s_q) */
static void absorb_case(float cone) {
    Clx *c = th_cl();
    int R = th_small() ? 20 : 500, cap = 12;
    float dt = 0.01f, thresh = 1e-4f;
    NgpStep st = {dt, cone};
    /* two alive rays lists entries per ray; sample counts 0..9 per ray this round */
    uint32_t *alive = malloc((size_t)R * 4), *offs = malloc(((size_t)R + 1) * 4), *kpos = malloc((size_t)R * 4);
    uint32_t *live = malloc((size_t)R * 4);
    float *T = malloc((size_t)R * 4);
    offs[0] = 0;
    for (int i = 0; i < R; i++) {
        alive[i] = (uint32_t)(R - 1 - i);
        offs[i + 1] = offs[i] + cn_rng_u32(7, 0, (uint32_t)i) % 10;
    }
    for (int r = 0; r < R; r++) {
        kpos[r] = r % 4 == 0 ? NGP_K_END : 100 + (uint32_t)r;
        live[r] = (uint32_t)r % 5;
        T[r] = r % 9 == 0 ? 5e-5f : 1.0f;
    }
    int M = (int)offs[R];
    float *raw = malloc(((size_t)M + 1) * 4);
    uint32_t *sk = malloc(((size_t)M + 1) * 4);
    float *ssv = malloc(((size_t)M + 1) * 4);
    for (int q = 0; q < M; q++) {
        raw[q] = 8.0f * cn_rng_uniform(7, 1, (uint32_t)q) - 2.0f;
        sk[q] = 10 + (uint32_t)q;
        ssv[q] = 4.0f * cn_rng_uniform(7, 2, (uint32_t)q); /* cone 0.005: steps from dt to 2 dt */
    }
    cl_mem bss = clx_alloc_copy(c, ssv, ((size_t)M + 1) * 4);
    cl_mem ba = clx_alloc_copy(c, alive, (size_t)R * 4), bo = clx_alloc_copy(c, offs, ((size_t)R + 1) * 4);
    cl_mem bsk = clx_alloc_copy(c, sk, ((size_t)M + 1) * 4), braw = clx_alloc_copy(c, raw, ((size_t)M + 1) * 4);
    cl_mem bkp = clx_alloc_copy(c, kpos, (size_t)R * 4), bT = clx_alloc_copy(c, T, (size_t)R * 4);
    cl_mem bl = clx_alloc_copy(c, live, (size_t)R * 4), bks = clx_alloc(c, (size_t)R * 4), bfl = clx_alloc(c, (size_t)R * 4);
    zero_buf(c, bks, (size_t)R * 4);
    ngp_absorb(ops(), R, ba, bo, 0, bsk, bss, braw, st, thresh, cap, bkp, bT, bl, bks, bfl);
    float *gT = malloc((size_t)R * 4);
    uint32_t *gl = malloc((size_t)R * 4), *gks = malloc((size_t)R * 4), *gf = malloc((size_t)R * 4);
    clx_read(c, bT, gT, (size_t)R * 4); clx_read(c, bl, gl, (size_t)R * 4);
    clx_read(c, bks, gks, (size_t)R * 4); clx_read(c, bfl, gf, (size_t)R * 4);
    for (int i = 0; i < R; i++) {
        uint32_t r = alive[i], nl = live[r], ks = 0;
        double t = T[r];
        int done = 0;
        for (uint32_t q = offs[i]; q < offs[i + 1]; q++) {
            if (t < thresh || nl >= (uint32_t)cap) { ks = sk[q]; done = 1; break; }
            t *= exp(-exp(raw[q]) * fmaxf(dt, cone * ssv[q]));
            nl++;
        }
        if (!done && kpos[r] == NGP_K_END) { done = 1; ks = NGP_K_END; }
        else if (!done && (t < thresh || nl >= (uint32_t)cap)) { done = 1; ks = kpos[r]; }
        assert_int_equal(gl[r], nl);
        assert_true(fabs(gT[r] - t) <= 1e-5 * t + 1e-30);
        assert_int_equal(gf[i], (uint32_t)!done);
        if (done) assert_int_equal(gks[r], ks);
    }
    /* the same round in slots of 10 per ray (counts instead of offsets): the same results */
    int S = 10;
    uint32_t *cnt = malloc((size_t)R * 4), *sk2 = calloc((size_t)R * S, 4), *gl2 = malloc((size_t)R * 4);
    uint32_t *gks2 = malloc((size_t)R * 4), *gf2 = malloc((size_t)R * 4);
    float *raw2 = calloc((size_t)R * S, 4), *gT2 = malloc((size_t)R * 4), *ss2 = calloc((size_t)R * S, 4);
    for (int i = 0; i < R; i++) {
        cnt[i] = offs[i + 1] - offs[i];
        for (uint32_t j = 0; j < cnt[i]; j++) {
            sk2[(size_t)i * S + j] = sk[offs[i] + j];
            raw2[(size_t)i * S + j] = raw[offs[i] + j];
            ss2[(size_t)i * S + j] = ssv[offs[i] + j];
        }
    }
    cl_mem bss2 = clx_alloc_copy(c, ss2, (size_t)R * S * 4);
    cl_mem bc = clx_alloc_copy(c, cnt, (size_t)R * 4), bsk2 = clx_alloc_copy(c, sk2, (size_t)R * S * 4);
    cl_mem braw2 = clx_alloc_copy(c, raw2, (size_t)R * S * 4);
    clx_write(c, bT, T, (size_t)R * 4);
    clx_write(c, bl, live, (size_t)R * 4);
    zero_buf(c, bks, (size_t)R * 4);
    ngp_absorb(ops(), R, ba, bc, S, bsk2, bss2, braw2, st, thresh, cap, bkp, bT, bl, bks, bfl);
    clx_read(c, bT, gT2, (size_t)R * 4); clx_read(c, bl, gl2, (size_t)R * 4);
    clx_read(c, bks, gks2, (size_t)R * 4); clx_read(c, bfl, gf2, (size_t)R * 4);
    assert_memory_equal(gT2, gT, (size_t)R * 4);
    assert_memory_equal(gl2, gl, (size_t)R * 4);
    assert_memory_equal(gks2, gks, (size_t)R * 4);
    assert_memory_equal(gf2, gf, (size_t)R * 4);
    /* dense at row B with samp_j (pass A's store): the same results; samp_j = the
     * sample's index in its ray when taken, else K_END; the rows before B untouched */
    {
        int B = 16;
        size_t nq = (size_t)B + (size_t)M + 1;
        uint32_t *skB = calloc(nq, 4), *sjB = malloc(nq * 4), *gj = malloc(nq * 4);
        float *rawB = calloc(nq, 4), *ssB = calloc(nq, 4);
        for (size_t q = 0; q < nq; q++) sjB[q] = 7;
        for (int q = 0; q < M; q++) { skB[B + q] = sk[q]; rawB[B + q] = raw[q]; ssB[B + q] = ssv[q]; }
        cl_mem b_sk = clx_alloc_copy(c, skB, nq * 4), b_raw = clx_alloc_copy(c, rawB, nq * 4);
        cl_mem b_ss = clx_alloc_copy(c, ssB, nq * 4), b_sj = clx_alloc_copy(c, sjB, nq * 4);
        clx_write(c, bT, T, (size_t)R * 4);
        clx_write(c, bl, live, (size_t)R * 4);
        zero_buf(c, bks, (size_t)R * 4);
        ngp_absorb_at(ops(), R, ba, bo, 0, B, b_sk, b_ss, b_raw, b_sj, st, thresh, cap, bkp, bT, bl, bks, bfl);
        clx_read(c, bT, gT2, (size_t)R * 4); clx_read(c, bl, gl2, (size_t)R * 4);
        clx_read(c, bks, gks2, (size_t)R * 4); clx_read(c, bfl, gf2, (size_t)R * 4);
        clx_read(c, b_sj, gj, nq * 4);
        assert_memory_equal(gT2, gT, (size_t)R * 4);
        assert_memory_equal(gl2, gl, (size_t)R * 4);
        assert_memory_equal(gks2, gks, (size_t)R * 4);
        assert_memory_equal(gf2, gf, (size_t)R * 4);
        for (int q = 0; q < B; q++) assert_int_equal(gj[q], 7u);
        for (int i = 0; i < R; i++) {
            uint32_t r = alive[i], j = live[r], taken = gl[r] - live[r];
            for (uint32_t q = offs[i]; q < offs[i + 1]; q++)
                assert_int_equal(gj[B + q], q - offs[i] < taken ? j + (q - offs[i]) : NGP_K_END);
        }
        /* renders' weights (min_w > 0): the same T, live, kstop and flags, bit for bit;
         * each taken sample's weight T (1 - exp(-sigma dt)) summed into acc_a (w s into
         * acc_d) onto what they held; skipped (samp_j = K_END, acc_s += w) while the
         * ray's skipped weight acc_s + w stays below min_w, else samp_j = the next
         * coloured index (ncol[r]++) with w_out = w (and K_END for the samples not taken) */
        {
            const float min_w = 0.05f;
            uint32_t *nc0 = malloc((size_t)R * 4), *gnc = malloc((size_t)R * 4);
            float *aa0 = malloc((size_t)R * 4), *ad0 = malloc((size_t)R * 4), *gaa = malloc((size_t)R * 4);
            float *gad = malloc((size_t)R * 4), *wo = malloc(nq * 4), *gwo = malloc(nq * 4);
            float *as0 = malloc((size_t)R * 4), *gas = malloc((size_t)R * 4);
            for (int r = 0; r < R; r++) {
                nc0[r] = (uint32_t)r % 3; aa0[r] = 0.25f; ad0[r] = 0.5f;
                as0[r] = r % 2 ? 0.0f : 0.0125f;
            }
            for (size_t q = 0; q < nq; q++) { sjB[q] = 7; wo[q] = -1.0f; }
            cl_mem b_nc = clx_alloc_copy(c, nc0, (size_t)R * 4), b_aa = clx_alloc_copy(c, aa0, (size_t)R * 4);
            cl_mem b_ad = clx_alloc_copy(c, ad0, (size_t)R * 4), b_wo = clx_alloc_copy(c, wo, nq * 4);
            cl_mem b_as = clx_alloc_copy(c, as0, (size_t)R * 4);
            clx_write(c, b_sj, sjB, nq * 4);
            clx_write(c, bT, T, (size_t)R * 4);
            clx_write(c, bl, live, (size_t)R * 4);
            zero_buf(c, bks, (size_t)R * 4);
            NgpAbsorbW aw = {min_w, b_nc, b_aa, b_ad, b_as, b_wo};
            ngp_absorb_w(ops(), R, ba, bo, 0, B, b_sk, b_ss, b_raw, b_sj, st, thresh, cap, bkp, bT, bl, bks, bfl, &aw);
            clx_read(c, bT, gT2, (size_t)R * 4); clx_read(c, bl, gl2, (size_t)R * 4);
            clx_read(c, bks, gks2, (size_t)R * 4); clx_read(c, bfl, gf2, (size_t)R * 4);
            clx_read(c, b_sj, gj, nq * 4); clx_read(c, b_nc, gnc, (size_t)R * 4);
            clx_read(c, b_aa, gaa, (size_t)R * 4); clx_read(c, b_ad, gad, (size_t)R * 4);
            clx_read(c, b_wo, gwo, nq * 4); clx_read(c, b_as, gas, (size_t)R * 4);
            assert_memory_equal(gT2, gT, (size_t)R * 4);
            assert_memory_equal(gl2, gl, (size_t)R * 4);
            assert_memory_equal(gks2, gks, (size_t)R * 4);
            assert_memory_equal(gf2, gf, (size_t)R * 4);
            for (int q = 0; q < B; q++) { assert_int_equal(gj[q], 7u); assert_true(gwo[q] == -1.0f); }
            int ncoloured = 0, nskipped = 0;
            for (int i = 0; i < R; i++) {
                uint32_t r = alive[i], taken = gl[r] - live[r], nc = nc0[r];
                double t = T[r], A = aa0[r], D = ad0[r], S = as0[r];
                for (uint32_t q = offs[i]; q < offs[i + 1]; q++) {
                    uint32_t qq = (uint32_t)B + q;
                    if (q - offs[i] >= taken) {
                        assert_int_equal(gj[qq], NGP_K_END);
                        continue;
                    }
                    double e = exp(-exp(raw[q]) * fmaxf(dt, cone * ssv[q])), w = t * (1 - e);
                    A += w;
                    D += w * ssv[q];
                    t *= e;
                    if (fabs(S + w - min_w) < 2e-6 * min_w) fail_msg("a weight %g at the threshold: change the data", w);
                    if (S + w >= min_w) {
                        assert_int_equal(gj[qq], nc++);
                        assert_true(fabs(gwo[qq] - w) <= 1e-4 * w); /* (1 - exp(-x): float rounding of e near 1) */
                        ncoloured++;
                    } else {
                        S += w;
                        assert_int_equal(gj[qq], NGP_K_END);
                        assert_true(gwo[qq] == -1.0f);
                        nskipped++;
                    }
                }
                assert_int_equal(gnc[r], nc);
                assert_true(fabs(gaa[r] - A) <= 1e-4 * A);
                assert_true(fabs(gad[r] - D) <= 1e-4 * D);
                assert_true(fabs(gas[r] - S) <= 1e-4 * S);
            }
            assert_true(ncoloured > 0 && nskipped > 0); /* both kinds were tested */
            clx_free(c, b_nc); clx_free(c, b_aa); clx_free(c, b_ad); clx_free(c, b_wo); clx_free(c, b_as);
            free(nc0); free(gnc); free(aa0); free(ad0); free(gaa); free(gad); free(wo); free(gwo); free(as0); free(gas);
        }
        clx_free(c, b_sk); clx_free(c, b_raw); clx_free(c, b_ss); clx_free(c, b_sj);
        free(skB); free(sjB); free(gj); free(rawB); free(ssB);
    }
    clx_free(c, bc); clx_free(c, bsk2); clx_free(c, braw2); clx_free(c, bss2); clx_free(c, bss);
    free(cnt); free(sk2); free(gl2); free(gks2); free(gf2); free(raw2); free(gT2); free(ss2); free(ssv);
    clx_free(c, ba); clx_free(c, bo); clx_free(c, bsk); clx_free(c, braw); clx_free(c, bkp); clx_free(c, bT);
    clx_free(c, bl); clx_free(c, bks); clx_free(c, bfl);
    free(alive); free(offs); free(kpos); free(live); free(T); free(raw); free(sk); free(gT); free(gl); free(gks); free(gf);
}

static void test_absorb(void **state) {
    (void)state;
    absorb_case(0.0f);
}

static void test_absorb_cone(void **state) {
    (void)state;
    absorb_case(0.005f);
}

// ---------------------------------------------------------------------------
// occupancy update

static void test_occupancy_update(void **state) {
    (void)state;
    Clx *c = th_cl();
    int G = th_small() ? 8 : 64, nc = G * G * G, nw = nc / 32;
    float dt = 0.01f, decay = 0.95f;
    /* points: every cell (mode 0), then random (mode 1) and occupied-list (mode 2) picks */
    int ld = (int)ngp_ld((size_t)nc);
    cl_mem cell = clx_alloc(c, (size_t)ld * 4), x = clx_alloc(c, (size_t)ld * 12);
    zero_buf(c, x, (size_t)ld * 12);
    ngp_occ_points(ops(), nc, 0, 0, 1, 2, G, NULL, NULL, cell, x, ld);
    uint32_t *gc = malloc((size_t)ld * 4);
    float *gx = malloc((size_t)ld * 12);
    clx_read(c, cell, gc, (size_t)nc * 4);
    clx_read(c, x, gx, (size_t)ld * 12);
    for (int i = 0; i < nc; i++) {
        assert_int_equal(gc[i], (uint32_t)i);
        int xyz[3] = {i % G, (i / G) % G, i / (G * G)};
        for (int a = 0; a < 3; a++) {
            float v = gx[(size_t)a * ld + i] * G;
            assert_true(v >= xyz[a] && v <= xyz[a] + 1);
        }
    }
    /* raw log-densities per point, splat (max per cell) with duplicates */
    int n = nc + nc / 2;
    float *raw = malloc((size_t)n * 4);
    uint32_t *cells = malloc((size_t)n * 4);
    for (int i = 0; i < n; i++) {
        cells[i] = i < nc && i % 13 != 0 ? (uint32_t)i : cn_rng_u32(8, 0, (uint32_t)i) % (uint32_t)nc;
        float u = cn_rng_uniform(8, 1, (uint32_t)i);
        raw[i] = u < 0.7f ? -8.0f + u : 6.0f * u; /* mostly empty */
    }
    float *occ = malloc((size_t)nc * 4), *ref = malloc((size_t)nc * 4);
    for (int i = 0; i < nc; i++) occ[i] = i % 11 == 0 ? -1.0f : cn_rng_uniform(8, 2, (uint32_t)i) * 0.02f; /* -1: never measured */
    cl_mem bcell = clx_alloc_copy(c, cells, (size_t)n * 4), braw = clx_alloc_copy(c, raw, (size_t)n * 4);
    cl_mem bocc = clx_alloc_copy(c, occ, (size_t)nc * 4), btmp = clx_alloc(c, (size_t)nc * 4);
    zero_buf(c, btmp, (size_t)nc * 4);
    ngp_occ_splat(ops(), n, bcell, braw, dt, btmp);
    ngp_occ_ema(ops(), nc, bocc, btmp, decay);
    /* measured cells: max(decay occ, new values); unmeasured ones take their first
     * value, or stay unmeasured */
    for (int i = 0; i < nc; i++) ref[i] = occ[i] < 0 ? -1.0f : occ[i] * decay;
    for (int i = 0; i < n; i++) {
        float v = expf(raw[i]) * dt;
        if (v > ref[cells[i]]) ref[cells[i]] = v;
    }
    float *got = malloc((size_t)nc * 4);
    clx_read(c, bocc, got, (size_t)nc * 4);
    assert_true(th_allclose("occ ema", got, ref, (size_t)nc, 0, 2e-6));
    uint32_t *tmp = malloc((size_t)nc * 4);
    clx_read(c, btmp, tmp, (size_t)nc * 4);
    for (int i = 0; i < nc; i++) assert_int_equal(tmp[i], 0u);
    /* mean, bits, list: bit for bit against the reference's blocked sum */
    cl_mem bsum_b = clx_alloc(c, ((size_t)nc / 256 + 1) * 4), bsum = clx_alloc(c, 4);
    cl_mem bbits = clx_alloc(c, (size_t)nw * 4), bw = clx_alloc(c, (size_t)nw * 4), bwo = clx_alloc(c, ((size_t)nw + 1) * 4);
    cl_mem blist = clx_alloc(c, (size_t)nc * 4);
    ngp_fsum(ops(), nc, bocc, bsum_b, bsum);
    ngp_occ_bits(ops(), nc, bocc, bsum, 0.01f, bbits, bw);
    uint32_t *bits = malloc((size_t)nw * 4), *rbits = malloc((size_t)nw * 4);
    clx_read(c, bbits, bits, (size_t)nw * 4);
    ref_ngp_occ_bits(nc, got, 0.01f, rbits);
    assert_memory_equal(bits, rbits, (size_t)nw * 4);
    ngp_scan(ops(), nw, bw, bwo);
    uint32_t nocc = ngp_scan_total(ops(), nw, bwo);
    ngp_occ_list(ops(), nw, bbits, bwo, blist);
    uint32_t *list = malloc((size_t)nc * 4), q = 0;
    clx_read(c, blist, list, (size_t)nc * 4);
    for (int i = 0; i < nc; i++)
        if ((rbits[i >> 5] >> (i & 31)) & 1) assert_int_equal(list[q++], (uint32_t)i);
    assert_int_equal(q, nocc);
    assert_true(nocc > 0 && nocc < (uint32_t)nc);
    /* mode 2 picks only occupied cells; mode 1 any */
    cl_mem bno = clx_alloc_copy(c, &nocc, 4);
    ngp_occ_points(ops(), 1000 < nc ? 1000 : nc, 2, 0, 4, 6, G, blist, bno, cell, x, ld);
    clx_read(c, cell, gc, 1000 < nc ? 4000 : (size_t)nc * 4);
    for (int i = 0; i < (1000 < nc ? 1000 : nc); i++) assert_true((rbits[gc[i] >> 5] >> (gc[i] & 31)) & 1);
    /* an empty grid (sum 0) marks every cell */
    zero_buf(c, bocc, (size_t)nc * 4);
    ngp_fsum(ops(), nc, bocc, bsum_b, bsum);
    ngp_occ_bits(ops(), nc, bocc, bsum, 0.01f, bbits, bw);
    clx_read(c, bbits, bits, (size_t)nw * 4);
    for (int w = 0; w < nw; w++) assert_int_equal(bits[w], 0xffffffffu);
    cl_mem ms[] = {cell, x, bcell, braw, bocc, btmp, bsum_b, bsum, bbits, bw, bwo, blist, bno};
    for (size_t i = 0; i < sizeof ms / sizeof *ms; i++) clx_free(c, ms[i]);
    free(gc); free(gx); free(raw); free(cells); free(occ); free(ref); free(got); free(tmp); free(bits); free(rbits);
    free(list);
}

// ---------------------------------------------------------------------------
// the march on grids of many kinds: one pass and rounds (bit for bit), the plain-C
// reference, and every step tested

/* A G^3 bitfield: 0 empty, 1 full, 2-4 random cells (p 0.002, 0.02, 0.2), 5 a ball and
 * a slab, 6 a thin spherical shell and a few random cells, 7 random clusters. */
static void grid_make(uint32_t *bits, int G, int kind, uint32_t seed) {
    long nc = (long)G * G * G;
    memset(bits, 0, (size_t)(nc / 32) * 4);
    for (long i = 0; i < nc; i++) {
        int x = (int)(i % G), y = (int)(i / G % G), z = (int)(i / ((long)G * G));
        float u[3] = {(x + 0.5f) / G - 0.5f, (y + 0.5f) / G - 0.5f, (z + 0.5f) / G - 0.5f};
        float r2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2], p = cn_rng_uniform(seed, 0, (uint32_t)i);
        int on = 0;
        switch (kind) {
        case 1: on = 1; break;
        case 2: on = p < 0.002f; break;
        case 3: on = p < 0.02f; break;
        case 4: on = p < 0.2f; break;
        case 5: on = r2 < 0.09f || fabsf(u[2] + 0.3f) < 0.03f; break;
        case 6: on = (r2 > 0.33f * 0.33f && r2 < 0.35f * 0.35f) || p < 0.001f; break;
        case 7: on = cn_rng_uniform(seed, 1, (uint32_t)(x / 5 + 13 * (y / 5) + 169 * (z / 5))) < 0.08f && p < 0.6f; break;
        default: break;
        }
        if (on) bits[i >> 5] |= 1u << (i & 31);
    }
}

typedef struct {
    int R;
    float *o, *d, *near, *far;
    cl_mem bo, bd, bn, bf;
} RaySet;

/* Rays towards the box [-h, h]^3 from a sphere of radius rad (every 5th from inside
 * the box, from distance 0), unnormalised directions; some with a component that is
 * zero or tiny (1e-3 .. 1e-7: nearly parallel to a face), along an axis, or through
 * the centre. */
static void rayset_make(RaySet *t, int R, float h, float rad, float nearv, float farv, uint32_t seed, int host_only) {
    Clx *c = th_cl();
    t->R = R;
    t->o = malloc((size_t)R * 12); t->d = malloc((size_t)R * 12);
    t->near = malloc((size_t)R * 4); t->far = malloc((size_t)R * 4);
    for (int r = 0; r < R; r++) {
        uint32_t ur = (uint32_t)r;
        float th = 6.2831853f * cn_rng_uniform(seed, 0, ur), z = 2 * cn_rng_uniform(seed, 1, ur) - 1;
        float rr = sqrtf(1 - z * z), ro = r % 5 == 0 ? 0.6f * h : rad;
        float p[3] = {ro * rr * cosf(th), ro * rr * sinf(th), ro * z}, dd[3], l = 0;
        for (int a = 0; a < 3; a++) { dd[a] = 0.8f * h * (2 * cn_rng_uniform(seed, 2 + a, ur) - 1) - p[a]; l += dd[a] * dd[a]; }
        for (int a = 0; a < 3; a++) dd[a] /= sqrtf(l);
        int ax = r % 3;
        if (r % 7 == 0) dd[ax] = 0;
        if (r % 11 == 1) dd[ax] = dd[ax] < 0 ? -1e-3f : 1e-3f;
        if (r % 13 == 2) dd[ax] = 1e-5f;
        if (r % 17 == 3) dd[ax] = -1e-7f;
        if (r % 19 == 4) { dd[ax] = 0; dd[(ax + 1) % 3] = 0; dd[(ax + 2) % 3] = p[(ax + 2) % 3] > 0 ? -1.0f : 1.0f; }
        if (r % 23 == 5) for (int a = 0; a < 3; a++) dd[a] = -p[a]; /* through the centre */
        float len = 0.5f + cn_rng_uniform(seed, 9, ur), n2 = 0;
        for (int a = 0; a < 3; a++) n2 += dd[a] * dd[a];
        if (!(n2 > 0)) { dd[0] = 1; n2 = 1; }
        for (int a = 0; a < 3; a++) { t->o[3 * r + a] = p[a]; t->d[3 * r + a] = dd[a] / sqrtf(n2) * len; }
        t->near[r] = (r % 5 == 0 ? 0.0f : nearv) / len;
        t->far[r] = farv / len;
    }
    t->bo = t->bd = t->bn = t->bf = NULL;
    if (host_only) return;
    t->bo = clx_alloc_copy(c, t->o, (size_t)R * 12);
    t->bd = clx_alloc_copy(c, t->d, (size_t)R * 12);
    t->bn = clx_alloc_copy(c, t->near, (size_t)R * 4);
    t->bf = clx_alloc_copy(c, t->far, (size_t)R * 4);
}

static void rayset_free(RaySet *t) {
    Clx *c = th_cl();
    if (t->bo) { clx_free(c, t->bo); clx_free(c, t->bd); clx_free(c, t->bn); clx_free(c, t->bf); }
    free(t->o); free(t->d); free(t->near); free(t->far);
}


/* One pass (counts with kstop, samples, kpos), then rounds of S slots from saved
 * positions (every ray every round, in reversed order): each ray's slots over the
 * rounds are its samples of the pass, in order, bit for bit, and the rounds end where
 * the pass did. Returns the samples of the pass; cnt_out = the counts, *k_out and *s_out
 * (the caller frees them) = the pass's steps and distances, ray after ray. */
static uint32_t march_rounds(const NgpMarch *mp, int R, const uint32_t *kstop, int cap, int S, uint32_t *cnt_out,
                             uint32_t **k_out, float **s_out) {
    Clx *c = th_cl();
    cl_mem bks = clx_alloc_copy(c, kstop, (size_t)R * 4), cnt = clx_alloc(c, ((size_t)R + 1) * 4);
    cl_mem off = clx_alloc(c, ((size_t)R + 1) * 4);
    ngp_march(ops(), mp, R, NULL, 0, NULL, bks, cap, 0, cnt, NULL, NULL, NULL, NULL, 0);
    ngp_scan(ops(), R, cnt, off);
    uint32_t M = ngp_scan_total(ops(), R, off);
    clx_read(c, cnt, cnt_out, (size_t)R * 4);
    int ld = (int)ngp_ld(M ? M : 1);
    uint32_t *zero = calloc((size_t)R, 4), *ho = malloc(((size_t)R + 1) * 4), *kend = malloc((size_t)R * 4);
    cl_mem sr = clx_alloc(c, (size_t)ld * 4), sk = clx_alloc(c, (size_t)ld * 4), ss = clx_alloc(c, (size_t)ld * 4);
    cl_mem sx = clx_alloc(c, (size_t)ld * 12), kp = clx_alloc_copy(c, zero, (size_t)R * 4);
    ngp_march(ops(), mp, R, NULL, 0, kp, bks, cap, 1, off, sr, sk, ss, sx, ld);
    uint32_t *pk = malloc((size_t)ld * 4), *pr = malloc((size_t)ld * 4);
    float *ps = malloc((size_t)ld * 4), *px = malloc((size_t)ld * 12);
    clx_read(c, off, ho, ((size_t)R + 1) * 4);
    clx_read(c, kp, kend, (size_t)R * 4);
    if (M) {
        clx_read(c, sr, pr, (size_t)M * 4); clx_read(c, sk, pk, (size_t)M * 4); clx_read(c, ss, ps, (size_t)M * 4);
        clx_read(c, sx, px, (size_t)ld * 12);
    }
    for (int r = 0; r < R; r++)
        for (uint32_t q = ho[r]; q < ho[r + 1]; q++) assert_int_equal(pr[q], (uint32_t)r);
    /* rounds */
    uint32_t *al = malloc((size_t)R * 4), *hc = malloc((size_t)R * 4), *seen = calloc((size_t)R, 4);
    for (int i = 0; i < R; i++) al[i] = (uint32_t)(R - 1 - i);
    cl_mem bal = clx_alloc_copy(c, al, (size_t)R * 4);
    int qld = (int)ngp_ld((size_t)R * S);
    cl_mem qr = clx_alloc(c, (size_t)qld * 4), qk = clx_alloc(c, (size_t)qld * 4), qs = clx_alloc(c, (size_t)qld * 4);
    cl_mem qx = clx_alloc(c, (size_t)qld * 12);
    uint32_t *gr = malloc((size_t)qld * 4), *gk = malloc((size_t)qld * 4);
    float *gs = malloc((size_t)qld * 4), *gx = malloc((size_t)qld * 12);
    clx_write(c, kp, zero, (size_t)R * 4);
    long seen_all = 0;
    for (int round = 0; round <= cap; round++) {
        ngp_march(ops(), mp, R, bal, 0, kp, bks, S, 2, cnt, qr, qk, qs, qx, qld);
        clx_read(c, cnt, hc, (size_t)R * 4);
        clx_read(c, qr, gr, (size_t)R * S * 4); clx_read(c, qk, gk, (size_t)R * S * 4);
        clx_read(c, qs, gs, (size_t)R * S * 4); clx_read(c, qx, gx, (size_t)qld * 12);
        long n = 0;
        for (int i = 0; i < R; i++) {
            uint32_t r = al[i];
            assert_true(hc[i] <= (uint32_t)S);
            for (uint32_t e = 0; e < hc[i]; e++) {
                size_t q = (size_t)i * S + e, p = ho[r] + seen[r];
                assert_true(seen[r] < cnt_out[r]);
                assert_int_equal(gr[q], r);
                assert_int_equal(gk[q], pk[p]);
                assert_memory_equal(&gs[q], &ps[p], 4);
                for (int a = 0; a < 3; a++) assert_memory_equal(&gx[(size_t)a * qld + q], &px[(size_t)a * ld + p], 4);
                seen[r]++;
            }
            n += hc[i];
        }
        if (!n) break;
        seen_all += n;
    }
    assert_int_equal(seen_all, (long)M);
    uint32_t *kr = malloc((size_t)R * 4);
    clx_read(c, kp, kr, (size_t)R * 4);
    assert_memory_equal(kr, kend, (size_t)R * 4);
    clx_free(c, bks); clx_free(c, cnt); clx_free(c, off); clx_free(c, sr); clx_free(c, sk); clx_free(c, ss);
    clx_free(c, sx); clx_free(c, kp); clx_free(c, bal); clx_free(c, qr); clx_free(c, qk); clx_free(c, qs);
    clx_free(c, qx);
    free(zero); free(ho); free(kend); free(pr); free(px); free(al); free(hc); free(seen);
    free(gr); free(gk); free(gs); free(gx); free(kr);
    *k_out = pk;
    *s_out = ps;
    return M;
}

/* One grid: one pass and rounds on the device (march_rounds), and with exact_ref the
 * device = the reference for every ray (counts, steps, next step; distances within
 * 1e-6); the reference = every step tested, counted in *same of *rays. Adds the
 * reference's cell walks and the samples. */
static void grid_case(const NgpMarch *mp, const RefMarch *rm0, int R, int cap, int S, int exact_ref, long *walks,
                      long *samples, long *same, long *rays) {
    uint32_t *kstop = malloc((size_t)R * 4), *cnt = malloc((size_t)R * 4);
    for (int r = 0; r < R; r++) kstop[r] = r % 5 == 0 ? 40 + (uint32_t)r % 30 : NGP_K_END;
    uint32_t *gk;
    float *gs;
    uint32_t M = march_rounds(mp, R, kstop, cap, S, cnt, &gk, &gs);
    *samples += M;
    RefMarch r0 = *rm0;
    r0.walks = walks;
    uint32_t *k0 = malloc((size_t)cap * 4), *ka = malloc((size_t)cap * 4);
    float *s0 = malloc((size_t)cap * 4);
    uint32_t q0 = 0;
    for (int r = 0; r < R; r++) {
        uint32_t kn0;
        int e0 = ref_ngp_march_ray(&r0, (uint32_t)r, 0, kstop[r], cap, k0, s0, NULL, &kn0);
        if (exact_ref) {
            assert_int_equal(cnt[r], (uint32_t)e0);
            for (int q = 0; q < e0; q++) {
                assert_int_equal(gk[q0 + q], k0[q]);
                assert_true(fabsf(gs[q0 + q] - s0[q]) <= 1e-6f * fabsf(s0[q]));
            }
        }
        if (kstop[r] == NGP_K_END) {
            *same += as_every_step(&r0, (uint32_t)r, cap, k0, e0, ka);
            (*rays)++;
        }
        q0 += cnt[r];
    }
    free(kstop); free(cnt); free(k0); free(ka); free(s0); free(gk); free(gs);
}

/* The device's and the reference's march arguments for the same rays of t, a box
 * [-box, box]^3 and the grid (bb on the device, bits on the host). */
static void march_args(const RaySet *t, float box, int G, cl_mem bb, uint32_t *bits, float dt, float cone,
                       int contract, float far_min, uint32_t seed, uint32_t stream, int jitter, NgpMarch *mp,
                       RefMarch *rm) {
    memset(mp, 0, sizeof *mp);
    mp->o = t->bo; mp->d = t->bd; mp->near = t->bn; mp->far = t->bf;
    for (int a = 0; a < 3; a++) { mp->bmin[a] = -box; mp->bmax[a] = box; }
    mp->G = G; mp->bits = bb; mp->st.dt = dt; mp->st.cone = cone;
    mp->contract = contract; mp->far_min = far_min; mp->seed = seed; mp->stream = stream;
    mp->jitter = jitter;
    memset(rm, 0, sizeof *rm);
    rm->o = t->o; rm->d = t->d; rm->near = t->near; rm->far = t->far;
    for (int a = 0; a < 3; a++) { rm->bmin[a] = -box; rm->bmax[a] = box; }
    rm->G = G; rm->bits = bits; rm->dt = dt; rm->cone = cone; rm->contract = contract; rm->far_min = far_min;
    rm->seed = seed; rm->stream = stream; rm->jitter = jitter;
}

/* Bounded scenes: grids of every kind, with and without jitter, uniform and
 * exponential steps: one pass = rounds, the device = the reference, the reference =
 * every step tested. */
static void test_march_grids(void **state) {
    (void)state;
    Clx *c = th_cl();
    int small = th_small(), G = small ? 16 : 64, R = small ? 60 : 3000, cap = 4000, S = small ? 24 : 4;
    RaySet t;
    rayset_make(&t, R, 1.5f, 4.0f, 2.0f, 6.0f, 41, 0);
    int nw = G * G * G / 32;
    uint32_t *bits = malloc((size_t)nw * 4);
    cl_mem bb = clx_alloc(c, (size_t)nw * 4);
    long walks = 0, samples = 0, same = 0, rays = 0;
    int kinds_small[] = {0, 3, 5, 7}, nk = small ? 4 : 8;
    for (int ki = 0; ki < nk; ki++) {
        int kind = small ? kinds_small[ki] : ki;
        grid_make(bits, G, kind, 50 + (uint32_t)kind);
        clx_write(c, bb, bits, (size_t)nw * 4);
        for (int v = 1; v <= 3; v++) {
            int variant = ki + v; /* jitter and cone vary over the cases */
            NgpMarch mp;
            RefMarch rm;
            march_args(&t, 1.5f, G, bb, bits, sqrtf(27.0f) / (float)(8 * G),
                        variant % 3 == 2 ? log1pf(1.0f / 32) : 0.0f, 0, 0.0f, 7, (uint32_t)kind, variant % 2, &mp, &rm);
            grid_case(&mp, &rm, R, cap, S, 1, &walks, &samples, &same, &rays);
        }
    }
    print_message("bounded march: %ld samples, one pass = rounds = the reference; %ld cell walks; %ld of %ld rays "
                  "step as every step tested\n", samples, walks, same, rays);
    assert_true(walks > 10 * R);
    assert_true(same >= rays - rays / 1000);
    clx_free(c, bb);
    free(bits);
    rayset_free(&t);
}

/* Unbounded scenes: contraction, exponential steps, a 64^3 grid (inner region cells
 * 16..47): one pass = rounds; device and reference agree as in test_march_unbounded
 * (checked there), the reference = every step tested. */
static void test_march_grids_unbounded(void **state) {
    (void)state;
    Clx *c = th_cl();
    int small = th_small(), G = small ? 32 : 64, R = small ? 40 : 1500, cap = 6000, S = small ? 32 : 6;
    RaySet t;
    rayset_make(&t, R, 1.0f, 3.0f, 0.05f, 200.0f, 43, 0);
    int nw = G * G * G / 32;
    uint32_t *bits = malloc((size_t)nw * 4);
    cl_mem bb = clx_alloc(c, (size_t)nw * 4);
    long walks = 0, samples = 0, same = 0, rays = 0;
    int kinds_small[] = {3, 6}, nk = small ? 2 : 7;
    for (int ki = 0; ki < nk; ki++) {
        int kind = small ? kinds_small[ki] : ki + 1;
        grid_make(bits, G, kind, 60 + (uint32_t)kind);
        clx_write(c, bb, bits, (size_t)nw * 4);
        for (int v = 1; v <= (small ? 2 : 3); v++) {
            NgpMarch mp;
            RefMarch rm;
            march_args(&t, 1.0f, G, bb, bits, 2.0f * sqrtf(3.0f) / (float)(4 * G), log1pf(1.0f / 64), 1, 300.0f, 4,
                        (uint32_t)kind, (ki + v) % 2, &mp, &rm);
            grid_case(&mp, &rm, R, cap, S, 0, &walks, &samples, &same, &rays);
        }
    }
    print_message("unbounded march: %ld samples, one pass = rounds; the reference took %ld cell walks in the inner "
                  "region; %ld of %ld rays step as every step tested\n", samples, walks, same, rays);
    assert_true(walks > R);
    assert_true(same >= rays - rays / 100);
    clx_free(c, bb);
    free(bits);
    rayset_free(&t);
}

/* The reference alone on many more rays (a 128^3 grid as lego's, its step; contracted
 * as an unbounded capture's): the cell walk = every step tested. */
static void test_march_ref_many(void **state) {
    (void)state;
    if (th_small()) { skip(); }
    int G = 128, R = 20000, cap = 3000, nw = G * G * G / 32;
    uint32_t *bits = malloc((size_t)nw * 4);
    long walks = 0, samples = 0, same[2] = {0, 0}, rays[2] = {0, 0};
    uint32_t *k0 = malloc((size_t)cap * 4), *ka = malloc((size_t)cap * 4);
    for (int contract = 0; contract < 2; contract++) {
        float h = contract ? 1.0f : 1.5f;
        RaySet t;
        rayset_make(&t, R, h, contract ? 3.0f : 4.0f, contract ? 0.05f : 2.0f, contract ? 200.0f : 6.0f,
                    70 + (uint32_t)contract, 1);
        int kinds[] = {2, 3, 5, 6, 7};
        for (int ki = 0; ki < 5; ki++) {
            grid_make(bits, G, kinds[ki], 80 + (uint32_t)ki);
            RefMarch r0;
            memset(&r0, 0, sizeof r0);
            r0.o = t.o; r0.d = t.d; r0.near = t.near; r0.far = t.far;
            for (int a = 0; a < 3; a++) { r0.bmin[a] = -h; r0.bmax[a] = h; }
            r0.G = G; r0.bits = bits; r0.dt = contract ? 2.0f * sqrtf(3.0f) / 1024 : sqrtf(27.0f) / 1024;
            r0.cone = contract ? log1pf(1.0f / 256) : (ki == 4 ? log1pf(1.0f / 64) : 0.0f);
            r0.contract = contract; r0.far_min = contract ? 300 : 0; r0.seed = 9; r0.stream = (uint32_t)ki;
            r0.jitter = ki % 2;
            r0.walks = &walks;
            for (int r = 0; r < R; r++) {
                uint32_t kn0;
                int e0 = ref_ngp_march_ray(&r0, (uint32_t)r, 0, NGP_K_END, cap, k0, NULL, NULL, &kn0);
                same[contract] += as_every_step(&r0, (uint32_t)r, cap, k0, e0, ka);
                rays[contract]++;
                samples += e0;
            }
        }
        rayset_free(&t);
    }
    print_message("reference, %d rays x 10 grids: %ld samples, %ld cell walks; %ld of %ld bounded and %ld of %ld "
                  "contracted rays step as every step tested\n", R, samples, walks, same[0], rays[0], same[1], rays[1]);
    assert_true(walks > R);
    for (int k = 0; k < 2; k++) assert_true(same[k] >= rays[k] - rays[k] / 1000);
    free(bits); free(k0); free(ka);
}

static int teardown(void **state) {
    (void)state;
    ngp_ops_free(ops());
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_scan_compact),
        cmocka_unit_test(test_march),
        cmocka_unit_test(test_march_unbounded),
        cmocka_unit_test(test_march_grids),
        cmocka_unit_test(test_march_grids_unbounded),
        cmocka_unit_test(test_march_ref_many),
        cmocka_unit_test(test_absorb),
        cmocka_unit_test(test_absorb_cone),
        cmocka_unit_test(test_occupancy_update),
    };
    return cmocka_run_group_tests_name("occgrid", tests, NULL, teardown);
}
