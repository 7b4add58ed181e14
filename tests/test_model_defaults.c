/* test_model_defaults.c - per-model defaults: a training key given nowhere (neither on
 * the command line nor in a config file) takes the chosen model's default (model = ngp:
 * instant-ngp's lrate 1e-2, lrate_decay 20, adam_beta2 0.99, adam_eps 1e-15), a given
 * key keeps its value even when it equals the vanilla default, and the run's config.txt
 * records the resolved values: a resumed run, and a run from before the per-model
 * defaults (its config.txt holds every key), read exactly what was trained.
 * The 'given' tracking (OptGroup.given, NerfConfig.given) is tested on its own too.
 * The CLI cases run the binary in subprocesses (TH_NO_OCLGRIND). */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "train/checkpoint.h"
#include "train/config.h"
#include "util/util.h"

static NerfConfig cfg;
static OptGroup grp;

static void fresh(void) {
    nerf_config_defaults(&cfg);
    nerf_config_group(&cfg, &grp);
}


/* The four keys with a per-model default, and their values (vanilla, ngp). */
static void expect_vanilla(const NerfConfig *c) {
    assert_true(c->lrate == 5e-4);
    assert_int_equal(c->lrate_decay, 250);
    assert_true(c->adam_beta2 == 0.999);
    assert_true(c->adam_eps == 1e-8);
    assert_true(c->adam_beta1 == 0.9);
}

static void expect_ngp(const NerfConfig *c) {
    assert_true(c->lrate == 1e-2);
    assert_int_equal(c->lrate_decay, 20);
    assert_true(c->adam_beta2 == 0.99);
    assert_true(c->adam_eps == 1e-15);
    assert_true(c->adam_beta1 == 0.9); /* the same for both */
}

// ---------------------------------------------------------------------------
// the 'given' flags

static void test_given_flags(void **state) {
    (void)state;
    fresh();
    for (const OptDef *d = nerf_config_defs; d->name; d++)
        if (opt_was_set(&grp, 1, d->name)) fail_msg("'%s' given after the defaults", d->name);
    assert_int_equal(opt_parse_file(&grp, 1, th_write_tmp("g.txt", "lrate = 5e-4\nmodel = ngp\n")), 0);
    char *argv[] = {"--adam-eps", "1e-8", "--N_rand=64"}; /* '-' for '_' and --key=value count too */
    assert_int_equal(opt_parse_argv(&grp, 1, 3, argv), 0);
    assert_true(opt_was_set(&grp, 1, "lrate") && opt_was_set(&grp, 1, "model"));
    assert_true(opt_was_set(&grp, 1, "adam_eps") && opt_was_set(&grp, 1, "N_rand"));
    assert_false(opt_was_set(&grp, 1, "adam_beta2") || opt_was_set(&grp, 1, "lrate_decay"));
    assert_false(opt_was_set(&grp, 1, "no_such_key"));
    /* the flags live in the config: a copy keeps them, another config has its own */
    NerfConfig copy = cfg, other;
    OptGroup gc, go;
    nerf_config_group(&copy, &gc);
    assert_true(opt_was_set(&gc, 1, "lrate"));
    nerf_config_defaults(&other);
    nerf_config_group(&other, &go);
    assert_false(opt_was_set(&go, 1, "lrate")); /* (a process-wide set of names said 1) */
    /* a per-model default set is not given; the defaults clear every flag */
    assert_int_equal(opt_set_default(&grp, 1, "adam_beta2", "0.99"), 0);
    assert_true(cfg.adam_beta2 == 0.99);
    assert_false(opt_was_set(&grp, 1, "adam_beta2"));
    assert_int_equal(opt_set(&grp, 1, "adam_beta2", "0.999", "t"), 0);
    assert_true(opt_was_set(&grp, 1, "adam_beta2"));
    /* a failed set marks nothing */
    assert_int_equal(opt_set(&grp, 1, "lrate_decay", "x", "t"), CN_EINPUT);
    cn_errclear();
    assert_false(opt_was_set(&grp, 1, "lrate_decay"));
    opt_mark_all_given(&grp, 1);
    for (const OptDef *d = nerf_config_defs; d->name; d++)
        if (!opt_was_set(&grp, 1, d->name)) fail_msg("'%s' not given after opt_mark_all_given", d->name);
    fresh();
    assert_false(opt_was_set(&grp, 1, "lrate") || opt_was_set(&grp, 1, "model"));
    /* a group that tracks nothing answers 0 */
    OptGroup none = grp;
    none.given = NULL;
    assert_int_equal(opt_set(&none, 1, "lrate", "1e-3", "t"), 0);
    assert_false(opt_was_set(&none, 1, "lrate"));
}

