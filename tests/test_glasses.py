"""Rigid glasses and lids that close without the brow: known answers on drawn and real faces.

* A frame drawn onto the astronaut (no glasses of her own) with cv2 is found; the photo
  itself is not; the corpus's walter (clear lenses) and terminator (dark lenses) and the
  development face hopper are found, the dark lenses as dark (nothing behind them moves).
* Under ``brow_raise=1`` the drawn frame's top rim, found in the render, stays a straight
  line on its rest row (line fit residual under 1 px); with ``rigid_glasses=False`` it
  bends, so the measure can fail.
* A blink moves no brow node and drags no texture of the brow's hair band (the points
  between the brow row and ``HAIR`` below it) by more than a third of a pixel.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from facemap.look.glasses import GROUP, OPAQUE_GROUP, Glasses, GlassesConfig, detect_glasses, glasses_nodes, with_glasses
from facemap.rig import Rig, RigConfig, controls, eyeball_parts, face_frame

from _corpus import corpus_still, require_models
from _faces import astronaut_bgr, hopper_bgr


def _fit(img):
    from facemap.mapping.fitting import fit
    from facemap.wireframe import SURROUND_REACH, retile_surround

    require_models()
    return retile_surround(fit(img).wireframe, img.shape[1], img.shape[0], reach=SURROUND_REACH)


# the drawn frame, face units (u, v): per lens a rectangle, the bridge a bar between them
LENS_U = (0.12, 0.74)
LENS_V = (-0.17, 0.3)
BRIDGE_V = -0.05


def draw_glasses(img: np.ndarray, wf) -> np.ndarray:
    """``img`` with a dark wire frame (two rectangular rims and a bridge) drawn in the face's axes."""
    fr = face_frame(wf)
    out = img.copy()
    th = max(int(round(0.02 * fr.scale)), 2)

    def px(u, v):
        return tuple(np.round((fr.origin + fr.scale * (u * fr.u + v * fr.v)) * 4).astype(int))

    for sign in (-1, 1):
        u0, u1 = sign * LENS_U[0], sign * LENS_U[1]
        corners = [px(u0, LENS_V[0]), px(u1, LENS_V[0]), px(u1, LENS_V[1]), px(u0, LENS_V[1])]
        cv2.polylines(out, [np.array(corners)], True, (30, 30, 30), th, cv2.LINE_AA, shift=2)
    cv2.line(out, px(-LENS_U[0], BRIDGE_V), px(LENS_U[0], BRIDGE_V), (30, 30, 30), th, cv2.LINE_AA, shift=2)
    return out


@pytest.fixture(scope="module")
def astronaut():
    img = astronaut_bgr()
    wf = _fit(img)
    return img, wf, draw_glasses(img, wf)


def test_config_is_checked():
    with pytest.raises(ValueError, match="outer"):
        GlassesConfig(outer=3.0)
    with pytest.raises(ValueError, match="bridge_min"):
        GlassesConfig(bridge_min=float("nan"))
    with pytest.raises(ValueError, match="rigid_glasses"):
        RigConfig(rigid_glasses=0.5)
    with pytest.raises(ValueError, match="lid_row3_follow"):
        RigConfig(lid_row3_follow=1.5)


def test_drawn_frame_is_found_and_the_bare_face_is_not(astronaut):
    img, wf, glassy = astronaut
    bare = detect_glasses(img, wf)
    drawn = detect_glasses(glassy, wf)
    assert not bare.found, bare
    assert drawn.found, drawn
    assert isinstance(drawn, Glasses) and drawn.outline.shape[0] == 2
    assert with_glasses(img, wf) is wf  # no frame: the very same wireframe, so the rig is unchanged
    wg = with_glasses(glassy, wf)
    assert GROUP in wg.groups and GROUP not in wf.groups
    # the group holds the rims' and the bridge's nodes: every node within the drawn outline
    f = face_frame(wf).to_face(wf.nodes)
    inside = np.flatnonzero((np.abs(f[:, 0]) >= LENS_U[0]) & (np.abs(f[:, 0]) <= LENS_U[1])
                            & (f[:, 1] >= LENS_V[0]) & (f[:, 1] <= LENS_V[1]))
    skin = np.unique(wf.triangles[np.concatenate([wf.layers["skin"], wf.layers["surround"]])])
    assert np.isin(np.intersect1d(inside, skin), wg.group(GROUP)).all()
    assert np.array_equal(glasses_nodes(wf, drawn), wg.group(GROUP))
    # a stored rig of the bare wireframe is never taken for the one with glasses, nor either config's
    from facemap.rig import rig_key

    keys = {rig_key(wf), rig_key(wg), rig_key(wg, RigConfig(rigid_glasses=False))}
    assert len(keys) == 3


