"""Benchmark: one pinion revolution of mesh stiffness at 200 points per mesh (3800 points, table2).

For healthy and each fault kind: the median wall time of the fast path (cumulative Gauss-Legendre),
and, measured in the same run, the slow exact path (``scipy.integrate.quad`` at every contact
position of the revolution). Ends with one JSON line.

    python benchmarks/stiffness.py [--repeats 25] [--exact-repeats 1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from gearte_physics.faults import parse_fault
from gearte_physics.presets import get_preset
from gearte_physics.stiffness import mesh_stiffness

CASES = {
    "healthy": "healthy",
    "crack": "crack:50@3",
    "broken": "broken@3",
    "pitting": "pitting:80@3",
    "double_crack": "double-crack:50@3",
}


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=25)
    ap.add_argument("--exact-repeats", type=int, default=1)
    ap.add_argument("--points-per-mesh", type=int, default=200)
    args = ap.parse_args(argv)
    preset = get_preset("table2")
    pair, ppm = preset.pair, args.points_per_mesh
    n = pair.pinion.teeth * ppm
    result = {"preset": preset.name, "points_per_revolution": n, "points_per_mesh": ppm}
    print(f"mesh stiffness, preset {preset.name}, {n} points per revolution")
    print(f"{'case':<14}{'fast ms':>10}{'exact ms':>12}{'speedup':>10}")
    speedups = []
    for name, spec in CASES.items():
        faults = parse_fault(spec, preset)
        mesh_stiffness(pair, faults, ppm)  # warm-up (imports, section cache)
        fast = median_ms(lambda: mesh_stiffness(pair, faults, ppm), args.repeats)
        exact = median_ms(lambda: mesh_stiffness(pair, faults, ppm, method="exact"), args.exact_repeats)
        speedups.append(exact / fast)
        result[f"revolution_ms_{name}"] = round(fast, 4)
        result[f"exact_ms_{name}"] = round(exact, 2)
        print(f"{name:<14}{fast:>10.3f}{exact:>12.1f}{exact / fast:>10.0f}")
    result["speedup_vs_exact"] = round(result["exact_ms_healthy"] / result["revolution_ms_healthy"], 1)
    result["speedup_vs_exact_min_over_faults"] = round(min(speedups), 1)
    result["target_ms"] = 5.0
    result["meets_target"] = max(result[f"revolution_ms_{k}"] for k in CASES) < 5.0
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
