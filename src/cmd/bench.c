/* bench.c - `clnerf bench`: OpenBLAS and device limits, the MLP products, the
 * bandwidth-bound kernels, model rows from hooks, peak memory (src/bench/). */
#define _POSIX_C_SOURCE 200809L
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../bench/bench.h"
#include "../cl/clx.h"
#include "../cli/opt.h"
#include "../model/mlp.h"
#include "../util/util.h"
#include "cmd.h"

typedef struct {
    char device[OPT_STRLEN];
    char json[OPT_STRLEN];
    char only[OPT_STRLEN];
    int quick, reps, samples;
} BenchOpts;

static const OptDef bench_opts[] = {
    OPT_S(BenchOpts, device, "device", "auto", "OpenCL device: auto, cpu, gpu, accelerator, P:D, N, or part of a platform's name (Intel, PoCL) or a device's"),
    OPT_S(BenchOpts, json, "json", "", "also write every figure (value, unit, limit, ratio) and the device to this JSON file"),
    OPT_B(BenchOpts, quick, "quick", "false", "smaller shapes and 3 runs per figure (finishes within a minute)"),
    OPT_I(BenchOpts, reps, "reps", "0", 0, 64, "timed runs per figure, the median is reported (0: 5, quick: 3)"),
    OPT_I(BenchOpts, samples, "samples", "0", 0, 1 << 22, "samples per MLP product (0: 65536, quick: 8192)"),
    OPT_S(BenchOpts, only, "only", "", "run one group: copy, blas, mlp, ops, model, fast, memory (with the copy and blas limits)"),
    OPT_END,
};

static BenchOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"options", bench_opts, &g_o, g_given}};

void help_bench(FILE *f) {
    opt_help(f, "usage: clnerf bench [--device SPEC] [--json FILE] [--quick] [--only GROUP]\n"
                "Measures, after a warm-up, the median of several runs of: OpenBLAS sgemm (2048^3 and every MLP\n"
                "layer shape), the device copy kernel's bandwidth, the MLP forward / input-gradient / weight-gradient\n"
                "products per layer of the vanilla model against OpenBLAS on the same shape, the bandwidth-bound\n"
                "kernels against the copy kernel, the model rows (training step, render, fast mode) and the peak\n"
                "memory. Each figure is printed with the limit it is compared with and the ratio.\n"
                "OpenBLAS runs its native kernels: OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE are removed from the\n"
                "environment (the command re-executes itself without them). $CLNERF_MLP_OPTS sets the MLP tile sizes\n"
                "(bench/tune_mlp.sh sweeps them).",
             groups, 1);
}

/* OpenBLAS reads OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE when the library is loaded,
 * before main: run again without them. Returns only when nothing had to be done
 * or the exec failed (then the figures say which core OpenBLAS picked). */
static void reexec_without_openblas_env(int argc, char **argv) {
    if (!getenv("OPENBLAS_CORETYPE") && !getenv("OPENBLAS_L2_SIZE")) return;
    unsetenv("OPENBLAS_CORETYPE");
    unsetenv("OPENBLAS_L2_SIZE");
    char **args = cn_malloc(sizeof *args * ((size_t)argc + 3));
    args[0] = "clnerf";
    args[1] = "bench";
    for (int i = 0; i < argc; i++) args[i + 2] = argv[i];
    args[argc + 2] = NULL;
    fflush(NULL);
    execv("/proc/self/exe", args);
    fprintf(stderr, "clnerf: warning: bench could not re-execute itself without OPENBLAS_CORETYPE/OPENBLAS_L2_SIZE\n");
    free(args);
}

static const char *const known_groups[] = {"copy", "blas", "mlp", "ops", "model", "fast", "memory", "splat", NULL};

int cmd_bench(int argc, char **argv) {
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_bench);
    if (g_o.only[0]) {
        int ok = 0;
        for (int i = 0; known_groups[i]; i++) ok |= !strcmp(known_groups[i], g_o.only);
        if (!ok) {
            cn_err(CN_EINPUT, "--only '%s': expected copy, blas, mlp, ops, model, fast, memory or splat", g_o.only);
            cn_report();
            return CN_EINPUT;
        }
    }
    reexec_without_openblas_env(argc, argv);
    Clx c;
    int rc = clx_open(&c, g_o.device);
    if (rc) { cn_report(); return rc; }
    mlp_tune(&c); /* checks $CLNERF_MLP_OPTS before anything runs */
    Bench b = {.c = &c, .quick = g_o.quick, .only = g_o.only[0] ? g_o.only : NULL};
    b.reps = g_o.reps ? g_o.reps : (b.quick ? 3 : 5);
    b.N = g_o.samples ? g_o.samples : (b.quick ? 8192 : 65536);
    double t0 = cn_now();
    fprintf(stderr, "clnerf bench: %s, %d runs per figure\n", c.name, b.reps);
    bench_run(&b);
    fprintf(stderr, "clnerf bench: %d figures in %.1f s\n", b.nrows, cn_now() - t0);
    bench_print(&b, stdout);
    if (g_o.json[0] && (rc = bench_write_json(&b, g_o.json)) != 0) cn_report();
    else if (g_o.json[0]) printf("wrote %s\n", g_o.json);
    free(b.rows);
    mlp_release(&c);
    clx_close(&c);
    return rc;
}
