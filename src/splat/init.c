/* init.c - Gaussians from points (../shared/docs/splat-reference.md §4, "Initialisation"): one
 * isotropic Gaussian per point, its scale the log of the root of the mean squared distance to the
 * 3 nearest other points (at least 1e-7), found through a uniform grid (no O(N^2)), identity
 * rotation, the given opacity, f_dc = (rgb - 0.5) / C0 and f_rest 0. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"
#include "splat.h"

#define SH_C0 0.28209479177387814

/* The 3 smallest squared distances seen so far (ascending), and how many there are. */
typedef struct Best3 {
    double d[3];
    int n;
} Best3;

static void best_add(Best3 *b, double d) {
    if (b->n == 3 && d >= b->d[2]) return;
    int i = b->n < 3 ? b->n++ : 2;
    while (i > 0 && b->d[i - 1] > d) {
        b->d[i] = b->d[i - 1];
        i--;
    }
    b->d[i] = d;
}

typedef struct Grid {
    double lo[3], h;
    int dim[3];
    int *start; /* per cell + 1: the points of cell c are idx[start[c] .. start[c + 1]) */
    int *idx;
} Grid;

static long cell_of(const Grid *g, const float *p, int *c3) {
    for (int k = 0; k < 3; k++) {
        int c = (int)floor((p[k] - g->lo[k]) / g->h);
        c3[k] = c < 0 ? 0 : (c >= g->dim[k] ? g->dim[k] - 1 : c);
    }
    return ((long)c3[2] * g->dim[1] + c3[1]) * g->dim[0] + c3[0];
}

static void grid_build(Grid *g, const float *xyz, int n) {
    double hi[3];
    for (int k = 0; k < 3; k++) g->lo[k] = hi[k] = n ? xyz[k] : 0;
    for (int i = 1; i < n; i++)
        for (int k = 0; k < 3; k++) {
            if (xyz[3 * i + k] < g->lo[k]) g->lo[k] = xyz[3 * i + k];
            if (xyz[3 * i + k] > hi[k]) hi[k] = xyz[3 * i + k];
        }
    double ext = 0;
    for (int k = 0; k < 3; k++) ext = fmax(ext, hi[k] - g->lo[k]);
    /* about one point a cell along the widest axis' cube; a flat or degenerate cloud gets fewer */
    double side = cbrt((double)(n > 1 ? n : 1));
    g->h = ext > 0 ? ext / side : 1.0;
    long cells = 1;
    for (int k = 0; k < 3; k++) {
        double d = floor((hi[k] - g->lo[k]) / g->h) + 1;
        g->dim[k] = d > 1024 ? 1024 : (int)d;
        cells *= g->dim[k];
    }
    g->start = cn_calloc((size_t)cells + 1, sizeof(int));
    g->idx = cn_malloc(((size_t)n + 1) * sizeof(int));
    int c3[3];
    for (int i = 0; i < n; i++) g->start[cell_of(g, xyz + 3 * i, c3) + 1]++;
    for (long c = 0; c < cells; c++) g->start[c + 1] += g->start[c];
    int *fill = cn_malloc(((size_t)cells + 1) * sizeof(int));
    memcpy(fill, g->start, ((size_t)cells + 1) * sizeof(int));
    for (int i = 0; i < n; i++) g->idx[fill[cell_of(g, xyz + 3 * i, c3)]++] = i; /* in index order per cell */
    free(fill);
}

/* The mean squared distance from point i to its 3 nearest others (fewer when there are fewer). */
static double knn3(const Grid *g, const float *xyz, int i) {
    Best3 b = {{0, 0, 0}, 0};
    int c3[3];
    cell_of(g, xyz + 3 * i, c3);
    int maxr = g->dim[0];
    if (g->dim[1] > maxr) maxr = g->dim[1];
    if (g->dim[2] > maxr) maxr = g->dim[2];
    const float *p = xyz + 3 * i;
    for (int r = 0; r <= maxr; r++) {
        for (int z = c3[2] - r; z <= c3[2] + r; z++) {
            if (z < 0 || z >= g->dim[2]) continue;
            for (int y = c3[1] - r; y <= c3[1] + r; y++) {
                if (y < 0 || y >= g->dim[1]) continue;
                for (int x = c3[0] - r; x <= c3[0] + r; x++) {
                    if (x < 0 || x >= g->dim[0]) continue;
                    /* only the shell of ring r */
                    if (abs(x - c3[0]) != r && abs(y - c3[1]) != r && abs(z - c3[2]) != r) continue;
                    long c = ((long)z * g->dim[1] + y) * g->dim[0] + x;
                    for (int q = g->start[c]; q < g->start[c + 1]; q++) {
                        int j = g->idx[q];
                        if (j == i) continue;
                        double d = 0;
                        for (int k = 0; k < 3; k++) d += ((double)xyz[3 * j + k] - p[k]) * ((double)xyz[3 * j + k] - p[k]);
                        best_add(&b, d);
                    }
                }
            }
        }
        /* every point of ring r + 1 or beyond is at least r * h away */
        if (b.n == 3 && b.d[2] <= (r * g->h) * (r * g->h)) break;
    }
    if (!b.n) return 0;
    return (b.d[0] + b.d[1] + b.d[2]) / b.n;
}

int splats_from_points(Splats *s, const float *xyz, const unsigned char *rgb, int n, int sh_degree, float opacity) {
    if (n < 1) return cn_err(CN_EINPUT, "no points to make Gaussians from");
    if (!(opacity > 0 && opacity < 1)) return cn_err(CN_EINPUT, "initial opacity %g must be in (0, 1)", opacity);
    int rc = splats_alloc(s, n, sh_degree);
    if (rc) return rc;
    Grid g;
    memset(&g, 0, sizeof g);
    grid_build(&g, xyz, n);
    float logit = logf(opacity / (1 - opacity));
    for (int i = 0; i < n; i++) {
        double d2 = knn3(&g, xyz, i);
        float sc = (float)(0.5 * log(d2 > 1e-7 ? d2 : 1e-7));
        for (int k = 0; k < 3; k++) {
            s->xyz[3 * i + k] = xyz[3 * i + k];
            s->scale[3 * i + k] = sc;
            s->f_dc[3 * i + k] = (float)((rgb[3 * i + k] / 255.0 - 0.5) / SH_C0);
        }
        s->rot[4 * i] = 1;
        s->opacity[i] = logit;
    }
    free(g.start);
    free(g.idx);
    return 0;
}

int splats_random_points(int n, const float lo[3], const float hi[3], unsigned int seed, float **xyz, unsigned char **rgb) {
    if (n < 1) return cn_err(CN_EINPUT, "random initialisation: %d points", n);
    *xyz = cn_malloc((size_t)n * 3 * sizeof(float));
    *rgb = cn_malloc((size_t)n * 3);
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) {
            (*xyz)[3 * i + k] = lo[k] + (hi[k] - lo[k]) * cn_rng_uniform(seed, 1, (uint32_t)(3 * i + k));
            (*rgb)[3 * i + k] = (unsigned char)(cn_rng_u32(seed, 2, (uint32_t)(3 * i + k)) >> 24);
        }
    return 0;
}
