/* The system matrices of the mesh model (see mesh_model.h): gearte_physics/mesh_model.py's
 * MeshModel._build_matrices and _balance_scale, operation for operation. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "mesh_model.h"
#include "../../gearte_physics/_kernel/exact_step.h"

#define AT(m, i, j) ((m)[(size_t)(i) * (size_t)n + (size_t)(j)])

/* the pairwise sum of the row sums k_pair[r][0] + k_pair[r][1], as np.sum over a (rows, 2) array's
 * rows then over the rows (blocks of the row sums, formed on the fly, in numpy's grouping) */
static double row_sum_pairwise(const double *k_pair, size_t n) {
    size_t i;
    if (n < 8) {
        double r = 0.0;
        for (i = 0; i < n; i++) r += k_pair[2 * i] + k_pair[2 * i + 1];
        return r;
    }
    if (n <= 128) {
        double r[8], res;
        size_t j;
        for (j = 0; j < 8; j++) r[j] = k_pair[2 * j] + k_pair[2 * j + 1];
        for (i = 8; i < n - (n % 8); i += 8)
            for (j = 0; j < 8; j++) r[j] += k_pair[2 * (i + j)] + k_pair[2 * (i + j) + 1];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += k_pair[2 * i] + k_pair[2 * i + 1];
        return res;
    } else {
        size_t n2 = n / 2;
        n2 -= n2 % 8;
        return row_sum_pairwise(k_pair, n2) + row_sum_pairwise(k_pair + 2 * n2, n - n2);
    }
}

double gm_k_mean(const double *k_pair, size_t rows) { return row_sum_pairwise(k_pair, rows) / (double)rows; }

static int refuse(char *msg, size_t size, const char *name, double v, const char *allowed) {
    if (msg && size) snprintf(msg, size, "%s must be %s, got %.17g", name, allowed, v);
    return -1;
}

int gm_layout(const GmParams *p, GmLayout *lay, char *msg, size_t msg_size) {
    const struct { const char *name; double v; } pos[] = {
        {"mass_pinion_kg", p->mass_pinion_kg}, {"mass_gear_kg", p->mass_gear_kg},
        {"inertia_pinion_kgm2", p->inertia_pinion_kgm2}, {"inertia_gear_kgm2", p->inertia_gear_kgm2},
        {"base_radius_pinion_m", p->base_radius_pinion_m}, {"base_radius_gear_m", p->base_radius_gear_m},
        {"effective_mass_kg", p->effective_mass_kg}, {"k_mean_N_per_m", p->k_mean_N_per_m}};
    const struct { const char *name; double v; } nonneg[] = {
        {"bearing_stiffness_pinion_N_per_m", p->bearing_stiffness_pinion_N_per_m},
        {"bearing_stiffness_gear_N_per_m", p->bearing_stiffness_gear_N_per_m},
        {"bearing_damping_pinion_Ns_per_m", p->bearing_damping_pinion_Ns_per_m},
        {"bearing_damping_gear_Ns_per_m", p->bearing_damping_gear_Ns_per_m}, {"zeta_mesh", p->zeta_mesh},
        {"k_shaft_in_Nm_per_rad", p->k_shaft_in_Nm_per_rad}, {"c_shaft_in_Nms_per_rad", p->c_shaft_in_Nms_per_rad},
        {"k_shaft_out_Nm_per_rad", p->k_shaft_out_Nm_per_rad},
        {"c_shaft_out_Nms_per_rad", p->c_shaft_out_Nms_per_rad}};
    size_t i;
    int n = GM_N_BASE;
    for (i = 0; i < sizeof pos / sizeof pos[0]; i++)
        if (!(isfinite(pos[i].v) && pos[i].v > 0.0)) return refuse(msg, msg_size, pos[i].name, pos[i].v, "a finite number > 0");
    for (i = 0; i < sizeof nonneg / sizeof nonneg[0]; i++)
        if (!(isfinite(nonneg[i].v) && nonneg[i].v >= 0.0))
            return refuse(msg, msg_size, nonneg[i].name, nonneg[i].v, "a finite number >= 0");
    if (p->k_shaft_in_Nm_per_rad > 0.0 && !(isfinite(p->inertia_shaft_in_kgm2) && p->inertia_shaft_in_kgm2 > 0.0))
        return refuse(msg, msg_size, "inertia_shaft_in_kgm2", p->inertia_shaft_in_kgm2,
                      "a finite number > 0 with a flexible input shaft");
    if (p->k_shaft_out_Nm_per_rad > 0.0 && !(isfinite(p->inertia_shaft_out_kgm2) && p->inertia_shaft_out_kgm2 > 0.0))
        return refuse(msg, msg_size, "inertia_shaft_out_kgm2", p->inertia_shaft_out_kgm2,
                      "a finite number > 0 with a flexible output shaft");
    if (p->n_obs < 0 || p->n_obs > 4096) return refuse(msg, msg_size, "n_obs", p->n_obs, "an integer in [0, 4096]");
    if (p->n_obs > 0 && (p->n_obs_out < 0 || p->n_obs_out > 4096))
        return refuse(msg, msg_size, "n_obs_out", p->n_obs_out, "an integer in [0, 4096]");
    if (p->n_obs > 0 && (!p->obs_A || !p->obs_B || (p->n_obs_out > 0 && !p->obs_C))) {
        if (msg && msg_size) snprintf(msg, msg_size, "the observer chain needs obs_A, obs_B and obs_C");
        return -1;
    }
    lay->a_in = lay->va_in = lay->a_out = lay->va_out = -1;
    if (p->k_shaft_in_Nm_per_rad > 0.0) {
        lay->a_in = n;
        lay->va_in = n + 1;
        n += 2;
    }
    if (p->k_shaft_out_Nm_per_rad > 0.0) {
        lay->a_out = n;
        lay->va_out = n + 1;
        n += 2;
    }
    lay->w0 = n;
    lay->n_obs = p->n_obs;
    lay->n_obs_out = p->n_obs > 0 ? p->n_obs_out : 0;
    lay->two_way = p->n_obs > 0 && p->obs_S != NULL;
    lay->n = n + p->n_obs;
    return 0;
}

