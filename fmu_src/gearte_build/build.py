"""Build the gearte FMUs from the slave scripts shipped in this package (``gearte_build/slaves/``).

    gear-cosim build-fmu [--out DIR]       (FMUs and GearRig.ssp; default: the per-user cache)
    python build_fmu.py [--out DIR] [--force] [--only NAME ...]      (a checkout; default DIR: build/fmu/)
    python -m gearte_build --out DIR [--force] [--only NAME ...]   (the FMUs only, no SSP)

Each FMU is a pythonfmu co-simulation FMU whose ``resources/`` carries the slave script, the packages
listed for it in :data:`SLAVES` (``gearte_physics``, ``gearte_fmi``), pythonfmu itself, and a
``requirements.txt`` (numpy, scipy) for ``pythonfmu deploy``. The slaves load their own bundled copy of
``gearte_physics`` (see ``gearte_fmi.loader``).

Adding a slave is one line in :data:`SLAVES`. This package sits below ``cosim`` in the import chain
(gearte_physics -> gearte_fmi -> gearte_build -> cosim -> classifier) and builds the FMUs only;
``GearRig.ssp`` is written by ``cosim.ssp.build_ssp`` (``cosim.fmus.ensure_fmus`` calls both, and
keeps them in a per-user cache keyed by :func:`build_key`).

An FMU is rebuilt only when its inputs changed: a SHA-256 of the slave script, the bundled packages'
files, the requirements, this file and the pythonfmu version is stored beside it in
``<Name>.fmu.sha256``. The bundled files are an explicit list, :data:`PACKAGE_FILES` (the modules and
package data a wheel installs), never "every file in the folder": a checkout (with its maintainer
scripts such as ``_kernel/sanitize_check.sh``) and a wheel of the same version bundle and hash the same
files, so they give the same GUIDs and FMU bytes. Builds run in a child process, so the caller's ``sys.modules`` never sees the
slave scripts (pythonfmu imports the script to write the model description; a host that later loads
the FMU in-process would otherwise pick up that copy), and each FMU is written to a temporary name and
renamed, so concurrent builds into one folder never expose a half-written FMU.

An FMU's GUID is derived from that same source hash (:func:`fmu_guid`, a name-based UUID), and its
archive is written without build times (``gearte_export.finish_fmu``): the same sources give the same
GUID and the same FMU bytes in any folder, on any later build.

Python API: ``build_all(out_dir) -> {"GearPair": Path(...), ...}``.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import functools
import hashlib
import importlib.machinery
import json
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: the slave scripts (package data of gearte_build)
SLAVE_SRC = HERE / "slaves"
DEFAULT_OUT = Path("build") / "fmu"

#: written to resources/requirements.txt of every FMU (what the bundled packages import)
REQUIREMENTS = "numpy>=1.24\nscipy>=1.10\n"


@dataclass(frozen=True)
class Slave:
    """One FMU: the slave script (``gearte_build/slaves/<name>.py``) and the packages copied into its
    resources (found where Python imports them from: the installed or the checked-out package)."""

    script: Path
    packages: tuple[str, ...] = ("gearte_physics", "gearte_fmi")

    @property
    def name(self) -> str:
        return self.script.stem


#: the registry: one line per FMU
SLAVES: list[Slave] = [
    Slave(SLAVE_SRC / "GearPair.py"),
    Slave(SLAVE_SRC / "ServoMotor.py"),
    Slave(SLAVE_SRC / "PowderBrake.py"),
]

#: The files of each package that go into the FMUs or into their identity (:func:`source_hash`), as
#: patterns relative to the package's folder: its modules and its package data, i.e. exactly what a
#: wheel installs (pyproject.toml's [tool.setuptools] packages and package-data;
#: tests/test_fmu_identity.py checks that the two agree). A checkout's other files never count.
PACKAGE_FILES: dict[str, tuple[str, ...]] = {
    "gearte_physics": ("*.py", "_kernel/*.so", "_kernel/*.c", "_kernel/*.h", "_kernel/build.sh", "_kernel/README.md"),
    "gearte_fmi": ("*.py",),
    "gearte_export": ("*.py", "native/*.patch", "native/build.sh", "native/README.md", "native/linux64/*.so"),
}


def _is_extracted_fmu_resources(entry: str) -> bool:
    """Whether a ``sys.path`` entry is the ``resources`` folder of an extracted FMU (beside its
    ``modelDescription.xml``, or holding the manifest this builder writes into every FMU; hosts that
    unpack only ``binaries/`` and ``resources/`` leave no modelDescription): never the installed
    package."""
    folder = Path(entry or ".")
    return folder.name == "resources" and ((folder.parent / "modelDescription.xml").is_file()
                                           or (folder / "gearte_build.json").is_file())


@functools.lru_cache(maxsize=None)
def package_dir(pkg: str) -> Path:
    """The folder of the importable package ``pkg`` (without importing it; remembered, because
    building a slave puts the staged copy of the packages on ``sys.path``): where a fresh import would
    find it, whatever ``sys.modules`` holds."""
    # where a fresh import would find it: the import system's finders in order, not sys.modules (a
    # pythonfmu FMU loaded in this process may have put its extracted, later deleted, copy there),
    # and not an extracted FMU's resources folder that such an FMU put on sys.path
    search = [e for e in sys.path if not _is_extracted_fmu_resources(e)]
    spec = None
    for finder in sys.meta_path:
        find = getattr(finder, "find_spec", None)
        if find is None:
            continue
        spec = find(pkg, search) if finder is importlib.machinery.PathFinder else find(pkg, None)
        if spec is not None:
            break
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError(f"package {pkg!r} (bundled into the FMUs) is not installed")
    return Path(list(spec.submodule_search_locations)[0]).resolve()


def package_files(pkg: str, folder: Path | None = None) -> list[Path]:
    """The files of package ``pkg`` (in ``folder``, default where it is imported from) that
    :data:`PACKAGE_FILES` lists, sorted by their path in the package."""
    folder = package_dir(pkg) if folder is None else Path(folder)
    found = {p for pattern in PACKAGE_FILES[pkg] for p in folder.glob(pattern) if p.is_file()}
    return sorted(found, key=lambda p: p.relative_to(folder).as_posix())


def _package_files(folder: Path) -> list[Path]:
    """:func:`package_files` of the bundled package in ``folder`` (named by the folder)."""
    return package_files(folder.name, folder)


def source_hash(slave: Slave) -> str:
    """SHA-256 over everything that goes into the FMU (and this builder, and pythonfmu's version)."""
    import pythonfmu

    h = hashlib.sha256()
    h.update(f"pythonfmu {pythonfmu.__version__}\n".encode())
    h.update(_export_fingerprint())   # what finish_fmu adds (export library, reference result)
    h.update(REQUIREMENTS.encode())
    h.update(Path(__file__).resolve().read_bytes())
    h.update(slave.script.read_bytes())
    for pkg in slave.packages:
        folder = package_dir(pkg)
        for path in package_files(pkg):
            h.update(f"\0{pkg}/{path.relative_to(folder).as_posix()}\0".encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _export_fingerprint() -> bytes:
    """gearte_export's listed files (the export library, its patch, the reference-result code)."""
    h = hashlib.sha256()
    folder = package_dir("gearte_export")
    for p in package_files("gearte_export"):
        h.update(p.relative_to(folder).as_posix().encode() + b"\0" + p.read_bytes())
    return h.digest()


#: the namespace of the FMUs' name-based GUIDs (:func:`fmu_guid`)
GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "urn:gearte:fmu")


def fmu_guid(name: str, source_sha256: str) -> str:
    """The GUID of the FMU ``name`` built from sources whose :func:`source_hash` is ``source_sha256``:
    a name-based UUID (RFC 4122 version 5) of both, so the same sources give the same GUID anywhere,
    and any change of them a new one."""
    return str(uuid.uuid5(GUID_NAMESPACE, f"{name}:{source_sha256}"))


def _hash_file(fmu: Path) -> Path:
    return fmu.with_name(fmu.name + ".sha256")


def is_up_to_date(slave: Slave, out_dir: Path) -> bool:
    fmu = Path(out_dir) / f"{slave.name}.fmu"
    stamp = _hash_file(fmu)
    return fmu.is_file() and stamp.is_file() and stamp.read_text().strip() == source_hash(slave)


def build_one(slave: Slave, out_dir: Path) -> Path:
    """Build one FMU in THIS process (imports the slave script: prefer :func:`build_all`)."""
    from pythonfmu import FmuBuilder

    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    digest = source_hash(slave)
    with tempfile.TemporaryDirectory(prefix=f"gearte_build_{slave.name}_") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script = stage / slave.script.name
        shutil.copy2(slave.script, script)
        project_files = []
        for pkg in slave.packages:   # the listed files only (PACKAGE_FILES)
            folder = package_dir(pkg)
            for path in package_files(pkg):
                target = stage / pkg / path.relative_to(folder)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, target)
            project_files.append(stage / pkg)
        req = stage / "requirements.txt"
        req.write_text(REQUIREMENTS)
        project_files.append(req)
        manifest = stage / "gearte_build.json"
        manifest.write_text(json.dumps({"fmu": slave.name, "packages": list(slave.packages),
                                        "source_sha256": digest}, indent=1))
        project_files.append(manifest)
        tmp_fmu = Path(tmp) / f"{slave.name}.fmu"
        built = FmuBuilder.build_FMU(script, dest=tmp_fmu, project_files=project_files)
        from gearte_export import finish_fmu  # gearte's export library, reference result, deflated zip

        finish_fmu(built, slave.name, guid=fmu_guid(slave.name, digest))
        final = out_dir / f"{slave.name}.fmu"
        partial = out_dir / f".{slave.name}.fmu.{os.getpid()}.part"
        stamp_part = out_dir / f".{slave.name}.sha256.{os.getpid()}.part"
        try:
            target = final
            shutil.copyfile(built, partial)
            os.replace(partial, final)
            target = _hash_file(final)
            stamp_part.write_text(digest + "\n")
            os.replace(stamp_part, target)
        except OSError as exc:  # name the file the user asked for, not our temporary name
            raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from None
        finally:  # a full disk, an interrupt: no partial file stays behind
            for p in (partial, stamp_part):
                with contextlib.suppress(OSError):
                    p.unlink()
    return final


