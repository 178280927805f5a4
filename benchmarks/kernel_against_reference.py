#!/usr/bin/env python3
"""Benchmark: this checkout's step kernel against a reference build of it, on the rig's case, in one run.

    python benchmarks/kernel_against_reference.py [--reference PATH] [--grades 0,7] [--check-s 2.0]
                                                  [--steps 2000] [--rounds 15]

For a change of the kernel's sources that must leave every result unchanged to the bit (a faster
matrix-vector product summing each row in the same order): two ``GearPairSimulator`` of the same case,
one stepping through this checkout's ``libgearte_step.so`` (``gearte_physics.kernel.LIB``), the other
through the reference binary's ``gk_step`` and ``gk_outputs`` (``--reference``, default: the binary
committed on ``main``, taken with ``git show``). Everything else (the transition tables, the start
state) is this checkout's Python and library for both.

Case: ``rig_parameters(fault="crack", load_Nm=10)``, 600 rpm, h = 1e-4 s, the rig's housing chain on;
grade 7 adds ``benchmarks/rig.py``'s ``GRADE7``. The GearPair's inputs are the rig's: the servo motor
and the powder brake (``gearte_physics.servo_motor``, ``powder_brake``, their default parameters as in
the rig, the brake's residual drag added) stepped in the rig master's Gauss-Seidel order on a
reference-build simulator's speeds, recorded once, then fed to both simulators alike.

1. Bit identity: both simulators step ``--check-s`` simulated seconds (through ``step``, hand-backs
   to Python included) and, after every step, the state (``get_state``), the outputs
   (``output_values``), the kernel's whole scalar array and its output buffer are compared as raw
   64-bit patterns (``np.array_equal`` on ``uint64`` views: equal bit for bit, NaN and signed zeros
   included). Again after the timed rounds.
2. CPU µs per ``gk_step`` (ctypes, one call per step, the inputs written into the kernel's scalars as
   ``benchmarks/rig.py`` part 1 does), new and reference in interleaved rounds of ``--steps`` on the
   next recorded inputs (which goes first alternating from round to round), the fastest of ``--rounds``, minus the same loop calling an empty kernel
   function; the speed-up is reference / new.

Ends with one JSON line: per case ``identical`` (bool), ``steps_compared``, ``first_difference``
(step or null), ``new_us``, ``reference_us``, ``speedup``, and ``load_average`` (start, end).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from cosim.rig import rig_parameters  # noqa: E402
from cosim.ssp import preset_ratio  # noqa: E402
from rig import GRADE7, KernelGear  # noqa: E402

KERNEL_BINARY = "fmu_src/gearte_physics/_kernel/libgearte_step.so"
STEP_S = 1e-4


def reference_library(path: str | None, tmp: Path):
    """The reference binary loaded under a path of its own (so that the dynamic loader cannot hand
    back this checkout's library), its gk_step / gk_outputs prototyped as ``kernel`` does."""
    from gearte_physics import kernel

    dst = tmp / "libgearte_step_reference.so"
    if path is None:
        blob = subprocess.run(["git", "-C", str(ROOT), "show", f"main:{KERNEL_BINARY}"], check=True,
                              capture_output=True).stdout
        dst.write_bytes(blob)
    elif Path(path).resolve() == kernel.LIBRARY_PATH.resolve():
        shutil.copyfile(path, dst)
    else:
        dst = Path(path)
    lib = ctypes.CDLL(str(dst))
    lib.gk_abi.restype = ctypes.c_int64
    lib.gk_abi.argtypes = []
    if lib.gk_abi() != kernel.LIB.gk_abi():
        raise SystemExit("the reference binary has another struct layout (gk_abi differs): not comparable")
    lib.gk_source_sha256.restype = ctypes.c_char_p
    for name in ("gk_step", "gk_outputs"):
        getattr(lib, name).restype = kernel.LIB.gk_step.restype
        getattr(lib, name).argtypes = kernel.LIB.gk_step.argtypes
    return lib


def rig_inputs(values: dict, n_steps: int, ref_lib) -> tuple[list[float], list[float]]:
    """The GearPair's inputs (tau_in, tau_load, N·m) over ``n_steps`` of the rig's loop: motor, then
    brake, then gear, each motor / brake step reading the gear's speeds at the step's start."""
    from gearte_physics.powder_brake import PowderBrake, PowderBrakeParameters
    from gearte_physics.servo_motor import ServoMotor

    omega_ref = values["gear.omega_in_start"]
    motor = ServoMotor()
    motor.initialise(values["motor.tau_start_Nm"])
    brake = PowderBrake(PowderBrakeParameters(residual_torque_Nm=values["brake.residual_torque_Nm"]))
    brake.initialise(values["brake.torque_Nm"])
    tau_in = motor.shaft_torque_Nm()
    gear = KernelGear(values, tau_in, brake.output(omega_ref * preset_ratio(values["gear.preset"])))
    bind(gear, ref_lib)
    sim = gear.sim
    ti, tl = [], []
    for _ in range(n_steps):
        o = sim.outputs()
        a = motor.step(omega_ref, o["omega_in"], STEP_S)
        b = brake.step(values["brake.torque_Nm"], o["omega_out"], STEP_S)
        sim.step(a, b, STEP_S)
        ti.append(a)
        tl.append(b)
    return ti, tl


def bind(gear: KernelGear, lib) -> None:
    """Step ``gear``'s simulator through ``lib``'s gk_step and gk_outputs."""
    gear.sim._kstep = lib.gk_step
    gear.sim._koutputs = lib.gk_outputs


def raw_row(sim) -> np.ndarray:
    """Everything a step leaves, as 64-bit patterns: state, outputs, the kernel's scalars and output buffer."""
    row = np.concatenate([np.asarray(sim.get_state(), dtype=np.float64),
                          np.asarray(sim.output_values(), dtype=np.float64),
                          np.ctypeslib.as_array(sim._kS).astype(np.float64), sim._kout])
    return row.view(np.uint64)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reference", default=None, help="reference libgearte_step.so (default: main's committed one)")
    ap.add_argument("--grades", default="0,7", help="cases: 0 and/or 7, comma-separated")
    ap.add_argument("--check-s", type=float, default=2.0, help="simulated seconds compared bit for bit (>= 2 s)")
    ap.add_argument("--steps", type=int, default=2000, help="steps per timed round")
    ap.add_argument("--rounds", type=int, default=15, help="timed rounds (interleaved; the fastest counts)")
    args = ap.parse_args(argv)
    grades = [g.strip() for g in args.grades.split(",")]
    if not grades or any(g not in ("0", "7") for g in grades):
        ap.error(f"--grades: 0 and/or 7, comma-separated; got {args.grades!r}")
    if not args.check_s > 0.0:
        ap.error(f"--check-s must be > 0 s, got {args.check_s}")
    from gearte_physics import kernel

    if kernel.LIB is None:
        raise SystemExit(f"this checkout's kernel is unavailable: {kernel.STATUS}")
    load0 = os.getloadavg()
    n_check = int(round(args.check_s / STEP_S))
    n_total = n_check + args.rounds * args.steps
    figures = {"benchmark": "kernel_against_reference", "new": kernel.STATUS, "cases": {}}
    print(f"new: {kernel.STATUS}; load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    with tempfile.TemporaryDirectory(prefix="gearte_kernel_ref_") as tmp:
        ref = reference_library(args.reference, Path(tmp))
        figures["reference"] = ref.gk_source_sha256().decode()[:12]
        print(f"reference: {args.reference or 'main:' + KERNEL_BINARY} (source sha256 {figures['reference']})")
        for g in grades:
            case = f"grade {g}"
            values = rig_parameters(fault="crack", load_Nm=10.0, **(GRADE7 if g == "7" else {}))
            ti, tl = rig_inputs(values, n_total, ref)
            new, old = KernelGear(values, ti[0], tl[0]), KernelGear(values, ti[0], tl[0])
            bind(old, ref)
            first = None
            for k in range(n_check):
                new.sim.step(ti[k], tl[k], STEP_S)
                old.sim.step(ti[k], tl[k], STEP_S)
                if first is None and not np.array_equal(raw_row(new.sim), raw_row(old.sim)):
                    first = k
            t = {"new": [], "reference": [], "call": []}
            for r in range(args.rounds):
                a = ti[n_check + r * args.steps:n_check + (r + 1) * args.steps]
                b = tl[n_check + r * args.steps:n_check + (r + 1) * args.steps]
                if r % 2:              # the order alternates from round to round
                    t["reference"].append(old.run(a, b))
                    t["new"].append(new.run(a, b))
                else:
                    t["new"].append(new.run(a, b))
                    t["reference"].append(old.run(a, b))
                t["call"].append(new.run_call_floor(a, b))
            same_after = np.array_equal(raw_row(new.sim), raw_row(old.sim))
            us = {k: 1e6 * min(v) / args.steps for k, v in t.items()}
            res = {"identical": first is None and same_after, "steps_compared": n_check,
                   "first_difference": first, "identical_after_timing": same_after,
                   "new_us": round(us["new"] - us["call"], 3), "reference_us": round(us["reference"] - us["call"], 3),
                   "ctypes_call_us": round(us["call"], 3),
                   "handed_back": new.handed_back + old.handed_back}
            res["speedup"] = round(res["reference_us"] / res["new_us"], 3)
            figures["cases"][case] = res
            print(f"{case}: {n_check} steps compared bit for bit: {'identical' if res['identical'] else 'DIFFERENT'}"
                  f" (first difference {first}, after the timing {same_after}); CPU us per gk_step (fastest of "
                  f"{args.rounds} x {args.steps}, minus an empty call {us['call']:.2f}): new {res['new_us']:.2f}, "
                  f"reference {res['reference_us']:.2f}, speed-up {res['speedup']:.3f}x")
    load1 = os.getloadavg()
    print(f"load average at the end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    figures["load_average"] = [round(x, 2) for x in (*load0, *load1)]
    print(json.dumps(figures))
    return 0 if all(c["identical"] for c in figures["cases"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
