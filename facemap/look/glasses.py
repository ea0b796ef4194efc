"""Glasses found in the photo, so the rig keeps their frame rigid.

A frame is thin, continuous and crosses places where a face has no
horizontal edge of its own: the bridge over the nose between the eyes, and
the lower rims across the cheeks well below the lower lids.  The photo is
resampled into the face's own axes (:func:`facemap.rig.face_frame`, 100
pixels per eye distance), the vertical gradient is taken there, and in each
of three bands (the bridge, each lower rim) the strongest left-to-right
path is traced by dynamic programming (one pixel of slope per column, as a
frame's curve allows).  A frame shows as a path whose *weakest* stretch
(its 20th percentile) is still strong, relative to the eyes' own edges (90th
percentile of the gradient inside the eye openings, floored so a blurred
photo does not inflate everything).  Both the bridge and both lower rims
must hold: a nose root's crease or a cut-out face's border crosses the
bridge band but leaves the cheeks bare, and eye bags and cheek shadows are
weaker or broken.

What is found goes into the wireframe as the node group ``glasses``
(:func:`with_glasses`): the skin nodes the frame covers, from its top rim
(traced the same way between the lids and the brows' top) to its lower rim
and out past the eyes' outer corners, and every node of a triangle the
frame's outline crosses.  The rig (:class:`facemap.rig.RigConfig`,
``rigid_glasses``) keeps those nodes on the head's rigid motion; a rig's cache
key holds the wireframe's groups, so a stored rig never mixes the two.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import cv2
import numpy as np

from ..rig import face_frame
from ..types import Wireframe

__all__ = ["GlassesConfig", "Glasses", "detect_glasses", "glasses_nodes", "with_glasses", "GROUP", "OPAQUE_GROUP"]

#: The wireframe group holding the nodes a frame covers.
GROUP = "glasses"
#: Present (the eyes' nodes) where the lenses are dark: nothing behind them shows, so nothing there moves.
OPAQUE_GROUP = "glasses_opaque"
_K = 100.0  # canonical pixels per eye distance
_W, _H = 220, 140  # canonical canvas: u in [-1.1, 1.1], v in [-0.7, 0.7]
_OX, _OY = 110, 70


@dataclass(frozen=True)
class GlassesConfig:
    """Thresholds of :func:`detect_glasses` and the frame's assumed shape.

    Attributes
    ----------
    bridge_min : float
        Least 20th-percentile gradient along the bridge's path, relative to the eyes' edges.
    rim_min : float
        The same for each lower rim.
    outer : float
        How far the frame reaches from the midline (inter-ocular units; the
        outer eye corners are at 0.5): rims sit beyond the eyes' corners.
    margin : float
        Rim thickness allowance around the traced outline, inter-ocular units.
    opaque_max : float
        Lenses are dark (sunglasses) where the brightest tenth of each eye's
        box (the whites, on a bare eye) is below this share of the nose's
        median grey level, in (0, 1).
    """

    bridge_min: float = 0.33
    rim_min: float = 0.21
    outer: float = 0.78
    margin: float = 0.03
    opaque_max: float = 0.45

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise ValueError(f"GlassesConfig.{f.name} must be a finite number >= 0, got {v!r}")
        if not 0.5 <= self.outer <= 1.2:
            raise ValueError(f"GlassesConfig.outer must be in [0.5, 1.2] inter-ocular units, got {self.outer}")
        if not 0.0 < self.opaque_max < 1.0:
            raise ValueError(f"GlassesConfig.opaque_max must be in (0, 1), got {self.opaque_max}")
        if self.margin > 0.15:
            raise ValueError(f"GlassesConfig.margin must be in [0, 0.15] inter-ocular units, got {self.margin}")


@dataclass(frozen=True)
class Glasses:
    """What :func:`detect_glasses` measured.

    Attributes
    ----------
    found : bool
        A frame is there.
    bridge, rim_l, rim_r : float
        The paths' strengths (20th percentile, relative to the eyes' edges).
    opaque : bool
        The lenses are dark: the eyes behind them do not show.
    outline : ndarray of shape (2, M, 2), float64
        Per lens (image-left first) a closed outline in face units (u, v):
        the top rim left to right, then the lower rim back.
    """

    found: bool
    bridge: float
    rim_l: float
    rim_r: float
    outline: np.ndarray
    opaque: bool = False


def _canonical(photo_bgr: np.ndarray, wf: Wireframe) -> np.ndarray:
    """The photo's grey levels (H, W) float32 resampled on the face's axes, _K pixels per eye distance."""
    fr = face_frame(wf)
    a = np.zeros((2, 3))
    a[:, 0] = fr.scale / _K * fr.u
    a[:, 1] = fr.scale / _K * fr.v
    a[:, 2] = fr.origin - a[:, 0] * _OX - a[:, 1] * _OY
    grey = cv2.cvtColor(np.ascontiguousarray(photo_bgr), cv2.COLOR_BGR2GRAY).astype(np.float32)
    out = cv2.warpAffine(grey, a, (_W, _H), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                         borderMode=cv2.BORDER_REPLICATE)
    return cv2.GaussianBlur(out, (0, 0), 1.2)


def _best_path(r: np.ndarray) -> np.ndarray:
    """Row per column (W,) of the left-to-right path through ``r`` (H, W) with the largest sum, slope <= 1."""
    h, w = r.shape
    acc = r[:, 0].astype(np.float64).copy()
    back = np.zeros((h, w), np.int64)
    for x in range(1, w):
        cand = np.stack([np.r_[-np.inf, acc[:-1]], acc, np.r_[acc[1:], -np.inf]])
        k = cand.argmax(axis=0)
        back[:, x] = k - 1
        acc = cand[k, np.arange(h)] + r[:, x]
    y = np.empty(w, np.int64)
    y[-1] = int(acc.argmax())
    for x in range(w - 1, 0, -1):
        y[x - 1] = y[x] + back[y[x], x]
    return y


def _cols(u0: float, u1: float) -> tuple[int, int]:
    return int(round(_OX + _K * u0)), int(round(_OX + _K * u1))


def _rows(v0: float, v1: float) -> tuple[int, int]:
    return max(int(round(_OY + _K * v0)), 0), min(int(round(_OY + _K * v1)), _H)


def detect_glasses(photo_bgr: np.ndarray, wireframe: Wireframe, config: GlassesConfig | None = None) -> Glasses:
    """Look for a glasses frame on the fitted face.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    wireframe : Wireframe
        Fitted to the photo (its rest nodes place the eyes and brows).
    config : GlassesConfig, optional

    Returns
    -------
    Glasses
    """
    cfg = config or GlassesConfig()
    g = _canonical(photo_bgr, wireframe)
    gy = np.abs(cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3))
    gx = np.abs(cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3))
    f = face_frame(wireframe).to_face(wireframe.nodes)
    eye = np.zeros(g.shape, bool)
    eye_boxes = []
    for s in ("l", "r"):
        q = f[wireframe.group(f"eye_{s}_opening")] * _K + (_OX, _OY)
        (x0, y0), (x1, y1) = np.clip(q.min(0), 0, None).astype(int), q.max(0).astype(int)
        eye_boxes.append((slice(y0, y1 + 1), slice(x0, x1 + 1)))
        eye[eye_boxes[-1]] = True
    # the eyes' own edges set the scale; the floor (Sobel units, ~15 grey levels per pixel) keeps a
    # blurred or dark-lensed photo's faint eyes from making every crease look strong
    norm = max(float(np.percentile((gx + gy)[eye], 90)) if eye.any() else 0.0, 60.0)
    r = gy / norm
    lids = np.r_[wireframe.group("eye_l_lower_lid"), wireframe.group("eye_r_lower_lid")]
    v_low = float(f[lids, 1].max())
    upper = np.r_[wireframe.group("eye_l_upper_lid_row2"), wireframe.group("eye_r_upper_lid_row2")]
    v_lid_top = float(f[upper, 1].min())
    brows = np.r_[wireframe.group("brow_l_upper"), wireframe.group("brow_r_upper")] \
        if "brow_l_upper" in wireframe.groups else np.r_[wireframe.group("brow_l"), wireframe.group("brow_r")]
    v_brow_top = float(f[brows, 1].min())

    def trace(u0: float, u1: float, v0: float, v1: float) -> tuple[float, np.ndarray, np.ndarray]:
        (c0, c1), (r0, r1) = _cols(u0, u1), _rows(v0, v1)
        r1 = max(r1, min(r0 + 3, _H))  # a face whose features crowd the band still has one to search
        r0 = min(r0, r1 - 3)
        y = _best_path(r[r0:r1, c0:c1])
        strength = r[r0 + y, np.arange(c0, c1)]
        return float(np.percentile(strength, 20)), np.arange(c0, c1), r0 + y

    # the bridge: over the nose between the inner eye corners, from above the brows' inner ends
    # down to just below the eye line
    bridge, _, _ = trace(-0.1, 0.1, -0.25, 0.08)
    outline, rims = [], []
    for u0, u1 in ((-0.5, -0.2), (0.2, 0.5)):
        # the lower rim: across the cheek, clear of the lower lid and the bags just under it
        rim, rc, rr = trace(u0, u1, v_low + 0.1, 0.45)
        rims.append(rim)
        # the top rim (or where the brows hide it): the strongest line between the lids and the brows' top
        _, tc, tr = trace(u0, u1, v_brow_top + 0.02, v_lid_top - 0.01)
        # the rims' extreme rows, robust to a few columns where the path strays onto a brow or a crease
        v_bot = float((np.percentile(rr, 90) - _OY) / _K)
        v_top = float((np.percentile(tr, 10) - _OY) / _K)
        inner, outer = (u1, u0) if u0 < 0 else (u0, u1)
        side = np.sign(u0)
        u_in, u_out = side * 0.04, side * cfg.outer
        top = np.array([[u_in, v_top], [(tc[0] - _OX) / _K, v_top], [(tc[-1] - _OX) / _K, v_top], [u_out, v_top]])
        bot = np.c_[(rc - _OX) / _K, np.full(len(rc), v_bot)]
        bot = np.r_[[[u_in, v_bot]], bot, [[u_out, v_bot]]]
        poly = np.r_[top[np.argsort(top[:, 0])], bot[np.argsort(-bot[:, 0])]]
        outline.append(_resample(poly, 24))
    found = bridge >= cfg.bridge_min and min(rims) >= cfg.rim_min
    # dark lenses: no bright whites in either eye's box, against the skin of the nose's back
    (c0, c1), (r0, r1) = _cols(-0.05, 0.05), _rows(0.3, 0.5)
    skin = float(np.median(g[r0:r1, c0:c1]))
    whites = [float(np.percentile(g[box], 90)) for box in eye_boxes]
    opaque = found and max(whites) < cfg.opaque_max * max(skin, 1.0)
    return Glasses(bool(found), bridge, rims[0], rims[1], np.stack(outline), bool(opaque))


def _resample(poly: np.ndarray, n: int) -> np.ndarray:
    """A closed polygon (K, 2) as n points evenly spaced along its perimeter."""
    closed = np.r_[poly, poly[:1]]
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    t = np.r_[0.0, np.cumsum(seg)]
    s = np.linspace(0.0, t[-1], n, endpoint=False)
    return np.c_[np.interp(s, t, closed[:, 0]), np.interp(s, t, closed[:, 1])]


def glasses_nodes(wireframe: Wireframe, glasses: Glasses, config: GlassesConfig | None = None) -> np.ndarray:
    """Skin nodes (K,) int32 a frame covers: inside its outline (grown by the margin) or on a triangle it crosses."""
    cfg = config or GlassesConfig()
    fr = face_frame(wireframe)
    f = fr.to_face(wireframe.nodes)
    skin = np.zeros(wireframe.n_nodes, bool)
    tris = wireframe.triangles[np.concatenate([wireframe.layers["skin"], wireframe.layers["surround"]])
                               if "surround" in wireframe.layers else wireframe.layers["skin"]]
    skin[tris.ravel()] = True
    out = np.zeros(wireframe.n_nodes, bool)
    for poly in glasses.outline:
        lo, hi = poly.min(axis=0) - cfg.margin, poly.max(axis=0) + cfg.margin
        out |= np.all((f >= lo) & (f <= hi), axis=1)
        # the outline's box, its edge sampled at and beside the rims: every triangle holding one of
        # those points has all its nodes in the group, so no rim pixel lies on a moving triangle
        xs = np.linspace(lo[0], hi[0], 60)
        ys = np.linspace(lo[1], hi[1], 30)
        edge = np.r_[np.c_[xs, np.full(60, lo[1])], np.c_[xs, np.full(60, hi[1])],
                     np.c_[np.full(30, lo[0]), ys], np.c_[np.full(30, hi[0]), ys]]
        out[np.unique(tris[_containing(f, tris, edge)])] = True
    # the bridge between the lenses
    lo = np.array([-0.06, glasses.outline[:, :, 1].min() - cfg.margin])
    hi = np.array([0.06, lo[1] + 0.12])
    out |= np.all((f >= lo) & (f <= hi), axis=1)
    return np.flatnonzero(out & skin).astype(np.int32)


def _containing(p: np.ndarray, tris: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Indices into ``tris`` (M, 3) of triangles holding any of the points ``q`` (Q, 2)."""
    a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
    v0, v1 = b - a, c - a
    den = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    den = np.where(np.abs(den) < 1e-12, 1e-12, den)
    d = q[:, None, :] - a[None]
    s = (d[..., 0] * v1[:, 1] - d[..., 1] * v1[:, 0]) / den
    t = (v0[:, 0] * d[..., 1] - v0[:, 1] * d[..., 0]) / den
    inside = (s >= 0) & (t >= 0) & (s + t <= 1)
    return np.flatnonzero(inside.any(axis=0))


