"""The open mouth's corners are rounded (shaders/mouth.glsl, corner_cover): the lips meet in a round
cap short of the inner contours' pointed crossing, painted as the lips' inner surface, and only as
the lips part (at rest the photo is exact)."""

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
