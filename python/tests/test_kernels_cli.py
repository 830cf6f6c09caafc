"""The kernels that are not byte for byte OpenCV's (Hough, segments, corners, optical flow)
equal the Rust crate's own results, as `vv ... --json` prints them, on real frames."""
import json

import cv2
import numpy as np

import vehicle_vision as vv
from conftest import CPU, data_dir
from test_pipelines import run_vv


def grey_png(tmp_path, rel, name, crop=None):
    g = cv2.imread(str(data_dir() / rel), cv2.IMREAD_GRAYSCALE)
    if crop:
        g = np.ascontiguousarray(g[: crop[0], : crop[1]])
    p = tmp_path / name
    cv2.imwrite(str(p), g)
    return p, g


def test_hough_lines_and_segments_equal_cli(tmp_path):
    _, g = grey_png(tmp_path, "lane_udacity_p1/solidWhiteCurve.jpg", "road.png")
    edges = cv2.Canny(g, 50, 150)
    p = tmp_path / "edges.png"
    cv2.imwrite(str(p), edges)
    want = run_vv("hough", p, "--edges", "--threshold", 80, "--max-lines", 20, "--json")
    got = vv.hough_lines(CPU, edges, 1, np.pi / 180, 80, max_lines=20).reshape(-1, 3)
    assert len(want) == len(got) > 5
    for (rho, theta, votes), w in zip(got, want):
        assert (abs(rho - w["rho"]) <= 1e-4, abs(theta - w["theta"]) <= 1e-6, votes) == (True, True, w["votes"])
    want = run_vv("segments", p, "--edges", "--threshold", 50, "--max-lines", 50, "--min-line-length", 30,
                  "--max-line-gap", 5, "--json")
    got = vv.hough_segments(CPU, edges, 1, np.pi / 180, 50, 30, 5, max_lines=50).reshape(-1, 4)
    assert got.tolist() == [[w["x1"], w["y1"], w["x2"], w["y2"]] for w in want] and len(got) > 5


def test_corners_and_flow_equal_cli(tmp_path):
    d = "stereo_calib_chessboard"
    pa, a = grey_png(tmp_path, f"{d}/left01.jpg", "a.png")
    pb, b = grey_png(tmp_path, f"{d}/left02.jpg", "b.png")
    want = run_vv("corners", pa, "--json")
    got = vv.good_features_to_track(CPU, a, 500, 0.01, 10).reshape(-1, 2)
    assert got.tolist() == [[w["x"], w["y"]] for w in want] and len(got) > 50
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps([{"x": float(x), "y": float(y)} for x, y in got]))
    want = run_vv("flow", pa, pb, "--points", pts, "--json")
    nxt, st, err = vv.calc_optical_flow_pyr_lk(CPU, a, b, got)
    assert [bool(s) for s in st[:, 0]] == [w["status"] for w in want]
    for q, e, w in zip(nxt[:, 0], err[:, 0], want):
        assert (q[0], q[1]) == (np.float32(w["x2"]), np.float32(w["y2"])) and e == np.float32(w["error"])
