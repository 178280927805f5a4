"""Facts about the unilateral mesh (contact loss, backlash), the bearings, the drive-line torsion, the
manufacturing errors and the observer hook of the gear-pair dynamics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gearte_physics.dynamics import OUTPUT_NAMES, GearPairParameters, GearPairSimulator
from gearte_physics.presets import TABLE2_PAPER_BEARING_DAMPING_NS_PER_M, get_preset
from gearte_physics.reference import reference_run

H = 1e-4
DATA = Path(__file__).resolve().parent / "data"


def rpm(x):
    return x * 2 * math.pi / 60


def balanced(p, tau_in):
    return tau_in * p.base_radius_gear_m / p.base_radius_pinion_m


# ---- the previous model is a special case ---------------------------------------------------------
def test_previous_references_are_reproduced_by_the_reference_integrator():
    """Grade 0, rigid shafts, Table 2's paper bearing damping and disc masses, a loaded case that never
    separates: the reference integrator gives the previous reference result (the CSV made with these
    values by the same integrator, tests/data) within the integrator's own scatter.

    Why the tolerance holds on any machine: the CSV and this run are both ``solve_ivp`` DOP853
    solutions at rtol 1e-10 (atol 1e-10 of each state's scale: 1e-16 m for displacements), about
    3700 steps in 8 pieces over the 0.02 s. Each step's local error is held below ~6e-16 m (atol +
    rtol x 5.4e-6 m), so two solutions whose step sequences differ (any last-bit change in a BLAS,
    libm or SIMD result on the way changes it) drift apart by up to ~sqrt(3700) x 6e-16 = 4e-14 m:
    measured 1.4e-14 m in DTE on x86-64 machines other than the one that wrote the CSV (5e-9 of
    DTE's range, as DTE = TE + y_p - y_g carries TE's absolute error). That scatter is measured here, on the machine running the test, by
    perturbing the step sequence: the runs at rtol 1e-9 and 1e-11 differ from the rtol-1e-10 one by
    ``e`` per output (largest deviation over time). The CSV is one more such solution, so
    ``|run - CSV| <= 10 e`` per output (measured: at most 2.4 e, in TE and the angles). A change of
    the model shows far above that (``e`` is ~1e-9 of each output's range; 2e-5 for the pinion's
    bearing acceleration, which its stiff bearing mode amplifies).
    """
    t2 = get_preset("table2")
    old = dict(mass_pinion_kg=t2.pair.pinion.disc_mass_kg(t2.density_kg_per_m3),
               mass_gear_kg=t2.pair.gear.disc_mass_kg(t2.density_kg_per_m3),
               bearing_damping_Ns_per_m=TABLE2_PAPER_BEARING_DAMPING_NS_PER_M)
    p = GearPairParameters.from_preset("table2", "healthy", mu=0.0, points_per_mesh=100, **old)
    ref = np.genfromtxt(DATA / "GearPair_healthy_ref_paper_bearings.csv", delimiter=",", names=True)
    runs = {rtol: reference_run(p, 20 * math.pi, 10.0, 10.0 * 48 / 19, t_end_s=0.02, output_interval_s=H,
                                rtol=rtol) for rtol in (1e-9, 1e-10, 1e-11)}
    out = runs[1e-10]
    assert np.all(out["contact"] == 1)
    for name in ref.dtype.names[1:]:
        e = max(float(np.abs(runs[r][name] - out[name]).max()) for r in (1e-9, 1e-11))
        d = float(np.abs(out[name] - ref[name]).max())
        assert d <= 10 * e, f"{name}: max |run - CSV| {d:.3e}, integrator scatter {e:.3e}"


# ---- contact ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def broken_600():
    p = GearPairParameters.from_preset("table2", "broken", mu=0.05)
    sim = GearPairSimulator(p, H)
    sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
    return p, sim.record(10.0, balanced(p, 10.0), 1000, H)


def test_broken_tooth_separates_and_recontacts_without_tension(broken_600):
    _, out = broken_600
    c, F = out["contact"], out["F_mesh"]
    assert set(np.unique(c)) <= {-1.0, 0.0, 1.0}
    assert np.any(c == 0) and np.any(c == 1)
    changes = np.flatnonzero(np.diff(c) != 0)
    assert changes.size >= 4                      # separations and re-contacts, every revolution
    assert np.all(F[c == 1] >= 0.0) and np.all(F[c == 0] == 0.0) and np.all(F[c == -1] <= 0.0)
    assert np.all(out["k_mesh"][c == 0] == 0.0)


def test_no_tension_on_the_rig_with_grade_7_errors_at_light_load():
    p = GearPairParameters.from_preset("rig", "healthy", mu=0.05, accuracy_grade=7, pinion_specimen=3,
                                       gear_specimen=4, mounting=1)
    sim = GearPairSimulator(p, H)
    sim.initialise(rpm(600), 0.3, balanced(p, 0.3))
    out = sim.record(0.3, balanced(p, 0.3), 300, H)
    c, F = out["contact"], out["F_mesh"]
    assert np.any(c == 0) and np.any(c == 1) and np.count_nonzero(np.diff(c)) >= 4
    assert np.all(F[c == 1] >= 0.0) and np.all(F[c == 0] == 0.0)


def test_free_flight_reaches_the_back_flank_at_the_analytic_time():
    """No load, the pinion started inside the backlash moving towards the back flank: free flight
    DTE(t) = -s - v t (no mesh force, bearings unloaded) until DTE = -b, i.e. t = (b - s) / v."""
    p = GearPairParameters.from_preset("rig", "healthy", mu=0.0, k_shaft_in_Nm_per_rad=0.0,
                                       k_shaft_out_Nm_per_rad=0.0)
    b = p.backlash_m
    s, v = 0.2 * b, 0.05                      # m, m/s
    t_hit = (b - s) / v                       # 1.49 ms
    kw = dict(te_offset_m=-s, te_rate_m_s=-v)
    ref = reference_run(p, rpm(600), 0.0, 0.0, t_end_s=2e-3, output_interval_s=H, **kw)
    assert ref["events"][0] == pytest.approx(t_hit, rel=1e-9)
    sim = GearPairSimulator(p, H)
    sim.initialise(rpm(600), 0.0, 0.0, **kw)
    out = sim.record(0.0, 0.0, 20, H)
    t = np.arange(21) * H
    before = t < t_hit
    np.testing.assert_allclose(out["DTE"][before], -s - v * t[before], rtol=0, atol=1e-12 * b)
    assert np.all(out["contact"][before] == 0) and np.all(out["F_mesh"][before] == 0)
    k = int(np.argmax(~before))               # the first sample after the impact
    assert out["contact"][k] == -1 and out["F_mesh"][k] < 0
    # after the impact the simulator follows the reference (impact located within the step)
    fl = np.abs(ref["DTE"] + s + v * t).max()
    assert np.abs(out["DTE"] - ref["DTE"]).max() < 1e-3 * fl


def test_energy_balance_holds_through_impacts():
    p = GearPairParameters.from_preset("table2", "broken", mu=0.05)
    n = int(round(1.3 * p.model.P / (rpm(600) * H)))
    sim = GearPairSimulator(p, H, track_energy=True)
    sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
    c = []
    for _ in range(n):
        sim.step(10.0, balanced(p, 10.0), H)
        c.append(sim.outputs()["contact"])
    assert 0.0 in c
    e = sim.energy()
    resid, diss = sim.energy_residual()
    assert e["contact_loss"] != 0.0
    assert abs(resid) < 1e-5 * diss, (resid, diss)


# ---- bearings -----------------------------------------------------------------------------------
K_GRID = np.logspace(4, 13, 4)                 # N/m: the declared range (0, 1e13] of k_bearing
C_GRID = np.r_[0.0, np.logspace(0, 8, 3)]      # N s/m: the declared range [0, 1e8] of c_bearing


@pytest.mark.parametrize("kb", K_GRID)
@pytest.mark.parametrize("cb", C_GRID)
def test_bearing_sweep_runs_with_finite_outputs(kb, cb):
    """Every grid point runs with finite outputs but the corner k = 1e13 N/m, c = 1e8 N s/m: there both
    overdamped bearings' slow rates k/c = 1e5 1/s (above 5/h = 5e4) are the same for the pinion and the
    gear (k/c does not depend on the mass), four degenerate stiff modes whose projection cannot be
    built: refused (StiffModesError) naming the slow rate's way out."""
    from gearte_physics.errors import StiffModesError

    p = GearPairParameters.from_preset("table2", "healthy", points_per_mesh=20,
                                       bearing_stiffness_N_per_m=float(kb), bearing_damping_Ns_per_m=float(cb))
    if (kb, cb) == (K_GRID[-1], C_GRID[-1]):
        with pytest.raises(StiffModesError, match=r"rates 1\.96e\+08 and 1e\+05 1/s.*slow rate ~k/c by less bearing"):
            GearPairSimulator(p, H)
        return
    sim = GearPairSimulator(p, H)
    sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
    out = sim.record(10.0, balanced(p, 10.0), 200, H)
    assert all(np.all(np.isfinite(out[k])) for k in OUTPUT_NAMES)


