"""`gear-classify monitor`: the field's condition monitoring of one gear, on any dataset (twin or imported).

The workflow of a monitoring engineer (docs/condition-monitoring.md, "Monitoring a gear"), on
recordings in the dataset format (`gear-cosim batch` or `gear-cosim import`):

1. `fit_baseline` (``monitor baseline``): the time-synchronous averages (`classifier.angle_domain`)
   of each channel and shaft over healthy repeats of one gear in one mounting at one operating point,
   their leave-one-out repeat statistics (`classifier.baseline.repeat_statistics`: the rig's own
   run-to-run scatter, measured on the user's repeats) and, optionally, the rig's scatter pooled over
   other gears (`classifier.baseline.pooled_log_scale`). At least `MIN_REPEATS` repeats: the
   leave-one-out statistics then number n - 1 >= 2, the least a Student-t prediction bound needs; with
   so few the bound is loose (its t factor is 7.0 at 1 % with 2 degrees of freedom, 4.5 with 3), which
   the pooled scale tightens.
2. `check` (``monitor check``): each new recording against the baseline, per channel and shaft: the
   detection statistic (the largest per-tooth peak-to-peak of the baseline residual), the threshold at
   the stated false-alarm rate, the margin (statistic / threshold; > 1 is an alarm), the tooth of the
   largest change (after the channel's lag), the clipped fraction of the channel when the recording's
   meta gives one.
3. `indicators` (``monitor indicators``): every condition indicator (`classifier.indicators`) of
   every recording, no baseline needed.
4. `trend` (``monitor trend``): a sequence of recordings of the gear in time order, the margin over
   time.

A baseline folder (`BASELINE_FILES`) holds ``tsas.npz`` (the repeats' TSAs, one array per channel and
shaft) and ``baseline.json`` (the facts of the recordings, the repeat statistics, the pooled scale,
and ``tsas_sha256``); both written atomically, the folder renamed into place when complete. The
threshold is recomputed at check time from the stored repeats (`BaselineDetector.fit`), so any false-
alarm rate can be asked of one baseline.

Numpy/scipy and matplotlib only (no torch).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import signal
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from cosim import dataset as cds
from cosim.outpaths import DATASET_FOLDER_HOLDS

from classifier import angle_domain as ad
from classifier import indicators as ind
from classifier.baseline import BaselineDetector, pooled_log_scale, repeat_statistics

FORMAT = "gearte-baseline"
FORMAT_VERSION = 1
BASELINE_JSON = "baseline.json"
TSAS_NPZ = "tsas.npz"
BASELINE_FILES = (TSAS_NPZ, BASELINE_JSON)
MIN_REPEATS = 3
"""Fewest healthy repeats a baseline is made of (leave-one-out: n - 1 >= 2 statistics for the bound)."""
CHANNELS = {"te_timed_rad": "timed TE", "te_count_rad": "count TE", "accel_m_per_s2": "housing"}
"""The channels monitored by default, where a recording has them, and their names."""
SCALES = ("own", "pooled")
DEFAULT_FALSE_ALARM_RATE = 0.01
FALSE_ALARM_RATE_RANGE = (1e-6, 0.5)
"""Accepted false-alarm rates [low, high): below 1e-6 the Student-t bound of a few repeats is no
threshold (its t factor exceeds 700 at 2 degrees of freedom; the threshold overflows)."""
MIN_PERIODS = 6
"""Fewest whole averaging periods (hunting periods of the shaft, 3 pinion revolutions on the rig pair)
a recording must hold for `monitor baseline` and `monitor check`: with fewer, the timed TE's non-periodic
low-frequency wander is not averaged out and leaves a ramp at the TSA's wrap that removing orders 0-3
does not take out (docs/condition-monitoring.md, "Monitoring a gear": a held-out healthy recording of
4 periods alarms at margin 5)."""
GEAR_FACTS = ("z1", "z2", "encoder_counts_per_rev")
"""Meta facts a baseline and a recording must share: the pair's tooth counts and the encoders."""
RATE_FACTS = {"fs_hz": None, "accel_fs_hz": "accel_m_per_s2"}
"""Sample rates a baseline and a recording must share (the accelerometer's only when it is monitored)."""
SPECIMEN_FACTS = ("pinion_specimen", "gear_specimen", "mounting")
"""Which physical gears and assembly (scenario parameters): a baseline holds for these only."""
OPERATING_FACTS = ("speed_rpm", "load_Nm")
"""The operating point (scenario parameters): a TSA changes with it."""
READ_CHANNELS = ("time_s", "accel_time_s", *ad.ENCODER_CHANNEL.values(), *CHANNELS)
"""The channels a monitor command reads from a recording (the rest of the file is left on disk)."""
ORDER_META = "recorded_utc"
"""Meta key of an imported recording's time-stamp (ISO 8601, from the import spec): `trend`'s order."""


class MonitorError(ValueError):
    """Bad input to a monitor command (one line naming the option and what is allowed)."""


# --------------------------------------------------------------------------- Ctrl-C
_INTERRUPTED = threading.Event()


def _checkpoint() -> None:
    """Raise KeyboardInterrupt when a SIGINT arrived under `interruptible` (checked between recordings,
    TSAs and figures, and before an output is renamed into place)."""
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


