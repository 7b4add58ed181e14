/* server.h - the live viewer's HTTP server (libmicrohttpd, a thread per connection)
 * and its work queue. HTTP threads only parse, check, queue and wait: every piece of
 * work (rendering a frame, reading a ground-truth image, saving a camera path) is
 * done by vw_server_service on the one thread that owns the model and its OpenCL
 * objects, which calls it between training steps (bounded by a time budget) or in
 * the loop of `clnerf view`. No OpenCL object, and no cn_err() message, is touched
 * by two threads.
 *
 * Routes (GET unless noted): / (index.html), /app.js, /style.css: the embedded page
 * (web/, nothing else is served); /api/info: the run, its cameras and scene centre;
 * /api/stats: the training curve; /api/frame?c2w=..&w=..&h=..&fl_x=..&fl_y=..&cx=..
 * &cy=..&mode=rgb|depth|opacity&scale=0..32&client=ID&seq=N: a frame as raw 8-bit RGB
 * (headers X-Frame-W/H, X-Step, X-Seq, X-Depth-Near/Far, X-Render-Ms, X-Camera);
 * /api/gt?cam=K: dataset camera K's image; POST /api/path?name=NAME: a camera path
 * (query.h) saved to RUN/paths/NAME.json. Security: see vw_server_start. */
#ifndef CLNERF_VIEW_SERVER_H
#define CLNERF_VIEW_SERVER_H

#include "../scene/scene.h"
#include "engine.h"

#define VW_QUEUE_MAX 16      /* queued jobs over all pages */
#define VW_WAIT_S 60.0       /* an HTTP thread waits this long for its job at most */

typedef struct VwServerOpts {
    const char *host;        /* address to bind: 127.0.0.1 unless given */
    int port;                /* 0: any free port (the URL printed says which) */
    const char *run_dir;     /* where /api/path saves (RUN/paths/) and log.csv/test.csv are read */
    int training;            /* 1: during `clnerf train --view` */
    double preview_s;        /* render time a preview frame aims at (0.06 s if 0) */
    double slice_s;          /* render time a slice aims at (0.03 s if 0): a camera the page
                                has left is dropped within about this long */
} VwServerOpts;

typedef struct VwServer VwServer;

/* Binds host:port and starts serving. A loopback host (127.0.0.0/8, ::1, localhost)
 * needs no token, but its requests must name a loopback Host (no DNS rebinding); any
 * other host makes every request carry a random 128-bit token (?token=, or the
 * cookie the page gets), printed in the URL. POSTs need the header X-Clnerf: 1 (no
 * cross-site forms). 0, or CN_EINPUT (bad host) / CN_ERUNTIME (cannot bind) with a
 * recorded message. Prints the URL to stdout. */
int vw_server_start(VwServer **out, const VwServerOpts *o);
/* Stops serving: waiting requests get 503, then the threads are joined. */
void vw_server_stop(VwServer *s);
const char *vw_server_url(const VwServer *s);
int vw_server_port(const VwServer *s);

// ---------------------------------------------------------------------------
// On the owner thread only:

/* The scene whose cameras the page shows (and whose images it reads); model type for
 * the page; called once before the first vw_server_service. */
void vw_server_set_scene(VwServer *s, const Scene *sc, const char *model_type, long step);
void vw_server_set_step(VwServer *s, long step);
/* A training step's numbers for the live curve. */
void vw_server_add_stat(VwServer *s, long step, double loss, double psnr, double seconds);
/* Reads RUN/log.csv (the curve of a finished run) and RUN/test.csv (its test PSNR). */
void vw_server_load_logs(VwServer *s);
/* 1 when a job is queued or running. */
int vw_server_pending(VwServer *s);
/* 1 when a page asked for anything in the last `seconds`. */
int vw_server_page_seen(VwServer *s, double seconds);
/* Waits until a job is queued (1) or timeout_s passes (0). */
int vw_server_wait(VwServer *s, double timeout_s);
/* Does queued work with e for about budget_s seconds (at least one slice when there
 * is work): returns the seconds spent. A slice is as many rays as the engine renders
 * in slice_s (at most max_slice; <= 0: the engine's capacity); stale frames (their
 * page asked for another since) are dropped at the next slice. */
double vw_server_service(VwServer *s, VwEngine *e, double budget_s, int max_slice);

/* No more work (the model is going away): queued and new requests get 503 saying why;
 * the page and /api/stats are still served until vw_server_stop. */
void vw_server_end_work(VwServer *s, const char *why);

/* What the owner thread did: frames rendered, seconds spent in vw_server_service. */
void vw_server_counts(VwServer *s, long *frames, long *dropped, double *seconds);

#endif
