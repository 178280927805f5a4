"""`gear-classify experiment baseline-checks`: does the baseline method's stated false-alarm rate hold,
and what does a remount do to it?

Two checks of the claims of `classifier.baseline` (and of the no-baseline `tooth_ratio`), on pinions
drawn at random (`draw_seed`, recorded; numbers >= 1000, never a development number), grade 7,
10 N·m (+ the rig's 0.3 N·m drag), 600 rpm, 4 s recordings (the unseen-gear experiment's condition),
run-to-run scatter on:

- **False-alarm rate.** Every pinion is recorded healthy five times in its own mounting (seeds 0 and
  900-903: five independent run-to-run draws). Each of the five is tested against a baseline made of
  the other four (the production baseline: four repeats), so every test is a healthy recording that
  was not used for fitting; with `n_pinions` = 40 that is 200 tests per channel. For each method that
  states a false-alarm rate (`baseline`: threshold from the pinion's own repeats; `baseline-pooled`:
  the pinion's level with the rig's run-to-run scale pooled over the *other* pinions;
  `tooth_ratio`: the no-baseline indicator with a threshold from the other pinions' healthy
  recordings), the observed rate with its Clopper-Pearson 95 % interval, and an interval by bootstrap
  over pinions (the five tests of one pinion share recordings, so they are not independent).
- **Remounting.** The first `n_remount` pinions are taken off and mounted again (another `mounting`
  number: other runout phases, encoder eccentricities, coupling misalignment) and recorded healthy
  and with each rig fault (crack, pitting, broken, double-crack). The baseline is the four repeats in
  the first mounting; what each method detects, and how often it flags the remounted healthy pinion.

`run_baseline_checks(out, quick=False, ...)` generates two datasets with `gear-cosim batch`
(`classifier.experiments.generate_dataset`): DATA/remount (the remounted recordings) and
DATA/first-mounting (the healthy recordings in the first mounting), and writes OUT/results.json,
OUT/report.md and OUT/false_alarms.png. `--quick`: 4 pinions (3 remounted), 1.2 s recordings (for
tests; with `--scenario cosim.batch:synthetic_rig` it runs in seconds).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from cosim import dataset as cds

from classifier import unseen_gear
from classifier.unseen_gear import MIN_PINION_NUMBER
from classifier.provenance import made_with, made_with_text

NAME = "baseline-checks"
REMOUNT_CLASSES = ("healthy", "crack", "pitting", "broken", "double-crack")


@dataclass(frozen=True)
class ChecksPlan:
    n_pinions: int                       # pinions with healthy repeats (false-alarm tests: 5 per pinion)
    n_remount: int                       # of them, remounted and recorded with every class
    duration_s: float
    healthy_seeds: tuple[int, ...] = (0, 900, 901, 902, 903)
    grade: int = 7
    load_Nm: float = 10.0
    speed_rpm: float = 600.0
    quick: bool = False

    def to_dict(self) -> dict:
        return asdict(self)


FULL = ChecksPlan(n_pinions=40, n_remount=16, duration_s=4.0)
QUICK = ChecksPlan(n_pinions=4, n_remount=3, duration_s=1.2, quick=True)


def draw_specimens(draw_seed: int, n_pinions: int) -> tuple[list[int], list[int]]:
    """`n_pinions` distinct pinion numbers and as many remount numbers (the `mounting` of the second
    assembly), all distinct, in [1000, 2^31), from `draw_seed` (a stream of its own, "BCHK")."""
    out = unseen_gear.draw_pinions(draw_seed, 2 * n_pinions, stream=0x4243484B)
    return out[:n_pinions], out[n_pinions:]


def grids(plan: ChecksPlan, pinions: list[int], remounts: list[int]) -> tuple[dict, dict]:
    """The two batch grids: every pinion healthy in its own mounting (mounting = pinion number) at
    every healthy seed; the first `n_remount` pinions in their second mounting with every class at
    seed 0."""
    common = {"preset": "rig", "accuracy_grade": plan.grade, "speed_rpm": plan.speed_rpm,
              "load_Nm": plan.load_Nm, "duration_s": plan.duration_s}
    first = {**common, "seed": list(plan.healthy_seeds),
             "specimens": [{"fault": "healthy", "pinion_specimen": p, "mounting": p} for p in pinions]}
    second = {**common, "seed": plan.healthy_seeds[0],
              "specimens": [{"fault": f, "pinion_specimen": p, "mounting": m}
                            for p, m in zip(pinions[:plan.n_remount], remounts) for f in REMOUNT_CLASSES]}
    return first, second


# --------------------------------------------------------------------------- recordings
CHANNELS = {"count TE": "te_count_rad", "timed TE": "te_timed_rad", "housing": "accel_m_per_s2"}
SAMPLES_PER_REV = 1024


def truncate_recording(arrays: dict, seconds: float) -> dict:
    """The first `seconds` of a recording: every channel on the encoders' time base (`time_s`) and on
    the accelerometer's (`accel_time_s`) cut to the instants before ``t0 + seconds`` of its base."""
    out = dict(arrays)
    for base in ("time_s", "accel_time_s"):
        if base not in arrays:
            continue
        t = np.asarray(arrays[base], dtype=float)
        keep = t < t[0] + float(seconds)
        for k, v in arrays.items():
            a = np.asarray(v)
            if a.ndim >= 1 and a.shape[-1] == t.size and (base == "accel_time_s") == (k in cds.ACCEL_CHANNELS):
                out[k] = a[..., keep]
    return out


