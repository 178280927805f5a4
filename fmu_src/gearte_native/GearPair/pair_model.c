/* From the GearPair FMU's parameter values to the mesh model (see pair_model.h): the slave's setup
 * (gearte_build/slaves/GearPair.py), GearPairParameters.from_preset / __post_init__ (mesh_params.py),
 * TipRelief (tip_relief.py), PairCurves (stiffness.py), MeshModel.__init__ (mesh_model.py) and
 * ModelKernel (kernel.py), operation for operation. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pair_model.h"
#include "presets.h"
#include "presets_constants.h"
#include "pytext.h"
#include "housing.h"
#include "stiffness.h"

#define PI 3.141592653589793 /* math.pi */
#define WHY 2048             /* the internal message buffer (the longest message is ~600 characters) */
#define MAX_LOCAL 8          /* segment boundaries per mesh period: 0, D, the gap's kink, 2 relief kinks, pitch */

struct GpModel {
    GpInfo info;
    char preset_name[32];
    gg_pair pair;
    gf_fault_set faults;
    double *k_total, *k_pair, *bridges;
    /* PairCurves: per tooth the nodes of its one piece (healthy / cracked), or its bridge (broken) */
    int n_samp;
    double *curve_phi; /* n_samp + 1 */
    double *curve_k;   /* z1 (n_samp + 1) */
    int *tooth_broken; /* z1 */
    /* the segments (kernel layout) */
    int64_t *seg_n, *seg_slots, *seg_has_k, *seg_corner, *seg_gap, *nominal, *node_off, *seg_relief;
    double *seg_a, *seg_b, *seg_start, *seg_end;
    double *node_phi;
    double *slot_terms; /* [slot][term][node] */
    double *slot_k;     /* [slot][node] */
    double *coef;       /* [config][term][node] */
    double relief_rows[8], zeros8[8];
    gp_error_table errors;
    int has_errors;
    gt_gap_table *gap;
    gt_corner_table *corner;
    double *corner_rows;
    double *gap_rows;
    GmParams gmp;
    GmLayout lay;
    GmMatrices mats;
    double *mat_buf;
    double *c_obs0;
    hc_matrices *housing; /* the housing chain's matrices (housing > 0), GmParams' observer points into them */
    gk_model km;
};

/* ---- Python's arithmetic and text forms ---------------------------------------------------------- */
static int finite_(double x) { return x - x == 0.0; }

/* float % for a positive divisor (CPython float_rem) */
static double py_mod(double x, double y) {
    double m = fmod(x, y);
    if (m != 0.0) {
        if ((y < 0.0) != (m < 0.0)) m += y;
    } else {
        m = copysign(0.0, y);
    }
    return m;
}

/* float // (CPython float_floor_div) */
static double py_floordiv(double vx, double wx) {
    double mod = fmod(vx, wx), div = (vx - mod) / wx, floordiv;
    if (mod != 0.0) {
        if ((wx < 0.0) != (mod < 0.0)) div -= 1.0;
    }
    if (div != 0.0) {
        floordiv = floor(div);
        if (div - floordiv > 0.5) floordiv += 1.0;
    } else {
        floordiv = copysign(0.0, vx / wx);
    }
    return floordiv;
}

/* vsnprintf into a WHY-byte message buffer (texts longer than it are cut) */
static void wfmt(char *why, const char *fmt, ...) {
    va_list ap;
    int n;
    va_start(ap, fmt);
    n = vsnprintf(why, WHY, fmt, ap);
    va_end(ap);
    if (n >= WHY) why[WHY - 4] = why[WHY - 3] = why[WHY - 2] = '.'; /* cut: say so */
}

static int oom(char *why) {
    wfmt(why, "out of memory");
    return 1;
}

static void frepr(double x, char *out, size_t n) { pt_float_repr(x, out, n); }

static void srepr(const char *s, char *out, size_t n) { pt_str_repr(s ? s : "", s ? strlen(s) : 0, out, n); }

/* format(x, f".{p}g") into buf (the exponent as Python prints it, whatever the C library does) */
static const char *fg(double x, int p, char *buf, size_t n) {
    pt_format_g(x, p, buf, n);
    return buf;
}

/* the message into the caller's buffer, cut with "..." where it does not fit */
static void put_msg(char *msg, size_t size, const char *text) {
    size_t len = strlen(text);
    if (!msg || !size) return;
    if (len < size) {
        memcpy(msg, text, len + 1);
        return;
    }
    memcpy(msg, text, size - 1);
    msg[size - 1] = '\0';
    if (size > 4) msg[size - 4] = msg[size - 3] = msg[size - 2] = '.';
}

/* "parameter <name> must be <allowed>, got <got>[ (<detail>)]" (gearte_fmi.ParameterError) */
static int param_error(char *why, const char *name, const char *allowed, const char *got, const char *detail) {
    if (detail)
        wfmt(why, "parameter %s must be %s, got %s (%s)", name, allowed, got, detail);
    else
        wfmt(why, "parameter %s must be %s, got %s", name, allowed, got);
    return 1;
}

/* "<name> must be <allowed>, got <repr(v)>" (the physics' _check) */
static int check_float(char *why, int ok, const char *name, double v, const char *allowed) {
    char r[40];
    if (ok) return 0;
    frepr(v, r, sizeof r);
    wfmt(why, "%s must be %s, got %s", name, allowed, r);
    return 1;
}

/* tip_relief.bound_text(x, direction, slack): at most 6 significant digits, rounded toward the inside of
 * the range (up = a lower bound, else an upper bound); the exact decimal of x from printf (exact in glibc
 * and msvcrt's successors for %.*e with enough digits) */
static void bound_text(double x, int up, double slack, char *out, size_t n) {
    char buf[64], digits[800];
    double near, y;
    int ok, e10, i, nd, neg, inexact = 0;
    if (x == 0.0 || !finite_(x)) {
        pt_format_g(x, 6, out, n);
        return;
    }
    snprintf(buf, sizeof buf, "%.6g", x);
    near = strtod(buf, NULL);
    ok = up ? near >= x * (1.0 - slack) : near <= x * (1.0 + slack);
    if (ok) {
        pt_format_g(near, 6, out, n);
        return;
    }
    /* Decimal(x).quantize(10^(adjusted - 5), ROUND_CEILING if up else ROUND_FLOOR) */
    snprintf(digits, sizeof digits, "%.767e", fabs(x));
    neg = x < 0.0;
    e10 = atoi(strchr(digits, 'e') + 1);
    {
        char d6[8];
        long long q = 0;
        nd = 0;
        for (i = 0; digits[i] && digits[i] != 'e'; i++) {
            if (digits[i] < '0' || digits[i] > '9') continue;
            if (nd < 6)
                d6[nd] = digits[i];
            else if (digits[i] != '0')
                inexact = 1;
            nd++;
        }
        for (i = 0; i < 6; i++) q = 10 * q + (d6[i] - '0');
        /* toward +inf (up) or -inf: away from zero where the sign and the direction agree */
        if (inexact && ((up && !neg) || (!up && neg))) q += 1;
        snprintf(buf, sizeof buf, "%s%llde%d", neg ? "-" : "", q, e10 - 5);
    }
    y = strtod(buf, NULL);
    pt_format_g(y, 6, out, n);
}

