/* test_eval_cli.c - `clnerf eval` end to end on a tiny Blender scene written here: the
 * scores it prints and writes (JSON, CSV) against the library on the same 8-bit images,
 * an infinite PSNR, depth errors, LPIPS skipped without weights, --run and --table, and
 * bad input giving one-line errors with exit code 2.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "eval/lpips.h"
#include "eval/metrics.h"
#include "harness.h"
#include "img/image.h"
#include "ref/metrics_ref.h"
#include "scene/scene.h"
#include "util/util.h"

#define W 40 /* >= 31: LPIPS alex fits */
#define H 36
#define NVIEW 3

static char out[1 << 16];
static char g_scene[600], g_pred[600], g_pred2[600], g_weights[600];

// --- the scene and the predictions -------------------------------------------------------

static void write_file(const char *path, const char *text) {
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

static void write_transforms(const char *dir, const char *split, int n) {
    char path[800], text[4096];
    size_t k = (size_t)snprintf(text, sizeof text, "{\"camera_angle_x\": 0.69, \"frames\": [");
    for (int i = 0; i < n; i++)
        k += (size_t)snprintf(text + k, sizeof text - k,
                              "%s{\"file_path\": \"./%s/r_%d\", \"transform_matrix\": [[1,0,0,0],[0,1,0,0],[0,0,1,%d],[0,0,0,1]]}",
                              i ? ", " : "", split, i, 4 + i);
    snprintf(text + k, sizeof text - k, "]}\n");
    snprintf(path, sizeof path, "%s/transforms_%s.json", dir, split);
    write_file(path, text);
}

/* RGBA ground truth: a smooth picture with an alpha edge. */
static void gt_rgba(int view, float *px) {
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            float *p = px + ((size_t)y * W + x) * 4;
            for (int c = 0; c < 3; c++) p[c] = 0.5f + 0.45f * sinf(0.3f * x + 0.7f * c + view) * cosf(0.2f * y - c);
            p[3] = x < 6 ? 0.0f : x < 12 ? (x - 6) / 6.0f : 1.0f;
        }
}

static float q8(float v) { return roundf((v < 0 ? 0 : v > 1 ? 1 : v) * 255.0f) / 255.0f; }

/* The ground truth as eval scores it: the PNG composited onto white, quantised to 8 bits. */
static void gt_rgb8(int view, float *rgb) {
    char path[800];
    snprintf(path, sizeof path, "%s/test/r_%d.png", g_scene, view);
    Image im;
    if (img_read(path, &im)) { cn_report(); fail_msg("cannot read %s", path); }
    assert_int_equal(im.c, 4);
    for (int i = 0; i < W * H; i++) {
        float a = im.px[i * 4 + 3];
        for (int c = 0; c < 3; c++) rgb[i * 3 + c] = q8(im.px[i * 4 + c] * a + 1.0f * (1.0f - a));
    }
    img_free(&im);
}

static void gt_depth(int view, float *d) {
    for (int i = 0; i < W * H; i++) d[i] = i % 7 == 0 ? 0.0f : 3.0f + 0.01f * (i % 50) + 0.1f * view; /* 0: no hit */
}

/* A prediction: the ground truth perturbed by `amount`; view 0 exact when exact0. */
static void pred_rgb(int view, float amount, int exact0, float *rgb) {
    gt_rgb8(view, rgb);
    if (view == 0 && exact0) return;
    for (int i = 0; i < W * H * 3; i++) rgb[i] = q8(rgb[i] + amount * (cn_rng_uniform(9, (uint32_t)view, (uint32_t)i) - 0.5f));
}

static void write_pred_dir(const char *dir, float amount, int with_depth, int exact0) {
    char path[800];
    assert_int_equal(cn_mkdirs(dir), 0);
    float rgb[W * H * 3], d[W * H];
    for (int v = 0; v < NVIEW; v++) {
        pred_rgb(v, amount, exact0, rgb);
        snprintf(path, sizeof path, "%s/r_%d.png", dir, v);
        assert_int_equal(img_write_png(path, W, H, 3, rgb), 0);
        if (with_depth && v < 2) {
            gt_depth(v, d);
            for (int i = 0; i < W * H; i++) d[i] = d[i] * (v ? 1.1f : 1.0f) + 0.02f;
            snprintf(path, sizeof path, "%s/r_%d_depth.exr", dir, v);
            assert_int_equal(img_write_float(path, W, H, 1, d), 0);
        }
    }
    /* what render also writes beside the views: ignored */
    snprintf(path, sizeof path, "%s/r_0_sheet.png", dir);
    assert_int_equal(img_write_png(path, W, H, 3, rgb), 0);
}