# ---- overdamped bearing modes at a segment crossing --------------------------------------------------
#: a 1 g pinion and a 2 g gear on 1e7 N s/m bearings (the FMU's range ends): real modes of -c/m = -1e10
#: and -5e9 1/s. A contact event inside the piece that crosses a segment boundary changes the speed, the
#: Newton correction of the crossing comes out negative (-54 ns for table2, grade 7, specimens 12), and a
#: step back over such a mode is exp(537): it overflowed to NaN ("cannot convert float NaN to integer").
#: (Equal masses make the pinion's and the gear's modes degenerate: refused, EQUAL_OVERDAMPED below.)
OVERDAMPED = dict(mass_pinion_kg=1e-3, mass_gear_kg=2e-3, bearing_damping_Ns_per_m=1e7)
#: 1 g masses on both: the stiff modes' slow-manifold projection cannot be built (degenerate eigenvalues)
EQUAL_OVERDAMPED = dict(mass_pinion_kg=1e-3, mass_gear_kg=1e-3, bearing_damping_Ns_per_m=1e7)


def _count_replays(monkeypatch):
    """A list that grows by one at every forward re-propagation of a crossing piece over stiff modes."""
    from gearte_physics import stepping
    calls = []
    restore = stepping.Stepper._restore_careful_state

    def counted(self, saved):
        calls.append(self._time)
        return restore(self, saved)
    monkeypatch.setattr(stepping.Stepper, "_restore_careful_state", counted)
    return calls


