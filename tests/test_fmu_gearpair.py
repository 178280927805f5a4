"""GearPair.fmu: model description, runs in fmpy, reset, instances, FMU state, bundled physics,
reference result, README table.

Host-behaviour tests with bad parameters and inputs (subprocesses, fmpy and libcosimpy) are in
test_fmu_hosts.py. Operating point unless stated: table2, 600 rpm, 10 N·m in, balanced load.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

OMEGA = 2 * math.pi * 10.0
TAU_IN = 10.0
TAU_LOAD = TAU_IN * 48 / 19
H = 1e-4
PPM = 20   # points_per_mesh for tests of FMI behaviour: fast initialisation (default 100)

CONTRACT_INPUTS = {"tau_in": "N.m", "tau_load": "N.m"}
CONTRACT_OUTPUTS = {
    "omega_in": "rad/s", "omega_out": "rad/s", "theta_in": "rad", "theta_out": "rad", "TE": "m",
    "DTE": "m", "TE_angle": "rad", "x_p": "m", "y_p": "m", "x_g": "m", "y_g": "m", "ax_p": "m/s2",
    "ay_p": "m/s2", "ax_g": "m/s2", "ay_g": "m/s2", "k_mesh": "N/m", "F_mesh": "N",
    "theta_p": "rad", "theta_g": "rad", "omega_p": "rad/s", "omega_g": "rad/s",
    "F_bx_p": "N", "F_by_p": "N", "F_bx_g": "N", "F_by_g": "N", "a_housing": "m/s2",
    "contact": None,          # Integer: 1 drive flank, 0 separated, -1 back flank
}
GEOMETRY_PARAMETERS = ("module", "z_p", "z_g", "pressure_angle", "addendum_coef", "clearance_coef",
                       "width_p", "width_g", "bore_radius_p", "bore_radius_g", "E", "nu", "density",
                       "I_p", "I_g", "m_p", "m_g", "k_bearing", "c_bearing")


@pytest.fixture(scope="module")
def gearpair_fmu(fmu_paths) -> Path:
    return fmu_paths["GearPair"]


@pytest.fixture(scope="module")
def md(gearpair_fmu):
    return read_model_description(str(gearpair_fmu))


@pytest.fixture(scope="module")
def unzipdir(gearpair_fmu, tmp_path_factory):
    return extract(str(gearpair_fmu), unzipdir=str(tmp_path_factory.mktemp("GearPair")))


class Instance:
    """A GearPair instance driven step by step through fmpy's FMU2Slave."""

    def __init__(self, md, unzipdir, name="gear", logging=False):
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.out = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.vout = [self.vr[n] for n in self.out]
        self.vin = [self.vr["tau_in"], self.vr["tau_load"]]
        self.s = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                           modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.s.instantiate(loggingOn=logging)
        self.t = 0.0

    def set(self, **values):
        for k, v in values.items():
            kind = self.types[k]
            setter = {"Real": self.s.setReal, "Integer": self.s.setInteger, "String": self.s.setString,
                      "Boolean": self.s.setBoolean}[kind]
            setter([self.vr[k]], [v])

    def initialise(self, tau_in=TAU_IN, tau_load=TAU_LOAD, **params):
        self.s.setupExperiment(startTime=0.0)
        self.s.enterInitializationMode()
        self.set(**{"omega_in_start": OMEGA, "points_per_mesh": PPM, **params})
        self.s.setReal(self.vin, [tau_in, tau_load])
        self.s.exitInitializationMode()
        self.t = 0.0
        return self

    def outputs(self) -> np.ndarray:
        return np.array(self.s.getReal(self.vout))

    def run(self, n, tau_in=TAU_IN, tau_load=TAU_LOAD) -> np.ndarray:
        rows = np.empty((n, len(self.vout)))
        for i in range(n):
            self.s.setReal(self.vin, [tau_in, tau_load])
            self.s.doStep(self.t, H)
            self.t += H
            rows[i] = self.s.getReal(self.vout)
        return rows

    def col(self, rows, name):
        return rows[:, self.out.index(name)]

    def close(self):
        self.s.terminate()
        self.s.freeInstance()


# ---- model description -------------------------------------------------------------------------
def test_fmpy_validate_reports_no_problems(gearpair_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(gearpair_fmu)) == []


