#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/: one per parser) in the ASan + UBSan build, build-asan/
# (clang-14; scripts/sanitizers/asan-build.sh: the same build as the sanitized test suite), writes
# their seed corpora and runs each for a bounded time.
#   scripts/run-fuzzers.sh               every target, FUZZ_SECONDS (default 20) seconds each
#   scripts/run-fuzzers.sh ulf matrix    only these targets
#   FUZZ_SKIP="a b" scripts/run-fuzzers.sh   every target but these
# Corpora grow in build-asan/corpus/<target>/ from run to run (seeds: build-asan/seeds/<target>/,
# rewritten every run by make_seeds from a freshly built index and the readers' fixtures). A crash,
# sanitizer report, leak, timeout (-timeout, s per input) or allocation above the limits below
# stops that target, leaves the input in build-asan/artifacts/<target>/ and fails the script;
# replay one with `build-asan/fuzz/fuzz_<target> <file>`.
# Needs the packages of scripts/setup.sh (clang-14, libclang-rt-14-dev, libomp-14-dev).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
source scripts/sanitizers/asan-build.sh
dir=$asan_dir
seconds=${FUZZ_SECONDS:-20}

# FUZZ_CMAKE_ARGS: extra CMake arguments (they change the build the sanitized suite uses too).
# shellcheck disable=SC2086
asan_configure ${FUZZ_CMAKE_ARGS:-}
cmake --build "$dir" -j "$(nproc)" --target underloc_fuzzers

source scripts/sanitizers/env.sh
use_pthread_openblas "$dir"

"$dir/fuzz/make_seeds" "$dir/seeds" > "$dir/make_seeds.log" 2>&1 ||
  { cat "$dir/make_seeds.log" >&2; exit 1; }
export UNDERLOC_FUZZ_INDEX_FIXTURE=$root/$dir/seeds/index-fixture
# ONNX seeds: the small models of the onnx tests, valid and contract-breaking ones.
if [ -x "$dir/fuzz/fuzz_onnx_model" ]; then
  /usr/bin/python3 -B src/underloc/onnx/testdata_gen/make_test_models.py "$dir/onnx-models" \
    > "$dir/onnx-models.log" 2>&1 || { cat "$dir/onnx-models.log" >&2; exit 1; }
  mkdir -p "$dir/seeds/onnx_model"
  find "$dir/onnx-models" -name '*.onnx' -size -64k -exec cp {} "$dir/seeds/onnx_model/" \;
fi

# Targets left out of a run without arguments (space-separated; none by default).
skip=" ${FUZZ_SKIP-} "
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  for f in "$dir"/fuzz/fuzz_*; do
    t=${f##*/fuzz_}
    if [[ "$skip" == *" $t "* ]]; then echo "fuzz $t: skipped (FUZZ_SKIP)"; else targets+=("$t"); fi
  done
fi
# FUZZ_JOBS targets (default nproc) run at a time: each libFuzzer run is single-threaded and gets
# its FUZZ_SECONDS of wall time, so N cores finish the list in about 1/N of the time one would.
jobs=${FUZZ_JOBS:-$(nproc)}
fuzz_one() {
  local t=$1
  mkdir -p "$dir/corpus/$t" "$dir/artifacts/$t"
  # -rss_limit_mb / -malloc_limit_mb: a parser that allocates what a header claims is a finding.
  if "$dir/fuzz/fuzz_$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2560 \
      -malloc_limit_mb=1024 -print_final_stats=1 -artifact_prefix="$dir/artifacts/$t/" \
      "$dir/corpus/$t" "$dir/seeds/$t" > "$dir/fuzz_$t.log" 2>&1; then
    echo ok > "$dir/fuzz_$t.status"
  else
    echo failed > "$dir/fuzz_$t.status"
  fi
}
running=0
for t in "${targets[@]}"; do
  rm -f "$dir/fuzz_$t.status"
  echo "fuzz $t: ${seconds} s"
  fuzz_one "$t" &
  running=$((running + 1))
  if [ "$running" -ge "$jobs" ]; then wait -n || true; running=$((running - 1)); fi
done
wait
failed=()
for t in "${targets[@]}"; do
  if [ "$(cat "$dir/fuzz_$t.status" 2>/dev/null)" != ok ]; then
    tail -n 60 "$dir/fuzz_$t.log" >&2
    failed+=("$t")
  fi
  echo "fuzz $t: $(grep -E '^stat::(number_of_executed_units|new_units_added):' "$dir/fuzz_$t.log" | tr '\n' ' ')"
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzzers failed: ${failed[*]} (inputs in $dir/artifacts/)" >&2
  exit 1
fi
