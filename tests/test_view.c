/* test_view.c - `clnerf view`, the live viewer: its request parser (in process), its
 * command line, HTTP-level security and bad-input cases through curl (embedded files
 * only, no traversal, loopback Host, the token off loopback, bounded sizes, queue and
 * resolutions, 4xx for malformed requests, stale requests dropped, two pages at once),
 * a frame equal to `clnerf render --poses` of its camera, and the page in a real browser
 * (headless Chromium through python3-selenium: tests/view_browser.py, screenshots kept in
 * $BUILD/test-logs/test_view/). One tiny fast-mode run on a 32 px synth scene is trained
 * for all of them. Under CI=true a missing curl, chromium, chromium-driver or
 * python3-selenium is a failure; elsewhere those tests skip saying what is missing. */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "harness.h"
#include "img/image.h"
#include "util/util.h"
#include "view/query.h"

extern char **environ;

static char g_scene[700], g_run[700], g_out[1 << 16];
static int g_trained = -1;

static const char *bin(void) {
    const char *b = getenv("CLNERF_BIN");
    return b ? b : "./clnerf";
}

/* The tiny run every test views (trained once). */
static void need_run(void) {
    if (g_trained == 1) return;
    if (g_trained == 0) fail_msg("the fixture run could not be trained (see the first test's output)");
    g_trained = 0;
    snprintf(g_scene, sizeof g_scene, "%s/scene", th_tmpdir());
    snprintf(g_run, sizeof g_run, "%s/run", th_tmpdir());
    double t0 = cn_now();
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "synth --out %s --size 32 --views 24", g_scene), 0);
    assert_int_equal(th_run_clif(g_out, sizeof g_out,
                                 "train --data %s --config configs/demo.txt --out %s --iters 30 --N_rand 1024 "
                                 "--i_print 1000 --i_weights 100000",
                                 g_scene, g_run),
                     0);
    print_message("fixture: 32 px synth scene, fast mode trained 30 steps in %.1f s\n", cn_now() - t0);
    g_trained = 1;
}

static int have(const char *cmd) { return th_sh("command -v %s >/dev/null 2>&1", cmd) == 0; }

#define NEED_OR_SKIP(cond, what)                                                                \
    do {                                                                                        \
        if (!(cond)) {                                                                          \
            if (th_is_ci()) fail_msg("%s is missing (required under CI)", what);                \
            print_message("SKIP: %s is missing (Debian: apt-get install %s)\n", what, what);    \
            skip();                                                                             \
        }                                                                                       \
    } while (0)

// ----------------------------------------------------------------------------
// a viewer process

typedef struct Viewer {
    pid_t pid;
    char log[800];
    char url[512];
    int port;
    char token[64];
} Viewer;

/* Viewers still running when the process exits (a test failed half-way) are killed. */
static pid_t g_live[8];

static void kill_live(void) {
    for (int i = 0; i < 8; i++)
        if (g_live[i] > 0) {
            kill(g_live[i], SIGKILL);
            waitpid(g_live[i], NULL, 0);
        }
}

static void track(pid_t pid, int add) {
    static int hooked;
    if (!hooked) { atexit(kill_live); hooked = 1; }
    for (int i = 0; i < 8; i++)
        if (add ? g_live[i] == 0 : g_live[i] == pid) {
            g_live[i] = add ? pid : 0;
            return;
        }
}

/* Starts `clnerf view ARGS` (shell words, printf-style), its output to a log; waits for
 * "view: ready". */
