"""gear-classify experiment pod and baseline-checks: grids, quick runs on the synthetic rig, bad options."""

import json
import subprocess
import sys

import pytest

from classifier import baseline_checks as bc
from classifier import pod_experiment as pe


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "classifier.cli", "experiment", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=900)


def test_fault_ladder_spans_the_crack_path_and_ends_with_the_rigs_pitting():
    """Crack depths from 0.2 mm to below the full path 2 h_root (a broken tooth), c2 only beyond the
    centre line; the largest pits are the rig's own pitting (4/2/4 mm x 2 mm x 1 mm = 20 mm²)."""
    from gearte_physics.faults import parse_fault

    path = pe.rig_crack_path_mm()
    assert path == pytest.approx(2 * 1.07414, rel=1e-4)
    sizes = pe.FULL.sizes()
    cracks = [s for s in sizes if s.kind == "crack"]
    assert cracks[0].a == 0.2 and cracks[-1].a < path
    for s in sizes:
        fs = parse_fault(json.loads(s.fault) if s.fault.startswith("{") else s.fault, "rig")
        if s.kind == "crack":
            f = fs.faults[0]
            assert (f.c1_m + f.c2_m) * 1e3 == pytest.approx(s.a, rel=1e-9)
            assert f.c2_m == 0 or f.c1_m * 2e3 == pytest.approx(path, rel=1e-9)
    assert [s.a for s in sizes if s.kind == "pits"][-1] == 20.0
    assert pe.run_order(sizes)[0].kind == "broken" and pe.run_order(sizes)[-1].label == cracks[0].label


def test_pod_grid_gives_every_pinion_every_size_and_its_baseline():
    from cosim import batch

    pins = pe.draw_pinions(4, 8)
    assert pins == pe.draw_pinions(4, 8) and len(set(pins)) == 8 and min(pins) >= pe.MIN_PINION_NUMBER
    scen = batch.expand_grid(pe.load_grid(pe.FULL, pins, 10.0))
    n_sizes = len(pe.FULL.sizes())
    assert len(scen) == 8 * (n_sizes + len(pe.FULL.baseline_seeds))
    assert all(s["mounting"] == s["pinion_specimen"] for s in scen)
    assert {s["duration_s"] for s in scen} == {16.0}
    assert pe.FULL.lengths(30.0) == pe.FULL.lengths(10.0) == pe.FULL.lengths(0.0) == (1.0, 4.0, 16.0)


def test_checks_grids_test_every_pinion_five_times_and_remount_into_other_mountings():
    from cosim import batch

    pins, rem = bc.draw_specimens(9, bc.FULL.n_pinions)
    first, second = bc.grids(bc.FULL, pins, rem)
    a, b = batch.expand_grid(first), batch.expand_grid(second)
    assert len(a) == 40 * 5 and all(s["mounting"] == s["pinion_specimen"] for s in a)
    assert len(b) == 16 * len(bc.REMOUNT_CLASSES) and all(s["mounting"] != s["pinion_specimen"] for s in b)
    assert not set(rem) & set(pins)


def test_truncation_keeps_the_first_seconds_of_both_time_bases():
    """Cut at 1 s + 0.05 ms: the boundary lies half an encoder sample (and a quarter of an accelerometer
    sample) away from every instant, so the counts do not depend on rounding: 10001 and 10241."""
    import numpy as np

    arrays = {"time_s": 0.2 + np.arange(20000) / 1e4, "te_timed_rad": np.zeros(20000),
              "accel_time_s": 0.2 + np.arange(20480) / 10240, "accel_m_per_s2": np.zeros(20480)}
    out = bc.truncate_recording(arrays, 1.0 + 0.5e-4)
    assert out["time_s"].size == out["te_timed_rad"].size == 10001
    assert out["accel_time_s"].size == out["accel_m_per_s2"].size == 10241


def test_quick_pod_on_the_synthetic_rig_writes_report_results_and_figures(tmp_path):
    out, data = tmp_path / "pod", tmp_path / "data"
    proc = _cli("pod", "--quick", "--draw-seed", "5", "--out", str(out), "--data-out", str(data),
                "--scenario", "cosim.batch:synthetic_rig", "--workers", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads((out / "results.json").read_text())
    assert doc["draw_seed"] == 5 and doc["pinions"] == pe.draw_pinions(5, 3) and not doc["partial"]
    cell = doc["conditions"][0]["cells"]["2 s|timed TE"]
    # the stand-in's broken tooth is a 0.6 µm dip every revolution: every pinion's baseline finds it
    assert cell["baseline-pooled"]["per_size"]["broken"]["hits"] == 3
    for m in pe.METHODS:
        for s in pe.QUICK.sizes():
            ps = cell[m]["per_size"][s.label]
            assert ps["n"] == 3 and ps["ci95"][0] <= ps["pod"] <= ps["ci95"][1]
    assert "Reading" in (out / "report.md").read_text() and "Made with gearte" in (out / "report.md").read_text()
    assert doc["made_with"]["fmu_build"] == "no FMU"
    assert (out / "pod.png").stat().st_size > 0 and (out / "ahat_vs_a.png").stat().st_size > 0
    # the same datasets analysed again (--data): the same detections
    again = _cli("pod", "--quick", "--draw-seed", "5", "--out", str(tmp_path / "again"), "--data", str(data),
                 cwd=tmp_path)
    assert again.returncode == 0, again.stderr[-2000:]
    doc2 = json.loads((tmp_path / "again" / "results.json").read_text())
    assert doc2["conditions"][0]["cells"]["2 s|timed TE"]["baseline"]["per_size"] == cell["baseline"]["per_size"]


def test_quick_baseline_checks_on_the_synthetic_rig(tmp_path):
    out = tmp_path / "checks"
    proc = _cli("baseline-checks", "--quick", "--draw-seed", "5", "--out", str(out), "--data-out",
                str(tmp_path / "data"), "--scenario", "cosim.batch:synthetic_rig", "--workers", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads((out / "results.json").read_text())
    for ch in bc.CHANNELS:
        for m in bc.FAR_METHODS:
            r = doc["false_alarms"][ch][m]["0.01"]
            assert r["tests"] == 4 * 5 and r["ci95"][0] <= r["rate"] <= r["ci95"][1]
    # the stand-in ignores the mounting: the remounted broken tooth is the same 0.6 µm dip
    assert doc["remount"]["timed TE"]["baseline-pooled"]["broken"]["flagged"] == 3
    assert (out / "false_alarms.png").stat().st_size > 0 and "Reading" in (out / "report.md").read_text()


@pytest.mark.parametrize("args", [["pod", "--quick", "--conditions", "g7-5Nm"], ["pod", "--quick", "--epochs", "3"],
                                  ["baseline-checks", "--quick", "--conditions", "g7-10Nm"],
                                  ["baseline-checks", "--quick", "--data", "/nonexistent/x"],
                                  ["pod", "--quick", "--draw-seed", "-2"]])
def test_bad_options_are_one_line_exit_2_and_nothing_written(tmp_path, args):
    proc = _cli(*args, "--out", str(tmp_path / "r"), cwd=tmp_path)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "r").exists() and not (tmp_path / "gearte-data").exists()


@pytest.mark.slow
def test_full_pod(tmp_path):
    """The committed POD (docs/results/pod): the broken tooth is found against the pooled baseline
    on timed TE and housing at 10.3 N·m (16 s) on at least 7 of the 8 unseen pinions."""
    doc = pe.run_pod(tmp_path / "pod", draw_seed=11, data_out=tmp_path / "data")
    cells = doc["conditions"][0]["cells"]
    for ch in ("timed TE", "housing"):
        assert cells[f"16 s|{ch}"]["baseline-pooled"]["per_size"]["broken"]["hits"] >= 7


@pytest.mark.slow
def test_full_baseline_checks(tmp_path):
    """200 healthy tests per channel; the stated 1 % lies in the Clopper-Pearson interval of the pooled
    baseline on timed TE and housing."""
    doc = bc.run_baseline_checks(tmp_path / "checks", draw_seed=11, data_out=tmp_path / "data")
    for ch in ("timed TE", "housing"):
        r = doc["false_alarms"][ch]["baseline-pooled"]["0.01"]
        assert r["tests"] == 200 and r["holds"]