/* ---- np.interp (numpy's arr_interp for an increasing xp) ---------------------------------------- */
static double np_interp1(double x, const double *xp, const double *fp, size_t len) {
    size_t lo, hi;
    if (len == 1) return fp[0];
    if (x > xp[len - 1]) return fp[len - 1];
    if (x < xp[0]) return fp[0];
    lo = 0;
    hi = len; /* xp[lo] <= x < xp[hi] (xp[len] = +inf) */
    while (hi - lo > 1) {
        size_t mid = lo + (hi - lo) / 2;
        if (xp[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    if (lo == len - 1) return fp[lo];
    if (xp[lo] == x) return fp[lo];
    {
        double slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo]);
        double r = slope * (x - xp[lo]) + fp[lo];
        if (r != r) {
            r = slope * (x - xp[lo + 1]) + fp[lo + 1];
            if (r != r && fp[lo] == fp[lo + 1]) r = fp[lo];
        }
        return r;
    }
}

/* PairCurves.stiffness(tooth, phi[0..n)): the piece holding the middle of phi's range */
static void curve_stiffness(const GpModel *m, int tooth, const double *phi, size_t n, double *out) {
    size_t i;
    double lo = phi[0], hi = phi[0], mid;
    const GpInfo *I = &m->info;
    for (i = 1; i < n; i++) {
        if (phi[i] < lo) lo = phi[i];
        if (phi[i] > hi) hi = phi[i];
    }
    mid = 0.5 * (lo + hi);
    if (m->tooth_broken[tooth]) {
        const double *br = m->bridges + 3 * tooth;
        double p0 = br[0], k0 = br[1], sl = br[2];
        double xs[2], ks[2];
        if (mid < I->D) { /* 0 over its first double contact */
            for (i = 0; i < n; i++) out[i] = 0.0;
        } else if (mid < I->P) { /* the neighbours' bridge */
            xs[0] = I->D;
            xs[1] = I->P;
            ks[0] = k0 + sl * (I->D - p0);
            ks[1] = k0 + sl * (I->P - p0);
            for (i = 0; i < n; i++) out[i] = np_interp1(phi[i], xs, ks, 2);
        } else { /* 0 over its second double contact (the last piece: any mid beyond) */
            for (i = 0; i < n; i++) out[i] = 0.0;
        }
        return;
    }
    for (i = 0; i < n; i++)
        out[i] = np_interp1(phi[i], m->curve_phi, m->curve_k + (size_t)tooth * (size_t)(m->n_samp + 1),
                            (size_t)(m->n_samp + 1));
}

/* ---- the effective preset (GearPair.effective_preset) --------------------------------------------- */
static double pick(double v, double preset_value) { return v == 0.0 ? preset_value : v; }
static double signed_pick(double v, double preset_value) { return v < 0.0 ? preset_value : v; }

/* GearGeometry.__post_init__ */
static int gear_problem(const gg_gear *g, char *why) {
    char allowed[96], b[40];
    int zmin;
    if (check_float(why, finite_(g->module_m) && g->module_m > 0.0, "module_m", g->module_m, "> 0 m")) return 1;
    if (check_float(why, g->pressure_angle_rad > 0.0 && g->pressure_angle_rad < 45.0 * (PI / 180.0),
                    "pressure_angle_rad", g->pressure_angle_rad, "in (0, 0.785) rad (0-45 deg)"))
        return 1;
    if (check_float(why, g->addendum_coef > 0.0 && g->addendum_coef <= 2.0, "addendum_coef", g->addendum_coef,
                    "in (0, 2]"))
        return 1;
    if (check_float(why, g->clearance_coef >= 0.0 && g->clearance_coef <= 1.0, "clearance_coef", g->clearance_coef,
                    "in [0, 1]"))
        return 1;
    zmin = gg_min_teeth_without_undercut(g->pressure_angle_rad, g->addendum_coef);
    if (g->teeth < zmin) {
        wfmt(why, "teeth must be an integer >= %d (no undercut at this pressure angle), got %d", zmin,
                 g->teeth);
        return 1;
    }
    if (check_float(why, finite_(g->width_m) && g->width_m > 0.0, "width_m", g->width_m, "> 0 m")) return 1;
    snprintf(allowed, sizeof allowed, "in (0, %s) m (below the root radius)", fg(gg_root_radius_m(g), 6, b, sizeof b));
    if (check_float(why, g->bore_radius_m > 0.0 && g->bore_radius_m < gg_root_radius_m(g), "bore_radius_m",
                    g->bore_radius_m, allowed))
        return 1;
    return 0;
}

static int isclose12(double a, double b) {
    return fabs(a - b) <= fmax(1e-12 * fmax(fabs(a), fabs(b)), 0.0);
}

/* GearPair.__post_init__ (the gears checked by gear_problem first) */
static int pair_problem(const gg_pair *p, char *why) {
    char r[40], allowed[96];
    double eps;
    if (check_float(why, p->youngs_modulus_Pa > 0.0, "youngs_modulus_Pa", p->youngs_modulus_Pa, "> 0 Pa")) return 1;
    if (check_float(why, p->poisson_ratio > 0.0 && p->poisson_ratio < 0.5, "poisson_ratio", p->poisson_ratio,
                    "in (0, 0.5)"))
        return 1;
    frepr(p->pinion.module_m, r, sizeof r);
    snprintf(allowed, sizeof allowed, "equal to pinion.module_m (%s)", r);
    if (check_float(why, isclose12(p->gear.module_m, p->pinion.module_m), "gear.module_m", p->gear.module_m, allowed))
        return 1;
    frepr(p->pinion.pressure_angle_rad, r, sizeof r);
    snprintf(allowed, sizeof allowed, "equal to pinion.pressure_angle_rad (%s)", r);
    if (check_float(why, isclose12(p->gear.pressure_angle_rad, p->pinion.pressure_angle_rad), "gear.pressure_angle_rad",
                    p->gear.pressure_angle_rad, allowed))
        return 1;
    eps = gg_contact_ratio(p);
    if (!(eps > 1.0 && eps < 2.0)) {
        char buf[64];
        snprintf(buf, sizeof buf, "%.6f", eps); /* round(eps, 6): correctly rounded, half even */
        return check_float(why, 0, "contact_ratio", strtod(buf, NULL),
                           "in (1, 2) (one or two tooth pairs in contact; this model handles no more)");
    }
    if (check_float(why, gg_loa_start_m(p) > 0.0, "loa_start_m", gg_loa_start_m(p),
                    "> 0 m (contact must start above the pinion base circle)"))
        return 1;
    return 0;
}

/* effective_preset: *eff = the preset with the parameters applied; 0, or 1 with the message */
static int effective_preset(const GpSettings *s, gp_preset *eff, char *why) {
    const gp_preset *base;
    const char *name;
    char e[WHY], r[WHY];
    double rho;
    if (s->preset_id == 0) {
        name = s->preset ? s->preset : "";
        base = gp_preset_by_name(name);
    } else {
        base = gp_preset_at(s->preset_id - 1);
        name = base ? base->name : "";
    }
    if (!base) {
        if (s->preset_id != 0) {
            snprintf(r, sizeof r, "%d", s->preset_id);
            snprintf(e, sizeof e, "0 (the String preset) or 1..%d", gp_preset_count());
            return param_error(why, "preset_id", e, r, NULL);
        }
        srepr(s->preset, r, sizeof r);
        return param_error(why, "preset", gp_preset_names_text(), r, NULL);
    }
    *eff = *base;
    {
        gg_gear *pp = &eff->pair.pinion, *pg = &eff->pair.gear;
        double module = pick(s->module, base->pair.pinion.module_m);
        double pa = pick(s->pressure_angle, base->pair.pinion.pressure_angle_rad);
        double ha = pick(s->addendum_coef, base->pair.pinion.addendum_coef);
        double cc = pick(s->clearance_coef, base->pair.pinion.clearance_coef);
        pp->teeth = s->z_p == 0 ? base->pair.pinion.teeth : s->z_p;
        pp->width_m = pick(s->width_p, base->pair.pinion.width_m);
        pp->bore_radius_m = pick(s->bore_radius_p, base->pair.pinion.bore_radius_m);
        pg->teeth = s->z_g == 0 ? base->pair.gear.teeth : s->z_g;
        pg->width_m = pick(s->width_g, base->pair.gear.width_m);
        pg->bore_radius_m = pick(s->bore_radius_g, base->pair.gear.bore_radius_m);
        pp->module_m = pg->module_m = module;
        pp->pressure_angle_rad = pg->pressure_angle_rad = pa;
        pp->addendum_coef = pg->addendum_coef = ha;
        pp->clearance_coef = pg->clearance_coef = cc;
        eff->pair.youngs_modulus_Pa = pick(s->E, base->pair.youngs_modulus_Pa);
        eff->pair.poisson_ratio = pick(s->nu, base->pair.poisson_ratio);
        if (gear_problem(pp, e) || gear_problem(pg, e) || pair_problem(&eff->pair, e)) {
            srepr(name, r, sizeof r);
            wfmt(why, "the gear geometry from preset %s and the geometry parameters is invalid: %s", r, e);
            return 1;
        }
    }
    rho = pick(s->density, base->density_kg_per_m3);
    eff->density_kg_per_m3 = rho;
    eff->inertia_pinion_kgm2 = s->I_p != 0.0 ? s->I_p
                               : base->derived[GP_DERIVED_INERTIA_PINION] ? gp_disc_inertia_kgm2(&eff->pair.pinion, rho)
                                                                          : base->inertia_pinion_kgm2;
    eff->inertia_gear_kgm2 = s->I_g != 0.0 ? s->I_g
                             : base->derived[GP_DERIVED_INERTIA_GEAR] ? gp_disc_inertia_kgm2(&eff->pair.gear, rho)
                                                                      : base->inertia_gear_kgm2;
    eff->mass_pinion_kg = s->m_p != 0.0 ? s->m_p
                          : base->derived[GP_DERIVED_MASS_PINION] ? gp_derived_mass_kg(base, &eff->pair.pinion, 0, rho)
                                                                  : base->mass_pinion_kg;
    eff->mass_gear_kg = s->m_g != 0.0 ? s->m_g
                        : base->derived[GP_DERIVED_MASS_GEAR] ? gp_derived_mass_kg(base, &eff->pair.gear, 1, rho)
                                                              : base->mass_gear_kg;
    eff->bearing_stiffness_N_per_m = pick(s->k_bearing, base->bearing_stiffness_N_per_m);
    eff->bearing_damping_Ns_per_m = pick(s->c_bearing, base->bearing_damping_Ns_per_m);
    eff->backlash_m = signed_pick(s->backlash, base->backlash_m);
    eff->k_shaft_in_Nm_per_rad = signed_pick(s->k_shaft_in, base->k_shaft_in_Nm_per_rad);
    eff->k_shaft_out_Nm_per_rad = signed_pick(s->k_shaft_out, base->k_shaft_out_Nm_per_rad);
    eff->inertia_shaft_in_kgm2 = pick(s->J_shaft_in, base->inertia_shaft_in_kgm2);
    eff->inertia_shaft_out_kgm2 = pick(s->J_shaft_out, base->inertia_shaft_out_kgm2);
    eff->tip_relief_pinion_m = signed_pick(s->tip_relief_p, base->tip_relief_pinion_m);
    eff->tip_relief_gear_m = signed_pick(s->tip_relief_g, base->tip_relief_gear_m);
    return 0;
}

/* ---- the fault (GearPair.fault_text, setup's parse) ----------------------------------------------- */
/* fault.strip().lower() == "healthy" (str.strip's Unicode spaces; no other character lowers to one of
 * its letters) */
static int is_healthy_text(const char *f) {
    const char *t = f ? f : "";
    size_t len = strlen(t), n, a = 0, b, i;
    uint32_t *cp = (uint32_t *)malloc((len ? len : 1) * sizeof *cp);
    const char *w = "healthy";
    int ok = 1;
    if (!cp) return 0;
    n = pt_utf8_decode(t, len, cp, NULL);
    b = n;
    while (a < b && pt_isspace(cp[a])) a++;
    while (b > a && pt_isspace(cp[b - 1])) b--;
    if (b - a != 7) ok = 0;
    for (i = 0; ok && i < 7; i++) {
        uint32_t c = cp[a + i];
        if (c >= 'A' && c <= 'Z') c = c - 'A' + 'a';
        if (c != (uint32_t)w[i]) ok = 0;
    }
    free(cp);
    return ok;
}

static int has_physical_fault(const char *word, const gp_preset *preset) {
    int i;
    if (strcmp(word, "broken") == 0) return 1;
    if (strcmp(preset->name, GP_RIG_PRESET_NAME) != 0) return 0;
    for (i = 0; i < GP_N_RIG_FAULT_WORDS; i++)
        if (strcmp(word, GP_RIG_FAULT_WORDS[i]) == 0) return 1;
    return 0;
}

/* faults.fault_from_class after fault_text's checks: the text into out; 0, or 1 with the message */
static int fault_text(const GpSettings *s, const gp_preset *preset, char *out, size_t out_n, char *why) {
    const char *word;
    char allowed[256], got[WHY], detail[256];
    double sev = s->fault_severity;
    int z_p = preset->pair.pinion.teeth, bad, fc = s->fault_class;
    if (fc == 0) { /* the String fault itself (the caller parses s->fault) */
        if (out_n) out[0] = '\0';
        return 0;
    }
    if (fc < 0 || fc > GP_N_FAULT_CLASSES) {
        snprintf(got, sizeof got, "%d", fc);
        snprintf(allowed, sizeof allowed, "in [0, %d]", GP_N_FAULT_CLASSES);
        return param_error(why, "fault_class", allowed, got, NULL);
    }
    word = GP_FAULT_CLASS_WORD[fc - 1];
    if (strcmp(word, "healthy") != 0 && !(0 <= s->fault_tooth && s->fault_tooth < z_p)) {
        snprintf(allowed, sizeof allowed, "in [0, %d] (a tooth of the %d-tooth pinion)", z_p - 1, z_p);
        snprintf(got, sizeof got, "%d", s->fault_tooth);
        return param_error(why, "fault_tooth", allowed, got, NULL);
    }
    if (strcmp(GP_FAULT_CLASS_LEVELS[fc - 1], "0") == 0)
        bad = sev != 0.0;
    else
        bad = sev == 0.0 && !has_physical_fault(word, preset);
    if (bad) {
        snprintf(allowed, sizeof allowed, "%s for fault_class %s", GP_FAULT_CLASS_LEVELS[fc - 1], word);
        frepr(sev, got, sizeof got);
        snprintf(detail, sizeof detail, "0 = %s", GP_FAULT_CLASS_ZERO[fc - 1]);
        return param_error(why, "fault_severity", allowed, got, detail);
    }
    if (!is_healthy_text(s->fault)) {
        snprintf(allowed, sizeof allowed,
                 "'healthy' when fault_class is not 0 (fault_class = %d (%s) already chooses the fault)", fc, word);
        srepr(s->fault, got, sizeof got);
        return param_error(why, "fault", allowed, got, NULL);
    }
    /* fault_from_class(word, sev, tooth) */
    if (!(finite_(sev) && sev >= 0.0)) {
        frepr(sev, got, sizeof got);
        wfmt(why, "fault_severity must be a finite percentage >= 0, got %s", got);
        return 1;
    }
    if (strcmp(word, "healthy") == 0) {
        snprintf(out, out_n, "healthy");
        return 0;
    }
    {
        char text[96], level[48];
        if (sev == 0.0) {
            snprintf(text, sizeof text, "%s", word);
        } else {
            pt_format_g(sev, 6, level, sizeof level); /* _level_text: :g if it reads back, else repr */
            if (strtod(level, NULL) != sev) frepr(sev, level, sizeof level);
            snprintf(text, sizeof text, "%s:%s", word, level);
        }
        if (s->fault_tooth == 0)
            snprintf(out, out_n, "%s", text);
        else
            snprintf(out, out_n, "%s@%d", text, s->fault_tooth);
    }
    return 0;
}

/* ---- tip relief (GearPair.tip_relief_options, TipRelief.make / age_terms) ------------------------- */
static double long_relief_length_m(const gg_pair *p) { return (gg_contact_ratio(p) - 1.0) * gg_base_pitch_m(&p->pinion); }

/* tip_relief.amount_problem: 1 with the text (no "parameter " prefix) */
static int amount_problem(double v, const char *name, char *why) {
    char r[40], lo[40], hi[40];
    if (finite_(v) && (v == 0.0 || (GP_MIN_RELIEF_M <= v && v <= GP_MAX_RELIEF_M))) return 0;
    frepr(v, r, sizeof r);
    wfmt(why, "%s must be 0 (unmodified) or a finite number in [%s, %s] m, got %s", name,
         fg(GP_MIN_RELIEF_M, 6, lo, sizeof lo), fg(GP_MAX_RELIEF_M, 6, hi, sizeof hi), r);
    return 1;
}

static double relief_slope(double amount, double length, int shape) {
    return (shape == GP_PARABOLIC_SHAPE ? 2.0 : 1.0) * amount / length;
}

/* tip_relief.relief_slope_problem (scales 1, units m) */
static int slope_problem(double amount, double length, int shape, const char *amount_name, const char *length_name,
                         int is_long, char *why) {
    double slope;
    char given[96], bound[48], r[40], f1[40], f2[40], f3[40], f4[40];
    if (!(amount > 0.0)) return 0;
    slope = relief_slope(amount, length, shape);
    if (slope <= GP_MAX_RELIEF_SLOPE * (1.0 + GP_RELIEF_SLOPE_SLACK)) return 0;
    if (is_long) {
        snprintf(given, sizeof given, "0 (long relief, %s m)", fg(length / 1.0, 6, f1, sizeof f1));
    } else {
        frepr(length / 1.0, r, sizeof r);
        snprintf(given, sizeof given, "%s m", r);
    }
    bound_text(relief_slope(amount, GP_MAX_RELIEF_SLOPE, shape) / 1.0, 1, 1e-13, bound, sizeof bound);
    wfmt(why,
             "%s = %s is too short for %s = %s m (%s): the relief's slope %s = %s exceeds %s, the bound of the "
             "first-order relief model (docs/physics.md, 'Tip relief'); give %s >= %s m or a smaller %s",
             length_name, given, amount_name, fg(amount / 1.0, 10, f2, sizeof f2), GP_RELIEF_SHAPES[shape],
             shape == GP_PARABOLIC_SHAPE ? "2C/L" : "C/L", fg(slope, 4, f3, sizeof f3),
             fg(GP_MAX_RELIEF_SLOPE, 6, f4, sizeof f4), length_name, bound,
             amount_name);
    return 1;
}

/* tip_relief_options(preset) then TipRelief.make: the relief's lengths; 0, or 1 with the message */
static int tip_relief(const GpSettings *s, const gp_preset *preset, double length_out[2], char *why) {
    const gg_pair *pair = &preset->pair;
    double act = gg_loa_end_m(pair) - gg_loa_start_m(pair);
    int gi, shape = s->tip_relief_shape;
    char e[WHY];
    if (shape < 0 || shape >= GP_N_RELIEF_SHAPES) {
        char got[32], allowed[64];
        snprintf(got, sizeof got, "%d", shape);
        snprintf(allowed, sizeof allowed, "in [0, %d]", GP_N_RELIEF_SHAPES - 1);
        return param_error(why, "tip_relief_shape", allowed, got, NULL);
    }
    for (gi = 0; gi < 2; gi++) {
        double amount = gi == 0 ? preset->tip_relief_pinion_m : preset->tip_relief_gear_m;
        double given = gi == 0 ? s->tip_relief_length_p : s->tip_relief_length_g;
        const char *aname = gi == 0 ? "tip_relief_p" : "tip_relief_g";
        const char *lname = gi == 0 ? "tip_relief_length_p" : "tip_relief_length_g";
        double length;
        length_out[gi] = long_relief_length_m(pair);
        if (amount_problem(amount, aname, e)) {
            wfmt(why, "parameter %s", e);
            return 1;
        }
        if (amount == 0.0) continue;
        if (given > act) {
            char allowed[160], bound[48], got[40];
            bound_text(act, 0, 0.0, bound, sizeof bound);
            snprintf(allowed, sizeof allowed,
                     "0 (= long relief) or in (0, %s] m (the active path of contact of this geometry)", bound);
            frepr(given, got, sizeof got);
            return param_error(why, lname, allowed, got, NULL);
        }
        length = given != 0.0 ? given : long_relief_length_m(pair);
        if (slope_problem(amount, length, shape, aname, lname, given == 0.0, e)) {
            wfmt(why, "parameters %s", e);
            return 1;
        }
        length_out[gi] = length; /* TipRelief.make: a given length of a relieved gear, else long relief */
    }
    return 0;
}

/* TipRelief.make's checks of the lengths (from_preset, after tip_relief_options): a relieved gear's in
 * (0, active path], another's in (0, inf) or 0 = long relief; 0, or 1 with the message */
static int relief_lengths_problem(const GpSettings *s, const gp_preset *preset, char *why) {
    const gg_pair *pair = &preset->pair;
    double act = gg_loa_end_m(pair) - gg_loa_start_m(pair);
    int gi;
    for (gi = 0; gi < 2; gi++) {
        double c = gi == 0 ? preset->tip_relief_pinion_m : preset->tip_relief_gear_m;
        double L = gi == 0 ? s->tip_relief_length_p : s->tip_relief_length_g;
        const char *name = gi == 0 ? "tip_relief_length_pinion_m" : "tip_relief_length_gear_m";
        char got[40], hi[48], lr[40];
        if (L == 0.0) continue;
        pt_float_repr(L, got, sizeof got);
        if (c == 0.0) {
            if (!(finite_(L) && L > 0.0)) {
                wfmt(why, "%s must be a finite number in (0, inf] m (0 = long relief), got %s", name, got);
                return 1;
            }
            continue;
        }
        if (!(finite_(L) && L > 0.0 && L <= act)) {
            bound_text(act, 0, 0.0, hi, sizeof hi);
            wfmt(why, "%s must be a finite number in (0, %s] m (0 = long relief, %s m; at most the active path of "
                 "contact), got %s", name, hi, fg(long_relief_length_m(pair), 6, lr, sizeof lr), got);
            return 1;
        }
    }
    return 0;
}

/* ---- GearPairParameters.__post_init__'s checks ---------------------------------------------------- */
static int finite_pos(const char *name, double v, const char *unit, char *why) {
    char allowed[96];
    snprintf(allowed, sizeof allowed, "a finite number > 0 %s", unit);
    return check_float(why, finite_(v) && v > 0.0, name, v, allowed);
}

static int finite_nonneg(const char *name, double v, const char *unit, double hi, char *why) {
    char allowed[96], b[40];
    snprintf(allowed, sizeof allowed, "a finite number in [0, %s] %s", fg(hi, 6, b, sizeof b), unit);
    return check_float(why, finite_(v) && 0.0 <= v && v <= hi, name, v, allowed);
}

static int params_problem(const GpSettings *s, const gp_preset *p, char *why) {
    const gg_pair *pair = &p->pair;
    const struct { const char *name; double v; const char *unit; } pos[] = {
        {"base_radius_pinion_m", gg_base_radius_m(&pair->pinion), "m"},
        {"base_radius_gear_m", gg_base_radius_m(&pair->gear), "m"},
        {"mass_pinion_kg", p->mass_pinion_kg, "kg"}, {"mass_gear_kg", p->mass_gear_kg, "kg"},
        {"inertia_pinion_kgm2", p->inertia_pinion_kgm2, "kg m^2"}, {"inertia_gear_kgm2", p->inertia_gear_kgm2, "kg m^2"},
        {"bearing_stiffness_pinion_N_per_m", p->bearing_stiffness_N_per_m, "N/m"},
        {"bearing_stiffness_gear_N_per_m", p->bearing_stiffness_N_per_m, "N/m"}};
    size_t i;
    double pa = pair->pinion.pressure_angle_rad;
    for (i = 0; i < sizeof pos / sizeof pos[0]; i++)
        if (finite_pos(pos[i].name, pos[i].v, pos[i].unit, why)) return 1;
    if (check_float(why, finite_(pa) && 0.0 < pa && pa < 45.0 * (PI / 180.0), "pressure_angle_rad", pa,
                    "in (0, 0.785) rad"))
        return 1;
    if (check_float(why, finite_(p->bearing_damping_Ns_per_m) && p->bearing_damping_Ns_per_m >= 0.0,
                    "bearing_damping_pinion_Ns_per_m", p->bearing_damping_Ns_per_m, "a finite number >= 0 N s/m") ||
        check_float(why, finite_(p->bearing_damping_Ns_per_m) && p->bearing_damping_Ns_per_m >= 0.0,
                    "bearing_damping_gear_Ns_per_m", p->bearing_damping_Ns_per_m, "a finite number >= 0 N s/m"))
        return 1;
    if (check_float(why, finite_(s->mu) && 0.0 <= s->mu && s->mu < 1.0, "mu", s->mu, "in [0, 1)")) return 1;
    if (check_float(why, finite_(s->zeta_mesh) && 0.0 <= s->zeta_mesh && s->zeta_mesh <= 2.0, "zeta_mesh", s->zeta_mesh,
                    "in [0, 2]"))
        return 1;
    if (check_float(why, finite_(s->runout_p) && 0.0 <= s->runout_p && s->runout_p <= 1e-3, "runout_pinion_m",
                    s->runout_p, "in [0, 1e-3] m") ||
        check_float(why, finite_(s->runout_g) && 0.0 <= s->runout_g && s->runout_g <= 1e-3, "runout_gear_m",
                    s->runout_g, "in [0, 1e-3] m"))
        return 1;
    if (check_float(why, finite_(s->runout_phase_p), "runout_phase_pinion_rad", s->runout_phase_p,
                    "a finite angle in rad") ||
        check_float(why, finite_(s->runout_phase_g), "runout_phase_gear_rad", s->runout_phase_g, "a finite angle in rad"))
        return 1;
    if (finite_nonneg("backlash_m", p->backlash_m, "m", 1e-2, why)) return 1;
    if (finite_nonneg("k_shaft_in_Nm_per_rad", p->k_shaft_in_Nm_per_rad, "N m/rad", 1e9, why) ||
        finite_nonneg("c_shaft_in_Nms_per_rad", p->c_shaft_in_Nms_per_rad, "N m s/rad", 1e6, why))
        return 1;
    if (p->k_shaft_in_Nm_per_rad > 0.0 &&
        finite_pos("inertia_shaft_in_kgm2", p->inertia_shaft_in_kgm2, "kg m^2 (needed with a flexible shaft)", why))
        return 1;
    if (finite_nonneg("k_shaft_out_Nm_per_rad", p->k_shaft_out_Nm_per_rad, "N m/rad", 1e9, why) ||
        finite_nonneg("c_shaft_out_Nms_per_rad", p->c_shaft_out_Nms_per_rad, "N m s/rad", 1e6, why))
        return 1;
    if (p->k_shaft_out_Nm_per_rad > 0.0 &&
        finite_pos("inertia_shaft_out_kgm2", p->inertia_shaft_out_kgm2, "kg m^2 (needed with a flexible shaft)", why))
        return 1;
    {
        const struct { const char *name; int v; } ints[] = {{"accuracy_grade", s->accuracy_grade},
            {"pinion_specimen", s->pinion_specimen}, {"gear_specimen", s->gear_specimen}, {"mounting", s->mounting}};
        for (i = 0; i < 4; i++)
            if (ints[i].v < 0) {
                wfmt(why, "%s must be an integer >= 0, got %d", ints[i].name, ints[i].v);
                return 1;
            }
        if (s->accuracy_grade > 12) {
            wfmt(why, "accuracy_grade must be 0 (perfect) or 1..12, got %d", s->accuracy_grade);
            return 1;
        }
    }
    return 0;
}

/* ---- the model ----------------------------------------------------------------------------------- */
static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : (x > y ? 1 : 0);
}

