"""Traffic signs: ``SignDetector().detect(ctx, rgb, database=None)``, classified against a
``SignDatabase(folder)`` when given; ``detect(ctx, rgb)`` uses one shared default detector;
``tally(frames, gt_txt)`` scores detections as ``vv signs eval`` does."""
from ._native import SignDatabase, SignDetector  # noqa: F401
from ._native import signs_tally as tally  # noqa: F401

_default = None


def detect(ctx, frame, database=None):
    """Signs in an RGB ``uint8`` frame with the default parameters (see ``SignDetector.detect``)."""
    global _default
    if _default is None:
        _default = SignDetector()
    return _default.detect(ctx, frame, database)


__all__ = ["SignDatabase", "SignDetector", "detect", "tally"]
