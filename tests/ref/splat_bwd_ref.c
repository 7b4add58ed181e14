/* splat_bwd_ref.c - see splat_bwd_ref.h. */
#include "splat_bwd_ref.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ref/splat_ref.h"
#include "splat/raster.h"

#define EG REF_BWD_EG

void ref_splat_blend_bwd(int W, int H, const uint32_t *ranges, const uint32_t *vals, const float *xy,
                         const float *conic, const float *rgb, const float *Tout, const uint32_t *last, const float bg[3],
                         const float *dL_drgb, const float *dL_dalpha, size_t nkeys, float *eg) {
    memset(eg, 0, nkeys * EG * sizeof *eg);
    int tiles_x = (W + 15) / 16;
    for (int py = 0; py < H; py++)
        for (int px = 0; px < W; px++) {
            int p = py * W + px, t = (py / 16) * tiles_x + px / 16;
            uint32_t r0 = ranges[2 * t];
            if (last[p] == 0) continue;
            float Tf = Tout[p], d0 = dL_drgb[3 * p], d1 = dL_drgb[3 * p + 1], d2 = dL_drgb[3 * p + 2];
            float dT = d0 * bg[0] + d1 * bg[1] + d2 * bg[2] - (dL_dalpha ? dL_dalpha[p] : 0.0f);
            float T = Tf, acc0 = 0.0f, acc1 = 0.0f, acc2 = 0.0f;
            for (int j = (int)last[p] - 1; j >= 0; j--) {
                uint32_t pos = r0 + (uint32_t)j, g = vals[pos];
                const float *a = &xy[4 * g], *co = &conic[4 * g], *c = &rgb[4 * g];
                float dx = a[0] - (float)px, dy = a[1] - (float)py;
                float axx = co[0] * dx * dx, bx = co[1] * dx;
                float power = -0.5f * (axx + co[2] * dy * dy) - bx * dy;
                if (power > 0.0f || power < co[3]) continue;
                float G = expf(power), oG = a[3] * G, alpha = fminf(0.99f, oG);
                if (alpha < 1.0f / 255.0f) continue;
                float om = 1.0f - alpha;
                T = T / om;
                float w = alpha * T, *e = &eg[(size_t)pos * EG];
                e[0] += w * d0;
                e[1] += w * d1;
                e[2] += w * d2;
                float dA = T * ((c[0] - acc0) * d0 + (c[1] - acc1) * d1 + (c[2] - acc2) * d2) - Tf / om * dT;
                acc0 = alpha * c[0] + om * acc0;
                acc1 = alpha * c[1] + om * acc1;
                acc2 = alpha * c[2] + om * acc2;
                if (oG > 0.99f) continue;
                e[3] += G * dA;
                float dp = a[3] * G * dA;
                e[4] += dp * (-0.5f * dx * dx);
                e[5] += dp * (-dx * dy);
                e[6] += dp * (-0.5f * dy * dy);
                e[7] += dp * (-co[0] * dx - co[1] * dy);
                e[8] += dp * (-co[2] * dy - co[1] * dx);
            }
        }
}

static const float SC1 = 0.4886025119029199f, SC2a = 1.0925484305920792f, SC2c = 0.31539156525252005f,
                   SC2e = 0.5462742152960396f, SC3a = -0.5900435899266435f, SC3b = 2.890611442640554f,
                   SC3c = -0.4570457994644658f, SC3d = 0.3731763325901154f, SC3f = 1.445305721320277f;

