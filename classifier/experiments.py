"""The paper's experiments, repeated: table5, table6, table7, cross-speed.

Each experiment is data (an `Experiment`): the batch grid that makes its dataset, the classes, the
signals compared (a TE signal against a vibration signal), the conditions (columns of the paper's
table) and the windowing. `run_experiment` generates the dataset with `gear-cosim batch` (a
subprocess; or reuses `data`), trains every condition x signal x split (`paper` and `blocked`) with
`repeats` seeds, and writes `results.json`, `report.md` and the figures (classifier.report).

Choices (documented here once):

- table5: the paper's simulation (§4.3) run through the rig with the `table2` preset and an ideal
  drive and load (`[options] drive_ripple = false`: the paper's simulation has a constant input; with
  the rig's servo and brake ripple the pinion displacement is dominated by the brake's 2 % torque
  ripple at the gear's shaft rate, 3.3e-8 m at 4 Hz) and no run-to-run scatter (`run_scatter =
  false`: the paper's simulation is one deterministic run per class, with no speed wander, brake
  fluctuation, friction draw or sensor scatter; its only noise is the stated SNR), 600 rpm, 10 N·m, classes crack:50 / healthy / pitting:50 (the paper does not state severity, speed or load
  for Table 5: 50 % is its middle crack level and a pitting level of §3.3; 600 rpm is the rig's rated
  speed). Signals: model TE `te-model` (the paper's simulated TE) against vibration displacement
  `vib-disp` (y_p). Noise: none, 20, 10, 0 dB, added per recording with the zero-mean signal power as
  reference. Windows of 2000 samples (0.2 s), 500 per class, step 100.
- table6: rig preset, five classes, 600 rpm, 0 and 10 N·m; band-passed encoder TE against vibration
  acceleration `vib-acc`. The TE is the time-interval channel (`te-timed-bandpass`): whole counts
  (`te-bandpass`) cannot resolve the simulated rig's mesh-rate TE (docs/dataset.md).
- table7: rig, 0 N·m, windows of 1.0 / 0.5 / 0.2 / 0.1 s (samples at each signal's own rate: 10 kHz
  for TE, 10.24 kHz for the accelerometer), 500 windows per class, step 100; `te-timed-bandpass` vs
  `vib-acc`. The rig's residual drag gives the "0 N·m" mesh a small load (cosim.rig).
- cross-speed: healthy / crack at 10 N·m; trained on 600 rpm, tested on every window of the 60 rpm
  recordings (up to 100 per class). The paper's "same samples per revolution" trick is done by
  angle-domain resampling from the input encoder: `te-angle` (1000 samples/rev, band-passed at
  orders 1-100, i.e. 10-1000 Hz at 600 rpm) against `vib-acc-angle` (1024 samples/rev). The plain
  time-domain signals (`te-timed-bandpass`, `vib-acc`) are run too, to show what the resampling buys.

Durations are chosen so that 500 windows per class fit both the `paper` protocol and the `blocked`
split (its test block, the last 20 % of a recording, must hold 100 windows: window + 99 steps), after
the band-pass's settling time (0.3 s at each end, `classifier.signals`) is discarded: hence 6.8 s
(was 6.2 s) and 10.8 s (was 10.2 s).

The experiments that decide whether the paper's rig accuracies measure the fault or the specimen
need a GearPair with the specimen parameters (parameters accuracy_grade, pinion_specimen, gear_specimen,
mounting; output a_housing). Each compares the paper's count TE (`te-bandpass`), the time-interval TE
(`te-timed-bandpass`) and the housing accelerometer (`vib-housing`, channel `a_housing`):

- table6-grade7 / table7-grade7: Tables 6 and 7 with ISO grade-7 gears, one pinion per class, each
  class its own mounting (the paper's situation), `paper` and `blocked` splits;
- table6-by-specimen / table7-by-specimen: three pinions per class (each its own mounting), the
  `by-specimen` split (test on a pinion never seen in training; the test pinion rotates over the
  repeats) beside `paper`;
- specimen-control: five *healthy* grade-7 pinions as five classes (`label_key` pinion_specimen). If
  the CNN separates them, the paper's protocol measures specimens;
- cross-speed-specimens: healthy / crack with three grade-7 pinions each, trained at 600 rpm and
  tested at 60 rpm on the held-out pinions (`by-specimen`), angle-domain inputs (`te-angle`,
  `te-count-angle`, `vib-housing-angle`).
Their paper numbers are those of the table they repeat (`paper_table`).
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from classifier.data import DataConfig, Dataset, load_dataset, prepare
from classifier.metrics import classification_report, summarise
from classifier.provenance import made_with
from classifier.paper import PAPER_RESULTS, order_classes, paper_accuracy
from classifier.signals import REFERENCE_SPEED_RPM, get_signal
# torch-backed modules (pipeline, train) are imported where used: `gear-classify --help` stays light

logger = logging.getLogger(__name__)

DATA_HOME = "gearte-data"
"""Generated datasets go to ``./gearte-data/<experiment>[-quick]`` under the working directory."""
REPORT_HOME = "gearte-reports"
"""Reports go to ``./gearte-reports/<experiment>[-quick]`` unless ``--out`` says where."""


@dataclass(frozen=True)
class Condition:
    """One column of the paper's table."""

    label: str                                   # heading, and key into paper.PAPER_RESULTS
    select: dict = field(default_factory=dict)   # scenario filters of the training data
    snr_db: float | None = None
    window_s: float = 0.2                        # window length in seconds (at 600 rpm for angle signals)
    transfer: tuple[str, dict] | None = None     # (label, filters): also test the model on these scenarios


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    grid: dict                                   # gear-cosim batch grid (docs/batch.md keys)
    classes: tuple[str, ...]
    signals: tuple[tuple[str, str], ...]         # (role "te"/"vibration", signal name)
    conditions: tuple[Condition, ...]
    windows_per_class: int = 500
    step: int = 100
    epochs: int = 50
    lr: float = 1e-4
    repeats: int = 3
    splits: tuple[str, ...] = ("paper", "blocked")
    transfer_windows_per_class: int = 100
    noise_reference: str = "zero-mean"           # signal power for the SNR: "zero-mean" or "raw"
    quick: bool = False
    note: str = ""
    paper_table: str | None = None               # the paper's table it repeats (default: name)
    label_key: str = "fault_class"               # what a class is (pinion_specimen: the control)

    @property
    def paper_table_name(self) -> str:
        return self.paper_table or self.name

    def to_dict(self) -> dict:
        d = asdict(self)
        d["conditions"] = [asdict(c) for c in self.conditions]
        return d


