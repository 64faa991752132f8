#!/usr/bin/env bash
# Builds UnderLoc with sanitizers (clang-14, Debug at -O1, library and tests) and runs the suite.
#   scripts/run-sanitizers.sh                 ASan + UBSan into build-asan/, the whole suite
#   scripts/run-sanitizers.sh --quick         the same without the tests labelled long (what CI
#                                             runs, scripts/run-tests.sh; docs/reliability.md)
#   scripts/run-sanitizers.sh thread          TSan into build-tsan/, the multi-threaded tests
# build-asan/ is also the fuzzers' build (scripts/sanitizers/asan-build.sh): its libraries carry
# libFuzzer's coverage instrumentation, and the fuzz targets are built with the tests.
# TSan needs clang: its OpenMP runtime tells TSan about its barriers through the Archer tool
# (GCC's libgomp does not, and every parallel region would be a false report). Both builds run
# their tests against Debian's pthread build of OpenBLAS (libopenblas0-pthread, unpacked into the
# build folder, not installed): the OpenMP build Debian installs is made for GCC's libgomp and
# livelocks under clang's libomp in its first threaded product.
# Extra arguments go to CMake. Every finding fails its test (-fno-sanitize-recover=all and the
# *SAN_OPTIONS below); suppressions, each with its reason, are in scripts/sanitizers/.
# Needs the packages of scripts/setup.sh (run it first on a fresh machine).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/sanitizers/asan-build.sh

quick=0
if [ "${1-}" = --quick ]; then quick=1; shift; fi
mode=address,undefined
if [ $# -gt 0 ] && [ "${1#-}" = "$1" ]; then mode=$1; shift; fi
# The tests that run several threads: index (one image per thread), query --parallel
# queries|within, bench (also through the CLI), the demo, k-means, matching, the simulator's
# parallel rendering, the downloader's workers and ONNX sessions shared by threads.
tsan_tests='^(pipeline/pipeline_test|cli/cli_test|matching/matcher_test|retrieval/vlad_test|workflows/.*|simulate/simulator_test|datasets/download_test|onnx/onnx_model_test)$'

# The Python module and the benchmarks are left out: a sanitized extension module needs the
# sanitizer runtime preloaded into python3, and the benchmarks test speed, not correctness.
case "$mode" in
  address,undefined)
    dir=$asan_dir
    asan_configure "$@"
    cmake --build "$dir" -j "$(nproc)" ;;
  thread)
    dir=build-tsan
    mkdir -p "$dir"
    cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" \
      -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14 -DUNDERLOC_SANITIZE=thread \
      -DUNDERLOC_TEST_TIMEOUT=3600 -DUNDERLOC_BUILD_PYTHON=OFF -DUNDERLOC_BUILD_BENCHMARKS=OFF \
      "$@" > "$dir/configure.log" 2>&1 || { cat "$dir/configure.log" >&2; exit 1; }
    # Only what the multi-threaded tests need: their test binaries and the CLI they run.
    targets=(underloc_cli)
    for t in $(ctest --test-dir "$dir" -N -R "$tsan_tests" | sed -n 's/^ *Test *#[0-9]*: //p'); do
      targets+=("${t//\//_}")
    done
    cmake --build "$dir" -j "$(nproc)" --target "${targets[@]}" ;;
  *) echo "usage: $0 [address,undefined|thread] [cmake args...]" >&2; exit 2 ;;
esac

source scripts/sanitizers/env.sh
use_pthread_openblas "$dir"

# The installed-package tests (label install) link a consumer built without sanitizers against
# the sanitized library, which the sanitizer runtimes refuse; the Release suite runs them.
if [ "$mode" = thread ]; then
  # Archer: libomp's OMPT tool that annotates its barriers, locks and tasks for TSan.
  export OMP_TOOL_LIBRARIES=/usr/lib/llvm-14/lib/libarcher.so
  ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" -LE install -R "$tsan_tests"
elif [ "$quick" = 1 ]; then
  ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" -LE 'install|long'
else
  ctest --test-dir "$dir" --output-on-failure -j "$(nproc)" -LE install
fi
