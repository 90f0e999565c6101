"""Moving regions of a video, found on the host (main text section 5.2).

The paper's system classifies "moving pixels" for saliency: the host finds
where the video changes, the core says what moved. The background model is
OpenCV's Gaussian mixture (`BackgroundSubtractorMOG2`, Zivkovic 2004), not a
hand-written one; its foreground is cleaned by a morphological opening (the
isolated pixels of noise) and a closing (the holes of a moving object), and
its connected components of at least `min_area` pixels are the regions, the
largest `max_regions` first. The first `warmup` frames give no region: the
model has not seen a background yet (MOG2 calls all of the first frame
foreground).
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["MotionConfig", "MotionDetector"]


@dataclass(frozen=True)
class MotionConfig:
    """The background model and the regions kept.

    history         frames the background model adapts over (MOG2's history)
    var_threshold   squared Mahalanobis distance from which a pixel is foreground
    kernel          side of the square opening and closing, pixels (odd)
    min_area        pixels of a region at least
    max_regions     regions kept per frame, the largest (the paper's load: 10)
    warmup          first frames without regions
    """
    history: int = 100
    var_threshold: float = 16.0
    kernel: int = 3
    min_area: int = 100
    max_regions: int = 10
    warmup: int = 1

    def __post_init__(self):
        for name, low in (("history", 1), ("min_area", 1), ("max_regions", 0), ("warmup", 0),
                          ("kernel", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or \
                    value < low:
                raise ValueError(f"{name} = {value!r} is out of range: allowed an integer "
                                 f">= {low}")
        if self.kernel % 2 == 0:
            raise ValueError(f"kernel = {self.kernel} must be odd")
        if not (isinstance(self.var_threshold, (int, float)) and self.var_threshold > 0):
            raise ValueError(f"var_threshold = {self.var_threshold!r} is out of range: "
                             f"allowed a number > 0")


class MotionDetector:
    """The moving regions of each frame of one video, in order.

        motion = MotionDetector()
        boxes = motion.apply(grey)       # (N, 4) int x, y, w, h, largest first
    """

    def __init__(self, config=MotionConfig()):
        import cv2
        self.config, self._cv2 = config, cv2
        self._model = cv2.createBackgroundSubtractorMOG2(
            history=config.history, varThreshold=config.var_threshold, detectShadows=False)
        self._kernel = np.ones((config.kernel, config.kernel), np.uint8)
        self.frames = 0

    def apply(self, grey):
        """The regions of the next frame (2-D uint8): (N, 4) x, y, w, h."""
        grey = np.asarray(grey)
        if grey.ndim != 2 or grey.dtype != np.uint8:
            raise ValueError(f"a frame must be 2-D uint8 (grey), not {grey.shape} {grey.dtype}")
        cv2, c = self._cv2, self.config
        mask = self._model.apply(grey)
        self.frames += 1
        if self.frames <= c.warmup:
            return np.zeros((0, 4), np.int64)
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._kernel)
        count, _, stats, _ = cv2.connectedComponentsWithStats((mask > 0).astype(np.uint8), 8)
        stats = stats[1:]                                    # component 0: the background
        stats = stats[stats[:, cv2.CC_STAT_AREA] >= c.min_area]
        order = np.lexsort((stats[:, 1], stats[:, 0], -stats[:, cv2.CC_STAT_AREA]))
        return stats[order[:c.max_regions], :4].astype(np.int64)
