"""Hostile-user cases of the CLIs and the dataset readers (found by trying to break them).

Each: one line on stderr with exit 2 (130 for Ctrl-C), no traceback, nothing written, and no other
scenario's result lost or changed.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from cosim import batch
from cosim import dataset as ds
from cosim.cli import main as cosim_main

SYNTH = "cosim.batch:synthetic_rig"
ROOT = Path(__file__).resolve().parents[1]


def _one_line(capsys, rc, want_rc=2, *needles) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == want_rc, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def _grid(path: Path, **over) -> Path:
    g = {"fault": ["healthy", "crack"], "speed_rpm": 600, "duration_s": 0.05, "seed": [0, 1]}
    g.update(over)
    lines = [f"{k} = {json.dumps(v)}" for k, v in g.items() if k != "options"]
    lines += ["[options]", "settle_s = 0.0"] + [f"{k} = {json.dumps(v)}" for k, v in g.get("options", {}).items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".lock"}


# --------------------------------------------------------------------------- simulate limits
@pytest.mark.parametrize("option, value, needle", [
    ("--duration", "1e9", "(0, 3600] s"),       # was a numpy MemoryError traceback
    ("--duration", "inf", "(0, 3600] s"),
    ("--settle", "1e6", "[0, 60] s"),
    ("--settle", "-1", "[0, 60] s"),
    ("--speed-rpm", "1e6", "(0, 6000] rpm"),    # was the FMUs started, then exit 1 with the FMU log
    ("--speed-rpm", "nan", "(0, 6000] rpm"),
    ("--speed-rpm", "0", "(0, 6000] rpm"),      # the bound was not stated
    ("--load-nm", "-3", "[0, 1000] N·m"),
    ("--load-nm", "1e6", "[0, 1000] N·m"),
    ("--step", "1", "[1e-06, 0.001] s"),
])
def test_simulate_options_beyond_the_grid_limits_are_one_line_before_anything_runs(tmp_path, capsys, option,
                                                                                  value, needle):
    """Every numeric option of simulate is checked against the batch grid's table (`batch.LIMITS`), the
    message naming the option and the range; an empty --fmu-dir is never reached (it would be a
    GearRig.ssp error instead)."""
    out = tmp_path / "run.csv"
    rc = cosim_main(["simulate", "--out", str(out), option, value, "--fmu-dir", str(tmp_path)])
    _one_line(capsys, rc, 2, f"{option} must be in {needle}", f"got {float(value):g}")
    assert not out.exists()


@pytest.mark.parametrize("args, needle", [
    (["--load-nm", "50"], "--load-nm must be <= 35.7 N·m"),   # the rig's brake and servo, not the grid key
    (["--fault", "rust"], "--fault must be one of healthy"),
    (["--fault", "crack:150"], "--fault 'crack:150': crack level must be in (0, 100] %"),
    (["--fault", "broken@60"],
     "--fault must be <fault>@<tooth> with the tooth an integer in [0, 49] (pinion teeth), got 'broken@60'"),
])
def test_simulate_names_the_option_of_a_rig_or_fault_refusal(tmp_path, capsys, args, needle):
    rc = cosim_main(["simulate", "--out", str(tmp_path / "run.csv"), *args, "--fmu-dir", str(tmp_path)])
    line = _one_line(capsys, rc, 2, needle)
    assert "load_Nm" not in line and "/--speed-rpm" not in line, line
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- --plot checked up front
@pytest.mark.parametrize("plot, needle", [
    ("run.txt", "--plot must end in a format matplotlib writes (.avif, .eps"),
    ("run", "got 'run' (no extension)"),
    ("run.csv", "--plot run.csv is also the --out file"),
    ("run.units.json", "is also the units sidecar of --out"),
    ("sub/../run.csv", "is also the --out file"),
    ("", "--plot must be a path, got ''"),     # was taken as no plot, silently
])
def test_simulate_refuses_a_bad_plot_before_the_run(tmp_path, capsys, monkeypatch, plot, needle):
    """The plot's format (its extension) and its file were checked after the run: the CSV and its
    sidecar were written, then exit 2 (or the plot overwrote the CSV)."""
    import cosim.rig

    monkeypatch.setattr(cosim.rig, "simulate_rig", batch.synthetic_rig)   # a run would write the CSV
    monkeypatch.chdir(tmp_path)
    rc = cosim_main(["simulate", "--duration", "0.05", "--out", "run.csv", "--plot", plot])
    _one_line(capsys, rc, 2, needle)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("plot, needle", [("k.txt", "--plot must end in a format matplotlib writes"),
                                          ("k.csv", "--plot k.csv is also the --csv file"),
                                          ("", "--plot must be a path, got ''")])   # was "--plot . is a folder"
def test_stiffness_refuses_a_bad_plot_before_writing_the_csv(tmp_path, capsys, monkeypatch, plot, needle):
    monkeypatch.chdir(tmp_path)
    rc = cosim_main(["stiffness", "--points-per-mesh", "8", "--csv", "k.csv", "--plot", plot])
    _one_line(capsys, rc, 2, needle)
    assert list(tmp_path.iterdir()) == []



@pytest.mark.parametrize("option, name", [("--csv", "f.json"), ("--plot", "f.png"), ("--csv", "link.json")])
def test_stiffness_never_writes_over_its_fault_file(tmp_path, capsys, monkeypatch, option, name):
    """`stiffness --fault-file f.json --csv f.json` wrote the CSV over the fault file with exit 0; the
    same file through a hard link too."""
    monkeypatch.chdir(tmp_path)
    text = '{"faults": [{"type": "crack", "tooth": 7, "level_pct": 30}]}\n'
    fault_file = tmp_path / (name if name != "link.json" else "f.json")
    fault_file.write_text(text)
    if name == "link.json":
        os.link(fault_file, tmp_path / name)
    rc = cosim_main(["stiffness", "--fault-file", fault_file.name, option, name])
    _one_line(capsys, rc, 2, f"{option} '{name}' is the file --fault-file reads")
    assert fault_file.read_text() == text
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({fault_file.name, name})

def test_every_plot_format_accepted_is_one_matplotlib_writes(tmp_path):
    """`plot_formats` is what `check_plot_path` accepts: a figure saves to each of them (pgf only with
    its TeX system on the PATH) and into a file that starts with that format's own signature."""
    from cosim import plots

    fig = plots.te_vibration_figure({"a": {"time_s": np.arange(10.0), "te": np.arange(10.0),
                                           "accel_time_s": np.arange(10.0), "accel": np.arange(10.0)}})
    signature = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml", "jpg": b"\xff\xd8", "eps": b"%!PS"}
    for ext in plots.plot_formats():
        path = plots.check_plot_path(tmp_path / f"f.{ext}", "--plot", {})
        fig.savefig(path)
        assert path.stat().st_size > 0
        assert path.read_bytes().startswith(signature.get(ext, b"")), ext
    assert {"png", "pdf", "svg"} <= set(plots.plot_formats()) and "csv" not in plots.plot_formats()


