/* ngp_bench.c - the fast mode's bench rows (ngp_ops.h: ngp_bench_rows): throughput
 * of each stage (hash-grid encoding and its backward, the MLPs, marching) on
 * synthetic inputs, and whole training steps and renders of a fresh model on rays
 * into the Blender box. Each figure is the best of a few runs after a warm-up. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../train/config.h"
#include "../util/util.h"
#include "model.h"
#include "ngp_ops.h"

typedef struct Bench {
    NgpBenchRow *rows;
    int n, max;
} Bench;

/* A rate row: items/s shown in unit (items/s / scale); bytes and flops per item. */
static NgpBenchRow *row(Bench *b, const char *name, double per_s, double scale, const char *unit, double bytes,
                        double flops, const char *note) {
    if (b->n >= b->max) return NULL;
    NgpBenchRow *r = &b->rows[b->n++];
    memset(r, 0, sizeof *r);
    snprintf(r->name, sizeof r->name, "%s", name);
    r->value = per_s / scale;
    r->scale = scale;
    r->bytes = bytes;
    r->flops = flops;
    snprintf(r->unit, sizeof r->unit, "%s", unit);
    snprintf(r->note, sizeof r->note, "%s", note);
    return r;
}

/* Points along random rays through the unit cube (as marching makes them). */
static void ray_points(float *x, int N, int ld, int per_ray) {
    for (int n = 0; n < N; n++) {
        uint32_t r = (uint32_t)(n / per_ray);
        int k = n % per_ray;
        float o[3], d[3], l = 0;
        for (int a = 0; a < 3; a++) {
            o[a] = 0.2f + 0.6f * cn_rng_uniform(1, (uint32_t)a, r);
            d[a] = cn_rng_uniform(2, (uint32_t)a, r) - 0.5f;
            l += d[a] * d[a];
        }
        l = sqrtf(l);
        for (int a = 0; a < 3; a++) {
            float v = o[a] + d[a] / l * 0.0017f * k;
            x[(size_t)a * ld + n] = v < 0 ? 0 : v > 1 ? 1 : v;
        }
    }
}

/* Rays from a sphere of radius 4 at the Blender box (unnormalised d, near 2, far 6). */
static void make_rays(Clx *c, RayBatch *rb, int R, int with_target) {
    float *o = cn_malloc((size_t)R * 12), *d = cn_malloc((size_t)R * 12), *vd = cn_malloc((size_t)R * 12);
    float *nf = cn_malloc((size_t)R * 8), *t = cn_malloc((size_t)R * 12);
    for (int r = 0; r < R; r++) {
        float th = 6.2831853f * cn_rng_uniform(3, 0, (uint32_t)r), z = 2 * cn_rng_uniform(3, 1, (uint32_t)r) - 1;
        float rr = sqrtf(1 - z * z), p[3] = {4 * rr * cosf(th), 4 * rr * sinf(th), 4 * z}, l = 0;
        for (int a = 0; a < 3; a++) {
            d[3 * r + a] = 0.8f * (2 * cn_rng_uniform(3, 2 + a, (uint32_t)r) - 1) - p[a];
            l += d[3 * r + a] * d[3 * r + a];
        }
        l = sqrtf(l);
        for (int a = 0; a < 3; a++) {
            o[3 * r + a] = p[a];
            vd[3 * r + a] = d[3 * r + a] / l;
            t[3 * r + a] = cn_rng_uniform(3, 6 + a, (uint32_t)r);
        }
        nf[r] = 2.0f / l;
        nf[R + r] = 6.0f / l;
    }
    memset(rb, 0, sizeof *rb);
    rb->R = R;
    rb->o = clx_alloc_copy(c, o, (size_t)R * 12);
    rb->d = clx_alloc_copy(c, d, (size_t)R * 12);
    rb->vd = clx_alloc_copy(c, vd, (size_t)R * 12);
    rb->near = clx_alloc_copy(c, nf, (size_t)R * 4);
    rb->far = clx_alloc_copy(c, nf + R, (size_t)R * 4);
    rb->target = with_target ? clx_alloc_copy(c, t, (size_t)R * 12) : NULL;
    free(o); free(d); free(vd); free(nf); free(t);
}

