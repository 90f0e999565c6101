"""Multi-scale sliding-window detection on the core (supplementary section 1):
the detector and its search (detector.py), its training (training.py), the
paper's scoring (metrics.py), `brfcore detect` / `train-detector` (cli.py)
and `brfcore bench detect` (bench.py)."""

from .detector import (APPENDIX_SCALES, DETECTOR_FORMAT, MODES, DetectionStep, Detections,
                       Detector, default_detector, detect, detect_many, detection_step,
                       detections_of, margins, non_maximum_suppression, scale_plan)
from .metrics import average_precision, centre_hits, precision_recall
from .training import (MINING_FILES, NEGATIVE_IMAGES, face_training_set, train_detector,
                       train_face_detector)

__all__ = ["APPENDIX_SCALES", "DETECTOR_FORMAT", "MODES", "DetectionStep", "Detections",
           "Detector", "default_detector", "detect", "detect_many", "detection_step",
           "detections_of", "margins", "non_maximum_suppression",
           "scale_plan", "average_precision", "centre_hits", "precision_recall",
           "MINING_FILES", "NEGATIVE_IMAGES", "face_training_set", "train_detector",
           "train_face_detector"]
