"""Kiosk: the session (queue, order, idle face, stop, limits), the HTTP API on a real
server, and the CLI (stdin, --headless --record, SIGTERM, --allow-remote)."""

from __future__ import annotations

import http.client
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from facemap.live.clocks import ManualClock, WallOutput
from facemap.rig.control import CONTROL_NAMES
from facemap.store.fitfile import Fit, save_fit
from facemap.face import Face
from facemap.live.kiosk import (
    Ambient,
    BadRequest,
    KioskConfig,
    KioskSession,
    QueueFull,
    Recorder,
    TooLarge,
    run_headless,
)
from facemap.live.kiosk_http import MAX_BODY, BindError, check_bind, is_loopback, make_server
from facemap.rig import Rig
from facemap.speech.visemes import MOUTH_INDEX

from _audio import run_python

ROOT = Path(__file__).resolve().parents[1]
_I = {n: i for i, n in enumerate(CONTROL_NAMES)}


@pytest.fixture(scope="module")
def face(astronaut):
    photo, wf = astronaut
    fit = Fit(wireframe=wf, width=photo.shape[1], height=photo.shape[0], features=np.zeros((5, 2), np.float32))
    return Face(photo, fit, Rig(wf))


def _wait(pred, timeout=10.0, what="condition"):
    end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


class _Keep:
    """Wraps espeak-ng's synthesize and keeps what it said (the session drops it once said)."""

    def __init__(self):
        self.said = {}

    def __call__(self, text, **kw):
        from facemap.speech import synthesize

        sp = synthesize(text, **kw)
        self.said[text] = sp
        return sp

    def track(self, text):
        """The track the kiosk makes of an injected synthesis: mouth plus (default --motion subtle) speech motion."""
        from facemap.speech import MotionConfig, accents, control_track

        sp = self.said[text]
        return control_track(sp.timeline, step=10, blinks=False, idle=False, motion=MotionConfig("subtle"),
                             accent=accents(sp.timeline, audio=sp.audio, sample_rate=sp.sample_rate))


def _drive(session, clock, *, fps=30.0, limit_s=60.0):
    """Tick a manual-clock session until it is idle; returns the FrameStates."""
    frames = []
    end = clock.t + limit_s
    while clock.t < end:
        frames.append(session.tick())
        if session.idle():
            break
        st = session.status()
        if st["current"] is None and st["queue"]:
            # The head of the queue is still being synthesised (real time): let the worker run.
            time.sleep(0.002)
            continue
        clock.advance(1.0 / fps)
    return frames


# ------------------------------------------------------------------ session


def test_utterances_are_said_in_order_with_the_mouth_on_their_clock(face):
    clock = ManualClock()
    events = []
    keep = _Keep()
    with KioskSession(face, WallOutput(time_source=clock), time_source=clock, synthesize=keep,
                      on_event=lambda name, d: events.append((name, d["id"]))) as s:
        ids = [s.say(t) for t in ("Hello there.", "How are you?", "Good bye.")]
        assert ids == ["u1", "u2", "u3"]
        frames = _drive(s, clock)
        assert [i for n, i in events if n == "speaking"] == ids
        assert [i for n, i in events if n == "done"] == ids
        said = [f.utterance for f in frames if f.utterance is not None]
        order = [u for k, u in enumerate(said) if k == 0 or said[k - 1] != u]
        assert order == ids  # one after the other, never interleaved
        st = s.status()
        assert st["state"] == "idle" and st["queue"] == 0 and st["current"] is None
        assert all(st["utterances"][i]["state"] == "done" for i in ids)
        # Said utterances drop their samples and tracks (memory); the test kept them.
        assert all(s._history[i].track is None and s._history[i].speech is None for i in ids)
        tracks = {i: keep.track(t) for i, t in zip(ids, ("Hello there.", "How are you?", "Good bye."))}
        for f in frames:
            if f.utterance is None:
                continue
            u = tracks[f.utterance].sample(f.utterance_t * 1000.0)
            np.testing.assert_array_equal(f.controls[MOUTH_INDEX], u[MOUTH_INDEX])  # mouth: the utterance
            amb = s.ambient.controls(f.t)
            np.testing.assert_allclose(f.controls[_I["blink_l"]], amb[_I["blink_l"]])  # the idle goes on
            # ... and the utterance's speech motion (head turns) rides on it
            np.testing.assert_allclose(f.controls[_I["head_roll"]], amb[_I["head_roll"]] + u[_I["head_roll"]],
                                       atol=1e-5)
        jaw = np.array([f.controls[_I["jaw_open"]] for f in frames])
        assert jaw.max() > 0.2
        # Nothing said between utterances but the gap of one frame.
        gaps = [k for k in range(1, len(frames) - 1) if frames[k].utterance is None
                and frames[k - 1].utterance is not None and frames[k + 1].utterance is not None]
        assert len(gaps) <= 2


