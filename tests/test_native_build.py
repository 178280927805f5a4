"""The committed native binaries (gearte_native/binaries) against their sources, and what they link.

- ``SOURCES.sha256`` holds :func:`gearte_native.source_sha256` of the shipped sources, and every
  binary carries that hash (``gearte_native_source_sha256``, compiled in by build.sh): a source edited
  without rebuilding fails here (as the step kernel's stamp does in test_kernel.py).
- The sources compile as C99 with -Wall -Wextra -pedantic -Werror (gcc, and mingw-w64 when present).
- ``binaries/linux64/*.so`` need no libpython, no libstdc++ and no ``Py*`` symbol, and no glibc newer
  than 2.14; ``binaries/win64/*.dll`` (and the host's .exe) import KERNEL32 and msvcrt only. Both
  checks cover every FMU's binary: the three models' and GearRig.fmu's.
"""

import re
import shutil
import subprocess

import pytest

import gearte_native

BIN = gearte_native.HERE / "binaries"
LINUX = sorted((BIN / "linux64").glob("*.so")) + [gearte_native.host_executable("linux64")]
WIN = sorted((BIN / "win64").glob("*.dll")) + [gearte_native.host_executable("win64")]


def test_stamp_is_the_hash_of_the_shipped_sources():
    assert gearte_native.stamp() == gearte_native.source_sha256(), \
        "the native sources changed since the binaries were built: run bash fmu_src/gearte_native/build.sh"


@pytest.mark.parametrize("path", LINUX + WIN, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_binary_carries_the_source_hash(path):
    assert gearte_native.source_sha256().encode() in path.read_bytes()


@pytest.mark.parametrize("name", gearte_native.MODELS)
@pytest.mark.parametrize("platform", sorted(gearte_native.PLATFORMS))
def test_every_model_has_both_binaries_with_its_guid(name, platform):
    """Each binary checks the GUID at fmi2Instantiate: the one the model description gets."""
    assert gearte_native.model_guid(name).encode() in gearte_native.binary(name, platform).read_bytes()


@pytest.mark.parametrize("name", [*gearte_native.MODELS, "GearRig"])
def test_the_link_checks_cover_every_fmu_binary(name):
    """A binary build.sh stopped writing would drop out of the globbed lists silently: named here."""
    assert BIN / "linux64" / f"{name}.so" in LINUX and BIN / "win64" / f"{name}.dll" in WIN


def _tool(*names):
    for n in names:
        if shutil.which(n):
            return n
    pytest.skip(f"none of {names} is installed (binutils; `make system-deps` installs mingw-w64)")


@pytest.mark.parametrize("path", LINUX, ids=lambda p: p.name)
def test_linux_binaries_need_no_python_and_no_cxx_runtime(path):
    dynamic = subprocess.run([_tool("readelf"), "-d", "-W", str(path)], capture_output=True, text=True,
                             check=True).stdout
    needed = re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", dynamic)
    assert needed and all(re.fullmatch(r"lib(c|m|dl)\.so\.\d+", n) for n in needed), needed
    symbols = subprocess.run([_tool("nm"), "-D", str(path)], capture_output=True, text=True, check=True).stdout
    names = [line.split()[-1] for line in symbols.splitlines() if line.strip()]
    assert not [n for n in names if n.startswith("Py") or n.startswith("_Py") or "GLIBCXX" in n or "CXXABI" in n]
    versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+(?:\.\d+)+)", symbols)}
    assert max(versions) <= (2, 34 if path.name == "gearte_host" else 14), versions


@pytest.mark.parametrize("path", WIN, ids=lambda p: p.name)
def test_win64_binaries_import_only_system_dlls(path):
    out = subprocess.run([_tool("x86_64-w64-mingw32-objdump", "objdump"), "-p", str(path)], capture_output=True,
                         text=True, check=True).stdout
    dlls = {d.lower() for d in re.findall(r"DLL Name: (\S+)", out)}
    assert dlls == {"kernel32.dll", "msvcrt.dll"}, dlls


@pytest.mark.parametrize("cc", ["gcc", "x86_64-w64-mingw32-gcc"])
def test_sources_compile_as_c99_without_warnings(cc, tmp_path):
    if not shutil.which(cc):
        pytest.skip(f"{cc} is not installed (`make system-deps` installs gcc-mingw-w64-x86-64 as root)")
    here = gearte_native.HERE
    flags = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-c", "-ffp-contract=off"]
    for name in gearte_native.MODELS:
        for src in ("src/fmu.c", f"{name}/model.c", "src/wander.c", "src/rng.c"):
            subprocess.run([cc, *flags, '-DMODEL_GUID="x"', '-DGEARTE_SOURCE_SHA256="x"', f"-I{here / name}",
                            f"-I{here / 'src'}", "-o", str(tmp_path / "x.o"), str(here / src)], check=True)
    shared = [here / f for f in gearte_native.SHARED_SOURCES if f.endswith(".c")]   # the kernel's, expm.c
    for src in sorted((here / "GearPair").glob("*.c")) + shared:   # GearPair's C physics (a test library so far)
        for opt in ("-O2", "-O3"):      # (build.sh builds GearPair's library at -O3)
            subprocess.run([cc, *flags, opt, f"-I{here / 'GearPair'}", f"-I{here / 'src'}", "-o", str(tmp_path / "g.o"),
                            str(src)], check=True)
    for host in ("gearte_host.c", "rig_loop.c", "rig_fmu.c"):   # the C host, the master's loop, GearRig.fmu
        subprocess.run([cc, *flags, '-DGEARTE_SOURCE_SHA256="x"', "-o", str(tmp_path / "h.o"),
                        str(here / "host" / host)], check=True)
