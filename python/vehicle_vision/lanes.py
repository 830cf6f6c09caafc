"""Lane lines, their types and the ego lane (IVVI lanes): ``LaneDetector(ctx, camera).detect(frame)``."""
from ._native import LaneDetector  # noqa: F401

__all__ = ["LaneDetector"]