def test_idle_face_blinks_and_sways_continuously():
    from facemap.speech import IDLE_AMPLITUDE

    amb = Ambient(seed=4, chunk_s=10.0)
    t = np.arange(0, 30, 0.02)
    c = np.stack([amb.controls(x) for x in t])
    assert c[:, _I["blink_l"]].max() > 0.9  # it blinks (about 15 a minute)
    for name, a in IDLE_AMPLITUDE.items():
        col = c[:, _I[name]]
        assert 0 < np.abs(col).max() <= a + 1e-6
        assert np.abs(np.diff(col)).max() < 0.05 * a  # smooth, also across the 10 s chunk borders
    np.testing.assert_array_equal(c[:, MOUTH_INDEX], 0)  # the mouth rests
    assert len(amb._cache) <= 2  # memory stays flat
    assert np.array_equal(Ambient(enabled=False).controls(3.0), np.zeros(len(CONTROL_NAMES), np.float32))


def test_stop_interrupts_and_clear_cancels(face):
    clock = ManualClock()
    with KioskSession(face, WallOutput(time_source=clock), time_source=clock) as s:
        a = s.say("This is a rather long sentence that will be interrupted.")
        b = s.say("Second.")
        c = s.say("Third.")
        _wait(lambda: s.status()["utterances"][a]["state"] == "ready", what="synthesis")
        s.tick()
        clock.advance(0.5)
        s.tick()
        assert s.status()["current"] == a
        r = s.stop(clear=True)
        assert r == {"stopped": a, "cleared": [b, c]}
        fs = s.tick()
        st = s.status()
        assert fs.utterance is None and st["state"] == "idle" and st["queue"] == 0
        assert [st["utterances"][i]["state"] for i in (a, b, c)] == ["stopped", "cancelled", "cancelled"]
        assert s.stop() == {"stopped": None, "cleared": []}
        # Without clear, the next one starts.
        d, e = s.say("Fourth."), s.say("Fifth.")
        _wait(lambda: s.status()["utterances"][d]["state"] == "ready", what="synthesis")
        s.tick()
        assert s.stop()["stopped"] == d
        _wait(lambda: s.status()["utterances"][e]["state"] == "ready", what="synthesis")
        s.tick()
        assert s.status()["current"] == e


def test_say_validation_and_limits(face):
    clock = ManualClock()
    cfg = KioskConfig(max_queue=2, max_text_chars=50)
    with KioskSession(face, WallOutput(time_source=clock), time_source=clock, config=cfg) as s:
        with pytest.raises(BadRequest, match="empty"):
            s.say("  \n ")
        with pytest.raises(BadRequest, match="must be a string"):
            s.say(42)
        with pytest.raises(TooLarge, match="51 characters, over the limit of 50"):
            s.say("x" * 51)
        with pytest.raises(BadRequest, match="unknown espeak-ng voice 'zz-zz'"):
            s.say("hi", voice="zz-zz")
        with pytest.raises(BadRequest, match="voice must be"):
            s.say("hi", voice="en us; rm -rf")
        with pytest.raises(BadRequest, match="rate"):
            s.say("hi", rate=10)
        s.say("one", voice="en")
        s.say("two")
        with pytest.raises(QueueFull, match="limit 2"):
            s.say("three")
        assert s.status()["queue"] == 2


