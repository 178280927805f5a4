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
    """Bad output places: a missing folder, a path under a file, a folder where a file is wanted, a
    path written as a folder's (a trailing slash, which `Path` drops: the file was written as ``newdir``)."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    ro = tmp_path / "readonly"
    ro.mkdir()
    ro.chmod(0o555)
    yield {"missing": tmp_path / "nosuch" / "deeper" / "x.csv", "under_file": tmp_path / "afile" / "x.csv",
           "folder": tmp_path / "adir", "readonly": ro / "x.csv", "slash": str(tmp_path / "newdir") + os.sep}
    ro.chmod(0o755)


def _kinds():
    return ["missing", "under_file", "folder", "slash",
            pytest.param("readonly", marks=pytest.mark.skipif(AS_ROOT, reason="root writes anywhere"))]


# --------------------------------------------------------------------------- stiffness
def test_stiffness_points_per_mesh_too_many(capsys):
    _fails_in_one_line(capsys, cosim_main(["stiffness", "--points-per-mesh", "1000000000"]),
                       "--points-per-mesh", "[4, 20000]", "1000000000")


def test_stiffness_fault_file_missing_c1_mm(tmp_path, capsys):
    f = tmp_path / "f.json"
    f.write_text(json.dumps({"faults": [{"type": "crack", "tooth": 3, "c2_mm": 0.0}]}))
    _fails_in_one_line(capsys, cosim_main(["stiffness", "--fault-file", str(f)]),
                       'faults[0] (crack) misses the required key "c1_mm"')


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
    assert not (place["folder"].parent / "nosuch").exists() and not (place["folder"].parent / "newdir").exists()


# --------------------------------------------------------------------------- simulate
def test_simulate_step_too_large(tmp_path, capsys):
    """The refusal says why the step has its bound (the message lost it when the LIMITS table took over)."""
    out = tmp_path / "x.csv"
    _fails_in_one_line(capsys, cosim_main(["simulate", "--step", "1e-2", "--out", str(out)]),
                       "--step must be in [1e-06, 0.001] s (the rig's coupling diverges at larger steps), got 0.01")
    assert not out.exists()


@pytest.mark.parametrize("option", ["--out", "--plot"])
@pytest.mark.parametrize("kind", ["under_file", "folder", "slash",
                                  pytest.param("readonly", marks=pytest.mark.skipif(AS_ROOT, reason="root"))])
def test_simulate_output_places(place, tmp_path, option, kind, capsys):
    argv = ["simulate", "--duration", "0.01", "--out", str(tmp_path / "ok.csv"), option, str(place[kind])]
    _fails_in_one_line(capsys, cosim_main(argv), option)
    assert not (tmp_path / "ok.csv").exists() and not (tmp_path / "newdir").exists()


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


def test_an_out_folder_given_by_a_link_or_ending_in_dotdot_is_settled_before_the_work(tmp_path):
    """`--out` is checked before the work (training, a trend) and written at its end by
    `cosim.dataset.write_new_folder`: the two must agree. A link to an empty folder passed the check and
    was refused at the end ('exists and is not a folder; it was filled while this command ran'): it is
    written into now, the link kept. A dangling link and 'x/..' (x absent: the check looked at x/.., the
    writer made x) passed the check and failed at the end, 'x' left behind: refused by the check now."""
    from cosim.dataset import write_new_folder
    from cosim.outpaths import check_output_dir

    (tmp_path / "empty").mkdir()
    (tmp_path / "link").symlink_to("empty")
    check_output_dir(tmp_path / "link", "--out", new=True)
    assert write_new_folder(tmp_path / "link", {"a.txt": b"x"}) == tmp_path / "link"
    assert (tmp_path / "link").is_symlink() and (tmp_path / "empty" / "a.txt").read_bytes() == b"x"
    with pytest.raises(ValueError, match="exists and is not empty"):     # and never over a result
        check_output_dir(tmp_path / "link", "--out", new=True)
    (tmp_path / "dangling").symlink_to("nowhere")
    with pytest.raises(ValueError, match=r"^--out .*dangling is a symbolic link to 'nowhere', which does not exist$"):
        check_output_dir(tmp_path / "dangling", "--out", new=True)
    with pytest.raises(ValueError, match=r"^--out .*x/\.\. must name the folder itself, not end in '\.\.'"):
        check_output_dir(tmp_path / "x" / "..", "--out", new=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "empty", "link"]


@pytest.mark.parametrize("argv, got", [
    (["demo", "--duration", "0.00099999999"], "got 0.00099999999"),   # was "must be in [0.001, ...], got 0.001"
    (["demo", "--duration", "1e-320"], "got 1e-320"),                 # was "got 9.99989e-321"
    (["simulate", "--duration", "0.00099999999"], "got 0.00099999999"),
    (["simulate", "--speed-rpm", "6000.0000000001"], "got 6000.0000000001"),
])
def test_a_value_just_outside_its_range_is_shown_with_the_digits_it_has(tmp_path, capsys, argv, got):
    """The run-length refusal (`cosim.batch.run_length_problem`) showed the duration with %g: 0.00099999999
    read "--duration must be in [0.001, 3599.8] s ..., got 0.001", its own bound. Every refusal shows the
    value as `cosim.limits.shown_number` does (%g when that is the value, else the shortest exact text)."""
    out = ["--out", str(tmp_path / ("d" if argv[0] == "demo" else "x.csv"))]
    line = _fails_in_one_line(capsys, cosim_main([*argv, *out]), "--duration" if "--duration" in argv else "--speed-rpm")
    assert line.endswith(got), line
    assert os.listdir(tmp_path) == []


def _fault_json_command(tmp_path, how: str, fault: str) -> tuple[list[str], str]:
    """(argv, the place the refusal names) of `fault` (JSON text) given the way `how` says, on preset rig:
    ``stiffness --fault-file`` (written to f.json), ``simulate --fault`` or a ``batch grid``."""
    if how == "stiffness --fault-file":
        (tmp_path / "f.json").write_text(fault)
        return (["stiffness", "--preset", "rig", "--fault-file", str(tmp_path / "f.json"),
                 "--csv", str(tmp_path / "k.csv")], f"--fault-file {tmp_path / 'f.json'}")
    if how == "simulate --fault":
        return ["simulate", "--fault", fault, "--out", str(tmp_path / "x.csv")], "--fault"
    g = _grid_file(tmp_path, f"fault = '{fault}'\nspeed_rpm = 600\nduration_s = 0.1\n")
    return ["batch", "--grid", str(g), "--out", str(tmp_path / "D"), "--scenario", SYNTH], "fault (preset rig)"


#: fault JSON oddities: (the entry's JSON, the refusal after "<where>: ") on preset rig (pinion of 50 teeth,
#: c1max 1.51907 mm); each was taken silently, refused without naming its key, or a traceback
FAULT_JSON_ODDITIES = [
    ('{"type": "crack", "tooth": 3, "c1_mm": null}',              # was "float() argument must be ... 'NoneType'"
     "faults[0].c1_mm must be a number in (0, 1.51907] mm (crack up to the centre line), got null"),
    ('{"type": "crack", "tooth": 3, "c1_mm": true}',              # was a 1 mm crack
     "faults[0].c1_mm must be a number in (0, 1.51907] mm (crack up to the centre line), got true"),
    ('{"type": "crack", "tooth": 3, "c1_mm": "1"}',
     "faults[0].c1_mm must be a number in (0, 1.51907] mm (crack up to the centre line), got \"1\""),
    ('{"type": "crack", "tooth": 3, "c1_mm": [[1]]}',
     "faults[0].c1_mm must be a number in (0, 1.51907] mm (crack up to the centre line), got [[1]]"),
    ('{"type": "crack", "tooth": 3, "c1_mm": 1e400}',             # beyond a double: Infinity
     "faults[0].c1_mm must be a finite number in (0, 1.51907] mm (crack up to the centre line), got Infinity"),
    ('{"type": "crack", "tooth": 3, "c1_mm": 1, "c2_mm": NaN}',   # was taken
     "faults[0].c2_mm must be a finite number in [0, 1.51907) mm"),
    ('{"type": "crack", "tooth": 3, "level_pct": null}', "faults[0].level_pct must be a number in (0, 100] %, got null"),
    ('{"type": "crack", "tooth": null, "c1_mm": 1}', "faults[0].tooth must be an integer in [0, 49] (pinion teeth), got null"),
    ('{"type": "pitting", "tooth": 3, "level_pct": 50.5}',        # was pitting 50
     "faults[0].level_pct must be one of 30, 50, 80 % (pitting), got 50.5"),
    ('{"type": "pitting", "tooth": 3, "pits": [{"radius_mm": null}]}',
     "faults[0].pits[0].radius_mm must be a number > 0 mm, got null"),
    ('{"type": "pitting", "tooth": 3, "pits": [{"radius_mm": 1, "count": 2.5}]}',   # was 2 pits
     "faults[0].pits[0].count must be an integer >= 1, got 2.5"),
    ('{"type": "pitting", "tooth": 3, "pits": [null]}', "faults[0].pits[0] must be an object, got null"),
    ('{"type": "crack", "tooth": 3, "c1_mm": 1, "c1_mm": 2}',     # JSON keeps the last: a 2 mm crack
     'the key "c1_mm" is given twice in one object (JSON would keep the last)'),
]


@pytest.mark.parametrize("entry, why", FAULT_JSON_ODDITIES)
@pytest.mark.parametrize("how", ["stiffness --fault-file", "simulate --fault", "batch grid"])
def test_a_fault_json_oddity_is_refused_naming_its_place_and_range_everywhere(tmp_path, capsys, how, entry, why):
    """The JSON fault form (docs/faults.md) is checked on the cosim side by one helper
    (`cosim.limits.fault_json_problem`) for the CLIs and the batch grid alike, before the fault model
    sees it: the value's place, the allowed range on the preset (the model's own, in mm) and what
    was given, as JSON; one line, exit 2, nothing written."""
    argv, where = _fault_json_command(tmp_path, how, '{"faults": [%s]}' % entry)
    before = sorted(os.listdir(tmp_path))
    line = _fails_in_one_line(capsys, cosim_main(argv), f"{where}: {why}")
    assert line.startswith(f"gear-cosim {how.split()[0]}: error: "), line
    assert sorted(os.listdir(tmp_path)) == before


#: fault JSON that the model took silently or refused in Python terms, and the refusal after "<where>: "
FAULT_JSON_SCHEMA_CASES = [
    ('{"faults": [{"type": "crack", "Tooth": 5, "level_pct": 30}]}',        # was a crack on tooth 0
     'faults[0] has the key "Tooth", not a key of a crack entry given by its level '
     '("type", "tooth", "level_pct", "inclination_deg"); did you mean "tooth"?'),
    ('{"faults": [{"type": "crack", "tooth": 3, "level_pct": 30}], "Faults": []}',   # was taken
     'the object has the key "Faults", not a key of the fault form'),
    ('{"faults": [{"type": "broken", "tooth": 1}, {"type": "crack", "tooth": 3, "level_pc": 30}]}',  # blamed faults[0]
     'faults[1] has the key "level_pc", not a key of a crack entry'),
    ('{"faults": [{"type": "broken", "tooth": 2, "level_pct": 30}]}', 'faults[0] has the key "level_pct", not a key of a broken entry'),
    ('{"faults": [{"type": "crack", "tooth": 3, "level_pct": 30, "c1_mm": 1.0}]}',   # c1_mm was ignored
     'faults[0] gives both "level_pct" and "c1_mm": a crack is given by its level or by its own sizes, not both'),
    ('{"faults": [{"type": "pitting", "tooth": 3, "pits": [{"radius_mm": 1, "Depth_mm": 0.5}]}]}',
     'faults[0].pits[0] has the key "Depth_mm", not a key of a circular pit'),
    ('{"faults": [{"TYPE": "crack", "tooth": 3, "level_pct": 30}]}',        # was "... got None"
     'faults[0] misses the required key "type" (one of "crack", "pitting", "broken")'),
    ('{"faults": [{"type": "Crack", "tooth": 3, "level_pct": 30}]}',        # was "got 'Crack'"
     'faults[0].type must be one of "crack", "pitting", "broken", got "Crack"'),
    ('{"faults": [%s]}' % ", ".join(['{"type": "crack", "tooth": 0, "level_pct": 30}'] * 2000),   # a 6 kB line
     "faults[0] and faults[1] are both on tooth 0 (one fault per tooth)"),
    ('{"faults": [{"type": "crack", "tooth": 3, "c1_mm": 1.0, "c2_mm": 0.5}]}',   # was "c1000max" and "c2_m"
     "c1_mm must be equal to c1max = 1.51907 mm when c2_mm > 0"),
]


@pytest.mark.parametrize("text, why", FAULT_JSON_SCHEMA_CASES)
@pytest.mark.parametrize("how", ["stiffness --fault-file", "simulate --fault"])
def test_a_fault_json_key_outside_the_schema_is_refused_naming_it(tmp_path, capsys, how, text, why):
    """Every key of a fault object is one the model reads (cosim.limits.FAULT_JSON_KEYS), named as JSON
    with its place and the closest known key; nothing is written."""
    argv, where = _fault_json_command(tmp_path, how, text)
    before = sorted(os.listdir(tmp_path))
    line = _fails_in_one_line(capsys, cosim_main(argv), f"{where}: {why}")
    assert len(line) < 500 and "None" not in line and "'" not in line, line
    assert sorted(os.listdir(tmp_path)) == before


def test_the_fault_json_key_table_is_the_keys_the_model_reads():
    """FAULT_JSON_KEYS holds exactly the keys gearte_physics.faults.faults_from_dict reads (its
    source: e.get("k"), e["k"], "k" in e, and the same for a pit q and the object obj)."""
    import inspect
    import re

    from gearte_physics import faults
    from cosim.limits import FAULT_JSON_KEYS

    src = inspect.getsource(faults.faults_from_dict)
    read = set(re.findall(r'\b(?:e|q|obj)(?:\.get\(|\[)"(\w+)"', src)) | set(re.findall(r'"(\w+)" in (?:e|q)\b', src))
    table = {k for keys in FAULT_JSON_KEYS.values() for k in keys}
    assert read == table, (read ^ table)


FORM = 'must be a JSON object {"faults": [...]} (a list of fault objects, '


@pytest.mark.parametrize("text, got", [
    ('{"type": "crack", "c1_mm": 1}', 'got an object with the keys "type", "c1_mm"'),   # was a Python repr
    ("{}", "got {}"),
    ('{"label": "x"}', 'got an object with the keys "label"'),
])
@pytest.mark.parametrize("how", ["stiffness --fault-file", "simulate --fault", "batch grid"])
def test_a_fault_json_of_the_wrong_form_is_told_in_json(tmp_path, capsys, how, text, got):
    """An object without "faults" is refused naming the form and what was given, as JSON (the model's
    message showed a Python dict, with the label the stiffness CLI had added from the file's name)."""
    argv, where = _fault_json_command(tmp_path, how, text)
    before = sorted(os.listdir(tmp_path))
    line = _fails_in_one_line(capsys, cosim_main(argv), f"{where} {FORM}")
    assert line.endswith(got) and "'" not in line.split(FORM)[1], line
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize("text, got", [("[1, 2]", "got [1, 2]"), ('"crack"', 'got "crack"'), ("null", "got null")])
def test_a_fault_file_that_is_no_object_is_told_in_json(tmp_path, capsys, text, got):
    """A fault file holding a list, a text or null: "fault must be a string, dict or FaultSet" before."""
    f = tmp_path / "f.json"
    f.write_text(text)
    line = _fails_in_one_line(capsys, cosim_main(["stiffness", "--fault-file", str(f), "--csv", str(tmp_path / "k.csv")]),
                              f"--fault-file {f} {FORM}")
    assert line.endswith(got), line
    assert sorted(os.listdir(tmp_path)) == ["f.json"]


def test_fault_json_nested_too_deep_is_one_line(tmp_path, capsys):
    """json.loads raised RecursionError (no ValueError) on a deeply nested array: a traceback."""
    f = tmp_path / "f.json"
    f.write_text('{"faults": ' + "[" * 100_000 + "]" * 100_000 + "}")
    _fails_in_one_line(capsys, cosim_main(["stiffness", "--fault-file", str(f), "--csv", str(tmp_path / "k.csv")]),
                       f"--fault-file {f}: the JSON is nested too deeply to read")
    assert sorted(os.listdir(tmp_path)) == ["f.json"]


def test_a_well_formed_fault_json_passes_the_check():
    """The check refuses only what the schema does not have: the docs' example object builds."""
    from cosim.limits import fault_number_problem

    example = json.dumps({"label": "x", "faults": [
        {"type": "crack", "tooth": 3, "c1_mm": 1.0, "c2_mm": 0.0, "inclination_deg": 45.0},
        {"type": "crack", "tooth": 7, "level_pct": 30},
        {"type": "broken", "tooth": 11},
        {"type": "pitting", "tooth": 14, "pits": [{"shape": "circular", "radius_mm": 1.0, "depth_mm": 0.5, "count": 4},
                                                 {"shape": "rectangular", "face_length_mm": 4.0,
                                                  "radial_extent_mm": 2.0, "depth_mm": 1.0}]},
        {"type": "pitting", "tooth": 16, "level_pct": 50, "depth_mm": 0.4}]})
    assert fault_number_problem(example, "fault", "table2") is None
    assert fault_number_problem("crack:50", "fault", "table2") is None   # a fault word is the model's to judge


# --------------------------------------------------------------------------- abbreviations, negative numbers
def _cli_main(prog: str):
    import importlib

    return importlib.import_module({"gear-cosim": "cosim.cli", "gear-classify": "classifier.cli",
                                    "gearte-demo": "gearte_demo.cli"}[prog]).main


def _exit_status(main, argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:          # argparse's refusals
        return exc.code


@pytest.mark.parametrize("prog, argv, line", [
    ("gear-cosim", ["simulate", "--spee", "600", "--out", "x.csv"],     # ran as --speed-rpm 600
     "gear-cosim simulate: error: unrecognized arguments: --spee 600 (options are never abbreviated: --spee is "
     "not --speed-rpm; see gear-cosim simulate --help)"),
    ("gear-cosim", ["simulate", "--out=x.csv", "--load=5"],
     "gear-cosim simulate: error: unrecognized arguments: --load=5 (options are never abbreviated: --load is not "
     "--load-nm; see gear-cosim simulate --help)"),
    ("gear-cosim", ["stiffness", "--points", "8", "--csv", "k.csv"],
     "gear-cosim stiffness: error: unrecognized arguments: --points 8 (options are never abbreviated: --points is "
     "not --points-per-mesh; see gear-cosim stiffness --help)"),
    ("gear-cosim", ["batch", "--gri", "g.toml", "--out", "D"],
     "gear-cosim batch: error: the following arguments are required: --grid (options are never abbreviated: --gri "
     "is not --grid; see gear-cosim batch --help)"),
    ("gear-cosim", ["--vers"], "gear-cosim: error: the following arguments are required: command (options are "
                               "never abbreviated: --vers is not --version; see gear-cosim --help)"),
    ("gear-classify", ["experiment", "table6", "--quic"],              # ran the quick experiment
     "gear-classify experiment: error: unrecognized arguments: --quic (options are never abbreviated: --quic is "
     "not --quick; see gear-classify experiment --help)"),
    ("gear-classify", ["monitor", "trend", "--baseline", "b", "--data", "d", "--ou", "o"],
     "gear-classify monitor trend: error: the following arguments are required: --out (options are never "
     "abbreviated: --ou is not --out; see gear-classify monitor trend --help)"),
    ("gear-classify", ["train", "--data", "d", "--out", "m", "--s", "1"],
     "gear-classify train: error: unrecognized arguments: --s 1 (options are never abbreviated: --s is not "
     "--samples-per-rev or --seed or --select or --signal or --snr or --split or --step; see gear-classify train "
     "--help)"),
    ("gearte-demo", ["--no-class"],                                    # ran the demo without the classifier
     "gearte-demo: error: unrecognized arguments: --no-class (options are never abbreviated: --no-class is not "
     "--no-classifier; see gearte-demo --help)"),
])
def test_an_abbreviated_option_is_refused_saying_which_option_it_is_not(tmp_path, capsys, monkeypatch, prog, argv,
                                                                       line):
    """argparse took any unambiguous prefix of an option (``--spee 600`` as ``--speed-rpm 600``): a typo, or
    an option added later sharing the prefix, silently changed what ran. Every parser and subparser
    (`cosim.outpaths.OneLineParser`) refuses it in one line, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    assert _exit_status(_cli_main(prog), argv) == 2
    err = capsys.readouterr().err
    assert err == line + "\n", err
    assert os.listdir(tmp_path) == []


def test_every_parser_and_subparser_refuses_abbreviations():
    """allow_abbrev=False reaches every (sub)command parser, each a OneLineParser."""
    import argparse

    from classifier.cli import build_parser as classify_parser
    from cosim.cli import build_parser as cosim_parser
    from cosim.outpaths import OneLineParser
    from gearte_demo.cli import build_parser as demo_parser

    seen = []

    def walk(p):
        seen.append(p)
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for sp in a.choices.values():
                    walk(sp)

    for build in (cosim_parser, classify_parser, demo_parser):
        walk(build())
    assert len(seen) >= 15
    assert all(isinstance(p, OneLineParser) and p.allow_abbrev is False for p in seen), \
        [p.prog for p in seen if not (isinstance(p, OneLineParser) and p.allow_abbrev is False)]


@pytest.mark.parametrize("command, argv, line", [
    ("gear-cosim simulate", ["--out", "x.csv", "--load-nm", "-1e-300"], "--load-nm must be in [0, 1000] N·m, got -1e-300"),
    ("gear-cosim simulate", ["--out", "x.csv", "--load-nm", "-1E3"], "--load-nm must be in [0, 1000] N·m, got -1000"),
    ("gear-cosim simulate", ["--out", "x.csv", "--speed-rpm", "-inf"], "--speed-rpm must be in (0, 6000] rpm, got -inf"),
    ("gear-cosim simulate", ["--out", "x.csv", "--speed-rpm", "-nan"], "--speed-rpm must be in (0, 6000] rpm, got nan"),
    ("gear-cosim simulate", ["--out", "x.csv", "--speed-rpm", "-1_000"],
     "--speed-rpm must be in (0, 6000] rpm, got -1000"),
    ("gear-cosim simulate", ["--out", "x.csv", "--step", "-.5e-3"],
     "--step must be in [1e-06, 0.001] s (the rig's coupling diverges at larger steps), got -0.0005"),
    ("gear-cosim demo", ["--duration", "-1e-3"], "--duration must be in (0, 3600] s, got -0.001"),
    ("gearte-demo", ["--load-nm", "-1e3"], "--load-nm must be in [0, 1000] N·m, got -1000"),
    ("gear-cosim batch", ["--grid", "g.toml", "--out", "D", "--worker-timeout", "-1e3"],
     "--worker-timeout must be > 0 s, got -1000"),
    ("gear-cosim batch", ["--grid", "g.toml", "--out", "D", "--workers", "-1e3"],    # was "invalid int value"
     "--workers must be an integer >= 1, got '-1e3' (see gear-cosim batch --help)"),
    ("gear-cosim stiffness", ["--points-per-mesh", "-1e3"],
     "--points-per-mesh must be an integer in [4, 20000], got '-1e3' (see gear-cosim stiffness --help)"),
    ("gear-classify train", ["--data", "d", "--out", "m", "--seed", "-1e2"],   # was "argument --seed: --seed must"
     "--seed must be an integer in [0, 2**32), got '-1e2' (see gear-classify train --help)"),
    ("gear-classify train", ["--data", "d", "--out", "m", "--epochs", "-1e3"],
     "--epochs must be an integer >= 1, got '-1e3' (see gear-classify train --help)"),
    ("gear-classify train", ["--data", "d", "--out", "m", "--lr", "-1e-3"], "--lr must be a finite number > 0, got -0.001"),
    ("gear-classify experiment", ["unseen-gear", "--quick", "--out", "r", "--draw-seed", "-1e2"],
     "--draw-seed must be an integer in [0, 2**32), got '-1e2' (see gear-classify experiment --help)"),
    ("gear-classify monitor check", ["--baseline", "b", "--data", "d", "--out", "o", "--false-alarm-rate", "-1e-3"],
     "--false-alarm-rate must be a probability in [1e-06, 0.5), got -0.001"),
])
@pytest.mark.parametrize("form", ["spaced", "joined"])
def test_a_negative_number_in_any_float_form_reaches_the_options_range_check(tmp_path, capsys, monkeypatch, command,
                                                                          argv, line, form):
    """``--load-nm -1e-300`` was "argument --load-nm: expected one argument" (argparse 3.10/3.11 read
    only -3 and -0.5 as numbers) while ``--load-nm=-1e-300`` reached the range check: both forms give the
    option's own refusal, its range stated, one line, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    prog, *sub = command.split()
    args = [*sub, *argv[:-2], *(argv[-2:] if form == "spaced" else [f"{argv[-2]}={argv[-1]}"])]
    assert _exit_status(_cli_main(prog), args) == 2
    err = capsys.readouterr().err
    assert err == f"{command}: error: {line}\n", err
    assert os.listdir(tmp_path) == []


NEGATIVE_NUMBER_CHECK = """
import importlib.util, io, contextlib, sys
spec = importlib.util.spec_from_file_location("outpaths", sys.argv[1])
outpaths = importlib.util.module_from_spec(spec)
spec.loader.exec_module(outpaths)
p = outpaths.OneLineParser(prog="t")
sub = p.add_subparsers(dest="command", required=True).add_parser("run")
sub.add_argument("--load-nm", type=float)
sub.add_argument("--speed-rpm", type=float)
for v in ["-1e-300", "-1E3", "-.5e-3", "-inf", "-Infinity", "-nan", "-1_000", "-3", "-0.5"]:
    got = p.parse_args(["run", "--load-nm", v]).load_nm
    assert repr(got) == repr(float(v)), (v, got)
err = io.StringIO()
with contextlib.redirect_stderr(err):
    try:
        p.parse_args(["run", "--spee", "600"])
    except SystemExit as exc:
        assert exc.code == 2
assert "unrecognized arguments: --spee 600 (options are never abbreviated: --spee is not --speed-rpm" in err.getvalue()
print("ok")
"""


def _pythons():
    import shutil
    import subprocess
    import sys

    found = [pytest.param(sys.executable, id="this")]
    for name in ("python3.10", "python3.11", "python3.12", "python3.13"):
        exe = shutil.which(name)
        if exe and subprocess.run([exe, "-c", "pass"], capture_output=True).returncode == 0:
            found.append(pytest.param(exe, id=name))
    return found


@pytest.mark.parametrize("python", _pythons())
def test_negative_numbers_and_abbreviations_on_every_python_found(python):
    """argparse's internals differ across Python versions (3.12 changed what _parse_optional returns,
    later versions widened the negative-number pattern): the parser's rules are checked on every
    interpreter on the PATH (3.10 to 3.13), `cosim/outpaths.py` needing the standard library only."""
    import subprocess

    outpaths = Path(__file__).resolve().parents[1] / "cosim" / "outpaths.py"
    r = subprocess.run([python, "-c", NEGATIVE_NUMBER_CHECK, str(outpaths)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr
