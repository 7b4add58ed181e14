/* bench_splat.c - bench's splat rows (kernels/splat.cl through src/splat/raster.h): one frame of
 * a procedural lego-sized set (300k Gaussians of SH degree 3 on the surfaces of random boxes
 * and spheres in [-1.3, 1.3]^3, scales 0.005-0.02 as a trained lego's, opacities mixed) at
 * 400 x 400, and of a capture-sized set (500k: a ground, objects and a far shell, scales
 * 0.005-0.15) at 1920 x 1080; the frame time against issue 35's target, each stage against a
 * limit measured in the same run (project, bin, ranges and sort: the copy kernel moving their
 * bytes; blend: sgemm's FLOP rate at 40 FLOPs per pixel-Gaussian evaluation up to each
 * pixel's last Gaussian), and the rasterizer's peak device memory. --quick: 100k / 160k
 * Gaussians at a quarter of the pixels. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../splat/raster.h"
#include "../util/util.h"
#include "bench.h"

#define BLEND_FLOPS 40.0 /* per pixel-Gaussian evaluation: d, power, exp, alpha, T, colour, depth */

static float U(uint32_t seed, uint32_t stream, uint32_t i, float lo, float hi) {
    return lo + (hi - lo) * cn_rng_uniform(seed, stream, i);
}

/* Random rotation, SH (degree 3: a colour per object plus small view-dependent terms), opacity
 * logits from -2 to 5, log scales in [log lo, log hi]. */
static void fill_attrs(Splats *s, int i, uint32_t seed, int obj, float lo, float hi) {
    uint32_t u = (uint32_t)i;
    int K = SPLAT_REST_PER_CHANNEL(s->sh_degree);
    for (int k = 0; k < 4; k++) s->rot[4 * i + k] = U(seed, 10 + k, u, -1, 1);
    s->rot[4 * i] += 0.1f;
    for (int k = 0; k < 3; k++) {
        s->scale[3 * i + k] = U(seed, 20 + k, u, logf(lo), logf(hi));
        s->f_dc[3 * i + k] = U(seed, 30 + k, (uint32_t)obj, -1.5f, 1.5f) + U(seed, 33 + k, u, -0.2f, 0.2f);
    }
    for (int j = 0; j < 3 * K; j++) s->f_rest[(size_t)i * 3 * K + j] = U(seed, 40 + j, u, -0.08f, 0.08f);
    s->opacity[i] = U(seed, 36, u, -2.0f, 5.0f);
}

/* A point on the surface of object o: a box (odd) or a sphere (even) of centre c, size r. */
static void surface_point(float *p, int o, const float *c, float r, uint32_t seed, uint32_t i) {
    float a = U(seed, 1, i, -1, 1), b = U(seed, 2, i, -1, 1), e = U(seed, 3, i, -1, 1);
    if (o & 1) {
        int face = (int)(cn_rng_u32(seed, 4, i) % 6);
        float q[3] = {a, b, e};
        q[face / 2] = face & 1 ? 1.0f : -1.0f;
        for (int k = 0; k < 3; k++) p[k] = c[k] + r * q[k];
    } else {
        float l = sqrtf(a * a + b * b + e * e) + 1e-6f;
        p[0] = c[0] + r * a / l; p[1] = c[1] + r * b / l; p[2] = c[2] + r * e / l;
    }
}

static void lego_set(Splats *s, int n) {
    if (splats_alloc(s, n, 3)) cn_die_last(CN_ERUNTIME);
    const uint32_t seed = 400;
    for (int i = 0; i < n; i++) {
        int o = (int)(cn_rng_u32(seed, 5, (uint32_t)i % 4096) % 24);
        float c[3], r = U(seed, 9, (uint32_t)o, 0.15f, 0.5f);
        for (int k = 0; k < 3; k++) c[k] = U(seed, 6 + k, (uint32_t)o, -1.3f + r, 1.3f - r);
        surface_point(s->xyz + 3 * i, o, c, r, seed, (uint32_t)i);
        fill_attrs(s, i, seed, o, 0.005f, 0.02f);
    }
}