static void viewer_start(Viewer *v, const char *name, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void viewer_start(Viewer *v, const char *name, const char *fmt, ...) {
    char args[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(args, sizeof args, fmt, ap);
    va_end(ap);
    memset(v, 0, sizeof *v);
    snprintf(v->log, sizeof v->log, "%s/%s.log", th_tmpdir(), name);
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "exec '%s' view %s >'%s' 2>&1", bin(), args, v->log);
    char *argv[] = {"sh", "-c", cmd, NULL};
    assert_int_equal(posix_spawn(&v->pid, "/bin/sh", NULL, NULL, argv, environ), 0);
    track(v->pid, 1);
    double t0 = cn_now();
    while (cn_now() - t0 < 120) {
        size_t n = 0;
        char *text = cn_file_exists(v->log) ? cn_read_file(v->log, &n) : NULL;
        cn_errclear();
        if (text) {
            const char *u = strstr(text, "view: http://");
            if (u && strstr(text, "view: ready")) {
                sscanf(u + 6, "%511s", v->url);
                const char *p = strrchr(v->url, ':');
                v->port = p ? atoi(p + 1) : 0;
                const char *t = strstr(v->url, "token=");
                if (t) snprintf(v->token, sizeof v->token, "%s", t + 6);
                free(text);
                return;
            }
            free(text);
        }
        int st;
        if (waitpid(v->pid, &st, WNOHANG) == v->pid) {
            th_sh("cat '%s'", v->log);
            track(v->pid, 0);
            v->pid = 0;
            fail_msg("clnerf view %s exited before it was ready", args);
        }
        usleep(50000);
    }
    fail_msg("clnerf view %s: not ready after 120 s", args);
}

/* SIGTERM, then its exit status (fails after 30 s). */
static int viewer_stop(Viewer *v) {
    if (!v->pid) return -1;
    kill(v->pid, SIGTERM);
    double t0 = cn_now();
    int st = 0;
    while (waitpid(v->pid, &st, WNOHANG) == 0) {
        if (cn_now() - t0 > 30) {
            kill(v->pid, SIGKILL);
            waitpid(v->pid, &st, 0);
            track(v->pid, 0);
            v->pid = 0;
            fail_msg("clnerf view did not stop within 30 s of SIGTERM");
        }
        usleep(20000);
    }
    track(v->pid, 0);
    v->pid = 0;
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

// ----------------------------------------------------------------------------
// curl

static char g_body[1100], g_hdr[1100];

/* curl -s CURLARGS 'http://127.0.0.1:PORT' + target; the body to g_body's file, headers
 * to g_hdr's. Returns the HTTP status (0: no response). */
static int http(const Viewer *v, const char *curlargs, const char *target) {
    snprintf(g_body, sizeof g_body, "%s/body", th_tmpdir());
    snprintf(g_hdr, sizeof g_hdr, "%s/headers", th_tmpdir());
    char code[1100];
    snprintf(code, sizeof code, "%s/code", th_tmpdir());
    th_sh("curl -s -m 60 --path-as-is %s -D '%s' -o '%s' -w '%%{http_code}' 'http://127.0.0.1:%d%s' >'%s' 2>/dev/null",
          curlargs, g_hdr, g_body, v->port, target, code);
    size_t n;
    char *c = cn_read_file(code, &n);
    cn_errclear();
    int rc = c ? atoi(c) : 0;
    free(c);
    return rc;
}

static char *slurp(const char *path, size_t *n) {
    size_t m = 0;
    char *t = cn_read_file(path, &m);
    cn_errclear();
    if (n) *n = m;
    return t ? t : cn_strdup("");
}

/* The value of a response header in g_hdr ("" when absent), case-insensitively. */
static const char *header(const char *name, char *buf, size_t n) {
    char *h = slurp(g_hdr, NULL);
    buf[0] = 0;
    size_t ln = strlen(name);
    for (char *l = strtok(h, "\r\n"); l; l = strtok(NULL, "\r\n"))
        if (!strncasecmp(l, name, ln) && l[ln] == ':') {
            snprintf(buf, n, "%s", l + ln + 1 + (l[ln + 1] == ' '));
            break;
        }
    free(h);
    return buf;
}

static void expect(const Viewer *v, const char *curlargs, const char *target, int want) {
    int got = http(v, curlargs, target);
    if (got != want) {
        char *b = slurp(g_body, NULL);
        fail_msg("%s %s: HTTP %d, expected %d (%.200s)", curlargs, target, got, want, b);
    }
    if (want >= 400) { /* every refusal says why, as JSON */
        char *b = slurp(g_body, NULL);
        if (!strstr(b, "\"error\"")) fail_msg("%s: HTTP %d without an error message: %.200s", target, got, b);
        free(b);
    }
}

// ----------------------------------------------------------------------------
// the parser, in process

static void test_query_parse(void **state) {
    (void)state;
    VwTarget t;
    char err[VW_ERR_MAX];
    const char *ok = "/api/frame?c2w=1,0,0,0,0,0.6,-0.8,-3.2,0,0.8,0.6,2.4,0,0,0,1&w=64&h=48&fl_x=50&fl_y=50&cx=32&cy=24"
                     "&mode=depth&scale=2&client=ab12&seq=9&x=a%20b+c";
    assert_int_equal(vw_parse_target(ok, strlen(ok), &t, err, sizeof err), 0);
    assert_string_equal(t.path, "/api/frame");
    assert_string_equal(vw_arg(&t, "x"), "a b c");
    VwFrameReq r, r2;
    assert_int_equal(vw_parse_frame(&t, &r, err, sizeof err), 0);
    assert_int_equal(r.cam.w, 64);
    assert_int_equal(r.mode, VW_MODE_DEPTH);
    assert_int_equal(r.scale, 2);
    assert_true(r.cam.c2w[7] == -3.2);
    char q[VW_TARGET_MAX];
    strcpy(q, "/f?");
    assert_int_equal(vw_format_frame(&r, q + 3, sizeof q - 3), 0);
    assert_int_equal(vw_parse_target(q, strlen(q), &t, err, sizeof err), 0);
    assert_int_equal(vw_parse_frame(&t, &r2, err, sizeof err), 0);
    assert_memory_equal(r.cam.c2w, r2.cam.c2w, sizeof r.cam.c2w);
    /* refusals: status and a message */
    struct { const char *target; int status; const char *msg; } bad[] = {
        {"", 400, "start with '/'"},
        {"x", 400, "start with '/'"},
        {"/%2e%2e/etc/passwd", 400, "'..'"},
        {"/a//b", 400, "'//'"},
        {"/a\\b", 400, "outside"},
        {"/?a=%zz", 400, "percent"},
        {"/?a=%4", 400, "percent"},
        {"/?a=%00", 400, "percent"},
        {"/?a=1&a=2", 400, "twice"},
        {"/?=1", 400, "key"},
        {"/?a-b=1", 400, "key"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        err[0] = 0;
        int rc = vw_parse_target(bad[i].target, strlen(bad[i].target), &t, err, sizeof err);
        if (rc != bad[i].status || !strstr(err, bad[i].msg))
            fail_msg("'%s': status %d '%s', expected %d with '%s'", bad[i].target, rc, err, bad[i].status, bad[i].msg);
    }
    char *longt = cn_malloc(VW_TARGET_MAX + 10);
    memset(longt, 'a', VW_TARGET_MAX + 9);
    longt[0] = '/';
    assert_int_equal(vw_parse_target(longt, VW_TARGET_MAX + 9, &t, err, sizeof err), 414);
    free(longt);
    const char *M = "c2w=1,0,0,0,0,1,0,0,0,0,1,4,0,0,0,1";
    struct { const char *q; const char *msg; } badf[] = {
        {"w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4", "'c2w' is missing"},
        {"c2w=1,0,0&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4", "12 or 16"},
        {"c2w=1,0,0,0,0,1,0,0,0,0,1,4,0,0,0,1,&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4", "comma"},
        {"c2w=2,0,0,0,0,1,0,0,0,0,1,4,0,0,0,1&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4", "orthonormal"},
        {"c2w=-1,0,0,0,0,1,0,0,0,0,1,4,0,0,0,1&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4", "reflection"},
        {"c2w=1,0,0,0,0,1,0,0,0,0,1,4,0,0,1,1&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4", "bottom row"},
        {"c2w=1,0,0,nan,0,1,0,0,0,0,1,4,0,0,0,1&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4", "not a finite"},
        {"c2w=1,0,0,1e7,0,1,0,0,0,0,1,4,0,0,0,1&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4", "beyond"},
    };
    for (size_t i = 0; i < sizeof badf / sizeof badf[0]; i++) {
        char tq[600];
        snprintf(tq, sizeof tq, "/api/frame?%s", badf[i].q);
        assert_int_equal(vw_parse_target(tq, strlen(tq), &t, err, sizeof err), 0);
        int rc = vw_parse_frame(&t, &r, err, sizeof err);
        if (rc != 400 || !strstr(err, badf[i].msg)) fail_msg("'%s': %d '%s', expected 400 with '%s'", tq, rc, err, badf[i].msg);
    }
    const char *badv[] = {"w=0", "w=4097", "h=-1", "w=1.5", "fl_x=-1", "fl_x=0", "cx=inf", "mode=rgba", "scale=33",
                          "scale=-1", "client=a.b", "client=0123456789012345678901234567890123", "seq=-2"};
    for (size_t i = 0; i < sizeof badv / sizeof badv[0]; i++) {
        char tq[600], key[32];
        snprintf(key, sizeof key, "%.*s", (int)(strchr(badv[i], '=') - badv[i]), badv[i]);
        const char *def[] = {"w=8", "h=8", "fl_x=8", "fl_y=8", "cx=4", "cy=4"};
        int k = snprintf(tq, sizeof tq, "/api/frame?%s&%s", M, badv[i]);
        for (int j = 0; j < 6; j++)
            if (strncmp(def[j], key, strlen(key)) || def[j][strlen(key)] != '=') k += snprintf(tq + k, sizeof tq - k, "&%s", def[j]);
        assert_int_equal(vw_parse_target(tq, strlen(tq), &t, err, sizeof err), 0);
        int rc = vw_parse_frame(&t, &r, err, sizeof err);
        if (rc != 400 || !strstr(err, key)) fail_msg("'%s': %d '%s', expected 400 naming '%s'", tq, rc, err, key);
    }
    /* camera paths */
    const char *path = "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": true, \"frames\": ["
                       "{\"c2w\": [[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]], \"w\": 8, \"h\": 6, \"fl_x\": 8, "
                       "\"fl_y\": 8, \"cx\": 4, \"cy\": 3}]}";
    VwCamera *f = NULL;
    int nf, kf;
    assert_int_equal(vw_parse_path(path, strlen(path), &f, &nf, &kf, err, sizeof err), 0);
    assert_int_equal(nf, 1);
    assert_int_equal(kf, 1);
    assert_int_equal(f[0].h, 6);
    char *back = vw_format_path(f, nf, kf);
    VwCamera *g = NULL;
    int ng, kg;
    assert_int_equal(vw_parse_path(back, strlen(back), &g, &ng, &kg, err, sizeof err), 0);
    assert_memory_equal(f, g, sizeof *f);
    free(back); free(f); free(g);
    const char *badp[] = {"", "[]", "{\"format\": \"x\", \"version\": 1, \"frames\": []}",
                          "{\"format\": \"clnerf-camera-path\", \"version\": 2, \"frames\": []}",
                          "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"frames\": []}",
                          "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"frames\": [{\"c2w\": 1}]}",
                          "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": 1, \"frames\": []}"};
    for (size_t i = 0; i < sizeof badp / sizeof badp[0]; i++) {
        err[0] = 0;
        int rc = vw_parse_path(badp[i], strlen(badp[i]), &f, &nf, &kf, err, sizeof err);
        if (rc != 400 || !err[0] || f) fail_msg("path '%s': %d '%s', expected 400 with a message", badp[i], rc, err);
    }
    assert_true(vw_path_name_ok("my_path-2"));
    assert_false(vw_path_name_ok("../x"));
    assert_false(vw_path_name_ok(""));
    assert_false(vw_path_name_ok("a/b"));
}

// ----------------------------------------------------------------------------
// the command line

static void test_view_cli(void **state) {
    (void)state;
    need_run();
    assert_int_equal(th_run_cli("view", g_out, sizeof g_out), 2);
    assert_non_null(strstr(g_out, "give --run RUN")); /* or --splats FILE.ply --data DIR */
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "view --run %s/nothing", th_tmpdir()), 2);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "view --run %s --port 70000", g_run), 2);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "view --run %s --host no-such-host.invalid --port 0", g_run), 2);
    assert_non_null(strstr(g_out, "cannot resolve"));
    assert_int_equal(th_run_cli("view --help", g_out, sizeof g_out), 0);
    assert_non_null(strstr(g_out, "ssh -L"));
    assert_int_equal(th_run_cli("train --help", g_out, sizeof g_out), 0);
    assert_non_null(strstr(g_out, "--view"));
}

