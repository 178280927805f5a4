"""GearRig.ssp over the three native FMUs (``build-fmu --native``) in libcosim and in the ecos CLI, with
no Python in ecos's process, and the three in fmpy's C container FMU.

The case and the criteria are test_ssp_hosts.py's: the default experiment (healthy, 600 rpm, 10 N.m,
0.2 s settle, then one revolution of the gear at 1e-4 s). libcosim and ecos couple Jacobi-style, so
they are compared with the master run Jacobi-style on the same FMUs sample by sample (the same binaries
do the same arithmetic: the difference is the CSV's rounding or nothing), and with the master's
default Gauss-Seidel coupling by the window's statistics (TE RMS within 0.1 %, its periodic part
within 1 %, as for the pythonfmu set).

ecos is run without LD_PRELOAD, PYTHONHOME or PYTHONPATH: the native FMUs need no Python. Its CSV has
6 decimals, so TE (about 1e-5 m) cannot be read from it; the mesh force ``F_mesh`` (about 160 N, the
mesh stiffness times TE plus damping) and ``omega_out`` (about 21 rad/s) are compared instead, within
half a unit of the 6th decimal plus 1e-9 of the channel's RMS (libcosim's TE parts from the Jacobi
master's by ~2e-13 of its RMS: not bit for bit, so a value next to a rounding boundary may print on
the other side).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from test_ssp_hosts import (N_SETTLE, N_WIN, SETTLE_S, WINDOW_S, H, _ecos_binary, _missing_libs, assert_agrees,
                             ecos_temp_dir)

CSV_HALF_UNIT = 0.5e-6                   # ecos writes 6 decimals


@pytest.fixture(scope="module")
def native_ssp(tmp_path_factory):
    from cosim.cli import main

    out = tmp_path_factory.mktemp("native_ssp")
    assert main(["build-fmu", "--native", "--out", str(out)]) == 0
    return out / "GearRig.ssp"


@pytest.fixture(scope="module")
def master(native_ssp):
    from cosim import master as master_mod
    from cosim.ssp import extract_ssp

    topo, fmus = extract_ssp(native_ssp)
    out = {}
    for coupling in ("gauss-seidel", "jacobi"):
        out[coupling] = master_mod.simulate(topo, fmus, duration_s=WINDOW_S, settle_s=SETTLE_S,
                                            record=["gear.TE", "gear.F_mesh", "gear.omega_out"], coupling=coupling)
    return out


def test_libcosim_runs_the_native_gear_rig_ssp(native_ssp, master):
    """In a child process: libcosim loaded in a process makes the pythonfmu export library return its
    refusals before the first step as fmi2Warning (docs/fmi-hosts.md), which later tests of this
    process would see."""
    pytest.importorskip("libcosimpy")
    code = f"""
import json
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_ssp_file(ssp_path={str(native_ssp)!r})
obs = CosimObserver.create_time_series(buffer_size={N_SETTLE + N_WIN + 10})
assert ex.add_observer(obs)
gear = ex.slave_index_from_instance_name("gear")
refs = {{v.name.decode(): v.reference for v in ex.slave_variables(gear)}}
obs.start_time_series(gear, value_reference=refs["TE"], variable_type=CosimVariableType.REAL)
ok = ex.step({N_SETTLE + N_WIN + 1})
t, _, te = obs.time_series_real_samples(gear, refs["TE"], from_step=0, sample_count={N_SETTLE + N_WIN + 10})
print(json.dumps({{"ok": ok, "t_ns": list(t), "TE": list(te)}}))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    times_ns, te = np.asarray(out["t_ns"]), np.asarray(out["TE"])
    assert out["ok"] and times_ns[1] - times_ns[0] == 100_000
    assert times_ns[N_SETTLE] == pytest.approx(SETTLE_S * 1e9)
    window = te[N_SETTLE:N_SETTLE + N_WIN]
    assert_agrees(window, master["gauss-seidel"]["gear.TE"])
    jac = master["jacobi"]["gear.TE"]
    rel = float(np.max(np.abs(window - jac))) / float(np.sqrt(np.mean(jac ** 2)))
    print(f"libcosim against the Jacobi master (native FMUs): max |dTE| / RMS = {rel:.3g}")
    assert rel <= 1e-9


