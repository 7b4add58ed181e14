/* mlp_ref.h - plain-C references of kernels/mlp.cl (src/model/mlp.h semantics),
 * accumulated in double; the _d versions are all-double for finite differences. */
#ifndef CLNERF_MLP_REF_H
#define CLNERF_MLP_REF_H

/* Y[n*ldy + m] = act(sum_k X[n, k] W[m*K + k] + b[m]), X = [x1 (ld1) | x2 (ld2, k2 may be 0)] */
void ref_mlp_fwd(int N, const float *x1, int ld1, int k1, const float *x2, int ld2, int k2, const float *W,
                 const float *b, int M, float *Y, int ldy, int relu);
/* dZ = dY * (Y > 0) (Y NULL: dY); dX1 = dZ W[:, :k1], dX2 = dZ W[:, k1:] (either may be NULL) */
void ref_mlp_bwd_data(int N, const float *dY, int ldy, const float *Y, int M, const float *W, int k1, int k2,
                      float *dX1, int ld1, float *dX2, int ld2, int accumulate);
/* dW (+)= dZ^T X (M x (k1+k2)), db (+)= column sums of dZ */
void ref_mlp_bwd_weights(int N, const float *dY, int ldy, const float *Y, int M, const float *x1, int ld1, int k1,
                         const float *x2, int ld2, int k2, float *dW, float *db, int accumulate);

/* Dense all-double versions (X is N x K, no concatenation): forward, and the backward
 * of L = sum dY .* Y giving dX (N x K), dW (M x K), db (M). */
void ref_mlp_fwd_d(int N, const double *X, int K, const double *W, const double *b, int M, double *Y, int relu);
void ref_mlp_bwd_d(int N, const double *X, int K, const double *W, const double *b, int M, const double *dY,
                   int relu, double *dX, double *dW, double *db);

#endif
