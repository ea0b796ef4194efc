"""``facemap play``: one utterance in a window, with sound, the mouth on the audio clock.

Every frame asks the utterance's playback clock (``facemap.live.audio_out``) how
much has been heard and draws ``rig.pose(track.sample(t_ms))`` -- so when the
renderer is late a frame is skipped, never the sound, and the mouth is never
more than one frame from what is heard.  Without a sound device the same
loop runs on the wall clock, silently.

Keys: ``R`` replay, ``Space`` pause/resume, ``W`` wireframe overlay,
``Q``/``Esc`` quit.

``Player`` (the utterance, its clock and the pose at any instant) knows no
window; ``run_window`` is the glfw loop (``render.window.FaceWindow``) around
it, paced to a frame rate.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .clocks import Output, WallOutput, WallPlayback
from ..errors import FacemapError

__all__ = [
    "Utterance",
    "utterance_from_text",
    "utterance_from_audio",
    "utterance_from_timeline",
    "FrameRecord",
    "Player",
    "run_window",
]


@dataclass(frozen=True, eq=False)
class Utterance:
    """Something to say: sound (optional) and the control track that goes with it.

    Attributes
    ----------
    track : ControlTrack
        Controls over time, ms from the first sample.
    duration : float
        Seconds: the sound's length, or the track's when there is no sound.
    audio : ndarray of shape (S,), int16, or None
    sample_rate : int or None
    label : str
        What it is (the text, or the file names), for the window title.
    """

    track: object
    duration: float
    audio: np.ndarray | None = None
    sample_rate: int | None = None
    label: str = ""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {self.duration}")
        if (self.audio is None) != (self.sample_rate is None):
            raise ValueError("audio and sample_rate go together")


def _track(timeline, *, end_ms: int, blinks: bool, idle: bool, seed: int, step_ms: int, motion: str | None = None,
           accent=None, expressions=None, audio=None, sample_rate=None, expression_ramp: int = 250):
    """The utterance's control track; ``motion`` None: as before ``--motion`` existed."""
    from ..speech import MotionConfig, accents, control_track

    m = None if motion is None else MotionConfig(motion)
    if m is not None and m.active and accent is None:
        accent = accents(timeline, audio=audio, sample_rate=sample_rate)
    return control_track(timeline, step=step_ms, end=end_ms, blinks=blinks, idle=idle, seed=seed, motion=m,
                         accent=accent, expressions=expressions, expression_ramp=expression_ramp)


def utterance_from_text(text: str, *, voice: str = "en-us", rate: int = 175, blinks: bool = True,
                        idle: bool = True, seed: int = 0, step_ms: int = 10, motion: str | None = None,
                        expression_ramp: int = 250) -> Utterance:
    """Speak ``text`` with espeak-ng (``TextError``/``VoiceError``/``TagError`` on bad input).

    Inline tags (``[smile] Hi!``, ``facemap.speech.tags``) set expressions
    where they stand; ``motion`` is a ``facemap.speech.motion`` level.
    """
    from ..speech import accents, speak

    said = speak(text, voice=voice, rate=rate)
    sp = said.speech
    tr = _track(sp.timeline, end_ms=sp.duration, blinks=blinks, idle=idle, seed=seed, step_ms=step_ms,
                motion=motion, accent=accents(sp.timeline, stress=said.synthesis.stress),
                expressions=said.expressions, expression_ramp=expression_ramp)
    return Utterance(tr, sp.audio.size / sp.sample_rate, sp.audio, sp.sample_rate, label=text)


def utterance_from_audio(path: str | os.PathLike, transcript: str | None = None, *, blinks: bool = True,
                         idle: bool = True, seed: int = 0, step_ms: int = 10, motion: str | None = None) -> Utterance:
    """A recording: aligned to ``transcript`` if given, else recognised (pocketsphinx)."""
    from ..speech import recognize_file

    sp = recognize_file(path, transcript)
    tr = _track(sp.timeline, end_ms=sp.duration, blinks=blinks, idle=idle, seed=seed, step_ms=step_ms,
                motion=motion, audio=sp.audio, sample_rate=sp.sample_rate)
    return Utterance(tr, sp.audio.size / sp.sample_rate, sp.audio, sp.sample_rate, label=os.fspath(path))