def _select(only) -> list[Slave]:
    if not only:
        return list(SLAVES)
    names = {s.name: s for s in SLAVES}
    unknown = [n for n in only if n not in names]
    if unknown:
        raise ValueError(f"--only must name slaves among {sorted(names)}, got {unknown}")
    return [names[n] for n in only]


def build_key(slaves=None) -> str:
    """One digest over every slave's :func:`source_hash`: names a version of the FMU set."""
    h = hashlib.sha256()
    for s in (SLAVES if slaves is None else slaves):
        h.update(f"{s.name}:{source_hash(s)}\n".encode())
    return h.hexdigest()


#: the child's last stderr line when the system refused a read or write: the OSError as JSON
_OS_ERROR_TAG = "gearte_build OSError: "


def _child_os_error(stderr: str) -> OSError | None:
    """The OSError a build child reported (:data:`_OS_ERROR_TAG`), or None."""
    for line in reversed(stderr.splitlines()):
        if line.startswith(_OS_ERROR_TAG):
            try:
                e = json.loads(line[len(_OS_ERROR_TAG):])
                return OSError(int(e["errno"]), str(e["strerror"]), e.get("filename"))
            except (ValueError, KeyError, TypeError):
                return None
    return None


def build_all(out_dir: str | Path = DEFAULT_OUT, force: bool = False, only=None,
              quiet: bool = True) -> dict[str, Path]:
    """Build every FMU of :data:`SLAVES` that is missing or stale.

    Returns ``{name: path}`` for the FMUs. The builds run in a child Python process
    (``python -m gearte_build --in-process``). ``GearRig.ssp`` is not this package's job:
    ``cosim.fmus.build_fmus`` adds it.

    Raises
    ------
    OSError
        The system refused a write (``errno.ENOSPC``: a full disk), with the file named; no partial
        file is left in ``out_dir``.
    RuntimeError
        Any other failure of the build, with the child's output.
    """
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    slaves = _select(only)
    stale = [s for s in slaves if force or not is_up_to_date(s, out_dir)]
    if stale:
        cmd = [sys.executable, "-m", "gearte_build", "--out", str(out_dir), "--in-process",
               "--force", "--only", *[s.name for s in stale]]
        env = dict(os.environ, GEARTE_FMI_STDERR="0")
        proc = subprocess.run(cmd, cwd=str(out_dir), env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            os_error = _child_os_error(proc.stderr)
            if os_error is not None:  # the system refused a write (a full disk ...): one line
                raise os_error
            raise RuntimeError(f"building {[s.name for s in stale]} failed:\n{proc.stdout}\n{proc.stderr}")
        if not quiet and proc.stdout:
            print(proc.stdout, end="")
    return {s.name: out_dir / f"{s.name}.fmu" for s in slaves}


README_BEGIN = ("<!-- GearPair variables: generated from GearPair.fmu's modelDescription.xml by "
                "`python build_fmu.py --readme`; do not edit by hand -->")
README_END = "<!-- end of generated GearPair variables -->"


def _cell(text) -> str:
    text = "" if text is None else str(text)
    return text.replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;")


def variables_markdown(fmu: str | Path) -> str:
    """A markdown table of the FMU's variables (inputs, outputs, parameters) from its model description."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    order = {"input": 0, "output": 1, "parameter": 2}
    rows = sorted((v for v in md.modelVariables if v.causality in order),
                  key=lambda v: (order[v.causality], v.valueReference))
    lines = ["| variable | causality | type | unit | start | min | max | description |",
             "|---|---|---|---|---|---|---|---|"]
    for v in rows:
        lines.append("| " + " | ".join(_cell(x) for x in (
            f"`{v.name}`", v.causality, v.type, v.unit or "", v.start if v.start is not None else "",
            v.min if v.min is not None else "", v.max if v.max is not None else "", v.description)) + " |")
    return "\n".join(lines)


def update_readme(fmu: str | Path, readme: str | Path) -> bool:
    """Replace the generated table between the markers in ``readme``; True if the file changed."""
    readme = Path(readme)
    text = readme.read_text()
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        raise ValueError(f"{readme} has no generated-table markers ({README_BEGIN!r} ... {README_END!r})")
    new = text[:start + len(README_BEGIN)] + "\n" + variables_markdown(fmu) + "\n" + text[end:]
    if new != text:
        readme.write_text(new)
    return new != text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gearte_build",
                                 description="Build the gearte FMUs (not GearRig.ssp) into a folder.")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--force", action="store_true", help="rebuild even if sources are unchanged")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="build only these slaves")
    ap.add_argument("--in-process", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.in_process:
        for slave in SLAVES:  # locate the packages before a build puts its staged copy on sys.path
            for pkg in slave.packages:
                package_dir(pkg)
        try:
            for slave in _select(args.only):
                if args.force or not is_up_to_date(slave, out):
                    print(f"built {build_one(slave, out)}")
        except OSError as exc:  # for the parent (build_all): the error itself, not a traceback
            # a failed copy names source and destination: the destination is the file being written
            name = exc.filename2 if exc.errno == errno.ENOSPC and exc.filename2 else exc.filename
            print(_OS_ERROR_TAG + json.dumps({"errno": exc.errno or errno.EIO, "strerror": exc.strerror or str(exc),
                                              "filename": None if name is None else str(name)}),
                  file=sys.stderr)
            return 1
        return 0
    before = {s.name: is_up_to_date(s, out) for s in _select(args.only)}
    paths = build_all(out, force=args.force, only=args.only, quiet=True)
    for name, path in paths.items():
        state = "up to date" if before.get(name) and not args.force else "built"
        print(f"{name}: {path} ({state})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
