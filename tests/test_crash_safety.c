/* test_crash_safety.c - `clnerf train` killed with SIGKILL at 20 seeded moments
 * (random delays after start, while a checkpoint file is being written, and right
 * after checkpoint.json switched) on a tiny model with a checkpoint every 5 steps.
 * After every kill: the files checkpoint.json names are complete (size and FNV-1a
 * checksum as recorded, readable safetensors), its step never goes back, and a
 * resume with --iters at that step loads it, says so and exits 0. At the end the
 * resumed run's weights are byte-identical to an uninterrupted run of the same seed
 * and its log holds every step once, with the same losses.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <errno.h>
#include <jansson.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "harness.h"
#include "train/checkpoint.h"
#include "train/safetensors.h"
#include "util/util.h"

#define SMALL "--netdepth 2 --netwidth 32 --netdepth_fine 2 --netwidth_fine 32 --skips [0] --multires 4 " \
              "--multires_views 2 --N_samples 16 --N_importance 16 --N_rand 256 --use_viewdirs true " \
              "--white_bkgd true --lrate 5e-3 --lrate_decay 100 --i_print 100 --i_weights 5 --seed 11"
#define ITERS 100
#define KILLS 20

static char out[1 << 16];
static char scene[600];

static int make_scene(void **state) {
    (void)state;
    snprintf(scene, sizeof scene, "%s/scene", th_tmpdir());
    char args[1024];
    snprintf(args, sizeof args, "synth --out %s --format klevr --size 32 --views 24 --quiet", scene);
    int rc = th_run_cli(args, out, sizeof out);
    if (rc != 0) print_error("synth failed (%d): %s\n", rc, out);
    return rc;
}

// --- processes ----------------------------------------------------------------------
static double now(void) { return cn_now(); }

static void sleep_s(double s) {
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {}
}

/* Starts `clnerf train --resume ... --iters ITERS` into run; output to run.log. */
static pid_t start_train(const char *run) {
    const char *bin = getenv("CLNERF_BIN");
    if (!bin) bin = "./clnerf";
    char cmd[4096], log[800];
    snprintf(log, sizeof log, "%s.log", run);
    snprintf(cmd, sizeof cmd, "exec '%s' train --data '%s' --out '%s' --resume --iters %d " SMALL " >>'%s' 2>&1", bin, scene,
             run, ITERS, log);
    pid_t pid = fork();
    if (pid == 0) {
        execl("/bin/sh", "sh", "-c", cmd, (char *)NULL);
        _exit(127);
    }
    return pid;
}

/* Exit status as th_run_cli reports it (128 + signal when killed). */
static int reap(pid_t pid) {
    int st = 0;
    while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {}
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
}

static int exited(pid_t pid, int *status) {
    int st = 0;
    pid_t r = waitpid(pid, &st, WNOHANG);
    if (r != pid) return 0;
    *status = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0);
    return 1;
}

/* A temporary file of an atomic write in dir (NAME.tmp.PID)? */
static int has_tmp(const char *dir) {
    DIR *d = opendir(dir);
    if (!d) return 0;
    struct dirent *e;
    int found = 0;
    while (!found && (e = readdir(d)) != NULL) found = strstr(e->d_name, ".safetensors.tmp.") != NULL ||
                                                       strstr(e->d_name, CKPT_JSON ".tmp.") != NULL;
    closedir(d);
    return found;
}

/* checkpoint.json's inode and mtime, as a change stamp (0 when absent). */
static double json_stamp(const char *run) {
    char p[800];
    struct stat st;
    snprintf(p, sizeof p, "%s/%s", run, CKPT_JSON);
    if (stat(p, &st) != 0) return 0;
    return (double)st.st_ino * 1e3 + (double)st.st_mtim.tv_sec + 1e-9 * (double)st.st_mtim.tv_nsec;
}

// --- the checkpoint on disk -------------------------------------------------------------
/* Checks one files.<key> entry: present with the recorded size and checksum, and a
 * readable safetensors file. Returns 0 or fails the test. */
