/* ngp.c - the fast mode (--model ngp), instant-ngp class: a multiresolution hash
 * grid and spherical harmonics feed a density net (2L -> 64 -> 16) and a colour net
 * (32 -> 64 -> 64 -> 3); an occupancy grid lets rays skip empty space.
 *
 * A training step, all on the device (only sample counts and the loss come back):
 *  1. every occ_every steps, the occupancy grid update (every cell while warming up,
 *     then ncell/occ_div cells at random plus as many picks among the occupied ones);
 *  2. pass A (density only): rays march in rounds of a few occupied steps (slots of K
 *     per ray), get their hash-grid features and log-density, and absorb them into
 *     their transmittance until it falls below t_thresh. Every sample is kept in the
 *     pass-A store with its index in its ray (or "not taken"). Rays go in chunks until
 *     the sample budget is full; the rays past it are left out of this step
 *     (instant-ngp's batch sizing);
 *  3. pass B: the taken samples are gathered into per-ray segments (prefix sums: no
 *     second march, no second hash lookup) and go through the rest of the network
 *     with activations kept; volume rendering, MSE and its gradient; the backward of
 *     both nets, the hash grid's scatter-add, and Adam.
 * Rendering is the same without jitter and without the backward (two other renderers,
 * NgpHyper.render_two_pass, serve as cross-checks).
 *
 * Parameter buffer: [hash table | 5 weight matrices | occupancy grid | live samples
 * per ray]; the first two are trained; "state.occupancy" and "state.live_per_ray" (the
 * running estimate that sizes pass A's chunks, hence which rays fit the budget) are
 * only kept there so that checkpoints carry them and a resumed run equals an
 * uninterrupted one (the grid works on its own copy, rebuilt from the parameter
 * buffer at the first render or step: weights are loaded before that, and the
 * updates keep both equal). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"
#include "model.h"
#include "ngp_ops.h"

typedef struct NgpImpl {
    NgpHyper h;
    NgpOps o;
    NgpNet w;
    size_t n_train, occ_off, lpr_off;
    float bmin[3], bmax[3], bg[3];
    NgpStep st;        /* step length: max(dt, cone * s) */
    int contract;      /* unbounded: scene contraction outside the box [bmin, bmax] */
    int random_bg;     /* random_bkgd: batches with alpha get a random background per ray */
    float far_min;     /* unbounded: rays march at least this far */
    int G, ncell, nwords;
    /* occupancy grid */
    cl_mem occ, tmp, bits, wcnt, woffs, list, nocc, fsum_b, fsum, loss;
    int occ_synced;
    /* h.half_table: renders read a half copy of the hash table (th), made from the
     * parameters when they have changed since (Adam step th_t; th_t < 0: not yet);
     * training reads the parameters themselves */
    cl_mem th;
    int th_t, rendering;
    int render_mode; /* while rendering: the renderer chosen (render_two_pass's values) */
    /* per ray, indexed by the ray's index in its batch */
    int rcap;
    cl_mem iota, kpos, T, live, kstop, flag, alive[2], cnt, offs, ray_err, acc_rgb, acc_d, acc_a;
    cl_mem ncol; /* renders with render_min_w: the coloured samples per ray */
    cl_mem sc_depth, sc_acc, sc_disp; /* stand-ins for the render outputs a caller leaves NULL */
    cl_mem rbg, rtarget;              /* random_bkgd: per ray background and target (R x 3) */
    cl_mem bgc;                       /* the fixed background colour (4 floats) */
    uint32_t *h_live, *h_offs;
    /* per sample: capacity scap, leading dimension ld */
    size_t scap;
    int ld;
    cl_mem s_ray, s_k, s_s, cell, x01, enc, cin, hid, h1, h2, rgb, dlogit, dsig, denc;
    /* training pass A's samples, kept for pass B: capacity stcap, leading dim stld, rows used */
    size_t stcap, st_used;
    int stld;
    cl_mem st_ray, st_k, st_s, st_j, st_x, st_enc, st_raw;
    cl_mem st_geo; /* rendering (geo_store): the colour net's input rows, the density net's 16 outputs
                    * (pass B runs only the colour net) and the SH rows */
    cl_mem st_rgb; /* rendering (geo_store): the colour net's outputs, in the store's rows */
    cl_mem st_idx; /* rendering: the store rows of each ray's coloured samples (capacity idx_cap) */
    size_t idx_cap;
    int geo_store;
    /* rendering (geo_store): a round's hash-grid features (F*L x rld, capacity rcap_enc), read
     * only by that round's density net, so the store keeps no features (st_enc is
     * allocated for training only) */
    cl_mem renc;
    size_t rcap_enc;
    int rld;
    /* rendering rounds' marching slots (before compaction): capacity qcap, leading dim qld */
    size_t qcap;
    int qld;
    cl_mem q_ray, q_k, q_s, q_x;
    NgpProfile prof;
    double t_mark;
    double live_per_ray; /* running estimates of live samples per ray (pass A chunk sizes) */
    double live_render;
} NgpImpl;

const char *const ngp_phase_names[NGP_NT] = {"occupancy update", "pass A (density)", "march", "forward",
                                             "render + loss", "MLP backward", "weight grads",
                                             "hash backward", "adam"};

const NgpProfile *ngp_profile(const Model *m) { return &((const NgpImpl *)m->impl)->prof; }

/* With profiling on: waits and adds the time since the last mark to phase p. */
static void mark(Clx *c, NgpImpl *I, int p) {
    if (!I->h.profile) return;
    clx_finish(c);
    double t = cn_now();
    if (p >= 0) I->prof.t[p] += t - I->t_mark;
    I->t_mark = t;
}

#define OCC_CHUNK (1 << 18)
#define OCC_WARM_MAX (1 << 21) /* cells per warm-up update at most (a 128^3 grid: all) */

// ---------------------------------------------------------------------------
// buffers

static cl_mem zalloc(NgpImpl *I, size_t bytes) { return ngp_zalloc(&I->o, bytes); }

static void fill_u32(NgpImpl *I, cl_mem m, size_t first, size_t n, uint32_t v) { ngp_fill_u32(&I->o, m, first, n, v); }

/* The hash forward of rows base..base+N-1 (ld) of x01 into enc: from the parameters
 * when training, from their half copy when rendering with h.half_table (instant-ngp's
 * grid is half precision; half the bytes read: a lego view's encoding 0.7-0.8x the
 * time, its PSNR the same to 1e-4 dB). The copy is remade after the parameters
 * change: Adam steps, or (as the occupancy grid's copy) a load before the first use. */
static void hash_fwd_m(Model *m, int base, int N, int ld, cl_mem x01, cl_mem enc, int ebase, int eld) {
    NgpImpl *I = m->impl;
    if (!I->rendering || !I->h.half_table) {
        ngp_hash_fwd_into(&I->o, base, N, ld, x01, dp(m->params, 0), 0, enc, ebase, eld);
        return;
    }
    if (!I->th) I->th = zalloc(I, I->o.g.n_entries * (size_t)I->o.g.F * 2); /* at the first render */
    if (I->th_t != m->adam_t) {
        ngp_table_to_half(&I->o, dp(m->params, 0), I->th);
        I->th_t = m->adam_t;
    }
    ngp_hash_fwd_into(&I->o, base, N, ld, x01, dp(I->th, 0), 1, enc, ebase, eld);
}

