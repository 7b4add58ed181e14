/* ngp_ops.c - see ngp_ops.h: the fast mode's grid geometry, hyper-parameter
 * defaults, kernel set-up and launch wrappers. */
#include "ngp_ops.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"

// ---------------------------------------------------------------------------
// grid geometry and defaults

int ngp_grid_init(NgpGrid *g, int L, int F, int log2T, int nmin, int nmax) {
    memset(g, 0, sizeof *g);
    if (L < 1 || L > NGP_MAXL) return cn_err(CN_EINPUT, "ngp: levels = %d must be in 1..%d", L, NGP_MAXL);
    if (F != 2 && F != 4) return cn_err(CN_EINPUT, "ngp: features per level = %d must be 2 or 4", F);
    if (log2T < 4 || log2T > 24) return cn_err(CN_EINPUT, "ngp: log2 table size = %d must be in 4..24", log2T);
    if (nmin < 2 || nmax < nmin)
        return cn_err(CN_EINPUT, "ngp: resolutions %d..%d must satisfy 2 <= N_min <= N_max", nmin, nmax);
    g->L = L; g->F = F; g->log2T = log2T; g->nmin = nmin; g->nmax = nmax;
    double b = L > 1 ? exp(log((double)nmax / nmin) / (L - 1)) : 1.0;
    uint64_t T = 1ull << log2T, off = 0;
    for (int l = 0; l < L; l++) {
        double scale = nmin * pow(b, l) - 1.0;
        g->scale[l] = (float)scale;
        uint64_t res = (uint64_t)ceil((double)g->scale[l]) + 1;
        uint64_t r3 = res * res * res;
        uint64_t size = r3 > T ? T : (r3 + 7) / 8 * 8;
        g->res[l] = (uint32_t)res;
        g->size[l] = (uint32_t)size;
        g->dense[l] = r3 <= size;
        g->off[l] = (uint32_t)off;
        off += size;
    }
    g->n_entries = (size_t)off;
    return 0;
}

void ngp_hyper_default(NgpHyper *h) {
    memset(h, 0, sizeof *h);
    h->levels = 8; /* the config's n_levels x n_features_per_level default (instant-ngp's since 2023) */
    h->features = 4;
    h->log2T = 19;
    h->nmin = 16;
    h->nmax = 0;
    h->grid = 128;
    h->steps = 1024;
    h->max_samples = 1024;
    h->budget = 1 << 18;
    h->round_budget = 1 << 17;
    h->kmin = 4;
    h->kmax = 16;
    h->chunk_a = 4096;
    h->occ_every = 16;
    h->occ_warmup = 256;
    h->occ_div = 16;
    h->occ_decay = 0.95f;
    h->occ_thresh = 0.01f;
    h->t_thresh = 1e-4f;
    h->cone_angle = -1;
    h->render_samples = 64;
    h->half_table = 1;
    h->bwd = NGP_BWD_AUTO;
    h->vw = 0;
}

// ---------------------------------------------------------------------------
// set-up

int ngp_has_int64_atomics(Clx *c) {
    size_t n = 0;
    if (clGetDeviceInfo(c->device, CL_DEVICE_EXTENSIONS, 0, NULL, &n) != CL_SUCCESS || !n) return 0;
    char *s = cn_malloc(n + 1);
    s[0] = 0;
    clGetDeviceInfo(c->device, CL_DEVICE_EXTENSIONS, n, s, NULL);
    s[n] = 0;
    int ok = strstr(s, "cl_khr_int64_base_atomics") != NULL;
    free(s);
    return ok;
}

/* The tiny MLPs' tile sizes (kernels/tinymlp.cl): defaults per device, then
 * $CLNERF_TINYMLP_OPTS ("-DNAME=VALUE ..." of JB NS WVW WM WK NT_STORE, and the host's
 * WCHUNK BWD_CHUNK); din: the density net's inputs. o->vw is set. */
static int tiny_tune(NgpOps *o, const Clx *c, int din) {
    NgpTinyTune *t = &o->tm;
    /* AVX2 (16 registers of 8 floats): the weight gradient's 4 x 4 tile of float16
     * spills, 8-wide 3 x 4 (12 accumulators) does not; AVX-512 and GPUs keep the 4 x 4 tile.
     * A CPU runs the backward in chunks of 4096 samples (their gradients stay in the
     * L3 cache between the kernels); a GPU in one piece (launches of 4096 samples
     * would leave most of it idle). */
    int avx2 = c->is_cpu && c->native_vec_float < 16;
    *t = (NgpTinyTune){.jb = 4, .ns = 1, .wvw = o->vw, .wm = 4, .wk = 4, .nt = 1, .wc = NGP_WCHUNK,
                       .bc = c->is_cpu ? NGP_WCHUNK : 0};
    if (avx2 && o->vw >= 8) { t->wvw = 8; t->wm = 3; t->wk = 4; }
    const char *p = getenv("CLNERF_TINYMLP_OPTS");
    enum { NT = 8 };
    static const char *names[NT] = {"JB", "NS", "WVW", "WM", "WK", "NT_STORE", "WCHUNK", "BWD_CHUNK"};
    int *fields[NT] = {&t->jb, &t->ns, &t->wvw, &t->wm, &t->wk, &t->nt, &t->wc, &t->bc};
    while (p && *p) {
        while (*p == ' ') p++;
        if (!*p) break;
        const char *tok = p, *eq;
        while (*p && *p != ' ') p++;
        int len = (int)(p - tok), i = 0;
        if (len < 4 || strncmp(tok, "-D", 2) || !(eq = memchr(tok, '=', (size_t)len)))
            return cn_err(CN_EINPUT, "$CLNERF_TINYMLP_OPTS: '%.*s': expected -DNAME=VALUE", len, tok);
        for (; i < NT; i++)
            if ((int)strlen(names[i]) == (int)(eq - tok - 2) && !strncmp(tok + 2, names[i], strlen(names[i]))) break;
        if (i == NT)
            return cn_err(CN_EINPUT,
                          "$CLNERF_TINYMLP_OPTS: unknown tunable '%.*s' (known: JB NS WVW WM WK NT_STORE WCHUNK "
                          "BWD_CHUNK)", len, tok);
        *fields[i] = atoi(eq + 1);
    }
    int bad_w = (t->wvw != 1 && t->wvw != 4 && t->wvw != 8 && t->wvw != 16) || o->vw % t->wvw || t->wm < 1 ||
                t->wm > 8 || t->wk < 1 || t->wk > 8;
    if (t->jb < 1 || 16 % t->jb || din % t->jb || t->ns < 1 || t->ns > 64 || bad_w || (t->nt != 0 && t->nt != 1))
        return cn_err(CN_EINPUT, "$CLNERF_TINYMLP_OPTS: JB=%d NS=%d WVW=%d WM=%d WK=%d NT_STORE=%d: JB must divide 16 "
                      "and the density net's %d inputs, NS be 1..64, WM and WK 1..8, WVW 1, 4, 8 or 16 dividing vw = "
                      "%d, NT_STORE 0 or 1", t->jb, t->ns, t->wvw, t->wm, t->wk, t->nt, din, o->vw);
    /* chunks start at multiples of 16 samples (aligned vectors of every vw) */
    if (t->wc < 16 || t->wc % 16 || t->wc > (1 << 24) || t->bc < 0 || t->bc % t->wc || t->bc > (1 << 28))
        return cn_err(CN_EINPUT, "$CLNERF_TINYMLP_OPTS: WCHUNK=%d BWD_CHUNK=%d: WCHUNK must be a multiple of 16 (at "
                      "most 2^24), BWD_CHUNK 0 (all samples at once) or a multiple of WCHUNK", t->wc, t->bc);
    return 0;
}

