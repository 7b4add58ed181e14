/* harness.h - shared test helpers: the OpenCL device under test, allclose with the
 * worst element printed, seeded inputs, shared data lookup, and running the CLI. */
#ifndef CLNERF_HARNESS_H
#define CLNERF_HARNESS_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "cl/clx.h"

/* The device under test: $CLNERF_TEST_DEVICE, default "auto" (under Oclgrind the
 * only platform is Oclgrind's). Opened once per process. */
Clx *th_cl(void);
/* True when running under Oclgrind (tests shrink their sizes: it is ~1000x slower). */
int th_small(void);

/* |got - ref| <= atol + rtol*|ref| for every element; prints the worst element
 * (index, got, ref, error, allowed) and the count of failures. Returns 1 when close. */
int th_allclose(const char *what, const float *got, const float *ref, size_t n, double atol, double rtol);
int th_allclose_d(const char *what, const double *got, const double *ref, size_t n, double atol, double rtol);

/* Seeded uniform values in [lo, hi). */
void th_fill_uniform(float *x, size_t n, uint32_t seed, float lo, float hi);

/* ../shared/data/<rel> if it exists (returns a static buffer), else NULL; under
 * CI (CI=true) a missing shared data dir is a test failure, otherwise callers skip. */
const char *th_shared(const char *rel);
#define TH_SHARED_OR_SKIP(var, rel)                                                   \
    const char *var = th_shared(rel);                                                 \
    do {                                                                              \
        if (!var) {                                                                   \
            if (th_is_ci()) fail_msg("../shared/data/%s is missing (required under CI)", rel); \
            print_message("SKIP: ../shared/data/%s not found\n", rel);                \
            skip();                                                                   \
        }                                                                             \
    } while (0)
int th_is_ci(void);

/* Runs the clnerf binary ($CLNERF_BIN, default ./clnerf) with a shell-quoted
 * argument string, capturing stdout+stderr into out (may be NULL). Returns the exit code. */
int th_run_cli(const char *args, char *out, size_t outsz);
/* th_run_cli with printf-style arguments; prints the command and its output when it
 * exits non-zero (or with $CLNERF_TEST_VERBOSE). */
int th_run_clif(char *out, size_t outsz, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* system() of a printf-formatted shell command; returns its exit status as system() does. */
int th_sh(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
/* 1 when two run directories' weights and optimizer files of `step` are equal byte for byte. */
int th_same_checkpoint(const char *run1, const char *run2, long step);
/* The value of `key` in RUN/config.txt ("" if absent; a static buffer); fails the test
 * when the file cannot be opened. */
const char *th_run_config(const char *runp, const char *key);
/* The mean PSNR of an eval JSON file (clnerf eval --json), and of RUN/eval.json (clnerf
 * eval --run); fail the test when unreadable. */
double th_json_psnr(const char *path);
double th_eval_psnr(const char *runp);
/* Sleeps until the wall clock's second changes: a file written before and one written
 * after must still be equal byte for byte when nothing in them depends on the time. */
void th_next_second(void);
/* A fresh temporary directory (removed at exit). */
const char *th_tmpdir(void);
/* Writes text to th_tmpdir()/name (failing the test if it cannot); returns the path
 * (a static buffer: the next call overwrites it). */
const char *th_write_tmp(const char *name, const char *text);
/* The --help text of option groups g[0..n) as clnerf prints it (malloc'd; free it). */
struct OptGroup;
char *th_help_text(struct OptGroup *g, int n);

#endif
