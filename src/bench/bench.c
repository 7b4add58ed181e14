/* bench.c - the benchmark core: the table of row functions, timing (warm-up, then
 * the median of several runs), the human-readable table and the JSON file. */
#define _POSIX_C_SOURCE 200809L
#include "bench.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "../cmd/cmd.h"
#include "../model/mlp.h"
#include "../util/util.h"

char *openblas_get_corename(void);
char *openblas_get_config(void);
int openblas_get_num_threads(void);

// ----------------------------------------------------------------------------
// the vanilla model's layer shapes (nerf-pytorch: D = 8, W = 256, skips = [4])

const BenchLayer bench_layers[] = {
    {"63->256", 63, 0, 256, 1, 1},          /* first trunk layer (encoded points) */
    {"256->256", 256, 0, 256, 1, 6},        /* trunk layers 1-4, 6, 7 */
    {"63+256->256", 63, 256, 256, 1, 1},    /* skip: cat([input_pts, h]) */
    {"256->1", 256, 0, 1, 0, 1},            /* sigma head */
    {"256->256 linear", 256, 0, 256, 0, 1}, /* feature layer (no activation) */
    {"256+27->128", 256, 27, 128, 1, 1},    /* view branch: cat([feature, input_views]) */
    {"128->3", 128, 0, 3, 0, 1},            /* rgb head */
};
const int bench_nlayers = (int)(sizeof bench_layers / sizeof bench_layers[0]);

// ----------------------------------------------------------------------------
// rows

void bench_add(Bench *b, const char *group, const char *name, const char *shape, double value, const char *unit,
               double limit, const char *limit_name) {
    if (b->nrows == b->cap) {
        b->cap = b->cap ? 2 * b->cap : 64;
        b->rows = cn_realloc(b->rows, (size_t)b->cap * sizeof *b->rows);
    }
    BenchRow *r = &b->rows[b->nrows++];
    memset(r, 0, sizeof *r);
    snprintf(r->group, sizeof r->group, "%s", group);
    snprintf(r->name, sizeof r->name, "%s", name);
    snprintf(r->shape, sizeof r->shape, "%s", shape ? shape : "");
    r->value = value;
    snprintf(r->unit, sizeof r->unit, "%s", unit);
    r->limit = limit;
    snprintf(r->limit_name, sizeof r->limit_name, "%s", limit_name);
    if (!b->quiet) {
        fprintf(stderr, "  %-34s %10.4g %-8s (limit %.4g: %s)\n", r->name, r->value, r->unit, r->limit, r->limit_name);
    }
}

const BenchRow *bench_find(const Bench *b, const char *name) {
    for (int i = 0; i < b->nrows; i++)
        if (!strcmp(b->rows[i].name, name)) return &b->rows[i];
    return NULL;
}

// ----------------------------------------------------------------------------
// timing and buffers

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

double bench_time(Bench *b, void (*fn)(void *arg), void *arg) {
    fn(arg); /* warm-up: builds programs and work-group functions, faults pages in */
    clx_finish(b->c);
    double t[64];
    int n = b->reps < 64 ? b->reps : 64;
    for (int i = 0; i < n; i++) {
        double t0 = cn_now();
        fn(arg);
        clx_finish(b->c);
        t[i] = cn_now() - t0;
    }
    qsort(t, (size_t)n, sizeof t[0], cmp_double);
    return n % 2 ? t[n / 2] : 0.5 * (t[n / 2 - 1] + t[n / 2]);
}

void bench_time_pair(Bench *b, void (*fa)(void *arg), void *a, void (*fb)(void *arg), void *bb, double *ta,
                     double *tb, int pause_ms) {
    struct timespec ts = {pause_ms / 1000, (long)(pause_ms % 1000) * 1000000L};
    fa(a);
    clx_finish(b->c);
    fb(bb);
    clx_finish(b->c);
    double t1[64], t2[64];
    int n = b->reps < 64 ? b->reps : 64;
    for (int i = 0; i < n; i++) {
        double t0 = cn_now();
        fa(a);
        clx_finish(b->c);
        t1[i] = cn_now() - t0;
        nanosleep(&ts, NULL);
        t0 = cn_now();
        fb(bb);
        clx_finish(b->c);
        t2[i] = cn_now() - t0;
    }
    qsort(t1, (size_t)n, sizeof t1[0], cmp_double);
    qsort(t2, (size_t)n, sizeof t2[0], cmp_double);
    *ta = n % 2 ? t1[n / 2] : 0.5 * (t1[n / 2 - 1] + t1[n / 2]);
    *tb = n % 2 ? t2[n / 2] : 0.5 * (t2[n / 2 - 1] + t2[n / 2]);
}

cl_mem bench_random_buffer(Bench *b, size_t n, unsigned seed, float lo, float hi) {
    float *h = cn_malloc(n * sizeof *h);
    for (size_t i = 0; i < n; i++) h[i] = lo + (hi - lo) * cn_rng_uniform(seed, 0, (uint32_t)i);
    cl_mem m = clx_alloc_copy(b->c, h, n * sizeof *h);
    free(h);
    return m;
}