def test_failed_synthesis_is_reported_and_the_kiosk_goes_on(face):
    from facemap.speech import synthesize

    def flaky(text, **kw):
        if "boom" in text:
            raise RuntimeError("synthesizer exploded")
        return synthesize(text, **kw)

    clock = ManualClock()
    with KioskSession(face, WallOutput(time_source=clock), time_source=clock, synthesize=flaky) as s:
        a, b = s.say("boom"), s.say("fine")
        _drive(s, clock)
        st = s.status()["utterances"]
        assert st[a]["state"] == "failed" and "exploded" in st[a]["error"]
        assert st[b]["state"] == "done"


def test_config_validation():
    with pytest.raises(ValueError, match="max_queue"):
        KioskConfig(max_queue=0)
    with pytest.raises(ValueError, match="max_text_chars"):
        KioskConfig(max_text_chars=10**6)
    with pytest.raises(ValueError, match="voice"):
        KioskConfig(voice="")
    with pytest.raises(ValueError, match="rate"):
        KioskConfig(rate=1)
    with pytest.raises(ValueError, match="fps"):
        Recorder(fps=0)


def test_recorder_places_sound_at_the_time_it_was_heard(face):
    clock = ManualClock()
    rec = Recorder(fps=25, sample_rate=22050)
    keep = _Keep()
    with KioskSession(face, WallOutput(time_source=clock), time_source=clock, recorder=rec, synthesize=keep) as s:
        for _ in range(10):  # 0.4 s of idling first
            s.tick()
            clock.advance(0.04)
        uid = s.say("Hello.")
        _drive(s, clock, fps=25)
        for _ in range(5):
            s.tick()
            clock.advance(0.04)
        t_start = s._history[uid].t_start
    sp = keep.said["Hello."]
    assert rec.n_frames == pytest.approx(s.now() * 25, abs=2)
    audio = rec.audio()
    assert audio.size == round(rec.n_frames / 25 * 22050)
    k = int(round(t_start * 22050))
    assert t_start == pytest.approx(0.4, abs=0.05)
    np.testing.assert_array_equal(audio[k:k + sp.audio.size], sp.audio)
    assert not audio[:k].any()


# --------------------------------------------------------------------- HTTP


@pytest.fixture
def served(face):
    """A session ticking at 60 fps on a thread (wall clock, no window) behind a real server."""
    cfg = KioskConfig(max_queue=3, max_text_chars=200)
    s = KioskSession(face, WallOutput(), config=cfg)
    stop = threading.Event()
    th = threading.Thread(target=run_headless, args=(s,), kwargs=dict(fps=60, stop=stop), daemon=True)
    th.start()
    srv = make_server(s, "127.0.0.1", 0).start()
    yield s, srv
    srv.close()
    stop.set()
    th.join(5)
    s.close()


def _req(srv, method, path, body=None, *, raw: bytes | None = None, headers=None):
    host, port = srv.server_address[:2]
    c = http.client.HTTPConnection(host, port, timeout=10)
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    h = {"Content-Type": "application/json"} if data is not None else {}
    h.update(headers or {})
    c.request(method, path, body=data, headers=h)
    r = c.getresponse()
    out = r.status, json.loads(r.read() or b"null"), r.getheader("Content-Type")
    c.close()
    return out


