"""Kiosk: a long-running talking head that says each text it is given, in order.

``KioskSession`` is the whole behaviour without any window or socket:

* ``say(text, voice=...)`` queues an utterance (thread-safe; called by the
  HTTP handlers and the stdin reader) and returns its id;
* a worker thread synthesises queued texts (espeak-ng) and turns their
  timelines into control tracks, so the render loop never waits for TTS;
* ``tick()``, called once per drawn frame by the render loop, starts the next
  ready utterance when the previous one has been heard, asks the utterance's
  playback clock (the audio clock) where it is, and returns the nodes to draw;
* ``stop()`` cuts the current utterance short (and optionally the queue);
* ``status()`` and ``health()`` describe it all as JSON-ready dicts.

Between and during utterances the face idles: blinks, a slight head sway
and (with ``motion`` other than ``none``) idle gaze from the speech layer's
passes run on the session's own time, so they flow on across utterance
boundaries; an utterance drives the mouth controls and adds its own
expressions (inline tags, ``[smile] Welcome!``, timed by espeak-ng's SSML
marks) and speech-driven motion (nods, brows, head turns), which ramp out
when it ends.  With a ``looker`` (``facemap.live.camera.VisitorTracker``:
the visitor's face in a camera frame) the eyes follow the visitor by a
smooth pursuit; with nobody there they idle.

``Recorder`` keeps what was shown (the node positions of each frame at a
fixed rate, a few kB a frame rather than megabytes of pixels), idle included,
in wall-clock time, and what was said (the samples played, placed at the
session time they were heard) and, at the end, renders the frames offscreen
and muxes them with the sound through ``facemap.export``; the recording
starts and ends with the face at rest for at least two frames.
``run_headless`` is the window-less render loop.
"""

from __future__ import annotations

import collections
import itertools
import queue
import re
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .audio_out import TimeSource
from ..controls import CONTROL_NAMES, clip, neutral
from ..errors import FacemapError

__all__ = [
    "KioskConfig",
    "KioskError",
    "BadRequest",
    "TooLarge",
    "QueueFull",
    "Unavailable",
    "KioskSession",
    "Ambient",
    "FrameState",
    "Recorder",
    "run_headless",
    "run_window",
    "Face",
    "STATES",
]

#: Utterance states, in the order an utterance goes through them.
STATES = ("queued", "synthesizing", "ready", "speaking", "done", "stopped", "cancelled", "failed")
_PENDING = ("queued", "synthesizing", "ready")
_VOICE_RE = re.compile(r"^[A-Za-z0-9_+./-]{1,64}$")
# Seconds to hand the eyes from the idle gaze to the visitor and back.
_LOOK_BLEND_S = 0.3


_BLINKS = (CONTROL_NAMES.index("blink_l"), CONTROL_NAMES.index("blink_r"))  # the lids, as an index: list(_BLINKS)


class KioskError(FacemapError):
    """A request the kiosk refuses; ``status`` is the HTTP status that says why."""

    status = 400


class BadRequest(KioskError):
    """Malformed: not JSON, no text, empty text, unknown voice (HTTP 400)."""

    status = 400


class TooLarge(KioskError):
    """Text or body over the limit (HTTP 413)."""

    status = 413


class QueueFull(KioskError):
    """Too many utterances waiting (HTTP 429)."""

    status = 429


class Unavailable(KioskError):
    """The session is shutting down (HTTP 503)."""

    status = 503


@dataclass(frozen=True)
class KioskConfig:
    """Limits and defaults of a kiosk session.

    Attributes
    ----------
    max_queue : int
        Utterances waiting (queued, synthesising or ready) before ``say`` refuses.
    max_text_chars : int
        Longest text accepted, characters (at most espeak's ``MAX_TEXT_CHARS``).
    voice : str
        Default espeak-ng voice.
    rate : int
        Speaking rate, words per minute.
    history : int
        Finished utterances remembered for ``status``.
    seed : int
        Seeds the idle motion and blinks.
    idle : bool
        Blink and sway (False: a still face, for tests).
    track_step_ms : int
        Control-track sampling step, ms (the renderer interpolates between samples).
    move_threshold : float
        Change of a mouth control that counts as "the mouth moved" (latency stamps).
    motion : str
        ``none``, ``subtle`` or ``lively`` (``facemap.speech.motion``):
        idle gaze, speech-driven nods, brows and turns; ``none`` also stops
        the idle sway.
    expression_ramp : int
        Time an inline tag's expression takes to come (and, after the
        utterance, to go), ms.
    """

    max_queue: int = 16
    max_text_chars: int = 1000
    voice: str = "en-us"
    rate: int = 175
    history: int = 256
    seed: int = 0
    idle: bool = True
    track_step_ms: int = 10
    move_threshold: float = 0.02
    motion: str = "subtle"
    expression_ramp: int = 250

    def __post_init__(self) -> None:
        from ..speech.tts import MAX_TEXT_CHARS, RATE_RANGE

        for name, lo, hi in (("max_queue", 1, 10000), ("max_text_chars", 1, MAX_TEXT_CHARS),
                             ("history", 1, 100000), ("track_step_ms", 1, 100)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"KioskConfig.{name} must be an integer {lo}-{hi}, got {v!r}")
        if not isinstance(self.voice, str) or not _VOICE_RE.match(self.voice):
            raise ValueError(f"KioskConfig.voice must be a voice name such as 'en-us', got {self.voice!r}")
        if isinstance(self.rate, bool) or not isinstance(self.rate, int) or not RATE_RANGE[0] <= self.rate <= RATE_RANGE[1]:
            raise ValueError(f"KioskConfig.rate must be {RATE_RANGE[0]}-{RATE_RANGE[1]} words per minute, got {self.rate!r}")
        if not (np.isfinite(self.move_threshold) and 0 < self.move_threshold < 1):
            raise ValueError(f"KioskConfig.move_threshold must be in (0, 1), got {self.move_threshold}")
        from ..speech.motion import MOTION_LEVELS

        if self.motion not in MOTION_LEVELS:
            raise ValueError(f"KioskConfig.motion must be one of {', '.join(MOTION_LEVELS)}, got {self.motion!r}")
        r = self.expression_ramp
        if isinstance(r, bool) or not isinstance(r, int) or not 0 <= r <= 10_000:
            raise ValueError(f"KioskConfig.expression_ramp must be 0-10000 ms, got {r!r}")


