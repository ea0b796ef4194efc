"""The mouth interior: what the photo shows of it, the colours to synthesize the rest, and per-frame uniforms.

Drawn by ``shaders/mouth.glsl`` on the cavity triangles, behind the skin, so
only the lips' opening shows it.  Every pixel is computed from four layers,
back to front: the cavity, the tongue and the lower teeth (which ride on the
jaw) and the upper teeth (fixed to the skull).  Each teeth layer takes the
photo's own pixels where the photo shows its mouth open (the *opening mask*,
the rest inner-lip polygon feathered outward by a pixel or two) and a
synthetic row of teeth and gums elsewhere; the photo's opening is split into
an upper part that stays with the skull and a lower part that travels with
the jaw, at the darkest row between the teeth.

Per photo (:func:`mouth_look`): the opening mask and split as a small RGB
texture over the mouth box, the colours (linear RGB) of lips, teeth and skin
measured on the photo, so a grey photo stays grey, and the rest geometry in
*mouth units* (origin at the middle of the inner lip corners, x along the eye
line and y towards the chin, both in half mouth-widths).  Per frame
(:meth:`MouthLook.frame_uniforms`): the posed-to-rest maps of the upper and
lower teeth (least squares over the rigid ``upper_teeth`` and ``lower_teeth``
node groups, so head motion and the jaw are whatever the rig did) and the
posed inner lip contours, for the shadow under the upper lip.

A frame is a smooth function of the node positions: no layer switches on.
At rest the opening shows exactly the photo.

Pressed lips (:func:`_pressed_lips`): a photo's parted lips pressed together
(``lip_close``) stretch the lip band's inner edge over the seam, and where
the photo shows teeth right under a lip, the fitted inner contour often
runs a few pixels into them (Face Mesh's on obama2: 3-6 px), so the band
carries a strip of teeth into the seam.  ``MouthLook.pressed`` is the mouth
box with each lip's band, column by column, stretched from its outer edge
over the teeth it ends in; the skin shader takes the lip band's texels from
it as far as the lips have closed (``render.mesh.MeshData.lip_press``), and
the photo's texels elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from facemap.rig import face_frame
from facemap.types import Wireframe

__all__ = ["MouthLook", "mouth_look", "LIP_POINTS"]

#: Points per inner lip contour passed to the shader (resampled from the wireframe's contour).
LIP_POINTS = 17
# Feather of the opening mask outside the rest inner-lip polygon, photo pixels.
_FEATHER = 1.5
# A column of the photo's opening lower than this (eye distances) is a closed mouth's seam.
_OPEN_MIN = 0.04
_LUMA = np.array([0.2126, 0.7152, 0.0722])
# Pressed lips: a photo whose rest opening is at least this high (eye distances) somewhere gets a
# pressed-lip texture; the band's pixels within _PRESS_EDGE of the opening that are less red than
# the lip by _PRESS_A (Lab a*, 0-255 scale: teeth) or lighter or darker by _PRESS_L (teeth; the
# opening's shadow on the lip's inner rim) are filled from the lip around them.
_PRESS_OPEN = 0.02
_PRESS_EDGE = 0.06
_PRESS_SHARE = 0.5
_PRESS_A = 6.0
_PRESS_L = 25.0


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _poly_mask(points: np.ndarray, shape: tuple[int, int], offset: np.ndarray) -> np.ndarray:
    m = np.zeros(shape, np.uint8)
    p = np.round((points - offset - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(m, [p.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=4)
    return m.astype(bool)


def _resample_weights(points: np.ndarray, n: int) -> np.ndarray:
    """(n, K) weights: ``weights @ points`` gives :func:`_resample` of ``points`` (K, 2), and of any
    moved copy of them at the same fractions along the polyline."""
    d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    s = np.linspace(0.0, d[-1], n)
    w = np.zeros((n, len(points)))
    for k, x in enumerate(s):
        j = int(np.clip(np.searchsorted(d, x, side="right") - 1, 0, len(points) - 2))
        t = (x - d[j]) / max(d[j + 1] - d[j], 1e-12)
        w[k, j], w[k, j + 1] = 1.0 - t, t
    return w


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced along a polyline's x (it runs corner to corner)."""
    d = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    s = np.linspace(0.0, d[-1], n)
    return np.stack([np.interp(s, d, points[:, 0]), np.interp(s, d, points[:, 1])], axis=1)


