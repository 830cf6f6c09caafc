#!/usr/bin/env python3
"""Times OpenCV on the operations `vv bench` measures, on one thread and on all, at the sizes
given, and prints a markdown table (median ms of repeated calls).

    pip install opencv-python-headless==5.1.0.95 numpy
    python3 scripts/opencv_bench.py [640x480 ...]

Run it right after `vv bench --sizes ...` on the same machine to compare within one run. The
input is a smoothed noise image, not `vv bench`'s own: the speed of these operations does not
depend on the content, except for Canny (edges), the distance transform and StereoBM
(texture), whose figures are therefore indicative.
"""
import os
import sys
import time

import cv2
import numpy as np


def frame(w, h):
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (h, w), dtype=np.uint8)
    return cv2.GaussianBlur(img, (7, 7), 0)


def median_ms(f, budget=0.3):
    for _ in range(3):
        f()
    times = []
    start = time.perf_counter()
    while time.perf_counter() - start < budget or len(times) < 5:
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    times.sort()
    return times[len(times) // 2] * 1e3


def cases(w, h):
    g = frame(w, h)
    rgb = cv2.merge([g, 255 - g, g // 2])
    k5 = np.ones((5, 5), np.uint8)
    right = np.roll(g, -8, axis=1)
    bm = cv2.StereoBM_create(numDisparities=64, blockSize=21)
    mx, my = np.meshgrid(np.arange(w, dtype=np.float32) * 0.9, np.arange(h, dtype=np.float32))
    m16, mfrac = cv2.convertMaps(mx, my, cv2.CV_16SC2)
    edges = cv2.Canny(g, 50, 150)
    templ = g[h // 3:h // 3 + 32, w // 3:w // 3 + 32].copy()
    return [
        ("gaussian 5x5", lambda: cv2.GaussianBlur(g, (5, 5), 0)),
        ("sobel dx", lambda: cv2.Sobel(g, cv2.CV_16S, 1, 0, ksize=3)),
        ("pyrDown", lambda: cv2.pyrDown(g)),
        ("canny 50/150", lambda: cv2.Canny(g, 50, 150)),
        ("rgb2hsv", lambda: cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)),
        ("erode 5x5", lambda: cv2.erode(g, k5)),
        ("remap bilinear", lambda: cv2.remap(g, m16, mfrac, cv2.INTER_LINEAR)),
        ("distance transform", lambda: cv2.distanceTransform(255 - edges, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)),
        ("matchTemplate 32x32 ccoeff_normed", lambda: cv2.matchTemplate(g, templ, cv2.TM_CCOEFF_NORMED)),
        ("StereoBM 64 disp, 21x21", lambda: bm.compute(g, right)),
    ]


def grid(n, w, h):
    """`n` points on the grid benches/flow.rs uses (at least 20 px from the border)."""
    aspect = (w - 40) / (h - 40)
    cols = max(1, int(np.ceil(np.sqrt(n * aspect))))
    rows = -(-n // cols)
    i = np.arange(n)
    x = 20 + (i % cols + 0.5) * (w - 40) / cols
    y = 20 + (i // cols + 0.5) * (h - 40) / rows
    return np.stack([x, y], 1).astype(np.float32).reshape(-1, 1, 2)


def two_view(n, outliers=0.3, sigma=0.5, seed=1):
    """`n` matches of a random two-camera scene, `outliers` of them random (as the Rust
    bench of RANSAC draws them)."""
    rng = np.random.default_rng(seed)
    p = np.stack([rng.uniform(-4, 4, n), rng.uniform(-3, 3, n), rng.uniform(3, 15, n)], 1)
    ang = 0.1
    r = cv2.Rodrigues(np.array([0.3, -0.5, 0.2]) * ang)[0]
    q = p @ r.T + np.array([0.8, 0.1, 0.1])
    f = 700.0
    a = np.stack([320 + f * p[:, 0] / p[:, 2], 240 + f * p[:, 1] / p[:, 2]], 1)
    b = np.stack([320 + f * q[:, 0] / q[:, 2], 240 + f * q[:, 1] / q[:, 2]], 1)
    a += rng.normal(0, sigma, a.shape)
    b += rng.normal(0, sigma, b.shape)
    k = int(outliers * n)
    b[:k] = np.stack([rng.uniform(0, 640, k), rng.uniform(0, 480, k)], 1)
    return a.astype(np.float32), b.astype(np.float32)


def motion_cases():
    """The motion-stereo families on the committed 640x480 pair (benches/corners.rs,
    benches/flow.rs) and RANSAC on 500 synthetic matches."""
    here = os.path.dirname(os.path.abspath(__file__))
    fix = os.path.join(here, "../tests/fixtures/motion")
    a = cv2.imread(os.path.join(fix, "chess01_a.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(os.path.join(fix, "chess01_b.png"), cv2.IMREAD_GRAYSCALE)
    h, w = a.shape
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    lk = lambda pts: cv2.calcOpticalFlowPyrLK(a, b, pts, None, winSize=(21, 21), maxLevel=3, criteria=crit)  # noqa: E731
    p500, p2000 = grid(500, w, h), grid(2000, w, h)
    ma, mb = two_view(500)
    return [
        ("goodFeaturesToTrack min eig, block 3", lambda: cv2.goodFeaturesToTrack(a, 500, 0.01, 10, blockSize=3)),
        ("goodFeaturesToTrack harris, block 3", lambda: cv2.goodFeaturesToTrack(a, 500, 0.01, 10, blockSize=3, useHarrisDetector=True, k=0.04)),
        ("calcOpticalFlowPyrLK 500 points", lambda: lk(p500)),
        ("calcOpticalFlowPyrLK 2000 points", lambda: lk(p2000)),
        ("findFundamentalMat RANSAC, 500 matches", lambda: cv2.findFundamentalMat(ma, mb, cv2.FM_RANSAC, 3, 0.99)),
    ], f"{w}x{h}"


def main():
    sizes = sys.argv[1:] or ["640x480"]
    all_threads = cv2.getNumThreads()
    print(f"OpenCV {cv2.__version__}, all threads = {all_threads}")
    print()
    print("| case | size | OpenCV 1 thread ms | OpenCV all threads ms |")
    print("|---|---|---:|---:|")
    for s in sizes:
        w, h = (int(v) for v in s.split("x"))
        for name, f in cases(w, h):
            cv2.setNumThreads(1)
            one = median_ms(f)
            cv2.setNumThreads(all_threads)
            every = median_ms(f)
            print(f"| {name} | {w}x{h} | {one:.3f} | {every:.3f} |")
    cases_m, size = motion_cases()
    for name, f in cases_m:
        cv2.setNumThreads(1)
        one = median_ms(f)
        cv2.setNumThreads(all_threads)
        every = median_ms(f)
        print(f"| {name} | {size} | {one:.3f} | {every:.3f} |")


if __name__ == "__main__":
    main()
