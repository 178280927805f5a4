#!/usr/bin/env python3
"""Benchmark: the rig (GearRig.ssp) on the native and the pythonfmu FMUs, under the master's C and
Python step loops, and the native GearPair alone against the C step kernel, in one run on one case.

    python benchmarks/rig.py [--grades 0,7] [--repeats 5] [--sim-s 1.0] [--floor]

Case: ``rig_parameters(fault="crack", load_Nm=10)``, 600 rpm, h = 1e-4 s, the rig's housing chain on
(its SSP); grade 7 adds :data:`GRADE7`. CPU time is the figure (the machine may be shared: wall time
moves with the load, whose average is printed at the start and the end); every figure is the fastest
of interleaved rounds.

1. The native GearPair alone, fed the torques the GearPair gets in the rig (recorded from a rig run
   on the native FMUs): per step fmpy's ``FMU2Slave.setReal(tau_in, tau_load) + doStep(1e-4 s)`` on
   the native GearPair.fmu, minus the same calls on an empty native FMU (`EMPTY_MODEL_C` compiled here
   against the same FMI layer with GearPair's variables: the FMI layer's and fmpy's own cost) = the
   model work; against the C kernel's own step: ``gk_step`` through ctypes on the Python
   ``GearPairSimulator`` of the same case (the inputs written into the kernel's scalars), minus the
   same loop calling an empty kernel function. Target model work / kernel step <= 1.2. The two see
   the same inputs in the same order after ``--gear-warmup`` steps (their tables built), and their
   outputs are compared there. Then instantiate + initialise of fresh native GearPair instances
   (wall and CPU), target <= 0.3 s.
2. The rig, ``--sim-s`` per run, on the pythonfmu FMUs and on the native ones (``gear-cosim
   build-fmu --native`` into a temp folder), each under the C loop (`cosim.rig_loop`) and the Python
   loop (``loop="python"``): CPU and wall µs per step of the run right after ``initialise`` (``first``:
   a fresh native GearPair builds its transition tables then, per instance) and of the same
   instance's third run (``steady``), the real-time factor, and the CPU speed-ups. Targets: native against
   pythonfmu under the Python master >= 2.5x at grade 0, >= 1.8x at grade 7 (steady).
3. ``--floor``: the rig on the pythonfmu FMUs against three EMPTY pythonfmu FMUs with the rig FMUs'
   interfaces (generated here; what pythonfmu's FMI calls cost by themselves), first case only.

Ends with one JSON line: ``gear_alone`` and ``rig`` per case, ``rig_cpu_speedups``, ``targets``
(value, met) and ``load_average``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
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

#: the grade-7 case's GearPair values (beside the rig's housing chain, on by its SSP)
GRADE7 = {"accuracy_grade": 7, "pinion_specimen": 3, "gear_specimen": 1, "mounting": 2}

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
    """CPU and wall seconds of the rig per (build, loop), in interleaved rounds (each round runs every
    combination once, so all see the same machine load); the fastest of ``repeats`` rounds.

    Each run is a fresh ``Master`` on the combination's FMUs: ``first`` is ``Master.run(n_steps)``
    right after ``initialise`` (what a fresh instance costs: the native GearPair builds its transition
    tables per instance, the pythonfmu one takes them from its process-wide cache once a first
    instance built them), ``steady`` the same instance's ``n_steps`` after ``n_steps`` more, untimed
    (at grade 7 a few tables are still met in the second simulated second).
    A round before the timed ones is run untimed (the pythonfmu build's process-wide tables)."""
    combos = [(b, lp) for b in fmus_by_build for lp in ("python", "c")]
    times = {c: {"first": [], "steady": []} for c in combos}
    for r in range(repeats + 1):
        for build, loop in combos:
            with cm.Master(topology, fmus_by_build[build], record=record, parameters=parameters, loop=loop) as m:
                if m.loop != loop:
                    raise RuntimeError(f"the {loop} loop was asked for, {m.loop} ran")
                m.initialise()
                for part in ("first", None, "steady"):
                    w0, c0 = time.perf_counter(), time.process_time()
                    m.run(n_steps)
                    if r and part:
                        times[(build, loop)][part].append((time.process_time() - c0, time.perf_counter() - w0))
    return {c: {part: min(v) for part, v in t.items()} for c, t in times.items()}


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


# ---- the native GearPair alone: model work against the C kernel's own step, and its set-up ----------

#: an empty native model with GearPair's variables (``EMPTY_MODEL_C`` compiled against the native
#: FMI layer, fmu.c, with GearPair's variables.h): every hook returns at once, so its doStep is what
#: the FMI layer and fmpy's call path cost by themselves
EMPTY_CONFIG_H = """/* an empty GearPair (benchmarks/rig.py): GearPair's variables, no model */
#ifndef EMPTY_CONFIG_H
#define EMPTY_CONFIG_H
#define N_MODEL_STATE 1
typedef struct { int unused; } ModelData;
#endif
"""
EMPTY_MODEL_C = """/* an empty GearPair model (benchmarks/rig.py): every hook returns at once */
#include <string.h>
#include "fmu.h"
const char *const MODEL_STATE_NAMES[N_MODEL_STATE] = {"unused"};
int model_check_parameters(const double *v, char *why, size_t n) { (void)v; (void)why; (void)n; return 0; }
void model_reset(Instance *inst) { memset(&inst->m, 0, sizeof inst->m); }
void model_free(Instance *inst) { (void)inst; }
int model_setup(Instance *inst, char *why, size_t n) { (void)inst; (void)why; (void)n; return 0; }
void model_outputs_before_init(Instance *inst) { (void)inst; }
int model_step(Instance *inst, double t, double h, char *why, size_t n) {
    (void)inst; (void)t; (void)h; (void)why; (void)n; return 0; }
void model_get_state(const Instance *inst, double *s) { (void)inst; s[0] = 0.0; }
int model_check_state(Instance *inst, const double *v, const char (*str)[GV_STRING_SIZE], int phase,
                      int params_valid, const double *s, char *why, size_t n) {
    (void)inst; (void)v; (void)str; (void)phase; (void)params_valid; (void)s; (void)why; (void)n; return 0; }
int model_check_outputs(const double *v, const double *s, char *why, size_t n) {
    (void)v; (void)s; (void)why; (void)n; return 0; }
void model_set_state(Instance *inst, const double *s) { (void)inst; (void)s; }
"""


def compile_empty_native(src: Path, so: Path, guid: str) -> None:
    """Compile the empty model (`EMPTY_CONFIG_H`, `EMPTY_MODEL_C`, GearPair's variables.h, written into
    the folder `src`) against the native FMI layer into `so`, with build.sh's flags and
    ``--no-undefined`` (a hook fmu.h declares and the empty model lacks fails here, not in the host)."""
    native = ROOT / "fmu_src" / "gearte_native"
    src.mkdir(parents=True, exist_ok=True)
    shutil.copy2(native / "GearPair" / "variables.h", src / "variables.h")
    (src / "config.h").write_text(EMPTY_CONFIG_H)
    (src / "model.c").write_text(EMPTY_MODEL_C)
    proc = subprocess.run([shutil.which("gcc") or "gcc", "-std=c99", "-O2", "-ffp-contract=off", "-shared", "-fPIC",
                           "-fvisibility=hidden", f"-DMODEL_GUID=\"{guid}\"", "-DGEARTE_SOURCE_SHA256=\"empty\"",
                           "-include", str(native / "src" / "glibc_compat.h"), f"-I{src}", f"-I{native / 'src'}",
                           "-Wl,--no-undefined", "-o", str(so), str(native / "src" / "fmu.c"), str(src / "model.c"),
                           str(native / "src" / "wander.c"), str(native / "src" / "rng.c"), "-lm"],
                          capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"the empty native GearPair does not build:\n{proc.stderr[-2000:]}")


def build_empty_native(gear_fmu: Path, out_dir: Path) -> Path | None:
    """The native GearPair.fmu's extracted folder with its binary replaced by the empty model's (same
    FMI layer, flags of build.sh, the GUID of the modelDescription); None without gcc."""
    from fmpy import extract, read_model_description

    if shutil.which("gcc") is None:
        return None
    unzip = Path(extract(str(gear_fmu), unzipdir=str(out_dir / "unzipped")))
    compile_empty_native(out_dir / "EmptyGearPair", unzip / "binaries" / "linux64" / "GearPair.so",
                         read_model_description(str(gear_fmu)).guid)
    return unzip


#: outputs compared between the native FMU and the kernel's simulator after the warm-up (same case)
CHECK_OUTPUTS = ("omega_in", "theta_in", "DTE", "F_mesh", "x_p", "a_housing")


class NativeGear:
    """One native GearPair instance (or the empty one) under fmpy's FMU2Slave, inputs held."""

    def __init__(self, md, unzip: Path, values: dict, tau_in: float, tau_load: float, name: str):
        from fmpy.fmi2 import FMU2Slave

        w0, c0 = time.perf_counter(), time.process_time()
        var = {v.name: v for v in md.modelVariables}
        s = self.s = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        for k, v in values.items():
            vr = [var[k].valueReference]
            if var[k].type == "String":
                s.setString(vr, [v])
            elif var[k].type == "Real":
                s.setReal(vr, [float(v)])
            else:
                s.setInteger(vr, [int(v)])
        self.vin = [var["tau_in"].valueReference, var["tau_load"].valueReference]
        s.setReal(self.vin, [tau_in, tau_load])
        s.exitInitializationMode()
        self.setup_wall_s, self.setup_cpu_s = time.perf_counter() - w0, time.process_time() - c0
        self.vr_check = [var[n].valueReference for n in CHECK_OUTPUTS]
        self.t = 0.0

    def run(self, tau_in, tau_load) -> float:
        """CPU seconds of one setReal(tau_in, tau_load) + doStep(1e-4 s) per pair of input values."""
        set_real, do_step, vin, t, h = self.s.setReal, self.s.doStep, self.vin, self.t, 1e-4
        c0 = time.process_time()
        for a, b in zip(tau_in, tau_load):
            set_real(vin, [a, b])
            do_step(t, h)
            t += h
        cpu = time.process_time() - c0
        self.t = t
        return cpu

    def check_values(self) -> list[float]:
        return list(self.s.getReal(self.vr_check))

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


class KernelGear:
    """The Python GearPairSimulator of the same case, stepped through the compiled kernel's gk_step
    directly (ctypes, one call per step; a non-DONE return code, e.g. tables to build, is handed to
    the simulator's own handling and counted)."""

    def __init__(self, values: dict, tau_in: float, tau_load: float):
        from gearte_physics import kernel
        from gearte_physics.dynamics import GearPairParameters, GearPairSimulator
        from gearte_physics.faults import parse_fault
        from gearte_physics.housing import COUPLINGS, HousingChain
        from gearte_physics.presets import get_preset

        if kernel.LIB is None:
            raise RuntimeError(f"the step kernel is unavailable: {kernel.STATUS}")
        g = {k[5:]: v for k, v in values.items() if k.startswith("gear.")}
        preset = get_preset(g.pop("preset"))
        fault = parse_fault(g.pop("fault"), preset=preset)
        omega = g.pop("omega_in_start")
        housing = g.pop("housing", 0)
        chain = HousingChain(coupling=COUPLINGS[housing - 1]) if housing else None
        prm = GearPairParameters.from_preset(preset, fault, observer=chain, **g)
        self.sim = GearPairSimulator(prm, step_s=1e-4)
        if not self.sim.kernel_in_use:
            raise RuntimeError("the simulator does not run the compiled kernel")
        self.sim.initialise(omega, tau_in, tau_load)
        self.u = (tau_in, tau_load)
        self.handed_back = 0
        self.abi = kernel.LIB.gk_abi

    def warm(self, tau_in, tau_load):
        for a, b in zip(tau_in, tau_load):
            self.sim.step(a, b, 1e-4)

    def run(self, tau_in, tau_load) -> float:
        """CPU seconds of one gk_step per pair of input values (written into the kernel's scalars
        S_TAU_IN, S_TAU_LOAD first, as the simulator's step does)."""
        sim = self.sim
        kstep, p, S = sim._kstep, sim._ksimp, sim._kS
        c0 = time.process_time()
        for a, b in zip(tau_in, tau_load):
            S[34] = a
            S[35] = b
            rc = kstep(p)
            if rc:
                self.handed_back += 1
                sim._kernel_after(rc, a, b, 1e-4, sim._tab)
                S[36], S[39] = 1e-4, 0.0
        return time.process_time() - c0

    def run_with_outputs(self, tau_in, tau_load) -> float:
        """As :meth:`run`, each step followed by gk_outputs (what an FMU's doStep must also do: its
        outputs after the step); a timing split, not the target's figure."""
        sim = self.sim
        kstep, kout, p, S = sim._kstep, sim._koutputs, sim._ksimp, sim._kS
        c0 = time.process_time()
        for a, b in zip(tau_in, tau_load):
            S[34] = a
            S[35] = b
            rc = kstep(p)
            if rc:
                self.handed_back += 1
                sim._kernel_after(rc, a, b, 1e-4, sim._tab)
                S[36], S[39] = 1e-4, 0.0
            kout(p)
        return time.process_time() - c0

    def run_call_floor(self, tau_in, tau_load) -> float:
        """CPU seconds of the same loop with an empty kernel function (gk_abi) called instead."""
        abi, S = self.abi, self.sim._kS
        S0, S1 = S[34], S[35]
        c0 = time.process_time()
        for a, b in zip(tau_in, tau_load):
            S[34] = a
            S[35] = b
            abi()
        cpu = time.process_time() - c0
        S[34], S[35] = S0, S1
        return cpu

    def check_values(self) -> list[float]:
        o = self.sim.outputs()
        return [float(o[n]) for n in CHECK_OUTPUTS]


def rig_gear_inputs(topology, fmus, parameters, n_steps: int) -> tuple[list[float], list[float]]:
    """The GearPair's inputs over ``n_steps`` of the rig on ``fmus`` (C loop): the motor's and the
    brake's torques (``tau_in``, ``tau_load``) as recorded at each step."""
    with cm.Master(topology, fmus, record=["motor.tau", "brake.tau"], parameters=parameters, loop="c") as m:
        m.initialise()
        rec = m.run(n_steps)
    return rec[:n_steps, 0].tolist(), rec[:n_steps, 1].tolist()


def gear_alone(topology, fmus: dict, tmp: Path, cases: dict, steps: int, rounds: int, warmup: int,
               setups: int) -> dict:
    """Per case: the native GearPair's setReal + doStep, the empty native FMU's and gk_step, CPU s
    per step (the fastest of ``rounds`` interleaved rounds of ``steps``), fed the torques the
    GearPair gets in the rig (recorded from a rig run on the same FMUs: `rig_gear_inputs`), after
    ``warmup`` steps in which the transition tables are built; the native GearPair's instantiate +
    initialise (fastest of ``setups`` fresh instances, wall and CPU). The native FMU and the kernel's
    simulator see the same inputs in the same order, and their outputs are compared after the
    warm-up (the same case: they agree to rounding)."""
    from fmpy import extract, read_model_description

    gear_fmu = fmus["gear"]
    md = read_model_description(str(gear_fmu))
    unzip = Path(extract(str(gear_fmu), unzipdir=str(tmp / "gear_native")))
    empty_unzip = build_empty_native(gear_fmu, tmp / "gear_empty")
    if empty_unzip is None:
        raise RuntimeError("gcc is needed to build the empty native FMU of the GearPair comparison")
    out = {}
    for case, values in cases.items():
        ti, tl = rig_gear_inputs(topology, fmus, values, warmup + rounds * steps)
        gear_values = {k[5:]: v for k, v in values.items() if k.startswith("gear.")}
        setup = []
        for i in range(setups):
            g = NativeGear(md, unzip, gear_values, ti[0], tl[0], f"setup{i}")
            setup.append((g.setup_wall_s, g.setup_cpu_s))
            g.close()
        nat = NativeGear(md, unzip, gear_values, ti[0], tl[0], "gear")
        emp = NativeGear(md, empty_unzip, gear_values, ti[0], tl[0], "empty")
        ker = KernelGear(values, ti[0], tl[0])
        ker_out = KernelGear(values, ti[0], tl[0])   # the same, for the split with gk_outputs
        nat.run(ti[:warmup], tl[:warmup])
        ker.warm(ti[:warmup], tl[:warmup])
        ker_out.warm(ti[:warmup], tl[:warmup])
        v_n, v_k = nat.check_values(), ker.check_values()
        rel = max(abs(a - b) / max(abs(a), abs(b), 1e-300) for a, b in zip(v_n, v_k))
        t = {"native": [], "empty": [], "kernel": [], "kernel_outputs": [], "call": []}
        for r in range(rounds):
            a, b = ti[warmup + r * steps:warmup + (r + 1) * steps], tl[warmup + r * steps:warmup + (r + 1) * steps]
            t["native"].append(nat.run(a, b))
            t["empty"].append(emp.run(a, b))
            t["kernel"].append(ker.run(a, b))
            t["kernel_outputs"].append(ker_out.run_with_outputs(a, b))
            t["call"].append(ker.run_call_floor(a, b))
        us = {k: 1e6 * min(v) / steps for k, v in t.items()}
        for g in (nat, emp):
            g.close()
        model = us["native"] - us["empty"]
        kern = us["kernel"] - us["call"]
        out[case] = {"native_doStep_us": us["native"], "empty_doStep_us": us["empty"], "model_work_us": model,
                     "gk_step_us": us["kernel"], "ctypes_call_us": us["call"], "kernel_step_us": kern,
                     "model_over_kernel": model / kern, "handed_back": ker.handed_back + ker_out.handed_back,
                     "kernel_step_outputs_us": us["kernel_outputs"] - us["call"],
                     "model_over_kernel_outputs": model / (us["kernel_outputs"] - us["call"]),
                     "check_native": dict(zip(CHECK_OUTPUTS, v_n)), "check_max_rel_diff": rel,
                     "warmup_steps": warmup,
                     "setup_wall_s": min(w for w, _ in setup), "setup_cpu_s": min(c for _, c in setup)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", default=None, help="folder with the pythonfmu GearRig.ssp (default: the cache)")
    ap.add_argument("--repeats", type=int, default=5, help="timed rounds of the rig comparison (fastest)")
    ap.add_argument("--sim-s", type=float, default=1.0, help="simulated seconds per rig run")
    ap.add_argument("--fault", default="crack", help="GearPair fault of the case")
    ap.add_argument("--load-nm", type=float, default=10.0, help="brake load of the case, N·m")
    ap.add_argument("--grades", default="0,7", help="cases: 0 (grade 0) and/or 7 (GRADE7), comma-separated")
    ap.add_argument("--gear-steps", type=int, default=2000, help="steps per round of the GearPair-alone part")
    ap.add_argument("--gear-rounds", type=int, default=15, help="rounds of the GearPair-alone part (fastest)")
    ap.add_argument("--gear-warmup", type=int, default=20000,
                    help="untimed steps first in the GearPair-alone part (its tables built on the way)")
    ap.add_argument("--gear-setups", type=int, default=5, help="fresh native GearPair instances timed (fastest)")
    ap.add_argument("--floor", action="store_true",
                    help="also the rig against three empty pythonfmu FMUs (first case; builds them: slow)")
    args = ap.parse_args(argv)
    grades = [g.strip() for g in args.grades.split(",")]
    if not grades or any(g not in ("0", "7") for g in grades):
        ap.error(f"--grades: 0 and/or 7, comma-separated; got {args.grades!r}")

    from cosim.fmus import resolve_fmu_dir

    py_dir = resolve_fmu_dir(args.fmu_dir, build="pythonfmu")
    topology, fmus = extract_ssp(py_dir / SSP_NAME)
    h = topology.step_s
    n_steps = int(round(args.sim_s / h))
    record = [f"gear.{c}" for c in GEAR_OUTPUTS] + list(TORQUE_CHANNELS.values())
    cases = {f"grade {g}": rig_parameters(fault=args.fault, load_Nm=args.load_nm, **(GRADE7 if g == "7" else {}))
             for g in grades}
    load0 = os.getloadavg()
    print(f"rig case: fault {args.fault}, {args.load_nm:g} N·m, 600 rpm, h = {h:g} s, the rig's housing chain on "
          f"(its SSP); grade 7 adds {GRADE7}. CPU time is the figure (a shared machine: wall moves with the "
          f"load); fastest of interleaved rounds. Load average {load0[0]:.1f} {load0[1]:.1f} {load0[2]:.1f}")
    figures: dict = {"benchmark": "rig", "fault": args.fault, "load_Nm": args.load_nm, "speed_rpm": 600.0,
                     "step_s": h, "sim_s": args.sim_s, "grade7": GRADE7, "housing": 1}
    with tempfile.TemporaryDirectory(prefix="gearte_bench_") as tmp:
        native_fmus, native_names = build_native_fmus(Path(tmp) / "native")
        # 1. the native GearPair alone: model work against the kernel's own step; instantiate + initialise
        gear = gear_alone(topology, native_fmus, Path(tmp), cases, args.gear_steps, args.gear_rounds,
                          args.gear_warmup, args.gear_setups)
        print(f"native GearPair alone (fmpy FMU2Slave setReal + doStep(1e-4 s), fed the rig's recorded torques), "
              f"CPU us per step, fastest of {args.gear_rounds} interleaved rounds x {args.gear_steps} steps after "
              f"{args.gear_warmup} warm-up steps:")
        for case, g in gear.items():
            print(f"  {case}: GearPair {g['native_doStep_us']:.2f} - empty native FMU {g['empty_doStep_us']:.2f}"
                  f" = model work {g['model_work_us']:.2f}; gk_step {g['gk_step_us']:.2f} - empty ctypes call "
                  f"{g['ctypes_call_us']:.2f} = kernel step {g['kernel_step_us']:.2f}; model work / kernel step "
                  f"{g['model_over_kernel']:.3f} (target <= 1.2); split: gk_step + gk_outputs (the outputs a "
                  f"doStep must also make) {g['kernel_step_outputs_us']:.2f}, model work / that "
                  f"{g['model_over_kernel_outputs']:.3f}; outputs after the warm-up: largest relative "
                  f"difference {g['check_max_rel_diff']:.1e} (same case); kernel steps handed back "
                  f"{g['handed_back']}")
            print(f"  {case}: instantiate + initialise of the native GearPair {g['setup_wall_s']:.3f} s wall, "
                  f"{g['setup_cpu_s']:.3f} s CPU (target <= 0.3 s; fastest of {args.gear_setups} fresh instances)")
        # 2. the rig: builds x loops
        # the floor of the native rig: the native ServoMotor and PowderBrake with the empty native GearPair
        empty_gear = Path(shutil.make_archive(str(Path(tmp) / "EmptyGearPair"), "zip",
                                              str(Path(tmp) / "gear_empty" / "unzipped")))
        empty_gear = empty_gear.rename(empty_gear.with_suffix(".fmu"))
        builds = {"pythonfmu": fmus, "native": native_fmus, "native-empty-gear": {**native_fmus, "gear": empty_gear}}
        rig = {}
        for case, params in cases.items():
            rig[case] = time_builds_and_loops(topology, builds, record, params, n_steps, args.repeats)
        if args.floor:
            params = next(iter(cases.values()))
            empty = build_empty_fmus(topology, fmus, Path(tmp) / "empty")
            rig_runs, rig_setup = time_master(topology, fmus, record, params, n_steps, args.repeats)
            floor_runs, floor_setup = time_master(topology, empty, record, params, n_steps, args.repeats)
            fmpy_floor = time_fmpy_api_floor(topology, empty, record, n_steps) / args.sim_s
    print(f"the rig, {args.sim_s:g} s per run ({n_steps} steps), native FMUs: {', '.join(native_names) or 'none'}; "
          f"CPU us per step (wall), fastest of {args.repeats} interleaved rounds; 'first' = the {args.sim_s:g} s "
          f"after initialise (a fresh native GearPair builds its tables then), 'steady' = the same instance's "
          f"{args.sim_s:g} s after {args.sim_s:g} s more:")
    table, ratios = {}, {}
    for case, res in rig.items():
        table[case] = {}
        for (build, loop), parts in res.items():
            row = {}
            for part, (cpu, wall) in parts.items():
                row[part] = {"cpu_us_per_step": round(1e6 * cpu / n_steps, 3),
                             "wall_us_per_step": round(1e6 * wall / n_steps, 3),
                             "real_time_factor": round(args.sim_s / wall, 3)}
            table[case][f"{build}+{loop}"] = row
            print(f"  {case}, {build:>9} FMUs, {loop:>6} loop: first {row['first']['cpu_us_per_step']:7.2f} "
                  f"({row['first']['wall_us_per_step']:.2f}), steady {row['steady']['cpu_us_per_step']:7.2f} "
                  f"({row['steady']['wall_us_per_step']:.2f}); real-time factor steady "
                  f"{row['steady']['real_time_factor']:.2f}")
        r = {}
        for part in ("steady", "first"):
            cpu = {k: v[part][0] for k, v in res.items()}
            r[f"pythonfmu/native, python loop, {part}"] = cpu[("pythonfmu", "python")] / cpu[("native", "python")]
            r[f"pythonfmu/native, c loop, {part}"] = cpu[("pythonfmu", "c")] / cpu[("native", "c")]
            r[f"python/c loop, native, {part}"] = cpu[("native", "python")] / cpu[("native", "c")]
            r[f"pythonfmu+python / native+c, {part}"] = cpu[("pythonfmu", "python")] / cpu[("native", "c")]
        ratios[case] = r
        for k, v in r.items():
            print(f"  {case}: CPU speed-up {k}: {v:.2f}x")
        floor = {lp: res[("native-empty-gear", lp)]["steady"][0] for lp in ("python", "c")}
        gear_in_rig = res[("native", "c")]["steady"][0] - floor["c"]
        best = res[("pythonfmu", "python")]["steady"][0] / floor["python"]
        print(f"  {case}: split (steady CPU us per step): the native rig with an empty native GearPair "
              f"{1e6 * floor['python'] / n_steps:.2f} under the Python loop, {1e6 * floor['c'] / n_steps:.2f} under "
              f"the C loop; the GearPair's part of the native rig {1e6 * gear_in_rig / n_steps:.2f}; so with a "
              f"GearPair that cost nothing the native rig under the Python loop would be {best:.2f}x faster than "
              f"the pythonfmu one")
        r["pythonfmu+python / native-empty-gear+python, steady (ceiling)"] = best
    targets = {}
    for case, g in gear.items():
        targets[f"{case}: model work / kernel step <= 1.2"] = (round(g["model_over_kernel"], 3),
                                                               g["model_over_kernel"] <= 1.2)
        targets[f"{case}: native GearPair instantiate + initialise <= 0.3 s (CPU)"] = (
            round(g["setup_cpu_s"], 3), g["setup_cpu_s"] <= 0.3)
    for case in rig:
        need = 1.8 if case == "grade 7" else 2.5
        x = ratios[case]["pythonfmu/native, python loop, steady"]
        targets[f"{case}: rig native vs pythonfmu FMUs, Python master >= {need}x"] = (round(x, 3), x >= need)
    print("targets:")
    for k, (v, ok) in targets.items():
        print(f"  {'met   ' if ok else 'MISSED'} {k}: {v}")
    if args.floor:
        rig_s = min(rig_runs) / args.sim_s
        floor = min(floor_runs) / args.sim_s
        print(f"  {next(iter(cases))}, pythonfmu FMUs: rig {rig_s:.3f} s per simulated s (wall), three empty "
              f"pythonfmu FMUs {floor:.3f} (ratio {rig_s / floor:.2f}); through FMU2Slave.setReal/doStep/getReal "
              f"{fmpy_floor:.3f}; set-up {rig_setup:.2f} s against {floor_setup:.2f}")
        figures.update({"floor": {"rig_s_per_sim_s": round(rig_s, 4), "floor_s_per_sim_s": round(floor, 4),
                                  "fmpy_api_floor_s_per_sim_s": round(fmpy_floor, 4)}})
    load1 = os.getloadavg()
    print(f"load average at the end {load1[0]:.1f} {load1[1]:.1f} {load1[2]:.1f}")
    status = sorted({m.kernel.STATUS for name, m in list(sys.modules.items())
                     if name.startswith("_gearte_bundled_") and name.endswith("_gearte_physics")
                     and hasattr(m, "kernel")})
    figures.update({"native_fmus": native_names,
                    "gear_alone": {c: {k: (round(v, 4) if isinstance(v, float) and k != "check_max_rel_diff" else v)
                                       for k, v in g.items() if k != "check_native"} for c, g in gear.items()},
                    "rig": table, "rig_cpu_speedups": {c: {k: round(v, 3) for k, v in r.items()}
                                                       for c, r in ratios.items()},
                    "targets": {k: {"value": v, "met": ok} for k, (v, ok) in targets.items()},
                    "pythonfmu_kernel": "; ".join(status) or "unknown",
                    "load_average": [round(x, 2) for x in (*load0, *load1)]})
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
