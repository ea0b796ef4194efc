"""Ambient motion: the idle face between and during utterances, on the session's own time."""

from __future__ import annotations

import threading

import numpy as np

from ...rig.control import neutral
from ...speech.track import ControlTrack


# ------------------------------------------------------------------ ambient


class Ambient:
    """Idle controls (blinks, head sway) at any session time, in seconds.

    ``facemap.speech.alive.add_alive`` runs over a silent track in chunks of
    ``chunk_s``: each chunk gets its own blink and gaze schedules (seeded by
    seed + 7919 x chunk number), and the sway is ``idle_motion`` evaluated at
    absolute session time (``time_offset``), so it is continuous across
    chunks and never repeats.

    Parameters
    ----------
    seed : int
    chunk_s : float
        Chunk length, seconds.
    step_ms : int
        Sampling step of each chunk's track, ms.
    enabled : bool
        False: always the neutral controls.
    motion : str or None
        ``facemap.speech.motion`` level: scales the sway and adds idle gaze
        (each chunk's gaze schedule starts and ends on the listener, so it
        is continuous across chunks).  None: sway only, as before.
    """

    def __init__(self, *, seed: int = 0, chunk_s: float = 60.0, step_ms: int = 20, enabled: bool = True,
                 motion: str | None = None) -> None:
        if not (np.isfinite(chunk_s) and 1.0 <= chunk_s <= 3600.0):
            raise ValueError(f"chunk_s must be 1-3600 seconds, got {chunk_s}")
        from ...speech.motion import MotionConfig

        self.motion = None if motion is None else MotionConfig(motion)
        self.seed = int(seed)
        self.chunk_ms = int(round(chunk_s * 1000))
        self.step_ms = int(step_ms)
        self.enabled = enabled
        self._cache: dict[int, ControlTrack] = {}
        self._lock = threading.Lock()
        self._neutral = neutral()

    def _chunk(self, k: int) -> ControlTrack:
        with self._lock:
            tr = self._cache.get(k)
            if tr is not None:
                return tr
        from ...speech import Phoneme, PhonemeTimeline, control_track
        from ...speech.alive import add_alive

        # The mouth at rest over the chunk, then the one idle-motion pass with nobody speaking:
        # blinks and gaze drawn afresh per chunk, the sway one curve on the session's time.
        tl = PhonemeTimeline.from_tuples([(0, self.chunk_ms, Phoneme.SIL)])
        tr = control_track(tl, step=self.step_ms, blinks=False, idle=False)
        tr = add_alive(tr, None, end=self.chunk_ms, seed=self.seed, schedule_seed=self.seed + 7919 * k,
                       time_offset=k * self.chunk_ms, motion=self.motion)
        with self._lock:
            self._cache[k] = tr
            for old in [c for c in self._cache if c < k - 1]:  # keep two chunks: memory stays flat
                del self._cache[old]
        return tr

    def prepare(self, t: float) -> None:
        """Compute the chunk after the one holding ``t`` ahead of time (off the render thread)."""
        if self.enabled:
            self._chunk(int(t * 1000) // self.chunk_ms + 1)

    def needs_prepare(self, t: float) -> bool:
        """Whether ``t`` is in the last 20 % of its chunk and the next one is not ready yet."""
        if not self.enabled:
            return False
        ms = max(0.0, t * 1000.0)
        k = int(ms // self.chunk_ms)
        return ms - k * self.chunk_ms > 0.8 * self.chunk_ms and (k + 1) not in self._cache

    def controls(self, t: float) -> np.ndarray:
        """Control vector (C,) float32 at session time ``t`` seconds (>= 0)."""
        if not self.enabled:
            return self._neutral.copy()
        ms = max(0.0, t * 1000.0)
        k = int(ms // self.chunk_ms)
        return self._chunk(k).sample(ms - k * self.chunk_ms)
