"""Finishing a fit: lip contours as curves through their landmarks, and no folded triangle.

The lip contours of the wireframe carry several nodes between two iBUG
landmarks (``scripts/make_wireframe.py``).  A thin-plate spline or the
registration field places those in-between nodes only approximately; here
they are put back on a closed Catmull-Rom curve through the contour's
landmark nodes, at the same fractions of each landmark-to-landmark span as in
the template, so the lips the viewer sees are smooth curves through the
detected landmarks.  Then any skin triangle the fit folded (thin triangles
beside the mouth corners can flip on an unusual mouth) is unfolded by moving
its non-landmark nodes towards the mean of their neighbours.

References
----------
E. Catmull and R. Rom, "A class of local interpolating splines", in Computer
Aided Geometric Design, 1974.
"""

from __future__ import annotations

import numpy as np

from ..types import Wireframe, signed_areas

__all__ = ["curve_lips", "unfold"]


def _catmull_rom_closed(keys: np.ndarray, per: int) -> np.ndarray:
    """``per`` points between consecutive keys (K, 2) of a closed curve, keys kept: (K * (per + 1), 2)."""
    k = len(keys)
    out = np.empty((k * (per + 1), 2))
    t = np.arange(per + 1) / (per + 1)
    t2, t3 = t * t, t * t * t
    for i in range(k):
        p0, p1, p2, p3 = keys[(i - 1) % k], keys[i], keys[(i + 1) % k], keys[(i + 2) % k]
        out[i * (per + 1):(i + 1) * (per + 1)] = 0.5 * (
            2.0 * p1 + np.outer(t, p2 - p0) + np.outer(t2, 2 * p0 - 5 * p1 + 4 * p2 - p3)
            + np.outer(t3, -p0 + 3 * p1 - 3 * p2 + p3))
    return out


def curve_lips(nodes: np.ndarray, wireframe: Wireframe) -> np.ndarray:
    """Lip contour nodes (``mouth_opening`` and the outer lips) moved onto a curve through their landmarks.

    Parameters
    ----------
    nodes : ndarray of shape (N, 2)
        Fitted node positions, pixels.
    wireframe : Wireframe
        Gives the contours (groups ``mouth_opening``, ``upper_lip_outer``,
        ``lower_lip_outer``) and the iBUG nodes on them.

    Returns
    -------
    ndarray of shape (N, 2), float64
        A copy with the in-between lip nodes replaced.
    """
    out = np.asarray(nodes, dtype=np.float64).copy()
    ib = set(int(i) for i in wireframe.ibug68)
    upper, lower = wireframe.group("upper_lip_outer"), wireframe.group("lower_lip_outer")
    outer = np.r_[upper, lower[::-1][1:-1]]  # closed loop, image-left corner first
    for loop in (wireframe.group("mouth_opening"), outer):
        keys = [k for k, i in enumerate(loop) if int(i) in ib]
        if len(keys) < 4:
            continue
        per = keys[1] - keys[0] - 1
        if per < 1 or np.any(np.diff(keys) != per + 1) or keys[0] != 0 or len(loop) != len(keys) * (per + 1):
            continue  # not evenly densified: leave as fitted
        dense = _catmull_rom_closed(out[loop[keys]], per)
        out[loop] = dense
    return out


def unfold(nodes: np.ndarray, wireframe: Wireframe, *, layers: tuple[str, ...] = ("skin",),
           iterations: int = 50) -> np.ndarray:
    """Unfold flipped triangles of ``layers`` by relaxing their non-landmark nodes towards their neighbours.

    Landmark (iBUG) and border nodes stay.  Each pass moves every free node of
    a flipped triangle half way to the mean of its neighbours on those layers;
    it stops when nothing is flipped (or after ``iterations`` passes).

    Returns
    -------
    ndarray of shape (N, 2), float64
    """
    out = np.asarray(nodes, dtype=np.float64).copy()
    tris = np.vstack([wireframe.layer(name) for name in layers])
    rest_sign = np.sign(signed_areas(wireframe.nodes, tris))
    fixed = np.zeros(len(out), bool)
    fixed[wireframe.ibug68] = True
    fixed[wireframe.group("border")] = True
    nbrs: dict[int, set[int]] = {}
    for t in tris:
        for a in t:
            nbrs.setdefault(int(a), set()).update(int(b) for b in t if b != a)
    for _ in range(iterations):
        bad = tris[np.sign(signed_areas(out, tris)) != rest_sign]
        if not len(bad):
            break
        for i in np.unique(bad):
            if fixed[i]:
                continue
            out[i] = 0.5 * out[i] + 0.5 * out[sorted(nbrs[int(i)])].mean(axis=0)
    return out
