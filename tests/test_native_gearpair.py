"""The native GearPair: its simulator in C (GearPair/simulator.c) against GearPairSimulator, and the native
GearPair.fmu against the pythonfmu one.

Equality criterion. Both builds make the transition tables with the same C (gearte_physics/_kernel/:
exact_step.c, eigen.c, expm.c; exact_step.Tables calls it through the kernel's library), the start state
with the same solve (linsolve.c; mesh_model.equilibrium_state likewise) and step with the same kernel
(step_kernel.c), compiled with -ffp-contract=off: the same floating-point operations in the same order,
so the runs are expected equal. Each output must agree within 1e-9 of its RMS over the run (the native
build's aim). The bound does not hide rounding noise: a single ulp changed anywhere parts the runs by
2e-8 .. 4.5e-7 of the RMS in the accelerations within 1 s (measured with a 1-ulp change of the Python's
tables; the accelerations' RMS is a small difference of large bearing and mesh forces), so 1e-9 holds
only where both builds do the same arithmetic; the native FMU builds its model in C (pair_model.c) to the
Python's bits, manufacturing errors and a broken tooth included (tests/test_native_pair_model.py), so the
FMUs are held to it too. TE RMS within 0.1 % always. Where a regime amplifies
rounding into another trajectory (rattle at 0.3 N.m with grade-7 errors: an 8-ulp change of the Python's
own tables and start state parts its TE by more than 1 % of its RMS) the comparison is statistical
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


#: the relative change of the reference run's table entries and start state that tells a rattle regime
#: (where rounding decides the trajectory) from a regular one: 8 ulp
ULP_CHANGE = 8 * 2.0 ** -52


def python_with_ulp_tables(params, omega, tau_in, tau_load, n_steps, seed=20):
    """GearPairSimulator's run with every entry of its transition tables and every value of its start
    state times 1 +- ULP_CHANGE (signs drawn with a fixed seed), on tables of its own (a private
    TableCache; the process's is untouched)."""
    rng = np.random.default_rng(seed)
    ensure = exact_step.Tables._ensure

    def perturbed(self, g):
        ensure(self, g)
        if self.canon[g] != g:      # (an aliased block: its owner's tables, perturbed once)
            return
        a, b = self.off[g], self.off[g] + self.m[g] + 1
        for P in self.Phi[1:]:      # (exact zeros and the structure they carry stay)
            P[a:b] *= 1.0 + ULP_CHANGE * rng.choice((-1.0, 1.0), size=P[a:b].shape)
        for lv, d in self._dPhi.items():
            self._fill_dphi(lv, d, a, b)

    saved = dynamics.TABLE_CACHE
    dynamics.TABLE_CACHE = exact_step.TableCache()
    exact_step.Tables._ensure = perturbed
    try:
        sim = dynamics.GearPairSimulator(params, STEP_S)
        sim.initialise(omega, tau_in, tau_load)
        state = sim.get_state()       # and its start state: every value of z changed by ULP_CHANGE
        n = params.model.n
        state[:n] *= 1.0 + ULP_CHANGE * rng.choice((-1.0, 1.0), size=n)
        sim.set_state(state)
        return run(sim, tau_in, tau_load, n_steps)
    finally:
        dynamics.TABLE_CACHE = saved
        exact_step.Tables._ensure = ensure


def _te_rms(x, cols=None):
    te = NAMES.index("TE") if cols is None else cols.index(NAMES.index("TE"))
    return float(np.sqrt(np.mean(x[:, te] ** 2)))


def rattle_spread(params, omega, tau_in, tau_load, n_steps, ref, cols=None):
    """None where the Python's run is regular (an 8-ulp change parts its TE by at most 1 % of its RMS);
    in a rattle regime the Python's own spread of the TE RMS: the largest |change| over three 8-ulp draws
    (~1.3 sigma of a normal spread, so 3 x is ~4 sigma; 0.5-2 % in 1 s at grade 7, 0.3 N.m).
    ``cols``: the columns of ``ref`` among the simulator's outputs (None: all)."""
    te = NAMES.index("TE")
    draws = []
    for seed in (20, 22, 23):
        other = python_with_ulp_tables(params, omega, tau_in, tau_load, n_steps, seed)
        other = other if cols is None else other[:, cols]
        if not draws:
            j = te if cols is None else cols.index(te)
            if np.abs(other[:, j] - ref[:, j]).max() <= 1e-2 * np.sqrt(np.mean(ref[:, j] ** 2)):
                return None
        draws.append(other)
    return max(abs(_te_rms(x, cols) - _te_rms(ref, cols)) for x in draws)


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
    docstring. Returns (deviation / RMS per output, the Python's own TE RMS spread in a rattle regime
    (None where regular))."""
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
    scale = np.where(rms > 0, rms, 1.0)
    te = NAMES.index("TE")
    spread = None
    if np.any(dev > bound):       # a rattle regime (rounding decides the trajectory): statistics only
        spread = rattle_spread(params, omega, tau, tl, n, ref)
        if spread is not None:
            # the native run is one more realisation of the rattle: its TE RMS within 3 x the Python's own
            # spread plus 0.1 %
            assert abs(_te_rms(got) - _te_rms(ref)) <= 3.0 * spread + 1e-3 * rms[te], (
                f"{fault} grade {grade} {tau} N.m housing {housing}: TE RMS {_te_rms(got)!r} native, "
                f"{_te_rms(ref)!r} python (its own spread over three 8-ulp changes {spread!r})")
            return dev / scale, spread
    where = first_difference(ref, got, bound)
    assert where is None, (f"{fault} grade {grade} {tau} N.m housing {housing}: first difference at step "
                           f"{where[0]} in {where[1]}: native {got[where[0], NAMES.index(where[1])]!r}, "
                           f"python {ref[where[0], NAMES.index(where[1])]!r} (|diff| / RMS "
                           f"{dev[NAMES.index(where[1])] / scale[NAMES.index(where[1])]:.3g})")
    assert abs(rms[te] - _te_rms(got)) <= 1e-3 * rms[te]
    return dev / scale, spread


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
    """The matrix of faults x grades 0/3/7 x 0.3/10/30 N.m x housing off/on, 1 s each (the rattle
    cases, where the Python decorrelates from itself, compared statistically: compare())."""
    for grade in (0, 3, 7):
        for tau in (0.3, 10.0, 30.0):
            for housing in (0, 1):
                compare(lib, fault, grade, tau, housing)


@pytest.mark.slow
def test_rattle_is_statistical(lib):
    """Grade 7 at 0.3 N.m rattles in the backlash: an 8-ulp change of the Python's own tables and start
    gives another trajectory (its TE parts by more than 1 % of its RMS; checked here), so a native run
    that parts from it is compared statistically (compare(): TE RMS within 3 x the Python's own spread
    plus 0.1 %)."""
    p, params = make_params("healthy", 7)
    tl = 0.3 * p.pair.gear.teeth / p.pair.pinion.teeth
    py = dynamics.GearPairSimulator(params, STEP_S)
    py.initialise(OMEGA0, 0.3, tl)
    ref = run(py, 0.3, tl, 10000)
    assert rattle_spread(params, OMEGA0, 0.3, tl, 10000, ref) is not None
    compare(lib, "healthy", 7, 0.3, 0)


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


@pytest.mark.parametrize("kw", [dict(bearing_stiffness_N_per_m=1e11),
                                dict(bearing_stiffness_N_per_m=1e11, mass_pinion_kg=1e-3, mass_gear_kg=1e-3)],
                         ids=["1e11", "1e11_1g"])
def test_bearing_too_stiff_for_taylor_series_runs_native(lib, kw):
    """k_bearing at the FMU's 1e11 N/m (tables without taylor_ok: q omega_max 0.69 for table2, 16 with 1 g
    masses): the kernel's careful path takes the exact exponentials itself (expm.c), so the native
    simulator runs such a model (compared, never refused) within compare()'s bound."""
    p, params = make_params("healthy", 0, 0, **kw)
    assert not dynamics.GearPairSimulator(params, STEP_S)._tab.taylor_ok
    compare(lib, "healthy", 0, 10.0, 0, seconds=0.3, **kw)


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


