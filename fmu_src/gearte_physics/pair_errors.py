"""The geometric error e_j of each tooth pair along the line of action, and its table for the integrator.

The manufacturing and mounting errors of :mod:`gearte_physics.manufacturing` act on the mesh as a
geometric transmission-error excitation: :func:`pair_error_m` is the error ``e_j`` (m) of tooth pair
j; :class:`ErrorTable` tabulates it over the hunting period as cubic polynomials in the pinion angle;
:func:`excitation_table` builds that table from the GearPair FMU's parameters ``accuracy_grade``,
``pinion_specimen``, ``gear_specimen``, ``mounting`` (docs/fmu.md). See ``docs/physics.md``,
"Manufacturing errors (ISO 1328-1)".

Conventions
-----------
* Pinion drives. Teeth of both gears are numbered in the order they enter the mesh. The mesh cycle
  index is ``c = floor(theta_p / P)`` with ``P = 2 pi / Z1`` and ``theta_p`` the pinion body angle
  (rad, positive in its driving direction, 0 = the pair of pinion tooth 0 and gear tooth 0 enters
  contact). The pair that enters contact in cycle ``k`` is pinion tooth ``k mod Z1`` with gear tooth
  ``k mod Z2``; call ``k`` the pair's *cycle*.
* Slots (as in :class:`gearte_physics.stiffness.MeshStiffness` and ``dynamics.py``): during cycle ``c``
  slot 0 is the pair of cycle ``k = c`` (entered at ``cP``), slot 1 the pair of cycle ``k = c - 1``,
  engaged while ``theta_p - cP < double_contact_rad``. A pair's contact point is at
  ``s = loa_start_m + Rb1 (theta_p - kP)`` from T1 along the line of action (:func:`engaged_pairs`).
* Sign: every deviation is plus material on the loaded flank (:mod:`gearte_physics.manufacturing`).
  ``e_j > 0`` is excess material: the flanks of pair j interfere by ``e_j``, its deflection is
  ``delta_j = DTE + e_j`` and it comes into contact earlier and carries more; a pair with
  ``DTE + e_j < 0`` carries nothing. The same sign as the dynamics' runout term and its broken-tooth
  gap (``e = -g``), which add to ``e_j``.
* Rigid teeth: the pair with the largest ``e_j`` carries the load and the transmission error
  (``TE > 0`` = output lags, docs/physics.md §6) is ``TE = -max_j e_j`` (:func:`rigid_transmission_error_m`).

The excitation of pair j (cycle k, pinion tooth n, gear tooth m, contact point s)::

    e_j = Fr_p[n] + Fr_g[m]                                   residual cumulative pitch (per tooth)
        + fHa_p[n] xi_p + fHa_g[m] xi_g                       profile slope (linear in roll)
        + form_p[n](xi_p) + form_g[m](xi_g)                   profile form (cubic in roll)
        + E_p sin(theta_p + phi_p) + E_g sin(theta_g + phi_g) eccentricity, both shaft rates

with ``xi_p = (s - s_mid) / L`` and ``xi_g = -xi_p`` (``L`` the active path length, ``s_mid`` its
middle; ``xi = +1/2`` at each gear's tip end of the active profile), ``Fr`` the cumulative pitch
with its once-per-rev (eccentric) part removed, ``E, phi`` the vector sum of the gear's tooth-to-bore
eccentricity and its mounting (fit + seat runout) eccentricity
(:func:`gearte_physics.manufacturing.total_eccentricity`).

For the integrator
------------------
Per pair the mesh force becomes ``F_j = k_j(theta_p) (DTE + e_j) + c_j (DTE' + e_j')`` while
``DTE + e_j > 0`` (drive flank), with ``e_j' = de_j/dtheta_p * omega_p`` and
``e_j'' = d2e_j/dtheta_p2 * omega_p^2 + de_j/dtheta_p * alpha_p``. Build once at initialisation
(``excitation_table``, ~20 ms for the rig), then per step either ``table.evaluate(theta_p, cycle)`` or,
cheaper, ``table.cycle_coefficients(c)`` once per mesh cycle and the cubic in plain floats.

Example
-------
>>> import numpy as np
>>> from gearte_physics.presets import get_preset
>>> from gearte_physics.manufacturing import draw_gear_errors, draw_mounting
>>> from gearte_physics.pair_errors import ErrorTable, engaged_pairs, excitation_table, pair_error_m
>>> pair = get_preset("rig").pair
>>> ep = draw_gear_errors(pair.pinion, grade=6, specimen=1, role="pinion")
>>> eg = draw_gear_errors(pair.gear, grade=6, specimen=1, role="gear")
>>> mnt = draw_mounting(0, pair)
>>> table = ErrorTable.build(pair, ep, eg, mnt)
>>> table.n_cycles, table.coef.shape                            # lcm(50, 150) cycles, (cycle, slot, power)
(150, (150, 2, 4))
>>> th = np.array([0.0, 0.01, 1.3])
>>> e, de, d2e = table.evaluate(th)                              # m, m/rad, m/rad^2; shape (3, 2)
>>> cyc, s, on = engaged_pairs(pair, th)
>>> direct = pair_error_m(pair, ep, eg, mnt, th[:, None], th[:, None] * 50 / 150, cyc, s)
>>> bool(np.abs(e[on] - direct[on]).max() < 1e-11)
True
>>> same = excitation_table(pair, accuracy_grade=6, pinion_specimen=1, gear_specimen=1, mounting=0)
>>> bool(np.array_equal(same.coef, table.coef)), excitation_table(pair, 0, 1, 1, 0) is None
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import GearPair
from .iso1328 import GRADE_RANGE, _check_grade
from .manufacturing import (GearErrors, MountingErrors, _check_number, draw_gear_errors, draw_mounting,
                            total_eccentricity)

__all__ = ["engaged_pairs", "pair_error_m", "ErrorTable", "excitation_table", "rigid_transmission_error_m"]


def engaged_pairs(pair: GearPair, theta_p_rad):
    """The two slots' pairs at pinion angles ``theta_p_rad`` (any shape S).

    Returns
    -------
    cycle : (S + (2,)) int ndarray
        The pair's cycle k (slot 0: ``c``, slot 1: ``c - 1``, ``c = floor(theta_p / P)``).
    loa_position_m : (S + (2,)) ndarray
        Contact point s from T1, ``loa_start_m + Rb1 (theta_p - kP)``.
    engaged : (S + (2,)) bool ndarray
        Slot 0 always; slot 1 while ``theta_p - cP < double_contact_rad`` (geometric contact).
    """
    th = np.asarray(theta_p_rad, dtype=float)
    P = pair.mesh_period_rad
    c = _cycle_of(th, P)
    u = th - c * P
    cycle = np.stack([c, c - 1], axis=-1)
    rb1 = pair.pinion.base_radius_m
    s = np.stack([pair.loa_start_m + rb1 * u, pair.loa_start_m + rb1 * (u + P)], axis=-1)
    engaged = np.stack([np.ones_like(u, dtype=bool), u < pair.double_contact_rad], axis=-1)
    return cycle, s, engaged


_CYCLE_SNAP = 1e-12   # an angle within this fraction of a period below a cycle start counts as in the new cycle


def _cycle_of(theta_p, P: float) -> np.ndarray:
    """Mesh cycle ``floor(theta_p / P)``, with angles a round-off below a cycle start (e.g. ``k * P/N``
    for ``k = n N``) counted in the new cycle, as the stiffness core's integer indexing does."""
    return np.floor(np.asarray(theta_p, dtype=float) / P + _CYCLE_SNAP).astype(np.int64)


