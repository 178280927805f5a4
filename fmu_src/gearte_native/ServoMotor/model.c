/* ServoMotor: the rig's speed-controlled servo, gearte_physics/servo_motor.py in C99.
 *
 * The Python code is the definition (its docstring has the equations and the assumed values): the
 * same floating-point operations in the same order, so the outputs agree with the pythonfmu
 * ServoMotor.fmu to the last bits of libm. The FMI plumbing is src/fmu.c. */
#include <math.h>
#include <string.h>
#include <stdio.h>

#include "fmu.h"

#define TWO_PI 6.283185307179586                /* 2.0 * math.pi */
#define RPM_TO_RAD_S (2.0 * 3.141592653589793 / 60.0) /* servo_motor.RPM_TO_RAD_S */
/* an integrator beyond this was not written by this FMU: refused (N.m) */
#define INTEGRATOR_BOUND_NM 1e9

const char *const MODEL_STATE_NAMES[N_MODEL_STATE] = {"integrator_Nm", "tau_Nm", "angle_rad", "wander_t0_s", "wander_step_index",
                                                          "wander_h_s"};

int model_check_parameters(const double *v, char *why, size_t n) {
    static const int amplitudes[] = {VR_cogging_Nm, VR_ripple_e1_Nm, VR_ripple_e2_Nm, VR_ripple_e6_Nm};
    double lim = v[VR_tau_max_Nm];
    char got[40];
    size_t k;
    if (fabs(v[VR_tau_start_Nm]) > lim) {
        fmu_repr_double(v[VR_tau_start_Nm], got, sizeof got);
        snprintf(why, n, "parameter tau_start_Nm must be within \xc2\xb1tau_max_Nm = \xc2\xb1%g N.m, got %s", lim, got);
        return 1;
    }
    if (!(fabs(v[VR_kp_Nm_s_per_rad] / v[VR_ti_s]) <= 1.79e308)) {
        fmu_repr_double(v[VR_kp_Nm_s_per_rad] / v[VR_ti_s], got, sizeof got);
        snprintf(why, n, "parameters kp_Nm_s_per_rad / ti_s (the integral gain, N.m/rad) must be finite, got %s",
                 got);
        return 1;
    }
    for (k = 0; k < sizeof amplitudes / sizeof amplitudes[0]; k++)
        if (!(v[amplitudes[k]] <= lim)) {
            fmu_repr_double(v[amplitudes[k]], got, sizeof got);
            snprintf(why, n, "parameter %s must be in [0, tau_max_Nm = %g] N.m, got %s",
                     MODEL_VARIABLES[amplitudes[k]].name, lim, got);
            return 1;
        }
    return 0;
}

static int lcm(int a, int b) {
    int x = a, y = b;
    while (y != 0) {
        int t = x % y;
        x = y;
        y = t;
    }
    return a / x * b;
}

/* ServoMotorParameters.ripple_harmonics, then merge_orders: terms of one order added as phasors,
 * one sine per order (ascending), zero terms dropped */
static void ripple_terms(Instance *inst) {
    ModelData *m = &inst->m;
    int p = (int)V(pole_pairs), order[4], i, j, n = 0;
    double amp[4], re[4], im[4], ph = V(ripple_phase_rad);
    double a_in[4];
    int k_in[4];
    k_in[0] = lcm(2 * p, (int)V(slots));
    k_in[1] = p;
    k_in[2] = 2 * p;
    k_in[3] = 6 * p;
    a_in[0] = V(cogging_Nm);
    a_in[1] = V(ripple_e1_Nm);
    a_in[2] = V(ripple_e2_Nm);
    a_in[3] = V(ripple_e6_Nm);
    for (i = 0; i < 4; i++) {
        if (!(a_in[i] > 0.0)) continue;
        for (j = 0; j < n && order[j] != k_in[i]; j++) {
        }
        if (j == n) {
            order[n] = k_in[i];
            re[n] = 0.0;
            im[n] = 0.0;
            n++;
        }
        re[j] = re[j] + a_in[i] * cos(ph);
        im[j] = im[j] + a_in[i] * sin(ph);
    }
    m->n_ripple = 0;
    for (;;) { /* ascending order, |z| > 0 only */
        int best = -1;
        for (j = 0; j < n; j++)
            if (order[j] > 0 && (best < 0 || order[j] < order[best])) best = j;
        if (best < 0) break;
        amp[best] = hypot(re[best], im[best]);
        if (amp[best] > 0.0) {
            m->ripple_order[m->n_ripple] = order[best];
            m->ripple_amp[m->n_ripple] = amp[best];
            m->ripple_phase[m->n_ripple] = atan2(im[best], re[best]);
            m->n_ripple++;
        }
        order[best] = 0;
    }
}

static double ripple_Nm(const ModelData *m, double theta) {
    double total = 0.0;
    int k;
    for (k = 0; k < m->n_ripple; k++) total += m->ripple_amp[k] * sin((double)m->ripple_order[k] * theta + m->ripple_phase[k]);
    return total;
}

static double shaft_torque_Nm(const ModelData *m) {
    return m->n_ripple == 0 ? m->tau_Nm : m->tau_Nm + ripple_Nm(m, m->angle_rad);
}

void model_reset(Instance *inst) { memset(&inst->m, 0, sizeof inst->m); }

void model_free(Instance *inst) { (void)inst; }

int model_setup(Instance *inst, char *why, size_t n) {
    ModelData *m = &inst->m;
    (void)why;
    (void)n;
    m->kp = V(kp_Nm_s_per_rad);
    m->ki = V(kp_Nm_s_per_rad) / V(ti_s);
    m->tc = V(tc_s);
    m->lim = V(tau_max_Nm);
    ripple_terms(inst);
    gw_init(&m->wander, V(wander_rms_rad_s), V(wander_bandwidth_Hz), (uint64_t)V(wander_seed));
    m->h = -1.0;
    m->a = 0.0;
    /* ServoMotor.initialise: steady state at the start torque, the integrator holding it */
    m->integrator_Nm = V(tau_start_Nm);
    m->tau_Nm = V(tau_start_Nm);
    m->angle_rad = 0.0;
    gw_set_time(&m->wander, 0.0);
    m->w_set = V(speed_rpm) * RPM_TO_RAD_S;
    V(tau) = shaft_torque_Nm(m);
    return 0;
}

void model_outputs_before_init(Instance *inst) {
    V(tau) = V(tau_start_Nm); /* the ripple starts at motor angle 0 */
}

int model_step(Instance *inst, double t, double h, char *why, size_t n) {
    ModelData *m = &inst->m;
    double w_ref = V(use_omega_ref) != 0.0 ? V(omega_ref) : m->w_set;
    double omega = V(omega), e, kp_e, i0, i1, lim = m->lim, tc = m->tc, a, tau0, u0, u1, tau1;
    (void)t;
    (void)why;
    (void)n;
    if (h != m->h) {
        m->h = h;
        m->a = exp(-h / m->tc);
    }
    a = m->a;
    e = w_ref - omega;
    if (m->wander.active) e += gw_next(&m->wander, h);
    kp_e = m->kp * e;
    i0 = m->integrator_Nm;
    i1 = i0 + m->ki * e * h;
    tau0 = m->tau_Nm;
    u0 = kp_e + i0;
    u1 = kp_e + i1;
    if (-lim <= u0 && u0 <= lim && -lim <= u1 && u1 <= lim) {
        double r = m->ki * e;
        tau1 = u1 - r * tc + (tau0 - u0 + r * tc) * a;
    } else { /* saturated (or crossing the limit): command on the limit, integrator clamped there */
        double u_sat = u1 > lim ? lim : (u1 < -lim ? -lim : u1);
        if (u1 > lim) {
            double c = i0 > lim - kp_e ? i0 : lim - kp_e; /* max(i0, lim - kp_e) */
            i1 = i1 < c ? i1 : c;                        /* min(i1, ...) */
        } else if (u1 < -lim) {
            double c = i0 < -lim - kp_e ? i0 : -lim - kp_e;
            i1 = i1 > c ? i1 : c;
        }
        tau1 = u_sat + (tau0 - u_sat) * a;
    }
    m->integrator_Nm = i1;
    m->tau_Nm = tau1;
    if (m->n_ripple == 0) {
        V(tau) = tau1;
        return 0;
    }
    m->angle_rad = fmod(m->angle_rad + omega * h, TWO_PI);
    V(tau) = tau1 + ripple_Nm(m, m->angle_rad);
    return 0;
}

void model_get_state(const Instance *inst, double *s) {
    const ModelData *m = &inst->m;
    s[0] = m->integrator_Nm;
    s[1] = m->tau_Nm;
    s[2] = m->angle_rad;
    gw_get_state(&m->wander, s + 3);
}

int model_check_state(Instance *inst, const double *v, const char (*str)[GV_STRING_SIZE], int phase, int params_valid,
                      const double *s, char *why, size_t n) {
    (void)inst;
    (void)str;
    (void)phase;
    /* the lag's output is a convex blend of commands within the limit: |tau| <= tau_max (1e-9 for
     * rounding); before the model is built every slot is 0 or from an earlier run */
    double lim = params_valid ? v[VR_tau_max_Nm] * (1.0 + 1e-9) : INTEGRATOR_BOUND_NM;
    return fmu_slot_problem(s, 0, -INTEGRATOR_BOUND_NM, INTEGRATOR_BOUND_NM, "N.m", why, n) ||
           fmu_slot_problem(s, 1, -lim, lim, "N.m", why, n) ||
           fmu_slot_problem(s, 2, -TWO_PI, TWO_PI, "rad", why, n) || fmu_time_base_problem(s, 3, why, n);
}

void model_set_state(Instance *inst, const double *s) {
    ModelData *m = &inst->m;
    m->integrator_Nm = s[0];
    m->tau_Nm = s[1];
    m->angle_rad = s[2];
    gw_set_state(&m->wander, s + 3);
}

int model_check_outputs(const double *v, const double *s, char *why, size_t n) {
    /* tau = the lag torque (|.| <= tau_max_Nm, model_check_state) + the ripple, a sum of sines of the
     * four amplitudes (1e-9 for rounding) */
    double bound = v[VR_tau_max_Nm] * (1.0 + 1e-9) + v[VR_cogging_Nm] + v[VR_ripple_e1_Nm] + v[VR_ripple_e2_Nm] +
                   v[VR_ripple_e6_Nm];
    (void)s;
    return fmu_output_problem(v, VR_tau, bound, "tau_max_Nm plus the ripple amplitudes", why, n);
}
