/* GearPairSimulator (gearte_physics/dynamics.py) in C99: the transition tables of every (h, contact
 * configuration, rotation direction) the run meets, built by exact_step.c exactly as exact_step.Tables
 * and registered for the step kernel as kernel.bind_tables / KernelDriver._kregister do; initialise
 * (mesh_model.equilibrium_state, the configuration that fits it, the excitation); step (the kernel's
 * gk_step and the loop of KernelDriver._kernel_after over its return codes); output_values
 * (gk_outputs); get_state / check_state / set_state with every slot validated before anything
 * changes. The model is a read-only view (GpModelView), filled by pair_model.c's gp_model_new in the FMU,
 * or from Python's MeshModel and kernel.ModelKernel through ctypes by the tests. Everything an instance
 * has is its own (no globals): instances are independent across threads. No FMI here. */
#ifndef GEARTE_SIMULATOR_H
#define GEARTE_SIMULATOR_H

#include <stddef.h>
#include <stdint.h>

#include "../../gearte_physics/_kernel/step_kernel.h"
#include "mesh_model.h"

#define GS_N_CONFIGS 17          /* contact configurations 0..15 and BACK (16) */
#define GS_N_ENERGY 10           /* energy.ENERGY_NAMES */
#define GS_HEAD 10               /* dynamics.HEAD_NAMES */
#define GS_RING_STEPS 20         /* stepping._RING_STEPS */
#define GS_OMEGA_LIMIT 1e4       /* dynamics._OMEGA_LIMIT (rad/s) */
#define GS_THETA_LIMIT 1e9       /* dynamics.THETA_LIMIT_RAD (rad) */
#define GS_MAX_STEP_S 1e-2       /* dynamics._MAX_STEP_S */
#define GS_MSG 512               /* the message buffer (bytes) */

/* What the simulator reads of a model (MeshModel), nothing owned. */
typedef struct {
    const gk_model *M;           /* the kernel's model (kernel.ModelKernel): segments, node grid, slots, ... */
    const GmMatrices *mat;       /* A0, AK, Af, Afp, Afg, C_bearing, C_obs, scale (mesh_model.c) */
    const GmLayout *lay;         /* n, drive-line indices, w0, n_obs, two_way */
    const double *obs_A, *obs_B; /* the chain's A_h (n_obs x n_obs), B_h (n_obs x 4): a one-way chain's
                                  * steady start (equilibrium_state); NULL without a chain */
    const double *seg_b;         /* per segment phi_b (MeshModel.segments[g][2]) */
    int64_t seg_per_period;      /* MeshModel.seg_per_period */
    /* per configuration c (16 = BACK) MeshModel.node_coefficients(c) concatenated over the segments
     * (M->node_off): K, Kf, Kfp, Kfg (mu applied, forward friction) */
    const double *coef[GS_N_CONFIGS][4];
} GpModelView;

typedef struct GsTables GsTables;       /* one exact_step.Tables */

/* The tables' byte bound of an instance (GsSim.table_bound_bytes; gs_set_table_bound): the tables of
 * the step sizes an instance is not using leave, least recently used first, once all its tables
 * together hold more. A fixed bound, not an FMU parameter: the bound changes memory and time, never a
 * result (tables that left are rebuilt bit for bit when needed), and the pythonfmu build's bound is
 * process-wide (GEARTE_TABLE_CACHE_MB), which no per-instance parameter could mean. */
#define GS_TABLE_BOUND_BYTES 256e6
/* registries kept (the tables "in use", never evicted): the current (h, direction) and the one before
 * (a communication step that is not a multiple of the nominal step alternates between two h) */
#define GS_N_REGS 2

typedef struct {
    double h;
    int direction;
    int used;                    /* 1: this slot holds a registry */
    uint64_t last_use;           /* the instance's use counter when last made current */
    const gk_tables *reg[GS_N_CONFIGS];  /* the kernel's registry for (h, direction) */
} GsRegistry;

typedef struct {
    GpModelView V;
    int n;
    double step_s, max_angle;
    double *z;                   /* the state (n) */
    double S[GK_S_SIZE];         /* the kernel's scalars: segment, base, configuration, clock, ... */
    double out[GK_N_OUT];
    double time, K_last, energy[GS_N_ENERGY];
    int initialised;
    double h_cur;                /* the current tables' h and direction */
    int dir_cur;
    GsTables **tabs;             /* every Tables built: (h, config, direction) */
    size_t n_tabs, cap_tabs;
    GsRegistry regs[GS_N_REGS];  /* the kernel's registries of the last GS_N_REGS (h, direction) used */
    double table_bound_bytes;    /* GS_TABLE_BOUND_BYTES unless set (gs_set_table_bound) */
    size_t table_bytes;          /* every Tables' resident estimate (its built blocks and small arrays) */
    uint64_t use_count;          /* the use counter (least recently used first) */
    uint64_t builds, evictions;  /* Tables built, Tables evicted for the bound */
    gk_sim sim;
    double *work;                /* table building's scratch */
    size_t work_size;
    char msg[GS_MSG];            /* the last error */
} GsSim;

/* codes of the functions below */
#define GS_OK 0
#define GS_ERROR (-1)            /* a message in sim->msg */

/* A simulator of model view V (copied; the arrays it points to must outlive the simulator) with the
 * tables of (step_s, FULL, forward) built for segment 0. NULL with a message (msg, msg_size) where the
 * model cannot be offered natively (stiff modes: exact_step.h) or memory runs out. */
GsSim *gs_new(const GpModelView *V, double step_s, double max_substep_angle_rad, char *msg, size_t msg_size);
void gs_free(GsSim *s);

/* GearPairSimulator.initialise(omega_in, tau_in, tau_load) (theta_in 0, no TE offset) of a new
 * simulator: on the tables of step_s, forward, whatever the instance stepped before */
int gs_initialise(GsSim *s, double omega_in_rad_s, double tau_in_Nm, double tau_load_Nm);
/* GearPairSimulator.step(tau_in, tau_load, h): GS_OK, or GS_ERROR (the state diverged, a state the
 * kernel refuses, a path not native: the message says which) */
int gs_step(GsSim *s, double tau_in_Nm, double tau_load_Nm, double h_s);
/* GearPairSimulator.output_values into out (GK_N_OUT, dynamics.OUTPUT_NAMES order) */
int gs_outputs(GsSim *s, double *out);

/* GearPairSimulator.get_state's layout: n + GS_HEAD + 15 + GS_N_ENERGY values (no stiff-mode lags:
 * stiff modes are not native) */
size_t gs_state_size(const GsSim *s);
int gs_get_state(const GsSim *s, double *state);
/* check_state: GS_OK, or GS_ERROR naming the first bad value and its range (nothing changes) */
int gs_check_state(GsSim *s, const double *state, size_t size);
/* set_state: check_state, then restore (restoring then stepping reproduces bit for bit) */
int gs_set_state(GsSim *s, const double *state, size_t size);

/* the byte bound of the instance's tables (>= 0; INFINITY: unbounded), applied now; GS_ERROR for a bad value */
int gs_set_table_bound(GsSim *s, double bytes);
/* stats[0..5]: the tables' resident estimate (bytes), the bound (bytes), Tables alive, built, evicted,
 * the resident estimate of those in use (in a kept registry) */
void gs_table_stats(const GsSim *s, double *stats);

const char *gs_message(const GsSim *s);
double gs_time(const GsSim *s);
int gs_config(const GsSim *s);

#endif
