/* test_tinymlp.c - kernels/tinymlp.cl against tests/ref/ngp_ref.c: density and
 * colour nets forward, input-gradient backward and weight gradients, for vector
 * widths 16 and 1 and other tile sizes ($CLNERF_TINYMLP_OPTS); ngp_mlp_bwd (the
 * backward in chunks) bit for bit equal to the kernels one by one, whatever its chunk
 * size (one that does not divide N included); the reference's gradients and the
 * chunked backward's against central finite differences in double; run-to-run bit
 * equality; throughput (not under Oclgrind). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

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

#define H NGP_HID

typedef struct Nets {
    int din;
    NgpNet w;
    size_t np;
    float *P;
} Nets;

static void nets_make(Nets *t, int din, uint32_t seed) {
    t->din = din;
    size_t off = 3; /* not 0: the kernels must honour offsets */
    t->w.d0 = off; off += (size_t)H * din;
    t->w.d1 = off; off += 16 * H;
    t->w.c0 = off; off += (size_t)H * NGP_CIN;
    t->w.c1 = off; off += (size_t)H * H;
    t->w.c2 = off; off += 3 * H;
    t->np = off;
    t->P = malloc(off * sizeof(float));
    th_fill_uniform(t->P, off, seed, -0.3f, 0.3f);
}

static void col(const float *a, int ld, int n, int rows, double *x) {
    for (int r = 0; r < rows; r++) x[r] = a[(size_t)r * ld + n];
}
static double *wd(const Nets *t, size_t off, size_t n) {
    double *d = malloc(n * sizeof *d);
    for (size_t i = 0; i < n; i++) d[i] = t->P[off + i];
    return d;
}

/* Compares rows x samples of a (ld) with ref (ld), real samples only. */
static int close_rows(const char *what, const float *a, const double *ref, int rows, int N, int ld, double atol,
                      double rtol) {
    float *g = malloc((size_t)rows * N * 4), *r = malloc((size_t)rows * N * 4);
    for (int f = 0; f < rows; f++)
        for (int n = 0; n < N; n++) {
            g[(size_t)f * N + n] = a[(size_t)f * ld + n];
            r[(size_t)f * N + n] = (float)ref[(size_t)f * ld + n];
        }
    int ok = th_allclose(what, g, r, (size_t)rows * N, atol, rtol);
    free(g); free(r);
    return ok;
}

static int close_d(const char *what, const float *a, const double *ref, size_t n, double atol, double rtol) {
    float *r = malloc(n * 4);
    for (size_t i = 0; i < n; i++) r[i] = (float)ref[i];
    int ok = th_allclose(what, a, r, n, atol, rtol);
    free(r);
    return ok;
}

static float *rd(Clx *c, cl_mem m, size_t n) {
    float *h = malloc(n * 4);
    clx_read(c, m, h, n * 4);
    return h;
}

// ---------------------------------------------------------------------------