/* A capture: a ground disc (radius 6, scales 0.01-0.06), 40 objects on it (0.005-0.03), and a
 * far shell (radius 15-25, scales 0.04-0.15). */
static void capture_set(Splats *s, int n) {
    if (splats_alloc(s, n, 3)) cn_die_last(CN_ERUNTIME);
    const uint32_t seed = 1080;
    for (int i = 0; i < n; i++) {
        uint32_t u = (uint32_t)i;
        float *p = s->xyz + 3 * i;
        int kind = (int)(cn_rng_u32(seed, 5, u) % 10);
        if (kind < 3) { /* ground */
            float rr = 6.0f * sqrtf(U(seed, 1, u, 0, 1)), th = U(seed, 2, u, 0, 6.2831853f);
            p[0] = rr * cosf(th); p[1] = rr * sinf(th); p[2] = U(seed, 3, u, -0.02f, 0.02f);
            fill_attrs(s, i, seed, 100, 0.01f, 0.06f);
        } else if (kind < 8) { /* objects */
            int o = (int)(cn_rng_u32(seed, 6, u) % 40);
            float r = U(seed, 9, (uint32_t)o, 0.2f, 0.8f), c[3];
            c[0] = U(seed, 7, (uint32_t)o, -4, 4); c[1] = U(seed, 8, (uint32_t)o, -4, 4); c[2] = r;
            surface_point(p, o, c, r, seed, u);
            fill_attrs(s, i, seed, o, 0.005f, 0.03f);
        } else { /* far shell: sky and distant surroundings */
            float z = U(seed, 1, u, -0.2f, 1), th = U(seed, 2, u, 0, 6.2831853f), rr = U(seed, 3, u, 15, 25);
            float q = sqrtf(1 - z * z);
            p[0] = rr * q * cosf(th); p[1] = rr * q * sinf(th); p[2] = rr * z;
            fill_attrs(s, i, seed, 200, 0.04f, 0.15f);
        }
    }
}

static void look_at(SplatCamera *cam, const float eye[3], const float at[3], int w, int h, float f) {
    float z[3] = {at[0] - eye[0], at[1] - eye[1], at[2] - eye[2]};
    float l = sqrtf(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
    for (int k = 0; k < 3; k++) z[k] /= l;
    float x[3] = {z[1], -z[0], 0}; /* z x (0, 0, 1) */
    l = sqrtf(x[0] * x[0] + x[1] * x[1]);
    x[0] /= l; x[1] /= l;
    float y[3] = {z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]};
    const float *rows[3] = {x, y, z};
    memset(cam, 0, sizeof *cam);
    cam->w = w; cam->h = h; cam->fx = cam->fy = f; cam->cx = 0.5f * (float)w; cam->cy = 0.5f * (float)h;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) cam->w2c[4 * i + j] = rows[i][j];
        cam->w2c[4 * i + 3] = -(rows[i][0] * eye[0] + rows[i][1] * eye[1] + rows[i][2] * eye[2]);
    }
}

typedef struct FrameArg { SplatRaster *r; SplatCamera cam; float *rgb; } FrameArg;

static void run_frame(void *arg) {
    FrameArg *a = arg;
    const float bg[3] = {1, 1, 1};
    if (splat_render(a->r, &a->cam, bg, a->rgb, NULL, NULL)) cn_die_last(CN_ERUNTIME);
}

