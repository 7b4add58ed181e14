/* test_runlock.c - one writer per run directory (issue 33; src/train/runlock.h).
 * In process: the lock's record, counting, release (the file removed, an empty directory
 * it made removed), a holder in another process refused with its pid, a stale record of
 * a dead process neither blocking nor misnaming the holder, and a checkpoint reader that
 * finds its files rotated away between checkpoint.json and the weights retrying with the
 * new checkpoint.json. Through the CLI (tiny vanilla model on a 32 px synth scene): a
 * second `clnerf train` on a running run (--resume, fresh, --init-weights --iters 0) is
 * refused with exit 2 and one line naming the directory and the holder's pid, having
 * touched nothing in the directory (the holder is stopped with SIGSTOP meanwhile, so any
 * change would be the second's), and the first's log.csv holds every step at the end;
 * renders and an eval while a run trains and rotates checkpoints every 2 steps succeed;
 * a kill -9 of the writer leaves a stale RUN/.lock that does not block a --resume; under
 * mpirun rank 0 holds the lock for the job and a 2-rank job is refused like one rank.
 * Under CI (CI=true) a missing mpirun is a failure; elsewhere that test skips.
 * TH_NO_OCLGRIND (runs the binary in subprocesses). */
#define _GNU_SOURCE
#include <dirent.h>
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "harness.h"
#include "train/checkpoint.h"
#include "train/runlock.h"
#include "util/util.h"

#define SMALL "--netdepth 2 --netwidth 32 --netdepth_fine 2 --netwidth_fine 32 --skips [0] --multires 4 " \
              "--multires_views 2 --N_samples 16 --N_importance 16 --N_rand 256 --use_viewdirs true " \
              "--white_bkgd true --lrate 5e-3 --lrate_decay 100 --i_print 100 --seed 11"

static char out[1 << 16];
static char scene[600];

static const char *bin(void) {
    const char *b = getenv("CLNERF_BIN");
    return b ? b : "./clnerf";
}

static int make_scene(void **state) {
    (void)state;
    snprintf(scene, sizeof scene, "%s/scene", th_tmpdir());
    int rc = th_run_clif(out, sizeof out, "synth --out %s --format klevr --size 32 --views 24 --quiet", scene);
    return rc;
}

static void sleep_s(double s) {
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {}
}

static char *slurp(const char *path) {
    size_t n;
    char *t = cn_read_file(path, &n);
    cn_errclear();
    return t ? t : cn_strdup("");
}

static char *run_file(const char *run, const char *name) {
    char p[1200];
    snprintf(p, sizeof p, "%s/%s", run, name);
    return slurp(p);
}

static int lines(const char *s) {
    int n = 0;
    for (; *s; s++) n += *s == '\n';
    return n;
}

// ----------------------------------------------------------------------------
// processes

/* `clnerf train --data scene --out run ARGS` in the background, output to run.log. */
static pid_t start_train(const char *run, const char *args) {
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "exec '%s' train --data '%s' --out '%s' %s >>'%s.log' 2>&1", bin(), scene, run, args, run);
    pid_t pid = fork();
    if (pid == 0) {
        execl("/bin/sh", "sh", "-c", cmd, (char *)NULL);
        _exit(127);
    }
    return pid;
}

static int status_code(int st) { return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + (WIFSIGNALED(st) ? WTERMSIG(st) : 0); }

static int reap(pid_t pid) {
    int st = 0;
    while (waitpid(pid, &st, 0) < 0 && errno == EINTR) {}
    return status_code(st);
}

static int running(pid_t pid) { return waitpid(pid, NULL, WNOHANG) == 0; }

/* The step of RUN/checkpoint.json (-1: none yet). */
static long ckpt_step(const char *run) {
    char *j = run_file(run, CKPT_JSON);
    const char *s = strstr(j, "\"step\":");
    long step = s ? atol(s + 7) : -1;
    free(j);
    return step;
}

/* Waits (60 s at most) until the run's lock names pid and its checkpoint is at least at `step`. */
static void wait_running(const char *run, pid_t pid, long step) {
    char want[64];
    snprintf(want, sizeof want, "pid %ld\n", (long)pid);
    double t0 = cn_now();
    for (;;) {
        char *l = run_file(run, RUNLOCK_FILE);
        int ok = strncmp(l, want, strlen(want)) == 0 && ckpt_step(run) >= step;
        free(l);
        if (ok) return;
        if (!running(pid)) {
            th_sh("cat '%s.log'", run);
            fail_msg("the training of %s ended before it held the lock at step %ld", run, step);
        }
        if (cn_now() - t0 > 60) fail_msg("%s: no lock naming pid %ld and checkpoint at step %ld after 60 s", run, (long)pid, step);
        sleep_s(0.01);
    }
}

