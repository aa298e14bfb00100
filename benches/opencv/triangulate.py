#!/usr/bin/env python3
"""cv2.triangulatePoints on the points of benches/vision.rs: the same 25 keypoints with the
3x3 neighbour offsets (225 points), timed two ways: one call for all 225 (OpenCV's best
case) and 25 calls of 9 (one per keypoint, as a per-keypoint pipeline would). Prints the
median over 200 repetitions of each, in microseconds.

    benches/opencv/run.sh      (writes the points of the Rust bench, then runs this)
"""
import json
import statistics
import sys
import time

import cv2
import numpy as np


def main():
    data = json.load(open(sys.argv[1]))
    p1, p2 = np.array(data["p_left"], dtype=np.float64), np.array(data["p_right"], dtype=np.float64)
    pts = np.array(data["points"], dtype=np.float64)
    offsets = [(du, dv) for du in (-1, 0, 1) for dv in (-1, 0, 1)]
    a = np.array([[p[0] + du, p[1] + dv] for p in pts for du, dv in offsets]).T.copy()
    b = np.array([[p[2] + du, p[3] + dv] for p in pts for du, dv in offsets]).T.copy()
    per_kp = [(a[:, 9 * k : 9 * k + 9].copy(), b[:, 9 * k : 9 * k + 9].copy()) for k in range(25)]

    def one_call():
        h = cv2.triangulatePoints(p1, p2, a, b)
        return (h[:3] / h[3]).reshape(3, 25, 9).mean(axis=2)

    def per_keypoint():
        out = []
        for pa, pb in per_kp:
            h = cv2.triangulatePoints(p1, p2, pa, pb)
            out.append((h[:3] / h[3]).mean(axis=1))
        return out

    for name, f in [("one call, 225 points", one_call), ("25 calls of 9 points", per_keypoint)]:
        for _ in range(50):
            f()
        times = []
        for _ in range(200):
            t0 = time.perf_counter()
            f()
            times.append((time.perf_counter() - t0) * 1e6)
        print(json.dumps({"bench": "cv2.triangulatePoints " + name, "median_us": round(statistics.median(times), 1),
                          "min_us": round(min(times), 1), "opencv": cv2.__version__}))


if __name__ == "__main__":
    main()
