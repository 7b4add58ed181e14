/* test_lpips.c - kernels/lpips.cl layer by layer against the plain-C reference, and the
 * whole LPIPS v0.1 distance against the lpips Python package (tests/fixtures/
 * make_lpips_fixtures.py) on the seeded random trunk of tools/lpips_weights.py with the
 * published lin weights (../shared/data/lpips/{alex,vgg}_lin.txt). Under Oclgrind: the smallest
 * alex fixture (32x32; vgg is skipped there: minutes per distance). */
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eval/lpips.h"
#include "harness.h"
#include "img/image.h"
#include "ref/metrics_ref.h"
#include "train/safetensors.h"
#include "util/util.h"

#define FIXTURES "tests/fixtures/"
#define SEED 1234u /* make_lpips_fixtures.py SEED */

// --- single layers ---------------------------------------------------------------------

/* pad_input + conv2d_relu on a batch of two vs ref_conv2d_relu, for each kernel/stride/padding
 * used, at widths that leave a partial pixel tile. */
static void test_conv(void **state) {
    (void)state;
    Clx *c = th_cl();
    /* k, s, p, ic, pixel tile */
    const int cfg[][5] = {{11, 4, 2, 3, 8}, {11, 4, 2, 3, 1}, {5, 1, 2, 16, 4}, {3, 1, 1, 24, 8}, {3, 1, 0, 8, 2}};
    char opts[160];
    cl_kernel kp = clx_kernel(c, "lpips.cl", "pad_input", lpips_conv_opts(opts, sizeof opts, 3, 1, 8));
    for (size_t t = 0; t < sizeof cfg / sizeof cfg[0]; t++) {
        int k = cfg[t][0], s = cfg[t][1], p = cfg[t][2], ic = cfg[t][3], px = cfg[t][4], oc = 16;
        int ih = th_small() ? 13 : 29, iw = th_small() ? 15 : 37, oh, ow, ph, pw;
        lpips_conv_geometry(ih, iw, k, s, p, px, &oh, &ow, &ph, &pw);
        size_t nin = (size_t)ic * ih * iw, nw = (size_t)oc * ic * k * k, nout = (size_t)oc * oh * ow;
        float *in = malloc(2 * nin * 4), *w = malloc(nw * 4), *wt = malloc(nw * 4), *b = malloc(oc * 4);
        float *got = malloc(2 * nout * 4), *ref = malloc(2 * nout * 4);
        th_fill_uniform(in, 2 * nin, 10 + (uint32_t)t, -1, 1);
        th_fill_uniform(w, nw, 20 + (uint32_t)t, -0.3f, 0.3f);
        th_fill_uniform(b, oc, 30 + (uint32_t)t, -0.2f, 0.2f);
        lpips_repack_conv(w, oc, ic, k, wt);
        for (int n = 0; n < 2; n++) ref_conv2d_relu(in + n * nin, ic, ih, iw, w, b, oc, k, s, p, ref + n * nout, oh, ow);
        cl_mem din = clx_alloc_copy(c, in, 2 * nin * 4), dw = clx_alloc_copy(c, wt, nw * 4);
        cl_mem db = clx_alloc_copy(c, b, oc * 4), dout = clx_alloc(c, 2 * nout * 4);
        cl_mem dpad = clx_alloc(c, (size_t)2 * ic * ph * pw * 4);
        CLX_ARG(kp, 0, din); CLX_ARG(kp, 1, dpad); CLX_ARG(kp, 2, ih); CLX_ARG(kp, 3, iw);
        CLX_ARG(kp, 4, ph); CLX_ARG(kp, 5, pw); CLX_ARG(kp, 6, p);
        size_t gp[3] = {(size_t)pw, (size_t)ph, (size_t)2 * ic};
        clx_run(c, kp, 3, gp, NULL);
        cl_kernel kk = clx_kernel(c, "lpips.cl", "conv2d_relu", lpips_conv_opts(opts, sizeof opts, k, s, px));
        CLX_ARG(kk, 0, dpad); CLX_ARG(kk, 1, dw); CLX_ARG(kk, 2, db); CLX_ARG(kk, 3, dout);
        CLX_ARG(kk, 4, ic); CLX_ARG(kk, 5, ph); CLX_ARG(kk, 6, pw); CLX_ARG(kk, 7, oc);
        CLX_ARG(kk, 8, oh); CLX_ARG(kk, 9, ow);
        size_t g[3] = {(size_t)(ow + px - 1) / px, (size_t)oh, 2 * oc / 8};
        clx_run(c, kk, 3, g, NULL);
        clx_read(c, dout, got, 2 * nout * 4);
        char what[64];
        snprintf(what, sizeof what, "conv k%d s%d p%d tile %d (%dx%d)", k, s, p, px, ow, oh);
        assert_true(th_allclose(what, got, ref, 2 * nout, 1e-5, 1e-5));
        clx_free(c, din); clx_free(c, dw); clx_free(c, db); clx_free(c, dout); clx_free(c, dpad);
        free(in); free(w); free(wt); free(b); free(got); free(ref);
    }
}

