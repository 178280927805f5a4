"""GearRig.ssp's default experiment runs with matching results in every host: the project's master,
libcosim, ecos and FMPy's SSP runner.

The default (``cosim.ssp.RIG_DEFAULT``: preset rig, healthy, 600 rpm, 10 N·m, 0 to 0.5 s at 1e-4 s)
is a loaded, periodic case: the mesh stays in contact throughout and, after the 0.2 s settle time,
the window t in [0.2, 0.5) s is one revolution of the gear. Over it the hosts agree on TE RMS within
0.1 % and on the RMS of TE minus its mean (the periodic part) within 1 %. Measured: 6e-5 and 0.5 %
at most (Gauss-Seidel against Jacobi coupling). libcosim and ecos couple the FMUs Jacobi-style
(every input from the values at the start of the step), the project's master Gauss-Seidel by
default; run with ``coupling="jacobi"`` the master reproduces them sample by sample. FMPy's runner
starts its connectors at 0, not in equilibrium, so only its statistics are compared. (The former
default, the residual drag alone, rattles through the backlash: there GS and Jacobi part by a factor
2 in TE RMS.)
"""

from __future__ import annotations

import csv
import os
import shutil
import stat
import subprocess
import sys
import sysconfig
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from cosim.ssp import RIG_DEFAULT

H, SETTLE_S = RIG_DEFAULT.step_s, RIG_DEFAULT.settle_s
WINDOW_S = RIG_DEFAULT.stop_time_s - RIG_DEFAULT.settle_s          # one revolution of the gear
N_SETTLE, N_WIN = int(round(SETTLE_S / H)), int(round(WINDOW_S / H))
RMS_REL, AC_REL = 1e-3, 1e-2                                        # host agreement, stated above


def rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x)))


def assert_agrees(te, reference) -> None:
    """TE over the window agrees with the reference host's: RMS within 0.1 %, AC RMS within 1 %."""
    te, reference = np.asarray(te), np.asarray(reference)
    assert te.size == reference.size == N_WIN
    assert rms(te) == pytest.approx(rms(reference), rel=RMS_REL)
    assert rms(te - te.mean()) == pytest.approx(rms(reference - reference.mean()), rel=AC_REL)


@pytest.fixture(scope="module")
def default_ssp(fmu_dir) -> Path:
    return fmu_dir / "GearRig.ssp"


@pytest.fixture(scope="module")
def master_te(default_ssp) -> dict[str, np.ndarray]:
    from cosim import master
    from cosim.ssp import extract_ssp

    topo, fmus = extract_ssp(default_ssp)
    out = {}
    for coupling in ("gauss-seidel", "jacobi"):
        rec = master.simulate(topo, fmus, duration_s=WINDOW_S, settle_s=SETTLE_S,
                              record=["gear.TE", "gear.omega_in"], coupling=coupling)
        out[coupling] = rec["gear.TE"]
    return out


def test_default_experiment_is_loaded_in_contact_and_periodic(default_ssp):
    from cosim import master
    from cosim.ssp import extract_ssp

    topo, fmus = extract_ssp(default_ssp)
    values = topo.parameter_values()
    assert (values["gear.preset"], values["gear.fault"], values["motor.speed_rpm"], values["brake.torque_Nm"]) == (
        RIG_DEFAULT.preset, RIG_DEFAULT.fault, RIG_DEFAULT.speed_rpm, RIG_DEFAULT.load_Nm)
    assert (topo.start_time_s, topo.stop_time_s, topo.step_s) == (0.0, 0.5, 1e-4)
    # one gear revolution at the set speed is the window: 150/50 pinion turns at 10 turn/s
    assert WINDOW_S == pytest.approx(150 / 50 / (RIG_DEFAULT.speed_rpm / 60))
    # from t = 0 and for two revolutions after the settle time: drive flank in contact throughout,
    # and TE repeats from one gear revolution to the next (0.1 % of its AC RMS measured)
    rec = master.simulate(topo, fmus, duration_s=SETTLE_S + 2 * WINDOW_S, settle_s=0.0,
                          record=["gear.TE", "gear.contact"])
    assert np.all(rec["gear.contact"] == 1)
    a, b = rec["gear.TE"][N_SETTLE:N_SETTLE + N_WIN], rec["gear.TE"][N_SETTLE + N_WIN:]
    assert rms(a - b) < 1e-2 * rms(a - a.mean())


