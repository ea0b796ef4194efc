"""Where the eyes look: seeded saccades and fixations, and a smooth pursuit of a moving target.

Idle gaze (``gaze_schedule``, ``gaze_curves``, ``add_gaze``) follows the
statistical model of Lee, Badler & Badler's "Eyes Alive" [1]_:

* the gaze alternates between *mutual* fixations (on the listener, who is
  where the camera is: gaze 0, with a jitter of up to ``mutual_jitter_deg``
  inside the face) and *away* fixations;
* an away saccade's magnitude is drawn from the inverse of their fitted
  exponential, ``A = -6.9 ln(P / 15.7)`` degrees with ``P`` uniform in
  (0, 15], so A runs from 0.3 deg with a median of 5 deg (clipped at
  ``max_magnitude_deg``, 15 deg: most of their idle saccades are smaller);
* its direction from eight directions, horizontal ones most often (after
  their measured direction distribution; the weights in ``_DIRECTIONS`` are
  rounded and made left/right symmetric);
* its duration from the main sequence, ``D = D0 + d A`` with ``D0 = 25 ms``,
  ``d = 2.4 ms/deg`` ([1]_; Bahill, Clark & Stark [2]_ measured
  2.2 ms/deg + 21 ms), with a minimum-jerk position profile;
* fixation (inter-saccade) durations are gamma distributed (shape 2), longer
  on the listener than away; while the face speaks it looks away less and
  less far ("mostly toward the listener", cf. Kendon [3]_ and Argyle & Cook
  [4]_: a speaker looks at the listener for most of an utterance and away
  mainly at its start).

A gaze unit is ``deg_per_unit`` degrees of eye rotation (gaze 1 = the end of
the rig's travel, taken as 30 deg).

``Pursuit`` follows a moving target (the kiosk's visitor) with a critically
damped second-order response and a speed limit (smooth pursuit tops out at
about 30-40 deg/s, Lisberger et al. [5]_).

References
----------
.. [1] S. P. Lee, J. B. Badler, N. I. Badler, "Eyes Alive", ACM Trans.
   Graphics 21(3) (SIGGRAPH 2002), pp. 637-644.
.. [2] A. T. Bahill, M. R. Clark, L. Stark, "The main sequence, a tool for
   studying human eye movements", Math. Biosci. 24, 1975, pp. 191-204.
.. [3] A. Kendon, "Some functions of gaze-direction in social interaction",
   Acta Psychologica 26, 1967, pp. 22-63.
.. [4] M. Argyle, M. Cook, *Gaze and Mutual Gaze*, Cambridge UP, 1976.
.. [5] S. G. Lisberger, E. J. Morris, L. Tychsen, "Visual motion processing
   and sensory-motor integration for smooth pursuit eye movements",
   Annu. Rev. Neurosci. 10, 1987, pp. 97-129.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .timeline import Timed, Timeline
from .track import ControlTrack

__all__ = ["GazeConfig", "Fixation", "GazeSchedule", "gaze_schedule", "gaze_curves", "add_gaze",
           "saccade_duration", "saccade_magnitude", "PursuitConfig", "Pursuit"]

# (dx, dy) unit directions (image axes: +x right, +y down) and their weights.
_DIRECTIONS = np.array([(1, 0), (-1, 0), (0, -1), (0, 1), (1, -1), (-1, -1), (1, 1), (-1, 1)], np.float64)
_DIRECTIONS /= np.linalg.norm(_DIRECTIONS, axis=1)[:, None]
_DIR_WEIGHTS = np.array([0.17, 0.17, 0.155, 0.065, 0.08, 0.08, 0.04, 0.04])
_DIR_WEIGHTS /= _DIR_WEIGHTS.sum()
# Chance that a look away is followed by another one rather than a return to the listener.
_AWAY_AGAIN = 0.2


@dataclass(frozen=True)
class GazeConfig:
    """Parameters of the idle gaze (defaults from the module's sources).

    Attributes
    ----------
    deg_per_unit : float
        Degrees of eye rotation per gaze unit.
    away_prob : float
        Chance that a fixation on the listener is followed by a look away,
        while not speaking (a look away is followed by another one with
        chance 0.2, else by a return: so about ``p / (p + 0.8)`` of the
        fixations are away).
    away_prob_speaking : float
        The same while speaking.
    speaking_magnitude : float
        Factor on away magnitudes while speaking.
    mutual_ms, away_ms : float
        Mean fixation durations on and away from the listener, ms.
    max_magnitude_deg : float
        Largest away saccade, degrees.
    mutual_jitter_deg : float
        Largest offset of a fixation on the listener, degrees.
    scale : float
        Factor on every excursion (0: eyes still).
    """

    deg_per_unit: float = 30.0
    away_prob: float = 0.5
    away_prob_speaking: float = 0.25
    speaking_magnitude: float = 0.6
    mutual_ms: float = 1800.0
    away_ms: float = 700.0
    max_magnitude_deg: float = 15.0
    mutual_jitter_deg: float = 1.5
    scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("deg_per_unit", "mutual_ms", "away_ms", "max_magnitude_deg"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"GazeConfig.{name} must be > 0, got {v!r}")
        for name in ("away_prob", "away_prob_speaking", "speaking_magnitude"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"GazeConfig.{name} must be 0-1, got {v!r}")
        for name in ("mutual_jitter_deg", "scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"GazeConfig.{name} must be >= 0, got {v!r}")
        if self.mutual_ms < 200 or self.away_ms < 200:
            raise ValueError("GazeConfig fixation means must be at least 200 ms")


@dataclass(frozen=True)
class Fixation:
    """Where the eyes rest after a saccade, in gaze units; ``saccade`` ms to get there."""

    x: float
    y: float
    saccade: int


@dataclass(frozen=True)
class GazeSchedule(Timeline[Fixation]):
    """Fixations as a timeline; each item starts with its saccade."""

    value_type: ClassVar[type] = Fixation


def saccade_magnitude(p: np.ndarray) -> np.ndarray:
    """Eyes Alive's magnitude for ``p`` uniform in (0, 15]: ``-6.9 ln(p / 15.7)`` degrees."""
    return -6.9 * np.log(np.asarray(p, np.float64) / 15.7)


def saccade_duration(amplitude_deg: float) -> int:
    """Main sequence: ``25 + 2.4 * A`` ms for an ``A``-degree saccade.

    >>> saccade_duration(10.0)
    49
    """
    return int(round(25.0 + 2.4 * float(amplitude_deg)))


def _speaking(speech: Timeline | None, t: float) -> bool:
    return speech is not None and speech.at(int(t)) is not None


def gaze_schedule(end: int, *, start: int = 0, speech: Timeline | None = None, seed: int = 0,
                  config: GazeConfig = GazeConfig()) -> GazeSchedule:
    """Seeded fixations over ``[start, end)``, starting and ending on the listener.

    Parameters
    ----------
    end, start : int
        The span, ms.
    speech : Timeline, optional
        Where the face speaks (any timeline whose items are the spoken
        spans); fixations starting there use the speaking statistics.
    seed : int
        Same seed, same schedule.
    config : GazeConfig

    Returns
    -------
    GazeSchedule
        Gap-free over the span; the first fixation is at (0, 0) with no
        saccade, and the last one returns to (0, 0).
    """
    start, end = int(start), int(end)
    if end <= start:
        return GazeSchedule(())
    rng = np.random.default_rng(seed)
    c = config
    unit = c.deg_per_unit
    rows: list[tuple[int, Fixation]] = [(start, Fixation(0.0, 0.0, 0))]
    x = y = 0.0
    t = start + rng.gamma(2.0, c.mutual_ms / 2.0) * rng.uniform(0.3, 1.0)
    away = False
    while t < end:
        talking = _speaking(speech, t)
        p_away = c.away_prob_speaking if talking else c.away_prob
        # After a look away the gaze mostly comes back (Eyes Alive's mutual/away alternation).
        go_away = bool(rng.uniform() < (p_away if not away else _AWAY_AGAIN))
        if go_away:
            a = min(float(saccade_magnitude(rng.uniform(1e-6, 15.0))), c.max_magnitude_deg)
            if talking:
                a *= c.speaking_magnitude
            d = _DIRECTIONS[rng.choice(len(_DIRECTIONS), p=_DIR_WEIGHTS)]
            nx, ny = a * d[0] / unit, a * d[1] / unit
            dur = rng.gamma(2.0, c.away_ms / 2.0)
        else:
            r = c.mutual_jitter_deg * math.sqrt(rng.uniform())
            phi = rng.uniform(0, 2 * math.pi)
            nx, ny = r * math.cos(phi) / unit, r * math.sin(phi) / unit
            dur = rng.gamma(2.0, c.mutual_ms / 2.0)
        nx, ny = nx * c.scale, ny * c.scale
        amp = math.hypot(nx - x, ny - y) * unit
        rows.append((int(round(t)), Fixation(float(nx), float(ny), saccade_duration(amp))))
        x, y, away = nx, ny, go_away
        t += max(dur, 150.0)
    # Back on the listener before the end, so the span ends where it started.
    last_t = rows[-1][0]
    back = saccade_duration(math.hypot(x, y) * unit)
    t_back = end - back - 100
    if t_back > last_t + 100 and (x or y):
        rows.append((t_back, Fixation(0.0, 0.0, back)))
    elif x or y:
        rows[-1] = (rows[-1][0], Fixation(0.0, 0.0, rows[-1][1].saccade))
    rows = [r for r in rows if r[0] < end]
    items = [Timed(s, (rows[i + 1][0] if i + 1 < len(rows) else end), f) for i, (s, f) in enumerate(rows)]
    return GazeSchedule(tuple(it for it in items if it.end > it.start))


def _min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)