def test_ecos_cli_runs_the_native_gear_rig_ssp_without_python(native_ssp, master, tmp_path):
    exe = _ecos_binary(tmp_path)
    missing = _missing_libs(exe)
    if missing:
        pytest.skip(f"ecos needs {missing} (Debian: apt-get install libtbb12; `make system-deps` installs it)")
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH")}
    env["TMPDIR"] = str(ecos_temp_dir(tmp_path))
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    cmd = [str(exe), "simulate", "--path", str(native_ssp), "--stepSize", str(H),
           "--stopTime", str(SETTLE_S + WINDOW_S), "--parameterSet", "initialValues", "--noParallel", "-l", "warn"]
    proc = subprocess.run(cmd, cwd=run_dir, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    with (run_dir / f"{native_ssp.stem}.csv").open() as f:
        reader = csv.reader(f, skipinitialspace=True)
        header = next(reader)
        rows = [r for r in reader if r]
    col = {name: i for i, name in enumerate(header)}
    t = np.array([float(r[col["time"]]) for r in rows])
    assert t[1] - t[0] == pytest.approx(H)
    start = int(np.argmin(np.abs(t - SETTLE_S)))
    for name in ("F_mesh", "omega_out"):
        got = np.array([float(r[col[f"gear::{name}[REAL]"]]) for r in rows])[start:start + N_WIN]
        ref = master["jacobi"][f"gear.{name}"]
        assert got.size == N_WIN
        diff = float(np.max(np.abs(got - ref)))
        print(f"ecos against the Jacobi master (native FMUs): max |d{name}| = {diff:.3g}")
        bound = CSV_HALF_UNIT + 1e-9 * float(np.sqrt(np.mean(ref ** 2)))
        assert diff <= bound, f"{name}: ecos and the Jacobi master differ by {diff:.3g} > {bound:.3g}"
    f_gs = master["gauss-seidel"]["gear.F_mesh"]
    got = np.array([float(r[col["gear::F_mesh[REAL]"]]) for r in rows])[start:start + N_WIN]
    assert_agrees(got, f_gs)


def _container_fmu(ssp_path, out_dir):
    """fmpy's C container FMU (``fmpy.container_fmu``) over the SSP's three FMUs: the SSD's connections,
    its bound values as the container's parameters (start = the bound value), TE as its output."""
    import copy
    import uuid

    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable

    from cosim.ssp import extract_ssp

    topo, fmus = extract_ssp(ssp_path)
    comps, cvars, mapping = {}, {}, {}
    for c in topo.components:
        md = read_model_description(str(fmus[c.name]))
        comps[c.name] = Component(name=c.name, filename=fmus[c.name], modelDescription=md)
        cvars[c.name] = {v.name: v for v in md.modelVariables}
    variables = [ModelVariable(type="Real", variability="continuous", causality="independent", name="time")]
    for c in topo.components:
        for name, value in c.parameters.items():
            v = cvars[c.name][name]
            start = repr(float(value)) if v.type == "Real" else str(value) if v.type == "String" else str(int(value))
            cv = ModelVariable(type="Integer" if v.type == "Enumeration" else v.type, variability="fixed",
                               causality="parameter", initial="exact", name=f"{c.name}.{name}", start=start)
            variables.append(cv)
            mapping[cv] = [(comps[c.name], v)]
    te = ModelVariable(type="Real", variability="continuous", causality="output", initial="calculated", name="TE")
    variables.append(te)
    mapping[te] = [(comps["gear"], cvars["gear"]["TE"])]

    def float64(v):
        # fmpy 0.3.32 writes a connection's type as the FMI 2 name ("Real"), which its container binary
        # refuses ("unknown variant `Real`"): the connectors are passed as Float64 copies
        v = copy.copy(v)
        v.type = "Float64"
        return v

    connections = [Connection(comps[c.start_element], [float64(cvars[c.start_element][c.start_connector])],
                              comps[c.end_element], [float64(cvars[c.end_element][c.end_connector])])
                   for c in topo.connections]
    md = ModelDescription(fmiVersion="2.0", modelName="GearRigContainer",
                          instantiationToken="{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "urn:gearte:test:container")) + "}",
                          defaultExperiment=DefaultExperiment(stopTime=repr(SETTLE_S + WINDOW_S), stepSize=repr(H)),
                          coSimulation=CoSimulation(fixedInternalStepSize=H), modelVariables=variables)
    config = Configuration(parallelDoStep=False, modelDescription=md, components=list(comps.values()),
                           connections=connections, variableMappings=mapping)
    work = out_dir / "container"
    work.mkdir()
    create_container_fmu(config, work, out_dir / "GearRigContainer.fmu")
    return out_dir / "GearRigContainer.fmu"


def test_fmpys_container_fmu_runs_the_three_native_fmus(native_ssp, master, tmp_path):
    """The container steps every component from the inputs of the step's start (Jacobi), but does not
    propagate the connections before its components' initialisation: the gear starts in the
    equilibrium of its start inputs, not the rig's (TE 4.3e-6 m at t = 0 against the master's 5.2e-6).
    So, as for FMPy's SSP runner, only the window's statistics after the settle time are compared,
    with the master run Jacobi-style: TE RMS within 0.1 %, its periodic part within 1 % (observed:
    0.03 % and 0.35 %)."""
    from fmpy import simulate_fmu

    fmu = _container_fmu(native_ssp, tmp_path)
    res = simulate_fmu(str(fmu), stop_time=SETTLE_S + WINDOW_S, step_size=H, output_interval=H)
    first = int(np.searchsorted(res["time"], SETTLE_S - H / 2))
    assert first == N_SETTLE
    assert_agrees(res["TE"][first:first + N_WIN], master["jacobi"]["gear.TE"])
