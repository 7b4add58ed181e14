/* splat_ref.c - see splat_ref.h. */
#include "splat_ref.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "splat/raster.h"

void ref_splat_rect(float mx, float my, int radius, int tiles_x, int tiles_y, int rect[4]) {
    /* the reference's getRect: min(grid, max(0, (int)(v / 16))), clamped in float first so
     * that far off-screen means do not overflow the conversion */
    float rf = (float)radius, gx = (float)tiles_x, gy = (float)tiles_y;
    rect[0] = (int)fminf(fmaxf((mx - rf) / 16.0f, 0.0f), gx);
    rect[1] = (int)fminf(fmaxf((mx + rf + 16.0f - 1.0f) / 16.0f, 0.0f), gx);
    rect[2] = (int)fminf(fmaxf((my - rf) / 16.0f, 0.0f), gy);
    rect[3] = (int)fminf(fmaxf((my + rf + 16.0f - 1.0f) / 16.0f, 0.0f), gy);
}

static const float SH_C0 = 0.28209479177387814f, SH_C1 = 0.4886025119029199f;
static const float SH_C2[5] = {1.0925484305920792f, -1.0925484305920792f, 0.31539156525252005f, -1.0925484305920792f,
                               0.5462742152960396f};
static const float SH_C3[7] = {-0.5900435899266435f, 2.890611442640554f, -0.4570457994644658f, 0.3731763325901154f,
                               -0.4570457994644658f, 1.445305721320277f, -0.5900435899266435f};

