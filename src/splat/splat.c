/* splat.c - the Gaussian set's arrays (splats_alloc / splats_free), their size, and whether a
 * set fits a device's memory before anything is uploaded. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "../util/util.h"
#include "splat.h"

#define GIB (1024.0 * 1024.0 * 1024.0)

size_t splats_floats_per_gaussian(int sh_degree) {
    /* xyz, f_dc, f_rest, opacity, scale, rot */
    return 3 + 3 + 3 * (size_t)SPLAT_REST_PER_CHANNEL(sh_degree) + 1 + 3 + 4;
}

int splats_alloc(Splats *s, int n, int sh_degree) {
    memset(s, 0, sizeof *s);
    if (n < 0 || n > SPLATS_MAX_N || sh_degree < 0 || sh_degree > SPLAT_MAX_SH_DEGREE)
        return cn_err(CN_ERUNTIME, "splats_alloc: %d Gaussians of SH degree %d (at most %d Gaussians, degree 0..%d)", n,
                      sh_degree, SPLATS_MAX_N, SPLAT_MAX_SH_DEGREE);
    size_t m = n ? (size_t)n : 1, k3 = 3 * (size_t)SPLAT_REST_PER_CHANNEL(sh_degree);
    s->n = n;
    s->sh_degree = sh_degree;
    s->xyz = calloc(m * 3, sizeof(float));
    s->f_dc = calloc(m * 3, sizeof(float));
    s->f_rest = k3 ? calloc(m * k3, sizeof(float)) : NULL;
    s->opacity = calloc(m, sizeof(float));
    s->scale = calloc(m * 3, sizeof(float));
    s->rot = calloc(m * 4, sizeof(float));
    if (!s->xyz || !s->f_dc || (k3 && !s->f_rest) || !s->opacity || !s->scale || !s->rot) {
        splats_free(s);
        return cn_err(CN_ERUNTIME, "out of host memory: %d Gaussians of SH degree %d need %.2f GiB", n, sh_degree,
                      (double)m * (double)splats_floats_per_gaussian(sh_degree) * sizeof(float) / GIB);
    }
    return 0;
}

void splats_free(Splats *s) {
    free(s->xyz);
    free(s->f_dc);
    free(s->f_rest);
    free(s->opacity);
    free(s->scale);
    free(s->rot);
    memset(s, 0, sizeof *s);
}

int splats_check_fits(const char *name, int n, int sh_degree, unsigned long long global_mem,
                      unsigned long long max_alloc, double extra_bytes_per_gaussian) {
    if (sh_degree < 0 || sh_degree > SPLAT_MAX_SH_DEGREE) sh_degree = SPLAT_MAX_SH_DEGREE;
    double per = (double)splats_floats_per_gaussian(sh_degree) * sizeof(float) +
                 (extra_bytes_per_gaussian > 0 ? extra_bytes_per_gaussian : 0);
    double need = (double)n * per;
    if (need > (double)global_mem) {
        double most = floor((double)global_mem / per);
        return cn_err(CN_EINPUT, "%s: %d Gaussians need %.2f GiB of device memory, the device has %.2f GiB (at most %.0f Gaussians)",
                      name, n, need / GIB, (double)global_mem / GIB, most < 0 ? 0 : most);
    }
    /* the largest of the set's own arrays: f_rest (or xyz / scale at degree 0) */
    double row = 4.0 * (sh_degree > 0 ? 3 * SPLAT_REST_PER_CHANNEL(sh_degree) : 4);
    const char *what = sh_degree > 0 ? "f_rest" : "rot";
    if (max_alloc && (double)n * row > (double)max_alloc)
        return cn_err(CN_EINPUT, "%s: %d Gaussians' %s array needs %.2f GiB in one buffer, the device allows %.2f GiB (at most %.0f Gaussians)",
                      name, n, what, (double)n * row / GIB, (double)max_alloc / GIB, floor((double)max_alloc / row));
    return 0;
}