def gaze_curves(times: np.ndarray, schedule: GazeSchedule) -> tuple[np.ndarray, np.ndarray]:
    """``gaze_x`` and ``gaze_y`` over ``times`` (ms), shape (F,) each, float32.

    Each fixation is reached by a minimum-jerk saccade over its ``saccade``
    ms (Flash & Hogan 1985's profile: zero speed and acceleration at both
    ends); before the first fixation and after the last the gaze is held.
    """
    t = np.asarray(times, dtype=np.float64)
    gx = np.zeros(t.shape)
    gy = np.zeros(t.shape)
    px = py = 0.0
    for k, it in enumerate(schedule):
        f = it.value
        sel = t >= it.start
        if k + 1 < len(schedule):
            sel &= t < schedule[k + 1].start
        else:
            sel = t >= it.start
        u = (t[sel] - it.start) / f.saccade if f.saccade > 0 else np.ones(int(sel.sum()))
        w = _min_jerk(u)
        gx[sel] = px + (f.x - px) * w
        gy[sel] = py + (f.y - py) * w
        px, py = f.x, f.y
    return gx.astype(np.float32), gy.astype(np.float32)


def add_gaze(track: ControlTrack, schedule: GazeSchedule) -> ControlTrack:
    """Add the schedule's gaze to ``track``'s ``gaze_x`` and ``gaze_y`` (then clip)."""
    gx, gy = gaze_curves(track.times, schedule)
    return track.with_columns(gaze_x=track.column("gaze_x") + gx, gaze_y=track.column("gaze_y") + gy)


