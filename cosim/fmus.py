"""Where the rig's FMUs and ``GearRig.ssp`` come from: built on demand, once per version, into a
per-user cache.

Resolution order of the FMU folder (:func:`resolve_fmu_dir`):

1. an explicit folder (``--fmu-dir DIR`` or ``fmu_dir=``), used as it is (must hold ``GearRig.ssp``;
   ``gear-cosim build-fmu --out DIR`` writes one);
2. ``$GEARTE_FMU_DIR``, used the same way;
3. the cache: ``<cache>/fmu/<key>/`` where ``<cache>`` is ``$GEARTE_CACHE_DIR`` or the platform's
   per-user cache folder (``platformdirs.user_cache_dir("gearte")``: ``~/.cache/gearte`` on Linux,
   ``~/Library/Caches/gearte`` on macOS, ``%LOCALAPPDATA%\\gearte\\Cache`` on Windows), and
   ``<key>`` the first 16 hex digits of a SHA-256 over every FMU's source hash
   (:func:`gearte_build.build_key`), ``cosim/ssp.py`` and what ``GearRig.fmu`` is made of
   (:func:`rig_fmu_key`). A new version of the sources is a new
   folder; an unchanged one is built once and reused by every later run. Concurrent first runs
   serialise on a lock file; the folder is marked complete only after the SSP is written.

Two builds of the FMU set exist (:data:`FMU_BUILDS`): ``"pythonfmu"`` (every FMU a pythonfmu build:
Python with numpy and scipy in the host process) and ``"native"`` (the native C builds that exist,
`gearte_native.MODELS`, and the pythonfmu build of the others, `gearte_native.NOT_YET_NATIVE`).
:data:`DEFAULT_FMU_BUILD` is the one run unless a grid (``fmu_build``) or a CLI (``--fmu-build``)
says otherwise. The native set is cached the same way, in ``<cache>/fmu-native/<key>/``, its key
covering the native sources' stamp too. An explicit folder holds one build or the other
(:func:`fmu_set_build` tells which from the FMUs' model descriptions).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
from pathlib import Path

from cosim import doc_url

logger = logging.getLogger(__name__)

#: environment variable overriding the per-user cache folder
CACHE_ENV = "GEARTE_CACHE_DIR"
#: environment variable naming a prebuilt FMU folder (used as is, never built into)
FMU_DIR_ENV = "GEARTE_FMU_DIR"
_COMPLETE = ".complete"

FMU_BUILDS = ("native", "pythonfmu")
"""The builds of the rig's FMU set: the native C FMUs (where they exist), or every FMU by pythonfmu."""
DEFAULT_FMU_BUILD = "native"
"""The build `simulate`, `batch` and the demo run unless told otherwise (grid key ``fmu_build``,
``--fmu-build``)."""


#: the build a run takes when none is named and its fault is the JSON object form: the native GearPair
#: parses only the grammar and the class form (docs/faults.md), the pythonfmu one every form
JSON_FAULT_BUILD = "pythonfmu"


def json_fault_refusal(build: str, json_scenarios, remedy: str | None = None) -> str | None:
    """Why FMUs of `build` cannot run scenarios whose fault is the JSON object form (`json_scenarios`:
    their ids or fault texts), or None (none there, or a build that parses it); `remedy`: how to ask
    for the other build (default: the grid key and the batch option)."""
    names = list(json_scenarios)
    if build != "native" or not names:
        return None
    shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    remedy = remedy or f"fmu_build = \"{JSON_FAULT_BUILD}\" (--fmu-build {JSON_FAULT_BUILD})"
    return (f"fault: the native GearPair does not parse the JSON fault form ({shown}); run these with "
            f"{remedy}, or give the fault in the text grammar (crack:<pct>@<tooth>, ...: {doc_url('faults.md')})")


def fmu_build_problem(value, name: str = "fmu_build") -> str | None:
    """Why `value` is not an FMU build (None if it is one of :data:`FMU_BUILDS`), naming `name`."""
    if isinstance(value, str) and value in FMU_BUILDS:
        return None
    return f"{name} must be one of {', '.join(FMU_BUILDS)}, got {value!r}"


def check_fmu_build(value, name: str = "fmu_build") -> str:
    """`value` if it is an FMU build, else a ValueError naming `name` and the allowed values."""
    why = fmu_build_problem(value, name)
    if why:
        raise ValueError(why)
    return value