# --------------------------------------------------------------------------- gearte-demo
@pytest.mark.parametrize("option, value, needle", [
    ("--load-nm", "-3", "--load-nm must be in [0, 1000] N·m, got -3"),
    ("--load-nm", "50", "--load-nm must be <= 35.7 N·m"),        # the rig's limit, as simulate states it
    ("--duration", "1e9", "--duration must be in (0, 3600] s, got 1e+09"),
    ("--speed-rpm", "nan", "--speed-rpm must be in (0, 6000] rpm, got nan"),   # was "cannot convert float NaN"
    ("--speed-rpm", "inf", "--speed-rpm must be in (0, 6000] rpm, got inf"),
    # the run length told as the range of --duration (the demo has no settle or step option to change)
    ("--duration", "0.0005", "--duration must be in [0.001, 3599.8] s (at least 10 communication steps of "
                             "0.0001 s; with the 0.2 s settling run first, at most 36,000,000 steps in all), got 0.0005"),
    ("--duration", "3599.9", "--duration must be in [0.001, 3599.8] s (at least 10 communication steps of"),
])
@pytest.mark.parametrize("command", ["gearte-demo", "gear-cosim demo"])
def test_the_demos_check_their_options_before_the_fmus(tmp_path, capsys, monkeypatch, command, option, value,
                                                        needle):
    """gearte-demo printed a two-line message naming the grid key (load_Nm) and the grid's [0, 1000]
    after "FMUs ready"; NaN reached an int conversion. Now one line naming the option, the rig's
    limits, before the FMUs are built (building them here fails the test)."""
    from cosim import demo
    from gearte_demo.cli import main as demo_main

    def no_fmus(fmu_dir):
        raise AssertionError("the FMUs were built before the options were checked")

    monkeypatch.setattr(demo, "ensure_fmus", no_fmus)
    out = tmp_path / "X1"
    args = ["--out", str(out), option, value]
    rc = demo_main(args) if command == "gearte-demo" else cosim_main(["demo", *args])
    line = _one_line(capsys, rc, 2, f"{command}: error: {needle}")
    assert not any(key in line for key in ("settle_s", "step_s", "duration_s", "load_Nm")), line  # no grid keys
    assert not out.exists()


@pytest.mark.parametrize("exc, rc, needle", [
    (RuntimeError("rig run failed:\n  motor: error"), 1, "rig run failed: motor: error"),
    (OSError(28, "No space left on device", "X1/summary.json"), 1, "No space left on device (X1/summary.json)"),
    (KeyboardInterrupt(), 130, "interrupted (Ctrl-C)"),
])
def test_gearte_demo_maps_failures_as_gear_cosim_does(capsys, monkeypatch, exc, rc, needle):
    """A failed run, a refused write and Ctrl-C were tracebacks (only ValueError was caught)."""
    from cosim import demo
    from gearte_demo.cli import main as demo_main

    def fails(args):
        raise exc

    monkeypatch.setattr(demo, "run_cosim", fails)
    try:
        got = demo_main(["--out", "X1"])
    except BaseException as escaped:   # (a Ctrl-C escaping would stop the test session itself)
        pytest.fail(f"gearte-demo let {escaped!r} escape")
    _one_line(capsys, got, rc, "gearte-demo", needle)


# --------------------------------------------------------------------------- batch up front
def test_batch_refuses_an_out_that_is_a_file_before_announcing(tmp_path, capsys):
    g = _grid(tmp_path / "g.toml")
    (tmp_path / "afile").write_text("x")
    rc = cosim_main(["batch", "--grid", str(g), "--out", str(tmp_path / "afile"), "--scenario", SYNTH])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == "", cap        # was "2 scenarios -> afile", then the refusal
    (line,) = cap.err.strip().splitlines()
    assert "--out" in line and "is not a folder" in line


def test_batch_refuses_a_bad_scheduler_address_before_announcing(tmp_path, capsys):
    pytest.importorskip("distributed")
    g = _grid(tmp_path / "g.toml")
    rc = cosim_main(["batch", "--grid", str(g), "--out", str(tmp_path / "d"), "--scenario", SYNTH,
                     "--scheduler", "bogus"])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == "", cap
    (line,) = cap.err.strip().splitlines()
    assert "--scheduler must be an address like tcp://HOST:PORT, got 'bogus'" in line
    assert not (tmp_path / "d").exists()


def test_batch_refuses_a_dataset_larger_than_the_free_space(tmp_path, capsys, monkeypatch):
    """A grid of 3599 s x 1000 seeds (~10 TB) was accepted with no estimate. Now the estimate
    (`batch.dataset_bytes`) is compared with the free space of the output folder's filesystem; a
    resume counts only the scenarios whose file is not there yet."""
    import shutil
    from collections import namedtuple

    g = tmp_path / "big.toml"
    g.write_text(f"fault = 'healthy'\nspeed_rpm = 600\nduration_s = 3599\nseed = {list(range(1000))}\n")
    scenarios = batch.load_grid(g)
    need = batch.dataset_bytes(scenarios)
    assert need == 1000 * batch.recording_bytes(3599.0, ds.DEFAULT_STEP_S) and need > 1e13
    usage = namedtuple("usage", "total used free")
    free = {"bytes": 5 * 10**9}
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**12, 10**12 - free["bytes"], free["bytes"]))
    out = tmp_path / "new" / "d"
    rc = cosim_main(["batch", "--grid", str(g), "--out", str(out), "--scenario", SYNTH])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == "", cap
    (line,) = cap.err.strip().splitlines()
    assert f"needs ~{need / 1e12:.3g} TB (1000 scenarios to run, up to 3599 s each" in line, line
    assert f"the filesystem of {tmp_path} has 5 GB free" in line, line
    assert not (tmp_path / "new").exists()
    # a small dataset: refused with no free space, run with enough; then its resume needs nothing more
    small = _grid(tmp_path / "g.toml")
    free["bytes"] = 0
    assert cosim_main(["batch", "--grid", str(small), "--out", str(out), "--scenario", SYNTH, "--no-progress"]) == 2
    capsys.readouterr()
    free["bytes"] = 10**9
    assert cosim_main(["batch", "--grid", str(small), "--out", str(out), "--scenario", SYNTH, "--workers", "1",
                       "--no-progress"]) == 0
    free["bytes"] = 0
    assert cosim_main(["batch", "--grid", str(small), "--out", str(out), "--scenario", SYNTH,
                       "--no-progress"]) == 0
    assert "(4 kept from a previous run)" in capsys.readouterr().out


def test_batch_draws_no_progress_bar_into_a_redirected_stderr(tmp_path):
    """tqdm's bar (with its \\r redraws) went into a redirected stderr, i.e. into log files; as
    `gear-classify train`, the bar is drawn only on a terminal."""
    g = _grid(tmp_path / "g.toml")
    log = tmp_path / "batch.log"
    with open(log, "w") as f:
        r = subprocess.run([sys.executable, "-m", "cosim.cli", "batch", "--grid", str(g), "--out",
                            str(tmp_path / "d"), "--scenario", SYNTH, "--workers", "1"],
                           stdout=subprocess.PIPE, stderr=f, text=True, timeout=120, cwd=ROOT)
    err = log.read_text()
    assert r.returncode == 0, err
    assert "\r" not in err and "scenarios:" not in err, repr(err)