def test_model_description_follows_the_contract(md):
    by_name = {v.name: v for v in md.modelVariables}
    for name, unit in CONTRACT_INPUTS.items():
        v = by_name[name]
        assert (v.causality, v.type, v.unit) == ("input", "Real", unit)
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [v.name for v in outputs] == list(CONTRACT_OUTPUTS)
    for v in outputs:
        assert v.unit == CONTRACT_OUTPUTS[v.name] and v.description
    for name in ("preset", "fault"):
        assert by_name[name].type == "String" and by_name[name].causality == "parameter"
    assert by_name["preset"].start == "table2" and by_name["fault"].start == "healthy"
    for name in ("omega_in_start", "mu", "zeta_mesh") + GEOMETRY_PARAMETERS:
        v = by_name[name]
        assert v.causality == "parameter" and v.variability == "fixed" and v.description
        assert v.min is not None and v.max is not None, name
    for name in GEOMETRY_PARAMETERS:  # the 0 = from preset convention, with both presets' values
        v = by_name[name]
        assert float(v.start) == 0 and "0 = from preset" in v.description and "rig:" in v.description
    assert by_name["omega_in_start"].unit == "rad/s"
    assert by_name["module"].unit == "m" and by_name["E"].unit == "Pa"
    assert float(md.defaultExperiment.stepSize) == pytest.approx(1e-4)
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


# ---- running -----------------------------------------------------------------------------------
def test_runs_in_simulate_fmu_with_constant_inputs(gearpair_fmu):
    res = fmpy.simulate_fmu(str(gearpair_fmu), stop_time=0.02, output_interval=1e-4,
                            start_values={"tau_in": TAU_IN, "tau_load": TAU_LOAD,
                                          "omega_in_start": OMEGA, "points_per_mesh": PPM})
    assert len(res) == 201
    assert np.allclose(np.diff(res["time"]), 1e-4)
    for name in CONTRACT_OUTPUTS:
        assert np.all(np.isfinite(res[name])), name
    # a loaded pair at constant speed: teeth compressed, speeds near the start speed and the ratio
    assert np.all(res["TE"] > 0) and np.all(res["k_mesh"] > 0) and np.all(res["F_mesh"] > 0)
    assert np.allclose(res["omega_in"], OMEGA, rtol=0.02)
    assert np.allclose(res["omega_out"], OMEGA * 19 / 48, rtol=0.02)
    # TE ~ mesh force / stiffness, the force carrying the input torque (Rb1 = r1 cos 20 deg)
    rb1 = 3.175e-3 * 19 / 2 * math.cos(math.radians(20))
    assert np.median(res["F_mesh"]) == pytest.approx(TAU_IN / rb1, rel=0.1)


def test_reset_then_rerun_reproduces_the_first_run_exactly(md, unzipdir):
    g = Instance(md, unzipdir)
    first = g.initialise(fault="crack:50").run(300)
    g.s.reset()
    second = g.initialise(fault="crack:50").run(300)
    # bit-equal: reset and the same inputs repeat the same operations in the same process
    g.close()
    assert np.array_equal(first, second)


def test_two_instances_with_different_faults_are_independent(md, unzipdir):
    solo = {}
    for fault in ("healthy", "crack:50"):
        g = Instance(md, unzipdir, name=f"solo-{fault}").initialise(fault=fault)
        solo[fault] = g.run(400)
        g.close()
    a = Instance(md, unzipdir, name="a").initialise(fault="healthy")
    b = Instance(md, unzipdir, name="b").initialise(fault="crack:50")
    ra, rb = np.empty_like(solo["healthy"]), np.empty_like(solo["crack:50"])
    for i in range(400):  # interleaved, step by step
        ra[i] = a.run(1)[0]
        rb[i] = b.run(1)[0]
    a.close()
    b.close()
    # bit-equal: each instance's own state, stepped by the same operations, interleaved or not
    assert np.array_equal(ra, solo["healthy"]) and np.array_equal(rb, solo["crack:50"])
    k = a.out.index("k_mesh")
    assert ra[:, k].min() < ra[:, k].max()                   # time-varying stiffness
    assert rb[:, k].min() < ra[:, k].min()                   # the crack softens a mesh
    assert not np.array_equal(ra[:, a.out.index("TE")], rb[:, a.out.index("TE")])


