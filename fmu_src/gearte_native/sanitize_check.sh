#!/usr/bin/env bash
# Run the native FMUs' tests against -fsanitize=address,undefined builds of their C sources; exit
# non-zero on any sanitizer finding or failing test. Maintainers' check after changing the C (needs gcc
# with its ASan/UBSan runtimes). The committed binaries are not touched: the sanitizer builds (the
# FMUs' linux64 libraries, the C host, the RNG and stiffness test libraries, the master's step loop and
# GearRig.fmu's binary, stamped with the same
# source hash and GUIDs) go into a temporary copy of gearte_native, put first on PYTHONPATH
# (tests/test_native_fmu.py checks that it is the copy that runs).
#
#   bash sanitize_check.sh [PYTEST ARGS ...]   (default: the hostile and equality tests of the native FMUs,
#                                               the C host, the RNG and the stiffness, and the FMI hostile
#                                               cases of both builds)
#   PYTHON=/path/to/python bash sanitize_check.sh  (default: the checkout's .venv/bin/python)
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
LIBASAN=$(gcc -print-file-name=libasan.so)
LIBUBSAN=$(gcc -print-file-name=libubsan.so)
for lib in "$LIBASAN" "$LIBUBSAN"; do
    [ -f "$lib" ] || { echo "sanitize_check: $lib not found (gcc's sanitizer runtime missing)" >&2; exit 2; }
done
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
mkdir "$TMP/gearte_native"
(cd "$HERE" && tar --exclude=__pycache__ -cf - .) | (cd "$TMP/gearte_native" && tar -xf -)
# the shared sources outside the folder (gearte_native.SHARED_SOURCES: the copy's source hash reads them);
# a folder without __init__.py, so the regular gearte_physics later on the path is still the one imported
mkdir -p "$TMP/gearte_physics/_kernel"
KERNEL="$ROOT/fmu_src/gearte_physics/_kernel"
KERNEL_C=("$KERNEL/step_kernel.c" "$KERNEL/expm.c" "$KERNEL/exact_step.c" "$KERNEL/eigen.c" "$KERNEL/linsolve.c" "$KERNEL/corner_gap.c")
cp "$KERNEL"/*.h "${KERNEL_C[@]}" "$TMP/gearte_physics/_kernel/"
export PYTHONPATH="$ROOT/fmu_src${PYTHONPATH:+:$PYTHONPATH}"
SHA=$("$PY" -m gearte_native sha256)
[ "$SHA" = "$(cat "$HERE/SOURCES.sha256")" ] || { echo "sanitize_check: run build.sh first (stale binaries)" >&2; exit 2; }
SAN="-std=c99 -O1 -g -fno-omit-frame-pointer -ffp-contract=off -Wall -Wextra -pedantic -Werror \
     -fsanitize=address,undefined -fno-sanitize-recover=all -fsanitize=float-cast-overflow"
OUT="$TMP/gearte_native/binaries/linux64"
for m in ServoMotor PowderBrake GearPair; do
    guid=$("$PY" -m gearte_native guid "$m" "$SHA")
    sources=("$HERE/src/fmu.c" "$HERE/$m/model.c" "$HERE/src/wander.c" "$HERE/src/rng.c")
    [ "$m" != GearPair ] || sources=("$HERE/src/fmu.c" "$HERE"/GearPair/*.c "${KERNEL_C[@]}" \
                                     "$HERE/src/wander.c" "$HERE/src/rng.c")
    gcc $SAN -shared -fPIC -fvisibility=hidden -DMODEL_GUID="\"$guid\"" -DGEARTE_SOURCE_SHA256="\"$SHA\"" \
        -I"$HERE/$m" -I"$HERE/src" -o "$OUT/$m.so" "${sources[@]}" -lm
done
gcc $SAN -shared -fPIC -DGEARTE_SOURCE_SHA256="\"$SHA\"" -I"$HERE/src" -o "$OUT/libgearte_rng.so" \
    "$HERE/src/rng.c" "$HERE/src/wander.c" "$HERE/host/rng_exports.c" -lm
gcc $SAN -shared -fPIC -DGEARTE_SOURCE_SHA256="\"$SHA\"" -I"$HERE/GearPair" -I"$HERE/src" \
    -o "$OUT/libgearte_stiffness.so" $(ls "$HERE"/GearPair/*.c | grep -v '/model\.c$') "${KERNEL_C[@]}" \
    "$HERE/src/rng.c" "$HERE/host/stiffness_exports.c" -lm
gcc $SAN -DGEARTE_SOURCE_SHA256="\"$SHA\"" -o "$OUT/gearte_host" "$HERE/host/gearte_host.c" -ldl -lm
gcc $SAN -shared -fPIC -fvisibility=hidden -DGEARTE_SOURCE_SHA256="\"$SHA\"" -o "$OUT/libgearte_rigloop.so" \
    "$HERE/host/rig_loop.c"
gcc $SAN -shared -fPIC -fvisibility=hidden -DGEARTE_SOURCE_SHA256="\"$SHA\"" -o "$OUT/GearRig.so" \
    "$HERE/host/rig_fmu.c" -ldl -lm
[ $# -gt 0 ] || set -- "$ROOT/tests/test_native_fmu.py" "$ROOT/tests/test_native_host.py" \
    "$ROOT/tests/test_native_rng.py" "$ROOT/tests/test_native_stiffness.py" \
    "$ROOT/tests/test_native_faults.py" "$ROOT/tests/test_native_gaps.py" \
    "$ROOT/tests/test_native_specimens.py" "$ROOT/tests/test_native_exact_step.py" \
    "$ROOT/tests/test_native_mesh_model.py" "$ROOT/tests/test_native_tables.py" "$ROOT/tests/test_native_housing.py" \
    "$ROOT/tests/test_rig_loop.py" "$ROOT/tests/test_rig_fmu.py" "$ROOT/tests/test_native_pair_model.py" \
    "$ROOT/tests/test_native_gearpair.py" "$ROOT/tests/test_fmu_fmi_cases.py" "$ROOT/tests/test_hostile_fmi.py" \
    "$ROOT/tests/test_fmi_both_builds.py" "$ROOT/tests/test_native_state_fuzz.py" \
    -k "not win64"
cd "$ROOT"
rc=0
# -s: pytest must not capture stderr (a host killed by a sanitizer would lose the report); it is kept
# in a file as well and searched for findings. The C host is a child process: it inherits the options.
GEARTE_SANITIZED_NATIVE="$TMP/gearte_native" \
PYTHONPATH="$TMP:$PYTHONPATH" PYTHONMALLOC=malloc \
ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
LD_PRELOAD="$LIBASAN $LIBUBSAN" \
    "$PY" -m pytest -q -s -p no:cacheprovider "$@" 2> >(tee "$TMP/stderr" >&2) || rc=$?
wait
if grep -qE "runtime error|ERROR: AddressSanitizer|ERROR: LeakSanitizer" "$TMP/stderr"; then
    echo "sanitize_check: sanitizer finding (report above)" >&2
    exit 1
fi
if [ "$rc" -ne 0 ]; then
    echo "sanitize_check: pytest failed (exit $rc)" >&2
    exit "$rc"
fi
echo "sanitize_check: no ASan/UBSan finding"
