"""The experiments (`gear-classify experiment NAME --quick`), the demo's quick comparison, the grid."""

import json
import os
import re
from pathlib import Path

import pytest
import torch

from classifier.experiments import EXPERIMENTS, get_experiment, grid_toml, run_experiment
from classifier.paper import PAPER_NOTES, PAPER_RESULTS
from classifier_fixtures import grid_dataset, write_dataset

torch.set_num_threads(1)



def test_the_notes_on_the_papers_numbers_hold_for_them_and_say_they_are_the_papers():
    """Each note says what the paper's printed accuracies reveal (their granularity: its test split's
    size). The Table 6 note read "The Table 6 accuracies are multiples of 0.2 %" beside a quick run's
    own numbers, multiples of 1 %: it must say whose numbers, and hold for the paper's (Table 5: two
    decimals of k/134, so within 0.005 pp of one; Tables 6 and 7: one decimal, multiples of 0.2)."""
    steps = {"table5": 100 / 134, "table6": 0.2, "table7": 0.2}
    assert set(PAPER_NOTES) == set(steps)
    for name, note in PAPER_NOTES.items():
        assert "the paper's" in note.lower(), note
        for cond in PAPER_RESULTS[name].values():
            for v in cond.values():
                k = round(v / steps[name])
                assert abs(v - k * steps[name]) <= (0.005 if name == "table5" else 1e-9) + 1e-12, (name, v)

def _check_report(out, exp_name, n_conditions, n_signals):
    exp = EXPERIMENTS[exp_name]
    doc = json.loads((out / "results.json").read_text())
    report = (out / "report.md").read_text()
    for split in exp.splits:
        for kind in ("curves", "confusion"):
            png = out / f"{kind}_{split}.png"
            assert png.is_file() and png.stat().st_size > 5000 and f"]({png.name})" in report
    trained = [r for r in doc["results"] if r.get("history")]
    assert len(trained) == n_conditions * n_signals * len(exp.splits)
    assert {r["split"] for r in doc["results"]} == set(exp.splits)
    assert "| paper |" in report and f"ours, `{exp.splits[0]}` split" in report
    # the paper's numbers (of the table the experiment repeats) appear in the same table as ours
    for r in doc["results"]:
        seed = PAPER_RESULTS[exp.paper_table_name][r["condition"]][r["role"]]
        assert r["paper_accuracy"] == seed and f"{seed:.2f}" in report
    # the report names the paths the user gave, never the install location
    import classifier

    install = str(Path(classifier.__file__).resolve().parents[1])
    assert install not in doc["dataset"]["path"] and install not in doc["command"]
    # a wheel user has no docs/ folder and no source files: pages are cited by their address
    from cosim import DOCS_URL, doc_url

    assert doc_url("physics.md") in report and doc_url("classifier.md") in report
    assert "docs/" not in report.replace(DOCS_URL + "/", "") and not re.search(r"\w\.py\b", report), report
    if {"paper", "by-specimen"} <= set(exp.splits):   # the report states what the pinions contribute
        assert "`paper` − `by-specimen` =" in report
    if exp.label_key != "fault_class":
        assert "Specimen control: the classes are `pinion_specimen` values" in report
    return doc


@pytest.mark.parametrize("name", list(EXPERIMENTS))
def test_quick_experiment_on_a_given_dataset_writes_its_report(tmp_path, name):
    exp = get_experiment(name, quick=True)
    data = grid_dataset(tmp_path / "data", exp.grid, difference=3.0)
    doc = run_experiment(name, tmp_path / "report", quick=True, data=data, epochs=3, log=lambda s: None)
    n_cond = len(exp.conditions)
    _check_report(tmp_path / "report", name, n_cond, len(exp.signals))
    if name.startswith("cross-speed"):   # the 60 rpm transfer test is reported beside the 600 rpm one
        assert {r["condition"] for r in doc["results"]} == {"600 rpm", "60 rpm"}
        transfer = [r for r in doc["results"] if r["condition"] == "60 rpm"]
        assert all(r["n_windows"]["test"] > 0 for r in transfer)
    if exp.label_key != "fault_class":   # the control: classes are the pinions
        assert doc["results"][0]["classes"] == list(exp.classes)


