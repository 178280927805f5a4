"""Child process of tests/test_fmu_fmi_cases.py: FMI misuse cases against GearPair.fmu through fmpy.

    python tests/fmi_child.py FMU CASE [CASE ...]

Each case is one hostile call sequence (statuses and inputs, FMU state, misuse of the FMI state
machine, step sizes, parameters; listed in tests/test_fmu_fmi_cases.py) and prints ``=== CASE name``,
the FMU's log lines, then ``RESULT {json}``; after the last case ``SURVIVED``. Run in a child process
so that a crash of the host fails the test instead of killing pytest. Statuses are FMI status codes
(0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal).
"""

import ctypes
import json
import math
import os
import pickle
import shutil
import struct
import sys
import tempfile

import numpy as np
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

FMU = sys.argv[1]
md = read_model_description(FMU)
VR = {v.name: v.valueReference for v in md.modelVariables}
TYPE = {v.name: v.type for v in md.modelVariables}
UNZIP = extract(FMU)
TAU = {"tau_in": 10.0, "tau_load": 10.0 * 48 / 19}
PPM = 20   # points_per_mesh: fast initialisation
OUT = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
#: the native build (C, gearte_native) serializes its FMU state in a binary layout of its own; the
#: pythonfmu build in JSON (gearte_fmi.state): the state cases craft each in its own format
NATIVE = (md.generationTool or "").lower().startswith("gearte native")
CASES = {}


def case(fn):
    CASES[fn.__name__] = fn
    return fn


def logger(*args):   # fmpy's logger signature: (component_environment, instance, status, category, msg)
    print("LOG", " ".join(a.decode() if isinstance(a, bytes) else str(a) for a in args[-3:]), flush=True)


def mk(name="g", unzip=None, guid=None):
    f = FMU2Slave(guid=guid or md.guid, unzipDirectory=unzip or UNZIP, modelIdentifier="GearPair",
                  instanceName=name)
    f.instantiate(loggingOn=True)
    return f


def st(fn, *args):
    """Status of an fmpy call: 0, or the status of the FMICallException it raised."""
    try:
        fn(*args)
        return 0
    except FMICallException as e:
        return e.status


def setp(f, **kw):
    for k, v in kw.items():
        {"Real": lambda: f.setReal([VR[k]], [float(v)]), "Integer": lambda: f.setInteger([VR[k]], [int(v)]),
         "Enumeration": lambda: f.setInteger([VR[k]], [int(v)]), "String": lambda: f.setString([VR[k]], [v]),
         "Boolean": lambda: f.setBoolean([VR[k]], [bool(v)])}[TYPE[k]]()


def init(f, **kw):
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    setp(f, **{"points_per_mesh": PPM, **TAU, **kw})
    return st(f.exitInitializationMode)


def dostep(f, t, h):
    return f._functions["fmi2DoStep"](f.component, ctypes.c_double(t), ctypes.c_double(h), ctypes.c_int(1))


def steps(f, n, t0=0.0, h=1e-4):
    return [dostep(f, t0 + i * h, h) for i in range(n)]


def getr(f, *names):
    return f.getReal([VR[n] for n in names])


def emit(**kw):
    print("RESULT " + json.dumps(kw), flush=True)


# ---------------------------------------------------------------------------- statuses, inputs, state
@case
def bad_fault_status():
    f = mk()
    exit_st = init(f, fault="crack:150")
    sts = steps(f, 3)
    reset = st(f.reset)
    again = init(f, fault="healthy")
    ok = steps(f, 3)
    te = getr(f, "TE")[0]
    f.terminate(); f.freeInstance()
    emit(exit=exit_st, steps=sts, reset=reset, again=again, ok=ok, te=te)


@case
def bad_fault_tooth():
    """Fault texts with a malformed tooth or level (each on a fresh instance): exitInitializationMode's
    status and the first doStep's."""
    out = {}
    for text in ("crack:50@", "crack:50@x", "crack:50@-1", "crack:50@1.5", "crack:50@19", "crack:@2", "crack::50"):
        f = mk()
        out[text] = [init(f, fault=text), dostep(f, 0.0, 1e-4)]
        f.terminate(); f.freeInstance()
    emit(statuses=out)


