/* test_mpi.c - `mpirun --oversubscribe -n 2 clnerf ...` (issue 17): data-parallel
 * training equals the single-rank run (losses to 1e-5 relative over 50 steps; the
 * weights are reported when bit-identical too), two 2-rank runs are bit-identical, a
 * distributed render writes the same files as one rank, a distributed eval (renders and
 * scores shared) writes the same eval.json, --json and --csv as one rank, a rank killed with SIGKILL
 * ends the job within 30 s with the last checkpoint intact and --resume continues it
 * (to the single-rank run's weights), a rank that stops answering (SIGSTOP) ends the job
 * through the watchdog, and ranks with different configs stop at start
 * with exit 2 (but with CLNERF_MPI_APPS=1 the MPMD contexts are separate jobs); two 2-rank
 * fast-mode runs are bit-identical; across two hosts simulated as
 * network namespaces (bench/mpi_netns.sh, root only) the run equals the plain 2-rank run bit
 * for bit and its traffic crosses the veth. Tiny model on the built-in 64 px scene. Under CI
 * (CI=true) a missing mpirun or ip netns is a failure; elsewhere the tests skip saying so.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "eval/lpips.h"
#include "harness.h"
#include "ref/metrics_ref.h"
#include "util/util.h"

/* 128 rays a step in 2 chunks of 64 (netchunk 2048 / 32 samples per ray): one per rank */
#define TINY "--N_rand 128 --N_samples 16 --N_importance 16 --netchunk 2048 --netwidth 32 --netdepth 4 " \
             "--skips [2] --netdepth_fine 4 --netwidth_fine 32 --multires 6 --multires_views 2 --i_print 10 --seed 7"
#define STEPS 50

static char out[1 << 16];
static char mpirun[1024]; /* "mpirun --oversubscribe [--allow-run-as-root] -n 2 'BIN'" or "" */
static char mpirun5[1024]; /* the same with a 5 s watchdog */
static const char *bin;

static int setup(void **state) {
    (void)state;
    bin = getenv("CLNERF_BIN");
    if (!bin) bin = "./clnerf";
    if (th_sh("command -v mpirun >/dev/null 2>&1") != 0) return 0;
    /* ASan builds: Open MPI's start-up allocations are not this program's leaks */
    snprintf(mpirun, sizeof mpirun, "ASAN_OPTIONS=${ASAN_OPTIONS:-}:detect_leaks=0 CLNERF_MPI_TIMEOUT=20 "
             "mpirun --oversubscribe%s -n 2 '%s'", getuid() == 0 ? " --allow-run-as-root" : "", bin);
    snprintf(mpirun5, sizeof mpirun5, "ASAN_OPTIONS=${ASAN_OPTIONS:-}:detect_leaks=0 CLNERF_MPI_TIMEOUT=5 "
             "mpirun --oversubscribe%s -n 2 '%s'", getuid() == 0 ? " --allow-run-as-root" : "", bin);
    return 0;
}

#define NEED_MPIRUN()                                                                       \
    do {                                                                                    \
        if (!mpirun[0]) {                                                                   \
            if (th_is_ci()) fail_msg("mpirun is missing (required under CI: apt-get install openmpi-bin)"); \
            print_message("SKIP: mpirun not found (apt-get install openmpi-bin libopenmpi-dev)\n"); \
            skip();                                                                         \
        }                                                                                   \
    } while (0)

