"""Hostile-host cases of the FMUs' Python plumbing (found by trying to break GearPair.fmu). The host
cases run against both builds (``fmus``: pythonfmu, native; the native one packs the binaries of the
imported gearte_native, its ASan/UBSan copy under ``fmu_src/gearte_native/sanitize_check.sh``)."""

import pytest


def _is_native(fmu) -> bool:
    from cosim.fmus import fmu_kind

    return fmu_kind(fmu) == "native"


@pytest.fixture(scope="module", params=["pythonfmu", "native"])
def fmus(request):
    """{name: path} of one build's FMU set."""
    return request.getfixturevalue("fmu_paths" if request.param == "pythonfmu" else "native_fmu_paths")

from gearte_fmi import state


def test_deeply_nested_serialized_state_is_refused_as_corrupt_not_a_traceback():
    # 100000 nested lists: json.loads raised RecursionError, which the slave logged as a traceback
    data = state.MAGIC + b"[" * 100_000 + b"]" * 100_000
    with pytest.raises(ValueError, match="nested too deeply"):
        state.from_bytes(data)


def test_a_state_over_the_depth_limit_is_refused_on_both_sides():
    deep = 0
    for _ in range(state._MAX_DEPTH + 2):
        deep = [deep]
    with pytest.raises(ValueError, match="nested too deeply"):
        state.to_bytes({"x": deep})
    import json

    with pytest.raises(ValueError, match="nested too deeply"):
        state.from_bytes(state.MAGIC + json.dumps({"x": deep}).encode())


# --------------------------------------------------------------------------- the host's dangling pointers
_DANGLING = r"""
import ctypes, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="d")
f.instantiate(loggingOn=False)
comp = f.component
fn = f._functions
fn["fmi2FreeInstance"](comp)
fn["fmi2FreeInstance"](comp)                      # twice: a double free in upstream pythonfmu
step = fn["fmi2DoStep"](comp, ctypes.c_double(0.0), ctypes.c_double(1e-4), 1)   # use after free
vr, out = (ctypes.c_uint * 1)(0), (ctypes.c_double * 1)()
get = fn["fmi2GetReal"](comp, vr, 1, out)
term = fn["fmi2Terminate"](comp)
fn["fmi2FreeInstance"](ctypes.c_void_p(12345))    # a pointer that never was an instance
g = FMU2Slave(guid=md.guid, unzipDirectory=f.unzipDirectory, modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="e")
g.instantiate(loggingOn=False)                    # the library still works
g.setupExperiment(startTime=0.0); g.enterInitializationMode(); g.exitInitializationMode()
ok = g._functions["fmi2DoStep"](g.component, ctypes.c_double(0.0), ctypes.c_double(1e-4), 1)
g.terminate(); g.freeInstance()
print("STATUSES", step, get, term, ok, flush=True)
"""


@pytest.mark.parametrize("name", ["GearPair", "ServoMotor"])
def test_freed_instances_are_refused_never_a_crash(fmus, name):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _DANGLING, str(fmus[name])], capture_output=True,
                       text=True, timeout=120, env={**__import__("os").environ, "GEARTE_FMI_STDERR": "0"})
    assert r.returncode == 0, r.stderr[-2000:]
    assert "STATUSES 3 3 3 0" in r.stdout, r.stdout + r.stderr[-2000:]


_LOOP = r"""
import sys, threading
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]; md = read_model_description(fmu); d = extract(fmu)
VR = {v.name: v.valueReference for v in md.modelVariables}
def rss_mb():
    return int(open("/proc/self/statm").read().split()[1]) * 4096 / 2**20
def mk(name):
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="GearPair", instanceName=name)
    f.instantiate(loggingOn=False)
    return f
at = {}
for i in range(300):
    mk(f"l{i}").freeInstance()
    if i in (99, 299):
        at[i] = rss_mb()
print("GROWTH_MB", at[299] - at[99], flush=True)
res, errs = {}, []
def work(k):
    try:
        f = mk(f"t{k}")
        f.setupExperiment(startTime=0.0); f.enterInitializationMode()
        f.setInteger([VR["points_per_mesh"]], [20]); f.exitInitializationMode()
        for i in range(200):
            f.doStep(currentCommunicationPoint=i * 1e-4, communicationStepSize=1e-4)
        res[k] = f.getReal([VR["TE"], VR["theta_in"]]); f.terminate(); f.freeInstance()
    except Exception as e:
        errs.append(repr(e))
ts = [threading.Thread(target=work, args=(k,)) for k in range(3)]
[t.start() for t in ts]; [t.join() for t in ts]
print("THREADS", len(res), len({tuple(v) for v in res.values()}), errs, flush=True)
"""


