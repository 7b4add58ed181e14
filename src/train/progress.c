/* progress.c - see progress.h. */
#define _POSIX_C_SOURCE 200809L
#include "progress.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../util/util.h"

#define REDRAW_S 0.1   /* at most 10 redraws a second */
#define WINDOW_S 5.0   /* rate window: 5-10 s */
#define BAR_W 20

// ---------------------------------------------------------------------------
// state

void progress_restart(Progress *p, long start_step) {
    p->step0 = start_step;
    p->t0 = p->clock();
    p->last_draw = -1e30;
    for (int i = 0; i < 2; i++) {
        p->mark_step[i] = start_step;
        p->mark_t[i] = p->t0;
    }
}

void progress_init(Progress *p, FILE *out, long start_step, long total, double time_limit, int every, long rays_per_step) {
    memset(p, 0, sizeof *p);
    p->out = out;
    p->tty = isatty(fileno(out));
    p->total = total;
    p->time_limit = time_limit;
    p->every = every;
    p->rays_per_step = rays_per_step;
    p->clock = cn_now;
    progress_restart(p, start_step);
}

double progress_elapsed(const Progress *p) { return p->clock() - p->t0; }

double progress_rate(const Progress *p, long step, double now) {
    double dt = now - p->mark_t[0];
    long ds = step - p->mark_step[0];
    return dt > 0 && ds > 0 ? (double)ds / dt : 0;
}

double progress_eta(const Progress *p, long step, double now, int *by_time) {
    double r = progress_rate(p, step, now), eta = -1;
    int t = 0;
    if (r > 0) eta = (double)(p->total > step ? p->total - step : 0) / r;
    if (p->time_limit > 0) {
        double left = p->time_limit - (now - p->t0);
        if (left < 0) left = 0;
        if (eta < 0 || left < eta) { eta = left; t = 1; }
    }
    if (by_time) *by_time = t;
    return eta;
}

/* Moves the rate window forward every WINDOW_S seconds. */
static void advance_marks(Progress *p, long step, double now) {
    if (now - p->mark_t[1] < WINDOW_S) return;
    p->mark_step[0] = p->mark_step[1];
    p->mark_t[0] = p->mark_t[1];
    p->mark_step[1] = step;
    p->mark_t[1] = now;
}

// ---------------------------------------------------------------------------
// formatting

const char *progress_hms(double s, char *buf, size_t n) {
    if (!(s >= 0) || s > 1e8) {
        snprintf(buf, n, "--:--");
        return buf;
    }
    long t = (long)(s + 0.5);
    snprintf(buf, n, "%ld:%02ld:%02ld", t / 3600, t / 60 % 60, t % 60);
    return buf;
}

/* 950, 12.3k, 4.56M */
static const char *si(double x, char *buf, size_t n) {
    if (x >= 1e6) snprintf(buf, n, "%.2fM", x / 1e6);
    else if (x >= 1e4) snprintf(buf, n, "%.1fk", x / 1e3);
    else snprintf(buf, n, "%.0f", x);
    return buf;
}

void progress_format(const Progress *p, long step, double loss, double psnr, double lr, double now, int bar, char *buf,
                     size_t n) {
    char el[32], eta[32], rays[32];
    int by_time;
    double r = progress_rate(p, step, now), left = progress_eta(p, step, now, &by_time);
    progress_hms(now - p->t0, el, sizeof el);
    progress_hms(left, eta, sizeof eta);
    si(r * (double)p->rays_per_step, rays, sizeof rays);
    size_t k;
    if (bar) {
        double frac = p->total > 0 ? (double)step / (double)p->total : 0;
        if (frac > 1) frac = 1;
        char b[BAR_W + 1];
        int fill = (int)(frac * BAR_W);
        for (int i = 0; i < BAR_W; i++) b[i] = i < fill ? '#' : '.';
        b[BAR_W] = 0;
        k = (size_t)snprintf(buf, n, "%ld/%ld [%s] %5.1f%% loss %.5f psnr %.2f", step, p->total, b, 100 * frac, loss, psnr);
    } else {
        k = (size_t)snprintf(buf, n, "step %ld/%ld loss %.5f psnr %.2f lr %.3g", step, p->total, loss, psnr, lr);
    }
    if (k < n) snprintf(buf + k, n - k, " %.2f it/s %s rays/s elapsed %s ETA %s%s", r, rays, el, eta, by_time ? " (time limit)" : "");
}

// ---------------------------------------------------------------------------
// drawing

static void draw(Progress *p) {
    fprintf(p->out, "\r%s\033[K", p->line);
    fflush(p->out);
    p->on_screen = 1;
}

void progress_update(Progress *p, long step, double loss, double psnr, double lr) {
    double now = p->clock();
    advance_marks(p, step, now);
    int last = step >= p->total;
    if (p->tty) {
        if (!last && now - p->last_draw < REDRAW_S) return;
        progress_format(p, step, loss, psnr, lr, now, 1, p->line, sizeof p->line);
        p->last_draw = now;
        draw(p);
        return;
    }
    if (!last && (p->every <= 0 || step % p->every != 0)) return;
    char line[512];
    progress_format(p, step, loss, psnr, lr, now, 0, line, sizeof line);
    fprintf(p->out, "%s\n", line);
    fflush(p->out);
}