def test_http_say_status_health(served):
    s, srv = served
    st, body, ctype = _req(srv, "GET", "/health")
    assert st == 200 and body["ok"] is True and body["audio"] == "wall" and ctype == "application/json"
    st, body, _ = _req(srv, "POST", "/say", {"text": "Hello there."})
    assert st == 202 and body["id"] == "u1"
    st, body, _ = _req(srv, "POST", "/say", {"text": "And again.", "voice": "en", "rate": 200})
    assert st == 202 and body["id"] == "u2"
    st, body, _ = _req(srv, "GET", "/status")
    assert st == 200 and set(body) >= {"state", "current", "queue", "utterances"}
    assert set(body["utterances"]) == {"u1", "u2"}
    assert s.wait_idle(10)
    st, body, _ = _req(srv, "GET", "/status/u2")
    assert st == 200 and body["state"] == "done" and body["voice"] == "en"
    assert body["latency_ms"]["first_move"] > 0
    st, body, _ = _req(srv, "GET", "/status/u99")
    assert st == 404 and "u99" in body["error"]


@pytest.mark.parametrize("kw,status,message", [
    (dict(raw=b"{not json"), 400, "not valid JSON"),
    (dict(raw=b"[1, 2]"), 400, "JSON object"),
    (dict(raw=b""), 400, "JSON object"),
    (dict(body={"txt": "hi"}), 400, "missing 'text'"),
    (dict(body={"text": ""}), 400, "empty"),
    (dict(body={"text": " \t"}), 400, "empty"),
    (dict(body={"text": 5}), 400, "must be a string"),
    (dict(body={"text": "hi", "voice": "xx-nope"}), 400, "unknown espeak-ng voice"),
    (dict(body={"text": "hi", "voice": 3}), 400, "voice must be"),
    (dict(body={"text": "hi", "rate": "fast"}), 400, "rate"),
    (dict(raw=b"\xff\xfe"), 400, "not valid JSON"),
    (dict(body={"text": "x" * 201}), 413, "over the limit of 200"),
    (dict(raw=b"{" + b" " * (MAX_BODY + 1) + b"}"), 413, "body is"),
])
def test_http_say_errors(served, kw, status, message):
    _, srv = served
    st, body, ctype = _req(srv, "POST", "/say", **kw)
    assert st == status and message in body["error"] and ctype == "application/json", body


def test_http_queue_full_stop_and_routes(served):
    s, srv = served
    s.pause()  # nothing starts, so the queue fills
    for k in range(3):
        assert _req(srv, "POST", "/say", {"text": f"number {k}"})[0] == 202
    st, body, _ = _req(srv, "POST", "/say", {"text": "one too many"})
    assert st == 429 and "limit 3" in body["error"]
    st, body, _ = _req(srv, "POST", "/stop", {"clear": True})
    assert st == 200 and body == {"stopped": None, "cleared": ["u1", "u2", "u3"]}
    s.resume()
    assert _req(srv, "POST", "/say", {"text": "A long sentence to stop in the middle of it."})[0] == 202
    _wait(lambda: s.status()["current"] == "u4", what="u4 to start")
    st, body, _ = _req(srv, "POST", "/stop")
    assert st == 200 and body == {"stopped": "u4", "cleared": []}
    assert _req(srv, "POST", "/stop", {"clear": "yes"})[0] == 400
    assert _req(srv, "GET", "/nope")[0] == 404
    assert _req(srv, "GET", "/say")[0] == 405
    assert _req(srv, "POST", "/health", {})[0] == 405
    assert _req(srv, "PUT", "/say", {})[0] == 405


def test_http_keep_alive(served):
    _, srv = served
    host, port = srv.server_address[:2]
    c = http.client.HTTPConnection(host, port, timeout=10)
    for _ in range(3):
        c.request("GET", "/health")
        r = c.getresponse()
        assert r.status == 200 and json.loads(r.read())["ok"]
    c.request("POST", "/say", body=b"{bad", headers={"Content-Length": "4"})
    r = c.getresponse()
    assert r.status == 400
    r.read()
    c.request("GET", "/health")
    assert c.getresponse().status == 200
    c.close()


