#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine (packages), builds everything and runs the whole test suite of
# the Release build (build/); what CI runs (.ci/run). The sanitizer suite (scripts/run-sanitizers.sh)
# and the bounded fuzzers (scripts/run-fuzzers.sh) are their own commands for now (README,
# docs/reliability.md: together they are estimated at 40-43 min on 2 cores, over CI's budget).
# Tests that need ../shared/data skip with a message when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh -DUNDERLOC_WERROR=ON
ctest --test-dir build --output-on-failure -j "$(nproc)"
