/* bench_model.c - bench's model rows: one full vanilla training step at the lego
 * config (1024 rays, 64 + 128 samples, 8 x 256, view directions) and rendering at
 * eval settings, on rays aimed at the origin from a sphere (no scene needed).
 * Model-FLOP utilisation = model FLOPs per step / time / OpenBLAS sgemm 2048^3. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../model/model.h"
#include "../model/ngp_ops.h"
#include "../util/util.h"
#include "bench.h"

static void lego_config(NerfConfig *cfg) {
    nerf_config_defaults(cfg);
    cfg->use_viewdirs = 1;
    cfg->white_bkgd = 1;
    cfg->N_samples = 64;
    cfg->N_importance = 128;
    cfg->N_rand = 1024;
    cfg->lrate_decay = 500;
    cfg->no_batching = 1;
}

/* R rays from a radius-4 sphere through points near the origin (Blender-like). */
static void make_rays(Clx *c, int R, RayBatch *b) {
    size_t f = sizeof(float);
    float *o = cn_malloc((size_t)R * 3 * f), *d = cn_malloc((size_t)R * 3 * f), *vd = cn_malloc((size_t)R * 3 * f);
    float *nr = cn_malloc((size_t)R * f), *fr = cn_malloc((size_t)R * f), *t = cn_malloc((size_t)R * 3 * f);
    for (int i = 0; i < R; i++) {
        float th = 6.2831853f * cn_rng_uniform(7, 1, (uint32_t)i), ph = 0.2f + cn_rng_uniform(7, 2, (uint32_t)i);
        float p[3] = {4 * cosf(th) * sinf(ph), 4 * sinf(th) * sinf(ph), 4 * cosf(ph)};
        float l = 0;
        for (int k = 0; k < 3; k++) {
            float q = 0.5f * (cn_rng_uniform(7, 3 + (uint32_t)k, (uint32_t)i) - 0.5f);
            o[3 * i + k] = p[k];
            d[3 * i + k] = q - p[k];
            l += d[3 * i + k] * d[3 * i + k];
            t[3 * i + k] = cn_rng_uniform(7, 9 + (uint32_t)k, (uint32_t)i);
        }
        l = sqrtf(l);
        for (int k = 0; k < 3; k++) vd[3 * i + k] = d[3 * i + k] / l;
        nr[i] = 2;
        fr[i] = 6;
    }
    b->R = R;
    b->o = clx_alloc_copy(c, o, (size_t)R * 3 * f);
    b->d = clx_alloc_copy(c, d, (size_t)R * 3 * f);
    b->vd = clx_alloc_copy(c, vd, (size_t)R * 3 * f);
    b->near = clx_alloc_copy(c, nr, (size_t)R * f);
    b->far = clx_alloc_copy(c, fr, (size_t)R * f);
    b->target = clx_alloc_copy(c, t, (size_t)R * 3 * f);
    free(o); free(d); free(vd); free(nr); free(fr); free(t);
}

static void free_rays(Clx *c, RayBatch *b) {
    clx_free(c, b->o); clx_free(c, b->d); clx_free(c, b->vd);
    clx_free(c, b->near); clx_free(c, b->far); clx_free(c, b->target);
}

typedef struct StepArg {
    Model *m;
    RayBatch *b;
    StepStats st;
    int step;
} StepArg;

static void one_step(void *arg) {
    StepArg *a = arg;
    if (a->m->train_step(a->m, a->b, ++a->step, 5e-4, &a->st) != 0) cn_die_last(CN_ERUNTIME);
}

void bench_hook_train_step(Bench *b) {
    Clx *c = b->c;
    NerfConfig cfg;
    lego_config(&cfg);
    if (b->quick) cfg.N_rand = 256; /* the same model, a quarter of the rays */
    Model *m = model_create(c, &cfg, NULL);
    if (!m) cn_die_last(CN_ERUNTIME);
    RayBatch rb;
    make_rays(c, cfg.N_rand, &rb);
    StepArg a;
    memset(&a, 0, sizeof a);
    a.m = m;
    a.b = &rb;
    double t = bench_time(b, one_step, &a);
    double gflops = a.st.flops / t * 1e-9;
    char shape[48];
    snprintf(shape, sizeof shape, "%d rays x (%d+%d)", cfg.N_rand, cfg.N_samples, cfg.N_importance);
    bench_add(b, "model", "vanilla train step (lego config)", shape, gflops, "GFLOP/s", b->sgemm_peak,
              "OpenBLAS sgemm 2048^3 (= model-FLOP utilisation)");
    bench_add(b, "model", "vanilla train step time", shape, t, "s", a.st.flops / (b->sgemm_peak * 1e9),
              "time at OpenBLAS sgemm peak");
    bench_add(b, "model", "vanilla train rays/s", shape, cfg.N_rand / t, "rays/s",
              cfg.N_rand / (a.st.flops / (b->sgemm_peak * 1e9)), "rays/s at OpenBLAS sgemm peak");
    free_rays(c, &rb);
    model_destroy(m);
}

