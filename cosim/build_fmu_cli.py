"""`gear-cosim build-fmu [--out DIR] [--force] [--native]`: build the rig's FMUs and GearRig.ssp.

Without --native, the pythonfmu set (the Python definition of the model); without --out, into this
version's per-user cache (`cosim.fmus`), where `simulate`, `batch` and `demo` look for the build they
run (`--fmu-build`; the native set by default); with --out, into DIR (then pass `--fmu-dir DIR` or set
GEARTE_FMU_DIR).

With --native: the native FMU set (`cosim.fmus`, build "native"): the native C builds that exist
(`gearte_native.MODELS`; no Python in the process), the pythonfmu build of the others
(`gearte_native.NOT_YET_NATIVE`: the command says so in one line each), and GearRig.ssp over that
set; without --out into this version's native cache, where `simulate --fmu-build native` and a
batch with ``fmu_build = "native"`` find it.

Either way GearRig.fmu is written beside GearRig.ssp: the rig as one FMU over the same three FMUs
(`cosim.rig_fmu`; linux64).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "build-fmu", help="Build the rig's FMUs and GearRig.ssp (done on demand otherwise).",
        description="Build GearPair.fmu, ServoMotor.fmu, PowderBrake.fmu, GearRig.ssp and GearRig.fmu: the "
                    "pythonfmu set, or with --native the native set (compiled from C; what simulate, batch "
                    "and demo run by default). Without --out they go into this version's per-user cache, "
                    "where simulate, batch and demo find them; they are built there on first use anyway.")
    p.add_argument("--out", default=None,
                   help="Folder to build into (default: the per-user cache; GEARTE_CACHE_DIR moves it).")
    p.add_argument("--force", action="store_true", help="Rebuild even if the sources are unchanged.")
    p.add_argument("--native", action="store_true",
                   help="Build the native FMU set: the FMUs compiled from C (linux64 and win64 binaries, "
                        "no Python needed; a model without a native build would be the pythonfmu one, named in one line), "
                        "into the native cache (what --fmu-build native runs) or --out.")
    return p


def _run_native(out: Path | None, force: bool) -> int:
    import gearte_build
    import gearte_native

    from cosim import fmus

    for name in (s.name for s in gearte_build.SLAVES):
        if name in gearte_native.NOT_YET_NATIVE:
            print(f"{name}: the native {name} is not yet available; the pythonfmu {name}.fmu is used "
                  f"(it needs Python with numpy and scipy in the host process)")
    if out is None and not force:
        folder = fmus.ensure_cached(build="native")   # logs the one-line notice when it builds
        paths = {s.name: folder / f"{s.name}.fmu" for s in gearte_build.SLAVES}
        paths["GearRig"] = folder / "GearRig.ssp"
    else:
        folder = out if out is not None else fmus.cached_fmu_dir("native")
        fmus.logger.info(fmus.building_notice(folder, cache=out is None, build="native"))
        paths = fmus.build_fmus(folder, force=force, build="native")
        if out is None:   # the cache folder, complete again
            (folder / fmus._COMPLETE).write_text(fmus.version_key("native") + "\n")
    for name in ["GearPair", "ServoMotor", "PowderBrake", "GearRig"]:
        kind = "native" if name in gearte_native.MODELS else ("SSP" if name == "GearRig" else "pythonfmu")
        print(f"{name}: {Path(paths[name]).absolute()} ({kind})")
    _print_rig_fmu(Path(paths["GearRig"]).parent)
    return 0


def _print_rig_fmu(folder: Path) -> None:
    from cosim.rig_fmu import FMU_NAME

    if (folder / FMU_NAME).is_file():
        print(f"GearRig: {(folder / FMU_NAME).absolute()} (the rig as one FMU over these three)")


def run(args: argparse.Namespace) -> int:
    from cosim import fmus

    if args.native:
        from cosim.outpaths import check_output_dir

        return _run_native(check_output_dir(args.out, "--out") if args.out is not None else None, args.force)

    if args.out is None and not args.force:
        folder = fmus.ensure_cached(build="pythonfmu")   # logs the one-line notice when it builds
        print(f"FMUs and {folder / 'GearRig.ssp'} ready in {folder}")
        return 0
    from cosim.outpaths import check_output_dir

    out = check_output_dir(args.out, "--out") if args.out is not None else fmus.cached_fmu_dir("pythonfmu")
    if args.force or not fmus.up_to_date(out):
        fmus.logger.info(fmus.building_notice(out, cache=args.out is None))
    # a full disk or an unwritable file is an OSError naming the file (one line, exit 1, from the
    # CLI's run_command); nothing partial is left in `out`
    for name, path in fmus.build_fmus(out, force=args.force).items():
        print(f"{name}: {Path(path).absolute()}")   # every line absolute (build_fmus gives the SSP as out/...)
    _print_rig_fmu(Path(out))
    return 0