static void check_file(const char *run, json_t *files, const char *key, char *name_out, size_t n) {
    json_t *f = json_object_get(files, key);
    const char *name = json_string_value(json_object_get(f, "name"));
    const char *hex = json_string_value(json_object_get(f, "fnv1a64"));
    json_int_t bytes = json_integer_value(json_object_get(f, "bytes"));
    if (!name || !hex) fail_msg("%s/%s: files.%s is incomplete", run, CKPT_JSON, key);
    char p[1200];
    snprintf(p, sizeof p, "%s/%s", run, name);
    size_t len = 0;
    char *buf = cn_read_file(p, &len);
    if (!buf) fail_msg("%s: named by %s but unreadable: %s", p, CKPT_JSON, cn_errmsg());
    if ((json_int_t)len != bytes) fail_msg("%s: %zu bytes, %s records %lld (truncated)", p, len, CKPT_JSON, (long long)bytes);
    char mine[32];
    snprintf(mine, sizeof mine, "%016llx", (unsigned long long)ckpt_fnv1a64(buf, len));
    if (strcmp(mine, hex) != 0) fail_msg("%s: checksum %s, %s records %s (half-written)", p, mine, CKPT_JSON, hex);
    St *st = st_open_mem(buf, len, p);
    if (!st) fail_msg("%s: not a readable safetensors file: %s", p, cn_errmsg());
    st_close(st);
    free(buf);
    if (name_out) snprintf(name_out, n, "%s", name);
}

/* The step of the checkpoint in run (-1 when there is none yet), every file checked. */
static long check_checkpoint(const char *run, char *weights, size_t n) {
    char p[800];
    snprintf(p, sizeof p, "%s/%s", run, CKPT_JSON);
    if (!cn_file_exists(p)) return -1;
    json_error_t e;
    json_t *j = json_load_file(p, 0, &e);
    if (!j) fail_msg("%s: not valid JSON after a kill: %s", p, e.text);
    json_t *files = json_object_get(j, "files");
    check_file(run, files, "weights", weights, n);
    check_file(run, files, "optimizer", NULL, 0);
    long step = (long)json_integer_value(json_object_get(j, "step"));
    json_decref(j);
    return step;
}

static char *slurp(const char *path, size_t *n) {
    char *b = cn_read_file(path, n);
    if (!b) fail_msg("%s", cn_errmsg());
    return b;
}

/* Losses of log.csv by step (1..ITERS); fails on a missing or repeated step. */
static void read_losses(const char *run, double *loss) {
    char p[800], line[512];
    snprintf(p, sizeof p, "%s/log.csv", run);
    FILE *f = fopen(p, "r");
    assert_non_null(f);
    int seen[ITERS + 1] = {0};
    while (fgets(line, sizeof line, f)) {
        long step;
        double l;
        if (line[0] < '0' || line[0] > '9' || sscanf(line, "%ld,%lf", &step, &l) != 2) continue;
        if (step < 1 || step > ITERS) fail_msg("%s: step %ld out of range", p, step);
        if (seen[step]++) fail_msg("%s: step %ld logged twice", p, step);
        loss[step] = l;
    }
    fclose(f);
    for (int s = 1; s <= ITERS; s++)
        if (!seen[s]) fail_msg("%s: step %d is missing", p, s);
}

