/* server.c - see server.h. */
#define _POSIX_C_SOURCE 200809L
#include "server.h"

#include <arpa/inet.h>
#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <microhttpd.h>
#include <netdb.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>

#include "../img/image.h"
#include "../util/util.h"
#include "query.h"

/* web/ embedded by the Makefile (tools/embed.c, symbols renamed) */
struct EmbeddedWebFile { const char *name; const unsigned char *data; unsigned int len; };
extern const struct EmbeddedWebFile clnerf_embedded_webs[];
extern const int clnerf_embedded_web_count;

// ----------------------------------------------------------------------------
// jobs

typedef enum { JOB_FRAME, JOB_GT, JOB_SAVE } JobKind;
typedef enum { JS_QUEUED, JS_RUNNING, JS_DONE, JS_DROPPED, JS_FAILED } JobState;

typedef struct Job {
    JobKind kind;
    JobState state;
    int refs;             /* the waiting HTTP thread + the queue/owner */
    int cancel;           /* set by HTTP threads: drop at the next slice */
    VwFrameReq req;       /* JOB_FRAME */
    int cam;              /* JOB_GT */
    char name[80];        /* JOB_SAVE */
    VwCamera *frames;
    int nframes, keyframes;
    /* results */
    int status;           /* HTTP status of a failure */
    char msg[320];
    unsigned char *px;    /* w*h*3 (frame, gt) or a JSON text (save) */
    size_t pxlen;
    VwCamera rendered;    /* the camera of the frame as rendered (its size) */
    float near, far;
    long step;
    double render_ms, wait_ms, t_queued;
} Job;

#define STATS_MAX 2048
#define TESTS_MAX 1024

struct VwServer {
    struct MHD_Daemon *d;
    VwServerOpts o;
    char run_dir[1024];
    char url[512];
    int port;
    int loopback;
    char token[33];       /* "" when none is needed */
    pthread_mutex_t mu;
    pthread_cond_t work_cv, done_cv;
    int stopping;         /* no more work is taken: requests get 503 with stop_msg */
    char stop_msg[160];
    Job *q[VW_QUEUE_MAX];
    int nq;
    Job *cur;             /* the job the owner works on */
    char *info;           /* /api/info's JSON (NULL until set_scene) */
    long step;
    double last_page;     /* cn_now() of the last request of a page */
    /* the curve: every stride-th step, halved when full */
    int ns, stride;
    long s_step[STATS_MAX];
    float s_loss[STATS_MAX], s_psnr[STATS_MAX], s_sec[STATS_MAX];
    int nt;
    float t_sec[TESTS_MAX], t_psnr[TESTS_MAX];
    long t_step[TESTS_MAX];
    /* owner-only */
    const Scene *scene;
    VwFrame frame;        /* the frame of `cur` in progress */
    int frame_live;
    double preview_px;    /* pixels a preview renders in about preview_s (learnt from the previews) */
    long frames_done, frames_dropped;
    double busy_s;
    double last_test_read;
};

static void job_unref(VwServer *s, Job *j) { /* with s->mu held */
    (void)s;
    if (--j->refs > 0) return;
    free(j->px);
    free(j->frames);
    free(j);
}

/* The owner's end of a job, with s->mu held. */
static void job_finish(VwServer *s, Job *j, JobState st) {
    j->state = st;
    if (s->cur == j) s->cur = NULL;
    pthread_cond_broadcast(&s->done_cv);
    job_unref(s, j);
}

static double mono_now(void) { return cn_now(); }

static void deadline(struct timespec *ts, double seconds) {
    clock_gettime(CLOCK_MONOTONIC, ts);
    double t = ts->tv_sec + ts->tv_nsec * 1e-9 + seconds;
    ts->tv_sec = (time_t)t;
    ts->tv_nsec = (long)((t - (double)ts->tv_sec) * 1e9);
}

/* Queues j and waits until it is done (HTTP thread). 0 when done; else the HTTP
 * status to answer (409 dropped, 503 queue full / stopping / timeout) with msg set. */
static int job_run(VwServer *s, Job *j, char *msg, size_t msgsz) {
    pthread_mutex_lock(&s->mu);
    s->last_page = mono_now();
    if (s->stopping || !s->info) {
        snprintf(msg, msgsz, "%s", s->stopping ? s->stop_msg : "the viewer is starting (no model yet)");
        pthread_mutex_unlock(&s->mu);
        return 503;
    }
    if (j->kind == JOB_FRAME) { /* a page's newer camera drops its older requests */
        for (int i = 0; i < s->nq;) {
            Job *o = s->q[i];
            if (o->kind == JOB_FRAME && !strcmp(o->req.client, j->req.client)) {
                memmove(s->q + i, s->q + i + 1, (size_t)(s->nq - i - 1) * sizeof *s->q);
                s->nq--;
                o->state = JS_DROPPED;
                job_unref(s, o);
            } else {
                i++;
            }
        }
        if (s->cur && s->cur->kind == JOB_FRAME && !strcmp(s->cur->req.client, j->req.client)) s->cur->cancel = 1;
        pthread_cond_broadcast(&s->done_cv);
    }
    if (s->nq == VW_QUEUE_MAX) {
        pthread_mutex_unlock(&s->mu);
        snprintf(msg, msgsz, "the render queue is full (%d requests): try again", VW_QUEUE_MAX);
        return 503;
    }
    j->refs = 2;
    j->state = JS_QUEUED;
    j->t_queued = mono_now();
    s->q[s->nq++] = j;
    pthread_cond_signal(&s->work_cv);
    struct timespec ts;
    deadline(&ts, VW_WAIT_S);
    int timed_out = 0;
    while ((j->state == JS_QUEUED || j->state == JS_RUNNING) && !s->stopping && !timed_out)
        timed_out = pthread_cond_timedwait(&s->done_cv, &s->mu, &ts) == ETIMEDOUT;
    int rc = 0;
    if (j->state == JS_QUEUED) { /* never started: take it back */
        for (int i = 0; i < s->nq; i++)
            if (s->q[i] == j) {
                memmove(s->q + i, s->q + i + 1, (size_t)(s->nq - i - 1) * sizeof *s->q);
                s->nq--;
                j->refs--;
                break;
            }
    }
    if (j->state == JS_RUNNING) j->cancel = 1;
    if (j->state == JS_DONE) rc = 0;
    else if (j->state == JS_FAILED) { rc = j->status; snprintf(msg, msgsz, "%s", j->msg); }
    else if (s->stopping) { rc = 503; snprintf(msg, msgsz, "%s", s->stop_msg); }
    else if (j->state == JS_DROPPED) { rc = 409; snprintf(msg, msgsz, "superseded by a newer request of this page"); }
    else { rc = 503; snprintf(msg, msgsz, "timed out waiting for the renderer"); }
    pthread_mutex_unlock(&s->mu);
    return rc;
}

