"""Physical gears and their mounting: the manufacturing and assembly errors of a spur-gear pair.

:func:`draw_gear_errors` draws one physical gear (pitch, profile slope and form deviations per tooth,
tooth-to-bore eccentricity) from its specimen number, sized by its ISO 1328-1:2013 class
(:mod:`gearte_physics.iso1328`); :func:`draw_mounting` draws how a pair is assembled (fit eccentricity
and seat runout of each gear on its shaft) from a mounting number. Every draw uses
``numpy.random.default_rng(numpy.random.SeedSequence([STREAM_TAG, number]))`` with one tag per kind of
object (the ``STREAM_*`` constants; docs/physics.md, "A physical gear: the specimen"), so a number is
the same physical object in every run; the grade only scales draws made once in normalised units. The
excitation these errors give along the line of action is :mod:`gearte_physics.pair_errors`. See
``docs/physics.md``, "Manufacturing errors (ISO 1328-1)".

Sign: every deviation is given for the loaded (drive-side) flank as **plus material**: positive = the
flank stands proud of its design position towards its mate. For the pinion that is a tooth *ahead* in
its direction of rotation; for the gear (loaded flank trailing) a tooth *behind*. Teeth are numbered
in the order they enter the mesh (tooth 0 in mesh cycle 0).

Example
-------
>>> from gearte_physics.presets import get_preset
>>> from gearte_physics.manufacturing import draw_gear_errors, draw_mounting
>>> pair = get_preset("rig").pair
>>> ep = draw_gear_errors(pair.pinion, grade=6, specimen=1, role="pinion")
>>> ep.cumulative_pitch_m.shape, bool(abs(ep.single_pitch_m.sum()) < 1e-18)
((50,), True)
>>> bool(0.7 < ep.pitch_ptp_m / (ep.tolerances_m["F_pT"] * 0.9397) < 1.0)   # ptp F_p in its grade
True
>>> mnt = draw_mounting(0, pair)                                  # the assembly of both gears
>>> mnt.fit_eccentricity_m.shape
(2,)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import GearGeometry, GearPair
from .iso1328 import GRADE_RANGE, _check_grade, gear_tolerances_m, step_factor

__all__ = [
    "STREAM_PINION_SPECIMEN", "STREAM_GEAR_SPECIMEN", "STREAM_GEAR_MOUNTING", "STREAM_ENCODER_MOUNTING",
    "DRAW_MODEL_VERSION", "GearErrors", "draw_gear_errors", "MountingErrors", "draw_mounting",
    "total_eccentricity", "fit_clearance_max_m", "seat_runout_max_m",
]

# ---- random streams: one tag per kind of physical object ----------------------------
STREAM_PINION_SPECIMEN = 1328_01   #: pinion specimen number -> the physical pinion's deviations
STREAM_GEAR_SPECIMEN = 1328_02     #: gear specimen number -> the physical gear's deviations
STREAM_GEAR_MOUNTING = 1328_03     #: mounting number -> fit eccentricity and seat runout of both gears
#: reserved, never drawn from here: the encoders' disc eccentricity and coupling misalignment of a mounting
#: number come from a stream of their own, cosim.sensors.ENCODER_MOUNTING_TAG
STREAM_ENCODER_MOUNTING = 1328_04
#: Version of the draw model. The order and kind of the draws are part of a specimen's definition;
#: changing them changes every specimen, so bump this and say so in docs/physics.md.
DRAW_MODEL_VERSION = 1

_UM = 1e-6
_MM = 1e-3
_SQRT2 = math.sqrt(2.0)


# =================================================================================================
# 2. physical gears
# =================================================================================================
#: A gear "of grade A": every parameter's realised deviation lies between the tolerance of class A-1
#: (1/sqrt 2 of class A's) and, with a margin for the standard's rounding, class A's own tolerance.
#: The fraction of the tolerance each parameter reaches is drawn uniformly in this band.
_FILL_BAND = (1.0 / _SQRT2, 0.95)
_SLOPE_SCATTER = 0.35      # tooth-to-tooth scatter of f_Halpha relative to the (uniform) common slope
_FORM_PHASE_SCATTER_RAD = 0.5   # tooth-to-tooth scatter of the form shape's phase (common phase + jitter)
_FORM_AMPLITUDE_MIN = 0.5  # per-tooth form amplitude uniform in [0.5, 1] of the gear's largest
_GRID = np.linspace(-0.5, 0.5, 2001)


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class GearErrors:
    """The deviations of one physical gear's loaded flanks (SI, m along the line of action).

    Signs: plus material (module docstring). Tooth k is the k-th tooth to enter the mesh (tooth 0 in
    cycle 0). Arrays are read-only.

    Attributes
    ----------
    role : {"pinion", "gear"}
    specimen : int
    grade : int
        0 = perfect (all zero), else the ISO 1328-1:2013 class the draw was scaled to.
    teeth : int
    single_pitch_m : (Z,) ndarray
        f_p[k] = F_p[k] - F_p[k-1] (cyclic): the deviation of the pitch from tooth k-1 to tooth k.
        Sums to 0 over the gear.
    cumulative_pitch_m : (Z,) ndarray
        F_p[k]: position deviation of tooth k relative to the mean tooth position (the body angle's
        datum), as a pitch checker turning the gear about its bore axis measures it: the eccentric
        part ``eccentricity_m sin(2 pi k / Z + eccentricity_phase_rad)`` plus the residual.
        ``F_p = cumsum(f_p) - mean(cumsum(f_p))``.
    pitch_residual_m : (Z,) ndarray
        F_p minus its eccentric part (mean 0): the per-tooth pitch term of the excitation (the
        eccentricity enters as a continuous function of the body angle instead).
    profile_slope_m : (Z,) ndarray
        f_Halpha[k]: change of plus material from the start of the active profile to its tip end
        (over the pair's active path); the deviation at roll coordinate xi is ``f_Halpha xi``.
    profile_form_m : (Z,) ndarray
        f_falpha[k] (>= 0): peak-to-peak of the form deviation over the active profile.
    profile_form_coef_m : (Z, 4) ndarray
        Form deviation ``sum_i coef[k, i] xi^i`` (m), xi in [-1/2, 1/2] from the start of the active
        profile to the tip end; zero mean and zero linear trend over the interval (Legendre P2, P3).
    eccentricity_m, eccentricity_phase_rad : float
        Tooth-to-bore eccentricity: the flank displacement along the line of action is
        ``eccentricity_m sin(theta + eccentricity_phase_rad)`` at body angle theta (radial runout
        about the bore ``2 eccentricity_m``).
    tolerances_m : dict
        The ISO 1328-1:2013 tolerances of this gear at its grade, rounded (:func:`gear_tolerances_m`);
        empty for grade 0.
    """

    role: str
    specimen: int
    grade: int
    teeth: int
    single_pitch_m: np.ndarray
    cumulative_pitch_m: np.ndarray
    pitch_residual_m: np.ndarray
    profile_slope_m: np.ndarray
    profile_form_m: np.ndarray
    profile_form_coef_m: np.ndarray
    eccentricity_m: float
    eccentricity_phase_rad: float
    tolerances_m: dict

    @classmethod
    def perfect(cls, teeth: int, role: str = "pinion", specimen: int = 0) -> "GearErrors":
        """A gear without deviations (grade 0)."""
        z = np.zeros(int(teeth))
        return cls(role=role, specimen=int(specimen), grade=0, teeth=int(teeth), single_pitch_m=_readonly(z),
                   cumulative_pitch_m=_readonly(z), pitch_residual_m=_readonly(z), profile_slope_m=_readonly(z),
                   profile_form_m=_readonly(z), profile_form_coef_m=_readonly(np.zeros((int(teeth), 4))),
                   eccentricity_m=0.0, eccentricity_phase_rad=0.0, tolerances_m={})

    @property
    def is_perfect(self) -> bool:
        return self.grade == 0

    @property
    def pitch_ptp_m(self) -> float:
        """Peak-to-peak of the cumulative pitch (the measured total cumulative pitch deviation F_p)."""
        return float(np.ptp(self.cumulative_pitch_m))

    def summary_um(self) -> dict[str, float]:
        """The gear's inspection record in um (for reports): realised maxima and its class tolerances.

        Keys ``f_p_max, F_p, f_Halpha_max, f_falpha_max, runout`` (realised; pitch along the line of
        action, runout 2e) and the ``tolerances_m`` entries in um (pitch ones on the reference circle).
        """
        out = {
            "f_p_max": float(np.abs(self.single_pitch_m).max()) / 1e-6 if self.teeth else 0.0,
            "F_p": self.pitch_ptp_m / 1e-6,
            "f_Halpha_max": float(np.abs(self.profile_slope_m).max()) / 1e-6,
            "f_falpha_max": float(self.profile_form_m.max()) / 1e-6,
            "runout": 2.0 * self.eccentricity_m / 1e-6,
        }
        out.update({k: v / 1e-6 for k, v in self.tolerances_m.items()})
        return out


_ROLES = {"pinion": STREAM_PINION_SPECIMEN, "gear": STREAM_GEAR_SPECIMEN}


def _check_number(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


def _form_shape_coef(beta: np.ndarray) -> np.ndarray:
    """Power-basis coefficients (n, 4) in xi of ``cos b P2(2 xi) + sin b P3(2 xi)``, scaled to ptp 1."""
    c, s = np.cos(beta), np.sin(beta)
    coef = np.stack([-0.5 * c, -3.0 * s, 6.0 * c, 20.0 * s], axis=1)    # P2(2x) = 6x^2 - 1/2; P3(2x) = 20x^3 - 3x
    vals = np.polynomial.polynomial.polyval(_GRID, coef.T)              # (n, grid)
    return coef / np.ptp(vals, axis=1)[:, None]


def _fit_pitch(r0: np.ndarray, ecc: np.ndarray, target_fp: float, target_Fp: float, e_max: float):
    """Scale ``sigma`` of the residual and eccentricity ``e >= 0`` so that ``F = sigma r0 + e ecc`` has
    ``max |f_p| = target_fp`` and ``ptp(F) = target_Fp`` (``e <= e_max``; e = 0 when the residual
    alone fills F_p). Alternating 1-D root finds; the coupling (e's share of f_p, ~2 pi e / Z) is weak."""
    from .roots import brentq

    dr0, de = r0 - np.roll(r0, 1), ecc - np.roll(ecc, 1)
    sigma, e = target_fp / np.max(np.abs(dr0)), 0.0
    for _ in range(100):
        if np.ptp(sigma * r0) >= target_Fp:
            e_new = 0.0
        else:
            hi = 1.01 * (target_Fp + np.ptp(sigma * r0)) / np.ptp(ecc)
            e_new = brentq(lambda x: np.ptp(sigma * r0 + x * ecc) - target_Fp, 0.0, hi,
                           xtol=1e-20, rtol=1e-14)
        e_new = min(e_new, e_max)
        if e_new * np.max(np.abs(de)) >= target_fp:
            s_new = 0.0
        else:
            hi = 1.01 * (target_fp + e_new * np.max(np.abs(de))) / np.max(np.abs(dr0))
            s_new = brentq(lambda x: np.max(np.abs(x * dr0 + e_new * de)) - target_fp, 0.0, hi,
                           xtol=1e-20, rtol=1e-14)
        done = abs(s_new - sigma) <= 1e-12 * sigma and abs(e_new - e) <= 1e-12 * max(e, target_Fp)
        sigma, e = s_new, e_new
        if done:
            break
    return sigma, e


def draw_gear_errors(gear_geometry: GearGeometry, grade: int, specimen: int, role: str) -> GearErrors:
    """Draw one physical gear's flank deviations from its specimen number.

    The draw (all in normalised units, then scaled by the gear's ISO 1328-1:2013 tolerances at the
    base class 5, unrounded and converted to the line of action, then by ``sqrt(2)^(grade-5)``):

    * tooth positions: a residual r_k (iid normal, mean removed) plus a once-per-rev eccentric part
      ``e sin(2 pi k/Z + phi)`` (phi uniform), i.e. the long-wave + random structure measured on real
      gears (Mark 1978; Inalpolat, Handschuh & Kahraman 2015: random and sinusoidal indexing errors).
      r is scaled so that max |f_p| = kappa_f f_pT; then e >= 0 so that ptp(F_p) = kappa_F F_pT
      (capped at 2 e <= 0.95 F_rT, the runout tolerance);
    * profile slope per tooth: a common slope (uniform in [-1, 1]) plus tooth-to-tooth scatter
      (normal, 0.35), scaled so that max |f_Halpha| = kappa_H f_HalphaT;
    * profile form per tooth: shape ``cos b P2 + sin b P3`` over the active profile (b = a common
      phase, uniform, plus normal 0.5 rad jitter per tooth), amplitude uniform in [0.5, 1] of the
      largest, the largest = kappa_ff f_falphaT.

    Every kappa is uniform in [1/sqrt 2, 0.95]: a gear of class A has every deviation above the
    class A-1 tolerance (else it would be class A-1) and below class A's, with a margin for the
    standard's rounding. Pitch tolerances are reference-circle arcs: times cos(alpha) along the line
    of action; profile tolerances are along it already.

    Parameters
    ----------
    gear_geometry : GearGeometry
        The gear (module, teeth, pressure angle; reference diameter ``m z``).
    grade : int
        0 (perfect: all deviations zero) or 1..12 (:data:`GRADE_RANGE`; 12 extrapolated beyond the
        2013 edition's class 11).
    specimen : int
        Specimen number >= 0. Stream ``SeedSequence([STREAM_PINION_SPECIMEN or STREAM_GEAR_SPECIMEN,
        specimen])``: the same number is the same gear (for the same geometry) in every run, at every
        grade (the grade only scales it).
    role : {"pinion", "gear"}
        Selects the stream: pinion specimen 3 and gear specimen 3 are different gears.

    Returns
    -------
    GearErrors
    """
    if role not in _ROLES:
        raise ValueError(f"role must be one of {', '.join(_ROLES)}, got {role!r}")
    specimen = _check_number("specimen", specimen)
    z = gear_geometry.teeth
    if isinstance(grade, (int, np.integer)) and not isinstance(grade, bool) and grade == 0:
        return GearErrors.perfect(z, role, specimen)
    grade = _check_grade(grade, *GRADE_RANGE, "0 = perfect, 1..11 ISO 1328-1:2013, 12 extrapolated")
    if not 5 <= z <= 1000:
        raise ValueError(f"teeth must be in 5..1000 (ISO 1328-1:2013 scope), got {z}")
    base = gear_tolerances_m(gear_geometry, 5, rounded=False)       # class 5: step factor 1
    cos_a = math.cos(gear_geometry.pressure_angle_rad)
    t_fp, t_Fp = base["f_pT"] * cos_a, base["F_pT"] * cos_a
    t_Fr, t_fH, t_ff = base["F_rT"], base["f_HalphaT"], base["f_falphaT"]

    rng = np.random.default_rng(np.random.SeedSequence([_ROLES[role], specimen]))
    # -- the draws, in this order (DRAW_MODEL_VERSION 1) --
    w = rng.standard_normal(z)
    phi_e = rng.uniform(0.0, 2.0 * math.pi)
    k_f, k_F, k_H, k_ff = rng.uniform(*_FILL_BAND, size=4)
    h_common = rng.uniform(-1.0, 1.0)
    h_scatter = rng.standard_normal(z)
    form_amp = rng.uniform(_FORM_AMPLITUDE_MIN, 1.0, size=z)
    beta0 = rng.uniform(0.0, 2.0 * math.pi)
    beta_jit = rng.normal(0.0, _FORM_PHASE_SCATTER_RAD, size=z)

    # pitch: residual scaled on the single pitch, eccentricity on the cumulative pitch
    r0 = w - w.mean()
    ecc_shape = np.sin(2.0 * math.pi * np.arange(z) / z + phi_e)
    sigma, e = _fit_pitch(r0, ecc_shape, k_f * t_fp, k_F * t_Fp, _FILL_BAND[1] * t_Fr / 2.0)
    r = sigma * r0
    F = r + e * ecc_shape
    F = F - F.mean()
    fp = F - np.roll(F, 1)

    # profile slope
    h = h_common + _SLOPE_SCATTER * h_scatter
    fH = h * (k_H * t_fH / np.max(np.abs(h)))
    # profile form
    amp = form_amp / form_amp.max() * (k_ff * t_ff)
    coef = _form_shape_coef(beta0 + beta_jit) * amp[:, None]

    s = step_factor(grade)
    return GearErrors(
        role=role, specimen=specimen, grade=grade, teeth=z,
        single_pitch_m=_readonly(fp * s), cumulative_pitch_m=_readonly(F * s),
        pitch_residual_m=_readonly((F - e * ecc_shape) * s), profile_slope_m=_readonly(fH * s),
        profile_form_m=_readonly(amp * s), profile_form_coef_m=_readonly(coef * s),
        eccentricity_m=float(e * s), eccentricity_phase_rad=float(phi_e),
        tolerances_m=gear_tolerances_m(gear_geometry, grade, rounded=True))


# =================================================================================================
# 2b. the mounting
# =================================================================================================
# ISO 286-1 standard tolerance grades IT6 / IT7 (um) by nominal size range (upper limits, mm).
_IT_LIMITS_MM = (3.0, 6.0, 10.0, 18.0, 30.0, 50.0, 80.0, 120.0, 180.0, 250.0, 315.0, 400.0, 500.0)
_IT6_UM = (8, 9, 11, 13, 16, 19, 22, 25, 29, 32, 36, 40)
_IT7_UM = (12, 15, 18, 21, 25, 30, 35, 40, 46, 52, 57, 63)
# ISO 492 radial runout K_ia of the inner ring of radial bearings, tolerance class Normal (um), by bore
# range (upper limits, mm), as reproduced in bearing makers' catalogues.
_KIA_LIMITS_MM = (2.5, 10.0, 18.0, 30.0, 50.0, 80.0, 120.0, 180.0, 250.0)
_KIA_NORMAL_UM = (10, 10, 13, 15, 20, 25, 30, 40)


def _table_lookup(size_mm: float, limits, values, name: str) -> float:
    if not limits[0] < size_mm <= limits[-1]:
        raise ValueError(f"{name} must be in ({limits[0]:g}, {limits[-1]:g}] mm for the fit/runout tables, "
                         f"got {size_mm * _MM!r} m")
    return float(values[int(np.searchsorted(limits, size_mm, side="left")) - 1])


def fit_clearance_max_m(bore_diameter_m: float) -> float:
    """Largest clearance of an H7/h6 sliding fit (m): IT7 (bore) + IT6 (shaft), ISO 286-1."""
    d = float(bore_diameter_m) / _MM
    return (_table_lookup(d, _IT_LIMITS_MM, _IT7_UM, "bore diameter")
            + _table_lookup(d, _IT_LIMITS_MM, _IT6_UM, "bore diameter")) * _UM


def seat_runout_max_m(bore_diameter_m: float) -> float:
    """Radial runout K_ia (m, total indicator reading) of a Normal-class bearing inner ring, ISO 492."""
    return _table_lookup(float(bore_diameter_m) / _MM, _KIA_LIMITS_MM, _KIA_NORMAL_UM, "bore diameter") * _UM


@dataclass(frozen=True, eq=False)
class MountingErrors:
    """How a pair is assembled: each gear's eccentricity on its shaft (index 0 pinion, 1 gear).

    Attributes
    ----------
    mounting : int
    fit_eccentricity_m, fit_phase_rad : (2,) ndarray
        Offset of the gear's bore on its shaft seat (clearance of the fit taken up on one side).
    seat_eccentricity_m, seat_phase_rad : (2,) ndarray
        Eccentricity of the shaft seat about the bearing axis (half the radial runout K_ia).
    Both displace the flanks along the line of action by ``a sin(theta + phase)`` at body angle theta.
    """

    mounting: int
    fit_eccentricity_m: np.ndarray
    fit_phase_rad: np.ndarray
    seat_eccentricity_m: np.ndarray
    seat_phase_rad: np.ndarray

    @classmethod
    def perfect(cls, mounting: int = 0) -> "MountingErrors":
        z = _readonly(np.zeros(2))
        return cls(int(mounting), z, z, z, z)

    def eccentricity(self, index: int) -> tuple[float, float]:
        """(amplitude m, phase rad) of the fit and seat eccentricities of gear ``index`` combined."""
        fe, fp = float(self.fit_eccentricity_m[index]), float(self.fit_phase_rad[index])
        se, sp = float(self.seat_eccentricity_m[index]), float(self.seat_phase_rad[index])
        return _polar(fe * math.cos(fp) + se * math.cos(sp), fe * math.sin(fp) + se * math.sin(sp))


def draw_mounting(mounting: int, pair: GearPair) -> MountingErrors:
    """Draw an assembly of ``pair`` from its mounting number (stream ``STREAM_GEAR_MOUNTING``).

    Engineering assumptions, per gear (bore diameter ``2 bore_radius_m``): the gear slides on a keyed
    shaft seat with an H7/h6 fit (the rig swaps pinions between experiments), the realised clearance
    uniform in [0, IT7 + IT6] (ISO 286-1) and taken up on one side, so the fit eccentricity is half of
    it; the shaft seat runs out like a Normal-class bearing inner ring (ISO 492 K_ia), eccentricity
    uniform in [0, K_ia / 2]. Phases uniform. Rig: pinion bore 15 mm -> fit eccentricity <= 14.5 um,
    seat <= 5 um; gear bore 40 mm -> <= 20.5 um, <= 7.5 um.

    Parameters
    ----------
    mounting : int
        Mounting number >= 0: the same number is the same assembly in every run.
    pair : GearPair

    Returns
    -------
    MountingErrors
    """
    mounting = _check_number("mounting", mounting)
    bores = [2.0 * pair.pinion.bore_radius_m, 2.0 * pair.gear.bore_radius_m]
    c_max = np.array([fit_clearance_max_m(b) for b in bores])
    k_max = np.array([seat_runout_max_m(b) for b in bores])
    rng = np.random.default_rng(np.random.SeedSequence([STREAM_GEAR_MOUNTING, mounting]))
    u_fit = rng.uniform(0.0, 1.0, size=2)
    ph_fit = rng.uniform(0.0, 2.0 * math.pi, size=2)
    u_seat = rng.uniform(0.0, 1.0, size=2)
    ph_seat = rng.uniform(0.0, 2.0 * math.pi, size=2)
    return MountingErrors(mounting=mounting, fit_eccentricity_m=_readonly(0.5 * c_max * u_fit),
                          fit_phase_rad=_readonly(ph_fit), seat_eccentricity_m=_readonly(0.5 * k_max * u_seat),
                          seat_phase_rad=_readonly(ph_seat))


def total_eccentricity(errors: GearErrors | None, mounting: MountingErrors | None, index: int) -> tuple[float, float]:
    """(amplitude m, phase rad) of a gear's total once-per-rev flank displacement along the line of action.

    Vector sum of the tooth-to-bore eccentricity (``errors``) and the mounting's fit and seat
    eccentricities of gear ``index`` (0 pinion, 1 gear); None counts as zero.
    """
    re = im = 0.0
    if errors is not None:
        e, ph = float(errors.eccentricity_m), float(errors.eccentricity_phase_rad)
        re += e * math.cos(ph)
        im += e * math.sin(ph)
    if mounting is not None:
        a, p = mounting.eccentricity(index)
        re += a * math.cos(p)
        im += a * math.sin(p)
    return _polar(re, im)


def _polar(re: float, im: float) -> tuple[float, float]:
    """(amplitude, phase rad) of the vector (re, im) through libm's hypot and atan2 (complex abs and
    math.atan2), the native build's manufacturing.c operations (numpy's angle: its own arctan2, equal
    to rounding), so that both builds' eccentricities are the same to the bit."""
    return abs(complex(re, im)), math.atan2(im, re)