static void free_rays(Clx *c, NgpImpl *I) {
    cl_mem *r[] = {&I->iota, &I->kpos, &I->T, &I->live, &I->kstop, &I->flag, &I->alive[0], &I->alive[1],
                   &I->cnt, &I->offs, &I->ray_err, &I->acc_rgb, &I->acc_d, &I->acc_a, &I->ncol,
                   &I->sc_depth, &I->sc_acc, &I->sc_disp, &I->rbg, &I->rtarget};
    for (size_t i = 0; i < sizeof r / sizeof *r; i++) { clx_free(c, *r[i]); *r[i] = NULL; }
    free(I->h_live); free(I->h_offs);
    I->h_live = I->h_offs = NULL;
}

static void ensure_rays(Clx *c, NgpImpl *I, int R) {
    if (R <= I->rcap) return;
    free_rays(c, I);
    int cap = R < 1024 ? 1024 : R;
    size_t b = (size_t)cap * 4, b1 = ((size_t)cap + 1) * 4;
    uint32_t *io = cn_malloc(b);
    for (int i = 0; i < cap; i++) io[i] = (uint32_t)i;
    I->iota = clx_alloc_copy(c, io, b);
    free(io);
    I->kpos = zalloc(I, b); I->T = zalloc(I, b); I->live = zalloc(I, b); I->kstop = zalloc(I, b);
    I->flag = zalloc(I, b); I->alive[0] = zalloc(I, b); I->alive[1] = zalloc(I, b);
    I->cnt = zalloc(I, b1); I->offs = zalloc(I, b1); I->ray_err = zalloc(I, b);
    I->acc_rgb = zalloc(I, 3 * b); I->acc_d = zalloc(I, b); I->acc_a = zalloc(I, b); I->ncol = zalloc(I, b);
    I->sc_depth = zalloc(I, b); I->sc_acc = zalloc(I, b); I->sc_disp = zalloc(I, b);
    if (I->random_bg) { I->rbg = zalloc(I, 3 * b); I->rtarget = zalloc(I, 3 * b); }
    I->h_live = cn_malloc(b);
    I->h_offs = cn_malloc(b1);
    I->rcap = cap;
}

static void free_samples(Clx *c, NgpImpl *I) {
    cl_mem *s[] = {&I->s_ray, &I->s_k, &I->s_s, &I->cell, &I->x01, &I->enc, &I->cin, &I->hid, &I->h1,
                   &I->h2, &I->rgb, &I->dlogit, &I->dsig, &I->denc};
    for (size_t i = 0; i < sizeof s / sizeof *s; i++) { clx_free(c, *s[i]); *s[i] = NULL; }
}

static void free_store(Clx *c, NgpImpl *I) {
    cl_mem *q[] = {&I->st_ray, &I->st_k, &I->st_s, &I->st_j, &I->st_x, &I->st_enc, &I->st_raw, &I->st_geo, &I->st_rgb,
                   &I->st_idx};
    for (int i = 0; i < 10; i++) { clx_free(c, *q[i]); *q[i] = NULL; }
    I->stcap = 0;
    I->idx_cap = 0;
    clx_free(c, I->renc);
    I->renc = NULL;
    I->rcap_enc = 0;
}

/* A render round's feature scratch for n samples. */
static void ensure_renc(Clx *c, NgpImpl *I, size_t n) {
    if (n <= I->rcap_enc && I->renc) return;
    clx_free(c, I->renc);
    size_t cap = n < 4096 ? 4096 : n + n / 8, ld;
    if (cap < 2 * I->rcap_enc) cap = 2 * I->rcap_enc; /* see ensure_samples */
    ld = ngp_ld(cap);
    I->rcap_enc = ngp_pad(cap);
    I->rld = (int)ld;
    I->renc = zalloc(I, (size_t)I->o.g.F * I->o.g.L * ld * 4);
}

/* Room for rows [0, need) in the pass-A store, keeping rows [0, st_used) (and the
 * rows of the density net's outputs when geo_store; the features' rows unless
 * geo_store, and always once they exist). */
static void store_reserve(Clx *c, NgpImpl *I, size_t need) {
    if (need <= I->stcap && I->st_ray && (!I->geo_store || I->st_geo) && (I->geo_store || I->st_enc)) return;
    size_t cap = need < (1 << 16) ? (1 << 16) : need + need / 2, nenc = (size_t)I->o.g.F * I->o.g.L;
    if (cap < I->stcap) cap = I->stcap; /* (a first geo_store render after training: the same size) */
    /* renders grow by doubling (see ensure_samples); a render after training that only
     * adds the density net's output rows keeps the training's capacity */
    if (I->rendering && need > I->stcap && cap < 2 * I->stcap) cap = 2 * I->stcap;
    size_t ld = ngp_ld(cap);
    cl_mem *q[] = {&I->st_ray, &I->st_k, &I->st_s, &I->st_j, &I->st_x, &I->st_enc, &I->st_raw, &I->st_geo, &I->st_rgb};
    int geo = I->geo_store || I->st_geo;
    size_t rows[] = {1, 1, 1, 1, 3, !I->geo_store || I->st_enc ? nenc : 0, 1, geo ? NGP_CIN : 0, geo ? 3 : 0},
           used = I->st_used,
           old = (size_t)I->stld;
    for (int i = 0; i < 9; i++) {
        if (!rows[i]) continue;
        cl_mem nw = zalloc(I, rows[i] * ld * 4);
        if (*q[i] && used)
            for (size_t r = 0; r < rows[i]; r++) clx_copy_region(c, nw, r * ld * 4, *q[i], r * old * 4, used * 4);
        clx_free(c, *q[i]);
        *q[i] = nw;
    }
    I->stcap = ngp_pad(cap);
    I->stld = (int)ld;
}

static void free_slots(Clx *c, NgpImpl *I) {
    cl_mem *q[] = {&I->q_ray, &I->q_k, &I->q_s, &I->q_x};
    for (int i = 0; i < 4; i++) { clx_free(c, *q[i]); *q[i] = NULL; }
}

/* Marching slots for n samples (rendering rounds). */
static void ensure_slots(Clx *c, NgpImpl *I, size_t n) {
    if (n <= I->qcap && I->q_ray) return;
    free_slots(c, I);
    size_t cap = n < 4096 ? 4096 : n + n / 8, ld;
    if (I->rendering && cap < 2 * I->qcap) cap = 2 * I->qcap; /* see ensure_samples */
    ld = ngp_ld(cap);
    I->qcap = ngp_pad(cap);
    I->qld = (int)ld;
    I->q_ray = zalloc(I, ld * 4); I->q_k = zalloc(I, ld * 4); I->q_s = zalloc(I, ld * 4);
    I->q_x = zalloc(I, 3 * ld * 4);
}

/* Sample arrays for n samples, with the training-only ones (activations and
 * gradients) when train (contents are not kept: callers only grow them between
 * phases). */
