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


_TIMES = """
nan, inf = float("nan"), float("inf")
s = {}
def step(key, t, h=1e-4):
    n = len(log)
    s[key] = [fn["fmi2DoStep"](c, t, h, 1), [m for st, cat, m in log[n:] if st >= 3]]
step("first", 0.0)
step("skip", 5.0)                      # the review's case: 5 s right after t = 1e-4 s
step("repeat", 0.0)                    # the step already done
step("nan", nan)
step("inf", inf)
step("next", 1e-4)                     # the right one still steps
t = 2e-4
for k in range(997):                   # t as a master sums it: 1e-4 + 1e-4 + ...
    step("sum", t); t += 1e-4
step("k_h", 999 * 1e-4)                # as t0 + k h: the same point to rounding
step("edge_in", 1000 * 1e-4 * (1 + 0.5e-9))    # within the tolerance: relative 1e-9 + 1e-12 s
step("edge_out", 1001 * 1e-4 * (1 + 3e-9))     # beyond it
out["s"] = s
"""


@pytest.mark.parametrize("name", ["GearPair", "ServoMotor", "PowderBrake"])
def test_do_step_from_another_time_than_the_fmus_is_refused(fmus, name):
    """doStep(5.0, 1e-4) right after t = 1e-4 s, a repeated step and NaN or inf times returned fmi2OK:
    each is refused with fmi2Error and GearRig's wording ("fmi2DoStep from t = 5 s, the ServoMotor is at
    t = 0.0001 s"), the state kept (the next right step steps). The tolerance is relative 1e-9 of t plus
    1e-12 s: 998 steps summed as a master sums them, and t0 + k h, stay inside it (their rounding is
    k eps |t| at most, 2e-13 relative here); 0.5e-9 relative is accepted, 3e-9 refused."""
    res = run(fmus[name], _TIMES)["s"]
    assert res["first"][0] == 0 and res["next"][0] == 0 and res["sum"][0] == 0 and res["k_h"][0] == 0
    assert res["edge_in"][0] == 0
    for key, t in (("skip", "5"), ("repeat", "0"), ("nan", "nan"), ("inf", "inf")):
        status, msgs = res[key]
        assert status == 3, (key, res[key])
        assert f"fmi2DoStep from t = {t} s, the {name} is at t = 0.0001 s" in msgs, (key, msgs)
    assert res["edge_out"][0] == 3
    assert any(m.startswith("fmi2DoStep from t = 0.1001000003 s, the") for m in res["edge_out"][1])


@pytest.mark.parametrize("name", ["GearPair", "ServoMotor", "PowderBrake"])
@pytest.mark.parametrize("start", [math.nan, math.inf, -math.inf, 1e12, -2e9])
def test_a_start_time_that_is_not_finite_or_beyond_1e9_s_is_refused(fmus, name, start):
    """setupExperiment(startTime=NaN) returned fmi2OK. Non-finite start times are refused, and those
    beyond +-1e9 s, where a 1e-4 s step is no longer a sum of doubles exact to 0.1 % (eps(1e9 s) =
    1.2e-7 s); 1e9 s itself is accepted."""
    script = f"out['setup'] = fn['fmi2SetupExperiment'](c, 0, 0.0, float('{start}'), 0, 0.0)"
    res = run(fmus[name], script, "instantiated")
    assert res["setup"] == 3
    rule = "finite" if not math.isfinite(start) else "within +-1e+09 s"
    assert f"startTime must be {rule}, got {start!r}" in errors(res), errors(res)
    res = run(fmus[name], "out['setup'] = fn['fmi2SetupExperiment'](c, 0, 0.0, 1e9, 0, 0.0)", "instantiated")
    assert res["setup"] == 0


@pytest.mark.parametrize("name", ["GearPair", "ServoMotor", "PowderBrake"])
def test_an_fmu_state_carries_the_communication_time(fmus, name):
    """A state taken at t = 2e-4 s and restored after more steps continues from t = 2e-4 s (the
    communication point is part of the state in both builds)."""
    script = """
from ctypes import byref, c_void_p
fn["fmi2DoStep"](c, 0.0, 1e-4, 1); fn["fmi2DoStep"](c, 1e-4, 1e-4, 1)
st = c_void_p(); fn["fmi2GetFMUstate"](c, byref(st))
fn["fmi2DoStep"](c, 2e-4, 1e-4, 1)
out["restore"] = fn["fmi2SetFMUstate"](c, st)
out["from_later"] = fn["fmi2DoStep"](c, 3e-4, 1e-4, 1)
out["from_state"] = fn["fmi2DoStep"](c, 2e-4, 1e-4, 1)
"""
    res = run(fmus[name], script)
    assert (res["restore"], res["from_later"], res["from_state"]) == (0, 3, 0), res


