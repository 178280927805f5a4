"""The master's C step loop (`cosim.rig_loop`, ``libgearte_rigloop.so``) against its Python loop.

Both loops execute one plan (`cosim.master.Master.step_plan`) and make the same FMI calls with the
same arguments in the same order; the FMUs do all the arithmetic and are deterministic, so the record
arrays must be equal bit for bit (not within a tolerance: any difference is a different call
sequence). Checked on the pythonfmu rig and on the rig with the native FMUs that exist, every output
recorded (Real and Integer), and on an FMU that fails in the middle of a run: both loops stop in the
same step at the same component, with the same message (step, FMU, its log), and the same rows filled.
"""

import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest
from fmpy import read_model_description

from cosim import master, rig_loop
from cosim.rig import rig_parameters
from cosim.ssp import extract_ssp

pytestmark = pytest.mark.skipif(rig_loop.load_library()[0] is None,
                                reason=f"the C rig loop does not load here: {rig_loop.load_library()[1]}")


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory, fmu_dir):
    from cosim.cli import main

    out = tmp_path_factory.mktemp("native")
    assert main(["build-fmu", "--native", "--out", str(out)]) == 0
    return out


def _run(topology, fmus, loop, n_steps, coupling="gauss-seidel", **params):
    with master.Master(topology, fmus, parameters=params, loop=loop, coupling=coupling) as m:
        assert m.loop == loop
        m.initialise()
        rec = m.run(n_steps).copy()
        return rec, m._irec.copy(), m.time_s


@pytest.mark.parametrize("which", ["pythonfmu", "native"])
def test_c_loop_gives_the_python_loops_arrays_bit_for_bit(which, fmu_dir, native_dir):
    folder = fmu_dir if which == "pythonfmu" else native_dir
    topology, fmus = extract_ssp(folder / "GearRig.ssp")
    params = rig_parameters(fault="crack", load_Nm=10.0, housing=1)
    py = _run(topology, fmus, "python", 600, **params)
    c = _run(topology, fmus, "c", 600, **params)
    assert py[0].shape == c[0].shape and py[0].shape[1] > 20 and py[1].shape[1] >= 1   # every output
    assert np.array_equal(py[0], c[0]), np.argwhere(py[0] != c[0])[:5]
    assert np.array_equal(py[1], c[1])
    assert py[2] == c[2]
    assert np.std(c[0][100:, 0]) > 0       # a real run, not zeros


def test_c_loop_gives_the_python_loops_arrays_under_jacobi_coupling(fmu_dir):
    """Jacobi: every input from the step's start row (the plan's runs all read row k)."""
    topology, fmus = extract_ssp(fmu_dir / "GearRig.ssp")
    params = rig_parameters(fault="broken", load_Nm=10.0)
    py = _run(topology, fmus, "python", 200, coupling="jacobi", **params)
    c = _run(topology, fmus, "c", 200, coupling="jacobi", **params)
    gs = _run(topology, fmus, "c", 200, **params)
    assert np.array_equal(py[0], c[0]) and np.array_equal(py[1], c[1])
    assert not np.array_equal(c[0], gs[0])          # the coupling does change the run


def test_c_loop_chunks_give_the_same_arrays(fmu_dir, monkeypatch):
    """Chunks of 7 steps (the C call returns to Python between them) change nothing."""
    topology, fmus = extract_ssp(fmu_dir / "GearRig.ssp")
    params = rig_parameters(fault="pitting", load_Nm=5.0)
    whole = _run(topology, fmus, "c", 50, **params)
    monkeypatch.setattr(rig_loop, "CHUNK_STEPS", 7)
    chunked = _run(topology, fmus, "c", 50, **params)
    assert np.array_equal(whole[0], chunked[0]) and np.array_equal(whole[1], chunked[1])


def _failing_brake(tmp_path, brake_fmu, fail_step, h):
    """A pythonfmu FMU with the brake's variables that logs an error and fails the step from t = fail_step h."""
    md = read_model_description(str(brake_fmu))
    lines = ["from pythonfmu import Fmi2Slave, Real, Integer, Boolean",
             "from pythonfmu.enums import Fmi2Causality as C, Fmi2Variability as V, Fmi2Initial as I, Fmi2Status",
             "class FailingBrake(Fmi2Slave):",
             "    def __init__(self, **kw):",
             "        super().__init__(**kw)"]
    for v in md.modelVariables:
        convert = {"Real": float, "Integer": int, "Boolean": lambda x: str(x).lower() in ("true", "1")}[v.type]
        lines.append(f"        self.{v.name} = {convert(0 if v.start in (None, '') else v.start)!r}")
        var = v.variability or ("fixed" if v.causality == "parameter" else "continuous")
        extra = ", initial=I.exact" if v.causality == "output" else ""
        lines.append(f"        self.register_variable({v.type}({v.name!r}, causality=C.{v.causality}, "
                     f"variability=V.{var}{extra}))")
    lines += ["    def do_step(self, t, h):",
              f"        if t >= {fail_step * h - h / 2!r}:",
              "            self.log(f'brake burnt out at t = {t:.6g} s', Fmi2Status.error)",
              "            return False",
              "        self.tau = self.torque_Nm",
              "        return True"]
    script = tmp_path / "FailingBrake.py"
    script.write_text("\n".join(lines) + "\n")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(tmp_path)],
                   check=True, capture_output=True, text=True)
    return tmp_path / "FailingBrake.fmu"