void progress_note(Progress *p, const char *fmt, ...) {
    va_list ap;
    if (p->tty && p->on_screen) fprintf(p->out, "\r\033[K");
    va_start(ap, fmt);
    vfprintf(p->out, fmt, ap);
    va_end(ap);
    fprintf(p->out, "\n");
    if (p->tty && p->on_screen) draw(p);
    else fflush(p->out);
}

void progress_end(Progress *p) {
    if (p->tty && p->on_screen) fprintf(p->out, "\n");
    p->on_screen = 0;
    fflush(p->out);
}

// ---------------------------------------------------------------------------
// CSV log

#define CSV_HEADER "step,loss,psnr,lr,seconds\n"

/* One "step,loss,psnr,lr,seconds" row; 0 when well formed. */
static int parse_row(const char *line, long *step, double v[4]) {
    char *end;
    errno = 0;
    *step = strtol(line, &end, 10);
    if (errno || end == line || *end != ',') return -1;
    for (int i = 0; i < 4; i++) {
        const char *s = end + 1;
        v[i] = strtod(s, &end);
        if (end == s || *end != (i < 3 ? ',' : 0)) return -1;
    }
    return 0;
}

typedef struct { const char *text; size_t len; } Kept;

static int write_kept(FILE *f, void *arg) {
    Kept *k = arg;
    fputs(CSV_HEADER, f);
    if (k->len) fwrite(k->text, 1, k->len, f);
    return ferror(f) ? cn_err(CN_ERUNTIME, "write error") : 0;
}

/* The rows to keep (step <= resume_step, complete lines), compacted in place. */
static size_t keep_rows(char *text, long resume_step) {
    size_t out = 0;
    char *line = text;
    while (*line) {
        char *nl = strchr(line, '\n');
        if (!nl) break; /* partial last row: dropped */
        *nl = 0;
        long step;
        double v[4];
        size_t len = (size_t)(nl - line);
        if (parse_row(line, &step, v) == 0 && step <= resume_step) {
            memmove(text + out, line, len);
            text[out + len] = '\n';
            out += len + 1;
        }
        line = nl + 1;
    }
    return out;
}

int csvlog_open(CsvLog *l, const char *path, long resume_step) {
    memset(l, 0, sizeof *l);
    snprintf(l->path, sizeof l->path, "%s", path);
    char *text = NULL;
    size_t len = 0;
    if (resume_step >= 0 && cn_file_exists(path) && !(text = cn_read_file(path, &len))) return CN_ERUNTIME;
    Kept k = {text, text ? keep_rows(text, resume_step) : 0};
    int rc = cn_write_atomic_fn(path, write_kept, &k);
    free(text);
    if (rc) return rc;
    if (!(l->f = fopen(path, "a"))) return cn_err(CN_ERUNTIME, "%s: cannot open for appending: %s", path, strerror(errno));
    return 0;
}

int csvlog_append(CsvLog *l, long step, double loss, double psnr, double lr, double seconds) {
    if (!l->f) return 0;
    fprintf(l->f, "%ld,%.9g,%.6f,%.6g,%.3f\n", step, loss, psnr, lr, seconds);
    if (fflush(l->f) != 0 || ferror(l->f)) return cn_err(CN_ERUNTIME, "%s: write failed: %s", l->path, strerror(errno));
    return 0;
}

void csvlog_close(CsvLog *l) {
    if (l->f) fclose(l->f);
    l->f = NULL;
}

int csvlog_read(const char *path, LogRows *r) {
    memset(r, 0, sizeof *r);
    size_t len;
    char *text = cn_read_file(path, &len);
    if (!text) return CN_EINPUT;
    int cap = 0;
    for (char *line = text, *nl; *line; line = nl + 1) {
        nl = strchr(line, '\n');
        if (!nl) break;
        *nl = 0;
        long step;
        double v[4];
        if (parse_row(line, &step, v) != 0) continue;
        if (r->n == cap) {
            cap = cap ? 2 * cap : 1024;
            r->step = cn_realloc(r->step, (size_t)cap * sizeof *r->step);
            r->loss = cn_realloc(r->loss, (size_t)cap * sizeof(double));
            r->psnr = cn_realloc(r->psnr, (size_t)cap * sizeof(double));
            r->lr = cn_realloc(r->lr, (size_t)cap * sizeof(double));
            r->seconds = cn_realloc(r->seconds, (size_t)cap * sizeof(double));
        }
        r->step[r->n] = step;
        r->loss[r->n] = v[0];
        r->psnr[r->n] = v[1];
        r->lr[r->n] = v[2];
        r->seconds[r->n++] = v[3];
    }
    free(text);
    return 0;
}

void logrows_free(LogRows *r) {
    free(r->step);
    free(r->loss);
    free(r->psnr);
    free(r->lr);
    free(r->seconds);
    memset(r, 0, sizeof *r);
}
