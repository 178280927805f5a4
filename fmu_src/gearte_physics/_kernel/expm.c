/* expm.c: gearte_physics.exact_step.expm_batch in C99 (scaling and squaring: Taylor order 14 after
 * scaling the batch's largest 1-norm below 0.25, Horner and squaring in two buffers, the same
 * floating-point operations in the same order) and the small-matrix product it needs (ge_matmul).
 *
 * One source for its two users: the step kernel (step_kernel.c: the careful path's exact exponentials,
 * Stepper._apply_taylor and _boundary_step where a Taylor series is not accurate) and the native
 * tables (gearte_native/GearPair/exact_step.c: Tables._levels). Built into libgearte_step.so by
 * build.sh here and into the native binaries by gearte_native/build.sh; both stamps cover it.
 * Build with -ffp-contract=off (no fused multiply-add). No allocation: the caller gives the work space.
 */
#include <math.h>
#include <string.h>

#include "expm.h"

/* one n x n product: 4 x 4 blocks of C held in registers over the whole k loop (16 accumulators,
 * each row of B's block loaded once per 4 rows of A); the edges by plain i-k-j loops. With SSE2 (every
 * x86-64) the block's accumulators are eight 2-wide registers: the same multiplications and additions
 * in the same order, so the result is the scalar loops' bit for bit (no fused multiply-add). */
#if defined(__SSE2__)
#include <emmintrin.h>
static void block4x4(const double *a0, int n, const double *b, double *c, int kmax) {
    const double *a1 = a0 + n, *a2 = a1 + n, *a3 = a2 + n;
    __m128d c00 = _mm_setzero_pd(), c01 = c00, c10 = c00, c11 = c00, c20 = c00, c21 = c00, c30 = c00, c31 = c00;
    int k;
    for (k = 0; k < kmax; k++) {
        const double *bk = b + (size_t)k * n;
        __m128d b0 = _mm_loadu_pd(bk), b1 = _mm_loadu_pd(bk + 2), x;
        x = _mm_set1_pd(a0[k]);
        c00 = _mm_add_pd(c00, _mm_mul_pd(x, b0));
        c01 = _mm_add_pd(c01, _mm_mul_pd(x, b1));
        x = _mm_set1_pd(a1[k]);
        c10 = _mm_add_pd(c10, _mm_mul_pd(x, b0));
        c11 = _mm_add_pd(c11, _mm_mul_pd(x, b1));
        x = _mm_set1_pd(a2[k]);
        c20 = _mm_add_pd(c20, _mm_mul_pd(x, b0));
        c21 = _mm_add_pd(c21, _mm_mul_pd(x, b1));
        x = _mm_set1_pd(a3[k]);
        c30 = _mm_add_pd(c30, _mm_mul_pd(x, b0));
        c31 = _mm_add_pd(c31, _mm_mul_pd(x, b1));
    }
    _mm_storeu_pd(c, c00);
    _mm_storeu_pd(c + 2, c01);
    _mm_storeu_pd(c + n, c10);
    _mm_storeu_pd(c + n + 2, c11);
    _mm_storeu_pd(c + 2 * n, c20);
    _mm_storeu_pd(c + 2 * n + 2, c21);
    _mm_storeu_pd(c + 3 * n, c30);
    _mm_storeu_pd(c + 3 * n + 2, c31);
}
#else
static void block4x4(const double *a0, int n, const double *b, double *c, int kmax) {
    const double *a1 = a0 + n, *a2 = a1 + n, *a3 = a2 + n;
    double c00 = 0, c01 = 0, c02 = 0, c03 = 0, c10 = 0, c11 = 0, c12 = 0, c13 = 0;
    double c20 = 0, c21 = 0, c22 = 0, c23 = 0, c30 = 0, c31 = 0, c32 = 0, c33 = 0;
    int k;
    for (k = 0; k < kmax; k++) {
        const double *bk = b + (size_t)k * n;
        double b0 = bk[0], b1 = bk[1], b2 = bk[2], b3 = bk[3], x;
        x = a0[k];
        c00 += x * b0; c01 += x * b1; c02 += x * b2; c03 += x * b3;
        x = a1[k];
        c10 += x * b0; c11 += x * b1; c12 += x * b2; c13 += x * b3;
        x = a2[k];
        c20 += x * b0; c21 += x * b1; c22 += x * b2; c23 += x * b3;
        x = a3[k];
        c30 += x * b0; c31 += x * b1; c32 += x * b2; c33 += x * b3;
    }
    c[0] = c00; c[1] = c01; c[2] = c02; c[3] = c03;
    c += n;
    c[0] = c10; c[1] = c11; c[2] = c12; c[3] = c13;
    c += n;
    c[0] = c20; c[1] = c21; c[2] = c22; c[3] = c23;
    c += n;
    c[0] = c30; c[1] = c31; c[2] = c32; c[3] = c33;
}
#endif