// --- the test ---------------------------------------------------------------------------
static void test_kill_and_resume(void **state) {
    (void)state;
    double t0 = now();
    char ref[700], run[700], args[4096];
    snprintf(ref, sizeof ref, "%s/reference", th_tmpdir());
    snprintf(run, sizeof run, "%s/killed", th_tmpdir());
    pid_t p = start_train(ref);
    int rc = reap(p);
    if (rc != 0) fail_msg("the uninterrupted run failed (%d); see %s.log", rc, ref);
    double t_ref = now() - t0;
    print_message("uninterrupted run of %d steps: %.1f s\n", ITERS, t_ref);

    /* kill plan: seeded kinds and delays (within the time one run takes) */
    int kinds[3] = {0, 0, 0}, kills = 0, runs = 0;
    long last_step = -1;
    char weights[256] = "";
    while (kills < KILLS) {
        int kind = kills % 3; /* 0 a random delay, 1 during a checkpoint write, 2 right after one */
        double delay = 0.05 + cn_rng_uniform(2024, 2, (uint32_t)kills) * 0.8 * t_ref;
        double stamp0 = json_stamp(run);
        pid_t pid = start_train(run);
        runs++;
        double ts = now();
        int status = -1, done = 0, hit = 0;
        while (!(done = exited(pid, &status))) {
            double t = now() - ts;
            if (kind == 0) hit = t >= delay;
            else if (kind == 1) hit = has_tmp(run);
            else hit = json_stamp(run) != stamp0;
            if (hit || t > 60) break;
            sleep_s(kind == 0 ? 0.002 : 0.0005);
        }
        if (!done) {
            kill(pid, SIGKILL);
            status = reap(pid);
        }
        if (done && status != 0) fail_msg("run %d exited with %d before it was killed; see %s.log", runs, status, run);
        if (done) {
            /* it finished before the moment came: start over from scratch with the same plan */
            char cmd[800];
            snprintf(cmd, sizeof cmd, "rm -rf '%s'", run);
            assert_int_equal(system(cmd), 0);
            last_step = -1;
            continue;
        }
        kills++;
        kinds[kind]++;
        long step = check_checkpoint(run, weights, sizeof weights);
        if (step < last_step) fail_msg("kill %d: the checkpoint went back from step %ld to %ld", kills, last_step, step);
        last_step = step;
        if (step > 0) {
            /* a resume at or below the checkpoint's step loads it, says so, exits 0 */
            snprintf(args, sizeof args, "train --data %s --out %s --resume --iters %ld " SMALL, scene, run, step);
            rc = th_run_cli(args, out, sizeof out);
            if (rc != 0 || !strstr(out, "nothing to train"))
                fail_msg("kill %d (kind %d) at step %ld: resume --iters %ld gave %d: %s", kills, kind, step, step, rc, out);
            char want[64];
            snprintf(want, sizeof want, "at step %ld", step);
            assert_non_null(strstr(out, want));
        }
    }
    pid_t pid = start_train(run);
    rc = reap(pid);
    if (rc != 0) fail_msg("the final resume failed (%d); see %s.log", rc, run);
    char cmd[2000];
    snprintf(cmd, sizeof cmd, "ls '%s' | grep -c '\\.tmp\\.' >'%s.tmpcount'", run, run);
    if (system(cmd) != 0) { /* grep -c exits 1 when it counts none */ }
    snprintf(cmd, sizeof cmd, "%s.tmpcount", run);
    size_t nt;
    char *cnt = slurp(cmd, &nt);
    print_message("temporary files left behind by killed writers: %ld\n", strtol(cnt, NULL, 10));
    free(cnt);
    print_message("%d kills (%d at random delays, %d while writing a checkpoint, %d right after one) over %d runs, %.1f s\n",
                  kills, kinds[0], kinds[1], kinds[2], runs, now() - t0);

    /* the final weights equal the uninterrupted run's, byte for byte */
    char wa[256], wb[256], pa[1000], pb[1000];
    assert_int_equal(check_checkpoint(ref, wa, sizeof wa), ITERS);
    assert_int_equal(check_checkpoint(run, wb, sizeof wb), ITERS);
    snprintf(pa, sizeof pa, "%s/%s", ref, wa);
    snprintf(pb, sizeof pb, "%s/%s", run, wb);
    size_t na, nb;
    char *A = slurp(pa, &na), *B = slurp(pb, &nb);
    if (na != nb || memcmp(A, B, na) != 0) fail_msg("%s differs from the uninterrupted %s", pb, pa);
    free(A);
    free(B);
    double la[ITERS + 1], lb[ITERS + 1];
    read_losses(ref, la);
    read_losses(run, lb);
    for (int s = 1; s <= ITERS; s++)
        if (la[s] != lb[s]) fail_msg("step %d: loss %.9g (uninterrupted) != %.9g (killed and resumed)", s, la[s], lb[s]);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kill_and_resume),
    };
    return cmocka_run_group_tests_name("crash_safety", tests, make_scene, NULL);
}
