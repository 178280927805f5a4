"""The GearPair's transition tables are bounded in bytes whatever the sequence of step sizes, in both
builds, and the bound never changes a result.

A communication step that is not a multiple of the nominal 1e-4 s ends with a remainder step, and every
distinct remainder has tables of its own (about 5 MB for the blocks one step meets on the rig). Beyond
the bound the least recently used tables not in use leave (the native simulator's GS_TABLE_BOUND_BYTES
per instance, the Python table cache's GEARTE_TABLE_CACHE_MB per process) and are rebuilt when needed.
Rebuilt tables are bit for bit the first ones (the same C table core on the same inputs), and the path
a step takes never depends on which tables are built (the kernel asks for missing ones and retries the
substep), so a bounded run's outputs are identical to an unbounded run's: compared with ==, not a
tolerance. The resident-set checks run in a fresh process each: its VmHWM (/proc/self/status), restarted after
initialisation through /proc/self/clear_refs, is that run's peak (ru_maxrss is not: Linux carries the
forking parent's peak into it, so under a large pytest worker the run seemed never to grow).
"""

from __future__ import annotations

import json
import math
import os
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import native_gearpair_sim as ngs  # noqa: E402

from gearte_physics import dynamics  # noqa: E402
from gearte_physics.faults import parse_fault  # noqa: E402
from gearte_physics.presets import get_preset  # noqa: E402

OMEGA0 = 62.83185307179586     # 600 rpm
#: the native simulator's fixed bound (simulator.h GS_TABLE_BOUND_BYTES), documented in docs/native-fmu.md
NATIVE_BOUND_MB = 256.0
#: what a process's peak resident set may exceed the bound by, in MB: the tables in use (the current
#: and the previous step size's, here the nominal step's blocks met and one remainder's, about 10 MB),
#: one table build's scratch (a block's 6 x nodes x 11 kB) and the allocator's slack; far below what one
#: more remainder's tables per step add without a bound (about 5 MB a step: 600 MB over the runs below)
RSS_ALLOWANCE_MB = 64.0


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    path = ngs.build_library(tmp_path_factory.mktemp("gpsim"))
    if path is None:
        pytest.skip("gcc not found: the native simulator library cannot be compiled")
    return ngs.load(path)


def _rig_params():
    p = get_preset("rig")
    return dynamics.GearPairParameters.from_preset(p, parse_fault("healthy", preset=p))


def test_native_simulator_bounded_equals_unbounded(lib):
    """The C simulator with a 20 MB bound and without one, stepped alike with a nominal step and a new
    remainder each time (the FMU's split of a varying communication step): every output identical at
    every step; the bounded one evicted, and after each step its tables hold at most the bound or only
    tables in use; the unbounded one's grow past 3 x the bound (the run does exercise the bound)."""
    params = _rig_params()
    bound = 20e6
    sims = []
    for b in (bound, math.inf):
        s = ngs.CSimulator(lib, params)
        s.set_table_bound(b)
        s.initialise(OMEGA0, 10 / 3, 10.0)
        sims.append(s)
    rnd = random.Random(1)
    for i in range(40):
        r = round(rnd.uniform(1e-5, 1e-4), 12)
        rows = []
        for s in sims:
            s.step(10 / 3, 10.0, 1e-4)
            s.step(10 / 3, 10.0, r)
            rows.append(s.output_values())
        assert np.array_equal(rows[0], rows[1]), f"step {i}: bounded and unbounded outputs differ"
        st = sims[0].table_stats()
        assert st["bytes"] <= max(bound, st["in_use_bytes"]), (i, st)
    st, su = sims[0].table_stats(), sims[1].table_stats()
    assert st["evictions"] > 0 and su["evictions"] == 0, (st, su)
    assert su["bytes"] > 3 * bound, su
    assert st["builds"] >= su["builds"] > 40, (st, su)     # (the bounded one may rebuild, never skip)
    # a bad bound is refused by name, the simulator unchanged
    with pytest.raises(ngs.NativeError, match="table bound must be a number of bytes >= 0"):
        sims[0].set_table_bound(-1.0)
    with pytest.raises(ngs.NativeError, match="table bound"):
        sims[0].set_table_bound(math.nan)


