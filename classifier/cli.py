"""`gear-classify`: both families of gear diagnosis on gearte datasets, the paper's 1D-CNN (train,
evaluate, predict, experiments) and the field's condition monitoring (monitor).

    gear-classify train --data DIR --signal te --window 2000 --split blocked --out MODEL [--repeats N]
    gear-classify evaluate --model MODEL --data DIR
    gear-classify predict --model MODEL --data DIR --out predictions.csv
    gear-classify experiment {table5,table6,table7,cross-speed} [--quick] --out REPORT [--data DIR]
    gear-classify experiment {unseen-gear,baseline-checks,pod} [--quick] [--draw-seed N] --out REPORT
    gear-classify monitor baseline --data HEALTHY --out BASELINE [--pooled-from DATA]
    gear-classify monitor check --baseline BASELINE --data NEW --out DIR
    gear-classify monitor indicators --data DIR [--out CSV]
    gear-classify monitor trend --baseline BASELINE --data DIR --out DIR --order KEY  (optional on an import)

A thin layer over classifier.pipeline, classifier.experiments and classifier.monitor; bad input is one clear line and
exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path

from classifier.splits import SPLITS
from cosim import doc_url
from cosim.limits import INTEGER_LIMITS, integer_option, integer_range_text
from cosim.outpaths import configure_logging, run_command

DEFAULT_WINDOWS_PER_CLASS = 500
"""The paper's windows per class (train + validation + test)."""