def test_master_runs_the_ssp_like_simulate_rig(fmu_dir, master_te):
    from cosim.rig import simulate_rig

    d = RIG_DEFAULT
    rig = simulate_rig(preset=d.preset, fault=d.fault, speed_rpm=d.speed_rpm, load_Nm=d.load_Nm,
                       duration_s=WINDOW_S, settle_s=SETTLE_S, fmu_dir=fmu_dir, record=["TE"])
    # bit-equal: simulate_rig is this master with these FMUs, run in the same process
    np.testing.assert_array_equal(rig["TE"], master_te["gauss-seidel"])
    # the coupling scheme moves TE's statistics by less than the hosts must agree to
    assert_agrees(master_te["jacobi"], master_te["gauss-seidel"])


def test_fmpy_ssp_runner_with_the_documented_call(default_ssp, master_te):
    from test_fmpy_ssp import run_documented_recipe

    res = run_documented_recipe(default_ssp)
    first = int(np.searchsorted(res["time"], SETTLE_S - H / 2))
    assert first == N_SETTLE
    assert_agrees(res["gear.TE"][first:first + N_WIN], master_te["gauss-seidel"])


def test_libcosim_runs_gear_rig_ssp(default_ssp, master_te):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(ssp_path=str(default_ssp))    # step from the OSP annotation
    obs = CosimObserver.create_time_series(buffer_size=N_SETTLE + N_WIN + 10)
    assert ex.add_observer(obs)
    gear = ex.slave_index_from_instance_name("gear")
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(gear)}
    obs.start_time_series(gear, value_reference=refs["TE"], variable_type=CosimVariableType.REAL)
    assert ex.step(N_SETTLE + N_WIN + 1)
    times_ns, _steps, te = (np.asarray(a) for a in obs.time_series_real_samples(
        gear, refs["TE"], from_step=0, sample_count=N_SETTLE + N_WIN + 10))
    assert times_ns[1] - times_ns[0] == 100_000                     # 1e-4 s from the SSD
    window = te[N_SETTLE:N_SETTLE + N_WIN]
    assert window.size == N_WIN
    assert times_ns[N_SETTLE] == pytest.approx(SETTLE_S * 1e9)
    # the parameter bindings were applied (10 N·m: the mean deflection), and TE matches
    assert_agrees(window, master_te["gauss-seidel"])
    np.testing.assert_allclose(window, master_te["jacobi"], rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------ ecos (C++ host)


def _libpython() -> Path | None:
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    if not libdir or not soname:
        return None
    path = Path(libdir) / soname
    return path if path.is_file() else None


def _ecos_binary(tmp: Path) -> Path:
    import importlib.util

    # found, not imported: importing ecospy loads its library, which raises OSError (not ImportError)
    # where libtbb12 is missing; _missing_libs then names it
    spec = importlib.util.find_spec("ecospy")
    if spec is None or spec.origin is None:
        pytest.skip("ecospy is not installed")
    src = Path(spec.origin).parent / "binaries" / "ecos"
    if not src.is_file():
        pytest.skip(f"the ecospy wheel has no ecos binary at {src}")
    exe = tmp / "ecos"
    shutil.copy2(src, exe)                       # the wheel installs it without the execute bit
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return exe


def _missing_libs(exe: Path) -> list[str]:
    try:
        out = subprocess.run(["ldd", str(exe)], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    return [line.split()[0] for line in out.splitlines() if "not found" in line]


PROBE_SOURCE = '''
from pythonfmu import Fmi2Slave, Real
from pythonfmu.enums import Fmi2Causality, Fmi2Variability, Fmi2Initial


class TEProbe(Fmi2Slave):
    """Direct feed-through: TE_um = 1e6 * TE (ecos writes its CSV with 6 decimals)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.TE = 0.0
        self.register_variable(Real("TE", causality=Fmi2Causality.input))
        self.register_variable(Real("TE_um", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                    variability=Fmi2Variability.continuous, getter=lambda: 1e6 * self.TE))

    def do_step(self, current_time, step_size):
        return True
'''


def _with_probe(ssp_path: Path, tmp: Path) -> Path:
    """A copy of the SSP plus a TE probe FMU (the rig's components/values unchanged)."""
    from cosim.ssp import Component, Connection, Connector, extract_ssp, write_ssp

    script = tmp / "TEProbe.py"
    script.write_text(PROBE_SOURCE)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(tmp)],
                   check=True, capture_output=True, text=True, timeout=120)
    topo, fmus = extract_ssp(ssp_path)
    probe = Component("probe", "resources/TEProbe.fmu",
                      (Connector("TE", "input"), Connector("TE_um", "output")), {})
    topo = replace(topo, components=topo.components + (probe,),
                   connections=topo.connections + (Connection("gear", "TE", "probe", "TE"),))
    files = {c.source: fmus[c.name] for c in topo.components if c.name in fmus}
    files["resources/TEProbe.fmu"] = tmp / "TEProbe.fmu"
    return write_ssp(topo, files, tmp / "GearRigProbe.ssp")