def _check_teeth(errors: GearErrors | None, teeth: int, name: str) -> None:
    if errors is not None and errors.teeth != teeth:
        raise ValueError(f"{name}.teeth must equal the pair's ({teeth}), got {errors.teeth}")


def _roll_xi(pair: GearPair, s):
    s_mid = 0.5 * (pair.loa_start_m + pair.loa_end_m)
    return (np.asarray(s, dtype=float) - s_mid) / pair.active_length_m


def pair_error_m(pair: GearPair, errors_p: GearErrors | None, errors_g: GearErrors | None,
                 mounting: MountingErrors | None, theta_p_rad, theta_g_rad, cycle, loa_position_m, *,
                 include_eccentricity: tuple[bool, bool] = (True, True)):
    """Geometric error e_j (m, along the line of action, plus material) of tooth pairs (vectorised).

    Parameters
    ----------
    pair : GearPair
    errors_p, errors_g : GearErrors or None
        The pinion's and the gear's deviations (None = perfect).
    mounting : MountingErrors or None
    theta_p_rad, theta_g_rad : array_like
        Pinion and gear body angles (rad, each positive in its own direction; nominally
        ``theta_g = theta_p Z1/Z2``); they set the eccentricity terms.
    cycle : array_like of int
        The pair's cycle k: pinion tooth ``k mod Z1``, gear tooth ``k mod Z2`` (:func:`engaged_pairs`).
    loa_position_m : array_like
        The pair's contact point s from T1 (m). Outside the active path the profile terms are the
        polynomials extrapolated.
    include_eccentricity : (bool, bool)
        Include the (pinion, gear) total eccentricity term (default both).

    Returns
    -------
    ndarray
        e_j (m), broadcast over the inputs. ``e_j > 0``: the pair interferes by e_j (deflection
        ``DTE + e_j``), carries load when ``DTE + e_j > 0``.
    """
    z1, z2 = pair.pinion.teeth, pair.gear.teeth
    _check_teeth(errors_p, z1, "errors_p")
    _check_teeth(errors_g, z2, "errors_g")
    k = np.asarray(cycle, dtype=np.int64)
    xi_p = _roll_xi(pair, loa_position_m)
    th_p = np.asarray(theta_p_rad, dtype=float)
    th_g = np.asarray(theta_g_rad, dtype=float)
    e = np.zeros(np.broadcast_shapes(k.shape, xi_p.shape, th_p.shape, th_g.shape))
    for errors, tooth, xi in ((errors_p, k % z1, xi_p), (errors_g, k % z2, -xi_p)):
        if errors is None or errors.is_perfect:
            continue
        co = errors.profile_form_coef_m[tooth]
        form = co[..., 0] + xi * (co[..., 1] + xi * (co[..., 2] + xi * co[..., 3]))
        e = e + errors.pitch_residual_m[tooth] + errors.profile_slope_m[tooth] * xi + form
    for idx, errors, th in ((0, errors_p, th_p), (1, errors_g, th_g)):
        if not include_eccentricity[idx]:
            continue
        a, ph = total_eccentricity(errors, mounting, idx)
        if a > 0.0:
            e = e + a * np.sin(th + ph)
    return e


