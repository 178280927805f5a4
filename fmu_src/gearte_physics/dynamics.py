"""6-DOF spur gear-pair dynamics (docs/physics.md §5) with an exact piecewise discretisation.

The model
---------
Generalised coordinates (all SI): pinion and gear centre displacements ``x_p, y_p, x_g, y_g`` (m;
``y`` along the line of action, ``x`` normal to it, pointing from the line of action towards the
pinion centre), pinion rotation ``theta_p`` and gear rotation ``theta_g`` (rad, each positive in its
own direction of rotation when the pinion drives), and their rates: 12 states.

    TE  = Rb1 theta_p - Rb2 theta_g           (m, positive = teeth compressed)
    DTE = TE + y_p - y_g                      (m, along the line of action)
    TE_angle = TE / Rb2                       (rad, angular TE at the OUTPUT (gear) shaft)
    delta = DTE + e(t)                        (mesh deflection; e = runout and/or a broken tooth's
                                               gap, below; e = 0 without them)

Per tooth pair j (the two slots of :class:`~gearte_physics.stiffness.MeshStiffness`):

    F_j  = k_j(theta_p) delta + c_j(theta_p) d(delta)/dt,   F = sum_j F_j
    Ff_j = lambda_j mu F_j       along x,   lambda_j = +1 before the pitch point, -1 after it
    c_j  = 2 zeta sqrt(m_e / kbar) k_j     (stiffness-proportional mesh damping; sum_j c_j averages
                                            the usual c = 2 zeta sqrt(kbar m_e) over a revolution)
    m_e  = Ip Ig / (Ip Rb2^2 + Ig Rb1^2),  kbar = mean total mesh stiffness over the revolution

    mp x_p'' + cp x_p' + kp x_p = + sum Ff_j         mg x_g'' + cg x_g' + kg x_g = - sum Ff_j
    mp y_p'' + cp y_p' + kp y_p = - F                mg y_g'' + cg y_g' + kg y_g = + F
    Ip theta_p'' = T_in - Rb1 F + sum Ff_j s_p,j     Ig theta_g'' = Rb2 F - T_load - sum Ff_j s_g,j

``s_p,j`` (``s_g,j``) is the distance of pair j's contact point from the pinion (gear) tangent point
T1 (T2) along the line of action, ``s_p + s_g = (Rb1 + Rb2) tan a0``. With the x axis as above, the
sliding velocity of the pinion flank relative to the gear flank is
``v_s = x_p' - x_g' + s_p theta_p' - s_g theta_g'`` and the friction power is ``sum Ff_j v_s,j``;
``lambda`` is chosen from the rolling kinematics (``v_s < 0`` before the pitch point for forward
rotation), so that the friction power is ``-mu F |v_s|`` for the nominal motion; when the pinion turns
backwards (``theta_p' < 0`` at the start of a step) every ``lambda`` changes sign. ``k_j`` is the
piecewise-linear interpolation in pinion angle of the per-pair stiffness samples of ``MeshStiffness``
(each tooth's pair followed from its entry at ``n P`` to its exit at ``n P + double_contact_rad``,
linearly extrapolated over the last partial sample cell); it jumps exactly where a pair enters or
leaves, and the friction direction jumps exactly at the pitch point. A broken tooth's own pair is 0
over its double contact and, over its single-contact stretch, the stiffness core's linear bridge
taken from the stretch's samples only (so it does not ramp to the neighbouring zeros inside the end
cells).

Runout (optional): eccentricity ``e_p`` (``e_g``) of the pinion (gear) with phase ``phi_p`` (``phi_g``)
adds the geometric TE excitation ``e(t) = e_p sin(theta_p + phi_p) + e_g sin(theta_g + phi_g)`` to the
mesh deflection (components at both shaft rates). TE and DTE are the measured (angle-based)
quantities and do not contain ``e``.

Broken tooth (geometric gap): over a broken pinion tooth n's single-contact stretch
``[nP + D, (n+1)P)`` no pair is on the path of contact; the neighbours carry the load in tip-corner
contact just off it (stiffness: the stiffness core's bridge, ``stiffness._bridge_broken_teeth``), but
only after closing a geometric gap ``g(theta_p)`` (m, TE units): the leaving pair's pinion tip corner
moves off the gear flank, the entering pair's gear tip corner has not reached the pinion flank yet,
``g = min(g_leave(phi - D), g_enter(P - phi))`` (exact involute geometry,
:func:`gearte_physics.geometry.broken_tooth_gap_m`; ~87 um at most for table2, ~1.1 um for rig). The
mesh force there is ``F = k (DTE - g) + c (DTE' - g')``, i.e. ``e = -g`` (``e' = -g' omega_p``) added to
the excitation; g = 0 elsewhere. Quasi-statically the pinion runs ahead by g: a TE bump of the order
of the gap once per revolution. g has a kink where the nearer corner changes (``phi_x``, the largest
gap), so ``g'`` and with it the damping force jump there and the mesh rings. The force stays along
the line of action with the arms Rb1, Rb2 (the corner contact's true normal and arm are not
modelled). LIMITATION: the model stays linear, so where the dynamics would open the gap (DTE < g) it
carries tension (F_mesh < 0) instead of losing contact; at 600 rpm and 10 N m this happens just after
the kink (table2), at higher speed more often.

T_in drives the pinion; T_load (positive) opposes the gear's rotation. The model is linear with
angle-scheduled coefficients; it has no contact loss (a tooth pair never separates).

The integrator
--------------
The state is augmented with the inputs (held over a step) and, with runout or a broken tooth, a
quadratic polynomial for ``e(t)`` refreshed from the shaft angles at every step:
``z = [q, q', T_in, T_load, (e, e', e'')]``, ``dz/dt = A(theta_p) z``. With a broken tooth the gap's
kink ``phi_x`` is an extra segment boundary (no jump in A), the polynomial is refreshed at every
boundary crossing (its branch changes there), and over a gap segment the step is cut into h/8
substeps with the polynomial refreshed in each (``e'' = -(g'' omega^2 + g' alpha)``, alpha the pinion's
angular acceleration from the state): g depends on the angle, which rings after the kink; the
reference integrator evaluates g at the actual angle. A refresh's jump in strain energy (the old
polynomial's extrapolation error) is booked as excitation work. The model's coefficients are
piecewise linear in angle on a node grid (per segment between jumps, uniform, no coarser than the
stiffness samples; node values from the samples),
so ``A`` is piecewise linear in ``theta_p`` with exact jumps at pair entry, pair exit and the pitch
point. At construction, transition matrices ``expm(A tau)`` for ``tau = h/2, h/4, ..., h/64`` are
tabulated at every node (one batched exponential at ``h/64`` in pure numpy, then squaring) and
interpolated linearly in angle. A step is one 4th-order commutator-free Magnus step: for ``A`` linear
in time, ``exp(h/2 A(t + 5h/6)) exp(h/2 A(t + h/6))`` (two table entries, two matrix-vector products).
A step that would cross a jump is split exactly there: binary-fraction table pieces up to the predicted
crossing, a precomputed Taylor series of the boundary's ``A`` for the remainder below ``h/64``, Newton
iteration on the propagated pinion angle (crossing located to 1e-13 s), then the next segment's
coefficients for the rest of the step. Python runs a few numpy operations per step and never loops
over substeps in the usual case.

The pinion bearings' damping gives overdamped modes (~-5e5 1/s for table2) that a frozen-coefficient
piece leaves relaxed to its own coefficients; the state is fine, but accelerations multiply that lag
by |lambda|. :meth:`GearPairSimulator.outputs` evaluates the accelerations after moving these modal
coordinates to the slow manifold of the current coefficients (``c_s = -w_s'(t).z / lambda_s``, per
mode, with the lag the last pieces left), which keeps any genuine transient.

Example
-------
>>> from gearte_physics.presets import get_preset
>>> from gearte_physics.faults import parse_fault
>>> p = get_preset("table2")
>>> params = GearPairParameters.from_preset(p, parse_fault("healthy"), points_per_mesh=40)
>>> sim = GearPairSimulator(params, step_s=1e-4)
>>> sim.initialise(omega_in_rad_s=62.83, tau_in_Nm=10.0, tau_load_Nm=10.0 * 48 / 19)
>>> for _ in range(10):
...     sim.step(10.0, 10.0 * 48 / 19, 1e-4)
>>> out = sim.outputs()
>>> round(out["DTE"] * 1e6, 2), round(out["TE"] * 1e6, 1)   # um: mesh deflection; plus bearings
(1.12, 11.9)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import DivergenceError

__all__ = [
    "GearPairParameters", "GearPairSimulator", "OUTPUT_NAMES", "ENERGY_NAMES", "MeshModel", "GapTable",
    "equilibrium_state",
]

OUTPUT_NAMES = ("omega_in", "omega_out", "theta_in", "theta_out", "TE", "DTE", "TE_angle",
                "x_p", "y_p", "x_g", "y_g", "ax_p", "ay_p", "ax_g", "ay_g", "k_mesh", "F_mesh")

ENERGY_NAMES = ("input_work", "output_work", "mesh_damping", "bearing_damping", "friction",
                "parametric_work", "stored")

# augmented state layout
XP, YP, XG, YG, U, TH, VXP, VYP, VXG, VYG, VU, OM, TIN, TLOAD, E0, E1, E2 = range(17)
N_MECH = 12

# integrator constants
N_LEVELS = 7                 # table durations h/2, ..., h/2**(N_LEVELS-1) (h/64)
_TAYLOR_TOL = 1e-4           # truncation bound of Taylor remainders on the stiffest mode
_BOUNDARY_ORDER = 7          # Taylor order of the precomputed boundary remainders
_OMEGA_LIMIT = 1e4           # rad/s (~95,000 rpm): beyond it the state is declared diverged
_NEWTON_TOL_S = 1e-13        # crossing located to this time accuracy
_GAP_LEVEL = 3               # substeps h/2**3 over a broken tooth's gap (excitation refreshed per substep)


def expm_batch(X: np.ndarray) -> np.ndarray:
    """Matrix exponential of a stack of small matrices (..., n, n) by scaling and squaring.

    Taylor series of order 14 after scaling the largest 1-norm below 0.25 (truncation < 1e-21),
    using only ``np.matmul``: unlike ``scipy.linalg.expm`` on a batch it never enters multithreaded
    BLAS, which on a loaded machine made table building ~80x slower.
    """
    X = np.asarray(X, dtype=float)
    nrm = float(np.max(np.sum(np.abs(X), axis=-2))) if X.size else 0.0
    sq = max(0, int(math.ceil(math.log2(nrm / 0.25)))) if nrm > 0.25 else 0
    Y = X / float(2 ** sq)
    eye = np.eye(X.shape[-1])
    E = eye + Y / 14.0
    for k in range(13, 0, -1):
        E = eye + np.matmul(Y, E) / float(k)
    for _ in range(sq):
        E = np.matmul(E, E)
    return E


def _check(name: str, value, ok: bool, allowed: str) -> None:
    if not ok:
        raise ValueError(f"{name} must be {allowed}, got {value!r}")


def _finite_pos(name, v, unit):
    _check(name, v, isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) and v > 0,
           f"a finite number > 0 {unit}")


# =================================================================================================
# parameters
# =================================================================================================
_GEOMETRY_KEYS = {
    # override name -> (which gears, GearGeometry field)
    "module_m": ((0, 1), "module_m"),
    "teeth_pinion": ((0,), "teeth"),
    "teeth_gear": ((1,), "teeth"),
    "pressure_angle_rad": ((0, 1), "pressure_angle_rad"),
    "width_m": ((0, 1), "width_m"),
    "width_pinion_m": ((0,), "width_m"),
    "width_gear_m": ((1,), "width_m"),
    "bore_radius_pinion_m": ((0,), "bore_radius_m"),
    "bore_radius_gear_m": ((1,), "bore_radius_m"),
    "addendum_coef": ((0, 1), "addendum_coef"),
    "clearance_coef": ((0, 1), "clearance_coef"),
}
_MATERIAL_KEYS = ("youngs_modulus_Pa", "poisson_ratio")
_INERTIAL_KEYS = ("mass_pinion_kg", "mass_gear_kg", "inertia_pinion_kgm2", "inertia_gear_kgm2",
                  "bearing_stiffness_N_per_m", "bearing_damping_Ns_per_m",
                  "bearing_stiffness_pinion_N_per_m", "bearing_stiffness_gear_N_per_m",
                  "bearing_damping_pinion_Ns_per_m", "bearing_damping_gear_Ns_per_m",
                  "density_kg_per_m3")
OVERRIDE_NAMES = tuple(_GEOMETRY_KEYS) + _MATERIAL_KEYS + _INERTIAL_KEYS


@dataclass(frozen=True)
class GearPairParameters:
    """Everything the 6-DOF model needs, in SI units.

    Build it with :meth:`from_preset`; construct directly only with a ``MeshStiffness``-like object
    (fields ``theta_rad, k_pair_N_per_m, in_contact, loa_position_m, mesh_period_rad,
    double_contact_rad, pitch_point_loa_m, points_per_mesh``).

    Parameters
    ----------
    stiffness : MeshStiffness
        Per-pair mesh stiffness over one pinion revolution.
    base_radius_pinion_m, base_radius_gear_m : float
        Base radii Rb1, Rb2 (m).
    pressure_angle_rad : float
        Operating pressure angle (rad).
    mass_pinion_kg, mass_gear_kg : float
        Masses (kg).
    inertia_pinion_kgm2, inertia_gear_kgm2 : float
        Polar moments of inertia (kg m^2).
    bearing_stiffness_pinion_N_per_m, bearing_stiffness_gear_N_per_m : float
        Bearing stiffness (N/m), same in x and y.
    bearing_damping_pinion_Ns_per_m, bearing_damping_gear_Ns_per_m : float
        Bearing damping (N s/m), same in x and y.
    mu : float
        Tooth friction coefficient, in [0, 1) (default 0: no friction).
    zeta_mesh : float
        Mesh damping ratio, in [0, 2] (default 0.07).
    runout_pinion_m, runout_gear_m : float
        Eccentricities (m), in [0, 1e-3] (default 0).
    runout_phase_pinion_rad, runout_phase_gear_rad : float
        Eccentricity phases (rad) at theta = 0.
    label : str
        Free text (preset and fault) for reports.
    broken_teeth : tuple of int
        Pinion teeth that are broken (:meth:`from_preset` takes them from the FaultSet's
        ``BrokenTooth`` entries). Over each one's single-contact stretch the tip-corner gap g of the
        neighbouring pairs (:func:`gearte_physics.geometry.broken_tooth_gap_m`) becomes a geometric TE
        excitation ``e = -g`` (module docstring). Needs ``gear_pair``.
    gear_pair : GearPair or None
        The pair's geometry (for the gap), required when ``broken_teeth`` is not empty.
    """

    stiffness: Any
    base_radius_pinion_m: float
    base_radius_gear_m: float
    pressure_angle_rad: float
    mass_pinion_kg: float
    mass_gear_kg: float
    inertia_pinion_kgm2: float
    inertia_gear_kgm2: float
    bearing_stiffness_pinion_N_per_m: float
    bearing_stiffness_gear_N_per_m: float
    bearing_damping_pinion_Ns_per_m: float
    bearing_damping_gear_Ns_per_m: float
    mu: float = 0.0
    zeta_mesh: float = 0.07
    runout_pinion_m: float = 0.0
    runout_phase_pinion_rad: float = 0.0
    runout_gear_m: float = 0.0
    runout_phase_gear_rad: float = 0.0
    label: str = ""
    broken_teeth: tuple = ()
    gear_pair: Any = field(default=None, repr=False)
    _model: Any = field(default=None, init=False, repr=False, compare=False)
    _gap: Any = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, unit in (("base_radius_pinion_m", "m"), ("base_radius_gear_m", "m"),
                           ("mass_pinion_kg", "kg"), ("mass_gear_kg", "kg"),
                           ("inertia_pinion_kgm2", "kg m^2"), ("inertia_gear_kgm2", "kg m^2"),
                           ("bearing_stiffness_pinion_N_per_m", "N/m"),
                           ("bearing_stiffness_gear_N_per_m", "N/m")):
            _finite_pos(name, getattr(self, name), unit)
        _check("pressure_angle_rad", self.pressure_angle_rad,
               math.isfinite(self.pressure_angle_rad) and 0 < self.pressure_angle_rad < math.radians(45),
               "in (0, 0.785) rad")
        for name in ("bearing_damping_pinion_Ns_per_m", "bearing_damping_gear_Ns_per_m"):
            v = getattr(self, name)
            _check(name, v, math.isfinite(v) and v >= 0, "a finite number >= 0 N s/m")
        _check("mu", self.mu, math.isfinite(self.mu) and 0 <= self.mu < 1, "in [0, 1)")
        _check("zeta_mesh", self.zeta_mesh, math.isfinite(self.zeta_mesh) and 0 <= self.zeta_mesh <= 2,
               "in [0, 2]")
        for name in ("runout_pinion_m", "runout_gear_m"):
            v = getattr(self, name)
            _check(name, v, math.isfinite(v) and 0 <= v <= 1e-3, "in [0, 1e-3] m")
        for name in ("runout_phase_pinion_rad", "runout_phase_gear_rad"):
            v = getattr(self, name)
            _check(name, v, math.isfinite(v), "a finite angle in rad")
        ms = self.stiffness
        for f in ("theta_rad", "k_pair_N_per_m", "in_contact", "loa_position_m", "mesh_period_rad",
                  "double_contact_rad", "pitch_point_loa_m", "points_per_mesh"):
            if not hasattr(ms, f):
                raise ValueError(f"stiffness must be a MeshStiffness (missing field {f!r})")
        kp = np.asarray(ms.k_pair_N_per_m, dtype=float)
        _check("stiffness.k_pair_N_per_m", "(contains negative or non-finite values)",
               bool(np.all(np.isfinite(kp)) and np.all(kp >= 0)), "finite and >= 0 N/m")
        _check("stiffness.k_total_N_per_m", "(zero everywhere)", float(kp.sum()) > 0,
               "> 0 N/m somewhere in the revolution")
        z1 = int(round(2 * math.pi / float(ms.mesh_period_rad)))
        bt = self.broken_teeth
        _check("broken_teeth", bt, isinstance(bt, (tuple, list)) and all(
            isinstance(t, (int, np.integer)) and 0 <= t < z1 for t in bt) and len(set(bt)) == len(bt),
            f"a tuple of distinct pinion tooth indices in [0, {z1 - 1}]")
        object.__setattr__(self, "broken_teeth", tuple(sorted(int(t) for t in bt)))
        if self.broken_teeth:
            gp = self.gear_pair
            _check("gear_pair", gp, gp is not None and hasattr(gp, "double_contact_rad") and math.isclose(
                gp.mesh_period_rad, float(ms.mesh_period_rad), rel_tol=1e-9) and math.isclose(
                gp.double_contact_rad, float(ms.double_contact_rad), rel_tol=1e-9),
                "the GearPair the stiffness was computed for (needed with broken_teeth)")
            object.__setattr__(self, "_gap", GapTable(gp))

    # ---------------------------------------------------------------------------------------------
    @classmethod
    def from_preset(cls, preset, faults=None, *, mu: float = 0.0, zeta_mesh: float = 0.07,
                    points_per_mesh: int = 100, runout_pinion_m: float = 0.0,
                    runout_phase_pinion_rad: float = 0.0, runout_gear_m: float = 0.0,
                    runout_phase_gear_rad: float = 0.0, **overrides) -> "GearPairParameters":
        """Parameters of a preset gear pair with faults, optionally overriding preset values.

        Parameters
        ----------
        preset : str or Preset
            ``"table2"`` or ``"rig"`` (see :mod:`gearte_physics.presets`).
        faults : FaultSet, str or None
            Pinion faults; a string is parsed with :func:`gearte_physics.faults.parse_fault`.
        mu : float
            Tooth friction coefficient in [0, 1) (default 0).
        zeta_mesh : float
            Mesh damping ratio in [0, 2] (default 0.07).
        points_per_mesh : int
            Stiffness samples per mesh period (default 100: the simulator interpolates linearly
            between samples; 100 keeps the interpolation error of k below ~1e-5).
        runout_pinion_m, runout_gear_m : float
            Eccentricities (m), default 0; phases in rad.
        **overrides
            Any of ``OVERRIDE_NAMES``: geometry (``module_m``, ``teeth_pinion``, ``teeth_gear``,
            ``pressure_angle_rad``, ``width_m``/``width_pinion_m``/``width_gear_m``,
            ``bore_radius_pinion_m``, ``bore_radius_gear_m``, ``addendum_coef``,
            ``clearance_coef``), material (``youngs_modulus_Pa``, ``poisson_ratio``,
            ``density_kg_per_m3``), masses and inertias, bearing stiffness/damping (both gears, or
            ``*_pinion_*``/``*_gear_*``). Masses and inertias the preset derives from geometry are
            re-derived when geometry or density changes; values the source gives are kept.
        """
        from .presets import get_preset
        from .stiffness import mesh_stiffness
        from .faults import parse_fault

        p = get_preset(preset)
        unknown = sorted(set(overrides) - set(OVERRIDE_NAMES))
        if unknown:
            raise ValueError(f"override {unknown[0]!r} is not a parameter; allowed: "
                             f"{', '.join(OVERRIDE_NAMES)}")
        for k, v in overrides.items():
            if k.startswith("teeth"):
                continue
            _check(k, v, isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(float(v)),
                   "a finite number")
        pair = p.pair
        gears = [pair.pinion, pair.gear]
        geom_changed = False
        for k, (which, fname) in _GEOMETRY_KEYS.items():
            if k in overrides:
                for i in which:
                    gears[i] = dataclasses.replace(gears[i], **{fname: overrides[k]})
                geom_changed = True
        mat = {k: overrides[k] for k in _MATERIAL_KEYS if k in overrides}
        if geom_changed or mat:
            from .geometry import GearPair
            pair = GearPair(gears[0], gears[1],
                            youngs_modulus_Pa=mat.get("youngs_modulus_Pa", pair.youngs_modulus_Pa),
                            poisson_ratio=mat.get("poisson_ratio", pair.poisson_ratio))
        rho = float(overrides.get("density_kg_per_m3", p.density_kg_per_m3))
        _finite_pos("density_kg_per_m3", rho, "kg/m^3")
        rederive = geom_changed or "density_kg_per_m3" in overrides
        derived = set(getattr(p, "derived", ()))

        def inertial(name, gear_i, kind):
            if name in overrides:
                return float(overrides[name])
            if rederive and name in derived:
                g = pair.pinion if gear_i == 0 else pair.gear
                return g.disc_mass_kg(rho) if kind == "mass" else g.disc_inertia_kgm2(rho)
            return float(getattr(p, name))

        kb = overrides.get("bearing_stiffness_N_per_m", p.bearing_stiffness_N_per_m)
        cb = overrides.get("bearing_damping_Ns_per_m", p.bearing_damping_Ns_per_m)
        if faults is None:
            faults = parse_fault("healthy", preset=p)
        elif isinstance(faults, (str, dict)):
            faults = parse_fault(faults, preset=p)
        if not (isinstance(points_per_mesh, (int, np.integer)) and 8 <= points_per_mesh <= 2000):
            raise ValueError(f"points_per_mesh must be an integer in [8, 2000], got {points_per_mesh!r}")
        ms = mesh_stiffness(pair, faults, points_per_mesh=int(points_per_mesh))
        from .faults import BrokenTooth
        broken = tuple(sorted(f.tooth for f in getattr(faults, "faults", ()) if isinstance(f, BrokenTooth)))
        return cls(
            stiffness=ms,
            base_radius_pinion_m=pair.pinion.base_radius_m,
            base_radius_gear_m=pair.gear.base_radius_m,
            pressure_angle_rad=pair.pressure_angle_rad,
            mass_pinion_kg=inertial("mass_pinion_kg", 0, "mass"),
            mass_gear_kg=inertial("mass_gear_kg", 1, "mass"),
            inertia_pinion_kgm2=inertial("inertia_pinion_kgm2", 0, "inertia"),
            inertia_gear_kgm2=inertial("inertia_gear_kgm2", 1, "inertia"),
            bearing_stiffness_pinion_N_per_m=float(overrides.get("bearing_stiffness_pinion_N_per_m", kb)),
            bearing_stiffness_gear_N_per_m=float(overrides.get("bearing_stiffness_gear_N_per_m", kb)),
            bearing_damping_pinion_Ns_per_m=float(overrides.get("bearing_damping_pinion_Ns_per_m", cb)),
            bearing_damping_gear_Ns_per_m=float(overrides.get("bearing_damping_gear_Ns_per_m", cb)),
            mu=float(mu), zeta_mesh=float(zeta_mesh),
            runout_pinion_m=float(runout_pinion_m), runout_phase_pinion_rad=float(runout_phase_pinion_rad),
            runout_gear_m=float(runout_gear_m), runout_phase_gear_rad=float(runout_phase_gear_rad),
            label=f"{p.name}/{getattr(faults, 'label', 'custom')}",
            broken_teeth=broken, gear_pair=pair,
        )

    # ---------------------------------------------------------------------------------------------
    @property
    def has_runout(self) -> bool:
        return self.runout_pinion_m > 0 or self.runout_gear_m > 0

    @property
    def has_excitation(self) -> bool:
        """True with runout or a broken tooth: the model carries the excitation states (e, e', e'')."""
        return self.has_runout or bool(self.broken_teeth)

    @property
    def max_gap_m(self) -> float:
        """Largest broken-tooth gap (m, TE units) over a single-contact stretch (0 without a broken tooth)."""
        return 0.0 if self._gap is None else self._gap.max_gap_m

    def gap_m(self, theta_rad):
        """Broken-tooth gap g (m, TE units) at pinion angle(s) ``theta_rad`` (0 = tooth 0 enters contact).

        ``g`` is 0 except over each broken tooth n's single-contact stretch ``[nP + D, (n+1)P)``; the
        mesh deflection there is ``DTE - g`` (the excitation ``e = -g``).
        """
        th = np.mod(np.asarray(theta_rad, dtype=float), 2 * math.pi)
        if self._gap is None:
            return np.zeros_like(th)
        P = float(self.stiffness.mesh_period_rad)
        n = np.minimum((th // P).astype(int), int(round(2 * math.pi / P)) - 1)
        g = self._gap.stretch_gap_m(th - n * P)
        return np.where(np.isin(n, self.broken_teeth), g, 0.0)

    @property
    def effective_mass_kg(self) -> float:
        """``m_e = Ip Ig / (Ip Rb2^2 + Ig Rb1^2)`` (kg)."""
        Ip, Ig = self.inertia_pinion_kgm2, self.inertia_gear_kgm2
        return Ip * Ig / (Ip * self.base_radius_gear_m ** 2 + Ig * self.base_radius_pinion_m ** 2)

    @property
    def model(self) -> "MeshModel":
        """The angle-scheduled coefficients (built once, cached)."""
        if self._model is None:
            object.__setattr__(self, "_model", MeshModel(self))
        return self._model


# =================================================================================================
# broken-tooth gap
# =================================================================================================
class GapTable:
    """The tip-corner gap over a broken tooth's single-contact stretch, tabulated for the integrator.

    ``phi`` is the pinion angle from the start of the broken tooth's mesh period; the stretch is
    ``[D, P]``. Branch 1 ("leave", ``phi <= phi_x``): the leaving pair's pinion tip corner,
    ``g = g_leave(phi - D)``; branch 2 ("enter"): the entering pair's gear tip corner,
    ``g = g_enter(P - phi)``; ``phi_x`` is where they are equal (the maximum gap; a kink, which the
    model makes a segment boundary). Each branch is a degree-32 Chebyshev interpolant of the exact
    :func:`~gearte_physics.geometry.corner_gap_m` (error < 1e-14 m), sampled with its first two
    derivatives on 512 cells for a second-order Taylor evaluation from the nearest node.
    """

    N_CELLS = 512

    def __init__(self, pair):
        from numpy.polynomial import Chebyshev
        from scipy.optimize import brentq
        from .geometry import corner_gap_m
        self.P = P = float(pair.mesh_period_rad)
        self.D = D = float(pair.double_contact_rad)
        self.W = W = P - D
        self.cheb = {}
        for side in ("leave", "enter"):
            self.cheb[side] = Chebyshev.interpolate(
                lambda d, side=side: corner_gap_m(pair, np.clip(d, 0.0, None), side), 32, domain=[0.0, W])
        cl, ce = self.cheb["leave"], self.cheb["enter"]
        x = brentq(lambda d: float(cl(d) - ce(W - d)), 0.0, W, xtol=1e-15, rtol=1e-15)
        self.phi_x = D + x
        self.max_gap_m = float(cl(x))
        n = self.N_CELLS
        self.dx = W / n
        self.inv_dx = n / W
        d = np.arange(n + 1) * self.dx
        self.tab = {}
        for br, side in ((1, "leave"), (2, "enter")):
            c = self.cheb[side]
            self.tab[br] = (c(d).tolist(), c.deriv(1)(d).tolist(), c.deriv(2)(d).tolist())

    def local(self, branch, phi):
        """``(g, dg/dphi, d2g/dphi2)`` on branch 1 (leave) or 2 (enter) at stretch angle ``phi`` (float)."""
        if branch == 1:
            d, s = phi - self.D, 1.0
        else:
            d, s = self.P - phi, -1.0
        if d <= 0.0:
            d = 0.0
        elif d > self.W:
            d = self.W
        i = int(d * self.inv_dx + 0.5)
        G, G1, G2 = self.tab[branch]
        t = d - i * self.dx
        g2 = G2[i]
        return G[i] + t * (G1[i] + 0.5 * t * g2), s * (G1[i] + t * g2), g2

    def stretch_gap_m(self, phi):
        """Gap (m) at stretch angle(s) ``phi`` in [0, P] (0 outside ``(D, P)``), from the interpolants."""
        phi = np.asarray(phi, dtype=float)
        inside = (phi > self.D) & (phi < self.P)
        pc = np.clip(phi, self.D, self.P)
        g = np.where(pc <= self.phi_x, self.cheb["leave"](pc - self.D), self.cheb["enter"](self.P - pc))
        return np.where(inside, np.maximum(g, 0.0), 0.0)


# =================================================================================================
# angle-scheduled coefficients
# =================================================================================================
class MeshModel:
    """The model's coefficient functions of the pinion angle, and the system matrices.

    The revolution is cut into segments between consecutive jumps (pair entry at ``n P``, pair exit
    at ``n P + double_contact_rad``, and, with friction, the pitch-point crossing). Within a segment
    the coefficients are continuous: ``coefficients(g, theta)`` evaluates them there.
    """

    def __init__(self, params: GearPairParameters):
        self.params = prm = params
        self.tables_cache: dict = {}   # step size -> _Tables, filled by the simulators (GearPairSimulator)
        ms = prm.stiffness
        self.Rb1 = Rb1 = float(prm.base_radius_pinion_m)
        self.Rb2 = Rb2 = float(prm.base_radius_gear_m)
        self.loa_length = (Rb1 + Rb2) * math.tan(prm.pressure_angle_rad)
        self.P = P = float(ms.mesh_period_rad)
        self.D = D = float(ms.double_contact_rad)
        ppm = int(ms.points_per_mesh)
        theta = np.asarray(ms.theta_rad, dtype=float)
        self.z1 = z1 = int(round(theta.size / ppm))
        if z1 * ppm != theta.size or not math.isclose(z1 * P, 2 * math.pi, rel_tol=1e-9):
            raise ValueError("stiffness must cover one revolution: theta_rad.size = Z1 * points_per_mesh")
        if not 0 < D < P:
            raise ValueError(f"stiffness.double_contact_rad must be in (0, {P:.6g}) rad, got {D!r}")
        self.dphi = dphi = P / ppm
        kp = np.asarray(ms.k_pair_N_per_m, dtype=float)
        inc = np.asarray(ms.in_contact, dtype=bool)
        loa = np.asarray(ms.loa_position_m, dtype=float)
        # ---- each tooth's pair followed from entry (phi = 0) to exit (phi = P + D) ----
        j = np.arange(ppm)
        n_second = int(np.count_nonzero(inc[:ppm, 1]))
        if n_second == 0 or not np.all(inc[:n_second, 1]):
            raise ValueError("stiffness.in_contact[:, 1] must be True at the start of each mesh period")
        n_samp = ppm + n_second
        curves = np.empty((z1, n_samp + 1))
        for t in range(z1):
            curves[t, :ppm] = kp[t * ppm + j, 0]
            nxt = ((t + 1) % z1) * ppm
            curves[t, ppm:n_samp] = kp[nxt + np.arange(n_second), 1]
        phi_s = np.arange(n_samp + 1) * dphi
        phi_end = P + D
        # the last sample cell is partial: extrapolate linearly to the exit point, and place it there
        with np.errstate(invalid="ignore"):
            slope = (curves[:, n_samp - 1] - curves[:, n_samp - 2]) / dphi
        curves[:, n_samp] = np.maximum(curves[:, n_samp - 1] + slope * (phi_end - phi_s[n_samp - 1]), 0.0)
        phi_s[n_samp] = max(phi_end, phi_s[n_samp - 1] + 1e-12)
        self.phi_samples = phi_s
        self.curves = curves
        # a broken tooth's own pair: k = 0 over its double contact [0, D), and over [D, P) the
        # stiffness core's linear bridge, taken from the stretch's own samples only (interpolating
        # across D or P would ramp it to the neighbouring zeros inside the end cells)
        self._broken = set(prm.broken_teeth)
        self._bridge = {}
        i0, i1 = n_second, ppm - 1
        for t in self._broken:
            k0_, k1_ = float(curves[t, i0]), float(curves[t, i1])
            slope_ = (k1_ - k0_) / ((i1 - i0) * dphi) if i1 > i0 else 0.0
            self._bridge[t] = (i0 * dphi, k0_, slope_)
        # ---- contact point on the line of action: s = s_A + Rb1 * phi ----
        good = np.isfinite(loa[:ppm, 0])
        self.s_A = float(np.median(loa[:ppm, 0][good] - Rb1 * (j[good] * dphi))) if good.any() else 0.0
        self.s_pitch = float(ms.pitch_point_loa_m)
        self.phi_pitch = (self.s_pitch - self.s_A) / Rb1      # pair age at the pitch point
        # ---- segments ----
        local = {0.0, D}
        self.gap = gap = prm._gap
        if gap is not None:      # the gap's kink (leaving corner / entering corner) is a boundary
            local.add(gap.phi_x)
        if prm.mu > 0:
            fp = self.phi_pitch % P if self.phi_pitch >= P else self.phi_pitch
            if 0.0 < fp < P and min(abs(fp - x) for x in local | {P}) > 1e-9:
                local.add(fp)
        local = sorted(local)
        bounds = local + [P]
        segs = []
        for n in range(z1):
            for a, b in zip(bounds[:-1], bounds[1:]):
                segs.append((n, a, b))
        self.segments = segs                       # (mesh period, phi_a, phi_b)
        self.n_seg = len(segs)
        # per segment: 0, or the gap branch (1 leaving corner, 2 entering corner) of a broken stretch
        broken = set(prm.broken_teeth)
        self.seg_gap = [0] * len(segs)
        if gap is not None:
            for g, (n, a, b) in enumerate(segs):
                if n in broken and a >= D - 1e-12:
                    self.seg_gap[g] = 1 if b <= gap.phi_x + 1e-12 else 2
        self.seg_start = [n * P + a for n, a, _ in segs]
        self.seg_end = [n * P + b for n, _, b in segs]
        # ---- masses etc. ----
        self.mp, self.mg = prm.mass_pinion_kg, prm.mass_gear_kg
        self.Ip, self.Ig = prm.inertia_pinion_kgm2, prm.inertia_gear_kgm2
        self.kp_, self.kg_ = prm.bearing_stiffness_pinion_N_per_m, prm.bearing_stiffness_gear_N_per_m
        self.cp_, self.cg_ = prm.bearing_damping_pinion_Ns_per_m, prm.bearing_damping_gear_Ns_per_m
        self.mu = prm.mu
        self.me = prm.effective_mass_kg
        ktot = np.asarray(kp.sum(axis=1))
        self.k_mean = float(ktot.mean())
        self.beta = 2.0 * prm.zeta_mesh * math.sqrt(self.me / self.k_mean)   # c_j = beta * k_j
        self.has_runout = prm.has_runout
        self.runout = prm.has_excitation          # the excitation states (e, e', e'') are present
        self.n = 17 if self.runout else 14
        # ---- the node grid: per segment, uniform cells no wider than the sample spacing ----
        self.node_phi, self.node_coef = [], []
        for g, (n, a, b) in enumerate(segs):
            m = max(1, int(math.ceil((b - a) / dphi - 1e-9)))
            loc = a + (b - a) * np.arange(m + 1) / m
            self.node_phi.append(loc)
            self.node_coef.append(tuple(np.asarray(c, dtype=float) for c in self._raw_coefficients(g, loc)))
        self._build_matrices()

    # ---------------------------------------------------------------------------------------------
    def segment_of(self, theta_rad: float) -> int:
        """Index of the segment holding ``theta_rad`` (taken modulo 2 pi; right-continuous)."""
        t = theta_rad % (2 * math.pi)
        n = min(int(t // self.P), self.z1 - 1)
        g = n * (self.n_seg // self.z1)
        while g + 1 < self.n_seg and self.seg_start[g + 1] <= t:
            g += 1
        return g

    def coefficients(self, g: int, phi_local):
        """The model's coefficients at local angle(s) ``phi_local`` (rad from the start of segment
        g's mesh period), continuous and piecewise linear on the segment's node grid.

        Returns ``(K, Kf, Kfp, Kfg)``: total stiffness ``sum k_j``, friction stiffness
        ``mu sum lambda_j k_j``, and its moments ``mu sum lambda_j k_j s_p,j`` and
        ``mu sum lambda_j k_j s_g,j`` (the damping counterparts are ``beta`` times these).
        """
        x = self.node_phi[g]
        return tuple(np.interp(phi_local, x, v) for v in self.node_coef[g])

    def _raw_coefficients(self, g: int, phi_local):
        """Coefficients from the per-pair sample curves (used to set the node values)."""
        n, a, b = self.segments[g]
        phi = np.asarray(phi_local, dtype=float)
        mid = 0.5 * (a + b)
        k0 = self._own_stiffness(n, mid, phi)
        sp0 = self.s_A + self.Rb1 * phi
        lam0 = 1.0 if self.s_A + self.Rb1 * mid < self.s_pitch else -1.0
        K = k0
        Kf = lam0 * k0
        Kfp = lam0 * k0 * sp0
        Kfg = lam0 * k0 * (self.loa_length - sp0)
        if mid < self.D:   # the previous tooth's pair is still in contact
            k1 = np.interp(phi + self.P, self.phi_samples, self.curves[(n - 1) % self.z1])
            sp1 = self.s_A + self.Rb1 * (phi + self.P)
            lam1 = 1.0 if self.s_A + self.Rb1 * (mid + self.P) < self.s_pitch else -1.0
            K = K + k1
            Kf = Kf + lam1 * k1
            Kfp = Kfp + lam1 * k1 * sp1
            Kfg = Kfg + lam1 * k1 * (self.loa_length - sp1)
        mu = self.mu
        return K, mu * Kf, mu * Kfp, mu * Kfg

    def _own_stiffness(self, n, mid, phi):
        """Stiffness of tooth n's own pair (slot 0) at local angle(s) phi in a segment centred at mid."""
        if n in self._broken:
            if mid < self.D:
                return np.zeros_like(np.asarray(phi, dtype=float))
            p0, k0, slope = self._bridge[n]
            return k0 + slope * (np.asarray(phi, dtype=float) - p0)
        return np.interp(phi, self.phi_samples, self.curves[n])

    def pair_stiffness(self, g: int, phi_local):
        """Per-slot stiffness ``(k_slot0, k_slot1)`` (N/m) at local angle(s) in segment g."""
        n, a, b = self.segments[g]
        x = self.node_phi[g]
        k0 = self._own_stiffness(n, 0.5 * (a + b), x)
        if 0.5 * (a + b) < self.D:
            k1 = np.interp(x + self.P, self.phi_samples, self.curves[(n - 1) % self.z1])
        else:
            k1 = np.zeros_like(k0)
        return np.interp(phi_local, x, k0), np.interp(phi_local, x, k1)

    # ---------------------------------------------------------------------------------------------
    def _build_matrices(self):
        n = self.n
        mp, mg, Ip, Ig, Rb1, Rb2 = self.mp, self.mg, self.Ip, self.Ig, self.Rb1, self.Rb2
        beta = self.beta
        A0 = np.zeros((n, n))
        for q, v in ((XP, VXP), (YP, VYP), (XG, VXG), (YG, VYG), (U, VU), (TH, OM)):
            A0[q, v] = 1.0
        A0[VXP, XP] = -self.kp_ / mp; A0[VXP, VXP] = -self.cp_ / mp
        A0[VYP, YP] = -self.kp_ / mp; A0[VYP, VYP] = -self.cp_ / mp
        A0[VXG, XG] = -self.kg_ / mg; A0[VXG, VXG] = -self.cg_ / mg
        A0[VYG, YG] = -self.kg_ / mg; A0[VYG, VYG] = -self.cg_ / mg
        # theta_p'' = T_in / Ip ; theta_g'' = -T_load / Ig ; u'' = Rb1 theta_p'' - Rb2 theta_g''
        A0[OM, TIN] = 1.0 / Ip
        A0[VU, TIN] = Rb1 / Ip
        A0[VU, TLOAD] = Rb2 / Ig
        if self.runout:
            A0[E0, E1] = 1.0
            A0[E1, E2] = 1.0
        # mesh deflection and its rate as row vectors
        m = np.zeros(n); md = np.zeros(n)
        m[U] = 1.0; m[YP] = 1.0; m[YG] = -1.0
        md[VU] = 1.0; md[VYP] = 1.0; md[VYG] = -1.0
        if self.runout:
            m[E0] = 1.0; md[E1] = 1.0
        w = m + beta * md           # F = K * (w . z)
        self.m_row, self.md_row, self.w_row = m, md, w
        gK = np.zeros(n)            # response to F (total mesh force)
        gK[VYP] = -1.0 / mp; gK[VYG] = 1.0 / mg
        gK[OM] = -Rb1 / Ip
        gK[VU] = -Rb1 * Rb1 / Ip - Rb2 * Rb2 / Ig
        gf = np.zeros(n)            # response to sum Ff
        gf[VXP] = 1.0 / mp; gf[VXG] = -1.0 / mg
        gfp = np.zeros(n)           # response to sum Ff s_p
        gfp[OM] = 1.0 / Ip; gfp[VU] = Rb1 / Ip
        gfg = np.zeros(n)           # response to sum Ff s_g
        gfg[VU] = Rb2 / Ig
        self.A0 = A0
        self.AK = np.outer(gK, w)
        self.Af = np.outer(gf, w)
        self.Afp = np.outer(gfp, w)
        self.Afg = np.outer(gfg, w)
        # state scaling for well-conditioned expm (physical magnitudes)
        Om = math.sqrt(self.k_mean / self.me)
        x0 = 1e-6
        s = np.ones(n)
        s[[XP, YP, XG, YG, U]] = x0
        s[TH] = x0 / Rb1
        s[[VXP, VYP, VXG, VYG, VU]] = x0 * Om
        s[OM] = x0 * Om / Rb1
        s[TIN] = self.k_mean * x0 * Rb1
        s[TLOAD] = self.k_mean * x0 * Rb2
        if self.runout:
            s[E0] = x0; s[E1] = x0 * Om; s[E2] = x0 * Om * Om
        self.scale = s
        # energy quadratic forms (power = z^T Q z), symmetric
        def sym(M):
            return 0.5 * (M + M.T)
        og = np.zeros(n); og[OM] = Rb1 / Rb2; og[VU] = -1.0 / Rb2      # omega_g row
        e = np.eye(n)
        self.og_row = og
        self.Q_in = sym(np.outer(e[TIN], e[OM]))
        self.Q_out = sym(np.outer(e[TLOAD], og))
        Qb = np.zeros((n, n))
        Qb[VXP, VXP] = Qb[VYP, VYP] = self.cp_
        Qb[VXG, VXG] = Qb[VYG, VYG] = self.cg_
        self.Q_bear = Qb
        self.Q_mesh_unit = np.outer(md, md) * beta           # times K
        vs = e[VXP] - e[VXG]
        self.Q_fric_f = sym(np.outer(w, vs))                 # times Kf
        self.Q_fric_p = sym(np.outer(w, e[OM]))              # times Kfp
        self.Q_fric_g = sym(np.outer(w, -og))                # times Kfg
        self.Q_exc_unit = sym(np.outer(w, e[E1])) if self.runout else np.zeros((n, n))  # times K

    def matrices(self, K, Kf, Kfp, Kfg):
        """System matrices ``A`` (shape (..., n, n)) for coefficient arrays."""
        K = np.asarray(K, dtype=float)[..., None, None]
        return (self.A0 + K * self.AK + np.asarray(Kf)[..., None, None] * self.Af
                + np.asarray(Kfp)[..., None, None] * self.Afp + np.asarray(Kfg)[..., None, None] * self.Afg)

    def stored_energy(self, z, K):
        """Kinetic + bearing + mesh strain energy (J) of augmented state z with total stiffness K."""
        z = np.asarray(z, dtype=float)
        og = float(self.og_row @ z)
        ke = 0.5 * (self.mp * (z[VXP] ** 2 + z[VYP] ** 2) + self.mg * (z[VXG] ** 2 + z[VYG] ** 2)
                    + self.Ip * z[OM] ** 2 + self.Ig * og ** 2)
        pe = 0.5 * (self.kp_ * (z[XP] ** 2 + z[YP] ** 2) + self.kg_ * (z[XG] ** 2 + z[YG] ** 2))
        dm = float(self.m_row @ z)
        return ke + pe + 0.5 * K * dm * dm

    def excitation_poly(self, theta_p, omega_p, theta_g, omega_g, segment=None, alpha_p=0.0):
        """``(e, de/dt, d2e/dt2)`` of the geometric TE excitation at the given shaft angles and speeds.

        Runout plus, over a broken tooth's single-contact stretch, ``-g``, ``-g' omega_p``,
        ``-g'' omega_p^2`` (g the tip-corner gap as a function of the pinion angle, from its table).
        ``segment`` (the model segment holding ``theta_p``; found from the angle when None) picks the
        gap's branch, which matters exactly at the kink between them.
        """
        e0, e1, e2 = self.runout_terms(theta_p, omega_p, theta_g, omega_g)
        if self.gap is not None:
            gt = self.gap_terms(self.segment_of(theta_p) if segment is None else segment, theta_p)
            if gt is not None:
                g0, g1, g2 = gt
                e0 -= g0
                e1 -= g1 * omega_p
                e2 -= g2 * omega_p * omega_p + g1 * alpha_p
        return e0, e1, e2

    def runout_terms(self, theta_p, omega_p, theta_g, omega_g):
        """``(e, de/dt, d2e/dt2)`` of the runout alone (zeros without runout)."""
        if not self.has_runout:
            return 0.0, 0.0, 0.0
        prm = self.params
        ap = theta_p + prm.runout_phase_pinion_rad
        ag = theta_g + prm.runout_phase_gear_rad
        ep, eg = prm.runout_pinion_m, prm.runout_gear_m
        sp, cp, sg, cg = math.sin(ap), math.cos(ap), math.sin(ag), math.cos(ag)
        return (ep * sp + eg * sg, ep * cp * omega_p + eg * cg * omega_g,
                -ep * sp * omega_p ** 2 - eg * sg * omega_g ** 2)

    def gap_terms(self, segment, theta_p):
        """``(g, dg/dtheta_p, d2g/dtheta_p2)`` of the broken-tooth gap in model segment ``segment`` at
        pinion angle ``theta_p``, or None where the segment has no gap."""
        br = self.seg_gap[segment]
        if not br:
            return None
        n, a, _b = self.segments[segment]
        # local angle of the segment's mesh period, unwrapped next to the segment
        phi = (theta_p - n * self.P - a + math.pi) % (2.0 * math.pi) - math.pi + a
        return self.gap.local(br, phi)

    #: former name (runout was the only excitation)
    runout_poly = excitation_poly


def equilibrium_state(params: GearPairParameters, omega_in_rad_s: float, tau_in_Nm: float,
                      tau_load_Nm: float, theta_in_rad: float = 0.0) -> np.ndarray:
    """Augmented state in static equilibrium for the given inputs, rotating at ``omega_in_rad_s``.

    The elastic coordinates (centre displacements and TE) are set so that their accelerations
    vanish with all deflection rates zero; with unbalanced torques both shafts then accelerate
    together without exciting the mesh. ``theta_in_rad`` (default 0: pinion tooth 0 enters contact).
    """
    for name, v in (("omega_in_rad_s", omega_in_rad_s), ("tau_in_Nm", tau_in_Nm),
                    ("tau_load_Nm", tau_load_Nm), ("theta_in_rad", theta_in_rad)):
        if not math.isfinite(v):
            raise DivergenceError(f"{name} must be finite, got {v!r}")
    mm = params.model
    g = mm.segment_of(theta_in_rad)
    n_p = mm.segments[g][0]
    phi = (theta_in_rad % (2 * math.pi)) - n_p * mm.P
    K, Kf, Kfp, Kfg = (float(c) for c in mm.coefficients(g, phi))
    if omega_in_rad_s < 0:       # friction follows the sliding direction
        Kf, Kfp, Kfg = -Kf, -Kfp, -Kfg
    A = mm.matrices(K, Kf, Kfp, Kfg)
    z = np.zeros(mm.n)
    z[TH] = theta_in_rad
    z[OM] = omega_in_rad_s
    z[TIN] = tau_in_Nm
    z[TLOAD] = tau_load_Nm
    if mm.runout:
        z[E0], z[E1], z[E2] = mm.excitation_poly(theta_in_rad, omega_in_rad_s, theta_in_rad * mm.Rb1 / mm.Rb2,
                                                 omega_in_rad_s * mm.Rb1 / mm.Rb2, segment=g)
    el = [XP, YP, XG, YG, U]
    acc = [VXP, VYP, VXG, VYG, VU]
    rhs = -(A[np.ix_(acc, range(mm.n))] @ z)
    sol = np.linalg.solve(A[np.ix_(acc, el)], rhs)
    z[el] = sol
    z[TH] = theta_in_rad
    return z


# =================================================================================================
# the simulator
# =================================================================================================
class _Tables:
    """Transition-matrix tables for one base substep h (levels h/2**l) over the revolution."""

    def __init__(self, mm: MeshModel, h: float, direction: int = 1):
        self.h = h
        self.direction = direction
        starts, offs, ms_, invdx = [], [], [], []
        off = 0
        for g, (n, a, b) in enumerate(mm.segments):
            m = mm.node_phi[g].size - 1
            offs.append(off)
            ms_.append(m)
            invdx.append(m / (b - a))
            starts.append(n * mm.P + a)
            off += m + 1
        self.off, self.m, self.invdx, self.start = offs, ms_, invdx, starts
        N = off
        K, Kf, Kfp, Kfg = (np.concatenate([c[i] for c in mm.node_coef]) for i in range(4))
        if direction < 0:       # reverse rotation: every pair's sliding, hence friction, reverses
            Kf, Kfp, Kfg = -Kf, -Kfp, -Kfg
        self.K = K.tolist(); self.Kf = Kf.tolist(); self.Kfp = Kfp.tolist(); self.Kfg = Kfg.tolist()
        A = mm.matrices(K, Kf, Kfp, Kfg)                     # (N, n, n)
        self.A = A
        self.A_om = np.ascontiguousarray(A[:, OM, :])        # pinion acceleration rows
        s = mm.scale
        Abal = A * (1.0 / s)[:, None] * s[None, :]
        tq = h / 2 ** (N_LEVELS - 1)
        # spectral radius bound of A (1/s), for the Taylor remainders' order
        lam = np.abs(np.linalg.eigvals(A[:: max(1, N // 16)]))
        self.omega_max = float(lam.max())
        E = expm_batch(Abal * tq)
        levels = [None] * N_LEVELS
        levels[N_LEVELS - 1] = E
        for lv in range(N_LEVELS - 2, 0, -1):      # level 0 (h itself) is never used (CF4 halves)
            E = np.matmul(E, E)
            levels[lv] = E
        unscale = s[:, None] * (1.0 / s)[None, :]
        self.Phi = [None if L is None else L * unscale for L in levels]
        self.quantum = tq
        self._dPhi = {}
        self.nodes_per_segment_end = [offs[g] + ms_[g] for g in range(len(ms_))]
        self.seginfo = [(starts[g], invdx[g], ms_[g], offs[g], mm.seg_end[g]) for g in range(len(ms_))]
        # remainders (< quantum) and Newton corrections happen next to a segment boundary: there
        # exp(r A) z = sum_k (r/q)^k M_k z with M_k = (q A_b)^k / k!, A_b the boundary node's A
        # (truncation < 1e-5 on the stiffest mode for |r| <= q).
        nb = _BOUNDARY_ORDER + 1
        ends = np.array([offs[g] + ms_[g] for g in range(len(ms_))])
        starts_i = np.array(offs)
        n = A.shape[-1]

        def stack(idx):
            Ab = A[idx] * tq
            M = np.empty((idx.size, nb, n, n))
            M[:, 0] = np.eye(n)
            for k in range(1, nb):
                M[:, k] = np.matmul(Ab, M[:, k - 1]) / k
            return M.reshape(idx.size, nb * n, n)
        self.R_end = stack(ends)
        self.R_start = stack(starts_i)
        self._npow = np.arange(nb, dtype=float)
        self._build_stiff_projection(A, ends)

    def _build_stiff_projection(self, A, ends):
        """Slow-manifold data of the stiff modes (real eigenvalues below -5/h, e.g. the bearings'
        overdamped modes, ~-5e5 1/s (pinion) and ~-9e4 1/s (gear) for table2; was: the pinion
        bearings' overdamped modes, ~-5e5 1/s for table2) for the acceleration outputs.

        A frozen-coefficient step leaves these modes relaxed to the coefficients of its last piece;
        the accelerations (which multiply their error by |lambda|) are evaluated after moving their
        modal coordinates to the slow manifold of the current coefficients, c_s = -w_s'(t).z / lambda_s.
        Per node: S = [W_s; (dW_s/dtheta) / lambda_s] (2k x n) and G = A_acc V_s (4 x k).
        """
        N, n, _ = A.shape
        cut = -5.0 / self.h
        lam, V = np.linalg.eig(A)
        stiff = (lam.real < cut) & (np.abs(lam.imag) < 1e-6 * np.abs(lam.real) + 1e-9)
        k = int(stiff.sum(axis=1).min()) if N else 0
        self.n_stiff = k
        if k == 0:
            self.stiff_S = None
            self.stiff_rates = []
            return
        order = np.argsort(np.where(stiff, lam.real, np.inf), axis=1)[:, :k]
        lam_s = np.take_along_axis(lam.real, order, axis=1)                      # (N, k)
        Vs = np.take_along_axis(V, order[:, None, :], axis=2).real               # (N, n, k)
        # consistent scaling along the grid: unit norm, largest component positive
        Vs = Vs / np.linalg.norm(Vs, axis=1, keepdims=True)
        big = np.take_along_axis(Vs, np.argmax(np.abs(Vs), axis=1)[:, None, :], axis=1)
        Vs = Vs * np.where(big < 0, -1.0, 1.0)
        # left eigenvectors (A is defective at 0 - rigid rotation, held inputs - so no inverse of V):
        # eigenvectors of A^T for the same (distinct, well separated) stiff eigenvalues
        lamT, U = np.linalg.eig(np.swapaxes(A, 1, 2))
        stiffT = (lamT.real < cut) & (np.abs(lamT.imag) < 1e-6 * np.abs(lamT.real) + 1e-9)
        orderT = np.argsort(np.where(stiffT, lamT.real, np.inf), axis=1)[:, :k]
        Ws = np.swapaxes(np.take_along_axis(U, orderT[:, None, :], axis=2).real, 1, 2)   # (N, k, n)
        M = np.matmul(Ws, Vs)                                                    # (N, k, k)
        Ws = np.matmul(np.linalg.inv(M), Ws)                                     # W_s V_s = I
        dW = np.zeros_like(Ws)
        for g in range(len(self.off)):
            a, m = self.off[g], self.m[g]
            dx = 1.0 / self.invdx[g]
            d = (Ws[a + 1:a + m + 1] - Ws[a:a + m]) / dx
            dW[a:a + m] = d
            dW[a + m] = d[-1]
        self.stiff_S = True
        self.stiff_lam = lam_s.tolist()
        self.stiff_rates = [float(r) for r in np.median(-lam_s, axis=0)]   # per mode (1/s)
        # a CF4 step of tau (halves frozen tau/3 and tau/6 before their ends): lag <- B lag + C
        self.stiff_bulk = {}
        acc = np.array([VXP, VYP, VXG, VYG])
        G = np.matmul(A[:, acc, :], Vs)                                          # (N, 4, k)
        # per mode j: acceleration change per unit of (-omega (1 + lambda_j lag_j)):
        # H_j = G[:, j] (dW_j/dtheta / lambda_j)   (4 x n), dW taken on the node's cell
        Y2 = dW / lam_s[:, :, None]                                              # (N, k, n)
        self.stiff_H = G.transpose(0, 2, 1)[:, :, :, None] * Y2[:, :, None, :]   # (N, k, 4, n)
        self._lam_s = lam_s
        self._H_bulk = {}

    def bulk_H(self, tau):
        """sum_j (1 + lambda_j L_j) H_j per node, L_j the lag a CF4 step of tau leaves (4 x n)."""
        Hb = self._H_bulk.get(tau)
        if Hb is None:
            L = np.array([C / (1.0 - B) for B, C in self.bulk_lag(tau)])
            f = 1.0 + self._lam_s * L[None, :]                                   # (N, k)
            Hb = self._H_bulk[tau] = np.einsum("nk,nkrc->nrc", f, self.stiff_H)
        return Hb

    def bulk_lag(self, tau):
        """Per stiff mode (B, C) of the lag update lag <- B lag + C over one CF4 step of tau."""
        bc = self.stiff_bulk.get(tau)
        if bc is None:
            bc = []
            for rate in self.stiff_rates:
                e = math.exp(-rate * 0.5 * tau)
                B = e * e
                C = e * e * 0.5 * tau + e * (1 - e) * tau / 3 + e * 0.5 * tau + (1 - e) * tau / 6
                bc.append((B, C))
            self.stiff_bulk[tau] = bc
        return bc

    def dPhi(self, lv):
        """Phi[lv][i+1] - Phi[lv][i] (zero at each segment's last node), built on first use."""
        d = self._dPhi.get(lv)
        if d is None:
            P = self.Phi[lv]
            d = np.zeros_like(P)
            d[:-1] = P[1:] - P[:-1]
            d[self.nodes_per_segment_end] = 0.0
            self._dPhi[lv] = d
        return d


class GearPairSimulator:
    """Fixed-step simulator of the 6-DOF gear pair (see the module docstring for model and method).

    Parameters
    ----------
    params : GearPairParameters
    step_s : float
        Communication step h (s) the tables are built for (default 1e-4); :meth:`step` accepts other
        step sizes and builds (and caches) tables for them on first use.
    max_substep_angle_rad : float
        Largest pinion rotation per substep (default 0.02 rad); the substep is h/2**l with the
        smallest l meeting it (at most h/8).
    track_energy : bool
        Accumulate the energy integrals exactly per substep (Van Loan; slow, for tests).
    """

    def __init__(self, params: GearPairParameters, step_s: float = 1e-4, *,
                 max_substep_angle_rad: float = 0.02, track_energy: bool = False):
        if not isinstance(params, GearPairParameters):
            raise TypeError("params must be a GearPairParameters")
        _check("step_s", step_s, math.isfinite(step_s) and 0 < step_s <= 1e-2, "in (0, 1e-2] s")
        _check("max_substep_angle_rad", max_substep_angle_rad,
               math.isfinite(max_substep_angle_rad) and max_substep_angle_rad > 0, "> 0 rad")
        self.params = params
        self.model = mm = params.model
        self.step_s = float(step_s)
        self.max_substep_angle = float(max_substep_angle_rad)
        self.track_energy = bool(track_energy)
        # transition tables live on the (immutable, per-parameters) model, so every simulator built on
        # the same GearPairParameters (fmi2Reset, rollback, repeated runs) shares them
        self._tables_cache = mm.tables_cache
        self._tab = self._get_tables(self.step_s)
        self._n = mm.n
        self._z = None
        self._g = 0
        self._base = 0.0          # 2 pi * revolutions of the current segment
        self._energy = np.zeros(len(ENERGY_NAMES))
        self._K_last = 0.0
        self._time = 0.0
        # per stiff mode: time since the coefficients it has relaxed to (s), for the accelerations
        self._lag = [0.0] * len(self._tab.stiff_rates)
        self._lag_tau = 0.0       # > 0: the lags are those a CF4 step of this length leaves
        self._ssa = mm.seg_start
        self._sse = mm.seg_end
        self._two_pi = 2.0 * math.pi
        self._runout = mm.has_runout            # refresh the excitation every step
        self._gap_seg = mm.seg_gap if mm.gap is not None else None   # ... or inside a gap segment

    # ---- tables ------------------------------------------------------------------------------
    def _get_tables(self, h):
        t = self._tables_cache.get(h)
        if t is None:
            t = _Tables(self.model, h)
            if len(self._tables_cache) > 4:   # a host cycling through many step sizes
                self._tables_cache.clear()
            self._tables_cache[h] = t
        return t

    def _get_tables_reverse(self, h):
        """Tables with the friction direction of reverse rotation (omega_in < 0), built on first use."""
        t = self._tables_cache.get(("reverse", h))
        if t is None:
            t = self._tables_cache[("reverse", h)] = _Tables(self.model, h, direction=-1)
        return t

    # ---- lifecycle ---------------------------------------------------------------------------
    def initialise(self, omega_in_rad_s: float, tau_in_Nm: float, tau_load_Nm: float) -> None:
        """Start at theta_in = 0 in static equilibrium for the inputs, rotating at omega_in_rad_s."""
        z = equilibrium_state(self.params, float(omega_in_rad_s), float(tau_in_Nm), float(tau_load_Nm))
        self._z = z
        self._g = self.model.segment_of(0.0)
        self._base = 0.0
        self._time = 0.0
        # the equilibrium start has no stiff modal content relative to any slow manifold: a lag of
        # 1/rate makes the acceleration correction vanish at t = 0
        tab = self._tab
        if tab.stiff_S is not None:
            lam = tab.stiff_lam[self._cell(tab, float(z[TH]))[0]]
            self._lag = [-1.0 / x for x in lam]
        else:
            self._lag = []
        self._lag_tau = 0.0
        self._energy[:] = 0.0
        self._K_last = self._coeffs_now()[0]
        self._energy[6] = self.model.stored_energy(z, self._K_last)
        self._stored0 = self._energy[6]

    def get_state(self) -> np.ndarray:
        """Complete internal state as a flat float array (copy)."""
        self._need_init()
        head = np.array([float(self._g), self._base, self._K_last, self._time, self._lag_tau])
        return np.concatenate([self._z, head, self._energy, np.asarray(self._lag, dtype=float)])

    def set_state(self, s) -> None:
        """Restore a state from :meth:`get_state` (restoring then stepping reproduces bit for bit)."""
        s = np.asarray(s, dtype=float)
        n = self._n
        size = n + 5 + len(ENERGY_NAMES) + len(self._lag)
        if s.shape != (size,):
            raise ValueError(f"state must have shape ({size},), got {s.shape}")
        self._z = s[:n].copy()
        g = int(s[n])
        if not 0 <= g < self.model.n_seg:
            raise ValueError(f"state segment index must be in [0, {self.model.n_seg}), got {g}")
        self._g = g
        self._base = float(s[n + 1])
        self._K_last = float(s[n + 2])
        self._time = float(s[n + 3])
        self._lag_tau = float(s[n + 4])
        ne = len(ENERGY_NAMES)
        self._energy = s[n + 5:n + 5 + ne].copy()
        self._lag = s[n + 5 + ne:].tolist()

    def _need_init(self):
        if self._z is None:
            raise RuntimeError("call initialise() before stepping or reading outputs")

    # ---- lookups -----------------------------------------------------------------------------
    def _coeffs_now(self):
        """(K, Kf) of the model at the current angle (Kf with the current sliding direction)."""
        tab = self._tab
        i, w = self._cell(tab, float(self._z[TH]))
        K, Kf = tab.K, tab.Kf
        kf = Kf[i] + w * (Kf[i + 1] - Kf[i])
        return K[i] + w * (K[i + 1] - K[i]), (-kf if self._z[OM] < 0.0 else kf)

    # ---- stepping ----------------------------------------------------------------------------
    def step(self, tau_in_Nm: float, tau_load_Nm: float, h_s: float) -> None:
        """Advance by h_s (s) with the input torques (N m) held constant over the step.

        Raises DivergenceError for non-finite inputs or when the state becomes non-finite.
        """
        z = self._z
        if z is None:
            self._need_init()
        if not (math.isfinite(tau_in_Nm) and math.isfinite(tau_load_Nm)):
            raise DivergenceError(f"inputs must be finite, got tau_in={tau_in_Nm!r}, tau_load={tau_load_Nm!r}")
        tab = self._tab
        if h_s != tab.h:
            if not (isinstance(h_s, (int, float)) and math.isfinite(h_s) and 0 < h_s <= 1e-2):
                raise ValueError(f"h_s must be in (0, 1e-2] s, got {h_s!r}")
            tab = self._tab = self._get_tables(float(h_s))
            if len(self._lag) != len(tab.stiff_rates):
                self._lag = [0.0] * len(tab.stiff_rates)
                self._lag_tau = 0.0
        z[TIN] = tau_in_Nm
        z[TLOAD] = tau_load_Nm
        om = z[OM]
        if om < 0.0 and self.model.mu > 0.0:
            tab = self._get_tables_reverse(tab.h)
        gapseg = self._gap_seg
        if self._runout and not (gapseg is not None and gapseg[self._g]):
            self._refresh_excitation(z, tab)
        # substep: h/2**lv, the smallest lv keeping the pinion rotation per substep below the limit
        lv = 0
        adv = om * h_s if om > 0 else -om * h_s
        while adv > self.max_substep_angle and lv < 3:
            adv *= 0.5
            lv += 1
        if gapseg is not None and lv < _GAP_LEVEL and self._near_gap(z[TH], om, h_s):
            lv = _GAP_LEVEL    # over a broken tooth's gap: short substeps, excitation refreshed in each
        tau = h_s / (1 << lv)
        Phh = tab.Phi[lv + 1]
        Dhh = tab.dPhi(lv + 1)
        seginfo = tab.seginfo
        fast = not self.track_energy
        for _ in range(1 << lv):
            if gapseg is not None and gapseg[self._g]:
                self._refresh_excitation(z, tab)
            th = z[TH]
            om = z[OM]
            start, invdx, mmax, off, end = seginfo[self._g]
            base = self._base
            if fast and om > 0.0 and th + 1.02 * om * tau + 2e-4 < base + end:
                # CF4: exp(tau/2 A(th + 5 om tau/6)) exp(tau/2 A(th + om tau/6)), A interpolated
                c0 = (th - base - start) * invdx
                dc = om * tau * invdx
                c = c0 + dc * 0.16666666666666666
                i = int(c)
                if i >= mmax:
                    i = mmax - 1
                zn = (Phh[off + i] + (c - i) * Dhh[off + i]) @ z
                c = c0 + dc * 0.8333333333333334
                i = int(c)
                if i >= mmax:
                    i = mmax - 1
                zn = (Phh[off + i] + (c - i) * Dhh[off + i]) @ zn
                if zn[TH] < base + end:
                    z = zn
                    self._lag_tau = tau      # lags at the CF4 fixed point (relaxation e^-rate tau ~ 0)
                    continue
            z = self._substep_events(z, tau, lv, tab)
        self._z = z
        self._time += h_s
        if not (math.isfinite(z[TH]) and math.isfinite(z[OM]) and math.isfinite(z[U])
                and math.isfinite(z[VU])):
            raise DivergenceError(f"state became non-finite at t = {self._time:.6g} s")
        if not -_OMEGA_LIMIT < z[OM] < _OMEGA_LIMIT:
            raise DivergenceError(f"omega_in must stay within +-{_OMEGA_LIMIT:g} rad/s (model range), "
                                  f"got {float(z[OM]):.6g} rad/s at t = {self._time:.6g} s")
        if not fast:
            K = self._coeffs_now()[0]
            self._param_jump(z, K)
            self._energy[6] = self.model.stored_energy(z, self._K_last)

    # ---- the careful path: pieces, crossings, energy -------------------------------------------
    def _cell(self, tab, theta):
        """(node index, weight) of absolute angle theta in the current segment."""
        start, invdx, mmax, off, _end = tab.seginfo[self._g]
        c = (theta - self._base - start) * invdx
        i = int(c)
        if i < 0:
            i = 0
        elif i >= mmax:
            i = mmax - 1
        return off + i, c - i

    def _apply_level(self, z, tab, lv, theta0, om):
        """Advance by h/2**lv from angle theta0 at speed om.

        CF4 (two half-duration entries at 1/6 and 5/6 of the piece) for pieces >= h/2, exponential
        midpoint for the shorter ones (their 2nd-order error is below 1e-4 of the step's).
        """
        d = tab.h / (1 << lv)
        start, invdx, mmax, off, _end = tab.seginfo[self._g]
        c0 = (theta0 - self._base - start) * invdx
        if lv <= 1:
            Ph = tab.Phi[lv + 1]
            for frac in (0.16666666666666666, 0.8333333333333334):
                c = c0 + om * d * frac * invdx
                i = int(c)
                if i < 0:
                    i = 0
                elif i >= mmax:
                    i = mmax - 1
                if self.track_energy:
                    self._track_piece(z, tab, off + i, c - i, 0.5 * d)
                y = Ph[off + i:off + i + 2] @ z
                z = y[0] + (c - i) * (y[1] - y[0])
            return z
        c = c0 + 0.5 * om * d * invdx
        i = int(c)
        if i < 0:
            i = 0
        elif i >= mmax:
            i = mmax - 1
        if self.track_energy:
            self._track_piece(z, tab, off + i, c - i, d)
        y = tab.Phi[lv][off + i:off + i + 2] @ z
        return y[0] + (c - i) * (y[1] - y[0])

    def _apply_taylor(self, z, tab, theta_mid, r, nearest=False):
        """exp(r A(theta_mid)) z by a Taylor series, order chosen from |r| (r may be negative).

        ``nearest`` freezes A at the nearest node (for the Newton corrections, |r| < ~1e-7 s).
        """
        i, w = self._cell(tab, theta_mid)
        if nearest and not self.track_energy:
            A = tab.A[i + 1] if w > 0.5 else tab.A[i]
        else:
            A = tab.A[i] + w * (tab.A[i + 1] - tab.A[i])
            if self.track_energy:
                self._track_piece(z, tab, i, w, r, A)
        x = abs(r) * tab.omega_max
        order = 1
        err = x * x / 2.0
        while err > _TAYLOR_TOL and order < 16:
            order += 1
            err *= x / (order + 1)
        t = z
        out = z
        for k in range(1, order + 1):
            t = (A @ t) * (r / k)
            out = out + t
        return out

    def _lag_after(self, tab, d, f):
        """Update the stiff modes' coefficient lags after a piece of duration d frozen f before its end.

        Each stiff modal coordinate relaxes (rate r) towards the slow manifold of the coefficients it
        sees; its lag is the time since the coefficients it has effectively relaxed to.
        """
        if self._lag_tau:
            self._lag = [C / (1.0 - B) for B, C in tab.bulk_lag(self._lag_tau)]
            self._lag_tau = 0.0
        lag = self._lag
        for j, rate in enumerate(tab.stiff_rates):
            e = math.exp(-rate * d)
            lag[j] = e * (lag[j] + d) + (1.0 - e) * f

    def _boundary_step(self, z, tab, side_end, r):
        """exp(r A_b) z next to the current segment's end (side_end) or start boundary; |r| <= q."""
        R = tab.R_end[self._g] if side_end else tab.R_start[self._g]
        y = (R @ z).reshape(-1, z.size)
        if r > 0:
            self._lag_after(tab, r, 0.5 * r)
        else:
            self._lag_after(tab, 0.0, 0.0)
            self._lag = [x + r for x in self._lag]
        return np.power(r / tab.quantum, tab._npow) @ y

    def _advance(self, z, dt, lv0, tab, side=None):
        """Advance by dt >= 0 within the current segment: binary table pieces + a remainder.

        ``side`` says where the piece touches a segment boundary, so that the sub-quantum remainder
        is taken there from the boundary's Taylor table: ``"end"`` / ``"start"`` (the piece ends at
        the segment's end / start boundary: remainder last; forward / reverse rotation),
        ``"from_start"`` / ``"from_end"`` (the piece begins at that boundary: remainder first), or
        None (remainder by a Taylor series of the interpolated A at its own angle).
        """
        th0 = z[TH]
        om0 = z[OM]
        h = tab.h
        q = tab.quantum
        nq = int(dt / q)
        r = dt - nq * q
        if self.track_energy or side is None or r > q:
            return self._advance_generic(z, dt, lv0, tab, th0, om0)
        t = 0.0
        if (side == "from_start" or side == "from_end") and r > 1e-15:
            z = self._boundary_step(z, tab, side == "from_end", r)
            t = r
        # binary pieces, inlined (this is the hot part of a jump step)
        start, invdx, mmax, off, _end = tab.seginfo[self._g]
        c0 = (th0 - self._base - start) * invdx
        dci = om0 * invdx
        Phi = tab.Phi
        for lv in range(lv0, N_LEVELS):
            d = h / (1 << lv)
            if dt - t >= d * (1.0 - 1e-12):
                if lv <= 1:
                    Ph = Phi[lv + 1]
                    for frac in (0.16666666666666666, 0.8333333333333334):
                        c = c0 + dci * (t + d * frac)
                        i = int(c)
                        if i < 0:
                            i = 0
                        elif i >= mmax:
                            i = mmax - 1
                        y = Ph[off + i:off + i + 2] @ z
                        z = y[0] + (c - i) * (y[1] - y[0])
                    self._lag_after(tab, d, d * 0.16666666666666666)
                else:
                    c = c0 + dci * (t + 0.5 * d)
                    i = int(c)
                    if i < 0:
                        i = 0
                    elif i >= mmax:
                        i = mmax - 1
                    y = Phi[lv][off + i:off + i + 2] @ z
                    z = y[0] + (c - i) * (y[1] - y[0])
                    self._lag_after(tab, d, 0.5 * d)
                t += d
        r = dt - t
        if r > 1e-15:
            if side == "end" or side == "start":
                z = self._boundary_step(z, tab, side == "end", r)
            else:
                z = self._apply_taylor(z, tab, th0 + om0 * (t + 0.5 * r), r)
        return z

    def _advance_generic(self, z, dt, lv0, tab, th0, om0):
        t = 0.0
        h = tab.h
        for lv in range(lv0, N_LEVELS):
            d = h / (1 << lv)
            if dt - t >= d * (1.0 - 1e-12):
                z = self._apply_level(z, tab, lv, th0 + om0 * t, om0)
                t += d
        r = dt - t
        if r > 1e-15:
            z = self._apply_taylor(z, tab, th0 + om0 * (t + 0.5 * r), r)
        return z

    def _next_segment(self, forward=True):
        mm = self.model
        if forward:
            self._g += 1
            if self._g >= mm.n_seg:
                self._g = 0
                self._base += self._two_pi
        else:
            self._g -= 1
            if self._g < 0:
                self._g = mm.n_seg - 1
                self._base -= self._two_pi

    def _substep_events(self, z, tau, lv, tab):
        """One substep of length tau, split exactly at every jump it crosses (either direction)."""
        t = 0.0
        after = None            # boundary side the current piece starts from (after a crossing)
        for _guard in range(64):
            rem = tau - t
            if rem <= 0.0:
                break
            th = z[TH]
            om = z[OM]
            if om > 0.0:
                b = self._base + self._sse[self._g]
                near = th + om * rem * 1.05 + 2e-4 >= b
                side, fwd = "end", True
            elif om < 0.0:
                b = self._base + self._ssa[self._g]
                near = th + om * rem * 1.05 - 2e-4 <= b
                side, fwd = "start", False
            else:
                near = False
            if not near:
                z = self._advance(z, rem, lv, tab, after)
                break
            t1 = (b - th) / om
            if t1 < 0.0:
                t1 = 0.0
            if t1 >= rem:
                zr = self._advance(z, rem, lv, tab, after)
                if (zr[TH] < b) if fwd else (zr[TH] > b):
                    z = zr
                    break
                z, t1 = zr, rem
            else:
                z = self._advance(z, t1, lv, tab, side if after is None else None)
            crossed = True
            for _ in range(6):
                r = (b - z[TH]) / z[OM]
                if abs(r) < _NEWTON_TOL_S:
                    break
                if t1 + r > rem:      # the crossing lies beyond this substep
                    if rem - t1 > 0:
                        z = self._advance(z, rem - t1, lv, tab, side)
                    t1 = rem
                    crossed = (z[TH] >= b) if fwd else (z[TH] <= b)
                    if crossed:
                        continue
                    break
                if r < 0.0 and t1 + r < 0.0:
                    r = -t1
                if self.track_energy or abs(r) > tab.quantum:
                    z = self._apply_taylor(z, tab, z[TH] + 0.5 * z[OM] * r, r)
                else:
                    z = self._boundary_step(z, tab, fwd, r)
                t1 += r
            t += t1
            if not crossed:
                break
            self._next_segment(fwd)
            after = "from_start" if fwd else "from_end"
            if self.track_energy:
                self._param_jump(z, self._coeffs_now()[0])
            if self._gap_seg is not None:   # the gap's branch (or its absence) changes here
                self._refresh_excitation(z, tab)
        return z

    def _near_gap(self, th, om, h):
        """True if the current segment is a gap segment or the step may reach one."""
        gapseg = self._gap_seg
        g = self._g
        if gapseg[g]:
            return True
        n = len(gapseg)
        if om > 0.0:
            return bool(gapseg[(g + 1) % n]) and th + 1.05 * om * h + 2e-4 >= self._base + self._sse[g]
        if om < 0.0:
            return bool(gapseg[g - 1]) and th + 1.05 * om * h - 2e-4 <= self._base + self._ssa[g]
        return False

    def _refresh_excitation(self, z, tab):
        """Reset the excitation polynomial (e, e', e'') of z (in place) from the current shaft angles.

        With energy tracking, the strain energy the reset changes (the previous polynomial's
        extrapolation error) is booked as excitation work.
        """
        mm = self.model
        th = float(z[TH])
        om = float(z[OM])
        d0 = float(mm.m_row @ z) if self.track_energy else 0.0
        if mm.has_runout:
            e0, e1, e2 = mm.runout_terms(th, om, (mm.Rb1 * th - z[U]) / mm.Rb2,
                                         (mm.Rb1 * om - z[VU]) / mm.Rb2)
        else:
            e0 = e1 = e2 = 0.0
        gt = mm.gap_terms(self._g, th) if self._gap_seg is not None else None
        if gt is None:
            z[E0] = e0
            z[E1] = e1
            z[E2] = e2
        else:
            g0, g1, g2 = gt
            # e = -g, e' = -g' omega, e'' = -(g'' omega^2 + g' alpha), alpha the pinion's angular
            # acceleration from the state with the new (e, e') in it
            z[E0] = e0 - g0
            z[E1] = e1 - g1 * om
            i, w = self._cell(tab, th)
            Ar = tab.A_om
            alpha = float((Ar[i] + w * (Ar[i + 1] - Ar[i])) @ z)
            z[E2] = e2 - g2 * om * om - g1 * alpha
        if self.track_energy:
            d1 = float(mm.m_row @ z)
            self._energy[5] += 0.5 * self._K_last * (d1 * d1 - d0 * d0)

    # ---- energy bookkeeping (track_energy=True) -------------------------------------------------
    def _param_jump(self, z, K_new):
        """Work done on the mesh spring when the frozen stiffness changes from K_last to K_new."""
        dm = float(self.model.m_row @ z)
        self._energy[5] += 0.5 * (K_new - self._K_last) * dm * dm
        self._K_last = K_new

    def _track_piece(self, z, tab, i, w, dt, A=None):
        mm = self.model
        K = tab.K[i] + w * (tab.K[i + 1] - tab.K[i])
        Kf = tab.Kf[i] + w * (tab.Kf[i + 1] - tab.Kf[i])
        Kfp = tab.Kfp[i] + w * (tab.Kfp[i + 1] - tab.Kfp[i])
        Kfg = tab.Kfg[i] + w * (tab.Kfg[i + 1] - tab.Kfg[i])
        if A is None:
            A = tab.A[i] + w * (tab.A[i + 1] - tab.A[i])
        self._param_jump(z, K)
        n = mm.n
        s = mm.scale
        zs = z / s
        zs[TH] = 0.0          # theta_p does not enter A; keep it out of the Gram matrix
        Ab = A * (1.0 / s)[:, None] * s[None, :]
        M = np.zeros((2 * n, 2 * n))
        M[:n, :n] = -Ab
        M[:n, n:] = np.outer(zs, zs)
        M[n:, n:] = Ab.T
        F = expm_batch(M * dt)
        W = F[n:, n:].T @ F[:n, n:]          # Van Loan: int_0^dt x x^T dt in scaled coordinates
        W = W * s[:, None] * s[None, :]
        e = self._energy
        e[0] += float(np.sum(mm.Q_in * W))
        e[1] += float(np.sum(mm.Q_out * W))
        e[2] += float(np.sum(mm.Q_mesh_unit * W)) * K
        e[3] += float(np.sum(mm.Q_bear * W))
        e[4] -= float(np.sum((mm.Q_fric_f * Kf + mm.Q_fric_p * Kfp + mm.Q_fric_g * Kfg) * W))
        e[5] += float(np.sum(mm.Q_exc_unit * W)) * K

    def energy(self) -> dict:
        """Energy bookkeeping since :meth:`initialise` (J); needs ``track_energy=True``.

        ``input_work`` (T_in on the pinion), ``output_work`` (delivered against T_load),
        ``mesh_damping``, ``bearing_damping``, ``friction`` (dissipated, i.e. minus the friction
        work), ``parametric_work`` (done on the system by the angle-scheduled stiffness: when a
        frozen/jumping stiffness changes by dK at mesh deflection d it stores dK d^2 / 2, plus the
        runout excitation's work), ``stored`` (kinetic + bearing + mesh strain energy now). The balance
        ``input_work - output_work + parametric_work = mesh_damping + bearing_damping + friction +
        (stored - stored at start)`` holds to round-off for the discretised model.
        """
        if not self.track_energy:
            raise RuntimeError("energy() needs GearPairSimulator(..., track_energy=True)")
        self._need_init()
        d = dict(zip(ENERGY_NAMES, (float(v) for v in self._energy)))
        d["stored_initial"] = float(self._stored0)
        return d

    # ---- outputs -----------------------------------------------------------------------------
    def outputs(self) -> dict:
        """Current outputs (SI) by name (``OUTPUT_NAMES``); see :meth:`output_values`."""
        return dict(zip(OUTPUT_NAMES, self.output_values()))

    def record(self, tau_in_Nm: float, tau_load_Nm: float, n_steps: int, h_s: float) -> dict:
        """The current outputs, then ``n_steps`` steps of ``h_s`` (s) with the torques (N·m) held.

        Returns ``{name: array of n_steps + 1}`` for every name of ``OUTPUT_NAMES``: the same grid as
        ``gearte_physics.reference.reference_run`` with ``output_interval_s = h_s`` from the same
        initialised state, so the two compare sample by sample.
        """
        rows = [self.output_values()]
        for _ in range(int(n_steps)):
            self.step(tau_in_Nm, tau_load_Nm, h_s)
            rows.append(self.output_values())
        return dict(zip(OUTPUT_NAMES, np.array(rows).T))

    def output_values(self) -> list:
        """Current outputs (SI) as a list in ``OUTPUT_NAMES`` order (the FMU's fast path).

        ``TE = Rb1 theta_in - Rb2 theta_out`` and ``DTE`` (m, along the line of action, positive =
        teeth compressed); ``TE_angle = TE / Rb2`` (rad, at the output shaft); accelerations of the
        centres (m/s^2); ``k_mesh`` the total mesh stiffness (N/m) and ``F_mesh`` the total mesh force
        (N, stiffness plus damping part).
        """
        z = self._z
        if z is None:
            self._need_init()
        mm = self.model
        zl = z.tolist()
        xp, yp, xg, yg, u, th, vxp, vyp, vxg, vyg, vu, om = zl[:12]
        K, Kf = self._coeffs_now()
        Rb1, Rb2 = mm.Rb1, mm.Rb2
        dm = u + yp - yg
        dmd = vu + vyp - vyg
        if mm.runout:
            dm += zl[E0]
            dmd += zl[E1]
        beta = mm.beta
        F = K * (dm + beta * dmd)
        Ff = Kf * (dm + beta * dmd)
        dax_p = day_p = dax_g = day_g = 0.0
        tab = self._tab
        if tab.stiff_S is not None:
            # the stiff (overdamped bearing) modal coordinates relaxed to the coefficients frozen
            # `lag` s before now; move them to the current coefficients' slow manifold (transients
            # are kept): da = sum_j -omega (1 + lambda_j lag_j) H_j z
            i, _w = self._cell(tab, th)
            lt = self._lag_tau
            if lt:
                Hb = tab._H_bulk.get(lt)
                if Hb is None:
                    Hb = tab.bulk_H(lt)
                dax_p, day_p, dax_g, day_g = (Hb[i] @ z).tolist()
                dax_p *= -om
                day_p *= -om
                dax_g *= -om
                day_g *= -om
            else:
                k = min(tab.n_stiff, len(self._lag))
                lam = tab.stiff_lam[i]
                T = (tab.stiff_H[i] @ z).tolist()
                for j in range(k):
                    a = -om * (1.0 + lam[j] * self._lag[j])
                    Tj = T[j]
                    dax_p += a * Tj[0]
                    day_p += a * Tj[1]
                    dax_g += a * Tj[2]
                    day_g += a * Tj[3]
        return [  # OUTPUT_NAMES order
            om, (Rb1 * om - vu) / Rb2,                                  # omega_in, omega_out
            th, (Rb1 * th - u) / Rb2,                                   # theta_in, theta_out
            u, u + yp - yg, u / Rb2,                                    # TE, DTE, TE_angle
            xp, yp, xg, yg,
            (Ff - mm.kp_ * xp - mm.cp_ * vxp) / mm.mp + dax_p,          # ax_p
            (-F - mm.kp_ * yp - mm.cp_ * vyp) / mm.mp + day_p,          # ay_p
            (-Ff - mm.kg_ * xg - mm.cg_ * vxg) / mm.mg + dax_g,         # ax_g
            (F - mm.kg_ * yg - mm.cg_ * vyg) / mm.mg + day_g,           # ay_g
            K, F,                                                       # k_mesh, F_mesh
        ]

    @property
    def time_s(self) -> float:
        """Simulated time since :meth:`initialise` (s)."""
        return self._time