/* Every entry of dir with its size, inode and modification time, sorted: equal
 * snapshots mean nothing was written, replaced or removed. */
static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }
static char *snapshot(const char *dir) {
    DIR *d = opendir(dir);
    assert_non_null(d);
    char *ent[256];
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) != NULL && n < 256) {
        char p[1200], line[1600];
        struct stat st;
        if (!strcmp(e->d_name, "..")) continue;
        snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
        if (lstat(p, &st) != 0) continue;
        snprintf(line, sizeof line, "%s %lld %llu %lld.%09ld\n", e->d_name, (long long)st.st_size,
                 (unsigned long long)st.st_ino, (long long)st.st_mtim.tv_sec, st.st_mtim.tv_nsec);
        ent[n++] = cn_strdup(line);
    }
    closedir(d);
    qsort(ent, (size_t)n, sizeof ent[0], cmp_str);
    size_t len = 1;
    for (int i = 0; i < n; i++) len += strlen(ent[i]);
    char *s = cn_malloc(len);
    s[0] = 0;
    for (int i = 0; i < n; i++) {
        strcat(s, ent[i]);
        free(ent[i]);
    }
    return s;
}

/* log.csv holds every step 1..iters exactly once. */
static void check_log_complete(const char *run, long iters) {
    char p[1200], line[512];
    snprintf(p, sizeof p, "%s/log.csv", run);
    FILE *f = fopen(p, "r");
    assert_non_null(f);
    char *seen = cn_calloc((size_t)iters + 1, 1);
    while (fgets(line, sizeof line, f)) {
        long step;
        if (line[0] < '0' || line[0] > '9' || sscanf(line, "%ld,", &step) != 1) continue;
        if (step < 1 || step > iters) fail_msg("%s: step %ld out of 1..%ld", p, step, iters);
        if (seen[step]++) fail_msg("%s: step %ld logged twice", p, step);
    }
    fclose(f);
    for (long s = 1; s <= iters; s++)
        if (!seen[s]) fail_msg("%s: step %ld is missing (the log was cut short)", p, s);
    free(seen);
}

/* A refusal: exit 2, one line, naming the directory and "pid P". */
static void expect_refused(int rc, const char *what, const char *run, long pid) {
    char want[64];
    snprintf(want, sizeof want, "pid %ld ", pid);
    if (rc != 2 || !strstr(out, run) || !strstr(out, want) || !strstr(out, "another clnerf is writing this run directory") ||
        lines(out) != 1)
        fail_msg("%s while pid %ld writes %s: exit %d (expected 2 and one line naming the directory and the pid):\n%s", what,
                 pid, run, rc, out);
}

// ----------------------------------------------------------------------------
// in process

/* A child that takes the lock of dir (runlock_take, or raw: a bare flock that writes no
 * record) and holds it until killed; returns once it holds it. */
static pid_t hold_in_child(const char *dir, int raw) {
    int p[2];
    assert_int_equal(pipe(p), 0);
    pid_t pid = fork();
    if (pid == 0) {
        close(p[0]);
        int ok;
        if (raw) {
            char path[1200];
            snprintf(path, sizeof path, "%s/%s", dir, RUNLOCK_FILE);
            int fd = open(path, O_RDWR | O_CREAT, 0644);
            ok = fd >= 0 && flock(fd, LOCK_EX) == 0;
        } else {
            ok = runlock_take(dir) == 0;
        }
        if (write(p[1], ok ? "y" : "n", 1) != 1) _exit(1);
        for (;;) pause();
    }
    close(p[1]);
    char c = 0;
    assert_int_equal(read(p[0], &c, 1), 1);
    close(p[0]);
    assert_int_equal(c, 'y');
    return pid;
}

static void stop_child(pid_t pid) {
    kill(pid, SIGKILL);
    waitpid(pid, NULL, 0);
}

/* A pid that no process has now (a child that has exited). */
static long dead_pid(void) {
    pid_t pid = fork();
    if (pid == 0) _exit(0);
    waitpid(pid, NULL, 0);
    return (long)pid;
}

