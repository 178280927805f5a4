"""`gear-cosim stiffness`: mesh stiffness of a preset pair over one pinion revolution, to CSV and PNG.

    gear-cosim stiffness --preset table2 --fault crack:50@3 --points-per-mesh 200 --csv k.csv --plot k.png

The CSV's first two columns are exactly ``pinion_angle_rad,k_total_N_per_m`` (then per-pair columns),
Z1 x points-per-mesh rows, endpoint excluded; angle 0 is the instant the pair of pinion tooth 0 enters
contact. ``--plot`` draws healthy against the chosen fault, like the paper's Figures 5, 7 and 10.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

CSV_COLUMNS = ("pinion_angle_rad", "k_total_N_per_m", "k_pair0_N_per_m", "k_pair1_N_per_m",
               "pinion_tooth0", "pinion_tooth1")


def add_parser(subparsers) -> argparse.ArgumentParser:
    from gearte_physics.presets import PRESET_NAMES

    p = subparsers.add_parser(
        "stiffness", help="mesh stiffness over one pinion revolution (CSV, PNG)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="fault grammar: healthy | crack:<pct> | pitting:<30|50|80> | broken | "
               "double-crack:<pct>, each with optional @<tooth> (default 0); with --preset rig the bare "
               "words crack, pitting, double-crack, broken are the rig's physical faults. "
               "--fault-file takes the JSON schema of docs/faults.md.")
    p.add_argument("--preset", default="table2", choices=PRESET_NAMES, help="gear pair (default table2)")
    p.add_argument("--fault", default="healthy", help="fault spec (default healthy)")
    p.add_argument("--fault-file", type=Path, default=None,
                   help="JSON file with per-tooth faults in physical units (overrides --fault)")
    p.add_argument("--points-per-mesh", type=int, default=200, help="samples per mesh period (default 200)")
    p.add_argument("--csv", type=Path, default=None, help="write the revolution to this CSV file")
    p.add_argument("--plot", type=Path, default=None, help="write a PNG of healthy vs the fault")
    return p


def _faults(args, preset):
    from gearte_physics.faults import parse_fault

    if args.fault_file is not None:
        try:
            obj = json.loads(Path(args.fault_file).read_text())
        except OSError as exc:
            raise ValueError(f"fault-file must be a readable file, got {str(args.fault_file)!r} ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"fault-file must be valid JSON, got {str(args.fault_file)!r} ({exc.msg})") from None
        if isinstance(obj, dict) and "label" not in obj:
            obj["label"] = Path(args.fault_file).stem
        return parse_fault(obj, preset=preset)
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

    if args.points_per_mesh < 4:
        raise ValueError(f"points-per-mesh must be an integer >= 4, got {args.points_per_mesh}")
    preset = get_preset(args.preset)
    faults = _faults(args, preset)
    ms = mesh_stiffness(preset.pair, faults, points_per_mesh=args.points_per_mesh)
    healthy = ms if faults.is_healthy else mesh_stiffness(preset.pair, FaultSet(()), args.points_per_mesh)
    k = ms.k_total_N_per_m
    print(f"{preset.name} {faults.label}: contact ratio {preset.pair.contact_ratio:.4f}, "
          f"{k.size} points, k_min {k.min():.4e} N/m, k_max {k.max():.4e} N/m, "
          f"mean {k.mean():.4e} N/m (healthy mean {healthy.k_total_N_per_m.mean():.4e})")
    if args.csv is not None:
        write_csv(args.csv, ms)
        print(f"wrote {args.csv}")
    if args.plot is not None:
        plot_stiffness(args.plot, healthy, ms,
                       f"TVMS, preset {preset.name}: healthy vs {faults.label}")
        print(f"wrote {args.plot}")
    return 0
