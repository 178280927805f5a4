#!/usr/bin/env bash
# Run the kernel tests against a -fsanitize=address,undefined build of the kernel's C (step_kernel.c, expm.c, exact_step.c, eigen.c, linsolve.c); exit non-zero on
# any sanitizer finding or failing test. Maintainers' check after changing the C (needs gcc with its
# ASan/UBSan runtimes); the committed libgearte_step.so is not touched: the sanitizer build goes into
# a temporary copy of gearte_physics, put first on PYTHONPATH (tests/test_kernel.py checks that it is
# the copy that runs).
#
#   bash sanitize_check.sh [PYTEST ARGS ...]      (default: tests/test_kernel.py)
#   PYTHON=/path/to/python bash sanitize_check.sh (default: the checkout's .venv/bin/python)
#
# UBSan stops at the first finding (-fno-sanitize-recover=all), ASan at the first bad access; either
# kills the Python host with a report on stderr; the script exits 1 on a report, else pytest's status.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
PKG=$(dirname "$HERE")
ROOT=$(cd "$PKG/../.." && pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
LIBASAN=$(gcc -print-file-name=libasan.so)
LIBUBSAN=$(gcc -print-file-name=libubsan.so)
for lib in "$LIBASAN" "$LIBUBSAN"; do
    [ -f "$lib" ] || { echo "sanitize_check: $lib not found (gcc's sanitizer runtime missing)" >&2; exit 2; }
done
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
mkdir "$TMP/gearte_physics"
(cd "$PKG" && tar --exclude=__pycache__ -cf - .) | (cd "$TMP/gearte_physics" && tar -xf -)
# the stamp: SHA-256 of the sources in kernel.STAMPED_SOURCES' order (kernel.source_sha256)
SOURCES="step_kernel.h step_kernel.c expm.h expm.c system_matrices.h exact_step.h exact_step.c eigen.h eigen.c linsolve.h linsolve.c corner_gap.h corner_gap.c"
SHA=$(cd "$HERE" && cat $SOURCES | sha256sum | cut -d' ' -f1)
C_SOURCES=$(for f in $SOURCES; do case $f in *.c) echo "$HERE/$f";; esac; done)
# the product's flags (-ffp-contract=off) plus the sanitizers; stamped like the product so it loads
gcc -std=c99 -O1 -g -fno-omit-frame-pointer -fPIC -shared -ffp-contract=off -Wall -Wextra \
    -fsanitize=address,undefined -fno-sanitize-recover=all -fsanitize=float-cast-overflow \
    -DGK_SOURCE_SHA256="\"$SHA\"" -o "$TMP/gearte_physics/_kernel/libgearte_step.so" $C_SOURCES -lm
[ $# -gt 0 ] || set -- "$ROOT/tests/test_kernel.py"
cd "$ROOT"
rc=0
# -s: pytest must not capture stderr (a host killed by a sanitizer would lose the report); it is kept
# in a file as well and searched for findings
GEARTE_SANITIZED_KERNEL="$TMP/gearte_physics/_kernel/libgearte_step.so" \
PYTHONPATH="$TMP${PYTHONPATH:+:$PYTHONPATH}" PYTHONMALLOC=malloc \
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
