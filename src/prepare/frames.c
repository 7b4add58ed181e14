/* frames.c - frames from a video for `clnerf prepare`: ffprobe gives the duration,
 * ffmpeg decodes `cands` evenly spaced candidates per stretch, and the sharpest
 * candidate of each stretch (variance of the Laplacian, as instant-ngp's colmap2nerf
 * scores frames) is kept. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "../img/image.h"
#include "../util/util.h"
#include "prepare.h"

double prep_sharpness(const char *path) {
    Image im;
    if (img_read(path, &im) != 0) { cn_errclear(); return -1; }
    int w = im.w, h = im.h, c = im.c;
    if (w < 3 || h < 3) { img_free(&im); return 0; }
    float *g = cn_malloc((size_t)w * h * sizeof *g);
    for (size_t p = 0; p < (size_t)w * h; p++) {
        const float *q = im.px + p * c;
        g[p] = 255.0f * (c >= 3 ? 0.299f * q[0] + 0.587f * q[1] + 0.114f * q[2] : q[0]);
    }
    double s = 0, s2 = 0;
    size_t n = 0;
    for (int y = 1; y < h - 1; y++)
        for (int x = 1; x < w - 1; x++) {
            size_t i = (size_t)y * w + x;
            double l = (double)g[i - 1] + g[i + 1] + g[i - w] + g[i + w] - 4.0 * g[i];
            s += l;
            s2 += l * l;
            n++;
        }
    free(g);
    img_free(&im);
    double m = s / (double)n;
    return s2 / (double)n - m * m;
}

typedef struct {
    double duration;
    PrepBar *bar;
} FfProgress;

/* ffmpeg -progress pipe:1: "out_time_us=N" (or out_time_ms, also in microseconds). */
static void ff_line(const char *line, void *arg) {
    FfProgress *p = arg;
    const char *v = NULL;
    if (!strncmp(line, "out_time_us=", 12)) v = line + 12;
    else if (!strncmp(line, "out_time_ms=", 12)) v = line + 12;
    if (!v || !p->bar || !(p->duration > 0)) return;
    double us = atof(v);
    prep_bar_set(p->bar, (long)(1000.0 * us * 1e-6 / p->duration));
}

int prep_video_frames(const char *ffmpeg, const char *ffprobe, const char *video, int nframes, int cands,
                      const char *outdir, const char *workdir, FILE *log, double *sharp, PrepBar *bar) {
    if (!cn_file_exists(video) || cn_is_dir(video)) return -cn_err(CN_EINPUT, "--video: %s: no such file", video);
    /* the duration */
    char out[4096];
    char *pa[] = {(char *)ffprobe, "-v", "error", "-show_entries", "format=duration", "-of", "default=nw=1:nk=1",
                  (char *)video, NULL};
    int rc = prep_capture(pa, out, sizeof out);
    double dur = atof(out);
    if (rc != 0 || !(dur > 0) || !isfinite(dur)) {
        out[strcspn(out, "\n")] = 0;
        return -cn_err(CN_EINPUT, "--video: %s: not a readable video (ffprobe: %s)", video, out[0] ? out : "no duration");
    }
    if (log) fprintf(log, "video %s: %.3f s\n", video, dur);
    /* the candidates, evenly in time */
    int ncand = nframes * cands;
    char cdir[2048], pattern[2100], fps[64];
    cn_path_join(cdir, sizeof cdir, workdir, "candidates");
    prep_rm_tree(cdir);
    if (cn_mkdirs(cdir)) return -CN_ERUNTIME;
    snprintf(pattern, sizeof pattern, "%s/c_%%06d.jpg", cdir);
    snprintf(fps, sizeof fps, "fps=%.9g", ncand / dur);
    char *fa[] = {(char *)ffmpeg, "-nostdin", "-v", "error", "-progress", "pipe:1", "-nostats", "-i", (char *)video,
                  "-vf", fps, "-q:v", "2", "-frames:v", NULL, pattern, NULL};
    char nmax[32];
    snprintf(nmax, sizeof nmax, "%d", ncand);
    fa[14] = nmax;
    bar->total = 1000;
    FfProgress fp = {dur, bar};
    rc = prep_exec(fa, log, ff_line, &fp);
    if (prep_interrupted()) return -CN_ERUNTIME;
    if (rc != 0) return -cn_err(CN_EINPUT, "--video: %s: ffmpeg could not decode it (exit %d; see the log)", video, rc);
    int have = 0;
    char p[2200];
    while (have < ncand) {
        snprintf(p, sizeof p, "%s/c_%06d.jpg", cdir, have + 1);
        if (!cn_file_exists(p)) break;
        have++;
    }
    if (have < 3) return -cn_err(CN_EINPUT, "--video: %s: only %d frames could be decoded", video, have);
    /* the sharpest of each stretch */
    int n = nframes < have ? nframes : have, written = 0;
    for (int i = 0; i < n; i++) {
        int a = (int)((long)i * have / n), b = (int)((long)(i + 1) * have / n);
        int best = a;
        double bs = -1;
        for (int k = a; k < b; k++) {
            snprintf(p, sizeof p, "%s/c_%06d.jpg", cdir, k + 1);
            double s = prep_sharpness(p);
            if (s > bs) { bs = s; best = k; }
        }
        char src[2200], dst[2200];
        snprintf(src, sizeof src, "%s/c_%06d.jpg", cdir, best + 1);
        snprintf(dst, sizeof dst, "%s/frame_%05d.jpg", outdir, i + 1);
        if (rename(src, dst) != 0) return -cn_err(CN_ERUNTIME, "%s: cannot move to %s", src, dst);
        if (sharp) sharp[i] = bs;
        written++;
    }
    prep_rm_tree(cdir);
    char sum[128];
    snprintf(sum, sizeof sum, "%d frames (the sharpest of %d candidates each) from %.1f s of video", written,
             have / (n ? n : 1), dur);
    prep_bar_end(bar, sum);
    return written;
}