FIVE = ("crack", "healthy", "pitting", "broken", "double-crack")
RIG_TE, RIG_VIB = ("te", "te-timed-bandpass"), ("vibration", "vib-acc")
# the paper's count TE, the time-interval TE and the housing accelerometer
SPECIMEN_SIGNALS = (("te", "te-bandpass"), ("te", "te-timed-bandpass"), ("vibration", "vib-housing"))
GRADE = 7                                       # ISO 1328-1 grade of the "real gears"
PINIONS_PER_CLASS = 3


def one_pinion_per_class(classes=FIVE) -> list[dict]:
    """[[specimens]]: class i is pinion i, mounted once (mounting i): the paper's situation."""
    return [{"fault": f, "pinion_specimen": i, "mounting": i} for i, f in enumerate(classes)]


def pinions_per_class(classes=FIVE, n: int = PINIONS_PER_CLASS) -> list[dict]:
    """[[specimens]]: n pinions per class (numbers 10 (i+1) .. 10 (i+1) + n - 1), each in its own
    mounting of the same number: one entry per (pinion, mounting) pair (lists in both keys of one
    entry would cross them)."""
    return [{"fault": f, "pinion_specimen": 10 * (i + 1) + k, "mounting": 10 * (i + 1) + k}
            for i, f in enumerate(classes) for k in range(n)]


SIX_LOADS = (Condition("0 N·m", {"load_Nm": 0.0}), Condition("10 N·m", {"load_Nm": 10.0}))
SEVEN_WINDOWS = tuple(Condition(f"{w:.1f} s", window_s=w) for w in (1.0, 0.5, 0.2, 0.1))

TABLE5 = Experiment(
    name="table5", title="Table 5: simulation, noise, TE vs vibration displacement",
    grid={"preset": "table2", "fault": ["crack:50", "healthy", "pitting:50"], "speed_rpm": 600.0,
          "load_Nm": 10.0, "duration_s": 6.2, "seed": 0, "options": {"drive_ripple": False, "run_scatter": False}},
    classes=("crack", "healthy", "pitting"),
    signals=(("te", "te-model"), ("vibration", "vib-disp")),
    conditions=tuple(Condition(label, snr_db=snr, window_s=0.2) for label, snr in
                     [("none", None), ("20 dB", 20.0), ("10 dB", 10.0), ("0 dB", 0.0)]),
    repeats=3,
    note="table2 pair, 600 rpm, 10 N·m; crack 50 %, pitting 50 %")


EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in [
    TABLE5,
    # the documented training option: the same data and conditions, longer training
    replace(TABLE5, name="table5-150-epochs",
            title="Table 5 with 150 epochs (training option: in 50 epochs at lr 1e-4 some seeds leave the plateau too late)",
            repeats=5, epochs=150, paper_table="table5",
            note="as table5 (run it on the table5 dataset: --data gearte-data/table5), 150 epochs instead of 50 at the paper's lr 1e-4, 5 seeds"),
    Experiment(
        name="table6", title="Table 6: rig, five classes, 600 rpm, 0 and 10 N·m",
        grid={"preset": "rig", "fault": list(FIVE), "speed_rpm": 600.0, "load_Nm": [0.0, 10.0],
              "duration_s": 6.8, "seed": 0},
        classes=FIVE, signals=(RIG_TE, RIG_VIB), conditions=SIX_LOADS, repeats=3),
    Experiment(
        name="table7", title="Table 7: rig, 0 N·m, short windows",
        grid={"preset": "rig", "fault": list(FIVE), "speed_rpm": 600.0, "load_Nm": 0.0,
              "duration_s": 10.8, "seed": 0},
        classes=FIVE, signals=(RIG_TE, RIG_VIB), conditions=SEVEN_WINDOWS, repeats=2),
    Experiment(
        name="cross-speed", title="Cross-speed (§5.1): trained at 600 rpm, tested at 60 rpm, 10 N·m",
        grid={"preset": "rig", "fault": ["healthy", "crack"], "speed_rpm": [600.0, 60.0],
              "load_Nm": 10.0, "duration_s": 12.5, "seed": 0},
        classes=("crack", "healthy"),
        signals=(("te", "te-angle"), ("vibration", "vib-acc-angle"), RIG_TE, RIG_VIB),
        conditions=(Condition("600 rpm", {"speed_rpm": 600.0}, transfer=("60 rpm", {"speed_rpm": 60.0})),),
        repeats=3),
    # ---- fault or specimen? (need a GearPair with the specimen parameters and a_housing)
    Experiment(
        name="table6-grade7", title="Table 6 with grade-7 gears, one pinion per class (the paper's protocol)",
        grid={"preset": "rig", "specimens": one_pinion_per_class(), "accuracy_grade": GRADE,
              "speed_rpm": 600.0, "load_Nm": [0.0, 10.0], "duration_s": 6.8, "seed": 0},
        classes=FIVE, signals=SPECIMEN_SIGNALS, conditions=SIX_LOADS, repeats=3, paper_table="table6",
        note="grade 7; class i = pinion i in mounting i"),
    Experiment(
        name="table6-by-specimen",
        title="Table 6 with grade-7 gears, three pinions per class, tested on unseen pinions",
        grid={"preset": "rig", "specimens": pinions_per_class(), "accuracy_grade": GRADE,
              "speed_rpm": 600.0, "load_Nm": [0.0, 10.0], "duration_s": 6.8, "seed": 0},
        classes=FIVE, signals=SPECIMEN_SIGNALS, conditions=SIX_LOADS, repeats=3,
        splits=("by-specimen", "paper"), paper_table="table6",
        note="grade 7; pinions 10-12 healthy ... each in its own mounting; by-specimen rotates the test pinion"),
    Experiment(
        name="table7-grade7", title="Table 7 with grade-7 gears, one pinion per class (the paper's protocol)",
        grid={"preset": "rig", "specimens": one_pinion_per_class(), "accuracy_grade": GRADE,
              "speed_rpm": 600.0, "load_Nm": 0.0, "duration_s": 10.8, "seed": 0},
        classes=FIVE, signals=SPECIMEN_SIGNALS, conditions=SEVEN_WINDOWS, repeats=3, paper_table="table7"),
    Experiment(
        name="table7-by-specimen",
        title="Table 7 with grade-7 gears, three pinions per class, tested on unseen pinions",
        grid={"preset": "rig", "specimens": pinions_per_class(), "accuracy_grade": GRADE,
              "speed_rpm": 600.0, "load_Nm": 0.0, "duration_s": 10.8, "seed": 0},
        classes=FIVE, signals=SPECIMEN_SIGNALS, conditions=SEVEN_WINDOWS, repeats=3,
        splits=("by-specimen", "paper"), paper_table="table7"),
    Experiment(
        name="specimen-control",
        title="Control: five healthy grade-7 pinions as five classes (does the protocol measure specimens?)",
        grid={"preset": "rig",
              "specimens": [{"fault": "healthy", "pinion_specimen": i, "mounting": i} for i in range(5)],
              "accuracy_grade": GRADE, "speed_rpm": 600.0, "load_Nm": [0.0, 10.0], "duration_s": 6.8,
              "seed": 0},
        classes=tuple(f"pinion_specimen={i}" for i in range(5)), signals=SPECIMEN_SIGNALS,
        conditions=SIX_LOADS, repeats=3, paper_table="table6", label_key="pinion_specimen",
        note="no fault anywhere: accuracy above chance (20 %) is the specimens (and mountings) alone"),
    Experiment(
        name="cross-speed-specimens",
        title="Cross-speed with grade-7 gears: trained at 600 rpm, tested at 60 rpm on unseen pinions",
        grid={"preset": "rig", "specimens": pinions_per_class(("healthy", "crack")),
              "accuracy_grade": GRADE, "speed_rpm": [600.0, 60.0], "load_Nm": 10.0, "duration_s": 13.1,
              "seed": 0},
        classes=("crack", "healthy"),
        signals=(("te", "te-angle"), ("te", "te-count-angle"), ("vibration", "vib-housing-angle")),
        conditions=(Condition("600 rpm", {"speed_rpm": 600.0}, transfer=("60 rpm", {"speed_rpm": 60.0})),),
        repeats=3, splits=("by-specimen", "paper"), paper_table="cross-speed"),
]}