def recording_tsas(arrays: dict, meta: dict, seconds: float | None = None) -> dict[str, np.ndarray]:
    """{channel: pinion TSA over the hunting period} of a recording (its first `seconds`, or all)."""
    from classifier import angle_domain as ad

    if seconds is not None:
        arrays = truncate_recording(arrays, seconds)
    rpp = ad.hunting_period_revs(int(meta["z1"]), int(meta["z2"]))
    out = {}
    for ch, name in CHANNELS.items():
        xa, _ = ad.shaft_angle_signal(arrays, meta, channel=name, shaft="pinion",
                                      samples_per_rev=SAMPLES_PER_REV, revs_per_period=rpp)
        out[ch] = ad.tsa(xa, SAMPLES_PER_REV, rpp)
    return out


def tooth_ratio(tsa: np.ndarray, z1: int, rpp: int) -> float:
    """`classifier.indicators.tooth_peak_ratio` of a TSA's residual signal (no baseline)."""
    from classifier import indicators as ind

    return ind.tooth_peak_ratio(ind.residual_signal(tsa, z1, rpp), z1, rpp)


def load_checks(data_dirs, plan: ChecksPlan) -> dict:
    """{"pinions": {p: {"first": [{channel: tsa}] in `healthy_seeds` order, "remount": {class: {ch: tsa}}}},
    "z1", "rpp"} from the experiment's datasets (the first mounting's and the remount's)."""
    from classifier import angle_domain as ad
    from classifier.data import load_dataset

    P: dict = {}
    z1 = rpp = None
    scenarios = [s for d in data_dirs for s in load_dataset(d).scenarios]
    data_dir = ", ".join(map(str, data_dirs))
    for s in scenarios:
        sc = cds.read_scenario(s.path, sha256=s.sha256)
        meta = sc.meta
        if z1 is None:
            z1, rpp = int(meta["z1"]), ad.hunting_period_revs(int(meta["z1"]), int(meta["z2"]))
        p, m = int(s.params["pinion_specimen"]), int(s.params["mounting"])
        e = P.setdefault(p, {"first": {}, "remount": {}})
        tsas = recording_tsas(sc.arrays, meta)
        if m == p:
            e["first"][int(s.params["seed"])] = tsas
        else:
            e["remount"][s.params["fault_class"]] = tsas
    # datasets cut short (`--data` on a run stopped by its CPU budget): the pinions with all their
    # healthy recordings; a remounted pinion only with every class recorded
    complete = {p: e for p, e in P.items() if all(sd in e["first"] for sd in plan.healthy_seeds)}
    if len(complete) < 3:
        raise ValueError(f"datasets {data_dir}: {len(complete)} pinions with all {len(plan.healthy_seeds)} healthy "
                         "recordings (>= 3 needed)")
    for e in complete.values():
        e["first"] = [e["first"][sd] for sd in plan.healthy_seeds]
        if set(e["remount"]) != set(REMOUNT_CLASSES):
            e["remount"] = {}
    return {"pinions": complete, "z1": z1, "rpp": rpp}