def _snr(text: str):
    if text.lower() in ("none", "inf", "off"):
        return None
    try:
        return float(text.lower().removesuffix("db"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--snr must be a number of dB or 'none', got {text!r}") from None


def _kv(text: str):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--select must be KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    try:
        v = float(v)
    except ValueError:
        pass
    return k.strip(), v


def _grid_kv(text: str):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--grid-set must be KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    try:
        value = json.loads(v)
    except json.JSONDecodeError:
        value = v
    return k.strip(), value


def _values(text: str | None):
    if text is None:
        return None
    out = []
    for v in text.split(","):
        try:
            out.append(float(v) if "." in v else int(v))
        except ValueError:
            out.append(v)
    return tuple(out)


def _positive_int(name, at_most: int | None = None, why: str = ""):
    def f(text):
        v = integer_option(name, ">= 1" if at_most is None else f"in [1, {at_most}]{why}")(text)
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name} must be >= 1, got {v}")
        if at_most is not None and v > at_most:
            raise argparse.ArgumentTypeError(f"{name} must be in [1, {at_most}]{why}, got {v}")
        return v
    return f


#: most torch threads a command starts (torch.set_num_threads): more threads than cores gain nothing,
#: and past the system's limit on threads the OpenMP runtime fails to start them and the process dies
#: (100000 threads: a segmentation fault)
MAX_TORCH_THREADS = 256
_threads = _positive_int("--threads", MAX_TORCH_THREADS, " (torch threads: more than the cores gain nothing)")


#: training seeds: the batch grid's seed range (numpy's and torch's generators take any integer in it)
SEED_RANGE = INTEGER_LIMITS["seed"]


def _seed(name):
    def f(text):
        v = integer_option(name, f"in {integer_range_text('seed')}")(text)
        if not SEED_RANGE[0] <= v <= SEED_RANGE[1]:
            raise argparse.ArgumentTypeError(f"{name} must be in {integer_range_text('seed')}, got {v}")
        return v
    return f


def _add_monitor(sub) -> None:
    from classifier.monitor import CHANNELS, DEFAULT_FALSE_ALARM_RATE, FALSE_ALARM_RATE_RANGE, MIN_REPEATS, SCALES

    m = sub.add_parser("monitor", help="condition monitoring of a gear: baseline, check, indicators, trend",
                       description="The field's condition monitoring on any dataset (twin or gear-cosim import): "
                                   "a baseline from healthy repeats of one gear, each new recording checked "
                                   f"against it, the classic indicators, a trend ({doc_url('condition-monitoring.md')}).")
    ms = m.add_subparsers(dest="monitor_command", required=True, metavar="{baseline,check,indicators,trend}")
    sel = dict(action="append", default=[], metavar="KEY=V[,V...]",
               help="use only recordings with this scenario parameter value (repeatable; a comma list is any "
                    "of), e.g. pinion_specimen=7 or seed=900,901,902")
    chans = ", ".join(CHANNELS)
    far = dict(type=float, default=DEFAULT_FALSE_ALARM_RATE, metavar="RATE",
               help=f"stated false-alarm rate per recording, channel and shaft, in [{FALSE_ALARM_RATE_RANGE[0]:g}, "
                    f"{FALSE_ALARM_RATE_RANGE[1]:g}) (default {DEFAULT_FALSE_ALARM_RATE})")
    scale = dict(choices=SCALES, default=None,
                 help="the threshold's spread: the baseline's own repeats, or the pooled scale of other gears "
                      "(default: pooled when the baseline has it)")

    b = ms.add_parser("baseline", help="a baseline from healthy repeats of one gear")
    b.add_argument("--data", required=True, help="dataset with the gear's healthy repeats (same mounting and "
                   f"operating point; at least {MIN_REPEATS})")
    b.add_argument("--out", required=True, help="baseline folder to write (new or empty)")
    b.add_argument("--select", **sel)
    b.add_argument("--channels", default=None, help=f"comma-separated channels (default: those of {chans} "
                   "every repeat has)")
    b.add_argument("--shafts", default=None, help="comma-separated shafts: pinion, gear (default both)")
    b.add_argument("--pooled-from", default=None, metavar="DATA",
                   help=f"dataset of other gears' healthy repeats (>= {MIN_REPEATS} each, same pair and operating "
                        "point): the rig's run-to-run scale pooled over them")
    b.add_argument("--pooled-select", action="append", default=[], metavar="KEY=V[,V...]",
                   help="as --select, for --pooled-from")

    c = ms.add_parser("check", help="each recording against a baseline: verdict, margin, faulty tooth; "
                                    "JSON, CSV and a PNG per recording")
    c.add_argument("--baseline", required=True, help="baseline folder (monitor baseline)")
    c.add_argument("--data", required=True, help="dataset with the recordings to check")
    c.add_argument("--out", required=True, help="folder for check.json, check.csv, check-<recording>.png")
    c.add_argument("--select", **sel)
    c.add_argument("--false-alarm-rate", **far)
    c.add_argument("--scale", **scale)
    c.add_argument("--lag-s", action="append", default=[], metavar="CHANNEL=SECONDS",
                   help="a channel's delay behind the mesh event (s, measured on the installation: a tap test or "
                        "a seeded fault), moving the faulty tooth back; default 0")

    i = ms.add_parser("indicators", help="every condition indicator of every recording, as CSV")
    i.add_argument("--data", required=True, help="dataset")
    i.add_argument("--out", default=None, help="CSV file (default: standard output)")
    i.add_argument("--select", **sel)
    i.add_argument("--channels", default=None, help=f"comma-separated channels (default: those of {chans} each "
                   "recording has)")
    i.add_argument("--shafts", default=None, help="comma-separated shafts: pinion, gear (default both)")

    t = ms.add_parser("trend", help="a gear's recordings in time order against its baseline: margin over time")
    t.add_argument("--baseline", required=True, help="baseline folder (monitor baseline)")
    t.add_argument("--data", required=True, help="dataset with the gear's recordings")
    t.add_argument("--out", required=True, help="folder for trend.csv, trend.json, trend.png")
    t.add_argument("--select", **sel)
    t.add_argument("--order", default=None, metavar="KEY",
                   help="the time order: a scenario parameter or meta key, e.g. seed; required on a twin dataset "
                        "(default: the recordings' recorded_utc time-stamp, which only gear-cosim import records, "
                        "from the spec)")
    t.add_argument("--false-alarm-rate", **far)
    t.add_argument("--scale", **scale)


def _csv_list(text: str | None):
    return None if text is None else [x.strip() for x in text.split(",") if x.strip()]


def cmd_monitor(args) -> int:
    from classifier import monitor as mon

    with mon.interruptible():        # Ctrl-C: stop at the next recording or figure, nothing left behind
        return _monitor(mon, args)


def _monitor(mon, args) -> int:
    sel = mon.parse_select(args.select)
    if args.monitor_command == "baseline":
        mon.fit_baseline(args.data, args.out, select=sel, channels=_csv_list(args.channels),
                         shafts=_csv_list(args.shafts), pooled_from=args.pooled_from,
                         pooled_select=mon.parse_select(args.pooled_select, "--pooled-select"), log=print)
    elif args.monitor_command == "check":
        lags = {}
        for text in args.lag_s:
            if "=" not in text:
                raise ValueError(f"--lag-s must be CHANNEL=SECONDS, got {text!r}")
            k, v = text.split("=", 1)
            lags[k.strip()] = v.strip()
        mon.run_check(args.baseline, args.data, args.out, select=sel, false_alarm_rate=args.false_alarm_rate,
                      scale=args.scale, lag_s=lags, log=print)
    elif args.monitor_command == "indicators":
        body = mon.run_indicators(args.data, args.out, select=sel, channels=_csv_list(args.channels),
                                  shafts=_csv_list(args.shafts))
        if args.out is None:
            sys.stdout.write(body.decode())
        else:
            n_rows = body.count(b"\n") - 1
            print(f"{n_rows} rows -> {args.out}")
    else:
        mon.run_trend(args.baseline, args.data, args.out, select=sel, order=args.order,
                      false_alarm_rate=args.false_alarm_rate, scale=args.scale, log=print)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from classifier.experiments import EXPERIMENTS
    from classifier.signals import SIGNALS

    from classifier import __version__

    from cosim.outpaths import OneLineParser

    parser = OneLineParser(
        prog="gear-classify",
        description="Both families of gear diagnosis on gearte datasets (twin or imported recordings): the "
                    "paper's 1D-CNN (train, evaluate, predict, and the paper's experiments) and the field's "
                    "condition monitoring (monitor: baselines from healthy repeats, checks against them, "
                    "condition indicators, trends).")
    parser.add_argument("--version", action="version", version=f"gear-classify (gearte) {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train the Table 4 network on a dataset and save it",
                       epilog=f"The dataset format: {doc_url('dataset.md')}. The signals: {doc_url('classifier.md')}")
    t.add_argument("--data", required=True, help="dataset directory (written by gear-cosim batch or import)")
    t.add_argument("--signal", default="te", choices=list(SIGNALS),
                   help="input signal (see the signals page below); default te (encoder TE)")
    t.add_argument("--window", type=_positive_int("--window"), default=2000, help="window length, samples (2000)")
    t.add_argument("--step", type=_positive_int("--step"), default=100, help="window step, samples (100)")
    t.add_argument("--per-class", type=_positive_int("--per-class"), default=None,
                   help=f"windows per class over train+val+test, exactly (default: up to "
                        f"{DEFAULT_WINDOWS_PER_CLASS}, fewer with a notice when the recordings hold fewer)")
    t.add_argument("--split", default="blocked", choices=SPLITS, help="split protocol (blocked)")
    t.add_argument("--test-pinions", type=_positive_int("--test-pinions"), default=None, metavar="N",
                   help="by-specimen: test pinions per class; the dataset must hold N + 1 per class "
                        "(default 1)")
    t.add_argument("--snr", type=_snr, default=None, help="add Gaussian noise at this SNR in dB (none)")
    t.add_argument("--noise-reference", default="zero-mean", choices=("zero-mean", "raw"),
                   help="signal power for the SNR: of the zero-mean signal (default) or raw")
    t.add_argument("--samples-per-rev", type=_positive_int("--samples-per-rev"), default=None,
                   help="angle-domain signals: samples per input revolution (1000 TE, 1024 accel)")
    t.add_argument("--classes", default=None, help="comma-separated classes to use (default: all)")
    t.add_argument("--select", type=_kv, action="append", default=[], metavar="KEY=VALUE",
                   help="use only scenarios with this parameter value (repeatable), e.g. load_Nm=10")
    t.add_argument("--holdout-key", default=None, help="by-scenario: parameter held out (seed)")
    t.add_argument("--test-values", default=None, help="by-scenario: comma-separated test values")
    t.add_argument("--val-values", default=None, help="by-scenario: comma-separated validation values")
    t.add_argument("--epochs", type=_positive_int("--epochs"), default=50, help="training epochs (50, the paper's)")
    t.add_argument("--batch-size", type=_positive_int("--batch-size"), default=16)
    t.add_argument("--lr", type=float, default=1e-4)
    t.add_argument("--l2", type=float, default=1e-3, help="L2 penalty λ on the kernels (1e-3)")
    t.add_argument("--seed", type=_seed("--seed"), default=0, help=f"first training seed, in {integer_range_text('seed')} (0)")
    t.add_argument("--repeats", type=_positive_int("--repeats"), default=1,
                   help="train with seeds seed..seed+N-1 and report mean ± std (the first is saved)")
    t.add_argument("--threads", type=_threads, default=1,
                   help="torch threads (1: fastest for this small network on shared cores)")
    t.add_argument("--out", required=True, help="model folder to write (new or empty)")
    t.add_argument("--verbose", action="store_true",
                   help="print every epoch (default: a progress bar on a terminal, one notice otherwise)")

    e = sub.add_parser("evaluate", help="metrics of a saved model on a dataset")
    e.add_argument("--model", required=True)
    e.add_argument("--data", required=True)
    e.add_argument("--part", choices=("test", "all"), default=None,
                   help="test: the training split's test part; all: every window (default: test on the "
                        "training dataset, all on another)")
    e.add_argument("--per-class", type=_positive_int("--per-class"), default=None,
                   help="windows per class (default: the model's for --part test, all for --part all)")
    e.add_argument("--json", default=None, help="also write the metrics to this JSON file")

    p = sub.add_parser("predict", help="predict every window of a dataset, write a CSV")
    p.add_argument("--model", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--out", required=True, help="predictions CSV")
    p.add_argument("--per-class", type=_positive_int("--per-class"), default=None,
                   help="at most this many windows per class (default: every window that fits)")

    _add_monitor(sub)

    x = sub.add_parser("experiment", help="repeat one of the paper's experiments, write a report")
    x.add_argument("name", choices=list(EXPERIMENTS) + ["unseen-gear", "baseline-checks", "pod"])
    x.add_argument("--out", default=None,
                   help="report folder (report.md, results.json, PNGs): new, empty or holding an earlier run "
                        "of the same experiment (a rerun brings it up to date); default "
                        "gearte-reports/NAME[-quick] under the working directory")
    x.add_argument("--quick", action="store_true", help="reduced version (tests, smoke runs)")
    x.add_argument("--data", default=None, help="reuse this dataset instead of running gear-cosim batch")
    x.add_argument("--data-out", default=None,
                   help="where the generated dataset goes (default gearte-data/NAME[-quick] under the "
                        "working directory; a rerun resumes it)")
    x.add_argument("--grid-set", type=_grid_kv, action="append", default=[], metavar="KEY=VALUE",
                   help="override a grid key of the dataset the experiment makes (repeatable; value as "
                        "TOML/JSON), e.g. load_Nm=1 or seed=[0,1,2]; not with --data")
    x.add_argument("--noise-reference", default=None, choices=("zero-mean", "raw"),
                   help="signal power for the SNR (default zero-mean; raw includes the static offset)")
    x.add_argument("--repeats", type=_positive_int("--repeats"), default=None,
                   help="seeds per result, reported as mean ± std (default: the experiment's own, e.g. 3; "
                        "1 with --quick)")
    x.add_argument("--epochs", type=_positive_int("--epochs"), default=None,
                   help="training epochs per network (default: the experiment's own, e.g. 50; 15 with --quick)")
    x.add_argument("--seed", type=_seed("--seed"), default=0,
                   help=f"first training seed, in {integer_range_text('seed')} (seeds seed..seed+repeats-1)")
    x.add_argument("--workers", type=_positive_int("--workers"), default=2, help="gear-cosim batch workers")
    x.add_argument("--scenario", default=None, metavar="MODULE:FUNCTION",
                   help="gear-cosim batch scenario function (e.g. cosim.batch:synthetic_rig)")
    x.add_argument("--threads", type=_threads, default=1, help="torch threads per job (1)")
    x.add_argument("--jobs", type=_positive_int("--jobs"), default=2,
                   help="trainings run at once in worker processes (2, one per core)")
    x.add_argument("--draw-seed", type=_seed("--draw-seed"), default=None,
                   help=f"unseen-gear, baseline-checks, pod: seed of the random draw of pinion numbers, in "
                        f"{integer_range_text('seed')} (default: a fresh one, recorded in the report)")
    x.add_argument("--conditions", default=None, metavar="TAGS",
                   help="unseen-gear: run only these conditions (comma-separated, e.g. g7-10Nm,g3-30Nm); "
                        "pod: only these loads (g7-10Nm, g7-30Nm, g7-0Nm)")
    return parser


def _print_report(report: dict, summary: dict | None = None) -> None:
    if summary and summary["repeats"] > 1:
        print(f"accuracy {summary['accuracy_mean']:.2f} ± {summary['accuracy_std']:.2f} % over "
              f"{summary['repeats']} seeds ({', '.join(f'{a:.2f}' for a in summary['accuracies'])})")
    print(f"accuracy {report['accuracy']:.2f} %  macro F1 {report['macro_f1']:.2f} %  (n = {report['n']})")
    print(f"{'class':>14} {'precision':>9} {'recall':>7} {'F1':>7} {'support':>8}")
    for c, m in report["per_class"].items():
        print(f"{c:>14} {m['precision']:9.2f} {m['recall']:7.2f} {m['f1']:7.2f} {m['support']:8d}")
    print("confusion (rows true, columns predicted):")
    for c, row in zip(report["classes"], report["confusion"]):
        print(f"{c:>14} " + " ".join(f"{v:5d}" for v in row))


#: the training's parameters as `gear-classify train` names them (its refusals are told with the option)
TRAIN_OPTIONS = {"lr": "--lr", "l2": "--l2", "snr_db": "--snr", "window": "--window", "step": "--step",
                 "epochs": "--epochs", "batch_size": "--batch-size", "data": "--data"}
#: a saved model's and a dataset's refusals (`classifier.persist.load_model`, `classifier.data.load_dataset`)
#: as evaluate and predict name them
SAVED_RUN_OPTIONS = {"model": "--model", "data": "--data"}


def _check_last_seed(seed: int, repeats: int) -> None:
    """The seeds seed..seed+repeats-1 a command trains with must all be seeds (--seed's range)."""
    if seed + repeats - 1 > SEED_RANGE[1]:
        raise ValueError(f"--seed {seed} with --repeats {repeats} trains up to seed {seed + repeats - 1}: "
                         f"--seed + --repeats - 1 must be in {integer_range_text('seed')}")


def cmd_train(args) -> int:
    from cosim.dataset import FolderTakenError
    from cosim.outpaths import check_output_dir, told_as_option

    check_output_dir(args.out, "--out", new=True)  # before training, not after; never over another result
    _check_last_seed(args.seed, args.repeats)
    if args.test_pinions is not None and args.split != "by-specimen":
        raise ValueError(f"--test-pinions goes with --split by-specimen (test pinions per class), got "
                         f"--split {args.split}")
    for option, value in (("--holdout-key", args.holdout_key), ("--test-values", args.test_values),
                          ("--val-values", args.val_values)):
        if value is not None and args.split != "by-scenario":
            raise ValueError(f"{option} goes with --split by-scenario (the parameter held out and its values), "
                             f"got --split {args.split}")
    classes = None if args.classes is None else tuple(c.strip() for c in args.classes.split(","))
    if classes is not None and not all(classes):
        raise ValueError(f"--classes must be class names separated by commas, got {args.classes!r}")
    from classifier.data import DataConfig
    from classifier.pipeline import save_run, train_on_dataset
    from classifier.splits import Holdout
    from classifier.train import TrainConfig

    try:
        dcfg = DataConfig(signal=args.signal, window=args.window, step=args.step,
                          windows_per_class=args.per_class or DEFAULT_WINDOWS_PER_CLASS,
                          fit_windows=args.per_class is None, split=args.split, snr_db=args.snr,
                          noise_reference=args.noise_reference, samples_per_rev=args.samples_per_rev,
                          classes=classes, select=dict(args.select),
                          holdout=Holdout(args.holdout_key or "seed", _values(args.test_values),
                                          _values(args.val_values)),
                          seed=args.seed, test_pinions=args.test_pinions or 1)
        tcfg = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, l2=args.l2,
                           seed=args.seed, threads=args.threads)
        rr = train_on_dataset(args.data, dcfg, tcfg, repeats=args.repeats,
                              log=print if args.verbose else None,
                              progress=not args.verbose and sys.stderr.isatty())
    except ValueError as exc:   # a parameter's refusal, told as the option that gave it
        raise ValueError(told_as_option(str(exc), TRAIN_OPTIONS)) from None
    first = rr.first
    n = first.report["n_windows"]
    print(f"signal {args.signal}, window {args.window}, split {args.split}: {n['train']} train / "
          f"{n['val']} val / {n['test']} test windows, classes {', '.join(first.prepared.classes)}")
    print(f"best epoch {first.history.best_epoch}/{args.epochs}, {first.history.seconds:.1f} s")
    _print_report(first.report, rr.summary)
    # never over a result: --out may have been filled by another process while this one trained
    def save(path):
        return save_run(path, first, tcfg, dataset_path=args.data, summary=rr.summary, new=True, option="--out")

    try:
        out = save(args.out)
    except (FolderTakenError, OSError) as exc:
        kept = _save_elsewhere(save, args.out)
        if kept is None:
            raise
        why = ("is no longer an empty folder (something else wrote there while training ran; a result is never "
               "overwritten)" if isinstance(exc, FolderTakenError) else
               f"could not be written at the end of the training ({exc.strerror or exc})")
        raise RuntimeError(f"--out {args.out!r} {why}: the trained model is saved in {str(kept)!r} instead") from None
    print(f"saved {out}")
    return 0


def _save_elsewhere(save, out) -> Path | None:
    """Where a trained model that could not be saved as --out went: `save(path)` (all or nothing, never
    over anything) to the first free ``OUT-1``, ``OUT-2``, ... beside it, else a new folder in the system's
    temporary folder; None when neither could be written (the original error then stands)."""
    import contextlib
    import tempfile

    from cosim.dataset import FolderTakenError
    from cosim.outpaths import fresh_beside

    for _ in range(100):                 # a name taken between the look and the rename: the next one
        try:
            return save(fresh_beside(out))
        except FolderTakenError:
            continue
        except OSError:                  # the folder beside cannot be written (made read-only, full)
            break
    try:
        folder = tempfile.mkdtemp(prefix=f"{Path(os.path.abspath(out)).name}-", dir=tempfile.gettempdir())
    except OSError:
        return None
    try:
        return save(folder)
    except (FolderTakenError, OSError):
        with contextlib.suppress(OSError):
            os.rmdir(folder)
        return None


def _refuse_output_inside_inputs(path, option: str, args) -> None:
    """`evaluate --json` and `predict --out` write one file: never into the --data dataset or the
    --model saved model they read (over its manifest or weights, or beside them). A --data or --model
    that is no such folder is refused by its own reader, naming it."""
    from cosim.dataset import MANIFEST_NAME
    from cosim.outpaths import DATASET_FOLDER_HOLDS, MODEL_FOLDER_HOLDS, refuse_output_inside

    from classifier.persist import CONFIG, WEIGHTS

    def holding(folder, names):
        given = folder is not None and str(folder).strip()
        return folder if given and any((Path(folder) / n).exists() for n in names) else None

    refuse_output_inside(path, option, [("--data", holding(args.data, [MANIFEST_NAME]), DATASET_FOLDER_HOLDS),
                                        ("--model", holding(args.model, [CONFIG, WEIGHTS]), MODEL_FOLDER_HOLDS)])


def cmd_evaluate(args) -> int:
    from cosim.outpaths import check_output_file, told_as_option

    if args.json:
        check_output_file(args.json, "--json")
        _refuse_output_inside_inputs(args.json, "--json", args)
    from classifier.pipeline import evaluate_saved

    try:
        report = evaluate_saved(args.model, args.data, part=args.part, windows_per_class=args.per_class)
    except ValueError as exc:
        raise ValueError(told_as_option(str(exc), SAVED_RUN_OPTIONS)) from None
    print("evaluated on all windows" if report["part"] == "all" else f"evaluated on the {report['part']} windows")
    _print_report(report)
    if args.json:
        from cosim.dataset import atomic_write_bytes

        atomic_write_bytes(args.json, (json.dumps(report, indent=1) + "\n").encode())
    return 0


def cmd_predict(args) -> int:
    from cosim.outpaths import check_output_file, told_as_option

    check_output_file(args.out, "--out")
    _refuse_output_inside_inputs(args.out, "--out", args)
    from classifier.pipeline import predict_saved

    try:
        rows = predict_saved(args.model, args.data, windows_per_class=args.per_class)
    except ValueError as exc:
        raise ValueError(told_as_option(str(exc), SAVED_RUN_OPTIONS)) from None
    if not rows:
        raise ValueError(f"--data {args.data} gives no window of the model's length to predict")
    import io

    from cosim.dataset import atomic_write_bytes

    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(args.out, buf.getvalue().encode())
    correct = sum(r["true"] == r["predicted"] for r in rows)
    print(f"{len(rows)} windows -> {args.out} ({100 * correct / len(rows):.2f} % match the scenario labels)")
    return 0


#: the options that make an experiment's dataset: none has an effect when --data gives the dataset
DATASET_OPTIONS = (("--grid-set", "grid_set"), ("--data-out", "data_out"), ("--scenario", "scenario"))


def _refuse_dataset_options_with_data(args) -> None:
    """The one refusal, for every experiment that takes --data (the paper's tables, baseline-checks,
    pod), of an option that would shape the dataset it makes: with --data it would be ignored while
    the report recorded it."""
    if args.data is None:
        return
    given = [opt for opt, attr in DATASET_OPTIONS if getattr(args, attr)]
    if given:
        raise ValueError(f"{given[0]} has no effect with --data (it concerns the dataset the experiment would make; "
                         f"--data gives the dataset: leave out {', '.join(given)})")


def cmd_experiment(args) -> int:
    if args.name == "unseen-gear":
        from classifier.unseen_gear import cmd_unseen_gear

        return cmd_unseen_gear(args)
    _refuse_dataset_options_with_data(args)
    if args.name == "baseline-checks":
        from classifier.baseline_checks import cmd_baseline_checks

        return cmd_baseline_checks(args)
    if args.name == "pod":
        from classifier.pod_experiment import cmd_pod

        return cmd_pod(args)
    from cosim.outpaths import check_output_dir

    from classifier.experiments import (check_report_dir, default_data_dir, default_report_dir, get_experiment,
                                        run_experiment, with_grid_overrides)

    # the paper's tables draw no pinions and run every condition: these options would be ignored
    for option, value in (("--draw-seed", args.draw_seed), ("--conditions", args.conditions)):
        if value is not None:
            raise ValueError(f"{option} is an option of unseen-gear, baseline-checks and pod, not of {args.name}")

    try:     # the grid the batch will run, checked as the batch checks it, before anything is written
        exp = with_grid_overrides(get_experiment(args.name, args.quick), dict(args.grid_set))
    except ValueError as exc:
        raise ValueError(f"--grid-set: {exc}") from None
    _check_last_seed(args.seed, args.repeats or exp.repeats)
    out = args.out or default_report_dir(args.name, args.quick)
    check_report_dir(out, args.name, args.quick)
    if args.data is None:   # where the generated dataset goes, checked before anything runs
        check_output_dir(default_data_dir(exp) if args.data_out is None else args.data_out, "--data-out")
    elif not Path(args.data, "manifest.json").is_file():
        raise ValueError(f"--data must be a gearte dataset directory with a manifest.json, got {args.data!r}")
    if args.scenario is not None and args.data is None:   # before the batch starts and writes its grid
        from cosim.batch import resolve_scenario

        try:
            resolve_scenario(args.scenario)
        except ValueError as exc:
            raise ValueError(f"--scenario: {exc}") from None
    run_experiment(args.name, out, quick=args.quick, data=args.data, workers=args.workers,
                   repeats=args.repeats, epochs=args.epochs, seed=args.seed, scenario=args.scenario,
                   threads=args.threads, data_out=args.data_out,
                   grid_overrides=dict(args.grid_set) or None, jobs=args.jobs,
                   noise_reference=args.noise_reference, log=lambda msg: print(msg, flush=True))
    return 0


COMMANDS = {"train": cmd_train, "evaluate": cmd_evaluate, "predict": cmd_predict,
            "experiment": cmd_experiment, "monitor": cmd_monitor}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prog = f"gear-classify {args.command}" + (f" {args.monitor_command}" if args.command == "monitor" else "")
    configure_logging(prog)
    # model and monitor writes are atomic: a Ctrl-C leaves nothing half-written
    return run_command(prog, lambda: COMMANDS[args.command](args))


if __name__ == "__main__":
    sys.exit(main())
