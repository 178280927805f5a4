#!/usr/bin/env python3
"""Benchmark: the rig's fast path (native FMUs + C loop) against pythonfmu FMUs + Python master, whole
runs and batches, memory and set-up; and batch throughput with 1 and 2 workers.

    nice python benchmarks/batch.py [--only runs,batch32,memory,tables,setup] [--batch-slow-pinions N]

The default parts measure, in one run, the fast path's figures (CPU seconds are the figures: on a
shared machine wall time moves with the load, printed at the start and the end; fastest of
interleaved rounds where repeated):

* ``runs``: a whole ``--run-duration`` (4) s rig run as a user runs it, in a fresh process
  (`RUN_CHILD`: interpreter, imports, SSP, FMU set-up, tables, the run with the default 0.2 s
  settle, the arrays: set-up included; the modules' bytecode cached, as an installed package has it,
  also where the machine sets ``PYTHONDONTWRITEBYTECODE``: `_loop_env`), crack, 10 N·m, 600 rpm, the housing chain, at grade 0 and
  at grade 7 (`SETUP_CASE`), on the fast and the slow path: CPU of the child (``RUSAGE_CHILDREN``),
  wall, the real-time factor; targets fast / slow <= 1/4 at grade 7, <= 1/8 at grade 0;
* ``batch32``: a batch (`cosim.batch.run_batch`: workers, sensors, files) of ``--batch-pinions``
  (32) distinct grade-7 pinions x ``--batch-duration`` (4) s with ``--batch-workers`` (2) on the fast
  path, and its first ``--batch-slow-pinions`` scenarios (default all) on the slow path: simulated
  seconds per wall second (the batch's real-time factor) and per CPU second; target >= 4x;
* ``memory``: ``--memory-pinions`` (60) distinct grade-7 pinions (healthy, 600 rpm, 10 N·m) of
  ``--memory-duration`` (1 s) on one worker of the default FMU build, in a fresh batch process: the
  worker's peak RSS (``ru_maxrss`` of the batch process's children), target <= 600 MB; the first four
  again with ``GEARTE_TABLE_CACHE_MB=inf`` (the pythonfmu build's table cache unbounded; the native
  GearPair has no such cache): their files must be byte-identical;
* ``tables``: the native GearPair's own tables (per instance, bounded at 256 MB each): a fresh
  process runs one instance at a time for four distinct grade-7 pinions and reads its VmRSS before
  each, after 1, 2 and 4 s of its run and after it is freed;
* ``setup``: a fresh process (`SETUP_CHILD`) of the grade-7 rig case up to its first rig step on the
  default build: wall from process start and CPU, the parts (imports, SSP extraction, FMU
  instantiation, initialisation); beside it a fresh ``python -c "import numpy"``. Target <= 0.5 s.

Selectable parts (``--only``): ``builds``: a grid of one seed per fault at ``--duration`` s on one
worker per (FMU build, master loop): CPU ratios; ``throughput``: the grid (``--faults`` x ``--seeds``)
with one worker at ``--duration`` and at 0.2 s (fixed cost per scenario and marginal cost per
simulated second), with two workers by model affinity and first-come, and the batch's start (one
0.01 s scenario); ``breakdown``: one scenario's parts in this process (rig, sensors, encoding,
writing). ``speedup_2_workers_cpu_bound`` = 2 x CPU(1 worker) / CPU(2 workers) is the speedup two
free cores would give. Ends with one JSON line (``targets``: each figure, its target and whether it
is met; ``load_average``: start and end).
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
from cosim.fmus import fmu_set_build, resolve_fmu_dir  # noqa: E402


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


def setup_case(fmu_dir: Path, pycache: Path, rounds: int = 3) -> dict:
    """Set-up of a fresh process before its first rig step (minimum over ``rounds`` fresh processes,
    each beside a fresh ``import numpy`` process), the bytecode cached in ``pycache`` by an untimed
    first child as an installed package has it (`_loop_env`)."""
    env = _loop_env("c", pycache)
    child = [sys.executable, "-c", SETUP_CHILD, str(ROOT), str(fmu_dir), json.dumps(SETUP_CASE)]
    _warm(child, env)
    best, floor = None, []
    for _ in range(rounds):
        t0 = time.time()
        subprocess.run([sys.executable, "-c", "import numpy"], check=True, env=env)
        floor.append(time.time() - t0)
        t0 = time.time()
        out = subprocess.run(child, capture_output=True, text=True, env=env)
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


# ---- the native fast path against the pythonfmu FMUs + Python master: whole runs, a batch, tables ----

#: the two paths compared: (FMU build, master loop)
FAST = ("native", "c")
SLOW = ("pythonfmu", "python")

#: a fresh process running one 4-s rig run as a user does (``simulate_rig``, default settle 0.2 s):
#: prints its CPU seconds after the imports and at the end, as one JSON line
RUN_CHILD = """
import time
c0 = time.process_time()
import json, sys
ROOT, FMU_DIR, CASE, DURATION = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), float(sys.argv[4])
sys.path.insert(0, ROOT)
from cosim.rig import simulate_rig
c1 = time.process_time()
out = simulate_rig(fmu_dir=FMU_DIR, duration_s=DURATION, **CASE)
c2 = time.process_time()
print(json.dumps({"import_cpu_s": c1, "run_cpu_s": c2 - c1, "samples": len(out["time_s"])}))
"""


def _kids_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _loop_env(loop: str, pycache: Path | None = None) -> dict:
    """The environment of a fresh child on master loop ``loop``; with ``pycache``, as an installed gearte
    runs: the bytecode cached (pip compiles a wheel's modules at install), in ``pycache``
    (``PYTHONPYCACHEPREFIX``, so the checkout is not written), even where the machine sets
    ``PYTHONDONTWRITEBYTECODE`` (as this one does: every fresh process then compiles the project's ~70
    modules, about 0.1 CPU s, on either path). The first child of a prefix fills it: see :func:`_warm`."""
    from cosim.rig_loop import LOOP_ENV

    env = {**os.environ, LOOP_ENV: loop}
    if pycache is not None:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(pycache)
    return env


def _warm(args: list[str], env: dict) -> None:
    """One untimed child (it writes the bytecode of what it imports into the env's prefix)."""
    out = subprocess.run(args, capture_output=True, text=True, env=env)
    if out.returncode:
        raise RuntimeError(f"warm-up child failed: {out.stderr[-2000:]}")


def runs_case(dirs: dict, duration_s: float, rounds: int, pycache: Path) -> dict:
    """Whole 4-s runs in fresh processes (interpreter start, imports, SSP, FMU set-up, the run's
    tables, stepping, the recorded arrays: what ``python -c "... simulate_rig(...)"`` costs), per
    grade on the fast and the slow path, interleaved rounds, the fastest of ``rounds``, after one
    untimed short run per path that caches the bytecode in ``pycache`` (as an installed package has
    it: `_loop_env`); CPU of the child from the kernel (``RUSAGE_CHILDREN``), wall from outside."""
    cases = {"grade 0": {k: v for k, v in SETUP_CASE.items() if k in ("preset", "fault", "speed_rpm", "load_Nm")},
             "grade 7": dict(SETUP_CASE)}
    for path in (SLOW, FAST):
        _warm([sys.executable, "-c", RUN_CHILD, str(ROOT), str(dirs[path[0]]), json.dumps(cases["grade 0"]), "0.01"],
              _loop_env(path[1], pycache))
    res: dict = {}
    for _ in range(rounds):
        for case, kw in cases.items():
            for path in (SLOW, FAST):
                c0, t0 = _kids_cpu(), time.perf_counter()
                out = subprocess.run([sys.executable, "-c", RUN_CHILD, str(ROOT), str(dirs[path[0]]), json.dumps(kw),
                                      str(duration_s)], capture_output=True, text=True,
                                     env=_loop_env(path[1], pycache))
                wall, cpu = time.perf_counter() - t0, _kids_cpu() - c0
                if out.returncode:
                    raise RuntimeError(f"run {case} {path}: {out.stderr[-2000:]}")
                d = json.loads(out.stdout.strip().splitlines()[-1])
                best = res.setdefault((case, path), None)
                if best is None or cpu < best["cpu_s"]:
                    res[(case, path)] = {"cpu_s": cpu, "wall_s": wall, **d}
    return res


def batch32_case(dirs: dict, tmp: Path, n_pinions: int, n_slow: int, duration_s: float, workers: int) -> dict:
    """A batch of ``n_pinions`` distinct grade-7 pinions (healthy, 600 rpm, 10 N·m) x ``duration_s`` on
    ``workers`` workers on the fast path, and its first ``n_slow`` scenarios on the slow path: wall, CPU
    (batch process and workers), simulated seconds per wall and per CPU second."""
    res = {}
    for path, n in ((FAST, n_pinions), (SLOW, n_slow)):
        scenarios = batch.expand_grid({"preset": "rig", "fault": "healthy", "speed_rpm": 600.0, "load_Nm": 10.0,
                                       "duration_s": duration_s, "accuracy_grade": 7,
                                       "pinion_specimen": list(range(n)), "seed": 0, "fmu_build": path[0]})
        sim = sum(p.duration_s + p.settle_s for p in scenarios)
        from cosim.rig_loop import LOOP_ENV

        old = os.environ.get(LOOP_ENV)
        os.environ[LOOP_ENV] = path[1]
        try:
            wall, cpu = timed_batch(scenarios, workers, dirs[path[0]], tmp, f"batch_{path[0]}_{path[1]}")
        finally:
            if old is None:
                os.environ.pop(LOOP_ENV, None)
            else:
                os.environ[LOOP_ENV] = old
        res[path] = {"scenarios": n, "sim_s": sim, "wall_s": wall, "cpu_s": cpu, "sim_s_per_wall_s": sim / wall,
                     "sim_s_per_cpu_s": sim / cpu}
    return res


#: a fresh process: one native GearPair instance at a time (the rig, C loop) for distinct grade-7
#: pinions; its resident set (VmRSS) before each instance, at each checkpoint of its run and after it is
#: freed, as one JSON line
TABLES_CHILD = """
import ctypes, json, sys
ROOT, FMU_DIR, PINIONS, CHECKPOINTS = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), json.loads(sys.argv[4])
sys.path.insert(0, ROOT)
from cosim import master as cm
from cosim.rig import rig_parameters
from cosim.ssp import extract_ssp

class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                               "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL(None)
mallinfo2 = getattr(libc, "mallinfo2", None)
if mallinfo2 is not None:
    mallinfo2.restype = MallInfo2
def heap_mb():
    # bytes malloc has handed out and not got back (small blocks + mmapped ones); None without mallinfo2
    if mallinfo2 is None:
        return None
    m = mallinfo2()
    return (m.uordblks + m.hblkhd) / 2 ** 20
def rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
def mem():
    return {"rss_MB": rss_mb(), "heap_MB": heap_mb()}
topology, fmus = extract_ssp(FMU_DIR + "/GearRig.ssp")
def master(k):
    values = rig_parameters("rig", "healthy", 600.0, 10.0, accuracy_grade=7, pinion_specimen=k)
    m = cm.Master(topology, fmus, record=["gear.TE"], parameters=values, step_s=1e-4)
    m.initialise()
    return m
rows = []
for k in PINIONS:                      # one instance at a time
    row = {"pinion": k, "before": mem()}
    m = master(k)
    done = 0
    for t in CHECKPOINTS:
        n = int(round(t / 1e-4))
        m.run(n - done)
        done = n
        row[f"at_{t:g}_s"] = mem()
    m.close()
    row["after_free"] = mem()
    rows.append(row)
alive = {"before": mem()}              # the same pinions' instances alive together, 1 s each
ms = []
for k in PINIONS:
    ms.append(master(k))
    ms[-1].run(int(round(1.0 / 1e-4)))
    alive[f"with_{len(ms)}"] = mem()
for m in ms:
    m.close()
alive["after_free"] = mem()
print(json.dumps({"one_at_a_time": rows, "alive_together": alive}))
"""


def tables_case(fmu_dir: Path, pinions: list[int], checkpoints: list[float]) -> dict:
    """`TABLES_CHILD` in a fresh process on the FMUs of ``fmu_dir``."""
    out = subprocess.run([sys.executable, "-c", TABLES_CHILD, str(ROOT), str(fmu_dir), json.dumps(pinions),
                          json.dumps(checkpoints)], capture_output=True, text=True, env=_loop_env("c"))
    if out.returncode:
        raise RuntimeError(f"tables case failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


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
        for build, folder in (("pythonfmu", resolve_fmu_dir(build="pythonfmu")), ("native", native_dir)):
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


PARTS = ("runs", "batch32", "memory", "tables", "setup", "builds", "throughput", "breakdown")
#: the parts run by default: the figures of the fast path's targets
DEFAULT_PARTS = ("runs", "batch32", "memory", "tables", "setup")


def print_runs(res: dict, args, targets: dict) -> dict:
    """Print the whole-run part; its figures (and targets) for the JSON line."""
    sim = args.run_duration + 0.2
    print(f"a whole {args.run_duration:g}-s run as a user runs it (a fresh `python -c` process: interpreter, imports "
          f"with the bytecode cached as installed, SSP, FMU set-up, tables, {args.run_duration:g} s + the default 0.2 s settle, the arrays; crack, 10 N·m, "
          f"600 rpm, housing chain; fastest of {args.run_rounds} interleaved rounds), CPU s (wall s):")
    out = {}
    for case in ("grade 0", "grade 7"):
        if (case, FAST) not in res:
            continue
        row = {}
        for path in (SLOW, FAST):
            r = res[(case, path)]
            name = f"{path[0]}+{path[1]}"
            row[name] = {"cpu_s": round(r["cpu_s"], 3), "wall_s": round(r["wall_s"], 3),
                         "import_cpu_s": round(r["import_cpu_s"], 3), "run_cpu_s": round(r["run_cpu_s"], 3),
                         "real_time_factor": round(sim / r["wall_s"], 3),
                         "sim_s_per_cpu_s": round(sim / r["cpu_s"], 3)}
            print(f"  {case}, {name:>16}: {r['cpu_s']:6.2f} CPU s ({r['wall_s']:.2f} s wall; imports "
                  f"{r['import_cpu_s']:.2f}, simulate_rig {r['run_cpu_s']:.2f} CPU s); real-time factor "
                  f"{sim / r['wall_s']:.2f} (wall), {sim / r['cpu_s']:.2f} simulated s per CPU s")
        ratio = res[(case, FAST)]["cpu_s"] / res[(case, SLOW)]["cpu_s"]
        need = 1 / 4 if case == "grade 7" else 1 / 8
        print(f"  {case}: fast / slow CPU = {ratio:.3f} (target <= {need:g}; 1/{1 / ratio:.2f})")
        targets[f"{case} {args.run_duration:g}-s run: fast / slow CPU <= {need:g}"] = (round(ratio, 4), ratio <= need)
        row["fast_over_slow_cpu"] = round(ratio, 4)
        out[case] = row
    return {"whole_runs": out, "whole_run_duration_s": args.run_duration, "whole_run_settle_s": 0.2}


def print_batch32(res: dict, args, targets: dict) -> dict:
    """Print the batch part; its figures (and targets) for the JSON line."""
    print(f"a batch of distinct grade-7 pinions x {args.batch_duration:g} s (+0.2 s settle), healthy, 600 rpm, 10 N·m, "
          f"{args.batch_workers} workers, sensors and files written:")
    out = {}
    for path in (FAST, SLOW):
        r = res[path]
        name = f"{path[0]}+{path[1]}"
        print(f"  {name:>16}: {r['scenarios']} scenarios, {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} CPU s: "
              f"{r['sim_s_per_wall_s']:.2f} simulated s per wall s (real-time factor of the batch), "
              f"{r['sim_s_per_cpu_s']:.2f} per CPU s")
        out[name] = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()}
    wall_x = res[FAST]["sim_s_per_wall_s"] / res[SLOW]["sim_s_per_wall_s"]
    cpu_x = res[FAST]["sim_s_per_cpu_s"] / res[SLOW]["sim_s_per_cpu_s"]
    frac = "" if res[SLOW]["scenarios"] == res[FAST]["scenarios"] else \
        f" (the slow batch ran the first {res[SLOW]['scenarios']} of the {res[FAST]['scenarios']} scenarios)"
    print(f"  throughput fast / slow: {wall_x:.2f}x per wall s, {cpu_x:.2f}x per CPU s (target >= 4){frac}")
    targets[f"batch of {args.batch_pinions} pinions: throughput fast / slow >= 4x (per CPU s)"] = (round(cpu_x, 3),
                                                                                               cpu_x >= 4)
    return {"batch": out, "batch_throughput_fast_over_slow_wall": round(wall_x, 3),
            "batch_throughput_fast_over_slow_cpu": round(cpu_x, 3)}


def print_tables(d: dict) -> dict:
    """Print the native tables part; its figures for the JSON line."""
    def f(m):
        heap = f", heap {m['heap_MB']:.0f}" if m["heap_MB"] is not None else ""
        return f"RSS {m['rss_MB']:.0f}{heap}"

    rows = d["one_at_a_time"]
    print("the native GearPair's own tables (per instance, bounded at 256 MB each; a fresh process, the rig on native "
          "FMUs + C loop, grade-7 healthy pinions, 600 rpm, 10 N·m), MB (heap = malloc's bytes in use, mallinfo2; "
          "the tables' big arrays are mappings of their own: in the RSS, not in the heap):")
    for r in rows:
        grow = r["at_4_s"]["rss_MB"] - r["before"]["rss_MB"]
        print(f"  pinion {r['pinion']} alone: before {f(r['before'])}; after 1 s {f(r['at_1_s'])}; 2 s {f(r['at_2_s'])}; "
              f"4 s {f(r['at_4_s'])}; after freeInstance {f(r['after_free'])} (the instance: {grow:.0f} MB of RSS at 4 s)")
    a = d["alive_together"]
    print("  the same instances alive together (1 s each): " + "; ".join(f"{k.replace('_', ' ')} {f(v)}"
                                                                         for k, v in a.items()))
    return {"native_tables_MB": d}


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
    ap.add_argument("--only", default=",".join(DEFAULT_PARTS),
                    help=f"parts to run (default {','.join(DEFAULT_PARTS)}; any of {', '.join(PARTS)})")
    ap.add_argument("--run-duration", type=float, default=4.0, help="seconds of the whole-run part (4.0)")
    ap.add_argument("--run-rounds", type=int, default=2, help="rounds of the whole-run part (fastest; 2)")
    ap.add_argument("--batch-pinions", type=int, default=32, help="distinct pinions of the batch part (32)")
    ap.add_argument("--batch-slow-pinions", type=int, default=32,
                    help="of those, how many the pythonfmu + Python master batch runs (default all 32)")
    ap.add_argument("--batch-duration", type=float, default=4.0, help="seconds per batch-part scenario (4.0)")
    ap.add_argument("--batch-workers", type=int, default=2, help="workers of the batch part (2)")
    ap.add_argument("--builds-seeds", type=int, default=1, help="seeds per fault of the builds x loops part (1)")
    ap.add_argument("--fmu-dir", default=None, help="FMU folder (default: the per-user cache)")
    args = ap.parse_args(argv)
    parts_on = set(args.only.split(","))
    unknown = parts_on - set(PARTS)
    if unknown:
        ap.error(f"--only: unknown part(s) {sorted(unknown)}; allowed: {', '.join(PARTS)}")
    if not 1 <= args.batch_slow_pinions <= args.batch_pinions:
        ap.error(f"--batch-slow-pinions must be in [1, --batch-pinions = {args.batch_pinions}], "
                 f"got {args.batch_slow_pinions}")
    faults = args.faults.split(",")
    fmu_dir = resolve_fmu_dir(args.fmu_dir)
    dirs = {"native": resolve_fmu_dir(build="native"), "pythonfmu": resolve_fmu_dir(build="pythonfmu")}
    load0 = os.getloadavg()
    print(f"load average at the start {load0[0]:.1f} {load0[1]:.1f} {load0[2]:.1f} (a shared machine: CPU seconds "
          f"are the figures, wall moves with the load); fast path = native FMUs + C loop, slow path = pythonfmu "
          f"FMUs + Python master")
    figures: dict = {"benchmark": "batch"}
    targets: dict = {}
    with tempfile.TemporaryDirectory(prefix="gearte_bench_batch_") as t:
        tmp = Path(t)
        if "runs" in parts_on:
            figures.update(print_runs(runs_case(dirs, args.run_duration, args.run_rounds, tmp / "pycache"),
                                       args, targets))
        if "batch32" in parts_on:
            figures.update(print_batch32(batch32_case(dirs, tmp, args.batch_pinions, args.batch_slow_pinions,
                                                      args.batch_duration, args.batch_workers), args, targets))
        if "tables" in parts_on:
            figures.update(print_tables(tables_case(dirs["native"], [0, 1, 2, 3], [1.0, 2.0, 4.0])))
        if "memory" in parts_on:
            n_cmp = min(4, args.memory_pinions)
            mem = memory_case(args.memory_pinions, args.memory_duration, fmu_dir, tmp)
            ref = memory_case(n_cmp, args.memory_duration, fmu_dir, tmp, bound_mb="inf", name="unbounded")
            same = mem["sha256"][:n_cmp] == ref["sha256"]
            from gearte_physics.exact_step import TABLE_CACHE_DEFAULT_MB

            bound = (f"the Python physics' table cache {os.environ.get('GEARTE_TABLE_CACHE_MB', TABLE_CACHE_DEFAULT_MB)}"
                     f" MB" if fmu_set_build(fmu_dir) == "pythonfmu" else
                     "native GearPair: tables per instance, bounded at 256 MB each; GEARTE_TABLE_CACHE_MB does not apply")
            print(f"memory: {args.memory_pinions} distinct grade-7 pinions x {args.memory_duration:g} s on one worker, "
                  f"{fmu_set_build(fmu_dir)} FMUs ({bound}): worker peak "
                  f"RSS {mem['peak_worker_rss_MB']:.0f} MB (target <= 600), {mem['wall_s']:.0f} s; the first {n_cmp} "
                  f"unbounded: peak {ref['peak_worker_rss_MB']:.0f} MB, files identical: {same}")
            targets["memory: worker peak RSS <= 600 MB"] = (round(mem["peak_worker_rss_MB"], 1),
                                                            mem["peak_worker_rss_MB"] <= 600)
            figures.update({"memory_fmu_build": fmu_set_build(fmu_dir),
                            "memory_pinions": args.memory_pinions, "memory_duration_s": args.memory_duration,
                            "memory_peak_worker_rss_MB": round(mem["peak_worker_rss_MB"], 1),
                            "memory_wall_s": round(mem["wall_s"], 1),
                            "memory_unbounded_first_n": n_cmp,
                            "memory_unbounded_peak_worker_rss_MB": round(ref["peak_worker_rss_MB"], 1),
                            "memory_files_identical_to_unbounded": bool(same)})
        if "setup" in parts_on:
            su = setup_case(fmu_dir, tmp / "pycache")
            print(f"set-up of a fresh process before its first rig step (grade 7, crack, housing): "
                  f"{su['to_first_step_s']:.2f} s wall (target <= 0.5), {su['cpu_s']:.2f} CPU s: interpreter "
                  f"{su['interpreter_s']:.2f}, imports {su['imports_s']:.2f}, SSP {su['extract_s']:.2f}, FMU "
                  f"instantiation {su['instantiate_s']:.2f}, initialisation {su['initialise_s']:.2f}; a fresh "
                  f"'import numpy' process: {su['import_numpy_process_s']:.2f} s; scipy.signal/optimize/linalg, "
                  f"torch imported: {su['heavy_imports'] or 'none'}")
            targets["set-up: wall to the first rig step <= 0.5 s"] = (round(su["to_first_step_s"], 3),
                                                                      su["to_first_step_s"] <= 0.5)
            targets["set-up: CPU to the first rig step <= 0.5 s"] = (round(su["cpu_s"], 3), su["cpu_s"] <= 0.5)
            figures.update({"setup_fmu_build": fmu_set_build(fmu_dir),
                            "setup_to_first_rig_step_s": round(su["to_first_step_s"], 3),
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
    if targets:
        print("targets:")
        for k, (v, ok) in targets.items():
            print(f"  {'met   ' if ok else 'MISSED'} {k}: {v}")
    load1 = os.getloadavg()
    print(f"load average at the end {load1[0]:.1f} {load1[1]:.1f} {load1[2]:.1f}")
    figures["targets"] = {k: {"value": v, "met": ok} for k, (v, ok) in targets.items()}
    figures["load_average"] = [round(x, 2) for x in (*load0, *load1)]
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
