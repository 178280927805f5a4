/* The static equilibrium's linear algebra (see linsolve.h). */
#include <math.h>
#include <stddef.h>

#include "linsolve.h"

void ge_rows_times(const double *a, const int *rows, int nrows, int n, const double *x, double *out) {
    int i, j;
    for (i = 0; i < nrows; i++) {
        const double *ai = a + (size_t)(rows ? rows[i] : i) * (size_t)n;
        double v = 0.0;
        for (j = 0; j < n; j++) v += ai[j] * x[j];
        out[i] = v;
    }
}

int ge_solve(double *mx, double *b, int m) {
    int k, i, j;
    for (k = 0; k < m; k++) {
        int p = k;
        for (i = k + 1; i < m; i++)
            if (fabs(mx[i * m + k]) > fabs(mx[p * m + k])) p = i;
        if (mx[p * m + k] == 0.0 || !isfinite(mx[p * m + k])) return -1;
        if (p != k) {
            double tmp;
            for (j = 0; j < m; j++) {
                tmp = mx[k * m + j];
                mx[k * m + j] = mx[p * m + j];
                mx[p * m + j] = tmp;
            }
            tmp = b[k];
            b[k] = b[p];
            b[p] = tmp;
        }
        for (i = k + 1; i < m; i++) {
            double f = mx[i * m + k] / mx[k * m + k];
            if (f == 0.0) continue;
            for (j = k + 1; j < m; j++) mx[i * m + j] -= f * mx[k * m + j];
            b[i] -= f * b[k];
        }
    }
    for (k = m - 1; k >= 0; k--) {
        double v = b[k];
        for (j = k + 1; j < m; j++) v -= mx[k * m + j] * b[j];
        b[k] = v / mx[k * m + k];
    }
    return 0;
}