@pytest.fixture(scope="module")
def overdamped_grade7():
    """table2 with OVERDAMPED bearings, grade 7, specimens and mounting 12, 10 N.m; its reference
    integration (Radau: the explicit DOP853 cannot take a 1e10 1/s mode) over 7 ms."""
    p = GearPairParameters.from_preset("table2", "healthy", accuracy_grade=7, pinion_specimen=12, gear_specimen=12,
                                       mounting=12, **OVERDAMPED)
    ref = reference_run(p, rpm(600), 10.0, balanced(p, 10.0), t_end_s=7e-3, output_interval_s=H, method="Radau")
    return p, ref


@pytest.mark.parametrize("use_kernel", [True, False])
def test_overdamped_bearings_cross_a_segment_after_an_impact_as_the_reference(overdamped_grade7, monkeypatch,
                                                                           use_kernel):
    """The review's case: the crossing at 5.2 ms follows a contact event inside its piece; the piece is
    re-propagated forward (the compiled kernel hands such tables back to Python), every output stays
    finite, and TE follows the reference integration as closely as the simulator does on the nominal
    pair: RMS error below 1e-3 of TE's RMS fluctuation (test_dynamics.py's accuracy bound; here 6.4e-4,
    most of it from the impacts at 5.1-5.6 ms, where the second-order excitation polynomial and the
    interpolated tables meet a rattle). Radau's own scatter (rtol 1e-9 against 1e-10) is 1e-9 of TE's
    range, far below. Before the fix the run raised ValueError at the crossing."""
    p, ref = overdamped_grade7
    replays = _count_replays(monkeypatch)
    sim = GearPairSimulator(p, H, use_kernel=use_kernel)
    sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
    out = sim.record(10.0, balanced(p, 10.0), len(ref["TE"]) - 1, H)
    assert replays and all(5.2e-3 - 1e-9 < t < 5.3e-3 for t in replays), replays
    assert all(np.all(np.isfinite(out[k])) for k in OUTPUT_NAMES)
    err = out["TE"] - ref["TE"]
    fl = ref["TE"] - ref["TE"].mean()
    assert np.sqrt(np.mean(err ** 2)) < 1e-3 * np.sqrt(np.mean(fl ** 2))
    # the pinion angle (the crossing's own variable) to 1e-6 of its travel
    assert np.max(np.abs(out["theta_p"] - ref["theta_p"])) < 1e-6 * np.ptp(ref["theta_p"])


