#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine (packages), builds everything and runs every test; what CI
# runs (.ci/run):
#   1. the Release build (build/) and its whole suite;
#   2. the ASan + UBSan build (build-asan/) and the suite again, without the three tests labelled
#      long (scripts/run-sanitizers.sh --quick; they run under ASan by scripts/run-sanitizers.sh);
#   3. the libFuzzer targets, one per parser, FUZZ_SECONDS (10) each, one per core at a time
#      (scripts/run-fuzzers.sh).
# The TSan run has its own command (scripts/run-sanitizers.sh thread; docs/reliability.md).
# Each step prints its wall time; the measured total is in docs/reliability.md.
#   scripts/run-tests.sh --release-only   step 1 alone (a quick local check, not what CI runs)
# Tests that need ../shared/data skip with a message when it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."

release_only=0
case "${1-}" in
  "") ;;
  --release-only) release_only=1 ;;
  *) echo "usage: $0 [--release-only]" >&2; exit 2 ;;
esac

step() {
  local name=$1 start=$SECONDS
  shift
  echo "== $name"
  "$@"
  echo "== $name: passed in $(((SECONDS - start) / 60)) min $(((SECONDS - start) % 60)) s"
}

release_suite() {
  scripts/build.sh -DUNDERLOC_WERROR=ON
  ctest --test-dir build --output-on-failure -j "$(nproc)"
}

step setup scripts/setup.sh
step "Release build and suite" release_suite
if [ "$release_only" = 1 ]; then exit 0; fi
step "ASan + UBSan build and suite (without label long)" scripts/run-sanitizers.sh --quick
step "fuzzers" env FUZZ_SECONDS="${FUZZ_SECONDS:-10}" scripts/run-fuzzers.sh
echo "== all tests passed in $((SECONDS / 60)) min $((SECONDS % 60)) s"