static void test_pool_prep_tap(void **state) {
    (void)state;
    Clx *c = th_cl();
    char opts[160];
    lpips_conv_opts(opts, sizeof opts, 3, 1, 8);
    /* max-pool 3/2 and 2/2 on (2*5, 15, 12) */
    const int pk[2][2] = {{3, 2}, {2, 2}};
    int nc = 10, ih = 15, iw = 12;
    float *in = malloc((size_t)nc * ih * iw * 4), *got = malloc((size_t)nc * ih * iw * 4), *ref = malloc((size_t)nc * ih * iw * 4);
    th_fill_uniform(in, (size_t)nc * ih * iw, 40, -1, 1);
    cl_mem din = clx_alloc_copy(c, in, (size_t)nc * ih * iw * 4), dout = clx_alloc(c, (size_t)nc * ih * iw * 4);
    for (int t = 0; t < 2; t++) {
        int k = pk[t][0], s = pk[t][1], oh = lpips_out_side(ih, k, s, 0), ow = lpips_out_side(iw, k, s, 0);
        cl_kernel kp = clx_kernel(c, "lpips.cl", "maxpool", opts);
        CLX_ARG(kp, 0, din); CLX_ARG(kp, 1, dout); CLX_ARG(kp, 2, ih); CLX_ARG(kp, 3, iw);
        CLX_ARG(kp, 4, oh); CLX_ARG(kp, 5, ow); CLX_ARG(kp, 6, k); CLX_ARG(kp, 7, s);
        size_t g[3] = {(size_t)ow, (size_t)oh, (size_t)nc};
        clx_run(c, kp, 3, g, NULL);
        clx_read(c, dout, got, (size_t)nc * oh * ow * 4);
        ref_maxpool(in, nc, ih, iw, k, s, ref, oh, ow);
        assert_true(th_allclose(k == 3 ? "maxpool 3/2" : "maxpool 2/2", got, ref, (size_t)nc * oh * ow, 0, 0));
    }
    /* the scaling layer on a pair of 9x7 images */
    int w = 9, h = 7;
    size_t n = (size_t)w * h * 3;
    float *x = malloc(2 * n * 4), *px = malloc(2 * n * 4), *rx = malloc(2 * n * 4);
    th_fill_uniform(x, 2 * n, 41, 0, 1);
    cl_mem dx = clx_alloc_copy(c, x, 2 * n * 4), dpx = clx_alloc(c, 2 * n * 4);
    cl_kernel kq = clx_kernel(c, "lpips.cl", "lpips_prep", opts);
    CLX_ARG(kq, 0, dx); CLX_ARG(kq, 1, dpx); CLX_ARG(kq, 2, w); CLX_ARG(kq, 3, h);
    size_t gq[3] = {(size_t)w, (size_t)h, 2};
    clx_run(c, kq, 3, gq, NULL);
    clx_read(c, dpx, px, 2 * n * 4);
    ref_lpips_prep(x, w, h, rx);
    ref_lpips_prep(x + n, w, h, rx + n);
    assert_true(th_allclose("lpips_prep", px, rx, 2 * n, 1e-6, 1e-6));
    /* the tap distance: (2, 40 channels, 50 pixels), lin >= 0 */
    int ch = 40, hw = 50;
    float *f = malloc((size_t)2 * ch * hw * 4), *lin = malloc(ch * 4), *d = malloc(hw * 4), *rdf = malloc(hw * 4);
    double *rd = malloc(hw * 8);
    th_fill_uniform(f, (size_t)2 * ch * hw, 42, 0, 2);
    th_fill_uniform(lin, ch, 43, 0, 0.5f);
    cl_mem df = clx_alloc_copy(c, f, (size_t)2 * ch * hw * 4), dl = clx_alloc_copy(c, lin, ch * 4), dd = clx_alloc(c, hw * 4);
    cl_kernel kt = clx_kernel(c, "lpips.cl", "lpips_tap", opts);
    CLX_ARG(kt, 0, df); CLX_ARG(kt, 1, dl); CLX_ARG(kt, 2, ch); CLX_ARG(kt, 3, hw); CLX_ARG(kt, 4, dd);
    clx_run1(c, kt, (size_t)hw, 0);
    clx_read(c, dd, d, hw * 4);
    ref_lpips_tap(f, f + (size_t)ch * hw, ch, hw, lin, rd);
    for (int i = 0; i < hw; i++) rdf[i] = (float)rd[i];
    assert_true(th_allclose("lpips_tap", d, rdf, hw, 1e-7, 1e-5));
    clx_free(c, din); clx_free(c, dout); clx_free(c, dx); clx_free(c, dpx);
    clx_free(c, df); clx_free(c, dl); clx_free(c, dd);
    free(in); free(got); free(ref); free(x); free(px); free(rx); free(f); free(lin); free(d); free(rdf); free(rd);
}