def with_glasses(photo_bgr: np.ndarray, wireframe: Wireframe, config: GlassesConfig | None = None) -> Wireframe:
    """``wireframe`` with the group ``glasses`` where the photo shows a frame; itself (unchanged) otherwise.

    Dark lenses add the group ``glasses_opaque``: the lids' and the eyeballs'
    nodes behind them, which the rig then holds too (a blink or a look there
    would only smear the lenses' reflections).
    """
    if GROUP in wireframe.groups:
        return wireframe
    try:
        g = detect_glasses(photo_bgr, wireframe, config)
    except KeyError:  # a wireframe without the eye groups: nothing to keep rigid
        return wireframe
    if not g.found:
        return wireframe
    nodes = glasses_nodes(wireframe, g, config)
    if not len(nodes):
        return wireframe
    groups = {**wireframe.groups, GROUP: nodes}
    if g.opaque:
        eyes = [wireframe.group(f"eye_{s}_{part}") for s in ("l", "r")
                for part in ("upper_lid", "lower_lid", "upper_lid_row2")]
        eyes += [np.unique(wireframe.layer(f"eyeball_{s}")) for s in ("l", "r")]
        groups[OPAQUE_GROUP] = np.unique(np.concatenate(eyes)).astype(np.int32)
    return Wireframe(wireframe.nodes, wireframe.triangles, wireframe.layers, groups, wireframe.ibug68)
