"""`gear-cosim demo`: dataset of the five classes, plots, summary (stand-in rig, and the real one)."""

import json

import pytest

from cosim import dataset as ds
from cosim.cli import main
from cosim import demo
from cosim.demo import CLASSES


def _check_demo(out, capsys_text):
    m = ds.read_manifest(out / "dataset")
    recs = demo.recordings_only([e["params"] for e in m["scenarios"]])
    labels = [p["fault_class"] for p in recs]
    assert set(labels) == set(CLASSES) and len(labels) in (5, 5 * demo.PINIONS_PER_CLASS)
    if len(labels) > 5:     # real gears: grade 7, distinct pinions, each in its own mounting
        assert {e["params"]["accuracy_grade"] for e in m["scenarios"]} == {demo.REAL_GRADE}
        pins = [p["pinion_specimen"] for p in recs]
        assert len(set(pins)) == len(pins)
        assert "real gears" in capsys_text
    # every pinion's baseline: healthy repeats at BASELINE_SEEDS, shorter than the recordings
    by_id = {e["id"]: e for e in m["scenarios"]}
    for p in recs:
        first = by_id[p["baseline_of"]]["params"]
        assert first["fault_class"] == "healthy" and first["seed"] == demo.BASELINE_SEEDS[0]
        assert first["duration_s"] == demo.baseline_duration_s(p["speed_rpm"], p["duration_s"]) <= p["duration_s"]
        assert all(first[k] == p[k] for k in ("pinion_specimen", "mounting", "gear_specimen", "load_Nm"))
        reps = [e for e in m["scenarios"] if not e["params"].get("baseline_of")
                and {k: v for k, v in e["params"].items() if k != "seed"} ==
                {k: v for k, v in first.items() if k != "seed"}]
        assert sorted(e["params"]["seed"] for e in reps) == list(demo.BASELINE_SEEDS)
    assert len(m["scenarios"]) == len(recs) + len(demo.BASELINE_SEEDS) * len(
        {(p["pinion_specimen"], p["mounting"]) for p in recs})
    assert all(e["status"] == "done" for e in m["scenarios"]) and ds.verify_dataset(out / "dataset") == []
    for png in ("figure24_te_vibration.png", "figure26_encoder_te_bandpassed.png"):
        assert (out / png).stat().st_size > 10_000
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary) == list(CLASSES)
    for c in CLASSES:
        assert summary[c]["te_rms_um"] > 0 and summary[c]["accel_rms_m_per_s2"] > 0
        assert len(summary[c]["te_orders"]) == 3
        assert c in capsys_text


