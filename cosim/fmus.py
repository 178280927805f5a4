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
   (:func:`gearte_build.build_key`) and ``cosim/ssp.py``. A new version of the sources is a new
   folder; an unchanged one is built once and reused by every later run. Concurrent first runs
   serialise on a lock file; the folder is marked complete only after the SSP is written.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
from pathlib import Path

logger = logging.getLogger(__name__)

#: environment variable overriding the per-user cache folder
CACHE_ENV = "GEARTE_CACHE_DIR"
#: environment variable naming a prebuilt FMU folder (used as is, never built into)
FMU_DIR_ENV = "GEARTE_FMU_DIR"
_COMPLETE = ".complete"


def cache_root() -> Path:
    """``$GEARTE_CACHE_DIR``, else the platform's per-user cache folder for gearte."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("gearte", appauthor=False))


@functools.lru_cache(maxsize=None)
def version_key() -> str:
    """16 hex digits naming this version of the FMU set and its SSP (sources, builder, pythonfmu)."""
    import gearte_build

    from cosim import ssp

    h = hashlib.sha256(gearte_build.build_key().encode())
    h.update(Path(ssp.__file__).read_bytes())
    return h.hexdigest()[:16]


def cached_fmu_dir() -> Path:
    """The cache folder of this version (it may not be built yet: see :func:`ensure_fmus`)."""
    return cache_root() / "fmu" / version_key()


def build_fmus(out_dir: str | os.PathLike, force: bool = False) -> dict[str, Path]:
    """Build every FMU that is missing or stale in ``out_dir``, then write ``GearRig.ssp`` from them,
    and ``GearRig.fmu`` (the rig as one FMU, `cosim.rig_fmu`; linux64) beside it.

    Returns ``{name: path}`` for the FMUs and ``"GearRig"`` (the SSP).
    """
    import gearte_build

    from cosim.ssp import build_ssp

    from cosim.rig_fmu import build_next_to_ssp

    out_dir = Path(out_dir)
    paths = gearte_build.build_all(out_dir, force=force)
    paths["GearRig"] = Path(build_ssp(out_dir))
    build_next_to_ssp(out_dir)   # GearRig.fmu: the rig as one FMU (linux64), beside the SSP
    return paths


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


def building_notice(folder: Path, cache: bool = True) -> str:
    """The one line logged before a build (it takes seconds to a minute)."""
    once = "once per version, " if cache else ""
    return f"building the FMUs for gearte {project_version()} into {folder} ({once}a few seconds)"


def up_to_date(out_dir: str | os.PathLike) -> bool:
    """Whether every FMU in ``out_dir`` is built from the current sources and GearRig.ssp exists."""
    import gearte_build

    from cosim.ssp import SSP_NAME

    out_dir = Path(out_dir)
    return (out_dir / SSP_NAME).is_file() and all(gearte_build.is_up_to_date(s, out_dir)
                                                  for s in gearte_build.SLAVES)


def ensure_cached(log=None) -> Path:
    """The cache folder of this version, built first if it is not complete; returns its path.

    A build logs :func:`building_notice` at INFO on the ``cosim.fmus`` logger (the CLIs show it), or
    passes it to ``log`` if given. An unwritable or full cache folder is a ValueError naming the
    file and the way out; no partial file stays behind (the folder is marked complete last)."""
    folder = cached_fmu_dir()
    if (folder / _COMPLETE).is_file():
        return folder
    try:
        with _file_lock(folder.with_name(folder.name + ".lock")):
            if not (folder / _COMPLETE).is_file():
                (log or logger.info)(building_notice(folder))
                build_fmus(folder)
                (folder / _COMPLETE).write_text(version_key() + "\n")
    except OSError as exc:  # an unwritable or full cache folder: say where, and how to move it
        where = f" writing {exc.filename}" if exc.filename else ""
        raise ValueError(f"cannot build the FMUs into the cache {folder} ({exc.strerror or exc}{where}); set "
                         f"{CACHE_ENV} to a writable folder, or pass --fmu-dir") from None
    return folder


def resolve_fmu_dir(fmu_dir: str | os.PathLike | None = None, log=None) -> Path:
    """The folder holding the rig's FMUs and ``GearRig.ssp`` (see the module docstring's order).

    Raises
    ------
    ValueError
        ``fmu_dir`` (or ``$GEARTE_FMU_DIR``) is given but holds no ``GearRig.ssp``.
    """
    explicit, source = (fmu_dir, "--fmu-dir") if fmu_dir is not None else \
        (os.environ.get(FMU_DIR_ENV) or None, FMU_DIR_ENV)
    if explicit is None:
        folder = ensure_cached(log=log)
        from cosim.ssp import SSP_NAME

        problem = ssp_problem(folder / SSP_NAME)
        if problem:
            raise ValueError(f"the FMU cache {folder}: {SSP_NAME} is damaged ({problem}); rebuild it with "
                             f"`gear-cosim build-fmu --force`")
        return folder
    folder = Path(explicit)
    from cosim.ssp import SSP_NAME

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
