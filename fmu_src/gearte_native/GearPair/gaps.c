/* Tip-corner gaps and their tables (see gaps.h): gearte_physics/geometry.py's off-path clearances
 * (the shared _kernel/corner_gap.c) and contact.py's GapTable / CornerTable, the same formulas in the
 * same order. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "gaps.h"
#include "roots.h"
#include "../../gearte_physics/_kernel/corner_gap.h"

static int finite(double x) { return x - x == 0.0; }

/* the pair's scalars the shared corner gap (_kernel/corner_gap.c) reads */
static ge_mesh_line mesh_line(const gg_pair *p) {
    ge_mesh_line m;
    m.rb1_m = gg_base_radius_m(&p->pinion);
    m.rb2_m = gg_base_radius_m(&p->gear);
    m.centre_distance_m = gg_pitch_radius_m(&p->pinion) + gg_pitch_radius_m(&p->gear);
    m.pressure_angle_rad = p->pinion.pressure_angle_rad;
    m.loa_start_m = gg_loa_start_m(p);
    m.loa_end_m = gg_loa_end_m(p);
    return m;
}

double gt_corner_gap_m(const gg_pair *p, double dphi, int side) {
    ge_mesh_line m = mesh_line(p);
    return ge_corner_gap_m(&m, dphi, side);
}

double gt_broken_tooth_gap_m(const gg_pair *p, double phi) {
    double P = gg_mesh_period_rad(p), D = gg_double_contact_rad(p), gl, ge;
    if (!(phi > D && phi < P)) return 0.0;
    gl = gt_corner_gap_m(p, phi - D, GT_LEAVE);
    ge = gt_corner_gap_m(p, P - phi > 0.0 ? P - phi : 0.0, GT_ENTER);
    return gl < ge ? gl : ge; /* numpy.minimum of finite values */
}

/* ---- numpy.polynomial.chebyshev, the parts the tables use ------------------------------------------ */
/* Chebyshev.interpolate(lambda x: corner_gap_m(pair, clip(x, 0, None), side), deg, domain=[0, W]): the
 * shared interpolant (contact.py takes the same coefficients through the kernel's library) */
static void cheb_interpolate_corner_gap(const gg_pair *p, int side, int deg, double W, double *coef) {
    ge_mesh_line m = mesh_line(p);
    ge_corner_gap_series(&m, side, deg, W, coef); /* deg is GT_GAP_DEG or GT_CORNER_DEG: in range */
}

/* chebval (Clenshaw) at window coordinate t */
static double chebval(const double *c, int n, double t) {
    double c0, c1, x2;
    int i;
    if (n == 1) return c[0];
    if (n == 2) return c[0] + c[1] * t;
    x2 = 2 * t;
    c0 = c[n - 2];
    c1 = c[n - 1];
    for (i = 3; i <= n; i++) {
        double tmp = c0;
        c0 = c[n - i] - c1;
        c1 = tmp + c1 * x2;
    }
    return c0 + c1 * t;
}

/* chebder(c, 1, scl) of the n coefficients c into der (n - 1 of them); c is overwritten */
static void chebder1(double *c, int n, double scl, double *der) {
    int j;
    n = n - 1;
    for (j = 0; j <= n; j++) c[j] *= scl;
    for (j = n; j > 2; j--) {
        der[j - 1] = (double)(2 * j) * c[j];
        c[j - 2] += ((double)j * c[j]) / (double)(j - 2);
    }
    if (n > 1) der[1] = 4 * c[2];
    der[0] = c[1];
}

/* a series on [0, W] sampled with its first two derivatives at d = i W / cells, i <= cells */
static void sample_series(const double *coef, int n, double W, int cells, double dx, double *g0, double *g1,
                          double *g2) {
    double c[64], d1[64], d2[64], off = (W * -1.0 - 0.0 * 1.0) / W, scl = 2.0 / W;
    int i;
    memcpy(c, coef, (size_t)n * sizeof *c);
    chebder1(c, n, scl, d1); /* .deriv(1) */
    memcpy(c, coef, (size_t)n * sizeof *c);
    chebder1(c, n, scl, d2); /* .deriv(2): chebder with m = 2 differentiates twice, scaling each time */
    chebder1(d2, n - 1, scl, c);
    memcpy(d2, c, (size_t)(n - 2) * sizeof *c);
    for (i = 0; i <= cells; i++) {
        double t = off + scl * ((double)i * dx);
        g0[i] = chebval(coef, n, t);
        g1[i] = chebval(d1, n - 1, t);
        g2[i] = chebval(d2, n - 2, t);
    }
}