def test_demo_with_the_stand_in_rig(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--scenario", "cosim.batch:synthetic_rig", "--duration", "0.5",
               "--workers", "2", "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0, text
    _check_demo(out, text)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["healthy"]["te_orders"][0][0] == pytest.approx(50.0, abs=0.5)  # the mesh order leads
    # rerun: everything is kept
    rc = main(["demo", "--out", str(out), "--scenario", "cosim.batch:synthetic_rig", "--duration", "0.5",
               "--no-progress"])
    n_all = 5 * demo.PINIONS_PER_CLASS * (1 + len(demo.BASELINE_SEEDS))    # real gears, with baselines
    assert rc == 0 and f"{n_all} kept" in capsys.readouterr().out


def test_demo_real_rig_short(tmp_path, capsys, request):
    pytest.importorskip("cosim.rig")
    try:
        fmu_dir = request.getfixturevalue("native_fmu_dir")     # the build the demo runs by default
    except pytest.FixtureLookupError:
        pytest.skip("no fmu_dir fixture in conftest.py yet")
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--fmu-dir", str(fmu_dir), "--duration", "0.3", "--workers", "2",
               "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0, text
    _check_demo(out, text)


def test_gearte_demo_adds_the_classifier_above_both_packages(tmp_path, capsys):
    pytest.importorskip("torch")
    from gearte_demo.cli import main as demo_main

    out = tmp_path / "demo"
    rc = demo_main(["--out", str(out), "--scenario", "cosim.batch:synthetic_rig", "--duration", "1.0",
                    "--workers", "1", "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0, text
    _check_demo(out, text)
    res = json.loads((out / "classifier.json").read_text())
    for role in ("te", "vibration"):
        assert 0.0 <= res[f"{role}_accuracy"] <= 100.0 and f"{role}" in res
    assert res["n_recordings"] == 5 * demo.PINIONS_PER_CLASS     # the baseline repeats are not trained on
    assert "test accuracy" in text
    diag = json.loads((out / "diagnosis.json").read_text())
    assert "The CNN (TE" in diag["conclusion"] and diag["conclusion"] in text
    assert text.index("test accuracy") < text.index("against its own healthy baseline")


def _tsas(scenario, channels):
    from classifier import angle_domain as ad

    sc = ds.read_scenario(scenario["path"], sha256=scenario["sha256"])
    return {lab: ad.shaft_tsa(sc, channel=ch) for lab, ch in channels.items()}


def test_the_baseline_step_gives_what_baseline_detector_gives_and_runs_without_torch(tmp_path):
    """gearte-demo with torch hidden (the CNN step skipped) on the stand-in rig: diagnosis.json holds,
    for every recording and channel, BaselineDetector's margin against its own pinion's repeats (own
    threshold) and with the scale pooled over the other pinions' repeats; the stand-in's broken
    tooth (a deep dip once per revolution) is detected on every pinion by timed TE and housing."""
    import subprocess
    import sys

    from classifier.baseline import BaselineDetector, pooled_log_scale
    from classifier.unseen_gear import CHANNELS, FALSE_ALARM_RATE

    out = tmp_path / "demo"
    code = ("import sys\n"
            "class NoTorch:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] == 'torch':\n"
            "            raise ModuleNotFoundError(\"No module named 'torch'\", name=name)\n"
            "sys.meta_path.insert(0, NoTorch())\n"
            "from gearte_demo.cli import main\n"
            f"sys.exit(main(['--out', {str(out)!r}, '--scenario', 'cosim.batch:synthetic_rig', "
            "'--duration', '1.0', '--workers', '1', '--no-progress']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "torch is not installed" in r.stdout and not (out / "classifier.json").exists()
    diag = json.loads((out / "diagnosis.json").read_text())
    assert diag["conclusion"] in r.stdout and "The CNN" not in diag["conclusion"]
    m = ds.read_manifest(out / "dataset")
    entries = {e["id"]: {**e, "path": out / "dataset" / e["file"]} for e in m["scenarios"]}
    recs = [e for e in entries.values() if e["params"].get("baseline_of")]
    assert len(diag["pinions"]) == len(recs) == 5 * demo.PINIONS_PER_CLASS

    def repeats(e):
        first = entries[e["params"]["baseline_of"]]["params"]
        unit = {k: v for k, v in first.items() if k != "seed"}
        return [x for x in entries.values() if not x["params"].get("baseline_of")
                and {k: v for k, v in x["params"].items() if k != "seed"} == unit]

    rep_tsas = {e["id"]: [_tsas(x, CHANNELS) for x in repeats(e)] for e in recs}
    dets = {i: {lab: BaselineDetector(FALSE_ALARM_RATE).fit([t[lab] for t in ts]) for lab in CHANNELS}
            for i, ts in rep_tsas.items()}
    for p in diag["pinions"]:
        e = entries[p["id"]]
        rec = _tsas(e, CHANNELS)
        for lab in CHANNELS:
            d = dets[p["id"]][lab]
            assert p["by_method"]["own"][lab]["margin"] == pytest.approx(d.margin(rec[lab]), rel=1e-12)
            others = [dets[q][lab].statistics_ for q in dets if q != p["id"]]
            dp = BaselineDetector(FALSE_ALARM_RATE, pooled_scale=pooled_log_scale(others)).fit(
                [t[lab] for t in rep_tsas[p["id"]]])
            assert p["by_method"]["pooled"][lab]["margin"] == pytest.approx(dp.margin(rec[lab]), rel=1e-12)
    for method in ("own", "pooled"):
        cl = diag["classes"][method]
        assert {lab: v["detected"] for lab, v in cl["broken"].items() if lab != "count TE"} == \
            {"timed TE": demo.PINIONS_PER_CLASS, "housing": demo.PINIONS_PER_CLASS}
        assert set(diag["diagnosed"][method]["broken"]) >= {"timed TE", "housing"}
        assert all(n == 0 for n in diag["false_alarms"][method].values())    # healthy: another run of it
    n = demo.PINIONS_PER_CLASS
    assert f"broken on {n}/{n} pinions by timed TE and housing" in diag["conclusion"]


def test_gear_cosim_demo_never_imports_the_classifier():
    import subprocess
    import sys

    code = ("import sys, cosim.demo, cosim.cli; cosim.cli.build_parser(); "
            "print([m for m in sys.modules if m.startswith(('classifier', 'torch', 'gearte_demo'))])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr
