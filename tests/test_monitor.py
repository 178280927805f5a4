"""`gear-classify monitor` (classifier/monitor.py) on small hand-made datasets.

The recordings are the batch's analytic stand-in (`cosim.batch.synthetic_rig`: a dip of 0.6 µm of TE
on the tooth at half a pinion revolution, tooth 25, for the broken tooth) through the dataset's own
sensor chain (`cosim.batch.scenario_arrays`), with each run's own white noise on the timed TE and the
accelerometer (the stand-in has no run-to-run scatter of its own). Fast: no FMU. The twin's physics
is tested in test_monitor_twin.py.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from classifier import monitor as mon
from classifier.cli import main
from cosim import batch
from cosim import dataset as ds

REPEATS = "seed=900,901,902,903"
TIMED_NOISE_RAD = 2e-8          # per sample; the broken stand-in's dip is 0.6 µm / 73 mm = 8 µrad


def make_dataset(folder: Path, recs: list[dict], duration_s: float = 2.0) -> Path:
    """A dataset of stand-in recordings: each dict gives fault, seed and optionally pinion, preset, load_Nm."""
    m = ds.new_manifest()
    for r in recs:
        p = ds.normalise_params({"preset": r.get("preset", "rig"), "fault": r["fault"], "speed_rpm": 600.0,
                                 "load_Nm": r.get("load_Nm", 10.0), "duration_s": duration_s, "seed": r["seed"],
                                 "pinion_specimen": r.get("pinion", 1), "mounting": r.get("pinion", 1),
                                 "accuracy_grade": 7})
        out = batch.synthetic_rig(fault=p["fault"], load_Nm=p["load_Nm"], duration_s=duration_s, preset=p["preset"],
                                  accuracy_grade=7, pinion_specimen=p["pinion_specimen"])
        arrays, extra = batch.scenario_arrays(out, p)
        rng = np.random.default_rng([r["seed"], p["pinion_specimen"]])
        arrays["te_timed_rad"] = arrays["te_timed_rad"] + TIMED_NOISE_RAD * rng.standard_normal(arrays["time_s"].size)
        arrays["accel_m_per_s2"] = (arrays["accel_m_per_s2"] * (1 + 0.01 * rng.standard_normal())
                                    + 0.05 * rng.standard_normal(arrays["accel_m_per_s2"].size))
        if "clipped" in r:
            extra["clipped_fraction"] = {"accel_m_per_s2": r["clipped"]}
        sid = ds.scenario_id(p)
        sha = ds.write_scenario(folder / ds.scenario_relpath(sid), arrays, ds.scenario_meta(p, **extra))
        m["scenarios"].append(ds.scenario_entry(p, status="done", sha256=sha))
    ds.write_manifest(folder, m)
    return folder


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    """Pinion 1: four repeats (900-903), a held-out healthy (0) and a broken tooth (0, clipped 2 %);
    pinion 2: the same gear type's repeats (for the pooled scale) and a healthy run."""
    d = tmp_path_factory.mktemp("mon") / "DATA"
    recs = [{"fault": "healthy", "seed": s} for s in (0, 900, 901, 902, 903)]
    recs += [{"fault": "broken", "seed": 0, "clipped": 0.02}]
    recs += [{"fault": "healthy", "seed": s, "pinion": 2} for s in (0, 900, 901, 902, 903)]
    return make_dataset(d, recs)