static void check_nets(int vw) {
    Clx *c = th_cl();
    NgpGrid g;
    assert_int_equal(ngp_grid_init(&g, 16, 2, 12, 16, 256), 0);
    NgpOps o;
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, vw), 0);
    Nets t;
    nets_make(&t, 32, 5);
    int N = th_small() ? 40 : 1000, ld = (int)ngp_ld((size_t)N), din = t.din;
    size_t f = sizeof(float), L = (size_t)ld;
    float *enc = malloc(din * L * f), *sh = malloc(16 * L * f);
    float *dlogit = malloc(3 * L * f), *dsig = malloc(L * f);
    th_fill_uniform(enc, din * L, 7, -1, 1);
    th_fill_uniform(sh, 16 * L, 8, -1, 1);
    th_fill_uniform(dlogit, 3 * L, 9, -1, 1);
    th_fill_uniform(dsig, L, 10, -1, 1);
    cl_mem P = clx_alloc_copy(c, t.P, t.np * f);
    cl_mem b_enc = clx_alloc_copy(c, enc, din * L * f);
    const size_t HR = NGP_HROWS; /* kept activations: 64 rows of values, 2 of ReLU mask bits */
    cl_mem b_hid = clx_alloc(c, HR * L * f), b_cin = clx_alloc(c, 32 * L * f);
    cl_mem b_h1 = clx_alloc(c, HR * L * f), b_h2 = clx_alloc(c, HR * L * f), b_rgb = clx_alloc(c, 3 * L * f);
    cl_mem b_dl = clx_alloc_copy(c, dlogit, 3 * L * f), b_ds = clx_alloc_copy(c, dsig, L * f);
    cl_mem b_dh1 = clx_alloc(c, H * L * f), b_dh2 = clx_alloc(c, H * L * f), b_dgeo = clx_alloc(c, 16 * L * f);
    cl_mem b_dhid = clx_alloc(c, H * L * f), b_denc = clx_alloc(c, din * L * f);
    cl_mem b_grad = clx_alloc(c, t.np * f);
    cl_mem all[] = {b_hid, b_cin, b_h1, b_h2, b_rgb, b_dh1, b_dh2, b_dgeo, b_dhid, b_denc, b_grad};
    size_t sizes[] = {HR * L, 32 * L, HR * L, HR * L, 3 * L, H * L, H * L, 16 * L, H * L, din * L, t.np};
    for (int i = 0; i < 11; i++) zero_buf(c, all[i], sizes[i] * f);
    /* SH rows 16..31 (the whole buffer written: Oclgrind mistracks writes at an offset) */
    float *cin0 = calloc(32 * L, f);
    memcpy(cin0 + 16 * L, sh, 16 * L * f);
    clx_write(c, b_cin, cin0, 32 * L * f);
    free(cin0);

    // forward
    ngp_dens_fwd(&o, N, ld, b_enc, P, &t.w, b_hid, b_cin);
    ngp_col_fwd(&o, N, ld, b_cin, P, &t.w, b_h1, b_h2, b_rgb);
    // backward
    ngp_col_bwd(&o, N, ld, b_dl, b_ds, b_h1, b_h2, P, &t.w, b_dh1, b_dh2, b_dgeo);
    ngp_dens_bwd(&o, N, ld, b_dgeo, b_hid, P, &t.w, b_dhid, b_denc);
    ngp_wgrad(&o, N, ld, H, din, b_dhid, b_enc, dp(b_grad, t.w.d0));
    ngp_wgrad(&o, N, ld, 16, H, b_dgeo, b_hid, dp(b_grad, t.w.d1));
    ngp_wgrad(&o, N, ld, H, NGP_CIN, b_dh1, b_cin, dp(b_grad, t.w.c0));
    ngp_wgrad(&o, N, ld, H, H, b_dh2, b_h1, dp(b_grad, t.w.c1));
    ngp_wgrad(&o, N, ld, 3, H, b_dl, b_h2, dp(b_grad, t.w.c2));
    float *hid = rd(c, b_hid, HR * L), *cin = rd(c, b_cin, 32 * L), *h1 = rd(c, b_h1, HR * L);
    float *h2 = rd(c, b_h2, HR * L);
    /* the ReLU masks: bit j & 31 of row 64 + j / 32 set iff unit j's output is > 0, every
     * sample the kernels ran (the padding up to a multiple of vw included) */
    {
        const float *acts[3] = {hid, h1, h2};
        int np = (N + vw - 1) / vw * vw;
        for (int a = 0; a < 3; a++)
            for (int j = 0; j < H; j++)
                for (int n = 0; n < np; n++) {
                    uint32_t bits;
                    memcpy(&bits, acts[a] + (size_t)(H + j / 32) * ld + n, 4);
                    if (((bits >> (j & 31)) & 1) != (acts[a][(size_t)j * ld + n] > 0))
                        fail_msg("activation %d unit %d sample %d: mask bit %u, value %g", a, j, n,
                                 (bits >> (j & 31)) & 1, acts[a][(size_t)j * ld + n]);
                }
    }
    float *rgb = rd(c, b_rgb, 3 * L), *dgeo = rd(c, b_dgeo, 16 * L), *dhid = rd(c, b_dhid, H * L);
    float *dh1 = rd(c, b_dh1, H * L), *dh2 = rd(c, b_dh2, H * L), *denc = rd(c, b_denc, din * L);
    float *grad = rd(c, b_grad, t.np);
    /* the log-density alone: row 0 of the density net, bit for bit */
    cl_mem b_sig = clx_alloc(c, L * f);
    zero_buf(c, b_sig, L * f);
    ngp_dens_sigma(&o, N, ld, b_enc, P, &t.w, b_sig);
    float *sig = rd(c, b_sig, L);
    for (int n = 0; n < N; n++) assert_true(fabsf(sig[n] - cin[n]) <= 1e-6f * (1 + fabsf(cin[n])));
    clx_free(c, b_sig);
    free(sig);
    /* all 16 outputs without the kept activations (the renderer's pass A): those of
     * dens_fwd, bit for bit */
    cl_mem b_geo = clx_alloc(c, 16 * L * f);
    zero_buf(c, b_geo, 16 * L * f);
    ngp_dens_geo_at(&o, 0, N, ld, b_enc, P, &t.w, b_geo);
    float *geo = rd(c, b_geo, 16 * L);
    for (int k = 0; k < 16; k++) assert_memory_equal(geo + (size_t)k * ld, cin + (size_t)k * ld, (size_t)N * f);
    /* the same from features in another buffer (a render round's scratch: rows 32.. of
     * leading dimension eld) into rows 16.. of out: the same bits */
    {
        int nb = N - 16, eld = ld + 32;
        assert_true(nb > 0 && eld != ld);
        float *e2 = calloc((size_t)din * eld, f);
        for (int k = 0; k < din; k++) memcpy(e2 + (size_t)k * eld + 32, enc + (size_t)k * ld + 16, (size_t)nb * f);
        cl_mem b_e2 = clx_alloc_copy(c, e2, (size_t)din * eld * f);
        zero_buf(c, b_geo, 16 * L * f);
        ngp_dens_geo_from(&o, 16, nb, ld, b_e2, 32, eld, P, &t.w, b_geo);
        clx_read(c, b_geo, geo, 16 * L * f);
        for (int k = 0; k < 16; k++) {
            assert_memory_equal(geo + (size_t)k * ld + 16, cin + (size_t)k * ld + 16, (size_t)nb * f);
            for (int n = 0; n < 16; n++) assert_true(geo[(size_t)k * ld + n] == 0.0f);
        }
        clx_free(c, b_e2);
        free(e2);
    }
    clx_free(c, b_geo);
    free(geo);

    // reference, sample by sample
    double *W0 = wd(&t, t.w.d0, (size_t)H * din), *W1 = wd(&t, t.w.d1, 16 * H);
    double *C0 = wd(&t, t.w.c0, H * 32), *C1 = wd(&t, t.w.c1, H * H), *C2 = wd(&t, t.w.c2, 3 * H);
    double *R_hid = calloc(H * L, 8), *R_cin = calloc(32 * L, 8), *R_h1 = calloc(H * L, 8), *R_h2 = calloc(H * L, 8);
    double *R_rgb = calloc(3 * L, 8), *R_dgeo = calloc(16 * L, 8), *R_dhid = calloc(H * L, 8);
    double *R_dh1 = calloc(H * L, 8), *R_dh2 = calloc(H * L, 8), *R_denc = calloc(din * L, 8);
    double *R_g = calloc(t.np, 8);
    for (int n = 0; n < N; n++) {
        double x[32], h[H], y[16], ci[32], a[H], b[H], cc[3], dl[3], da[H], db[H], dx[32], dh[H], de[32];
        col(enc, ld, n, din, x);
        ref_ngp_dens_fwd(din, x, W0, W1, h, y);
        for (int k = 0; k < 16; k++) { ci[k] = y[k]; ci[16 + k] = sh[(size_t)k * ld + n]; }
        ref_ngp_col_fwd(ci, C0, C1, C2, a, b, cc);
        col(dlogit, ld, n, 3, dl);
        ref_ngp_col_bwd(ci, dl, a, b, C0, C1, C2, da, db, dx, R_g + t.w.c0, R_g + t.w.c1, R_g + t.w.c2);
        dx[0] += dsig[n];
        ref_ngp_dens_bwd(din, x, dx, h, W0, W1, dh, de, R_g + t.w.d0, R_g + t.w.d1);
        for (int j = 0; j < H; j++) {
            R_hid[(size_t)j * ld + n] = h[j]; R_h1[(size_t)j * ld + n] = a[j]; R_h2[(size_t)j * ld + n] = b[j];
            R_dh1[(size_t)j * ld + n] = da[j]; R_dh2[(size_t)j * ld + n] = db[j]; R_dhid[(size_t)j * ld + n] = dh[j];
        }
        for (int k = 0; k < 32; k++) R_cin[(size_t)k * ld + n] = ci[k];
        for (int k = 0; k < 16; k++) R_dgeo[(size_t)k * ld + n] = dx[k];
        for (int k = 0; k < din; k++) R_denc[(size_t)k * ld + n] = de[k];
        for (int k = 0; k < 3; k++) R_rgb[(size_t)k * ld + n] = cc[k];
    }
    double at = 1e-4, rt = 1e-4; /* float accumulation over <= 64 terms of O(1) values */
    assert_true(close_rows("dens hid", hid, R_hid, H, N, ld, at, rt));
    assert_true(close_rows("dens out", cin, R_cin, 16, N, ld, at, rt));
    assert_true(close_rows("col h1", h1, R_h1, H, N, ld, at, rt));
    assert_true(close_rows("col h2", h2, R_h2, H, N, ld, at, rt));
    assert_true(close_rows("col rgb", rgb, R_rgb, 3, N, ld, at, rt));
    assert_true(close_rows("col dh2", dh2, R_dh2, H, N, ld, at, rt));
    assert_true(close_rows("col dh1", dh1, R_dh1, H, N, ld, at, rt));
    assert_true(close_rows("col dgeo", dgeo, R_dgeo, 16, N, ld, at, rt));
    assert_true(close_rows("dens dhid", dhid, R_dhid, H, N, ld, at, rt));
    assert_true(close_rows("dens denc", denc, R_denc, din, N, ld, at, rt));
    /* weight gradients: sums over N samples of O(1) products */
    double gat = 1e-5 * N, grt = 1e-4;
    assert_true(close_d("dW density.0", grad + t.w.d0, R_g + t.w.d0, (size_t)H * din, gat, grt));
    assert_true(close_d("dW density.1", grad + t.w.d1, R_g + t.w.d1, 16 * H, gat, grt));
    assert_true(close_d("dW color.0", grad + t.w.c0, R_g + t.w.c0, H * 32, gat, grt));
    assert_true(close_d("dW color.1", grad + t.w.c1, R_g + t.w.c1, H * H, gat, grt));
    assert_true(close_d("dW color.2", grad + t.w.c2, R_g + t.w.c2, 3 * H, gat, grt));

    /* the same weight gradients again: bit for bit */
    zero_buf(c, b_grad, t.np * f);
    ngp_wgrad(&o, N, ld, H, H, b_dh2, b_h1, dp(b_grad, t.w.c1));
    float *again = rd(c, b_grad, t.np);
    assert_memory_equal(again + t.w.c1, grad + t.w.c1, H * H * f);
    /* the whole backward in chunks of BWD_CHUNK samples (the last one ragged where the
     * chunk does not divide N): the same bits as the kernels one by one above */
    zero_buf(c, b_grad, t.np * f);
    zero_buf(c, b_denc, din * L * f);
    ngp_mlp_bwd(&o, N, ld, b_dl, b_ds, b_enc, b_hid, b_cin, b_h1, b_h2, P, &t.w, b_denc, b_grad);
    float *g2 = rd(c, b_grad, t.np), *denc2 = rd(c, b_denc, din * L);
    assert_memory_equal(g2, grad, t.np * f);
    assert_memory_equal(denc2, denc, din * L * f);
    free(g2); free(denc2);

    for (int i = 0; i < 11; i++) clx_free(c, all[i]);
    clx_free(c, P); clx_free(c, b_enc); clx_free(c, b_dl); clx_free(c, b_ds);
    void *hs[] = {enc, sh, dlogit, dsig, hid, cin, h1, h2, rgb, dgeo, dhid, dh1, dh2, denc, grad, again,
                  W0, W1, C0, C1, C2, R_hid, R_cin, R_h1, R_h2, R_rgb, R_dgeo, R_dhid, R_dh1, R_dh2, R_denc, R_g, t.P};
    for (size_t i = 0; i < sizeof hs / sizeof *hs; i++) free(hs[i]);
    ngp_ops_free(&o);
}

