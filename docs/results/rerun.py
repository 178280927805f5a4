#!/usr/bin/env python3
"""Rerun every docs/results folder from nothing, with the commands of docs/results/README.md.

    python docs/results/rerun.py [--only FOLDER[,FOLDER...]] [--dry-run]

Run from the checkout (with the project's venv active or its ``bin`` on ``PATH``). The commands are
read from the "Commands" table of ``docs/results/README.md`` (the one place they are written), in the
table's order (a later row may read an earlier row's dataset or page: ``table5-150-epochs/`` reads
``gearte-data/table5``; ``unseen-gear/``'s report quotes ``table6-by-specimen/``'s accuracies; the
confirmation writes into ``unseen-gear/``). From nothing means no dataset
to resume and no cached CNN: the generated datasets live in ``gearte-data/`` (unseen-gear's CNN cache
in its own folder, removed with it), so it refuses to start while that folder holds anything, unless
``--remove-datasets`` removes it first (or run it in a fresh clone). For each row it removes the
row's folder (or file) under ``docs/results``, runs the command and prints its wall time. It stops at
the first command that fails (exit status non-zero), saying which. ``--dry-run`` prints what it would
remove and run.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "docs" / "results" / "README.md"
ROW = re.compile(r"^\| `(?P<target>[^`]+)` \| `(?P<command>[^`]+)` \|")


def commands(readme: Path = README) -> list[tuple[str, str]]:
    """(target, command) of each row of the "Commands" table, in order; target relative to
    docs/results (``unseen-gear/``, ``unseen-gear/confirmation.json``, ``repeatability.json``)."""
    text = readme.read_text(encoding="utf-8")
    start = text.index("## Commands")
    end = text.find("\n## ", start + 1)
    rows = [ROW.match(line) for line in text[start:end if end > 0 else None].splitlines()]
    found = [(m["target"], m["command"]) for m in rows if m]
    if not found:
        raise ValueError(f"{readme}: no command rows in its 'Commands' table")
    return found


DATASETS = ROOT / "gearte-data"


def removals(target: str) -> list[Path]:
    """What a rerun of `target` removes under docs/results first: its folder, or its file (a file in a
    row's folder, the confirmation, was removed with that folder's row)."""
    path = ROOT / "docs" / "results" / target
    return [] if "/" in target.rstrip("/") else [path]


def _remove(path: Path, dry_run: bool) -> None:
    if path.exists() or path.is_symlink():
        print(f"remove {path.relative_to(ROOT)}", flush=True)
        if not dry_run:
            shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    ap.add_argument("--only", default=None, help="comma-separated targets of the table (default: all)")
    ap.add_argument("--dry-run", action="store_true", help="print what would be removed and run")
    ap.add_argument("--remove-datasets", action="store_true",
                    help="remove gearte-data/ (every generated dataset and cached CNN) first")
    args = ap.parse_args(argv)
    rows = commands()
    if args.only:
        wanted = [w.strip() for w in args.only.split(",") if w.strip()]
        unknown = [w for w in wanted if w not in {t for t, _ in rows}]
        if unknown:
            ap.error(f"--only must name targets of docs/results/README.md's table "
                     f"({', '.join(t for t, _ in rows)}), got {', '.join(unknown)}")
        rows = [(t, c) for t, c in rows if t in wanted]
    if DATASETS.exists() and any(DATASETS.iterdir()):
        if not args.remove_datasets:
            ap.error(f"{DATASETS.relative_to(ROOT)}/ holds datasets a rerun would resume (not from nothing): "
                     f"give --remove-datasets, or run in a fresh clone")
        _remove(DATASETS, args.dry_run)
    total = time.perf_counter()
    for target, command in rows:
        for path in removals(target):
            _remove(path, args.dry_run)
        print(f"run    {command}", flush=True)
        if args.dry_run:
            continue
        t0 = time.perf_counter()
        rc = subprocess.run(command, shell=True, cwd=ROOT).returncode
        print(f"{target}: exit {rc} after {(time.perf_counter() - t0) / 60:.1f} min", flush=True)
        if rc:
            print(f"stopped: {target} failed (exit {rc})", file=sys.stderr)
            return 1
    if not args.dry_run:
        print(f"all {len(rows)} done in {(time.perf_counter() - total) / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