int ngp_ops_init(NgpOps *o, Clx *c, const NgpGrid *g, int bwd, int vw) {
    memset(o, 0, sizeof *o);
    o->c = c;
    o->g = *g;
    if (g->F != 2 && g->F != 4) return cn_err(CN_EINPUT, "ngp: features per level = %d must be 2 or 4", g->F);
    int atom = ngp_has_int64_atomics(c);
    if (bwd == NGP_BWD_ATOMIC && !atom)
        return cn_err(CN_EINPUT, "ngp: the atomic hash-grid backward needs cl_khr_int64_base_atomics, which '%s' lacks",
                      c->name);
    if (bwd == NGP_BWD_AUTO) bwd = (!c->is_cpu && atom) ? NGP_BWD_ATOMIC : NGP_BWD_OWNER;
    o->bwd = bwd;
    if (vw == 0) vw = c->is_cpu ? 16 : 1;
    if (vw != 1 && vw != 4 && vw != 8 && vw != 16) return cn_err(CN_EINPUT, "ngp: vw = %d must be 1, 4, 8 or 16", vw);
    o->vw = vw;
    /* the forward one level at a time (a level's table stays in the last-level cache),
     * 16 samples a work-item (an entry is one vector read): the CPU default;
     * $CLNERF_HASH_FWD=all|level|block overrides (same bits every way) */
    const char *hf = getenv("CLNERF_HASH_FWD");
    if (hf && strcmp(hf, "all") && strcmp(hf, "level") && strcmp(hf, "block"))
        return cn_err(CN_EINPUT, "$CLNERF_HASH_FWD = '%s': expected 'all', 'level' or 'block'", hf);
    o->fwd_lv = !hf ? (c->is_cpu ? NGP_FWD_BLOCK : NGP_FWD_ALL)
                    : !strcmp(hf, "all") ? NGP_FWD_ALL : !strcmp(hf, "level") ? NGP_FWD_LEVEL : NGP_FWD_BLOCK;

    snprintf(o->hopt, sizeof o->hopt, "-DHG_L=%d -DHG_F=%d -DHG_SPAN=%d%s", g->L, g->F, NGP_HG_SPAN,
             atom ? " -DHG_ATOMIC64=1" : "");
    snprintf(o->hopt_half, sizeof o->hopt_half, "%s -DHG_HALF=1", o->hopt);
    if (tiny_tune(o, c, g->F * g->L)) return CN_EINPUT;
    snprintf(o->mopt, sizeof o->mopt, "-DVW=%d -DDIN=%d -DJB=%d -DNS=%d -DWVW=%d -DWM=%d -DWK=%d -DNT_STORE=%d", vw,
             g->F * g->L, o->tm.jb, o->tm.ns, o->tm.wvw, o->tm.wm, o->tm.wk, o->tm.nt);
    uint32_t lv[NGP_MAXL * 4];
    for (int l = 0; l < g->L; l++) {
        lv[4 * l] = g->off[l]; lv[4 * l + 1] = g->size[l];
        lv[4 * l + 2] = g->res[l]; lv[4 * l + 3] = g->dense[l];
    }
    o->lvl = clx_alloc_copy(c, lv, (size_t)g->L * 4 * sizeof(uint32_t));
    o->lscale = clx_alloc_copy(c, g->scale, (size_t)g->L * sizeof(float));
    o->dummy = ngp_zalloc(o, 64);
    if (bwd == NGP_BWD_ATOMIC) o->fx = ngp_zalloc(o, g->n_entries * (size_t)g->F * sizeof(int64_t));
    else o->gmap = ngp_zalloc(o, ((g->n_entries * (size_t)g->F + 15) / 16 + 3) / 4 * 4);
    return 0;
}

void ngp_ops_free(NgpOps *o) {
    if (!o->c) return;
    clx_free(o->c, o->lvl); clx_free(o->c, o->lscale); clx_free(o->c, o->fx); clx_free(o->c, o->dummy);
    clx_free(o->c, o->scan_b); clx_free(o->c, o->part); clx_free(o->c, o->gmap);
    for (int i = 0; i < 4; i++) clx_free(o->c, o->bs[i]);
    memset(o, 0, sizeof *o);
}

/* Kernels are built on first use (a test of one file builds only that file). */
static cl_kernel kget_opt(NgpOps *o, cl_kernel *slot, const char *file, const char *name, const char *opt) {
    if (!*slot) *slot = clx_kernel(o->c, file, name, opt);
    return *slot;
}
static cl_kernel kget(NgpOps *o, cl_kernel *slot, const char *file, const char *name) {
    const char *opt = !strcmp(file, "hashgrid.cl") ? o->hopt : !strcmp(file, "tinymlp.cl") ? o->mopt : "";
    return kget_opt(o, slot, file, name, opt);
}
#define KH(f, name) kget(o, &o->f, "hashgrid.cl", name)
#define KHH(f, name) kget_opt(o, &o->f, "hashgrid.cl", name, o->hopt_half) /* reading a half table */
#define KS(f, name) kget(o, &o->f, "sh.cl", name)
#define KM(f, name) kget(o, &o->f, "tinymlp.cl", name)
#define KO(f, name) kget(o, &o->f, "occgrid.cl", name)
#define KR(f, name) kget(o, &o->f, "ngp_render.cl", name)

/* Grows a scratch buffer to at least `bytes` (contents not kept, zero-filled). */
static void scratch(NgpOps *o, cl_mem *m, size_t *cap, size_t bytes) {
    if (*m && *cap >= bytes) return;
    clx_free(o->c, *m);
    *cap = bytes < 256 ? 256 : (bytes + 3) / 4 * 4;
    *m = ngp_zalloc(o, *cap);
}

static cl_mem or_dummy(NgpOps *o, cl_mem m) { return m ? m : o->dummy; }

void ngp_fill_u32(NgpOps *o, cl_mem m, size_t first, size_t n, uint32_t v) {
    if (!n) return;
    cl_kernel k = KO(fill_u32, "fill_u32");
    cl_uint nn = (cl_uint)n, f = (cl_uint)first;
    CLX_ARG(k, 0, nn); CLX_ARG(k, 1, v); CLX_ARG(k, 2, m); CLX_ARG(k, 3, f);
    clx_run1(o->c, k, n, 64);
}

cl_mem ngp_zalloc(NgpOps *o, size_t bytes) {
    if (bytes < 4) bytes = 4;
    cl_mem m = clx_alloc(o->c, bytes);
    ngp_fill_u32(o, m, 0, bytes / 4, 0);
    return m;
}

// ---------------------------------------------------------------------------
// encodings

/* The forward in o->fwd_lv's form from table (floats; half: halves) of the points at
 * rows base.. of x01 (ld) into rows ebase.. of enc (eld). */
void ngp_hash_fwd_into(NgpOps *o, int base, int N, int ld, cl_mem x01, DevPtr table, int half, cl_mem enc, int ebase,
                       int eld) {
    if (N <= 0) return;
    cl_uint l = (cl_uint)ld, b = (cl_uint)base, el = (cl_uint)eld, eb = (cl_uint)ebase;
    CN_ASSERT(ld % 16 == 0 && (size_t)base + ngp_pad((size_t)N) <= (size_t)ld);
    CN_ASSERT(eld % 16 == 0 && ebase % 16 == 0 && (size_t)ebase + ngp_pad((size_t)N) <= (size_t)eld);
    if (o->fwd_lv == NGP_FWD_BLOCK) {
        cl_kernel k = half ? KHH(hash_fwd_blk_h, "hash_fwd_blk") : KH(hash_fwd_blk, "hash_fwd_blk");
        cl_uint rows = (cl_uint)((N + 15) / 16 * 16);
        CLX_ARG(k, 0, l); CLX_ARG(k, 1, b); CLX_ARG(k, 2, rows); CLX_ARG(k, 3, x01); CLX_ARG(k, 4, table.buf);
        CLX_ARG(k, 5, table.off); CLX_ARG(k, 6, o->lvl); CLX_ARG(k, 7, o->lscale); CLX_ARG(k, 8, enc);
        CLX_ARG(k, 9, el); CLX_ARG(k, 10, eb);
        size_t g[2] = {(rows + NGP_HG_SPAN - 1) / NGP_HG_SPAN, (size_t)o->g.L}, lc[2] = {1, 1};
        clx_run(o->c, k, 2, g, lc);
        return;
    }
    cl_kernel k = o->fwd_lv != NGP_FWD_LEVEL ? (half ? KHH(hash_fwd_h, "hash_fwd") : KH(hash_fwd, "hash_fwd"))
                  : half ? KHH(hash_fwd_lv_h, "hash_fwd_lv") : KH(hash_fwd_lv, "hash_fwd_lv");
    CLX_ARG(k, 0, l); CLX_ARG(k, 1, b); CLX_ARG(k, 2, x01); CLX_ARG(k, 3, table.buf); CLX_ARG(k, 4, table.off);
    CLX_ARG(k, 5, o->lvl); CLX_ARG(k, 6, o->lscale); CLX_ARG(k, 7, enc); CLX_ARG(k, 8, el); CLX_ARG(k, 9, eb);
    if (o->fwd_lv == NGP_FWD_LEVEL) {
        size_t g[2] = {(size_t)N, (size_t)o->g.L}, lc[2] = {64, 1};
        clx_run(o->c, k, 2, g, lc);
    } else {
        clx_run1(o->c, k, (size_t)N, 64);
    }
}