// ----------------------------------------------------------------------------
// HTTP

/* The query of dataset camera `cam` at full size (from /api/info through python3's json). */
static void cam_query(const Viewer *v, int cam, const char *extra, char *q, size_t n) {
    assert_int_equal(http(v, "", "/api/info"), 200);
    char out[1100];
    snprintf(out, sizeof out, "%s/q", th_tmpdir());
    assert_int_equal(th_sh("python3 -c 'import json,sys; c=json.load(open(sys.argv[1]))[\"cameras\"][%d]; "
                           "print(\"c2w=\"+\",\".join(repr(x) for x in c[\"c2w\"])+\"&w=%%d&h=%%d&fl_x=%%r&fl_y=%%r&cx=%%r&cy=%%r\" %% "
                           "(c[\"w\"],c[\"h\"],c[\"fl_x\"],c[\"fl_y\"],c[\"cx\"],c[\"cy\"]), end=\"\")' '%s' >'%s'",
                           cam, g_body, out),
                     0);
    char *t = slurp(out, NULL);
    snprintf(q, n, "/api/frame?%s%s", t, extra);
    free(t);
}

static double psnr_u8(const unsigned char *a, const float *b, size_t n) {
    double se = 0;
    for (size_t i = 0; i < n; i++) {
        double d = a[i] / 255.0 - floor(b[i] * 255.0 + 0.5) / 255.0;
        se += d * d;
    }
    return se == 0 ? INFINITY : -10 * log10(se / n);
}