static void test_lock_in_process(void **state) {
    (void)state;
    char dir[700], lockp[800], keep[800];
    snprintf(dir, sizeof dir, "%s/api/run", th_tmpdir());
    snprintf(lockp, sizeof lockp, "%s/%s", dir, RUNLOCK_FILE);
    /* a new directory: created, recorded, counted; the last release removes it (empty) */
    assert_int_equal(runlock_take(dir), 0);
    char *rec = slurp(lockp), want[64];
    snprintf(want, sizeof want, "pid %ld\nhost ", (long)getpid());
    print_message("RUN/.lock:\n%s", rec);
    assert_true(strncmp(rec, want, strlen(want)) == 0);
    assert_non_null(strstr(rec, "\nstarted 2"));
    assert_non_null(strstr(rec, " UTC\ncommand test_runlock"));
    free(rec);
    assert_int_equal(runlock_take(dir), 0); /* this process again: counted */
    runlock_release(dir);
    assert_true(cn_file_exists(lockp));
    runlock_release(dir);
    assert_false(cn_file_exists(lockp));
    assert_false(cn_is_dir(dir));
    /* a directory with a run in it stays, without the lock file */
    assert_int_equal(runlock_take(dir), 0);
    snprintf(keep, sizeof keep, "%s/config.txt", dir);
    assert_int_equal(cn_write_atomic(keep, "x\n", 2), 0);
    runlock_release(dir);
    assert_true(cn_file_exists(keep));
    assert_false(cn_file_exists(lockp));

    /* held by another process: refused (exit 2) naming it; the holder's record untouched */
    pid_t holder = hold_in_child(dir, 0);
    char *before = slurp(lockp);
    cn_errclear();
    assert_int_equal(runlock_take(dir), CN_EINPUT);
    print_message("refusal: %s\n", cn_errmsg());
    snprintf(want, sizeof want, "pid %ld on ", (long)holder);
    assert_non_null(strstr(cn_errmsg(), dir));
    assert_non_null(strstr(cn_errmsg(), want));
    assert_non_null(strstr(cn_errmsg(), ", started 2"));
    char *after = slurp(lockp);
    assert_string_equal(before, after);
    free(before);
    free(after);
    /* killed: the kernel dropped its lock; its record stays (stale) and blocks nothing */
    stop_child(holder);
    assert_true(cn_file_exists(lockp));
    assert_int_equal(runlock_take(dir), 0);
    rec = slurp(lockp);
    snprintf(want, sizeof want, "pid %ld\n", (long)getpid());
    assert_true(strncmp(rec, want, strlen(want)) == 0);
    free(rec);
    runlock_release(dir);

    /* a stale record of a dead process while a new holder has not written its own yet:
     * the message names the real holder (from /proc/locks), never the dead pid */
    long dead = dead_pid();
    char host[256], stale[600];
    gethostname(host, sizeof host);
    snprintf(stale, sizeof stale, "pid %ld\nhost %s\nstarted 2020-01-01 00:00:00 UTC\ncommand clnerf train --out old\n", dead, host);
    FILE *f = fopen(lockp, "w");
    assert_non_null(f);
    fputs(stale, f);
    fclose(f);
    holder = hold_in_child(dir, 1);
    cn_errclear();
    assert_int_equal(runlock_take(dir), CN_EINPUT);
    print_message("refusal with a stale record: %s\n", cn_errmsg());
    char deadw[64];
    snprintf(deadw, sizeof deadw, "pid %ld ", dead);
    assert_null(strstr(cn_errmsg(), deadw));
    assert_null(strstr(cn_errmsg(), "2020-01-01"));
    if (cn_file_exists("/proc/locks")) {
        snprintf(want, sizeof want, "pid %ld on ", (long)holder);
        assert_non_null(strstr(cn_errmsg(), want));
    }
    stop_child(holder);
    /* and with no holder at all, the stale record is simply replaced */
    assert_int_equal(runlock_take(dir), 0);
    rec = slurp(lockp);
    assert_null(strstr(rec, "2020-01-01"));
    free(rec);
    runlock_release(dir);
}

// ----------------------------------------------------------------------------
// a reader while checkpoints rotate (in process, ckpt_load_between)

static float g_w[6];
static CkptTensor g_t = {"w", 1, {6}, g_w, NULL, NULL};

static int save_step(const char *dir, long step) {
    CkptState s;
    memset(&s, 0, sizeof s);
    s.step = step;
    snprintf(s.model, sizeof s.model, "nerf");
    for (int i = 0; i < 6; i++) g_w[i] = (float)(step * 10 + i);
    return ckpt_save(dir, &s, NULL, &g_t, 1);
}