/* min(|x - l| for l in local | {P}) > 1e-9 and 0 < x < P: x is added to local */
static void add_boundary(double *local, int *n_local, double x, double P) {
    int i;
    double dmin;
    if (!(0.0 < x && x < P)) return;
    dmin = fabs(x - P);
    for (i = 0; i < *n_local; i++)
        if (fabs(x - local[i]) < dmin) dmin = fabs(x - local[i]);
    if (dmin > 1e-9 && *n_local < MAX_LOCAL - 1) {
        for (i = 0; i < *n_local; i++)
            if (local[i] == x) return; /* a set */
        local[(*n_local)++] = x;
    }
}

static void *xcalloc(size_t n, size_t size, int *fail) {
    void *p = calloc(n ? n : 1, size);
    if (!p) *fail = 1;
    return p;
}

void gp_model_free(GpModel *m) {
    if (!m) return;
    free(m->k_total);
    free(m->k_pair);
    free(m->bridges);
    free(m->curve_phi);
    free(m->curve_k);
    free(m->tooth_broken);
    free(m->seg_n);
    free(m->seg_slots);
    free(m->seg_has_k);
    free(m->seg_corner);
    free(m->seg_gap);
    free(m->nominal);
    free(m->seg_relief);
    free(m->node_off);
    free(m->seg_a);
    free(m->seg_b);
    free(m->seg_start);
    free(m->seg_end);
    free(m->node_phi);
    free(m->slot_terms);
    free(m->slot_k);
    free(m->coef);
    if (m->has_errors) gp_error_table_free(&m->errors);
    free(m->gap);
    free(m->corner);
    free(m->corner_rows);
    free(m->gap_rows);
    free(m->mat_buf);
    free(m->c_obs0);
    free(m->housing);
    free(m);
}

