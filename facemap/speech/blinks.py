"""Blinks: a seeded random schedule, and a pass that writes it into a track.

People blink about 15-20 times a minute at rest and a little less while
talking; a blink lasts 100-400 ms, the lid closing faster than it opens.  A
face that never blinks looks dead, one that blinks on a metronome looks
mechanical, so the onsets are random (a gamma renewal process, which is
what inter-blink intervals roughly follow) but seeded, so a render is
reproducible.

References
----------
.. [1] A. R. Bentivoglio et al., "Analysis of blink rate patterns in normal
   subjects", *Movement Disorders* 12(6), 1997, pp. 1028-1034.
.. [2] VanderWerf et al., "Eyelid movements: behavioral studies of blinking
   in humans under different stimulus conditions", *J. Neurophysiol.* 89,
   2003, pp. 2784-2796 (closing faster than opening).
.. [3] T. Nakano, S. Kitazawa, "Eyeblink entrainment at breakpoints of
   speech", *Exp. Brain Res.* 205, 2010, pp. 577-581 (speakers and listeners
   blink at pauses and phrase ends: ``pauses`` in ``blink_schedule``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Sequence

import numpy as np

from .timeline import Timed, Timeline
from .track import ControlTrack

__all__ = ["BlinkSchedule", "blink_schedule", "blink_curve", "add_blinks"]


@dataclass(frozen=True)
class BlinkSchedule(Timeline[float]):
    """Blinks as a timeline; each value is the peak lid closure (0-1]."""

    value_type: ClassVar[type] = float


# Shortest gap between the end of one blink and the start of the next; a
# refractory period keeps two blinks from fusing into a flutter.
_REFRACTORY_MS = 400
# Gamma shape of the intervals: 3 gives a coefficient of variation of 0.58,
# irregular but without the many very short gaps of a Poisson process.
_GAMMA_SHAPE = 3.0


def blink_schedule(
    end: int,
    *,
    start: int = 0,
    rate: float = 15.0,
    duration: tuple[int, int] = (100, 200),
    seed: int = 0,
    pauses: Sequence[int] = (),
    pause_prob: float = 0.0,
) -> BlinkSchedule:
    """Random but reproducible blink times over ``[start, end)``.

    Parameters
    ----------
    end : int
        End of the span, milliseconds.
    start : int
        Start of the span, milliseconds.
    rate : float
        Mean blinks per minute (default 15).
    duration : (int, int)
        Shortest and longest blink, milliseconds; each blink draws uniformly.
    seed : int
        Seed of the generator: the same seed gives the same schedule.
    pauses : sequence of int
        Times of pauses in speech, ms: each gets a blink starting 0-100 ms
        after it with chance ``pause_prob`` [3]_; the random blinks within
        the refractory time of such a blink are dropped.  Without pauses (or
        at ``pause_prob`` 0) the schedule is exactly the plain one.
    pause_prob : float
        0-1.

    Returns
    -------
    BlinkSchedule
        Blinks entirely inside the span, each with peak closure 1.0.
    """
    if not 0.0 <= pause_prob <= 1.0:
        raise ValueError(f"pause_prob must be 0-1, got {pause_prob}")
    if rate <= 0:
        raise ValueError(f"rate must be positive (blinks per minute), got {rate}")
    lo, hi = (int(duration[0]), int(duration[1]))
    if not 0 < lo <= hi:
        raise ValueError(f"duration must be (shortest, longest) with 0 < shortest <= longest, got {duration}")
    mean_interval = 60_000.0 / rate
    floor = _REFRACTORY_MS + hi
    if mean_interval <= floor:
        raise ValueError(f"rate {rate}/min is too high for blinks of up to {hi} ms")
    rng = np.random.default_rng(seed)
    scale = (mean_interval - floor) / _GAMMA_SHAPE
    rows: list[Timed[float]] = []
    # The first onset is one random interval in, as if the sequence had been
    # running before ``start`` (the stationary renewal process, roughly).
    t = start + rng.uniform(0.0, 1.0) * (floor + rng.gamma(_GAMMA_SHAPE, scale))
    while True:
        d = int(rng.integers(lo, hi + 1))
        s = int(round(t))
        if s + d > end:
            break
        rows.append(Timed(s, s + d, 1.0))
        t += floor + rng.gamma(_GAMMA_SHAPE, scale)
    if not len(pauses) or pause_prob == 0.0:
        return BlinkSchedule(tuple(rows))
    prng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xB11])  # its own stream: the plain blinks stay as they were
    extra: list[Timed[float]] = []
    for p in sorted(int(x) for x in pauses):
        hit, delay, d = prng.uniform() < pause_prob, int(prng.integers(0, 101)), int(prng.integers(lo, hi + 1))
        s = p + delay
        if not hit or s < start or s + d > end:
            continue
        if extra and s < extra[-1].end + _REFRACTORY_MS:
            continue
        extra.append(Timed(s, s + d, 1.0))

    def clear(b: Timed) -> bool:
        return all(b.end + _REFRACTORY_MS <= e.start or e.end + _REFRACTORY_MS <= b.start for e in extra)

    merged = sorted(extra + [b for b in rows if clear(b)], key=lambda b: b.start)
    return BlinkSchedule(tuple(merged))


def blink_curve(u: np.ndarray) -> np.ndarray:
    """Lid closure over one blink, at phase ``u`` in [0, 1] (0 outside).

    The lid closes over the first 40 % and reopens over the remaining 60 %,
    each half a raised-cosine ease, so closure and its slope are continuous.
    """
    u = np.asarray(u, dtype=np.float64)
    close = 0.4
    out = np.where(
        u < close,
        0.5 - 0.5 * np.cos(np.pi * np.clip(u / close, 0.0, 1.0)),
        0.5 + 0.5 * np.cos(np.pi * np.clip((u - close) / (1.0 - close), 0.0, 1.0)),
    )
    return np.where((u >= 0.0) & (u <= 1.0), out, 0.0)


def add_blinks(track: ControlTrack, schedule: BlinkSchedule) -> ControlTrack:
    """Write a blink schedule into ``blink_l`` and ``blink_r`` (both eyes together).

    Each frame gets the larger of its current value and the blink's closure,
    so blinks add to (never undo) whatever the track already has there.

    Parameters
    ----------
    track : ControlTrack
        Must have ``blink_l`` and ``blink_r`` columns.
    schedule : BlinkSchedule

    Returns
    -------
    ControlTrack
    """
    t = track.times.astype(np.float64)
    lid = np.zeros(t.size)
    for b in schedule:
        j0, j1 = np.searchsorted(t, [b.start, b.end], side="left")
        if j1 > j0:
            u = (t[j0:j1] - b.start) / b.duration
            lid[j0:j1] = np.maximum(lid[j0:j1], b.value * blink_curve(u))
    left = np.maximum(track.column("blink_l"), lid)
    right = np.maximum(track.column("blink_r"), lid)
    return track.with_columns(blink_l=left, blink_r=right)
