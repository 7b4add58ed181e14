/* fuzz_image.c - libFuzzer target: arbitrary bytes as an image file through the
 * image layer. input[0] picks the file's extension (png, jpg, exr, tif), input[1..]
 * is the file; img_probe, then (for headers up to 2^20 values: a legal 16384^2
 * header would make img_read allocate 4 GiB, which it may) img_read, which must
 * agree with the probe, and an area downscale by 2. Failures must be CN_EINPUT
 * with a message. */
#include "fuzz_common.h"

static char fz_image_dir[1024];

static void fz_image_check(int rc, const char *what) {
    if (rc != 0 && (rc != CN_EINPUT || !cn_errmsg()[0])) {
        fprintf(stderr, "fuzz: %s returned %d with message '%s'\n", what, rc, cn_errmsg());
        abort();
    }
}

static int fuzz_image(const uint8_t *d, size_t n) {
    static const char *const ext[4] = {"png", "jpg", "exr", "tif"};
    if (!fz_image_dir[0]) fz_subdir("image", fz_image_dir, sizeof fz_image_dir);
    if (n == 0) return 0;
    char path[1100];
    snprintf(path, sizeof path, "%s/in.%s", fz_image_dir, ext[d[0] % 4]);
    fz_write(path, d + 1, n - 1);
    int w = 0, h = 0, c = 0;
    int rc = img_probe(path, &w, &h, &c);
    fz_note("image probe", rc);
    fz_image_check(rc, "img_probe");
    if (rc == 0 && (w <= 0 || h <= 0 || c <= 0)) abort();
    if (rc == 0 && (double)w * h * c <= (double)(1 << 20)) {
        Image im;
        rc = img_read(path, &im);
        fz_note("image read", rc);
        fz_image_check(rc, "img_read");
        if (rc == 0) {
            if (im.w != w || im.h != h || im.c != c) {
                fprintf(stderr, "fuzz: img_probe says %dx%dx%d, img_read %dx%dx%d\n", w, h, c, im.w, im.h, im.c);
                abort();
            }
            Image sm;
            if (im.w % 2 == 0 && im.h % 2 == 0) {
                if (img_downscale(&im, 2, &sm) != 0) abort();
                img_free(&sm);
            }
            img_free(&im);
        }
    }
    cn_errclear();
    unlink(path);
    return 0;
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_image(d, n); }
#endif
