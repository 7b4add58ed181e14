/* runlock.c - see runlock.h: flock(2) on RUN/.lock, its record, and the holder's
 * description when the lock is taken. */
#define _GNU_SOURCE /* flock, gethostname */
#include "runlock.h"

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <time.h>
#include <unistd.h>

#include "../mpi/par.h"
#include "../util/util.h"

#define PATHN 4096
#define RECORDN 1024
#define MAXHELD 4

/* The locks this process holds. */
typedef struct Held {
    int refs, fd;
    dev_t dev;          /* the directory's */
    ino_t ino;
    char dir[PATHN], path[PATHN];
    char made[PATHN];   /* the outermost directory runlock_take created ("" none) */
} Held;
static Held g_held[MAXHELD];

static Held *find_held(const struct stat *st) {
    for (int i = 0; i < MAXHELD; i++)
        if (g_held[i].refs > 0 && g_held[i].dev == st->st_dev && g_held[i].ino == st->st_ino) return &g_held[i];
    return NULL;
}

// ---------------------------------------------------------------------------
// the record

/* /proc/PID/cmdline (or this process's, pid 0) as one line of words, at most n - 1 bytes. */
static void cmdline_of(long pid, char *buf, size_t n) {
    char p[64];
    if (pid > 0) snprintf(p, sizeof p, "/proc/%ld/cmdline", pid);
    else snprintf(p, sizeof p, "/proc/self/cmdline");
    buf[0] = 0;
    FILE *f = fopen(p, "rb");
    if (!f) return;
    size_t len = fread(buf, 1, n - 1, f);
    fclose(f);
    buf[len] = 0;
    while (len > 0 && buf[len - 1] == 0) len--; /* the last word's NUL */
    for (size_t i = 0; i < len; i++)
        if (buf[i] == 0 || buf[i] == '\n' || buf[i] == '\r') buf[i] = ' ';
    buf[len] = 0;
    /* the program by its base name: "clnerf train ...", not the build path */
    char *sp = strchr(buf, ' '), *sl = buf;
    for (char *q = buf; *q && (!sp || q < sp); q++)
        if (*q == '/') sl = q + 1;
    if (sl != buf) memmove(buf, sl, strlen(sl) + 1);
}

static void host_name(char *buf, size_t n) {
    if (gethostname(buf, n) != 0) snprintf(buf, n, "?");
    buf[n - 1] = 0;
    for (char *q = buf; *q; q++)
        if (*q == ' ' || *q == '\n') *q = '_';
}

static void write_record(int fd) {
    char host[256], cmd[600], when[64], rec[RECORDN];
    host_name(host, sizeof host);
    cmdline_of(0, cmd, sizeof cmd);
    time_t t = time(NULL);
    struct tm tm;
    gmtime_r(&t, &tm);
    strftime(when, sizeof when, "%Y-%m-%d %H:%M:%S UTC", &tm);
    int len = snprintf(rec, sizeof rec, "pid %ld\nhost %s\nstarted %s\ncommand %s\n", (long)getpid(), host, when,
                       cmd[0] ? cmd : "clnerf");
    if (len >= (int)sizeof rec) len = (int)sizeof rec - 1;
    if (ftruncate(fd, 0) != 0 || pwrite(fd, rec, (size_t)len, 0) != (ssize_t)len)
        fprintf(stderr, "clnerf: note: cannot record this process in its run's %s (%s); the lock holds all the same\n",
                RUNLOCK_FILE, strerror(errno));
}

typedef struct Record {
    long pid;
    char host[256], started[64], command[600];
} Record;

/* The value of "KEY value" in the record text ("" when absent). */
static void field(const char *text, const char *key, char *out, size_t n) {
    size_t kl = strlen(key);
    out[0] = 0;
    for (const char *l = text; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL)
        if (!strncmp(l, key, kl) && l[kl] == ' ') {
            const char *e = strchr(l, '\n');
            size_t m = e ? (size_t)(e - l - kl - 1) : strlen(l + kl + 1);
            if (m >= n) m = n - 1;
            memcpy(out, l + kl + 1, m);
            out[m] = 0;
            return;
        }
}