# --quick: the same experiments, reduced (short recordings, 100 windows per class, 15 epochs at a
# learning rate of 1e-3 instead of 1e-4 so that so few steps converge, one seed; table7 keeps its two
# shortest windows; the specimen experiments keep one load and two pinions per class). Each runs in
# about 2 minutes or less on one core: for tests and smoke runs, not for comparison.
QUICK: dict[str, dict] = {
    "table5": {"grid": {"duration_s": 2.5}},
    "table5-150-epochs": {"grid": {"duration_s": 2.5}},
    "table6": {"grid": {"duration_s": 3.1}},
    "table7": {"grid": {"duration_s": 3.1}, "conditions": lambda e: e.conditions[2:]},
    "cross-speed": {"grid": {"duration_s": 9.0}, "transfer_windows_per_class": 20},
    "table6-grade7": {"grid": {"duration_s": 3.1}},
    "table6-by-specimen": {"grid": {"duration_s": 3.1, "load_Nm": 10.0,
                                    "specimens": pinions_per_class(n=2)},
                           "conditions": lambda e: e.conditions[1:]},
    "table7-grade7": {"grid": {"duration_s": 3.1}, "conditions": lambda e: e.conditions[2:]},
    "table7-by-specimen": {"grid": {"duration_s": 3.1, "specimens": pinions_per_class(n=2)},
                           "conditions": lambda e: e.conditions[3:]},
    "specimen-control": {"grid": {"duration_s": 3.1, "load_Nm": 10.0}, "conditions": lambda e: e.conditions[1:]},
    "cross-speed-specimens": {"grid": {"duration_s": 9.0,
                                       "specimens": pinions_per_class(("healthy", "crack"), n=2)},
                              "transfer_windows_per_class": 20},
}

#: Outputs of the GearPair FMU each experiment relies on beyond the paper's model (docs/fmu.md)
NEEDS: dict[str, tuple[str, ...]] = {
    name: ("accuracy_grade", "pinion_specimen", "gear_specimen", "mounting", "a_housing")
    for name in EXPERIMENTS if "accuracy_grade" in EXPERIMENTS[name].grid}


def get_experiment(name: str, quick: bool = False) -> Experiment:
    try:
        exp = EXPERIMENTS[name]
    except KeyError:
        raise ValueError(f"experiment must be one of {', '.join(EXPERIMENTS)}, got {name!r}") from None
    if not quick:
        return exp
    q = QUICK[name]
    conditions = q["conditions"](exp) if "conditions" in q else exp.conditions
    return replace(exp, grid={**exp.grid, **q.get("grid", {})}, conditions=conditions,
                   windows_per_class=100, epochs=15, lr=1e-3, repeats=1, quick=True,
                   transfer_windows_per_class=q.get("transfer_windows_per_class",
                                                    exp.transfer_windows_per_class))


