#!/usr/bin/python3
"""Recall@K at a distance radius for UnderLoc query output and the Python baseline.

Ground truth comes from the VSLAM-LAB sequence folders of the database and the query visit
(rgb.csv maps the timestamp to the image path, groundtruth.csv the timestamp to tx, ty in metres).
A retrieved database image is correct when its true position is within --radius-m (default 2 m)
of the query's true position. Queries without any database image within the radius are left out
of the denominators (standard VPR protocol) and counted as "no_true_match".

Inputs (exactly one):
  --matches OUT/matches.csv   underloc query output. Reports
        global_R@K: R@K of the global ranking alone (rank column);
        rerank_R@K: R@K after the rerank (is_best first, then the other candidates by inliers,
                    ties by global rank); rerank_R@1 is "the best match is true".
        accepted_precision: of the accepted best matches, the share that are true.
  --python baseline.json      bench/python_baseline.py output (best match per query): R@1.

Usage: bench/recall_at_1.py --db SIM/visit_1 --query SIM/visit_2 (--matches F | --python F)
       [--radius-m 2] [--ks 1,5,10]
Prints one JSON object.
"""
import argparse
import csv
import json
import math
import os
import sys


def read_positions(seq):
    """Maps image key ('rgb_0/000001.jpg') and its basename to (x, y)."""
    ts_to_path = {}
    with open(os.path.join(seq, "rgb.csv"), newline="") as f:
        r = csv.reader(f)
        next(r)
        for row in r:
            if row:
                ts_to_path[row[0].strip()] = row[1].strip()
    pos = {}
    with open(os.path.join(seq, "groundtruth.csv"), newline="") as f:
        r = csv.reader(f)
        next(r)
        for row in r:
            if not row:
                continue
            path = ts_to_path.get(row[0].strip())
            if path is None:
                continue
            xy = (float(row[1]), float(row[2]))
            pos[path] = xy
            pos[os.path.basename(path)] = xy
    if not pos:
        sys.exit(f"{seq}: no positions (rgb.csv and groundtruth.csv timestamps do not join)")
    return pos


def lookup(pos, name, what):
    if name in pos:
        return pos[name]
    b = os.path.basename(name)
    if b in pos:
        return pos[b]
    sys.exit(f"{what}: image '{name}' has no ground-truth position")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--db", required=True)
    ap.add_argument("--query", required=True)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--matches")
    g.add_argument("--python")
    ap.add_argument("--radius-m", type=float, default=2.0)
    ap.add_argument("--ks", default="1,5,10")
    a = ap.parse_args()
    ks = [int(k) for k in a.ks.split(",")]
    dbp = read_positions(a.db)
    qp = read_positions(a.query)
    # Unique database positions (keys are stored twice: full key and basename).
    db_xy = list({k: v for k, v in dbp.items() if "/" in k}.values()) or list(dbp.values())

    def has_true(qxy):
        return any(math.dist(qxy, d) <= a.radius_m for d in db_xy)

    def true(qname, dbname):
        return math.dist(lookup(qp, qname, a.query), lookup(dbp, dbname, a.db)) <= a.radius_m

    out = {"radius_m": a.radius_m}
    if a.python:
        with open(a.python) as f:
            res = json.load(f)["results"]
        n = hit = acc = acc_true = no_true = 0
        for r in res:
            if not has_true(lookup(qp, r["query"], a.query)):
                no_true += 1
                continue
            n += 1
            t = true(r["query"], r["best"])
            hit += t
            if r.get("accepted"):
                acc += 1
                acc_true += t
        out.update({"queries": n, "no_true_match": no_true, "rerank_R@1": hit / n if n else None,
                    "accepted": acc, "accepted_precision": acc_true / acc if acc else None})
    else:
        per_q = {}
        with open(a.matches, newline="") as f:
            for row in csv.DictReader(f):
                per_q.setdefault(row["query"], []).append(row)
        n = no_true = acc = acc_true = 0
        g_hits = {k: 0 for k in ks}
        r_hits = {k: 0 for k in ks}
        for q, rows in per_q.items():
            if not has_true(lookup(qp, q, a.query)):
                no_true += 1
                continue
            n += 1
            by_rank = sorted(rows, key=lambda r: int(r["rank"]))
            flags = [true(q, r["db"]) for r in by_rank]
            rer = sorted(range(len(by_rank)),
                         key=lambda i: (-int(by_rank[i]["is_best"]),
                                        -int(by_rank[i]["num_inliers"] or 0), i))
            for k in ks:
                g_hits[k] += any(flags[:k])
                r_hits[k] += any(flags[i] for i in rer[:k])
            best = [i for i, r in enumerate(by_rank) if r["is_best"] == "1"]
            if best and by_rank[best[0]]["accepted"] == "1":
                acc += 1
                acc_true += flags[best[0]]
        out.update({"queries": n, "no_true_match": no_true})
        for k in ks:
            out[f"global_R@{k}"] = g_hits[k] / n if n else None
        for k in ks:
            out[f"rerank_R@{k}"] = r_hits[k] / n if n else None
        out.update({"accepted": acc, "accepted_precision": acc_true / acc if acc else None})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