static void test_nets_vw16(void **state) { (void)state; check_nets(16); }
static void test_nets_vw1(void **state) { (void)state; check_nets(1); }
/* other tile sizes ($CLNERF_TINYMLP_OPTS): ragged weight-gradient tiles (3 x 4 and
 * 4 x 3 leave partial tiles on 64 x 32, 16 x 64 and 3 x 64), 4-wide lanes, two
 * vectors per work-item, JB 2 and 8, ordinary stores; the backward in chunks of 32
 * and 48 samples with partials of 16 (N = 40: 32 + 8 real and 40; N = 1000: 31 x 32
 * + 8, 20 x 48 + 40), at vector widths 16 and 1, and all at once (BWD_CHUNK 0) */
static void test_nets_tiles(void **state) {
    (void)state;
    const char *opts[] = {"-DWVW=4 -DWM=4 -DWK=3 -DNS=2 -DJB=8", "-DWVW=16 -DWM=3 -DWK=4 -DJB=2 -DNT_STORE=0",
                          "-DWCHUNK=16 -DBWD_CHUNK=32", "-DWCHUNK=16 -DBWD_CHUNK=48 -DNS=2", "-DBWD_CHUNK=0",
                          "-DWVW=1 -DWCHUNK=16 -DBWD_CHUNK=32"};
    int vws[] = {16, 16, 16, 16, 16, 1};
    for (int i = 0; i < 6; i++) {
        setenv("CLNERF_TINYMLP_OPTS", opts[i], 1);
        check_nets(vws[i]);
    }
    unsetenv("CLNERF_TINYMLP_OPTS");
    /* a bad tunable is refused */
    Clx *c = th_cl();
    NgpGrid g;
    assert_int_equal(ngp_grid_init(&g, 16, 2, 12, 16, 256), 0);
    NgpOps o;
    setenv("CLNERF_TINYMLP_OPTS", "-DWVW=3", 1);
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 16), CN_EINPUT);
    setenv("CLNERF_TINYMLP_OPTS", "-DFOO=1", 1);
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 16), CN_EINPUT);
    setenv("CLNERF_TINYMLP_OPTS", "-DWCHUNK=24", 1); /* not a multiple of 16 */
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 16), CN_EINPUT);
    setenv("CLNERF_TINYMLP_OPTS", "-DWCHUNK=32 -DBWD_CHUNK=48", 1); /* not a multiple of WCHUNK */
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 16), CN_EINPUT);
    unsetenv("CLNERF_TINYMLP_OPTS");
    cn_errclear();
}

