"""Anti-aliased edges of the skin's openings (lips, lids) without multisampling.

The skin has holes at the mouth and the eyes; what shows through them (the
mouth interior, the eyeballs) is drawn first, so a hole's edge is a hard
polygon edge and aliases as soon as the lips or lids move.  Each frame a thin
strip is drawn over every hole contour, from half an output pixel inside the
skin (opaque) to half a pixel into the hole (transparent), textured with the
skin just inside the contour: its alpha is the pixel's coverage by the skin,
so the edge is anti-aliased at the cost of a few dozen triangles.

A node at rest gets no strip (its alpha fades in over the first half pixel
of motion), so the rest pose stays exactly the photo and a frame stays a
continuous function of the node positions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scene import Mesh

__all__ = ["Fringe", "build_fringe", "HOLE_GROUPS"]

#: Closed contours of the skin's holes.
HOLE_GROUPS = ("mouth_opening", "eye_l_opening", "eye_r_opening")


@dataclass(frozen=True, eq=False)
class Fringe:
    """The contours and their static data; :meth:`vertices` builds one frame's strip.

    Attributes
    ----------
    loops : list of ndarray of shape (K,)
        Node indices of each closed hole contour, ordered so that
        :func:`_normals` points into the hole.
    uv : ndarray of shape (V, 2), float32
        Texture coordinates of the strip's vertices (two per contour node):
        the photo just inside the skin at the node, at rest.
    triangles : ndarray of shape (T, 3), uint32
        The strip's triangles, indices into the vertices.
    """

    loops: list
    uv: np.ndarray
    triangles: np.ndarray
    rest: np.ndarray
    image_size: tuple[int, int]
    # made once by __post_init__ for vertices(): the loops' nodes with their contour neighbours,
    # those nodes at rest, and the (V, 3) buffer each call fills
    _idx: tuple[np.ndarray, np.ndarray, np.ndarray] = field(init=False, repr=False)
    _rest_at: np.ndarray = field(init=False, repr=False)
    _out: np.ndarray = field(init=False, repr=False)

    @property
    def n_vertices(self) -> int:
        return int(self.uv.shape[0])

    @property
    def nodes(self) -> np.ndarray:
        """(V / 2,) int64: the node of each skin-side vertex (vertex ``i + V / 2`` is its hole-side twin)."""
        return self._idx[0]

    def vertices(self, nodes: np.ndarray, pixel: float) -> np.ndarray:
        """(V, 3) float32: x, y (photo pixels) and alpha of the strip for node positions ``nodes``.

        ``pixel`` is one output pixel in photo pixels.  The result is a buffer
        reused by the next call.
        """
        idx, prev, nxt = self._idx
        p = nodes[idx]
        t = nodes[nxt] - nodes[prev]
        n = np.empty_like(t)
        n[:, 0], n[:, 1] = -t[:, 1], t[:, 0]
        n /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-9)[:, None]
        half = 0.5 * pixel
        n *= half
        m = len(idx)
        out = self._out
        np.subtract(p, n, out=out[:m, :2], casting="unsafe")
        np.add(p, n, out=out[m:, :2], casting="unsafe")
        moved = np.hypot(*(p - self._rest_at).T)
        np.clip(moved / half, 0.0, 1.0, out=out[:m, 2], casting="unsafe")
        return out

    def __post_init__(self) -> None:
        # all loops concatenated: each node's own, previous and next contour node
        idx, prev, nxt = [], [], []
        for loop in self.loops:
            idx.append(loop)
            prev.append(np.roll(loop, 1))
            nxt.append(np.roll(loop, -1))
        i, pv, nx = (np.concatenate(v) for v in (idx, prev, nxt))
        object.__setattr__(self, "_idx", (i, pv, nx))
        object.__setattr__(self, "_rest_at", self.rest[i])
        out = np.zeros((2 * len(i), 3), np.float32)
        object.__setattr__(self, "_out", out)


def _normals(p: np.ndarray) -> np.ndarray:
    """Unit normals (K, 2) of a closed polyline at its vertices: the tangent (next - previous) turned by +90 degrees."""
    t = np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0)
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.maximum(length, 1e-9)


def build_fringe(wireframe: Mesh, image_size: tuple[int, int]) -> Fringe:
    """The edge strips of ``wireframe``'s holes, textured from a photo of ``image_size`` (width, height)."""
    rest = wireframe.nodes.astype(np.float64)
    w, h = image_size
    loops, uvs, spans = [], [], []
    base = 0
    for name in HOLE_GROUPS:
        loop = np.asarray(wireframe.group(name), np.int64)
        p = rest[loop]
        if np.sum(_normals(p) * (p.mean(axis=0) - p)) < 0:  # order the loop so its normals point inwards
            loop = loop[::-1]
            p = p[::-1]
        loops.append(loop)
        # texture: the skin one photo pixel outside the hole, so the strip carries the lip's (lid's)
        # own edge colour rather than a blend with what the photo shows inside the opening
        uvs.append((p - 1.0 * _normals(p)) / np.array([w, h]))
        spans.append((base, len(loop)))
        base += len(loop)
    # vertices: every contour node's skin-side vertex first (loop after loop), then its hole-side one
    tris = []
    for off, m in spans:
        for i in range(m):
            j = (i + 1) % m
            a, b, c, d = off + i, off + j, base + off + i, base + off + j
            tris += [(a, b, d), (a, d, c)]
    uv = np.vstack(uvs)
    uv = np.vstack([uv, uv])
    return Fringe(loops=loops, uv=uv.astype(np.float32), triangles=np.asarray(tris, np.uint32),
                  rest=rest, image_size=(int(w), int(h)))
