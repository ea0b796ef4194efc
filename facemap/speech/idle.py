"""Idle head motion: slight, smooth, seeded sway so a still face looks alive.

Each of ``head_dx``, ``head_dy`` and ``head_roll`` is a sum of a few slow
sinusoids (0.05-0.5 Hz) with seeded random frequencies, phases and weights.
A sum of sines is smooth everywhere (no noise-texture seams), bounded by the
sum of its amplitudes, a pure function of time (any frame can be computed
alone, in any order), and with incommensurate frequencies it never visibly
repeats.
"""

from __future__ import annotations

import numpy as np

from .track import ControlTrack

__all__ = ["idle_motion", "add_idle", "IDLE_AMPLITUDE"]

#: Largest excursion of each idle control: eye distances for head_dx/head_dy,
#: degrees for head_roll.  "Slight": about 1 % of the eye distance, 1.5 deg.
IDLE_AMPLITUDE: dict[str, float] = {"head_dx": 0.012, "head_dy": 0.008, "head_roll": 1.5}
_N_SINES = 3
_FREQ_HZ = (0.05, 0.5)


def idle_motion(times: np.ndarray, *, seed: int = 0, scale: float = 1.0) -> dict[str, np.ndarray]:
    """Idle head offsets at ``times``.

    Parameters
    ----------
    times : array_like of shape (F,)
        Milliseconds.
    seed : int
        Same seed, same motion.
    scale : float
        Multiplies ``IDLE_AMPLITUDE`` (0 = still).

    Returns
    -------
    dict of str to ndarray of shape (F,), float32
        ``head_dx``, ``head_dy`` (eye distances) and ``head_roll`` (degrees);
        each ``|value| <= scale * IDLE_AMPLITUDE[name]``.
    """
    if scale < 0:
        raise ValueError(f"scale must be >= 0, got {scale}")
    t = np.asarray(times, dtype=np.float64) / 1000.0
    rng = np.random.default_rng(seed)
    out: dict[str, np.ndarray] = {}
    for name, amp in IDLE_AMPLITUDE.items():
        freq = rng.uniform(*_FREQ_HZ, size=_N_SINES)
        phase = rng.uniform(0.0, 2.0 * np.pi, size=_N_SINES)
        w = rng.uniform(0.5, 1.0, size=_N_SINES)
        w = w / w.sum()  # weights sum to 1, so the bound is exactly amp
        x = (w[None, :] * np.sin(2.0 * np.pi * freq[None, :] * t[:, None] + phase[None, :])).sum(axis=1)
        out[name] = (scale * amp * x).astype(np.float32)
    return out


def add_idle(track: ControlTrack, *, seed: int = 0, scale: float = 1.0, offset: int = 0) -> ControlTrack:
    """Add idle head motion to ``track``'s head_dx, head_dy and head_roll.

    Parameters
    ----------
    track : ControlTrack
    seed : int
    scale : float
        See ``idle_motion``.
    offset : int
        Milliseconds added to ``track``'s times before evaluating the motion
        (a piece of a longer run: the kiosk's idle chunks).

    Returns
    -------
    ControlTrack
    """
    motion = idle_motion(track.times + int(offset) if offset else track.times, seed=seed, scale=scale)
    return track.with_columns(**{k: track.column(k) + v for k, v in motion.items()})
