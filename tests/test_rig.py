"""The animation rig: DECface rules, exact closures, and no folded skin anywhere in the control ranges."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, CONTROLS, N_CONTROLS, controls, neutral
from facemap.rig import POSES, Rig, RigConfig, face_frame
from facemap.types import Wireframe, signed_areas
from facemap.wireframe import default_wireframe

LO = np.array([v[1] for v in CONTROLS.values()], np.float32)
HI = np.array([v[2] for v in CONTROLS.values()], np.float32)
HEAD = [CONTROL_NAMES.index(n) for n in ("head_dx", "head_dy", "head_roll", "head_yaw", "head_pitch")]
TURN = HEAD[3:]


@pytest.fixture(scope="module", params=["template", "astronaut"])
def rig(request, astronaut) -> Rig:
    wf = default_wireframe() if request.param == "template" else astronaut[1]
    return Rig(wf)


def random_controls(n: int, seed: int, *, head: bool = True) -> np.ndarray:
    c = np.random.default_rng(seed).uniform(LO, HI, (n, N_CONTROLS)).astype(np.float32)
    if not head:
        c[:, HEAD] = 0
    return c


def skin_triangles(wf: Wireframe) -> np.ndarray:
    return wf.triangles[np.concatenate([wf.layers["skin"], wf.layers["surround"]])]


def min_area_ratio(rig: Rig, poses: np.ndarray) -> np.ndarray:
    t = skin_triangles(rig.wireframe)
    a0 = signed_areas(rig.rest, t)
    p = poses.astype(np.float64)
    a, b, c = p[:, t[:, 0]], p[:, t[:, 1]], p[:, t[:, 2]]
    area = 0.5 * ((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))
    return (area / a0).min(axis=1)


def test_rest_pose_is_the_wireframe(rig):
    np.testing.assert_array_equal(rig.pose(neutral()), rig.wireframe.nodes)
    assert rig.pose(neutral()).dtype == np.float32


def test_pose_many_matches_pose(rig):
    c = random_controls(7, 1)
    many = rig.pose_many(c)
    assert many.shape == (7, rig.wireframe.n_nodes, 2) and many.dtype == np.float32
    for k in range(7):
        np.testing.assert_allclose(many[k], rig.pose(c[k]), atol=1e-4)


def test_controls_are_clipped_and_shapes_checked(rig):
    np.testing.assert_allclose(rig.pose(HI * 5), rig.pose(HI), atol=1e-4)
    with pytest.raises(ValueError, match="shape"):
        rig.pose(np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        rig.pose_many(np.zeros(N_CONTROLS))


def random_corners(n: int, seed: int) -> np.ndarray:
    """``n`` seeded random corners of the full control box (2**20 corners are too many to pose at once)."""
    pick = np.random.default_rng(seed).integers(0, 2, (n, N_CONTROLS)).astype(bool)
    return np.where(pick, HI, LO).astype(np.float32)


def test_no_skin_triangle_folds_anywhere_in_range(rig):
    # 4096 seeded random corners of the control box and 3000 seeded random vectors
    corners = random_corners(4096, 3)
    rnd = random_controls(3000, 7)
    for batch in (corners, rnd):
        r = min_area_ratio(rig, rig.pose_many(batch))
        assert r.min() > 0.05, f"a skin triangle folds or collapses (area ratio {r.min():.3f}) at {batch[r.argmin()]}"


def test_named_poses(rig):
    assert {"rest", "jaw-open", "smile", "blink"} <= set(POSES)
    for name, c in POSES.items():
        assert c.shape == (N_CONTROLS,) and c.dtype == np.float32
        assert min_area_ratio(rig, rig.pose(c)[None])[0] > 0.05, name
    np.testing.assert_array_equal(POSES["rest"], neutral())


def test_lip_close_presses_the_lips_past_each_other_whatever_the_jaw_does(rig):
    wf = rig.wireframe
    up, lo = wf.group("upper_lip_inner")[1:-1], wf.group("lower_lip_inner")[1:-1]
    c = random_controls(300, 3)
    c[:, TURN] = 0  # the turn maps the seal as it maps the face (tests/test_rig_turn.py)
    c[:, CONTROL_NAMES.index("lip_close")] = 1.0
    c[::3, CONTROL_NAMES.index("jaw_open")] = 1.0
    p = rig.pose_many(c)
    # the lower inner lip ends lip_seal above the upper one (along the face's v axis): sealed
    along_v = (p[:, lo] - p[:, up]) @ rig.frame.v
    s = rig._s[up]  # position along the lips, -1 .. 1 corner to corner
    seal = rig.config.lip_seal * rig.frame.scale * (1 - s**2)
    assert seal.min() > 0
    np.testing.assert_allclose(along_v, -np.broadcast_to(seal, along_v.shape), atol=0.03)  # px; head roll turns v a little
    # and an open jaw with relaxed lips does leave a gap
    open_ = rig.pose(controls(jaw_open=1.0))
    assert np.linalg.norm(open_[lo] - open_[up], axis=1).max() > 0.2 * rig.frame.scale


def test_blink_closes_the_lids_and_the_lash_band_slides_with_the_edge(rig):
    wf = rig.wireframe
    for side in ("l", "r"):
        up = wf.group(f"eye_{side}_upper_lid")
        lo = wf.group(f"eye_{side}_lower_lid")[::-1]  # same corner-to-corner order as the upper lid
        row2 = wf.group(f"eye_{side}_upper_lid_row2")
        closed = rig.pose(controls(**{f"blink_{side}": 1.0}))
        np.testing.assert_allclose(closed[up], closed[lo], atol=1e-3)
        half = rig.pose(controls(**{f"blink_{side}": 0.5}))
        g0 = np.linalg.norm(rig.rest[lo] - rig.rest[up], axis=1)[1:-1]
        g_half = np.linalg.norm(half[lo] - half[up], axis=1)[1:-1]
        np.testing.assert_allclose(g_half, 0.5 * g0, rtol=1e-3)
        edge_travel = np.linalg.norm(closed[up[1:-1]] - rig.rest[up[1:-1]], axis=1)
        row2_travel = np.linalg.norm(closed[row2] - rig.rest[row2], axis=1)
        ratio = row2_travel / edge_travel
        assert np.all(ratio > 0.9), ratio  # the lash band slides nearly rigidly (tests/test_lids.py)
        other = "r" if side == "l" else "l"
        np.testing.assert_array_equal(closed[wf.group(f"eye_{other}_upper_lid")],
                                      rig.rest[wf.group(f"eye_{other}_upper_lid")])


# what moves the eyeball fans (issue 12): the gaze (the hub) and the lids' lift (the upper ring)
EYE_MOVERS = [CONTROL_NAMES.index(n) for n in ("gaze_x", "gaze_y", "surprise", "anger", "smile")]


def test_eyeballs_never_move_with_the_face(rig):
    balls = np.r_[rig.wireframe.group("eyeball_l"), rig.wireframe.group("eyeball_r")]
    c = random_controls(500, 5, head=False)
    c[:, EYE_MOVERS] = 0
    c[::2, CONTROL_NAMES.index("blink_l")] = 1.0
    p = rig.pose_many(c)
    np.testing.assert_array_equal(p[:, balls], np.broadcast_to(rig.rest[balls], p[:, balls].shape))


def _affine_residual(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Largest distance (F,) of ``dst`` (F, K, 2) from the best 2D affine map of ``src`` (K, 2)."""
    a = np.c_[src, np.ones(len(src))].astype(np.float64)
    m, *_ = np.linalg.lstsq(a, dst.astype(np.float64).transpose(1, 0, 2).reshape(len(src), -1), rcond=None)
    fit = (a @ m).reshape(len(src), -1, 2).transpose(1, 0, 2)
    return np.linalg.norm(fit - dst, axis=-1).max(axis=1)


