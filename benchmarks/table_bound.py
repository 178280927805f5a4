#!/usr/bin/env python3
"""Benchmark: the GearPair's transition tables under a varying communication step size (their byte
bound), and the cost of the common case (a fixed step size) against another build, in one run.

    python benchmarks/table_bound.py --before DIR [--after DIR] [--steps 400] [--rounds 9]

``DIR``: folders holding a native ``GearPair.fmu`` (``gear-cosim build-fmu --native --out``) and a
pythonfmu one (``gear-cosim build-fmu --out``) as ``DIR/native/GearPair.fmu`` and
``DIR/pythonfmu/GearPair.fmu``; ``--after`` defaults to this checkout's builds (made here).

1. Memory: in a fresh process per build, the preset ``rig`` at 10/3 N.m in, 10 N.m load, ``--steps``
   doSteps with h uniform in [1e-5, 2e-4] s (``random.seed(0)``; nearly every step a new remainder of
   the nominal 1e-4 s, so new tables): the peak resident set (VmHWM, restarted after initialisation) above the one after
   ``exitInitializationMode``, the CPU time, and a digest of every step's Real outputs. The pythonfmu
   build runs at its default bound, at ``GEARTE_TABLE_CACHE_MB=50`` and unbounded (``inf``): the
   digests must be equal (the bound changes memory and time, never a result).
2. Cost at a fixed step size: the native GearPair of both folders in one process, ``setReal(tau_in,
   tau_load) + doStep(h)`` per step after a warm-up of ``--warmup-s`` simulated seconds (their tables
   built), at h = 1e-4 s (one table set) and 1.5e-4 s (a nominal step and a 5e-5 s remainder, two),
   grade 0 and grade 7 (``accuracy_grade=7, pinion_specimen=3, gear_specimen=1, mounting=2``),
   ``fault="crack"``, the rig's housing chain; CPU µs per step, the fastest of ``--rounds`` interleaved
   rounds of ``--round-steps`` steps; and the same for the pythonfmu builds (each in a process of its
   own, alternated per round).

Ends with one JSON line: ``memory`` (per build and bound: peak MB above the start, CPU s, digest),
``fixed_h`` (per build, grade and h: before and after µs per step and their ratio), ``load_average``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_SETUP = r"""
import sys, time, random, resource, hashlib, struct
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
def open_fmu(path, values):
    md = read_model_description(path); d = extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=str(d))
    s.instantiate(); s.setupExperiment(startTime=0); s.enterInitializationMode()
    for k, v in values.items():
        if isinstance(v, str): s.setString([vr[k]], [v])
        elif isinstance(v, int): s.setInteger([vr[k]], [v])
        else: s.setReal([vr[k]], [v])
    s.exitInitializationMode()
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    return s, vr, outs
"""

_MEMORY = _SETUP + r"""
path, n = sys.argv[1], int(sys.argv[2])
s, vr, outs = open_fmu(path, {"preset": "rig", "tau_in": 10 / 3, "tau_load": 10.0})
def vm_kb(key):   # this process's own memory (/proc; ru_maxrss can carry the forking parent's peak)
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(key + ":"))
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")   # the peak (VmHWM) restarts from the resident set after initialisation
rss0 = vm_kb("VmRSS")
random.seed(0); t = 0.0; dig = hashlib.sha256(); c0 = time.process_time()
for i in range(n):
    h = random.uniform(1e-5, 2e-4)
    s.doStep(t, h); t += h
    dig.update(struct.pack(f"{len(outs)}d", *s.getReal(outs)))
cpu = time.process_time() - c0
print(vm_kb("VmHWM") / 1024 - rss0 / 1024, cpu, dig.hexdigest())
"""

_FIXED = _SETUP + r"""
import json
paths = sys.argv[1].split(","); hs = [float(x) for x in sys.argv[2].split(",")]
warmup_s, round_steps, rounds = float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
GRADE7 = {"accuracy_grade": 7, "pinion_specimen": 3, "gear_specimen": 1, "mounting": 2}
res = {}
for grade in (0, 7):
    for h in hs:
        inst = []
        for p in paths:
            vals = {"preset": "rig", "fault": "crack", "housing": 1, "tau_in": 10 / 3, "tau_load": 10.0}
            if grade:
                vals.update(GRADE7)
            s, vr, _ = open_fmu(p, vals)
            t = 0.0
            for _ in range(int(round(warmup_s / h))):
                s.doStep(t, h); t += h
            inst.append([s, vr, t, float("inf")])
        for _ in range(rounds):
            for it in inst:
                s, vr, t = it[0], it[1], it[2]
                ti, tl = [vr["tau_in"], vr["tau_load"]], [10 / 3, 10.0]
                c0 = time.process_time()
                for _ in range(round_steps):
                    s.setReal(ti, tl); s.doStep(t, h); t += h
                it[3] = min(it[3], (time.process_time() - c0) / round_steps * 1e6)
                it[2] = t
        res[f"grade{grade}_h{h:g}"] = [it[3] for it in inst]
        for it in inst:
            it[0].terminate(); it[0].freeInstance()