@dataclass(frozen=True, eq=False)
class MouthLook:
    """Per-photo data of the mouth interior.

    Attributes
    ----------
    box : (x0, y0, w, h)
        The mouth box in photo pixels that ``mask`` covers.
    mask : ndarray of shape (h, w, 4), uint8
        R: the photo's opening (255 inside the rest inner-lip polygon, feathered
        outward); G: share of the upper teeth layer (255 above the split,
        falling to 0 one pixel below it); B: share of the lower layer (255
        below the split, falling to 0 one pixel above it).  In columns where
        the photo's mouth is closed G and B are 255 and A marks the seam
        between the lips, whose photo pixels give way to the synthetic
        interior as the lips part (``u_seam_fade``).
    origin, axes, unit
        Mouth units: ``m = axes @ (p - origin) / unit`` for a rest position p
        (pixels); ``axes`` rows are the face's u (eye line) and v (to the chin).
    mid : ndarray of shape (3,)
        The rest lips' meeting line ``y = mid[0] + mid[1] x + mid[2] x^2``, mouth units.
    colours : dict of str to ndarray of shape (3,)
        Linear RGB: ``lip``, ``teeth``, ``skin``.
    pressed : ndarray of shape (h, w, 4), uint8, or None
        The mouth box (as ``box``) in sRGB RGBA with the opening and the teeth
        in the lip band's inner edge filled from the lips (see the module's
        notes); None where the photo's lips are closed at rest.
    """

    box: tuple[int, int, int, int]
    mask: np.ndarray
    origin: np.ndarray
    axes: np.ndarray
    unit: float
    mid: np.ndarray
    colours: dict
    upper_idx: np.ndarray
    lower_idx: np.ndarray
    lip_upper: np.ndarray
    lip_lower: np.ndarray
    rest_upper: np.ndarray
    rest_lower: np.ndarray
    rest_lip_upper: np.ndarray
    rest_lip_lower: np.ndarray
    pressed: np.ndarray | None = None

    def to_mouth(self, p: np.ndarray) -> np.ndarray:
        """Rest photo pixels (..., 2) -> mouth units (..., 2)."""
        return (np.asarray(p, np.float64) - self.origin) @ self.axes.T / self.unit

    def __post_init__(self) -> None:
        # per-frame work is a few small matrix products: the least-squares fits run against the
        # (fixed) rest positions, and the lips are resampled with weights fixed at rest
        for name, rest in (("_pinv_upper", self.rest_upper), ("_pinv_lower", self.rest_lower)):
            object.__setattr__(self, name, np.linalg.pinv(np.c_[rest, np.ones(len(rest))]))
        for name, poly in (("_w_upper", self.rest_lip_upper), ("_w_lower", self.rest_lip_lower)):
            object.__setattr__(self, name, _resample_weights(poly, LIP_POINTS))
        # the rest inner lips' gap at LIP_POINTS even steps from corner to corner (mouth units): the
        # shader shows synthetic teeth only where the lips have parted past it, so a closed photo's
        # seam (or the lip band a loose fit leaves between the contours) moved by a smile stays dark
        up, lo = (self.to_mouth(w @ q) for w, q in ((self._w_upper, self.rest_lip_upper),
                                                     (self._w_lower, self.rest_lip_lower)))
        xs = np.linspace(-1.0, 1.0, LIP_POINTS)
        gap = np.interp(xs, *_increasing(lo)) - np.interp(xs, *_increasing(up))
        object.__setattr__(self, "_rest_gap", np.clip(gap, 0.0, None).astype(np.float32))

    def frame_uniforms(self, nodes: np.ndarray) -> dict:
        """Uniform values for one pose (node positions (N, 2), pixels)."""
        p = np.asarray(nodes, np.float64)
        up = _to_rest(p[self.upper_idx], self._pinv_upper)
        lo = _to_rest(p[self.lower_idx], self._pinv_lower)

        # the lips in the skull's frame (the upper teeth's), mouth units: the shadow under the upper lip
        def lip(idx, weights):
            q = weights @ p[idx]
            q = q @ up[:2, :2].T + up[:2, 2]
            return self.to_mouth(q).astype(np.float32)

        return {
            # as bytes (GL's column-major order): written straight into the uniforms, nothing kept
            "u_to_rest_upper": np.ascontiguousarray(up.T, np.float32),
            "u_to_rest_lower": np.ascontiguousarray(lo.T, np.float32),
            "u_lip_upper": lip(self.lip_upper, self._w_upper),
            "u_lip_lower": lip(self.lip_lower, self._w_lower),
            "u_rest_gap": self._rest_gap,
        }