/* The reference backward against central differences of the reference forward:
 * L = sum_o r_o rgb_o (colour net on a density net), in double. */
static double loss_of(int din, const double *x, const double *sh, const double *W0, const double *W1,
                      const double *C0, const double *C1, const double *C2, const double *r) {
    double h[H], y[16], ci[32], a[H], b[H], cc[3];
    ref_ngp_dens_fwd(din, x, W0, W1, h, y);
    for (int k = 0; k < 16; k++) { ci[k] = y[k]; ci[16 + k] = sh[k]; }
    ref_ngp_col_fwd(ci, C0, C1, C2, a, b, cc);
    return r[0] * cc[0] + r[1] * cc[1] + r[2] * cc[2];
}

static void test_reference_fd(void **state) {
    (void)state;
    int din = 8;
    double W0[H * 8], W1[16 * H], C0[H * 32], C1[H * H], C2[3 * H], x[8], sh[16], r[3] = {0.3, -0.7, 0.5};
    double *ws[] = {W0, W1, C0, C1, C2, x, sh};
    size_t ns[] = {H * 8, 16 * H, H * 32, H * H, 3 * H, 8, 16};
    for (int i = 0; i < 7; i++)
        for (size_t k = 0; k < ns[i]; k++) ws[i][k] = (cn_rng_uniform(40 + i, 0, (uint32_t)k) - 0.5) * 0.8;
    /* analytic: the colour net's dlogit = r * rgb(1 - rgb) */
    double h[H], y[16], ci[32], a[H], b[H], cc[3], dl[3], da[H], db[H], dx[32], dh[H], de[8];
    double gW0[H * 8] = {0}, gW1[16 * H] = {0}, gC0[H * 32] = {0}, gC1[H * H] = {0}, gC2[3 * H] = {0};
    ref_ngp_dens_fwd(din, x, W0, W1, h, y);
    for (int k = 0; k < 16; k++) { ci[k] = y[k]; ci[16 + k] = sh[k]; }
    ref_ngp_col_fwd(ci, C0, C1, C2, a, b, cc);
    for (int o = 0; o < 3; o++) dl[o] = r[o] * cc[o] * (1 - cc[o]);
    ref_ngp_col_bwd(ci, dl, a, b, C0, C1, C2, da, db, dx, gC0, gC1, gC2);
    ref_ngp_dens_bwd(din, x, dx, h, W0, W1, dh, de, gW0, gW1);
    double *grads[] = {gW0, gW1, gC0, gC1, gC2, de};
    double worst = 0, eps = 1e-6;
    for (int i = 0; i < 6; i++)
        for (size_t k = 0; k < ns[i]; k += 7) {
            double keep = ws[i][k];
            ws[i][k] = keep + eps;
            double lp = loss_of(din, x, sh, W0, W1, C0, C1, C2, r);
            ws[i][k] = keep - eps;
            double lm = loss_of(din, x, sh, W0, W1, C0, C1, C2, r);
            ws[i][k] = keep;
            double fd = (lp - lm) / (2 * eps), d = fabs(fd - grads[i][k]);
            if (d > worst) worst = d;
            if (!(d <= 1e-7 + 1e-5 * fabs(fd)))
                fail_msg("tensor %d element %zu: analytic %.9g, finite differences %.9g", i, k, grads[i][k], fd);
        }
    print_message("MLP reference vs finite differences: worst |d| %.3g\n", worst);
}