void ngp_hash_fwd_at(NgpOps *o, int base, int N, int ld, cl_mem x01, DevPtr table, cl_mem enc) {
    ngp_hash_fwd_into(o, base, N, ld, x01, table, 0, enc, base, ld);
}

void ngp_hash_fwd_half_at(NgpOps *o, int base, int N, int ld, cl_mem x01, cl_mem th, cl_mem enc) {
    ngp_hash_fwd_into(o, base, N, ld, x01, dp(th, 0), 1, enc, base, ld);
}

void ngp_hash_fwd_half(NgpOps *o, int N, int ld, cl_mem x01, cl_mem th, cl_mem enc) {
    ngp_hash_fwd_into(o, 0, N, ld, x01, dp(th, 0), 1, enc, 0, ld);
}

void ngp_table_to_half(NgpOps *o, DevPtr table, cl_mem th) {
    size_t n = o->g.n_entries * (size_t)o->g.F;
    cl_kernel k = KH(table_to_half, "table_to_half");
    cl_uint nn = (cl_uint)n, off = (cl_uint)table.off;
    CLX_ARG(k, 0, nn); CLX_ARG(k, 1, table.buf); CLX_ARG(k, 2, off); CLX_ARG(k, 3, th);
    CN_ASSERT(n % 8 == 0);
    clx_run1(o->c, k, n / 8, 64);
}

void ngp_hash_fwd(NgpOps *o, int N, int ld, cl_mem x01, DevPtr table, cl_mem enc) {
    ngp_hash_fwd_at(o, 0, N, ld, x01, table, enc);
}

void ngp_hash_bwd(NgpOps *o, int N, int ld, cl_mem x01, cl_mem denc, DevPtr gtable) {
    if (N <= 0) return;
    cl_uint n = (cl_uint)N, l = (cl_uint)ld;
    if (o->bwd == NGP_BWD_ATOMIC) {
        cl_kernel k = KH(hash_bwd_atomic, "hash_bwd_atomic");
        CLX_ARG(k, 0, n); CLX_ARG(k, 1, l); CLX_ARG(k, 2, x01); CLX_ARG(k, 3, denc); CLX_ARG(k, 4, o->fx);
        CLX_ARG(k, 5, o->lvl); CLX_ARG(k, 6, o->lscale);
        clx_run1(o->c, k, (size_t)N, 64);
        cl_kernel f = KH(hash_fx_flush, "hash_fx_flush");
        cl_uint m = (cl_uint)((size_t)o->g.F * o->g.n_entries);
        CLX_ARG(f, 0, m); CLX_ARG(f, 1, o->fx); CLX_ARG(f, 2, gtable.buf); CLX_ARG(f, 3, gtable.off);
        clx_run1(o->c, f, (size_t)m, 64);
    } else {
        cl_kernel k = KH(hash_bwd_level, "hash_bwd_level");
        CLX_ARG(k, 0, n); CLX_ARG(k, 1, l); CLX_ARG(k, 2, x01); CLX_ARG(k, 3, denc); CLX_ARG(k, 4, gtable.buf);
        CLX_ARG(k, 5, gtable.off); CLX_ARG(k, 6, o->lvl); CLX_ARG(k, 7, o->lscale); CLX_ARG(k, 8, o->gmap);
        clx_run1(o->c, k, (size_t)o->g.L, 1);
    }
}

void ngp_sh_fwd(NgpOps *o, int N, int ld, cl_mem ray_id, int ray_base, cl_mem vd, cl_mem out, int row0) {
    if (N <= 0) return;
    cl_kernel k = KS(sh_fwd, "sh_fwd");
    cl_uint n = (cl_uint)N, l = (cl_uint)ld, use = ray_id != NULL, rb = (cl_uint)ray_base, r0 = (cl_uint)row0;
    cl_mem ids = or_dummy(o, ray_id);
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, l); CLX_ARG(k, 2, ids); CLX_ARG(k, 3, use); CLX_ARG(k, 4, rb);
    CLX_ARG(k, 5, vd); CLX_ARG(k, 6, out); CLX_ARG(k, 7, r0);
    clx_run1(o->c, k, (size_t)N, 64);
}

// ---------------------------------------------------------------------------
// MLPs: one work-item per vw samples

static void run_vec(NgpOps *o, cl_kernel k, int N) {
    size_t per = (size_t)o->vw * o->tm.ns, items = ((size_t)N + per - 1) / per;
    clx_run1(o->c, k, items, o->vw > 1 ? 1 : 64);
}
static cl_uint padded(NgpOps *o, int N) { return (cl_uint)(((size_t)N + o->vw - 1) / o->vw * o->vw); }

void ngp_dens_fwd(NgpOps *o, int N, int ld, cl_mem enc, cl_mem P, const NgpNet *w, cl_mem hid, cl_mem out) {
    if (N <= 0) return;
    cl_kernel k = KM(dens_fwd, "dens_fwd");
    cl_uint n = padded(o, N), l = (cl_uint)ld, w0 = (cl_uint)w->d0, w1 = (cl_uint)w->d1, st = hid != NULL;
    cl_mem h = or_dummy(o, hid);
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, l); CLX_ARG(k, 2, enc); CLX_ARG(k, 3, P); CLX_ARG(k, 4, w0); CLX_ARG(k, 5, w1);
    CLX_ARG(k, 6, h); CLX_ARG(k, 7, st); CLX_ARG(k, 8, out);
    run_vec(o, k, N);
}

/* dens_sigma or dens_geo (the same arguments) on rows base..base+N-1 (ld) of out, from
 * rows eb..eb+N-1 of enc (eld) */
static void dens_out_at(NgpOps *o, cl_kernel k, int base, int N, int ld, cl_mem enc, int eb, int eld, cl_mem P,
                        const NgpNet *w, cl_mem out) {
    CN_ASSERT(base % 16 == 0 && eb % 16 == 0);
    cl_uint n = padded(o, N), b = (cl_uint)base, l = (cl_uint)ld, w0 = (cl_uint)w->d0, w1 = (cl_uint)w->d1;
    cl_uint e0 = (cl_uint)eb, el = (cl_uint)eld;
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, b); CLX_ARG(k, 2, l); CLX_ARG(k, 3, enc); CLX_ARG(k, 4, P); CLX_ARG(k, 5, w0);
    CLX_ARG(k, 6, w1); CLX_ARG(k, 7, out); CLX_ARG(k, 8, e0); CLX_ARG(k, 9, el);
    run_vec(o, k, N);
}

void ngp_dens_sigma_at(NgpOps *o, int base, int N, int ld, cl_mem enc, cl_mem P, const NgpNet *w, cl_mem out) {
    if (N > 0) dens_out_at(o, KM(dens_sigma, "dens_sigma"), base, N, ld, enc, base, ld, P, w, out);
}

void ngp_dens_geo_at(NgpOps *o, int base, int N, int ld, cl_mem enc, cl_mem P, const NgpNet *w, cl_mem out) {
    ngp_dens_geo_from(o, base, N, ld, enc, base, ld, P, w, out);
}

void ngp_dens_geo_from(NgpOps *o, int base, int N, int ld, cl_mem enc, int eb, int eld, cl_mem P, const NgpNet *w,
                       cl_mem out) {
    if (N > 0) dens_out_at(o, KM(dens_geo, "dens_geo"), base, N, ld, enc, eb, eld, P, w, out);
}

void ngp_dens_sigma(NgpOps *o, int N, int ld, cl_mem enc, cl_mem P, const NgpNet *w, cl_mem out) {
    ngp_dens_sigma_at(o, 0, N, ld, enc, P, w, out);
}

/* dens_bwd of samples base..base+N-1 (ld) with dout and dhid at 0..N-1 (lds) */
static void dens_bwd_at(NgpOps *o, int N, int ld, int base, int lds, cl_mem dout, cl_mem hid, cl_mem P,
                        const NgpNet *w, cl_mem dhid, cl_mem denc) {
    cl_kernel k = KM(dens_bwd, "dens_bwd");
    cl_uint n = padded(o, N), l = (cl_uint)ld, b = (cl_uint)base, ls = (cl_uint)lds;
    cl_uint w0 = (cl_uint)w->d0, w1 = (cl_uint)w->d1;
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, l); CLX_ARG(k, 2, b); CLX_ARG(k, 3, ls); CLX_ARG(k, 4, dout); CLX_ARG(k, 5, hid);
    CLX_ARG(k, 6, P); CLX_ARG(k, 7, w0); CLX_ARG(k, 8, w1); CLX_ARG(k, 9, dhid); CLX_ARG(k, 10, denc);
    run_vec(o, k, N);
}

void ngp_dens_bwd(NgpOps *o, int N, int ld, cl_mem dout, cl_mem hid, cl_mem P, const NgpNet *w, cl_mem dhid,
                  cl_mem denc) {
    if (N > 0) dens_bwd_at(o, N, ld, 0, ld, dout, hid, P, w, dhid, denc);
}

void ngp_col_fwd(NgpOps *o, int N, int ld, cl_mem cin, cl_mem P, const NgpNet *w, cl_mem h1, cl_mem h2,
                 cl_mem rgb) {
    if (N <= 0) return;
    cl_kernel k = KM(col_fwd, "col_fwd");
    cl_uint n = padded(o, N), l = (cl_uint)ld, w0 = (cl_uint)w->c0, w1 = (cl_uint)w->c1, w2 = (cl_uint)w->c2;
    cl_uint st = h1 != NULL && h2 != NULL;
    cl_mem a = or_dummy(o, st ? h1 : NULL), b = or_dummy(o, st ? h2 : NULL);
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, l); CLX_ARG(k, 2, cin); CLX_ARG(k, 3, P); CLX_ARG(k, 4, w0); CLX_ARG(k, 5, w1);
    CLX_ARG(k, 6, w2); CLX_ARG(k, 7, a); CLX_ARG(k, 8, b); CLX_ARG(k, 9, st); CLX_ARG(k, 10, rgb);
    run_vec(o, k, N);
}

/* col_bwd of samples base..base+N-1 (ld) into dh1, dh2, dgeo at 0..N-1 (lds) */
static void col_bwd_at(NgpOps *o, int N, int ld, int base, cl_mem dlogit, cl_mem dsig, cl_mem h1, cl_mem h2,
                       cl_mem P, const NgpNet *w, int lds, cl_mem dh1, cl_mem dh2, cl_mem dgeo) {
    cl_kernel k = KM(col_bwd, "col_bwd");
    cl_uint n = padded(o, N), nr = (cl_uint)N, l = (cl_uint)ld, b = (cl_uint)base, ls = (cl_uint)lds;
    cl_uint w0 = (cl_uint)w->c0, w1 = (cl_uint)w->c1, w2 = (cl_uint)w->c2;
    int i = 0;
    CLX_ARG(k, i++, n); CLX_ARG(k, i++, nr); CLX_ARG(k, i++, l); CLX_ARG(k, i++, b); CLX_ARG(k, i++, dlogit);
    CLX_ARG(k, i++, dsig); CLX_ARG(k, i++, h1); CLX_ARG(k, i++, h2); CLX_ARG(k, i++, P); CLX_ARG(k, i++, w0);
    CLX_ARG(k, i++, w1); CLX_ARG(k, i++, w2); CLX_ARG(k, i++, ls); CLX_ARG(k, i++, dh1); CLX_ARG(k, i++, dh2);
    CLX_ARG(k, i++, dgeo);
    run_vec(o, k, N);
}

void ngp_col_bwd(NgpOps *o, int N, int ld, cl_mem dlogit, cl_mem dsig, cl_mem h1, cl_mem h2, cl_mem P,
                 const NgpNet *w, cl_mem dh1, cl_mem dh2, cl_mem dgeo) {
    if (N > 0) col_bwd_at(o, N, ld, 0, dlogit, dsig, h1, h2, P, w, ld, dh1, dh2, dgeo);
}

/* The WCHUNK-sample partials of A^T B (M x K) over samples 0..N-1 of A (lda, from
 * abase) and B (ldb, from bbase; samples >= N of A count as 0), into part from poff */
static void wgrad_part(NgpOps *o, int N, int M, int K, cl_mem A, int lda, int abase, cl_mem B, int ldb, int bbase,
                       size_t poff) {
    cl_uint n = padded(o, N), nr = (cl_uint)N, m = (cl_uint)M, kk = (cl_uint)K, la = (cl_uint)lda;
    cl_uint ab = (cl_uint)abase, lb = (cl_uint)ldb, bb = (cl_uint)bbase, ch = (cl_uint)o->tm.wc, po = (cl_uint)poff;
    cl_kernel k = KM(wgrad, "wgrad");
    int i = 0;
    CLX_ARG(k, i++, n); CLX_ARG(k, i++, nr); CLX_ARG(k, i++, m); CLX_ARG(k, i++, kk); CLX_ARG(k, i++, A);
    CLX_ARG(k, i++, la); CLX_ARG(k, i++, ab); CLX_ARG(k, i++, B); CLX_ARG(k, i++, lb); CLX_ARG(k, i++, bb);
    CLX_ARG(k, i++, ch); CLX_ARG(k, i++, o->part); CLX_ARG(k, i++, po);
    size_t g[3] = {(size_t)(K + o->tm.wk - 1) / o->tm.wk, (size_t)(M + o->tm.wm - 1) / o->tm.wm,
                   ((size_t)n + ch - 1) / ch};
    size_t loc[3] = {1, 1, 1};
    clx_run(o->c, k, 3, g, loc);
}

/* grad[goff..+MK) += the nch partials of MK floats at part + poff, in order */
static void wsum(NgpOps *o, size_t MK, size_t nch, size_t poff, DevPtr grad) {
    cl_kernel s = KM(wsum, "wsum");
    cl_uint mk = (cl_uint)MK, nc = (cl_uint)nch, po = (cl_uint)poff;
    CLX_ARG(s, 0, mk); CLX_ARG(s, 1, nc); CLX_ARG(s, 2, o->part); CLX_ARG(s, 3, po); CLX_ARG(s, 4, grad.buf);
    CLX_ARG(s, 5, grad.off);
    clx_run1(o->c, s, MK, 64);
}

static size_t nchunks(NgpOps *o, int N) { return ((size_t)padded(o, N) + o->tm.wc - 1) / o->tm.wc; }

