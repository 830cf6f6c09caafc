"""Bad input raises a Python exception naming the argument, never crashes; inputs are never
modified; non-contiguous arrays are accepted (copied) and give the contiguous result."""
import math

import numpy as np
import pytest

import vehicle_vision as vv
from conftest import CPU

G = (np.arange(48 * 64).reshape(48, 64) * 37 % 251).astype(np.uint8)
RGB = np.stack([G, G[::-1], 255 - G], axis=2)
PTS = np.array([[[10.0, 10.0]], [[30.0, 20.0]]], np.float32)
MX = np.tile(np.arange(64, dtype=np.float32), (48, 1))
MY = np.tile(np.arange(48, dtype=np.float32)[:, None], (1, 64))

# Each kernel called with good arguments; `img` marks the array argument under test.
CALLS = {
    "erode": lambda img: vv.erode(CPU, img, "rect", (3, 3)),
    "dilate": lambda img: vv.dilate(CPU, img, "cross", (5, 3), 2),
    "morphology_ex": lambda img: vv.morphology_ex(CPU, img, "tophat", "rect", (7, 7)),
    "gaussian_blur": lambda img: vv.gaussian_blur(CPU, img, 5),
    "sobel": lambda img: vv.sobel(CPU, img, 1, 0),
    "pyr_down": lambda img: vv.pyr_down(CPU, img),
    "canny": lambda img: vv.canny(CPU, img, 50, 150),
    "remap": lambda img: vv.remap(CPU, img, MX, MY),
    "hough_lines": lambda img: vv.hough_lines(CPU, img, 1, np.pi / 180, 10),
    "hough_segments": lambda img: vv.hough_segments(CPU, img, 1, np.pi / 180, 10, 5, 2),
    "stereo_bm": lambda img: vv.stereo_bm(CPU, img, img, num_disparities=16, block_size=5),
    "match_template": lambda img: vv.match_template(CPU, img, G[5:15, 5:20], 5),
    "distance_transform": lambda img: vv.distance_transform(CPU, img),
    "good_features_to_track": lambda img: vv.good_features_to_track(CPU, img, 50, 0.01, 5),
    "calc_optical_flow_pyr_lk": lambda img: vv.calc_optical_flow_pyr_lk(CPU, img, img, PTS),
    "in_range": lambda img: vv.in_range(CPU, img, 10, 200),
}
RGB_CALLS = {
    "cvt_color": lambda img: vv.cvt_color(CPU, img, "RGB2HSV"),
    "in_range_rgb": lambda img: vv.in_range(CPU, img, (0, 0, 0), (128, 255, 255)),
    "signs": lambda img: vv.signs.detect(CPU, img),
}


def as_tuple(r):
    return r if isinstance(r, tuple) else (r,)


def equal(a, b):
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("name", sorted(CALLS))
def test_grey_argument_checks(name):
    call = CALLS[name]
    for bad, exc in [
        (G.astype(np.int16), TypeError),
        (G.astype(np.float32), TypeError),
        (G.tolist(), TypeError),
        ("not an image", TypeError),
        (None, TypeError),
        *([] if name == "in_range" else [(RGB, ValueError)]),  # in_range takes both
        (G[None], ValueError),
        (G[0], ValueError),
        (np.zeros((0, 64), np.uint8), ValueError),
        (np.zeros((48, 0), np.uint8), ValueError),
    ]:
        with pytest.raises(exc) as e:
            call(bad)
        assert "`" in str(e.value) or isinstance(e.value, TypeError), str(e.value)


@pytest.mark.parametrize("name", sorted(CALLS))
def test_grey_inputs_untouched_and_strides_accepted(name):
    call = CALLS[name]
    want = as_tuple(call(G.copy()))
    # A transposed-then-transposed view, a Fortran-ordered copy and a strided crop of a larger
    # array: the same pixels in other memory layouts.
    big = np.zeros((96, 128), np.uint8)
    big[::2, ::2] = G
    for view in (np.asfortranarray(G), big[::2, ::2], G.T.copy().T):
        before = view.copy()
        got = as_tuple(call(view))
        assert np.array_equal(view, before), "input modified"
        assert all(equal(a, b) for a, b in zip(got, want)), name
    # Read-only arrays are fine.
    ro = G.copy()
    ro.flags.writeable = False
    assert all(equal(a, b) for a, b in zip(as_tuple(call(ro)), want))