/* Runs n curl requests at once (the shell's &), each `curl ... URL_i`; their status
 * codes into codes[]. */
static void parallel(const Viewer *v, int n, const char *const *targets, int *codes) {
    char script[1 << 15];
    int k = snprintf(script, sizeof script, "cd '%s' && rm -f par_*; ", th_tmpdir());
    for (int i = 0; i < n; i++)
        k += snprintf(script + k, sizeof script - k,
                      "curl -s -m 90 -o par_body_%d -w '%%{http_code}' 'http://127.0.0.1:%d%s' >par_code_%d & ", i,
                      v->port, targets[i], i);
    snprintf(script + k, sizeof script - k, "wait\n");
    char sf[1100];
    snprintf(sf, sizeof sf, "%s/parallel.sh", th_tmpdir());
    assert_int_equal(cn_write_atomic(sf, script, strlen(script)), 0);
    assert_int_equal(th_sh("sh '%s'", sf), 0);
    for (int i = 0; i < n; i++) {
        char p[1100];
        snprintf(p, sizeof p, "%s/par_code_%d", th_tmpdir(), i);
        char *c = slurp(p, NULL);
        codes[i] = atoi(c);
        free(c);
    }
}

static void test_view_http(void **state) {
    (void)state;
    need_run();
    NEED_OR_SKIP(have("curl"), "curl");
    NEED_OR_SKIP(have("python3"), "python3");
    Viewer v;
    viewer_start(&v, "http", "--run '%s' --port 0", g_run);
    char h[2048], q[4096], t[4200];
    /* a port in use is a runtime failure with a one-line message */
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "view --run %s --port %d", g_run, v.port), 1);
    assert_non_null(strstr(g_out, "cannot listen on 127.0.0.1 port"));

    /* the embedded page, and nothing else */
    expect(&v, "", "/", 200);
    char *b = slurp(g_body, NULL);
    assert_non_null(strstr(b, "<title>clnerf view</title>"));
    free(b);
    assert_non_null(strstr(header("Content-Security-Policy", h, sizeof h), "default-src 'self'"));
    assert_string_equal(header("X-Content-Type-Options", h, sizeof h), "nosniff");
    expect(&v, "", "/index.html", 200);
    expect(&v, "", "/app.js", 200);
    assert_non_null(strstr(header("Content-Type", h, sizeof h), "javascript"));
    expect(&v, "", "/style.css", 200);
    const char *absent[] = {"/web/app.js", "/README.md", "/etc/passwd", "/index.htm", "/api", "/api/", "/kernels/rays.cl",
                            "/favicon.ico", "/app.js/", "/Makefile"};
    for (size_t i = 0; i < sizeof absent / sizeof absent[0]; i++) expect(&v, "", absent[i], 404);
    const char *traversal[] = {"/../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/api/../../README.md", "/a//b",
                               "/%2F%2Fetc", "/app.js%00.html", "/ap%zz"};
    for (size_t i = 0; i < sizeof traversal / sizeof traversal[0]; i++) expect(&v, "", traversal[i], 400);

    /* loopback only answers loopback names (no DNS rebinding); methods */
    expect(&v, "-H 'Host: evil.example'", "/api/info", 403);
    expect(&v, "-H 'Host: evil.example:7007'", "/", 403);
    expect(&v, "-H 'Host: localhost:7007'", "/api/info", 200);
    expect(&v, "-H 'Host: 127.0.0.9'", "/api/info", 200);
    expect(&v, "-H 'Host: [::1]:80'", "/api/info", 200);
    expect(&v, "-X DELETE", "/", 405);
    expect(&v, "-X PUT -d x", "/api/path?name=a", 405);
    expect(&v, "-X POST -H 'X-Clnerf: 1' -d x", "/api/frame", 405);

    /* bounded request targets: ours (4096 bytes) and libmicrohttpd's (its memory limit) */
    memset(t, 'a', sizeof t);
    memcpy(t, "/?x=", 4);
    t[4150] = 0;
    expect(&v, "", t, 414);
    char *huge = cn_malloc(200001);
    memset(huge, 'b', 200000);
    memcpy(huge, "/?y=", 4);
    huge[200000] = 0;
    char hf[1100];
    snprintf(hf, sizeof hf, "%s/huge", th_tmpdir());
    assert_int_equal(cn_write_atomic(hf, huge, 200000), 0);
    free(huge);
    th_sh("curl -s -m 30 -o /dev/null -w '%%{http_code}' \"http://127.0.0.1:%d$(cat '%s')\" >'%s/code' 2>/dev/null", v.port, hf,
          th_tmpdir());
    char cf[1100];
    snprintf(cf, sizeof cf, "%s/code", th_tmpdir());
    b = slurp(cf, NULL);
    int code = atoi(b);
    free(b);
    print_message("a 200 kB request target: HTTP %d (0: the connection was closed)\n", code);
    assert_true(code == 0 || (code >= 400 && code < 500));
    expect(&v, "", "/api/info", 200);

    /* malformed HTTP: garbage, a NUL, an idle half-open connection; the server keeps answering */
    th_sh("timeout 5 bash -c 'printf \"GARBAGE\\r\\n\\r\\n\" >/dev/tcp/127.0.0.1/%d' 2>/dev/null", v.port);
    th_sh("timeout 5 bash -c 'printf \"GET /\\0x HTTP/1.1\\r\\nHost: localhost\\r\\n\\r\\n\" >/dev/tcp/127.0.0.1/%d' 2>/dev/null", v.port);
    th_sh("timeout 5 bash -c 'printf \"GET / HTTP/1.1\\r\\nHost: localhost\\r\\nContent-Length: -5\\r\\n\\r\\n\" >/dev/tcp/127.0.0.1/%d' 2>/dev/null", v.port);
    th_sh("(timeout 8 bash -c 'exec 3<>/dev/tcp/127.0.0.1/%d; sleep 8' &) 2>/dev/null", v.port);
    expect(&v, "", "/api/info", 200);
    expect(&v, "", "/api/stats", 200);
    b = slurp(g_body, NULL);
    assert_non_null(strstr(b, "\"train\":[[1,"));
    free(b);

    /* frames: malformed ones are 400; a good one is the raw RGB of its size, with its camera */
    const char *badq[] = {"/api/frame", "/api/frame?c2w=1,2,3", "/api/frame?c2w=1,0,0,0,0,1,0,0,0,0,1,4&w=4097&h=8&fl_x=8&fl_y=8&cx=4&cy=4",
                          "/api/frame?c2w=1,0,0,0,0,1,0,0,0,0,1,4&w=8&h=0&fl_x=8&fl_y=8&cx=4&cy=4",
                          "/api/frame?c2w=1,0,0,0,0,1,0,0,0,0,1,4&w=8&h=8&fl_x=nan&fl_y=8&cx=4&cy=4",
                          "/api/frame?c2w=1,1,0,0,0,1,0,0,0,0,1,4&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4",
                          "/api/frame?c2w=1,0,0,0,0,1,0,0,0,0,1,4&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4&mode=x",
                          "/api/frame?c2w=1,0,0,0,0,1,0,0,0,0,1,4&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4&scale=99",
                          "/api/frame?c2w=1,0,0,0,0,1,0,0,0,0,1,4&w=8&w=8&h=8&fl_x=8&fl_y=8&cx=4&cy=4",
                          "/api/gt", "/api/gt?cam=-1", "/api/gt?cam=99999", "/api/gt?cam=1x"};
    for (size_t i = 0; i < sizeof badq / sizeof badq[0]; i++) expect(&v, "", badq[i], 400);
    cam_query(&v, 0, "&scale=1&client=t1", q, sizeof q);
    expect(&v, "", q, 200);
    size_t n;
    unsigned char *px = (unsigned char *)slurp(g_body, &n);
    int fw = atoi(header("X-Frame-W", h, sizeof h)), fh = atoi(header("X-Frame-H", h, sizeof h));
    assert_int_equal(fw, 32);
    assert_int_equal(fh, 32);
    assert_int_equal(n, (size_t)fw * fh * 3);
    assert_non_null(strstr(header("X-Camera", h, sizeof h), "\"fl_x\""));
    /* ... and equals clnerf render --poses of the same camera */
    char pf[1100], rd[1100], png[1200];
    snprintf(pf, sizeof pf, "%s/pose.json", th_tmpdir());
    snprintf(rd, sizeof rd, "%s/render_ref", th_tmpdir());
    assert_int_equal(http(&v, "", "/api/info"), 200);
    assert_int_equal(th_sh("cp '%s' '%s/info.json'", g_body, th_tmpdir()), 0);
    assert_int_equal(th_sh("python3 -c 'import json,sys; c=json.load(open(sys.argv[1]))[\"cameras\"][0]; "
                           "json.dump({\"format\": \"klevr\", \"cameras\": [{\"name\": \"cam0.png\", \"split\": \"test\", \"frame\": 0, "
                           "\"width\": c[\"w\"], \"height\": c[\"h\"], \"fx\": c[\"fl_x\"], \"fy\": c[\"fl_y\"], \"cx\": c[\"cx\"], "
                           "\"cy\": c[\"cy\"], \"c2w\": [c[\"c2w\"][4*r:4*r+4] for r in range(4)]}]}, open(sys.argv[2], \"w\"))' "
                           "'%s/info.json' '%s'",
                           th_tmpdir(), pf),
                     0);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "render --run %s --poses %s --split test --out %s", g_run, pf, rd), 0);
    snprintf(png, sizeof png, "%s/cam0.png", rd);
    Image im;
    assert_int_equal(img_read(png, &im), 0);
    assert_int_equal(im.w, fw);
    assert_int_equal(im.c >= 3, 1);
    float *rgb = cn_malloc((size_t)fw * fh * 3 * sizeof(float));
    for (int i = 0; i < fw * fh; i++)
        for (int k = 0; k < 3; k++) rgb[3 * i + k] = im.px[(size_t)i * im.c + k];
    double p = psnr_u8(px, rgb, (size_t)fw * fh * 3);
    print_message("frame of camera 0 against clnerf render --poses: PSNR %.2f dB\n", p);
    assert_true(p >= 40);
    free(rgb);
    img_free(&im);
    free(px);
    /* scale 2 halves it; a preview (scale 0) is no larger than the frame; depth and opacity */
    cam_query(&v, 0, "&scale=2&client=t1&mode=depth", q, sizeof q);
    expect(&v, "", q, 200);
    assert_int_equal(atoi(header("X-Frame-W", h, sizeof h)), 16);
    assert_true(atof(header("X-Depth-Far", h, sizeof h)) > atof(header("X-Depth-Near", h, sizeof h)));
    cam_query(&v, 0, "&scale=0&client=t1&mode=opacity", q, sizeof q);
    expect(&v, "", q, 200);
    assert_true(atoi(header("X-Frame-W", h, sizeof h)) <= 32);
    expect(&v, "", "/api/gt?cam=0", 200);
    free(slurp(g_body, &n));
    assert_int_equal(n, 32 * 32 * 3);

    /* two pages at once: both get their frames */
    char qa[4096], qb[4096];
    cam_query(&v, 1, "&scale=1&client=pageA", qa, sizeof qa);
    cam_query(&v, 2, "&scale=1&client=pageB", qb, sizeof qb);
    const char *two[] = {qa, qb};
    int codes[32];
    parallel(&v, 2, two, codes);
    assert_int_equal(codes[0], 200);
    assert_int_equal(codes[1], 200);

    /* a newer request of a page drops its older one (409), the newer is answered */
    char slow[8400], fast[8400];
    cam_query(&v, 3, "&scale=1&client=pageC&seq=1", slow, sizeof slow);
    char *wpos = strstr(slow, "&w=32&h=32");
    assert_non_null(wpos);
    {   /* the slow one at 512x512 (its intrinsics scaled) */
        char rest[4096];
        snprintf(rest, sizeof rest, "%.4000s", slow);
        double fx, fy, cx, cy;
        char *a = strstr(rest, "&fl_x=");
        assert_int_equal(sscanf(a, "&fl_x=%lf&fl_y=%lf&cx=%lf&cy=%lf", &fx, &fy, &cx, &cy), 4);
        *strstr(rest, "&w=") = 0;
        snprintf(slow, sizeof slow, "%s&w=512&h=512&fl_x=%.17g&fl_y=%.17g&cx=%.17g&cy=%.17g&scale=1&client=pageC&seq=1", rest,
                 fx * 16, fy * 16, cx * 16, cy * 16);
    }
    cam_query(&v, 4, "&scale=4&client=pageC&seq=2", fast, sizeof fast);
    char script[20000];
    snprintf(script, sizeof script,
             "cd '%s' && (curl -s -m 90 -o /dev/null -w '%%{http_code}' 'http://127.0.0.1:%d%s' >stale_a &) && sleep 0.7 && "
             "curl -s -m 90 -o /dev/null -w '%%{http_code}' 'http://127.0.0.1:%d%s' >stale_b && "
             "for i in $(seq 100); do [ -s stale_a ] && break; sleep 0.1; done",
             th_tmpdir(), v.port, slow, v.port, fast);
    assert_int_equal(th_sh("%s", script), 0);
    char sa[1100], sb[1100];
    snprintf(sa, sizeof sa, "%s/stale_a", th_tmpdir());
    snprintf(sb, sizeof sb, "%s/stale_b", th_tmpdir());
    char *ca = slurp(sa, NULL), *cb = slurp(sb, NULL);
    print_message("a page's 512x512 frame, then its newer request: HTTP %s then %s\n", ca, cb);
    assert_string_equal(ca, "409");
    assert_string_equal(cb, "200");
    free(ca);
    free(cb);

    /* the render queue is bounded: 30 pages at once get 200 or 503 (queue full), never a hang */
    char *many[30];
    for (int i = 0; i < 30; i++) {
        char extra[64];
        snprintf(extra, sizeof extra, "&scale=1&client=many%d", i);
        many[i] = cn_malloc(4096);
        cam_query(&v, i % 10, extra, many[i], 4096);
        char *w = strstr(many[i], "&w=32&h=32&fl_x="); /* 64x64 each: a bit of work */
        assert_non_null(w);
        double fx, fy, cx, cy;
        assert_int_equal(sscanf(w, "&w=32&h=32&fl_x=%lf&fl_y=%lf&cx=%lf&cy=%lf", &fx, &fy, &cx, &cy), 4);
        snprintf(w, 4096 - (size_t)(w - many[i]), "&w=64&h=64&fl_x=%.17g&fl_y=%.17g&cx=%.17g&cy=%.17g%s", 2 * fx, 2 * fy, 2 * cx,
                 2 * cy, extra);
    }
    parallel(&v, 30, (const char *const *)many, codes);
    int n200 = 0, n503 = 0;
    for (int i = 0; i < 30; i++) {
        n200 += codes[i] == 200;
        n503 += codes[i] == 503;
        free(many[i]);
    }
    print_message("30 pages at once: %d answered, %d told the queue is full\n", n200, n503);
    assert_int_equal(n200 + n503, 30);
    assert_true(n200 >= 1);
    assert_true(n503 >= 1);
    expect(&v, "", "/api/info", 200);

    /* camera paths: the header against cross-site posts, bounded bodies, checked contents */
    char body[1100], big[1100];
    snprintf(body, sizeof body, "%s/path.json", th_tmpdir());
    snprintf(big, sizeof big, "%s/big.json", th_tmpdir());
    FILE *f = fopen(body, "w");
    fprintf(f, "{\"format\": \"clnerf-camera-path\", \"version\": 1, \"keyframes\": true, \"frames\": ["
               "{\"c2w\": [[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]], \"w\": 32, \"h\": 32, \"fl_x\": 40, \"fl_y\": 40, \"cx\": 16, \"cy\": 16},"
               "{\"c2w\": [[0,0,1,4],[0,1,0,0],[-1,0,0,0],[0,0,0,1]], \"w\": 32, \"h\": 32, \"fl_x\": 40, \"fl_y\": 40, \"cx\": 16, \"cy\": 16}]}");
    fclose(f);
    th_sh("head -c 2000000 /dev/zero | tr '\\0' ' ' >'%s'", big);
    char a[2400];
    snprintf(a, sizeof a, "-X POST --data-binary @'%s'", body);
    expect(&v, a, "/api/path?name=p1", 403);
    snprintf(a, sizeof a, "-X POST -H 'X-Clnerf: 1' --data-binary @'%s'", body);
    expect(&v, a, "/api/path?name=../p1", 400);
    expect(&v, a, "/api/path", 400);
    expect(&v, "-X POST -H 'X-Clnerf: 1' -d '{\"format\": 1'", "/api/path?name=p1", 400);
    expect(&v, "-X POST -H 'X-Clnerf: 1' -d '{\"format\": \"clnerf-camera-path\", \"version\": 1, \"frames\": [{\"c2w\": 3}]}'",
           "/api/path?name=p1", 400);
    snprintf(a, sizeof a, "-X POST -H 'X-Clnerf: 1' --data-binary @'%s'", big);
    expect(&v, a, "/api/path?name=p1", 413);
    snprintf(a, sizeof a, "-X POST -H 'X-Clnerf: 1' -H 'Transfer-Encoding: chunked' --data-binary @'%s'", big);
    code = http(&v, a, "/api/path?name=p1"); /* no length given: cut off at the bound */
    assert_true(code == 413 || code == 0);
    snprintf(a, sizeof a, "-X POST -H 'X-Clnerf: 1' --data-binary @'%s'", body);
    expect(&v, a, "/api/path?name=p1", 200);
    char saved[1200];
    snprintf(saved, sizeof saved, "%s/paths/p1.json", g_run);
    char *sv = slurp(saved, &n);
    VwCamera *frames = NULL;
    int nf = 0, kf = 0;
    char err[VW_ERR_MAX];
    assert_int_equal(vw_parse_path(sv, n, &frames, &nf, &kf, err, sizeof err), 0);
    assert_int_equal(nf, 2);
    assert_int_equal(kf, 1);
    assert_true(frames[1].c2w[3] == 4);
    free(frames);
    free(sv);
    expect(&v, "", "/api/info", 200);

    assert_int_equal(viewer_stop(&v), 0);
    b = slurp(v.log, NULL);
    assert_non_null(strstr(b, "view: stopped by signal 15"));
    free(b);
}

