/* test_view_train.c - `clnerf train --view`: the viewer while training. A page (curl
 * here; tests/view_browser.py drives a real one against `clnerf view`) gets frames
 * rendered with the current weights (their step rises as training goes on) and the live
 * curve; the viewer's rendering stays within its share of the training time (12%,
 * measured by the hook itself and printed at the end); with no page open nothing is
 * rendered. Under CI=true a missing curl or python3 is a failure; elsewhere the test skips.
 * tests/view_train_bench.py measures the slowdown with a real page open (README). */
#define _POSIX_C_SOURCE 200809L
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "harness.h"
#include "util/util.h"

extern char **environ;

static char g_out[1 << 16], g_scene[700];

static const char *bin(void) {
    const char *b = getenv("CLNERF_BIN");
    return b ? b : "./clnerf";
}

static char *slurp(const char *path, size_t *n) {
    size_t m = 0;
    char *t = cn_read_file(path, &m);
    cn_errclear();
    if (n) *n = m;
    return t ? t : cn_strdup("");
}

/* curl of 127.0.0.1:port + target: the status; the body in DIR/body, headers in DIR/hdr. */
static int http(int port, const char *target) {
    const char *d = th_tmpdir();
    th_sh("curl -s -m 60 -D '%s/hdr' -o '%s/body' -w '%%{http_code}' 'http://127.0.0.1:%d%s' >'%s/code' 2>/dev/null", d, d,
          port, target, d);
    char p[800];
    snprintf(p, sizeof p, "%s/code", d);
    char *c = slurp(p, NULL);
    int rc = atoi(c);
    free(c);
    return rc;
}

static long header_long(const char *name) {
    char p[800];
    snprintf(p, sizeof p, "%s/hdr", th_tmpdir());
    char *h = slurp(p, NULL), *at = strstr(h, name);
    long v = at ? atol(at + strlen(name) + 1) : -1;
    free(h);
    return v;
}

static void scene(void) {
    if (g_scene[0]) return;
    snprintf(g_scene, sizeof g_scene, "%s/scene", th_tmpdir());
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "synth --out %s --size 32 --views 24", g_scene), 0);
}

/* A training still running when the process exits (a test failed half-way) is killed. */
static pid_t g_live;

static void kill_live(void) {
    if (g_live > 0) {
        kill(g_live, SIGKILL);
        waitpid(g_live, NULL, 0);
    }
}

/* Starts `clnerf train --view` in the background; returns its pid; the log in log. */
static pid_t train_view(const char *run, int iters, const char *log) {
    char cmd[4096];
    snprintf(cmd, sizeof cmd,
             "exec '%s' train --data '%s' --config configs/demo.txt --out '%s' --iters %d --N_rand 1024 --i_print 1000 "
             "--i_weights 100000 --view --port 0 >'%s' 2>&1",
             bin(), g_scene, run, iters, log);
    char *argv[] = {"sh", "-c", cmd, NULL};
    pid_t pid;
    assert_int_equal(posix_spawn(&pid, "/bin/sh", NULL, NULL, argv, environ), 0);
    static int hooked;
    if (!hooked) { atexit(kill_live); hooked = 1; }
    g_live = pid;
    return pid;
}

static int port_of(const char *log, pid_t pid) {
    double t0 = cn_now();
    while (cn_now() - t0 < 60) {
        char *t = slurp(log, NULL), *u = strstr(t, "view: http://");
        char *colon = u ? strchr(u + strlen("view: http://"), ':') : NULL;
        int port = colon ? atoi(colon + 1) : 0;
        free(t);
        if (port > 0) return port;
        int st;
        if (waitpid(pid, &st, WNOHANG) == pid) fail_msg("clnerf train --view exited before serving (log %s)", log);
        usleep(50000);
    }
    fail_msg("clnerf train --view printed no URL within 60 s");
    return 0;
}

/* "view: N frames rendered (D dropped as stale) in S s, P% of the T s of training" */
static void summary(const char *log, long *frames, double *pct) {
    char *t = slurp(log, NULL), *s = strstr(t, "view: ");
    *frames = -1;
    *pct = -1;
    while (s) {
        long n, d;
        double sec, p, tr;
        if (sscanf(s, "view: %ld frames rendered (%ld dropped as stale) in %lf s, %lf%% of the %lf s of training", &n, &d,
                   &sec, &p, &tr) == 5) {
            *frames = n;
            *pct = p;
        }
        s = strstr(s + 1, "view: ");
    }
    free(t);
}