def test_instantiate_free_loop_does_not_grow_and_threads_are_independent(fmus):
    """300 instantiate/free in one process: resident memory flat after the first 100 (measured: +0.6 MB
    from 100 to 1000); three instances stepping in three threads give the same trajectory."""
    import os
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _LOOP, str(fmus["GearPair"])], capture_output=True,
                       text=True, timeout=300, env={**os.environ, "GEARTE_FMI_STDERR": "0"})
    assert r.returncode == 0, r.stderr[-2000:]
    growth = float(r.stdout.split("GROWTH_MB")[1].split()[0])
    # (under sanitize_check.sh ASan's malloc runs the process, whose quarantine holds freed memory
    # back: resident memory says nothing there, and ASan itself reports a bad free)
    if not os.environ.get("GEARTE_SANITIZED_NATIVE"):
        assert growth < 3.0, r.stdout
    assert "THREADS 3 1 []" in r.stdout, r.stdout + r.stderr[-2000:]


_NULLS = r"""
import ctypes, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]; md = read_model_description(fmu)
VR = {v.name: v.valueReference for v in md.modelVariables}
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier="GearPair", instanceName="n")
f.instantiate(loggingOn=False)   # fmpy's default logger prints the messages to stdout
fn, c = f._functions, f.component
vr, d = (ctypes.c_uint * 1)(VR["tau_in"]), (ctypes.c_double * 1)(1.0)
out = [fn["fmi2SetReal"](c, vr, 1, None), fn["fmi2GetReal"](c, vr, 1, None), fn["fmi2SetReal"](c, None, 1, d),
       fn["fmi2GetInteger"](c, vr, 1, None), fn["fmi2SetBoolean"](c, vr, 1, None),
       fn["fmi2SetString"](c, (ctypes.c_uint * 1)(VR["fault"]), 1, None),
       fn["fmi2SetString"](c, (ctypes.c_uint * 1)(VR["fault"]), 1, (ctypes.c_char_p * 1)(None)),
       fn["fmi2GetReal"](c, None, 0, None)]
print("STATUSES", *out, flush=True)
"""


def test_null_value_arrays_are_errors_not_a_segfault(fmus):
    """fmi2SetReal(c, vr, 1, NULL) and friends segfaulted the host; a NULL string was taken as ""."""
    import os
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _NULLS, str(fmus["GearPair"])], capture_output=True,
                       text=True, timeout=120, env={**os.environ, "GEARTE_FMI_STDERR": "0"})
    assert r.returncode == 0, r.stderr[-2000:]
    assert "STATUSES 3 3 3 3 3 3 3 0" in r.stdout, r.stdout
    if _is_native(fmus["GearPair"]):   # each build's own wording
        assert "setReal: argument value must not be NULL when nvr = 1" in r.stdout
        assert "setString: the value of fault must be a text, got NULL" in r.stdout
    else:
        assert "fmi2SetReal: value is NULL with nvr = 1" in r.stdout
        assert "is NULL (FMI 2.0: a string" in r.stdout