def test_simulate_bad_preset_names_preset_not_load(tmp_path, capsys):
    rc = cosim_main(["simulate", "--out", str(tmp_path / "r.csv"), "--preset", "nosuch"])
    line = _one_line(capsys, rc, 2, "--preset", "nosuch")
    assert "--load-nm" not in line


def test_a_grid_of_more_steps_than_memory_holds_is_refused_before_running(tmp_path):
    # 3600 s at 1e-6 s: 3.6e9 steps, a MemoryError in every worker after the batch started
    with pytest.raises(batch.GridError, match=r"duration_s.*step_s"):
        batch.expand_grid({"fault": "healthy", "speed_rpm": 600, "duration_s": 3600.0,
                           "options": {"step_s": 1e-6}})


def test_a_grid_file_that_is_not_utf8_names_the_file(tmp_path, capsys):
    g = tmp_path / "bin.toml"
    g.write_bytes(b"\xff\xfe fault = 1")
    rc = cosim_main(["batch", "--grid", str(g), "--out", str(tmp_path / "d"), "--scenario", SYNTH])
    _one_line(capsys, rc, 2, str(g), "UTF-8")
    assert not (tmp_path / "d").exists()


# --------------------------------------------------------------------------- corrupt manifests
def _done_dataset(tmp_path: Path) -> Path:
    out = tmp_path / "d"
    g = _grid(tmp_path / "g.toml")
    assert cosim_main(["batch", "--grid", str(g), "--out", str(out), "--scenario", SYNTH, "--workers", "1",
                       "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def done_dataset(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hostile_ds")
    return _done_dataset(tmp), tmp / "g.toml"


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


@pytest.mark.parametrize("damage", ["not_json", "binary", "entry_not_a_dict", "entry_without_status",
                                    "params_not_a_dict"])
def test_a_corrupt_manifest_is_refused_by_the_batch_and_nothing_changes(tmp_path, capsys, done_dataset, damage):
    src, grid = done_dataset
    out = _copy(src, tmp_path / "d")
    m = out / "manifest.json"
    obj = json.loads(m.read_text())
    if damage == "not_json":
        m.write_text(m.read_text()[:40])
    elif damage == "binary":
        m.write_bytes(b"\xff\xfe\x00garbage")
    else:
        # an entry of an earlier grid (not in this one): was kept verbatim and crashed the batch
        e = {"entry_not_a_dict": 5, "entry_without_status": {"id": "x"},
             "params_not_a_dict": {"id": "x", "status": "done", "params": "garbage"}}[damage]
        obj["scenarios"].append(e)
        m.write_text(json.dumps(obj))
    before = _snapshot(out)
    capsys.readouterr()
    rc = cosim_main(["batch", "--grid", str(grid), "--out", str(out), "--scenario", SYNTH, "--workers", "1",
                     "--no-progress"])
    _one_line(capsys, rc, 2, "manifest.json")
    assert _snapshot(out) == before


def test_readers_refuse_a_malformed_manifest_entry_naming_it(tmp_path, done_dataset):
    src, _ = done_dataset
    out = _copy(src, tmp_path / "d")
    m = out / "manifest.json"
    obj = json.loads(m.read_text())
    obj["scenarios"][1]["params"] = "garbage"
    m.write_text(json.dumps(obj))
    with pytest.raises(ds.DatasetError, match=r"scenarios\[1\]"):
        ds.load_dataset(out)


@pytest.mark.parametrize("file", ["../../../etc/passwd", "/etc/passwd"])
def test_a_manifest_entry_naming_a_file_outside_the_dataset_is_refused(tmp_path, capsys, done_dataset, file):
    """A hand-edited manifest pointing an entry at any file of the machine: one line naming the
    entry, never a read of that file (it gave numpy's 'load it unsafely with allow_pickle' advice)."""
    pytest.importorskip("torch")   # (train: the ml extra)
    from classifier.cli import main as classify_main

    src, _ = done_dataset
    out = _copy(src, tmp_path / "d")
    obj = json.loads((out / "manifest.json").read_text())
    obj["scenarios"][0]["file"] = file
    (out / "manifest.json").write_text(json.dumps(obj))
    with pytest.raises(ds.DatasetError, match="outside the dataset folder"):
        ds.load_dataset(out)
    capsys.readouterr()
    rc = classify_main(["train", "--data", str(out), "--signal", "te", "--window", "100", "--epochs", "1",
                        "--out", str(tmp_path / "m")])
    _one_line(capsys, rc, 2, obj["scenarios"][0]["id"], "outside the dataset folder")
    assert not (tmp_path / "m").exists()


def test_train_on_an_empty_dataset_or_one_class_is_one_line(tmp_path, capsys, done_dataset):
    pytest.importorskip("torch")   # (train: the ml extra)
    from classifier.cli import main as classify_main

    src, _ = done_dataset
    for name, keep, needle in (("empty", lambda e: False, "no finished scenario"),
                               ("one-class", lambda e: e["params"]["fault_class"] == "crack", "need >= 2 classes")):
        out = _copy(src, tmp_path / name)
        obj = json.loads((out / "manifest.json").read_text())
        obj["scenarios"] = [e for e in obj["scenarios"] if keep(e)]
        (out / "manifest.json").write_text(json.dumps(obj))
        capsys.readouterr()
        rc = classify_main(["train", "--data", str(out), "--out", str(tmp_path / f"m-{name}")])
        _one_line(capsys, rc, 2, needle)
        assert not (tmp_path / f"m-{name}").exists()


@pytest.mark.parametrize("prog, argv, needle", [
    ("gear-cosim", ["simulate", "--speed-rpm", "abc"], "argument --speed-rpm: invalid float value: 'abc'"),
    ("gear-cosim", ["batch"], "the following arguments are required"),
    ("gear-classify", ["train", "--epochs", "0", "--data", "d", "--out", "m"], "--epochs must be >= 1, got 0"),
    ("gear-classify", ["monitor", "check"], "the following arguments are required: --baseline"),
    ("gearte-demo", ["--bogus"], "unrecognized arguments: --bogus"),
])
def test_a_usage_error_is_one_line_naming_the_option_and_help(capsys, prog, argv, needle):
    """argparse's own refusals (a value of the wrong type, a missing or unknown option) are one line with
    exit status 2, as every other refusal, in every command and subcommand (its usage one --help away)."""
    import importlib

    main = importlib.import_module({"gear-cosim": "cosim.cli", "gear-classify": "classifier.cli",
                                    "gearte-demo": "gearte_demo.cli"}[prog]).main
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
    line = _one_line(capsys, rc, 2, needle)
    assert line.startswith((f"{prog} ", f"{prog}:")) and line.endswith("--help)"), line


@pytest.mark.parametrize("command, argv, extras", [
    ("gear-cosim stiffness", ["stiffness", "--bogus"], "--bogus"),
    ("gear-cosim build-fmu", ["build-fmu", "-x", "1"], "-x 1"),
    ("gear-cosim demo", ["demo", "--duration", "1", "extra"], "extra"),
    ("gear-classify monitor trend", ["monitor", "trend", "--baseline", "b", "--data", "d", "--out", "o", "--bogus"],
     "--bogus"),
    ("gear-classify train", ["train", "--data", "d", "--out", "m", "--bogus"], "--bogus"),
    ("gear-cosim", ["--bogus", "stiffness"], "--bogus"),
])
def test_an_unrecognized_argument_is_told_by_the_subcommand_that_left_it(capsys, command, argv, extras):
    """argparse tells unrecognized arguments from the top parser ('gear-cosim: error: ... (see gear-cosim
    --help)', a help that does not list the subcommand's options); the subcommand that left them tells
    them, pointing to its own --help; one line, exit 2, the argument named."""
    import importlib

    prog = command.split()[0]
    main = importlib.import_module({"gear-cosim": "cosim.cli", "gear-classify": "classifier.cli"}[prog]).main
    with pytest.raises(SystemExit) as exc:
        main(argv)
    line = _one_line(capsys, exc.value.code, 2, "unrecognized arguments: ")
    assert line == f"{command}: error: unrecognized arguments: {extras} (see {command} --help)", line


@pytest.mark.parametrize("prog, argv, needle", [
    ("gear-cosim", ["batch", "--grid", "{tmp}/nogrid.toml", "--out", "{tmp}/B"], "--grid must be an existing TOML file"),
    ("gear-cosim", ["batch", "--grid", "", "--out", "{tmp}/B"], "--grid must be an existing TOML file, got ''"),
    ("gear-cosim", ["import", "", "--out", "{tmp}/B"], "import spec must be an existing TOML file, got ''"),
    ("gear-classify", ["train", "--data", "{tmp}/nodata", "--out", "{tmp}/B"], "--data must be a gearte dataset"),
    ("gear-classify", ["train", "--data", "", "--out", "{tmp}/B"], "--data must be a gearte dataset directory with a "
                                                                   "manifest.json, got ''"),
    ("gear-classify", ["evaluate", "--model", "{tmp}/nomodel", "--data", "{tmp}"], "--model must be a directory with"),
    ("gear-classify", ["evaluate", "--model", "", "--data", ""], "--model must be a directory with config.json and "
                                                                 "weights.pt, got ''"),
    ("gear-classify", ["predict", "--model", "{tmp}/nomodel", "--data", "{tmp}", "--out", "{tmp}/B"],
     "--model must be a directory with"),
    ("gear-classify", ["monitor", "baseline", "--data", "", "--out", "{tmp}/B"], "--data must be a path, got ''"),
    ("gear-classify", ["monitor", "check", "--baseline", " ", "--data", "{tmp}", "--out", "{tmp}/B"],
     "--baseline must be a path, got ' '"),
])
def test_a_missing_or_empty_input_path_is_refused_naming_its_option_as_given(tmp_path, capsys, prog, argv, needle):
    """An input folder or file that is not there is refused naming the option that gave it (--grid, --data,
    --model; was 'grid must be', 'data must be', 'model must be'), with the path as the user typed it: an
    empty one is '' (Path('') is '.', which the refusals showed), and nothing is written."""
    import importlib

    main = importlib.import_module({"gear-cosim": "cosim.cli", "gear-classify": "classifier.cli"}[prog]).main
    rc = main([a.format(tmp=tmp_path) for a in argv])
    _one_line(capsys, rc, 2, needle)
    assert "'.'" not in needle and not (tmp_path / "B").exists()


# --------------------------------------------------------------------------- Ctrl-C
@pytest.mark.parametrize("cli", ["cosim", "classifier"])
def test_ctrl_c_is_one_line_and_exit_130(monkeypatch, capsys, cli):
    def interrupted(args):
        raise KeyboardInterrupt

    if cli == "cosim":
        import cosim.stiffness_cli as mod

        monkeypatch.setattr(mod, "run", interrupted)
        rc = cosim_main(["stiffness"])
    else:
        import classifier.cli as mod

        monkeypatch.setitem(mod.COMMANDS, "predict", interrupted)
        rc = mod.main(["predict", "--model", "m", "--data", "d", "--out", "p.csv"])
    _one_line(capsys, rc, 130, "interrupted")


def test_sigint_mid_batch_then_resume_keeps_every_result(tmp_path):
    """SIGINT while scenarios run: one line, exit 130, the finished files and a valid manifest stay;
    rerunning the command finishes the rest without redoing the finished ones."""
    mod = tmp_path / "slow_scenario.py"
    mod.write_text(textwrap.dedent("""
        import time
        from cosim.batch import synthetic_rig
        def slow(**kw):
            time.sleep(0.3)
            return synthetic_rig(**kw)
    """))
    grid = _grid(tmp_path / "g.toml", seed=list(range(3)))
    out = tmp_path / "d"
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}"}
    cmd = [sys.executable, "-m", "cosim.cli", "batch", "--grid", str(grid), "--out", str(out),
           "--scenario", "slow_scenario:slow", "--workers", "1", "--no-progress"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60:   # wait for a first scenario the manifest records as done
        # (not just its .npz: the file is renamed into place before the manifest records it, and a
        # signal between the two leaves a file the resume verifies or redoes, with nothing recorded)
        try:
            if any(e["status"] == "done" for e in ds.read_manifest(out)["scenarios"]):
                break
        except (ds.DatasetError, KeyError):   # not written yet
            pass
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    lines = err.strip().splitlines()
    assert p.returncode == 130, err
    assert len(lines) == 1 and "Traceback" not in err and "interrupted" in lines[0], err
    m = ds.read_manifest(out)
    done = [e for e in m["scenarios"] if e["status"] == "done"]
    assert 1 <= len(done) < 6
    assert all(ds.verify_entry(out, e) for e in done)
    before = {e["id"]: e["sha256"] for e in done}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    m = ds.read_manifest(out)
    assert [e["status"] for e in m["scenarios"]] == ["done"] * 6
    after = {e["id"]: e["sha256"] for e in m["scenarios"]}
    assert all(after[k] == v for k, v in before.items())
    assert f"({len(before)} kept from a previous run)" in r.stdout


# --------------------------------------------------------------------------- dask
def test_a_scheduler_address_without_a_port_is_one_line_and_nothing_at_exit(tmp_path):
    pytest.importorskip("distributed")
    g = _grid(tmp_path / "g.toml")
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "batch", "--grid", str(g), "--out",
                        str(tmp_path / "d"), "--scenario", SYNTH, "--scheduler", "garbage",
                        "--connect-timeout", "2", "--no-progress"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and "Traceback" not in r.stderr and "garbage" in lines[0], r.stderr
    assert not (tmp_path / "d").exists()


# --------------------------------------------------------------------------- classifier
@pytest.mark.parametrize("option, value", [("--lr", "nan"), ("--lr", "inf"), ("--l2", "inf"), ("--l2", "nan")])
def test_train_refuses_non_finite_lr_and_l2_before_reading_data(tmp_path, capsys, option, value):
    pytest.importorskip("torch")   # (train: the ml extra)
    from classifier.cli import main

    rc = main(["train", "--data", str(tmp_path / "nosuch"), "--out", str(tmp_path / "m"), option, value])
    _one_line(capsys, rc, 2, option.lstrip("-"), value)
    assert not (tmp_path / "m").exists()


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    pytest.importorskip("torch")
    import classifier_fixtures as cf
    from classifier.cli import main

    root = tmp_path_factory.mktemp("hostile_model")
    data = cf.two_class_dataset(root / "data", duration_s=1.0, difference=5.0)
    model = root / "model"
    assert main(["train", "--data", str(data), "--signal", "te", "--window", "500", "--per-class", "20",
                 "--epochs", "1", "--out", str(model)]) == 0
    return data, model


@pytest.mark.parametrize("command", ["predict", "evaluate"])
def test_a_model_refuses_a_dataset_sampled_at_another_rate(tmp_path, capsys, monkeypatch, small_model, command):
    """A model of 500-sample windows at 10 kHz applied to 20 kHz recordings sees half the time span
    per window: it predicted with exit 0 (silently wrong)."""
    import classifier_fixtures as cf
    from classifier.cli import main

    _, model = small_model
    monkeypatch.setattr(cf, "FS_HZ", 2 * cf.FS_HZ)
    other = cf.two_class_dataset(tmp_path / "fast", duration_s=0.5, difference=5.0)
    capsys.readouterr()
    args = [command, "--model", str(model), "--data", str(other)]
    if command == "predict":
        args += ["--out", str(tmp_path / "p.csv")]
    line = _one_line(capsys, main(args), 2, "Hz")
    assert f"{cf.FS_HZ:g}" in line and f"{cf.FS_HZ / 2:g}" in line, line
    assert not (tmp_path / "p.csv").exists()



@pytest.mark.parametrize("command, option", [("predict", "--out"), ("evaluate", "--json")])
@pytest.mark.parametrize("inside, file, needle", [
    ("data", "manifest.json", "must lie outside --data"),    # was: the dataset's manifest replaced by the CSV, exit 0
    ("data", "scenarios/p.csv", "must lie outside --data"),
    ("model", "weights.pt", "must lie outside --model"),
])
def test_an_output_file_into_the_folders_read_is_refused_and_they_are_unchanged(tmp_path, capsys, small_model,
                                                                                command, option, inside, file,
                                                                                needle):
    """`predict --out DATASET/manifest.json` wrote the predictions over the dataset's manifest with
    exit 0 (every later read of the dataset: 'not valid JSON'); the output file of predict and
    evaluate must lie outside the --data and --model folders it reads."""
    from classifier.cli import main

    data, model = (_copy(p, tmp_path / p.name) for p in small_model)
    before = {"data": _snapshot(data), "model": _snapshot(model)}
    target = {"data": data, "model": model}[inside] / file
    capsys.readouterr()
    rc = main([command, "--model", str(model), "--data", str(data), option, str(target)])
    line = _one_line(capsys, rc, 2, needle, repr(str(target)))
    assert ("dataset folder" if inside == "data" else "saved model folder") in line, line
    assert {"data": _snapshot(data), "model": _snapshot(model)} == before

def test_training_refuses_recordings_of_mixed_sample_rates(tmp_path, capsys, monkeypatch):
    pytest.importorskip("torch")
    import classifier_fixtures as cf
    from classifier.cli import main

    data = cf.two_class_dataset(tmp_path / "d", duration_s=1.0)
    monkeypatch.setattr(cf, "FS_HZ", 2 * cf.FS_HZ)
    cf.write_dataset(tmp_path / "fast", [{"fault": "crack", "duration_s": 1.0, "seed": 7}])
    # merge the 20 kHz scenario into the 10 kHz dataset (as a second grid into one folder would)
    import shutil

    m = json.loads((data / "manifest.json").read_text())
    fast = json.loads((tmp_path / "fast" / "manifest.json").read_text())["scenarios"][0]
    shutil.copy(tmp_path / "fast" / fast["file"], data / fast["file"])
    m["scenarios"].append(fast)
    (data / "manifest.json").write_text(json.dumps(m))
    rc = main(["train", "--data", str(data), "--signal", "te", "--window", "500", "--per-class", "20",
               "--epochs", "1", "--out", str(tmp_path / "m")])
    _one_line(capsys, rc, 2, "sample rate")
    assert not (tmp_path / "m").exists()


def test_train_never_writes_over_a_folder_that_holds_something(tmp_path, capsys, small_model):
    """`train --out MODEL` replaced an existing saved model, and wrote into a folder of unrelated files,
    silently; as `monitor baseline`, a non-empty --out is refused up front in one line, the folder left
    as it was. An empty folder is written into."""
    from classifier.cli import main

    data, model = small_model
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("mine")
    train = ["train", "--data", str(data), "--signal", "te", "--window", "500", "--per-class", "20", "--epochs", "1"]
    for out in (model, junk):
        before = _snapshot(out)
        capsys.readouterr()
        _one_line(capsys, main([*train, "--out", str(out)]), 2, f"--out '{out}' exists and is not empty",
                  "a result is never overwritten")
        assert _snapshot(out) == before
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main([*train, "--out", str(empty)]) == 0
    assert sorted(p.name for p in empty.iterdir()) == ["config.json", "weights.pt"]


@pytest.mark.parametrize("option, value, line", [
    ("--lr", "nan", "--lr must be a finite number > 0, got nan"),                 # was "lr must be ..."
    ("--l2", "-1", "--l2 must be a finite number >= 0, got -1.0"),
    ("--snr", "nan", "--snr must be a finite number (dB), got nan"),              # was "snr_db must be ..."
    ("--snr", "1e308", "--snr must be in [-300, 300] dB (beyond, the weaker of "),  # was an OverflowError's traceback
    ("--snr", "-400", "--snr must be in [-300, 300] dB"),                  # -1e308 was noise of infinite power
    ("--window", "100000", "--window must be at most the recording length (10000 samples in "),
    ("--classes", ",", "--classes must be class names separated by commas, got ','"),   # was "class '', '' has no"
    ("--holdout-key", "nokey", "--holdout-key goes with --split by-scenario"),    # was accepted, unused
    ("--test-values", "1,2", "--test-values goes with --split by-scenario"),
])
def test_train_refusals_name_the_option(tmp_path, capsys, small_model, option, value, line):
    from classifier.cli import main

    data, _ = small_model
    out = tmp_path / "m"
    rc = main(["train", "--data", str(data), "--signal", "te", "--window", "500", "--per-class", "20", "--epochs", "1",
               "--out", str(out), option, value])
    _one_line(capsys, rc, 2, f"gear-classify train: error: {line}")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("command, seed, repeats, line", [
    ("train", "-1", "1", "--seed must be in [0, 2**32), got -1"),      # was numpy's "expected non-negative integer"
    ("train", "4294967295", "2", "--seed + --repeats - 1 must be in [0, 2**32)"),
    ("experiment", "4294967296", "1", "--seed must be in [0, 2**32), got 4294967296"),
    ("experiment", "4294967295", "3", "--seed + --repeats - 1 must be in [0, 2**32)"),
])
def test_training_seeds_outside_the_generators_range_are_refused_naming_seed(tmp_path, capsys, small_model,
                                                                           command, seed, repeats, line):
    """numpy's generators take seeds in [0, 2**32) here (the batch grid's range); every seed a command
    trains with (seed..seed+repeats-1) is checked before anything is read or written."""
    from classifier.cli import main

    data, _ = small_model
    argv = (["train", "--signal", "te", "--out", str(tmp_path / "m")] if command == "train" else
            ["experiment", "table5", "--quick", "--out", str(tmp_path / "r")])
    try:
        rc = main([*argv, "--data", str(data), "--seed", seed, "--repeats", repeats])
    except SystemExit as exc:        # argparse's refusal of the option's own value
        rc = exc.code
    _one_line(capsys, rc, 2, line)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("experiment", ["unseen-gear", "baseline-checks", "pod"])
@pytest.mark.parametrize("value, line", [
    ("4294967296", "--draw-seed must be in [0, 2**32), got 4294967296"),
    ("-1", "--draw-seed must be in [0, 2**32), got -1"),
    ("2.5", "--draw-seed must be an integer in [0, 2**32), got '2.5'"),
    ("1_000", "--draw-seed must be an integer in [0, 2**32), got '1_000'"),     # int() took these three
    (" 5", "--draw-seed must be an integer in [0, 2**32), got ' 5'"),
    ("\u0665", "--draw-seed must be an integer in [0, 2**32), got '\u0665'"),
])
def test_a_draw_seed_outside_the_seed_range_is_refused_as_a_training_seed_is(tmp_path, capsys, experiment,
                                                                             value, line):
    """--draw-seed and --seed share one range and one notation (cosim.limits.INTEGER_LIMITS["seed"]):
    the draw's generator takes what the training's takes; nothing is written."""
    from classifier.cli import main

    try:
        rc = main(["experiment", experiment, "--quick", "--out", str(tmp_path / "r"), "--draw-seed", value])
    except SystemExit as exc:
        rc = exc.code
    _one_line(capsys, rc, 2, line)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("option, value", [("--draw-seed", "5"), ("--conditions", "g7-10Nm")])
def test_an_option_the_paper_tables_do_not_read_is_refused(tmp_path, capsys, option, value):
    """table5 drew no pinions and ran every condition whatever --draw-seed and --conditions said."""
    from classifier.cli import main

    rc = main(["experiment", "table5", "--quick", "--out", str(tmp_path / "r"), option, value])
    _one_line(capsys, rc, 2, f"{option} is an option of unseen-gear, baseline-checks and pod, not of table5")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("bad", [2**32, -1, 2.0, True, "7"])
def test_a_draw_seed_given_in_python_is_refused_unless_an_integer_in_the_seed_range(bad):
    from classifier.unseen_gear import resolve_draw_seed

    with pytest.raises(ValueError, match=r"draw_seed must be an integer in \[0, 2\*\*32\), got "):
        resolve_draw_seed(bad)
    assert resolve_draw_seed(2**32 - 1) == 2**32 - 1 and 0 <= resolve_draw_seed(None) < 2**32


@pytest.mark.parametrize("intruder", ["folder", "file"])
def test_a_model_trained_while_its_out_was_filled_is_saved_beside_never_over_anything(tmp_path, capsys, monkeypatch,
                                                                                     small_model, intruder):
    """--out was checked before training only: a folder another process made there during training
    was written into (weights.pt and config.json replaced beside its files); then it was refused at
    save time, exit 2, and the trained model thrown away. Now the model goes to a fresh folder beside
    (OUT-2: OUT-1 is taken), renamed into place whole: one line naming both, exit 1, the other
    process's files as they were, no temporary folder left, and the model kept is the one trained."""
    import classifier.pipeline as pipeline
    from classifier.cli import main
    from classifier.persist import load_model

    data, _ = small_model
    out = tmp_path / "m"
    (tmp_path / "m-1").mkdir()
    (tmp_path / "m-1" / "notes.txt").write_text("older")
    trained = pipeline.train_on_dataset

    def another_process_writes_out(*a, **k):
        result = trained(*a, **k)
        if intruder == "folder":
            out.mkdir()
            (out / "config.json").write_text("theirs")
        else:
            out.write_text("theirs")
        return result

    monkeypatch.setattr(pipeline, "train_on_dataset", another_process_writes_out)
    rc = main(["train", "--data", str(data), "--signal", "te", "--window", "500", "--per-class", "20", "--epochs", "1",
               "--out", str(out)])
    err = capsys.readouterr().err   # the training's progress notice, then the refusal
    errors = [ln for ln in err.splitlines() if "error" in ln]
    assert rc == 1 and "Traceback" not in err and len(errors) == 1, err
    kept = tmp_path / "m-2"
    assert errors[0] == (f"gear-classify train: error: --out '{out}' is no longer an empty folder (something else "
                         f"wrote there while training ran; a result is never overwritten): the trained model is "
                         f"saved in '{kept}' instead"), err
    assert sorted(os.listdir(tmp_path)) == ["m", "m-1", "m-2"]
    assert (out / "config.json" if intruder == "folder" else out).read_text() == "theirs"
    if intruder == "folder":
        assert os.listdir(out) == ["config.json"]
    assert os.listdir(tmp_path / "m-1") == ["notes.txt"]
    saved = load_model(kept)              # whole and verified (weights_sha256), trained on this dataset
    assert saved.config["dataset"]["path"] == str(data) and saved.config["training"]["epochs"] == 1


def test_a_model_whose_folder_beside_cannot_be_written_goes_to_the_temporary_folder(tmp_path, capsys, monkeypatch,
                                                                                    small_model):
    """When --out's folder refuses the write at save time (made read-only or full while training ran),
    so does the folder beside it: the model is saved in a new folder of the system's temporary folder,
    named on stderr, exit 1; nothing is left in --out's folder."""
    import tempfile

    import cosim.dataset as cds
    from classifier.cli import main
    from classifier.persist import load_model

    data, _ = small_model
    place, spare = tmp_path / "place", tmp_path / "tmp"
    place.mkdir()
    spare.mkdir()
    write = cds.write_new_folder

    def read_only_place(out, *a, **k):
        if Path(out).absolute().parent == place:
            raise PermissionError(13, "Permission denied", str(out))
        return write(out, *a, **k)

    monkeypatch.setattr(cds, "write_new_folder", read_only_place)
    monkeypatch.setattr(tempfile, "tempdir", str(spare))
    rc = main(["train", "--data", str(data), "--signal", "te", "--window", "500", "--per-class", "20", "--epochs", "1",
               "--out", str(place / "m")])
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if "error" in ln]
    (kept,) = spare.iterdir()
    assert rc == 1 and len(errors) == 1 and "Traceback" not in err, err
    assert errors[0] == (f"gear-classify train: error: --out '{place / 'm'}' could not be written at the end of the "
                         f"training (Permission denied): the trained model is saved in '{kept}' instead"), err
    assert kept.name.startswith("m-") and os.listdir(place) == []
    assert sorted(os.listdir(kept)) == ["config.json", "weights.pt"] and load_model(kept).classes


