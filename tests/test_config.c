/* test_config.c - the training configuration table: nerf-pytorch's defaults, its
 * lego config running unchanged, every shipped config, unknown keys, command-line
 * overrides, the cross-field checks and the effective-config round trip. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "train/checkpoint.h"
#include "train/config.h"
#include "util/util.h"

static const char *lego_txt =
    "expname = blender_paper_lego\n"
    "basedir = ./logs\n"
    "datadir = ./data/nerf_synthetic/lego\n"
    "dataset_type = blender\n"
    "\n"
    "no_batching = True\n"
    "\n"
    "use_viewdirs = True\n"
    "white_bkgd = True\n"
    "lrate_decay = 500\n"
    "\n"
    "N_samples = 64\n"
    "N_importance = 128\n"
    "N_rand = 1024\n"
    "\n"
    "precrop_iters = 500\n"
    "precrop_frac = 0.5\n"
    "\n"
    "half_res = True\n";

static NerfConfig cfg;
static OptGroup grp;

static void fresh(void) {
    nerf_config_defaults(&cfg);
    nerf_config_group(&cfg, &grp);
}


/* The recorded error contains every needle. */
static void expect_err(int rc, const char *a, const char *b) {
    if (rc != CN_EINPUT) fail_msg("expected CN_EINPUT, got %d (%s)", rc, cn_errmsg());
    if (!strstr(cn_errmsg(), a) || (b && !strstr(cn_errmsg(), b)))
        fail_msg("error '%s' lacks '%s' / '%s'", cn_errmsg(), a, b ? b : "");
}

// ---------------------------------------------------------------------------

static void test_defaults_are_nerf_pytorch(void **state) {
    (void)state;
    fresh();
    assert_int_equal(cfg.netdepth, 8);
    assert_int_equal(cfg.netwidth, 256);
    assert_int_equal(cfg.netdepth_fine, 8);
    assert_int_equal(cfg.netwidth_fine, 256);
    assert_int_equal(cfg.N_rand, 32 * 32 * 4);
    assert_true(cfg.lrate == 5e-4);
    assert_int_equal(cfg.lrate_decay, 250);
    assert_int_equal(cfg.chunk, 1024 * 32);
    assert_int_equal(cfg.netchunk, 1024 * 64);
    assert_int_equal(cfg.N_samples, 64);
    assert_int_equal(cfg.N_importance, 0);
    assert_true(cfg.perturb == 1.0);
    assert_int_equal(cfg.use_viewdirs, 0);
    assert_int_equal(cfg.i_embed, 0);
    assert_int_equal(cfg.multires, 10);
    assert_int_equal(cfg.multires_views, 4);
    assert_true(cfg.raw_noise_std == 0);
    assert_int_equal(cfg.precrop_iters, 0);
    assert_true(cfg.precrop_frac == 0.5);
    assert_int_equal(cfg.testskip, 8);
    assert_int_equal(cfg.white_bkgd, 0);
    assert_int_equal(cfg.half_res, 0);
    assert_int_equal(cfg.lindisp, 0);
    assert_int_equal(cfg.factor, 8);
    assert_int_equal(cfg.llffhold, 8);
    assert_int_equal(cfg.i_print, 100);
    assert_int_equal(cfg.i_img, 500);
    assert_int_equal(cfg.i_weights, 10000);
    assert_int_equal(cfg.i_testset, 50000);
    assert_int_equal(cfg.i_video, 50000);
    assert_string_equal(cfg.basedir, "./logs/");
    assert_string_equal(cfg.dataset_type, "llff");
    assert_string_equal(cfg.shape, "greek");
    assert_int_equal(cfg.skips.n, 1);
    assert_int_equal(cfg.skips.v[0], 4);
    assert_string_equal(cfg.model, "nerf");
    assert_int_equal(cfg.N_iters, 200000);
    assert_int_equal(cfg.downscale, 1);
    assert_true(cfg.adam_beta1 == 0.9 && cfg.adam_beta2 == 0.999 && cfg.adam_eps == 1e-8);
    assert_int_equal(cfg.seed, 0);
    /* every NerfConfig field has one row with help text */
    int n = 0;
    for (const OptDef *d = nerf_config_defs; d->name; d++, n++) {
        assert_true(d->help && strlen(d->help) > 5);
        for (const OptDef *e = nerf_config_defs; e < d; e++)
            if (e->off == d->off) fail_msg("'%s' and '%s' share a field", e->name, d->name);
    }
    assert_int_equal(n, 65);
    /* pixel_offset: auto (-1) until train resolves it (pixel centres for the fast mode) */
    assert_int_equal(cfg.pixel_offset, -1);
    assert_string_equal(cfg.lrate_schedule, "exp");
    assert_int_equal(cfg.lrate_warmup, 0);
    /* the fast mode's batch sizing: off unless set; random backgrounds: off (auto, -1, is
     * what train_main resolves from the model and the scene) */
    assert_int_equal(cfg.target_sample_batch_size, 0);
    assert_int_equal(cfg.random_bkgd, 0);
    /* the fast mode's unbounded-scene keys: resolved from the scene unless set */
    assert_string_equal(cfg.unbounded, "auto");
    assert_true(cfg.cone_angle == -1);
    /* the hash grid's layout (tiny-cuda-nn's names): instant-ngp's current 8 levels x 4 features */
    assert_int_equal(cfg.n_levels, 8);
    assert_int_equal(cfg.n_features_per_level, 4);
    assert_int_equal(cfg.render_samples, 64); /* the early renders' stretch */
    assert_true(cfg.render_early_stop_eps == 1e-3); /* renders end rays sooner than training's 1e-4 */
    assert_true(cfg.render_min_weight == 1e-3);     /* and colour only the samples that weigh */
    assert_int_equal(cfg.render_rounds_samples, 32); /* or render in rounds: rays of many samples */
    snprintf(cfg.unbounded, sizeof cfg.unbounded, "maybe");
    assert_int_equal(nerf_config_validate(&cfg, "t.txt"), CN_EINPUT);
    cn_errclear();
    snprintf(cfg.unbounded, sizeof cfg.unbounded, "True");
    cfg.cone_angle = -0.5;
    assert_int_equal(nerf_config_validate(&cfg, "t.txt"), CN_EINPUT);
    cn_errclear();
}

