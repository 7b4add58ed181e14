/* harness.c - see harness.h. */
#define _POSIX_C_SOURCE 200809L
#include "harness.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "cli/opt.h"
#include "util/util.h"

/* CLNERF_TEST_FILTER=pattern runs only the tests whose names match it (cmocka's
 * wildcards: * and ?), for rerunning one case of a binary. */
__attribute__((constructor)) static void th_filter(void) {
    const char *f = getenv("CLNERF_TEST_FILTER");
    if (f && *f) cmocka_set_test_filter(f);
}

static Clx g_cl;
static int g_cl_open;

static void close_cl(void) {
    /* Under Oclgrind, releasing at exit runs after Oclgrind has freed its own
     * per-thread state (writes to freed memory, an abort): leave it to the OS. */
    if (g_cl_open && !g_cl.is_oclgrind) clx_close(&g_cl);
}

Clx *th_cl(void) {
    if (!g_cl_open) {
        const char *spec = getenv("CLNERF_TEST_DEVICE");
        if (clx_open(&g_cl, spec ? spec : "auto") != 0) {
            cn_report();
            fail_msg("cannot open the OpenCL device under test");
        }
        g_cl_open = 1;
        atexit(close_cl);
    }
    return &g_cl;
}

int th_small(void) {
    const char *e = getenv("CLNERF_TEST_SMALL");
    if (e && e[0] == '1') return 1;
    return th_cl()->is_oclgrind;
}

int th_allclose_d(const char *what, const double *got, const double *ref, size_t n, double atol, double rtol) {
    size_t bad = 0, worst = 0;
    double worst_ratio = -1;
    for (size_t i = 0; i < n; i++) {
        double d = fabs(got[i] - ref[i]);
        double allowed = atol + rtol * fabs(ref[i]);
        double ratio = isfinite(d) ? d / (allowed > 0 ? allowed : 1e-300) : INFINITY;
        if (!(d <= allowed)) bad++;
        if (ratio > worst_ratio || !isfinite(got[i])) {
            worst_ratio = ratio;
            worst = i;
            if (!isfinite(got[i])) worst_ratio = INFINITY;
        }
    }
    if (n == 0) return 1;
    double d = fabs(got[worst] - ref[worst]);
    if (bad)
        print_error("%s: %zu of %zu elements differ; worst [%zu] got %.9g ref %.9g |d| %.3g allowed %.3g (atol %g rtol %g)\n",
                    what, bad, n, worst, got[worst], ref[worst], d, atol + rtol * fabs(ref[worst]), atol, rtol);
    else if (getenv("CLNERF_TEST_VERBOSE"))
        print_message("%s: %zu elements ok; worst [%zu] |d| %.3g (atol %g rtol %g)\n", what, n, worst, d, atol, rtol);
    return bad == 0;
}

int th_allclose(const char *what, const float *got, const float *ref, size_t n, double atol, double rtol) {
    double *g = cn_malloc(n * sizeof *g), *r = cn_malloc(n * sizeof *r);
    for (size_t i = 0; i < n; i++) { g[i] = got[i]; r[i] = ref[i]; }
    int ok = th_allclose_d(what, g, r, n, atol, rtol);
    free(g); free(r);
    return ok;
}

void th_fill_uniform(float *x, size_t n, uint32_t seed, float lo, float hi) {
    for (size_t i = 0; i < n; i++) x[i] = lo + (hi - lo) * cn_rng_uniform(seed, 77, (uint32_t)i);
}

int th_is_ci(void) {
    const char *e = getenv("CI");
    return e && !strcmp(e, "true");
}

const char *th_shared(const char *rel) {
    static char buf[4096];
    const char *root = getenv("CLNERF_SHARED");
    if (!root) root = "../shared";
    snprintf(buf, sizeof buf, "%s/data/%s", root, rel);
    if (access(buf, R_OK) == 0) return buf;
    return NULL;
}

