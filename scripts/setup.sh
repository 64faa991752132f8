#!/usr/bin/env bash
# Installs every Debian 12 package UnderLoc needs to build, test and run.
# Idempotent and non-interactive; quiet unless something fails (the apt log is printed then).
# Usage: scripts/setup.sh            (must run as root, or with sudo available)
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git ca-certificates
  lld                      # links the ~60 executables faster than GNU ld (UNDERLOC_USE_LLD)
  libopencv-dev            # image I/O, SIFT/ORB/AKAZE, MAGSAC++ homography, warping
  libeigen3-dev            # GEMM for exact retrieval, k-means, VLAD
  libopenblas-openmp-dev   # BLAS behind Eigen's large products (runtime CPU dispatch)
  nlohmann-json3-dev       # JSON artefacts and --json output
  libyaml-cpp-dev          # calibration.yaml (VSLAM-LAB), simulator configs
  libcli11-dev             # command line
  libspdlog-dev libfmt-dev # logging
  libgtest-dev libgmock-dev # unit and integration tests
  libbenchmark-dev         # micro-benchmarks
  libcairo2-dev            # plots (PNG and SVG)
  libgeographiclib-dev     # WGS84 -> UTM for SQUIDLE+ imports
  libcurl4-openssl-dev     # `underloc import squidle --download`
  libfaiss-dev             # approximate search of global descriptors (--search ivfpq|hnsw)
  python3-onnx             # writes the small ONNX models the onnx tests use (no weights)
  python3-opencv python3-numpy # the Python module's tests, the Python baseline in bench/
  pybind11-dev python3-dev # the Python module `underloc` (python/), for Debian's python3
  python3-pytest           # the Python module's tests (ctest -R python/)
  chromium                 # the HTML reports' tests open report.html in headless Chromium
  # The sanitizer builds and the fuzzers (scripts/run-sanitizers.sh, scripts/run-fuzzers.sh, all
  # clang): libFuzzer and clang's sanitizer runtimes, clang's OpenMP runtime, llvm-symbolizer for
  # readable stacks.
  clang-14 libclang-rt-14-dev libfuzzer-14-dev libomp-14-dev llvm-14
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -gt 0 ]; then
  log=$(mktemp)
  export DEBIAN_FRONTEND=noninteractive
  if ! { $SUDO apt-get update -qq && $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"; } >"$log" 2>&1; then
    echo "setup: apt-get failed installing: ${missing[*]}" >&2
    cat "$log" >&2
    exit 1
  fi
  rm -f "$log"
fi

# ONNX Runtime (not a Debian package): pinned tarballs from the npm registry, sha256-checked,
# unpacked into third_party/onnxruntime/ (see the script). Needed for the learned models only.
"$(dirname "$0")/setup-onnxruntime.sh"
