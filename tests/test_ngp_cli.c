/* test_ngp_cli.c - the fast mode (`--model ngp`) end to end through the CLI on every
 * scene format (KLEVR and Blender synth scenes, and a nerfstudio transforms.json made
 * from the Blender one) with the fast mode's defaults (8 x 4 hash grid, no random
 * backgrounds, pixel centres): train, render (RGB, depth EXR, sheets), eval;
 * its test PSNR beats the untrained model's; and a resumed run equals the uninterrupted
 * one (every loss, and the weights file byte for byte).
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <jansson.h>

#include "harness.h"
#include "util/util.h"

static char out[1 << 16];
static char dir_k[600], dir_b[600], dir_t[600];

#define NGP "--model ngp --N_rand 1024 --lrate 1e-2 --adam_beta1 0.9 --adam_beta2 0.99 --adam_eps 1e-15 " \
            "--white_bkgd true --use_viewdirs true --i_print 1000 --i_weights 100000 --target_sample_batch_size 65536"

#define run(...) th_run_clif(out, sizeof out, __VA_ARGS__)

/* transforms.json (instant-ngp / nerfstudio) holding the Blender scene's train and test
 * frames, with camera_angle_x, w and h, and file paths with their extension; no split
 * lists, so the loader takes every 8th frame to test. */
static int make_transforms(const char *blender, const char *dst) {
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "rm -rf %s && mkdir -p %s && cp -r %s/train %s/test %s/", dst, dst, blender, blender, dst);
    if (system(cmd) != 0) return -1;
    json_t *all = json_object(), *frames = json_array();
    const char *splits[] = {"train", "test"};
    for (int s = 0; s < 2; s++) {
        char path[800];
        snprintf(path, sizeof path, "%s/transforms_%s.json", blender, splits[s]);
        json_error_t err;
        json_t *j = json_load_file(path, 0, &err);
        if (!j) return -1;
        if (s == 0) json_object_set(all, "camera_angle_x", json_object_get(j, "camera_angle_x"));
        json_t *fr = json_object_get(j, "frames"), *f;
        size_t i;
        json_array_foreach(fr, i, f) {
            json_t *g = json_deep_copy(f);
            char name[512];
            snprintf(name, sizeof name, "%s.png", json_string_value(json_object_get(f, "file_path")));
            json_object_set_new(g, "file_path", json_string(name));
            json_array_append_new(frames, g);
        }
        json_decref(j);
    }
    json_object_set_new(all, "w", json_integer(32));
    json_object_set_new(all, "h", json_integer(32));
    json_object_set_new(all, "frames", frames);
    char path[800];
    snprintf(path, sizeof path, "%s/transforms.json", dst);
    int rc = json_dump_file(all, path, JSON_INDENT(1));
    json_decref(all);
    return rc;
}

static int setup(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    snprintf(dir_k, sizeof dir_k, "%s/klevr", t);
    snprintf(dir_b, sizeof dir_b, "%s/blender", t);
    snprintf(dir_t, sizeof dir_t, "%s/transforms", t);
    if (run("synth --out %s --format klevr --size 32 --views 24", dir_k)) return -1;
    if (run("synth --out %s --format blender --size 32 --views 24", dir_b)) return -1;
    if (make_transforms(dir_b, dir_t)) { print_error("could not write %s/transforms.json\n", dir_t); return -1; }
    return 0;
}

/* Train 60 steps on one format with the fast mode's defaults (8 levels x 4 features, no
 * random backgrounds, rays through pixel centres: written resolved to config.txt, also at
 * --iters 0), render the test views, evaluate:
 * the PSNR rises over the untrained model's (a run at --iters 0) by at least 3 dB. */