// ----------------------------------------------------------------------------
// a vanilla run (issue 33)

#define VANILLA "--netdepth 2 --netwidth 32 --netdepth_fine 2 --netwidth_fine 32 --skips [0] --multires 4 " \
                "--multires_views 2 --N_samples 16 --N_importance 16 --N_rand 256 --i_print 1000 --seed 3"

/* The frame of /api/info's first test camera at scale 1 against `clnerf render --run RUN
 * --split test --max-views 1` (the same camera): the PSNR of one to the other. */
static double frame_vs_split_render(const Viewer *v, const char *run, const char *tag) {
    char h[2048], q[4096], pick[1100], rd[1100], png[1400];
    assert_int_equal(http(v, "", "/api/info"), 200);
    snprintf(pick, sizeof pick, "%s/pick", th_tmpdir());
    assert_int_equal(th_sh("python3 -c 'import json,sys; c=json.load(open(sys.argv[1]))[\"cameras\"]; "
                           "i=[k for k in range(len(c)) if c[k][\"split\"]==\"test\"][0]; print(i, c[i][\"name\"], end=\"\")' "
                           "'%s' >'%s'", g_body, pick),
                     0);
    char *t = slurp(pick, NULL), name[600] = "";
    int cam = -1;
    assert_int_equal(sscanf(t, "%d %599s", &cam, name), 2);
    free(t);
    cam_query(v, cam, "&scale=1&client=vs", q, sizeof q);
    expect(v, "", q, 200);
    size_t n;
    unsigned char *px = (unsigned char *)slurp(g_body, &n);
    int fw = atoi(header("X-Frame-W", h, sizeof h)), fh = atoi(header("X-Frame-H", h, sizeof h));
    assert_int_equal(n, (size_t)fw * fh * 3);
    snprintf(rd, sizeof rd, "%s/render_%s", th_tmpdir(), tag);
    assert_int_equal(th_run_clif(g_out, sizeof g_out, "render --run %s --split test --max-views 1 --out %s", run, rd), 0);
    snprintf(png, sizeof png, "%s/%s", rd, name);
    Image im;
    if (img_read(png, &im) != 0) fail_msg("%s: %s", png, cn_errmsg());
    if (im.w != fw || im.h != fh) fail_msg("%s: camera %d (%s): the viewer's frame is %dx%d, the render %dx%d", tag, cam, name, fw, fh, im.w, im.h);
    float *rgb = cn_malloc((size_t)fw * fh * 3 * sizeof(float));
    for (int i = 0; i < fw * fh; i++)
        for (int k = 0; k < 3; k++) rgb[3 * i + k] = im.px[(size_t)i * im.c + k];
    double p = psnr_u8(px, rgb, (size_t)fw * fh * 3);
    print_message("%s: the viewer's frame of test camera %d (%s, %dx%d) against clnerf render --split test: PSNR %.2f dB\n", tag,
                  cam, name, fw, fh, p);
    free(rgb);
    img_free(&im);
    free(px);
    return p;
}

