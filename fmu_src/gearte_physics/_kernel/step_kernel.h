/* step_kernel.h: the shared facts of the step kernel (step_kernel.c), for its callers in C.
 *
 * The kernel is called through ctypes by gearte_physics/kernel.py (whose ctypes layouts and S_*
 * indices mirror this file; gk_abi() checks the struct sizes) and by a native GearPair FMU with no
 * Python behind it. The kernel's stamp (gk_source_sha256) is the SHA-256 of this file's bytes followed
 * by step_kernel.c's, expm.h's and expm.c's bytes (the exact exponential it shares with the native
 * tables), so an edit of any makes a built binary stale.
 */
#ifndef GEARTE_STEP_KERNEL_H
#define GEARTE_STEP_KERNEL_H

#include <stdint.h>

/* state layout (mesh_model) */
enum { XP, YP, XG, YG, U, TH, VXP, VYP, VXG, VYG, VU, OM, TIN, TLOAD, E0, E1, E2 };
/* contact configurations (contact) */
#define FREE 0
#define FULL 3
#define BACK 16

/* the simulator's scalars in S */
enum {
    GK_S_G = 0, GK_S_BASE, GK_S_CONFIG, GK_S_CLOCK, GK_S_LAG_TAU, GK_S_RING, GK_S_FAST_CONTACT,
    GK_S_EXC_ON, GK_S_EXC = 8,          /* 15 values: slot j (e, e', e'') at 8 + 3 j, back flank at 20 */
    GK_S_EXC_PRES = 23,                 /* 4 flags: slot j's polynomial present */
    GK_S_LV = 27, GK_S_K = 28,          /* out: substep level and index handed back to Python */
    GK_S_MAX_ANGLE = 29,                /* in: max_substep_angle_rad */
    GK_S_CHANGED = 30,                  /* out: segment, configuration or tables changed (careful path) */
    GK_S_USE_CAREFUL = 31,              /* in: run the careful path in C too (1) or hand it back (0) */
    GK_S_NEED_CFG = 32, GK_S_NEED_G = 33,   /* out (GK_TABLES): the tables the careful path needs */
    GK_S_TAU_IN = 34, GK_S_TAU_LOAD = 35, GK_S_H = 36,   /* in: the step's inputs and size */
    GK_S_K0 = 37, GK_S_LV_IN = 38, GK_S_MODE = 39,       /* in: where gk_step starts (see there) */
    GK_S_SIZE = 40
};

/* return codes of gk_step. With S[GK_S_USE_CAREFUL] = 1 the kernel runs every step by itself except
 * where the tables carry stiff modes (has_stiff: their slow-manifold projection and lags are Python's):
 * GK_CAREFUL there. (Where a Taylor series is not accurate, !taylor_ok or a remainder with |r| omega_max
 * > 1, the kernel takes exact exponentials itself, expm.c, as stepping.py does.) GK_TABLES and GK_SWITCH
 * ask the caller for tables and change nothing it must redo. */
#define GK_DONE 0          /* the step is complete */
#define GK_CAREFUL 1       /* substep S[GK_S_K] of level S[GK_S_LV] needs the careful path, then the rest
                            * (stiff modes; gk_model.scale NULL where an exact exponential is needed; or
                            * S[GK_S_USE_CAREFUL] = 0) */
#define GK_PYTHON 2        /* nothing done: the current configuration has no tables in the registry, or
                            * the state is larger than NMAX */
#define GK_NONFINITE 3     /* the step is complete and the state is not finite */
#define GK_OMEGA 4         /* the step is complete and omega_p is out of range */
#define GK_RETRY 5         /* substep S[GK_S_K]: its table index lies before the table's first node by more
                            * than the table's length, where the Python definition fails (IndexError) */
#define GK_PYREST 6        /* (no longer returned) */
#define GK_SWITCH 8        /* nothing done: non-finite inputs, or the step needs other tables (h, direction) */
#define GK_BADSTATE 9      /* nothing done: the state is not one the model can have (reason in S[GK_S_K]) */
#define GK_TABLES 7        /* substep S[GK_S_K] needs the tables of configuration S[GK_S_NEED_CFG] built for
                            * segment S[GK_S_NEED_G]: the caller builds them and retries (mode 2), so which
                            * path runs a substep never depends on what was built before */

typedef struct {
    int64_t n, n_seg, z1, n_err, has_sources, extended, has_runout, has_gap;
    int64_t flex_in, flex_out, a_in, va_in, a_out, va_out, has_obs, corner_n, n_relief;
    double beta, backlash, mu, Rb1, Rb2, P, D, two_pi;
    double runout_p, runout_g, runout_ph_p, runout_ph_g;
    double mp, mg, kp, cp, kg, cg;
    double corner_span, corner_dx, corner_inv_dx, omega_limit, theta_limit;
    const double *relief;       /* n_relief x 4: tip relief per gear (a0, q, C, parabolic), TipRelief.age_terms */
    const int64_t *seg_n;       /* per segment: the mesh period */
    const double *seg_a;        /* per segment: phi_a (local start) */
    const double *seg_start;    /* per segment: absolute start angle within the revolution */
    const double *seg_end;
    const int64_t *seg_slots;   /* 4 per segment */
    const int64_t *seg_has_k;   /* 4 per segment */
    const int64_t *seg_corner, *seg_gap, *nominal;
    const int64_t *node_off;    /* model node grid: offset per segment (n_seg + 1 entries) */
    const double *node_phi;
    const double *slot_k;       /* 4 rows of the concatenated node grid: slot j's stiffness */
    const double *err_coef;     /* n_err x 2 x 4 */
    const double *corner;       /* 6 rows of corner_n + 1: leave G, G1, G2, enter G, G1, G2 */
    const double *c_obs;        /* n */
    const double *c_bear;       /* 4 x n: the bearing forces on the housing (centre - seat), MeshModel.C_bearing */
    /* the broken tooth's gap (contact.GapTable; has_gap): its own P, D, W = P - D, cell size and inverse,
     * gap_n cells; gap: 6 rows of gap_n + 1 values, branch 1 (leave) G, G1, G2, branch 2 (enter) G, G1, G2 */
    int64_t gap_n;
    double gap_P, gap_D, gap_W, gap_dx, gap_inv_dx;
    const double *gap;
    const double *scale;        /* n: MeshModel.scale, the state scaling of the careful path's exact
                                 * exponentials (Stepper._apply_taylor, _boundary_step); NULL: GK_CAREFUL there */
} gk_model;

