"""Checks the Python module of an installed prefix (ctest -R install/python): it is imported
from the prefix, loads the prefix's libunderloc.so, and registers a synthetic pair.

Usage: PYTHONPATH=<prefix>/lib/python3/dist-packages python3 check_installed.py <prefix>
"""
import os
import sys

import cv2
import numpy as np

import underloc

prefix = os.path.realpath(sys.argv[1])
module = os.path.realpath(underloc.__file__)
assert module.startswith(prefix + os.sep), f"underloc imported from {module}, not {prefix}"
with open("/proc/self/maps") as maps:
    libs = {line.split()[-1] for line in maps if "libunderloc.so" in line}
assert libs and all(os.path.realpath(p).startswith(prefix + os.sep) for p in libs), libs

# Two crops of one blurred random image: a pixel (x, y) of a is (x + 10, y + 7) in b.
rng = np.random.default_rng(3)
base = cv2.GaussianBlur(rng.integers(0, 256, (500, 660, 3), dtype=np.uint8), (0, 0), 2.0)
a = np.ascontiguousarray(base[10:490, 10:650])
b = np.ascontiguousarray(base[3:483, 0:640])
r = underloc.register(a, b)
assert r.accepted, r.reason
corners = np.array([[0, 0, 1], [639, 0, 1], [639, 479, 1], [0, 479, 1]], np.float64).T
mapped = r.H @ corners
error = np.linalg.norm(mapped[:2] / mapped[2] - (corners[:2] + [[10], [7]]), axis=0).mean()
assert error < 1.0, (error, r.H)
print(f"underloc {underloc.__version__} from {module}: {r.num_inliers} inliers, H ok")
