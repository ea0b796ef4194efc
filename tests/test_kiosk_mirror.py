"""``facemap kiosk --mirror``: the face mirrors the visitor while it has nothing to say.

The visitor is a real video used as the camera: the corpus face rendered
talking from a seeded control track (the real renderer and encoder), so the
mirrored jaw has a known answer; a grey video is a camera with nobody in
front of it.  The session runs on a manual clock, the mirror is stepped one
camera frame per drawn frame (``Mirror.update``), except in the threaded
test, where it tracks on its own thread in real time.
"""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

from facemap.live.clocks import ManualClock, WallOutput
from facemap.live.kiosk import KioskConfig, KioskSession
from facemap.live.kiosk.mirror import Mirror, MirrorConfig
from facemap.rig.control import CONTROL_NAMES, N_CONTROLS
from facemap.speech.visemes import MOUTH_INDEX

I = {n: i for i, n in enumerate(CONTROL_NAMES)}
FPS = 24.0
N = 72


def _truth() -> np.ndarray:
    """(N, C): the jaw opening and closing (rest for the first 6 frames: the visitor's neutral)."""
    c = np.zeros((N, N_CONTROLS), np.float32)
    t = np.arange(N)
    jaw = np.clip(0.5 + 0.45 * np.sin(2 * np.pi * t / 18 + 0.7), 0, 1)
    jaw[:6] = 0.0
    c[:, I["jaw_open"]] = jaw
    return c


@pytest.fixture(scope="module")
def franck(gl_context):
    from _corpus import require_models, skip_data_missing

    from facemap._paths import corpus_dir
    from facemap.face import Face, load_photo_and_fit
    from facemap.rig.cache import cached_rig

    require_models()
    still = corpus_dir() / "franck_02159.jpg"
    if not still.is_file():
        skip_data_missing(f"{still} absent; run scripts/fetch_faces.py (scripts/setup.sh does)")
    photo, fit = load_photo_and_fit(still, quiet=True)
    return Face(photo, fit, cached_rig(fit.wireframe))


@pytest.fixture(scope="module")
def visitor(franck, gl_context, tmp_path_factory):
    """A video of the face talking from ``_truth()`` (the camera's visitor)."""
    from facemap.track.trackfile import ControlFrames
    from facemap.video import VideoSettings, render_video

    d = tmp_path_factory.mktemp("mirror")
    frames = ControlFrames(fps=FPS, values=_truth())
    path = d / "visitor.mp4"
    render_video(path, franck.photo, franck.fit, frames.control_track(), duration_ms=frames.duration_ms,
                 settings=VideoSettings(fps=FPS), context=gl_context)
    return path


@pytest.fixture(scope="module")
def nobody(tmp_path_factory):
    """A grey video: a camera with nobody in front of it."""
    path = tmp_path_factory.mktemp("mirror") / "nobody.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (320, 240))
    for k in range(24):
        w.write(np.full((240, 320, 3), 120 + k % 3, np.uint8))
    w.release()
    return path


def _frames(path):
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            return out
        out.append(f)


def test_mirrored_jaw_follows_the_visitor(franck, visitor, gl_context):
    from facemap.live.camera import Camera
    from facemap.track.retarget import face_calibration

    cal = face_calibration(franck.photo, franck.fit, franck.rig, context=gl_context)
    with Camera(str(visitor)) as cam:
        m = Mirror(cam, franck.rig, calibration=cal, clock=ManualClock())
        assert m.fps == pytest.approx(FPS)
        got = np.stack([m.update() for _ in range(N)])  # the camera's next frame each time
    assert m.tracked == N
    jaw, truth = got[:, I["jaw_open"]], _truth()[:, I["jaw_open"]]
    r = float(np.corrcoef(jaw[6:], truth[6:])[0, 1])
    rms = float(np.sqrt(np.mean((jaw - truth) ** 2)))
    assert r > 0.9, f"mirrored jaw vs the visitor's: correlation {r:.3f}"
    assert rms < 0.12, f"mirrored jaw RMS error {rms:.3f}"
    # nothing else moved: the lids stay open, the head still
    assert got[:, [I["blink_l"], I["blink_r"]]].max() < 0.5
    assert np.abs(got[:, I["head_roll"]]).max() < 3.0


