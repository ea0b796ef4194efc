"""Rolled, upside-down and turned faces (issue 18 part 3).

A photo turned by any angle must be fitted as the upright photo is, in its
own pixels: the fit of a turned copy is compared with the upright fit mapped
through the same rotation (NME: mean distance of the 68 landmarks over the
outer-eye-corner distance).  An upside-down face must be fitted the right
way up, never as an upright face on its chin and nose.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _corpus import corpus_still, require_models

from facemap.errors import FeatureError
from facemap.mapping.features import (
    check_face_geometry,
    features_from_ibug68,
    nme,
    yaw_from_ibug68,
)
from facemap.types import signed_areas

FIVE = ("audrey_crop.jpg", "kim1_crop.jpg", "obama4_crop.jpg", "franck_02045.jpg", "joconde_crop.jpg")



def turned(img: np.ndarray, degrees: float) -> tuple[np.ndarray, np.ndarray]:
    """`img` rotated counterclockwise (on screen) by `degrees` on a canvas that holds all of it.

    Returns the image and the 2x3 map from `img`'s pixels to its pixels, both
    in pixel-corner coordinates (facemap's).
    """
    h, w = img.shape[:2]
    t = np.radians(degrees)
    c, s = np.cos(t), np.sin(t)
    r = np.array([[c, s], [-s, c]])  # counterclockwise on screen with y down
    centre = np.array([w // 2, h // 2], float)  # whole pixels: quarter turns land on the pixel grid
    corners = (np.array([[0, 0], [w, 0], [0, h], [w, h]], float) - centre) @ r.T
    lo, hi = np.floor(corners.min(0) + 1e-9), np.ceil(corners.max(0) - 1e-9)
    m = np.hstack([r, (-r @ centre - lo)[:, None]])
    cv_m = np.hstack([r, (m[:, 2] + r.sum(axis=1) * 0.5 - 0.5)[:, None]])
    size = (int(hi[0] - lo[0]), int(hi[1] - lo[1]))
    return cv2.warpAffine(img, cv_m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), m


def apply(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.asarray(p, np.float64) @ m[:, :2].T + m[:, 2]


@pytest.fixture(scope="module")
def upright_fits():
    require_models()
    from facemap.mapping.fitting import fit

    return {n: fit(corpus_still(n)) for n in FIVE}


def test_turned_helper_matches_numpy_quarter_turns():
    img = np.random.default_rng(0).integers(0, 256, (31, 47, 3), dtype=np.uint8)
    t, m = turned(img, 90)
    assert np.array_equal(t, np.rot90(img, 1))
    # the image's top-left corner lands at the turned one's bottom-left
    assert np.allclose(apply(m, [[0, 0]]), [[0, 47]])


@pytest.mark.parametrize("degrees", [30, 43, 90, 180, 270])
@pytest.mark.parametrize("name", FIVE)
def test_turned_copy_fits_as_the_upright_photo(upright_fits, name, degrees):
    from facemap.mapping.fitting import fit

    up = upright_fits[name]
    img, m = turned(corpus_still(name), degrees)
    f = fit(img)
    assert (f.width, f.height) == (img.shape[1], img.shape[0])
    want = apply(m, up.ibug68)
    err = nme(f.ibug68, want)
    assert err < 0.08, (name, degrees, err)
    # every node, not only the landmarks: the inner face (not the border ring, re-tiled on each frame)
    wf = f.wireframe
    inner = np.setdiff1d(np.arange(wf.n_nodes), np.concatenate([wf.group("border"), wf.group("margin")]))
    iod = np.linalg.norm(want[45] - want[36])
    assert np.linalg.norm(f.nodes[inner] - apply(m, up.nodes[inner]), axis=1).mean() / iod < 0.08
    # a rotation keeps each triangle's orientation: no new folds
    folded_up = signed_areas(up.nodes, wf.triangles) <= 0
    folded = signed_areas(f.nodes, wf.triangles) <= 0
    assert folded.sum() <= folded_up.sum(), (folded.sum(), folded_up.sum())


def test_a_43_degree_roll_was_refused_and_now_fits(upright_fits):
    """The eye line at 43 degrees fails the upright check the fit used to make; it is fitted now."""
    from facemap.mapping.fitting import fit

    img, m = turned(corpus_still("audrey_crop.jpg"), 43)
    f = fit(img)
    with pytest.raises(FeatureError, match="upright face is needed"):
        check_face_geometry(f.features)  # the default, upright-only check
    check_face_geometry(f.features, max_roll=None)
    assert nme(f.ibug68, apply(m, upright_fits["audrey_crop.jpg"].ibug68)) < 0.05
    v = f.features[1] - f.features[0]
    assert np.degrees(np.arctan2(v[1], v[0])) == pytest.approx(-43 + 2, abs=4)  # audrey's own roll is ~2


def _face_frame(ibug68: np.ndarray) -> np.ndarray:
    """Landmarks (68, 2) in the face's own frame: origin between the outer eye corners, x along them, y down."""
    p = np.asarray(ibug68, np.float64)
    v = p[45] - p[36]
    d = np.linalg.norm(v)
    c, s = v / d
    return (p - 0.5 * (p[36] + p[45])) @ np.array([[c, -s], [s, c]]) / d


@pytest.mark.parametrize("name", FIVE)
def test_upside_down_face_is_fitted_the_right_way_up(upright_fits, name):
    from facemap.mapping.fitting import fit

    img = corpus_still(name)
    h, w = img.shape[:2]
    down = np.ascontiguousarray(img[::-1, ::-1])  # 180 degrees
    f = fit(down)
    true = np.c_[w - upright_fits[name].ibug68[:, 0], h - upright_fits[name].ibug68[:, 1]]
    # the photo's eye line points the other way: the face was fitted the right way up ...
    roll = np.degrees(np.arctan2(*(f.ibug68[45] - f.ibug68[36])[::-1]))
    assert abs(roll) > 150, roll
    # ... with the mouth below the eyes in the face's frame, and on the mouth of the photo
    q = _face_frame(f.ibug68)
    assert q[48:68, 1].mean() > 0.6, q[48:68, 1].mean()
    iod = np.linalg.norm(true[45] - true[36])
    mouth_err = np.linalg.norm(f.ibug68[48:68] - true[48:68], axis=1).mean() / iod
    assert mouth_err < 0.08, mouth_err
    # never an upright face on the chin: the fitted eyes are nowhere near the photo's chin or nose
    chin_nose = true[np.r_[6:11, 30:36]]  # chin, nose tip and base
    eyes = f.ibug68[36:48]
    assert np.min(np.linalg.norm(eyes[:, None] - chin_nose[None], axis=2)) / iod > 0.2
    assert any("upside down" in n for n in f.notes), f.notes


def test_detector_finds_the_upside_down_face_on_a_turned_copy():
    """Upside down, the photo as it is gives no sure detection (none, or a weak one of an upright face
    on the chin and nose); the turned copy's detection scores as an upright portrait does."""
    require_models()
    from facemap.mapping import detect_mesh as dm

    img = corpus_still("audrey_crop.jpg")
    down = np.ascontiguousarray(img[::-1, ::-1])
    weak = dm.detect_faces(down)
    assert all(f.score < dm.facemesh._SURE_UPRIGHT for f in weak), [f.score for f in weak]
    r = dm.detect_mesh(down)
    assert r.turn == 2 and r.detector_score > 0.85, (r.turn, r.detector_score)
    check_face_geometry(features_from_ibug68(r.ibug68), max_roll=None)


def test_portrait_costs_no_turned_search(monkeypatch):
    """An upright portrait the detector is sure of is meshed once per crop, as before: no turned copies."""
    require_models()
    from facemap.mapping import detect_mesh as dm

    calls = []
    real = dm.facemesh._turned_near
    monkeypatch.setattr(dm.facemesh, "_turned_near", lambda *a: calls.append(a[2]) or real(*a))
    for name in FIVE[:4]:  # not the Mona Lisa: BlazeFace scores the painting 0.83, which is checked
        dm.detect_mesh(corpus_still(name))
    assert calls == []


def test_turned_points_round_trip():
    from facemap.mapping.detect_mesh.facemesh import _turned_points

    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (13, 21), dtype=np.uint8)
    h, w = img.shape
    ys, xs = np.mgrid[0:h, 0:w]
    centres = np.c_[xs.ravel() + 0.5, ys.ravel() + 0.5]
    for k in range(4):
        t = np.rot90(img, k)
        th, tw = t.shape
        tys, txs = np.mgrid[0:th, 0:tw]
        back = _turned_points(np.c_[txs.ravel() + 0.5, tys.ravel() + 0.5], k, h, w)
        col, row = np.floor(back).astype(int).T
        assert np.array_equal(img[row, col], t.ravel()), k
    assert np.allclose(_turned_points(centres, 0, h, w), centres)


