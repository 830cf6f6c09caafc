"""The pipeline bindings: equal to the Rust crate's own command line (`vv ... --json`) on real
frames, GPU = CPU through the binding, and the PISALA rig scored as `vv pisala eval` does."""
import json
import math
import subprocess

import cv2
import numpy as np
import pytest

import vehicle_vision as vv
from conftest import ALL, CPU, data_dir, vv_bin


def run_vv(*args):
    out = subprocess.run([str(vv_bin()), *map(str, args), "--backend", "cpu"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def close(a, b, what, tol=1e-6):
    if a is None or b is None:
        assert a is None and b is None, f"{what}: {a} vs {b}"
        return
    assert math.isclose(a, b, rel_tol=tol, abs_tol=tol), f"{what}: {a} vs {b}"


def camera_json(tmp_path, cam):
    d = cam.to_dict()
    del d["width"], d["height"]
    p = tmp_path / "camera.json"
    p.write_text(json.dumps(d))
    return p


def rgb_png(tmp_path, rel, name):
    """A real frame decoded by cv2, stored as PNG so the CLI reads the very same pixels."""
    bgr = cv2.imread(str(data_dir() / rel), cv2.IMREAD_COLOR)
    p = tmp_path / name
    cv2.imwrite(str(p), bgr)
    return p, np.ascontiguousarray(bgr[:, :, ::-1]), cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


@pytest.fixture(scope="module")
def rig():
    frames = vv.pisala.render_rig("nominal", "white", 0)
    cam, width_mm, polarity = vv.pisala.rig_setup("nominal", "white", 0)
    return frames, cam, width_mm, polarity


def test_pisala_rig_tables_and_backends(rig):
    frames, cam, width_mm, polarity = rig
    assert len(frames) == 165 and frames[0]["image"].dtype == np.uint8
    det = vv.pisala.LineDetector(CPU, cam, line_width_mm=width_mm, polarity=polarity)
    found = det.detect_batch([f["image"] for f in frames])
    rows = []
    for f, d in zip(frames, found):
        c = d["centre"]
        rows.append((f["rx_mm"], f["psi_deg"], f["rho_mm"], f["phi_deg"], c and c["rho_mm"], c and c["phi_deg"]))
    t = vv.pisala.tables(rows)
    assert t["large"]["n_images"] == 165 and t["small"]["n_images"] == 9 and t["medium"]["n_images"] == 63
    # `vv pisala eval` on this rig (nominal suite, white board, seed 0): every image a TP.
    assert t["large"]["tp"] >= 99.0, t["large"]
    assert t["large"]["median_rho_mm"] < 5.0 and t["large"]["median_phi_deg"] < 1.0
    # One frame at a time equals the batch, and every GPU backend equals the CPU reference.
    assert det.detect(frames[7]["image"]) == found[7]
    for ctx in ALL[1:]:
        g = vv.pisala.LineDetector(ctx, cam, line_width_mm=width_mm, polarity=polarity)
        assert g.detect_batch([f["image"] for f in frames[:12]]) == found[:12], ctx.backend


def test_pisala_equals_cli(tmp_path, rig):
    frames, cam, width_mm, polarity = rig
    cj = camera_json(tmp_path, cam)
    det = vv.pisala.LineDetector(CPU, cam, line_width_mm=width_mm, polarity=polarity)
    for f in frames[::41]:
        p = tmp_path / f"rig_{f['index']}.png"
        cv2.imwrite(str(p), f["image"])
        want = run_vv("pisala", "detect", p, "--camera", cj, "--line-width-mm", width_mm, "--polarity", polarity, "--json")
        got = det.detect(f["image"])
        assert got["status"] == want["status"]
        for side in ("centre", "left", "right"):
            if want[side] is None:
                assert got[side] is None
                continue
            for k in ("x1", "y1", "x2", "y2", "rho_mm", "phi_deg"):
                close(got[side][k], want[side][k], f"{side} {k}")


def test_signs_equal_cli_and_backends(tmp_path):
    p, rgb, _ = rgb_png(tmp_path, "traffic_sign_gtsdb/00300.jpg", "sign.png")
    want = run_vv("signs", "detect", p, "--json")["signs"]
    det = vv.signs.SignDetector()
    got = det.detect(CPU, rgb)
    assert [tuple(d["bbox"]) for d in got] == [tuple(w["box"]) for w in want]
    for d, w in zip(got, want):
        close(d["score"], w["score"], "score")
        assert d["shape"] == w["shape"].lower()
    assert vv.signs.detect(CPU, rgb) == got
    for ctx in ALL[1:]:
        assert det.detect(ctx, rgb) == got, ctx.backend


KITTI = dict(fx=721.5377, cx=609.5593, cy=172.854, height_m=1.65, pitch_deg=0.0)


def test_vehicles_equal_cli_and_backends(tmp_path):
    p, rgb, gray = rgb_png(tmp_path, "vehicle_kitti_tiny/image_2/000000.png", "kitti.png")
    h, w = gray.shape
    cam = vv.Camera(w, h, KITTI["fx"], KITTI["height_m"], KITTI["pitch_deg"], cx=KITTI["cx"], cy=KITTI["cy"])
    want = run_vv("vehicles", "detect", p, "--camera", camera_json(tmp_path, cam), "--json")
    got = vv.vehicles.detect(CPU, gray, cam)
    assert [tuple(d["bbox"]) for d in got] == [tuple(x["box"]) for x in want]
    for d, x in zip(got, want):
        close(d["energy"], x["energy"], "energy")
        assert d["in_ego_lane"] == x["ego_lane"]
    assert vv.vehicles.detect(CPU, rgb, cam) == got  # RGB is converted as COLOR_RGB2GRAY
    for ctx in ALL[1:]:
        assert vv.vehicles.detect(ctx, gray, cam) == got, ctx.backend


def test_pedestrians_equal_cli_and_backends(tmp_path):
    p, rgb, gray = rgb_png(tmp_path, "pedestrian_pennfudan/PNGImages/FudanPed00001.png", "ped.png")
    h, w = gray.shape
    # The PennFudan evaluation's nominal camera: 1.6 m up, level, horizon at 20% of the height.
    cam = vv.Camera(w, h, float(h), 1.6, 0.0, cy=0.2 * h)
    want = run_vv("pedestrians", p, "--camera", camera_json(tmp_path, cam), "--json")["pedestrians"]
    # The CLI reads the colours: the monocular appearance stage sees them.
    got = vv.pedestrians.detect(CPU, rgb, cam)
    assert [tuple(d["bbox"]) for d in got] == [tuple(x["bbox"]) for x in want]
    for d, x in zip(got, want):
        assert d["contour"].dtype == np.int32 and d["contour"].tolist() == x["contour"]
        close(d["distance_m"], x["distance_m"], "distance")
    for ctx in ALL[1:]:
        g = vv.pedestrians.detect(ctx, rgb, cam)
        assert [d["bbox"] for d in g] == [d["bbox"] for d in got], ctx.backend
        assert all((a["contour"] == b["contour"]).all() for a, b in zip(g, got))


def test_pedestrians_stereo_backends():
    d = data_dir() / "stereo_middlebury" / "tsukuba"
    left = cv2.imread(str(d / "im3.png"), cv2.IMREAD_GRAYSCALE)
    right = cv2.imread(str(d / "im4.png"), cv2.IMREAD_GRAYSCALE)
    h, w = left.shape
    cam = vv.Camera(w, h, 400.0, 1.2, 0.0)
    got = vv.pedestrians.detect(CPU, left, cam, right, baseline_m=0.1)
    for ctx in ALL[1:]:
        g = vv.pedestrians.detect(ctx, left, cam, right, baseline_m=0.1)
        assert [x["bbox"] for x in g] == [x["bbox"] for x in got], ctx.backend


def test_lanes_equal_cli_and_backends(tmp_path):
    p, rgb, gray = rgb_png(tmp_path, "lane_udacity_p1/solidWhiteRight.jpg", "lane.png")
    h, w = gray.shape
    cam = vv.Camera(w, h, 1000.0, 1.4, 3.0, cy=0.6 * h)
    want = run_vv("lanes", "detect", p, "--camera", camera_json(tmp_path, cam), "--json")
    got = vv.lanes.LaneDetector(CPU, cam).detect(gray)
    assert len(got["lines"]) >= 2, got
    assert [l["votes"] for l in got["lines"]] == [l["votes"] for l in want["lines"]]
    assert [l["kind"] for l in got["lines"]] == [l["type"] for l in want["lines"]]
    for l, x in zip(got["lines"], want["lines"]):
        for a, b in zip(l["near_m"], x["ground_near_m"]):
            close(a, b, "near")
    for ctx in ALL[1:]:
        assert vv.lanes.LaneDetector(ctx, cam).detect(gray) == got, ctx.backend