// --- whole distances -------------------------------------------------------------------

static float *read_rgb(const char *file, int *w, int *h) {
    char path[512];
    snprintf(path, sizeof path, FIXTURES "%s", file);
    Image im;
    if (img_read(path, &im)) { cn_report(); fail_msg("cannot read %s", path); }
    assert_int_equal(im.c, 3);
    *w = im.w; *h = im.h;
    return im.px;
}

/* The random-trunk weights file of `net` in the test's tmp dir (lin weights from ../shared). */
static const char *weights_file(int net, const char *lin_txt) {
    static char path[2][600];
    snprintf(path[net], sizeof path[net], "%s/lpips_%s_random.safetensors", th_tmpdir(), lpips_net_name(net));
    if (!cn_file_exists(path[net]) && ref_lpips_write_random(path[net], net, SEED, lin_txt))
        fail_msg("cannot write %s", path[net]);
    return path[net];
}

static void check_net(int net, const char *lin_txt) {
    Clx *c = th_cl();
    LpipsWeights lw;
    if (lpips_weights_load(&lw, weights_file(net, lin_txt), -1)) { cn_report(); fail_msg("cannot load the weights"); }
    assert_int_equal(lw.net, net);
    /* the published lin weights: per-tap sums from the reference */
    const double sums[2][5] = {{2.349532, 16.143027, 39.268439, 27.197178, 20.317177},
                               {6.925992, 8.858334, 17.515006, 51.521323, 47.034854}};
    for (int t = 0; t < LPIPS_TAPS; t++) {
        double s = 0;
        for (int i = 0; i < lpips_tap_channels(net)[t]; i++) s += lw.lin[t][i];
        assert_true(th_allclose_d("lin weight sum", &s, &sums[net][t], 1, 2e-6, 0));
    }
    Lpips l;
    lpips_init(&l, c, &lw);
    json_error_t e;
    json_t *j = json_load_file(FIXTURES "lpips_expected.json", 0, &e);
    if (!j) fail_msg("tests/fixtures/lpips_expected.json: %s", e.text);
    assert_int_equal(json_integer_value(json_object_get(j, "seed")), SEED);
    json_t *cases = json_object_get(j, "cases");
    int ncase = 0, smallest = net == LPIPS_ALEX ? 32 : 16;
    double worst = 0;
    for (size_t i = 0; i < json_array_size(cases); i++) {
        json_t *cs = json_array_get(cases, i);
        if (strcmp(json_string_value(json_object_get(cs, "net")), lpips_net_name(net))) continue;
        int fw = (int)json_integer_value(json_object_get(cs, "w"));
        if (th_small() && fw != smallest) continue;
        int w, h, w2, h2;
        float *a = read_rgb(json_string_value(json_object_get(cs, "a")), &w, &h);
        float *b = read_rgb(json_string_value(json_object_get(cs, "b")), &w2, &h2);
        double d, taps[LPIPS_TAPS], want = json_real_value(json_object_get(cs, "lpips")), wt[LPIPS_TAPS];
        for (int t = 0; t < LPIPS_TAPS; t++) wt[t] = json_real_value(json_array_get(json_object_get(cs, "taps"), t));
        double t0 = cn_now();
        assert_int_equal(lpips_distance(&l, a, b, w, h, &d, taps), 0);
        double dt = cn_now() - t0;
        print_message("%s %dx%d: lpips %.8f, package %.8f, |d| %.2g (%.3f s)\n", lpips_net_name(net), w, h, d, want,
                      fabs(d - want), dt);
        assert_true(th_allclose_d("lpips vs the lpips package", &d, &want, 1, 1e-6, 1e-5));
        assert_true(th_allclose_d("lpips taps vs the lpips package", taps, wt, LPIPS_TAPS, 1e-6, 1e-5));
        if (fabs(d - want) > worst) worst = fabs(d - want);
        if (!th_small()) { /* Oclgrind: one distance per net is all the time allows */
            double rt[LPIPS_TAPS], rd = ref_lpips(&lw, a, b, w, h, rt);
            assert_true(th_allclose_d("lpips vs ref", &d, &rd, 1, 1e-7, 1e-5));
            /* identical images: exactly 0; and the same bits twice */
            double z, d2;
            assert_int_equal(lpips_distance(&l, a, a, w, h, &z, NULL), 0);
            assert_true(z == 0.0);
            assert_int_equal(lpips_distance(&l, a, b, w, h, &d2, NULL), 0);
            assert_true(memcmp(&d, &d2, sizeof d) == 0);
        }
        free(a); free(b);
        ncase++;
    }
    assert_true(ncase > 0);
    print_message("%s: worst |d| vs the lpips package %.3g over %d pairs\n", lpips_net_name(net), worst, ncase);
    /* too small for the trunk */
    int ms = lpips_min_side(net);
    float *tiny = calloc((size_t)ms * ms * 3, 4);
    double d;
    assert_int_equal(lpips_distance(&l, tiny, tiny, ms - 1, ms, &d, NULL), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "needs at least"));
    if (!th_small()) assert_int_equal(lpips_distance(&l, tiny, tiny, ms, ms, &d, NULL), 0);
    free(tiny);
    json_decref(j);
    lpips_free(&l);
    lpips_weights_free(&lw);
}