static void ensure_samples(Clx *c, NgpImpl *I, size_t n, int train) {
    /* the default renderer's pass B takes the density net's outputs from pass A into the
     * colour net's input rows: no hash-grid features (32 of its 74 rows a sample) */
    int need_enc = train || !I->rendering || I->render_mode;
    if (n <= I->scap && I->s_ray && (!train || I->hid) && (!need_enc || I->enc)) return;
    /* the capacity only grows, but a training step after renders sizes the buffers
     * (with its activations, 200 more rows a sample) by its own count, not the renders' */
    if (n < I->scap && !(train && !I->hid)) n = I->scap;
    free_samples(c, I);
    size_t cap = n < 4096 ? 4096 : n + n / 8;
    /* Renders grow by doubling: a view's chunks of rays differ in samples (the object
     * fills some rows of the image), and each growth is a new zero-filled buffer,
     * first touched page by page (about 0.45 ms a MB here): +1/8 steps regrew the
     * buffers through the first views (a lego view 0.1-0.2 s longer, 635 MB allocated
     * for the first 400x400 view, 809 MB after two). Training keeps +1/8: its counts
     * are near the sample budget from the first steps. */
    if (I->rendering && cap < 2 * I->scap) cap = 2 * I->scap;
    size_t ld = ngp_ld(cap), f = 4, nenc = (size_t)I->o.g.F * I->o.g.L;
    I->scap = ngp_pad(cap);
    I->ld = (int)ld;
    I->s_ray = zalloc(I, ld * f); I->s_k = zalloc(I, ld * f); I->s_s = zalloc(I, ld * f); I->cell = zalloc(I, ld * f);
    I->x01 = zalloc(I, 3 * ld * f); I->enc = need_enc ? zalloc(I, nenc * ld * f) : NULL;
    I->cin = zalloc(I, NGP_CIN * ld * f);
    I->rgb = zalloc(I, 3 * ld * f);
    if (!train) return;
    I->hid = zalloc(I, NGP_HROWS * ld * f); /* values and ReLU masks */
    I->h1 = zalloc(I, NGP_HROWS * ld * f); I->h2 = zalloc(I, NGP_HROWS * ld * f);
    I->dlogit = zalloc(I, 3 * ld * f); I->dsig = zalloc(I, ld * f);
    I->denc = zalloc(I, nenc * ld * f); /* the MLPs' other gradients are NgpOps scratch (ngp_mlp_bwd) */
}

// ---------------------------------------------------------------------------
// occupancy grid

static void occ_bits_rebuild(NgpImpl *I) {
    ngp_fsum(&I->o, I->ncell, I->occ, I->fsum_b, I->fsum);
    ngp_occ_bits(&I->o, I->ncell, I->occ, I->fsum, I->h.occ_thresh, I->bits, I->wcnt);
}

/* The grid's working copy from the parameter buffer (after a checkpoint load). */
static void occ_sync(Model *m) {
    NgpImpl *I = m->impl;
    clx_copy_region(m->c, I->occ, 0, m->params, I->occ_off * 4, (size_t)I->ncell * 4);
    float lpr;
    clx_read_at(m->c, m->params, I->lpr_off * 4, &lpr, 4);
    I->live_per_ray = isfinite(lpr) && lpr >= 0 ? lpr : 256;
    occ_bits_rebuild(I);
    I->occ_synced = 1;
}

static NgpMarch march_args(const Model *m, const RayBatch *b, int jitter, uint32_t stream) {
    const NgpImpl *I = m->impl;
    NgpMarch mp;
    mp.o = b->o; mp.d = b->d; mp.near = b->near; mp.far = b->far;
    for (int a = 0; a < 3; a++) { mp.bmin[a] = I->bmin[a]; mp.bmax[a] = I->bmax[a]; }
    mp.G = I->G; mp.bits = I->bits;
    mp.st = I->st; mp.contract = I->contract; mp.far_min = I->far_min;
    mp.seed = (uint32_t)m->cfg.seed; mp.stream = stream; mp.jitter = jitter;
    return mp;
}

/* Log-density of n points x01 into cin row 0. */
static void density_eval(Model *m, int n) {
    NgpImpl *I = m->impl;
    hash_fwd_m(m, 0, n, I->ld, I->x01, I->enc, 0, I->ld);
    ngp_dens_sigma(&I->o, n, I->ld, I->enc, m->params, &I->w, I->cin);
}

static void occ_update(Model *m, int step) {
    NgpImpl *I = m->impl;
    Clx *c = m->c;
    uint32_t seed = (uint32_t)m->cfg.seed ^ 0x5bd1e995u, stream = (uint32_t)step * 64u;
    ensure_samples(c, I, OCC_CHUNK, 0);
    int warm = step < I->h.occ_warmup;
    if (!warm) { /* the occupied cells' list, from the current bits */
        ngp_scan(&I->o, I->nwords, I->wcnt, I->woffs);
        ngp_occ_list(&I->o, I->nwords, I->bits, I->woffs, I->list);
        clx_copy_region(c, I->nocc, 0, I->woffs, (size_t)I->nwords * 4, 4);
    }
    /* warm-up: every cell once (grids above OCC_WARM_MAX cells: that many in turn); then
     * ncell/occ_div uniform and as many occupied picks (instant-ngp: occ_div 4; larger is
     * cheaper on a CPU) */
    int parts = warm ? 1 : 2, chunk = 0, wtot = I->ncell < OCC_WARM_MAX ? I->ncell : OCC_WARM_MAX;
    uint32_t wbase = (uint32_t)(((long)(step / (I->h.occ_every > 0 ? I->h.occ_every : 1)) * wtot) % I->ncell);
    for (int part = 0; part < parts; part++) {
        int total = warm ? wtot : I->ncell / I->h.occ_div, mode = warm ? 0 : 1 + part;
        for (int base = 0; base < total; base += OCC_CHUNK, chunk++) {
            int n = total - base < OCC_CHUNK ? total - base : OCC_CHUNK;
            uint32_t first = warm ? wbase + (uint32_t)base : (uint32_t)base; /* mode 0 wraps around the grid */
            ngp_occ_points(&I->o, n, mode, first, seed, stream + 2u * (uint32_t)chunk, I->G, I->list,
                           I->nocc, I->cell, I->x01, I->ld);
            density_eval(m, n);
            ngp_occ_splat(&I->o, n, I->cell, I->cin, I->st.dt, I->tmp);
        }
    }
    ngp_occ_ema(&I->o, I->ncell, I->occ, I->tmp, I->h.occ_decay);
    occ_bits_rebuild(I);
    clx_copy_region(c, m->params, I->occ_off * 4, I->occ, 0, (size_t)I->ncell * 4);
}

// ---------------------------------------------------------------------------
// pass A: live samples per ray (density only, rounds of a few steps per ray)

/* Steps per ray in a round: about budget samples in all, more per ray as rays finish
 * (the last ones take long strides, so there are few rounds). */
static int round_k(const NgpImpl *I, long budget, int na) {
    long K = budget / (na > 0 ? na : 1);
    if (K < I->h.kmin) K = I->h.kmin;
    if (K > I->h.kmax) K = I->h.kmax;
    return (int)K;
}

/* The samples of a chunk's rounds: n rays times about half the live samples per ray
 * (so most rays finish in two or three rounds, with little overshoot), at most
 * round_budget. */
static long round_budget(const NgpImpl *I, int n, double live_per_ray) {
    double k = 0.5 * live_per_ray;
    if (k < I->h.kmin) k = I->h.kmin;
    double b = k * n;
    return b < I->h.round_budget ? (long)b : (long)I->h.round_budget;
}

/* Whether a render skips the colour net for the samples before a ray's summed weight
 * reaches render_min_w (pass A weighs them, render_store colours the others). */
static int colour_skip(const NgpImpl *I) { return I->rendering && I->h.render_min_w > 0; }

/* Rays [r0, r1) of b: live[r] and kstop[r]. Returns the samples evaluated. With
 * store, each round's samples (points, hash-grid features, densities and their index
 * in their ray, or K_END when not taken) are appended to the pass-A store for pass B;
 * else they are scratch. */