def test_forward_replay_equals_the_backward_step_where_that_is_well_conditioned(monkeypatch):
    """Where a step back is harmless (table2's original bearing damping 1.8e5 N s/m: stiff modes of
    ~5e5 1/s, |r| omega_max far below 1) the forward re-propagation of the crossing piece (forced by
    _BACKWARD_X_MAX = 0) gives the backward step's state: the re-located contact event lands within
    _EVENT_TOL_S (1e-13 s) of its root in both, so the states differ by at most 2e-13 s times the state's
    rate (plus 1e-12 of each state's scale for rounding) at the crossing and the 40 steps after it
    (observed: 0.37 of that bound)."""
    from gearte_physics import stepping
    p = GearPairParameters.from_preset("table2", "healthy", bearing_damping_Ns_per_m=TABLE2_PAPER_BEARING_DAMPING_NS_PER_M,
                                       accuracy_grade=7, pinion_specimen=2, gear_specimen=2, mounting=2)
    n, runs, counts, x_default = p.model.n, {}, {}, stepping._BACKWARD_X_MAX
    for x_max in (x_default, 0.0):
        monkeypatch.setattr(stepping, "_BACKWARD_X_MAX", x_max)
        replays = _count_replays(monkeypatch)
        sim = GearPairSimulator(p, H, use_kernel=False)
        sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
        states = []
        for k in range(197):
            if k == 157:          # the step that crosses at 15.7 ms, after a contact event
                tab = sim._tab
                i, _w = sim._cell(tab, sim._z[5])
                rate = np.abs(tab.A[i] @ sim._z)
            sim.step(10.0, balanced(p, 10.0), H)
            states.append(sim.get_state()[:n].copy())
        runs[x_max], counts[x_max] = np.array(states[156:]), len(replays)
    assert counts == {x_default: 0, 0.0: 2}
    bound = 1e-12 * p.model.scale + 2 * stepping._EVENT_TOL_S * rate
    diff = np.abs(runs[x_default] - runs[0.0])
    assert np.any(diff > 0) and np.all(diff <= bound), np.max(diff / bound)


