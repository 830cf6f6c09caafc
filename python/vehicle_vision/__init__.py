"""vehicle-vision from Python: bit-exact GPU vision kernels and vehicle vision pipelines.

Arrays in, arrays out: ``uint8`` images ``H x W`` (grey) or ``H x W x 3``, ``int16``
disparities and derivatives, ``float32`` scores where OpenCV returns float. Functions are
named and ordered like OpenCV's (``cv2.erode`` -> ``vv.erode``), take a :class:`Context`
first, never modify their inputs (non-contiguous arrays are copied), release the GIL while
the kernels run, and raise ``ValueError`` / ``TypeError`` naming the bad argument.

    import numpy as np, vehicle_vision as vv
    ctx = vv.Context("auto")             # a GPU if there is one, else the CPU reference
    img = np.zeros((144, 176), np.uint8)
    edges = vv.canny(ctx, vv.gaussian_blur(ctx, img, 5), 50, 150)
    print(ctx.adapter, edges.shape)
"""
from ._native import (  # noqa: F401
    Camera,
    Context,
    __version__,
    calc_optical_flow_pyr_lk,
    canny,
    cvt_color,
    decode_image,
    dilate,
    distance_transform,
    erode,
    gaussian_blur,
    good_features_to_track,
    hough_lines,
    hough_segments,
    in_range,
    match_template,
    morphology_ex,
    pyr_down,
    remap,
    save_image,
    sobel,
    stereo_bm,
)
from . import lanes, pedestrians, pisala, signs, vehicles  # noqa: F401,E402

# OpenCV's constants, for code that passes them (the string names work too).
COLOR_BGR2GRAY, COLOR_RGB2GRAY, COLOR_BGR2HSV, COLOR_RGB2HSV = 6, 7, 40, 41
TM_SQDIFF, TM_SQDIFF_NORMED, TM_CCORR, TM_CCORR_NORMED, TM_CCOEFF, TM_CCOEFF_NORMED = range(6)
MORPH_ERODE, MORPH_DILATE, MORPH_OPEN, MORPH_CLOSE, MORPH_GRADIENT, MORPH_TOPHAT, MORPH_BLACKHAT = range(7)
INTER_NEAREST, INTER_LINEAR = 0, 1
BORDER_CONSTANT, BORDER_REPLICATE = 0, 1

__all__ = [
    "Camera", "Context", "calc_optical_flow_pyr_lk", "canny", "cvt_color", "decode_image", "dilate",
    "distance_transform", "erode", "gaussian_blur", "good_features_to_track", "hough_lines",
    "hough_segments", "in_range", "match_template", "morphology_ex", "pyr_down", "remap", "save_image",
    "sobel", "stereo_bm", "lanes", "pedestrians", "pisala", "signs", "vehicles",
]
