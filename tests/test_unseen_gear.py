"""gear-classify experiment unseen-gear: its statistics, specimen draw and grids, and the --quick run."""

import json
import subprocess
import sys

import numpy as np
import pytest

from classifier import unseen_gear as ug


def test_auc_is_the_mann_whitney_probability():
    assert ug.auc([0.0, 1.0], [0.5, 2.0]) == pytest.approx(0.75)      # 3 of 4 pairs ordered
    assert ug.auc([1.0, 1.0], [1.0, 1.0]) == pytest.approx(0.5)       # ties count one half
    assert ug.auc([0, 1, 2], [3, 4, 5]) == 1.0 and ug.auc([3, 4, 5], [0, 1, 2]) == 0.0


def test_bootstrap_interval_brackets_the_auc_and_is_degenerate_for_separated_pinions():
    assert ug.auc_interval(np.arange(16), np.arange(16) + 100) == (1.0, 1.0)
    rng = np.random.default_rng(0)
    neg, pos = rng.normal(0, 1, 32), rng.normal(1, 1, 32)
    lo, hi = ug.auc_interval(neg, pos)
    a = ug.auc(neg, pos)
    # Hanley & McNeil (1982) standard error of an AUC from n1 = n2 = 32 scores
    q1, q2 = a / (2 - a), 2 * a * a / (1 + a)
    se = np.sqrt((a * (1 - a) + 31 * (q1 - a * a) + 31 * (q2 - a * a)) / 32 ** 2)
    assert lo < a < hi
    assert hi - lo == pytest.approx(2 * 1.96 * se, rel=0.3)


def test_logistic_model_separates_separable_classes():
    rng = np.random.default_rng(1)
    centres = np.array([[0, 0], [4, 0], [0, 4]])
    y = np.repeat(np.arange(3), 40)
    X = centres[y] + rng.normal(0, 0.5, (120, 2))
    model = ug.fit_logistic(X, y, 3)
    assert (ug.predict_logistic(model, X).argmax(1) == y).mean() > 0.98


def test_pinion_draw_is_seeded_distinct_and_never_a_development_number():
    a, b = ug.draw_pinions(7, 30), ug.draw_pinions(8, 30)
    assert a == ug.draw_pinions(7, 30) and a != b
    assert len(set(a)) == 30 and min(a) >= ug.MIN_PINION_NUMBER


def test_condition_grid_gives_every_pinion_every_class_and_its_baseline_repeats():
    from cosim import batch

    cond = ug.Condition(7, 10.0, n_test=2, n_train=1, n_val=1)
    pins = ug.draw_pinions(3, 4)
    rl = ug.roles(cond, pins)
    assert rl == {"test": pins[:2], "val": pins[2:3], "train": pins[3:4]}
    scen = batch.expand_grid(ug.condition_grid(cond, pins, ug.FULL))
    assert len(scen) == 4 * (5 + len(ug.FULL.baseline_seeds))
    assert all(s["mounting"] == s["pinion_specimen"] for s in scen)
    assert sum("baseline_of" in s for s in scen) == 4 * 5


