#!/usr/bin/env python3
"""Benchmark: one simulated second of the rig (GearRig.ssp) at a 1e-4 s step in the project's master.

Beside it, in the same run and with the same master, the same topology and the same recorded
channels, the floor: three EMPTY pythonfmu FMUs with exactly the rig FMUs' interfaces (generated
here from their model descriptions; ``do_step`` returns at once). The floor is what the FMI calls
themselves cost (3 x setReal/doStep/getReal per step through pythonfmu), so the ratio tells how much
the models' own work adds. Both run under the master's default step loop (C; ``GEARTE_RIG_LOOP=python``
for the Python one).

    python benchmarks/rig.py [--fmu-dir build/fmu] [--repeats 5] [--sim-s 1.0] [--all-on] [--builds-only]

``--all-on``: every part of the rig the issues 8 and 9 added is on in GearPair (:data:`ALL_ON`: ISO
grade-7 gears of given specimens and mounting, the housing accelerometer chain; the rig preset's
couplings and backlash are on anyway). Which GearPair step path ran (the compiled kernel or the
Python fallback, ``gearte_physics.kernel.STATUS``) is printed.

Timed: the stepping of ``--sim-s`` simulated seconds (``Master.run``), median of ``--repeats``; the
instantiation/initialisation is reported separately.

Builds and loops, in the same run on the same case: the rig on the pythonfmu FMUs and on the native
ones that exist (``gear-cosim build-fmu --native`` into a temp folder: ServoMotor and PowderBrake
native, GearPair native once it exists; which are native is printed), each under the master's C step
loop (`cosim.rig_loop`) and its Python loop (``loop="python"``): wall and CPU microseconds per step,
the real-time factor (simulated s per wall s), and the ratios native / pythonfmu and C / Python. The
four are timed in interleaved rounds (each round runs every combination once), so they see the same
machine load; medians over ``--repeats`` rounds.

Ends with one JSON line holding ``rig_s_per_sim_s`` and ``floor_s_per_sim_s`` (wall seconds per
simulated second) and ``builds_loops``: per combination ``us_per_step``, ``cpu_us_per_step``,
``real_time_factor``, and the ratios.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim import master as cm  # noqa: E402
from cosim.rig import GEAR_OUTPUTS, TORQUE_CHANNELS, rig_parameters  # noqa: E402
from cosim.ssp import SSP_NAME, extract_ssp  # noqa: E402

#: GearPair values of ``--all-on`` (issue 9: "with every new part on")
ALL_ON = {"accuracy_grade": 7, "pinion_specimen": 1, "gear_specimen": 2, "mounting": 3, "housing": 1}

_PY_TYPES = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String"}


def empty_slave_source(md, class_name: str) -> str:
    """A pythonfmu slave with the same variables as model description ``md`` and an empty step."""
    lines = [
        "from pythonfmu import Fmi2Slave, Real, Integer, Boolean, String",
        "from pythonfmu.enums import Fmi2Causality as C, Fmi2Variability as V, Fmi2Initial as I",
        "",
        f"class {class_name}(Fmi2Slave):",
        "    def __init__(self, **kwargs):",
        "        super().__init__(**kwargs)",
    ]
    for v in md.modelVariables:
        if v.type not in _PY_TYPES:
            continue
        start = v.start
        if v.type == "Real":
            value = repr(float(start)) if start not in (None, "") else "0.0"
        elif v.type == "Integer":
            value = repr(int(start)) if start not in (None, "") else "0"
        elif v.type == "Boolean":
            value = repr(str(start).lower() in ("true", "1")) if start not in (None, "") else "False"
        else:
            value = repr(str(start)) if start is not None else "''"
        lines.append(f"        self.{v.name} = {value}")
        extra = ""
        if v.causality == "output":
            extra = ", initial=I.exact"
        var = v.variability or ("fixed" if v.causality == "parameter" else
                                ("continuous" if v.type == "Real" else "discrete"))
        lines.append(f"        self.register_variable({_PY_TYPES[v.type]}({v.name!r}, causality=C.{v.causality}, "
                     f"variability=V.{var}{extra}))")
    lines += ["", "    def do_step(self, current_time, step_size):", "        return True", ""]
    return "\n".join(lines)


def build_empty_fmus(topology, fmus: dict[str, Path], out_dir: Path) -> dict[str, Path]:
    """Build one empty FMU per component (unique script names), in a child process."""
    from fmpy import read_model_description

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for comp in topology.components:
        md = read_model_description(str(fmus[comp.name]))
        name = f"Empty{md.modelName}"
        script = out_dir / f"{name}.py"
        script.write_text(empty_slave_source(md, name))
        subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(out_dir)],
                       check=True, capture_output=True, text=True)
        paths[comp.name] = out_dir / f"{name}.fmu"
    return paths


def time_master(topology, fmus, record, parameters, n_steps: int, repeats: int) -> tuple[list[float], float]:
    """Wall times of ``Master.run(n_steps)`` (fresh instances each repeat) and the median setup time."""
    runs, setups = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        with cm.Master(topology, fmus, record=record, parameters=parameters) as m:
            m.initialise()
            t1 = time.perf_counter()
            m.run(n_steps)
            t2 = time.perf_counter()
        setups.append(t1 - t0)
        runs.append(t2 - t1)
    return runs, statistics.median(setups)


def build_native_fmus(out_dir: Path) -> tuple[dict[str, Path], list[str]]:
    """``gear-cosim build-fmu --native --out out_dir``: (component -> FMU, names of the native FMUs)."""
    from fmpy import read_model_description

    from cosim.cli import main as cli_main

    if cli_main(["build-fmu", "--native", "--out", str(out_dir)]) != 0:
        raise RuntimeError("gear-cosim build-fmu --native failed")
    topology, fmus = extract_ssp(out_dir / SSP_NAME)
    native = sorted(md.modelName for md in (read_model_description(str(f)) for f in fmus.values())
                    if md.coSimulation.needsExecutionTool is False)
    return fmus, native


def time_builds_and_loops(topology, fmus_by_build, record, parameters, n_steps: int, repeats: int) -> dict:
    """Wall and CPU seconds of ``Master.run(n_steps)`` per (build, loop), interleaved rounds (medians).

    Each combination is run once untimed first (GearPair's transition tables, built once per process
    and model, then shared by every later run of either loop)."""
    combos = [(b, lp) for b in fmus_by_build for lp in ("python", "c")]
    times = {c: ([], []) for c in combos}
    for r in range(repeats + 1):
        for build, loop in combos:
            with cm.Master(topology, fmus_by_build[build], record=record, parameters=parameters, loop=loop) as m:
                if m.loop != loop:
                    raise RuntimeError(f"the {loop} loop was asked for, {m.loop} ran")
                m.initialise()
                w0, c0 = time.perf_counter(), time.process_time()
                m.run(n_steps)
                wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            if r:
                times[(build, loop)][0].append(wall)
                times[(build, loop)][1].append(cpu)
    return {c: (statistics.median(w), statistics.median(p)) for c, (w, p) in times.items()}


def time_fmpy_api_floor(topology, fmus, record, n_steps: int) -> float:
    """The same empty FMUs and coupling driven through FMU2Slave.setReal/doStep/getReal (reference).

    This is how a plain fmpy master pays for the same calls: ctypes arrays built on every call.
    """
    with cm.Master(topology, fmus, record=record) as m:
        m.initialise()
        inst = m._instances
        order = m.order
        plan = []
        for n in order:
            ins = [(inst[n].var(var).valueReference, src, out)
                   for (end, var), (src, out) in m._sources.items() if end == n]
            outs = [inst[n].var(v).valueReference for v in m._blocks[n]]
            plan.append((n, inst[n].fmu, ins, outs))
        values = {n: dict(zip(m._blocks[n], inst[n].fmu.getReal(
            [inst[n].var(v).valueReference for v in m._blocks[n]]))) for n in order}
        h = m.step_s
        t0 = time.perf_counter()
        for k in range(n_steps):
            t = k * h
            for n, fmu, ins, outs in plan:
                fmu.setReal([vr for vr, _, _ in ins], [values[src][out] for _, src, out in ins])
                fmu.doStep(t, h)
                values[n] = dict(zip(m._blocks[n], fmu.getReal(outs)))
        return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", default=str(ROOT / "build" / "fmu"), help="folder with GearRig.ssp")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs of each system (median)")
    ap.add_argument("--sim-s", type=float, default=1.0, help="simulated seconds per run")
    ap.add_argument("--fault", default="crack", help="GearPair fault of the rig run")
    ap.add_argument("--load-nm", type=float, default=10.0, help="brake load, N·m")
    ap.add_argument("--all-on", action="store_true", help="every part on: grade-7 gears, housing chain")
    ap.add_argument("--builds-only", action="store_true",
                    help="only the builds x loops comparison (no empty-FMU floor)")
    args = ap.parse_args(argv)

    ssp = Path(args.fmu_dir) / SSP_NAME
    if not ssp.is_file():
        from cosim.fmus import build_fmus

        build_fmus(args.fmu_dir)
    topology, fmus = extract_ssp(ssp)
    h = topology.step_s
    n_steps = int(round(args.sim_s / h))
    record = [f"gear.{c}" for c in GEAR_OUTPUTS] + list(TORQUE_CHANNELS.values())
    params = rig_parameters(fault=args.fault, load_Nm=args.load_nm, **(ALL_ON if args.all_on else {}))

    figures: dict = {"benchmark": "rig", "sim_s": args.sim_s, "step_s": h, "steps": n_steps,
                     "all_on": args.all_on, "fault": args.fault, "load_Nm": args.load_nm}
    us = 1e6 / n_steps * args.sim_s
    with tempfile.TemporaryDirectory(prefix="gearte_bench_") as tmp:
        native_fmus, native_names = build_native_fmus(Path(tmp) / "native")
        if not args.builds_only:
            empty = build_empty_fmus(topology, fmus, Path(tmp) / "empty")
            # same topology and values (the empty FMUs carry the same variables)
            rig_runs, rig_setup = time_master(topology, fmus, record, params, n_steps, args.repeats)
            floor_runs, floor_setup = time_master(topology, empty, record, params, n_steps, args.repeats)
            # interleave a second round so both see the same machine load
            more_rig, _ = time_master(topology, fmus, record, params, n_steps, max(1, args.repeats // 2))
            more_floor, _ = time_master(topology, empty, record, params, n_steps, max(1, args.repeats // 2))
            fmpy_floor = time_fmpy_api_floor(topology, empty, record, n_steps) / args.sim_s
        builds = time_builds_and_loops(topology, {"pythonfmu": fmus, "native": native_fmus}, record, params,
                                       n_steps, args.repeats)
    status = sorted({m.kernel.STATUS for name, m in list(sys.modules.items())
                     if name.startswith("_gearte_bundled_") and name.endswith("_gearte_physics")
                     and hasattr(m, "kernel")})
    print(f"GearPair step path: {'; '.join(status) or 'unknown'}")
    print(f"rig ({args.fault}, {args.load_nm:g} N·m{', all on: ' + repr(ALL_ON) if args.all_on else ''}), "
          f"{args.sim_s:g} s at h = {h:g} s ({n_steps} steps):")
    if not args.builds_only:
        rig = statistics.median(rig_runs + more_rig) / args.sim_s
        floor = statistics.median(floor_runs + more_floor) / args.sim_s
        print(f"  rig   : {rig:.3f} s per simulated s ({rig * us:.1f} us/step), setup {rig_setup:.2f} s")
        print(f"  floor : {floor:.3f} s per simulated s ({floor * us:.1f} us/step), three empty FMUs, "
              f"setup {floor_setup:.2f} s")
        print(f"  ratio : {rig / floor:.2f} (rig / floor); model work {1e6 * (rig - floor) / n_steps * args.sim_s:.1f} us/step")
        print(f"  (reference: the same empty FMUs through FMU2Slave.setReal/doStep/getReal: {fmpy_floor:.3f} s "
              f"per simulated s; the master calls the C functions directly)")
        figures.update({"rig_s_per_sim_s": round(rig, 4), "floor_s_per_sim_s": round(floor, 4),
                        "ratio": round(rig / floor, 3), "fmpy_api_floor_s_per_sim_s": round(fmpy_floor, 4),
                        "repeats": len(rig_runs + more_rig)})
    print(f"builds x loops (native FMUs: {', '.join(native_names) or 'none'}; medians of {args.repeats} "
          f"interleaved rounds):")
    table = {}
    for (build, loop), (wall, cpu) in builds.items():
        table[f"{build}+{loop}"] = {"us_per_step": round(1e6 * wall / n_steps, 2),
                                    "cpu_us_per_step": round(1e6 * cpu / n_steps, 2),
                                    "real_time_factor": round(args.sim_s / wall, 3)}
        print(f"  {build:>9} FMUs, {loop:>6} loop: {1e6 * wall / n_steps:8.2f} us/step wall, "
              f"{1e6 * cpu / n_steps:8.2f} us/step CPU, real-time factor {args.sim_s / wall:.3f}")
    ratios = {}
    for loop in ("python", "c"):
        ratios[f"native/pythonfmu ({loop} loop)"] = builds[("native", loop)][1] / builds[("pythonfmu", loop)][1]
    for build in ("pythonfmu", "native"):
        ratios[f"c/python ({build} FMUs)"] = builds[(build, "c")][1] / builds[(build, "python")][1]
    ratios["native+c / pythonfmu+python"] = builds[("native", "c")][1] / builds[("pythonfmu", "python")][1]
    for k, v in ratios.items():
        print(f"  CPU ratio {k}: {v:.3f}")
    saved = {b: 1e6 * (builds[(b, "python")][1] - builds[(b, "c")][1]) / n_steps for b in ("pythonfmu", "native")}
    print(f"  the Python loop's own cost (Python - C loop, CPU): {saved['pythonfmu']:.2f} us/step on pythonfmu "
          f"FMUs, {saved['native']:.2f} us/step on the native ones")
    figures.update({"native_fmus": native_names, "builds_loops": table,
                    "cpu_ratios": {k: round(v, 4) for k, v in ratios.items()},
                    "python_loop_cost_us_per_step": {k: round(v, 3) for k, v in saved.items()},
                    "kernel": any(x.startswith("compiled") for x in status)})
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
