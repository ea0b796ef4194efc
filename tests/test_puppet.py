"""``facemap puppet``: tracking, retargeting, the One Euro filter, control tracks, the command.

The known-answer test renders a face talking from a seeded control track
with the real renderer and encoder, tracks that video with the real models,
retargets onto the same face and compares with the track it was made from.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, CONTROLS, N_CONTROLS
from facemap.track import OneEuroConfig, OneEuroFilter, one_euro
from facemap.track.trackfile import (
    ControlFrames,
    TrackFileError,
    format_track,
    parse_track,
    read_track,
    write_track,
)

ROOT = Path(__file__).resolve().parents[1]
I = {n: i for i, n in enumerate(CONTROL_NAMES)}
FPS = 24.0
BLINKS = (25, 60)  # frames of the true blinks' peaks


def _corpus_file(name: str) -> Path:
    """A file of the face corpus (``facemap._paths.corpus_dir``); skips as missing test data if absent."""
    from _corpus import skip_data_missing

    from facemap._paths import corpus_dir

    p = corpus_dir() / name
    if not p.is_file():
        skip_data_missing(f"{p} absent; run scripts/fetch_faces.py (scripts/setup.sh does)")
    return p


def _cli(*args, timeout=600):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "facemap", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout, check=False)


def _true_track(n: int = 96) -> np.ndarray:
    """A seeded talking track (F, C): jaw_open varying, blinks at BLINKS, a smile from frame 35 to 55."""
    rng = np.random.default_rng(0)
    c = np.zeros((n, N_CONTROLS), np.float32)
    t = np.arange(n)
    jaw = np.clip(0.45 + 0.4 * np.sin(2 * np.pi * t / 20 + rng.uniform(0, 6)) * np.sin(2 * np.pi * t / 53), 0, 1)
    jaw[:6] = 0.0  # the first frame is the neutral
    c[:, I["jaw_open"]] = jaw
    for b in BLINKS:
        for k, v in zip(range(b - 1, b + 2), (0.6, 1.0, 0.6)):
            c[k, I["blink_l"]] = c[k, I["blink_r"]] = v
    c[35:55, I["smile"]] = np.sin(np.linspace(0, np.pi, 20)) * 0.8
    return c


@pytest.fixture(scope="module")
def franck_face():
    from facemap.face import load_photo_and_fit

    return load_photo_and_fit(_corpus_file("franck_02159.jpg"), quiet=True)


# ------------------------------------------------------------------ known answer

def test_recovers_a_rendered_performance(gl, tmp_path, franck_face):
    from facemap.rig.cache import cached_rig
    from facemap.track import track_video
    from facemap.track.puppet import drive, face_calibration
    from facemap.video import VideoSettings, render_video

    photo, fit = franck_face
    truth = _true_track()
    frames = ControlFrames(fps=FPS, values=truth)
    video = tmp_path / "talk.mp4"
    render_video(video, photo, fit, frames.control_track(), duration_ms=frames.duration_ms,
                 settings=VideoSettings(fps=FPS), context=gl)
    rig = cached_rig(fit.wireframe)
    driver = track_video(video)
    assert len(driver) == len(truth) and driver.found.all()
    got = drive(rig, driver, calibration=face_calibration(photo, fit, rig, context=gl)).values
    jaw_rms = float(np.sqrt(np.mean((got[:, I["jaw_open"]] - truth[:, I["jaw_open"]]) ** 2)))
    assert jaw_rms <= 0.08, f"jaw_open RMS error {jaw_rms:.3f}"
    for side in ("blink_l", "blink_r"):
        b = got[:, I[side]]
        for f in BLINKS:
            assert b[f - 1:f + 2].max() > 0.5, f"{side}: the blink at frame {f} not found ({b[f - 1:f + 2]})"
        away = np.ones(len(b), bool)
        for f in BLINKS:
            away[f - 3:f + 4] = False
        assert b[away].max() < 0.5, f"{side}: a false blink at frame {int(np.flatnonzero(away)[np.argmax(b[away])])}"
    # nothing else moved in the truth: the head stays still, the eyes ahead
    assert np.abs(got[:, I["head_roll"]]).max() < 3.0
    assert np.abs(got[:, [I["head_dx"], I["head_dy"]]]).max() < 0.1


# ------------------------------------------------------------------ One Euro filter

def test_one_euro_constant_input_unchanged():
    x = np.tile([0.3, -0.7, 12.0], (50, 1))
    np.testing.assert_allclose(one_euro(x, 30.0), x, atol=1e-12)


def test_one_euro_step_settles():
    x = np.zeros((60, 1))
    x[10:] = 1.0
    y = one_euro(x, 30.0)[:, 0]
    assert np.all(np.diff(y) >= -1e-12)  # no overshoot, no ringing
    assert y[9] == 0.0 and abs(y[-1] - 1.0) < 1e-3 and y.max() <= 1.0 + 1e-12


def test_one_euro_fast_motion_lags_at_most_one_frame():
    # the jaw opening fully in 4 frames and closing again: the filtered curve is never
    # behind the input by more than one frame
    x = np.concatenate([np.zeros(5), np.linspace(0, 1, 5), np.ones(4), np.linspace(1, 0, 5), np.zeros(6)])
    y = one_euro(x[:, None], 24.0)[:, 0]
    for i in range(1, len(x)):
        lo, hi = sorted((x[i - 1], x[i]))
        assert lo - 0.02 <= y[i] <= hi + 0.02, f"frame {i}: {y[i]:.3f} is more than a frame behind {x[i - 1]:.3f}->{x[i]:.3f}"


def test_one_euro_smooths_jitter_at_rest():
    rng = np.random.default_rng(1)
    x = 0.5 + 0.01 * rng.standard_normal((300, 1))
    y = one_euro(x, 30.0)
    assert y[50:].std() < 0.5 * x[50:].std()


def test_one_euro_scale_makes_units_irrelevant():
    rng = np.random.default_rng(2)
    x = rng.uniform(0, 1, (40, 1))
    a = one_euro(x, 25.0)
    b = one_euro(x * 60.0, 25.0, scale=60.0) / 60.0
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_one_euro_config_rejects_bad_values():
    with pytest.raises(ValueError, match="min_cutoff"):
        OneEuroConfig(min_cutoff=0)
    with pytest.raises(ValueError, match="beta"):
        OneEuroConfig(beta=-1)
    with pytest.raises(ValueError, match="rate"):
        OneEuroFilter(0.0)


# ------------------------------------------------------------------ track files

def test_track_file_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    lo = np.array([CONTROLS[n][1] for n in CONTROL_NAMES])
    hi = np.array([CONTROLS[n][2] for n in CONTROL_NAMES])
    v = (lo + (hi - lo) * rng.uniform(0, 1, (17, N_CONTROLS))).astype(np.float32)
    t = ControlFrames(fps=25.0, values=v)
    p = write_track(tmp_path / "t.json", t)
    back = read_track(p)
    assert back.fps == 25.0 and back.values.shape == v.shape
    np.testing.assert_allclose(back.values, v, atol=5e-5)
    d = json.loads(p.read_text())
    assert d["format"] == "facemap-controls" and d["controls"] == list(CONTROL_NAMES)


def test_track_file_subset_of_controls_rests_the_others():
    t = parse_track(json.dumps({"format": "facemap-controls", "version": 1, "fps": 30,
                                "controls": ["jaw_open", "head_roll"], "frames": [[0.5, -10], [1, 30]]}))
    assert t.values.shape == (2, N_CONTROLS)
    assert t.values[1, I["jaw_open"]] == 1.0 and t.values[0, I["head_roll"]] == -10.0
    assert np.count_nonzero(t.values) == 4
    ct = t.control_track()
    np.testing.assert_array_equal(ct.times, [0, 33])


@pytest.mark.parametrize("text, match", [
    ("not json", "not a JSON control track"),
    ('{"format": "other"}', "not a control track"),
    ('{"format": "facemap-controls", "version": 3}', "version 3"),
    ('{"format": "facemap-controls", "version": 1, "fps": 0, "controls": ["jaw_open"], "frames": [[0]]}', "fps"),
    ('{"format": "facemap-controls", "version": 1, "fps": 24, "controls": ["jaw"], "frames": [[0]]}',
     "unknown control 'jaw'"),
    ('{"format": "facemap-controls", "version": 1, "fps": 24, "controls": ["jaw_open"], "frames": [[0, 1]]}',
     "frame 0 must be a list of 1 numbers"),
    ('{"format": "facemap-controls", "version": 1, "fps": 24, "controls": ["jaw_open"], "frames": [[1.5]]}',
     "outside its range"),
    ('{"format": "facemap-controls", "version": 1, "fps": 24, "controls": ["jaw_open"], "frames": []}',
     "non-empty"),
])
def test_track_file_rejects_bad_tracks(text, match):
    with pytest.raises(TrackFileError, match=match):
        parse_track(text, "t.json")


def test_format_track_is_parseable_json():
    t = ControlFrames(fps=24.0, values=np.zeros((3, N_CONTROLS), np.float32))
    assert parse_track(format_track(t)).values.shape == (3, N_CONTROLS)


# ------------------------------------------------------------------ the commands

@pytest.fixture(scope="module")
def driver_video(tmp_path_factory, franck_face):
    """A 30-frame, 25 fps talking driver with a 440 Hz tone as its sound (rendered, so it is ours)."""
    from facemap.video import VideoSettings, render_video

    photo, fit = franck_face
    d = tmp_path_factory.mktemp("driver")
    c = _true_track()[:30]
    frames = ControlFrames(fps=25.0, values=c)
    sr = 16000
    tone = (8000 * np.sin(2 * np.pi * 440 * np.arange(int(sr * 30 / 25)) / sr)).astype(np.int16)
    out = d / "driver.mp4"
    render_video(out, photo, fit, frames.control_track(), duration_ms=frames.duration_ms, audio=tone,
                 sample_rate=sr, settings=VideoSettings(fps=25.0))
    cv2.imwrite(str(d / "face.png"), photo)
    return out, d / "face.png"


def test_puppet_keeps_the_drivers_frames_fps_and_sound(tmp_path, driver_video):
    from facemap.video.export import probe

    drv, face = driver_video
    out, track = tmp_path / "out.mp4", tmp_path / "track.json"
    r = _cli("puppet", face, drv, "-o", out, "--controls-out", track)
    assert r.returncode == 0, r.stderr
    info, src = probe(out), probe(drv)
    assert info["video"]["frames"] == src["video"]["frames"] == 30
    assert info["video"]["fps"] == pytest.approx(25.0)
    assert info["audio"]["duration"] == pytest.approx(info["video"]["duration"], abs=1 / 25)
    t = read_track(track)
    assert len(t) == 30 and t.fps == 25.0
    assert t.values[:, I["jaw_open"]].max() > 0.3  # the driver talks
    # drawn as tracked (one pass), the track is the whole-video retarget's
    from facemap.face import load_photo_and_fit
    from facemap.rig.cache import cached_rig
    from facemap.track import track_video
    from facemap.track.puppet import drive, face_calibration

    photo, fit = load_photo_and_fit(face, quiet=True)
    rig = cached_rig(fit.wireframe)
    whole = drive(rig, track_video(drv), calibration=face_calibration(photo, fit, rig))
    np.testing.assert_allclose(t.values, whole.values, atol=2e-4)
    # with the shape detail the controls leave (stored with 4 decimals)
    assert t.detail is not None and np.abs(t.detail).max() > 1e-3
    np.testing.assert_allclose(t.detail, whole.detail, atol=3e-4)

    # the same performance on another face, frame for frame
    from skimage import data

    other = tmp_path / "astronaut.png"
    cv2.imwrite(str(other), cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
    out2 = tmp_path / "other.mp4"
    r = _cli("animate", other, "--controls", track, "-o", out2)
    assert r.returncode == 0, r.stderr
    i2 = _video_info(out2)  # silent: facemap.export.probe fails on a file without sound (ffmpeg 7's -map 0:a:0?)
    assert i2["frames"] == 30 and i2["fps"] == pytest.approx(25.0)


def test_puppet_with_a_later_neutral_frame(tmp_path, driver_video):
    drv, face = driver_video
    out, track = tmp_path / "out.mp4", tmp_path / "t.json"
    r = _cli("puppet", face, drv, "-o", out, "--neutral-frame", "3", "--no-calibrate", "--frames", "20",
             "--controls-out", track)
    assert r.returncode == 0, r.stderr
    assert _video_info(out)["frames"] == 20
    t = read_track(track)
    span = np.array([CONTROLS[n][2] - CONTROLS[n][1] for n in CONTROL_NAMES])
    # frame 3 is the neutral: at rest but for what the filter carries from frames 0-2
    assert len(t) == 20 and (np.abs(t.values[3]) / span).max() < 0.05
    _one_line_error(_cli("puppet", face, drv, "-o", out, "--neutral-frame", "30"), "past the driver's last frame")


def _video_info(path) -> dict:
    import imageio_ffmpeg

    n, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    reader.close()
    return {"frames": int(n), "fps": float(meta["fps"])}


def _one_line_error(r, *needles):
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("facemap: error:"), r.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_puppet_bad_drivers_are_one_line_errors_and_write_nothing(tmp_path, driver_video):
    from facemap.video.export import write_mp4

    _, face = driver_video
    out, track = tmp_path / "out.mp4", tmp_path / "t.json"
    _one_line_error(_cli("puppet", face, tmp_path / "missing.mp4", "-o", out), "no such driver video")
    bad = tmp_path / "corrupt.mp4"
    bad.write_bytes(np.random.default_rng(4).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    _one_line_error(_cli("puppet", face, bad, "-o", out, "--controls-out", track), "corrupt")
    blank = tmp_path / "blank.mp4"
    write_mp4(blank, (np.full((96, 128, 3), 128, np.uint8) for _ in range(5)), fps=25, size=(128, 96), n_frames=5)
    _one_line_error(_cli("puppet", face, blank, "-o", out, "--controls-out", track), "no face in the first frame")
    assert not out.exists() and not track.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blank.mp4", "corrupt.mp4"]


def test_animate_bad_track_is_a_one_line_error(tmp_path, driver_video):
    _, face = driver_video
    out = tmp_path / "o.mp4"
    bad = tmp_path / "t.json"
    bad.write_text('{"format": "facemap-controls", "version": 1, "fps": 24, "controls": ["jaw_open"], '
                   '"frames": [[0.2], "x"]}')
    _one_line_error(_cli("animate", face, "--controls", bad, "-o", out), "frame 1")
    _one_line_error(_cli("animate", face, "--controls", tmp_path / "none.json", "-o", out), "no such control track")
    assert not out.exists()


def test_live_puppet_matches_the_offline_track(driver_video, franck_face):
    # frame by frame (the camera's way) gives the same controls as the whole-video retarget
    from facemap.rig.cache import cached_rig
    from facemap.track import track_video
    from facemap.track.live import LivePuppet
    from facemap.track.puppet import drive
    from facemap.track.tracker import read_video_frames

    drv, _ = driver_video
    _, fit = franck_face
    rig = cached_rig(fit.wireframe)
    offline = drive(rig, track_video(drv))
    live = LivePuppet(rig, 25.0)
    online, detail = [], []
    for f in read_video_frames(drv):
        online.append(live.step(f))
        detail.append(live.detail)
    np.testing.assert_allclose(np.stack(online), offline.values, atol=1e-4)
    np.testing.assert_allclose(np.stack(detail), offline.detail, atol=1e-4)


def test_puppet_camera_window_under_xvfb(xvfb_display, driver_video):
    drv, face = driver_video
    r = _cli("puppet", face, "--camera", drv, "--no-calibrate", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "30 camera frames" in r.stderr
    _one_line_error(_cli("puppet", face, "--camera", drv.with_name("nope.mp4")), "no such video file")


# ------------------------------------------------------------------ the solve alone

def test_retarget_recovers_the_rigs_own_poses(franck_face):
    # the driver is the rig itself (no tracker): its iBUG nodes posed at known controls
    from facemap.rig.cache import cached_rig
    from facemap.track.retarget import RetargetConfig, Retargeter

    _, fit = franck_face
    rig = cached_rig(fit.wireframe)
    ib = fit.wireframe.ibug68
    rest = rig.pose_many(np.zeros((1, N_CONTROLS), np.float32))[0][ib]
    rt = Retargeter(rig, rest, RetargetConfig(filter=None, gaze=False))
    rng = np.random.default_rng(5)
    for _ in range(6):
        c = np.zeros(N_CONTROLS, np.float32)
        c[I["jaw_open"]] = rng.uniform(0, 0.9)
        c[I["smile"]] = rng.uniform(0, 0.8)
        c[I["brow_raise"]] = rng.uniform(0, 0.8)
        c[I["head_dx"]] = rng.uniform(-0.1, 0.1)
        c[I["head_roll"]] = rng.uniform(-8, 8)
        got = rt.solve(rig.pose_many(c[None])[0][ib])
        for n, tol in (("jaw_open", 0.03), ("smile", 0.06), ("brow_raise", 0.06), ("head_dx", 0.02),
                       ("head_roll", 0.5)):
            assert abs(got[I[n]] - c[I[n]]) <= tol, (n, float(got[I[n]]), float(c[I[n]]))


def test_retarget_neutral_is_rest(franck_face):
    from facemap.rig.cache import cached_rig
    from facemap.track.retarget import RetargetConfig, Retargeter

    _, fit = franck_face
    rig = cached_rig(fit.wireframe)
    lm = fit.wireframe.nodes[fit.wireframe.ibug68] * 0.5 + 17.0  # a smaller driver elsewhere in its frame
    rt = Retargeter(rig, lm, RetargetConfig(filter=None))
    np.testing.assert_allclose(rt.solve(lm, np.zeros((2, 2)), np.array([0.3, 0.3]), np.array([0.3, 0.3])), 0.0,
                               atol=1e-6)


def test_retarget_config_and_neutral_errors(franck_face):
    from facemap.rig.cache import cached_rig
    from facemap.track import DriverError, DriverTrack, RetargetConfig, retarget

    with pytest.raises(ValueError, match="neutral_frame"):
        RetargetConfig(neutral_frame=-1)
    with pytest.raises(ValueError, match="step"):
        RetargetConfig(step=0.5)
    _, fit = franck_face
    rig = cached_rig(fit.wireframe)
    lm = np.repeat(fit.wireframe.nodes[fit.wireframe.ibug68][None], 3, axis=0)
    d = DriverTrack(fps=25.0, ibug68=lm, ear=np.full((3, 2), 0.3), gaze=np.zeros((3, 2, 2)),
                    found=np.array([True, False, True]), size=(360, 288))
    with pytest.raises(DriverError, match="past the driver's last frame"):
        retarget(rig, d, RetargetConfig(neutral_frame=3))
    with pytest.raises(DriverError, match="shows no face"):
        retarget(rig, d, RetargetConfig(neutral_frame=1))
    assert retarget(rig, d).shape == (3, N_CONTROLS)


def test_blink_from_ear_ends_and_dead_zone():
    from facemap.track.retarget import blink_from_ear

    ratio = np.array([0.6, 0.6])
    open_ = np.array([0.3, 0.3])
    np.testing.assert_allclose(blink_from_ear(open_, open_, ratio), 0.0)
    np.testing.assert_allclose(blink_from_ear(open_ * 0.6, open_, ratio), 1.0)
    np.testing.assert_allclose(blink_from_ear(open_ * 0.95, open_, ratio), 0.0)  # 0.125 of the way: dead zone
    np.testing.assert_allclose(blink_from_ear(open_ * 0.2, open_, ratio), 1.0)  # clipped
    np.testing.assert_allclose(blink_from_ear(open_ * 0.76, open_, ratio), 0.25)  # half way, squared


# ------------------------------------------------------------------ look-down vs blink

def _look_down_track() -> tuple[np.ndarray, slice, slice]:
    """(F, C): rest, a look-down (gaze_y 1 with the upper lids half down, as they follow the iris), rest,
    a blink, rest; and the frames of the look-down's hold and of the blink."""
    c = np.zeros((60, N_CONTROLS), np.float32)
    ramp = np.array([0.33, 0.67])
    down = np.concatenate([ramp, np.ones(16), ramp[::-1]])  # frames 8-27
    c[8:28, I["gaze_y"]] = down
    c[8:28, I["blink_l"]] = c[8:28, I["blink_r"]] = 0.5 * down
    for k, v in zip(range(41, 44), (0.6, 1.0, 0.6)):
        c[k, I["blink_l"]] = c[k, I["blink_r"]] = v
    return c, slice(12, 24), slice(41, 44)