static void free_rays(Clx *c, RayBatch *rb) {
    clx_free(c, rb->o); clx_free(c, rb->d); clx_free(c, rb->vd); clx_free(c, rb->near); clx_free(c, rb->far);
    clx_free(c, rb->target);
}

#define BEST(expr, reps, out)                           \
    do {                                                \
        (expr); clx_finish(c);                          \
        double best_ = 1e30;                            \
        for (int rep_ = 0; rep_ < (reps); rep_++) {     \
            double t0_ = cn_now();                      \
            (expr); clx_finish(c);                      \
            double dt_ = cn_now() - t0_;                \
            if (dt_ < best_) best_ = dt_;               \
        }                                               \
        (out) = best_;                                  \
    } while (0)

/* The encoding's rows for the layout L levels x F features (32 inputs to the density
 * net either way) on the points bx (3 x ld, N of them); the 16 x 2 rows keep their
 * names, the others' say their layout. */
static void encode_rows(Clx *c, Bench *b, int quick, int L, int F, int N, int ld, cl_mem bx) {
    NgpGrid g;
    if (ngp_grid_init(&g, L, F, 19, 16, 2048)) return;
    NgpOps o;
    if (ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 0)) return;
    int reps = quick ? 2 : 3;
    size_t nt = g.n_entries * F, ne = (size_t)F * L * ld;
    float *tab = cn_malloc(nt * 4);
    for (size_t i = 0; i < nt; i++) tab[i] = (2 * cn_rng_uniform(4, 0, (uint32_t)i) - 1) * 1e-4f;
    cl_mem bt = clx_alloc_copy(c, tab, nt * 4), bg = clx_alloc(c, nt * 4), enc = clx_alloc(c, ne * 4);
    free(tab);
    ngp_fill_u32(&o, bg, 0, nt, 0);
    ngp_fill_u32(&o, enc, 0, ne, 0);
    char name[48], sfx[16], note[96];
    if (F == 2 && L == 16) sfx[0] = 0;
    else snprintf(sfx, sizeof sfx, " (%dx%d)", L, F);
    double t, adds = 8.0 * L * F; /* scalar adds into the table gradient per sample */
    /* streamed bytes per sample: the point (12) and its 32 features (128); the table
     * reads and writes are gathers on top of these (L x 8 corners of 4F bytes each) */
    BEST(ngp_hash_fwd(&o, N, ld, bx, dp(bt, 0), enc), reps, t);
    snprintf(name, sizeof name, "ngp hash encode fwd%s", sfx);
    snprintf(note, sizeof note, "%d levels x 8 corners x %d B, 2^19 table, points along rays", L, 4 * F);
    NgpBenchRow *hr = row(b, name, N / t, 1e6, "Msample/s", 12 + 4.0 * L * F, 0, note);
    if (hr) hr->gathers = 8.0 * L;
    if (F == 4) { /* the form rendering uses (NgpHyper.half_table): the table's half copy */
        cl_mem th = clx_alloc(c, nt * 2);
        ngp_table_to_half(&o, dp(bt, 0), th);
        BEST(ngp_hash_fwd_half(&o, N, ld, bx, th, enc), reps, t);
        snprintf(name, sizeof name, "ngp hash encode fwd (%dx%d, half table)", L, F);
        snprintf(note, sizeof note, "%d levels x 8 corners x %d B: the half copy renders read", L, 2 * F);
        hr = row(b, name, N / t, 1e6, "Msample/s", 12 + 4.0 * L * F, 0, note);
        if (hr) hr->gathers = 8.0 * L;
        clx_free(c, th);
    }
    BEST(ngp_hash_bwd(&o, N, ld, bx, enc, dp(bg, 0)), reps, t);
    snprintf(name, sizeof name, "ngp hash encode bwd%s", sfx);
    snprintf(note, sizeof note, "level ownership: %.0f M adds/s (no float atomics)", N * adds / t / 1e6);
    hr = row(b, name, N / t, 1e6, "Msample/s", 12 + 4.0 * L * F, 0, note);
    if (hr) hr->gathers = 8.0 * L;
    ngp_ops_free(&o);
    if (ngp_has_int64_atomics(c) && !ngp_ops_init(&o, c, &g, NGP_BWD_ATOMIC, 0)) {
        BEST(ngp_hash_bwd(&o, N, ld, bx, enc, dp(bg, 0)), quick ? 1 : 2, t);
        if (sfx[0]) snprintf(name, sizeof name, "ngp hash encode bwd (atomic, %dx%d)", L, F);
        else snprintf(name, sizeof name, "ngp hash encode bwd (atomic)");
        snprintf(note, sizeof note, "int64 fixed-point atom_add: %.0f M adds/s", N * adds / t / 1e6);
        hr = row(b, name, N / t, 1e6, "Msample/s", 12 + 4.0 * L * F, 0, note);
        if (hr) hr->gathers = 8.0 * L;
        ngp_ops_free(&o);
    }
    clx_free(c, bt); clx_free(c, bg); clx_free(c, enc);
}