def test_train_snr_in_exponent_form_reaches_its_range_check(tmp_path, capsys, small_model):
    """``--snr -1e3`` was "argument --snr: expected one argument"; it is refused by --snr's range, before
    training, nothing written."""
    from classifier.cli import main

    data, _ = small_model
    rc = main(["train", "--data", str(data), "--signal", "te", "--window", "500", "--per-class", "20", "--epochs", "1",
               "--out", str(tmp_path / "m"), "--snr", "-1e3"])
    _one_line(capsys, rc, 2, "gear-classify train: error: --snr must be in [-300, 300] dB", "got -1000")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("value, needles", [
    ("speed_rpm=-5", ["grid is invalid: speed_rpm must be in (0, 6000] rpm, got -5"]),
    ('fault=["banana"]', ["grid is invalid: fault[0]", "'banana'", "must be one of healthy"]),
    ("colour=1", ["unknown grid key 'colour'", "preset, fault, speed_rpm"]),
    ("speed_rpm=null", ["speed_rpm=null is no TOML value"]),
])
@pytest.mark.parametrize("data_out", [["--data-out", "D2"], []])
def test_experiment_grid_set_is_checked_as_the_batch_checks_it_before_anything_is_written(
        tmp_path, capsys, monkeypatch, value, needles, data_out):
    """It was exit 1 after the batch refused the grid ("pass --data DIR to reuse a dataset instead",
    advice that does not fit), leaving an empty dataset folder and a grid file behind."""
    from classifier.cli import main

    monkeypatch.chdir(tmp_path)
    rc = main(["experiment", "table6", "--quick", "--out", "R2", *data_out, "--grid-set", value])
    _one_line(capsys, rc, 2, "--grid-set: ", *needles)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("name", ["table6", "baseline-checks", "pod"])
