"""The step kernel travels with GearPair.fmu and with the wheel's build sources, and runs in the FMU.

- the FMU carries the kernel binary, its C sources (step_kernel.c, step_kernel.h, expm.c, expm.h) and rebuild script (``resources/gearte_physics/_kernel``);
- ``gearte_build``'s source hash (hence ``build_key()`` and the per-user FMU cache) changes when the
  kernel's source or binary changes;
- the FMU unzipped into a folder named ``dir with space %20 ü`` loads its own kernel through ctypes and
  runs it (in a child process: fmpy loads the FMU's physics in-process).
"""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from gearte_physics import kernel

KERNEL_FILES = ("_kernel/libgearte_step.so", "_kernel/step_kernel.c", "_kernel/step_kernel.h", "_kernel/expm.c",
                "_kernel/expm.h", "_kernel/build.sh", "_kernel/README.md")


def test_fmu_carries_the_kernel(fmu_paths):
    names = set(zipfile.ZipFile(fmu_paths["GearPair"]).namelist())
    for f in KERNEL_FILES:
        assert f"resources/gearte_physics/{f}" in names, f


def test_build_key_covers_the_kernel(tmp_path, monkeypatch):
    from gearte_build import build

    folder = build.package_dir("gearte_physics")
    rel = {p.relative_to(folder).as_posix() for p in build._package_files(folder)}
    assert set(KERNEL_FILES) <= rel
    slave = next(s for s in build.SLAVES if s.name == "GearPair")
    copy = tmp_path / "gearte_physics"
    shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("__pycache__"))
    real = build.package_dir
    monkeypatch.setattr(build, "package_dir", lambda pkg: copy if pkg == "gearte_physics" else real(pkg))
    before = build.source_hash(slave)
    src = copy / "_kernel" / "step_kernel.c"
    src.write_text(src.read_text() + "\n")
    after_source = build.source_hash(slave)
    hdr = copy / "_kernel" / "step_kernel.h"
    hdr.write_text(hdr.read_text() + "\n")
    after_header = build.source_hash(slave)
    lib = copy / "_kernel" / "libgearte_step.so"
    lib.write_bytes(lib.read_bytes() + b"\0")
    after_binary = build.source_hash(slave)
    assert len({before, after_source, after_header, after_binary}) == 4


@pytest.mark.skipif(kernel.LIB is None, reason=f"kernel unavailable: {kernel.STATUS}")
def test_fmu_runs_its_kernel_from_an_awkward_folder(fmu_paths, tmp_path):
    where = tmp_path / "dir with space %20 ü"
    code = f"""
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
fmu, d = {str(fmu_paths["GearPair"])!r}, {str(where)!r}
extract(fmu, unzipdir=d)
md = read_model_description(fmu)
vr = {{v.name: v.valueReference for v in md.modelVariables}}
s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="k")
s.instantiate(); s.setupExperiment(startTime=0.0); s.enterInitializationMode(); s.exitInitializationMode()
for i in range(50):
    s.doStep(i * 1e-4, 1e-4)
te = s.getReal([vr["TE"]])[0]
mods = [m for n, m in sys.modules.items() if n.startswith("_gearte_bundled_") and n.endswith("_gearte_physics")]
k = mods[0].kernel
print(json.dumps({{"in_use": k.LIB is not None, "path": str(k.LIBRARY_PATH), "status": k.STATUS, "te": te}}))
s.terminate(); s.freeInstance()
"""
    env = {k: v for k, v in os.environ.items() if k != "GEARTE_KERNEL"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["in_use"], out["status"]
    assert str(Path(where) / "resources" / "gearte_physics" / "_kernel") in out["path"]
    assert out["te"] != 0.0


def test_fmus_differing_only_in_the_kernel_binary_never_share_a_module(tmp_path):
    """The private module name hashes every file of the bundled package, the kernel binary included:
    an FMU whose .py files equal another's but whose binary differs gets its own module (and binary)."""
    import shutil

    from gearte_fmi.loader import private_module_name

    src = Path(__file__).resolve().parents[1] / "fmu_src" / "gearte_physics"
    a, b = tmp_path / "a" / "gearte_physics", tmp_path / "b" / "gearte_physics"
    for d in (a, b):
        shutil.copytree(src, d, ignore=shutil.ignore_patterns("__pycache__"))
    assert private_module_name("gearte_physics", a) == private_module_name("gearte_physics", b)
    so = b / "_kernel" / "libgearte_step.so"
    so.write_bytes(so.read_bytes() + b"\0")
    assert private_module_name("gearte_physics", a) != private_module_name("gearte_physics", b)
