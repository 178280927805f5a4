"""The compiled step kernel (gearte_physics.kernel) against the Python path it follows.

The kernel performs the same floating-point operations in the same order as the Python fast path,
except the matrix-vector products, whose order of summation differs from numpy's BLAS: one step
from the same state differs by a few ulps of the largest term. Two comparisons, per case, over
2000 steps of every state component (``get_state``: mechanical, shaft, observer and excitation
states, segment, configuration, clock, excitation polynomials, lags) and every output:

- *synchronised*: before each step the kernel simulator is set to the Python simulator's state, so
  the difference is one step's. Where no contact event is located in the step it stays below 1e-12
  of the component's scale; where one is, the event time is located to 1e-13 s (stepping._locate), and
  which point of that bracket the iteration ends on depends on the last ulp of the state: the
  Python path started a few ulps away moves by as much. So the bound is
  ``|kernel - python| <= 1e-12 scale + 10 |python(ulps off) - python|`` (maxima over the run and
  over four patterns of 1-2 ulp offsets of the state: the round-off sensitivity of the Python path).
  Where the kernel's careful path and the Python's land on different points of that bracket (each
  within 1e-13 s of the root: ``stepping._EVENT_TOL_S``, ``_NEWTON_TOL_S``), the rows differ by up to
  their rate of change times twice that tolerance, so the bound has that term too: ``+ 2e-13 s
  |row change over the step| / h`` (the maximum over the run). A tip relief's excitation state moves
  fast enough (E2 ~160 /s at a separation of the long relief at 10 N·m) for this to be the largest
  term there.
- *free-running* (the non-chaotic cases): the same bound on the two trajectories, with the Python
  path's round-off sensitivity measured twice: runs started 1-2 ulps away (one perturbation), and runs
  nudged by 1-2 ulps at every step (``_ulps_off`` before each step, the pattern cycling). The kernel's
  other order of summation perturbs every step, not only the first: where the regime lets per-step
  perturbations add up instead of decaying (reverse rotation rattling between free flight and the back
  flank, where TE drifts freely between impacts) only the nudged runs show how far such a trajectory
  moves (the kernel stays within ~3 times their spread there, and ~20 times the started-away runs').

A wrong term in the kernel (a missed refresh, a sign, a table index) shows up far above both
(a 1e-9 relative change of one excitation coefficient is ~1e3 times the bound in the smooth cases).

Stiff bearings (``STIFF_BEARING``: k_bearing up to the FMU's 1e11 N/m, light masses) make the tables'
quantum too long for Taylor series (``taylor_ok`` false: q omega_max >= 0.5, up to 16 with 1 g masses),
so the careful path takes exact exponentials (expm.c, the operations of exact_step.expm_batch) at the
segment boundaries and for the remainders with |r| omega_max > 1, and re-propagates a backward Newton
correction forward. The same bound holds there: the C exponential does numpy's operations in numpy's
order except the matrix products' summation (numpy's BLAS), so it differs from numpy's by rounding
only: (14 + n) eps |E| after Horner (|Y| / k <= 1/4 does not amplify it), at most doubled by each of
its few squarings (the scaled |r A| are below ~2^6 here) - relative 1e-13 at worst, below the 1e-12 of
the component's scale that the bound allows beside the ulp sensitivity (tests/test_native_exact_step.py
derives the same bound and checks it). A wrong exponential (another node, r's sign, a missing scaling)
moves the state by the stiff modes' whole amplitude, orders of magnitude above it.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gearte_physics import kernel
from gearte_physics.dynamics import GearPairParameters, GearPairSimulator
from gearte_physics.exact_step import TABLE_CACHE
from gearte_physics.stepping import _EVENT_TOL_S, _NEWTON_TOL_S
from gearte_physics.faults import parse_fault
from gearte_physics.presets import get_preset

ROOT = Path(__file__).resolve().parents[1]
N_STEPS = 2000
needs_kernel = pytest.mark.skipif(kernel.LIB is None, reason=f"kernel unavailable: {kernel.STATUS}")


def params(preset, fault="healthy", **kw):
    p = get_preset(preset)
    return GearPairParameters.from_preset(p, parse_fault(fault, preset=p), **kw)


GRADE = dict(pinion_specimen=1, gear_specimen=2, mounting=3)
# name: (params factory, omega_in rad/s, tau_in N.m, tau_load N.m, step sizes cycled, event-sensitive:
# with manufacturing errors every pair entry and tip-corner contact is a located contact event, so a
# trajectory started one ulp away drifts from event to event; only the step-by-step comparison applies)
CASES = {
    "table2_healthy": (lambda: params("table2"), 62.83, 10.0, 10.0 * 48 / 19, (1e-4,), False),
    "table2_broken_600rpm_10Nm": (lambda: params("table2", "broken"), 62.83, 10.0, 10.0 * 48 / 19, (1e-4,),
                                  False),
    # light load: tip-corner contacts come and go at located events (sensitive to the last ulp)
    "rig_grade6_60rpm_0.3Nm": (lambda: params("rig", accuracy_grade=6, **GRADE), 6.283, 0.3, 0.9, (1e-4,),
                               True),
    "rig_grade7_0.3Nm_contact_loss": (lambda: params("rig", accuracy_grade=7, **GRADE), 62.83, 0.3, 0.9,
                                      (1e-4,), True),
    "rig_housing_observer": (lambda: params("rig", observer="housing"), 62.83, 10.0, 30.0, (1e-4,), False),
    # everything on: couplings (shaft compliance), ISO backlash, grade-6 errors, friction
    "rig_all_on_600rpm_10Nm": (lambda: params("rig", mu=0.05, accuracy_grade=6, **GRADE), 62.83, 10.0, 29.9,
                               (1e-4,), True),
    # the rig with every part: grade-7 gears and the housing chain (a state of 37: the
    # careful path's Taylor remainders are series of the interpolated A, not node stacks)
    "rig_grade7_housing_all_on": (lambda: params("rig", mu=0.05, accuracy_grade=7, observer="housing", **GRADE),
                                  62.83, 10.0, 29.9, (1e-4,), True),
    "rig_mu0.05_negative_speed": (lambda: params("rig", mu=0.05), -31.4, -5.0, -15.0, (1e-4,), False),
    "table2_shaft_compliance": (lambda: params("table2", k_shaft_in_Nm_per_rad=2e3, k_shaft_out_Nm_per_rad=5e3,
                                                         inertia_shaft_in_kgm2=1e-3, inertia_shaft_out_kgm2=3e-3),
                                62.83, 10.0, 10.0 * 48 / 19, (1e-4,), False),
    # 3.7e-4 s as the FMU splits it (three nominal steps and one of 7e-5 s), and h = 2.5e-5 s
    "rig_grade6_step_3.7e-4": (lambda: params("rig", accuracy_grade=6, **GRADE), 62.83, 10.0, 30.0,
                               (1e-4, 1e-4, 1e-4, 7e-5), True),
    "table2_step_2.5e-5": (lambda: params("table2", "crack:50"), 62.83, 10.0, 10.0 * 48 / 19, (2.5e-5,), False),
    # tip relief: long linear at the rig's 10 N·m; short parabolic with grade-6 errors (relieved tip
    # corners); at 0.3 N·m the relief opens more than the teeth deflect (contact changes located); the
    # broken tooth with unequal reliefs (the gap's branches offset, its kink moved)
    "rig_tip_relief_long_10Nm": (lambda: params("rig", tip_relief_pinion_m=1e-6, tip_relief_gear_m=0.7e-6),
                                 62.83, 10.0 / 3, 10.0, (1e-4,), False),
    "rig_tip_relief_short_parabolic_grade6": (
        lambda: params("rig", accuracy_grade=6, tip_relief_pinion_m=2e-6, tip_relief_gear_m=2e-6,
                       tip_relief_length_pinion_m=1.2e-3, tip_relief_length_gear_m=1.2e-3,
                       tip_relief_shape="parabolic", **GRADE), 62.83, 10.0 / 3, 10.0, (1e-4,), True),
    "rig_tip_relief_0.3Nm": (lambda: params("rig", tip_relief_pinion_m=1e-6, tip_relief_gear_m=1e-6),
                             62.83, 0.1, 0.3, (1e-4,), True),
    "table2_broken_tip_relief": (lambda: params("table2", "broken", tip_relief_pinion_m=1.5e-6,
                                                tip_relief_gear_m=0.5e-6), 62.83, 10.0, 10.0 * 48 / 19, (1e-4,), False),
    # the broken tooth's gap segments (the kernel runs them: gap excitation per substep, level 3) on
    # the rig at the three loads (tau_load 0.3, 10, 30 N·m, the pinion a third), with grade-7 specimens
    # (corner contacts next to the gap) and without; 2000 steps = two passes over the broken tooth
    **{f"rig_broken_{tl:g}Nm": (lambda: params("rig", "broken"), 62.83, tl / 3, tl, (1e-4,), tl < 1.0)
       for tl in (0.3, 10.0, 30.0)},
    **{f"rig_broken_grade7_{tl:g}Nm": (lambda: params("rig", "broken", accuracy_grade=7, **GRADE), 62.83, tl / 3,
                                       tl, (1e-4,), True) for tl in (0.3, 10.0, 30.0)},
    # reverse rotation without friction (direction +1 tables) and with it (direction -1), on the drive
    # flank (torques as forward: the pair decelerates nothing, the flank carries) and over the gap
    "rig_reverse_drive_flank_mu0": (lambda: params("rig"), -31.4, 10.0, 30.0, (1e-4,), False),
    "rig_reverse_drive_flank_mu0.05": (lambda: params("rig", mu=0.05), -31.4, 10.0, 30.0, (1e-4,), False),
    "rig_mu0_negative_speed": (lambda: params("rig"), -31.4, -5.0, -15.0, (1e-4,), False),
    "rig_broken_reverse_mu0.05_10Nm": (lambda: params("rig", "broken", mu=0.05), -62.83, 10.0 / 3, 10.0, (1e-4,),
                                       False),
}
#: stiff bearings the FMU accepts (k_bearing <= 1e11 N/m, masses >= 1 g, no overdamped mode): tables
#: without taylor_ok, whose careful path takes exact exponentials (module docstring)
STIFF_BEARING = {
    "rig_bearing_1e11": (lambda: params("rig", bearing_stiffness_N_per_m=1e11), 62.83, 10.0 / 3, 10.0, (1e-4,),
                         False),
    "table2_bearing_1e10_light_masses": (lambda: params("table2", bearing_stiffness_N_per_m=1e10, mass_pinion_kg=0.01,
                                                        mass_gear_kg=0.1), 62.83, 10.0, 10.0 * 48 / 19, (1e-4,), False),
    # 1 g masses: q omega_max = 16, every remainder longer than q / 16 an exact exponential; reverse over the gap
    "rig_bearing_1e11_1g_broken_reverse": (lambda: params("rig", "broken", bearing_stiffness_N_per_m=1e11,
                                                          mass_pinion_kg=1e-3, mass_gear_kg=1e-3),
                                           -62.83, 10.0 / 3, 10.0, (1e-4,), False),
    "rig_bearing_1e11_grade7_crack": (lambda: params("rig", "crack:50", bearing_stiffness_N_per_m=1e11, accuracy_grade=7,
                                                     **GRADE), 62.83, 10.0 / 3, 10.0, (1e-4,), True),
    # the two-way housing chain (37 states) on the stiff bearings, reverse over the broken tooth
    "rig_bearing_1e11_housing_broken_reverse": (lambda: params("rig", "broken", bearing_stiffness_N_per_m=1e11,
                                                               observer="housing"), -62.83, 10.0 / 3, 10.0, (1e-4,),
                                                False),
}
CASES.update(STIFF_BEARING)
#: the cases whose steps the kernel must run wholly by itself (no hand-back to Python)
NO_HANDBACK = [c for c in CASES if c.startswith(("rig_broken", "rig_reverse", "table2_broken"))
               or "negative_speed" in c or c in STIFF_BEARING]


def _row(sim):
    return np.concatenate([sim.get_state(), np.asarray(sim.output_values(), dtype=float)])


def _ulps_off(state, n, pattern):
    """``state`` with every non-zero state component moved by ulps: pattern 0 one up, 1 one down,
    2 alternating, 3 two up."""
    s = state.copy()
    for j in range(n):
        v = s[j]
        if not v:
            continue
        up = pattern in (0, 3) or (pattern == 2 and j % 2 == 0)
        v = np.nextafter(v, np.inf if up else -np.inf)
        if pattern == 3:
            v = np.nextafter(v, np.inf)
        s[j] = v
    return s


PATTERNS = range(4)


def _start(make, om, ti, tl, use_kernel):
    sim = GearPairSimulator(make(), use_kernel=use_kernel)
    sim.initialise(om, ti, tl)
    return sim


def _bound_holds(D, E, scale, L=0.0):
    b = 1e-12 * scale + 10.0 * E + L
    return np.all(D <= b), np.max(D / (b + 1e-300))


@needs_kernel
@pytest.mark.parametrize("case", sorted(CASES))
def test_kernel_equals_python_step_by_step(case):
    _step_by_step(case, careful=True)


@needs_kernel
@pytest.mark.parametrize("case", ["rig_broken_10Nm", "rig_broken_grade7_0.3Nm", "rig_reverse_drive_flank_mu0.05"])
def test_fast_path_kernel_equals_python_step_by_step(case):
    """GEARTE_KERNEL=fast (the careful path handed back to Python, S_USE_CAREFUL = 0): over the gap
    and in reverse rotation the kernel and Python share each step's substeps, within the same bound."""
    _step_by_step(case, careful=False)


