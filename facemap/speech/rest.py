"""Rest at both ends of a video: a lead-in before the speech and a tail after it.

A video that is looped on a kiosk, cut into an edit or shown as a still must
start and end with the face at rest: mouth closed, eyes open, head still.
``rest_ends`` builds the control track for a whole video from a timeline:

1. the timeline is delayed by the lead-in (the audio gets the same silence
   in front, ``pad_audio``) and followed by rest segments;
2. the mouth passes (visemes, coarticulation, bilabial closure) run as in
   ``control_track``; the video goes on until the mouth has *settled* (every
   mouth control within ``SETTLE_TOL`` of rest, after the coarticulation
   tail of the last sound and after the audio) and then for the tail;
3. blinks fall only where the face is fully alive, and blinks, idle head
   motion, idle gaze and speech-driven motion fade in after the first two
   frames and out before the last two (raised-cosine ramps, so nothing
   jumps);  expressions (from tags or an expression track) start where
   their events are (after the lead-in) and ramp back to neutral over their
   ramp time before the last two frames (the video runs on, if need be,
   until the last one has arrived and held for 300 ms);
4. the mouth is eased from its (already near-rest) value to exactly rest
   over the lead-in and the tail.

The first two and the last two frames then hold exactly
``facemap.rig.control.neutral()``.

Times are integer milliseconds; frame ``k`` is at ``round(k * 1000 / fps)``
(``frame_times``), the clock ``facemap.video.render_video`` samples with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from facemap.rig.control import CONTROL_NAMES, CONTROLS, clip, neutral

from .expression import DEFAULT_RAMP, ExpressionTrack, expression_curves
from .motion import MotionConfig, accents
from .closure import close_bilabials
from .coarticulation import DEFAULT_PLATEAU, articulation_track
from .alive import add_alive
from .timeline import Timed, Timeline, ms_to_samples
from .track import ControlTrack, frame_times
from .visemes import MOUTH_INDEX, Viseme, VisemeTimeline, to_visemes

__all__ = ["RestEnds", "RestedTrack", "RestedClip", "rest_ends", "rested_clip", "pad_audio", "rest_frames", "SETTLE_TOL",
           "DEFAULT_LEAD_IN", "DEFAULT_TAIL"]

#: Default lead-in and tail, milliseconds (raised to two frames at low frame rates).
DEFAULT_LEAD_IN = 100
DEFAULT_TAIL = 200
#: The mouth counts as settled when every mouth control is this close to rest.
SETTLE_TOL = 0.02
# Longest a mouth may take to settle after the speech; past it the tail's
# ease to rest takes over whatever is left.
_MAX_SETTLE_MS = 1500
# Length of each rest segment appended after the speech: several short rest
# gestures (each with its own dominance plateau, see coarticulation) pull the
# mouth back to rest right after the last sound, as a pause inside speech does.
_REST_SEGMENT_MS = 100
# Fade of blinks and idle motion at each end, milliseconds (shortened to fit).
_ALIVE_FADE_MS = 400
_MAX_MS = 10_000
# How long the last expression of a video holds before the end ramps it out, ms.
_EXPRESSION_HOLD_MS = 300
_MIN_FRAMES = 2


def rest_frames(ms: int, fps: float) -> int:
    """Frames whose time ``round(k * 1000 / fps)`` lies in ``[0, ms)``.

    >>> rest_frames(100, 30), rest_frames(34, 30), rest_frames(33, 30)
    (3, 2, 1)
    """
    t = frame_times(int(ms) + int(math.ceil(1000 / fps)), fps=fps)
    return int(np.count_nonzero(t < ms))


def _shortest(fps: float) -> int:
    """Fewest milliseconds that give ``_MIN_FRAMES`` frames at ``fps``."""
    ms = int(math.floor((_MIN_FRAMES - 1) * 1000 / fps))
    while rest_frames(ms, fps) < _MIN_FRAMES:
        ms += 1
    return ms


@dataclass(frozen=True)
class RestEnds:
    """Lead-in and tail of a video, milliseconds.

    Attributes
    ----------
    lead_in : int or None
        Rest before the speech starts; None: ``DEFAULT_LEAD_IN``, or two
        frames where that is longer.
    tail : int or None
        Rest after the mouth has settled and the audio has ended; None:
        ``DEFAULT_TAIL``, or two frames where that is longer.

    Each given value must be 0-10000 ms and, at the video's frame rate, span
    at least two frames (``resolve``).
    """

    lead_in: int | None = None
    tail: int | None = None

    def __post_init__(self) -> None:
        for name, label in (("lead_in", "lead-in"), ("tail", "tail")):
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ValueError(f"{label} must be a whole number of milliseconds, got {v!r}")
            if not 0 <= v <= _MAX_MS:
                raise ValueError(f"{label} must be 0-{_MAX_MS} ms, got {v}")

    def resolve(self, fps: float) -> tuple[int, int]:
        """(lead_in, tail) in ms at ``fps``; ``ValueError`` if either gives fewer than two frames."""
        if not (np.isfinite(fps) and 0 < fps <= 1000):
            raise ValueError(f"fps must be in (0, 1000], got {fps}")
        lo = _shortest(fps)
        out = []
        for name, v, default in (("lead-in", self.lead_in, DEFAULT_LEAD_IN), ("tail", self.tail, DEFAULT_TAIL)):
            if v is None:
                out.append(max(default, lo))
            elif v < lo:
                raise ValueError(f"{name} of {v} ms is {rest_frames(v, fps)} frame(s) at {fps:g} fps; "
                                 f"give at least {lo} ms (two frames at rest)")
            else:
                out.append(int(v))
        return out[0], out[1]


@dataclass(frozen=True, eq=False)
class RestedTrack:
    """A video's control track with rest at both ends.

    Attributes
    ----------
    track : ControlTrack
        Covers frames ``0 .. n_frames - 1``; exactly neutral at the first two
        and the last two.
    fps : float
    n_frames : int
    lead_in : int
        Milliseconds the speech (and its audio) starts after frame 0.
    settle : int
        When the mouth had returned to rest (and the audio had ended), ms.
    tail : int
        Milliseconds of rest after ``settle``.
    """

    track: ControlTrack
    fps: float
    n_frames: int
    lead_in: int
    settle: int
    tail: int

    def __post_init__(self) -> None:
        if self.n_frames < 2 * _MIN_FRAMES:
            raise ValueError(f"a rested video needs at least {2 * _MIN_FRAMES} frames, got {self.n_frames}")

    @property
    def frame_times(self) -> np.ndarray:
        """Frame times, shape (n_frames,), int64 ms."""
        return np.round(np.arange(self.n_frames) * (1000.0 / self.fps)).astype(np.int64)

    @property
    def duration_ms(self) -> float:
        """``n_frames / fps`` in milliseconds (what ``render_video`` takes)."""
        return self.n_frames * 1000.0 / self.fps


@dataclass(frozen=True, eq=False)
class RestedClip:
    """A whole clip of speech at rest at both ends: what a video (or a web export) is made of.

    Attributes
    ----------
    rested : RestedTrack
        The control track and the clip's length.
    timeline : Timeline
        The speech's timeline, delayed by the lead-in (clip time).
    expressions : ExpressionTrack or None
        Delayed likewise.
    audio : ndarray of shape (S,), int16, or None
        The speech with the lead-in's silence in front.
    """

    rested: RestedTrack
    timeline: Timeline
    expressions: ExpressionTrack | None
    audio: np.ndarray | None


def rested_clip(timeline: Timeline, audio: np.ndarray | None, sample_rate: int | None, duration_ms: float, *,
                fps: float, rest: RestEnds = RestEnds(), blinks: bool = True, idle: bool = True, seed: int = 0,
                motion: str | MotionConfig | None = None, expressions: ExpressionTrack | None = None,
                accent: Timeline | None = None, expression_ramp: int = DEFAULT_RAMP) -> RestedClip:
    """The clip ``speak``, ``lipsync``, ``animate``, ``export-web`` and ``batch`` make of a timeline.

    :func:`rest_ends` on the timeline (speech motion, blinks, idle, the
    expressions), the stressed syllables found from the timeline and audio
    when the motion needs them and none are given (``accent``), and the
    timeline, expressions and audio delayed by the lead-in.

    Parameters
    ----------
    timeline : Timeline
        What is said, ms from the start of the speech.
    audio : ndarray of shape (S,), int16, or None
    sample_rate : int or None
    duration_ms : float
        Length of the speech's audio (or of the timeline), ms.
    fps, rest, blinks, idle, seed, expression_ramp
        As for :func:`rest_ends`.
    motion : str or MotionConfig, optional
        ``"none"``, ``"subtle"``, ``"lively"`` or a configuration.
    expressions : ExpressionTrack, optional
    accent : Timeline, optional
        Stressed syllables (espeak-ng's, for text).
    """
    motion = motion if isinstance(motion, MotionConfig) or motion is None else MotionConfig(motion)
    if accent is None and motion is not None and motion.active:
        accent = accents(timeline, audio=audio, sample_rate=sample_rate)
    rested = rest_ends(timeline, fps=fps, audio_ms=duration_ms, rest=rest, blinks=blinks, idle=idle, seed=seed,
                       motion=motion, accent=accent, expressions=expressions, expression_ramp=expression_ramp)
    if expressions:
        expressions = expressions.shifted(rested.lead_in)
    if audio is not None:
        audio = pad_audio(audio, sample_rate, rested.lead_in)
    return RestedClip(rested, timeline.shifted(rested.lead_in), expressions, audio)


def pad_audio(audio: np.ndarray, sample_rate: int, lead_in: int) -> np.ndarray:
    """``audio`` (S,) int16 with ``lead_in`` ms of silence in front (the end is padded by the encoder)."""
    a = np.asarray(audio, dtype=np.int16).reshape(-1)
    return np.concatenate([np.zeros(ms_to_samples(int(lead_in), int(sample_rate)), np.int16), a])


def _ramp(x: np.ndarray) -> np.ndarray:
    """Raised cosine 0 -> 1 over x in [0, 1], clamped."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def _envelope(t: np.ndarray, up0: float, up1: float, down0: float, down1: float) -> np.ndarray:
    """0 until up0, up to 1 at up1, 1 until down0, 0 from down1 on (raised-cosine ramps)."""
    t = np.asarray(t, dtype=np.float64)
    up = np.where(t <= up0, 0.0, np.where(t >= up1, 1.0, _ramp((t - up0) / max(up1 - up0, 1e-9))))
    dn = np.where(t >= down1, 0.0, np.where(t <= down0, 1.0, 1.0 - _ramp((t - down0) / max(down1 - down0, 1e-9))))
    return np.minimum(up, dn)


def _padded_visemes(timeline: Timeline, lead: int, horizon: int) -> VisemeTimeline:
    vis = to_visemes(timeline)
    rows: list[Timed[Viseme]] = [Timed(0, lead, Viseme.REST)] if lead > 0 else []
    rows += list(vis.shifted(lead)) if vis else []
    pos = rows[-1].end if rows else 0
    while pos < horizon:
        rows.append(Timed(pos, min(pos + _REST_SEGMENT_MS, horizon), Viseme.REST))
        pos = rows[-1].end
    return VisemeTimeline(tuple(rows))


def rest_ends(
    timeline: Timeline,
    *,
    fps: float,
    audio_ms: float = 0.0,
    rest: RestEnds = RestEnds(),
    blinks: bool = True,
    idle: bool = True,
    seed: int = 0,
    blink_rate: float = 15.0,
    idle_scale: float = 1.0,
    plateau: float = DEFAULT_PLATEAU,
    motion: MotionConfig | None = None,
    accent: Timeline | None = None,
    expressions: ExpressionTrack | None = None,
    expression_ramp: int = DEFAULT_RAMP,
) -> RestedTrack:
    """The control track of a whole video of ``timeline``, at rest at both ends.

    Parameters
    ----------
    timeline : PhonemeTimeline, ShapeTimeline or VisemeTimeline
        What is said and when, ms from the start of the speech.
    fps : float
        Video frame rate.
    audio_ms : float
        Length of the speech's audio (the video covers it all), ms.
    rest : RestEnds
        Lead-in and tail.
    blinks, idle, seed, blink_rate, idle_scale, plateau, motion, accent, expressions, expression_ramp
        As for ``control_track``; ``accent`` and ``expressions`` on the
        speech's clock (they move with the lead-in).

    Returns
    -------
    RestedTrack
        Speech starts at ``lead_in`` ms; delay the audio by as much
        (``pad_audio``).

    Raises
    ------
    ValueError
        If the lead-in or tail gives fewer than two frames at ``fps``.

    Examples
    --------
    >>> from facemap.speech import PhonemeTimeline, Phoneme
    >>> tl = PhonemeTimeline.from_tuples([(0, 100, Phoneme.M), (100, 300, Phoneme.AA)])
    >>> r = rest_ends(tl, fps=30)
    >>> bool((r.track.sample(r.frame_times[[0, 1, -2, -1]]) == neutral()).all())
    True
    """
    if not (np.isfinite(audio_ms) and audio_ms >= 0):
        raise ValueError(f"audio_ms must be >= 0, got {audio_ms}")
    lead, tail = rest.resolve(fps)
    content_end = lead + max(int(timeline.end), int(math.ceil(audio_ms)))
    if expressions:
        # A tag at the very end ("... goodbye. [look left]") is still seen: the video runs on until
        # the last expression has arrived and held for _EXPRESSION_HOLD_MS before it ramps out.
        last = lead + max(e.time for e in expressions)
        content_end = max(content_end, last + 2 * int(expression_ramp) + _EXPRESSION_HOLD_MS)
    horizon = content_end + _MAX_SETTLE_MS + tail + int(math.ceil(2000 / fps))
    vis = _padded_visemes(timeline, lead, horizon)
    times = frame_times(horizon, fps=fps)
    mouth = articulation_track(vis, times, plateau=plateau)
    mouth = close_bilabials(mouth, vis, frame_ms=1000.0 / fps)

    # Settled: the first frame time after which the mouth stays near rest.
    rest_vec = neutral()
    ft = mouth.sample(times)
    off = np.abs(ft[:, MOUTH_INDEX] - rest_vec[MOUTH_INDEX]).max(axis=1) > SETTLE_TOL
    off &= times >= lead  # anticipation in the lead-in is eased away, not waited for
    last_off = int(np.flatnonzero(off)[-1]) if off.any() else -1
    settled_at = int(times[last_off + 1]) if last_off + 1 < times.size else int(times[-1])
    settle = min(max(settled_at, content_end), content_end + _MAX_SETTLE_MS)

    # Frames: the last one at or after settle + tail.
    n = int(np.searchsorted(times, settle + tail, side="left")) + 1
    times = times[:n]
    t1, t_pen = float(times[_MIN_FRAMES - 1]), float(times[n - _MIN_FRAMES])

    keep = mouth.times <= times[-1]
    values = mouth.values[keep].copy()
    track = ControlTrack(mouth.times[keep], values, mouth.names)
    moving = motion is not None and motion.active
    if motion is not None and not motion.active:
        idle = False
    if blinks or idle or moving:
        fade = min(_ALIVE_FADE_MS, 0.5 * (t_pen - t1))
        alive0, alive1 = t1 + fade, t_pen - fade
        spoken = timeline.shifted(lead) if moving else None
        acc = (accents(timeline) if accent is None else accent).shifted(lead) if moving else None
        track = add_alive(track, spoken, end=int(alive1), start=int(math.ceil(alive0)), window=alive1 > alive0,
                          blinks=blinks, idle=idle, seed=seed, blink_rate=blink_rate, idle_scale=idle_scale,
                          motion=motion, accent=acc)
        alive = _envelope(track.times, t1, alive0, alive1, t_pen)[:, None]
    else:
        alive = np.zeros((len(track), 1))

    v = track.values.astype(np.float64)
    body = np.ones(len(CONTROL_NAMES), dtype=bool)
    body[MOUTH_INDEX] = False
    mouth_env = _envelope(track.times, t1, max(float(lead), t1 + 1.0), float(settle), t_pen)[:, None]
    r = rest_vec.astype(np.float64)[None, :]
    out = np.where(body[None, :], r + alive * (v - r), r + mouth_env * (v - r))
    if expressions:
        # Expressions hold from their events on and ramp back to rest before the last two frames.
        ramp = int(expression_ramp)
        curves = expression_curves(track.times, expressions.shifted(lead), ramp=ramp)
        env = _envelope(track.times, t1, t1 + 1.0, max(t1 + 1.0, t_pen - max(ramp, 1)), t_pen)
        for name, cv in curves.items():
            j = CONTROL_NAMES.index(name)
            out[:, j] += env * (cv.astype(np.float64) - CONTROLS[name][0])
        out = clip(out)
    return RestedTrack(ControlTrack(track.times, out.astype(np.float32), track.names), fps=float(fps),
                       n_frames=n, lead_in=lead, settle=settle, tail=tail)