def test_http_a_fault_of_the_kiosk_is_a_json_500_and_one_line_on_stderr(served, capfd, monkeypatch):
    s, srv = served

    def broken():
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(s, "health", broken)
    st, body, ctype = _req(srv, "GET", "/health")
    assert st == 500 and ctype == "application/json" and "ZeroDivisionError" in body["error"], body
    err = capfd.readouterr().err
    assert "error answering GET /health: ZeroDivisionError: division by zero" in err and "Traceback" not in err
    assert _req(srv, "GET", "/status")[0] == 200  # and it goes on answering


def _open_events(srv):
    """A raw ``GET /events``: the socket, and its first event (``hello``)."""
    import socket

    host, port = srv.server_address[:2]
    sock = socket.create_connection((host, port), timeout=10)
    sock.sendall(b"GET /events HTTP/1.1\r\nHost: x\r\n\r\n")
    got = b""
    while b"event: hello" not in got:
        chunk = sock.recv(4096)
        assert chunk, got
        got += chunk
    assert got.startswith(b"HTTP/1.1 200") and b"text/event-stream" in got
    return sock


def test_http_event_stream_is_let_go_when_its_page_goes(served):
    _, srv = served
    sock = _open_events(srv)
    _wait(lambda: srv.web.hub.n_streams == 1, what="the stream to subscribe")
    sock.close()  # the page goes away without a word: the server notices it at once, not at the next event
    _wait(lambda: srv.web.hub.n_streams == 0, what="the stream to be let go")


def test_http_close_ends_open_event_streams_and_frees_the_port(face):
    s = KioskSession(face, WallOutput(), config=KioskConfig(idle=False))
    srv = make_server(s, "127.0.0.1", 0).start()
    sock = _open_events(srv)
    srv.close()  # returns once uvicorn has stopped: the open stream ended first
    rest = b""
    while True:
        chunk = sock.recv(4096)
        if not chunk:
            break
        rest += chunk
    sock.close()
    assert rest.endswith(b"0\r\n\r\n")  # the stream's last chunk: it ended, it was not cut
    again = make_server(s, "127.0.0.1", srv.server_address[1])  # the port is free again
    again.close()
    s.close()


def test_bind_address_checks():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("8.8.8.8")
    check_bind("127.0.0.1", False)
    check_bind("0.0.0.0", True)
    with pytest.raises(BindError, match="--allow-remote"):
        check_bind("0.0.0.0", False)


# ---------------------------------------------------------------------- CLI


@pytest.fixture(scope="module")
def photo_and_fit(face, tmp_path_factory):
    import cv2

    d = tmp_path_factory.mktemp("kiosk")
    cv2.imwrite(str(d / "face.png"), face.photo)
    save_fit(face.fit, d / "fit.json")
    return d / "face.png", d / "fit.json"


def test_cli_refuses_remote_without_flag(photo_and_fit, capsys):
    from facemap.cli.main import main

    photo, fit = photo_and_fit
    assert main(["kiosk", str(photo), "--fit", str(fit), "--host", "0.0.0.0", "--headless"]) == 1
    err = capsys.readouterr().err
    assert "--allow-remote" in err and err.count("\n") == 1
    assert main(["kiosk", "--headless"]) == 1
    assert main(["kiosk", str(photo), "--fit", str(fit), "--voice", "qq-qq", "--headless"]) == 1
    assert "unknown espeak-ng voice 'qq-qq'" in capsys.readouterr().err