def test_forward_replay_keeps_the_energy_balance(monkeypatch):
    """The replay restores the energy book with the rest of the careful path's state: the same
    paper-bearing run with the energy tracked (every backward correction re-propagated, 8 of them)
    books the same energies as with the backward steps, to the power flow through the pair (input
    628 W) times 2e-13 s per replay (each re-located event within _EVENT_TOL_S of its root): a piece
    booked twice would show the work of a whole piece (tens of mJ each, against 0.5 mJ dissipated)."""
    from gearte_physics import stepping
    p = GearPairParameters.from_preset("table2", "healthy", bearing_damping_Ns_per_m=TABLE2_PAPER_BEARING_DAMPING_NS_PER_M,
                                       accuracy_grade=7, pinion_specimen=2, gear_specimen=2, mounting=2)
    books, x_default = {}, stepping._BACKWARD_X_MAX
    for x_max in (x_default, 0.0):
        monkeypatch.setattr(stepping, "_BACKWARD_X_MAX", x_max)
        replays = _count_replays(monkeypatch)
        sim = GearPairSimulator(p, H, track_energy=True)
        sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
        for _ in range(200):
            sim.step(10.0, balanced(p, 10.0), H)
        books[x_max] = (sim.energy(), len(replays))
    (e0, n0), (e1, n1) = books[x_default], books[0.0]
    assert n0 == 0 and n1 >= 4
    tol = n1 * 2 * stepping._EVENT_TOL_S * 10.0 * rpm(600) * 2      # input and output power
    for name in ("input_work", "output_work", "mesh_damping", "bearing_damping", "parametric_work", "stored",
                 "contact_loss"):
        assert abs(e1[name] - e0[name]) <= tol, (name, e1[name] - e0[name], tol)


#: hostile sets around the review's (1 g and 2 g masses on 1e7 N s/m bearings): reverse rotation with
#: friction, the rig, a rattling broken tooth, grade 12 with mu 0.3 at light load; each meets a
#: re-propagated crossing within its steps
HOSTILE_OVERDAMPED = {
    "table2_reverse_mu0.2": (dict(preset="table2", faults="healthy", mu=0.2, accuracy_grade=7, spec=9), -62.83, 10.0, 30),
    "rig_grade7": (dict(preset="rig", faults="healthy", accuracy_grade=7, spec=4), 62.83, 10.0 / 3, 170),
    "table2_broken_0.3Nm": (dict(preset="table2", faults="broken", mu=0.1, accuracy_grade=7, spec=4), 62.83, 0.3, 160),
    "rig_grade12_mu0.3_1Nm": (dict(preset="rig", faults="healthy", mu=0.3, accuracy_grade=12, spec=3), 62.83, 1.0,
                              50),
}


@pytest.mark.parametrize("use_kernel", [True, False])
@pytest.mark.parametrize("case", sorted(HOSTILE_OVERDAMPED))
def test_hostile_overdamped_sets_run_with_finite_outputs(monkeypatch, case, use_kernel):
    """Each set re-propagates a crossing forward (in Python also where the kernel runs the step: it
    hands the careful path of tables with stiff real modes back, projected or not) and keeps every
    output finite."""
    kw, om, tau_in, n = HOSTILE_OVERDAMPED[case]
    kw = dict(kw)
    preset, faults, spec = kw.pop("preset"), kw.pop("faults"), kw.pop("spec")
    p = GearPairParameters.from_preset(preset, faults, pinion_specimen=spec, gear_specimen=spec, mounting=spec,
                                       **OVERDAMPED, **kw)
    replays = _count_replays(monkeypatch)
    sim = GearPairSimulator(p, H, use_kernel=use_kernel)
    sim.initialise(om, tau_in, balanced(p, tau_in))
    out = sim.record(tau_in, balanced(p, tau_in), n, H)
    assert replays
    assert all(np.all(np.isfinite(out[k])) for k in OUTPUT_NAMES)


def test_random_draws_on_overdamped_bearings_run_with_finite_outputs(monkeypatch):
    """The review's random draws (specimens and mounting, grade 7, OVERDAMPED bearings): before the
    forward replay 77 of 96 draws failed within 0.2 s with "cannot convert float NaN to integer"; here
    8 draws of a seeded stream over 0.1 s each (5 of them fail with the step back, _BACKWARD_X_MAX =
    inf) all run with finite outputs, and the replay is what they meet (at least one draw replays)."""
    rng = np.random.default_rng(1)
    replays = _count_replays(monkeypatch)
    for s1, s2, m in rng.integers(0, 1000, (8, 3)).tolist():
        p = GearPairParameters.from_preset("table2", "healthy", accuracy_grade=7, pinion_specimen=s1,
                                           gear_specimen=s2, mounting=m, **OVERDAMPED)
        sim = GearPairSimulator(p, H)
        sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
        out = sim.record(10.0, balanced(p, 10.0), 1000, H)
        assert all(np.all(np.isfinite(out[k])) for k in OUTPUT_NAMES), (s1, s2, m)
    assert replays