# --- yaw


def _frontal_3d():
    """68 landmarks with depth (68, 3), pixels, of a near-frontal corpus face (its Face Mesh)."""
    require_models()
    from facemap.mapping.detect_mesh import detect_mesh
    from facemap.mapping.mesh_ibug import ibug68_from_mesh

    r = detect_mesh(corpus_still("obama4_crop.jpg"))
    return ibug68_from_mesh(np.c_[r.points, r.z]).astype(np.float64)


def _yawed(p3: np.ndarray, degrees: float) -> np.ndarray:
    """Orthographic view (68, 2) of the landmarks turned by `degrees` about the vertical axis through their centre."""
    t = np.radians(degrees)
    c = p3.mean(axis=0)
    q = p3 - c
    x = q[:, 0] * np.cos(t) - q[:, 2] * np.sin(t)  # z is depth away from the camera: nose has smaller z
    return np.c_[x, q[:, 1]] + c[:2]


def test_yaw_estimate_recovers_a_known_turn():
    """The frontal face's own landmarks, turned in 3-D by a known yaw and projected, give that yaw back."""
    p3 = _frontal_3d()
    base = yaw_from_ibug68(p3[:, :2])
    assert abs(base) < 5, base  # obama4 faces the camera
    for deg in (-40, -25, -10, 10, 25, 40):
        got = yaw_from_ibug68(_yawed(p3, deg)) - base
        assert got == pytest.approx(deg, abs=5), (deg, got)
    # any roll: the estimate is made along the eye line
    t = np.radians(70)
    r = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    p = _yawed(p3, 25)
    assert yaw_from_ibug68(p @ r.T) == pytest.approx(yaw_from_ibug68(p), abs=1e-6)


