/* ngp_ops.h - host wrappers of the fast-mode kernels (kernels/hashgrid.cl, sh.cl,
 * tinymlp.cl, occgrid.cl, ngp_render.cl), the fast mode's hyper-parameters, and its
 * bench rows. Every wrapper only enqueues unless it says that it reads back.
 *
 * Per-sample arrays are feature-major: feature f of sample n at buf[f*ld + n], with
 * ld >= ngp_pad(sample count) and a multiple of 16 (ngp_ld gives one), so that a
 * work-item's VW consecutive samples load as one aligned vector. Arrays named here:
 *   x01  3 x ld    points in the unit cube of the scene box
 *   enc  F*L x ld  hash-grid features (row F*l+f; F = 2 or 4 per level)
 *   cin  32 x ld   colour-net input: rows 0..15 the density net's outputs (row 0 =
 *                  log-density), rows 16..31 the SH encoding of the view direction
 *   rgb  3 x ld    colours after the sigmoid
 * Per-ray arrays are indexed by the ray's index in its RayBatch. */
#ifndef CLNERF_NGP_OPS_H
#define CLNERF_NGP_OPS_H

#include <stdint.h>
#include <stdio.h>

#include "devptr.h"

#define NGP_PAD 64
#define NGP_MAXL 32
#define NGP_HG_SPAN 256 /* rows per work-item of hash_fwd_blk (HG_SPAN) */
#define NGP_HID 64
#define NGP_GEO 16
#define NGP_CIN 32
#define NGP_HROWS (NGP_HID + 2) /* rows of a kept activation (hid, h1, h2): 64 values, 2 of ReLU mask bits */
#define NGP_K_END 0xffffffffu
#define NGP_WCHUNK 4096 /* samples per weight-gradient partial (the default of WCHUNK) */

// ---------------------------------------------------------------------------
// hash-grid geometry
typedef struct NgpGrid {
    int L, F, log2T, nmin, nmax; /* F: features per level (2 or 4) */
    uint32_t off[NGP_MAXL];   /* first entry of level l */
    uint32_t size[NGP_MAXL];  /* entries: min(next multiple of 8 of res^3, 2^log2T) */
    uint32_t res[NGP_MAXL];   /* ceil(scale) + 1 */
    uint32_t dense[NGP_MAXL]; /* res^3 <= size: direct indexing */
    float scale[NGP_MAXL];    /* nmin * b^l - 1, b = exp(ln(nmax/nmin) / (L-1)) */
    size_t n_entries;         /* total entries (F floats each) */
} NgpGrid;

/* 0, or CN_EINPUT naming the field (levels 1..32, features per level 2 or 4, log2T
 * 4..24, 2 <= nmin <= nmax). The table is n_entries x F floats. */
int ngp_grid_init(NgpGrid *g, int L, int F, int log2T, int nmin, int nmax);

// ---------------------------------------------------------------------------
// hyper-parameters (defaults: ngp_hyper_default; instant-ngp's where it has one)
enum { NGP_BWD_AUTO = 0, NGP_BWD_OWNER = 1, NGP_BWD_ATOMIC = 2 };

typedef struct NgpHyper {
    int levels, log2T, nmin, nmax; /* hash grid; nmax 0: 2048 * aabb_scale */
    int features;      /* hash grid: features per level (2 or 4; levels * features a multiple of 4) */
    int grid;          /* occupancy grid resolution (power of 2) */
    int steps;         /* marching steps along the box diagonal: dt = diag / steps */
    int max_samples;   /* samples per ray at most */
    int budget;        /* training samples per step: rays past it are left out */
    int round_budget;  /* density-only samples per marching round */
    int kmin, kmax;    /* steps per ray and round */
    int chunk_a;       /* rays per density-only marching chunk when training */
    int occ_every, occ_warmup; /* update interval; steps that sample every cell */
    int occ_div;       /* after the warm-up: ncell/occ_div uniform + as many occupied-cell picks */
    float occ_decay, occ_thresh;
    float t_thresh;    /* a ray stops when its transmittance falls below this */
    int bwd;           /* NGP_BWD_*: hash-grid backward */
    int vw;            /* samples per work-item in the MLPs: 0 = 16 on a CPU, 1 on a GPU */
    int profile;       /* 1: wait after each phase of a step and time it (ngp_profile) */
    int render_two_pass; /* renderer: 0 pass A keeps its samples for the network (default);
                          * 1 pass A, then a second march; 2 rounds through the whole network */
    int contract;      /* 1: unbounded scene (contraction outside the inner box; config 'unbounded') */
    float cone_angle;  /* steps max(dt, cone_angle * s); -1: 1/256 when contract, else 0 */
    float render_t_thresh; /* rendering: t_thresh for renders (0: t_thresh) */
    float render_rounds_lpr; /* rendering: with render_two_pass 0, rays render in rounds (2) when the
                              * training's live samples per ray are at least this (0: never) */
    float render_min_w; /* rendering: a ray's samples skip the colour net while their summed weight
                         * T alpha stays below this (0: none skip) */
    int render_samples; /* rendering: steps stretched by max(1, live samples per ray / this),
                         * the training's estimate (0: never) */
    int half_table;    /* 1: renders' hash forward reads a half-precision copy of the table
                        * (instant-ngp's grid is half precision; 4 features per level only);
                        * training reads the fp32 parameters */
} NgpHyper;

struct Model;
struct NerfConfig;
struct Scene;

/* Phase times of the last train_step (seconds; with NgpHyper.profile) and its sizes;
 * after a render (default renderer), its sample counts. */
enum { NGP_T_OCC, NGP_T_PASSA, NGP_T_MARCH, NGP_T_FWD, NGP_T_LOSS, NGP_T_BWD, NGP_T_WGRAD, NGP_T_HASHBWD,
       NGP_T_ADAM, NGP_NT };
typedef struct NgpProfile {
    double t[NGP_NT];
    long samples_a, samples_b; /* pass A (density only) and pass B (full) samples */
    long samples_live;         /* renders (default renderer): the live samples (pass B takes those of
                                * at least render_min_weight) */
    int rays;                  /* rays used (within the budget) */
    double render_stretch;     /* the last render's step / the trained step (>= 1) */
    int render_mode;           /* the last render's renderer (NgpHyper.render_two_pass's values) */
} NgpProfile;
extern const char *const ngp_phase_names[NGP_NT];
/* The profile of model m (an ngp model) after its last step. */
const NgpProfile *ngp_profile(const struct Model *m);

void ngp_hyper_default(NgpHyper *h);
/* The defaults with what cfg and s set: the scene contraction, cone_angle, the hash
 * grid's layout (n_levels x n_features_per_level) and the sample budget
 * (target_sample_batch_size when set); what ngp_model_create uses. */
void ngp_hyper_config(NgpHyper *h, const struct NerfConfig *cfg, const struct Scene *s);

/* The model with explicit hyper-parameters (ngp_model_create uses the defaults);
 * NULL with a recorded error (CN_EINPUT) when one is out of range. */
struct Model *ngp_model_create_ex(Clx *c, const struct NerfConfig *cfg, const struct Scene *s, const NgpHyper *h);
/* Whether the fast mode treats s as unbounded: cfg's 'unbounded' (auto: a COLMAP scene,
 * LLFF without NDC, or a transforms.json of images without alpha and without instant-ngp's
 * aabb_scale, whose box already holds the whole capture). */
int ngp_unbounded(const struct NerfConfig *cfg, const struct Scene *s);

// ---------------------------------------------------------------------------
// kernels and their scratch

/* Tile sizes of kernels/tinymlp.cl, per device type (AVX2: the weight gradient 8
 * wide, 3 x 4), overridden by $CLNERF_TINYMLP_OPTS, e.g. "-DWM=3 -DWK=4". */
typedef struct NgpTinyTune {
    int jb;            /* JB: outputs of a layer computed together (divides 16) */
    int ns;            /* NS: vectors of vw samples per work-item, one after another */
    int wvw, wm, wk;   /* WVW, WM, WK: weight gradient vector width (divides vw) and tile */
    int nt;            /* NT_STORE: non-temporal stores of the output rows (x86 only; 1) */
    int wc;            /* WCHUNK: samples per weight-gradient partial (NGP_WCHUNK; fixes the sums' order) */
    int bc;            /* BWD_CHUNK: samples per chunk of ngp_mlp_bwd (a multiple of WCHUNK; 0: all) */
} NgpTinyTune;

enum { NGP_FWD_ALL, NGP_FWD_LEVEL, NGP_FWD_BLOCK };

typedef struct NgpOps {
    Clx *c;
    NgpGrid g;
    int vw;                /* MLP vector width */
    NgpTinyTune tm;        /* tiny-MLP tile sizes ($CLNERF_TINYMLP_OPTS) */
    int bwd;               /* NGP_BWD_OWNER or NGP_BWD_ATOMIC (resolved) */
    int fwd_lv;            /* hash forward: NGP_FWD_ALL (hash_fwd), NGP_FWD_LEVEL (hash_fwd_lv) or
                            * NGP_FWD_BLOCK (hash_fwd_blk: the CPU default) */
    cl_mem lvl, lscale;    /* L x uint4, L floats */
    cl_mem fx;             /* atomic mode: F*n_entries int64 accumulators */
    cl_mem gmap;           /* owner mode: a byte per line of 16 floats of the table's gradient, set by
                            * the backward where it added, cleared by ngp_adam (use_map) */
    cl_mem dummy;          /* stands in for unused buffer arguments */
    cl_mem scan_b;         /* scan block sums */
    size_t scan_b_cap;
    cl_mem part;           /* weight-gradient partials */
    size_t part_cap;
    cl_mem bs[4];          /* ngp_mlp_bwd's scratch rows: dh1, dh2 (64), dgeo (16), dhid (64) x bs_ld */
    size_t bs_cap[4];
    cl_kernel hash_fwd, hash_fwd_lv, hash_fwd_blk, hash_fwd_h, hash_fwd_lv_h, hash_fwd_blk_h, table_to_half;
    cl_kernel hash_bwd_level, hash_bwd_atomic, hash_fx_flush, sh_fwd, bench_gather;
    cl_kernel dens_fwd, dens_sigma, dens_geo, dens_bwd, col_fwd, col_bwd, wgrad, wsum;
    cl_kernel scan_blocks, scan_top, scan_final, compact, march, absorb, compact_slots, gather_live, live_index, fill_u32;
    cl_kernel occ_points, occ_splat, occ_ema, fsum_blocks, fsum_top, occ_bits, occ_list;
    cl_kernel comp_train, comp_render, comp_weighted, comp_round, render_finish, adam, adam_lines;
    cl_kernel rand_bg;
    char hopt[96], hopt_half[112], mopt[256]; /* build options of hashgrid.cl (fp32, half table) and tinymlp.cl */
} NgpOps;

/* Sets up the kernels for the grid g (each is built at its first use); bwd as
 * NgpHyper.bwd, vw as NgpHyper.vw.
 * Returns 0, or CN_EINPUT (atomic backward asked for without int64 atomics). */
int ngp_ops_init(NgpOps *o, Clx *c, const NgpGrid *g, int bwd, int vw);
void ngp_ops_free(NgpOps *o);
/* m[first .. first+n) = v as uint32 (a kernel: Oclgrind mistracks clEnqueueFillBuffer);
 * ngp_zalloc: a zero-filled buffer. */