static void stage_rows(Clx *c, Bench *b, int quick) {
    NgpGrid g;
    ngp_grid_init(&g, 16, 2, 19, 16, 2048);
    NgpOps o;
    if (ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 0)) return;
    int N = quick ? 1 << 16 : 1 << 18, ld = (int)ngp_ld((size_t)N), reps = quick ? 2 : 3;
    size_t L = (size_t)ld, nt = g.n_entries * 2;
    float *x = cn_malloc(3 * L * 4), *tab = cn_malloc(nt * 4);
    ray_points(x, N, ld, 64);
    for (size_t i = 0; i < nt; i++) tab[i] = (2 * cn_rng_uniform(4, 0, (uint32_t)i) - 1) * 1e-4f;
    cl_mem bx = clx_alloc_copy(c, x, 3 * L * 4), bt = clx_alloc_copy(c, tab, nt * 4), bg = clx_alloc(c, nt * 4);
    cl_mem enc = clx_alloc(c, 32 * L * 4);
    ngp_fill_u32(&o, bg, 0, nt, 0);
    ngp_fill_u32(&o, enc, 0, 32 * L, 0);
    double t;
    char note[96];
    /* streamed bytes per sample: the point (12) and its 32 features (128); the table
     * reads and writes are gathers on top of these */
    /* the random-gather limit: as many 8-byte reads per sample as the encoding makes
     * (16 levels x 8 corners), at scattered indices of one level's table (4 MiB) and of
     * a table the size of the whole grid's */
    {
        const int m = 16 * 8;
        size_t whole = 1;
        while (whole * 2 <= g.n_entries) whole *= 2;
        size_t sizes[2] = {(size_t)1 << 19, whole};
        cl_mem gout = clx_alloc(c, (size_t)N * 4);
        for (int k = 0; k < 2; k++) {
            BEST(ngp_bench_gather(&o, N, m, (uint32_t)(sizes[k] - 1), bt, gout), reps, t);
            snprintf(note, sizeof note, "%d x 8 B at random of %.0f MiB, %s", m, sizes[k] * 8.0 / (1 << 20),
                     k ? "the whole grid's size" : "one level's table");
            NgpBenchRow *r = row(b, k ? "random gather (whole table)" : "random gather (one level)", N * (double)m / t,
                                 1e6, "Mgather/s", 8, 0, note);
            if (r) r->gather_limit = k;
        }
        clx_free(c, gout);
    }
    /* the encoding in both layouts of 32 features: 16 levels x 2 (the default) and 8 x 4 */
    encode_rows(c, b, quick, 16, 2, N, ld, bx);
    encode_rows(c, b, quick, 8, 4, N, ld, bx);
    ngp_ops_free(&o);
    free(x); free(tab);
    clx_free(c, bx); clx_free(c, bt); clx_free(c, bg);

    /* MLPs */
    if (ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 0)) { clx_free(c, enc); return; }
    NgpNet w = {0, 2048, 3072, 5120, 9216};
    size_t np = 9216 + 192;
    float *p = cn_malloc(np * 4);
    for (size_t i = 0; i < np; i++) p[i] = (2 * cn_rng_uniform(5, 0, (uint32_t)i) - 1) * 0.2f;
    cl_mem P = clx_alloc_copy(c, p, np * 4), G = clx_alloc(c, np * 4);
    free(p);
    ngp_fill_u32(&o, G, 0, np, 0);
    size_t rows[] = {NGP_HROWS, 32, NGP_HROWS, NGP_HROWS, 3, 3, 1, 32};
    cl_mem a[8];
    for (int i = 0; i < 8; i++) {
        a[i] = clx_alloc(c, rows[i] * L * 4);
        ngp_fill_u32(&o, a[i], 0, rows[i] * L, 0);
    }
    cl_mem hid = a[0], cin = a[1], h1 = a[2], h2 = a[3], rgb = a[4], dl = a[5], ds = a[6], denc = a[7];
    double fw = 2.0 * (64 * 32 + 16 * 64 + 64 * 32 + 64 * 64 + 3 * 64);
    BEST((ngp_dens_fwd(&o, N, ld, enc, P, &w, hid, cin), ngp_col_fwd(&o, N, ld, cin, P, &w, h1, h2, rgb)), reps, t);
    snprintf(note, sizeof note, "density 32-64-16 + colour 32-64-64-3: %.1f GFLOP/s", fw * N / t / 1e9);
    row(b, "ngp MLP fwd", N / t, 1e6, "Msample/s", 0, fw, note);
    /* as the training step: ngp_mlp_bwd (chunks of BWD_CHUNK samples) */
    BEST(ngp_mlp_bwd(&o, N, ld, dl, ds, enc, hid, cin, h1, h2, P, &w, denc, G), reps, t);
    snprintf(note, sizeof note, "input + weight gradients (fixed-order sums): %.1f GFLOP/s", 2 * fw * N / t / 1e9);
    row(b, "ngp MLP bwd", N / t, 1e6, "Msample/s", 0, 2 * fw, note);
    for (int i = 0; i < 8; i++) clx_free(c, a[i]);
    clx_free(c, P); clx_free(c, G); clx_free(c, enc);

    /* marching: one round of 16 steps per ray (as pass A's) through a 128^3 grid
     * whose occupied cells are a ball of radius 0.3 in the unit cube */
    int R = quick ? 1 << 13 : 1 << 15, K = 16, Gr = 128;
    RayBatch rb;
    make_rays(c, &rb, R, 0);
    size_t nw = (size_t)Gr * Gr * Gr / 32, nq = (size_t)R * K, ldq = ngp_ld(nq);
    uint32_t *bits = cn_calloc(nw, 4);
    for (int z = 0; z < Gr; z++)
        for (int y = 0; y < Gr; y++)
            for (int xx = 0; xx < Gr; xx++) {
                float u = (xx + 0.5f) / Gr - 0.5f, v = (y + 0.5f) / Gr - 0.5f, wz = (z + 0.5f) / Gr - 0.5f;
                if (u * u + v * v + wz * wz >= 0.09f) continue;
                uint32_t ci = ((uint32_t)z * Gr + (uint32_t)y) * Gr + (uint32_t)xx; /* as cell_of() */
                bits[ci >> 5] |= 1u << (ci & 31u);
            }
    NgpMarch mp;
    memset(&mp, 0, sizeof mp);
    mp.o = rb.o; mp.d = rb.d; mp.near = rb.near; mp.far = rb.far;
    for (int ax = 0; ax < 3; ax++) { mp.bmin[ax] = -1.5f; mp.bmax[ax] = 1.5f; }
    mp.G = Gr;
    mp.bits = clx_alloc_copy(c, bits, nw * 4);
    mp.st.dt = (float)(sqrt(27.0) / 1024);
    mp.st.cone = 0;
    mp.contract = 0;
    mp.seed = 1;
    mp.jitter = 1;
    cl_mem cnt = clx_alloc(c, ((size_t)R + 1) * 4), qr = clx_alloc(c, ldq * 4), qk = clx_alloc(c, ldq * 4);
    cl_mem qs = clx_alloc(c, ldq * 4), qx = clx_alloc(c, 3 * ldq * 4);
    BEST(ngp_march(&o, &mp, R, NULL, 0, NULL, NULL, K, 2, cnt, qr, qk, qs, qx, (int)ldq), reps, t);
    uint32_t *hc = cn_malloc((size_t)R * 4);
    clx_read(c, cnt, hc, (size_t)R * 4);
    double emitted = 0;
    for (int i = 0; i < R; i++) emitted += hc[i];
    snprintf(note, sizeof note, "%d rays x %d steps, ball of occupied cells in 128^3: %.1f samples/ray", R, K,
             emitted / R);
    /* written per sample: ray, step, t and the point (24 bytes) */
    row(b, "ngp march", emitted / t, 1e6, "Msample/s", 24, 0, note);
    free(bits); free(hc);
    clx_free(c, mp.bits); clx_free(c, cnt); clx_free(c, qr); clx_free(c, qk); clx_free(c, qs);
    clx_free(c, qx);
    free_rays(c, &rb);
    ngp_ops_free(&o);
}

