"""`gear-cosim build-fmu [--out DIR] [--force] [--native]`: build the rig's FMUs and GearRig.ssp.

Without --out, into this version's per-user cache (`cosim.fmus`), where `simulate`, `batch` and
`demo` look for them; with --out, into DIR (then pass `--fmu-dir DIR` or set GEARTE_FMU_DIR).

With --native (needs --out): the native C builds that exist (`gearte_native.MODELS`: ServoMotor,
PowderBrake; no Python in the process), the pythonfmu build of the others (GearPair: its native build
does not exist yet, and the command says so in one line), and GearRig.ssp over that set.

Either way GearRig.fmu is written beside GearRig.ssp: the rig as one FMU over the same three FMUs
(`cosim.rig_fmu`; linux64).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "build-fmu", help="Build the rig's FMUs and GearRig.ssp (done on demand otherwise).",
        description="Build GearPair.fmu, ServoMotor.fmu, PowderBrake.fmu and GearRig.ssp. Without --out "
                    "they go into this version's per-user cache, where simulate, batch and demo find "
                    "them; they are built there on first use anyway.")
    p.add_argument("--out", default=None,
                   help="Folder to build into (default: the per-user cache; GEARTE_CACHE_DIR moves it).")
    p.add_argument("--force", action="store_true", help="Rebuild even if the sources are unchanged.")
    p.add_argument("--native", action="store_true",
                   help="Build the native C FMUs that exist (ServoMotor, PowderBrake: linux64 and win64 "
                        "binaries, no Python needed); GearPair stays the pythonfmu build. Needs --out.")
    return p


def _run_native(out) -> int:
    import gearte_build
    import gearte_native
    from gearte_native import package

    from cosim.rig_fmu import build_next_to_ssp
    from cosim.ssp import build_ssp

    paths = package.build_native_fmus(out)
    others = [s.name for s in gearte_build.SLAVES if s.name not in paths]
    for name in others:
        if name in gearte_native.NOT_YET_NATIVE:
            print(f"{name}: the native {name} is not yet available; the pythonfmu {name}.fmu is used "
                  f"(it needs Python with numpy and scipy in the host process)")
    paths.update(gearte_build.build_all(out, only=others))
    paths["GearRig"] = Path(build_ssp(out))
    rig_fmu = build_next_to_ssp(out)
    for name in ["GearPair", "ServoMotor", "PowderBrake", "GearRig"]:
        kind = "native" if name in gearte_native.MODELS else ("SSP" if name == "GearRig" else "pythonfmu")
        print(f"{name}: {paths[name]} ({kind})")
    if rig_fmu is not None:
        print(f"GearRig: {rig_fmu} (the rig as one FMU over these three)")
    return 0


def run(args: argparse.Namespace) -> int:
    from cosim import fmus

    if args.native:
        if args.out is None:
            raise ValueError("--native needs --out DIR (the per-user cache holds the pythonfmu FMUs that "
                             "simulate, batch and demo run)")
        from cosim.outpaths import check_output_dir

        return _run_native(check_output_dir(args.out, "--out"))

    if args.out is None and not args.force:
        folder = fmus.ensure_cached()   # logs the one-line notice when it builds
        print(f"FMUs and {folder / 'GearRig.ssp'} ready in {folder}")
        return 0
    from cosim.outpaths import check_output_dir

    out = check_output_dir(args.out, "--out") if args.out is not None else fmus.cached_fmu_dir()
    if args.force or not fmus.up_to_date(out):
        fmus.logger.info(fmus.building_notice(out, cache=args.out is None))
    # a full disk or an unwritable file is an OSError naming the file (one line, exit 1, from the
    # CLI's run_command); nothing partial is left in `out`
    for name, path in fmus.build_fmus(out, force=args.force).items():
        print(f"{name}: {path}")
    if (Path(out) / "GearRig.fmu").is_file():
        print(f"GearRig: {Path(out) / 'GearRig.fmu'} (the rig as one FMU)")
    return 0
