/* test_cli.c - the CLI contract: help for every command, exit codes, device choice
 * errors, and a deliberately broken kernel giving its build log and exit code 1.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _GNU_SOURCE
#include <link.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "img/image.h"
#include "util/util.h"

static char out[1 << 16];

static void test_help_lists_every_command(void **state) {
    (void)state;
    static char full[1 << 17];
    assert_int_equal(th_run_cli("--help", full, sizeof full), 0);
    const char *cmds[] = {"train", "render", "eval", "bench", "info", "synth", "devices"};
    for (int i = 0; i < 7; i++) {
        char needle[64];
        snprintf(needle, sizeof needle, "==== clnerf %s ====", cmds[i]);
        if (!strstr(full, needle)) fail_msg("--help lacks %s", needle);
        char args[64];
        snprintf(args, sizeof args, "%s --help", cmds[i]);
        assert_int_equal(th_run_cli(args, out, sizeof out), 0);
        assert_non_null(strstr(out, "usage: clnerf"));
    }
}

static void test_exit_codes(void **state) {
    (void)state;
    assert_int_equal(th_run_cli("", out, sizeof out), 2);
    assert_int_equal(th_run_cli("frobnicate", out, sizeof out), 2);
    assert_non_null(strstr(out, "unknown command 'frobnicate'"));
    assert_int_equal(th_run_cli("devices --no-such-option 1", out, sizeof out), 2);
    assert_non_null(strstr(out, "unknown option '--no-such-option'"));
    assert_int_equal(th_run_cli("devices stray", out, sizeof out), 2);
}

static void test_devices_lists_pocl(void **state) {
    (void)state;
    assert_int_equal(th_run_cli("devices", out, sizeof out), 0);
    assert_non_null(strstr(out, "device 0:0"));
    assert_non_null(strstr(out, "compute units"));
    assert_non_null(strstr(out, "OpenCL C"));
    assert_int_equal(th_run_cli("devices --device cpu", out, sizeof out), 0);
    assert_int_equal(th_run_cli("devices --device 0:0", out, sizeof out), 0);
    assert_int_equal(th_run_cli("devices --device 9:9", out, sizeof out), 2);
    assert_non_null(strstr(out, "no such OpenCL device"));
    assert_int_equal(th_run_cli("devices --device no-such-name-xyz", out, sizeof out), 2);
}

static void test_no_platform_names_package(void **state) {
    (void)state;
    const char *d = th_tmpdir();
    char args[1024];
    /* an empty vendor directory: the ICD loader finds no platform */
    snprintf(args, sizeof args, "devices");
    setenv("OCL_ICD_VENDORS", d, 1);
    int rc = th_run_cli(args, out, sizeof out);
    unsetenv("OCL_ICD_VENDORS");
    assert_int_equal(rc, 2);
    assert_non_null(strstr(out, "pocl-opencl-icd"));
}

/* The base name under which OpenImageIO was loaded into this process (its soname), or NULL. */
static char oiio_soname[256];
static int find_oiio(struct dl_phdr_info *info, size_t size, void *arg) {
    (void)size; (void)arg;
    const char *b = strrchr(info->dlpi_name, '/');
    b = b ? b + 1 : info->dlpi_name;
    if (strncmp(b, "libOpenImageIO.so", 17) != 0) return 0;
    snprintf(oiio_soname, sizeof oiio_soname, "%s", b);
    return 1;
}

/* OpenImageIO unusable (an empty file in its place): a command that needs no image still
 * runs, one that does stops with a one-line runtime error (exit 1) naming the cause. */
static void test_unusable_openimageio(void **state) {
    (void)state;
    int w, h, c;
    img_probe("/nonexistent.png", &w, &h, &c); /* loads the image module here */
    cn_errclear();
    dl_iterate_phdr(find_oiio, NULL);
    if (!oiio_soname[0]) fail_msg("OpenImageIO was not loaded by an image call");
    th_write_tmp(oiio_soname, "");
    setenv("LD_LIBRARY_PATH", th_tmpdir(), 1);
    int v = th_run_cli("--version", out, sizeof out);
    char args[2048];
    snprintf(args, sizeof args, "synth --out '%s/synth_no_oiio' --size 8 --views 3", th_tmpdir());
    int rc = th_run_cli(args, out, sizeof out);
    unsetenv("LD_LIBRARY_PATH");
    assert_int_equal(v, 0);
    assert_int_equal(rc, 1);
    assert_non_null(strstr(out, "cannot load OpenImageIO"));
    assert_non_null(strstr(out, oiio_soname));
}

static void test_broken_kernel_prints_log(void **state) {
    (void)state;
    const char *d = th_tmpdir();
    char cmd[2048];
    snprintf(cmd, sizeof cmd, "mkdir -p %s/k && cp kernels/*.cl kernels/*.clh %s/k/ && "
             "printf '__kernel void broken(__global float *x) { x[0] = undeclared_thing; }\\n' > %s/k/blas1.cl", d, d, d);
    assert_int_equal(system(cmd), 0);
    snprintf(cmd, sizeof cmd, "%s/k", d);
    setenv("CLNERF_KERNEL_DIR", cmd, 1);
    int rc = th_run_cli("devices --build", out, sizeof out);
    unsetenv("CLNERF_KERNEL_DIR");
    assert_int_equal(rc, 1);
    assert_non_null(strstr(out, "kernels/blas1.cl"));
    assert_non_null(strstr(out, "build log"));
    assert_non_null(strstr(out, "undeclared_thing"));
    assert_non_null(strstr(out, "CL_BUILD_PROGRAM_FAILURE"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_help_lists_every_command),
        cmocka_unit_test(test_exit_codes),
        cmocka_unit_test(test_devices_lists_pocl),
        cmocka_unit_test(test_no_platform_names_package),
        cmocka_unit_test(test_broken_kernel_prints_log),
        cmocka_unit_test(test_unusable_openimageio),
    };
    return cmocka_run_group_tests_name("cli", tests, NULL, NULL);
}
