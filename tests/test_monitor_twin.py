"""`gear-classify monitor` on the rig twin, and on the same recordings written out as a rig's CSV files
and imported (`cosim.measured.export_twin_recording`, `gear-cosim import`).

Each pinion (grade 7, 10 N·m, 600 rpm, run-to-run scatter on, its own mounting) has healthy repeats
(`baseline_seeds`), a held-out healthy recording (seed 0) and a broken tooth (seed 0). On both paths
`monitor baseline` (the repeats) then `monitor check` (the held-out healthy and the broken) must
detect the broken tooth on the timed TE and the housing accelerometer (the pinion's TSA), raise no
alarm on the held-out healthy recordings, write the JSON and the PNGs, and give the same verdicts.

The broken tooth is on the pinion: the verdicts asserted are those of the pinion's TSA. The gear's TSA
(one gear revolution, which holds the pinion's three) is checked too and reported; its verdicts must
agree between the paths except where a margin lies within 10 % of the threshold (healthy gear-TSA
margins reach 0.99 in the eight-pinion run; the two paths' statistics differ by a few per cent).

Why the verdicts can agree although the two paths differ: the import's time-interval angle is the
twin's disc angle interpolated between edges (`cosim.measured.twin_edge_times`), the twin's the same
angle quantised on its 80 MHz counter clock (0.8 µrad at 600 rpm), and the import's record starts at
the first instant both encoders have two edges behind them (a fraction of a sample later); the
accelerometer samples are the same numbers. These change each statistic by a small fraction of the
repeat scatter, while the broken tooth's margin and the healthy ones' sit well away from 1. The count
TE is not compared: the twin rounds its counts to the nearest edge, the edges' counts are the edges
passed (up to one count apart).

CI variant: one pinion, 2 s records (6 hunting periods), four repeats, the threshold's spread from the
pinion's own repeats. Slow variant (`-m slow`): eight pinions drawn at random, 4 s, five repeats, of
which four form the baseline and the fifth is held out beside seed 0, asserted with the pooled scale
(the other seven pinions' healthy recordings, `--pooled-from`), the own scale's margins reported;
its numbers are in docs/condition-monitoring.md.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from classifier import monitor as mon
from cosim import batch
from cosim import dataset as ds
from cosim import measured

DONE_CHANNELS = ("te_timed_rad", "accel_m_per_s2")
"""The channels the broken tooth must be found on (the pinion's TSA): timed TE and the housing."""


def grid(pinions, duration_s: float, baseline_seeds) -> dict:
    return {"preset": "rig", "accuracy_grade": 7, "speed_rpm": 600.0, "load_Nm": 10.0, "duration_s": duration_s,
            "seed": 0, "baseline_seeds": list(baseline_seeds),
            "specimens": [{"fault": f, "pinion_specimen": p, "mounting": p} for p in pinions for f in ("healthy", "broken")]}


def export_and_import(twin: Path, work: Path) -> Path:
    """Every recording of `twin` as edge and accelerometer CSVs, one import spec, imported into work/MEASURED
    (the CSVs are removed afterwards: 11 MB per second of recording)."""
    files = work / "files"
    files.mkdir(parents=True)
    recs, meta = [], None
    for e in ds.read_manifest(twin)["scenarios"]:
        sc = ds.read_entry(twin, e)
        recs.append(measured.export_twin_recording(sc, files, e["id"]))
        meta = sc.meta
    rig = {"z1": meta["z1"], "z2": meta["z2"], "encoder_counts_per_rev": meta["encoder_counts_per_rev"],
           "fs_hz": meta["fs_hz"], "accel_fs_hz": meta["accel_fs_hz"]}
    measured.write_spec(files / "spec.toml", rig, recs)
    out = work / "MEASURED"
    measured.import_recordings(files / "spec.toml", out)
    shutil.rmtree(files)
    return out


def monitor_path(data: Path, work: Path, pinions, repeats, held_out, scales) -> dict:
    """`monitor baseline` + `monitor check` per pinion; {(pinion, label, seed, channel, shaft, scale): row}."""
    rows = {}
    for p in pinions:
        base_dir = work / f"BASE-{p}"
        mon.fit_baseline(data, base_dir, select={"pinion_specimen": [str(p)], "seed": [str(s) for s in repeats]},
                         pooled_from=data if "pooled" in scales else None)
        for scale in scales:
            out = work / f"CHECK-{p}-{scale}"
            doc = mon.run_check(base_dir, data, out, select={"pinion_specimen": [str(p)],
                                                             "seed": [str(s) for s in held_out]}, scale=scale)
            assert json.loads((out / "check.json").read_text()) == json.loads(json.dumps(doc))
            pngs = list(out.glob("check-*.png"))
            assert len(pngs) == len(held_out) + 1          # each held-out healthy and the broken tooth (seed 0)
            assert all(f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 20_000 for f in pngs)
            for r in doc["rows"]:
                rows[(p, r["label"], r["seed"], r["channel"], r["shaft"], scale)] = r
    return rows


def done_when(twin: Path, measured_dir: Path, work: Path, pinions, repeats, held_out, scales,
              asserted=None) -> dict:
    """Both paths (`twin` and its import `measured_dir`); asserts the done-when on the scales `asserted`
    (default all) and the same verdicts on every scale; returns the numbers (margins per path)."""
    asserted = scales if asserted is None else asserted
    paths = {"twin": monitor_path(twin, work / "twin", pinions, repeats, held_out, scales),
             "import": monitor_path(measured_dir, work / "import", pinions, repeats, held_out, scales)}
    summary: dict = {}
    for name, rows in paths.items():
        for key, r in rows.items():
            p, label, seed, ch, shaft, scale = key
            if ch in DONE_CHANNELS and shaft == "pinion" and scale in asserted:
                if label == "broken":
                    assert r["alarm"], (name, key, r["margin"])
                else:
                    assert not r["alarm"], (name, key, r["margin"])
            if ch in DONE_CHANNELS:    # the same verdicts on both paths
                a, b = paths["twin"][key], paths["import"][key]
                if shaft == "pinion":
                    assert a["alarm"] == b["alarm"], (key, a["margin"], b["margin"])
                else:                  # the gear's TSA: a margin at the threshold may fall either side
                    assert a["alarm"] == b["alarm"] or (abs(a["margin"] - 1) < 0.1 and abs(b["margin"] - 1) < 0.1), \
                        (key, a["margin"], b["margin"])
            s = summary.setdefault(f"{name} {scale} {r['name']} {shaft}", {"broken": [], "healthy": []})
            s["broken" if label == "broken" else "healthy"].append(round(r["margin"], 3))
    return summary


@pytest.fixture(scope="module")
def one_pinion(tmp_path_factory, native_fmu_dir) -> Path:
    out = tmp_path_factory.mktemp("twin") / "TWIN"
    r = batch.run_batch(batch.expand_grid(grid([1001], 2.0, [900, 901, 902, 903])), out, fmu_dir=native_fmu_dir,
                        progress=False, workers=2)
    assert r.n_done == 6, r.failed
    return out


@pytest.fixture(scope="module")
def one_pinion_imported(one_pinion, tmp_path_factory) -> Path:
    return export_and_import(one_pinion, tmp_path_factory.mktemp("import"))


def test_monitor_finds_the_broken_tooth_on_the_twin_and_on_its_imported_csvs(one_pinion, one_pinion_imported,
                                                                              tmp_path):
    summary = done_when(one_pinion, one_pinion_imported, tmp_path, [1001], [900, 901, 902, 903], [0], ("own",))
    print(json.dumps(summary, indent=1))


def test_imported_twin_recordings_are_measured_recordings(one_pinion, one_pinion_imported):
    """The import of the twin's CSVs carries no simulator parameter, says it is measured, and its timed TE
    is the twin's to the counter clock's resolution (after the grating's constant sub-count offset)."""
    m = one_pinion_imported
    for e in ds.read_manifest(m)["scenarios"]:
        sc = ds.read_entry(m, e)
        assert sc.meta["source"] == "measured" and not set(ds.SIMULATOR_PARAMS) & set(e["params"])
        assert "fmu_guids" not in sc.meta and sc.meta["encoder_zero"] == {"in": "encoder_in_first_count",
                                                                          "out": "encoder_out_first_count"}
        twin_e = next(t for t in ds.read_manifest(one_pinion)["scenarios"] if t["id"] == e["recording_id"])
        tw = ds.read_entry(one_pinion, twin_e)
        assert tw.meta["source"] == "twin"
        # the import's samples sit start_s later on the twin's clock: compare at the same instants
        t = sc["time_s"] + sc.meta["record_start_s"]
        te_twin = np.interp(t, tw["time_s"], tw["te_timed_rad"])
        d = sc["te_timed_rad"] - te_twin
        d = d - np.mean(d)
        # 0.8 µrad of pinion angle per clock tick (times z1/z2 on TE) plus the interpolation of the twin's
        # channel between its own samples (TE moves ~1 µrad per 100 µs sample at the mesh rate)
        assert np.sqrt(np.mean(d ** 2)) < 1.5e-6, np.sqrt(np.mean(d ** 2))


@pytest.mark.slow
def test_monitor_on_eight_random_pinions_both_paths(tmp_path_factory, fmu_dir):
    """The full check (about 10 min of simulation on two workers): eight pinions drawn at random, 4 s.
    GEARTE_MONITOR_TWIN=<dataset> reuses a dataset of this grid."""
    rng = np.random.default_rng(np.random.SeedSequence([0x4D4F4E49, 2212]))
    pins = sorted(int(v) for v in rng.choice(2**31 - 1000, size=8, replace=False) + 1000)
    work = tmp_path_factory.mktemp("full")
    twin = Path(os.environ["GEARTE_MONITOR_TWIN"]) if os.environ.get("GEARTE_MONITOR_TWIN") else work / "TWIN"
    if not os.environ.get("GEARTE_MONITOR_TWIN"):
        r = batch.run_batch(batch.expand_grid(grid(pins, 4.0, [900, 901, 902, 903, 904])), twin, fmu_dir=fmu_dir,
                            progress=False, workers=2)
        assert r.n_done == 8 * 7, r.failed
    # asserted on the pooled scale, what `monitor check` uses when the baseline has one: with four repeats
    # the own scale's threshold is as wide as the repeats scatter, and a pinion whose accelerometer clips
    # (1 % of its samples at the DAQ's range) scatters so widely that its own threshold misses the tooth
    measured_dir = export_and_import(twin, work / "import-files")
    summary = done_when(twin, measured_dir, work, pins, [900, 901, 902, 903], [0, 904], ("own", "pooled"),
                        asserted=("pooled",))
    print(json.dumps({"pinions": pins, "margins": summary}, indent=1))
