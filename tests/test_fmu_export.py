"""What the built FMUs and GearRig.ssp carry: the gearte build of pythonfmu's export library,
validators' verdicts, the reference result (FMI-LS-REF, FMI cross-check rules), one default
experiment, units, dependencies, Enumerations, deflated entries, the SSP's parameter set file, and a
host that survives many FMU processes."""

import io
import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

FMUS = ("GearPair", "ServoMotor", "PowderBrake")
REF = "extra/org.fmi-standard.fmi-ls-ref"


def md_xml(fmu) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def child(code, *args, timeout=300):
    env = dict(os.environ, GEARTE_FMI_STDERR="0")
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


# ------------------------------------------------------------------------------- the archive
@pytest.mark.parametrize("name", FMUS)
def test_fmpy_validate_and_fmutool_check_report_no_problems(fmu_paths, name):
    from fmpy.validation import validate_fmu

    fmu = fmu_paths[name]
    assert validate_fmu(str(fmu)) == []
    fmutool = shutil.which("fmutool", path=os.path.dirname(sys.executable)) or shutil.which("fmutool")
    if fmutool is None:
        pytest.skip("fmu-manipulation-toolbox (fmutool) is not installed: pip install -e '.[test]'")
    proc = subprocess.run([fmutool, "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=120)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "This FMU seems to be compliant with FMI-2.0." in out and "No semantic error" in out, out
    assert "ERROR" not in out and "WARNING" not in out, out


@pytest.mark.parametrize("name", FMUS)
def test_every_zip_entry_is_deflated(fmu_paths, name):
    with zipfile.ZipFile(fmu_paths[name]) as z:
        stored = [i.filename for i in z.infolist() if i.compress_type != zipfile.ZIP_DEFLATED]
    assert stored == []


@pytest.mark.parametrize("name", FMUS)
def test_linux_binary_is_the_gearte_build_of_the_export_library(fmu_paths, name):
    from gearte_export import PATCHED

    with zipfile.ZipFile(fmu_paths[name]) as z:
        lib = z.read(f"binaries/linux64/{name}.so")
    assert lib == PATCHED["linux64"].read_bytes()


def test_one_default_experiment_for_the_three_fmus_and_the_ssp(fmu_paths):
    from cosim.ssp import RIG_DEFAULT
    from gearte_fmi import DEFAULT_EXPERIMENT as D

    want = (D.start_time, D.stop_time, D.step_size)
    for name in FMUS:
        e = md_xml(fmu_paths[name]).find("DefaultExperiment")
        assert (float(e.get("startTime")), float(e.get("stopTime")), float(e.get("stepSize"))) == want, name
    with zipfile.ZipFile(fmu_paths["GearRig"]) as z:
        ssd = ET.fromstring(z.read("SystemStructure.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
    e = ssd.find("ssd:DefaultExperiment", ns)
    step = e.find(".//osp:FixedStepAlgorithm", ns).get("baseStepSize")
    # the SSP steps like the FMUs; it runs longer: a settle time, then one revolution of the gear
    assert float(step) == D.step_size == RIG_DEFAULT.step_s
    assert (float(e.get("startTime")), float(e.get("stopTime"))) == (RIG_DEFAULT.start_time_s,
                                                                    RIG_DEFAULT.stop_time_s)


@pytest.mark.parametrize("name", FMUS)
def test_every_real_variable_has_a_defined_unit(fmu_paths, name):
    root = md_xml(fmu_paths[name])
    units = {u.get("name"): u for u in root.findall("UnitDefinitions/Unit")}
    for sv in root.findall("ModelVariables/ScalarVariable"):
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit") in units, f"{sv.get('name')} has no defined unit"
    if name == "ServoMotor":
        speed = next(sv for sv in root.findall("ModelVariables/ScalarVariable") if sv.get("name") == "speed_rpm")
        assert speed.find("Real").get("unit") == "rpm"
        base = units["rpm"].find("BaseUnit")
        assert (base.get("rad"), base.get("s")) == ("1", "-1")
        assert float(base.get("factor")) == pytest.approx(math.pi / 30)


@pytest.mark.parametrize("name", FMUS)
def test_model_structure_declares_dependencies(fmu_paths, name):
    root = md_xml(fmu_paths[name])
    variables = root.findall("ModelVariables/ScalarVariable")
    index = {sv.get("name"): i + 1 for i, sv in enumerate(variables)}
    inputs = {index[sv.get("name")] for sv in variables if sv.get("causality") == "input"}
    outputs = root.findall("ModelStructure/Outputs/Unknown")
    assert outputs and all(u.get("dependencies") == "" for u in outputs)   # no direct feedthrough
    for u in root.findall("ModelStructure/InitialUnknowns/Unknown"):
        assert inputs <= {int(x) for x in u.get("dependencies").split()}


def test_fault_and_preset_have_enumeration_alternatives(fmu_paths):
    root = md_xml(fmu_paths["GearPair"])
    types = {st.get("name"): [i.get("name") for i in st.findall("Enumeration/Item")]
             for st in root.findall("TypeDefinitions/SimpleType")}
    assert types["FaultClass"] == ["by_string", "healthy", "crack", "pitting", "broken", "double-crack"]
    assert types["PresetId"] == ["by_string", "table2", "rig"]
    by_name = {sv.get("name"): sv for sv in root.findall("ModelVariables/ScalarVariable")}
    assert by_name["fault_class"].find("Enumeration").get("declaredType") == "FaultClass"
    assert by_name["preset_id"].find("Enumeration").get("declaredType") == "PresetId"
    assert by_name["fault_tooth"].find("Integer") is not None
    assert by_name["fault_severity"].find("Real").get("max") == "100.0"


# ------------------------------------------------------------------------------- default runs
def test_simulate_fmu_without_arguments_shows_the_loaded_mesh(fmu_paths):
    import fmpy

    r = fmpy.simulate_fmu(str(fmu_paths["GearPair"]))
    assert r["time"][-1] == pytest.approx(0.1)
    # 10 N.m through the table2 mesh: the teeth and bearings deflect by ~12 um, varying with the mesh
    assert 5e-6 < r["TE"].min() < r["TE"].max() < 3e-5
    assert r["k_mesh"].max() > 1.2 * r["k_mesh"].min()      # single/double contact alternate


def test_simulate_fmu_two_seconds_without_output_interval_matches_the_1e4_run(fmu_paths):
    import fmpy

    fmu = str(fmu_paths["GearPair"])
    coarse = fmpy.simulate_fmu(fmu, stop_time=2.0)
    assert coarse["time"][-1] == pytest.approx(2.0)
    h = coarse["time"][1] - coarse["time"][0]
    assert h > 1e-3          # fmpy coarsened the step: the FMU sub-steps
    fine = fmpy.simulate_fmu(fmu, stop_time=2.0, output_interval=1e-4)
    idx = np.round(coarse["time"] / 1e-4).astype(int)
    assert np.allclose(fine["time"][idx], coarse["time"], atol=1e-9)
    rel = np.abs(coarse["TE"] - fine["TE"][idx]).max() / np.abs(fine["TE"]).max()
    assert rel < 1e-3


# ------------------------------------------------------------------------------- reference result
@pytest.mark.parametrize("name", FMUS)
def test_reference_result_passes_fmpy_cross_check(fmu_paths, tmp_path, name):
    import fmpy
    from fmpy.cross_check import validate_result
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
    from fmpy.util import read_csv, read_ref_opt_file

    fmu = fmu_paths[name]
    model_dir = tmp_path / "2.0" / "cs" / "linux64" / "gearte" / "0.1.0" / name   # cross-check layout
    model_dir.mkdir(parents=True)
    shutil.copy2(fmu, model_dir / f"{name}.fmu")
    with zipfile.ZipFile(fmu) as z:
        files = [n for n in z.namelist() if n.startswith(REF + "/")]
        for n in files:
            (model_dir / Path(n).name).write_bytes(z.read(n))
    names = {Path(n).name for n in files}
    assert {f"{name}_in.csv", f"{name}_ref.csv", f"{name}_ref.opt", f"{name}.exp", "fmi-ls-manifest.xml"} <= names
    man = ET.parse(model_dir / "fmi-ls-manifest.xml").getroot()
    assert man.get("{http://fmi-standard.org/fmi-ls-manifest}fmi-ls-name") == "org.fmi-standard.fmi-ls-ref"
    assert {r.get("source") for r in man.findall("Related")} == names - {"fmi-ls-manifest.xml"}
    exp = ET.parse(model_dir / f"{name}.exp").getroot().find("Experiment")
    assert exp.find("References").get("source") == f"{name}_ref.csv"

    assert validate_test_fmu(str(model_dir)) == []
    opts = read_ref_opt_file(str(model_dir / f"{name}_ref.opt"))
    ref = read_csv(str(model_dir / f"{name}_ref.csv"))
    assert ref.size <= 1001
    # as fmpy.cross_check simulates an FMU: inputs from *_in.csv, step from *_ref.opt
    res = fmpy.simulate_fmu(str(model_dir / f"{name}.fmu"), validate=False, step_size=opts["StepSize"],
                            stop_time=opts["StopTime"], input=read_csv(str(model_dir / f"{name}_in.csv")),
                            output=list(ref.dtype.names[1:]))
    assert validate_result(result=res, reference=ref, t_start=opts["StartTime"], t_stop=opts["StopTime"]) is None
    if name == "GearPair":
        assert np.abs(ref["TE"]).min() > 1e-6


# ------------------------------------------------------------------------------- the SSP
def test_fmpy_ssp_runner_applies_the_parameter_set_file(fmu_paths):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    from cosim.ssp import SSV_NAME

    ssp = str(fmu_paths["GearRig"])
    ps = read_ssv(ssp, resource=SSV_NAME)
    names = {p.name: p for p in ps.parameters}
    assert names["gear.preset_id"].value == "2" and all(p.type != "String" for p in ps.parameters)
    r = simulate_ssp(ssp, stop_time=0.02, step_size=1e-4, parameter_set=ps)
    w_in = r["gear.omega_in"][-1]
    # the ratio from the gear bodies' angles turned: the couplings' ringing and twist (~20 mrad) and
    # the rattle through the backlash after a start from connectors at 0 move the speeds and the shaft
    # ends, while the bodies' angles stay within the backlash (~1 mrad) of the ratio
    w_out = r["gear.theta_g"][-1] / r["time"][-1]
    w_in_mean = r["gear.theta_p"][-1] / r["time"][-1]
    # motor.speed_rpm = 600; the rig's couplings (k_shaft 500 N.m/rad) still ring 20 ms after a start
    # from connectors at 0 (fmpy's Jacobi SSP runner), so the shaft-end speed is within a few percent
    assert w_in == pytest.approx(2 * math.pi * 10, rel=0.05)
    assert w_out / w_in_mean == pytest.approx(50 / 150, rel=1e-2)       # preset rig (table2: 19/48)


def test_ssv_expresses_string_parameters_by_their_alternatives(fmu_paths, tmp_path):
    from cosim.ssp import SSV_NAME, write_ssp_variant

    out = write_ssp_variant(fmu_paths["GearRig"], tmp_path / "v.ssp",
                            {"gear.fault": "crack:40@2", "gear.preset": "table2"})
    with zipfile.ZipFile(out) as z:
        root = ET.fromstring(z.read(SSV_NAME))
    ns = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    values = {p.get("name"): p[0].get("value") for p in root.findall("ssv:Parameters/ssv:Parameter", ns)}
    assert values["gear.fault_class"] == "2" and float(values["gear.fault_severity"]) == 40.0
    assert values["gear.fault_tooth"] == "2" and values["gear.preset_id"] == "1"
    assert "gear.fault" not in values and "gear.preset" not in values


# ------------------------------------------------------------------------------- no crash of the host
REFCOUNT = r"""
import sys, gc
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1]); d = extract(sys.argv[1])
def one(i):
    f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="GearPair", instanceName=f"i{i}")
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode()
    f.exitInitializationMode(); f.doStep(0.0, 1e-4); f.terminate(); f.freeInstance()
one(0); gc.collect()
mod = sys.modules["GearPair"]
before = sys.getrefcount(mod.__dict__), len(mod.__dict__)
for i in range(1, 11):
    one(i)
gc.collect()
print("DELTA", sys.getrefcount(mod.__dict__) - before[0], len(mod.__dict__) - before[1])
"""


def test_instantiation_keeps_the_slave_module_reference_count(fmu_paths):
    # pythonfmu 0.7.0 released a borrowed reference to the slave module's dict and ran the script a
    # second time into it at every fmi2Instantiate (refcount off by +11 per instance here): the heap
    # of the host then broke at interpreter exit ("corrupted double-linked list", exit 134)
    proc = child(REFCOUNT, fmu_paths["GearPair"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "DELTA 0 0" in proc.stdout


LOOP_RUN = r"""
import sys, fmpy
from fmpy.fmi1 import FMICallException
msgs = []
try:
    r = fmpy.simulate_fmu(sys.argv[1], stop_time=0.003, output_interval=1e-4,
                          start_values={"fault": sys.argv[2], "points_per_mesh": 20},
                          debug_logging=True, logger=lambda *a: msgs.append(a))
    print("DONE", r["time"][-1])
except FMICallException as e:
    print("REFUSED", e.status, len(msgs))
"""


def test_a_loop_of_fmu_processes_never_aborts(fmu_paths):
    faults = ["crack:150", "nonsense", "pitting:-5", "pitting:30", "healthy"] * 4
    for i, fault in enumerate(faults):
        proc = child(LOOP_RUN, fmu_paths["GearPair"], fault, timeout=120)
        assert proc.returncode == 0, f"process {i} ({fault}) died: rc {proc.returncode}\n{proc.stderr[-2000:]}"
        valid = fault in ("pitting:30", "healthy")
        assert ("DONE 0.003" if valid else "REFUSED 3") in proc.stdout, proc.stdout


MISSING_SCIPY = r"""
import sys
sys.modules["scipy"] = None          # this host's Python has no scipy
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier="GearPair", instanceName="x")
try:
    f.instantiate(loggingOn=True)
    print("INSTANTIATED")
except Exception as e:
    print("REFUSED", type(e).__name__)
"""


def test_a_host_python_without_scipy_is_refused_at_instantiation(fmu_paths):
    proc = child(MISSING_SCIPY, fmu_paths["GearPair"])
    assert proc.returncode == 0, proc.stderr
    assert "REFUSED" in proc.stdout
    assert "GearPair cannot run in this host's Python" in proc.stdout and "scipy>=1.10" in proc.stdout
    assert f", prefix {sys.prefix})" in proc.stdout


def test_host_check_names_an_old_python_and_missing_packages():
    from gearte_fmi.host import host_problems

    problems = host_problems(("numpy>=1.24", "no_such_package_xyz>=1.0", "numpy>=99.0"), version_info=(3, 9, 18))
    assert problems[0] == "Python >= 3.10 (this is 3.9.18)"
    assert problems[1].startswith("no_such_package_xyz>=1.0 (ModuleNotFoundError")
    assert problems[2].startswith("numpy>=99.0 (found ")
    assert host_problems(("numpy>=1.24", "scipy>=1.10")) == []


STOCK = r"""
import sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi1 import FMICallException
unzip = sys.argv[1]
md = read_model_description(unzip + "/modelDescription.xml")
vr = {v.name: v.valueReference for v in md.modelVariables}
f = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="GearPair", instanceName="stock")
f.instantiate(loggingOn=True)
f.setupExperiment(startTime=0.0); f.enterInitializationMode()
f.setString([vr["fault"]], ["crack:150"])
f.exitInitializationMode()            # stock pythonfmu ignores the status the slave returns
try:
    f.doStep(0.0, 1e-4); print("STEP OK")
except FMICallException as e:
    print("STEP", e.status)
f.terminate(); f.freeInstance()
print("SURVIVED")
"""


def test_with_stock_pythonfmu_a_refusal_falls_back_to_discard(fmu_paths, tmp_path):
    # other platforms keep pythonfmu's own library: there the slave logs and returns fmi2Discard
    import pythonfmu

    stock = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so"
    unzip = tmp_path / "stock"
    with zipfile.ZipFile(fmu_paths["GearPair"]) as z:
        z.extractall(unzip)
    shutil.copy2(stock, unzip / "binaries" / "linux64" / "GearPair.so")
    proc = child(STOCK, unzip)
    assert "SURVIVED" in proc.stdout, proc.stdout + proc.stderr
    assert "STEP 2" in proc.stdout and "parameter fault='crack:150' is invalid" in proc.stdout


def _system_libpython_without_numpy():
    """Debian's python3 libpython, if present and that Python lacks numpy (a host Python to refuse)."""
    import glob
    import sysconfig

    py = shutil.which("python3", path="/usr/bin")
    libs = sorted(glob.glob("/usr/lib/x86_64-linux-gnu/libpython3.*.so.1.0"))
    if not py or not libs:
        return None
    mine = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("INSTSONAME") or "")
    if mine.resolve() == Path(libs[-1]).resolve():
        return None
    probe = subprocess.run([py, "-I", "-c", "import numpy"], capture_output=True, timeout=60)
    return libs[-1] if probe.returncode != 0 else None


def test_c_host_with_a_python_lacking_numpy_gets_the_message(fmu_paths, tmp_path):
    # ecos (C++) with a libpython whose Python has no numpy/scipy: refused at fmi2Instantiate with a
    # message naming both (ecos 0.7.2 then crashes on the NULL instance: its bug, after the message)
    import stat

    ecospy = pytest.importorskip("ecospy")
    src = Path(ecospy.__file__).parent / "binaries" / "ecos"
    lib = _system_libpython_without_numpy()
    if not src.is_file() or lib is None:
        pytest.skip("needs ecospy's ecos and a system libpython without numpy")
    exe = tmp_path / "ecos"
    shutil.copy2(src, exe)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["LD_PRELOAD"] = lib
    proc = subprocess.run([str(exe), "simulate", "--path", str(Path(fmu_paths["GearPair"]).resolve()), "--stopTime", "0.001",
                           "--stepSize", "1e-4", "-l", "debug"], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=120)
    log = proc.stdout + proc.stderr
    if "libtbb" in log:
        pytest.skip("ecos needs libtbb12")
    assert "fmi2Instantiate failed: GearPair cannot run in this host's Python" in log, log[-2000:]
    assert "numpy>=1.24 (ModuleNotFoundError" in log and "scipy>=1.10" in log
    # the embedded interpreter is named by its own prefix (the preloaded Debian libpython's /usr), not
    # by sys.executable, which an embedded Python only guesses from PATH
    assert "Python (3." in log and ", prefix /usr)" in log, log[-2000:]


STATE_RT = r"""
import sys
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
fmu, name = sys.argv[1], sys.argv[2]
md = read_model_description(fmu)
out = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
def new(i):
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=name, instanceName=f"i{i}")
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
    return f
a, b = new(0), new(1)
for i in range(50): a.doStep(i * 1e-4, 1e-4)
s = a.getFMUstate(); data = a.serializeFMUstate(s)
for i in range(50, 100): a.doStep(i * 1e-4, 1e-4)
ya = a.getReal(out)
b.setFMUstate(b.deSerializeFMUstate(data))
for i in range(50, 100): b.doStep(i * 1e-4, 1e-4)
print("SAME", b.getReal(out) == ya, bytes(data[:18]))
"""


@pytest.mark.parametrize("name", FMUS)
def test_serialized_state_moves_to_another_instance(fmu_paths, name):
    proc = child(STATE_RT, fmu_paths[name], name)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "SAME True b'GEARTE-FMUSTATE/1\\n'" in proc.stdout, proc.stdout
