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
"""

from __future__ import annotations

import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import FacemapError, FeatureError, ImageError, NoFaceFound

__all__ = ["CameraError", "CameraConfig", "parse_source", "Camera", "LiveFace"]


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
            except FacemapError as e:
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