@pytest.mark.parametrize("option", [["--grid-set", "speed_rpm=-5"], ["--grid-set", "load_Nm=1"],
                                    ["--data-out", "D2"], ["--scenario", SYNTH]])
def test_experiment_refuses_dataset_options_with_data(tmp_path, capsys, done_dataset, name, option):
    """With --data the dataset is given: --grid-set, --data-out and --scenario were ignored while the
    report recorded them (a report of a 600 rpm dataset said "speed_rpm": -5). One refusal for every
    experiment that takes --data; nothing written."""
    from classifier.cli import main

    data, _ = done_dataset
    rc = main(["experiment", name, "--quick", "--data", str(data.parent if name != "table6" else data),
               "--out", str(tmp_path / "R"), *option])
    _one_line(capsys, rc, 2, f"{option[0]} has no effect with --data")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("name", ["table6", "unseen-gear", "baseline-checks", "pod"])
def test_experiment_refuses_an_out_holding_other_files(tmp_path, capsys, name):
    from classifier.cli import main

    junk = tmp_path / "rep"
    junk.mkdir()
    (junk / "notes.txt").write_text("mine")
    rc = main(["experiment", name, "--quick", "--out", str(junk), "--data-out", str(tmp_path / "D")])
    _one_line(capsys, rc, 2, f"--out '{junk}' exists and is not empty", "a result is never overwritten",
              f"an earlier {name} --quick run is rerun into")
    assert sorted(os.listdir(tmp_path)) == ["rep"] and os.listdir(junk) == ["notes.txt"]