static long pass_a(Model *m, const RayBatch *b, int r0, int r1, int jitter, uint32_t stream, int store,
                   double live_per_ray) {
    NgpImpl *I = m->impl;
    Clx *c = m->c;
    int n = r1 - r0, cur = 0;
    float one = 1.0f;
    uint32_t one_bits;
    memcpy(&one_bits, &one, 4);
    fill_u32(I, I->kpos, (size_t)r0, (size_t)n, 0);
    fill_u32(I, I->T, (size_t)r0, (size_t)n, one_bits);
    fill_u32(I, I->live, (size_t)r0, (size_t)n, 0);
    fill_u32(I, I->kstop, (size_t)r0, (size_t)n, NGP_K_END);
    /* renders with render_min_w: the weights of the samples as they are taken (see render_store) */
    NgpAbsorbW aw = {0, NULL, NULL, NULL, NULL, NULL};
    if (store && I->geo_store && colour_skip(I)) {
        aw.min_w = I->h.render_min_w;
        aw.ncol = I->ncol; aw.acc_a = I->acc_a; aw.acc_d = I->acc_d; aw.acc_s = I->acc_rgb; /* (row 0 of 3) */
        fill_u32(I, I->ncol, (size_t)r0, (size_t)n, 0);
        fill_u32(I, I->acc_a, (size_t)r0, (size_t)n, 0);
        fill_u32(I, I->acc_d, (size_t)r0, (size_t)n, 0);
        fill_u32(I, I->acc_rgb, (size_t)r0, (size_t)n, 0);
    }
    clx_copy_region(c, I->alive[0], 0, I->iota, (size_t)r0 * 4, (size_t)n * 4);
    NgpMarch mp = march_args(m, b, jitter, stream);
    long evaluated = 0, rb = round_budget(I, n, live_per_ray);
    int na = n;
    while (na > 0) {
        int K = round_k(I, rb, na);
        size_t M = (size_t)na * K;
        if (store) {
            /* the round's slots, compacted into the store (the network sees no empty slot) */
            ensure_slots(c, I, M);
            ngp_march(&I->o, &mp, na, I->alive[cur], 0, I->kpos, NULL, K, 2, I->cnt, I->q_ray, I->q_k, I->q_s, I->q_x,
                      I->qld);
            ngp_scan(&I->o, na, I->cnt, I->offs);
            size_t Md = ngp_scan_total(&I->o, na, I->offs), base = ngp_pad(I->st_used);
            store_reserve(c, I, base + ngp_pad(Md ? Md : 1));
            fill_u32(I, I->st_j, I->st_used, base - I->st_used, NGP_K_END); /* the gap is no sample */
            if (I->geo_store) /* (a ray of the batch: a render's colour net runs over the gap's rows too) */
                fill_u32(I, I->st_ray, I->st_used, base - I->st_used, (uint32_t)r0);
            ngp_compact_slots_at(&I->o, na, K, I->cnt, I->offs, I->q_ray, I->q_k, I->q_s, I->q_x, I->qld, (int)base,
                                 I->st_ray, I->st_k, I->st_s, I->st_x, I->stld);
            cl_mem raw = I->geo_store ? I->st_geo : I->st_raw; /* the log-density: row 0 of the outputs */
            if (I->geo_store) { /* (the features: the round's scratch) */
                ensure_renc(c, I, ngp_pad(Md ? Md : 1));
                hash_fwd_m(m, (int)base, (int)Md, I->stld, I->st_x, I->renc, 0, I->rld);
                ngp_dens_geo_from(&I->o, (int)base, (int)Md, I->stld, I->renc, 0, I->rld, m->params, &I->w, raw);
            } else {
                hash_fwd_m(m, (int)base, (int)Md, I->stld, I->st_x, I->st_enc, (int)base, I->stld);
                ngp_dens_sigma_at(&I->o, (int)base, (int)Md, I->stld, I->st_enc, m->params, &I->w, raw);
            }
            /* (the weights go to the points' first row: pass B of a render reads no point;
             * set every round, as store_reserve may have moved the store) */
            aw.w_out = I->st_x;
            ngp_absorb_w(&I->o, na, I->alive[cur], I->offs, 0, (int)base, I->st_k, I->st_s, raw, I->st_j, I->st,
                         I->h.t_thresh, I->h.max_samples, I->kpos, I->T, I->live, I->kstop, I->flag, &aw);
            I->st_used = base + Md;
            M = Md;
        } else {
            ensure_samples(c, I, M, 0);
            ngp_march(&I->o, &mp, na, I->alive[cur], 0, I->kpos, NULL, K, 2, I->cnt, I->s_ray, I->s_k, I->s_s,
                      I->x01, I->ld);
            density_eval(m, (int)M);
            ngp_absorb(&I->o, na, I->alive[cur], I->cnt, K, I->s_k, I->s_s, I->cin, I->st, I->h.t_thresh,
                       I->h.max_samples, I->kpos, I->T, I->live, I->kstop, I->flag);
        }
        evaluated += (long)M;
        ngp_scan(&I->o, na, I->flag, I->offs);
        int next = (int)ngp_scan_total(&I->o, na, I->offs);
        ngp_compact(&I->o, na, I->flag, I->offs, I->alive[cur], I->alive[1 - cur]);
        cur = 1 - cur;
        na = next;
    }
    return evaluated;
}

/* Pass B's samples of rays [r0, r0 + n): their offsets in I->offs (n + 1, relative). */
static void pass_b_samples(Model *m, const RayBatch *b, int r0, int n, int jitter, uint32_t stream) {
    NgpImpl *I = m->impl;
    NgpMarch mp = march_args(m, b, jitter, stream);
    ngp_march(&I->o, &mp, n, NULL, r0, NULL, I->kstop, I->h.max_samples, 1, I->offs, I->s_ray, I->s_k, I->s_s,
              I->x01, I->ld);
}

/* The forward of N samples whose hash-grid features are in enc (activations kept
 * when keep). */
static void forward_from_enc(Model *m, int N, int keep, cl_mem vd) {
    NgpImpl *I = m->impl;
    int ld = I->ld;
    ngp_dens_fwd(&I->o, N, ld, I->enc, m->params, &I->w, keep ? I->hid : NULL, I->cin);
    ngp_sh_fwd(&I->o, N, ld, I->s_ray, 0, vd, I->cin, NGP_GEO);
    ngp_col_fwd(&I->o, N, ld, I->cin, m->params, &I->w, keep ? I->h1 : NULL, keep ? I->h2 : NULL, I->rgb);
}

/* The full forward of N samples (activations kept when keep). */
static void forward(Model *m, int N, int keep, cl_mem vd) {
    NgpImpl *I = m->impl;
    int ld = I->ld;
    hash_fwd_m(m, 0, N, ld, I->x01, I->enc, 0, ld);
    ngp_dens_fwd(&I->o, N, ld, I->enc, m->params, &I->w, keep ? I->hid : NULL, I->cin);
    ngp_sh_fwd(&I->o, N, ld, I->s_ray, 0, vd, I->cin, NGP_GEO);
    ngp_col_fwd(&I->o, N, ld, I->cin, m->params, &I->w, keep ? I->h1 : NULL, keep ? I->h2 : NULL, I->rgb);
}

// ---------------------------------------------------------------------------
// train_step / render

static uint32_t stream_of(int step) { return (uint32_t)step * 8u + 5u; }

/* Adam on the trained part (hash table + weights); train_step's last act unless
 * skip_update. use_map: only the table lines the owner backward marked (after this
 * step's own backward; gradients written from elsewhere, the ranks' sum, are not
 * marked: then every line). */
static void adam_step(Model *m, double lr, int use_map) {
    NgpImpl *I = m->impl;
    model_train_bufs(m);
    m->adam_t++;
    ngp_adam(&I->o, I->n_train, m->tensors[0].n, m->params, m->grads, m->adam_m, m->adam_v, (float)lr,
             (float)m->cfg.adam_beta1, (float)m->cfg.adam_beta2, (float)m->cfg.adam_eps, m->adam_t,
             use_map ? I->o.gmap : NULL);
}

static void ngp_update(Model *m, double lr) { adam_step(m, lr, 0); }

