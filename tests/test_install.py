"""Install anywhere: the wheel carries the FMU sources and their build logic, the FMUs are built on
demand into a per-user cache, and no package imports a top-level script or back up the import chain.

`test_the_wheel_works_from_any_folder` builds the wheel once (``pip wheel --no-deps``), installs it
without dependencies into a fresh venv whose only other packages are this environment's
dependencies (a ``.pth`` line pointing at them, so CI downloads nothing: numpy, fmpy, pythonfmu ...;
the checkout is not on that venv's path), and runs ``gear-cosim simulate`` and ``gear-classify --help``
from an empty temporary folder with an empty cache. The wheel is tagged for the platform of the
binaries it carries and holds the LICENSE; ``import gearte`` gives the version and the entry points
without torch. `test_the_sdist_is_complete_and_its_tests_run` unpacks the sdist and runs a quick
subset of its own tests against its own sources.
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the import chain, bottom to top: a package may import only those before it
CHAIN = ("gearte_physics", "gearte_fmi", "gearte_export", "gearte_build", "gearte_native", "cosim", "classifier",
         "gearte_demo", "gearte")


def _run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert r.returncode == 0, f"{cmd}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


def _copy_sources(dst: Path) -> Path:
    ignore = shutil.ignore_patterns(".venv", ".git", "build", "dist", "*.egg-info", "__pycache__",
                                    ".pytest_cache", ".hypothesis", "demo_output", "gearte-data", "gearte-reports")
    shutil.copytree(ROOT, dst, ignore=ignore)
    return dst


BUILD_LOG: list[str] = []
"""What building the wheel printed (`fresh_venv`)."""


FLOW_VENV = os.environ.get("GEARTE_FLOW_VENV")
"""Set by `make wheel-flow`: a venv where the wheel was installed with its dependencies (on another
Python, say), used by `fresh_venv` as it is."""


@pytest.fixture(scope="module")
def fresh_venv(tmp_path_factory):
    """(venv folder, wheel): the wheel built from these sources, installed into a fresh venv; or,
    with GEARTE_FLOW_VENV set (make wheel-flow), that venv and the wheel installed there."""
    if FLOW_VENV:
        env_dir = Path(FLOW_VENV)
        (wheel,) = env_dir.parent.glob("dist/gearte-*.whl")
        return env_dir, wheel
    tmp = tmp_path_factory.mktemp("install")
    src = _copy_sources(tmp / "src")
    wheels = tmp / "wheels"
    # the build backend itself, as `python -m build` calls it: its whole log is kept for the warning test
    build = "import sys, setuptools.build_meta as b; print(b.build_wheel(sys.argv[1]))"
    r = _run([sys.executable, "-c", build, str(wheels)], cwd=src)
    BUILD_LOG.append(r.stdout + r.stderr)
    (wheel,) = wheels.glob("gearte-*.whl")
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=True, system_site_packages=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    # the dependencies from this environment, after the venv's own site-packages (no download)
    (site / "zz_gearte_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)])
    return env_dir, wheel


def test_building_the_wheel_prints_no_warning(fresh_venv):
    if FLOW_VENV:
        pytest.skip("the wheel was built by make wheel-flow")
    log = BUILD_LOG[-1]
    assert "creating" in log or "copying" in log, log[-2000:]     # the log was captured at all
    warnings = [ln for ln in log.splitlines() if "warning" in ln.lower()]
    assert not warnings, "\n".join(warnings)


def test_the_wheel_carries_the_fmu_sources_and_no_top_level_script(fresh_venv):
    import zipfile

    _, wheel = fresh_venv
    names = zipfile.ZipFile(wheel).namelist()
    for f in ("gearte_build/slaves/GearPair.py", "gearte_build/slaves/ServoMotor.py",
              "gearte_build/slaves/PowderBrake.py", "gearte_build/build.py", "gearte_fmi/slave.py",
              "gearte_physics/dynamics.py", "cosim/fmus.py", "gearte_demo/cli.py",
              "gearte_export/native/linux64/libpythonfmu-export.so",
              "gearte_physics/_kernel/libgearte_step.so", "gearte_physics/_kernel/step_kernel.c",
              "gearte_physics/_kernel/step_kernel.h", "gearte_physics/_kernel/expm.c", "gearte_physics/_kernel/expm.h",
              "gearte_native/src/fmu.c", "gearte_native/ServoMotor/variables.h", "gearte_native/SOURCES.sha256",
              "gearte_native/binaries/linux64/ServoMotor.so", "gearte_native/binaries/win64/PowderBrake.dll"):
        assert f in names, f
    assert "build_fmu.py" not in names
    assert "gearte/__init__.py" in names
    # the license, and the tag of the linux x86_64 binaries it carries (not py3-none-any)
    license_ = next(n for n in names if n.endswith(".dist-info/licenses/LICENSE"))
    assert "MIT License" in zipfile.ZipFile(wheel).read(license_).decode()
    tag, _ = _setup_policy()
    assert wheel.name.endswith(f"-py3-none-{tag}.whl"), wheel.name
    wheel_meta = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith(".dist-info/WHEEL"))).decode()
    assert f"Tag: py3-none-{tag}" in wheel_meta.splitlines()
    meta = zipfile.ZipFile(wheel).read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    for line in ("Project-URL: Documentation, https://github.com/gearte/gearte/tree/main/docs",
                 "Requires-Dist: tomli>=2; python_version < \"3.11\"",
                 "Classifier: Programming Language :: Python :: 3.13"):
        assert line in meta.splitlines(), line


def _setup_policy() -> tuple[str, dict[str, tuple[int, ...]]]:
    """setup.py's PLATFORM_TAG and POLICY (read, not imported: importing it runs setup())."""
    import ast

    values = {}
    for node in ast.parse((ROOT / "setup.py").read_text()).body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            if node.targets[0].id in ("PLATFORM_TAG", "POLICY"):
                values[node.targets[0].id] = ast.literal_eval(node.value)
    return values["PLATFORM_TAG"], values["POLICY"]