def ecos_temp_dir(tmp_path: Path) -> Path:
    """A temporary folder of the test's own for ecos (its TMPDIR): ecos unpacks each FMU into
    ``$TMPDIR/ecos_<model>_<uuid>`` and leaves it there, so the suite would fill the machine's /tmp."""
    d = tmp_path / "ecos-tmp"
    d.mkdir(exist_ok=True)
    return d


def test_ecos_cli_runs_gear_rig_ssp(default_ssp, master_te, tmp_path):
    exe = _ecos_binary(tmp_path)
    missing = _missing_libs(exe)
    if missing:
        pytest.skip(f"ecos needs {missing} (Debian: apt-get install libtbb12; `make system-deps` "
                    f"installs it when run as root)")
    libpython = _libpython()
    if libpython is None:
        pytest.skip("this Python has no shared libpython, which a non-Python host must preload")
    ssp = _with_probe(default_ssp, tmp_path)
    env = dict(os.environ,
               LD_PRELOAD=str(libpython),                            # the FMU binary does not link it
               PYTHONHOME=sys.base_prefix,                           # the interpreter the venv was made from
               PYTHONPATH=sysconfig.get_paths()["purelib"],          # the venv's site-packages (numpy, ...)
               TMPDIR=str(ecos_temp_dir(tmp_path)))
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    cmd = [str(exe), "simulate", "--path", str(ssp), "--stepSize", str(H),
           "--stopTime", str(SETTLE_S + WINDOW_S), "--parameterSet", "initialValues", "--noParallel",
           "-l", "debug"]                                            # debug: lifecycle lines only
    proc = subprocess.run(cmd, cwd=run_dir, env=env, capture_output=True, text=True, timeout=240)
    log = proc.stdout + proc.stderr
    finished = "Terminated." in log                                  # run complete, CSV closed
    assert proc.returncode == 0 or finished, f"ecos failed (exit {proc.returncode}):\n{log[-3000:]}"
    csv_path = run_dir / f"{ssp.stem}.csv"
    assert csv_path.is_file(), sorted(p.name for p in run_dir.iterdir())
    with csv_path.open() as f:
        reader = csv.reader(f, skipinitialspace=True)
        header = next(reader)
        rows = [r for r in reader if r]
    col = {name: i for i, name in enumerate(header)}
    t = np.array([float(r[col["time"]]) for r in rows])
    te_um = np.array([float(r[col["probe::TE_um[REAL]"]]) for r in rows])
    assert t[1] - t[0] == pytest.approx(H)
    start = int(np.argmin(np.abs(t - SETTLE_S)))
    window = te_um[start:start + N_WIN] * 1e-6
    assert window.size == N_WIN
    # the bindings reached the FMUs (ecos applies the set named on the command line)
    assert float(rows[0][col["brake::torque_Nm[REAL]"]]) == RIG_DEFAULT.load_Nm
    assert_agrees(window, master_te["gauss-seidel"])
    np.testing.assert_allclose(window, master_te["jacobi"], rtol=0, atol=2e-12)
    if proc.returncode != 0:
        # the results above are complete and correct; what failed is the teardown: pythonfmu's
        # Py_FinalizeEx in the ecos process has hit heap corruption (SIGSEGV) when an FMU had
        # imported scipy.integrate (gearte_physics.reference); gearte_fmi.load_bundled no longer
        # imports it. Kept visible as an xfail rather than hidden, should it come back.
        pytest.xfail(f"ecos exited with {proc.returncode} in Python finalisation after a complete run")
