/* test_hashgrid.c - kernels/hashgrid.cl against tests/ref/ngp_ref.c: the level
 * geometry, the forward, both backward paths (level ownership; int64 fixed-point
 * atomics) against the reference and central finite differences in double, and
 * run-to-run bit equality of the backward; each for F = 2 and F = 4 features per
 * level. The forward's three forms give the same bits, from the fp32 table and from
 * its half copy (table_to_half: the reference's round-to-nearest-even, bit for bit;
 * the forward then matches the reference on the rounded entries). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "model/ngp_ops.h"
#include "ref/ngp_ref.h"
#include "train/checkpoint.h"
#include "train/config.h"
#include "util/util.h"

/* Zeroes a buffer by a write from the host (Oclgrind mistracks clEnqueueFillBuffer). */
static void zero_buf(Clx *c, cl_mem m, size_t bytes) {
    void *z = calloc(bytes ? bytes : 1, 1);
    clx_write(c, m, z, bytes);
    free(z);
}

typedef struct Case {
    NgpGrid g;
    int N, ld;
    float *x01, *table, *denc;
} Case;

static void case_make(Case *t, int L, int F, int log2T, int nmin, int nmax, int N, uint32_t seed) {
    assert_int_equal(ngp_grid_init(&t->g, L, F, log2T, nmin, nmax), 0);
    t->N = N;
    t->ld = (int)ngp_ld((size_t)N);
    size_t nt = t->g.n_entries * F;
    t->x01 = calloc((size_t)3 * t->ld, sizeof(float));
    t->table = malloc(nt * sizeof(float));
    t->denc = calloc((size_t)F * L * t->ld, sizeof(float));
    th_fill_uniform(t->x01, (size_t)3 * t->ld, seed, 0.0f, 1.0f);
    /* the faces of the cube (the dense index wraps there) */
    for (int a = 0; a < 3; a++) { t->x01[a * t->ld + 0] = 1.0f; t->x01[a * t->ld + 1] = 0.0f; }
    th_fill_uniform(t->table, nt, seed + 1, -1.0f, 1.0f);
    th_fill_uniform(t->denc, (size_t)F * L * t->ld, seed + 2, -1.0f, 1.0f);
}

static void case_free(Case *t) { free(t->x01); free(t->table); free(t->denc); }

static double *to_d(const float *x, size_t n) {
    double *d = malloc(n * sizeof *d);
    for (size_t i = 0; i < n; i++) d[i] = x[i];
    return d;
}

// ---------------------------------------------------------------------------

static void test_geometry(void **state) {
    (void)state;
    NgpGrid g;
    assert_int_equal(ngp_grid_init(&g, 16, 2, 19, 16, 2048), 0);
    assert_int_equal(g.F, 2);
    assert_int_equal(g.res[0], 16); /* scale 15: ceil(15) + 1 */
    assert_true(g.dense[0]);
    assert_int_equal(g.size[0], 4096);
    assert_false(g.dense[15]);
    assert_int_equal(g.size[15], 1u << 19);
    double b = exp(log(2048.0 / 16.0) / 15.0);
    for (int l = 0; l < 16; l++) {
        assert_true(fabs(g.scale[l] - (16.0 * pow(b, l) - 1.0)) < 1e-3);
        assert_int_equal(g.res[l], (uint32_t)ceil(g.scale[l]) + 1);
        if (l) assert_int_equal(g.off[l], g.off[l - 1] + g.size[l - 1]);
    }
    assert_true(fabs(g.scale[15] - 2047.0) < 1e-2);
    /* 8 levels x 4 features (the config's default, instant-ngp's base.json since 2023): the
     * same span of resolutions in fewer levels, b = exp(ln(2048 / 16) / 7) = 2, so the
     * resolutions double: 16, 32, ..., 2048; 16^3, 32^3 and 64^3 fit 2^19 entries (dense) */
    assert_int_equal(ngp_grid_init(&g, 8, 4, 19, 16, 2048), 0);
    assert_int_equal(g.F, 4);
    assert_int_equal(g.L, 8);
    size_t entries = 0;
    for (int l = 0; l < 8; l++) {
        assert_true(fabs(g.scale[l] - (16.0 * pow(2.0, l) - 1.0)) < 1e-3);
        assert_int_equal(g.res[l], 16u << l);
        assert_int_equal(g.dense[l], l <= 2);
        assert_int_equal(g.size[l], l <= 2 ? (16u << l) * (16u << l) * (16u << l) : 1u << 19);
        entries += g.size[l];
    }
    assert_true(fabs(g.scale[7] - 2047.0) < 1e-2);
    assert_int_equal(g.n_entries, entries);
    assert_int_equal(entries, 4096 + 32768 + 262144 + 5 * (1u << 19));
    /* 4 levels: b = exp(ln(2048 / 16) / 3), still ending at 2047 */
    assert_int_equal(ngp_grid_init(&g, 4, 4, 19, 16, 2048), 0);
    assert_true(fabs(g.scale[1] - (16.0 * exp(log(128.0) / 3) - 1.0)) < 1e-3);
    assert_true(fabs(g.scale[3] - 2047.0) < 1e-2);
    assert_int_equal(ngp_grid_init(&g, 0, 2, 19, 16, 2048), CN_EINPUT);
    assert_int_equal(ngp_grid_init(&g, 16, 2, 19, 64, 16), CN_EINPUT);
    assert_int_equal(ngp_grid_init(&g, 16, 3, 19, 16, 2048), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "features per level = 3"));
    assert_int_equal(ngp_grid_init(&g, 16, 1, 19, 16, 2048), CN_EINPUT);
    cn_errclear();
}

