/* eval.c - see eval.h: checks the prediction directory against the split, scores every
 * view (metrics.c, lpips.c), depth errors on the host, the table, JSON, CSV, and the runs. */
#define _POSIX_C_SOURCE 200809L
#include "eval.h"

#include "../train/checkpoint.h"
#include "../train/train.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "../img/image.h"
#include "../mpi/par.h"
#include "../util/util.h"
#include "lpips.h"
#include "metrics.h"

void eval_opts_default(EvalOpts *o) {
    memset(o, 0, sizeof *o);
    o->every = 1;
    snprintf(o->lpips_net, sizeof o->lpips_net, "vgg");
}

void eval_result_free(EvalResult *r) {
    free(r->img);
    memset(r, 0, sizeof *r);
}

// --- inputs ------------------------------------------------------------------------------

static float q8(float v) {
    v = v < 0.0f ? 0.0f : v > 1.0f ? 1.0f : v;
    return roundf(v * 255.0f) / 255.0f;
}

static void stem_of(const char *name, char *stem, size_t n) {
    snprintf(stem, n, "%s", name);
    char *dot = strrchr(stem, '.');
    if (dot && dot != stem) *dot = 0;
}

static const char *depth_path(char *buf, size_t n, const char *dir, const char *name) {
    char stem[160], file[200];
    stem_of(name, stem, sizeof stem);
    snprintf(file, sizeof file, "%s_depth.exr", stem);
    return cn_path_join(buf, n, dir, file);
}

/* Everything checked before any scoring: each view has an image of the right size. */
static int check_inputs(const Scene *s, const int *idx, int n, const char *pred, const char *split) {
    char path[2048];
    int missing = 0;
    const char *first = NULL;
    for (int v = 0; v < n; v++) {
        const Camera *cm = &s->cams[idx[v]];
        if (!cn_file_exists(cn_path_join(path, sizeof path, pred, cm->name))) {
            if (!missing) first = cm->name;
            missing++;
        }
    }
    if (missing)
        return cn_err(CN_EINPUT, "%s: %d of the %d %s views have no image (first missing: %s)", pred, missing, n, split, first);
    for (int v = 0; v < n; v++) {
        const Camera *cm = &s->cams[idx[v]];
        int w, h, c, rc;
        cn_path_join(path, sizeof path, pred, cm->name);
        if ((rc = img_probe(path, &w, &h, &c)) != 0) return rc;
        if (w != cm->w || h != cm->h)
            return cn_err(CN_EINPUT, "%s: %dx%d, but the ground truth %s is %dx%d (render at the scene's --downscale)", path, w,
                          h, cm->file, cm->w, cm->h);
        if (c < 3) return cn_err(CN_EINPUT, "%s: %d channel(s); expected an RGB or RGBA image", path, c);
        if (!cm->rgb) return cn_err(CN_ERUNTIME, "%s: the ground-truth pixels of %s are not loaded", s->dir, cm->name);
        if (cm->depth && cn_file_exists(depth_path(path, sizeof path, pred, cm->name))) {
            if ((rc = img_probe(path, &w, &h, &c)) != 0) return rc;
            if (w != cm->w || h != cm->h)
                return cn_err(CN_EINPUT, "%s: %dx%d, but the ground truth %s is %dx%d", path, w, h, cm->file, cm->w, cm->h);
        }
    }
    return 0;
}

/* Resolves and loads the LPIPS weights; r->lpips_skipped says why not where they are not used.
 * An explicitly named or found file that is not usable is an input error. */
