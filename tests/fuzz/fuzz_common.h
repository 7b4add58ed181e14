/* fuzz_common.h - what the fuzz targets share: a private work directory (in
 * /dev/shm when it exists, removed at exit) where an input is written as the file
 * a loader reads, small fixture images, and file writes. Every function is static
 * inline so each target (and tests/test_fuzz_replay.c, which includes all of them)
 * compiles it once without unused-function warnings.
 *
 * Each target tests/fuzz/fuzz_X.c defines `static int fuzz_X(const uint8_t *d, size_t n)`
 * and, unless FUZZ_REPLAY is defined, LLVMFuzzerTestOneInput calling it. */
#ifndef CLNERF_FUZZ_COMMON_H
#define CLNERF_FUZZ_COMMON_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "img/image.h"
#include "util/util.h"

// ---------------------------------------------------------------------------
// the work directory

static char fz_root_[256];

static inline void fz_cleanup_(void) {
    if (!fz_root_[0] || getenv("FUZZ_KEEP")) return;
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", fz_root_);
    if (system(cmd) != 0) { /* best effort */ }
}

/* The process's work directory (created on first use). */
static inline const char *fz_root(void) {
    if (!fz_root_[0]) {
        const char *base = cn_is_dir("/dev/shm") && access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
        snprintf(fz_root_, sizeof fz_root_, "%s/clnerf-fuzz-XXXXXX", base);
        if (!mkdtemp(fz_root_)) {
            perror("fuzz: mkdtemp");
            abort();
        }
        atexit(fz_cleanup_);
    }
    return fz_root_;
}

/* root/name, created; the path is written to buf. */
static inline const char *fz_subdir(const char *name, char *buf, size_t n) {
    snprintf(buf, n, "%s/%s", fz_root(), name);
    if (cn_mkdirs(buf) != 0) {
        fprintf(stderr, "fuzz: %s\n", cn_errmsg());
        abort();
    }
    return buf;
}

/* Writes n bytes to path (plainly: the loaders must cope with anything). */
static inline void fz_write(const char *path, const void *d, size_t n) {
    FILE *f = fopen(path, "wb");
    if (!f || (n && fwrite(d, 1, n, f) != n) || fclose(f) != 0) {
        perror(path);
        abort();
    }
}

/* dir/name := n bytes. */
static inline void fz_write_in(const char *dir, const char *name, const void *d, size_t n) {
    char p[2200];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    fz_write(p, d, n);
}

/* With FUZZ_VERBOSE set: prints what one input did (the recorded error, or "ok"). */
static inline void fz_note(const char *target, int rc) {
    if (getenv("FUZZ_VERBOSE")) fprintf(stderr, "%s: %s\n", target, rc ? cn_errmsg() : "ok");
}

// ---------------------------------------------------------------------------
// fixture images

/* A w x h image with c channels of a fixed pattern, as 8-bit PNG (or float
 * EXR/TIFF when float_ is set), written to dir/name. */
static inline void fz_image(const char *dir, const char *name, int w, int h, int c, int float_) {
    float *px = cn_malloc((size_t)w * h * c * sizeof(float));
    for (int i = 0; i < w * h * c; i++) px[i] = (float)((i * 37) % 101) / 100.0f;
    char p[2200];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    int rc = float_ ? img_write_float(p, w, h, c, px) : img_write_png(p, w, h, c, px);
    free(px);
    if (rc) {
        fprintf(stderr, "fuzz: cannot write %s: %s\n", p, cn_errmsg());
        abort();
    }
}

#endif
