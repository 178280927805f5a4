"""`gear-classify experiment unseen-gear`: what can be diagnosed on a gear never trained on, and where.

Every method x channel x fault x load x grade, tested on pinions never used in training:

- methods: the paper's CNN on the band-passed channel (`cnn`); the CNN on the recording's baseline
  residual (`cnn-residual`: the angle-domain signal minus the mean TSA of its own pinion's healthy
  repeats, shaft orders 0..3 removed, `classifier.baseline.residual_against_baseline`); the
  condition indicators (`classifier.indicators`, plus `tooth_pp`: the largest per-tooth
  peak-to-peak of the residual signal, and `tooth_ratio`: `classifier.indicators.tooth_peak_ratio`,
  the worst tooth against the gear's own median tooth) with a threshold (`indicator`: the indicator and its sign
  chosen on the training pinions for each fault, its AUC on the test pinions) or a multinomial
  logistic model on their logarithms (`logistic`, numpy/scipy, L2 1e-2, trained on the training
  and validation pinions); and the indicators against the pinion's own baseline (`baseline`:
  `classifier.baseline.BaselineDetector` fitted on the pinion's healthy repeats, false-alarm rate
  1 %, score = statistic / threshold).
- channels: count TE (`te_count_rad`, the paper's), time-interval TE (`te_timed_rad`), the housing
  accelerometer (`accel_m_per_s2`, the DAQ's 10.24 kHz channel). TSAs over the pinion's hunting
  period (3 revolutions on the rig), 1024 samples per revolution (`classifier.angle_domain`).
- detection: AUC of healthy against each fault over the test pinions (one healthy and one faulty
  recording per pinion: the same physical gear before and after the fault, in the same mounting), a
  95 % interval by bootstrap over test pinions (paired, 2000 resamples); classification: accuracy
  over the five classes on the test pinions' windows (CNN) or recordings (logistic), mean ± sd over
  test pinions and CNN seeds.
- specimens: pinion numbers drawn at random (`draw_seed`, recorded; >= 1000, so never one used in
  development); each pinion in its own mounting; the gear is the same wheel throughout (as on a rig
  where pinions are exchanged). The first `n_test` numbers are the test pinions, then validation,
  then training. Baselines: grid key `baseline_seeds` (healthy repeats of every pinion, docs/batch.md).
- learning curve: the CNNs at the first condition trained on 2, 4, 8 ... pinions per class.

`run_unseen_gear(out, quick=False, ...)` generates one dataset per condition with `gear-cosim batch`
(`classifier.experiments.generate_dataset`) and writes OUT/results.json, OUT/report.md and
OUT/auc.png, OUT/learning_curve.png. `--quick`: one condition, 3 test pinions, short recordings and
a few epochs (for tests; with `--scenario cosim.batch:synthetic_rig` it runs in seconds).
"""

from __future__ import annotations

import json
import os
import secrets
import time
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from cosim import dataset as cds
from cosim.limits import INTEGER_LIMITS, integer_range_text

from classifier import angle_domain as ad
from classifier import indicators as ind
from classifier.baseline import (BaselineDetector, detection_statistic, pooled_log_scale, remove_shaft_orders,
                                 repeat_statistics, residual_against_baseline)
from classifier.data import load_dataset
from classifier.provenance import made_with, made_with_text
from classifier.signals import extract

NAME = "unseen-gear"
CLASSES = ("healthy", "crack", "pitting", "broken", "double-crack")
FAULTS = CLASSES[1:]
CHANNELS = {"count TE": "te_count_rad", "timed TE": "te_timed_rad", "housing": "accel_m_per_s2"}
RAW_SIGNAL = {"count TE": "te-bandpass", "timed TE": "te-timed-bandpass", "housing": "vib-acc"}
METHODS = ("cnn", "cnn-residual", "indicator", "logistic", "baseline", "baseline-pooled")
METHOD_TEXT = {"cnn": "CNN (band-passed channel)", "cnn-residual": "CNN on the baseline residual",
               "indicator": "indicator + threshold", "logistic": "indicators, logistic model",
               "baseline": "against own baseline (FAR 1 %, threshold from its own repeats)",
               "baseline-pooled": "against own baseline (FAR 1 %, the rig's pooled repeat scatter)"}
BASELINE_METHODS = ("baseline", "baseline-pooled")
FEATURES = ind.INDICATOR_NAMES + ("tooth_pp", "tooth_ratio")
SAMPLES_PER_REV = 1024
RESIDUAL_WINDOW_REVS = 2            # CNN-residual windows: 2 pinion revolutions (0.2 s at 600 rpm)
RAW_WINDOW_S = 0.2                  # CNN windows: 0.2 s (the paper's Table 6 window)
FALSE_ALARM_RATE = 0.01
BOOTSTRAP = 2000
MIN_PINION_NUMBER = 1000            # development used numbers below 100


@dataclass(frozen=True)
class Condition:
    grade: int
    load_Nm: float                  # the brake's setting; the rig's residual drag adds 0.3 N·m
    n_test: int                     # test pinions (each carries every class)
    n_train: int
    n_val: int = 1

    @property
    def label(self) -> str:
        return f"grade {self.grade}, {self.load_Nm + cds.default_residual_drag_Nm():g} N·m"

    @property
    def tag(self) -> str:
        return f"g{self.grade}-{self.load_Nm:g}Nm"


@dataclass(frozen=True)
class Plan:
    conditions: tuple[Condition, ...]
    duration_s: float
    baseline_seeds: tuple[int, ...]
    windows_per_recording: int
    epochs: int
    lr: float
    cnn_seeds: tuple[int, ...]
    learning_curve: tuple[int, ...]   # training pinions per class (first condition); its full n_train too
    speed_rpm: float = 600.0
    quick: bool = False

    def to_dict(self) -> dict:
        d = asdict(self)
        d["conditions"] = [{**asdict(c), "label": c.label} for c in self.conditions]
        return d


FULL = Plan(
    conditions=(Condition(7, 10.0, 16, 12, 2), Condition(3, 30.0, 16, 6, 2),
                Condition(7, 0.0, 4, 3), Condition(7, 30.0, 4, 3), Condition(3, 0.0, 4, 3),
                Condition(3, 10.0, 4, 3)),
    duration_s=4.0, baseline_seeds=(900, 901, 902, 903), windows_per_recording=20, epochs=50,
    lr=1e-4, cnn_seeds=(0, 1), learning_curve=(2, 4, 8))
QUICK = Plan(conditions=(Condition(7, 10.0, 3, 2),), duration_s=1.2, baseline_seeds=(900, 901, 902),
             windows_per_recording=4, epochs=4, lr=1e-3, cnn_seeds=(0,), learning_curve=(1,), quick=True)