def test_quick_experiment_through_gear_cosim_batch(tmp_path):
    """The experiment writes a grid, runs `gear-cosim batch` (analytic stand-in scenario) and reports."""
    pytest.importorskip("cosim.batch")
    from classifier.cli import main

    rc = main(["experiment", "table5", "--quick", "--epochs", "2", "--out", str(tmp_path / "r"),
               "--scenario", "cosim.batch:synthetic_rig", "--data-out", str(tmp_path / "d"),
               "--workers", "1"])
    assert rc == 0
    assert (tmp_path / "d" / "manifest.json").is_file()
    # the grid is kept where the dataset keeps it (docs/dataset.md), no copy beside the folder
    assert sorted(os.listdir(tmp_path)) == ["d", "r"]
    assert (tmp_path / "d" / "grid.toml").read_text() == grid_toml(get_experiment("table5", quick=True).grid)
    _check_report(tmp_path / "r", "table5", 4, 2)
    # the page says what made it: the stand-in's recordings, no FMU
    doc = json.loads((tmp_path / "r" / "results.json").read_text())
    assert doc["made_with"]["fmu_build"] == "no FMU" and doc["made_with"]["n_recordings"] == doc["dataset"]["n_scenarios"]
    assert "Made with gearte" in (tmp_path / "r" / "report.md").read_text()


def test_a_report_folder_is_rerun_into_only_when_it_holds_an_earlier_run_of_the_same_experiment(tmp_path):
    """`--out` of an experiment: new, empty, or an earlier run of the same experiment and --quick (how
    docs/results/ is made again, and where unseen-gear resumes its CNNs); anything else is refused."""
    from classifier.experiments import check_report_dir, holds_earlier_run

    rep = tmp_path / "rep"
    rep.mkdir()
    assert check_report_dir(rep, "table5", True) == rep               # empty
    (rep / "results.json").write_text(json.dumps({"experiment": "table5", "quick": True}))
    (rep / "report.md").write_text("# old")
    assert check_report_dir(rep, "table5", True) == rep
    for name, quick in (("table6", True), ("table5", False)):
        with pytest.raises(ValueError, match=f"exists and is not empty.*earlier {name}{' --quick' if quick else ''} run"):
            check_report_dir(rep, name, quick)
    cache = tmp_path / "stopped"
    cache.mkdir()
    (cache / "cnn-tasks.json").write_text("{}")                     # unseen-gear stopped before its results
    assert holds_earlier_run(cache, "unseen-gear", True, ("cnn-tasks.json",))
    assert not holds_earlier_run(cache, "unseen-gear", True)
    (cache / "notes.txt").write_text("mine")
    assert not holds_earlier_run(cache, "unseen-gear", True, ("cnn-tasks.json",))
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "results.json").write_text("not json")
    assert not holds_earlier_run(tmp_path / "bad", "table5", False)


def test_every_results_page_can_be_made_again_by_its_documented_command():
    """docs/results/README.md's commands rerun each experiment into its folder (non-empty: the page)."""
    from classifier.experiments import check_report_dir

    results = Path(__file__).resolve().parents[1] / "docs" / "results"
    commands = (results / "README.md").read_text()
    folders = [d for d in sorted(results.iterdir()) if d.is_dir()]
    assert len(folders) >= 10
    for d in folders:
        assert f"gear-classify experiment {d.name} " in commands and f"--out docs/results/{d.name}`" in commands
        assert check_report_dir(d, d.name, False) == d


