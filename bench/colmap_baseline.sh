#!/bin/bash
# COLMAP 3.8 (Debian `colmap`, CPU only) on the same query-candidate pairs that `underloc query`
# evaluated: `colmap feature_extractor` on every image that appears in a pair, then
# `colmap matches_importer --match_type pairs` (SIFT matching + two-view geometric verification)
# on exactly those pairs. Both steps are timed with /usr/bin/time (wall, user, sys).
#
# Usage: bench/colmap_baseline.sh DB_SEQ QUERY_SEQ OUT/matches.csv WORKDIR [THREADS] [MAX_FEATURES]
#   DB_SEQ, QUERY_SEQ: VSLAM-LAB sequence folders (e.g. SIM/visit_1, SIM/visit_2); the `db` and
#   `query` columns of matches.csv are image keys relative to them (e.g. rgb_0/000010.jpg).
#   WORKDIR is created (an existing one is emptied only if it holds a previous colmap run).
#   THREADS (default 1) goes to SiftExtraction.num_threads and SiftMatching.num_threads;
#   MAX_FEATURES (default 2048, UnderLoc's --max-keypoints default) to max_num_features.
# Prints one JSON object: images, pairs, the times in seconds, and ms per image / per pair.
#
# Settings: SiftExtraction.use_gpu 0, max_image_size 640 (the images are 640x480 already),
# max_num_features MAX_FEATURES (UnderLoc keeps as many strongest); SiftMatching.use_gpu 0, COLMAP's
# defaults otherwise (ratio 0.8, cross-check, max_error 4 px, 10000 trials).
set -euo pipefail
if [ $# -lt 4 ]; then
  sed -n 2,18p "$0" >&2
  exit 2
fi
DB_SEQ=$(realpath "$1")
Q_SEQ=$(realpath "$2")
MATCHES=$3
WORK=$4
THREADS=${5:-1}
MAX_FEATURES=${6:-2048}
export QT_QPA_PLATFORM=offscreen

if [ -e "$WORK" ]; then
  if [ -f "$WORK/.colmap_baseline" ]; then
    rm -rf "$WORK"
  elif [ -n "$(ls -A "$WORK")" ]; then
    echo "colmap_baseline: $WORK exists and is not an earlier colmap_baseline run; refusing" >&2
    exit 2
  fi
fi
mkdir -p "$WORK/images/db" "$WORK/images/q"
touch "$WORK/.colmap_baseline"

# Pairs file and image list from matches.csv (query, rank, db, ...).
/usr/bin/python3 - "$MATCHES" "$DB_SEQ" "$Q_SEQ" "$WORK" <<'EOF'
import csv, os, sys
matches, db_seq, q_seq, work = sys.argv[1:5]
pairs, imgs = [], set()
with open(matches, newline="") as f:
    for r in csv.DictReader(f):
        q, d = r["query"], r["db"]
        qn, dn = "q/" + q.replace("/", "_"), "db/" + d.replace("/", "_")
        for name, src in ((qn, os.path.join(q_seq, q)), (dn, os.path.join(db_seq, d))):
            if name not in imgs:
                imgs.add(name)
                os.symlink(os.path.abspath(src), os.path.join(work, "images", name))
        pairs.append(f"{qn} {dn}")
with open(os.path.join(work, "pairs.txt"), "w") as f:
    f.write("\n".join(pairs) + "\n")
with open(os.path.join(work, "image_list.txt"), "w") as f:
    f.write("\n".join(sorted(imgs)) + "\n")
EOF

NIMG=$(wc -l < "$WORK/image_list.txt")
NPAIR=$(wc -l < "$WORK/pairs.txt")

/usr/bin/time -f "%e %U %S" -o "$WORK/extract.time" \
  colmap feature_extractor --database_path "$WORK/db.db" --image_path "$WORK/images" \
    --image_list_path "$WORK/image_list.txt" --ImageReader.single_camera_per_folder 1 \
    --SiftExtraction.use_gpu 0 --SiftExtraction.max_image_size 640 \
    --SiftExtraction.max_num_features "$MAX_FEATURES" --SiftExtraction.num_threads "$THREADS" \
    > "$WORK/extract.log" 2>&1

/usr/bin/time -f "%e %U %S" -o "$WORK/match.time" \
  colmap matches_importer --database_path "$WORK/db.db" --match_list_path "$WORK/pairs.txt" \
    --match_type pairs --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$THREADS" \
    > "$WORK/match.log" 2>&1

/usr/bin/python3 - "$WORK" "$NIMG" "$NPAIR" "$THREADS" <<'EOF'
import json, os, sqlite3, sys
work, nimg, npair, threads = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
def t(name):
    e, u, s = (float(x) for x in open(os.path.join(work, name)).read().split()[-3:])
    return {"wall_s": e, "user_s": u, "sys_s": s}
ex, ma = t("extract.time"), t("match.time")
con = sqlite3.connect(os.path.join(work, "db.db"))
kp = con.execute("SELECT AVG(rows) FROM keypoints").fetchone()[0]
verified = con.execute("SELECT COUNT(*) FROM two_view_geometries WHERE rows >= 15").fetchone()[0]
print(json.dumps({
    "threads": threads, "images": nimg, "pairs": npair, "mean_keypoints": kp,
    "pairs_with_15_verified_inliers": verified,
    "extract": ex, "match_and_verify": ma,
    "extract_ms_per_image_wall": 1000 * ex["wall_s"] / nimg,
    "extract_ms_per_image_cpu": 1000 * (ex["user_s"] + ex["sys_s"]) / nimg,
    "match_verify_ms_per_pair_wall": 1000 * ma["wall_s"] / npair,
    "match_verify_ms_per_pair_cpu": 1000 * (ma["user_s"] + ma["sys_s"]) / npair,
    # Everything COLMAP did for these pairs, divided by the pairs.
    "total_ms_per_pair_wall": 1000 * (ex["wall_s"] + ma["wall_s"]) / npair,
    "total_ms_per_pair_cpu": 1000 * (ex["user_s"] + ex["sys_s"] + ma["user_s"] + ma["sys_s"]) / npair,
}))
EOF
