#!/usr/bin/env python3
"""Benchmark: batch throughput, a grid of 2 s rig scenarios with sensors and writing, 1 and 2 workers.

    nice python benchmarks/batch.py [--duration 2.0] [--faults healthy,crack,pitting,broken,double-crack] [--seeds 4]

Each run is a real `cosim.batch.run_batch` (spawned worker processes, the rig FMUs, encoders and
accelerometer, the `.npz` files and the manifest written atomically), into a fresh folder, in one
process and one machine state:

1. one worker, the grid at ``--duration`` s;
2. one worker, the same grid at 0.2 s: with (1), a straight line wall = fixed + slope x simulated s
   per scenario gives the fixed cost per scenario (worker start, FMU instantiation, the GearPair
   transition tables for a new fault, sensors, writing, amortised) and the marginal cost per
   simulated second;
3. two workers, scenarios handed out with model affinity (`cosim.batch`: a worker gets a scenario
   whose GearPair model it already built, so the tables are built once per fault, not per worker);
4. two workers, plain first-come scheduling (what the batch did before), for comparison;
5. one worker, a single 0.01 s scenario: the batch's start (spawning the worker, its imports of
   numpy, scipy.signal and fmpy, extracting the SSP, instantiating the FMUs, one fault's tables),
   a serial cost that bounds the speedup of a small batch;
6. in this process, where one scenario's time goes: the rig run (`simulate_rig`, tables already
   built), the sensors (`scenario_arrays`), encoding the `.npz` and writing it;
7. memory: ``--memory-pinions`` (60) distinct grade-7 pinions (healthy, 600 rpm, 10 N·m) of
   ``--memory-duration`` (1 s) on one worker, in a fresh batch process: the worker's peak RSS (the
   kernel's ``ru_maxrss`` of the batch process's children, i.e. its one worker) under the default
   table-cache bound (``GEARTE_TABLE_CACHE_MB``, `gearte_physics.exact_step`), target <= 600 MB;
   and the first four of those scenarios again with the cache unbounded: their files must be
   byte-identical (same sha256) to the bounded run's;
8. set-up: a fresh process (``python -c``, `SETUP_CHILD`) runs the rig case of the
   native-FMU measurements (crack, 10 N·m, 600 rpm, grade 7, housing chain on) up to its first rig
   step: wall seconds from process start to just before that step, and the parts (imports, SSP
   extraction, FMU instantiation, initialisation); beside it a fresh ``python -c "import numpy"``,
   the floor any process pays. Target <= 0.5 s;
9. builds and loops: the same grid (``--builds-seeds`` seeds per fault at ``--duration`` s) on one
   worker, on the pythonfmu FMUs and on the native ones that exist (``gear-cosim build-fmu --native``
   into a temp folder), each with the master's C step loop and its Python loop (``GEARTE_RIG_LOOP``,
   inherited by the workers): wall and CPU seconds, CPU seconds per simulated second, simulated
   seconds per wall second, and the CPU ratios native / pythonfmu and C / Python.

Besides wall time, the CPU seconds of the batch process and its workers are counted
(``getrusage``): on a machine shared with other jobs the wall-clock speedup measures the load, while
CPU seconds per simulated second, and the CPU work two workers do against one, do not depend on it.
``speedup_2_workers_cpu_bound`` = 2 x CPU(1 worker) / CPU(2 workers) is the speedup two free cores
would give if the work splits evenly (it shows work duplicated between workers, e.g. tables).

Figures: ``s_per_sim_s_per_worker`` = wall x workers / simulated seconds (settle included, the rig
simulates it), for (1) and (3); ``speedup_2_workers`` = wall(1) / wall(3) (and for (4)). Targets:
<= 0.5 s per simulated second per worker, >= 1.85x from 2 workers. The machine may be shared: the
ratios are measured in one run; absolute seconds move with the load. ``--only memory,setup`` runs
only those parts (any of throughput, breakdown, memory, setup, builds). Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim import batch  # noqa: E402
from cosim.fmus import resolve_fmu_dir  # noqa: E402


def grid(faults, seeds: int, duration_s: float, settle_s: float):
    return batch.expand_grid({"preset": "rig", "fault": list(faults), "speed_rpm": 600.0, "load_Nm": 10.0,
                              "duration_s": duration_s, "seed": list(range(seeds)),
                              "options": {"settle_s": settle_s}})


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def timed_batch(scenarios, workers: int, fmu_dir: Path, tmp: Path, name: str,
                affinity: bool = True) -> tuple[float, float]:
    """(wall s, CPU s of this process and its workers) of one batch into a fresh folder."""
    old = batch.AFFINITY
    batch.AFFINITY = affinity
    try:
        c0, t0 = _cpu(), time.perf_counter()
        r = batch.run_batch(scenarios, tmp / name, workers=workers, fmu_dir=fmu_dir, progress=False)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
    finally:
        batch.AFFINITY = old
    if r.n_failed:
        raise RuntimeError(f"{name}: {[e['error'] for e in r.failed]}")
    return wall, cpu


def breakdown(p: dict, fmu_dir: Path, tmp: Path) -> dict[str, float]:
    """Seconds of one scenario's parts in this process (the model built by a first, untimed run)."""
    from cosim import dataset as ds
    from cosim.rig import simulate_rig

    kw = dict(preset=p["preset"], fault=p["fault"], speed_rpm=p["speed_rpm"], load_Nm=p["load_Nm"],
              duration_s=p["duration_s"], settle_s=p["settle_s"], step_s=p["step_s"], fmu_dir=fmu_dir)
    t0 = time.perf_counter()
    simulate_rig(**{**kw, "duration_s": 0.01, "settle_s": 0.0})
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = simulate_rig(**kw)
    t_rig = time.perf_counter() - t0
    t0 = time.perf_counter()
    arrays, extra = batch.scenario_arrays(out, p)
    t_sensors = time.perf_counter() - t0
    t0 = time.perf_counter()
    data = ds.encode_scenario(arrays, ds.scenario_meta(p, **extra))
    t_encode = time.perf_counter() - t0
    t0 = time.perf_counter()
    ds.write_scenario_bytes(tmp / "one.npz", data)
    t_write = time.perf_counter() - t0
    return {"first_run_with_model_build_s": first, "rig_s": t_rig, "sensors_s": t_sensors,
            "encode_s": t_encode, "write_s": t_write, "file_MB": len(data) / 1e6}


