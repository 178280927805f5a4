/* Eigenvalues of a small real nonsymmetric matrix (no vectors): balancing by powers of two, reduction
 * to upper Hessenberg form by stabilised elementary similarities, and the Francis double-shift QR
 * iteration (Wilkinson and Reinsch's elmhes and hqr, as in Numerical Recipes §11.5-11.6). What the
 * exact step's tables need of numpy.linalg.eigvals: the spectral radius and the real modes far faster
 * than the step. */
#ifndef GEARTE_EIGEN_H
#define GEARTE_EIGEN_H

/* eigenvalues wr + i wi of the n x n row-major a (not changed); work: n n + n doubles.
 * 0, or -1 when the QR iteration did not converge (60 iterations for one eigenvalue). */
int ge_eigvals(const double *a, int n, double *wr, double *wi, double *work);

#endif
