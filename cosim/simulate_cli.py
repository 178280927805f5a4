"""`gear-cosim simulate`: one rig run to CSV (and a Figure-24-like PNG).

    gear-cosim simulate --preset rig --fault crack --speed-rpm 600 --load-nm 10 --duration 1.0 \\
        --out run.csv [--plot run.png]

The CSV has one header row: `time_s`, every channel `cosim.rig.simulate_rig` recorded (the FMU
output names of docs/architecture.md, plus `tau_in`, `tau_load`), then the encoder channels
`encoder_in_counts`, `encoder_out_counts`, `te_count_rad`, `te_timed_rad` (cosim.sensors; TE = theta_in Z1/Z2 - theta_out), and `a_housing` when the GearPair FMU has it. Units are in the sidecar
`<out stem>.units.json` ({"units": {column: unit}, "params": {...}, "fs_hz": ..., "fmu_build": "native" or
"pythonfmu" (the FMU build that ran, `--fmu-build`), "channel_range":
{"a_housing": [-487.8.., 487.8..]} (the accelerometer's range in m/s²; the column itself is not
clipped) and "clipped_fraction": {"a_housing": fraction of the column's samples with v <= lo or
v >= hi}, both null without a_housing}). The
accelerometer's 10.24 kHz channel is on another time base and is not in the CSV (use
`gear-cosim batch` for a dataset with every channel).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from cosim import doc_url

#: how the CSV writes a real column (10 significant digits)
REAL_FORMAT = "%.10g"


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("simulate", help="Run the rig once and write a CSV (and a PNG).",
                              description=__doc__.split("\n")[0].split(": ", 1)[1],
                              epilog=f"The physics of each option (tip relief included): {doc_url('physics.md')}")
    p.add_argument("--preset", default="rig", help="gear preset (default rig)")
    p.add_argument("--fault", default="healthy",
                   help="fault text: healthy, crack, pitting, broken, double-crack, crack:30, ... (default healthy)")
    p.add_argument("--speed-rpm", type=float, default=600.0, help="input shaft speed setpoint, rpm (default 600)")
    p.add_argument("--load-nm", type=float, default=0.0, help="brake torque on the output shaft, N·m (default 0)")
    p.add_argument("--duration", type=float, default=1.0, help="recorded duration, s (default 1.0)")
    p.add_argument("--settle", type=float, default=0.2, help="settle time run first and dropped, s (default 0.2)")
    from cosim.limits import range_text

    p.add_argument("--step", type=float, default=1e-4,
                   help=f"communication step {range_text('step_s')} (default 1e-4 s)")
    p.add_argument("--tip-relief-um", type=float, default=0.0,
                   help="tip relief amount of pinion and gear, µm (default 0: unmodified; physics: 'Tip relief')")
    p.add_argument("--tip-relief-length-mm", type=float, default=0.0,
                   help="roll length of both tip reliefs, mm (default 0: long relief)")
    p.add_argument("--tip-relief-shape", default="linear", help="shape of both tip reliefs: linear (default) or parabolic")
    p.add_argument("--fmu-dir", default=None,
                   help="folder with GearRig.ssp (default: the per-user cache of the FMU build, built on first use)")
    from cosim.fmus import DEFAULT_FMU_BUILD

    p.add_argument("--fmu-build", default=None, metavar="{native,pythonfmu}",
                   help="FMU build to run: native (the FMUs compiled from C, no Python in them) or "
                        f"pythonfmu (default: the --fmu-dir folder's build, else {DEFAULT_FMU_BUILD})")
    p.add_argument("--out", required=True, help="CSV file to write")
    p.add_argument("--plot", default=None,
                   help="figure to write, TE and vibration (Figure 24 style); its format is its extension "
                        "(.png, .pdf, .svg, ...: one matplotlib writes)")
    return p


def units_sidecar_path(csv_path: str | Path) -> Path:
    """`run.csv` -> `run.units.json`."""
    p = Path(csv_path)
    return p.with_name(p.stem + ".units.json")


def run(args: argparse.Namespace) -> int:
    from cosim import dataset as ds
    from cosim import sensors
    from cosim.batch import gear_teeth
    from cosim.rig import simulate_rig

    from cosim.outpaths import check_output_file

    from cosim.batch import run_length_problem
    from cosim.limits import fault_problem, limit_problem, rig_limit_problem

    from cosim.fmus import check_fmu_build

    if args.fmu_build is not None:
        check_fmu_build(args.fmu_build, "--fmu-build")
    for name, key, v in (("--speed-rpm", "speed_rpm", args.speed_rpm), ("--load-nm", "load_Nm", args.load_nm),
                         ("--duration", "duration_s", args.duration), ("--settle", "settle_s", args.settle),
                         ("--step", "step_s", args.step), ("--tip-relief-um", "tip_relief_um", args.tip_relief_um),
                         ("--tip-relief-length-mm", "tip_relief_length_mm", args.tip_relief_length_mm)):
        why = limit_problem(key, v, name)   # the grid's limits (docs/batch.md), one table for both
        if why:
            raise ValueError(why)
    why = run_length_problem(args.duration, args.settle, args.step, ("--duration", "--settle", "--step"))
    if why:
        raise ValueError(why)
    from gearte_physics.presets import PRESET_NAMES

    if args.preset not in PRESET_NAMES:
        raise ValueError(f"--preset must be one of {', '.join(PRESET_NAMES)}, got {args.preset!r}")
    why = rig_limit_problem(args.preset, args.speed_rpm, args.load_nm,
                            {"load_Nm": "--load-nm", "speed_rpm": "--speed-rpm"})
    if why:
        raise ValueError(why)
    why = fault_problem(args.fault, args.preset, "--fault")
    if why:
        raise ValueError(why)
    from cosim.batch import gear_parameters, tip_relief_problem

    from gearte_physics.tip_relief import RELIEF_SHAPES

    if args.tip_relief_shape not in RELIEF_SHAPES:
        raise ValueError(f"--tip-relief-shape must be one of {', '.join(RELIEF_SHAPES)}, got {args.tip_relief_shape!r}")
    why = tip_relief_problem(args.preset, args.tip_relief_um, args.tip_relief_length_mm, args.tip_relief_shape,
                             ("--tip-relief-um", "--tip-relief-length-mm"))
    if why:
        raise ValueError(why)
    relief_keys = {"tip_relief_um": args.tip_relief_um, "tip_relief_length_mm": args.tip_relief_length_mm,
                   "tip_relief_shape": args.tip_relief_shape}
    relief = {k: v for k, v in gear_parameters({"preset": args.preset, "fault": args.fault, "speed_rpm": 1.0,
                                                 "load_Nm": 0.0, "duration_s": 1.0, "seed": 0, **relief_keys}
                                                ).items() if k.startswith("tip_relief")}
    check_output_file(args.out, "--out", create_parent=True)
    check_output_file(units_sidecar_path(args.out), "--out (its units sidecar)", create_parent=True)
    if args.plot is not None:   # its place, its own file and its format, before the run
        from cosim.plots import check_plot_path

        check_output_file(args.plot, "--plot", create_parent=True)
        check_plot_path(args.plot, "--plot", {"--out file": args.out,
                                               "units sidecar of --out": units_sidecar_path(args.out)})
    from cosim.dataset import fault_is_json
    from cosim.fmus import (DEFAULT_FMU_BUILD, FMU_DIR_ENV, JSON_FAULT_BUILD, json_fault_refusal, resolve_fmu_dir,
                            resolved_fmu_build)

    json_fault = fault_is_json(args.fault)
    build_asked = args.fmu_build
    if build_asked is None and args.fmu_dir is None and not os.environ.get(FMU_DIR_ENV) and json_fault:
        build_asked = JSON_FAULT_BUILD   # the native GearPair does not parse the JSON fault form
        print(f"simulate: the fault is given in the JSON form, which only the {JSON_FAULT_BUILD} GearPair parses: "
              f"running the {JSON_FAULT_BUILD} FMUs", file=sys.stderr)
    if build_asked is not None or args.fmu_dir is not None or os.environ.get(FMU_DIR_ENV):
        fmu_dir = resolve_fmu_dir(args.fmu_dir, build=build_asked)   # the build's cache, built on first use
        fmu_build = resolved_fmu_build(fmu_dir, args.fmu_dir)
    else:   # the rig resolves (and builds) the default build's cache itself
        fmu_dir, fmu_build = None, DEFAULT_FMU_BUILD
    why = json_fault_refusal(fmu_build, [args.fault] if json_fault else [],
                             remedy=f"--fmu-build {JSON_FAULT_BUILD}")
    if why:
        raise ValueError(why)
    try:
        out = simulate_rig(preset=args.preset, fault=args.fault, speed_rpm=args.speed_rpm,
                           load_Nm=args.load_nm, duration_s=args.duration, settle_s=args.settle,
                           step_s=args.step, fmu_dir=fmu_dir, **relief)
    except FileNotFoundError as exc:
        raise ValueError(f"--fmu-dir: {exc}") from None
    z1, z2 = gear_teeth(args.preset)
    enc = sensors.encoders(out["theta_in"], out["theta_out"], z1, z2, fs_hz=1.0 / args.step)
    columns = {"time_s": out["time_s"]}
    columns.update({k: v for k, v in out.items() if k != "time_s"})
    for k in ds.ENCODER_CHANNELS:
        columns[k] = enc[k]
    units = {}
    for k in columns:
        units[k] = ds.RIG_CHANNELS[k][1] if k in ds.RIG_CHANNELS else ds.UNITS.get(k, "")

    import io

    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    fmt = ["%d" if np.issubdtype(np.asarray(columns[k]).dtype, np.integer) else REAL_FORMAT for k in names]
    table = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", header=",".join(names), comments="", fmt=fmt)
    ds.atomic_write_bytes(path, buf.getvalue().encode())
    params = {"preset": args.preset, "fault": args.fault, "speed_rpm": args.speed_rpm, "load_Nm": args.load_nm,
              "duration_s": args.duration, "settle_s": args.settle, "step_s": args.step,
              **({k: v for k, v in relief_keys.items()} if relief else {})}
    side = units_sidecar_path(path)
    # the housing acceleration as the paper's accelerometer and DAQ would range it (the CSV keeps it unclipped)
    range_m_per_s2 = sensors.DAQ_RANGE_V / sensors.ACCEL_SENSITIVITY_V_PER_M_PER_S2
    rails = [-range_m_per_s2, range_m_per_s2]
    # counted on the column as written (REAL_FORMAT), so the CSV and channel_range recompute it exactly
    clipped = ({"a_housing": sensors.clipped_fraction(
        np.char.mod(REAL_FORMAT, np.asarray(out["a_housing"], dtype=float)).astype(float), *rails)}
        if "a_housing" in out else None)
    ds.atomic_write_bytes(side, (json.dumps({"units": units, "params": params, "fs_hz": 1.0 / args.step,
                                "columns": names, "z1": z1, "z2": z2, "fmu_build": fmu_build,
                                "encoder_counts_per_rev": sensors.COUNTS_PER_REV,
                                "clipped_fraction": clipped,
                                "channel_range": None if clipped is None else {"a_housing": rails},
                                "accel_range_m_per_s2": range_m_per_s2}, indent=1) + "\n").encode())
    print(f"wrote {path} ({len(table)} rows x {len(names)} columns) and {side}")
    if clipped:
        print(f"a_housing: {100 * clipped['a_housing']:.3f} % of samples at or beyond the accelerometer's "
              f"±{range_m_per_s2:.1f} m/s² (±{sensors.DAQ_RANGE_V:g} V at "
              f"{1e3 * sensors.ACCEL_SENSITIVITY_V_PER_M_PER_S2:g} mV/(m/s²))")

    if args.plot is not None:
        from cosim import plots

        acc = sensors.accelerometer(out["ay_p"], fs_in_hz=1.0 / args.step)
        run_ = {"time_s": out["time_s"], "te": out["TE"] * 1e6,
                "accel_time_s": acc["accel_time_s"], "accel": acc["accel_m_per_s2"]}
        title = (f"{args.preset}, {args.fault}, {args.speed_rpm:g} rpm, {args.load_nm:g} N·m "
                 f"(accelerometer on the pinion housing, line of action)")
        plots.plot_te_vibration({args.fault: run_}, args.plot, te_label="model TE (µm)", title=title)
        print(f"wrote {args.plot}")
    return 0