/* The forward in its three forms: all levels per work-item (hash_fwd), one level per
 * work-item row (hash_fwd_lv) and one level of 256 rows per work-item, 16 at a time
 * (hash_fwd_blk, the CPU default): the same arithmetic, so the same bits. From the
 * table at tab (floats) or, with half, the half copy th; out gets enc (F*L x ld).
 * Each form also encodes the points of rows 16.. into rows 32.. of a buffer of another
 * leading dimension (ngp_hash_fwd_into, a render round's scratch): the same bits. */
static void forward_forms(NgpOps *o, const Case *t, cl_mem x, DevPtr tab, cl_mem th, cl_mem enc, float *out) {
    Clx *c = th_cl();
    int FL = t->g.F * t->g.L, nb = t->N - 16, eld = t->ld + 32;
    assert_true(eld != t->ld && nb > 0);
    size_t ne = (size_t)FL * t->ld, nse = (size_t)FL * eld;
    float *got = malloc(ne * 4), *sgot = malloc(nse * 4);
    cl_mem senc = clx_alloc(c, nse * 4);
    for (int form = NGP_FWD_ALL; form <= NGP_FWD_BLOCK; form++) {
        zero_buf(c, enc, ne * 4);
        o->fwd_lv = form;
        if (th) ngp_hash_fwd_half(o, t->N, t->ld, x, th, enc);
        else ngp_hash_fwd(o, t->N, t->ld, x, tab, enc);
        clx_read(c, enc, form == NGP_FWD_ALL ? out : got, ne * 4);
        if (form != NGP_FWD_ALL)
            for (int f = 0; f < FL; f++)
                assert_memory_equal(got + (size_t)f * t->ld, out + (size_t)f * t->ld, (size_t)t->N * 4);
        zero_buf(c, senc, nse * 4);
        ngp_hash_fwd_into(o, 16, nb, t->ld, x, th ? dp(th, 0) : tab, th != NULL, senc, 32, eld);
        clx_read(c, senc, sgot, nse * 4);
        for (int f = 0; f < FL; f++) {
            assert_memory_equal(sgot + (size_t)f * eld + 32, out + (size_t)f * t->ld + 16, (size_t)nb * 4);
            for (int n = 0; n < 32; n++) assert_true(sgot[(size_t)f * eld + n] == 0.0f); /* rows before: untouched */
        }
    }
    clx_free(c, senc);
    free(got); free(sgot);
}

/* enc (read back) against the reference forward on the table values, the real rows
 * (rows past N are computed too, from whatever points they hold). */
