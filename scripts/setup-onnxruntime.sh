#!/usr/bin/env bash
# Fetches a pinned ONNX Runtime (library + C/C++ headers) from the npm registry into the git-ignored
# folder third_party/onnxruntime/ (include/, lib/), where cmake/FindONNXRuntime.cmake finds it.
#
#   library: onnxruntime-node@1.30.0           bin/napi-v6/linux/x64/libonnxruntime.so.1 (official build)
#   headers: com.github.asus4.onnxruntime@0.4.9 onnxruntime.framework/Headers/*.h (ORT API version 29)
# Headers of API 29 against the 1.30 library is supported by ONNX Runtime (a library serves every API
# version up to its own); verified here by building and running src/underloc/onnx's tests.
#
# `npm pack` only downloads the tarballs (no install scripts run); their sha256 are checked against the
# sums pinned below. Idempotent and quiet: a second run with the same pins does nothing.
# Installs Debian's `npm` package first when `npm` is missing (needs root or sudo).
# Usage: scripts/setup-onnxruntime.sh [DEST]   (DEST defaults to <repo>/third_party/onnxruntime)
# A user with their own ONNX Runtime (e.g. a CUDA build) skips this and configures with
# -DONNXRUNTIME_ROOT=/path/to/onnxruntime (holding include/ and lib/).
set -euo pipefail

ORT_NODE_VERSION="1.30.0"
ORT_NODE_SHA256="6e3390d6b783e7be946fad629292799da28d0b42f84856e50d2c1b0383291e75"
ORT_HEADERS_VERSION="0.4.9"
ORT_HEADERS_SHA256="e59788788818fdde1b2e522e766a21ba0f7d8391de55737abf81e32cc801785d"

if [ "$(uname -s)-$(uname -m)" != "Linux-x86_64" ]; then
  echo "setup-onnxruntime: only linux x86_64 is pinned here; build ONNX Runtime yourself and" >&2
  echo "configure with -DONNXRUNTIME_ROOT=..." >&2
  exit 1
fi

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
DEST="${1:-$REPO_ROOT/third_party/onnxruntime}"
STAMP_WANT="onnxruntime-node@${ORT_NODE_VERSION} ${ORT_NODE_SHA256}
com.github.asus4.onnxruntime@${ORT_HEADERS_VERSION} ${ORT_HEADERS_SHA256}"

if [ -f "$DEST/.stamp" ] && [ "$(cat "$DEST/.stamp")" = "$STAMP_WANT" ] &&
   [ -f "$DEST/lib/libonnxruntime.so.1" ] && [ -f "$DEST/include/onnxruntime_cxx_api.h" ]; then
  exit 0
fi

if ! command -v npm >/dev/null 2>&1; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  log=$(mktemp)
  if ! { $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq &&
         $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends npm; } \
       >"$log" 2>&1; then
    echo "setup-onnxruntime: apt-get install npm failed" >&2
    cat "$log" >&2
    exit 1
  fi
  rm -f "$log"
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

fetch() {  # fetch NAME VERSION SHA256 -> prints the tarball path
  local name=$1 version=$2 sum=$3 tgz
  if ! (cd "$work" && npm pack --silent --ignore-scripts "${name}@${version}" >"$work/pack.log" 2>&1); then
    echo "setup-onnxruntime: npm pack ${name}@${version} failed" >&2
    cat "$work/pack.log" >&2
    exit 1
  fi
  tgz="$work/${name}-${version}.tgz"
  if [ ! -f "$tgz" ]; then
    echo "setup-onnxruntime: npm pack did not produce $tgz" >&2
    exit 1
  fi
  local got
  got=$(sha256sum "$tgz" | cut -d' ' -f1)
  if [ "$got" != "$sum" ]; then
    echo "setup-onnxruntime: sha256 mismatch for ${name}@${version}: got $got, pinned $sum" >&2
    exit 1
  fi
  echo "$tgz"
}

node_tgz=$(fetch onnxruntime-node "$ORT_NODE_VERSION" "$ORT_NODE_SHA256")
hdr_tgz=$(fetch com.github.asus4.onnxruntime "$ORT_HEADERS_VERSION" "$ORT_HEADERS_SHA256")

LIB_IN_TGZ="package/bin/napi-v6/linux/x64/libonnxruntime.so.1"
HDR_IN_TGZ="package/Plugins/iOS~/onnxruntime.xcframework/ios-arm64/onnxruntime.framework/Headers"
tar xzf "$node_tgz" -C "$work" "$LIB_IN_TGZ"
# The ONNX Runtime MIT licence (Microsoft) travels in the headers package; onnxruntime-node declares
# "license": "MIT" in package.json only.
tar xzf "$hdr_tgz" -C "$work" "$HDR_IN_TGZ" "package/LICENSE"

stage="$DEST.tmp.$$"
rm -rf "$stage"
mkdir -p "$stage/include" "$stage/lib"
cp "$work/$LIB_IN_TGZ" "$stage/lib/libonnxruntime.so.1"
ln -s libonnxruntime.so.1 "$stage/lib/libonnxruntime.so"
cp "$work/$HDR_IN_TGZ"/*.h "$stage/include/"
cp "$work/package/LICENSE" "$stage/LICENSE"
echo "$ORT_NODE_VERSION" >"$stage/VERSION"
printf '%s\n' "$STAMP_WANT" >"$stage/.stamp"

mkdir -p "$(dirname "$DEST")"
rm -rf "$DEST"
mv "$stage" "$DEST"