static int cmp_d(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n) {
    qsort(v, (size_t)n, sizeof *v, cmp_d);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static void bench_case(Bench *b, const char *tag, const Splats *s, const SplatCamera *cam, double target) {
    Clx *c = b->c;
    SplatRaster r;
    if (splat_raster_init(&r, c)) cn_die_last(CN_ERUNTIME);
    double t0 = cn_now();
    if (splat_raster_upload(&r, s)) cn_die_last(CN_ERUNTIME);
    clx_finish(c);
    double t_up = cn_now() - t0;
    size_t np = (size_t)cam->w * cam->h;
    FrameArg a = {&r, *cam, cn_malloc(np * 12)};
    double t = bench_time(b, run_frame, &a);
    /* the stages: waited for one by one */
    int n = b->reps < 64 ? b->reps : 64;
    double st[6][64], cu[7][64];
    r.profile = 1;
    for (int i = 0; i < n; i++) {
        run_frame(&a);
        double v[6] = {r.t.project, r.t.bin, r.t.sort, r.t.ranges, r.t.blend, r.t.read};
        double u[7] = {r.cpu.project, r.cpu.bin, r.cpu.sort, r.cpu.ranges, r.cpu.blend, r.cpu.read, r.cpu.total};
        for (int k = 0; k < 6; k++) st[k][i] = v[k];
        for (int k = 0; k < 7; k++) cu[k][i] = u[k];
    }
    r.profile = 0;
    double tp = median(st[0], n), tb = median(st[1], n), ts = median(st[2], n), tr = median(st[3], n);
    double tl = median(st[4], n), trd = median(st[5], n);
    /* work: visible Gaussians, keys, evaluations up to each pixel's last Gaussian */
    size_t ng = (size_t)s->n, nk = (size_t)r.nkeys;
    uint32_t *last = cn_malloc(np * 4);
    clx_read(c, r.out_last.m, last, np * 4);
    double evals = 0;
    for (size_t i = 0; i < np; i++) evals += last[i];
    free(last);
    int K3 = 3 * SPLAT_REST_PER_CHANNEL(s->sh_degree);
    double gb = b->copy_gbs > 0 ? b->copy_gbs * 1e9 : 0;
    char name[80], shape[96];
    snprintf(shape, sizeof shape, "%zu Gaussians deg %d, %dx%d, %zu keys, %d sort passes", ng, s->sh_degree, cam->w,
             cam->h, nk, r.npasses);
    snprintf(name, sizeof name, "splat %s frame", tag);
    bench_add(b, "splat", name, shape, t, "s", target, "issue 35's target");
    /* project: reads the parameters, writes 3 float4 + radius + tiles + clamp per Gaussian */
    double by = (double)ng * ((14.0 + K3) * 4 + 57);
    snprintf(name, sizeof name, "splat %s project", tag);
    bench_add(b, "splat", name, "Gaussians/s", ng / tp, "G/s", gb > 0 ? ng / (by / gb) : 0, "copy kernel at its bytes");
    /* bin: tiles + depth read twice, keys and values written */
    by = (double)ng * 2 * 20 + (double)nk * 12;
    snprintf(name, sizeof name, "splat %s bin (scan + keys)", tag);
    bench_add(b, "splat", name, "keys/s", nk / tb, "keys/s", gb > 0 ? nk / (by / gb) : 0, "copy kernel at its bytes");
    /* sort: per pass the keys read twice (histogram, scatter), keys and values written once */
    by = (double)nk * r.npasses * (8 + 12 + 12);
    snprintf(name, sizeof name, "splat %s sort", tag);
    bench_add(b, "splat", name, "keys/s", nk / ts, "keys/s", gb > 0 ? nk / (by / gb) : 0,
              "copy kernel at its bytes (all passes)");
    snprintf(name, sizeof name, "splat %s ranges", tag);
    by = (double)nk * 8 + (double)r.tiles_x * r.tiles_y * 8;
    bench_add(b, "splat", name, "keys/s", nk / tr, "keys/s", gb > 0 ? nk / (by / gb) : 0, "copy kernel at its bytes");
    snprintf(name, sizeof name, "splat %s blend", tag);
    snprintf(shape, sizeof shape, "%.3g evaluations (%.0f a pixel) x %.0f FLOPs", evals, evals / np, BLEND_FLOPS);
    bench_add(b, "splat", name, shape, evals * BLEND_FLOPS / tl * 1e-9, "GFLOP/s", b->sgemm_peak,
              "OpenBLAS sgemm n^3");
    snprintf(name, sizeof name, "splat %s read back", tag);
    bench_add(b, "splat", name, "rgb", trd, "s", np * 12 / (gb > 0 ? gb / 2 : 1e10), "copy kernel at its bytes");
    snprintf(name, sizeof name, "splat %s upload", tag);
    bench_add(b, "splat", name, "once per set", t_up, "s", (double)ng * (14.0 + K3) * 4 / (gb > 0 ? gb / 2 : 1e10),
              "copy kernel at its bytes");
    snprintf(name, sizeof name, "splat %s device memory", tag);
    snprintf(shape, sizeof shape, "%zu B a Gaussian + %zu B a key + %zu B a pixel", splat_raster_bytes_per_gaussian(3),
             splat_raster_bytes_per_key(), splat_raster_bytes_per_pixel());
    bench_add(b, "splat", name, shape, r.peak_bytes / 1048576.0, "MiB", c->global_mem / 1048576.0,
              "device global memory");
    if (!b->quiet)
        fprintf(stderr, "  splat %s: project %.1f ms, bin %.1f, sort %.1f, ranges %.1f, blend %.1f, read %.1f\n", tag,
                tp * 1e3, tb * 1e3, ts * 1e3, tr * 1e3, tl * 1e3, trd * 1e3);
    if (!b->quiet) { /* process CPU time (host + runtime threads): steadier than wall on a loaded machine */
        double m[7];
        for (int k = 0; k < 7; k++) m[k] = median(cu[k], n);
        fprintf(stderr, "  splat %s CPU: project %.1f ms, bin %.1f, sort %.1f, ranges %.1f, blend %.1f, read %.1f; "
                "frame %.1f\n", tag, m[0] * 1e3, m[1] * 1e3, m[2] * 1e3, m[3] * 1e3, m[4] * 1e3, m[5] * 1e3, m[6] * 1e3);
    }
    free(a.rgb);
    splat_raster_free(&r);
}

/* The two scenes of the rows (which 0: lego, 1: capture; quick: the smaller ones). */
static void bench_splat_scene(int which, int quick, Splats *s, SplatCamera *cam) {
    if (which == 0) {
        const float eye[3] = {2.8f, -2.6f, 1.6f}, at[3] = {0, 0, 0};
        lego_set(s, quick ? 100000 : 300000);
        look_at(cam, eye, at, quick ? 200 : 400, quick ? 200 : 400, quick ? 277.8f : 555.6f);
    } else {
        const float eye[3] = {-6.5f, -3.0f, 1.7f}, at[3] = {0.5f, 0.5f, 0.6f};
        capture_set(s, quick ? 160000 : 500000);
        look_at(cam, eye, at, quick ? 960 : 1920, quick ? 540 : 1080, quick ? 800.0f : 1600.0f);
    }
}

/* CLNERF_BENCH_SPLAT_PLY=DIR: the rows' sets are also written as DIR/lego.ply and DIR/capture.ply
 * (the viewer's frame-rate measurement opens them: tests/view_browser.py --fps). */
static void maybe_write(const Splats *s, const char *name) {
    const char *dir = getenv("CLNERF_BENCH_SPLAT_PLY");
    if (!dir || !dir[0]) return;
    char path[1200];
    snprintf(path, sizeof path, "%s/%s.ply", dir, name);
    if (cn_mkdirs(dir) || splats_write_ply(path, s)) cn_report();
    else fprintf(stderr, "  splat: %d Gaussians written to %s\n", s->n, path);
}

void bench_hook_splat(Bench *b) {
    int q = b->quick;
    Splats s;
    SplatCamera cam;
    bench_splat_scene(0, q, &s, &cam);
    maybe_write(&s, "lego");
    bench_case(b, q ? "lego 100k 200x200" : "lego 300k 400x400", &s, &cam, q ? 0.04 / 4 : 0.04);
    splats_free(&s);
    bench_splat_scene(1, q, &s, &cam);
    maybe_write(&s, "capture");
    bench_case(b, q ? "capture 160k 960x540" : "capture 500k 1920x1080", &s, &cam, q ? 0.3 / 4 : 0.3);
    splats_free(&s);
}
