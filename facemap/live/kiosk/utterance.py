"""An utterance in the kiosk's queue, its states, and what the session hands the render loop per frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...rig.control import CONTROL_NAMES


#: Utterance states, in the order an utterance goes through them.
STATES = ("queued", "synthesizing", "ready", "speaking", "done", "stopped", "cancelled", "failed")
_PENDING = ("queued", "synthesizing", "ready")
# Seconds to hand the eyes from the idle gaze to the visitor and back.
_LOOK_BLEND_S = 0.3


_BLINKS = (CONTROL_NAMES.index("blink_l"), CONTROL_NAMES.index("blink_r"))  # the lids, as an index: list(_BLINKS)


# ---------------------------------------------------------------- utterance


@dataclass(eq=False)
class _Utterance:
    """One text through the kiosk (mutable, guarded by the session lock)."""

    id: str
    text: str
    voice: str
    rate: int
    source: str
    t_request: float  # time.monotonic() stamps for latency figures
    state: str = "queued"
    error: str | None = None
    speech: object = None
    track: object = None
    playback: object = None
    t_ready: float | None = None
    t_start: float | None = None  # session time its sample 0 was heard
    t_first_move: float | None = None
    t_end: float | None = None
    duration_ms: int | None = None
    audio_kind: str | None = None  # "audio" (a device played it) or "wall"
    first_sample_time: float | None = None  # time.monotonic() its sample 0 reached the DAC
    recorded: bool = False

    def release(self) -> None:
        """Drop the samples and the track once said (a kiosk runs for days; the history stays small)."""
        pb = self.playback
        if pb is not None:
            self.audio_kind = getattr(pb, "kind", None)
            self.first_sample_time = getattr(pb, "first_sample_time", None)
        self.speech = self.track = self.playback = None

    def as_dict(self) -> dict:
        d = {"id": self.id, "state": self.state, "text": self.text if len(self.text) <= 80 else self.text[:77] + "...",
             "voice": self.voice, "source": self.source}
        if self.error:
            d["error"] = self.error
        if self.duration_ms is not None:
            d["duration_ms"] = self.duration_ms
        lat = self.latencies()
        if lat:
            d["latency_ms"] = lat
        return d

    def latencies(self) -> dict:
        out = {}
        if self.t_ready is not None:
            out["ready"] = round((self.t_ready - self.t_request) * 1000, 1)
        pb = self.playback
        first, kind = (pb.first_sample_time, pb.kind) if pb is not None else (self.first_sample_time, self.audio_kind)
        if first is not None and kind == "audio":
            out["first_sample"] = round((first - self.t_request) * 1000, 1)
        if self.t_first_move is not None:
            out["first_move"] = round((self.t_first_move - self.t_request) * 1000, 1)
        return out


@dataclass(frozen=True, eq=False)
class FrameState:
    """What one ``tick`` decided to draw.

    Attributes
    ----------
    t : float
        Session time, seconds.
    nodes : ndarray of shape (N, 2), float32
        Node positions, image pixels of the current face.
    controls : ndarray of shape (C,), float32
    utterance : str or None
        Id of the utterance being spoken.
    utterance_t : float or None
        Its playback clock, seconds (what the mouth was posed for).
    face : int
        Index of the face (photo + fit) drawn; changes on a camera refit.
    settling : bool
        The last utterance's expressions and motion are still ramping out
        (not yet the idle face).
    idle_controls : ndarray of shape (C,), float32, optional
        The idle face's controls of this frame (ambient, gaze), without what
        the utterance adds: what a rest frame in its place shows.
    """

    t: float
    nodes: np.ndarray
    controls: np.ndarray
    utterance: str | None = None
    utterance_t: float | None = None
    face: int = 0
    settling: bool = False
    idle_controls: np.ndarray | None = None