# ------------------------------------------------------------------ ambient


class Ambient:
    """Idle controls (blinks, head sway) at any session time, in seconds.

    The speech layer's passes run over a silent timeline in chunks of
    ``chunk_s``: each chunk gets its own blink schedule (seed + chunk
    number), and the sway is ``idle_motion`` evaluated at absolute session
    time, so it is continuous across chunks and never repeats.

    Parameters
    ----------
    seed : int
    chunk_s : float
        Chunk length, seconds.
    step_ms : int
        Sampling step of each chunk's track, ms.
    enabled : bool
        False: always the neutral controls.
    motion : str or None
        ``facemap.speech.motion`` level: scales the sway and adds idle gaze
        (each chunk's gaze schedule starts and ends on the listener, so it
        is continuous across chunks).  None: sway only, as before.
    """

    def __init__(self, *, seed: int = 0, chunk_s: float = 60.0, step_ms: int = 20, enabled: bool = True,
                 motion: str | None = None) -> None:
        if not (np.isfinite(chunk_s) and 1.0 <= chunk_s <= 3600.0):
            raise ValueError(f"chunk_s must be 1-3600 seconds, got {chunk_s}")
        from ..speech.motion import MotionConfig

        self.motion = None if motion is None else MotionConfig(motion)
        self.seed = int(seed)
        self.chunk_ms = int(round(chunk_s * 1000))
        self.step_ms = int(step_ms)
        self.enabled = enabled
        self._cache: dict[int, object] = {}
        self._lock = threading.Lock()
        self._neutral = neutral()

    def _chunk(self, k: int):
        with self._lock:
            tr = self._cache.get(k)
            if tr is not None:
                return tr
        from ..speech import Phoneme, PhonemeTimeline, control_track, idle_motion

        tl = PhonemeTimeline.from_tuples([(0, self.chunk_ms, Phoneme.SIL)])
        tr = control_track(tl, step=self.step_ms, blinks=True, idle=False, seed=self.seed + 7919 * k)
        m = self.motion
        scale = 1.0 if m is None else m.idle
        if scale:
            sway = idle_motion(tr.times + k * self.chunk_ms, seed=self.seed, scale=scale)
            tr = tr.with_columns(**{name: tr.column(name) + v for name, v in sway.items()})
        if m is not None and m.active:
            from ..speech.gaze import GazeConfig, add_gaze, gaze_schedule

            tr = add_gaze(tr, gaze_schedule(self.chunk_ms, seed=self.seed + 0x6A2E + 7919 * k,
                                            config=GazeConfig(scale=m.gaze)))
        with self._lock:
            self._cache[k] = tr
            for old in [c for c in self._cache if c < k - 1]:  # keep two chunks: memory stays flat
                del self._cache[old]
        return tr

    def prepare(self, t: float) -> None:
        """Compute the chunk after the one holding ``t`` ahead of time (off the render thread)."""
        if self.enabled:
            self._chunk(int(t * 1000) // self.chunk_ms + 1)

    def needs_prepare(self, t: float) -> bool:
        """Whether ``t`` is in the last 20 % of its chunk and the next one is not ready yet."""
        if not self.enabled:
            return False
        ms = max(0.0, t * 1000.0)
        k = int(ms // self.chunk_ms)
        return ms - k * self.chunk_ms > 0.8 * self.chunk_ms and (k + 1) not in self._cache

    def controls(self, t: float) -> np.ndarray:
        """Control vector (C,) float32 at session time ``t`` seconds (>= 0)."""
        if not self.enabled:
            return self._neutral.copy()
        ms = max(0.0, t * 1000.0)
        k = int(ms // self.chunk_ms)
        return self._chunk(k).sample(ms - k * self.chunk_ms)


# ---------------------------------------------------------------- utterance


@dataclass(eq=False)
class _Utterance:
    """One text through the kiosk (mutable, guarded by the session lock)."""

    id: str
    text: str
    voice: str
    rate: int
    source: str
    t_request: float  # time.monotonic() stamps for latency figures
    state: str = "queued"
    error: str | None = None
    speech: object = None
    track: object = None
    playback: object = None
    t_ready: float | None = None
    t_start: float | None = None  # session time its sample 0 was heard
    t_first_move: float | None = None
    t_end: float | None = None
    duration_ms: int | None = None
    audio_kind: str | None = None  # "audio" (a device played it) or "wall"
    first_sample_time: float | None = None  # time.monotonic() its sample 0 reached the DAC
    recorded: bool = False

    def release(self) -> None:
        """Drop the samples and the track once said (a kiosk runs for days; the history stays small)."""
        pb = self.playback
        if pb is not None:
            self.audio_kind = getattr(pb, "kind", None)
            self.first_sample_time = getattr(pb, "first_sample_time", None)
        self.speech = self.track = self.playback = None

    def as_dict(self) -> dict:
        d = {"id": self.id, "state": self.state, "text": self.text if len(self.text) <= 80 else self.text[:77] + "...",
             "voice": self.voice, "source": self.source}
        if self.error:
            d["error"] = self.error
        if self.duration_ms is not None:
            d["duration_ms"] = self.duration_ms
        lat = self.latencies()
        if lat:
            d["latency_ms"] = lat
        return d

    def latencies(self) -> dict:
        out = {}
        if self.t_ready is not None:
            out["ready"] = round((self.t_ready - self.t_request) * 1000, 1)
        pb = self.playback
        first, kind = (pb.first_sample_time, pb.kind) if pb is not None else (self.first_sample_time, self.audio_kind)
        if first is not None and kind == "audio":
            out["first_sample"] = round((first - self.t_request) * 1000, 1)
        if self.t_first_move is not None:
            out["first_move"] = round((self.t_first_move - self.t_request) * 1000, 1)
        return out


@dataclass(frozen=True, eq=False)
class FrameState:
    """What one ``tick`` decided to draw.

    Attributes
    ----------
    t : float
        Session time, seconds.
    nodes : ndarray of shape (N, 2), float32
        Node positions, image pixels of the current face.
    controls : ndarray of shape (C,), float32
    utterance : str or None
        Id of the utterance being spoken.
    utterance_t : float or None
        Its playback clock, seconds (what the mouth was posed for).
    face : int
        Index of the face (photo + fit) drawn; changes on a camera refit.
    settling : bool
        The last utterance's expressions and motion are still ramping out
        (not yet the idle face).
    idle_controls : ndarray of shape (C,), float32, optional
        The idle face's controls of this frame (ambient, gaze), without what
        the utterance adds: what a rest frame in its place shows.
    """

    t: float
    nodes: np.ndarray
    controls: np.ndarray
    utterance: str | None = None
    utterance_t: float | None = None
    face: int = 0
    settling: bool = False
    idle_controls: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Face:
    """A photo and its rig (what the kiosk draws)."""

    photo: np.ndarray  # (H, W, 3) uint8 BGR
    fit: object  # facemap.fitfile.Fit
    rig: object  # facemap.rig.Rig


class KioskSession:
    """The kiosk's state: queue, TTS worker, current utterance, idle face.

    Parameters
    ----------
    face : Face
        The photo, fit and rig to draw.
    output : AudioOutput or WallOutput
        Where the sound goes; its playbacks are the clocks the mouth follows.
    config : KioskConfig, optional
    time_source : callable returning float
        Monotonic seconds for the session time (idle motion, recording);
        inject a ``ManualClock`` (the same one the ``WallOutput`` uses) to run
        faster than real time.
    synthesize : callable, optional
        ``synthesize(text, voice=, rate=) -> Speech``; espeak-ng by default.
    recorder : Recorder, optional
        Gets every frame and every utterance's sound.
    on_event : callable taking (str, dict), optional
        Told about state changes (``"speaking"``, ``"done"`` ...): logging.
    looker : object with ``target() -> (gaze_x, gaze_y) or None``, optional
        Where the visitor is (``facemap.live.camera.VisitorTracker``); the
        eyes pursue it (``facemap.speech.gaze.Pursuit``) while it is there.
    pursuit : PursuitConfig, optional
    """

    def __init__(self, face: Face, output, *, config: KioskConfig | None = None,
                 time_source: TimeSource = time.monotonic, synthesize: Callable | None = None,
                 recorder: "Recorder | None" = None, on_event: Callable[[str, dict], None] | None = None,
                 looker=None, pursuit=None) -> None:
        from ..controls import CONTROL_NAMES
        from ..speech.gaze import Pursuit, PursuitConfig

        self.config = cfg = config or KioskConfig()
        self.output = output
        self._src = time_source
        self._t0 = time_source()
        # espeak-ng's own synthesis also gives stress marks (speech motion) and SSML marks (tags).
        self._own_tts = synthesize is None
        if synthesize is None:
            from ..speech import synthesize
        self._synthesize = synthesize
        self.looker = looker
        self._pursuit = Pursuit(pursuit or PursuitConfig())
        self._look_w = 0.0  # 0: idle gaze, 1: on the visitor (blended over _LOOK_BLEND_S)
        self._talk_w = 0.0  # 0: idle, 1: speaking (the idle gaze stays nearer the listener)
        self._last_tick: float | None = None
        self._gaze = np.array([CONTROL_NAMES.index("gaze_x"), CONTROL_NAMES.index("gaze_y")])
        self._fade: tuple[float, np.ndarray] | None = None  # (session time, body offsets) of the last utterance
        self.recorder = recorder
        self.on_event = on_event or (lambda name, info: None)
        self.faces: list[Face] = [face]
        self.ambient = Ambient(seed=cfg.seed, enabled=cfg.idle, motion=cfg.motion)
        self._lock = threading.RLock()
        self._pending: collections.deque[_Utterance] = collections.deque()
        self._history: collections.OrderedDict[str, _Utterance] = collections.OrderedDict()
        self._current: _Utterance | None = None
        self._ids = itertools.count(1)
        self._jobs: queue.Queue = queue.Queue()
        self._voices_ok: set[str] = set()
        self._voices_bad: collections.OrderedDict[str, str] = collections.OrderedDict()
        self._closed = False
        self._paused = False
        self._ambient_asked = False
        self._idle = threading.Condition(self._lock)
        self.frames = 0
        from ..speech.visemes import MOUTH_INDEX

        self._mouth = MOUTH_INDEX
        # What an utterance adds on top of the idle face besides the mouth: expressions, gaze
        # tags, speech motion (blinks stay the ambient's).
        body = np.ones(len(CONTROL_NAMES), bool)
        body[MOUTH_INDEX] = False
        body[[CONTROL_NAMES.index("blink_l"), CONTROL_NAMES.index("blink_r")]] = False
        self._body = np.flatnonzero(body)
        self._worker = threading.Thread(target=self._work, name="kiosk-tts", daemon=True)
        self._worker.start()

    # ------------------------------------------------------------ threads

    def now(self) -> float:
        """Session time, seconds since the session started."""
        return self._src() - self._t0

    def _work(self) -> None:
        while True:
            item = self._jobs.get()
            if item is None:
                return
            if item == "ambient":
                self.ambient.prepare(self.now())
                continue
            with self._lock:
                if item.state != "queued":  # cancelled while waiting
                    continue
                item.state = "synthesizing"
            try:
                sp, tr = self._prepare(item)
            except Exception as e:  # noqa: BLE001 - a failed utterance must not kill the kiosk
                with self._lock:
                    item.state = "failed"
                    item.error = " ".join(str(e).split()) or type(e).__name__
                    self._idle.notify_all()
                self.on_event("failed", item.as_dict())
                continue
            with self._lock:
                if item.state == "synthesizing":
                    item.speech, item.track = sp, tr
                    item.duration_ms = int(sp.duration)
                    item.t_ready = time.monotonic()
                    item.state = "ready"
            # Idle chunks are computed here, between utterances, not in a frame.
            self.ambient.prepare(self.now())

    def _prepare(self, item) -> tuple:
        """(Speech, ControlTrack) of an utterance: mouth, expressions of its tags, speech motion."""
        from ..speech.motion import MotionConfig, accents
        from ..speech.pipeline import control_track
        from ..speech.tags import has_tags

        cfg = self.config
        motion = MotionConfig(cfg.motion)
        expressions = accent = None
        if self._own_tts or has_tags(item.text):
            from ..speech.expression import speak

            said = speak(item.text, voice=item.voice, rate=item.rate)
            sp, expressions = said.speech, said.expressions
            accent = accents(sp.timeline, stress=said.synthesis.stress)
        else:
            sp = self._synthesize(item.text, voice=item.voice, rate=item.rate)
            if motion.active:
                accent = accents(sp.timeline, audio=sp.audio, sample_rate=sp.sample_rate)
        tr = control_track(sp.timeline, step=cfg.track_step_ms, blinks=False, idle=False,
                           motion=motion if motion.active else None, accent=accent, expressions=expressions,
                           expression_ramp=cfg.expression_ramp)
        return sp, tr

    # ---------------------------------------------------------------- API

    def check_voice(self, voice: str) -> str:
        """``voice`` if espeak-ng knows it, else ``BadRequest`` naming it."""
        if not isinstance(voice, str) or not _VOICE_RE.match(voice):
            raise BadRequest(f"voice must be a voice name such as 'en-us' (letters, digits, +-_./), got {voice!r}")
        if voice in self._voices_ok:
            return voice
        if voice in self._voices_bad:
            raise BadRequest(self._voices_bad[voice])
        from ..speech.errors import VoiceError

        try:
            self._synthesize("a", voice=voice, rate=self.config.rate)
        except VoiceError as e:
            msg = " ".join(str(e).split())
            with self._lock:
                self._voices_bad[voice] = msg
                while len(self._voices_bad) > 256:  # bounded: a client cannot grow it forever
                    self._voices_bad.popitem(last=False)
            raise BadRequest(msg) from None
        self._voices_ok.add(voice)
        return voice

    def _check_sayable(self, text: str, voice: str, rate: int) -> None:
        """``BadRequest`` for a text with nothing to say: no letter or digit (punctuation, symbols, emoji)."""
        from ..speech.errors import TextError
        from ..speech.tts import check_speakable

        try:
            check_speakable(text)
        except TextError as e:
            raise BadRequest(" ".join(str(e).split())) from None

    def say(self, text, voice: str | None = None, *, rate: int | None = None, source: str = "api") -> str:
        """Queue ``text``; returns its id (``"u1"``, ``"u2"`` ...).

        ``text`` may hold inline tags (``[smile] Welcome!``,
        ``facemap.speech.tags``); they are checked here.

        Raises
        ------
        BadRequest
            Text not a string, empty, whitespace or with nothing to say
            (punctuation only, or only tags); an unknown or malformed tag
            (the message names it); unknown voice; bad rate.
        TooLarge
            Text over ``max_text_chars``.
        QueueFull
            ``max_queue`` utterances already waiting.
        Unavailable
            The session is closing.
        """
        from ..speech.tts import RATE_RANGE

        cfg = self.config
        if not isinstance(text, str):
            raise BadRequest(f"text must be a string, got {type(text).__name__}")
        if len(text) > cfg.max_text_chars:
            raise TooLarge(f"text is {len(text)} characters, over the limit of {cfg.max_text_chars}")
        text = text.strip()
        if not text:
            raise BadRequest("text is empty: there is nothing to say")
        if rate is None:
            rate = cfg.rate
        if isinstance(rate, bool) or not isinstance(rate, int) or not RATE_RANGE[0] <= rate <= RATE_RANGE[1]:
            raise BadRequest(f"rate must be an integer {RATE_RANGE[0]}-{RATE_RANGE[1]} (words per minute), got {rate!r}")
        voice = self.check_voice(cfg.voice if voice is None else voice)
        from ..speech.tags import TagError, has_tags, parse_tags

        spoken = text
        if has_tags(text):
            try:
                spoken = parse_tags(text).spoken.strip()
            except TagError as e:
                raise BadRequest(" ".join(str(e).split())) from None
            if not spoken:
                raise BadRequest("text has only tags: there is nothing to say")
        if not any(ch.isalnum() for ch in spoken):
            self._check_sayable(spoken, voice, rate)
        with self._lock:
            if self._closed:
                raise Unavailable("the kiosk is shutting down")
            if len(self._pending) >= cfg.max_queue:
                raise QueueFull(f"{len(self._pending)} utterances are waiting (limit {cfg.max_queue}); try again later")
            item = _Utterance(id=f"u{next(self._ids)}", text=text, voice=voice, rate=rate, source=source,
                              t_request=time.monotonic())
            self._pending.append(item)
            self._remember(item)
        self._jobs.put(item)
        self.on_event("queued", item.as_dict())
        return item.id

    def _remember(self, item: _Utterance) -> None:
        h = self._history
        h[item.id] = item
        if len(h) > self.config.history:
            # Forget the oldest finished ones; waiting and current ones stay.
            for k in [k for k, v in h.items() if v.state not in _PENDING + ("speaking",)]:
                if len(h) <= self.config.history:
                    break
                del h[k]

    def stop(self, *, clear: bool = False) -> dict:
        """Cut the current utterance short; with ``clear``, cancel every waiting one too."""
        with self._lock:
            cur = self._current
            stopped = None
            if cur is not None and cur.state == "speaking":
                cur.playback.stop()
                cur.state = "stopped"
                stopped = cur.id
            cleared = []
            if clear:
                for it in self._pending:
                    it.state = "cancelled"
                    it.release()
                    cleared.append(it.id)
                self._pending.clear()
            self._idle.notify_all()
        return {"stopped": stopped, "cleared": cleared}

    def pause(self) -> None:
        """Hold the current utterance (and do not start the next)."""
        with self._lock:
            self._paused = True
            if self._current is not None:
                self._current.playback.pause()

    def resume(self) -> None:
        with self._lock:
            self._paused = False
            if self._current is not None:
                self._current.playback.resume()

    @property
    def paused(self) -> bool:
        return self._paused

    def state(self) -> str:
        with self._lock:
            if self._closed:
                return "closed"
            if self._paused:
                return "paused"
            return "speaking" if self._current is not None else "idle"

    def status(self) -> dict:
        """JSON-ready: state, current id, queue length, per-id states (most recent last)."""
        with self._lock:
            cur = self._current
            return {
                "state": self.state(),
                "current": cur.id if cur is not None else None,
                "current_t": round(cur.playback.now(), 3) if cur is not None else None,
                "queue": len(self._pending),
                "queue_limit": self.config.max_queue,
                "utterances": {k: v.as_dict() for k, v in self._history.items()},
            }

    def utterance(self, uid: str) -> dict | None:
        with self._lock:
            it = self._history.get(uid)
            return None if it is None else it.as_dict()

    def health(self) -> dict:
        return {"ok": not self._closed and self._worker.is_alive(), "audio": getattr(self.output, "kind", "?"),
                "uptime_s": round(self.now(), 3), "frames": self.frames}

    def idle(self) -> bool:
        """Nothing waiting, nothing being said, and the last utterance's expressions ramped out."""
        with self._lock:
            return not self._pending and self._current is None and self._fade is None

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until ``idle()`` (someone must be calling ``tick``); False on timeout."""
        end = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            while not (not self._pending and self._current is None and self._fade is None):
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._idle.wait(timeout=min(0.05, left) if left is not None else 0.05)
        return True

    # --------------------------------------------------------------- faces

    @property
    def face(self) -> Face:
        return self.faces[-1]

    def set_face(self, face: Face) -> int:
        """Draw ``face`` from the next frame on (a camera refit); returns its index."""
        with self._lock:
            self.faces.append(face)
            return len(self.faces) - 1

    # ---------------------------------------------------------------- tick

    def _finish(self, cur: _Utterance, now: float) -> None:
        pb = cur.playback
        if cur.track is not None and pb is not None:
            u = cur.track.sample(pb.now() * 1000.0)
            off = u[self._body] - neutral()[self._body]
            if np.any(off):
                self._fade = (now, off)
        if cur.state == "speaking":
            cur.state = "done"
        cur.t_end = now
        if self.recorder is not None and cur.t_start is not None and not cur.recorded:
            heard = pb.now()
            sp = cur.speech
            n = min(sp.audio.size, int(round(heard * sp.sample_rate)))
            self.recorder.add_audio(cur.t_start, sp.audio[:n], sp.sample_rate)
            cur.recorded = True
        cur.release()
        self.on_event(cur.state, cur.as_dict())

    def tick(self) -> FrameState:
        """Advance the session to now; the pose to draw for this frame."""
        now = self.now()
        with self._lock:
            cur = self._current
            if cur is not None and cur.playback.done:
                self._finish(cur, now)
                cur = self._current = None
                self._idle.notify_all()
            if cur is None and not self._paused:
                while self._pending and self._pending[0].state in ("failed", "cancelled"):
                    self._pending.popleft()
                    self._idle.notify_all()
                if self._pending and self._pending[0].state == "ready":
                    cur = self._current = self._pending.popleft()
                    cur.playback = self.output.play(cur.speech.audio, cur.speech.sample_rate)
                    cur.state = "speaking"
                    self.on_event("speaking", cur.as_dict())
            face_idx = len(self.faces) - 1
            face = self.faces[face_idx]
            # Taken under the lock: close() on another thread may release them.
            pb, track = (cur.playback, cur.track) if cur is not None else (None, None)
        if self.ambient.needs_prepare(now) and not self._ambient_asked:
            self._ambient_asked = True
            self._jobs.put("ambient")  # the worker computes the next idle chunk; no frame waits for it
        elif self._ambient_asked and not self.ambient.needs_prepare(now):
            self._ambient_asked = False
        c = self.ambient.controls(now)
        self._look(c, now, speaking=track is not None)
        base = c.copy()
        uid = ut = None
        if track is None and self._fade is not None:
            # The last utterance's expressions and motion ramp out instead of jumping back.
            t_end, off = self._fade
            ramp = max(self.config.expression_ramp, 400) / 1000.0
            w = 1.0 - (0.5 - 0.5 * np.cos(np.pi * min(1.0, (now - t_end) / ramp)))
            if w <= 0:
                self._fade = None
            else:
                c[self._body] += w * off
                c = clip(c)
        if track is not None:
            self._fade = None
            ut = pb.now()
            u = track.sample(ut * 1000.0)
            c[self._mouth] = u[self._mouth]
            c[self._body] += u[self._body] - neutral()[self._body]
            c = clip(c)
            uid = cur.id
            if ut > 0 and cur.t_start is None:
                cur.t_start = now - ut  # when its sample 0 was heard, on the session's time
            if cur.t_first_move is None and np.max(np.abs(u[self._mouth] - track.values[0, self._mouth])) \
                    > self.config.move_threshold:
                cur.t_first_move = time.monotonic()
        nodes = face.rig.pose(c)
        self.frames += 1
        fs = FrameState(t=now, nodes=nodes, controls=c, utterance=uid, utterance_t=ut, face=face_idx,
                        settling=track is None and self._fade is not None, idle_controls=base)
        if self.recorder is not None:
            self.recorder.add_frame(fs)
        return fs

    def _look(self, c: np.ndarray, now: float, speaking: bool = False) -> None:
        """The gaze of this frame in ``c`` (in place): the idle gaze, nearer the listener while
        speaking (Argyle & Cook, ``facemap.speech.gaze``), or the pursuit of the visitor a looker sees."""
        dt = 0.0 if self._last_tick is None else max(0.0, now - self._last_tick)
        self._last_tick = now
        step = dt / _LOOK_BLEND_S
        self._talk_w = min(1.0, self._talk_w + step) if speaking else max(0.0, self._talk_w - step)
        if self._talk_w > 0:
            from ..speech.gaze import GazeConfig

            keep = 1.0 - (1.0 - GazeConfig().speaking_magnitude) * (0.5 - 0.5 * np.cos(np.pi * self._talk_w))
            c[self._gaze] *= keep
        if self.looker is None:
            return
        target = self.looker.target()
        here = target is not None
        if here:
            self._pursuit.step(target, dt)
        else:  # nobody there: the pursuit drifts with the idle gaze, ready to take over smoothly
            self._pursuit.step(c[self._gaze], dt)
        step = dt / _LOOK_BLEND_S
        self._look_w = min(1.0, self._look_w + step) if here else max(0.0, self._look_w - step)
        w = 0.5 - 0.5 * np.cos(np.pi * self._look_w)
        c[self._gaze] = (1.0 - w) * c[self._gaze] + w * self._pursuit.x

    # ------------------------------------------------------------ shutdown

    def close(self) -> None:
        """Stop speaking, stop the worker; the output is the caller's to close."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            cur = self._current
            if cur is not None:
                if cur.state == "speaking":
                    cur.playback.stop()
                    cur.state = "stopped"
                self._finish(cur, self.now())
                self._current = None
            for it in self._pending:
                it.state = "cancelled"
                it.release()
            self._pending.clear()
            self._idle.notify_all()
        self._jobs.put(None)
        self._worker.join(timeout=5.0)

    def __enter__(self) -> "KioskSession":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------- recorder


class Recorder:
    """Collects a session's frames (as node positions) and sound, writes an MP4 at the end.

    What a recording holds: what was shown, in wall-clock (session) time,
    from the first frame drawn to the last -- idle included: the face idling
    while the first line is synthesised, the pauses between lines.  Frame
    ``k`` shows the newest pose drawn at or before ``k / fps`` seconds after
    the first one; each utterance's sound is placed at the session time its
    first sample was heard.  So the recording lasts as long as the kiosk ran
    (``lead + floor(shown_s * fps) + 1 + tail`` frames), however fast the
    machine drew.

    It starts and ends with the face at rest (mouth closed, no utterance) for
    at least ``REST_FRAMES`` frames: ``finish`` (called by ``write``) puts
    rest frames before the first frame if speech began within the first
    ``REST_FRAMES`` (``lead``; the sound moves with them), and adds rest
    frames after the last one if it was not at rest (a kiosk stopped in the
    middle of a sentence; ``tail``).

    Parameters
    ----------
    fps : float
        Frame rate of the recording.
    sample_rate : int
        Rate of the recorded sound, Hz (segments at other rates are resampled).
    """

    #: Frames at rest at each end of a recording, at least.
    REST_FRAMES = 2

    def __init__(self, fps: float = 25.0, sample_rate: int = 22050) -> None:
        if not (np.isfinite(fps) and 1 <= fps <= 120):
            raise ValueError(f"record fps must be 1-120, got {fps}")
        self.fps = float(fps)
        self.sample_rate = int(sample_rate)
        # (face index, nodes (N, 2) or None: pose ``controls`` at write time, controls (C,), at rest,
        #  the idle face's controls (C,): what a rest frame copied from this one shows)
        self.frames: list[tuple[int, np.ndarray | None, np.ndarray, bool, np.ndarray]] = []
        self.segments: list[tuple[float, np.ndarray]] = []  # (session start s, int16 samples at sample_rate)
        self.first_t: float | None = None  # session time of the first frame drawn
        self.last_t: float | None = None  # ... and of the last
        self.lead = 0  # rest frames put before the first frame drawn (finish)
        self.tail = 0  # rest frames put after the last one (finish)
        self._lock = threading.Lock()

    @staticmethod
    def _rest_of(entry, *, eyes_open: bool = False) -> tuple:
        """The same frame as the idle face, mouth at rest (posed at write time); ``eyes_open``: lids up too."""
        from ..speech.visemes import MOUTH_INDEX

        face, _, _, _, base = entry
        c = base.copy()
        c[MOUTH_INDEX] = neutral()[MOUTH_INDEX]
        if eyes_open:
            c[list(_BLINKS)] = neutral()[list(_BLINKS)]
        return (face, None, c, True, c)

    @staticmethod
    def _settled(entry) -> bool:
        """At rest with the eyes open: how a recording may end."""
        return entry[3] and bool(np.all(np.abs(entry[2][list(_BLINKS)] - neutral()[list(_BLINKS)]) < 1e-3))

    def add_frame(self, fs: FrameState) -> None:
        """Record the frame drawn at session time ``fs.t`` (the idle face counts as at rest)."""
        c = np.asarray(fs.controls, np.float32)
        base = c if fs.idle_controls is None else np.asarray(fs.idle_controls, np.float32)
        entry = (fs.face, fs.nodes, c, fs.utterance is None and not fs.settling, base)
        with self._lock:
            if self.first_t is None:
                self.first_t = fs.t
            if self.last_t is not None and fs.t < self.last_t:
                return  # the session clock never runs back; ignore a stale draw
            self.last_t = fs.t
            k = self.lead + int(np.floor((fs.t - self.first_t) * self.fps + 1e-6))
            # Fixed rate: slots the loop skipped keep the pose shown then; extra draws in one slot: the first.
            while self.frames and len(self.frames) < k:
                self.frames.append(self.frames[-1])
            if len(self.frames) == k:
                self.frames.append(entry)

    def add_audio(self, t_start: float, samples: np.ndarray, sample_rate: int) -> None:
        a = np.asarray(samples, dtype=np.int16)
        if int(sample_rate) != self.sample_rate:
            from ..speech.audio import resample

            a = resample(a, int(sample_rate), self.sample_rate)
        with self._lock:
            self.segments.append((float(t_start), a))

    def finish(self) -> None:
        """Rest frames at both ends (see the class docstring); idempotent, ``write`` calls it."""
        n = self.REST_FRAMES
        with self._lock:
            if not self.frames:
                return
            head = next((i for i, f in enumerate(self.frames) if not f[3]), len(self.frames))
            if head < n:
                first_moving = self.frames[min(head, len(self.frames) - 1)]  # all at rest: a short recording
                self.frames[:0] = [self._rest_of(first_moving)] * (n - head)
                self.lead += n - head
            # It ends at rest with the eyes open (stopped mid-sentence or mid-blink: rest frames added).
            end = next((i for i, f in enumerate(reversed(self.frames)) if not self._settled(f)), len(self.frames))
            if end < n:
                self.frames.extend([self._rest_of(self.frames[-1], eyes_open=True)] * (n - end))
                self.tail += n - end

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    @property
    def shown_s(self) -> float:
        """Session seconds from the first frame drawn to the last (the recorder's own wall clock)."""
        return 0.0 if self.first_t is None else self.last_t - self.first_t

    def time_in_recording(self, t: float) -> float:
        """Where session time ``t`` (seconds) falls in the recording, seconds from its start."""
        return t - (self.first_t or 0.0) + self.lead / self.fps

    def audio(self) -> np.ndarray:
        """The recording's sound, int16 (S,), as long as its frames."""
        n = int(round(self.n_frames / self.fps * self.sample_rate))
        out = np.zeros(n, np.int32)
        for t0, a in self.segments:
            s = int(round(self.time_in_recording(t0) * self.sample_rate))
            if s < 0:  # heard before the first frame was drawn: keep what falls inside
                a, s = a[-s:], 0
            e = min(n, s + a.size)
            if e > s:
                out[s:e] += a[: e - s]
        return np.clip(out, -32768, 32767).astype(np.int16)

    def write(self, path, faces: list[Face], *, size: tuple[int, int], renderer_factory=None) -> "object":
        """Render the frames offscreen and write them with the sound to ``path`` (MP4).

        Parameters
        ----------
        faces : list of Face
            ``KioskSession.faces`` (frames name faces by index).
        size : (W, H)
            Video size, even numbers.
        renderer_factory : callable (photo, wireframe, size) -> renderer, optional
            Default ``render.offscreen.OffscreenRenderer``.
        """
        from ..export import write_mp4

        if not self.frames:
            raise ValueError("nothing was recorded (no frames were drawn)")
        self.finish()
        if renderer_factory is None:
            from render.offscreen import OffscreenRenderer

            def renderer_factory(photo, wf, size):
                from facemap.mapping.iris import irises_for

                return OffscreenRenderer(photo, wf, size=size, irises=irises_for(photo, wf))

        frames = list(self.frames)
        audio = self.audio()

        def gen():
            cache: dict[int, object] = {}
            try:
                for face_idx, nodes, c, *_ in frames:
                    r = cache.get(face_idx)
                    if r is None:
                        f = faces[face_idx]
                        r = cache[face_idx] = renderer_factory(f.photo, f.fit.wireframe, size)
                    yield r.render(nodes if nodes is not None else faces[face_idx].rig.pose(c))
            finally:
                for r in cache.values():
                    close = getattr(r, "close", None) or getattr(r, "release", None)
                    if close is not None:
                        close()

        return write_mp4(path, gen(), fps=self.fps, size=tuple(size), n_frames=len(frames), audio=audio,
                         sample_rate=self.sample_rate)


# ---------------------------------------------------------------- headless


def run_headless(session: KioskSession, *, fps: float = 30.0, stop: threading.Event,
                 render: Callable[[FrameState], object] | None = None, sleep: Callable[[float], None] = time.sleep,
                 time_source: TimeSource = time.monotonic) -> int:
    """The window-less render loop: tick at ``fps`` until ``stop`` is set.

    Parameters
    ----------
    session : KioskSession
    fps : float
        Frames per second.
    stop : threading.Event
    render : callable taking FrameState, optional
        Draws the frame (offscreen) -- or anything else a frame should cause.
    sleep, time_source : injected for tests.

    Returns
    -------
    int
        Frames drawn.
    """
    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise ValueError(f"fps must be 1-240, got {fps}")
    period = 1.0 / fps
    n = 0
    next_t = time_source()
    while not stop.is_set():
        fs = session.tick()
        if render is not None:
            render(fs)
        n += 1
        next_t += period
        delay = next_t - time_source()
        if delay > 0:
            sleep(delay)
        elif delay < -5 * period:  # fell far behind (machine busy): don't try to catch up in a burst
            next_t = time_source()
    return n


# ------------------------------------------------------------------ window


def run_window(session: KioskSession, *, stop: threading.Event, size: tuple[int, int] | None = None,
               fps: float = 60.0, visible: bool = True, keys: dict | None = None,
               frame_times: list | None = None, on_frame: Callable[[object, Callable, int], None] | None = None) -> int:
    """The kiosk in a glfw window (``render.window.FaceWindow``) until closed or ``stop`` is set.

    Parameters
    ----------
    session : KioskSession
    stop : threading.Event
        Set by signal handlers, the stdin reader; the loop sets it when the window closes.
    size : (W, H), optional
        Window size.
    fps : float
        Most frames per second.
    keys : dict of glfw key -> callable, optional
        Extra keys (``F`` refit); ``Space`` pauses, ``W`` overlay, ``Q``/``Esc`` quit.
    frame_times : list, optional
        Gets the seconds each frame took (events, tick, draw, swap), for benchmarks.
    on_frame : callable (window, press, n), optional
        After each shown frame: the ``FaceWindow``, ``press(key)`` (sends a glfw
        key through the key handling) and the frames shown so far.

    Returns
    -------
    int
        Frames shown.
    """
    import glfw

    from render.renderer import Renderer
    from render.window import FaceWindow

    from .player import install_keys

    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise ValueError(f"fps must be 1-240, got {fps}")
    face = session.face
    shown_face = [len(session.faces) - 1]
    holder: dict = {}

    def frame_source(t: float) -> np.ndarray:
        fs = session.tick()
        if fs.face != shown_face[0]:
            # A refit arrived during this frame: FaceWindow has already picked its
            # renderer, so pose the face it draws; the swap happens before the next frame.
            return session.faces[shown_face[0]].rig.pose(fs.controls)
        return fs.nodes

    def swap_face() -> None:
        k = len(session.faces) - 1
        if k == shown_face[0]:
            return
        win = holder["win"]
        f = session.faces[k]
        win._gl.make_current()
        from facemap.mapping.iris import irises_for

        new = Renderer(win._gl.ctx, f.photo, f.fit.wireframe, irises=irises_for(f.photo, f.fit.wireframe))
        old, win.renderer = win.renderer, new
        old.release()
        win.rig = f.rig
        shown_face[0] = k

    def toggle_pause() -> None:
        session.resume() if session.paused else session.pause()

    from facemap.mapping.iris import irises_for

    win = FaceWindow(face.photo, face.fit.wireframe, size=size, title="facemap kiosk", rig=face.rig,
                     clock=session.now, frame_source=frame_source, visible=visible, vsync=True,
                     irises=irises_for(face.photo, face.fit.wireframe))
    holder["win"] = win
    try:
        handlers = {glfw.KEY_SPACE: toggle_pause}
        handlers.update(keys or {})
        on_key = install_keys(win, handlers)

        def press(key: int) -> None:
            on_key(win.window, key, 0, glfw.PRESS, 0)
        period = 1.0 / fps
        next_t = time.perf_counter()
        n = 0
        while not stop.is_set():
            swap_face()
            t0 = time.perf_counter()
            if not win.step():
                break
            if frame_times is not None:
                frame_times.append(time.perf_counter() - t0)
            n += 1
            if on_frame is not None:
                on_frame(win, press, n)
            now = time.perf_counter()
            if next_t > now:
                time.sleep(next_t - now)
                next_t += period
            else:
                next_t = max(next_t + period, now - period)
        return n
    finally:
        stop.set()
        win.close()
