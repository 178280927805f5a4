/* GearPair as a native FMU: a port of the pythonfmu slave gearte_build/slaves/GearPair.py. The model is
 * pair_model.c's (the slave's setup: the effective preset, the fault, the tip relief, the housing chain,
 * GearPairParameters.from_preset and MeshModel), the dynamics simulator.c's (GearPairSimulator); doStep
 * advances in nominal 1e-4 s substeps plus a remainder exactly as the slave's step / _substeps. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu.h"
#include "presets.h"

#define STEP_S 1e-4                  /* the simulator's nominal step (the slave's STEP_S) */
#define STEP_TOL_S 1e-12             /* the slave's _STEP_TOL_S */
#define MAX_SUBSTEP_ANGLE_RAD 0.02   /* GearPairSimulator's default */

const char *const MODEL_STATE_NAMES[N_MODEL_STATE] = {"simulator state length"};

int model_check_parameters(const double *v, char *why, size_t n) {
    (void)v;
    (void)why;
    (void)n;
    return 0; /* the slave's rules are the table's (MODEL_PARAMETER_RULES); the rest is setup's */
}

static void built_free(GpBuilt *b) {
    gs_free(b->sim);
    gp_model_free(b->model);
    memset(b, 0, sizeof *b);
}

void model_reset(Instance *inst) {
    ModelData *m = &inst->m;
    m->set_up = 0;
    m->h_host = STEP_S;
    m->n_sub = 1.0;
    m->r_sub = 0.0;
}

void model_free(Instance *inst) {
    built_free(&inst->m.cur);
    built_free(&inst->m.pending);
}

static const char *text(const char (*str)[GV_STRING_SIZE], int vr) { return str[fmu_string_slot(vr)]; }

/* GpSettings of parameter values v and Strings str */
static void settings(const double *v, const char (*str)[GV_STRING_SIZE], GpSettings *s) {
    memset(s, 0, sizeof *s);
    s->preset = text(str, VR_preset);
    s->preset_id = (int)v[VR_preset_id];
    s->fault = text(str, VR_fault);
    s->fault_class = (int)v[VR_fault_class];
    s->fault_severity = v[VR_fault_severity];
    s->fault_tooth = (int)v[VR_fault_tooth];
    s->omega_in_start = v[VR_omega_in_start];
    s->mu = v[VR_mu];
    s->zeta_mesh = v[VR_zeta_mesh];
    s->points_per_mesh = (int)v[VR_points_per_mesh];
    s->runout_p = v[VR_runout_p];
    s->runout_phase_p = v[VR_runout_phase_p];
    s->runout_g = v[VR_runout_g];
    s->runout_phase_g = v[VR_runout_phase_g];
    s->module = v[VR_module];
    s->z_p = (int)v[VR_z_p];
    s->z_g = (int)v[VR_z_g];
    s->pressure_angle = v[VR_pressure_angle];
    s->addendum_coef = v[VR_addendum_coef];
    s->clearance_coef = v[VR_clearance_coef];
    s->width_p = v[VR_width_p];
    s->width_g = v[VR_width_g];
    s->bore_radius_p = v[VR_bore_radius_p];
    s->bore_radius_g = v[VR_bore_radius_g];
    s->E = v[VR_E];
    s->nu = v[VR_nu];
    s->density = v[VR_density];
    s->I_p = v[VR_I_p];
    s->I_g = v[VR_I_g];
    s->m_p = v[VR_m_p];
    s->m_g = v[VR_m_g];
    s->k_bearing = v[VR_k_bearing];
    s->c_bearing = v[VR_c_bearing];
    s->J_shaft_in = v[VR_J_shaft_in];
    s->J_shaft_out = v[VR_J_shaft_out];
    s->backlash = v[VR_backlash];
    s->k_shaft_in = v[VR_k_shaft_in];
    s->k_shaft_out = v[VR_k_shaft_out];
    s->tip_relief_p = v[VR_tip_relief_p];
    s->tip_relief_length_p = v[VR_tip_relief_length_p];
    s->tip_relief_g = v[VR_tip_relief_g];
    s->tip_relief_length_g = v[VR_tip_relief_length_g];
    s->tip_relief_shape = (int)v[VR_tip_relief_shape];
    s->accuracy_grade = (int)v[VR_accuracy_grade];
    s->pinion_specimen = (int)v[VR_pinion_specimen];
    s->gear_specimen = (int)v[VR_gear_specimen];
    s->housing = (int)v[VR_housing];
    s->housing_modes = text(str, VR_housing_modes);
    s->mounting = (int)v[VR_mounting];
}