@pytest.mark.parametrize("kw", [dict(accuracy_grade=7, pinion_specimen=12, gear_specimen=12, mounting=12),
                                dict(mu=0.2), dict(preset="rig", accuracy_grade=5, mu=0.1)],
                         ids=["table2_grade7", "table2_mu0.2", "rig_grade5_mu0.1"])
def test_stiff_modes_that_cannot_be_projected_are_refused_at_construction(kw):
    """Equal 1 g masses on 1e7 N s/m bearings: the pinion's and the gear's bearing modes are degenerate
    (-c/m = -1e10 1/s for both, split only by the mesh, ~1e-9 of it), so the left and right eigenvectors
    of the stiff modes cannot be paired and their slow-manifold projection cannot be built; without it
    the accelerations came out finite but wrong (ay_p: 92 m/s^2 median error over 7 ms at grade 7 against
    a Radau reference whose RMS is 0.1 m/s^2). GearPairSimulator refuses the model at construction (every contact
    configuration, both directions with friction, checked before a step), with a ValueError naming the
    parameters that make the modes stiff and the way out; the C table core and the numpy definition
    decide the same (stiff real modes in the sample, then the projection)."""
    from gearte_physics.errors import StiffModesError
    from gearte_physics.exact_step import Tables, configurations

    kw = dict(kw)
    preset = kw.pop("preset", "table2")
    p = GearPairParameters.from_preset(preset, "healthy", **EQUAL_OVERDAMPED, **kw)
    with pytest.raises(StiffModesError) as info:
        GearPairSimulator(p, H)
    e = info.value
    assert isinstance(e, ValueError) and e.config in configurations(p.model)
    text = str(e)
    for part in ("stiff modes that cannot be projected", "bearing_damping_pinion_Ns_per_m = 1e+07",
                 "bearing_damping_gear_Ns_per_m = 1e+07", "mass_pinion_kg = 0.001", "mass_gear_kg = 0.001",
                 "zeta_mesh = 0.07", "step h = 0.0001 s", "5/h = 5e+04 1/s", "degenerate eigenvalues",
                 "mass_pinion_kg = 0.001 kg: rates 1e+10 and 6.56 1/s", "allowed: every rate below 5/h",
                 "less bearing damping or larger masses (c below 50 N s/m on the pinion"):
        assert part in text, part
    assert e.rates_per_s and all(abs(r - 1e10) < 1e-3 * 1e10 for r in e.rates_per_s)
    for use_c in (True, False):
        with pytest.raises(StiffModesError):
            Tables(p.model, H, e.direction, e.config, use_c=use_c)
    # the same masses on 10 N s/m bearings (c/m = 1e4 1/s: no stiff mode at 1e-4 s), and a 2 g gear
    # (the pinion's and the gear's modes separate): built
    for other in (dict(EQUAL_OVERDAMPED, bearing_damping_Ns_per_m=10.0), OVERDAMPED):
        GearPairSimulator(GearPairParameters.from_preset(preset, "healthy", **other, **kw), H)


def test_a_stiff_table_met_mid_run_is_refused_not_run_wrong():
    """A step of another length builds tables for it mid-run: where their stiff modes cannot be projected
    the step raises the same StiffModesError, never a silent run without the projection. Equal 1 kg masses
    on 2e4 N s/m bearings (overdamped: c^2 > 4 k m): the fast rates, 1.6e4 1/s, are below 5/h at 1e-4 s
    (built and stepped), above it at 1e-3 s (stiff and degenerate: the step of 1e-3 s is refused)."""
    from gearte_physics.errors import StiffModesError

    p = GearPairParameters.from_preset("table2", "healthy", mass_pinion_kg=1.0, mass_gear_kg=1.0,
                                       bearing_damping_Ns_per_m=2e4)
    sim = GearPairSimulator(p, H)
    sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
    sim.step(10.0, balanced(p, 10.0), H)
    with pytest.raises(StiffModesError, match="step h = 0.001 s"):
        sim.step(10.0, balanced(p, 10.0), 1e-3)


