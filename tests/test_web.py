"""The browser player in a real browser (headless Chromium, WebGL2 through SwiftShader, Web Audio on
its null output): shaders generated from shaders/, the rig's formula in JavaScript against
Rig.pose_many, frames against the Python renderer, export-web from file://, the kiosk's page
(latency, audio clock), and the kiosk's token and CORS rules."""

from __future__ import annotations

import base64
import http.client
import json
import tempfile
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, CONTROLS
from facemap.store.fitfile import Fit, save_fit
from facemap.quality import mean_abs_diff, mouth_box_mask
from facemap.rig import Rig

ROOT = Path(__file__).resolve().parents[1]
# frames saved for a person to look at (compared to nothing): the browser's beside the Python renderer's
OUT = Path(tempfile.gettempdir()) / "facemap-test-web"
TEXT = "[surprise] Bob bought [look left] a big map."
TOKEN = "test-token-0123456789"


# --------------------------------------------------------------------------- helpers


def _wait_page(browser, timeout=30.0):
    end = time.monotonic() + timeout
    while True:
        st = browser.execute_script("return window.facemap ? [!!facemap.ready, facemap.error || null] : [false, null]")
        if st[1]:
            raise AssertionError(f"the page failed: {st[1]}")
        if st[0]:
            return
        if time.monotonic() > end:
            logs = [e["message"] for e in browser.get_log("browser")][-5:]
            raise AssertionError(f"the page did not get ready in {timeout} s; console: {logs}")
        time.sleep(0.05)


def _canvas(browser, script="") -> np.ndarray:
    """(H, W, 3) uint8 RGB of the page's canvas, after running ``script`` in the same task."""
    url = browser.execute_script(script + "; return document.getElementById('face').toDataURL('image/png')")
    png = base64.b64decode(url.split(",", 1)[1])
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _save(name: str, rgb: np.ndarray) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(OUT / name), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def _poll(browser, script, timeout, what):
    end = time.monotonic() + timeout
    while True:
        v = browser.execute_script(script)
        if v:
            return v
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


@pytest.fixture(scope="module")
def face_files(astronaut_face, tmp_path_factory):
    """The 256 x 256 astronaut as a JPEG (as a user would give it) and its fit.json."""
    photo, wf = astronaut_face
    d = tmp_path_factory.mktemp("web")
    cv2.imwrite(str(d / "face.jpg"), photo, [cv2.IMWRITE_JPEG_QUALITY, 92])
    decoded = cv2.imread(str(d / "face.jpg"))
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2), np.float32)), d / "fit.json")
    return d / "face.jpg", d / "fit.json", decoded, wf


@pytest.fixture(scope="module")
def demo_run(face_files, tmp_path_factory):
    """``facemap export-web`` of the face saying TEXT, through the command's own code (in-process),
    and the clip the speech pipeline handed it: (folder, (photo, fit), RestedTrack).  The clip is kept
    because espeak-ng's samples differ by a few from run to run: the frames are compared on this one."""
    from facemap.cli import web
    from facemap.cli.main import build_parser

    photo, fit, _, _ = face_files
    out = tmp_path_factory.mktemp("export") / "demo"
    args = build_parser().parse_args(["export-web", str(photo), TEXT, "--fit", str(fit), "-o", str(out)])
    got = {}

    def deliver(a, face, rested, audio, rate):
        got.update(face=face, rested=rested)
        web._write_folder(a, face, rested, audio, rate)

    args.deliver = deliver
    from facemap.cli import speech

    assert speech._cmd_speak(args) == 0
    return out, got["face"], got["rested"]


@pytest.fixture(scope="module")
def demo(demo_run):
    return demo_run[0]


def _clip(demo: Path) -> dict:
    from facemap.web.bundle import decode_array

    src = (demo / "clip.js").read_text()
    clip = json.loads(src[src.index("=") + 1:].strip().rstrip(";"))
    tr = clip["track"]
    return {"times": decode_array(tr["times"]).astype(np.int64), "values": decode_array(tr["values"]),
            "names": tuple(tr["names"]), "duration_ms": clip["duration_ms"]}