def _step_by_step(case, careful):
    """Python's step and the kernel's from the same state at every step (the kernel set to Python's
    state first), over N_STEPS steps: the largest difference D of each output row must lie within
    1e-12 of the row's scale, plus 10 E (E: how far Python's own step moves when its start state is
    nudged by an ulp or two, the four PATTERNS), plus L (two valid event locations apart). E only
    widens the bound, so it is computed (four more Python runs) only where the bound without it fails."""
    D, scale, L, handed_back = _step_by_step_run(case, careful, with_offsets=False)
    ok, _ = _bound_holds(D, 0.0, scale, L)
    E = 0.0
    if not ok:
        D, scale, L, handed_back, E = _step_by_step_run(case, careful, with_offsets=True)
    ok, worst = _bound_holds(D, E, scale, L)
    assert ok, f"{case}: kernel differs from Python by {worst:.3g} x the bound (column {np.argmax(D / (1e-12 * scale + 10 * E + L + 1e-300))})"
    _, om, _, _, _, _ = CASES[case]
    if om > 0:     # the kernel did run (reverse rotation: the fast path never applies, in Python neither)
        assert handed_back < N_STEPS
    if case in NO_HANDBACK and careful:     # ... and ran every step by itself
        assert handed_back == 0


def _step_by_step_run(case, careful, with_offsets):
    make, om, ti, tl, hs, _chaotic = CASES[case]
    py = _start(make, om, ti, tl, False)
    ker = _start(make, om, ti, tl, True)
    ker._kcareful = careful
    offs = [_start(make, om, ti, tl, False) for _ in PATTERNS] if with_offsets else []
    assert ker.kernel_in_use and not py.kernel_in_use
    n = py._n
    D = E = scale = None
    L = 0.0
    handed_back = 0
    for i in range(N_STEPS):
        h = hs[i % len(hs)]
        s = py.get_state()
        ker.set_state(s)
        p0 = _row(py)
        py.step(ti, tl, h)
        ker.step(ti, tl, h)
        handed_back += ker._kdirty
        p, k = _row(py), _row(ker)
        d = np.abs(k - p)
        # both careful paths locate a contact event or a crossing to within _EVENT_TOL_S of its root
        # (stepping._EVENT_TOL_S, _NEWTON_TOL_S), so two valid locations are up to twice that apart,
        # and each row moves by at most its rate over the step times that
        L = np.maximum(L, 2.0 * max(_EVENT_TOL_S, _NEWTON_TOL_S) * np.abs(p - p0) / h)
        for pattern, off in zip(PATTERNS, offs):
            off.set_state(_ulps_off(s, n, pattern))
            off.step(ti, tl, h)
            e = np.abs(_row(off) - p)
            E = e if E is None else np.maximum(E, e)
        D = d if D is None else np.maximum(D, d)
        scale = np.abs(p) if scale is None else np.maximum(scale, np.abs(p))
    return (D, scale, L, handed_back, E) if with_offsets else (D, scale, L, handed_back)


