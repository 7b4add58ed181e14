/* test_kcache.c - the on-disk cache of program binaries (src/cl/clx.c): a build
 * stores the device binary under a name hashed from the device, driver, options and
 * source; a later process (here: a second device context) builds from it, and its
 * kernels give the same bits as the source-built ones. A corrupted, truncated or
 * foreign file is not used (the source build rewrites it), other options or source
 * get their own file, and CLNERF_CACHE_DIR=0 turns it off. Under Oclgrind the cache
 * is off (its reports need the source): checked there too. */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"
#include "util/util.h"

static char g_dir[256];

static int count_bins(char *first, size_t n) {
    DIR *d = opendir(g_dir);
    if (!d) return 0;
    int k = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        size_t l = strlen(e->d_name);
        if (l > 4 && !strcmp(e->d_name + l - 4, ".bin")) {
            if (first && !k) snprintf(first, n, "%s/%s", g_dir, e->d_name);
            k++;
        }
    }
    closedir(d);
    return k;
}

/* Opens a fresh context on the device under test, builds blas1.cl with opts, runs
 * axpy on fixed inputs into out (64 floats); returns the context's hits and stores
 * as hits * 10 + stores. */
static int build_run(const char *opts, float *out) {
    const char *spec = getenv("CLNERF_TEST_DEVICE");
    Clx c;
    if (clx_open(&c, spec ? spec : "auto")) {
        cn_report();
        fail_msg("cannot open the device");
    }
    cl_kernel k = clx_kernel(&c, "blas1.cl", "axpy_f32", opts);
    float x[64], y[64], a = 0.37f;
    th_fill_uniform(x, 64, 7, -1, 1);
    th_fill_uniform(y, 64, 8, -1, 1);
    cl_mem bx = clx_alloc_copy(&c, x, sizeof x), by = clx_alloc_copy(&c, y, sizeof y);
    cl_uint n = 64;
    CLX_ARG(k, 0, by); CLX_ARG(k, 1, bx); CLX_ARG(k, 2, a); CLX_ARG(k, 3, n);
    clx_run1(&c, k, 64, 64);
    clx_read(&c, by, out, sizeof y);
    clx_free(&c, bx); clx_free(&c, by);
    int r = c.kb_hits * 10 + c.kb_stores;
    clx_close(&c);
    return r;
}

static void rewrite(const char *path, long keep, int flip_at) {
    size_t n = 0;
    char *d = cn_read_file(path, &n);
    assert_non_null(d);
    if (flip_at >= 0) d[n - 1 - (size_t)flip_at] ^= 0x5a;
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    fwrite(d, 1, keep >= 0 ? (size_t)keep : n, f);
    fclose(f);
    free(d);
}

static void test_cache(void **state) {
    (void)state;
    snprintf(g_dir, sizeof g_dir, "/tmp/clnerf_kcache_XXXXXX");
    assert_non_null(mkdtemp(g_dir));
    setenv("CLNERF_CACHE_DIR", g_dir, 1);
    char opts[64], bin[600];
    snprintf(opts, sizeof opts, "-DKC_TEST=%d", (int)getpid());
    float ref[64], got[64];
    int r = build_run(opts, ref);
    if (th_cl()->is_oclgrind) { /* off: nothing stored, nothing read */
        assert_int_equal(r, 0);
        assert_int_equal(count_bins(NULL, 0), 0);
        rmdir(g_dir);
        return;
    }
    assert_int_equal(r, 1); /* compiled and stored */
    assert_int_equal(count_bins(bin, sizeof bin), 1);
    r = build_run(opts, got); /* from the binary: the same bits */
    assert_int_equal(r, 10);
    assert_memory_equal(got, ref, sizeof ref);
    rewrite(bin, -1, 100); /* a flipped byte of the binary: its checksum fails */
    r = build_run(opts, got);
    assert_int_equal(r, 1);
    assert_memory_equal(got, ref, sizeof ref);
    assert_int_equal(build_run(opts, got), 10); /* the rewritten file is good again */
    rewrite(bin, 20, -1); /* truncated inside the header */
    assert_int_equal(build_run(opts, got), 1);
    assert_memory_equal(got, ref, sizeof ref);
    size_t n = 0;
    char *d = cn_read_file(bin, &n);
    assert_non_null(d);
    free(d);
    rewrite(bin, (long)n - 7, -1); /* truncated binary */
    assert_int_equal(build_run(opts, got), 1);
    assert_int_equal(count_bins(NULL, 0), 1);
    /* other options: their own file */
    char opts2[80];
    snprintf(opts2, sizeof opts2, "%s -DKC_OTHER=1", opts);
    assert_int_equal(build_run(opts2, got), 1);
    assert_memory_equal(got, ref, sizeof ref);
    assert_int_equal(count_bins(NULL, 0), 2);
    /* another file's content under this name: its key differs, not used */
    char other[600];
    DIR *dd = opendir(g_dir);
    struct dirent *e;
    other[0] = 0;
    while ((e = readdir(dd)))
        if (strstr(e->d_name, ".bin") && strcmp(strrchr(bin, '/') + 1, e->d_name))
            snprintf(other, sizeof other, "%s/%s", g_dir, e->d_name);
    closedir(dd);
    assert_true(other[0]);
    d = cn_read_file(other, &n);
    assert_int_equal(cn_write_atomic(bin, d, n), 0);
    free(d);
    assert_int_equal(build_run(opts, got), 1);
    assert_memory_equal(got, ref, sizeof ref);
    assert_int_equal(build_run(opts, got), 10);
    /* another source (CLNERF_KERNEL_DIR): its own file */
    char kdir[300], path[400];
    snprintf(kdir, sizeof kdir, "%s/k", g_dir);
    assert_int_equal(cn_mkdirs(kdir), 0);
    char *own = NULL;
    const char *src = clx_source("blas1.cl", &own);
    assert_non_null(src);
    size_t sl = strlen(src);
    char *src2 = malloc(sl + 32);
    snprintf(src2, sl + 32, "%s\n/* changed */\n", src);
    assert_int_equal(cn_write_atomic(cn_path_join(path, sizeof path, kdir, "blas1.cl"), src2, strlen(src2)), 0);
    free(src2); free(own);
    own = NULL;
    src = clx_source("common.clh", &own);
    assert_int_equal(cn_write_atomic(cn_path_join(path, sizeof path, kdir, "common.clh"), src, strlen(src)), 0);
    free(own);
    setenv("CLNERF_KERNEL_DIR", kdir, 1);
    assert_int_equal(build_run(opts, got), 1);
    assert_memory_equal(got, ref, sizeof ref);
    assert_int_equal(build_run(opts, got), 10);
    unsetenv("CLNERF_KERNEL_DIR");
    assert_int_equal(count_bins(NULL, 0), 3);
    /* off */
    setenv("CLNERF_CACHE_DIR", "0", 1);
    assert_int_equal(build_run("-DKC_OFF=1", got), 0);
    assert_memory_equal(got, ref, sizeof ref);
    setenv("CLNERF_CACHE_DIR", g_dir, 1);
    assert_int_equal(count_bins(NULL, 0), 3);
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_dir);
    assert_int_equal(system(cmd), 0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_cache),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