static int lpips_setup(const EvalOpts *o, int min_w, int min_h, LpipsWeights *lw, int *have, EvalResult *r) {
    *have = 0;
    snprintf(r->lpips_net, sizeof r->lpips_net, "%s", o->lpips_net);
    if (!strcmp(o->lpips_net, "none")) {
        snprintf(r->lpips_skipped, sizeof r->lpips_skipped, "--lpips-net none");
        return 0;
    }
    int net = lpips_net_parse(o->lpips_net);
    if (net < 0) return cn_err(CN_EINPUT, "--lpips-net: '%s' is not vgg, alex or none", o->lpips_net);
    char buf[1024];
    const char *path = o->lpips_weights[0] ? o->lpips_weights : NULL;
    if (path && !cn_file_exists(path)) return cn_err(CN_EINPUT, "%s: --lpips-weights: file not found", path);
    if (!path) path = lpips_find_weights(net, buf, sizeof buf, r->lpips_skipped, sizeof r->lpips_skipped);
    if (!path) return 0;
    int rc = lpips_weights_load(lw, path, o->lpips_weights[0] && !o->lpips_net_given ? -1 : net);
    if (rc) return rc;
    snprintf(r->lpips_net, sizeof r->lpips_net, "%s", lpips_net_name(lw->net));
    snprintf(r->lpips_weights, sizeof r->lpips_weights, "%s", path);
    int ms = lpips_min_side(lw->net);
    if (min_w < ms || min_h < ms) {
        snprintf(r->lpips_skipped, sizeof r->lpips_skipped, "the images are %dx%d: LPIPS %s needs at least %dx%d", min_w, min_h,
                 lpips_net_name(lw->net), ms, ms);
        lpips_weights_free(lw);
        return 0;
    }
    *have = 1;
    return 0;
}

// --- one view -----------------------------------------------------------------------------

/* The prediction as 8-bit RGB (RGBA composited onto the background). */
static void pred_rgb(const Image *im, int white, float *out) {
    size_t n = (size_t)im->w * im->h;
    float bg = white ? 1.0f : 0.0f;
    for (size_t i = 0; i < n; i++) {
        const float *p = im->px + i * im->c;
        float a = im->c == 4 ? p[3] : 1.0f;
        for (int c = 0; c < 3; c++) out[i * 3 + c] = q8(im->c == 4 ? p[c] * a + bg * (1.0f - a) : p[c]);
    }
}

/* RMSE and mean |p - g| / g over the pixels where both are finite and g > 0. */
static void depth_errors(const float *pred, int pc, const float *gt, size_t n, double *rmse, double *absrel) {
    double se = 0, ar = 0;
    size_t nv = 0;
    for (size_t i = 0; i < n; i++) {
        double p = pred[i * pc], g = gt[i];
        if (!isfinite(p) || !isfinite(g) || g <= 0) continue;
        se += (p - g) * (p - g);
        ar += fabs(p - g) / g;
        nv++;
    }
    *rmse = nv ? sqrt(se / nv) : NAN;
    *absrel = nv ? ar / nv : NAN;
}

static int score_view(Metrics *m, Lpips *lp, const Scene *s, const Camera *cm, const char *pred, float *a, float *b,
                      EvalImage *e) {
    char path[2048];
    Image im;
    int rc = img_read(cn_path_join(path, sizeof path, pred, cm->name), &im);
    if (rc) return rc;
    if (im.w != cm->w || im.h != cm->h || im.c < 3) {
        img_free(&im);
        return cn_err(CN_EINPUT, "%s: changed while being scored", path);
    }
    pred_rgb(&im, s->white_bkgd, a);
    img_free(&im);
    size_t n = (size_t)cm->w * cm->h;
    for (size_t i = 0; i < n * 3; i++) b[i] = q8(cm->rgb[i]);
    snprintf(e->name, sizeof e->name, "%s", cm->name);
    ImageScores sc;
    if ((rc = metrics_image(m, a, b, cm->w, cm->h, 3, &sc)) != 0) return rc;
    e->psnr = sc.psnr;
    e->ssim = sc.ssim;
    e->lpips = NAN;
    if (lp && (rc = lpips_distance(lp, a, b, cm->w, cm->h, &e->lpips, NULL)) != 0) return rc;
    e->depth_rmse = e->depth_absrel = NAN;
    if (cm->depth && cn_file_exists(depth_path(path, sizeof path, pred, cm->name))) {
        if ((rc = img_read(path, &im)) != 0) return rc;
        depth_errors(im.px, im.c, cm->depth, n, &e->depth_rmse, &e->depth_absrel);
        img_free(&im);
    }
    return 0;
}

static const char *fmt_num(char *buf, size_t n, const char *f, double v) {
    if (isnan(v)) snprintf(buf, n, "-");
    else snprintf(buf, n, f, v);
    return buf;
}