/* MeshModel._slot_terms for segment g at its nodes (out: 4 terms x (m + 1) per slot, zeros where absent) */
static int slot_terms(GpModel *M, int g, const double *phi, size_t np1, double *work) {
    const GpInfo *I = &M->info;
    int n = (int)M->seg_n[g], slot;
    double a = M->seg_a[g], b = M->seg_b[g], mid = 0.5 * (a + b);
    size_t off = (size_t)M->node_off[g], tot = I->n_nodes, i;
    static const int dt[4] = {1, 1, -1, 2};
    for (slot = 0; slot < GP_N_SLOTS; slot++) {
        double *t0 = M->slot_terms + ((size_t)slot * 4 + 0) * tot + off;
        double *t1 = M->slot_terms + ((size_t)slot * 4 + 1) * tot + off;
        double *t2 = M->slot_terms + ((size_t)slot * 4 + 2) * tot + off;
        double *t3 = M->slot_terms + ((size_t)slot * 4 + 3) * tot + off;
        if (!M->seg_slots[4 * g + slot]) continue;
        if (slot >= 2 || (slot == 1 && mid >= I->D)) { /* tip-corner contact */
            int tooth = ((n - dt[slot]) % I->z1 + I->z1) % I->z1;
            double age = slot == 2 ? 0.0 : I->P + I->D, k;
            curve_stiffness(M, tooth, &age, 1, &k);
            for (i = 0; i < np1; i++) {
                t0[i] = k;
                t1[i] = t2[i] = t3[i] = 0.0;
            }
            continue;
        }
        {
            double lam;
            int tooth = ((n - slot) % I->z1 + I->z1) % I->z1;
            for (i = 0; i < np1; i++) work[i] = phi[i] + (double)slot * I->P;
            curve_stiffness(M, tooth, work, np1, t0);
            lam = I->s_A + I->Rb1 * (mid + (double)slot * I->P) < I->s_pitch ? 1.0 : -1.0;
            for (i = 0; i < np1; i++) {
                double sp = I->s_A + I->Rb1 * work[i];
                double lk = lam * t0[i];
                t1[i] = lk;
                t2[i] = lk * sp;
                t3[i] = lk * (I->loa_length - sp);
            }
        }
    }
    return 0;
}

