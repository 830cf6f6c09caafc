"""PISALA: painted floor lines for AGVs (``LineDetector``), and the paper's synthetic rig and
scoring (``render_rig``, ``rig_setup``, ``tables``) that ``vehicle_vision.batch`` uses."""
from ._native import LineDetector  # noqa: F401
from ._native import pisala_render as render_rig  # noqa: F401
from ._native import pisala_rig_setup as rig_setup  # noqa: F401
from ._native import pisala_tables as tables  # noqa: F401

__all__ = ["LineDetector", "render_rig", "rig_setup", "tables"]