/* The loss of the kernel FD test over samples n0..n1-1: L = sum_n (r_n . rgb_n +
 * q_n sigma_n), in double by the reference; *sig: a checksum of the ReLU masks (a
 * perturbation that moves a unit across its kink is not differentiable there). */
static double loss_fd(const Nets *t, const double *Wt, const double *enc, const double *sh, const double *r,
                      const double *q, int ld, int n0, int n1, double *sig) {
    double L = 0, s = 0;
    for (int n = n0; n < n1; n++) {
        double x[32], h[H], y[16], ci[32], a[H], b[H], cc[3];
        for (int k = 0; k < t->din; k++) x[k] = enc[(size_t)k * ld + n];
        ref_ngp_dens_fwd(t->din, x, Wt + t->w.d0, Wt + t->w.d1, h, y);
        for (int k = 0; k < 16; k++) { ci[k] = y[k]; ci[16 + k] = sh[(size_t)k * ld + n]; }
        ref_ngp_col_fwd(ci, Wt + t->w.c0, Wt + t->w.c1, Wt + t->w.c2, a, b, cc);
        for (int o = 0; o < 3; o++) L += r[(size_t)o * ld + n] * cc[o];
        L += q[n] * y[0];
        for (int j = 0; j < H; j++) s += (h[j] > 0) * (j + 1) + (a[j] > 0) * (j + 65) + (b[j] > 0) * (j + 129);
    }
    *sig = s;
    return L;
}