# --------------------------------------------------------------------------- false alarms
FALSE_ALARM_RATE = 0.01
CALIBRATION_RATES = (0.01, 0.05, 0.1)
"""The stated rates checked: 1 % (the claim), and 5 % / 10 %, where 200 tests hold enough alarms
(10 and 20 expected) to see whether the threshold's distribution assumption holds in its tail."""
FAR_METHODS = ("baseline", "baseline-pooled", "tooth_ratio")
BOOTSTRAP = 2000


def far_margins(feat: dict, false_alarm_rate: float) -> dict:
    """{channel: {method: [[margin of test i of pinion p] for p]}}: each healthy recording of the first
    mounting against a baseline of the pinion's other four (`baseline`, `baseline-pooled` with the
    scale pooled over the other pinions' baseline repeats), and its tooth_ratio against the threshold
    from the other pinions' healthy recordings (`tooth_ratio`)."""
    from classifier.baseline import BaselineDetector, pooled_log_scale, repeat_statistics
    from classifier.pod_experiment import tooth_ratio_threshold

    P, z1, rpp = feat["pinions"], feat["z1"], feat["rpp"]
    pins = list(P)
    out: dict = {}
    for ch in CHANNELS:
        H = {p: [r[ch] for r in P[p]["first"]] for p in pins}
        S = {p: repeat_statistics(H[p][1:], z1, rpp) for p in pins}      # the baseline seeds' own statistics
        tr = {p: [tooth_ratio(x, z1, rpp) for x in H[p]] for p in pins}
        res = {m: [] for m in FAR_METHODS}
        for p in pins:
            scale = pooled_log_scale([S[q] for q in pins if q != p])
            thr = tooth_ratio_threshold([tr[q] for q in pins if q != p], false_alarm_rate)
            own, pooled = [], []
            for i in range(len(H[p])):
                det = BaselineDetector(false_alarm_rate, teeth=z1, revs_per_period=rpp).fit(
                    [H[p][j] for j in range(len(H[p])) if j != i])
                own.append(det.margin(H[p][i]))
                pooled.append(det.with_pooled_scale(scale).margin(H[p][i]))
            res["baseline"].append(own)
            res["baseline-pooled"].append(pooled)
            res["tooth_ratio"].append([v / thr for v in tr[p]])
        out[ch] = res
    return out


def rate_summary(margins_per_pinion: list[list[float]], stated: float, seed: int = 0) -> dict:
    """Observed false-alarm rate of tests grouped by pinion: alarms / tests, the Clopper-Pearson 95 %
    interval (tests taken as independent), a 95 % percentile interval by bootstrap over pinions (the
    tests of one pinion share recordings), and whether the stated rate lies in the Clopper-Pearson one."""
    from classifier.pod import clopper_pearson

    M = [np.asarray(m, float) for m in margins_per_pinion]
    alarms = np.array([int(np.sum(m > 1.0)) for m in M])
    tests = np.array([m.size for m in M])
    k, n = int(alarms.sum()), int(tests.sum())
    lo, hi = clopper_pearson(k, n)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(M), size=(BOOTSTRAP, len(M)))
    boot = alarms[idx].sum(1) / tests[idx].sum(1)
    blo, bhi = np.percentile(boot, [2.5, 97.5])
    return {"stated": stated, "alarms": k, "tests": n, "pinions": len(M), "rate": k / n, "ci95": [lo, hi],
            "ci95_pinion_bootstrap": [float(blo), float(bhi)], "holds": bool(lo <= stated <= hi),
            "holds_pinion_bootstrap": bool(blo <= stated <= bhi), "pinions_with_alarm": int(np.sum(alarms > 0))}


