"""Parted lips pressed together keep their texture: no teeth in the seam (``MouthLook.pressed``, shaders/lips.glsl).

obama2's mouth is wide open with its teeth showing, and the fitted inner
lip runs a few pixels into the upper teeth; pressed shut (``lip_close=1``)
the upper lip's band used to carry a strip of those teeth into the seam.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from facemap.rig.control import controls

DATA = Path(__file__).resolve().parent / "data"


def _face(name: str):
    from facemap.face import load_photo_and_fit
    from facemap.look import look_of
    from facemap.mapping.iris import irises_for
    from facemap.rig.cache import cached_rig

    photo, fit = load_photo_and_fit(DATA / f"{name}.jpg", quiet=True)
    wf = fit.wireframe
    irises = irises_for(photo, wf)
    return photo, wf, cached_rig(wf), irises, look_of(photo, wf, irises)


@pytest.fixture(scope="module")
def obama2():
    return _face("obama2")


def _render(photo, wf, irises, look, nodes):
    from render.offscreen import OffscreenRenderer

    with OffscreenRenderer(photo, wf, irises=irises, look=look) as r:
        return cv2.cvtColor(r.render(nodes), cv2.COLOR_RGBA2BGR)


def _without_pressed(look):
    return dataclasses.replace(look, mouth=dataclasses.replace(look.mouth, pressed=None))


def _teeth_above_seam(img: np.ndarray, wf, nodes: np.ndarray) -> int:
    """Pixels in the 0.04 eye distances above the pressed lips' seam (the middle 70 % of the mouth) that are
    teeth-coloured: less red than the upper lip's outer part by 8 (Lab a*) or lighter by 30 (L)."""
    iod = float(np.hypot(*(wf.nodes[wf.ibug68[45]] - wf.nodes[wf.ibug68[36]])))
    seam = nodes[wf.group("upper_lip_inner")].astype(np.float64)
    lab = cv2.cvtColor(img, cv2.COLOR_BGR2LAB).astype(np.float64)
    xl, xr = seam[0, 0], seam[-1, 0]
    near, ref = np.zeros(img.shape[:2], bool), np.zeros(img.shape[:2], bool)
    for x in range(int(xl + 0.15 * (xr - xl)), int(xr - 0.15 * (xr - xl))):
        y = float(np.interp(x, seam[:, 0], seam[:, 1]))
        near[int(y - 0.04 * iod):int(y), x] = True
        ref[int(y - 0.09 * iod):int(y - 0.05 * iod), x] = True  # the upper lip, away from the seam
    lip = np.median(lab[ref], axis=0)
    teeth = near & ((lab[..., 1] < lip[1] - 8) | (lab[..., 0] > lip[0] + 30))
    return int(teeth.sum())


def test_pressed_parted_lips_show_no_teeth(gl, obama2):
    photo, wf, rig, irises, look = obama2
    assert look.mouth.pressed is not None
    nodes = rig.pose(controls(lip_close=1))
    pressed = _teeth_above_seam(_render(photo, wf, irises, look, nodes), wf, nodes)
    plain = _teeth_above_seam(_render(photo, wf, irises, _without_pressed(look), nodes), wf, nodes)
    assert plain >= 40, plain  # the photo's teeth really reach into the seam without the pressed texture
    assert pressed <= 0.1 * plain, (pressed, plain)


def test_frames_that_press_nothing_are_unchanged(gl, obama2):
    # the rest, an open jaw and a smile draw the photo's lips exactly as without the pressed texture
    photo, wf, rig, irises, look = obama2
    for c in (controls(), controls(jaw_open=0.6), controls(jaw_open=0.3, brow_raise=1.0)):
        nodes = rig.pose(c)
        np.testing.assert_array_equal(_render(photo, wf, irises, look, nodes),
                                      _render(photo, wf, irises, _without_pressed(look), nodes))


def test_lip_press_follows_the_closing_pairs(obama2):
    from render.mesh import build_mesh

    photo, wf, rig, _, _ = obama2
    m = build_mesh(wf, photo.shape[1::-1])
    assert m.lip_press(rig.pose(controls())) is None
    assert m.lip_press(rig.pose(controls(jaw_open=0.5))) is None  # wider than at rest: nothing pressed
    half = m.lip_press(rig.pose(controls(lip_close=0.5)))
    full = m.lip_press(rig.pose(controls(lip_close=1.0)))
    up, lo = m.lip_pairs
    assert half is not None and full is not None
    mid = len(up) // 2
    assert 0.1 < half[up[mid]] < 0.95 < full[up[mid]] <= 1.0
    assert half[up[mid]] == half[lo[mid]]
    others = np.setdiff1d(np.arange(len(full)), np.r_[up, lo])
    assert not np.any(full[others])
    # the band is the skin triangles with such a node
    band = m.triangles["skin"][m.lip_band]
    assert np.isin(band, np.r_[up, lo]).any(axis=1).all()
    assert not np.isin(m.triangles["skin"][~m.lip_band], np.r_[up, lo]).any()


def test_closed_lips_have_no_pressed_texture(gl):
    # biden's lips meet at rest: nothing to press, and lip_close draws as it always did
    photo, wf, rig, irises, look = _face("biden")
    assert look.mouth.pressed is None
    from render.mesh import build_mesh

    nodes = rig.pose(controls(lip_close=1.0))
    assert build_mesh(wf, photo.shape[1::-1]).lip_press(nodes) is None


def test_pressed_texture_is_the_photo_but_the_lips_teeth(obama2):
    # outside the lips' bands and the opening the pressed texture is the photo's box, byte for byte;
    # in the upper band's inner part it is lip-coloured where the photo has teeth
    from facemap.look.mouth import _poly_mask

    photo, wf, _, _, look = obama2
    mo = look.mouth
    x0, y0, w, h = mo.box
    box = photo[y0:y0 + h, x0:x0 + w][..., ::-1]
    tex = mo.pressed
    assert tex.shape == (h, w, 4) and tex.dtype == np.uint8 and np.all(tex[..., 3] == 255)
    n = wf.nodes.astype(np.float64)
    lips = _poly_mask(np.vstack([n[wf.group("upper_lip_outer")], n[wf.group("lower_lip_outer")][::-1][1:-1]]),
                      (h, w), np.array([x0, y0], np.float64))
    outside = ~cv2.dilate(lips.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    np.testing.assert_array_equal(tex[..., :3][outside], box[outside])
    assert np.any(tex[..., :3][lips] != box[lips])
