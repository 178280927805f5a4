"""Shared fixtures.

``fmu_dir`` (session): a folder holding every FMU of ``gearte_build.SLAVES`` and ``GearRig.ssp``,
built once per test session by ``cosim.fmus.build_fmus`` into a temp folder. ``fmu_paths`` (session):
the ``{name: Path}`` that ``build_fmus`` returned.

Set ``GEARTE_FMU_DIR=<folder>`` to test FMUs built beforehand (e.g. ``gear-cosim build-fmu --out
<folder>``): they are used as they are, not rebuilt.

``native_fmu_paths`` (session): the same for the native FMU set (``build_fmus(..., build="native")``,
which packs the binaries of the ``gearte_native`` that is imported: under
``fmu_src/gearte_native/sanitize_check.sh`` its ASan/UBSan copy); ``GEARTE_NATIVE_FMU_DIR=<folder>``
(e.g. ``gear-cosim build-fmu --native --out <folder>``) uses FMUs built beforehand.

The per-user FMU cache is moved to a session temp folder (``GEARTE_CACHE_DIR``), so tests never
read or write the user's cache.
"""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session", autouse=True)
def _private_fmu_cache(tmp_path_factory):
    if "GEARTE_CACHE_DIR" not in os.environ:
        os.environ["GEARTE_CACHE_DIR"] = str(tmp_path_factory.mktemp("gearte_cache"))
    yield


@pytest.fixture(scope="session")
def fmu_paths(tmp_path_factory) -> dict:
    from cosim.fmus import build_fmus

    prebuilt = os.environ.get("GEARTE_FMU_DIR")
    if prebuilt:
        return {p.stem: p for p in sorted(Path(prebuilt).glob("*.fmu")) + sorted(Path(prebuilt).glob("*.ssp"))}
    return build_fmus(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def native_fmu_paths(tmp_path_factory) -> dict:
    from cosim.fmus import build_fmus

    prebuilt = os.environ.get("GEARTE_NATIVE_FMU_DIR")
    if prebuilt:
        return {p.stem: p for p in sorted(Path(prebuilt).glob("*.fmu")) + sorted(Path(prebuilt).glob("*.ssp"))}
    return build_fmus(tmp_path_factory.mktemp("fmu-native"), build="native")


@pytest.fixture(scope="session")
def fmu_dir(fmu_paths) -> Path:
    return Path(next(iter(fmu_paths.values()))).parent


@pytest.fixture(scope="session")
def native_fmu_dir(native_fmu_paths) -> Path:
    return Path(next(iter(native_fmu_paths.values()))).parent