# --------------------------------------------------------------------------- data generation
def grid_toml(grid: dict) -> str:
    """The grid as TOML (docs/batch.md: crossed keys at top level, each a value or a list)."""
    def value(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    lines = ["# written by gear-classify experiment (classifier/experiments.py)"]
    options, arrays = {}, {}
    for k, v in grid.items():
        if isinstance(v, dict):
            options[k] = v
            continue
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays[k] = v
            continue
        lines.append(f"{k} = {value(v)}")
    for name, table in options.items():
        lines.append(f"\n[{name}]")
        lines.extend(f"{k} = {value(v)}" for k, v in table.items())
    for name, tables in arrays.items():
        for table in tables:
            lines.append(f"\n[[{name}]]")
            lines.extend(f"{k} = {value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


def with_grid_overrides(exp: Experiment, overrides: dict | None) -> Experiment:
    """`exp` with grid keys replaced (``--grid-set KEY=VALUE``), the grid then checked as `gear-cosim batch`
    checks it (`cosim.batch.expand_grid` on the TOML text `generate_dataset` hands the batch), before
    anything runs or is written. One ValueError listing every problem (an unknown key, a value TOML
    cannot hold, what the batch refuses: a speed out of range, an unknown fault word, ...)."""
    if not overrides:
        return exp
    from cosim._toml import tomllib

    unknown = [k for k in overrides if k not in exp.grid and k != "options"]
    if unknown:
        raise ValueError(f"unknown grid key {unknown[0]!r} (the keys of {exp.name}'s grid: {', '.join(exp.grid)}, "
                         f"options)")
    for k, v in overrides.items():
        try:
            tomllib.loads(grid_toml({k: v}))
        except tomllib.TOMLDecodeError:
            raise ValueError(f"grid override {k}={json.dumps(v)} is no TOML value (a number, string, boolean, "
                             f"list of them or, for options, a table)") from None
    exp = replace(exp, grid={**exp.grid, **overrides})
    from cosim.batch import expand_grid

    expand_grid(tomllib.loads(grid_toml(exp.grid)))    # GridError (a ValueError): "grid is invalid: ..."
    return exp


def run_relative(path: str | Path) -> str:
    """A path as reports name it: relative to the working directory the command ran in when inside
    it (``gearte-data/table5``), else as given; never the absolute path of the machine that ran it
    when it can be avoided."""
    p = Path(path)
    try:
        here = Path.cwd().resolve()
        return Path(os.path.relpath(p.resolve(), here)).as_posix() if p.resolve().is_relative_to(here) \
            else str(p)
    except (OSError, ValueError):
        return str(p)


def experiment_tag(exp: Experiment) -> str:
    """<name>[-quick][-<grid hash>]: a grid changed with overrides gets its own tag (a short hash)."""
    base = get_experiment(exp.name, exp.quick).grid
    tag = exp.name + ("-quick" if exp.quick else "")
    if exp.grid != base:
        import hashlib

        tag += "-" + hashlib.sha256(json.dumps(exp.grid, sort_keys=True).encode()).hexdigest()[:8]
    return tag


def default_data_dir(exp: Experiment) -> Path:
    """``gearte-data/<tag>`` under the working directory (`experiment_tag`; reruns resume it)."""
    return Path(DATA_HOME) / experiment_tag(exp)


def default_report_dir(name: str, quick: bool = False) -> Path:
    """``gearte-reports/<name>[-quick]`` under the working directory."""
    return Path(REPORT_HOME) / (name + ("-quick" if quick else ""))


def holds_earlier_run(folder: str | Path, name: str, quick: bool, resume_files: tuple[str, ...] = ()) -> bool:
    """Whether `folder` holds an earlier run of experiment `name` (with the same `quick`): its
    results.json says so, or, for a run stopped before it wrote one, the folder holds only files the
    experiment resumes from (`resume_files`: unseen-gear's CNN cache)."""
    folder = Path(folder)
    try:
        doc = json.loads((folder / "results.json").read_text())
    except FileNotFoundError:
        names = {p.name for p in folder.iterdir()}
        return bool(names) and names <= set(resume_files)
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("experiment") == name and bool(doc.get("quick", False)) == bool(quick)


def check_report_dir(out: str | Path, name: str, quick: bool, resume_files: tuple[str, ...] = ()) -> Path:
    """``--out`` of `gear-classify experiment NAME`, checked before anything runs: a folder that can be
    written, absent or empty (a result is never overwritten), or holding an earlier run of the same
    experiment (`holds_earlier_run`), which a rerun brings up to date and resumes from: the way the
    results pages (docs/results/) are made again."""
    from cosim.outpaths import check_output_dir

    what = f"an earlier {name}{' --quick' if quick else ''} run"
    return check_output_dir(out, "--out", new=True,
                            rerun=(what, lambda p: holds_earlier_run(p, name, quick, resume_files)))


def grid_filter(grid: dict) -> dict:
    """Scenario-parameter filters that keep exactly the scenarios of `grid` (for a reused folder)."""
    keys = ("preset", "fault", "speed_rpm", "load_Nm", "duration_s", "seed", "accuracy_grade",
            "residual_drag_Nm")
    out = {k: grid[k] for k in keys if k in grid}
    if "specimens" in grid:
        specs = grid["specimens"]
        out["fault"] = sorted({e["fault"] for e in specs})
        for k in ("pinion_specimen", "mounting", "gear_specimen"):
            vals = {v for e in specs for v in (e[k] if isinstance(e.get(k), list) else [e.get(k, 0)])}
            out[k] = sorted(vals)
    return out


def ensure_fmus(log=logger.info) -> None:
    """`gear-cosim build-fmu` in a subprocess: builds this version's FMUs into the per-user cache
    once (a no-op afterwards). A subprocess, like the batch itself: the classifier never imports FMU code.
    Nothing to do when ``$GEARTE_FMU_DIR`` names the FMUs (the batch uses them)."""
    if os.environ.get("GEARTE_FMU_DIR"):
        return
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "build-fmu"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        tail = "\n".join((proc.stderr.strip().splitlines() + proc.stdout.strip().splitlines())[-10:])
        raise RuntimeError(f"building the FMUs (gear-cosim build-fmu) failed (exit {proc.returncode}):\n{tail}")
    log("FMUs up to date (gear-cosim build-fmu)")


def generate_dataset(grid: dict, out: str | Path, workers: int | None = None,
                     scenario: str | None = None, log=logger.info) -> Path:
    """Run `gear-cosim batch --grid grid.toml --out OUT --workers N` (resumes an existing OUT).

    The grid file is a temporary one: the batch keeps the grid in the dataset (``OUT/grid.toml``, a
    different later grid beside it as ``OUT/grid-<hash>.toml``, docs/dataset.md). With the default
    scenario (the rig), the FMUs are first brought up to date (`ensure_fmus`)."""
    import tempfile

    if scenario is None:
        ensure_fmus(log)
    out = Path(out)
    t0 = time.perf_counter()
    # the grid file is the batch's input only: the dataset keeps its own copy (grid.toml, docs/dataset.md)
    with tempfile.TemporaryDirectory(prefix="gearte-grid-") as tmp:
        gpath = Path(tmp) / "grid.toml"
        gpath.write_text(grid_toml(grid))
        cmd = [sys.executable, "-m", "cosim.cli", "batch", "--grid", str(gpath), "--out", str(out),
               "--no-progress"]
        if workers:
            cmd += ["--workers", str(int(workers))]
        if scenario:
            cmd += ["--scenario", scenario]
        log(f"$ {' '.join(cmd)}")
        proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = "\n".join((proc.stderr.strip().splitlines() + proc.stdout.strip().splitlines())[-15:])
        advice = "" if proc.returncode == 2 else "; pass --data DIR to reuse a dataset instead"
        raise RuntimeError(f"gear-cosim batch failed (exit {proc.returncode}){advice}.\n{tail}")
    log(f"dataset ready in {time.perf_counter() - t0:.1f} s: {run_relative(out)} (its grid: grid.toml in it)")
    return out


def check_dataset(ds: Dataset, exp: Experiment) -> None:
    """Every class and condition the experiment needs is in the dataset (one error listing all gaps)."""
    problems = []
    ds = ds.with_label(exp.label_key)
    for cond in exp.conditions:
        for label, select in [(cond.label, cond.select)] + ([cond.transfer] if cond.transfer else []):
            have = {s.label for s in ds.select(**select).scenarios}
            missing = [c for c in exp.classes if c not in have]
            if missing:
                problems.append(f"condition {label!r} ({select or 'all scenarios'}): no scenario of "
                                f"class {', '.join(missing)}")
    if problems:
        raise ValueError(f"dataset {ds.root} does not fit experiment {exp.name}: " + "; ".join(problems))


# --------------------------------------------------------------------------- running
def signal_rate(ds: Dataset, signal: str) -> float:
    """Samples per second of `signal` (for angle signals: per second at the 600 rpm reference)."""
    sig = get_signal(signal)
    if sig.angle_domain:
        return sig.samples_per_rev * REFERENCE_SPEED_RPM / 60.0
    meta = ds.scenarios[0].meta()  # verified against the manifest (cosim.dataset.verify_file)
    return float(meta.get(sig.rate_key, 10_000.0 if sig.rate_key == "fs_hz" else 10_240.0))


def _subsample_per_class(y: np.ndarray, n: int) -> np.ndarray:
    keep = []
    for c in np.unique(y):
        idx = np.flatnonzero(y == c)
        keep.append(idx[np.unique(np.linspace(0, idx.size - 1, min(n, idx.size)).round().astype(int))])
    if not keep:
        return np.zeros(0, dtype=int)
    return np.sort(np.concatenate(keep))


def _transfer(ds: Dataset, dcfg: DataConfig, run, select: dict, n_per_class: int, classes) -> dict:
    """Test a trained model on every window (up to n per class) of other scenarios."""
    p = prepare(ds, replace(dcfg, select=select, windows_per_class=None), normaliser=run.prepared.normaliser,
                classes=classes, all_test=True)
    keep = _subsample_per_class(p.y["test"], n_per_class)
    X, y = p.X["test"][keep], p.y["test"][keep]
    from classifier.train import predict

    return classification_report(y, predict(run.model, X), list(classes))


def _test_pinions(run) -> set:
    """pinion_specimen values of a run's test recordings."""
    idx = run.prepared.index
    return {run.prepared.recordings[i].params["pinion_specimen"] for i in np.unique(idx.recording[idx.part == 2])}


def _init_worker(threads: int | None) -> None:
    import torch

    if threads:
        torch.set_num_threads(int(threads))


def run_task(payload: dict, ds: Dataset | None = None) -> tuple[list[dict], list[str]]:
    """One condition x signal x split, all repeats (a process-pool task): result entries, log lines."""
    exp: Experiment = payload["exp"]
    cond = exp.conditions[payload["ci"]]
    role, signal, split = payload["role"], payload["signal"], payload["split"]
    tcfg, seed, classes = payload["tcfg"], payload["seed"], payload["classes"]
    ds = ds if ds is not None else load_dataset(payload["data_dir"])
    window = int(round(cond.window_s * signal_rate(ds, signal)))
    dcfg = DataConfig(signal=signal, window=window, step=exp.step, windows_per_class=exp.windows_per_class,
                      split=split, snr_db=cond.snr_db, noise_reference=exp.noise_reference,
                      classes=tuple(classes), select=dict(cond.select), seed=seed, label_key=exp.label_key)
    t0 = time.perf_counter()
    from classifier.pipeline import train_on_dataset

    from classifier.splits import WindowsDoNotFit

    try:
        rr = train_on_dataset(ds, dcfg, tcfg, repeats=exp.repeats, keep_data=cond.transfer is not None)
    except WindowsDoNotFit as exc:   # name the task, and what the experiment's protocol needs
        raise WindowsDoNotFit(f"experiment {exp.name}, {cond.label}, {signal}, {split} split: "
                              f"{exp.windows_per_class} windows per class do not fit the recordings "
                              f"(its grid makes them {exp.grid.get('duration_s')} s long): {exc}") from None
    keys = ("accuracy_mean", "accuracy_std", "accuracies", "macro_f1_mean", "macro_f1_std",
            "per_class_f1", "confusion_sum", "repeats")
    entry = {
        "condition": cond.label, "role": role, "signal": signal, "split": split,
        "window": window, "window_s": cond.window_s, "snr_db": cond.snr_db,
        "select": cond.select, "classes": classes,
        "n_windows": rr.first.report["n_windows"],
        **{k: rr.summary[k] for k in keys},
        "paper_accuracy": paper_accuracy(exp.paper_table_name, cond.label, role),
        "history": rr.first.history.to_dict(),
        "best_epochs": [r.history.best_epoch for r in rr.runs],
        "train_seconds": [round(r.history.seconds, 2) for r in rr.runs],
        "flat_recordings": [rec.scenario_id for rec in rr.first.prepared.recordings if not np.ptp(rec.x) > 0],
    }
    entries = [entry]
    lines = [f"{exp.name} {cond.label:>8} {signal:>14} {split:>8}: {entry['accuracy_mean']:6.2f} ± "
             f"{entry['accuracy_std']:.2f} % (paper {entry['paper_accuracy']}) [{time.perf_counter() - t0:.1f} s]"]
    if cond.transfer is not None:
        t_label, t_select = cond.transfer
        reps = []
        for r in rr.runs:
            sel = dict(t_select)
            if split == "by-specimen":   # transfer to the pinions this run never trained on
                sel["pinion_specimen"] = sorted(_test_pinions(r))
            reps.append(_transfer(ds, dcfg, r, sel, exp.transfer_windows_per_class, classes))
        s = summarise(reps)
        entries.append({
            "condition": t_label, "role": role, "signal": signal, "split": split,
            "window": window, "window_s": cond.window_s, "snr_db": cond.snr_db,
            "select": t_select, "trained_on": cond.label, "classes": classes,
            "n_windows": {"test": reps[0]["n"]}, **{k: s[k] for k in keys},
            "paper_accuracy": paper_accuracy(exp.paper_table_name, t_label, role),
            "history": None, "best_epochs": None, "train_seconds": None, "flat_recordings": [],
        })
        lines.append(f"{exp.name} {t_label:>8} {signal:>14} {split:>8}: {s['accuracy_mean']:6.2f} ± "
                     f"{s['accuracy_std']:.2f} % (transfer)")
    return entries, lines


def run_experiment(name: str, out: str | Path, quick: bool = False, data: str | Path | None = None,
                   workers: int | None = 2, repeats: int | None = None, epochs: int | None = None,
                   seed: int = 0, scenario: str | None = None, threads: int | None = 1,
                   data_out: str | Path | None = None, grid_overrides: dict | None = None,
                   jobs: int = 1, noise_reference: str | None = None, log=logger.info,
                   figures: bool = True) -> dict:
    """Run one experiment end to end; write OUT/results.json, OUT/report.md and OUT/*.png.

    `threads` (default 1): torch threads. The network's per-step work is tiny; OpenMP synchronisation
    between two threads gains ~25 % on an idle 2-core machine and loses 5-10x when the cores are
    shared, so one thread is the robust default. `data` reuses a dataset; otherwise one is generated
    with `gear-cosim batch` into `data_out` (default ``gearte-data/NAME[-quick]`` under the working
    directory, `default_data_dir`; reruns resume).
    `grid_overrides` replaces grid keys (e.g. {"load_Nm": 1.0}; `with_grid_overrides`, checked as the
    batch checks a grid before anything runs; refused with `data`, whose grid is its own); the report
    records the grid used.
    `jobs` > 1 trains that many condition x signal x split tasks at once in worker processes (spawn),
    each with `threads` torch threads; results do not depend on it.
    """
    from classifier.report import write_report

    exp = get_experiment(name, quick)
    if repeats is not None:
        exp = replace(exp, repeats=int(repeats))
    if epochs is not None:
        exp = replace(exp, epochs=int(epochs))
    if noise_reference is not None:
        if noise_reference not in ("zero-mean", "raw"):
            raise ValueError(f"noise_reference must be 'zero-mean' or 'raw', got {noise_reference!r}")
        exp = replace(exp, noise_reference=noise_reference)
    if grid_overrides and data is not None:
        raise ValueError("grid_overrides have no effect with data (they change the dataset an experiment makes)")
    exp = with_grid_overrides(exp, grid_overrides)
    out = Path(out)   # created when the results are written: a run that fails leaves no empty folder
    t_start = time.perf_counter()
    if data is None:
        data_dir = generate_dataset(exp.grid, data_out or default_data_dir(exp), workers=workers,
                                    scenario=scenario, log=log)
        generated = True
    else:
        data_dir, generated = Path(data), False
    ds = load_dataset(data_dir)
    if generated:   # only this grid's scenarios, even if the folder holds others
        ds = ds.select(**grid_filter(exp.grid))
    check_dataset(ds, exp)
    t_data = time.perf_counter() - t_start
    classes = order_classes(exp.classes)
    from classifier.train import TrainConfig

    tcfg = TrainConfig(epochs=exp.epochs, lr=exp.lr, seed=seed, threads=threads)
    if threads:
        import torch

        torch.set_num_threads(int(threads))
    tasks = [(ci, role, signal, split) for ci in range(len(exp.conditions))
             for role, signal in exp.signals for split in exp.splits]
    payloads = [dict(data_dir=str(data_dir), exp=exp, ci=ci, role=role, signal=signal, split=split,
                     tcfg=tcfg, seed=seed, classes=classes) for ci, role, signal, split in tasks]
    results_by_task: list[list[dict] | None] = [None] * len(tasks)
    if jobs <= 1 or len(tasks) == 1:
        for i, pl in enumerate(payloads):
            results_by_task[i], lines = run_task(pl, ds)
            for line in lines:
                log(line)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=int(jobs), mp_context=mp.get_context("spawn"),
                                 initializer=_init_worker, initargs=(threads,)) as pool:
            futures = {pool.submit(run_task, pl): i for i, pl in enumerate(payloads)}
            for fut in as_completed(futures):
                results_by_task[futures[fut]], lines = fut.result()
                for line in lines:
                    log(line)
    results = [e for entries in results_by_task for e in entries]
    total = time.perf_counter() - t_start
    command = (f"gear-classify experiment {exp.name}{' --quick' if exp.quick else ''} --out {run_relative(out)}"
               f"{'' if data is None else f' --data {run_relative(data)}'} --repeats {exp.repeats} --epochs {exp.epochs}"
               f" --seed {seed}{'' if scenario is None else f' --scenario {scenario}'}"
               + "".join(f" --grid-set {k}={json.dumps(v)}" for k, v in (grid_overrides or {}).items())
               + ("" if exp.noise_reference == "zero-mean" else f" --noise-reference {exp.noise_reference}"))
    doc = {
        "command": command,
        "experiment": exp.name, "title": exp.title, "quick": exp.quick,
        "created_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "spec": exp.to_dict(), "train_config": tcfg.to_dict(),
        "dataset": {"path": run_relative(data_dir), "generated": generated, "sha256": ds.checksum(),
                    "n_scenarios": len(ds.scenarios),
                    "scenario_ids": [s.id for s in ds.scenarios],
                    "simulator": (scenario or "cosim.rig:simulate_rig (gear-cosim batch default)")
                    if generated else "given with --data"},
        "made_with": made_with([data_dir]),
        "paper_results": PAPER_RESULTS.get(exp.paper_table_name, {}),
        "paper_table": exp.paper_table_name,
        "needs_fmu": list(NEEDS.get(exp.name, ())),
        "results": results,
        "seconds": {"data": round(t_data, 1), "total": round(total, 1)},
        "torch_threads": _threads(), "jobs": int(jobs),
        "cpu_count": os.cpu_count(),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    write_report(doc, out, figures=figures)
    log(f"wrote {run_relative(out / 'report.md')} ({total:.0f} s)")
    return doc


def _threads() -> int:
    import torch

    return torch.get_num_threads()