typedef struct {
    int64_t n_nodes, direction, has_stiff, taylor_ok, nt, nb;
    double h, quantum, omega_max;
    const double *phi[7];       /* transition matrices of levels 1..6 (h/2 .. h/64), N x n x n */
    const double *dphi[5];      /* node differences of levels 1..4 */
    const double *t_stack;      /* per node the Taylor stack (nt n x n), or NULL */
    const int64_t *built;       /* per segment: tables built */
    const int64_t *r_end, *r_start;   /* per segment: address of the boundary Taylor stack (nb n x n) */
    const double *A;            /* system matrices N x n x n */
    const double *K, *Kf;       /* node coefficients (direction applied) */
    const double *seg_start, *seg_invdx, *seg_end;   /* the tables' seginfo */
    const int64_t *seg_mmax, *seg_off;
} gk_tables;

#define GK_N_OUT 27        /* outputs written by gk_outputs (dynamics.OUTPUT_NAMES) */
#define NMAX 128           /* largest state size the kernel takes (else: Python) */
#define TSMAX 26           /* largest Taylor stack order (exact_step: at most 25) */

/* reasons of GK_BADSTATE, in S[GK_S_K] (kernel.BAD_STATE_REASONS) */
enum { BAD_SEGMENT = 1, BAD_CONFIG, BAD_NONFINITE, BAD_THETA, BAD_BASE, BAD_SCALARS, BAD_RESUME };

/* the one argument of gk_step / gk_outputs: a simulator's model, its table registry (per contact
 * configuration 0..15 and BACK at 16, the tables of the step's h and direction, NULL where none) and
 * its buffers: z the state (M->n), S the scalars (GK_S_SIZE), out the outputs (GK_N_OUT) */
typedef struct {
    const gk_model *M;
    const gk_tables *const *reg;
    double *z, *S, *out;
} gk_sim;

/* one step of GearPairSimulator.step (inputs and resume point in S[GK_S_TAU_IN ... GK_S_MODE]);
 * returns a GK_* code */
int64_t gk_step(const gk_sim *sim);
/* GearPairSimulator.output_values into sim->out: 0, or GK_BADSTATE (outputs NaN) */
int64_t gk_outputs(const gk_sim *sim);
/* the struct sizes: sizeof(gk_model) 1e6 + sizeof(gk_tables) 1e3 + sizeof(gk_sim) */
int64_t gk_abi(void);
/* the SHA-256 (hex) of step_kernel.h, step_kernel.c, expm.h and expm.c (in that order) the binary was built from */
const char *gk_source_sha256(void);


/* For a caller in C that initialises the simulator itself (GearPairSimulator.initialise): */
/* MeshModel.slot_excitation + excitation_state at pinion angle th (segment g, mesh cycle `cycle`, pinion
 * acceleration alpha, gear angle and speed thg, omg), ks from pair_stiffness_slope at th's local
 * angle: (E0, E1, E2) into E3 (NaN for a segment or configuration out of range) */
void gk_excitation_state(const gk_model *M, int64_t g, int64_t cycle, int64_t config, double th, double om,
                         double alpha, double thg, double omg, double *E3);
/* Stepper._refresh_excitation(z, book=False, fresh) on sim->z and sim->S with the current
 * configuration's tables: GK_DONE, GK_TABLES (those tables absent or not built for the segment:
 * S[GK_S_NEED_CFG], S[GK_S_NEED_G] say which; nothing changed) or GK_BADSTATE (segment or
 * configuration out of range, reason in S[GK_S_K]) */
int64_t gk_refresh_excitation(const gk_sim *sim, int64_t fresh);
/* the key of the first negative contact function of Stepper._margins at sim->z, `clock` s after the
 * last refresh, or -1 if none: 0..3 ("r", j) loaded pair j releases, 4..7 ("e", j) unloaded pair j
 * engages, 8 ("rb",) the back flank releases, 9 ("eb",) the back flank engages */
int64_t gk_first_negative_margin(const gk_sim *sim, double clock);
/* contact.config_after: the configuration after event `key` (keys as above; another key: config) */
int64_t gk_config_after(int64_t config, int64_t key);
/* Stepper._switch_config(z, new_config, book_as="contact"): ring after an impact or a separation,
 * the excitation refreshed afresh, the fast-contact flag; GK_DONE, GK_TABLES (the new configuration's
 * tables absent or not built for the segment: S[GK_S_NEED_CFG], S[GK_S_NEED_G]; nothing changed) or
 * GK_BADSTATE */
int64_t gk_switch_config(const gk_sim *sim, int64_t new_config);

#endif