// ---------------------------------------------------------------------------
// resolution (as cmd_train: parse every source, then nerf_config_model_defaults)

static void test_not_given_takes_model_default(void **state) {
    (void)state;
    /* model from the file */
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, th_write_tmp("m.txt", "expname = m\nmodel = ngp\n")), 0);
    expect_vanilla(&cfg); /* not resolved yet */
    assert_int_equal(nerf_config_model_defaults(&cfg), 0);
    expect_ngp(&cfg);
    assert_int_equal(nerf_config_validate(&cfg, "m.txt"), 0);
    assert_int_equal(nerf_config_model_defaults(&cfg), 0); /* twice: the same */
    expect_ngp(&cfg);
    /* model on the command line */
    fresh();
    char *a1[] = {"--model", "ngp"};
    assert_int_equal(opt_parse_argv(&grp, 1, 2, a1), 0);
    assert_int_equal(nerf_config_model_defaults(&cfg), 0);
    expect_ngp(&cfg);
    /* the vanilla model: by default and when named */
    fresh();
    assert_int_equal(nerf_config_model_defaults(&cfg), 0);
    expect_vanilla(&cfg);
    fresh();
    char *a2[] = {"--model", "nerf"};
    assert_int_equal(opt_parse_argv(&grp, 1, 2, a2), 0);
    assert_int_equal(nerf_config_model_defaults(&cfg), 0);
    expect_vanilla(&cfg);
    /* the keys without a per-model default are the table's for ngp too */
    fresh();
    assert_int_equal(opt_parse_argv(&grp, 1, 2, a1), 0);
    assert_int_equal(nerf_config_model_defaults(&cfg), 0);
    NerfConfig van;
    nerf_config_defaults(&van);
    for (const OptDef *d = nerf_config_defs; d->name; d++) {
        if (d->alt || !strcmp(d->name, "model")) continue;
        char x[OPT_STRLEN + 32], y[OPT_STRLEN + 32];
        if (strcmp(opt_format(d, &cfg, x, sizeof x), opt_format(d, &van, y, sizeof y)))
            fail_msg("'%s' = %s with model = ngp, %s by default", d->name, x, y);
    }
}

static void test_given_keeps_value(void **state) {
    (void)state;
    /* in the file, equal to the vanilla default */
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, th_write_tmp("k.txt", "model = ngp\nlrate = 5e-4\nadam_beta2 = 0.999\n")), 0);
    assert_int_equal(nerf_config_model_defaults(&cfg), 0);
    assert_true(cfg.lrate == 5e-4 && cfg.adam_beta2 == 0.999);
    assert_true(cfg.adam_eps == 1e-15 && cfg.lrate_decay == 20); /* not given */
    /* on the command line, equal to the vanilla default, over a file that has the model */
    fresh();
    assert_int_equal(opt_parse_file(&grp, 1, th_write_tmp("k2.txt", "model = ngp\n")), 0);
    char *a[] = {"--adam_eps", "1e-8", "--lrate_decay=250", "--lrate", "0.0005"};
    assert_int_equal(opt_parse_argv(&grp, 1, 5, a), 0);
    assert_int_equal(nerf_config_model_defaults(&cfg), 0);
    assert_true(cfg.adam_eps == 1e-8 && cfg.lrate_decay == 250 && cfg.lrate == 5e-4);
    assert_true(cfg.adam_beta2 == 0.99); /* not given */
    /* every shipped ngp config resolves to the values it states */
    const char *ngp_cfgs[] = {"configs/lego_400_ngp.txt", "configs/demo.txt", "configs/capture_ngp.txt",
                              "configs/llff_ngp.txt"};
    for (size_t i = 0; i < sizeof ngp_cfgs / sizeof ngp_cfgs[0]; i++) {
        fresh();
        if (opt_parse_file(&grp, 1, ngp_cfgs[i]) != 0) fail_msg("%s", cn_errmsg());
        NerfConfig before = cfg;
        assert_int_equal(nerf_config_model_defaults(&cfg), 0);
        assert_true(cfg.lrate == before.lrate && cfg.lrate_decay == before.lrate_decay);
        assert_true(cfg.adam_beta2 == before.adam_beta2 && cfg.adam_eps == before.adam_eps);
        assert_true(cfg.lrate == 1e-2 && cfg.adam_beta2 == 0.99 && cfg.adam_eps == 1e-15);
    }
}