static void model_rows(Clx *c, Bench *b, int quick) {
    NerfConfig cfg;
    nerf_config_defaults(&cfg);
    snprintf(cfg.model, sizeof cfg.model, "ngp");
    cfg.white_bkgd = 1;
    cfg.adam_beta1 = 0.9; cfg.adam_beta2 = 0.99; cfg.adam_eps = 1e-15;
    Model *m = ngp_model_create(c, &cfg, NULL);
    if (!m) return;
    int R = 4096, steps = quick ? 2 : 4;
    RayBatch rb;
    make_rays(c, &rb, R, 1);
    StepStats st;
    double best = 1e30;
    long samples = 0;
    for (int s = 1; s <= steps + 1; s++) {
        clx_finish(c);
        double t0 = cn_now();
        if (m->train_step(m, &rb, s, 1e-2, &st)) break;
        double dt = cn_now() - t0;
        if (s > 1 && dt < best) { best = dt; samples = st.samples; }
    }
    char note[96];
    snprintf(note, sizeof note, "fresh model, %d rays, %ld samples (2^18 budget): %.2f Msample/s", R, samples,
             samples / best / 1e6);
    NgpBenchRow *r = row(b, "ngp train step time", 1 / best, 1, "s", 0, st.flops, note);
    if (r) { r->value = best; r->is_time = 1; }
    snprintf(note, sizeof note, "%d rays per step (%.0f samples/ray)", R, (double)samples / R);
    row(b, "ngp train rays/s", R / best, 1, "rays/s", 0, st.flops / R, note);
    free_rays(c, &rb);
    /* render: a fresh model's density is everywhere, the worst case for marching */
    int Rr = quick ? 1 << 14 : 1 << 16;
    make_rays(c, &rb, Rr, 0);
    RenderOut out;
    memset(&out, 0, sizeof out);
    out.rgb = clx_alloc(c, (size_t)Rr * 12); out.depth = clx_alloc(c, (size_t)Rr * 4);
    out.acc = clx_alloc(c, (size_t)Rr * 4); out.disp = clx_alloc(c, (size_t)Rr * 4);
    double t;
    BEST(m->render(m, &rb, &out), 1, t);
    const NgpProfile *pf = ngp_profile(m);
    double fd = 2.0 * (NGP_HID * 32.0 + 16 * NGP_HID), fc = 2.0 * (NGP_HID * 32.0 + NGP_HID * NGP_HID + 3 * NGP_HID);
    double fr = (fd * (double)pf->samples_a + (fd + fc) * (double)pf->samples_b) / Rr; /* pass B: density again */
    snprintf(note, sizeof note, "fresh model (no empty space yet: the slowest case), %d rays, %.0f samples/ray", Rr,
             (double)(pf->samples_a + pf->samples_b) / Rr);
    row(b, "ngp render rays/s", Rr / t, 1, "rays/s", 0, fr, note);
    clx_free(c, out.rgb); clx_free(c, out.depth); clx_free(c, out.acc); clx_free(c, out.disp);
    free_rays(c, &rb);
    model_destroy(m);
}

int ngp_bench_rows(Clx *c, int quick, NgpBenchRow *rows, int max) {
    Bench b = {rows, 0, max};
    stage_rows(c, &b, quick);
    model_rows(c, &b, quick);
    if (b.n == 0) return cn_err(CN_ERUNTIME, "ngp bench: no row could be measured on '%s'", c->name), -1;
    return b.n;
}