_SAME_BAD_CALLS = """
REAL_P, INT_P, STR_P, OUT = SETTINGS
from ctypes import byref, c_uint, c_double, c_int, c_char_p, c_void_p
import pathlib
calls = {}
def call(key, name, *args):
    n = len(log)
    st = fn[name](c, *args)
    calls[key] = [st, log[n:]]
U = lambda k: (c_uint * 1)(k)
call("fixed Real", "fmi2SetReal", U(vr[REAL_P]), 1, (c_double * 1)(0.1))
call("fixed Integer", "fmi2SetInteger", U(vr[INT_P]), 1, (c_int * 1)(3))
if STR_P: call("fixed String", "fmi2SetString", U(vr[STR_P]), 1, (c_char_p * 1)(b"broken"))
call("getReal unknown", "fmi2GetReal", U(99999), 1, (c_double * 1)())
call("setReal output", "fmi2SetReal", U(vr[OUT]), 1, (c_double * 1)(1.0))
call("setReal on Integer", "fmi2SetReal", U(vr[INT_P]), 1, (c_double * 1)(1.0))
call("getInteger on Real", "fmi2GetInteger", U(vr[REAL_P]), 1, (c_int * 1)())
for t, k, buf in (("", 0, c_int()), ("Real", 2, c_double()), ("Real", 0, c_double()), ("Integer", 0, c_int()),
                  ("Boolean", 3, c_int()), ("Boolean", 1, c_int()), ("String", 1, c_char_p())):
    call(f"get{t}Status {k}", f"fmi2Get{t}Status", k, byref(buf))
    calls[f"get{t}Status {k}"].append(getattr(buf, "value", None))
s = c_void_p()
call("deserialize garbage", "fmi2DeSerializeFMUstate", b"garbage bytes here", 18, byref(s))
call("doStep h=0", "fmi2DoStep", 0.0, 0.0, 1)
call("doStep t=5", "fmi2DoStep", 5.0, 1e-4, 1)
call("doStep ok", "fmi2DoStep", 0.0, 1e-4, 1)
t_reached = c_double()
call("getRealStatus after step", "fmi2GetRealStatus", 2, byref(t_reached))
calls["getRealStatus after step"].append(t_reached.value)
n = len(log)
comp = fn["fmi2Instantiate"](b"g", 1, b"{00000000-0000-0000-0000-000000000000}",
                             pathlib.Path(f.unzipDirectory, "resources").as_uri().encode(), byref(f.callbacks), 0, 1)
calls["wrong GUID"] = [bool(comp), log[n:]]
out["calls"] = calls
"""

_NAMES = {"GearPair": ("mu", "accuracy_grade", "fault", "TE"), "ServoMotor": ("speed_rpm", "pole_pairs", None, "tau"),
          "PowderBrake": ("torque_Nm", "fluctuation_seed", None, "tau")}


def _masked(calls, fmu):
    """The logged (status, category, text) of each call, each build's GUID and its state format's
    particulars (the header and size a serialized state must have) cut from the texts."""
    import re

    out = {}
    for key, (status, msgs, *value) in calls.items():
        texts = []
        for s, cat, m in msgs:
            m = re.sub(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}", "<guid>", m)
            if m.startswith("deSerializeFMUstate refused: not a serialized state of this "):
                m = m.split(" (", 1)[0]
            texts.append((s, cat, m))
        out[key] = (status, texts, value)
    return out


@pytest.mark.parametrize("name", ["GearPair", "ServoMotor", "PowderBrake"])
def test_the_same_bad_calls_log_the_same_messages_in_both_builds(fmu_paths, native_fmu_paths, name):
    """Fixed parameters set after initialisation (Real, Integer, String), unknown and mistyped value
    references, writes to an output, every fmi2Get*Status kind, a garbage serialized state, a step of
    size 0, a step from the wrong time, a wrong GUID: both builds return the same status and log the
    same texts under the same categories (logStatusError for every refusal; fmi2Discard under
    logStatusDiscard for a status kind that is not available, as FMI 2.0 answers it), the GUIDs and the
    serialized state's format (JSON or binary) aside. They differed: "got 3.0" / "got 3", "got broken" /
    "got 'broken'", fmi2GetStatus logged as an error with fmi2Discard, "a Integer parameter", and the
    pythonfmu build logged some refusals under logAll."""
    script = "SETTINGS = " + repr(_NAMES[name]) + "\n" + _SAME_BAD_CALLS
    py = _masked(run(fmu_paths[name], script)["calls"], name)
    nat = _masked(run(native_fmu_paths[name], script)["calls"], name)
    assert set(py) == set(nat)
    differ = {k: (py[k], nat[k]) for k in py if py[k] != nat[k]}
    assert not differ, differ
    assert py["getRealStatus after step"][0] == 0 and py["getRealStatus 0"][0] == 2
    for key, (status, texts, _v) in py.items():
        if key == "wrong GUID" or status in (0, 1):
            continue
        assert texts and all(cat == {2: "logStatusDiscard", 3: "logStatusError"}[s] for s, cat, _m in texts), key


def test_gear_rig_answers_status_inquiries_as_its_components(fmu_paths, native_fmu_paths):
    """GearRig.fmu: fmi2Discard under logStatusDiscard, in the components' words, for a status kind
    that is not available (it returned fmi2Error, 'not supported'); fmi2LastSuccessfulTime after a
    step is the rig's time, fmi2Terminated false."""
    script = """
from ctypes import byref, c_int, c_double
log.clear()
st, i = fn["fmi2GetStatus"](c, 0, byref(c_int())), c_int()
out["status"] = [st, log[:]]
fn["fmi2DoStep"](c, 0.0, 1e-4, 1)
t = c_double()
out["last"] = [fn["fmi2GetRealStatus"](c, 2, byref(t)), t.value]
out["terminated"] = [fn["fmi2GetBooleanStatus"](c, 3, byref(i)), i.value]
"""
    for paths in (fmu_paths, native_fmu_paths):
        rig = Path(paths["GearPair"]).with_name("GearRig.fmu")
        res = run(rig, script)
        assert res["status"][0] == 2
        assert res["status"][1][0][:2] == [2, "logStatusDiscard"]
        assert res["status"][1][0][2] == ("fmi2GetStatus: status kind fmi2DoStepStatus (0) is not available (doStep "
                                          "runs synchronously: canRunAsynchronuously=false)")
        assert res["last"] == [0, pytest.approx(1e-4, rel=1e-12)] and res["terminated"] == [0, 0]
