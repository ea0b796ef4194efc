"""The open mouth's corners are rounded (shaders/mouth.glsl, corner_cover): the lips meet in a round
cap short of the inner contours' pointed crossing, painted as the lips' inner surface, and only as
the lips part (at rest the photo is exact).  Lips barely parted past their rest gap show the dark
between them, not strips of synthetic teeth (teeth_seen, u_rest_gap)."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.look.mouth import _LUMA, mouth_look
from facemap.mapping.fitting import fit
from facemap.rig import Rig
from facemap.rig.control import controls
from facemap.wireframe import retile_surround

from _faces import shared_faces

PROBE = (0.0, 1.0, 0.0)  # the interior painted flat: the skin's opening, exactly


@pytest.fixture(scope="module")
def closed_faces():
    """{name: (photo, wireframe, rig)} of the two development faces with closed lips (hopper, biden)."""
    out = {}
    for name, img, _ in shared_faces():
        if "grace_hopper" in name or name == "biden.jpg":
            wf = retile_surround(fit(img).wireframe, img.shape[1], img.shape[0])
            out[name] = (img, wf, Rig(wf))
    assert len(out) == 2
    return out


def _linear_luma(rgb: np.ndarray) -> np.ndarray:
    c = rgb.astype(np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4) @ _LUMA


@pytest.mark.gl
def test_the_open_mouth_ends_in_round_lip_caps_not_points(gl, closed_faces):
    from render.offscreen import OffscreenRenderer

    for name, (img, wf, rig) in closed_faces.items():
        lip = float(mouth_look(img, wf).colours["lip"] @ _LUMA)
        with OffscreenRenderer(img, wf) as r:
            for jaw in (0.4, 0.7, 1.0):
                p = rig.pose(controls(jaw_open=jaw))
                a = r.render(p, interior_probe=PROBE)[..., :3].astype(int)
                hole = (a[..., 1] > 200) & (a[..., 0] < 50) & (a[..., 2] < 50)  # the skin's opening
                frame = r.render(p)[..., :3]
                dark = hole & (_linear_luma(frame) < 0.25 * lip)  # cavity seen through it
                cols = np.flatnonzero(hole.any(axis=0))
                x0, x1 = cols.min(), cols.max()
                w = x1 - x0
                tips = np.r_[x0:x0 + max(int(0.05 * w), 1), x1 - max(int(0.05 * w), 1) + 1:x1 + 1]
                # the almond's pointed ends are covered by the caps, lip-coloured, not cavity ...
                cap = hole[:, tips] & ~dark[:, tips]
                assert cap.sum() >= 0.75 * hole[:, tips].sum(), (name, jaw, cap.sum(), hole[:, tips].sum())
                lum = _linear_luma(frame[:, tips][cap])
                assert 0.3 * lip < np.median(lum) < 1.2 * lip, (name, jaw, np.median(lum), lip)
                # ... which end the dark opening short of them (by about CORNER_END * CORNER_LEN of the
                # inner half-width at each end, 0.15), and only there
                # (a column counts where the cavity fills a third of the opening: not a stray pixel)
                d_cols = np.flatnonzero(dark.sum(axis=0) >= np.maximum(2, hole.sum(axis=0) / 3))
                assert 0.7 * w <= d_cols.max() - d_cols.min() <= 0.95 * w, (name, jaw, d_cols.max() - d_cols.min(), w)


@pytest.mark.gl
def test_the_caps_grow_from_nothing_as_the_lips_part(gl, closed_faces):
    from render.offscreen import OffscreenRenderer

    img, wf, rig = closed_faces["biden.jpg"]
    with OffscreenRenderer(img, wf) as r:
        rest = r.render(rig.pose(controls()))[..., :3].astype(int)
        assert np.array_equal(rest, r.render()[..., :3].astype(int))
        # a barely parted mouth changes the frame by no more than the lips' sub-pixel motion
        tiny = r.render(rig.pose(controls(jaw_open=0.002)))[..., :3].astype(int)
        assert np.abs(tiny - rest).max() <= 24, np.abs(tiny - rest).max()


@pytest.mark.gl
def test_a_closed_smile_shows_no_strips_of_teeth_but_an_open_jaw_does(gl, closed_faces):
    # a smile moves a closed photo's seam off the skull's frame: the slit between the lips stays
    # the dark between them, darker than the lips (synthetic teeth only once the lips part past
    # their rest gap; they made it a strip brighter than the lips, 1.05-1.15x at 3x hopper's size);
    # the teeth come into view once the jaw opens
    from render.offscreen import OffscreenRenderer

    img, wf, rig = closed_faces["matplotlib:grace_hopper"]
    mo = mouth_look(img, wf)
    lip, teeth = float(mo.colours["lip"] @ _LUMA), float(mo.colours["teeth"] @ _LUMA)
    with OffscreenRenderer(img, wf, size=(3 * img.shape[1], 3 * img.shape[0])) as r:
        for pose in (dict(smile=1.0), dict(smile=1.0, lip_width=-1.0), dict(jaw_open=0.5)):
            p = rig.pose(controls(**pose))
            a = r.render(p, interior_probe=PROBE)[..., :3].astype(int)
            hole = (a[..., 1] > 200) & (a[..., 0] < 50) & (a[..., 2] < 50)
            lum = _linear_luma(r.render(p)[..., :3])[hole]
            assert hole.sum() > 300, (pose, int(hole.sum()))
            if "smile" in pose:
                assert lum.max() < 0.85 * lip, (pose, lum.max() / lip)
            else:
                assert (lum > 0.8 * teeth).sum() > 300, (pose, int((lum > 0.8 * teeth).sum()))


def test_the_rest_gap_the_shader_gets_is_the_rest_lips_gap(closed_faces):
    # u_rest_gap: the rest inner lips' gap at LIP_POINTS even steps from corner to corner, mouth
    # units, read against the posed lips (u_lip_upper/u_lip_lower at rest are the rest lips)
    for name, (img, wf, rig) in closed_faces.items():
        u = mouth_look(img, wf).frame_uniforms(rig.rest)
        up, lo, gap = u["u_lip_upper"], u["u_lip_lower"], u["u_rest_gap"]
        assert gap.shape == (up.shape[0],) and gap.dtype == np.float32 and gap.min() >= 0.0
        xs = np.linspace(up[0, 0], up[-1, 0], len(gap))
        want = np.interp(xs, lo[:, 0], lo[:, 1]) - np.interp(xs, up[:, 0], up[:, 1])
        assert np.abs(gap - np.clip(want, 0.0, None)).max() < 0.01, (name, gap, want)
        assert gap[0] < 0.01 and gap[-1] < 0.01  # the contours share their corners