def test_an_fmu_error_stops_both_loops_in_the_same_step_with_the_same_message(fmu_dir, tmp_path):
    topology, fmus = extract_ssp(fmu_dir / "GearRig.ssp")
    h = topology.step_s
    fmus = dict(fmus, brake=_failing_brake(tmp_path, fmus["brake"], 5, h))
    params = rig_parameters(load_Nm=2.0)
    outcome = {}
    for loop in ("python", "c"):
        with master.Master(topology, fmus, parameters=params, loop=loop) as m:
            m.initialise()
            with pytest.raises(master.FMUStepError) as err:
                m.run(20)
            outcome[loop] = str(err.value)
    text = outcome["c"]
    assert text == outcome["python"]
    assert "brake (FailingBrake) returned fmi2Discard in the step from t = 0.0005 s (step 5," in text
    assert "brake burnt out at t = 0.0005 s" in text          # the FMU's logger message


def test_loop_switch_argument_environment_and_refusal(fmu_dir, monkeypatch):
    topology, fmus = extract_ssp(fmu_dir / "GearRig.ssp")
    monkeypatch.setenv(rig_loop.LOOP_ENV, "python")
    assert rig_loop.resolve_loop() == "python" and rig_loop.resolve_loop("c") == "c"
    monkeypatch.setenv(rig_loop.LOOP_ENV, "C ")
    assert rig_loop.resolve_loop() == "c"
    monkeypatch.delenv(rig_loop.LOOP_ENV)
    assert rig_loop.resolve_loop() == "c"
    monkeypatch.setenv(rig_loop.LOOP_ENV, "fortran")
    with pytest.raises(ValueError, match=r"GEARTE_RIG_LOOP='fortran': the master's step loop must be one of c, python"):
        master.Master(topology, fmus)
    with pytest.raises(ValueError, match=r"loop='fast': .* one of c, python"):
        master.Master(topology, fmus, loop="fast")



def test_batch_refuses_a_bad_loop_variable_before_writing(fmu_dir, tmp_path, monkeypatch, capsys):
    """GEARTE_RIG_LOOP is read by every worker: a bad value is one line, exit 2, no dataset folder
    (it once failed every scenario into a manifest of failures, exit 1)."""
    from cosim.cli import main

    grid = tmp_path / "g.toml"
    grid.write_text('fault = "healthy"\nspeed_rpm = 600\nload_Nm = 1\nduration_s = 0.01\n')
    monkeypatch.setenv(rig_loop.LOOP_ENV, "fortran")
    out = tmp_path / "ds"
    assert main(["batch", "--grid", str(grid), "--out", str(out), "--fmu-dir", str(fmu_dir), "--workers", "1",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "GEARTE_RIG_LOOP='fortran': the master's step loop must be one of c, python" in err
    assert not out.exists()

def test_without_the_library_the_python_loop_runs_with_one_warning(tmp_path):
    """A process where the library is missing: the master warns once, says why, and runs Python."""
    code = textwrap.dedent(f"""
        import warnings
        from pathlib import Path
        from cosim import rig_loop
        rig_loop.library_path = lambda: Path({str(tmp_path / 'nowhere.so')!r})
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            print(rig_loop.resolve_loop(), rig_loop.resolve_loop("c"), len(w))
            print(w[0].message)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[0] == "python python 1"
    assert "the C rig loop (libgearte_rigloop.so) is not used" in out[1] and "nowhere.so is missing" in out[1]
    assert "GEARTE_RIG_LOOP=python" in out[1]


def test_c_loop_refuses_a_plan_that_does_not_fit_its_arrays():
    plan = rig_loop.StepPlan((rig_loop.ComponentPlan("x", ((0, 3, (1, 2)),), 0, (5,), 0, ()),))
    rec, irec = np.zeros((4, 4)), np.zeros((4, 1), dtype=np.int32)
    with pytest.raises(ValueError, match="input run .* outside the record's 4 columns"):
        rig_loop.CLoop(plan, [(1, 1, 1, 1, 1)], rec, irec)
    with pytest.raises(ValueError, match="rec must be a C-contiguous 2-D float64 array"):
        rig_loop.CLoop(plan, [(1, 1, 1, 1, 1)], rec[:, ::2], irec)
    with pytest.raises(ValueError, match="NULL"):
        rig_loop.CLoop(rig_loop.StepPlan((rig_loop.ComponentPlan("x", (), 0, (5,), 0, ()),)),
                       [(0, 1, 1, 1, 1)], rec, irec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loop = rig_loop.CLoop(rig_loop.StepPlan((rig_loop.ComponentPlan("x", (), 0, (), 0, ()),)),
                              [(1, 1, 1, 1, 1)], rec, irec)
    with pytest.raises(ValueError, match="do not fit a record of 4 rows"):
        loop.run(0, 4, 0.0, 1e-4)


def test_under_sanitize_check_the_sanitized_loop_and_rig_fmu_run():
    """sanitize_check.sh puts an ASan/UBSan copy of gearte_native first: the loop and GearRig.fmu's
    binary must come from it (else the check would test the committed builds)."""
    import os
    from pathlib import Path

    from cosim import rig_fmu

    where = os.environ.get("GEARTE_SANITIZED_NATIVE")
    if not where:
        pytest.skip("not under fmu_src/gearte_native/sanitize_check.sh")
    root = Path(where).resolve()
    assert root in rig_loop.library_path().parents and root in rig_fmu.binary_path().parents
