"""``GearRig.fmu`` (`cosim.rig_fmu`): the rig as one FMU, in fmpy and libcosim, against the master.

GearRig.fmu runs the same three FMUs with the master's coupling (Gauss-Seidel, motor, brake, gear) and
initialisation, and computes the values that follow from its speed and load as
`cosim.ssp.default_rig_parameters` does; the FMUs do the arithmetic, so its channels must equal the
master's. The requirement is TE within 1e-9 of its RMS (asserted for every channel); observed: bit
for bit. Checked at another speed and load than the FMU's defaults, on the pythonfmu FMUs and on the
native ones that exist, in fmpy (``simulate_fmu``) and in libcosim (a child process: libcosim ends
its process on an FMU error). Bad values are refused through the logger with fmi2Error, naming them.
"""

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from cosim import rig_fmu
from cosim.rig import rig_parameters, simulate_rig

pytestmark = pytest.mark.skipif(not rig_fmu.binary_path().is_file() or not sys.platform.startswith("linux"),
                                reason="GearRig.fmu's binary is built for linux64 only")

SPEED, LOAD, N = 900.0, 5.0, 400      # not the FMU's defaults (600 rpm, 10 N·m): the derived values are used
SPEED_DEFAULT = 600.0                 # the FMU's speed_rpm start value (rig_parameters's)
CHANNELS = ("TE", "DTE", "omega_in", "omega_out", "k_mesh", "F_mesh", "tau_in", "tau_load", "a_housing", "contact")


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory, fmu_dir):
    from cosim.cli import main

    out = tmp_path_factory.mktemp("native")
    assert main(["build-fmu", "--native", "--out", str(out)]) == 0
    assert (out / "GearRig.fmu").is_file()      # written beside GearRig.ssp
    return out


def _rig_fmu(folder, tmp_path):
    return rig_fmu.build_rig_fmu(folder / "GearRig.ssp", tmp_path / "GearRig.fmu",
                                 parameters=rig_parameters(fault="crack", load_Nm=10.0))


def _master(folder):
    return simulate_rig(fault="crack", speed_rpm=SPEED, load_Nm=LOAD, duration_s=(N + 1) * 1e-4, settle_s=0.0,
                        fmu_dir=folder)


def _close(got, ref, name):
    rms = float(np.sqrt(np.mean(np.asarray(ref, dtype=float) ** 2)))
    d = float(np.max(np.abs(np.asarray(got, dtype=float) - ref)))
    assert d <= 1e-9 * rms, f"{name}: GearRig.fmu and the master differ by {d:.3g} (RMS {rms:.3g})"


@pytest.mark.parametrize("which", ["pythonfmu", "native"])
def test_gearrig_fmu_in_fmpy_gives_the_masters_channels(which, fmu_dir, native_dir, tmp_path):
    folder = fmu_dir if which == "pythonfmu" else native_dir
    fmu = _rig_fmu(folder, tmp_path)
    res = simulate_fmu(str(fmu), stop_time=N * 1e-4, output_interval=1e-4,
                       start_values={"speed_rpm": SPEED, "load_Nm": LOAD})
    ref = _master(folder)
    assert len(res) == N + 1
    for name in CHANNELS:
        _close(res[name], ref[name][:N + 1], name)
    assert np.std(res["TE"]) > 0 and abs(np.mean(res["omega_in"][200:]) - SPEED * np.pi / 30) < 1.0


def test_gearrig_fmu_description_and_validation(fmu_dir, tmp_path):
    from fmpy.validation import validate_fmu

    fmu = _rig_fmu(fmu_dir, tmp_path)
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables]
    assert names[:2] == ["speed_rpm", "load_Nm"] and set(CHANNELS) <= set(names)
    assert md.coSimulation.needsExecutionTool is True          # the pythonfmu GearPair inside needs Python
    members = set(zipfile.ZipFile(fmu).namelist())
    assert {"binaries/linux64/GearRig.so", "resources/rig.txt", "resources/gear/modelDescription.xml"} <= members