#: the set-up case (the native-FMU measurements' grade-7 rig: housing chain on by the rig's SSP)
SETUP_CASE = dict(preset="rig", fault="crack", speed_rpm=600.0, load_Nm=10.0, accuracy_grade=7,
                  pinion_specimen=3, gear_specimen=1, mounting=2)


def memory_grid(n_pinions: int, duration_s: float) -> list[dict]:
    """``n_pinions`` distinct grade-7 pinions (each its own specimen and, with the run-to-run scatter,
    its own friction coefficient, so its own transition tables), healthy, 600 rpm, 10 N·m."""
    return batch.expand_grid({"preset": "rig", "fault": "healthy", "speed_rpm": 600.0, "load_Nm": 10.0,
                              "duration_s": duration_s, "accuracy_grade": 7,
                              "pinion_specimen": list(range(n_pinions)), "seed": 0})


def memory_child(out: str, n_pinions: int, duration_s: float, fmu_dir: str) -> int:
    """In a fresh process: one-worker batch of `memory_grid`; prints the worker's peak RSS (MB), the
    files' sha256 in grid order and the wall time as one JSON line."""
    scenarios = memory_grid(n_pinions, duration_s)
    t0 = time.perf_counter()
    r = batch.run_batch(scenarios, out, workers=1, fmu_dir=fmu_dir, progress=False)
    wall = time.perf_counter() - t0
    if r.n_failed:
        raise RuntimeError(f"memory batch: {[e['error'] for e in r.failed]}")
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss     # KiB on Linux
    by_id = {e["id"]: e["sha256"] for e in r.entries}
    from cosim import dataset as ds

    print(json.dumps({"peak_worker_rss_MB": peak_kb / 1024, "wall_s": wall,
                      "sha256": [by_id[ds.scenario_id(p)] for p in scenarios]}))
    return 0