static void read_record(int fd, Record *r) {
    char text[RECORDN + 1], pid[32];
    memset(r, 0, sizeof *r);
    ssize_t len = pread(fd, text, RECORDN, 0);
    text[len > 0 ? len : 0] = 0;
    field(text, "pid", pid, sizeof pid);
    r->pid = atol(pid);
    field(text, "host", r->host, sizeof r->host);
    field(text, "started", r->started, sizeof r->started);
    field(text, "command", r->command, sizeof r->command);
}

/* The pid holding a FLOCK on the file (device, inode) in /proc/locks (0: not found). */
static long proc_locks_pid(const struct stat *st) {
    FILE *f = fopen("/proc/locks", "r");
    if (!f) return 0;
    char line[512], want[96];
    snprintf(want, sizeof want, "%02x:%02x:%lu", major(st->st_dev), minor(st->st_dev), (unsigned long)st->st_ino);
    long pid = 0;
    while (!pid && fgets(line, sizeof line, f)) {
        char kind[16], dev[96], arrow[8];
        long p;
        /* "1: FLOCK  ADVISORY  WRITE 12345 fe:00:1234 0 EOF"; waiters have "1: -> FLOCK ..." */
        if (sscanf(line, "%*d: %7s", arrow) == 1 && !strcmp(arrow, "->")) continue;
        if (sscanf(line, "%*d: %15s %*s %*s %ld %95s", kind, &p, dev) == 3 && !strcmp(kind, "FLOCK") && !strcmp(dev, want))
            pid = p;
    }
    fclose(f);
    return pid;
}

/* A command for the one-line refusal: at most 120 characters (the file has it whole). */
static const char *short_command(char *cmd) {
    if (!cmd[0]) return "?";
    if (strlen(cmd) > 120) memcpy(cmd + 117, "...", 4);
    return cmd;
}

/* Who holds the lock on fd's file, for the refusal. The record is believed when its
 * process lives (or lives on another host, where it cannot be checked); a dead pid's
 * record is a stale file of a killed run, and the lock's holder a new process that has
 * not written its own yet: then /proc/locks names it. */
static void describe_holder(int fd, char *out, size_t n) {
    Record r;
    read_record(fd, &r);
    char host[256];
    host_name(host, sizeof host);
    int local = !r.host[0] || !strcmp(r.host, host);
    int alive = r.pid > 0 && (!local || kill((pid_t)r.pid, 0) == 0 || errno == EPERM);
    struct stat st;
    long lk = fstat(fd, &st) == 0 ? proc_locks_pid(&st) : 0;
    if (alive && (!local || lk == 0 || lk == r.pid)) {
        snprintf(out, n, "pid %ld on %s, started %s (%s)", r.pid, r.host[0] ? r.host : host, r.started[0] ? r.started : "?",
                 short_command(r.command));
    } else if (lk > 0) {
        char cmd[600];
        cmdline_of(lk, cmd, sizeof cmd);
        snprintf(out, n, "pid %ld on %s, just started (%s)", lk, host, short_command(cmd));
    } else {
        snprintf(out, n, "another process that has not recorded itself in %s yet", RUNLOCK_FILE);
    }
}

// ---------------------------------------------------------------------------
// taking and releasing

/* The outermost of dir and its parents that does not exist yet, into out. */
static void outermost_missing(const char *dir, char *out, size_t n) {
    char p[PATHN];
    snprintf(p, sizeof p, "%s", dir);
    snprintf(out, n, "%s", dir);
    for (;;) {
        size_t l = strlen(p);
        while (l > 1 && p[l - 1] == '/') p[--l] = 0;
        char *sl = strrchr(p, '/');
        if (!sl || sl == p) return;
        *sl = 0;
        if (cn_is_dir(p)) return;
        snprintf(out, n, "%s", p);
    }
}

