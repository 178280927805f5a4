#!/usr/bin/env bash
# Rebuild the native FMU binaries and the C test host from the C sources of this folder.
# Maintainers only: users get the committed binaries and never need a compiler.
#
#   bash fmu_src/gearte_native/build.sh        (PYTHON: a Python with gearte installed, default .venv/bin/python
#                                               or python3; needs gcc, and x86_64-w64-mingw32-gcc for win64)
#
# 1. regenerates <Model>/variables.h from the pythonfmu slaves' variable table, and
#    GearPair/stiffness_constants.h, faults_constants.h, housing_constants.h, presets_constants.h from
#    gearte_physics and pytext_constants.h from this Python's str (gearte_native.codegen); src/ziggurat_tables.h
#    (numpy's normal sampler's tables, recovered from numpy's draws) only if absent or REGENERATE_ZIGGURAT=1;
# 2. hashes the sources (gearte_native.source_sha256) and derives each FMU's GUID from that hash;
# 3. compiles binaries/linux64/<Model>.so and binaries/win64/<Model>.dll (C99, -Wall -Wextra -pedantic
#    -Werror: no warning), the host gearte_host / gearte_host.exe, and the test libraries of the RNG and
#    of GearPair's C physics so far (libgearte_rng.so, libgearte_stiffness.so), and the master's C step
#    loop libgearte_rigloop.so (cosim/rig_loop.py) and GearRig.fmu's binaries GearRig.so / GearRig.dll (cosim/rig_fmu.py);
# 4. writes the hash to SOURCES.sha256 (tests/test_native_build.py checks stamp, sources and binaries).
# Flags: -ffp-contract=off (no fused multiply-add: the arithmetic is the Python build's), -O2 (-O3 for
# GearPair's library), and the
# win64 DLLs link libgcc statically, so they import KERNEL32 and msvcrt only.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
KERNEL="$ROOT/fmu_src/gearte_physics/_kernel"   # the step kernel's folder: its C is shared with GearPair
# (the step, the exact exponential, the tables' core, the equilibrium's solve: gearte_native.SHARED_SOURCES)
KERNEL_C=("$KERNEL/step_kernel.c" "$KERNEL/expm.c" "$KERNEL/exact_step.c" "$KERNEL/eigen.c" "$KERNEL/linsolve.c" "$KERNEL/corner_gap.c")
PYTHON=${PYTHON:-$( [ -x "$ROOT/.venv/bin/python" ] && echo "$ROOT/.venv/bin/python" || echo python3 )}
MODELS="ServoMotor PowderBrake GearPair"
CFLAGS="-std=c99 -O2 -ffp-contract=off -Wall -Wextra -pedantic -Werror"
export PYTHONPATH="$ROOT/fmu_src${PYTHONPATH:+:$PYTHONPATH}"

for m in $MODELS; do
    "$PYTHON" -m gearte_native header "$m" > "$HERE/$m/variables.h.new"
    mv "$HERE/$m/variables.h.new" "$HERE/$m/variables.h"
done
# numpy's ziggurat tables: recovered from numpy's draws (about a minute), so only when absent or asked
if [ ! -f "$HERE/src/ziggurat_tables.h" ] || [ "${REGENERATE_ZIGGURAT:-0}" = "1" ]; then
    "$PYTHON" -m gearte_native ziggurat-tables > "$HERE/src/ziggurat_tables.h.new"
    mv "$HERE/src/ziggurat_tables.h.new" "$HERE/src/ziggurat_tables.h"
fi
for part in stiffness faults housing pytext presets; do
    "$PYTHON" -m gearte_native $part-constants > "$HERE/GearPair/${part}_constants.h.new"
    mv "$HERE/GearPair/${part}_constants.h.new" "$HERE/GearPair/${part}_constants.h"
done
SHA=$("$PYTHON" -m gearte_native sha256)