@contextlib.contextmanager
def interruptible():
    """Run a monitor command with SIGINT setting a flag instead of raising wherever Python happens to be
    (inside matplotlib or numpy a KeyboardInterrupt can surface as another error or be swallowed): the
    command stops at its next `_checkpoint`, removes its temporary output and raises KeyboardInterrupt.
    A no-op off the main thread (signals are the main thread's) and where SIGINT is ignored (a process
    started so, as a shell starts a background job or nohup does: Ctrl-C is not the user's way to stop it
    there, and the command leaves it ignored)."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield
        return
    _INTERRUPTED.clear()
    old = signal.signal(signal.SIGINT, lambda *_: _INTERRUPTED.set())
    try:
        yield
        _checkpoint()
    finally:
        signal.signal(signal.SIGINT, old)
        _INTERRUPTED.clear()


# --------------------------------------------------------------------------- reading recordings
@dataclass
class Recording:
    """A finished recording of a dataset: its manifest entry, meta and arrays (sha256 verified)."""

    id: str
    params: dict
    meta: dict
    arrays: dict
    sha256: str

    @property
    def label(self) -> str:
        return str(self.params.get("fault_class", "unknown"))

    def fact(self, key: str) -> Any:
        if key in SPECIMEN_FACTS or key in OPERATING_FACTS:
            return self.params.get(key)
        return self.meta.get(key)


def parse_select(items: Sequence[str] | None, option: str = "--select") -> dict[str, list]:
    """``KEY=V[,V...]`` texts -> {key: [values]} (numbers compare as floats)."""
    out: dict[str, list] = {}
    for text in items or ():
        if "=" not in text or not text.split("=", 1)[0].strip():
            raise MonitorError(f"{option} must be KEY=VALUE[,VALUE...] (a scenario parameter), got {text!r}")
        k, v = text.split("=", 1)
        vals = [x.strip() for x in v.split(",")]
        if not all(vals):
            raise MonitorError(f"{option} must be KEY=VALUE[,VALUE...] (a scenario parameter), got {text!r} (an "
                               f"empty value)")
        out.setdefault(k.strip(), []).extend(vals)
    return out


def _same(a, b) -> bool:
    try:
        return float(a) == float(b)
    except (TypeError, ValueError):
        return str(a) == str(b)


def _given_path(path, option: str) -> Path:
    """`path` as a Path, refused when empty (``Path('')`` is ``.``, a folder the user never named)."""
    from cosim.outpaths import refuse_empty_path

    refuse_empty_path(path, option, MonitorError)
    return Path(path)


def _dataset_dir(path, option: str) -> Path:
    d = _given_path(path, option)
    if not d.exists():
        raise MonitorError(f"{option} {str(d)!r}: no such folder")
    if not d.is_dir():
        raise MonitorError(f"{option} {str(d)!r} is not a folder (a dataset folder with a manifest.json)")
    if not (d / cds.MANIFEST_NAME).is_file():
        raise MonitorError(f"{option} {str(d)!r} is not a gearte dataset (no {cds.MANIFEST_NAME}; make one with "
                           f"gear-cosim batch or gear-cosim import)")
    return d


def read_recordings(path, option: str = "--data", select: dict[str, list] | None = None) -> list[Recording]:
    """The finished recordings of dataset `path` matching `select`, files verified; refusals name `option`."""
    d = _dataset_dir(path, option)
    try:
        manifest = cds.read_manifest(d)
    except cds.DatasetError as exc:
        raise MonitorError(f"{option}: {exc}") from None
    done = [e for e in manifest["scenarios"] if e.get("status") == "done"]
    if not done:
        raise MonitorError(f"{option} {str(d)!r} holds no finished recording")
    select = select or {}
    known = set().union(*(e["params"] for e in done))
    bad = [k for k in select if k not in known]
    if bad:
        raise MonitorError(f"--select {bad[0]!r} is not a scenario parameter of {option} {str(d)!r} (it has "
                           f"{', '.join(sorted(known))})")
    chosen = [e for e in done if all(any(_same(e["params"].get(k), v) for v in vs) for k, vs in select.items())]
    if not chosen:
        shown = " ".join(f"{k}={','.join(v)}" for k, v in select.items())
        raise MonitorError(f"--select {shown} matches no finished recording of {option} {str(d)!r}")
    out = []
    for e in chosen:
        try:
            have = cds.entry_channels(d, e)
            sc = cds.read_entry(d, e, [c for c in have if c in READ_CHANNELS])
        except cds.DatasetError as exc:
            raise MonitorError(f"{option}: {exc}") from None
        out.append(Recording(e["id"], dict(e["params"]), dict(sc.meta), dict(sc.arrays), e.get("sha256") or ""))
        _checkpoint()
    return out


def _facts(rec: Recording, channels: Iterable[str]) -> dict[str, Any]:
    f = {k: rec.fact(k) for k in (*GEAR_FACTS, *SPECIMEN_FACTS, *OPERATING_FACTS)}
    chans = list(channels)
    for k, needs in RATE_FACTS.items():
        if needs is None or needs in chans:
            f[k] = rec.meta.get(k)
    return f


def _differs(a, b) -> bool:
    if a is None or b is None:
        return a is not b
    try:
        return not math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=0.0)
    except (TypeError, ValueError):
        return a != b


def _check_same_gear(recs: list[Recording], channels: Sequence[str], option: str) -> dict[str, Any]:
    first = _facts(recs[0], channels)
    for r in recs[1:]:
        f = _facts(r, channels)
        for k, v in first.items():
            if _differs(f[k], v):
                raise MonitorError(f"{option}: recordings {recs[0].id} and {r.id} differ in {k} ({v} and {f[k]}): a "
                                   f"baseline is of one gear pair, mounting and operating point (choose with --select)")
    return first


def _channels(recs: list[Recording], wanted: Sequence[str] | None, option: str) -> list[str]:
    have = [c for c in CHANNELS if all(c in r.arrays for r in recs)] if wanted is None else list(wanted)
    if wanted is not None:
        for c in wanted:
            if c not in CHANNELS:
                raise MonitorError(f"--channels: {c!r} is not one of {', '.join(CHANNELS)}")
            missing = [r.id for r in recs if c not in r.arrays]
            if missing:
                raise MonitorError(f"--channels: recording {missing[0]} of {option} has no channel {c!r}")
    if not have:
        raise MonitorError(f"{option}: the recordings share none of the channels {', '.join(CHANNELS)}")
    for r in recs:
        for shaft, enc in ad.ENCODER_CHANNEL.items():
            if enc not in r.arrays:
                raise MonitorError(f"{option}: recording {r.id} has no {enc} (the {shaft} encoder the TSA needs)")
    return have


def _shafts(wanted: Sequence[str] | None) -> list[str]:
    if wanted is None:
        return list(ad.SHAFTS)
    for s in wanted:
        if s not in ad.SHAFTS:
            raise MonitorError(f"--shafts: {s!r} is not one of {', '.join(ad.SHAFTS)}")
    return list(dict.fromkeys(wanted))


def _tsa(rec: Recording, channel: str, shaft: str, samples_per_rev: int | None = None,
         revs_per_period: int | None = None, option: str = "--data", min_periods: int = MIN_PERIODS) -> ad.TSAResult:
    """The TSA of a recording's channel on a shaft; refused when it averages fewer than `min_periods`
    whole periods (the method's domain, `MIN_PERIODS`)."""
    _checkpoint()
    try:
        t = ad.shaft_tsa(rec.arrays, rec.meta, channel, shaft, samples_per_rev, revs_per_period)
    except ValueError as exc:
        raise MonitorError(f"{option}: recording {rec.id}, {channel} on the {shaft}: {exc}") from None
    if t.n_periods < min_periods:
        raise MonitorError(f"{option}: recording {rec.id} holds {t.n_periods} whole averaging periods of the {shaft} "
                           f"({t.revs_per_period} revolutions each, {channel}); monitoring needs at least "
                           f"{min_periods} (record longer)")
    return t


# --------------------------------------------------------------------------- output folders
def _inside(child: Path, parent: Path) -> bool:
    from cosim.outpaths import is_inside

    return is_inside(child, parent)


def check_out_dir(out, option: str, data_dirs: Iterable[tuple[str, Any]] = (), new: bool = True) -> Path:
    """An output folder: writable (`cosim.outpaths.check_output_dir`), neither inside nor holding a
    folder it reads, and with `new`, absent or empty (a result is never written over another)."""
    from cosim.outpaths import check_output_dir

    try:
        p = check_output_dir(out, option)
    except ValueError as exc:
        raise MonitorError(str(exc)) from None
    data_dirs = list(data_dirs)
    for opt, d in data_dirs:
        if d is None or not _inside(p, Path(d)):
            continue
        if (Path(d) / cds.MANIFEST_NAME).is_file():
            raise MonitorError(f"{option} {str(p)!r} must lie outside {opt} {str(d)!r} ({DATASET_FOLDER_HOLDS})")
        if (Path(d) / BASELINE_JSON).is_file():
            raise MonitorError(f"{option} {str(p)!r} must lie outside {opt} {str(d)!r} (a baseline folder holds only "
                               f"its {' and '.join(BASELINE_FILES)})")
    for opt, d in data_dirs:
        if d is not None and _inside(Path(d), p):
            raise MonitorError(f"{option} {str(p)!r} holds {opt} {str(d)!r}: give a folder outside it")
    if new and p.is_dir() and any(p.iterdir()):
        raise _not_empty(option, p)
    return p


def _not_empty(option: str, p: Path) -> MonitorError:
    from cosim.outpaths import not_empty_message

    return MonitorError(not_empty_message(option, p))


def _write_folder(out: Path, files: dict[str, bytes]) -> None:
    """Write `files` as the folder `out` (absent or empty), all at once (`cosim.dataset.write_new_folder`)."""
    cds.write_new_folder(out, files, "--out", before_rename=_checkpoint, error=MonitorError)


# --------------------------------------------------------------------------- baseline
@dataclass
class Baseline:
    """A fitted baseline (`fit_baseline`, `load_baseline`): the facts, and per channel and shaft the
    repeats' TSAs and their layout."""

    doc: dict
    repeats: dict[tuple[str, str], np.ndarray] = field(repr=False)

    @property
    def facts(self) -> dict:
        return self.doc["facts"]

    @property
    def channels(self) -> list[str]:
        return list(self.doc["channels"])

    @property
    def shafts(self) -> list[str]:
        return list(self.doc["shafts"])

    def layout(self, channel: str, shaft: str) -> dict:
        return self.doc["channels"][channel][shaft]

    def detector(self, channel: str, shaft: str, false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE,
                 scale: str = "own") -> BaselineDetector:
        """The `BaselineDetector` of a channel and shaft, fitted on the stored repeats; with
        ``scale="pooled"`` its threshold's spread is the pooled scale from other gears."""
        lay = self.layout(channel, shaft)
        det = BaselineDetector(false_alarm_rate, teeth=lay["teeth"], revs_per_period=lay["revs_per_period"]
                               ).fit(list(self.repeats[(channel, shaft)]))
        if scale == "pooled":
            pooled = lay.get("pooled")
            if not pooled:
                raise MonitorError("--scale pooled: the baseline has no pooled scale (make it with --pooled-from DATA)")
            det = det.with_pooled_scale((pooled["log_sd"], pooled["dof"]))
        return det


def _pooled(pool: list[Recording], facts: dict, channels: list[str], shafts: list[str],
            layout: dict, option: str) -> dict:
    """The pooled log scale per channel and shaft from other gears' healthy repeats (same pair, rates and
    operating point; the baseline's own gear and mounting left out); groups of >= MIN_REPEATS."""
    groups: dict[tuple, list[Recording]] = {}
    own = tuple(facts[k] for k in SPECIMEN_FACTS)
    for r in pool:
        if r.label != "healthy":
            continue
        f = _facts(r, channels)
        if any(_differs(f[k], facts[k]) for k in (*GEAR_FACTS, *OPERATING_FACTS, *RATE_FACTS) if k in facts):
            continue
        key = tuple(r.fact(k) for k in SPECIMEN_FACTS)
        if key == own:
            continue
        if all(c in r.arrays for c in channels):
            groups.setdefault(key, []).append(r)
    groups = {k: v for k, v in groups.items() if len(v) >= MIN_REPEATS}
    if not groups:
        raise MonitorError(f"{option} holds no other gear with >= {MIN_REPEATS} healthy recordings at the baseline's "
                           f"pair, rates and operating point ({', '.join(f'{k} {facts[k]}' for k in (*GEAR_FACTS, *OPERATING_FACTS))})")
    out: dict = {}
    for ch in channels:
        for sh in shafts:
            lay = layout[ch][sh]
            stats = [repeat_statistics([_tsa(r, ch, sh, lay["samples_per_rev"], lay["revs_per_period"], option).signal
                                        for r in g], lay["teeth"], lay["revs_per_period"]) for g in groups.values()]
            s, dof = pooled_log_scale(stats)
            out[(ch, sh)] = {"log_sd": s, "dof": dof, "gears": [dict(zip(SPECIMEN_FACTS, k)) for k in groups],
                             "recordings": sum(len(g) for g in groups.values())}
    return out


def fit_baseline(data, out=None, *, select: dict | None = None, channels: Sequence[str] | None = None,
                 shafts: Sequence[str] | None = None, pooled_from=None, pooled_select: dict | None = None,
                 log=None) -> Baseline:
    """`monitor baseline`: a baseline from the healthy repeats of one gear in dataset `data`; written to
    `out` (a new folder) when given. Everything is checked and computed before anything is written."""
    if out is not None:
        out = check_out_dir(out, "--out", (("--data", data), ("--pooled-from", pooled_from)), new=True)
    recs = read_recordings(data, "--data", select)
    not_healthy = [r for r in recs if r.label != "healthy"]
    if not_healthy:
        r = not_healthy[0]
        raise MonitorError(f"--data: recording {r.id} is labelled {r.label!r}; a baseline is made of healthy repeats "
                           f"({len(not_healthy)} of {len(recs)} are not: choose with --select fault_class=healthy)")
    if len(recs) < MIN_REPEATS:
        raise MonitorError(f"--data: {len(recs)} healthy recording{'s' if len(recs) != 1 else ''} of the gear; a "
                           f"baseline needs at least {MIN_REPEATS} repeats (its threshold comes from their scatter)")
    chans = _channels(recs, channels, "--data")
    shs = _shafts(shafts)
    facts = _check_same_gear(recs, chans, "--data")
    repeats: dict[tuple[str, str], np.ndarray] = {}
    layout: dict = {}
    for ch in chans:
        for sh in shs:
            tsas = [_tsa(r, ch, sh) for r in recs]
            t0 = tsas[0]
            det = BaselineDetector(DEFAULT_FALSE_ALARM_RATE, teeth=t0.teeth, revs_per_period=t0.revs_per_period
                                   ).fit([t.signal for t in tsas])
            repeats[(ch, sh)] = np.stack([t.signal for t in tsas])
            layout.setdefault(ch, {})[sh] = {
                "name": CHANNELS[ch], "unit": t0.unit, "teeth": t0.teeth, "samples_per_rev": t0.samples_per_rev,
                "revs_per_period": t0.revs_per_period, "n_periods": [t.n_periods for t in tsas],
                "repeat_statistics": [float(s) for s in det.statistics_], "tail": det.tail_,
                "threshold_own_at_1pct": float(det.threshold_), "pooled": None}
    if pooled_from is not None:
        pool = read_recordings(pooled_from, "--pooled-from", pooled_select)
        for (ch, sh), p in _pooled(pool, facts, chans, shs, layout, "--pooled-from").items():
            det = BaselineDetector(DEFAULT_FALSE_ALARM_RATE, teeth=layout[ch][sh]["teeth"],
                                   revs_per_period=layout[ch][sh]["revs_per_period"]).fit(list(repeats[(ch, sh)]))
            layout[ch][sh]["pooled"] = {**p, "threshold_pooled_at_1pct":
                                        float(det.with_pooled_scale((p["log_sd"], p["dof"])).threshold_)}
    npz = io.BytesIO()
    np.savez(npz, **{f"{ch}.{sh}": a for (ch, sh), a in repeats.items()})
    tsas_bytes = npz.getvalue()
    from classifier.persist import project_version

    doc = {"format": FORMAT, "format_version": FORMAT_VERSION, "project_version": project_version(),
           "created_utc": cds.utc_now(), "data": str(data), "select": {k: list(v) for k, v in (select or {}).items()},
           "pooled_from": None if pooled_from is None else str(pooled_from),
           "min_repeats": MIN_REPEATS, "n_repeats": len(recs),
           "repeats": [{"id": r.id, "sha256": r.sha256, "seed": r.params.get("seed")} for r in recs],
           "source": recs[0].meta.get("source"), "facts": facts, "channels": layout, "shafts": shs,
           "tsas_sha256": hashlib.sha256(tsas_bytes).hexdigest()}
    base = Baseline(doc, repeats)
    if out is not None:
        _write_folder(out, {TSAS_NPZ: tsas_bytes, BASELINE_JSON: (json.dumps(doc, indent=1) + "\n").encode()})
        if log:
            log(f"baseline of {len(recs)} repeats, {', '.join(chans)} x {', '.join(shs)} -> {out}")
    return base


def load_baseline(path, option: str = "--baseline") -> Baseline:
    """Read a baseline folder (its tsas.npz verified against baseline.json's ``tsas_sha256``)."""
    d = _given_path(path, option)
    jp, npath = d / BASELINE_JSON, d / TSAS_NPZ
    if not d.is_dir():
        raise MonitorError(f"{option} {str(d)!r}: no such folder (a baseline from gear-classify monitor baseline)")
    if not jp.is_file() or not npath.is_file():
        raise MonitorError(f"{option} {str(d)!r} is not a baseline folder (it must hold {BASELINE_JSON} and {TSAS_NPZ})")
    try:
        doc = json.loads(jp.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise MonitorError(f"{option}: {jp} is not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("format_version") != FORMAT_VERSION:
        raise MonitorError(f"{option}: {jp} is not a {FORMAT} v{FORMAT_VERSION} file")
    data = npath.read_bytes()
    if hashlib.sha256(data).hexdigest() != doc.get("tsas_sha256"):
        raise MonitorError(f"{option}: {npath} does not match the tsas_sha256 of {BASELINE_JSON} (it changed after "
                           f"the baseline was written)")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            repeats = {tuple(k.split(".", 1)): z[k] for k in z.files}
        for ch in doc["channels"]:
            for sh in doc["shafts"]:
                if (ch, sh) not in repeats:
                    raise KeyError(f"{ch}.{sh}")
    except (KeyError, ValueError, TypeError) as exc:
        raise MonitorError(f"{option}: {d} is not a complete baseline ({type(exc).__name__}: {exc})") from None
    return Baseline(doc, repeats)


# --------------------------------------------------------------------------- check
def check_matches(base: Baseline, rec: Recording, option: str = "--data") -> None:
    """One line naming the first fact in which a recording differs from its baseline."""
    for c in base.channels:
        if c not in rec.arrays:
            raise MonitorError(f"{option}: recording {rec.id} has no channel {c!r} of the baseline (the "
                               f"baseline's channels: {', '.join(base.channels)})")
    f = _facts(rec, base.channels)
    for k, v in base.facts.items():
        if _differs(f.get(k), v):
            what = ("another gear pair or encoder" if k in GEAR_FACTS else "another sample rate" if k in RATE_FACTS
                    else "another gear or mounting" if k in SPECIMEN_FACTS else "another operating point")
            raise MonitorError(f"{option}: recording {rec.id} has {k} {f.get(k)}, the baseline {v} ({what}: a "
                               f"baseline holds for its own gear, mounting and operating point only; choose the "
                               f"recordings with --select)")


def _check_rate(value) -> float:
    try:
        a = float(value)
    except (TypeError, ValueError):
        a = float("nan")
    lo, hi = FALSE_ALARM_RATE_RANGE
    if not lo <= a < hi:
        raise MonitorError(f"--false-alarm-rate must be a probability in [{lo:g}, {hi:g}), got {value!r}")
    return a


def _lags(lag_s: dict[str, float] | None, channels: Sequence[str]) -> dict[str, float]:
    out = {c: 0.0 for c in channels}
    for c, v in (lag_s or {}).items():
        if c not in channels:
            raise MonitorError(f"--lag-s: {c!r} is not a channel of the baseline ({', '.join(channels)})")
        try:
            x = float(v)
        except (TypeError, ValueError):
            x = float("nan")
        if not (math.isfinite(x) and 0.0 <= x < 1.0):
            raise MonitorError(f"--lag-s {c}: the lag must be a time in [0, 1) s, got {v!r}")
        out[c] = x
    return out


def per_tooth(residual: np.ndarray, teeth: int, revs_per_period: int) -> np.ndarray:
    """The residual's peak-to-peak in each tooth pitch, largest over the period's revolutions (teeth,)."""
    pp = ind.per_tooth_peak_to_peak(residual, teeth, revs_per_period)
    return pp.reshape(int(revs_per_period), int(teeth)).max(axis=0)


def lag_pitches(lag_s: float, speed_rpm: float, teeth: int, shaft: str, z1: int, z2: int) -> float:
    """A transfer-path delay (s) as tooth pitches of a shaft at the pinion's speed (rpm)."""
    rev_hz = speed_rpm / 60.0 * (1.0 if shaft == "pinion" else z1 / z2)
    return lag_s * rev_hz * teeth


def lag_corrected_teeth(teeth: int, lag: float) -> np.ndarray:
    """The tooth each tooth pitch of a channel's TSA belongs to, moved back by its lag (pitches): (teeth,)."""
    return (np.floor(np.arange(teeth) - lag + 0.5).astype(int)) % int(teeth)


def check(base: Baseline, recs: list[Recording], false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE,
          scale: str | None = None, lag_s: dict[str, float] | None = None, option: str = "--data") -> dict:
    """Each recording against the baseline, per channel and shaft; returns the check document
    (``rows``: one per recording, channel and shaft; ``plots``: the arrays the figures show)."""
    far = _check_rate(false_alarm_rate)
    has_pooled = all(base.layout(c, s).get("pooled") for c in base.channels for s in base.shafts)
    if scale is None:
        scale = "pooled" if has_pooled else "own"
    if scale not in SCALES:
        raise MonitorError(f"--scale must be one of {', '.join(SCALES)}, got {scale!r}")
    if scale == "pooled" and not has_pooled:
        raise MonitorError("--scale pooled: the baseline has no pooled scale (make it with --pooled-from DATA)")
    lags = _lags(lag_s, base.channels)
    for r in recs:
        check_matches(base, r, option)
    dets = {(c, s): base.detector(c, s, far, scale) for c in base.channels for s in base.shafts}
    for (c, s), det in dets.items():
        if not (math.isfinite(det.threshold_) and det.threshold_ > 0):
            raise MonitorError(f"--false-alarm-rate {far:g}: the {scale} threshold of {c} on the {s} is not finite "
                               f"({det.threshold_:g}; the bound of {len(base.doc['repeats'])} repeats): ask a larger rate")
    repeat_ids = {(x["id"], x["sha256"]) for x in base.doc["repeats"]}
    rows, plots = [], {}
    z1, z2 = int(base.facts["z1"]), int(base.facts["z2"])
    for r in recs:
        clipped = cds.clipped_fractions(r.meta) or {}
        for c in base.channels:
            for s in base.shafts:
                lay, det = base.layout(c, s), dets[(c, s)]
                t = _tsa(r, c, s, lay["samples_per_rev"], lay["revs_per_period"], option)
                res = det.residual(t.signal)
                pt = per_tooth(res, lay["teeth"], lay["revs_per_period"])
                stat = float(det.score(t.signal))          # the baseline method's statistic (the bars' largest)
                lag = lag_pitches(lags[c], float(r.params["speed_rpm"]), lay["teeth"], s, z1, z2)
                tooth = int(lag_corrected_teeth(lay["teeth"], lag)[int(np.argmax(pt))])
                cf = clipped.get(c)
                rows.append({"recording": r.id, "label": r.label, "seed": r.params.get("seed"),
                             "in_baseline": (r.id, r.sha256) in repeat_ids, "channel": c, "name": CHANNELS[c],
                             "shaft": s, "unit": lay["unit"], "statistic": stat, "threshold": float(det.threshold_),
                             "margin": stat / float(det.threshold_), "alarm": bool(stat > det.threshold_),
                             "faulty_tooth": tooth, "lag_s": lags[c], "lag_pitches": lag,
                             "clipped_fraction": None if cf is None else float(cf), "n_periods": t.n_periods})
                plots[(r.id, c, s)] = (res, pt, float(det.threshold_), tooth, lay["unit"])
    doc = {"baseline": base.doc.get("data"), "baseline_repeats": len(base.doc["repeats"]), "false_alarm_rate": far,
           "scale": scale, "facts": base.facts, "lag_s": lags,
           "statistic": "largest per-tooth peak-to-peak of the baseline residual (TSA minus the repeats' mean, "
                        "shaft orders 0-3 removed); alarm when it exceeds the threshold (margin > 1)",
           "rows": rows}
    return {"doc": doc, "plots": plots}


CSV_FIELDS = ("recording", "label", "seed", "in_baseline", "channel", "shaft", "statistic", "threshold", "unit",
              "margin", "alarm", "faulty_tooth", "lag_s", "clipped_fraction", "n_periods")
CHECK_ROW_FIELDS = (*CSV_FIELDS, "name", "lag_pitches")
"""The keys of a `check` row (one per recording, channel and shaft; check.json and trend.json hold them all)."""


def _csv_bytes(rows: list[dict], fields: Sequence[str]) -> bytes:
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(fields), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else f"{r[k]:.6g}" if isinstance(r.get(k), float) else r.get(k))
                    for k in fields})
    return buf.getvalue().encode()


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-._" else "_" for ch in name)


