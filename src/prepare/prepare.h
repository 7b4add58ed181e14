/* prepare.h - `clnerf prepare`: a user's photos or video to a scene clnerf trains on.
 * ffmpeg picks the sharpest frame of each stretch of a video, COLMAP recovers the
 * cameras (CPU SIFT, exhaustive or sequential matching, mapper), and the result is
 * written as a nerfstudio transforms.json with images/ and images_2/4/8/ beside it.
 * The child programs run with their output in a log and their progress on a bar;
 * the whole scene is built in a temporary directory and renamed into place at the
 * end, so an interrupted or failed run leaves no half-written scene. */
#ifndef CLNERF_PREPARE_H
#define CLNERF_PREPARE_H

#include <stdio.h>

// ---------------------------------------------------------------------------
// child processes (proc.c)

/* The full path of an executable on $PATH, or NULL. */
const char *prep_which(const char *name, char *buf, size_t n);

/* A stage's progress bar: "[2/4] matching  [#####.....]  23/50  0:12, ETA 0:26",
 * redrawn in place on a terminal, a line at each quarter otherwise. */
typedef struct PrepBar {
    const char *label;
    int stage, nstages;
    long done, total;
    double t0, last_draw;
    int tty, quarter;
} PrepBar;
void prep_bar_start(PrepBar *b, const char *label, int stage, int nstages, long total);
void prep_bar_set(PrepBar *b, long done);
void prep_bar_end(PrepBar *b, const char *summary);

/* Runs argv (argv[0] on $PATH) with QT_QPA_PLATFORM=offscreen, in its own process
 * group, stdout+stderr appended to log (may be NULL) and passed line by line to
 * on_line (may be NULL). Returns the exit status, 128+signal when killed, or -1 when
 * it could not start. SIGINT/SIGTERM to clnerf are passed on to the child and make
 * prep_interrupted() true. */
int prep_exec(char *const argv[], FILE *log, void (*on_line)(const char *line, void *arg), void *arg);
/* Runs argv and returns its output (stdout+stderr, at most n-1 bytes) in buf. */
int prep_capture(char *const argv[], char *buf, size_t n);
void prep_signals_install(void);
int prep_interrupted(void);

/* rm -rf path (no symlinks followed). */
void prep_rm_tree(const char *path);

// ---------------------------------------------------------------------------
// frames from a video (frames.c)

/* Variance of the Laplacian (4-neighbour, of the 0..255 grey image) of an image file:
 * the sharpness instant-ngp's colmap2nerf records. -1 on a read error. */
double prep_sharpness(const char *path);

/* Extracts nframes frames from video into outdir/frame_%05d.jpg: the video is cut
 * into nframes equal stretches, `cands` frames are decoded evenly from each, and the
 * sharpest of them is kept (its sharpness into sharp[i], which may be NULL). ffmpeg's
 * and ffprobe's output go to log; bar (started by the caller) shows the decoding and
 * is ended. Returns the number written, or a negative exit code with a recorded error
 * (CN_EINPUT: not a readable video). */
int prep_video_frames(const char *ffmpeg, const char *ffprobe, const char *video, int nframes, int cands,
                      const char *outdir, const char *workdir, FILE *log, double *sharp, PrepBar *bar);

// ---------------------------------------------------------------------------
// the scene (scene_out.c)

typedef struct PrepStats {
    int registered, total, points;
    int map_tries;              /* mapper runs (2: mapped again, --map-again-below) */
    double reproj_px;
    const char *matcher, *camera_model;
    int max_size, features;
    double seconds[5];          /* frames, features, matching, mapping, writing */
    const double *sharpness;    /* per input image (video), or NULL */
    char **names;               /* input image names (for sharpness lookup) */
    int nnames;
} PrepStats;

/* Reads the COLMAP model under dir (colmap/sparse/0, images in dir/images), orients
 * and scales it as instant-ngp's colmap2nerf does (summed camera up onto +z, the
 * centre of attention of the optical axes at the origin, mean camera distance 4),
 * and writes dir/transforms.json (nerfstudio fields, the transform it applied, the
 * scene box of the sparse points). 0 or an error code. */
int prep_write_transforms(const char *dir, const PrepStats *st);

/* images_2/, images_4/, images_8/ beside images/ (area filter; a remainder of rows or
 * columns that the factor does not divide is cropped from the right and bottom). */
int prep_downscales(const char *dir, char **names, int n, PrepBar *bar);

#endif