static int setup(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    char path[800];
    snprintf(g_scene, sizeof g_scene, "%s/scene", t);
    snprintf(path, sizeof path, "%s/test", g_scene);
    cn_mkdirs(path);
    snprintf(path, sizeof path, "%s/train", g_scene);
    cn_mkdirs(path);
    write_transforms(g_scene, "train", 1);
    write_transforms(g_scene, "test", NVIEW);
    float px[W * H * 4], d[W * H];
    gt_rgba(0, px);
    snprintf(path, sizeof path, "%s/train/r_0.png", g_scene);
    img_write_png(path, W, H, 4, px);
    for (int v = 0; v < NVIEW; v++) {
        gt_rgba(v, px);
        snprintf(path, sizeof path, "%s/test/r_%d.png", g_scene, v);
        img_write_png(path, W, H, 4, px);
        if (v < 2) { /* ground-truth depth for views 0 and 1 only */
            gt_depth(v, d);
            snprintf(path, sizeof path, "%s/test/r_%d_depth.exr", g_scene, v);
            img_write_float(path, W, H, 1, d);
        }
    }
    snprintf(g_pred, sizeof g_pred, "%s/pred", t);
    write_pred_dir(g_pred, 0.2f, 1, 1);
    snprintf(g_pred2, sizeof g_pred2, "%s/pred2", t);
    write_pred_dir(g_pred2, 0.4f, 0, 0);
    /* no LPIPS weights anywhere unless a test names them */
    snprintf(path, sizeof path, "%s/home", t);
    cn_mkdirs(path);
    setenv("HOME", path, 1);
    unsetenv(LPIPS_ENV);
    return 0;
}

// --- helpers ---------------------------------------------------------------------------------

static json_t *load_json(const char *path) {
    json_error_t e;
    json_t *j = json_load_file(path, 0, &e);
    if (!j) fail_msg("%s: %s", path, e.text);
    return j;
}

static double jnum(json_t *o, const char *key) {
    json_t *v = json_object_get(o, key);
    if (!json_is_number(v)) fail_msg("JSON key %s is not a number", key);
    return json_number_value(v);
}

/* The CLI failed with exit 2 and one line: "clnerf: error: ...<needle>...". */
static void expect_input_error(const char *args, const char *needle) {
    int rc = th_run_cli(args, out, sizeof out);
    if (rc != 2) fail_msg("clnerf %s: exit %d, expected 2; output:\n%s", args, rc, out);
    if (!strstr(out, needle)) fail_msg("clnerf %s: output lacks '%s':\n%s", args, needle, out);
    if (strncmp(out, "clnerf: error: ", 15) || strchr(out, '\n') != out + strlen(out) - 1)
        fail_msg("clnerf %s: not a one-line error:\n%s", args, out);
}

static const char *weights(void) {
    if (!g_weights[0]) {
        const char *lin = th_shared("lpips/alex_lin.txt");
        if (!lin) return NULL;
        snprintf(g_weights, sizeof g_weights, "%s/alex.safetensors", th_tmpdir());
        if (ref_lpips_write_random(g_weights, LPIPS_ALEX, 1234, lin)) fail_msg("cannot write %s", g_weights);
    }
    return g_weights;
}

// --- tests ----------------------------------------------------------------------------------