// ----------------------------------------------------------------------------
// the table of row functions

typedef struct BenchItem { const char *group; void (*fn)(Bench *b); } BenchItem;

void bench_run(Bench *b) {
    /* the copy and blas rows come first: the model hooks may use them as limits */
    const BenchItem items[] = {
        {"copy", bench_rows_copy},
        {"blas", bench_rows_blas},
        {"mlp", bench_rows_mlp},
        {"ops", bench_rows_ops},
        {"model", bench_hook_train_step},
        {"model", bench_hook_render},
        {"fast", bench_hook_fast_mode},
        {"splat", bench_hook_splat},
        {"memory", bench_rows_memory},
    };
    for (size_t i = 0; i < sizeof items / sizeof items[0]; i++) {
        if (!items[i].fn) continue; /* a hook nobody defined */
        /* --only GROUP still measures the limits (copy, blas) that its rows use */
        int limit = i < 2;
        if (b->only && !limit && strcmp(b->only, items[i].group)) continue;
        items[i].fn(b);
    }
}

// ----------------------------------------------------------------------------
// output

void bench_print(const Bench *b, FILE *f) {
    fprintf(f, "clnerf bench%s on %s (%s)\n", b->quick ? " --quick" : "", b->c->name, b->c->platform_name);
    fprintf(f, "OpenBLAS %s, core %s, %d threads; medians of %d runs after a warm-up\n", openblas_get_config(),
            openblas_get_corename(), openblas_get_num_threads(), b->reps);
    fprintf(f, "%-34s %10s %-8s %10s %6s  %s\n", "name", "value", "unit", "limit", "ratio", "limit is");
    /* groups in the order they first appear, each group's rows in order */
    for (int g = 0; g < b->nrows; g++) {
        int first = 1;
        for (int j = 0; j < g; j++) first &= strcmp(b->rows[j].group, b->rows[g].group) != 0;
        if (!first) continue;
        fprintf(f, "--- %s\n", b->rows[g].group);
        for (int i = g; i < b->nrows; i++) {
            const BenchRow *r = &b->rows[i];
            if (strcmp(r->group, b->rows[g].group)) continue;
            fprintf(f, "%-34s %10.4g %-8s %10.4g %6.3f  %s", r->name, r->value, r->unit, r->limit,
                    r->limit > 0 ? r->value / r->limit : 0.0, r->limit_name);
            if (r->shape[0]) fprintf(f, " [%s]", r->shape);
            fputc('\n', f);
        }
    }
}

static int json_write_cb(FILE *f, void *arg) {
    char *text = json_dumps((json_t *)arg, JSON_INDENT(2) | JSON_REAL_PRECISION(6));
    if (!text) return cn_err(CN_ERUNTIME, "bench: cannot serialise the JSON");
    int ok = fputs(text, f) >= 0 && fputc('\n', f) != EOF;
    free(text);
    return ok ? 0 : cn_err(CN_ERUNTIME, "bench: write failed");
}

int bench_write_json(const Bench *b, const char *path) {
    json_t *root = json_object(), *rows = json_array();
    char date[64], tune[256];
    time_t now = time(NULL);
    strftime(date, sizeof date, "%Y-%m-%dT%H:%M:%S%z", localtime(&now));
    MlpTune t = mlp_tune(b->c);
    json_object_set_new(root, "clnerf_version", json_string(CLNERF_VERSION));
    json_object_set_new(root, "date", json_string(date));
    json_object_set_new(root, "device", json_string(b->c->name));
    json_object_set_new(root, "platform", json_string(b->c->platform_name));
    json_object_set_new(root, "device_type", json_string(b->c->is_cpu ? "CPU" : "GPU"));
    json_object_set_new(root, "openblas", json_pack("{s:s, s:s, s:i}", "config", openblas_get_config(), "core",
                                                    openblas_get_corename(), "threads", openblas_get_num_threads()));
    json_object_set_new(root, "mlp_tunables", json_string(mlp_tune_str(&t, tune, sizeof tune, 0)));
    json_object_set_new(root, "quick", json_boolean(b->quick));
    json_object_set_new(root, "reps", json_integer(b->reps));
    for (int i = 0; i < b->nrows; i++) {
        const BenchRow *r = &b->rows[i];
        json_t *o = json_pack("{s:s, s:s, s:f, s:s, s:f, s:s, s:f}", "group", r->group, "name", r->name, "value",
                              r->value, "unit", r->unit, "limit", r->limit, "limit_is", r->limit_name, "ratio",
                              r->limit > 0 ? r->value / r->limit : 0.0);
        if (r->shape[0]) json_object_set_new(o, "shape", json_string(r->shape));
        json_array_append_new(rows, o);
    }
    json_object_set_new(root, "rows", rows);
    int rc = cn_write_atomic_fn(path, json_write_cb, root);
    json_decref(root);
    return rc;
}
