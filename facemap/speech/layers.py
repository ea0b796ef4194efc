"""The live face's frame from its layers: the idle face, the utterance on top, the fade after it.

The kiosk draws the idle face (blinks, sway and gaze from :func:`facemap.speech.alive.add_alive`,
in chunks on the session's time: :class:`facemap.live.kiosk.Ambient`) and, while it speaks, the
current utterance's track on top: the utterance's mouth as it is, the rest of its face
(expressions, gaze tags, speech motion; not its blinks) as offsets from neutral added to the idle
face, then every control clipped to its range.  When an utterance ends, those offsets ramp out
with a cosine over ``fade_ms`` rather than jump back.

:func:`compose_controls` is that one step, arrays in and arrays out, used by
``KioskSession.tick``; ``composeControls`` in ``facemap/web/player.js`` (the kiosk's page) is its
mirror, run against it in a real browser by ``tests/test_alive_browser.py``.  The arithmetic is
float32 throughout (each sum and product rounded to float32, as the JavaScript does with
``Math.fround``), so the two agree to the last bit but for ``cos`` (see :func:`fade_weight`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..rig.control import CONTROL_NAMES, CONTROLS
from .visemes import MOUTH_INDEX

__all__ = ["ControlLayers", "compose_controls", "fade_offsets", "fade_weight"]


@dataclass(frozen=True, eq=False)
class ControlLayers:
    """Which controls an utterance replaces and which it adds to the idle face.

    Attributes
    ----------
    neutral, lo, hi : ndarray of shape (C,), float32
        Each control's rest value and range.
    mouth : ndarray of shape (M,), intp
        The controls the utterance sets as they are.
    body : ndarray of shape (B,), intp
        The controls it adds its offset from neutral to (disjoint from ``mouth``).
    """

    neutral: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    mouth: np.ndarray
    body: np.ndarray

    def __post_init__(self) -> None:
        c = self.neutral.shape
        if len(c) != 1 or self.lo.shape != c or self.hi.shape != c:
            raise ValueError(f"neutral, lo and hi must be (C,) alike, got {self.neutral.shape}, "
                             f"{self.lo.shape}, {self.hi.shape}")
        for name in ("mouth", "body"):
            idx = getattr(self, name)
            if idx.ndim != 1 or (idx.size and (idx.min() < 0 or idx.max() >= c[0])):
                raise ValueError(f"{name} must be (K,) indices into the {c[0]} controls")
        if np.intersect1d(self.mouth, self.body).size:
            raise ValueError("mouth and body controls must be disjoint")

    @classmethod
    def kiosk(cls) -> "ControlLayers":
        """The kiosk's layers: the mouth controls replaced, all others but the blinks added
        (the blinks stay the idle face's: an utterance's track has none)."""
        names = list(CONTROL_NAMES)
        body = np.ones(len(names), bool)
        body[MOUTH_INDEX] = False
        body[[names.index("blink_l"), names.index("blink_r")]] = False
        vals = np.array(list(CONTROLS.values()), np.float32)
        return cls(neutral=vals[:, 0].copy(), lo=vals[:, 1].copy(), hi=vals[:, 2].copy(),
                   mouth=np.asarray(MOUTH_INDEX, np.intp), body=np.flatnonzero(body).astype(np.intp))


def fade_weight(elapsed_ms: float, fade_ms: float) -> float:
    """Weight of the last utterance's offsets ``elapsed_ms`` after it ended: 1 down to 0 by a cosine.

    ``1 - (0.5 - 0.5 cos(pi x))`` with ``x = elapsed_ms / fade_ms`` clipped to [0, 1], so exactly
    0 from ``fade_ms`` on.  Double precision (``Math.cos`` and ``math.cos`` may differ by an ulp,
    the one place the browser's frame may differ from this one, by about 1e-7 after rounding).
    """
    if not fade_ms > 0:
        raise ValueError(f"fade_ms must be > 0, got {fade_ms}")
    x = min(1.0, max(0.0, float(elapsed_ms) / float(fade_ms)))
    return 1.0 - (0.5 - 0.5 * math.cos(math.pi * x))


def fade_offsets(utterance: np.ndarray, layers: ControlLayers) -> np.ndarray:
    """What an utterance adds to the idle face at its last frame: (B,) float32, ``utterance[body] - neutral[body]``."""
    u = np.asarray(utterance, np.float32)
    return (u[layers.body] - layers.neutral[layers.body]).astype(np.float32)


def compose_controls(idle: np.ndarray, layers: ControlLayers, *, utterance: np.ndarray | None = None,
                     fade: np.ndarray | None = None, fade_w: float = 0.0) -> np.ndarray:
    """The controls of one frame from the idle face and what speaks on top of it.

    Parameters
    ----------
    idle : ndarray of shape (C,)
        The idle face's controls this frame (the ambient chunk, its gaze adjusted).
    layers : ControlLayers
    utterance : ndarray of shape (C,), optional
        The current utterance's controls at its own time; None between utterances.
    fade : ndarray of shape (B,), optional
        The last utterance's :func:`fade_offsets`, used only without ``utterance``.
    fade_w : float
        Their weight, :func:`fade_weight`; 0 (or no ``fade``): the idle face alone.

    Returns
    -------
    ndarray of shape (C,), float32
        A new array: ``idle`` with the utterance's mouth (``layers.mouth``) as it is and
        its body offsets (or ``fade_w * fade``) added at ``layers.body``, clipped to
        ``[lo, hi]``; with neither, ``idle`` as it is (not clipped).
    """
    c = np.array(idle, np.float32)
    body = layers.body
    if utterance is not None:
        u = np.asarray(utterance, np.float32)
        c[layers.mouth] = u[layers.mouth]
        c[body] = c[body] + (u[body] - layers.neutral[body])
    elif fade is not None and fade_w > 0:
        c[body] = c[body] + np.float32(fade_w) * np.asarray(fade, np.float32)
    else:
        return c
    return np.clip(c, layers.lo, layers.hi)