void ref_splat_project(const Splats *s, int deg, const SplatCamera *cam, RefSplatProj *out) {
    const float *R = cam->w2c;
    float fx = cam->fx, fy = cam->fy, cx = cam->cx, cy = cam->cy;
    int tiles_x = (cam->w + 15) / 16, tiles_y = (cam->h + 15) / 16;
    int K = SPLAT_REST_PER_CHANNEL(s->sh_degree);
    float lim[4];
    splat_camera_limits(cam, lim);
    float cpx = -(R[0] * R[3] + R[4] * R[7] + R[8] * R[11]);
    float cpy = -(R[1] * R[3] + R[5] * R[7] + R[9] * R[11]);
    float cpz = -(R[2] * R[3] + R[6] * R[7] + R[10] * R[11]);
    for (int i = 0; i < s->n; i++) {
        RefSplatProj *o = &out[i];
        memset(o, 0, sizeof *o);
        const float *p = &s->xyz[3 * i];
        float t[3];
        for (int r = 0; r < 3; r++) t[r] = R[4 * r] * p[0] + R[4 * r + 1] * p[1] + R[4 * r + 2] * p[2] + R[4 * r + 3];
        if (!(t[2] > 0.2f)) continue; /* near plane */

        /* 3D covariance R(q) S S^T R(q)^T */
        float sc[3];
        for (int k = 0; k < 3; k++) sc[k] = expf(s->scale[3 * i + k]);
        const float *q = &s->rot[4 * i];
        float ql = sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
        float w = q[0] / ql, x = q[1] / ql, y = q[2] / ql, z = q[3] / ql;
        float Rq[3][3] = {{1.0f - 2.0f * (y * y + z * z), 2.0f * (x * y - w * z), 2.0f * (x * z + w * y)},
                          {2.0f * (x * y + w * z), 1.0f - 2.0f * (x * x + z * z), 2.0f * (y * z - w * x)},
                          {2.0f * (x * z - w * y), 2.0f * (y * z + w * x), 1.0f - 2.0f * (x * x + y * y)}};
        float M[3][3], V[3][3];
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) M[a][b] = Rq[a][b] * sc[b];
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) V[a][b] = M[a][0] * M[b][0] + M[a][1] * M[b][1] + M[a][2] * M[b][2];

        /* EWA with the clamped Jacobian: cov = J W V W^T J^T + 0.3 I */
        float tz = t[2];
        float txc = fminf(lim[1], fmaxf(-lim[0], t[0] / tz)) * tz;
        float tyc = fminf(lim[3], fmaxf(-lim[2], t[1] / tz)) * tz;
        float J[2][3] = {{fx / tz, 0.0f, -(fx * txc) / (tz * tz)}, {0.0f, fy / tz, -(fy * tyc) / (tz * tz)}};
        float T[2][3];
        for (int k = 0; k < 3; k++) {
            T[0][k] = J[0][0] * R[k] + J[0][2] * R[8 + k];
            T[1][k] = J[1][1] * R[4 + k] + J[1][2] * R[8 + k];
        }
        float U[2][3];
        for (int a = 0; a < 2; a++)
            for (int k = 0; k < 3; k++) U[a][k] = T[a][0] * V[0][k] + T[a][1] * V[1][k] + T[a][2] * V[2][k];
        float ca = U[0][0] * T[0][0] + U[0][1] * T[0][1] + U[0][2] * T[0][2] + 0.3f;
        float cb = U[0][0] * T[1][0] + U[0][1] * T[1][1] + U[0][2] * T[1][2];
        float cc = U[1][0] * T[1][0] + U[1][1] * T[1][1] + U[1][2] * T[1][2] + 0.3f;
        float det = ca * cc - cb * cb;
        if (det == 0.0f) continue;
        float det_inv = 1.0f / det;
        float mid = 0.5f * (ca + cc);
        float l1 = mid + sqrtf(fmaxf(0.1f, mid * mid - det)), l2 = mid - sqrtf(fmaxf(0.1f, mid * mid - det));
        float radf = fminf(ceilf(3.0f * sqrtf(fmaxf(l1, l2))), 1073741824.0f);
        int radius = (int)radf;
        float mx = fx * t[0] / tz + cx - 0.5f, my = fy * t[1] / tz + cy - 0.5f;
        int rect[4];
        ref_splat_rect(mx, my, radius, tiles_x, tiles_y, rect);
        int nt = (rect[1] - rect[0]) * (rect[3] - rect[2]);
        if (radius == 0 || nt == 0) continue;

        /* colour */
        float d[3] = {p[0] - cpx, p[1] - cpy, p[2] - cpz};
        float dl = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        float dx = d[0] / dl, dy = d[1] / dl, dz = d[2] / dl;
        float xx = dx * dx, yy = dy * dy, zz = dz * dz, xy = dx * dy, yz = dy * dz, xz = dx * dz;
        float b[16] = {SH_C0,
                       -SH_C1 * dy,
                       SH_C1 * dz,
                       -SH_C1 * dx,
                       SH_C2[0] * xy,
                       SH_C2[1] * yz,
                       SH_C2[2] * (2.0f * zz - xx - yy),
                       SH_C2[3] * xz,
                       SH_C2[4] * (xx - yy),
                       SH_C3[0] * dy * (3.0f * xx - yy),
                       SH_C3[1] * xy * dz,
                       SH_C3[2] * dy * (4.0f * zz - xx - yy),
                       SH_C3[3] * dz * (2.0f * zz - 3.0f * xx - 3.0f * yy),
                       SH_C3[4] * dx * (4.0f * zz - xx - yy),
                       SH_C3[5] * dz * (xx - yy),
                       SH_C3[6] * dx * (xx - 3.0f * yy)};
        int nb = (deg + 1) * (deg + 1);
        for (int c = 0; c < 3; c++) {
            float v = b[0] * s->f_dc[3 * i + c];
            for (int k = 1; k < nb; k++) v += b[k] * s->f_rest[(size_t)i * 3 * K + (size_t)c * K + (k - 1)];
            v += 0.5f;
            if (v < 0.0f) o->clamped |= (uint8_t)(1 << c);
            o->rgb[c] = fmaxf(v, 0.0f);
        }
        o->mx = mx;
        o->my = my;
        o->depth = tz;
        o->opacity = 1.0f / (1.0f + expf(-s->opacity[i]));
        o->conic[0] = cc * det_inv;
        o->conic[1] = -cb * det_inv;
        o->conic[2] = ca * det_inv;
        o->radius = radius;
        o->tiles = (uint32_t)nt;
    }
}

size_t ref_splat_keys(const RefSplatProj *p, int n, int tiles_x, int tiles_y, uint64_t *keys, uint32_t *vals) {
    size_t o = 0;
    for (int i = 0; i < n; i++) {
        if (!p[i].tiles) continue;
        int rc[4];
        ref_splat_rect(p[i].mx, p[i].my, p[i].radius, tiles_x, tiles_y, rc);
        uint32_t dbits;
        memcpy(&dbits, &p[i].depth, 4);
        for (int y = rc[2]; y < rc[3]; y++)
            for (int x = rc[0]; x < rc[1]; x++) {
                if (keys) keys[o] = (uint64_t)(uint32_t)(y * tiles_x + x) << 32 | dbits;
                if (vals) vals[o] = (uint32_t)i;
                o++;
            }
    }
    return o;
}