def cache_root() -> Path:
    """``$GEARTE_CACHE_DIR``, else the platform's per-user cache folder for gearte."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("gearte", appauthor=False))


@functools.lru_cache(maxsize=None)
def version_key(build: str = "pythonfmu") -> str:
    """16 hex digits naming this version of the FMU set of `build` and its SSP (sources, builder,
    pythonfmu; for the native set also the native sources' stamp and which models are native)."""
    import gearte_build

    from cosim import ssp

    h = hashlib.sha256(gearte_build.build_key().encode())
    h.update(Path(ssp.__file__).read_bytes())
    h.update(rig_fmu_key())
    if check_fmu_build(build) == "native":
        import gearte_native

        h.update(f"\0native\0{gearte_native.stamp()}\0{','.join(gearte_native.MODELS)}".encode())
    return h.hexdigest()[:16]


def rig_fmu_key() -> bytes:
    """What ``GearRig.fmu`` (written into every FMU folder beside ``GearRig.ssp``) is made of besides
    the FMUs: its writer ``cosim/rig_fmu.py`` and its committed binaries. Part of :func:`version_key`,
    so a change of either is a new cache folder (it was not: a cached folder kept the old GearRig.fmu)."""
    from cosim import rig_fmu

    parts = [Path(rig_fmu.__file__).read_bytes()]
    for platform in ("linux64", "win64"):
        binary = rig_fmu.binary_path(platform)
        parts.append(binary.read_bytes() if binary.is_file() else b"")
    return b"\0".join(hashlib.sha256(part).digest() for part in parts)


def cached_fmu_dir(build: str = DEFAULT_FMU_BUILD) -> Path:
    """The cache folder of this version of `build` (it may not be built yet: see :func:`ensure_cached`)."""
    return cache_root() / ("fmu" if check_fmu_build(build) == "pythonfmu" else "fmu-native") / version_key(build)


def native_models() -> tuple[str, ...]:
    """The FMUs of the native set built natively (`gearte_native.MODELS`); the others are pythonfmu."""
    import gearte_native

    return tuple(gearte_native.MODELS)


def build_fmus(out_dir: str | os.PathLike, force: bool = False, build: str = "pythonfmu") -> dict[str, Path]:
    """Build the FMU set of `build` into ``out_dir`` (those missing or stale), then write
    ``GearRig.ssp`` from them, and ``GearRig.fmu`` (the rig as one FMU over the same set,
    `cosim.rig_fmu`; linux64) beside it.

    ``build="native"``: the native FMUs (`gearte_native.package.build_native_fmus`, always packed
    anew: deterministic bytes) and the pythonfmu build of the others. Returns ``{name: path}`` for the
    FMUs and ``"GearRig"``.
    """
    import gearte_build

    from cosim.rig_fmu import build_next_to_ssp
    from cosim.ssp import build_ssp

    out_dir = Path(out_dir)
    if check_fmu_build(build) == "native":
        from gearte_native import package

        paths = package.build_native_fmus(out_dir)
        others = [sl.name for sl in gearte_build.SLAVES if sl.name not in paths]
        if others:   # (only=[] would mean every slave: the native ones overwritten)
            paths.update(gearte_build.build_all(out_dir, force=force, only=others))
    else:
        paths = gearte_build.build_all(out_dir, force=force)
    paths["GearRig"] = Path(build_ssp(out_dir))
    build_next_to_ssp(out_dir)   # GearRig.fmu: the rig as one FMU (linux64), beside the SSP
    return paths


def _kind_of(fmu_zip) -> str:
    """``"native"`` or ``"pythonfmu"`` of an open FMU archive (its modelDescription's generationTool)."""
    import xml.etree.ElementTree as ET

    tool = (ET.fromstring(fmu_zip.read("modelDescription.xml")).get("generationTool") or "").lower()
    return "native" if tool.startswith("gearte native") else "pythonfmu"


def fmu_kind(fmu_path: str | os.PathLike) -> str | None:
    """``"native"`` or ``"pythonfmu"``: which build an FMU file is (its modelDescription's
    generationTool); None when it cannot be read."""
    import xml.etree.ElementTree as ET
    import zipfile

    try:
        with zipfile.ZipFile(fmu_path) as z:
            return _kind_of(z)
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None


def ssp_fmu_kinds(ssp_path: str | os.PathLike) -> dict[str, str | None]:
    """{FMU name: :func:`fmu_kind`} of the FMUs ``GearRig.ssp`` carries (the ones a run runs); {}
    when it cannot be read."""
    import io
    import xml.etree.ElementTree as ET
    import zipfile

    kinds: dict[str, str | None] = {}
    try:
        with zipfile.ZipFile(ssp_path) as ssp:
            for name in sorted(n for n in ssp.namelist() if n.endswith(".fmu")):
                try:
                    with zipfile.ZipFile(io.BytesIO(ssp.read(name))) as z:
                        kinds[Path(name).stem] = _kind_of(z)
                except (KeyError, zipfile.BadZipFile, ET.ParseError):
                    kinds[Path(name).stem] = None
    except (OSError, zipfile.BadZipFile):
        return {}
    return kinds


def fmu_set_build(folder: str | os.PathLike) -> str:
    """Which build the FMU set in `folder` is: ``"native"`` when every FMU that has a native build
    (:func:`native_models`) is native there, ``"pythonfmu"`` when none of its FMUs is; a ValueError
    naming the folder for a mix of both (or no FMU).

    The FMUs are those ``GearRig.ssp`` carries (what a run runs; a folder may hold the SSP alone) and
    the folder's own ``*.fmu`` files; an FMU of one build there and of the other in the SSP is a
    ValueError too (the SSP was written from other FMUs than those beside it)."""
    from cosim.rig_fmu import FMU_NAME   # the rig as one FMU over the set: not one of its members
    from cosim.ssp import SSP_NAME

    loose = {f.stem: fmu_kind(f) for f in sorted(Path(folder).glob("*.fmu")) if f.name != FMU_NAME}
    inside = ssp_fmu_kinds(Path(folder) / SSP_NAME) if (Path(folder) / SSP_NAME).is_file() else {}
    differ = sorted(n for n in inside if n in loose and loose[n] != inside[n])
    if differ:
        n = differ[0]
        raise ValueError(f"{folder}: {SSP_NAME} carries the {inside[n]} {n}, the folder's {n}.fmu is the "
                         f"{loose[n]} one (the SSP was written from other FMUs): rebuild it with "
                         f"`gear-cosim build-fmu --native --out {folder}` or `gear-cosim build-fmu --out {folder}`")
    kinds = {**loose, **inside}
    natives = sorted(k for k, v in kinds.items() if v == "native")
    if kinds and not natives:
        return "pythonfmu"
    if natives and all(kinds.get(m) == "native" for m in native_models()):
        return "native"
    if not kinds:
        raise ValueError(f"{folder} holds no FMU (.fmu files)")
    others = sorted(m for m in native_models() if kinds.get(m) != "native")
    raise ValueError(f"{folder} holds a mix of native ({', '.join(natives)}) and pythonfmu ({', '.join(others)}) "
                     f"FMUs: rebuild it with `gear-cosim build-fmu --native --out {folder}` or "
                     f"`gear-cosim build-fmu --out {folder}`")


@contextlib.contextmanager
def _file_lock(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        try:
            import fcntl
        except ImportError:  # Windows: builds still write each file atomically
            yield
            return
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def project_version() -> str:
    """The installed distribution's version (pyproject), else the physics package's (a checkout)."""
    try:
        from importlib.metadata import version

        return version("gearte")
    except Exception:  # not installed
        from gearte_physics import __version__

        return __version__


def building_notice(folder: Path, cache: bool = True, build: str = "pythonfmu") -> str:
    """The one line logged before a build (it takes seconds to a minute)."""
    once = "once per version, " if cache else ""
    which = "the native FMUs" if build == "native" else "the FMUs"
    return f"building {which} for gearte {project_version()} into {folder} ({once}a few seconds)"


def resolved_fmu_build(folder: str | os.PathLike, fmu_dir: str | os.PathLike | None = None) -> str:
    """:func:`fmu_set_build` of the folder :func:`resolve_fmu_dir` gave for `fmu_dir`, its ValueError
    naming where the folder came from (``--fmu-dir``, ``$GEARTE_FMU_DIR``)."""
    try:
        return fmu_set_build(folder)
    except ValueError as exc:
        explicit = fmu_dir is not None or os.environ.get(FMU_DIR_ENV)
        where = ("--fmu-dir" if fmu_dir is not None else FMU_DIR_ENV) if explicit else "the FMU cache"
        raise ValueError(f"{where} {exc}") from None


def up_to_date(out_dir: str | os.PathLike, build: str = "pythonfmu") -> bool:
    """Whether every FMU in ``out_dir`` is built from the current sources and GearRig.ssp exists (for
    the native set: the pythonfmu ones; the native ones are packed anew by every build)."""
    import gearte_build

    from cosim.ssp import SSP_NAME

    out_dir = Path(out_dir)
    native = native_models() if check_fmu_build(build) == "native" else ()
    return (out_dir / SSP_NAME).is_file() and all(gearte_build.is_up_to_date(s, out_dir)
                                                  for s in gearte_build.SLAVES if s.name not in native)


def ensure_cached(log=None, build: str = DEFAULT_FMU_BUILD) -> Path:
    """The cache folder of this version of `build`, built first if it is not complete; returns its path.

    A build logs :func:`building_notice` at INFO on the ``cosim.fmus`` logger (the CLIs show it), or
    passes it to ``log`` if given. An unwritable or full cache folder is a ValueError naming the
    file and the way out; no partial file stays behind (the folder is marked complete last)."""
    folder = cached_fmu_dir(build)
    if (folder / _COMPLETE).is_file():
        return folder
    try:
        with _file_lock(folder.with_name(folder.name + ".lock")):
            if not (folder / _COMPLETE).is_file():
                (log or logger.info)(building_notice(folder, build=build))
                build_fmus(folder, build=build)
                (folder / _COMPLETE).write_text(version_key(build) + "\n")
    except OSError as exc:  # an unwritable or full cache folder: say where, and how to move it
        where = f" writing {exc.filename}" if exc.filename else ""
        raise ValueError(f"cannot build the FMUs into the cache {folder} ({exc.strerror or exc}{where}); set "
                         f"{CACHE_ENV} to a writable folder, or pass --fmu-dir") from None
    return folder


def resolve_fmu_dir(fmu_dir: str | os.PathLike | None = None, log=None, build: str | None = None) -> Path:
    """The folder holding the rig's FMUs and ``GearRig.ssp`` (see the module docstring's order).

    `build` (one of :data:`FMU_BUILDS`): the cache folder of that build (None: of
    :data:`DEFAULT_FMU_BUILD`); an explicit folder must then hold that build (None: any one).

    Raises
    ------
    ValueError
        ``fmu_dir`` (or ``$GEARTE_FMU_DIR``) is given but holds no ``GearRig.ssp``, or another build
        than `build`; `build` is none of :data:`FMU_BUILDS`.
    """
    if build is not None:
        check_fmu_build(build)
    explicit, source = (fmu_dir, "--fmu-dir") if fmu_dir is not None else \
        (os.environ.get(FMU_DIR_ENV) or None, FMU_DIR_ENV)
    if explicit is None:
        folder = ensure_cached(log=log, build=build or DEFAULT_FMU_BUILD)
        from cosim.ssp import SSP_NAME

        problem = ssp_problem(folder / SSP_NAME)
        if problem:
            raise ValueError(f"the FMU cache {folder}: {SSP_NAME} is damaged ({problem}); rebuild it with "
                             f"`gear-cosim build-fmu --force`")
        return folder
    folder = Path(explicit)
    from cosim.ssp import SSP_NAME

    if build is not None and (folder / SSP_NAME).is_file():
        try:
            held = fmu_set_build(folder)
        except ValueError as exc:
            raise ValueError(f"{source} {exc}") from None
        if held != build:
            how = "--native " if build == "native" else ""
            raise ValueError(f"{source} {folder} holds the {held} FMUs, not the {build} ones asked for: "
                             f"build those with `gear-cosim build-fmu {how}--out DIR`, or leave {source} unset "
                             f"to use the cache")

    if not (folder / SSP_NAME).is_file():
        raise ValueError(f"{source} {folder} holds no {SSP_NAME}: build it with "
                         f"`gear-cosim build-fmu --out {folder}`, or leave {source} unset to use the cache")
    problem = ssp_problem(folder / SSP_NAME)
    if problem:
        raise ValueError(f"{source} {folder}: {SSP_NAME} is damaged ({problem}); rebuild it with "
                         f"`gear-cosim build-fmu --out {folder} --force`, or leave {source} unset to use the cache")
    return folder


def ssp_problem(ssp_path: str | os.PathLike) -> str | None:
    """Why ``GearRig.ssp`` cannot run (None if it can): not a zip, a member that fails its CRC, an FMU
    its SSD names that it does not carry, or such an FMU that is not a complete zip with a
    modelDescription.xml. Reads every byte once (~10 ms); remembered per path, size and mtime."""
    p = Path(ssp_path)
    try:
        st = p.stat()
    except OSError as exc:
        return exc.strerror or str(exc)
    return _ssp_problem(str(p.resolve()), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=16)
def _ssp_problem(path: str, _size: int, _mtime_ns: int) -> str | None:
    import io
    import zipfile

    from cosim.ssp import SSD_NAME, read_ssd

    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
            if bad is not None:
                return f"member {bad} fails its CRC check"
            names = set(z.namelist())
            if SSD_NAME not in names:
                return f"no {SSD_NAME}"
            topo = read_ssd(z.read(SSD_NAME))
            for comp in topo.components:
                src = comp.source
                if src not in names:
                    return f"it names {src} but does not carry it"
                try:
                    with zipfile.ZipFile(io.BytesIO(z.read(src))) as fmu:
                        if fmu.testzip() is not None or "modelDescription.xml" not in fmu.namelist():
                            return f"{src} is incomplete"
                except zipfile.BadZipFile:
                    return f"{src} is not a complete FMU (zip)"
    except zipfile.BadZipFile:
        return "not a complete zip file"
    except (OSError, EOFError, KeyError, ValueError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


def fmu_parameter_names(fmu_path: str | os.PathLike) -> set[str]:
    """Names of the variables a (GearPair) FMU declares, read from its modelDescription.xml
    (empty when the file cannot be read)."""
    import xml.etree.ElementTree as ET
    import zipfile

    try:
        with zipfile.ZipFile(fmu_path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return set()
    return {v.get("name") for v in root.iter("ScalarVariable")}