void ngp_fill_u32(NgpOps *o, cl_mem m, size_t first, size_t n, uint32_t v);
cl_mem ngp_zalloc(NgpOps *o, size_t bytes);
/* Whether the device has cl_khr_int64_base_atomics. */
int ngp_has_int64_atomics(Clx *c);
static inline size_t ngp_pad(size_t n) { return (n + NGP_PAD - 1) / NGP_PAD * NGP_PAD; }
/* A leading dimension for n samples: padded, plus 16 so that consecutive rows do not
 * fall into the same cache sets (a power-of-two stride thrashes L1 and L2). */
static inline size_t ngp_ld(size_t n) { return ngp_pad(n) + 16; }

// ---------------------------------------------------------------------------
// encodings
/* enc (F*L x ld) = hash grid of x01 for n < N (table: n_entries x F floats). */
void ngp_hash_fwd(NgpOps *o, int N, int ld, cl_mem x01, DevPtr table, cl_mem enc);
/* The same for rows base..base+N-1 (base + pad(N) <= ld). */
void ngp_hash_fwd_at(NgpOps *o, int base, int N, int ld, cl_mem x01, DevPtr table, cl_mem enc);
/* th (n_entries x F halves) = table rounded to nearest even. */
void ngp_table_to_half(NgpOps *o, DevPtr table, cl_mem th);
/* ngp_hash_fwd(_at) reading such a half copy th (kernels/hashgrid.cl HG_HALF: the same
 * forms, the same arithmetic on the rounded entries). */
void ngp_hash_fwd_half(NgpOps *o, int N, int ld, cl_mem x01, cl_mem th, cl_mem enc);
void ngp_hash_fwd_half_at(NgpOps *o, int base, int N, int ld, cl_mem x01, cl_mem th, cl_mem enc);
/* Either of them (half: table holds halves) for the points at rows base..base+N-1 of
 * x01 (ld) into rows ebase..ebase+N-1 of enc (eld; ebase a multiple of 16, ebase +
 * pad(N) <= eld): a render's pass A encodes a round into a scratch of its own. */
void ngp_hash_fwd_into(NgpOps *o, int base, int N, int ld, cl_mem x01, DevPtr table, int half, cl_mem enc, int ebase,
                       int eld);
/* gtable += d enc / d table applied to denc (F*L x ld), for n < N. */
void ngp_hash_bwd(NgpOps *o, int N, int ld, cl_mem x01, cl_mem denc, DevPtr gtable);
/* out rows row0..row0+15 = SH(vd[ray]), ray = ray_id[n] (ray_id NULL: ray_base + n). */
void ngp_sh_fwd(NgpOps *o, int N, int ld, cl_mem ray_id, int ray_base, cl_mem vd, cl_mem out, int row0);

// ---------------------------------------------------------------------------
// MLPs (weights in P at float offsets; hid/h1/h2 NULL: not kept, else NGP_HROWS x ld:
// rows 0..63 the ReLU outputs, rows 64 and 65 their masks as bits, which the backward reads)
typedef struct NgpNet {
    size_t d0, d1;     /* density net: 64 x F*L, 16 x 64 */
    size_t c0, c1, c2; /* colour net: 64 x 32, 64 x 64, 3 x 64 */
} NgpNet;
void ngp_dens_fwd(NgpOps *o, int N, int ld, cl_mem enc, cl_mem P, const NgpNet *w, cl_mem hid, cl_mem out);
/* out (1 x ld) = the log-density row of ngp_dens_fwd alone. */
void ngp_dens_sigma(NgpOps *o, int N, int ld, cl_mem enc, cl_mem P, const NgpNet *w, cl_mem out);
/* The same for rows base..base+N-1 (base a multiple of 16). */
void ngp_dens_sigma_at(NgpOps *o, int base, int N, int ld, cl_mem enc, cl_mem P, const NgpNet *w, cl_mem out);
/* out (16 x ld) = all of ngp_dens_fwd's output rows (no activations kept) for rows
 * base..base+N-1 (base a multiple of 16). */
