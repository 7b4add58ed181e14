/* align_ref.c - see align_ref.h. Horn's closed form: the rotation is the unit
 * quaternion of the largest eigenvalue of the 4x4 symmetric matrix built from the
 * cross-covariance (Jacobi eigen-iterations in double), the scale Umeyama's. */
#include "align_ref.h"

#include <math.h>
#include <string.h>

/* Eigenvector of the largest eigenvalue of the symmetric 4x4 A (destroyed). */
static void top_eigvec4(double A[16], double v[4]) {
    double V[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    for (int sweep = 0; sweep < 100; sweep++) {
        double off = 0;
        for (int p = 0; p < 4; p++)
            for (int q = p + 1; q < 4; q++) off += A[4 * p + q] * A[4 * p + q];
        if (off < 1e-30) break;
        for (int p = 0; p < 4; p++)
            for (int q = p + 1; q < 4; q++) {
                if (fabs(A[4 * p + q]) < 1e-300) continue;
                double th = 0.5 * atan2(2 * A[4 * p + q], A[4 * q + q] - A[4 * p + p]);
                double c = cos(th), s = sin(th);
                for (int k = 0; k < 4; k++) { /* A = J^T A J, columns then rows */
                    double akp = A[4 * k + p], akq = A[4 * k + q];
                    A[4 * k + p] = c * akp - s * akq;
                    A[4 * k + q] = s * akp + c * akq;
                }
                for (int k = 0; k < 4; k++) {
                    double apk = A[4 * p + k], aqk = A[4 * q + k];
                    A[4 * p + k] = c * apk - s * aqk;
                    A[4 * q + k] = s * apk + c * aqk;
                }
                for (int k = 0; k < 4; k++) {
                    double vkp = V[4 * k + p], vkq = V[4 * k + q];
                    V[4 * k + p] = c * vkp - s * vkq;
                    V[4 * k + q] = s * vkp + c * vkq;
                }
            }
    }
    int best = 0;
    for (int k = 1; k < 4; k++)
        if (A[5 * k] > A[5 * best]) best = k;
    for (int k = 0; k < 4; k++) v[k] = V[4 * k + best];
}

double ref_align_similarity(const double *a, const double *b, int n, double *s, double R[9], double t[3]) {
    double ma[3] = {0, 0, 0}, mb[3] = {0, 0, 0};
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) { ma[k] += a[3 * i + k] / n; mb[k] += b[3 * i + k] / n; }
    double S[9] = {0}, va = 0;
    for (int i = 0; i < n; i++) {
        double pa[3], pb[3];
        for (int k = 0; k < 3; k++) { pa[k] = a[3 * i + k] - ma[k]; pb[k] = b[3 * i + k] - mb[k]; }
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) S[3 * r + c] += pa[r] * pb[c];
        va += pa[0] * pa[0] + pa[1] * pa[1] + pa[2] * pa[2];
    }
    double Sxx = S[0], Sxy = S[1], Sxz = S[2], Syx = S[3], Syy = S[4], Syz = S[5], Szx = S[6], Szy = S[7], Szz = S[8];
    double N[16] = {Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx,
                    Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz,
                    Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy,
                    Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz};
    double q[4];
    top_eigvec4(N, q);
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double Rm[9] = {w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y),
                    2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x),
                    2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z};
    memcpy(R, Rm, sizeof Rm);
    double num = 0;
    for (int i = 0; i < n; i++) {
        double pa[3], pb[3];
        for (int k = 0; k < 3; k++) { pa[k] = a[3 * i + k] - ma[k]; pb[k] = b[3 * i + k] - mb[k]; }
        for (int r = 0; r < 3; r++) num += pb[r] * (R[3 * r] * pa[0] + R[3 * r + 1] * pa[1] + R[3 * r + 2] * pa[2]);
    }
    *s = va > 0 ? num / va : 1;
    for (int r = 0; r < 3; r++) t[r] = mb[r] - *s * (R[3 * r] * ma[0] + R[3 * r + 1] * ma[1] + R[3 * r + 2] * ma[2]);
    double e = 0;
    for (int i = 0; i < n; i++)
        for (int r = 0; r < 3; r++) {
            double p = *s * (R[3 * r] * a[3 * i] + R[3 * r + 1] * a[3 * i + 1] + R[3 * r + 2] * a[3 * i + 2]) + t[r];
            e += (p - b[3 * i + r]) * (p - b[3 * i + r]);
        }
    return sqrt(e / n);
}