def test_fmu_state_restore_and_restep_reproduces_outputs(md, unzipdir):
    g = Instance(md, unzipdir).initialise(fault="crack:50")
    g.run(137)
    state = g.s.getFMUstate()
    t_saved, y_saved = g.t, g.outputs()
    ahead = g.run(250)
    serial = g.s.serializeFMUstate(state)
    g.s.setFMUstate(state)
    g.t = t_saved
    # bit-equal: a restored FMU state is the saved numbers (serialized as exact floats)
    assert np.array_equal(g.outputs(), y_saved)
    again = g.run(250)
    assert np.array_equal(ahead, again)
    restored = g.s.deSerializeFMUstate(serial)   # a serialized copy restores the same
    g.s.setFMUstate(restored)
    g.t = t_saved
    assert np.array_equal(g.run(250), ahead)
    g.s.freeFMUstate(state)
    g.s.freeFMUstate(restored)
    g.close()


def test_zero_parameters_follow_the_preset_and_overrides_apply(md, unzipdir):
    base = Instance(md, unzipdir, "base").initialise()
    wide = Instance(md, unzipdir, "wide").initialise(width_p=0.032, width_g=0.032)
    kb = base.col(base.run(200), "k_mesh")
    kw = wide.col(wide.run(200), "k_mesh")
    base.close()
    wide.close()
    assert np.median(kw) / np.median(kb) == pytest.approx(2.0, rel=0.05)  # stiffness ~ face width
    rig = Instance(md, unzipdir, "rig").initialise(preset="rig", tau_load=TAU_IN * 3.0)
    rows = rig.run(100, tau_load=TAU_IN * 3.0)
    rig.close()
    assert np.allclose(rig.col(rows, "omega_out"), OMEGA / 3.0, rtol=0.02)  # rig ratio 50/150


def test_manufacturing_contact_and_preset_parameters_reach_the_model(md, unzipdir):
    """accuracy_grade / specimens give the errors' TE; the Integer contact output and the FMU state
    carry the contact state; backlash and shaft stiffness follow the -1 = preset convention."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["contact"].type == "Integer" and by_name["contact"].causality == "output"
    for name in ("accuracy_grade", "pinion_specimen", "gear_specimen", "mounting"):
        assert by_name[name].type == "Integer" and int(by_name[name].start) == 0
    for name in ("backlash", "k_shaft_in", "k_shaft_out"):
        assert float(by_name[name].start) == -1.0 and "-1 = from preset" in by_name[name].description
    kw = dict(preset="rig", tau_load=TAU_IN * 3.0)
    perfect = Instance(md, unzipdir, "perfect").initialise(**kw)
    worn = Instance(md, unzipdir, "grade7").initialise(accuracy_grade=7, pinion_specimen=3, **kw)
    rigid = Instance(md, unzipdir, "rigid").initialise(k_shaft_in=0.0, k_shaft_out=0.0, **kw)
    a = perfect.run(150, tau_load=TAU_IN * 3.0)
    b = worn.run(150, tau_load=TAU_IN * 3.0)
    c = rigid.run(150, tau_load=TAU_IN * 3.0)
    assert perfect.s.getInteger([vr["contact"]]) == [1]
    # grade 7 errors are micrometres of TE; the perfect pair's TE varies by its stiffness only
    assert np.ptp(b[:, worn.out.index("TE")]) > 2 * np.ptp(a[:, perfect.out.index("TE")])
    # the rig's couplings twist: the shaft ends differ from the bodies; rigid shafts make them equal
    i_in, i_p = perfect.out.index("theta_in"), perfect.out.index("theta_p")
    assert np.abs(a[:, i_in] - a[:, i_p]).min() > 1e-3
    # bit-equal: rigid shafts make the shaft-end outputs copies of the body states
    assert np.array_equal(c[:, i_in], c[:, i_p])
    state, t_state = worn.s.getFMUstate(), worn.t
    ahead = worn.run(100, tau_load=TAU_IN * 3.0)
    worn.s.setFMUstate(state)
    worn.t = t_state   # (the state carries the communication time: the steps go on from it)
    assert np.array_equal(worn.run(100, tau_load=TAU_IN * 3.0), ahead)
    worn.s.freeFMUstate(state)
    for g in (perfect, worn, rigid):
        g.close()
    # the housing accelerometer chain: off by default (a_housing 0), on with housing = 1
    h = Instance(md, unzipdir, "housing").initialise(housing=1)
    rows = h.run(200)
    ah = h.col(rows, "a_housing")
    assert np.all(np.isfinite(ah)) and np.std(ah) > 0
    h.close()
    assert np.all(a[:, perfect.out.index("a_housing")] == 0.0)


def test_fault_accepts_the_json_grammar(md, unzipdir):
    text = Instance(md, unzipdir, "text").initialise(fault="crack:50@2")
    js = Instance(md, unzipdir, "json").initialise(
        fault='{"faults": [{"type": "crack", "tooth": 2, "level_pct": 50}]}')
    a, b = text.run(120), js.run(120)
    text.close()
    # bit-equal: both grammars give the same fault, then the same computation
    js.close()
    assert np.array_equal(a, b)


# ---- the FMU runs the physics it carries ---------------------------------------------------------
def test_runs_its_bundled_physics(md, unzipdir):
    from gearte_fmi.loader import PRIVATE_PREFIX, private_module_name

    g = Instance(md, unzipdir)
    origin = g.s.getString([g.vr["physics_package"]])[0].decode()
    g.close()
    name, version, folder = origin.split(" ", 2)
    bundled = Path(unzipdir) / "resources" / "gearte_physics"
    # the module is the private one named by the hash of THIS FMU's bundled files
    assert name.startswith(PRIVATE_PREFIX) and name == private_module_name("gearte_physics", bundled)
    assert Path(folder).name == "gearte_physics" and Path(folder).parent.name == "resources"
    import gearte_physics  # the host's copy: another module, another folder

    assert version == gearte_physics.__version__ and gearte_physics.__name__ != name
    assert Path(gearte_physics.__file__).parent.resolve() != Path(folder).resolve()
    assert sys.modules[name].__file__ != gearte_physics.__file__


POISONED_HOST = r"""
import json, sys, types
import numpy as np