def test_a_refit_face_is_driven_from_the_next_frame(franck, visitor, gl_context):
    """After ``set_rig`` (the kiosk's F) the controls come from the new rig's retargeting,
    taken against the visitor's next frame, while the tracker keeps its hold of the visitor."""
    from facemap.rig import Rig, RigConfig
    from facemap.track.retarget import face_calibration

    frames = _frames(visitor)
    m = Mirror(None, franck.rig, clock=ManualClock(), fps=FPS)
    before = np.stack([m.update(f) for f in frames])[:, I["jaw_open"]]
    tracker = m.puppet.tracker
    # a different face's rig: the same wireframe with a jaw that drops less far, so the
    # same visitor needs a larger jaw_open on it (the retargeting inverts the rig's response)
    rig2 = Rig(franck.fit.wireframe, RigConfig(jaw_drop=0.5 * RigConfig().jaw_drop))
    m.set_rig(rig2, face_calibration(franck.photo, franck.fit, rig2, context=gl_context))
    assert m.puppet.rig is rig2 and m.puppet.tracker is tracker
    got = np.stack([m.update(f) for f in frames])  # the video again: its rest frames are the new neutral
    assert m.puppet._rt is not None and m.puppet._rt.rig is rig2
    jaw, truth = got[:, I["jaw_open"]], _truth()[:, I["jaw_open"]]
    r = float(np.corrcoef(jaw[6:], truth[6:])[0, 1])
    assert r > 0.9, f"jaw on the refitted face vs the visitor's: correlation {r:.3f}"
    # the rest frames after the refit are the new neutral: near 0 (the new rig's larger gain
    # magnifies the tracking's noise there too, 0.05-0.11 measured), far below the open frames'
    rest, opened = float(jaw[:6].mean()), float(jaw[6:].mean())
    assert rest < 0.25 * opened, f"the first frames after the refit: jaw {rest:.3f} (open frames {opened:.3f})"
    gain = float(jaw[6:].mean() / before[6:].mean())
    assert gain > 1.25, f"the new rig's shorter jaw needs more jaw_open: {gain:.2f}x the old rig's"


def _run(session, mirror, clock, frames, n, k0=0):
    """n drawn frames at FPS, the mirror stepped once before each; (FrameStates, mirror weights)."""
    out, w = [], []
    for k in range(n):
        mirror.update(frames[(k0 + k) % len(frames)])
        out.append(session.tick())
        w.append(mirror.weight)
        clock.advance(1.0 / FPS)
    return out, np.array(w)


def test_a_say_takes_over_from_the_mirror_and_hands_back(franck, visitor):
    frames = _frames(visitor)
    clock = ManualClock()
    m = Mirror(None, franck.rig, config=MirrorConfig(ramp_s=0.4), clock=clock, fps=FPS)
    with KioskSession(franck, WallOutput(time_source=clock), time_source=clock, mirror=m,
                      config=KioskConfig(seed=3)) as s:
        fs, w = _run(s, m, clock, frames, 24)
        assert w[0] < 0.05 and w[-1] == 1.0 and np.all(np.diff(w) >= 0)  # ramped in, not switched
        # while mirroring, the face is the visitor's: the mirror's latest controls, not the idle face
        last = fs[-1]
        np.testing.assert_allclose(last.controls, m.latest(), atol=1e-6)
        assert abs(last.controls[I["jaw_open"]] - last.idle_controls[I["jaw_open"]]) > 0.05
        # a /say: the utterance's mouth at once, the mirror fading out over ramp_s
        s.say("Hello there, how are you?")
        k = 24
        while s.status()["current"] is None:  # synthesised on the worker (real time)
            assert s.status()["queue"] == 1, s.status()
            time.sleep(0.01)
            m.update(frames[k % len(frames)])
            s.tick()
        said, ws = _run(s, m, clock, frames, 400, k)
        speaking = np.array([f.utterance is not None for f in said])
        assert speaking[0] and not speaking[-1], "the utterance did not end within the frames run"
        end = int(np.argmin(speaking))
        ramp = int(np.ceil(0.4 * FPS)) + 1
        assert np.all(ws[ramp:end] == 0.0), "the mirror did not hand the face to the utterance"
        assert np.all(np.diff(ws[:ramp]) <= 0)
        # the utterance's mouth, not the visitor's, once the mirror is out
        track_mouth = [f.controls[MOUTH_INDEX] for f in said[ramp:end]]
        mirror_jaw = np.array([f.controls[I["jaw_open"]] for f in said[ramp:end]])
        assert np.ptp(mirror_jaw) > 0.1 and len(track_mouth) > 10
        # ... and handed back, smoothly, after it
        back = ws[end:]
        assert back[-1] == 1.0 and np.all(np.diff(back) >= 0)
        step = np.diff(ws[end - 1:end + ramp + 1])
        assert step.max() <= np.pi / 2 / (0.4 * FPS) + 1e-9, "the hand-back jumps"
        np.testing.assert_allclose(said[-1].controls, m.latest(), atol=1e-6)


