/* progress.h - training progress: a one-line progress bar redrawn with '\r' on a
 * terminal (at most 10 times a second), plain lines every `every` steps otherwise,
 * and the per-step CSV log RUN/log.csv (step,loss,psnr,lr,seconds), appended and
 * flushed each step, truncated to the checkpoint's step when a run resumes. */
#ifndef CLNERF_PROGRESS_H
#define CLNERF_PROGRESS_H

#include <stdio.h>

// ---------------------------------------------------------------------------
// progress line

typedef struct Progress {
    FILE *out;
    int tty;               /* 1: redraw one line; 0: plain lines every `every` steps */
    long total;            /* the last step (N_iters or --iters) */
    double time_limit;     /* seconds from progress_init, 0 = none */
    int every;             /* plain-line period (i_print); 0 = only the last step */
    long rays_per_step;    /* N_rand, for rays/s */
    double (*clock)(void); /* cn_now; tests set a fake clock (then call progress_restart) */
    /* state */
    long step0;            /* step at the start (resumed runs start above 0) */
    double t0, last_draw;
    long mark_step[2];     /* rate window: two marks 5-10 s apart */
    double mark_t[2];
    int on_screen;         /* a bar line is drawn and not yet ended */
    char line[512];        /* the last bar line (redrawn after a note) */
} Progress;

/* tty is taken from isatty(fileno(out)); the clock is cn_now. */
void progress_init(Progress *p, FILE *out, long start_step, long total, double time_limit, int every, long rays_per_step);
/* Restarts the clock (t0 and the rate window) at start_step. */
void progress_restart(Progress *p, long start_step);
/* After each completed step (step counts completed steps, 1-based). */
void progress_update(Progress *p, long step, double loss, double psnr, double lr);
/* Prints a message line without breaking the bar (it is redrawn below). */
void progress_note(Progress *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Ends the bar line (call once after the last update). */
void progress_end(Progress *p);

/* Steps per second over the last 5-10 s (0 before any step). */
double progress_rate(const Progress *p, long step, double now);
/* Seconds left: the earlier of the remaining steps at the current rate and the
 * time limit; *by_time set when the time limit ends first. -1 when unknown. */
double progress_eta(const Progress *p, long step, double now, int *by_time);
/* Seconds since progress_init / progress_restart. */
double progress_elapsed(const Progress *p);
/* Formats the line at time `now`: bar = 1 for the terminal bar, 0 for a plain line. */
void progress_format(const Progress *p, long step, double loss, double psnr, double lr, double now, int bar, char *buf,
                     size_t n);
/* "1:02:03" (h:mm:ss) or "--:--" for a negative value. */
const char *progress_hms(double seconds, char *buf, size_t n);

// ---------------------------------------------------------------------------
// CSV log (RUN/log.csv; plot it with plot_log into RUN/curve.png)

typedef struct CsvLog {
    FILE *f;
    char path[4096];
} CsvLog;

/* Opens path for appending. resume_step < 0: a new log (header only); otherwise
 * the rows with step <= resume_step are kept (rows past the checkpoint and a
 * partial last row are dropped). Returns 0 or CN_ERUNTIME. */
int csvlog_open(CsvLog *l, const char *path, long resume_step);
/* Appends one row "step,loss,psnr,lr,seconds" and flushes. 0 or CN_ERUNTIME. */
int csvlog_append(CsvLog *l, long step, double loss, double psnr, double lr, double seconds);
void csvlog_close(CsvLog *l);

/* The rows of a log file (malformed lines skipped). */
typedef struct LogRows {
    int n;
    long *step;
    double *loss, *psnr, *lr, *seconds;
} LogRows;
int csvlog_read(const char *path, LogRows *r);
void logrows_free(LogRows *r);

#endif
