"""Harmonic fills on the mesh and the small geometry helpers the fields are built with."""

from __future__ import annotations

import numpy as np

from ..types import Wireframe


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class _HarmonicFills:
    """Mixin of :class:`Rig`: solves for the nodes a field leaves free."""

    def _fill(self, cons: dict[int, np.ndarray], fixed: np.ndarray, free: np.ndarray) -> np.ndarray:
        """Harmonic field (N, 2): ``cons`` node -> face-unit displacement, ``fixed`` nodes 0."""
        ci = np.fromiter(cons.keys(), dtype=np.int64, count=len(cons))
        fixed = np.setdiff1d(fixed, ci)
        free = np.setdiff1d(np.setdiff1d(free, ci), fixed)
        known = np.r_[ci, fixed]
        vals = np.vstack([np.asarray(list(cons.values()), dtype=np.float64).reshape(-1, 2),
                          np.zeros((len(fixed), 2))])
        return self._harmonic(known, vals, free)

    def _harmonic(self, known: np.ndarray, vals: np.ndarray, free: np.ndarray) -> np.ndarray:
        out = np.zeros((self._n, vals.shape[1]))
        out[known] = vals
        if len(free):
            lap = self._lap
            a = lap[np.ix_(free, free)]
            b = -lap[np.ix_(free, known)] @ vals
            out[free] = np.linalg.solve(a, b)
        return out

    def _skin_idx(self, mask: np.ndarray) -> np.ndarray:
        return np.flatnonzero(mask & self._skin)


def _closest_on_polyline(p: np.ndarray, idx: np.ndarray, q: np.ndarray) -> tuple[list[tuple[int, float]], np.ndarray]:
    """Closest point to ``q`` on the polyline through nodes ``idx``: ([(node, weight), (node, weight)], point)."""
    best = (np.inf, None, None)
    for a, b in zip(idx[:-1], idx[1:]):
        d = p[b] - p[a]
        t = float(np.clip(np.dot(q - p[a], d) / max(np.dot(d, d), 1e-12), 0.0, 1.0))
        x = p[a] + t * d
        dist = float(np.linalg.norm(q - x))
        if dist < best[0]:
            best = (dist, [(int(a), 1.0 - t), (int(b), t)], x)
    return best[1], best[2]


def _tri_area(p: np.ndarray) -> float:
    return 0.5 * float((p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0]))


def _laplacian(p: np.ndarray, tris: np.ndarray, n: int) -> np.ndarray:
    """Dense graph Laplacian (N, N) of the triangles' edges, weights 1/length (max principle holds)."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e.sort(axis=1)
    e = np.unique(e, axis=0)
    w = 1.0 / np.maximum(np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1), 1e-6)
    lap = np.zeros((n, n))
    lap[e[:, 0], e[:, 1]] = -w
    lap[e[:, 1], e[:, 0]] = -w
    lap[np.arange(n), np.arange(n)] = -lap.sum(axis=1)
    return lap


def _inside_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test, (N,) bool."""
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    cond = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (np.sum(cond & (x < xc), axis=1) % 2) == 1


class _RigGroups:
    """The node groups the rig needs, checked once with messages naming what is missing."""

    def __init__(self, wf: Wireframe) -> None:
        def grp(name: str) -> np.ndarray:
            try:
                return wf.group(name).astype(np.int64)
            except KeyError as e:
                raise ValueError(f"cannot rig this wireframe: {e.args[0]}") from None

        self.jaw = grp("jaw")
        self.face_outline = grp("face_outline")
        self.nose = grp("nose")
        self.margin = grp("margin")
        self.perioral = grp("perioral")
        self.border = grp("border")
        self.upper_outer, self.lower_outer = grp("upper_lip_outer"), grp("lower_lip_outer")
        self.upper_inner, self.lower_inner = grp("upper_lip_inner"), grp("lower_lip_inner")
        self.lower_teeth = grp("lower_teeth")
        self.cavity = grp("mouth_cavity")
        self.cavity_upper = set(grp("mouth_cavity_upper").tolist())
        self.cavity_centre = set(grp("mouth_cavity_center").tolist())
        if len(self.upper_inner) != len(self.lower_inner) or self.upper_inner[0] != self.lower_inner[0] \
                or self.upper_inner[-1] != self.lower_inner[-1]:
            raise ValueError("cannot rig this wireframe: inner lip contours must run corner to corner "
                             "with the same number of nodes and shared corners")
        # pairs of facing inner-lip nodes (the corners are shared and need no closing)
        self.lip_pairs = (self.upper_inner[1:-1], self.lower_inner[1:-1])
        self.lids, self.eye_below, self.eye_canthi = {}, {}, {}
        eyes = []
        for s in ("l", "r"):
            up, lo, r2 = grp(f"eye_{s}_upper_lid"), grp(f"eye_{s}_lower_lid")[::-1], grp(f"eye_{s}_upper_lid_row2")
            if len(up) != len(lo) or up[0] != lo[0] or up[-1] != lo[-1] or len(r2) != len(up) - 2:
                raise ValueError(f"cannot rig this wireframe: eye_{s} lid rows must run corner to corner "
                                 "with shared corners and a second row two nodes shorter")
            self.lids[s] = (up, lo, r2)
            self.eye_below[s], self.eye_canthi[s] = grp(f"eye_{s}_below"), grp(f"eye_{s}_canthi")
            eyes += [up, lo, r2, self.eye_below[s], self.eye_canthi[s], grp(f"brow_{s}"), grp(f"eyeball_{s}")]
        self.eyes_all = np.unique(np.concatenate(eyes))
