"""Speech-driven motion: brows and nods on stressed syllables, head turns at phrase boundaries.

People move their heads and brows with the prosody of what they say: the
head nods (a small down-and-up) on pitch-accented syllables and changes its
pose at phrase boundaries (Graf, Cosatto, Strom & Huang [1]_, measured on
recorded speakers: nods of a few degrees aligned with the accented syllable,
pose changes between phrases; Cassell et al. [2]_ place head and brow
"beats" on the accented words), the brows go up on some accents (Ekman's
"batons", [3]_; Cavé et al. [4]_: brow raises go with F0 rises on stressed
syllables, but far from on every one), and blinks cluster at pauses
(``facemap.speech.blinks``, Nakano & Kitazawa).

The passes here are pure and seeded:

* ``accents`` finds the stressed syllables: from espeak-ng's stress marks
  when there are some (``Synthesis.stress``: primary = 1, secondary = 0.5),
  else from the vowels' durations and, with the audio, their RMS energy (a
  vowel clearly longer and louder than the utterance's median is taken as
  accented, the usual acoustic correlates of stress, Fry [5]_);
* ``pauses`` finds the silences inside the speech (phrase boundaries);
* ``speech_motion`` turns them into offsets of ``head_dy`` (nod),
  ``brow_raise``, ``head_dx`` and ``head_roll`` (pose per phrase), scaled by
  the ``MotionConfig`` level (``--motion none|subtle|lively``).

The same timeline, accents and seed give the same motion.

References
----------
.. [1] H. P. Graf, E. Cosatto, V. Strom, F. J. Huang, "Visual prosody: facial
   movements accompanying speech", Proc. IEEE Int. Conf. Automatic Face and
   Gesture Recognition, 2002, pp. 396-401.
.. [2] J. Cassell et al., "Animated conversation: rule-based generation of
   facial expression, gesture and spoken intonation for multiple
   conversational agents", SIGGRAPH 1994, pp. 413-420.
.. [3] P. Ekman, "About brows: emotional and conversational signals", in
   *Human Ethology*, Cambridge UP, 1979, pp. 169-248.
.. [4] C. Cavé et al., "About the relationship between eyebrow movements and
   F0 variations", Proc. ICSLP 1996, pp. 2175-2178.
.. [5] D. B. Fry, "Duration and intensity as physical correlates of
   linguistic stress", JASA 27, 1955, pp. 765-768.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .timeline import Timed, Timeline
from .track import ControlTrack

__all__ = ["MOTION_LEVELS", "MotionConfig", "accents", "pauses", "speech_motion", "add_speech_motion",
           "speaking_spans"]

MOTION_LEVELS: tuple[str, ...] = ("none", "subtle", "lively")

# Per level: idle sway factor, idle gaze factor, nod amplitude (eye distances),
# nod chance per accent, brow raise amplitude (0-1) and chance, head pose per
# phrase (sd of head_dx in eye distances, of head_roll in degrees), chance of
# a blink at a pause.
_LEVELS = {
    "none": dict(idle=0.0, gaze=0.0, nod=0.0, nod_prob=0.0, brow=0.0, brow_prob=0.0, turn_dx=0.0, turn_roll=0.0,
                 pause_blink=0.0),
    "subtle": dict(idle=1.0, gaze=1.0, nod=0.012, nod_prob=0.6, brow=0.3, brow_prob=0.3, turn_dx=0.012,
                   turn_roll=1.0, pause_blink=0.5),
    "lively": dict(idle=1.5, gaze=1.3, nod=0.025, nod_prob=0.85, brow=0.55, brow_prob=0.55, turn_dx=0.025,
                   turn_roll=2.2, pause_blink=0.7),
}
# Shortest silence inside speech that counts as a phrase boundary, ms.
_MIN_PAUSE_MS = 150
# Brows do not flutter: at least this long from one raise to the next, ms.
_BROW_GAP_MS = 1200


@dataclass(frozen=True)
class MotionConfig:
    """How much the face moves besides the mouth.

    Attributes
    ----------
    level : {"none", "subtle", "lively"}
        ``none``: no idle sway, no idle gaze, no speech-driven motion (blinks
        stay unless turned off); ``subtle`` (default of the commands): the
        idle sway as before plus gaze, nods, brows and turns of the sizes in
        ``_LEVELS``; ``lively``: about twice as much.
    """

    level: str = "subtle"

    def __post_init__(self) -> None:
        if self.level not in _LEVELS:
            raise ValueError(f"motion must be one of {', '.join(MOTION_LEVELS)}, got {self.level!r}")

    def __getattr__(self, name: str) -> float:
        try:
            return _LEVELS[object.__getattribute__(self, "level")][name]
        except KeyError:
            raise AttributeError(name) from None

    @property
    def active(self) -> bool:
        return self.level != "none"


def speaking_spans(timeline: Timeline) -> Timeline:
    """The items of ``timeline`` that are sound (not silence, not the X mouth)."""
    return Timeline(tuple(it for it in timeline if not _is_quiet(it.value)))


def _is_quiet(v) -> bool:
    from .shapes import MouthShape

    if v is MouthShape.X:
        return True
    return bool(getattr(v, "is_silence", False))


def _is_nucleus(v) -> bool:
    from .shapes import MouthShape
    from .visemes import Viseme

    if isinstance(v, MouthShape):
        return v in (MouthShape.C, MouthShape.D, MouthShape.E, MouthShape.F)
    if isinstance(v, Viseme):
        return False
    return bool(getattr(v, "is_vowel", False))


def accents(timeline: Timeline, *, stress: Timeline | None = None, audio: np.ndarray | None = None,
            sample_rate: int | None = None) -> Timeline:
    """Stressed syllables, each as a ``Timed`` holding its strength in (0, 1].

    Parameters
    ----------
    timeline : PhonemeTimeline or ShapeTimeline
        What is said, ms.
    stress : Timeline of int, optional
        espeak-ng's stressed vowels (``Synthesis.stress``: 1 primary,
        2 secondary); used as they are when given and non-empty.
    audio : ndarray of shape (S,), optional
        The speech (int16 or float), for the vowels' energy.
    sample_rate : int, optional
        Of ``audio``.

    Returns
    -------
    Timeline of float
    """
    if stress:
        return Timeline(tuple(Timed(it.start, it.end, 1.0 if it.value == 1 else 0.5) for it in stress))
    nuclei = [it for it in timeline if _is_nucleus(it.value)]
    if not nuclei:
        return Timeline(())
    dur = np.log(np.array([it.duration for it in nuclei], np.float64))
    score = dur - np.median(dur)
    if audio is not None and sample_rate:
        a = np.asarray(audio, np.float64).reshape(-1)
        db = []
        for it in nuclei:
            s0, s1 = int(it.start * sample_rate // 1000), int(it.end * sample_rate // 1000)
            seg = a[s0:max(s1, s0 + 1)]
            db.append(10.0 * math.log10(float(np.mean(seg * seg)) + 1e-3) if seg.size else -30.0)
        db = np.array(db)
        score = 0.5 * score / max(np.std(dur), 1e-6) + 0.5 * (db - np.median(db)) / max(np.std(db), 1e-6)
    else:
        score = score / max(np.std(dur), 1e-6)
    rows = []
    for it, sc in zip(nuclei, score):
        if sc > 0.5:
            strength = float(np.clip(0.5 + (sc - 0.5) / 2.0, 0.5, 1.0))
            rows.append(Timed(it.start, it.end, strength))
    return Timeline(tuple(rows))


def pauses(timeline: Timeline, *, min_ms: int = _MIN_PAUSE_MS) -> list[Timed]:
    """Silences of at least ``min_ms`` between the first and the last sound (phrase boundaries)."""
    loud = [i for i, it in enumerate(timeline) if not _is_quiet(it.value)]
    if not loud:
        return []
    out = []
    for it in timeline.items[loud[0]:loud[-1] + 1]:
        if _is_quiet(it.value) and it.duration >= min_ms:
            out.append(it)
    return out


def _hump(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """sin^2 bump from t0 to t1 (0 outside, 1 in the middle)."""
    u = (t - t0) / max(t1 - t0, 1e-9)
    return np.where((u > 0) & (u < 1), np.sin(np.pi * np.clip(u, 0, 1)) ** 2, 0.0)


def _plateau(t: np.ndarray, t0: float, rise: float, hold: float, fall: float) -> np.ndarray:
    up = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - t0) / rise, 0, 1))
    dn = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - (t0 + rise + hold)) / fall, 0, 1))
    return up * (1.0 - dn)


def speech_motion(times: np.ndarray, timeline: Timeline, accent: Timeline, *, seed: int = 0,
                  config: MotionConfig = MotionConfig()) -> dict[str, np.ndarray]:
    """Offsets of the speech-driven controls at ``times``.

    Parameters
    ----------
    times : array_like of shape (F,)
        Milliseconds.
    timeline : Timeline
        What is said (for the phrases), ms on the same clock as ``times``.
    accent : Timeline of float
        ``accents(...)``, same clock.
    seed : int
    config : MotionConfig

    Returns
    -------
    dict of str to ndarray of shape (F,), float32
        ``head_dy`` (nods, eye distances, + = down), ``brow_raise`` (0-1),
        ``head_dx`` (eye distances) and ``head_roll`` (degrees); all 0 at
        level ``none``, and 0 before the first sound and (eased) after the last.
    """
    t = np.asarray(times, np.float64)
    out = {k: np.zeros(t.shape) for k in ("head_dy", "brow_raise", "head_dx", "head_roll")}
    c = config
    if not c.active or not len(timeline):
        return {k: v.astype(np.float32) for k, v in out.items()}
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x40D])
    last_brow = -math.inf
    for a in accent:
        s = float(a.value)
        u_nod, amp_nod, u_brow, amp_brow = rng.uniform(), rng.uniform(0.7, 1.3), rng.uniform(), rng.uniform(0.7, 1.0)
        if u_nod < c.nod_prob * s:
            # The nod's lowest point falls on the vowel (Graf et al.: aligned with the accent).
            out["head_dy"] += c.nod * s * amp_nod * _hump(t, a.start - 150.0, a.start + 250.0 + 0.5 * a.duration)
        if s >= 0.8 and u_brow < c.brow_prob and a.start - last_brow >= _BROW_GAP_MS:
            out["brow_raise"] += c.brow * amp_brow * _plateau(t, a.start - 120.0, 150.0, a.duration + 100.0, 250.0)
            last_brow = a.start
    # A new head pose for each phrase, eased in around its start, back to rest after the last sound.
    loud = speaking_spans(timeline)
    bounds = [loud.start] + [p.end for p in pauses(timeline)]
    dx = np.zeros(t.shape)
    roll = np.zeros(t.shape)
    px = pr = 0.0
    for b in bounds:
        nx, nr = float(rng.normal(0.0, c.turn_dx)), float(rng.normal(0.0, c.turn_roll))
        w = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - (b - 250.0)) / 600.0, 0, 1))
        sel = t >= b - 250.0
        dx[sel] = px + (nx - px) * w[sel]
        roll[sel] = pr + (nr - pr) * w[sel]
        px, pr = nx, nr
    w = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - loud.end) / 600.0, 0, 1))
    sel = t >= loud.end
    dx[sel] = px * (1.0 - w[sel])
    roll[sel] = pr * (1.0 - w[sel])
    out["head_dx"], out["head_roll"] = dx, roll
    return {k: v.astype(np.float32) for k, v in out.items()}


def add_speech_motion(track: ControlTrack, timeline: Timeline, accent: Timeline, *, seed: int = 0,
                      config: MotionConfig = MotionConfig()) -> ControlTrack:
    """Add ``speech_motion`` to ``track``'s columns (then clip); level ``none`` returns ``track``."""
    if not config.active:
        return track
    m = speech_motion(track.times, timeline, accent, seed=seed, config=config)
    return track.with_columns(**{k: track.column(k) + v for k, v in m.items()})