void ref_splat_project_bwd(const Splats *s, int deg, const SplatCamera *cam, const float *xy, const int *radii,
                           const uint32_t *tiles, const uint8_t *clamped, const uint64_t *keys, const uint32_t *vals,
                           const uint32_t *ranges, const float *eg, float *grads, float *g2d, uint8_t *vis) {
    const float *Rc = cam->w2c;
    int K = SPLAT_REST_PER_CHANNEL(s->sh_degree), np = 14 + 3 * K;
    int tiles_x = (cam->w + 15) / 16, tiles_y = (cam->h + 15) / 16;
    float lim[4];
    splat_camera_limits(cam, lim);
    float cpx = -(Rc[0] * Rc[3] + Rc[4] * Rc[7] + Rc[8] * Rc[11]);
    float cpy = -(Rc[1] * Rc[3] + Rc[5] * Rc[7] + Rc[9] * Rc[11]);
    float cpz = -(Rc[2] * Rc[3] + Rc[6] * Rc[7] + Rc[10] * Rc[11]);
    float W[3][3];
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) W[a][b] = Rc[4 * a + b];
    float fx = cam->fx, fy = cam->fy;
    for (int i = 0; i < s->n; i++) {
        float *gr = &grads[(size_t)i * np];
        memset(gr, 0, (size_t)np * sizeof *gr);
        g2d[i] = 0.0f;
        vis[i] = 0;
        if (!tiles[i]) continue;
        int rc[4];
        ref_splat_rect(xy[4 * i], xy[4 * i + 1], radii[i], tiles_x, tiles_y, rc);
        float sm[EG] = {0};
        for (int ty = rc[2]; ty < rc[3]; ty++)
            for (int tx = rc[0]; tx < rc[1]; tx++) {
                int t = ty * tiles_x + tx;
                for (uint32_t j = ranges[2 * t]; j < ranges[2 * t + 1]; j++)
                    if (vals[j] == (uint32_t)i) {
                        for (int k = 0; k < EG; k++) sm[k] += eg[(size_t)j * EG + k];
                        break;
                    }
            }
        (void)keys;
        float dmx = sm[7], dmy = sm[8];
        g2d[i] = sqrtf((dmx * 0.5f * (float)cam->w) * (dmx * 0.5f * (float)cam->w) +
                       (dmy * 0.5f * (float)cam->h) * (dmy * 0.5f * (float)cam->h));
        vis[i] = radii[i] > 0;
        float x = s->xyz[3 * i], y = s->xyz[3 * i + 1], z = s->xyz[3 * i + 2];
        float tx = W[0][0] * x + W[0][1] * y + W[0][2] * z + Rc[3];
        float ty = W[1][0] * x + W[1][1] * y + W[1][2] * z + Rc[7];
        float tz = W[2][0] * x + W[2][1] * y + W[2][2] * z + Rc[11];
        float sc[3];
        for (int k = 0; k < 3; k++) sc[k] = expf(s->scale[3 * i + k]);
        const float *q = &s->rot[4 * i];
        float ql = sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
        float qw = q[0] / ql, qx = q[1] / ql, qy = q[2] / ql, qz = q[3] / ql;
        float R[3][3] = {{1.0f - 2.0f * (qy * qy + qz * qz), 2.0f * (qx * qy - qw * qz), 2.0f * (qx * qz + qw * qy)},
                         {2.0f * (qx * qy + qw * qz), 1.0f - 2.0f * (qx * qx + qz * qz), 2.0f * (qy * qz - qw * qx)},
                         {2.0f * (qx * qz - qw * qy), 2.0f * (qy * qz + qw * qx), 1.0f - 2.0f * (qx * qx + qy * qy)}};
        float M[3][3], V[3][3];
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) M[a][b] = R[a][b] * sc[b];
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) V[a][b] = M[a][0] * M[b][0] + M[a][1] * M[b][1] + M[a][2] * M[b][2];
        float rtx = tx / tz, rty = ty / tz;
        int clx = rtx < -lim[0] || rtx > lim[1], cly = rty < -lim[2] || rty > lim[3];
        float txc = fminf(lim[1], fmaxf(-lim[0], rtx)) * tz, tyc = fminf(lim[3], fmaxf(-lim[2], rty)) * tz;
        float j00 = fx / tz, j02 = -(fx * txc) / (tz * tz), j11 = fy / tz, j12 = -(fy * tyc) / (tz * tz);
        float Tm[2][3];
        for (int k = 0; k < 3; k++) {
            Tm[0][k] = j00 * W[0][k] + j02 * W[2][k];
            Tm[1][k] = j11 * W[1][k] + j12 * W[2][k];
        }
        float VT[2][3];
        for (int a = 0; a < 2; a++)
            for (int k = 0; k < 3; k++) VT[a][k] = V[k][0] * Tm[a][0] + V[k][1] * Tm[a][1] + V[k][2] * Tm[a][2];
        float ca = Tm[0][0] * VT[0][0] + Tm[0][1] * VT[0][1] + Tm[0][2] * VT[0][2] + 0.3f;
        float cb = Tm[0][0] * VT[1][0] + Tm[0][1] * VT[1][1] + Tm[0][2] * VT[1][2];
        float cc = Tm[1][0] * VT[1][0] + Tm[1][1] * VT[1][1] + Tm[1][2] * VT[1][2] + 0.3f;
        float det = ca * cc - cb * cb, i2 = 1.0f / (det * det);
        float dka = sm[4], dkb = sm[5], dkc = sm[6];
        float dca = i2 * (-cc * cc * dka + cb * cc * dkb - cb * cb * dkc);
        float dcb = i2 * (2.0f * cb * cc * dka - (ca * cc + cb * cb) * dkb + 2.0f * ca * cb * dkc);
        float dcc = i2 * (-cb * cb * dka + ca * cb * dkb - ca * ca * dkc);
        float dT[2][3];
        for (int k = 0; k < 3; k++) {
            dT[0][k] = 2.0f * dca * VT[0][k] + dcb * VT[1][k];
            dT[1][k] = dcb * VT[0][k] + 2.0f * dcc * VT[1][k];
        }
        float dV[3][3];
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++)
                dV[a][b] = 2.0f * dca * Tm[0][a] * Tm[0][b] + dcb * (Tm[0][a] * Tm[1][b] + Tm[1][a] * Tm[0][b]) +
                           2.0f * dcc * Tm[1][a] * Tm[1][b];
        float dj00 = dT[0][0] * W[0][0] + dT[0][1] * W[0][1] + dT[0][2] * W[0][2];
        float dj02 = dT[0][0] * W[2][0] + dT[0][1] * W[2][1] + dT[0][2] * W[2][2];
        float dj11 = dT[1][0] * W[1][0] + dT[1][1] * W[1][1] + dT[1][2] * W[1][2];
        float dj12 = dT[1][0] * W[2][0] + dT[1][1] * W[2][1] + dT[1][2] * W[2][2];
        float tz2 = tz * tz, tz3 = tz2 * tz;
        float dtx = dmx * fx / tz + (clx ? 0.0f : dj02 * (-fx / tz2));
        float dty = dmy * fy / tz + (cly ? 0.0f : dj12 * (-fy / tz2));
        float dtz = -dmx * fx * tx / tz2 - dmy * fy * ty / tz2 - dj00 * fx / tz2 - dj11 * fy / tz2 +
                    dj02 * (clx ? fx * txc / tz3 : 2.0f * fx * txc / tz3) +
                    dj12 * (cly ? fy * tyc / tz3 : 2.0f * fy * tyc / tz3);
        float gx3 = W[0][0] * dtx + W[1][0] * dty + W[2][0] * dtz;
        float gy3 = W[0][1] * dtx + W[1][1] * dty + W[2][1] * dtz;
        float gz3 = W[0][2] * dtx + W[1][2] * dty + W[2][2] * dtz;
        float dR[3][3], dsc[3] = {0.0f, 0.0f, 0.0f};
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) {
                float dM = dV[a][0] * M[0][b] + dV[a][1] * M[1][b] + dV[a][2] * M[2][b];
                dR[a][b] = dM * sc[b];
                dsc[b] += dM * R[a][b];
            }
        for (int k = 0; k < 3; k++) gr[7 + k] = dsc[k] * sc[k];
        float dqw = 2.0f * (-qz * dR[0][1] + qy * dR[0][2] + qz * dR[1][0] - qx * dR[1][2] - qy * dR[2][0] + qx * dR[2][1]);
        float dqx = 2.0f * (qy * dR[0][1] + qz * dR[0][2] + qy * dR[1][0] - 2.0f * qx * dR[1][1] - qw * dR[1][2] +
                            qz * dR[2][0] + qw * dR[2][1] - 2.0f * qx * dR[2][2]);
        float dqy = 2.0f * (-2.0f * qy * dR[0][0] + qx * dR[0][1] + qw * dR[0][2] + qx * dR[1][0] + qz * dR[1][2] -
                            qw * dR[2][0] + qz * dR[2][1] - 2.0f * qy * dR[2][2]);
        float dqz = 2.0f * (-2.0f * qz * dR[0][0] - qw * dR[0][1] + qx * dR[0][2] + qw * dR[1][0] - 2.0f * qz * dR[1][1] +
                            qy * dR[1][2] + qx * dR[2][0] + qy * dR[2][1]);
        float qd = qw * dqw + qx * dqx + qy * dqy + qz * dqz;
        gr[10] = (dqw - qw * qd) / ql;
        gr[11] = (dqx - qx * qd) / ql;
        gr[12] = (dqy - qy * qd) / ql;
        gr[13] = (dqz - qz * qd) / ql;
        float op = xy[4 * i + 3];
        gr[6] = sm[3] * op * (1.0f - op);
        float ex = x - cpx, ey = y - cpy, ez = z - cpz;
        float dl = sqrtf(ex * ex + ey * ey + ez * ez);
        float X = ex / dl, Y = ey / dl, Z = ez / dl;
        float xx = X * X, yy = Y * Y, zz = Z * Z, xy_ = X * Y, yz = Y * Z, xz = X * Z;
        float b[16] = {0.28209479177387814f, -SC1 * Y, SC1 * Z, -SC1 * X, SC2a * xy_, -SC2a * yz,
                       SC2c * (2.0f * zz - xx - yy), -SC2a * xz, SC2e * (xx - yy), SC3a * Y * (3.0f * xx - yy),
                       SC3b * xy_ * Z, SC3c * Y * (4.0f * zz - xx - yy), SC3d * Z * (2.0f * zz - 3.0f * xx - 3.0f * yy),
                       SC3c * X * (4.0f * zz - xx - yy), SC3f * Z * (xx - yy), SC3a * X * (xx - 3.0f * yy)};
        float db[16][3] = {{0.0f, 0.0f, 0.0f},
                           {0.0f, -SC1, 0.0f},
                           {0.0f, 0.0f, SC1},
                           {-SC1, 0.0f, 0.0f},
                           {SC2a * Y, SC2a * X, 0.0f},
                           {0.0f, -SC2a * Z, -SC2a * Y},
                           {-2.0f * SC2c * X, -2.0f * SC2c * Y, 4.0f * SC2c * Z},
                           {-SC2a * Z, 0.0f, -SC2a * X},
                           {2.0f * SC2e * X, -2.0f * SC2e * Y, 0.0f},
                           {6.0f * SC3a * xy_, SC3a * (3.0f * xx - 3.0f * yy), 0.0f},
                           {SC3b * yz, SC3b * xz, SC3b * xy_},
                           {-2.0f * SC3c * xy_, SC3c * (4.0f * zz - xx - 3.0f * yy), 8.0f * SC3c * yz},
                           {-6.0f * SC3d * xz, -6.0f * SC3d * yz, SC3d * (6.0f * zz - 3.0f * xx - 3.0f * yy)},
                           {SC3c * (4.0f * zz - 3.0f * xx - yy), -2.0f * SC3c * xy_, 8.0f * SC3c * xz},
                           {2.0f * SC3f * xz, -2.0f * SC3f * yz, SC3f * (xx - yy)},
                           {SC3a * (3.0f * xx - 3.0f * yy), -6.0f * SC3a * xy_, 0.0f}};
        int nb = (deg + 1) * (deg + 1);
        float dX = 0.0f, dY = 0.0f, dZ = 0.0f;
        for (int c = 0; c < 3; c++) {
            float dv = ((clamped[i] >> c) & 1) ? 0.0f : sm[c];
            gr[3 + c] = b[0] * dv;
            for (int k = 1; k <= K; k++) {
                float sh = s->f_rest[(size_t)i * 3 * K + (size_t)c * K + (k - 1)];
                gr[14 + c * K + k - 1] = k < nb ? b[k] * dv : 0.0f;
                if (k < nb) {
                    dX += dv * sh * db[k][0];
                    dY += dv * sh * db[k][1];
                    dZ += dv * sh * db[k][2];
                }
            }
        }
        float dd = X * dX + Y * dY + Z * dZ;
        gr[0] = gx3 + (dX - X * dd) / dl;
        gr[1] = gy3 + (dY - Y * dd) / dl;
        gr[2] = gz3 + (dZ - Z * dd) / dl;
    }
}