void ngp_wgrad(NgpOps *o, int N, int ld, int M, int K, cl_mem A, cl_mem B, DevPtr grad) {
    if (N <= 0) return;
    size_t nch = nchunks(o, N), mk = (size_t)M * K;
    scratch(o, &o->part, &o->part_cap, nch * mk * sizeof(float));
    wgrad_part(o, N, M, K, A, ld, 0, B, ld, 0, 0);
    wsum(o, mk, nch, 0, grad);
}

void ngp_mlp_bwd(NgpOps *o, int N, int ld, cl_mem dlogit, cl_mem dsig, cl_mem enc, cl_mem hid, cl_mem cin, cl_mem h1,
                 cl_mem h2, cl_mem P, const NgpNet *w, cl_mem denc, cl_mem grads) {
    if (N <= 0) return;
    int din = o->g.F * o->g.L, np = (int)padded(o, N);
    int B = o->tm.bc && o->tm.bc < np ? o->tm.bc : np, lds = (int)ngp_ld((size_t)B);
    static const int rows[4] = {NGP_HID, NGP_HID, NGP_GEO, NGP_HID};
    for (int i = 0; i < 4; i++) scratch(o, &o->bs[i], &o->bs_cap[i], (size_t)rows[i] * lds * sizeof(float));
    cl_mem dh1 = o->bs[0], dh2 = o->bs[1], dgeo = o->bs[2], dhid = o->bs[3];
    /* the five products (A^T B: M x K) and where their partials start (nch of each) */
    size_t nch = nchunks(o, N);
    const int M[5] = {NGP_HID, NGP_GEO, NGP_HID, NGP_HID, 3}, K[5] = {din, NGP_HID, NGP_CIN, NGP_HID, NGP_HID};
    const size_t goff[5] = {w->d0, w->d1, w->c0, w->c1, w->c2};
    size_t reg[5], tot = 0;
    for (int i = 0; i < 5; i++) { reg[i] = tot; tot += nch * M[i] * K[i]; }
    scratch(o, &o->part, &o->part_cap, tot * sizeof(float));
    for (int s0 = 0; s0 < np; s0 += B) {
        int nr = N - s0 < B ? N - s0 : B; /* real samples of the chunk (>= 1: s0 < np) */
        size_t c0 = (size_t)s0 / o->tm.wc; /* its first partial */
        col_bwd_at(o, nr, ld, s0, dlogit, dsig, h1, h2, P, w, lds, dh1, dh2, dgeo);
        dens_bwd_at(o, nr, ld, s0, lds, dgeo, hid, P, w, dhid, denc);
        /* the products whose operands the data kernels have just touched first */
        wgrad_part(o, nr, M[4], K[4], dlogit, ld, s0, h2, ld, s0, reg[4] + c0 * M[4] * K[4]);
        wgrad_part(o, nr, M[3], K[3], dh2, lds, 0, h1, ld, s0, reg[3] + c0 * M[3] * K[3]);
        wgrad_part(o, nr, M[2], K[2], dh1, lds, 0, cin, ld, s0, reg[2] + c0 * M[2] * K[2]);
        wgrad_part(o, nr, M[1], K[1], dgeo, lds, 0, hid, ld, s0, reg[1] + c0 * M[1] * K[1]);
        wgrad_part(o, nr, M[0], K[0], dhid, lds, 0, enc, ld, s0, reg[0] + c0 * M[0] * K[0]);
    }
    for (int i = 0; i < 5; i++) wsum(o, (size_t)M[i] * K[i], nch, reg[i], dp(grads, goff[i]));
}

// ---------------------------------------------------------------------------
// scans

#define SCAN_B 256

void ngp_scan(NgpOps *o, int n, cl_mem in, cl_mem out) {
    Clx *c = o->c;
    cl_uint nn = (cl_uint)n, nb = (cl_uint)((n + SCAN_B - 1) / SCAN_B);
    if (nb == 0) nb = 1;
    scratch(o, &o->scan_b, &o->scan_b_cap, ((size_t)nb + 1) * sizeof(uint32_t));
    cl_kernel k = KO(scan_blocks, "scan_blocks");
    CLX_ARG(k, 0, nn); CLX_ARG(k, 1, in); CLX_ARG(k, 2, o->scan_b);
    clx_run1(c, k, nb, 1);
    k = KO(scan_top, "scan_top");
    CLX_ARG(k, 0, nb); CLX_ARG(k, 1, o->scan_b);
    clx_run1(c, k, 1, 0);
    k = KO(scan_final, "scan_final");
    CLX_ARG(k, 0, nn); CLX_ARG(k, 1, in); CLX_ARG(k, 2, o->scan_b); CLX_ARG(k, 3, out);
    clx_run1(c, k, nb, 1);
}

uint32_t ngp_scan_total(NgpOps *o, int n, cl_mem out) {
    uint32_t t = 0;
    clx_read_at(o->c, out, (size_t)n * sizeof(uint32_t), &t, sizeof t);
    return t;
}

void ngp_compact(NgpOps *o, int n, cl_mem flag, cl_mem offs, cl_mem in, cl_mem out) {
    if (n <= 0) return;
    cl_kernel k = KO(compact, "compact_u32");
    cl_uint nn = (cl_uint)n;
    CLX_ARG(k, 0, nn); CLX_ARG(k, 1, flag); CLX_ARG(k, 2, offs); CLX_ARG(k, 3, in); CLX_ARG(k, 4, out);
    clx_run1(o->c, k, (size_t)n, 64);
}

// ---------------------------------------------------------------------------
// marching

void ngp_march(NgpOps *o, const NgpMarch *mp, int n, cl_mem alive, int ray_base, cl_mem kpos, cl_mem kstop,
               int maxemit, int write, cl_mem cnt, cl_mem samp_ray, cl_mem samp_k, cl_mem samp_s, cl_mem x01,
               int ld) {
    ngp_march_at(o, mp, n, alive, ray_base, kpos, kstop, maxemit, write, 0, cnt, samp_ray, samp_k, samp_s, x01, ld);
}

void ngp_march_at(NgpOps *o, const NgpMarch *mp, int n, cl_mem alive, int ray_base, cl_mem kpos, cl_mem kstop,
                  int maxemit, int write, int slot_base, cl_mem cnt, cl_mem samp_ray, cl_mem samp_k, cl_mem samp_s,
                  cl_mem x01, int ld) {
    if (n <= 0) return;
    cl_kernel k = KO(march, "march");
    cl_uint nn = (cl_uint)n, ua = alive != NULL, rb = (cl_uint)ray_base, G = (cl_uint)mp->G;
    cl_uint seed = mp->seed, stream = mp->stream, jit = (cl_uint)mp->jitter;
    cl_uint uk = kpos != NULL, us = kstop != NULL, me = (cl_uint)maxemit, wr = (cl_uint)write, l = (cl_uint)ld;
    cl_uint sb = (cl_uint)slot_base;
    cl_float4 bmin = {{mp->bmin[0], mp->bmin[1], mp->bmin[2], 0}}, bmax = {{mp->bmax[0], mp->bmax[1], mp->bmax[2], 0}};
    float dt = mp->st.dt, cone = mp->st.cone;
    cl_uint ct = (cl_uint)mp->contract;
    cl_mem a = or_dummy(o, alive), kp = or_dummy(o, kpos), ks = or_dummy(o, kstop);
    cl_mem sr = or_dummy(o, write ? samp_ray : NULL), sk = or_dummy(o, write ? samp_k : NULL);
    cl_mem ss = or_dummy(o, write ? samp_s : NULL), sx = or_dummy(o, write ? x01 : NULL);
    int i = 0;
    CLX_ARG(k, i++, nn); CLX_ARG(k, i++, a); CLX_ARG(k, i++, ua); CLX_ARG(k, i++, rb);
    CLX_ARG(k, i++, mp->o); CLX_ARG(k, i++, mp->d); CLX_ARG(k, i++, mp->near); CLX_ARG(k, i++, mp->far);
    CLX_ARG(k, i++, bmin); CLX_ARG(k, i++, bmax); CLX_ARG(k, i++, G); CLX_ARG(k, i++, mp->bits);
    CLX_ARG(k, i++, dt); CLX_ARG(k, i++, cone); CLX_ARG(k, i++, ct); CLX_ARG(k, i++, mp->far_min);
    CLX_ARG(k, i++, seed); CLX_ARG(k, i++, stream); CLX_ARG(k, i++, jit);
    CLX_ARG(k, i++, kp); CLX_ARG(k, i++, uk); CLX_ARG(k, i++, ks); CLX_ARG(k, i++, us);
    CLX_ARG(k, i++, me); CLX_ARG(k, i++, wr); CLX_ARG(k, i++, sb); CLX_ARG(k, i++, cnt);
    CLX_ARG(k, i++, sr); CLX_ARG(k, i++, sk); CLX_ARG(k, i++, ss); CLX_ARG(k, i++, sx); CLX_ARG(k, i++, l);
    clx_run1(o->c, k, (size_t)n, 64);
}