def memory_case(n_pinions: int, duration_s: float, fmu_dir: Path, tmp: Path, bound_mb: str | None = None,
                name: str = "memory") -> dict:
    """`memory_child` in a fresh process (``GEARTE_TABLE_CACHE_MB`` = ``bound_mb``, None: the default)."""
    env = dict(os.environ)
    env.pop("GEARTE_TABLE_CACHE_MB", None)
    if bound_mb is not None:
        env["GEARTE_TABLE_CACHE_MB"] = bound_mb
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--memory-child", str(tmp / name),
                          str(n_pinions), str(duration_s), str(fmu_dir)], env=env, capture_output=True,
                         text=True)
    if out.returncode:
        raise RuntimeError(f"memory case failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


#: the fresh process of the set-up case (``python -c``: it imports what a rig run needs, nothing of
#: this benchmark); prints the clock (``time.time()``) at each mark, its CPU seconds at the first step
#: and which heavy modules it imported, as one JSON line
SETUP_CHILD = """
import time
marks = {"start": time.time()}
import json, resource, sys
ROOT, FMU_DIR, CASE = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
sys.path.insert(0, ROOT)
from cosim import master as cm
from cosim.rig import rig_parameters, rig_ssp_path
from cosim.ssp import extract_ssp
marks["imports"] = time.time()
topology, fmus = extract_ssp(rig_ssp_path(FMU_DIR))
marks["extract"] = time.time()
c = CASE
values = rig_parameters(c["preset"], c["fault"], c["speed_rpm"], c["load_Nm"],
                        **{k: c[k] for k in ("accuracy_grade", "pinion_specimen", "gear_specimen", "mounting")})
m = cm.Master(topology, fmus, record=["gear.TE"], parameters=values, step_s=1e-4)
marks["instantiate"] = time.time()
m.initialise()
marks["first_step"] = time.time()
ru = resource.getrusage(resource.RUSAGE_SELF)
m.run(1)
heavy = sorted(k for k in sys.modules if k in ("scipy.signal", "scipy.optimize", "scipy.linalg", "torch"))
m.close()
print(json.dumps({"marks": marks, "cpu_s": ru.ru_utime + ru.ru_stime, "heavy_imports": heavy}))
"""


def setup_case(fmu_dir: Path, rounds: int = 3) -> dict:
    """Set-up of a fresh process before its first rig step (minimum over ``rounds`` fresh processes,
    each beside a fresh ``import numpy`` process)."""
    best, floor = None, []
    for _ in range(rounds):
        t0 = time.time()
        subprocess.run([sys.executable, "-c", "import numpy"], check=True)
        floor.append(time.time() - t0)
        t0 = time.time()
        out = subprocess.run([sys.executable, "-c", SETUP_CHILD, str(ROOT), str(fmu_dir), json.dumps(SETUP_CASE)],
                             capture_output=True, text=True)
        if out.returncode:
            raise RuntimeError(f"set-up case failed: {out.stderr[-2000:]}")
        d = json.loads(out.stdout.strip().splitlines()[-1])
        mk = d["marks"]
        parts = {"to_first_step_s": mk["first_step"] - t0, "interpreter_s": mk["start"] - t0,
                 "imports_s": mk["imports"] - mk["start"], "extract_s": mk["extract"] - mk["imports"],
                 "instantiate_s": mk["instantiate"] - mk["extract"],
                 "initialise_s": mk["first_step"] - mk["instantiate"], "cpu_s": d["cpu_s"],
                 "heavy_imports": d["heavy_imports"]}
        if best is None or parts["to_first_step_s"] < best["to_first_step_s"]:
            best = parts
    best["import_numpy_process_s"] = min(floor)
    return best


def builds_case(args, faults, fmu_dir: Path, tmp: Path) -> dict:
    """Part 9: one-worker batches of the same grid per (FMU build, master loop); printed and as figures."""
    from cosim.cli import main as cli_main
    from cosim.rig_loop import LOOP_ENV

    native_dir = tmp / "native_fmus"
    if cli_main(["build-fmu", "--native", "--out", str(native_dir)]) != 0:
        raise RuntimeError("gear-cosim build-fmu --native failed")
    scenarios = grid(faults, args.builds_seeds, args.duration, args.settle)
    sim = len(scenarios) * (args.duration + args.settle)
    old = os.environ.get(LOOP_ENV)
    res = {}
    try:
        for build, folder in (("pythonfmu", fmu_dir), ("native", native_dir)):
            for loop in ("python", "c"):
                os.environ[LOOP_ENV] = loop
                res[(build, loop)] = timed_batch(scenarios, 1, folder, tmp, f"builds_{build}_{loop}")
    finally:
        if old is None:
            os.environ.pop(LOOP_ENV, None)
        else:
            os.environ[LOOP_ENV] = old
    print(f"builds x loops: {len(scenarios)} scenarios of {args.duration:g} s (+{args.settle:g} s settle), one worker:")
    table = {}
    for (build, loop), (wall, cpu) in res.items():
        table[f"{build}+{loop}"] = {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
                                    "cpu_s_per_sim_s": round(cpu / sim, 4), "sim_s_per_wall_s": round(sim / wall, 3)}
        print(f"  {build:>9} FMUs, {loop:>6} loop: {wall:6.1f} s wall, {cpu:6.1f} CPU s, {cpu / sim:.3f} CPU s per "
              f"simulated s, {sim / wall:.2f} simulated s per wall s")
    ratios = {f"native/pythonfmu ({lp} loop)": res[("native", lp)][1] / res[("pythonfmu", lp)][1]
              for lp in ("python", "c")}
    ratios.update({f"c/python ({b} FMUs)": res[(b, "c")][1] / res[(b, "python")][1] for b in ("pythonfmu", "native")})
    ratios["native+c / pythonfmu+python"] = res[("native", "c")][1] / res[("pythonfmu", "python")][1]
    for k, v in ratios.items():
        print(f"  CPU ratio {k}: {v:.3f}")
    return {"builds_scenarios": len(scenarios), "builds_loops": table,
            "builds_cpu_ratios": {k: round(v, 4) for k, v in ratios.items()}}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--memory-child"]:
        return memory_child(argv[1], int(argv[2]), float(argv[3]), argv[4])
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=2.0, help="recorded seconds per scenario (2.0)")
    ap.add_argument("--settle", type=float, default=0.2, help="settle seconds per scenario (0.2)")
    ap.add_argument("--faults", default="healthy,crack,pitting,broken,double-crack")
    ap.add_argument("--seeds", type=int, default=4, help="seeds per fault (4)")
    ap.add_argument("--memory-pinions", type=int, default=60, help="distinct pinions of the memory case (60)")
    ap.add_argument("--memory-duration", type=float, default=1.0, help="seconds per memory-case scenario (1.0)")
    ap.add_argument("--only", default="throughput,breakdown,memory,setup,builds",
                    help="parts to run (default all): throughput, breakdown, memory, setup, builds")
    ap.add_argument("--builds-seeds", type=int, default=1, help="seeds per fault of the builds x loops part (1)")
    ap.add_argument("--fmu-dir", default=None, help="FMU folder (default: the per-user cache)")
    args = ap.parse_args(argv)
    parts_on = set(args.only.split(","))
    unknown = parts_on - {"throughput", "breakdown", "memory", "setup", "builds"}
    if unknown:
        ap.error(f"--only: unknown part(s) {sorted(unknown)}; allowed: throughput, breakdown, memory, setup, builds")
    faults = args.faults.split(",")
    fmu_dir = resolve_fmu_dir(args.fmu_dir)
    figures: dict = {"benchmark": "batch"}
    with tempfile.TemporaryDirectory(prefix="gearte_bench_batch_") as t:
        tmp = Path(t)
        if "memory" in parts_on:
            n_cmp = min(4, args.memory_pinions)
            mem = memory_case(args.memory_pinions, args.memory_duration, fmu_dir, tmp)
            ref = memory_case(n_cmp, args.memory_duration, fmu_dir, tmp, bound_mb="inf", name="unbounded")
            same = mem["sha256"][:n_cmp] == ref["sha256"]
            from gearte_physics.exact_step import TABLE_CACHE_DEFAULT_MB

            print(f"memory: {args.memory_pinions} distinct grade-7 pinions x {args.memory_duration:g} s on one worker "
                  f"(table cache {os.environ.get('GEARTE_TABLE_CACHE_MB', TABLE_CACHE_DEFAULT_MB)} MB): worker peak "
                  f"RSS {mem['peak_worker_rss_MB']:.0f} MB (target <= 600), {mem['wall_s']:.0f} s; the first {n_cmp} "
                  f"unbounded: peak {ref['peak_worker_rss_MB']:.0f} MB, files identical: {same}")
            figures.update({"memory_pinions": args.memory_pinions, "memory_duration_s": args.memory_duration,
                            "memory_peak_worker_rss_MB": round(mem["peak_worker_rss_MB"], 1),
                            "memory_wall_s": round(mem["wall_s"], 1),
                            "memory_unbounded_first_n": n_cmp,
                            "memory_unbounded_peak_worker_rss_MB": round(ref["peak_worker_rss_MB"], 1),
                            "memory_files_identical_to_unbounded": bool(same)})
        if "setup" in parts_on:
            su = setup_case(fmu_dir)
            print(f"set-up of a fresh process before its first rig step (grade 7, crack, housing): "
                  f"{su['to_first_step_s']:.2f} s wall (target <= 0.5), {su['cpu_s']:.2f} CPU s: interpreter "
                  f"{su['interpreter_s']:.2f}, imports {su['imports_s']:.2f}, SSP {su['extract_s']:.2f}, FMU "
                  f"instantiation {su['instantiate_s']:.2f}, initialisation {su['initialise_s']:.2f}; a fresh "
                  f"'import numpy' process: {su['import_numpy_process_s']:.2f} s; scipy.signal/optimize/linalg, "
                  f"torch imported: {su['heavy_imports'] or 'none'}")
            figures.update({"setup_to_first_rig_step_s": round(su["to_first_step_s"], 3),
                            "setup_cpu_s": round(su["cpu_s"], 3),
                            "setup_instantiate_s": round(su["instantiate_s"], 3),
                            "setup_initialise_s": round(su["initialise_s"], 3),
                            "setup_imports_s": round(su["imports_s"], 3),
                            "setup_import_numpy_process_s": round(su["import_numpy_process_s"], 3),
                            "setup_heavy_imports": su["heavy_imports"]})
        if "builds" in parts_on:
            figures.update(builds_case(args, faults, fmu_dir, tmp))
        if "throughput" in parts_on or "breakdown" in parts_on:
            figures.update(throughput(args, faults, fmu_dir, tmp, "throughput" in parts_on,
                                      "breakdown" in parts_on))
    figures["load_average_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(figures))
    return 0


def throughput(args, faults, fmu_dir: Path, tmp: Path, runs: bool, parts_on: bool) -> dict:
    """Parts 1-6 of the module docstring: their printed lines and their JSON figures."""
    long_ = grid(faults, args.seeds, args.duration, args.settle)
    short = grid(faults, args.seeds, 0.2, args.settle)
    n = len(long_)
    sim_long, sim_short = args.duration + args.settle, 0.2 + args.settle
    out: dict = {}
    if runs:
        (w1, c1) = timed_batch(long_, 1, fmu_dir, tmp, "w1")
        (w1s, c1s) = timed_batch(short, 1, fmu_dir, tmp, "w1s")
        (w2, c2) = timed_batch(long_, 2, fmu_dir, tmp, "w2")
        (w2p, c2p) = timed_batch(long_, 2, fmu_dir, tmp, "w2plain", affinity=False)
        (w_start, _) = timed_batch(grid(faults[:1], 1, 0.01, 0.0), 1, fmu_dir, tmp, "start")
        slope = (w1 - w1s) / (n * (sim_long - sim_short))            # wall s per simulated s
        fixed = w1s / n - slope * sim_short                            # wall s per scenario, amortised
        per1 = w1 / (n * sim_long)
        per2 = 2 * w2 / (n * sim_long)
        print(f"{n} rig scenarios of {args.duration:g} s (+{args.settle:g} s settle): faults {', '.join(faults)} "
              f"x {args.seeds} seeds, 600 rpm, 10 N·m; load average {os.getloadavg()[0]:.1f}")
        print(f"  1 worker : {w1:6.1f} s wall, {per1:.3f} s per simulated s")
        print(f"  2 workers: {w2:6.1f} s wall, {per2:.3f} s per simulated s per worker, speedup {w1 / w2:.2f}x "
              f"(first-come scheduling: {w2p:.1f} s, {w1 / w2p:.2f}x)")
        print(f"  per scenario: fixed {fixed:.2f} s + {slope:.3f} s per simulated s (from the {sim_short:g} s and "
              f"{sim_long:g} s one-worker runs: {w1s:.1f} s and {w1:.1f} s)")
        cpu_fixed = c1s / n - (c1 - c1s) / (n * (sim_long - sim_short)) * sim_short
        print(f"  CPU: 1 worker {c1:.1f} s ({c1 / (n * sim_long):.3f} s per simulated s, fixed {cpu_fixed:.2f} s per "
              f"scenario); 2 workers {c2:.1f} s (first-come {c2p:.1f} s): two free cores would give "
              f"{2 * c1 / c2:.2f}x ({2 * c1 / c2p:.2f}x first-come)")
        print(f"  batch start (one worker, one 0.01 s scenario): {w_start:.2f} s")
        out.update({"scenarios": n, "duration_s": args.duration, "settle_s": args.settle,
                    "wall_1_worker_s": round(w1, 2), "wall_2_workers_s": round(w2, 2),
                    "wall_2_workers_first_come_s": round(w2p, 2),
                    "s_per_sim_s_per_worker_1": round(per1, 4), "s_per_sim_s_per_worker_2": round(per2, 4),
                    "speedup_2_workers": round(w1 / w2, 3), "speedup_2_workers_first_come": round(w1 / w2p, 3),
                    "fixed_s_per_scenario": round(fixed, 3), "marginal_s_per_sim_s": round(slope, 4),
                    "cpu_s_per_sim_s_1_worker": round(c1 / (n * sim_long), 4),
                    "cpu_fixed_s_per_scenario": round(cpu_fixed, 3),
                    "cpu_2_workers_over_1": round(c2 / c1, 3), "cpu_2_workers_first_come_over_1": round(c2p / c1, 3),
                    "speedup_2_workers_cpu_bound": round(2 * c1 / c2, 3),
                    "speedup_2_workers_cpu_bound_first_come": round(2 * c1 / c2p, 3),
                    "batch_start_s": round(w_start, 3)})
    if parts_on:
        parts = breakdown(long_[0], fmu_dir, tmp)
        print(f"  one scenario in this process: rig {parts['rig_s']:.2f} s ({parts['rig_s'] / sim_long:.3f} s per "
              f"simulated s), sensors {parts['sensors_s']:.3f} s, encode {parts['encode_s']:.3f} s, write "
              f"{parts['write_s']:.3f} s ({parts['file_MB']:.1f} MB); a first run that builds the model: "
              f"{parts['first_run_with_model_build_s']:.2f} s for 0.01 s")
        out.update({"rig_only_s_per_sim_s": round(parts["rig_s"] / sim_long, 4),
                    "sensors_s": round(parts["sensors_s"], 4), "encode_s": round(parts["encode_s"], 4),
                    "write_s": round(parts["write_s"], 4),
                    "model_build_first_run_s": round(parts["first_run_with_model_build_s"], 3)})
    return out


if __name__ == "__main__":
    sys.exit(main())