/* `clnerf view` of vanilla runs (a KLEVR scene; an LLFF one, forward-facing with NDC rays):
 * the run is served (info, curves, ground truth), frames equal clnerf render's, depth and
 * opacity, quick previews. */
static void test_view_vanilla(void **state) {
    (void)state;
    NEED_OR_SKIP(have("curl"), "curl");
    NEED_OR_SKIP(have("python3"), "python3");
    const struct { const char *format, *extra; } runs[] = {{"klevr", ""}, {"llff", "--factor 1"}};
    for (size_t r = 0; r < sizeof runs / sizeof runs[0]; r++) {
        char sc[800], run[800], h[2048], q[4096];
        snprintf(sc, sizeof sc, "%s/vscene_%s", th_tmpdir(), runs[r].format);
        snprintf(run, sizeof run, "%s/vrun_%s", th_tmpdir(), runs[r].format);
        double t0 = cn_now();
        assert_int_equal(th_run_clif(g_out, sizeof g_out, "synth --out %s --format %s --size 32 --views 24 --quiet", sc,
                                     runs[r].format), 0);
        assert_int_equal(th_run_clif(g_out, sizeof g_out, "train --data %s --out %s --iters 20 %s " VANILLA, sc, run,
                                     runs[r].extra), 0);
        print_message("vanilla %s run: 20 steps in %.1f s\n", runs[r].format, cn_now() - t0);
        Viewer v;
        viewer_start(&v, runs[r].format, "--run '%s' --port 0", run);
        expect(&v, "", "/", 200);
        expect(&v, "", "/api/info", 200);
        char *b = slurp(g_body, NULL);
        assert_non_null(strstr(b, "\"model\":\"nerf\""));
        free(b);
        expect(&v, "", "/api/stats", 200);
        b = slurp(g_body, NULL);
        assert_non_null(strstr(b, "\"train\":[[1,"));
        assert_non_null(strstr(b, "\"step\":20"));
        free(b);
        double p = frame_vs_split_render(&v, run, runs[r].format);
        assert_true(p >= 40);
        cam_query(&v, 0, "&scale=1&client=v1&mode=depth", q, sizeof q);
        expect(&v, "", q, 200);
        double near = atof(header("X-Depth-Near", h, sizeof h)), far = atof(header("X-Depth-Far", h, sizeof h));
        print_message("%s: depth frame, colour range %g..%g\n", runs[r].format, near, far);
        assert_true(far > near);
        cam_query(&v, 0, "&scale=2&client=v1&mode=opacity", q, sizeof q);
        expect(&v, "", q, 200);
        assert_int_equal(atoi(header("X-Frame-W", h, sizeof h)), 16);
        cam_query(&v, 1, "&scale=0&client=v1", q, sizeof q); /* a quick frame while the camera moves */
        expect(&v, "", q, 200);
        int pw = atoi(header("X-Frame-W", h, sizeof h));
        assert_true(pw >= 1 && pw <= 32);
        expect(&v, "", "/api/gt?cam=0", 200);
        assert_int_equal(viewer_stop(&v), 0);
    }
}

