"""Expressions (issue 12): Waters-style muscle fields that fold nothing, move only their region, add to speech."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from _faces import fitted_shared_faces
from facemap.rig.control import CONTROL_NAMES, CONTROLS, N_CONTROLS, controls
from facemap.quality import polygon_mask
from facemap.rig import POSES, RigConfig
from facemap.types import signed_areas

LO = np.array([v[1] for v in CONTROLS.values()], np.float32)
HI = np.array([v[2] for v in CONTROLS.values()], np.float32)
NEW = ("brow_raise", "brow_frown", "sad", "surprise", "anger", "disgust", "gaze_x", "gaze_y")


@pytest.fixture(scope="module")
def faces():
    return fitted_shared_faces()


def area_ratios(rig, poses: np.ndarray) -> np.ndarray:
    t = np.concatenate([rig.wireframe.layers["skin"], rig.wireframe.layers["surround"]])
    tris = rig.wireframe.triangles[t]
    a0 = signed_areas(rig.rest, tris)
    return np.stack([signed_areas(p, tris) for p in poses]) / a0


def test_no_fold_across_4096_corners_of_all_controls(faces):
    # 4096 distinct corners of the full 20-control box, drawn at random (seeded) from its 2**20:
    # each control at its low or high end, head motion included; the same corners on all six faces
    ids = np.random.default_rng(12).choice(2 ** N_CONTROLS, 4096, replace=False)
    pick = (ids[:, None] >> np.arange(N_CONTROLS)[None]) & 1
    corners = np.where(pick.astype(bool), HI, LO).astype(np.float32)
    assert len(np.unique(corners, axis=0)) == 4096
    for name, (_, _, rig) in faces.items():
        r = np.concatenate([area_ratios(rig, rig.pose_many(corners[k:k + 512])).min(axis=1)
                            for k in range(0, len(corners), 512)])
        k = int(r.argmin())
        on = {CONTROL_NAMES[j]: float(corners[k, j]) for j in np.flatnonzero(corners[k])}
        assert r.min() > 0.02, f"{name}: a skin triangle folds or collapses (area ratio {r.min():.3f}) at {on}"


def test_each_expression_moves_its_features(faces):
    _, wf, rig = faces["obama"]
    fr = rig.frame

    def d(ctrl, group):
        p = rig.pose(controls(**ctrl))
        return (fr.to_face(p[wf.group(group)]) - fr.to_face(rig.rest[wf.group(group)])).mean(axis=0)

    assert d(dict(brow_raise=1), "brow_l")[1] < -0.05 and d(dict(brow_raise=1), "brow_r")[1] < -0.05
    assert d(dict(brow_frown=1), "brow_l")[1] > 0.015 and d(dict(brow_frown=1), "brow_l")[0] > 0.005  # down, inwards
    assert d(dict(brow_frown=1), "brow_r")[0] < -0.005
    assert d(dict(smile=1), "cheek_l")[1] < -0.005  # cheeks lift
    lower = wf.group("eye_l_lower_lid")[1:-1]
    assert (fr.to_face(rig.pose(controls(smile=1))[lower]) - fr.to_face(rig.rest[lower]))[:, 1].min() < -0.005  # squint
    assert d(dict(sad=1), "mouth_corners")[1] > 0.03  # corners down
    inner_l = wf.group("brow_l")[-1]  # image-left brow runs outer to inner
    assert (fr.to_face(rig.pose(controls(sad=1))[inner_l]) - fr.to_face(rig.rest[inner_l]))[1] < -0.03
    up = wf.group("eye_l_upper_lid")[1:-1]
    lift = (fr.to_face(rig.pose(controls(surprise=1))[up]) - fr.to_face(rig.rest[up]))[:, 1]
    assert lift.min() < -0.015  # lids wide
    assert rig.jaw_opening(controls(surprise=1)[None])[0] == pytest.approx(rig.config.surprise_jaw)
    assert d(dict(disgust=1), "nose")[1] < -0.005
    assert d(dict(anger=1), "brow_l")[1] > 0.015


def test_blinks_close_the_lids_whatever_the_expression(faces):
    # the blink closes the gap the expressions and the gaze leave (bilinear term), so a
    # surprised face looking up still closes its eyes, and a squinting one does not cross its lids
    for name, (_, wf, rig) in faces.items():
        for extra in (dict(surprise=1, gaze_y=-1), dict(smile=1, anger=1, gaze_y=1), dict(brow_frown=1, sad=1)):
            p = rig.pose(controls(blink_l=1, blink_r=1, **extra))
            for s in ("l", "r"):
                up, lo = wf.group(f"eye_{s}_upper_lid"), wf.group(f"eye_{s}_lower_lid")[::-1]
                np.testing.assert_allclose(p[up], p[lo], atol=1e-3, err_msg=f"{name} {extra}")


def test_expressions_add_to_speech(faces):
    # a smiling face still says "oo": rounding narrows the smile's mouth, and the sum is the sum of the fields
    _, wf, rig = faces["astronaut"]
    corners = wf.group("mouth_corners")
    w = lambda p: np.ptp(rig.frame.to_face(p[corners])[:, 0])  # noqa: E731
    smile = rig.pose(controls(smile=1))
    both = rig.pose(controls(smile=1, lip_round=1))
    assert w(both) < w(smile) - 0.05
    rest = rig.rest.astype(np.float64)
    for a, b in (("brow_raise", "lip_round"), ("sad", "gaze_x"), ("smile", "brow_frown")):
        pa, pb = rig.pose(controls(**{a: 1})) - rest, rig.pose(controls(**{b: 1})) - rest
        np.testing.assert_allclose(rig.pose(controls(**{a: 1, b: 1})) - rest, pa + pb, atol=1e-3)


def test_config_checks():
    with pytest.raises(ValueError, match="brow_up"):
        RigConfig(brow_up=0.5)
    with pytest.raises(ValueError, match="surprise_jaw"):
        RigConfig(surprise_jaw=1.5)
    with pytest.raises(ValueError, match="gaze_travel_x"):
        RigConfig(gaze_travel_x=-0.1)


def test_expression_poses_are_named():
    for name in ("happy", "sad", "surprised", "angry", "disgusted", "look-left", "look-right", "look-up", "look-down"):
        assert POSES[name].shape == (N_CONTROLS,)
        assert np.any(POSES[name] != 0)


# ---------------------------------------------------------------- rendered regions

def _face_v(rig, shape) -> np.ndarray:
    """(H, W): each pixel centre's position down the face (face units)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    pts = np.stack([xx + 0.5, yy + 0.5], axis=-1).reshape(-1, 2)
    return rig.frame.to_face(pts)[:, 1].reshape(h, w)


