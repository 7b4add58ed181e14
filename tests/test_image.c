/* test_image.c - the OpenImageIO shim: 8-bit PNG, 16-bit PNG (hand-made), EXR and
 * TIFF float round trips, JPEG reads, header probes, the exact area downscale, atomic writes
 * (no temp files left behind) and clean errors on missing, garbage and lying files. */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "img/image.h"
#include "th_png.h"
#include "util/util.h"

/* Under AddressSanitizer: OIIO's PNG reader leaves libpng by longjmp on a truncated
 * file and leaks a std::string inside OIIO; full stack unwinding lets the
 * tests/lsan.supp entry for libOpenImageIO see whose it is. */
const char *__asan_default_options(void);
const char *__asan_default_options(void) { return "fast_unwind_on_malloc=0"; }

static char path_buf[2048];
static const char *tmp_path(const char *name) {
    return cn_path_join(path_buf, sizeof path_buf, th_tmpdir(), name);
}

/* Whether OpenImageIO is mapped into this process (/proc/self/maps). */
static int oiio_mapped(void) {
    FILE *f = fopen("/proc/self/maps", "r");
    if (!f) return -1;
    char line[4096];
    int found = 0;
    while (!found && fgets(line, sizeof line, f)) found = strstr(line, "libOpenImageIO") != NULL;
    fclose(f);
    return found;
}

/* OpenImageIO (261 libraries, 0.3-0.5 s of dynamic linking) is loaded at the first image
 * call, not at start (src/img/image_load.c): this test runs first in its process. */
static void test_loaded_on_first_use(void **state) {
    (void)state;
    if (oiio_mapped() < 0) skip();
    assert_int_equal(oiio_mapped(), 0);
    Image im = {0};
    img_free(&im); /* no image yet: nothing to load */
    assert_int_equal(oiio_mapped(), 0);
    int w, h, c;
    assert_int_equal(img_probe(tmp_path("no_such_image.png"), &w, &h, &c), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "no_such_image.png"));
    cn_errclear();
    assert_int_equal(oiio_mapped(), 1);
}

// --- round trips -------------------------------------------------------------
static void test_png8_round_trip(void **state) {
    (void)state;
    const int w = 7, h = 5;
    for (int c = 1; c <= 4; c++) {
        if (c == 2) continue;
        float *px = malloc(sizeof(float) * w * h * c);
        for (int i = 0; i < w * h * c; i++) px[i] = (float)((i * 37 + c) % 256) / 255.0f;
        if (c == 4) /* fully transparent pixels keep their colour (unassociated alpha) */
            for (int i = 0; i < w * h; i++) px[i * 4 + 3] = (i % 3) ? (float)(i % 256) / 255.0f : 0.0f;
        char name[32];
        snprintf(name, sizeof name, "rt%d.png", c);
        const char *p = tmp_path(name);
        assert_int_equal(img_write_png(p, w, h, c, px), 0);
        int pw, ph, pc;
        assert_int_equal(img_probe(p, &pw, &ph, &pc), 0);
        assert_int_equal(pw, w); assert_int_equal(ph, h); assert_int_equal(pc, c);
        Image im;
        assert_int_equal(img_read(p, &im), 0);
        assert_int_equal(im.w, w); assert_int_equal(im.h, h); assert_int_equal(im.c, c);
        assert_true(th_allclose("png8", im.px, px, (size_t)w * h * c, 1e-6, 0));
        img_free(&im);
        free(px);
    }
}

static void test_png8_clamps_and_rounds(void **state) {
    (void)state;
    float px[6] = {-0.5f, 1.5f, NAN, 0.5f / 255.0f + 1e-4f, 0.4999f / 255.0f, 1.0f};
    float want[6] = {0, 1, 0, 1.0f / 255.0f, 0, 1};
    const char *p = tmp_path("clamp.png");
    assert_int_equal(img_write_png(p, 2, 1, 3, px), 0);
    Image im;
    assert_int_equal(img_read(p, &im), 0);
    assert_true(th_allclose("clamped", im.px, want, 6, 1e-6, 0));
    img_free(&im);
}

static void test_png16_read(void **state) {
    (void)state;
    const int w = 4, h = 3, c = 3;
    uint16_t v[4 * 3 * 3];
    float want[4 * 3 * 3];
    for (int i = 0; i < w * h * c; i++) {
        v[i] = (uint16_t)(i * 1871 + 3);
        want[i] = (float)v[i] / 65535.0f;
    }
    const char *p = tmp_path("p16.png");
    assert_int_equal(th_png_write16(p, w, h, c, v), 0);
    Image im;
    assert_int_equal(img_read(p, &im), 0);
    assert_int_equal(im.w, w); assert_int_equal(im.h, h); assert_int_equal(im.c, c);
    assert_true(th_allclose("png16", im.px, want, (size_t)w * h * c, 1e-6, 0));
    img_free(&im);
}