static double series_at(const double *coef, int n, double W, double d) {
    double off = (W * -1.0 - 0.0 * 1.0) / W, scl = 2.0 / W;
    return chebval(coef, n, off + scl * d);
}

/* numpy.polynomial's trimseq after an addition: drop trailing exact zeros (keep one coefficient) */
static int trimmed(const double *c, int n) {
    while (n > 1 && c[n - 1] == 0) n--;
    return n;
}

typedef struct {
    const gt_gap_table *t;
} crossing;

static double branch_difference(double d, void *ctx) {
    const gt_gap_table *t = ((const crossing *)ctx)->t;
    return series_at(t->cheb[0], t->n_coef[0], t->W, d) - series_at(t->cheb[1], t->n_coef[1], t->W, t->W - d);
}

int gt_gap_table_build(const gg_pair *p, double tip_relief_pinion_m, double tip_relief_gear_m, gt_gap_table *t,
                       char *why, size_t why_n) {
    double lo, hi, x;
    int b;
    crossing cr;
    if (!(finite(tip_relief_pinion_m) && tip_relief_pinion_m >= 0)) {
        snprintf(why, why_n, "tip_relief_pinion_m must be finite and >= 0 m, got %.17g", tip_relief_pinion_m);
        return 1;
    }
    if (!(finite(tip_relief_gear_m) && tip_relief_gear_m >= 0)) {
        snprintf(why, why_n, "tip_relief_gear_m must be finite and >= 0 m, got %.17g", tip_relief_gear_m);
        return 1;
    }
    memset(t, 0, sizeof *t);
    t->P = gg_mesh_period_rad(p);
    t->D = gg_double_contact_rad(p);
    t->W = t->P - t->D;
    for (b = 0; b < 2; b++) {
        cheb_interpolate_corner_gap(p, b == 0 ? GT_LEAVE : GT_ENTER, GT_GAP_DEG, t->W, t->cheb[b]);
        t->n_coef[b] = GT_GAP_DEG + 1;
    }
    if (tip_relief_pinion_m != 0.0 || tip_relief_gear_m != 0.0) { /* relieved corners: constant offsets */
        t->cheb[0][0] += tip_relief_pinion_m;
        t->cheb[1][0] += tip_relief_gear_m;
        t->n_coef[0] = trimmed(t->cheb[0], t->n_coef[0]);
        t->n_coef[1] = trimmed(t->cheb[1], t->n_coef[1]);
    }
    lo = series_at(t->cheb[0], t->n_coef[0], t->W, 0.0) - series_at(t->cheb[1], t->n_coef[1], t->W, t->W);
    hi = series_at(t->cheb[0], t->n_coef[0], t->W, t->W) - series_at(t->cheb[1], t->n_coef[1], t->W, 0.0);
    if (lo >= 0.0) { /* (unequal reliefs only) the leaving corner stands further back throughout */
        x = 0.0;
    } else if (hi <= 0.0) { /* ... or the entering one */
        x = t->W;
    } else {
        cr.t = t;
        if (gr_brentq(branch_difference, &cr, 0.0, t->W, 1e-15, 1e-15, 100, &x, why, why_n)) return 1;
    }
    t->phi_x = t->D + x;
    t->max_gap_m = series_at(t->cheb[0], t->n_coef[0], t->W, x);
    t->dx = t->W / GT_GAP_CELLS;
    t->inv_dx = GT_GAP_CELLS / t->W;
    for (b = 0; b < 2; b++)
        sample_series(t->cheb[b], t->n_coef[b], t->W, GT_GAP_CELLS, t->dx, t->tab[b][0], t->tab[b][1], t->tab[b][2]);
    return 0;
}

int gt_corner_table_build(const gg_pair *p, double span_rad, gt_corner_table *t, char *why, size_t why_n) {
    double coef[GT_CORNER_DEG + 1];
    int side;
    if (!(finite(span_rad) && span_rad > 0)) {
        snprintf(why, why_n, "span_rad must be finite and > 0 rad, got %.17g", span_rad);
        return 1;
    }
    memset(t, 0, sizeof *t);
    t->span = span_rad;
    t->dx = span_rad / GT_CORNER_CELLS;
    t->inv_dx = GT_CORNER_CELLS / span_rad;
    for (side = 0; side < 2; side++) {
        cheb_interpolate_corner_gap(p, side, GT_CORNER_DEG, span_rad, coef);
        sample_series(coef, GT_CORNER_DEG + 1, span_rad, GT_CORNER_CELLS, t->dx, t->tab[side][0], t->tab[side][1],
                      t->tab[side][2]);
    }
    return 0;
}
