#!/usr/bin/env bash
# Index bytes per image and peak memory (RSS) of `underloc index` and `underloc query` at two
# database sizes, on one simulated survey (docs/scale.md, "Storage and memory").
#
#   scripts/measure-storage.sh [UNDERLOC_BINARY] [WORK_DIR]
#
# Simulates 3 visits of IMAGES_PER_VISIT images (default 600) over a SIZE_M site (default 30 m),
# indexes visit 1 (the small database) and visits 1 + 3 (the large one, twice the images), then
# queries the first QUERIES images of visit 2 (default 60) against each. Prints one table row per
# database: images, bytes on disk (features/, global.bin, vocabulary.bin, whole index) per image,
# and the peak RSS and wall time of both commands (/usr/bin/time -v). Default options otherwise
# (RootSIFT 2048, VLAD-64, --threads 2). SURVEY=DIR uses (or makes) the survey there.
set -euo pipefail
U=$(realpath "${1:-build/src/underloc/cli/underloc}")
W=${2:-/tmp/underloc-storage}
IPV=${IMAGES_PER_VISIT:-600}
SIZE_M=${SIZE_M:-30}
Q=${QUERIES:-60}
S=${SURVEY:-$W/survey}  # reused when it exists (e.g. to compare two builds on one survey)
mkdir -p "$W"
if [ ! -d "$S/visit_3" ]; then
  "$U" simulate --out "$S" --seed 1 --visits 3 --images-per-visit "$IPV" --size-m "$SIZE_M" -q \
    >"$W/simulate.log"
fi
# Image folders of links: the small database, the large one (names prefixed: visits reuse them)
# and the queries.
link_folder() {
  local out=$1
  shift
  rm -rf "$out" && mkdir -p "$out"
  for v in "$@"; do
    for f in "$S/visit_$v/rgb_0/"*.jpg; do ln -s "$f" "$out/v${v}_$(basename "$f")"; done
  done
}
link_folder "$W/db_small" 1
link_folder "$W/db_large" 1 3
rm -rf "$W/queries" && mkdir -p "$W/queries"
for f in $(ls "$S/visit_2/rgb_0/"*.jpg | head -n "$Q"); do ln -s "$f" "$W/queries/"; done

# Peak RSS (MB) and wall time (s) of a command.
measure() {
  local log=$1
  shift
  /usr/bin/time -v "$@" >"$log.out" 2>"$log"
  local rss wall
  rss=$(awk -F': ' '/Maximum resident set size/ {printf "%.0f", $2 / 1024}' "$log")
  wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$log")
  echo "$rss MB, $wall"
}
bytes() { du -sb --apparent-size "$@" | awk '{s += $1} END {print s}'; }

echo "| database | images | features/ per image | global.bin per image | vocabulary.bin | index per image | index peak RSS, wall | query ($Q) peak RSS, wall |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|"
for db in small large; do
  idx=$W/idx_$db
  rm -rf "$idx" "$W/q_$db"
  n=$(ls "$W/db_$db" | wc -l)
  index_m=$(measure "$W/index_$db.time" "$U" index --images "$W/db_$db" --out "$idx" --threads 2 --quiet)
  query_m=$(measure "$W/query_$db.time" "$U" query --index "$idx" --images "$W/queries" --out "$W/q_$db" --threads 2 --quiet)
  feat=$(bytes "$idx/features")
  glob=$(bytes "$idx/global.bin")
  voc=$(bytes "$idx/vocabulary.bin")
  all=$(bytes "$idx")
  awk -v db="$db" -v n="$n" -v f="$feat" -v g="$glob" -v v="$voc" -v a="$all" -v im="$index_m" -v qm="$query_m" \
    'BEGIN {printf "| %s | %d | %.1f KB | %.1f KB | %.1f KB | %.1f KB | %s | %s |\n", db, n, f / n / 1000, g / n / 1000, v / 1000, a / n / 1000, im, qm}'
done
