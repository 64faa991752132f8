#!/usr/bin/env bash
# Builds UnderLoc with sanitizers (GCC, Debug at -O1, library and tests) and runs the test suite.
#   scripts/run-sanitizers.sh                 ASan + UBSan into build-asan/, the whole suite
#   scripts/run-sanitizers.sh thread          TSan into build-tsan/, the multi-threaded tests
# Extra arguments go to CMake. Every finding fails its test (-fno-sanitize-recover=all and the
# *SAN_OPTIONS below); suppressions, each with its reason, are in scripts/sanitizers/.
# Needs the packages of scripts/setup.sh (run it first on a fresh machine).
set -euo pipefail
cd "$(dirname "$0")/.."

mode=address,undefined
if [ $# -gt 0 ] && [ "${1#-}" = "$1" ]; then mode=$1; shift; fi
case "$mode" in
  address,undefined) dir=build-asan ;;
  thread) dir=build-tsan ;;
  *) echo "usage: $0 [address,undefined|thread] [cmake args...]" >&2; exit 2 ;;
esac

# The Python module and the benchmarks are left out: a sanitized extension module needs the
# sanitizer runtime preloaded into python3, and the benchmarks test speed, not correctness.
mkdir -p "$dir"
cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" \
  -DUNDERLOC_SANITIZE="$mode" -DUNDERLOC_BUILD_PYTHON=OFF -DUNDERLOC_BUILD_BENCHMARKS=OFF \
  "$@" > "$dir/configure.log" 2>&1 || { cat "$dir/configure.log" >&2; exit 1; }
cmake --build "$dir" -j "$(nproc)"

source scripts/sanitizers/env.sh

# The installed-package tests (label install) link a consumer built without sanitizers against
# the sanitized library, which the sanitizer runtimes refuse; the Release suite runs them.
if [ "$mode" = thread ]; then
  # The tests that run several threads: index (one image per thread), query --parallel
  # queries|within, bench (also through the CLI), k-means and matching on several threads.
  ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" -LE install \
    -R '^(pipeline/pipeline_test|cli/cli_test|matching/matcher_test|retrieval/vlad_test|workflows/)'
else
  ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" -LE install
fi