#: Chebyshev nodes (fractions of the mesh period) of the cubic interpolation in :class:`ErrorTable`
#: (libm's cosine through ``math``, as the native build's pair_errors.c)
_CHEB_NODES = np.array([0.5 * (1.0 - math.cos((2 * n + 1) * math.pi / 8)) for n in range(4)])


def _vandermonde_inverse(u) -> list[list[float]]:
    """The inverse of the 4 x 4 Vandermonde matrix ``V[n][i] = u[n]^i`` (powers as products: 1, u, u u,
    u u u) by Gauss-Jordan elimination with partial pivoting in plain floats: the operations of the
    native build's pair_errors.c in the same order, so that both builds' error tables are the same to
    the bit (``numpy.linalg.inv``'s LAPACK agrees to rounding, ~1e-13 relative, in an order of its own)."""
    a = []
    for n in range(4):
        x = float(u[n])
        a.append([1.0, x, x * x, x * x * x] + [1.0 if j == n else 0.0 for j in range(4)])
    for i in range(4):
        piv = i
        for r in range(i + 1, 4):
            if abs(a[r][i]) > abs(a[piv][i]):
                piv = r
        if piv != i:
            a[i], a[piv] = a[piv], a[i]
        for r in range(4):
            if r == i:
                continue
            f = a[r][i] / a[i][i]
            row_r, row_i = a[r], a[i]
            for j in range(i, 8):
                row_r[j] -= f * row_i[j]
    return [[a[i][4 + j] / a[i][i] for j in range(4)] for i in range(4)]