static void test_lego_config_runs_unchanged(void **state) {
    (void)state;
    fresh();
    const char *path = th_write_tmp("lego.txt", lego_txt);
    assert_int_equal(opt_parse_file(&grp, 1, path), 0);
    assert_string_equal(cfg.expname, "blender_paper_lego");
    assert_string_equal(cfg.basedir, "./logs");
    assert_string_equal(cfg.datadir, "./data/nerf_synthetic/lego");
    assert_string_equal(cfg.dataset_type, "blender");
    assert_int_equal(cfg.no_batching, 1);
    assert_int_equal(cfg.use_viewdirs, 1);
    assert_int_equal(cfg.white_bkgd, 1);
    assert_int_equal(cfg.lrate_decay, 500);
    assert_int_equal(cfg.N_samples, 64);
    assert_int_equal(cfg.N_importance, 128);
    assert_int_equal(cfg.N_rand, 1024);
    assert_int_equal(cfg.precrop_iters, 500);
    assert_true(cfg.precrop_frac == 0.5);
    assert_int_equal(cfg.half_res, 1);
    assert_int_equal(nerf_config_validate(&cfg, path), 0);
    assert_int_equal(nerf_config_downscale(&cfg), 2);
    /* configs/blender_lego.txt is that file */
    size_t len;
    char *text = cn_read_file("configs/blender_lego.txt", &len);
    if (!text) fail_msg("%s (run from the repository root)", cn_errmsg());
    assert_string_equal(text, lego_txt);
    free(text);
}

static void test_every_shipped_config_validates(void **state) {
    (void)state;
    const char *names[] = {"blender_lego", "lego_400", "lego_400_ngp", "klevr_exp1", "klevr_exp2",
                           "klevr_exp3", "klevr_exp4", "demo", "demo_vanilla"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        char path[256];
        snprintf(path, sizeof path, "configs/%s.txt", names[i]);
        fresh();
        if (opt_parse_file(&grp, 1, path) != 0 || nerf_config_validate(&cfg, path) != 0) fail_msg("%s", cn_errmsg());
        assert_string_equal(cfg.expname, i == 0 ? "blender_paper_lego" : names[i]);
    }
    /* the KLEVR design: exp1 baseline, exp4 the report's best setting */
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, "configs/klevr_exp1.txt"), 0);
    assert_true(cfg.N_samples == 64 && cfg.N_importance == 128 && cfg.white_bkgd && cfg.raw_noise_std == 1);
    assert_true(cfg.skips.n == 1 && cfg.skips.v[0] == 4);
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, "configs/klevr_exp3.txt"), 0);
    assert_true(cfg.skips.n == 2 && cfg.skips.v[0] == 2 && cfg.skips.v[1] == 5);
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, "configs/klevr_exp4.txt"), 0);
    assert_true(cfg.N_samples == 128 && cfg.N_importance == 256 && !cfg.white_bkgd && cfg.raw_noise_std == 0);
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, "configs/lego_400_ngp.txt"), 0);
    assert_int_equal(cfg.skips.n, 0);
    assert_string_equal(cfg.model, "ngp");
}