def test_a_look_down_is_not_a_blink(gl, tmp_path, franck_face):
    from facemap.rig.cache import cached_rig
    from facemap.track import track_video
    from facemap.track.puppet import drive, face_calibration
    from facemap.video import VideoSettings, render_video

    photo, fit = franck_face
    truth, held, blink = _look_down_track()
    frames = ControlFrames(fps=FPS, values=truth)
    video = tmp_path / "look.mp4"
    render_video(video, photo, fit, frames.control_track(), duration_ms=frames.duration_ms,
                 settings=VideoSettings(fps=FPS), context=gl)
    rig = cached_rig(fit.wireframe)
    driver = track_video(video)
    assert driver.found.all() and driver.iris is not None
    cal = face_calibration(photo, fit, rig, context=gl)
    got = drive(rig, driver, calibration=cal).values
    lids = got[:, [I["blink_l"], I["blink_r"]]]
    assert lids[held].max() < 0.5, f"the look-down taken for a blink: {lids[held].max(1).round(2)}"
    assert lids[blink].max() > 0.5, f"the blink not found: {lids[blink].round(2)}"
    away = np.ones(len(got), bool)
    away[blink.start - 2:blink.stop + 2] = False
    assert lids[away].max() < 0.5, f"a false blink at frame {int(np.flatnonzero(away)[np.argmax(lids[away].max(1))])}"
    gy = got[:, I["gaze_y"]]
    assert gy[held].mean() > 0.3, f"the look-down's gaze not recovered (down is +): {gy[held].round(2)}"
    rest = np.r_[0:6, 32:38, 50:60]
    assert np.abs(gy[rest]).max() < 0.25, f"gaze at rest: {gy[rest].round(2)}"


