"""One line for every bad input: exit status 2, one line on stderr, no traceback, nothing written.

Each case the issue lists (and the output paths of every command) is checked before any work starts.
"""

import json
import os
from pathlib import Path

import pytest

from cosim.cli import main as cosim_main

SYNTH = "cosim.batch:synthetic_rig"
AS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _fails_in_one_line(capsys, rc, *needles) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def place(tmp_path):
    """Bad output places: a missing folder, a path under a file, a folder where a file is wanted."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    ro = tmp_path / "readonly"
    ro.mkdir()
    ro.chmod(0o555)
    yield {"missing": tmp_path / "nosuch" / "deeper" / "x.csv", "under_file": tmp_path / "afile" / "x.csv",
           "folder": tmp_path / "adir", "readonly": ro / "x.csv"}
    ro.chmod(0o755)


def _kinds():
    return ["missing", "under_file", "folder",
            pytest.param("readonly", marks=pytest.mark.skipif(AS_ROOT, reason="root writes anywhere"))]


# --------------------------------------------------------------------------- stiffness
def test_stiffness_points_per_mesh_too_many(capsys):
    _fails_in_one_line(capsys, cosim_main(["stiffness", "--points-per-mesh", "1000000000"]),
                       "--points-per-mesh", "[4, 20000]", "1000000000")


def test_stiffness_fault_file_missing_c1_mm(tmp_path, capsys):
    f = tmp_path / "f.json"
    f.write_text(json.dumps({"faults": [{"type": "crack", "tooth": 3, "c2_mm": 0.0}]}))
    _fails_in_one_line(capsys, cosim_main(["stiffness", "--fault-file", str(f)]),
                       "faults[0] (crack)", "'c1_mm'")


def test_stiffness_fault_file_errors_are_in_mm(tmp_path, capsys):
    f = tmp_path / "f.json"
    f.write_text(json.dumps({"faults": [{"type": "crack", "tooth": 3, "c1_mm": 50.0}]}))
    line = _fails_in_one_line(capsys, cosim_main(["stiffness", "--preset", "table2", "--fault-file", str(f)]),
                              "c1_mm must be in (0, ", "] mm", "got 50")
    assert "0.05" not in line and " m " not in line


@pytest.mark.parametrize("option", ["--csv", "--plot"])
@pytest.mark.parametrize("kind", _kinds())
def test_stiffness_output_places(place, option, kind, capsys):
    target = place[kind]
    _fails_in_one_line(capsys, cosim_main(["stiffness", option, str(target)]), option)
    assert not (place["folder"].parent / "nosuch").exists()


# --------------------------------------------------------------------------- simulate
def test_simulate_step_too_large(tmp_path, capsys):
    """The refusal says why the step has its bound (the message lost it when the LIMITS table took over)."""
    out = tmp_path / "x.csv"
    _fails_in_one_line(capsys, cosim_main(["simulate", "--step", "1e-2", "--out", str(out)]),
                       "--step must be in [1e-06, 0.001] s (the rig's coupling diverges at larger steps), got 0.01")
    assert not out.exists()


@pytest.mark.parametrize("option", ["--out", "--plot"])
@pytest.mark.parametrize("kind", ["under_file", "folder",
                                  pytest.param("readonly", marks=pytest.mark.skipif(AS_ROOT, reason="root"))])
def test_simulate_output_places(place, tmp_path, option, kind, capsys):
    argv = ["simulate", "--duration", "0.01", "--out", str(tmp_path / "ok.csv"), option, str(place[kind])]
    _fails_in_one_line(capsys, cosim_main(argv), option)
    assert not (tmp_path / "ok.csv").exists()


def test_simulate_load_beyond_the_rig(tmp_path, capsys):
    _fails_in_one_line(capsys, cosim_main(["simulate", "--load-nm", "1000", "--out", str(tmp_path / "x.csv")]),
                       "--load-nm must be <= 35.7 N·m")


# --------------------------------------------------------------------------- batch
def _grid_file(tmp_path, text='fault = "healthy"\nspeed_rpm = 600\nduration_s = 0.1\n') -> Path:
    g = tmp_path / "grid.toml"
    g.write_text(text)
    return g


def test_batch_unknown_scenario_function(tmp_path, capsys):
    out = tmp_path / "D"
    _fails_in_one_line(capsys, cosim_main(["batch", "--grid", str(_grid_file(tmp_path)), "--out", str(out),
                                           "--scenario", "nosuch:fn"]), "nosuch")
    assert not out.exists()


def test_batch_load_beyond_the_rig_fails_before_running(tmp_path, capsys):
    g = _grid_file(tmp_path, 'fault = "healthy"\nspeed_rpm = 600\nload_Nm = [10, 1000]\nduration_s = 0.1\n')
    out = tmp_path / "D"
    _fails_in_one_line(capsys, cosim_main(["batch", "--grid", str(g), "--out", str(out), "--scenario", SYNTH]),
                       "load_Nm must be <=", "got 1000")
    assert not out.exists()


def test_batch_step_too_large_says_why(tmp_path, capsys):
    g = _grid_file(tmp_path, 'fault = "healthy"\nspeed_rpm = 600\nduration_s = 0.1\n[options]\nstep_s = 0.01\n')
    out = tmp_path / "D"
    _fails_in_one_line(capsys, cosim_main(["batch", "--grid", str(g), "--out", str(out), "--scenario", SYNTH]),
                       "options.step_s must be in [1e-06, 0.001] s (the rig's coupling diverges at larger steps), "
                       "got 0.01")
    assert not out.exists()


def test_batch_a_bad_grid_is_one_line_with_every_problem(tmp_path, capsys):
    g = _grid_file(tmp_path, 'fault = "crak"\nspeed_rpm = -1\n')
    _fails_in_one_line(capsys, cosim_main(["batch", "--grid", str(g), "--out", str(tmp_path / "D")]),
                       "crak", "speed_rpm")


@pytest.mark.parametrize("kind", ["under_file",
                                  pytest.param("readonly", marks=pytest.mark.skipif(AS_ROOT, reason="root"))])
def test_batch_output_places(place, tmp_path, kind, capsys):
    out = place[kind].parent / "D" if kind == "readonly" else place[kind]
    _fails_in_one_line(capsys, cosim_main(["batch", "--grid", str(_grid_file(tmp_path)), "--out", str(out),
                                           "--scenario", SYNTH]), "out")


def test_batch_unreachable_scheduler(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "D"
    _fails_in_one_line(capsys, cosim_main(["batch", "--grid", str(_grid_file(tmp_path)), "--out", str(out),
                                           "--scenario", SYNTH, "--scheduler", "tcp://127.0.0.1:1",
                                           "--connect-timeout", "2"]),
                       "scheduler tcp://127.0.0.1:1 is unreachable")
    assert not out.exists()


def test_batch_scheduler_without_workers_gives_up_instead_of_hanging(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "D"
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        rc = cosim_main(["batch", "--grid", str(_grid_file(tmp_path)), "--out", str(out), "--scenario", SYNTH,
                         "--scheduler", cluster.scheduler_address, "--worker-timeout", "2"])
    _fails_in_one_line(capsys, rc, "has no worker after 2 s")
    assert not out.exists()


# --------------------------------------------------------------------------- gear-classify
@pytest.fixture(scope="module")
def model(tmp_path_factory):
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from classifier.cli import main

    from classifier_fixtures import two_class_dataset

    root = tmp_path_factory.mktemp("bad_input")
    data = two_class_dataset(root / "data", duration_s=1.0, difference=5.0)
    assert main(["train", "--data", str(data), "--window", "500", "--per-class", "20", "--epochs", "1",
                 "--out", str(root / "model")]) == 0
    return data, root / "model"


def test_train_out_under_a_file_fails_before_training(model, place, capsys):
    from classifier.cli import main

    data, _ = model
    capsys.readouterr()
    rc = main(["train", "--data", str(data), "--window", "500", "--per-class", "20", "--epochs", "1",
               "--out", str(place["under_file"])])
    _fails_in_one_line(capsys, rc, "--out", "is not a folder")
    assert capsys.readouterr().out == ""   # nothing trained


@pytest.mark.parametrize("kind", _kinds())
def test_predict_out_places(model, place, kind, capsys):
    from classifier.cli import main

    data, m = model
    capsys.readouterr()
    _fails_in_one_line(capsys, main(["predict", "--model", str(m), "--data", str(data), "--out",
                                     str(place[kind])]), "--out")


def test_predict_with_a_config_missing_a_key(model, tmp_path, capsys):
    import shutil

    from classifier.cli import main

    data, m = model
    bad = tmp_path / "m"
    shutil.copytree(m, bad)
    conf = json.loads((bad / "config.json").read_text())
    del conf["normalisation"]
    (bad / "config.json").write_text(json.dumps(conf))
    capsys.readouterr()
    _fails_in_one_line(capsys, main(["predict", "--model", str(bad), "--data", str(data), "--out",
                                     str(tmp_path / "p.csv")]), "config.json", "normalisation")
    assert not (tmp_path / "p.csv").exists()


def test_predict_with_a_weights_file_that_is_not_a_model(model, tmp_path, capsys):
    import hashlib
    import shutil

    from classifier.cli import main

    data, m = model
    bad = tmp_path / "m"
    shutil.copytree(m, bad)
    junk = b"not a torch file at all\n" * 10
    (bad / "weights.pt").write_bytes(junk)
    conf = json.loads((bad / "config.json").read_text())
    conf["weights_sha256"] = hashlib.sha256(junk).hexdigest()   # checksum fine, content not a model
    (bad / "config.json").write_text(json.dumps(conf))
    capsys.readouterr()
    _fails_in_one_line(capsys, main(["predict", "--model", str(bad), "--data", str(data), "--out",
                                     str(tmp_path / "p.csv")]), "weights.pt", "not a saved Table 4 network")
    assert not (tmp_path / "p.csv").exists()


# --------------------------------------------------------------------------- help
def test_gear_cosim_help_is_whole_sentences(capsys):
    import argparse

    from cosim.cli import DESCRIPTION, SUBCOMMANDS, build_parser

    with pytest.raises(SystemExit):
        cosim_main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert DESCRIPTION in text
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help for a in sub._choices_actions}
    assert set(helps) == set(SUBCOMMANDS)
    for name, h in helps.items():
        assert h[0].isupper() and h.endswith(".") and " ".join(h.split()) in text, (name, h)


def test_the_rig_runs_at_its_load_limit_and_refuses_beyond(fmu_dir):
    """The limit the grid and simulate check is the one the FMUs enforce: at it the rig runs (the
    servo then carries load x Z1/Z2 plus the residual drag, exactly its torque limit)."""
    from gearte_physics.powder_brake import PowderBrakeParameters
    from gearte_physics.servo_motor import ServoMotorParameters

    from cosim.rig import simulate_rig
    from cosim.ssp import RIG_RESIDUAL_DRAG_NM, preset_ratio

    limit = min(PowderBrakeParameters().torque_max_Nm,
                ServoMotorParameters().torque_limit_Nm / preset_ratio("rig") - RIG_RESIDUAL_DRAG_NM)
    out = simulate_rig(load_Nm=limit, duration_s=0.01, settle_s=0.0, fmu_dir=fmu_dir, record=["omega_in"])
    assert out["omega_in"].size == 100
    with pytest.raises(ValueError, match="load_Nm must be <="):
        simulate_rig(load_Nm=limit * 1.001, duration_s=0.01, settle_s=0.0, fmu_dir=fmu_dir)


@pytest.mark.parametrize("scenario, words", [("nosuch_mod_x:fn", ["--scenario", "'nosuch_mod_x' cannot be imported"]),
                                             ("cosim.batch:nosuch", ["--scenario", "no function 'nosuch'"]),
                                             ("cosim.batch", ["--scenario", "'module:function'"])])
def test_experiment_with_a_bad_scenario_fails_before_the_batch(tmp_path, monkeypatch, capsys, scenario, words):
    # it was exit 1 after the pinion draw, with the batch's stdout glued to its error, leaving the
    # dataset folder and its grid behind
    from classifier.cli import main

    monkeypatch.chdir(tmp_path)
    rc = main(["experiment", "table6", "--quick", "--scenario", scenario, "--data-out", "D", "--out", "R"])
    _fails_in_one_line(capsys, rc, *words)
    assert sorted(os.listdir(tmp_path)) == []


def test_the_limits_module_examples_hold():
    """`cosim.limits`' docstring examples are the refusals the CLIs print (step with its reason, a fault as --fault)."""
    import doctest

    import cosim.limits

    assert doctest.testmod(cosim.limits).failed == 0