// ----------------------------------------------------------------------------
// the owner's work

int vw_server_pending(VwServer *s) {
    pthread_mutex_lock(&s->mu);
    int p = s->nq > 0 || s->cur != NULL;
    pthread_mutex_unlock(&s->mu);
    return p;
}

int vw_server_page_seen(VwServer *s, double seconds) {
    pthread_mutex_lock(&s->mu);
    int seen = s->last_page > 0 && mono_now() - s->last_page < seconds;
    pthread_mutex_unlock(&s->mu);
    return seen;
}

int vw_server_wait(VwServer *s, double timeout_s) {
    pthread_mutex_lock(&s->mu);
    struct timespec ts;
    deadline(&ts, timeout_s);
    int to = 0;
    while (s->nq == 0 && !s->cur && !s->stopping && !to) to = pthread_cond_timedwait(&s->work_cv, &s->mu, &ts) == ETIMEDOUT;
    int has = s->nq > 0 || s->cur != NULL;
    pthread_mutex_unlock(&s->mu);
    return has;
}

/* The fewest rays of a slice (between checks for a newer camera) and of a quick frame:
 * small enough that a slow model (vanilla: a few hundred rays a second here) still drops
 * a stale frame and answers a moving camera within a fraction of a second. */
#define VW_MIN_RAYS 64

/* The render size of a frame job: the request's divisor, or for a preview the one
 * whose pixels the engine renders in about preview_s. */
static int frame_divisor(const VwServer *s, const VwEngine *e, const VwFrameReq *r) {
    if (r->scale > 0) return r->scale;
    /* a model that renders whole views (splats) spends its time per Gaussian, not per pixel:
     * a smaller frame would hardly be quicker, so previews are full frames too */
    if (e->m && e->m->render_view) return 1;
    double px = (double)r->cam.w * r->cam.h;
    double target = s->preview_px > 0 ? s->preview_px : e->rays_per_s > 0 ? e->rays_per_s * s->o.preview_s : 4096;
    /* at least 8x8 pixels: a full-size vanilla model renders a few hundred rays a second
     * on a CPU, so a 16x16 floor made its quick frames take about a second */
    if (target < VW_MIN_RAYS) target = VW_MIN_RAYS;
    int d = (int)ceil(sqrt(px / target));
    return d < 1 ? 1 : d > VW_SCALE_MAX ? VW_SCALE_MAX : d;
}

static void gt_work(VwServer *s, Job *j) {
    const Scene *sc = s->scene;
    const Camera *c = &sc->cams[j->cam];
    size_t n = (size_t)c->w * c->h;
    if (c->rgb) {
        j->px = cn_malloc(n * 3);
        for (size_t i = 0; i < n * 3; i++) j->px[i] = vw_u8(c->rgb[i]);
    } else if (c->no_image) {
        j->status = 404;
        snprintf(j->msg, sizeof j->msg, "camera %d (%s) has no image here", j->cam, c->name);
        return;
    } else {
        Image im;
        if (img_read(c->file, &im) != 0) {
            j->status = 404;
            snprintf(j->msg, sizeof j->msg, "%.300s", cn_errmsg());
            cn_errclear();
            return;
        }
        int f = im.w / c->w;
        if (f < 1 || im.w != c->w * f || im.h != c->h * f) {
            j->status = 500;
            snprintf(j->msg, sizeof j->msg, "%.200s is %dx%d, the camera %dx%d", c->file, im.w, im.h, c->w, c->h);
            img_free(&im);
            return;
        }
        if (f > 1) {
            Image sm;
            if (img_downscale(&im, f, &sm) != 0) {
                j->status = 500;
                snprintf(j->msg, sizeof j->msg, "%.300s", cn_errmsg());
                cn_errclear();
                img_free(&im);
                return;
            }
            img_free(&im);
            im = sm;
        }
        int ch = im.c, ac = ch == 2 ? 1 : ch >= 4 ? 3 : -1;
        float bg = sc->white_bkgd ? 1.0f : 0.0f;
        j->px = cn_malloc(n * 3);
        for (size_t p = 0; p < n; p++) { /* composited as the loaders do (Blender, transforms) */
            const float *q = im.px + p * ch;
            float a = ac >= 0 && strcmp(sc->format, "klevr") ? q[ac] : 1.0f;
            for (int k = 0; k < 3; k++) j->px[p * 3 + k] = vw_u8(q[ch < 3 ? 0 : k] * a + bg * (1.0f - a));
        }
        img_free(&im);
    }
    j->pxlen = n * 3;
    VwCamera vc = {{0}, c->w, c->h, c->fx, c->fy, c->cx, c->cy};
    memcpy(vc.c2w, c->c2w_orig, sizeof vc.c2w);
    j->rendered = vc;
}

static int write_text(FILE *f, void *arg) { return fputs((const char *)arg, f) < 0 ? cn_err(CN_ERUNTIME, "write failed") : 0; }

