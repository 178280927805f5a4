/* The tip-corner gap off the path of contact and its Chebyshev interpolant in C99, used by both builds
 * (contact.CornerTable and contact.GapTable through the kernel's library, the native GearPair's gaps.c),
 * so that their corner and broken-tooth gap tables are the same to the bit: gearte_physics/geometry.py's
 * corner_gap_m (exact involute geometry, libm's trigonometry) sampled at numpy.polynomial.chebyshev's
 * chebpts1 and interpolated as Chebyshev.interpolate does (chebvander's rows, the sums over the nodes in
 * index order). */
#ifndef GEARTE_CORNER_GAP_H
#define GEARTE_CORNER_GAP_H

/* the scalars of a gear pair the corner gap reads (geometry.GearPair's properties of the same names) */
typedef struct {
    double rb1_m, rb2_m;            /* base radii, pinion and gear */
    double centre_distance_m;
    double pressure_angle_rad;
    double loa_start_m, loa_end_m;  /* the active path's ends from T1 */
} ge_mesh_line;

enum { GE_LEAVE = 0, GE_ENTER = 1 }; /* geometry._SIDES */

/* the largest degree ge_corner_gap_series takes */
#define GE_CHEB_MAX_DEG 63

/* geometry.corner_gap_m (m) at dphi_rad >= 0 of pinion rotation off the path, side GE_LEAVE (the leaving
 * pinion tip corner against its gear flank) or GE_ENTER (the entering gear tip corner against its pinion
 * flank); NaN where dphi_rad is negative or not finite */
double ge_corner_gap_m(const ge_mesh_line *m, double dphi_rad, int side);

/* the deg + 1 coefficients of Chebyshev.interpolate(lambda d: corner_gap_m(pair, clip(d, 0, None), side),
 * deg, domain=[0, W]) into coef; 0, or -1 where deg is not in 1 .. GE_CHEB_MAX_DEG */
int ge_corner_gap_series(const ge_mesh_line *m, int side, int deg, double W, double *coef);

#endif