/* Runs a shell command, output into `out`; returns its exit code. */
static int sh_out(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static int sh_out(const char *fmt, ...) {
    char cmd[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    char full[8300];
    snprintf(full, sizeof full, "(%s) 2>&1", cmd);
    FILE *p = popen(full, "r");
    if (!p) return -1;
    size_t n = fread(out, 1, sizeof out - 1, p);
    out[n] = 0;
    int st = pclose(p);
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
}

/* The losses of RUN/log.csv (step,loss,...), n of them expected. */
static int read_losses(const char *run, double *loss, int n) {
    char path[1024], line[256];
    snprintf(path, sizeof path, "%s/log.csv", run);
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    int k = 0;
    while (fgets(line, sizeof line, f)) {
        long st;
        double l;
        if (sscanf(line, "%ld,%lf", &st, &l) == 2 && st == k + 1 && k < n) loss[k++] = l;
    }
    fclose(f);
    return k;
}

static char run1[700], run2[700], run2b[700];

static void train_runs(void) {
    static int done = 0;
    if (done) return;
    done = 1;
    const char *t = th_tmpdir();
    snprintf(run1, sizeof run1, "%s/one", t);
    snprintf(run2, sizeof run2, "%s/two", t);
    snprintf(run2b, sizeof run2b, "%s/two_again", t);
    double t0 = cn_now();
    int rc = th_run_clif(out, sizeof out, "train --out %s --iters %d " TINY, run1, STEPS);
    assert_int_equal(rc, 0);
    double t1 = cn_now();
    rc = sh_out("%s train --out %s --iters %d " TINY, mpirun, run2, STEPS);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "data parallel: 2 ranks"));
    double t2 = cn_now();
    rc = sh_out("%s train --out %s --iters %d " TINY, mpirun, run2b, STEPS);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    print_message("%d steps: 1 rank %.1f s, 2 ranks %.1f s (with start-up)\n", STEPS, t1 - t0, t2 - t1);
}

static void test_train_equals_one_rank(void **state) {
    (void)state;
    NEED_MPIRUN();
    train_runs();
    double a[STEPS], b[STEPS], worst = 0;
    assert_int_equal(read_losses(run1, a, STEPS), STEPS);
    assert_int_equal(read_losses(run2, b, STEPS), STEPS);
    for (int i = 0; i < STEPS; i++) {
        double rel = fabs(a[i] - b[i]) / fabs(a[i]);
        if (rel > worst) worst = rel;
        if (rel > 1e-5) fail_msg("step %d: 1 rank loss %.9g, 2 ranks %.9g (relative %.3g > 1e-5)", i + 1, a[i], b[i], rel);
    }
    int same = th_sh("cmp -s '%s/weights_%08d.safetensors' '%s/weights_%08d.safetensors'", run1, STEPS, run2, STEPS) == 0;
    print_message("losses within %.3g relative over %d steps; weights %s\n", worst, STEPS,
                  same ? "bit-identical" : "differ in the last bits");
    /* rank 0 alone wrote the run: one log line per step */
    assert_int_equal(th_sh("test $(grep -c '^[0-9]' '%s/log.csv') -eq %d", run2, STEPS), 0);
}

static void test_run_to_run_bit_identical(void **state) {
    (void)state;
    NEED_MPIRUN();
    train_runs();
    assert_int_equal(th_sh("cmp '%s/weights_%08d.safetensors' '%s/weights_%08d.safetensors'", run2, STEPS, run2b, STEPS), 0);
    assert_int_equal(th_sh("cmp '%s/optimizer_%08d.safetensors' '%s/optimizer_%08d.safetensors'", run2, STEPS, run2b, STEPS), 0);
    /* the logs too, but for the seconds column */
    char pa[1024], pb[1024];
    snprintf(pa, sizeof pa, "%s/log.csv", run2);
    snprintf(pb, sizeof pb, "%s/log.csv", run2b);
    size_t la, lb;
    char *A = cn_read_file(pa, &la), *B = cn_read_file(pb, &lb);
    assert_non_null(A);
    assert_non_null(B);
    char *sa, *sb, *x = strtok_r(A, "\n", &sa), *y = strtok_r(B, "\n", &sb);
    int lines = 0;
    for (; x && y; x = strtok_r(NULL, "\n", &sa), y = strtok_r(NULL, "\n", &sb), lines++) {
        char *ca = strrchr(x, ','), *cb = strrchr(y, ',');
        if (ca) *ca = 0;
        if (cb) *cb = 0;
        if (strcmp(x, y)) fail_msg("log.csv line %d: '%s' vs '%s'", lines + 1, x, y);
    }
    assert_true(!x && !y);
    assert_int_equal(lines, STEPS + 1);
    free(A);
    free(B);
}