def test_lower_teeth_move_rigidly_with_the_jaw_upper_teeth_not_at_all(rig):
    wf, fr = rig.wireframe, rig.frame
    lt, ut = wf.group("lower_teeth"), wf.group("upper_teeth")
    c = random_controls(200, 11, head=False)
    p = rig.pose_many(c)
    # rigid: the jaw's turn seen from the front, a 2D affine map of the rest teeth (the renderer
    # fits one) that moves them only down the face, foreshortened by cos(theta) about the pivot
    assert _affine_residual(rig.rest[lt], p[:, lt]).max() < 1e-2
    d = fr.to_face(p[:, lt]) - fr.to_face(rig.rest[lt])
    assert np.abs(d[..., 0]).max() < 1e-4
    jaw = rig.jaw_limit * rig.jaw_opening(c).astype(np.float64)  # jaw_open and surprise's share
    cfg = rig.config
    sin = jaw * cfg.jaw_drop / cfg.jaw_depth_chin
    y = fr.to_face(rig.rest[lt])[:, 1]
    expected = sin[:, None] * cfg.jaw_depth_chin - (y[None] - cfg.jaw_pivot) * jaw[:, None] ** 2 * (
        1 - np.sqrt(1 - (cfg.jaw_drop / cfg.jaw_depth_chin) ** 2))
    np.testing.assert_allclose(d[..., 1], expected, atol=1e-4)
    np.testing.assert_allclose(p[:, ut], np.broadcast_to(rig.rest[ut], p[:, ut].shape), atol=1e-4)
    # with head motion the whole set stays an affine image of the rest teeth
    assert _affine_residual(rig.rest[lt], rig.pose_many(random_controls(50, 12))[:, lt]).max() < 1e-2