/* The numbers the CLI writes equal the library's on the same 8-bit images. */
static void test_scores(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(lin, "lpips/alex_lin.txt");
    (void)lin;
    char args[4096], json[700], csv[700];
    snprintf(json, sizeof json, "%s/scores.json", th_tmpdir());
    snprintf(csv, sizeof csv, "%s/scores.csv", th_tmpdir());
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --split test --lpips-weights '%s' --json '%s' --csv '%s' --quiet",
             g_pred, g_scene, weights(), json, csv);
    int rc = th_run_cli(args, out, sizeof out);
    if (rc) fail_msg("exit %d:\n%s", rc, out);
    assert_non_null(strstr(out, "LPIPS(alex)"));
    assert_non_null(strstr(out, "r_0.png"));
    assert_non_null(strstr(out, "inf"));
    assert_non_null(strstr(out, "depth RMSE"));

    Metrics m;
    metrics_init(&m, th_cl());
    LpipsWeights lw;
    assert_int_equal(lpips_weights_load(&lw, weights(), LPIPS_ALEX), 0);
    Lpips lp;
    lpips_init(&lp, th_cl(), &lw);
    json_t *j = load_json(json), *imgs = json_object_get(j, "images"), *mean = json_object_get(j, "mean");
    assert_int_equal(json_integer_value(json_object_get(j, "count")), NVIEW);
    assert_string_equal(json_string_value(json_object_get(j, "lpips_net")), "alex");
    assert_true(json_is_null(json_object_get(j, "lpips_skipped")));
    double sum_p = 0, sum_s = 0, sum_l = 0, sum_dr = 0;
    for (int v = 0; v < NVIEW; v++) {
        char name[32];
        snprintf(name, sizeof name, "r_%d.png", v);
        json_t *e = json_object_get(imgs, name);
        if (!e) fail_msg("%s: no entry %s", json, name);
        float a[W * H * 3], b[W * H * 3];
        pred_rgb(v, 0.2f, 1, a);
        gt_rgb8(v, b);
        ImageScores s;
        assert_int_equal(metrics_image(&m, a, b, W, H, 3, &s), 0);
        double lpv;
        assert_int_equal(lpips_distance(&lp, a, b, W, H, &lpv, NULL), 0);
        if (v == 0) {
            assert_true(json_is_null(json_object_get(e, "psnr")));
            assert_true(json_is_true(json_object_get(e, "psnr_inf")));
            assert_true(jnum(e, "ssim") == 1.0);
            assert_true(jnum(e, "lpips") == 0.0);
        } else {
            double got = jnum(e, "psnr");
            assert_true(th_allclose_d("psnr", &got, &s.psnr, 1, 0, 1e-9));
            sum_p += s.psnr;
        }
        double got = jnum(e, "ssim");
        assert_true(th_allclose_d("ssim", &got, &s.ssim, 1, 1e-12, 1e-9));
        got = jnum(e, "lpips");
        assert_true(th_allclose_d("lpips", &got, &lpv, 1, 1e-12, 1e-9));
        sum_s += s.ssim;
        sum_l += lpv;
        if (v < 2) { /* depth: RMSE and AbsRel over the pixels with ground truth > 0 */
            float d[W * H];
            gt_depth(v, d);
            double se = 0, ar = 0;
            int nv = 0;
            for (int i = 0; i < W * H; i++) {
                if (d[i] <= 0) continue;
                double p = (double)(d[i] * (v ? 1.1f : 1.0f) + 0.02f);
                se += (p - d[i]) * (p - d[i]);
                ar += fabs(p - d[i]) / d[i];
                nv++;
            }
            double want[2] = {sqrt(se / nv), ar / nv}, have[2] = {jnum(e, "depth_rmse"), jnum(e, "depth_absrel")};
            assert_true(th_allclose_d("depth rmse, absrel", have, want, 2, 1e-9, 1e-6));
            sum_dr += want[0];
        } else {
            assert_null(json_object_get(e, "depth_rmse"));
        }
    }
    (void)sum_p;
    assert_true(json_is_null(json_object_get(mean, "psnr")) && json_is_true(json_object_get(mean, "psnr_inf")));
    double ms = jnum(mean, "ssim"), ml = jnum(mean, "lpips"), md = jnum(mean, "depth_rmse");
    double ws = sum_s / NVIEW, wl = sum_l / NVIEW, wd = sum_dr / 2;
    assert_true(th_allclose_d("mean ssim", &ms, &ws, 1, 1e-12, 1e-9));
    assert_true(th_allclose_d("mean lpips", &ml, &wl, 1, 1e-12, 1e-9));
    assert_true(th_allclose_d("mean depth rmse", &md, &wd, 1, 1e-12, 1e-6));
    assert_int_equal(json_integer_value(json_object_get(mean, "depth_count")), 2);
    json_decref(j);
    /* the CSV: a header, a row per view, the mean; "inf" and empty cells */
    size_t len;
    char *text = cn_read_file(csv, &len);
    assert_non_null(text);
    const char *head = "view,psnr,ssim,lpips,depth_rmse,depth_absrel\nr_0.png,inf,1.00000000,0.00000000,";
    if (strncmp(text, head, strlen(head))) fail_msg("unexpected CSV:\n%s", text);
    assert_non_null(strstr(text, "\nr_2.png,"));
    assert_non_null(strstr(text, ",,\nmean,inf,"));
    free(text);
    lpips_free(&lp);
    lpips_weights_free(&lw);
    metrics_free(&m);
}