def elf_needed_versions(path: Path) -> dict[str, set[str]]:
    """{library: its symbol versions this ELF64 object needs} (the .gnu.version_r section, as the
    dynamic loader and auditwheel read it)."""
    import struct

    data = path.read_bytes()
    assert data[:4] == b"\x7fELF" and data[4] == 2 and data[5] == 1, path     # ELF64, little endian
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    out: dict[str, set[str]] = {}
    for _name, sh_type, _f, _a, offset, _size, link, info, _al, _es in sections:
        if sh_type != 0x6FFFFFFE:                                           # SHT_GNU_verneed
            continue
        strtab = sections[link][4]

        def string(at):
            return data[strtab + at:data.index(b"\0", strtab + at)].decode()
        at = offset
        for _ in range(info):                                               # Elf64_Verneed entries
            _v, cnt, file_, aux, nxt = struct.unpack_from("<HHIII", data, at)
            names = out.setdefault(string(file_), set())
            a = at + aux
            for _ in range(cnt):                                            # Elf64_Vernaux entries
                _h, _fl, _o, name, anext = struct.unpack_from("<IHHII", data, a)
                names.add(string(name))
                a += anext
            at += nxt
    return out


def test_every_shipped_binary_meets_the_wheels_manylinux_tag():
    """The wheel's tag (setup.py PLATFORM_TAG) is one the committed .so files really meet: no symbol
    version newer than that manylinux policy allows (setup.py POLICY, auditwheel's table), and only
    libraries every manylinux system has. Can fail: a binary rebuilt on a newer toolchain needs newer
    versions (measured today: GLIBC_2.32, GLIBCXX_3.4.30, the policy's limits 2.35 and 3.4.30)."""
    tag, policy = _setup_policy()
    assert tag == f"manylinux_{policy['GLIBC'][0]}_{policy['GLIBC'][1]}_x86_64"
    allowed_libs = {"libc.so.6", "libm.so.6", "libstdc++.so.6", "libgcc_s.so.1", "libdl.so.2",
                    "libpthread.so.0", "librt.so.1"}
    binaries = sorted((ROOT / "fmu_src").rglob("*.so"))
    assert {p.name for p in binaries} >= {"libgearte_step.so", "libpythonfmu-export.so"}, binaries
    newest: dict[str, tuple[int, ...]] = {}
    for so in binaries:
        for lib, versions in elf_needed_versions(so).items():
            assert lib in allowed_libs, f"{so.name} needs {lib}"
            for v in versions:
                family, _, number = v.partition("_")
                assert number[:1].isdigit(), f"{so.name} needs {v}"          # e.g. GLIBC_PRIVATE
                n = tuple(int(x) for x in number.split("."))
                assert family in policy and n <= policy[family], f"{so.name}: {v} is beyond {tag}"
                newest[family] = max(newest.get(family, n), n)
    assert newest["GLIBC"] >= (2, 14) and newest["GLIBCXX"] >= (3, 4)   # the parser did find them