/* b was built from parameters (v, str) */
static int built_for(const GpBuilt *b, const double *v, const char (*str)[GV_STRING_SIZE]) {
    int vr;
    if (!b->sim) return 0;
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const gv_variable *var = &MODEL_VARIABLES[vr];
        if (var->causality != GV_PARAMETER) continue;
        if (var->type == GV_STRING) {
            int k = fmu_string_slot(vr);
            if (strcmp(b->str[k], str[k]) != 0) return 0;
        } else if (b->v[vr] != v[vr]) {
            return 0;
        }
    }
    return 1;
}

/* the model and simulator of parameters (v, str) into b: 0, or 1 with why (the refusal, naming the
 * parameter, or saying what is not native) */
static int build(GpBuilt *b, const double *v, const char (*str)[GV_STRING_SIZE], char *why, size_t n) {
    GpSettings st;
    GpModelView view;
    const GpInfo *info;
    const GmParams *gp;
    int c, vr;
    built_free(b);
    settings(v, str, &st);
    b->model = gp_model_new(&st, GS_OMEGA_LIMIT, GS_THETA_LIMIT, why, n);
    if (!b->model) return 1;
    if (gp_check_stiff(b->model, STEP_S, why, n)) { /* stiff modes: refused now, never at a later table */
        built_free(b);
        return 1;
    }
    info = gp_info(b->model);
    gp = gp_mesh_params(b->model);
    memset(&view, 0, sizeof view);
    view.M = gp_kernel_model(b->model);
    view.mat = gp_matrices(b->model);
    view.lay = gp_layout(b->model);
    view.obs_A = gp->n_obs ? gp->obs_A : NULL;
    view.obs_B = gp->n_obs ? gp->obs_B : NULL;
    view.seg_b = gp_seg_b(b->model);
    view.seg_per_period = info->seg_per_period;
    for (c = 0; c < GS_N_CONFIGS; c++)
        if (gp_node_coefficients(b->model, c, &view.coef[c][0], &view.coef[c][1], &view.coef[c][2], &view.coef[c][3])) {
            snprintf(why, n, "internal error: no node coefficients of contact configuration %d", c);
            built_free(b);
            return 1;
        }
    b->sim = gs_new(&view, STEP_S, MAX_SUBSTEP_ANGLE_RAD, why, n);
    if (!b->sim) {
        built_free(b);
        return 1;
    }
    for (vr = 0; vr < N_VARIABLES; vr++)
        if (MODEL_VARIABLES[vr].causality == GV_PARAMETER && MODEL_VARIABLES[vr].type != GV_STRING) b->v[vr] = v[vr];
    memcpy(b->str, str, sizeof b->str);
    return 0;
}

/* the simulator's outputs into the variables (the slave's _put) */
static void put_outputs(Instance *inst, const double *o) {
    static const int real_vr[GK_N_OUT] = {
        VR_omega_in, VR_omega_out, VR_theta_in, VR_theta_out, VR_TE, VR_DTE, VR_TE_angle, VR_x_p, VR_y_p, VR_x_g,
        VR_y_g, VR_ax_p, VR_ay_p, VR_ax_g, VR_ay_g, VR_k_mesh, VR_F_mesh, VR_contact, VR_theta_p, VR_theta_g,
        VR_omega_p, VR_omega_g, VR_F_bx_p, VR_F_by_p, VR_F_bx_g, VR_F_by_g, VR_a_housing};
    int k;
    for (k = 0; k < GK_N_OUT; k++) inst->v[real_vr[k]] = o[k];
    V(contact) = (double)(int)o[17];
}

