"""The native rig (GearRig.fmu over the three native FMUs) in the shipped C host, on Linux and under wine64.

``gear-cosim build-fmu --native`` writes ``GearRig.fmu`` over the native ServoMotor, PowderBrake and
GearPair: one C FMU (``host/rig_fmu.c``) coupling them as the project's master does (Gauss-Seidel in
the SSD's order motor, brake, gear; the same initialisation), with ``binaries/linux64/GearRig.so``
and ``binaries/win64/GearRig.dll``. The C host (``host/gearte_host.c``) loads it with dlopen, or, as
``gearte_host.exe`` under wine64, loads ``GearRig.dll``, which loads the three win64 DLLs: no Python
in either process.

What must hold, over 0.1 s at 1e-4 s of a cracked tooth at 900 rpm and 5 N.m (a loaded case, in
contact throughout, so rounding is not amplified by impacts over this span):

- the Linux host gives the master's channels over the same native FMUs within 1e-9 of each channel's
  RMS (the same binaries do the same arithmetic in the same order; observed: bit for bit);
- the win64 host under wine64 gives the Linux host's channels within 1e-9 of each channel's RMS (the
  DLLs are compiled from the same sources, `-ffp-contract=off`, but call msvcrt's libm, whose last
  bits may differ from glibc's; the drive line is damped and the mesh stays in contact, so such
  differences stay at rounding level);
- the Linux host's TE equals the pythonfmu rig's (the master over the pythonfmu FMUs) within 1e-9 of
  its RMS: the native GearPair equals the pythonfmu one to that bound where rounding has not parted
  the runs (tests/test_native_gearpair.py), and this loaded 0.1 s case is one of those.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description

import gearte_native
from cosim import rig_fmu
from cosim.rig import rig_parameters, simulate_rig

from native_fmu_runs import first_difference

SPEED, LOAD, N, H = 900.0, 5.0, 1000, 1e-4
REL_RMS = 1e-9


def _wine():
    for candidate in (shutil.which("wine64"), "/usr/lib/wine/wine64"):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    return None


@pytest.fixture(scope="module")
def native_rig(tmp_path_factory):
    """(extracted GearRig.fmu folder, its model description, the folder of the native FMUs)."""
    from cosim.cli import main

    out = tmp_path_factory.mktemp("native_rig")
    assert main(["build-fmu", "--native", "--out", str(out)]) == 0
    fmu = rig_fmu.build_rig_fmu(out / "GearRig.ssp", out / "rig" / "GearRig.fmu",
                                parameters=rig_parameters(fault="crack", load_Nm=10.0))
    folder = out / "rig" / "extracted"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    for binary in folder.rglob("binaries/*/*"):
        binary.chmod(0o755)
    return folder, read_model_description(str(fmu)), out


@pytest.fixture(scope="module")
def linux_host(tmp_path_factory):
    path = tmp_path_factory.mktemp("host") / "gearte_host"
    shutil.copy(gearte_native.host_executable("linux64"), path)
    path.chmod(0o755)
    return path


def _host(prefix, host, folder, md, out_csv, to_path=str, env=None):
    """The host's run of GearRig: (array (N + 1, outputs), output names)."""
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    cmd = [*prefix, str(host), to_path(folder), "GearRig", md.guid, repr(N * H), repr(H), to_path(out_csv),
           "--real", f"{rig_fmu.VR_SPEED}={SPEED!r}", "--real", f"{rig_fmu.VR_LOAD}={LOAD!r}"]
    for v in outputs:
        cmd += ["--output", f"{v.valueReference}={v.name}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, WINEDEBUG="-all", **(env or {})))
    assert proc.returncode == 0, proc.stderr[-3000:]
    data = np.genfromtxt(out_csv, delimiter=",", names=True)
    names = [v.name for v in outputs]
    assert data.shape == (N + 1,)
    return np.column_stack([data[n] for n in names]), names


def _master(fmu_dir, names):
    ref = simulate_rig(fault="crack", speed_rpm=SPEED, load_Nm=LOAD, duration_s=(N + 1) * H, settle_s=0.0,
                       fmu_dir=fmu_dir)
    return np.column_stack([np.asarray(ref[n], dtype=float)[:N + 1] for n in names])


def test_native_gearrig_fmu_has_both_binaries_and_needs_no_tool(native_rig):
    folder, md, _ = native_rig
    assert md.coSimulation.needsExecutionTool is False
    assert (folder / "binaries" / "linux64" / "GearRig.so").is_file()
    assert (folder / "binaries" / "win64" / "GearRig.dll").is_file()
    for comp, model in (("motor", "ServoMotor"), ("brake", "PowderBrake"), ("gear", "GearPair")):
        assert (folder / "resources" / comp / "binaries" / "win64" / f"{model}.dll").is_file()


def test_pythonfmu_gearrig_fmu_is_linux64_only(fmu_dir, tmp_path):
    """The pythonfmu FMUs have no win64 binary: a win64 GearRig.dll over them could not load them."""
    fmu = rig_fmu.build_rig_fmu(fmu_dir / "GearRig.ssp", tmp_path / "GearRig.fmu")
    names = zipfile.ZipFile(fmu).namelist()
    assert "binaries/linux64/GearRig.so" in names and not any(n.startswith("binaries/win64/") for n in names)


def test_linux_host_runs_the_native_rig_as_the_master_does(native_rig, linux_host, tmp_path, fmu_dir):
    folder, md, native_dir = native_rig
    host, names = _host([], linux_host, folder, md, tmp_path / "linux.csv")
    master = _master(native_dir, names)
    problem = first_difference(master, host, names, REL_RMS)
    assert problem is None, f"C host (GearRig.so) against the master on the native FMUs: {problem}"
    print(f"C host against the master on the native FMUs: {int(np.sum(master != host))} of {master.size} "
          "values differ")
    te = names.index("TE")
    assert np.std(host[:, te]) > 0 and abs(np.mean(host[200:, names.index("omega_in")]) - SPEED * np.pi / 30) < 1.0
    # against the pythonfmu rig (the master over the pythonfmu FMUs): TE within 1e-9 of its RMS
    py = _master(fmu_dir, ["TE"])[:, 0]
    rms = float(np.sqrt(np.mean(py ** 2)))
    rel = float(np.max(np.abs(host[:, te] - py))) / rms
    print(f"native C-host rig TE against the pythonfmu rig: max |diff| / RMS = {rel:.3g}")
    assert rel <= REL_RMS, f"native rig TE parts from the pythonfmu rig's by {rel:.3g} of its RMS"


def test_win64_host_under_wine_runs_the_native_rig_as_linux(native_rig, linux_host, tmp_path, tmp_path_factory):
    wine = _wine()
    if wine is None:
        pytest.skip("wine64 is not installed (`make system-deps` installs it as root: apt-get install "
                    "--no-install-recommends wine64)")
    folder, md, _ = native_rig
    linux, names = _host([], linux_host, folder, md, tmp_path / "linux.csv")
    prefix = {"WINEPREFIX": os.environ.get("WINEPREFIX", str(tmp_path_factory.getbasetemp() / "wineprefix"))}
    windows, _ = _host([wine], gearte_native.host_executable("win64"), folder, md, tmp_path / "win.csv",
                       to_path=lambda p: "Z:" + str(p).replace("/", "\\"), env=prefix)
    problem = first_difference(linux, windows, names, REL_RMS)
    assert problem is None, f"GearRig.dll under wine64 against GearRig.so: {problem}"
    rel = np.max(np.abs(linux - windows), axis=0) / np.sqrt(np.mean(linux ** 2, axis=0))
    print("win64 against linux64, max |diff| / RMS per channel: "
          + ", ".join(f"{n} {r:.3g}" for n, r in zip(names, rel)))