def test_cli_stdin_headless_record(photo_and_fit, tmp_path, monkeypatch, capsys):
    """Lines on stdin are said in order; at EOF the queue finishes; the MP4 holds what was shown and said.

    A kiosk recording is what was shown in wall-clock time, idle included
    (the face idling while the first line is synthesised): its length is the
    recorder's own clock, not the speech's, so nothing here depends on how
    fast the machine is.  It starts and ends at rest, and the speech is inside.
    """
    import imageio_ffmpeg

    import facemap.live.kiosk as kiosk
    from facemap.cli.main import main
    from facemap.video.export import decode_audio, probe
    from facemap.speech import synthesize

    made = []

    class Kept(kiosk.Recorder):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            made.append(self)

    monkeypatch.setattr(kiosk, "Recorder", Kept)
    photo, fit = photo_and_fit
    out = tmp_path / "k.mp4"
    monkeypatch.setattr(sys, "stdin", io.StringIO("Hello there.\n\n   \nGood bye.\n"))
    rc = main(["kiosk", str(photo), "--fit", str(fit), "--headless", "--no-http", "--no-sound", "--exit-on-eof",
               "--no-idle", "--record", str(out), "--size", "128x128", "--record-fps", "25", "--fps", "50"])
    assert rc == 0
    assert "wrote" in capsys.readouterr().err
    (rec,) = made
    fps, n = 25, rec.n_frames
    # Its length is the time it was shown, from the first frame drawn to the last, plus the rest frames.
    assert n == rec.lead + int(np.floor(rec.shown_s * fps + 1e-6)) + 1 + rec.tail
    assert 0 <= rec.lead <= 2 and 0 <= rec.tail <= 2
    info = probe(out)
    assert info["video"]["width"] == 128 and info["video"]["fps"] == fps and info["video"]["frames"] == n
    assert info["audio"]["duration"] == pytest.approx(n / fps, abs=0.05)
    # Both lines were heard, in order, whole, and inside the recording: after its first two frames
    # (at rest) and ending before its last frame (the last two are at rest).
    said = [synthesize("Hello there."), synthesize("Good bye.")]
    assert len(rec.segments) == 2 and rec.sample_rate == said[0].sample_rate
    for (_, a), sp in zip(rec.segments, said):  # (espeak-ng's output may differ by a few samples a call)
        assert a.size == pytest.approx(sp.audio.size, rel=0.01)
    starts = [rec.time_in_recording(t) for t, _ in rec.segments]
    ends = [s0 + a.size / rec.sample_rate for s0, (_, a) in zip(starts, rec.segments)]
    assert 2 / fps - 0.01 <= starts[0] and ends[0] <= starts[1] and ends[1] <= (n - 1) / fps + 0.01, (starts, ends, n)
    audio = rec.audio()
    for (_, a), s0 in zip(rec.segments, starts):
        k = int(round(s0 * rec.sample_rate))
        np.testing.assert_array_equal(audio[k:k + a.size], a)
    pcm, sr = decode_audio(out)
    inside = np.zeros(pcm.size, bool)
    for s0, e0 in zip(starts, ends):
        inside[int(s0 * sr):int(e0 * sr)] = True
    loud = np.sqrt(np.mean(pcm[inside].astype(np.float64) ** 2))
    quiet = np.sqrt(np.mean(pcm[~inside].astype(np.float64) ** 2)) if (~inside).any() else 0.0
    assert loud > 300 and quiet < 0.1 * loud, (loud, quiet)  # the speech is in it, where it was heard
    frames = np.stack([np.frombuffer(f, np.uint8).reshape(128, 128, 3)
                       for f in imageio_ffmpeg.read_frames(str(out), pix_fmt="rgb24") if isinstance(f, bytes)])
    assert len(frames) == n
    mouth = frames[:, 33:47, 48:64].astype(np.float64)  # the astronaut's mouth at 128x128
    corner = frames[:, :12, :12].astype(np.float64)  # image border: never moves
    assert mouth.std(axis=0).mean() > 5 * max(corner.std(axis=0).mean(), 0.5)  # the mouth moves
    # ... and rests at both ends: the first two and last two frames are the face at rest (--no-idle: the
    # rest pose itself), in the recorder exactly, in the video within what the encoder leaves after motion.
    from facemap.rig.control import neutral
    from facemap.face import load_photo_and_fit

    rig = Rig(load_photo_and_fit(photo, fit)[1].wireframe)  # as the kiosk loads it (surround near the face)
    rest_nodes = rig.pose(neutral())
    for f in rec.frames[:2] + rec.frames[-2:]:
        assert f[3]
        np.testing.assert_allclose(f[1] if f[1] is not None else rig.pose(f[2]), rest_nodes, atol=1e-3)
    moved = max(np.abs(m - mouth[0]).mean() for m in mouth)
    for k in (1, -2, -1):
        assert np.abs(mouth[k] - mouth[0]).mean() < 0.25 * moved, (k, moved)