static void save_work(VwServer *s, Job *j) {
    char dir[1100], path[1200];
    snprintf(dir, sizeof dir, "%s/paths", s->run_dir);
    snprintf(path, sizeof path, "%s/%s.json", dir, j->name);
    char *text = vw_format_path(j->frames, j->nframes, j->keyframes);
    if (!text || cn_mkdirs(dir) != 0 || cn_write_atomic_fn(path, write_text, text) != 0) {
        j->status = 500;
        snprintf(j->msg, sizeof j->msg, "cannot save the path: %s", text ? cn_errmsg() : "out of memory");
        cn_errclear();
        free(text);
        return;
    }
    free(text);
    json_t *o = json_object();
    json_object_set_new(o, "saved", json_string(path));
    json_object_set_new(o, "frames", json_integer(j->nframes));
    char cmd[2400];
    snprintf(cmd, sizeof cmd, "clnerf render --run %s --path %s%s", s->run_dir, path, j->keyframes ? " --frames 120" : "");
    json_object_set_new(o, "render", json_string(cmd));
    char *t = json_dumps(o, JSON_COMPACT);
    json_decref(o);
    j->px = (unsigned char *)t;
    j->pxlen = t ? strlen(t) : 0;
    printf("view: camera path of %d %s saved to %s\n", j->nframes, j->keyframes ? "keyframes" : "frames", path);
    fflush(stdout);
}

double vw_server_service(VwServer *s, VwEngine *e, double budget_s, int max_slice) {
    double t0 = mono_now();
    if (max_slice <= 0 || max_slice > e->cap) max_slice = e->cap;
    for (;;) {
        int slice_rays = e->rays_per_s > 0 ? (int)(e->rays_per_s * s->o.slice_s) : 1024;
        slice_rays = slice_rays < VW_MIN_RAYS ? VW_MIN_RAYS : slice_rays > max_slice ? max_slice : slice_rays;
        pthread_mutex_lock(&s->mu);
        int fresh = 0;
        if (!s->cur) {
            if (s->nq == 0) { pthread_mutex_unlock(&s->mu); break; }
            s->cur = s->q[0];
            memmove(s->q, s->q + 1, (size_t)(s->nq - 1) * sizeof *s->q);
            s->nq--;
            s->cur->state = JS_RUNNING;
            fresh = 1;
        }
        Job *j = s->cur;
        long step = s->step;
        if (j->cancel || s->stopping) {
            if (s->frame_live) { vw_frame_free(&s->frame); s->frame_live = 0; }
            s->frames_dropped++;
            job_finish(s, j, JS_DROPPED);
            pthread_mutex_unlock(&s->mu);
            continue;
        }
        pthread_mutex_unlock(&s->mu);
        JobState st = JS_DONE;
        if (j->kind == JOB_FRAME) {
            if (fresh) {
                int d = frame_divisor(s, e, &j->req);
                int w = (j->req.cam.w + d - 1) / d, h = (j->req.cam.h + d - 1) / d;
                VwCamera rc;
                vw_camera_resize(&j->req.cam, w, h, &rc);
                vw_frame_begin(e, &s->frame, &rc, j->req.mode);
                s->frame_live = 1;
                j->wait_ms = (mono_now() - j->t_queued) * 1e3;
            }
            if (!vw_frame_step(e, &s->frame, slice_rays)) {
                if (mono_now() - t0 >= budget_s) break;
                continue;
            }
            if (j->req.scale == 0 && s->frame.seconds > 0) { /* aim the next preview at preview_s */
                double px = (double)s->frame.npx, want = px * s->o.preview_s / s->frame.seconds;
                double old = s->preview_px > 0 ? s->preview_px : px;
                want = want < 0.5 * old ? 0.5 * old : want > 2 * old ? 2 * old : want;
                s->preview_px = 0.5 * old + 0.5 * want;
            }
            j->px = vw_frame_picture(&s->frame, &j->near, &j->far);
            j->pxlen = (size_t)s->frame.npx * 3;
            j->rendered = s->frame.cam;
            j->render_ms = s->frame.seconds * 1e3;
            j->step = step;
            vw_frame_free(&s->frame);
            s->frame_live = 0;
        } else if (j->kind == JOB_GT) {
            gt_work(s, j);
            if (j->status) st = JS_FAILED;
        } else {
            save_work(s, j);
            if (j->status) st = JS_FAILED;
        }
        pthread_mutex_lock(&s->mu);
        if (j->kind == JOB_FRAME) s->frames_done++;
        job_finish(s, j, st);
        pthread_mutex_unlock(&s->mu);
        if (mono_now() - t0 >= budget_s) break;
    }
    double spent = mono_now() - t0;
    s->busy_s += spent;
    return spent;
}

void vw_server_counts(VwServer *s, long *frames, long *dropped, double *seconds) {
    pthread_mutex_lock(&s->mu);
    *frames = s->frames_done;
    *dropped = s->frames_dropped;
    *seconds = s->busy_s;
    pthread_mutex_unlock(&s->mu);
}

// ----------------------------------------------------------------------------
// what the page reads: info, stats

static json_t *jvec(const double *v, int n) {
    json_t *a = json_array();
    for (int i = 0; i < n; i++) json_array_append_new(a, json_real(isfinite(v[i]) ? v[i] : 0));
    return a;
}