def test_quick_run_on_the_synthetic_rig_writes_report_results_and_figures(tmp_path):
    out = tmp_path / "report"
    proc = subprocess.run([sys.executable, "-m", "classifier.cli", "experiment", "unseen-gear", "--quick",
                           "--draw-seed", "5", "--out", str(out), "--data-out", str(tmp_path / "data"),
                           "--scenario", "cosim.batch:synthetic_rig", "--jobs", "1"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads((out / "results.json").read_text())
    assert doc["draw_seed"] == 5 and doc["quick"]
    res = doc["conditions"][0]
    assert res["pinions"]["test"] == ug.draw_pinions(5, 6)[:3]
    # the stand-in's broken tooth is a 0.6 µm dip on every revolution: against its own baseline the
    # timed TE finds it on every pinion, and the indicators separate it on unseen pinions
    assert res["indicators"]["timed TE"]["baseline"]["broken"]["detected"] == 3
    assert res["indicators"]["timed TE"]["indicator"]["broken"]["auc"] == 1.0
    for ch in ug.CHANNELS:
        for m in ("cnn", "cnn-residual"):
            assert 0.0 <= res["cnn"][ch][m]["accuracy_mean"] <= 100.0
    # every class's recordings, and the healthy repeats, state how much of the accelerometer clipped
    from cosim import dataset as cds

    n_scen = len(cds.read_manifest(tmp_path / "data" / ug.QUICK.conditions[0].tag)["scenarios"])
    clipped = res["clipped"]
    assert set(clipped) == set(ug.CLASSES) | {"healthy repeats"}
    assert sum(v["accel_m_per_s2"]["recordings"] for v in clipped.values()) == n_scen > 0
    assert all(0 <= v["accel_m_per_s2"]["clipped"] <= v["accel_m_per_s2"]["recordings"] for v in clipped.values())
    assert (out / "auc.png").stat().st_size > 0 and (out / "learning_curve.png").stat().st_size > 0
    text = (out / "report.md").read_text()
    rep = clipped["healthy repeats"]["accel_m_per_s2"]
    assert "Reading" in text and f" | {rep['clipped']} of {rep['recordings']} | " in text


def test_bad_options_are_one_line_and_exit_2(tmp_path):
    for extra in (["--draw-seed", "-1"], ["--data", str(tmp_path)]):
        proc = subprocess.run([sys.executable, "-m", "classifier.cli", "experiment", "unseen-gear", "--quick",
                               "--out", str(tmp_path / "r"), *extra], capture_output=True, text=True, cwd=tmp_path)
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_full_run(tmp_path):
    doc = ug.run_unseen_gear(tmp_path / "report", draw_seed=11, data_out=tmp_path / "data")
    main = doc["conditions"][0]
    assert len(main["pinions"]["test"]) >= 16


def test_by_specimen_split_tests_on_several_unseen_pinions_shared_by_every_class():
    from classifier.splits import RecordingInfo, assign_specimens, plan_by_specimen

    pins = list(range(100, 110))
    recs = [RecordingInfo(label=c, n_samples=5000, scenario_id=f"{c}-{p}", params={"pinion_specimen": p})
            for c in range(5) for p in pins]
    parts, plan = assign_specimens(recs, seed=3, n_test=4)
    assert all(plan[c]["test"] == [103, 104, 105, 106] and plan[c]["val"] == [107] for c in range(5))
    idx = plan_by_specimen(recs, 1000, 500, 20, seed=3, n_test=4)
    test_pins = {recs[i].params["pinion_specimen"] for i in idx.recording[idx.part == 2]}
    train_pins = {recs[i].params["pinion_specimen"] for i in idx.recording[idx.part == 0]}
    assert test_pins == {103, 104, 105, 106} and not test_pins & train_pins
    # n_test = 1 keeps the documented rotation
    assert assign_specimens(recs, seed=3)[1][0]["test"] == [103]
    with pytest.raises(ValueError, match="test pinion"):
        assign_specimens(recs, n_test=10)


def test_repeatability_of_two_repeats_differing_by_a_known_line():
    """Two repeats differing by A sin(10 theta) (+ a shaft-order-1 line that is removed): peak A, RMS
    A / sqrt 2, in µm along the line of action for TE."""
    import numpy as np

    from classifier import unseen_gear as ug
    from gearte_physics.presets import get_preset

    spr, rpp, A = 256, 3, 2e-6
    th = 2 * np.pi * np.arange(spr * rpp) / spr
    base = 1e-5 * np.cos(50 * th)
    other = base + A * np.sin(10 * th) + 5e-6 * np.sin(th)
    feat = {"rpp": rpp, "pinions": {1: {"repeats": {ch: [base, other] for ch in ug.CHANNELS}}}}
    r = ug.repeatability(feat)
    rb2_um = get_preset("rig").pair.gear.base_radius_m * 1e6
    assert r["timed TE"]["pairs"] == 1 and r["timed TE"]["unit"] == "um"
    assert r["timed TE"]["peak_max"] == pytest.approx(A * rb2_um, rel=1e-3)
    assert r["timed TE"]["rms_median"] == pytest.approx(A / np.sqrt(2) * rb2_um, rel=1e-9)
    assert r["housing"]["rms_max"] == pytest.approx(A / np.sqrt(2), rel=1e-9)