_RUN = r"""
import sys, random, hashlib, struct, json
from fmpy import read_model_description, extract
from fmpy.fmi2 import FMU2Slave
path, n = sys.argv[1], int(sys.argv[2])
md = read_model_description(path); d = extract(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier)
s.instantiate(); s.setupExperiment(startTime=0); s.enterInitializationMode()
s.setString([vr["preset"]], ["rig"]); s.setReal([vr["tau_in"], vr["tau_load"]], [10 / 3, 10.0])
s.exitInitializationMode()
def vm_kb(key):   # this process's own memory (/proc; ru_maxrss can carry the forking parent's peak)
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(key + ":"))
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")   # the peak (VmHWM) restarts from the resident set after initialisation
rss0 = vm_kb("VmRSS")
rnd = random.Random(0); t = 0.0; dig = hashlib.sha256()
for _ in range(n):
    h = rnd.uniform(1e-5, 2e-4)
    s.doStep(t, h)   # (fmpy raises on an error status)
    t += h
    dig.update(struct.pack(f"{len(outs)}d", *s.getReal(outs)))
s.terminate(); s.freeInstance()
print(json.dumps({"peak_above_start_MB": (vm_kb("VmHWM") - rss0) / 1024,
                  "digest": dig.hexdigest()}))
"""


def _fresh_run(fmu: Path, n: int, bound_mb: str | None = None) -> dict:
    env = dict(os.environ)
    env.pop("GEARTE_TABLE_CACHE_MB", None)
    if bound_mb is not None:
        env["GEARTE_TABLE_CACHE_MB"] = bound_mb
    out = subprocess.run([sys.executable, "-c", _RUN, str(fmu), str(n)], capture_output=True, text=True,
                         env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def gearpair_fmus(tmp_path_factory):
    """(pythonfmu GearPair.fmu, native GearPair.fmu)"""
    import gearte_build
    from gearte_native import package

    d = tmp_path_factory.mktemp("gearpair_fmus")
    py = gearte_build.build_all(d / "pythonfmu", only=["GearPair"])["GearPair"]
    return py, package.build_native_fmu("GearPair", d / "native")


#: under sanitize_check.sh (ASan's shadow memory and quarantine) the resident set is not the build's
SANITIZED = bool(os.environ.get("GEARTE_SANITIZED_NATIVE"))


def test_native_fmu_peak_rss_is_bounded(gearpair_fmus):
    """The native GearPair.fmu, 160 doSteps with h uniform in [1e-5, 2e-4] s (about 150 distinct
    remainders: 800 MB of tables without a bound, as before it had one) in a fresh process: the peak
    resident set above the one after initialisation stays within the fixed bound plus the allowance."""
    r = _fresh_run(gearpair_fmus[1], 160)
    assert SANITIZED or r["peak_above_start_MB"] <= NATIVE_BOUND_MB + RSS_ALLOWANCE_MB, r


def test_pythonfmu_peak_rss_is_bounded_and_outputs_equal_unbounded(gearpair_fmus):
    """The pythonfmu GearPair.fmu, 70 such doSteps with GEARTE_TABLE_CACHE_MB=30 (350 MB of tables
    unbounded) in a fresh process: the peak resident set above the start within 30 MB plus the
    allowance, and every step's outputs bit for bit those of the same run with GEARTE_TABLE_CACHE_MB=inf
    (whose peak shows the bound was exercised: above 3 x 30 MB)."""
    bounded = _fresh_run(gearpair_fmus[0], 70, "30")
    unbounded = _fresh_run(gearpair_fmus[0], 70, "inf")
    assert SANITIZED or bounded["peak_above_start_MB"] <= 30.0 + RSS_ALLOWANCE_MB, bounded
    assert SANITIZED or unbounded["peak_above_start_MB"] > 90.0, unbounded
    assert bounded["digest"] == unbounded["digest"]


def test_native_and_pythonfmu_agree_under_varying_steps(gearpair_fmus):
    """Both builds under the same varying steps, each within its bound: the same outputs (both step
    with the same C kernel on tables from the same C table core: the module docstring of
    test_native_gearpair.py), compared as digests of every step's Real outputs."""
    assert _fresh_run(gearpair_fmus[0], 40)["digest"] == _fresh_run(gearpair_fmus[1], 40)["digest"]
