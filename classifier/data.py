"""Data: read a gearte dataset directory, choose a signal, add noise, cut windows, normalise.

The dataset format is docs/dataset.md (schema version 1): `manifest.json` plus one `.npz` per
scenario, read (no pickles) with `cosim.dataset`, the numpy-only reader shared with the batch. Only scenarios with status "done" are used.

Pipeline (each step a function you can call on its own):

    ds = load_dataset("DATASET")                         # manifest + schema check
    recs = load_recordings(ds, "te-bandpass")            # one 1-D signal per scenario, channels checked
    recs = add_noise_to(recs, snr_db=10, seed=0)         # Gaussian noise per recording (cosim.sensors)
    index = plan_windows(infos(recs), 2000, 100, 500, split="blocked")   # classifier.splits
    X, y = cut_windows(recs, index)                      # float32 (n, window), int64 (n,)
    norm = Normaliser.fit(X[index.part == 0])            # training-split statistics only

`prepare(...)` does all of it and returns a `Prepared` bundle.

Noise is added to each whole recording before windowing (one noise realisation per recording, from a
seed derived from `seed` and the scenario id), at the SNR of that recording; the signal power is that
of the zero-mean signal unless `noise_reference="raw"` (physics.md §6).

Normalisation is one scalar mean and standard deviation, computed over every sample of the training
windows and applied to all windows (the model's config stores them).
"""

from __future__ import annotations

import hashlib
import logging
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from cosim import dataset as cds  # numpy-only dataset I/O (architecture.md)

from classifier.paper import order_classes
from classifier.signals import Signal, extract, get_signal, resolve_channels
from classifier.signals import add_noise as _add_noise
from classifier.splits import (Holdout, RecordingInfo, WindowIndex, fit_windows_per_class, plan_all,
                               plan_windows)

log = logging.getLogger(__name__)

SCHEMA_VERSION = cds.SCHEMA_VERSION


# --------------------------------------------------------------------------- dataset directory
@dataclass(frozen=True)
class Scenario:
    """One finished scenario of a dataset (manifest entry)."""

    id: str
    params: dict
    path: Path
    sha256: str
    label_key: str = "fault_class"

    def channels(self) -> list[str]:
        """Channel names in the file, after checking its sha256 against the manifest."""
        return cds.file_channels(self.path, self.sha256)

    def meta(self) -> dict:
        """The file's meta object, after checking its sha256 and its content against the manifest."""
        meta = cds.file_meta(self.path, self.sha256)
        cds.check_entry_meta(self.path, meta, self.id, self.params)
        return meta

    @property
    def label(self) -> str:
        """The class label: the fault word (docs/dataset.md `fault_class`) by default; with another
        `label_key` (e.g. ``pinion_specimen``, the specimen control) ``"<key>=<value>"``."""
        if self.label_key == "fault_class":
            return str(self.params.get("fault_class") or str(self.params.get("fault", "")).split(":")[0]
                       .split("@")[0])
        if self.label_key not in self.params:
            raise ValueError(f"label_key must be a scenario parameter ({', '.join(sorted(self.params))}), "
                             f"got {self.label_key!r} (scenario {self.id})")
        return f"{self.label_key}={self.params[self.label_key]}"


@dataclass(frozen=True)
class Dataset:
    """A dataset directory: its manifest and its finished scenarios."""

    root: Path
    manifest: dict
    scenarios: tuple[Scenario, ...]

    @property
    def classes(self) -> list[str]:
        return order_classes({s.label for s in self.scenarios})

    def checksum(self) -> str:
        """sha256 over the (id, file sha256) of the scenarios in this (possibly filtered) dataset."""
        h = hashlib.sha256()
        for s in sorted(self.scenarios, key=lambda s: s.id):
            h.update(f"{s.id}:{s.sha256}\n".encode())
        return h.hexdigest()

    def select(self, classes: Sequence[str] | None = None, **params) -> "Dataset":
        """Scenarios whose label is in `classes` and whose params equal the given values.

        A value may be a list/tuple/set (any of). Numbers compare as floats.
        """
        def ok(s: Scenario) -> bool:
            if classes is not None and s.label not in classes:
                return False
            for k, want in params.items():
                have = s.params.get(k)
                wants = want if isinstance(want, (list, tuple, set)) else [want]
                if not any(_same(have, w) for w in wants):
                    return False
            return True

        return replace(self, scenarios=tuple(s for s in self.scenarios if ok(s)))

    def with_label(self, label_key: str = "fault_class") -> "Dataset":
        """The same scenarios, labelled by `label_key` (see `Scenario.label`)."""
        return replace(self, scenarios=tuple(replace(s, label_key=label_key) for s in self.scenarios))


