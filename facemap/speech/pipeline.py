"""The glue: a phoneme (or mouth-cue) timeline in, a control track out.

``control_track`` chains the passes: phonemes -> visemes -> coarticulation
-> bilabial closure -> the idle-motion pass (``facemap.speech.alive``: blinks, idle
sway, with a ``MotionConfig`` idle gaze and speech-driven motion) -> (with an ``ExpressionTrack``)
expressions.  Each pass is also usable alone.
"""

from __future__ import annotations


from facemap.rig.control import CONTROL_NAMES  # noqa: F401 - the doctests use it

from .alive import add_alive
from .expression import DEFAULT_RAMP, ExpressionTrack, add_expressions
from .motion import MotionConfig
from .closure import close_bilabials
from .coarticulation import DEFAULT_PLATEAU, articulation_track
from .timeline import Timeline
from .track import ControlTrack, frame_times

__all__ = ["control_track"]



def control_track(
    timeline: Timeline,
    *,
    fps: float | None = None,
    step: int | None = None,
    end: int | None = None,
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
) -> ControlTrack:
    """Animate a timeline: mouth by coarticulated visemes, plus blinks and idle motion.

    Parameters
    ----------
    timeline : PhonemeTimeline, ShapeTimeline or VisemeTimeline
        What is said and when (milliseconds).
    fps : float, optional
        Sample the track at this frame rate ...
    step : int, optional
        ... or every ``step`` milliseconds (default 10 ms when neither is given).
    end : int, optional
        Cover ``[0, end]`` ms; defaults to the timeline's end.
    blinks, idle : bool
        Run the blink and idle-motion passes.
    seed : int
        Seeds both optional passes.
    blink_rate : float
        Mean blinks per minute.
    idle_scale : float
        Multiplier of the idle motion's amplitude.
    plateau : float
        Coarticulation plateau, see ``facemap.speech.coarticulation``.
    motion : MotionConfig, optional
        None: as before this option existed (idle sway by ``idle``, no gaze,
        no speech motion).  ``none``: no idle sway either; ``subtle`` /
        ``lively``: idle sway scaled, seeded idle gaze (with ``idle``),
        blinks at pauses, nods, brows and head turns
        (``facemap.speech.motion``).
    accent : Timeline of float, optional
        Stressed syllables (``motion.accents``); default: from the
        timeline's vowel durations.
    expressions : ExpressionTrack, optional
        Expression events to add (``facemap.speech.expression``).
    expression_ramp : int
        Their ramp time, ms.

    Returns
    -------
    ControlTrack
        Frames at ``frame_times(end, fps=fps, step=step)``.

    Examples
    --------
    >>> from facemap.speech import PhonemeTimeline, Phoneme
    >>> tl = PhonemeTimeline.from_tuples([(0, 100, Phoneme.M), (100, 300, Phoneme.AA)])
    >>> track = control_track(tl, fps=30, seed=1)
    >>> track.names == CONTROL_NAMES, track.start, track.end
    (True, 0, 300)
    """
    stop = timeline.end if end is None else int(end)
    times = frame_times(stop, fps=fps, step=step)
    track = articulation_track(timeline, times, plateau=plateau)
    track = close_bilabials(track, timeline, frame_ms=1000.0 / fps if fps else None)
    track = add_alive(track, timeline, end=int(times[-1]), blinks=blinks, idle=idle, seed=seed,
                      blink_rate=blink_rate, idle_scale=idle_scale, motion=motion, accent=accent)
    if expressions:
        track = add_expressions(track, expressions, ramp=expression_ramp)
    return track
