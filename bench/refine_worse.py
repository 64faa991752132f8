#!/usr/bin/env python3
"""Whether the refined pairs that `bench_refine` left worse than the features alone can be told
from the others by what a query has: the NCC gain and the inlier error of the refinement.

    bench/refine_worse.py OUT [OUT ...] [--floors 0.0002,0.0005]

Reads OUT/pairs.csv of each `build/bench/bench_refine ... OUT '{...}'` run and pools the refined
pairs (the same query and database image accepted by both rows, the refinement kept). A pair is
worse when its corner error exceeds the features-only one by more than 0.001 px, as bench_refine
counts. Prints, for worse and for the other pairs, the median NCC gain, how many a minimum NCC
gain of each floor would refuse, and on how many the inlier error grew.
"""
import argparse
import csv
import os
import statistics


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="+", help="bench_refine output folders")
    ap.add_argument("--floors", default="0.0002,0.0005", help="NCC-gain floors to try")
    a = ap.parse_args()
    worse, other = [], []
    for d in a.out:
        with open(os.path.join(d, "pairs.csv"), newline="") as f:
            for r in csv.DictReader(f):
                if r["refined"] != "1":
                    continue
                row = {"gain": float(r["ncc_after"]) - float(r["ncc_before"]),
                       "grew": float(r["inlier_error_after_px"]) > float(r["inlier_error_before_px"])}
                bad = float(r["error_px"]) > float(r["error_first_px"]) + 1e-3
                (worse if bad else other).append(row)
    if not worse or not other:
        raise SystemExit(f"{len(worse)} worse and {len(other)} other refined pairs: nothing to compare")
    for name, rows in (("worse", worse), ("other", other)):
        refused = ", ".join(f"gain < {fl}: {sum(r['gain'] < float(fl) for r in rows)}"
                            for fl in a.floors.split(","))
        print(f"{name}: {len(rows)} refined pairs, median NCC gain "
              f"{statistics.median(r['gain'] for r in rows):.5f}, refused by {refused}; "
              f"inlier error grew on {sum(r['grew'] for r in rows)}")


if __name__ == "__main__":
    main()