def _same(a, b) -> bool:
    try:
        return float(a) == float(b)
    except (TypeError, ValueError):
        return a == b


def load_dataset(path: str | Path) -> Dataset:
    """Read `path/manifest.json` (schema and version checked by `cosim.dataset.read_manifest`);
    keep the scenarios with status "done". Each file's embedded meta is compared with its entry
    (`cosim.dataset.check_entry_meta`: a swapped file is refused here, its sha256 when it is read)."""
    root = Path(path)
    if not (root / "manifest.json").is_file():
        raise ValueError(f"data must be a gearte dataset directory with a manifest.json, got {str(path)!r}")
    manifest = cds.read_manifest(root)
    scenarios = []
    for entry in manifest.get("scenarios", []):
        if entry.get("status") != "done":
            continue
        path = cds.entry_path(root, entry)
        cds.check_entry_meta(path, cds.read_meta(path), str(entry["id"]), entry["params"])
        scenarios.append(Scenario(id=str(entry["id"]), params=dict(entry.get("params", {})),
                                  path=path, sha256=str(entry.get("sha256") or "")))
    if not scenarios:
        raise ValueError(f"dataset {root} has no finished scenario (status 'done')")
    return Dataset(root=root, manifest=manifest, scenarios=tuple(scenarios))


def read_scenario(scenario: Scenario, signal: Signal | None = None) -> tuple[dict, dict]:
    """(arrays, meta) of one scenario file: the channels `signal` needs (all if None), checked."""
    names = scenario.channels()  # verified against the manifest's sha256 (cosim.dataset.verify_file)
    if signal is not None:
        names = resolve_channels(signal, names, where=f"scenario {scenario.id}")
    sc = cds.read_scenario(scenario.path, names, sha256=scenario.sha256)
    cds.check_entry_meta(scenario.path, sc.meta, scenario.id, scenario.params)
    meta = dict(sc.meta)
    for key, default in (("fs_hz", 1.0 / float(scenario.params.get("step_s", 1e-4))),
                         ("accel_fs_hz", 10240.0)):
        meta.setdefault(key, default)
    return sc.arrays, meta


# --------------------------------------------------------------------------- recordings
@dataclass(frozen=True)
class Recording:
    """One scenario's signal: samples, rate (Hz or samples/rev), class label, scenario parameters."""

    x: np.ndarray
    rate: float
    label: str
    scenario_id: str
    params: dict = field(default_factory=dict)


def load_recordings(dataset: Dataset, signal: str | Signal, samples_per_rev: int | None = None
                    ) -> list[Recording]:
    """The named signal of every scenario of `dataset` (clear error for a missing channel)."""
    sig = get_signal(signal) if isinstance(signal, str) else signal
    out = []
    for s in dataset.scenarios:
        arrays, meta = read_scenario(s, sig)
        x, rate = extract(sig, arrays, meta, samples_per_rev=samples_per_rev, where=f"scenario {s.id}")
        out.append(Recording(x=x, rate=rate, label=s.label, scenario_id=s.id, params=s.params))
    return out


def _noise_seed(seed: int, scenario_id: str) -> list[int]:
    return [int(seed), zlib.crc32(scenario_id.encode())]


def add_noise_to(recordings: Sequence[Recording], snr_db: float | None, seed: int = 0,
                 reference: str = "zero-mean") -> list[Recording]:
    """Each recording plus Gaussian white noise at `snr_db` (None: unchanged); seeded per scenario."""
    if snr_db is None:
        return list(recordings)
    out = []
    for r in recordings:
        rng = np.random.default_rng(_noise_seed(seed, r.scenario_id))
        out.append(replace(r, x=_add_noise(r.x, float(snr_db), rng, reference=reference)))
    return out


def infos(recordings: Sequence[Recording], classes: Sequence[str]) -> list[RecordingInfo]:
    index = {c: i for i, c in enumerate(classes)}
    return [RecordingInfo(label=index.get(r.label, -1), n_samples=int(r.x.size),
                          scenario_id=r.scenario_id, params=r.params, label_name=r.label) for r in recordings]