static void test_render_equals_one_rank(void **state) {
    (void)state;
    NEED_MPIRUN();
    train_runs();
    const char *t = th_tmpdir();
    int rc = th_run_clif(out, sizeof out, "render --run %s --every 4 --out %s/r1", run1, t);
    assert_int_equal(rc, 0);
    rc = sh_out("%s render --run %s --every 4 --out %s/r2", mpirun, run1, t);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "5 views rendered by 2 ranks"));
    assert_int_equal(th_sh("test $(ls '%s/r1' | wc -l) -eq 25 && diff -r '%s/r1' '%s/r2'", t, t, t), 0);
    /* a camera path: frames shared too, camera_path.json from rank 0 */
    rc = th_run_clif(out, sizeof out, "render --run %s --path orbit --frames 3 --out %s/p1", run1, t);
    assert_int_equal(rc, 0);
    rc = sh_out("%s render --run %s --path orbit --frames 3 --out %s/p2", mpirun, run1, t);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    assert_int_equal(th_sh("diff -r -x video.mp4 '%s/p1' '%s/p2'", t, t), 0);
}

/* eval under mpirun: the renders and the scoring (PSNR, SSIM, LPIPS per view) shared over
 * the ranks, rank 0 gathering the scores in view order: RUN/eval.json, --json and --csv
 * equal one rank's byte for byte. 5 test views (every 4th of 20): 3 and 2 per rank. LPIPS with
 * random AlexNet weights where ../shared/data/lpips is present (else PSNR and SSIM). */
static void test_eval_equals_one_rank(void **state) {
    (void)state;
    NEED_MPIRUN();
    train_runs();
    const char *t = th_tmpdir();
    char w[800] = "", lp[900] = "";
    const char *lin = th_shared("lpips/alex_lin.txt");
    if (lin) {
        snprintf(w, sizeof w, "%s/alex.safetensors", t);
        if (ref_lpips_write_random(w, LPIPS_ALEX, 99, lin)) fail_msg("cannot write %s", w);
        snprintf(lp, sizeof lp, "--lpips-weights '%s'", w);
    } else {
        print_message("note: ../shared/data/lpips missing: PSNR and SSIM only\n");
    }
    /* two ranks render (shared: tested above) and score a copy of the run; then one rank
     * scores the same renders in the same directory (eval.json names it) */
    assert_int_equal(th_sh("cp -r '%s' '%s/ev'", run1, t), 0);
    int rc = sh_out("%s eval --run %s/ev --every 4 --quiet %s", mpirun, t, lp);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "5 views rendered by 2 ranks"));
    assert_non_null(strstr(out, "5 views scored by 2 ranks"));
    assert_int_equal(th_sh("mv '%s/ev/eval.json' '%s/ev2.json'", t, t), 0);
    rc = th_run_clif(out, sizeof out, "eval --run %s/ev --every 4 --quiet %s", t, lp);
    assert_int_equal(rc, 0);
    if (lin && th_sh("grep -q '\"lpips\": 0\\.' '%s/ev2.json'", t) != 0) fail_msg("LPIPS was not scored in %s/ev2.json", t);
    assert_int_equal(th_sh("cmp '%s/ev/eval.json' '%s/ev2.json'", t, t), 0);
    /* --pred/--gt: the same renders scored with --json and --csv */
    char data[1024] = "";
    char cfg[800];
    snprintf(cfg, sizeof cfg, "%s/config.txt", run1);
    size_t len;
    char *text = cn_read_file(cfg, &len);
    assert_non_null(text);
    const char *d = strstr(text, "datadir = ");
    assert_non_null(d);
    assert_int_equal(sscanf(d, "datadir = %1023[^\n]", data), 1);
    free(text);
    rc = th_run_clif(out, sizeof out, "eval --pred %s/ev/render_test --gt %s --every 4 --quiet --json %s/s1.json --csv %s/s1.csv %s",
                     t, data, t, t, lp);
    assert_int_equal(rc, 0);
    rc = sh_out("%s eval --pred %s/ev/render_test --gt %s --every 4 --quiet --json %s/s2.json --csv %s/s2.csv %s", mpirun, t,
                data, t, t, lp);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "5 views scored by 2 ranks"));
    assert_int_equal(th_sh("cmp '%s/s1.json' '%s/s2.json' && cmp '%s/s1.csv' '%s/s2.csv'", t, t, t, t), 0);
}

/* A 2-rank training in the background; once a checkpoint past step 0 exists, rank 1 gets
 * `sig`; returns the job's exit code and the milliseconds from the signal to its end. */
