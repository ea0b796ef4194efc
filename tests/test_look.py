"""How the speaking mouth looks: the photo's own teeth stay, the closed mouth is sealed, no layer
switches on, a grey photo stays grey, skin stretch is bounded (measures in facemap.quality)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from facemap import quality as Q
from facemap.rig.control import controls
from render.offscreen import OffscreenRenderer

from _faces import fitted_shared_faces

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def faces():
    """{name: (photo, wireframe, rig)} for the six development faces, fitted once."""
    return fitted_shared_faces()


@pytest.mark.parametrize("name", ["obama", "biden2", "astronaut"])
def test_the_photos_own_upper_teeth_stay_as_the_jaw_opens(gl, faces, name):
    photo, wf, rig = faces[name]
    assert Q.mouth_opening(wf) > 0.02  # these photos show their teeth
    teeth = Q.upper_teeth_mask(wf, photo.shape[:2])
    with OffscreenRenderer(photo, wf, context=gl) as r:
        rest = r.render(rig.pose(controls())).copy()
        # before: 80-114/255 (generated strips replaced the teeth at once); bench/look.py prints them all
        for jaw, bound in ((0.1, 12.0), (0.3, 16.0)):
            d = Q.mean_abs_diff(rest, r.render(rig.pose(controls(jaw_open=jaw))), teeth)
            assert d <= bound, f"{name}: upper teeth change {d:.1f}/255 at jaw_open={jaw}"


@pytest.mark.parametrize("name", ["biden", "obama", "grace_hopper", "astronaut"])
def test_closed_lips_show_no_interior_pixel_whatever_the_jaw(gl, faces, name):
    photo, wf, rig = faces[name]
    with OffscreenRenderer(photo, wf, context=gl) as r:
        for jaw in (0.0, 0.3, 0.6, 1.0):
            for extra in ({}, {"lower_lip_drop": 1.0}, {"lip_round": 1.0, "lip_width": -1.0}):
                pose = rig.pose(controls(jaw_open=jaw, lip_close=1.0, **extra))
                n = int(Q.interior_pixels(r, pose).sum())
                assert n == 0, f"{name}: {n} interior pixels show at jaw_open={jaw}, lip_close=1, {extra}"
        # the probe does see the interior when the mouth is open
        assert Q.interior_pixels(r, rig.pose(controls(jaw_open=0.5))).sum() > 100


@pytest.mark.parametrize("name", ["obama", "biden", "grace_hopper"])
def test_a_frame_is_a_continuous_function_of_the_controls(gl, faces, name):
    photo, wf, rig = faces[name]
    box = Q.mouth_box_mask(wf, photo.shape[:2])
    with OffscreenRenderer(photo, wf, context=gl) as r:
        rest = r.render(rig.pose(controls())).copy()
        d1 = Q.mean_abs_diff(rest, r.render(rig.pose(controls(jaw_open=0.001))), box)
        d4 = Q.mean_abs_diff(rest, r.render(rig.pose(controls(jaw_open=0.004))), box)
    # a layer switching on would be a jump already at 0.001 (before: 0.14-0.47/255 there);
    # continuous motion of the skin grows with the motion instead
    assert d1 <= 0.35, f"{name}: jaw_open=0.001 changes the mouth box by {d1:.3f}/255"
    assert d4 >= 2.5 * d1, f"{name}: not continuous: {d1:.3f} at 0.001 but {d4:.3f} at 0.004"


def test_a_grey_photo_keeps_a_grey_mouth(gl, faces):
    photo, wf, rig = faces["biden"]
    grey = cv2.cvtColor(cv2.cvtColor(photo, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
    pose = rig.pose(controls(jaw_open=0.8, upper_lip_raise=0.5, lower_lip_drop=0.5))
    with OffscreenRenderer(grey, wf, context=gl) as r:
        inside = Q.interior_pixels(r, pose)
        out = r.render(pose)[..., :3].astype(int)
    assert inside.sum() > 200
    px = out[inside]
    assert np.abs(px - px.mean(axis=1, keepdims=True)).max() <= 2  # no tint: R = G = B
    assert (px.mean(axis=1) > 100).mean() > 0.01  # some teeth show, brighter than the cavity


def test_closed_photo_gets_teeth_tinted_from_the_photo(gl, faces):
    photo, wf, rig = faces["biden"]
    pose = rig.pose(controls(jaw_open=0.8, upper_lip_raise=0.6, lower_lip_drop=0.5))
    with OffscreenRenderer(photo, wf, context=gl) as r:
        inside = Q.interior_pixels(r, pose)
        out = r.render(pose)[..., :3].astype(float)
    lum = out.mean(axis=2)[inside]
    assert np.median(lum) < 60  # a dark cavity ...
    assert (lum > 100).mean() > 0.01  # ... with teeth
    assert 4 < np.quantile(lum, 0.02) < 30  # darkest at the back, but not flat black
    assert np.quantile(lum, 0.5) > 1.5 * np.quantile(lum, 0.02)  # shaded, lighter towards the lips


def test_skin_stretch_at_full_jaw_is_bounded(faces):
    # the stated bound (bench/look.py prints the figures): every skin triangle keeps between
    # 0.15x and 4.5x its area and at most 20:1 anisotropy at jaw_open=1 with any lip shape
    for name, (_, wf, rig) in faces.items():
        skin = np.vstack([wf.layer("skin"), wf.layer("surround")])
        for lld in (0.0, 1.0):
            for lc in (0.0, 1.0):
                p = rig.pose(controls(jaw_open=1.0, lower_lip_drop=lld, lip_close=lc))
                area, an = Q.stretch(rig.rest, p, skin)
                assert 0.15 <= area.min() and area.max() <= 4.5, (name, area.min(), area.max())
                assert an.max() <= 20.0, (name, an.max())


@pytest.mark.parametrize("name", ["obama", "obama2"])
def test_lip_edges_are_anti_aliased_like_supersampling(gl, faces, name):
    # ground truth: the same pose rendered at 4x the size and averaged down (16 samples a pixel),
    # compared on a band of +-2 px around the posed lip opening
    photo, wf, rig = faces[name]
    h, w = photo.shape[:2]
    pose = rig.pose(controls(jaw_open=0.6, lip_round=0.3))
    hole = Q.polygon_mask(pose[wf.group("mouth_opening")], (h, w)).astype(np.uint8)
    k = np.ones((3, 3), np.uint8)
    edge = (cv2.dilate(hole, k, iterations=2) - cv2.erode(hole, k, iterations=2)).astype(bool)
    with OffscreenRenderer(photo, wf, context=gl, size=(4 * w, 4 * h)) as r:
        ref = cv2.resize(r.render(pose).astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    err = {}
    for msaa in (0, 4):
        with OffscreenRenderer(photo, wf, context=gl, msaa=msaa) as r:
            err[f"strips{msaa}"] = Q.mean_abs_diff(r.render(pose), ref, edge)
            r.renderer._counts["fringe"] = 0  # the same frame with hard hole edges
            err[f"hard{msaa}"] = Q.mean_abs_diff(r.render(pose), ref, edge)
    # measured: the strips recover 47-56 % of what 4x MSAA gains over hard edges, at a few dozen triangles
    gain = (err["hard0"] - err["strips0"]) / (err["hard0"] - err["hard4"])
    assert gain >= 0.35, f"{name}: {err}"
