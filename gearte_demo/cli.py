"""`gearte-demo`: the whole chain on built-in defaults (see :mod:`gearte_demo`)."""

from __future__ import annotations

import argparse
import inspect
import json
import sys
import time
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    from cosim.demo import add_arguments
    from cosim.outpaths import OneLineParser

    from gearte_demo import __version__

    p = OneLineParser(
        prog="gearte-demo",
        description="Run the end-to-end demo: build the FMUs, run the rig for five fault classes into a "
                    "dataset, plot and summarise it, then let the 1D-CNN diagnose the faults from "
                    "transmission error and from vibration.")
    p.add_argument("--version", action="version", version=f"gearte-demo (gearte) {__version__}")
    add_arguments(p)
    p.add_argument("--no-classifier", action="store_true",
                   help="Skip the CNN's TE-against-vibration step (the baseline comparison still runs).")
    return p


def baseline_step(dataset_dir: Path, cnn: dict | None = None) -> dict:
    """`classifier.demo.baseline_compare` (numpy/scipy only: runs without torch), printed with the
    closing comparison (`classifier.demo.conclusion`, with the CNN's result when it ran)."""
    from classifier.demo import baseline_compare, baseline_table, conclusion

    print("\nbaseline: every recording against the healthy repeats of its own pinion and mounting ...",
          flush=True)
    res = baseline_compare(dataset_dir)
    for line in baseline_table(res):
        print(f"  {line}")
    res["conclusion"] = conclusion(res, cnn)
    print(f"  (the comparison took {res['seconds']:.1f} s)\n\n{res['conclusion']}")
    return res


def classifier_step(dataset_dir: Path, split: str = "blocked", gears: str = "") -> dict | None:
    """Run `classifier.demo.quick_compare` (with ``split``) if the classifier (torch) is installed."""
    try:
        import torch  # noqa: F401
    except ImportError:
        print("\nclassifier step skipped: torch is not installed (pip install '.[ml]' adds it)")
        return None
    from classifier.demo import quick_compare

    t0 = time.perf_counter()
    print(f"\nclassifier: quick TE-against-vibration 1D-CNN run on {gears or 'the demo dataset'}, "
          f"{split} split ...", flush=True)
    params = inspect.signature(quick_compare).parameters
    kwargs = {"log": lambda msg: print(f"  {msg}", flush=True)} if "log" in params else {}
    if "split" in params:
        kwargs["split"] = split
    res = quick_compare(str(dataset_dir), **kwargs)
    wall = time.perf_counter() - t0
    split = res.get("split", "?")
    what = {"by-specimen": "trained on one pinion of each class, tested on another",
            "blocked": "each recording cut in time: train, validation, test blocks"}.get(split, "")
    print(f"TE against vibration{' on ' + gears if gears else ''}: test accuracy, split used: {split}"
          f"{' (' + what + ')' if what else ''}, {wall:.0f} s:")
    for role, name in (("te", "TE"), ("vibration", "vibration")):
        info = res.get(role) if isinstance(res.get(role), dict) else {}
        acc = res.get(f"{role}_accuracy", info.get("accuracy"))
        if acc is None:
            continue
        print(f"  {name:<10} ({info.get('signal', role)}): {float(acc):.1f} %")  # percent
    return res


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from cosim.outpaths import configure_logging, run_command

    configure_logging("gearte-demo")   # the packages' notices (a first FMU build, training) on stderr
    # bad input one line and exit 2, a failed run or a refused write 1, Ctrl-C 130, as gear-cosim's commands
    return run_command("gearte-demo", lambda: run(args))


def run(args: argparse.Namespace) -> int:
    """The co-simulation demo (`cosim.demo.run_cosim`), then the classifier's and the baseline's diagnosis."""
    from cosim.demo import run_cosim

    t0 = time.perf_counter()
    rc, out = run_cosim(args)
    if rc == 0:
        from cosim.dataset import atomic_write_bytes

        res = None
        if not args.no_classifier:
            res = classifier_step(out / "dataset", split=getattr(args, "demo_split", "blocked"),
                                  gears=getattr(args, "demo_gears", ""))
        if res is not None:
            atomic_write_bytes(out / "classifier.json",
                               (json.dumps(res, indent=1, default=str) + "\n").encode())
        diag = baseline_step(out / "dataset", res)
        atomic_write_bytes(out / "diagnosis.json", (json.dumps(diag, indent=1) + "\n").encode())
    print(f"\ndemo done in {time.perf_counter() - t0:.1f} s; outputs in {out}/")
    return rc


if __name__ == "__main__":
    sys.exit(main())
