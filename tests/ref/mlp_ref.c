/* mlp_ref.c - plain-C references of kernels/mlp.cl (see mlp_ref.h). */
#include "mlp_ref.h"

#include <stdlib.h>

// ----------------------------------------------------------------------------
// float inputs, double accumulation

static float xval(int n, int k, const float *x1, int ld1, int k1, const float *x2, int ld2) {
    return k < k1 ? x1[(size_t)n * ld1 + k] : x2[(size_t)n * ld2 + (k - k1)];
}

static double dz(const float *dY, const float *Y, int ldy, int n, int m) {
    size_t i = (size_t)n * ldy + m;
    return (Y && !(Y[i] > 0.0f)) ? 0.0 : (double)dY[i];
}

void ref_mlp_fwd(int N, const float *x1, int ld1, int k1, const float *x2, int ld2, int k2, const float *W,
                 const float *b, int M, float *Y, int ldy, int relu) {
    int K = k1 + k2;
    for (int n = 0; n < N; n++)
        for (int m = 0; m < M; m++) {
            double s = b[m];
            for (int k = 0; k < K; k++) s += (double)xval(n, k, x1, ld1, k1, x2, ld2) * W[(size_t)m * K + k];
            if (relu && s < 0) s = 0;
            Y[(size_t)n * ldy + m] = (float)s;
        }
}

void ref_mlp_bwd_data(int N, const float *dY, int ldy, const float *Y, int M, const float *W, int k1, int k2,
                      float *dX1, int ld1, float *dX2, int ld2, int accumulate) {
    int K = k1 + k2;
    for (int n = 0; n < N; n++)
        for (int k = 0; k < K; k++) {
            float *o = k < k1 ? (dX1 ? &dX1[(size_t)n * ld1 + k] : NULL) : (dX2 ? &dX2[(size_t)n * ld2 + k - k1] : NULL);
            if (!o) continue;
            double s = accumulate ? *o : 0.0;
            for (int m = 0; m < M; m++) s += dz(dY, Y, ldy, n, m) * W[(size_t)m * K + k];
            *o = (float)s;
        }
}

void ref_mlp_bwd_weights(int N, const float *dY, int ldy, const float *Y, int M, const float *x1, int ld1, int k1,
                         const float *x2, int ld2, int k2, float *dW, float *db, int accumulate) {
    int K = k1 + k2;
    for (int m = 0; m < M; m++) {
        double sb = accumulate ? db[m] : 0.0;
        for (int n = 0; n < N; n++) sb += dz(dY, Y, ldy, n, m);
        db[m] = (float)sb;
        for (int k = 0; k < K; k++) {
            double s = accumulate ? dW[(size_t)m * K + k] : 0.0;
            for (int n = 0; n < N; n++) s += dz(dY, Y, ldy, n, m) * xval(n, k, x1, ld1, k1, x2, ld2);
            dW[(size_t)m * K + k] = (float)s;
        }
    }
}

// ----------------------------------------------------------------------------
// all double

void ref_mlp_fwd_d(int N, const double *X, int K, const double *W, const double *b, int M, double *Y, int relu) {
    for (int n = 0; n < N; n++)
        for (int m = 0; m < M; m++) {
            double s = b[m];
            for (int k = 0; k < K; k++) s += X[(size_t)n * K + k] * W[(size_t)m * K + k];
            Y[(size_t)n * M + m] = relu && s < 0 ? 0 : s;
        }
}

void ref_mlp_bwd_d(int N, const double *X, int K, const double *W, const double *b, int M, const double *dY,
                   int relu, double *dX, double *dW, double *db) {
    double *Y = malloc(sizeof(double) * (size_t)N * M), *Z = malloc(sizeof(double) * (size_t)N * M);
    ref_mlp_fwd_d(N, X, K, W, b, M, Y, relu);
    for (size_t i = 0; i < (size_t)N * M; i++) Z[i] = relu && !(Y[i] > 0) ? 0 : dY[i];
    for (int n = 0; n < N; n++)
        for (int k = 0; k < K; k++) {
            double s = 0;
            for (int m = 0; m < M; m++) s += Z[(size_t)n * M + m] * W[(size_t)m * K + k];
            dX[(size_t)n * K + k] = s;
        }
    for (int m = 0; m < M; m++) {
        double sb = 0;
        for (int n = 0; n < N; n++) sb += Z[(size_t)n * M + m];
        db[m] = sb;
        for (int k = 0; k < K; k++) {
            double s = 0;
            for (int n = 0; n < N; n++) s += Z[(size_t)n * M + m] * X[(size_t)n * K + k];
            dW[(size_t)m * K + k] = s;
        }
    }
    free(Y);
    free(Z);
}