static void signal_rank1(const char *launcher, const char *run, const char *sig, int *jrc, int *ms) {
    char script[800];
    snprintf(script, sizeof script, "%s.sh", run);
    FILE *f = fopen(script, "w");
    assert_non_null(f);
    /* prints the milliseconds from the signal to the end of mpirun and its exit code */
    fprintf(f, "%s train --out '%s' --iters 100000 --i_weights 3 " TINY " > '%s.log' 2>&1 &\n"
               "MP=$!\n"
               "for i in $(seq 1 600); do grep -q '\"step\": [1-9]' '%s/checkpoint.json' 2>/dev/null && break; sleep 0.1; done\n"
               /* mpirun's children (no pgrep: procps may be absent), the one with rank 1 */
               "R1=; for d in /proc/[0-9]*; do grep -qx \"PPid:[[:space:]]*$MP\" $d/status 2>/dev/null && "
               "grep -qz '^OMPI_COMM_WORLD_RANK=1$' $d/environ 2>/dev/null && R1=${d#/proc/}; done\n"
               "[ -n \"$R1\" ] || { echo 'rank 1 not found'; kill $MP; exit 3; }\n"
               "t0=$(date +%%s%%N); kill -%s $R1; wait $MP; rc=$?; t1=$(date +%%s%%N); kill -9 $R1 2>/dev/null\n"
               "echo \"ended rc $rc after $(( (t1 - t0) / 1000000 )) ms\"\n",
            launcher, run, run, run, sig);
    fclose(f);
    int rc = sh_out("timeout 120 bash '%s'", script);
    print_message("%s", out);
    assert_int_equal(rc, 0);
    const char *e = strstr(out, "ended rc ");
    assert_non_null(e);
    assert_int_equal(sscanf(e, "ended rc %d after %d ms", jrc, ms), 2);
}

static void test_rank_killed(void **state) {
    (void)state;
    NEED_MPIRUN();
    train_runs();
    const char *t = th_tmpdir();
    char run[700];
    snprintf(run, sizeof run, "%s/killed", t);
    int jrc = -1, ms = -1, rc;
    signal_rank1(mpirun, run, "KILL", &jrc, &ms);
    assert_true(jrc != 0);
    if (ms > 30000) fail_msg("the job took %d ms after the kill to stop (limit 30 s)", ms);
    assert_int_equal(th_sh("grep -q 'exited on signal 9' '%s.log'", run), 0); /* a clear message from mpirun */
    /* the checkpoint is intact: --resume with the same 2 ranks continues to step 50, and
     * lands on the uninterrupted single-rank run's weights */
    rc = sh_out("%s train --out '%s' --resume --iters %d", mpirun, run, STEPS);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "resumed"));
    double a[STEPS], b[STEPS];
    assert_int_equal(read_losses(run1, a, STEPS), STEPS);
    assert_int_equal(read_losses(run, b, STEPS), STEPS);
    for (int i = 0; i < STEPS; i++)
        if (fabs(a[i] - b[i]) > 1e-5 * fabs(a[i])) fail_msg("step %d after the resume: %.9g vs %.9g", i + 1, b[i], a[i]);
}

/* The fast mode: each rank trains its share of the rays with budget/K samples, so the
 * run differs from one rank's (other random jitter per ray, other rays left out), but two
 * 2-rank runs are bit-identical and the loss is the mean over all the rays trained. */
static void test_ngp_run_to_run(void **state) {
    (void)state;
    NEED_MPIRUN();
    const char *t = th_tmpdir();
    for (int i = 0; i < 2; i++) {
        int rc = sh_out("%s train --model ngp --out %s/ngp%d --iters 4 --N_rand 256 --i_print 100 --seed 3", mpirun, t, i);
        if (rc) print_message("%s\n", out);
        assert_int_equal(rc, 0);
        const char *b = strstr(out, "data parallel: 2 ranks, ");
        assert_non_null(b);
        print_message("%.*s\n", (int)(strchr(b, '\n') ? strchr(b, '\n') - b : 80), b);
    }
    assert_int_equal(th_sh("cmp '%s/ngp0/weights_00000004.safetensors' '%s/ngp1/weights_00000004.safetensors'", t, t), 0);
    assert_int_equal(th_sh("cmp '%s/ngp0/optimizer_00000004.safetensors' '%s/ngp1/optimizer_00000004.safetensors'", t, t), 0);
    double a[4], b[4];
    char r0[800], r1[800];
    snprintf(r0, sizeof r0, "%s/ngp0", t);
    snprintf(r1, sizeof r1, "%s/ngp1", t);
    assert_int_equal(read_losses(r0, a, 4), 4);
    assert_int_equal(read_losses(r1, b, 4), 4);
    for (int i = 0; i < 4; i++) {
        assert_true(a[i] == b[i]);
        assert_true(a[i] > 0 && a[i] < 1);
    }
}