typedef struct RenderArg {
    Model *m;
    RayBatch *b;
    RenderOut out;
} RenderArg;

static void render_once(void *arg) {
    RenderArg *a = arg;
    a->m->render(a->m, a->b, &a->out);
}

void bench_hook_render(Bench *b) {
    Clx *c = b->c;
    NerfConfig cfg;
    lego_config(&cfg);
    int R = b->quick ? 512 : 4096;
    cfg.chunk = R;
    Model *m = model_create(c, &cfg, NULL);
    if (!m) cn_die_last(CN_ERUNTIME);
    RayBatch rb;
    make_rays(c, R, &rb);
    RenderArg a;
    memset(&a, 0, sizeof a);
    a.m = m;
    a.b = &rb;
    a.out.rgb = clx_alloc(c, (size_t)R * 3 * sizeof(float));
    a.out.depth = clx_alloc(c, (size_t)R * sizeof(float));
    a.out.acc = clx_alloc(c, (size_t)R * sizeof(float));
    a.out.disp = clx_alloc(c, (size_t)R * sizeof(float));
    double t = bench_time(b, render_once, &a);
    /* forward FLOPs per ray: (64 coarse + 192 fine) samples x ~1.19 MFLOP (nerf-reference §2) */
    double flops_per_ray = (64.0 + 192.0) * 1.19e6;
    char shape[48];
    snprintf(shape, sizeof shape, "%d rays x (64+128), eval", R);
    bench_add(b, "model", "vanilla render rays/s", shape, R / t, "rays/s",
              b->sgemm_peak * 1e9 / flops_per_ray, "rays/s at OpenBLAS sgemm peak");
    clx_free(c, a.out.rgb); clx_free(c, a.out.depth); clx_free(c, a.out.acc); clx_free(c, a.out.disp);
    free_rays(c, &rb);
    model_destroy(m);
}

/* The fast mode's rows (src/model/ngp_bench.c measures them): each compared with the
 * copy kernel's bandwidth at its streamed bytes, or with OpenBLAS's sgemm peak at its
 * model FLOPs. */
void bench_hook_fast_mode(Bench *b) {
    NgpBenchRow rows[20];
    int n = ngp_bench_rows(b->c, b->quick, rows, 20);
    if (n < 0) cn_die_last(CN_ERUNTIME);
    double gather = 0; /* random 8-byte gathers/s over a table the size of the whole grid */
    for (int i = 0; i < n; i++)
        if (rows[i].gather_limit) gather = rows[i].value * rows[i].scale;
    for (int i = 0; i < n; i++) {
        const NgpBenchRow *r = &rows[i];
        double limit = 0;
        const char *what = "";
        if (r->gathers > 0 && gather > 0) { /* the hash grid: its lookups are random gathers */
            limit = gather / r->gathers / r->scale;
            what = "random 8-byte gathers (whole table)";
        } else if (r->bytes > 0) {
            limit = b->copy_gbs * 1e9 / r->bytes / r->scale;
            what = "copy kernel at its streamed bytes";
        } else if (r->flops > 0 && r->is_time) {
            limit = r->flops / (b->sgemm_peak * 1e9) * r->scale;
            what = "time at OpenBLAS sgemm peak";
        } else if (r->flops > 0) {
            limit = b->sgemm_peak * 1e9 / r->flops / r->scale;
            what = "OpenBLAS sgemm 2048^3 at its FLOPs";
        }
        if (!(limit > 0)) continue; /* no limit to compare with: not a bench row */
        bench_add(b, "fast", r->name, r->note, r->value, r->unit, limit, what);
    }
}