@pytest.mark.parametrize("preset", ["table2", "rig"])
def test_bearing_modes_are_lightly_damped(preset):
    """The modes dominated by the bearings (centre motion) have damping ratios of a few per cent."""
    p = GearPairParameters.from_preset(preset, "healthy", k_shaft_in_Nm_per_rad=0.0, k_shaft_out_Nm_per_rad=0.0)
    mm = p.model
    A = mm.matrices(*(c[0] for c in mm.node_coefficients(3)[0]))
    lam, V = np.linalg.eig(A)
    osc = np.abs(lam.imag) > 1.0
    # the centres' share of the mode's velocities (x', y' of both gears against TE')
    v_c = np.abs(V[6:10]).sum(axis=0)
    centre = v_c / (v_c + np.abs(V[10]) + 1e-300)
    zeta = -lam.real / np.maximum(np.abs(lam), 1e-300)
    sel = osc & (centre > 0.5)
    assert sel.sum() >= 4
    # pure bearing modes at the 1 % of the preset; coupled through the mesh they take on some of its
    # 7 % damping (presets.py lists the values)
    assert np.all((zeta[sel] > 0.005) & (zeta[sel] < 0.12)), zeta[sel]
    assert np.min(zeta[sel]) < 0.02


# ---- drive-line torsion -------------------------------------------------------------------------
def test_shaft_twist_is_torque_over_stiffness_and_outputs_sit_at_the_shaft_ends():
    p = GearPairParameters.from_preset("rig", "healthy")
    assert p.k_shaft_in_Nm_per_rad > 0 and p.k_shaft_out_Nm_per_rad > 0
    sim = GearPairSimulator(p, H)
    T = 2.0
    sim.initialise(rpm(60), T, balanced(p, T))
    out = sim.record(T, balanced(p, T), 400, H)
    twist_in = out["theta_in"] - out["theta_p"]
    twist_out = out["theta_g"] - out["theta_out"]
    np.testing.assert_allclose(twist_in, T / p.k_shaft_in_Nm_per_rad, rtol=0.02)
    np.testing.assert_allclose(twist_out, balanced(p, T) / p.k_shaft_out_Nm_per_rad, rtol=0.02)
    # the same mean speed; the coupling filters the body's mesh-frequency speed ripple from the shaft end
    assert np.mean(out["omega_in"]) == pytest.approx(np.mean(out["omega_p"]), rel=1e-3)
    assert np.std(out["omega_in"]) < 0.5 * np.std(out["omega_p"])
    # table2 is rigid: the shaft ends are the bodies
    q = GearPairParameters.from_preset("table2", "healthy")
    s2 = GearPairSimulator(q, H)
    s2.initialise(rpm(600), 10.0, balanced(q, 10.0))
    o2 = s2.record(10.0, balanced(q, 10.0), 5, H)
    # bit-equal: without shaft compliance the shaft-end outputs are copies of the body states
    assert np.array_equal(o2["theta_in"], o2["theta_p"]) and np.array_equal(o2["omega_out"], o2["omega_g"])


# ---- manufacturing errors -----------------------------------------------------------------------
def _rig_te(spec, n, h=5e-4, grade=6):
    p = GearPairParameters.from_preset("rig", "healthy", accuracy_grade=grade, pinion_specimen=spec,
                                       gear_specimen=1, mounting=0)
    sim = GearPairSimulator(p, h)
    sim.initialise(rpm(60), 0.3, balanced(p, 0.3))
    return p, sim.record(0.3, balanced(p, 0.3), n, h)