static void test_alex(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(lin, "lpips/alex_lin.txt");
    assert_int_equal(lpips_min_side(LPIPS_ALEX), 31);
    check_net(LPIPS_ALEX, lin);
}

static void test_vgg(void **state) {
    (void)state;
    if (th_small()) { /* its layers are checked above; the whole net takes minutes under Oclgrind */
        print_message("SKIP: vgg distances under Oclgrind (too slow: about 160 MFLOP per 16x16 pair)\n");
        skip();
    }
    TH_SHARED_OR_SKIP(lin, "lpips/vgg_lin.txt");
    assert_int_equal(lpips_min_side(LPIPS_VGG), 16);
    check_net(LPIPS_VGG, lin);
}

// --- the weights file ------------------------------------------------------------------

static void write_bytes(const char *path, const void *p, size_t n) {
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(p, 1, n, f), n);
    fclose(f);
}

static void test_weights_file_errors(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(lin, "lpips/alex_lin.txt");
    LpipsWeights lw;
    char path[600];
    /* not a safetensors file */
    snprintf(path, sizeof path, "%s/garbage.safetensors", th_tmpdir());
    write_bytes(path, "this is not a safetensors file at all", 37);
    assert_int_equal(lpips_weights_load(&lw, path, -1), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), path));
    assert_null(strchr(cn_errmsg(), '\n'));
    /* a valid safetensors file (written by the official package) that holds no LPIPS net */
    assert_int_equal(lpips_weights_load(&lw, FIXTURES "st_small.safetensors", -1), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "not an LPIPS weights file"));
    St *st = st_open(FIXTURES "st_small.safetensors");
    assert_non_null(st);
    const int64_t *shape;
    int nd;
    const float *a = st_get(st, "a", &shape, &nd);
    assert_non_null(a);
    assert_int_equal(nd, 2); assert_true(shape[0] == 2 && shape[1] == 3);
    assert_true(a[5] == 5.0f);
    st_close(st);
    /* the alex file asked for as vgg; truncated; a wrong shape */
    const char *ok = weights_file(LPIPS_ALEX, lin);
    assert_int_equal(lpips_weights_load(&lw, ok, LPIPS_VGG), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "holds LPIPS alex weights, but --lpips-net is vgg"));
    size_t len;
    char *bytes = cn_read_file(ok, &len);
    assert_non_null(bytes);
    snprintf(path, sizeof path, "%s/truncated.safetensors", th_tmpdir());
    write_bytes(path, bytes, len / 2);
    assert_int_equal(lpips_weights_load(&lw, path, -1), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), path));
    free(bytes);
    StWriter *wr = st_writer_new();
    float zeros[64 * 3 * 5 * 5] = {0};
    int64_t bad[4] = {64, 3, 5, 5};
    st_writer_add(wr, "features.10.weight", 4, bad, zeros);
    st_writer_add(wr, "features.0.weight", 4, bad, zeros);
    snprintf(path, sizeof path, "%s/badshape.safetensors", th_tmpdir());
    assert_int_equal(st_write(path, wr), 0);
    st_writer_free(wr);
    assert_int_equal(lpips_weights_load(&lw, path, -1), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "features.0.weight: shape [64, 3, 5, 5], but LPIPS alex needs [64, 3, 11, 11]"));
}

