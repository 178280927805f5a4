#!/usr/bin/env bash
# Rebuild libgearte_step.so (linux x86_64) from step_kernel.c, step_kernel.h, the exact exponential
# expm.c, expm.h, the exact step's table core exact_step.c, exact_step.h (with system_matrices.h), eigen.c,
# eigen.h and the equilibrium's linsolve.c, linsolve.h (all shared with gearte_native's GearPair), stamped
# with the SHA-256 of these sources' bytes in SOURCES' order (kernel.STAMPED_SOURCES)
# (gearte_physics.kernel refuses a binary whose stamp differs from the shipped source's hash).
# Maintainers only: users of `pip install gearte` get the committed binary and never need a compiler.
#
#   bash build.sh            (needs gcc; C99, no dependency beyond libm)
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
# the stamp: SHA-256 of the sources in kernel.STAMPED_SOURCES' order (kernel.source_sha256)
SOURCES="step_kernel.h step_kernel.c expm.h expm.c system_matrices.h exact_step.h exact_step.c eigen.h eigen.c linsolve.h linsolve.c corner_gap.h corner_gap.c"
SHA=$(cd "$HERE" && cat $SOURCES | sha256sum | cut -d' ' -f1)
C_SOURCES=$(for f in $SOURCES; do case $f in *.c) echo "$HERE/$f";; esac; done)
# -ffp-contract=off: no fused multiply-adds, so the scalar arithmetic is bit-identical to Python's
gcc -std=c99 -O3 -fPIC -shared -ffp-contract=off -Wall -Wextra \
    -DGK_SOURCE_SHA256="\"$SHA\"" -o "$HERE/libgearte_step.so" $C_SOURCES -lm
strip --strip-unneeded "$HERE/libgearte_step.so"
echo "libgearte_step.so built, source sha256 $SHA"