/* Off loopback: every request carries the printed random token (or the page's cookie). */
static void test_view_token(void **state) {
    (void)state;
    need_run();
    NEED_OR_SKIP(have("curl"), "curl");
    Viewer v;
    viewer_start(&v, "token", "--run '%s' --port 0 --host 0.0.0.0", g_run);
    assert_int_equal(strlen(v.token), 32);
    print_message("off loopback: %s\n", v.url);
    expect(&v, "", "/", 403);
    expect(&v, "", "/app.js", 403);
    expect(&v, "", "/api/info", 403);
    expect(&v, "", "/api/info?token=0123456789abcdef0123456789abcdef", 403);
    char t[256], c[300], h[256];
    snprintf(t, sizeof t, "/api/info?token=%.31s", v.token);
    expect(&v, "", t, 403);
    snprintf(t, sizeof t, "/?token=%s", v.token);
    expect(&v, "-H 'Host: evil.example'", t, 200); /* the token, not the Host, decides here */
    assert_non_null(strstr(header("Set-Cookie", h, sizeof h), "HttpOnly"));
    snprintf(c, sizeof c, "-H 'Cookie: clnerf_token=%s'", v.token);
    expect(&v, c, "/app.js", 200);
    expect(&v, c, "/api/info", 200);
    expect(&v, "-H 'Cookie: clnerf_token=nope'", "/api/info", 403);
    snprintf(t, sizeof t, "/api/frame?token=%s", v.token);
    expect(&v, "", t, 400);
    assert_int_equal(viewer_stop(&v), 0);
}