@needs_kernel
@pytest.mark.parametrize("case", sorted(c for c in CASES if not CASES[c][5]))
def test_kernel_equals_python_free_running(case):
    """Python and the kernel each free-running from the same start over N_STEPS: the largest difference
    of each output row within 1e-12 of its scale plus 10 E, E the spread of Python's own runs from
    start states nudged by an ulp or two (four PATTERNS, and two runs nudged at every step); E only
    widens the bound, so those six runs are made only where the bound without it fails."""
    P, K = _free_runs(case, nudged=False)
    ok, worst = _bound_holds(np.abs(K - P).max(axis=0), 0.0, np.abs(P).max(axis=0))
    if not ok:
        P, K, E = _free_runs(case, nudged=True)
        ok, worst = _bound_holds(np.abs(K - P).max(axis=0), E, np.abs(P).max(axis=0))
    assert ok, f"{case}: kernel trajectory differs from Python's by {worst:.3g} x the bound"


def _free_runs(case, nudged):
    make, om, ti, tl, hs, _chaotic = CASES[case]
    py = _start(make, om, ti, tl, False)
    ker = _start(make, om, ti, tl, True)
    offs = [_start(make, om, ti, tl, False) for _ in PATTERNS] if nudged else []
    for pattern, off in zip(PATTERNS, offs):
        off.set_state(_ulps_off(off.get_state(), off._n, pattern))
    walks = [_start(make, om, ti, tl, False) for _ in range(2)] if nudged else []    # nudged at every step
    sims = [py, ker] + offs + walks
    rows = {id(s): [] for s in sims}
    for i in range(N_STEPS):
        h = hs[i % len(hs)]
        for q, w in enumerate(walks):
            w.set_state(_ulps_off(w.get_state(), w._n, (i + q) % len(PATTERNS)))
        for s in sims:
            s.step(ti, tl, h)
            rows[id(s)].append(_row(s))
    P, K = (np.array(rows[id(s)]) for s in (py, ker))
    if not nudged:
        return P, K
    E = np.max([np.abs(np.array(rows[id(s)]) - P).max(axis=0) for s in offs + walks], axis=0)
    return P, K, E


