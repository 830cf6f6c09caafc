"""Threads: the GIL is released while the kernels run, and threads sharing one Context (or
using their own) get the results of a single-threaded run."""
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import vehicle_vision as vv
from conftest import ALL


def test_gil_is_released_during_a_call():
    rng = np.random.default_rng(3)
    ctx = vv.Context("cpu", threads=1)
    # A pair wide enough that a call lasts well over the 5 ms switch interval on this
    # machine (the width doubles until one call takes 40 ms).
    width = 640
    while True:
        left = rng.integers(0, 256, (480, width), dtype=np.uint8)
        right = np.roll(left, -7, axis=1)
        t0 = time.monotonic()
        vv.stereo_bm(ctx, left, right, num_disparities=64, block_size=21)
        if time.monotonic() - t0 > 0.04 or width >= 16 * 640:
            break
        width *= 2
    calls, spins = [], []
    done = threading.Event()

    def work():
        for _ in range(4):
            t0 = time.monotonic()
            vv.stereo_bm(ctx, left, right, num_disparities=64, block_size=21)
            calls.append((t0, time.monotonic()))
        done.set()

    t = threading.Thread(target=work)
    t.start()
    while not done.is_set():
        spins.append(time.monotonic())
    t.join()
    # Were the GIL held through a call, this thread could run only at the call's edges (a
    # switch interval, 5 ms, before it starts or after it ends); released, it runs all along.
    # So count its turns in the middle 60% of each call.
    inside = 0
    for t0, t1 in calls:
        d = t1 - t0
        inside += sum(t0 + 0.2 * d < x < t1 - 0.2 * d for x in spins)
    assert min(t1 - t0 for t0, t1 in calls) > 0.02  # the calls are long against 5 ms
    assert inside > 100, (inside, calls)


def test_threads_sharing_a_context_equal_one_thread():
    rng = np.random.default_rng(5)
    imgs = [rng.integers(0, 256, (120 + 7 * k, 160 + 5 * k), dtype=np.uint8) for k in range(8)]

    def chain(ctx, img):
        return vv.canny(ctx, vv.gaussian_blur(ctx, vv.erode(ctx, img, "cross", (5, 5)), 5), 40, 120)

    for ctx in ALL:
        want = [chain(ctx, i) for i in imgs]
        with ThreadPoolExecutor(4) as pool:
            got = list(pool.map(lambda i: chain(ctx, i), imgs * 3))
        assert all(np.array_equal(g, w) for g, w in zip(got, want * 3)), ctx.backend
    # Several contexts in one process, one a thread.
    with ThreadPoolExecutor(3) as pool:
        got = list(pool.map(lambda i: chain(vv.Context("cpu", threads=1), i), imgs))
    assert all(np.array_equal(g, chain(ALL[0], i)) for g, i in zip(got, imgs))
