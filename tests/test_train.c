/* test_train.c - `clnerf train` end to end on a small synth scene: PSNR rises by
 * at least 6 dB over 300 steps, the same seed gives bit-identical losses, a resumed
 * run equals the uninterrupted one (log and weights), and bad configs, data and
 * checkpoints fail cleanly with exit code 2 and nothing overwritten.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include <jansson.h>

#include "harness.h"
#include "util/util.h"

static char out[1 << 16];
static char scene[600];

/* The small model every test here trains. */
#define SMALL "--netdepth 2 --netwidth 32 --netdepth_fine 2 --netwidth_fine 32 --skips [0] --multires 4 " \
              "--multires_views 2 --N_samples 16 --N_importance 16 --N_rand 256 --use_viewdirs true " \
              "--white_bkgd true --lrate 5e-3 --lrate_decay 100 --i_print 100 --i_weights 100000"

static int make_scene(void **state) {
    (void)state;
    snprintf(scene, sizeof scene, "%s/scene", th_tmpdir());
    char args[1024];
    snprintf(args, sizeof args, "synth --out %s --format klevr --size 32 --views 24", scene);
    int rc = th_run_cli(args, out, sizeof out);
    if (rc != 0) print_error("synth failed (%d): %s\n", rc, out);
    return rc;
}

/* Reads column col (0 step, 1 loss, 2 psnr) of RUN/log.csv into x; returns rows. */
static int read_log(const char *run, int col, double *x, int cap) {
    char path[700], line[512];
    snprintf(path, sizeof path, "%s/log.csv", run);
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    int n = 0;
    while (fgets(line, sizeof line, f) && n < cap) {
        if (line[0] < '0' || line[0] > '9') continue;
        double v[5] = {0};
        if (sscanf(line, "%lf,%lf,%lf,%lf,%lf", &v[0], &v[1], &v[2], &v[3], &v[4]) < 3) continue;
        x[n++] = v[col];
    }
    fclose(f);
    return n;
}

static int train(const char *run, const char *extra) {
    char args[4096];
    snprintf(args, sizeof args, "train --data %s --out %s " SMALL " %s", scene, run, extra);
    int rc = th_run_cli(args, out, sizeof out);
    if (getenv("CLNERF_TEST_VERBOSE")) print_message("%s\n", out);
    return rc;
}

static char *slurp(const char *path, size_t *n) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *b = malloc((size_t)len + 1);
    *n = fread(b, 1, (size_t)len, f);
    fclose(f);
    return b;
}

/* The weights file that checkpoint.json names. */
static char *weights_of(const char *run, size_t *n) {
    char cmd[800], name[256] = "";
    snprintf(cmd, sizeof cmd, "ls %s | grep '^weights_.*safetensors$' | sort | tail -1", run);
    FILE *p = popen(cmd, "r");
    if (!p || !fgets(name, sizeof name, p)) { if (p) pclose(p); return NULL; }
    pclose(p);
    name[strcspn(name, "\n")] = 0;
    char path[800];
    snprintf(path, sizeof path, "%s/%s", run, name);
    return slurp(path, n);
}

static void test_psnr_rises(void **state) {
    (void)state;
    char run[700];
    snprintf(run, sizeof run, "%s/rise", th_tmpdir());
    int rc = train(run, "--iters 300");
    if (rc) fail_msg("train failed (%d): %s", rc, out);
    double ps[400];
    int n = read_log(run, 2, ps, 400);
    assert_int_equal(n, 300);
    double first = ps[0], last = 0;
    for (int i = n - 20; i < n; i++) last += ps[i] / 20;
    print_message("train PSNR: step 1 %.2f dB, mean of the last 20 steps %.2f dB\n", first, last);
    assert_true(last >= first + 6.0);
    char path[800];
    snprintf(path, sizeof path, "%s/curve.png", run);
    assert_true(cn_file_exists(path));
    snprintf(path, sizeof path, "%s/config.txt", run);
    assert_true(cn_file_exists(path));
    /* issue 5: rendering the trained scene reproduces its ground-truth depth. Tolerance:
     * mean absolute relative depth error <= 0.10 over the test views (measured 0.045
     * after these 300 steps at 32x32; the 2-layer model blurs object edges). */
    char args[1600];
    snprintf(args, sizeof args, "eval --run %s --every 1 --json %s/eval_rise.json", run, th_tmpdir());
    int erc = th_run_cli(args, out, sizeof out);
    if (erc) fail_msg("eval failed (%d): %s", erc, out);
    snprintf(path, sizeof path, "%s/eval_rise.json", th_tmpdir());
    json_error_t je;
    json_t *root = json_load_file(path, 0, &je);
    assert_non_null(root);
    json_t *mean = json_object_get(root, "mean");
    double absrel = json_number_value(json_object_get(mean, "depth_absrel"));
    double tpsnr = json_number_value(json_object_get(mean, "psnr"));
    print_message("test views: PSNR %.2f dB, depth abs rel %.4f\n", tpsnr, absrel);
    assert_true(json_is_number(json_object_get(mean, "depth_absrel")));
    assert_true(absrel <= 0.10);
    json_decref(root);
}

