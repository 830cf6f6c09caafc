"""Vehicle rears by energy minimisation over a road-plane search: ``detect(ctx, frame, camera)``."""
from ._native import vehicles_detect as detect  # noqa: F401

__all__ = ["detect"]
