"""Which pixels a pose can change: the dirty rectangle of a frame against the rest frame.

Between frames only the face moves, and most of a frame is the photo at
rest.  A pixel's colour depends only on the primitives that cover it and on
the uniforms of their program, so a pixel that no *changed* primitive covers,
neither at rest nor posed, is the rest frame's pixel exactly.  A primitive is
changed when one of its vertices moved, or when its program's per-frame
uniforms differ from their rest values:

* the photo layers (eyeballs, skin, surround): triangles with a moved node;
* the mouth interior (the cavity fan and its shader): all of it, as soon as
  any of its uniforms (functions of the lip and teeth nodes) or its nodes
  differ from rest;
* the eyes (the eyeball layer and its shader, :mod:`facemap.look.eyes`): all of
  it, as soon as its uniforms differ from rest;
* the edge strips (:mod:`render.fringe`): triangles with a vertex (position
  or alpha) that differs from rest.

The union of those primitives' bounding boxes, rest and posed, mapped to the
target and padded, bounds exactly what changed: rendering and reading back
only that rectangle (scissored, with the same viewport and transform as a
full frame, so every fragment inside is computed as in a full frame) and
pasting it over the rest frame gives the full render pixel for pixel.

>>> damage = Damage(renderer, size=(1280, 720))
>>> damage.rect(nodes)        # (x, y, w, h) in readback pixels, top row first; None at rest
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .renderer import Renderer

__all__ = ["Damage", "union"]

#: Pixels added around the mapped boxes: rasterisation covers pixel centres inside a triangle,
#: so one pixel suffices; the second absorbs the float rounding of the mapping.
PAD = 2


def union(a: tuple[int, int, int, int] | None, b: tuple[int, int, int, int] | None) -> tuple[int, int, int, int] | None:
    """Smallest rectangle (x, y, w, h) holding both (either may be None)."""
    if a is None:
        return b
    if b is None:
        return a
    x0, y0 = min(a[0], b[0]), min(a[1], b[1])
    x1, y1 = max(a[0] + a[2], b[0] + b[2]), max(a[1] + a[3], b[1] + b[3])
    return x0, y0, x1 - x0, y1 - y0


def _box(points: np.ndarray) -> np.ndarray:
    """(x0, y0, x1, y1) of points (K, 2), K > 0."""
    return np.concatenate((points.min(axis=0), points.max(axis=0)))


class Damage:
    """Dirty rectangles of posed frames against the rest frame, for one renderer and target size.

    Parameters
    ----------
    renderer : render.renderer.Renderer
        The renderer that draws the frames (its mesh, mouth look and fringe).
    size : (width, height)
        Target size in pixels.
    on_screen : bool
        As in :meth:`Renderer.draw`: False gives rectangles in readback rows
        (top row first, which is also GL row order offscreen); True in GL rows
        of a window (bottom row first).
    even : bool
        Grow each rectangle to even coordinates and sizes (for 4:2:0 chroma,
        whose 2 x 2 blocks must not be split).
    """

    def __init__(self, renderer: Renderer, size: tuple[int, int], *, on_screen: bool = False,
                 even: bool = False) -> None:
        m = renderer.mesh
        self._renderer = renderer
        self.size = (int(size[0]), int(size[1]))
        self.on_screen = bool(on_screen)
        self.even = bool(even)
        self._rest = np.ascontiguousarray(m.rest, np.float32)
        self._photo_tris = np.vstack([m.triangles[k] for k in ("eyeballs", "skin")]).astype(np.intp)
        self._cavity = np.unique(m.triangles["cavity"]).astype(np.intp)
        vw = renderer.view_for(self.size, on_screen=on_screen)
        vx, vy, vwid, vhei = vw.viewport
        iw, ih = m.image_size
        self._sx, self._sy = vwid / iw, vhei / ih
        self._ox = float(vx)
        # offscreen: image row 0 at GL row vy (a readback's top); on screen the image is flipped
        self._oy = float(vy) if not on_screen else float(vy + vhei)
        self._flip = on_screen
        self._pixel = iw / vwid  # one target pixel in photo pixels (the fringe's width)
        self._fringe_tris = renderer.fringe.triangles.astype(np.intp)
        self._eyeballs = np.unique(m.triangles["eyeballs"]).astype(np.intp)
        rest = renderer.frame_state(self._rest, self._pixel)
        self._fringe_rest = rest.fringe.copy()
        self._mouth_rest = {k: np.asarray(v).copy() for k, v in rest.mouth.items()}
        self._eyes_rest = {k: np.asarray(v).copy() for k, v in rest.eyes.items()}
        # Rest boxes (x0, y0, x1, y1) of the fixed node sets, and the last moved-node and changed-fringe
        # masks with the nodes they bring in: idle sway moves the same nodes frame after frame, so a
        # video's frames mostly reuse them (the box is the same as computed afresh; a frame is ~0.3 ms
        # of numpy calls otherwise, as much as drawing a small face)
        self._cavity_rest = _box(self._rest[self._cavity])
        self._eyes_rest_box = _box(self._rest[self._eyeballs])
        self._photo_memo: tuple[bytes, np.ndarray, np.ndarray | None] | None = None
        self._fringe_memo: tuple[bytes, np.ndarray, np.ndarray | None] | None = None

    @staticmethod
    def _differ(now: dict, rest: dict) -> bool:
        return any(not np.array_equal(np.asarray(v), rest[k]) for k, v in now.items())

    def _photo_nodes(self, moved: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Nodes of the photo triangles with a moved node, and their rest box (None if there are none)."""
        key = moved.tobytes()
        if self._photo_memo is None or self._photo_memo[0] != key:
            hit = moved[self._photo_tris].any(axis=1)
            # a node mask rather than np.unique: the same points (so the same box), without a sort
            used = np.zeros(len(moved), bool)
            used[self._photo_tris[hit]] = True
            idx = np.flatnonzero(used)
            self._photo_memo = (key, idx, _box(self._rest[idx]) if len(idx) else None)
        return self._photo_memo[1], self._photo_memo[2]

    def _fringe_vertices(self, diff: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Vertices of the fringe triangles with a changed vertex, and their rest box (None if none)."""
        key = diff.tobytes()
        if self._fringe_memo is None or self._fringe_memo[0] != key:
            used = np.zeros(len(diff), bool)
            used[self._fringe_tris[diff[self._fringe_tris].any(axis=1)]] = True
            idx = np.flatnonzero(used)
            self._fringe_memo = (key, idx, _box(self._fringe_rest[idx, :2]) if len(idx) else None)
        return self._fringe_memo[1], self._fringe_memo[2]

    def photo_box(self, nodes: np.ndarray) -> tuple[float, float, float, float] | None:
        """(x0, y0, x1, y1) in photo pixels of everything that changed, or None."""
        pos = np.asarray(nodes, np.float32)
        moved = np.any(pos != self._rest, axis=1)
        if not moved.any():
            return None
        boxes = []  # (x0, y0, x1, y1) of point sets, rest and posed: the answer is their union
        idx, rest_box = self._photo_nodes(moved)
        if rest_box is not None:
            boxes += [_box(pos[idx]), rest_box]
        state = self._renderer.frame_state(pos, self._pixel)  # kept for the draw that follows
        if moved[self._cavity].any() or self._differ(state.mouth, self._mouth_rest):
            boxes += [_box(pos[self._cavity]), self._cavity_rest]
        if self._differ(state.eyes, self._eyes_rest):
            boxes += [_box(pos[self._eyeballs]), self._eyes_rest_box]
        fv = state.fringe
        diff = np.any(fv != self._fringe_rest, axis=1)
        if diff.any():
            fidx, frest = self._fringe_vertices(diff)
            if frest is not None:
                boxes += [_box(fv[fidx, :2]), frest]
        if not boxes:
            return None
        b = np.array(boxes)
        return float(b[:, 0].min()), float(b[:, 1].min()), float(b[:, 2].max()), float(b[:, 3].max())

    def rect(self, nodes: np.ndarray) -> tuple[int, int, int, int] | None:
        """The dirty rectangle (x, y, w, h) of a pose in target pixels, or None if it equals rest.

        Parameters
        ----------
        nodes : ndarray of shape (N, 2)
            Node positions, photo pixels.

        Returns
        -------
        (x, y, w, h) or None
            Clipped to the target; y in readback rows (top row first)
            offscreen, in GL rows on screen.
        """
        box = self.photo_box(nodes)
        if box is None:
            return None
        x0, y0, x1, y1 = box
        tx0, tx1 = self._ox + x0 * self._sx, self._ox + x1 * self._sx
        if self._flip:
            ty0, ty1 = self._oy - y1 * self._sy, self._oy - y0 * self._sy
        else:
            ty0, ty1 = self._oy + y0 * self._sy, self._oy + y1 * self._sy
        w, h = self.size
        ix0 = max(0, int(np.floor(tx0)) - PAD)
        iy0 = max(0, int(np.floor(ty0)) - PAD)
        ix1 = min(w, int(np.ceil(tx1)) + PAD)
        iy1 = min(h, int(np.ceil(ty1)) + PAD)
        if self.even:
            ix0, iy0 = ix0 & ~1, iy0 & ~1
            ix1, iy1 = min(w, ix1 + (ix1 & 1)), min(h, iy1 + (iy1 & 1))
        if ix1 <= ix0 or iy1 <= iy0:
            return None
        return ix0, iy0, ix1 - ix0, iy1 - iy0