def cut_windows(recordings: Sequence[Recording], index: WindowIndex, classes: Sequence[str]
                ) -> tuple[np.ndarray, np.ndarray]:
    """X (n, window) float32 and y (n,) int64 (-1 for a class not in `classes`)."""
    lookup = {c: i for i, c in enumerate(classes)}
    w = index.window
    X = np.empty((len(index), w), dtype=np.float32)
    for k, (r, s) in enumerate(zip(index.recording, index.start)):
        X[k] = recordings[r].x[s:s + w]
    y = np.array([lookup.get(recordings[r].label, -1) for r in index.recording], dtype=np.int64)
    return X, y


# --------------------------------------------------------------------------- normalisation
@dataclass(frozen=True)
class Normaliser:
    """(x - mean) / std with scalar statistics fitted on the training windows only."""

    mean: float
    std: float

    @classmethod
    def fit(cls, X_train: np.ndarray) -> "Normaliser":
        if X_train.size == 0:
            raise ValueError("cannot fit the normalisation on an empty training split")
        x = X_train.astype(np.float64)
        std = float(x.std())
        return cls(mean=float(x.mean()), std=std if std > 0 else 1.0)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return ((X.astype(np.float64) - self.mean) / self.std).astype(np.float32)

    def to_dict(self) -> dict:
        return {"kind": "scalar-standardise", "mean": self.mean, "std": self.std}

    @classmethod
    def from_dict(cls, d: dict) -> "Normaliser":
        return cls(mean=float(d["mean"]), std=float(d["std"]))


# --------------------------------------------------------------------------- all of it
@dataclass(frozen=True)
class DataConfig:
    """Everything that decides which windows a model sees (stored in the model's config.json)."""

    signal: str = "te"
    window: int = 2000
    step: int = 100
    windows_per_class: int | None = 500
    #: windows_per_class is an upper bound: `prepare` takes the largest number that fits the split
    #: (`classifier.splits.fit_windows_per_class`) and records it here (False) in the prepared config
    fit_windows: bool = False
    split: str = "blocked"
    snr_db: float | None = None
    noise_reference: str = "zero-mean"
    samples_per_rev: int | None = None
    classes: tuple[str, ...] | None = None     # None: every class in the dataset
    select: dict = field(default_factory=dict)  # scenario parameter filters, e.g. {"load_Nm": 0}
    holdout: Holdout = field(default_factory=Holdout)
    seed: int = 0                               # split shuffling (paper), test pinion (by-specimen), noise
    test_pinions: int = 1                       # by-specimen: test pinions per class (models saved before it: 1)
    label_key: str = "fault_class"              # what a class is: the fault, or e.g. pinion_specimen
    #: the signal's sample rate (Hz, or samples per revolution in the angle domain) of the recordings
    #: the windows were cut from: filled by `prepare`, checked against every later dataset (a window of
    #: N samples at another rate is another time span); None = not known (models saved before it)
    sample_rate: float | None = None

    def to_dict(self) -> dict:
        return {"label_key": self.label_key, "signal": self.signal, "window": self.window, "step": self.step,
                "windows_per_class": self.windows_per_class, "fit_windows": self.fit_windows,
                "split": self.split,
                "snr_db": self.snr_db, "noise_reference": self.noise_reference,
                "samples_per_rev": self.samples_per_rev,
                "classes": None if self.classes is None else list(self.classes),
                "select": dict(self.select), "holdout": self.holdout.to_dict(), "seed": self.seed,
                "test_pinions": self.test_pinions, "sample_rate": self.sample_rate}

    @classmethod
    def from_dict(cls, d: dict) -> "DataConfig":
        d = dict(d)
        h = d.pop("holdout", None) or {}
        hold = Holdout(key=h.get("key", "seed"),
                       test_values=None if h.get("test_values") is None else tuple(h["test_values"]),
                       val_values=None if h.get("val_values") is None else tuple(h["val_values"]))
        if d.get("classes") is not None:
            d["classes"] = tuple(d["classes"])
        return cls(holdout=hold, **d)


@dataclass
class Prepared:
    """Windows ready for training: normalised arrays per part, labels, and where they came from."""

    X: dict[str, np.ndarray]          # "train" / "val" / "test" -> (n, window) float32, normalised
    y: dict[str, np.ndarray]
    classes: list[str]
    normaliser: Normaliser
    index: WindowIndex
    recordings: list[Recording]
    dataset_sha256: str
    config: DataConfig