@pytest.mark.parametrize("which", ["pythonfmu", "native"])
def test_gearrig_fmu_variables_carry_their_components_units(which, fmu_dir, native_dir, tmp_path):
    """A tool showed GearRig.fmu's speed_rpm, load_Nm, TE, ... without units (they were only in the
    descriptions' text): each variable has the unit of the component variable it is, with that
    component's definition of the unit (base-unit exponents, factor, display units)."""
    folder = fmu_dir if which == "pythonfmu" else native_dir
    fmu = _rig_fmu(folder, tmp_path)
    md = read_model_description(str(fmu))
    comp_mds = {n: read_model_description(str(folder / f"{m}.fmu"))
                for n, m in (("gear", "GearPair"), ("motor", "ServoMotor"), ("brake", "PowderBrake"))}
    comp_vars = {n: {v.name: v for v in cmd.modelVariables} for n, cmd in comp_mds.items()}
    source = {"speed_rpm": ("motor", "speed_rpm"), "load_Nm": ("brake", "torque_Nm")}
    source.update({name: (comp, v if isinstance(v, str) else v.name)
                   for name, comp, v in rig_fmu.rig_channels(comp_mds["gear"])})
    defined = {u.name: u for u in md.unitDefinitions}
    units = {}
    for v in md.modelVariables:
        comp, name = source[v.name]
        assert v.unit == comp_vars[comp][name].unit, v.name
        units[v.unit] = comp
    assert {"rpm", "N.m", "m", "rad/s", "m/s2"} <= set(units) - {None}

    def form(u):
        b = u.baseUnit
        return ({k: getattr(b, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")},
                [(d.name, d.factor, d.offset) for d in u.displayUnits])

    for unit, comp in units.items():
        if unit is not None:
            theirs = {u.name: u for u in comp_mds[comp].unitDefinitions}[unit]
            assert form(defined[unit]) == form(theirs), unit

def test_gearrig_fmu_in_libcosim_gives_the_masters_te(fmu_dir, tmp_path):
    pytest.importorskip("libcosimpy")
    fmu = _rig_fmu(fmu_dir, tmp_path)
    code = f"""
import json
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimSlave import CosimLocalSlave
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimLogging import log_output_level, CosimLogLevel
log_output_level(CosimLogLevel.ERROR)
ex = CosimExecution.from_step_size(step_size=100_000)
idx = ex.add_local_slave(CosimLocalSlave(fmu_path={str(fmu)!r}, instance_name="rig"))
vr = {{v.name.decode(): v.reference for v in ex.slave_variables(idx)}}
ex.real_initial_value(idx, vr["speed_rpm"], {SPEED!r})
ex.real_initial_value(idx, vr["load_Nm"], {LOAD!r})
obs = CosimObserver.create_time_series()
ex.add_observer(obs)
obs.start_time_series(idx, vr["TE"], CosimVariableType.REAL)
ok = ex.step({N})
times, _, values = obs.time_series_real_samples(idx, vr["TE"], 0, {N} + 1)
print(json.dumps({{"ok": ok, "t_ns": list(times), "TE": list(values)}}))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["ok"] and len(out["TE"]) >= N - 1
    rows = np.round(np.array(out["t_ns"]) / 1e5).astype(int)     # the communication points, in steps
    ref = _master(fmu_dir)["TE"]
    _close(np.array(out["TE"]), ref[rows], "TE (libcosim)")


def _instance(fmu, tmp_path, name="rig"):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from native_fmu_runs import Logged

    md = read_model_description(str(fmu))
    log = Logged()
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(tmp_path / name)),
                  modelIdentifier="GearRig", instanceName=name)
    s.instantiate(callbacks=log.callbacks, loggingOn=False)
    return s, log


def test_gearrig_fmu_refuses_bad_values_naming_them(fmu_dir, tmp_path):
    from fmpy.fmi1 import FMICallException

    fmu = _rig_fmu(fmu_dir, tmp_path)
    for k, (vr, value, text) in enumerate([(0, 7000.0, "parameter speed_rpm must be in (0, 6000] rpm, got 7000"),
                                           (1, 40.0, "parameter load_Nm must be in [0, 35.7] N.m, got 40"),
                                           (1, -1.0, "parameter load_Nm must be in [0, ")]):
        s, log = _instance(fmu, tmp_path, f"bad{k}")
        s.setupExperiment(startTime=0.0)
        s.setReal([vr], [value])
        s.enterInitializationMode()
        with pytest.raises(FMICallException):
            s.exitInitializationMode()
        assert text in log.text() and log.messages[-1][0] == 3, log.text()
        with pytest.raises(FMICallException):       # and it does not step after that, saying why
            s.doStep(0.0, 1e-4)
        assert f"fmi2DoStep refused: an earlier call failed ({text}" in log.messages[-1][-1], log.messages[-1]
        s.freeInstance()
    s, log = _instance(fmu, tmp_path, "nan")
    with pytest.raises(FMICallException):
        s.setReal([0], [float("nan")])
    assert "parameter speed_rpm must be finite" in log.text()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    with pytest.raises(FMICallException):
        s.doStep(0.0, 1.5e-4)
    assert "communication step 0.00015 s must be a whole number (>= 1) of the rig's step 0.0001 s" in log.text()
    with pytest.raises(FMICallException):
        s.setReal([1], [3.0])
    assert "load_Nm is a fixed parameter" in log.text()
    s.doStep(0.0, 1e-3)                                # ten rig steps in one communication step
    assert s.getReal([2])[0] != 0.0
    with pytest.raises(FMICallException):              # not from where the rig is
        s.doStep(0.0, 1e-4)
    assert "fmi2DoStep from t = 0 s, the rig is at t = 0.001 s" in log.text()
    with pytest.raises(FMICallException):
        s.getReal([999])
    assert "fmi2GetReal: unknown value reference 999" in log.text()
    s.terminate()
    s.freeInstance()


def test_gearrig_fmu_is_the_same_bytes_when_built_again(fmu_dir, tmp_path):
    """As every FMU of the project (docs/fmu.md, "FMU identity"): no build time or path inside, so the
    same SSP gives the same file and GUID; another bound value gives another GUID."""
    import hashlib

    a = rig_fmu.build_rig_fmu(fmu_dir / "GearRig.ssp", tmp_path / "a" / "GearRig.fmu")
    b = rig_fmu.build_rig_fmu(fmu_dir / "GearRig.ssp", tmp_path / "b" / "GearRig.fmu")
    c = rig_fmu.build_rig_fmu(fmu_dir / "GearRig.ssp", tmp_path / "c" / "GearRig.fmu",
                              parameters={"gear.fault": "pitting"})
    digest = [hashlib.sha256(p.read_bytes()).hexdigest() for p in (a, b, c)]
    assert digest[0] == digest[1] != digest[2]
    guids = [read_model_description(str(p)).guid for p in (a, b, c)]
    assert guids[0] == guids[1] != guids[2]
    assert (fmu_dir / "GearRig.fmu").is_file()        # build_fmus writes it beside GearRig.ssp


def test_gearrig_fmu_hostile_hosts_and_a_failing_component(fmu_dir, tmp_path):
    """A wrong GUID (NULL, with the message), a folder whose name holds a space and a literal "%20"
    (the components' resource URIs are percent-encoded), two instances stepped in turn (each as if
    alone), a step after fmi2Terminate, and a component that refuses its parameter: its own message
    reaches the host's logger, prefixed with the component's name."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from native_fmu_runs import Logged

    fmu = _rig_fmu(fmu_dir, tmp_path)
    md = read_model_description(str(fmu))
    log = Logged()
    s = FMU2Slave(guid="{not-this-one}", unzipDirectory=extract(str(fmu), str(tmp_path / "g")),
                  modelIdentifier="GearRig", instanceName="g")
    with pytest.raises(Exception):
        s.instantiate(callbacks=log.callbacks, loggingOn=False)
    assert f"wrong GUID {{not-this-one}} (this GearRig is {md.guid})" in log.text()

    def run(name, folder, steps, load=None):
        s, log = _instance(fmu, folder, name)
        s.setupExperiment(startTime=0.0)
        if load is not None:
            s.setReal([rig_fmu.VR_LOAD], [load])
        s.enterInitializationMode()
        s.exitInitializationMode()
        return s, log

    te_vr = 2 + [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"].index("TE")
    alone, _ = run("alone", tmp_path / "with space %20 dir", 0)
    a, _ = run("a", tmp_path, 0)
    b, _ = run("b", tmp_path, 0, load=20.0)
    te = {"alone": [], "a": [], "b": []}
    for k in range(100):
        for key, s in (("alone", alone), ("a", a), ("b", b)):
            s.doStep(k * 1e-4, 1e-4)
            te[key].append(s.getReal([te_vr])[0])
    assert te["a"] == te["alone"] and te["b"] != te["a"]
    for s in (alone, a, b):
        s.terminate()
    with pytest.raises(FMICallException):
        a.doStep(0.01, 1e-4)
    for s in (alone, a, b):
        s.freeInstance()

    bad = rig_fmu.build_rig_fmu(fmu_dir / "GearRig.ssp", tmp_path / "bad" / "GearRig.fmu",
                                parameters={"gear.zeta_mesh": 5.0})
    s, log = _instance(bad, tmp_path / "bad", "bad")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.exitInitializationMode()
    assert "gear: exitInitializationMode: parameter zeta_mesh must be in [0, 2], got 5.0" in log.text()
    assert "gear (GearPair): fmi2ExitInitializationMode returned status 3" in log.text()
    with pytest.raises(FMICallException):   # a later call repeats the first failure, the component's reason too
        s.doStep(0.0, 1e-4)
    assert ("fmi2DoStep refused: an earlier call failed (gear (GearPair): fmi2ExitInitializationMode returned "
            "status 3; gear: exitInitializationMode: parameter zeta_mesh must be in [0, 2], got 5.0") in log.messages[-1][-1]
    s.freeInstance()


@pytest.mark.parametrize("edit, line", [
    (lambda t: t + "wobble 1\n", "not understood"),
    (lambda t: t + "bind 9 R 0 1.0\n", "not understood"),                    # no component 9
    (lambda t: t + "".join(f"output R 2 {1000 + i}\n" for i in range(70)), "not understood"),  # > 64 outputs
    (lambda t: t + "output R 2 0\n" * 600, "not understood"),                # > 512 own outputs
    (lambda t: t.replace("step_s ", "step_s -"), "not understood"),
])
def test_gearrig_fmu_refuses_a_damaged_rig_txt(fmu_dir, tmp_path, edit, line):
    """resources/rig.txt edited by hand: fmi2Instantiate returns NULL with the line that is wrong,
    never reads or writes past its tables."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from native_fmu_runs import Logged

    fmu = _rig_fmu(fmu_dir, tmp_path)
    md = read_model_description(str(fmu))
    folder = extract(str(fmu), str(tmp_path / "x"))
    txt = __import__("pathlib").Path(folder) / "resources" / "rig.txt"
    txt.write_text(edit(txt.read_text()))
    log = Logged()
    s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="GearRig", instanceName="x")
    with pytest.raises(Exception):
        s.instantiate(callbacks=log.callbacks, loggingOn=False)
    assert "rig.txt, line" in log.text() and line in log.text(), log.text()


def test_gearrig_fmu_messages_leave_the_host_no_printf_conversion(fmu_dir, tmp_path):
    """The logger's message is a printf format (fmpy's logger proxy, libcosim format it with the
    variadic arguments, here none): a '%' of a path in a message must not reach the host as a
    conversion. A folder named with "%s%n" and no rig.txt, in a child process with fmpy's own
    callbacks (a host reading arguments that are not there would crash it): one refusal, the '%'
    shown as '?', the host alive."""
    fmu = _rig_fmu(fmu_dir, tmp_path)
    folder = tmp_path / "rig %s%s%s%s%n"
    code = f"""
import os
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description({str(fmu)!r})
d = extract({str(fmu)!r}, {str(folder)!r})
os.remove(os.path.join(d, "resources", "rig.txt"))
s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="GearRig", instanceName="x")
try:
    s.instantiate(loggingOn=False)   # fmpy's default callbacks: its logger proxy formats the message
except Exception as exc:
    print("refused:", exc)
print("host alive")
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, (proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    assert "[ERROR] cannot read " in proc.stdout and "rig ?s?s?s?s?n/resources/rig.txt" in proc.stdout
    assert proc.stdout.rstrip().endswith("host alive")


def test_gearrig_fmu_calling_sequence_refusals(fmu_dir, tmp_path):
    """FMI 2.0's calling sequence: a call in a state where it is not allowed is fmi2Error with one
    message naming the call and the state (never a silent fmi2Error, never fmi2OK); a communication
    step that is no whole number of rig steps, NaN, infinite or beyond any count of steps is refused
    before it is converted to a step count (under sanitize_check.sh, UBSan checks the conversion);
    a refused fmi2SetReal changes nothing; the outputs read after fmi2Terminate are the last step's
    (FMI 2.0 allows fmi2GetReal there)."""
    import ctypes

    from fmpy.fmi1 import FMICallException

    fmu = _rig_fmu(fmu_dir, tmp_path)
    s, log = _instance(fmu, tmp_path, "seq")

    def refused(call, *args, text):
        n = len(log.messages)
        assert getattr(s.dll, call)(s.component, *args) == 3, call
        new = [m for st, m in log.messages[n:] if st == 3]
        assert len(new) == 1 and text in new[0], (call, log.messages[n:])

    d = ctypes.c_double
    refused("fmi2ExitInitializationMode", text="fmi2ExitInitializationMode called in state 'instantiated': "
                                               "refused (allowed after fmi2EnterInitializationMode only")
    refused("fmi2DoStep", d(0.0), d(1e-4), 1, text="fmi2DoStep called before fmi2ExitInitializationMode")
    vr, v = (ctypes.c_uint * 2)(rig_fmu.VR_LOAD, 7), (d * 2)(20.0, 1.0)
    refused("fmi2SetReal", vr, 2, v, text="value reference 7 is not a parameter")
    assert s.getReal([rig_fmu.VR_LOAD]) == [10.0]          # the load of the refused call was not taken
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    refused("fmi2EnterInitializationMode", text="fmi2EnterInitializationMode called in state 'initialization'")
    refused("fmi2SetupExperiment", 0, d(0.0), d(0.0), 0, d(0.0),
            text="fmi2SetupExperiment called in state 'initialization': refused (allowed after fmi2Instantiate only")
    s.exitInitializationMode()
    refused("fmi2ExitInitializationMode", text="fmi2ExitInitializationMode called in state 'stepping'")
    for h in (float("nan"), float("inf"), -1e-4, 0.0, 1e300, 1e-9):
        refused("fmi2DoStep", d(0.0), d(h), 1, text="must be a whole number (>= 1) of the rig's step 0.0001 s")
    s.doStep(0.0, 1e-3)
    last = s.getReal([2, 3])
    s.terminate()
    assert s.getReal([2, 3]) == last and last != [0.0, 0.0]
    with pytest.raises(FMICallException):
        s.doStep(1e-3, 1e-4)
    refused("fmi2ExitInitializationMode", text="fmi2ExitInitializationMode called in state 'terminated'")
    s.freeInstance()


@pytest.mark.parametrize("form", ["file://{path}", "file://localhost{path}", "file:{path}"])
def test_gearrig_fmu_takes_a_resources_uri_as_hosts_write_it(fmu_dir, tmp_path, form):
    """fmuResourceLocation as hosts write it: not percent-encoded (a literal '%' that starts no %XX,
    a space), with "localhost", or "file:/path" (RFC 8089); only a valid %XX is decoded, so the
    folder "a %zz b" is found as it is (a stray '%' once became a NUL and cut the path short)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from native_fmu_runs import Logged

    fmu = _rig_fmu(fmu_dir, tmp_path)
    md = read_model_description(str(fmu))
    folder = extract(str(fmu), str(tmp_path / "a %zz b"))
    log = Logged()
    s = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier="GearRig", instanceName="u")
    s.callbacks = log.callbacks
    uri = form.format(path=f"{folder}/resources").encode()
    s.component = s.fmi2Instantiate(b"u", 1, md.guid.encode(), uri, __import__("ctypes").byref(log.callbacks), 0, 0)
    assert s.component is not None, log.text()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    s.terminate()
    s.freeInstance()


@pytest.mark.parametrize("which", ["pythonfmu", "native"])
def test_gearrig_fmu_reset_is_a_fresh_instance(which, fmu_dir, native_dir, tmp_path):
    """fmi2Reset (FMI 2.0: as if fmi2Instantiate had been called): the components are instantiated
    anew, the speed and load go back to their start values; a run after it gives the fresh
    instance's TE bit for bit (the same FMUs from the same state do the same arithmetic), after a
    run at another load and after a failed initialisation alike."""
    fmu = _rig_fmu(fmu_dir if which == "pythonfmu" else native_dir, tmp_path)
    md = read_model_description(str(fmu))
    te_vr = 2 + [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"].index("TE")
    s, log = _instance(fmu, tmp_path, "reset")

    def run(load=None):
        s.setupExperiment(startTime=0.0)
        if load is not None:
            s.setReal([rig_fmu.VR_LOAD], [load])
        s.enterInitializationMode()
        s.exitInitializationMode()
        te = []
        for k in range(50):
            s.doStep(k * 1e-4, 1e-4)
            te.append(s.getReal([te_vr])[0])
        s.terminate()
        return te

    fresh = run()
    s.reset()
    assert s.getReal([rig_fmu.VR_SPEED, rig_fmu.VR_LOAD]) == [SPEED_DEFAULT, 10.0] and s.getReal([te_vr]) == [0.0]
    other = run(load=20.0)
    s.reset()
    s.setupExperiment(startTime=0.0)
    s.setReal([rig_fmu.VR_LOAD], [1e6])
    s.enterInitializationMode()
    from fmpy.fmi1 import FMICallException
    with pytest.raises(FMICallException):
        s.exitInitializationMode()
    s.reset()
    assert run() == fresh != other
    s.freeInstance()


@pytest.mark.parametrize("which", ["pythonfmu", "native"])
def test_gearrig_fmu_state_round_trip_continues_identically(which, fmu_dir, native_dir, tmp_path):
    """GearRig's FMU state is its components' states and its own (the coupling's slots, the inner step
    count): restored in the same instance, or serialized and restored into a second one, the next 40
    communication steps give every output bit for bit as the run from the state did (the same FMUs from
    the same states do the same arithmetic). Another instance's in-memory state, a damaged serialized
    state and a state taken before fmi2Reset are refused with fmi2Error and a message."""
    from fmpy.fmi1 import FMICallException

    fmu = _rig_fmu(fmu_dir if which == "pythonfmu" else native_dir, tmp_path)
    md = read_model_description(str(fmu))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    real_names = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    real_vrs = [2 + i for i in range(len(real_names))]
    int_vrs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Integer"]

    def started(name):
        s, log = _instance(fmu, tmp_path, name)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        return s, log

    def run(s, k0, n=40):
        rows = []
        for k in range(k0, k0 + n):
            s.doStep(k * 1e-4, 1e-4)
            rows.append(list(s.getReal(real_vrs)) + [float(x) for x in s.getInteger(int_vrs)])
        return np.array(rows)

    a, log = started("a")
    run(a, 0, 120)
    state = a.getFMUstate()
    ref = run(a, 120)
    assert np.all(np.isfinite(ref)) and np.ptp(ref[:, real_names.index("TE")]) > 0   # (a moving state)
    a.setFMUstate(state)
    again = run(a, 120)
    assert np.array_equal(again.view(np.uint64), ref.view(np.uint64))
    data = bytes(a.serializeFMUstate(state))
    assert data.startswith(f"GEARTE-RIGSTATE/1 {md.guid}\n".encode())

    b, log_b = started("b")
    run(b, 0, 7)                                  # elsewhere in its own run
    with pytest.raises(FMICallException):         # another instance's state: only serialized
        b.setFMUstate(state)
    assert "or another instance's: serialize it for that" in log_b.text()
    restored = b.deSerializeFMUstate(data)
    b.setFMUstate(restored)
    assert np.array_equal(run(b, 120).view(np.uint64), ref.view(np.uint64))
    assert bytes(b.serializeFMUstate(restored)) == data
    head = data.index(b"\n") + 1
    for bad, text in ((data[:-1], "refused"), (b"GEARTE-RIGSTATE/1 {x}\n" + data[head:], "not a serialized state"),
                      (data[:head] + b"\x09" + data[head + 1:], "lifecycle must be 0..4"),
                      (data[:head + 8] + b"\xff" * 8 + data[head + 16:], "inner step count must be an integer"),
                      (data + b"x", "bytes after its last component's"), (data[:head + 20], "cut short")):
        n = len(log_b.messages)
        with pytest.raises(FMICallException):
            b.deSerializeFMUstate(bad)
        assert any(text in m for _st, m in log_b.messages[n:]), (text, log_b.messages[n:])
    b.freeFMUstate(restored)
    b.terminate()
    b.freeInstance()

    a.reset()                                     # the state went with the components' instances
    with pytest.raises(FMICallException):
        a.setFMUstate(state)
    assert "not an FMU state of this GearRig instance" in log.text()
    a.freeInstance()


def test_gearrig_fmu_mutated_states_are_refused_or_restored_and_step(native_dir, tmp_path):
    """200 random mutations of a serialized GearRig state over the native FMUs (random bytes anywhere
    after the header, 8-byte slots set to special values): each is refused with fmi2Error, or restored,
    and then the rig steps with finite outputs or refuses with fmi2Error; never a crash (run under
    gearte_native/sanitize_check.sh: no undefined behaviour, no bad memory access)."""
    import math
    import struct

    from fmpy.fmi1 import FMICallException

    fmu = _rig_fmu(native_dir, tmp_path)
    s, log = _instance(fmu, tmp_path, "mutated")
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for k in range(20):
        s.doStep(k * 1e-4, 1e-4)
    state = s.getFMUstate()
    data = bytes(s.serializeFMUstate(state))
    head = data.index(b"\n") + 1
    rng = np.random.default_rng(11)
    specials = [math.nan, math.inf, -1.0, 1e308, 5e-324, 2.0 ** 63, -0.0]
    refused = restored = 0
    for _ in range(200):
        b = bytearray(data)
        if rng.random() < 0.5:
            at = int(rng.integers(head, len(b) - 8))
            b[at:at + 8] = struct.pack("<d", specials[int(rng.integers(len(specials)))])
        else:
            for _k in range(int(rng.integers(1, 4))):
                b[int(rng.integers(head, len(b)))] = int(rng.integers(0, 256))
        try:
            st = s.deSerializeFMUstate(bytes(b))
        except FMICallException:
            refused += 1
            continue
        restored += 1
        try:
            s.setFMUstate(st)
            s.doStep(20e-4, 1e-4)
            assert all(math.isfinite(v) for v in s.getReal([2, 3]))
        except FMICallException:
            pass
        s.freeFMUstate(st)
        s.reset()                       # (a half-restored rig is failed: start again from the state)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        state = s.deSerializeFMUstate(data)
        s.setFMUstate(state)
    assert refused > 20 and restored > 20, (refused, restored)
    s.freeInstance()