# --------------------------------------------------------------------------- specimens and grids
def resolve_draw_seed(draw_seed: int | None, name: str = "draw_seed") -> int:
    """The experiment's draw seed: a fresh random one when None; refused (naming it `name`, e.g.
    ``--draw-seed``) unless an integer in the seed range (``cosim.limits.INTEGER_LIMITS["seed"]``,
    ``[0, 2**32)``)."""
    lo, hi = INTEGER_LIMITS["seed"]
    if draw_seed is None:
        return secrets.randbelow(hi + 1)
    if isinstance(draw_seed, bool) or not isinstance(draw_seed, (int, np.integer)) or not lo <= draw_seed <= hi:
        raise ValueError(f"{name} must be an integer in {integer_range_text('seed')}, got {draw_seed!r}")
    return int(draw_seed)


def draw_pinions(draw_seed: int, n: int, stream: int = 0x554E5345) -> list[int]:
    """n distinct specimen numbers in [1000, 2^31) from `draw_seed` (never a development number), in
    the experiment's own stream (`stream`: "UNSE" here; each experiment names its own)."""
    rng = np.random.default_rng(np.random.SeedSequence([stream, int(draw_seed)]))
    out: list[int] = []
    while len(out) < n:
        v = int(rng.integers(MIN_PINION_NUMBER, 2**31))
        if v not in out:
            out.append(v)
    return out


def roles(cond: Condition, pool: list[int]) -> dict[str, list[int]]:
    """The pinions of a condition: the first n_test of the draw are tested, then validation, train."""
    need = cond.n_test + cond.n_val + cond.n_train
    if len(pool) < need:
        raise ValueError(f"pool must hold >= {need} pinions for {cond.label}, got {len(pool)}")
    return {"test": pool[:cond.n_test], "val": pool[cond.n_test:cond.n_test + cond.n_val],
            "train": pool[cond.n_test + cond.n_val:need]}


def condition_grid(cond: Condition, pinions: list[int], plan: Plan) -> dict:
    """The batch grid of one condition: every pinion (own mounting) with every class, and healthy
    repeats of each as its baseline (docs/batch.md `baseline_seeds`)."""
    return {"preset": "rig",
            "specimens": [{"fault": f, "pinion_specimen": p, "mounting": p} for p in pinions for f in CLASSES],
            "accuracy_grade": cond.grade, "speed_rpm": plan.speed_rpm, "load_Nm": cond.load_Nm,
            "duration_s": plan.duration_s, "seed": 0, "baseline_seeds": list(plan.baseline_seeds)}


# --------------------------------------------------------------------------- per-recording features
def _even_windows(x: np.ndarray, window: int, n: int) -> np.ndarray:
    """n windows of `window` samples spread evenly over x (n, window) float32."""
    if x.size < window:
        raise ValueError(f"duration_s: a recording of {x.size} samples cannot hold a window of {window}")
    starts = np.linspace(0, x.size - window, n).round().astype(int)
    return np.stack([x[s:s + window] for s in starts]).astype(np.float32)


def load_condition(data_dir: Path, plan: Plan, classes: tuple[str, ...] = CLASSES) -> dict:
    """Features of every recording of a condition's dataset, grouped by pinion.

    Returns {"pinions": {p: {"classes": {class: rec}, "repeats": {channel: [tsa, ...]}}}, "z1", "rpp"}
    with rec = {"indicators": {ch: {name: value}}, "tsa": {ch: array}, "raw": {ch: windows},
    "angle": {ch: aligned angle signal}}."""
    ds = load_dataset(data_dir)
    out: dict = {"pinions": {}}
    z1 = rpp = None
    for s in ds.scenarios:
        sc = cds.read_scenario(s.path, sha256=s.sha256)
        meta, arrays = sc.meta, sc.arrays
        if z1 is None:
            z1, z2 = int(meta["z1"]), int(meta["z2"])
            rpp = ad.hunting_period_revs(z1, z2)
        p = int(s.params["pinion_specimen"])
        entry = out["pinions"].setdefault(p, {"classes": {}, "repeats": {ch: [] for ch in CHANNELS}})
        is_repeat = not s.params.get("baseline_of")
        rec = {"indicators": {}, "tsa": {}, "raw": {}, "angle": {}}
        for ch, name in CHANNELS.items():
            xa, _ = ad.shaft_angle_signal(arrays, meta, channel=name, shaft="pinion",
                                          samples_per_rev=SAMPLES_PER_REV, revs_per_period=rpp)
            t = ad.tsa(xa, SAMPLES_PER_REV, rpp)
            if is_repeat:
                entry["repeats"][ch].append(t)
                continue
            vals = ind.condition_indicators(t, z1, rpp)
            residual = ind.residual_signal(t, z1, rpp)
            vals["tooth_pp"] = detection_statistic(residual, z1, rpp)
            vals["tooth_ratio"] = ind.tooth_peak_ratio(residual, z1, rpp)
            rec["indicators"][ch] = vals
            rec["tsa"][ch] = t
            rec["angle"][ch] = xa.astype(np.float32)
            x, fs = extract(RAW_SIGNAL[ch], arrays, meta)
            rec["raw"][ch] = _even_windows(x, int(round(RAW_WINDOW_S * fs)), plan.windows_per_recording)
        if not is_repeat:
            entry["classes"][s.params["fault_class"]] = rec
    out.update(z1=z1, rpp=rpp)
    for p, e in out["pinions"].items():
        missing = [c for c in classes if c not in e["classes"]]
        if missing or any(len(v) < 3 for v in e["repeats"].values()):
            raise ValueError(f"dataset {data_dir}: pinion {p} lacks {missing or 'three baseline repeats'}")
        for ch in CHANNELS:   # the CNN's baseline-residual windows (reference: mean of the repeats)
            ref = np.mean(e["repeats"][ch], axis=0)
            for rec in e["classes"].values():
                r = residual_against_baseline(rec["angle"][ch], ref, SAMPLES_PER_REV, rpp)
                rec.setdefault("residual", {})[ch] = _even_windows(
                    r, RESIDUAL_WINDOW_REVS * SAMPLES_PER_REV, plan.windows_per_recording)
                rec["angle"][ch] = None
    return out


# --------------------------------------------------------------------------- statistics
def auc(neg, pos) -> float:
    """Area under the ROC curve of scores `pos` (faulty) above `neg` (healthy); ties count 1/2."""
    neg, pos = np.asarray(neg, float), np.asarray(pos, float)
    return float(((pos[:, None] > neg[None, :]) + 0.5 * (pos[:, None] == neg[None, :])).mean())


def auc_interval(neg, pos, n_boot: int = BOOTSTRAP, seed: int = 0) -> tuple[float, float]:
    """95 % percentile interval of the paired AUC by bootstrap over pinions (neg[i], pos[i]: pinion i)."""
    neg, pos = np.asarray(neg, float), np.asarray(pos, float)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, neg.size, size=(n_boot, neg.size))
    n, p = neg[idx], pos[idx]
    a = ((p[:, :, None] > n[:, None, :]) + 0.5 * (p[:, :, None] == n[:, None, :])).mean(axis=(1, 2))
    lo, hi = np.percentile(a, [2.5, 97.5])
    return float(lo), float(hi)


