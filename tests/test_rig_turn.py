"""Head turn and nod (issue 19): ``head_yaw`` and ``head_pitch`` as a 2.5D rotation on a generic head depth."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.rig import Rig
from facemap.rig.control import CONTROL_NAMES, CONTROLS, N_CONTROLS, controls
from facemap.rig.limits import _FOLD_FLOOR
from facemap.rig.turn import head_clamp, head_depth
from facemap.types import signed_areas
from facemap.web.bundle import _rig_data, check_rig_model
from facemap.wireframe import default_wireframe

I = {n: i for i, n in enumerate(CONTROL_NAMES)}
LO = np.array([v[1] for v in CONTROLS.values()], np.float32)
HI = np.array([v[2] for v in CONTROLS.values()], np.float32)


@pytest.fixture(scope="module", params=["template", "astronaut"])
def rig(request, astronaut) -> Rig:
    return Rig(default_wireframe() if request.param == "template" else astronaut[1])


def test_the_new_controls_come_last_so_saved_tracks_keep_their_columns():
    assert CONTROL_NAMES[-2:] == ("head_yaw", "head_pitch")
    assert CONTROL_NAMES.index("gaze_y") == N_CONTROLS - 3
    assert CONTROLS["head_yaw"] == (0.0, -30.0, 30.0) and CONTROLS["head_pitch"] == (0.0, -20.0, 20.0)


def test_a_zero_turn_poses_bit_for_bit_as_without_it(rig):
    c = np.random.default_rng(4).uniform(LO, HI, (40, N_CONTROLS)).astype(np.float32)
    c[::2, [I["head_yaw"], I["head_pitch"]]] = 0.0
    alone = rig.pose_many(c[::2])  # no row turns: the turn is not applied at all
    mixed = rig.pose_many(c)[::2]  # rows that do not turn, in a batch that does
    np.testing.assert_array_equal(mixed, alone)


def _face(rig: Rig, p: np.ndarray) -> np.ndarray:
    return rig.frame.to_face(p[..., rig.wireframe.ibug68, :])


def _turned(rig: Rig, f0: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    """The module docstring's turn of face-unit points (K, 2) with w = 1: pulled in (head_clamp), their
    depth there, (u, z) turned by yaw about the axis turn_depth behind, then (v, z) by pitch."""
    ca, cb = head_clamp(f0[:, 0], f0[:, 1])
    lever = head_depth(np.c_[ca, cb], rig._nose_tip, rig.config.nose_depth) + rig.config.turn_depth
    y, p = np.deg2rad(rig.turn_limit * yaw), np.deg2rad(rig.turn_limit * pitch)
    da = ca * (np.cos(y) - 1) + lever * np.sin(y)
    lever1 = lever * np.cos(y) - ca * np.sin(y)
    db = (cb - rig.config.head_roll_pivot) * (np.cos(p) - 1) + lever1 * np.sin(p)
    return f0 + np.c_[da, db]


def test_yaw_turns_the_nose_across_the_eyes_and_pitch_nods_it_down(rig):
    rest = _face(rig, rig.rest)
    for deg in (-20.0, 20.0):
        f = _face(rig, rig.pose(controls(head_yaw=deg)))
        mid, mid0 = 0.5 * (f[36] + f[45]), 0.5 * (rest[36] + rest[45])
        # the nose tip stands in front of the eyes: it moves across them, towards the image's right
        # for a positive yaw, and the eye line foreshortens
        across = (f[30, 0] - mid[0]) - (rest[30, 0] - mid0[0])
        assert np.sign(across) == np.sign(deg) and abs(across) > 0.03
        assert f[45, 0] - f[36, 0] < rest[45, 0] - rest[36, 0]
        np.testing.assert_allclose(f, _turned(rig, rest, deg, 0.0), atol=1e-4)  # the documented map
    for deg in (-15.0, 15.0):
        f = _face(rig, rig.pose(controls(head_pitch=deg)))
        drop = (f[30, 1] - 0.5 * (f[36, 1] + f[45, 1])) - (rest[30, 1] - 0.5 * (rest[36, 1] + rest[45, 1]))
        assert np.sign(drop) == np.sign(deg) and abs(drop) > 0.02  # a nod down brings the nose down the face
        h, h0 = f[8, 1] - 0.5 * (f[36, 1] + f[45, 1]), rest[8, 1] - 0.5 * (rest[36, 1] + rest[45, 1])
        assert h < h0  # the face's height (eyes to chin) foreshortens either way
        np.testing.assert_allclose(f, _turned(rig, rest, 0.0, deg), atol=1e-4)
    np.testing.assert_allclose(_face(rig, rig.pose(controls(head_yaw=12, head_pitch=-9))),
                               _turned(rig, rest, 12.0, -9.0), atol=1e-4)


def test_turned_lips_stay_pressed_eyes_shut_and_teeth_rigid(rig):
    wf = rig.wireframe
    up, lo = wf.group("upper_lip_inner")[1:-1], wf.group("lower_lip_inner")[1:-1]
    for yaw, pitch in ((-30, -20), (30, 20), (25, -10)):
        p = rig.pose(controls(lip_close=1, blink_l=1, blink_r=1, jaw_open=0.5, head_yaw=yaw, head_pitch=pitch))
        q = rig.pose(controls(lip_close=1, blink_l=1, blink_r=1, jaw_open=0.5))
        # the pressed lips' overlap and the closed lids' contact carry over: the turn is one smooth map of
        # the plane, so a pair of nodes a pose brought together stays together, their small offset only
        # sheared by the map's slope (up to a quarter at a full turn, under the nose); a turn by each node's rest depth
        # instead would part them by up to a pixel
        def same(d, d0):
            err = np.linalg.norm(d - d0, axis=1)
            assert np.all(err <= 0.3 * np.linalg.norm(d0, axis=1) + 0.02), err.max()

        same(p[lo] - p[up], q[lo] - q[up])
        assert np.all((p[lo] - p[up]) @ rig.frame.v < 0)  # still pressed past each other
        for side in ("l", "r"):
            lu, ll = rig._lid_close[side][:2]
            same(p[ll] - p[lu], q[ll] - q[lu])
        for name in ("upper_teeth", "lower_teeth"):  # an affine image of the rest row: the renderer fits one
            t = wf.group(name)
            a = np.c_[rig.rest[t], np.ones(len(t))].astype(np.float64)
            m, *_ = np.linalg.lstsq(a, p[t].astype(np.float64), rcond=None)
            assert np.abs(a @ m - p[t]).max() < 1e-2, name


def test_fold_free_at_every_corner_of_the_turn_with_the_head_and_the_regions(rig):
    assert 0.3 < rig.turn_limit <= 1.0  # the turn is limited, not switched off
    t = rig.wireframe.triangles[np.concatenate([rig.wireframe.layers["skin"], rig.wireframe.layers["surround"]])]
    a0 = signed_areas(rig.rest, t)
    for corners in np.array_split(rig._turn_corners(), 8):  # every corner the turn limit holds
        p = rig.pose_many(corners).astype(np.float64)
        r = np.stack([signed_areas(q, t) / a0 for q in p]).min(axis=1)
        assert r.min() > _FOLD_FLOOR


def test_the_browser_players_formula_poses_the_turn(rig):
    check_rig_model(rig, _rig_data(rig))  # ValueError if facemap.web's formula misses the turn
    data = _rig_data(rig)
    data["turn"] = dict(data["turn"], limit=0.0)  # a page without the turn is caught
    with pytest.raises(ValueError, match="head_yaw"):
        check_rig_model(rig, data)
