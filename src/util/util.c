/* util.c - errors, allocation, timing and atomic file writes. */
#define _POSIX_C_SOURCE 200809L
#include "util.h"

#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

// ----------------------------------------------------------------------------
// errors

/* per thread: a scene's images are decoded by several (scene.c), the viewer's
 * requests are served by microhttpd's threads; each reads back its own error */
static _Thread_local char g_errmsg[2048];
static _Thread_local int g_errcode;

int cn_err(int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(g_errmsg, sizeof g_errmsg, fmt, ap);
    va_end(ap);
    g_errcode = code;
    return code;
}

const char *cn_errmsg(void) { return g_errmsg; }
void cn_errclear(void) { g_errmsg[0] = 0; g_errcode = 0; }

void cn_report(void) {
    fflush(stdout);
    fprintf(stderr, "clnerf: error: %s\n", g_errmsg[0] ? g_errmsg : "unknown error");
}

_Noreturn void cn_die(int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(g_errmsg, sizeof g_errmsg, fmt, ap);
    va_end(ap);
    cn_report();
    exit(code);
}

_Noreturn void cn_die_last(int code) {
    cn_report();
    exit(g_errcode ? g_errcode : code);
}

void *cn_malloc_at(size_t n, const char *file, int line) {
    void *p = malloc(n ? n : 1);
    if (!p) cn_die(CN_ERUNTIME, "out of host memory allocating %zu bytes at %s:%d", n, file, line);
    return p;
}

void *cn_calloc_at(size_t n, size_t sz, const char *file, int line) {
    void *p = calloc(n ? n : 1, sz ? sz : 1);
    if (!p) cn_die(CN_ERUNTIME, "out of host memory allocating %zu x %zu bytes at %s:%d", n, sz, file, line);
    return p;
}

void *cn_realloc_at(void *q, size_t n, const char *file, int line) {
    void *p = realloc(q, n ? n : 1);
    if (!p) cn_die(CN_ERUNTIME, "out of host memory reallocating %zu bytes at %s:%d", n, file, line);
    return p;
}

char *cn_strdup(const char *s) {
    size_t n = strlen(s) + 1;
    char *p = cn_malloc(n);
    memcpy(p, s, n);
    return p;
}

// ----------------------------------------------------------------------------
// time

double cn_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

// ----------------------------------------------------------------------------
// files

char *cn_read_file(const char *path, size_t *len) {
    if (cn_is_dir(path)) {
        cn_err(CN_EINPUT, "%s: is a directory, expected a file", path);
        return NULL;
    }
    FILE *f = fopen(path, "rb");
    if (!f) {
        cn_err(CN_EINPUT, "%s: cannot open: %s", path, strerror(errno));
        return NULL;
    }
    size_t cap = 1 << 16, n = 0;
    char *buf = cn_malloc(cap + 1);
    for (;;) {
        size_t got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (n < cap) break;
        cap *= 2;
        buf = cn_realloc(buf, cap + 1);
    }
    int bad = ferror(f);
    fclose(f);
    if (bad) {
        free(buf);
        cn_err(CN_EINPUT, "%s: read error", path);
        return NULL;
    }
    buf[n] = 0;
    if (len) *len = n;
    return buf;
}

static int fsync_dir_of(const char *path) {
    char *tmp = cn_strdup(path);
    const char *dir = dirname(tmp);
    int fd = open(dir, O_RDONLY);
    if (fd >= 0) {
        fsync(fd);
        close(fd);
    }
    free(tmp);
    return 0;
}

int cn_write_atomic_fn(const char *path, int (*fn)(FILE *f, void *arg), void *arg) {
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.tmp.%ld", path, (long)getpid());
    FILE *f = fopen(tmp, "wb");
    if (!f) return cn_err(CN_ERUNTIME, "%s: cannot create: %s", tmp, strerror(errno));
    int rc = fn(f, arg);
    if (rc == 0 && fflush(f) != 0) rc = cn_err(CN_ERUNTIME, "%s: write failed: %s", tmp, strerror(errno));
    if (rc == 0 && fsync(fileno(f)) != 0) rc = cn_err(CN_ERUNTIME, "%s: fsync failed: %s", tmp, strerror(errno));
    if (fclose(f) != 0 && rc == 0) rc = cn_err(CN_ERUNTIME, "%s: close failed: %s", tmp, strerror(errno));
    if (rc == 0 && rename(tmp, path) != 0) rc = cn_err(CN_ERUNTIME, "%s: rename to %s failed: %s", tmp, path, strerror(errno));
    if (rc != 0) {
        unlink(tmp);
        return rc;
    }
    fsync_dir_of(path);
    return 0;
}

struct blob { const void *data; size_t len; };

static int write_blob(FILE *f, void *arg) {
    struct blob *b = arg;
    if (b->len && fwrite(b->data, 1, b->len, f) != b->len) return cn_err(CN_ERUNTIME, "short write: %s", strerror(errno));
    return 0;
}

int cn_write_atomic(const char *path, const void *data, size_t len) {
    struct blob b = {data, len};
    return cn_write_atomic_fn(path, write_blob, &b);
}

int cn_file_exists(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

int cn_is_dir(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

int cn_mkdirs(const char *path) {
    char buf[4096];
    size_t n = strlen(path);
    if (n == 0 || n >= sizeof buf) return cn_err(CN_EINPUT, "bad directory path '%s'", path);
    memcpy(buf, path, n + 1);
    for (size_t i = 1; i <= n; i++) {
        if (buf[i] == '/' || buf[i] == 0) {
            char c = buf[i];
            buf[i] = 0;
            if (mkdir(buf, 0755) != 0 && errno != EEXIST)
                return cn_err(CN_ERUNTIME, "%s: cannot create directory: %s", buf, strerror(errno));
            if (!cn_is_dir(buf)) return cn_err(CN_EINPUT, "%s: exists and is not a directory", buf);
            buf[i] = c;
        }
    }
    return 0;
}

const char *cn_path_join(char *buf, size_t n, const char *a, const char *b) {
    if (!a || !a[0] || b[0] == '/') snprintf(buf, n, "%s", b);
    else snprintf(buf, n, "%s/%s", a, b);
    return buf;
}