@case
def nan_inputs_midrun():
    f = mk(); init(f)
    before = steps(f, 50)
    out = []
    t = 50e-4
    for bad in (math.nan, math.inf, -math.inf):
        s = st(f.setReal, [VR["tau_in"]], [bad])
        kept = getr(f, "tau_in")[0]
        nxt = dostep(f, t, 1e-4)
        f.setReal([VR["tau_in"]], [10.0])
        fin = dostep(f, t, 1e-4); t += 1e-4
        out.append({"set": s, "kept": kept, "next": nxt, "finite_again": fin})
    load = st(f.setReal, [VR["tau_load"]], [math.nan])
    load_step = dostep(f, t, 1e-4)
    f.setReal([VR["tau_load"]], [TAU["tau_load"]])
    rec = steps(f, 50, t)
    finite = bool(np.isfinite(getr(f, *OUT)).all())
    f.terminate(); f.freeInstance()
    emit(before=before, bad=out, load=load, load_step=load_step, recovered=rec, finite=finite)


@case
def huge_inputs_midrun():
    f = mk(); init(f)
    steps(f, 20)
    f.setReal([VR["tau_in"]], [1e300])
    div = dostep(f, 20e-4, 1e-4)
    f.setReal([VR["tau_in"]], [10.0])
    still = steps(f, 3, 21e-4)
    reset = st(f.reset)
    again = init(f)
    ok = steps(f, 20)
    te = getr(f, "TE")[0]
    f.terminate(); f.freeInstance()
    emit(diverged=div, still=still, reset=reset, again=again, ok=ok, te=te)


@case
def housing_modes_refusals():
    """Mode sets refused at exitInitializationMode, each in one log line of bounded length: a seat far
    softer than its bearing, a 4.5 MB text, numbers Python's float() takes but the grammar does not,
    and a bad text with housing = 0."""
    absurd = "f=10 zeta=0.001 m=0.001 seats=0,100,0,0 sensor=100"
    huge = "; ".join(["f=1000 zeta=0.02 m=1 seats=0,1,0,0 sensor=1"] * 100000)
    out = {}
    for name, kw in {"absurd": {"housing": 1, "housing_modes": absurd},
                     "absurd_one_way": {"housing": 2, "housing_modes": absurd},
                     "huge": {"housing": 1, "housing_modes": huge},
                     "huge_number": {"housing": 1, "housing_modes": "f=" + "9" * 100000},
                     "underscore": {"housing": 1, "housing_modes": "f=1_600 zeta=0.02 m=1 seats=0,1,0,0 sensor=1"},
                     "full_width": {"housing": 1, "housing_modes": "f=\uff11\uff16\uff10\uff10 zeta=0.02 m=1 "
                                                                   "seats=0,1,0,0 sensor=1"},
                     "off_but_bad": {"housing": 0, "housing_modes": "f=1500 zeta=0.9 m=1 seats=0,1,0,0 sensor=1"},
                     "soft_but_valid": {"housing": 1, "housing_modes": "f=1000 zeta=0.02 m=1 seats=0,20,0,0 sensor=1"},
                     }.items():
        print(f"--- {name}", flush=True)
        f = mk()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        set_st = [st(lambda k=k, v=v: setp(f, **{k: v})) for k, v in {"points_per_mesh": PPM, **TAU, **kw}.items()]
        exit_st = st(f.exitInitializationMode)
        sts = steps(f, 2)
        f.terminate(); f.freeInstance()
        out[name] = {"exit": exit_st, "steps": sts, "set": max(set_st)}
    emit(results=out)


@case
def stiff_modes():
    """1 g masses on 1e7 N.s/m bearings (the declared ends): equal masses give degenerate real modes at
    -1e10 1/s, which cannot be projected (refused at exitInitializationMode by both builds: the native
    build refuses every stiff set); a 2 g gear separates them (the pythonfmu build runs it)."""
    out = {}
    for name, kw in {"equal_masses": {"m_p": 1e-3, "m_g": 1e-3, "c_bearing": 1e7},
                     "unequal_masses": {"m_p": 1e-3, "m_g": 2e-3, "c_bearing": 1e7}}.items():
        print(f"--- {name}", flush=True)
        f = mk()
        exit_st = init(f, **kw)
        sts = steps(f, 3)
        finite = bool(np.all(np.isfinite(getr(f, *OUT)))) if exit_st == 0 else None
        f.terminate(); f.freeInstance()
        out[name] = {"exit": exit_st, "steps": sts, "finite": finite}
    emit(results=out)