static void float_round_trip(const char *name, int c) {
    const int w = 9, h = 4;
    float *px = malloc(sizeof(float) * w * h * c);
    th_fill_uniform(px, (size_t)w * h * c, 7, -3.0f, 100.0f);
    const char *p = tmp_path(name);
    assert_int_equal(img_write_float(p, w, h, c, px), 0);
    Image im;
    assert_int_equal(img_read(p, &im), 0);
    assert_int_equal(im.w, w); assert_int_equal(im.h, h); assert_int_equal(im.c, c);
    assert_true(th_allclose(name, im.px, px, (size_t)w * h * c, 0, 0));
    img_free(&im);
    free(px);
}

static void test_float_round_trips(void **state) {
    (void)state;
    float_round_trip("f1.exr", 1);
    float_round_trip("f3.exr", 3);
    float_round_trip("f4.exr", 4);
    float_round_trip("f1.tiff", 1);
    float_round_trip("f3.tif", 3);
}

static void test_jpeg_read(void **state) {
    (void)state;
    const int w = 16, h = 8;
    float px[16 * 8 * 3];
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int k = 0; k < 3; k++) px[(y * w + x) * 3 + k] = 0.2f + 0.03f * (float)x + 0.05f * (float)k;
    const char *p = tmp_path("smooth.jpg");
    assert_int_equal(img_write_png(p, w, h, 3, px), 0);
    Image im;
    assert_int_equal(img_read(p, &im), 0);
    assert_int_equal(im.c, 3);
    assert_true(th_allclose("jpeg (lossy)", im.px, px, (size_t)w * h * 3, 0.03, 0));
    img_free(&im);
}

// --- downscale ---------------------------------------------------------------
static void test_downscale_exact(void **state) {
    (void)state;
    const int w = 6, h = 4, c = 2, f = 2;
    Image in = {w, h, c, malloc(sizeof(float) * w * h * c)};
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            in.px[(y * w + x) * c + 0] = (float)(x + 10 * y);
            in.px[(y * w + x) * c + 1] = (float)((x + y) % 2); /* checkerboard -> 0.5 */
        }
    Image out;
    assert_int_equal(img_downscale(&in, f, &out), 0);
    assert_int_equal(out.w, 3); assert_int_equal(out.h, 2); assert_int_equal(out.c, 2);
    float want[3 * 2 * 2];
    for (int y = 0; y < 2; y++)
        for (int x = 0; x < 3; x++) {
            /* mean of x in {2x, 2x+1} = 2x + 0.5; of 10y in {20y, 20y+10} = 20y + 5 */
            want[(y * 3 + x) * 2 + 0] = 2.0f * x + 0.5f + 20.0f * y + 5.0f;
            want[(y * 3 + x) * 2 + 1] = 0.5f;
        }
    assert_true(th_allclose("downscale", out.px, want, 12, 0, 0));
    img_free(&out);
    assert_int_equal(img_downscale(&in, 1, &out), 0);
    assert_true(th_allclose("factor 1", out.px, in.px, (size_t)w * h * c, 0, 0));
    img_free(&out);
    assert_int_equal(img_downscale(&in, 4, &out), CN_EINPUT); /* 6 is not divisible by 4 */
    assert_non_null(strstr(cn_errmsg(), "not divisible"));
    assert_null(out.px);
    img_free(&in);
}

// --- atomic writes and errors --------------------------------------------------
static void test_atomic_leaves_no_temp(void **state) {
    (void)state;
    char d[2048];
    snprintf(d, sizeof d, "%s/atomic", th_tmpdir());
    assert_int_equal(cn_mkdirs(d), 0);
    char p[2200];
    float px[12] = {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f, 0.7f, 0.8f, 0.9f, 1.0f, 0.0f, 0.5f};
    snprintf(p, sizeof p, "%s/a.png", d);
    assert_int_equal(img_write_png(p, 2, 2, 3, px), 0);
    assert_int_equal(img_write_png(p, 2, 2, 3, px), 0); /* overwrite */
    snprintf(p, sizeof p, "%s/b.exr", d);
    assert_int_equal(img_write_float(p, 2, 2, 3, px), 0);
    DIR *dir = opendir(d);
    assert_non_null(dir);
    int n = 0;
    struct dirent *e;
    while ((e = readdir(dir)) != NULL) {
        if (e->d_name[0] == '.' && (!e->d_name[1] || !strcmp(e->d_name, ".."))) continue;
        if (strcmp(e->d_name, "a.png") && strcmp(e->d_name, "b.exr")) fail_msg("stray file %s", e->d_name);
        n++;
    }
    closedir(dir);
    assert_int_equal(n, 2);
    snprintf(p, sizeof p, "%s/no/such/dir/x.png", d);
    assert_int_equal(img_write_png(p, 2, 2, 3, px), CN_ERUNTIME);
    assert_non_null(strstr(cn_errmsg(), "x.png"));
    assert_int_equal(img_write_png(tmp_path("c2.png"), 2, 2, 2, px), CN_ERUNTIME);
}

