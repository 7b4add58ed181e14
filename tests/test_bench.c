/* test_bench.c - `clnerf bench --quick --json F`: the JSON holds every expected row
 * with a finite positive value, limit and ratio, a unit and the device; OpenBLAS runs
 * its native kernels whatever OPENBLAS_CORETYPE says. No timing assertions.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench/bench.h"
#include "harness.h"

static char out[1 << 16];

static json_t *load_json(const char *path) {
    json_error_t e;
    json_t *j = json_load_file(path, 0, &e);
    if (!j) fail_msg("%s: %s (line %d)", path, e.text, e.line);
    return j;
}

static const json_t *find_row(const json_t *rows, const char *name) {
    size_t i;
    json_t *r;
    json_array_foreach(rows, i, r) {
        const char *n = json_string_value(json_object_get(r, "name"));
        if (n && !strcmp(n, name)) return r;
    }
    return NULL;
}

static void test_quick_json_complete(void **state) {
    (void)state;
    char path[512], args[1024];
    snprintf(path, sizeof path, "%s/bench.json", th_tmpdir());
    snprintf(args, sizeof args, "bench --quick --json %s", path);
    int rc = th_run_cli(args, out, sizeof out);
    if (rc != 0) fail_msg("bench exited %d:\n%s", rc, out);
    assert_non_null(strstr(out, "mlp 256->256 fwd"));
    json_t *j = load_json(path);
    const char *dev = json_string_value(json_object_get(j, "device"));
    assert_non_null(dev);
    assert_true(strlen(dev) > 0);
    assert_non_null(json_string_value(json_object_get(json_object_get(j, "openblas"), "core")));
    assert_non_null(json_string_value(json_object_get(j, "mlp_tunables")));
    const json_t *rows = json_object_get(j, "rows");
    assert_true(json_is_array(rows));

    /* every row: finite positive value, limit and ratio, a unit, a limit description */
    size_t i;
    json_t *r;
    json_array_foreach(rows, i, r) {
        const char *name = json_string_value(json_object_get(r, "name"));
        assert_non_null(name);
        const char *keys[] = {"value", "limit", "ratio"};
        for (int k = 0; k < 3; k++) {
            json_t *v = json_object_get(r, keys[k]);
            if (!json_is_number(v)) fail_msg("row '%s': %s is not a number", name, keys[k]);
            double x = json_number_value(v);
            if (!isfinite(x) || x <= 0) fail_msg("row '%s': %s = %g is not finite and positive", name, keys[k], x);
        }
        const char *unit = json_string_value(json_object_get(r, "unit"));
        if (!unit || !unit[0]) fail_msg("row '%s' has no unit", name);
        const char *lim = json_string_value(json_object_get(r, "limit_is"));
        if (!lim || !lim[0]) fail_msg("row '%s' does not say what its limit is", name);
    }

    /* every expected row is there */
    const char *fixed[] = {"device copy_f32x4", "sgemm n^3", "encode points (L=10)", "encode dirs (L=4)",
                           "sample stratified", "sample pdf + merge (128)", "render fwd", "render bwd",
                           "mse loss + gradient", "adam", "peak resident memory", "mlp vanilla network"};
    for (size_t k = 0; k < sizeof fixed / sizeof fixed[0]; k++)
        if (!find_row(rows, fixed[k])) fail_msg("row '%s' is missing", fixed[k]);
    const char *prods[] = {"fwd", "dX", "dW"};
    for (int l = 0; l < bench_nlayers; l++)
        for (int p = 0; p < 3; p++) {
            char name[128];
            snprintf(name, sizeof name, "sgemm %s %s", bench_layers[l].name, prods[p]);
            if (!find_row(rows, name)) fail_msg("row '%s' is missing", name);
            snprintf(name, sizeof name, "mlp %s %s", bench_layers[l].name, prods[p]);
            const json_t *m = find_row(rows, name);
            if (!m) fail_msg("row '%s' is missing", name);
            assert_string_equal(json_string_value(json_object_get(m, "unit")), "GFLOP/s");
            assert_string_equal(json_string_value(json_object_get(m, "limit_is")), "OpenBLAS sgemm (same shape)");
        }
    json_decref(j);
}

/* OPENBLAS_CORETYPE in the environment must not change the kernel OpenBLAS runs. */
static void test_openblas_native_core(void **state) {
    (void)state;
    char p1[512], p2[512], args[1024];
    snprintf(p1, sizeof p1, "%s/native.json", th_tmpdir());
    snprintf(p2, sizeof p2, "%s/forced.json", th_tmpdir());
    snprintf(args, sizeof args, "bench --only memory --json %s", p1);
    assert_int_equal(th_run_cli(args, out, sizeof out), 0);
    setenv("OPENBLAS_CORETYPE", "Prescott", 1);
    setenv("OPENBLAS_L2_SIZE", "1000", 1);
    snprintf(args, sizeof args, "bench --only memory --json %s", p2);
    int rc = th_run_cli(args, out, sizeof out);
    unsetenv("OPENBLAS_CORETYPE");
    unsetenv("OPENBLAS_L2_SIZE");
    assert_int_equal(rc, 0);
    json_t *a = load_json(p1), *b = load_json(p2);
    const char *ca = json_string_value(json_object_get(json_object_get(a, "openblas"), "core"));
    const char *cb = json_string_value(json_object_get(json_object_get(b, "openblas"), "core"));
    assert_non_null(ca);
    assert_non_null(cb);
    assert_string_equal(ca, cb);
    assert_non_null(find_row(json_object_get(b, "rows"), "peak resident memory"));
    json_decref(a);
    json_decref(b);
}

static void test_bad_options(void **state) {
    (void)state;
    assert_int_equal(th_run_cli("bench --only nothing", out, sizeof out), 2);
    assert_non_null(strstr(out, "--only 'nothing'"));
    assert_int_equal(th_run_cli("bench --help", out, sizeof out), 0);
    assert_non_null(strstr(out, "usage: clnerf bench"));
    char args[1024];
    snprintf(args, sizeof args, "bench --only memory --json %s/bad.json", th_tmpdir());
    setenv("CLNERF_MLP_OPTS", "-DMLP_PB=100", 1);
    int rc = th_run_cli(args, out, sizeof out);
    unsetenv("CLNERF_MLP_OPTS");
    assert_int_equal(rc, 2);
    assert_non_null(strstr(out, "CLNERF_MLP_OPTS"));
    assert_non_null(strstr(out, "MLP_PB=100 is not a multiple"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_quick_json_complete),
        cmocka_unit_test(test_openblas_native_core),
        cmocka_unit_test(test_bad_options),
    };
    return cmocka_run_group_tests_name("bench", tests, NULL, NULL);
}