int th_run_cli(const char *args, char *out, size_t outsz) {
    const char *bin = getenv("CLNERF_BIN");
    if (!bin) bin = "./clnerf";
    char cmd[8192];
    snprintf(cmd, sizeof cmd, "'%s' %s 2>&1", bin, args);
    FILE *p = popen(cmd, "r");
    if (!p) return -1;
    size_t n = 0;
    char tmp[4096];
    size_t got;
    while ((got = fread(tmp, 1, sizeof tmp, p)) > 0) {
        if (out && n + 1 < outsz) {
            size_t k = got < outsz - 1 - n ? got : outsz - 1 - n;
            memcpy(out + n, tmp, k);
            n += k;
        }
    }
    if (out && outsz) out[n] = 0;
    int st = pclose(p);
    if (getenv("CLNERF_TEST_VERBOSE") && out) print_message("$ clnerf %s\n%s", args, out);
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
}

int th_run_clif(char *out, size_t outsz, const char *fmt, ...) {
    char args[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(args, sizeof args, fmt, ap);
    va_end(ap);
    int rc = th_run_cli(args, out, outsz);
    if (rc && !getenv("CLNERF_TEST_VERBOSE")) print_message("clnerf %s\n%s\n", args, out ? out : "");
    return rc;
}

static char g_tmp[512];

static void rm_tmp(void) {
    if (g_tmp[0] && !getenv("CLNERF_KEEP_TMP")) {
        char cmd[600];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_tmp);
        if (system(cmd) != 0) { /* best effort */ }
    }
}

int th_sh(const char *fmt, ...) {
    char cmd[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    return system(cmd);
}

int th_same_checkpoint(const char *run1, const char *run2, long step) {
    return th_sh("cmp '%s/weights_%08ld.safetensors' '%s/weights_%08ld.safetensors' && "
                 "cmp '%s/optimizer_%08ld.safetensors' '%s/optimizer_%08ld.safetensors'",
                 run1, step, run2, step, run1, step, run2, step) == 0;
}

void th_next_second(void) {
    time_t t0 = time(NULL);
    while (time(NULL) == t0) usleep(20000);
}

const char *th_tmpdir(void) {
    if (!g_tmp[0]) {
        snprintf(g_tmp, sizeof g_tmp, "/tmp/clnerf-test-XXXXXX");
        if (!mkdtemp(g_tmp)) fail_msg("mkdtemp failed");
        atexit(rm_tmp);
    }
    return g_tmp;
}

const char *th_write_tmp(const char *name, const char *text) {
    static char path[1024];
    snprintf(path, sizeof path, "%s/%s", th_tmpdir(), name);
    FILE *f = fopen(path, "w");
    if (!f || fputs(text, f) < 0 || fclose(f)) fail_msg("%s: cannot write", path);
    return path;
}

char *th_help_text(struct OptGroup *g, int n) {
    char *buf = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&buf, &len);
    if (!f) fail_msg("open_memstream failed");
    opt_help(f, "usage: test", g, n);
    fclose(f);
    return buf;
}

const char *th_run_config(const char *runp, const char *key) {
    static char val[1024];
    char p[800], line[1024];
    snprintf(p, sizeof p, "%s/config.txt", runp);
    val[0] = 0;
    FILE *f = fopen(p, "r");
    if (!f) fail_msg("%s: cannot open", p);
    size_t kl = strlen(key);
    while (fgets(line, sizeof line, f))
        if (!strncmp(line, key, kl) && !strncmp(line + kl, " = ", 3)) {
            snprintf(val, sizeof val, "%s", line + kl + 3);
            val[strcspn(val, "\r\n")] = 0;
            break;
        }
    fclose(f);
    return val;
}

double th_json_psnr(const char *path) {
    json_error_t e;
    json_t *j = json_load_file(path, 0, &e);
    if (!j) fail_msg("%s: %s", path, e.text);
    double v = json_number_value(json_object_get(json_object_get(j, "mean"), "psnr"));
    json_decref(j);
    return v;
}

double th_eval_psnr(const char *runp) {
    char p[800];
    snprintf(p, sizeof p, "%s/eval.json", runp);
    return th_json_psnr(p);
}