static void forward_vs_ref(const Case *t, const float *table, const float *enc, const char *label) {
    int F = t->g.F;
    size_t nt = t->g.n_entries * F, ne = (size_t)F * t->g.L * t->ld, m = 0;
    double *td = to_d(table, nt), *rd = calloc(ne, sizeof(double));
    ref_ngp_hash_fwd(&t->g, t->N, t->ld, t->x01, td, rd);
    float *got = malloc(ne * 4), *ref = malloc(ne * 4);
    for (int f = 0; f < F * t->g.L; f++)
        for (int n = 0; n < t->N; n++, m++) {
            got[m] = enc[(size_t)f * t->ld + n];
            ref[m] = (float)rd[(size_t)f * t->ld + n];
        }
    assert_true(th_allclose(label, got, ref, m, 1e-6, 1e-5));
    free(td); free(rd); free(got); free(ref);
}

/* The half copy of the table that renders read (table_to_half): bit for bit the
 * reference's rounding, across the half range (tiny values to subnormal halves, ties,
 * large values, past 65504), from the table at tab + off (nt floats; host copy tb). */
static void check_to_half(NgpOps *o, Case *t, float *tb, size_t off, cl_mem tab, cl_mem th) {
    Clx *c = th_cl();
    size_t nt = t->g.n_entries * t->g.F;
    float keep[8], special[8] = {3e-8f, -6e-6f, 1.0f + 1.0f / 2048, 65519.0f, -70000.0f, 2.0f + 6.0f / 2048, 1e-4f, 0};
    memcpy(keep, tb + off, sizeof keep);
    memcpy(tb + off, special, sizeof special);
    clx_write(c, tab, tb, (nt + off) * 4);
    ngp_table_to_half(o, dp(tab, off), th);
    uint16_t *hb = malloc(nt * 2);
    clx_read(c, th, hb, nt * 2);
    for (size_t i = 0; i < nt; i++) {
        float want = ref_half_round(tb[off + i]), got = ref_half_to_float(hb[i]);
        if (memcmp(&got, &want, 4))
            fail_msg("table_to_half: entry %zu = %.9g -> %.9g, expected %.9g", i, (double)tb[off + i], (double)got,
                     (double)want);
    }
    assert_true(ref_half_round(65519.0f) == 65504.0f && isinf(ref_half_round(-70000.0f)));
    assert_true(ref_half_round(1.0f + 1.0f / 2048) == 1.0f && ref_half_round(2.0f + 6.0f / 2048) == 2.0f + 8.0f / 2048);
    free(hb);
    memcpy(tb + off, keep, sizeof keep); /* the forward's table: the case's values */
    clx_write(c, tab, tb, (nt + off) * 4);
}

/* The forward against the reference, from the fp32 table or (half) from its half copy
 * (then against the reference on the rounded entries). */
static void check_forward(int F, int half) {
    Clx *c = th_cl();
    Case t;
    if (th_small()) case_make(&t, 4, F, 10, 4, 64, 64, 11 + 2 * half);
    else case_make(&t, 32 / F, F, 14, 16, 1024, 4000, 11 + 2 * half);
    NgpOps o;
    assert_int_equal(ngp_ops_init(&o, c, &t.g, NGP_BWD_OWNER, 0), 0);
    size_t nt = t.g.n_entries * F, ne = (size_t)F * t.g.L * t.ld;
    cl_mem x = clx_alloc_copy(c, t.x01, (size_t)3 * t.ld * 4);
    /* the table sits at an offset in a bigger buffer, as in the parameter buffer */
    size_t off = 37;
    float *tb = calloc(nt + off, sizeof(float)), *enc_h = malloc(ne * 4), *vals = malloc(nt * 4);
    memcpy(tb + off, t.table, nt * 4);
    cl_mem tab = clx_alloc_copy(c, tb, (nt + off) * 4), enc = clx_alloc(c, ne * 4), th = NULL;
    for (size_t i = 0; i < nt; i++) vals[i] = half ? ref_half_round(t.table[i]) : t.table[i];
    if (half) {
        th = clx_alloc(c, nt * 2);
        check_to_half(&o, &t, tb, off, tab, th);
        ngp_table_to_half(&o, dp(tab, off), th);
    }
    forward_forms(&o, &t, x, dp(tab, off), th, enc, enc_h);
    char label[32];
    snprintf(label, sizeof label, "hash_fwd%s F=%d", half ? " half" : "", F);
    forward_vs_ref(&t, vals, enc_h, label);
    clx_free(c, x); clx_free(c, tab); clx_free(c, enc); clx_free(c, th);
    ngp_ops_free(&o);
    free(tb); free(enc_h); free(vals);
    case_free(&t);
}