static void test_unknown_key_names_key_and_line(void **state) {
    (void)state;
    fresh();
    const char *path = th_write_tmp("bad.txt", "# comment\nN_samples = 32\nfrobnicate = 3\n");
    int rc = opt_parse_file(&grp, 1, path);
    expect_err(rc, "bad.txt:3", "'frobnicate'");
    fresh();
    path = th_write_tmp("bad2.txt", "N_samples = -4\n");
    expect_err(opt_parse_file(&grp, 1, path), "bad2.txt:1", "'N_samples'");
    fresh();
    path = th_write_tmp("bad3.txt", "skips = [4, x]\n");
    expect_err(opt_parse_file(&grp, 1, path), "bad3.txt:1", "'skips'");
    fresh();
    path = th_write_tmp("bad4.txt", "white_bkgd = maybe\n");
    expect_err(opt_parse_file(&grp, 1, path), "bad4.txt:1", "'white_bkgd'");
}

static void test_command_line_overrides_file(void **state) {
    (void)state;
    fresh();
    const char *path = th_write_tmp("lego2.txt", lego_txt);
    assert_int_equal(opt_parse_file(&grp, 1, path), 0);
    char *argv[] = {"--N_samples", "32", "--white_bkgd", "False", "--skips", "2,5", "--lrate=1e-3", "--no_ndc"};
    assert_int_equal(opt_parse_argv(&grp, 1, 8, argv), 0);
    assert_int_equal(cfg.N_samples, 32);
    assert_int_equal(cfg.white_bkgd, 0);
    assert_true(cfg.skips.n == 2 && cfg.skips.v[0] == 2 && cfg.skips.v[1] == 5);
    assert_true(cfg.lrate == 1e-3);
    assert_int_equal(cfg.no_ndc, 1);
    assert_int_equal(cfg.N_importance, 128); /* from the file */
    char *bad[] = {"--N_samples", "-1"};
    expect_err(opt_parse_argv(&grp, 1, 2, bad), "command line", "'N_samples'");
}

static void test_cross_field_checks(void **state) {
    (void)state;
    struct { const char *text, *key; } cases[] = {
        {"skips = [7]", "'skips'"},          /* netdepth 8: 0..6 */
        {"skips = 2, 2", "'skips'"},
        {"netdepth = 4", "'skips'"},         /* the default [4] needs depth >= 6 */
        {"N_importance = 64\nnetdepth_fine = 0", "'netdepth_fine'"},
        {"N_importance = 64\nnetdepth_fine = 4", "'skips'"},
        {"N_importance = 64\nN_samples = 2", "'N_samples'"},
        {"half_res = True\ndownscale = 4", "'downscale'"},
        {"lrate = 0", "'lrate'"},
        {"adam_beta1 = 1", "'adam_beta1'"},
        {"adam_eps = 0", "'adam_eps'"},
        {"model = tensorf", "'model'"},
        {"dataset_type = phototourism", "'dataset_type'"},
        {"precrop_iters = 10\nprecrop_frac = 0", "'precrop_frac'"},
        {"expname = a/b", "'expname'"},
        {"i_embed = -1", "'i_embed'"},
        {"n_features_per_level = 3", "'n_features_per_level'"},
        {"n_levels = 3\nn_features_per_level = 2", "'n_levels'"}, /* 3 x 2 = 6 inputs: a multiple of 4 is needed */
        {"n_features_per_level = 2\nn_levels = 7", "'n_features_per_level'"},
        {"random_bkgd = True", "'random_bkgd'"}, /* model = nerf */
        {"n_levels = 9\nn_features_per_level = 2", "must be a multiple of 4"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        fresh();
        char text[256];
        snprintf(text, sizeof text, "expname = t\n%s\n", cases[i].text);
        const char *path = th_write_tmp("x.txt", text);
        if (opt_parse_file(&grp, 1, path) != 0) fail_msg("case %zu: %s", i, cn_errmsg());
        expect_err(nerf_config_validate(&cfg, "case.txt"), "case.txt", cases[i].key);
    }
    /* what must pass: chunk smaller than N_rand; half_res with downscale 2; no skips */
    fresh();
    snprintf(cfg.expname, sizeof cfg.expname, "ok");
    cfg.chunk = 256;
    cfg.N_rand = 4096;
    cfg.half_res = 1;
    cfg.downscale = 2;
    assert_int_equal(nerf_config_validate(&cfg, "x"), 0);
    assert_int_equal(nerf_config_downscale(&cfg), 2);
    cfg.half_res = 0;
    cfg.downscale = 3;
    assert_int_equal(nerf_config_downscale(&cfg), 3);
    cfg.skips.n = 0;
    cfg.netdepth = 1;
    assert_int_equal(nerf_config_validate(&cfg, "x"), 0);
    cfg.n_levels = 16; /* the original layout of 32 inputs */
    cfg.n_features_per_level = 2;
    assert_int_equal(nerf_config_validate(&cfg, "x"), 0);
    cfg.n_levels = 3; /* 3 x 4 = 12 */
    cfg.n_features_per_level = 4;
    assert_int_equal(nerf_config_validate(&cfg, "x"), 0);
    /* random_bkgd: auto and False pass with the vanilla model, True with the fast mode */
    cfg.random_bkgd = -1;
    assert_int_equal(nerf_config_validate(&cfg, "x"), 0);
    cfg.random_bkgd = 0;
    assert_int_equal(nerf_config_validate(&cfg, "x"), 0);
    cfg.random_bkgd = 1;
    snprintf(cfg.model, sizeof cfg.model, "ngp");
    assert_int_equal(nerf_config_validate(&cfg, "x"), 0);
    /* a config file without these keys gets the defaults: 8 x 4, random_bkgd False */
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, th_write_tmp("new.txt", "expname = new\nmodel = ngp\n")), 0);
    assert_int_equal(cfg.n_levels, 8);
    assert_int_equal(cfg.n_features_per_level, 4);
    assert_int_equal(cfg.random_bkgd, 0);
    fresh();
    assert_int_equal(nerf_config_validate(&cfg, "defaults"), 0); /* the defaults pass */
}

