"""`gear-cosim demo`: the co-simulation chain on built-in defaults — FMUs, rig, dataset, plots, summary.

1. builds the FMUs and `GearRig.ssp` once per version into the per-user cache (`cosim.fmus`);
2. runs the rig at 600 rpm, 10 N·m (Table 6's loaded case) for the paper's five classes (healthy, crack, pitting, broken
   tooth, double crack) through the batch machinery (`cosim.batch`), into a small dataset
   (`demo_output/dataset`, docs/dataset.md);
3. writes Figure-24-like plots (vibration and TE per class) and prints a per-class summary of TE and
   vibration: RMS, peak-to-peak and the dominant orders relative to the pinion shaft rate (order 50
   is the mesh frequency, 1/3 the gear shaft rate);
4. real gears: when the GearPair FMU has the specimen parameters, the rig runs ISO grade-7
   gears with two physical pinions per class, each in its own mounting, so the diagnosis can use the
   `by-specimen` split (trained on one pinion of each class, tested on the other): the question the
   paper's protocol cannot ask. With an older FMU the gears are perfect and the split is `blocked`.
   Band-passed figures discard the filter's settling time (0.3 s) at each end when the recording is
   long enough (`cosim.sensors.bandpass(trim=True)`);
5. baselines: every pinion (in its mounting) also gets three healthy repeats at other seeds (grid key
   `baseline_seeds`, docs/batch.md: independent run-to-run draws), each of
   `baseline_duration_s` (2 hunting periods at least, 1.0 s at 600 rpm, shorter than the recordings
   to keep the demo's time down), so the diagnosis can compare each recording with its own pinion's
   healthy baseline (`classifier.baseline`). The summary and the figures show the recordings, not
   the repeats.

The diagnosis (the classifier's quick TE-against-vibration comparison) spans both packages and lives
above them: `gearte-demo` (package `gearte_demo`) runs this demo and then the classifier, with the split
`run_cosim` reports; `make demo` calls it. This module never imports the classifier.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

CLASSES = ("healthy", "crack", "pitting", "broken", "double-crack")
REAL_GRADE = 7            # ISO 1328-1 grade of the demo's real gears
PINIONS_PER_CLASS = 2     # physical pinions per class (each its own mounting) with real gears
BASELINE_SEEDS = (900, 901, 902)   # healthy repeats of every pinion and mounting (grid key baseline_seeds)
BASELINE_PERIODS = 2      # hunting periods every repeat holds at least (baseline_duration_s)


def real_gears_supported(fmu_dir: Path | None, scenario: str | None) -> bool:
    """True when the rig's GearPair knows the specimen parameters (or a stand-in scenario is used)."""
    if scenario is not None:
        return True
    from cosim import batch
    from cosim import dataset as ds

    gp = Path(fmu_dir) / "GearPair.fmu" if fmu_dir is not None else None
    return gp is not None and gp.is_file() and set(ds.SPECIMEN_PARAMS) <= batch.fmu_parameter_names(gp)


def demo_grid(speed_rpm: float, load_Nm: float, duration_s: float, real: bool) -> dict:
    """The demo's batch grid: five classes; with real gears, grade 7 and two pinions per class;
    healthy repeats of every pinion and mounting at `BASELINE_SEEDS` (its baseline)."""
    grid = {"preset": "rig", "speed_rpm": float(speed_rpm), "load_Nm": float(load_Nm),
            "duration_s": float(duration_s), "seed": 0, "baseline_seeds": list(BASELINE_SEEDS)}
    if not real:
        return {**grid, "fault": list(CLASSES)}
    specimens = [{"fault": c, "pinion_specimen": 10 * (i + 1) + k, "mounting": 10 * (i + 1) + k}
                 for i, c in enumerate(CLASSES) for k in range(PINIONS_PER_CLASS)]
    return {**grid, "accuracy_grade": REAL_GRADE, "specimens": specimens}


