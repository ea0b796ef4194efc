"""The kiosk looks at the visitor: a real face photo moving across a video "camera", BlazeFace, pursuit.

The camera stands in as a video file (``--camera video``): the astronaut's
photo (cropped to her head, 200 px, the face about 110 px) slides across a 640 x 360 grey canvas from the left edge to the
right and back.  A camera image is not a mirror: a face on the camera's right
is a visitor standing to the screen's left, so the face must look to the
image's left (``gaze_x < 0``), and the other way round.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES
from facemap.store.fitfile import Fit
from facemap.video.export import decode_audio, probe
from facemap.live.clocks import ManualClock, WallOutput
from facemap.live.camera import Camera, LookConfig, VisitorTracker, gaze_toward
from facemap.face import Face
from facemap.live.kiosk import KioskConfig, KioskSession
from facemap.rig import Rig
from facemap.speech import synthesize
from facemap.speech.gaze import PursuitConfig

ROOT = Path(__file__).resolve().parents[1]
W, H, SIDE, MOVE, HOLD = 640, 360, 200, 45, 20
N = 2 * (MOVE + HOLD)  # frames of the video (30 fps)
GX, GY = CONTROL_NAMES.index("gaze_x"), CONTROL_NAMES.index("gaze_y")


def _xs():
    """Left edge of the face photo in each frame: left to right in 1.5 s, a stop, back, a stop."""
    there = np.linspace(0, W - SIDE, MOVE).round().astype(int)
    return np.concatenate([there, np.full(HOLD, there[-1]), there[::-1], np.full(HOLD, there[0])])


def _write_video(path: Path, photo_path: Path | None) -> None:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (W, H))
    assert vw.isOpened()
    face = None
    if photo_path is not None:
        head = cv2.imread(str(photo_path))[33:223, 130:320]  # BlazeFace's box is (178, 81, 94, 94) in it
        face = cv2.resize(head, (SIDE, SIDE), interpolation=cv2.INTER_AREA)
    for x in _xs():
        canvas = np.full((H, W, 3), 90, np.uint8)
        if face is not None:
            canvas[80:80 + SIDE, x:x + SIDE] = face
        vw.write(canvas)
    vw.release()


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    d = tmp_path_factory.mktemp("look")
    _write_video(d / "visitor.avi", ROOT / "assets/faces/astronaut.jpg")
    _write_video(d / "empty.avi", None)
    return d / "visitor.avi", d / "empty.avi"


@pytest.fixture(scope="module")
def face(astronaut):
    photo, wf = astronaut
    fit = Fit(wireframe=wf, width=photo.shape[1], height=photo.shape[0], features=np.zeros((5, 2), np.float32))
    return Face(photo, fit, Rig(wf))


def test_gaze_toward_is_the_viewers_side():
    left, right = gaze_toward((0, 100, 100, 100), (W, H)), gaze_toward((540, 100, 100, 100), (W, H))
    assert left[0] > 0.5 and right[0] < -0.5  # look toward the image side where the visitor stands
    assert gaze_toward((0, 100, 100, 100), (W, H), LookConfig(mirror=True))[0] < -0.5
    assert gaze_toward((270, 0, 100, 60), (W, H))[1] < 0 < gaze_toward((270, 300, 100, 60), (W, H))[1]
    with pytest.raises(ValueError, match="LookConfig.gain_x"):
        LookConfig(gain_x=2.0)


def test_blazeface_finds_the_visitor_and_the_gaze_follows_their_side(videos):
    with Camera(str(videos[0])) as cam:
        tr = VisitorTracker(cam)
        seen = [tr.update() for _ in range(N)]
    assert sum(v is not None for v in seen) >= N - 2
    centre = _xs() + SIDE / 2
    got = [(c, v.gaze[0], v.box) for c, v in zip(centre, seen) if v is not None]
    c, gx, boxes = np.array([g[0] for g in got]), np.array([g[1] for g in got]), [g[2] for g in got]
    # the box is on the photo's face
    for cx, b in zip(c, boxes):
        assert abs(b[0] + b[2] / 2 - cx) < 0.25 * SIDE
    assert np.corrcoef(c, gx)[0, 1] < -0.98
    assert np.all(gx[c < W / 2 - 150] > 0.3) and np.all(gx[c > W / 2 + 150] < -0.3)


def test_kiosk_eyes_pursue_the_visitor_smoothly(videos, face):
    clock = ManualClock()
    pc = PursuitConfig()
    with Camera(str(videos[0])) as cam:
        tr = VisitorTracker(cam, clock=clock)
        with KioskSession(face, WallOutput(time_source=clock), time_source=clock, looker=tr, pursuit=pc,
                          config=KioskConfig(seed=1)) as s:
            gaze, seen = [], []
            for _ in range(N):  # across and back
                seen.append(tr.update())
                gaze.append(s.tick().controls[[GX, GY]])
                clock.advance(1 / 30)
    g = np.array(gaze)
    target = np.array([v.gaze[0] if v is not None else np.nan for v in seen])
    # after the hand-over (0.3 s), the eyes never move faster than the pursuit's limit
    speed = np.abs(np.diff(g[15:, 0])) * 30
    assert speed.max() <= pc.max_speed * 1.02
    # ... and they get there: at each stop the eyes settle on the visitor
    right, left = MOVE + HOLD - 1, N - 1  # the last frames of the stops at the camera's right and left
    assert target[right] < -0.5 and abs(g[right, 0] - target[right]) < 0.05  # camera's right: look image-left
    assert target[left] > 0.5 and abs(g[left, 0] - target[left]) < 0.05
    # on the way the gaze lags the visitor (a pursuit, not a jump: about 2 / omega = 0.25 s behind) but
    # follows them, turning the same way all along
    out, back = np.r_[12:MOVE + HOLD], np.r_[MOVE + HOLD + 3:N]
    assert np.all(np.diff(g[out, 0]) < 1e-6) and np.all(np.diff(g[back, 0]) > -1e-6)
    lagged = target[np.r_[12:MOVE]]
    assert np.all(np.abs(g[np.r_[12:MOVE], 0] - lagged) < 0.3)
    assert np.all(np.abs(g[np.r_[12 + 7:MOVE + 7], 0] - lagged) < 0.06)  # ~7 frames behind


def test_nobody_there_is_the_idle_gaze(videos, face):
    clock = ManualClock()
    with Camera(str(videos[1])) as cam:
        tr = VisitorTracker(cam, clock=clock)
        with KioskSession(face, WallOutput(time_source=clock), time_source=clock, looker=tr,
                          config=KioskConfig(seed=2)) as s:
            for _ in range(40):
                assert tr.update() is None and tr.target() is None
                fs = s.tick()
                np.testing.assert_array_equal(fs.controls[[GX, GY]], s.ambient.controls(fs.t)[[GX, GY]])
                clock.advance(1 / 30)


def test_the_visitor_is_forgotten_after_lost_after_s(videos, face):
    clock = ManualClock()
    with Camera(str(videos[0])) as cam:
        tr = VisitorTracker(cam, clock=clock, config=LookConfig(lost_after_s=0.5))
        assert tr.update() is not None and tr.target() is not None
        clock.advance(0.4)
        assert tr.target() is not None
        clock.advance(0.2)
        assert tr.target() is None


def test_cli_kiosk_photo_with_a_camera_looks_and_says_tagged_text(videos, tmp_path):
    out = tmp_path / "k.mp4"
    r = subprocess.run([sys.executable, "-m", "facemap", "kiosk", "assets/faces/astronaut.jpg", "--camera",
                        str(videos[0]), "--headless", "--no-http", "--no-sound", "--exit-on-eof", "--record",
                        str(out), "--size", "64x64", "--record-fps", "10"],
                       input="[smile] Hello there!\n[smlie] typo\n", cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "unknown tag [smlie]" in r.stderr  # the bad line is refused, the kiosk goes on
    # The recording is the face as shown, with the sound heard: 64x64 at 10 fps, as long as its sound.
    info = probe(out)
    v = info["video"]
    assert (v["width"], v["height"], v["fps"]) == (64, 64, 10.0)
    assert info["audio"]["duration"] == pytest.approx(v["frames"] / 10, abs=0.15)
    # What was heard is "Hello there!" once: the tag is not read out, and the refused line is not said.
    pcm, sr = decode_audio(out)
    sp = synthesize("Hello there!")
    heard, want = _voiced_s(pcm, sr), _voiced_s(sp.audio, sp.sample_rate)
    assert heard == pytest.approx(want, rel=0.15), (heard, want)
    # The face moved while it was shown (speech, the look toward the visitor, idle motion), frame to frame.
    frames = np.stack([f for f, _ in zip(_frames(out), range(v["frames"]))])
    assert frames.shape[0] == v["frames"] and np.abs(np.diff(frames.astype(np.int16), axis=0)).max() > 20


def _voiced_s(audio: np.ndarray, sample_rate: int) -> float:
    """Seconds of ``audio`` in 20 ms windows louder than a tenth of its loudest window (RMS)."""
    w = sample_rate // 50
    x = audio[: audio.size // w * w].astype(np.float64).reshape(-1, w)
    rms = np.sqrt((x ** 2).mean(axis=1))
    return float((rms > 0.1 * rms.max()).sum() * 0.02)


def _frames(path: Path):
    cap = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, f = cap.read()
            if not ok:
                return
            yield f
    finally:
        cap.release()


# ------------------------------------------------------------------ tags through the kiosk


def test_say_checks_tags_and_the_face_smiles_where_the_tag_stands(face):
    from facemap.live.kiosk import BadRequest

    clock = ManualClock()
    sm = CONTROL_NAMES.index("smile")
    with KioskSession(face, WallOutput(time_source=clock), time_source=clock, config=KioskConfig(seed=3)) as s:
        with pytest.raises(BadRequest, match=r"unknown tag \[grin\]"):
            s.say("Hello [grin] there")
        with pytest.raises(BadRequest, match="only tags"):
            s.say("[smile] [look left]")
        uid = s.say("Hello there! [smile] Welcome to the museum.")
        frames = []
        while len(frames) < 600:
            fs = s.tick()
            frames.append(fs)
            if s.idle() and len(frames) > 5:
                break
            if s.status()["current"] is None and s.status()["queue"]:
                import time

                time.sleep(0.002)
                continue
            clock.advance(1 / 30)
        assert s.status()["utterances"][uid]["state"] == "done"
    spoken = [f for f in frames if f.utterance == uid]
    smile = np.array([f.controls[sm] for f in spoken])
    ut = np.array([f.utterance_t for f in spoken])
    first = ut[np.flatnonzero(smile > 0)[0]]
    # the tag stands after "Hello there!": about 0.6-1.2 s in at 175 words a minute, not at the start
    assert 0.5 < first < 1.5 and smile[ut < first - 0.05].max() == 0 and smile.max() > 0.99
    after = [f for f in frames[frames.index(spoken[-1]) + 1:]]
    tail = np.array([f.controls[sm] for f in after])
    assert tail[0] > 0.9 and tail[-1] == 0  # it ramps out after the utterance instead of jumping
    assert np.all(np.diff(tail) <= 1e-6) and any(f.settling for f in after)