/* The config's layout and render_samples reach the model: by default instant-ngp's 8 x 4
 * (per-level scale from 8 levels) and 64, a run from before the keys (ckpt_read_config)
 * 16 x 2 and 64. */
static void test_config_layout(void **state) {
    (void)state;
    NerfConfig cfg;
    nerf_config_defaults(&cfg);
    snprintf(cfg.model, sizeof cfg.model, "ngp");
    NgpHyper h;
    ngp_hyper_config(&h, &cfg, NULL);
    assert_int_equal(h.levels, 8);
    assert_int_equal(h.features, 4);
    assert_int_equal(h.render_samples, 64); /* render_samples: the early renders' stretch */
    cfg.render_samples = 0;
    ngp_hyper_config(&h, &cfg, NULL);
    assert_int_equal(h.render_samples, 0);
    cfg.render_samples = 64;
    NgpGrid g;
    assert_int_equal(ngp_grid_init(&g, h.levels, h.features, h.log2T, h.nmin, 2048), 0);
    assert_int_equal(g.L * g.F, 32); /* the density net's input width is unchanged */
    assert_true(fabs(g.scale[1] - 31.0) < 1e-3 && fabs(g.scale[7] - 2047.0) < 1e-2);
    char dir[1024], path[1100];
    snprintf(dir, sizeof dir, "%s/old_layout_run", th_tmpdir());
    assert_int_equal(cn_mkdirs(dir), 0);
    snprintf(path, sizeof path, "%s/%s", dir, CKPT_CONFIG);
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs("model = ngp\n", f);
    fclose(f);
    assert_int_equal(ckpt_read_config(dir, &cfg), 0);
    ngp_hyper_config(&h, &cfg, NULL);
    assert_int_equal(h.levels, 16);
    assert_int_equal(h.features, 2);
    assert_int_equal(h.render_samples, 64); /* as every run rendered before the key */
}

static void test_forward(void **state) {
    (void)state;
    for (int half = 0; half <= 1; half++) {
        check_forward(2, half);
        check_forward(4, half);
    }
}

/* Runs the backward with `mode` twice; checks against the reference and bitwise
 * equality of the two runs. */
static void check_backward(Case *t, int mode, const double *gref) {
    Clx *c = th_cl();
    NgpOps o;
    assert_int_equal(ngp_ops_init(&o, c, &t->g, mode, 0), 0);
    size_t F = (size_t)t->g.F, nt = t->g.n_entries * F, ne = F * t->g.L * t->ld, off = 5;
    cl_mem x = clx_alloc_copy(c, t->x01, (size_t)3 * t->ld * 4);
    cl_mem de = clx_alloc_copy(c, t->denc, ne * 4);
    cl_mem gt = clx_alloc(c, (nt + off) * 4);
    float *got = malloc(nt * 4), *again = malloc(nt * 4), *ref = malloc(nt * 4);
    for (int run = 0; run < 2; run++) {
        zero_buf(c, gt, (nt + off) * 4);
        ngp_hash_bwd(&o, t->N, t->ld, x, de, dp(gt, off));
        clx_read_at(c, gt, off * 4, run ? again : got, nt * 4);
    }
    for (size_t i = 0; i < nt; i++) ref[i] = (float)gref[i];
    char what[48];
    snprintf(what, sizeof what, "hash_bwd %s F=%d", mode == NGP_BWD_ATOMIC ? "atomic" : "owner", t->g.F);
    assert_true(th_allclose(what, got, ref, nt, 1e-5, 1e-5));
    assert_memory_equal(got, again, nt * 4);
    if (mode == NGP_BWD_OWNER) { /* the lines marked for Adam: exactly those the real samples add to */
        size_t nl = nt / 16;
        assert_int_equal(nt % 16, 0);
        unsigned char *mg = malloc(nl), *mr = calloc(nl, 1);
        clx_read(c, o.gmap, mg, nl);
        ref_ngp_hash_lines(&t->g, t->N, t->ld, t->x01, mr);
        size_t marked = 0;
        for (size_t i = 0; i < nl; i++) marked += mr[i];
        assert_memory_equal(mg, mr, nl);
        for (size_t i = 0; i < nt; i++)
            if (got[i] != 0.0f) assert_true(mg[i / 16]);
        print_message("hash_bwd F=%d: %zu of %zu lines marked\n", t->g.F, marked, nl);
        free(mg); free(mr);
    }
    clx_free(c, x); clx_free(c, de); clx_free(c, gt);
    ngp_ops_free(&o);
    free(got); free(again); free(ref);
}

