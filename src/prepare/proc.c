/* proc.c - child programs for `clnerf prepare` (COLMAP, ffmpeg): started with
 * fork/exec in their own process group, output to the log and parsed line by line
 * for progress, interrupted cleanly with clnerf; the progress bar of a stage. */
#define _POSIX_C_SOURCE 200809L
#define _XOPEN_SOURCE 700
#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include "../train/progress.h"
#include "../util/util.h"
#include "prepare.h"

// ---------------------------------------------------------------------------
// $PATH

const char *prep_which(const char *name, char *buf, size_t n) {
    if (strchr(name, '/')) {
        if (access(name, X_OK) != 0) return NULL;
        snprintf(buf, n, "%s", name);
        return buf;
    }
    const char *path = getenv("PATH");
    if (!path || !*path) path = "/usr/local/bin:/usr/bin:/bin";
    const char *p = path;
    while (*p) {
        const char *e = strchr(p, ':');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (len > 0 && len + strlen(name) + 2 <= n) {
            snprintf(buf, n, "%.*s/%s", (int)len, p, name);
            struct stat st;
            if (stat(buf, &st) == 0 && S_ISREG(st.st_mode) && access(buf, X_OK) == 0) return buf;
        }
        if (!e) break;
        p = e + 1;
    }
    return NULL;
}

// ---------------------------------------------------------------------------
// signals

static volatile sig_atomic_t g_interrupted;
static volatile pid_t g_child_pgid;

static void on_signal(int sig) {
    g_interrupted = sig;
    if (g_child_pgid > 0) kill(-g_child_pgid, SIGTERM);
}

void prep_signals_install(void) {
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGHUP, &sa, NULL);
}

int prep_interrupted(void) { return g_interrupted != 0; }

// ---------------------------------------------------------------------------
// running

int prep_exec(char *const argv[], FILE *log, void (*on_line)(const char *line, void *arg), void *arg) {
    if (log) {
        fprintf(log, "\n$");
        for (int i = 0; argv[i]; i++) fprintf(log, " %s", argv[i]);
        fprintf(log, "\n");
        fflush(log);
    }
    int fd[2];
    if (pipe(fd) != 0) return -1;
    fflush(stdout);
    fflush(stderr);
    pid_t pid = fork();
    if (pid < 0) {
        close(fd[0]);
        close(fd[1]);
        return -1;
    }
    if (pid == 0) {
        setpgid(0, 0);
        dup2(fd[1], 1);
        dup2(fd[1], 2);
        close(fd[0]);
        close(fd[1]);
        int devnull = open("/dev/null", O_RDONLY);
        if (devnull >= 0) { dup2(devnull, 0); close(devnull); }
        setenv("QT_QPA_PLATFORM", "offscreen", 1);
        execvp(argv[0], argv);
        fprintf(stderr, "cannot run %s: %s\n", argv[0], strerror(errno));
        _exit(127);
    }
    setpgid(pid, pid);
    g_child_pgid = pid;
    if (g_interrupted) kill(-pid, SIGTERM);
    close(fd[1]);
    FILE *in = fdopen(fd[0], "r");
    char line[4096];
    size_t len = 0;
    int c;
    /* lines end at '\n' or '\r' (ffmpeg and COLMAP redraw some lines) */
    while (in && (c = fgetc(in)) != EOF) {
        if (c != '\n' && c != '\r' && len + 1 < sizeof line) {
            line[len++] = (char)c;
            continue;
        }
        if (c != '\n' && c != '\r') continue; /* an over-long line: the rest is dropped */
        line[len] = 0;
        if (len) {
            if (log) fprintf(log, "%s\n", line);
            if (on_line) on_line(line, arg);
        }
        len = 0;
    }
    if (len) {
        line[len] = 0;
        if (log) fprintf(log, "%s\n", line);
        if (on_line) on_line(line, arg);
    }
    if (in) fclose(in);
    else close(fd[0]);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {}
    g_child_pgid = 0;
    if (log) fflush(log);
    if (WIFEXITED(status)) return WEXITSTATUS(status);
    if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
    return -1;
}

typedef struct {
    char *buf;
    size_t n, at;
} Capture;

static void capture_line(const char *line, void *arg) {
    Capture *c = arg;
    size_t l = strlen(line);
    if (c->at + l + 2 > c->n) return;
    memcpy(c->buf + c->at, line, l);
    c->at += l;
    c->buf[c->at++] = '\n';
    c->buf[c->at] = 0;
}

int prep_capture(char *const argv[], char *buf, size_t n) {
    Capture c = {buf, n, 0};
    if (n) buf[0] = 0;
    return prep_exec(argv, NULL, capture_line, &c);
}

// ---------------------------------------------------------------------------
// removing a tree

static int rm_entry(const char *path, const struct stat *st, int flag, struct FTW *ftw) {
    (void)st; (void)flag; (void)ftw;
    return remove(path);
}

void prep_rm_tree(const char *path) {
    struct stat st;
    if (lstat(path, &st) == 0) (void)nftw(path, rm_entry, 16, FTW_DEPTH | FTW_PHYS);
}

// ---------------------------------------------------------------------------
// the bar

void prep_bar_start(PrepBar *b, const char *label, int stage, int nstages, long total) {
    memset(b, 0, sizeof *b);
    b->label = label;
    b->stage = stage;
    b->nstages = nstages;
    b->total = total;
    b->t0 = cn_now();
    b->tty = isatty(1);
    prep_bar_set(b, 0);
}

static void bar_line(const PrepBar *b, char *buf, size_t n) {
    double el = cn_now() - b->t0;
    char e1[32], e2[32];
    int w = 24, k = b->total > 0 ? (int)(w * (double)b->done / (double)b->total) : 0;
    char bar[32];
    for (int i = 0; i < w; i++) bar[i] = i < k ? '#' : '.';
    bar[w] = 0;
    double eta = b->done > 0 && b->total > 0 ? el / (double)b->done * (double)(b->total - b->done) : -1;
    snprintf(buf, n, "[%d/%d] %-10s [%s] %5ld/%-5ld %s elapsed, ETA %s", b->stage, b->nstages, b->label, bar, b->done,
             b->total, progress_hms(el, e1, sizeof e1), progress_hms(eta, e2, sizeof e2));
}

void prep_bar_set(PrepBar *b, long done) {
    if (done > b->total) done = b->total;
    if (done < 0) done = 0;
    b->done = done;
    double now = cn_now();
    char line[256];
    if (b->tty) {
        if (now - b->last_draw < 0.1 && done < b->total && done > 0) return;
        b->last_draw = now;
        bar_line(b, line, sizeof line);
        printf("\r%s", line);
        fflush(stdout);
        return;
    }
    int q = b->total > 0 ? (int)(4 * done / b->total) : 0;
    if (done > 0 && q > b->quarter && q < 4) {
        b->quarter = q;
        bar_line(b, line, sizeof line);
        printf("%s\n", line);
        fflush(stdout);
    }
}

void prep_bar_end(PrepBar *b, const char *summary) {
    char line[256], e1[32];
    if (b->tty) printf("\r%*s\r", 100, "");
    snprintf(line, sizeof line, "[%d/%d] %-10s done in %s: %s", b->stage, b->nstages, b->label,
             progress_hms(cn_now() - b->t0, e1, sizeof e1), summary);
    printf("%s\n", line);
    fflush(stdout);
}
