"""IVVI pedestrians (stereo distance band, vertical symmetry, active contours):
``detect(ctx, left, camera, right=None)``; monocular without ``right``."""
from ._native import pedestrians_detect as detect  # noqa: F401

__all__ = ["detect"]