static void check_backward_f(int F) {
    Clx *c = th_cl();
    Case t;
    if (th_small()) case_make(&t, 4, F, 10, 4, 64, 64, 21);
    else case_make(&t, 32 / F, F, 14, 16, 1024, 4000, 21);
    size_t nt = t.g.n_entries * F, ne = (size_t)F * t.g.L * t.ld;
    double *de = to_d(t.denc, ne), *gref = calloc(nt, sizeof(double));
    ref_ngp_hash_bwd(&t.g, t.N, t.ld, t.x01, de, gref);

    /* finite differences of L = sum denc * enc(table) in double, on entries touched
     * by sample 2 at every level (and one untouched: 0), each feature in turn */
    double *td = to_d(t.table, nt), *enc = calloc(ne, sizeof(double)); /* padding rows stay 0 */
    double h = 1e-3, worst = 0;
    for (int l = 0; l < t.g.L; l++) {
        size_t i = (size_t)F * t.g.off[l] + (size_t)(l % F);
        double keep = td[i], lp = 0, lm = 0;
        td[i] = keep + h;
        ref_ngp_hash_fwd(&t.g, t.N, t.ld, t.x01, td, enc);
        for (size_t k = 0; k < ne; k++) lp += de[k] * enc[k];
        td[i] = keep - h;
        ref_ngp_hash_fwd(&t.g, t.N, t.ld, t.x01, td, enc);
        for (size_t k = 0; k < ne; k++) lm += de[k] * enc[k];
        td[i] = keep;
        double fd = (lp - lm) / (2 * h), d = fabs(fd - gref[i]);
        if (d > worst) worst = d;
        assert_true(d <= 1e-6 + 1e-6 * fabs(fd));
    }
    print_message("hash_bwd F=%d reference vs finite differences: worst |d| %.3g\n", F, worst);

    check_backward(&t, NGP_BWD_OWNER, gref);
    if (ngp_has_int64_atomics(c)) check_backward(&t, NGP_BWD_ATOMIC, gref);
    else print_message("no cl_khr_int64_base_atomics: atomic backward not tested\n");
    free(de); free(gref); free(td); free(enc);
    case_free(&t);
}

static void test_backward(void **state) {
    (void)state;
    check_backward_f(2);
    check_backward_f(4);
}

/* Throughput of both backward paths at training size (not under Oclgrind), for
 * 16 levels x 2 features and 8 x 4. */