/* --help shows the per-model defaults beside the default. */
static void test_help_says_per_model(void **state) {
    (void)state;
    fresh();
    char *buf = th_help_text(&grp, 1);
    const char *want[] = {"(default: 5e-4; ngp: 1e-2)", "(default: 250; ngp: 20)", "(default: 0.999; ngp: 0.99)",
                          "(default: 1e-8; ngp: 1e-15)"};
    for (size_t i = 0; i < sizeof want / sizeof want[0]; i++)
        if (!strstr(buf, want[i])) fail_msg("help lacks '%s'", want[i]);
    free(buf);
}

// ---------------------------------------------------------------------------
// config.txt

/* Every key formats the same in a and b. */
static void expect_same_config(const NerfConfig *a, const NerfConfig *b, const char *what) {
    for (const OptDef *d = nerf_config_defs; d->name; d++) {
        char x[OPT_STRLEN + 32], y[OPT_STRLEN + 32];
        opt_format(d, a, x, sizeof x);
        opt_format(d, b, y, sizeof y);
        if (strcmp(x, y)) fail_msg("%s: '%s' was '%s', reads '%s'", what, d->name, x, y);
    }
}

/* A resolved config written as config.txt reads back unchanged, every key given, so a
 * second resolution (a resumed run) changes nothing. */
static void test_config_txt_round_trip(void **state) {
    (void)state;
    char dir[1024];
    snprintf(dir, sizeof dir, "%s/rt_run", th_tmpdir());
    fresh();
    char *a[] = {"--model", "ngp", "--adam_beta2", "0.999", "--random_bkgd", "False"};
    assert_int_equal(opt_parse_argv(&grp, 1, 6, a), 0);
    assert_int_equal(nerf_config_model_defaults(&cfg), 0);
    assert_int_equal(ckpt_write_config(dir, &cfg), 0);
    NerfConfig back;
    assert_int_equal(ckpt_read_config(dir, &back), 0);
    expect_same_config(&cfg, &back, "round trip");
    OptGroup gb;
    nerf_config_group(&back, &gb);
    for (const OptDef *d = nerf_config_defs; d->name; d++)
        if (!opt_was_set(&gb, 1, d->name)) fail_msg("'%s' read from config.txt but not given", d->name);
    assert_int_equal(nerf_config_model_defaults(&back), 0);
    expect_same_config(&cfg, &back, "round trip, resolved again");
    assert_true(back.lrate == 1e-2 && back.adam_beta2 == 0.999);
}

/* config.txt as train wrote it before the per-model defaults, for `--model ngp` with no
 * lrate (nerf-pytorch's optimiser values): it holds every key (opt_print writes them all),
 * and it reads and resolves unchanged. */
static const char *old_ngp_txt =
    "# effective configuration (clnerf); read back with --config\n"
    "expname = old_ngp\nbasedir = ./logs/\ndatadir = /data/x\ndataset_type = klevr\n"
    "netdepth = 8\nnetwidth = 256\nnetdepth_fine = 8\nnetwidth_fine = 256\nskips = [4]\n"
    "N_rand = 4096\nlrate = 0.0005\nlrate_decay = 250\nlrate_schedule = exp\nlrate_warmup = 0\n"
    "chunk = 32768\nnetchunk = 65536\nno_batching = False\nno_reload = False\nft_path = \n"
    "N_iters = 200000\nadam_beta1 = 0.9\nadam_beta2 = 0.999\nadam_eps = 1e-08\nseed = 0\n"
    "N_samples = 64\nN_importance = 0\nperturb = 1\nuse_viewdirs = False\ni_embed = 0\nmultires = 10\n"
    "multires_views = 4\nraw_noise_std = 0\nrender_only = False\nrender_test = False\nrender_factor = 0\n"
    "precrop_iters = 0\nprecrop_frac = 0.5\ntestskip = 8\nshape = greek\nwhite_bkgd = False\n"
    "half_res = False\ndownscale = 1\nskip_missing = False\nfactor = 8\nno_ndc = False\nlindisp = False\n"
    "spherify = False\nllffhold = 8\nmodel = ngp\nunbounded = False\ntarget_sample_batch_size = 0\n"
    "random_bkgd = False\ncone_angle = -1\nn_levels = 8\nn_features_per_level = 4\ni_print = 100\n"
    "i_img = 500\ni_weights = 10000\ni_testset = 50000\ni_video = 50000\n";

