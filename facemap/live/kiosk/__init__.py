"""Kiosk: a long-running talking head that says each text it is given, in order.

:mod:`.session` (:class:`KioskSession`, the utterance queue and its worker; the whole
behaviour, described there), :mod:`.utterance` (an utterance's states and the per-frame
:class:`FrameState`), :mod:`.ambient` (the idle face), :mod:`.recorder` (what was shown and
said, to MP4), :mod:`.loop` (the headless and window render loops), :mod:`.config`
(:class:`KioskConfig` and the errors).  The HTTP front end is :mod:`facemap.live.kiosk_http`.
"""

from __future__ import annotations

from .ambient import Ambient
from .config import BadRequest, KioskConfig, KioskError, QueueFull, TooLarge, Unavailable
from .loop import run_headless, run_window
from .recorder import Recorder
from .session import KioskSession
from .utterance import STATES, FrameState

__all__ = [
    "KioskConfig",
    "KioskError",
    "BadRequest",
    "TooLarge",
    "QueueFull",
    "Unavailable",
    "KioskSession",
    "Ambient",
    "FrameState",
    "Recorder",
    "run_headless",
    "run_window",
    "STATES",
]