@pytest.fixture(scope="module")
def baseline(data, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("mon") / "BASE"
    assert main(["monitor", "baseline", "--data", str(data), "--select", "pinion_specimen=1", "--select", REPEATS,
                 "--out", str(out), "--pooled-from", str(data)]) == 0
    return out


def _one_line_refusal(capsys, argv, *words):
    try:
        code = main(argv)
    except SystemExit as exc:          # argparse's refusals (a missing or malformed option)
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert all(w in err for w in words), err
    return err


# --------------------------------------------------------------------------- the good path
def test_baseline_folder_is_checksummed_and_holds_the_repeats(baseline, data):
    doc = json.loads((baseline / mon.BASELINE_JSON).read_text())
    assert doc["format"] == mon.FORMAT and doc["n_repeats"] == 4 and doc["min_repeats"] == mon.MIN_REPEATS
    assert sorted(r["seed"] for r in doc["repeats"]) == [900, 901, 902, 903]
    assert doc["tsas_sha256"] == ds.sha256_file(baseline / mon.TSAS_NPZ)
    assert sorted(os.listdir(baseline)) == sorted(mon.BASELINE_FILES)      # no temporary file left
    lay = doc["channels"]["te_timed_rad"]["pinion"]
    assert (lay["teeth"], lay["samples_per_rev"], lay["revs_per_period"]) == (50, 1024, 3)
    assert doc["channels"]["te_timed_rad"]["gear"]["teeth"] == 150
    # the pooled scale comes from pinion 2 only (the baseline's own gear left out)
    assert lay["pooled"]["gears"] == [{"pinion_specimen": 2, "gear_specimen": 0, "mounting": 2}]
    assert lay["pooled"]["dof"] == 4          # its five healthy recordings: 5 - 1 degrees of freedom
    with np.load(baseline / mon.TSAS_NPZ) as z:
        assert z["te_timed_rad.pinion"].shape == (4, 3072)


def test_check_detects_the_broken_tooth_and_not_the_held_out_healthy(baseline, data, tmp_path):
    out = tmp_path / "CHECK"
    assert main(["monitor", "check", "--baseline", str(baseline), "--data", str(data), "--select", "pinion_specimen=1",
                 "--select", "seed=0", "--out", str(out), "--scale", "own"]) == 0
    doc = json.loads((out / "check.json").read_text())
    rows = {(r["label"], r["channel"], r["shaft"]): r for r in doc["rows"]}
    assert len(doc["rows"]) == 2 * 3 * 2 and doc["scale"] == "own" and doc["false_alarm_rate"] == 0.01
    for ch in ("te_timed_rad", "accel_m_per_s2"):
        b, h = rows[("broken", ch, "pinion")], rows[("healthy", ch, "pinion")]
        assert b["alarm"] and b["margin"] > 1 and b["faulty_tooth"] == 25       # the stand-in's dip at pi
        assert not h["alarm"] and h["margin"] < 1
        assert b["margin"] == pytest.approx(b["statistic"] / b["threshold"], rel=1e-12)
    # the count TE cannot see an 8 µrad dip under its 157 µrad count: no alarm, said as such
    assert not rows[("broken", "te_count_rad", "pinion")]["alarm"]
    assert rows[("broken", "accel_m_per_s2", "pinion")]["clipped_fraction"] == 0.02
    assert rows[("healthy", "te_timed_rad", "pinion")]["clipped_fraction"] is None
    table = list(csv.DictReader(io.StringIO((out / "check.csv").read_text())))
    assert len(table) == len(doc["rows"]) and set(mon.CSV_FIELDS) == set(table[0])
    pngs = sorted(out.glob("check-*.png"))
    assert len(pngs) == 2 and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def test_the_threshold_follows_the_stated_false_alarm_rate_and_the_lag_moves_the_tooth(baseline, data):
    base = mon.load_baseline(baseline)
    recs = mon.read_recordings(data, select={"pinion_specimen": ["1"], "fault_class": ["broken"]})
    lo = mon.check(base, recs, 0.001, "own")["doc"]["rows"]
    hi = mon.check(base, recs, 0.1, "own")["doc"]["rows"]
    for a, b in zip(lo, hi):             # a lower false-alarm rate is a higher threshold, same statistic
        assert a["threshold"] > b["threshold"] and a["statistic"] == b["statistic"]
    # a housing delay of two pitches (2 / (50 x 10 Hz) = 4 ms) names the tooth two earlier
    lag = mon.check(base, recs, 0.01, "own", lag_s={"accel_m_per_s2": 0.004})["doc"]["rows"]
    row = next(r for r in lag if r["channel"] == "accel_m_per_s2" and r["shaft"] == "pinion")
    assert row["lag_pitches"] == pytest.approx(2.0) and row["faulty_tooth"] == 23
    # the pooled scale (other gears' scatter) gives another threshold than the gear's own repeats
    pooled = mon.check(base, recs, 0.01)["doc"]
    assert pooled["scale"] == "pooled" and pooled["rows"][0]["threshold"] != lo[0]["threshold"]


def test_indicators_csv_has_every_indicator_of_every_recording(data, tmp_path):
    out = tmp_path / "ind.csv"
    assert main(["monitor", "indicators", "--data", str(data), "--select", "pinion_specimen=1", "--out", str(out)]) == 0
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert len(rows) == 6 * 3 * 2 and list(rows[0]) == list(mon.INDICATOR_FIELDS)
    from classifier import angle_domain as ad
    from classifier import indicators as ind

    r = next(x for x in rows if x["label"] == "broken" and x["channel"] == "te_timed_rad" and x["shaft"] == "pinion")
    (rec,) = mon.read_recordings(data, select={"pinion_specimen": ["1"], "fault_class": ["broken"]})
    t = ad.shaft_tsa(rec.arrays, rec.meta, "te_timed_rad", "pinion")
    ref = ind.condition_indicators(t.signal, t.teeth, t.revs_per_period)
    for k in ind.INDICATOR_NAMES:
        assert float(r[k]) == pytest.approx(ref[k], rel=1e-5)          # the CSV's 6 significant digits
    assert int(r["faulty_tooth"]) == 25


def test_trend_orders_by_the_given_key_and_refuses_without_one(baseline, data, tmp_path, capsys):
    out = tmp_path / "TREND"
    assert main(["monitor", "trend", "--baseline", str(baseline), "--data", str(data), "--select", "pinion_specimen=1",
                 "--select", "fault_class=healthy", "--order", "seed", "--out", str(out)]) == 0
    header = (out / "trend.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["order", "seed", "recording"] and len(header) == len(set(header)), header  # seed once
    rows = list(csv.DictReader(io.StringIO((out / "trend.csv").read_text())))
    seeds = [int(r["seed"]) for r in rows if r["channel"] == "te_timed_rad" and r["shaft"] == "pinion"]
    assert seeds == [0, 900, 901, 902, 903] and (out / "trend.png").read_bytes()[:4] == b"\x89PNG"
    assert [int(r["order"]) for r in rows if r["channel"] == "te_timed_rad" and r["shaft"] == "pinion"] == list(range(5))
    _one_line_refusal(capsys, ["monitor", "trend", "--baseline", str(baseline), "--data", str(data),
                               "--select", "pinion_specimen=1", "--out", str(tmp_path / "T2")], "--order", "recorded_utc")
    assert not (tmp_path / "T2").exists()
    _one_line_refusal(capsys, ["monitor", "trend", "--baseline", str(baseline), "--data", str(data),
                               "--select", "pinion_specimen=1", "--order", "fault_class", "--out", str(tmp_path / "T3")],
                      "--order fault_class", "two recordings share")


@pytest.mark.parametrize("order, words", [
    # a trend column of its own: the order value overwrote it (--order order put the seeds where the
    # x positions are; a meta key clipped_fraction put the recording's dict over each row's fraction)
    ("order", ["--order must not be a column the trend writes itself (order, recording, label, in_baseline,",
               "got 'order'"]),
    ("margin", ["--order must not be a column the trend writes itself", "margin", "got 'margin'"]),
    ("clipped_fraction", ["--order must not be a column the trend writes itself", "got 'clipped_fraction'"]),
    ("", ["--order must name a scenario parameter or meta key (e.g. seed), got ''"]),
    ("params", ["--order params: recording", "has params = a dict; the order must be a number (not NaN) or a text"]),
])
def test_trend_refuses_an_order_key_that_would_overwrite_a_column_or_cannot_order(baseline, data, tmp_path, capsys,
                                                                                  order, words):
    out = tmp_path / "T"
    _one_line_refusal(capsys, ["monitor", "trend", "--baseline", str(baseline), "--data", str(data), "--select",
                               "pinion_specimen=1", "--order", order, "--out", str(out)], *words)
    assert not out.exists() and os.listdir(tmp_path) == []


def test_the_reserved_order_names_are_the_trend_rows_fields(baseline, data):
    """`CHECK_ROW_FIELDS` is what a check row holds (so `ORDER_RESERVED` misses none); seed is the one
    field that is the recording's own parameter, allowed as --order."""
    recs = mon.read_recordings(data, "--data", mon.parse_select(["pinion_specimen=1"]))[:1]
    row = mon.check(mon.load_baseline(baseline), recs, 0.01)["doc"]["rows"][0]
    assert set(row) == set(mon.CHECK_ROW_FIELDS) and row["seed"] == recs[0].params["seed"]
    assert set(mon.ORDER_RESERVED) == {"order", *mon.CHECK_ROW_FIELDS} - {"seed"}


def test_help_and_docstring_name_both_families(capsys):
    import classifier

    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "1D-CNN" in text and "condition monitoring" in text and "monitor" in text
    assert "CNN" in classifier.__doc__ and "condition monitoring" in classifier.__doc__


# --------------------------------------------------------------------------- refusals
def test_baseline_refusals_are_one_line_and_write_nothing(data, tmp_path, capsys):
    out = tmp_path / "B"
    base = ["monitor", "baseline", "--out", str(out)]
    empty = tmp_path / "EMPTY"
    ds.write_manifest(empty, ds.new_manifest())
    cases = [
        (["--data", str(tmp_path / "nope")], ["--data", "no such folder"]),
        (["--data", str(tmp_path)], ["--data", "not a gearte dataset"]),
        (["--data", str(empty)], ["--data", "no finished recording"]),
        (["--data", str(data), "--select", "pinion_specimen=1"], ["broken", "--select fault_class=healthy"]),
        (["--data", str(data), "--select", "pinion_specimen=1", "--select", "seed=900,901"],
         ["2 healthy recordings", f"at least {mon.MIN_REPEATS} repeats"]),
        (["--data", str(data), "--select", "fault_class=healthy"], ["differ in pinion_specimen", "--select"]),
        (["--data", str(data), "--select", "colour=red"], ["--select 'colour'", "not a scenario parameter"]),
        (["--data", str(data), "--select", "seed=7"], ["--select seed=7", "matches no"]),
        (["--data", str(data), "--select", "pinion_specimen=1", "--select", REPEATS, "--channels", "te_m"],
         ["--channels", "'te_m'", "te_timed_rad"]),
        (["--data", str(data), "--select", "pinion_specimen=1", "--select", REPEATS, "--shafts", "wheel"],
         ["--shafts", "pinion, gear"]),
        (["--data", str(data), "--select", "pinion_specimen=2", "--select", REPEATS, "--pooled-from", str(empty)],
         ["--pooled-from", "no finished recording"]),
        (["--data", str(data), "--select", "pinion_specimen=1", "--select", REPEATS, "--pooled-from",
          str(data), "--pooled-select", "pinion_specimen=1"], ["--pooled-from", "no other gear"]),
        (["--data", str(data), "--select", "pinion_specimen=1", "--select", REPEATS, "--select", "seed"],
         ["--select", "KEY=VALUE"]),
    ]
    for extra, words in cases:
        _one_line_refusal(capsys, base + extra, *words)
        assert not out.exists(), extra
    # an output inside the dataset, an existing non-empty folder, a file
    for bad, words in ((data / "BASE", ["--out", "outside --data"]), (data, ["--out", "outside --data"]),
                       (tmp_path / "f.txt", ["--out", "not a folder"])):
        if bad.suffix:
            bad.write_text("x")
        _one_line_refusal(capsys, ["monitor", "baseline", "--data", str(data), "--select", "pinion_specimen=1",
                                   "--select", REPEATS, "--out", str(bad)], *words)
    assert not (data / "BASE").exists()
    full = tmp_path / "FULL"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    _one_line_refusal(capsys, ["monitor", "baseline", "--data", str(data), "--select", "pinion_specimen=1",
                               "--select", REPEATS, "--out", str(full)], "not empty", "never overwritten")
    assert os.listdir(full) == ["keep.txt"]
    # argparse's own refusals are one line too
    _one_line_refusal(capsys, ["monitor", "baseline", "--data", str(data)], "--out")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes anywhere")
def test_an_unwritable_out_is_refused(data, tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        _one_line_refusal(capsys, ["monitor", "baseline", "--data", str(data), "--select", "pinion_specimen=1",
                                   "--select", REPEATS, "--out", str(ro / "B")], "--out", "not writable")
    finally:
        ro.chmod(0o755)


def test_check_refuses_a_recording_of_another_gear_pair_or_mounting(baseline, data, tmp_path, capsys):
    other = make_dataset(tmp_path / "OTHER", [{"fault": "healthy", "seed": 0, "preset": "table2"},
                                              {"fault": "healthy", "seed": 1, "load_Nm": 0.0}])
    out = tmp_path / "C"
    base = ["monitor", "check", "--baseline", str(baseline), "--out", str(out)]
    cases = [
        (["--data", str(data), "--select", "pinion_specimen=2"], ["pinion_specimen 2, the baseline 1", "another gear"]),
        (["--data", str(other), "--select", "seed=0"], ["z1 19, the baseline 50", "another gear pair"]),
        (["--data", str(other), "--select", "seed=1"], ["load_Nm 0.0, the baseline 10.0", "operating point"]),
        (["--data", str(data), "--false-alarm-rate", "0.7"], ["--false-alarm-rate", "[1e-06, 0.5)"]),
        (["--data", str(data), "--false-alarm-rate", "x"], ["--false-alarm-rate", "invalid float"]),
        (["--data", str(data), "--scale", "fleet"], ["--scale", "own", "pooled"]),
        (["--data", str(data), "--select", "pinion_specimen=1", "--lag-s", "te_m=0.1"], ["--lag-s", "'te_m'"]),
        (["--data", str(data), "--select", "pinion_specimen=1", "--lag-s", "accel_m_per_s2=-1"], ["--lag-s", "[0, 1) s"]),
        (["--data", str(data), "--select", "pinion_specimen=1", "--lag-s", "accel_m_per_s2"], ["--lag-s", "CHANNEL=SECONDS"]),
        (["--data", str(tmp_path / "nope")], ["--data", "no such folder"]),
    ]
    for extra, words in cases:
        _one_line_refusal(capsys, base + extra, *words)
        assert not out.exists(), extra
    _one_line_refusal(capsys, ["monitor", "check", "--baseline", str(data), "--data", str(data), "--out", str(out)],
                      "--baseline", "not a baseline folder")
    # a damaged baseline is refused by its checksum
    bad = tmp_path / "BAD"
    bad.mkdir()
    for name in mon.BASELINE_FILES:
        (bad / name).write_bytes((baseline / name).read_bytes())
    with np.load(baseline / mon.TSAS_NPZ) as z:
        arrays = {k: z[k] * 1.01 for k in z.files}
    np.savez(bad / mon.TSAS_NPZ, **arrays)
    _one_line_refusal(capsys, ["monitor", "check", "--baseline", str(bad), "--data", str(data), "--out", str(out)],
                      "tsas_sha256", "changed")
    assert not out.exists()


def test_a_count_only_import_is_checked_on_its_count_te(tmp_path):
    """A recording without the timed TE or an accelerometer (an import of counts) has a baseline of its count TE
    only; asking for a channel it lacks is refused."""
    d = make_dataset(tmp_path / "D", [{"fault": "healthy", "seed": s} for s in (1, 2, 3)])
    m = ds.read_manifest(d)
    for e in m["scenarios"]:       # drop the channels a count import does not have
        sc = ds.read_entry(d, e)
        keep = {k: v for k, v in sc.arrays.items() if k in ("time_s", "encoder_in_counts", "encoder_out_counts",
                                                             "te_count_rad")}
        e["sha256"] = ds.write_scenario(d / e["file"], keep, sc.meta)
    ds.write_manifest(d, m)
    base = mon.fit_baseline(d, tmp_path / "B")
    assert base.channels == ["te_count_rad"]
    with pytest.raises(mon.MonitorError, match="--channels: recording .* has no channel 'te_timed_rad'"):
        mon.fit_baseline(d, tmp_path / "B2", channels=["te_timed_rad"])
    assert not (tmp_path / "B2").exists()


# --------------------------------------------------------------------------- the method's domain and hostile use
def test_records_of_too_few_averaging_periods_are_refused(baseline, data, tmp_path, capsys):
    """Below MIN_PERIODS whole periods the TSA keeps the timed TE's wander (a held-out healthy recording of 4
    periods alarmed at margin 5 on the twin): `baseline` and `check` refuse, naming the recording, its periods
    and the minimum. 1-s records at 600 rpm hold 2 whole periods of 3 pinion revolutions after the TSA's trim."""
    short = make_dataset(tmp_path / "SHORT", [{"fault": "healthy", "seed": s} for s in (0, 900, 901, 902)],
                         duration_s=1.0)
    err = _one_line_refusal(capsys, ["monitor", "baseline", "--data", str(short), "--out", str(tmp_path / "B")],
                            "--data", "seed0", f"at least {mon.MIN_PERIODS}")
    assert "2 whole averaging periods" in err
    _one_line_refusal(capsys, ["monitor", "check", "--baseline", str(baseline), "--data", str(short), "--select",
                               "seed=0", "--out", str(tmp_path / "C")], "seed0", f"at least {mon.MIN_PERIODS}")
    assert not (tmp_path / "B").exists() and not (tmp_path / "C").exists()
    assert mon.indicators_rows(mon.read_recordings(short, select={"seed": ["0"]}))    # no baseline: any length


def test_check_refuses_an_out_that_holds_its_data_or_is_not_empty(baseline, data, tmp_path, capsys):
    base = ["monitor", "check", "--baseline", str(baseline), "--data", str(data), "--select", "seed=0"]
    before = sorted(os.listdir(data.parent))
    for out in (data.parent, Path("/")):
        _one_line_refusal(capsys, base + ["--out", str(out)], "--out", "holds --data")
    assert sorted(os.listdir(data.parent)) == before
    full = tmp_path / "FULL"
    full.mkdir()
    (full / "check-old.png").write_bytes(b"stale")
    _one_line_refusal(capsys, base + ["--out", str(full)], "--out", "not empty")
    assert os.listdir(full) == ["check-old.png"]
    _one_line_refusal(capsys, ["monitor", "trend", "--baseline", str(baseline), "--data", str(data), "--select",
                               "pinion_specimen=1", "--order", "seed", "--out", str(full)], "--out", "not empty")


def test_the_false_alarm_rate_is_refused_where_the_bound_gives_no_threshold(baseline, data, tmp_path, capsys):
    """At 1e-12 the t factor of 3 degrees of freedom is 1e4: the threshold overflows. The lowest accepted rate
    gives a finite threshold above the one at 1 %, and its figure draws."""
    for rate in ("1e-12", "9e-7", "0.5", "nan"):
        _one_line_refusal(capsys, ["monitor", "check", "--baseline", str(baseline), "--data", str(data), "--select",
                                   "seed=0", "--false-alarm-rate", rate, "--out", str(tmp_path / "C")],
                          "--false-alarm-rate", "[1e-06, 0.5)")
    base = mon.load_baseline(baseline)
    recs = mon.read_recordings(data, select={"pinion_specimen": ["1"], "seed": ["0"]})
    lo, hi = (mon.check(base, recs, a, "own") for a in (mon.FALSE_ALARM_RATE_RANGE[0], 0.01))
    for a, b in zip(lo["doc"]["rows"], hi["doc"]["rows"]):
        assert math.isfinite(a["threshold"]) and a["threshold"] > b["threshold"]
    files = mon.check_files(lo, base)
    assert all(v[:8] == b"\x89PNG\r\n\x1a\n" for k, v in files.items() if k.endswith(".png"))


def test_select_with_an_empty_value_is_refused(data, tmp_path, capsys):
    for sel in ("seed=", "seed=900,", "seed= "):
        _one_line_refusal(capsys, ["monitor", "baseline", "--data", str(data), "--select", "pinion_specimen=1",
                                   "--select", sel, "--out", str(tmp_path / "B")], "--select", "empty value")
    assert not (tmp_path / "B").exists()


@pytest.fixture
def sigint_handled():
    """SIGINT handled by Python's default handler for the test (a suite started as a background job starts
    with SIGINT ignored), the handler found put back after it."""
    found = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, found)


def _check_with_ctrl_c_in_figure(baseline, data, out, monkeypatch):
    draw = mon.check_figure

    def figure_hit_by_ctrl_c(result, recording):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        except KeyboardInterrupt:     # what a library's broad except does
            pass
        return draw(result, recording)

    monkeypatch.setattr(mon, "check_figure", figure_hit_by_ctrl_c)
    return main(["monitor", "check", "--baseline", str(baseline), "--data", str(data), "--select", "pinion_specimen=1",
                 "--select", "seed=0", "--out", str(out)])


def test_a_ctrl_c_swallowed_inside_a_figure_still_stops_the_check(baseline, data, tmp_path, monkeypatch, capsys,
                                                                   sigint_handled):
    """A SIGINT that lands inside matplotlib (which may swallow or transform the KeyboardInterrupt) stops the
    command at its next checkpoint: exit 130, the one-line message, no output and no temporary folder, and
    the SIGINT handler it found put back."""
    code = _check_with_ctrl_c_in_figure(baseline, data, tmp_path / "C", monkeypatch)
    err = capsys.readouterr().err.strip()
    assert code == 130 and len(err.splitlines()) == 1 and "interrupted" in err, err
    assert os.listdir(tmp_path) == []
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler     # the handler is put back


def test_a_check_started_with_sigint_ignored_leaves_it_ignored(baseline, data, tmp_path, monkeypatch, capsys):
    """Started with SIGINT ignored (a background job, nohup), the command installs no handler of its own: the
    SIGINT is ignored, the check completes (exit 0, its report written) and SIGINT is still ignored."""
    found = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        code = _check_with_ctrl_c_in_figure(baseline, data, tmp_path / "C", monkeypatch)
        still = signal.getsignal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, found)
    err = capsys.readouterr().err
    assert code == 0, err
    assert (tmp_path / "C").is_dir() and os.listdir(tmp_path / "C")
    assert still is signal.SIG_IGN


def test_a_baseline_racing_another_into_the_same_out_is_refused(data, tmp_path, monkeypatch, capsys):
    """Two runs into one new --out: the one that renames second finds it filled (ENOTEMPTY) and says so."""
    checked = mon.check_out_dir

    def other_run_wins(out, *a, **k):
        p = checked(out, *a, **k)
        p.mkdir()
        (p / mon.BASELINE_JSON).write_text("{}")         # the winner's folder, renamed in meanwhile
        return p

    monkeypatch.setattr(mon, "check_out_dir", other_run_wins)
    out = tmp_path / "B"
    _one_line_refusal(capsys, ["monitor", "baseline", "--data", str(data), "--select", "pinion_specimen=1",
                               "--select", REPEATS, "--out", str(out)], "--out", "exists and is not empty")
    assert sorted(os.listdir(tmp_path)) == ["B"] and os.listdir(out) == [mon.BASELINE_JSON]


def test_the_lag_moves_every_bar_with_the_tooth_it_names(baseline, data):
    """With a lag, the figure's bars stand at the lag-corrected teeth: a permutation of the teeth that takes the
    largest bar's pitch to the reported tooth."""
    at = mon.lag_corrected_teeth(50, 1.3)
    assert sorted(at) == list(range(50)) and at[26] == 25 and at[0] == 49
    base = mon.load_baseline(baseline)
    recs = mon.read_recordings(data, select={"pinion_specimen": ["1"], "fault_class": ["broken"]})
    res = mon.check(base, recs, 0.01, "own", {"accel_m_per_s2": 0.004})
    for row in res["doc"]["rows"]:
        _, pt, _, tooth, _ = res["plots"][(row["recording"], row["channel"], row["shaft"])]
        assert mon.lag_corrected_teeth(pt.size, row["lag_pitches"])[int(np.argmax(pt))] == tooth == row["faulty_tooth"]


def test_a_missing_channel_names_the_baseline_as_the_owner_of_the_listed_channels(baseline, data):
    base = mon.load_baseline(baseline)
    rec = mon.read_recordings(data, select={"pinion_specimen": ["1"], "seed": ["0"]})[0]
    del rec.arrays["accel_m_per_s2"]
    with pytest.raises(mon.MonitorError, match="no channel 'accel_m_per_s2' of the baseline \\(the baseline's "
                                               "channels: te_timed_rad"):
        mon.check_matches(base, rec)