# --------------------------------------------------------------------------- shaders


def test_generated_es_shaders_are_the_desktop_programs_and_compile_in_the_browser(browser):
    from facemap.web.shaders_es import PROGRAMS, es_sources, shaders_js
    from render.programs import stage_sources

    es = es_sources()
    for name in PROGRAMS:
        desk, _ = stage_sources(name)
        for stage in ("vertex", "fragment"):
            # the same body: only the version line and the precisions differ
            body = desk[f"{stage}_shader"].split("\n", 1)[1]
            assert es[name][stage].endswith(body) and es[name][stage].startswith("#version 300 es\n")
    browser.get("about:blank")
    logs = browser.execute_script(shaders_js() + """
        const gl = document.createElement('canvas').getContext('webgl2');
        const out = {};
        for (const [name, src] of Object.entries(window.FACEMAP_SHADERS)) {
          for (const stage of ['vertex', 'fragment']) {
            const sh = gl.createShader(stage === 'vertex' ? gl.VERTEX_SHADER : gl.FRAGMENT_SHADER);
            gl.shaderSource(sh, src[stage]); gl.compileShader(sh);
            out[name + ' ' + stage] = gl.getShaderParameter(sh, gl.COMPILE_STATUS) ? 'ok' : gl.getShaderInfoLog(sh);
          }
        }
        return out;""")
    assert set(logs) == {f"{n} {s}" for n in PROGRAMS for s in ("vertex", "fragment")}
    assert all(v == "ok" for v in logs.values()), logs


# ----------------------------------------------------------------------- export-web


def test_export_web_folder_and_bad_input(demo, face_files, tmp_path, capsys):
    from facemap.cli.main import main
    from facemap.web.export import EXPORT_FILES

    photo, fit, _, _ = face_files
    assert sorted(p.name for p in demo.iterdir()) == sorted(EXPORT_FILES)
    clip = _clip(demo)
    # what the page plays is the track facemap speak renders: rest at both ends
    assert clip["values"][:2].tolist() == [[CONTROLS[n][0] for n in clip["names"]]] * 2
    # no face in the photo: one line, exit 1, nothing written
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((200, 200, 3), 128, np.uint8))
    out = tmp_path / "x"
    assert main(["export-web", str(blank), "Hello.", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("facemap: error:") and err.count("\n") == 1 and "blank.png" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["blank.png"]
    # nothing to say; a timeline and a text at once; a folder that holds other files
    assert main(["export-web", str(photo), "...", "--fit", str(fit), "-o", str(out)]) == 1
    assert "nothing to say" in capsys.readouterr().err
    assert main(["export-web", str(photo), "Hi", "--timeline", str(fit), "--fit", str(fit), "-o", str(out)]) == 1
    assert "--timeline" in capsys.readouterr().err
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    assert main(["export-web", str(photo), "Hi.", "--fit", str(fit), "-o", str(other)]) == 1
    assert "holds other files" in capsys.readouterr().err and (other / "keep.txt").read_text() == "mine"
    assert not out.exists() and not any(p.name.startswith(".") for p in tmp_path.iterdir())
    # a timeline without sound: the clip has no audio, the page's clock is the audio context's all the same
    cues = tmp_path / "cues.tsv"
    assert main(["phonemes", "Map.", "-o", str(cues)]) == 0
    assert main(["export-web", str(photo), "--timeline", str(cues), "--fit", str(fit), "-o", str(out)]) == 0
    src = (out / "clip.js").read_text()
    assert json.loads(src[src.index("=") + 1:].strip().rstrip(";"))["audio"] is None


def test_export_of_the_bundled_face_is_under_1_5x_its_photo_and_sound(tmp_path, capsys):
    from facemap.cli.main import main

    photo = ROOT / "assets" / "faces" / "astronaut.jpg"
    out = tmp_path / "astronaut"
    text = "Welcome to the museum. The exhibition on the first floor shows the history of space flight."
    assert main(["export-web", str(photo), text, "-o", str(out)]) == 0
    said = capsys.readouterr().out
    total = sum(p.stat().st_size for p in out.iterdir())
    src = (out / "clip.js").read_text()
    clip = json.loads(src[src.index("=") + 1:].strip().rstrip(";"))
    audio = clip["audio"]
    lead = round(clip["lead_in_ms"] * audio["sample_rate"] / 1000)  # the silence put in front
    wav = 44 + 2 * (audio["samples"] - lead)  # the speech as espeak-ng made it, as a 16-bit WAV
    ratio = total / (photo.stat().st_size + wav)
    print(f"{said.strip()}; folder {total / 1024:.0f} kB = {ratio:.2f}x photo {photo.stat().st_size / 1024:.0f} kB "
          f"+ WAV {wav / 1024:.0f} kB ({', '.join(f'{p.name} {p.stat().st_size / 1024:.0f}' for p in sorted(out.iterdir()))})")
    assert ratio < 1.5


# ---------------------------------------------------------------------------- frames


def test_rig_pose_mouth_uniforms_and_strips_in_javascript_match_python(browser, demo, face_files):
    """The page's own JavaScript on control vectors: each control alone at both ends, and seeded mixtures."""
    from render.fringe import build_fringe
    from facemap.look.mouth import mouth_look

    from facemap.face import load_photo_and_fit
    from facemap.web.bundle import resolve_controls

    photo, fit = load_photo_and_fit(face_files[0], face_files[1])  # the face as export-web read it
    wf = fit.wireframe
    rig = Rig(wf)
    browser.get((demo / "index.html").as_uri() + "?autoplay=0")
    _wait_page(browser)
    lo = np.array([CONTROLS[n][1] for n in CONTROL_NAMES], np.float32)
    hi = np.array([CONTROLS[n][2] for n in CONTROL_NAMES], np.float32)
    rows = []
    for k in range(len(CONTROL_NAMES)):
        for x in (lo[k], hi[k]):
            r = np.zeros(len(lo), np.float32)
            r[k] = x
            rows.append(r)
    rng = np.random.default_rng(3)
    rows += list(rng.uniform(lo, hi, (12, len(lo))).astype(np.float32))
    rows += list((rng.uniform(lo, hi, (6, len(lo))) * 1.5).astype(np.float32))  # out of range: clipped alike
    c = np.stack(rows)
    resolved = resolve_controls(rig, c, per_vector=True)  # the page gets its tracks resolved
    got = browser.execute_script("""
        const f = facemap.player.face;
        return arguments[0].map(c => {
          const p = f.pose(Float32Array.from(c));
          const u = Object.assign(f.mouthUniforms(p), f.data.eyes ? f.eyeUniforms(p) : {});
          return {p: Array.from(p), u: Object.fromEntries(Object.entries(u).map(([k, v]) => [k, Array.from(v)])),
                  s: Array.from(f.fringeVertices(p, 0.8)), mix: f.photoMix(p, 0.02)};
        });""", resolved.tolist())
    want = np.stack([rig.pose_many(row[None])[0] for row in c])
    err = np.array([np.abs(np.reshape(g["p"], (-1, 2)) - w).max() for g, w in zip(got, want)])
    assert err.max() < 1e-3, f"JS pose off by up to {err.max():.2g} px (row {int(err.argmax())})"
    from render.mesh import build_mesh

    mo, fr, mesh = mouth_look(photo, wf), build_fringe(wf, (256, 256)), build_mesh(wf, (256, 256))
    looks = [mo]
    try:
        from facemap.look.eyes import eye_look
        from facemap.mapping.iris import irises_for
    except ImportError:  # a renderer without its own eye layers draws the eyeballs with the photo
        pass
    else:
        looks.append(eye_look(photo, wf, irises_for(photo, wf)))  # as the page's bundle builds it
    for g, w in zip(got, want):
        for look in looks:
            for name, value in look.frame_uniforms(w).items():
                assert np.allclose(np.ravel(g["u"][name]), np.ravel(value), atol=2e-4), name
        assert np.allclose(np.reshape(g["s"], (-1, 3)), fr.vertices(w, 0.8), atol=2e-4)
        assert abs(g["mix"] - mesh.photo_mix(w, fade=0.02)) < 1e-5


def test_rest_canvas_equals_facemap_render(browser, demo, face_files, tmp_path):
    from facemap.cli.main import main

    photo, fit, _, _ = face_files
    browser.get((demo / "index.html").as_uri() + "?autoplay=0")
    _wait_page(browser)
    for w, h in ((256, 256), (200, 240)):  # the photo's size; smaller and letterboxed (mipmaps, bars)
        png = tmp_path / f"rest-{w}x{h}.png"
        assert main(["render", str(photo), "--fit", str(fit), "--pose", "rest", "--size", f"{w}x{h}",
                     "-o", str(png)]) == 0
        want = cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB)
        browser.execute_script(f"const c = document.getElementById('face'); c.width = {w}; c.height = {h};")
        got = _canvas(browser, "facemap.player.renderAt(0)")
        _save(f"rest-{w}x{h}-browser.png", got)
        _save(f"rest-{w}x{h}-python.png", want)
        d = float(np.abs(got.astype(np.int16) - want).mean())
        print(f"rest {w}x{h}: mean |browser - facemap render| = {d:.3f}/255")
        assert got.shape == want.shape and d < 3.0


def test_frame_at_a_time_equals_the_python_renderer_in_the_mouth_box(browser, demo_run):
    """Frames of the demo (tags: surprise, a look to the left) against render_video's: the same track,
    posed as one batch by Rig.pose_many, drawn by the offscreen renderer."""
    from facemap.web.bundle import resolve_controls
    from render.offscreen import OffscreenRenderer

    demo, (photo, fit), rested = demo_run
    wf = fit.wireframe
    t_frames = rested.frame_times
    raw = rested.track.sample(t_frames)
    rig = Rig(wf)
    nodes = rig.pose_many(raw)  # as facemap.video.render_video poses a video's frames
    clip = _clip(demo)
    assert np.array_equal(clip["times"], t_frames)
    assert np.allclose(clip["values"], resolve_controls(rig, raw), atol=1e-6)  # what the page got
    col = {n: i for i, n in enumerate(CONTROL_NAMES)}
    # frames: the widest open mouth, a closure (lip_close high), the furthest look
    picks = {"open": int(np.argmax(raw[:, col["jaw_open"]])),
             "closed": int(np.argmax(raw[:, col["lip_close"]] * (t_frames > 150))),
             "look": int(np.argmax(np.abs(raw[:, col["gaze_x"]])))}
    browser.get((demo / "index.html").as_uri() + "?autoplay=0")
    _wait_page(browser)
    mask = mouth_box_mask(wf, (256, 256))
    with OffscreenRenderer(photo, wf, size=(256, 256)) as r:  # speak's renderer (no multisampling)
        for what, i in picks.items():
            t = int(t_frames[i])
            want = r.render(nodes[i])[..., :3].copy()
            got = _canvas(browser, f"facemap.player.renderAt({t})")
            d = mean_abs_diff(got, want, mask)
            whole = float(np.abs(got.astype(np.int16) - want).mean())
            print(f"{what}: t={t} ms (jaw_open {raw[i, col['jaw_open']]:.2f}, gaze_x {raw[i, col['gaze_x']]:.2f}): "
                  f"mouth box {d:.3f}/255, whole frame {whole:.3f}/255")
            _save(f"{what}-t{t}-browser.png", got)
            _save(f"{what}-t{t}-python.png", want)
            assert d < 4.0 and whole < 4.0
            # the frame really moved: it is not the rest pose
            assert float(np.abs(got.astype(np.int16) - photo[..., ::-1]).mean()) > 1.0


@pytest.mark.realtime
def test_export_plays_to_the_end_from_file_url(browser, demo):
    clip = _clip(demo)
    browser.get((demo / "index.html").as_uri())
    _wait_page(browser)
    dur = clip["duration_ms"]
    _poll(browser, "return facemap.player.state === 'ended'", 30 + 3 * dur / 1000, "the page to report ended")
    st = browser.execute_script("""
        const p = facemap.player;
        return {frames: p.frames.length, first: p.frames[0], last: p.frames[p.frames.length - 1],
                ctx: p.ctx.state, audio: !!p._buffer, audio_s: p._buffer ? p._buffer.duration : 0};""")
    print(f"played {dur:.0f} ms in {st['frames']} frames; audio {st['audio_s']:.3f} s")
    assert st["audio"] and st["ctx"] == "running"
    # the audio clock ran through the clip at the speed of the wall clock (its own frames' stamps)
    (t0, p0), (t1, p1) = st["first"], st["last"]
    assert t1 >= dur and 0.9 < (t1 - t0) / (p1 - p0) < 1.1
    assert st["frames"] >= dur / 200  # drawn all along, not only at the end


# ------------------------------------------------------------------------------ kiosk


@pytest.fixture(scope="module")
def kiosk(astronaut_face):
    """A kiosk session (espeak-ng, wall clock, no idle motion) ticking at 60 fps behind a server with a token."""
    from facemap.live.clocks import WallOutput
    from facemap.face import Face
    from facemap.live.kiosk import KioskConfig, KioskSession, run_headless
    from facemap.live.kiosk_http import make_server

    photo, wf = astronaut_face
    fit = Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2), np.float32))
    s = KioskSession(Face(photo, fit, Rig(wf)), WallOutput(), config=KioskConfig(idle=False, max_queue=4))
    s.check_voice(s.config.voice)  # as a running kiosk has: its voice known, espeak-ng loaded
    stop = threading.Event()
    th = threading.Thread(target=run_headless, args=(s,), kwargs=dict(fps=60, stop=stop), daemon=True)
    th.start()
    srv = make_server(s, "127.0.0.1", 0, token=TOKEN).start()
    yield s, srv
    srv.close()
    stop.set()
    th.join(5)
    s.close()


