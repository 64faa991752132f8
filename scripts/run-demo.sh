#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine, builds UnderLoc and runs the demo on the embedded classical
# default (no model files, nothing downloaded at run time): a simulated two-visit underwater site,
# visit 1 indexed, visit 2 queried, everything evaluated against the simulator's exact truth.
# Output: demo-out/ (summary.md, report/report.md with plots, change.csv, pairs/, survey/).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
build/src/underloc/cli/underloc demo --out demo-out "$@"