def test_jaw_drops_chin_and_lower_lip_corners_part_way_nothing_above_the_nose(rig):
    wf, fr = rig.wireframe, rig.frame
    p = rig.pose(controls(jaw_open=1.0))
    drop = (p - rig.rest) @ fr.v / fr.scale  # along the face's downward axis, eye distances
    chin = drop[wf.ibug68[8]]
    # the chin turns on an arc about the jaw joints: a little less than the jaw's forward drop
    full = rig.jaw_limit * rig.config.jaw_drop
    assert 0.75 * full < chin < full
    lower_lip = drop[wf.ibug68[57]]
    corners = drop[wf.group("mouth_corners")]
    assert lower_lip > 0.9 * chin
    assert np.all((corners > 0.25 * chin) & (corners < 0.6 * chin)), corners / chin
    f0 = fr.to_face(rig.rest)
    above = f0[:, 1] <= f0[wf.ibug68[33], 1]
    above[wf.group("lower_teeth")] = False
    assert np.abs(p[above] - rig.rest[above]).max() == 0.0
    cheeks = np.abs(drop[np.r_[wf.group("cheek_l"), wf.group("cheek_r")]])
    assert cheeks.max() < chin and cheeks.max() > 0  # the cheeks follow partly


def test_smile_pulls_the_corners_up_and_out(rig):
    wf, fr = rig.wireframe, rig.frame
    p = rig.pose(controls(smile=1.0))
    for side, sign in (("l", -1), ("r", 1)):
        d = fr.to_face(p[wf.group(f"mouth_corner_{side}")]) - fr.to_face(rig.rest[wf.group(f"mouth_corner_{side}")])
        assert np.all(d[:, 0] * sign > 0.03) and np.all(d[:, 1] < -0.03), d


def test_head_moves_the_face_but_never_the_border(rig):
    wf, fr = rig.wireframe, rig.frame
    border = wf.group("border")
    p = rig.pose_many(random_controls(300, 13))
    np.testing.assert_array_equal(p[:, border], np.broadcast_to(rig.rest[border], p[:, border].shape))
    q = rig.pose(controls(head_dx=0.1))
    inside = np.r_[wf.group("nose"), wf.group("eyeball_l"), wf.group("upper_teeth")]
    shift = rig.head_limit * 0.1 * fr.scale * fr.u
    np.testing.assert_allclose(q[inside] - rig.rest[inside], np.broadcast_to(shift, (len(inside), 2)), atol=1e-3)
    margin = wf.group("margin")
    m = np.linalg.norm(q[margin] - rig.rest[margin], axis=1) / np.linalg.norm(shift)
    assert np.all((m > 0.0) & (m < 1.0))  # the falloff runs through the margin ring


def test_face_frame_follows_the_eye_line():
    wf = default_wireframe()
    theta = np.deg2rad(20)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    tilted = wf.with_nodes(wf.nodes @ rot.T * 2.0 + 30)
    f0, f1 = face_frame(wf), face_frame(tilted)
    assert f1.scale == pytest.approx(2 * f0.scale, rel=1e-5)
    np.testing.assert_allclose(f1.u, rot @ f0.u, atol=1e-6)
    # the same controls give the same motion in face units on the tilted, scaled face
    c = controls(jaw_open=1.0, smile=0.5)
    d0 = f0.to_face(Rig(wf).pose(c)) - f0.to_face(wf.nodes)
    d1 = f1.to_face(Rig(tilted).pose(c)) - f1.to_face(tilted.nodes)
    inner = np.r_[wf.group("lips"), wf.group("chin")]
    np.testing.assert_allclose(d1[inner], d0[inner], atol=2e-3)


def test_config_and_wireframe_checks():
    with pytest.raises(ValueError, match="jaw_drop"):
        RigConfig(jaw_drop=-0.1)
    with pytest.raises(ValueError, match="corner_follow"):
        RigConfig(corner_follow=1.5)
    with pytest.raises(ValueError, match="min_area_ratio"):
        RigConfig(min_area_ratio=0.0)
    wf = default_wireframe()
    groups = {k: v for k, v in wf.groups.items() if k != "eye_l_upper_lid_row2"}
    broken = Wireframe(wf.nodes, wf.triangles, wf.layers, groups, wf.ibug68)
    with pytest.raises(ValueError, match="eye_l_upper_lid_row2"):
        Rig(broken)


def test_cramped_photo_limits_the_amplitudes():
    # a face filling its photo leaves no room to move the head far: the rig scales it down, never folds
    from conftest import place_template

    wf = place_template({36: (60, 80), 45: (196, 80), 48: (85, 170), 54: (171, 170), 8: (128, 235)}, 256, 256)
    rig = Rig(wf)
    assert 0 < rig.head_limit < 1
    batch = np.vstack([random_corners(4096, 17), random_controls(1000, 17)])
    assert min_area_ratio(rig, rig.pose_many(batch)).min() > 0.0