static void test_find_weights(void **state) {
    (void)state;
    char buf[1024], why[2048];
    char *old_home = getenv("HOME") ? cn_strdup(getenv("HOME")) : NULL;
    setenv("HOME", th_tmpdir(), 1);
    unsetenv(LPIPS_ENV);
    if (!cn_file_exists("/usr/share/clnerf/lpips_vgg.safetensors")) {
        assert_null(lpips_find_weights(LPIPS_VGG, buf, sizeof buf, why, sizeof why));
        assert_non_null(strstr(why, "tools/lpips_weights.py --net vgg"));
        assert_non_null(strstr(why, ".cache/clnerf/lpips_vgg.safetensors"));
    }
    char dir[700], file[800];
    snprintf(dir, sizeof dir, "%s/.cache/clnerf", th_tmpdir());
    assert_int_equal(cn_mkdirs(dir), 0);
    snprintf(file, sizeof file, "%s/lpips_vgg.safetensors", dir);
    write_bytes(file, "x", 1);
    assert_non_null(lpips_find_weights(LPIPS_VGG, buf, sizeof buf, why, sizeof why));
    assert_string_equal(buf, file);
    setenv(LPIPS_ENV, "/some/where/else.safetensors", 1);
    assert_non_null(lpips_find_weights(LPIPS_VGG, buf, sizeof buf, why, sizeof why));
    assert_string_equal(buf, file); /* the variable names a missing file: the next place is used */
    unsetenv(LPIPS_ENV);
    if (old_home) { setenv("HOME", old_home, 1); free(old_home); }
}

/* Closes the device before exit: Oclgrind frees its per-thread API state before the
 * harness's atexit handler would release the buffers (valgrind: writes to freed memory). */
static int teardown(void **state) {
    (void)state;
    clx_close(th_cl());
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_conv),
        cmocka_unit_test(test_pool_prep_tap),
        cmocka_unit_test(test_alex),
        cmocka_unit_test(test_vgg),
        cmocka_unit_test(test_weights_file_errors),
        cmocka_unit_test(test_find_weights),
    };
    return cmocka_run_group_tests_name("lpips", tests, NULL, teardown);
}
