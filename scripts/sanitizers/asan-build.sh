# Sourced by scripts/run-sanitizers.sh and scripts/run-fuzzers.sh: the one ASan + UBSan build both
# use, build-asan/. clang-14, Debug at -O1, with UNDERLOC_BUILD_FUZZERS (libFuzzer's coverage
# instrumentation in the parsers' sources, cmake/fuzz-coverage-allowlist.txt), so that the same
# objects serve the sanitized test suite and the libFuzzer targets (fuzz/): one sanitized compile
# of the project instead of two. The GoogleTest files are compiled at -O0
# (UNDERLOC_TEST_OPTIMIZATION), which compiles faster; the code they test stays at -O1.
#   asan_configure [cmake args...]   configure build-asan/ (quiet; its log on failure)
#   use_pthread_openblas DIR         fetch Debian's pthread OpenBLAS into DIR/openblas-pthread
#                                    (once) and put it first on LD_LIBRARY_PATH
asan_dir=build-asan

asan_configure() {
  mkdir -p "$asan_dir"
  cmake -S . -B "$asan_dir" -G Ninja -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1" \
    -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14 \
    -DUNDERLOC_SANITIZE=address,undefined -DUNDERLOC_BUILD_FUZZERS=ON \
    -DUNDERLOC_TEST_OPTIMIZATION=-O0 \
    -DUNDERLOC_BUILD_PYTHON=OFF -DUNDERLOC_BUILD_BENCHMARKS=OFF "$@" \
    > "$asan_dir/configure.log" 2>&1 || { cat "$asan_dir/configure.log" >&2; return 1; }
}

# Debian's OpenBLAS is built for GCC's libgomp; a clang build runs libomp, under which its
# threaded GEMM waits forever for workers that never start (docs/reliability.md). Its pthread
# build is unpacked next to the build, not installed: installing it would make it the system's
# default BLAS.
use_pthread_openblas() {
  local blas=$PWD/$1/openblas-pthread
  if [ ! -e "$blas/usr/lib/x86_64-linux-gnu/openblas-pthread/libopenblas.so.0" ]; then
    rm -rf "$blas" && mkdir -p "$blas"
    # Package lists may be missing where scripts/setup.sh found every package installed.
    local sudo=""
    if [ "$(id -u)" -ne 0 ]; then sudo=sudo; fi
    (cd "$blas" && { apt-get download libopenblas0-pthread ||
      { $sudo apt-get update -qq && apt-get download libopenblas0-pthread; }; } > download.log 2>&1 &&
      dpkg -x libopenblas0-pthread_*.deb .) ||
      { echo "could not fetch libopenblas0-pthread with apt-get download" >&2
        cat "$blas/download.log" >&2; return 1; }
  fi
  export LD_LIBRARY_PATH=$blas/usr/lib/x86_64-linux-gnu/openblas-pthread${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
}
