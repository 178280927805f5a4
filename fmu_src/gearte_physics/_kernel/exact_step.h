/* The numerical core of the exact stepper's tables (gearte_physics/exact_step.py) in C99, used by both
 * builds (exact_step.Tables through the kernel's library, the native GearPair's simulator.c): expm_batch
 * (scaling and squaring, Taylor order 14 after scaling the batch's largest 1-norm below 0.25, the same
 * operations in the same order), balance_pow2 (Parlett-Reinsch balancing by powers of two, no
 * permutation), and Tables._levels (one exponential at the quantum h/64, then squaring to h/32 ...
 * h/2, unscaled). expm_batch itself and the product of the small matrices (ge_expm_batch, ge_matmul)
 * are gearte_physics/_kernel/expm.c's, shared with the step kernel. The system matrices
 * (system_matrices.h) are MeshModel's, or the native mesh_model.c's.
 * No FMI here. */
#ifndef GEARTE_EXACT_STEP_H
#define GEARTE_EXACT_STEP_H

#include <stddef.h>

#include "system_matrices.h"
/* ge_matmul, ge_expm_batch (expm_batch): the step kernel's and these tables' one source */
#include "expm.h"

#define GE_N_LEVELS 7 /* exact_step.N_LEVELS: table durations h/2 ... h/64 */

/* numpy's pairwise sum (np.sum) of n values at stride `stride`: the same additions in the same order */
double ge_np_sum(const double *v, size_t n, size_t stride);
/* balance_pow2: d[0..n) (powers of two) balancing |M| (row major n x n) */
void ge_balance_pow2(const double *m, int n, int max_sweeps, double *d, double *work);

/* Tables._levels: levels[lv] (lv = 1 .. GE_N_LEVELS-1, each batch n n doubles) = the unscaled
 * transition matrices exp(A tq 2^(N_LEVELS-1-lv)) of the balanced matrices abal (batch n n) at the
 * quantum tq, unscale[i n + j] = s_i / s_j; levels[0] unused. work: 4 batch n n + n n doubles. */
void ge_levels(const double *abal, size_t batch, int n, double tq, const double *unscale, double **levels,
               double *work);


#define GE_BOUNDARY_ORDER 7        /* exact_step._BOUNDARY_ORDER: Taylor order of the boundary remainders */
#define GE_T_STACK_MAX_BYTES 8e6   /* exact_step.T_STACK_MAX_BYTES: largest per-node Taylor stack kept */

/* What Tables.__init__ decides for one configuration and direction from a sample of its nodes */
typedef struct {
    int n;               /* states */
    size_t N;            /* nodes (the blocks' nodes, concatenated) */
    double h, tq;        /* base substep and the quantum h / 2^(GE_N_LEVELS - 1) (s) */
    double omega_max;    /* the sample's spectral radius (1/s) */
    int taylor_ok;       /* tq omega_max < 0.5: the boundary Taylor tables are accurate */
    int nt;              /* terms of the per-node Taylor stack (0: none kept) */
    int same;            /* free flight: every sampled matrix equal, one exponential for all nodes */
    int stiff;           /* real modes faster than 5/h seen: their slow-manifold projection is not native */
    double *state_scale; /* n (the caller's buffer): the exponentials' state scaling s */
} GeTablesInfo;

/* A = A0 + K AK + Kf Af + Kfp Afp + Kfg Afg (MeshModel.matrices) for one coefficient set */
void ge_system_matrix(const GmMatrices *mm, int n, double K, double Kf, double Kfp, double Kfg, double *out);

/* Tables.__init__: the sample of nodes (every max(1, N / 16)-th), its spectral radius (ge_eigvals),
 * the state scaling s = mm.scale balance_pow2(...), taylor_ok, the Taylor stack's order, free flight's
 * single exponential. K, Kf, Kfp, Kfg: the N nodes' coefficients (forward friction; direction < 0
 * reverses it). work: 4 n n + 3 n doubles. 0; 1 where the sample has stiff real modes (info->stiff,
 * and a message: not native); -1 with a message for a non-finite coefficient or h, or where an
 * eigenvalue iteration did not converge. */
int ge_tables_init(const GmMatrices *mm, int n, const double *K, const double *Kf, const double *Kfp,
                   const double *Kfg, size_t N, int direction, double h, int free_config, GeTablesInfo *info,
                   double *work, char *msg, size_t msg_size);

/* Tables._ensure for the block of nodes [a, b): its system matrices into A (N n n), the boundary
 * Taylor tables R_start, R_end ((GE_BOUNDARY_ORDER + 1) n n each: (q A_b)^k / k!), the per-node
 * Taylor stack into T_stack (N nt n n; NULL or nt = 0: none) and the transition matrices of levels
 * 1 .. GE_N_LEVELS-1 into Phi[lv] (N n n each). work: 6 (b - a) n n + 3 n n doubles. */
void ge_tables_block(const GmMatrices *mm, const GeTablesInfo *info, const double *K, const double *Kf,
                     const double *Kfp, const double *Kfg, int direction, size_t a, size_t b, double *A,
                     double *R_start, double *R_end, double *T_stack, double **Phi, double *work);

#endif
