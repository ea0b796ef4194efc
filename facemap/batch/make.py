"""One job's video: the ``speak`` / ``lipsync`` / ``animate`` pipeline as a library call.

:func:`make_video` runs what the commands run for the same inputs (speech
with its tags -> :func:`facemap.speech.rest.rested_clip` -> ``render_video``, as
``facemap.cli.speech._render``), so a batch job's video is the video
``facemap speak PHOTO TEXT ...`` makes, byte for byte; the difference is
that it draws with a GL context and a rig the caller keeps.  When the
commands' pipeline changes, this follows it (``tests/test_batch.py``
compares the two).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import FacemapError
from .jobs import Job

__all__ = ["Spoken", "say", "make_video", "StageTimes"]


@dataclass
class StageTimes:
    """Seconds spent in each stage of one job (``fit`` is filled by the worker).

    ``render`` is drawing and reading back frames, ``encode`` the rest of
    ``render_video`` (posing, set-up, waiting for ffmpeg); ``extra`` holds
    ``rig`` (setting up or loading the face's rig) and what ``render_video``
    reports besides (``setup``, ``encoder_cpu``: ffmpeg's CPU seconds).
    """

    speech: float = 0.0
    fit: float = 0.0
    render: float = 0.0
    encode: float = 0.0
    frames: int = 0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"speech": round(self.speech, 4), "fit": round(self.fit, 4), "render": round(self.render, 4),
                "encode": round(self.encode, 4), "frames": self.frames, **self.extra}


@dataclass(frozen=True)
class Spoken:
    """What a job says, before the rest at the ends is added.

    Attributes
    ----------
    timeline : Timeline
        Phonemes (or mouth shapes) from the start of the speech, ms.
    audio : ndarray of shape (S,), int16, or None
    sample_rate : int or None
    duration_ms : float
    expressions : ExpressionTrack or None
        From the text's tags, or a timeline's expression track.
    accent : Timeline or None
        Stressed syllables as espeak-ng reported them (text jobs); None:
        found from the timeline and audio when the motion needs them.
    """

    timeline: object
    audio: object
    sample_rate: int | None
    duration_ms: float
    expressions: object = None
    accent: object = None


def say(job: Job) -> Spoken:
    """The job's speech: spoken with its tags (``text``), recognised (``audio``) or read (``timeline``).

    Raises
    ------
    facemap.speech.SpeechError
        A bad tag, text with nothing to say, an unknown voice, unreadable or
        silent audio, a malformed timeline (the message names the file).
    """
    from ..speech import read_audio, read_timeline, recognize_file, samples_to_ms
    from ..speech.expression import ExpressionTrack, speak
    from ..speech.formats import read_expressions_of
    from ..speech.motion import accents

    if job.text is not None:
        said = speak(job.text, voice=job.voice, rate=job.rate)
        s = said.speech
        return Spoken(s.timeline, s.audio, s.sample_rate, s.duration, said.expressions,
                      accents(s.timeline, stress=said.synthesis.stress))
    if job.timeline is None:
        s = recognize_file(job.audio, job.transcript)
        return Spoken(s.timeline, s.audio, s.sample_rate, s.duration, ExpressionTrack())
    timeline = read_timeline(job.timeline, fps=job.timeline_fps)
    expressions = read_expressions_of(job.timeline)
    audio = rate = None
    duration = timeline.end
    if job.audio is not None:
        audio, rate = read_audio(job.audio)
        duration = max(duration, samples_to_ms(len(audio), rate))
    if duration <= 0:
        raise FacemapError(f"{job.timeline}: the timeline is empty")
    return Spoken(timeline, audio, rate, duration, expressions)


def make_video(job: Job, photo, fit, output: str | os.PathLike, *, spoken: Spoken | None = None, context=None,
               rig=None, renderer=None, times: StageTimes | None = None) -> Path:
    """Render ``job`` on the fitted face to ``output`` (written atomically).

    Parameters
    ----------
    job : Job
    photo : ndarray of shape (H, W, 3), uint8
        BGR, the photo ``fit`` belongs to.
    fit : Fit
    output : path
        The video file; its folder must exist.
    spoken : Spoken, optional
        The job's speech, if already made (:func:`say`).
    context : render.context.GLContext, optional
        GL context to draw with (left open); default a new one for this video.
    rig : facemap.rig.Rig, optional
        The rig of ``fit.wireframe``, if already made; default a new one.
    renderer : render.offscreen.OffscreenRenderer, optional
        A renderer of this face at the job's size (``facemap.video.frames.open_renderer``),
        kept open; default a new one.
    times : StageTimes, optional
        Filled with the seconds spent per stage.

    Returns
    -------
    Path
        ``output``.
    """
    from ..speech.rest import RestEnds, rested_clip
    from ..video import RenderTimes, VideoSettings, render_video

    st = times if times is not None else StageTimes()
    t0 = time.perf_counter()
    s = spoken if spoken is not None else say(job)
    settings = VideoSettings(fps=job.fps, size=job.size, msaa=job.msaa)
    # the commands' own clip (facemap.cli.speech makes it with the same function)
    clip = rested_clip(s.timeline, s.audio, s.sample_rate, s.duration_ms, fps=job.fps,
                       rest=RestEnds(job.lead_in, job.tail), blinks=job.blinks, idle=job.idle, seed=job.seed,
                       motion=job.motion, expressions=s.expressions, accent=s.accent,
                       expression_ramp=job.expression_ramp)
    rested, audio = clip.rested, clip.audio
    t1 = time.perf_counter()
    st.speech += t1 - t0
    rt = RenderTimes()
    path = render_video(output, photo, fit, rested.track, duration_ms=rested.duration_ms, audio=audio,
                        sample_rate=s.sample_rate, settings=settings, times=rt, context=context, rig=rig,
                        renderer=renderer)
    st.render += rt.render
    st.encode += time.perf_counter() - t1 - rt.render
    st.frames += rt.frames
    st.extra["setup"] = round(st.extra.get("setup", 0.0) + rt.setup, 4)
    st.extra["encoder_cpu"] = round(st.extra.get("encoder_cpu", 0.0) + rt.encoder_cpu, 4)
    return path
