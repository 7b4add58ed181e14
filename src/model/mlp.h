/* mlp.h - fused MLP layers on the device (kernels/mlp.cl): register-tiled GEMM +
 * bias + ReLU forward, input-gradient and weight/bias-gradient products.
 *
 * Shapes (row-major, per sample n in [0, N)):
 *   input  X = [X1 | X2]: X1 is N x K1 (leading dim ld1), X2 is N x K2 (ld2) or absent
 *          (the virtual concatenation implements nerf-pytorch's skip: cat([input_pts, h]))
 *   weight W is M x (K1+K2), row-major (PyTorch's (out, in)); bias b is M
 *   output Y is N x M (ldy):  Y = act(X W^T + b), act = ReLU or identity
 * Backward, given dY (N x M) and, for ReLU layers, Y (mask dZ = dY * (Y > 0)):
 *   dX1 = dZ W[:, :K1], dX2 = dZ W[:, K1:]  (either may be absent; accumulate: += )
 *   dW (+)= dZ^T X, db (+)= sum_n dZ       (fixed-order reductions: deterministic)
 * Any N, M, K: the fast path tiles, the edges are guarded. */
#ifndef CLNERF_MLP_H
#define CLNERF_MLP_H

#include "devptr.h"

typedef struct MlpIn {
    DevPtr x1; int k1, ld1;
    DevPtr x2; int k2, ld2; /* x2.buf NULL: no concatenation */
} MlpIn;

void mlp_fwd(Clx *c, int N, MlpIn in, DevPtr W, DevPtr b, int M, DevPtr Y, int ldy, int relu);
/* dX1/dX2 may be dp_null(); Y.buf NULL means a linear layer (no mask). */
void mlp_bwd_data(Clx *c, int N, DevPtr dY, int ldy, DevPtr Y, int M, DevPtr W, int k1, int k2,
                  DevPtr dX1, int ld1, DevPtr dX2, int ld2, int accumulate);
void mlp_bwd_weights(Clx *c, int N, DevPtr dY, int ldy, DevPtr Y, int M, MlpIn in, DevPtr dW, DevPtr db,
                     int accumulate);

/* Tunables of kernels/mlp.cl (their -D names: MLP_VW, MLP_TR, ...), defaults per
 * device type; $CLNERF_MLP_OPTS (e.g. "-DMLP_TR=8 -DMLP_NV=2") overrides them at
 * the first use on a device, mlp_configure at any time. Results are reproducible
 * for one configuration: chunk fixes the order of the weight-gradient sums. */
typedef struct MlpTune {
    int vw, tr, nv; /* vector width (2/4/8/16), register tile rows, vectors per tile row */
    int stage;      /* 1: dZ staged in private memory, a work-item loops over column tiles (CPU) */
    int pb, nb;     /* staged blocks: dX reduction (a multiple of vw), dW samples */
    int lr;         /* work-group size along rows (host side) */
    int chunk;      /* dW: samples per partial sum (a multiple of nb) */
} MlpTune;
MlpTune mlp_tune_default(const Clx *c);
/* Applies "-DNAME=VALUE ..." to t and checks it; 0 or CN_EINPUT naming `where`. */
int mlp_tune_parse(MlpTune *t, const char *opts, const char *where);
/* "-DMLP_VW=16 -DMLP_TR=6 ..." (kernel_only: the -D options the kernels read). */
const char *mlp_tune_str(const MlpTune *t, char *buf, size_t n, int kernel_only);
/* The device defaults with opts applied; 0 or CN_EINPUT with a recorded error. */
int mlp_configure(Clx *c, const char *opts);
MlpTune mlp_tune(Clx *c);
/* Frees the scratch buffers kept for c (call before clx_close; optional). */
void mlp_release(Clx *c);

/* Flops of one forward of an N x K x M layer (2NKM); backward is twice that. */
static inline double mlp_flops(double N, double K, double M) { return 2.0 * N * K * M; }

#endif