void vw_server_set_scene(VwServer *s, const Scene *sc, const char *model_type, long step) {
    s->scene = sc;
    json_t *o = json_object();
    const char *run = strrchr(s->run_dir, '/');
    json_object_set_new(o, "run", json_string(run && run[1] ? run + 1 : s->run_dir));
    json_object_set_new(o, "model", json_string(model_type));
    json_object_set_new(o, "training", json_boolean(s->o.training));
    json_object_set_new(o, "format", json_string(sc->format));
    json_object_set_new(o, "max_side", json_integer(VW_SIDE_MAX));
    json_object_set_new(o, "pixel_offset", json_integer(sc->pixel_offset));
    /* the scene centre (the box's) and up (the cameras' mean) in the dataset's world */
    double centre[3], up[3] = {0, 0, 0}, radius = 0;
    for (int k = 0; k < 3; k++)
        centre[k] = (0.5 * ((double)sc->box_min[k] + sc->box_max[k]) - sc->norm_offset[k]) / sc->norm_scale[k];
    json_t *cams = json_array();
    int deflt = -1;
    for (int i = 0; i < sc->ncam; i++) {
        const Camera *c = &sc->cams[i];
        double pos[3];
        for (int k = 0; k < 3; k++) {
            up[k] += c->c2w_orig[k * 4 + 1];
            pos[k] = c->c2w_orig[k * 4 + 3];
        }
        radius += sqrt((pos[0] - centre[0]) * (pos[0] - centre[0]) + (pos[1] - centre[1]) * (pos[1] - centre[1]) +
                       (pos[2] - centre[2]) * (pos[2] - centre[2]));
        if (deflt < 0 && c->split == SPLIT_TEST) deflt = i;
        json_t *cj = json_object();
        json_object_set_new(cj, "name", json_string(c->name));
        json_object_set_new(cj, "split", json_string(split_names[c->split]));
        json_object_set_new(cj, "c2w", jvec(c->c2w_orig, 16));
        json_object_set_new(cj, "w", json_integer(c->w));
        json_object_set_new(cj, "h", json_integer(c->h));
        json_object_set_new(cj, "fl_x", json_real(c->fx));
        json_object_set_new(cj, "fl_y", json_real(c->fy));
        json_object_set_new(cj, "cx", json_real(c->cx));
        json_object_set_new(cj, "cy", json_real(c->cy));
        json_object_set_new(cj, "gt", json_boolean(c->rgb || !c->no_image));
        json_array_append_new(cams, cj);
    }
    double ul = sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2]);
    if (ul > 1e-9) for (int k = 0; k < 3; k++) up[k] /= ul;
    else { up[0] = 0; up[1] = 0; up[2] = 1; }
    json_object_set_new(o, "center", jvec(centre, 3));
    json_object_set_new(o, "up", jvec(up, 3));
    json_object_set_new(o, "radius", json_real(sc->ncam ? radius / sc->ncam : 4.0));
    json_object_set_new(o, "default_camera", json_integer(deflt < 0 ? 0 : deflt));
    json_object_set_new(o, "cameras", cams);
    char *text = json_dumps(o, JSON_COMPACT | JSON_REAL_PRECISION(10));
    json_decref(o);
    pthread_mutex_lock(&s->mu);
    free(s->info);
    s->info = text;
    s->step = step;
    pthread_mutex_unlock(&s->mu);
}

void vw_server_set_step(VwServer *s, long step) {
    pthread_mutex_lock(&s->mu);
    s->step = step;
    pthread_mutex_unlock(&s->mu);
}

static void stat_add_locked(VwServer *s, long step, double loss, double psnr, double sec) {
    if (s->stride < 1) s->stride = 1;
    if (s->ns > 0 && step % s->stride != 0) return;
    if (s->ns == STATS_MAX) { /* keep every other point, twice the stride from now on */
        int k = 0;
        for (int i = 0; i < s->ns; i += 2, k++) {
            s->s_step[k] = s->s_step[i];
            s->s_loss[k] = s->s_loss[i];
            s->s_psnr[k] = s->s_psnr[i];
            s->s_sec[k] = s->s_sec[i];
        }
        s->ns = k;
        s->stride *= 2;
        if (step % s->stride != 0) return;
    }
    s->s_step[s->ns] = step;
    s->s_loss[s->ns] = (float)loss;
    s->s_psnr[s->ns] = (float)psnr;
    s->s_sec[s->ns] = (float)sec;
    s->ns++;
}

/* RUN/test.csv ("seconds,step,test_psnr,views") into the test points. */
static void read_test_csv(VwServer *s) {
    char path[1100];
    snprintf(path, sizeof path, "%s/test.csv", s->run_dir);
    FILE *f = fopen(path, "r");
    if (!f) return;
    char line[256];
    float sec[TESTS_MAX], ps[TESTS_MAX];
    long st[TESTS_MAX];
    int n = 0;
    while (n < TESTS_MAX && fgets(line, sizeof line, f)) {
        double a, c;
        long b;
        int v;
        if (sscanf(line, "%lf,%ld,%lf,%d", &a, &b, &c, &v) == 4 && isfinite(a) && isfinite(c)) {
            sec[n] = (float)a; st[n] = b; ps[n] = (float)c;
            n++;
        }
    }
    fclose(f);
    pthread_mutex_lock(&s->mu);
    memcpy(s->t_sec, sec, (size_t)n * sizeof *sec);
    memcpy(s->t_psnr, ps, (size_t)n * sizeof *ps);
    memcpy(s->t_step, st, (size_t)n * sizeof *st);
    s->nt = n;
    pthread_mutex_unlock(&s->mu);
}

void vw_server_add_stat(VwServer *s, long step, double loss, double psnr, double seconds) {
    pthread_mutex_lock(&s->mu);
    stat_add_locked(s, step, loss, psnr, seconds);
    s->step = step;
    int page = s->last_page > 0 && mono_now() - s->last_page < 10;
    pthread_mutex_unlock(&s->mu);
    /* the test PSNR points (--test-every) come from RUN/test.csv, while a page looks */
    if (page && mono_now() - s->last_test_read > 5) {
        s->last_test_read = mono_now();
        read_test_csv(s);
    }
}

void vw_server_load_logs(VwServer *s) {
    char path[1100];
    snprintf(path, sizeof path, "%s/log.csv", s->run_dir);
    FILE *f = fopen(path, "r");
    if (f) {
        char line[256];
        pthread_mutex_lock(&s->mu);
        while (fgets(line, sizeof line, f)) {
            long st;
            double loss, psnr, lr, sec;
            if (sscanf(line, "%ld,%lf,%lf,%lf,%lf", &st, &loss, &psnr, &lr, &sec) == 5) stat_add_locked(s, st, loss, psnr, sec);
        }
        pthread_mutex_unlock(&s->mu);
        fclose(f);
    }
    read_test_csv(s);
}