void ngp_dens_geo_at(NgpOps *o, int base, int N, int ld, cl_mem enc, cl_mem P, const NgpNet *w, cl_mem out);
/* The same from the features at rows eb..eb+N-1 of enc (DIN x eld; eb a multiple of 16). */
void ngp_dens_geo_from(NgpOps *o, int base, int N, int ld, cl_mem enc, int eb, int eld, cl_mem P, const NgpNet *w,
                       cl_mem out);
void ngp_dens_bwd(NgpOps *o, int N, int ld, cl_mem dout, cl_mem hid, cl_mem P, const NgpNet *w, cl_mem dhid,
                  cl_mem denc);
void ngp_col_fwd(NgpOps *o, int N, int ld, cl_mem cin, cl_mem P, const NgpNet *w, cl_mem h1, cl_mem h2,
                 cl_mem rgb);
/* dgeo (16 x ld) = d/d cin[0..16) given dlogit (3 x ld) and dsig (ld, added to row 0). */
void ngp_col_bwd(NgpOps *o, int N, int ld, cl_mem dlogit, cl_mem dsig, cl_mem h1, cl_mem h2, cl_mem P,
                 const NgpNet *w, cl_mem dh1, cl_mem dh2, cl_mem dgeo);
/* grad (M x K) += A^T B over n < N: A rows 0..M-1, B rows 0..K-1 (leading dim ld),
 * as fixed chunks of WCHUNK samples summed in order (samples >= N of A count as 0). */
void ngp_wgrad(NgpOps *o, int N, int ld, int M, int K, cl_mem A, cl_mem B, DevPtr grad);
/* The whole backward of both nets (what ngp_col_bwd, ngp_dens_bwd and the five
 * ngp_wgrad give, bit for bit): denc (F*L x ld) = d/d enc, and the weight gradients
 * added to grads at w's offsets, from dlogit, dsig and the forward's enc, hid, cin,
 * h1, h2. Runs over chunks of BWD_CHUNK samples (a CPU: 4096, so that a chunk's
 * gradients stay in the caches from the data kernels to the weight gradients; a GPU:
 * all at once); the intermediate gradients are scratch of NgpOps. */
void ngp_mlp_bwd(NgpOps *o, int N, int ld, cl_mem dlogit, cl_mem dsig, cl_mem enc, cl_mem hid, cl_mem cin, cl_mem h1,
                 cl_mem h2, cl_mem P, const NgpNet *w, cl_mem denc, cl_mem grads);

// ---------------------------------------------------------------------------
// prefix sums and compaction
/* out[0..n] = exclusive prefix sum of in[0..n), out[n] = total. */
void ngp_scan(NgpOps *o, int n, cl_mem in, cl_mem out);
/* Reads back out[n] after ngp_scan (waits). */
uint32_t ngp_scan_total(NgpOps *o, int n, cl_mem out);
/* out[offs[i]] = in[i] where flag[i]. */
void ngp_compact(NgpOps *o, int n, cl_mem flag, cl_mem offs, cl_mem in, cl_mem out);

// ---------------------------------------------------------------------------
// marching
/* The step length of a sample at distance s: max(dt, cone*s) (kernels/occgrid.cl). */
typedef struct NgpStep {
    float dt;                 /* the uniform step */
    float cone;               /* ln(1 + cone_angle); 0: every step dt */
} NgpStep;

typedef struct NgpMarch {
    cl_mem o, d, near, far;   /* the batch's rays */
    float bmin[3], bmax[3];   /* scene box (contract: the inner region) */
    int G;                    /* grid resolution */
    cl_mem bits;              /* occupancy bitfield */
    NgpStep st;
    int contract;             /* 1: unbounded (scene contraction outside the box) */
    float far_min;            /* contract: rays go at least this far (distance) */
    uint32_t seed, stream;
    int jitter;               /* 1: U[0,1) per ray, 0: 0.5 */
} NgpMarch;
/* The march kernel (kernels/occgrid.cl): rays alive[i] (NULL: ray_base + i) from
 * kpos (NULL: 0) below kstop (NULL: none), at most maxemit samples each.
 * write 0: cnt[i] = count. write 1: samples at cnt[i] (offsets) into samp_ray, samp_k,
 * samp_s, x01 (ld), kpos updated. write 2: the same at slots i*maxemit + e, cnt[i] =
 * count, unused slots filled with valid points. */
