/* The tip-corner gap and its Chebyshev interpolant (see corner_gap.h): geometry.py's formulas and
 * numpy.polynomial.chebyshev's interpolation, the same operations in the same order. */
#include <math.h>

#include "corner_gap.h"

#define PI 3.141592653589793
#define FLANK_SIGMA (-1.0) /* geometry._FLANK_SIGMA: both loaded flanks, psi counter-clockwise */

static int finite(double x) { return x - x == 0.0; }

static double involute(double a) { return tan(a) - a; }

/* geometry._rotate */
static void rotate(double x, double y, double cx, double cy, double ang, double *ox, double *oy) {
    double c = cos(ang), s = sin(ang), dx = x - cx, dy = y - cy;
    *ox = cx + c * dx - s * dy;
    *oy = cy + s * dx + c * dy;
}

/* geometry._flank_value: Rb [psi - sigma inv(arccos(Rb / r))] of (x, y) about (cx, cy), psi from (rx, ry) */
static double flank_value(double rb, double x, double y, double cx, double cy, double rx, double ry) {
    double dx = x - cx, dy = y - cy, psi = atan2(rx * dy - ry * dx, rx * dx + ry * dy), r = hypot(dx, dy);
    double q = rb / r;
    q = q != q ? q : (q < 1.0 ? q : 1.0); /* numpy.minimum(rb / r, 1.0) */
    return rb * (psi - FLANK_SIGMA * involute(acos(q)));
}

/* geometry.loa_point_m */
static void loa_point(const ge_mesh_line *m, double s, double *x, double *y) {
    double a0 = m->pressure_angle_rad, rb1 = m->rb1_m;
    *x = rb1 * cos(a0) + s * sin(a0);
    *y = -rb1 * sin(a0) + s * cos(a0);
}

/* geometry.flank_gap_m */
static double flank_gap(const ge_mesh_line *m, double x, double y, double dphi, int side) {
    double rb1 = m->rb1_m, rb2 = m->rb2_m, a = m->centre_distance_m;
    double dg = dphi * rb1 / rb2, bx, by, v;
    if (side == GE_LEAVE) {
        double ex, ey;
        loa_point(m, m->loa_end_m, &ex, &ey);
        rotate(x, y, a, 0.0, dg, &bx, &by); /* undo the gear's rotation since exit */
        v = flank_value(rb2, bx, by, a, 0.0, ex - a, ey) - flank_value(rb2, ex, ey, a, 0.0, ex - a, ey);
    } else {
        double ax, ay;
        loa_point(m, m->loa_start_m, &ax, &ay);
        rotate(x, y, 0.0, 0.0, dphi, &bx, &by); /* pinion frame at the entry instant */
        v = flank_value(rb1, bx, by, 0.0, 0.0, ax, ay) - flank_value(rb1, ax, ay, 0.0, 0.0, ax, ay);
    }
    return fabs(v);
}

double ge_corner_gap_m(const ge_mesh_line *m, double dphi, int side) {
    double x, y;
    if (!(finite(dphi) && dphi >= 0)) return NAN;
    if (side == GE_LEAVE) {
        double ex, ey;
        loa_point(m, m->loa_end_m, &ex, &ey);
        rotate(ex, ey, 0.0, 0.0, dphi, &x, &y); /* pinion turns on */
    } else {
        double ax, ay;
        loa_point(m, m->loa_start_m, &ax, &ay);
        rotate(ax, ay, m->centre_distance_m, 0.0, dphi * m->rb1_m / m->rb2_m, &x, &y); /* gear turned back */
    }
    return flank_gap(m, x, y, dphi, side);
}

int ge_corner_gap_series(const ge_mesh_line *m, int side, int deg, double W, double *coef) {
    double x[GE_CHEB_MAX_DEG + 1], y[GE_CHEB_MAX_DEG + 1], v_prev[GE_CHEB_MAX_DEG + 1], v_cur[GE_CHEB_MAX_DEG + 1];
    double off = (1.0 * 0.0 - (-1.0) * W) / 2.0, scl = (W - 0.0) / 2.0; /* mapparms(window, [0, W]) */
    int order = deg + 1, i, k;
    if (deg < 1 || deg > GE_CHEB_MAX_DEG) return -1;
    for (k = 0; k < order; k++) { /* chebpts1: sin(0.5 pi / n * (-n + 1 + 2 k)) */
        double d;
        x[k] = sin(0.5 * PI / (double)order * (double)(-order + 1 + 2 * k));
        d = off + scl * x[k];
        y[k] = ge_corner_gap_m(m, d > 0.0 ? d : 0.0, side);
    }
    /* c = chebvander(x, deg).T @ y, the rows by chebvander's recursion v_i = v_{i-1} 2x - v_{i-2}, each
     * sum over the nodes in index order */
    for (i = 0; i <= deg; i++) {
        double s = 0.0;
        for (k = 0; k < order; k++) {
            double v;
            if (i == 0)
                v = x[k] * 0 + 1;
            else if (i == 1)
                v = x[k];
            else
                v = v_cur[k] * (2 * x[k]) - v_prev[k];
            if (i >= 1) v_prev[k] = i == 1 ? 1.0 : v_cur[k];
            v_cur[k] = v;
            s += v * y[k];
        }
        coef[i] = s;
    }
    coef[0] /= (double)order;
    for (i = 1; i <= deg; i++) coef[i] /= 0.5 * (double)order;
    return 0;
}