static int ngp_train_step(Model *m, const RayBatch *b, int step, double lr, StepStats *st) {
    NgpImpl *I = m->impl;
    Clx *c = m->c;
    int R = b->R;
    if (R <= 0 || !b->target) return cn_err(CN_EINPUT, "ngp: train_step needs rays with targets");
    model_train_bufs(m);
    ensure_rays(c, I, R);
    memset(&I->prof, 0, sizeof I->prof);
    mark(c, I, -1);
    if (!I->occ_synced) occ_sync(m);
    if (step > 0 && I->h.occ_every > 0 && step % I->h.occ_every == 0) occ_update(m, step);
    mark(c, I, NGP_T_OCC);
    uint32_t stream = stream_of(step);

    /* pass A in chunks until the budget is full; a chunk is about the rays that the
     * budget takes at the last steps' live samples per ray */
    long evaluated = 0, live = 0;
    I->st_used = 0;
    int done = 0;
    while (done < R && live < I->h.budget) {
        double want = (I->h.budget - live) / (I->live_per_ray > 1 ? I->live_per_ray : 1) * 1.05 + 32;
        int ch = want < I->h.chunk_a ? (int)want : I->h.chunk_a;
        int r1 = done + ch < R ? done + ch : R;
        evaluated += pass_a(m, b, done, r1, 1, stream, 1, I->live_per_ray);
        clx_read_at(c, I->live, (size_t)done * 4, I->h_live + done, (size_t)(r1 - done) * 4);
        long lc = 0;
        for (int r = done; r < r1; r++) lc += I->h_live[r];
        live += lc;
        I->live_per_ray = (float)(0.5 * I->live_per_ray + 0.5 * (double)lc / (r1 - done)); /* as checkpointed */
        done = r1;
    }
    /* the rays that fit the budget (at least one) */
    int Rp = 0;
    uint32_t N = 0;
    I->h_offs[0] = 0;
    while (Rp < done && (Rp == 0 || N + I->h_live[Rp] <= (uint32_t)I->h.budget)) {
        N += I->h_live[Rp];
        I->h_offs[++Rp] = N;
    }
    clx_write(c, I->offs, I->h_offs, ((size_t)Rp + 1) * 4);
    mark(c, I, NGP_T_PASSA);
    ensure_samples(c, I, N ? N : 1, 1);
    int ld = I->ld;
    /* pass B: the kept samples of the rays within the budget, in per-ray segments */
    ngp_gather_live(&I->o, (int)I->st_used, 0, Rp, I->st_j, I->st_ray, I->st_s, I->st_x, I->o.g.F * I->o.g.L,
                    I->st_enc, I->stld, I->offs, I->s_ray, I->s_s, I->x01, I->enc, ld);
    mark(c, I, NGP_T_MARCH);

    /* forward (from the kept features), loss, backward */
    if (N) forward_from_enc(m, (int)N, 1, b->vd);
    mark(c, I, NGP_T_FWD);
    cl_mem target = b->target, bg = I->bgc;
    int bg_stride = 0;
    if (I->random_bg && b->alpha) { /* instant-ngp: a random background per ray, so empty space must stay empty */
        ngp_random_bg(&I->o, Rp, (uint32_t)m->cfg.seed ^ 0x2545f491u, stream, b->alpha, b->target, I->bg, I->rbg,
                      I->rtarget);
        target = I->rtarget; bg = I->rbg; bg_stride = 3;
    }
    ngp_composite_train(&I->o, Rp, I->offs, ld, I->cin, I->rgb, I->s_s, I->st, target, bg, bg_stride, 2.0f / (3.0f * Rp),
                        I->dlogit, I->dsig, I->ray_err);
    ngp_fsum(&I->o, Rp, I->ray_err, I->fsum_b, I->loss);
    mark(c, I, NGP_T_LOSS);
    if (N) {
        int n = (int)N;
        /* the MLPs' data and weight gradients, chunk by chunk (the weight grads' time is in the backward's) */
        ngp_mlp_bwd(&I->o, n, ld, I->dlogit, I->dsig, I->enc, I->hid, I->cin, I->h1, I->h2, m->params, &I->w, I->denc,
                    m->grads);
        mark(c, I, NGP_T_BWD);
        mark(c, I, NGP_T_WGRAD);
        ngp_hash_bwd(&I->o, n, ld, I->x01, I->denc, dp(m->grads, 0));
        mark(c, I, NGP_T_HASHBWD);
    }
    float lpr = (float)I->live_per_ray;
    clx_write_at(c, m->params, I->lpr_off * 4, &lpr, 4);
    if (!m->skip_update) adam_step(m, lr, I->o.gmap != NULL);
    float sum = 0;
    clx_read(c, I->loss, &sum, 4);
    mark(c, I, NGP_T_ADAM);
    I->prof.samples_a = evaluated;
    I->prof.samples_b = (long)N;
    I->prof.rays = Rp;
    if (st) {
        memset(st, 0, sizeof *st);
        st->mse = sum / (3.0f * Rp);
        st->loss = st->mse;
        st->samples = (long)N + evaluated;
        st->rays_used = Rp;
        st->samples_used = (long)N;
        double din = (double)I->o.g.F * I->o.g.L;
        double fw = 2.0 * (NGP_HID * din + 16 * NGP_HID + NGP_HID * NGP_CIN + NGP_HID * NGP_HID +
                           3 * NGP_HID);
        st->flops = 3.0 * fw * N + 2.0 * (NGP_HID * din + 16 * NGP_HID) * evaluated;
    }
    if (!isfinite(sum)) return cn_err(CN_ERUNTIME, "ngp: the loss is not finite at step %d (lower lrate?)", step);
    return 0;
}

/* Rendering of rays [r0, r1) in rounds: each alive ray marches a few occupied steps,
 * all of them go through the whole network, and the rays absorb them in order until
 * their transmittance falls below t_thresh (one pass: nothing is evaluated twice). */
static void render_rounds(Model *m, const RayBatch *b, int r0, int r1, RenderOut *out) {
    NgpImpl *I = m->impl;
    Clx *c = m->c;
    int n = r1 - r0, cur = 0, na = n;
    float one = 1.0f;
    uint32_t one_bits;
    memcpy(&one_bits, &one, 4);
    fill_u32(I, I->kpos, (size_t)r0, (size_t)n, 0);
    fill_u32(I, I->T, (size_t)r0, (size_t)n, one_bits);
    fill_u32(I, I->live, (size_t)r0, (size_t)n, 0);
    fill_u32(I, I->acc_rgb, 3 * (size_t)r0, 3 * (size_t)n, 0);
    fill_u32(I, I->acc_d, (size_t)r0, (size_t)n, 0);
    fill_u32(I, I->acc_a, (size_t)r0, (size_t)n, 0);
    clx_copy_region(c, I->alive[0], 0, I->iota, (size_t)r0 * 4, (size_t)n * 4);
    NgpMarch mp = march_args(m, b, 0, 0);
    long rb = round_budget(I, n, I->live_render);
    while (na > 0) {
        int K = round_k(I, rb, na);
        ensure_slots(c, I, (size_t)na * K);
        ngp_march(&I->o, &mp, na, I->alive[cur], 0, I->kpos, NULL, K, 2, I->cnt, I->q_ray, I->q_k, I->q_s, I->q_x,
                  I->qld);
        ngp_scan(&I->o, na, I->cnt, I->offs);
        uint32_t M = ngp_scan_total(&I->o, na, I->offs);
        ensure_samples(c, I, M, 0);
        ngp_compact_slots(&I->o, na, K, I->cnt, I->offs, I->q_ray, I->q_k, I->q_s, I->q_x, I->qld, I->s_ray, I->s_k,
                          I->s_s, I->x01, I->ld);
        if (M) forward(m, (int)M, 0, b->vd);
        I->prof.samples_b += M; /* (every sample through the whole network) */
        I->prof.samples_live += M;
        ngp_composite_round(&I->o, na, I->alive[cur], I->offs, I->ld, I->cin, I->rgb, I->s_s, I->st, b->d,
                            I->h.t_thresh, I->h.max_samples, I->kpos, I->T, I->live, I->acc_rgb, I->acc_d, I->acc_a,
                            I->flag);
        ngp_scan(&I->o, na, I->flag, I->cnt);
        int next = (int)ngp_scan_total(&I->o, na, I->cnt);
        ngp_compact(&I->o, na, I->flag, I->cnt, I->alive[cur], I->alive[1 - cur]);
        cur = 1 - cur;
        na = next;
    }
    ngp_render_finish(&I->o, n, r0, I->T, I->acc_rgb, I->acc_d, I->acc_a, I->bg, out->rgb, out->depth, out->acc,
                      out->disp);
}

