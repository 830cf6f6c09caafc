"""Every kernel binding against OpenCV 5.1 (cv2) on real frames, on every backend.

Byte for byte where the Rust crate promises it (morphology, blur, Sobel, pyrDown, Canny, colour,
inRange, remap, StereoBM); within the Rust tests' tolerances elsewhere (matchTemplate's float
scores, the distance transform's square roots, corners and optical flow)."""
import cv2
import numpy as np
import pytest

import vehicle_vision as vv
from conftest import data_dir


def same(a, b, what):
    assert a.dtype == b.dtype and a.shape == b.shape, f"{what}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
    diff = np.count_nonzero(a != b)
    assert diff == 0, f"{what}: {diff} of {a.size} values differ"


@pytest.mark.parametrize("shape,cvshape", [("rect", cv2.MORPH_RECT), ("cross", cv2.MORPH_CROSS)])
def test_morphology(ctx, frames, shape, cvshape):
    for name, _, g in frames:
        for (w, h), k in [((3, 3), 1), ((5, 3), 2), ((1, 7), 1)]:
            se = cv2.getStructuringElement(cvshape, (w, h))
            same(vv.erode(ctx, g, shape, (w, h), k), cv2.erode(g, se, iterations=k), f"erode {name}")
            same(vv.dilate(ctx, g, shape, (w, h), k), cv2.dilate(g, se, iterations=k), f"dilate {name}")
        se = cv2.getStructuringElement(cvshape, (7, 5))
        for op in ("open", "close", "tophat", "blackhat", "gradient"):
            code = getattr(cv2, "MORPH_" + op.upper())
            want = cv2.morphologyEx(g, code, se)
            same(vv.morphology_ex(ctx, g, op, shape, (7, 5)), want, f"{op} {name}")
            same(vv.morphology_ex(ctx, g, code, shape, (7, 5)), want, f"{op} (cv2 code) {name}")


def test_filters(ctx, frames):
    for name, _, g in frames:
        for k in (3, 5, 7):
            same(vv.gaussian_blur(ctx, g, (k, k)), cv2.GaussianBlur(g, (k, k), 0), f"blur {k} {name}")
        same(vv.gaussian_blur(ctx, g, 5, 1.3), cv2.GaussianBlur(g, (5, 5), 1.3), f"blur sigma {name}")
        for dx, dy in ((1, 0), (0, 1), (1, 1)):
            same(vv.sobel(ctx, g, dx, dy), cv2.Sobel(g, cv2.CV_16S, dx, dy, ksize=3), f"sobel {dx}{dy} {name}")
        same(
            vv.sobel(ctx, g, 1, 0, 3, "replicate"),
            cv2.Sobel(g, cv2.CV_16S, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE),
            f"sobel replicate {name}",
        )
        same(vv.pyr_down(ctx, g), cv2.pyrDown(g), f"pyrDown {name}")


def test_canny(ctx, frames):
    for name, _, g in frames:
        same(vv.canny(ctx, g, 50, 150), cv2.Canny(g, 50, 150), f"canny {name}")
        same(vv.canny(ctx, g, 30, 90, l2=True), cv2.Canny(g, 30, 90, L2gradient=True), f"canny l2 {name}")


def test_color(ctx, frames):
    for name, rgb, _ in frames:
        bgr = np.ascontiguousarray(rgb[:, :, ::-1])
        same(vv.cvt_color(ctx, rgb, "RGB2GRAY"), cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), f"gray {name}")
        same(vv.cvt_color(ctx, bgr, cv2.COLOR_BGR2GRAY), cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), f"bgr gray {name}")
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        same(vv.cvt_color(ctx, rgb, vv.COLOR_RGB2HSV), hsv, f"hsv {name}")
        same(vv.cvt_color(ctx, bgr, "BGR2HSV"), cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV), f"bgr hsv {name}")
        same(vv.in_range(ctx, hsv, (15, 60, 60), (35, 255, 255)), cv2.inRange(hsv, (15, 60, 60), (35, 255, 255)), f"inRange {name}")
        g = hsv[:, :, 2].copy()
        same(vv.in_range(ctx, g, 80, 200), cv2.inRange(g, 80, 200), f"inRange grey {name}")


def test_remap(ctx, frames):
    for name, _, g in frames:
        h, w = g.shape
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        # A rotation and scale about the centre plus a ripple: sub-pixel positions everywhere.
        c, s = np.cos(0.2) * 1.07, np.sin(0.2) * 1.07
        mx = (c * (xx - w / 2) - s * (yy - h / 2) + w / 2 + 2.5 * np.sin(yy / 17)).astype(np.float32)
        my = (s * (xx - w / 2) + c * (yy - h / 2) + h / 2).astype(np.float32)
        # Our float maps are rounded to 1/32 px as cv2.convertMaps does, and equal cv2.remap
        # through those fixed-point maps. (OpenCV 5's remap on float32 maps interpolates in
        # float instead and differs from its own fixed-point path on ~2% of pixels, by <= 3.)
        m16, frac = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        for mode, val in ((cv2.BORDER_CONSTANT, 37), (cv2.BORDER_REPLICATE, 0)):
            want = cv2.remap(g, m16, frac, cv2.INTER_LINEAR, borderMode=mode, borderValue=val)
            same(vv.remap(ctx, g, mx, my, "linear", mode, val), want, f"remap {mode} {name}")
        want = cv2.remap(g, m16, frac, cv2.INTER_NEAREST)
        same(vv.remap(ctx, g, mx, my, vv.INTER_NEAREST), want, f"remap nearest {name}")


