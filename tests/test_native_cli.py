"""`gear-cosim build-fmu --native --out DIR`: the native FMUs that exist, the pythonfmu GearPair, the SSP.

The rig over that set (native ServoMotor and PowderBrake, pythonfmu GearPair) must give the pythonfmu
rig's results: the native FMUs equal the pythonfmu ones within 1e-9 of each output's RMS
(test_native_fmu.py) and the rig is a damped, loaded case at 10 N·m, so every recorded channel agrees
within 1e-9 of its RMS (observed: bit for bit).
"""

import zipfile

import numpy as np
from fmpy import read_model_description

import gearte_native
from cosim.cli import main


def test_build_fmu_native_builds_what_exists_and_says_what_does_not(tmp_path, capsys):
    out = tmp_path / "native"
    assert main(["build-fmu", "--native", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert ("GearPair: the native GearPair is not yet available; the pythonfmu GearPair.fmu is used"
            in text.splitlines()[0])
    for name in gearte_native.MODELS:
        md = read_model_description(str(out / f"{name}.fmu"))
        assert md.coSimulation.needsExecutionTool is False and md.guid == gearte_native.model_guid(name)
        members = set(zipfile.ZipFile(out / f"{name}.fmu").namelist())
        assert {f"binaries/linux64/{name}.so", f"binaries/win64/{name}.dll"} <= members
        assert not (out / f"{name}.fmu.sha256").exists()   # never taken for a pythonfmu build
    assert read_model_description(str(out / "GearPair.fmu")).coSimulation.needsExecutionTool is True
    assert (out / "GearRig.ssp").is_file()


def test_the_rig_on_native_fmus_gives_the_pythonfmu_rigs_results(tmp_path, fmu_dir):
    native = tmp_path / "native"
    assert main(["build-fmu", "--native", "--out", str(native)]) == 0
    runs = {}
    for label, folder in (("native", native), ("pythonfmu", fmu_dir)):
        csv = tmp_path / f"{label}.csv"
        assert main(["simulate", "--fmu-dir", str(folder), "--load-nm", "10", "--duration", "0.1", "--settle",
                     "0.05", "--out", str(csv)]) == 0
        runs[label] = np.genfromtxt(csv, delimiter=",", names=True)
    a, b = runs["pythonfmu"], runs["native"]
    for name in a.dtype.names:
        rms = np.sqrt(np.mean(a[name] ** 2))
        assert np.max(np.abs(a[name] - b[name])) <= 1e-9 * (rms if rms > 0 else 1.0), name
    assert np.std(a["TE"]) > 0
