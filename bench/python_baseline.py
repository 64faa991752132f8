#!/usr/bin/python3
"""The UnderLoc classical pipeline written the way a user would write it with python3-opencv.

Same steps and parameters as `underloc index` + `underloc query` (defaults): resize to fit 640x480,
RootSIFT (2048 strongest by default, --max-keypoints; contrast threshold 0.02), VLAD-64 with signed-sqrt + intra + L2 norm over
a k-means vocabulary trained on the database, exact top-K by a dot product, mutual-NN + ratio 0.8
matching (cv2.BFMatcher), cv2.findHomography(USAC_MAGSAC, 3 px), bidirectional reprojection error
over inliers, chi = 10 px. Database features are computed once and kept in memory (like the index
cache). Prints one JSON object with per-query timings and the best match per query.

Usage: bench/python_baseline.py DB_DIR QUERY_DIR [--top-k 10] [--threads 1] [--max-keypoints 2048]
--threads sets cv2.setNumThreads (OpenCV's internal parallelism; the loop itself is serial, the
way a user would write it).
Run with Debian's /usr/bin/python3 (python3-opencv, python3-numpy).
"""
import argparse
import json
import os
import sys
import time

import cv2
import numpy as np


def load(path):
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    h, w = img.shape[:2]
    s = min(1.0, min(640 / max(w, h), 480 / min(w, h)))
    if s < 1:
        img = cv2.resize(img, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


SIFT = None  # cv2.SIFT_create(max_keypoints, 3, 0.02, 10, 1.6), made in main()


def rootsift(gray):
    kps, desc = SIFT.detectAndCompute(gray, None)
    if desc is None:
        return np.zeros((0, 2), np.float32), np.zeros((0, 128), np.float32)
    desc = desc / (np.abs(desc).sum(axis=1, keepdims=True) + 1e-12)
    desc = np.sqrt(desc).astype(np.float32)
    return np.float32([k.pt for k in kps]), desc


def vlad(desc, centers):
    k, d = centers.shape
    v = np.zeros((k, d), np.float32)
    if len(desc):
        dist = (centers ** 2).sum(1)[None, :] - 2 * desc @ centers.T
        a = dist.argmin(1)
        for c in range(k):
            sel = desc[a == c]
            if len(sel):
                v[c] = (sel - centers[c]).sum(0)
    v = np.sign(v) * np.sqrt(np.abs(v))
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    v = v.ravel()
    return v / max(np.linalg.norm(v), 1e-12)


BF = cv2.BFMatcher(cv2.NORM_L2)


def match(d0, d1, ratio=0.8):
    if len(d0) < 2 or len(d1) < 2:
        return []
    fw = BF.knnMatch(d0, d1, k=2)
    bw = BF.match(d1, d0)
    back = {m.queryIdx: m.trainIdx for m in bw}
    out = []
    for pair in fw:
        if len(pair) < 2:
            continue
        m, n = pair
        if m.distance < ratio * n.distance and back.get(m.trainIdx) == m.queryIdx:
            out.append((m.queryIdx, m.trainIdx))
    return out


def register(k0, d0, k1, d1):
    m = match(d0, d1)
    if len(m) < 15:
        return 0, None, None
    p0 = np.float64([k0[i] for i, _ in m])
    p1 = np.float64([k1[j] for _, j in m])
    H, mask = cv2.findHomography(p0, p1, cv2.USAC_MAGSAC, 3.0, maxIters=10000, confidence=0.999)
    if H is None:
        return 0, None, None
    inl = mask.ravel().astype(bool)
    if inl.sum() < 15:
        return int(inl.sum()), H, None
    a, b = p0[inl], p1[inl]
    f = cv2.perspectiveTransform(a[None], H)[0] - b
    g = cv2.perspectiveTransform(b[None], np.linalg.inv(H))[0] - a
    err = 0.5 * (np.sqrt((f ** 2).sum(1).mean()) + np.sqrt((g ** 2).sum(1).mean()))
    return int(inl.sum()), H, float(err)


def images(d):
    exts = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp")
    return sorted(os.path.join(d, f) for f in os.listdir(d) if f.lower().endswith(exts))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("db")
    ap.add_argument("queries")
    ap.add_argument("--top-k", type=int, default=10)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--max-keypoints", type=int, default=2048)
    a = ap.parse_args()
    global SIFT
    SIFT = cv2.SIFT_create(a.max_keypoints, 3, 0.02, 10, 1.6)
    cv2.setNumThreads(a.threads)
    t0 = time.perf_counter()
    db = [rootsift(load(p)) for p in images(a.db)]
    index_s = time.perf_counter() - t0
    train = np.concatenate([d for _, d in db])
    crit = (cv2.TERM_CRITERIA_MAX_ITER + cv2.TERM_CRITERIA_EPS, 25, 1e-4)
    cv2.setRNGSeed(42)
    _, _, centers = cv2.kmeans(train, 64, None, crit, 1, cv2.KMEANS_PP_CENTERS)
    G = np.stack([vlad(d, centers) for _, d in db])
    names = [os.path.basename(p) for p in images(a.db)]
    rows, times = [], []
    tq = time.perf_counter()
    for q in images(a.queries):
        t = time.perf_counter()
        kq, dq = rootsift(load(q))
        g = vlad(dq, centers)
        sims = G @ g
        cand = np.argsort(-sims, kind="stable")[: a.top_k]
        regs = [register(kq, dq, *db[c]) for c in cand]
        b = max(range(len(cand)), key=lambda r: (regs[r][0], -r))  # most inliers, then rank
        inl, H, err = regs[b]
        best = (inl, -b, cand[b])
        times.append((time.perf_counter() - t) * 1000)
        rows.append({"query": os.path.basename(q), "best": names[best[2]], "inliers": inl,
                     "reprojection_error_px": err,
                     "accepted": err is not None and err <= 10})
    query_wall_s = time.perf_counter() - tq
    print(json.dumps({"db_images": len(db), "queries": len(rows), "index_s": index_s,
                      "threads": a.threads, "max_keypoints": a.max_keypoints, "query_wall_s": query_wall_s,
                      "ms_per_query_mean": float(np.mean(times)) if times else None,
                      "ms_per_query": times, "results": rows}, indent=1))


if __name__ == "__main__":
    sys.exit(main())