# --------------------------------------------------------------------------- damaged FMU folders
def _damage(src: Path, dst: Path, how: str) -> Path:
    import shutil
    import zipfile

    shutil.copytree(src, dst)
    ssp = dst / "GearRig.ssp"
    if how == "truncated":
        ssp.write_bytes(ssp.read_bytes()[:1000])
    elif how == "not_a_zip":
        ssp.write_text("garbage")
    else:  # the SSP lacks one of its FMUs, or carries a truncated one
        with zipfile.ZipFile(src / "GearRig.ssp") as zin, zipfile.ZipFile(ssp, "w") as zout:
            for info in zin.infolist():
                data = zin.read(info)
                if info.filename.endswith("GearPair.fmu"):
                    if how == "member_missing":
                        continue
                    data = data[: len(data) // 2]
                zout.writestr(info, data)
    return dst


@pytest.mark.parametrize("how", ["truncated", "not_a_zip", "member_missing", "member_truncated"])
def test_a_damaged_gearrig_ssp_is_one_line_before_anything_runs(tmp_path, capsys, fmu_dir, how):
    bad = _damage(Path(fmu_dir), tmp_path / "fmus", how)
    rc = cosim_main(["simulate", "--out", str(tmp_path / "r.csv"), "--duration", "0.01", "--settle", "0",
                     "--fmu-dir", str(bad)])
    _one_line(capsys, rc, 2, "GearRig.ssp", "build-fmu")
    assert not (tmp_path / "r.csv").exists()
    g = _grid(tmp_path / "g.toml")
    rc = cosim_main(["batch", "--grid", str(g), "--out", str(tmp_path / "d"), "--fmu-dir", str(bad),
                     "--workers", "1", "--no-progress"])
    _one_line(capsys, rc, 2, "GearRig.ssp")
    assert not (tmp_path / "d").exists()


def test_a_damaged_cache_names_the_cache_and_the_rebuild(tmp_path, capsys, fmu_dir, monkeypatch):
    from cosim import fmus

    cache = tmp_path / "cache"
    monkeypatch.setenv(fmus.CACHE_ENV, str(cache))
    monkeypatch.delenv(fmus.FMU_DIR_ENV, raising=False)
    target = fmus.cached_fmu_dir()
    _damage(Path(fmu_dir), target, "member_truncated")
    (target / fmus._COMPLETE).write_text(fmus.version_key() + "\n")
    rc = cosim_main(["simulate", "--out", str(tmp_path / "r.csv"), "--duration", "0.01", "--settle", "0"])
    _one_line(capsys, rc, 2, str(target), "build-fmu --force")


# --------------------------------------------------------------------------- the scenario function
def _other_function(**kw):
    """synthetic_rig with another TE: a different scenario function, same parameters."""
    out = batch.synthetic_rig(**kw)
    out["TE"] = out["TE"] * 2.0
    return out


def test_a_resume_with_another_scenario_function_reruns_never_keeps(tmp_path, capsys):
    """Results of one scenario function were kept by a rerun with another (same parameters): a
    dataset silently mixing two models. The manifest records the function; another one reruns."""
    sc = batch.expand_grid({"fault": ["healthy", "crack"], "speed_rpm": 600, "duration_s": 0.05,
                            "options": {"settle_s": 0.0}})
    r1 = batch.run_batch(sc, tmp_path, scenario=SYNTH, progress=False, processes=False)
    assert ds.read_manifest(tmp_path)["scenario"] == SYNTH
    r2 = batch.run_batch(sc, tmp_path, scenario=_other_function, progress=False, processes=False)
    assert r2.n_kept == 0 and r2.n_done == 2
    assert "scenario function" in capsys.readouterr().err
    assert {e["sha256"] for e in r1.entries}.isdisjoint({e["sha256"] for e in r2.entries})
    assert ds.read_manifest(tmp_path)["scenario"].endswith("_other_function")
    # a different grid into it, made with yet another function, cannot merge: one line, nothing changed
    before = _snapshot(tmp_path)
    other = batch.expand_grid({"fault": "broken", "speed_rpm": 600, "duration_s": 0.05,
                               "options": {"settle_s": 0.0}})
    with pytest.raises(ValueError, match="scenario function"):
        batch.run_batch(other, tmp_path, scenario=SYNTH, progress=False, processes=False)
    assert _snapshot(tmp_path) == before


# --------------------------------------------------------------------------- writing onto special files
def test_an_output_onto_a_device_or_symlink_is_written_through_never_replaced(tmp_path, capsys):
    """`--csv /dev/full` as root REPLACED the device node by a regular file (the atomic rename);
    `--csv /dev/stdout` would have replaced that symlink. Special files are written through (a full
    device is then one line, exit 2), a symlink's target is written atomically and the link kept."""
    import stat

    target = tmp_path / "real.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    ds.atomic_write_bytes(link, b"new")
    assert link.is_symlink() and target.read_bytes() == b"new"

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    import threading

    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()), daemon=True)
    reader.start()
    ds.atomic_write_bytes(fifo, b"through the pipe")
    reader.join(10)
    assert got == [b"through the pipe"] and stat.S_ISFIFO(os.lstat(fifo).st_mode)

    if os.geteuid() == 0 and os.path.exists("/dev/full"):
        full = tmp_path / "full"
        os.mknod(full, stat.S_IFCHR | 0o666, os.stat("/dev/full").st_rdev)
        rc = cosim_main(["stiffness", "--points-per-mesh", "8", "--csv", str(full)])
        _one_line(capsys, rc, 1, str(full), "No space left")
        assert stat.S_ISCHR(os.lstat(full).st_mode)


