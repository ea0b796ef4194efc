"""Drive a fitted face with a tracked performance: the pieces ``facemap puppet`` is made of.

References
----------
Kartynnik et al. 2019 (Face Mesh tracking); Umeyama 1991 (head similarity);
Casiez, Roussel & Vogel, CHI 2012 (One Euro filter): see
:mod:`facemap.track.tracker` and :mod:`facemap.track.retarget`.
"""

from __future__ import annotations

import numpy as np

from .retarget import Calibration, RetargetConfig, face_calibration, retarget_detailed
from .tracker import DriverTrack
from .trackfile import ControlFrames

__all__ = ["drive", "face_calibration"]


def drive(rig, driver: DriverTrack, *, config: RetargetConfig | None = None,
          calibration: Calibration | None = None) -> ControlFrames:
    """The control frames of a driver's performance on a rig, one per driver frame, at its fps.

    Raises
    ------
    facemap.track.DriverError
        The driver's fps is outside 1-120, or its neutral frame has no face.
    """
    from .tracker import DriverError

    if not 1 <= driver.fps <= 120:
        raise DriverError(f"the driver's frame rate {driver.fps:g} fps is outside 1-120")
    cfg = config or RetargetConfig()
    values, detail = retarget_detailed(rig, driver, cfg, calibration=calibration)
    return ControlFrames(fps=driver.fps, values=values, detail=detail if cfg.detail else None)


def count_frames(path) -> int:
    """Frames OpenCV decodes from a video file (grabbed, not converted), ``DriverError`` if none."""
    from pathlib import Path

    import cv2

    from .tracker import DriverError

    if not Path(path).is_file():
        raise DriverError(f"{path}: no such driver video")
    cap = cv2.VideoCapture(str(path))
    n = 0
    try:
        while cap.isOpened() and cap.grab():
            n += 1
    finally:
        cap.release()
    if n == 0:
        raise DriverError(f"{path}: the driver video has no frame OpenCV can decode (corrupt?)")
    return n


class TrackAhead:
    """Tracks a driver video's frames on threads of their own, ahead of whoever consumes them.

    Start it early (fitting and calibrating the face then overlap the
    tracking); :meth:`get` hands out the frames' ``TrackedFrame`` (or None:
    no face) in order; :meth:`close` stops the threads.  With gaze on, the
    tracking is a two-stage pipeline: one thread decodes and runs the mesh
    (frame ``i + 1``'s crop needs only frame ``i``'s landmarks), a second runs
    the iris net on frame ``i`` meanwhile; the two nets take about as long,
    so on two cores the pair keeps up with twice the rate one thread would.

    Parameters
    ----------
    driver_path : str or Path
    n_frames : int
        Frames to track from the start.
    ahead : int
        Most frames tracked and not yet taken.
    config : TrackerConfig, optional
    """

    _END = object()

    def __init__(self, driver_path, n_frames: int, *, ahead: int = 64, config=None) -> None:
        import queue
        import threading

        from .tracker import Tracker

        self.path, self.n_frames, self.config = driver_path, int(n_frames), config
        self._tracker = Tracker(config)
        self._q: queue.Queue = queue.Queue(maxsize=ahead)
        self._mid: queue.Queue = queue.Queue(maxsize=8)  # mesh done, iris to do
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._run, name="puppet-track", daemon=True)]
        if self._tracker.config.gaze:
            self._threads.append(threading.Thread(target=self._run_gaze, name="puppet-gaze", daemon=True))
        for t in self._threads:
            t.start()

    def _run(self) -> None:
        from .tracker import read_video_frames

        split = len(self._threads) > 1
        out = self._mid if split else self._q
        try:
            for frame in read_video_frames(self.path, max_frames=self.n_frames):
                if self._stop.is_set():
                    return
                if split:
                    out.put((frame, self._tracker.step(frame, gaze=False)))
                else:
                    out.put(self._tracker.step(frame))
        except BaseException as e:  # noqa: BLE001 - handed to the consumer, which raises it
            out.put(e)
        finally:
            out.put(self._END)

    def _run_gaze(self) -> None:
        while True:
            item = self._mid.get()
            if item is self._END or isinstance(item, BaseException):
                self._q.put(item)
                if item is not self._END:
                    self._q.put(self._END)
                return
            if self._stop.is_set():
                continue  # drain, so the first stage is never left blocked
            frame, t = item
            try:
                self._q.put(self._tracker.with_gaze(frame, t))
            except BaseException as e:  # noqa: BLE001 - handed to the consumer, which raises it
                self._q.put(e)
                self._q.put(self._END)
                self._stop.set()

    def get(self, i: int):
        """The next frame's ``TrackedFrame`` or None (frame ``i``, for the messages)."""
        from .tracker import DriverError

        t = self._q.get()
        if t is self._END:
            self._q.put(self._END)
            raise DriverError(f"{self.path}: ended after {i} of its {self.n_frames} frames")
        if isinstance(t, BaseException):
            raise t
        return t

    def close(self) -> None:
        import queue

        self._stop.set()
        while any(t.is_alive() for t in self._threads):  # unblock a stage waiting on a full queue
            for q in (self._q, self._mid):
                try:
                    q.get(timeout=0.02)
                except queue.Empty:
                    pass
        for t in self._threads:
            t.join()