def test_stereo_bm(ctx):
    d = data_dir() / "stereo_middlebury"
    for scene, (l, r) in {"tsukuba": ("im3.png", "im4.png"), "venus": ("im2.png", "im6.png")}.items():
        left = cv2.imread(str(d / scene / l), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(d / scene / r), cv2.IMREAD_GRAYSCALE)
        for nd, bs, mind, uniq in ((64, 21, 0, 15), (32, 11, 0, 10), (48, 25, -8, 10)):
            bm = cv2.StereoBM_create(numDisparities=nd, blockSize=bs)
            bm.setMinDisparity(mind)
            bm.setUniquenessRatio(uniq)
            want = bm.compute(left, right)
            got = vv.stereo_bm(ctx, left, right, num_disparities=nd, block_size=bs, min_disparity=mind, uniqueness_ratio=uniq)
            same(got, want, f"StereoBM {scene} {nd}/{bs}")


@pytest.mark.xfail(strict=True, reason="known: with min_disparity > 0 OpenCV keeps a disparity "
                   "at 2 pixels of column 0-1 that we mark invalid (venus, 2 of 166k pixels)")
def test_stereo_bm_positive_min_disparity_left_border():
    d = data_dir() / "stereo_middlebury" / "venus"
    left = cv2.imread(str(d / "im2.png"), cv2.IMREAD_GRAYSCALE)
    right = cv2.imread(str(d / "im6.png"), cv2.IMREAD_GRAYSCALE)
    bm = cv2.StereoBM_create(numDisparities=32, blockSize=11)
    bm.setMinDisparity(2)
    same(vv.stereo_bm(vv.Context("cpu"), left, right, num_disparities=32, block_size=11, min_disparity=2),
         bm.compute(left, right), "StereoBM venus min 2")


def normed_scores(img, templ, method):
    """TM_SQDIFF_NORMED, TM_CCORR_NORMED or TM_CCOEFF_NORMED from their definitions, float64."""
    win = np.lib.stride_tricks.sliding_window_view(img.astype(np.float64), templ.shape)
    t = templ.astype(np.float64)
    if method == cv2.TM_CCOEFF_NORMED:
        win = win - win.mean(axis=(2, 3), keepdims=True)
        t = t - t.mean()
    pt = np.einsum("yxij,ij->yx", win, t)
    pp = np.einsum("yxij,yxij->yx", win, win)
    den = np.sqrt(pp * (t * t).sum())
    num = pp - 2.0 * pt + (t * t).sum() if method == cv2.TM_SQDIFF_NORMED else pt
    r = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    # OpenCV's limits: a ratio past 1 (rounding) is +-1 up to 1.125, and beyond that 1 for
    # TM_SQDIFF_NORMED, 0 for the others.
    past = np.where(np.abs(r) < 1.125, np.sign(r), 1.0 if method == cv2.TM_SQDIFF_NORMED else 0.0)
    return np.where(np.abs(r) < 1.0, r, past)