def select_dataset(dataset: Dataset, config: DataConfig) -> tuple[Dataset, list[str]]:
    """The scenarios `config` uses and their classes (clear error for an empty class)."""
    ds = dataset.select(classes=config.classes, **config.select)
    if config.classes is not None:
        missing = [c for c in config.classes if c not in {s.label for s in ds.scenarios}]
        if missing:
            raise ValueError(f"class {', '.join(repr(m) for m in missing)} has no scenario in "
                             f"{dataset.root} (filters {config.select or 'none'}); classes there: "
                             f"{', '.join(dataset.classes)}")
        classes = order_classes(config.classes)
    else:
        classes = ds.classes
    if not ds.scenarios:
        raise ValueError(f"no scenario of {dataset.root} matches filters {config.select}")
    if len(classes) < 2:
        raise ValueError(f"need >= 2 classes to train a classifier, got {classes} "
                         f"(filters {config.select or 'none'})")
    return ds, classes


def check_sample_rate(recordings: Sequence[Recording], config: DataConfig, where) -> float | None:
    """The one sample rate of `recordings` (Hz, or samples/rev), which must equal the model's
    ``config.sample_rate`` when that is known; ValueError naming both otherwise."""
    rates = sorted({float(r.rate) for r in recordings})
    unit = "samples/rev" if get_signal(config.signal).rate_key == "angle" else "Hz"
    if len(rates) > 1:
        by_rate = {}
        for r in recordings:
            by_rate.setdefault(float(r.rate), r.scenario_id)
        raise ValueError(f"the {config.signal} recordings of {where} have different sample rates "
                         f"({', '.join(f'{k:g} {unit} ({v})' for k, v in by_rate.items())}): a window of "
                         f"{config.window} samples would span different times; use one rate "
                         f"(--select step_s=...)")
    if not rates:
        return config.sample_rate
    if config.sample_rate is not None and abs(rates[0] - config.sample_rate) > 1e-9 * config.sample_rate:
        raise ValueError(f"the model was trained on {config.signal} sampled at {config.sample_rate:g} {unit}, "
                         f"the recordings of {where} are at {rates[0]:g} {unit}: its {config.window}-sample "
                         f"windows would span another time; use data at {config.sample_rate:g} {unit}")
    return rates[0]


def prepare(dataset: Dataset | str | Path, config: DataConfig,
            normaliser: Normaliser | None = None, classes: Sequence[str] | None = None,
            all_test: bool = False) -> Prepared:
    """Load, noise, split, window and normalise `dataset` as `config` says.

    `normaliser`/`classes` given (from a saved model): use them instead of fitting. `all_test`: every
    window goes to the test part (evaluating a model on a new dataset).
    """
    ds = load_dataset(dataset) if not isinstance(dataset, Dataset) else dataset
    ds = ds.with_label(config.label_key)
    if all_test:
        ds = ds.select(classes=config.classes, **config.select)
        if not ds.scenarios:
            raise ValueError(f"no scenario of {ds.root} matches filters {config.select}")
        data_classes = ds.classes
    else:
        ds, data_classes = select_dataset(ds, config)
    classes = list(classes) if classes is not None else data_classes
    recs = load_recordings(ds, config.signal, config.samples_per_rev)
    config = replace(config, sample_rate=check_sample_rate(recs, config, ds.root))
    recs = add_noise_to(recs, config.snr_db, config.seed, config.noise_reference)
    info = infos(recs, classes)
    if all_test:
        index = plan_all(info, config.window, config.step, config.windows_per_class)
    else:
        if config.fit_windows and config.windows_per_class is not None:
            n = fit_windows_per_class(info, config.window, config.step, config.windows_per_class,
                                      config.split, config.seed, config.holdout, config.test_pinions)
            if n < config.windows_per_class:
                log.info("%d windows per class (up to %d): the %s split of these recordings holds no "
                         "more windows of %d samples every %d", n, config.windows_per_class,
                         config.split, config.window, config.step)
            config = replace(config, windows_per_class=n, fit_windows=False)
        index = plan_windows(info, config.window, config.step, config.windows_per_class,
                             config.split, config.seed, config.holdout, config.test_pinions)
    X, y = cut_windows(recs, index, classes)
    if normaliser is None:
        normaliser = Normaliser.fit(X[index.part == 0])
    Xn = normaliser(X)
    parts = {name: index.part == p for p, name in enumerate(("train", "val", "test"))}
    return Prepared(X={k: Xn[m] for k, m in parts.items()}, y={k: y[m] for k, m in parts.items()},
                    classes=classes, normaliser=normaliser, index=index, recordings=recs,
                    dataset_sha256=ds.checksum(), config=config)
