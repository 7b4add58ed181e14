/* view.c - `clnerf view`: the live viewer of a trained run in the browser. The main
 * thread owns the model and renders the frames the pages ask for (src/view/server.h);
 * libmicrohttpd's threads only queue requests and wait. */
#define _POSIX_C_SOURCE 200809L
#include <signal.h>
#include <stdio.h>
#include <string.h>

#include "../cli/opt.h"
#include "../splat/splat_model.h"
#include "../train/train.h"
#include "../util/util.h"
#include "../view/engine.h"
#include "../view/server.h"
#include "cmd.h"

typedef struct ViewOpts {
    char run[OPT_STRLEN], host[OPT_STRLEN], device[OPT_STRLEN], splats[OPT_STRLEN], data[OPT_STRLEN], bg[OPT_STRLEN];
    int port, slice;
    double preview_ms, slice_ms;
} ViewOpts;

#define VO ViewOpts
static const OptDef view_defs[] = {
    OPT_S(VO, run, "run", "", "run directory written by clnerf train (or --splats)"),
    OPT_S(VO, splats, "splats", "", "view this 3D Gaussian splatting .ply instead of a run, with --data DIR's cameras"),
    OPT_S(VO, data, "data", "", "with --splats: the scene whose cameras are shown (its images may be absent)"),
    OPT_S(VO, bg, "bg", "auto", "with --splats: the background, auto (white for Blender scenes, else black), white, black or R,G,B"),
    OPT_I(VO, port, "port", "7007", 0, 65535, "port to listen on (0: any free port; the URL printed says which)"),
    OPT_S(VO, host, "host", "127.0.0.1", "address to listen on; any but loopback makes every request need the printed token"),
    OPT_F(VO, preview_ms, "preview-ms", "60", 5, 5000, "render time a quick frame (while the camera moves) aims at"),
    OPT_F(VO, slice_ms, "slice-ms", "30", 1, 5000, "render time between checks for a newer camera (a frame for a camera the page left is dropped)"),
    OPT_I(VO, slice, "max-slice", "16384", 256, 1 << 20, "rays rendered between checks for a newer camera at most"),
    OPT_S(VO, device, "device", "auto", "OpenCL device: auto, cpu, gpu, accelerator, P:D, N or part of a name"),
    OPT_END,
};
#undef VO

static ViewOpts g_o;
static unsigned char g_given[OPT_MAXROWS]; /* which options were given (opt_was_set) */
static const OptGroup groups[] = {{"view options", view_defs, &g_o, g_given}};

void help_view(FILE *f) {
    opt_help(f,
             "usage: clnerf view --run RUN | --splats FILE.ply --data DIR [--port 7007] [--host 127.0.0.1]\n"
             "Serves a page (http://localhost:PORT/) that renders the run from any angle: drag to orbit,\n"
             "right-drag or shift-drag to pan, wheel or pinch to zoom; the dataset's cameras drawn as\n"
             "frustums (click one to jump to it and see its ground truth); RGB, depth and opacity; a quick\n"
             "low-resolution frame while the camera moves, refined to full size when it rests; snapshots\n"
             "to PNG; keyframes saved as a camera path for clnerf render --path FILE.json. From another\n"
             "machine: ssh -L 7007:localhost:7007 HOST, then open http://localhost:7007/ there. During\n"
             "training: clnerf train ... --view. Ctrl-C stops it.",
             groups, 1);
}

static volatile sig_atomic_t g_stop;
static void on_signal(int sig) { g_stop = sig; }

int cmd_view(int argc, char **argv) {
    opt_defaults(groups, 1);
    CMD_PARSE(groups, 1, argc, argv, help_view);
    if (!g_o.run[0] == !g_o.splats[0] || (g_o.splats[0] && !g_o.data[0])) {
        cn_err(CN_EINPUT, "command line: give --run RUN (a directory written by clnerf train) or --splats FILE.ply with "
               "--data DIR (the scene whose cameras are shown)%s", g_o.run[0] && g_o.splats[0] ? ", not both" : "");
        cn_report();
        return CN_EINPUT;
    }
    Run r;
    RunSource src = {g_o.data, NULL, SPLIT_TEST, 0, 0, 0};
    int rc = g_o.splats[0] ? splat_run_open(&r, g_o.splats, &src, g_o.device, 0, g_o.bg)
                           : run_open(&r, g_o.run, NULL, g_o.device, 0);
    if (rc) { cn_report(); return rc; }
    const char *what = g_o.splats[0] ? g_o.splats : g_o.run;
    printf("run %s: %s model at step %d, %d cameras, device %s\n", what, r.model->type, r.step, r.scene.ncam,
           r.cl.name);
    /* a splat set's camera paths go to FILE/paths/ (FILE: the .ply without .ply) */
    VwServerOpts so = {g_o.host, g_o.port, r.dir, 0, g_o.preview_ms / 1e3, g_o.slice_ms / 1e3};
    VwServer *srv;
    if ((rc = vw_server_start(&srv, &so)) != 0) {
        cn_report();
        run_close(&r);
        return rc;
    }
    VwEngine e;
    vw_engine_init(&e, r.model, &r.scene, g_o.slice);
    vw_server_set_scene(srv, &r.scene, r.model->type, r.step);
    vw_server_load_logs(srv);
    {   /* warm-up: build the kernels and measure the speed before a page asks */
        const Camera *c = &r.scene.cams[0];
        VwCamera vc = {{0}, c->w, c->h, c->fx, c->fy, c->cx, c->cy}, sm;
        memcpy(vc.c2w, c->c2w_orig, sizeof vc.c2w);
        VwFrame f;
        double t0 = cn_now();
        for (int k = 0; k < 2; k++) { /* the first builds, the second measures */
            int side = k ? 96 : 16;
            vw_camera_resize(&vc, c->w < side ? c->w : side, c->h < side ? c->h : side, &sm);
            e.rays_per_s = 0;
            vw_frame_begin(&e, &f, &sm, VW_MODE_RGB);
            while (!vw_frame_step(&e, &f, 0)) {}
            vw_frame_free(&f);
        }
        printf("view: ready (warm-up %.2f s, %.0f rays/s); Ctrl-C stops\n", cn_now() - t0, e.rays_per_s);
        fflush(stdout);
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    while (!g_stop)
        if (vw_server_wait(srv, 0.2)) vw_server_service(srv, &e, 0.2, g_o.slice);
    long frames, dropped;
    double secs;
    vw_server_counts(srv, &frames, &dropped, &secs);
    vw_server_stop(srv);
    vw_engine_free(&e);
    run_close(&r);
    printf("view: stopped by signal %d: %ld frames rendered (%ld dropped as stale) in %.1f s\n", (int)g_stop, frames,
           dropped, secs);
    return 0;
}