/* Rendering as training sees it: pass A (density only) for the stopping steps,
 * then pass B through the whole network and one compositing kernel. */
static void render_two_pass(Model *m, const RayBatch *b, int r0, int n, RenderOut *out) {
    NgpImpl *I = m->impl;
    Clx *c = m->c;
    pass_a(m, b, r0, r0 + n, 0, 0, 0, I->live_render);
    clx_read_at(c, I->live, (size_t)r0 * 4, I->h_live, (size_t)n * 4);
    /* pass B in groups of rays within the sample budget (at least one ray) */
    for (int g0 = 0; g0 < n;) {
        int g1 = g0;
        uint32_t N = 0;
        I->h_offs[0] = 0;
        while (g1 < n && (g1 == g0 || N + I->h_live[g1] <= (uint32_t)I->h.budget)) {
            N += I->h_live[g1++];
            I->h_offs[g1 - g0] = N;
        }
        clx_write(c, I->offs, I->h_offs, ((size_t)(g1 - g0) + 1) * 4);
        ensure_samples(c, I, N ? N : 1, 0);
        pass_b_samples(m, b, r0 + g0, g1 - g0, 0, 0);
        if (N) forward(m, (int)N, 0, b->vd);
        ngp_composite_render(&I->o, g1 - g0, r0 + g0, I->offs, I->ld, I->cin, I->rgb, I->s_s, I->st, b->d, I->bg,
                             out->rgb, out->depth, out->acc, out->disp);
        g0 = g1;
    }
}

/* Rendering as training does it: pass A in rounds (density only, the samples kept),
 * then the kept samples of the rays through the rest of the network and one
 * compositing kernel. Chunks of rays are sized so that their samples stay near the
 * budget. */
static void render_store(Model *m, const RayBatch *b, int r0, int r1, RenderOut *out) {
    NgpImpl *I = m->impl;
    Clx *c = m->c;
    /* render_min_w: pass A weighs each sample as it is taken (T (1 - exp(-sigma dt)));
     * a ray's samples skip the colour net while their summed weight stays below
     * render_min_w, and the colours of the others, scaled to the weight of all, make
     * the pixel (depth and opacity from all) */
    int wts = colour_skip(I);
    if (!I->stcap || !I->st_geo || (!wts && !I->scap)) {
        /* the first render: room for about a budget of samples at once (a chunk of rays
         * takes about that many, up to 2-3x where the object fills the image), not grown
         * from small (a lego view's buffers grew 4 times, 0.45 ms a MB each) */
        size_t hint = (size_t)(r1 - r0) * 32;
        if (hint > (size_t)I->h.budget) hint = (size_t)I->h.budget;
        I->geo_store = 1;
        I->st_used = 0;
        store_reserve(c, I, ngp_pad(2 * hint));
        I->geo_store = 0;
        if (!wts) ensure_samples(c, I, hint, 0);
    }
    for (int a = r0; a < r1;) {
        double want = I->h.budget / (I->live_render > 1 ? I->live_render : 1) + 64;
        int n = want < r1 - a ? (int)want : r1 - a;
        I->st_used = 0;
        I->geo_store = 1;
        I->prof.samples_a += pass_a(m, b, a, a + n, 0, 0, 1, I->live_render);
        I->geo_store = 0;
        clx_read_at(c, I->live, (size_t)a * 4, I->h_live, (size_t)n * 4);
        uint32_t N = 0;
        for (int i = 0; i < n; i++) N += I->h_live[i];
        I->live_render = 0.5 * I->live_render + 0.5 * (double)N / n; /* (all live samples: the chunking's) */
        I->prof.samples_live += N;
        if (wts) clx_read_at(c, I->ncol, (size_t)a * 4, I->h_live, (size_t)n * 4); /* pass B: the coloured */
        N = 0;
        I->h_offs[0] = 0;
        for (int i = 0; i < n; i++) I->h_offs[i + 1] = N += I->h_live[i];
        clx_write(c, I->offs, I->h_offs, ((size_t)n + 1) * 4);
        I->prof.samples_b += N;
        if (wts) {
            /* The colour net over the store's rows in place (pass A's order; the samples not
             * taken or not coloured and the gaps between rounds too: 8-15 % more rows than
             * coloured samples), the compositing reading each ray's coloured samples through
             * idx in their order: the same sums. Copying the coloured samples' 16 outputs,
             * ray and weight into per-ray segments first (gather_live) was 8-10 % of a
             * render's CPU (a KLEVR view of a 180-s model, 575k samples), more than the
             * extra rows cost. */
            size_t U = I->st_used;
            if (N > I->idx_cap) {
                clx_free(c, I->st_idx);
                I->idx_cap = I->idx_cap * 2 > N ? I->idx_cap * 2 : N;
                I->st_idx = zalloc(I, I->idx_cap * 4);
            }
            if (!I->st_idx) { I->idx_cap = 64; I->st_idx = zalloc(I, I->idx_cap * 4); }
            ngp_live_index(&I->o, (int)U, a, n, I->st_j, I->st_ray, I->offs, I->st_idx);
            if (N) {
                ngp_sh_fwd(&I->o, (int)U, I->stld, I->st_ray, 0, b->vd, I->st_geo, NGP_GEO);
                ngp_col_fwd(&I->o, (int)U, I->stld, I->st_geo, m->params, &I->w, NULL, NULL, I->st_rgb);
            }
            /* (the weights: the points' first row, see pass_a) */
            ngp_composite_weighted_idx(&I->o, n, a, I->offs, I->stld, I->st_x, I->st_rgb, I->T, I->acc_a, I->acc_d, b->d,
                                       I->bg, out->rgb, out->depth, out->acc, out->disp, I->st_idx);
        } else {
            ensure_samples(c, I, N ? N : 1, 0);
            /* the live samples' density-net outputs go straight to the colour net's input rows */
            ngp_gather_live(&I->o, (int)I->st_used, a, n, I->st_j, I->st_ray, I->st_s, I->st_x, NGP_GEO, I->st_geo,
                            I->stld, I->offs, I->s_ray, I->s_s, I->x01, I->cin, I->ld);
            if (N) {
                ngp_sh_fwd(&I->o, (int)N, I->ld, I->s_ray, 0, b->vd, I->cin, NGP_GEO);
                ngp_col_fwd(&I->o, (int)N, I->ld, I->cin, m->params, &I->w, NULL, NULL, I->rgb);
            }
            ngp_composite_render(&I->o, n, a, I->offs, I->ld, I->cin, I->rgb, I->s_s, I->st, b->d, I->bg, out->rgb,
                                 out->depth, out->acc, out->disp);
        }
        a += n;
    }
}

