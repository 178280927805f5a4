"""Shared fixtures.

``fmu_dir`` (session): a folder holding every FMU of ``build_fmu.SLAVES`` (and ``GearRig.ssp`` when
``cosim.ssp.build_ssp`` exists), built once per test session by ``build_fmu.build_all`` into a temp
folder. ``fmu_paths`` (session): the ``{name: Path}`` that ``build_all`` returned.

Set ``GEARTE_FMU_DIR=<folder>`` to test FMUs built beforehand (e.g. ``python build_fmu.py --out
<folder>``): they are used as they are, not rebuilt.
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

    prebuilt = os.environ.get("GEARTE_FMU_DIR")
    if prebuilt:
        return {p.stem: p for p in sorted(Path(prebuilt).glob("*.fmu")) + sorted(Path(prebuilt).glob("*.ssp"))}
    return build_fmu.build_all(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def fmu_dir(fmu_paths) -> Path:
    return Path(next(iter(fmu_paths.values()))).parent
