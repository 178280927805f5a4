/* PowderBrake: the rig's magnetic powder brake, gearte_physics/powder_brake.py in C99.
 *
 * The Python code is the definition (its docstring has the equations and the assumed values): the
 * same floating-point operations in the same order, so the outputs agree with the pythonfmu
 * PowderBrake.fmu to the last bits of libm. The FMI plumbing is src/fmu.c. */
#include <math.h>
#include <string.h>
#include <stdio.h>

#include "fmu.h"

#define TWO_PI 6.283185307179586 /* 2.0 * math.pi */
/* PowderBrakeParameters.torque_max_Nm: the largest setpoint, N.m (not an FMU parameter) */
#define TORQUE_MAX_NM 50.0

const char *const MODEL_STATE_NAMES[N_MODEL_STATE] = {"torque_Nm", "angle_rad", "fluctuation",
                                                      "fluctuation_t0_s", "fluctuation_step_index",
                                                      "fluctuation_h_s"};

int model_check_parameters(const double *v, char *why, size_t n) {
    (void)v; /* every rule of PowderBrakeParameters is a range of the variable table */
    (void)why;
    (void)n;
    return 0;
}

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* the brake model for parameters (tres, r1, r2, ph, fl, fbw, seed, ws) at the start torque */
static void build(ModelData *m, double tc, double ws, double tres, double r1, double r2, double ph,
                  double fl_rms, double fbw, double seed, double torque_start) {
    m->tb = tc;
    m->inv_ws = 1.0 / ws;
    m->tmax = TORQUE_MAX_NM;
    m->tres = tres;
    m->rip = r1 > 0.0 || r2 > 0.0;
    m->r1 = r1;
    m->r2 = r2;
    m->ph = ph;
    gw_init(&m->wander, fl_rms, fbw, (uint64_t)seed);
    m->fl = 0.0;
    m->h = -1.0;
    m->a = 0.0;
    /* PowderBrake.initialise */
    m->torque_Nm = torque_start;
    m->angle_rad = 0.0;
    gw_set_time(&m->wander, 0.0);
    m->fl = 0.0;
}

static double output(const ModelData *m, double omega) {
    double t = m->torque_Nm + m->tres;
    if (m->rip) {
        double psi = m->angle_rad;
        t *= 1.0 + m->r1 * sin(psi + m->ph) + m->r2 * sin(2.0 * psi + m->ph);
    }
    if (m->wander.active) t *= 1.0 + m->fl;
    return t * tanh(omega * m->inv_ws);
}

static double start_torque(const Instance *inst) {
    double t = V(use_torque_ref) != 0.0 ? V(torque_ref) : V(torque_Nm);
    return t < 0.0 ? 0.0 : (t > TORQUE_MAX_NM ? TORQUE_MAX_NM : t); /* min(max(t, 0), torque_max) */
}

void model_reset(Instance *inst) { memset(&inst->m, 0, sizeof inst->m); }

void model_free(Instance *inst) { (void)inst; }

int model_setup(Instance *inst, char *why, size_t n) {
    ModelData *m = &inst->m;
    (void)why;
    (void)n;
    build(m, V(time_constant_s), V(omega_smooth_rad_s), V(residual_torque_Nm), V(ripple_1x_frac),
          V(ripple_2x_frac), V(ripple_phase_rad), V(fluctuation_rms_frac), V(fluctuation_bandwidth_Hz),
          V(fluctuation_seed), start_torque(inst));
    V(tau) = output(m, V(omega));
    return 0;
}

void model_outputs_before_init(Instance *inst) {
    /* the model for the present parameters pulled into their declared ranges, a NaN or infinite one read
     * as its start value (PowderBrake slave, _model(clamp=True)): tau is always a defined number */
    ModelData tmp;
#define P(name) fmu_parameter_in_range(inst, VR_##name)
    double t = V(use_torque_ref) != 0.0 ? V(torque_ref) : P(torque_Nm);
    build(&tmp, P(time_constant_s), P(omega_smooth_rad_s), P(residual_torque_Nm), P(ripple_1x_frac),
          P(ripple_2x_frac), P(ripple_phase_rad), P(fluctuation_rms_frac), P(fluctuation_bandwidth_Hz),
          P(fluctuation_seed), clamp(t, 0.0, TORQUE_MAX_NM));
#undef P
    V(tau) = output(&tmp, V(omega));
}

int model_step(Instance *inst, double t, double h, char *why, size_t n) {
    ModelData *m = &inst->m;
    double t_set = V(use_torque_ref) != 0.0 ? V(torque_ref) : V(torque_Nm), omega = V(omega);
    (void)t;
    (void)why;
    (void)n;
    if (h != m->h) {
        m->h = h;
        m->a = exp(-h / m->tb);
    }
    if (t_set < 0.0) /* a setpoint below zero means "off" (the brake cannot drive) */
        t_set = 0.0;
    else if (t_set > m->tmax)
        t_set = m->tmax;
    m->torque_Nm = t_set + (m->torque_Nm - t_set) * m->a;
    if (m->rip) m->angle_rad = fmod(m->angle_rad + omega * h, TWO_PI);
    if (m->wander.active) m->fl = gw_next(&m->wander, h); /* sampled at the step's start */
    V(tau) = output(m, omega);
    return 0;
}

void model_get_state(const Instance *inst, double *s) {
    const ModelData *m = &inst->m;
    s[0] = m->torque_Nm;
    s[1] = m->angle_rad;
    s[2] = m->fl;
    gw_get_state(&m->wander, s + 3);
}

int model_check_state(Instance *inst, const double *v, const char (*str)[GV_STRING_SIZE], int phase, int params_valid,
                      const double *s, char *why, size_t n) {
    (void)inst;
    (void)str;
    (void)phase;
    /* the lag blends setpoints clamped to [0, TORQUE_MAX_NM]; the fluctuation is a sum of
     * GW_N_TONES sines of amplitude rms sqrt(2 / GW_N_TONES) */
    double fl_max = params_valid ? v[VR_fluctuation_rms_frac] * sqrt(2.0 * GW_N_TONES) * (1.0 + 1e-9) : 1.0;
    return fmu_slot_problem(s, 0, 0.0, TORQUE_MAX_NM, "N.m", why, n) ||
           fmu_slot_problem(s, 1, -TWO_PI, TWO_PI, "rad", why, n) ||
           fmu_slot_problem(s, 2, -fl_max, fl_max, "(fraction of the torque)", why, n) || fmu_time_base_problem(s, 3, why, n);
}

void model_set_state(Instance *inst, const double *s) {
    ModelData *m = &inst->m;
    m->torque_Nm = s[0];
    m->angle_rad = s[1];
    m->fl = s[2];
    gw_set_state(&m->wander, s + 3);
}

int model_check_outputs(const double *v, const double *s, char *why, size_t n) {
    /* tau = (lag torque <= TORQUE_MAX_NM + residual) (1 + ripples) (1 + fluctuation) tanh(.): 1e-9 for
     * rounding; the fluctuation's bound as model_check_state's */
    double fl_max = v[VR_fluctuation_rms_frac] * sqrt(2.0 * GW_N_TONES);
    double bound = (TORQUE_MAX_NM + v[VR_residual_torque_Nm]) * (1.0 + v[VR_ripple_1x_frac] + v[VR_ripple_2x_frac]) *
                   (1.0 + fl_max) * (1.0 + 1e-9);
    (void)s;
    return fmu_output_problem(v, VR_tau, bound, "the brake's largest torque with its ripple and fluctuation", why,
                              n);
}
