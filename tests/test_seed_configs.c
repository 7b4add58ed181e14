/* test_seed_configs.c - the seed report's four settings (configs/klevr_exp1..4.txt) and
 * nerf-pytorch's lego config (configs/blender_lego.txt) train unchanged, at their full
 * architecture and sample counts, on the real lego_400 scene and on a KLEVR scene at the
 * real KLEVR poses (../shared/data/klevr/metadata.json), then render and score a test
 * view. Only the size is shrunk (--downscale, --N_rand, --iters) so that it runs in
 * seconds; each run's effective config must keep the file's settings.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "util/util.h"

static char out[1 << 16];
static char klevr_dir[600];

#define run(...) th_run_clif(out, sizeof out, __VA_ARGS__)

/* The value of "key = value" in a config file, or "" (static buffer). */
static const char *config_value(const char *path, const char *key) {
    static char val[256];
    val[0] = 0;
    FILE *f = fopen(path, "r");
    if (!f) return val;
    char line[512];
    size_t kl = strlen(key);
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, key, kl) || line[kl] != ' ' || line[kl + 1] != '=') continue;
        snprintf(val, sizeof val, "%s", line + kl + 2 + (line[kl + 2] == ' '));
        val[strcspn(val, "\r\n")] = 0;
        break;
    }
    fclose(f);
    return val;
}

/* Rows of RUN/log.csv after its header whose loss (second field) is finite and positive. */
static int finite_log_rows(const char *run_dir) {
    char path[900];
    snprintf(path, sizeof path, "%s/log.csv", run_dir);
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    char line[512];
    int n = 0;
    if (!fgets(line, sizeof line, f)) { fclose(f); return -1; }
    while (fgets(line, sizeof line, f)) {
        long step;
        double loss;
        if (sscanf(line, "%ld,%lf", &step, &loss) == 2 && isfinite(loss) && loss > 0) n++;
    }
    fclose(f);
    return n;
}

static const char *configs[] = {"klevr_exp1", "klevr_exp2", "klevr_exp3", "klevr_exp4", "blender_lego"};
#define NCONFIGS 5

/* Trains config name on data (dataset_type type) for 2 steps, checks the effective
 * config against the file, renders and scores one test view. */
static void train_config(const char *name, const char *data, const char *type, const char *shrink) {
    char cfg[256], rundir[800], eff[900];
    snprintf(cfg, sizeof cfg, "configs/%s.txt", name);
    snprintf(rundir, sizeof rundir, "%s/%s_%s", th_tmpdir(), name, type);
    assert_int_equal(run("train --config %s --data %s --dataset_type %s --out %s --iters 2 --N_rand 32 "
                         "--half_res false %s --i_print 1 --seed 3",
                         cfg, data, type, rundir, shrink), 0);
    assert_int_equal(finite_log_rows(rundir), 2);
    snprintf(eff, sizeof eff, "%s/config.txt", rundir);
    const char *keys[] = {"N_samples", "N_importance", "skips", "white_bkgd", "raw_noise_std", "netdepth", "netwidth",
                          "use_viewdirs", "lrate_decay"};
    for (size_t k = 0; k < sizeof keys / sizeof keys[0]; k++) {
        char want[256];
        snprintf(want, sizeof want, "%s", config_value(cfg, keys[k]));
        if (!want[0]) continue; /* the file leaves it at its default */
        const char *got = config_value(eff, keys[k]);
        if (strcmp(got, want) && !(atof(got) == atof(want) && atof(want) != 0))
            fail_msg("%s on %s: %s = '%s' in the run's config, '%s' in %s", name, type, keys[k], got, want, cfg);
    }
    /* random_bkgd's default (auto) is the fast mode's: the vanilla model trains without,
     * on lego_400's RGBA images too, and its config.txt says so */
    assert_string_equal(config_value(eff, "random_bkgd"), "False");
    assert_int_equal(run("render --run %s --split test --every 1000", rundir), 0);
    assert_int_equal(run("eval --run %s --split test --every 1000 --lpips-net none", rundir), 0);
    assert_non_null(strstr(out, "PSNR"));
}

static void test_on_lego_400(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(lego, "nerf_synthetic/lego_400");
    for (int i = 0; i < NCONFIGS; i++) train_config(configs[i], lego, "blender", "--downscale 16");
}

static void test_on_klevr_poses(void **state) {
    (void)state;
    TH_SHARED_OR_SKIP(meta, "klevr/metadata.json");
    snprintf(klevr_dir, sizeof klevr_dir, "%s/klevr", th_tmpdir());
    assert_int_equal(run("synth --out %s --format klevr --cameras %s --size 24", klevr_dir, meta), 0);
    for (int i = 0; i < NCONFIGS; i++) train_config(configs[i], klevr_dir, "klevr", "");
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_on_lego_400),
        cmocka_unit_test(test_on_klevr_poses),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
