"""Evaluate a pipeline over recorded frames with Ray Data, on a laptop or a cluster.

The frames are files (a folder, a list of paths) or a Parquet/Arrow table of encoded frames
(columns ``path`` and ``bytes``). Ray Data reads them (``read_binary_files`` /
``read_parquet``), ``map_batches`` runs a pool of :class:`FrameEvaluator` actors (each holding
one :class:`vehicle_vision.Context` and one detector for its whole life), the per-frame rows
are written as Parquet, and the summary table is aggregated from that Parquet::

    import ray
    from vehicle_vision import batch
    ray.init()                                   # or ray.init(address="ray://head:10001")
    cfg = batch.pisala_rig_config("nominal", "white")
    rows = batch.evaluate("pisala", "frames/", "out/pisala.parquet", cfg, num_workers=4)
    print(batch.pisala_summary("out/pisala.parquet", "frames/truth.csv"))

Actors ask for a GPU (``num_gpus``) when the cluster has GPUs and use the device there
(``Context("auto")``); otherwise they are CPU actors on the CPU reference with ``num_cpus``
threads each. Results do not depend on the worker count, the batch size or the backend: every
kernel is bit-exact, and rows are sorted by path. :func:`evaluate_local` runs the same
evaluator in this process without Ray (the reference the tests compare with).

Pipelines: ``"pisala"`` (config: ``camera`` (a :meth:`vehicle_vision.Camera.to_dict`),
``line_width_mm``, ``polarity``) and ``"signs"`` (config: ``database``, a GTSRB-format folder,
optional). Decoding uses :func:`vehicle_vision.decode_image`, the decoder of ``vv``.
"""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence, Union

import vehicle_vision as vv

__all__ = [
    "FrameEvaluator", "evaluate", "evaluate_local", "format_pisala_summary", "frame_paths",
    "pisala_rig_config", "pisala_summary", "render_pisala_rig", "signs_summary", "write_parquet",
]

FRAME_SUFFIXES = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".pnm")
Frames = Union[str, os.PathLike, Sequence[Union[str, os.PathLike]]]


def frame_paths(frames: Frames) -> list[str]:
    """The frame files of a folder (sorted, by suffix), or a list of files as given."""
    if isinstance(frames, (str, os.PathLike)):
        p = Path(frames)
        if p.is_dir():
            out = sorted(str(f) for f in p.iterdir() if f.suffix.lower() in FRAME_SUFFIXES)
            if not out:
                raise ValueError(f"invalid argument `frames`: no frame files in {p}")
            return out
        if p.suffix.lower() in (".parquet", ".arrow", ".feather"):
            raise ValueError("invalid argument `frames`: a table goes through `table=`")
        return [str(p)]
    out = [str(f) for f in frames]
    if not out:
        raise ValueError("invalid argument `frames`: the list is empty")
    return out


class FrameEvaluator:
    """One worker's detector: ``__call__`` takes a batch ``{"path": [...], "bytes": [...]}``
    (Ray Data's numpy batch format) and returns one row per frame (flat columns, Parquet
    friendly). ``backend``: a :class:`vehicle_vision.Context` backend name; ``threads``: the
    CPU reference's thread count."""

    def __init__(self, pipeline: str, config: dict, backend: str = "auto", threads: Optional[int] = None):
        self.pipeline = pipeline
        self.ctx = vv.Context(backend, threads)
        if pipeline == "pisala":
            cam = vv.Camera(**config["camera"])
            self.det = vv.pisala.LineDetector(
                self.ctx, cam, line_width_mm=config.get("line_width_mm", 25.0), polarity=config.get("polarity", "dark")
            )
        elif pipeline == "signs":
            self.det = vv.signs.SignDetector()
            db = config.get("database")
            self.db = vv.signs.SignDatabase(db) if db else None
        else:
            raise ValueError(f"invalid argument `pipeline`: {pipeline!r} is not 'pisala' or 'signs'")

    def rows(self, paths: Iterable[str], blobs: Iterable[bytes]) -> list[dict[str, Any]]:
        """The rows of frames given as paths and their encoded bytes."""
        out = []
        for path, blob in zip(paths, blobs):
            path = str(path)
            try:
                row = self._row(bytes(blob))
                row["error"] = ""
            except (ValueError, OSError, RuntimeError) as e:
                row = self._empty()
                row["error"] = str(e)
            row["path"] = path
            out.append(row)
        return out

    def __call__(self, batch: dict) -> dict:
        import numpy as np

        rows = self.rows(batch["path"], batch["bytes"])
        return {k: np.array([r[k] for r in rows]) for k in rows[0]} if rows else {}

    def _empty(self) -> dict[str, Any]:
        if self.pipeline == "pisala":
            nan = float("nan")
            return {"status": "error", "found": False, "rho_mm": nan, "phi_deg": nan, "x1": nan, "y1": nan,
                    "x2": nan, "y2": nan, "inliers_left": 0, "inliers_right": 0, "strength": 0, "pairs": 0}
        return {"n_signs": 0, "signs_json": "[]"}

    def _row(self, blob: bytes) -> dict[str, Any]:
        if self.pipeline == "pisala":
            d = self.det.detect(vv.decode_image(blob, "gray"))
            c = d["centre"] or {}
            nan = float("nan")
            return {
                "status": d["status"], "found": bool(c),
                "rho_mm": c.get("rho_mm", nan), "phi_deg": c.get("phi_deg", nan),
                "x1": c.get("x1", nan), "y1": c.get("y1", nan), "x2": c.get("x2", nan), "y2": c.get("y2", nan),
                "inliers_left": d["inliers"][0], "inliers_right": d["inliers"][1],
                "strength": d["strength"], "pairs": d["pairs"],
            }
        found = self.det.detect(self.ctx, vv.decode_image(blob, "rgb"), self.db)
        return {"n_signs": len(found), "signs_json": json.dumps(found)}