// --- the directory --------------------------------------------------------------------------

static void means(EvalResult *r) {
    double p = 0, s = 0, l = 0, dr = 0, da = 0;
    int nd = 0;
    for (int i = 0; i < r->n; i++) {
        p += r->img[i].psnr;
        s += r->img[i].ssim;
        l += r->img[i].lpips;
        if (!isnan(r->img[i].depth_rmse)) { dr += r->img[i].depth_rmse; da += r->img[i].depth_absrel; nd++; }
    }
    r->mean_psnr = p / r->n;
    r->mean_ssim = s / r->n;
    r->mean_lpips = r->lpips_skipped[0] ? NAN : l / r->n;
    r->n_depth = nd;
    r->mean_depth_rmse = nd ? dr / nd : NAN;
    r->mean_depth_absrel = nd ? da / nd : NAN;
}

int eval_score_dir(Clx *c, const Scene *s, int split, const char *pred_dir, const EvalOpts *o, EvalResult *r) {
    memset(r, 0, sizeof *r);
    double t0 = cn_now();
    if (split < 0 || split >= NSPLIT) return cn_err(CN_EINPUT, "eval: split %d does not exist", split);
    if (o->every < 1) return cn_err(CN_EINPUT, "--every: %d (must be at least 1)", o->every);
    snprintf(r->split, sizeof r->split, "%s", split_names[split]);
    snprintf(r->pred_dir, sizeof r->pred_dir, "%s", pred_dir);
    snprintf(r->gt_dir, sizeof r->gt_dir, "%s", s->dir);
    r->every = o->every;
    if (!cn_is_dir(pred_dir)) return cn_err(CN_EINPUT, "%s: --pred: not a directory", pred_dir);
    int *idx = cn_malloc((size_t)(s->ncam + 1) * sizeof *idx);
    int n = scene_pick(s, split, o->every, 0, idx), rc = 0, have = 0, maxpx = 0, min_w = 1 << 30, min_h = 1 << 30;
    LpipsWeights lw = {0};
    if (n == 0) {
        free(idx);
        return cn_err(CN_EINPUT, "%s: the scene has no %s views", s->dir, r->split);
    }
    /* views rendered from poses alone have no ground truth to score against */
    int nogt = 0;
    const char *first = "";
    for (int v = 0; v < n; v++)
        if (s->cams[idx[v]].no_image && !nogt++) first = s->cams[idx[v]].file;
    if (nogt && !o->partial) {
        rc = cn_err(CN_EINPUT, "%s: %d of the %d %s views have no ground-truth image (first: %s); score the others with --partial",
                    s->dir, nogt, n, r->split, first);
        goto out;
    }
    if (nogt) {
        int m = 0;
        for (int v = 0; v < n; v++)
            if (!s->cams[idx[v]].no_image) idx[m++] = idx[v];
        if (m == 0) {
            rc = cn_err(CN_EINPUT, "%s: none of the %d %s views has a ground-truth image (first absent: %s)", s->dir, n,
                        r->split, first);
            goto out;
        }
        if (o->progress && (!o->shared || par_rank() == 0))
            fprintf(stderr, "eval: scoring %d of the %d %s views (--partial: %d have no ground truth)\n", m, n, r->split, nogt);
        n = m;
        r->n_no_gt = nogt;
    }
    if ((rc = check_inputs(s, idx, n, pred_dir, r->split)) != 0) goto out;
    for (int v = 0; v < n; v++) {
        const Camera *cm = &s->cams[idx[v]];
        if (cm->w * cm->h > maxpx) maxpx = cm->w * cm->h;
        if (cm->w < min_w) min_w = cm->w;
        if (cm->h < min_h) min_h = cm->h;
    }
    if (min_w < SSIM_WIN || min_h < SSIM_WIN) {
        rc = cn_err(CN_EINPUT, "%s: the %s views are %dx%d: SSIM needs at least %dx%d", s->dir, r->split, min_w, min_h, SSIM_WIN, SSIM_WIN);
        goto out;
    }
    if ((rc = lpips_setup(o, min_w, min_h, &lw, &have, r)) != 0) goto out;
    r->img = cn_calloc((size_t)n, sizeof *r->img);
    Metrics m;
    Lpips lp;
    metrics_init(&m, c);
    if (have) lpips_init(&lp, c, &lw);
    float *a = cn_malloc((size_t)maxpx * 3 * sizeof *a), *b = cn_malloc((size_t)maxpx * 3 * sizeof *b);
    /* under mpirun (o->shared) this rank's contiguous share of the views, then every rank's scores */
    long lo = 0, hi = n;
    if (o->shared && par_size() > 1) par_share(n, par_rank(), par_size(), &lo, &hi);
    for (int v = (int)lo; v < hi && !rc; v++) {
        double tv = cn_now();
        rc = score_view(&m, have ? &lp : NULL, s, &s->cams[idx[v]], pred_dir, a, b, &r->img[v]);
        if (!rc) r->n = v + 1;
        if (!rc && o->progress) {
            char lb[32];
            fprintf(stderr, "eval: %d/%d %s  PSNR %.3f  SSIM %.4f  LPIPS %s  (%.2f s)\n", v + 1, n, r->img[v].name,
                    r->img[v].psnr, r->img[v].ssim, fmt_num(lb, sizeof lb, "%.4f", r->img[v].lpips), cn_now() - tv);
        }
    }
    free(a);
    free(b);
    if (have) lpips_free(&lp);
    metrics_free(&m);
    if (!rc && o->shared && par_size() > 1) { /* a rank that failed has ended the job (main: par_abort) */
        rc = par_gather_shares(r->img, sizeof *r->img, n, "the gathering of the eval scores");
        if (!rc) r->n = n;
    }
    if (!rc) means(r);
out:
    lpips_weights_free(&lw);
    free(idx);
    r->seconds = cn_now() - t0;
    return rc;
}