class Poison(types.ModuleType):
    def __getattr__(self, name):
        raise RuntimeError("the FMU used the HOST's gearte_physics." + name)

for name in ("gearte_physics", "gearte_physics.dynamics", "gearte_physics.presets",
             "gearte_physics.faults", "gearte_physics.stiffness", "gearte_physics.errors"):
    sys.modules[name] = Poison(name)

import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu = sys.argv[1]
md = read_model_description(fmu)
d = extract(fmu)
res = fmpy.simulate_fmu(d, stop_time=0.005, output_interval=1e-4,
                        start_values={"tau_in": 10.0, "tau_load": 10.0 * 48 / 19, "points_per_mesh": 20})
s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="GearPair", instanceName="p")
s.instantiate()
vr = {v.name: v.valueReference for v in md.modelVariables}
origin = s.getString([vr["physics_package"]])[0].decode()
s.freeInstance()
import shutil
shutil.rmtree(d, ignore_errors=True)
print(json.dumps({"rows": len(res), "finite": bool(np.isfinite(res["TE"]).all()), "origin": origin,
                  "extracted": [str(d)], "poisoned": type(sys.modules["gearte_physics"]).__name__}))
"""


def test_runs_its_bundled_physics_when_the_host_copy_is_poisoned(gearpair_fmu):
    proc = subprocess.run([sys.executable, "-c", POISONED_HOST, str(gearpair_fmu)], capture_output=True,
                          text=True, timeout=120, env=dict(os.environ, GEARTE_FMI_STDERR="0"))
    assert proc.returncode == 0, proc.stderr + proc.stdout
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["rows"] == 51 and out["finite"] and out["poisoned"] == "Poison"
    name, _, folder = out["origin"].split(" ", 2)
    assert name.startswith("_gearte_bundled_")
    assert Path(folder).resolve() in {(Path(d) / "resources" / "gearte_physics").resolve()
                                      for d in out["extracted"]}


def _write_package(root: Path, version: str, body: str = "from .sub import VALUE\n") -> Path:
    pkg = root / "pkg_under_test"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(f"__version__ = {version!r}\n" + body)
    (pkg / "sub.py").write_text(f"VALUE = {version!r}\n")
    return root


def test_loader_gives_each_bundled_copy_its_own_module(tmp_path):
    from gearte_fmi.loader import load_bundled

    a = load_bundled("pkg_under_test", _write_package(tmp_path / "a", "a"))
    b = load_bundled("pkg_under_test", _write_package(tmp_path / "b", "b"))
    assert (a.__version__, a.sub.VALUE, b.__version__, b.sub.VALUE) == ("a", "a", "b", "b")
    assert a.__name__ != b.__name__ and "pkg_under_test" not in sys.modules   # public name unused
    same = load_bundled("pkg_under_test", _write_package(tmp_path / "a2", "a"))   # identical bytes
    assert same is a


def test_loader_loads_late_submodules_from_a_live_identical_copy(tmp_path):
    import shutil

    from gearte_fmi.loader import load_bundled

    def package(root):
        root = _write_package(root, "late", body="")
        (root / "pkg_under_test" / "extra.py").write_text("X = 1\n")
        return root

    first = load_bundled("pkg_under_test", package(tmp_path / "first"))     # without "extra"
    shutil.rmtree(tmp_path / "first")                                       # the host deleted it
    again = load_bundled("pkg_under_test", package(tmp_path / "second"), submodules=("extra",))
    assert again is first and again.extra.X == 1


def test_loader_refuses_a_package_that_imports_itself_by_its_public_name(tmp_path):
    from gearte_fmi.loader import load_bundled

    root = _write_package(tmp_path / "c", "c", body="import pkg_under_test.sub\n")
    sys.path.insert(0, str(root))
    try:
        with pytest.raises(ImportError, match="relative imports"):
            load_bundled("pkg_under_test", root)
    finally:
        sys.path.remove(str(root))
        for k in [k for k in sys.modules if k.startswith("pkg_under_test")]:
            del sys.modules[k]


def test_build_all_skips_unchanged_sources(fmu_paths):
    import gearte_build as build_fmu

    if os.environ.get("GEARTE_FMU_DIR"):
        pytest.skip("prebuilt FMUs")
    fmu = Path(fmu_paths["GearPair"])
    before = fmu.stat().st_mtime_ns
    assert build_fmu.is_up_to_date(build_fmu.SLAVES[0], fmu.parent)
    again = build_fmu.build_all(fmu.parent)
    assert again["GearPair"] == fmu and fmu.stat().st_mtime_ns == before


# ---- reference result (Reference-FMUs manner) ----------------------------------------------------
def _load_generate():
    import importlib.util

    spec = importlib.util.spec_from_file_location("gearte_reference_generate", ROOT / "reference" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def reference_runs(gearpair_fmu):
    """case -> (generate module, reference CSV as a structured array, FMU result)."""
    gen = _load_generate()
    out = {}
    for case, exp in gen.EXPERIMENTS.items():
        ref = np.genfromtxt(ROOT / "reference" / "GearPair" / f"GearPair_{case}_ref.csv", delimiter=",",
                            names=True)
        res = fmpy.simulate_fmu(str(gearpair_fmu), stop_time=exp["stop_time"], output_interval=1e-4,
                                start_values=exp["start_values"])
        out[case] = (gen, ref, res)
    return out


def _check_against_reference(gen, ref, res, names):
    assert len(res) == len(ref) and np.allclose(res["time"], ref["time"], atol=1e-9)
    bad = []
    for name in names:
        tol = gen.TOLERANCES[name]
        err = float(np.abs(res[name] - ref[name]).max())
        allowed = tol["rel"] * max(float(np.abs(ref[name]).max()), tol["floor"])
        if not err <= allowed:
            bad.append(f"{name}: max |FMU - reference| = {err:.3g}, allowed {allowed:.3g}")
    assert not bad, "; ".join(bad)


@pytest.mark.parametrize("case", ["healthy", "crack50"])
def test_matches_the_reference_result(reference_runs, case):
    gen, ref, res = reference_runs[case]
    assert tuple(ref.dtype.names[1:]) == tuple(CONTRACT_OUTPUTS)
    _check_against_reference(gen, ref, res, [n for n in CONTRACT_OUTPUTS if n not in gen.ACCELERATIONS])


@pytest.mark.parametrize("case", [
    "healthy",
    "crack50",
])
def test_accelerations_match_the_reference_result(reference_runs, case):
    gen, ref, res = reference_runs[case]
    _check_against_reference(gen, ref, res, gen.ACCELERATIONS)


# ---- docs/fmu.md -------------------------------------------------------------------------------
def test_docs_variable_table_is_generated_from_the_fmu(gearpair_fmu):
    import gearte_build as build_fmu

    table = build_fmu.variables_markdown(gearpair_fmu)
    page = (ROOT / "docs" / "fmu.md").read_text()
    assert table in page, "docs/fmu.md's GearPair table is stale: run python build_fmu.py --readme"
