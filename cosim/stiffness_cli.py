"""`gear-cosim stiffness`: mesh stiffness of a preset pair over one pinion revolution, to CSV and PNG.

    gear-cosim stiffness --preset table2 --fault crack:50@3 --points-per-mesh 200 --csv k.csv --plot k.png

The CSV's first two columns are exactly ``pinion_angle_rad,k_total_N_per_m`` (then per-pair columns),
Z1 x points-per-mesh rows, endpoint excluded; angle 0 is the instant the pair of pinion tooth 0 enters
contact. ``--plot`` draws healthy against the chosen fault, like the paper's Figures 5, 7 and 10.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from cosim import doc_url

#: the largest --points-per-mesh (Z1 x this many rows; 20,000 is far beyond a converged curve)
MAX_POINTS_PER_MESH = 20_000

CSV_COLUMNS = ("pinion_angle_rad", "k_total_N_per_m", "k_pair0_N_per_m", "k_pair1_N_per_m",
               "pinion_tooth0", "pinion_tooth1")


def add_parser(subparsers) -> argparse.ArgumentParser:
    from gearte_physics.presets import PRESET_NAMES

    from cosim.limits import integer_option

    p = subparsers.add_parser(
        "stiffness", help="Compute the mesh stiffness over one pinion revolution (CSV, PNG).",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="fault grammar: healthy | crack:<pct> | pitting:<30|50|80> | broken | "
               "double-crack:<pct>, each with optional @<tooth> (default 0); with --preset rig the bare "
               "words crack, pitting, double-crack, broken are the rig's physical faults. "
               f"--fault-file takes the JSON schema of {doc_url('faults.md')}.")
    p.add_argument("--preset", default="table2", choices=PRESET_NAMES, help="gear pair (default table2)")
    p.add_argument("--fault", default="healthy", help="fault spec (default healthy)")
    p.add_argument("--fault-file", default=None,
                   help="JSON file with per-tooth faults in physical units (overrides --fault)")
    p.add_argument("--points-per-mesh",
                   type=integer_option("--points-per-mesh", f"in [4, {MAX_POINTS_PER_MESH}]"), default=200,
                   help=f"samples per mesh period, 4 to {MAX_POINTS_PER_MESH} (default 200)")
    p.add_argument("--csv", default=None, help="write the revolution to this CSV file")
    p.add_argument("--plot", default=None,
                   help="write a figure of healthy vs the fault; its format is its extension (.png, .pdf, .svg, ...)")
    return p


def _faults(args, preset):
    """The FaultSet of --fault-file (when given) or --fault on `preset`; a bad one refused naming its option."""
    from gearte_physics.faults import parse_fault

    from cosim.limits import fault_json_problem, fault_problem, load_fault_json
    from cosim.outpaths import refuse_empty_path

    if args.fault_file is not None:
        refuse_empty_path(args.fault_file, "--fault-file")
        shown = repr(args.fault_file)
        try:
            text = Path(args.fault_file).read_text(encoding="utf-8-sig")   # a BOM (Notepad) is no part of the JSON
        except OSError as exc:
            raise ValueError(f"--fault-file must be a readable file, got {shown} ({exc.strerror})") from None
        except UnicodeDecodeError:
            raise ValueError(f"--fault-file must be JSON text (UTF-8), got {shown}") from None
        obj, why = load_fault_json(text, f"--fault-file {args.fault_file}")
        if why:
            raise ValueError(why)
        # refused as `cosim.limits.fault_json_problem` tells it (a value of the wrong type or a missing
        # key named by its place, a range in mm), on the file as written, before its label is added
        why = fault_json_problem(obj, preset.name, f"--fault-file {args.fault_file}")
        if why:
            raise ValueError(why)
        if "label" not in obj:
            obj["label"] = Path(args.fault_file).stem
        return parse_fault(obj, preset=preset)
    why = fault_problem(args.fault, preset.name, "--fault")
    if why:
        raise ValueError(why)
    return parse_fault(args.fault, preset=preset)


def write_csv(path: Path, ms) -> None:
    """Write a :class:`MeshStiffness` as CSV (columns :data:`CSV_COLUMNS`)."""
    data = np.column_stack([ms.theta_rad, ms.k_total_N_per_m, ms.k_pair_N_per_m[:, 0],
                            ms.k_pair_N_per_m[:, 1], ms.pinion_tooth[:, 0], ms.pinion_tooth[:, 1]])
    fmt = ["%.10e", "%.10e", "%.10e", "%.10e", "%d", "%d"]
    np.savetxt(path, data, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt=fmt)


def plot_stiffness(path: Path, healthy, faulty, title: str) -> None:
    """PNG of the total mesh stiffness over one revolution, healthy vs faulty (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.6), dpi=120)
    deg = np.degrees(healthy.theta_rad)
    ax.plot(deg, healthy.k_total_N_per_m, color="0.35", lw=1.0, label="healthy")
    if faulty is not healthy:
        ax.plot(np.degrees(faulty.theta_rad), faulty.k_total_N_per_m, color="C3", lw=1.0,
                label=faulty.fault_label)
    ax.set_xlabel("pinion angle (deg)")
    ax.set_ylabel("mesh stiffness (N/m)")
    ax.set_xlim(0, 360)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run(args) -> int:
    from gearte_physics.faults import FaultSet
    from gearte_physics.presets import get_preset
    from gearte_physics.stiffness import mesh_stiffness

    from cosim.outpaths import check_output_file, refuse_output_onto_input

    if not 4 <= args.points_per_mesh <= MAX_POINTS_PER_MESH:
        raise ValueError(f"--points-per-mesh must be an integer in [4, {MAX_POINTS_PER_MESH}], "
                         f"got {args.points_per_mesh}")
    for option, path in (("--csv", args.csv), ("--plot", args.plot)):
        if path is not None:
            check_output_file(path, option)
            refuse_output_onto_input(path, option, {"--fault-file": args.fault_file})
    if args.plot is not None:   # its own file and its format, before the CSV is written
        from cosim.plots import check_plot_path

        check_plot_path(args.plot, "--plot", {"--csv file": args.csv})
    preset = get_preset(args.preset)
    faults = _faults(args, preset)
    ms = mesh_stiffness(preset.pair, faults, points_per_mesh=args.points_per_mesh)
    healthy = ms if faults.is_healthy else mesh_stiffness(preset.pair, FaultSet(()), args.points_per_mesh)
    k = ms.k_total_N_per_m
    print(f"{preset.name} {faults.label}: contact ratio {preset.pair.contact_ratio:.4f}, "
          f"{k.size} points, k_min {k.min():.4e} N/m, k_max {k.max():.4e} N/m, "
          f"mean {k.mean():.4e} N/m (healthy mean {healthy.k_total_N_per_m.mean():.4e})")
    if args.csv is not None:
        import io

        from cosim.dataset import atomic_write_bytes

        buf = io.StringIO()
        write_csv(buf, ms)
        atomic_write_bytes(args.csv, buf.getvalue().encode())
        print(f"wrote {args.csv}")
    if args.plot is not None:
        plot_stiffness(args.plot, healthy, ms,
                       f"TVMS, preset {preset.name}: healthy vs {faults.label}")
        print(f"wrote {args.plot}")
    return 0