def utterance_from_timeline(path: str | os.PathLike, audio: str | os.PathLike | None = None, *,
                            timeline_fps: float = 24.0, blinks: bool = True, idle: bool = True, seed: int = 0,
                            step_ms: int = 10, motion: str | None = None, expression_ramp: int = 250) -> Utterance:
    """A timeline file (Rhubarb, Moho, Papagayo, TextGrid), with its sound file if given.

    Its expression track (a ``.json``'s ``"expressions"``, or ``NAME.expr.tsv``
    beside it) is followed too.
    """
    from ..speech import read_audio, read_timeline, samples_to_ms
    from ..speech.formats import read_expressions_of

    tl = read_timeline(path, fps=timeline_fps)
    expressions = read_expressions_of(path)
    samples = rate = None
    end = tl.end
    if audio is not None:
        samples, rate = read_audio(audio)
        end = max(end, samples_to_ms(samples.size, rate))
    if end <= 0:
        raise FacemapError(f"{path}: the timeline is empty")
    tr = _track(tl, end_ms=end, blinks=blinks, idle=idle, seed=seed, step_ms=step_ms, motion=motion,
                expressions=expressions, audio=samples, sample_rate=rate, expression_ramp=expression_ramp)
    dur = samples.size / rate if samples is not None else end / 1000.0
    label = os.fspath(path) + (f" + {os.fspath(audio)}" if audio is not None else "")
    return Utterance(tr, dur, samples, rate, label=label)


@dataclass(frozen=True, eq=False)
class FrameRecord:
    """One drawn frame, for tests and timing.

    Attributes
    ----------
    wall : float
        ``time.monotonic()`` when the frame was posed.
    t : float
        Playback clock the frame was posed for, seconds.
    controls : ndarray of shape (C,), float32
        The controls drawn (``track.sample(t * 1000)``).
    t_shown : float or None
        Playback clock right after the frame was shown (buffer swap), seconds.
    """

    wall: float
    t: float
    controls: np.ndarray
    t_shown: float | None = None


class Player:
    """An utterance, the clock that plays it, and the pose at any instant.

    Parameters
    ----------
    rig : facemap.rig.Rig
    utterance : Utterance
    output : AudioOutput or WallOutput
        Plays the sound; an utterance without sound always runs on the wall clock.
    record : bool
        Keep a ``FrameRecord`` for every posed frame in ``frames``.
    time_source : callable returning float
        Monotonic seconds for the wall clock of an utterance without sound.
    """

    def __init__(self, rig, utterance: Utterance, output: Output, *, record: bool = False,
                 time_source: Callable[[], float] = time.monotonic) -> None:
        self.rig = rig
        self.utterance = utterance
        self.output = output if utterance.audio is not None else WallOutput(time_source=time_source,
                                                                            reason="the utterance has no sound")
        self._time_source = time_source
        self.playback = None
        self.record = record
        self.frames: list[FrameRecord] = []

    def start(self) -> None:
        """Start (or restart) playing from the first sample."""
        u = self.utterance
        if u.audio is not None:
            self.playback = self.output.play(u.audio, u.sample_rate)
        else:
            self.playback = WallPlayback(u.duration, self._time_source)

    replay = start

    def toggle_pause(self) -> bool:
        """Pause or resume; returns True when now paused."""
        pb = self.playback
        if pb is None or pb.done:
            return False
        if pb.playing:
            pb.pause()
            return True
        pb.resume()
        return False

    def clock(self) -> float:
        """Seconds of the utterance heard so far (0 before ``start``)."""
        return 0.0 if self.playback is None else self.playback.now()

    @property
    def done(self) -> bool:
        return self.playback is not None and self.playback.done

    def controls_at(self, t: float) -> np.ndarray:
        return self.utterance.track.sample(t * 1000.0)

    def nodes_at(self, t: float) -> np.ndarray:
        """Node positions (N, 2) for clock time ``t`` seconds (a ``FaceWindow`` frame source)."""
        c = self.controls_at(t)
        if self.record:
            self.frames.append(FrameRecord(time.monotonic(), float(t), c))
        return self.rig.pose(c)

    def mark_shown(self) -> None:
        """Note the clock after the last posed frame was shown (called after the swap)."""
        if self.record and self.frames and self.frames[-1].t_shown is None:
            f = self.frames[-1]
            self.frames[-1] = FrameRecord(f.wall, f.t, f.controls, self.clock())

    def stop(self) -> None:
        if self.playback is not None:
            self.playback.stop()


