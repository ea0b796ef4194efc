"""``facemap puppet PHOTO --camera``: the face copies whoever is in front of the camera, in a window.

A worker thread reads the camera (or a video file standing in for one, read
once at its own frame rate), tracks the face, retargets it and filters it
causally (the One Euro filter's state carries from frame to frame); the
window draws the latest pose at its own rate.  The first frame with a face is
the driver's neutral; when the face is lost the puppet eases back to rest and
the next face seen is detected afresh, its first frame the new neutral.

References
----------
Casiez, Roussel & Vogel, CHI 2012 (One Euro filter); see
:mod:`facemap.track.retarget` for the solve.
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np

from ..rig.control import CONTROL_NAMES, CONTROLS, N_CONTROLS
from .eyes import LOOK_DOWN, LookDownHold
from .filters import OneEuroFilter
from ..rig.detail import DETAIL_MAX, DETAIL_POINTS
from .retarget import DETAIL_SCALE, Calibration, RetargetConfig, Retargeter
from .tracker import Tracker

__all__ = ["LivePuppet", "run_camera_puppet"]

_SCALE = np.array([CONTROLS[n][2] - CONTROLS[n][1] for n in CONTROL_NAMES])
_LO = np.array([CONTROLS[n][1] for n in CONTROL_NAMES])
_GAZE = np.array([CONTROL_NAMES.index("gaze_x"), CONTROL_NAMES.index("gaze_y")])
_BLINKS = np.array([CONTROL_NAMES.index("blink_l"), CONTROL_NAMES.index("blink_r")])
_HI = np.array([CONTROLS[n][2] for n in CONTROL_NAMES])
#: Frames without a face after which the neutral is forgotten.
_LOST_RESET = 15


class LivePuppet:
    """Frames in, filtered control vectors out, one frame at a time.

    Parameters
    ----------
    rig : facemap.rig.Rig
        The target's rig.
    fps : float
        The frames' rate, Hz (the filter's sample rate).
    config : RetargetConfig, optional
        ``neutral_frame`` counts frames with a face from the start.
    calibration : Calibration, optional
    hold_lost : bool
        A frame without a face repeats the last one that had one (as
        :func:`facemap.track.retarget.retarget` does for a recorded driver);
        False (a camera): the face eases back to rest, and after 15 such
        frames the neutral is taken afresh.
    """

    def __init__(self, rig, fps: float, config: RetargetConfig | None = None,
                 calibration: Calibration | None = None, *, hold_lost: bool = False) -> None:
        self.rig = rig
        self.config = config or RetargetConfig()
        self.calibration = calibration
        self.tracker = Tracker()
        self._filter = OneEuroFilter(fps, self.config.filter, scale=_SCALE) if self.config.filter else None
        self._detail_filter = (OneEuroFilter(fps, self.config.filter, scale=DETAIL_SCALE)
                               if self.config.filter and self.config.detail else None)
        self._rt: Retargeter | None = None
        self._neutral_ear = None
        self._neutral_iris = None
        self._seen = 0
        self._lost = 0
        self._gaze_hold = np.zeros(2)
        self._look_down = LookDownHold(fps)  # a narrowing longer than a blink: a look-down (retarget's rule)
        self._hold = hold_lost
        self._last = None
        self.controls = np.zeros(N_CONTROLS, np.float32)
        #: the last frame's shape detail (K, 2), face units (zeros without ``config.detail``)
        self.detail = np.zeros((len(DETAIL_POINTS), 2), np.float32)

    def step(self, frame_bgr: np.ndarray) -> np.ndarray:
        """Track one frame; returns the control vector (C,) to show now."""
        return self.update(self.tracker.step(frame_bgr))

    def update(self, t) -> np.ndarray:
        """The control vector (C,) for a frame the caller tracked (a ``TrackedFrame``, or None: no face)."""
        if t is None and self._hold and self._last is not None:
            t = self._last
        self._last = t
        if t is None:
            self._lost += 1
            if self._lost >= _LOST_RESET:
                self._rt, self._seen = None, 0
            target = np.zeros(N_CONTROLS)  # ease back to rest through the filter
            landmarks = None
        else:
            self._lost = 0
            if self._rt is None and self._seen >= self.config.neutral_frame:
                self._rt = Retargeter(self.rig, t.ibug68, self.config, neutral_gaze=t.gaze,
                                      calibration=self.calibration, neutral_mesh=t.mesh3d)
                self._neutral_ear = t.ear
                self._neutral_iris = t.iris
            self._seen += 1
            landmarks = None
            if self._rt is None:
                target = np.zeros(N_CONTROLS)
            else:
                target, landmarks = self._rt.solve_with_target(t.ibug68, t.gaze, t.ear, self._neutral_ear, t.iris,
                                                               self._neutral_iris, t.mesh3d)
                g = target[_GAZE]
                if np.any(np.isnan(g)):
                    g = self._gaze_hold
                self._gaze_hold = g
                target[_GAZE] = g
                if self._look_down(target[_BLINKS]):
                    target[_BLINKS] = np.minimum(target[_BLINKS], LOOK_DOWN["lid"])
                    target[_GAZE[1]] = LOOK_DOWN["gaze"]
        out = self._filter(target) if self._filter is not None else target
        self.controls = np.clip(out, _LO, _HI).astype(np.float32)
        if self.config.detail:
            # what the shown controls leave of the frame (none without a face: eased back to rest)
            rt = self._rt
            d = (rt.detail(landmarks, self.controls) if landmarks is not None and rt is not None
                 else np.zeros(self.detail.shape, np.float32)).reshape(-1)
            d = self._detail_filter(d) if self._detail_filter is not None else d
            self.detail = np.clip(d, -DETAIL_MAX, DETAIL_MAX).astype(np.float32).reshape(self.detail.shape)
        return self.controls

    def nodes(self) -> np.ndarray:
        """The rig's nodes (N, 2) for the last frame: its controls and shape detail."""
        return self.rig.pose_many(self.controls[None], detail=self.detail[None])[0]


