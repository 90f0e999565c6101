"""The vision system (abstract, main text section 5.2): detection, tracking
and the classification of moving regions at once, one core call per video
frame (system.py), the moving regions found on the host (motion.py) and
`brfcore run` (cli.py)."""

from .motion import MotionConfig, MotionDetector
from .system import DETECTOR_ROWS, FrameReport, SystemConfig, VisionSystem, system_params

__all__ = ["MotionConfig", "MotionDetector", "DETECTOR_ROWS", "FrameReport", "SystemConfig",
           "VisionSystem", "system_params"]
