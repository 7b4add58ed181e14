/* blas1_ref.c - plain-C references of kernels/blas1.cl. */
#include "ref.h"

void ref_axpy(float *y, const float *x, float a, size_t n) {
    for (size_t i = 0; i < n; i++) y[i] = fmaf(a, x[i], y[i]);
}
