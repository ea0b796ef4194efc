"""The kiosk's live feed to its pages: Server-Sent Events, and what each event refers to.

Events: ``hello`` (on connecting: the face's index), ``speaking`` (an
utterance starts: its resolved track, its sound, the face's index: a page
showing an older face fetches ``/face.json`` again), ``stopped``, ``done``,
``failed``.

``EventHub`` fans the kiosk session's events out to every open ``/events``
stream; ``KioskFeed`` turns the session's ``on_event`` calls into those
events: when the kiosk starts saying an utterance, the page gets its mouth
track and its sound at once, in the event (a long one's sound is fetched
from ``/utterances/ID/audio``); ``stopped`` cuts it short.  Idle motion and
blinks are the page's own (``ambient_chunk``: the same passes the kiosk
idles with, on the page's clock).

Publishing never blocks the kiosk's render thread: each stream has a bounded
queue, and a stream that falls that far behind is dropped.
"""

from __future__ import annotations

import base64
import collections
import json
import queue
import threading

import numpy as np

from ..rig.control import CONTROL_NAMES
from .bundle import face_bundle, resolve_controls, track_payload, wav_bytes

__all__ = ["EventHub", "KioskFeed", "sse_message", "MAX_STREAMS"]

#: Open ``/events`` streams allowed at once (each holds a server thread).
MAX_STREAMS = 32
# Events a stream may fall behind by before it is dropped.
_QUEUE = 64
# Utterances whose sound is kept for the pages to fetch (the newest).
_KEEP_AUDIO = 8
# Sounds up to this size (bytes of samples, about 11 s at 22 kHz) travel in the event itself.
_INLINE_AUDIO = 512 * 1024


def sse_message(event: str, data: dict, *, ident: int | None = None) -> bytes:
    """One Server-Sent Events message (``event:``, ``id:``, one ``data:`` line of JSON)."""
    head = f"event: {event}\n" + (f"id: {ident}\n" if ident is not None else "")
    return (head + "data: " + json.dumps(data, separators=(",", ":")) + "\n\n").encode("utf-8")


class EventHub:
    """Fan-out of messages to subscribers, each with a bounded queue (thread-safe)."""

    def __init__(self, max_streams: int = MAX_STREAMS) -> None:
        self.max_streams = int(max_streams)
        self._subs: set[queue.Queue] = set()
        self._lock = threading.Lock()
        self._ids = 0
        self.closed = False

    def subscribe(self) -> queue.Queue | None:
        """A new subscriber's queue, or None when ``max_streams`` are open (or the hub is closed)."""
        with self._lock:
            if self.closed or len(self._subs) >= self.max_streams:
                return None
            q: queue.Queue = queue.Queue(maxsize=_QUEUE)
            self._subs.add(q)
            return q

    def unsubscribe(self, q: queue.Queue) -> None:
        with self._lock:
            self._subs.discard(q)

    def publish(self, event: str, data: dict) -> None:
        """Queue ``event`` for every subscriber; one that is full is dropped (its stream ends)."""
        with self._lock:
            self._ids += 1
            msg = sse_message(event, data, ident=self._ids)
            for q in list(self._subs):
                try:
                    q.put_nowait(msg)
                except queue.Full:
                    self._subs.discard(q)
                    _put_end(q)

    @property
    def n_streams(self) -> int:
        with self._lock:
            return len(self._subs)

    def close(self) -> None:
        """End every stream."""
        with self._lock:
            self.closed = True
            subs, self._subs = list(self._subs), set()
        for q in subs:
            _put_end(q)


def _put_end(q: queue.Queue) -> None:
    try:
        while True:
            q.get_nowait()
    except queue.Empty:
        pass
    q.put_nowait(None)


