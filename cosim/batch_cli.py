"""`gear-cosim batch --grid grid.toml --out DATASET [--workers N] [--scheduler tcp://HOST:PORT]`.

A thin layer over `cosim.batch`: validate the grid, run (or resume) it, print a summary. The grid
format is docs/batch.md, the dataset format docs/dataset.md. Exit status 0 when every scenario is
done, 1 when some failed (their errors are in the manifest), 2 for bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim import doc_url


def add_parser(subparsers) -> argparse.ArgumentParser:
    from cosim.limits import integer_option

    p = subparsers.add_parser(
        "batch", help="Run a grid of rig scenarios into a dataset; rerunning resumes it.",
        description=f"Run a grid of rig scenarios (grid file: {doc_url('batch.md')}) into a dataset "
                    f"(format: {doc_url('dataset.md')}). Rerunning the same command resumes.")
    p.add_argument("--grid", required=True, help="grid TOML file (its keys: see above)")
    p.add_argument("--out", required=True, help="dataset folder (created)")
    p.add_argument("--workers", type=integer_option("--workers", ">= 1"), default=None,
                   help="parallel worker processes (default: number of CPUs); ignored with --scheduler")
    p.add_argument("--scheduler", default=None,
                   help="Dask distributed scheduler address, e.g. tcp://10.0.0.1:8786; the FMUs are shipped "
                        "to the workers, which need only `pip install 'gearte[cosim]'`")
    p.add_argument("--worker-timeout", type=float, default=60.0,
                   help="with --scheduler: seconds to wait for a first worker (default 60)")
    p.add_argument("--connect-timeout", type=float, default=10.0,
                   help="with --scheduler: seconds to try to reach the scheduler (default 10)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder with the FMUs and GearRig.ssp (default: the per-user cache, built on first use)")
    p.add_argument("--fmu-build", default=None, metavar="{native,pythonfmu}",
                   help="FMU build to run: native (the FMUs compiled from C, no Python in them) or "
                        "pythonfmu (default: the grid's fmu_build, else the --fmu-dir folder's build, else "
                        f"{_default_build()}); a dataset made with another build is rerun, not merged")
    p.add_argument("--scenario", default=None, metavar="MODULE:FUNCTION",
                   help="scenario function with simulate_rig's signature (default cosim.rig:simulate_rig; "
                        "cosim.batch:synthetic_rig is a fast analytic stand-in, not the physics)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _default_build() -> str:
    from cosim.fmus import DEFAULT_FMU_BUILD

    return DEFAULT_FMU_BUILD


def run(args: argparse.Namespace) -> int:
    from cosim import batch
    from cosim.fmus import check_fmu_build
    from cosim.limits import shown_number
    from cosim.outpaths import check_output_dir, told_as_option

    check_output_dir(args.out, "--out")   # before anything is read, announced or built
    if args.scheduler is not None:
        batch.check_scheduler_address(args.scheduler)
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    for name, v in (("--worker-timeout", args.worker_timeout), ("--connect-timeout", args.connect_timeout)):
        if not v > 0:
            raise ValueError(f"{name} must be > 0 s, got {shown_number(v)}")
    if args.fmu_build is not None:
        check_fmu_build(args.fmu_build, "--fmu-build")
    try:
        scenarios = batch.load_grid(args.grid)
    except batch.GridError as exc:   # "grid must be ...", "grid g.toml is not valid TOML": told as --grid
        raise batch.GridError(told_as_option(str(exc), {"grid": "--grid"})) from None
    batch.resolve_scenario(args.scenario)   # a bad --scenario is refused before anything is announced
    grid_text = Path(args.grid).read_text()
    why = batch.disk_space_problem(scenarios, args.out, "--out")
    if why:
        raise ValueError(why)
    print(f"gear-cosim batch: {len(scenarios)} scenarios -> {args.out}", flush=True)
    # a progress bar only on a terminal: its \r redraws in a redirected stderr fill the log file
    progress = not args.no_progress and sys.stderr.isatty()
    r = batch.run_batch(scenarios, args.out, workers=args.workers, scheduler=args.scheduler,
                        scenario=args.scenario, fmu_dir=args.fmu_dir, progress=progress,
                        grid_text=grid_text, worker_timeout_s=args.worker_timeout,
                        connect_timeout_s=args.connect_timeout, fmu_build=args.fmu_build)
    print(f"{r.n_done}/{r.n_total} done ({r.n_kept} kept from a previous run), {r.n_failed} failed, "
          f"{r.wall_s:.1f} s; manifest: {Path(args.out) / 'manifest.json'}")
    for e in r.failed:
        print(f"  failed {e['id']}: {e['error']}")
    return 0 if r.n_failed == 0 else 1
