/* test_device_failures.c - device failures while resuming a run that holds a
 * checkpoint: a buffer beyond the device's largest allocation (a huge --netchunk /
 * --chunk / N_rand), an allocation, a launch (CL_OUT_OF_RESOURCES) and a kernel
 * build failing (CLNERF_FAULT, the test hook in src/cl/clx.c), a broken kernel in
 * CLNERF_KERNEL_DIR, a device that goes away mid-run (CLNERF_FAULT=device) and
 * --device specs that match nothing. Each must exit 1 (a bad --device: 2) with a
 * one-line error that says what to change, and leave the checkpoint byte-identical
 * and loadable (a resume at its step says "nothing to train" and exits 0).
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <jansson.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "harness.h"
#include "util/util.h"

#define SMALL "--netdepth 2 --netwidth 32 --netdepth_fine 2 --netwidth_fine 32 --skips [0] --multires 4 " \
              "--multires_views 2 --N_samples 16 --N_importance 16 --N_rand 256 --use_viewdirs true " \
              "--white_bkgd true --lrate 5e-3 --lrate_decay 100 --i_print 100 --i_weights 5"

static char out[1 << 17];
static char scene[600], run[600], kdir[600];

/* The run's checkpoint: checkpoint.json and the files it names, as bytes. */
typedef struct Snap {
    int n;
    char name[4][256];
    char *data[4];
    size_t len[4];
} Snap;

static void snap_take(Snap *s) {
    memset(s, 0, sizeof *s);
    char p[1000];
    snprintf(p, sizeof p, "%s/checkpoint.json", run);
    json_t *j = json_load_file(p, 0, NULL);
    assert_non_null(j);
    snprintf(s->name[s->n++], 256, "checkpoint.json");
    snprintf(s->name[s->n++], 256, "config.txt");
    const char *keys[2] = {"weights", "optimizer"};
    for (int k = 0; k < 2; k++) {
        const char *nm = json_string_value(json_object_get(json_object_get(json_object_get(j, "files"), keys[k]), "name"));
        assert_non_null(nm);
        snprintf(s->name[s->n++], 256, "%s", nm);
    }
    json_decref(j);
    for (int i = 0; i < s->n; i++) {
        snprintf(p, sizeof p, "%s/%s", run, s->name[i]);
        s->data[i] = cn_read_file(p, &s->len[i]);
        if (!s->data[i]) fail_msg("%s", cn_errmsg());
    }
}

static void snap_free(Snap *s) {
    for (int i = 0; i < s->n; i++) free(s->data[i]);
}

static Snap g_snap;

static int setup(void **state) {
    (void)state;
    const char *t = th_tmpdir();
    snprintf(scene, sizeof scene, "%s/scene", t);
    snprintf(run, sizeof run, "%s/run", t);
    snprintf(kdir, sizeof kdir, "%s/kernels", t);
    char args[4096];
    snprintf(args, sizeof args, "synth --out %s --format klevr --size 16 --views 12 --quiet", scene);
    if (th_run_cli(args, out, sizeof out) != 0) { print_error("synth: %s\n", out); return -1; }
    snprintf(args, sizeof args, "train --data %s --out %s --iters 10 " SMALL, scene, run);
    if (th_run_cli(args, out, sizeof out) != 0) { print_error("train: %s\n", out); return -1; }
    /* a kernel directory whose every kernel file has a syntax error */
    char cmd[2000];
    snprintf(cmd, sizeof cmd, "mkdir -p %s && cp kernels/*.cl kernels/common.clh %s/ && "
             "for f in %s/*.cl; do echo 'this is not OpenCL C;' >>$f; done", kdir, kdir, kdir);
    if (system(cmd) != 0) return -1;
    snap_take(&g_snap);
    return 0;
}

static int teardown(void **state) {
    (void)state;
    snap_free(&g_snap);
    return 0;
}

/* The checkpoint is byte-identical to the one set up, and a resume at its step
 * loads it and exits 0. */
