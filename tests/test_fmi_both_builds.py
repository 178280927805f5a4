"""The same hostile FMI calls fed to both builds (pythonfmu and native) of GearPair, ServoMotor and
PowderBrake: the same status, the same logged text, the same category (docs/native-fmu.md: the
native FMUs refuse what the pythonfmu ones refuse, with the same messages). Each case runs in a child
process (``tests/fmi_raw_host.py``), so a crash fails the case instead of pytest."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

HOST = Path(__file__).with_name("fmi_raw_host.py")


@pytest.fixture(scope="module", params=["pythonfmu", "native"])
def fmus(request):
    """{name: path} of one build's FMU set."""
    return request.getfixturevalue("fmu_paths" if request.param == "pythonfmu" else "native_fmu_paths")


def run(fmu, script: str, phase: str = "stepping") -> dict:
    """``script`` run by the raw host on ``fmu``; its ``out`` dict (``log``: every message logged)."""
    r = subprocess.run([sys.executable, str(HOST), str(fmu), script + "\nout['log'] = log\n"],
                       capture_output=True, text=True, timeout=300,
                       env={**os.environ, "GEARTE_FMI_STDERR": "0", "RAW_HOST_PHASE": phase})
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.split("RESULT ", 1)[1])


def errors(res) -> list[str]:
    return [m for s, _c, m in res["log"] if s >= 3]


_INIT_WITH = """
from ctypes import c_uint, c_double, c_int
f.setupExperiment(startTime=0.0); f.enterInitializationMode()
for name, value in SETTINGS:
    t = md_types[name]
    if t == "Real":
        out.setdefault("set", []).append(fn["fmi2SetReal"](c, (c_uint * 1)(vr[name]), 1, (c_double * 1)(value)))
    else:
        out.setdefault("set", []).append(fn["fmi2SetInteger"](c, (c_uint * 1)(vr[name]), 1, (c_int * 1)(value)))
out["exit"] = fn["fmi2ExitInitializationMode"](c)
"""


def init_with(fmu, settings) -> dict:
    """exitInitializationMode after setting ``settings`` [(name, value)]."""
    script = ("md_types = {v.name: v.type for v in md.modelVariables}\nSETTINGS = " + repr(settings) + "\n"
              + _INIT_WITH)
    return run(fmu, script.replace("nan", "float('nan')").replace("inf", "float('inf')"), "instantiated")


@pytest.mark.parametrize("name", ["cogging_Nm", "ripple_e1_Nm", "ripple_e2_Nm", "ripple_e6_Nm"])
def test_a_ripple_amplitude_beyond_the_torque_limit_names_tau_max_Nm(fmus, name):
    """The pythonfmu ServoMotor named the physics' torque_limit_Nm ("cogging_Nm must be in [0,
    torque_limit_Nm = 12.0] N·m"), a variable the FMU does not have; both builds name tau_max_Nm."""
    res = init_with(fmus["ServoMotor"], [("tau_max_Nm", 12.0), (name, 100.0)])
    assert res["exit"] == 3
    text = f"parameter {name} must be in [0, tau_max_Nm = 12] N.m, got 100.0"
    assert any(text in m for m in errors(res)), errors(res)
    res = init_with(fmus["ServoMotor"], [("tau_max_Nm", 0.5), (name, 0.75)])
    assert any(f"parameter {name} must be in [0, tau_max_Nm = 0.5] N.m, got 0.75" in m for m in errors(res))


@pytest.mark.parametrize("fmu, name, value, declared_max", [
    ("ServoMotor", "wander_bandwidth_Hz", 1e300, 5000.0),
    ("ServoMotor", "wander_bandwidth_Hz", 5000.5, 5000.0),
    ("ServoMotor", "wander_rms_rad_s", 1e6, 6000 * 2 * math.pi / 60),
    ("ServoMotor", "ripple_phase_rad", 1e300, 2 * math.pi),
    ("ServoMotor", "ripple_phase_rad", -7.0, 2 * math.pi),
    ("PowderBrake", "fluctuation_bandwidth_Hz", 1e300, 5000.0),
    ("PowderBrake", "ripple_phase_rad", 1e300, 2 * math.pi),
])
def test_parameters_beyond_their_declared_max_are_refused(fmus, fmu, name, value, declared_max):
    """wander_bandwidth_Hz = 1e300 and friends were accepted with fmi2OK (no declared max): each has a
    physical max now, declared in the model description (the one variable table of both builds) and
    enforced at exitInitializationMode, and the value at the bound itself is accepted."""
    from fmpy import read_model_description

    var = {v.name: v for v in read_model_description(fmus[fmu]).modelVariables}[name]
    assert float(var.max) == pytest.approx(declared_max, rel=1e-15)
    res = init_with(fmus[fmu], [(name, value)])
    assert res["exit"] == 3
    assert any(f"parameter {name} must be in [" in m and f"got {value!r}" in m for m in errors(res)), errors(res)
    extra = [("wander_rms_rad_s", 1.0)] if name == "wander_bandwidth_Hz" else []
    res = init_with(fmus[fmu], extra + [(name, float(var.max))])
    assert res["exit"] == 0, errors(res)
