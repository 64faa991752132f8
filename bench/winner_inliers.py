#!/usr/bin/env python3
"""Inliers of the accepted winner of each query in two `underloc demo` (or query) outputs,
compared where both runs accept the same database image: the ratio B / A per query.

    bench/winner_inliers.py DEMO_OUT_A DEMO_OUT_B

Reads <dir>/report/query/matches.csv (a demo folder) or <dir>/matches.csv (a query folder).
"""
import csv
import os
import statistics
import sys


def winners(d):
    path = os.path.join(d, "report", "query", "matches.csv")
    if not os.path.exists(path):
        path = os.path.join(d, "matches.csv")
    with open(path, newline="") as f:
        return {r["query"]: (int(r["num_inliers"]), r["db"]) for r in csv.DictReader(f)
                if r["is_best"] == "1" and r["accepted"] == "1"}


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    a, b = winners(sys.argv[1]), winners(sys.argv[2])
    ratios = [b[q][0] / a[q][0] for q in a if q in b and a[q][1] == b[q][1] and a[q][0] > 0]
    if not ratios:
        sys.exit("no query accepted with the same database image in both runs")
    print(f"queries {len(ratios)} median {statistics.median(ratios):.2f} "
          f"min {min(ratios):.2f} max {max(ratios):.2f}")


if __name__ == "__main__":
    main()