/* node_coefficients(config) into coef[config] */
static void node_coefficients(GpModel *M, int config) {
    const GpInfo *I = &M->info;
    size_t tot = I->n_nodes, i;
    double *K = M->coef + ((size_t)config * 4 + 0) * tot, *Kf = K + tot, *Kfp = Kf + tot, *Kfg = Kfp + tot;
    double mu = config == GP_BACK ? 0.0 : I->mu;
    int g;
    for (g = 0; g < I->n_seg; g++) {
        const int64_t *sl = M->seg_slots + 4 * g;
        int corner = (int)M->seg_corner[g];
        int use0 = config == GP_BACK || (config & 1);
        int use1 = sl[1] && ((config == GP_BACK && !corner) || (config != GP_BACK && (config & 2)));
        int use2 = sl[2] && config != GP_BACK && (config & 4);
        int use3 = sl[3] && config != GP_BACK && (config & 8);
        size_t a = (size_t)M->node_off[g], b = (size_t)M->node_off[g + 1];
#define ST(slot, term) M->slot_terms[((size_t)(slot) * 4 + (term)) * tot + i]
        for (i = a; i < b; i++) {
            double k = use0 ? ST(0, 0) : 0.0, f = use0 ? ST(0, 1) : 0.0, fp = use0 ? ST(0, 2) : 0.0,
                   fg = use0 ? ST(0, 3) : 0.0;
            if (use1) {
                k = k + ST(1, 0);
                f = f + ST(1, 1);
                fp = fp + ST(1, 2);
                fg = fg + ST(1, 3);
            }
            if (use2) k = k + ST(2, 0);
            if (use3) k = k + ST(3, 0);
            K[i] = k;
            Kf[i] = mu * f;
            Kfp[i] = mu * fp;
            Kfg[i] = mu * fg;
        }
#undef ST
    }
}

/* MeshModel._relief_varies(g) */
static int relief_varies(const GpModel *M, int g) {
    const GpInfo *I = &M->info;
    double mid = M->seg_a[g] + 0.5 * (M->seg_end[g] - M->seg_start[g]);
    int slot, j;
    if (I->n_relief == 0) return 0;
    for (slot = 0; slot < 2; slot++) {
        if (!M->seg_slots[4 * g + slot] || (slot == 1 && M->seg_corner[g])) continue;
        for (j = 0; j < I->n_relief; j++) {
            double xp = (mid + (double)slot * I->P - I->relief[j][0]) * I->relief[j][1];
            if (0.0 < xp && xp < 1.0) return 1;
        }
    }
    return 0;
}

int gp_segment_of(const GpModel *M, double theta_rad) {
    const GpInfo *I = &M->info;
    double t = py_mod(theta_rad, 2.0 * PI);
    double q = py_floordiv(t, I->P);
    int n = q < (double)(I->z1 - 1) ? (int)q : I->z1 - 1, g;
    g = n * I->seg_per_period;
    while (g + 1 < I->n_seg && M->seg_start[g + 1] <= t) g++;
    return g;
}

