"""gearte_export: what a gearte FMU gets after pythonfmu's builder wrote it (build-time only).

:func:`finish_fmu` (called by ``gearte_build.build`` for every FMU):

1. **Export library.** pythonfmu 0.7.0's C++ layer (``binaries/<platform>/<model>.so|.dll``) turns
   every Python exception into fmi2Fatal, ignores the status of exitInitializationMode, mistakes any
   percent-escape but ``%20`` in the resource URI (non-ASCII or ``%`` in the unzip path: a crash),
   uses its global Python state after the exit handlers destroyed it (the intermittent "corrupted
   double-linked list" abort at exit), releases a borrowed reference to the slave module's dict and
   runs the slave script twice, flushes the slave's log through a destroyed logger in
   fmi2FreeInstance, uses freed objects after an exception, trusts every instance and FMU state
   pointer (a freed one: a crash), and never checks the GUID. The gearte
   build (``native/``: pythonfmu's own sources at the v0.7.0 commit plus
   ``pythonfmu-0.7.0-gearte.patch``, rebuilt by ``native/build.sh``) fixes these and returns the
   status the Python side chooses (:mod:`gearte_fmi.slave`). It replaces pythonfmu's library for the
   platforms in :data:`PATCHED`, i.e. ``linux64``; the binaries pythonfmu ships for every other
   platform (``win64``) are removed: stock pythonfmu there would report a refusal as fmi2Discard,
   not fmi2Error, so the FMUs carry only the platforms that behave as documented (docs/fmi-hosts.md).
2. **Reference result** (FMI-LS-REF layout and FMI cross-check file names) in
   ``extra/org.fmi-standard.fmi-ls-ref/``: the default experiment's inputs and outputs
   (:mod:`gearte_export.reference`, run in a child process on the finished FMU).
3. **Deflated** zip entries (pythonfmu stores some uncompressed).
4. **Identity from content**: the ``guid`` of ``modelDescription.xml`` is the one the caller derived
   from the sources (``gearte_build.fmu_guid``), ``generationDateAndTime`` is left out, and every zip
   entry gets a fixed timestamp (:data:`ZIP_DATE`), a fixed mode and a sorted place, so the same
   sources give the same FMU bytes in any folder, on any build (docs/fmu.md, "FMU identity").

The binary is committed as package data, so ``pip install gearte`` never needs a C++ compiler; only
a maintainer changing the patch runs ``native/build.sh``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import re
import tempfile
import zipfile
from pathlib import Path

__all__ = ["PATCHED", "NATIVE_DIR", "patched_library", "finish_fmu", "REF_DIR", "ZIP_DATE",
           "platforms"]

NATIVE_DIR = Path(__file__).resolve().parent / "native"
#: FMI platform folder -> the gearte build of pythonfmu's export library shipped for it
PATCHED = {"linux64": NATIVE_DIR / "linux64" / "libpythonfmu-export.so"}
#: where the reference result goes inside the FMU (FMI-LS-REF)
REF_DIR = "extra/org.fmi-standard.fmi-ls-ref"
_EXT = {"linux64": ".so", "linux32": ".so", "win64": ".dll", "win32": ".dll", "darwin64": ".dylib"}
#: the timestamp of every zip entry (the zip format's epoch): no build time in the FMU's bytes
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_MODE_FILE, _MODE_BINARY = 0o100644 << 16, 0o100755 << 16


def patched_library(platform: str) -> Path | None:
    """The gearte export library for an FMI platform folder name, or None."""
    p = PATCHED.get(platform)
    return p if p is not None and p.is_file() else None


def platforms(names) -> list[str]:
    """The FMI platform folders (``binaries/<platform>/``) among zip entry names, sorted."""
    return sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") == 2})


def _swap_binaries(names: list[str], model_identifier: str) -> dict[str, bytes | None]:
    """{entry: new bytes} for the FMU's binaries we replace, None for those we drop (a platform with
    no gearte build of the export library)."""
    out: dict[str, bytes | None] = {}
    for name in names:
        parts = name.split("/")
        if len(parts) != 3 or parts[0] != "binaries" or not parts[2]:
            continue
        platform = parts[1]
        lib = patched_library(platform)
        if lib is None or parts[2] != model_identifier + _EXT.get(platform, "\0"):
            out[name] = None
        else:
            out[name] = lib.read_bytes()
    return out


_GUID_RE = re.compile(rb'(<fmiModelDescription\b[^>]*?\sguid=")[^"]*(")')
_DATE_RE = re.compile(rb'\sgenerationDateAndTime="[^"]*"')


def _model_description(xml: bytes, guid: str | None) -> bytes:
    """``modelDescription.xml`` with ``guid`` put in and ``generationDateAndTime`` left out (optional in
    FMI 2.0; a build date would make two builds of the same sources differ)."""
    xml = _DATE_RE.sub(b"", xml, count=1)
    if guid is not None:
        xml, n = _GUID_RE.subn(lambda m: m.group(1) + guid.encode() + m.group(2), xml, count=1)
        if n != 1:
            raise ValueError("modelDescription.xml has no guid attribute to set")
    return xml


def _rewrite(src: Path, dst: Path, replace: dict[str, bytes | None], add: dict[str, bytes]) -> None:
    """Copy the zip ``src`` to ``dst``: entries sorted by name, deflated (level 9), with
    :data:`ZIP_DATE` and a fixed mode (0755 for binaries, 0644 else); ``replace`` maps an entry to new
    bytes (None drops it), ``add`` adds entries."""
    entries: dict[str, bytes] = {}
    with zipfile.ZipFile(src) as zin:
        for info in zin.infolist():
            if info.is_dir():
                continue
            data = replace[info.filename] if info.filename in replace else zin.read(info)
            if data is not None:
                entries[info.filename] = data
    entries.update(add)
    with zipfile.ZipFile(dst, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zout:
        for name in sorted(entries):
            new = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            binary = name.startswith("binaries/") or name.endswith((".so", ".dll", ".dylib"))
            new.external_attr = _MODE_BINARY if binary else _MODE_FILE
            new.create_system = 3  # unix, whatever the build machine: the mode above is unix
            new.compress_type = zipfile.ZIP_DEFLATED
            zout.writestr(new, entries[name], compresslevel=9)


def finish_fmu(fmu: str | os.PathLike, model_identifier: str | None = None, *,
               reference: bool = True, python: str | None = None, guid: str | None = None) -> Path:
    """Swap in the gearte export library (dropping other platforms' stock binaries), set the GUID, add
    the reference result, and write the archive deterministically (in place).

    Parameters
    ----------
    fmu : path
        An FMU written by pythonfmu's ``FmuBuilder``.
    model_identifier : str, optional
        Its model identifier (default: the file's stem).
    reference : bool
        Run the default experiment (child process ``python -m gearte_export.reference``) and add its
        inputs and outputs under :data:`REF_DIR`.
    python : str, optional
        Interpreter for that child (default: this one).
    guid : str, optional
        The FMU's GUID (``gearte_build.fmu_guid``, derived from its sources); default: keep the one
        pythonfmu wrote (a random uuid1).
    """
    fmu = Path(fmu)
    ident = model_identifier or fmu.stem
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        md = z.read("modelDescription.xml")
    swapped = _swap_binaries(names, ident)
    swapped["modelDescription.xml"] = _model_description(md, guid)
    with tempfile.TemporaryDirectory(prefix=f"gearte_export_{ident}_") as tmp:
        stage = Path(tmp) / f"{ident}.fmu"
        _rewrite(fmu, stage, swapped, {})
        add = {}
        if reference:
            out = Path(tmp) / "ref"
            env = dict(os.environ, GEARTE_FMI_STDERR="0")
            proc = subprocess.run([python or sys.executable, "-m", "gearte_export.reference", str(stage),
                                   str(out)], capture_output=True, text=True, env=env,
                                  cwd=str(Path(__file__).resolve().parent.parent))
            if proc.returncode != 0:
                raise RuntimeError(f"reference run of {fmu.name} failed:\n{proc.stdout[-3000:]}\n"
                                   f"{proc.stderr[-3000:]}")
            for p in sorted(out.iterdir()):
                add[f"{REF_DIR}/{p.name}"] = p.read_bytes()
        final = Path(tmp) / f"{ident}.final.fmu"
        _rewrite(stage, final, {}, add)
        shutil.copyfile(final, fmu)
    return fmu
