#!/usr/bin/env python3
"""Repeatability of the rig twin: two runs of the same specimen and mounting, with and without the
run-to-run scatter (`cosim.scatter`), compared by their time-synchronous averages.

Two scenarios differing only in ``seed`` (two measurements of the same gear: rig preset, ISO grade 7,
pinion 1, gear 1, mounting 1, healthy, 600 rpm, 4 s) at 10 N·m and at "0 N·m" (the rig's 0.3 N·m
drag), each with ``run_scatter`` true and false. For each channel (timed TE, count TE, housing
acceleration) the pinion TSA over the hunting period (3 pinion revolutions, 1024 samples per
revolution from the input encoder's counts: `classifier.angle_domain.shaft_tsa`) of run 2 minus
run 1, pinion orders 0-3 removed (the shaft-rate content a baseline comparison discards), and its
peak |.| and RMS: µm of TE along the line of action (x the gear's base radius) and m/s².

    python benchmarks/repeatability.py [--fmu-dir DIR] [--duration 4] [--out docs/results/repeatability.json]

Ends with one JSON line (the same object the --out file holds).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from classifier.angle_domain import shaft_tsa                      # noqa: E402
from classifier.provenance import made_with_metas                  # noqa: E402
from cosim import batch, dataset as ds                            # noqa: E402

CHANNELS = {"te_timed_rad": "um", "te_count_rad": "um", "accel_m_per_s2": "m/s2"}
SPECIMEN = {"preset": "rig", "accuracy_grade": 7, "pinion_specimen": 1, "gear_specimen": 1, "mounting": 1,
            "fault": "healthy", "speed_rpm": 600.0}
REMOVED_PINION_ORDERS = 3


def remove_low_orders(tsa: np.ndarray, revs_per_period: int, max_order: int = REMOVED_PINION_ORDERS) -> np.ndarray:
    """The TSA with its pinion orders 0..max_order removed (FFT bins 0..max_order x revs_per_period)."""
    spec = np.fft.rfft(tsa)
    spec[: max_order * revs_per_period + 1] = 0.0
    return np.fft.irfft(spec, n=tsa.size)


def run(params: dict, fmus: dict) -> tuple[dict, dict]:
    r = batch.run_scenario(params, **fmus)
    if r["status"] != "done":
        raise SystemExit(f"scenario {r['id']} failed: {r['error']}")
    with np.load(io.BytesIO(r["data"]), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "meta_json"}
        meta = json.loads(str(z["meta_json"]))
    return arrays, meta


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu-dir", default=None)
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    import gearte_physics.presets as presets

    rb2_m = presets.get_preset("rig").pair.gear.base_radius_m
    t0 = time.perf_counter()
    from cosim.fmus import resolve_fmu_dir, resolved_fmu_build

    fmu_dir = resolve_fmu_dir(a.fmu_dir)     # the FMUs and what they are, recorded in each run's meta
    fmus = {"fmu_dir": str(fmu_dir), "fmu_guids": batch.fmu_guids(fmu_dir),
            "project_version": ds.new_manifest()["project_version"],
            "fmu_build": resolved_fmu_build(fmu_dir, a.fmu_dir)}
    rows, metas = [], []
    for load in (10.0, 0.0):
        for on in (True, False):
            runs = []
            for seed in (1, 2):
                p = ds.normalise_params({**SPECIMEN, "load_Nm": load, "duration_s": a.duration, "seed": seed,
                                         "run_scatter": on})
                runs.append(run(p, fmus))
                metas.append(runs[-1][1])
            row = {"load_Nm": load + (p["residual_drag_Nm"] if load == 0 else 0.0), "run_scatter": on,
                   "draws": [m.get("run_scatter") and m["run_scatter"]["draws"] for _, m in runs]}
            for ch, unit in CHANNELS.items():
                tsas = [shaft_tsa(arr, meta, channel=ch, shaft="pinion") for arr, meta in runs]
                d = remove_low_orders(tsas[1].signal - tsas[0].signal, tsas[0].revs_per_period)
                scale = rb2_m * 1e6 if unit == "um" else 1.0
                row[ch] = {"unit": unit, "peak": float(np.max(np.abs(d)) * scale),
                           "rms": float(np.sqrt(np.mean(d ** 2)) * scale), "n_periods": int(tsas[0].n_periods)}
            rows.append(row)
            print(f"load {row['load_Nm']:5.1f} N.m  scatter {'on ' if on else 'off'}  " + "  ".join(
                f"{ch} peak {row[ch]['peak']:.4g} rms {row[ch]['rms']:.4g} {row[ch]['unit']}" for ch in CHANNELS))
    result = {"benchmark": "repeatability", "specimen": SPECIMEN, "duration_s": a.duration,
              "tsa": "pinion, 3-revolution hunting period, 1024 samples/rev, pinion orders 0-3 removed",
              "te_scale": "TE rad x gear base radius", "made_with": made_with_metas(metas), "rows": rows,
              "wall_s": round(time.perf_counter() - t0, 1)}
    line = json.dumps(result)
    if a.out:
        Path(a.out).write_text(json.dumps(result, indent=1) + "\n")
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