def _detection(neg, pos) -> dict:
    lo, hi = auc_interval(neg, pos)
    return {"auc": auc(neg, pos), "ci95": [lo, hi]}


def _log_features(rec: dict, ch: str) -> np.ndarray:
    return np.log(np.abs([rec["indicators"][ch][k] for k in FEATURES]) + 1e-300)


def fit_logistic(X: np.ndarray, y: np.ndarray, n_classes: int, l2: float = 1e-2) -> tuple:
    """Multinomial logistic regression (standardised features, L2 on the weights), L-BFGS."""
    from scipy.optimize import minimize
    from scipy.special import logsumexp

    mu, sd = X.mean(0), X.std(0) + 1e-12
    Z = (X - mu) / sd
    d = Z.shape[1]
    Y = np.eye(n_classes)[y]

    def loss(w):
        W, b = w[:d * n_classes].reshape(d, n_classes), w[d * n_classes:]
        L = Z @ W + b
        lse = logsumexp(L, axis=1)
        P = np.exp(L - lse[:, None])
        f = (lse - (L * Y).sum(1)).mean() + l2 * (W ** 2).sum()
        G = (P - Y) / len(y)
        return f, np.concatenate([(Z.T @ G + 2 * l2 * W).ravel(), G.sum(0)])

    w = minimize(loss, np.zeros(d * n_classes + n_classes), jac=True, method="L-BFGS-B").x
    return mu, sd, w[:d * n_classes].reshape(d, n_classes), w[d * n_classes:]


def predict_logistic(model, X: np.ndarray) -> np.ndarray:
    from scipy.special import softmax

    mu, sd, W, b = model
    return softmax(((X - mu) / sd) @ W + b, axis=1)


# --------------------------------------------------------------------------- methods
def indicator_methods(feat: dict, rl: dict) -> dict:
    """`indicator`, `logistic` and `baseline` for every channel and fault of one condition."""
    P = feat["pinions"]
    z1, rpp = feat["z1"], feat["rpp"]
    fit_pins, test = rl["train"] + rl["val"], rl["test"]
    out: dict = {}
    for ch in CHANNELS:
        res: dict = {"indicator": {}, "logistic": {}, "baseline": {}}
        # indicator + threshold: the indicator and its sign chosen on the training pinions
        for f in FAULTS:
            best = None
            for k in FEATURES:
                tr_h = [P[p]["classes"]["healthy"]["indicators"][ch][k] for p in fit_pins]
                tr_f = [P[p]["classes"][f]["indicators"][ch][k] for p in fit_pins]
                sign = 1.0 if np.mean(tr_f) >= np.mean(tr_h) else -1.0
                a_tr = auc(sign * np.asarray(tr_h), sign * np.asarray(tr_f))
                if best is None or a_tr > best[0]:
                    best = (a_tr, k, sign)
            _, k, sign = best
            neg = [sign * P[p]["classes"]["healthy"]["indicators"][ch][k] for p in test]
            pos = [sign * P[p]["classes"][f]["indicators"][ch][k] for p in test]
            per = {kk: auc([P[p]["classes"]["healthy"]["indicators"][ch][kk] for p in test],
                           [P[p]["classes"][f]["indicators"][ch][kk] for p in test]) for kk in FEATURES}
            res["indicator"][f] = {**_detection(neg, pos), "indicator": k, "sign": sign,
                                   "train_auc": best[0], "test_auc_each (larger = faulty)": per}
        # logistic: five classes
        X = np.stack([_log_features(P[p]["classes"][c], ch) for p in fit_pins for c in CLASSES])
        y = np.array([i for _ in fit_pins for i in range(len(CLASSES))])
        model = fit_logistic(X, y, len(CLASSES))
        Xt = np.stack([_log_features(P[p]["classes"][c], ch) for p in test for c in CLASSES])
        prob = predict_logistic(model, Xt).reshape(len(test), len(CLASSES), len(CLASSES))
        correct = prob.argmax(2) == np.arange(len(CLASSES))[None, :]
        res["logistic"]["accuracy_per_pinion"] = (100 * correct.mean(1)).tolist()
        for i, f in enumerate(FAULTS, start=1):
            res["logistic"][f] = _detection(1 - prob[:, 0, 0], 1 - prob[:, i, 0])
        # against the pinion's own baseline: the threshold's spread from its own repeats, or the rig's
        # pooled run-to-run scale (measured on the training pinions' repeats, never the test pinions')
        scale = pooled_log_scale([repeat_statistics(P[p]["repeats"][ch], z1, rpp) for p in fit_pins])
        own = {p: BaselineDetector(FALSE_ALARM_RATE, teeth=z1, revs_per_period=rpp).fit(P[p]["repeats"][ch])
               for p in test}
        res["baseline"] = _baseline_result(P, test, ch, own)
        res["baseline-pooled"] = {**_baseline_result(P, test, ch, {p: d.with_pooled_scale(scale)
                                                                    for p, d in own.items()}),
                                  "pooled_log_sd": scale[0], "pooled_dof": scale[1]}
        out[ch] = res
    return out


def repeatability(feat: dict) -> dict:
    """How much two measurements of the same gear differ: every pair of a pinion's healthy repeats
    (same specimen and mounting, independent run-to-run draws), TSA difference with pinion orders
    0..3 removed, its peak |.| and RMS; median, 90th percentile and largest over all pairs of all
    pinions. TE in µm along the line of action (rad x the gear's base radius), housing in m/s²."""
    from gearte_physics.presets import get_preset

    rb2_um = get_preset("rig").pair.gear.base_radius_m * 1e6
    out: dict = {}
    for ch in CHANNELS:
        scale, unit = (rb2_um, "um") if "TE" in ch else (1.0, "m/s2")
        peak, rms = [], []
        for e in feat["pinions"].values():
            R = e["repeats"][ch]
            for i in range(len(R)):
                for j in range(i + 1, len(R)):
                    d = remove_shaft_orders(np.asarray(R[j]) - np.asarray(R[i]), feat["rpp"]) * scale
                    peak.append(float(np.max(np.abs(d))))
                    rms.append(float(np.sqrt(np.mean(d ** 2))))
        out[ch] = {"unit": unit, "pairs": len(peak),
                   **{f"{name}_{k}": float(f(np.asarray(v))) for name, v in (("peak", peak), ("rms", rms))
                      for k, f in (("median", np.median), ("p90", lambda a: np.percentile(a, 90)), ("max", np.max))}}
    return out