static void test_old_config_txt_reads_unchanged(void **state) {
    (void)state;
    char dir[1024], path[1100];
    snprintf(dir, sizeof dir, "%s/old_ngp_run", th_tmpdir());
    assert_int_equal(cn_mkdirs(dir), 0);
    snprintf(path, sizeof path, "%s/%s", dir, CKPT_CONFIG);
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(old_ngp_txt, f);
    fclose(f);
    /* it holds every key of the table once, but for the keys added after it was written
     * (which then read as their defaults, printed back below) */
    static const char *added[] = {"render_samples", "pixel_offset", "render_early_stop_eps", "render_min_weight",
                                  "render_rounds_samples", NULL};
    int rows = 0;
    for (const OptDef *d = nerf_config_defs; d->name; d++, rows++) {
        char needle[128];
        snprintf(needle, sizeof needle, "\n%s = ", d->name);
        const char *hit = strstr(old_ngp_txt, needle);
        int is_added = 0;
        for (int a = 0; added[a]; a++) is_added |= !strcmp(added[a], d->name);
        if (!hit && !is_added) fail_msg("the old config.txt lacks '%s'", d->name);
        if (hit && is_added) fail_msg("'%s' is listed as added after the old config.txt, which holds it", d->name);
        if (hit && strstr(hit + 1, needle)) fail_msg("the old config.txt holds '%s' twice", d->name);
    }
    NerfConfig c;
    assert_int_equal(ckpt_read_config(dir, &c), 0);
    expect_vanilla(&c);
    assert_string_equal(c.model, "ngp");
    assert_int_equal(nerf_config_model_defaults(&c), 0); /* what --resume does next */
    expect_vanilla(&c);
    /* and prints back as it was */
    OptGroup g;
    nerf_config_group(&c, &g);
    char *buf = NULL;
    size_t n = 0;
    FILE *m = open_memstream(&buf, &n);
    fprintf(m, "# effective configuration (clnerf); read back with --config\n");
    opt_print(m, &g, 1);
    fclose(m);
    assert_int_equal(c.render_samples, 64);
    assert_true(c.render_early_stop_eps == 1e-3);
    assert_true(c.render_min_weight == 1e-3);
    assert_int_equal(c.render_rounds_samples, 32);
    /* pixel_offset: -2, the dataset's convention (as the run traced), never auto's pixel
     * centres for the fast mode; train writes the scene's value once it has loaded it */
    assert_int_equal(c.pixel_offset, -2);
    static const char *const lines[] = {"\nrender_samples = 64\n", "\npixel_offset = auto\n",
                                        "\nrender_early_stop_eps = 0.001\n",
                                        "\nrender_min_weight = 0.001\n",
                                        "\nrender_rounds_samples = 32\n"}; /* the added keys: out */
    for (int q = 0; q < 5; q++) {
        char *at = strstr(buf, lines[q]);
        assert_non_null(at);
        memmove(at + 1, at + strlen(lines[q]), strlen(at + strlen(lines[q])) + 1);
    }
    assert_string_equal(buf, old_ngp_txt);
    free(buf);
    /* an older one, before some keys: what it lacks is the run's value of before the key
     * (the table's default for the optimiser keys), not the fast mode's */
    f = fopen(path, "w");
    assert_non_null(f);
    fputs("expname = older\nmodel = ngp\n", f);
    fclose(f);
    assert_int_equal(ckpt_read_config(dir, &c), 0);
    assert_int_equal(nerf_config_model_defaults(&c), 0);
    expect_vanilla(&c);
    assert_int_equal(c.n_levels, 16);
    assert_int_equal(c.n_features_per_level, 2);
}