# --------------------------------------------------------------------------- remounting
REMOUNT_METHODS = ("baseline", "baseline-pooled", "baseline-remount", "tooth_ratio")
REMOUNT_TEXT = {
    "baseline": "against own baseline (first mounting), threshold from its own four repeats",
    "baseline-pooled": "against own baseline (first mounting), the rig's pooled run-to-run scale",
    "baseline-remount": "against own baseline (first mounting), threshold spread from the rig's measured "
                        "remount scatter (the other remounted pinions' healthy recordings)",
    "tooth_ratio": "no baseline: tooth_ratio, threshold from the other pinions' healthy recordings"}


def remount_margins(feat: dict, plan: ChecksPlan) -> dict:
    """{channel: {method: {"same mounting": [margin], class: [margin per remounted pinion]}}}: the
    baseline is the four repeats of the first mounting (seeds 900-903); "same mounting" is the
    pinion's fifth healthy recording there (seed 0), the classes are its recordings after the remount.
    `baseline-remount` takes its spread from the other remounted pinions' healthy recordings
    (`classifier.baseline.threshold_from_offsets`), never the tested pinion's."""
    from classifier.baseline import BaselineDetector, pooled_log_scale, repeat_statistics, threshold_from_offsets
    from classifier.pod_experiment import tooth_ratio_threshold

    P, z1, rpp = feat["pinions"], feat["z1"], feat["rpp"]
    pins = list(P)
    rem = [p for p in pins if P[p]["remount"]]
    out: dict = {}
    for ch in CHANNELS:
        H = {p: [r[ch] for r in P[p]["first"]] for p in pins}
        S = {p: repeat_statistics(H[p][1:], z1, rpp) for p in pins}
        tr = {p: [tooth_ratio(x, z1, rpp) for x in H[p]] for p in pins}
        det = {p: BaselineDetector(FALSE_ALARM_RATE, teeth=z1, revs_per_period=rpp).fit(H[p][1:]) for p in rem}
        offset = {p: float(np.log(det[p].score(P[p]["remount"]["healthy"][ch]) / np.exp(np.log(det[p].statistics_).mean())))
                  for p in rem}
        res = {m: {c: [] for c in ("same mounting",) + REMOUNT_CLASSES} for m in REMOUNT_METHODS}
        for p in rem:
            d = det[p]
            dets = {"baseline": d,
                    "baseline-pooled": d.with_pooled_scale(pooled_log_scale([S[q] for q in pins if q != p]))}
            thr_rm = threshold_from_offsets(d.statistics_, [offset[q] for q in rem if q != p], FALSE_ALARM_RATE)
            thr_tr = tooth_ratio_threshold([tr[q] for q in pins if q != p], FALSE_ALARM_RATE)
            recs = {"same mounting": H[p][0], **{c: P[p]["remount"][c][ch] for c in REMOUNT_CLASSES}}
            for c, x in recs.items():
                res["baseline"][c].append(dets["baseline"].margin(x))
                res["baseline-pooled"][c].append(dets["baseline-pooled"].margin(x))
                res["baseline-remount"][c].append(d.score(x) / thr_rm)
                res["tooth_ratio"][c].append(tooth_ratio(x, z1, rpp) / thr_tr)
        out[ch] = res
    return out


def remount_summary(margins: dict) -> dict:
    out: dict = {}
    for ch, by_m in margins.items():
        out[ch] = {}
        for m, by_c in by_m.items():
            out[ch][m] = {c: {"flagged": int(np.sum(np.asarray(v) > 1.0)), "n": len(v),
                              "margin_median": float(np.median(v)), "margin_min": float(np.min(v)),
                              "margins": [float(x) for x in v]} for c, v in by_c.items()}
    return out