def _increasing(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of a corner-to-corner polyline (K, 2), sorted by x for ``np.interp``."""
    k = np.argsort(pts[:, 0], kind="stable")
    return pts[k, 0], pts[k, 1]


def _to_rest(posed: np.ndarray, pinv: np.ndarray) -> np.ndarray:
    """3x3 affine map posed -> rest: the inverse of the least-squares map rest -> posed.

    ``pinv`` is the pseudo-inverse of the rest points ``[x y 1]`` (K, 3), fixed at rest, so a
    frame's fit is one small matrix product; ``posed`` (K, 2) are the same points posed.
    """
    fwd = np.eye(3)
    fwd[:2, :] = (pinv @ posed).T  # posed = [x y 1] @ (pinv @ posed), x, y at rest
    return np.linalg.inv(fwd)


def mouth_look(photo_bgr: np.ndarray, wireframe: Wireframe) -> MouthLook:
    """Measure a photo's mouth for the interior shader (see the module docstring).

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    wireframe : Wireframe
        Fitted to the photo; its nodes are the rest pose.
    """
    wf = wireframe
    nodes = wf.nodes.astype(np.float64)
    h, w = photo_bgr.shape[:2]
    fr = face_frame(wf)
    up_in, lo_in = wf.group("upper_lip_inner"), wf.group("lower_lip_inner")
    up_out, lo_out = wf.group("upper_lip_outer"), wf.group("lower_lip_outer")
    opening = np.vstack([nodes[up_in], nodes[lo_in][::-1][1:-1]])
    left, right = nodes[up_in[0]], nodes[up_in[-1]]
    origin = 0.5 * (left + right)
    unit = max(0.5 * float(np.linalg.norm(right - left)), 1.0)
    axes = np.stack([fr.u, fr.v])

    # mouth box: the outer lips plus room for the jaw and the lower lip's travel
    outer = np.vstack([nodes[up_out], nodes[lo_out]])
    pad = 0.2 * fr.scale
    x0 = int(np.clip(np.floor(outer[:, 0].min() - pad), 0, w - 1))
    y0 = int(np.clip(np.floor(outer[:, 1].min() - pad), 0, h - 1))
    x1 = int(np.clip(np.ceil(outer[:, 0].max() + pad), x0 + 1, w))
    y1 = int(np.clip(np.ceil(outer[:, 1].max() + 2 * pad), y0 + 1, h))
    bw, bh = x1 - x0, y1 - y0
    off = np.array([x0, y0], np.float64)

    inside = _poly_mask(opening, (bh, bw), off)
    dist_out = cv2.distanceTransform((~inside).astype(np.uint8), cv2.DIST_L2, 3)
    r = np.clip(1.0 - dist_out / _FEATHER, 0.0, 1.0)
    r[inside] = 1.0

    # split between the upper teeth (skull) and the lower part (jaw): per column, the darkest
    # row in the lower 55 % of the opening (the gap between the rows of teeth), smoothed across x
    crop = cv2.cvtColor(photo_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(np.float64)
    crop = cv2.GaussianBlur(crop, (0, 0), 1.0)
    cols = np.flatnonzero(inside.any(axis=0))
    mid_rows = np.full(bw, np.nan)
    split = np.full(bw, np.nan)
    for c in cols:
        rows = np.flatnonzero(inside[:, c])
        top, bot = rows.min(), rows.max()
        mid_rows[c] = 0.5 * (top + bot)
        if bot - top < 3:
            split[c] = mid_rows[c]
            continue
        lo_r = int(top + 0.45 * (bot - top))
        seg = crop[lo_r:bot + 1, c]
        split[c] = lo_r + int(np.argmin(seg))
    yy = np.arange(bh, dtype=np.float64)[:, None] + 0.5
    if len(cols):
        good = np.isfinite(split)
        xs = np.arange(bw)
        split_f = np.interp(xs, xs[good], split[good])
        k = max(3, int(0.08 * bw) | 1)
        split_f = cv2.GaussianBlur(split_f.reshape(1, -1).astype(np.float64), (k, 1), 0).ravel() + 0.5
    else:
        split_f = np.full(bw, 0.5 * bh)
    g = np.clip(1.0 - (yy - split_f[None, :]), 0.0, 1.0)
    b = np.clip(1.0 - (split_f[None, :] - yy), 0.0, 1.0)
    # where the photo's mouth is closed (no opening in the column, feather included) it says
    # nothing about where the rows of teeth end: both synthetic rows may be drawn there
    height = inside.sum(axis=0)
    closed = height < max(3.0, _OPEN_MIN * fr.scale)
    g[:, closed] = 1.0
    b[:, closed] = 1.0
    seam = np.zeros_like(r)
    seam[:, closed] = 1.0
    seam *= (r > 0)
    mask = np.round(np.stack([r, g, b, seam], axis=-1) * 255).astype(np.uint8)

    # the rest meeting line of the lips, a parabola in mouth units
    mid_pts = 0.5 * (_resample(nodes[up_in], 33) + _resample(nodes[lo_in], 33))
    mm = (mid_pts - origin) @ axes.T / unit
    coef = np.polyfit(mm[:, 0], mm[:, 1], 2)[::-1]

    # colours, linear light: lips between the contours, skin around them, teeth from the photo's
    # own teeth where it shows some, else from the whites of the eyes
    def region_colour(mask_full: np.ndarray) -> np.ndarray | None:
        if not mask_full.any():
            return None
        px = photo_bgr[mask_full][:, ::-1]
        return _srgb_to_linear(np.median(px, axis=0))

    def full_mask(poly: np.ndarray) -> np.ndarray:
        return _poly_mask(poly, (h, w), np.zeros(2))

    lips_full = full_mask(np.vstack([nodes[up_out], nodes[lo_out][::-1][1:-1]])) & ~full_mask(opening)
    lip = region_colour(lips_full)
    skin_poly = np.vstack([nodes[wf.group("perioral")]])
    skin_full = full_mask(skin_poly) & ~full_mask(np.vstack([nodes[up_out], nodes[lo_out][::-1][1:-1]]))
    skin = region_colour(skin_full)
    if lip is None:
        lip = np.array([0.3, 0.12, 0.1])
    if skin is None:
        skin = lip
    teeth = None
    inside_full = full_mask(opening)
    if inside_full.sum() > max(40.0, 0.01 * fr.scale ** 2):  # a real opening, not a closed mouth's seam
        px = photo_bgr[inside_full][:, ::-1].astype(np.float64)
        lum = px @ np.array([0.299, 0.587, 0.114])
        bright = px[lum >= np.quantile(lum, 0.7)]
        cand = _srgb_to_linear(np.median(bright, axis=0))
        if float(cand @ _LUMA) > 1.5 * max(float(lip @ _LUMA), float(skin @ _LUMA)):
            teeth = cand
    if teeth is None:
        # brightness from the whites of the eyes (teeth are a little darker, and in the mouth's
        # shade), never darker than the skin; the hue a third of the skin's (real teeth are
        # ivory, not blue-white), warmed only as much as the photo has colour at all, so a grey
        # photo keeps grey teeth
        eyes = np.zeros((h, w), bool)
        for s in ("l", "r"):
            eyes |= full_mask(nodes[wf.group(f"eye_{s}_opening")])
        lum_skin = float(skin @ _LUMA)
        lum = 3.0 * lum_skin  # teeth reflect a few times what skin does
        if eyes.sum() > 20:
            px = photo_bgr[eyes][:, ::-1].astype(np.float64)
            y = px @ np.array([0.299, 0.587, 0.114])
            sclera = _srgb_to_linear(np.median(px[y >= np.quantile(y, 0.75)], axis=0))
            lum = max(lum, 0.9 * float(sclera @ _LUMA))
        tint = 0.7 + 0.3 * skin / max(lum_skin, 1e-6)
        teeth = min(lum, 0.8) * tint / float(tint @ _LUMA)
    colours = {"lip": lip.astype(np.float32), "teeth": np.clip(teeth, 0, 1).astype(np.float32),
               "skin": skin.astype(np.float32)}
    ut, lt = wf.group("upper_teeth"), wf.group("lower_teeth")
    pressed = None
    if height.max(initial=0) >= _PRESS_OPEN * fr.scale:
        lips_box = _poly_mask(np.vstack([nodes[up_out], nodes[lo_out][::-1][1:-1]]), (bh, bw), off)
        pressed = _pressed_lips(photo_bgr[y0:y1, x0:x1], inside, lips_box & ~inside, fr.scale)
    return MouthLook(box=(x0, y0, bw, bh), mask=mask, origin=origin, axes=axes, unit=unit,
                     mid=np.asarray(coef, np.float64), colours=colours, upper_idx=ut, lower_idx=lt,
                     lip_upper=up_in, lip_lower=lo_in, rest_upper=nodes[ut], rest_lower=nodes[lt],
                     rest_lip_upper=nodes[up_in], rest_lip_lower=nodes[lo_in], pressed=pressed)


def _pressed_lips(box_bgr: np.ndarray, inside: np.ndarray, band: np.ndarray, scale: float) -> np.ndarray:
    """The mouth box (h, w, 4) uint8 sRGB RGBA with each lip's own texture stretched over its teeth.

    ``inside``: the rest opening, ``band``: the lips between the outer and
    inner contours (both (h, w) bool); ``scale``: the eye distance, pixels.
    Column by column, the upper lip's band runs from its outer edge down to
    the opening; where the photo shows teeth (or the opening's shadow) in
    its inner part (``_PRESS_SHARE`` of it, at most ``_PRESS_EDGE`` eye
    distances), the band's rows are taken from the lip above them, stretched
    down to the opening, so the lip keeps its own texture; the lower lip the
    same way up.  Elsewhere the box is the photo.
    """
    from scipy.ndimage import median_filter

    h, w = inside.shape
    lab = cv2.cvtColor(box_bgr, cv2.COLOR_BGR2LAB).astype(np.float32)
    lip = np.median(lab[band], axis=0) if band.any() else lab.reshape(-1, 3).mean(axis=0)
    off_lip = (lab[..., 1] < lip[1] - _PRESS_A) | (np.abs(lab[..., 0] - lip[0]) > _PRESS_L)
    map_y = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    reach = _PRESS_EDGE * scale
    cols = np.flatnonzero(inside.any(axis=0))
    # per lip (0 upper, 1 lower), per column: (x, the band's far row, its first row at the opening,
    # its depth in rows, how many of its rows next to the opening are teeth or shadow)
    spans: dict[int, list] = {0: [], 1: []}
    for x in cols:
        rows = np.flatnonzero(inside[:, x])
        top, bot = int(rows.min()), int(rows.max())
        for j, (lip_rows, edge, sign) in enumerate(((np.flatnonzero(band[:top, x]), top, -1),
                                                    (bot + 1 + np.flatnonzero(band[bot + 1:, x]), bot + 1, 1))):
            if len(lip_rows) < 3:
                continue
            outer = int(lip_rows.max() if sign > 0 else lip_rows.min())
            depth = abs(edge - outer)
            lim = min(_PRESS_SHARE * depth, reach)
            k = 0  # from the opening outwards, the rows of teeth (or shadow) the band ends in
            while k < lim and off_lip[edge - k - 1 if sign < 0 else edge + k, x]:
                k += 1
            spans[j].append((x, outer, edge, depth, float(k)))
    for j in (0, 1):
        if not spans[j]:
            continue
        ks = np.array([sp[4] for sp in spans[j]])
        # a smooth stretch across the mouth, not a streak per column: median, then a Gaussian
        ks = median_filter(ks, size=5, mode="nearest")
        ks = cv2.GaussianBlur(ks.reshape(1, -1).astype(np.float64), (0, 0), max(1.0, 0.02 * scale),
                              borderType=cv2.BORDER_REPLICATE).ravel()
        for (x, outer, edge, depth, _), k in zip(spans[j], ks):
            if k <= 0.05:
                continue
            # band rows outer..edge sample outer..(edge - k): the lip stretched over its rows of teeth;
            # and two rows on into the opening, which the band's inner edge reaches between pixels
            sgn = 1 if edge > outer else -1
            ys = outer + sgn * np.arange(depth + 3)
            ys = ys[(ys >= 0) & (ys < h)]
            t = np.minimum(np.abs(ys - outer) / max(depth, 1), 1.0)
            map_y[ys, x] = outer + sgn * t * (depth - min(k, depth - 1))
    out = cv2.remap(box_bgr, np.repeat(np.arange(w, dtype=np.float32)[None, :], h, axis=0), map_y,
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    rgba = np.empty((h, w, 4), np.uint8)
    rgba[..., :3] = out[..., ::-1]
    rgba[..., 3] = 255
    return rgba