@case
def step_sizes():
    f = mk(); init(f)
    steps(f, 10)
    t = 10e-4
    bad = {}
    for h in (0.0, -1e-4, math.nan, math.inf, 1e300, 20.0):
        y0 = getr(f, "TE", "theta_in", "omega_in")
        s = dostep(f, t, h)
        bad[repr(h)] = {"status": s, "unchanged": getr(f, "TE", "theta_in", "omega_in") == y0}
    good = {}
    for h in (1.0, 1e-9, 3.7e-5):
        th0 = getr(f, "theta_in")[0]
        s = dostep(f, t, h)
        th1, om = getr(f, "theta_in", "omega_in")
        t += h
        good[repr(h)] = {"status": s, "dtheta": th1 - th0, "omega": om}
    f.terminate(); f.freeInstance()
    emit(bad=bad, good=good)


def _run(f, n, t0=0.0):
    sts = steps(f, n, t0)
    return sts, getr(f, "TE", "ay_p", "theta_in", "omega_in")


@case
def reset_rerun():
    f = mk(); init(f, fault="crack:50")
    s1, a = _run(f, 300)
    reset = st(f.reset)
    fault_after = f.getString([VR["fault"]])[0].decode()
    init(f, fault="crack:50")
    s2, b = _run(f, 300)
    f.reset(); init(f)
    s3, c = _run(f, 300)
    f.terminate(); f.freeInstance()
    emit(statuses=sorted(set(s1 + s2 + s3)), reset=reset, fault_after_reset=fault_after, identical=a == b,
         healthy_differs=c != a)


@case
def state_roundtrip():
    f = mk(); init(f, fault="crack:50")
    steps(f, 100)
    s = f.getFMUstate()
    _, a = _run(f, 200, 0.01)
    f.setFMUstate(s)
    _, b = _run(f, 200, 0.01)
    ser = f.serializeFMUstate(s)
    s2 = f.deSerializeFMUstate(ser)
    f.setFMUstate(s2)
    _, c = _run(f, 200, 0.01)
    f.setFMUstate(s)
    f.setReal([VR["tau_in"]], [1e300])
    div = dostep(f, 0.01, 1e-4)
    f.setReal([VR["tau_in"]], [10.0])
    f.setFMUstate(s)
    s3, d = _run(f, 200, 0.01)
    head = bytes(ser[:32])
    f.freeFMUstate(s); f.freeFMUstate(s2); f.terminate(); f.freeInstance()
    emit(get_set=a == b, serialize=a == c, diverged=div, restored=sorted(set(s3)), after_divergence=d == a,
         head=head.decode("latin-1"), size=len(ser))


@case
def failure_reason_in_state():
    """A step that fails (a 1e300 N.m torque), then two refused doSteps; a reset instance steps again.
    (The state after such a failure cannot be restored anywhere: its slots are out of bounds.)"""
    f = mk("first"); init(f)
    steps(f, 20)
    f.setReal([VR["tau_in"]], [1e300])
    div = dostep(f, 20e-4, 1e-4)
    f.setReal([VR["tau_in"]], [10.0])
    print("MARK refused", flush=True)
    still = [dostep(f, 21e-4, 1e-4), dostep(f, 21e-4, 1e-4)]
    print("MARK reset", flush=True)
    reset = st(f.reset)
    again = init(f)
    ok = steps(f, 5)
    f.terminate(); f.freeInstance()
    emit(diverged=div, still=still, reset=reset, again=again, ok=ok)


@case
def state_across_reset():
    f = mk(); init(f, fault="crack:50")
    steps(f, 100)
    s = f.getFMUstate()
    _, ref = _run(f, 50, 0.01)
    reset = st(f.reset)
    set_st = st(f.setFMUstate, s)
    sts, y = _run(f, 50, 0.01)
    f.freeFMUstate(s); f.freeInstance()
    emit(reset=reset, set=set_st, statuses=sorted(set(sts)), identical=y == ref)