@pytest.mark.parametrize("name", sorted(RGB_CALLS))
def test_rgb_argument_checks(name):
    call = RGB_CALLS[name]
    want = call(RGB.copy())
    before = RGB.copy()
    assert equal(call(RGB[:, ::-1][:, ::-1]), want) and np.array_equal(RGB, before)
    for bad, exc in [
        (RGB.astype(np.uint16), TypeError),
        (RGB[:, :, :2], ValueError),
        (np.zeros((4, 4, 4), np.uint8), ValueError),
        (np.zeros((0, 4, 3), np.uint8), ValueError),
    ]:
        with pytest.raises(exc):
            call(bad)


NAN, INF = math.nan, math.inf


@pytest.mark.parametrize(
    "call",
    [
        lambda: vv.gaussian_blur(CPU, G, 5, NAN),
        lambda: vv.gaussian_blur(CPU, G, 4),
        lambda: vv.gaussian_blur(CPU, G, (5, 3)),
        lambda: vv.gaussian_blur(CPU, G, -5),
        lambda: vv.canny(CPU, G, NAN, 150),
        lambda: vv.canny(CPU, G, 50, INF),
        lambda: vv.canny(CPU, G, 150, 50 - 200),
        lambda: vv.erode(CPU, G, "hexagon"),
        lambda: vv.erode(CPU, G, "rect", (0, 3)),
        lambda: vv.erode(CPU, G, "rect", (1 << 40, 3)),
        lambda: vv.erode(CPU, G, "rect", (3, 3), -1),
        lambda: vv.morphology_ex(CPU, G, "melt"),
        lambda: vv.morphology_ex(CPU, G, 9),
        lambda: vv.sobel(CPU, G, 3, 0),
        lambda: vv.sobel(CPU, G, 1, 0, 5),
        lambda: vv.sobel(CPU, G, 1, 0, 3, "wrap"),
        lambda: vv.cvt_color(CPU, RGB, 99),
        lambda: vv.cvt_color(CPU, RGB, "RGB2LAB"),
        lambda: vv.in_range(CPU, G, -1, 200),
        lambda: vv.in_range(CPU, RGB, (0, 0), (255, 255, 255)),
        lambda: vv.remap(CPU, G, MX, MY[:10]),
        lambda: vv.remap(CPU, G, MX.astype(np.float64), MY),
        lambda: vv.remap(CPU, G, MX, MY, "cubic"),
        lambda: vv.remap(CPU, G, MX, MY, 1, 4),
        lambda: vv.remap(CPU, G, MX, MY, 1, 0, 300),
        lambda: vv.hough_lines(CPU, G, NAN, np.pi / 180, 10),
        lambda: vv.hough_lines(CPU, G, 1, 0.0, 10),
        lambda: vv.hough_lines(CPU, G, 1, np.pi / 180, -3),
        lambda: vv.stereo_bm(CPU, G, G, num_disparities=15),
        lambda: vv.stereo_bm(CPU, G, G, block_size=4),
        lambda: vv.stereo_bm(CPU, G, G[:40]),
        lambda: vv.stereo_bm(CPU, G, G, prefilter="none"),
        lambda: vv.match_template(CPU, G, G, 7),
        lambda: vv.match_template(CPU, G[:5, :5], G, 0),
        lambda: vv.match_template(CPU, G, G[:5, :5], "tm_best"),
        lambda: vv.good_features_to_track(CPU, G, 10, NAN, 5),
        lambda: vv.good_features_to_track(CPU, G, 10, 1.5, 5),
        lambda: vv.good_features_to_track(CPU, G, 10, 0.01, 5, use_harris_detector=True, k=NAN),
        lambda: vv.calc_optical_flow_pyr_lk(CPU, G, G, PTS, (21, 15)),
        lambda: vv.calc_optical_flow_pyr_lk(CPU, G, G, PTS, criteria=(3, 0, 0.01, 9)),
        lambda: vv.calc_optical_flow_pyr_lk(CPU, G, G, PTS, criteria=(0, 0.01)),
        lambda: vv.calc_optical_flow_pyr_lk(CPU, G, G, PTS, min_eig_threshold=NAN),
        lambda: vv.calc_optical_flow_pyr_lk(CPU, G, G, np.zeros((3, 3), np.float32)),
        lambda: vv.calc_optical_flow_pyr_lk(CPU, G, G[:40], PTS),
        lambda: vv.Context("opencl"),
        lambda: vv.Context("cpu", 0),
        lambda: vv.Camera(64, 48, NAN, 1.5, 5.0),
        lambda: vv.Camera(64, 48, 100.0, -1.0, 5.0),
        lambda: vv.Camera(0, 48, 100.0, 1.5, 5.0),
        lambda: vv.pisala.LineDetector(CPU, vv.Camera(64, 48, 60.0, 0.3, 45.0), line_width_mm=NAN),
        lambda: vv.pisala.LineDetector(CPU, vv.Camera(64, 48, 60.0, 0.3, 45.0), polarity="grey"),
        lambda: vv.pisala.LineDetector(CPU, vv.Camera(64, 48, 60.0, 0.3, 45.0)).detect(G[:40]),
        lambda: vv.vehicles.detect(CPU, G, vv.Camera(80, 48, 60.0, 1.2, 0.0)),
        lambda: vv.pedestrians.detect(CPU, G, vv.Camera(64, 48, 60.0, 1.2, 0.0), G[:40]),
        lambda: vv.pedestrians.detect(CPU, G, vv.Camera(64, 48, 60.0, 1.2, 0.0), min_score=NAN),
        lambda: vv.lanes.LaneDetector(CPU, vv.Camera(64, 48, 60.0, 1.2, 3.0)).detect(G, NAN),
        lambda: vv.lanes.LaneDetector(CPU, vv.Camera(64, 48, 60.0, 1.2, 3.0)).detect(G, -1.0),
        lambda: vv.lanes.LaneDetector(CPU, vv.Camera(64, 48, 60.0, 1.2, 3.0)).detect(G[:40]),
        lambda: vv.pisala.render_rig("sunny"),
        lambda: vv.pisala.render_rig("nominal", "pink"),
        lambda: vv.signs.SignDatabase("/nonexistent/folder"),
    ],
)
def test_bad_parameters_raise(call):
    with pytest.raises((ValueError, TypeError, OverflowError, OSError)):
        call()


