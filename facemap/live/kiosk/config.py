"""The kiosk's configuration and its errors (the HTTP layer maps them to status codes)."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ...errors import FacemapError

_VOICE_RE = re.compile(r"^[A-Za-z0-9_+./-]{1,64}$")


class KioskError(FacemapError):
    """A request the kiosk refuses; ``status`` is the HTTP status that says why."""

    status = 400


class BadRequest(KioskError):
    """Malformed: not JSON, no text, empty text, unknown voice (HTTP 400)."""

    status = 400


class TooLarge(KioskError):
    """Text or body over the limit (HTTP 413)."""

    status = 413


class QueueFull(KioskError):
    """Too many utterances waiting (HTTP 429)."""

    status = 429


class Unavailable(KioskError):
    """The session is shutting down (HTTP 503)."""

    status = 503


@dataclass(frozen=True)
class KioskConfig:
    """Limits and defaults of a kiosk session.

    Attributes
    ----------
    max_queue : int
        Utterances waiting (queued, synthesising or ready) before ``say`` refuses.
    max_text_chars : int
        Longest text accepted, characters (at most espeak's ``MAX_TEXT_CHARS``).
    voice : str
        Default espeak-ng voice.
    rate : int
        Speaking rate, words per minute.
    history : int
        Finished utterances remembered for ``status``.
    seed : int
        Seeds the idle motion and blinks.
    idle : bool
        Blink and sway (False: a still face, for tests).
    track_step_ms : int
        Control-track sampling step, ms (the renderer interpolates between samples).
    move_threshold : float
        Change of a mouth control that counts as "the mouth moved" (latency stamps).
    motion : str
        ``none``, ``subtle`` or ``lively`` (``facemap.speech.motion``):
        idle gaze, speech-driven nods, brows and turns; ``none`` also stops
        the idle sway.
    expression_ramp : int
        Time an inline tag's expression takes to come (and, after the
        utterance, to go), ms.
    """

    max_queue: int = 16
    max_text_chars: int = 1000
    voice: str = "en-us"
    rate: int = 175
    history: int = 256
    seed: int = 0
    idle: bool = True
    track_step_ms: int = 10
    move_threshold: float = 0.02
    motion: str = "subtle"
    expression_ramp: int = 250

    def __post_init__(self) -> None:
        from ...speech.tts import MAX_TEXT_CHARS, RATE_RANGE

        for name, lo, hi in (("max_queue", 1, 10000), ("max_text_chars", 1, MAX_TEXT_CHARS),
                             ("history", 1, 100000), ("track_step_ms", 1, 100)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"KioskConfig.{name} must be an integer {lo}-{hi}, got {v!r}")
        if not isinstance(self.voice, str) or not _VOICE_RE.match(self.voice):
            raise ValueError(f"KioskConfig.voice must be a voice name such as 'en-us', got {self.voice!r}")
        if isinstance(self.rate, bool) or not isinstance(self.rate, int) or not RATE_RANGE[0] <= self.rate <= RATE_RANGE[1]:
            raise ValueError(f"KioskConfig.rate must be {RATE_RANGE[0]}-{RATE_RANGE[1]} words per minute, got {self.rate!r}")
        if not (np.isfinite(self.move_threshold) and 0 < self.move_threshold < 1):
            raise ValueError(f"KioskConfig.move_threshold must be in (0, 1), got {self.move_threshold}")
        from ...speech.motion import MOTION_LEVELS

        if self.motion not in MOTION_LEVELS:
            raise ValueError(f"KioskConfig.motion must be one of {', '.join(MOTION_LEVELS)}, got {self.motion!r}")
        r = self.expression_ramp
        if isinstance(r, bool) or not isinstance(r, int) or not 0 <= r <= 10_000:
            raise ValueError(f"KioskConfig.expression_ramp must be 0-10000 ms, got {r!r}")