def test_recording_rests_at_both_ends_even_when_speech_starts_and_stops_at_the_edges(face):
    """Speech ready before the first frame and a kiosk stopped mid-sentence: rest frames are added."""
    clock = ManualClock()
    rec = Recorder(fps=25, sample_rate=22050)
    keep = _Keep()
    with KioskSession(face, WallOutput(time_source=clock), time_source=clock, recorder=rec, synthesize=keep,
                      config=KioskConfig(idle=False)) as s:
        uid = s.say("This sentence is cut short.")
        _wait(lambda: s.status()["utterances"][uid]["state"] == "ready", what="synthesis")
        for _ in range(20):  # speaking from the very first frame
            s.tick()
            clock.advance(0.04)
        assert s.status()["current"] == uid
    # close() stopped it mid-sentence and recorded what was heard
    heard = rec.segments[0][1]
    assert 0 < heard.size < keep.said["This sentence is cut short."].audio.size
    assert [f[3] for f in rec.frames[:2]] == [False, False]
    rec.finish()
    rec.finish()  # idempotent
    assert rec.lead == 2 and rec.tail == 2 and rec.n_frames == 2 + 20 + 2
    assert all(f[3] for f in rec.frames[:2] + rec.frames[-2:]) and not rec.frames[2][3]
    from facemap.rig.control import neutral

    mouth_rest = face.rig.pose(neutral())
    for f in rec.frames[:2] + rec.frames[-2:]:
        assert f[1] is None and np.array_equal(f[2][MOUTH_INDEX], neutral()[MOUTH_INDEX])
        np.testing.assert_allclose(face.rig.pose(f[2]), mouth_rest, atol=1e-5)  # idle off: the rest pose
    # The sound moved with the lead: sample 0 of the utterance is at frame 2.
    audio = rec.audio()
    k = int(round(2 / 25 * 22050))
    assert audio.size == round(24 / 25 * 22050) and not audio[:k].any()
    np.testing.assert_array_equal(audio[k:k + heard.size], heard)


def test_cli_http_sigterm_clean_shutdown(photo_and_fit, tmp_path):
    photo, fit = photo_and_fit
    out = tmp_path / "sig.mp4"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "facemap", "kiosk", str(photo), "--fit", str(fit), "--headless",
                          "--port", "0", "--no-sound", "--record", str(out), "--size", "96x96"],
                         stdin=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        line = p.stderr.readline()
        while "listening on" not in line:
            assert line, "kiosk exited before listening"
            line = p.stderr.readline()
        url = line.split("listening on ")[1].split(";")[0]
        host, port = url.removeprefix("http://").rsplit(":", 1)
        c = http.client.HTTPConnection(host, int(port), timeout=10)
        c.request("POST", "/say", body=json.dumps({"text": "Hi."}), headers={"Content-Type": "application/json"})
        r = c.getresponse()
        assert r.status == 202 and json.loads(r.read())["id"] == "u1"
        deadline = time.monotonic() + 10
        while True:
            c.request("GET", "/status/u1")
            state = json.loads(c.getresponse().read())["state"]
            if state == "done" or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        c.close()
        assert state == "done"
        p.send_signal(signal.SIGTERM)
        rc = p.wait(timeout=30)
        err = p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
    assert rc == 128 + signal.SIGTERM, err  # as every command a signal stops
    assert out.exists() and "wrote" in err and "stopped by SIGTERM" in err