# ---- the native GearPair.fmu against the pythonfmu one ------------------------------------------------

from fmpy.fmi1 import FMICallException  # noqa: E402

from native_fmu_runs import Instance, run as fmu_run  # noqa: E402


@pytest.fixture(scope="module")
def gearpair_fmus(tmp_path_factory):
    """(pythonfmu GearPair.fmu, native GearPair.fmu)"""
    import gearte_build
    from gearte_native import package

    d = tmp_path_factory.mktemp("gearpair_fmus")
    py = gearte_build.build_all(d / "pythonfmu", only=["GearPair"])["GearPair"]
    return py, package.build_native_fmu("GearPair", d / "native")


def fmu_parameters(fault, grade, housing, **kw):
    return {"fault": fault, "accuracy_grade": grade, "housing": housing, **kw}


def compare_fmus(fmus, fault="healthy", grade=0, housing=0, tau=10.0, seconds=1.0):
    """The native FMU against the pythonfmu FMU over `seconds` at 1e-4 s (the bound of the module
    docstring: 1e-9 of each output's RMS, with manufacturing errors and a broken tooth too: the native
    FMU's model, built in C by pair_model.c, is the Python's to the bit, tests/test_native_pair_model.py;
    a rattle regime statistically). True if compared,
    False if the native FMU refuses the parameters at exitInitializationMode as not native (with a
    message saying so)."""
    p, params = make_params(fault, grade, housing)
    tl = tau * p.pair.gear.teeth / p.pair.pinion.teeth
    parameters = fmu_parameters(fault, grade, housing)
    inputs = {"tau_in": lambda t: tau, "tau_load": lambda t: tl}
    py, names = fmu_run(fmus[0], parameters, inputs, stop_s=seconds)
    try:
        nat, names_nat = fmu_run(fmus[1], parameters, inputs, stop_s=seconds)
    except FMICallException:
        inst = Instance(fmus[1])
        try:
            for k, v in parameters.items():
                inst.set_string(k, v) if isinstance(v, str) else inst.set(k, v)
            inst.slave.enterInitializationMode()
            with pytest.raises(FMICallException):
                inst.slave.exitInitializationMode()
            assert "not available natively" in inst.log.text() or "not native" in inst.log.text(), inst.log.text()
        finally:
            inst.close()
        return False
    assert names_nat == names
    assert np.all(np.isfinite(py)) and np.std(py[:, names.index("TE")]) > 0
    rows = py[1:]          # after exitInitializationMode, then every step
    got = nat[1:]
    rms = np.sqrt(np.mean(rows ** 2, axis=0))
    bound = 1e-9 * rms
    bad = np.abs(got - rows) > bound[None, :]
    if bad.any():
        cols = [NAMES.index(n) for n in names]
        spread = rattle_spread(params, OMEGA0, tau, tl, rows.shape[0] - 1, rows, cols)
        if spread is not None:      # a rattle regime: statistics only (compare())
            assert abs(_te_rms(got, cols) - _te_rms(rows, cols)) <= 3.0 * spread + 1e-3 * _te_rms(rows, cols), parameters
            return True
    if bad.any():
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        j = int(np.flatnonzero(bad[k])[0])
        pytest.fail(f"GearPair.fmu {parameters}: {names[j]} differs first after step {k}: pythonfmu "
                    f"{rows[k, j]!r}, native {got[k, j]!r} (bound {bound[j]:.3g})")
    assert np.array_equal(got[:, names.index("contact")], rows[:, names.index("contact")])
    return True


