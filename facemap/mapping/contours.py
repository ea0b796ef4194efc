"""Finishing a fit: lip contours as curves through their landmarks, and no folded triangle.

The lip contours of the wireframe carry several nodes between two iBUG
landmarks (``scripts/make_wireframe.py``).  A thin-plate spline or the
registration field places those in-between nodes only approximately; here
they are put back on a closed Catmull-Rom curve through the contour's
landmark nodes, at the same fractions of each landmark-to-landmark span as in
the template, so the lips the viewer sees are smooth curves through the
detected landmarks.  Then any skin triangle the fit folded (thin triangles
beside the mouth corners can flip on an unusual mouth) is unfolded by moving
its non-landmark nodes towards the mean of their neighbours; where that is not
enough (landmarks that cross each other), :func:`untangle` blends the whole
mesh towards the reference wireframe placed by a shift and scale, which is
fold-free, just far enough that nothing is folded: the fit never returns a
folded skin triangle.

References
----------
E. Catmull and R. Rom, "A class of local interpolating splines", in Computer
Aided Geometric Design, 1974.
"""

from __future__ import annotations

import numpy as np

from dataclasses import dataclass

from ..errors import FeatureError
from ..types import Wireframe, signed_areas
from .affine import AxisAffine

# Least area of a skin triangle after untangling, as a share of its area in the reference
# wireframe scaled onto the face: a sliver this thin is not folded but shows nothing.
_MIN_SHARE = 0.02

__all__ = ["curve_lips", "unfold", "untangle", "Untangled"]


def _catmull_rom_closed(keys: np.ndarray, per: int) -> np.ndarray:
    """``per`` points between consecutive keys (K, 2) of a closed curve, keys kept: (K * (per + 1), 2)."""
    keys = np.asarray(keys)
    # all segments at once (segment i from key i to key i + 1, rows of t within it); the same
    # arithmetic, term by term, as one segment at a time
    p0, p1, p2, p3 = (np.roll(keys, -s, axis=0)[:, None, :] for s in (-1, 0, 1, 2))
    t = (np.arange(per + 1) / (per + 1))[None, :, None]
    t2, t3 = t * t, t * t * t
    out = 0.5 * (2.0 * p1 + t * (p2 - p0) + t2 * (2 * p0 - 5 * p1 + 4 * p2 - p3)
                 + t3 * (-p0 + 3 * p1 - 3 * p2 + p3))
    return out.reshape(-1, 2)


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
    for _ in range(iterations):
        bad = tris[np.sign(signed_areas(out, tris)) != rest_sign]
        if not len(bad):
            break
        if not nbrs:  # built only when something is folded (most fits have nothing to unfold)
            for t in tris:
                for a in t:
                    nbrs.setdefault(int(a), set()).update(int(b) for b in t if b != a)
        for i in np.unique(bad):
            if fixed[i]:
                continue
            out[i] = 0.5 * out[i] + 0.5 * out[sorted(nbrs[int(i)])].mean(axis=0)
    return out


@dataclass(frozen=True)
class Untangled:
    """Result of :func:`untangle`.

    Attributes
    ----------
    nodes : ndarray of shape (N, 2), float64
        Node positions, pixels; no skin triangle folded.
    folded : int
        Skin triangles folded (or thinner than the floor) before untangling.
    blend : float
        Share in [0, 1] of the way to the reference placement the mesh had to
        move (0: the relaxation alone was enough).
    landmark_shift : float
        Largest movement of a landmark node, in eye distances.
    """

    nodes: np.ndarray
    folded: int
    blend: float
    landmark_shift: float


def _thin(nodes: np.ndarray, tris: np.ndarray, floor: np.ndarray) -> np.ndarray:
    return signed_areas(nodes, tris) <= floor


def untangle(nodes: np.ndarray, wireframe: Wireframe, *, layers: tuple[str, ...] = ("skin",),
             iterations: int = 50) -> Untangled:
    """A fold-free mesh near ``nodes``: relaxation first, then a blend towards a fold-free placement.

    Parameters
    ----------
    nodes : ndarray of shape (N, 2)
        Fitted node positions, pixels.
    wireframe : Wireframe
        The reference wireframe (fold-free at its own nodes) whose topology
        ``nodes`` carry.
    layers, iterations
        As :func:`unfold`.

    Returns
    -------
    Untangled
        Every triangle of ``layers`` keeps at least 2 % of its area in the
        reference wireframe placed on the face by a least-squares shift and
        scale in x and y (through the iBUG landmark nodes).

    Notes
    -----
    The placement ``base`` is the reference wireframe under an axis-aligned
    affine map with positive scales, so it folds nothing; the blend
    ``(1 - t) nodes + t base`` is searched by bisection for the smallest
    ``t`` (to 1/64) with no fold, then relaxed again.  ``t = 1`` always
    succeeds, so the loop cannot fail.
    """
    p = unfold(nodes, wireframe, layers=layers, iterations=iterations)
    tris = np.vstack([wireframe.layer(name) for name in layers])
    ref = wireframe.nodes.astype(np.float64)
    ib = wireframe.ibug68
    try:
        if not np.all(np.isfinite(p)):
            raise ValueError("non-finite nodes")
        fwd = AxisAffine.from_estimate(ref[ib], p[ib])
    except ValueError as e:
        # mirrored or upside-down landmarks: no shift and scale places the face the right way round
        raise FeatureError("the landmarks found are mirrored, upside down or collapsed: "
                           "they do not form an upright face") from e
    base = fwd(ref)
    floor = _MIN_SHARE * signed_areas(base, tris)
    folded = int(np.count_nonzero(_thin(np.asarray(nodes, np.float64), tris, floor)))
    iod = float(np.linalg.norm(p[ib[45]] - p[ib[36]])) or 1.0
    if not _thin(p, tris, floor).any():
        return Untangled(p, folded, 0.0, float(np.linalg.norm(p[ib] - np.asarray(nodes)[ib], axis=1).max()) / iod)
    lo, hi = 0.0, 1.0
    for _ in range(6):
        mid = 0.5 * (lo + hi)
        q = unfold((1 - mid) * p + mid * base, wireframe, layers=layers, iterations=iterations)
        lo, hi = (lo, mid) if not _thin(q, tris, floor).any() else (mid, hi)
    out = unfold((1 - hi) * p + hi * base, wireframe, layers=layers, iterations=iterations)
    if _thin(out, tris, floor).any():  # the relaxation can only have helped; the plain blend at hi is safe
        out = (1 - hi) * p + hi * base
        if _thin(out, tris, floor).any():
            out, hi = base, 1.0
    shift = float(np.linalg.norm(out[ib] - np.asarray(nodes, np.float64)[ib], axis=1).max()) / iod
    return Untangled(out, folded, hi, shift)
