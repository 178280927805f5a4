"""gearte_native: the native FMI 2.0 co-simulation FMUs, compiled from C99 (no Python in the process).

Layout (as modelica/Reference-FMUs):

- ``src/``: the shared FMI layer (``fmu.c``: call sequence, argument checks, logging, parameter
  ranges, FMU state get/set/serialize with every slot validated), numpy's random streams in C
  (``rng.c``: SeedSequence + PCG64, random, uniform, standard_normal, normal: bit-identical draws) and
  the seeded wander (``wander.c``);
- one folder per model (``ServoMotor/``, ``PowderBrake/``, ``GearPair/``): ``model.c`` (the equations, a
  port of ``gearte_physics`` and of the slave), ``config.h`` (its data), ``variables.h`` (GENERATED from
  the pythonfmu slave's variable table by :mod:`gearte_native.codegen`);
- ``GearPair/`` also holds GearPair's C physics, one file per gearte_physics module (the simulator,
  ``simulator.c``, runs the step kernel ``gearte_physics/_kernel/step_kernel.c``): the gear geometry, Brent's method, the faults and their grammar, the potential-energy mesh
  stiffness of every fault, the corner gaps and their tables, specimens and mountings from their
  numbers, the pair-error table, the mesh model's matrices, the housing chain and its ``housing_modes``
  grammar (tested against gearte_physics by tests/test_native_stiffness.py, test_native_faults.py,
  test_native_gaps.py, test_native_specimens.py, test_native_mesh_model.py, test_native_housing.py);
- ``host/gearte_host.c``: a small FMI 2.0 CS importer in C for the tests (dlopen/LoadLibrary, set,
  step, CSV);
- ``binaries/linux64``, ``binaries/win64``: the committed builds (gcc, mingw-w64), rebuilt by
  ``build.sh`` and stamped with :func:`source_sha256` in ``SOURCES.sha256``.

Every gearte FMU has a native build (:data:`NOT_YET_NATIVE` is empty).

This module imports only the standard library (``build.sh`` runs it with any Python 3).
"""

from __future__ import annotations

import hashlib
import sys
import uuid
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: the models built natively (one folder each)
MODELS = ("ServoMotor", "PowderBrake", "GearPair")
#: the gearte FMUs that have no native build yet (the pythonfmu build is the only one)
NOT_YET_NATIVE = ()
#: what the binaries are built for: FMI platform folder -> binary suffix
PLATFORMS = {"linux64": ".so", "win64": ".dll"}
#: the host's executables per platform
HOST_EXECUTABLES = {"linux64": "gearte_host", "win64": "gearte_host.exe"}
STAMP = HERE / "SOURCES.sha256"

#: the files the binaries are built from (relative to this folder), in hashing order
SOURCE_PATTERNS = ("build.sh", "codegen.py", "src/*.h", "src/*.c", "host/*.c",
                   *(f"{m}/{ext}" for m in (*MODELS, *NOT_YET_NATIVE) for ext in ("*.h", "*.c")))

#: files outside this folder the binaries are built from (relative to it), hashed after the patterns'
#: files: the step kernel's folder, whose C both builds compile: the step kernel (GearPair/pair_model.h
#: includes its header for gk_model; GearPair.so/.dll compile step_kernel.c: the simulator's step), the
#: exact exponential (expm.h, expm.c), the exact step's table core (system_matrices.h, exact_step.h/.c,
#: eigen.h/.c), the static equilibrium's linear algebra (linsolve.h/.c) and the tip-corner gap's Chebyshev
#: interpolant (corner_gap.h/.c: GearPair/gaps.c's corner and broken-tooth gap tables)
SHARED_SOURCES = tuple(f"../gearte_physics/_kernel/{f}" for f in (
    "step_kernel.h", "step_kernel.c", "expm.h", "expm.c", "system_matrices.h", "exact_step.h", "exact_step.c",
    "eigen.h", "eigen.c", "linsolve.h", "linsolve.c", "corner_gap.h", "corner_gap.c"))

#: the namespace of the native FMUs' GUIDs (a different FMU from the pythonfmu one of the same name)
GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "urn:gearte:fmu:native")


def source_files() -> list[Path]:
    """The C sources, headers and build files of every native binary, in hashing order."""
    files = []
    for pattern in SOURCE_PATTERNS:
        files += sorted(HERE.glob(pattern))
    return files + [HERE / name for name in SHARED_SOURCES]


def source_sha256() -> str:
    """SHA-256 over :func:`source_files` (names and bytes): what ``SOURCES.sha256`` must hold and what
    each binary reports (``gearte_native_source_sha256``)."""
    h = hashlib.sha256()
    for path in source_files():
        h.update(Path(*path.parts[len(HERE.parts):]).as_posix().encode() + b"\0")   # "../x" for a shared one
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()


def stamp() -> str:
    """The source hash the committed binaries were built from (``SOURCES.sha256``)."""
    return STAMP.read_text().split()[0] if STAMP.is_file() else ""


def model_guid(name: str, sha256: str | None = None) -> str:
    """The GUID of native FMU ``name`` built from sources of hash ``sha256`` (default: the stamp)."""
    return str(uuid.uuid5(GUID_NAMESPACE, f"{name}:{stamp() if sha256 is None else sha256}"))


def binary(name: str, platform: str) -> Path:
    """The committed binary of model ``name`` for ``platform`` (``linux64``, ``win64``)."""
    return HERE / "binaries" / platform / f"{name}{PLATFORMS[platform]}"


def host_executable(platform: str) -> Path:
    """The committed C host for ``platform``."""
    return HERE / "binaries" / platform / HOST_EXECUTABLES[platform]


def main(argv=None) -> int:
    """``python -m gearte_native sha256 | guid NAME | header NAME`` (used by build.sh)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ["sha256"]:
        print(source_sha256())
    elif len(args) == 3 and args[0] == "guid":
        print(model_guid(args[1], args[2]))
    elif len(args) == 2 and args[0] == "header":
        from .codegen import variables_header

        sys.stdout.write(variables_header(args[1]))
    elif args == ["ziggurat-tables"]:
        from .codegen import ziggurat_tables_header

        sys.stdout.write(ziggurat_tables_header())
    elif args == ["faults-constants"]:
        from .codegen import faults_constants_header

        sys.stdout.write(faults_constants_header())
    elif args == ["presets-constants"]:
        from .codegen import presets_constants_header

        sys.stdout.write(presets_constants_header())
    elif args == ["housing-constants"]:
        from .codegen import housing_constants_header

        sys.stdout.write(housing_constants_header())
    elif args == ["pytext-constants"]:
        from .codegen import pytext_constants_header

        sys.stdout.write(pytext_constants_header())
    elif args == ["stiffness-constants"]:
        from .codegen import stiffness_constants_header

        sys.stdout.write(stiffness_constants_header())
    else:
        print("usage: python -m gearte_native sha256 | guid NAME SHA256 | header NAME | stiffness-constants | faults-constants | "
          "presets-constants | housing-constants | pytext-constants | "
          "ziggurat-tables",
          file=sys.stderr)
        return 2
    return 0