@pytest.mark.parametrize("name, dark", [("walter2_crop.jpg", False), ("terminator_crop.jpg", True)])
def test_real_glasses_are_found(name, dark):
    img = corpus_still(name)
    wf = _fit(img)
    g = detect_glasses(img, wf)
    assert g.found and g.opaque == dark
    wg = with_glasses(img, wf)
    rig = Rig(wg)
    posed = rig.pose(controls(blink_l=1.0, blink_r=1.0, gaze_x=1.0, brow_raise=1.0))
    held = rig._rigid
    assert len(held) and np.abs(posed[held] - rig.rest[held]).max() < 1e-4
    eyes = np.r_[wf.group("eye_l_upper_lid"), wf.group("eye_r_upper_lid")]
    if dark:
        # behind sunglasses nothing moves: no lid, no eyeball hub
        assert OPAQUE_GROUP in wg.groups
        hubs = [c for c, _, _ in eyeball_parts(wg).values()]
        assert np.abs(posed[np.r_[eyes, hubs]] - rig.rest[np.r_[eyes, hubs]]).max() < 1e-4
    else:
        # clear lenses: the lids still close behind them, and lift without folding against the
        # frame (the expressions keep their amplitude; holding the crease row cost walter 0.84 -> 0.31)
        assert OPAQUE_GROUP not in wg.groups
        assert np.abs(posed[eyes] - rig.rest[eyes]).max() > 2.0
        free = Rig(wg, RigConfig(rigid_glasses=False))
        assert rig.expression_limit >= 0.95 * free.expression_limit, (rig.expression_limit, free.expression_limit)


def test_hopper_wears_glasses():
    img = hopper_bgr()
    assert detect_glasses(img, _fit(img)).found