void ngp_march(NgpOps *o, const NgpMarch *mp, int n, cl_mem alive, int ray_base, cl_mem kpos, cl_mem kstop,
               int maxemit, int write, cl_mem cnt, cl_mem samp_ray, cl_mem samp_k, cl_mem samp_s, cl_mem x01,
               int ld);
/* The same with the slots (write 2) starting at row slot_base. */
void ngp_march_at(NgpOps *o, const NgpMarch *mp, int n, cl_mem alive, int ray_base, cl_mem kpos, cl_mem kstop,
                  int maxemit, int write, int slot_base, cl_mem cnt, cl_mem samp_ray, cl_mem samp_k, cl_mem samp_s,
                  cl_mem x01, int ld);
/* Ray alive[i] absorbs its round samples [offs[i], offs[i+1]) (slot > 0: the
 * slots [i*slot, i*slot + offs[i]), offs holding counts) into T, live and kstop. */
void ngp_absorb(NgpOps *o, int n, cl_mem alive, cl_mem offs, int slot, cl_mem samp_k, cl_mem samp_s, cl_mem raw,
                NgpStep st, float thresh, int cap, cl_mem kpos, cl_mem T, cl_mem live, cl_mem kstop, cl_mem flag);
/* The slot form at row slot_base, writing samp_j (the index in its ray of each slot's
 * sample when taken, else NGP_K_END) unless samp_j is NULL. */
void ngp_absorb_at(NgpOps *o, int n, cl_mem alive, cl_mem offs, int slot, int slot_base, cl_mem samp_k,
                   cl_mem samp_s, cl_mem raw, cl_mem samp_j, NgpStep st, float thresh, int cap, cl_mem kpos, cl_mem T,
                   cl_mem live, cl_mem kstop, cl_mem flag);
/* Renders' weights (march_absorb's min_w > 0, with samp_j): every taken sample's weight
 * w = T (1 - exp(-sigma dt)) adds to acc_a[r] and w s to acc_d[r]; it is skipped (samp_j
 * = K_END: not coloured) while the ray's skipped weight acc_s[r] + w stays below min_w,
 * else coloured: samp_j = ncol[r]++ and w_out[q] = w. */
typedef struct NgpAbsorbW {
    float min_w; /* 0: off (samp_j = the index among the taken samples) */
    cl_mem ncol, acc_a, acc_d, acc_s, w_out;
} NgpAbsorbW;
void ngp_absorb_w(NgpOps *o, int n, cl_mem alive, cl_mem offs, int slot, int slot_base, cl_mem samp_k,
                  cl_mem samp_s, cl_mem raw, cl_mem samp_j, NgpStep st, float thresh, int cap, cl_mem kpos, cl_mem T,
                  cl_mem live, cl_mem kstop, cl_mem flag, const NgpAbsorbW *aw);
/* Rows q < n with samp_j[q] != K_END and ray_base <= ray_in[q] < ray_base + nrays go to
 * offs[ray - ray_base] + samp_j[q]: ray, s, x01 and nenc rows of enc_in (the F*L encoding
 * rows, or the density net's 16 outputs). */
void ngp_gather_live(NgpOps *o, int n, int ray_base, int nrays, cl_mem samp_j, cl_mem ray_in, cl_mem s_in, cl_mem x_in,
                     int nenc, cl_mem enc_in, int ld_in, cl_mem offs, cl_mem ray_out, cl_mem s_out, cl_mem x_out,
                     cl_mem enc_out, int ld_out);
