/* test_metrics.c - kernels/metrics.cl (PSNR sums, SSIM) against the plain-C reference
 * (tests/ref/metrics_ref.c) and against scikit-image's values for the PNG fixtures
 * (tests/fixtures/make_metrics_fixtures.py). */
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "eval/metrics.h"
#include "harness.h"
#include "img/image.h"
#include "ref/metrics_ref.h"
#include "util/util.h"

#define FIXTURES "tests/fixtures/"

static Metrics g_m;
static Metrics *metrics(void) {
    if (!g_m.c) metrics_init(&g_m, th_cl());
    return &g_m;
}

/* A smooth image with noise: SSIM's flat and busy regions both appear. */
static void fill_image(float *x, int w, int h, int ch, uint32_t seed, float noise) {
    for (int y = 0; y < h; y++)
        for (int i = 0; i < w; i++)
            for (int c = 0; c < ch; c++) {
                float u = cn_rng_uniform(seed, (uint32_t)c, (uint32_t)(y * w + i));
                float v = 0.5f + 0.4f * sinf(0.2f * i + c) * cosf(0.13f * y - c) + noise * (u - 0.5f);
                x[((size_t)y * w + i) * ch + c] = v < 0 ? 0 : v > 1 ? 1 : v;
            }
}

static void test_sums(void **state) {
    (void)state;
    Metrics *m = metrics();
    size_t n = th_small() ? 5003 : 1000003; /* not a multiple of the work-group size */
    float *a = malloc(n * 4), *b = malloc(n * 4);
    th_fill_uniform(a, n, 1, 0, 1);
    th_fill_uniform(b, n, 2, 0, 1);
    cl_mem da = clx_alloc_copy(m->c, a, n * 4), db = clx_alloc_copy(m->c, b, n * 4);
    double got = metrics_sqdiff_sum(m, da, db, n), ref = ref_sqdiff_sum(a, b, n);
    assert_true(th_allclose_d("sqdiff sum", &got, &ref, 1, 0, 1e-6));
    /* three segments of a's tail, after an offset */
    size_t seg = (n - 7) / 3;
    double s[3], r[3] = {0, 0, 0};
    metrics_sum_segments(m, da, 7, seg, 3, s);
    for (int j = 0; j < 3; j++)
        for (size_t i = 0; i < seg; i++) r[j] += a[7 + j * seg + i];
    assert_true(th_allclose_d("segment sums", s, r, 3, 0, 1e-6));
    /* fixed order: the same bits twice */
    double again = metrics_sqdiff_sum(m, da, db, n);
    assert_true(memcmp(&got, &again, sizeof got) == 0);
    clx_free(m->c, da); clx_free(m->c, db);
    free(a); free(b);
}

static void test_ssim_vs_ref(void **state) {
    (void)state;
    Metrics *m = metrics();
    int w = th_small() ? 23 : 61, h = th_small() ? 17 : 45, ch = 3; /* odd, non-square */
    size_t n = (size_t)w * h * ch;
    float *a = malloc(n * 4), *b = malloc(n * 4);
    fill_image(a, w, h, ch, 3, 0.3f);
    fill_image(b, w, h, ch, 4, 0.5f);
    ImageScores s;
    assert_int_equal(metrics_image(m, a, b, w, h, ch, &s), 0);
    /* the map itself, channel by channel */
    int wv = w - 10, hv = h - 10;
    float *map = malloc((size_t)wv * hv * ch * 4), *pa = malloc((size_t)w * h * 4), *pb = malloc((size_t)w * h * 4);
    double *rmap = malloc((size_t)wv * hv * 8);
    float *rmapf = malloc((size_t)wv * hv * 4);
    clx_read(m->c, m->map, map, (size_t)wv * hv * ch * 4);
    for (int c = 0; c < ch; c++) {
        for (int i = 0; i < w * h; i++) { pa[i] = a[i * ch + c]; pb[i] = b[i * ch + c]; }
        ref_ssim_map(pa, pb, w, h, rmap);
        for (int i = 0; i < wv * hv; i++) rmapf[i] = (float)rmap[i];
        assert_true(th_allclose("ssim map", map + (size_t)c * wv * hv, rmapf, (size_t)wv * hv, 2e-6, 1e-5));
    }
    double rch[3], rssim = ref_ssim(a, b, w, h, ch, rch);
    assert_true(th_allclose_d("ssim per channel", s.ssim_ch, rch, 3, 1e-6, 0));
    assert_true(th_allclose_d("ssim", &s.ssim, &rssim, 1, 1e-6, 0));
    double rmse = ref_sqdiff_sum(a, b, n) / (double)n;
    assert_true(th_allclose_d("mse", &s.mse, &rmse, 1, 0, 1e-6));
    free(a); free(b); free(map); free(pa); free(pb); free(rmap); free(rmapf);
}