@pytest.mark.realtime
def test_kiosk_page_mouth_moves_within_300_ms_of_say_on_the_audio_clock(browser, kiosk):
    s, srv = kiosk
    browser.get(srv.url + "/?size=256x256")
    _wait_page(browser)
    _poll(browser, "return facemap.kiosk.connected === true", 10, "the event stream")
    rest = _canvas(browser)
    got = browser.execute_async_script("""
        const done = arguments[arguments.length - 1];
        const t0 = performance.now();
        fetch('/say', {method: 'POST', headers: {'Authorization': 'Bearer ' + arguments[0],
                                                  'Content-Type': 'application/json'},
                       body: JSON.stringify({text: arguments[1]})})
          .then(r => r.json().then(j => done({t0, status: r.status, id: j.id})));""", TOKEN, TEXT)
    assert got["status"] == 202
    uid = got["id"]
    u = _poll(browser, f"const u = facemap.kiosk.utterances['{uid}']; return u && u.t_first_move !== undefined && "
                       "{t_event: u.t_event, t_start: u.t_start, t_first_move: u.t_first_move, ms: u.first_move_ms,"
                       " diff: u.first_move_diff}", 20, "the page's mouth to move")
    latency = u["t_first_move"] - got["t0"]
    print(f"POST /say -> event {u['t_event'] - got['t0']:.0f} ms, sound starts {u['t_start'] - got['t0']:.0f} ms, "
          f"mouth moves {latency:.0f} ms (at {u['ms']:.0f} ms of the utterance, mouth box changed {u['diff']:.1f}/255)")
    assert latency < 300
    mid = _canvas(browser)  # mid-speech
    # while it speaks: the pose drawn is the audio clock's at the moment of drawing, and the mouth lags
    # the clock by at most the time since that frame (one frame)
    samples = []
    for _ in range(12):
        v = browser.execute_script(f"""
            const k = facemap.kiosk, u = k.utterances['{uid}'], f = k.lastFrame;
            if (!u || u.state !== 'speaking' || f.utterance !== '{uid}') return null;
            const clock = k.utteranceMs(u), since = performance.now() - f.perf;
            const fr = u.frames.slice(-30), steps = fr.slice(1).map((x, i) => x[1] - fr[i][1]);
            return {{clock, drawn: f.utterance_ms, since, frame_ms: steps.reduce((a, b) => a + b, 0) / steps.length,
                     rate: (fr[fr.length - 1][0] - fr[0][0]) / (fr[fr.length - 1][1] - fr[0][1])}};""")
        if v is not None:
            samples.append(v)
        time.sleep(0.07)
    _save("kiosk-rest.png", rest)
    _save("kiosk-speaking.png", mid)
    assert len(samples) >= 4, "the utterance ended before the clock could be read"
    lag = np.array([v["clock"] - v["drawn"] for v in samples])
    since = np.array([v["since"] for v in samples])
    frame = float(np.median([v["frame_ms"] for v in samples]))
    print(f"audio clock - mouth: median {np.median(lag):.1f} ms, max {lag.max():.1f} ms; "
          f"page frame {frame:.1f} ms; clock rate {np.median([v['rate'] for v in samples]):.3f}")
    # the pose drawn was the audio clock's when drawn: since then the clock ran on with the wall clock,
    # up to the clock's own step (the output timestamps move an audio callback, 10-20 ms, at a time)
    jitter = np.abs(lag - since)
    print(f"|(clock - mouth) - time since the frame|: max {jitter.max():.1f} ms")
    assert np.all(jitter < 20.0)
    assert np.median(lag) <= frame  # the mouth is at most one frame behind the sound
    assert all(0.9 < v["rate"] < 1.1 for v in samples)
    box = mouth_box_mask(s.face.fit.wireframe, (256, 256))
    assert mean_abs_diff(mid, rest, box) > 1.0
    _poll(browser, f"const u = facemap.kiosk.utterances['{uid}']; return u && u.state === 'done'", 20,
          "the utterance to end in the page")


