/* Pair errors and their table (see pair_errors.h): gearte_physics/pair_errors.py, the same operations
 * in the same order (the Vandermonde inverse: Gauss-Jordan with partial pivoting, pair_errors.py's
 * _vandermonde_inverse; the product: sums over the nodes in index order), so that both builds' tables
 * are the same to the bit. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pair_errors.h"

#define PI 3.141592653589793

static long gcd(long a, long b) {
    while (b) {
        long t = a % b;
        a = b;
        b = t;
    }
    return a;
}

long gp_hunting_cycles(const gg_pair *p) {
    long z1 = p->pinion.teeth, z2 = p->gear.teeth;
    return z1 / gcd(z1, z2) * z2;
}

static long mod(long k, long z) { return ((k % z) + z) % z; }

static int perfect(const gm_gear_errors *e) { return e == NULL || e->grade == 0; }

double gp_pair_error_m(const gg_pair *p, const gm_gear_errors *ep, const gm_gear_errors *eg, const gm_mounting *mnt,
                       double th_p, double th_g, long k, double s, int inc_p, int inc_g) {
    double s_mid = 0.5 * (gg_loa_start_m(p) + gg_loa_end_m(p)), L = gg_loa_end_m(p) - gg_loa_start_m(p);
    double xi_p = (s - s_mid) / L, e = 0.0;
    int g;
    for (g = 0; g < 2; g++) {
        const gm_gear_errors *err = g == 0 ? ep : eg;
        long tooth;
        double xi = g == 0 ? xi_p : -xi_p, form;
        const double *co;
        if (perfect(err)) continue;
        tooth = mod(k, g == 0 ? p->pinion.teeth : p->gear.teeth);
        co = err->profile_form_coef_m[tooth];
        form = co[0] + xi * (co[1] + xi * (co[2] + xi * co[3]));
        e = e + err->pitch_residual_m[tooth] + err->profile_slope_m[tooth] * xi + form;
    }
    for (g = 0; g < 2; g++) {
        double a, ph;
        if (!(g == 0 ? inc_p : inc_g)) continue;
        gm_total_eccentricity(g == 0 ? ep : eg, mnt, g, &a, &ph);
        if (a > 0.0) e = e + a * sin((g == 0 ? th_p : th_g) + ph);
    }
    return e;
}

/* the inverse of the 4 x 4 matrix m (row major), Gauss-Jordan with partial pivoting */
static void inverse4(const double *m, double *inv) {
    double a[4][8];
    int i, j, r;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 8; j++) a[i][j] = j < 4 ? m[4 * i + j] : (j - 4 == i ? 1.0 : 0.0);
    for (i = 0; i < 4; i++) {
        int piv = i;
        for (r = i + 1; r < 4; r++)
            if (fabs(a[r][i]) > fabs(a[piv][i])) piv = r;
        if (piv != i)
            for (j = 0; j < 8; j++) {
                double t = a[i][j];
                a[i][j] = a[piv][j];
                a[piv][j] = t;
            }
        for (r = 0; r < 4; r++) {
            double f;
            if (r == i) continue;
            f = a[r][i] / a[i][i];
            for (j = i; j < 8; j++) a[r][j] -= f * a[i][j];
        }
    }
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) inv[4 * i + j] = a[i][4 + j] / a[i][i];
}

static int check_teeth(const gm_gear_errors *e, int teeth, const char *name, char *why, size_t n) {
    if (e != NULL && e->teeth != teeth) {
        snprintf(why, n, "%s.teeth must equal the pair's (%d), got %d", name, teeth, e->teeth);
        return 1;
    }
    return 0;
}