@pytest.mark.parametrize("fault,housing", [("healthy", 0), ("crack:50", 0), ("healthy", 1), ("crack:50", 2)])
def test_native_fmu_equals_pythonfmu_grade0(gearpair_fmus, fault, housing):
    """fmpy runs both GearPair.fmu builds 1 s at 1e-4 s: healthy and cracked at grade 0, housing off,
    two-way and one-way."""
    assert compare_fmus(gearpair_fmus, fault, 0, housing)


def test_native_fmu_equals_pythonfmu_with_errors_and_a_broken_tooth(gearpair_fmus):
    """Grade-7 manufacturing errors on a broken tooth, 10 N.m, 0.3 s: the error table, the corner and gap
    tables and the gap's kink angle are built in C by the native FMU and by the Python in the pythonfmu
    one, to the same bits (shared corner_gap.c, pair_errors.c's operations), so 1e-9 of the RMS holds."""
    assert compare_fmus(gearpair_fmus, "broken", 7, 0, 10.0, seconds=0.3)


@pytest.mark.slow
@pytest.mark.parametrize("fault", FAULTS)
def test_native_fmu_matrix(gearpair_fmus, fault):
    """The FMUs over faults x grades 0/3/7 x 0.3/10/30 N.m x housing off/on (the rattle at 0.3 N.m with
    grade 7 errors, and the broken tooth's at 0.3 N.m, left to the simulator's statistical test)."""
    for grade in (0, 3, 7):
        for tau in (0.3, 10.0, 30.0):
            if tau == 0.3 and (grade == 7 or fault == "broken"):
                continue
            for housing in (0, 1):
                assert compare_fmus(gearpair_fmus, fault, grade, housing, tau)


