/* expm.h: the matrix exponential of a stack of small matrices (gearte_physics.exact_step.expm_batch) and
 * the small-matrix product it is made of, in C99 (expm.c). Shared by the step kernel (step_kernel.c)
 * and the native tables (gearte_native/GearPair/exact_step.c): one source for both builds. Row-major
 * n x n matrices, contiguous in a batch. */
#ifndef GEARTE_EXPM_H
#define GEARTE_EXPM_H

#include <stddef.h>

/* C[b] = A[b] B[b] for `batch` n x n matrices; C must not alias A or B */
void ge_matmul(const double *a, const double *b, double *c, size_t batch, int n);

/* expm_batch: out[b] = expm(x[b]) for the batch (one scaling for all: the largest 1-norm below 0.25,
 * Taylor order 14 by Horner, then squaring); work: 2 batch n n + n doubles. out may not alias x. */
void ge_expm_batch(const double *x, size_t batch, int n, double *out, double *work);

#endif