_FREED_STATE = r"""
import ctypes, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]; md = read_model_description(fmu)
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier="GearPair", instanceName="s")
f.instantiate(loggingOn=False)
f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
fn, c = f._functions, f.component
state = ctypes.c_void_p()
got = fn["fmi2GetFMUstate"](c, ctypes.byref(state))
addr = state.value
freed = fn["fmi2FreeFMUstate"](c, ctypes.byref(state))
again = fn["fmi2FreeFMUstate"](c, ctypes.byref(ctypes.c_void_p(addr)))            # freed twice
use = fn["fmi2SetFMUstate"](c, ctypes.c_void_p(addr))                               # used after free
size = ctypes.c_size_t()
sz = fn["fmi2SerializedFMUstateSize"](c, ctypes.c_void_p(addr), ctypes.byref(size))
reuse = fn["fmi2GetFMUstate"](c, ctypes.byref(ctypes.c_void_p(addr)))              # passed in for reuse
ok = fn["fmi2DoStep"](c, ctypes.c_double(0.0), ctypes.c_double(1e-4), 1)
f.terminate(); f.freeInstance()
print("STATUSES", got, freed, again, use, sz, reuse, ok, flush=True)
"""


def test_freed_fmu_states_are_refused_never_a_crash(fmus):
    """An FMU state freed twice, restored, sized or passed in for reuse after fmi2FreeFMUstate is
    refused with fmi2Error (the native build read the freed memory: a use after free under ASan; the
    pythonfmu build's export library released the freed Python object again: the host crashed, exit
    -6); the instance steps on."""
    import os
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _FREED_STATE, str(fmus["GearPair"])], capture_output=True,
                       text=True, timeout=120, env={**os.environ, "GEARTE_FMI_STDERR": "0"})
    assert r.returncode == 0, r.stderr[-2000:]
    assert "STATUSES 0 0 3 3 3 3 0" in r.stdout, r.stdout + r.stderr[-2000:]


# --------------------------------------------------------------------------- NULL arrays, every FMU
_EVERY_NULL = r"""
from ctypes import byref, c_uint, c_double, c_int, c_char_p, c_size_t, c_void_p
one = (c_uint * 1)(0)
calls = {}
def call(name, *args):
    n = len(log)
    calls[name] = [fn[name.split(" ")[0]](c, *args), log[n:]]
for t, buf in (("Real", (c_double * 1)()), ("Integer", (c_int * 1)()), ("Boolean", (c_int * 1)()),
               ("String", (c_char_p * 1)())):
    for io in ("Get", "Set"):
        call(f"fmi2{io}{t} vr", None, 1, buf)
        call(f"fmi2{io}{t} value", one, 1, None)
call("fmi2GetDirectionalDerivative", None, 1, None, 1, None, None)
call("fmi2SetRealInputDerivatives", None, 1, None, None)
call("fmi2GetRealOutputDerivatives", None, 1, None, None)
for t in ("", "Real", "Integer", "Boolean", "String"):
    call(f"fmi2Get{t}Status", 0, None)
call("fmi2GetFMUstate", None)
call("fmi2DeSerializeFMUstate", None, 16, None)
call("fmi2SerializedFMUstateSize", None, None)
call("fmi2SetDebugLogging", 1, 2, None)
out["calls"] = calls
out["step"] = fn["fmi2DoStep"](c, 0.0, 1e-4, 1)
"""


@pytest.mark.parametrize("name", ["GearPair", "ServoMotor", "PowderBrake", "GearRig"])
def test_every_array_argument_null_is_refused_and_logged(fmus, name):
    """Every FMI function taking an array or an out-pointer, called with NULL and nvr = 1 after
    exitInitializationMode, returns fmi2Error (or fmi2Discard) and logs a message under that status, never reads the NULL (GearRig's fmi2GetReal and
    fmi2GetInteger did: the host died with SIGSEGV); the instance steps on afterwards."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    host = Path(__file__).with_name("fmi_raw_host.py")
    fmu = Path(fmus["GearPair"]).with_name(f"{name}.fmu")   # (fmus["GearRig"] is GearRig.ssp)
    r = subprocess.run([sys.executable, str(host), str(fmu), _EVERY_NULL], capture_output=True,
                       text=True, timeout=300, env={**os.environ, "GEARTE_FMI_STDERR": "0"})
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout.split("RESULT ", 1)[1])
    for call, (status, msgs) in res["calls"].items():
        assert status in (2, 3), (call, status, msgs)
        assert msgs and msgs[0][0] == status, (call, status, msgs)   # logged under the status returned
    assert res["step"] == 0, r.stdout[-2000:]