static void matmul1(const double *restrict a, const double *restrict b, double *restrict c, int n) {
    int i, k, j, n4 = n - n % 4;
    for (i = 0; i < n4; i += 4) {
        const double *a0 = a + (size_t)i * n, *a1 = a0 + n, *a2 = a1 + n, *a3 = a2 + n;
        for (j = 0; j < n4; j += 4) block4x4(a0, n, b + j, c + (size_t)i * n + j, n);
        for (; j < n; j++) { /* the last n % 4 columns of these rows */
            double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
            for (k = 0; k < n; k++) {
                double v = b[(size_t)k * n + j];
                s0 += a0[k] * v; s1 += a1[k] * v; s2 += a2[k] * v; s3 += a3[k] * v;
            }
            c[(size_t)i * n + j] = s0;
            c[(size_t)(i + 1) * n + j] = s1;
            c[(size_t)(i + 2) * n + j] = s2;
            c[(size_t)(i + 3) * n + j] = s3;
        }
    }
    for (; i < n; i++) { /* the last n % 4 rows */
        double *ci = c + (size_t)i * n;
        const double *ai = a + (size_t)i * n;
        for (j = 0; j < n; j++) ci[j] = 0.0;
        for (k = 0; k < n; k++) {
            const double *bk = b + (size_t)k * n;
            double x = ai[k];
            for (j = 0; j < n; j++) ci[j] += x * bk[j];
        }
    }
}

void ge_matmul(const double *a, const double *b, double *c, size_t batch, int n) {
    size_t s, nn = (size_t)n * (size_t)n;
    for (s = 0; s < batch; s++) matmul1(a + s * nn, b + s * nn, c + s * nn, n);
}

void ge_expm_batch(const double *x, size_t batch, int n, double *out, double *work) {
    size_t nn = (size_t)n * (size_t)n, total = batch * nn, s, q;
    double nrm = 0.0, scale, *y = work, *t = work + total, *col = work + 2 * total, *e = out;
    int sq = 0, k, i, j;
    for (s = 0; s < batch; s++) { /* the largest column 1-norm of the batch: sum over rows */
        const double *xs = x + s * nn;
        for (j = 0; j < n; j++) col[j] = 0.0;
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) col[j] += fabs(xs[(size_t)i * n + j]);
        for (j = 0; j < n; j++) nrm = col[j] > nrm ? col[j] : nrm;
    }
    if (nrm > 0.25) sq = (int)ceil(log2(nrm / 0.25));
    scale = pow(2.0, (double)sq);
    for (q = 0; q < total; q++) y[q] = x[q] / scale;
    for (q = 0; q < total; q++) e[q] = 0.0 + y[q] / 14.0; /* E = I + Y / 14 (the diagonal's 1 below) */
    for (s = 0; s < batch; s++)
        for (i = 0; i < n; i++) e[s * nn + (size_t)i * (n + 1)] = 1.0 + y[s * nn + (size_t)i * (n + 1)] / 14.0;
    for (k = 13; k > 0; k--) { /* Horner: E = I + Y E / k, in two buffers */
        double *tmp;
        ge_matmul(y, e, t, batch, n);
        for (q = 0; q < total; q++) t[q] /= (double)k;
        for (s = 0; s < batch; s++)
            for (i = 0; i < n; i++) t[s * nn + (size_t)i * (n + 1)] += 1.0;
        tmp = e;
        e = t;
        t = tmp;
    }
    for (k = 0; k < sq; k++) {
        double *tmp;
        ge_matmul(e, e, t, batch, n);
        tmp = e;
        e = t;
        t = tmp;
    }
    if (e != out) memcpy(out, e, total * sizeof *out);
}