def test_import_gearte_gives_the_version_and_the_entry_points_without_torch(fresh_venv, tmp_path):
    env_dir, _ = fresh_venv
    code = ("import sys, importlib.metadata as m, gearte; "
            "assert gearte.__version__ == m.version('gearte'), gearte.__version__; "
            "loaded = [x for x in ('torch', 'fmpy', 'cosim', 'classifier') if x in sys.modules]; "
            "f = [gearte.mesh_stiffness, gearte.simulate_rig, gearte.run_batch, gearte.load_grid, "
            "gearte.load_dataset, gearte.build_fmus]; "
            "print(loaded, [x.__module__ for x in f], 'torch' in sys.modules, gearte.__file__)")
    out = _run([str(env_dir / "bin" / "python"), "-c", code], cwd=tmp_path).stdout.rsplit(None, 1)
    assert out[0].startswith("[] ['gearte_physics.stiffness', 'cosim.rig', 'cosim.batch', 'cosim.batch', "
                             "'cosim.dataset', 'cosim.fmus'] False"), out
    assert str(env_dir) in out[1]
    import gearte

    assert all(f"``gearte.{name}``" in gearte.__doc__ for name in gearte.__all__)


def test_dir_of_gearte_lists_its_public_names_only():
    import gearte

    # its own imports ('importlib', the __future__ 'annotations') are not names a user should try
    assert {n for n in dir(gearte) if not n.startswith("_")} == set(gearte.__all__) - {"__version__"}
    assert "__version__" in dir(gearte)


def test_the_sdist_is_complete_and_its_tests_run(tmp_path):
    import tarfile

    src = _copy_sources(tmp_path / "src")
    dist = tmp_path / "dist"
    build = ("import sys, setuptools.build_meta as b; print(b.build_sdist(sys.argv[1]))")
    name = _run([sys.executable, "-c", build, str(dist)], cwd=src).stdout.strip().splitlines()[-1]
    with tarfile.open(dist / name) as t:
        t.extractall(tmp_path / "unpacked", filter="data")
    root = tmp_path / "unpacked" / name[:-len(".tar.gz")]
    for f in ("LICENSE", "constraints.txt", "Makefile", "build_fmu.py", "setup.py", "docs/fmu.md",
              "tests/conftest.py", "tests/classifier_fixtures.py", "tests/fmi_child.py",
              "tests/data/GearPair_healthy_ref_paper_bearings.csv", "reference/generate.py",
              "reference/GearPair/GearPair_healthy_ref.csv", "benchmarks/fmu_step.py",
              "fmu_src/gearte_physics/_kernel/libgearte_step.so", "gearte/__init__.py"):
        assert (root / f).is_file(), f
    assert not list(root.rglob("__pycache__"))
    # its own tests on its own sources (the FMUs built from them, docs read from them)
    env = {k: v for k, v in os.environ.items() if k not in ("GEARTE_FMU_DIR", "PYTHONPATH")}
    env.update(PYTHONPATH=f"{root}{os.pathsep}{root / 'fmu_src'}", GEARTE_CACHE_DIR=str(tmp_path / "cache"))
    where = _run([sys.executable, "-c", "import cosim, gearte_physics, gearte; print(cosim.__file__, "
                  "gearte_physics.__file__, gearte.__file__)"], cwd=root, env=env).stdout.split()
    assert all(w.startswith(str(root)) for w in where), where
    r = _run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_faults.py",
              "tests/test_dataset.py", "tests/test_fmu_build.py::test_the_fmus_carry_exactly_the_documented_platforms"],
             cwd=root, env=env)
    assert " passed" in r.stdout and "failed" not in r.stdout, r.stdout[-2000:]


