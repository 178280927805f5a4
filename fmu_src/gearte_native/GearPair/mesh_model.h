/* The system matrices of the mesh model (gearte_physics/mesh_model.py, MeshModel._build_matrices) in
 * C99: the augmented state's layout, A0 (everything but the mesh), the mesh's rank-one parts AK, Af, Afp,
 * Afg (A = A0 + K AK + Kf Af + Kfp Afp + Kfg Afg), the bearing forces on the housing with the two-way
 * coupled seats, the observer (sensor) chain and its output rows, and the state scaling of the exact
 * step (the chain's states balanced against the mechanical scale). The same operations in the same
 * order as the Python; from a parameter struct (SI units). No FMI here. */
#ifndef GEARTE_MESH_MODEL_H
#define GEARTE_MESH_MODEL_H

#include <stddef.h>

#include "../../gearte_physics/_kernel/system_matrices.h"

/* the augmented state (mesh_model.py: XP ... E2), then the optional blocks */
enum { GM_XP, GM_YP, GM_XG, GM_YG, GM_U, GM_TH, GM_VXP, GM_VYP, GM_VXG, GM_VYG, GM_VU, GM_OM, GM_TIN, GM_TLOAD,
       GM_E0, GM_E1, GM_E2, GM_N_BASE };

typedef struct {
    double mass_pinion_kg, mass_gear_kg, inertia_pinion_kgm2, inertia_gear_kgm2;
    double base_radius_pinion_m, base_radius_gear_m;
    double bearing_stiffness_pinion_N_per_m, bearing_stiffness_gear_N_per_m;
    double bearing_damping_pinion_Ns_per_m, bearing_damping_gear_Ns_per_m;
    double effective_mass_kg, zeta_mesh;
    double k_mean_N_per_m; /* the mean total mesh stiffness over the revolution (gm_k_mean) */
    /* drive line: a side is flexible where its stiffness is > 0 */
    double k_shaft_in_Nm_per_rad, c_shaft_in_Nms_per_rad, inertia_shaft_in_kgm2;
    double k_shaft_out_Nm_per_rad, c_shaft_out_Nms_per_rad, inertia_shaft_out_kgm2;
    /* observer chain dw/dt = A_h w + B_h u (u: the 4 bearing forces), outputs C_h w; none if n_obs = 0.
     * Two-way coupled (obs_S not NULL): the seats move with it, s = S_d w, s' = S_v w (S = [S_d; S_v]) */
    int n_obs, n_obs_out;
    const double *obs_A; /* n_obs x n_obs, row major */
    const double *obs_B; /* n_obs x 4 */
    const double *obs_C; /* n_obs_out x n_obs */
    const double *obs_S; /* 8 x n_obs, or NULL (one-way) */
} GmParams;

/* The layout: n states; the drive-line blocks' indices (-1 where absent); the chain from w0 */
typedef struct {
    int n, a_in, va_in, a_out, va_out, w0, n_obs, n_obs_out, two_way;
} GmLayout;

/* GmMatrices (the matrices, in buffers the caller sizes from the layout): the exact step's tables read it
 * too, so it lives with them in the step kernel's folder */

/* Checks the parameters and gives the layout: 0, or -1 with a message naming the parameter and its
 * range in msg (msg_size bytes). */
int gm_layout(const GmParams *p, GmLayout *lay, char *msg, size_t msg_size);

/* Builds the matrices (gm_layout's checks first); work: n n + n doubles. 0, or -1 with a message. */
int gm_build(const GmParams *p, GmMatrices *out, double *work, char *msg, size_t msg_size);

/* mean over the revolution of the total mesh stiffness: k_pair (rows x 2, N/m) summed per row, then
 * numpy's mean (pairwise sum / rows) */
double gm_k_mean(const double *k_pair, size_t rows);


#endif