// --- output -----------------------------------------------------------------------------------

void eval_print(FILE *f, const EvalResult *r) {
    int depth = r->n_depth > 0, wname = 8;
    for (int i = 0; i < r->n; i++)
        if ((int)strlen(r->img[i].name) > wname) wname = (int)strlen(r->img[i].name);
    char lh[32];
    if (strcmp(r->lpips_net, "none")) snprintf(lh, sizeof lh, "LPIPS(%s)", r->lpips_net);
    else snprintf(lh, sizeof lh, "LPIPS");
    fprintf(f, "%-*s %10s %8s %11s", wname, "view", "PSNR", "SSIM", lh);
    if (depth) fprintf(f, " %11s %9s", "depth RMSE", "AbsRel");
    fprintf(f, "\n");
    char b1[32], b2[32], b3[32], b4[32], b5[32];
    for (int i = 0; i <= r->n; i++) {
        const EvalImage *e = i < r->n ? &r->img[i] : NULL;
        fprintf(f, "%-*s %10s %8s %11s", wname, e ? e->name : "mean", fmt_num(b1, 32, "%.3f", e ? e->psnr : r->mean_psnr),
                fmt_num(b2, 32, "%.4f", e ? e->ssim : r->mean_ssim), fmt_num(b3, 32, "%.4f", e ? e->lpips : r->mean_lpips));
        if (depth)
            fprintf(f, " %11s %9s", fmt_num(b4, 32, "%.4f", e ? e->depth_rmse : r->mean_depth_rmse),
                    fmt_num(b5, 32, "%.4f", e ? e->depth_absrel : r->mean_depth_absrel));
        fprintf(f, "\n");
    }
    fprintf(f, "%d %s views of %s scored against %s in %.1f s", r->n, r->split, r->pred_dir, r->gt_dir, r->seconds);
    if (r->every > 1) fprintf(f, " (every %d)", r->every);
    if (r->n_no_gt) fprintf(f, "; %d views without ground truth left out (--partial)", r->n_no_gt);
    fprintf(f, "\n");
    if (r->lpips_skipped[0]) fprintf(f, "LPIPS skipped: %s\n", r->lpips_skipped);
    else fprintf(f, "LPIPS %s weights: %s\n", r->lpips_net, r->lpips_weights);
    if (depth) fprintf(f, "depth scored on %d of the %d views (those with <view>_depth.exr and ground-truth depth)\n", r->n_depth, r->n);
}