# --------------------------------------------------------------------------- the experiment
def default_data_root(quick: bool, draw_seed: int) -> Path:
    return Path("gearte-data") / f"{NAME}{'-quick' if quick else ''}-draw{int(draw_seed)}"


def run_baseline_checks(out: str | Path, quick: bool = False, draw_seed: int | None = None,
                        data_out: str | Path | None = None, workers: int | None = 1,
                        scenario: str | None = None, log=print, figures: bool = True,
                        simulate: bool = True) -> dict:
    """Run the experiment end to end (module docstring); returns the results document.
    `simulate=False` (`--data DIR`): analyse the datasets under `data_out` as they are."""
    from classifier.experiments import generate_dataset

    plan = QUICK if quick else FULL
    draw_seed = unseen_gear.resolve_draw_seed(draw_seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    root = Path(data_out) if data_out is not None else default_data_root(quick, draw_seed)
    t0 = time.perf_counter()
    pins, remounts = draw_specimens(draw_seed, plan.n_pinions)
    log(f"{NAME}: draw seed {draw_seed}; {len(pins)} pinions, {plan.n_remount} remounted")
    first, second = grids(plan, pins, remounts)
    dirs = [generate_dataset(g, root / sub, workers=workers, scenario=scenario, log=log) if simulate else root / sub
            for g, sub in ((second, "remount"), (first, "first-mounting"))]
    t_data = time.perf_counter() - t0
    feat = load_checks(dirs, plan)
    far: dict = {}
    for rate in CALIBRATION_RATES:
        mg = far_margins(feat, rate)
        for ch, by_m in mg.items():
            for m, per_pin in by_m.items():
                far.setdefault(ch, {}).setdefault(m, {})[f"{rate:g}"] = {
                    **rate_summary(per_pin, rate), **({"margins": per_pin} if rate == FALSE_ALARM_RATE else {})}
    for ch in CHANNELS:
        log(f"{NAME}: {ch}: " + "; ".join(
            f"{m} {far[ch][m]['0.01']['alarms']}/{far[ch][m]['0.01']['tests']}" for m in FAR_METHODS))
    remount = remount_summary(remount_margins(feat, plan))
    sim_sum = sum(float(e.get("wall_s") or 0.0) for d in dirs for e in cds.read_manifest(d)["scenarios"])
    total = time.perf_counter() - t0
    doc = {"experiment": NAME, "quick": quick, "draw_seed": int(draw_seed),
           "command": f"gear-classify experiment {NAME}{' --quick' if quick else ''} --draw-seed {draw_seed} "
                      f"--out {out}" + (f" --scenario {scenario}" if scenario else "")
                      + ("" if simulate else f" --data {root}"),
           "n_pinions_tested": len(feat["pinions"]),
           "n_remounted_tested": sum(1 for e in feat["pinions"].values() if e["remount"]),
           "created_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
           "plan": plan.to_dict(), "pinions": pins, "remount_mountings": remounts[:plan.n_remount],
           "channels": CHANNELS, "false_alarm_rate": FALSE_ALARM_RATE, "calibration_rates": list(CALIBRATION_RATES),
           "far_methods": list(FAR_METHODS), "remount_methods": REMOUNT_TEXT,
           "simulator": scenario or "cosim.rig:simulate_rig (gear-cosim batch default)",
           "made_with": made_with(dirs), "datasets": [str(d) for d in dirs],
           "false_alarms": far, "remount": remount,
           "seconds": {"data": round(t_data, 1), "total": round(total, 1), "simulation_sum": round(sim_sum, 1)},
           "workers": workers, "cpu_count": os.cpu_count()}
    (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
    write_report(doc, out, figures=figures)
    log(f"{NAME}: wrote {out / 'report.md'} ({total:.0f} s)")
    return doc


# --------------------------------------------------------------------------- report
FAR_TEXT = {"baseline": "own baseline (four repeats; threshold from their own spread)",
            "baseline-pooled": "own baseline, the rig's pooled run-to-run scale (other pinions)",
            "tooth_ratio": "no baseline: tooth_ratio against the other pinions' healthy recordings"}


def _pct(x: float) -> str:
    return f"{100 * x:.2g} %" if x < 0.1 else f"{100 * x:.3g} %"


def _ci(c) -> str:
    return f"[{_pct(c[0])}, {_pct(c[1])}]"


def _outside(r: dict) -> str:
    """A note where the stated rate lies outside the Clopper-Pearson interval (which takes the tests
    as independent), and whether the bootstrap over pinions (which does not) contains it; the
    bootstrap is only read with >= 5 alarms (with fewer its percentile interval is degenerate)."""
    side = "fewer" if r["rate"] < r["stated"] else "more"
    boot_ok = r["alarms"] >= 5 and r.get("holds_pinion_bootstrap", False)
    if r["holds"]:
        return ""
    if boot_ok:
        return (f" (outside the Clopper-Pearson interval, {side} than stated; inside the pinion bootstrap "
                f"{_ci(r['ci95_pinion_bootstrap'])}: the alarms fall on {r['pinions_with_alarm']} of {r['pinions']} pinions)")
    return f" (**outside**: {side} than stated)"


def reading(doc: dict) -> list[str]:
    """Plain statements drawn from the numbers (the report's reading)."""
    far, rem = doc["false_alarms"], doc["remount"]
    L = []
    for ch in doc["channels"]:
        parts = []
        for m in doc["far_methods"]:
            r = far[ch][m]["0.01"]
            tail = [f"{_pct(far[ch][m][k]['rate'])} at a stated {_pct(float(k))}" + _outside(far[ch][m][k])
                    for k in far[ch][m] if k != "0.01"]
            parts.append(f"`{m}` {r['alarms']}/{r['tests']} = {_pct(r['rate'])} {_ci(r['ci95'])}"
                         f"{_outside(r)}; {', '.join(tail)}")
        L.append(f"- **False alarms, {ch}** (stated 1 %): " + "; ".join(parts) + ".")
    n = next(iter(next(iter(rem.values())).values()))["healthy"]["n"]
    for ch in doc["channels"]:
        parts = []
        for m in doc["remount_methods"]:
            r = rem[ch][m]
            found = [c for c in REMOUNT_CLASSES[1:] if r[c]["flagged"] == n]
            parts.append(f"`{m}` flags {r['healthy']['flagged']}/{n} remounted healthy pinions "
                         f"({r['same mounting']['flagged']}/{n} in the same mounting) and detects "
                         + (", ".join(f"{c} {r[c]['flagged']}/{n}" for c in REMOUNT_CLASSES[1:]))
                         + ("" if found else " (no fault on every pinion)"))
        L.append(f"- **Remounted, {ch}**: " + "; ".join(parts) + ".")
    return L


def write_report(doc: dict, out: str | Path, figures: bool = True) -> None:
    out = Path(out)
    plan, sec = doc["plan"], doc["seconds"]
    L = [f"# The baseline's stated false-alarm rate, and remounting{' (quick run: not for comparison)' if doc['quick'] else ''}",
         "", f"Command: `{doc['command']}`  ",
         f"Simulator: {doc['simulator']}; draw seed {doc['draw_seed']} (pinions drawn at "
         f"random, numbers >= {MIN_PINION_NUMBER}).", "", made_with_text(doc.get("made_with")), "",
         f"Cost from nothing: simulation {sec['simulation_sum'] / 60:.1f} min of scenario run time on "
         f"{doc['workers']} worker(s), a {doc['cpu_count']}-core machine; this invocation {sec['total'] / 60:.1f} min.", "",
         f"Grade {plan['grade']}, {plan['load_Nm'] + cds.default_residual_drag_Nm():g} N·m ({plan['load_Nm']:g} N·m + the "
         f"rig's drag), {plan['speed_rpm']:g} rpm, {plan['duration_s']:g} s recordings, run-to-run scatter on. "
         f"{doc['n_pinions_tested']} pinions"
         + (f" (of the plan's {plan['n_pinions']}: the run was stopped by its CPU budget)" if doc['n_pinions_tested'] < plan['n_pinions'] else "")
         + f", each recorded healthy {len(plan['healthy_seeds'])} times in its own mounting "
         f"(seeds {', '.join(map(str, plan['healthy_seeds']))}); every recording is tested against a baseline of the "
         f"other {len(plan['healthy_seeds']) - 1} (the production baseline), so "
         f"{doc['n_pinions_tested'] * len(plan['healthy_seeds'])} healthy tests per channel, none used for fitting its own "
         "threshold. The pooled scale and the tooth_ratio threshold come from the other pinions only. "
         f"Remount: {doc['n_remounted_tested']} of the pinions mounted again (another `mounting` number) and recorded "
         "healthy and with each rig fault; their baseline is the first mounting's four repeats (seeds 900-903).", "",
         "Methods: " + "; ".join(f"`{k}` = {v}" for k, v in FAR_TEXT.items()) + ". Remount only: `baseline-remount` = "
         + REMOUNT_TEXT["baseline-remount"] + ".", "",
         "## Reading (generated from the numbers below)", "", *reading(doc), "",
         "## False alarms on healthy recordings", "",
         "Alarms / tests and the rate, its Clopper-Pearson 95 % interval (the tests as independent), an interval by "
         "bootstrap over pinions (a pinion's five tests share recordings), and the pinions with at least one alarm. "
         "At a stated 5 % and 10 % the tests hold enough alarms to check the threshold's distribution in its tail.", "",
         "| method | channel | stated 1 % | Clopper-Pearson | pinion bootstrap | pinions | stated 5 % | stated 10 % |",
         "|---|---|---|---|---|---|---|---|"]
    for m in doc["far_methods"]:
        for ch in doc["channels"]:
            r = doc["false_alarms"][ch][m]
            a = r["0.01"]
            L.append(f"| {m} | {ch} | {a['alarms']}/{a['tests']} = {_pct(a['rate'])} | {_ci(a['ci95'])} | "
                     f"{_ci(a['ci95_pinion_bootstrap'])} | {a['pinions_with_alarm']}/{a['pinions']} | "
                     + " | ".join(f"{r[k]['alarms']}/{r[k]['tests']} {_ci(r[k]['ci95'])}" for k in r if k != "0.01") + " |")
    n = doc["n_remounted_tested"]
    L += ["", f"## Remounted pinions ({n}): flagged / {n} (median margin = statistic / threshold)", "",
          "| method | channel | healthy, same mounting | healthy, remounted | " + " | ".join(REMOUNT_CLASSES[1:]) + " |",
          "|---|---|---|---|" + "---|" * len(REMOUNT_CLASSES[1:])]
    for m in doc["remount_methods"]:
        for ch in doc["channels"]:
            r = doc["remount"][ch][m]
            L.append(f"| {m} | {ch} | " + " | ".join(f"{r[c]['flagged']}/{r[c]['n']} ({r[c]['margin_median']:.2g})"
                                                     for c in ("same mounting",) + REMOUNT_CLASSES) + " |")
    L += ["", "Figure: `false_alarms.png` (observed against stated false-alarm rate, and the remount detections). "
          "Every number: `results.json`.", ""]
    (out / "report.md").write_text("\n".join(L))
    if figures:
        plot_checks(doc, out / "false_alarms.png")


def plot_checks(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chans = list(doc["channels"])
    fig, axes = plt.subplots(2, len(chans), figsize=(4.0 * len(chans), 7.4), constrained_layout=True)
    rates = [float(k) for k in doc["false_alarms"][chans[0]][doc["far_methods"][0]]]
    for j, ch in enumerate(chans):
        ax = axes[0, j]
        for i, m in enumerate(doc["far_methods"]):
            r = doc["false_alarms"][ch][m]
            x = np.array(rates) * (1 + 0.06 * (i - 1))
            y = np.array([r[f"{q:g}"]["rate"] for q in rates])
            lo = np.array([r[f"{q:g}"]["ci95"][0] for q in rates])
            hi = np.array([r[f"{q:g}"]["ci95"][1] for q in rates])
            ax.errorbar(100 * x, 100 * y, yerr=[100 * (y - lo), 100 * (hi - y)], marker="o", ls="none", capsize=3, label=m)
        ax.plot([0.8, 12], [0.8, 12], color="grey", lw=0.8, ls=":", label="observed = stated")
        ax.set_xscale("log"), ax.set_ylim(0, None)
        ax.set_xlabel("stated false-alarm rate (%)"), ax.set_ylabel("observed (%), 95 % interval")
        ax.set_title(f"{ch}: {doc['false_alarms'][ch][doc['far_methods'][0]]['0.01']['tests']} healthy tests", fontsize=9)
        if j == 0:
            ax.legend(fontsize=7)
        ax = axes[1, j]
        cols = ("same mounting",) + REMOUNT_CLASSES
        A = np.array([[doc["remount"][ch][m][c]["flagged"] / doc["remount"][ch][m][c]["n"] for c in cols]
                      for m in doc["remount_methods"]])
        ax.imshow(A, vmin=0, vmax=1, cmap="viridis", aspect="auto")
        for a in range(A.shape[0]):
            for b in range(A.shape[1]):
                ax.text(b, a, f"{A[a, b]:.2f}", ha="center", va="center", fontsize=7, color="white" if A[a, b] < 0.6 else "black")
        ax.set_xticks(range(len(cols)), ["healthy\n(same)", "healthy\n(remount)", *REMOUNT_CLASSES[1:]], fontsize=7, rotation=30)
        ax.set_yticks(range(len(doc["remount_methods"])), list(doc["remount_methods"]) if j == 0 else [], fontsize=7)
        ax.set_title(f"{ch}: fraction flagged after a remount", fontsize=9)
    fig.suptitle("Does the stated false-alarm rate hold, and what does a remount do?", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def check_cli_options(args, name: str, conditions: bool = False) -> tuple[int, str, Path]:
    """The options `gear-classify experiment NAME` takes for the monitoring experiments (baseline-checks,
    pod), checked before anything runs: (draw seed, out, data root). One error for the first bad one."""
    from cosim.outpaths import check_output_dir

    if args.data is not None and not Path(args.data).is_dir():
        raise ValueError(f"--data must be the folder of an earlier run's datasets (its --data-out), got {args.data!r}")
    unused = [o for o, v in (("--grid-set", args.grid_set),
                             ("--noise-reference", args.noise_reference), ("--repeats", args.repeats),
                             ("--epochs", args.epochs))
              + (() if conditions else (("--conditions", getattr(args, "conditions", None)),)) if v]
    if unused:
        raise ValueError(f"{unused[0]} is not an option of {name} (options: "
                         f"--quick, --draw-seed, --out, --data-out or --data, --workers, --scenario"
                         f"{', --conditions' if conditions else ''})")
    draw = unseen_gear.resolve_draw_seed(args.draw_seed, "--draw-seed")
    if args.scenario is not None:
        from cosim.batch import resolve_scenario

        try:
            resolve_scenario(args.scenario)
        except ValueError as exc:
            raise ValueError(f"--scenario: {exc}") from None
    out = args.out or str(Path("gearte-reports") / f"{name}{'-quick' if args.quick else ''}")
    from classifier.experiments import check_report_dir

    check_report_dir(out, name, args.quick)
    data = Path(args.data_out) if args.data_out else Path("gearte-data") / f"{name}{'-quick' if args.quick else ''}-draw{draw}"
    check_output_dir(data, "--data-out")
    return draw, out, data


def cmd_baseline_checks(args) -> int:
    draw, out, data = check_cli_options(args, NAME)
    run_baseline_checks(out, quick=args.quick, draw_seed=draw, data_out=args.data or data, workers=args.workers,
                        scenario=args.scenario, log=lambda m: print(m, flush=True), simulate=args.data is None)
    return 0
