"""Lids that close like lids: the upper-lid band with its lash line slides down over the eyeball
nearly rigidly, the stretch goes into the crease skin below the crease row (the brows' hair above
it stays), the closed lid keeps the
photo's detail (no smear), the lash line ends dark at the lower lid, nothing above the brows moves.

The measures (``lid_figures``) are also printed per face by ``python tests/test_lids.py``.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, controls
from facemap.rig import Rig, _corner_controls
from facemap.types import signed_areas

from _faces import shared_faces

SIDES = ("l", "r")


def _poly_mask(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(points * 4).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=2)
    return m.astype(bool)


def _luma(img: np.ndarray) -> np.ndarray:
    return img[..., :3].astype(np.float64) @ np.array([0.299, 0.587, 0.114])


def _grad(lum: np.ndarray) -> np.ndarray:
    gx = cv2.Sobel(lum, cv2.CV_64F, 1, 0, ksize=3)
    gy = cv2.Sobel(lum, cv2.CV_64F, 0, 1, ksize=3)
    return np.hypot(gx, gy)


def lid_rows(wf, side: str):
    """(edge, lower, row2): the upper lid edge, the lower lid (same order), the second lid row."""
    up = wf.group(f"eye_{side}_upper_lid")
    lo = wf.group(f"eye_{side}_lower_lid")[::-1]
    return up, lo, wf.group(f"eye_{side}_upper_lid_row2")


def band_height_ratio(rig: Rig, posed: np.ndarray, side: str) -> np.ndarray:
    """Height (along the face's v axis) of the band between the lid edge and the second row,
    posed over rest, per second-row node."""
    up, _, row2 = lid_rows(rig.wireframe, side)
    v = rig.frame.v
    h0 = (rig.rest[up[1:-1]] - rig.rest[row2]) @ v
    h1 = (posed[up[1:-1]] - posed[row2]) @ v
    return h1 / h0


def _eye_height(rig: Rig, side: str) -> float:
    up, lo, _ = lid_rows(rig.wireframe, side)
    return float(np.mean((rig.rest[lo[1:-1]] - rig.rest[up[1:-1]]) @ rig.frame.v))


def detail_ratio(rig: Rig, open_: np.ndarray, closed: np.ndarray, side: str) -> float:
    """Fine detail (mean absolute high-pass of the luma, sigma 1 px) of the closed lid over the rest
    eye opening, relative to the open lid skin's (the strip one eye height tall above the rest lid
    edge, in the open frame).  Stretched skin loses its fine detail: a smear tends to 0."""
    wf = rig.wireframe
    up, lo, _ = lid_rows(wf, side)
    shape = open_.shape[:2]
    opening = _poly_mask(rig.rest[np.r_[up, lo[::-1][1:-1]]], shape)
    eh = _eye_height(rig, side)
    skin = _poly_mask(np.r_[rig.rest[up], (rig.rest[up] - eh * rig.frame.v)[::-1]], shape)

    def fine(img):
        lum = _luma(img)
        return np.abs(lum - cv2.GaussianBlur(lum, (0, 0), 1.0))

    return float(fine(closed)[opening].mean() / fine(open_)[skin].mean())


def lash_profile(rig: Rig, frame: np.ndarray, posed: np.ndarray, side: str, span: float = 1.0):
    """Mean luma across the middle of the eye as a function of the offset (pixels, along v) from
    the posed upper lid edge, offsets -span*eh .. +0.5*eh; (offsets, luma)."""
    wf = rig.wireframe
    up, _, _ = lid_rows(wf, side)
    eh = _eye_height(rig, side)
    lum = _luma(frame).astype(np.float32)
    v = rig.frame.v
    edge = posed[up]
    d = np.linspace(0.2, 0.8, 25)  # along the edge polyline, the middle of the eye
    seg = np.r_[0, np.cumsum(np.linalg.norm(np.diff(edge, axis=0), axis=1))]
    px = np.interp(d * seg[-1], seg, edge[:, 0])
    py = np.interp(d * seg[-1], seg, edge[:, 1])
    offs = np.arange(-span * eh, 0.5 * eh, 0.5)
    mx = (px[None] + offs[:, None] * v[0]).astype(np.float32)
    my = (py[None] + offs[:, None] * v[1]).astype(np.float32)
    samp = cv2.remap(lum, mx, my, cv2.INTER_LINEAR)
    return offs, samp.mean(axis=1)


def lash_line(rig: Rig, open_: np.ndarray, closed: np.ndarray, side: str) -> dict:
    """The lash line at blink=1: where the darkest row of the closed lid lies (offset from the
    closed edge, which lies on the lower lid, in eye heights; negative is above) and its
    darkness (the open lid skin's luma minus the darkest row's) over the open lid's darkest row
    just above the edge: 1 keeps the photo's lash line as dark, a smeared one fades."""
    eh = _eye_height(rig, side)
    posed = rig.pose(controls(**{f"blink_{side}": 1.0}))
    o1, p1 = lash_profile(rig, closed, posed, side)
    o0, p0 = lash_profile(rig, open_, rig.rest, side)
    k = int(np.argmin(p1))
    skin = np.median(p0[o0 < -0.5 * eh])  # the open lid's skin: the reference for both
    c0 = skin - p0[(o0 >= -0.5 * eh) & (o0 <= 0.0)].min()
    c1 = skin - p1[(o1 >= -0.5 * eh) & (o1 <= 0.1 * eh)].min()
    return {"offset": float(o1[k] / eh), "contrast": float(c1 / max(c0, 1e-6))}