/* _balance_scale: the chain's scale factors s[w0 .. w0 + n_obs) balancing |M|'s rows against its
 * columns in diag(1/s) M diag(s), the other states' scale held (Osborne, powers of two, 8 sweeps);
 * tmp: n doubles */
static void balance_scale(const double *absM, int n, int w0, int n_obs, double *s, double *tmp) {
    int sweep, i, j;
    for (sweep = 0; sweep < 8; sweep++) {
        int changed = 0;
        for (i = w0; i < w0 + n_obs; i++) {
            double col, row, f;
            for (j = 0; j < n; j++) tmp[j] = AT(absM, j, i) / s[j];
            col = ge_np_sum(tmp, (size_t)n, 1) * s[i] - AT(absM, i, i);
            for (j = 0; j < n; j++) tmp[j] = AT(absM, i, j) * s[j];
            row = ge_np_sum(tmp, (size_t)n, 1) / s[i] - AT(absM, i, i);
            if (col <= 0.0 || row <= 0.0) continue;
            /* Python's round(): half to even, as nearbyint in the default rounding mode */
            f = ldexp(1.0, (int)nearbyint(0.5 * log2(row / col)));
            if (f != 1.0) {
                s[i] *= f;
                changed = 1;
            }
        }
        if (!changed) break;
    }
}

