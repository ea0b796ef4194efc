"""The jaw turns about a pivot in front of the ears: the chin drops on an arc, the jaw angles move
much less, the lower teeth turn rigidly with it, nothing above the nose moves, skin stretch stays
bounded and the lower lip keeps its texture (figures: bench/look.py)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from facemap import quality as Q
from facemap.rig.control import CONTROL_NAMES, controls
from facemap.rig import Rig
from facemap.wireframe import default_wireframe

from _faces import fitted_shared_faces


@pytest.fixture(scope="module")
def faces():
    """{name: (photo, wireframe, rig)} for the six development faces, fitted once."""
    return fitted_shared_faces()


@pytest.fixture(scope="module", params=["template", "astronaut"])
def rig(request, astronaut) -> Rig:
    return Rig(default_wireframe() if request.param == "template" else astronaut[1])


def _drop(rig: Rig, jaw: float) -> np.ndarray:
    """(N,) travel down the face at ``jaw_open=jaw``, eye distances."""
    return (rig.frame.to_face(rig.pose(controls(jaw_open=jaw))) - rig.frame.to_face(rig.rest))[:, 1]


def test_the_chin_moves_on_an_arc(rig):
    chin = rig.wireframe.ibug68[8]
    js = np.linspace(0.1, 1.0, 10)
    d = np.array([_drop(rig, j)[chin] for j in js])
    assert np.all(np.diff(d) > 0)  # down all the way ...
    assert np.all(np.diff(d / js) < 0)  # ... ever less per unit of jaw_open: sub-linear
    full = rig.jaw_limit * rig.config.jaw_drop
    # at full jaw the chin is back on its arc, up from a pure drop by (1 - cos theta) x its height
    # below the pivot: about 0.06 eye distances on these faces
    assert 0.03 < full - d[-1] < 0.1 and d[-1] > 0.75 * full
    assert d[-1] < 2 * _drop(rig, 0.5)[chin]


def test_the_jaw_angles_move_much_less_than_the_chin(rig):
    ib = rig.wireframe.ibug68
    d = _drop(rig, 1.0)
    for k in (4, 12):
        assert 0 <= d[ib[k]] < 0.3 * d[ib[8]], (k, d[ib[k]], d[ib[8]])
    for k in (0, 1, 15, 16):  # at and above the nose line: the joints
        assert d[ib[k]] == 0


def test_lower_teeth_are_rigid_and_turn_with_the_chin(rig):
    wf, fr = rig.wireframe, rig.frame
    lt = wf.group("lower_teeth")
    ib = wf.ibug68
    for jaw in (0.3, 0.7, 1.0):
        p = rig.pose(controls(jaw_open=jaw))
        src = np.c_[fr.to_face(rig.rest[lt]), np.ones(len(lt))]
        m, *_ = np.linalg.lstsq(src, fr.to_face(p[lt]), rcond=None)
        assert np.abs(src @ m - fr.to_face(p[lt])).max() < 1e-4  # an affine map ...
        np.testing.assert_allclose(m[:2, 0], [1, 0], atol=1e-5)  # ... moving only down the face,
        cos = m[1, 1]  # ... foreshortened by cos(theta)
        sin = np.sqrt(1 - cos * cos)
        assert sin == pytest.approx(rig.jaw_limit * jaw * rig.config.jaw_drop / rig.config.jaw_depth_chin, rel=0.05)
        # the chin turned by the same angle: its drop is its depth x sin minus its rise on the arc
        y0 = fr.to_face(rig.rest[ib[8]])[1] - rig.config.jaw_pivot
        chin = _drop(rig, jaw)[ib[8]]
        assert chin == pytest.approx(rig.config.jaw_depth_chin * sin - y0 * (1 - cos), abs=0.01)


def test_nothing_above_the_nose_moves_with_the_jaw_and_lips(rig):
    wf, fr = rig.wireframe, rig.frame
    f0 = fr.to_face(rig.rest)
    above = f0[:, 1] <= f0[wf.ibug68[33], 1]
    above[wf.group("lower_teeth")] = False
    c = np.zeros((64, len(CONTROL_NAMES)), np.float32)
    rng = np.random.default_rng(3)
    for n in ("jaw_open", "lip_close", "lower_lip_drop"):
        c[:, CONTROL_NAMES.index(n)] = rng.uniform(0, 1, len(c))
    p = rig.pose_many(c)
    assert np.abs(p[:, above] - rig.rest[above]).max() == 0.0


def test_skin_stretch_at_full_jaw_is_bounded_on_all_six_faces(faces):
    # The stated bound.  The jaw alone: every skin triangle keeps between 0.6x and 3.5x its area,
    # at most 4:1 anisotropy; outside the lips (chin, jaw line, neck, cheeks) at most 2.5x.
    # With lip_close and lower_lip_drop at their corners: between 0.15x and 4.5x, at most 20:1
    # (tests/test_look.py); with upper_lip_raise too, down to 0.09x and at most 30:1 (obama2's
    # mouth corner with pressed, raised lips: 0.097 and 26.9 now, 0.165 and 19.3 before the jaw
    # turned; the worst triangles sit at the mouth corners, in the lips).
    for name, (_, wf, rig) in faces.items():
        skin = np.vstack([wf.layer("skin"), wf.layer("surround")])
        area, an = Q.stretch(rig.rest, rig.pose(controls(jaw_open=1.0)), skin)
        assert 0.6 <= area.min() and area.max() <= 3.5 and an.max() <= 4.0, (name, area.min(), area.max(), an.max())
        lips = np.isin(skin, wf.group("lips")).all(axis=1)
        assert area[~lips].max() <= 2.5, (name, area[~lips].max())
        for lld in (0.0, 1.0):
            for lc in (0.0, 1.0):
                for ulr in (0.0, 1.0):
                    p = rig.pose(controls(jaw_open=1.0, lower_lip_drop=lld, lip_close=lc, upper_lip_raise=ulr))
                    area, an = Q.stretch(rig.rest, p, skin)
                    lo, an_max = (0.15, 20.0) if ulr == 0 else (0.09, 30.0)
                    assert lo <= area.min() and area.max() <= 4.5, (name, lld, lc, ulr, area.min(), area.max())
                    assert an.max() <= an_max, (name, lld, lc, ulr, an.max())


def _lower_lip_mask(wf, nodes, shape) -> np.ndarray:
    """The lower lip's triangles, each shrunk to 70 % about its centroid (off the lip's edges)."""
    lip = np.r_[wf.group("lower_lip_outer"), wf.group("lower_lip_inner")]
    tris = [t for t in wf.layer("skin") if np.isin(t, lip).all()]
    m = np.zeros(shape, np.uint8)
    for t in tris:
        q = nodes[t].astype(np.float64)
        c = q.mean(axis=0)
        cv2.fillPoly(m, [np.round((c + 0.7 * (q - c)) * 4).astype(np.int32)], 1, shift=2)
    return m.astype(bool)


def _gradient_energy(img: np.ndarray, mask: np.ndarray) -> float:
    g = cv2.cvtColor(np.ascontiguousarray(img[..., :3]), cv2.COLOR_RGB2GRAY).astype(np.float32)
    gx, gy = cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1)
    return float((gx * gx + gy * gy)[mask].mean())


@pytest.mark.gl
def test_the_lower_lip_keeps_its_texture_as_the_jaw_opens(gl, faces):
    from render.offscreen import OffscreenRenderer

    for name, (img, wf, rig) in faces.items():
        shape = img.shape[:2]
        with OffscreenRenderer(img, wf) as r:
            p0 = rig.pose(controls())
            e0 = _gradient_energy(r.render(p0), _lower_lip_mask(wf, p0, shape))
            p = rig.pose(controls(jaw_open=0.8))
            e = _gradient_energy(r.render(p), _lower_lip_mask(wf, p, shape))
        assert e >= 0.7 * e0, f"{name}: lower-lip gradient energy {e / e0:.2f} of rest at jaw_open=0.8"
