/* fuzz_config.c - libFuzzer target: a config file (nerf-pytorch "key = value")
 * through opt_parse_file on the training config table, then the cross-field
 * checks, then a round trip: the effective config that a run directory stores
 * (opt_print, as config.txt) must read back to the same value of every key. */
#include "fuzz_common.h"
#include "train/config.h"

static char fz_config_dir[1024];

/* Every key's formatted value equal in a and b; aborts naming the first that differs. */
static void fz_config_same(const NerfConfig *a, const NerfConfig *b) {
    char x[OPT_STRLEN + 64], y[OPT_STRLEN + 64];
    for (const OptDef *k = nerf_config_defs; k->name; k++) {
        opt_format(k, a, x, sizeof x);
        opt_format(k, b, y, sizeof y);
        /* a text holding both quote characters cannot be quoted (see opt_print) */
        int unquotable = k->type == OPT_STR && strchr(x, '"') && strchr(x, '\'');
        if (strcmp(x, y) != 0 && !unquotable) {
            fprintf(stderr, "fuzz: config round trip: '%s' = '%s' reads back as '%s'\n", k->name, x, y);
            abort();
        }
    }
}

static int fz_config_print(FILE *f, void *arg) {
    OptGroup g;
    nerf_config_group((NerfConfig *)arg, &g);
    opt_print(f, &g, 1);
    return 0;
}

static int fuzz_config(const uint8_t *d, size_t n) {
    char in[1100], back[1100];
    if (!fz_config_dir[0]) fz_subdir("config", fz_config_dir, sizeof fz_config_dir);
    snprintf(in, sizeof in, "%s/config.txt", fz_config_dir);
    snprintf(back, sizeof back, "%s/effective.txt", fz_config_dir);
    fz_write(in, d, n);
    static NerfConfig cfg, cfg2;
    OptGroup g, g2;
    nerf_config_defaults(&cfg);
    nerf_config_group(&cfg, &g);
    int rc = opt_parse_file(&g, 1, in);
    fz_note("config", rc);
    if (rc == 0) {
        (void)nerf_config_validate(&cfg, in);
        if (cn_write_atomic_fn(back, fz_config_print, &cfg) != 0) abort();
        nerf_config_defaults(&cfg2);
        nerf_config_group(&cfg2, &g2);
        if (opt_parse_file(&g2, 1, back) != 0) {
            fprintf(stderr, "fuzz: the printed effective config does not parse: %s\n", cn_errmsg());
            abort();
        }
        fz_config_same(&cfg, &cfg2);
    } else if (rc != CN_EINPUT || !cn_errmsg()[0]) {
        fprintf(stderr, "fuzz: opt_parse_file returned %d with message '%s'\n", rc, cn_errmsg());
        abort();
    }
    cn_errclear();
    return 0;
}

#ifndef FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);
int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { return fuzz_config(d, n); }
#endif