def check_figure(result: dict, recording: str) -> bytes:
    """PNG of one recording: per channel and shaft, the baseline residual with the threshold band
    (a tooth pitch whose peak-to-peak exceeds the band's height alarms) and the per-tooth bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in result["doc"]["rows"] if r["recording"] == recording]
    height = 1.9 * len(rows) + 0.9
    fig, axes = plt.subplots(len(rows), 2, figsize=(12.5, height), squeeze=False,
                             gridspec_kw={"width_ratios": [1.6, 1.0]})
    fig.subplots_adjust(left=0.07, right=0.99, top=1 - 0.75 / height, bottom=0.45 / height, hspace=0.6,
                        wspace=0.12)
    for i, row in enumerate(rows):
        res, pt, thr, tooth, unit = result["plots"][(recording, row["channel"], row["shaft"])]
        teeth = pt.size
        scale, u = (1e6, "µrad") if unit == "rad" else (1.0, unit)
        ax = axes[i, 0]
        period_pitches = teeth * _revs_of(res.size, row, result)
        xs = np.arange(res.size) * period_pitches / res.size
        colour = "tab:red" if row["alarm"] else "tab:green"
        ax.axhspan(-thr / 2 * scale, thr / 2 * scale, color="0.85", lw=0, label="± threshold / 2 about the median")
        ax.plot(xs, (res - np.median(res)) * scale, color=colour, lw=0.7)
        ax.set_xlim(0, period_pitches)
        ax.set_ylabel(f"{row['name']}\n{row['shaft']} [{u}]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_title(f"residual TSA ({_revs_of(res.size, row, result)} rev of the {row['shaft']}), "
                     f"margin {row['margin']:.2f}: {'ALARM' if row['alarm'] else 'no alarm'}", fontsize=8,
                     color=colour, loc="left")
        ax2 = axes[i, 1]
        lw = 300.0 / teeth                   # bars as one line collection (a patch per tooth draws slowly)
        at = lag_corrected_teeth(teeth, row["lag_pitches"])
        ax2.vlines(at, 0, pt * scale, color="0.55", lw=lw)
        ax2.vlines([tooth], 0, [pt[at == tooth][0] * scale], color="tab:red" if row["alarm"] else "0.3", lw=lw)
        ax2.set_ylim(0, 1.08 * max(float(pt.max()), thr) * scale)
        ax2.axhline(thr * scale, color="k", lw=0.9, ls="--", label="threshold")
        ax2.set_xlim(-0.7, teeth - 0.3)
        ax2.tick_params(labelsize=7)
        ax2.set_title(f"per-tooth peak-to-peak; largest change: {row['shaft']} tooth {tooth}"
                      + (f" (lag {row['lag_pitches']:.2g} pitches)" if row["lag_s"] else ""), fontsize=8, loc="left")
        if i == len(rows) - 1:
            ax.set_xlabel("tooth pitches from the TSA origin", fontsize=8)
            ax2.set_xlabel("tooth" + (" (moved back by the lag)" if any(r["lag_s"] for r in rows) else ""),
                           fontsize=8)
        if i == 0:
            ax.legend(fontsize=7, loc="upper right")
            ax2.legend(fontsize=7, loc="upper right")
    label = rows[0]["label"] if rows else ""
    fig.suptitle(f"{recording} ({label}) against its baseline: false-alarm rate "
                 f"{result['doc']['false_alarm_rate']:.2g}, {result['doc']['scale']} scale", fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def _revs_of(n: int, row: dict, result: dict) -> int:
    """Revolutions of the shaft a residual of n samples spans (from the baseline layout)."""
    return int(result["layout"][(row["channel"], row["shaft"])]["revs_per_period"])


def check_files(result: dict, base: Baseline) -> dict[str, bytes]:
    """check.json, check.csv and one PNG per recording (`check_figure`)."""
    result["layout"] = {(c, s): base.layout(c, s) for c in base.channels for s in base.shafts}
    files = {"check.json": (json.dumps(result["doc"], indent=1) + "\n").encode(),
             "check.csv": _csv_bytes(result["doc"]["rows"], CSV_FIELDS)}
    for rid in dict.fromkeys(r["recording"] for r in result["doc"]["rows"]):
        _checkpoint()
        files[f"check-{_safe(rid)}.png"] = check_figure(result, rid)
    return files


def run_check(baseline, data, out, *, select: dict | None = None, false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE,
              scale: str | None = None, lag_s: dict | None = None, log=None) -> dict:
    """`monitor check`: everything checked and computed, then DIR/check.json, check.csv, check-<id>.png."""
    _check_rate(false_alarm_rate)
    out = check_out_dir(out, "--out", (("--data", data), ("--baseline", baseline)))
    base = load_baseline(baseline)
    recs = read_recordings(data, "--data", select)
    result = check(base, recs, false_alarm_rate, scale, lag_s)
    _write_folder(out, check_files(result, base))
    if log:
        for row in result["doc"]["rows"]:
            log(f"{row['recording']} {row['name']:>8} {row['shaft']:>6}: margin {row['margin']:7.3g} "
                f"{'ALARM, tooth ' + str(row['faulty_tooth']) if row['alarm'] else 'ok'}")
        log(f"-> {out}/check.json, check.csv, check-*.png")
    return result["doc"]


# --------------------------------------------------------------------------- indicators
INDICATOR_FIELDS = ("recording", "label", "seed", "pinion_specimen", "mounting", "channel", "shaft", "unit",
                    *ind.INDICATOR_NAMES, "tooth_peak_ratio", "faulty_tooth", "n_periods", "clipped_fraction")


def indicators_rows(recs: list[Recording], channels: Sequence[str] | None = None,
                    shafts: Sequence[str] | None = None, option: str = "--data") -> list[dict]:
    """Every indicator of `classifier.indicators` per recording, channel and shaft (no baseline)."""
    rows = []
    shs = _shafts(shafts)
    for r in recs:
        chans = [c for c in CHANNELS if c in r.arrays] if channels is None else _channels([r], channels, option)
        clipped = cds.clipped_fractions(r.meta) or {}
        for c in chans:
            for s in shs:
                t = _tsa(r, c, s, option=option, min_periods=1)
                try:
                    vals = ind.condition_indicators(t.signal, t.teeth, t.revs_per_period)
                    resid = ind.residual_signal(t.signal, t.teeth, t.revs_per_period)
                    ratio = ind.tooth_peak_ratio(resid, t.teeth, t.revs_per_period)
                    tooth = ind.faulty_tooth(t.signal, t.teeth, t.revs_per_period)
                except ValueError as exc:
                    raise MonitorError(f"{option}: recording {r.id}, {c} on the {s}: {exc}") from None
                cf = clipped.get(c)
                rows.append({"recording": r.id, "label": r.label, "seed": r.params.get("seed"),
                             "pinion_specimen": r.params.get("pinion_specimen"), "mounting": r.params.get("mounting"),
                             "channel": c, "shaft": s, "unit": t.unit, **vals, "tooth_peak_ratio": ratio,
                             "faulty_tooth": tooth, "n_periods": t.n_periods,
                             "clipped_fraction": None if cf is None else float(cf)})
    return rows


def run_indicators(data, out=None, *, select: dict | None = None, channels=None, shafts=None) -> bytes:
    """`monitor indicators`: the CSV (written atomically to `out` when given); returns its bytes."""
    if out is not None:
        from cosim.outpaths import check_output_file, refuse_output_inside

        try:
            check_output_file(out, "--out")
            refuse_output_inside(out, "--out", [("--data", data, DATASET_FOLDER_HOLDS)])
        except ValueError as exc:
            raise MonitorError(str(exc)) from None
    recs = read_recordings(data, "--data", select)
    body = _csv_bytes(indicators_rows(recs, channels, shafts), INDICATOR_FIELDS)
    if out is not None:
        _checkpoint()
        cds.atomic_write_bytes(out, body)
    return body


# --------------------------------------------------------------------------- trend
def _order_value(r: Recording, key: str):
    if key in r.params:
        return r.params[key]
    if key in r.meta:
        return r.meta[key]
    return None


#: names ``--order`` may not take: a trend row's own fields, which its order value would overwrite (the
#: row's position ``order``, and what `check` computes); ``seed`` is the recording's own parameter, the
#: value ``--order seed`` writes there anyway
ORDER_RESERVED = tuple(f for f in ("order", *CHECK_ROW_FIELDS) if f != "seed")


def check_order_key(order: str | None) -> None:
    """Refuse an ``--order`` KEY that names nothing (empty) or a column of trend.csv itself (`ORDER_RESERVED`)."""
    if order is None:
        return
    if not order.strip():
        raise MonitorError(f"--order must name a scenario parameter or meta key (e.g. seed), got {order!r}")
    if order in ORDER_RESERVED:
        raise MonitorError(f"--order must not be a column the trend writes itself ({', '.join(ORDER_RESERVED)}): "
                           f"its values would overwrite that column; got {order!r}")


def order_recordings(recs: list[Recording], order: str | None) -> tuple[str, list[Recording]]:
    """The recordings in time order: by ``--order KEY`` (a scenario parameter or meta key: a number or
    text, never NaN), else by the meta time-stamp `ORDER_META` that an import records; refused when
    neither gives an order."""
    check_order_key(order)
    key = order
    if key is None:
        if all(r.meta.get(ORDER_META) for r in recs):
            key = ORDER_META
        else:
            raise MonitorError(f"--order is needed: the recordings carry no {ORDER_META} time-stamp (give --order KEY, "
                               f"a scenario parameter such as seed, or import with recorded_utc)")
    vals = [_order_value(r, key) for r in recs]
    missing = [r.id for r, v in zip(recs, vals) if v is None]
    if missing:
        raise MonitorError(f"--order {key}: recording {missing[0]} has no {key!r} (a scenario parameter or meta key)")
    for r, v in zip(recs, vals):
        if isinstance(v, (dict, list)) or (isinstance(v, float) and math.isnan(v)):
            shown = f"a {type(v).__name__}" if isinstance(v, (dict, list)) else repr(v)
            raise MonitorError(f"--order {key}: recording {r.id} has {key} = {shown}; the order must be a number "
                               f"(not NaN) or a text")
    try:
        idx = sorted(range(len(recs)), key=lambda i: (float(vals[i]) if key != ORDER_META else str(vals[i])))
    except (TypeError, ValueError):
        idx = sorted(range(len(recs)), key=lambda i: str(vals[i]))
    ordered = [vals[i] for i in idx]
    dup = next((v for a, v in zip(ordered, ordered[1:]) if a == v), None)
    if dup is not None:
        raise MonitorError(f"--order {key}: two recordings share {key} = {dup} (the order must be strict)")
    return key, [recs[i] for i in idx]


def run_trend(baseline, data, out, *, select: dict | None = None, order: str | None = None,
              false_alarm_rate: float = DEFAULT_FALSE_ALARM_RATE, scale: str | None = None, log=None) -> dict:
    """`monitor trend`: the margin of each recording over time: DIR/trend.csv, trend.json, trend.png."""
    _check_rate(false_alarm_rate)
    check_order_key(order)
    out = check_out_dir(out, "--out", (("--data", data), ("--baseline", baseline)))
    base = load_baseline(baseline)
    recs = read_recordings(data, "--data", select)
    key, recs = order_recordings(recs, order)
    result = check(base, recs, false_alarm_rate, scale)
    rows = result["doc"]["rows"]
    pos = {r.id: i for i, r in enumerate(recs)}
    for row in rows:
        row["order"] = pos[row["recording"]]
        row[key] = _order_value(recs[row["order"]], key)
    rows.sort(key=lambda x: (x["order"], x["channel"], x["shaft"]))
    doc = {**result["doc"], "order_key": key}
    _checkpoint()
    files = {"trend.json": (json.dumps(doc, indent=1, default=str) + "\n").encode(),
             "trend.csv": _csv_bytes(rows, ("order", key, *(f for f in CSV_FIELDS if f != key))),
             "trend.png": trend_figure(doc, recs, key)}
    _write_folder(out, files)
    if log:
        log(f"{len(recs)} recordings in {key} order -> {out}/trend.csv, trend.json, trend.png")
    return doc


def trend_figure(doc: dict, recs: list[Recording], key: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = doc["rows"]
    fig, ax = plt.subplots(figsize=(10.0, 4.2), constrained_layout=True)
    series = dict.fromkeys((r["channel"], r["shaft"]) for r in rows)
    for c, s in series:
        pts = [r for r in rows if r["channel"] == c and r["shaft"] == s]
        line, = ax.plot([r["order"] for r in pts], [r["margin"] for r in pts], marker="o", ms=5, lw=1,
                        ls="-" if s == "pinion" else "--", label=f"{CHANNELS[c]}, {s}")
        rep = [r for r in pts if r["in_baseline"]]
        if rep:        # a repeat of the baseline itself: checked against a mean that holds it (biased low)
            ax.plot([r["order"] for r in rep], [r["margin"] for r in rep], ls="none", marker="o", ms=5,
                    color=line.get_color(), mfc="white", mec=line.get_color())
    ax.axhline(1.0, color="k", lw=1.2, ls=":", label=f"alarm (false-alarm rate {doc['false_alarm_rate']:.2g})")
    if any(r["in_baseline"] for r in rows):
        ax.plot([], [], ls="none", marker="o", mfc="white", mec="0.3", label="a repeat of the baseline")
    ax.set_yscale("log")
    from matplotlib.ticker import FuncFormatter

    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(
        lambda v, _: f"{v:g}" if v > 0 and round(v / 10 ** math.floor(math.log10(v))) in (2, 5) else ""))
    ax.set_xticks(range(len(recs)), [str(_order_value(r, key)) for r in recs], rotation=30, fontsize=7, ha="right")
    ax.set_xlabel(key)
    ax.set_ylabel("margin (statistic / threshold)")
    ax.set_title(f"Trend against the baseline ({doc['scale']} scale)", fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


__all__ = ["MIN_REPEATS", "CHANNELS", "MonitorError", "Recording", "Baseline", "read_recordings", "fit_baseline",
           "load_baseline", "check", "check_matches", "run_check", "indicators_rows", "run_indicators",
           "ORDER_RESERVED", "check_order_key", "order_recordings", "run_trend", "parse_select", "interruptible",
           "MIN_PERIODS", "FALSE_ALARM_RATE_RANGE"]