def _req(url, method, path, body=None, headers=None):
    host, port = url.removeprefix("http://").rsplit(":", 1)
    c = http.client.HTTPConnection(host, int(port), timeout=10)
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    c.request(method, path, body=data, headers=headers or {})
    r = c.getresponse()
    out = r.status, r.read(), dict(r.getheaders())
    c.close()
    return out


def test_remote_kiosk_needs_its_token(astronaut_face, capsys, monkeypatch):
    from facemap.cli.main import main
    from facemap.live.clocks import WallOutput
    from facemap.face import Face
    from facemap.live.kiosk import KioskConfig, KioskSession
    from facemap.live.kiosk_http import BindError, make_server

    photo, wf = astronaut_face
    fit = Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2), np.float32))
    s = KioskSession(Face(photo, fit, Rig(wf)), WallOutput(), config=KioskConfig(idle=False))
    try:
        with pytest.raises(BindError, match="needs a token"):
            make_server(s, "0.0.0.0", 0, allow_remote=True)
        with pytest.raises(BindError, match="at least 12"):
            make_server(s, "0.0.0.0", 0, allow_remote=True, token="short")
        srv = make_server(s, "0.0.0.0", 0, allow_remote=True, token=TOKEN, cors="https://museum.example").start()
        url = f"http://127.0.0.1:{srv.server_address[1]}"
        try:
            say = {"text": "Hi."}
            assert _req(url, "POST", "/say", say)[0] == 401
            assert _req(url, "POST", "/say", say, {"Authorization": "Bearer wrong-token-xxxxxx"})[0] == 401
            assert _req(url, "POST", "/stop", {})[0] == 401
            st, page, hdr = _req(url, "GET", "/operator")
            assert st == 401 and b'action="/login"' in page and hdr["Content-Type"].startswith("text/html")
            assert _req(url, "GET", "/status")[0] == 401
            # the viewer page and its feed are public
            assert _req(url, "GET", "/")[0] == 200 and _req(url, "GET", "/face.json")[0] == 200
            auth = {"Authorization": f"Bearer {TOKEN}"}
            assert _req(url, "POST", "/say", say, auth)[0] == 202
            assert _req(url, "GET", "/operator", headers=auth)[0] == 200
            # the login form sets a cookie that opens the operator page and /say
            st, _, hdr = _req(url, "POST", "/login", f"token={TOKEN}".encode(),
                              {"Content-Type": "application/x-www-form-urlencoded"})
            assert st == 303 and hdr["Location"] == "/operator"
            cookie = hdr["Set-Cookie"].split(";", 1)[0]
            assert "HttpOnly" in hdr["Set-Cookie"] and "SameSite=Strict" in hdr["Set-Cookie"]
            assert _req(url, "GET", "/operator", headers={"Cookie": cookie})[0] == 200
            assert _req(url, "POST", "/say", say, {"Cookie": cookie})[0] == 202
            assert _req(url, "POST", "/login", b"token=nope", {"Content-Type": "application/x-www-form-urlencoded"}
                        )[0] == 401
            # CORS: only the one origin named, preflight included
            h = _req(url, "GET", "/health", headers={"Origin": "https://museum.example"})[2]
            assert h.get("Access-Control-Allow-Origin") == "https://museum.example"
            assert "Access-Control-Allow-Origin" not in _req(url, "GET", "/health",
                                                             headers={"Origin": "https://evil.example"})[2]
            st, _, h = _req(url, "OPTIONS", "/say", headers={"Origin": "https://museum.example",
                                                             "Access-Control-Request-Method": "POST"})
            assert st == 204 and "Authorization" in h["Access-Control-Allow-Headers"]
            assert _req(url, "OPTIONS", "/say", headers={"Origin": "https://evil.example"})[0] == 403
            # failed logins are rate limited per address
            codes = [_req(url, "POST", "/say", say)[0] for _ in range(40)]
            assert codes[-1] == 429 and set(codes) <= {401, 429}
        finally:
            srv.close()
    finally:
        s.close()
    # the command refuses a remote kiosk without a token, before any slow work
    monkeypatch.delenv("FACEMAP_TOKEN", raising=False)
    assert main(["kiosk", "face.jpg", "--host", "0.0.0.0", "--allow-remote", "--headless"]) == 1
    err = capsys.readouterr().err
    assert "FACEMAP_TOKEN" in err and err.count("\n") == 1


