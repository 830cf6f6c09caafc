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


if __name__ == "__main__":
    main()
