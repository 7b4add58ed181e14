/* info_splats.c - `clnerf info --splats FILE.ply`: reads a 3DGS .ply (src/splat/ply.c) and prints
 * its Gaussian count, SH degree, the bounding box of the means, and the activated opacities
 * (sigmoid) and standard deviations (exp of the log scales). Called by info.c. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "../splat/splat.h"
#include "../util/util.h"

int info_splats(const char *path);

static int cmp_float(const void *a, const void *b) {
    float x = *(const float *)a, y = *(const float *)b;
    return (x > y) - (x < y);
}

/* min, median, mean, max of n values (sorted in place). */
static void stats(float *v, size_t n, double out[4]) {
    qsort(v, n, sizeof *v, cmp_float);
    double sum = 0;
    for (size_t i = 0; i < n; i++) sum += v[i];
    out[0] = v[0];
    out[1] = n % 2 ? v[n / 2] : 0.5 * ((double)v[n / 2 - 1] + v[n / 2]);
    out[2] = sum / (double)n;
    out[3] = v[n - 1];
}

int info_splats(const char *path) {
    Splats s;
    int rc = splats_read_ply(path, &s);
    if (rc) {
        cn_report();
        return rc;
    }
    int K3 = 3 * SPLAT_REST_PER_CHANNEL(s.sh_degree);
    printf("file           %s\n", path);
    printf("Gaussians      %d, SH degree %d (%d f_rest)\n", s.n, s.sh_degree, K3);
    if (s.n > 0) {
        size_t n = (size_t)s.n;
        float lo[3], hi[3];
        for (int k = 0; k < 3; k++) lo[k] = hi[k] = s.xyz[k];
        for (size_t i = 0; i < n; i++)
            for (int k = 0; k < 3; k++) {
                lo[k] = fminf(lo[k], s.xyz[i * 3 + k]);
                hi[k] = fmaxf(hi[k], s.xyz[i * 3 + k]);
            }
        printf("means          x [%.4g, %.4g]  y [%.4g, %.4g]  z [%.4g, %.4g]\n", lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]);
        float *v = cn_malloc(3 * n * sizeof *v);
        size_t faint = 0;
        for (size_t i = 0; i < n; i++) {
            v[i] = 1.0f / (1.0f + expf(-s.opacity[i]));
            faint += v[i] < 0.005f;
        }
        double st[4];
        stats(v, n, st);
        printf("opacity        sigmoid: min %.4g, median %.4g, mean %.4g, max %.4g; %zu below 0.005 (the reference prunes them)\n",
               st[0], st[1], st[2], st[3], faint);
        for (size_t i = 0; i < 3 * n; i++) v[i] = expf(s.scale[i]);
        stats(v, 3 * n, st);
        printf("scale          exp(scale), every axis: min %.4g, median %.4g, mean %.4g, max %.4g\n", st[0], st[1], st[2], st[3]);
        for (size_t i = 0; i < n; i++)
            v[i] = expf(fmaxf(s.scale[i * 3], fmaxf(s.scale[i * 3 + 1], s.scale[i * 3 + 2])));
        stats(v, n, st);
        printf("largest axis   min %.4g, median %.4g, mean %.4g, max %.4g\n", st[0], st[1], st[2], st[3]);
        free(v);
    }
    splats_free(&s);
    return 0;
}
