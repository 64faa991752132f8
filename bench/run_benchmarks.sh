#!/bin/bash
# Reproduces docs/benchmarks.md in one command:
#   1. build/bench/bench_pipeline (Google Benchmark, per stage)
#   2. end to end on the simulator default preset: index (1 and 2 threads), query throughput
#      (--parallel queries, 1 and 2 threads, --rerank-keypoints 1024 and 0) and latency
#      (--parallel within, 2 threads), per-stage times from summary.json
#   3. bench/python_baseline.py on the same data, R@1 at 2 m for both (bench/recall_at_1.py)
#   4. COLMAP 3.8 on the same query-candidate pairs (when `colmap` is installed)
#   5. (--variants) global-descriptor variants on the default and hard presets
#
# Usage: bench/run_benchmarks.sh [--build DIR] [--work DIR] [--images N] [--size-m S]
#                                [--skip-gbench] [--skip-colmap] [--variants] [--only-variants]
#                                [--python-threads "1 2"] [--colmap-threads "1 2"]
#   --build  build folder configured with -DUNDERLOC_BUILD_BENCHMARKS=ON and with the targets
#            underloc_cli and bench_pipeline built (default: build)
#   --work   scratch folder for the surveys, indexes and outputs (default: /tmp/underloc-bench)
# Every measurement appends one JSON line to WORK/results.jsonl: the name, the command, wall and
# CPU (user + sys) seconds from /usr/bin/time, the load average before it, and its result.
# Each step prints what it runs. The machine is shared: compare CPU time as well as wall time.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BUILD=$ROOT/build
WORK=/tmp/underloc-bench
IMAGES=80
SIZE=12
GBENCH=1
COLMAP=1
VARIANTS=0
MAIN=1
PY_THREADS="1 2"
KP=2048  # keypoints per image in the baselines: underloc's --max-keypoints default
COLMAP_THREADS="1 2"
while [ $# -gt 0 ]; do
  case $1 in
    --build) BUILD=$(realpath "$2"); shift 2 ;;
    --work) WORK=$2; shift 2 ;;
    --images) IMAGES=$2; shift 2 ;;
    --size-m) SIZE=$2; shift 2 ;;
    --skip-gbench) GBENCH=0; shift ;;
    --skip-colmap) COLMAP=0; shift ;;
    --variants) VARIANTS=1; shift ;;
    --only-variants) VARIANTS=1; MAIN=0; GBENCH=0; COLMAP=0; shift ;;
    --python-threads) PY_THREADS=$2; shift 2 ;;
    --colmap-threads) COLMAP_THREADS=$2; shift 2 ;;
    -h|--help) sed -n 2,18p "$0"; exit 0 ;;
    *) echo "run_benchmarks: unknown argument $1" >&2; exit 2 ;;
  esac
done
U=$BUILD/src/underloc/cli/underloc
BP=$BUILD/bench/bench_pipeline
PY=/usr/bin/python3
RECALL="$PY $ROOT/bench/recall_at_1.py"
[ -x "$U" ] || { echo "run_benchmarks: $U missing (ninja -C $BUILD underloc_cli)" >&2; exit 2; }
mkdir -p "$WORK"
RES=$WORK/results.jsonl

{
  echo "date: $(date -u '+%Y-%m-%d %H:%M UTC')"
  echo "cpu: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores"
  echo "git: $(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo unknown)"
  echo "underloc: $("$U" --version)"
} | tee "$WORK/machine.txt"

# measure NAME RESULT_FILE CMD...: runs CMD under /usr/bin/time, appends a JSON line to $RES.
# RESULT_FILE (or -) is a JSON file whose contents are embedded as "result".
measure() {
  local name=$1 result=$2
  shift 2
  local load
  load=$(cut -d' ' -f1-3 /proc/loadavg)
  echo "== $name: $*" >&2
  /usr/bin/time -f "%e %U %S" -o "$WORK/.time" "$@"
  $PY - "$name" "$load" "$WORK/.time" "$result" "$*" >> "$RES" <<'EOF'
import json, sys
name, load, tfile, result, cmd = sys.argv[1:6]
e, u, s = (float(x) for x in open(tfile).read().split()[-3:])
rec = {"name": name, "cmd": cmd, "load_before": load, "wall_s": e, "cpu_s": u + s}
if result != "-":
    rec["result"] = json.load(open(result))
print(json.dumps(rec))
EOF
  tail -n 1 "$RES" | cut -c1-400 >&2
}

# stages OUT: per-stage times from OUT/summary.json (embedded as a result file).
stages() {
  $PY - "$1/summary.json" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
t = s["timing_ms"]
print(json.dumps({"queries": s["queries"], "accepted": s["accepted"],
                  "per_query_mean_ms": t["per_query_mean"], "wall_per_query_ms": t["wall_per_query"]}))
EOF
}

simulate() {  # simulate PRESET DIR
  [ -f "$2/visit_2/groundtruth.csv" ] && return 0
  measure "simulate_$1" - "$U" simulate --out "$2" --preset "$1" --size-m "$SIZE" \
    --images-per-visit "$IMAGES" -q
}

SIM=$WORK/sim_default
DB=$SIM/visit_1
Q=$SIM/visit_2