def _read(paths: Optional[list[str]], table, block_rows: int):
    import ray

    # Reading is I/O: its tasks take no CPU slot, so actors holding every CPU of a small
    # machine (2 workers on 2 cores) cannot starve the reads that feed them.
    io = {"num_cpus": 0}
    if table is not None:
        # A table of encoded frames is read here with pyarrow and handed to Ray in blocks of
        # `block_rows` (Ray's own Parquet reader lists and reads files in CPU tasks, which
        # actors holding every CPU starve); for more frames than the driver holds, pass files.
        import pyarrow.parquet as pq

        if isinstance(table, (str, os.PathLike)):
            table = pq.read_table(table, columns=["path", "bytes"])
        table = table.select(["path", "bytes"])
        blocks = [table.slice(i, block_rows) for i in range(0, max(table.num_rows, 1), block_rows)]
        return ray.data.from_arrow(blocks)
    import inspect

    if "num_cpus" in inspect.signature(ray.data.read_binary_files).parameters:
        return ray.data.read_binary_files(paths, include_paths=True, **io)  # Ray >= 2.5x
    return ray.data.read_binary_files(paths, include_paths=True, ray_remote_args=io)


def _worker_resources(num_gpus_per_worker: Optional[float], cpus_per_worker: int) -> tuple[float, str, Optional[int]]:
    import ray

    gpus = ray.cluster_resources().get("GPU", 0)
    if num_gpus_per_worker is None:
        num_gpus_per_worker = 1.0 if gpus >= 1 else 0.0
    if num_gpus_per_worker > 0:
        return num_gpus_per_worker, "auto", None
    return 0.0, "cpu", cpus_per_worker


def evaluate(
    pipeline: str,
    frames: Optional[Frames],
    out: Union[str, os.PathLike],
    config: dict,
    *,
    table=None,
    num_workers: int = 2,
    cpus_per_worker: int = 1,
    num_gpus_per_worker: Optional[float] = None,
    batch_size: int = 16,
):
    """Runs ``pipeline`` over the frames on the Ray cluster this process is connected to
    (``ray.init()`` first; a local one is started otherwise), writes one Parquet file of
    per-frame rows, sorted by path, to ``out`` (atomically: a temporary file renamed) and
    returns the rows as a pandas DataFrame. ``num_workers`` actors run at once, each with
    ``cpus_per_worker`` CPUs and ``num_gpus_per_worker`` GPUs (default: one where the
    cluster has GPUs, else none)."""
    import pandas as pd
    import ray

    if num_workers < 1 or batch_size < 1 or cpus_per_worker < 1:
        raise ValueError("invalid argument: num_workers, batch_size and cpus_per_worker must be >= 1")
    if not ray.is_initialized():
        ray.init()
    paths = None if table is not None else frame_paths(frames)
    gpus, backend, threads = _worker_resources(num_gpus_per_worker, cpus_per_worker)
    ds = _read(paths, table, batch_size).map_batches(
        FrameEvaluator,
        fn_constructor_kwargs={"pipeline": pipeline, "config": config, "backend": backend, "threads": threads},
        batch_size=batch_size,
        batch_format="numpy",
        compute=ray.data.ActorPoolStrategy(size=num_workers),
        num_cpus=cpus_per_worker,
        num_gpus=gpus,
    )
    rows = ds.to_pandas()
    rows = rows.sort_values("path", kind="stable").reset_index(drop=True)
    write_parquet(rows, out)
    return pd.read_parquet(out)