/* Issue 13: OpenImageIO stamped TIFF and EXR files with the current second, so the
 * same pixels written a second apart differed in a byte. Every writer's bytes must
 * depend on the pixels alone. */
static void test_writes_are_timeless(void **state) {
    (void)state;
    float px[4 * 4 * 4];
    th_fill_uniform(px, sizeof px / sizeof *px, 13, 0, 1);
    const char *exts[] = {"png", "exr", "tiff", "tif"};
    char a[2200], b[2200];
    for (size_t e = 0; e < sizeof exts / sizeof *exts; e++) {
        snprintf(a, sizeof a, "%s/timeless_a.%s", th_tmpdir(), exts[e]);
        snprintf(b, sizeof b, "%s/timeless_b.%s", th_tmpdir(), exts[e]);
        int png = !strcmp(exts[e], "png");
        assert_int_equal(png ? img_write_png(a, 4, 4, 4, px) : img_write_float(a, 4, 4, 4, px), 0);
        th_next_second();
        assert_int_equal(png ? img_write_png(b, 4, 4, 4, px) : img_write_float(b, 4, 4, 4, px), 0);
        size_t na, nb;
        char *x = cn_read_file(a, &na), *y = cn_read_file(b, &nb);
        assert_non_null(x);
        assert_non_null(y);
        if (na != nb || memcmp(x, y, na) != 0) {
            size_t i = 0;
            while (i < na && i < nb && x[i] == y[i]) i++;
            fail_msg("%s: written a second apart, the files differ (sizes %zu, %zu; first at byte %zu)", exts[e], na, nb, i);
        }
        free(x);
        free(y);
        /* and what was written still reads back */
        Image im;
        assert_int_equal(img_read(a, &im), 0);
        assert_int_equal(im.w, 4);
        if (!png) assert_true(th_allclose(exts[e], im.px, px, 64, 0, 0));
        img_free(&im);
    }
}

static void test_read_errors(void **state) {
    (void)state;
    Image im;
    const char *p = tmp_path("missing.png");
    assert_int_equal(img_read(p, &im), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "missing.png"));
    assert_non_null(strstr(cn_errmsg(), "not found"));
    assert_null(im.px);

    p = tmp_path("garbage.png");
    char junk[300];
    for (int i = 0; i < 300; i++) junk[i] = (char)(i * 91 + 7);
    assert_int_equal(th_write_bytes(p, junk, sizeof junk), 0);
    assert_int_equal(img_read(p, &im), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "garbage.png"));
    assert_null(strchr(cn_errmsg(), '\n'));
    print_message("garbage: %s\n", cn_errmsg());
    assert_int_equal(img_probe(p, NULL, NULL, NULL), CN_EINPUT);

    p = tmp_path("huge.png");
    assert_int_equal(th_png_write_liar(p, 20000, 30000), 0);
    assert_int_equal(img_probe(p, NULL, NULL, NULL), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "20000x30000"));
    assert_int_equal(img_read(p, &im), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "huge.png"));

    /* a truncated real PNG: header fine, pixel data cut off */
    p = tmp_path("trunc.png");
    float px[64 * 64 * 3];
    th_fill_uniform(px, 64 * 64 * 3, 3, 0, 1);
    assert_int_equal(img_write_png(p, 64, 64, 3, px), 0);
    size_t len;
    char *bytes = cn_read_file(p, &len);
    assert_non_null(bytes);
    assert_int_equal(th_write_bytes(p, bytes, len / 2), 0);
    free(bytes);
    assert_int_equal(img_read(p, &im), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "trunc.png"));
    print_message("truncated: %s\n", cn_errmsg());

    assert_int_equal(img_read(th_tmpdir(), &im), CN_EINPUT);
    assert_non_null(strstr(cn_errmsg(), "directory"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_loaded_on_first_use), /* first: no image call before it */
        cmocka_unit_test(test_png8_round_trip),
        cmocka_unit_test(test_png8_clamps_and_rounds),
        cmocka_unit_test(test_png16_read),
        cmocka_unit_test(test_float_round_trips),
        cmocka_unit_test(test_jpeg_read),
        cmocka_unit_test(test_downscale_exact),
        cmocka_unit_test(test_atomic_leaves_no_temp),
        cmocka_unit_test(test_writes_are_timeless),
        cmocka_unit_test(test_read_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
