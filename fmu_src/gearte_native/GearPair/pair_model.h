/* From the GearPair FMU's parameter values to everything gearte_physics.mesh_model.MeshModel holds, in
 * C99: the slave's effective_preset / fault_text / tip_relief_options / setup
 * (gearte_build/slaves/GearPair.py), GearPairParameters.from_preset and its checks (mesh_params.py),
 * the tip relief's age terms (tip_relief.py), the pair curves of the mesh stiffness (stiffness.py
 * PairCurves), and MeshModel.__init__: the segments, their gap branch, slots, corner flags and relief
 * flags, the node grid, the slots' stiffness and friction terms, the node coefficients of every contact
 * configuration, k_mean, beta, the system matrices (mesh_model.c), and the flat arrays the step kernel
 * reads (kernel.py ModelKernel: the kernel's gk_model). The same floating-point operations in the same
 * order as the Python; refusals with the Python's messages. No FMI here. */
#ifndef GEARTE_PAIR_MODEL_H
#define GEARTE_PAIR_MODEL_H

#include <stddef.h>
#include <stdint.h>

#include "faults.h"
#include "gaps.h"
#include "housing.h"
#include "geometry.h"
#include "mesh_model.h"
#include "../../gearte_physics/_kernel/exact_step.h"
#include "pair_errors.h"

/* the step kernel's model struct gk_model: the kernel's shared header (its stamp covers it) */
#include "../../gearte_physics/_kernel/step_kernel.h"

/* contact configurations (contact.py): bit j = slot j loaded (0..15; FULL = 3 the nominal pairs, ALL_DRIVE
 * = 15 every slot), GP_BACK the back flank (step_kernel.h's FREE, FULL, BACK) */
#define GP_N_SLOTS 4
#define GP_FREE 0
#define GP_FULL 3
#define GP_ALL_DRIVE 15
#define GP_BACK 16
#define GP_N_CONFIGS 17

/* The GearPair FMU's parameter values, one field per variable, named as the variable (Strings as
 * NUL-terminated texts, Enumerations and Integers as int). The FMI layer has checked each against its
 * declared range before gp_model_new (gearte_fmi check_parameters, fmu.c); gp_model_new refuses what
 * the slave's setup refuses, and out-of-range or non-finite values defensively. */
typedef struct {
    const char *preset;   /* "table2" | "rig" (used when preset_id = 0) */
    int preset_id;        /* 0 = the String preset, 1.. = presets.PRESET_NAMES[preset_id - 1] */
    const char *fault;    /* the fault grammar (used when fault_class = 0) */
    int fault_class;      /* 0 = the String fault, 1.. = faults.FAULT_CLASS_FORMS[fault_class - 1] */
    double fault_severity;
    int fault_tooth;
    double omega_in_start; /* not used by the model (the simulator's initial speed) */
    double mu, zeta_mesh;
    int points_per_mesh;
    double runout_p, runout_phase_p, runout_g, runout_phase_g;
    /* 0 = from preset */
    double module;
    int z_p, z_g;
    double pressure_angle, addendum_coef, clearance_coef, width_p, width_g, bore_radius_p, bore_radius_g;
    double E, nu, density, I_p, I_g, m_p, m_g, k_bearing, c_bearing, J_shaft_in, J_shaft_out;
    /* -1 = from preset */
    double backlash, k_shaft_in, k_shaft_out;
    double tip_relief_p, tip_relief_length_p, tip_relief_g, tip_relief_length_g;
    int tip_relief_shape; /* tip_relief.RELIEF_SHAPES index: 0 linear, 1 parabolic */
    int accuracy_grade, pinion_specimen, gear_specimen;
    int housing;               /* 0 off, 1 two-way, 2 one-way */
    const char *housing_modes; /* housing.MODES_GRAMMAR ("" = the default modes), checked whatever housing is */
    int mounting;
} GpSettings;

/* The scalars of the model (MeshModel's attributes of the same meaning). */
typedef struct {
    const char *preset_name;  /* the preset chosen (preset_name()) */
    int z1, z2;               /* teeth */
    int points_per_mesh;
    double Rb1, Rb2;          /* base radii (m) */
    double loa_length;        /* (Rb1 + Rb2) tan(pressure angle) (m) */
    double P, D, dphi;        /* mesh period, double-contact angle, sample spacing P / ppm (rad) */
    double s_A, s_pitch, phi_pitch; /* contact point of a pair at entry, pitch point (m), age at it (rad) */
    double mp, mg, Ip, Ig;    /* masses (kg), inertias (kg m^2) */
    double kp, kg, cp, cg;    /* bearings (N/m, N s/m) */
    double mu, me, k_mean, beta, backlash;
    double zeta_mesh;
    double runout_p, runout_g, runout_ph_p, runout_ph_g;
    int has_runout, has_sources, extended, flex_in, flex_out;
    /* drive line (MeshModel params: the preset's or the parameter's) */
    double k_shaft_in, c_shaft_in, J_shaft_in, k_shaft_out, c_shaft_out, J_shaft_out;
    int n_seg, seg_per_period;
    size_t n_nodes;           /* the node grid's length over all segments */
    int n_relief;             /* tip relief terms (0, 1 or 2 rows of (a0, q, C, parabolic)) */
    double relief[2][4];
    int n_broken;             /* broken pinion teeth (sorted) */
    int broken[GF_MAX_FAULTS];
    int housing;              /* 0, 1 two-way, 2 one-way */
} GpInfo;

typedef struct GpModel GpModel;