def _top_rim_rows(rgba: np.ndarray, wf, sign: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of the drawn top rim of one lens in a render: per column, the darkest row near its rest row."""
    fr = face_frame(wf)
    grey = rgba[..., :3].astype(np.float64).mean(axis=2)
    u = np.linspace(sign * (LENS_U[0] + 0.08), sign * (LENS_U[1] - 0.08), 40)
    xs, ys = [], []
    for uu in u:
        p = fr.origin + fr.scale * (uu * fr.u + LENS_V[0] * fr.v)
        x = int(round(p[0]))
        y0 = int(round(p[1] - 0.05 * fr.scale))
        col = grey[y0:y0 + int(0.1 * fr.scale), x]
        # sub-pixel: the centroid of darkness over the darkest row's neighbourhood
        k = int(np.argmin(col))
        w = np.clip(col.max() - col[max(k - 3, 0):k + 4], 0, None)
        ys.append(y0 + max(k - 3, 0) + float(np.sum(w * np.arange(len(w))) / max(w.sum(), 1e-9)))
        xs.append(x)
    return np.asarray(xs, float), np.asarray(ys, float)


def _line_residual(x: np.ndarray, y: np.ndarray) -> float:
    a = np.c_[x, np.ones_like(x)]
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(np.abs(a @ coef - y).max())


@pytest.mark.parametrize("rigid", [True, False])
def test_frame_stays_straight_under_brow_raise(astronaut, gl, rigid):
    from render.offscreen import render_frame

    _, wf0, glassy = astronaut
    wf = with_glasses(glassy, wf0)
    rig = Rig(wf, RigConfig(rigid_glasses=rigid))
    posed = rig.pose(controls(brow_raise=1.0))
    rest = render_frame(glassy, wf, context=gl)
    up = render_frame(glassy, wf, posed, context=gl)
    worst_bend, worst_shift = 0.0, 0.0
    for sign in (-1, 1):
        x, y0 = _top_rim_rows(rest, wf, sign)
        _, y1 = _top_rim_rows(up, wf, sign)
        worst_bend = max(worst_bend, _line_residual(x, y1))
        worst_shift = max(worst_shift, float(np.abs(y1 - y0).max()))
    if rigid:
        moved = rig._rigid
        assert np.abs(posed[moved] - rig.rest[moved]).max() < 1e-4
        assert worst_bend < 1.0, worst_bend
        assert worst_shift < 1.0, worst_shift
        # the skin above the frame still lifts (the frame holds this drawn face's brows)
        top = np.setdiff1d(np.r_[wf.group("brow_l_upper"), wf.group("brow_r_upper")], moved)
        lift = (rig.rest[top] - posed[top]) @ rig.frame.v
        assert len(top) >= 2 and np.all(lift > 0.5), lift
    else:
        # the same measure sees the bend a rig without the rigid frame makes
        assert max(worst_bend, worst_shift) > 1.5, (worst_bend, worst_shift)


def test_lids_close_behind_the_lenses(astronaut):
    _, wf0, glassy = astronaut
    rig = Rig(with_glasses(glassy, wf0))
    posed = rig.pose(controls(blink_l=1.0, blink_r=1.0))
    for s in ("l", "r"):
        up = wf0.group(f"eye_{s}_upper_lid")[1:-1]
        lo = wf0.group(f"eye_{s}_lower_lid")[::-1][1:-1]
        gap = (posed[lo] - posed[up]) @ rig.frame.v
        assert np.abs(gap).max() < 0.5, gap
    moved = rig._rigid
    assert np.abs(posed[moved] - rig.rest[moved]).max() < 1e-4
    # a lid that lifts (surprise, anger, an upward look) folds nothing against the frame, so the
    # expressions keep the amplitude they have without it
    free = Rig(with_glasses(glassy, wf0), RigConfig(rigid_glasses=False))
    assert rig.expression_limit >= 0.95 * free.expression_limit, (rig.expression_limit, free.expression_limit)


# depth of the brows' hair below the brow row, eye distances (the brow row sits on its top edge)
HAIR = 0.07


def brow_drag(rig: Rig, posed: np.ndarray) -> float:
    """Largest travel (pixels) of the texture in the brows' hair band: from each brow row down by
    ``HAIR``, sampled at 12 x 5 points per brow, each moved with its rest triangle."""
    wf, fr = rig.wireframe, rig.frame
    p0 = rig.rest.astype(np.float64)
    tris = wf.triangles[np.concatenate([wf.layers["skin"], wf.layers["surround"]])]
    pts = []
    for s in ("l", "r"):
        b = p0[wf.group(f"brow_{s}")]
        b = b[np.argsort(b @ fr.u)]
        t = np.linspace(0.0, 1.0, 12)
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(b, axis=0), axis=1))]
        line = np.c_[np.interp(t * arc[-1], arc, b[:, 0]), np.interp(t * arc[-1], arc, b[:, 1])]
        for d in np.linspace(0.005, HAIR, 5):
            pts.append(line + d * fr.scale * fr.v)
    q = np.concatenate(pts)
    a, bb, c = p0[tris[:, 0]], p0[tris[:, 1]], p0[tris[:, 2]]
    v0, v1 = bb - a, c - a
    den = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    worst = 0.0
    for x in q:
        d = x - a
        s_ = (d[:, 0] * v1[:, 1] - d[:, 1] * v1[:, 0]) / den
        t_ = (v0[:, 0] * d[:, 1] - v0[:, 1] * d[:, 0]) / den
        k = np.flatnonzero((s_ >= -1e-9) & (t_ >= -1e-9) & (s_ + t_ <= 1 + 1e-9))
        if not len(k):
            continue
        k = k[0]
        w = np.array([1 - s_[k] - t_[k], s_[k], t_[k]])
        moved = w @ posed[tris[k]].astype(np.float64)
        worst = max(worst, float(np.linalg.norm(moved - x)))
    return worst


@pytest.mark.parametrize("name", ["cage2_crop.jpg", "audrey_crop.jpg", "obama4_crop.jpg"])
def test_blink_leaves_the_brow_hair(name):
    img = corpus_still(name)
    rig = Rig(_fit(img))
    posed = rig.pose(controls(blink_l=1.0, blink_r=1.0))
    brows = np.r_[rig.wireframe.group("brow_l"), rig.wireframe.group("brow_r")]
    assert np.abs(posed[brows] - rig.rest[brows]).max() < 1e-3
    assert brow_drag(rig, posed) < 1.0 / 3.0
    # the measure sees the drag of a crease row that follows the lid (the old rig's 0.6)
    old = Rig(rig.wireframe, RigConfig(lid_row3_follow=0.6))
    assert brow_drag(old, old.pose(controls(blink_l=1.0, blink_r=1.0))) > 1.0


def test_stored_glasses_equal_found_ones(astronaut, tmp_path):
    """cached_glasses gives with_glasses's wireframe, from a stored file the second time; a spoiled file is redone."""
    from facemap.store.lookcache import cached_glasses

    img, wf, glassy = astronaut
    for photo, has in ((glassy, True), (img, False)):
        d = tmp_path / ("glassy" if has else "bare")
        fresh = with_glasses(photo, wf)
        first = cached_glasses(photo, wf, directory=d)
        (stored,) = d.glob("glasses-*.json")
        second = cached_glasses(photo, wf, directory=d)
        for got in (first, second):
            assert (GROUP in got.groups) is has
            assert sorted(got.groups) == sorted(fresh.groups)
            for k in fresh.groups:
                np.testing.assert_array_equal(got.group(k), fresh.group(k))
        if not has:
            assert second is wf  # no frame: the wireframe itself, as with_glasses gives it
        # a stored answer under another key (or a broken file) is not taken: found again, and stored again
        good = stored.read_bytes()
        stored.write_text(json.dumps({"key": "another", "glasses": [0, 1, 2]}))
        again = cached_glasses(photo, wf, directory=d)
        assert (GROUP in again.groups) is has
        assert stored.read_bytes() == good  # stored again
        for spoiled in (b"not json", b"[1, 2]", json.dumps({**json.loads(good), GROUP: [len(wf.nodes)]}).encode(),
                        json.dumps({**json.loads(good), GROUP: "abc"}).encode()):
            stored.write_bytes(spoiled)
            assert (GROUP in cached_glasses(photo, wf, directory=d).groups) is has
            assert stored.read_bytes() == good
    # the glassy photo's answer is not the bare one's: the key holds the pixels
    assert {p.name for p in (tmp_path / "glassy").glob("*.json")} != {p.name for p in (tmp_path / "bare").glob("*.json")}


def test_the_glasses_cache_names_the_finders_groups():
    """The look cache reads stored glasses without importing the finder: its group names are the finder's."""
    from facemap.store.lookcache import _GLASSES_GROUPS

    assert _GLASSES_GROUPS == (GROUP, OPAQUE_GROUP)
