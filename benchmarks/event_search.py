#!/usr/bin/env python3
"""Benchmark: the careful path's contact-event search of this tree's step kernel against another
revision's, on the rig case of benchmarks/rig.py, in one run.

    python benchmarks/event_search.py [--against REV] [--sim-s 4.2] [--rounds 20] [--steps 2000]

Case: ``rig_parameters(fault="crack", load_Nm=10)``, 600 rpm, h = 1e-4 s, the rig's housing chain
(37 states); grade 7 adds :data:`rig.GRADE7`. The GearPair's inputs are the torques it gets in the
rig (recorded once from a rig run on the pythonfmu FMUs, C loop), fed open loop to Python
``GearPairSimulator``s stepped by the compiled kernel's ``gk_step``, one simulator per kernel build:
the kernel of this tree and that of ``--against`` (its ``fmu_src/gearte_physics/_kernel`` sources
taken with ``git show``), each compiled here as ``build.sh`` does (needs gcc and git).

1. Counts, ``--sim-s`` from ``initialise`` (the 0.2-s settle included), on builds with
   ``-DGK_COUNT_EVENTS`` (the kernel's counters; the shipped library has none), the tables built by
   a first run: contact events located (a root bracketed), trial advances per event, Taylor series
   of the interpolated matrix, matrix-vector products of the careful path.
2. CPU µs per ``gk_step`` (through ctypes, minus an empty call), the fastest of ``--rounds``
   interleaved rounds of ``--steps`` after a warm-up of 2 s in which the tables are built.
3. Outputs: every GearPair output of the two builds over the same run, after the 0.2-s settle: the
   largest difference relative to the output's RMS (TE, DTE also to their fluctuation's RMS); beside
   it the same for the old build against itself with the input torque one ulp up at every step (how
   far its own rounding moves a run with manufacturing errors, whose events chain).

Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from rig import GRADE7, KernelGear, rig_gear_inputs  # noqa: E402

from cosim.fmus import resolve_fmu_dir  # noqa: E402
from cosim.rig import rig_parameters  # noqa: E402
from cosim.ssp import SSP_NAME, extract_ssp  # noqa: E402

KERNEL_DIR = "fmu_src/gearte_physics/_kernel"
H = 1e-4
SETTLE_S = 0.2
WARMUP_S = 2.0


def kernel_sources(dest: Path, rev: str | None) -> Path:
    """The kernel folder's C sources of git revision ``rev`` (None: this tree's) in ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    src = ROOT / KERNEL_DIR
    for f in sorted(src.iterdir()):
        if f.suffix not in (".c", ".h"):
            continue
        if rev is None:
            data = f.read_bytes()
        else:
            data = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{KERNEL_DIR}/{f.name}"], check=True,
                                  capture_output=True).stdout
        (dest / f.name).write_bytes(data)
    return dest


def build(src: Path, out: Path, counting: bool) -> Path:
    """Compile the kernel library from ``src`` with build.sh's flags (the counters if ``counting``)."""
    cs = sorted(str(p) for p in src.glob("*.c"))
    cmd = ["gcc", "-std=c99", "-O3", "-fPIC", "-shared", "-ffp-contract=off", "-o", str(out), *cs, "-lm"]
    if counting:
        cmd.insert(1, "-DGK_COUNT_EVENTS")
    subprocess.run(cmd, check=True, capture_output=True)
    lib = ctypes.CDLL(str(out))
    lib.gk_step.restype = ctypes.c_int64
    lib.gk_step.argtypes = [ctypes.c_void_p]
    if counting:
        if not hasattr(lib, "gk_event_counts"):
            raise RuntimeError(f"{src}: the kernel has no event counters (gk_event_counts)")
        lib.gk_event_counts.restype = ctypes.POINTER(ctypes.c_int64)
    return lib


def simulator(grade: int, lib, inputs) -> KernelGear:
    """The case's simulator with ``gk_step`` taken from ``lib`` (the same model and tables)."""
    values = rig_parameters(fault="crack", load_Nm=10, **(GRADE7 if grade == 7 else {}))
    kg = KernelGear(values, inputs[0][0], inputs[1][0])
    kg.sim._kstep = lib.gk_step
    return kg


def counts(grade: int, lib, inputs, n: int) -> dict:
    """Run ``n`` steps on a counting build; its counters (gk_event_counts), counted on a second run
    of the same case, the process's tables built by the first: a substep that needs tables not built
    yet is run again after Python builds them, and its events are located again."""
    p = lib.gk_event_counts()
    for run in range(2):
        for i in range(32):
            p[i] = 0
        kg = simulator(grade, lib, inputs)
        for k in range(n):
            kg.sim.step(inputs[0][k], inputs[1][k], H)
    ev, tr = p[0], p[1]
    return {"events": ev, "trials": tr, "trials_per_event": tr / ev if ev else 0.0, "taylor_series": p[2],
            "careful_matvecs": p[3], "most_trials": max((k for k in range(28) if p[4 + k]), default=0)}


def outputs_run(grade: int, lib, inputs, n: int) -> np.ndarray:
    kg = simulator(grade, lib, inputs)
    sim = kg.sim
    names = None
    rows = []
    for k in range(n):
        sim.step(inputs[0][k], inputs[1][k], H)
        o = sim.outputs()
        if names is None:
            names = list(o)
        rows.append([float(o[m]) for m in names])
    return names, np.array(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", default="59142e9", help="git revision of the kernel compared (default: the "
                    "last one with the Illinois search, with the event counters)")
    ap.add_argument("--sim-s", type=float, default=4.2, help="simulated seconds of the count and output runs")
    ap.add_argument("--rounds", type=int, default=20, help="interleaved timing rounds (fastest)")
    ap.add_argument("--steps", type=int, default=2000, help="steps per timing round")
    args = ap.parse_args(argv)
    n = int(round(args.sim_s / H))
    warm = int(round(WARMUP_S / H))
    n_in = max(n, warm + args.rounds * args.steps)
    load0 = os.getloadavg()
    py_dir = resolve_fmu_dir(None, build="pythonfmu")
    topology, fmus = extract_ssp(py_dir / SSP_NAME)
    inputs = {}
    for g in (0, 7):
        vals = rig_parameters(fault="crack", load_Nm=10, **(GRADE7 if g == 7 else {}))
        inputs[g] = rig_gear_inputs(topology, fmus, vals, n_in)
    fig: dict = {"benchmark": "event_search", "against": args.against, "sim_s": args.sim_s, "step_s": H,
                 "case": "rig crack 10 N.m 600 rpm, housing chain", "grade7": GRADE7}
    with tempfile.TemporaryDirectory(prefix="gearte_evt_") as tmp:
        tmp = Path(tmp)
        libs = {}
        for name, rev in (("old", args.against), ("new", None)):
            src = kernel_sources(tmp / name, rev)
            libs[name] = build(src, tmp / f"{name}.so", False)
            libs[name + "_count"] = build(src, tmp / f"{name}_count.so", True)
        # 1. counts
        fig["counts"] = {f"grade {g}": {b: counts(g, libs[b + "_count"], inputs[g], n) for b in ("old", "new")}
                         for g in (0, 7)}
        for case, c in fig["counts"].items():
            o, w = c["old"], c["new"]
            print(f"{case}: events {o['events']} / {w['events']}, trial advances per event {o['trials_per_event']:.2f}"
                  f" / {w['trials_per_event']:.2f} (most {o['most_trials']} / {w['most_trials']}), Taylor series "
                  f"{o['taylor_series']} / {w['taylor_series']}, careful-path products {o['careful_matvecs']} / "
                  f"{w['careful_matvecs']} (old / new, {args.sim_s:g} s)")
        # 2. CPU per gk_step, interleaved rounds
        fig["gk_step_us"] = {}
        for g in (0, 7):
            sims = {b: simulator(g, libs[b], inputs[g]) for b in ("old", "new")}
            ti, tl = inputs[g]
            for s in sims.values():
                s.warm(ti[:warm], tl[:warm])
            t = {"old": [], "new": [], "call": []}
            for r in range(args.rounds):
                a = ti[warm + r * args.steps:warm + (r + 1) * args.steps]
                b = tl[warm + r * args.steps:warm + (r + 1) * args.steps]
                for name in (("old", "new") if r % 2 == 0 else ("new", "old")):
                    t[name].append(sims[name].run(a, b))
                t["call"].append(sims["old"].run_call_floor(a, b))
            us = {k: 1e6 * min(v) / args.steps for k, v in t.items()}
            fig["gk_step_us"][f"grade {g}"] = {"old": us["old"] - us["call"], "new": us["new"] - us["call"],
                                               "ctypes_call": us["call"],
                                               "old_over_new": (us["old"] - us["call"]) / (us["new"] - us["call"])}
            f = fig["gk_step_us"][f"grade {g}"]
            print(f"grade {g}: CPU us per gk_step (minus an empty call {us['call']:.2f}) old {f['old']:.2f}, new "
                  f"{f['new']:.2f}: {f['old_over_new']:.3f}x (fastest of {args.rounds} interleaved rounds x "
                  f"{args.steps} steps after {WARMUP_S:g} s)")
        # 3. outputs, old against new
        fig["outputs"] = {}
        s0 = int(round(SETTLE_S / H))

        def compare(names, yo, yn) -> dict:
            rel = {}
            for j, m in enumerate(names):
                rms = float(np.sqrt(np.mean(yo[:, j] ** 2)))
                d = float(np.max(np.abs(yn[:, j] - yo[:, j])))
                rel[m] = d / rms if rms > 0 else (0.0 if d == 0 else float("inf"))
            fl = {m: float(np.max(np.abs(yn[:, names.index(m)] - yo[:, names.index(m)])) /
                           np.std(yo[:, names.index(m)])) for m in ("TE", "DTE")}
            worst = max((m for m in names if m != "contact"), key=lambda m: rel[m])
            steps_contact = int(np.sum(yn[:, names.index("contact")] != yo[:, names.index("contact")]))
            return {"max_diff_over_rms": rel, "TE_DTE_max_diff_over_fluctuation_rms": fl, "worst": worst,
                    "steps_with_other_contact": steps_contact, "steps": len(yo)}

        for g in (0, 7):
            names, yo = outputs_run(g, libs["old"], inputs[g], n)
            _, yn = outputs_run(g, libs["new"], inputs[g], n)
            # the old build's own sensitivity: its run with the input torque one ulp up at every step
            nudged = ([float(np.nextafter(x, np.inf)) for x in inputs[g][0]], inputs[g][1])
            _, yu = outputs_run(g, libs["old"], nudged, n)
            c = fig["outputs"][f"grade {g}"] = compare(names, yo[s0:], yn[s0:])
            u = c["old_nudged_one_ulp"] = compare(names, yo[s0:], yu[s0:])
            rel, fl, worst = c["max_diff_over_rms"], c["TE_DTE_max_diff_over_fluctuation_rms"], c["worst"]
            print(f"grade {g}: outputs new against old over {args.sim_s - SETTLE_S:g} s after the settle: max |diff| "
                  f"/ RMS: TE {rel['TE']:.1e}, DTE {rel['DTE']:.1e} (/ fluctuation RMS {fl['TE']:.1e}, "
                  f"{fl['DTE']:.1e}), largest {worst} {rel[worst]:.1e}; steps with another contact state "
                  f"{c['steps_with_other_contact']} of {c['steps']}. The old build against itself with the input "
                  f"torque one ulp up: TE {u['max_diff_over_rms']['TE']:.1e}, largest {u['worst']} "
                  f"{u['max_diff_over_rms'][u['worst']]:.1e}, other contact {u['steps_with_other_contact']}")
    load1 = os.getloadavg()
    fig["load_average"] = {"start": list(load0), "end": list(load1)}
    print(f"load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end")
    print(json.dumps(fig))
    return 0


if __name__ == "__main__":
    sys.exit(main())