static int build(GpModel *M, const GpSettings *s, double omega_limit, double theta_limit, char *why) {
    GpInfo *I = &M->info;
    gp_preset eff;
    char ftext[256], e[WHY];
    double lengths[2];
    int fail = 0, ppm, z1, i, g, rc, inf_E;
    size_t rows;
    /* GearPair.setup: effective_preset, fault_text, parse_fault */
    if (effective_preset(s, &eff, why)) return 1;
    snprintf(M->preset_name, sizeof M->preset_name, "%s", eff.name);
    I->preset_name = M->preset_name;
    M->pair = eff.pair;
    if (fault_text(s, &eff, ftext, sizeof ftext, why)) return 1;
    /* the String fault as it is (never a copy cut at a buffer), or the class form's text */
    if (gf_parse_fault(s->fault_class == 0 ? (s->fault ? s->fault : "") : ftext, &M->pair, eff.name, &M->faults, e,
                       sizeof e)) {
        char r[WHY];
        if (s->fault_class == 0) {
            srepr(s->fault, r, sizeof r);
            wfmt(why, "parameter fault=%s is invalid: %s", r, e);
        } else {
            char sev[48];
            pt_format_g(s->fault_severity, 6, sev, sizeof sev);
            srepr(ftext, r, sizeof r);
            wfmt(why,
                     "parameters fault_class=%d (%s), fault_severity=%s, fault_tooth=%d give fault %s, which is "
                     "invalid: %s",
                     s->fault_class, GP_FAULT_CLASS_WORD[s->fault_class - 1], sev, s->fault_tooth, r, e);
        }
        return 1;
    }
    if (tip_relief(s, &eff, lengths, why)) return 1;
    /* housing_chain(preset): housing_modes checked whatever housing is, each seat against the bearings */
    {
        hc_chain chain;
        char he[HC_MSG_SIZE];
        if (hc_from_fmu_parameters(s->housing_modes, s->housing, eff.bearing_stiffness_N_per_m, &chain, he,
                                   sizeof he)) {
            wfmt(why, "%s", he);
            return 1;
        }
        if (s->housing > 0) {
            M->housing = (hc_matrices *)xcalloc(1, sizeof *M->housing, &fail);
            if (fail) return oom(why);
            if (hc_build(&chain, M->housing, he, sizeof he)) {
                wfmt(why, "%s", he);
                return 1;
            }
        }
    }
    /* GearPairParameters.from_preset */
    if (finite_pos("density_kg_per_m3", eff.density_kg_per_m3, "kg/m^3", why)) return 1;
    ppm = s->points_per_mesh;
    if (!(ppm >= 8 && ppm <= 2000)) {
        wfmt(why, "points_per_mesh must be an integer in [8, 2000], got %d", ppm);
        return 1;
    }
    z1 = M->pair.pinion.teeth;
    rows = ms_revolution_samples(&M->pair, ppm);
    M->k_total = (double *)xcalloc(rows, sizeof(double), &fail);
    M->k_pair = (double *)xcalloc(2 * rows, sizeof(double), &fail);
    M->bridges = (double *)xcalloc(3 * (size_t)z1, sizeof(double), &fail);
    if (fail) return oom(why);
    /* an infinite Young's modulus passes the geometry's check (> 0) and gives the Python non-finite pair
     * stiffnesses, refused by __post_init__ below: the same refusal, there */
    inf_E = !finite_(M->pair.youngs_modulus_Pa);
    rc = inf_E ? 0 : ms_mesh_stiffness(&M->pair, &M->faults, ppm, M->k_total, M->k_pair, M->bridges, e, sizeof e);
    if (rc) {
        wfmt(why, "%s", rc == -2 ? "out of memory" : e);
        return 1;
    }
    if (s->accuracy_grade) {
        rc = gp_excitation_table(&M->pair, s->accuracy_grade, s->pinion_specimen, s->gear_specimen, s->mounting, 1,
                                 &M->errors, e, sizeof e);
        if (rc == 1) {
            wfmt(why, "%s", e);
            return 1;
        }
        M->has_errors = rc == 0;
    }
    if (relief_lengths_problem(s, &eff, why)) return 1; /* TipRelief.make */
    /* the parameter set (GearPairParameters fields) */
    I->z1 = z1;
    I->z2 = M->pair.gear.teeth;
    I->points_per_mesh = ppm;
    I->Rb1 = gg_base_radius_m(&M->pair.pinion);
    I->Rb2 = gg_base_radius_m(&M->pair.gear);
    I->mp = eff.mass_pinion_kg;
    I->mg = eff.mass_gear_kg;
    I->Ip = eff.inertia_pinion_kgm2;
    I->Ig = eff.inertia_gear_kgm2;
    I->kp = I->kg = eff.bearing_stiffness_N_per_m;
    I->cp = I->cg = eff.bearing_damping_Ns_per_m;
    I->mu = s->mu;
    I->zeta_mesh = s->zeta_mesh;
    I->runout_p = s->runout_p;
    I->runout_g = s->runout_g;
    I->runout_ph_p = s->runout_phase_p;
    I->runout_ph_g = s->runout_phase_g;
    I->backlash = eff.backlash_m;
    I->k_shaft_in = eff.k_shaft_in_Nm_per_rad;
    I->c_shaft_in = eff.c_shaft_in_Nms_per_rad;
    I->J_shaft_in = eff.inertia_shaft_in_kgm2;
    I->k_shaft_out = eff.k_shaft_out_Nm_per_rad;
    I->c_shaft_out = eff.c_shaft_out_Nms_per_rad;
    I->J_shaft_out = eff.inertia_shaft_out_kgm2;
    I->housing = s->housing;
    if (params_problem(s, &eff, why)) return 1;
    {
        double ksum = 0.0;
        for (i = 0; i < (int)(2 * rows); i++) {
            if (inf_E || !(finite_(M->k_pair[i]) && M->k_pair[i] >= 0.0)) {
                wfmt(why, "stiffness.k_pair_N_per_m must be finite and >= 0 N/m, got '(contains negative or "
                         "non-finite values)'");
                return 1;
            }
            ksum += M->k_pair[i];
        }
        if (!(ksum > 0.0)) {
            wfmt(why, "stiffness.k_total_N_per_m must be > 0 N/m somewhere in the revolution, got '(zero "
                     "everywhere)'");
            return 1;
        }
    }
    /* broken teeth (sorted) and the gap table */
    M->tooth_broken = (int *)xcalloc((size_t)z1, sizeof(int), &fail);
    if (fail) return oom(why);
    for (i = 0; i < M->faults.n; i++)
        if (M->faults.faults[i].kind == GF_BROKEN) M->tooth_broken[M->faults.faults[i].tooth] = 1;
    for (i = 0; i < z1; i++)
        if (M->tooth_broken[i] && I->n_broken < GF_MAX_FAULTS) I->broken[I->n_broken++] = i;
    I->n_relief = 0;
    {
        double cp = eff.tip_relief_pinion_m, cg = eff.tip_relief_gear_m;
        double P = gg_mesh_period_rad(&M->pair), D = gg_double_contact_rad(&M->pair);
        double par = s->tip_relief_shape == GP_PARABOLIC_SHAPE ? 1.0 : 0.0, rb1 = I->Rb1, exit_age = P + D;
        if (cp > 0.0) {
            double *r = I->relief[I->n_relief++];
            r[0] = exit_age - lengths[0] / rb1;
            r[1] = rb1 / lengths[0];
            r[2] = cp;
            r[3] = par;
        }
        if (cg > 0.0) {
            double *r = I->relief[I->n_relief++];
            r[0] = lengths[1] / rb1;
            r[1] = -rb1 / lengths[1];
            r[2] = cg;
            r[3] = par;
        }
        if (I->n_broken) {
            M->gap = (gt_gap_table *)xcalloc(1, sizeof *M->gap, &fail);
            if (fail) return oom(why);
            if (gt_gap_table_build(&M->pair, cp, cg, M->gap, e, sizeof e)) {
                wfmt(why, "%s", e);
                return 1;
            }
        }
    }
    /* ---- MeshModel.__init__ ---- */
    {
        double P = gg_mesh_period_rad(&M->pair), D = gg_double_contact_rad(&M->pair), dphi;
        double local[MAX_LOCAL];
        int n_local = 0, spp, n_second = 0, j;
        size_t tot = 0;
        I->loa_length = (I->Rb1 + I->Rb2) * tan(M->pair.pinion.pressure_angle_rad);
        I->P = P;
        I->D = D;
        if (!(0.0 < D && D < P)) {
            char r[40], allowed[64], b[40];
            snprintf(allowed, sizeof allowed, "in (0, %s) rad", fg(P, 6, b, sizeof b));
            frepr(D, r, sizeof r);
            wfmt(why, "stiffness.double_contact_rad must be %s, got %s", allowed, r);
            return 1;
        }
        I->dphi = dphi = P / (double)ppm;
        /* PairCurves.from_mesh_stiffness */
        for (j = 0; j < ppm; j++)
            if ((double)j * dphi < D) n_second++;
        M->n_samp = ppm + n_second;
        M->curve_phi = (double *)xcalloc((size_t)M->n_samp + 1, sizeof(double), &fail);
        M->curve_k = (double *)xcalloc((size_t)z1 * ((size_t)M->n_samp + 1), sizeof(double), &fail);
        if (fail) return oom(why);
        for (j = 0; j <= M->n_samp; j++) M->curve_phi[j] = (double)j * dphi;
        {
            double phi_end = P + D, last = M->curve_phi[M->n_samp - 1] + 1e-12;
            int t;
            for (t = 0; t < z1; t++) {
                double *c = M->curve_k + (size_t)t * ((size_t)M->n_samp + 1), slope, v;
                int nxt = ((t + 1) % z1) * ppm;
                for (j = 0; j < ppm; j++) c[j] = M->k_pair[2 * ((size_t)t * ppm + j)];
                for (j = 0; j < n_second; j++) c[ppm + j] = M->k_pair[2 * ((size_t)nxt + j) + 1];
                slope = (c[M->n_samp - 1] - c[M->n_samp - 2]) / dphi;
                v = c[M->n_samp - 1] + slope * (phi_end - M->curve_phi[M->n_samp - 1]);
                c[M->n_samp] = (0.0 > v) ? 0.0 : v; /* Python's max(v, 0.0): v unless 0.0 > v */
            }
            M->curve_phi[M->n_samp] = (last > phi_end) ? last : phi_end; /* max(phi_end, last) */
        }
        /* the contact point: s_A = median(loa - Rb1 j dphi) */
        {
            double *v = (double *)xcalloc((size_t)ppm, sizeof(double), &fail);
            double ls = gg_loa_start_m(&M->pair);
            if (fail) return oom(why);
            for (j = 0; j < ppm; j++) {
                double loa = ls + I->Rb1 * ((double)j * dphi);
                v[j] = loa - I->Rb1 * ((double)j * dphi);
            }
            qsort(v, (size_t)ppm, sizeof(double), cmp_double);
            I->s_A = ppm % 2 ? v[ppm / 2] : (v[ppm / 2 - 1] + v[ppm / 2]) / 2.0;
            free(v);
        }
        I->s_pitch = I->Rb1 * tan(M->pair.pinion.pressure_angle_rad);
        I->phi_pitch = (I->s_pitch - I->s_A) / I->Rb1;
        /* segments */
        local[n_local++] = 0.0;
        if (D != 0.0) local[n_local++] = D;
        if (M->gap) { /* the gap's kink is added as is (a set's add): no distance test in the Python */
            for (j = 0; j < n_local; j++)
                if (local[j] == M->gap->phi_x) break;
            if (j == n_local) local[n_local++] = M->gap->phi_x;
        }
        for (j = 0; j < I->n_relief; j++) add_boundary(local, &n_local, py_mod(I->relief[j][0], P), P);
        if (I->mu > 0.0) {
            double fp = I->phi_pitch >= P ? py_mod(I->phi_pitch, P) : I->phi_pitch;
            add_boundary(local, &n_local, fp, P);
        }
        qsort(local, (size_t)n_local, sizeof(double), cmp_double);
        local[n_local] = P;
        spp = n_local;
        I->seg_per_period = spp;
        I->n_seg = z1 * spp;
#define ALLOC(ptr, type, count) ptr = (type *)xcalloc((size_t)(count), sizeof(type), &fail)
        ALLOC(M->seg_n, int64_t, I->n_seg);
        ALLOC(M->seg_slots, int64_t, 4 * I->n_seg);
        ALLOC(M->seg_has_k, int64_t, 4 * I->n_seg);
        ALLOC(M->seg_corner, int64_t, I->n_seg);
        ALLOC(M->seg_gap, int64_t, I->n_seg);
        ALLOC(M->nominal, int64_t, I->n_seg);
        ALLOC(M->seg_relief, int64_t, I->n_seg);
        ALLOC(M->node_off, int64_t, I->n_seg + 1);
        ALLOC(M->seg_a, double, I->n_seg);
        ALLOC(M->seg_b, double, I->n_seg);
        ALLOC(M->seg_start, double, I->n_seg);
        ALLOC(M->seg_end, double, I->n_seg);
        if (fail) return oom(why);
        I->extended = M->has_errors;
        if (M->has_errors) {
            M->corner = (gt_corner_table *)xcalloc(1, sizeof *M->corner, &fail);
            if (fail) return oom(why);
            if (gt_corner_table_build(&M->pair, P + D, M->corner, e, sizeof e)) {
                wfmt(why, "%s", e);
                return 1;
            }
        }
        for (g = 0; g < I->n_seg; g++) {
            int n = g / spp, k = g % spp, e_ok, ok[4];
            static const int dj[4] = {0, 1, -1, 2};
            double a = local[k], b = local[k + 1];
            M->seg_n[g] = n;
            M->seg_a[g] = a;
            M->seg_b[g] = b;
            M->seg_start[g] = (double)n * P + a;
            M->seg_end[g] = (double)n * P + b;
            if (M->gap && M->tooth_broken[n] && a >= D - 1e-12) M->seg_gap[g] = b <= M->gap->phi_x + 1e-12 ? 1 : 2;
            e_ok = I->extended && !M->seg_gap[g];
            for (j = 0; j < 4; j++) ok[j] = !M->tooth_broken[((n - dj[j]) % z1 + z1) % z1];
            M->seg_slots[4 * g + 0] = 1;
            if (0.5 * (a + b) < D) {
                M->seg_slots[4 * g + 1] = 1;
                M->seg_slots[4 * g + 2] = e_ok && ok[2];
                M->seg_slots[4 * g + 3] = e_ok && ok[3] && ok[1];
            } else {
                M->seg_slots[4 * g + 1] = e_ok && ok[1];
                M->seg_slots[4 * g + 2] = e_ok && ok[2];
                M->seg_slots[4 * g + 3] = 0;
            }
            M->seg_corner[g] = 0.5 * (a + b) >= D;
        }
        /* masses, k_mean, beta */
        I->me = I->Ip * I->Ig / (I->Ip * (I->Rb2 * I->Rb2) + I->Ig * (I->Rb1 * I->Rb1));
        I->k_mean = gm_k_mean(M->k_pair, rows);
        I->has_runout = I->runout_p > 0.0 || I->runout_g > 0.0;
        I->has_sources = I->has_runout || I->n_broken > 0 || M->has_errors || I->n_relief > 0;
        I->flex_in = I->k_shaft_in > 0.0;
        I->flex_out = I->k_shaft_out > 0.0;
        /* the node grid */
        for (g = 0; g < I->n_seg; g++) {
            double a = M->seg_a[g], b = M->seg_b[g];
            double c = ceil((b - a) / dphi - 1e-9);
            int m = c > 1.0 ? (int)c : 1;
            M->node_off[g] = (int64_t)tot;
            tot += (size_t)m + 1;
        }
        M->node_off[I->n_seg] = (int64_t)tot;
        I->n_nodes = tot;
        ALLOC(M->node_phi, double, tot);
        ALLOC(M->slot_terms, double, 16 * tot);
        ALLOC(M->slot_k, double, 4 * tot);
        ALLOC(M->coef, double, (size_t)GP_N_CONFIGS * 4 * tot);
        if (fail) return oom(why);
        {
            double *work = (double *)xcalloc((size_t)ppm + 8, sizeof(double), &fail);
            if (fail) return oom(why);
            for (g = 0; g < I->n_seg; g++) {
                double a = M->seg_a[g], b = M->seg_b[g];
                size_t off = (size_t)M->node_off[g], np1 = (size_t)(M->node_off[g + 1] - M->node_off[g]), q;
                double m = (double)(np1 - 1);
                for (q = 0; q < np1; q++) M->node_phi[off + q] = a + (b - a) * (double)q / m;
                slot_terms(M, g, M->node_phi + off, np1, work);
                for (j = 0; j < 4; j++) {
                    int any = 0;
                    if (M->seg_slots[4 * g + j])
                        for (q = 0; q < np1; q++)
                            if (M->slot_terms[((size_t)j * 4) * tot + off + q] > 0.0) any = 1;
                    M->seg_has_k[4 * g + j] = any;
                }
            }
            free(work);
        }
        for (j = 0; j < 4; j++)
            memcpy(M->slot_k + (size_t)j * tot, M->slot_terms + (size_t)j * 4 * tot, tot * sizeof(double));
        for (g = 0; g < I->n_seg; g++)
            M->nominal[g] = (M->seg_has_k[4 * g] ? 1 : 0) |
                            ((M->seg_slots[4 * g + 1] && !M->seg_corner[g] && M->seg_has_k[4 * g + 1]) ? 2 : 0);
        for (j = 0; j < GP_N_CONFIGS; j++) node_coefficients(M, j);
    }
    /* the system matrices (mesh_model.c) */
    {
        GmParams *p = &M->gmp;
        size_t n, nn;
        p->mass_pinion_kg = I->mp;
        p->mass_gear_kg = I->mg;
        p->inertia_pinion_kgm2 = I->Ip;
        p->inertia_gear_kgm2 = I->Ig;
        p->base_radius_pinion_m = I->Rb1;
        p->base_radius_gear_m = I->Rb2;
        p->bearing_stiffness_pinion_N_per_m = I->kp;
        p->bearing_stiffness_gear_N_per_m = I->kg;
        p->bearing_damping_pinion_Ns_per_m = I->cp;
        p->bearing_damping_gear_Ns_per_m = I->cg;
        p->effective_mass_kg = I->me;
        p->zeta_mesh = I->zeta_mesh;
        p->k_mean_N_per_m = I->k_mean;
        p->k_shaft_in_Nm_per_rad = I->k_shaft_in;
        p->c_shaft_in_Nms_per_rad = I->c_shaft_in;
        p->inertia_shaft_in_kgm2 = I->J_shaft_in;
        p->k_shaft_out_Nm_per_rad = I->k_shaft_out;
        p->c_shaft_out_Nms_per_rad = I->c_shaft_out;
        p->inertia_shaft_out_kgm2 = I->J_shaft_out;
        p->n_obs = 0;
        if (M->housing) hc_gm_observer(M->housing, p); /* mesh_params.housing_observer's tuple */
        if (gm_layout(p, &M->lay, e, sizeof e)) { wfmt(why, "%s", e); return 1; }
        n = (size_t)M->lay.n;
        nn = n * n;
        M->mat_buf = (double *)xcalloc(5 * nn + 4 * n + ((size_t)M->lay.n_obs_out + 1) * n + 8 * n + 4 * n + nn + n,
                                       sizeof(double), &fail);
        M->c_obs0 = (double *)xcalloc(n, sizeof(double), &fail);
        if (fail) return oom(why);
        {
            double *q = M->mat_buf;
            GmMatrices *mt = &M->mats;
            mt->A0 = q; q += nn;
            mt->AK = q; q += nn;
            mt->Af = q; q += nn;
            mt->Afp = q; q += nn;
            mt->Afg = q; q += nn;
            mt->C_bearing = q; q += 4 * n;
            mt->C_obs = q; q += ((size_t)M->lay.n_obs_out + 1) * n;
            mt->seat_rows = q; q += 8 * n;
            mt->m_row = q; q += n;
            mt->md_row = q; q += n;
            mt->w_row = q; q += n;
            mt->scale = q; q += n;
            if (gm_build(p, mt, q, e, sizeof e)) { wfmt(why, "%s", e); return 1; }
            I->beta = mt->beta_s;
            if (M->lay.n_obs > 0 && M->lay.n_obs_out > 0) memcpy(M->c_obs0, mt->C_obs, n * sizeof(double));
        }
    }
    /* ModelKernel */
    {
        gk_model *k = &M->km;
        memset(k, 0, sizeof *k);
        k->n = M->lay.n;
        k->n_seg = I->n_seg;
        k->z1 = z1;
        k->n_err = M->has_errors ? M->errors.n_cycles : 0;
        k->has_sources = I->has_sources;
        k->extended = I->extended;
        k->has_runout = I->has_runout;
        k->has_gap = M->gap != NULL;
        k->flex_in = I->flex_in;
        k->flex_out = I->flex_out;
        k->a_in = I->flex_in ? M->lay.a_in : 0;
        k->va_in = I->flex_in ? M->lay.va_in : 0;
        k->a_out = I->flex_out ? M->lay.a_out : 0;
        k->va_out = I->flex_out ? M->lay.va_out : 0;
        k->has_obs = M->lay.n_obs > 0;
        k->beta = I->beta;
        k->backlash = I->backlash;
        k->mu = I->mu;
        k->Rb1 = I->Rb1;
        k->Rb2 = I->Rb2;
        k->P = I->P;
        k->D = I->D;
        k->two_pi = 2.0 * PI;
        if (I->has_runout) {
            k->runout_p = I->runout_p;
            k->runout_g = I->runout_g;
            k->runout_ph_p = I->runout_ph_p;
            k->runout_ph_g = I->runout_ph_g;
        }
        k->mp = I->mp;
        k->mg = I->mg;
        k->kp = I->kp;
        k->cp = I->cp;
        k->kg = I->kg;
        k->cg = I->cg;
        k->omega_limit = omega_limit;
        k->theta_limit = theta_limit;
        k->seg_n = M->seg_n;
        k->seg_a = M->seg_a;
        k->seg_start = M->seg_start;
        k->seg_end = M->seg_end;
        k->seg_slots = M->seg_slots;
        k->seg_has_k = M->seg_has_k;
        k->seg_corner = M->seg_corner;
        k->seg_gap = M->seg_gap;
        k->nominal = M->nominal;
        k->node_off = M->node_off;
        k->node_phi = M->node_phi;
        k->slot_k = M->slot_k;
        k->n_relief = I->n_relief;
        for (i = 0; i < I->n_relief; i++) memcpy(M->relief_rows + 4 * i, I->relief[i], 4 * sizeof(double));
        k->relief = M->relief_rows;
        k->err_coef = M->has_errors ? M->errors.coef : M->zeros8;
        if (M->corner) {
            size_t nc = GT_CORNER_CELLS + 1, side, q;
            M->corner_rows = (double *)xcalloc(6 * nc, sizeof(double), &fail);
            if (fail) return oom(why);
            for (side = 0; side < 2; side++)
                for (q = 0; q < 3; q++)
                    memcpy(M->corner_rows + (side * 3 + q) * nc, M->corner->tab[side == 0 ? GT_LEAVE : GT_ENTER][q],
                           nc * sizeof(double));
            k->corner = M->corner_rows;
            k->corner_n = GT_CORNER_CELLS;
            k->corner_span = M->corner->span;
            k->corner_dx = M->corner->dx;
            k->corner_inv_dx = M->corner->inv_dx;
        } else {
            k->corner = M->zeros8;
        }
        if (M->gap) { /* contact.GapTable: branch 1 (leave), branch 2 (enter): gaps.c's branches 0, 1 */
            size_t ng = GT_GAP_CELLS + 1, b, q;
            M->gap_rows = (double *)xcalloc(6 * ng, sizeof(double), &fail);
            if (fail) return oom(why);
            for (b = 0; b < 2; b++)
                for (q = 0; q < 3; q++) memcpy(M->gap_rows + (b * 3 + q) * ng, M->gap->tab[b][q], ng * sizeof(double));
            k->gap = M->gap_rows;
            k->gap_n = GT_GAP_CELLS;
            k->gap_P = M->gap->P;
            k->gap_D = M->gap->D;
            k->gap_W = M->gap->W;
            k->gap_dx = M->gap->dx;
            k->gap_inv_dx = M->gap->inv_dx;
        } else {
            k->gap = M->zeros8;
        }
        k->c_obs = M->c_obs0;
        k->c_bear = M->mats.C_bearing;
        k->scale = M->mats.scale;   /* MeshModel.scale: the careful path's exact exponentials */
    }
    for (g = 0; g < I->n_seg; g++) M->seg_relief[g] = relief_varies(M, g);
    return 0;
}