/* Sets key to v, or null where v is not a number; an infinite PSNR adds "<key>_inf": true. */
static void json_num(json_t *o, const char *key, double v) {
    if (isfinite(v)) {
        json_object_set_new(o, key, json_real(v));
        return;
    }
    json_object_set_new(o, key, json_null());
    if (isinf(v)) {
        char k[64];
        snprintf(k, sizeof k, "%s_inf", key);
        json_object_set_new(o, k, json_true());
    }
}

static json_t *scores_json(double psnr, double ssim, double lpips, double drmse, double dabs) {
    json_t *o = json_object();
    json_num(o, "psnr", psnr);
    json_num(o, "ssim", ssim);
    json_num(o, "lpips", lpips);
    if (!isnan(drmse)) {
        json_num(o, "depth_rmse", drmse);
        json_num(o, "depth_absrel", dabs);
    }
    return o;
}

int eval_write_json(const char *path, const EvalResult *r) {
    json_t *j = json_object(), *imgs = json_object();
    json_object_set_new(j, "split", json_string(r->split));
    json_object_set_new(j, "count", json_integer(r->n));
    json_object_set_new(j, "every", json_integer(r->every));
    json_object_set_new(j, "no_ground_truth", json_integer(r->n_no_gt));
    json_object_set_new(j, "pred", json_string(r->pred_dir));
    json_object_set_new(j, "gt", json_string(r->gt_dir));
    json_object_set_new(j, "lpips_net", json_string(r->lpips_net));
    json_object_set_new(j, "lpips_weights", r->lpips_weights[0] && !r->lpips_skipped[0] ? json_string(r->lpips_weights) : json_null());
    json_object_set_new(j, "lpips_skipped", r->lpips_skipped[0] ? json_string(r->lpips_skipped) : json_null());
    for (int i = 0; i < r->n; i++) {
        const EvalImage *e = &r->img[i];
        json_object_set_new(imgs, e->name, scores_json(e->psnr, e->ssim, e->lpips, e->depth_rmse, e->depth_absrel));
    }
    json_object_set_new(j, "images", imgs);
    json_t *mean = scores_json(r->mean_psnr, r->mean_ssim, r->mean_lpips, r->mean_depth_rmse, r->mean_depth_absrel);
    if (r->n_depth) json_object_set_new(mean, "depth_count", json_integer(r->n_depth));
    json_object_set_new(j, "mean", mean);
    char *text = json_dumps(j, JSON_INDENT(1) | JSON_REAL_PRECISION(10));
    json_decref(j);
    if (!text) return cn_err(CN_ERUNTIME, "%s: cannot format the JSON", path);
    size_t len = strlen(text);
    text = cn_realloc(text, len + 2);
    text[len] = '\n';
    text[len + 1] = 0;
    int rc = cn_write_atomic(path, text, len + 1);
    free(text);
    return rc;
}

static void csv_num(FILE *f, double v, const char *fmt) {
    fputc(',', f);
    if (isinf(v)) fprintf(f, "inf");
    else if (!isnan(v)) fprintf(f, fmt, v);
}

static int write_csv(FILE *f, void *arg) {
    const EvalResult *r = arg;
    fprintf(f, "view,psnr,ssim,lpips,depth_rmse,depth_absrel\n");
    for (int i = 0; i <= r->n; i++) {
        const EvalImage *e = i < r->n ? &r->img[i] : NULL;
        fprintf(f, "%s", e ? e->name : "mean");
        csv_num(f, e ? e->psnr : r->mean_psnr, "%.6f");
        csv_num(f, e ? e->ssim : r->mean_ssim, "%.8f");
        csv_num(f, e ? e->lpips : r->mean_lpips, "%.8f");
        csv_num(f, e ? e->depth_rmse : r->mean_depth_rmse, "%.8g");
        csv_num(f, e ? e->depth_absrel : r->mean_depth_absrel, "%.8g");
        fputc('\n', f);
    }
    return ferror(f) ? -1 : 0;
}

int eval_write_csv(const char *path, const EvalResult *r) { return cn_write_atomic_fn(path, write_csv, (void *)r); }