/* A run directory's config.txt from before n_levels / n_features_per_level / random_bkgd
 * existed reads as what such runs trained: 16 x 2, no random backgrounds (the defaults
 * are 8 x 4 and auto now); a newer one keeps its resolved values. */
static void test_old_run_config(void **state) {
    (void)state;
    char dir[1024], path[1100];
    snprintf(dir, sizeof dir, "%s/old_run", th_tmpdir());
    assert_int_equal(cn_mkdirs(dir), 0);
    snprintf(path, sizeof path, "%s/%s", dir, CKPT_CONFIG);
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs("expname = old\nmodel = ngp\ncone_angle = -1\n", f);
    fclose(f);
    NerfConfig c;
    assert_int_equal(ckpt_read_config(dir, &c), 0);
    assert_string_equal(c.expname, "old");
    assert_int_equal(c.n_levels, 16);
    assert_int_equal(c.n_features_per_level, 2);
    assert_int_equal(c.random_bkgd, 0);
    assert_string_equal(c.unbounded, "False");
    /* what train_main writes (resolved values) reads back unchanged */
    fresh();
    snprintf(cfg.expname, sizeof cfg.expname, "new");
    snprintf(cfg.model, sizeof cfg.model, "ngp");
    cfg.random_bkgd = 1;
    assert_int_equal(ckpt_write_config(dir, &cfg), 0);
    assert_int_equal(ckpt_read_config(dir, &c), 0);
    assert_int_equal(c.n_levels, 8);
    assert_int_equal(c.n_features_per_level, 4);
    assert_int_equal(c.random_bkgd, 1);
    cfg.random_bkgd = 0;
    assert_int_equal(ckpt_write_config(dir, &cfg), 0);
    assert_int_equal(ckpt_read_config(dir, &c), 0);
    assert_int_equal(c.random_bkgd, 0);
}

/* random_bkgd's values: auto, and every boolean spelling as before; --random_bkgd alone is
 * True; config.txt prints auto / True / False and they read back. */