// ---------------------------------------------------------------------------
// end to end: clnerf train (the built-in synthetic scene, --iters 0: no step taken)

static char out[1 << 15];
#define run(...) th_run_clif(out, sizeof out, __VA_ARGS__)

static void expect_run(const char *r, const char *lrate, const char *decay, const char *beta2, const char *eps) {
    assert_string_equal(th_run_config(r, "lrate"), lrate);
    assert_string_equal(th_run_config(r, "lrate_decay"), decay);
    assert_string_equal(th_run_config(r, "adam_beta2"), beta2);
    assert_string_equal(th_run_config(r, "adam_eps"), eps);
    assert_string_equal(th_run_config(r, "adam_beta1"), "0.9");
}

static void test_cli(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    char r[800];
    snprintf(r, sizeof r, "%s/cli_ngp", t);
    assert_int_equal(run("train --model ngp --iters 0 --i_print 1000 --out %s", r), 0);
    expect_run(r, "0.01", "20", "0.99", "1e-15");
    snprintf(r, sizeof r, "%s/cli_nerf", t);
    assert_int_equal(run("train --iters 0 --i_print 1000 --N_samples 8 --out %s", r), 0);
    expect_run(r, "0.0005", "250", "0.999", "1e-08");
    /* given, equal to the vanilla defaults: on the command line, in the file */
    snprintf(r, sizeof r, "%s/cli_given", t);
    assert_int_equal(run("train --model ngp --lrate 5e-4 --adam_eps 1e-8 --iters 0 --i_print 1000 --out %s", r), 0);
    expect_run(r, "0.0005", "20", "0.99", "1e-08");
    snprintf(r, sizeof r, "%s/cli_file", t);
    const char *conf = th_write_tmp("cli.txt", "model = ngp\nlrate_decay = 250\nadam_beta2 = 0.999\n");
    assert_int_equal(run("train --config %s --iters 0 --i_print 1000 --out %s", conf, r), 0);
    expect_run(r, "0.01", "250", "0.999", "1e-15");
    /* --resume reads the run's config.txt: written again byte for byte */
    snprintf(r, sizeof r, "%s/cli_ngp", t);
    assert_int_equal(th_sh("cp '%s/config.txt' '%s/config.before'", r, r), 0);
    assert_int_equal(run("train --resume --out %s --iters 0", r), 0);
    assert_int_equal(th_sh("cmp '%s/config.txt' '%s/config.before'", r, r), 0);
    /* an ngp run from before the per-model defaults (nerf-pytorch's optimiser values in its
     * config.txt) resumes with them */
    assert_int_equal(th_sh("sed -i -e 's/^lrate = .*/lrate = 0.0005/' -e 's/^lrate_decay = .*/lrate_decay = 250/' "
                           "-e 's/^adam_beta2 = .*/adam_beta2 = 0.999/' -e 's/^adam_eps = .*/adam_eps = 1e-08/' "
                           "'%s/config.txt' && cp '%s/config.txt' '%s/config.before'", r, r, r), 0);
    assert_int_equal(run("train --resume --out %s --iters 0", r), 0);
    assert_int_equal(th_sh("cmp '%s/config.txt' '%s/config.before'", r, r), 0);
    expect_run(r, "0.0005", "250", "0.999", "1e-08");
    /* --help says which defaults are per model */
    assert_int_equal(run("train --help"), 0);
    assert_non_null(strstr(out, "(default: 5e-4; ngp: 1e-2)"));
    assert_non_null(strstr(out, "(default: 1e-8; ngp: 1e-15)"));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_given_flags),
        cmocka_unit_test(test_not_given_takes_model_default),
        cmocka_unit_test(test_given_keeps_value),
        cmocka_unit_test(test_help_says_per_model),
        cmocka_unit_test(test_config_txt_round_trip),
        cmocka_unit_test(test_old_config_txt_reads_unchanged),
        cmocka_unit_test(test_cli),
    };
    return cmocka_run_group_tests_name("model_defaults", tests, NULL, NULL);
}