if [ "$GBENCH" = 1 ]; then
  [ -x "$BP" ] || { echo "run_benchmarks: $BP missing (ninja -C $BUILD bench_pipeline)" >&2; exit 2; }
  echo "load before gbench: $(cat /proc/loadavg)" >&2
  measure gbench "$WORK/gbench.json" "$BP" --benchmark_out="$WORK/gbench.json" \
    --benchmark_out_format=json --benchmark_format=console
fi

if [ "$MAIN" = 1 ]; then
  simulate default "$SIM"
  # 2. index throughput, fresh index each time.
  for t in 1 2; do
    rm -rf "$WORK/idx_t$t"
    measure "index_threads$t" - "$U" index --dataset "$DB" --out "$WORK/idx_t$t" --threads "$t" --quiet
  done
  IDX=$WORK/idx_t2
  # 2./3. queries: throughput (one query per thread) and latency (both threads on each query).
  for mode in queries within; do
    for rk in 1024 0; do
      for t in 1 2; do
        [ "$mode" = within ] && { [ "$t" = 1 ] || [ "$rk" = 0 ]; } && continue
        name=rk${rk}_threads$t; [ "$mode" = within ] && name=latency_rk${rk}_threads$t
        out=$WORK/q_$name
        rm -rf "$out"
        measure "query_$name" - "$U" query --index "$IDX" --dataset "$Q" --out "$out" \
          --threads "$t" --parallel "$mode" --rerank-keypoints "$rk" --top-k 10 --quiet
        stages "$out" > "$out/stages.json"
        $RECALL --db "$DB" --query "$Q" --matches "$out/matches.csv" > "$out/recall.json"
        measure "query_${name}_stages" "$out/stages.json" true
        measure "query_${name}_recall" "$out/recall.json" true
      done
    done
  done
  # 3. Python baseline (same data, same session).
  for t in $PY_THREADS; do
    measure "python_threads$t" - sh -c "$PY '$ROOT/bench/python_baseline.py' '$DB/rgb_0' '$Q/rgb_0' \
      --top-k 10 --threads $t --max-keypoints $KP > '$WORK/python_t$t.json'"
    $RECALL --db "$DB" --query "$Q" --python "$WORK/python_t$t.json" > "$WORK/python_t${t}_recall.json"
    $PY -c "import json,sys; d=json.load(open(sys.argv[1])); d.pop('ms_per_query'); d.pop('results'); print(json.dumps(d))" \
      "$WORK/python_t$t.json" > "$WORK/python_t${t}_summary.json"
    measure "python_threads${t}_summary" "$WORK/python_t${t}_summary.json" true
    measure "python_threads${t}_recall" "$WORK/python_t${t}_recall.json" true
  done
fi

# 4. COLMAP on the pairs underloc evaluated (K = 10 per query).
if [ "$COLMAP" = 1 ] && command -v colmap > /dev/null; then
  for t in $COLMAP_THREADS; do
    measure "colmap_threads$t" "$WORK/colmap_t$t.json" sh -c "'$ROOT/bench/colmap_baseline.sh' \
      '$DB' '$Q' '$WORK/q_rk1024_threads1/matches.csv' '$WORK/colmap_t$t' $t $KP > '$WORK/colmap_t$t.json'"
  done
fi

# 5. Global descriptor variants: R@K of the global ranking alone and after the rerank.
if [ "$VARIANTS" = 1 ]; then
  XFEAT=${UNDERLOC_XFEAT_MODELS:-/work/shared/data/models/xfeat}
  for preset in default hard; do
    S=$WORK/sim_$preset
    simulate "$preset" "$S"
    run_variant() {  # run_variant NAME "INDEX FLAGS" "QUERY FLAGS"
      local name=${preset}_$1 idx=$WORK/var_idx_${preset}_$1 out=$WORK/var_q_${preset}_$1
      rm -rf "$idx" "$out"
      # shellcheck disable=SC2086
      measure "var_index_$name" - "$U" index --dataset "$S/visit_1" --out "$idx" --threads 2 --quiet $2
      # shellcheck disable=SC2086
      measure "var_query_$name" - "$U" query --index "$idx" --dataset "$S/visit_2" --out "$out" \
        --threads 2 --top-k 10 --quiet $3
      stages "$out" > "$out/stages.json"
      $RECALL --db "$S/visit_1" --query "$S/visit_2" --matches "$out/matches.csv" > "$out/recall.json"
      measure "var_stages_$name" "$out/stages.json" true
      measure "var_recall_$name" "$out/recall.json" true
      rm -rf "$idx"  # the index caches are large; the outputs stay
    }
    for k in 16 32 64 128; do run_variant "rootsift_vlad$k" "--vlad-clusters $k" ""; done
    for f in sift orb akaze; do run_variant "${f}_vlad64" "--features $f" ""; done
    run_variant "rootsift_vlad64_clahe" "--clahe" ""
    run_variant "rootsift_vlad64_pca64" "--pca-dim 64" ""
    run_variant "rootsift4096_vlad64" "--max-keypoints 4096" ""
    if [ -d "$XFEAT" ]; then
      run_variant "xfeat_vlad64" "--features xfeat --models $XFEAT" \
        "--matcher lighterglue --matcher-models $XFEAT" || echo "xfeat variant failed" >&2
    fi
  done
fi
echo "results: $RES" >&2