def _baseline_result(P: dict, test: list[int], ch: str, detectors: dict) -> dict:
    """Each test pinion against its own healthy repeats (its fitted `BaselineDetector`, FAR 1 %):
    detections, false alarms of its healthy recording, margins (statistic / threshold), AUC."""
    margins = {c: [] for c in CLASSES}
    thresholds = []
    for p in test:
        det = detectors[p]
        thresholds.append(det.threshold_)
        for c in CLASSES:
            margins[c].append(det.margin(P[p]["classes"][c]["tsa"][ch]))
    out = {"threshold_median": float(np.median(thresholds)),
           "false_alarms": int(np.sum(np.asarray(margins["healthy"]) > 1)), "n_pinions": len(test),
           "healthy_margins": list(map(float, margins["healthy"]))}
    for f in FAULTS:
        m = np.asarray(margins[f])
        out[f] = {**_detection(margins["healthy"], m), "detected": int(np.sum(m > 1)),
                  "margin_min": float(m.min()), "margin_median": float(np.median(m)), "margins": m.tolist()}
    return out


def cnn_arrays(feat: dict, pins: list[int], ch: str, kind: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Windows X, labels y and pinion index (position in `pins`) of the CNN input `kind` ("raw" or
    "residual")."""
    X, y, g = [], [], []
    for j, p in enumerate(pins):
        for i, c in enumerate(CLASSES):
            w = feat["pinions"][p]["classes"][c][kind][ch]
            X.append(w), y.append(np.full(len(w), i)), g.append(np.full(len(w), j))
    return np.concatenate(X), np.concatenate(y), np.concatenate(g)


def cnn_task(payload: dict) -> dict:
    """Train one CNN (one seed) and score the test pinions: accuracy and per-recording detection scores."""
    import torch

    from classifier.data import Normaliser
    from classifier.train import TrainConfig, fit, predict_proba

    torch.set_num_threads(1)
    Xtr, ytr, Xv, yv, Xt, yt, gt = (payload[k] for k in ("Xtr", "ytr", "Xv", "yv", "Xt", "yt", "gt"))
    norm = Normaliser.fit(Xtr)
    t0 = time.perf_counter()
    model, hist = fit(norm(Xtr), ytr, norm(Xv), yv, len(CLASSES),
                      TrainConfig(epochs=payload["epochs"], lr=payload["lr"], seed=payload["seed"], threads=1))
    prob = predict_proba(model, norm(Xt))
    n_p = int(gt.max()) + 1
    acc_p = [100.0 * float((prob[gt == j].argmax(1) == yt[gt == j]).mean()) for j in range(n_p)]
    score = np.zeros((n_p, len(CLASSES)))          # mean P(not healthy) per pinion and class
    for j in range(n_p):
        for i in range(len(CLASSES)):
            m = (gt == j) & (yt == i)
            score[j, i] = float(1 - prob[m, 0].mean())
    return {**{k: payload[k] for k in ("condition", "channel", "method", "seed", "n_train")},
            "accuracy": 100.0 * float((prob.argmax(1) == yt).mean()), "accuracy_per_pinion": acc_p,
            "scores": score.tolist(), "best_epoch": hist.best_epoch, "seconds": round(time.perf_counter() - t0, 1)}


CNN_CACHE = "cnn-tasks.json"
"""OUT/cnn-tasks.json: every trained CNN's scores by `cnn_task_key`, reused by a rerun."""


def cnn_task_key(cond: Condition, dataset_checksum: str, payload: dict) -> str:
    """What a CNN task's result depends on: the condition, its dataset (checksum of its files), the
    channel, input, seed, training pinions and the training settings."""
    import hashlib

    key = [cond.tag, cond.n_test, cond.n_train, cond.n_val, dataset_checksum, payload["channel"],
           payload["method"], payload["seed"], payload["n_train"], payload["epochs"], payload["lr"],
           int(payload["Xtr"].shape[0]), int(payload["Xtr"].shape[1])]
    return hashlib.sha256(json.dumps(key).encode()).hexdigest()[:24]


def cnn_payloads(ci: int, cond: Condition, feat: dict, rl: dict, plan: Plan, learning_curve: bool) -> list[dict]:
    sizes = sorted({*([n for n in plan.learning_curve if n < cond.n_train] if learning_curve else []),
                    cond.n_train})
    out = []
    for ch in CHANNELS:
        for method, kind in (("cnn", "raw"), ("cnn-residual", "residual")):
            Xv, yv, _ = cnn_arrays(feat, rl["val"], ch, kind)
            Xt, yt, gt = cnn_arrays(feat, rl["test"], ch, kind)
            for n in sizes:
                Xtr, ytr, _ = cnn_arrays(feat, rl["train"][:n], ch, kind)
                seeds = plan.cnn_seeds if n == cond.n_train else plan.cnn_seeds[:1]
                for s in seeds:
                    out.append(dict(condition=ci, channel=ch, method=method, seed=s, n_train=n,
                                    Xtr=Xtr, ytr=ytr, Xv=Xv, yv=yv, Xt=Xt, yt=yt, gt=gt,
                                    epochs=plan.epochs, lr=plan.lr))
    return out


def summarise_cnn(tasks: list[dict], cond_index: int, n_train: int) -> dict:
    """{channel: {method: {accuracy mean/sd over pinions and seeds, per fault AUC (mean over seeds) + CI}}}"""
    out: dict = {}
    for ch in CHANNELS:
        for method in ("cnn", "cnn-residual"):
            runs = [t for t in tasks if t["condition"] == cond_index and t["channel"] == ch
                    and t["method"] == method and t["n_train"] == n_train]
            if not runs:
                continue
            accs = [a for t in runs for a in t["accuracy_per_pinion"]]
            S = np.mean([t["scores"] for t in runs], axis=0)      # seed-averaged score per pinion x class
            res = {"accuracy_mean": float(np.mean(accs)), "accuracy_sd": float(np.std(accs, ddof=1)) if len(accs) > 1 else 0.0,
                   "accuracy_per_seed": [t["accuracy"] for t in runs], "seeds": [t["seed"] for t in runs],
                   "best_epochs": [t["best_epoch"] for t in runs]}
            for i, f in enumerate(FAULTS, start=1):
                per_seed = [auc(np.asarray(t["scores"])[:, 0], np.asarray(t["scores"])[:, i]) for t in runs]
                res[f] = {**_detection(S[:, 0], S[:, i]), "auc_per_seed": per_seed,
                          "auc_sd_over_seeds": float(np.std(per_seed, ddof=1)) if len(per_seed) > 1 else 0.0}
            out.setdefault(ch, {})[method] = res
    return out


# --------------------------------------------------------------------------- the experiment
def default_data_root(quick: bool, draw_seed: int) -> Path:
    """gearte-data/unseen-gear[-quick]-draw<seed> under the working directory (a rerun resumes)."""
    return Path("gearte-data") / f"{NAME}{'-quick' if quick else ''}-draw{int(draw_seed)}"


def cmd_unseen_gear(args) -> int:
    """`gear-classify experiment unseen-gear`: options checked before anything runs."""
    from cosim.outpaths import check_output_dir

    unused = [o for o, v in (("--data", args.data), ("--grid-set", args.grid_set),
                             ("--noise-reference", args.noise_reference), ("--repeats", args.repeats))
              if v]
    if unused:
        raise ValueError(f"{unused[0]} is not an option of unseen-gear (it makes its own datasets; "
                         f"options: --quick, --draw-seed, --out, --data-out, --workers, --jobs, --epochs, --scenario)")
    draw = resolve_draw_seed(args.draw_seed, "--draw-seed")
    out = args.out or str(Path("gearte-reports") / f"{NAME}{'-quick' if args.quick else ''}")
    from classifier.experiments import check_report_dir

    check_report_dir(out, NAME, args.quick, resume_files=(CNN_CACHE,))   # a rerun reuses its CNNs
    data_out = args.data_out or default_data_root(args.quick, draw)
    check_output_dir(data_out, "--data-out")
    conds = [c.strip() for c in args.conditions.split(",")] if getattr(args, "conditions", None) else None
    tags = [c.tag for c in (QUICK if args.quick else FULL).conditions]
    if conds and any(c not in tags for c in conds):
        raise ValueError(f"--conditions must be among {', '.join(tags)}, got {args.conditions!r}")
    run_unseen_gear(out, quick=args.quick, draw_seed=draw, data_out=data_out, workers=args.workers,
                    jobs=args.jobs, scenario=args.scenario, epochs=args.epochs, conditions=conds)
    return 0


class _InProcess:
    """`jobs=1`: the pool's submit/result interface, run at once in this process."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, *a):
        from concurrent.futures import Future

        f = Future()
        f.set_result(fn(*a))
        return f


def run_unseen_gear(out: str | Path, quick: bool = False, draw_seed: int | None = None,
                    data_out: str | Path | None = None, workers: int | None = 2, jobs: int = 2,
                    scenario: str | None = None, epochs: int | None = None, log=print,
                    figures: bool = True, conditions: list[str] | None = None) -> dict:
    """Run the experiment end to end (module docstring); returns the results document.

    `conditions`: tags (``g7-10Nm``, ``g3-30Nm``, ...) to run a part of the plan (a partial run: the
    report says which conditions it holds)."""
    from classifier.experiments import generate_dataset

    plan = QUICK if quick else FULL
    if conditions:
        tags = [c.tag for c in plan.conditions]
        bad = [c for c in conditions if c not in tags]
        if bad:
            raise ValueError(f"conditions must be among {', '.join(tags)}, got {', '.join(bad)}")
        plan = replace(plan, conditions=tuple(c for c in plan.conditions if c.tag in conditions))
    if epochs is not None:
        plan = replace(plan, epochs=int(epochs))
    draw_seed = resolve_draw_seed(draw_seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data_root = Path(data_out) if data_out is not None else default_data_root(quick, draw_seed)
    t0 = time.perf_counter()
    pool = draw_pinions(draw_seed, max(c.n_test + c.n_val + c.n_train for c in plan.conditions))
    log(f"{NAME}: draw seed {draw_seed}; test pinions {pool[:plan.conditions[0].n_test]}")
    dirs = []
    for cond in plan.conditions:
        rl = roles(cond, pool)
        pins = rl["test"] + rl["val"] + rl["train"]
        dirs.append(generate_dataset(condition_grid(cond, pins, plan), data_root / cond.tag,
                                     workers=workers, scenario=scenario, log=log))
    t_data = time.perf_counter() - t0
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    results: list[dict] = []
    futures = []
    cache_path = out / CNN_CACHE
    try:
        cache = json.loads(cache_path.read_text())
    except (OSError, ValueError):
        cache = {}
    with (ProcessPoolExecutor(max_workers=int(jobs), mp_context=mp.get_context("spawn")) if jobs > 1
          else _InProcess()) as ex:
        for ci, (cond, d) in enumerate(zip(plan.conditions, dirs)):
            rl = roles(cond, pool)
            feat = load_condition(d, plan)
            res = {"condition": cond.label, "grade": cond.grade, "load_Nm": cond.load_Nm,
                   "pinions": rl, "dataset": str(d), "indicators": indicator_methods(feat, rl),
                   "repeatability": repeatability(feat),
                   # how much of each ranged channel (the housing accelerometer) reached the DAQ's range
                   "clipped": cds.dataset_clipping(d)}
            results.append(res)
            log(f"{NAME}: {cond.label}: indicators done ({time.perf_counter() - t0:.0f} s)")
            checksum = load_dataset(d).checksum()
            for pl in cnn_payloads(ci, cond, feat, rl, plan, ci == 0):
                key = cnn_task_key(cond, checksum, pl)
                futures.append((key, ci, {**cache[key], "condition": ci} if key in cache else ex.submit(cnn_task, pl)))
            del feat
        tasks = []
        for key, ci, fu in futures:
            tasks.append(fu if isinstance(fu, dict) else fu.result())
            if key not in cache:     # kept, so a rerun on the same datasets trains only what is missing
                cache[key] = tasks[-1]
                cds.atomic_write_bytes(cache_path, (json.dumps(cache) + "\n").encode())
            t = tasks[-1]
            log(f"{NAME}: {plan.conditions[t['condition']].label} {t['channel']:>8} {t['method']:>12} "
                f"n_train {t['n_train']:2d} seed {t['seed']}: {t['accuracy']:5.1f} % [{t['seconds']} s]")
    for ci, (cond, res) in enumerate(zip(plan.conditions, results)):
        res["cnn"] = summarise_cnn(tasks, ci, cond.n_train)
    first = plan.conditions[0]
    curve = {ch: {m: [] for m in ("cnn", "cnn-residual")} for ch in CHANNELS}
    for n in sorted({t["n_train"] for t in tasks if t["condition"] == 0}):
        s = summarise_cnn(tasks, 0, n)
        for ch in CHANNELS:
            for m in ("cnn", "cnn-residual"):
                if m in s.get(ch, {}):
                    curve[ch][m].append({"n_train": n, "accuracy_mean": s[ch][m]["accuracy_mean"],
                                         "accuracy_sd": s[ch][m]["accuracy_sd"],
                                         "broken_auc": s[ch][m]["broken"]["auc"]})
    total = time.perf_counter() - t0
    doc = {
        "experiment": NAME, "quick": quick, "draw_seed": int(draw_seed),
        "command": f"gear-classify experiment {NAME}{' --quick' if quick else ''} --draw-seed {draw_seed} "
                   f"--out {out}" + (f" --scenario {scenario}" if scenario else "")
                   + (f" --conditions {','.join(conditions)}" if conditions else ""),
        "partial": bool(conditions),
        "created_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "plan": plan.to_dict(), "classes": list(CLASSES), "channels": CHANNELS, "features": list(FEATURES),
        "methods": METHOD_TEXT, "false_alarm_rate": FALSE_ALARM_RATE,
        "simulator": scenario or "cosim.rig:simulate_rig (gear-cosim batch default)",
        "made_with": made_with(dirs), "conditions": results, "learning_curve": {"condition": first.label, "curve": curve},
        "seconds": {"data": round(t_data, 1), "total": round(total, 1),
                    # what the results cost from nothing (a rerun reuses finished scenarios and CNNs):
                    # the scenarios' own run times and the CNNs' training times, summed
                    "simulation_sum": round(sum(float(e.get("wall_s") or 0.0) for d in dirs
                                                for e in cds.read_manifest(d)["scenarios"]), 1),
                    "cnn_training_sum": round(sum(float(t["seconds"]) for t in tasks), 1),
                    "cnn_reused": sum(1 for key, _, fu in futures if isinstance(fu, dict))},
        "workers": workers, "jobs": jobs, "cpu_count": os.cpu_count(),
    }
    (out / "results.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    write_report(doc, out, figures=figures)
    log(f"{NAME}: wrote {out / 'report.md'} ({total:.0f} s)")
    return doc


# --------------------------------------------------------------------------- confirmation
CONFIRM_CHANNELS = ("timed TE", "housing")


def confirm_broken(out: str | Path, draw_seed: int | None = None, n_pinions: int = 16,
                   data_out: str | Path | None = None, workers: int | None = 2, scenario: str | None = None,
                   log=print) -> dict:
    """The broken tooth on fresh pinions: `n_pinions` grade-7 pinions drawn at random from their own
    stream (numbers in [1000, 2^31): never a development number; one of the experiment's 30 with
    probability ~2e-7), each healthy and broken in its own
    mounting, with healthy repeats as its baseline, 10 N·m, 600 rpm (the full plan's recordings).

    Measures, for timed TE and the housing accelerometer: the AUC of `tooth_ratio` (no baseline, no
    training: larger = faulty) with its 95 % bootstrap interval, and the baseline detection of every
    pinion at a 1 % false-alarm rate with the rig's pooled run-to-run scale taken from the *other*
    pinions' repeats (never the tested one's), and the clipped fraction of the ranged channels per
    class (`cosim.dataset.dataset_clipping`). Writes OUT/confirmation.json; returns the document."""
    from classifier.experiments import generate_dataset

    draw_seed = resolve_draw_seed(draw_seed)
    rng = np.random.default_rng(np.random.SeedSequence([0x434F4E46, draw_seed]))
    pins = [int(v) for v in rng.choice(2**31 - MIN_PINION_NUMBER, size=n_pinions, replace=False) + MIN_PINION_NUMBER]
    plan, classes = FULL, ("healthy", "broken")
    grid = {"preset": "rig", "accuracy_grade": 7, "speed_rpm": plan.speed_rpm, "load_Nm": 10.0,
            "duration_s": plan.duration_s, "seed": 0, "baseline_seeds": list(plan.baseline_seeds),
            "specimens": [{"fault": f, "pinion_specimen": p, "mounting": p} for p in pins for f in classes]}
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    root = Path(data_out) if data_out is not None else Path("gearte-data") / f"{NAME}-confirm-draw{draw_seed}"
    d = generate_dataset(grid, root, workers=workers, scenario=scenario, log=log)
    feat = load_condition(d, plan, classes)
    P, z1, rpp = feat["pinions"], feat["z1"], feat["rpp"]
    res: dict = {}
    for ch in CONFIRM_CHANNELS:
        h = [P[p]["classes"]["healthy"]["indicators"][ch]["tooth_ratio"] for p in pins]
        b = [P[p]["classes"]["broken"]["indicators"][ch]["tooth_ratio"] for p in pins]
        own = {p: BaselineDetector(FALSE_ALARM_RATE, teeth=z1, revs_per_period=rpp).fit(P[p]["repeats"][ch])
               for p in pins}
        m_h, m_b = [], []
        for p in pins:
            det = own[p].with_pooled_scale(pooled_log_scale([own[q].statistics_ for q in pins if q != p]))
            m_h.append(det.margin(P[p]["classes"]["healthy"]["tsa"][ch]))
            m_b.append(det.margin(P[p]["classes"]["broken"]["tsa"][ch]))
        res[ch] = {"tooth_ratio": {**_detection(h, b), "healthy": h, "broken": b},
                   "baseline_pooled": {"detected": int(np.sum(np.asarray(m_b) > 1)),
                                       "false_alarms": int(np.sum(np.asarray(m_h) > 1)), "n_pinions": n_pinions,
                                       "margin_min": float(np.min(m_b)), "margins_broken": m_b,
                                       "margins_healthy": m_h}}
        log(f"{NAME} confirmation, {ch}: tooth_ratio AUC {res[ch]['tooth_ratio']['auc']:.3f} "
            f"{res[ch]['tooth_ratio']['ci95']}; baseline {res[ch]['baseline_pooled']['detected']}/{n_pinions} "
            f"detected, {res[ch]['baseline_pooled']['false_alarms']} false alarms")
    from cosim.dataset import dataset_clipping

    clipped = dataset_clipping(d)       # every housing result states how much of its channel clipped
    for c, per in clipped.items():
        for ch, v in per.items():
            log(f"{NAME} confirmation, {c}: {ch} clipped in {v['clipped']} of {v['recordings']} recordings "
                f"(at most {100 * v['max_fraction']:.3f} % of samples)")
    doc = {"experiment": f"{NAME} confirmation", "draw_seed": draw_seed, "pinions": pins,
           "condition": "grade 7, 10.3 N·m (10 N·m + 0.3 drag), 600 rpm", "duration_s": plan.duration_s,
           "baseline_seeds": list(plan.baseline_seeds), "false_alarm_rate": FALSE_ALARM_RATE,
           "simulator": scenario or "cosim.rig:simulate_rig (gear-cosim batch default)",
           "made_with": made_with([d]), "results": res, "clipped": clipped,
           "seconds": round(time.perf_counter() - t0, 1),
           # what the confirmation cost from nothing: its scenarios' own run times, summed
           "simulation_sum": round(sum(float(e.get("wall_s") or 0.0) for e in cds.read_manifest(d)["scenarios"]), 1)}
    (out / "confirmation.json").write_text(json.dumps(doc, indent=1) + "\n")
    return doc


# --------------------------------------------------------------------------- report
def _by_specimen_reference() -> dict:
    """The current by-specimen CNN accuracies (docs/results/table6-by-specimen), when in a checkout."""
    path = Path(__file__).resolve().parents[1] / "docs" / "results" / "table6-by-specimen" / "results.json"
    sig = {"te-bandpass": "count TE", "te-timed-bandpass": "timed TE", "vib-housing": "housing"}
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return {(r["condition"], sig[r["signal"]]): (r["accuracy_mean"], r["accuracy_std"])
            for r in doc.get("results", []) if r.get("split") == "by-specimen" and r.get("signal") in sig}


def _clipping_lines(clipped: dict | None) -> list[str]:
    """The report's clipping table of one condition (`cosim.dataset.dataset_clipping`: per class, the
    recordings of a ranged channel with any sample at its range, and the largest clipped fraction)."""
    if not clipped:
        return []
    L = ["", "Clipping (recordings with any sample at the channel's range; largest fraction of samples):", "",
         "| class | channel | range | clipped recordings | largest fraction |", "|---|---|---|---|---|"]
    for c, per in clipped.items():
        for ch, v in per.items():
            rails = v.get("channel_range")
            L.append(f"| {c} | {ch} | {f'{rails[0]:.4g} to {rails[1]:.4g}' if rails else '—'} | "
                     f"{v['clipped']} of {v['recordings']} | {100 * v['max_fraction']:.2f} % |")
    return L


def _auc_of(res: dict, method: str, ch: str, f: str) -> dict | None:
    if method in ("cnn", "cnn-residual"):
        return res["cnn"].get(ch, {}).get(method, {}).get(f)
    return res["indicators"][ch][method].get(f)


def _fmt_auc(d: dict | None) -> str:
    if not d:
        return "—"
    return f"{d['auc']:.2f} [{d['ci95'][0]:.2f}, {d['ci95'][1]:.2f}]"


def _best_unseen(res: dict, f: str) -> tuple[float, str, str, dict]:
    """The largest AUC without a baseline (cnn, indicator, logistic) and its method and channel."""
    best = (-1.0, "", "", {})
    for ch in CHANNELS:
        for m in ("cnn", "indicator", "logistic"):
            d = _auc_of(res, m, ch, f)
            if d and d["auc"] > best[0]:
                best = (d["auc"], m, ch, d)
    return best


def reading(doc: dict) -> list[str]:
    """Plain statements drawn from the numbers (the report's reading)."""
    lines = []
    for res in doc["conditions"]:
        n = len(res["pinions"]["test"])
        parts = []
        for f in FAULTS:
            a, m, ch, d = _best_unseen(res, f)
            base = {(c, bm): res["indicators"][c][bm][f] for c in CHANNELS for bm in BASELINE_METHODS}
            on_all = [f"{c} ({bm})" for (c, bm), b in base.items() if b["detected"] == n
                      and res["indicators"][c][bm]["false_alarms"] == 0]
            if a >= 0.9 and d["ci95"][0] >= 0.75:
                verdict = f"diagnosable on an unseen gear (best: {METHOD_TEXT[m]}, {ch}, AUC {_fmt_auc(d)})"
            elif on_all:
                verdict = (f"not on an unseen gear (best AUC {a:.2f}, {METHOD_TEXT[m]}, {ch}), but against "
                           f"its own baseline: detected on {n} of {n} pinions by {', '.join(on_all)}")
            else:
                best_b = max(base, key=lambda k: (base[k]["detected"], base[k]["margin_median"]))
                verdict = (f"not diagnosable (best AUC {a:.2f}; against the baseline at most "
                           f"{base[best_b]['detected']} of {n} pinions, {best_b[0]} ({best_b[1]}), median margin "
                           f"{base[best_b]['margin_median']:.2f})")
            parts.append(f"**{f}**: {verdict}")
        lines.append(f"- {res['condition']} ({n} test pinions): " + "; ".join(parts) + ".")
    return lines


def _cost_text(doc: dict) -> str:
    """What the run cost: from nothing (the scenarios' and CNNs' own times) and this invocation."""
    sec = doc["seconds"]
    if "simulation_sum" not in sec:
        return f"Wall time {sec['total'] / 60:.1f} min (simulation {sec['data'] / 60:.1f} min)."
    w, j = doc.get("workers") or doc.get("cpu_count") or 1, doc.get("jobs") or 1
    return (f"Cost from nothing: simulation {sec['simulation_sum'] / 60:.0f} min of scenario run time "
            f"({sec['simulation_sum'] / 60 / w:.0f} min on {w} workers), CNN training "
            f"{sec['cnn_training_sum'] / 60:.0f} min ({sec['cnn_training_sum'] / 60 / j:.0f} min in {j} jobs), "
            f"on a {doc['cpu_count']}-core machine. This invocation: {sec['total'] / 60:.1f} min"
            + (f" ({sec['cnn_reused']} CNNs reused from `{CNN_CACHE}`, finished scenarios kept)"
               if sec.get("cnn_reused") else "") + ".")


def write_report(doc: dict, out: str | Path, figures: bool = True) -> None:
    """OUT/report.md (and OUT/auc.png, OUT/learning_curve.png) from the results document."""
    from classifier.paper import PAPER_RESULTS

    out = Path(out)
    L = [f"# Diagnosis on an unseen gear{' (quick run: not for comparison)' if doc['quick'] else ''}", "",
         f"Command: `{doc['command']}`  ", f"Simulator: {doc['simulator']}; draw seed {doc['draw_seed']} "
         f"(test pinions drawn at random, numbers >= {MIN_PINION_NUMBER}).", "", made_with_text(doc.get("made_with")), "",
         _cost_text(doc), "",
         "Every pinion carries every class (the same gear healthy and with each fault, in its own mounting) "
         "and has healthy repeats (other seeds: other run-to-run draws) as its baseline. Detection: AUC of "
         "healthy against the fault over the test pinions, 95 % interval by bootstrap over pinions. "
         "Classification: accuracy over the five classes (chance 20 %), mean ± sd over test pinions and "
         "CNN seeds. Methods: " + "; ".join(f"`{k}` = {v}" for k, v in METHOD_TEXT.items()) + ".", "",
         *([f"**Partial run**: only {', '.join(r['condition'] for r in doc['conditions'])} of the plan's "
            "conditions.", ""] if doc.get("partial") else []),
         "## Reading (generated from the numbers below)", "", *reading(doc), ""]
    for res in doc["conditions"]:
        n = len(res["pinions"]["test"])
        L += [f"## {res['condition']}: {n} test pinions, {len(res['pinions']['train'])} training, "
              f"{len(res['pinions']['val'])} validation per class", "",
              f"Test pinions: {', '.join(map(str, res['pinions']['test']))}", "",
              "Detection AUC [95 % interval]:", "",
              "| method | channel | " + " | ".join(FAULTS) + " |", "|---|---|" + "---|" * len(FAULTS)]
        for m in METHODS:
            for ch in CHANNELS:
                L.append(f"| {m} | {ch} | " + " | ".join(_fmt_auc(_auc_of(res, m, ch, f)) for f in FAULTS) + " |")
        L += ["", f"Against each pinion's own baseline (false-alarm rate {FALSE_ALARM_RATE:.0%} stated; threshold "
              "level from the pinion's own healthy repeats, its spread from those repeats (`baseline`) or the "
              "rig's run-to-run scale pooled over the training pinions' repeats (`baseline-pooled`)): faulty "
              "pinions detected, false alarms on the pinions' healthy recordings, and the margin "
              "(statistic / threshold) min / median:", "",
              "| method | channel | false alarms | " + " | ".join(FAULTS) + " |",
              "|---|---|---|" + "---|" * len(FAULTS)]
        for bm in BASELINE_METHODS:
            for ch in CHANNELS:
                b = res["indicators"][ch][bm]
                L.append(f"| {bm} | {ch} | {b['false_alarms']}/{n} | " + " | ".join(
                    f"{b[f]['detected']}/{n} ({b[f]['margin_min']:.2g} / {b[f]['margin_median']:.2g})"
                    for f in FAULTS) + " |")
        rp = res.get("repeatability")
        if rp:
            L += ["", f"Repeatability (every pair of a pinion's healthy repeats, {rp['timed TE']['pairs']} pairs; "
                  "TSA difference, pinion orders 0-3 removed), median / 90th percentile / largest:", "",
                  "| channel | peak | RMS |", "|---|---|---|"]
            for ch in CHANNELS:
                r = rp[ch]
                L.append(f"| {ch} | {r['peak_median']:.3g} / {r['peak_p90']:.3g} / {r['peak_max']:.3g} {r['unit']} | "
                         f"{r['rms_median']:.3g} / {r['rms_p90']:.3g} / {r['rms_max']:.3g} {r['unit']} |")
        L += _clipping_lines(res.get("clipped"))
        L += ["", "Five-class accuracy on the test pinions (%):", "",
              "| channel | CNN | CNN on baseline residual | indicators, logistic |", "|---|---|---|---|"]
        for ch in CHANNELS:
            c = res["cnn"].get(ch, {})
            lg = res["indicators"][ch]["logistic"]["accuracy_per_pinion"]
            cells = [f"{c[m]['accuracy_mean']:.1f} ± {c[m]['accuracy_sd']:.1f}" if m in c else "—"
                     for m in ("cnn", "cnn-residual")]
            L.append(f"| {ch} | {cells[0]} | {cells[1]} | {np.mean(lg):.1f} ± {np.std(lg, ddof=1) if len(lg) > 1 else 0:.1f} |")
        L.append("")
    ref = _by_specimen_reference()
    paper6 = PAPER_RESULTS.get("table6", {})
    L += ["## Beside the paper's Tables 6/7 and the earlier by-specimen runs", "",
          "Five-class accuracy (%). Paper: Wang et al. 2025, Tables 6 (0 and 10 N·m) and 7 (0 N·m, 0.2 s "
          "windows), one pinion per class. `table6-by-specimen`: the CNN, three grade-7 pinions per class, "
          "tested on an unseen one (docs/results/table6-by-specimen). This run: the CNN on unseen pinions.", "",
          "| load | channel | paper (TE / vibration) | table6-by-specimen | this run, CNN | this run, best |",
          "|---|---|---|---|---|---|"]
    role = {"count TE": "te", "timed TE": "te", "housing": "vibration"}
    for res in doc["conditions"]:
        if res["grade"] != 7 or res["load_Nm"] not in (0.0, 10.0):
            continue
        key = "0 N·m" if res["load_Nm"] == 0.0 else "10 N·m"
        for ch in CHANNELS:
            seed = paper6.get(key, {}).get(role[ch])
            r = ref.get((key, ch))
            c = res["cnn"].get(ch, {})
            cands = [(c[m]["accuracy_mean"], m) for m in ("cnn", "cnn-residual") if m in c]
            cands.append((float(np.mean(res["indicators"][ch]["logistic"]["accuracy_per_pinion"])), "logistic"))
            best = max(cands)
            L.append(f"| {key} (+drag) | {ch} | {seed if seed is not None else '—'} | "
                     f"{f'{r[0]:.1f} ± {r[1]:.1f}' if r else '—'} | "
                     f"{c['cnn']['accuracy_mean']:.1f} ± {c['cnn']['accuracy_sd']:.1f} | {best[0]:.1f} ({best[1]}) |"
                     if "cnn" in c else f"| {key} | {ch} | {seed} | — | — | — |")
    lc = doc["learning_curve"]
    L += ["", f"## Learning curve ({lc['condition']}): five-class accuracy on the unseen test pinions against "
          "the training pinions per class (broken-tooth AUC in brackets)", "",
          "| channel | input | " + " | ".join(str(e["n_train"]) for e in lc["curve"]["timed TE"]["cnn"]) + " |",
          "|---|---|" + "---|" * len(lc["curve"]["timed TE"]["cnn"])]
    for ch in CHANNELS:
        for m in ("cnn", "cnn-residual"):
            L.append(f"| {ch} | {m} | " + " | ".join(
                f"{e['accuracy_mean']:.1f} ± {e['accuracy_sd']:.1f} ({e['broken_auc']:.2f})" for e in lc["curve"][ch][m]) + " |")
    L += ["", "Figures: `auc.png` (AUC per method x channel, one panel per fault and condition), "
          "`learning_curve.png`. Every number: `results.json`.", ""]
    (out / "report.md").write_text("\n".join(L))
    if figures:
        plot_auc(doc, out / "auc.png")
        plot_learning_curve(doc, out / "learning_curve.png")


def plot_auc(doc: dict, path: Path) -> None:
    """Heat-maps: AUC per method (rows) x channel (columns), a panel per condition (row) and fault."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = doc["conditions"]
    fig, axes = plt.subplots(len(conds), len(FAULTS), figsize=(3.0 * len(FAULTS) + 1.2, 2.3 * len(conds) + 0.6),
                             squeeze=False, constrained_layout=True)
    for r, res in enumerate(conds):
        for c, f in enumerate(FAULTS):
            A = np.array([[(_auc_of(res, m, ch, f) or {"auc": np.nan})["auc"] for ch in CHANNELS] for m in METHODS])
            ax = axes[r, c]
            im = ax.imshow(A, vmin=0.5, vmax=1.0, cmap="viridis", aspect="auto")
            for i in range(A.shape[0]):
                for j in range(A.shape[1]):
                    ax.text(j, i, f"{A[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            color="white" if A[i, j] < 0.8 else "black")
            ax.set_xticks(range(len(CHANNELS)), list(CHANNELS) if r == len(conds) - 1 else [], fontsize=7)
            ax.set_yticks(range(len(METHODS)), list(METHODS) if c == 0 else [], fontsize=7)
            if r == 0:
                ax.set_title(f, fontsize=9)
            if c == len(FAULTS) - 1:
                ax.yaxis.set_label_position("right")
                ax.set_ylabel(f"{res['condition']}\n{len(res['pinions']['test'])} test pinions", fontsize=7)
    fig.colorbar(im, ax=axes, shrink=0.6, label="AUC healthy vs fault (unseen pinions)")
    fig.suptitle("Which fault is detected on an unseen gear, by which method and channel", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_learning_curve(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lc = doc["learning_curve"]
    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    for ch in CHANNELS:
        for m, ls in (("cnn", "-"), ("cnn-residual", "--")):
            e = lc["curve"][ch][m]
            if e:
                ax.errorbar([x["n_train"] for x in e], [x["accuracy_mean"] for x in e],
                            yerr=[x["accuracy_sd"] for x in e], ls=ls, marker="o", capsize=3, label=f"{ch}, {m}")
    ax.axhline(100 / len(CLASSES), color="grey", lw=0.8, ls=":", label="chance")
    ax.set_xlabel("training pinions per class")
    ax.set_ylabel("accuracy on unseen pinions (%)")
    ax.set_title(f"Learning curve, {lc['condition']}", fontsize=10)
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
