#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine (packages), builds everything and runs the whole test suite:
# the Release build (build/), then the same suite under ASan + UBSan (build-asan/, see
# scripts/run-sanitizers.sh), then every fuzzer for FUZZ_SECONDS seconds (build-fuzz/, see
# scripts/run-fuzzers.sh; 10 s each here to keep CI within its time budget).
# Tests that need ../shared/data skip with a message when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh -DUNDERLOC_WERROR=ON
ctest --test-dir build --output-on-failure -j "$(nproc)"
scripts/run-sanitizers.sh
FUZZ_SECONDS=${FUZZ_SECONDS:-10} scripts/run-fuzzers.sh
