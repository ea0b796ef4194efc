"""Performance-driven animation: track a person in a video, retarget onto a fitted face.

``tracker`` follows the face (68 landmarks, head pose, eyelids, gaze) with
BlazeFace + Face Mesh; ``retarget`` turns the landmarks into the rig's
controls by a bounded least-squares fit; ``filters`` smooths them (One Euro);
``trackfile`` reads and writes control tracks as JSON; ``puppet`` and
``live`` put them together for ``facemap puppet``.
"""

from __future__ import annotations

from .filters import OneEuroConfig, OneEuroFilter, one_euro
from .retarget import Calibration, RetargetConfig, Retargeter, calibrate, retarget
from .tracker import (DriverError, DriverTrack, TrackedFrame, Tracker, TrackerConfig, track_frames,
                      track_video)

__all__ = ["Calibration", "DriverError", "DriverTrack", "OneEuroConfig", "OneEuroFilter", "RetargetConfig",
           "Retargeter", "TrackedFrame", "Tracker", "TrackerConfig", "calibrate", "one_euro", "retarget",
           "track_frames", "track_video"]