def _frames(source, stop: threading.Event):
    """(frame, fps) pairs from a camera number (live) or a video file (once, paced at its fps)."""
    import cv2

    from ..live.camera import CameraError, parse_source

    src = parse_source(source)
    cap = cv2.VideoCapture(src)
    if not cap.isOpened():
        raise CameraError(f"cannot open {'video file ' + src if isinstance(src, str) else f'camera {src}'}")
    fps = float(cap.get(cv2.CAP_PROP_FPS)) or 30.0
    if not 1 <= fps <= 120:
        fps = 30.0
    t0 = time.perf_counter()
    n = 0
    try:
        while not stop.is_set():
            ok, frame = cap.read()
            if not ok:
                return
            if isinstance(src, str):  # a file: no faster than its frame rate
                wait = t0 + n / fps - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            n += 1
            yield frame, fps
    finally:
        cap.release()


def run_camera_puppet(args, config: RetargetConfig) -> int:
    """The ``--camera`` mode of ``facemap puppet`` (see the module's notes)."""
    from render.window import FaceWindow

    from ..face import load_photo_and_fit
    from ..live.camera import parse_source
    from ..rig.cache import cached_rig
    from .calcache import cached_calibration

    source = parse_source(args.camera)  # CameraError (one line) for a missing file
    photo, fit = load_photo_and_fit(args.photo, args.fit, refit=args.refit)
    rig = cached_rig(fit.wireframe)
    cal = None if args.no_calibrate else cached_calibration(photo, fit, rig)
    stop = threading.Event()
    state: dict = {"nodes": rig.rest, "error": None, "done": False, "frames": 0}
    first = threading.Event()

    def work():
        try:
            puppet = None
            for frame, fps in _frames(source, stop):
                if puppet is None:
                    puppet = LivePuppet(rig, fps, config, cal)
                puppet.step(frame)
                state["nodes"] = puppet.nodes()
                state["frames"] += 1
                first.set()
        except Exception as e:  # noqa: BLE001 - any failure is re-raised by the main thread
            state["error"] = e
        finally:
            state["done"] = True
            first.set()

    worker = threading.Thread(target=work, name="puppet-camera", daemon=True)
    worker.start()
    first.wait(timeout=30)
    if state["error"] is not None:
        raise state["error"]
    win = FaceWindow(photo, fit.wireframe, size=args.size, title="facemap puppet", msaa=args.msaa, rig=rig,
                     frame_source=lambda t: state["nodes"])
    try:
        while not state["done"] and win.step():
            pass
    finally:
        stop.set()
        win.close()
        worker.join(timeout=5)
    if state["error"] is not None:
        raise state["error"]
    print(f"puppet: {state['frames']} camera frames", file=sys.stderr)
    return 0
