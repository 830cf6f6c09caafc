"""Shared fixtures: the contexts every binding runs on, and real images from the data folder.

Environment (as the Rust tests): VV_DATA_DIR (default ../shared/data beside the repository),
VV_REQUIRE_DATA=1 fails instead of skipping without it; VV_REQUIRE_GPU=1 / VV_REQUIRE_GL=1 fail
when no Vulkan / GL adapter opens; VV_BIN names the `vv` binary (default target/release/vv).
"""
import os
from pathlib import Path

import numpy as np
import pytest

import vehicle_vision as vv

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("VV_DATA_DIR", REPO.parent / "shared" / "data"))


def _require(var):
    return os.environ.get(var, "0") == "1"


def _context(backend):
    try:
        return vv.Context(backend)
    except RuntimeError as e:
        need = {"vulkan": "VV_REQUIRE_GPU", "gl": "VV_REQUIRE_GL"}[backend]
        if _require(need):
            raise AssertionError(f"{need}=1 but no {backend} adapter: {e}")
        return None


CPU = vv.Context("cpu")
GPUS = [c for c in (_context("vulkan"), _context("gl")) if c is not None]
ALL = [CPU] + GPUS


@pytest.fixture(params=ALL, ids=lambda c: c.backend)
def ctx(request):
    """Every context: the CPU reference, then each GPU backend that opens."""
    return request.param


def data_dir():
    if not DATA.is_dir():
        if _require("VV_REQUIRE_DATA"):
            raise AssertionError(f"VV_REQUIRE_DATA=1 but {DATA} is missing")
        pytest.skip(f"no data folder at {DATA}")
    return DATA


# Real frames of six sets, cropped to at most 400 x 300 so the GPU runs stay short.
FRAMES = [
    "floor_line_pi_car/9.jpg",
    "lane_udacity_p1/solidWhiteCurve.jpg",
    "traffic_sign_gtsdb/00300.jpg",
    "vehicle_kitti_tiny/image_2/000000.png",
    "pedestrian_pennfudan/PNGImages/FudanPed00001.png",
    "stereo_middlebury/tsukuba/im3.png",
]


def load_rgb(rel, crop=(300, 400)):
    import cv2

    bgr = cv2.imread(str(data_dir() / rel), cv2.IMREAD_COLOR)
    assert bgr is not None, rel
    h, w = crop
    return np.ascontiguousarray(bgr[:h, :w, ::-1])


@pytest.fixture(scope="session")
def frames():
    """(name, rgb uint8 H x W x 3, grey uint8 H x W) of every frame in FRAMES."""
    import cv2

    out = []
    for rel in FRAMES:
        rgb = load_rgb(rel)
        out.append((rel, rgb, cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)))
    return out


def vv_bin():
    p = Path(os.environ.get("VV_BIN", REPO / "target" / "release" / "vv"))
    if not p.exists():
        if _require("VV_REQUIRE_CLI"):
            raise AssertionError(f"VV_REQUIRE_CLI=1 but {p} is missing")
        pytest.skip(f"no vv binary at {p} (cargo build --release)")
    return p