/* Rays per render call (the callers' batches, Model.render_rays) and per chunk of a call
 * when the config gives none: 32768 rays make pass A's marching rounds fill the sample
 * budget in a few large rounds. */
#define NGP_RENDER_RAYS 32768

static void ngp_render(Model *m, const RayBatch *b, RenderOut *out_in) {
    NgpImpl *I = m->impl;
    int R = b->R;
    if (R <= 0) return;
    ensure_rays(m->c, I, R);
    RenderOut o = *out_in, *out = &o; /* the outputs the caller does not want go to scratch */
    if (!o.depth) o.depth = I->sc_depth;
    if (!o.acc) o.acc = I->sc_acc;
    if (!o.disp) o.disp = I->sc_disp;
    I->prof.samples_a = I->prof.samples_b = I->prof.samples_live = 0;
    I->prof.rays = R;
    if (!I->occ_synced) occ_sync(m); /* once: callers render in batches of a few thousand rays */
    /* Early in training the density is a haze the occupancy grid cannot prune yet, and
     * rays take hundreds of samples (a 270x480 view took a minute): the steps are then
     * stretched so that a ray takes about render_samples of them, by the training's own
     * estimate of live samples per ray (in the checkpoint: renders stay reproducible).
     * A trained model's rays stop within fewer samples and render at the step trained.
     * Every step is stretched, the cone's too (a step max(dt, c s) becomes f times it). */
    NgpStep keep = I->st;
    /* Rays end sooner than in training: below 1e-3 of the light left instead of 1e-4
     * (the 30-minute lego model, 25 test views: 35.029 dB both, 0.392 s a view against
     * 0.447; the fox after 10 minutes 28.269 against 28.279 dB, 2.3-3.1 s against
     * 2.8-4.0; a fresh fox model's view 2.83 against 3.69 s) */
    float keep_t = I->h.t_thresh;
    if (I->h.render_t_thresh > 0) I->h.t_thresh = I->h.render_t_thresh;
    if (I->h.render_samples > 0 && I->live_per_ray > I->h.render_samples) {
        double f = I->live_per_ray / I->h.render_samples;
        I->st.dt = (float)(keep.dt * f);
        I->st.cone = (float)log1p(expm1((double)keep.cone) * f);
    }
    I->prof.render_stretch = I->st.dt / keep.dt;
    int chunk = m->cfg.chunk > 0 ? m->cfg.chunk : NGP_RENDER_RAYS;
    /* Rays of many samples (early training's haze, real captures) render in rounds
     * through the whole network: pass A then takes little more than the live samples
     * (1.05-1.1x for the fox), so keeping them and gathering them for the colour net
     * costs more than colouring them all (the fox's 10-minute model, 7 views: 44-46 s of
     * CPU against 46-56; 94 live samples a ray). Few samples a ray (a trained lego, 7) end
     * within a round: pass A takes 1.27x the live samples, and the store keeps the colour
     * net to the live ones (and to those that show: render_min_w). By the training's
     * estimate (in the checkpoint: renders stay reproducible). */
    I->render_mode = I->h.render_two_pass;
    if (!I->render_mode && I->h.render_rounds_lpr > 0 && I->live_per_ray >= I->h.render_rounds_lpr) I->render_mode = 2;
    I->prof.render_mode = I->render_mode;
    I->rendering = 1;
    for (int r0 = 0; r0 < R; r0 += chunk) {
        int n = R - r0 < chunk ? R - r0 : chunk;
        if (I->render_mode == 1) render_two_pass(m, b, r0, n, out);
        else if (I->render_mode == 2) render_rounds(m, b, r0, r0 + n, out);
        else render_store(m, b, r0, r0 + n, out);
    }
    I->rendering = 0;
    I->render_mode = 0;
    I->st = keep;
    I->h.t_thresh = keep_t;
}

static void ngp_destroy(Model *m) {
    NgpImpl *I = m->impl;
    if (!I) return;
    Clx *c = m->c;
    free_rays(c, I);
    free_samples(c, I);
    free_slots(c, I);
    free_store(c, I);
    cl_mem g[] = {I->occ, I->tmp,    I->bits,   I->wcnt, I->woffs,
                  I->list, I->nocc, I->fsum_b, I->fsum,  I->loss, I->bgc, I->th};
    for (size_t i = 0; i < sizeof g / sizeof *g; i++) clx_free(c, g[i]);
    ngp_ops_free(&I->o);
    free(I);
    m->impl = NULL;
}

// ---------------------------------------------------------------------------
// construction

static void add_tensor(Model *m, const char *name, int ndim, int s0, int s1, int s2) {
    ModelTensor *t = &m->tensors[m->ntensors++];
    memset(t, 0, sizeof *t);
    snprintf(t->name, sizeof t->name, "%s", name);
    t->ndim = ndim;
    t->shape[0] = s0; t->shape[1] = s1; t->shape[2] = s2;
    t->n = (size_t)s0 * (ndim > 1 ? s1 : 1) * (ndim > 2 ? s2 : 1);
    t->off = m->nparams;
    m->nparams += t->n;
}

/* Xavier-uniform (tiny-cuda-nn's MLP init) for a (out, in) matrix. */
static void xavier(float *w, int out, int in, uint32_t seed, uint32_t stream) {
    float a = sqrtf(6.0f / (float)(in + out));
    for (int i = 0; i < out * in; i++) w[i] = (2.0f * cn_rng_uniform(seed, stream, (uint32_t)i) - 1.0f) * a;
}

int ngp_unbounded(const NerfConfig *cfg, const Scene *s) {
    const char *v = cfg->unbounded;
    if (!strcmp(v, "True") || !strcmp(v, "true") || !strcmp(v, "1")) return 1;
    if (strcmp(v, "auto")) return 0;
    if (!s) return 0;
    /* instant-ngp's aabb_scale box is the capture's extent by construction (rays end at
     * its faces there too): bounded, and on the fox it learns faster per step (22.8 vs
     * 20.5 dB train PSNR at step 151, contracted) */
    if (s->aabb_scale > 1) return 0;
    if (!strcmp(s->format, "colmap")) return 1;
    if (!strcmp(s->format, "llff")) return !s->ndc;
    if (!strcmp(s->format, "transforms")) { /* photos (no alpha) are captures; RGBA renders are objects */
        for (int i = 0; i < s->ncam; i++)
            if (s->cams[i].alpha) return 0;
        for (int i = 0; i < s->ncam; i++)
            if (s->cams[i].rgb) return 1;
    }
    return 0;
}

