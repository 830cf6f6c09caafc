"""Type stubs of the native module (PyO3). Every function takes a Context first, copies its
array arguments (never modifies them), releases the GIL while the kernels run, and raises
ValueError / TypeError naming the bad argument, MemoryError when the device runs out, OSError
on file errors and RuntimeError when no adapter opens or the device is lost."""
from os import PathLike
from typing import Any, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

U8 = npt.NDArray[np.uint8]
I16 = npt.NDArray[np.int16]
I32 = npt.NDArray[np.int32]
F32 = npt.NDArray[np.float32]
Size = Union[int, Tuple[int, int]]
Bound3 = Union[int, Sequence[int]]

class Context:
    """A compute context: "auto" (a hardware GPU if any, else the CPU reference; software
    rasterisers only with VV_ALLOW_SOFTWARE_GPU=1), "vulkan", "gl", "metal", "dx12" or "cpu".
    `threads`: worker threads of the CPU reference (default: every core)."""
    def __init__(self, backend: Literal["auto", "vulkan", "gl", "metal", "dx12", "cpu"] = "auto", threads: Optional[int] = None) -> None: ...
    @property
    def adapter(self) -> str: """The adapter, e.g. 'llvmpipe (LLVM 15.0.6, 256 bits) [Vulkan, Software, ...]'."""
    @property
    def backend(self) -> str: """"vulkan", "gl", "metal", "dx12" or "cpu"."""
    @property
    def is_gpu(self) -> bool: """True on a GPU device (hardware or software)."""
    @property
    def threads(self) -> int: """Worker threads of the CPU reference."""

def erode(ctx: Context, img: U8, shape: Literal["rect", "cross"] = "rect", ksize: Optional[Size] = None, iterations: int = 1) -> U8:
    """cv2.erode with cv2.getStructuringElement(shape, ksize) (default 3 x 3), byte for byte."""
def dilate(ctx: Context, img: U8, shape: Literal["rect", "cross"] = "rect", ksize: Optional[Size] = None, iterations: int = 1) -> U8:
    """cv2.dilate, byte for byte."""
def morphology_ex(ctx: Context, img: U8, op: Union[str, int], shape: Literal["rect", "cross"] = "rect", ksize: Optional[Size] = None, iterations: int = 1) -> U8:
    """cv2.morphologyEx: op "erode", "dilate", "open", "close", "gradient", "tophat", "blackhat" or a cv2.MORPH_* code."""
def gaussian_blur(ctx: Context, img: U8, ksize: Size, sigma_x: float = 0.0) -> U8:
    """cv2.GaussianBlur(img, (k, k), sigma_x), k in 3, 5, 7, byte for byte."""
def sobel(ctx: Context, img: U8, dx: int, dy: int, ksize: int = 3, border: Literal["reflect101", "replicate"] = "reflect101") -> I16:
    """cv2.Sobel(img, cv2.CV_16S, dx, dy, ksize=3), byte for byte."""
def pyr_down(ctx: Context, img: U8) -> U8:
    """cv2.pyrDown, byte for byte."""
def canny(ctx: Context, img: U8, low: float, high: float, l2: bool = False) -> U8:
    """cv2.Canny(img, low, high, L2gradient=l2), byte for byte."""
def cvt_color(ctx: Context, img: U8, code: Union[str, int]) -> U8:
    """cv2.cvtColor for RGB2GRAY, BGR2GRAY (H x W out), RGB2HSV, BGR2HSV (H x W x 3 out)."""
def in_range(ctx: Context, img: U8, lowerb: Bound3, upperb: Bound3) -> U8:
    """cv2.inRange on H x W or H x W x 3 uint8, byte for byte."""
def remap(ctx: Context, img: U8, map_x: F32, map_y: F32, interpolation: Union[str, int, None] = None, border_mode: Union[str, int, None] = None, border_value: int = 0) -> U8:
    """cv2.remap through the maps rounded as cv2.convertMaps(CV_16SC2) does, byte for byte."""
def hough_lines(ctx: Context, edges: U8, rho: float, theta: float, threshold: int, max_lines: int = 100) -> F32:
    """Standard Hough lines: N x 1 x 3 (rho, theta, votes), strongest first."""
def hough_segments(ctx: Context, edges: U8, rho: float, theta: float, threshold: int, min_line_length: int = 0, max_line_gap: int = 0, max_lines: int = 100) -> I32:
    """Deterministic segments along the Hough lines: N x 1 x 4 (x1, y1, x2, y2)."""
def stereo_bm(ctx: Context, left: U8, right: U8, num_disparities: int = 64, block_size: int = 21, min_disparity: int = 0, prefilter: Literal["xsobel", "normalized"] = "xsobel", prefilter_size: int = 9, prefilter_cap: int = 31, texture_threshold: int = 10, uniqueness_ratio: int = 15, disp12_max_diff: int = -1, speckle_window_size: int = 0, speckle_range: int = 0) -> I16:
    """cv2.StereoBM: int16 disparity x 16."""
def match_template(ctx: Context, img: U8, templ: U8, method: Union[int, str], mask: Optional[U8] = None) -> F32:
    """cv2.matchTemplate, exact integer scores as float32."""
def distance_transform(ctx: Context, src: U8) -> F32:
    """cv2.distanceTransform(src, DIST_L2, DIST_MASK_PRECISE): distance to the nearest zero pixel."""