/* A rank that stops answering (SIGSTOP: a frozen host or a lost connection, which mpirun
 * does not see) ends the job through the watchdog (CLNERF_MPI_TIMEOUT=5 here) with a
 * clear message; the checkpoint stays usable. */
static void test_rank_hung(void **state) {
    (void)state;
    NEED_MPIRUN();
    train_runs();
    char run[700];
    snprintf(run, sizeof run, "%s/hung", th_tmpdir());
    int jrc = -1, ms = -1;
    signal_rank1(mpirun5, run, "STOP", &jrc, &ms);
    assert_int_equal(jrc, 1);
    if (ms > 30000) fail_msg("the job took %d ms after rank 1 stopped answering to end (limit 30 s)", ms);
    assert_int_equal(th_sh("grep -q 'rank 0 of 2: no answer from the other ranks for 5 s' '%s.log'", run), 0);
    int rc = sh_out("%s train --out '%s' --resume --iters 12", mpirun, run);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    assert_non_null(strstr(out, "resumed"));
}

static void test_mismatched_config(void **state) {
    (void)state;
    NEED_MPIRUN();
    const char *t = th_tmpdir();
    /* MPMD: rank 1 gets another N_rand */
    char one[1200];
    snprintf(one, sizeof one, "%s", mpirun);
    char *n2 = strstr(one, " -n 2 ");
    assert_non_null(n2);
    memcpy(n2, " -n 1 ", 6);
    int rc = sh_out("%s train --out %s/mm --iters 2 " TINY " : -n 1 '%s' train --out %s/mm --iters 2 " TINY " --N_rand 64",
                    one, t, bin, t);
    assert_int_equal(rc, 2);
    assert_non_null(strstr(out, "the effective config of rank 1 differs from rank 0's"));
}

/* CLNERF_MPI_APPS=1: each MPMD context of one mpirun is a job of its own (bench/klevr_table.sh
 * RANKS=K: four trainings side by side), so contexts with different configs both train
 * (without it that is the mismatch above, exit 2), and a 1-rank context equals a plain run. */
static void test_mpmd_apps(void **state) {
    (void)state;
    NEED_MPIRUN();
    train_runs();
    const char *t = th_tmpdir();
    char one[1200];
    snprintf(one, sizeof one, "%s", mpirun);
    char *n2 = strstr(one, " -n 2 ");
    assert_non_null(n2);
    memcpy(n2, " -n 1 ", 6);
    int rc = sh_out("CLNERF_MPI_APPS=1 %s train --out %s/app_a --iters 3 " TINY " : -n 1 -x CLNERF_MPI_APPS=1 '%s' train --out "
                "%s/app_b --iters 3 " TINY " --N_rand 64", one, t, bin, t);
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    assert_null(strstr(out, "differs from rank 0's"));
    assert_int_equal(th_sh("test -f '%s/app_a/weights_00000003.safetensors' && test -f '%s/app_b/weights_00000003.safetensors'",
                           t, t), 0);
    /* context a alone is the 1-rank run: its first 3 losses are run1's */
    double a[3], b[3];
    char ra[800];
    snprintf(ra, sizeof ra, "%s/app_a", t);
    assert_int_equal(read_losses(run1, a, 3), 3);
    assert_int_equal(read_losses(ra, b, 3), 3);
    for (int i = 0; i < 3; i++)
        if (a[i] != b[i]) fail_msg("step %d: context a's loss %.9g, the 1-rank run's %.9g", i + 1, b[i], a[i]);
}

/* Two hosts simulated as network namespaces (bench/mpi_netns.sh: a veth pair, mpirun and
 * rank 0 in one namespace, rank 1's daemon started in the other through a launcher script
 * in the place of ssh, Open MPI's TCP transport held to the veth's subnet): the 2-rank run
 * equals the same run without namespaces bit for bit, and the veth carried at least the
 * bytes rank 0 counts per step x steps. Needs root and `ip netns` (skipped otherwise;
 * required under CI). */