def test_native_fmu_other_communication_steps(gearpair_fmus):
    """doStep of 2.5e-4 s (2 nominal substeps + a 5e-5 s remainder) and 1e-3 s: the pythonfmu's results."""
    for h in (2.5e-4, 1e-3):
        py, names = fmu_run(gearpair_fmus[0], {"fault": "crack:50"}, {}, stop_s=0.05, h_s=h)
        nat, _ = fmu_run(gearpair_fmus[1], {"fault": "crack:50"}, {}, stop_s=0.05, h_s=h)
        rms = np.sqrt(np.mean(py ** 2, axis=0))
        assert np.all(np.abs(nat - py) <= 1e-9 * np.where(rms > 0, rms, 1.0)), h


def _refusal_text(fmu, parameters):
    inst = Instance(fmu)
    try:
        inst.slave.setupExperiment(startTime=0.0)
        for k, v in parameters.items():
            inst.set_string(k, v) if isinstance(v, str) else inst.set(k, v)
        inst.slave.enterInitializationMode()
        with pytest.raises(FMICallException):
            inst.slave.exitInitializationMode()
        with pytest.raises(FMICallException):
            inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-4)
        return inst.log.text()
    finally:
        inst.close()


@pytest.mark.parametrize("parameters", [
    {"fault": "crack:abc"}, {"fault": "crack:150"}, {"preset": "nope"}, {"module": 1e-3},
    {"z_p": 5}, {"mu": 2.0}, {"fault_class": 2, "fault_severity": 0.0}, {"fault_class": 9},
    {"points_per_mesh": 3}, {"backlash": -0.5}, {"fault": "broken", "fault_class": 1},
    {"omega_in_start": 1e5},
])
def test_refusals_are_the_pythonfmu_ones(gearpair_fmus, parameters):
    # (the native-only refusals, a JSON fault and overdamped bearings: test_not_native_is_said)
    """A refused parameter set: fmi2Error at exitInitializationMode with the pythonfmu slave's text
    (the message from 'exitInitializationMode:' to the first '. GearPair will not step')."""
    def core(text):
        line = [m for m in text.splitlines() if "exitInitializationMode" in m][0]
        return line[line.index("exitInitializationMode"):].split(". GearPair will not step")[0]

    assert core(_refusal_text(gearpair_fmus[1], parameters)) == core(_refusal_text(gearpair_fmus[0], parameters))


def test_strings_and_their_refusals(gearpair_fmus):
    inst = Instance(gearpair_fmus[1])
    try:
        s = inst.slave
        vr = inst.vars["fault"].valueReference
        assert s.getString([vr]) == [b"healthy"]
        s.setString([vr], ["crack:30"])
        assert s.getString([vr]) == [b"crack:30"]
        with pytest.raises(FMICallException):
            s.setString([vr], ["x" * 5000])
        assert "at most 1023 bytes natively" in inst.log.text()
        s.setString([vr], ["crack:30"])     # set again: the refusal is over (else exitInitializationMode
        assert s.getString([vr]) == [b"crack:30"]   # refuses it: test_fmu_fmi_cases)
        assert s.getString([inst.vars["physics_package"].valueReference])[0].startswith(b"gearte native (C99)")
        with pytest.raises(FMICallException):
            s.setString([inst.vars["physics_package"].valueReference], ["x"])
        s.enterInitializationMode()
        s.exitInitializationMode()
        with pytest.raises(FMICallException):
            s.setString([vr], ["healthy"])
        assert "parameter fault is fixed" in inst.log.text()
    finally:
        inst.close()


def _steps(inst, n, t0, h=1e-4):
    out = []
    for k in range(n):
        inst.slave.doStep(currentCommunicationPoint=t0 + k * h, communicationStepSize=h)
        out.append(inst.get_outputs())
    return out


