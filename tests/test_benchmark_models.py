"""The stand-in models the benchmarks compile against the project's own layers still build.

benchmarks/rig.py measures the native FMI layer's own cost with an empty GearPair compiled against
fmu.c; when fmu.h gained a hook (model_check_outputs) the benchmark failed at its link step, and no
test ran it."""

import ctypes
import importlib.util
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _rig_benchmark():
    spec = importlib.util.spec_from_file_location("bench_rig", ROOT / "benchmarks" / "rig.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no gcc")
def test_the_empty_native_gearpair_links_against_the_fmi_layer(tmp_path):
    """Every hook fmu.h declares is defined by the empty model (linked with --no-undefined), and the
    library exports the FMI 2.0 entry points a host looks up."""
    rig = _rig_benchmark()
    so = tmp_path / "GearPair.so"
    rig.compile_empty_native(tmp_path / "src", so, "00000000-0000-0000-0000-000000000000")
    lib = ctypes.CDLL(str(so))
    for name in ("fmi2Instantiate", "fmi2DoStep", "fmi2SetReal", "fmi2GetReal", "fmi2FreeInstance"):
        assert hasattr(lib, name), name
