/* Eigenvalues of a small real matrix (see eigen.h). */
#include <math.h>
#include <string.h>

#include "eigen.h"
#include "exact_step.h"

#define H(i, j) h[(size_t)((i) - 1) * (size_t)n + (size_t)((j) - 1)] /* 1-based, as the algorithms */
#define SIGN(a, b) ((b) >= 0.0 ? fabs(a) : -fabs(a))

static void elmhes(double *h, int n) {
    int m, j, i;
    for (m = 2; m < n; m++) {
        double x = 0.0;
        i = m;
        for (j = m; j <= n; j++)
            if (fabs(H(j, m - 1)) > fabs(x)) {
                x = H(j, m - 1);
                i = j;
            }
        if (i != m) {
            double t;
            for (j = m - 1; j <= n; j++) t = H(i, j), H(i, j) = H(m, j), H(m, j) = t;
            for (j = 1; j <= n; j++) t = H(j, i), H(j, i) = H(j, m), H(j, m) = t;
        }
        if (x != 0.0)
            for (i = m + 1; i <= n; i++) {
                double y = H(i, m - 1);
                if (y != 0.0) {
                    y /= x;
                    H(i, m - 1) = y;
                    for (j = m; j <= n; j++) H(i, j) -= y * H(m, j);
                    for (j = 1; j <= n; j++) H(j, m) += y * H(j, i);
                }
            }
    }
    for (i = 3; i <= n; i++) /* the multipliers left below the subdiagonal */
        for (j = 1; j < i - 1; j++) H(i, j) = 0.0;
}

static int hqr(double *h, int n, double *wr, double *wi) {
    int nn, m, l, k, j, its, i, mmin;
    double z = 0, y, x, w, v, u, t, s, r = 0, q = 0, p = 0, anorm = 0.0;
    for (i = 1; i <= n; i++)
        for (j = i > 1 ? i - 1 : 1; j <= n; j++) anorm += fabs(H(i, j));
    nn = n;
    t = 0.0;
    while (nn >= 1) {
        its = 0;
        do {
            for (l = nn; l >= 2; l--) {
                s = fabs(H(l - 1, l - 1)) + fabs(H(l, l));
                if (s == 0.0) s = anorm;
                if (fabs(H(l, l - 1)) + s == s) {
                    H(l, l - 1) = 0.0;
                    break;
                }
            }
            x = H(nn, nn);
            if (l == nn) {
                wr[nn - 1] = x + t;
                wi[nn - 1] = 0.0;
                nn--;
            } else {
                y = H(nn - 1, nn - 1);
                w = H(nn, nn - 1) * H(nn - 1, nn);
                if (l == nn - 1) {
                    p = 0.5 * (y - x);
                    q = p * p + w;
                    z = sqrt(fabs(q));
                    x += t;
                    if (q >= 0.0) {
                        z = p + SIGN(z, p);
                        wr[nn - 2] = wr[nn - 1] = x + z;
                        if (z != 0.0) wr[nn - 1] = x - w / z;
                        wi[nn - 2] = wi[nn - 1] = 0.0;
                    } else {
                        wr[nn - 2] = wr[nn - 1] = x + p;
                        wi[nn - 2] = -(wi[nn - 1] = z);
                    }
                    nn -= 2;
                } else {
                    if (its == 60) return -1;
                    if (its == 10 || its == 20 || its == 40) { /* exceptional shifts */
                        t += x;
                        for (i = 1; i <= nn; i++) H(i, i) -= x;
                        s = fabs(H(nn, nn - 1)) + fabs(H(nn - 1, nn - 2));
                        y = x = 0.75 * s;
                        w = -0.4375 * s * s;
                    }
                    ++its;
                    for (m = nn - 2; m >= l; m--) {
                        z = H(m, m);
                        r = x - z;
                        s = y - z;
                        p = (r * s - w) / H(m + 1, m) + H(m, m + 1);
                        q = H(m + 1, m + 1) - z - r - s;
                        r = H(m + 2, m + 1);
                        s = fabs(p) + fabs(q) + fabs(r);
                        p /= s;
                        q /= s;
                        r /= s;
                        if (m == l) break;
                        u = fabs(H(m, m - 1)) * (fabs(q) + fabs(r));
                        v = fabs(p) * (fabs(H(m - 1, m - 1)) + fabs(z) + fabs(H(m + 1, m + 1)));
                        if (u + v == v) break;
                    }
                    for (i = m + 2; i <= nn; i++) {
                        H(i, i - 2) = 0.0;
                        if (i != m + 2) H(i, i - 3) = 0.0;
                    }
                    for (k = m; k <= nn - 1; k++) {
                        if (k != m) {
                            p = H(k, k - 1);
                            q = H(k + 1, k - 1);
                            r = 0.0;
                            if (k != nn - 1) r = H(k + 2, k - 1);
                            if ((x = fabs(p) + fabs(q) + fabs(r)) != 0.0) {
                                p /= x;
                                q /= x;
                                r /= x;
                            }
                        }
                        if ((s = SIGN(sqrt(p * p + q * q + r * r), p)) != 0.0) {
                            if (k == m) {
                                if (l != m) H(k, k - 1) = -H(k, k - 1);
                            } else
                                H(k, k - 1) = -s * x;
                            p += s;
                            x = p / s;
                            y = q / s;
                            z = r / s;
                            q /= p;
                            r /= p;
                            for (j = k; j <= nn; j++) {
                                p = H(k, j) + q * H(k + 1, j);
                                if (k != nn - 1) {
                                    p += r * H(k + 2, j);
                                    H(k + 2, j) -= p * z;
                                }
                                H(k + 1, j) -= p * y;
                                H(k, j) -= p * x;
                            }
                            mmin = nn < k + 3 ? nn : k + 3;
                            for (i = l; i <= mmin; i++) {
                                p = x * H(i, k) + y * H(i, k + 1);
                                if (k != nn - 1) {
                                    p += z * H(i, k + 2);
                                    H(i, k + 2) -= p * r;
                                }
                                H(i, k + 1) -= p * q;
                                H(i, k) -= p;
                            }
                        }
                    }
                }
            }
        } while (l < nn - 1);
    }
    return 0;
}

int ge_eigvals(const double *a, int n, double *wr, double *wi, double *work) {
    double *h = work, *d = work + (size_t)n * (size_t)n;
    int i, j;
    if (n <= 0) return 0;
    /* balancing by powers of two (exact): h = diag(d)^-1 a diag(d); ge_balance_pow2's work is h */
    ge_balance_pow2(a, n, 32, d, h);
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) h[(size_t)i * n + j] = a[(size_t)i * n + j] / d[i] * d[j];
    elmhes(h, n);
    return hqr(h, n, wr, wi);
}