# ------------------------------------------------------------------ pursuit


@dataclass(frozen=True)
class PursuitConfig:
    """Smooth pursuit of a moving target.

    Attributes
    ----------
    omega : float
        Natural frequency of the critically damped follow, rad/s (8: about
        0.6 s to settle on a jump).
    max_speed : float
        Fastest the gaze moves, gaze units per second (1.3 = 40 deg/s at
        30 deg a unit).
    """

    omega: float = 8.0
    max_speed: float = 1.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.omega) and 0.5 <= self.omega <= 100.0):
            raise ValueError(f"PursuitConfig.omega must be 0.5-100 rad/s, got {self.omega!r}")
        if not (math.isfinite(self.max_speed) and 0.0 < self.max_speed <= 100.0):
            raise ValueError(f"PursuitConfig.max_speed must be in (0, 100] units/s, got {self.max_speed!r}")


class Pursuit:
    """A critically damped follower of a 2-D target, with a speed limit.

    ``step(target, dt)`` advances by ``dt`` seconds toward ``target`` (held
    constant over the step) and returns the new position.  Without the
    speed limit a step is the exact solution
    ``x(t) = g + (e0 + (v0 + w e0) t) exp(-w t)`` (``e0 = x0 - g``), so the
    result does not depend on how the time is cut into steps.

    Parameters
    ----------
    config : PursuitConfig
    start : (float, float)
        Initial position.
    """

    def __init__(self, config: PursuitConfig = PursuitConfig(), start=(0.0, 0.0)) -> None:
        self.config = config
        self.x = np.array(start, np.float64)
        self.v = np.zeros(2)

    def step(self, target, dt: float) -> np.ndarray:
        """New position (2,) after ``dt`` seconds toward ``target`` (2,)."""
        g = np.asarray(target, np.float64)
        dt = float(dt)
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be >= 0 seconds, got {dt}")
        w = self.config.omega
        n = max(1, int(math.ceil(dt / 0.01)))  # the speed limit acts every 10 ms at least
        h = dt / n
        for _ in range(n):
            e0 = self.x - g
            k = math.exp(-w * h)
            x = g + (e0 + (self.v + w * e0) * h) * k
            v = (self.v - w * (self.v + w * e0) * h) * k
            speed = float(np.linalg.norm(v))
            vmax = self.config.max_speed
            if speed > vmax:
                v *= vmax / speed
                step = x - self.x
                dist = float(np.linalg.norm(step))
                if dist > vmax * h:
                    x = self.x + step * (vmax * h / dist)
            self.x, self.v = x, v
        return self.x.copy()
