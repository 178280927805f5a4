/* The system matrices of the mesh model (gearte_physics/mesh_model.py, MeshModel's A0, AK, Af, Afp, Afg,
 * C_bearing, C_obs, seat rows, mass/damping/w rows, scale): the struct the native model builder
 * (gearte_native/GearPair/mesh_model.c) fills and the exact step's tables (exact_step.c) read, in
 * buffers the caller sizes from the layout (row major): A0, AK, Af, Afp, Afg n x n; C_bearing 4 x n;
 * C_obs n_obs_out x n (may be NULL if n_obs_out = 0); seat_rows 8 x n; m_row, md_row, w_row, scale n;
 * beta (s) the mesh damping's c = beta k. A = A0 + K AK + Kf Af + Kfp Afp + Kfg Afg. */
#ifndef GEARTE_SYSTEM_MATRICES_H
#define GEARTE_SYSTEM_MATRICES_H

typedef struct {
    double *A0, *AK, *Af, *Afp, *Afg, *C_bearing, *C_obs, *seat_rows, *m_row, *md_row, *w_row, *scale;
    double beta_s;
} GmMatrices;

#endif
