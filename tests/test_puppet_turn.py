"""The puppet's head turn and nod (issue 19): recovered from a rendered performance, and, on the corpus's real
video, a look-down told from a blink."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, N_CONTROLS
from facemap.track.eyes import BLINK_MAX_MS, LookDownHold, look_down_frames
from facemap.track.headpose import rotation_3d, similarity, turn_angles
from facemap.track.trackfile import ControlFrames

I = {n: i for i, n in enumerate(CONTROL_NAMES)}
FPS = 24.0


def _corpus_file(name: str):
    from _corpus import skip_data_missing

    from facemap._paths import corpus_dir

    p = corpus_dir() / name
    if not p.is_file():
        skip_data_missing(f"{p} absent; run scripts/fetch_faces.py (scripts/setup.sh does)")
    return p


@pytest.fixture(scope="module")
def franck_face():
    from facemap.face import load_photo_and_fit

    return load_photo_and_fit(_corpus_file("franck_02159.jpg"), quiet=True)


def _rot(yaw: float, pitch: float) -> np.ndarray:
    """A head rotation (image axes: x right, y down, z away) turning the face by yaw (to +x) then pitch (to +y)."""
    a, b = np.deg2rad(yaw), np.deg2rad(pitch)
    ry = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    return rx @ ry


def test_turn_angles_of_known_rotations():
    rng = np.random.default_rng(3)
    pts = rng.normal(0, 50, (29, 3))
    for yaw, pitch in ((0, 0), (20, 0), (-25, 0), (0, 15), (0, -12), (18, -9)):
        got = turn_angles(rotation_3d(pts, pts @ _rot(yaw, pitch).T * 1.3 + [5, -7, 11]))
        # the forward direction's turn: exact for one axis, within a degree for the two together
        assert got == pytest.approx((yaw, pitch), abs=1.0 if yaw and pitch else 1e-6)
    s, R, t = similarity(pts[:, :2], pts[:, :2] * 2 + 3)  # the 2D similarity is the same solve
    assert s == pytest.approx(2) and np.allclose(R, np.eye(2)) and np.allclose(t, 3)


def _turn_track(n: int = 84) -> np.ndarray:
    """A performance (F, C): yaw out to +24 and -24 degrees (frames 8-44), then a nod to +18 and -15 (46-80)."""
    c = np.zeros((n, N_CONTROLS), np.float32)
    t = np.arange(n)
    c[8:45, I["head_yaw"]] = 24.0 * np.sin(2 * np.pi * (t[8:45] - 8) / 36)
    nod = np.sin(2 * np.pi * (t[46:81] - 46) / 34)
    c[46:81, I["head_pitch"]] = np.where(nod > 0, 18.0, 15.0) * nod
    c[:, I["jaw_open"]] = 0.15 * (np.sin(2 * np.pi * t / 17) > 0.6)  # a little speech on top
    return c


def test_recovers_a_rendered_turn_and_nod(gl, tmp_path, franck_face):
    from facemap.rig.cache import cached_rig
    from facemap.track import track_video
    from facemap.track.puppet import drive
    from facemap.video import VideoSettings, render_video

    photo, fit = franck_face
    truth = _turn_track()
    frames = ControlFrames(fps=FPS, values=truth)
    video = tmp_path / "turn.mp4"
    rig = cached_rig(fit.wireframe)
    render_video(video, photo, fit, frames.control_track(), duration_ms=frames.duration_ms,
                 settings=VideoSettings(fps=FPS), context=gl, rig=rig)
    driver = track_video(video)
    assert driver.found.all() and driver.mesh3d is not None
    got = drive(rig, driver).values
    # Face Mesh sees the rig's 2.5D turn of a photo as about a third of the turn it is (the photo's outline
    # and ears stay put; measured 0.3 for the yaw here); bench/reenact.py finds the real driver's
    # degrees shown 1:1 closest to the real frames (SSIM 0.786 against 0.782 at twice and 0.753 at three
    # times).  So the known answer is the shape: got = k truth with k in [0.15, 1.2], correlated at 0.85
    # or more, within 0.35 of the k-scaled peak, and the axes not mixed up
    yaw, pitch = slice(8, 45), slice(46, 81)
    for name, seg, other in (("head_yaw", yaw, "head_pitch"), ("head_pitch", pitch, "head_yaw")):
        # over the axis's own segment (the other's crosstalk is checked below)
        x, y = truth[seg, I[name]].astype(np.float64), got[seg, I[name]].astype(np.float64)
        k = float(x @ y / (x @ x))
        peak = float(np.abs(x).max())
        rms = float(np.sqrt(np.mean((y - k * x) ** 2)))
        r = float(np.corrcoef(x, y)[0, 1])
        print(name, f"k {k:.3f} rms {rms:.2f} r {r:.3f}")
        assert 0.15 <= k <= 1.2, f"{name}: recovered at {k:.2f} of the rendered turn"
        assert r >= 0.85, f"{name}: the recovered turn follows the rendered one at r = {r:.2f}"
        assert rms <= 0.35 * k * peak, f"{name}: {rms:.2f} degrees off the scaled truth (k {k:.2f})"
        # Face Mesh reads a large rendered turn as a little nod too (up to half the recovered turn on the
        # image-left side): an axis swapped or mixed up would read as much as the turn itself
        cross = np.abs(got[seg, I[other]]).max()
        assert cross <= 0.6 * k * peak, f"{name} shows as {other} ({cross:.1f})"
    # the turn is not taken for anything else: no blink, no false shift of more than the turn's own
    lids = got[:, [I["blink_l"], I["blink_r"]]]
    assert lids.max() < 0.5, f"a nod or a turn taken for a blink at frame {int(np.argmax(lids.max(1)))}"
    assert np.abs(got[:8, [I["head_yaw"], I["head_pitch"]]]).max() < 2.5  # the neutral frames stay frontal (jitter)


def test_look_down_frames_and_the_live_hold_agree():
    rng = np.random.default_rng(1)
    b = np.zeros((120, 2))
    b[10:15] = 1.0  # a 5-frame blink (208 ms at 24 fps)
    b[40:80] = rng.uniform(0.5, 1.0, (40, 2))  # a 40-frame narrowing: a look-down
    b[100:109] = 0.9  # 9 frames, 375 ms: still a blink
    down = look_down_frames(b, FPS)
    assert np.flatnonzero(down).tolist() == list(range(40, 80))
    hold = LookDownHold(FPS)
    live = np.array([hold(row) for row in b])
    # the live one can tell only once the narrowing has lasted longer than a blink: from its 10th frame
    late = int(np.floor(BLINK_MAX_MS * FPS / 1000))
    assert late == 9 and np.flatnonzero(live).tolist() == list(range(40 + late, 80))


@pytest.fixture(scope="module")
def franck_video_track():
    from facemap.track import track_frames
    from facemap.track.tracker import read_video_frames

    return track_frames(read_video_frames(_corpus_file("franck.mp4"), max_frames=280), FPS)


def test_real_video_look_down_is_not_a_blink_and_the_blink_is(franck_video_track, franck_face):
    # franck.mp4: frame 165 is a blink (164-169), frame 233 a look-down with a nod (220-268); the iris
    # is covered in both, and Face Mesh sees both eyes narrow alike (tests' measures, bench/reenact.py)
    from facemap.rig.cache import cached_rig
    from facemap.track.live import LivePuppet
    from facemap.track.puppet import drive

    _, fit = franck_face
    rig = cached_rig(fit.wireframe)
    d = franck_video_track
    got = drive(rig, d).values
    lids = got[:, [I["blink_l"], I["blink_r"]]]
    assert lids[165].min() > 0.8, f"the blink at 165 lost: {lids[163:170].round(2)}"
    assert lids[233].max() <= 0.55 and got[233, I["gaze_y"]] > 0.5, \
        f"233 is not a look-down: lids {lids[233].round(2)}, gaze_y {got[233, I['gaze_y']]:.2f}"
    assert lids[100:160].max() < 0.5  # open eyes (talking, a smile) stay open
    # the nod is measured: the look-down's head is lower than at the neutral
    assert got[225:245, I["head_pitch"]].mean() > 2.0
    # the live puppet (facemap puppet's) tells them apart too, once the look-down has lasted
    from facemap.track.tracker import TrackedFrame

    live = LivePuppet(rig, FPS, hold_lost=True)

    def tracked(i):  # the frames as the tracker saw them (what the live puppet reads of a TrackedFrame)
        return TrackedFrame(ibug68=d.ibug68[i], points=np.zeros((468, 2), np.float32), score=1.0, detected=i == 0,
                            roll=0.0, scale=1.0, centre=np.zeros(2), ear=d.ear[i], gaze=d.gaze[i], iris=d.iris[i],
                            mesh3d=d.mesh3d[i])

    on = np.stack([live.update(tracked(i)) for i in range(len(d))])
    assert on[165, [I["blink_l"], I["blink_r"]]].min() > 0.8
    assert on[233, [I["blink_l"], I["blink_r"]]].max() <= 0.55 and on[233, I["gaze_y"]] > 0.5