static void test_deterministic(void **state) {
    (void)state;
    char a[700], b[700];
    snprintf(a, sizeof a, "%s/det_a", th_tmpdir());
    snprintf(b, sizeof b, "%s/det_b", th_tmpdir());
    assert_int_equal(train(a, "--iters 15 --seed 3"), 0);
    assert_int_equal(train(b, "--iters 15 --seed 3"), 0);
    double la[32], lb[32];
    int na = read_log(a, 1, la, 32), nb = read_log(b, 1, lb, 32);
    assert_int_equal(na, 15);
    assert_int_equal(nb, 15);
    for (int i = 0; i < na; i++)
        if (la[i] != lb[i]) fail_msg("step %d: loss %.9g != %.9g", i + 1, la[i], lb[i]);
    size_t wa, wb;
    char *A = weights_of(a, &wa), *B = weights_of(b, &wb);
    assert_non_null(A);
    assert_non_null(B);
    assert_true(wa == wb && memcmp(A, B, wa) == 0);
    free(A); free(B);
}

static void test_resume_equals_uninterrupted(void **state) {
    (void)state;
    char a[700], b[700];
    snprintf(a, sizeof a, "%s/res_a", th_tmpdir());
    snprintf(b, sizeof b, "%s/res_b", th_tmpdir());
    assert_int_equal(train(a, "--iters 30 --seed 5"), 0);
    assert_int_equal(train(b, "--iters 12 --seed 5"), 0);
    /* resume at or below the checkpoint's step: loads, says so, exits 0 */
    assert_int_equal(train(b, "--iters 10 --seed 5 --resume"), 0);
    assert_non_null(strstr(out, "nothing to train"));
    assert_int_equal(train(b, "--iters 30 --seed 5 --resume"), 0);
    double la[64], lb[64];
    int na = read_log(a, 1, la, 64), nb = read_log(b, 1, lb, 64);
    assert_int_equal(na, 30);
    assert_int_equal(nb, 30);
    for (int i = 0; i < na; i++)
        if (la[i] != lb[i]) fail_msg("step %d: loss %.9g (uninterrupted) != %.9g (resumed)", i + 1, la[i], lb[i]);
    size_t wa, wb;
    char *A = weights_of(a, &wa), *B = weights_of(b, &wb);
    assert_non_null(A);
    assert_non_null(B);
    assert_true(wa == wb && memcmp(A, B, wa) == 0);
    free(A); free(B);
}

static void test_bad_inputs(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    char args[4096], path[800];
    /* unknown config key, naming the key and line */
    snprintf(path, sizeof path, "%s/bad.txt", t);
    FILE *f = fopen(path, "w");
    fprintf(f, "N_samples = 8\nno_such_key = 1\n");
    fclose(f);
    snprintf(args, sizeof args, "train --data %s --out %s/x1 --config %s", scene, t, path);
    assert_int_equal(th_run_cli(args, out, sizeof out), 2);
    assert_non_null(strstr(out, "no_such_key"));
    assert_non_null(strstr(out, ":2"));
    /* negative samples, skip beyond the depth */
    snprintf(args, sizeof args, "train --data %s --out %s/x2 --N_samples -4", scene, t);
    assert_int_equal(th_run_cli(args, out, sizeof out), 2);
    assert_non_null(strstr(out, "N_samples"));
    snprintf(args, sizeof args, "train --data %s --out %s/x3 " SMALL " --skips [7]", scene, t);
    assert_int_equal(th_run_cli(args, out, sizeof out), 2);
    assert_non_null(strstr(out, "skips"));
    /* a data dir with no train split */
    char cmd[2048];
    snprintf(cmd, sizeof cmd, "mkdir -p %s/notrain && cp -r %s/. %s/notrain/ && tr -d '\\n' < %s/metadata.json | "
             "sed 's/\"train\": *\\[[^]]*\\]/\"train\": []/' > %s/notrain/metadata.json", t, scene, t, scene, t);
    assert_int_equal(system(cmd), 0);
    snprintf(args, sizeof args, "train --data %s/notrain --out %s/x4 " SMALL " --iters 2", t, t);
    assert_int_equal(th_run_cli(args, out, sizeof out), 2);
    assert_non_null(strstr(out, "train"));
    /* a run to resume from */
    char run[700];
    snprintf(run, sizeof run, "%s/bad_run", t);
    assert_int_equal(train(run, "--iters 3"), 0);
    /* training into it again without --resume: refused, nothing overwritten */
    assert_int_equal(train(run, "--iters 3"), 2);
    assert_non_null(strstr(out, "--resume"));
    /* resume with another architecture */
    snprintf(args, sizeof args, "train --data %s --out %s --resume --iters 6 --netwidth 48", scene, run);
    assert_int_equal(th_run_cli(args, out, sizeof out), 2);
    assert_non_null(strstr(out, "shape"));
    /* a truncated checkpoint */
    snprintf(cmd, sizeof cmd, "f=$(ls %s/weights_*.safetensors | tail -1); truncate -s 100 $f", run);
    assert_int_equal(system(cmd), 0);
    assert_int_equal(train(run, "--iters 6 --resume"), 2);
}