@pytest.fixture(scope="module")
def renders(faces, gl_context):
    """{face: (rig, {label: RGB frame})}: rest and each region test's poses, rendered at the photo's size."""
    from render.offscreen import OffscreenRenderer

    poses = {"rest": {}, "brow_raise": dict(brow_raise=1), "brow_frown": dict(brow_frown=1),
             "gaze_x-": dict(gaze_x=-1), "gaze_x+": dict(gaze_x=1), "gaze_y-": dict(gaze_y=-1),
             "gaze_y+": dict(gaze_y=1), "smile": dict(smile=1), "disgust": dict(disgust=1)}
    out = {}
    for name, (img, wf, rig) in faces.items():
        with OffscreenRenderer(img, wf, context=gl_context) as r:
            out[name] = (rig, {k: r.render(rig.pose(controls(**v)))[..., :3].copy() for k, v in poses.items()})
    gl_context.make_current()
    return out


def _changed(frames, label) -> np.ndarray:
    return np.any(frames[label] != frames["rest"], axis=-1)


def test_brows_change_nothing_below_the_nose(renders):
    for name, (rig, frames) in renders.items():
        v = _face_v(rig, frames["rest"].shape[:2])
        v_nose = rig.frame.to_face(rig.rest[rig.wireframe.ibug68[33]])[1]
        for label in ("brow_raise", "brow_frown"):
            ch = _changed(frames, label)
            assert ch.sum() > 50, (name, label)  # it does move the brows
            assert not np.any(ch & (v > v_nose)), f"{name}: {label} changes pixels below the nose"


def test_gaze_x_changes_pixels_only_inside_the_eye_openings(renders):
    for name, (rig, frames) in renders.items():
        wf, shape = rig.wireframe, frames["rest"].shape[:2]
        inside = np.zeros(shape, bool)
        for s in ("l", "r"):
            inside |= polygon_mask(wf.nodes[wf.group(f"eye_{s}_opening")], shape)
        inside = cv2.dilate(inside.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)  # edge pixels
        for label in ("gaze_x-", "gaze_x+"):
            ch = _changed(frames, label)
            assert ch.sum() > 10, (name, label)  # the irises do move
            assert not np.any(ch & ~inside), f"{name}: {label} changes {int((ch & ~inside).sum())} px outside the eyes"