/* ngp_mlp_bwd in chunks that do not divide N (32 samples, partials of 16) against
 * central differences of the reference forward in double: every 23rd weight and the
 * encoding of 3 samples; differences that cross a ReLU kink are skipped. */
static void test_chunked_fd(void **state) {
    (void)state;
    Clx *c = th_cl();
    NgpGrid g;
    assert_int_equal(ngp_grid_init(&g, 16, 2, 12, 16, 256), 0);
    setenv("CLNERF_TINYMLP_OPTS", "-DWCHUNK=16 -DBWD_CHUNK=32", 1);
    NgpOps o;
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 0), 0);
    unsetenv("CLNERF_TINYMLP_OPTS");
    Nets t;
    nets_make(&t, 32, 11);
    int N = th_small() ? 40 : 100, ld = (int)ngp_ld((size_t)N), din = t.din;
    size_t f = sizeof(float), L = (size_t)ld;
    float *enc = calloc(din * L, f), *cin0 = calloc(32 * L, f), *r = calloc(3 * L, f), *q = calloc(L, f);
    float *dl = calloc(3 * L, f);
    th_fill_uniform(enc, din * L, 12, -1, 1);
    th_fill_uniform(cin0 + 16 * L, 16 * L, 13, -1, 1);
    th_fill_uniform(r, 3 * L, 14, -1, 1);
    th_fill_uniform(q, L, 15, -1, 1);
    cl_mem P = clx_alloc_copy(c, t.P, t.np * f), b_enc = clx_alloc_copy(c, enc, din * L * f);
    cl_mem b_cin = clx_alloc_copy(c, cin0, 32 * L * f), b_ds = clx_alloc_copy(c, q, L * f);
    const size_t HR = NGP_HROWS;
    cl_mem b_hid = clx_alloc(c, HR * L * f), b_h1 = clx_alloc(c, HR * L * f), b_h2 = clx_alloc(c, HR * L * f);
    cl_mem b_rgb = clx_alloc(c, 3 * L * f), b_dl = clx_alloc(c, 3 * L * f), b_denc = clx_alloc(c, din * L * f);
    cl_mem b_grad = clx_alloc(c, t.np * f);
    cl_mem zs[] = {b_hid, b_h1, b_h2, b_rgb, b_denc, b_grad};
    size_t zn[] = {HR * L, HR * L, HR * L, 3 * L, din * L, t.np};
    for (int i = 0; i < 6; i++) zero_buf(c, zs[i], zn[i] * f);
    ngp_dens_fwd(&o, N, ld, b_enc, P, &t.w, b_hid, b_cin);
    ngp_col_fwd(&o, N, ld, b_cin, P, &t.w, b_h1, b_h2, b_rgb);
    float *rgb = rd(c, b_rgb, 3 * L);
    for (size_t i = 0; i < 3 * L; i++) dl[i] = (float)((double)r[i] * rgb[i] * (1.0 - rgb[i])); /* dL/dlogit */
    clx_write(c, b_dl, dl, 3 * L * f);
    ngp_mlp_bwd(&o, N, ld, b_dl, b_ds, b_enc, b_hid, b_cin, b_h1, b_h2, P, &t.w, b_denc, b_grad);
    float *grad = rd(c, b_grad, t.np), *denc = rd(c, b_denc, din * L);

    double *Wt = malloc(t.np * sizeof *Wt), *E = malloc(din * L * sizeof *E), *S = malloc(16 * L * sizeof *S);
    double *R = malloc(3 * L * sizeof *R), *Q = malloc(L * sizeof *Q);
    for (size_t i = 0; i < t.np; i++) Wt[i] = t.P[i];
    for (size_t i = 0; i < din * L; i++) E[i] = enc[i];
    for (size_t i = 0; i < 16 * L; i++) S[i] = cin0[16 * L + i];
    for (size_t i = 0; i < 3 * L; i++) R[i] = r[i];
    for (size_t i = 0; i < L; i++) Q[i] = q[i];
    double eps = 1e-6, worst = 0, s0, sp, sm;
    int checked = 0, skipped = 0;
    loss_fd(&t, Wt, E, S, R, Q, ld, 0, N, &s0);
    for (size_t i = t.w.d0; i < t.np; i += 23) { /* weights of every layer */
        double keep = Wt[i];
        Wt[i] = keep + eps;
        double lp = loss_fd(&t, Wt, E, S, R, Q, ld, 0, N, &sp);
        Wt[i] = keep - eps;
        double lm = loss_fd(&t, Wt, E, S, R, Q, ld, 0, N, &sm);
        Wt[i] = keep;
        if (sp != s0 || sm != s0) { skipped++; continue; }
        double fd = (lp - lm) / (2 * eps), d = fabs(fd - grad[i]);
        if (d > worst) worst = d;
        checked++;
        if (!(d <= 1e-4 + 1e-4 * fabs(fd))) fail_msg("weight %zu: kernels %.9g, finite differences %.9g", i, grad[i], fd);
    }
    int ns[3] = {0, 33, N - 1}; /* the first chunk, the second, the ragged last one */
    for (int si = 0; si < 3; si++)
        for (int k = 0; k < din; k++) {
            int n = ns[si];
            size_t i = (size_t)k * ld + n;
            double keep = E[i];
            E[i] = keep + eps;
            double lp = loss_fd(&t, Wt, E, S, R, Q, ld, n, n + 1, &sp);
            E[i] = keep - eps;
            double lm = loss_fd(&t, Wt, E, S, R, Q, ld, n, n + 1, &sm);
            E[i] = keep;
            double b0;
            loss_fd(&t, Wt, E, S, R, Q, ld, n, n + 1, &b0);
            if (sp != b0 || sm != b0) { skipped++; continue; }
            double fd = (lp - lm) / (2 * eps), d = fabs(fd - denc[i]);
            if (d > worst) worst = d;
            checked++;
            if (!(d <= 1e-5 + 1e-4 * fabs(fd)))
                fail_msg("denc row %d sample %d: kernels %.9g, finite differences %.9g", k, n, denc[i], fd);
        }
    print_message("chunked MLP backward vs finite differences: %d checked, %d skipped (ReLU kink), worst |d| %.3g\n",
                  checked, skipped, worst);
    assert_true(skipped * 10 < checked);
    for (int i = 0; i < 6; i++) clx_free(c, zs[i]);
    clx_free(c, P); clx_free(c, b_enc); clx_free(c, b_cin); clx_free(c, b_ds); clx_free(c, b_dl);
    void *hs[] = {enc, cin0, r, q, dl, rgb, grad, denc, Wt, E, S, R, Q, t.P};
    for (size_t i = 0; i < sizeof hs / sizeof *hs; i++) free(hs[i]);
    ngp_ops_free(&o);
}