static void test_init_weights_iters0(void **state) {
    (void)state;
    char args[4096], path[800];
    snprintf(args, sizeof args, "train --data %s --out %s/init0 --config tests/fixtures/nerf_parity/viewdirs/config.txt "
             "--init-weights tests/fixtures/nerf_parity/viewdirs/weights.safetensors --iters 0", scene, th_tmpdir());
    int rc = th_run_cli(args, out, sizeof out);
    if (rc) fail_msg("%s", out);
    snprintf(path, sizeof path, "%s/init0/checkpoint.json", th_tmpdir());
    assert_true(cn_file_exists(path));
    /* a weights file of another architecture is refused, naming the tensor */
    snprintf(args, sizeof args, "train --data %s --out %s/init1 " SMALL " --init-weights "
             "tests/fixtures/nerf_parity/viewdirs/weights.safetensors --iters 0", scene, th_tmpdir());
    assert_int_equal(th_run_cli(args, out, sizeof out), 2);
    assert_non_null(strstr(out, "network_fn"));
}

/* --test-every: test PSNR points during training in RUN/test.csv (seconds rising,
 * finite PSNR, one view each), the curve PNG, and a resume that keeps the points. */
static int test_csv_rows(const char *run, double *sec, double *psnr, int cap) {
    char path[800];
    snprintf(path, sizeof path, "%s/test.csv", run);
    size_t len;
    char *text = slurp(path, &len), *save = NULL;
    if (!text) return -1;
    text[len] = 0;
    int n = 0;
    long st;
    for (char *l = strtok_r(text, "\n", &save); l && n < cap; l = strtok_r(NULL, "\n", &save)) {
        int nv = 0;
        if (sscanf(l, "%lf,%ld,%lf,%d", &sec[n], &st, &psnr[n], &nv) != 4) continue; /* the header */
        assert_int_equal(nv, 1);
        n++;
    }
    free(text);
    return n;
}

static void test_test_every(void **state) {
    (void)state;
    char run[700], path[800];
    snprintf(run, sizeof run, "%s/testevery", th_tmpdir());
    /* a mark every millisecond: a point before every step after the first */
    assert_int_equal(train(run, "--iters 4 --test-every 0.001 --test-views 1"), 0);
    assert_non_null(strstr(out, "test PSNR over 1 views"));
    double sec[64], psnr[64];
    int n = test_csv_rows(run, sec, psnr, 64);
    if (n < 4) fail_msg("test.csv has %d points after 4 steps:\n%s", n, out);
    for (int i = 0; i < n; i++) {
        assert_true(isfinite(psnr[i]) && psnr[i] > 0);
        if (i) assert_true(sec[i] >= sec[i - 1]);
    }
    snprintf(path, sizeof path, "%s/test_curve.png", run);
    assert_true(cn_file_exists(path));
    assert_int_equal(train(run, "--iters 6 --test-every 0.001 --test-views 1 --resume"), 0);
    double sec2[64], psnr2[64];
    int n2 = test_csv_rows(run, sec2, psnr2, 64);
    assert_true(n2 > n);
    for (int i = 0; i < n; i++) assert_true(sec2[i] == sec[i] && psnr2[i] == psnr[i]);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_test_every),
        cmocka_unit_test(test_psnr_rises),
        cmocka_unit_test(test_deterministic),
        cmocka_unit_test(test_resume_equals_uninterrupted),
        cmocka_unit_test(test_bad_inputs),
        cmocka_unit_test(test_init_weights_iters0),
    };
    return cmocka_run_group_tests_name("train", tests, make_scene, NULL);
}