def test_gaze_y_changes_only_the_eyes_and_their_lids(renders):
    for name, (rig, frames) in renders.items():
        wf, shape = rig.wireframe, frames["rest"].shape[:2]
        region = np.zeros(shape, bool)
        for s in ("l", "r"):
            # the eye and its lids: from the brow's lower edge (the lid skin up to it stretches
            # as the crease row rides with the lid) to the row below the lower lid
            pts = wf.nodes[np.r_[wf.group(f"brow_{s}"), wf.group(f"eye_{s}_canthi"),
                                 wf.group(f"eye_{s}_below"), wf.group(f"eye_{s}_opening")]]
            hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2)
            region |= polygon_mask(hull, shape)
        region = cv2.dilate(region.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        for label in ("gaze_y-", "gaze_y+"):
            ch = _changed(frames, label)
            assert ch.sum() > 10, (name, label)
            assert not np.any(ch & ~region), f"{name}: {label} changes {int((ch & ~region).sum())} px off the eyes"


def test_smile_and_disgust_leave_the_brows_alone(renders):
    for name, (rig, frames) in renders.items():
        wf = rig.wireframe
        v = _face_v(rig, frames["rest"].shape[:2])
        f0 = rig.frame.to_face(rig.rest)
        top_lid = min(f0[wf.group(f"eye_{s}_upper_lid"), 1].min() for s in ("l", "r"))
        # the smile's squint lowers the upper lids' edges and lash bands (AU6), never their crease
        # row (the lid fold) or anything above it
        rows3 = [wf.group(f"eye_{s}_upper_lid_row3") for s in ("l", "r") if f"eye_{s}_upper_lid_row3" in wf.groups]
        crease = min(f0[r, 1].min() for r in rows3) if rows3 else top_lid
        ch = _changed(frames, "smile")
        assert not np.any(ch & (v < crease)), f"{name}: smile changes pixels above the lid creases"
        assert np.any(ch & (v < top_lid)), f"{name}: the smile's squint leaves the upper lids alone"
        ch = _changed(frames, "disgust")
        assert ch.sum() > 50
        assert not np.any(ch & (v < top_lid)), f"{name}: disgust changes pixels above the eyes"


@pytest.mark.parametrize("name", NEW)
def test_render_cli_takes_every_new_control(name, tmp_path, astronaut_face, gl_context):
    from facemap.cli.main import main
    from facemap.store.fitfile import Fit, save_fit

    photo, wf = astronaut_face
    p, fit = tmp_path / "face.png", tmp_path / "fit.json"
    cv2.imwrite(str(p), photo)
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2))), fit)
    lo, hi = CONTROLS[name][1:]
    value = hi if name != "gaze_x" else 0.5
    rest, out = tmp_path / "rest.png", tmp_path / "x.png"
    try:
        assert main(["render", str(p), "--fit", str(fit), "-o", str(rest)]) == 0
        assert main(["render", str(p), "--fit", str(fit), "-o", str(out), "--controls", f"{name}={value:g}"]) == 0
    finally:
        gl_context.make_current()
    a, b = cv2.imread(str(rest)), cv2.imread(str(out))
    assert a.shape == b.shape == (256, 256, 3)
    assert np.any(a != b), f"--controls {name}={value} changed nothing"


def test_sheet_cli_draws_the_expressions(tmp_path, astronaut_face, gl_context):
    from facemap.cli.main import main
    from facemap.store.fitfile import Fit, save_fit
    from facemap.sheet import expression_poses

    photo, wf = astronaut_face
    p, fit, out = tmp_path / "face.png", tmp_path / "fit.json", tmp_path / "sheet.png"
    cv2.imwrite(str(p), photo)
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2))), fit)
    try:
        assert main(["sheet", str(p), "--fit", str(fit), "-o", str(out), "--expressions", "--msaa", "0"]) == 0
    finally:
        gl_context.make_current()
    img = cv2.imread(str(out))
    n = len(expression_poses())
    cw, gap = 160, 4
    cols, rows = 5, -(-n // 5)  # a grid of five columns (issue 21), not a strip
    assert img.shape[1] == cols * cw + (cols + 1) * gap
    row_h = (img.shape[0] - gap) // rows
    cells = [img[gap + (k // cols) * row_h:gap + (k // cols) * row_h + 150,
                 gap + (k % cols) * (cw + gap):gap + (k % cols) * (cw + gap) + cw].astype(int) for k in range(n)]
    assert all(np.abs(c - cells[0]).max() > 20 for c in cells[1:])  # every pose differs from rest


def test_a_smile_squints_the_lower_lids_up_with_the_cheeks(faces):
    # AU6: the cheeks' lift pushes the lower lids up by squint + CHEEK_LID_SHARE * cheek_up at the
    # middle of the lid (0.026 eye distances; squint alone, 0.012, moved a lid by a pixel), the
    # upper lids' edges come down by SMILE_UPPER_LID there, their crease rows and the eye corners stay
    from facemap.rig.muscles import CHEEK_LID_SHARE, SMILE_UPPER_LID

    for name, (_, wf, rig) in faces.items():
        cfg, fr = rig.config, rig.frame
        peak = (cfg.squint + CHEEK_LID_SHARE * cfg.cheek_up) * rig.expression_limit
        d = fr.to_face(rig.pose(controls(smile=1))) - fr.to_face(rig.rest)
        for s in ("l", "r"):
            lower, upper = wf.group(f"eye_{s}_lower_lid"), wf.group(f"eye_{s}_upper_lid")
            rise = -d[lower[1:-1], 1]
            assert 0.9 * peak <= rise.max() <= 1.05 * peak, (name, s, rise.max(), peak)
            assert rise.max() > 1.5 * cfg.squint * rig.expression_limit, (name, s)
            drop = d[upper, 1]
            top = SMILE_UPPER_LID * rig.expression_limit
            assert 0.9 * top <= drop.max() <= 1.05 * top and drop.min() >= -1e-6, (name, s, drop.max(), top)
            assert np.abs(d[wf.group(f"eye_{s}_corners")]).max() < 1e-6, (name, s)
            if f"eye_{s}_upper_lid_row3" in wf.groups:
                assert np.abs(d[wf.group(f"eye_{s}_upper_lid_row3")]).max() < 1e-6, (name, s)
