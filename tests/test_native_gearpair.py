"""The native GearPair: its simulator in C (GearPair/simulator.c) against GearPairSimulator, and the native
GearPair.fmu against the pythonfmu one.

Equality criterion. The native build differs from the Python one in the rounding of its transition
tables (exact_step.c's small-matrix products against numpy's BLAS: within a few ulps,
tests/test_native_tables.py), of the equilibrium's linear solve (Gaussian elimination against LAPACK)
and of the matrix-vector products. Rounding differences made at every step part two trajectories by a
drift that grows with time; in the accelerations (whose RMS is a small difference of large bearing and
mesh forces) it reaches 1e-8 of their RMS within 1 s, above the 1e-9 aimed at. The Python build parts
from itself as fast: with its tables and its start state changed by 1 ulp (every entry times
1 +- 2^-52, signs drawn with a fixed seed) it parts from its own run by 2e-8 .. 4.5e-7 of the RMS in 1 s, 1 to 25 x what the native
build does (measured: healthy grade 0 10 N.m 2.0e-7 against 1.1e-8; two-way housing 30 N.m 1.6e-7
against 5.4e-8; grade 7 one-way housing 30 N.m 4.5e-7 against 1.9e-8). So each output must agree within
1e-9 of its RMS or, where that is not met, within 4 x the Python's own 1-ulp-table parting of that output
(observed ratio at most 1.02; the equilibrium's solve alone parts the first accelerations by 1e-9 of
their RMS with the two-way housing); TE RMS within 0.1 % always. Where a regime amplifies rounding into
another trajectory (rattle at 0.3 N.m with grade-7 errors) the comparison is statistical
(test_rattle_is_statistical). A failure names the first step and output beyond the bound.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import native_gearpair_sim as ngs  # noqa: E402

from gearte_physics import dynamics, exact_step, housing as hs  # noqa: E402
from gearte_physics.faults import parse_fault  # noqa: E402
from gearte_physics.presets import get_preset  # noqa: E402

STEP_S = 1e-4
OMEGA0 = 62.83185307179586     # 600 rpm, the FMU's start
NAMES = dynamics.OUTPUT_NAMES
FAULTS = ("healthy", "crack:50", "pitting:50", "double-crack:30", "broken")


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    path = ngs.build_library(tmp_path_factory.mktemp("gpsim"))
    if path is None:
        pytest.skip("gcc not found: the native simulator library cannot be compiled")
    return ngs.load(path)


def make_params(fault="healthy", grade=0, housing=0, preset="table2", **kw):
    p = get_preset(preset)
    obs = None if not housing else hs.HousingChain(modes=hs.parse_modes(""), coupling=hs.COUPLINGS[housing - 1])
    return p, dynamics.GearPairParameters.from_preset(p, parse_fault(fault, preset=p), observer=obs,
                                                      accuracy_grade=grade, **kw)


def run(sim, tau_in, tau_load, n_steps, h=STEP_S):
    rows = [sim.output_values()]
    for _ in range(n_steps):
        sim.step(tau_in, tau_load, h)
        rows.append(sim.output_values())
    return np.array(rows)


def python_with_ulp_tables(params, omega, tau_in, tau_load, n_steps):
    """GearPairSimulator's run with every entry of its transition tables and of its start state times
    1 +- 2^-52 (signs drawn with a fixed seed), on tables of its own (a private TableCache; the
    process's is untouched)."""
    rng = np.random.default_rng(20)
    levels = exact_step.Tables._levels

    def perturbed(self, abal, out=None):
        res = levels(self, abal, out)
        for lv in res[1:]:
            lv *= 1.0 + 2.0 ** -52 * rng.choice((-1.0, 1.0), size=lv.shape)
        return res

    saved = dynamics.TABLE_CACHE
    dynamics.TABLE_CACHE = exact_step.TableCache()
    exact_step.Tables._levels = perturbed
    try:
        sim = dynamics.GearPairSimulator(params, STEP_S)
        sim.initialise(omega, tau_in, tau_load)
        state = sim.get_state()       # and its start state: every value of z changed by 1 ulp
        n = params.model.n
        state[:n] *= 1.0 + 2.0 ** -52 * rng.choice((-1.0, 1.0), size=n)
        sim.set_state(state)
        return run(sim, tau_in, tau_load, n_steps)
    finally:
        dynamics.TABLE_CACHE = saved
        exact_step.Tables._levels = levels


def first_difference(ref, got, bound):
    """(step, output name) of the first sample beyond its output's bound, or None."""
    bad = np.abs(got - ref) > bound[None, :]
    if not bad.any():
        return None
    k = int(np.flatnonzero(bad.any(axis=1))[0])
    j = int(np.flatnonzero(bad[k])[0])
    return k, NAMES[j]


def compare(lib, fault="healthy", grade=0, tau=10.0, housing=0, seconds=1.0, omega=OMEGA0, **kw):
    """Native simulator vs GearPairSimulator over `seconds` at 1e-4 s: the bound of the module
    docstring. Returns (deviation / RMS per output, the Python's self-parting / RMS)."""
    p, params = make_params(fault, grade, housing, **kw)
    tl = tau * p.pair.gear.teeth / p.pair.pinion.teeth
    n = int(round(seconds / STEP_S))
    py = dynamics.GearPairSimulator(params, STEP_S)
    py.initialise(omega, tau, tl)
    ref = run(py, tau, tl, n)
    c = ngs.CSimulator(lib, params, STEP_S)
    c.initialise(omega, tau, tl)
    got = run(c, tau, tl, n)
    rms = np.sqrt(np.mean(ref ** 2, axis=0))
    bound = 1e-9 * rms
    dev = np.abs(got - ref).max(axis=0)
    self_dev = np.zeros_like(dev)
    if np.any(dev > bound):       # the Python's own parting with 1-ulp tables sets the bound there
        other = python_with_ulp_tables(params, omega, tau, tl, n)
        self_dev = np.abs(other - ref).max(axis=0)
        bound = np.maximum(bound, 4.0 * self_dev)
    where = first_difference(ref, got, bound)
    assert where is None, (f"{fault} grade {grade} {tau} N.m housing {housing}: first difference at step "
                           f"{where[0]} in {where[1]}: native {got[where[0], NAMES.index(where[1])]!r}, "
                           f"python {ref[where[0], NAMES.index(where[1])]!r}")
    te = NAMES.index("TE")
    assert abs(rms[te] - np.sqrt(np.mean(got[:, te] ** 2))) <= 1e-3 * rms[te]
    scale = np.where(rms > 0, rms, 1.0)
    return dev / scale, self_dev / scale


@pytest.mark.parametrize("fault,housing", [("healthy", 0), ("healthy", 1), ("crack:50", 0), ("crack:50", 1)])
def test_native_simulator_equals_python_grade0(lib, fault, housing):
    """Healthy and cracked at grade 0, housing off and on (two-way), 10 N.m, 1 s at 1e-4 s."""
    compare(lib, fault, 0, 10.0, housing)


def test_native_simulator_grade7_one_way_housing_and_30Nm(lib):
    """Grade-7 errors (the excitation refreshed per step, tip-corner contacts) with the one-way
    housing at 30 N.m."""
    compare(lib, "pitting:50", 7, 30.0, 2)


@pytest.mark.slow
@pytest.mark.parametrize("fault", FAULTS)
def test_native_simulator_matrix(lib, fault):
    """The matrix of faults x grades 0/3/7 x 0.3/10/30 N.m x housing off/on (the rattle cases: see
    test_rattle_is_statistical)."""
    for grade in (0, 3, 7):
        for tau in (0.3, 10.0, 30.0):
            if grade == 7 and tau == 0.3:
                continue
            for housing in (0, 1):
                compare(lib, fault, grade, tau, housing)


@pytest.mark.slow
def test_rattle_is_statistical(lib):
    """Grade 7 at 0.3 N.m rattles in the backlash: a 1-ulp change of the Python's own start state gives
    another trajectory (checked here), so the native one is compared statistically: its TE RMS within
    the Python's own 1-ulp spread plus 0.1 %."""
    p, params = make_params("healthy", 7, 0)
    tau = 0.3
    tl = tau * p.pair.gear.teeth / p.pair.pinion.teeth
    n = 10000
    py = dynamics.GearPairSimulator(params, STEP_S)
    py.initialise(OMEGA0, tau, tl)
    s = py.get_state()
    ref = run(py, tau, tl, n)
    py2 = dynamics.GearPairSimulator(params, STEP_S)
    py2.initialise(OMEGA0, tau, tl)
    s[dynamics.U] = np.nextafter(s[dynamics.U], 1.0)
    py2.set_state(s)
    ulp = run(py2, tau, tl, n)
    c = ngs.CSimulator(lib, params, STEP_S)
    c.initialise(OMEGA0, tau, tl)
    got = run(c, tau, tl, n)
    te = NAMES.index("TE")
    rms = lambda x: float(np.sqrt(np.mean(x[:, te] ** 2)))   # noqa: E731
    spread = abs(rms(ulp) - rms(ref))
    assert np.abs(ulp[:, te] - ref[:, te]).max() > 1e-3 * rms(ref)   # the regime amplifies rounding
    assert abs(rms(got) - rms(ref)) <= spread + 1e-3 * rms(ref)


def compare_or_refused(lib, *args, **kw):
    """compare(), where a path the C kernel does not run yet must be refused with a message saying
    so (never stepped wrong): True if compared, False if refused."""
    try:
        compare(lib, *args, **kw)
    except ngs.NativeError as e:
        assert "not native yet" in str(e), str(e)
        return False
    return True


def test_reverse_rotation(lib):
    """Reverse rotation with friction (the tables of direction -1, the sliding reversed): -600 rpm with
    the balanced 10 N.m on the drive flank, mu 0.05, grade 3 (errors), two-way housing; 0.5 s (friction
    slows the pair to -21 rad/s by 1 s, where a contact decision flips under a 1-ulp change of the
    Python's own tables: both builds then take other trajectories)."""
    assert compare_or_refused(lib, "healthy", 3, 10.0, 1, omega=-OMEGA0, mu=0.05, seconds=0.5)


def test_negative_torque_start_in_the_backlash(lib):
    """-10 N.m at -600 rpm: the start's configuration search passes through free flight (K = 0: the
    least-squares equilibrium) and the pair flies onto the back flank: the first 2 ms (its impacts then
    amplify rounding as any rattle does: test_rattle_is_statistical)."""
    assert compare_or_refused(lib, "healthy", 0, -10.0, 0, omega=-OMEGA0, mu=0.05, seconds=0.002)


def test_broken_tooth(lib):
    """The broken tooth's gap segments (the C kernel's former Python path), housing on."""
    assert compare_or_refused(lib, "broken", 0, 10.0, 1)


def test_stiff_bearing(lib):
    """A stiff bearing (1e10 N/m: tables with the fastest modes; no overdamped ones)."""
    assert compare_or_refused(lib, "healthy", 0, 10.0, 0, bearing_stiffness_N_per_m=1e10, seconds=0.3)


def test_overdamped_bearing_is_refused(lib):
    """Real modes faster than 5/h (table2's original 1.8e5 N s/m bearing damping): their slow-manifold
    projection is not native, refused when the tables are built."""
    p, params = make_params("healthy", 0, 0, bearing_damping_Ns_per_m=1.8e5)
    with pytest.raises(ngs.NativeError, match="not native"):
        ngs.CSimulator(lib, params, STEP_S)


def test_state_round_trip_is_bit_for_bit(lib):
    """get_state, step on, set_state, step again: the same outputs to the last bit; the layout is
    GearPairSimulator.get_state's (less the stiff-mode lags), the values equal the Python's."""
    p, params = make_params("crack:50", 3, 1)
    tl = 10.0 * p.pair.gear.teeth / p.pair.pinion.teeth
    c = ngs.CSimulator(lib, params, STEP_S)
    c.initialise(OMEGA0, 10.0, tl)
    py = dynamics.GearPairSimulator(params, STEP_S)
    py.initialise(OMEGA0, 10.0, tl)
    for _ in range(50):
        c.step(10.0, tl, STEP_S)
        py.step(10.0, tl, STEP_S)
    s = c.get_state()
    sp = py.get_state()
    assert s.size == sp.size
    n = params.model.n
    head = slice(n, n + dynamics._HEAD)
    assert s[head][[0, 1, 5, 7, 8, 9]].tolist() == sp[head][[0, 1, 5, 7, 8, 9]].tolist()
    assert np.allclose(s[:n], sp[:n], rtol=1e-9, atol=1e-12 * np.abs(sp[:n]).max())
    a = run(c, 10.0, tl, 200)
    c.set_state(s)
    b = run(c, 10.0, tl, 200)
    assert np.array_equal(a, b)
    other = ngs.CSimulator(lib, params, STEP_S)       # into another instance, never initialised
    other.set_state(s)
    assert np.array_equal(run(other, 10.0, tl, 200), a)


@pytest.mark.parametrize("slot,value,words", [
    ("segment", 1e9, "segment index"), ("segment", 0.5, "segment index"),
    ("configuration", 17.0, "contact configuration"), ("direction", 0.0, "direction"),
    ("ring", 21.0, "ring count"), ("excitation flag", 0.5, "excitation flag"),
    ("time", -1.0, "time"), ("lag_tau", 1.0, "lag_tau"), ("clock", 1e300, "clock"),
    ("theta_p", 1e18, "theta_p"), ("omega_p", 1e300, "omega_p"), ("x_p", 1e18, "x_p"),
    ("vx_p", 1e300, "vx_p"), ("tau_in", 1e300, "tau_in"), ("E2", 1e300, "E2"),
    ("z[17]", 1e300, "z[17]"), ("energy", 1e300, "energy"), ("segment base", 3.0, "segment base"),
    ("x_p", math.nan, "finite"), ("segment base", 2 * math.pi * 1000, "outside segment"),
])
def test_crafted_states_are_refused_naming_the_slot(lib, slot, value, words):
    """Every slot of a restored state is checked before anything changes; huge finite values too."""
    p, params = make_params("healthy", 0, 1)
    tl = 10.0 * p.pair.gear.teeth / p.pair.pinion.teeth
    c = ngs.CSimulator(lib, params, STEP_S)
    c.initialise(OMEGA0, 10.0, tl)
    for _ in range(5):
        c.step(10.0, tl, STEP_S)
    good = c.get_state()
    n = params.model.n
    index = {"x_p": 0, "theta_p": 5, "vx_p": 6, "omega_p": 11, "tau_in": 12, "E2": 16, "z[17]": 17,
             "energy": n + dynamics._HEAD + 15 + 3}
    index.update({name: n + i for i, name in enumerate(dynamics.HEAD_NAMES)})
    bad = good.copy()
    bad[index[slot]] = value
    before = run(c, 10.0, tl, 0)
    with pytest.raises(ngs.NativeError, match=re.escape(words)):
        c.set_state(bad)
    assert np.array_equal(run(c, 10.0, tl, 0), before)
    with pytest.raises(ngs.NativeError, match="flat array of"):
        c.set_state(good[:-1])
    c.set_state(good)


def test_refusals_of_the_simulator(lib):
    p, params = make_params("healthy", 0, 0)
    c = ngs.CSimulator(lib, params, STEP_S)
    with pytest.raises(ngs.NativeError, match="initialise"):
        c.step(1.0, 1.0, STEP_S)
    c.initialise(OMEGA0, 10.0, 25.0)
    with pytest.raises(ngs.NativeError, match="inputs must be finite"):
        c.step(math.nan, 1.0, STEP_S)
    with pytest.raises(ngs.NativeError, match=r"h_s must be in \(0, 1e-2\]"):
        c.step(1.0, 1.0, 0.5)
    with pytest.raises(ngs.NativeError, match="step_s must be in"):
        ngs.CSimulator(lib, params, 0.0)


def test_other_step_sizes_build_their_tables(lib):
    """A communication step of 2.5e-4 s runs on its own tables (h switch), as the Python does."""
    p, params = make_params("healthy", 0, 0)
    tl = 10.0 * p.pair.gear.teeth / p.pair.pinion.teeth
    py = dynamics.GearPairSimulator(params, STEP_S)
    py.initialise(OMEGA0, 10.0, tl)
    c = ngs.CSimulator(lib, params, STEP_S)
    c.initialise(OMEGA0, 10.0, tl)
    ref = np.array([run(py, 10.0, tl, 100)[-1]] + [run(py, 10.0, tl, 1, 2.5e-4)[-1] for _ in range(100)])
    got = np.array([run(c, 10.0, tl, 100)[-1]] + [run(c, 10.0, tl, 1, 2.5e-4)[-1] for _ in range(100)])
    rms = np.sqrt(np.mean(ref ** 2, axis=0))
    assert first_difference(ref, got, 1e-9 * rms) is None