def test_fmu_state_round_trip_and_crafted_states(gearpair_fmus):
    """A state saved mid-run, serialized and restored into a fresh instance, continues bit for bit; one
    restored into an instance of other parameters brings its own (the state's parameters rebuild the
    model); crafted simulator slots and parameters are refused, the instance unchanged."""
    import struct

    a, b = Instance(gearpair_fmus[1], "a"), Instance(gearpair_fmus[1], "b")
    try:
        a.slave.setupExperiment(startTime=0.0)
        a.set_string("fault", "crack:50")
        a.set("accuracy_grade", 3)
        a.slave.enterInitializationMode()
        a.slave.exitInitializationMode()
        b.slave.setupExperiment(startTime=0.0)
        b.slave.enterInitializationMode()
        b.slave.exitInitializationMode()
        _steps(a, 333, 0.0)
        state = a.slave.getFMUstate()
        data = bytes(a.slave.serializeFMUstate(state))
        expected = _steps(a, 300, 333e-4)
        restored = b.slave.deSerializeFMUstate(data)
        b.slave.setFMUstate(restored)
        b.slave.freeFMUstate(restored)
        assert _steps(b, 300, 333e-4) == expected
        # crafted: the simulator state's slots (after the header, the ints, v, flags, bad values, strings)
        n_var = len(a.md.modelVariables)
        n_str = sum(v.type == "String" for v in a.md.modelVariables)
        off = data.index(b"\n") + 1 + 16 + 8 * n_var + n_var + 8 * n_var + 1024 * n_str
        length = struct.unpack("<d", data[off:off + 8])[0]
        assert length == int(length) > 17
        for slot, value, words in ((1 + 5, 1e300, "theta_p"), (1 + 0, 1e18, "x_p"), (0, 1e9, "length"),
                                   (1 + 11, math.nan, "omega_p")):
            bad = data[:off + 8 * slot] + struct.pack("<d", value) + data[off + 8 * slot + 8:]
            with pytest.raises(FMICallException):
                a.slave.deSerializeFMUstate(bad)
            assert words in a.log.text().splitlines()[-1]
        a.slave.setFMUstate(state)
        assert _steps(a, 300, 333e-4) == expected
        a.slave.freeFMUstate(state)
    finally:
        a.close()
        b.close()


def test_reset_starts_afresh_on_the_kept_model(gearpair_fmus):
    """fmi2Reset keeps the built model for the same parameters and starts as a new instance does: after
    a run at another communication step, the same outputs to the last bit."""
    def steps(inst, n, h):
        return [inst.get_outputs() for _ in
                [inst.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h) for k in range(n)]]

    def init(inst):
        inst.slave.setupExperiment(startTime=0.0)
        inst.set_string("fault", "pitting:50")
        inst.set("accuracy_grade", 3)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()

    a, b = Instance(gearpair_fmus[1], "a"), Instance(gearpair_fmus[1], "b")
    try:
        init(a)
        steps(a, 40, 2.5e-4)
        a.slave.reset()
        init(a)
        init(b)
        assert steps(a, 100, 1e-4) == steps(b, 100, 1e-4)
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("parameters,words", [
    ({"fault": '{"kind": "crack", "depth_pct": 30}'}, "not parsed natively"),
    ({"c_bearing": 1.8e5}, "not native"),
])
def test_not_native_is_said(gearpair_fmus, parameters, words):
    """What the native GearPair cannot offer yet is refused at exitInitializationMode with a message
    saying so (never run otherwise)."""
    assert words in _refusal_text(gearpair_fmus[1], parameters)


def test_full_precision_inputs_reach_the_simulator_bit_for_bit(lib, gearpair_fmus):
    """fmi2SetReal hands full-precision varying inputs (17 significant digits, as the rig's servo and
    brake send) to the simulator unchanged: the native FMU's outputs over 0.2 s equal bit for bit those
    of the C simulator stepped directly with the same inputs (the same C code and arithmetic, compiled
    with the same -ffp-contract=off: nothing but a changed input can part them). The messages that
    quote a set value are made only when logged, and still quote it as Python's repr does."""
    p, params = make_params("crack:50")
    tl0 = 10.0 * p.pair.gear.teeth / p.pair.pinion.teeth

    def tau_in(t):
        return 10.0 + 0.1 * math.sin(2 * math.pi * 37.0 * t)

    def tau_load(t):
        return tl0 + math.cos(2 * math.pi * 11.0 * t) / 70.0

    nat, names = fmu_run(gearpair_fmus[1], {"fault": "crack:50"}, {"tau_in": tau_in, "tau_load": tau_load},
                         stop_s=0.2)
    sim = ngs.CSimulator(lib, params)
    sim.initialise(OMEGA0, tau_in(0.0), tau_load(0.0))
    rows, t = [sim.output_values()], 0.0
    for _ in range(2000):
        sim.step(tau_in(t), tau_load(t), STEP_S)
        rows.append(sim.output_values())
        t += STEP_S
    ref = np.array(rows)[:, [NAMES.index(n) for n in names]]
    assert np.std(ref[:, names.index("TE")]) > 0
    assert np.array_equal(nat[1:], ref), f"first difference at step {np.flatnonzero((nat[1:] != ref).any(axis=1))[0]}"
    inst = Instance(gearpair_fmus[1])
    try:
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        with pytest.raises(FMICallException):
            inst.set("mu", 0.1 + 0.2)
        with pytest.raises(FMICallException):
            inst.set("tau_in", math.nan)
        log = inst.log.text()
        assert "parameter mu is fixed" in log and "(got 0.30000000000000004, ignored)" in log, log
        assert "input tau_in must be a finite number (N.m), got nan" in log, log
    finally:
        inst.close()