static void check_kept(const char *what) {
    Snap now;
    memset(&now, 0, sizeof now);
    for (int i = 0; i < g_snap.n; i++) {
        char p[1000];
        snprintf(p, sizeof p, "%s/%s", run, g_snap.name[i]);
        size_t len;
        char *d = cn_read_file(p, &len);
        if (!d) fail_msg("%s: %s is gone after the failure: %s", what, g_snap.name[i], cn_errmsg());
        if (len != g_snap.len[i] || memcmp(d, g_snap.data[i], len) != 0) fail_msg("%s: %s changed", what, g_snap.name[i]);
        free(d);
    }
    char args[4096];
    snprintf(args, sizeof args, "train --data %s --out %s --resume --iters 10 " SMALL, scene, run);
    int rc = th_run_cli(args, out, sizeof out);
    if (rc != 0 || !strstr(out, "nothing to train")) fail_msg("%s: the checkpoint does not load (%d): %s", what, rc, out);
}

/* One failure: environment (NAME=VALUE or ""), extra train arguments, the exit code
 * and two fragments the error must contain. */
typedef struct Case {
    const char *name, *env, *args;
    int rc;
    const char *frag1, *frag2;
} Case;

static void run_case(const Case *c) {
    char args[8192], env[1000] = "";
    if (c->env[0] == '@') snprintf(env, sizeof env, "CLNERF_KERNEL_DIR=%s", kdir);
    else snprintf(env, sizeof env, "%s", c->env);
    /* th_run_cli puts the binary first: run it through env(1) to set the variable */
    const char *bin = getenv("CLNERF_BIN");
    char binq[700];
    snprintf(binq, sizeof binq, "%s", bin ? bin : "./clnerf");
    setenv("CLNERF_BIN", "env", 1);
    snprintf(args, sizeof args, "%s timeout 120 '%s' train --data %s --out %s --resume --iters 20 " SMALL " %s", env, binq, scene,
             run, c->args);
    int rc = th_run_cli(args, out, sizeof out);
    setenv("CLNERF_BIN", binq, 1);
    if (rc != c->rc) fail_msg("%s: exit %d, expected %d: %s", c->name, rc, c->rc, out);
    if (!strstr(out, c->frag1) || !strstr(out, c->frag2))
        fail_msg("%s: the error does not say '%s' ... '%s': %s", c->name, c->frag1, c->frag2, out);
    const char *e = strstr(out, "clnerf: error: ");
    if (!e) fail_msg("%s: no 'clnerf: error:' line: %s", c->name, out);
    const char *nl = strchr(e, '\n');
    print_message("%-22s exit %d: %.*s\n", c->name, rc, (int)(nl ? nl - e : (long)strlen(e)) > 220 ? 220 : (int)(nl ? nl - e : (long)strlen(e)), e);
    check_kept(c->name);
}

static const Case cases[] = {
    {"beyond max alloc", "", "--N_rand 16777216 --netchunk 268435456 --chunk 268435456", 1,
     "exceeds the device's largest allocation", "smaller --chunk/--netchunk"},
    {"alloc fails", "CLNERF_FAULT=alloc:6", "", 1, "CL_MEM_OBJECT_ALLOCATION_FAILURE", "smaller --chunk/--netchunk"},
    {"launch out of res.", "CLNERF_FAULT=launch:40", "", 1, "CL_OUT_OF_RESOURCES", "smaller --chunk/--netchunk"},
    {"build fails", "CLNERF_FAULT=build:2", "", 1, "CL_BUILD_PROGRAM_FAILURE", "another --device"},
    {"broken kernel dir", "@", "", 1, "CLNERF_KERNEL_DIR", "unset CLNERF_KERNEL_DIR"},
    {"device goes away", "CLNERF_FAULT=device:100", "", 1, "CL_DEVICE_NOT_AVAILABLE", "another --device"},
    {"work-group too big", "CLNERF_FAULT=wgsize:1", "", 1, "(CL_KERNEL_WORK_GROUP_SIZE)", "another --device"},
    {"device's groups small", "CLNERF_FAULT=maxwg", "", 2, "cannot run clnerf's kernels", "CL_DEVICE_MAX_WORK_GROUP_SIZE"},
    {"no such device name", "", "--device no-such-gpu-xyz", 2, "no such OpenCL device", "clnerf devices"},
    {"no such P:D", "", "--device 9:9", 2, "no such OpenCL device", "P:D"},
    {"no such index", "", "--device 99", 2, "no such OpenCL device", "'99'"},
};