def above_brows_change(rig: Rig, open_: np.ndarray, closed: np.ndarray) -> float:
    """Mean absolute change (0-255) of the pixels above both brows (the brow polylines shifted up
    by a tenth of the eye distance, up to the top of the forehead)."""
    wf = rig.wireframe
    shape = open_.shape[:2]
    m = np.zeros(shape, bool)
    for side in SIDES:
        brow = rig.rest[wf.group(f"brow_{side}")] - 0.1 * rig.frame.scale * rig.frame.v
        top = brow - 0.8 * rig.frame.scale * rig.frame.v
        m |= _poly_mask(np.r_[brow, top[::-1]], shape)
    d = np.abs(open_[..., :3].astype(np.float64) - closed[..., :3].astype(np.float64)).mean(axis=2)
    return float(d[m].mean())


def lid_figures(photo: np.ndarray, wf, rig: Rig | None = None, context=None) -> dict:
    """The lid measures of one face at blink=1 (both eyes), worst eye."""
    from render.offscreen import OffscreenRenderer

    rig = rig or Rig(wf)
    closed_pose = rig.pose(controls(blink_l=1.0, blink_r=1.0))
    with OffscreenRenderer(photo, wf, context=context) as r:
        open_ = r.render(rig.pose(controls())).copy()
        closed = r.render(closed_pose).copy()
    out = {"band": [], "detail": [], "lash_offset": [], "lash_contrast": []}
    for side in SIDES:
        out["band"].append(band_height_ratio(rig, closed_pose, side))
        out["detail"].append(detail_ratio(rig, open_, closed, side))
        ll = lash_line(rig, open_, closed, side)
        out["lash_offset"].append(ll["offset"])
        out["lash_contrast"].append(ll["contrast"])
    band = np.concatenate(out["band"])
    return {
        "band_min": float(band.min()), "band_max": float(band.max()),
        "detail": float(min(out["detail"])),
        "lash_offset": float(min(out["lash_offset"])),
        "lash_contrast": float(min(out["lash_contrast"])),
        "above_brows": above_brows_change(rig, open_, closed),
    }


# ---------------------------------------------------------------------------------------- tests


@pytest.fixture(scope="module")
def faces(astronaut):
    """{name: (photo, wireframe, rig)}: the development faces fitted, and the bundled astronaut
    with the template placed on it."""
    from facemap.mapping.fitting import fit
    from facemap.wireframe import retile_surround

    out = {"astronaut-placed": (astronaut[0], astronaut[1], Rig(astronaut[1]))}
    try:
        shared = shared_faces()
    except pytest.skip.Exception:
        shared = []
    for name, img, _ in shared:
        f = fit(img)
        h, w = img.shape[:2]
        wf = retile_surround(f.wireframe, w, h)
        out[name.split(":")[-1].removesuffix(".jpg")] = (img, wf, Rig(wf))
    return out


NAMES = ["astronaut-placed", "obama", "biden2", "grace_hopper", "biden", "obama2", "astronaut"]


def _face(faces, name):
    if name not in faces:
        pytest.skip(f"test data missing: {name}: development faces not available (tests/data)")
    return faces[name]


@pytest.mark.parametrize("name", NAMES)
def test_lash_band_slides_down_keeping_its_height(faces, name):
    _, wf, rig = _face(faces, name)
    for b in (0.5, 1.0):
        for side in SIDES:
            r = band_height_ratio(rig, rig.pose(controls(**{f"blink_{side}": b})), side)
            assert np.all(np.abs(r - 1.0) < 0.15), f"{name} {side} blink={b}: band height ratio {r.round(3)}"