static int g_between_calls;
/* The training saves twice between the reader's checkpoint.json and its weights: the
 * files it read about are deleted. */
static void rotate_twice(const char *dir) {
    if (g_between_calls++ == 0) {
        assert_int_equal(save_step(dir, 2), 0);
        assert_int_equal(save_step(dir, 3), 0);
    }
}
/* The weights named are deleted and checkpoint.json does not change: a real error. */
static void delete_weights(const char *dir) {
    g_between_calls++;
    char p[1200];
    snprintf(p, sizeof p, "%s/weights_00000003.safetensors", dir);
    unlink(p);
}

static void test_reader_retries_rotation(void **state) {
    (void)state;
    char dir[700], p[800];
    snprintf(dir, sizeof dir, "%s/rot", th_tmpdir());
    assert_int_equal(save_step(dir, 1), 0);
    snprintf(p, sizeof p, "%s/weights_00000001.safetensors", dir);
    CkptState s;
    memset(g_w, 0, sizeof g_w);
    g_between_calls = 0;
    ckpt_load_between = rotate_twice;
    int rc = ckpt_load(dir, &s, &g_t, 1);
    ckpt_load_between = NULL;
    if (rc) fail_msg("ckpt_load while the checkpoints rotated: %s", cn_errmsg());
    assert_false(cn_file_exists(p)); /* the first file read about was gone */
    assert_int_equal(g_between_calls, 2);
    assert_int_equal(s.step, 3);
    assert_true(g_w[5] == 35.0f);
    /* a file that is gone while checkpoint.json still names it: the error, no loop */
    g_between_calls = 0;
    ckpt_load_between = delete_weights;
    cn_errclear();
    rc = ckpt_load(dir, &s, &g_t, 1);
    ckpt_load_between = NULL;
    assert_int_equal(rc, CN_EINPUT);
    assert_int_equal(g_between_calls, 1);
    print_message("a missing file that checkpoint.json still names: %s\n", cn_errmsg());
    assert_non_null(strstr(cn_errmsg(), "weights_00000003.safetensors"));
}

// ----------------------------------------------------------------------------
// the CLI

#define ITERS 300

static void test_second_writer_refused(void **state) {
    (void)state;
    char run[700], w0[800];
    snprintf(run, sizeof run, "%s/two", th_tmpdir());
    snprintf(w0, sizeof w0, "%s/w0.safetensors", th_tmpdir());
    char args[2048];
    snprintf(args, sizeof args, "--resume --iters %d --i_weights 5 " SMALL, ITERS);
    pid_t first = start_train(run, args);
    wait_running(run, first, 5);
    assert_int_equal(th_sh("cp \"%s/$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))[\"files\"][\"weights\"][\"name\"])' "
                           "'%s/%s')\" '%s'", run, run, CKPT_JSON, w0), 0);
    /* the first stopped: whatever changes in the directory now is the second writers' */
    kill(first, SIGSTOP);
    char *snap0 = snapshot(run);
    struct {
        const char *what, *fmt;
    } second[] = {
        {"train --resume", "train --data '%s' --out '%s' --resume --iters %d " SMALL},
        {"train (fresh)", "train --data '%s' --out '%s' --iters %d " SMALL},
        {"train --init-weights --iters 0", "train --data '%s' --out '%s' --iters 0 --init-weights '%s' " SMALL},
        {"train --view", "train --data '%s' --out '%s' --resume --iters %d --view --port 0 " SMALL},
    };
    for (size_t i = 0; i < sizeof second / sizeof second[0]; i++) {
        char a[3000];
        if (i == 2) snprintf(a, sizeof a, second[i].fmt, scene, run, w0);
        else snprintf(a, sizeof a, second[i].fmt, scene, run, ITERS);
        double t0 = cn_now();
        int rc = th_run_cli(a, out, sizeof out);
        print_message("%s while the first writes: exit %d in %.2f s: %s", second[i].what, rc, cn_now() - t0, out);
        expect_refused(rc, second[i].what, run, (long)first);
        char *snap = snapshot(run);
        if (strcmp(snap, snap0)) fail_msg("%s wrote into %s:\nbefore:\n%safter:\n%s", second[i].what, run, snap0, snap);
        free(snap);
    }
    free(snap0);
    kill(first, SIGCONT);
    int rc = reap(first);
    if (rc != 0) {
        th_sh("cat '%s.log'", run);
        fail_msg("the first writer exited with %d", rc);
    }
    check_log_complete(run, ITERS);
    assert_int_equal(ckpt_step(run), ITERS);
    char lockp[800];
    snprintf(lockp, sizeof lockp, "%s/%s", run, RUNLOCK_FILE);
    assert_false(cn_file_exists(lockp)); /* released at the end */
    /* and after it: the next writer is welcome */
    assert_int_equal(th_run_clif(out, sizeof out, "train --data '%s' --out '%s' --resume --iters %d " SMALL, scene, run, ITERS + 5), 0);
    check_log_complete(run, ITERS + 5);
}

