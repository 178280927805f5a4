#!/usr/bin/env bash
# Rebuild libgearte_step.so (linux x86_64) from step_kernel.c, step_kernel.h and the exact exponential
# expm.c, expm.h (shared with gearte_native's tables), stamped with the SHA-256 of the four sources
# (step_kernel.h's bytes, then step_kernel.c's, expm.h's, expm.c's: kernel.STAMPED_SOURCES)
# (gearte_physics.kernel refuses a binary whose stamp differs from the shipped source's hash).
# Maintainers only: users of `pip install gearte` get the committed binary and never need a compiler.
#
#   bash build.sh            (needs gcc; C99, no dependency beyond libm)
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
# the stamp: SHA-256 of the four sources in kernel.STAMPED_SOURCES' order (kernel.source_sha256)
SHA=$(cat "$HERE/step_kernel.h" "$HERE/step_kernel.c" "$HERE/expm.h" "$HERE/expm.c" | sha256sum | cut -d' ' -f1)
# -ffp-contract=off: no fused multiply-adds, so the scalar arithmetic is bit-identical to Python's
gcc -std=c99 -O3 -fPIC -shared -ffp-contract=off -Wall -Wextra \
    -DGK_SOURCE_SHA256="\"$SHA\"" -o "$HERE/libgearte_step.so" "$HERE/step_kernel.c" "$HERE/expm.c" -lm
strip --strip-unneeded "$HERE/libgearte_step.so"
echo "libgearte_step.so built, source sha256 $SHA"
