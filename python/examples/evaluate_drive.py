#!/usr/bin/env python3
"""Evaluate a pipeline over a recorded drive with Ray, locally or on a cluster.

    # The PISALA rig (frames + truth.csv rendered first), Tables 1-2 printed:
    python python/examples/evaluate_drive.py pisala --render-rig /tmp/rig --out /tmp/pisala.parquet
    # GTSDB frames, recall against its gt.txt:
    python python/examples/evaluate_drive.py signs --frames ../shared/data/traffic_sign_gtsdb \\
        --gt ../shared/data/traffic_sign_gtsdb/gt.txt --out /tmp/signs.parquet
    # The same on a cluster (the head's Ray client address), 16 workers:
    python python/examples/evaluate_drive.py pisala --frames /data/rig --truth /data/rig/truth.csv \\
        --address ray://head:10001 --workers 16 --out /data/out/pisala.parquet

Frames: a folder (--frames), a file listing paths (--list) or a Parquet table of encoded
frames with columns path and bytes (--table). Per-frame rows go to --out (Parquet); the
summary is aggregated from that file.
"""
import argparse
import time
from pathlib import Path

import ray

from vehicle_vision import batch


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pipeline", choices=["pisala", "signs"])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--frames", help="folder of frames")
    src.add_argument("--list", help="text file, one frame path a line")
    src.add_argument("--table", help="Parquet table of encoded frames (path, bytes)")
    src.add_argument("--render-rig", metavar="DIR", help="render the PISALA rig's 165 frames into DIR first")
    ap.add_argument("--out", required=True, help="per-frame Parquet output")
    ap.add_argument("--address", help="Ray cluster address (default: start a local one)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cpus-per-worker", type=int, default=1)
    ap.add_argument("--gpus-per-worker", type=float, default=None, help="default: 1 where the cluster has GPUs")
    ap.add_argument("--suite", default="nominal", help="PISALA rig suite (nominal, cell, clutter, colours, wear)")
    ap.add_argument("--board", default="white", help="PISALA rig board (white, grey, dark)")
    ap.add_argument("--truth", help="PISALA truth.csv (default: beside the frames)")
    ap.add_argument("--database", help="signs: GTSRB-format database folder (classification)")
    ap.add_argument("--gt", help="signs: GTSDB gt.txt for the recall")
    a = ap.parse_args()

    frames, table = a.frames, a.table
    if a.list:
        frames = [line.strip() for line in open(a.list) if line.strip()]
    if a.render_rig:
        batch.render_pisala_rig(a.render_rig, a.suite, a.board)
        frames = a.render_rig
    if a.pipeline == "pisala":
        config = batch.pisala_rig_config(a.suite, a.board)
    else:
        config = {"database": a.database}

    ray.init(address=a.address, include_dashboard=False) if a.address else ray.init(include_dashboard=False)
    t = time.perf_counter()
    rows = batch.evaluate(a.pipeline, frames, a.out, config, table=table, num_workers=a.workers,
                          cpus_per_worker=a.cpus_per_worker, num_gpus_per_worker=a.gpus_per_worker)
    dt = time.perf_counter() - t
    print(f"{len(rows)} frames in {dt:.1f} s ({len(rows) / dt:.1f} frames/s) on {a.workers} workers -> {a.out}")
    errors = rows[rows["error"] != ""]
    if len(errors):
        print(f"{len(errors)} frames failed, the first: {errors.iloc[0]['path']}: {errors.iloc[0]['error']}")
    if a.pipeline == "pisala":
        truth = a.truth or str(Path(a.render_rig or a.frames) / "truth.csv")
        print(batch.format_pisala_summary(batch.pisala_summary(a.out, truth)))
    elif a.gt:
        for half, s in batch.signs_summary(a.out, a.gt).items():
            print(f"signs, {half}: {s['red_found']}/{s['red_signs']} red signs found (recall "
                  f"{100 * s['recall']:.1f}% at IoU >= 0.5), {s['false_per_frame']:.2f} false "
                  f"detections a frame over {s['frames']} frames")


if __name__ == "__main__":
    main()