def test_grade_6_quasi_static_te_has_both_shaft_orders_and_pitch_size():
    from gearte_physics.iso1328 import total_pitch_tolerance_m
    h = 5e-4
    n = int(round(3.0 / h))                  # one gear revolution = one hunting period of 50/150 at 60 rpm
    p, out = _rig_te(1, n, h)
    pair = p.gear_pair
    Fp = sum(total_pitch_tolerance_m(pair.pinion.module_m, 2 * g.pitch_radius_m, 6) for g in (pair.pinion, pair.gear))
    te = out["TE"][:n]
    assert 0.5 * Fp < np.ptp(te) < 2.0 * Fp, (np.ptp(te), Fp)
    X = np.abs(np.fft.rfft(te - te.mean())) * 2 / n
    f = np.fft.rfftfreq(n, h)                 # bins at gear orders k/3 Hz

    def amp(order_hz):
        return X[int(round(order_hz * 3.0))]
    gear_orders = [amp(k / 3.0) for k in range(1, 76) if k % 3]     # not pinion orders
    pinion_orders = [amp(float(k)) for k in range(1, 26)]
    floor = 1e-3 * np.ptp(te)
    assert f[1] == pytest.approx(1 / 3.0)
    assert np.count_nonzero(np.array(gear_orders) > floor) > 0.8 * len(gear_orders)
    assert np.count_nonzero(np.array(pinion_orders) > floor) > 0.8 * len(pinion_orders)


def test_specimen_numbers_are_physical_gears():
    _, a = _rig_te(1, 400)
    _, b = _rig_te(1, 400)
    _, c = _rig_te(2, 400)
    # bit-equal: the same specimen draws the same errors and runs the same operations, in this process
    assert np.array_equal(a["TE"], b["TE"])
    assert np.abs(a["TE"] - c["TE"]).max() > 1e-6


def test_grade_0_is_perfect_geometry():
    p = GearPairParameters.from_preset("rig", "healthy", accuracy_grade=0, pinion_specimen=5)
    assert p.mesh_errors is None and not p.model.extended


# ---- state save / restore -----------------------------------------------------------------------
def test_state_restore_with_errors_torsion_and_contact_changes():
    p = GearPairParameters.from_preset("rig", "healthy", mu=0.05, accuracy_grade=7, pinion_specimen=3,
                                       gear_specimen=4, mounting=1)
    sim = GearPairSimulator(p, H)
    tl = balanced(p, 0.3)
    sim.initialise(rpm(600), 0.3, tl)
    for _ in range(50):
        sim.step(0.3, tl, H)
    s = sim.get_state()
    first = sim.record(0.3, tl, 60, H)
    sim.set_state(s)
    second = sim.record(0.3, tl, 60, H)
    assert np.count_nonzero(np.diff(first["contact"])) > 0
    for k in OUTPUT_NAMES:
        # bit-equal: a restored state is the saved numbers, stepped by the same operations
        assert np.array_equal(first[k], second[k]), k


# ---- the observer hook --------------------------------------------------------------------------
def test_observer_chain_is_integrated_exactly_with_the_dynamics():
    """A 2nd-order low-pass (2 kHz, zeta 0.7) on F_by_p appended to the state: its output agrees with
    the reference integrator, and at low frequency it passes the bearing force."""
    wn, zt = 2 * math.pi * 2000.0, 0.7
    Ah = np.array([[0.0, 1.0], [-wn * wn, -2 * zt * wn]])
    Bh = np.zeros((2, 4))
    Bh[1, 1] = wn * wn
    Ch = np.array([[1.0, 0.0]])
    p = GearPairParameters.from_preset("table2", "healthy", observer=(Ah, Bh, Ch), points_per_mesh=40)
    sim = GearPairSimulator(p, H)
    sim.initialise(rpm(600), 10.0, balanced(p, 10.0))
    out = sim.record(10.0, balanced(p, 10.0), 100, H)
    assert out["a_housing"][0] == pytest.approx(out["F_by_p"][0], rel=1e-9)     # steady state at start
    ref = reference_run(p, rpm(600), 10.0, balanced(p, 10.0), t_end_s=0.01, output_interval_s=H)
    fl = np.std(ref["a_housing"])
    assert fl > 0
    assert np.sqrt(np.mean((out["a_housing"] - ref["a_housing"]) ** 2)) < 1e-3 * fl