GpModel *gp_model_new(const GpSettings *s, double omega_limit_rad_s, double theta_limit_rad, char *msg,
                      size_t msg_size) {
    GpModel *m;
    char why[WHY];
    why[0] = '\0';
    if (!s) {
        put_msg(msg, msg_size, "no settings (NULL)");
        return NULL;
    }
    m = (GpModel *)calloc(1, sizeof *m);
    if (!m) {
        put_msg(msg, msg_size, "out of memory");
        return NULL;
    }
    if (build(m, s, omega_limit_rad_s, theta_limit_rad, why)) {
        put_msg(msg, msg_size, why[0] ? why : "the model could not be built");
        gp_model_free(m);
        return NULL;
    }
    if (msg && msg_size) msg[0] = '\0';
    return m;
}

const GpInfo *gp_info(const GpModel *m) { return &m->info; }
const gk_model *gp_kernel_model(const GpModel *m) { return &m->km; }
const GmParams *gp_mesh_params(const GpModel *m) { return &m->gmp; }
const GmLayout *gp_layout(const GpModel *m) { return &m->lay; }
const GmMatrices *gp_matrices(const GpModel *m) { return &m->mats; }

int gp_node_coefficients(const GpModel *m, int config, const double **K, const double **Kf, const double **Kfp,
                         const double **Kfg) {
    size_t tot = m->info.n_nodes;
    const double *c;
    if (config < 0 || config >= GP_N_CONFIGS) return -1;
    c = m->coef + (size_t)config * 4 * tot;
    if (K) *K = c;
    if (Kf) *Kf = c + tot;
    if (Kfp) *Kfp = c + 2 * tot;
    if (Kfg) *Kfg = c + 3 * tot;
    return 0;
}