def _pace(next_t: float, period: float) -> float:
    """Sleep until ``next_t`` (perf_counter seconds); the next deadline."""
    now = time.perf_counter()
    if next_t > now:
        time.sleep(next_t - now)
        return next_t + period
    return max(next_t + period, now - period)  # late: do not try to catch up in a burst


def install_keys(window, handlers: dict[int, Callable[[], None]]) -> Callable:
    """Route glfw keys in ``handlers`` to them and every other key to the window's own handling.

    ``FaceWindow`` installs its own key callback (W, 1-4, Q, Esc); glfw keeps
    one callback per window, so ours replaces it and forwards what it does
    not handle.  Returns the callback (``on_key(window, key, scancode,
    action, mods)``), which tests call to press keys.
    """
    import glfw

    def on_key(win, key, scancode, action, mods) -> None:
        if action != glfw.PRESS:
            return
        fn = handlers.get(key)
        if fn is not None:
            fn()
        else:
            window.handle_key(key)

    glfw.set_key_callback(window.window, on_key)
    return on_key


def run_window(player: Player, photo: np.ndarray, wireframe, *, size: tuple[int, int] | None = None,
               fps: float = 60.0, title: str | None = None, overlay: bool = False, exit_at_end: bool = False,
               max_seconds: float | None = None, visible: bool = True,
               on_frame: Callable[[object, Callable, int], None] | None = None) -> int:
    """Play ``player`` in a window until it is closed.

    Parameters
    ----------
    player : Player
    photo : ndarray of shape (H, W, 3), uint8 BGR
    wireframe : Wireframe
    size : (W, H), optional
        Window size (default: the photo's, shrunk to 1280 x 720).
    fps : float
        Most frames per second drawn (the loop sleeps between frames).
    overlay : bool
        Start with the wireframe overlay on.
    exit_at_end : bool
        Close the window when the utterance has been heard.
    max_seconds : float, optional
        Close after this long (tests).
    on_frame : callable (window, press, n), optional
        Called after each shown frame with the ``FaceWindow``, a ``press(key)``
        function that sends a glfw key through the window's key handling, and
        the number of frames shown (tests use it to press keys).

    Returns
    -------
    int
        Frames shown.
    """
    import glfw

    from facemap.mapping.iris import irises_for
    from render.window import FaceWindow

    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise ValueError(f"fps must be 1-240, got {fps}")
    win = FaceWindow(photo, wireframe, size=size, title=title or f"facemap: {player.utterance.label[:60]}",
                     rig=player.rig, clock=player.clock, frame_source=player.nodes_at, visible=visible,
                     vsync=True, irises=irises_for(photo, wireframe))
    try:
        win.overlay = overlay
        on_key = install_keys(win, {glfw.KEY_R: player.replay, glfw.KEY_SPACE: player.toggle_pause})

        def press(key: int) -> None:
            on_key(win.window, key, 0, glfw.PRESS, 0)
        out = player.output
        if hasattr(out, "wait_running"):
            out.wait_running(timeout=3.0)  # a just-opened device may sit still a while
        player.start()
        period = 1.0 / fps
        t_end = None if max_seconds is None else time.monotonic() + max_seconds
        next_t = time.perf_counter()
        shown = 0
        ended = False
        while win.step():
            player.mark_shown()
            shown += 1
            if on_frame is not None:
                on_frame(win, press, shown)
            if exit_at_end and player.done:
                if ended:
                    break
                ended = True  # show one more frame: the pose at the very end
            if t_end is not None and time.monotonic() >= t_end:
                break
            next_t = _pace(next_t, period)
        return shown
    finally:
        player.stop()
        win.close()
