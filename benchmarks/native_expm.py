#!/usr/bin/env python3
"""The exact stepper's transition tables in C (gearte_physics/_kernel/exact_step.c) against numpy.

    python benchmarks/native_expm.py [--rounds R]

On one block of nodes of a real model's tables (the rig at grade 7 with the two-way housing chain:
37 states, 84 nodes; and the rig without housing: 21 states), the same balanced matrices go through
``Tables._levels`` (numpy: expm_batch's 14 Horner products and its squarings, then the level
squarings, by ``np.matmul``) and through ``ge_levels`` (the C library, its own small-matrix product)
in this one process, rounds alternating; each figure is the fastest round. The C library is the
test build (``binaries/linux64/libgearte_stiffness.so``, -O3, no -march: SSE2, what a shipped binary gets).

Ends with one JSON line: per case the time per block of both, and their ratio numpy / C.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

from gearte_native import HERE  # noqa: E402
from gearte_physics.dynamics import GearPairParameters  # noqa: E402
from gearte_physics.exact_step import N_LEVELS, Tables  # noqa: E402
from gearte_physics.mesh_model import FULL  # noqa: E402

f64p = ctypes.POINTER(ctypes.c_double)
CASES = {
    "rig_grade7_housing": dict(mu=0.05, accuracy_grade=7, observer="housing"),
    "rig": dict(mu=0.05),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args(argv)
    lib = ctypes.CDLL(str(HERE / "binaries" / "linux64" / "libgearte_stiffness.so"))
    lib.ge_levels.argtypes = [f64p, ctypes.c_size_t, ctypes.c_int, ctypes.c_double, f64p, ctypes.POINTER(f64p), f64p]
    result = {}
    for name, kw in CASES.items():
        t = Tables(GearPairParameters.from_preset("rig", "healthy", **kw).model, 1e-4, config=FULL)
        g = t.blocks[0]
        t.ensure(g)
        a, b = t.off[g], t.off[g] + t.m[g] + 1
        abal = np.ascontiguousarray(t.A[a:b] * t._srow * t._scol)
        batch, n = abal.shape[0], abal.shape[1]
        unscale = np.ascontiguousarray(t._unscale)
        levels = [np.zeros_like(abal) for _ in range(N_LEVELS)]
        ptrs = (f64p * N_LEVELS)(*[lv.ctypes.data_as(f64p) for lv in levels])
        work = np.zeros(4 * abal.size + n * n)
        best_py = best_c = float("inf")
        for _ in range(args.rounds):
            t0 = time.perf_counter()
            t._levels(abal)
            best_py = min(best_py, time.perf_counter() - t0)
            t0 = time.perf_counter()
            lib.ge_levels(abal.ctypes.data_as(f64p), batch, n, t._tq, unscale.ctypes.data_as(f64p), ptrs,
                          work.ctypes.data_as(f64p))
            best_c = min(best_c, time.perf_counter() - t0)
        result[name] = {"states": n, "nodes": batch, "numpy_ms": round(best_py * 1e3, 3),
                        "c_ms": round(best_c * 1e3, 3), "ratio_numpy_over_c": round(best_py / best_c, 2)}
        print(f"{name}: {n} states x {batch} nodes: numpy {best_py * 1e3:.2f} ms, C {best_c * 1e3:.2f} ms "
              f"(numpy / C = {best_py / best_c:.2f})")
    print(json.dumps({"benchmark": "native_expm", "cases": result}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