void gp_slot_terms(const GpModel *m, int slot, const double **k, const double **lk, const double **lks_p,
                   const double **lks_g) {
    size_t tot = m->info.n_nodes;
    const double *t = m->slot_terms + (size_t)(slot < 0 ? 0 : slot > 3 ? 3 : slot) * 4 * tot;
    if (k) *k = t;
    if (lk) *lk = t + tot;
    if (lks_p) *lks_p = t + 2 * tot;
    if (lks_g) *lks_g = t + 3 * tot;
}

const gg_pair *gp_pair(const GpModel *m) { return &m->pair; }
const gf_fault_set *gp_faults(const GpModel *m) { return &m->faults; }
const double *gp_k_pair(const GpModel *m) { return m->k_pair; }
const gt_gap_table *gp_gap_table(const GpModel *m) { return m->gap; }
const gt_corner_table *gp_corner_table(const GpModel *m) { return m->corner; }
const gp_error_table *gp_errors(const GpModel *m) { return m->has_errors ? &m->errors : NULL; }
const int64_t *gp_seg_relief(const GpModel *m) { return m->seg_relief; }
const double *gp_seg_b(const GpModel *m) { return m->seg_b; }
const hc_matrices *gp_housing(const GpModel *m) { return m->housing; }

int gp_coefficients(const GpModel *m, int g, double phi_local, int config, double out[4]) {
    size_t a, len, tot = m->info.n_nodes;
    int t;
    if (g < 0 || g >= m->info.n_seg || config < 0 || config >= GP_N_CONFIGS) return -1;
    a = (size_t)m->node_off[g];
    len = (size_t)(m->node_off[g + 1] - m->node_off[g]);
    for (t = 0; t < 4; t++)
        out[t] = np_interp1(phi_local, m->node_phi + a, m->coef + ((size_t)config * 4 + (size_t)t) * tot + a, len);
    return 0;
}

int gp_pair_stiffness_slope(const GpModel *m, int g, double phi, double k[4], double dk[4]) {
    size_t a, mcells, i, tot = m->info.n_nodes;
    const double *x;
    double c, w, dx, ci;
    int slot;
    if (g < 0 || g >= m->info.n_seg) return -1;
    a = (size_t)m->node_off[g];
    mcells = (size_t)(m->node_off[g + 1] - m->node_off[g]) - 1;
    x = m->node_phi + a;
    c = (phi - x[0]) / (x[mcells] - x[0]) * (double)mcells;
    /* min(max(int(c), 0), m - 1): int() truncates toward zero; clamped before the conversion */
    ci = c < 0.0 ? ceil(c) : floor(c);
    if (!(ci > 0.0)) ci = 0.0; /* NaN too: Python's int(nan) raises; never reached from finite angles */
    if (ci > (double)(mcells - 1)) ci = (double)(mcells - 1);
    i = (size_t)ci;
    w = c - (double)i;
    dx = x[i + 1] - x[i];
    for (slot = 0; slot < GP_N_SLOTS; slot++) {
        const double *ks = m->slot_k + (size_t)slot * tot + a;
        if (!m->seg_slots[4 * g + slot]) {
            k[slot] = dk[slot] = 0.0;
            continue;
        }
        k[slot] = ks[i] + w * (ks[i + 1] - ks[i]);
        dk[slot] = (ks[i + 1] - ks[i]) / dx;
    }
    return 0;
}

int gp_stiff_problem(const GpModel *m, double h_s, int direction, int config, char *msg, size_t msg_size) {
    const GpInfo *I = &m->info;
    size_t tot = I->n_nodes, N = 0, nn, n;
    const double *coef;
    double *buf, *K, *Kf, *Kfp, *Kfg, *work, *scale;
    int g, g0, t, rc;
    GeTablesInfo info;
    char e[WHY];
    if (config < 0 || config >= GP_N_CONFIGS) {
        put_msg(msg, msg_size, "config must be in [0, 16]");
        return -1;
    }
    coef = m->coef + (size_t)config * 4 * tot;
    n = (size_t)m->lay.n;
    nn = n * n;
    buf = (double *)malloc((4 * tot + 4 * nn + 4 * n) * sizeof(double));
    if (!buf) {
        put_msg(msg, msg_size, "out of memory");
        return -1;
    }
    K = buf;
    Kf = K + tot;
    Kfp = Kf + tot;
    Kfg = Kfp + tot;
    scale = Kfg + tot;
    work = scale + n;
    /* the blocks: the first segment of each (a, b, m, coefficients) owns one */
    for (g = 0; g < I->n_seg; g++) {
        size_t a = (size_t)m->node_off[g], len = (size_t)(m->node_off[g + 1] - m->node_off[g]);
        int owner = 1;
        for (g0 = 0; g0 < g && owner; g0++) {
            size_t a0 = (size_t)m->node_off[g0], len0 = (size_t)(m->node_off[g0 + 1] - m->node_off[g0]);
            int same = len0 == len && m->seg_a[g0] == m->seg_a[g] && m->seg_b[g0] == m->seg_b[g];
            for (t = 0; t < 4 && same; t++)
                same = memcmp(coef + (size_t)t * tot + a0, coef + (size_t)t * tot + a, len * sizeof(double)) == 0;
            if (same) owner = 0;
        }
        if (!owner) continue;
        memcpy(K + N, coef + a, len * sizeof(double));
        memcpy(Kf + N, coef + tot + a, len * sizeof(double));
        memcpy(Kfp + N, coef + 2 * tot + a, len * sizeof(double));
        memcpy(Kfg + N, coef + 3 * tot + a, len * sizeof(double));
        N += len;
    }
    info.state_scale = scale;
    rc = ge_tables_init(&m->mats, (int)n, K, Kf, Kfp, Kfg, N, direction, h_s, config == GP_FREE, &info, work, e,
                        sizeof e);
    free(buf);
    if (rc == 1) {
        char cb[40], z[40], hs[40], inner[WHY];
        memcpy(inner, e, sizeof e);
        wfmt(e, "the parameters give a model that is not available natively: in contact configuration %d (%s), %s "
             "(c_bearing = %s N s/m, zeta_mesh = %s, step h = %s s); use the pythonfmu GearPair.fmu", config,
             direction < 0 ? "reverse rotation" : "forward rotation", inner, fg(I->cp, 6, cb, sizeof cb),
             fg(I->zeta_mesh, 6, z, sizeof z), fg(h_s, 6, hs, sizeof hs));
    }
    if (rc) put_msg(msg, msg_size, e);
    return rc;
}

int gp_check_stiff(const GpModel *m, double h_s, char *msg, size_t msg_size) {
    int config, dir, rc;
    for (config = 0; config < GP_N_CONFIGS; config++) {
        /* a configuration loads only slots the model has somewhere: 2 and 3 exist with errors only */
        if (config != GP_BACK && (config & 12) && !m->info.extended) continue;
        for (dir = 1; dir >= -1; dir -= 2) {
            if (dir < 0 && !(m->info.mu > 0.0)) break; /* no friction: reverse is the same matrix */
            rc = gp_stiff_problem(m, h_s, dir, config, msg, msg_size);
            if (rc) return rc;
        }
    }
    if (msg && msg_size) msg[0] = '\0';
    return 0;
}