void ngp_absorb(NgpOps *o, int n, cl_mem alive, cl_mem offs, int slot, cl_mem samp_k, cl_mem samp_s, cl_mem raw,
                NgpStep st, float thresh, int cap, cl_mem kpos, cl_mem T, cl_mem live, cl_mem kstop, cl_mem flag) {
    ngp_absorb_at(o, n, alive, offs, slot, 0, samp_k, samp_s, raw, NULL, st, thresh, cap, kpos, T, live, kstop, flag);
}

void ngp_absorb_at(NgpOps *o, int n, cl_mem alive, cl_mem offs, int slot, int slot_base, cl_mem samp_k,
                   cl_mem samp_s, cl_mem raw, cl_mem samp_j, NgpStep st, float thresh, int cap, cl_mem kpos, cl_mem T,
                   cl_mem live, cl_mem kstop, cl_mem flag) {
    NgpAbsorbW none = {0, NULL, NULL, NULL, NULL, NULL};
    ngp_absorb_w(o, n, alive, offs, slot, slot_base, samp_k, samp_s, raw, samp_j, st, thresh, cap, kpos, T, live,
                 kstop, flag, &none);
}

void ngp_absorb_w(NgpOps *o, int n, cl_mem alive, cl_mem offs, int slot, int slot_base, cl_mem samp_k,
                  cl_mem samp_s, cl_mem raw, cl_mem samp_j, NgpStep st, float thresh, int cap, cl_mem kpos, cl_mem T,
                  cl_mem live, cl_mem kstop, cl_mem flag, const NgpAbsorbW *aw) {
    if (n <= 0) return;
    CN_ASSERT(aw->min_w <= 0 || (samp_j && aw->ncol && aw->acc_a && aw->acc_d && aw->acc_s && aw->w_out));
    cl_kernel k = KO(absorb, "march_absorb");
    cl_uint nn = (cl_uint)n, cp = (cl_uint)cap, sl = (cl_uint)slot, sb = (cl_uint)slot_base, wj = samp_j != NULL;
    cl_mem sj = or_dummy(o, samp_j);
    int i = 0;
    CLX_ARG(k, i++, nn); CLX_ARG(k, i++, alive); CLX_ARG(k, i++, offs); CLX_ARG(k, i++, sl); CLX_ARG(k, i++, sb);
    CLX_ARG(k, i++, samp_k); CLX_ARG(k, i++, raw); CLX_ARG(k, i++, wj); CLX_ARG(k, i++, sj);
    CLX_ARG(k, i++, samp_s); CLX_ARG(k, i++, st.dt); CLX_ARG(k, i++, st.cone);
    CLX_ARG(k, i++, thresh); CLX_ARG(k, i++, cp);
    CLX_ARG(k, i++, kpos); CLX_ARG(k, i++, T); CLX_ARG(k, i++, live); CLX_ARG(k, i++, kstop);
    CLX_ARG(k, i++, flag);
    cl_float mw = aw->min_w > 0 ? aw->min_w : 0.0f;
    cl_mem nc = or_dummy(o, aw->ncol), aa = or_dummy(o, aw->acc_a), ad = or_dummy(o, aw->acc_d);
    cl_mem as = or_dummy(o, aw->acc_s), wo = or_dummy(o, aw->w_out);
    CLX_ARG(k, i++, mw); CLX_ARG(k, i++, nc); CLX_ARG(k, i++, aa); CLX_ARG(k, i++, ad); CLX_ARG(k, i++, as);
    CLX_ARG(k, i++, wo);
    clx_run1(o->c, k, (size_t)n, 64);
}

void ngp_compact_slots(NgpOps *o, int n, int slot, cl_mem cnt, cl_mem offs, cl_mem ray_in, cl_mem k_in, cl_mem s_in,
                       cl_mem x_in, int ld_in, cl_mem ray_out, cl_mem k_out, cl_mem s_out, cl_mem x_out, int ld_out) {
    ngp_compact_slots_at(o, n, slot, cnt, offs, ray_in, k_in, s_in, x_in, ld_in, 0, ray_out, k_out, s_out, x_out, ld_out);
}

void ngp_compact_slots_at(NgpOps *o, int n, int slot, cl_mem cnt, cl_mem offs, cl_mem ray_in, cl_mem k_in,
                          cl_mem s_in, cl_mem x_in, int ld_in, int out_base, cl_mem ray_out, cl_mem k_out,
                          cl_mem s_out, cl_mem x_out, int ld_out) {
    if (n <= 0 || slot <= 0) return;
    cl_kernel k = KO(compact_slots, "compact_slots");
    cl_uint nn = (cl_uint)n, sl = (cl_uint)slot, li = (cl_uint)ld_in, lo = (cl_uint)ld_out, ob = (cl_uint)out_base;
    int i = 0;
    CLX_ARG(k, i++, nn); CLX_ARG(k, i++, sl); CLX_ARG(k, i++, ob); CLX_ARG(k, i++, cnt); CLX_ARG(k, i++, offs);
    CLX_ARG(k, i++, ray_in);
    CLX_ARG(k, i++, k_in); CLX_ARG(k, i++, s_in); CLX_ARG(k, i++, x_in); CLX_ARG(k, i++, li);
    CLX_ARG(k, i++, ray_out); CLX_ARG(k, i++, k_out); CLX_ARG(k, i++, s_out); CLX_ARG(k, i++, x_out);
    CLX_ARG(k, i++, lo);
    clx_run1(o->c, k, (size_t)n, 64);
}

void ngp_gather_live(NgpOps *o, int n, int ray_base, int nrays, cl_mem samp_j, cl_mem ray_in, cl_mem s_in, cl_mem x_in,
                     int nenc, cl_mem enc_in, int ld_in, cl_mem offs, cl_mem ray_out, cl_mem s_out, cl_mem x_out,
                     cl_mem enc_out, int ld_out) {
    if (n <= 0) return;
    cl_kernel k = KO(gather_live, "gather_live");
    cl_uint nn = (cl_uint)n, rb = (cl_uint)ray_base, nr = (cl_uint)nrays, ne = (cl_uint)nenc;
    cl_uint li = (cl_uint)ld_in, lo = (cl_uint)ld_out;
    int i = 0;
    CLX_ARG(k, i++, nn); CLX_ARG(k, i++, rb); CLX_ARG(k, i++, nr); CLX_ARG(k, i++, ne); CLX_ARG(k, i++, samp_j);
    CLX_ARG(k, i++, ray_in);
    CLX_ARG(k, i++, s_in); CLX_ARG(k, i++, x_in); CLX_ARG(k, i++, enc_in); CLX_ARG(k, i++, li); CLX_ARG(k, i++, offs);
    CLX_ARG(k, i++, ray_out); CLX_ARG(k, i++, s_out); CLX_ARG(k, i++, x_out); CLX_ARG(k, i++, enc_out);
    CLX_ARG(k, i++, lo);
    clx_run1(o->c, k, (size_t)n, 64);
}