static char *stats_json(VwServer *s) {
    json_t *o = json_object(), *pts = json_array(), *tests = json_array();
    pthread_mutex_lock(&s->mu);
    json_object_set_new(o, "step", json_integer(s->step));
    json_object_set_new(o, "training", json_boolean(s->o.training && !s->stopping));
    for (int i = 0; i < s->ns; i++) {
        json_t *p = json_array();
        json_array_append_new(p, json_integer(s->s_step[i]));
        json_array_append_new(p, isfinite(s->s_loss[i]) ? json_real(s->s_loss[i]) : json_null());
        json_array_append_new(p, isfinite(s->s_psnr[i]) ? json_real(s->s_psnr[i]) : json_null());
        json_array_append_new(p, json_real(s->s_sec[i]));
        json_array_append_new(pts, p);
    }
    for (int i = 0; i < s->nt; i++) {
        json_t *p = json_array();
        json_array_append_new(p, json_integer(s->t_step[i]));
        json_array_append_new(p, json_real(s->t_psnr[i]));
        json_array_append_new(p, json_real(s->t_sec[i]));
        json_array_append_new(tests, p);
    }
    json_object_set_new(o, "frames", json_integer(s->frames_done));
    pthread_mutex_unlock(&s->mu);
    json_object_set_new(o, "train", pts);
    json_object_set_new(o, "test", tests);
    char *t = json_dumps(o, JSON_COMPACT | JSON_REAL_PRECISION(7));
    json_decref(o);
    return t;
}

// ----------------------------------------------------------------------------
// HTTP

typedef struct Req {
    char *uri;            /* the raw request target (NULL when too long) */
    size_t urilen;
    int started, refused;
    char *body;
    size_t blen, bcap;
    int too_big;
} Req;

static void *on_uri(void *cls, const char *uri, struct MHD_Connection *con) {
    (void)cls; (void)con;
    Req *q = calloc(1, sizeof *q);
    if (!q) return NULL;
    size_t n = strlen(uri);
    q->urilen = n;
    if (n <= VW_TARGET_MAX) q->uri = strndup(uri, n);
    return q;
}

static void on_done(void *cls, struct MHD_Connection *con, void **con_cls, enum MHD_RequestTerminationCode toe) {
    (void)cls; (void)con; (void)toe;
    Req *q = *con_cls;
    if (!q) return;
    free(q->uri);
    free(q->body);
    free(q);
    *con_cls = NULL;
}

static void on_log(void *cls, const char *fmt, va_list ap) {
    (void)cls;
    if (!getenv("CLNERF_VIEW_DEBUG")) return;
    fprintf(stderr, "clnerf: view: libmicrohttpd: ");
    vfprintf(stderr, fmt, ap);
}

static void common_headers(struct MHD_Response *r) {
    MHD_add_response_header(r, "Cache-Control", "no-store");
    MHD_add_response_header(r, "X-Content-Type-Options", "nosniff");
    MHD_add_response_header(r, "X-Frame-Options", "DENY");
    MHD_add_response_header(r, "Referrer-Policy", "no-referrer");
}

static enum MHD_Result reply(struct MHD_Connection *con, unsigned status, const char *type, void *data, size_t len,
                             int take) {
    struct MHD_Response *r = MHD_create_response_from_buffer(len, data, take ? MHD_RESPMEM_MUST_FREE : MHD_RESPMEM_PERSISTENT);
    if (!r) {
        if (take) free(data);
        return MHD_NO;
    }
    common_headers(r);
    MHD_add_response_header(r, "Content-Type", type);
    enum MHD_Result ok = MHD_queue_response(con, status, r);
    MHD_destroy_response(r);
    return ok;
}

static enum MHD_Result reply_error(struct MHD_Connection *con, unsigned status, const char *msg) {
    json_t *o = json_object();
    json_object_set_new(o, "error", json_string(msg));
    json_object_set_new(o, "status", json_integer(status));
    char *t = json_dumps(o, JSON_COMPACT);
    json_decref(o);
    if (!t) return MHD_NO;
    return reply(con, status, "application/json", t, strlen(t), 1);
}

static int const_time_eq(const char *a, const char *b) {
    size_t n = strlen(a), m = strlen(b);
    unsigned char d = (unsigned char)(n != m);
    for (size_t i = 0; i < n && i < m; i++) d |= (unsigned char)(a[i] ^ b[i]);
    return d == 0;
}

/* A loopback Host header: localhost, 127.x.y.z or [::1], with an optional port. */
static int host_is_loopback_name(const char *h) {
    char name[256];
    size_t n = strlen(h);
    if (n == 0 || n >= sizeof name) return 0;
    memcpy(name, h, n + 1);
    if (name[0] == '[') {
        char *e = strchr(name, ']');
        if (!e) return 0;
        *e = 0;
        return !strcmp(name + 1, "::1");
    }
    char *colon = strchr(name, ':');
    if (colon) *colon = 0;
    if (!strcmp(name, "localhost")) return 1;
    struct in_addr a;
    return inet_pton(AF_INET, name, &a) == 1 && (ntohl(a.s_addr) >> 24) == 127;
}

static const struct EmbeddedWebFile *web_file(const char *name) {
    for (int i = 0; i < clnerf_embedded_web_count; i++)
        if (!strcmp(clnerf_embedded_webs[i].name, name)) return &clnerf_embedded_webs[i];
    return NULL;
}

static const char *mime_of(const char *name) {
    const char *e = strrchr(name, '.');
    if (e && !strcmp(e, ".html")) return "text/html; charset=utf-8";
    if (e && !strcmp(e, ".js")) return "text/javascript; charset=utf-8";
    if (e && !strcmp(e, ".css")) return "text/css; charset=utf-8";
    return "application/octet-stream";
}

static enum MHD_Result serve_file(VwServer *s, struct MHD_Connection *con, const char *name, int set_cookie) {
    const struct EmbeddedWebFile *f = web_file(name);
    if (!f) return reply_error(con, 404, "no such page");
    struct MHD_Response *r = MHD_create_response_from_buffer(f->len, (void *)f->data, MHD_RESPMEM_PERSISTENT);
    if (!r) return MHD_NO;
    common_headers(r);
    MHD_add_response_header(r, "Content-Type", mime_of(name));
    if (!strcmp(mime_of(name), "text/html; charset=utf-8"))
        MHD_add_response_header(r, "Content-Security-Policy",
                                "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; script-src 'self'; "
                                "connect-src 'self'; frame-ancestors 'none'");
    if (set_cookie && s->token[0]) {
        char c[96];
        snprintf(c, sizeof c, "clnerf_token=%s; Path=/; HttpOnly; SameSite=Strict", s->token);
        MHD_add_response_header(r, "Set-Cookie", c);
    }
    enum MHD_Result ok = MHD_queue_response(con, 200, r);
    MHD_destroy_response(r);
    return ok;
}