int runlock_take(const char *dir) {
    char made[PATHN] = "";
    for (int attempt = 0; attempt < 20; attempt++) {
        if (!cn_is_dir(dir)) {
            char top[PATHN];
            outermost_missing(dir, top, sizeof top);
            if (cn_mkdirs(dir) != 0) return CN_ERUNTIME;
            if (!made[0]) snprintf(made, sizeof made, "%s", top);
        }
        struct stat ds;
        if (stat(dir, &ds) != 0) return cn_err(CN_ERUNTIME, "%s: %s", dir, strerror(errno));
        Held *h = find_held(&ds);
        if (h) {
            h->refs++;
            return 0;
        }
        Held *slot = NULL;
        for (int i = 0; i < MAXHELD && !slot; i++)
            if (g_held[i].refs == 0) slot = &g_held[i];
        if (!slot) return cn_err(CN_ERUNTIME, "%s: this process holds %d run locks already", dir, MAXHELD);
        char path[PATHN];
        cn_path_join(path, sizeof path, dir, RUNLOCK_FILE);
        int fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
        if (fd < 0) return cn_err(CN_ERUNTIME, "%s: cannot create the run's lock file: %s", path, strerror(errno));
        if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
            int e = errno;
            if (e == EWOULDBLOCK || e == EAGAIN) {
                char who[1400];
                describe_holder(fd, who, sizeof who);
                close(fd);
                return cn_err(CN_EINPUT, "%s: another clnerf is writing this run directory: %s; one writer per run: wait "
                              "for it to end or stop it, or train into another --out (render, eval and view may read the "
                              "run meanwhile)", dir, who);
            }
            close(fd);
            if (e != ENOLCK && e != EOPNOTSUPP && e != ENOSYS)
                return cn_err(CN_ERUNTIME, "%s: cannot lock: %s", path, strerror(e));
            fprintf(stderr, "clnerf: note: %s: this file system has no locks (%s): nothing stops a second writer of the run\n",
                    path, strerror(e));
            fd = -1;
        } else {
            /* the file locked must still be the one at the path: a holder that was removing
             * it (runlock_release) between our open and flock leaves us an unlinked file */
            struct stat a, b;
            if (fstat(fd, &a) != 0 || stat(path, &b) != 0 || a.st_dev != b.st_dev || a.st_ino != b.st_ino) {
                close(fd);
                continue;
            }
            write_record(fd);
        }
        memset(slot, 0, sizeof *slot);
        slot->refs = 1;
        slot->fd = fd;
        snprintf(slot->made, sizeof slot->made, "%s", made);
        slot->dev = ds.st_dev;
        slot->ino = ds.st_ino;
        snprintf(slot->dir, sizeof slot->dir, "%s", dir);
        snprintf(slot->path, sizeof slot->path, "%s", path);
        return 0;
    }
    return cn_err(CN_ERUNTIME, "%s: its lock file keeps being replaced", dir);
}

void runlock_release(const char *dir) {
    struct stat ds;
    if (stat(dir, &ds) != 0) return;
    Held *h = find_held(&ds);
    if (!h || --h->refs > 0) return;
    unlink(h->path); /* while locked: a process that opened it meanwhile sees it replaced */
    if (h->fd >= 0) close(h->fd);
    /* the directories it made, when empty (a run that wrote nothing): dir, then its
     * parents up to the outermost one made */
    char p[PATHN];
    snprintf(p, sizeof p, "%s", h->dir);
    while (h->made[0] && rmdir(p) == 0 && strcmp(p, h->made) != 0) {
        char *sl = strrchr(p, '/');
        if (!sl || sl == p) break;
        *sl = 0;
    }
    memset(h, 0, sizeof *h);
}

int runlock_take_job(const char *dir) {
    int root = par_rank() == 0, rc = root ? runlock_take(dir) : 0;
    if (rc && root) cn_report();
    int brc = par_bcast(&rc, sizeof rc, "the start"); /* every rank stops when rank 0 could not lock */
    if (brc) {
        cn_report();
        if (root && !rc) runlock_release(dir);
        return brc;
    }
    return rc;
}

void runlock_release_job(const char *dir) {
    if (par_rank() == 0) runlock_release(dir);
}
