# Sourced by scripts/run-sanitizers.sh and scripts/run-fuzzers.sh: the sanitizer runtimes'
# options (every finding fails; suppressions in this folder, each with its reason) and
# llvm-symbolizer for stacks with file:line (GCC's and clang's runtimes both use it when given).
sup=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
if [ -x /usr/lib/llvm-14/bin/llvm-symbolizer ]; then
  export ASAN_SYMBOLIZER_PATH=/usr/lib/llvm-14/bin/llvm-symbolizer
  export UBSAN_SYMBOLIZER_PATH=$ASAN_SYMBOLIZER_PATH TSAN_SYMBOLIZER_PATH=$ASAN_SYMBOLIZER_PATH
fi
export ASAN_OPTIONS="detect_leaks=1:check_initialization_order=1:strict_init_order=1"
export LSAN_OPTIONS="suppressions=$sup/lsan.supp:print_suppressions=0"
# clang's OpenMP runtime loses the descriptors of a "hot team" (the threads it keeps ready for
# the next parallel region) when a later region asks for another number of threads; LeakSanitizer
# reports them at exit (e.g. geometry/homography_test, 4 320 bytes in 3 allocations). Without hot
# teams nothing is lost, and no suppression has to name libomp, which would hide our own leaks
# inside parallel regions too (tests/sanitizers checks that those are reported).
export KMP_HOT_TEAMS_MAX_LEVEL=0
# Threads that wait for work sleep instead of spinning: the sanitized suite runs two tests at a
# time on two cores, and the spinning workers of libomp (its default spins 200 ms) and of the
# pthread OpenBLAS (sched_yield for 2^28 cycles) took CPU from the other test (measured in
# docs/reliability.md).
export OMP_WAIT_POLICY=passive OPENBLAS_THREAD_TIMEOUT=4
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$sup/ubsan.supp"
export TSAN_OPTIONS="halt_on_error=1:ignore_noninstrumented_modules=1:second_deadlock_stack=1:suppressions=$sup/tsan.supp"
unset sup