def test_lash_band_travels_with_the_edge_and_the_crease_row_stays(faces):
    _, wf, rig = faces["astronaut-placed"]
    for side in SIDES:
        up, _, row2 = lid_rows(wf, side)
        closed = rig.pose(controls(**{f"blink_{side}": 1.0}))
        edge = np.linalg.norm(closed[up[1:-1]] - rig.rest[up[1:-1]], axis=1)
        r2 = np.linalg.norm(closed[row2] - rig.rest[row2], axis=1)
        assert np.all(r2 / edge > 0.85), r2 / edge
        # the crease row stays: above it lies the brows' hair, which a moving crease row would drag
        # onto the closed lid (tests/test_glasses.py measures that texture)
        row3 = wf.group(f"eye_{side}_upper_lid_row3")
        r3 = np.linalg.norm(closed[row3] - rig.rest[row3], axis=1)
        assert np.all(r3 < 1e-3 * edge), r3 / edge
        # the lower lid rises a little
        _, lo, _ = lid_rows(wf, side)
        rise = -(closed[lo[1:-1]] - rig.rest[lo[1:-1]]) @ rig.frame.v
        assert np.all(rise > 0) and np.all(rise < 0.35 * (edge + rise))


@pytest.mark.gl
@pytest.mark.parametrize("name", NAMES)
def test_closed_lid_is_not_a_smear(gl, faces, name):
    photo, wf, rig = _face(faces, name)
    f = lid_figures(photo, wf, rig, context=gl)
    assert f["detail"] >= 0.5, f"{name}: closed lid keeps {f['detail']:.2f} of the open lid skin's detail"


@pytest.mark.gl
@pytest.mark.parametrize("name", NAMES)
def test_lash_line_ends_dark_at_the_lower_lid(gl, faces, name):
    photo, wf, rig = _face(faces, name)
    f = lid_figures(photo, wf, rig, context=gl)
    assert -0.4 <= f["lash_offset"] <= 0.15, f"{name}: darkest lid row {f['lash_offset']:.2f} eye heights from the edge"
    assert f["lash_contrast"] >= 0.5, f"{name}: lash line contrast {f['lash_contrast']:.2f} of the open eye's"


@pytest.mark.gl
@pytest.mark.parametrize("name", NAMES)
def test_nothing_above_the_brows_moves_in_a_blink(gl, faces, name):
    photo, wf, rig = _face(faces, name)
    f = lid_figures(photo, wf, rig, context=gl)
    assert f["above_brows"] < 0.5, f"{name}: above the brows changes by {f['above_brows']:.2f}/255"
    brows = np.r_[wf.group("brow_l"), wf.group("brow_r"), wf.group("forehead")]
    p = rig.pose(controls(blink_l=1.0, blink_r=1.0))
    np.testing.assert_array_equal(p[brows], rig.rest[brows])


@pytest.mark.parametrize("name", NAMES)
def test_no_skin_triangle_folds_as_the_lids_close(faces, name):
    _, wf, rig = _face(faces, name)
    # blink in steps, with every corner of the other controls that touch the eyes' surroundings
    base = _corner_controls([], ["smile", "head_roll", "head_dx", "head_dy", "jaw_open"])
    t = np.concatenate([wf.layers["skin"], wf.layers["surround"]])
    tris = wf.triangles[t]
    # the triangles a blink moves (the rest of the face is the other controls' business)
    moved = np.any(rig.pose(controls(blink_l=1.0, blink_r=1.0)) != rig.rest, axis=1)
    tris = tris[moved[tris].any(axis=1)]
    assert len(tris) > 40
    a0 = signed_areas(rig.rest, tris)
    for bl in np.linspace(0.0, 1.0, 6):
        for br in (0.0, bl, 1.0):
            c = base.copy()
            c[:, CONTROL_NAMES.index("blink_l")] = bl
            c[:, CONTROL_NAMES.index("blink_r")] = br
            p = rig.pose_many(c).astype(np.float64)
            a, b, cc = p[:, tris[:, 0]], p[:, tris[:, 1]], p[:, tris[:, 2]]
            area = 0.5 * ((b[..., 0] - a[..., 0]) * (cc[..., 1] - a[..., 1])
                          - (b[..., 1] - a[..., 1]) * (cc[..., 0] - a[..., 0]))
            r = (area / a0).min()
            assert r > 0.2, f"{name}: a skin triangle folds (area ratio {r:.3f}) at blink {bl}, {br}"


if __name__ == "__main__":  # per-face figures
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from facemap.mapping.fitting import fit
    from facemap.wireframe import retile_surround

    for name, img, _ in shared_faces():
        f = fit(img)
        h, w = img.shape[:2]
        wf = retile_surround(f.wireframe, w, h)
        fig = lid_figures(img, wf)
        print(f"{name:<26}" + "  ".join(f"{k}={v:.3f}" for k, v in fig.items()))