@dataclass(frozen=True, eq=False)
class ErrorTable:
    """e_j of both slots over the hunting period as cubics in the local pinion angle (for the integrator).

    In mesh cycle ``c`` (``u = theta_p - cP`` in ``[0, P)``), slot ``j`` (0: the pair of cycle c,
    1: the pair of cycle c-1, engaged while ``u < double_contact_rad``)::

        e_j = sum_{i=0..3} coef[c mod n_cycles, j, i] u^i                    (m)

    The coefficients interpolate :func:`pair_error_m` at four Chebyshev nodes of each cycle: exact for
    the pitch and profile terms (constant, linear and cubic in u), and for an eccentricity E at shaft
    rate r (r = 1 pinion, Z1/Z2 gear) within ``E (r P)^4 / 3072`` (8e-13 m for the rig at E = 10 um;
    4e-11 m for table2). The gear's eccentricity is tabulated at the nominal gear angle
    ``theta_p Z1/Z2``; the true body angle differs by TE/Rb2, which changes its term by up to
    ``E_g |TE| / Rb2`` (0.7 nm for E_g = 10 um and TE = 5 um on the rig). An integrator that wants it
    at the true gear angle builds the table with ``include_gear_eccentricity=False`` and adds
    ``E_g sin(theta_g + phi_g)`` itself from :attr:`eccentricity_gear`. The table repeats with period
    ``n_cycles P`` (``n_cycles = lcm(Z1, Z2)``, the hunting period: a whole number of revolutions of
    both gears).

    Attributes
    ----------
    mesh_period_rad : float
    double_contact_rad : float
    n_cycles : int
    coef : (n_cycles, 2, 4) ndarray, read-only
    eccentricity_pinion, eccentricity_gear : (float, float)
        Total once-per-rev flank displacement (amplitude m, phase rad) of each gear along the line of
        action: ``E sin(theta + phi)`` at its body angle (tooth-to-bore + fit + seat).
    gear_eccentricity_in_table : bool
        Whether ``coef`` includes the gear's eccentricity term (the pinion's is always included).
    """

    mesh_period_rad: float
    double_contact_rad: float
    n_cycles: int
    coef: np.ndarray
    eccentricity_pinion: tuple[float, float] = (0.0, 0.0)
    eccentricity_gear: tuple[float, float] = (0.0, 0.0)
    gear_eccentricity_in_table: bool = True

    @classmethod
    def build(cls, pair: GearPair, errors_p: GearErrors | None, errors_g: GearErrors | None,
              mounting: MountingErrors | None, *, include_gear_eccentricity: bool = True) -> "ErrorTable":
        """Tabulate :func:`pair_error_m` for ``pair`` (same arguments) over one hunting period.

        ``include_gear_eccentricity=False`` leaves the gear's eccentricity out of ``coef`` (see the
        class docstring); it is still reported in ``eccentricity_gear``.
        """
        z1, z2 = pair.pinion.teeth, pair.gear.teeth
        _check_teeth(errors_p, z1, "errors_p")
        _check_teeth(errors_g, z2, "errors_g")
        H = math.lcm(z1, z2)
        P = pair.mesh_period_rad
        u = _CHEB_NODES * P                                                # (4,) nodes in the cycle
        c = np.arange(H)
        theta = c[:, None] * P + u[None, :]                                # (H, 4)
        cycle = np.stack([c, c - 1], axis=1)[:, :, None]                   # (H, 2, 1)
        slot_offset = P * np.array([0.0, 1.0])[None, :, None]
        s = pair.loa_start_m + pair.pinion.base_radius_m * (u[None, None, :] + slot_offset)
        th = theta[:, None, :]
        f = pair_error_m(pair, errors_p, errors_g, mounting, th, th * (z1 / z2), cycle, s,
                         include_eccentricity=(True, bool(include_gear_eccentricity)))   # (H, 2, 4)
        inv = _vandermonde_inverse(u)                                      # (power, node)
        # coef = f @ inv.T with the sums over the nodes in index order (as pair_errors.c)
        coef = np.stack([((f[..., 0] * inv[i][0] + f[..., 1] * inv[i][1]) + f[..., 2] * inv[i][2])
                         + f[..., 3] * inv[i][3] for i in range(4)], axis=-1)
        coef.setflags(write=False)
        return cls(mesh_period_rad=P, double_contact_rad=pair.double_contact_rad, n_cycles=H, coef=coef,
                   eccentricity_pinion=total_eccentricity(errors_p, mounting, 0),
                   eccentricity_gear=total_eccentricity(errors_g, mounting, 1),
                   gear_eccentricity_in_table=bool(include_gear_eccentricity))

    @property
    def is_zero(self) -> bool:
        return not np.any(self.coef)

    def cycle_coefficients(self, cycle: int) -> np.ndarray:
        """The (2, 4) coefficients of mesh cycle ``cycle`` (any integer; taken mod ``n_cycles``).

        For a per-step scalar path: fetch once per mesh cycle, then ``e = a0 + u (a1 + u (a2 + u a3))``
        with ``u = theta_p - cycle P`` in plain floats.
        """
        return self.coef[int(cycle) % self.n_cycles]

    def evaluate(self, theta_p_rad, cycle=None):
        """``(e, de/dtheta_p, d2e/dtheta_p2)`` of both slots at pinion angles (shape S -> S + (2,)).

        Units m, m/rad, m/rad^2. Slot 1 is evaluated everywhere; it is a contact only while
        ``theta_p - cP < double_contact_rad`` (use :func:`engaged_pairs` or the stiffness slots).

        Parameters
        ----------
        theta_p_rad : array_like
            Pinion body angle (rad).
        cycle : array_like of int, optional
            The mesh cycle c to use (an integrator that has located the pair entry knows it; the
            polynomial is then evaluated at ``u = theta_p - cP``, also a little outside [0, P)).
            Default ``floor(theta_p / P)`` (with a 1e-12 P snap at cycle starts).
        """
        th = np.asarray(theta_p_rad, dtype=float)
        P = self.mesh_period_rad
        c = _cycle_of(th, P) if cycle is None else np.asarray(cycle, dtype=np.int64)
        u = (th - c * P)[..., None]
        co = self.coef[c % self.n_cycles]                                 # S + (2, 4)
        a0, a1, a2, a3 = (co[..., i] for i in range(4))
        e = a0 + u * (a1 + u * (a2 + u * a3))
        de = a1 + u * (2.0 * a2 + 3.0 * a3 * u)
        d2e = 2.0 * a2 + 6.0 * a3 * u
        return e, de, d2e


