"""Shared fixtures.

``fmu_dir`` (session): a folder holding every FMU of ``build_fmu.SLAVES`` (and ``GearRig.ssp`` when
``cosim.ssp.build_ssp`` exists), built once per test session by ``build_fmu.build_all`` into a temp
folder. ``fmu_paths`` (session): the ``{name: Path}`` that ``build_all`` returned.

Set ``GEARTE_FMU_DIR=<folder>`` to reuse FMUs built beforehand (``build_all`` still rebuilds any that
are stale, so the folder must be writable).
"""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session")
def fmu_paths(tmp_path_factory) -> dict:
    import build_fmu

    out = os.environ.get("GEARTE_FMU_DIR") or tmp_path_factory.mktemp("fmu")
    return build_fmu.build_all(out)


@pytest.fixture(scope="session")
def fmu_dir(fmu_paths) -> Path:
    return Path(next(iter(fmu_paths.values()))).parent
