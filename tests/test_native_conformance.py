"""Conformance of the native FMUs and the native GearRig.fmu: fmpy's validation and the Modelica FMU
Compliance Checker (modelica-tools/FMUComplianceChecker).

The checker is not a Python package: it is built from source outside the repository (docs/native-fmu.md,
"Conformance"). The tests use the executable named by ``GEARTE_FMU_CHECKER``, else ``fmuCheck.linux64``
on PATH, else ``/tmp/h20/fcc/install/fmuCheck.linux64``, and skip, saying so, where there is none.
``GEARTE_FMU_CHECKER_WIN64`` names a win64 build (``fmuCheck.win64.exe``), run under wine64 on the
win64 binaries where both exist.

The checker loads each FMU, checks its model description, instantiates it, initialises it with its
start values and simulates it at 1e-4 s to 0.1 s; it must report no warning or error, from itself or
the FMU. What it simulated is checked too: GearRig's TE in the checker's output file (17 digits)
equals fmpy's run of the same FMU with the same steps within 1e-9 of its RMS (the same binary, the
same calls; observed: identical).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

NAMES = ("ServoMotor", "PowderBrake", "GearPair", "GearRig")
STEP_S, STOP_S = 1e-4, 0.1
DEFAULT_CHECKER = "/tmp/h20/fcc/install/fmuCheck.linux64"


def _checker(variable, on_path, default=None):
    for candidate in (os.environ.get(variable), shutil.which(on_path), default):
        if candidate and os.path.isfile(candidate):
            return candidate
    return None


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory):
    from cosim.cli import main

    out = tmp_path_factory.mktemp("conformance")
    assert main(["build-fmu", "--native", "--out", str(out)]) == 0
    assert (out / "GearRig.fmu").is_file()
    return out


def test_fmpy_validation_of_the_native_gearrig_fmu_is_clean(native_dir):
    assert validate_fmu(str(native_dir / "GearRig.fmu")) == []


def _check(cmd, out_csv, cwd, env=None):
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=cwd,
                          env=dict(os.environ, WINEDEBUG="-all", **(env or {})))
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    assert re.search(r"FMU reported:\s+0 warning\(s\) and error\(s\)", log), log[-3000:]
    assert re.search(r"Checker reported:\s+0 Warning\(s\)\s+0 Error\(s\)", log), log[-3000:]
    assert f"Simulation finished successfully at time {STOP_S:g}" in log, log[-3000:]
    return np.genfromtxt(out_csv, delimiter=",", names=True)


def _assert_gearrig_te_is_fmpys(fmu, result):
    """The checker's TE at its output times = fmpy's run with the same 1e-4 s steps there."""
    ref = simulate_fmu(str(fmu), stop_time=STOP_S, step_size=STEP_S, output_interval=STEP_S)
    rows = np.rint(result["time"] / STEP_S).astype(int)
    te, te_ref = result["TE"], ref["TE"][rows]
    rms = float(np.sqrt(np.mean(ref["TE"] ** 2)))
    assert np.std(te) > 0 and np.max(np.abs(te - te_ref)) <= 1e-9 * rms, np.max(np.abs(te - te_ref)) / rms


@pytest.mark.parametrize("name", NAMES)
def test_compliance_checker_reports_no_error_linux64(name, native_dir, tmp_path):
    exe = _checker("GEARTE_FMU_CHECKER", "fmuCheck.linux64", DEFAULT_CHECKER)
    if exe is None:
        pytest.skip("no FMU Compliance Checker (set GEARTE_FMU_CHECKER to a fmuCheck.linux64 built from "
                    "modelica-tools/FMUComplianceChecker: docs/native-fmu.md, Conformance)")
    fmu, out = native_dir / f"{name}.fmu", tmp_path / "out.csv"
    result = _check([exe, "-h", repr(STEP_S), "-s", repr(STOP_S), "-o", str(out), "-t", str(tmp_path),
                     str(fmu)], out, tmp_path)
    assert result["time"][-1] == pytest.approx(STOP_S)
    assert all(np.all(np.isfinite(result[n])) for n in result.dtype.names)
    if name == "GearRig":
        _assert_gearrig_te_is_fmpys(fmu, result)


@pytest.mark.parametrize("name", NAMES)
def test_compliance_checker_reports_no_error_win64(name, native_dir, tmp_path, tmp_path_factory):
    exe = _checker("GEARTE_FMU_CHECKER_WIN64", "fmuCheck.win64.exe")
    wine = next((w for w in (shutil.which("wine64"), "/usr/lib/wine/wine64") if w and os.access(w, os.X_OK)), None)
    if exe is None or wine is None:
        pytest.skip("no win64 FMU Compliance Checker (GEARTE_FMU_CHECKER_WIN64) or no wine64")
    fmu, out = native_dir / f"{name}.fmu", tmp_path / "out.csv"
    win = lambda p: "Z:" + str(p).replace("/", "\\")       # noqa: E731
    prefix = {"WINEPREFIX": os.environ.get("WINEPREFIX", str(tmp_path_factory.getbasetemp() / "wineprefix"))}
    result = _check([wine, exe, "-h", repr(STEP_S), "-s", repr(STOP_S), "-o", win(out), "-t", win(tmp_path),
                     win(fmu)], out, tmp_path, env=prefix)
    assert result["time"][-1] == pytest.approx(STOP_S)
    if name == "GearRig":
        _assert_gearrig_te_is_fmpys(fmu, result)