def baseline_duration_s(speed_rpm: float, duration_s: float, preset: str = "rig") -> float:
    """Recorded seconds of each baseline repeat: `BASELINE_PERIODS` whole hunting periods of the
    pinion (after which the same pair of teeth meets again: z2 / gcd(z1, z2) revolutions, 3 on the
    rig) from a multiple of the period, so up to one period is skipped at the start and a partial
    revolution at each end: ``(BASELINE_PERIODS + 1) * period + 1`` revolutions, rounded up to
    10 ms; never longer than the recordings (`duration_s`). 1.0 s at 600 rpm on the rig."""
    from cosim import batch

    z1, z2 = batch.gear_teeth(preset)
    revs = (BASELINE_PERIODS + 1) * (z2 // math.gcd(z1, z2)) + 1
    return min(float(duration_s), math.ceil(round(revs * 60.0 / float(speed_rpm) * 100, 6)) / 100)


def demo_scenarios(grid: dict, repeat_duration_s: float) -> list:
    """The grid's scenarios (`cosim.batch.expand_grid`), the baseline repeats recorded for
    `repeat_duration_s` instead of the grid's `duration_s` (each recording's ``baseline_of`` names
    its shortened first repeat; the repeats differ from it only in their seed)."""
    import dataclasses

    from cosim import batch

    scenarios = batch.expand_grid(grid)
    renamed, out = {}, []
    for p in scenarios:
        if not p.baseline_of:          # a repeat
            q = p.replace(duration_s=float(repeat_duration_s))
            renamed[p.id] = q.id
            out.append(q)
        else:
            out.append(p)
    return [dataclasses.replace(p, baseline_of=renamed[p.baseline_of]) if p.baseline_of else p for p in out]


def recordings_only(scenarios: list) -> list:
    """The recordings of a dataset (`cosim.dataset.Recording`s read back, or `cosim.scenario.Scenario`s
    or manifest params), without the baseline repeats: when any scenario names a baseline
    (``baseline_of``), those that name none are repeats (docs/batch.md `baseline_seeds`)."""
    from collections.abc import Mapping

    def params(s):
        return s if isinstance(s, Mapping) else s.params

    if not any(params(s).get("baseline_of") for s in scenarios):
        return list(scenarios)
    return [s for s in scenarios if params(s).get("baseline_of")]


def grid_text(grid: dict, repeat_duration_s: float | None = None) -> str:
    """The grid as TOML (top-level keys, then one [[specimens]] table per entry); with
    `repeat_duration_s` a comment says the baseline repeats were recorded for that long."""
    lines = [f"{k} = {json.dumps(v)}" for k, v in grid.items() if k != "specimens"]
    if repeat_duration_s is not None and grid.get("baseline_seeds"):
        lines.insert(0, f"# the demo records the baseline repeats (baseline_seeds) for {repeat_duration_s:g} s, "
                        f"not duration_s (cosim.demo.baseline_duration_s)")
    for e in grid.get("specimens", []):
        lines += ["", "[[specimens]]"] + [f"{k} = {json.dumps(v)}" for k, v in e.items()]
    return "\n".join(lines) + "\n"


def _bandpassed(x, fs: float):
    """(band-passed x, first kept sample): the settling time trimmed when the record allows it."""
    from cosim import sensors

    k = sensors.bandpass_settling_samples(fs)
    if len(x) > 2 * k + 1:
        return sensors.bandpass(x, fs, trim=True), k
    return sensors.bandpass(x, fs), 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "demo", help="Run the co-simulation demo: FMUs, rig, dataset, plots and a per-class summary.",
        description="Run the rig for the paper's five classes into a small dataset, plot them and print a "
                    "per-class summary. gearte-demo runs this and then the classifier's diagnosis.")
    add_arguments(p)
    return p


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The demo's options (shared with `gearte-demo`)."""
    from cosim.limits import integer_option

    p.add_argument("--out", default="demo_output", help="output folder (default demo_output)")
    p.add_argument("--speed-rpm", type=float, default=600.0, help="input shaft speed, rpm (default 600)")
    p.add_argument("--load-nm", type=float, default=10.0,
                   help="brake torque, N·m (default 10; at 0 the brake's residual drag, 0.3 N·m, still "
                        "loads the mesh: the paper's 0 N·m case)")
    p.add_argument("--duration", type=float, default=2.0, help="recorded seconds per class (default 2.0)")
    p.add_argument("--workers", type=integer_option("--workers", ">= 1"), default=None,
                   help="parallel workers (default: CPU count)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder with the FMUs and GearRig.ssp (default: the per-user cache, built on first use)")
    p.add_argument("--scenario", default=None, metavar="MODULE:FUNCTION",
                   help="scenario function instead of the rig (cosim.batch:synthetic_rig: fast, not physics)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def ensure_fmus(fmu_dir: Path | None) -> tuple[Path, float]:
    """The FMU folder (`cosim.fmus.resolve_fmu_dir`: built into the cache on first use) and the
    seconds spent getting it."""
    from cosim.fmus import resolve_fmu_dir

    t0 = time.perf_counter()
    folder = resolve_fmu_dir(fmu_dir, log=lambda m: print(m, flush=True))
    return folder, time.perf_counter() - t0


def _fmt_orders(orders) -> str:
    return ", ".join(f"{o:.3g}" for o, _ in orders)


def summarise(dataset_dir: Path, speed_rpm: float) -> dict[str, dict]:
    """Per-class TE and vibration figures of a demo dataset (band-passed 10–1000 Hz, zero phase)."""
    from cosim import dataset as ds
    from cosim import sensors

    shaft_hz = speed_rpm / 60.0
    out = {}
    clip: dict[str, list] = {}
    for sc in recordings_only(ds.load_dataset(dataset_dir)):
        clip.setdefault(sc.label, []).append(sc.meta)
        if sc.label in out:     # real gears: the first pinion of each class
            continue
        fs, fa = sc.fs_hz, sc.accel_fs_hz
        te_um = _bandpassed(sc["te_m"], fs)[0] * 1e6
        te_enc_urad = _bandpassed(sc["te_count_rad"], fs)[0] * 1e6
        acc = sc["accel_m_per_s2"]
        out[sc.label] = {
            "te_mean_um": float(np.mean(sc["te_m"]) * 1e6),
            "te_rms_um": float(np.sqrt(np.mean(te_um**2))),
            "te_p2p_um": float(np.ptp(te_um)),
            "te_orders": sensors.dominant_orders(te_um, fs, shaft_hz, n=3),
            "te_encoder_rms_urad": float(np.sqrt(np.mean(te_enc_urad**2))),
            "te_encoder_p2p_urad": float(np.ptp(te_enc_urad)),
            "te_encoder_orders": sensors.dominant_orders(te_enc_urad, fs, shaft_hz, n=3),
            "accel_rms_m_per_s2": float(np.sqrt(np.mean((acc - acc.mean()) ** 2))),
            "accel_p2p_m_per_s2": float(np.ptp(acc)),
            "accel_orders": sensors.dominant_orders(acc, fa, shaft_hz, n=3),
        }
    for c in out:     # every recording of the class (all its pinions), per ranged channel
        out[c]["clipped"] = ds.clipping_summary(clip[c])
    return {c: out[c] for c in CLASSES if c in out} | {c: v for c, v in out.items() if c not in CLASSES}


def print_summary(summary: dict[str, dict], speed_rpm: float) -> None:
    print(f"\nper-class summary at {speed_rpm:g} rpm (TE band-passed 10-1000 Hz; orders of the pinion "
          f"shaft rate {speed_rpm / 60:g} Hz: 50 = mesh, 0.333 = gear shaft)")
    head = (f"{'class':<13} {'TE rms':>8} {'TE p-p':>8}  {'TE orders':<18} {'enc TE rms':>10} {'enc p-p':>8}  "
            f"{'acc rms':>8} {'acc p-p':>8}  {'acc orders':<18}")
    print(head)
    print(f"{'':<13} {'(µm)':>8} {'(µm)':>8}  {'':<18} {'(µrad)':>10} {'(µrad)':>8}  {'(m/s²)':>8} {'(m/s²)':>8}")
    for c, s in summary.items():
        print(f"{c:<13} {s['te_rms_um']:8.4f} {s['te_p2p_um']:8.4f}  {_fmt_orders(s['te_orders']):<18} "
              f"{s['te_encoder_rms_urad']:10.2f} {s['te_encoder_p2p_urad']:8.1f}  "
              f"{s['accel_rms_m_per_s2']:8.3f} {s['accel_p2p_m_per_s2']:8.2f}  {_fmt_orders(s['accel_orders']):<18}")
    print(clipping_text(summary))


def clipping_text(summary: dict[str, dict]) -> str:
    """The clipped fraction of each ranged channel, per class over all its recordings (the DAQ's range:
    ±5 V, ±487.8 m/s² with the paper's 10.25 mV/(m/s²) sensor; the TE channels are counts, unranged)."""
    lines = ["clipped samples per ranged channel (DAQ range reached; recordings of each class, all pinions):"]
    for c, s in summary.items():
        cl = s.get("clipped") or {}
        if not cl:
            lines.append(f"  {c:<13} no range known in these recordings' meta")
            continue
        for ch, v in cl.items():
            lines.append(f"  {c:<13} {ch}: {v['clipped']} of {v['recordings']} recordings clip, "
                         f"max {100 * v['max_fraction']:.3f} % of samples, mean {100 * v['mean_fraction']:.3f} %"
                         + (f" ({v['unknown']} without a known range)" if v['unknown'] else ""))
    return "\n".join(lines)


def write_plots(dataset_dir: Path, out_dir: Path, window_s: float = 0.6) -> list[Path]:
    """figure24_te_vibration.png (model TE) and figure26_encoder_te_bandpassed.png (measured TE)."""
    from cosim import dataset as ds
    from cosim import plots, sensors

    scs = {}
    for s in recordings_only(ds.load_dataset(dataset_dir)):
        scs.setdefault(s.label, s)      # real gears: the first pinion of each class
    order = [c for c in CLASSES if c in scs] + [c for c in scs if c not in CLASSES]
    p = next(iter(scs.values())).params
    sub = f"{p['preset']}, {p['speed_rpm']:g} rpm, {p['load_Nm']:g} N·m"
    runs24, runs26 = {}, {}
    for c in order:
        s = scs[c]
        base = {"time_s": s["time_s"], "accel_time_s": s["accel_time_s"], "accel": s["accel_m_per_s2"]}
        runs24[c] = {**base, "te": s["te_m"] * 1e6}
        te26, k = _bandpassed(s["te_timed_rad"], s.fs_hz)   # settling time trimmed at each end
        n = len(te26)
        runs26[c] = {**base, "time_s": s["time_s"][k:k + n], "te": te26 * 1e6}
    return [
        plots.plot_te_vibration(runs24, out_dir / "figure24_te_vibration.png", te_label="model TE (µm)",
                                title=f"Figure 24 style: vibration and TE per class ({sub})", window_s=window_s),
        plots.plot_te_vibration(runs26, out_dir / "figure26_encoder_te_bandpassed.png",
                                te_label="time-interval encoder TE, band-passed 10-1000 Hz (µrad)",
                                title=f"Figure 26 style: measured TE after the band-pass ({sub})",
                                window_s=window_s),
    ]


def run(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    rc, out = run_cosim(args)
    print(f"\ndemo done in {time.perf_counter() - t0:.1f} s; outputs in {out}/")
    return rc


def check_options(args: argparse.Namespace) -> Path:
    """The demo's options checked before the FMUs are built or started (a ValueError in one line naming
    the option): --out a folder that can be written, --speed-rpm, --load-nm and --duration finite and in
    the batch grid's ranges (`cosim.limits.LIMITS`, the ones `gear-cosim simulate` checks), the load within
    the rig's brake and servo (`cosim.limits.rig_limit_problem`), the run no longer than the batch allows
    at the demo's settle time and step (`cosim.batch.run_length_problem`, told as a range of --duration),
    --workers >= 1. Returns the output folder."""
    from cosim import batch
    from cosim import dataset as ds
    from cosim.limits import limit_problem, rig_limit_problem
    from cosim.outpaths import check_output_dir

    out = check_output_dir(args.out, "--out")
    for name, key, v in (("--speed-rpm", "speed_rpm", args.speed_rpm), ("--load-nm", "load_Nm", args.load_nm),
                         ("--duration", "duration_s", args.duration)):
        why = limit_problem(key, v, name)
        if why:
            raise ValueError(why)
    why = (batch.run_length_problem(args.duration, ds.DEFAULT_SETTLE_S, ds.DEFAULT_STEP_S, ("--duration", None, None))
           or rig_limit_problem("rig", args.speed_rpm, args.load_nm,
                                {"load_Nm": "--load-nm", "speed_rpm": "--speed-rpm"}))
    if why:
        raise ValueError(why)
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    return out


def run_cosim(args: argparse.Namespace) -> tuple[int, Path]:
    """FMUs, the five-class rig dataset, summary and plots; returns (exit status, output folder)."""
    import sys

    from cosim import batch

    out = check_options(args)
    dataset_dir = out / "dataset"
    fmu_dir = args.fmu_dir
    if args.scenario is None:
        fmu_dir, wall = ensure_fmus(args.fmu_dir)
        print(f"FMUs ready in {fmu_dir} ({wall:.1f} s)", flush=True)
    real = real_gears_supported(fmu_dir, args.scenario)
    grid = demo_grid(args.speed_rpm, args.load_nm, args.duration, real)
    gears = (f"real gears (ISO grade {REAL_GRADE}, {PINIONS_PER_CLASS} pinions per class, each in its "
             f"own mounting)" if real else "perfect gears")
    args.demo_split = "by-specimen" if real else "blocked"   # what the diagnosis step should use
    args.demo_gears = gears
    rep_s = baseline_duration_s(args.speed_rpm, args.duration)
    scenarios = demo_scenarios(grid, rep_s)
    n_rec = len(recordings_only(scenarios))
    print(f"rig: {n_rec} scenarios of {args.duration:g} s at {args.speed_rpm:g} rpm, "
          f"{args.load_nm:g} N·m, {gears}, and {len(scenarios) - n_rec} healthy baseline repeats of "
          f"{rep_s:g} s ({len(BASELINE_SEEDS)} per pinion) -> {dataset_dir}", flush=True)
    if not real:
        print("  (this GearPair.fmu has no accuracy_grade / pinion_specimen parameters: it was built by an "
              "earlier version; rebuild the FMUs for real gears)")
    r = batch.run_batch(scenarios, dataset_dir, workers=args.workers, scenario=args.scenario,
                        fmu_dir=fmu_dir if args.scenario is None else args.fmu_dir,
                        # a progress bar only on a terminal: its \r redraws fill a redirected stderr
                        progress=not args.no_progress and sys.stderr.isatty(), grid_text=grid_text(grid, rep_s))
    print(f"dataset: {r.n_done}/{r.n_total} scenarios done ({r.n_kept} kept from a previous run), "
          f"{r.n_failed} failed, {r.wall_s:.1f} s")
    for e in r.failed:
        print(f"  failed {e['id']}: {e['error']}")
    if r.n_done == 0:
        return 1, out
    summary = summarise(dataset_dir, args.speed_rpm)
    print_summary(summary, args.speed_rpm)
    from cosim.dataset import atomic_write_bytes

    atomic_write_bytes(out / "summary.json", (json.dumps(summary, indent=1) + "\n").encode())
    for p in write_plots(dataset_dir, out):
        print(f"wrote {p}")
    return (0 if r.n_failed == 0 else 1), out
