"""Load the package an FMU carries in its ``resources/`` folder, under a private module name.

Why: every FMU loaded in one process shares ``sys.modules``. A plain ``import gearte_physics`` inside
an FMU returns whatever copy was imported first: the host's site-packages copy, or the copy bundled in
another FMU (possibly of another version, possibly extracted to a temp folder that no longer exists).
The FMU would then not run the physics it carries.

How: :func:`load_bundled` imports ``<resources>/<package>/__init__.py`` with
``importlib.util.spec_from_file_location(private_name, ..., submodule_search_locations=[folder])``,
registers it as ``sys.modules[private_name]`` and imports the submodules the FMU needs at once. The
private name carries a hash of the package's files (names and bytes), so

- byte-identical bundled copies share one loaded module: instances of one FMU, and the same FMU
  extracted again (fmpy's ``simulate_fmu`` extracts to a new temp folder on every call), load it
  once per process and can share expensive immutable model data keyed by the module name;
- a different bundled version, or a host that already imported the package by its public name, never
  shares with another copy: different bytes give a different private name, and the public name is
  never used;
- relative imports inside the package (``from .stiffness import mesh_stiffness``) resolve inside the
  bundled copy, because its ``__package__`` is the private name and its ``__path__`` the bundled folder;
- the listed submodules are imported while the folder exists (the host may delete an extracted FMU
  folder after the run; a lazy ``from .x import y`` inside a function then still works because the
  module is cached). List every submodule the FMU's code path uses, lazily imported ones included.
  Do not import everything blindly: importing ``scipy.integrate`` (``gearte_physics.reference``) into
  an FMU makes the non-Python host ``ecos`` crash when it unloads the FMU at exit.

Rule for bundled packages: import your own submodules **relatively** (``from . import x`` /
``from .x import y``). An absolute ``import gearte_physics.x`` inside the package would escape to the
host's copy; :func:`load_bundled` checks that no such import happened while loading and fails loudly.

Usage in a slave (``self.resources`` is the FMU's extracted ``resources/`` folder, passed by
pythonfmu; at build time it is the builder's staging folder)::

    physics = load_bundled("gearte_physics", self.resources, submodules=("presets", "dynamics"))
    physics.dynamics.GearPairSimulator(...)
    physics.__file__    # -> <resources>/gearte_physics/__init__.py of the first FMU folder that
                        #    carried these exact bytes: the copy this FMU runs
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Iterable

__all__ = ["load_bundled", "private_module_name", "PRIVATE_PREFIX"]

#: every privately loaded package is registered as ``sys.modules[PRIVATE_PREFIX + <hash> + "_" + name]``
PRIVATE_PREFIX = "_gearte_bundled_"


def _package_files(folder: Path) -> list[Path]:
    """Every file of the bundled package but compiled bytecode: the ``.py`` modules and their data (the
    step kernel's binary and C source), so two FMUs that differ only in a binary never share a module."""
    return sorted(p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts)


def _source_digest(folder: Path) -> str:
    h = hashlib.sha1()
    for path in _package_files(folder):
        h.update(path.relative_to(folder).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def private_module_name(package: str, folder: str | Path) -> str:
    """The ``sys.modules`` key :func:`load_bundled` uses for ``package`` loaded from ``folder``."""
    return f"{PRIVATE_PREFIX}{_source_digest(Path(folder).resolve())}_{package}"


def load_bundled(package: str, resources: str | Path, submodules: Iterable[str] = ()) -> ModuleType:
    """Import ``<resources>/<package>`` under a private name and return the package module.

    Parameters
    ----------
    package : str
        Folder name of the bundled package, e.g. ``"gearte_physics"``.
    resources : str or Path
        The folder holding it: the FMU's ``resources/`` (``self.resources`` in a pythonfmu slave). A
        ``file://`` URI is accepted.
    submodules : iterable of str
        Submodules to import now (``"dynamics"`` -> ``<private>.dynamics``), reachable afterwards as
        attributes of the returned package: everything the FMU uses, so that nothing is imported
        later from a folder the host may have deleted.

    Raises
    ------
    ImportError
        If the package is not in ``resources``, or if loading it imported the package by its public
        name (an absolute self-import that would run the host's copy).
    """
    res = str(resources)
    if res.startswith("file://"):
        res = res[len("file://"):]
    folder = (Path(res) / package).resolve()
    init = folder / "__init__.py"
    if not init.is_file():
        raise ImportError(f"package {package!r} is not bundled in {res!r} (no {init})")
    name = private_module_name(package, folder)
    subs = list(submodules)
    module = sys.modules.get(name)
    if module is None:
        public_before = {k for k in sys.modules if k == package or k.startswith(package + ".")}
        spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(folder)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
            for sub in subs:
                importlib.import_module(f"{name}.{sub}")
        except BaseException:
            for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
                del sys.modules[key]
            raise
        leaked = {k for k in sys.modules if k == package or k.startswith(package + ".")} - public_before
        if leaked:
            for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
                del sys.modules[key]
            raise ImportError(f"loading the bundled {package!r} from {folder} imported {sorted(leaked)} by "
                              f"their public name: use relative imports inside {package!r}")
    else:
        # Same bytes already loaded, maybe from a folder that is gone (an earlier extraction, a build
        # staging folder): load any submodule not imported yet from this identical copy.
        if not all(Path(p).is_dir() for p in module.__path__):
            module.__path__[:] = [str(folder)]
        for sub in subs:
            importlib.import_module(f"{name}.{sub}")
    return module
