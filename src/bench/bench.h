/* bench.h - what `clnerf bench` runs: a table of rows, each a measured figure
 * (after a warm-up, the median of several runs) with its unit and the limit it is
 * compared with, measured in the same run (OpenBLAS sgemm on the same shape, the
 * device copy kernel's bandwidth, ...).
 *
 * Rows come from small functions listed in bench.c's table. Other parts of clnerf
 * add theirs by defining the weak hooks below (any .c file under src/ that defines
 * one is linked in and called; the rest are skipped). */
#ifndef CLNERF_BENCH_H
#define CLNERF_BENCH_H

#include "../cl/clx.h"

typedef struct BenchRow {
    char group[24];       /* "blas", "mlp", "ops", "model", "memory", ... */
    char name[80];        /* unique: "mlp 63->256 fwd" */
    char shape[96];       /* e.g. "N=65536 K=63 M=256", or a note on the inputs */
    double value;
    char unit[16];        /* "GFLOP/s", "GB/s", "rays/s", "MiB" */
    double limit;         /* the figure value is compared with (same unit) */
    char limit_name[48];  /* what the limit is: "OpenBLAS sgemm (same shape)" */
} BenchRow;

typedef struct Bench {
    Clx *c;
    int quick;            /* --quick: smaller shapes, fewer repeats (under 60 s) */
    int reps;             /* timed runs per figure (the median is kept) */
    int N;                /* samples per MLP product (65536; quick: 8192) */
    const char *only;     /* NULL or a group to run alone */
    int quiet;            /* no progress lines on stderr */
    BenchRow *rows;
    int nrows, cap;
    double copy_gbs;      /* the device copy kernel's bandwidth on 2 x 64 MiB (quick: 16 MiB) */
    double sgemm_peak;    /* OpenBLAS sgemm at 2048^3 (quick: 1024^3) */
} Bench;

/* Appends a row (ratio = value / limit). */
void bench_add(Bench *b, const char *group, const char *name, const char *shape, double value, const char *unit,
               double limit, const char *limit_name);
const BenchRow *bench_find(const Bench *b, const char *name);

/* Median seconds of b->reps runs of fn(arg) after one warm-up run; device work is
 * waited for (clFinish) inside each timed run. */
double bench_time(Bench *b, void (*fn)(void *arg), void *arg);
/* The same for two functions timed alternately (a, b, a, b, ...), so that both see
 * the same load; each run of b follows a pause of pause_ms (when a is OpenBLAS: its
 * threads spin for about 0.1 s after a call before they sleep). */
void bench_time_pair(Bench *b, void (*fa)(void *arg), void *a, void (*fb)(void *arg), void *bb, double *ta,
                     double *tb, int pause_ms);
/* Device buffer of n floats filled with seeded values in [lo, hi). */
cl_mem bench_random_buffer(Bench *b, size_t n, unsigned seed, float lo, float hi);

/* Runs every row function (or the group b->only) and the hooks. */
void bench_run(Bench *b);
void bench_print(const Bench *b, FILE *f);
/* Writes every row with its unit, limit and ratio, the device and the OpenBLAS
 * configuration; 0 or CN_ERUNTIME with a recorded error. */
int bench_write_json(const Bench *b, const char *path);

/* Row functions (bench_rows.c). */
void bench_rows_blas(Bench *b);    /* OpenBLAS sgemm 2048^3 (quick: 1024^3) */
void bench_rows_copy(Bench *b);    /* device copy kernel bandwidth vs host memcpy */
void bench_rows_mlp(Bench *b);     /* kernels/mlp.cl per layer shape x product, timed alternately with
                                      OpenBLAS sgemm on the same shape (whose rows go to group blas) */
void bench_rows_ops(Bench *b);     /* bandwidth-bound per-sample kernels vs the copy kernel moving as many bytes */
void bench_rows_memory(Bench *b);  /* peak resident memory of the process vs physical memory */

/* Hooks for the model rows (the vanilla training step, render rays/s, the fast
 * mode): weak, so bench runs whatever the binary defines. A hook adds rows with
 * bench_add (group "model"), compares each with a limit measured in the same run
 * (e.g. the MLP rows' FLOP rate, b->sgemm_peak), and honours b->quick. */
void bench_hook_train_step(Bench *b) __attribute__((weak));
void bench_hook_render(Bench *b) __attribute__((weak));
void bench_hook_fast_mode(Bench *b) __attribute__((weak));
void bench_hook_splat(Bench *b) __attribute__((weak)); /* src/bench/bench_splat.c: the splat rasterizer */

/* The MLP layer shapes of the vanilla model: k1 (+ k2 concatenated) -> M. */
typedef struct BenchLayer { const char *name; int k1, k2, M, relu, count; } BenchLayer; /* count: layers of this shape */
extern const BenchLayer bench_layers[];
extern const int bench_nlayers;

#endif
