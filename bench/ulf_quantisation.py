#!/usr/bin/env python3
"""How much RootSIFT loses when a feature file stores it as bytes (docs/scale.md).

Reads raw float32 feature files (.ulf written with descriptor_encoding "raw", e.g. schema 1 or an
index of float descriptors) and compares three byte encodings of the same values, value = byte /
scale: a fixed scale of 255 (every value in [0, 1] fits), a fixed scale of 512 (bytes saturate
above 255/512 = 0.498) and the per-file scale WriteFeatureFile uses (255 / the file's largest
value). For each: the error per value and per descriptor, the share of saturated values, and how
many ratio-test nearest-neighbour matches (ratio 0.8, L2) between consecutive images stay the
same.

    python3 bench/ulf_quantisation.py IDX/features [--pairs 20]
"""
import argparse
import glob
import json
import os
import struct

import numpy as np


def read_ulf(path):
    with open(path, "rb") as f:
        data = f.read()
    assert data[:6] == b"ULFEAT", path
    (hlen,) = struct.unpack("<I", data[8:12])
    h = json.loads(data[12 : 12 + hlen])
    if h.get("descriptor_encoding", "raw") != "raw" or h["descriptor_dtype"] != "float32":
        raise SystemExit(f"{path}: not a raw float32 feature file")
    n, d = h["num_keypoints"], h["descriptor_dim"]
    off = 12 + hlen + n * 12
    return np.frombuffer(data, dtype="<f4", count=n * d, offset=off).reshape(n, d)


def encode(x, scale):
    return np.minimum(np.round(x.astype(np.float64) * scale), 255).astype(np.uint8)


def decode(q, scale):
    return q.astype(np.float32) * np.float32(1.0 / scale)


def ratio_matches(a, b, ratio=0.8):
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    idx = np.argsort(d2, axis=1)[:, :2]
    best = d2[np.arange(len(a)), idx[:, 0]]
    second = d2[np.arange(len(a)), idx[:, 1]]
    ok = np.sqrt(np.maximum(best, 0)) < ratio * np.sqrt(np.maximum(second, 0))
    return {(i, int(idx[i, 0])) for i in np.nonzero(ok)[0]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("features", help="folder of raw float32 .ulf files")
    ap.add_argument("--pairs", type=int, default=20, help="consecutive image pairs matched")
    args = ap.parse_args()
    files = sorted(glob.glob(os.path.join(args.features, "*.ulf")))
    descs = [read_ulf(p) for p in files]
    descs = [d for d in descs if len(d)]
    allv = np.concatenate(descs)
    row_max = allv.max(1)
    file_max = np.array([d.max() for d in descs])
    print(f"{len(descs)} files, {len(allv)} descriptors of {allv.shape[1]} values")
    print("largest value per descriptor: median %.3f, p99 %.3f, max %.3f" %
          (np.median(row_max), np.percentile(row_max, 99), row_max.max()))
    print("largest value per file: min %.3f, median %.3f, max %.3f" %
          (file_max.min(), np.median(file_max), file_max.max()))
    encodings = {
        "fixed 255": lambda d: 255.0,
        "fixed 512": lambda d: 512.0,
        "per file 255/max": lambda d: 255.0 / float(d.max()),
    }
    print("| encoding | mean abs error | max abs error | mean rel. L2 error per descriptor | "
          "saturated values | ratio-test matches kept (float -> bytes) |")
    print("|---|---:|---:|---:|---:|---:|")
    pairs = [(i, i + 1) for i in range(min(args.pairs, len(descs) - 1))]
    float_matches = [ratio_matches(descs[i], descs[j]) for i, j in pairs]
    for name, scale_of in encodings.items():
        abs_err, rel_err, sat, total = [], [], 0, 0
        deq = []
        for d in descs:
            s = scale_of(d)
            q = encode(d, s)
            r = decode(q, s)
            deq.append(r)
            e = np.abs(r - d)
            abs_err.append(e.ravel())
            rel_err.append(np.linalg.norm(r - d, axis=1) / np.maximum(np.linalg.norm(d, axis=1), 1e-12))
            sat += int((np.round(d.astype(np.float64) * s) > 255).sum())
            total += d.size
        abs_err = np.concatenate(abs_err)
        rel_err = np.concatenate(rel_err)
        kept = same = quantised = 0
        for (i, j), fm in zip(pairs, float_matches):
            qm = ratio_matches(deq[i], deq[j])
            kept += len(fm & qm)
            same += len(fm)
            quantised += len(qm)
        print("| %s | %.2e | %.2e | %.3f %% | %.4f %% | %d of %d (%.2f %%); %d with bytes |" %
              (name, abs_err.mean(), abs_err.max(), 100 * rel_err.mean(), 100.0 * sat / total,
               kept, same, 100.0 * kept / max(same, 1), quantised))


if __name__ == "__main__":
    main()
