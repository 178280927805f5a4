"""`gear-classify experiment pod`: how large must a fault be before a channel finds it on an unseen gear?

Probability of detection (POD) against fault size at a stated 1 % false-alarm rate, with a90 and
a90/95 by MIL-HDBK-1823A (`classifier.pod`: â versus a with censoring, and hit/miss), per

- fault type and size: the root crack normal to the tooth centre line (the rig's crack geometry,
  `gearte_physics.presets.RIG_FAULTS_PAPER`) at depths from 0.2 mm to near the full crack path
  (2 h_root = 2.15 mm on the rig pinion, through the tooth); rectangular pits at the top of the tooth
  of growing area and depth, the largest the rig's own pitting (4/2/4 mm x 2 mm x 1 mm); the broken
  tooth (the full crack path) as one point;
- channel: count TE, time-interval TE, housing accelerometer (`classifier.baseline_checks.CHANNELS`);
- method: the best no-baseline one (`tooth_ratio`, threshold from the other pinions' healthy
  recordings), `baseline` (each pinion's own four healthy repeats) and `baseline-pooled` (the level
  from its own repeats, the rig's run-to-run scale pooled over the *other* pinions);
- load 0.3 / 10.3 / 30.3 N·m (brake 0 / 10 / 30 N·m plus the rig's 0.3 N·m drag) and record length
  1 / 4 / 16 s (the shorter lengths are the first seconds of the 16-s recordings: one physical run,
  three record lengths).

Specimens: `n_pinions` grade-7 pinions drawn at random (`draw_seed`, recorded; numbers >= 1000, a
stream of their own), each in its own mounting, run-to-run scatter on. Every pinion carries every
fault size (one recording each, seed 0: the fault on tooth 0) and four healthy repeats (seeds
900-903) as its baseline. A pinion's thresholds never use its own faulty recordings; the pooled
scale and the no-baseline threshold never use the pinion at all (leave one pinion out).

Response â of a recording = its margin, the statistic over the method's 1 % threshold (so the
decision threshold is â_dec = 1); responses at or below the noise floor â_th (the 90th percentile of
the healthy recordings' own margins: the baseline repeats' leave-one-out statistics, or the healthy
recordings' tooth_ratio) are left-censored in the â-versus-a fit (noise-dominated: only "below the
noise" is known).

`run_pod(out, quick=False, ...)` generates one dataset per load with `gear-cosim batch` and writes
OUT/results.json, OUT/report.md, OUT/pod.png and OUT/ahat_vs_a.png. `--quick`: one load, 3 pinions
with three repeats each, two crack depths and two pit sizes, 2-s recordings cut to 1 and 2 s (for
tests; with `--scenario cosim.batch:synthetic_rig` it runs in seconds).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from cosim import dataset as cds

from classifier import unseen_gear
from classifier.unseen_gear import MIN_PINION_NUMBER

from classifier.baseline import BaselineDetector, pooled_log_scale
from classifier.baseline_checks import CHANNELS, recording_tsas, tooth_ratio
from classifier.pod import clopper_pearson, fit_ahat_vs_a, fit_hit_miss
from classifier.provenance import made_with, made_with_text

NAME = "pod"
FALSE_ALARM_RATE = 0.01
METHODS = ("tooth_ratio", "baseline", "baseline-pooled")
METHOD_TEXT = {"tooth_ratio": "no baseline: tooth_ratio, threshold from other pinions' healthy recordings",
               "baseline": "against own baseline (threshold from its own repeats)",
               "baseline-pooled": "against own baseline (the rig's pooled run-to-run scale)"}
NOISE_FLOOR_QUANTILE = 0.9
FAULT_TYPES = ("crack", "pits")
SIZE_UNIT = {"crack": "mm depth", "pits": "mm² pitted area"}


@dataclass(frozen=True)
class FaultSize:
    """One fault of the ladder: `kind` crack | pits | broken, its size `a` (crack: depth in mm along
    the crack path; pits: pitted area in mm²; broken: the full crack path in mm), a `label` (the
    fault's class in the dataset) and the fault text for the grid (docs/faults.md JSON)."""

    kind: str
    a: float
    label: str
    fault: str
    depth_mm: float | None = None


def rig_crack_path_mm() -> float:
    """The rig pinion's full crack path (mm) for a crack normal to the centre line: 2 c1max, c1max
    the half tooth thickness at the root section (`gearte_physics.faults.crack_max_c1_m`)."""
    from gearte_physics.faults import crack_max_c1_m
    from gearte_physics.presets import RIG_FAULTS_PAPER, get_preset

    inc = math.radians(RIG_FAULTS_PAPER["crack"]["inclination_from_centre_line_deg"])
    return 2e3 * crack_max_c1_m(get_preset("rig").pair.pinion, inc)


def crack_size(depth_mm: float) -> FaultSize:
    """A root crack of `depth_mm` along its path (normal to the tooth centre line, from the root of
    the loaded flank of tooth 0): up to the centre line c1 = depth, beyond it c1 = c1max and
    c2 = depth - c1max."""
    c1max = rig_crack_path_mm() / 2.0
    if not 0 < depth_mm < 2 * c1max:
        raise ValueError(f"crack depth must be in (0, {2 * c1max:.4g}) mm (the full path is a broken tooth), "
                         f"got {depth_mm}")
    c1 = min(depth_mm, c1max)
    label = f"crack-{depth_mm:.2f}mm"
    obj = {"label": label, "faults": [{"type": "crack", "tooth": 0, "c1_mm": c1, "c2_mm": max(depth_mm - c1max, 0.0),
                                       "inclination_deg": 90.0}]}
    return FaultSize("crack", float(depth_mm), label, json.dumps(obj))


def pits_size(pits: tuple[tuple[float, float], ...], depth_mm: float) -> FaultSize:
    """Rectangular pits side by side at the top of tooth 0: each (face length, radial extent) in mm,
    all `depth_mm` deep; size = the pitted area (sum of face length x radial extent, mm²)."""
    area = float(sum(fl * ext for fl, ext in pits))
    label = f"pits-{area:g}mm2-{depth_mm:g}mm"
    obj = {"label": label, "faults": [{"type": "pitting", "tooth": 0, "pits": [
        {"shape": "rectangular", "face_length_mm": fl, "radial_extent_mm": ext, "depth_mm": depth_mm}
        for fl, ext in pits]}]}
    return FaultSize("pits", area, label, json.dumps(obj), depth_mm=float(depth_mm))


def broken_size() -> FaultSize:
    return FaultSize("broken", rig_crack_path_mm(), "broken", "broken")


@dataclass(frozen=True)
class PodPlan:
    loads_Nm: tuple[float, ...]
    n_pinions: int
    durations_s: tuple[float, ...]     # recording length at each load (s)
    lengths_s: tuple[float, ...]       # record lengths analysed (those up to the load's recording)
    crack_depths_mm: tuple[float, ...]
    pits: tuple[tuple[tuple[tuple[float, float], ...], float], ...]   # (pits, depth_mm) per size
    baseline_seeds: tuple[int, ...] = (900, 901, 902, 903)
    grade: int = 7
    speed_rpm: float = 600.0
    quick: bool = False

    def duration(self, load_Nm: float) -> float:
        return self.durations_s[self.loads_Nm.index(load_Nm)]

    def lengths(self, load_Nm: float) -> tuple[float, ...]:
        return tuple(T for T in self.lengths_s if T <= self.duration(load_Nm))

    def sizes(self) -> list[FaultSize]:
        return ([crack_size(d) for d in self.crack_depths_mm] + [pits_size(p, d) for p, d in self.pits]
                + [broken_size()])

    def to_dict(self) -> dict:
        d = asdict(self)
        d["sizes"] = [asdict(s) for s in self.sizes()]
        return d


# 16-s recordings at every load (record lengths 1, 4 and 16 s are their first seconds): 3 x 104 runs of
# 16 s, about 35 CPU-minutes (0.4 CPU s per simulated second)
FULL = PodPlan(loads_Nm=(10.0, 30.0, 0.0), n_pinions=8, durations_s=(16.0, 16.0, 16.0), lengths_s=(1.0, 4.0, 16.0),
               crack_depths_mm=(0.2, 0.5, 1.07, 1.6, 2.04),
               pits=((((2.0, 1.0),), 0.25), (((4.0, 2.0),), 0.5), (((4.0, 2.0), (2.0, 2.0), (4.0, 2.0)), 1.0)))
QUICK = PodPlan(loads_Nm=(10.0,), n_pinions=3, durations_s=(2.0,), lengths_s=(1.0, 2.0),
                crack_depths_mm=(0.2, 1.07), pits=((((2.0, 1.0),), 0.25), (((4.0, 2.0),), 0.5)),
                baseline_seeds=(900, 901, 902), quick=True)


def load_label(load_Nm: float) -> str:
    return f"{load_Nm + cds.default_residual_drag_Nm():g} N·m"


def draw_pinions(draw_seed: int, n: int) -> list[int]:
    """n distinct pinion numbers in [1000, 2^31) from `draw_seed` (a stream of its own, "POD")."""
    return unseen_gear.draw_pinions(draw_seed, n, stream=0x504F44)


def run_order(sizes: list[FaultSize]) -> list[FaultSize]:
    """The sizes in the order the batch runs them (it runs one fault model on every pinion before the
    next): the broken tooth, then the largest pits and crack, down to the smallest. A run stopped by
    the CPU budget then lacks the smallest sizes, which are the likeliest to be below the noise."""
    ranked = {k: sorted([s for s in sizes if s.kind == k], key=lambda s: -s.a) for k in ("pits", "crack")}
    order = [s for s in sizes if s.kind == "broken"]
    for i in range(max(len(v) for v in ranked.values())):
        order += [ranked[k][i] for k in ("pits", "crack") if i < len(ranked[k])]
    return order


def load_grid(plan: PodPlan, pinions: list[int], load_Nm: float) -> dict:
    """The batch grid of one load: every pinion (own mounting) with every fault size at seed 0, and
    its healthy repeats at the baseline seeds (sizes in `run_order`)."""
    return {"preset": "rig", "accuracy_grade": plan.grade, "speed_rpm": plan.speed_rpm, "load_Nm": load_Nm,
            "duration_s": plan.duration(load_Nm), "seed": 0, "baseline_seeds": list(plan.baseline_seeds),
            "specimens": [{"fault": s.fault, "pinion_specimen": p, "mounting": p}
                          for s in run_order(plan.sizes()) for p in pinions]}


# --------------------------------------------------------------------------- features
def load_features(data_dir: str | Path, plan: PodPlan, load_Nm: float) -> dict:
    """TSAs of every recording of one load's dataset at every record length:
    {"pinions": {p: {"repeats": {T: [{ch: tsa}]}, "faults": {label: {T: {ch: tsa}}}}}, "z1", "rpp"}."""
    from classifier import angle_domain as ad
    from classifier.data import load_dataset

    ds = load_dataset(data_dir)
    P: dict = {}
    z1 = rpp = None
    labels = {s.label for s in plan.sizes()}
    for s in ds.scenarios:
        sc = cds.read_scenario(s.path, sha256=s.sha256)
        meta = sc.meta
        if z1 is None:
            z1, rpp = int(meta["z1"]), ad.hunting_period_revs(int(meta["z1"]), int(meta["z2"]))
        p = int(s.params["pinion_specimen"])
        e = P.setdefault(p, {"repeats": {T: [] for T in plan.lengths(load_Nm)}, "faults": {}})
        is_repeat = not s.params.get("baseline_of")
        label = s.params["fault_class"]
        if not is_repeat and label not in labels:
            continue                 # a recording of another plan in the same folder
        for T in plan.lengths(load_Nm):
            tsas = recording_tsas(sc.arrays, meta, None if T >= plan.duration(load_Nm) else T)
            if is_repeat:
                e["repeats"][T].append(tsas)
            else:
                e["faults"].setdefault(label, {})[T] = tsas
    # a dataset cut short (`--data` on a run stopped by its CPU budget): the pinions with every
    # healthy repeat, and the sizes recorded on at least 3 of them (each size on the pinions it has)
    complete = [p for p, e in P.items() if all(len(v) == len(plan.baseline_seeds) for v in e["repeats"].values())]
    if len(complete) < 3:
        raise ValueError(f"dataset {data_dir}: {len(complete)} pinions with all {len(plan.baseline_seeds)} healthy "
                         "repeats (>= 3 needed: the pooled scale and the no-baseline threshold leave one out)")
    run = [s.label for s in plan.sizes() if sum(s.label in P[p]["faults"] for p in complete) >= 3]
    return {"pinions": {p: P[p] for p in complete}, "sizes_run": run, "z1": z1, "rpp": rpp}


# --------------------------------------------------------------------------- margins
def method_margins(feat: dict, plan: PodPlan, T: float, ch: str) -> dict:
    """Every method's margins (statistic / its 1 % threshold) at record length T on channel ch:
    {method: {"faults": {label: [margin per pinion]}, "noise": [healthy margins]}}; pinions in the
    dataset's order (`feat["pinions"]`)."""
    P, z1, rpp = feat["pinions"], feat["z1"], feat["rpp"]
    pins = list(P)
    own = {p: BaselineDetector(FALSE_ALARM_RATE, teeth=z1, revs_per_period=rpp).fit(
        [r[ch] for r in P[p]["repeats"][T]]) for p in pins}
    pooled = {p: own[p].with_pooled_scale(pooled_log_scale([own[q].statistics_ for q in pins if q != p]))
              for p in pins}
    healthy_tr = {p: [tooth_ratio(r[ch], z1, rpp) for r in P[p]["repeats"][T]] for p in pins}
    tr_thr = {p: tooth_ratio_threshold([healthy_tr[q] for q in pins if q != p], FALSE_ALARM_RATE) for p in pins}
    out = {m: {"faults": {}, "noise": []} for m in METHODS}
    for s in plan.sizes():
        if s.label not in feat["sizes_run"]:
            continue
        have = [p for p in pins if s.label in P[p]["faults"]]     # all of them unless the run was cut short
        tsas = [P[p]["faults"][s.label][T][ch] for p in have]
        out["baseline"]["faults"][s.label] = [own[p].margin(t) for p, t in zip(have, tsas)]
        out["baseline-pooled"]["faults"][s.label] = [pooled[p].margin(t) for p, t in zip(have, tsas)]
        out["tooth_ratio"]["faults"][s.label] = [tooth_ratio(t, z1, rpp) / tr_thr[p] for p, t in zip(have, tsas)]
    for p in pins:
        out["baseline"]["noise"] += list(own[p].statistics_ / own[p].threshold_)
        out["baseline-pooled"]["noise"] += list(pooled[p].statistics_ / pooled[p].threshold_)
        out["tooth_ratio"]["noise"] += [v / tr_thr[p] for v in healthy_tr[p]]
    return out


def tooth_ratio_threshold(healthy_per_pinion, false_alarm_rate: float = FALSE_ALARM_RATE) -> float:
    """The no-baseline `tooth_ratio` threshold from other pinions' healthy recordings
    (`classifier.baseline.population_threshold`; tooth_ratio >= 1, so the floor is 1)."""
    from classifier.baseline import population_threshold

    return population_threshold(healthy_per_pinion, false_alarm_rate, floor=1.0)


# --------------------------------------------------------------------------- POD of one cell
def _finite(x: float) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def pod_fits(sizes: list[float], margins: list[list[float]], noise: list[float]) -> dict:
    """â-versus-a and hit/miss fits of one fault type (margins[i]: one per pinion at sizes[i]).

    â = margin, â_dec = 1, â_th = the `NOISE_FLOOR_QUANTILE` quantile of the healthy margins
    (capped below 1). A fit that cannot be made says why (`reason`)."""
    a = np.repeat(np.asarray(sizes, float), [len(m) for m in margins])
    ahat = np.concatenate([np.asarray(m, float) for m in margins])
    th = float(min(np.quantile(noise, NOISE_FLOOR_QUANTILE), 0.95))
    out: dict = {"ahat_th": th}
    try:
        f = fit_ahat_vs_a(a, np.maximum(ahat, 1e-12), ahat_dec=1.0, ahat_th=th)
        out["ahat_vs_a"] = {k: (_finite(v) if isinstance(v, float) else v) for k, v in f.to_dict().items()}
    except ValueError as exc:
        out["ahat_vs_a"] = {"reason": str(exc)}
    try:
        h = fit_hit_miss(a, ahat > 1.0)
        out["hit_miss"] = {k: (_finite(v) if isinstance(v, float) else v) for k, v in h.to_dict().items()}
    except ValueError as exc:
        out["hit_miss"] = {"reason": str(exc)}
    return out


def cell_results(mm: dict, plan: PodPlan) -> dict:
    """POD per size (hits, CP interval), and the fits per fault type, for every method of one cell
    (the sizes recorded: those in the margins)."""
    sizes = [s for s in plan.sizes() if s.label in mm[METHODS[0]]["faults"]]
    out: dict = {}
    for m in METHODS:
        r: dict = {"per_size": {}, "noise_margins": [float(v) for v in mm[m]["noise"]]}
        for s in sizes:
            v = np.asarray(mm[m]["faults"][s.label], float)
            k = int(np.sum(v > 1.0))
            lo, hi = clopper_pearson(k, v.size)
            r["per_size"][s.label] = {"kind": s.kind, "a": s.a, "hits": k, "n": int(v.size), "pod": k / v.size,
                                      "ci95": [lo, hi], "margins": v.tolist()}
        for kind in FAULT_TYPES:
            ks = [s for s in sizes if s.kind == kind]
            if len(ks) < 2:
                r[kind] = {"ahat_vs_a": {"reason": f"{len(ks)} {kind} size(s) recorded"},
                           "hit_miss": {"reason": f"{len(ks)} {kind} size(s) recorded"}}
                continue
            r[kind] = pod_fits([s.a for s in ks], [mm[m]["faults"][s.label] for s in ks], mm[m]["noise"])
        out[m] = r
    return out


# --------------------------------------------------------------------------- the experiment
def load_tag(load_Nm: float) -> str:
    return f"g7-{load_Nm:g}Nm"


def run_pod(out: str | Path, quick: bool = False, draw_seed: int | None = None,
            data_out: str | Path | None = None, workers: int | None = 1, scenario: str | None = None,
            log=print, figures: bool = True, loads: list[float] | None = None, simulate: bool = True) -> dict:
    """Run the experiment end to end (module docstring); returns the results document. `loads`: a
    part of the plan's loads (brake N·m; a partial run, the report says so). The loads run in the
    plan's order, each its own dataset (a rerun resumes). `simulate=False` (`--data DIR`): analyse
    the datasets under `data_out` as they are (a run stopped by its CPU budget: the loads, pinions
    and sizes recorded; the report lists what was not run)."""
    from classifier.experiments import generate_dataset

    plan = QUICK if quick else FULL
    if loads:
        bad = [x for x in loads if x not in plan.loads_Nm]
        if bad:
            raise ValueError(f"loads must be among {', '.join(f'{x:g}' for x in plan.loads_Nm)} N·m, got {bad}")
        keep = [i for i, x in enumerate(plan.loads_Nm) if x in loads]
        plan = replace(plan, loads_Nm=tuple(plan.loads_Nm[i] for i in keep),
                       durations_s=tuple(plan.durations_s[i] for i in keep))
    draw_seed = unseen_gear.resolve_draw_seed(draw_seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    root = Path(data_out) if data_out is not None else Path("gearte-data") / f"{NAME}{'-quick' if quick else ''}-draw{int(draw_seed)}"
    t0 = time.perf_counter()
    pins = draw_pinions(draw_seed, plan.n_pinions)
    log(f"{NAME}: draw seed {draw_seed}; pinions {pins}")
    conds, dirs, sim_sum = [], [], 0.0

    def document() -> dict:
        return {"experiment": NAME, "quick": quick, "draw_seed": int(draw_seed),
                "partial": len(conds) < len(FULL.loads_Nm if not quick else QUICK.loads_Nm)
                or any(len(c["sizes_run"]) < len(plan.sizes()) or len(c["pinions"]) < plan.n_pinions for c in conds),
                "command": f"gear-classify experiment {NAME}{' --quick' if quick else ''} --draw-seed {draw_seed} "
                           f"--out {out}" + (f" --scenario {scenario}" if scenario else "")
                           + ("" if simulate else f" --data {root}")
                           + (f" --conditions {','.join(load_tag(x) for x in plan.loads_Nm)}" if loads else ""),
                "created_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
                "plan": plan.to_dict(), "pinions": pins, "channels": CHANNELS, "methods": METHOD_TEXT,
                "false_alarm_rate": FALSE_ALARM_RATE, "noise_floor_quantile": NOISE_FLOOR_QUANTILE,
                "crack_path_mm": rig_crack_path_mm(), "size_unit": SIZE_UNIT,
                "simulator": scenario or "cosim.rig:simulate_rig (gear-cosim batch default)",
                "made_with": made_with(dirs), "conditions": conds,
                "seconds": {"total": round(time.perf_counter() - t0, 1), "simulation_sum": round(sim_sum, 1)},
                "workers": workers, "cpu_count": os.cpu_count()}

    doc: dict = {}
    for load in plan.loads_Nm:
        if simulate:
            d = generate_dataset(load_grid(plan, pins, load), root / load_tag(load), workers=workers,
                                 scenario=scenario, log=log)
        elif (root / load_tag(load) / "manifest.json").is_file():
            d = root / load_tag(load)
        else:
            log(f"{NAME}: {load_label(load)}: no dataset under {root} (not run)")
            continue
        dirs.append(d)
        sim_sum += sum(float(e.get("wall_s") or 0.0) for e in cds.read_manifest(d)["scenarios"])
        feat = load_features(d, plan, load)
        cells = {}
        for T in plan.lengths(load):
            for ch in CHANNELS:
                cells[f"{T:g} s|{ch}"] = cell_results(method_margins(feat, plan, T, ch), plan)
        conds.append({"load_Nm": load, "label": load_label(load), "dataset": str(d), "pinions": list(feat["pinions"]),
                      "sizes_run": feat["sizes_run"],
                      "duration_s": plan.duration(load), "lengths_s": list(plan.lengths(load)),
                      "cells": cells})
        del feat
        doc = document()       # written after every load: an interrupted run leaves the loads it finished
        (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
        write_report(doc, out, figures=figures)
        log(f"{NAME}: {load_label(load)} done, wrote {out / 'report.md'} ({time.perf_counter() - t0:.0f} s)")
    return doc


def cmd_pod(args) -> int:
    from classifier.baseline_checks import check_cli_options

    draw, out, data = check_cli_options(args, NAME, conditions=True)
    tags = {load_tag(x): x for x in (QUICK if args.quick else FULL).loads_Nm}
    loads = None
    if args.conditions:
        want = [c.strip() for c in args.conditions.split(",")]
        bad = [c for c in want if c not in tags]
        if bad:
            raise ValueError(f"--conditions must be among {', '.join(tags)}, got {args.conditions!r}")
        loads = [tags[c] for c in want]
    run_pod(out, quick=args.quick, draw_seed=draw, data_out=args.data or data, workers=args.workers,
            scenario=args.scenario, log=lambda m: print(m, flush=True), loads=loads, simulate=args.data is None)
    return 0


# --------------------------------------------------------------------------- report
def _sizes_of(doc: dict, kind: str) -> list[dict]:
    return [s for s in doc["plan"]["sizes"] if s["kind"] == kind]


def _hits(ps: dict, n: int) -> str:
    """Hits of one size, with the pinions tested where fewer than the plan's (a run cut short)."""
    return str(ps["hits"]) if ps["n"] == n else f"{ps['hits']}/{ps['n']}"


def _fmt_a(x, kind: str) -> str:
    if x is None:
        return "—"
    if x == float("inf"):
        return "∞"
    return f"{x:.2f}" if kind == "crack" else f"{x:.3g}"


def _fit_text(fit: dict, kind: str, sizes: list[float]) -> str:
    """a90 / a90/95 of one fit, or why there is none."""
    if "reason" in fit:
        why = fit["reason"]
        for key, text in (("all hits", "all found"), ("all misses", "none found"), ("separated", "step"),
                          ("responses between", "in the noise"), ("size(s) recorded", "not run")):
            if key in why:
                return text
        return "no fit"
    if not fit.get("increasing", True):
        return "flat"
    a90, a9095 = fit.get("a90"), fit.get("a90_95")
    if a90 is None:
        return "flat"
    top = _fmt_a(max(sizes), kind)
    if a90 > max(sizes):          # never extrapolated (MIL-HDBK-1823A): beyond the largest size tested
        return f"> {top}"
    return f"{_fmt_a(a90, kind)} / " + (f"> {top}" if a9095 is None or a9095 > max(sizes) else _fmt_a(a9095, kind))


def best_observed(doc: dict, ch: str, kind: str) -> dict | None:
    """The largest observed POD of any size (ties: the smallest size), with where."""
    best = None
    for c in doc["conditions"]:
        for key, cell in c["cells"].items():
            T, cch = key.split("|")
            if cch != ch:
                continue
            for m in METHODS:
                for s in _sizes_of(doc, kind):
                    ps = cell[m]["per_size"].get(s["label"])
                    if ps and (best is None or (ps["pod"], -s["a"]) > (best["pod"], -best["a"])):
                        best = {"pod": ps["pod"], "hits": ps["hits"], "n": ps["n"], "a": s["a"], "method": m,
                                "load": c["label"], "length": T}
    return best


def smallest_found(doc: dict, ch: str, kind: str) -> tuple[dict | None, dict | None]:
    """(smallest size found on every pinion, best a90/95 within the tested sizes), each with where
    (method, load, length), over every method, load and record length of a channel."""
    sizes = _sizes_of(doc, kind)
    best_all, best_9095 = None, None
    for c in doc["conditions"]:
        for key, cell in c["cells"].items():
            T, cch = key.split("|")
            if cch != ch:
                continue
            for m in METHODS:
                r = cell[m]
                for s in sizes:
                    ps = r["per_size"].get(s["label"])
                    if ps and ps["hits"] == ps["n"] == doc["plan"]["n_pinions"] \
                            and (best_all is None or s["a"] < best_all["a"]):
                        best_all = {"a": s["a"], "label": s["label"], "method": m, "load": c["label"], "length": T}
                fit = r[kind]["ahat_vs_a"]
                v = fit.get("a90_95")
                if fit.get("increasing") and v is not None and v <= max(s["a"] for s in sizes) \
                        and (best_9095 is None or v < best_9095["a90_95"]):
                    best_9095 = {"a90_95": v, "a90": fit["a90"], "method": m, "load": c["label"], "length": T}
    return best_all, best_9095


def reading(doc: dict) -> list[str]:
    L = []
    for ch in doc["channels"]:
        parts = []
        for kind, what in (("crack", "crack"), ("pits", "pits")):
            sizes = _sizes_of(doc, kind)
            unit = "mm" if kind == "crack" else "mm² (pitted area)"
            a_all, a95 = smallest_found(doc, ch, kind)
            if a_all is None and a95 is None:
                bo = best_observed(doc, ch, kind)
                parts.append(f"**{what}: none found at any size** up to {_fmt_a(max(s['a'] for s in sizes), kind)} {unit} "
                             "(no size detected on every pinion, no a90/95 within the sizes, by any method, load or length"
                             + (f"; the most: {bo['hits']}/{bo['n']} at {_fmt_a(bo['a'], kind)} {unit.split(' ')[0]} ({bo['method']}, {bo['load']}, "
                                f"{bo['length']})" if bo and bo["hits"] else "") + ")")
                continue
            t = []
            if a_all:
                t.append(f"smallest found on every pinion {_fmt_a(a_all['a'], kind)} {unit} ({a_all['method']}, "
                         f"{a_all['load']}, {a_all['length']})")
            if a95:
                t.append(f"smallest a90/95 {_fmt_a(a95['a90_95'], kind)} {unit} (a90 {_fmt_a(a95['a90'], kind)}; "
                         f"{a95['method']}, {a95['load']}, {a95['length']})")
            else:
                t.append("no a90/95 within the tested sizes")
            parts.append(f"**{what}**: " + "; ".join(t))
        brk = []
        for c in doc["conditions"]:
            cell = c["cells"][f"{max(c['lengths_s']):g} s|{ch}"]
            if "broken" not in cell[METHODS[0]]["per_size"]:
                brk.append(f"{c['label']}: not recorded")
                continue
            brk.append(f"{c['label']}, {max(c['lengths_s']):g} s: " + ", ".join(
                f"{m} {cell[m]['per_size']['broken']['hits']}/{cell[m]['per_size']['broken']['n']}" for m in METHODS))
        parts.append("**broken tooth**: " + "; ".join(brk))
        L.append(f"- **{ch}**: " + ". ".join(parts) + ".")
    return L


def write_report(doc: dict, out: str | Path, figures: bool = True) -> None:
    out = Path(out)
    plan, sec = doc["plan"], doc["seconds"]
    n = plan["n_pinions"]
    crack, pits = _sizes_of(doc, "crack"), _sizes_of(doc, "pits")
    pit_text = ", ".join(f"{s['a']:g} mm² × {s['depth_mm']:g} mm deep" for s in pits)
    rig_pits = " (the last: the rig's pitting)" if pits and pits[-1]["a"] == 20.0 and pits[-1]["depth_mm"] == 1.0 else ""
    L = [f"# Probability of detection against fault size{' (quick run: not for comparison)' if doc['quick'] else ''}",
         "", f"Command: `{doc['command']}`  ",
         f"Simulator: {doc['simulator']}; draw seed {doc['draw_seed']} (pinions drawn at random, numbers "
         f">= {MIN_PINION_NUMBER}).", "", made_with_text(doc.get("made_with")), "",
         f"Cost from nothing: simulation {sec['simulation_sum'] / 60:.1f} min of scenario run time on {doc['workers']} "
         f"worker(s), a {doc['cpu_count']}-core machine; this invocation {sec['total'] / 60:.1f} min.", "",
         *([f"**Partial run** (stopped by its CPU budget): " + "; ".join(
             f"{c['label']}: {len(c['pinions'])} pinions, sizes {', '.join(c['sizes_run'])}" for c in doc["conditions"])
            + (f"; not run: {', '.join(load_label(x) for x in plan['loads_Nm'] if x not in [c['load_Nm'] for c in doc['conditions']])}"
               if len(doc["conditions"]) < len(plan["loads_Nm"]) else "") + ".", ""] if doc.get("partial") else []),
         f"{n} unseen grade-{plan['grade']} pinions, each in its own mounting, run-to-run scatter on, "
         f"{plan['speed_rpm']:g} rpm; every pinion carries every fault size on tooth 0 (one recording each) and "
         f"{len(plan['baseline_seeds'])} healthy repeats as its baseline; recordings of "
         + ", ".join(f"{d:g} s at {load_label(x)}" for x, d in zip(plan['loads_Nm'], plan['durations_s']))
         + f", analysed at record lengths {', '.join(f'{T:g}' for T in plan['lengths_s'])} s (up to the recording's "
         f"length; the shorter ones are its first seconds). "
         f"Crack: normal to the tooth centre line from the root, depth along its path "
         f"{', '.join(_fmt_a(s['a'], 'crack') for s in crack)} mm (full path {doc['crack_path_mm']:.2f} mm = the broken "
         f"tooth). Pits: rectangular, at the top of the tooth, pitted area "
         f"{pit_text}{rig_pits}. "
         f"Detection at a stated {100 * doc['false_alarm_rate']:g} % false-alarm rate: " +
         "; ".join(f"`{k}` = {v}" for k, v in doc["methods"].items()) + ".", "",
         "POD per MIL-HDBK-1823A (`classifier.pod`): â = the margin (statistic / the method's threshold), â_dec = 1. "
         "**â versus a**: ln â regressed on ln a by maximum likelihood, responses below the noise floor â_th "
         f"(the {100 * doc['noise_floor_quantile']:g} % quantile of the healthy recordings' own margins) left-censored; a90/95 from the "
         "delta-method bound (Wald, one-sided 95 %). **hit/miss**: logit POD on ln a by maximum likelihood, a90/95 by "
         "the likelihood ratio. Cells: a90 / a90/95 (â versus a); the same by hit/miss. 'flat': the response does not "
         "grow with size (slope's 95 % lower bound ≤ 0), no a90; 'in the noise': fewer than 3 responses above the "
         "noise floor; 'none found' / 'all found': every response a miss / a hit (no curve to fit); 'step': hits "
         "and misses separated by size (the POD jumps between two tested sizes, see the per-size table); "
         "'not run': fewer than two sizes recorded.", "",
         "## Reading (generated from the numbers below)", "", *reading(doc), ""]
    for kind, sizes in (("crack", crack), ("pits", pits)):
        L += [f"## a90 / a90/95 ({SIZE_UNIT[kind]}): â versus a; hit/miss", "",
              "| load | length | channel | " + " | ".join(METHODS) + " |", "|---|---|---|" + "---|" * len(METHODS)]
        for c in doc["conditions"]:
            for key, cell in c["cells"].items():
                T, ch = key.split("|")
                L.append(f"| {c['label']} | {T} | {ch} | " + " | ".join(
                    f"{_fit_text(cell[m][kind]['ahat_vs_a'], kind, [s['a'] for s in sizes])}; "
                    f"{_fit_text(cell[m][kind]['hit_miss'], kind, [s['a'] for s in sizes])}" for m in METHODS) + " |")
        L.append("")
    sizes = plan["sizes"]
    for c in doc["conditions"]:
        L += [f"## Detected / {n} pinions at {c['label']}", "",
              "| length | channel | method | " + " | ".join(s["label"] for s in sizes) + " |",
              "|---|---|---|" + "---|" * len(sizes)]
        for key, cell in c["cells"].items():
            T, ch = key.split("|")
            for m in METHODS:
                L.append(f"| {T} | {ch} | {m} | " + " | ".join(
                    _hits(cell[m]["per_size"][s["label"]], n) if s["label"] in cell[m]["per_size"] else "not run"
                    for s in sizes) + " |")
        L.append("")
    L += ["Figures: `pod.png` (POD against size, per channel and method, every load), `ahat_vs_a.png` (the â-versus-a "
          "fits of the pooled baseline at the longest record). Every number: `results.json`.", ""]
    (out / "report.md").write_text("\n".join(L))
    if figures:
        plot_pod(doc, out / "pod.png")
        plot_ahat(doc, out / "ahat_vs_a.png")


def _size_ticks(ax, values: list[float], kind: str) -> None:
    """A log size axis labelled at the sizes tested (no minor labels)."""
    from matplotlib.ticker import NullFormatter, NullLocator

    ax.set_xscale("log")
    v = sorted(set(values))
    ax.set_xticks(v, [_fmt_a(x, kind) for x in v], fontsize=7)
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_minor_formatter(NullFormatter())


_COLORS = {"tooth_ratio": "tab:green", "baseline": "tab:blue", "baseline-pooled": "tab:red"}
_STYLES = ("-", "--", ":")


def plot_pod(doc: dict, path: Path) -> None:
    """Observed POD (fraction of pinions) against size at each load's longest record, per fault type (rows),
    channel (columns), method (colour) and load (line style); the broken tooth as a point at the full
    crack path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chans = list(doc["channels"])
    fig, axes = plt.subplots(2, len(chans), figsize=(4.2 * len(chans), 7.0), constrained_layout=True, squeeze=False)
    for r, kind in enumerate(FAULT_TYPES):
        sizes = _sizes_of(doc, kind)
        for j, ch in enumerate(chans):
            ax = axes[r, j]
            for ci, c in enumerate(doc["conditions"]):
                T = f"{max(c['lengths_s']):g} s"
                cell = c["cells"][f"{T}|{ch}"]
                for m in METHODS:
                    run = [s for s in sizes if s["label"] in cell[m]["per_size"]]
                    y = [cell[m]["per_size"][s["label"]]["pod"] for s in run]
                    ax.plot([s["a"] for s in run], y, color=_COLORS[m], ls=_STYLES[ci % 3], marker="o", ms=3, lw=1,
                            label=f"{m}, {c['label']}, {T}" if r == 0 and j == 0 else None)
                    if kind == "crack" and "broken" in cell[m]["per_size"]:
                        ax.plot([doc["crack_path_mm"] * (1 + 0.02 * ci)], [cell[m]["per_size"]["broken"]["pod"]],
                                color=_COLORS[m], marker="s", ms=5, ls="none")
            ax.axhline(0.9, color="grey", lw=0.6, ls=":")
            _size_ticks(ax, [s["a"] for s in sizes] + ([doc["crack_path_mm"]] if kind == "crack" else []), kind)
            ax.set_ylim(-0.03, 1.03)
            ax.set_xlabel(("crack depth (mm; squares: broken tooth)" if kind == "crack" else "pitted area (mm²)"))
            ax.set_ylabel("POD at 1 % false alarms")
            ax.set_title(f"{ch}, {kind} (each load at its longest record)", fontsize=9)
    axes[0, 0].legend(fontsize=6, ncol=1)
    fig.suptitle(f"Probability of detection on {doc['plan']['n_pinions']} unseen pinions per size", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_ahat(doc: dict, path: Path) -> None:
    """â versus a (log-log) of the pooled baseline at the longest record and the first load, per
    channel and fault type: responses, the censoring floor, the decision threshold and the fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chans = list(doc["channels"])
    c = doc["conditions"][0]
    T = f"{max(c['lengths_s']):g} s"
    m = "baseline-pooled"
    fig, axes = plt.subplots(2, len(chans), figsize=(4.2 * len(chans), 7.0), constrained_layout=True, squeeze=False)
    for r, kind in enumerate(FAULT_TYPES):
        sizes = _sizes_of(doc, kind)
        for j, ch in enumerate(chans):
            ax = axes[r, j]
            cell = c["cells"][f"{T}|{ch}"][m]
            for s in sizes:
                if s["label"] not in cell["per_size"]:
                    continue
                v = np.asarray(cell["per_size"][s["label"]]["margins"])
                ax.plot(np.full(v.size, s["a"]), v, "o", ms=3, color="k", alpha=0.6)
            th = cell[kind].get("ahat_th")
            ax.axhline(1.0, color="tab:red", lw=0.8, label="â_dec (1 % false alarms)")
            if th is not None:
                ax.axhline(th, color="grey", lw=0.8, ls="--", label="â_th (noise floor, censored below)")
            fit = cell[kind]["ahat_vs_a"]
            if fit.get("beta0") is not None:
                a = np.geomspace(min(s["a"] for s in sizes), max(s["a"] for s in sizes), 50)
                ax.plot(a, np.exp(fit["beta0"] + fit["beta1"] * np.log(a)), color="tab:blue", lw=1, label="fit")
            ax.set_yscale("log")
            _size_ticks(ax, [s["a"] for s in sizes], kind)
            ax.set_xlabel("crack depth (mm)" if kind == "crack" else "pitted area (mm²)")
            ax.set_ylabel("â = margin")
            ax.set_title(f"{ch}, {kind}: {m}, {c['label']}, {T}", fontsize=9)
            if r == 0 and j == 0:
                ax.legend(fontsize=6)
    fig.suptitle("â versus a (MIL-HDBK-1823A)", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