@case
def state_before_init():
    f = mk(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
    s = f.getFMUstate()
    setp(f, points_per_mesh=PPM, **TAU)
    f.exitInitializationMode()
    steps(f, 100)
    set_st = st(f.setFMUstate, s)
    step_in_init = dostep(f, 0.0, 1e-4)
    setp(f, points_per_mesh=PPM)
    exit_again = st(f.exitInitializationMode)
    ok = dostep(f, 0.0, 1e-4)
    te = getr(f, "TE")[0]
    f.freeFMUstate(s); f.freeInstance()
    emit(set=set_st, step_in_init=step_in_init, exit_again=exit_again, ok=ok, te=te)


@case
def state_cross_instance():
    a = mk("A"); init(a, fault="healthy"); steps(a, 100)
    sa = a.getFMUstate()
    ser = a.serializeFMUstate(sa)
    b = mk("B"); init(b, fault="broken"); steps(b, 10)
    sb = b.deSerializeFMUstate(ser)
    set_st = st(b.setFMUstate, sb)
    fault_b = b.getString([VR["fault"]])[0].decode()
    _, yb = _run(b, 100, 0.01)
    _, ya = _run(a, 100, 0.01)
    head, body = bytes(ser).split(b"\n", 1)
    if NATIVE:   # binary: the simulator state's length slot made 3 too small; the header of another FMU
        bad_bytes = bytearray(ser)
        off = _native_sim_offset(ser)
        bad_bytes[off:off + 8] = struct.pack("<d", struct.unpack("<d", bad_bytes[off:off + 8])[0] - 3)
        other_bytes = bytes(ser).replace(b" GearPair ", b" ServoMo ", 1)
    else:        # JSON: the model part of a valid state made the wrong length; the "fmu" key of another
        obj = json.loads(body)
        obj["model"] = obj["model"][:-3]
        bad_bytes = head + b"\n" + json.dumps(obj).encode()
        obj2 = json.loads(body); obj2["fmu"] = "ServoMotor:0000"
        other_bytes = head + b"\n" + json.dumps(obj2).encode()
    y0 = getr(b, *OUT)
    bad, bad_set = _deserialize_and_set(b, bytes(bad_bytes))
    unchanged = getr(b, *OUT) == y0
    after = steps(b, 3, 0.02)
    other, other_set = _deserialize_and_set(b, bytes(other_bytes))
    for s, f in ((sa, a), (sb, b), (bad, b), (other, b)):
        if s is not None:
            f.freeFMUstate(s)
    a.freeInstance(); b.freeInstance()
    emit(set=set_st, fault_b=fault_b, same_trajectory=ya == yb, bad_set=bad_set, unchanged=unchanged,
         after=after, other_set=other_set)


@case
def two_instances():
    a = mk("A"); b = mk("B")
    init(a, fault="healthy"); init(b, fault="broken")
    ta, tb = [], []
    for i in range(500):
        dostep(a, i * 1e-4, 1e-4); dostep(b, i * 1e-4, 1e-4)
        ta.append(getr(a, "TE")[0]); tb.append(getr(b, "TE")[0])
    c = mk("C"); init(c, fault="broken")
    tc = []
    for i in range(500):
        dostep(c, i * 1e-4, 1e-4)
        tc.append(getr(c, "TE")[0])
    emit(max_diff=float(np.max(np.abs(np.array(ta) - tb))), solo_equals_b=tc == tb)


@case
def fixed_param_after_init():
    f = mk(); init(f); steps(f, 5)
    fault = st(f.setString, [VR["fault"]], ["broken"])
    mu = st(f.setReal, [VR["mu"]], [0.5])
    values = [getr(f, "mu")[0], f.getString([VR["fault"]])[0].decode()]
    bad_vr = st(f.getReal, [9999])
    out = st(f.setReal, [VR["TE"]], [1.0])
    ok = steps(f, 2, 5e-4)
    emit(fault=fault, mu=mu, values=values, bad_vr=bad_vr, set_output=out, ok=ok)


@case
def deserialize_garbage():
    f = mk(); init(f)
    try:
        f.deSerializeFMUstate(b"\x00garbage-not-a-pickle"); s = 0
    except FMICallException as e:
        s = e.status
    emit(status=s, step=dostep(f, 0.0, 1e-4))


@case
def deserialize_malicious():
    marker = os.path.join(tempfile.mkdtemp(), "executed")

    class Evil:
        def __reduce__(self):
            return (os.system, ("touch " + marker,))

    f = mk(); init(f)
    status = []
    for payload in (pickle.dumps(Evil()), b"GEARTE-FMUSTATE/1\n" + pickle.dumps(Evil())):
        try:
            f.deSerializeFMUstate(payload); status.append(0)
        except FMICallException as e:
            status.append(e.status)
    emit(status=status, executed=os.path.exists(marker), step=dostep(f, 0.0, 1e-4))


def _deserialize_and_set(f, data):
    """(the deserialized state or None, the status of deSerializeFMUstate if it refused, else of
    setFMUstate)"""
    try:
        s = f.deSerializeFMUstate(data)
    except FMICallException as e:
        return None, e.status
    return s, st(f.setFMUstate, s)


def _native_sim_offset(ser):
    """Byte offset of the simulator state's length slot in a native serialized state: after the header
    line, the phase and flags (16 bytes), the values, refused flags and refused values of every
    variable, and the String slots (1024 bytes each); then the length and the simulator's slots
    (GearPairSimulator.get_state's layout: x_p, ..., theta_p at 5, ..., omega_p at 11)."""
    n_var = len(md.modelVariables)
    n_str = sum(v.type == "String" for v in md.modelVariables)
    return bytes(ser).index(b"\n") + 1 + 16 + 8 * n_var + n_var + 8 * n_var + 1024 * n_str


def _crafted_states_native(ser):
    """name -> serialized bytes: the native state ``ser`` (table2 crack:50, stepping) with one value
    corrupted, in its binary layout (the JSON cases' counterparts where the layout has them)."""
    ser = bytes(ser)
    n_var = len(md.modelVariables)
    head = ser.index(b"\n") + 1
    values, flags = head + 16, head + 16 + 8 * n_var
    strings = head + 16 + 8 * n_var + n_var + 8 * n_var
    sim = _native_sim_offset(ser)
    string_names = [v.name for v in md.modelVariables if v.type == "String"]
    out = {}

    def put(name, at, data):
        out[name] = ser[:at] + data + ser[at + len(data):]

    def d(x):
        return struct.pack("<d", x)

    for name, j, v in (("theta NaN", 5, math.nan), ("theta inf", 5, math.inf), ("theta 1e300", 5, 1e300),
                       ("omega beyond the model range", 11, 2e4), ("omega NaN", 11, math.nan),
                       ("x_p 1e3 m", 0, 1e3), ("x_p 1e18 m", 0, 1e18)):
        put(name, sim + 8 * (1 + j), d(v))
    for name, v in (("length 1e9", 1e9), ("length -1", -1.0), ("length 2.5", 2.5), ("length NaN", math.nan),
                    ("length 0 while stepping", 0.0)):
        put(name, sim, d(v))
    vr = VR["mu"]
    put("parameter mu NaN", values + 8 * vr, d(math.nan))
    put("parameter mu 5 (range [0, 0.99])", values + 8 * vr, d(5.0))
    put("parameter points_per_mesh 1.5", values + 8 * VR["points_per_mesh"], d(1.5))
    put("parameter points_per_mesh 2**40", values + 8 * VR["points_per_mesh"], d(2.0 ** 40))
    put("input tau_in NaN", values + 8 * VR["tau_in"], d(math.nan))
    put("output NaN", values + 8 * VR["TE"], d(math.nan))
    put("refused flag on a parameter", flags + VR["mu"], b"\x01")
    put("refused flag 2", flags + VR["tau_in"], b"\x02")
    k = string_names.index("fault")
    put("fault crack:150", strings + 1024 * k, b"crack:150\x00")
    put("fault text without its end", strings + 1024 * k, b"x" * 1024)
    put("magic wrong", head, b"\x00\x00\x00\x00")
    put("phase unknown", head + 4, b"\x09\x00\x00\x00")
    out["header of another FMU"] = ser.replace(b" GearPair ", b" ServoMo ", 1)
    out["one byte more"] = ser + b"\x00"
    out["truncated"] = ser[:len(ser) // 2]
    out["header only"] = ser[:head]
    out["empty"] = b""
    return out


def _crafted_states(ser):
    """name -> serialized bytes: the state ``ser`` (table2 crack:50, stepping) with one value corrupted."""
    from gearte_physics.dynamics import ENERGY_NAMES, HEAD_NAMES
    head, body = bytes(ser).split(b"\n", 1)
    n = len(json.loads(body)["model"]) - len(HEAD_NAMES) - 15 - len(ENERGY_NAMES)   # table2: no stiff lags
    out = {}

    def craft(name, edit):
        obj = json.loads(body)
        edit(obj)
        out[name] = head + b"\n" + json.dumps(obj).encode()

    def model(j, v):
        return lambda o: o["model"].__setitem__(j, v)

    def value(name, v):
        return lambda o: o["values"].__setitem__(name, v)

    def key(name, v):
        return lambda o: o.__setitem__(name, v)

    for name, j, v in (("theta NaN", 5, math.nan), ("theta inf", 5, math.inf), ("theta 1e300", 5, 1e300),
                       ("omega beyond the model range", 11, 2e4), ("x_p 1e3 m", 0, 1e3),
                       ("segment base 1e300", n + 1, 1e300), ("segment base not whole revolutions", n + 1, 1.0),
                       ("segment -1", n, -1), ("segment huge int", n, 2 ** 70), ("segment 0.5", n, 0.5),
                       ("segment 1e300", n, 1e300), ("configuration 17", n + 5, 17),
                       ("configuration NaN", n + 5, math.nan), ("direction 0", n + 8, 0),
                       ("ring 1e18", n + 9, 1e18), ("lag_tau negative", n + 4, -1.0)):
        craft(name, model(j, v))
    craft("model too short", lambda o: o.__setitem__("model", o["model"][:-3]))
    craft("model too long", lambda o: o["model"].append(0.0))
    craft("model empty", key("model", []))
    craft("model nested", lambda o: o.__setitem__("model", [o["model"]]))
    craft("model text", key("model", "abc"))
    craft("model of bools", lambda o: o.__setitem__("model", [True] * len(o["model"])))
    craft("model null while stepping", key("model", None))
    craft("parameter mu NaN", value("mu", math.nan))
    craft("parameter mu 5 (range [0, 0.99])", value("mu", 5.0))
    craft("parameter fault a number", value("fault", 3))
    craft("parameter points_per_mesh 1.5", value("points_per_mesh", 1.5))
    craft("parameter points_per_mesh 2**40", value("points_per_mesh", 2 ** 40))
    craft("parameter E huge int", value("E", 10 ** 400))
    craft("input tau_in NaN", value("tau_in", math.nan))
    craft("input tau_in a list", value("tau_in", [1.0]))
    craft("parameter missing", lambda o: o["values"].pop("mu"))
    craft("output NaN", lambda o: o["y"].__setitem__(0, math.nan))
    craft("outputs too short", lambda o: o["y"].pop())
    craft("phase unknown", key("phase", "flying"))
    craft("stepping with an init error", key("init_error", "x"))
    craft("init error a number", key("init_error", 7))
    craft("refused input of another name", key("bad_inputs", {"nonexistent": 1.0}))
    craft("key missing", lambda o: o.pop("model"))
    craft("key extra", key("extra", 1))
    craft("version 2", key("version", 2))
    craft("fmu of another model", key("fmu", "GearPair:0000"))
    out["truncated"] = bytes(ser)[:len(ser) // 2]
    out["magic only"] = head + b"\n"
    out["JSON array"] = head + b"\n[1, 2]"
    out["not UTF-8"] = head + b"\n\xff\xfe"
    out["empty"] = b""
    return out


@case
def state_crafted():
    """Every crafted state is refused at deSerializeFMUstate or setFMUstate with fmi2Error, and the
    instance stays at the state it had: the outputs unchanged, the next steps those of the good state."""
    f = mk(); init(f, fault="crack:50")
    steps(f, 100)
    good = f.getFMUstate()
    ser = f.serializeFMUstate(good)
    y0 = getr(f, *OUT)
    _, ref = _run(f, 50, 0.01)
    f.setFMUstate(good)
    res = {}
    for name, data in (_crafted_states_native if NATIVE else _crafted_states)(ser).items():
        print(f"--- crafted {name}", flush=True)
        s = None
        try:
            s = f.deSerializeFMUstate(data)
            status = st(f.setFMUstate, s)
        except FMICallException as e:
            status = e.status
        if s is not None:
            f.freeFMUstate(s)
        res[name] = {"status": status, "unchanged": getr(f, *OUT) == y0}
    sts, y = _run(f, 50, 0.01)
    f.freeFMUstate(good); f.terminate(); f.freeInstance()
    emit(crafted=res, statuses=sorted(set(sts)), same_as_before=y == ref)


#: parameters whose declared end needs a companion value to be usable (the limit depends on another)
_COMPANION = {("bore_radius_p", "max"): {"module": 0.05}, ("bore_radius_g", "max"): {"module": 0.05},
              ("k_shaft_in", "max"): {"J_shaft_in": 1e-3}, ("k_shaft_out", "max"): {"J_shaft_out": 1e-3},
              ("k_shaft_in", "min"): {"J_shaft_in": 1e-3}, ("k_shaft_out", "min"): {"J_shaft_out": 1e-3}}
_SKIP = {"fault_severity", "fault_tooth", "preset_id", "fault_class"}   # chosen with the fault (other tests)


@case
def parameter_limits():
    """Every Real/Integer parameter at its declared min and max (both presets; a companion value
    where a limit depends on another parameter): exitInitializationMode and a doStep of 1e-3 s
    succeed with finite outputs. Just outside each end (beyond an "unset" value, e.g. 0 = from
    preset, that lies outside the range): refused with fmi2Error naming the parameter."""
    res = {}
    for v in md.modelVariables:
        if v.causality != "parameter" or v.type not in ("Real", "Integer") or v.name in _SKIP:
            continue
        lo, hi = float(v.min), float(v.max)
        start = float(v.start)
        unset = start if start in (lo, -1.0, 0.0) and v.name not in ("runout_p", "runout_g", "mu", "zeta_mesh",
                                                                      "accuracy_grade", "pinion_specimen",
                                                                      "gear_specimen", "housing", "mounting",
                                                                      "runout_phase_p", "runout_phase_g") else None
        for end, x in (("min", lo), ("max", hi)):
            if unset is not None and end == "min":   # declared min is the unset value: the range starts above
                continue
            for preset in ("table2", "rig"):
                f = mk()
                kw = {"preset": preset, v.name: x, **_COMPANION.get((v.name, end), {})}
                e = init(f, **kw)
                s = dostep(f, 0.0, 1e-3) if e == 0 else None
                y = getr(f, *OUT) if e == 0 else []
                f.freeInstance()
                res[f"{v.name} {end} {x:g} {preset}"] = [e, s, bool(np.isfinite(y).all()) if y else None]
        outside = [("above", hi + max(abs(hi) * 1e-3, 1.0 if v.type == "Integer" else 1e-12))]
        if unset is not None and lo > 0:
            outside.append(("below", lo * (1 - 1e-3) if v.type == "Real" else lo - 1))
        elif unset is None:
            outside.append(("below", lo - max(abs(lo) * 1e-3, 1.0 if v.type == "Integer" else 1e-12)))
        for side, x in outside:
            f = mk()
            e = init(f, **{v.name: x})
            f.freeInstance()
            res[f"{v.name} {side} {x:g}"] = [e]
    for name, x in (("E", 1.0), ("width_p", 1e-12), ("m_p", 1e-300), ("I_p", 1e-300), ("nu", 0.5),
                    ("omega_in_start", 1e4)):   # absurd values
        f = mk()
        res[f"{name} absurd {x:g}"] = [init(f, **{name: x})]
        f.freeInstance()
    emit(limits=res)


# ---------------------------------------------------------------------------- misuse
@case
def wrong_guid():
    try:
        mk("w", guid="{00000000-0000-0000-0000-000000000000}"); ok = True
    except Exception:
        ok = False
    emit(instantiated=ok)


@case
def model_exchange():
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
        fmi2CallbackFreeMemoryTYPE, fmi2ModelExchange
    from fmpy import calloc, free
    f = FMU2Slave(guid=md.guid, unzipDirectory=UNZIP, modelIdentifier="GearPair", instanceName="m")
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: print(
        "LOG", status, cat.decode() if cat else "", msg.decode(), flush=True))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    comp = f.fmi2Instantiate(b"m", fmi2ModelExchange, md.guid.encode(),
                             (Path(UNZIP) / "resources").as_uri().encode(), ctypes.byref(cb), 0, 1)
    emit(null=not comp)


@case
def misuse_values():
    f = mk(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); setp(f, points_per_mesh=PPM)
    f.exitInitializationMode()
    emit(get_real_999=st(f.getReal, [999]), set_output=st(f.setReal, [VR["TE"]], [1.0]),
         get_string_on_real=st(f.getString, [VR["TE"]]), get_integer_on_real=st(f.getInteger, [VR["TE"]]),
         ok=dostep(f, 0.0, 1e-4))


@case
def misuse_sequence():
    f = mk()
    before = dostep(f, 0.0, 1e-4)
    f.setupExperiment(startTime=0.0); f.enterInitializationMode()
    in_init = dostep(f, 0.0, 1e-4)
    enter_twice = st(f.enterInitializationMode)
    setp(f, points_per_mesh=PPM)
    f.exitInitializationMode()
    exit_twice = st(f.exitInitializationMode)
    setup_late = st(f.setupExperiment, False, 0.0, 0.0)
    ok = dostep(f, 0.0, 1e-4)
    emit(before=before, in_init=in_init, enter_twice=enter_twice, exit_twice=exit_twice, setup_late=setup_late,
         ok=ok)


@case
def unzip_dir_with_space_percent_non_ascii():
    d = os.path.join(tempfile.mkdtemp(), "dir with space %20 ü")
    shutil.copytree(str(UNZIP), d)
    f = mk("s", unzip=d)
    init(f)
    sts = steps(f, 10)
    te = getr(f, "TE")[0]
    where = f.getString([VR["physics_package"]])[0].decode()
    emit(statuses=sts, te=te, physics_package=where)


# ---------------------------------------------------------------------------- step sizes
@case
def fresh_step_sizes():
    out = {}
    for h in (0.02, 1.0, 1e-9, 3.7e-5, 5e-3):
        f = mk(f"h{h}"); init(f)
        steps(f, 10)
        s = dostep(f, 1e-3, h)
        s2 = dostep(f, 1e-3 + h, 1e-4)
        te, om = getr(f, "TE", "omega_in")
        out[repr(h)] = {"status": s, "next": s2, "te": te, "omega": om}
        f.terminate(); f.freeInstance()
    emit(results=out)


@case
def same_trajectory():
    """doStep(h) against 1e-4 s steps at the common communication points."""
    ref = mk("ref"); init(ref, fault="crack:50")
    te_ref, om_ref = [getr(ref, "TE")[0]], [getr(ref, "omega_in")[0]]
    for i in range(2000):
        dostep(ref, i * 1e-4, 1e-4)
        te_ref.append(getr(ref, "TE")[0]); om_ref.append(getr(ref, "omega_in")[0])
    te_ref = np.array(te_ref)
    out = {}
    for h, n in ((1e-3, 20), (5e-3, 4), (2.5e-4, 80), (3.7e-4, 54), (3.7e-5, 540), (0.2, 1)):
        f = mk(f"h{h}"); init(f, fault="crack:50")
        errs, sts = [], []
        for k in range(n):
            sts.append(dostep(f, k * h, h))
            t = (k + 1) * h
            i = t / 1e-4
            if abs(i - round(i)) < 1e-6:   # a common communication point
                errs.append(abs(getr(f, "TE")[0] - te_ref[int(round(i))]))
        out[repr(h)] = {"statuses": sorted(set(sts)), "points": len(errs),
                        "max_rel_err": float(max(errs) / np.abs(te_ref).max()) if errs else None}
        f.freeInstance()
    emit(results=out)


# ---------------------------------------------------------------------------- parameters
def _simulate(start, stop=0.02):
    import fmpy
    try:
        r = fmpy.simulate_fmu(FMU, stop_time=stop, output_interval=1e-4,
                              start_values={"points_per_mesh": PPM, **start})
        return {"raised": None, "rows": len(r), "finite": bool(all(np.isfinite(r[n]).all() for n in OUT)),
                "te": r["TE"].tolist()}
    except FMICallException as e:
        return {"raised": e.status, "where": str(e)}


@case
def params():
    out = {}
    for name, start in {"c_bearing_1000": {"c_bearing": 1000.0}, "mu_5": {"mu": 5.0},
                        "crack_150": {"fault": "crack:150"}, "tau_in_nan": {"tau_in": math.nan},
                        "crack_50": {"fault": "crack:50@3"},
                        "crack_50_by_integers": {"fault_class": 2, "fault_severity": 50.0, "fault_tooth": 3},
                        "rig": {"preset": "rig"}, "rig_by_id": {"preset_id": 2},
                        "both_fault_forms": {"fault": "broken", "fault_class": 2, "fault_severity": 50.0},
                        "pitting_by_integers_bad": {"fault_class": 3, "fault_severity": 40.0},
                        "crack_tooth_beyond_pinion": {"fault_class": 2, "fault_severity": 50.0, "fault_tooth": 19},
                        "crack_without_severity": {"fault_class": 2, "fault_severity": 0.0}}.items():
        print(f"--- {name}", flush=True)
        out[name] = _simulate(start)
    emit(results=out)


if __name__ == "__main__":
    for name in sys.argv[2:]:
        print(f"=== CASE {name}", flush=True)
        CASES[name]()
    shutil.rmtree(UNZIP, ignore_errors=True)
    print("SURVIVED", flush=True)
