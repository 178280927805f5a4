/* The small dense linear algebra of the static equilibrium (gearte_physics/mesh_model.equilibrium_state)
 * in C99, used by both builds (mesh_model.py through the kernel's library, the native GearPair's
 * simulator.c), so that their start states are the same to the bit: Gaussian elimination with partial
 * pivoting (numpy.linalg.solve's backward-stable LU, in an order of its own) and row-times-vector sums
 * in index order. Row-major matrices. */
#ifndef GEARTE_LINSOLVE_H
#define GEARTE_LINSOLVE_H

/* out[i] = sum_j a[rows[i] n + j] x[j] (j = 0 .. n-1 in order) for i < nrows; rows NULL: rows 0 .. nrows-1 */
void ge_rows_times(const double *a, const int *rows, int nrows, int n, const double *x, double *out);

/* solve m x m (row major, overwritten) times x = b in place of b (partial pivoting). 0, or -1 where a
 * pivot is zero or not finite (singular) */
int ge_solve(double *mx, double *b, int m);

#endif
