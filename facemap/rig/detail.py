"""Shape detail: landmark offsets beyond the controls, spread over the skin.

The controls are a few numbers per frame, and a face a driver makes is more
than they can say: an asymmetric mouth, a jaw line a nod foreshortens, the
nose a turn slides across the face.  What the controls leave of a tracked
performance (:mod:`facemap.track.retarget`) is kept as offsets of a few iBUG
landmark nodes (``DETAIL_POINTS``: the jaw line, the nose, the mouth, the eyes' corners) in
face units, and posed here: a harmonic fill over the skin carries them to the
nodes between (the eyes' landmarks, the border and a glasses frame held
still, the mouth's cavity riding on the lips as it does in every control).
The offsets are added before the head's motion, in the face's own frame,
like every expression field; a frame whose detail would fold a skin triangle
(below the rig's ``min_area_ratio``, or below what the controls alone leave)
has its detail halved until it does not.
"""

from __future__ import annotations

import numpy as np

#: iBUG landmarks whose offsets a detail holds, in this order: the jaw line, the nose, the mouth
#: and the eyes' corners (with the nose, what places the face's middle).
DETAIL_POINTS: tuple[int, ...] = (tuple(range(0, 17)) + tuple(range(27, 36)) + tuple(range(48, 68))
                                  + (36, 39, 42, 45))
#: iBUG landmarks held still by the detail's fill: the lids' edges, which the blinks own
_HELD_POINTS = (37, 38, 40, 41, 43, 44, 46, 47)
#: The largest offset a detail may give one landmark, face units: more is a tracking glitch, not a face.
DETAIL_MAX = 0.15
_HALVINGS = 3  # 1, 1/2, 1/4, 1/8, then none


class _ShapeDetail:
    """Mixin of :class:`Rig`: landmark offsets (``pose_many(..., detail=)``) spread over the skin."""

    _detail_op: np.ndarray | None = None

    @property
    def _detail_operator(self) -> np.ndarray:
        """(N, K) float64: each node's displacement per unit offset of each of ``DETAIL_POINTS``.

        Found on first use (most rigs never pose a detail) and kept.
        """
        op = self._detail_op
        if op is None:
            ibug = np.asarray(self.wireframe.ibug68, dtype=np.int64)
            src = ibug[list(DETAIL_POINTS)]
            held = np.r_[ibug[list(_HELD_POINTS)], np.asarray(self._groups.border, np.int64), self._rigid]
            held = np.setdiff1d(held, src)
            known = np.r_[src, held]
            vals = np.zeros((len(known), len(src)))
            vals[np.arange(len(src)), np.arange(len(src))] = 1.0
            free = np.setdiff1d(np.flatnonzero(self._skin), known)
            op = self._harmonic(known, vals, free)
            op[self._groups.cavity] = self._cavity_map() @ op  # the cavity rides on the lips
            self._detail_op = op
        return op

    def _detail_offsets(self, detail: np.ndarray) -> np.ndarray:
        """Offsets (F, K, 2) in face units -> node displacements (F, N, 2) in pixels."""
        d = np.einsum("nk,fkd->fnd", self._detail_operator, detail.astype(np.float64))
        return self.frame.to_image(d)

    def _pose_detailed(self, c: np.ndarray, detail: np.ndarray) -> np.ndarray:
        """:meth:`Rig.pose_many` of checked controls (F, C) with checked offsets (F, K, 2)."""
        face = self._pose_face(c)
        base = self._apply_head(face, c)
        if not np.any(detail):
            return base
        off = self._detail_offsets(np.clip(detail, -DETAIL_MAX, DETAIL_MAX)).astype(np.float32)
        # what the controls alone leave (the limits keep it at or above the budget)
        floor = np.minimum(self._frame_ratios(base), self.config.min_area_ratio)
        out = base.copy()
        todo = np.arange(len(c))
        gain = 1.0
        for _ in range(_HALVINGS + 1):
            trial = self._apply_head(face[todo] + gain * off[todo], c[todo])
            ok = self._frame_ratios(trial) >= floor[todo]
            out[todo[ok]] = trial[ok]
            todo = todo[~ok]
            if not len(todo):
                break
            gain *= 0.5
        return out

    def _frame_ratios(self, p: np.ndarray) -> np.ndarray:
        """Smallest posed-to-rest area ratio of any skin triangle in each posed frame (F,)."""
        q = p[:, self._skin_tris]  # (F, T, 3, 2)
        e1, e2 = q[:, :, 1] - q[:, :, 0], q[:, :, 2] - q[:, :, 0]
        area = 0.5 * (e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0])
        r = (area / self._skin_rest_area).min(axis=1)
        return np.where(np.isfinite(r), r, -np.inf)