def test_the_calibration_is_stored_and_loaded(gl, tmp_path, franck_face, monkeypatch):
    import facemap.track.calcache as cc
    from facemap.rig.cache import cached_rig

    photo, fit = franck_face
    rig = cached_rig(fit.wireframe)
    first = cc.cached_calibration(photo, fit, rig, context=gl, directory=tmp_path)
    stored = list(tmp_path.glob("*.npz"))
    assert len(stored) == 1 and stored[0].stem == cc.calibration_key(photo, fit.wireframe)
    measured = []
    monkeypatch.setattr(cc, "face_calibration", lambda *a, **k: measured.append(1) or first)
    again = cc.cached_calibration(photo, fit, rig, context=gl, directory=tmp_path)
    assert not measured, "measured again although stored"
    for name in ("bias", "closed_ear", "ear_slope", "gaze_scale"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name))
    other = photo.copy()
    other[0, 0] ^= 1  # another photo (one pixel): another key, measured afresh
    assert cc.calibration_key(other, fit.wireframe) != stored[0].stem
    cc.cached_calibration(other, fit, rig, context=gl, directory=tmp_path)
    assert measured == [1] and len(list(tmp_path.glob("*.npz"))) == 2


def test_track_ahead_pipelined_gives_what_one_tracker_gives():
    """TrackAhead's two stages (mesh of frame i + 1 beside the iris of frame i) change nothing tracked."""
    from _corpus import corpus_video, require_models

    from facemap.track import Tracker
    from facemap.track.puppet import TrackAhead
    from facemap.track.tracker import read_video_frames

    require_models()
    video = corpus_video()
    tr = Tracker()
    want = [tr.step(f) for f in read_video_frames(video, max_frames=20)]
    ahead = TrackAhead(video, 20)
    try:
        assert len(ahead._threads) == 2
        got = [ahead.get(i) for i in range(20)]
    finally:
        ahead.close()
    assert all(t is not None for t in want)
    for a, b in zip(want, got):
        np.testing.assert_array_equal(a.ibug68, b.ibug68)
        np.testing.assert_array_equal(a.gaze, b.gaze)
        np.testing.assert_array_equal(a.iris, b.iris)
    assert np.ptp(np.stack([t.gaze for t in got]), axis=0).max() > 0  # the gaze was measured, not left at 0