// ----------------------------------------------------------------------------
// float64 forward

typedef struct ProjD {
    double mx, my, depth, op, conic[3], rgb[3];
    int rect[4], vis;
} ProjD;

typedef struct DI { double d; int i; } DI;

static int cmp_di(const void *a, const void *b) {
    const DI *x = a, *y = b;
    if (x->d != y->d) return x->d < y->d ? -1 : 1;
    return (x->i > y->i) - (x->i < y->i);
}

double ref_splat_loss_d(int n, int sh_degree, int deg, const double *P, const SplatCamera *cam, const float bg[3],
                        const double *wrgb, const double *walpha, double *rgb_out, double *alpha_out) {
    const float *Rc = cam->w2c;
    int K = SPLAT_REST_PER_CHANNEL(sh_degree), np = 14 + 3 * K;
    int tiles_x = (cam->w + 15) / 16, tiles_y = (cam->h + 15) / 16;
    float limf[4];
    splat_camera_limits(cam, limf);
    double lim[4] = {limf[0], limf[1], limf[2], limf[3]}, W[3][3], tw[3];
    for (int a = 0; a < 3; a++) {
        for (int b = 0; b < 3; b++) W[a][b] = Rc[4 * a + b];
        tw[a] = Rc[4 * a + 3];
    }
    double cp[3];
    for (int k = 0; k < 3; k++) cp[k] = -(W[0][k] * tw[0] + W[1][k] * tw[1] + W[2][k] * tw[2]);
    double fx = cam->fx, fy = cam->fy, cx = cam->cx, cy = cam->cy;
    ProjD *pr = calloc((size_t)(n ? n : 1), sizeof *pr);
    for (int i = 0; i < n; i++) {
        const double *g = &P[(size_t)i * np];
        ProjD *o = &pr[i];
        double t[3];
        for (int a = 0; a < 3; a++) t[a] = W[a][0] * g[0] + W[a][1] * g[1] + W[a][2] * g[2] + tw[a];
        if (!(t[2] > 0.2)) continue;
        double sc[3] = {exp(g[7]), exp(g[8]), exp(g[9])};
        double ql = sqrt(g[10] * g[10] + g[11] * g[11] + g[12] * g[12] + g[13] * g[13]);
        double w = g[10] / ql, x = g[11] / ql, y = g[12] / ql, z = g[13] / ql;
        double R[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                          {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                          {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
        double V[3][3];
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) {
                V[a][b] = 0;
                for (int k = 0; k < 3; k++) V[a][b] += R[a][k] * sc[k] * sc[k] * R[b][k];
            }
        double tz = t[2];
        double txc = fmin(lim[1], fmax(-lim[0], t[0] / tz)) * tz, tyc = fmin(lim[3], fmax(-lim[2], t[1] / tz)) * tz;
        double J[2][3] = {{fx / tz, 0, -fx * txc / (tz * tz)}, {0, fy / tz, -fy * tyc / (tz * tz)}};
        double T[2][3];
        for (int a = 0; a < 2; a++)
            for (int k = 0; k < 3; k++) T[a][k] = J[a][0] * W[0][k] + J[a][1] * W[1][k] + J[a][2] * W[2][k];
        double C2[2][2];
        for (int a = 0; a < 2; a++)
            for (int b = 0; b < 2; b++) {
                C2[a][b] = 0;
                for (int k = 0; k < 3; k++)
                    for (int l = 0; l < 3; l++) C2[a][b] += T[a][k] * V[k][l] * T[b][l];
            }
        C2[0][0] += 0.3;
        C2[1][1] += 0.3;
        double det = C2[0][0] * C2[1][1] - C2[0][1] * C2[0][1];
        if (det == 0) continue;
        double mid = 0.5 * (C2[0][0] + C2[1][1]);
        double l1 = mid + sqrt(fmax(0.1, mid * mid - det));
        int radius = (int)ceil(3 * sqrt(l1));
        o->mx = fx * t[0] / tz + cx - 0.5;
        o->my = fy * t[1] / tz + cy - 0.5;
        ref_splat_rect((float)o->mx, (float)o->my, radius, tiles_x, tiles_y, o->rect);
        if (radius == 0 || (o->rect[1] - o->rect[0]) * (o->rect[3] - o->rect[2]) == 0) continue;
        o->vis = 1;
        o->depth = tz;
        o->op = 1 / (1 + exp(-g[6]));
        o->conic[0] = C2[1][1] / det;
        o->conic[1] = -C2[0][1] / det;
        o->conic[2] = C2[0][0] / det;
        double d[3] = {g[0] - cp[0], g[1] - cp[1], g[2] - cp[2]};
        double dl = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        double X = d[0] / dl, Y = d[1] / dl, Z = d[2] / dl;
        double xx = X * X, yy = Y * Y, zz = Z * Z;
        double b[16] = {0.28209479177387814, -0.4886025119029199 * Y, 0.4886025119029199 * Z, -0.4886025119029199 * X,
                        1.0925484305920792 * X * Y, -1.0925484305920792 * Y * Z, 0.31539156525252005 * (2 * zz - xx - yy),
                        -1.0925484305920792 * X * Z, 0.5462742152960396 * (xx - yy),
                        -0.5900435899266435 * Y * (3 * xx - yy), 2.890611442640554 * X * Y * Z,
                        -0.4570457994644658 * Y * (4 * zz - xx - yy), 0.3731763325901154 * Z * (2 * zz - 3 * xx - 3 * yy),
                        -0.4570457994644658 * X * (4 * zz - xx - yy), 1.445305721320277 * Z * (xx - yy),
                        -0.5900435899266435 * X * (xx - 3 * yy)};
        int nb = (deg + 1) * (deg + 1);
        for (int c = 0; c < 3; c++) {
            double v = b[0] * g[3 + c];
            for (int k = 1; k < nb; k++) v += b[k] * g[14 + c * K + k - 1];
            o->rgb[c] = fmax(v + 0.5, 0.0);
        }
    }
    double loss = 0;
    DI *list = malloc((size_t)(n ? n : 1) * sizeof *list);
    for (int ty = 0; ty < tiles_y; ty++)
        for (int tx = 0; tx < tiles_x; tx++) {
            int m = 0;
            for (int i = 0; i < n; i++)
                if (pr[i].vis && tx >= pr[i].rect[0] && tx < pr[i].rect[1] && ty >= pr[i].rect[2] && ty < pr[i].rect[3])
                    list[m++] = (DI){pr[i].depth, i};
            qsort(list, (size_t)m, sizeof *list, cmp_di);
            for (int py = ty * 16; py < ty * 16 + 16 && py < cam->h; py++)
                for (int px = tx * 16; px < tx * 16 + 16 && px < cam->w; px++) {
                    double T = 1, C[3] = {0, 0, 0};
                    for (int j = 0; j < m; j++) {
                        const ProjD *g = &pr[list[j].i];
                        double dx = g->mx - px, dy = g->my - py;
                        double power = -0.5 * (g->conic[0] * dx * dx + g->conic[2] * dy * dy) - g->conic[1] * dx * dy;
                        if (power > 0) continue;
                        double a = fmin(0.99, g->op * exp(power));
                        if (a < 1.0 / 255.0) continue;
                        if (T * (1 - a) < 1e-4) break;
                        for (int c = 0; c < 3; c++) C[c] += g->rgb[c] * a * T;
                        T *= 1 - a;
                    }
                    size_t q = (size_t)py * cam->w + px;
                    for (int c = 0; c < 3; c++) {
                        double v = C[c] + T * bg[c];
                        if (rgb_out) rgb_out[3 * q + c] = v;
                        if (wrgb) loss += wrgb[3 * q + c] * v;
                    }
                    if (alpha_out) alpha_out[q] = 1 - T;
                    if (walpha) loss += walpha[q] * (1 - T);
                }
        }
    free(list);
    free(pr);
    return loss;
}
