"""Live face: a frame from a camera (or a video file) becomes the face that speaks.

``--camera N`` opens camera ``N`` through ``cv2.VideoCapture``; ``--camera
PATH`` opens a video file instead (which is how the tests stand in for a
camera).  ``LiveFace.capture`` grabs frames until ``facemap.fit`` finds a face
in one, and returns the photo and its fit; ``LiveFace.refit_async`` does the
same on a worker thread (the ``F`` key), so the window keeps drawing the old
face until the new one is ready.

A camera's first frames are often dark or blurred while it adjusts its
exposure, so a few are thrown away first.  A video file is read in order,
from the start again when it ends, so each refit takes a later frame.

``VisitorTracker`` watches a camera for the visitor: BlazeFace
(``facemap.mapping.detect_mesh.detect_faces``) on each frame it takes, the
largest face is the visitor, and its place in the frame becomes the gaze
that looks at them (``target()``), which ``KioskSession`` pursues.  The
geometry: the camera sits by the screen and looks out at the visitor, so a
visitor standing to the screen's left (as the visitor sees it) appears on
the camera image's *right* (a camera image is not a mirror); to look at
them the face turns its irises to the image's left, ``gaze_x < 0``.  So
``gaze_x = -gain_x * u`` and ``gaze_y = gain_y * v`` where ``u, v`` in
[-1, 1] are the face box centre's place in the camera frame (right, down);
``mirror=True`` is for a camera that mirrors its frames (a selfie preview).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import REPORTED, FacemapError, FeatureError, ImageError, NoFaceFound

__all__ = ["CameraError", "CameraConfig", "parse_source", "Camera", "LiveFace", "LookConfig", "Visitor",
           "VisitorTracker", "gaze_toward"]


class CameraError(FacemapError):
    """The camera or video cannot be opened or read, or no frame holds a face."""


def parse_source(spec: str | int) -> int | str:
    """``"0"`` -> camera 0; anything else is a video file path (which must exist).

    >>> parse_source("1")
    1
    """
    if isinstance(spec, int) and not isinstance(spec, bool):
        if spec < 0:
            raise CameraError(f"camera index must be >= 0, got {spec}")
        return spec
    s = str(spec).strip()
    if s.isdigit():
        return int(s)
    if not s:
        raise CameraError("--camera needs a camera number or a video file")
    if not Path(s).is_file():
        raise CameraError(f"{s}: no such video file (and not a camera number)")
    return s


@dataclass(frozen=True)
class CameraConfig:
    """How frames are taken.

    Attributes
    ----------
    warmup_frames : int
        Frames a camera drops before the first one used (exposure settling).
    max_tries : int
        Frames tried before giving up on finding a face.
    """

    warmup_frames: int = 5
    max_tries: int = 30

    def __post_init__(self) -> None:
        if isinstance(self.warmup_frames, bool) or not isinstance(self.warmup_frames, int) \
                or not 0 <= self.warmup_frames <= 300:
            raise ValueError(f"warmup_frames must be 0-300, got {self.warmup_frames!r}")
        if isinstance(self.max_tries, bool) or not isinstance(self.max_tries, int) or not 1 <= self.max_tries <= 1000:
            raise ValueError(f"max_tries must be 1-1000, got {self.max_tries!r}")


class Camera:
    """Frames from ``cv2.VideoCapture`` as (H, W, 3) uint8 BGR arrays.

    Parameters
    ----------
    source : int or str
        Camera index or video file path (see ``parse_source``).
    config : CameraConfig, optional
    capture_factory : callable, optional
        ``cv2.VideoCapture`` (injected in tests).
    """

    def __init__(self, source: int | str, *, config: CameraConfig | None = None,
                 capture_factory: Callable | None = None) -> None:
        self.source = parse_source(source)
        self.config = config or CameraConfig()
        self.is_file = isinstance(self.source, str)
        if capture_factory is None:
            import cv2

            capture_factory = cv2.VideoCapture
        self._cap = capture_factory(self.source)
        if self._cap is None or not self._cap.isOpened():
            what = f"video file {self.source}" if self.is_file else f"camera {self.source}"
            raise CameraError(f"cannot open {what}" + ("" if self.is_file else " (is it connected? try another number)"))
        self._lock = threading.Lock()
        self._warm = self.is_file  # files need no exposure settling
        self.frames_read = 0

    def grab(self) -> np.ndarray:
        """The next frame, (H, W, 3) uint8 BGR; ``CameraError`` if none comes."""
        import cv2

        with self._lock:
            if not self._warm:
                for _ in range(self.config.warmup_frames):
                    self._cap.read()
                self._warm = True
            ok, frame = self._cap.read()
            if (not ok or frame is None) and self.is_file:
                # End of the video: start again from the first frame.
                self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                ok, frame = self._cap.read()
            if not ok or frame is None:
                raise CameraError(f"no frame from {'video ' if self.is_file else 'camera '}{self.source}")
            self.frames_read += 1
        from ..image import load_image

        try:
            return load_image(frame)
        except ImageError as e:
            raise CameraError(f"unusable frame from {self.source}: {e}") from None

    def close(self) -> None:
        with self._lock:
            if self._cap is not None:
                self._cap.release()
                self._cap = None

    def __enter__(self) -> "Camera":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LiveFace:
    """A camera whose frames are fitted into faces.

    Parameters
    ----------
    camera : Camera
    fit_fn : callable, optional
        ``fit(image) -> Fit``; ``facemap.mapping.fitting.fit`` by default.
    warn : callable taking str, optional
        Where "no face in this frame" goes (stderr by default).
    """

    def __init__(self, camera: Camera, *, fit_fn: Callable | None = None,
                 warn: Callable[[str], None] | None = None) -> None:
        self.camera = camera
        if fit_fn is None:
            from ..mapping.fitting import fit as fit_fn
        self._fit = fit_fn
        self._warn = warn or (lambda m: print(m, file=sys.stderr, flush=True))
        self._busy = threading.Lock()
        self.refits = 0

    def capture(self) -> tuple[np.ndarray, object]:
        """Grab frames until one holds a face; returns (photo BGR, Fit).

        Raises
        ------
        CameraError
            No face in ``max_tries`` frames (the message says what the fitter said).
        """
        last = None
        for _ in range(self.camera.config.max_tries):
            photo = self.camera.grab()
            try:
                return photo, self._fit(photo)
            except (NoFaceFound, FeatureError) as e:
                last = e
        raise CameraError(f"no face found in {self.camera.config.max_tries} frames from {self.camera.source}"
                          f" (last: {last})")

    def refit_async(self, on_face: Callable[[np.ndarray, object], None]) -> bool:
        """Capture and fit on a worker thread, then call ``on_face(photo, fit)``.

        Returns False (and does nothing) while a refit is already running.
        Failures are reported through ``warn``; the old face stays.
        """
        if not self._busy.acquire(blocking=False):
            return False

        def work() -> None:
            try:
                photo, fit = self.capture()
            except REPORTED as e:
                self._warn(f"facemap: warning: refit failed, keeping the current face ({e})")
            else:
                self.refits += 1
                on_face(photo, fit)
            finally:
                self._busy.release()

        threading.Thread(target=work, name="camera-refit", daemon=True).start()
        return True

    @property
    def busy(self) -> bool:
        return self._busy.locked()

    def close(self) -> None:
        self.camera.close()


# ------------------------------------------------------------------ the visitor


@dataclass(frozen=True)
class LookConfig:
    """How the camera's view of the visitor becomes a gaze.

    Attributes
    ----------
    gain_x, gain_y : float
        Gaze at the frame's edge (1 = the end of the eyes' travel); a camera
        with a 60 deg field of view sees the edge 30 deg off axis.
    mirror : bool
        The camera's frames are mirrored (selfie preview).
    min_score : float
        BlazeFace confidence for a face to count as a visitor.
    lost_after_s : float
        Seconds without a face before the visitor counts as gone.
    period_s : float
        Seconds between detections on the tracker's thread.
    """

    gain_x: float = 0.8
    gain_y: float = 0.5
    mirror: bool = False
    min_score: float = 0.6
    lost_after_s: float = 1.0
    period_s: float = 0.1

    def __post_init__(self) -> None:
        for name, lo, hi in (("gain_x", 0.0, 1.0), ("gain_y", 0.0, 1.0), ("min_score", 0.01, 0.99),
                             ("lost_after_s", 0.0, 60.0), ("period_s", 0.01, 10.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"LookConfig.{name} must be {lo:g}-{hi:g}, got {v!r}")


@dataclass(frozen=True)
class Visitor:
    """The visitor in one camera frame.

    Attributes
    ----------
    box : (x, y, w, h)
        BlazeFace face box, camera pixels.
    gaze : (float, float)
        ``(gaze_x, gaze_y)`` that looks at them (module docstring).
    t : float
        When the frame was taken, seconds of the tracker's clock.
    """

    box: tuple[float, float, float, float]
    gaze: tuple[float, float]
    t: float


def gaze_toward(box, frame_size: tuple[int, int], config: LookConfig = LookConfig()) -> tuple[float, float]:
    """The gaze that looks at a face whose box is ``box`` in a ``frame_size`` (W, H) camera frame.

    >>> [round(g, 4) for g in gaze_toward((500, 100, 100, 100), (640, 480))]  # on the camera's right, high
    [-0.575, -0.1875]
    """
    x, y, w, h = (float(v) for v in box)
    fw, fh = frame_size
    u = (x + w / 2) / fw * 2 - 1
    v = (y + h / 2) / fh * 2 - 1
    u, v = min(1.0, max(-1.0, u)), min(1.0, max(-1.0, v))
    gx = (config.gain_x if config.mirror else -config.gain_x) * u
    return (gx + 0.0, config.gain_y * v + 0.0)


def file_fps(camera) -> float | None:
    """The frame rate a video file given as the camera declares (1-240 fps), or None (a camera, or no rate)."""
    if not getattr(camera, "is_file", False):
        return None
    cap = getattr(camera, "_cap", None)
    try:
        import cv2

        fps = float(cap.get(cv2.CAP_PROP_FPS)) if cap is not None else 0.0
    except Exception:  # noqa: BLE001 - a stand-in capture without get()
        fps = 0.0
    return fps if math.isfinite(fps) and 1.0 <= fps <= 240.0 else None


class FilePace:
    """Frames of a video file to skip so that it plays in real time, however slow its reader.

    Parameters
    ----------
    fps : float or None
        The file's frame rate; None (a camera): nothing is ever skipped.
    clock : callable
        Seconds, monotonic; the first :meth:`due` starts the file's time.
    """

    def __init__(self, fps: float | None, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.fps = fps
        self._clock = clock
        self._t_start: float | None = None

    def due(self, frames_read: int) -> int:
        """How many frames to grab unseen before the next read, ``frames_read`` being read so far."""
        if self.fps is None:
            return 0
        now = self._clock()
        if self._t_start is None:
            self._t_start = now
        return max(0, int((now - self._t_start) * self.fps) - frames_read - 1)


class VisitorTracker:
    """Finds the visitor's face in a camera's frames and says where to look.

    Parameters
    ----------
    camera : Camera
    config : LookConfig, optional
    detect : callable, optional
        ``detect(image) -> list of FaceBox`` (largest first);
        ``facemap.mapping.detect_mesh.detect_faces`` by default.
    clock : callable returning float
        Monotonic seconds (``target`` forgets a visitor ``lost_after_s`` after
        the last sighting on this clock).
    """

    def __init__(self, camera: Camera, *, config: LookConfig | None = None, detect: Callable | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.camera = camera
        self.config = config or LookConfig()
        if detect is None:
            from ..mapping.detect_mesh import detect_faces as detect
        self._detect = detect
        self._clock = clock
        self._lock = threading.Lock()
        self._last: Visitor | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.frames = 0
        self.errors = 0
        self._pace = FilePace(file_fps(camera), clock=clock)

    def update(self, frame: np.ndarray | None = None) -> Visitor | None:
        """Look at one frame (the camera's next by default); the visitor in it, or None.

        Parameters
        ----------
        frame : ndarray of shape (H, W, 3), uint8 BGR, optional
        """
        if frame is None:
            frame = self.camera.grab()
        h, w = frame.shape[:2]
        # Faces under about a twelfth of the frame are too far away to be talking to the kiosk,
        # and skipping them keeps BlazeFace to a few windows.
        faces = self._detect(frame, min_score=self.config.min_score, min_eye_distance=max(40.0, max(h, w) / 12))
        now = self._clock()
        self.frames += 1
        if not faces:
            return None
        f = faces[0]
        vis = Visitor(tuple(float(v) for v in f.box), gaze_toward(f.box, (w, h), self.config), now)
        with self._lock:
            self._last = vis
        return vis

    def target(self) -> tuple[float, float] | None:
        """The gaze toward the visitor seen last, or None when nobody was seen for ``lost_after_s``."""
        with self._lock:
            v = self._last
        if v is None or self._clock() - v.t > self.config.lost_after_s:
            return None
        return v.gaze

    def start(self) -> "VisitorTracker":
        """Track on a daemon thread every ``period_s`` until ``close``."""

        def run() -> None:
            while not self._stop.is_set():
                t0 = time.monotonic()
                try:
                    for _ in range(self._pace.due(self.camera.frames_read)):
                        self.camera.grab()
                    self.update()
                except Exception as e:  # noqa: BLE001 - a bad frame must not end the kiosk
                    self.errors += 1
                    if self.errors in (1, 100):
                        print(f"facemap: warning: visitor tracking: {e}", file=sys.stderr, flush=True)
                self._stop.wait(max(0.0, self.config.period_s - (time.monotonic() - t0)))

        self._thread = threading.Thread(target=run, name="kiosk-visitor", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