static enum MHD_Result serve_frame(VwServer *s, struct MHD_Connection *con, const VwTarget *t) {
    char err[VW_ERR_MAX];
    Job *j = calloc(1, sizeof *j);
    if (!j) return reply_error(con, 503, "out of memory");
    int rc = vw_parse_frame(t, &j->req, err, sizeof err);
    if (rc) { free(j); return reply_error(con, (unsigned)rc, err); }
    j->kind = JOB_FRAME;
    double t0 = mono_now();
    char msg[320];
    rc = job_run(s, j, msg, sizeof msg);
    enum MHD_Result ok;
    if (rc) {
        ok = reply_error(con, (unsigned)rc, msg);
    } else {
        struct MHD_Response *r = MHD_create_response_from_buffer(j->pxlen, j->px, MHD_RESPMEM_MUST_FREE);
        if (!r) {
            ok = MHD_NO;
        } else {
            j->px = NULL; /* the response owns it */
            common_headers(r);
            MHD_add_response_header(r, "Content-Type", "application/octet-stream");
            char v[64];
            snprintf(v, sizeof v, "%d", j->rendered.w); MHD_add_response_header(r, "X-Frame-W", v);
            snprintf(v, sizeof v, "%d", j->rendered.h); MHD_add_response_header(r, "X-Frame-H", v);
            snprintf(v, sizeof v, "%ld", j->step); MHD_add_response_header(r, "X-Step", v);
            snprintf(v, sizeof v, "%ld", j->req.seq); MHD_add_response_header(r, "X-Seq", v);
            snprintf(v, sizeof v, "%.6g", j->near); MHD_add_response_header(r, "X-Depth-Near", v);
            snprintf(v, sizeof v, "%.6g", j->far); MHD_add_response_header(r, "X-Depth-Far", v);
            snprintf(v, sizeof v, "%.1f", j->render_ms); MHD_add_response_header(r, "X-Render-Ms", v);
            snprintf(v, sizeof v, "%.1f", (mono_now() - t0) * 1e3); MHD_add_response_header(r, "X-Server-Ms", v);
            /* the camera rendered, as a camera-path frame (dataset world, its size) */
            char *cam = vw_format_path(&j->rendered, 1, 0);
            json_t *root = cam ? json_loads(cam, 0, NULL) : NULL;
            char *one = root ? json_dumps(json_array_get(json_object_get(root, "frames"), 0), JSON_COMPACT | JSON_REAL_PRECISION(17)) : NULL;
            if (one) MHD_add_response_header(r, "X-Camera", one);
            free(one);
            json_decref(root);
            free(cam);
            ok = MHD_queue_response(con, 200, r);
            MHD_destroy_response(r);
        }
    }
    pthread_mutex_lock(&s->mu);
    job_unref(s, j);
    pthread_mutex_unlock(&s->mu);
    return ok;
}

static enum MHD_Result serve_gt(VwServer *s, struct MHD_Connection *con, const VwTarget *t) {
    const char *v = vw_arg(t, "cam");
    char *e = NULL;
    long k = v && v[0] ? strtol(v, &e, 10) : -1;
    pthread_mutex_lock(&s->mu);
    int ncam = s->info ? s->scene->ncam : 0;
    pthread_mutex_unlock(&s->mu);
    if (!v || !v[0] || *e || k < 0 || k >= ncam) return reply_error(con, 400, "gt: 'cam' must be a camera index of /api/info");
    Job *j = calloc(1, sizeof *j);
    if (!j) return reply_error(con, 503, "out of memory");
    j->kind = JOB_GT;
    j->cam = (int)k;
    char msg[320];
    int rc = job_run(s, j, msg, sizeof msg);
    enum MHD_Result ok;
    if (rc) {
        ok = reply_error(con, (unsigned)rc, msg);
    } else {
        struct MHD_Response *r = MHD_create_response_from_buffer(j->pxlen, j->px, MHD_RESPMEM_MUST_FREE);
        j->px = NULL;
        if (!r) {
            ok = MHD_NO;
        } else {
            common_headers(r);
            MHD_add_response_header(r, "Content-Type", "application/octet-stream");
            char b[32];
            snprintf(b, sizeof b, "%d", j->rendered.w); MHD_add_response_header(r, "X-Frame-W", b);
            snprintf(b, sizeof b, "%d", j->rendered.h); MHD_add_response_header(r, "X-Frame-H", b);
            ok = MHD_queue_response(con, 200, r);
            MHD_destroy_response(r);
        }
    }
    pthread_mutex_lock(&s->mu);
    job_unref(s, j);
    pthread_mutex_unlock(&s->mu);
    return ok;
}

static enum MHD_Result serve_save(VwServer *s, struct MHD_Connection *con, const VwTarget *t, const Req *q) {
    const char *name = vw_arg(t, "name");
    if (!name || !vw_path_name_ok(name)) return reply_error(con, 400, "path: 'name' must be 1..64 of [A-Za-z0-9_-]");
    if (q->too_big) return reply_error(con, 413, "path: the body is larger than 1 MiB");
    char err[VW_ERR_MAX];
    Job *j = calloc(1, sizeof *j);
    if (!j) return reply_error(con, 503, "out of memory");
    int rc = vw_parse_path(q->body ? q->body : "", q->blen, &j->frames, &j->nframes, &j->keyframes, err, sizeof err);
    if (rc) { free(j); return reply_error(con, (unsigned)rc, err); }
    j->kind = JOB_SAVE;
    snprintf(j->name, sizeof j->name, "%s", name);
    char msg[320];
    rc = job_run(s, j, msg, sizeof msg);
    enum MHD_Result ok;
    if (rc) {
        ok = reply_error(con, (unsigned)rc, msg);
    } else {
        ok = reply(con, 200, "application/json", j->px, j->pxlen, 1);
        j->px = NULL;
    }
    pthread_mutex_lock(&s->mu);
    job_unref(s, j);
    pthread_mutex_unlock(&s->mu);
    return ok;
}