def _count_codes(sim):
    """Wrap the simulator's gk_step so that it counts the kernel's return codes (an instrumented loop:
    the product code is not touched)."""
    codes = {}
    raw = sim._kstep

    def counting(p):
        rc = raw(p)
        codes[rc] = codes.get(rc, 0) + 1
        return rc

    sim._kstep = counting
    return codes


@needs_kernel
@pytest.mark.parametrize("case", NO_HANDBACK)
def test_kernel_runs_every_step_itself(case):
    """Over a broken tooth's gap segments and in reverse rotation (with friction: direction -1 tables)
    the kernel runs every step by itself: gk_step returns only DONE (and TABLES, where the caller
    builds tables the careful path meets first and the kernel retries), never PYTHON, PYREST, RETRY or
    CAREFUL, and the path the case is there for is really taken (gap segments met, omega < 0)."""
    make, om, ti, tl, hs, _chaotic = CASES[case]
    sim = _start(make, om, ti, tl, True)
    codes = _count_codes(sim)
    gap_steps = reverse_steps = 0
    for i in range(N_STEPS):
        sim.step(ti, tl, hs[i % len(hs)])
        gap_steps += sim.model.seg_gap[sim._g] != 0
        reverse_steps += sim._z[11] < 0.0
    assert set(codes) <= {kernel.DONE, kernel.TABLES}, codes
    assert codes[kernel.DONE] == N_STEPS
    if "broken" in case:
        assert gap_steps > 0
    if om < 0:
        assert reverse_steps == N_STEPS


@pytest.mark.parametrize("case", sorted(STIFF_BEARING))
def test_stiff_bearing_cases_are_too_stiff_for_taylor_series(case):
    """The stiff-bearing cases are what they are there for: every configuration's tables the run meets
    lack taylor_ok (q omega_max >= 0.5) and carry no stiff mode (the kernel runs them: no GK_CAREFUL);
    with 1 g masses q omega_max > 1, so the exact exponential replaces every remainder's series."""
    make, om, ti, tl, hs, _chaotic = CASES[case]
    sim = _start(make, om, ti, tl, False)
    for _ in range(200):
        sim.step(ti, tl, hs[0])
    met = [t for key, t in list(TABLE_CACHE._alive.items()) if key[0] == sim.model._tables_digest]
    assert met and all(not t.taylor_ok and t.stiff_S is None for t in met)
    if "1g" in case:
        assert all(t.quantum * t.omega_max > 1.0 for t in met)


def _wrapped_index_state(cells_before):
    """A table2 simulator pair (Python path, kernel) whose state has theta_p ``cells_before`` node
    cells (plus the substep's own advance) before the start of segment 0, written straight into the
    state (set_state refuses it: it is outside its segment by more than 1e-6 rad). No stepping gets
    there (a crossing lands within 1e-13 s of the boundary), but it is where the Python fast path's
    ``i = int(c)`` (clipped above only) gives a negative node index off + i, which numpy reads from
    the end of the table."""
    make = lambda: params("table2")   # noqa: E731
    py, ker = _start(make, 62.83, 10.0, 10.0 * 48 / 19, False), _start(make, 62.83, 10.0, 10.0 * 48 / 19, True)
    for _ in range(5):
        py.step(10.0, 10.0 * 48 / 19, 1e-4)
    s = py.get_state()
    n = py._n
    g0 = int(s[n])
    assert g0 == 0
    ker.set_state(s)
    for sim in (py, ker):
        for g in range(sim.model.n_seg):     # every block built: the wrapped read meets real matrices
            sim._tab.ensure(g)
    start, invdx, _mmax, off, _end = py._tab.seginfo[0]
    assert off == 0
    dc = s[11] * 1e-4 * invdx            # the substep's advance in cells (level 0)
    th = s[n + 1] + start - (cells_before + dc) / invdx
    py._z[5] = th
    ker._z[5] = th
    return py, ker, (th - s[n + 1] - start) * invdx + dc * 0.8333333333333334, py._tab.A.shape[0]


@needs_kernel
def test_kernel_reads_a_negative_table_index_as_python_does():
    """A fast-path node index before the table's start (Python: from its end) is read the same way by
    the kernel instead of being handed back (RETRY); the step agrees with Python's to 1e-12 of each
    component's scale (one step, matrix-vector sums in another order). One that lies before the
    table's start by more than its length fails in Python (IndexError) and the kernel hands it back
    so that Python raises it: the same error, never a read outside the table."""
    py, ker, c_last, n_nodes = _wrapped_index_state(3.0)
    assert c_last <= -1.0            # both CF4 lookups at a negative node index
    codes = _count_codes(ker)
    py.step(10.0, 10.0 * 48 / 19, 1e-4)
    ker.step(10.0, 10.0 * 48 / 19, 1e-4)
    assert set(codes) <= {kernel.DONE, kernel.TABLES}, codes
    p, k = _row(py), _row(ker)
    assert np.all(np.isfinite(p))
    assert np.all(np.abs(k - p) <= 1e-12 * np.abs(p) + 1e-300), np.max(np.abs(k - p) / (np.abs(p) + 1e-300))
    py, ker, _, _ = _wrapped_index_state(n_nodes + 2.0)
    codes = _count_codes(ker)
    for sim in (py, ker):
        with pytest.raises(IndexError):
            sim.step(10.0, 10.0 * 48 / 19, 1e-4)
    assert codes == {kernel.RETRY: 1}