def test_operator_page_logs_in_and_says_and_the_page_follows_a_new_face(browser, kiosk):
    from selenium.webdriver.common.by import By

    s, srv = kiosk
    browser.delete_all_cookies()
    browser.get(srv.url + "/operator")
    assert "log in" in browser.title.lower()  # the 401 page's login form
    browser.find_element(By.NAME, "token").send_keys(TOKEN)
    browser.find_element(By.TAG_NAME, "form").submit()
    _poll(browser, "return document.title.includes('operator') && document.getElementById('state') && "
                   "document.getElementById('state').textContent !== '?'", 10, "the operator page")
    before = set(s.status()["utterances"])
    browser.find_element(By.ID, "text").send_keys("Welcome to the museum.")
    browser.find_element(By.CSS_SELECTOR, "button[type=submit]").click()
    _poll(browser, "return document.getElementById('list').textContent.includes('Welcome to the museum.')", 10,
          "the operator's queue to list the new utterance")
    new = set(s.status()["utterances"]) - before
    assert len(new) == 1 and s.utterance(new.pop())["source"] == "http"
    s.wait_idle(timeout=20)
    # a camera refit gives the kiosk a new face: a viewer page takes it up with the next utterance
    browser.get(srv.url + "/?size=128x128")
    _wait_page(browser)
    _poll(browser, "return facemap.kiosk.connected === true", 10, "the event stream")
    n = len(s.faces)
    assert browser.execute_script("return facemap.kiosk.face.data.kiosk_face") == n - 1
    s.set_face(s.face)
    st, _, _ = _req(srv.url, "POST", "/say", {"text": "Hello."}, {"Authorization": f"Bearer {TOKEN}"})
    assert st == 202
    _poll(browser, f"return facemap.kiosk.face.data.kiosk_face === {n}", 20, "the page to take up the new face")
    s.wait_idle(timeout=20)