/* Throughput on this device (not under Oclgrind). */
static void test_speed(void **state) {
    (void)state;
    Clx *c = th_cl();
    if (th_small()) skip();
    NgpGrid g;
    assert_int_equal(ngp_grid_init(&g, 16, 2, 12, 16, 256), 0);
    NgpOps o;
    assert_int_equal(ngp_ops_init(&o, c, &g, NGP_BWD_OWNER, 0), 0);
    Nets t;
    nets_make(&t, 32, 5);
    int N = 1 << 16, ld = (int)ngp_ld((size_t)N);
    size_t f = 4, L = (size_t)ld;
    cl_mem P = clx_alloc_copy(c, t.P, t.np * f), G = clx_alloc(c, t.np * f);
    cl_mem bufs[12];
    size_t rows[12] = {32, NGP_HROWS, 32, NGP_HROWS, NGP_HROWS, 3, 3, 1, H, H, 16, H};
    for (int i = 0; i < 12; i++) {
        bufs[i] = clx_alloc(c, rows[i] * L * f);
        zero_buf(c, bufs[i], rows[i] * L * f);
    }
    zero_buf(c, G, t.np * f);
    cl_mem enc = bufs[0], hid = bufs[1], cin = bufs[2], h1 = bufs[3], h2 = bufs[4], rgb = bufs[5], dl = bufs[6];
    cl_mem ds = bufs[7], dh1 = bufs[8], dh2 = bufs[9], dgeo = bufs[10], dhid = bufs[11];
    /* best of 3 after a warm-up, wall time and the process's CPU time (the machine
     * is shared: CPU time over the 2 cores shows what an idle machine would do) */
    double tm[6] = {1e30, 1e30, 1e30, 1e30, 1e30, 1e30}, tc[6] = {1e30, 1e30, 1e30, 1e30, 1e30, 1e30};
    for (int rep = 0; rep < 4; rep++)
        for (int s = 0; s < 6; s++) {
            double t0 = cn_now(), c0 = (double)clock() / CLOCKS_PER_SEC;
            if (s == 0) ngp_dens_fwd(&o, N, ld, enc, P, &t.w, hid, cin);
            if (s == 1) ngp_col_fwd(&o, N, ld, cin, P, &t.w, h1, h2, rgb);
            if (s == 2) ngp_col_bwd(&o, N, ld, dl, ds, h1, h2, P, &t.w, dh1, dh2, dgeo);
            if (s == 3) ngp_dens_bwd(&o, N, ld, dgeo, hid, P, &t.w, dhid, enc);
            if (s == 4) {
                ngp_wgrad(&o, N, ld, H, 32, dhid, enc, dp(G, t.w.d0));
                ngp_wgrad(&o, N, ld, 16, H, dgeo, hid, dp(G, t.w.d1));
                ngp_wgrad(&o, N, ld, H, 32, dh1, cin, dp(G, t.w.c0));
                ngp_wgrad(&o, N, ld, H, H, dh2, h1, dp(G, t.w.c1));
                ngp_wgrad(&o, N, ld, 3, H, dl, h2, dp(G, t.w.c2));
            }
            if (s == 5) ngp_mlp_bwd(&o, N, ld, dl, ds, enc, hid, cin, h1, h2, P, &t.w, dh1, G);
            clx_finish(c);
            double dw = cn_now() - t0, dc = ((double)clock() / CLOCKS_PER_SEC - c0) / c->compute_units;
            if (rep && dw < tm[s]) tm[s] = dw;
            if (rep && dc < tc[s]) tc[s] = dc;
        }
    double macs[6] = {H * 32 + 16 * H, H * 32 + H * H + 3 * H, 3 * H + H * H + 16 * H, 16 * H + H * 32,
                      H * 32 + 16 * H + H * 32 + H * H + 3 * H, 2 * (H * 32 + 16 * H + H * 32 + H * H + 3 * H)};
    const char *names[6] = {"density fwd", "colour fwd", "colour bwd (data)", "density bwd (data)", "weight grads",
                            "mlp_bwd (chunks)"};
    for (int i = 0; i < 6; i++)
        print_message("%-20s %7.2f M samples/s %6.1f GFLOP/s (by CPU time: %7.2f M/s %6.1f GFLOP/s)\n", names[i],
                      N / tm[i] / 1e6, 2 * macs[i] * N / tm[i] / 1e9, N / tc[i] / 1e6, 2 * macs[i] * N / tc[i] / 1e9);
    for (int i = 0; i < 12; i++) clx_free(c, bufs[i]);
    clx_free(c, P); clx_free(c, G);
    free(t.P);
    ngp_ops_free(&o);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reference_fd),
        cmocka_unit_test(test_nets_vw16),
        cmocka_unit_test(test_nets_vw1),
        cmocka_unit_test(test_nets_tiles),
        cmocka_unit_test(test_chunked_fd),
        cmocka_unit_test(test_speed),
    };
    return cmocka_run_group_tests_name("tinymlp", tests, NULL, NULL);
}