static void test_lpips_skipped(void **state) {
    (void)state;
    char args[2048], json[700];
    snprintf(json, sizeof json, "%s/noweights.json", th_tmpdir());
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --json '%s' --every 2", g_pred2, g_scene, json);
    int rc = th_run_cli(args, out, sizeof out);
    if (rc) fail_msg("exit %d:\n%s", rc, out);
    assert_non_null(strstr(out, "LPIPS skipped: no LPIPS vgg weights file"));
    assert_non_null(strstr(out, "tools/lpips_weights.py"));
    json_t *j = load_json(json);
    assert_int_equal(json_integer_value(json_object_get(j, "count")), 2); /* r_0, r_2 */
    assert_non_null(json_object_get(json_object_get(j, "images"), "r_2.png"));
    assert_true(json_is_string(json_object_get(j, "lpips_skipped")));
    json_t *mean = json_object_get(j, "mean");
    assert_true(json_is_null(json_object_get(mean, "lpips")));
    assert_true(json_is_number(json_object_get(mean, "ssim")));
    json_decref(j);
    /* explicitly off */
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --lpips-net none --quiet", g_pred2, g_scene);
    assert_int_equal(th_run_cli(args, out, sizeof out), 0);
    assert_non_null(strstr(out, "LPIPS skipped: --lpips-net none"));
}

static void test_bad_input(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    char args[4096], dir[700], path[800];
    /* a prediction of another size */
    snprintf(dir, sizeof dir, "%s/pred_size", t);
    write_pred_dir(dir, 0.1f, 0, 0);
    float small[20 * 18 * 3] = {0};
    snprintf(path, sizeof path, "%s/r_1.png", dir);
    assert_int_equal(img_write_png(path, 20, 18, 3, small), 0);
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --quiet", dir, g_scene);
    expect_input_error(args, "r_1.png: 20x18, but the ground truth");
    /* a missing view (one image fewer than the split) */
    snprintf(dir, sizeof dir, "%s/pred_missing", t);
    write_pred_dir(dir, 0.1f, 0, 0);
    snprintf(path, sizeof path, "%s/r_2.png", dir);
    assert_int_equal(remove(path), 0);
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --quiet", dir, g_scene);
    expect_input_error(args, "1 of the 3 test views have no image (first missing: r_2.png)");
    /* a depth prediction of another size */
    snprintf(dir, sizeof dir, "%s/pred_depth", t);
    write_pred_dir(dir, 0.1f, 1, 0);
    snprintf(path, sizeof path, "%s/r_1_depth.exr", dir);
    assert_int_equal(img_write_float(path, 20, 18, 1, small), 0);
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --quiet", dir, g_scene);
    expect_input_error(args, "r_1_depth.exr: 20x18, but the ground truth");
    /* a corrupt weights file; a missing one */
    snprintf(path, sizeof path, "%s/corrupt.safetensors", t);
    {
        static const char bad[] = "\x10\x00\x00\x00\x00\x00\x00\x00{\"a\": broken json";
        FILE *f = fopen(path, "wb");
        assert_non_null(f);
        assert_int_equal(fwrite(bad, 1, sizeof bad - 1, f), sizeof bad - 1);
        fclose(f);
    }
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --lpips-weights '%s' --quiet", g_pred, g_scene, path);
    expect_input_error(args, "corrupt.safetensors");
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --lpips-weights '%s/none.safetensors' --quiet", g_pred, g_scene, t);
    expect_input_error(args, "none.safetensors: --lpips-weights: file not found");
    /* a run directory without a checkpoint */
    snprintf(dir, sizeof dir, "%s/notarun", t);
    cn_mkdirs(dir);
    snprintf(args, sizeof args, "eval --run '%s'", dir);
    expect_input_error(args, "not a run directory");
    assert_non_null(strstr(out, "checkpoint.json is missing"));
    snprintf(args, sizeof args, "eval --table '%s'", dir);
    expect_input_error(args, "not a run directory");
    /* options */
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --split nope", g_pred, g_scene);
    expect_input_error(args, "--split: unknown split 'nope'");
    snprintf(args, sizeof args, "eval --pred '%s' --gt '%s' --lpips-net squeeze", g_pred, g_scene);
    expect_input_error(args, "--lpips-net: 'squeeze' is not vgg, alex or none");
    snprintf(args, sizeof args, "eval --pred '%s'", g_pred);
    expect_input_error(args, "--pred DIR and --gt DATA are required");
    snprintf(args, sizeof args, "eval --pred '%s/nothing' --gt '%s'", t, g_scene);
    expect_input_error(args, "not a directory");
    expect_input_error("eval --table", "--table: give one or more run directories");
}

