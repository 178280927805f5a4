"""Fillet-foundation (gear body) compliance of Sainsot, Velex & Duverger (2004).

    1/kf = cos^2(a1) / (E L) * { L* (uf/Sf)^2 + M* (uf/Sf) + P* (1 + Q* tan^2(a1)) }
    X*(hf, thf) = A/thf^2 + B hf^2 + C hf/thf + D/thf + E hf + F,   X* in {L*, M*, P*, Q*}

hf = Rr / r_int (root radius over bore radius), thf = alpha3 (half tooth angle at the root circle),
Sf = 2 Rr thf (a product; the seed prints "2 Rr / a3"), uf = Rb / cos(a1) - Rr cos(alpha3): the distance
along the centre line from the root section to where the load line crosses it.

The coefficient table is the one in ``docs/physics.md`` §2 ("as commonly quoted from Sainsot 2004").
Checked against a second, independent source: petrobras/ross, ``ross/gear_mesh_TVMS.py``
(``_gear_body_polynominal``), which carries identical values and signs. The seed's Table 1 lost the
signs of L*.B and M*.B; it is not used. Sainsot fitted the formula for 1.4 <= hf <= 7 and
0.01 <= thf <= 0.12 rad.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SAINSOT_COEFFICIENTS", "HF_RANGE", "THETAF_RANGE_RAD", "sainsot_polynomials",
           "fillet_compliance_m_per_N"]

#: X* -> (A, B, C, D, E, F).  One table, one place.
SAINSOT_COEFFICIENTS: dict[str, tuple[float, float, float, float, float, float]] = {
    "L": (-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045),
    "M": (60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086),
    "P": (-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236),
    "Q": (-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904),
}
#: Fitted range of the polynomials (Sainsot et al. 2004).
HF_RANGE = (1.4, 7.0)
THETAF_RANGE_RAD = (0.01, 0.12)


def sainsot_polynomials(hf: float, thetaf_rad: float) -> dict[str, float]:
    """Evaluate L*, M*, P*, Q* at ``hf`` (Rr / bore radius) and ``thetaf_rad`` (alpha3, rad)."""
    out = {}
    for key, (a, b, c, d, e, f) in SAINSOT_COEFFICIENTS.items():
        out[key] = (a / thetaf_rad ** 2 + b * hf ** 2 + c * hf / thetaf_rad + d / thetaf_rad
                    + e * hf + f)
    return out


def fillet_compliance_m_per_N(alpha1_rad, base_radius_m: float, root_radius_m: float,
                              alpha3_rad: float, bore_radius_m: float, width_m: float,
                              youngs_modulus_Pa: float):
    """Fillet-foundation compliance 1/kf (m/N) at contact angle(s) ``alpha1_rad`` (vectorised).

    Parameters
    ----------
    alpha1_rad : array_like
        Contact angle(s) of this gear (rad).
    base_radius_m, root_radius_m, bore_radius_m, width_m : float
        Rb, Rr, r_int and face width L (m).
    alpha3_rad : float
        Half tooth angle on the root circle (rad), Sainsot's theta_f.
    youngs_modulus_Pa : float
        E (Pa).
    """
    a1 = np.asarray(alpha1_rad, dtype=float)
    poly = sainsot_polynomials(root_radius_m / bore_radius_m, alpha3_rad)
    sf = 2.0 * root_radius_m * alpha3_rad
    uf = base_radius_m / np.cos(a1) - root_radius_m * np.cos(alpha3_rad)
    ratio = uf / sf
    return (np.cos(a1) ** 2 / (youngs_modulus_Pa * width_m)
            * (poly["L"] * ratio ** 2 + poly["M"] * ratio + poly["P"] * (1.0 + poly["Q"] * np.tan(a1) ** 2)))