static void speed_f(int F) {
    Clx *c = th_cl();
    Case t;
    case_make(&t, 32 / F, F, 19, 16, 2048, 1 << 17, 31);
    size_t nt = t.g.n_entries * F, ne = (size_t)F * t.g.L * t.ld;
    cl_mem x = clx_alloc_copy(c, t.x01, (size_t)3 * t.ld * 4);
    cl_mem de = clx_alloc_copy(c, t.denc, ne * 4);
    cl_mem gt = clx_alloc(c, nt * 4), enc = clx_alloc(c, ne * 4);
    zero_buf(c, gt, nt * 4);
    for (int mode = NGP_BWD_OWNER; mode <= NGP_BWD_ATOMIC; mode++) {
        if (mode == NGP_BWD_ATOMIC && !ngp_has_int64_atomics(c)) break;
        NgpOps o;
        assert_int_equal(ngp_ops_init(&o, c, &t.g, mode, 0), 0);
        ngp_hash_bwd(&o, t.N, t.ld, x, de, dp(gt, 0));
        clx_finish(c);
        double t0 = cn_now();
        ngp_hash_bwd(&o, t.N, t.ld, x, de, dp(gt, 0));
        clx_finish(c);
        double dtb = cn_now() - t0;
        if (mode == NGP_BWD_OWNER) {
            ngp_hash_fwd(&o, t.N, t.ld, x, dp(gt, 0), enc);
            clx_finish(c);
            t0 = cn_now();
            ngp_hash_fwd(&o, t.N, t.ld, x, dp(gt, 0), enc);
            clx_finish(c);
            print_message("hash_fwd: %.2f M samples/s (%d levels x %d, 2^19)\n", t.N / (cn_now() - t0) / 1e6, t.g.L, F);
        }
        print_message("hash_bwd %s (%d x %d): %.2f M samples/s, %.0f M adds/s\n", mode == NGP_BWD_OWNER ? "owner" : "atomic",
                      t.g.L, F, t.N / dtb / 1e6, t.N * 8.0 * t.g.L * F / dtb / 1e6);
        ngp_ops_free(&o);
    }
    clx_free(c, x); clx_free(c, de); clx_free(c, gt); clx_free(c, enc);
    case_free(&t);
}

static void test_backward_speed(void **state) {
    (void)state;
    if (th_small()) skip();
    speed_f(2);
    speed_f(4);
}


/* The bench's random-gather kernel against the same sums in C (float, same order). */
static uint32_t gather_index(uint32_t i, uint32_t j, uint32_t mask) {
    uint32_t h = i * 0x9E3779B1u ^ (j + 1u) * 0x85EBCA77u;
    h ^= h >> 15;
    h *= 0x2C1B3C6Du;
    h ^= h >> 12;
    return h & mask;
}

static void gather_f(int F) {
    Clx *c = th_cl();
    NgpGrid g;
    assert_int_equal(ngp_grid_init(&g, 2, F, 8, 4, 8), 0);
    NgpOps o;
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 0), 0);
    int n = th_small() ? 70 : 5000, m = 128;
    uint32_t size = 1u << 12;
    size_t bytes = (size_t)size * F * 4;
    float *tab = malloc(bytes);
    th_fill_uniform(tab, (size_t)size * F, 9, -1, 1);
    cl_mem bt = clx_alloc_copy(c, tab, bytes), bo = clx_alloc(c, (size_t)n * 4);
    ngp_bench_gather(&o, n, m, size - 1, bt, bo);
    float *got = malloc((size_t)n * 4), *ref = malloc((size_t)n * 4);
    clx_read(c, bo, got, (size_t)n * 4);
    for (int i = 0; i < n; i++) {
        float s[4] = {0, 0, 0, 0};
        for (int j = 0; j < m; j++) {
            uint32_t q = gather_index((uint32_t)i, (uint32_t)j, size - 1);
            for (int f = 0; f < F; f++) s[f] += tab[(size_t)F * q + f];
        }
        ref[i] = s[0] + s[1];
        for (int f = 2; f < F; f++) ref[i] += s[f];
    }
    assert_true(th_allclose(F == 2 ? "bench gather sums F=2" : "bench gather sums F=4", got, ref, (size_t)n, 1e-5, 1e-5));
    clx_free(c, bt); clx_free(c, bo);
    free(tab); free(got); free(ref);
    ngp_ops_free(&o);
}

static void test_bench_gather(void **state) {
    (void)state;
    gather_f(2);
    gather_f(4);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_geometry),
        cmocka_unit_test(test_config_layout),
        cmocka_unit_test(test_forward),
        cmocka_unit_test(test_backward),
        cmocka_unit_test(test_backward_speed),
        cmocka_unit_test(test_bench_gather),
    };
    return cmocka_run_group_tests_name("hashgrid", tests, NULL, NULL);
}