@pytest.mark.window
@pytest.mark.realtime
def test_cli_window_kiosk_says_stdin_and_exits_at_eof(xvfb_display, photo_and_fit, monkeypatch, capsys):
    from facemap.cli.main import main

    photo, fit = photo_and_fit
    monkeypatch.setattr(sys, "stdin", io.StringIO("Hi.\n"))
    t0 = time.monotonic()
    assert main(["kiosk", str(photo), "--fit", str(fit), "--no-http", "--no-sound", "--exit-on-eof",
                 "--size", "200x200", "--verbose"]) == 0
    err = capsys.readouterr().err
    assert "u1 speaking: 'Hi.'" in err and "u1 done: 'Hi.'" in err
    # it ends at EOF once said (about 3 s idle; the bound catches a kiosk that waits on, not a busy machine)
    assert time.monotonic() - t0 < 60


@pytest.mark.realtime
def test_kiosk_through_pulseaudio(pulse_env, photo_and_fit):
    """The session on a real sound device: utterances are heard, timed by the DAC, and recorded."""
    photo, fit = photo_and_fit
    r = run_python(f"""
        import json, threading, time, http.client
        from facemap.live.audio_out import open_output, AudioOutput
        from facemap.cli.live import load_face
        from facemap.face import Face
        from facemap.live.kiosk import KioskSession, Recorder, run_headless
        from facemap.live.kiosk_http import make_server
        from facemap.rig import Rig
        photo, fit = load_face({str(photo)!r}, {str(fit)!r})
        out = open_output()
        assert isinstance(out, AudioOutput), out.describe()
        out.wait_running(5)
        rec = Recorder(25, out.sample_rate)
        s = KioskSession(Face(photo, fit, Rig(fit.wireframe)), out, recorder=rec)
        stop = threading.Event()
        th = threading.Thread(target=run_headless, args=(s,), kwargs=dict(fps=60, stop=stop)); th.start()
        srv = make_server(s, "127.0.0.1", 0).start()
        c = http.client.HTTPConnection(*srv.server_address[:2], timeout=10)
        res = []
        for text in ("Hello there.", "Good bye."):
            t0 = time.monotonic()
            c.request("POST", "/say", body=json.dumps({{"text": text}}))
            uid = json.loads(c.getresponse().read())["id"]
            while True:
                c.request("GET", "/status/" + uid)
                st = json.loads(c.getresponse().read())
                if st["state"] not in ("queued", "synthesizing", "ready", "speaking"):
                    break
                time.sleep(0.01)
            res.append({{"state": st["state"], "lat": st["latency_ms"], "wall": time.monotonic() - t0,
                        "dur": st["duration_ms"] / 1000}})
        srv.close(); stop.set(); th.join(); s.close()
        print(json.dumps({{"res": res, "segments": [t for t, a in rec.segments], "underflows": out.underflows}}))
        out.close()
    """, pulse_env)
    for u in r["res"]:
        assert u["state"] == "done", r
        # Measured: about 50 ms on an idle machine; a loaded one (CI) can take much longer to get going.
        assert 0 < u["lat"]["first_sample"] < 3000, r
        assert u["lat"]["first_move"] >= u["lat"]["first_sample"] - 20, r
        # Heard in real time: never faster than its duration; the upper bound leaves room for a busy machine's
        # polling and scheduling (the clock's own pace is checked in test_audio_out).
        playing = u["wall"] - u["lat"]["first_sample"] / 1000
        assert u["dur"] - 0.05 <= playing <= u["dur"] + 2.0, r
    assert len(r["segments"]) == 2 and r["segments"][1] > r["segments"][0] + r["res"][0]["dur"] - 0.05, r


def test_idle_chunks_are_computed_ahead_by_the_worker(face):
    clock = ManualClock()
    with KioskSession(face, WallOutput(time_source=clock), time_source=clock) as s:
        s.tick()
        assert 1 not in s.ambient._cache
        clock.advance(0.85 * s.ambient.chunk_ms / 1000)
        s.tick()  # in the last 20 % of chunk 0: the worker is asked for chunk 1
        _wait(lambda: 1 in s.ambient._cache, what="the next idle chunk")