build() {  # build <cc> <platform> <suffix> <extra flags...>
    local cc=$1 platform=$2 suffix=$3; shift 3
    local out="$HERE/binaries/$platform"
    mkdir -p "$out"
    for m in $MODELS; do
        local guid flags=$CFLAGS
        local sources=("$HERE/src/fmu.c" "$HERE/$m/model.c" "$HERE/src/wander.c" "$HERE/src/rng.c")
        if [ "$m" = GearPair ]; then
            # GearPair's C physics, the simulator and the step kernel; -O3 as its library (vectorised
            # small-matrix products, the arithmetic -O2's); mingw's own printf (correctly rounded, as
            # glibc's: the remainder of a communication step is rounded to 1 ps through it)
            sources=("$HERE/src/fmu.c" "$HERE"/GearPair/*.c "${KERNEL_C[@]}" "$HERE/src/wander.c" "$HERE/src/rng.c")
            flags="${CFLAGS/-O2/-O3} -D__USE_MINGW_ANSI_STDIO=1"
        fi
        guid=$("$PYTHON" -m gearte_native guid "$m" "$SHA")
        "$cc" $flags -shared -DMODEL_GUID="\"$guid\"" \
            -DGEARTE_SOURCE_SHA256="\"$SHA\"" -I"$HERE/$m" -I"$HERE/src" "$@" \
            -o "$out/$m$suffix" "${sources[@]}" -lm
    done
}

build gcc linux64 .so -include "$HERE/src/glibc_compat.h" -fPIC -fvisibility=hidden -Wl,--no-undefined -static-libgcc
gcc $CFLAGS -shared -fPIC -include "$HERE/src/glibc_compat.h" -DGEARTE_SOURCE_SHA256="\"$SHA\"" -I"$HERE/src" -o "$HERE/binaries/linux64/libgearte_rng.so" \
    "$HERE/src/rng.c" "$HERE/src/wander.c" "$HERE/host/rng_exports.c" -lm
# GearPair's C physics so far (geometry, Brent, faults and their grammar, the mesh stiffness, the corner
# gaps and tables, specimens and mountings from their numbers, the pair-error table, the mesh model's
# system matrices, the exact step's tables): a library
# for the tests, not an FMU (tests/test_native_build.py compiles its sources with mingw-w64 too)
GEARPAIR_SOURCES=($(ls "$HERE"/GearPair/*.c | grep -v '/model\.c$') "${KERNEL_C[@]}" "$HERE/src/rng.c")
# -O3: the small-matrix products of the tables (_kernel/exact_step.c, expm.c) vectorise fully; no -ffast-math, so the
# arithmetic is -O2's
gcc ${CFLAGS/-O2/-O3} -shared -fPIC -include "$HERE/src/glibc_compat.h" -DGEARTE_SOURCE_SHA256="\"$SHA\"" -I"$HERE/GearPair" -I"$HERE/src" \
    -o "$HERE/binaries/linux64/libgearte_stiffness.so" "${GEARPAIR_SOURCES[@]}" "$HERE/host/stiffness_exports.c" -lm
# the co-simulation master's step loop (cosim/rig_loop.py): calls the FMUs' fmi2 functions through the
# pointers it is handed, nothing else
gcc $CFLAGS -shared -fPIC -fvisibility=hidden -DGEARTE_SOURCE_SHA256="\"$SHA\"" \
    -Wl,--no-as-needed -o "$HERE/binaries/linux64/libgearte_rigloop.so" "$HERE/host/rig_loop.c" -lc
# GearRig.fmu's binary (cosim/rig_fmu.py packages it with the three FMUs): the rig as one FMU. libdl's
# first versions of dlopen/dlsym (rig_fmu.c) and libdl.so.2 named, so it loads with glibc >= 2.14
gcc $CFLAGS -shared -fPIC -fvisibility=hidden -include "$HERE/src/glibc_compat.h" -DGEARTE_SOURCE_SHA256="\"$SHA\"" \
    -o "$HERE/binaries/linux64/GearRig.so" "$HERE/host/rig_fmu.c" -Wl,--no-as-needed -l:libdl.so.2 -lm -static-libgcc
gcc $CFLAGS -DGEARTE_SOURCE_SHA256="\"$SHA\"" -o "$HERE/binaries/linux64/gearte_host" "$HERE/host/gearte_host.c" -ldl -lm
strip --strip-unneeded "$HERE"/binaries/linux64/*.so
strip "$HERE/binaries/linux64/gearte_host"
if command -v x86_64-w64-mingw32-gcc >/dev/null; then
    build x86_64-w64-mingw32-gcc win64 .dll -static-libgcc -Wl,--no-insert-timestamp
    x86_64-w64-mingw32-gcc $CFLAGS -DGEARTE_SOURCE_SHA256="\"$SHA\"" -static-libgcc -Wl,--no-insert-timestamp \
        -o "$HERE/binaries/win64/gearte_host.exe" "$HERE/host/gearte_host.c"
    # GearRig.fmu's win64 binary (cosim/rig_fmu.py packages it where every component has a win64 binary)
    x86_64-w64-mingw32-gcc $CFLAGS -shared -DGEARTE_SOURCE_SHA256="\"$SHA\"" -static-libgcc -Wl,--no-insert-timestamp \
        -o "$HERE/binaries/win64/GearRig.dll" "$HERE/host/rig_fmu.c" -lm
    x86_64-w64-mingw32-strip --strip-unneeded "$HERE"/binaries/win64/*.dll "$HERE/binaries/win64/gearte_host.exe"
else
    echo "x86_64-w64-mingw32-gcc not found (apt-get install gcc-mingw-w64-x86-64): win64 binaries NOT rebuilt" >&2
    exit 1
fi
echo "$SHA" > "$HERE/SOURCES.sha256"
echo "native binaries built, sources sha256 $SHA"
