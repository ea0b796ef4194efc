"""Measures of how a posed face looks: mouth regions, lip-seam leaks, continuity, skin stretch.

Used by ``bench/look.py`` and the look tests, so the figures the note quotes
and the bounds the tests hold are computed by the same code.  Images are
(H, W, 3 or 4) uint8 renders of one photo at the photo's own size; regions are
boolean masks of shape (H, W) built from the *rest* wireframe (the photo's
own mouth), so a region means the same pixels in every pose.
"""

from __future__ import annotations

import cv2
import numpy as np

from .types import Wireframe, signed_areas

__all__ = ["interior_pixels", "polygon_mask", "upper_teeth_mask", "mouth_box_mask", "mean_abs_diff", "dark_fraction",
           "stretch", "mouth_opening"]


def polygon_mask(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool: pixel centres inside the polygon ``points`` (K, 2), image pixels."""
    m = np.zeros(shape, np.uint8)
    shift = 4
    p = np.round((np.asarray(points, np.float64) - 0.5) * (1 << shift)).astype(np.int32)
    cv2.fillPoly(m, [p.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=shift)
    return m.astype(bool)


def mouth_opening(wireframe: Wireframe) -> float:
    """Area of the rest inner-lip opening (iBUG 60-67), in squared inter-ocular distances."""
    p = wireframe.ibug_points().astype(np.float64)
    q = p[60:68]
    area = 0.5 * abs(np.dot(q[:, 0], np.roll(q[:, 1], -1)) - np.dot(q[:, 1], np.roll(q[:, 0], -1)))
    iod = float(np.linalg.norm(p[45] - p[36]))
    return area / iod**2


def upper_teeth_mask(wireframe: Wireframe, shape: tuple[int, int]) -> np.ndarray:
    """The upper half of the photo's inner-lip opening (iBUG 60-67), where a smile shows the upper teeth.

    Bounded above by the upper inner lip (60-64) and below by the midline
    between it and the lower inner lip (64-67, 60).
    """
    p = wireframe.ibug_points().astype(np.float64)
    upper = p[[60, 61, 62, 63, 64]]
    lower = p[[60, 67, 66, 65, 64]]
    mid = 0.5 * (upper + lower)
    return polygon_mask(np.vstack([upper, mid[::-1][1:-1]]), shape)


def mouth_box_mask(wireframe: Wireframe, shape: tuple[int, int], *, pad: float = 0.1) -> np.ndarray:
    """The bounding box of the outer lips (iBUG 48-59) grown by ``pad`` inter-ocular distances."""
    p = wireframe.ibug_points().astype(np.float64)
    iod = float(np.linalg.norm(p[45] - p[36]))
    lo = np.floor(p[48:60].min(axis=0) - pad * iod).astype(int)
    hi = np.ceil(p[48:60].max(axis=0) + pad * iod).astype(int)
    m = np.zeros(shape, bool)
    m[max(lo[1], 0):max(hi[1], 0), max(lo[0], 0):max(hi[0], 0)] = True
    return m


def mean_abs_diff(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Mean absolute difference of the RGB channels over ``mask``, in 0-255 units."""
    d = np.abs(a[..., :3].astype(np.float64) - b[..., :3].astype(np.float64))
    return float(d[mask].mean()) if mask.any() else 0.0


def _luma(img: np.ndarray) -> np.ndarray:
    x = img[..., :3].astype(np.float64)
    return 0.299 * x[..., 0] + 0.587 * x[..., 1] + 0.114 * x[..., 2]


def dark_fraction(frame_rgb: np.ndarray, photo_rgb: np.ndarray, mask: np.ndarray, *, ratio: float = 0.6) -> float:
    """Share of ``mask``'s pixels whose luma is below ``ratio`` times the photo's there (a leak of the cavity)."""
    if not mask.any():
        return 0.0
    f, p = _luma(frame_rgb), _luma(photo_rgb)
    return float(np.mean(f[mask] < ratio * p[mask]))


def stretch(rest: np.ndarray, posed: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-triangle area ratio (posed / rest) and anisotropy (ratio of the affine map's singular values, >= 1).

    Parameters
    ----------
    rest, posed : ndarray of shape (N, 2)
    triangles : ndarray of shape (M, 3)

    Returns
    -------
    area_ratio, anisotropy : ndarray of shape (M,)
    """
    r = np.asarray(rest, np.float64)
    q = np.asarray(posed, np.float64)
    t = np.asarray(triangles)
    e_r = np.stack([r[t[:, 1]] - r[t[:, 0]], r[t[:, 2]] - r[t[:, 0]]], axis=-1)  # (M, 2, 2) columns = edges
    e_q = np.stack([q[t[:, 1]] - q[t[:, 0]], q[t[:, 2]] - q[t[:, 0]]], axis=-1)
    a = e_q @ np.linalg.inv(e_r)
    s = np.linalg.svd(a, compute_uv=False)
    area = signed_areas(q, t) / signed_areas(r, t)
    return area, s[:, 0] / np.maximum(s[:, 1], 1e-12)


def interior_pixels(renderer, nodes: np.ndarray) -> np.ndarray:
    """(H, W) bool: where the mouth interior shows in a frame, from two renders with flat probes.

    ``renderer`` is a :class:`render.offscreen.OffscreenRenderer`.
    """
    a = renderer.render(nodes, interior_probe=(1.0, 0.0, 0.0)).copy()
    b = renderer.render(nodes, interior_probe=(0.0, 1.0, 0.0))
    return np.any(a[..., :3] != b[..., :3], axis=-1)