def good_features_to_track(ctx: Context, img: U8, max_corners: int, quality_level: float, min_distance: float, block_size: int = 3, use_harris_detector: bool = False, k: float = 0.04) -> F32:
    """cv2.goodFeaturesToTrack: N x 1 x 2 corners, strongest first."""
def calc_optical_flow_pyr_lk(ctx: Context, prev_img: U8, next_img: U8, prev_pts: F32, win_size: Optional[Size] = None, max_level: int = 3, criteria: Optional[Tuple[float, ...]] = None, min_eig_threshold: float = 1e-4) -> Tuple[F32, U8, F32]:
    """cv2.calcOpticalFlowPyrLK: (next_pts N x 1 x 2, status N x 1, err N x 1)."""

class Camera:
    """A pinhole camera with Brown-Conrady distortion (k1, k2, p1, p2, k3) posed over a flat
    ground: `height_m` above it (m), pitched down by `pitch_deg`, yawed left by `yaw_deg`,
    rolled by `roll_deg` (degrees). Principal point defaults to the image centre, fy to fx."""
    def __init__(self, width: int, height: int, fx: float, height_m: float, pitch_deg: float, *, fy: Optional[float] = None, cx: Optional[float] = None, cy: Optional[float] = None, yaw_deg: float = 0.0, roll_deg: float = 0.0, k1: float = 0.0, k2: float = 0.0, p1: float = 0.0, p2: float = 0.0, k3: float = 0.0, lateral_m: float = 0.0, longitudinal_m: float = 0.0) -> None: ...
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    height_m: float
    pitch_deg: float
    def to_dict(self) -> dict[str, float]:
        """Every parameter by its keyword name (plus width, height); the `vv --camera` JSON without those two."""

Detection = dict[str, Any]

class LineDetector:
    """PISALA's floor-line detector for one camera (tables built once). detect() returns
    {status, centre, left, right (each {x1, y1, x2, y2 px, rho_mm, phi_deg, image_line} or
    None), inliers, strength, polarity, pairs}."""
    def __init__(self, ctx: Context, camera: Camera, *, line_width_mm: float = 25.0, polarity: Literal["dark", "bright", "either"] = "dark", columns: bool = True) -> None: ...
    def detect(self, frame: U8) -> Detection: ...
    def detect_batch(self, frames: list[U8]) -> list[Detection]: ...

class LaneDetector:
    """Lane lines of one camera: detect() returns {lines: [{near_m, far_m, votes, image_line,
    kind, duty}], ego, width_m, offset_m, vanishing_point, pitch_deg}."""
    def __init__(self, ctx: Context, camera: Camera) -> None: ...
    def detect(self, frame: U8, repitch_deg: Optional[float] = 0.3) -> Detection: ...

class SignDatabase:
    """Sign templates by class from a GTSRB-format folder (labels.csv + images)."""
    def __init__(self, path: Union[str, PathLike[str]]) -> None: ...
    def __len__(self) -> int: ...

class SignDetector:
    """Traffic signs: detect() returns [{x, y, size, bbox (x0, y0, x1, y1), shape, channel, score, class_id, confidence}]."""
    def __init__(self) -> None: ...
    def detect(self, ctx: Context, frame: U8, database: Optional[SignDatabase] = None) -> list[Detection]: ...

def vehicles_detect(ctx: Context, frame: U8, camera: Camera) -> list[Detection]:
    """Vehicle rears: [{bbox (x0, y0, x1, y1), energy, confidence, in_ego_lane}]."""
def pedestrians_detect(ctx: Context, left: U8, camera: Camera, right: Optional[U8] = None, *, baseline_m: Optional[float] = None, min_score: Optional[float] = None) -> list[Detection]:
    """Pedestrians: [{contour int32 N x 2, bbox (x1, y1, x2, y2), distance_m, axis_x, in_path, score}]."""
def pisala_render(suite: str = "nominal", board: str = "white", seed: int = 0) -> list[dict[str, Any]]:
    """The 165 rig experiments: [{index, rx_mm, psi_deg, image, rho_mm, phi_deg}]."""
def pisala_rig_setup(suite: str = "nominal", board: str = "white", seed: int = 0) -> Tuple[Camera, float, str]:
    """(camera, line_width_mm, polarity) the evaluation uses for the rig."""
def pisala_tables(rows: Sequence[Tuple[float, float, float, float, Optional[float], Optional[float]]]) -> dict[str, dict[str, float]]:
    """PISALA's Tables 1-2 rows (small, medium, large) from (rx_mm, psi_deg, truth rho, truth phi, found rho, found phi) rows."""
def time_rust_call(ctx: Context, op: str, img: U8, calls: int) -> float:
    """Seconds per call of the Rust function behind `op` ("erode" 3x3, "gaussian_blur" 5x5) over `calls` calls, timed inside Rust (for the overhead benchmark)."""
def decode_image(data: bytes, mode: Literal["rgb", "gray"] = "rgb") -> U8:
    """Decodes PNG / JPEG / PNM bytes with the decoder `vv` uses (grey: cv2.COLOR_RGB2GRAY of it)."""
def save_image(path: Union[str, PathLike[str]], img: U8) -> None:
    """Writes a grey or RGB uint8 array; the format follows the extension (PNG recommended)."""
def signs_tally(frames: Sequence[Tuple[str, list[Detection]]], gt_txt: Union[str, PathLike[str]]) -> dict[str, dict[str, float]]:
    """Sign detections scored as `vv signs eval` scores them: {design, report, all} rows."""