int model_setup(Instance *inst, char *why, size_t n) {
    ModelData *m = &inst->m;
    double out[GK_N_OUT];
    const char (*str)[GV_STRING_SIZE] = (const char (*)[GV_STRING_SIZE])inst->str;
    m->set_up = 0;
    if (!built_for(&m->cur, inst->v, str)) {
        if (built_for(&m->pending, inst->v, str)) { /* built by model_check_state for a restored state */
            built_free(&m->cur);
            m->cur = m->pending;
            memset(&m->pending, 0, sizeof m->pending);
        } else if (build(&m->cur, inst->v, str, why, n)) {
            return 1;
        }
    }
    if (gs_initialise(m->cur.sim, V(omega_in_start), V(tau_in), V(tau_load)) || gs_outputs(m->cur.sim, out)) {
        snprintf(why, n, "%s", gs_message(m->cur.sim));
        return 1;
    }
    put_outputs(inst, out);
    m->set_up = 1;
    m->h_host = STEP_S;
    m->n_sub = 1.0;
    m->r_sub = 0.0;
    return 0;
}

void model_outputs_before_init(Instance *inst) {
    /* the slave's get_real before exitInitializationMode: the speeds show the start speed */
    int id = (int)V(preset_id), zp, zg;
    const gp_preset *p = id == 0 ? gp_preset_by_name(fmu_string(inst, VR_preset)) : gp_preset_at(id - 1);
    V(omega_in) = V(omega_in_start);
    V(contact) = 1.0; /* the slave's start: drive flank */
    if (!p) return; /* a bad preset is reported at exitInitializationMode */
    zp = V(z_p) != 0.0 ? (int)V(z_p) : p->pair.pinion.teeth;
    zg = V(z_g) != 0.0 ? (int)V(z_g) : p->pair.gear.teeth;
    if (zg > 0) V(omega_out) = V(omega_in_start) * zp / zg;
}

/* the slave's _substeps: h = n nominal steps + a remainder r (0 or in (0, STEP_S), rounded to 1 ps) */
static void substeps(double h, double *n_out, double *r_out) {
    double n = nearbyint(h / STEP_S), r;
    char buf[64];
    if (fabs(h - n * STEP_S) <= STEP_TOL_S * (n > 1.0 ? n : 1.0)) {
        *n_out = n;
        *r_out = 0.0;
        return;
    }
    n = trunc(h / STEP_S);
    snprintf(buf, sizeof buf, "%.12f", h - n * STEP_S); /* Python's round(x, 12): correctly rounded */
    r = strtod(buf, NULL);
    *n_out = n;
    *r_out = r > 0.0 ? r : 0.0;
}

int model_step(Instance *inst, double t, double h, char *why, size_t n) {
    ModelData *m = &inst->m;
    GsSim *sim = m->cur.sim;
    double out[GK_N_OUT], k;
    (void)t;
    if (!m->set_up || !sim) {
        snprintf(why, n, "the model is not initialised");
        return 1;
    }
    if (h != m->h_host) {
        m->h_host = h;
        substeps(h, &m->n_sub, &m->r_sub);
    }
    for (k = 0; k < m->n_sub; k++)
        if (gs_step(sim, V(tau_in), V(tau_load), STEP_S)) {
            snprintf(why, n, "%s", gs_message(sim));
            return 1;
        }
    if (m->r_sub > 0.0 && gs_step(sim, V(tau_in), V(tau_load), m->r_sub)) {
        snprintf(why, n, "%s", gs_message(sim));
        return 1;
    }
    if (gs_outputs(sim, out)) {
        snprintf(why, n, "%s", gs_message(sim));
        return 1;
    }
    put_outputs(inst, out);
    return 0;
}

void model_get_state(const Instance *inst, double *s) {
    const ModelData *m = &inst->m;
    memset(s, 0, N_MODEL_STATE * sizeof *s);
    if (!m->set_up || !m->cur.sim) return;
    s[0] = (double)gs_state_size(m->cur.sim);
    gs_get_state(m->cur.sim, s + 1);
}

