"""The kiosk's recorder: what was shown and said, rendered and muxed to MP4 at the end."""

from __future__ import annotations

import threading

import numpy as np

from ...rig.control import neutral
from ...face import Face
from .utterance import _BLINKS, FrameState


# ---------------------------------------------------------------- recorder


class Recorder:
    """Collects a session's frames (as node positions) and sound, writes an MP4 at the end.

    What a recording holds: what was shown, in wall-clock (session) time,
    from the first frame drawn to the last -- idle included: the face idling
    while the first line is synthesised, the pauses between lines.  Frame
    ``k`` shows the newest pose drawn at or before ``k / fps`` seconds after
    the first one; each utterance's sound is placed at the session time its
    first sample was heard.  So the recording lasts as long as the kiosk ran
    (``lead + floor(shown_s * fps) + 1 + tail`` frames), however fast the
    machine drew.

    It starts and ends with the face at rest (mouth closed, no utterance) for
    at least ``REST_FRAMES`` frames: ``finish`` (called by ``write``) puts
    rest frames before the first frame if speech began within the first
    ``REST_FRAMES`` (``lead``; the sound moves with them), and adds rest
    frames after the last one if it was not at rest (a kiosk stopped in the
    middle of a sentence; ``tail``).

    Parameters
    ----------
    fps : float
        Frame rate of the recording.
    sample_rate : int
        Rate of the recorded sound, Hz (segments at other rates are resampled).
    """

    #: Frames at rest at each end of a recording, at least.
    REST_FRAMES = 2

    def __init__(self, fps: float = 25.0, sample_rate: int = 22050) -> None:
        if not (np.isfinite(fps) and 1 <= fps <= 120):
            raise ValueError(f"record fps must be 1-120, got {fps}")
        self.fps = float(fps)
        self.sample_rate = int(sample_rate)
        # (face index, nodes (N, 2) or None: pose ``controls`` at write time, controls (C,), at rest,
        #  the idle face's controls (C,): what a rest frame copied from this one shows)
        self.frames: list[tuple[int, np.ndarray | None, np.ndarray, bool, np.ndarray]] = []
        self.segments: list[tuple[float, np.ndarray]] = []  # (session start s, int16 samples at sample_rate)
        self.first_t: float | None = None  # session time of the first frame drawn
        self.last_t: float | None = None  # ... and of the last
        self.lead = 0  # rest frames put before the first frame drawn (finish)
        self.tail = 0  # rest frames put after the last one (finish)
        self._lock = threading.Lock()

    @staticmethod
    def _rest_of(entry, *, eyes_open: bool = False) -> tuple:
        """The same frame as the idle face, mouth at rest (posed at write time); ``eyes_open``: lids up too."""
        from ...speech.visemes import MOUTH_INDEX

        face, _, _, _, base = entry
        c = base.copy()
        c[MOUTH_INDEX] = neutral()[MOUTH_INDEX]
        if eyes_open:
            c[list(_BLINKS)] = neutral()[list(_BLINKS)]
        return (face, None, c, True, c)

    @staticmethod
    def _settled(entry) -> bool:
        """At rest with the eyes open: how a recording may end."""
        return entry[3] and bool(np.all(np.abs(entry[2][list(_BLINKS)] - neutral()[list(_BLINKS)]) < 1e-3))

    def add_frame(self, fs: FrameState) -> None:
        """Record the frame drawn at session time ``fs.t`` (the idle face counts as at rest)."""
        c = np.asarray(fs.controls, np.float32)
        base = c if fs.idle_controls is None else np.asarray(fs.idle_controls, np.float32)
        entry = (fs.face, fs.nodes, c, fs.utterance is None and not fs.settling, base)
        with self._lock:
            if self.first_t is None:
                self.first_t = fs.t
            if self.last_t is not None and fs.t < self.last_t:
                return  # the session clock never runs back; ignore a stale draw
            self.last_t = fs.t
            k = self.lead + int(np.floor((fs.t - self.first_t) * self.fps + 1e-6))
            # Fixed rate: slots the loop skipped keep the pose shown then; extra draws in one slot: the first.
            while self.frames and len(self.frames) < k:
                self.frames.append(self.frames[-1])
            if len(self.frames) == k:
                self.frames.append(entry)

    def add_audio(self, t_start: float, samples: np.ndarray, sample_rate: int) -> None:
        a = np.asarray(samples, dtype=np.int16)
        if int(sample_rate) != self.sample_rate:
            from ...speech.audio import resample

            a = resample(a, int(sample_rate), self.sample_rate)
        with self._lock:
            self.segments.append((float(t_start), a))

    def finish(self) -> None:
        """Rest frames at both ends (see the class docstring); idempotent, ``write`` calls it."""
        n = self.REST_FRAMES
        with self._lock:
            if not self.frames:
                return
            head = next((i for i, f in enumerate(self.frames) if not f[3]), len(self.frames))
            if head < n:
                first_moving = self.frames[min(head, len(self.frames) - 1)]  # all at rest: a short recording
                self.frames[:0] = [self._rest_of(first_moving)] * (n - head)
                self.lead += n - head
            # It ends at rest with the eyes open (stopped mid-sentence or mid-blink: rest frames added).
            end = next((i for i, f in enumerate(reversed(self.frames)) if not self._settled(f)), len(self.frames))
            if end < n:
                self.frames.extend([self._rest_of(self.frames[-1], eyes_open=True)] * (n - end))
                self.tail += n - end

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    @property
    def shown_s(self) -> float:
        """Session seconds from the first frame drawn to the last (the recorder's own wall clock)."""
        return 0.0 if self.first_t is None else self.last_t - self.first_t

    def time_in_recording(self, t: float) -> float:
        """Where session time ``t`` (seconds) falls in the recording, seconds from its start."""
        return t - (self.first_t or 0.0) + self.lead / self.fps

    def audio(self) -> np.ndarray:
        """The recording's sound, int16 (S,), as long as its frames."""
        n = int(round(self.n_frames / self.fps * self.sample_rate))
        out = np.zeros(n, np.int32)
        for t0, a in self.segments:
            s = int(round(self.time_in_recording(t0) * self.sample_rate))
            if s < 0:  # heard before the first frame was drawn: keep what falls inside
                a, s = a[-s:], 0
            e = min(n, s + a.size)
            if e > s:
                out[s:e] += a[: e - s]
        return np.clip(out, -32768, 32767).astype(np.int16)

    def write(self, path, faces: list[Face], *, size: tuple[int, int], renderer_factory=None) -> "object":
        """Render the frames offscreen and write them with the sound to ``path`` (MP4).

        Parameters
        ----------
        faces : list of Face
            ``KioskSession.faces`` (frames name faces by index).
        size : (W, H)
            Video size, even numbers.
        renderer_factory : callable (photo, wireframe, size) -> renderer, optional
            Default ``render.offscreen.OffscreenRenderer``.
        """
        from ...video.export import write_mp4

        if not self.frames:
            raise ValueError("nothing was recorded (no frames were drawn)")
        self.finish()
        if renderer_factory is None:
            from render.offscreen import OffscreenRenderer

            def renderer_factory(photo, wf, size):
                from facemap.mapping.iris import irises_for

                return OffscreenRenderer(photo, wf, size=size, irises=irises_for(photo, wf))

        frames = list(self.frames)
        audio = self.audio()

        def gen():
            cache: dict[int, object] = {}
            try:
                for face_idx, nodes, c, *_ in frames:
                    r = cache.get(face_idx)
                    if r is None:
                        f = faces[face_idx]
                        r = cache[face_idx] = renderer_factory(f.photo, f.fit.wireframe, size)
                    yield r.render(nodes if nodes is not None else faces[face_idx].rig.pose(c))
            finally:
                for r in cache.values():
                    close = getattr(r, "close", None) or getattr(r, "release", None)
                    if close is not None:
                        close()

        return write_mp4(path, gen(), fps=self.fps, size=tuple(size), n_frames=len(frames), audio=audio,
                         sample_rate=self.sample_rate)