def test_yaw_estimates_on_the_corpus_are_those_of_near_frontal_portraits():
    """Corpus portraits face the camera within about 20 degrees (franck's webcam frames turn the most)."""
    require_models()
    from facemap.mapping.detect_mesh import detect_mesh

    yaws = {n: yaw_from_ibug68(detect_mesh(corpus_still(n)).ibug68)
            for n in ("obama4_crop.jpg", "audrey_crop.jpg", "franck_02683.jpg", "franck_04000.jpg")}
    assert abs(yaws["obama4_crop.jpg"]) < 5
    assert abs(yaws["audrey_crop.jpg"]) < 12
    # the webcam subject turned one way, then the other
    assert 8 < yaws["franck_02683.jpg"] < 25 and -25 < yaws["franck_04000.jpg"] < -8, yaws


def test_turned_face_gets_a_note_beyond_40_degrees():
    from facemap.mapping.fitting import _pose_notes
    from facemap.types import Features, Landmarks

    p3 = _frontal_3d()

    def notes(deg):
        p = _yawed(p3, deg)
        feats = Features(points=features_from_ibug68(p), confidence=np.ones(5), face_box=(0, 0, 1, 1))
        return _pose_notes(Landmarks(features=feats, ibug68=p, scheme="mesh"))

    assert notes(20) == () and notes(-30) == ()
    assert any("turned about" in n and "right" in n for n in notes(55)), notes(55)
    assert any("turned about" in n and "left" in n for n in notes(-55)), notes(-55)


