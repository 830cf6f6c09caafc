#!/usr/bin/env python3
"""Call overhead of the Python binding over the Rust call it wraps, in one process.

    python python/benchmarks/overhead.py [--backend cpu] [--calls 2000]

For each case the same Rust function runs (a) timed inside Rust on an image already converted
(`_native.time_rust_call`) and (b) through the Python binding (numpy array in: dtype and shape
checks, one copy in, one array out, GIL released around the call). The difference is what the
binding costs a call. Median of 7 rounds; prints a table and the adapter.
"""
import argparse
import statistics
import time

import numpy as np

import vehicle_vision as vv
from vehicle_vision import _native


def per_call(fn, calls):
    fn()
    t = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t) / calls


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="cpu")
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=7)
    a = ap.parse_args()
    ctx = vv.Context(a.backend)
    rng = np.random.default_rng(1)
    cases = [
        ("erode 3x3", "erode", lambda img: vv.erode(ctx, img, "rect", (3, 3), 1)),
        ("gaussian_blur 5x5", "gaussian_blur", lambda img: vv.gaussian_blur(ctx, img, 5)),
    ]
    print(f"adapter: {ctx.adapter}; {a.calls} calls x {a.rounds} rounds, median")
    print(f"{'case':<20} {'size':>9} {'Rust':>10} {'Python':>10} {'overhead':>10} {'ratio':>6}")
    for w, h in ((176, 144), (640, 480)):
        img = rng.integers(0, 256, (h, w), dtype=np.uint8)
        for label, op, call in cases:
            rust, py = [], []
            for _ in range(a.rounds):
                rust.append(_native.time_rust_call(ctx, op, img, a.calls))
                py.append(per_call(lambda: call(img), a.calls))
            r, p = statistics.median(rust), statistics.median(py)
            print(f"{label:<20} {w:>4}x{h:<4} {r * 1e6:>8.1f}us {p * 1e6:>8.1f}us {(p - r) * 1e6:>8.1f}us {p / r:>6.2f}")


if __name__ == "__main__":
    main()