def test_with_nobody_there_the_face_idles(franck, nobody):
    clock = ManualClock()
    m = Mirror(None, franck.rig, clock=clock, fps=FPS)
    frames = _frames(nobody)
    assert len(frames) == 24
    with KioskSession(franck, WallOutput(time_source=clock), time_source=clock, mirror=m,
                      config=KioskConfig(seed=1)) as s:
        fs, w = _run(s, m, clock, frames, 120)
    assert m.frames == 120 and m.tracked == 0 and m.latest() is None and m.target() is None
    assert np.all(w == 0.0)
    c = np.stack([f.controls for f in fs])
    np.testing.assert_array_equal(c, np.stack([f.idle_controls for f in fs]))
    assert np.ptp(c[:, I["head_dx"]]) > 0 or np.ptp(c[:, I["blink_l"]]) > 0  # the idle face moves


def test_the_mirror_tracks_on_its_own_thread(franck, visitor):
    """A video file as the camera, tracked in real time on the mirror's thread; the frames never wait."""
    from facemap.live.camera import Camera

    with Camera(str(visitor)) as cam:
        m = Mirror(cam, franck.rig).start()
        try:
            with KioskSession(franck, WallOutput(), mirror=m, looker=m, config=KioskConfig(seed=2)) as s:
                end = time.monotonic() + 60.0
                while m.weight < 1.0 and time.monotonic() < end:
                    s.tick()
                    time.sleep(1.0 / 30)
                assert m.tracked > 0 and m.errors == 0
                assert m.weight == 1.0, "the mirror never took over"
                assert m.target() is not None
        finally:
            m.close()
    assert not m._thread.is_alive()


def test_config_validation():
    for bad in (dict(ramp_s=0.0), dict(ramp_s=float("nan")), dict(lost_after_s=-1.0), dict(ramp_s=True)):
        with pytest.raises(ValueError, match="MirrorConfig"):
            MirrorConfig(**bad)


def test_cli_kiosk_mirror_headless_records(franck, visitor, tmp_path, monkeypatch, capsys):
    """``facemap kiosk PHOTO --mirror --camera VIDEO --headless --record``: mirrors, says stdin's line, ends."""
    import io
    import threading

    from facemap._paths import corpus_dir
    from facemap.cli.main import main
    from facemap.store.fitfile import save_fit

    fit_path = tmp_path / "fit.json"
    save_fit(franck.fit, fit_path)
    monkeypatch.setattr("sys.stdin", io.StringIO("Hello.\n"))
    out = tmp_path / "k.mp4"
    rc = main(["kiosk", str(corpus_dir() / "franck_02159.jpg"), "--fit", str(fit_path), "--mirror", "--camera",
               str(visitor), "--headless", "--no-http", "--no-sound", "--exit-on-eof", "--record", str(out),
               "--record-fps", "10", "--size", "180x144"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert out.is_file() and "wrote" in err
    assert not [t for t in threading.enumerate() if t.name == "kiosk-mirror"], "the mirror's thread outlived the kiosk"
