#!/usr/bin/env python3
"""Whether the refined pairs that `bench_refine` left worse than the features alone can be told
from the others by what a query has: the NCC gain and the inlier error of the refinement, and the
corner error the features' inliers predict.

    bench/refine_worse.py OUT [OUT ...] [--floors 0.0002,0.0005]

Reads OUT/pairs.csv of each `build/bench/bench_refine ... OUT '{...}'` run and pools the refined
pairs (the same query and database image accepted by both rows, the refinement kept). A pair is
worse when its corner error exceeds the features-only one by more than 0.001 px, as bench_refine
counts. Prints, for worse and for the other pairs, the median NCC gain, how many a minimum NCC
gain of each floor would refuse, on how many the inlier error grew and their mean number of ECC
iterations at the finest level (`ecc_iterations_made`); then the features' corner
error over the one they predict (`predicted_first_px`, RegistrationResult::
predicted_corner_error_px), median and quartiles, for both, and over all compared pairs how well
the prediction ranks the features' errors (Spearman's rank correlation) with the median of that
ratio: near 1, the prediction is calibrated. Last, for each shift floor k, what a guard that
also refused refinements moving the corners by less than k x the predicted error would have given
over all compared pairs: pairs made worse, median and p90 corner error.
"""
import argparse
import csv
import math
import os
import statistics


def ranks(v):
    order = sorted(range(len(v)), key=lambda i: v[i])
    r = [0.0] * len(v)
    i = 0
    while i < len(order):  # ties share their mean rank
        j = i
        while j + 1 < len(order) and v[order[j + 1]] == v[order[i]]:
            j += 1
        for k in range(i, j + 1):
            r[order[k]] = (i + j) / 2
        i = j + 1
    return r


def spearman(a, b):
    ra, rb = ranks(a), ranks(b)
    ma, mb = statistics.fmean(ra), statistics.fmean(rb)
    cov = sum((x - ma) * (y - mb) for x, y in zip(ra, rb))
    return cov / math.sqrt(sum((x - ma) ** 2 for x in ra) * sum((y - mb) ** 2 for y in rb))


def quartiles(v):
    q = statistics.quantiles(v, n=4) if len(v) > 1 else [v[0]] * 3
    return f"{q[1]:.3f} ({q[0]:.3f}-{q[2]:.3f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="+", help="bench_refine output folders")
    ap.add_argument("--floors", default="0.0002,0.0005", help="NCC-gain floors to try")
    ap.add_argument("--shift-floors", default="0.5,1", help="corner-shift floors (x predicted)")
    a = ap.parse_args()
    worse, other = [], []
    compared = []  # every compared pair: (features' error, predicted, final error, shift, refined)
    configs = set()
    missing = 0  # compared pairs without a prediction (pairs.csv written before it existed)
    for d in a.out:
        with open(os.path.join(d, "pairs.csv"), newline="") as f:
            for r in csv.DictReader(f):
                configs.add(r["config"])
                first = float(r["error_first_px"])
                pred = float(r.get("predicted_first_px") or "nan")
                if math.isfinite(pred) and pred > 0:
                    compared.append((first, pred, float(r["error_px"]), float(r["corner_shift_px"]),
                                     r["refined"] == "1"))
                else:
                    missing += 1
                if r["refined"] != "1":
                    continue
                row = {"gain": float(r["ncc_after"]) - float(r["ncc_before"]),
                       "iterations": int(r["ecc_iterations_made"]),
                       "grew": float(r["inlier_error_after_px"]) > float(r["inlier_error_before_px"]),
                       "luck": first / pred if math.isfinite(pred) and pred > 0 else None}
                bad = float(r["error_px"]) > first + 1e-3
                (worse if bad else other).append(row)
    if len(configs) > 1:
        raise SystemExit(f"pairs.csv holds {len(configs)} configurations ({', '.join(sorted(configs))}): "
                         "give bench_refine's JSON form, one configuration after the first")
    if missing:
        print(f"note: {missing} compared pairs have no predicted_first_px (older pairs.csv); "
              "they are left out of the prediction's figures")
    if not worse or not other:
        raise SystemExit(f"{len(worse)} worse and {len(other)} other refined pairs: nothing to compare")
    for name, rows in (("worse", worse), ("other", other)):
        refused = ", ".join(f"gain < {fl}: {sum(r['gain'] < float(fl) for r in rows)}"
                            for fl in a.floors.split(","))
        line = (f"{name}: {len(rows)} refined pairs, median NCC gain "
                f"{statistics.median(r['gain'] for r in rows):.5f}, refused by {refused}; "
                f"inlier error grew on {sum(r['grew'] for r in rows)}; mean ECC iterations "
                f"{statistics.fmean(r['iterations'] for r in rows):.2f}")
        luck = [r["luck"] for r in rows if r["luck"] is not None]
        if luck:
            line += f"; features' corner error / predicted, median (quartiles) {quartiles(luck)}"
        print(line)
    if len(compared) > 2:
        errors = [c[0] for c in compared]
        predicted = [c[1] for c in compared]
        ratio = [e / p for e, p in zip(errors, predicted)]
        print(f"all {len(errors)} compared pairs: features' corner error / predicted, median "
              f"(quartiles) {quartiles(ratio)}; Spearman rank correlation of predicted and "
              f"actual {spearman(predicted, errors):.3f}")
    for k in [float(x) for x in a.shift_floors.split(",") if x] if len(compared) > 1 else []:
        # Pairs not refined keep their final error; a refined one whose shift is below the floor
        # falls back to the features alone.
        final = [e if not refined or shift >= k * p else first
                 for first, p, e, shift, refined in compared]
        made_worse = sum(f > c[0] + 1e-3 for f, c in zip(final, compared))
        q = statistics.quantiles(final, n=10)
        print(f"refusing shifts < {k} x predicted: {made_worse} of {len(final)} pairs made worse, "
              f"corner error median {statistics.median(final):.3f}, p90 {q[8]:.3f} px")


if __name__ == "__main__":
    main()
