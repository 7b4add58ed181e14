/* live.c - see live.h. */
#include "live.h"

#include <stdio.h>
#include <stdlib.h>

#include "../util/util.h"

#define LIVE_CREDIT_MAX 0.25  /* seconds of render time a quiet spell can bank */

struct VwLive {
    VwServer *srv;
    VwEngine e;
    int ready;
    double share, credit, last, train_s, view_s;
};

int vw_live_start(VwLive **out, const VwServerOpts *so, double share) {
    VwLive *lv = cn_calloc(1, sizeof *lv);
    lv->share = share > 0 ? share : 0.12;
    VwServerOpts o = *so;
    o.training = 1;
    if (!(o.slice_s > 0)) o.slice_s = 0.02; /* between two steps: short slices */
    int rc = vw_server_start(&lv->srv, &o);
    if (rc) {
        free(lv);
        return rc;
    }
    *out = lv;
    return 0;
}

void vw_live_hook(void *arg, const TrainHookInfo *hi) {
    VwLive *lv = arg;
    double now = cn_now();
    if (hi->final) {
        vw_server_end_work(lv->srv, "training has ended: view the run with clnerf view --run RUN");
        if (lv->ready) vw_engine_free(&lv->e);
        lv->ready = 0;
        return;
    }
    if (!lv->ready) {
        vw_engine_init(&lv->e, hi->m, hi->scene, 4096);
        vw_server_set_scene(lv->srv, hi->scene, hi->m->type, hi->step);
        lv->ready = 1;
        lv->last = now;
    }
    vw_server_add_stat(lv->srv, hi->step, hi->loss, hi->psnr, hi->seconds);
    double dt = now - lv->last; /* the step just taken (and its bookkeeping) */
    lv->train_s += dt;
    lv->credit += lv->share * dt;
    if (lv->credit > LIVE_CREDIT_MAX) lv->credit = LIVE_CREDIT_MAX;
    if (lv->credit > 0 && vw_server_pending(lv->srv)) {
        double spent = vw_server_service(lv->srv, &lv->e, lv->credit, 0);
        lv->credit -= spent;
        lv->view_s += spent;
    }
    lv->last = cn_now();
}

void vw_live_stop(VwLive *lv) {
    if (!lv) return;
    long frames, dropped;
    double secs;
    vw_server_counts(lv->srv, &frames, &dropped, &secs);
    vw_server_stop(lv->srv);
    if (lv->ready) vw_engine_free(&lv->e);
    printf("view: %ld frames rendered (%ld dropped as stale) in %.1f s, %.1f%% of the %.1f s of training\n", frames,
           dropped, lv->view_s, lv->train_s > 0 ? 100.0 * lv->view_s / lv->train_s : 0.0, lv->train_s);
    free(lv);
}