static void make_run(const char *dir, const char *pred, int n_samples) {
    char path[800], cmd[2048], text[1024];
    cn_mkdirs(dir);
    snprintf(path, sizeof path, "%s/checkpoint.json", dir);
    write_file(path, "{}\n");
    snprintf(text, sizeof text, "# effective config\nexpname = %s\ndatadir = %s\nwhite_bkgd = True\nN_samples = %d\nlrate = 0.0005\n",
             strrchr(dir, '/') + 1, g_scene, n_samples);
    snprintf(path, sizeof path, "%s/config.txt", dir);
    write_file(path, text);
    snprintf(cmd, sizeof cmd, "cp -r '%s' '%s/render_test'", pred, dir);
    assert_int_equal(system(cmd), 0);
}

static void test_run_and_table(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    char r1[700], r2[700], r3[700], args[4096];
    snprintf(r1, sizeof r1, "%s/run_a", t);
    snprintf(r2, sizeof r2, "%s/run_b", t);
    snprintf(r3, sizeof r3, "%s/run_c", t);
    make_run(r1, g_pred, 64);
    make_run(r2, g_pred2, 128);
    make_run(r3, g_pred2, 256);
    snprintf(args, sizeof args, "eval --table '%s' '%s'", r1, r2);
    expect_input_error(args, "eval.json: missing (score the run first: clnerf eval --run");
    for (int i = 0; i < 2; i++) {
        snprintf(args, sizeof args, "eval --run '%s' --lpips-net none --quiet", i ? r2 : r1);
        int rc = th_run_cli(args, out, sizeof out);
        if (rc) fail_msg("exit %d:\n%s", rc, out);
        assert_non_null(strstr(out, "/eval.json"));
    }
    char path[800];
    snprintf(path, sizeof path, "%s/eval.json", r2);
    json_t *j = load_json(path);
    double psnr2 = jnum(json_object_get(j, "mean"), "psnr"), ssim2 = jnum(json_object_get(j, "mean"), "ssim");
    json_decref(j);
    snprintf(args, sizeof args, "eval --table '%s' '%s'", r1, r2);
    int rc = th_run_cli(args, out, sizeof out);
    if (rc) fail_msg("exit %d:\n%s", rc, out);
    char row[256];
    snprintf(row, sizeof row, "| N_samples=128 | %.2f | %.3f | - |\n", psnr2, ssim2);
    if (strncmp(out, "| setting | PSNR | SSIM | LPIPS |\n|---|---|---|---|\n| N_samples=64 | inf | ", 71) || !strstr(out, row))
        fail_msg("unexpected table (wanted row %s):\n%s", row, out);
    /* --run without renders renders the split first: this hand-made run's
     * checkpoint.json is not a real checkpoint, which fails cleanly */
    snprintf(path, sizeof path, "rm -rf '%s/render_test'", r3);
    assert_int_equal(system(path), 0);
    snprintf(args, sizeof args, "eval --run '%s' --quiet", r3);
    expect_input_error(args, "checkpoint");
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_scores),
        cmocka_unit_test(test_lpips_skipped),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_run_and_table),
    };
    return cmocka_run_group_tests_name("eval_cli", tests, setup, NULL);
}
