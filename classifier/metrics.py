"""Metrics: accuracy, per-class precision / recall / F1, confusion matrix, mean ± std over repeats."""

from __future__ import annotations

from typing import Sequence

import numpy as np


def confusion_matrix(y_true: np.ndarray, y_pred: np.ndarray, n_classes: int) -> np.ndarray:
    """Counts, rows = true class, columns = predicted class."""
    cm = np.zeros((n_classes, n_classes), dtype=np.int64)
    np.add.at(cm, (np.asarray(y_true, dtype=np.int64), np.asarray(y_pred, dtype=np.int64)), 1)
    return cm


def classification_report(y_true: np.ndarray, y_pred: np.ndarray, classes: Sequence[str]) -> dict:
    """Accuracy (%), per-class precision/recall/F1 (%), support, macro F1 (%), confusion matrix.

    A class never predicted has precision 0 (and F1 0), as scikit-learn's zero_division=0.
    """
    n = len(classes)
    cm = confusion_matrix(y_true, y_pred, n)
    tp = np.diag(cm).astype(float)
    predicted = cm.sum(axis=0).astype(float)
    support = cm.sum(axis=1).astype(float)
    precision = np.divide(tp, predicted, out=np.zeros(n), where=predicted > 0)
    recall = np.divide(tp, support, out=np.zeros(n), where=support > 0)
    denom = precision + recall
    f1 = np.divide(2 * precision * recall, denom, out=np.zeros(n), where=denom > 0)
    total = cm.sum()
    per_class = {c: {"precision": 100 * precision[i], "recall": 100 * recall[i], "f1": 100 * f1[i],
                     "support": int(support[i])} for i, c in enumerate(classes)}
    return {"accuracy": 100.0 * tp.sum() / total if total else float("nan"),
            "macro_f1": 100.0 * float(f1[support > 0].mean()) if (support > 0).any() else float("nan"),
            "per_class": per_class, "confusion": cm.tolist(), "classes": list(classes),
            "n": int(total)}


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof=1; 0 for a single value)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def summarise(reports: Sequence[dict]) -> dict:
    """Mean ± std over repeats of accuracy, macro F1 and per-class F1; summed confusion matrix."""
    acc = mean_std([r["accuracy"] for r in reports])
    mf1 = mean_std([r["macro_f1"] for r in reports])
    classes = reports[0]["classes"]
    per_class = {c: dict(zip(("f1_mean", "f1_std"), mean_std([r["per_class"][c]["f1"] for r in reports])))
                 for c in classes}
    cm = np.sum([np.asarray(r["confusion"]) for r in reports], axis=0)
    return {"accuracy_mean": acc[0], "accuracy_std": acc[1], "macro_f1_mean": mf1[0],
            "macro_f1_std": mf1[1], "per_class_f1": per_class, "confusion_sum": cm.tolist(),
            "repeats": len(reports), "accuracies": [r["accuracy"] for r in reports], "classes": classes}


def fmt_pm(mean: float, std: float, repeats: int) -> str:
    """'99.3 ± 0.4' (or '99.3' for one repeat)."""
    if mean != mean:  # nan
        return "—"
    return f"{mean:.1f} ± {std:.1f}" if repeats > 1 else f"{mean:.1f}"