/* Checks method, target, host and token; 0 when the request may go on, else the
 * response was queued (or MHD_NO). */
static int admit(VwServer *s, struct MHD_Connection *con, const char *method, Req *q, VwTarget *t, int *cookie_ok,
                 enum MHD_Result *res) {
    char err[VW_ERR_MAX];
    if (strcmp(method, "GET") && strcmp(method, "HEAD") && strcmp(method, "POST")) {
        *res = reply_error(con, 405, "only GET, HEAD and POST");
        return 1;
    }
    if (!q->uri) {
        snprintf(err, sizeof err, "request target of %zu bytes (at most %d)", q->urilen, VW_TARGET_MAX);
        *res = reply_error(con, 414, err);
        return 1;
    }
    int rc = vw_parse_target(q->uri, q->urilen, t, err, sizeof err);
    if (rc) { *res = reply_error(con, (unsigned)rc, err); return 1; }
    *cookie_ok = 0;
    if (s->token[0]) {
        const char *qt = vw_arg(t, "token");
        const char *ct = MHD_lookup_connection_value(con, MHD_COOKIE_KIND, "clnerf_token");
        int qok = qt && const_time_eq(qt, s->token), cok = ct && const_time_eq(ct, s->token);
        if (!qok && !cok) { *res = reply_error(con, 403, "a valid token is required: open the URL the viewer printed"); return 1; }
        *cookie_ok = cok;
    } else {
        const char *host = MHD_lookup_connection_value(con, MHD_HEADER_KIND, "Host");
        if (host && !host_is_loopback_name(host)) {
            *res = reply_error(con, 403, "this viewer only answers requests for localhost / 127.0.0.1 (start it with --host)");
            return 1;
        }
    }
    if (!strcmp(method, "POST")) {
        if (strcmp(t->path, "/api/path")) { *res = reply_error(con, 405, "POST only to /api/path"); return 1; }
        const char *x = MHD_lookup_connection_value(con, MHD_HEADER_KIND, "X-Clnerf");
        if (!x || strcmp(x, "1")) { *res = reply_error(con, 403, "POST needs the header X-Clnerf: 1"); return 1; }
        const char *cl = MHD_lookup_connection_value(con, MHD_HEADER_KIND, "Content-Length");
        if (cl) {
            char *e;
            errno = 0;
            unsigned long long n = strtoull(cl, &e, 10);
            if (*e || errno || n > VW_BODY_MAX) { *res = reply_error(con, 413, "path: the body is larger than 1 MiB"); return 1; }
        }
    }
    return 0;
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *con, const char *url, const char *method,
                                  const char *version, const char *upload_data, size_t *upload_size, void **con_cls) {
    (void)url; (void)version;
    VwServer *s = cls;
    Req *q = *con_cls;
    if (!q) return MHD_NO; /* out of memory in on_uri */
    VwTarget *t = malloc(sizeof *t);
    if (!t) return MHD_NO;
    enum MHD_Result res = MHD_YES;
    int cookie_ok = 0;
    if (!q->started) {
        q->started = 1;
        if (admit(s, con, method, q, t, &cookie_ok, &res)) {
            q->refused = 1;
            free(t);
            return res;
        }
        if (!strcmp(method, "POST")) { free(t); return MHD_YES; } /* the body comes next */
    } else {
        if (q->refused) { free(t); *upload_size = 0; return MHD_YES; }
        if (*upload_size) { /* a POST body, bounded */
            if (!q->too_big && q->blen + *upload_size <= VW_BODY_MAX) {
                if (q->blen + *upload_size > q->bcap) {
                    size_t cap = q->bcap ? q->bcap : 4096;
                    while (cap < q->blen + *upload_size) cap *= 2;
                    char *b = realloc(q->body, cap);
                    if (!b) { free(t); return MHD_NO; }
                    q->body = b;
                    q->bcap = cap;
                }
                memcpy(q->body + q->blen, upload_data, *upload_size);
                q->blen += *upload_size;
            } else {
                q->too_big = 1;
            }
            *upload_size = 0;
            free(t);
            return MHD_YES;
        }
        char err[VW_ERR_MAX];
        if (vw_parse_target(q->uri, q->urilen, t, err, sizeof err)) { free(t); return reply_error(con, 400, err); }
    }
    if (!strcmp(method, "POST")) {
        res = serve_save(s, con, t, q);
    } else if (!strcmp(t->path, "/") || !strcmp(t->path, "/index.html")) {
        res = serve_file(s, con, "index.html", vw_arg(t, "token") != NULL && !cookie_ok);
    } else if (!strcmp(t->path, "/app.js") || !strcmp(t->path, "/style.css")) {
        res = serve_file(s, con, t->path + 1, 0);
    } else if (!strcmp(t->path, "/api/info")) {
        pthread_mutex_lock(&s->mu);
        char *info = s->info ? strdup(s->info) : NULL;
        s->last_page = mono_now();
        pthread_mutex_unlock(&s->mu);
        res = info ? reply(con, 200, "application/json", info, strlen(info), 1)
                   : reply_error(con, 503, "the viewer is starting (no model yet)");
    } else if (!strcmp(t->path, "/api/stats")) {
        pthread_mutex_lock(&s->mu);
        s->last_page = mono_now();
        pthread_mutex_unlock(&s->mu);
        char *st = stats_json(s);
        res = st ? reply(con, 200, "application/json", st, strlen(st), 1) : MHD_NO;
    } else if (!strcmp(t->path, "/api/frame")) {
        res = serve_frame(s, con, t);
    } else if (!strcmp(t->path, "/api/gt")) {
        res = serve_gt(s, con, t);
    } else {
        res = reply_error(con, 404, "no such page");
    }
    free(t);
    return res;
}

// ----------------------------------------------------------------------------
// start and stop

static int random_token(char out[33]) {
    unsigned char b[16];
    size_t got = 0;
    while (got < sizeof b) {
        ssize_t r = getrandom(b + got, sizeof b - got, 0);
        if (r < 0) {
            if (errno == EINTR) continue;
            return -1;
        }
        got += (size_t)r;
    }
    for (int i = 0; i < 16; i++) snprintf(out + 2 * i, 3, "%02x", b[i]);
    return 0;
}