Model *ngp_model_create_ex(Clx *c, const NerfConfig *cfg, const Scene *s, const NgpHyper *hp) {
    NgpHyper h = *hp;
    float aabb = s && s->aabb_scale > 0 ? s->aabb_scale : 1.0f;
    /* unbounded: the grids cover the contracted space, whose middle half is the scene box
     * (grown to hold the cameras): twice the finest resolution, at least 8192 */
    if (h.nmax <= 0) h.nmax = h.contract ? (int)fmaxf(8192.0f, 4096 * aabb) : (int)(2048 * aabb);
    if (h.grid < 8 || (h.grid & (h.grid - 1)) || h.grid > 512) {
        cn_err(CN_EINPUT, "ngp: occupancy grid = %d must be a power of two in 8..512", h.grid);
        return NULL;
    }
    if (h.occ_div < 1) h.occ_div = 1;
    /* unbounded: the scene box keeps 128 cells a side. The same occ_div keeps each cell
     * revisited as often as in a 128^3 grid (8x the cells per update): with 8x fewer
     * visits, the decay of unvisited cells (0.95 per update) pruned real surfaces
     * between visits, leaving blocky holes and a seam where the warm-up's slices met */
    if (h.contract && h.grid == 128) h.grid = 256;
    if (h.steps < 8 || h.max_samples < 1 || h.budget < 1 || h.round_budget < 1 || h.kmin < 1 || h.kmax < h.kmin ||
        h.chunk_a < 1) {
        cn_err(CN_EINPUT,
               "ngp: marching settings (steps %d, max_samples %d, budget %d, rounds %d/%d..%d) are out of range",
               h.steps, h.max_samples, h.budget, h.round_budget, h.kmin, h.kmax);
        return NULL;
    }
    NgpGrid g;
    if (ngp_grid_init(&g, h.levels, h.features, h.log2T, h.nmin, h.nmax)) return NULL;
    if (g.L * g.F % 4) { /* the density net's input: kernels/tinymlp.cl takes DIN a multiple of 4 */
        cn_err(CN_EINPUT, "ngp: levels x features per level = %d x %d must be a multiple of 4", g.L, g.F);
        return NULL;
    }
    NgpImpl *I = cn_calloc(1, sizeof *I);
    Model *m = cn_calloc(1, sizeof *m);
    m->type = "ngp";
    m->render_rays = NGP_RENDER_RAYS;
    m->c = c;
    m->cfg = *cfg;
    m->impl = I;
    I->h = h;
    if (ngp_ops_init(&I->o, c, &g, h.bwd, h.vw)) {
        free(I);
        free(m);
        return NULL;
    }
    /* (16 x 2 keeps the fp32 table: PoCL converts a half pair in software, which made
     * that forward 1.8x slower; an 8 x 4 entry is one F16C conversion) */
    I->h.half_table = h.half_table && g.F == 4;
    I->th_t = -1;
    m->train_step = ngp_train_step;
    m->update = ngp_update;
    m->render = ngp_render;
    m->destroy = ngp_destroy;

    /* tensors */
    int nenc = g.F * g.L;
    m->tensors = cn_calloc(8, sizeof *m->tensors);
    add_tensor(m, "hash_grid.table", 2, (int)g.n_entries, g.F, 0);
    add_tensor(m, "density_net.0.weight", 2, NGP_HID, nenc, 0);
    add_tensor(m, "density_net.1.weight", 2, 16, NGP_HID, 0);
    add_tensor(m, "color_net.0.weight", 2, NGP_HID, NGP_CIN, 0);
    add_tensor(m, "color_net.1.weight", 2, NGP_HID, NGP_HID, 0);
    add_tensor(m, "color_net.2.weight", 2, 3, NGP_HID, 0);
    I->n_train = m->nparams;
    I->G = h.grid;
    I->ncell = h.grid * h.grid * h.grid;
    I->nwords = I->ncell / 32;
    add_tensor(m, "state.occupancy", 3, h.grid, h.grid, h.grid);
    I->occ_off = m->tensors[6].off;
    add_tensor(m, "state.live_per_ray", 1, 1, 0, 0);
    I->lpr_off = m->tensors[7].off;
    I->w.d0 = m->tensors[1].off; I->w.d1 = m->tensors[2].off;
    I->w.c0 = m->tensors[3].off; I->w.c1 = m->tensors[4].off; I->w.c2 = m->tensors[5].off;
    model_alloc_params(m);

    /* init: table U(-1e-4, 1e-4), Xavier weights, a grid of unmeasured cells (occupied) */
    uint32_t seed = (uint32_t)cfg->seed;
    float *p = cn_calloc(m->nparams, sizeof(float));
    for (size_t i = 0; i < m->tensors[0].n; i++) p[i] = (2.0f * cn_rng_uniform(seed, 101, (uint32_t)i) - 1.0f) * 1e-4f;
    for (int t = 1; t <= 5; t++)
        xavier(p + m->tensors[t].off, m->tensors[t].shape[0], m->tensors[t].shape[1], seed, 101 + (uint32_t)t);
    p[I->lpr_off] = 256;
    for (int i = 0; i < I->ncell; i++) p[I->occ_off + (size_t)i] = -1.0f; /* never measured: occupied */
    clx_write(c, m->params, p, m->nparams * sizeof(float));
    free(p);

    /* scene box (unbounded: the inner region; instant-ngp's aabb_scale box holds the
     * cameras, and cameras outside it would see their near space at the contracted
     * region's coarse resolution), step, background */
    float lo = -1.5f, hi = 1.5f;
    for (int a = 0; a < 3; a++) {
        I->bmin[a] = s ? s->box_min[a] : lo;
        I->bmax[a] = s ? s->box_max[a] : hi;
        if (!(I->bmax[a] > I->bmin[a])) { I->bmin[a] = lo; I->bmax[a] = hi; }
    }
    double diag = 0;
    for (int a = 0; a < 3; a++) diag += (double)(I->bmax[a] - I->bmin[a]) * (I->bmax[a] - I->bmin[a]);
    I->contract = h.contract;
    I->far_min = h.contract ? (float)(128 * sqrt(diag)) : 0.0f; /* the contracted grid's last cells */
    I->st.dt = (float)(sqrt(diag) / h.steps);
    /* train resolves -1 (1/256 also for aabb_scale > 1 boxes) into config.txt; -1 here is
     * a run from before that did not, or a caller without a run: its old rule */
    double cone = h.cone_angle >= 0 ? h.cone_angle : (h.contract ? 1.0 / 256 : 0.0);
    I->st.cone = (float)log1p(cone);
    for (int a = 0; a < 3; a++) I->bg[a] = cfg->white_bkgd ? 1.0f : 0.0f;
    I->random_bg = cfg->random_bkgd > 0; /* -1 (auto) is resolved by train; elsewhere off */
    {
        float b4[4] = {I->bg[0], I->bg[1], I->bg[2], 0};
        I->bgc = clx_alloc_copy(c, b4, sizeof b4);
    }

    size_t nc = (size_t)I->ncell;
    I->occ = zalloc(I, nc * 4);
    I->tmp = zalloc(I, nc * 4);
    I->bits = zalloc(I, (size_t)I->nwords * 4);
    I->wcnt = zalloc(I, (size_t)I->nwords * 4);
    I->woffs = zalloc(I, ((size_t)I->nwords + 1) * 4);
    I->list = zalloc(I, nc * 4);
    I->nocc = zalloc(I, 4);
    I->fsum_b = zalloc(I, (nc / 256 + 1) * 4);
    I->fsum = zalloc(I, 4);
    I->loss = zalloc(I, 4);
    occ_sync(m);
    I->occ_synced = 0; /* re-read at the first step: a checkpoint may be loaded in between */
    I->live_render = 64;
    return m;
}

void ngp_hyper_config(NgpHyper *h, const NerfConfig *cfg, const Scene *s) {
    ngp_hyper_default(h);
    h->contract = ngp_unbounded(cfg, s);
    h->cone_angle = (float)cfg->cone_angle;
    h->levels = cfg->n_levels;
    h->features = cfg->n_features_per_level;
    h->render_samples = cfg->render_samples;
    h->render_t_thresh = (float)cfg->render_early_stop_eps;
    h->render_min_w = (float)cfg->render_min_weight;
    h->render_rounds_lpr = (float)cfg->render_rounds_samples;
    if (cfg->target_sample_batch_size > 0) h->budget = cfg->target_sample_batch_size;
}

Model *ngp_model_create(Clx *c, const NerfConfig *cfg, const Scene *s) {
    NgpHyper h;
    ngp_hyper_config(&h, cfg, s);
    return ngp_model_create_ex(c, cfg, s, &h);
}