def test_simulate_checks_its_units_sidecar_before_running(tmp_path, capsys):
    (tmp_path / "run.units.json").mkdir()   # was: the run, the CSV written, then a traceback
    rc = cosim_main(["simulate", "--out", str(tmp_path / "run.csv"), "--duration", "0.01", "--settle", "0"])
    _one_line(capsys, rc, 2, "run.units.json", "folder")
    assert not (tmp_path / "run.csv").exists()


# --------------------------------------------------------------------------- run_batch from a script
_SCRIPT = """\
from cosim import batch
grid = batch.expand_grid({"preset": "rig", "fault": ["healthy", "crack"], "speed_rpm": 600,
                          "load_Nm": 0, "duration_s": 0.1, "seed": 0})
GUARD
    r = batch.run_batch(grid, "out", workers=2, scenario="cosim.batch:synthetic_rig", progress=False)
    print("result", r.n_done, r.n_failed)
"""


def _script(guarded: bool) -> str:
    if guarded:
        return _SCRIPT.replace("GUARD", 'if __name__ == "__main__":')
    return textwrap.dedent(_SCRIPT.replace("GUARD\n", "").replace("\n    ", "\n"))


@pytest.mark.parametrize("how", ["unguarded script", "stdin", "guarded script"])
def test_run_batch_from_a_script_without_a_main_guard_or_from_stdin(tmp_path, how):
    """Spawned workers re-import the main module: a script calling run_batch outside its
    ``if __name__ == "__main__":`` guard is refused before anything is written (naming the line);
    a script read from stdin, which no worker can re-import, runs in this process with a warning;
    a guarded script uses the workers."""
    script = tmp_path / "run.py"
    script.write_text(_script(how == "guarded script"))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-"] if how == "stdin" else [sys.executable, str(script)]
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
                       input=script.read_text() if how == "stdin" else None)
    if how == "unguarded script":
        assert r.returncode == 1 and f"run_batch called at {script}:4 outside `if __name__" in r.stderr, r.stderr
        assert "processes=False" in r.stderr and not (tmp_path / "out").exists()
        return
    assert r.returncode == 0 and "result 2 0" in r.stdout, r.stderr
    assert ("running the scenarios in this process" in r.stderr) == (how == "stdin"), r.stderr
    assert "WorkerDied" not in r.stdout + r.stderr and ds.verify_dataset(tmp_path / "out") == []