def test_nan_maps_read_the_border():
    # As cv2.convertMaps + cv2.remap: a NaN position is far outside, so the border value.
    import cv2

    mx = MX.copy()
    mx[10:20, 5:30] = NAN
    m16, frac = cv2.convertMaps(mx, MY, cv2.CV_16SC2)
    want = cv2.remap(G, m16, frac, cv2.INTER_LINEAR, borderValue=99)
    got = vv.remap(CPU, G, mx, MY, "linear", "constant", 99)
    assert np.array_equal(got, want) and (got[10:20, 5:30] == 99).all()


def test_empty_results_have_shapes():
    flat = np.zeros((48, 64), np.uint8)
    assert vv.hough_lines(CPU, flat, 1, np.pi / 180, 10).shape == (0, 1, 3)
    assert vv.hough_segments(CPU, flat, 1, np.pi / 180, 10).shape == (0, 1, 4)
    assert vv.good_features_to_track(CPU, flat, 10, 0.01, 5).shape == (0, 1, 2)
    with pytest.raises(ValueError):  # no points: empty, as every empty array
        vv.calc_optical_flow_pyr_lk(CPU, G, G, np.zeros((0, 2), np.float32))
    assert vv.distance_transform(CPU, np.full((4, 5), 9, np.uint8)).max() == np.inf
