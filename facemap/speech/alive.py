"""The one idle-motion pass: blinks, idle sway, idle gaze and speech-driven motion on a control track.

:func:`add_alive` is a pure track -> track pass.  ``control_track`` (the commands and batch
through :mod:`facemap.speech.pipeline`), ``rested_track`` (:mod:`facemap.speech.rest`) and the
kiosk's idle face (:mod:`facemap.live.kiosk.ambient`: one call per chunk, its sway at the
session's absolute time through ``time_offset``) all compose the face's life here, so a seed
means the same motion everywhere.  How the kiosk lays an utterance over that idle face is
:mod:`facemap.speech.layers`.
"""

from __future__ import annotations

from .blinks import add_blinks, blink_schedule
from .gaze import GazeConfig, add_gaze, gaze_schedule
from .idle import add_idle
from .motion import MotionConfig, accents, add_speech_motion, pauses, speaking_spans
from .timeline import Timeline
from .track import ControlTrack

__all__ = ["add_alive", "BLINK_SEED_OFFSET", "GAZE_SEED_OFFSET", "MOTION_SEED_OFFSET"]

# The idle motion, the blinks, the gaze and the speech motion draw from differently seeded
# generators, so turning one off does not change the others.
BLINK_SEED_OFFSET = 0x5EED
GAZE_SEED_OFFSET = 0x6A2E
MOTION_SEED_OFFSET = 0x3071


def add_alive(track: ControlTrack, speech: Timeline | None, *, end: int, start: int = 0, window: bool = True,
              blinks: bool = True, idle: bool = True, seed: int = 0, blink_rate: float = 15.0,
              idle_scale: float = 1.0, motion: MotionConfig | None = None,
              accent: Timeline | None = None, time_offset: int = 0,
              schedule_seed: int | None = None) -> ControlTrack:
    """Add blinks, idle sway and (with an active ``motion``) idle gaze and speech motion to ``track``.

    Parameters
    ----------
    track : ControlTrack
        The mouth's track (integer ms times).
    speech : Timeline or None
        The speech as it falls on ``track``'s times (pauses for blinks, speaking
        spans for the gaze, the speech motion).  None: nobody speaks (the kiosk's
        idle face): plain blinks, the idle gaze's statistics, no speech motion.
    end, start : int
        Milliseconds: blinks and idle gaze fall in ``[start, end)``.
    window : bool
        Whether that span has room for blinks and gaze at all (the caller's test).
    blinks, idle : bool
        Run the blink and idle (sway, and with ``motion`` gaze) passes.
    seed : int
        Base seed; each pass adds its own offset.  The idle sway's, whatever
        ``schedule_seed`` is.
    blink_rate : float
        Mean blinks per minute.
    idle_scale : float
        Multiplier of the idle sway's amplitude (times ``motion.idle``).
    motion : MotionConfig, optional
        None: idle sway by ``idle``, no gaze, no speech motion.  Level ``none``:
        no sway either.  ``subtle`` / ``lively``: sway scaled, seeded gaze (with
        ``idle``), blinks at pauses, speech motion.
    accent : Timeline, optional
        Stressed syllables on ``track``'s times; default ``accents(speech)``.
    time_offset : int
        Milliseconds from the sway's time zero to ``track``'s: the sway is
        ``idle_motion`` at ``track.times + time_offset`` (the kiosk's chunk k
        passes ``k * chunk_ms``, so the sway runs on across chunks, never
        repeating); the blinks and gaze stay on ``track``'s own times.
    schedule_seed : int, optional
        Base seed of the blinks, the gaze and the speech motion (default
        ``seed``): the kiosk draws each chunk's schedules afresh while its
        sway stays one curve.

    Returns
    -------
    ControlTrack
    """
    live = motion if motion is not None and motion.active else None  # gaze, pause blinks, speech motion
    if motion is not None and not motion.active:
        idle = False
    sseed = seed if schedule_seed is None else int(schedule_seed)
    if blinks and window:
        gaps: list[int] = [p.start for p in pauses(speech)] if live is not None and speech is not None else []
        track = add_blinks(track, blink_schedule(end, start=start, rate=blink_rate, seed=sseed + BLINK_SEED_OFFSET,
                                                 pauses=gaps, pause_prob=live.pause_blink if live is not None else 0.0))
    if idle:
        track = add_idle(track, seed=seed, scale=idle_scale * (live.idle if live is not None else 1.0),
                         offset=time_offset)
    if live is not None:
        if idle and window:
            spans = None if speech is None else speaking_spans(speech)
            track = add_gaze(track, gaze_schedule(end, start=start, speech=spans, seed=sseed + GAZE_SEED_OFFSET,
                                                  config=GazeConfig(scale=live.gaze)))
        if speech is not None:
            acc = accents(speech) if accent is None else accent
            track = add_speech_motion(track, speech, acc, seed=sseed + MOTION_SEED_OFFSET, config=live)
    return track
