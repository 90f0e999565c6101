"""Tracking many objects on the core (main text section 5, the Appendix): the
tracker (tracker.py), `brfcore track` (cli.py) and `brfcore bench tracking`
(bench.py)."""

from .tracker import (TargetState, Tracker, TrackerConfig, TrackStep, box_centres,
                      default_track_params, resample_region, track_sequence)

__all__ = ["TargetState", "Tracker", "TrackerConfig", "TrackStep", "box_centres",
           "default_track_params", "resample_region", "track_sequence"]