int vw_server_start(VwServer **out, const VwServerOpts *o) {
    *out = NULL;
    const char *host = o->host && o->host[0] ? o->host : "127.0.0.1";
    if (o->port < 0 || o->port > 65535) return cn_err(CN_EINPUT, "--port: %d is not a port (0..65535)", o->port);
    struct addrinfo hints, *ai = NULL;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE;
    char port[16];
    snprintf(port, sizeof port, "%d", o->port);
    int g = getaddrinfo(host, port, &hints, &ai);
    if (g != 0 || !ai) return cn_err(CN_EINPUT, "--host: cannot resolve '%s': %s", host, gai_strerror(g));
    struct sockaddr_storage sa;
    memset(&sa, 0, sizeof sa);
    memcpy(&sa, ai->ai_addr, ai->ai_addrlen);
    int v6 = ai->ai_family == AF_INET6;
    freeaddrinfo(ai);
    int loop;
    if (v6) {
        const struct sockaddr_in6 *a6 = (const struct sockaddr_in6 *)&sa;
        loop = IN6_IS_ADDR_LOOPBACK(&a6->sin6_addr) ||
               (IN6_IS_ADDR_V4MAPPED(&a6->sin6_addr) && a6->sin6_addr.s6_addr[12] == 127);
    } else {
        loop = (ntohl(((const struct sockaddr_in *)&sa)->sin_addr.s_addr) >> 24) == 127;
    }
    VwServer *s = calloc(1, sizeof *s);
    if (!s) return cn_err(CN_ERUNTIME, "view: out of memory");
    s->o = *o;
    if (!(s->o.preview_s > 0)) s->o.preview_s = 0.06;
    if (!(s->o.slice_s > 0)) s->o.slice_s = 0.03;
    snprintf(s->run_dir, sizeof s->run_dir, "%s", o->run_dir ? o->run_dir : ".");
    s->loopback = loop;
    s->stride = 1;
    if (!loop && random_token(s->token) != 0) {
        free(s);
        return cn_err(CN_ERUNTIME, "view: cannot draw a random token: %s", strerror(errno));
    }
    pthread_mutex_init(&s->mu, NULL);
    pthread_condattr_t ca;
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_cond_init(&s->work_cv, &ca);
    pthread_cond_init(&s->done_cv, &ca);
    pthread_condattr_destroy(&ca);
    json_object_seed(0); /* jansson's hash seed, once, before any thread uses it */
    unsigned flags = MHD_USE_THREAD_PER_CONNECTION | MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_ERROR_LOG |
                     (v6 ? MHD_USE_IPv6 : 0);
    s->d = MHD_start_daemon(flags, (uint16_t)o->port, NULL, NULL, on_request, s,
                            MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&sa,
                            MHD_OPTION_URI_LOG_CALLBACK, on_uri, s,
                            MHD_OPTION_NOTIFY_COMPLETED, on_done, s,
                            MHD_OPTION_EXTERNAL_LOGGER, on_log, s,
                            MHD_OPTION_CONNECTION_LIMIT, (unsigned)64,
                            MHD_OPTION_PER_IP_CONNECTION_LIMIT, (unsigned)32,
                            MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)120,
                            MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)(64 * 1024),
                            MHD_OPTION_END);
    if (!s->d) {
        int e = errno;
        pthread_mutex_destroy(&s->mu);
        pthread_cond_destroy(&s->work_cv);
        pthread_cond_destroy(&s->done_cv);
        free(s);
        return cn_err(CN_ERUNTIME, "view: cannot listen on %s port %d: %s", host, o->port,
                      e ? strerror(e) : "libmicrohttpd failed to start");
    }
    const union MHD_DaemonInfo *di = MHD_get_daemon_info(s->d, MHD_DAEMON_INFO_BIND_PORT);
    s->port = di ? di->port : o->port;
    const char *shown = v6 ? NULL : host;
    char h6[80];
    if (v6) { snprintf(h6, sizeof h6, "[%s]", host); shown = h6; }
    if (s->token[0]) snprintf(s->url, sizeof s->url, "http://%s:%d/?token=%s", shown, s->port, s->token);
    else snprintf(s->url, sizeof s->url, "http://%s:%d/", !strcmp(host, "127.0.0.1") || !strcmp(host, "localhost") ? "localhost" : shown, s->port);
    printf("view: %s\n", s->url);
    if (!loop) printf("view: listening on %s (not loopback): every request needs the token above\n", host);
    fflush(stdout);
    *out = s;
    return 0;
}

/* With s->mu held: no more work; queued jobs and the one in progress are dropped. */
static void end_work_locked(VwServer *s, const char *why) {
    if (!s->stopping) snprintf(s->stop_msg, sizeof s->stop_msg, "%s", why);
    s->stopping = 1;
    while (s->nq > 0) {
        Job *j = s->q[--s->nq];
        j->state = JS_DROPPED;
        job_unref(s, j);
    }
    if (s->cur) {
        if (s->frame_live) { vw_frame_free(&s->frame); s->frame_live = 0; }
        job_finish(s, s->cur, JS_DROPPED);
    }
    pthread_cond_broadcast(&s->done_cv);
    pthread_cond_broadcast(&s->work_cv);
}

void vw_server_end_work(VwServer *s, const char *why) {
    pthread_mutex_lock(&s->mu);
    end_work_locked(s, why);
    pthread_mutex_unlock(&s->mu);
}

void vw_server_stop(VwServer *s) {
    if (!s) return;
    pthread_mutex_lock(&s->mu);
    end_work_locked(s, "the viewer is stopping");
    pthread_mutex_unlock(&s->mu);
    MHD_stop_daemon(s->d);
    free(s->info);
    pthread_mutex_destroy(&s->mu);
    pthread_cond_destroy(&s->work_cv);
    pthread_cond_destroy(&s->done_cv);
    free(s);
}

const char *vw_server_url(const VwServer *s) { return s->url; }
int vw_server_port(const VwServer *s) { return s->port; }
