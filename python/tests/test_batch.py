"""vehicle_vision.batch: a local Ray cluster of 2 workers evaluates 200 PISALA rig frames (165
of the white board, 35 of the grey one) and its per-frame Parquet equals a single-process run
frame by frame; the summary is the paper's Tables 1-2 layout."""
import os

import numpy as np
import pandas as pd
import pytest

import vehicle_vision as vv
from vehicle_vision import batch

ray = pytest.importorskip("ray") if os.environ.get("VV_REQUIRE_RAY", "0") != "1" else __import__("ray")


@pytest.fixture(scope="module")
def rig_frames(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    white = batch.render_pisala_rig(d / "white", "nominal", "white", 0)
    grey = batch.render_pisala_rig(d / "grey", "nominal", "grey", 0)[:35]
    return d, white, grey


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


def test_ray_equals_single_process(rig_frames, cluster, tmp_path):
    d, white, grey = rig_frames
    cfg = batch.pisala_rig_config("nominal", "white", 0)
    frames = white + grey  # the grey board's rig has the same camera and line width
    assert len(frames) == 200
    out = tmp_path / "pisala.parquet"
    got = batch.evaluate("pisala", frames, out, cfg, num_workers=2, batch_size=8)
    want = batch.evaluate_local("pisala", frames, cfg)
    assert len(got) == 200 and list(got["path"]) == sorted(frames)
    pd.testing.assert_frame_equal(got[want.columns], want, check_dtype=False)
    assert (got["error"] == "").all()
    # The Parquet on disk is the same table (written atomically: no temporary left).
    pd.testing.assert_frame_equal(pd.read_parquet(out), got)
    assert [p.name for p in tmp_path.iterdir()] == ["pisala.parquet"]
    # Tables 1-2 from the Parquet equal the tables of the detector run directly.
    white_rows = got[got["path"].isin(white)]
    s = batch.pisala_summary(white_rows, d / "white" / "truth.csv")
    det = vv.pisala.LineDetector(vv.Context("cpu"), vv.Camera(**cfg["camera"]),
                                 line_width_mm=cfg["line_width_mm"], polarity=cfg["polarity"])
    rows = []
    for f in vv.pisala.render_rig("nominal", "white", 0):
        c = det.detect(f["image"])["centre"]
        rows.append((f["rx_mm"], f["psi_deg"], f["rho_mm"], f["phi_deg"], c and c["rho_mm"], c and c["phi_deg"]))
    assert s == vv.pisala.tables(rows)
    assert s["large"]["n_images"] == 165 and s["large"]["tp"] >= 99.0
    print("\n" + batch.format_pisala_summary(s))


def test_ray_reads_a_parquet_table_of_encoded_frames(rig_frames, cluster, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    _, white, _ = rig_frames
    frames = white[:24]
    table = pa.table({"path": frames, "bytes": [open(p, "rb").read() for p in frames]})
    pq.write_table(table, tmp_path / "frames.parquet")
    cfg = batch.pisala_rig_config()
    got = batch.evaluate("pisala", None, tmp_path / "out.parquet", cfg, table=str(tmp_path / "frames.parquet"), num_workers=2)
    want = batch.evaluate_local("pisala", frames, cfg)
    pd.testing.assert_frame_equal(got[want.columns], want, check_dtype=False)


def test_bad_frames_are_rows_with_an_error(tmp_path):
    (tmp_path / "a.png").write_bytes(b"not a png")
    good = batch.render_pisala_rig(tmp_path / "rig")[:2]
    rows = batch.evaluate_local("pisala", [str(tmp_path / "a.png"), *good], batch.pisala_rig_config())
    assert rows.loc[0, "status"] == "error" and "decode_image" in rows.loc[0, "error"]
    assert (rows.loc[1:, "error"] == "").all() and rows.loc[1:, "found"].all()
    with pytest.raises(ValueError):
        batch.frame_paths([])
    with pytest.raises(ValueError):
        batch.FrameEvaluator("lidar", {})
    # An interrupted write leaves the previous file: the rename happens only after the write.
    out = tmp_path / "rows.parquet"
    batch.write_parquet(rows, out)
    before = out.read_bytes()

    class Boom(pd.DataFrame):
        def to_parquet(self, *a, **k):
            with open(a[0], "wb") as f:
                f.write(b"PAR1 truncated")
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        batch.write_parquet(Boom(rows), out)
    assert out.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_signs_summary_equals_vv_signs_eval():
    """The batch's signs summary scores as `vv signs eval` does (10 GTSDB frames, every 30th)."""
    from conftest import data_dir
    from test_pipelines import run_vv

    d = data_dir() / "traffic_sign_gtsdb"
    frames = sorted(str(p) for p in d.glob("*.jpg"))[::30]
    want = run_vv("signs", "eval", d, "--gt", d / "gt.txt", "--every", 30, "--json")
    rows = batch.evaluate_local("signs", frames, {})
    got = batch.signs_summary(rows, d / "gt.txt")["all"]
    assert (got["frames"], got["red_signs"], got["red_found"]) == (want["frames"], want["signs"], want["found"])
    assert got["false_per_frame"] == pytest.approx(want["false_per_frame"], abs=1e-12)
    assert got["precision"] == pytest.approx(want["precision"], abs=1e-12)
    assert want["frames"] == 10 and want["signs"] > 5