static void test_random_bkgd_values(void **state) {
    (void)state;
    const char *vals[] = {"auto", "AUTO", "True", "true", "1", "yes", "on", "False", "false", "0", "no", "off"};
    const int want[] = {-1, -1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0};
    for (size_t i = 0; i < sizeof vals / sizeof vals[0]; i++) {
        fresh();
        char text[64];
        snprintf(text, sizeof text, "random_bkgd = %s\n", vals[i]);
        if (opt_parse_file(&grp, 1, th_write_tmp("rb.txt", text)) != 0) fail_msg("%s: %s", vals[i], cn_errmsg());
        assert_int_equal(cfg.random_bkgd, want[i]);
        char buf[32];
        const OptDef *d = opt_find(&grp, 1, "random_bkgd", NULL);
        assert_non_null(d);
        assert_string_equal(opt_format(d, &cfg, buf, sizeof buf), want[i] < 0 ? "auto" : want[i] ? "True" : "False");
    }
    fresh();
    expect_err(opt_parse_file(&grp, 1, th_write_tmp("rb_bad.txt", "random_bkgd = maybe\n")), "rb_bad.txt:1", "'random_bkgd'");
    /* on the command line: a bare flag is True (as a boolean's), auto or a boolean may follow */
    fresh();
    char *a1[] = {"--random_bkgd", "--N_rand", "64"};
    assert_int_equal(opt_parse_argv(&grp, 1, 3, a1), 0);
    assert_int_equal(cfg.random_bkgd, 1);
    assert_int_equal(cfg.N_rand, 64);
    char *a2[] = {"--random_bkgd", "False"};
    assert_int_equal(opt_parse_argv(&grp, 1, 2, a2), 0);
    assert_int_equal(cfg.random_bkgd, 0);
    char *a3[] = {"--random_bkgd", "auto"};
    assert_int_equal(opt_parse_argv(&grp, 1, 2, a3), 0);
    assert_int_equal(cfg.random_bkgd, -1);
    char *a4[] = {"--random_bkgd=True"};
    assert_int_equal(opt_parse_argv(&grp, 1, 1, a4), 0);
    assert_int_equal(cfg.random_bkgd, 1);
    char *a5[] = {"--random_bkgd"};
    fresh();
    assert_int_equal(opt_parse_argv(&grp, 1, 1, a5), 0);
    assert_int_equal(cfg.random_bkgd, 1);
}

static void test_effective_config_round_trip(void **state) {
    (void)state;
    fresh();
    snprintf(cfg.expname, sizeof cfg.expname, "round trip");
    snprintf(cfg.datadir, sizeof cfg.datadir, "/data/with spaces/x");
    snprintf(cfg.ft_path, sizeof cfg.ft_path, "%s", "");
    cfg.lrate = 1.23456789e-4; /* opt_format prints %.9g */
    cfg.raw_noise_std = 0.1;
    cfg.use_viewdirs = 1;
    cfg.skips.n = 2;
    cfg.skips.v[0] = 2;
    cfg.skips.v[1] = 5;
    cfg.N_iters = 12345;
    cfg.adam_eps = 1e-15;
    NerfConfig a = cfg;
    char path[1024];
    snprintf(path, sizeof path, "%s/effective.txt", th_tmpdir());
    FILE *f = fopen(path, "w");
    opt_print(f, &grp, 1);
    fclose(f);
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, path), 0);
    for (const OptDef *d = nerf_config_defs; d->name; d++) {
        char x[OPT_STRLEN + 32], y[OPT_STRLEN + 32];
        opt_format(d, &a, x, sizeof x);
        opt_format(d, &cfg, y, sizeof y);
        if (strcmp(x, y)) fail_msg("%s: wrote '%s', read back '%s'", d->name, x, y);
    }
    assert_true(cfg.lrate == a.lrate);
    assert_true(cfg.adam_eps == a.adam_eps);
}

static void test_help_lists_every_key(void **state) {
    (void)state;
    fresh();
    char *buf = th_help_text(&grp, 1);
    for (const OptDef *d = nerf_config_defs; d->name; d++) {
        char needle[128];
        snprintf(needle, sizeof needle, "--%s ", d->name);
        if (!strstr(buf, needle)) fail_msg("help lacks %s", needle);
    }
    free(buf);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_defaults_are_nerf_pytorch),
        cmocka_unit_test(test_lego_config_runs_unchanged),
        cmocka_unit_test(test_every_shipped_config_validates),
        cmocka_unit_test(test_unknown_key_names_key_and_line),
        cmocka_unit_test(test_command_line_overrides_file),
        cmocka_unit_test(test_cross_field_checks),
        cmocka_unit_test(test_old_run_config),
        cmocka_unit_test(test_random_bkgd_values),
        cmocka_unit_test(test_effective_config_round_trip),
        cmocka_unit_test(test_help_lists_every_key),
    };
    return cmocka_run_group_tests_name("config", tests, NULL, NULL);
}