static void test_netns_two_hosts(void **state) {
    (void)state;
    NEED_MPIRUN();
    if (th_sh("test -f bench/mpi_netns.sh") != 0) fail_msg("bench/mpi_netns.sh not found (run from the repository root)");
    const char *why = getuid() != 0 ? "not root (ip netns needs root)"
                      : th_sh("command -v ip >/dev/null 2>&1") != 0 ? "the ip command is missing (iproute2)" : NULL;
    if (why) {
        if (th_is_ci()) fail_msg("two hosts as network namespaces: %s (required under CI)", why);
        print_message("SKIP: two hosts as network namespaces: %s\n", why);
        skip();
    }
    train_runs();
    char run[700];
    snprintf(run, sizeof run, "%s/netns", th_tmpdir());
    double t0 = cn_now();
    int rc = sh_out("ASAN_OPTIONS=${ASAN_OPTIONS:-}:detect_leaks=0 CLNERF_MPI_TIMEOUT=20 BIN='%s' "
                    "timeout 120 bash bench/mpi_netns.sh run train --out '%s' --iters %d " TINY, bin, run, STEPS);
    if (rc == 77) {
        if (th_is_ci()) fail_msg("two hosts as network namespaces unavailable under CI: %s", out);
        print_message("SKIP: %s", out);
        skip();
    }
    if (rc) print_message("%s\n", out);
    assert_int_equal(rc, 0);
    const char *ns = strstr(out, "netns: rank 0 in ");
    assert_non_null(ns);
    double mb = 0;
    long long rx = 0, tx = 0, tot = 0;
    const char *d = strstr(out, "data parallel: 2 ranks, ");
    assert_non_null(d);
    assert_int_equal(sscanf(d, "data parallel: 2 ranks, %lf MB", &mb), 1);
    const char *v = strstr(out, "veth bytes (");
    assert_non_null(v);
    v = strstr(v, "): ");
    assert_non_null(v);
    assert_int_equal(sscanf(v, "): received %lld, sent %lld, total %lld", &rx, &tx, &tot), 3);
    double want = mb * 1e6 * STEPS; /* rank 0's own count of its MPI payload */
    print_message("netns job %.1f s; veth: %lld bytes received + %lld sent over %d steps = %.3f MB per step; rank 0 counts "
                  "%.3f MB per step of MPI payload (%.2fx: headers, acks, start-up)\n", cn_now() - t0, rx, tx, STEPS,
                  tot / 1e6 / STEPS, mb, tot / want);
    if (tot < 0.95 * want) fail_msg("the veth carried %lld bytes, less than the %.0f the ranks exchanged: not over the veth", tot, want);
    if (tot > 2.0 * want + 4e6) fail_msg("the veth carried %lld bytes, over twice the %.0f the ranks exchanged", tot, want);
    /* the script removed its namespaces */
    char nsa[64] = "";
    assert_int_equal(sscanf(ns, "netns: rank 0 in %63[a-z0-9]", nsa), 1);
    nsa[strlen(nsa) - 1] = 0; /* clnerf<PID> */
    if (th_sh("ip netns list | grep -qE '^%s[ab]( |$)'", nsa) == 0) fail_msg("the namespaces %sa/%sb were left behind", nsa, nsa);
    assert_int_equal(th_sh("cmp '%s/weights_%08d.safetensors' '%s/weights_%08d.safetensors'", run2, STEPS, run, STEPS), 0);
    assert_int_equal(th_sh("cmp '%s/optimizer_%08d.safetensors' '%s/optimizer_%08d.safetensors'", run2, STEPS, run, STEPS), 0);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_train_equals_one_rank),
        cmocka_unit_test(test_run_to_run_bit_identical),
        cmocka_unit_test(test_render_equals_one_rank),
        cmocka_unit_test(test_eval_equals_one_rank),
        cmocka_unit_test(test_rank_killed),
        cmocka_unit_test(test_rank_hung),
        cmocka_unit_test(test_ngp_run_to_run),
        cmocka_unit_test(test_mismatched_config),
        cmocka_unit_test(test_mpmd_apps),
        cmocka_unit_test(test_netns_two_hosts),
    };
    if (getenv("TEST_FILTER")) cmocka_set_test_filter(getenv("TEST_FILTER")); /* e.g. TEST_FILTER='*netns*' */
    return cmocka_run_group_tests(tests, setup, NULL);
}
