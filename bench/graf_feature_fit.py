#!/usr/bin/env python3
"""Where the SIFT matches of an Oxford graf pair put the homography, against the pair's H1toNp.

    /usr/bin/python3 bench/graf_feature_fit.py [--graf ../shared/data/graf] [--pair 3]

Extracts OpenCV SIFT (4096 keypoints, RootSIFT, ratio 0.8) from img1 and imgN at their native
800x640, then fits H to all matches by iteratively reweighted least squares (Cauchy weights on
the symmetric transfer error, scale annealed 3 -> 0.7 px, Hartley-normalised DLT) starting from
H1toNp itself. Prints the fitted H's mean corner error against H1toNp and how many matches lie
within 0.5 / 1 / 2 px under each: when the fit moves away from H1toNp and explains more matches
tightly, the matches (not the estimator) disagree with H1toNp. Needs python3-opencv and numpy.
"""
import argparse
import os

import cv2
import numpy as np


def corner_error(H, T, w=800, h=640):
    c = np.float64([[-.5, -.5], [w - .5, -.5], [w - .5, h - .5], [-.5, h - .5]]).reshape(-1, 1, 2)
    return float(np.linalg.norm(cv2.perspectiveTransform(c, H) - cv2.perspectiveTransform(c, T),
                                axis=2).mean())


def transfer(H, p):
    return cv2.perspectiveTransform(p.reshape(-1, 1, 2), H).reshape(-1, 2)


def normaliser(p):
    c = p.mean(0)
    s = np.sqrt(2) / np.linalg.norm(p - c, axis=1).mean()
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1]])


def irls(H, p1, p2, sigma, iterations=5):
    for _ in range(iterations):
        e2 = ((transfer(H, p1) - p2) ** 2).sum(1) + ((transfer(np.linalg.inv(H), p2) - p1) ** 2).sum(1)
        w = np.sqrt(1 / (1 + e2 / sigma ** 2))[:, None]
        Na, Nb = normaliser(p1), normaliser(p2)
        x, u = transfer(Na, p1), transfer(Nb, p2)
        z, o = np.zeros(len(x)), np.ones(len(x))
        A1 = np.stack([-x[:, 0], -x[:, 1], -o, z, z, z, u[:, 0] * x[:, 0], u[:, 0] * x[:, 1], u[:, 0]], 1)
        A2 = np.stack([z, z, z, -x[:, 0], -x[:, 1], -o, u[:, 1] * x[:, 0], u[:, 1] * x[:, 1], u[:, 1]], 1)
        Hn = np.linalg.svd(np.vstack([A1 * w, A2 * w]))[2][-1].reshape(3, 3)
        H = np.linalg.inv(Nb) @ Hn @ Na
        H /= H[2, 2]
    return H


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    a = argparse.ArgumentParser()
    a.add_argument("--graf", default=os.path.join(here, "..", "..", "shared", "data", "graf"))
    a.add_argument("--pair", type=int, default=3)
    args = a.parse_args()
    sift = cv2.SIFT_create(nfeatures=4096)

    def features(name):
        k, d = sift.detectAndCompute(cv2.imread(os.path.join(args.graf, name), cv2.IMREAD_GRAYSCALE), None)
        d = d / (np.abs(d).sum(1, keepdims=True) + 1e-12)
        return k, np.sqrt(d).astype(np.float32)

    k1, d1 = features("img1.png")
    k2, d2 = features("img%d.png" % args.pair)
    good = [m for m, n in cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2) if m.distance < 0.8 * n.distance]
    p1 = np.float64([k1[m.queryIdx].pt for m in good])
    p2 = np.float64([k2[m.trainIdx].pt for m in good])
    T = np.loadtxt(os.path.join(args.graf, "H1to%dp" % args.pair))
    H = T.copy()
    for sigma in (3, 2, 1.5, 1, 0.7):
        H = irls(H, p1, p2, sigma)

    def within(M):
        e = np.linalg.norm(transfer(M, p1) - p2, axis=1)
        return " / ".join(str(int((e < t).sum())) for t in (0.5, 1, 2))

    print("graf1->graf%d: %d matches; within 0.5 / 1 / 2 px: H1to%dp %s, fit %s; "
          "fit's mean corner error against H1to%dp %.3f px"
          % (args.pair, len(good), args.pair, within(T), within(H), args.pair, corner_error(H, T)))


if __name__ == "__main__":
    main()
