"""The shape detail: landmark offsets beyond the controls (``facemap.rig.detail``), retargeted, stored, posed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, N_CONTROLS
from facemap.rig.detail import DETAIL_MAX, DETAIL_POINTS

I = {n: i for i, n in enumerate(CONTROL_NAMES)}
K = len(DETAIL_POINTS)
MOUTH = [DETAIL_POINTS.index(i) for i in range(48, 68)]


@pytest.fixture(scope="module")
def rig(astronaut):
    from facemap.rig import Rig
    from facemap.wireframe import retile_surround

    bgr, wf = astronaut
    return Rig(retile_surround(wf, bgr.shape[1], bgr.shape[0]))


def _controls(f: int = 1, **kw) -> np.ndarray:
    c = np.zeros((f, N_CONTROLS), np.float32)
    for k, v in kw.items():
        c[:, I[k]] = v
    return c


def test_zero_detail_poses_bit_for_bit(rig):
    c = np.vstack([_controls(), _controls(jaw_open=0.6, smile=0.4, head_roll=8.0, head_yaw=10.0)])
    np.testing.assert_array_equal(rig.pose_many(c, detail=np.zeros((2, K, 2), np.float32)), rig.pose_many(c))


def test_detail_moves_its_landmarks_by_the_offsets(rig):
    # at rest, each of the detail's landmarks lands exactly its offset (face units) from the pose
    rng = np.random.default_rng(7)
    d = rng.normal(0.0, 0.01, (1, K, 2)).astype(np.float32)
    c = _controls(jaw_open=0.3)
    ib = np.asarray(rig.wireframe.ibug68)[list(DETAIL_POINTS)]
    got = rig.frame.to_face(rig.pose_many(c, detail=d)[0, ib]) - rig.frame.to_face(rig.pose_many(c)[0, ib])
    np.testing.assert_allclose(got, d[0], atol=1e-4)
    # the eyes' lids stay (the blinks own them)
    lids = np.asarray(rig.wireframe.ibug68)[[37, 38, 40, 41, 43, 44, 46, 47]]
    np.testing.assert_allclose(rig.pose_many(c, detail=d)[0, lids], rig.pose_many(c)[0, lids], atol=1e-4)


def test_detail_turns_with_the_head(rig):
    # the offsets are in the face's own frame: a rolled head carries them rolled
    d = np.zeros((1, K, 2), np.float32)
    d[0, MOUTH] = (0.05, 0.0)  # the whole mouth sideways (one point alone would fold its lip)
    c = _controls(head_roll=20.0)
    n = np.asarray(rig.wireframe.ibug68)[57]
    moved = rig.pose_many(c, detail=d)[0, n] - rig.pose_many(c)[0, n]
    ang = np.degrees(np.arctan2(moved @ rig.frame.v, moved @ rig.frame.u))
    assert ang == pytest.approx(20.0 * rig.head_limit, abs=1.5)
    assert np.hypot(*moved) == pytest.approx(0.05 * rig.frame.scale, rel=0.05)


def test_a_folding_detail_is_held_back(rig):
    # the upper lip's middle pushed far below the lower lip's: the whole offset would fold the lips
    d = np.zeros((1, K, 2), np.float32)
    for i in (50, 51, 52, 61, 62, 63):
        d[0, DETAIL_POINTS.index(i)] = (0.0, DETAIL_MAX)
    for i in (56, 57, 58, 65, 66, 67):
        d[0, DETAIL_POINTS.index(i)] = (0.0, -DETAIL_MAX)
    c = _controls()
    posed = rig.pose_many(c, detail=d)
    assert rig._frame_ratios(posed)[0] >= rig.config.min_area_ratio
    # and it did move, by less than asked
    n = np.asarray(rig.wireframe.ibug68)[51]
    moved = (posed[0, n] - rig.pose_many(c)[0, n]) @ rig.frame.v / rig.frame.scale
    assert 0.0 < moved < DETAIL_MAX - 1e-3
    # the unguarded pose really folds (the guard is not idle)
    unguarded = rig._pose_face(c) + rig._detail_offsets(d).astype(np.float32)
    assert rig._frame_ratios(unguarded)[0] < rig.config.min_area_ratio


def test_detail_rejects_bad_shapes(rig):
    with pytest.raises(ValueError, match="detail must have shape"):
        rig.pose_many(_controls(), detail=np.zeros((1, K - 1, 2)))
    with pytest.raises(ValueError, match="NaN"):
        rig.pose_many(_controls(), detail=np.full((1, K, 2), np.nan))


def test_retargeted_detail_recovers_what_no_control_makes(rig):
    # the driver is the rig itself posed at known controls, with its mouth shifted sideways and its
    # jaw line's left half raised (no control does either: they are symmetric); controls and detail
    # together put the landmarks back where the driver's were
    from facemap.track.retarget import RetargetConfig, Retargeter

    ib = np.asarray(rig.wireframe.ibug68)
    fr = rig.frame
    rest = rig.pose_many(_controls())[0][ib].astype(np.float64)
    truth = _controls(jaw_open=0.4, smile=0.3)
    extra = np.zeros((68, 2))
    extra[48:68, 0] = 0.03  # the mouth, sideways
    extra[0:6, 1] = -0.02  # the jaw line's image-left side, up
    driver = rig.pose_many(truth)[0][ib] + fr.to_image(extra)
    for detail in (True, False):
        rt = Retargeter(rig, rest, RetargetConfig(filter=None, gaze=False, head=False, detail=detail))
        c, target = rt.solve_with_target(driver)
        d = rt.detail(target, c)
        posed = rig.pose_many(c[None].astype(np.float32), detail=d[None])[0][ib]
        err = np.linalg.norm(fr.to_face(posed) - fr.to_face(driver), axis=1)
        if detail:
            assert err[list(range(48, 68)) + list(range(0, 6))].max() < 2e-3
            assert abs(c[I["jaw_open"]] - 0.4) < 0.05
        else:
            assert not np.any(d)
            assert err[48:68].mean() > 0.015  # the controls alone cannot shift the mouth


def test_track_file_round_trips_the_detail(tmp_path):
    from facemap.track.trackfile import ControlFrames, read_track, write_track

    rng = np.random.default_rng(2)
    d = rng.uniform(-DETAIL_MAX, DETAIL_MAX, (5, K, 2)).astype(np.float32)
    t = ControlFrames(fps=24.0, values=_controls(5, jaw_open=0.5), detail=d)
    back = read_track(write_track(tmp_path / "t.json", t))
    np.testing.assert_allclose(back.detail, d, atol=5e-5)
    np.testing.assert_allclose(back.values, t.values, atol=5e-5)
    text = json.loads((tmp_path / "t.json").read_text())
    assert text["version"] == 2 and text["detail_points"] == list(DETAIL_POINTS)
    # a track without detail stays without
    plain = read_track(write_track(tmp_path / "p.json", ControlFrames(fps=24.0, values=_controls(2))))
    assert plain.detail is None


def _track(**extra) -> str:
    body = {"format": "facemap-controls", "version": 2, "fps": 24, "controls": ["jaw_open"], "frames": [[0.1], [0.2]],
            "detail_points": list(DETAIL_POINTS), "detail": [[0.0] * (2 * K)] * 2}
    body.update(extra)
    return json.dumps({k: v for k, v in body.items() if v is not None})


@pytest.mark.parametrize("extra, match", [
    ({"detail": [[0.0] * (2 * K)]}, "list of 2 rows"),
    ({"detail": [[0.0] * (2 * K - 1)] * 2}, "detail row 0 must be a list"),
    ({"detail": [[0.5] + [0.0] * (2 * K - 1)] * 2}, "within"),
    ({"detail_points": [0, 1, 2]}, "detail_points"),
    ({"detail_points": None}, "detail_points"),
    ({"version": 1}, "version 1 control track has no"),
])
def test_track_file_rejects_bad_detail(extra, match):
    from facemap.track.trackfile import TrackFileError, parse_track

    with pytest.raises(TrackFileError, match=match):
        parse_track(_track(**extra))


def test_control_frames_check_the_detail():
    from facemap.track.trackfile import ControlFrames

    with pytest.raises(ValueError, match="detail must have shape"):
        ControlFrames(fps=24.0, values=_controls(3), detail=np.zeros((2, K, 2)))
    with pytest.raises(ValueError, match="within"):
        ControlFrames(fps=24.0, values=_controls(1), detail=np.ones((1, K, 2)))