static void train_render_eval(const char *data, const char *tag, const char *expect_format) {
    char r0[700], r1[700], path[800];
    snprintf(r0, sizeof r0, "%s/%s_0", th_tmpdir(), tag);
    snprintf(r1, sizeof r1, "%s/%s_60", th_tmpdir(), tag);
    assert_int_equal(run("train --data %s --out %s " NGP " --iters 0", data, r0), 0);
    assert_int_equal(run("train --data %s --out %s " NGP " --iters 60", data, r1), 0);
    assert_non_null(strstr(out, expect_format));
    assert_string_equal(th_run_config(r1, "n_levels"), "8");
    assert_string_equal(th_run_config(r1, "n_features_per_level"), "4");
    for (int q = 0; q < 2; q++) {
        assert_string_equal(th_run_config(q ? r1 : r0, "random_bkgd"), "False");
        assert_string_equal(th_run_config(q ? r1 : r0, "pixel_offset"), "True");
    }
    assert_int_equal(run("eval --run %s --split test --every 2 --json %s/eval.json", r0, r0), 0);
    assert_int_equal(run("eval --run %s --split test --every 2 --json %s/eval.json", r1, r1), 0);
    double p0 = th_eval_psnr(r0), p1 = th_eval_psnr(r1);
    print_message("ngp on the %s synth scene (32 px): test PSNR %.2f dB untrained, %.2f dB after 60 steps\n", tag, p0,
                  p1);
    assert_true(isfinite(p0) && isfinite(p1));
    assert_true(p1 > p0 + 3.0);
    /* eval --run rendered the views: RGB, depth EXR, opacity, sheet */
    const char *suffix[] = {".png", "_depth.exr", "_opacity.png", "_sheet.png"};
    char cmd[1024];
    for (int i = 0; i < 4; i++) {
        snprintf(cmd, sizeof cmd, "ls %s/render_test/ | grep -q -- '%s$'", r1, suffix[i]);
        if (system(cmd) != 0) fail_msg("no %s file in %s/render_test", suffix[i], r1);
    }
    snprintf(path, sizeof path, "%s/checkpoint.json", r1);
    assert_true(cn_file_exists(path));
}

static void test_klevr(void **state) {
    (void)state;
    train_render_eval(dir_k, "klevr", "(klevr)");
}

static void test_blender(void **state) {
    (void)state;
    train_render_eval(dir_b, "blender", "(blender)");
}

static void test_transforms(void **state) {
    (void)state;
    train_render_eval(dir_t, "transforms", "(transforms)");
}

/* Column 1 (loss) of RUN/log.csv. */
static int read_losses(const char *run_dir, double *x, int cap) {
    char path[800], line[512];
    snprintf(path, sizeof path, "%s/log.csv", run_dir);
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    int n = 0;
    while (fgets(line, sizeof line, f) && n < cap) {
        double st, loss;
        if (sscanf(line, "%lf,%lf", &st, &loss) == 2) x[n++] = loss;
    }
    fclose(f);
    return n;
}

static char *newest_weights(const char *run_dir, size_t *n) {
    char cmd[800], name[256] = "", path[1100];
    snprintf(cmd, sizeof cmd, "ls %s | grep '^weights_.*safetensors$' | sort | tail -1", run_dir);
    FILE *p = popen(cmd, "r");
    if (!p || !fgets(name, sizeof name, p)) { if (p) pclose(p); return NULL; }
    pclose(p);
    name[strcspn(name, "\n")] = 0;
    snprintf(path, sizeof path, "%s/%s", run_dir, name);
    return cn_read_file(path, n);
}

/* 40 steps at once, or 17 (past an occupancy update at 16) and a resume to 40. */
static void test_resume_equals_uninterrupted(void **state) {
    (void)state;
    char a[700], b[700];
    snprintf(a, sizeof a, "%s/res_a", th_tmpdir());
    snprintf(b, sizeof b, "%s/res_b", th_tmpdir());
    assert_int_equal(run("train --data %s --out %s " NGP " --iters 40 --seed 3", dir_b, a), 0);
    assert_int_equal(run("train --data %s --out %s " NGP " --iters 17 --seed 3", dir_b, b), 0);
    assert_int_equal(run("train --data %s --out %s " NGP " --iters 40 --seed 3 --resume", dir_b, b), 0);
    double la[64], lb[64];
    assert_int_equal(read_losses(a, la, 64), 40);
    assert_int_equal(read_losses(b, lb, 64), 40);
    for (int i = 0; i < 40; i++)
        if (la[i] != lb[i]) fail_msg("step %d: loss %.9g (uninterrupted) != %.9g (resumed)", i + 1, la[i], lb[i]);
    size_t na, nb;
    char *A = newest_weights(a, &na), *B = newest_weights(b, &nb);
    assert_non_null(A);
    assert_non_null(B);
    assert_true(na == nb && memcmp(A, B, na) == 0);
    free(A);
    free(B);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_klevr),
        cmocka_unit_test(test_blender),
        cmocka_unit_test(test_transforms),
        cmocka_unit_test(test_resume_equals_uninterrupted),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