print(json.dumps(res))
"""


def _py(code: str, *args, env=None) -> str:
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                         env=env, check=True)
    return out.stdout.strip().splitlines()[-1]


def memory(fmu: Path, steps: int, bound_mb: str | None = None) -> dict:
    env = dict(os.environ)
    env.pop("GEARTE_TABLE_CACHE_MB", None)
    if bound_mb is not None:
        env["GEARTE_TABLE_CACHE_MB"] = bound_mb
    mb, cpu, digest = _py(_MEMORY, fmu, steps, env=env).split()
    return {"peak_MB_above_start": round(float(mb)), "cpu_s": round(float(cpu), 2), "digest": digest[:16]}


def build_after(out: Path) -> Path:
    for name, extra in (("native", ["--native"]), ("pythonfmu", [])):
        subprocess.run([sys.executable, "-c", "import sys; from cosim.cli import main; sys.exit(main())", "build-fmu",
                        *extra, "--out", str(out / name)], cwd=ROOT, check=True, capture_output=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="folder with native/GearPair.fmu and pythonfmu/GearPair.fmu")
    ap.add_argument("--after", default=None, help="the same for the build measured (default: built here)")
    ap.add_argument("--steps", type=int, default=400, help="doSteps of the varying-h memory run")
    ap.add_argument("--warmup-s", type=float, default=1.0, help="simulated seconds before timing (tables built)")
    ap.add_argument("--round-steps", type=int, default=2000, help="steps per timed round")
    ap.add_argument("--rounds", type=int, default=9, help="interleaved timed rounds (the fastest counts)")
    a = ap.parse_args()
    before = Path(a.before)
    tmp = tempfile.TemporaryDirectory()
    after = Path(a.after) if a.after else build_after(Path(tmp.name))
    load0 = os.getloadavg()[0]
    mem = {}
    for tag, d in (("before", before), ("after", after)):
        mem[f"native_{tag}"] = memory(d / "native" / "GearPair.fmu", a.steps)
        mem[f"pythonfmu_{tag}"] = memory(d / "pythonfmu" / "GearPair.fmu", a.steps)
        print(tag, "native", mem[f"native_{tag}"], "pythonfmu", mem[f"pythonfmu_{tag}"], flush=True)
    for b in ("50", "inf"):
        mem[f"pythonfmu_after_{b}MB"] = memory(after / "pythonfmu" / "GearPair.fmu", a.steps, b)
        print(f"after pythonfmu GEARTE_TABLE_CACHE_MB={b}", mem[f"pythonfmu_after_{b}MB"], flush=True)
    fixed = {}
    nat = ",".join(str(d / "native" / "GearPair.fmu") for d in (before, after))
    r = json.loads(_py(_FIXED, nat, "1e-4,1.5e-4", a.warmup_s, a.round_steps, a.rounds))
    for k, (b_us, a_us) in r.items():
        fixed[f"native_{k}"] = {"before_us": round(b_us, 2), "after_us": round(a_us, 2), "after/before": round(a_us / b_us, 3)}
        print("native", k, fixed[f"native_{k}"], flush=True)
    pyf = ",".join(str(d / "pythonfmu" / "GearPair.fmu") for d in (before, after))
    r = json.loads(_py(_FIXED, pyf, "1e-4,1.5e-4", a.warmup_s, a.round_steps, a.rounds))
    for k, (b_us, a_us) in r.items():
        fixed[f"pythonfmu_{k}"] = {"before_us": round(b_us, 2), "after_us": round(a_us, 2), "after/before": round(a_us / b_us, 3)}
        print("pythonfmu", k, fixed[f"pythonfmu_{k}"], flush=True)
    print(json.dumps({"memory": mem, "fixed_h": fixed, "load_average": [round(load0, 2), round(os.getloadavg()[0], 2)]}))


if __name__ == "__main__":
    main()