def test_kiosk_page_idles_with_the_kiosks_own_blinks_and_motion(browser, astronaut_face):
    """With idle motion on, the page's face between utterances is the kiosk's Ambient at the page's time."""
    from facemap.live.clocks import WallOutput
    from facemap.face import Face
    from facemap.live.kiosk import KioskConfig, KioskSession
    from facemap.live.kiosk_http import make_server
    from facemap.web.bundle import resolve_controls

    photo, wf = astronaut_face
    fit = Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2), np.float32))
    s = KioskSession(Face(photo, fit, Rig(wf)), WallOutput(), config=KioskConfig(seed=5))
    srv = make_server(s, "127.0.0.1", 0).start()
    try:
        browser.get(srv.url + "/")  # no ?size: the canvas takes the window's pixels, the face letterboxed
        _wait_page(browser)
        assert browser.execute_script("const c = document.getElementById('face'); "
                                      "return [c.width, c.height, innerWidth, innerHeight].join()") \
            == ",".join(map(str, browser.execute_script("return [innerWidth, innerHeight]") * 2))
        _poll(browser, "return facemap.kiosk.lastFrame && facemap.kiosk.lastFrame.idle", 10,
              "a frame drawn with the first idle chunk")
        rows = []
        for _ in range(8):
            rows.append(browser.execute_script(
                "const f = facemap.kiosk.lastFrame; return [f.session_ms, Array.from(f.controls)];"))
            time.sleep(0.15)
        body = [i for i in range(len(CONTROL_NAMES)) if i not in s._mouth]
        for t_ms, c in rows:
            want = resolve_controls(s.face.rig, s.ambient.controls(t_ms / 1000.0)[None], per_vector=True)[0]
            assert np.allclose(np.asarray(c)[body], want[body], atol=1e-5), (t_ms, np.asarray(c)[body], want[body])
        moving = np.ptp(np.array([c for _, c in rows]), axis=0)
        print(f"page idle over {rows[-1][0] - rows[0][0]:.0f} ms: controls that moved: "
              f"{', '.join(n for n, m in zip(CONTROL_NAMES, moving) if m > 0)}")
        assert moving[CONTROL_NAMES.index("head_dx")] > 0  # the sway runs in the page
    finally:
        srv.close()
        s.close()


def test_export_plays_from_a_static_web_server(browser, demo):
    """The same folder behind a plain static server (python -m http.server): the same first frame as file://."""
    import functools
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    browser.get((demo / "index.html").as_uri() + "?autoplay=0")
    _wait_page(browser)
    local = _canvas(browser, "facemap.player.renderAt(500)")
    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    srv = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(demo)))
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    try:
        browser.get(f"http://127.0.0.1:{srv.server_address[1]}/index.html?autoplay=0")
        _wait_page(browser)
        served = _canvas(browser, "facemap.player.renderAt(500)")
    finally:
        srv.shutdown()
        srv.server_close()
    assert np.array_equal(local, served)


def test_export_web_reports_each_step_to_its_progress_bar(demo_run, tmp_path):
    from facemap.web.export import EXPORT_FILES, export_web

    _, (photo, fit), rested = demo_run
    seen = []
    res = export_web(tmp_path / "again", photo, fit, rested, progress=lambda done, total: seen.append((done, total)))
    total = 3 + len(EXPORT_FILES)
    assert seen == [(k, total) for k in range(1, total + 1)]
    assert sorted(res.files) == sorted(EXPORT_FILES)