def evaluate_local(pipeline: str, frames: Frames, config: dict, backend: str = "cpu", threads: Optional[int] = None):
    """The same evaluation in this process, one frame after the other, without Ray: a pandas
    DataFrame with the rows :func:`evaluate` writes."""
    import pandas as pd

    ev = FrameEvaluator(pipeline, config, backend, threads)
    paths = frame_paths(frames)
    blobs = (Path(p).read_bytes() for p in paths)
    rows = pd.DataFrame(ev.rows(paths, blobs))
    return rows.sort_values("path", kind="stable").reset_index(drop=True)


def write_parquet(rows, out: Union[str, os.PathLike]) -> None:
    """Writes a DataFrame to ``out`` through a temporary file in the same folder and a rename,
    so an interrupted run leaves the previous file or the new one, never a truncated one."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        rows.to_parquet(tmp, index=False)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


# --- PISALA: the rig's frames and the paper's Tables 1-2 -------------------------------------


def render_pisala_rig(out_dir: Union[str, os.PathLike], suite: str = "nominal", board: str = "white", seed: int = 0) -> list[str]:
    """Writes the rig's 165 frames of one suite and board as PNG (``{suite}_{board}_{index:03}.png``)
    and their truth to ``truth.csv`` in ``out_dir``; returns the frame paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    with open(out / "truth.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["file", "index", "rx_mm", "psi_deg", "rho_mm", "phi_deg"])
        for fr in vv.pisala.render_rig(suite, board, seed):
            name = f"{suite}_{board}_{fr['index']:03}.png"
            vv.save_image(out / name, fr["image"])
            w.writerow([name, fr["index"], repr(fr["rx_mm"]), repr(fr["psi_deg"]), repr(fr["rho_mm"]), repr(fr["phi_deg"])])
            paths.append(str(out / name))
    return paths


def pisala_rig_config(suite: str = "nominal", board: str = "white", seed: int = 0) -> dict:
    """The detector configuration ``vv pisala eval`` uses on the rig."""
    cam, width_mm, polarity = vv.pisala.rig_setup(suite, board, seed)
    return {"camera": cam.to_dict(), "line_width_mm": width_mm, "polarity": polarity}


def pisala_summary(rows, truth_csv: Union[str, os.PathLike]) -> dict:
    """PISALA's Tables 1-2 (small, medium, large) from per-frame rows (a DataFrame or a
    Parquet path) and the rig's ``truth.csv``, scored as ``vv pisala eval`` scores."""
    import pandas as pd

    if not isinstance(rows, pd.DataFrame):
        rows = pd.read_parquet(rows)
    truth = pd.read_csv(truth_csv)
    rows = rows.assign(file=rows["path"].map(lambda p: Path(p).name))
    m = truth.merge(rows, on="file", how="left", validate="one_to_one")
    if m["path"].isna().any():
        missing = m.loc[m["path"].isna(), "file"].tolist()
        raise ValueError(f"invalid argument `rows`: no result for {len(missing)} frames (first {missing[0]})")
    opt = lambda v: None if pd.isna(v) else float(v)  # noqa: E731
    table = [(r.rx_mm, r.psi_deg, r.rho_mm_x, r.phi_deg_x, opt(r.rho_mm_y), opt(r.phi_deg_y)) for r in m.itertuples()]
    return vv.pisala.tables(table)


def format_pisala_summary(summary: dict) -> str:
    """The tables as text in the paper's layout (TP, FP, N in % of images; accuracy in % of TPs)."""
    lines = [f"{'subset':<8} {'images':>6} {'TP':>6} {'FP':>6} {'N':>6} {'high':>6} {'medium':>6} {'low':>6} {'med rho mm':>10} {'med phi deg':>11}"]
    for k in ("small", "medium", "large"):
        s = summary[k]
        lines.append(
            f"{k:<8} {s['n_images']:>6} {s['tp']:>6.1f} {s['fp']:>6.1f} {s['n']:>6.1f} {s['strict_high']:>6.1f} "
            f"{s['strict_medium']:>6.1f} {s['strict_low']:>6.1f} {s['median_rho_mm']:>10.2f} {s['median_phi_deg']:>11.2f}"
        )
    return "\n".join(lines)


# --- Signs: recall on GTSDB-labelled frames --------------------------------------------------


def signs_summary(rows, gt_txt: Union[str, os.PathLike]) -> dict:
    """The signs recall of ``vv signs eval`` from per-frame sign rows (a DataFrame or a Parquet
    path) and a GTSDB ``gt.txt``: ``{"design", "report", "all"}``, each with ``recall`` (red
    signs found at IoU >= 0.5), ``false_per_frame``, ``precision`` and the counts."""
    import pandas as pd

    if not isinstance(rows, pd.DataFrame):
        rows = pd.read_parquet(rows)
    frames = [(Path(r.path).name, json.loads(r.signs_json)) for r in rows.itertuples()]
    return vv.signs.tally(frames, str(gt_txt))
