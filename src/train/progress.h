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
    FILE *out;             /* stdout */
    int tty;               /* 1: redraw one line; 0: plain lines every `every` steps */
    long total;            /* the last step (N_iters or --iters) */
    double time_limit;     /* seconds from progress_new, 0 = none */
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

/* A progress display on stdout starting at start_step (tty from isatty). */
Progress *progress_new(long start_step, long total, double time_limit, int every, long rays_per_step);
/* Restarts the clock (t0 and the rate window) at start_step. */
void progress_restart(Progress *p, long start_step);
/* After each completed step (step counts completed steps, 1-based). */
void progress_step(Progress *p, long step, double loss, double psnr);
/* Prints a message line without breaking the bar (it is redrawn below). */
void progress_note(Progress *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* Ends the bar line and frees p (NULL is fine). */
void progress_end(Progress *p);

/* Steps per second over the last 5-10 s (0 before any step). */
double progress_rate(const Progress *p, long step, double now);
/* Seconds left: the earlier of the remaining steps at the current rate and the
 * time limit; *by_time set when the time limit ends first. -1 when unknown. */
double progress_eta(const Progress *p, long step, double now, int *by_time);
/* Formats the line at time `now`: bar = 1 for the terminal bar, 0 for a plain line. */
void progress_format(const Progress *p, long step, double loss, double psnr, double now, int bar, char *buf, size_t n);
/* "1:02:03" (h:mm:ss) or "--:--" for a negative value. */
const char *progress_hms(double seconds, char *buf, size_t n);

// ---------------------------------------------------------------------------
// the CSV log RUN/log.csv and the plot RUN/curve.png

#define TRAINLOG_CSV "log.csv"
#define TRAINLOG_PNG "curve.png"

typedef struct TrainLog TrainLog;

/* Opens RUN/log.csv for appending, keeping the rows with step <= resume_step (0 for
 * a new run: header only); rows past a checkpoint and a partial last row are dropped.
 * NULL with a recorded CN_ERUNTIME error. */
TrainLog *trainlog_open(const char *run, long resume_step);
/* Appends one row and flushes. 0 or CN_ERUNTIME. */
int trainlog_append(TrainLog *l, long step, double loss, double psnr, double lr, double seconds);
/* Writes RUN/curve.png from the log (atomically). 0 or an error code. */
int trainlog_plot(TrainLog *l, const char *run);
/* Closes and frees (NULL is fine). */
void trainlog_close(TrainLog *l);

/* The rows of a log file (malformed lines skipped). */
typedef struct LogRows {
    int n;
    long *step;
    double *loss, *psnr, *lr, *seconds;
} LogRows;
int trainlog_read(const char *csv, LogRows *r);
void logrows_free(LogRows *r);

#endif
