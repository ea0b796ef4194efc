"""Render an animated face to an MP4 file: the frame index is the clock.

Frame ``i`` shows the controls at ``t = round(i * 1000 / fps)`` ms (sampled from
the control track), posed by the rig on the fitted wireframe and drawn by the
offscreen renderer; ``facemap.video.export`` encodes the frames with the speech.
"""

from __future__ import annotations

import os
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .export import frame_count, write_mp4
from ..store.fitfile import Fit


@dataclass(frozen=True)
class VideoSettings:
    """How to render a video.

    Attributes
    ----------
    fps : float
        Frames per second, 1-120.
    size : (int, int) or None
        Output (W, H), even numbers, at most 3840 x 2160; None keeps the photo's
        size (rounded down to even, scaled to fit 1920 x 1080).
    msaa : int
        Multisampling, 0 or 4.
    encoder_threads : int
        x264 threads, 1-16.  One by default: measured on two cores
        (``bench/speak.py``), the renderer's thread and llvmpipe's take the
        other core, and a second encoder thread only makes them wait.
    """

    fps: float = 30.0
    size: tuple[int, int] | None = None
    msaa: int = 0
    encoder_threads: int = 1

    def __post_init__(self) -> None:
        if not (1 <= self.fps <= 120):
            raise ValueError(f"fps must be 1-120, got {self.fps}")
        if self.size is not None:
            w, h = self.size
            if w < 16 or h < 16 or w > 3840 or h > 2160 or w % 2 or h % 2:
                raise ValueError(f"size must be even and between 16x16 and 3840x2160, got {w}x{h}")
        if self.msaa not in (0, 4):
            raise ValueError(f"msaa must be 0 or 4, got {self.msaa}")
        if not (isinstance(self.encoder_threads, int) and 1 <= self.encoder_threads <= 16):
            raise ValueError(f"encoder_threads must be an integer 1-16, got {self.encoder_threads!r}")


