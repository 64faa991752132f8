#!/usr/bin/env python3
"""Mean corner error of `underloc register` on the Oxford graf pairs (img1 -> img2..6) against
their exact homographies H1toNp. Usage:

    bench/graf_register.py [--underloc build/src/underloc/cli/underloc] [--graf ../shared/data/graf]
                           [-- extra register flags...]

Prints one line per pair: accepted, inliers, mean corner error (px, 800x640 original pixels),
the corner error the feature estimate's inliers predict (`predicted_corner_error_px`, given in
working pixels, 600x480 with the default preprocessing, and printed scaled to original pixels by
800/600), what the final registration did and the time `register` reports. Needs only the standard library.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile


def apply(H, x, y):
    w = H[6] * x + H[7] * y + H[8]
    return ((H[0] * x + H[1] * y + H[2]) / w, (H[3] * x + H[4] * y + H[5]) / w)


def corner_error(H, T, width=800, height=640):
    corners = [(-0.5, -0.5), (width - 0.5, -0.5), (width - 0.5, height - 0.5), (-0.5, height - 0.5)]
    total = 0.0
    for x, y in corners:
        a, b = apply(H, x, y), apply(T, x, y)
        total += ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5
    return total / 4


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    p = argparse.ArgumentParser()
    p.add_argument("--underloc", default=os.path.join(here, "..", "build", "src", "underloc", "cli",
                                                      "underloc"))
    p.add_argument("--graf", default=os.path.join(here, "..", "..", "shared", "data", "graf"))
    p.add_argument("--pairs", default="2,3,4,5,6")
    p.add_argument("flags", nargs="*")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for n in [int(x) for x in a.pairs.split(",")]:
            out = os.path.join(tmp, "r.json")
            subprocess.run([a.underloc, "register", os.path.join(a.graf, "img1.png"),
                            os.path.join(a.graf, "img%d.png" % n), "--json", "--out", out] + a.flags,
                           check=True, stdout=subprocess.DEVNULL)
            j = json.load(open(out))
            T = [float(v) for v in open(os.path.join(a.graf, "H1to%dp" % n)).read().split()]
            err = corner_error(j["H"], T) if j["H"] else float("nan")
            r = j.get("refinement", {})
            t = j["timing_ms"]
            pred = j.get("predicted_corner_error_px")
            pred = float("nan") if pred is None else pred * 800 / 600
            print("graf1->graf%d: accepted=%s inliers=%d corner_error=%.3f px predicted=%.3f px "
                  "refined=%s "
                  "full_res=%s fallback=%s/%s extract=%.0f match=%.0f refine=%.0f ms %s" %
                  (n, j["accepted"], j["num_inliers"], err, pred, r.get("refined"),
                   r.get("full_resolution"), r.get("fallback_tried"), r.get("fallback_applied"),
                   t["extract_both"], t["match_and_verify"], t.get("refine", 0),
                   r.get("note", "")[:160]))
            sys.stdout.flush()


if __name__ == "__main__":
    main()