int gp_error_table_build(const gg_pair *p, const gm_gear_errors *ep, const gm_gear_errors *eg, const gm_mounting *mnt,
                         int include_gear_ecc, gp_error_table *t, char *why, size_t why_n) {
    long H, c;
    double P = gg_mesh_period_rad(p), u[4], vander[16], inv[16], rb1 = gg_base_radius_m(&p->pinion);
    double ratio = (double)p->pinion.teeth / (double)p->gear.teeth, loa_start = gg_loa_start_m(p);
    int i, n;
    memset(t, 0, sizeof *t);
    if (check_teeth(ep, p->pinion.teeth, "errors_p", why, why_n) || check_teeth(eg, p->gear.teeth, "errors_g", why, why_n))
        return 1;
    H = gp_hunting_cycles(p);
    t->coef = (double *)malloc((size_t)H * 8 * sizeof *t->coef);
    if (!t->coef) {
        snprintf(why, why_n, "out of memory (error table of %ld cycles)", H);
        return 1;
    }
    for (n = 0; n < 4; n++) u[n] = 0.5 * (1.0 - cos((double)(2 * n + 1) * PI / 8)) * P; /* _CHEB_NODES P */
    for (n = 0; n < 4; n++)
        for (i = 0; i < 4; i++) vander[4 * n + i] = i == 0 ? 1.0 : (i == 1 ? u[n] : (i == 2 ? u[n] * u[n] : u[n] * u[n] * u[n]));
    inverse4(vander, inv);
    for (c = 0; c < H; c++) {
        int slot;
        for (slot = 0; slot < 2; slot++) {
            double f[4];
            for (n = 0; n < 4; n++) {
                double th = (double)c * P + u[n], s = loa_start + rb1 * (u[n] + P * (double)slot);
                f[n] = gp_pair_error_m(p, ep, eg, mnt, th, th * ratio, c - slot, s, 1, include_gear_ecc);
            }
            for (i = 0; i < 4; i++) { /* coef = f @ inv(vander).T */
                double acc = f[0] * inv[4 * i];
                for (n = 1; n < 4; n++) acc += f[n] * inv[4 * i + n];
                t->coef[(c * 2 + slot) * 4 + i] = acc;
            }
        }
    }
    t->mesh_period_rad = P;
    t->double_contact_rad = gg_double_contact_rad(p);
    t->n_cycles = H;
    gm_total_eccentricity(ep, mnt, 0, &t->eccentricity_pinion[0], &t->eccentricity_pinion[1]);
    gm_total_eccentricity(eg, mnt, 1, &t->eccentricity_gear[0], &t->eccentricity_gear[1]);
    t->gear_eccentricity_in_table = include_gear_ecc != 0;
    return 0;
}

int gp_excitation_table(const gg_pair *p, int grade, long long pinion_specimen, long long gear_specimen,
                        long long mounting, int include_gear_ecc, gp_error_table *out, char *why, size_t why_n) {
    gm_gear_errors *e = NULL;
    gm_mounting mnt;
    int rc;
    memset(out, 0, sizeof *out);
    if (!(grade >= 0 && grade <= 12)) {
        snprintf(why, why_n, "grade must be an integer in 0..12 (0 = perfect geometry, 1..12), got %d", grade);
        return 1;
    }
    if (pinion_specimen < 0 || gear_specimen < 0 || mounting < 0) {
        snprintf(why, why_n, "%s must be an integer >= 0, got %lld",
                 pinion_specimen < 0 ? "pinion_specimen" : (gear_specimen < 0 ? "gear_specimen" : "mounting"),
                 pinion_specimen < 0 ? pinion_specimen : (gear_specimen < 0 ? gear_specimen : mounting));
        return 1;
    }
    if (grade == 0) return 2;
    e = (gm_gear_errors *)malloc(2 * sizeof *e);
    if (!e) {
        snprintf(why, why_n, "out of memory");
        return 1;
    }
    rc = gm_draw_gear_errors(&p->pinion, grade, pinion_specimen, GM_PINION, &e[0], why, why_n) ||
         gm_draw_gear_errors(&p->gear, grade, gear_specimen, GM_GEAR, &e[1], why, why_n) ||
         gm_draw_mounting(mounting, p, &mnt, why, why_n) ||
         gp_error_table_build(p, &e[0], &e[1], &mnt, include_gear_ecc, out, why, why_n);
    free(e);
    return rc ? 1 : 0;
}

void gp_error_table_free(gp_error_table *t) {
    free(t->coef);
    t->coef = NULL;
}