static void test_readers_while_training(void **state) {
    (void)state;
    char run[700];
    snprintf(run, sizeof run, "%s/read", th_tmpdir());
    /* a checkpoint every 2 steps: the files rotate under the readers */
    pid_t tr = start_train(run, "--resume --iters 1000000 --time-limit 300 --i_weights 2 " SMALL);
    wait_running(run, tr, 2);
    long s0 = ckpt_step(run);
    int renders = 0;
    for (int k = 0; k < 6; k++) {
        int rc = th_run_clif(out, sizeof out, "render --run '%s' --split test --max-views 2 --out '%s/r%d'", run, th_tmpdir(), k);
        if (rc != 0) fail_msg("render %d while training: exit %d", k, rc);
        renders++;
    }
    int rc = th_run_clif(out, sizeof out, "eval --run '%s' --lpips-net none --quiet", run);
    if (rc != 0) fail_msg("eval while training: exit %d", rc);
    long s1 = ckpt_step(run);
    assert_true(running(tr));
    print_message("%d renders and an eval while the run trained from checkpoint step %ld to %ld (a checkpoint every 2 steps)\n",
                  renders, s0, s1);
    assert_true(s1 > s0);
    kill(tr, SIGTERM); /* saves a checkpoint and stops (exit 1: interrupted) */
    rc = reap(tr);
    assert_int_equal(rc, 1);
    char lockp[800];
    snprintf(lockp, sizeof lockp, "%s/%s", run, RUNLOCK_FILE);
    assert_false(cn_file_exists(lockp));
}

static void test_kill9_then_resume(void **state) {
    (void)state;
    char run[700];
    snprintf(run, sizeof run, "%s/killed", th_tmpdir());
    pid_t tr = start_train(run, "--resume --iters 1000000 --time-limit 300 --i_weights 5 " SMALL);
    wait_running(run, tr, 10);
    kill(tr, SIGKILL);
    assert_int_equal(reap(tr), 128 + SIGKILL);
    /* its record stays, naming a dead process */
    char *rec = run_file(run, RUNLOCK_FILE), want[64];
    snprintf(want, sizeof want, "pid %ld\n", (long)tr);
    assert_true(strncmp(rec, want, strlen(want)) == 0);
    free(rec);
    long step = ckpt_step(run);
    assert_true(step >= 10);
    int rc = th_run_clif(out, sizeof out, "train --data '%s' --out '%s' --resume --iters %ld " SMALL, scene, run, step + 10);
    assert_int_equal(rc, 0);
    snprintf(want, sizeof want, "at step %ld", step);
    assert_non_null(strstr(out, "resumed"));
    assert_non_null(strstr(out, want));
    assert_int_equal(ckpt_step(run), step + 10);
    char lockp[800];
    snprintf(lockp, sizeof lockp, "%s/%s", run, RUNLOCK_FILE);
    assert_false(cn_file_exists(lockp));
    print_message("killed at checkpoint step %ld (stale RUN/.lock of pid %ld left); --resume went on to step %ld\n", step,
                  (long)tr, step + 10);
}

/* Bad input on a new directory: refused, and no directory left behind by the lock. */
static void test_bad_input_leaves_nothing(void **state) {
    (void)state;
    char run[800], top[700];
    snprintf(top, sizeof top, "%s/bad", th_tmpdir());
    snprintf(run, sizeof run, "%s/runs/x", top);
    char a[2000];
    snprintf(a, sizeof a, "train --data '%s/none' --out '%s' --iters 1 " SMALL, th_tmpdir(), run);
    assert_int_equal(th_run_cli(a, out, sizeof out), 2);
    print_message("bad input: %s", out);
    assert_false(cn_is_dir(run));
    assert_false(cn_is_dir(top)); /* nor the parents the lock made */
}

