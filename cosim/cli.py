"""`gear-cosim`: the command line of the co-simulation side. A thin layer: each subcommand lives in
its own module, which provides `add_parser(subparsers)` and a `run(args) -> int`."""

from __future__ import annotations

import argparse
import importlib
import sys

from cosim.outpaths import INTERRUPTED_NOTHING_HALF_WRITTEN, configure_logging, run_command

DESCRIPTION = ("The co-simulation side of gearte: mesh stiffness, one rig run, batches of rig runs "
               "into a dataset, the FMUs, and a demo.")

# subcommand name -> module implementing add_parser(subparsers) and run(args)
SUBCOMMANDS = {
    "stiffness": "cosim.stiffness_cli",
    "simulate": "cosim.simulate_cli",
    "batch": "cosim.batch_cli",
    "demo": "cosim.demo",
    "build-fmu": "cosim.build_fmu_cli",
    "import": "cosim.import_cli",
}


#: what Ctrl-C leaves behind, by subcommand (every write is atomic: nothing is half-written)
INTERRUPTED = {
    "batch": "interrupted (Ctrl-C): the finished scenarios and the manifest are kept; rerun the same "
             "command to resume",
    None: INTERRUPTED_NOTHING_HALF_WRITTEN,
}


def build_parser() -> argparse.ArgumentParser:
    from cosim import __version__

    from cosim.outpaths import OneLineParser

    parser = OneLineParser(prog="gear-cosim", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"gear-cosim (gearte) {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module_name in SUBCOMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:  # a subcommand whose module is not there yet
            if exc.name != module_name:
                raise
            continue
        p = module.add_parser(sub)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(f"gear-cosim {args.command}")   # the packages' notices (e.g. a first FMU build) on stderr
    return run_command(f"gear-cosim {args.command}", lambda: args._run(args),
                       INTERRUPTED.get(args.command, INTERRUPTED[None]))


if __name__ == "__main__":
    sys.exit(main())