/* The model of the FMU's parameter values: NULL and a message (msg_size bytes, cut with "..." if
 * longer) naming the parameter and its allowed range where the slave's setup refuses them (the Python's
 * text), or where a parameter set cannot be offered natively (the JSON fault form of the String fault:
 * faults.c), saying so and why. The housing chain (housing > 0: housing.c) is GmParams' observer. Stiff
 * modes are met only when the simulator builds the tables (exact_step.h ge_tables_init refuses them).
 * omega_limit_rad_s, theta_limit_rad: the kernel struct's (dynamics._OMEGA_LIMIT, THETA_LIMIT_RAD: 1e4,
 * 1e9). Thread-safe (no globals). The FMI layer checks each parameter's declared range first (fmu.c). */
GpModel *gp_model_new(const GpSettings *s, double omega_limit_rad_s, double theta_limit_rad, char *msg,
                      size_t msg_size);
void gp_model_free(GpModel *m);

const GpInfo *gp_info(const GpModel *m);
/* the kernel's struct, every pointer into arrays owned by m (kernel.py ModelKernel) */
const gk_model *gp_kernel_model(const GpModel *m);
/* MeshModel's system matrices: the parameters gm_build took, its layout and matrices (owned by m) */
const GmParams *gp_mesh_params(const GpModel *m);
const GmLayout *gp_layout(const GpModel *m);
const GmMatrices *gp_matrices(const GpModel *m);
/* node_coefficients(config) concatenated over the segments (gp_info n_nodes each; segment g's nodes are
 * node_off[g] .. node_off[g + 1] - 1 of gp_kernel_model): K, Kf, Kfp, Kfg (mu applied; config GP_BACK
 * = 16 has no friction). 0, or -1 for a config outside 0..16. */
int gp_node_coefficients(const GpModel *m, int config, const double **K, const double **Kf, const double **Kfp,
                         const double **Kfg);
/* per slot j < 4 the node arrays of node_slot (k, lam k, lam k s_p, lam k s_g), zeros where the slot is
 * absent (seg_slots says where) */
void gp_slot_terms(const GpModel *m, int slot, const double **k, const double **lk, const double **lks_p,
                   const double **lks_g);
/* the effective geometry, the pinion's faults, the mesh stiffness of the revolution (k_pair: 2 per sample,
 * Z1 ppm samples; bridges 3 Z1 as ms_mesh_stiffness gives them) */
const gg_pair *gp_pair(const GpModel *m);
const gf_fault_set *gp_faults(const GpModel *m);
const double *gp_k_pair(const GpModel *m);
/* the broken tooth's gap table (NULL without a broken tooth), the corner table (NULL unless extended),
 * the pair-error table (NULL for accuracy_grade 0) */
const gt_gap_table *gp_gap_table(const GpModel *m);
const gt_corner_table *gp_corner_table(const GpModel *m);
const gp_error_table *gp_errors(const GpModel *m);
/* per segment its local end phi_b (MeshModel.segments[g][2]; phi_a is gk_model's seg_a) */
const double *gp_seg_b(const GpModel *m);
/* MeshModel.seg_relief: per segment 1 where a nominal drive pair is inside a tip relief over it (the
 * simulator refreshes the excitation in every substep there), else 0 */
const int64_t *gp_seg_relief(const GpModel *m);
/* the housing chain's matrices (HousingChain.observer(): a_housing = C w over the chain's states from
 * gp_layout's w0), NULL with housing = 0 */
const hc_matrices *gp_housing(const GpModel *m);
/* MeshModel.coefficients(g, phi_local, config): (K, Kf, Kfp, Kfg) at local angle phi_local (rad from the
 * start of segment g's mesh period), np.interp on the segment's nodes; 0, or -1 for g or config out of range */
int gp_coefficients(const GpModel *m, int g, double phi_local, int config, double out[4]);
/* MeshModel.pair_stiffness_slope(g, phi): per slot the pair stiffness (N/m) and its slope (N/m/rad) of the
 * node cell holding phi (0, 0 where the slot is absent); 0, or -1 for g out of range */
int gp_pair_stiffness_slope(const GpModel *m, int g, double phi, double k[4], double dk[4]);
/* Tables(mm, h, direction, config)'s node blocks (segments of identical local stretch and coefficients
 * share one) and its stiff-mode test on their sample (exact_step.h ge_tables_init): 0, or 1 with a message
 * saying that the model's real modes faster than 5/h are not available natively (their slow-manifold
 * projection needs eigenvectors), -1 with a message on a numerical failure. gp_check_stiff runs it for
 * every configuration the model can meet (0..15 as its slots allow, the back flank) and both directions
 * with friction (forward only without): what the FMU calls at initialisation with its step h (1e-4 s),
 * so a stiff model is refused there, never at a later table. The test is ge_tables_init's (the sample
 * shows a real mode below -5/h), as the native tables refuse; the Python projects the stiff modes only
 * where every node of the configuration has one and runs the plain tables otherwise (e.g. table2 with
 * zeta_mesh = 2 in configuration 2, which both refuse natively in configuration 3 anyway). */
int gp_stiff_problem(const GpModel *m, double h_s, int direction, int config, char *msg, size_t msg_size);
int gp_check_stiff(const GpModel *m, double h_s, char *msg, size_t msg_size);
/* MeshModel.segment_of(theta_rad): the segment holding theta (mod 2 pi, right-continuous) */
int gp_segment_of(const GpModel *m, double theta_rad);

#endif