def _cylinder_turn(img: np.ndarray, centre_x: float, radius: float, degrees: float) -> np.ndarray:
    """`img` as if the head, a vertical cylinder of `radius` px about `centre_x`, turned by `degrees`.

    Column ``x`` of the result shows the surface point at angle
    ``asin((x - centre_x) / radius) - yaw`` of the frontal photo, so the far
    side is compressed and the near side stretched, as a turned head is.
    """
    h, w = img.shape[:2]
    x = (np.arange(w) + 0.5 - centre_x) / radius
    ang = np.arcsin(np.clip(x, -1, 1)) - np.radians(degrees)
    src = centre_x + radius * np.sin(np.clip(ang, -np.pi / 2, np.pi / 2)) - 0.5
    mx = np.repeat(src[None, :].astype(np.float32), h, axis=0)
    my = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


@pytest.mark.parametrize("degrees", [-35, 35])
def test_turned_face_is_fitted_fold_free(upright_fits, degrees):
    """A head turned about 35 degrees (a frontal portrait mapped onto a turning cylinder) is fitted,
    its far side compressed and no triangle folded."""
    from facemap.mapping.fitting import fit

    name = "obama4_crop.jpg"
    img = corpus_still(name)
    up = upright_fits[name].ibug68
    cx = float(up[27:31, 0].mean())
    radius = 0.55 * float(up[16, 0] - up[0, 0])
    f = fit(_cylinder_turn(img, cx, radius, degrees))
    wf = f.wireframe
    assert (signed_areas(f.nodes, wf.triangles) <= 0).sum() == 0
    # the far side (the half the nose turns towards) is narrower than the near one
    p = f.ibug68
    left, right = p[8, 0] - p[0, 0], p[16, 0] - p[8, 0]
    far, near = (right, left) if degrees > 0 else (left, right)
    assert far < 0.8 * near, (far, near)
    assert np.sign(yaw_from_ibug68(p)) == np.sign(degrees)


@pytest.mark.parametrize("k", [1, 2])
def test_rig_of_a_turned_fit_opens_the_jaw_not_the_nose(k):
    """What ``speak`` animates: on the fit of a photo lying on its side or upside down, jaw_open
    moves the chin away from the eyes (in the face's frame) as on the upright photo, and the nose not at all."""
    require_models()
    from facemap.rig.control import CONTROL_NAMES, N_CONTROLS
    from facemap.mapping.fitting import fit
    from facemap.rig import Rig

    img = corpus_still("kim1_crop.jpg")
    moves = []
    for turn in (0, k):
        wf = fit(np.ascontiguousarray(np.rot90(img, turn))).wireframe
        c = np.zeros(N_CONTROLS, np.float32)
        c[CONTROL_NAMES.index("jaw_open")] = 1
        posed = Rig(wf).pose(c)
        ib = wf.ibug68
        eyes, mouth = wf.nodes[ib[[36, 45]]].mean(0), wf.nodes[ib[48:68]].mean(0)
        down = (mouth - eyes) / np.linalg.norm(mouth - eyes)
        iod = np.linalg.norm(wf.nodes[ib[45]] - wf.nodes[ib[36]])
        chin = (posed[ib[8]] - wf.nodes[ib[8]]) @ down / iod
        nose = np.linalg.norm(posed[ib[30]] - wf.nodes[ib[30]]) / iod
        moves.append((chin, nose))
    (chin0, _), (chin, nose) = moves
    assert chin > 0.1 and chin == pytest.approx(chin0, rel=0.1), moves
    assert nose < 0.02, moves