static void test_mpi_rank0_holds(void **state) {
    (void)state;
    if (th_sh("command -v mpirun >/dev/null 2>&1") != 0) {
        if (th_is_ci()) fail_msg("mpirun is missing (required under CI: apt-get install openmpi-bin)");
        print_message("SKIP: mpirun not found (apt-get install openmpi-bin libopenmpi-dev)\n");
        skip();
    }
    char mpirun[1200], run[700], log[800];
    snprintf(mpirun, sizeof mpirun, "env ASAN_OPTIONS=${ASAN_OPTIONS:-}:detect_leaks=0 CLNERF_MPI_TIMEOUT=20 mpirun --oversubscribe%s -n 2 '%s'",
             getuid() == 0 ? " --allow-run-as-root" : "", bin());
    snprintf(run, sizeof run, "%s/mpi", th_tmpdir());
    snprintf(log, sizeof log, "%s.mpi.log", run);
    /* a 2-rank job refused while one rank-less writer holds the run */
    pid_t one = start_train(run, "--resume --iters 1000000 --time-limit 300 --i_weights 5 " SMALL);
    wait_running(run, one, 5);
    kill(one, SIGSTOP);
    char *snap0 = snapshot(run);
    int rc = th_sh("%s train --data '%s' --out '%s' --resume --iters 100 " SMALL " >'%s' 2>&1", mpirun, scene, run, log);
    rc = WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
    char *text = slurp(log), want[64];
    print_message("mpirun -n 2 train while pid %ld writes: exit %d\n%s", (long)one, rc, text);
    snprintf(want, sizeof want, "pid %ld on ", (long)one);
    assert_int_equal(rc, 2);
    assert_non_null(strstr(text, want));
    char *p = strstr(text, "another clnerf is writing");
    assert_non_null(p);
    assert_null(strstr(p + 1, "another clnerf is writing")); /* rank 0 alone reports it */
    free(text);
    char *snap = snapshot(run);
    assert_string_equal(snap, snap0);
    free(snap);
    free(snap0);
    kill(one, SIGKILL);
    reap(one);
    /* a 2-rank job holds it: rank 0's pid in the record, a one-rank writer refused */
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "exec %s train --data '%s' --out '%s' --resume --iters 1000000 --time-limit 300 --i_weights 5 " SMALL
             " >'%s' 2>&1", mpirun, scene, run, log);
    pid_t job = fork();
    if (job == 0) {
        execl("/bin/sh", "sh", "-c", cmd, (char *)NULL);
        _exit(127);
    }
    double t0 = cn_now();
    long holder = 0, s0 = ckpt_step(run);
    while (!holder || ckpt_step(run) < s0 + 5) {
        char *l = run_file(run, RUNLOCK_FILE);
        long pid = strncmp(l, "pid ", 4) == 0 ? atol(l + 4) : 0;
        if (pid != (long)one) holder = pid;
        free(l);
        if (!running(job)) {
            th_sh("cat '%s'", log);
            fail_msg("the 2-rank job ended before it held the lock");
        }
        if (cn_now() - t0 > 120) fail_msg("the 2-rank job did not take the lock in 120 s");
        sleep_s(0.05);
    }
    char a[2000];
    snprintf(a, sizeof a, "train --data '%s' --out '%s' --resume --iters 100 " SMALL, scene, run);
    rc = th_run_cli(a, out, sizeof out);
    print_message("one rank while the 2-rank job (rank 0: pid %ld) trains: exit %d: %s", holder, rc, out);
    expect_refused(rc, "train", run, holder);
    kill(job, SIGTERM);
    rc = reap(job);
    char lockp[800];
    snprintf(lockp, sizeof lockp, "%s/%s", run, RUNLOCK_FILE);
    /* mpirun may end the ranks before rank 0 removes RUN/.lock: a stale one blocks nothing */
    print_message("the 2-rank job stopped by SIGTERM: exit %d, RUN/.lock %s\n", rc,
                  cn_file_exists(lockp) ? "left behind (stale)" : "removed");
    long step = ckpt_step(run);
    assert_int_equal(th_run_clif(out, sizeof out, "train --data '%s' --out '%s' --resume --iters %ld " SMALL, scene, run, step + 2), 0);
    assert_int_equal(ckpt_step(run), step + 2);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_lock_in_process),
        cmocka_unit_test(test_reader_retries_rotation),
        cmocka_unit_test(test_second_writer_refused),
        cmocka_unit_test(test_readers_while_training),
        cmocka_unit_test(test_kill9_then_resume),
        cmocka_unit_test(test_bad_input_leaves_nothing),
        cmocka_unit_test(test_mpi_rank0_holds),
    };
    return cmocka_run_group_tests_name("runlock", tests, make_scene, NULL);
}