static int wait_exit(pid_t pid, double timeout) {
    double t0 = cn_now();
    int st = 0;
    while (waitpid(pid, &st, WNOHANG) == 0) {
        if (cn_now() - t0 > timeout) {
            kill(pid, SIGKILL);
            waitpid(pid, &st, 0);
            g_live = 0;
            fail_msg("clnerf train --view did not finish within %.0f s", timeout);
        }
        usleep(50000);
    }
    g_live = 0;
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

static void test_train_view_live(void **state) {
    (void)state;
    const char *need[] = {"curl", "python3"};
    for (int i = 0; i < 2; i++)
        if (th_sh("command -v %s >/dev/null 2>&1", need[i]) != 0) {
            if (th_is_ci()) fail_msg("%s is missing (required under CI)", need[i]);
            print_message("SKIP: %s is missing (Debian: apt-get install %s)\n", need[i], need[i]);
            skip();
        }
    scene();
    char run[800], log[800];
    snprintf(run, sizeof run, "%s/live", th_tmpdir());
    snprintf(log, sizeof log, "%s/live.log", th_tmpdir());
    pid_t pid = train_view(run, 60, log);
    int port = port_of(log, pid);
    /* the page: its cameras once the model is there, then frames as fast as they come */
    double t0 = cn_now();
    int code;
    while ((code = http(port, "/api/info")) == 503 && cn_now() - t0 < 120) usleep(100000);
    assert_int_equal(code, 200);
    char q[4096], qf[800];
    snprintf(qf, sizeof qf, "%s/q", th_tmpdir());
    assert_int_equal(th_sh("python3 -c 'import json,sys; c=json.load(open(sys.argv[1]))[\"cameras\"][0]; "
                           "print(\"c2w=\"+\",\".join(repr(x) for x in c[\"c2w\"])+\"&w=%%d&h=%%d&fl_x=%%r&fl_y=%%r&cx=%%r&cy=%%r\" %% "
                           "(c[\"w\"],c[\"h\"],c[\"fl_x\"],c[\"fl_y\"],c[\"cx\"],c[\"cy\"]), end=\"\")' '%s/body' >'%s'",
                           th_tmpdir(), qf),
                     0);
    char *cq = slurp(qf, NULL);
    snprintf(q, sizeof q, "/api/frame?%s&scale=1&client=live", cq);
    free(cq);
    long steps[4096];
    int nsteps = 0, stats_points = 0, training_seen = 0;
    int st;
    while (waitpid(pid, &st, WNOHANG) == 0) {
        code = http(port, q);
        if (code == 200 && nsteps < 4096) steps[nsteps++] = header_long("X-Step");
        else if (code != 200 && code != 503 && code != 0) fail_msg("a frame during training: HTTP %d", code);
        if (http(port, "/api/stats") == 200) {
            char p[800];
            snprintf(p, sizeof p, "%s/body", th_tmpdir());
            char *b = slurp(p, NULL);
            training_seen |= strstr(b, "\"training\":true") != NULL;
            int k = 0;
            for (char *x = strstr(b, "\"train\":["); x && (x = strstr(x + 1, "],[")); k++) {}
            if (k > stats_points) stats_points = k;
            free(b);
        }
    }
    g_live = 0;
    int rc = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    if (rc) th_sh("tail -20 '%s'", log);
    assert_int_equal(rc, 0);
    long frames;
    double pct;
    summary(log, &frames, &pct);
    int rising = 0;
    for (int i = 1; i < nsteps; i++) {
        if (steps[i] < steps[i - 1]) fail_msg("frame %d shows step %ld after a frame of step %ld", i, steps[i], steps[i - 1]);
        rising += steps[i] > steps[i - 1];
    }
    print_message("during 60 steps: %d frames fetched (steps %ld..%ld, %d rises), stats with %d points; the viewer "
                  "rendered %ld frames in %.1f%% of the training time\n",
                  nsteps, nsteps ? steps[0] : -1, nsteps ? steps[nsteps - 1] : -1, rising, stats_points, frames, pct);
    assert_true(nsteps >= 3);
    assert_true(rising >= 2); /* the view refreshes with the current weights */
    assert_true(training_seen);
    assert_true(stats_points >= 5);
    assert_true(frames >= nsteps);
    assert_true(pct >= 0 && pct <= 15.0); /* its share (12%) plus at most a slice */
}

static void test_train_view_no_page(void **state) {
    (void)state;
    scene();
    char run[800], log[800];
    snprintf(run, sizeof run, "%s/nopage", th_tmpdir());
    snprintf(log, sizeof log, "%s/nopage.log", th_tmpdir());
    pid_t pid = train_view(run, 10, log);
    (void)port_of(log, pid);
    assert_int_equal(wait_exit(pid, 300), 0);
    long frames;
    double pct;
    summary(log, &frames, &pct);
    print_message("no page open: %ld frames, %.1f%% of the training time\n", frames, pct);
    assert_int_equal(frames, 0);
    assert_true(pct == 0.0);
    /* the run is an ordinary run */
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "eval --run %s --split test --every 5", run), 0);
    /* a bad viewer option is a usage error before any training */
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "train --data %s --out %s/bad --iters 1 --view --port 99999", g_scene,
                                 th_tmpdir()),
                     2);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "train --data %s --out %s/bad --iters 1 --view --host no-such-host.invalid",
                                 g_scene, th_tmpdir()),
                     2);
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_train_view_live),
        cmocka_unit_test(test_train_view_no_page),
    };
    return cmocka_run_group_tests_name("view_train", tests, NULL, NULL);
}
