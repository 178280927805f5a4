"""Accuracy and cost of the gear-pair integrator (gearte_physics.dynamics) against a reference.

For the table2 pair, healthy and with a 50 % root crack on pinion tooth 0, at 60, 600 and 1200 rpm,
TE from ``GearPairSimulator`` (h = 1e-4 s) is compared with ``reference_run`` (solve_ivp DOP853,
rtol 1e-10, restarted at every stiffness / friction jump) on the same 1e-4 s grid. Both start from the
same static equilibrium. Error = RMS(TE_sim - TE_ref) / RMS(TE_ref - mean(TE_ref)), in %; target
< 0.1 %.

Load: T_in = 10 N m on the pinion, balanced load T_in Rb2/Rb1 on the gear (constant mean speed): mean
mesh force 353 N, mean mesh deflection (DTE) ~1.3 um, mean TE ~12 um (TE includes the bearings'
deflection along the line of action). Friction mu = 0.05, zeta_mesh = 0.07, 100 stiffness samples per
mesh period. Windows: 0.06 s at 60 rpm (1.1 mesh periods), 0.02 s at 600 rpm, 0.012 s at 1200 rpm.

The centre accelerations are also compared: worst max |error| over max |reference| of ax_p, ay_p,
ax_g, ay_g (informative; they are sensitive to the pinion bearings' overdamped modes).

Cost: wall time of ``step()`` alone and of ``step()`` + ``outputs()`` per 1e-4 s step, in steady
running at each speed (best of 25 blocks of 520 steps, so other processes on the machine inflate it
less); ``step_us`` is the worst speed.

Physics cases (errors, backlash / contact loss, shaft compliance on), same measure against the
reference integrator with every event (stiffness jumps, contact changes, segment relabelling) as a
breakpoint, friction mu = 0.05:

* ``rig-grade6-60rpm``: rig preset (couplings 500 N m/rad), ISO grade 6 (pinion specimen 1, gear 2,
  mounting 3), 60 rpm, 0.3 N m: manufacturing errors, tip-corner contacts switching, 0.1 s;
* ``rig-grade6-600rpm``: the same at 600 rpm and 10 N m, 0.02 s;
* ``rig-free-flight``: rig, rigid shafts, no load, started inside the backlash moving towards the back
  flank at 0.05 m/s: free flight and the back-flank impact, 3 ms;
* ``table2-broken-600rpm``: table2, broken tooth, 600 rpm, 10 N m: separations and impacts, 0.01 s.

Run: ``python benchmarks/dynamics_accuracy.py``. Ends with one JSON line.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from gearte_physics.dynamics import GearPairParameters, GearPairSimulator  # noqa: E402
from gearte_physics.reference import reference_run  # noqa: E402

H = 1e-4
T_IN = 10.0
MU = 0.05
CASES = [(60, 0.06), (600, 0.02), (1200, 0.012)]
FAULTS = ["healthy", "crack:50"]


def te_error_pct(params, speed_rpm, t_end):
    om = speed_rpm * 2 * math.pi / 60
    tl = T_IN * params.base_radius_gear_m / params.base_radius_pinion_m
    t0 = time.perf_counter()
    ref = reference_run(params, om, T_IN, tl, t_end_s=t_end, output_interval_s=H)
    t_ref = time.perf_counter() - t0
    sim = GearPairSimulator(params, H)
    sim.initialise(om, T_IN, tl)
    out = sim.record(T_IN, tl, len(ref["TE"]) - 1, H)
    err = out["TE"] - ref["TE"]
    fl = ref["TE"] - ref["TE"].mean()
    acc = max(float(np.max(np.abs(out[k] - ref[k])) / np.max(np.abs(ref[k])))
              for k in ("ax_p", "ay_p", "ax_g", "ay_g"))
    return (100 * math.sqrt(np.mean(err ** 2) / np.mean(fl ** 2)), float(np.sqrt(np.mean(fl ** 2))),
            t_ref, 100 * acc)


PHYSICS_CASES = {
    "rig-grade6-60rpm": (dict(preset="rig", fault="healthy", accuracy_grade=6, pinion_specimen=1,
                              gear_specimen=2, mounting=3), 60, 0.3, 0.1, {}),
    "rig-grade6-600rpm": (dict(preset="rig", fault="healthy", accuracy_grade=6, pinion_specimen=1,
                               gear_specimen=2, mounting=3), 600, 10.0, 0.02, {}),
    "rig-free-flight": (dict(preset="rig", fault="healthy", k_shaft_in_Nm_per_rad=0.0,
                             k_shaft_out_Nm_per_rad=0.0), 600, 0.0, 0.003, "flight"),
    "table2-broken-600rpm": (dict(preset="table2", fault="broken"), 600, 10.0, 0.01, {}),
}


def physics_case(name):
    kw, speed, t_in, t_end, extra = PHYSICS_CASES[name]
    kw = dict(kw)
    params = GearPairParameters.from_preset(kw.pop("preset"), kw.pop("fault"), mu=MU, **kw)
    om = speed * 2 * math.pi / 60
    tl = t_in * params.base_radius_gear_m / params.base_radius_pinion_m
    init = {}
    if extra == "flight":
        init = dict(te_offset_m=-0.2 * params.backlash_m, te_rate_m_s=-0.05)
    t0 = time.perf_counter()
    ref = reference_run(params, om, t_in, tl, t_end_s=t_end, output_interval_s=H, **init)
    t_ref = time.perf_counter() - t0
    sim = GearPairSimulator(params, H)
    sim.initialise(om, t_in, tl, **init)
    t0 = time.perf_counter()
    out = sim.record(t_in, tl, len(ref["TE"]) - 1, H)
    us = (time.perf_counter() - t0) / (len(ref["TE"]) - 1) * 1e6
    err = out["TE"] - ref["TE"]
    fl = ref["TE"] - ref["TE"].mean()
    return dict(case=name, te_rms_error_pct=round(100 * math.sqrt(np.mean(err ** 2) / np.mean(fl ** 2)), 5),
                te_fluct_rms_m=float(np.sqrt(np.mean(fl ** 2))), reference_events=int(len(ref["events"])),
                contact_values=sorted(set(float(c) for c in ref["contact"])),
                contact_agreement=float(np.mean(out["contact"] == ref["contact"])),
                step_outputs_us=round(us, 1), reference_s=round(t_ref, 1))


def step_cost_us(params, speed_rpm, with_outputs):
    om = speed_rpm * 2 * math.pi / 60
    tl = T_IN * params.base_radius_gear_m / params.base_radius_pinion_m
    sim = GearPairSimulator(params, H)
    sim.initialise(om, T_IN, tl)
    for _ in range(200):
        sim.step(T_IN, tl, H)
    best = float("inf")
    step, outputs = sim.step, sim.outputs
    n = 520                  # a whole number of mesh periods at 1200 rpm (20 x 26 steps)
    for _ in range(25):
        t0 = time.perf_counter()
        if with_outputs:
            for _ in range(n):
                step(T_IN, tl, H)
                outputs()
        else:
            for _ in range(n):
                step(T_IN, tl, H)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def main() -> int:
    rows = []
    t_start = time.perf_counter()
    for fault in FAULTS:
        t0 = time.perf_counter()
        params = GearPairParameters.from_preset("table2", fault, mu=MU)
        t_params = time.perf_counter() - t0
        t0 = time.perf_counter()
        GearPairSimulator(params, H)
        t_tables = time.perf_counter() - t0
        print(f"{fault}: parameters + stiffness {t_params:.2f} s, simulator tables {t_tables:.2f} s")
        for speed, t_end in CASES:
            pct, fl, t_ref, acc_pct = te_error_pct(params, speed, t_end)
            us = step_cost_us(params, speed, False)
            us_out = step_cost_us(params, speed, True)
            rows.append(dict(fault=fault, rpm=speed, te_rms_error_pct=round(pct, 5),
                             accel_max_error_pct_of_max=round(acc_pct, 3),
                             te_fluct_rms_m=fl, step_us=round(us, 2), step_outputs_us=round(us_out, 2)))
            print(f"  {speed:5d} rpm: TE error {pct:.4f} % of fluctuating RMS {fl:.3e} m "
                  f"(reference {t_ref:.1f} s); accelerations max error {acc_pct:.2f} % of max; "
                  f"step {us:.2f} us, step+outputs {us_out:.2f} us")
    phys = []
    for name in PHYSICS_CASES:
        r = physics_case(name)
        phys.append(r)
        print(f"  {name}: TE error {r['te_rms_error_pct']:.4f} % of fluctuating RMS {r['te_fluct_rms_m']:.3e} m, "
              f"{r['reference_events']} contact events in the reference, contact {r['contact_values']}, "
              f"contact agreement {100 * r['contact_agreement']:.1f} %, step+outputs {r['step_outputs_us']} us")
    worst = max(r["te_rms_error_pct"] for r in rows)
    worst_phys = max(r["te_rms_error_pct"] for r in phys)
    step_us = max(r["step_us"] for r in rows)
    ok = worst < 0.1
    print(f"worst TE error {worst:.4f} % (target < 0.1 %: {'met' if ok else 'MISSED'}); physics cases "
          f"worst {worst_phys:.4f} %; worst step() {step_us:.2f} us; total {time.perf_counter() - t_start:.0f} s")
    print(json.dumps(dict(benchmark="dynamics_accuracy", te_rms_error_pct=worst, step_us=step_us,
                          step_outputs_us=max(r["step_outputs_us"] for r in rows),
                          physics_te_rms_error_pct=worst_phys, physics_cases=phys,
                          target_te_rms_error_pct=0.1, load_Nm=T_IN, mu=MU, cases=rows)))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