static void test_failures_keep_checkpoint(void **state) {
    (void)state;
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) run_case(&cases[i]);
}

/* The hook is inert unless set: an unknown kind changes nothing. */
static void test_fault_hook_inert(void **state) {
    (void)state;
    Case c = {"unknown fault kind", "CLNERF_FAULT=nothing", "--iters 10", 0, "nothing to train", "step 10"};
    char args[8192];
    const char *bin = getenv("CLNERF_BIN");
    char binq[700];
    snprintf(binq, sizeof binq, "%s", bin ? bin : "./clnerf");
    setenv("CLNERF_BIN", "env", 1);
    snprintf(args, sizeof args, "%s timeout 120 '%s' train --data %s --out %s --resume " SMALL " %s", c.env, binq, scene, run,
             c.args);
    int rc = th_run_cli(args, out, sizeof out);
    setenv("CLNERF_BIN", binq, 1);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, c.frag1));
}

/* render fails the same way on a launch failure, and leaves the run alone */
static void test_render_launch_failure(void **state) {
    (void)state;
    char args[8192];
    const char *bin = getenv("CLNERF_BIN");
    char binq[700];
    snprintf(binq, sizeof binq, "%s", bin ? bin : "./clnerf");
    setenv("CLNERF_BIN", "env", 1);
    snprintf(args, sizeof args, "CLNERF_FAULT=launch:3 timeout 120 '%s' render --run %s --split test --every 100 --out %s/renders",
             binq, run, th_tmpdir());
    int rc = th_run_cli(args, out, sizeof out);
    setenv("CLNERF_BIN", binq, 1);
    if (rc != 1 || !strstr(out, "CL_OUT_OF_RESOURCES")) fail_msg("render: exit %d: %s", rc, out);
    check_kept("render launch failure");
}

static int ci_has(const char *hay, const char *w) {
    for (size_t n = strlen(w); *hay; hay++)
        if (!strncasecmp(hay, w, n)) return 1;
    return 0;
}

/* --device by a platform's name: the first word of each platform's name in `clnerf
 * devices` (letters only: "Intel(R) OpenCL" -> "Intel") picks that platform's first
 * device, unless an earlier platform's name or version holds the word too. */
static void test_device_by_platform_name(void **state) {
    (void)state;
    static char list[1 << 14];
    assert_int_equal(th_run_cli("devices", list, sizeof list), 0);
    char names[16][256];
    int np = 0;
    for (const char *l = list; l && *l && np < 16; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
        unsigned p;
        int at = 0;
        if (sscanf(l, "platform %u: %n", &p, &at) != 1 || !at || p != (unsigned)np) continue;
        const char *nl = strchr(l, '\n');
        int len = nl ? (int)(nl - l) : (int)strlen(l);
        snprintf(names[np++], sizeof names[0], "%.*s", len, l);
    }
    assert_true(np >= 1);
    for (int p = 0; p < np; p++) {
        const char *n = strchr(names[p], ':') + 2;
        char word[64];
        int k = 0;
        while (k < 63 && ((n[k] >= 'A' && n[k] <= 'Z') || (n[k] >= 'a' && n[k] <= 'z'))) { word[k] = n[k]; k++; }
        word[k] = 0;
        if (k < 3) continue;
        int earlier = 0;
        for (int q = 0; q < p; q++) earlier |= ci_has(names[q], word);
        if (earlier) continue;
        char args[128], want[160];
        snprintf(args, sizeof args, "devices --device %s", word);
        assert_int_equal(th_run_cli(args, out, sizeof out), 0);
        snprintf(want, sizeof want, "default choice for --device %s: %d:0 ", word, p);
        if (!strstr(out, want)) fail_msg("--device %s does not pick platform %d (%s): %s", word, p, names[p], out);
        print_message("--device %-10s -> %s", word, strstr(out, want));
    }
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_failures_keep_checkpoint),
        cmocka_unit_test(test_fault_hook_inert),
        cmocka_unit_test(test_render_launch_failure),
        cmocka_unit_test(test_device_by_platform_name),
    };
    return cmocka_run_group_tests_name("device_failures", tests, setup, teardown);
}
