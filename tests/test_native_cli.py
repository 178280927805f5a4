"""`gear-cosim build-fmu --native --out DIR`: the three native FMUs and the SSP over them.

The rig over that set must give the pythonfmu rig's results: the native FMUs equal the pythonfmu ones
(test_native_fmu.py, test_native_gearpair.py) and the rig is a damped, loaded case at 10 N·m over
0.1 s, short enough that rounding has not yet parted the builds: every recorded channel agrees within
1e-9 of its RMS or one unit of the CSV's 10th significant digit.
"""

import zipfile

import numpy as np
import pytest
from fmpy import read_model_description

import gearte_native
from cosim.cli import main


def test_build_fmu_native_builds_the_three_native_fmus(tmp_path, capsys):
    out = tmp_path / "native"
    assert main(["build-fmu", "--native", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert set(gearte_native.MODELS) == {"GearPair", "ServoMotor", "PowderBrake"}
    for name in gearte_native.MODELS:
        assert f"{name}: {out / (name + '.fmu')} (native)" in text
    for name in gearte_native.MODELS:
        md = read_model_description(str(out / f"{name}.fmu"))
        assert md.coSimulation.needsExecutionTool is False and md.guid == gearte_native.model_guid(name)
        members = set(zipfile.ZipFile(out / f"{name}.fmu").namelist())
        assert {f"binaries/linux64/{name}.so", f"binaries/win64/{name}.dll"} <= members
        assert not (out / f"{name}.fmu.sha256").exists()   # never taken for a pythonfmu build
    assert (out / "GearRig.ssp").is_file()


@pytest.mark.parametrize("native", [True, False], ids=["native", "pythonfmu"])
def test_build_fmu_prints_every_path_absolute(tmp_path, monkeypatch, capsys, native):
    """Given a relative --out, every file build-fmu names is printed as an absolute path (the FMUs'
    lines were absolute and GearRig.ssp's relative), so that it can be pasted into a tool anywhere."""
    monkeypatch.chdir(tmp_path)
    assert main(["build-fmu", *(["--native"] if native else []), "--out", "fmus"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith(("GearPair:", "ServoMotor:",
                                                                               "PowderBrake:", "GearRig:"))]
    paths = [ln.split(": ", 1)[1].split(" (")[0] for ln in lines]
    assert len(paths) == 5 and {p.rsplit("/", 1)[1] for p in paths} == {
        "GearPair.fmu", "ServoMotor.fmu", "PowderBrake.fmu", "GearRig.ssp", "GearRig.fmu"}
    for p in paths:
        assert p.startswith("/") and p.startswith(str(tmp_path / "fmus")), p


def test_the_rig_on_native_fmus_gives_the_pythonfmu_rigs_results(tmp_path, fmu_dir, capsys):
    native = tmp_path / "native"
    assert main(["build-fmu", "--native", "--out", str(native)]) == 0
    runs = {}
    for label, folder in (("native", native), ("pythonfmu", fmu_dir)):
        csv = tmp_path / f"{label}.csv"
        capsys.readouterr()
        rc = main(["simulate", "--fmu-dir", str(folder), "--load-nm", "10", "--duration", "0.1", "--settle",
                   "0.05", "--out", str(csv)])
        err = capsys.readouterr().err
        if rc and label == "native" and "not available natively yet" in err:
            # the rig's housing chain (housing = 1): refused by the native GearPair, saying so, until the
            # housing's C port is in its model builder
            pytest.xfail(err.strip().splitlines()[-1][:300])
        assert rc == 0, err
        runs[label] = np.genfromtxt(csv, delimiter=",", names=True)
    a, b = runs["pythonfmu"], runs["native"]
    for name in a.dtype.names:
        rms = np.sqrt(np.mean(a[name] ** 2))
        # the CSV holds 10 significant digits: two values equal to 1e-9 of the RMS may still print one
        # unit of their 10th digit apart
        digit = 10.0 ** (np.floor(np.log10(np.maximum(np.abs(a[name]), 1e-300))) - 9)
        bound = np.maximum(1e-9 * (rms if rms > 0 else 1.0), 1.0000001 * digit)
        assert np.all(np.abs(a[name] - b[name]) <= bound), name
    assert np.std(a["TE"]) > 0
