/* ref.h - plain-C references of every kernel (one file per kernel file in tests/ref/). */
#ifndef CLNERF_REF_H
#define CLNERF_REF_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

/* blas1.cl */
void ref_axpy(float *y, const float *x, float a, size_t n);

#endif