def test_the_wheel_works_from_any_folder(fresh_venv, tmp_path):
    env_dir, _ = fresh_venv
    bin_ = env_dir / "bin"
    work, cache = tmp_path / "empty", tmp_path / "cache"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GEARTE_FMU_DIR")}
    env["GEARTE_CACHE_DIR"] = str(cache)
    where = _run([str(bin_ / "python"), "-c", "import cosim, gearte_build; print(cosim.__file__); "
                  "print(gearte_build.__file__)"], cwd=work, env=env).stdout.split()
    assert all(str(env_dir) in w for w in where), where           # the installed copy, not the checkout
    for tool in ("gear-cosim", "gear-classify"):
        assert "0.1" in _run([str(bin_ / tool), "--version"], cwd=work, env=env).stdout
    r = _run([str(bin_ / "gear-cosim"), "simulate", "--fault", "crack", "--load-nm", "10", "--duration", "0.05",
              "--settle", "0.02", "--out", "run.csv"], cwd=work, env=env)
    lines = (work / "run.csv").read_text().splitlines()
    assert lines[0].startswith("time_s,") and len(lines) == 1 + 500, r.stdout
    from cosim import fmus

    sub = "fmu-native" if fmus.DEFAULT_FMU_BUILD == "native" else "fmu"     # the default build's cache
    assert list(cache.glob(f"{sub}/*/GearRig.ssp")) and list(cache.glob(f"{sub}/*/.complete"))
    # a second run reuses the cached FMUs (built once per version)
    stamp = next(cache.glob(f"{sub}/*/GearPair.fmu")).stat().st_mtime_ns
    _run([str(bin_ / "gear-cosim"), "simulate", "--duration", "0.01", "--settle", "0", "--out", "b.csv"],
         cwd=work, env=env)
    assert next(cache.glob(f"{sub}/*/GearPair.fmu")).stat().st_mtime_ns == stamp
    # gear-classify --help without torch (nor any FMU code)
    r = _run([str(bin_ / "gear-classify"), "--help"], cwd=work, env=env)
    assert "train" in r.stdout and "predict" in r.stdout
    code = ("import sys, classifier.cli; classifier.cli.build_parser(); "
            "print([m for m in ('torch', 'fmpy', 'pythonfmu') if m in sys.modules])")
    assert _run([str(bin_ / "python"), "-c", code], cwd=work, env=env).stdout.strip() == "[]"


def _imports(path: Path) -> set[str]:
    import ast

    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "import_module" and node.args \
                and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            out.add(node.args[0].value.split(".")[0])
    return out


@pytest.mark.parametrize("package", CHAIN)
def test_no_package_imports_a_script_or_up_the_chain(package):
    """Every import (also inside functions) of a package names itself, a package below it, or a
    third-party library: never build_fmu or another top-level script, never a package above it."""
    import importlib.util

    folder = Path(importlib.util.find_spec(package).submodule_search_locations[0])
    above = set(CHAIN[CHAIN.index(package) + 1:])
    scripts = {p.stem for p in ROOT.glob("*.py")} | {"benchmarks", "tests", "reference"}
    bad = {}
    for path in folder.rglob("*.py"):
        if "slaves" in path.parts:
            continue   # the FMU slave scripts run inside the FMU (they import gearte_fmi, gearte_physics)
        wrong = _imports(path) & (above | scripts)
        if wrong:
            bad[str(path.relative_to(folder))] = sorted(wrong)
    assert not bad, bad


@pytest.mark.parametrize("build", ["native", "pythonfmu"])
def test_a_wheel_and_the_checkout_build_the_same_fmus(fresh_venv, tmp_path, build):
    """The wheel's `gear-cosim build-fmu [--native]` gives the FMUs the checkout builds, byte for byte
    (so the same GUIDs): both bundle and hash the explicit package-data list, not whatever lies in
    the folders (a checkout has `_kernel/sanitize_check.sh`, a wheel does not)."""
    import hashlib

    from cosim.fmus import build_fmus

    env_dir, _ = fresh_venv
    work = tmp_path / "empty"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GEARTE_FMU_DIR")}
    env["GEARTE_CACHE_DIR"] = str(tmp_path / "cache")
    args = [str(env_dir / "bin" / "gear-cosim"), "build-fmu"] + (["--native"] if build == "native" else [])
    _run(args + ["--out", str(work / "w")], cwd=work, env=env)
    mine = build_fmus(tmp_path / "c", build=build)
    for name in ("GearPair", "ServoMotor", "PowderBrake", "GearRig"):
        ours = Path(mine[name])
        theirs = work / "w" / ours.name
        assert hashlib.sha256(theirs.read_bytes()).digest() == hashlib.sha256(ours.read_bytes()).digest(), name
