"""The paper's numbers (Wang et al., Machines 2025, 13, 1093), in ONE table.

Accuracies in percent on the test split, as printed in Tables 5-7 and §5.1 of the paper, keyed by
experiment name and then by condition label (the column heading of our report). "te" is the
transmission-error row, "vibration" the vibration row (displacement in Table 5, acceleration in
Table 6, Table 7 and cross-speed). docs/physics.md §7 quotes the same values.
"""

from __future__ import annotations

PAPER_RESULTS: dict[str, dict[str, dict[str, float]]] = {
    # Table 5: simulation (Table 2 pair), classes crack / healthy / pitting, Gaussian noise at an SNR.
    "table5": {
        "none":  {"te": 100.0, "vibration": 94.03},
        "20 dB": {"te": 100.0, "vibration": 75.37},
        "10 dB": {"te": 100.0, "vibration": 64.93},
        "0 dB":  {"te": 99.25, "vibration": 40.30},
    },
    # Table 6: rig, five classes, 600 rpm, band-passed encoder TE vs vibration acceleration.
    "table6": {
        "0 N·m":  {"te": 99.4, "vibration": 91.0},
        "10 N·m": {"te": 99.0, "vibration": 95.6},
    },
    # Table 7: rig, 0 N·m, windows of 1.0 / 0.5 / 0.2 / 0.1 s, 500 windows per class, step 100.
    "table7": {
        "1.0 s": {"te": 100.0, "vibration": 98.6},
        "0.5 s": {"te": 99.8, "vibration": 97.6},
        "0.2 s": {"te": 98.8, "vibration": 91.0},
        "0.1 s": {"te": 93.2, "vibration": 85.8},
    },
    # §5.1: trained on healthy / crack at 600 rpm, 10 N·m; tested at 60 rpm (resampled 10x slower).
    "cross-speed": {
        "600 rpm": {"te": 100.0, "vibration": 100.0},
        "60 rpm":  {"te": 100.0, "vibration": 50.0},
    },
}

# What the printed numbers themselves reveal about the paper's protocol (shown in our reports).
PAPER_NOTES: dict[str, str] = {
    "table5": ("Every Table 5 accuracy is a multiple of 1/134 (126/134 = 94.03 %, 101/134 = 75.37 %, "
               "87/134 = 64.93 %, 54/134 = 40.30 %, 133/134 = 99.25 %): the paper's test split had 134 "
               "windows, i.e. about 670 windows in all (~223 per class), not 500 per class; one "
               "misclassified window moves its accuracy by 0.75 pp."),
    "table6": ("The paper's Table 6 accuracies are multiples of 0.2 %: its test split had 500 windows, i.e. "
               "100 per class of 500, consistent with the 5:3:2 split of 500 windows per class."),
    "table7": ("The paper's Table 7 accuracies are multiples of 0.2 %: its test split had 500 windows (100 "
               "per class)."),
}

# The paper's label numbering (Tables 5-7): 0 crack, 1 healthy, 2 pitting, 3 tooth breakage,
# 4 double crack. Our label maps follow this order so confusion matrices line up with its figures.
PAPER_CLASS_ORDER: tuple[str, ...] = ("crack", "healthy", "pitting", "broken", "double-crack")


def paper_accuracy(experiment: str, condition: str, role: str) -> float | None:
    """The paper's accuracy (%) for an experiment/condition/role ("te" or "vibration"), or None."""
    return PAPER_RESULTS.get(experiment, {}).get(condition, {}).get(role)


def order_classes(classes) -> list[str]:
    """Classes in the paper's label order; classes it does not name follow, sorted."""
    classes = set(classes)
    known = [c for c in PAPER_CLASS_ORDER if c in classes]
    return known + sorted(classes - set(known))