def test_batch_with_a_bad_scenario_announces_nothing_and_writes_nothing(tmp_path, capsys):
    g = _grid(tmp_path / "g.toml")
    out = tmp_path / "d"
    rc = cosim_main(["batch", "--grid", str(g), "--out", str(out), "--scenario", "nosuch:fn"])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == "" and not out.exists(), cap
    (line,) = cap.err.strip().splitlines()
    assert "scenario 'nosuch:fn'" in line and "cannot be imported" in line


@pytest.mark.parametrize("command", ["batch", "build-fmu", "build-fmu --native", "simulate"])
def test_an_empty_out_is_refused_not_the_current_folder(tmp_path, capsys, monkeypatch, command):
    """``--out ""`` (an unset shell variable) was the current folder: a batch wrote its dataset, and
    build-fmu its FMUs, into it. One line naming --out, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    grid = _grid(tmp_path / "g.toml")
    extra = ["--grid", str(grid), "--scenario", SYNTH] if command == "batch" else []
    rc = cosim_main([*command.split(), "--out", "", *extra])
    _one_line(capsys, rc, 2, "out must be a path, got ''")   # run_batch names it out, the CLIs --out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.toml"]


@pytest.mark.parametrize("missing, extra", [("torch", "ml"), ("matplotlib.pyplot", "cosim"), ("ecospy", "hosts")])
def test_a_command_missing_an_optional_package_says_which_extra_installs_it(capsys, missing, extra):
    """A command whose optional package the installation left out (gearte without its ml extra: no torch)
    ends with one line naming the package and the install command, exit 1, no traceback; a module missing
    that is none of the optional packages is a defect and still raises."""
    from cosim.outpaths import run_command

    def needs():
        raise ModuleNotFoundError(f"No module named {missing!r}", name=missing)

    assert run_command("gear-classify train", needs) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("gear-classify train: error: this command needs "), err
    assert missing.split(".")[0] in err and f"gearte[{extra}]" in err and "pip install" in err, err
    if missing == "torch":
        assert "download.pytorch.org/whl/cpu" in err, err     # the CPU build, not PyPI's CUDA one

    def bug():
        raise ModuleNotFoundError("No module named 'cosim.nosuch'", name="cosim.nosuch")

    with pytest.raises(ModuleNotFoundError):
        run_command("gear-cosim simulate", bug)


@pytest.mark.parametrize("command", ["train", "experiment"])
def test_a_thread_count_past_the_systems_limit_is_refused_naming_threads(tmp_path, capsys, command):
    """torch.set_num_threads(100000) killed the process (the OpenMP runtime cannot start the threads: a
    segmentation fault, exit -11, after the data were read); --threads is refused past
    MAX_TORCH_THREADS at parsing, one line, and 256 itself is taken."""
    from classifier.cli import MAX_TORCH_THREADS, build_parser, main

    argv = (["train", "--data", str(tmp_path / "d"), "--out", str(tmp_path / "m")] if command == "train" else
            ["experiment", "table5", "--quick", "--out", str(tmp_path / "r")])
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--threads", "100000"])
    _one_line(capsys, exc.value.code, 2, f"--threads must be in [1, {MAX_TORCH_THREADS}]", "got 100000")
    assert build_parser().parse_args([*argv, "--threads", str(MAX_TORCH_THREADS)]).threads == MAX_TORCH_THREADS
    assert os.listdir(tmp_path) == []