int model_check_state(Instance *inst, const double *v, const char (*str)[GV_STRING_SIZE], int phase, int params_valid,
                      const double *s, char *why, size_t n) {
    ModelData *m = &inst->m;
    GpBuilt *b;
    double len = s[0];
    int k;
    if (len == 0.0) {
        for (k = 1; k < N_MODEL_STATE; k++)
            if (s[k] != 0.0) {
                snprintf(why, n, "the state has no simulator state (length 0) but a value in its slot %d", k);
                return 1;
            }
        if (phase == PHASE_STEPPING) {
            snprintf(why, n, "a stepping state must carry the simulator state (its length is 0)");
            return 1;
        }
        return 0;
    }
    if (phase != PHASE_STEPPING) {
        snprintf(why, n, "only a stepping state carries a simulator state (its length must be 0, got %.17g)", len);
        return 1;
    }
    if (!params_valid) {
        snprintf(why, n, "the state's parameters are refused");
        return 1;
    }
    if (!(len >= 1.0 && len <= N_MODEL_STATE - 1 && len == floor(len))) {
        snprintf(why, n, "the state's simulator state length must be an integer in [1, %d], got %.17g", N_MODEL_STATE - 1,
                 len);
        return 1;
    }
    for (k = 1 + (int)len; k < N_MODEL_STATE; k++)
        if (s[k] != 0.0) {
            snprintf(why, n, "the state's slot %d after the simulator state must be 0", k);
            return 1;
        }
    if (built_for(&m->cur, v, str)) {
        b = &m->cur;
    } else {
        if (!built_for(&m->pending, v, str)) {
            char msg[GS_MSG];
            if (build(&m->pending, v, str, msg, sizeof msg)) {
                snprintf(why, n, "the state's parameters are refused: %s", msg);
                return 1;
            }
        }
        b = &m->pending;
    }
    if (gs_check_state(b->sim, s + 1, (size_t)len)) {
        snprintf(why, n, "%s", gs_message(b->sim));
        return 1;
    }
    return 0;
}

void model_set_state(Instance *inst, const double *s) {
    ModelData *m = &inst->m;
    if (s[0] == 0.0) return;
    if (!m->cur.sim || gs_set_state(m->cur.sim, s + 1, (size_t)s[0])) {
        inst->step_failed = 1;
        fmu_log_error(inst, "setFMUstate: the simulator state could not be restored: %s",
                      m->cur.sim ? gs_message(m->cur.sim) : "no model");
        return;
    }
    m->set_up = 1;
}

int model_check_outputs(const double *v, const double *s, char *why, size_t n) {
    /* the simulator's own bounds (gs_check_state): pinion speed within GS_OMEGA_LIMIT and angle within
     * GS_THETA_LIMIT, the gear's at most z_p / z_g <= 200 (the teeth's declared ranges) times them; every
     * other output (displacements, accelerations, forces, stiffness, SI) within 1e12, the bound of the
     * simulator's unbounded state slots */
    static const int speeds[] = {VR_omega_in, VR_omega_out, VR_omega_p, VR_omega_g};
    static const int angles[] = {VR_theta_in, VR_theta_out, VR_theta_p, VR_theta_g, VR_TE_angle};
    static const int others[] = {VR_TE, VR_DTE, VR_x_p, VR_y_p, VR_x_g, VR_y_g, VR_ax_p, VR_ay_p, VR_ax_g, VR_ay_g,
                                 VR_k_mesh, VR_F_mesh, VR_F_bx_p, VR_F_by_p, VR_F_bx_g, VR_F_by_g, VR_a_housing};
    const double ratio = 200.0;
    size_t k;
    (void)s;
    for (k = 0; k < sizeof speeds / sizeof speeds[0]; k++)
        if (fmu_output_problem(v, speeds[k], GS_OMEGA_LIMIT * ratio, "the simulator's speed bound times 200", why, n))
            return 1;
    for (k = 0; k < sizeof angles / sizeof angles[0]; k++)
        if (fmu_output_problem(v, angles[k], (GS_THETA_LIMIT + 2.0 * 6.283185307179586) * ratio,
                               "the simulator's angle bound times 200", why, n))
            return 1;
    for (k = 0; k < sizeof others / sizeof others[0]; k++)
        if (fmu_output_problem(v, others[k], 1e12, "the simulator's bound of its unbounded slots", why, n)) return 1;
    return 0;
}