def _rerun_script():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "docs" / "results" / "rerun.py"
    spec = importlib.util.spec_from_file_location("results_rerun", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_rerun_script_runs_every_documented_command_in_the_tables_order(tmp_path, monkeypatch, capsys):
    """docs/results/rerun.py reads the README's table: a row for every results folder and file, in the
    table's order (table5 before table5-150-epochs, which reads its dataset; unseen-gear before its
    confirmation and after table6-by-specimen, whose accuracies its report quotes); --dry-run removes and runs nothing; datasets in gearte-data/ refuse a rerun from
    nothing unless --remove-datasets; an unknown --only target is refused naming the targets."""
    rerun = _rerun_script()
    results = Path(__file__).resolve().parents[1] / "docs" / "results"
    rows = rerun.commands()
    targets = [t for t, _ in rows]
    assert len(set(targets)) == len(targets)
    made = {d.name + "/" for d in results.iterdir() if d.is_dir()} | {f.name for f in results.glob("*.json")}
    assert made <= set(targets), made - set(targets)
    assert targets.index("table5/") < targets.index("table5-150-epochs/")
    assert targets.index("unseen-gear/") < targets.index("unseen-gear/confirmation.json")
    # unseen-gear's report quotes table6-by-specimen's accuracies (classifier.unseen_gear._by_specimen_reference)
    assert targets.index("table6-by-specimen/") < targets.index("unseen-gear/")
    assert rerun.removals("unseen-gear/confirmation.json") == []
    assert rerun.removals("pod/") == [results / "pod"]
    monkeypatch.setattr(rerun, "DATASETS", tmp_path / "gearte-data")
    monkeypatch.setattr(rerun, "ROOT", tmp_path)
    monkeypatch.setattr(rerun.subprocess, "run", lambda *a, **k: pytest.fail(f"ran {a}"))
    assert rerun.main(["--dry-run", "--only", "table5/,pod/"]) == 0
    out = capsys.readouterr().out
    assert out.index("gear-classify experiment table5 ") < out.index("gear-classify experiment pod ")
    (tmp_path / "gearte-data" / "table5").mkdir(parents=True)
    with pytest.raises(SystemExit) as e:
        rerun.main(["--dry-run"])
    assert e.value.code == 2 and "--remove-datasets" in capsys.readouterr().err
    assert rerun.main(["--dry-run", "--remove-datasets", "--only", "pod/"]) == 0
    assert (tmp_path / "gearte-data" / "table5").is_dir()          # a dry run removes nothing
    with pytest.raises(SystemExit) as e:
        rerun.main(["--only", "tabel5/"])
    assert e.value.code == 2 and "table5-150-epochs/" in capsys.readouterr().err


def test_grids_are_valid_batch_grids():
    from cosim._toml import tomllib
    batch = pytest.importorskip("cosim.batch")
    for name in EXPERIMENTS:
        for quick in (False, True):
            exp = get_experiment(name, quick)
            grid = tomllib.loads(grid_toml(exp.grid))
            scenarios = batch.expand_grid(grid)
            key = exp.label_key
            labels = {s[key] if key == "fault_class" else f"{key}={s[key]}" for s in scenarios}
            assert labels == set(exp.classes)
            if "by-specimen" in exp.splits:   # several pinions per class, each its own mounting
                for c in exp.classes:
                    pins = [s["pinion_specimen"] for s in scenarios if s["fault_class"] == c]
                    assert len(set(pins)) >= 2
                assert all(s["mounting"] == s["pinion_specimen"] for s in scenarios)


def test_experiment_refuses_a_dataset_that_lacks_a_class(tmp_path):
    data = write_dataset(tmp_path / "d", [{"preset": "table2", "fault": "healthy", "duration_s": 2.5,
                                           "load_Nm": 10.0}])
    with pytest.raises(ValueError, match="no scenario of class crack, pitting"):
        run_experiment("table5", tmp_path / "r", quick=True, data=data, log=lambda s: None)
    with pytest.raises(ValueError, match="experiment must be one of"):
        get_experiment("table9")


def test_quick_compare_for_the_demo(tmp_path):
    from classifier.demo import quick_compare

    data = write_dataset(tmp_path / "demo", [{"fault": f, "duration_s": 2.0} for f in
                                             ("healthy", "crack", "pitting", "broken", "double-crack")],
                         difference=3.0)
    r = quick_compare(data, epochs=5)
    assert 0 <= r["te_accuracy"] <= 100 and 0 <= r["vibration_accuracy"] <= 100
    assert r["te"]["signal"] == "te-timed-bandpass" and r["vibration"]["signal"] == "vib-housing"  # a_housing there
    assert r["seconds"] < 30


@pytest.mark.slow
@pytest.mark.parametrize("name", ["table5", "table7"])
def test_full_experiment(tmp_path, name):
    """The full runs behind docs/results/ (real rig through gear-cosim batch): ~10-20 min each."""
    exp = get_experiment(name)
    run_experiment(name, tmp_path / name, jobs=2)
    _check_report(tmp_path / name, name, len(exp.conditions), len(exp.signals))


def test_specimen_experiment_on_a_dataset_without_a_housing_names_the_channel(tmp_path):
    exp = get_experiment("table6-grade7", quick=True)
    data = grid_dataset(tmp_path / "data", exp.grid, drop_channels=("a_housing",))
    with pytest.raises(ValueError, match="needs channel 'a_housing'.*housing accelerometer output"):
        run_experiment("table6-grade7", tmp_path / "r", quick=True, data=data, epochs=1, log=lambda s: None)


def test_specimen_experiments_say_which_fmu_outputs_they_need():
    from classifier.experiments import NEEDS

    for name, exp in EXPERIMENTS.items():
        if "accuracy_grade" in exp.grid:
            assert {"accuracy_grade", "pinion_specimen", "mounting", "a_housing"} <= set(NEEDS[name])
            assert exp.grid["accuracy_grade"] == 7
            assert exp.repeats >= 3


def test_reports_name_datasets_relative_to_where_the_command_ran(tmp_path, monkeypatch):
    from classifier.experiments import default_data_dir, get_experiment, run_relative
    from classifier.report import display_path

    monkeypatch.chdir(tmp_path)
    assert default_data_dir(get_experiment("table5", quick=True)) == Path("gearte-data/table5-quick")
    assert run_relative(tmp_path / "gearte-data" / "table5") == "gearte-data/table5"
    assert run_relative("/elsewhere/data") == "/elsewhere/data"
    assert display_path("/work/main/build/datasets/table5") == "build/datasets/table5"