void ngp_live_index(NgpOps *o, int n, int ray_base, int nrays, cl_mem samp_j, cl_mem ray_in, cl_mem offs, cl_mem idx) {
    if (n <= 0) return;
    cl_kernel k = KO(live_index, "live_index");
    cl_uint nn = (cl_uint)n, rb = (cl_uint)ray_base, nr = (cl_uint)nrays;
    int i = 0;
    CLX_ARG(k, i++, nn); CLX_ARG(k, i++, rb); CLX_ARG(k, i++, nr); CLX_ARG(k, i++, samp_j); CLX_ARG(k, i++, ray_in);
    CLX_ARG(k, i++, offs); CLX_ARG(k, i++, idx);
    clx_run1(o->c, k, (size_t)n, 64);
}

// ---------------------------------------------------------------------------
// occupancy grid

void ngp_occ_points(NgpOps *o, int n, int mode, uint32_t base, uint32_t seed, uint32_t stream, int G, cl_mem list,
                    cl_mem nocc, cl_mem cell, cl_mem x01, int ld) {
    if (n <= 0) return;
    cl_kernel k = KO(occ_points, "occ_points");
    cl_uint nn = (cl_uint)n, md = (cl_uint)mode, gg = (cl_uint)G, lg = 0, l = (cl_uint)ld;
    while ((1 << lg) < G) lg++;
    cl_mem li = or_dummy(o, list), no = or_dummy(o, nocc);
    int i = 0;
    CLX_ARG(k, i++, nn); CLX_ARG(k, i++, md); CLX_ARG(k, i++, base); CLX_ARG(k, i++, seed);
    CLX_ARG(k, i++, stream); CLX_ARG(k, i++, gg); CLX_ARG(k, i++, lg); CLX_ARG(k, i++, li);
    CLX_ARG(k, i++, no); CLX_ARG(k, i++, cell); CLX_ARG(k, i++, x01); CLX_ARG(k, i++, l);
    clx_run1(o->c, k, (size_t)n, 64);
}

void ngp_occ_splat(NgpOps *o, int n, cl_mem cell, cl_mem raw, float dt, cl_mem tmp) {
    if (n <= 0) return;
    cl_kernel k = KO(occ_splat, "occ_splat");
    cl_uint nn = (cl_uint)n;
    CLX_ARG(k, 0, nn); CLX_ARG(k, 1, cell); CLX_ARG(k, 2, raw); CLX_ARG(k, 3, dt); CLX_ARG(k, 4, tmp);
    clx_run1(o->c, k, (size_t)n, 64);
}

void ngp_occ_ema(NgpOps *o, int ncell, cl_mem occ, cl_mem tmp, float decay) {
    cl_kernel k = KO(occ_ema, "occ_ema");
    cl_uint n = (cl_uint)ncell;
    CLX_ARG(k, 0, n); CLX_ARG(k, 1, occ); CLX_ARG(k, 2, tmp); CLX_ARG(k, 3, decay);
    clx_run1(o->c, k, (size_t)ncell, 64);
}

void ngp_fsum(NgpOps *o, int n, cl_mem in, cl_mem bsum, cl_mem sum) {
    cl_kernel k = KO(fsum_blocks, "fsum_blocks");
    cl_uint nn = (cl_uint)n, nb = (cl_uint)((n + SCAN_B - 1) / SCAN_B);
    CLX_ARG(k, 0, nn); CLX_ARG(k, 1, in); CLX_ARG(k, 2, bsum);
    clx_run1(o->c, k, nb, 0);
    k = KO(fsum_top, "fsum_top");
    CLX_ARG(k, 0, nb); CLX_ARG(k, 1, bsum); CLX_ARG(k, 2, sum);
    clx_run1(o->c, k, 1, 0);
}

void ngp_occ_bits(NgpOps *o, int ncell, cl_mem occ, cl_mem sum, float thresh, cl_mem bits, cl_mem wcnt) {
    cl_kernel k = KO(occ_bits, "occ_bits");
    cl_uint nw = (cl_uint)(ncell / 32);
    float inv = 1.0f / (float)ncell;
    CLX_ARG(k, 0, nw); CLX_ARG(k, 1, occ); CLX_ARG(k, 2, sum); CLX_ARG(k, 3, inv); CLX_ARG(k, 4, thresh);
    CLX_ARG(k, 5, bits); CLX_ARG(k, 6, wcnt);
    clx_run1(o->c, k, nw, 64);
}

void ngp_occ_list(NgpOps *o, int nwords, cl_mem bits, cl_mem woffs, cl_mem list) {
    cl_kernel k = KO(occ_list, "occ_list");
    cl_uint nw = (cl_uint)nwords;
    CLX_ARG(k, 0, nw); CLX_ARG(k, 1, bits); CLX_ARG(k, 2, woffs); CLX_ARG(k, 3, list);
    clx_run1(o->c, k, (size_t)nwords, 64);
}

void ngp_bench_gather(NgpOps *o, int n, int m, uint32_t mask, cl_mem table, cl_mem out) {
    if (n <= 0) return;
    cl_kernel k = KH(bench_gather, "bench_gather");
    cl_uint nn = (cl_uint)n, mm = (cl_uint)m, mk = (cl_uint)mask;
    CLX_ARG(k, 0, nn); CLX_ARG(k, 1, mm); CLX_ARG(k, 2, mk); CLX_ARG(k, 3, table); CLX_ARG(k, 4, out);
    clx_run1(o->c, k, (size_t)n, 64);
}

// ---------------------------------------------------------------------------
// rendering, loss, Adam

void ngp_random_bg(NgpOps *o, int R, uint32_t seed, uint32_t stream, cl_mem alpha, cl_mem target, const float bgc[3],
                   cl_mem bg, cl_mem out) {
    if (R <= 0) return;
    cl_kernel k = KR(rand_bg, "random_bg");
    cl_uint r = (cl_uint)R;
    int i = 0;
    CLX_ARG(k, i++, r); CLX_ARG(k, i++, seed); CLX_ARG(k, i++, stream); CLX_ARG(k, i++, alpha); CLX_ARG(k, i++, target);
    CLX_ARG(k, i++, bgc[0]); CLX_ARG(k, i++, bgc[1]); CLX_ARG(k, i++, bgc[2]); CLX_ARG(k, i++, bg); CLX_ARG(k, i++, out);
    clx_run1(o->c, k, (size_t)R, 64);
}

void ngp_composite_train(NgpOps *o, int R, cl_mem offs, int ld, cl_mem raw, cl_mem rgb, cl_mem samp_s, NgpStep st,
                         cl_mem target, cl_mem bg, int bg_stride, float scale, cl_mem dlogit, cl_mem dsig,
                         cl_mem ray_err) {
    if (R <= 0) return;
    cl_kernel k = KR(comp_train, "composite_train");
    cl_uint r = (cl_uint)R, l = (cl_uint)ld, bs = (cl_uint)bg_stride;
    int i = 0;
    CLX_ARG(k, i++, r); CLX_ARG(k, i++, offs); CLX_ARG(k, i++, l); CLX_ARG(k, i++, raw); CLX_ARG(k, i++, rgb);
    CLX_ARG(k, i++, samp_s); CLX_ARG(k, i++, st.dt); CLX_ARG(k, i++, st.cone);
    CLX_ARG(k, i++, target); CLX_ARG(k, i++, bg); CLX_ARG(k, i++, bs); CLX_ARG(k, i++, scale);
    CLX_ARG(k, i++, dlogit); CLX_ARG(k, i++, dsig); CLX_ARG(k, i++, ray_err);
    clx_run1(o->c, k, (size_t)R, 64);
}