def render_driven(path, photo_bgr: np.ndarray, fit, rig, tracked: TrackAhead, *, fps: float,
                  config: RetargetConfig | None = None, calibration: Calibration | None = None,
                  audio: np.ndarray | None = None, sample_rate: int | None = None, settings=None,
                  progress=None) -> tuple[ControlFrames, int]:
    """Retarget and render a driver as it is tracked: frame i is drawn as soon as it is tracked.

    ``tracked`` tracks the driver's frames on its own thread (the tracker's
    nets and the rasteriser then share the cores); each frame's controls come
    from :class:`facemap.track.live.LivePuppet` with ``hold_lost=True``, which
    gives what :func:`drive` gives for the whole video (its filter is
    causal).  The video is written as by :func:`facemap.video.render_video`
    (dirty rectangles, I420, a writer thread), atomically.

    Parameters
    ----------
    path : str or Path
        The video to write.
    photo_bgr, fit, rig
        The face (its rig already made).
    tracked : TrackAhead
        The driver being tracked; its ``n_frames`` frames are drawn.
    fps : float
        The driver's frame rate (1-120).
    config, calibration : optional
        As for :func:`drive`; ``config.neutral_frame`` must be 0.
    audio, sample_rate : optional
        Mono int16 sound and its rate, muxed from frame 0.
    settings : facemap.video.VideoSettings, optional
        Its ``fps`` must equal the driver's.
    progress : callable(done, total), optional

    Returns
    -------
    (ControlFrames, int)
        The control track shown, and the frames in which no face was seen.

    Raises
    ------
    facemap.track.DriverError
        No face in the driver's first frame (nothing is written).
    """
    from render.context import rasterise_in_calling_thread
    from render.frames import DamagedFrames
    from render.offscreen import OffscreenRenderer

    from ..video.export import write_mp4
    from ..video import VideoSettings, output_size
    from ..video.frames import ENCODER_QUEUE
    from .live import LivePuppet
    from .tracker import DriverError

    cfg = config or RetargetConfig()
    if cfg.neutral_frame != 0:
        raise ValueError("render_driven takes the neutral from frame 0; use drive() for another")
    settings = settings or VideoSettings(fps=fps)
    if abs(settings.fps - fps) > 1e-9:
        raise ValueError(f"settings.fps {settings.fps} differs from the driver's {fps}")
    n = tracked.n_frames
    puppet = LivePuppet(rig, fps, cfg, calibration, hold_lost=True)
    rows: list[np.ndarray] = []
    details: list[np.ndarray] = []
    lost = 0
    first = tracked.get(0)  # before anything is written: a driver without a face fails here
    if first is None:
        raise DriverError(f"{tracked.path}: no face in the first frame (the driver's neutral); "
                          "start the video on a frontal face")
    size = output_size(fit, settings.size)
    rasterise_in_calling_thread()
    with OffscreenRenderer(photo_bgr, fit.wireframe, size=size, msaa=settings.msaa) as r:
        source = DamagedFrames(r, pixel_format="yuv420p", buffers=ENCODER_QUEUE + 2)

        def frames():
            nonlocal lost
            for i in range(n):
                t = first if i == 0 else tracked.get(i)
                lost += t is None
                c = puppet.update(t)
                rows.append(c.copy())
                details.append(puppet.detail)
                yield source.render(puppet.nodes())

        write_mp4(path, frames(), fps=fps, size=size, n_frames=n, audio=audio, sample_rate=sample_rate,
                  queue=ENCODER_QUEUE, threads=settings.encoder_threads,
                  progress=(lambda k: progress(k, n)) if progress else None)
    return ControlFrames(fps=fps, values=np.stack(rows), detail=np.stack(details) if cfg.detail else None), lost