def excitation_table(pair: GearPair, accuracy_grade: int, pinion_specimen: int, gear_specimen: int,
                     mounting: int, *, include_gear_eccentricity: bool = True) -> ErrorTable | None:
    """The ErrorTable of the GearPair FMU's parameters (docs/fmu.md), or None for perfect geometry.

    ``accuracy_grade = 0`` is perfect geometry, today's behaviour: no manufacturing AND no mounting
    errors (None is returned; the integrator then carries no excitation). Otherwise the pinion
    ``pinion_specimen`` and the gear ``gear_specimen`` at that grade, assembled as ``mounting``
    (``include_gear_eccentricity``: see :class:`ErrorTable`).
    """
    grade = _check_grade(accuracy_grade, 0, GRADE_RANGE[1], "0 = perfect geometry, 1..12")
    p_spec = _check_number("pinion_specimen", pinion_specimen)
    g_spec = _check_number("gear_specimen", gear_specimen)
    mnt = _check_number("mounting", mounting)
    if grade == 0:
        return None
    return ErrorTable.build(pair, draw_gear_errors(pair.pinion, grade, p_spec, "pinion"),
                            draw_gear_errors(pair.gear, grade, g_spec, "gear"), draw_mounting(mnt, pair),
                            include_gear_eccentricity=include_gear_eccentricity)


def rigid_transmission_error_m(pair: GearPair, table: ErrorTable, theta_p_rad):
    """Loaded TE (m along the line of action, > 0 = output lags) of rigid teeth: ``-max_j e_j``.

    With rigid teeth the pair with the largest e_j (the one ahead) carries the whole load and pushes
    the gear ahead by e_j; the other engaged pair is out of contact.
    """
    e, _, _ = table.evaluate(theta_p_rad)
    _, _, engaged = engaged_pairs(pair, theta_p_rad)
    return -np.max(np.where(engaged, e, -np.inf), axis=-1)