class KioskFeed:
    """A kiosk session's utterances for its pages.

    Parameters
    ----------
    session : facemap.live.kiosk.KioskSession
        Its ``on_event`` is chained (the previous handler still runs first).
    hub : EventHub
    """

    def __init__(self, session, hub: EventHub) -> None:
        from ..live.kiosk import Ambient
        from ..speech.visemes import MOUTH_INDEX

        self.session = session
        self.hub = hub
        # what the page takes from an utterance, as KioskSession.tick does: the mouth as it is, the
        # rest of the face (expressions, speech motion; not the blinks) on top of the idle face
        self.mouth = [int(i) for i in getattr(session, "_mouth", MOUTH_INDEX)]
        self.body = [int(i) for i in getattr(session, "_body", [])]
        cfg = session.config
        # the last utterance's expressions ramp out over this long (KioskSession.tick's ramp)
        self.fade_ms = max(int(getattr(cfg, "expression_ramp", 0)), 400)
        # the page's idle face: the same passes as the session's, computed on a copy of their own
        # so a page asking for a chunk never evicts one the kiosk's render loop is about to use
        src = session.ambient
        self.ambient = Ambient(seed=src.seed, chunk_s=src.chunk_ms / 1000.0, step_ms=src.step_ms,
                               enabled=src.enabled, motion=getattr(cfg, "motion", None))
        self._audio: collections.OrderedDict[str, tuple[np.ndarray, int]] = collections.OrderedDict()
        self._chunks: collections.OrderedDict[int, dict] = collections.OrderedDict()
        self._faces: dict[int, bytes] = {}
        self._lock = threading.Lock()
        self._previous = session.on_event
        session.on_event = self._on_event

    def detach(self) -> None:
        """Give the session its previous ``on_event`` back."""
        if self.session.on_event == self._on_event:
            self.session.on_event = self._previous

    def _on_event(self, name: str, info: dict) -> None:
        self._previous(name, info)
        try:
            if name == "speaking":
                self._speaking(info)
            elif name in ("stopped", "done", "failed", "cancelled"):
                self.hub.publish(name, {"id": info["id"]})
        except Exception:  # noqa: BLE001 - the pages are extras: the kiosk itself must go on speaking
            pass

    def _speaking(self, info: dict) -> None:
        # Called by the session's tick (its lock held, on its thread) as it starts the utterance:
        # the utterance still holds its speech and track here, and nowhere later.
        item = self.session._history.get(info["id"])
        if item is None or item.track is None or item.speech is None:
            return
        tr, sp = item.track, item.speech
        cols = self.mouth + self.body
        payload = track_payload(tr.times, self._resolved(tr.values)[:, cols], tuple(CONTROL_NAMES[i] for i in cols))
        with self._lock:
            self._audio[info["id"]] = (sp.audio, int(sp.sample_rate))
            while len(self._audio) > _KEEP_AUDIO:
                self._audio.popitem(last=False)
        msg = {"id": info["id"], "text": info.get("text", ""), "track": payload, "duration_ms": info.get("duration_ms"),
               "audio": None, "face": self.face_index}
        if sp.audio.size * 2 <= _INLINE_AUDIO:
            # in the event itself: the page starts the sound without another round trip
            wav = wav_bytes(sp.audio, sp.sample_rate)
            msg["audio"] = {"mime": "audio/wav", "base64": base64.b64encode(wav).decode("ascii")}
        self.hub.publish("speaking", msg)

    def _resolved(self, values: np.ndarray) -> np.ndarray:
        # the kiosk poses one frame at a time (Rig.pose): each vector resolved on its own
        return resolve_controls(self.session.face.rig, values, per_vector=True)

    def audio(self, uid: str) -> bytes | None:
        """The WAV of a recent utterance, or None."""
        with self._lock:
            a = self._audio.get(uid)
        return None if a is None else wav_bytes(*a)

    @property
    def face_index(self) -> int:
        """Index of the face the kiosk draws now (a camera refit adds one); the pages follow it."""
        return len(self.session.faces) - 1

    def face_json(self) -> bytes:
        """The current face's bundle as JSON bytes (made once per face)."""
        idx = self.face_index
        with self._lock:
            data = self._faces.get(idx)
        if data is None:
            f = self.session.faces[idx]
            bundle = dict(face_bundle(f.photo, f.fit.wireframe, rig=f.rig).data, kiosk_face=idx)
            data = json.dumps(bundle, separators=(",", ":")).encode("utf-8")
            with self._lock:
                self._faces = {idx: data}
        return data

    def ambient_info(self) -> dict:
        return {"chunk_ms": self.ambient.chunk_ms, "step_ms": self.ambient.step_ms,
                "mouth": [CONTROL_NAMES[i] for i in self.mouth], "body": [CONTROL_NAMES[i] for i in self.body],
                "fade_ms": self.fade_ms, "enabled": bool(self.ambient.enabled)}

    def cached_chunk(self, k: int) -> bool:
        """Whether chunk ``k`` is ready (asking for it costs nothing)."""
        with self._lock:
            return k in self._chunks

    def ambient_chunk(self, k: int) -> dict:
        """Idle controls (blinks, sway, idle gaze) of chunk ``k`` (session time ``k * chunk_ms`` on), all but
        the mouth; about 0.1 s of work for a chunk not asked for lately (the server limits how often)."""
        with self._lock:
            hit = self._chunks.get(k)
        if hit is not None:
            return hit
        a = self.ambient
        if a.enabled:
            tr = a._chunk(k)  # the chunk's own track (what Ambient.controls samples): its samples as they are
            t, vals = tr.times, self._resolved(tr.values)
        else:
            t, vals = np.array([0, a.chunk_ms]), np.stack([a.controls(0.0)] * 2)
        keep = [i for i in range(len(CONTROL_NAMES)) if i not in self.mouth]
        out = track_payload(t, vals[:, keep], tuple(CONTROL_NAMES[i] for i in keep))
        with self._lock:
            self._chunks[k] = out
            while len(self._chunks) > 4:
                self._chunks.popitem(last=False)
        return out