static void test_identical_and_small(void **state) {
    (void)state;
    Metrics *m = metrics();
    int w = 16, h = 12;
    float *a = malloc((size_t)w * h * 3 * 4);
    fill_image(a, w, h, 3, 5, 0.2f);
    ImageScores s;
    assert_int_equal(metrics_image(m, a, a, w, h, 3, &s), 0);
    assert_true(isinf(s.psnr) && s.psnr > 0);
    assert_true(s.mse == 0.0);
    assert_true(s.ssim == 1.0); /* exactly: numerator and denominator are computed alike */
    /* a one-channel image, and one too small for the window */
    assert_int_equal(metrics_image(m, a, a, w * 3, h, 1, &s), 0);
    assert_true(s.ssim == 1.0);
    assert_int_equal(metrics_image(m, a, a, 10, 10, 3, &s), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "at least 11x11"));
    free(a);
}

static float *read_rgb(const char *file, int *w, int *h) {
    char path[512];
    snprintf(path, sizeof path, FIXTURES "%s", file);
    Image im;
    if (img_read(path, &im)) { cn_report(); fail_msg("cannot read %s", path); }
    assert_int_equal(im.c, 3);
    *w = im.w; *h = im.h;
    return im.px;
}

/* Against scikit-image (float64) on the committed PNG pairs: required to 1e-5. */
static void test_fixtures_skimage(void **state) {
    (void)state;
    Metrics *m = metrics();
    json_error_t e;
    json_t *j = json_load_file(FIXTURES "metrics_expected.json", 0, &e);
    if (!j) fail_msg("tests/fixtures/metrics_expected.json: %s", e.text);
    json_t *cases = json_object_get(j, "cases");
    double worst_ssim = 0, worst_psnr = 0;
    for (size_t i = 0; i < json_array_size(cases); i++) {
        json_t *cs = json_array_get(cases, i);
        const char *name = json_string_value(json_object_get(cs, "name"));
        int w, h, w2, h2;
        if (th_small() && strcmp(name, "noise") && strcmp(name, "white")) continue; /* Oclgrind: two 64x48 pairs */
        float *a = read_rgb(json_string_value(json_object_get(cs, "a")), &w, &h);
        float *b = read_rgb(json_string_value(json_object_get(cs, "b")), &w2, &h2);
        assert_int_equal(w, w2); assert_int_equal(h, h2);
        ImageScores s;
        assert_int_equal(metrics_image(m, a, b, w, h, 3, &s), 0);
        double psnr = json_real_value(json_object_get(cs, "psnr")), ssim = json_real_value(json_object_get(cs, "ssim"));
        double ch[3];
        for (int c = 0; c < 3; c++) ch[c] = json_real_value(json_array_get(json_object_get(cs, "ssim_channels"), c));
        print_message("%-9s %dx%d  psnr %.6f (skimage %.6f, |d| %.2g)  ssim %.8f (skimage %.8f, |d| %.2g)\n", name, w, h,
                      s.psnr, psnr, fabs(s.psnr - psnr), s.ssim, ssim, fabs(s.ssim - ssim));
        assert_true(th_allclose_d("psnr vs numpy", &s.psnr, &psnr, 1, 1e-5, 0));
        assert_true(th_allclose_d("ssim vs scikit-image", &s.ssim, &ssim, 1, 1e-5, 0));
        assert_true(th_allclose_d("ssim channels vs scikit-image", s.ssim_ch, ch, 3, 1e-5, 0));
        if (fabs(s.ssim - ssim) > worst_ssim) worst_ssim = fabs(s.ssim - ssim);
        if (fabs(s.psnr - psnr) > worst_psnr) worst_psnr = fabs(s.psnr - psnr);
        free(a); free(b);
    }
    print_message("worst |d| vs scikit-image: ssim %.3g, psnr %.3g dB\n", worst_ssim, worst_psnr);
    json_decref(j);
}

/* Closes the device before exit: Oclgrind frees its per-thread API state before the
 * harness's atexit handler would release the buffers (valgrind: writes to freed memory). */
static int teardown(void **state) {
    (void)state;
    metrics_free(&g_m);
    clx_close(th_cl());
    return 0;
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sums),
        cmocka_unit_test(test_ssim_vs_ref),
        cmocka_unit_test(test_identical_and_small),
        cmocka_unit_test(test_fixtures_skimage),
    };
    return cmocka_run_group_tests_name("metrics", tests, NULL, teardown);
}
