"""One call per job, on a dataset directory: train (with repeats), evaluate a saved model, predict.

    from classifier.pipeline import train_on_dataset
    from classifier.data import DataConfig
    from classifier.train import TrainConfig
    run = train_on_dataset("DATASET", DataConfig(signal="te", window=2000, split="blocked"),
                           TrainConfig(epochs=50, seed=0), repeats=3)
    run.summary["accuracy_mean"], run.summary["accuracy_std"]

These compose the separate steps of `classifier.data` (windows), `classifier.train` (fit/predict)
and `classifier.metrics`; the CLI and the experiments call them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from classifier.data import DataConfig, Dataset, Prepared, load_dataset, prepare
from classifier.metrics import summarise
from classifier.model import Table4CNN
from classifier.persist import SavedModel, check_compatible, load_model, save_model
from classifier.train import History, TrainConfig, evaluate, fit, predict_proba


@dataclass
class Run:
    """One training run (one seed) and its test metrics."""

    model: Table4CNN
    history: History
    report: dict
    prepared: Prepared
    seed: int


@dataclass
class RepeatedRun:
    """Runs over seeds seed, seed+1, ...; `summary` holds mean ± std (classifier.metrics.summarise)."""

    runs: list[Run]
    summary: dict

    @property
    def first(self) -> Run:
        return self.runs[0]


def train_once(prepared: Prepared, train_config: TrainConfig, log=None, progress: bool = False) -> Run:
    """Fit on prepared windows, evaluate on its test part (`log`, `progress`: `classifier.train.fit`)."""
    model, hist = fit(prepared.X["train"], prepared.y["train"], prepared.X["val"], prepared.y["val"],
                      n_classes=len(prepared.classes), config=train_config, log=log, progress=progress)
    report = evaluate(model, prepared.X["test"], prepared.y["test"], prepared.classes)
    report["n_windows"] = {k: int(v.shape[0]) for k, v in prepared.X.items()}
    return Run(model=model, history=hist, report=report, prepared=prepared, seed=train_config.seed)


def train_on_dataset(dataset: Dataset | str | Path, data_config: DataConfig,
                     train_config: TrainConfig = TrainConfig(), repeats: int = 1, log=None,
                     keep_data: bool = False, progress: bool = False) -> RepeatedRun:
    """Train `repeats` times with seeds train_config.seed + i (the data seed moves with it: a new
    shuffle for the `paper` split, the next test pinion for `by-specimen`, a new noise realisation);
    mean ± std over the test accuracies."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    ds = load_dataset(dataset) if not isinstance(dataset, Dataset) else dataset
    runs = []
    prepared = None
    for i in range(repeats):
        seed = train_config.seed + i
        dcfg = replace(data_config, seed=data_config.seed + i)
        # the windows depend on the seed only through the paper shuffle, the by-specimen test pinion
        # and the noise
        if prepared is None or dcfg.split in ("paper", "by-specimen") or dcfg.snr_db is not None:
            prepared = prepare(ds, dcfg)
        run = train_once(prepared, replace(train_config, seed=seed), log=log, progress=progress)
        if not keep_data and i > 0:
            run.prepared = None  # free memory: only the first run keeps its windows
        runs.append(run)
    return RepeatedRun(runs=runs, summary=summarise([r.report for r in runs]))


def save_run(path: str | Path, run: Run, train_config: TrainConfig, dataset_path=None,
             summary: dict | None = None, new: bool = False, option: str = "path") -> Path:
    """`save_model` of a training run (`new`, `option`: a folder that must still be absent or empty)."""
    p = run.prepared
    return save_model(path, run.model, p.classes, replace(p.config), p.normaliser,
                      replace(train_config, seed=run.seed).to_dict(), p.dataset_sha256,
                      dataset_path=dataset_path,
                      metrics={"test": run.report, "repeats": summary},
                      history=run.history.to_dict(), new=new, option=option)


def _apply_prepare(saved: SavedModel, dataset: Dataset, part: str, windows_per_class=None):
    """Windows of `dataset` as the saved model's data config cuts them (its normalisation and labels).

    part "test": the same split as in training (same dataset expected); "all": every window.
    """
    dcfg = saved.data_config
    if windows_per_class is not None or part == "all":
        dcfg = replace(dcfg, windows_per_class=windows_per_class)   # "all": every window that fits
    check_compatible(saved, window=dcfg.window)
    ds = dataset.select(classes=None, **dcfg.select)
    check_compatible(saved, classes=ds.classes)
    if part == "test":
        prepared = prepare(ds, dcfg, normaliser=saved.normaliser, classes=saved.classes)
    elif part == "all":
        prepared = prepare(ds, dcfg, normaliser=saved.normaliser, classes=saved.classes, all_test=True)
    else:
        raise ValueError(f"part must be 'test' or 'all', got {part!r}")
    return prepared


def evaluate_saved(model_dir: str | Path, dataset: Dataset | str | Path, part: str | None = None,
                   windows_per_class: int | None = None) -> dict:
    """Metrics of a saved model on a dataset. part None: "test" (the training split's test part) when
    the dataset is the one the model was trained on (same checksum), else "all"."""
    saved = load_model(model_dir)
    ds = load_dataset(dataset) if not isinstance(dataset, Dataset) else dataset
    if part is None:
        dc = saved.data_config
        same = ds.select(classes=dc.classes, **dc.select).checksum() == saved.config["dataset"]["sha256"]
        part = "test" if same else "all"
    prepared = _apply_prepare(saved, ds, part, windows_per_class)
    report = evaluate(saved.model, prepared.X["test"], prepared.y["test"], saved.classes)
    report["part"] = part
    return report


def predict_saved(model_dir: str | Path, dataset: Dataset | str | Path,
                  windows_per_class: int | None = None) -> list[dict]:
    """One row per window of every selected scenario: scenario, start, true label, prediction, p.

    Windows of the model's length every step of the model's config; all that fit, or at most
    `windows_per_class` per class."""
    saved = load_model(model_dir)
    ds = load_dataset(dataset) if not isinstance(dataset, Dataset) else dataset
    dcfg = replace(saved.data_config, windows_per_class=windows_per_class)
    check_compatible(saved, window=dcfg.window)
    ds = ds.select(**dcfg.select)
    prepared = prepare(ds, dcfg, normaliser=saved.normaliser, classes=saved.classes, all_test=True)
    proba = predict_proba(saved.model, prepared.X["test"])
    idx = prepared.index
    rows = []
    for k in range(len(idx)):
        rec = prepared.recordings[idx.recording[k]]
        p = proba[k]
        row = {"scenario": rec.scenario_id, "start": int(idx.start[k]), "true": rec.label,
               "predicted": saved.classes[int(np.argmax(p))]}
        row.update({f"p_{c}": float(p[i]) for i, c in enumerate(saved.classes)})
        rows.append(row)
    return rows
