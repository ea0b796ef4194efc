"""Eyes that look (issue 12): the iris found in the photo moves inside the opening, the lids follow and close over it."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from _faces import fitted_shared_faces
from facemap.rig.control import controls
from facemap.mapping.iris import irises_for
from facemap.quality import polygon_mask
from facemap.look.eyes import find_iris

pytestmark = pytest.mark.gl


def test_find_iris_on_a_drawn_eye():
    # whites in an almond opening, a dark iris disc half under the upper lid, lashes along the edge
    h, w = 40, 80
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    opening = ((xx - 40) / 34) ** 2 + ((yy - 22) / 11) ** 2 <= 1
    gray = np.full((h, w), 0.55)
    gray[opening] = 0.85
    iris = np.hypot(xx - 47.5, yy - 17.5) <= 8.5
    gray[opening & iris] = 0.25
    edge = opening & ~cv2.erode(opening.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    gray[edge & (yy < 22)] = 0.1  # lash line
    got = find_iris(gray, opening, 0.2 * 68 * 0.65)  # a guess a little off, refined on the limbus
    assert np.hypot(*(got.centre - (47.5, 17.5))) < 1.5
    assert abs(got.radius - 8.5) < 1.5
    assert got.contrast > 0.3
    flat = find_iris(np.full((h, w), 0.6), opening, 8.0)
    assert flat.contrast < 0.06  # nothing to find: the renderer leaves such an eye still


@pytest.fixture(scope="module")
def eye_frames(gl_context):
    from render.offscreen import OffscreenRenderer

    poses = {"rest": {}, "left": dict(gaze_x=-1), "right": dict(gaze_x=1), "up": dict(gaze_y=-1),
             "down": dict(gaze_y=1), "blink": dict(blink_l=1, blink_r=1),
             "blink-right": dict(blink_l=1, blink_r=1, gaze_x=1)}
    out = {}
    for name, (img, wf, rig) in fitted_shared_faces().items():
        with OffscreenRenderer(img, wf, context=gl_context, irises=irises_for(img, wf)) as r:
            irises = [(i, t) for i, t in zip(r.renderer.eyes.irises, r.renderer.eyes.travel)]
            frames = {k: r.render(rig.pose(controls(**v)))[..., :3].copy() for k, v in poses.items()}
        out[name] = (wf, rig, irises, frames)
    gl_context.make_current()
    return out


def _motion(rest, posed, mask):
    """From where the opening got lighter to where it got darker (x, y), pixels, luma-weighted.

    An iris that moves leaves whites behind and darkens where it goes, however much of it the
    lids then hide; the shading of the painted-in whites (lighter or darker than the photo's)
    lies around where the iris was, so it moves the "lighter" end only.
    """
    g0, g1 = (cv2.cvtColor(f, cv2.COLOR_RGB2GRAY).astype(np.float64) / 255 for f in (rest, posed))
    ys, xs = np.nonzero(mask)
    d = (g1 - g0)[ys, xs]
    dark, light = np.clip(-d, 0, None), np.clip(d, 0, None)

    def centroid(w):
        return np.array([(w * xs).sum(), (w * ys).sum()]) / max(w.sum(), 1e-9)

    return centroid(dark) - centroid(light)


def test_irises_are_found_on_every_face(eye_frames):
    # MediaPipe's iris model (facemap.mapping.iris) finds the iris on all six, biden's shaded eyes
    # included (the darkest-disc search found none there)
    found = [name for name, (_, _, irises, _) in eye_frames.items() if all(i.radius > 0 for i, _ in irises)]
    assert len(found) == 6, found


def test_the_iris_moves_the_way_the_gaze_says(eye_frames):
    checked = 0
    for name, (wf, rig, irises, frames) in eye_frames.items():
        for k, s in enumerate(("l", "r")):
            iris, (lo, hi) = irises[k]
            if iris.radius <= 0:
                continue
            m = polygon_mask(wf.nodes[wf.group(f"eye_{s}_opening")], frames["rest"].shape[:2])
            c = {lab: _motion(frames["rest"], frames[lab], m) for lab in ("left", "right")}
            u = rig.frame.u
            # the gaze is the photo's plus the control: an iris near a corner goes no further, and
            # one going into a corner hides under the skin there; measured where it has a radius of room
            if hi > iris.radius:
                assert c["right"] @ u > 0.3, (name, s, c)  # image right
            if lo < -iris.radius:
                assert c["left"] @ u < -0.3, (name, s, c)
            assert hi - lo > 4, (name, s, lo, hi)  # room to look somewhere
            checked += (hi > iris.radius) + (lo < -iris.radius)
            # the iris travels along the face's axes by the rig's amount (the shift the shader reads)
            shift = rig.pose(controls(gaze_x=1))[rig.eyeballs[s][0]] - rig.rest[rig.eyeballs[s][0]]
            half_w = 0.5 * np.ptp(rig.frame.to_face(wf.nodes[wf.group(f"eye_{s}_opening")])[:, 0])
            assert np.linalg.norm(shift) == pytest.approx(rig.config.gaze_travel_x * half_w * rig.frame.scale, rel=1e-3)
    assert checked >= 12  # of the 24 eye-directions, most have room


def test_the_upper_lid_rides_with_a_vertical_look(eye_frames):
    for name, (wf, rig, _, _) in eye_frames.items():
        lid = wf.group("eye_l_upper_lid")[1:-1]
        dv = lambda c, rig=rig, lid=lid: ((rig.pose(controls(**c))[lid] - rig.rest[lid]) @ rig.frame.v).mean()  # noqa: E731
        full = rig.config.gaze_lid_follow * rig.config.gaze_travel_y * rig.frame.scale  # at the lid's middle
        assert dv(dict(gaze_y=-1)) < -0.4 * full, name  # looking up lifts it (the mean of a 1 - s^2 profile)
        assert dv(dict(gaze_y=1)) > 0.4 * full, name  # looking down lowers it


def test_closed_lids_hide_the_moved_iris(eye_frames):
    # fully closed lids cover the eyeball wherever it looks: the frames are the same (gaze_x moves no skin)
    for name, (_, _, _, frames) in eye_frames.items():
        assert np.array_equal(frames["blink"], frames["blink-right"]), name