int gm_build(const GmParams *p, GmMatrices *out, double *work, char *msg, size_t msg_size) {
    GmLayout L;
    int n, i, j, k, wo, no;
    double mp, mg, Ip, Ig, Rb1, Rb2, beta, Om, x0 = 1e-6;
    double *A0 = out->A0, *Cb = out->C_bearing, *m = out->m_row, *md = out->md_row, *w = out->w_row,
           *s = out->scale;
    double rp[GM_N_BASE + 4], rg[GM_N_BASE + 4], gK[GM_N_BASE + 4], gf[GM_N_BASE + 4], gfp[GM_N_BASE + 4],
        gfg[GM_N_BASE + 4], eT[GM_N_BASE + 4], eL[GM_N_BASE + 4];
    const double kb[4] = {p->bearing_stiffness_pinion_N_per_m, p->bearing_stiffness_pinion_N_per_m,
                          p->bearing_stiffness_gear_N_per_m, p->bearing_stiffness_gear_N_per_m};
    const double cb[4] = {p->bearing_damping_pinion_Ns_per_m, p->bearing_damping_pinion_Ns_per_m,
                          p->bearing_damping_gear_Ns_per_m, p->bearing_damping_gear_Ns_per_m};
    const int xq[4] = {GM_XP, GM_YP, GM_XG, GM_YG}, vq[4] = {GM_VXP, GM_VYP, GM_VXG, GM_VYG};
    if (gm_layout(p, &L, msg, msg_size)) return -1;
    n = L.n;
    wo = L.w0;
    no = L.n_obs;
    mp = p->mass_pinion_kg;
    mg = p->mass_gear_kg;
    Ip = p->inertia_pinion_kgm2;
    Ig = p->inertia_gear_kgm2;
    Rb1 = p->base_radius_pinion_m;
    Rb2 = p->base_radius_gear_m;
    beta = 2.0 * p->zeta_mesh * sqrt(p->effective_mass_kg / p->k_mean_N_per_m);
    out->beta_s = beta;
    memset(A0, 0, (size_t)n * (size_t)n * sizeof *A0);
    AT(A0, GM_XP, GM_VXP) = 1.0;
    AT(A0, GM_YP, GM_VYP) = 1.0;
    AT(A0, GM_XG, GM_VXG) = 1.0;
    AT(A0, GM_YG, GM_VYG) = 1.0;
    AT(A0, GM_U, GM_VU) = 1.0;
    AT(A0, GM_TH, GM_OM) = 1.0;
    /* the rows below touch the first lay.w0 states only (the mechanical part and the drive line) */
    for (j = 0; j < wo; j++) {
        eT[j] = j == GM_TIN ? 1.0 : 0.0;
        eL[j] = j == GM_TLOAD ? 1.0 : 0.0;
        /* torque on the pinion body besides the mesh (rp . z), torque opposing the gear body (rg . z) */
        rp[j] = L.a_in >= 0 ? p->k_shaft_in_Nm_per_rad * (j == L.a_in ? 1.0 : 0.0) +
                                  p->c_shaft_in_Nms_per_rad * (j == L.va_in ? 1.0 : 0.0)
                            : eT[j];
        rg[j] = L.a_out >= 0 ? p->k_shaft_out_Nm_per_rad * (j == L.a_out ? 1.0 : 0.0) +
                                   p->c_shaft_out_Nms_per_rad * (j == L.va_out ? 1.0 : 0.0)
                             : eL[j];
        gK[j] = gf[j] = gfp[j] = gfg[j] = 0.0;
    }
    for (j = 0; j < wo; j++) {
        AT(A0, GM_OM, j) += rp[j] / Ip;
        AT(A0, GM_VU, j) += Rb1 * rp[j] / Ip + Rb2 * rg[j] / Ig;
    }
    AT(A0, GM_E0, GM_E1) = 1.0;
    AT(A0, GM_E1, GM_E2) = 1.0;
    gK[GM_VYP] = -1.0 / mp; /* response to F (the total mesh force) */
    gK[GM_VYG] = 1.0 / mg;
    gK[GM_OM] = -Rb1 / Ip;
    gK[GM_VU] = -Rb1 * Rb1 / Ip - Rb2 * Rb2 / Ig;
    gf[GM_VXP] = 1.0 / mp; /* response to sum Ff */
    gf[GM_VXG] = -1.0 / mg;
    gfp[GM_OM] = 1.0 / Ip; /* to sum Ff s_p */
    gfp[GM_VU] = Rb1 / Ip;
    gfg[GM_VU] = Rb2 / Ig; /* to sum Ff s_g */
    if (L.a_in >= 0) { /* a_in'' = theta_in'' - theta_p'' */
        double Jin = p->inertia_shaft_in_kgm2;
        AT(A0, L.a_in, L.va_in) = 1.0;
        for (j = 0; j < wo; j++) AT(A0, L.va_in, j) += eT[j] / Jin - rp[j] / Jin - rp[j] / Ip;
        gK[L.va_in] = Rb1 / Ip;
        gfp[L.va_in] = -1.0 / Ip;
    }
    if (L.a_out >= 0) { /* a_out'' = theta_g'' - theta_out'' */
        double Jout = p->inertia_shaft_out_kgm2;
        AT(A0, L.a_out, L.va_out) = 1.0;
        for (j = 0; j < wo; j++) AT(A0, L.va_out, j) += -rg[j] / Ig - rg[j] / Jout + eL[j] / Jout;
        gK[L.va_out] = Rb2 / Ig;
        gfg[L.va_out] = -1.0 / Ig;
    }
    /* bearing forces on the housing (N): F_bx_p, F_by_p, F_bx_g, F_by_g = Cb z; with the two-way
     * housing each bearing spans centre -> seat: F_b = k (x - s) + c (x' - s') */
    memset(Cb, 0, 4 * (size_t)n * sizeof *Cb);
    memset(out->seat_rows, 0, 8 * (size_t)n * sizeof *out->seat_rows);
    for (i = 0; i < 4; i++) {
        Cb[(size_t)i * n + xq[i]] = kb[i];
        Cb[(size_t)i * n + vq[i]] = cb[i];
    }
    if (L.two_way) {
        const double *S = p->obs_S;
        for (i = 0; i < 8; i++)
            for (j = 0; j < no; j++) out->seat_rows[(size_t)i * n + wo + j] = S[(size_t)i * no + j];
        for (i = 0; i < 4; i++)
            for (j = 0; j < no; j++)
                Cb[(size_t)i * n + wo + j] = -(kb[i] * S[(size_t)i * no + j] + cb[i] * S[(size_t)(4 + i) * no + j]);
    }
    for (j = 0; j < n; j++) {
        AT(A0, GM_VXP, j) -= Cb[j] / mp;
        AT(A0, GM_VYP, j) -= Cb[(size_t)n + j] / mp;
        AT(A0, GM_VXG, j) -= Cb[2 * (size_t)n + j] / mg;
        AT(A0, GM_VYG, j) -= Cb[3 * (size_t)n + j] / mg;
    }
    if (no) {
        const double *Ah = p->obs_A, *Bh = p->obs_B, *Ch = p->obs_C;
        for (i = 0; i < no; i++) /* A0[wo] += Bh @ Cb (the product summed in order over the 4 forces) */
            for (j = 0; j < n; j++) {
                double acc = 0.0;
                for (k = 0; k < 4; k++) acc += Bh[(size_t)i * 4 + k] * Cb[(size_t)k * n + j];
                AT(A0, wo + i, j) += acc;
            }
        for (i = 0; i < no; i++)
            for (j = 0; j < no; j++) AT(A0, wo + i, wo + j) += Ah[(size_t)i * no + j];
        if (out->C_obs) {
            memset(out->C_obs, 0, (size_t)L.n_obs_out * (size_t)n * sizeof *out->C_obs);
            for (i = 0; i < L.n_obs_out; i++)
                for (j = 0; j < no; j++) out->C_obs[(size_t)i * n + wo + j] = Ch[(size_t)i * no + j];
        }
    }
    /* mesh deflection and its rate as rows (E0, E1: the excitation); F = K (w . z) */
    for (j = 0; j < n; j++) m[j] = md[j] = 0.0;
    m[GM_U] = 1.0; m[GM_YP] = 1.0; m[GM_YG] = -1.0; m[GM_E0] = 1.0;
    md[GM_VU] = 1.0; md[GM_VYP] = 1.0; md[GM_VYG] = -1.0; md[GM_E1] = 1.0;
    for (j = 0; j < n; j++) w[j] = m[j] + beta * md[j];
    for (i = 0; i < n; i++) {
        double a = i < wo ? gK[i] : 0.0, b = i < wo ? gf[i] : 0.0, c = i < wo ? gfp[i] : 0.0,
               d = i < wo ? gfg[i] : 0.0;
        for (j = 0; j < n; j++) {
            AT(out->AK, i, j) = a * w[j];
            AT(out->Af, i, j) = b * w[j];
            AT(out->Afp, i, j) = c * w[j];
            AT(out->Afg, i, j) = d * w[j];
        }
    }
    /* the state scaling of the exact step: physical magnitudes */
    Om = sqrt(p->k_mean_N_per_m / p->effective_mass_kg);
    for (j = 0; j < n; j++) s[j] = 1.0;
    s[GM_XP] = s[GM_YP] = s[GM_XG] = s[GM_YG] = s[GM_U] = x0;
    s[GM_TH] = x0 / Rb1;
    s[GM_VXP] = s[GM_VYP] = s[GM_VXG] = s[GM_VYG] = s[GM_VU] = x0 * Om;
    s[GM_OM] = x0 * Om / Rb1;
    s[GM_TIN] = p->k_mean_N_per_m * x0 * Rb1;
    s[GM_TLOAD] = p->k_mean_N_per_m * x0 * Rb2;
    s[GM_E0] = x0;
    s[GM_E1] = x0 * Om;
    s[GM_E2] = x0 * Om * Om;
    if (L.a_in >= 0) {
        s[L.a_in] = x0 / Rb1;
        s[L.va_in] = x0 * Om / Rb1;
    }
    if (L.a_out >= 0) {
        s[L.a_out] = x0 / Rb1;
        s[L.va_out] = x0 * Om / Rb1;
    }
    if (no) { /* the chain's states balanced against the fixed mechanical scale, on |A0 + k_mean AK| */
        double *absM = work;
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) AT(absM, i, j) = fabs(AT(A0, i, j) + p->k_mean_N_per_m * AT(out->AK, i, j));
        balance_scale(absM, n, wo, no, s, work + (size_t)n * (size_t)n);
    }
    return 0;
}