// --- runs ---------------------------------------------------------------------------------------

int eval_check_run(const char *run) {
    char path[2048];
    if (!cn_is_dir(run)) return cn_err(CN_EINPUT, "%s: not a directory (expected a run directory written by clnerf train)", run);
    if (!cn_file_exists(cn_path_join(path, sizeof path, run, EVAL_CHECKPOINT)))
        return cn_err(CN_EINPUT, "%s: not a run directory: %s is missing (clnerf train writes it)", run, path);
    return 0;
}

/* RUN/config.txt as key = value pairs (# comments and blank lines skipped). */
typedef struct Kv {
    int n;
    char **key, **val;
} Kv;

static void kv_free(Kv *kv) {
    for (int i = 0; i < kv->n; i++) { free(kv->key[i]); free(kv->val[i]); }
    free(kv->key);
    free(kv->val);
    memset(kv, 0, sizeof *kv);
}

static char *trim(char *s) {
    while (*s == ' ' || *s == '\t') s++;
    char *e = s + strlen(s);
    while (e > s && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\r' || e[-1] == '\n')) *--e = 0;
    return s;
}

static int kv_read(const char *path, Kv *kv) {
    memset(kv, 0, sizeof *kv);
    size_t len;
    char *text = cn_read_file(path, &len);
    if (!text) return CN_EINPUT;
    int lineno = 0, rc = 0;
    for (char *line = text, *next; line && *line; line = next) {
        next = strchr(line, '\n');
        if (next) *next++ = 0;
        lineno++;
        char *hash = strchr(line, '#');
        if (hash) *hash = 0;
        char *t = trim(line);
        if (!*t) continue;
        char *eq = strchr(t, '=');
        if (!eq) { rc = cn_err(CN_EINPUT, "%s:%d: expected 'key = value'", path, lineno); break; }
        *eq = 0;
        kv->key = cn_realloc(kv->key, (size_t)(kv->n + 1) * sizeof *kv->key);
        kv->val = cn_realloc(kv->val, (size_t)(kv->n + 1) * sizeof *kv->val);
        kv->key[kv->n] = cn_strdup(trim(t));
        kv->val[kv->n] = cn_strdup(trim(eq + 1));
        kv->n++;
    }
    free(text);
    if (rc) kv_free(kv);
    return rc;
}

static const char *kv_get(const Kv *kv, const char *key) {
    for (int i = 0; i < kv->n; i++)
        if (!strcmp(kv->key[i], key)) return kv->val[i];
    return NULL;
}

int eval_run(Clx *c, const char *run, const char *data, int split, const EvalOpts *o, EvalResult *r) {
    memset(r, 0, sizeof *r);
    int rc = eval_check_run(run);
    if (rc) return rc;
    char path[2048], pred[2048], sub[64];
    /* the run's effective config, read by the same table that wrote it */
    NerfConfig cfg;
    nerf_config_defaults(&cfg);
    if ((rc = ckpt_read_config(run, &cfg)) != 0) return rc;
    const char *datadir = data && *data ? data : cfg.datadir;
    if (!datadir || !*datadir)
        return cn_err(CN_EINPUT, "%s/%s: datadir: missing (or pass --data DIR)", run, EVAL_CONFIG);
    SceneOpts so;
    scene_opts_from_config(&so, &cfg);
    so.splits_mask = 1 << split;
    so.pick_every = o->every; /* the ground truth of the views scored only (scene_pick's choice) */
    so.images_optional = 1; /* absent ground truth is reported by eval_score_dir */
    snprintf(sub, sizeof sub, EVAL_RENDER_DIR, split_names[split]);
    cn_path_join(pred, sizeof pred, run, sub);
    Scene s;
    memset(&s, 0, sizeof s);
    if (!cn_is_dir(pred))
        rc = cn_err(CN_EINPUT, "%s: no renders of the %s split (make them with: clnerf render --run %s --split %s)", pred,
                    split_names[split], run, split_names[split]);
    if (!rc) rc = scene_load(&s, datadir, &so);
    if (!rc) rc = eval_score_dir(c, &s, split, pred, o, r);
    if (!rc && (!o->shared || par_rank() == 0)) rc = eval_write_json(cn_path_join(path, sizeof path, run, EVAL_JSON), r);
    scene_free(&s);
    return rc;
}

// --- the table across runs ------------------------------------------------------------------------

typedef struct RunRow {
    Kv kv;
    double psnr, ssim, lpips;
} RunRow;

static double mean_of(json_t *mean, const char *key) {
    json_t *v = json_object_get(mean, key);
    if (json_is_number(v)) return json_number_value(v);
    char k[64];
    snprintf(k, sizeof k, "%s_inf", key);
    return json_is_true(json_object_get(mean, k)) ? INFINITY : NAN;
}

static int read_row(const char *run, RunRow *row) {
    char path[2048];
    int rc = eval_check_run(run);
    if (rc) return rc;
    if ((rc = kv_read(cn_path_join(path, sizeof path, run, EVAL_CONFIG), &row->kv)) != 0) return rc;
    cn_path_join(path, sizeof path, run, EVAL_JSON);
    if (!cn_file_exists(path)) return cn_err(CN_EINPUT, "%s: missing (score the run first: clnerf eval --run %s)", path, run);
    json_error_t e;
    json_t *j = json_load_file(path, 0, &e);
    if (!j) return cn_err(CN_EINPUT, "%s: malformed JSON at line %d: %s", path, e.line, e.text);
    json_t *mean = json_object_get(j, "mean");
    if (!json_is_object(mean)) {
        json_decref(j);
        return cn_err(CN_EINPUT, "%s: mean: missing (not written by clnerf eval)", path);
    }
    row->psnr = mean_of(mean, "psnr");
    row->ssim = mean_of(mean, "ssim");
    row->lpips = mean_of(mean, "lpips");
    json_decref(j);
    return 0;
}

static int same_value(const char *a, const char *b) { return (!a && !b) || (a && b && !strcmp(a, b)); }

int eval_table(FILE *f, char *const *runs, int n) {
    RunRow *rows = cn_calloc((size_t)n, sizeof *rows);
    int rc = 0;
    for (int i = 0; i < n && !rc; i++) rc = read_row(runs[i], &rows[i]);
    /* the keys whose values differ, in order of first appearance */
    const char **keys = NULL;
    int nk = 0;
    for (int i = 0; i < n && !rc; i++)
        for (int k = 0; k < rows[i].kv.n; k++) {
            const char *key = rows[i].kv.key[k];
            if (!strcmp(key, "expname") || !strcmp(key, "basedir")) continue;
            int seen = 0, differs = 0;
            for (int q = 0; q < nk && !seen; q++) seen = !strcmp(keys[q], key);
            for (int o = 1; o < n && !seen && !differs; o++) differs = !same_value(kv_get(&rows[0].kv, key), kv_get(&rows[o].kv, key));
            if (!seen && differs) {
                keys = cn_realloc(keys, (size_t)(nk + 1) * sizeof *keys);
                keys[nk++] = key;
            }
        }
    if (!rc) {
        fprintf(f, "| setting | PSNR | SSIM | LPIPS |\n|---|---|---|---|\n");
        for (int i = 0; i < n; i++) {
            char setting[4096] = "";
            size_t len = 0;
            for (int k = 0; k < nk && len < sizeof setting; k++) {
                const char *v = kv_get(&rows[i].kv, keys[k]);
                len += (size_t)snprintf(setting + len, sizeof setting - len, "%s%s=%s", k ? ", " : "", keys[k], v ? v : "(unset)");
            }
            if (!nk) {
                const char *base = strrchr(runs[i], '/');
                snprintf(setting, sizeof setting, "%s", base && base[1] ? base + 1 : runs[i]);
            }
            char b1[32], b2[32], b3[32];
            fprintf(f, "| %s | %s | %s | %s |\n", setting, fmt_num(b1, 32, "%.2f", rows[i].psnr), fmt_num(b2, 32, "%.3f", rows[i].ssim),
                    fmt_num(b3, 32, "%.3f", rows[i].lpips));
        }
    }
    free(keys);
    for (int i = 0; i < n; i++) kv_free(&rows[i].kv);
    free(rows);
    return rc;
}