def output_size(fit: Fit, size: tuple[int, int] | None, limit: tuple[int, int] = (1920, 1080)) -> tuple[int, int]:
    """The video size for a photo: ``size`` or the photo's, fitted inside ``limit``, even."""
    if size is not None:
        return size
    w, h = fit.width, fit.height
    s = min(1.0, limit[0] / w, limit[1] / h)
    return max(16, int(w * s) // 2 * 2), max(16, int(h * s) // 2 * 2)


@dataclass
class RenderTimes:
    """Where the time of a video went.

    Attributes
    ----------
    setup : float
        Seconds to pose the track and bring up the renderer.
    render : float
        Seconds drawing, reading back and converting frames (the caller's thread).
    encode_wait : float
        Seconds the caller waited for the encoder (its queue full).
    encoder_cpu : float
        CPU seconds the encoder (ffmpeg) used.
    frames : int
    pixels : int
        Pixels drawn and read back (the dirty rectangles' total area).
    """

    setup: float = 0.0
    render: float = 0.0
    encode_wait: float = 0.0
    encoder_cpu: float = 0.0
    frames: int = 0
    pixels: int = 0


#: Frames queued between the renderer and the encoder's writer thread.
ENCODER_QUEUE = 4


def render_video(path: str | os.PathLike, photo_bgr: np.ndarray, fit: Fit, track, *, duration_ms: float,
                 audio: np.ndarray | None = None, sample_rate: int | None = None,
                 settings: VideoSettings = VideoSettings(), progress: Callable[[int, int], None] | None = None,
                 times: RenderTimes | None = None, context=None, rig=None, renderer=None,
                 detail: np.ndarray | None = None) -> Path:
    """Render ``track`` (a ``facemap.speech.ControlTrack``) on the fitted face to ``path``.

    Frames are drawn and read back only inside the rectangle that differs from
    the rest frame (:mod:`render.frames`), converted to 4:2:0 there, and
    handed through a short queue to a writer thread feeding the encoder, so
    drawing the next frame overlaps encoding this one.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
        The photo the fit belongs to.
    fit : Fit
    track : ControlTrack
        ``sample(t_ms) -> (C,)`` controls.
    duration_ms : float
        Length of the video; ``ceil(duration_ms * fps / 1000)`` frames.  For a
        video at rest at both ends, make the track with
        ``facemap.speech.rest.rest_ends`` and pass its ``duration_ms`` (and the
        audio through ``pad_audio``).
    audio, sample_rate : optional mono int16 speech and its rate.
    progress : callable(done, total), optional
    times : RenderTimes, optional
        Filled with where the time went.
    context : render.context.GLContext, optional
        Draw with this context (kept open) instead of making one.
    rig : facemap.rig.Rig, optional
        The rig of ``fit.wireframe``, if already made (setting one up costs
        seconds; a batch worker makes one per face); default the stored rig of
        this wireframe, or a new one (:func:`facemap.rig.cache.cached_rig`).
    renderer : render.offscreen.OffscreenRenderer, optional
        Draw with this renderer (kept open), made by :func:`open_renderer` for
        this photo, fit and ``settings``: its programs are compiled and its
        textures uploaded already (a batch worker keeps one per face and
        size); default a new one.
    detail : ndarray of shape (F, K, 2), optional
        A shape detail per video frame (``Rig.pose_many``'s ``detail``), e.g.
        a tracked performance's ``ControlFrames.detail`` at its own fps; a
        video longer than F frames holds the last row.
    """
    from render.frames import DamagedFrames

    from ..rig.cache import cached_rig

    t_setup = time.perf_counter()
    size = output_size(fit, settings.size)
    n = frame_count(duration_ms, settings.fps)
    # Whole milliseconds, as ``facemap.speech.frame_times`` places a track's
    # frames: frame i shows exactly the track's sample i, no interpolation.
    t_ms = np.round(np.arange(n) * (1000.0 / settings.fps))
    controls = np.stack([track.sample(t) for t in t_ms]).astype(np.float32)
    if rig is None:
        rig = cached_rig(fit.wireframe)
    if detail is None:
        nodes = rig.pose_many(controls)
    else:
        rows = np.minimum(np.arange(n), len(detail) - 1)
        nodes = rig.pose_many(controls, detail=np.asarray(detail, np.float32)[rows])
    stats = times if times is not None else RenderTimes()

    if renderer is not None:
        if tuple(renderer.size) != tuple(size) or renderer.msaa != settings.msaa:
            raise ValueError(f"the renderer draws {renderer.size[0]}x{renderer.size[1]} msaa {renderer.msaa}, "
                             f"the video is {size[0]}x{size[1]} msaa {settings.msaa}")
        drawing = nullcontext(renderer)
    else:
        drawing = open_renderer(photo_bgr, fit, size, settings.msaa, context=context)
    with drawing as r:
        # the writer may hold up to queue + 1 frames while the next is drawn into another buffer
        source = DamagedFrames(r, pixel_format="yuv420p", buffers=ENCODER_QUEUE + 2)
        stats.setup += time.perf_counter() - t_setup

        def frames():
            made = source.render_many(nodes)  # each frame rasterises while the one before is handed on
            for _ in range(n):
                t0 = time.perf_counter()
                f = next(made)
                stats.render += time.perf_counter() - t0
                stats.frames += 1
                yield f

        enc: dict = {}
        out = write_mp4(path, frames(), fps=settings.fps, size=size, n_frames=n, audio=audio,
                        sample_rate=sample_rate, queue=ENCODER_QUEUE, stats=enc, threads=settings.encoder_threads,
                        progress=(lambda k: progress(k, n)) if progress else None)
        stats.encode_wait += enc.get("wait_s", 0.0)
        stats.encoder_cpu += enc.get("encoder_cpu_s", 0.0)
        stats.pixels += source.pixels_drawn
        return out


def open_renderer(photo_bgr: np.ndarray, fit: Fit, size: tuple[int, int], msaa: int = 0, *, context=None):
    """The offscreen renderer :func:`render_video` draws ``fit`` with at ``size`` (W, H); close it when done.

    Without ``context`` it makes its own, with llvmpipe rasterising in the
    drawing thread (:func:`render.context.rasterise_in_calling_thread`).
    """
    from render.offscreen import OffscreenRenderer

    from ..mapping.iris import irises_for

    if context is None:
        from render.context import rasterise_in_calling_thread

        rasterise_in_calling_thread()
    return OffscreenRenderer(photo_bgr, fit.wireframe, size=size, msaa=msaa, context=context,
                             irises=irises_for(photo_bgr, fit.wireframe))