#: contact keys of gk_first_negative_margin / gk_config_after (step_kernel.h) as contact.py spells them
_KEYS = [("r", 0), ("r", 1), ("r", 2), ("r", 3), ("e", 0), ("e", 1), ("e", 2), ("e", 3), ("rb",), ("eb",)]


@needs_kernel
def test_excitation_state_entry_equals_python():
    """gk_excitation_state (slot_excitation + excitation_state, for a C caller's equilibrium start)
    equals MeshModel's bit for bit: scalar arithmetic in the same order, no matrix products. Over the
    broken tooth's gap segments with grade-7 errors and corner contacts, every configuration, angles
    across the revolution, with speed and acceleration."""
    import ctypes

    from gearte_physics.mesh_model import BACK

    sim = _start(lambda: params("rig", "broken", accuracy_grade=7, **GRADE), 62.83, 10.0 / 3, 10.0, True)
    mm = sim.model
    out = (ctypes.c_double * 3)()
    rng = np.random.default_rng(5)
    gap_seen = 0
    for g in range(mm.n_seg):
        for th in np.linspace(mm.seg_start[g], mm.seg_end[g], 4) + 2 * np.pi * 3:
            om, alpha = 62.83 * (1 + 0.1 * rng.standard_normal()), 300.0 * rng.standard_normal()
            thg, omg = th * mm.Rb1 / mm.Rb2 + 1e-6, om * mm.Rb1 / mm.Rb2
            cyc = int(th // mm.P)
            drive, back = mm.slot_excitation(g, cyc, th, om, alpha, thg, omg)
            for cfg in list(range(16)) + [BACK]:
                want = mm.excitation_state(g, cfg, th, om, drive, back)
                kernel.LIB.gk_excitation_state(sim._kmp, g, cyc, cfg, th, om, alpha, thg, omg, out)
                assert tuple(out) == tuple(want), (g, th, cfg, tuple(out), want)
            gap_seen += mm.seg_gap[g] != 0
    assert gap_seen
    kernel.LIB.gk_excitation_state(sim._kmp, mm.n_seg, 0, 3, 0.0, 1.0, 0.0, 0.0, 1.0, out)
    assert all(np.isnan(list(out)))          # a segment out of range: NaN, no read outside the model


@needs_kernel
@pytest.mark.parametrize("case", ["rig_broken_grade7_10Nm", "rig_broken_grade7_0.3Nm", "rig_mu0_negative_speed"])
def test_init_entries_equal_python(case):
    """gk_refresh_excitation, gk_first_negative_margin, gk_config_after and gk_switch_config (the
    pieces of initialise a C caller needs) against Stepper's methods on a Python-path simulator set
    to the same state, at states along a run: the excitation states and polynomials to 1e-12 of their
    scale (the pinion acceleration's row product sums in another order, as in the step), the margin
    keys, configurations, ring and fast-contact flag exactly. Tables not built yet: TABLES, naming the
    configuration and segment, and nothing changed."""
    from gearte_physics.mesh_model import BACK, config_after

    make, om, ti, tl, hs, _ = CASES[case]
    sim = _start(make, om, ti, tl, True)
    py = GearPairSimulator(make(), use_kernel=False)
    lib = kernel.LIB
    S = sim._kS

    def exc_flat(exc):
        return None if exc is None else [v for ex in exc[:4] for v in (ex or (0.0, 0.0, 0.0))] + list(exc[4])

    def close(a, b):
        a, b = np.asarray(a), np.asarray(b)
        return np.all(np.abs(a - b) <= 1e-12 * (np.abs(b).max() + 1e-300))

    def same_state(zk, zp):      # the excitation states to 1e-12 of their scale, the rest untouched
        return close(zk[14:17], zp[14:17]) and np.array_equal(np.delete(zk, [14, 15, 16]),
                                                              np.delete(zp, [14, 15, 16]))

    for c in list(range(16)) + [BACK]:
        for key, name in enumerate(_KEYS):
            assert lib.gk_config_after(c, key) == config_after(c, name)
    checked = tables_asked = 0
    for i in range(400):
        sim.step(ti, tl, hs[0])
        if i % 25:
            continue
        s = sim.get_state()
        g = sim._g
        for fresh in (0, 1):
            sim.set_state(s)
            sim._kpush()
            assert lib.gk_refresh_excitation(sim._ksimp, fresh) == kernel.DONE
            py.set_state(s)
            py._refresh_excitation(py._z, py._tab, book=False, fresh=bool(fresh))
            assert same_state(sim._kz, py._z)
            assert bool(S[kernel.S_EXC_ON]) == (py._exc is not None)
            if py._exc is not None:
                assert close(S[kernel.S_EXC:kernel.S_EXC + 15], exc_flat(py._exc))
                assert [bool(S[kernel.S_EXC_PRES + j]) for j in range(4)] == [x is not None for x in py._exc[:4]]
        sim.set_state(s)
        sim._kpush()
        py.set_state(s)
        for clock in (0.0, 3e-5):
            key = lib.gk_first_negative_margin(sim._ksimp, clock)
            bad = [k for k, v in py._margins(py._z, clock) if v < 0.0]
            assert (_KEYS[key] if key >= 0 else None) == (bad[0] if bad else None)
        for new in (0, 1, 2, 3, BACK):
            sim.set_state(s)
            sim._kpush()
            cfg = int(S[kernel.S_CONFIG])
            rc = lib.gk_switch_config(sim._ksimp, new)
            if rc == kernel.TABLES:
                tables_asked += 1
                assert (S[kernel.S_NEED_CFG], S[kernel.S_NEED_G], S[kernel.S_CONFIG]) == (new, g, cfg)
                sim._get_tables(sim._tab.h, new, sim._tab.direction)     # (built, and entered in the registry)
                rc = lib.gk_switch_config(sim._ksimp, new)
            assert rc == kernel.DONE
            py.set_state(s)
            py._switch_config(py._z, new)
            assert (S[kernel.S_CONFIG], S[kernel.S_RING], bool(S[kernel.S_FAST_CONTACT])) == \
                (py._config, py._ring, py._fast_contact)
            assert same_state(sim._kz, py._z)
            if py._exc is not None:
                assert close(S[kernel.S_EXC:kernel.S_EXC + 15], exc_flat(py._exc))
            checked += 1
        sim.set_state(s)          # the run goes on from its own state
    assert checked >= 50 and tables_asked > 0


@needs_kernel
def test_contact_loss_case_separates_and_recontacts():
    """The grade-7 light-load case exercises what it is there for: separations and re-contacts."""
    make, om, ti, tl, hs, _ = CASES["rig_grade7_0.3Nm_contact_loss"]
    sim = _start(make, om, ti, tl, True)
    contact = []
    for _ in range(N_STEPS):
        sim.step(ti, tl, hs[0])
        contact.append(sim.output_values()[17])
    c = np.array(contact)
    assert np.any(c == 0.0) and np.any(c == 1.0)
    assert np.any((c[:-1] == 0.0) & (c[1:] == 1.0))     # re-contact after a separation


def test_committed_binary_matches_source():
    """The shipped binary is stamped with the SHA-256 of the shipped kernel sources (kernel.STAMPED_SOURCES:
    the step, the exact exponential, the table core, the equilibrium's solve)."""
    import ctypes

    assert kernel.LIBRARY_PATH.is_file(), "the linux x86_64 kernel binary must be committed"
    lib = ctypes.CDLL(str(kernel.LIBRARY_PATH))
    lib.gk_source_sha256.restype = ctypes.c_char_p
    assert lib.gk_source_sha256().decode() == kernel.source_sha256()


def _status_in_child(env_extra, code="from gearte_physics import kernel; print(kernel.LIB is not None); "
                                       "print(kernel.STATUS)"):
    env = dict(os.environ, **env_extra)
    out = subprocess.run([sys.executable, "-W", "always", "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return out.stdout.splitlines(), out.stderr


def test_env_switch_disables_kernel():
    lines, _ = _status_in_child({"GEARTE_KERNEL": "0"})
    assert lines[0] == "False" and "GEARTE_KERNEL=0" in lines[1]
    code = ("from gearte_physics.dynamics import GearPairSimulator, GearPairParameters;"
            "from gearte_physics.presets import get_preset; from gearte_physics.faults import parse_fault;"
            "p = get_preset('table2'); s = GearPairSimulator(GearPairParameters.from_preset(p, parse_fault('healthy')));"
            "print(s.kernel_in_use)")
    lines, _ = _status_in_child({"GEARTE_KERNEL": "0"}, code)
    assert lines == ["False"]


def test_unknown_env_switch_warns_naming_the_allowed_values_and_keeps_the_kernel():
    lines, err = _status_in_child({"GEARTE_KERNEL": "garbage"})
    assert lines[0] == str(kernel.LIB is not None)      # the default, as if unset
    assert "GEARTE_KERNEL='garbage'" in err and "0, off" in err and "fast" in err
    lines, _ = _status_in_child({"GEARTE_KERNEL": "OFF"})
    assert lines[0] == "False" and "GEARTE_KERNEL=OFF" in lines[1]


@pytest.mark.parametrize("edited", ["step_kernel.c", "step_kernel.h", "expm.c", "expm.h", "system_matrices.h",
                                    "exact_step.c", "eigen.h", "linsolve.c", "corner_gap.c"])
def test_stale_or_missing_binary_falls_back(tmp_path, edited):
    """A copy of the package whose C source or header differs from the binary's stamp runs the
    Python path (with one warning); without the binary it runs the Python path too."""
    import shutil

    pkg = tmp_path / "gearte_physics"
    shutil.copytree(Path(kernel.__file__).parent, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    env = {"PYTHONPATH": str(tmp_path)}
    lines, _ = _status_in_child(env)
    assert lines[0] == str(kernel.LIB is not None)     # the untouched copy loads as the package does
    src = pkg / "_kernel" / edited
    src.write_text(src.read_text() + "\n/* edited */\n")
    lines, err = _status_in_child(env)
    assert lines[0] == "False" and "stale" in lines[1] and "stale" in err
    (pkg / "_kernel" / "libgearte_step.so").unlink()
    lines, _ = _status_in_child(env)
    assert lines[0] == "False" and "missing" in lines[1]


def test_stamp_is_header_then_source():
    """The stamp is the SHA-256 of step_kernel.h's bytes followed by step_kernel.c's, then the shared
    exact exponential's expm.h and expm.c, the table core's system_matrices.h, exact_step.h/.c,
    eigen.h/.c, the equilibrium's linsolve.h/.c and the corner gap's corner_gap.h/.c: build.sh's SOURCES, in
    that order."""
    import hashlib

    names = ["step_kernel.h", "step_kernel.c", "expm.h", "expm.c", "system_matrices.h", "exact_step.h",
             "exact_step.c", "eigen.h", "eigen.c", "linsolve.h", "linsolve.c", "corner_gap.h", "corner_gap.c"]
    parts = [kernel.LIBRARY_PATH.parent / f for f in names]
    assert list(kernel.STAMPED_SOURCES) == parts
    assert f'SOURCES="{" ".join(names)}"' in (kernel.LIBRARY_PATH.parent / "build.sh").read_text()
    want = hashlib.sha256(b"".join(p.read_bytes() for p in parts)).hexdigest()
    assert kernel.source_sha256() == want
    assert want != hashlib.sha256(kernel.HEADER_PATH.read_bytes() + kernel.SOURCE_PATH.read_bytes()).hexdigest()


def test_python_path_unchanged_without_kernel():
    """use_kernel=False and track_energy=True run the Python path."""
    make = CASES["table2_healthy"][0]
    assert not GearPairSimulator(make(), use_kernel=False).kernel_in_use
    assert not GearPairSimulator(make(), track_energy=True).kernel_in_use


@needs_kernel
@pytest.mark.parametrize("case", ["rig_all_on_600rpm_10Nm", "table2_broken_600rpm_10Nm",
                                  "rig_grade7_0.3Nm_contact_loss"])
def test_kernel_path_does_not_depend_on_built_tables(case):
    """A simulator on a fresh model (its tables built while it runs: the kernel's careful path asks
    Python for them and retries the substep) and a second one on the same model afterwards (every
    table built) give the identical trajectory, bit for bit."""
    make, om, ti, tl, hs, _ = CASES[case]
    prm = make()
    runs = []
    for _ in range(2):
        sim = GearPairSimulator(prm, use_kernel=True)
        sim.initialise(om, ti, tl)
        rows = []
        for i in range(600):
            sim.step(ti, tl, hs[i % len(hs)])
            rows.append(_row(sim))
        # bit-equal: the C kernel against itself (same binary, same inputs, no threading inside)
        runs.append(np.array(rows))
    assert np.array_equal(runs[0], runs[1])


@needs_kernel
@pytest.mark.parametrize("trial", range(3))
def test_simulators_stepping_in_parallel_threads_equal_sequential_runs(trial):
    """Hosts such as libcosim step FMU instances in parallel threads, and ctypes releases the GIL for
    the kernel call: two simulators on one fresh shared model (its kernel arrays and tables built
    lazily by whichever thread needs them first) created and stepped concurrently must give bit for
    bit what each gives alone. (Without exact_step.BUILD_LOCK this hung or differed in most trials:
    a ModelKernel built twice freed the arrays behind the other thread's address.)"""
    import threading

    prm = params("rig", mu=0.05, accuracy_grade=6, **GRADE)      # fresh tables, built during the run
    loads = (29.9, 30.4)

    def run(tau_load, out, barrier=None):
        sim = GearPairSimulator(prm)
        sim.initialise(62.83, 10.0, tau_load)
        if barrier is not None:
            barrier.wait()
        for _ in range(1500):
            sim.step(10.0, tau_load, 1e-4)
        out.append(np.asarray(sim.get_state()))

    together = [[], []]
    barrier = threading.Barrier(2)
    threads = [threading.Thread(target=run, args=(tl, o, barrier), daemon=True)
               for tl, o in zip(loads, together)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
        assert not t.is_alive(), "a simulator thread hung"
    for tl, got in zip(loads, together):
        alone = []
        run(tl, alone)
        # bit-equal: the C kernel against itself; each simulator owns its state (no shared mutable data)
        assert len(got) == 1 and np.array_equal(got[0], alone[0])


# ---- the kernel's own guard: crafted states handed straight to it (bypassing set_state's checks)
def _good_sim():
    sim = GearPairSimulator(params("table2", "crack:50", points_per_mesh=20), use_kernel=True)
    sim.initialise(62.83, 10.0, 10.0 * 48 / 19)
    for _ in range(20):
        sim.step(10.0, 10.0 * 48 / 19, 1e-4)
    return sim


def _z(j, v):
    def f(sim):
        sim._z[j] = v
    return f


def _S(j, v):
    def f(sim):
        sim._kS[j] = v
    return f


#: name: (mutation of a simulator whose state is in the kernel's buffers, what the kernel says)
CRAFTED = {
    "theta NaN": (_z(5, np.nan), "state vector not finite"),
    "theta inf": (_z(5, np.inf), "state vector not finite"),
    "theta 1e300": (_z(5, 1e300), "theta_p out of the model range"),
    "omega NaN": (_z(11, np.nan), "state vector not finite"),
    "last component NaN": (lambda sim: sim._z.__setitem__(-1, np.nan), "state vector not finite"),
    "segment -1": (_S(kernel.S_G, -1.0), "segment index"),
    "segment NaN": (_S(kernel.S_G, np.nan), "segment index"),
    "segment 1e300": (_S(kernel.S_G, 1e300), "segment index"),
    "segment -2**63": (_S(kernel.S_G, -2.0 ** 63), "segment index"),
    "segment 0.5": (_S(kernel.S_G, 0.5), "segment index"),
    "segment n_seg": (lambda sim: sim._kS.__setitem__(kernel.S_G, float(sim.model.n_seg)), "segment index"),
    "configuration 17": (_S(kernel.S_CONFIG, 17.0), "contact configuration"),
    "configuration NaN": (_S(kernel.S_CONFIG, np.nan), "contact configuration"),
    "configuration -1": (_S(kernel.S_CONFIG, -1.0), "contact configuration"),
    "base 1e300": (_S(kernel.S_BASE, 1e300), "segment base"),
    "base NaN": (_S(kernel.S_BASE, np.nan), "segment base"),
    "clock NaN": (_S(kernel.S_CLOCK, np.nan), "scalars"),
    "ring 1e300": (_S(kernel.S_RING, 1e300), "scalars"),
    "ring NaN": (_S(kernel.S_RING, np.nan), "scalars"),
    "max angle NaN": (_S(kernel.S_MAX_ANGLE, np.nan), "scalars"),
    "excitation NaN": (lambda sim: (_S(kernel.S_EXC_ON, 1.0)(sim), _S(kernel.S_EXC + 1, np.nan)(sim)), "scalars"),
}


@needs_kernel
@pytest.mark.parametrize("name", sorted(CRAFTED))
def test_kernel_refuses_a_crafted_state_itself(name):
    """States set_state would refuse, written straight into the kernel's buffers: gk_step returns
    BADSTATE before it forms any index (no undefined behaviour: sanitize_check.sh runs this under
    ASan + UBSan), the Python side raises StateError naming the reason, and a good state restored
    afterwards steps as before."""
    from gearte_physics.errors import StateError

    sim = _good_sim()
    good = sim.get_state()
    sim.step(10.0, 10.0 * 48 / 19, 1e-4)
    want = sim.get_state()
    sim.set_state(good)
    sim.output_values()               # pushes the state into the kernel's buffers
    assert not sim._kdirty
    mutate, why = CRAFTED[name]
    mutate(sim)
    with pytest.raises(StateError, match=f"step kernel refused .*{why}"):
        sim.step(10.0, 10.0 * 48 / 19, 1e-4)
    sim.set_state(good)
    sim.step(10.0, 10.0 * 48 / 19, 1e-4)
    assert np.array_equal(sim.get_state(), want)


@needs_kernel
@pytest.mark.parametrize("name", ["segment -2**63", "segment 1e300", "configuration NaN", "configuration 17"])
def test_kernel_outputs_refuse_a_crafted_index(name):
    from gearte_physics.errors import StateError

    sim = _good_sim()
    sim.output_values()
    CRAFTED[name][0](sim)
    with pytest.raises(StateError, match="step kernel refused the simulator state at output_values"):
        sim.output_values()


@needs_kernel
@pytest.mark.parametrize("field,value", [(kernel.S_MODE, 3.0), (kernel.S_MODE, np.nan), (kernel.S_LV_IN, 7.0),
                                         (kernel.S_K0, 1e300)])
def test_kernel_refuses_a_bad_resume_point(field, value):
    """gk_step's resume inputs (mode 1, 2: level and substep from Python) are checked too."""
    sim = _good_sim()
    sim.output_values()
    S = sim._kS
    S[kernel.S_TAU_IN], S[kernel.S_TAU_LOAD], S[kernel.S_H] = 10.0, 10.0 * 48 / 19, 1e-4
    S[kernel.S_MODE], S[kernel.S_LV_IN], S[kernel.S_K0] = 1.0, 1.0, 0.0
    S[field] = value
    z0 = sim._z.copy()
    assert kernel.LIB.gk_step(sim._ksimp) == kernel.BADSTATE and S[kernel.S_K] == 7.0
    assert np.array_equal(sim._z, z0, equal_nan=True)


@needs_kernel
def test_kernel_far_along_the_revolutions_and_blowing_up_mid_step():
    """A valid state 1e8 rad along (1.6e7 revolutions) steps like the Python path, within the module's
    bound (``1e-12 scale + 10 |python(ulps off) - python|``): there the angle's resolution is 1.5e-8
    rad, every step's increment (6e-3 rad) is rounded to it, and the coefficients looked up at the
    rounded angle move the displacements by ~1e-12 m over the 50 steps, which the Python path started
    1-2 ulps away shows (measured: the kernel within 0.3 of the bound with each of OpenBLAS' Haswell,
    Sandybridge and Prescott kernels under the Python path; the angle itself within 10 x its ulp
    offsets' scatter, 3e-8 rad). A step that blows up mid-way (NaN inside the substeps, where the
    excitation refresh and the cell lookups meet it) ends in DivergenceError, not undefined behaviour."""
    from gearte_physics.errors import DivergenceError

    make = lambda: params("table2", "crack:50", points_per_mesh=20)   # noqa: E731  (as _good_sim)
    sim, py = _good_sim(), GearPairSimulator(make(), use_kernel=False)
    offs = [GearPairSimulator(make(), use_kernel=False) for _ in PATTERNS]
    for x in (py, *offs):
        x.initialise(62.83, 10.0, 10.0 * 48 / 19)
    s = sim.get_state()
    n = sim._n
    shift = 2 * np.pi * round(1e8 / (2 * np.pi))
    s[5] += shift
    s[n + 1] += shift
    for x in (sim, py):
        x.set_state(s)
    for pattern, off in zip(PATTERNS, offs):
        off.set_state(_ulps_off(s, n, pattern))
    for _ in range(50):
        for x in (sim, py, *offs):
            x.step(10.0, 10.0 * 48 / 19, 1e-4)
    a, b = sim.get_state()[:6], py.get_state()[:6]
    D, E = np.abs(a - b), np.max([np.abs(off.get_state()[:6] - b) for off in offs], axis=0)
    assert np.all(D[:5] <= 1e-12 * np.abs(b[:5]) + 10.0 * E[:5]), (D, E)
    assert D[5] <= 10.0 * E[5] and E[5] <= 1e-6, (D, E)          # the angle: a few of its ulps
    with pytest.raises(DivergenceError):
        for _ in range(5):
            sim.step(1e300, -1e300, 1e-4)


def test_sanitized_run_loads_the_sanitizer_build():
    """Under sanitize_check.sh, the kernel that runs is its sanitizer build (not the committed one)."""
    path = os.environ.get("GEARTE_SANITIZED_KERNEL")
    if not path:
        pytest.skip("not under fmu_src/gearte_physics/_kernel/sanitize_check.sh")
    assert kernel.LIB is not None and kernel.LIBRARY_PATH == Path(path).resolve()


def _sanitizer_runtime():
    import shutil

    if shutil.which("gcc") is None:
        return False
    for lib in ("libasan.so", "libubsan.so"):
        out = subprocess.run(["gcc", f"-print-file-name={lib}"], capture_output=True, text=True).stdout.strip()
        if not os.path.isabs(out) or not os.path.isfile(out):
            return False
    return True


@pytest.mark.slow
@pytest.mark.skipif(bool(os.environ.get("GEARTE_SANITIZED_KERNEL")), reason="already the sanitized run")
@pytest.mark.skipif(not _sanitizer_runtime(), reason="gcc with the ASan/UBSan runtimes is needed")
def test_kernel_tests_pass_under_asan_and_ubsan():
    """sanitize_check.sh: every kernel test (the crafted states included) against an
    -fsanitize=address,undefined,float-cast-overflow build, no finding."""
    script = Path(kernel.__file__).parent / "_kernel" / "sanitize_check.sh"
    proc = subprocess.run(["bash", str(script), str(Path(__file__)), "-k", "not asan_and_ubsan"],
                          capture_output=True, text=True, timeout=1800, env=dict(os.environ, PYTHON=sys.executable))
    assert proc.returncode == 0 and "no ASan/UBSan finding" in proc.stdout, proc.stdout[-3000:] + proc.stderr[-6000:]
    assert "runtime error" not in proc.stderr and "AddressSanitizer" not in proc.stderr