void ngp_composite_weighted_idx(NgpOps *o, int R, int ray_base, cl_mem offs, int ld, cl_mem w, cl_mem rgb, cl_mem T,
                                cl_mem acc_a, cl_mem acc_d, cl_mem d, const float bg[3], cl_mem rgb_out, cl_mem depth,
                                cl_mem acc, cl_mem disp, cl_mem idx) {
    if (R <= 0) return;
    cl_kernel k = KR(comp_weighted, "composite_weighted");
    cl_uint r = (cl_uint)R, rb = (cl_uint)ray_base, l = (cl_uint)ld, ui = idx != NULL;
    cl_float4 b = {{bg[0], bg[1], bg[2], 0}};
    cl_mem ix = or_dummy(o, idx);
    int i = 0;
    CLX_ARG(k, i++, r); CLX_ARG(k, i++, rb); CLX_ARG(k, i++, offs); CLX_ARG(k, i++, l); CLX_ARG(k, i++, w);
    CLX_ARG(k, i++, rgb); CLX_ARG(k, i++, T); CLX_ARG(k, i++, acc_a); CLX_ARG(k, i++, acc_d); CLX_ARG(k, i++, d);
    CLX_ARG(k, i++, b); CLX_ARG(k, i++, rgb_out); CLX_ARG(k, i++, depth); CLX_ARG(k, i++, acc); CLX_ARG(k, i++, disp);
    CLX_ARG(k, i++, ix); CLX_ARG(k, i++, ui);
    clx_run1(o->c, k, (size_t)R, 64);
}

void ngp_composite_weighted(NgpOps *o, int R, int ray_base, cl_mem offs, int ld, cl_mem w, cl_mem rgb, cl_mem T,
                            cl_mem acc_a, cl_mem acc_d, cl_mem d, const float bg[3], cl_mem rgb_out, cl_mem depth,
                            cl_mem acc, cl_mem disp) {
    ngp_composite_weighted_idx(o, R, ray_base, offs, ld, w, rgb, T, acc_a, acc_d, d, bg, rgb_out, depth, acc, disp, NULL);
}

void ngp_composite_render(NgpOps *o, int R, int ray_base, cl_mem offs, int ld, cl_mem raw, cl_mem rgb,
                          cl_mem samp_s, NgpStep st, cl_mem d, const float bg[3], cl_mem rgb_out, cl_mem depth,
                          cl_mem acc, cl_mem disp) {
    if (R <= 0) return;
    cl_kernel k = KR(comp_render, "composite_render");
    cl_uint r = (cl_uint)R, rb = (cl_uint)ray_base, l = (cl_uint)ld;
    cl_float4 b = {{bg[0], bg[1], bg[2], 0}};
    int i = 0;
    CLX_ARG(k, i++, r); CLX_ARG(k, i++, rb); CLX_ARG(k, i++, offs); CLX_ARG(k, i++, l); CLX_ARG(k, i++, raw);
    CLX_ARG(k, i++, rgb); CLX_ARG(k, i++, samp_s); CLX_ARG(k, i++, st.dt); CLX_ARG(k, i++, st.cone);
    CLX_ARG(k, i++, d); CLX_ARG(k, i++, b);
    CLX_ARG(k, i++, rgb_out); CLX_ARG(k, i++, depth); CLX_ARG(k, i++, acc); CLX_ARG(k, i++, disp);
    clx_run1(o->c, k, (size_t)R, 64);
}

void ngp_composite_round(NgpOps *o, int n, cl_mem alive, cl_mem offs, int ld, cl_mem raw, cl_mem rgb,
                         cl_mem samp_s, NgpStep st, cl_mem d, float thresh, int cap, cl_mem kpos, cl_mem T,
                         cl_mem live, cl_mem acc_rgb, cl_mem acc_d, cl_mem acc_a, cl_mem flag) {
    if (n <= 0) return;
    cl_kernel k = KR(comp_round, "composite_round");
    cl_uint nn = (cl_uint)n, l = (cl_uint)ld, cp = (cl_uint)cap;
    int i = 0;
    CLX_ARG(k, i++, nn); CLX_ARG(k, i++, alive); CLX_ARG(k, i++, offs); CLX_ARG(k, i++, l); CLX_ARG(k, i++, raw);
    CLX_ARG(k, i++, rgb); CLX_ARG(k, i++, samp_s); CLX_ARG(k, i++, st.dt); CLX_ARG(k, i++, st.cone);
    CLX_ARG(k, i++, d); CLX_ARG(k, i++, thresh);
    CLX_ARG(k, i++, cp); CLX_ARG(k, i++, kpos); CLX_ARG(k, i++, T); CLX_ARG(k, i++, live); CLX_ARG(k, i++, acc_rgb);
    CLX_ARG(k, i++, acc_d); CLX_ARG(k, i++, acc_a); CLX_ARG(k, i++, flag);
    clx_run1(o->c, k, (size_t)n, 64);
}

void ngp_render_finish(NgpOps *o, int R, int ray_base, cl_mem T, cl_mem acc_rgb, cl_mem acc_d, cl_mem acc_a,
                       const float bg[3], cl_mem rgb_out, cl_mem depth, cl_mem acc, cl_mem disp) {
    if (R <= 0) return;
    cl_kernel k = KR(render_finish, "render_finish");
    cl_uint r = (cl_uint)R, rb = (cl_uint)ray_base;
    cl_float4 b = {{bg[0], bg[1], bg[2], 0}};
    int i = 0;
    CLX_ARG(k, i++, r); CLX_ARG(k, i++, rb); CLX_ARG(k, i++, T); CLX_ARG(k, i++, acc_rgb); CLX_ARG(k, i++, acc_d);
    CLX_ARG(k, i++, acc_a); CLX_ARG(k, i++, b); CLX_ARG(k, i++, rgb_out); CLX_ARG(k, i++, depth);
    CLX_ARG(k, i++, acc); CLX_ARG(k, i++, disp);
    clx_run1(o->c, k, (size_t)R, 64);
}

void ngp_adam(NgpOps *o, size_t n, size_t nsparse, cl_mem p, cl_mem g, cl_mem m, cl_mem v, float lr, float b1,
              float b2, float eps, int t, cl_mem gmap) {
    if (!n) return;
    float c1 = (float)(1.0 / (1.0 - pow(b1, t))), c2 = (float)(1.0 / (1.0 - pow(b2, t)));
    size_t nl = nsparse / 16; /* the table's whole lines; the rest (a partial line, the weights) per float */
    if (nl) {
        cl_kernel k = KR(adam_lines, "ngp_adam_lines");
        cl_uint nn = (cl_uint)nl, use = gmap != NULL;
        cl_mem map = gmap ? gmap : o->dummy;
        int i = 0;
        CLX_ARG(k, i++, nn); CLX_ARG(k, i++, map); CLX_ARG(k, i++, use); CLX_ARG(k, i++, p); CLX_ARG(k, i++, g);
        CLX_ARG(k, i++, m); CLX_ARG(k, i++, v); CLX_ARG(k, i++, lr); CLX_ARG(k, i++, b1); CLX_ARG(k, i++, b2);
        CLX_ARG(k, i++, eps); CLX_ARG(k, i++, c1); CLX_ARG(k, i++, c2);
        clx_run1(o->c, k, nl, 64);
    }
    size_t first = nl * 16;
    if (first >= n) return;
    cl_kernel k = KR(adam, "ngp_adam");
    cl_uint nn = (cl_uint)n, ns = (cl_uint)nsparse, b = (cl_uint)first;
    int i = 0;
    CLX_ARG(k, i++, nn); CLX_ARG(k, i++, ns); CLX_ARG(k, i++, p); CLX_ARG(k, i++, g); CLX_ARG(k, i++, m);
    CLX_ARG(k, i++, v); CLX_ARG(k, i++, lr); CLX_ARG(k, i++, b1); CLX_ARG(k, i++, b2); CLX_ARG(k, i++, eps);
    CLX_ARG(k, i++, c1); CLX_ARG(k, i++, c2); CLX_ARG(k, i++, b);
    clx_run1(o->c, k, n - first, 64);
}
