"""The C host shipped for the tests (gearte_native/host/gearte_host.c), on Linux and under wine64.

The host loads an extracted FMU with dlopen (linux64) or LoadLibrary (win64), sets start values,
drives inputs with sines, steps at 1e-4 s and writes CSV with 17 digits. Its Linux run of a native FMU
must equal fmpy's run of the same FMU (the same binary and input values; the host's times are k h, fmpy's
loop adds h up, so the inputs may differ in the last bit): within 1e-9 of each output's RMS. Its win64
build under wine64 runs the win64 DLLs, compiled by mingw-w64 from the same sources against msvcrt's
libm: the results must equal the Linux ones within 1e-9 of each output's RMS (libm's last bits may
differ; the models are damped lags, so such differences do not grow).
"""

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

import gearte_native
from gearte_native import package

from native_fmu_runs import first_difference, run, sine

REL_RMS = 1e-9
WIN_HOST = gearte_native.host_executable("win64")


@pytest.fixture(scope="module")
def linux_host(tmp_path_factory):
    """The committed linux64 host, copied with its execute bit (an installed wheel may drop it)."""
    path = tmp_path_factory.mktemp("host") / "gearte_host"
    shutil.copy(gearte_native.host_executable("linux64"), path)
    path.chmod(0o755)
    return path

#: per model: parameters and sine inputs {name: (offset, amplitude, frequency Hz)}
CASES = {
    "ServoMotor": ({"tau_start_Nm": 1.0, "wander_rms_rad_s": 0.5, "wander_seed": 3, "pole_pairs": 3},
                   {"omega": (62.8, 0.4, 13.0)}),
    "PowderBrake": ({"torque_Nm": 10.0, "fluctuation_rms_frac": 0.05, "residual_torque_Nm": 0.3},
                    {"omega": (20.9, 3.0, 7.0)}),
}


def _wine():
    for candidate in (shutil.which("wine64"), "/usr/lib/wine/wine64"):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    return None


@pytest.fixture(scope="module")
def extracted(tmp_path_factory):
    """{name: (folder, model description)} of the native FMUs, built and unzipped."""
    out = tmp_path_factory.mktemp("native_host")
    result = {}
    for name, fmu in package.build_native_fmus(out).items():
        folder = out / name
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(folder)
        for binary in folder.glob("binaries/*/*"):
            binary.chmod(0o755)
        result[name] = (folder, read_model_description(str(fmu)))
    return result


def _arguments(md, parameters, inputs, outputs):
    vars_ = {v.name: v for v in md.modelVariables}
    args = []
    for name, value in parameters.items():
        v = vars_[name]
        flag = {"Real": "--real", "Integer": "--int", "Boolean": "--bool"}[v.type]
        args += [flag, f"{v.valueReference}={float(value)!r}" if v.type == "Real" else f"{v.valueReference}={int(value)}"]
    for name, (off, amp, f) in inputs.items():
        args += ["--sine", f"{vars_[name].valueReference}={off!r},{amp!r},{f!r}"]
    for name in outputs:
        args += ["--output", f"{vars_[name].valueReference}={name}"]
    return args


def _read_csv(path):
    data = np.genfromtxt(path, delimiter=",", names=True)
    return np.column_stack([data[n] for n in data.dtype.names[1:]])


def _host_run(command_prefix, host, folder, md, parameters, inputs, out_csv, to_path=str, env=None):
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    cmd = [*command_prefix, str(host), to_path(folder), md.coSimulation.modelIdentifier, md.guid, "0.5", "1e-4",
           to_path(out_csv), *_arguments(md, parameters, inputs, outputs)]
    env = dict(os.environ, WINEDEBUG="-all", **(env or {}))
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return _read_csv(out_csv), outputs


def test_the_hosts_are_built_from_the_shipped_sources(linux_host):
    out = subprocess.run([str(linux_host), "--source-sha256"], capture_output=True, text=True, check=True).stdout
    assert out.strip() == gearte_native.source_sha256()


def test_a_bad_command_line_exits_2_and_a_refused_parameter_exits_1(extracted, tmp_path, linux_host):
    proc = subprocess.run([str(linux_host), "only-one-argument"], capture_output=True, text=True)
    assert proc.returncode == 2 and "usage: gearte_host" in proc.stderr
    folder, md = extracted["ServoMotor"]
    speed = next(v for v in md.modelVariables if v.name == "speed_rpm").valueReference
    proc = subprocess.run([str(linux_host), str(folder), "ServoMotor", md.guid, "0.1", "1e-4", str(tmp_path / "x.csv"),
                           "--real", f"{speed}=7000"], capture_output=True, text=True)
    assert proc.returncode == 1
    assert "parameter speed_rpm must be in [0, 6000] rpm, got 7000.0" in proc.stderr
    proc = subprocess.run([str(linux_host), str(folder), "ServoMotor", "not-the-guid", "0.1", "1e-4",
                           str(tmp_path / "x.csv")], capture_output=True, text=True)
    assert proc.returncode == 1 and "fmuGUID must be this FMU's" in proc.stderr


@pytest.mark.parametrize("name", sorted(CASES))
def test_linux_host_gives_fmpys_results(name, extracted, tmp_path, linux_host):
    folder, md = extracted[name]
    parameters, inputs = CASES[name]
    host, outputs = _host_run([], linux_host, folder, md, parameters, inputs, tmp_path / "linux.csv")
    fmu = next(Path(folder).parent.glob(f"{name}.fmu"))
    ref, _ = run(fmu, parameters, {k: sine(*v) for k, v in inputs.items()}, stop_s=0.5)
    problem = first_difference(ref[1:], host, outputs, REL_RMS)   # the host records from exitInitializationMode on
    assert problem is None, f"{name}, C host against fmpy: {problem}"


@pytest.mark.parametrize("name", sorted(CASES))
def test_win64_binaries_under_wine_give_the_linux_results(name, extracted, tmp_path, tmp_path_factory, linux_host):
    wine = _wine()
    if wine is None:
        pytest.skip("wine64 is not installed (`make system-deps` installs it as root: apt-get install "
                    "--no-install-recommends wine64)")
    prefix = {"WINEPREFIX": os.environ.get("WINEPREFIX", str(tmp_path_factory.getbasetemp() / "wineprefix"))}
    folder, md = extracted[name]
    parameters, inputs = CASES[name]
    linux, outputs = _host_run([], linux_host, folder, md, parameters, inputs, tmp_path / "linux.csv")
    windows, _ = _host_run([wine], WIN_HOST, folder, md, parameters, inputs, tmp_path / "win.csv",
                           to_path=lambda p: "Z:" + str(p).replace("/", "\\"), env=prefix)
    problem = first_difference(linux, windows, outputs, REL_RMS)
    assert problem is None, f"{name}, win64 under wine64 against linux64: {problem}"