typedef struct KV { uint64_t k; uint32_t v; size_t pos; } KV;

static int cmp_kv(const void *a, const void *b) {
    const KV *x = a, *y = b;
    if (x->k != y->k) return x->k < y->k ? -1 : 1;
    return (x->pos > y->pos) - (x->pos < y->pos);
}

void ref_splat_sort(uint64_t *keys, uint32_t *vals, size_t n) {
    KV *t = malloc((n ? n : 1) * sizeof *t);
    for (size_t i = 0; i < n; i++) t[i] = (KV){keys[i], vals[i], i};
    qsort(t, n, sizeof *t, cmp_kv);
    for (size_t i = 0; i < n; i++) {
        keys[i] = t[i].k;
        vals[i] = t[i].v;
    }
    free(t);
}

void ref_splat_ranges(const uint64_t *keys, size_t n, int ntiles, uint32_t *ranges) {
    memset(ranges, 0, (size_t)ntiles * 2 * sizeof *ranges);
    for (size_t i = 0; i < n; i++) {
        uint32_t t = (uint32_t)(keys[i] >> 32);
        if (i == 0 || (uint32_t)(keys[i - 1] >> 32) != t) ranges[2 * t] = (uint32_t)i;
        if (i == n - 1 || (uint32_t)(keys[i + 1] >> 32) != t) ranges[2 * t + 1] = (uint32_t)(i + 1);
    }
}

void ref_splat_blend(int W, int H, const uint32_t *ranges, const uint32_t *vals, const RefSplatProj *p,
                     const float bg[3], float *rgb, float *depth, float *alpha, float *Tout, uint32_t *last) {
    int tiles_x = (W + 15) / 16;
    for (int py = 0; py < H; py++)
        for (int px = 0; px < W; px++) {
            int t = (py / 16) * tiles_x + px / 16;
            float T = 1.0f, C[3] = {0, 0, 0}, D = 0.0f, S = 0.0f;
            uint32_t lc = 0;
            for (uint32_t j = ranges[2 * t]; j < ranges[2 * t + 1]; j++) {
                const RefSplatProj *g = &p[vals[j]];
                float dx = g->mx - (float)px, dy = g->my - (float)py;
                float power = -0.5f * (g->conic[0] * dx * dx + g->conic[2] * dy * dy) - g->conic[1] * dx * dy;
                if (power > 0.0f) continue;
                float a = fminf(0.99f, g->opacity * expf(power));
                if (a < 1.0f / 255.0f) continue;
                float tT = T * (1.0f - a);
                if (tT < 0.0001f) break;
                for (int c = 0; c < 3; c++) C[c] = C[c] + g->rgb[c] * a * T;
                D = D + g->depth * a * T;
                S = S + a * T;
                T = tT;
                lc = j - ranges[2 * t] + 1;
            }
            size_t q = (size_t)py * W + px;
            if (rgb)
                for (int c = 0; c < 3; c++) rgb[3 * q + c] = C[c] + T * bg[c];
            if (depth) depth[q] = S > 0.0f ? D / S : 0.0f;
            if (alpha) alpha[q] = 1.0f - T;
            if (Tout) Tout[q] = T;
            if (last) last[q] = lc;
        }
}

void ref_splat_render(const Splats *s, int deg, const SplatCamera *cam, const float bg[3], float *rgb, float *depth,
                      float *alpha, float *T, uint32_t *last) {
    int tx = (cam->w + 15) / 16, ty = (cam->h + 15) / 16;
    RefSplatProj *p = malloc((s->n ? (size_t)s->n : 1) * sizeof *p);
    ref_splat_project(s, deg, cam, p);
    size_t nk = ref_splat_keys(p, s->n, tx, ty, NULL, NULL);
    uint64_t *keys = malloc((nk ? nk : 1) * sizeof *keys);
    uint32_t *vals = malloc((nk ? nk : 1) * sizeof *vals), *ranges = malloc((size_t)tx * ty * 2 * sizeof *ranges);
    ref_splat_keys(p, s->n, tx, ty, keys, vals);
    ref_splat_sort(keys, vals, nk);
    ref_splat_ranges(keys, nk, tx * ty, ranges);
    ref_splat_blend(cam->w, cam->h, ranges, vals, p, bg, rgb, depth, alpha, T, last);
    free(p); free(keys); free(vals); free(ranges);
}