/* The page in headless Chromium (tests/view_browser.py). */
static void test_view_browser(void **state) {
    (void)state;
    need_run();
    NEED_OR_SKIP(access("/usr/bin/python3", X_OK) == 0, "python3");
    NEED_OR_SKIP(have("chromium"), "chromium");
    NEED_OR_SKIP(have("chromedriver"), "chromium-driver");
    NEED_OR_SKIP(th_sh("/usr/bin/python3 -c 'import selenium' 2>/dev/null") == 0, "python3-selenium");
    const char *build = getenv("BUILD");
    char logdir[1024];
    snprintf(logdir, sizeof logdir, "%s/test-logs/test_view", build && build[0] ? build : "build");
    double t0 = cn_now();
    int rc = th_sh("/usr/bin/python3 tests/view_browser.py --bin '%s' --run '%s' --out '%s' 2>&1", bin(), g_run, logdir);
    int st = WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
    print_message("browser test: exit %d in %.1f s; screenshots in %s/\n", st, cn_now() - t0, logdir);
    if (st == 77) {
        if (th_is_ci()) fail_msg("the browser test's dependencies are missing (required under CI)");
        skip();
    }
    assert_int_equal(st, 0);
    char shot[1100];
    snprintf(shot, sizeof shot, "%s/view_browser.png", logdir);
    assert_true(cn_file_exists(shot));
}

int main(void) {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_query_parse),
        cmocka_unit_test(test_view_cli),
        cmocka_unit_test(test_view_http),
        cmocka_unit_test(test_view_token),
        cmocka_unit_test(test_view_vanilla),
        cmocka_unit_test(test_view_browser),
    };
    return cmocka_run_group_tests_name("view", tests, NULL, NULL);
}
