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
and muxes them with the sound through ``facemap.video.export``; the recording
starts and ends with the face at rest for at least two frames.
``run_headless`` is the window-less render loop.
"""

from __future__ import annotations

import collections
import itertools
import queue
import threading
import time
from typing import TYPE_CHECKING, Callable

import numpy as np

from ..clocks import TimeSource
from ...face import Face
from ...speech.layers import ControlLayers, compose_controls, fade_offsets, fade_weight
from .config import _VOICE_RE, BadRequest, TooLarge, QueueFull, Unavailable, KioskConfig
from .utterance import _PENDING, _LOOK_BLEND_S, _Utterance, FrameState
from .ambient import Ambient

if TYPE_CHECKING:
    from .recorder import Recorder

__all__ = ["KioskSession"]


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
    mirror : facemap.live.kiosk.mirror.Mirror, optional
        The visitor's tracked face (``--mirror``): mixed over the idle face
        while nothing is said (``Mirror.blend``).
    """

    def __init__(self, face: Face, output, *, config: KioskConfig | None = None,
                 time_source: TimeSource = time.monotonic, synthesize: Callable | None = None,
                 recorder: "Recorder | None" = None, on_event: Callable[[str, dict], None] | None = None,
                 looker=None, pursuit=None, mirror=None) -> None:
        from ...rig.control import CONTROL_NAMES
        from ...speech.gaze import Pursuit, PursuitConfig

        self.config = cfg = config or KioskConfig()
        self.output = output
        self._src = time_source
        self._t0 = time_source()
        # espeak-ng's own synthesis also gives stress marks (speech motion) and SSML marks (tags).
        self._own_tts = synthesize is None
        if synthesize is None:
            from ...speech import synthesize
        self._synthesize = synthesize
        self.looker = looker
        self.mirror = mirror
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
        # An utterance's mouth replaces the idle face's; the rest of it (expressions, gaze tags,
        # speech motion; blinks stay the ambient's) adds on top: facemap.speech.layers.
        self._layers = ControlLayers.kiosk()
        self._mouth, self._body = self._layers.mouth, self._layers.body
        self._fade_ms = float(max(cfg.expression_ramp, 400))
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
        from ...speech.motion import MotionConfig, accents
        from ...speech.pipeline import control_track
        from ...speech.tags import has_tags

        cfg = self.config
        motion = MotionConfig(cfg.motion)
        expressions = accent = None
        if self._own_tts or has_tags(item.text):
            from ...speech.expression import speak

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
        from ...speech.errors import VoiceError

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
        from ...speech.errors import TextError
        from ...speech.tts import check_speakable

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
        from ...speech.tts import RATE_RANGE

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
        from ...speech.tags import TagError, has_tags, parse_tags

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
            off = fade_offsets(cur.track.sample(pb.now() * 1000.0), self._layers)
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
        base = c  # the idle face (FrameState.idle_controls); compose_controls returns a new array
        if self.mirror is not None:  # the visitor's face over the idle one (--mirror), ramped
            c = self.mirror.blend(c, now, speaking=track is not None)
        uid = ut = u = fade = None
        w = 0.0
        if track is None and self._fade is not None:
            # The last utterance's expressions and motion ramp out instead of jumping back.
            t_end, fade = self._fade
            w = fade_weight((now - t_end) * 1000.0, self._fade_ms)
            if w <= 0:
                self._fade = fade = None
        if track is not None:
            self._fade = None
            ut = pb.now()
            u = track.sample(ut * 1000.0)
        c = compose_controls(c, self._layers, utterance=u, fade=fade, fade_w=w)
        if track is not None:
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
            from ...speech.gaze import GazeConfig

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