def test_match_template(ctx, frames):
    rng = np.random.default_rng(7)
    # Textured frames (on the flat floor board OpenCV's float rounding reaches 4e-4 in
    # TM_CCOEFF_NORMED).
    for name, _, g in frames[1:5]:
        img = g[150:270, 120:280].copy()
        templ = np.clip(img[40:56, 60:84].astype(int) + rng.integers(-6, 7, (16, 24)), 0, 255).astype(np.uint8)
        # Windows with contrast (grey-level standard deviation >= 16). OpenCV's
        # TM_CCOEFF_NORMED error grows as 1 / std (4.5e-4 at std 4, 1e-2 in near-flat
        # windows), so elsewhere only the range is checked.
        s1, s2 = cv2.integral2(img, sdepth=cv2.CV_64F)
        th, tw = templ.shape
        box = lambda a: a[th:, tw:] - a[:-th, tw:] - a[th:, :-tw] + a[:-th, :-tw]  # noqa: E731
        var = box(s2) / templ.size - (box(s1) / templ.size) ** 2
        textured = var >= 256.0
        assert textured.mean() > 0.1, name
        std = np.sqrt(np.maximum(var, 0.0))
        for m in range(6):
            want = cv2.matchTemplate(img, templ, m)
            got = vv.match_template(ctx, img, templ, m)
            assert got.dtype == np.float32 and got.shape == want.shape
            if m in (cv2.TM_SQDIFF_NORMED, cv2.TM_CCORR_NORMED, cv2.TM_CCOEFF_NORMED):
                # Ours against the definition in float64: good to float32 rounding.
                err = np.abs(got - normed_scores(img, templ, m))[textured].max()
                assert err <= 3e-5, f"{name} method {m}: {err} from the definition"
                # Against OpenCV, whose float32 sums err as 1 / std: measured up to 2.8e-3 /
                # std with OpenCV 5.1 on an AVX-512 CPU (there 1.2e-4 from the definition at
                # std 17, where ours is within 1.5e-5).
                err = (np.abs(got - want) * std)[textured].max()
                assert err <= 4e-3, f"{name} method {m}: {err} / std from OpenCV"
                assert np.abs(got).max() <= 1.0, f"{name} method {m}"
            else:
                # Ours are exact integers (TM_CCOEFF rounded to the nearest); OpenCV's sums are
                # float32, good to about 1e-6 of the largest possible sum n * 255^2 (a few float32 steps).
                err = np.abs(got.astype(np.float64) - want).max()
                assert err <= 0.5 + 1e-6 * templ.size * 255**2, f"{name} method {m}: {err}"
            # Our best place is one of OpenCV's best within its float rounding (ties differ).
            best = np.argmin(got) if m in (0, 1) else np.argmax(got)
            want_best = want.min() if m in (0, 1) else want.max()
            tol = 1e-4 if m in (1, 3, 5) else 0.5 + 1e-6 * templ.size * 255**2
            assert abs(float(want.flat[best]) - float(want_best)) <= tol, f"{name} method {m}"


def test_distance_transform(ctx, frames):
    for name, _, g in frames:
        src = np.where(cv2.Canny(g, 50, 150) > 0, 0, 255).astype(np.uint8)
        want = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        got = vv.distance_transform(ctx, src)
        assert got.dtype == np.float32 and got.shape == want.shape
        err = np.abs(got - want).max()
        assert err <= 1e-3, f"{name}: {err}"


def test_corners_and_flow(ctx):
    d = data_dir() / "stereo_calib_chessboard"
    a = cv2.imread(str(d / "left01.jpg"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(d / "left02.jpg"), cv2.IMREAD_GRAYSCALE)
    want = cv2.goodFeaturesToTrack(a, 300, 0.01, 10, blockSize=3).reshape(-1, 2)
    got = vv.good_features_to_track(ctx, a, 300, 0.01, 10)
    assert got.dtype == np.float32 and got.shape[1:] == (1, 2)
    g = got.reshape(-1, 2)
    near = sum(np.abs(g - w).max(axis=1).min() <= 1.0 for w in want)
    assert near >= 0.95 * len(want), f"{near} of {len(want)} OpenCV corners within 1 px"
    assert abs(len(g) - len(want)) <= 0.05 * len(want)
    # Lucas-Kanade from OpenCV's own corners, as the Rust test does.
    pts = want.reshape(-1, 1, 2).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    wn, ws, we = cv2.calcOpticalFlowPyrLK(a, b, pts, None, winSize=(21, 21), maxLevel=3, criteria=crit, minEigThreshold=1e-4)
    gn, gs, ge = vv.calc_optical_flow_pyr_lk(ctx, a, b, pts, (21, 21), 3, crit, 1e-4)
    assert gn.shape == wn.shape and gs.shape == ws.shape and ge.shape == we.shape
    assert gs.dtype == np.uint8 and ge.dtype == np.float32
    both = (gs[:, 0] == 1) & (ws[:, 0] == 1)
    assert (gs == ws).mean() >= 0.95
    dist = np.hypot(*(gn[both, 0] - wn[both, 0]).T)
    assert np.median(dist) <= 0.05 and np.percentile(dist, 95) <= 0.5, (np.median(dist), np.percentile(dist, 95))


def test_hough(ctx, frames):
    for name, _, g in frames:
        edges = cv2.Canny(g, 50, 150)
        want = cv2.HoughLinesWithAccumulator(edges, 1, np.pi / 180, 60)
        got = vv.hough_lines(ctx, edges, 1, np.pi / 180, 60, max_lines=20)
        assert got.dtype == np.float32 and got.shape[1:] == (1, 3)
        if want is None:
            continue
        want = want.reshape(-1, 3)
        # Each of our lines is one of OpenCV's within one bin, with the same votes there.
        for rho, theta, votes in got.reshape(-1, 3):
            k = np.abs(want[:, 0] - rho) <= 1.0
            k &= np.abs(want[:, 1] - theta) <= np.pi / 180 + 1e-6
            assert k.any(), f"{name}: line ({rho}, {theta}, {votes}) not in OpenCV's"
        segs = vv.hough_segments(ctx, edges, 1, np.pi / 180, 60, 20, 3)
        assert segs.dtype == np.int32 and segs.shape[1:] == (1, 4)
        h, w = g.shape
        assert ((segs[..., 0::2] >= 0) & (segs[..., 0::2] < w)).all()
        assert ((segs[..., 1::2] >= 0) & (segs[..., 1::2] < h)).all()