/* Renders: idx[offs[ray - ray_base] + samp_j[q]] = q for ngp_gather_live's rows (where the
 * kept samples are in the store, instead of copies of them). */
void ngp_live_index(NgpOps *o, int n, int ray_base, int nrays, cl_mem samp_j, cl_mem ray_in, cl_mem offs, cl_mem idx);
/* Slot j < cnt[i] of ray i (of n, slot slots each) to offs[i] + j. */
void ngp_compact_slots(NgpOps *o, int n, int slot, cl_mem cnt, cl_mem offs, cl_mem ray_in, cl_mem k_in, cl_mem s_in,
                       cl_mem x_in, int ld_in, cl_mem ray_out, cl_mem k_out, cl_mem s_out, cl_mem x_out, int ld_out);
/* The same to rows out_base + offs[i] + j. */
void ngp_compact_slots_at(NgpOps *o, int n, int slot, cl_mem cnt, cl_mem offs, cl_mem ray_in, cl_mem k_in,
                          cl_mem s_in, cl_mem x_in, int ld_in, int out_base, cl_mem ray_out, cl_mem k_out,
                          cl_mem s_out, cl_mem x_out, int ld_out);

// ---------------------------------------------------------------------------
// occupancy grid
void ngp_occ_points(NgpOps *o, int n, int mode, uint32_t base, uint32_t seed, uint32_t stream, int G, cl_mem list,
                    cl_mem nocc, cl_mem cell, cl_mem x01, int ld);
void ngp_occ_splat(NgpOps *o, int n, cl_mem cell, cl_mem raw, float dt, cl_mem tmp);
void ngp_occ_ema(NgpOps *o, int ncell, cl_mem occ, cl_mem tmp, float decay);
/* sum[0] = sum of in[0..n) in a fixed order (bsum: ceil(n/256) floats scratch). */
void ngp_fsum(NgpOps *o, int n, cl_mem in, cl_mem bsum, cl_mem sum);
/* bits (and per-word counts) from occ > min(thresh, sum[0]/ncell); all set when sum[0] == 0. */
void ngp_occ_bits(NgpOps *o, int ncell, cl_mem occ, cl_mem sum, float thresh, cl_mem bits, cl_mem wcnt);
void ngp_occ_list(NgpOps *o, int nwords, cl_mem bits, cl_mem woffs, cl_mem list);

// ---------------------------------------------------------------------------
// rendering, loss, Adam
/* Ray r's background colour bg[bg_stride * r + k] (bg_stride 0: one colour, 3: per ray). */
void ngp_composite_train(NgpOps *o, int R, cl_mem offs, int ld, cl_mem raw, cl_mem rgb, cl_mem samp_s, NgpStep st,
                         cl_mem target, cl_mem bg, int bg_stride, float scale, cl_mem dlogit, cl_mem dsig,
                         cl_mem ray_err);
/* random_bkgd: per ray a uniform colour bg (R x 3) from (seed, stream), and out = target
 * (composited over bgc by alpha) composited over bg instead: target + (1 - alpha)(bg - bgc). */
void ngp_random_bg(NgpOps *o, int R, uint32_t seed, uint32_t stream, cl_mem alpha, cl_mem target, const float bgc[3],
                   cl_mem bg, cl_mem out);
/* Rays ray_base + r (r < R) from their coloured samples [offs[r], offs[r+1]) (weights w,
 * colours rgb) and the sums over all their samples (acc_a, acc_d; T the light left): the
 * colour sum w c scaled by acc_a / sum w, plus T bg; depth acc_d / |d|, acc, disp. */
void ngp_composite_weighted(NgpOps *o, int R, int ray_base, cl_mem offs, int ld, cl_mem w, cl_mem rgb, cl_mem T,
                            cl_mem acc_a, cl_mem acc_d, cl_mem d, const float bg[3], cl_mem rgb_out, cl_mem depth,
                            cl_mem acc, cl_mem disp);
