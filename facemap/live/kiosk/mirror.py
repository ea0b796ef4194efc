"""``facemap kiosk --mirror``: with nothing to say, the face mirrors the visitor in front of the camera.

A worker thread (:meth:`Mirror.start`) takes the camera's frames (a video
file plays in real time: frames it is late for are skipped), tracks the
visitor's face (:class:`facemap.track.Tracker`: Face Mesh from the last
box, BlazeFace when lost) and retargets it onto the kiosk's rig against the
visitor's own neutral, the first frame they were tracked in, through a
causal One Euro filter (:class:`facemap.track.live.LivePuppet`).  The
render thread never waits for it: :meth:`Mirror.blend`, the session's one
hook in ``KioskSession.tick``, reads the latest controls under a lock and
mixes them over the idle face by a weight that ramps (raised cosine over
``ramp_s``) towards 1 while a visitor is tracked and nothing is said, and
towards 0 while an utterance speaks or nobody has been tracked for
``lost_after_s``: a ``/say`` takes the face over (its mouth at once, as the
utterance's mouth overrides whatever is under it; the rest as the mirror
fades) and, once said, the mirror takes it back as smoothly.  With nobody
there the face idles (blinks, sway, idle gaze) as without ``--mirror``.

The frames are flipped left-right before tracking (``flip``) so the face
behaves as a mirror does: the visitor's right eye closing closes the eye on
the visitor's right.  A camera that already mirrors its frames
(``--camera-mirror``) is not flipped again.  The mirror is also the
session's looker (``target()``): while the utterance speaks, the eyes
pursue the visitor it tracks, as ``facemap.live.camera.VisitorTracker``
would make them, without a second detector on the same camera.

References
----------
Kartynnik et al. 2019, arXiv:1907.06724 (Face Mesh tracking); Casiez,
Roussel & Vogel, CHI 2012 (One Euro filter); see :mod:`facemap.track.retarget`.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Mirror", "MirrorConfig"]


@dataclass(frozen=True)
class MirrorConfig:
    """How the kiosk mirrors its visitor.

    Attributes
    ----------
    ramp_s : float
        Seconds the hand-over between the mirror and the idle face (or an
        utterance) takes, each way (0.05-10).
    lost_after_s : float
        Seconds without a tracked face before the visitor counts as gone
        and the face idles again (0-60).
    flip : bool
        Flip the frames left-right before tracking (a camera that does not
        mirror its frames; see the module's notes).
    head : bool
        Mirror the head's shift and roll (else only the face moves).
    gaze : bool
        Mirror the visitor's gaze (the iris model).
    """

    ramp_s: float = 0.4
    lost_after_s: float = 0.5
    flip: bool = True
    head: bool = True
    gaze: bool = True

    def __post_init__(self) -> None:
        for name, lo, hi in (("ramp_s", 0.05, 10.0), ("lost_after_s", 0.0, 60.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"MirrorConfig.{name} must be {lo:g}-{hi:g}, got {v!r}")


class Mirror:
    """The visitor's controls, tracked from a camera off the render thread (see the module's notes).

    Parameters
    ----------
    camera : facemap.live.camera.Camera
        The camera, or a video file standing in for one.
    rig : facemap.rig.Rig
        The kiosk face's rig (the retargeting target).
    config : MirrorConfig, optional
    calibration : facemap.track.Calibration, optional
        How the tracker sees the kiosk's face (``face_calibration``); without
        it the mouth opens a little less than the visitor's.
    look : facemap.live.camera.LookConfig, optional
        How the visitor's place in the frame becomes the gaze of ``target()``.
    clock : callable returning float
        Monotonic seconds for "when was the visitor last seen" (inject the
        session's ``ManualClock`` in tests).
    fps : float, optional
        The frames' rate for the filter; default the video file's, or 30.
    """

    def __init__(self, camera, rig, *, config: MirrorConfig | None = None, calibration=None, look=None,
                 clock: Callable[[], float] = time.monotonic, fps: float | None = None) -> None:
        from ...track import RetargetConfig
        from ...track.live import LivePuppet
        from ..camera import FilePace, LookConfig, file_fps

        self.camera = camera
        self.config = cfg = config or MirrorConfig()
        self.look = look or LookConfig()
        self._clock = clock
        if fps is None:
            f = file_fps(camera)
            fps = f if f is not None and f <= 120.0 else 30.0
        self.fps = float(fps)
        # the mirror blends controls with the idle face and the utterances: the shape detail (which
        # only a driver's own frames have) is left out
        self.puppet = LivePuppet(rig, self.fps, RetargetConfig(head=cfg.head, gaze=cfg.gaze, detail=False),
                                 calibration)
        if not cfg.gaze:
            self.puppet.tracker.config = type(self.puppet.tracker.config)(gaze=False)
        self._lock = threading.Lock()
        self._controls: np.ndarray | None = None  # latest controls of a tracked frame
        self._seen: float | None = None  # clock time of the last tracked frame
        self._gaze: tuple[float, float] | None = None  # toward the visitor (looker)
        self._w = 0.0  # 0: the idle face (or the utterance), 1: the mirror
        self._held: np.ndarray | None = None  # the controls the mirror fades out with when the visitor goes
        self._last_now: float | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._pace = FilePace(self.fps if getattr(camera, "is_file", False) else None)
        self.frames = 0  # frames tracked
        self.tracked = 0  # of them, with a face
        self.errors = 0

    def set_rig(self, rig, calibration=None) -> None:
        """Retarget onto ``rig`` from the next frame on (the kiosk's face was refitted, F).

        The tracker keeps following the visitor; the retargeting starts over
        against the new face, with the visitor's next tracked frame as its
        neutral (the visitor just posed for the new photo), and the ramp goes
        on from where it is.

        Parameters
        ----------
        rig : facemap.rig.Rig
            The new face's rig.
        calibration : facemap.track.Calibration, optional
            How the tracker sees the new face (``cached_calibration``).
        """
        from ...track.live import LivePuppet

        old = self.puppet
        new = LivePuppet(rig, self.fps, old.config, calibration)
        new.tracker = old.tracker  # the visitor is still where they were
        self.puppet = new  # one assignment: the worker's next frame uses it whole

    # ------------------------------------------------------------ tracking

    def update(self, frame: np.ndarray | None = None) -> np.ndarray | None:
        """Track one frame (the camera's next by default): its controls (C,), or None (nobody there).

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3), uint8 BGR, optional
        """
        from ..camera import gaze_toward

        if frame is None:
            frame = self.camera.grab()
        img = np.ascontiguousarray(frame[:, ::-1]) if self.config.flip else frame
        puppet = self.puppet  # one puppet per frame, even when set_rig swaps it meanwhile
        t = puppet.tracker.step(img)
        c = puppet.update(t)
        now = self._clock()
        self.frames += 1
        if t is None:
            return None
        self.tracked += 1
        h, w = frame.shape[:2]
        lo, hi = t.points.min(0), t.points.max(0)
        x0, x1 = (w - hi[0], w - lo[0]) if self.config.flip else (lo[0], hi[0])  # back in camera pixels
        gaze = gaze_toward((x0, lo[1], x1 - x0, hi[1] - lo[1]), (w, h), self.look)
        with self._lock:
            self._controls = c.copy()
            self._seen = now
            self._gaze = gaze
        return c

    def latest(self) -> np.ndarray | None:
        """The controls (C,) of the last tracked frame, or None when nobody was tracked for ``lost_after_s``."""
        with self._lock:
            c, seen = self._controls, self._seen
        if c is None or seen is None or self._clock() - seen > self.config.lost_after_s:
            return None
        return c

    def target(self) -> tuple[float, float] | None:
        """The gaze toward the visitor (``KioskSession``'s looker), or None when nobody is there."""
        with self._lock:
            g, seen = self._gaze, self._seen
        if g is None or seen is None or self._clock() - seen > self.config.lost_after_s:
            return None
        return g

    @property
    def weight(self) -> float:
        """The mirror's share of the last blended frame, [0, 1] (after the raised-cosine ramp)."""
        return 0.5 - 0.5 * math.cos(math.pi * self._w)

    # ---------------------------------------------------------- the hook

    def blend(self, c: np.ndarray, now: float, *, speaking: bool) -> np.ndarray:
        """The frame's controls with the mirror mixed in: the session's hook in ``tick``.

        Parameters
        ----------
        c : ndarray of shape (C,)
            The idle face's controls this frame.
        now : float
            Session time, seconds (the ramp's clock).
        speaking : bool
            An utterance drives the face this frame: the mirror hands over.

        Returns
        -------
        ndarray of shape (C,)
            ``(1 - w) c + w m`` with ``m`` the visitor's latest controls and
            ``w`` the ramped weight; ``c`` itself when ``w`` is 0.
        """
        dt = 0.0 if self._last_now is None else max(0.0, now - self._last_now)
        self._last_now = now
        m = self.latest()
        step = dt / self.config.ramp_s
        on = m is not None and not speaking
        self._w = min(1.0, self._w + step) if on else max(0.0, self._w - step)
        if m is not None:
            self._held = m
        if self._w <= 0.0 or self._held is None:
            return c
        w = self.weight
        return (1.0 - w) * np.asarray(c, dtype=np.float64) + w * self._held

    # ------------------------------------------------------------ thread

    def start(self) -> "Mirror":
        """Track on a daemon thread until ``close``; a video file at its own frame rate."""

        def run() -> None:
            period = 1.0 / self.fps
            while not self._stop.is_set():
                t0 = time.monotonic()
                try:
                    for _ in range(self._pace.due(self.camera.frames_read)):
                        self.camera.grab()
                    self.update()
                except Exception as e:  # noqa: BLE001 - a bad frame must not end the kiosk
                    self.errors += 1
                    if self.errors in (1, 100):
                        print(f"facemap: warning: mirror tracking: {e}", file=sys.stderr, flush=True)
                    self._stop.wait(0.1)
                if getattr(self.camera, "is_file", False):  # a file: no faster than its frame rate
                    self._stop.wait(max(0.0, period - (time.monotonic() - t0)))

        self._thread = threading.Thread(target=run, name="kiosk-mirror", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the worker (the camera is the caller's to close)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