/* The same with sample q of [offs[r], offs[r+1]) at row idx[q] of w and rgb (idx NULL: at q). */
void ngp_composite_weighted_idx(NgpOps *o, int R, int ray_base, cl_mem offs, int ld, cl_mem w, cl_mem rgb, cl_mem T,
                                cl_mem acc_a, cl_mem acc_d, cl_mem d, const float bg[3], cl_mem rgb_out, cl_mem depth,
                                cl_mem acc, cl_mem disp, cl_mem idx);
void ngp_composite_render(NgpOps *o, int R, int ray_base, cl_mem offs, int ld, cl_mem raw, cl_mem rgb,
                          cl_mem samp_s, NgpStep st, cl_mem d, const float bg[3], cl_mem rgb_out, cl_mem depth,
                          cl_mem acc, cl_mem disp);
/* One rendering round (kernels/ngp_render.cl composite_round): rays alive[i] add
 * their round samples to the accumulators (acc_rgb 3 per ray, acc_d, acc_a) while
 * T >= thresh and live < cap; flag[i] = 1 for rays still marching. */
void ngp_composite_round(NgpOps *o, int n, cl_mem alive, cl_mem offs, int ld, cl_mem raw, cl_mem rgb,
                         cl_mem samp_s, NgpStep st, cl_mem d, float thresh, int cap, cl_mem kpos, cl_mem T,
                         cl_mem live, cl_mem acc_rgb, cl_mem acc_d, cl_mem acc_a, cl_mem flag);
/* Rays ray_base.. ray_base+R-1: outputs from the accumulators with the background. */
void ngp_render_finish(NgpOps *o, int R, int ray_base, cl_mem T, cl_mem acc_rgb, cl_mem acc_d, cl_mem acc_a,
                       const float bg[3], cl_mem rgb_out, cl_mem depth, cl_mem acc, cl_mem disp);
/* Adam over n parameters (t >= 1; zeroes g); the first nsparse (the hash table) are
 * skipped, moments included, where their gradient is exactly 0. The table's part goes
 * by lines of 16 floats; with gmap (a byte per line, nsparse / 16 of them: the owner
 * backward's marks, cleared here) only the marked lines are read: then every line
 * with a non-zero gradient must be marked. gmap NULL: every line. */
void ngp_adam(NgpOps *o, size_t n, size_t nsparse, cl_mem p, cl_mem g, cl_mem m, cl_mem v, float lr, float b1,
              float b2, float eps, int t, cl_mem gmap);

/* bench: out[i] = the sum of m entries (F floats each, the grid's F) of table (mask + 1
 * of them, a power of two) at scattered indices (kernels/hashgrid.cl bench_gather), i < n. */
void ngp_bench_gather(NgpOps *o, int n, int m, uint32_t mask, cl_mem table, cl_mem out);

// ---------------------------------------------------------------------------
// bench rows (for `clnerf bench`): throughput of each stage and of whole steps
typedef struct NgpBenchRow {
    char name[48];
    double value;      /* in unit: a rate (per second, scaled by scale) or, with is_time, seconds x scale */
    char unit[16];
    char note[96];
    double scale;      /* value = items/s / scale (Msample/s: 1e6), or s * scale (ms: 1e3) */
    double bytes, flops; /* streamed bytes and model FLOPs per item (0: not that kind of limit) */
    double gathers;    /* random 8-byte table reads per item: compared with the gather limit */
    int is_time;
    int gather_limit;  /* 1: this row is the random-gather limit of the whole table (Mgather/s) */
} NgpBenchRow;
/* Fills up to max rows on the device c (quick: smaller sizes, about 10 s on this
 * 2-core CPU; else about 60 s); returns the row count, or -1 with a recorded error.
 * The caller turns bytes / flops per item into limits (copy bandwidth, sgemm peak). */
int ngp_bench_rows(Clx *c, int quick, NgpBenchRow *rows, int max);

#endif
