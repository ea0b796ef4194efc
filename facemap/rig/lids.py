"""The eyes' fields: blinks over the double lid row, lids that follow the gaze, the gaze itself."""

from __future__ import annotations

import numpy as np

from ..types import Wireframe
from .frame import face_frame
from .harmonic import _tri_area


class _LidFields:
    """Mixin of :class:`Rig`: blink, lid-closing and gaze fields."""

    def _blink_field(self, side: str) -> np.ndarray:
        cfg, g, f0 = self.config, self._groups, self._f0
        upper, lower, row2 = g.lids[side]
        beta = self._lid_meeting_shares(upper, lower, row2, cfg.blink_lower_share)
        gap = f0[lower] - f0[upper]  # per edge node, face units
        cons: dict[int, np.ndarray] = {int(upper[0]): np.zeros(2), int(upper[-1]): np.zeros(2)}
        for k in range(1, len(upper) - 1):
            cons[int(upper[k])] = (1.0 - beta[k]) * gap[k]
            cons[int(lower[k])] = -beta[k] * gap[k]
        for k, i in enumerate(row2):
            cons[int(i)] = cfg.lid_row2_follow * (1.0 - beta[k + 1]) * gap[k + 1]
        for k, i in enumerate(self._lid_row3(side)):
            cons[int(i)] = cfg.lid_row3_follow * (1.0 - beta[k + 1]) * gap[k + 1]
        # the canthi stay put: the corner fans' bounds on the meeting shares assume so
        free = g.eye_below[side]
        fixed = np.setdiff1d(np.flatnonzero(self._skin), free)
        return self._fill(cons, fixed, free)

    def _lid_row3(self, side: str) -> np.ndarray:
        """The crease row above the lash band, one node over each second-row node (empty in older wireframes)."""
        row3 = self.wireframe.groups.get(f"eye_{side}_upper_lid_row3")
        if row3 is None:
            return np.zeros(0, np.int64)
        row3 = np.asarray(row3, np.int64)
        if len(row3) != len(self._groups.lids[side][2]):
            raise ValueError(f"cannot rig this wireframe: eye_{side}_upper_lid_row3 must have one node "
                             "over each node of the second lid row")
        return row3

    def _lid_meeting_shares(self, upper: np.ndarray, lower: np.ndarray, row2: np.ndarray,
                            default: float) -> np.ndarray:
        """Share of each lid gap closed by the lower lid, (len(upper),).

        The lids meet at ``M = (1 - b) * lower + b * upper``.  Next to the eye
        corners the skin fan around the corner only stays unfolded if ``M`` keeps
        to the right side of the edges joining the corner to the skin beyond it
        (the canthus): each such triangle gives a linear bound on ``b``, and the
        default share is clipped into the bounds.
        """
        p = self.wireframe.nodes.astype(np.float64)
        side = next(s for s, rows in self._groups.lids.items() if rows[0][0] == upper[0])
        moving = set(np.r_[upper[1:-1], lower[1:-1], row2, self._lid_row3(side)].tolist())
        tris = self._skin_tris
        keep = self.config.min_area_ratio
        out = np.full(len(upper), default)
        for k in range(1, len(upper) - 1):
            lo_b, hi_b = 0.0, 1.0
            for node in (upper[k], lower[k]):
                for t in tris[(tris == node).any(axis=1)]:
                    others = [int(i) for i in t if i != node]
                    if any(i in moving for i in others):
                        continue
                    pts = p[t].copy()
                    j = int(np.flatnonzero(t == node)[0])
                    rest_area = _tri_area(pts)
                    pts[j] = p[lower[k]]
                    a0 = _tri_area(pts)
                    pts[j] = p[upper[k]]
                    a1 = _tri_area(pts) - a0  # area(b) = a0 + b * a1
                    need = keep * rest_area
                    if abs(a1) < 1e-12:
                        continue
                    bound = (need - a0) / a1
                    if a1 > 0:
                        lo_b = max(lo_b, bound)
                    else:
                        hi_b = min(hi_b, bound)
            out[k] = np.clip(default, lo_b, hi_b) if lo_b <= hi_b else 0.5 * (lo_b + hi_b)
        return out

    def _lid_profile(self, lid: np.ndarray) -> np.ndarray:
        """(K,) 1 - s^2 along a corner-to-corner lid row, s = -1 .. 1 by position along the eye line."""
        u = self._f0[lid, 0]
        s = (u - 0.5 * (u[0] + u[-1])) / (0.5 * (u[-1] - u[0]))
        return np.clip(1.0 - s * s, 0.0, 1.0)

    def _lid_field(self, upper_lift: float, lower_lift: float) -> np.ndarray:
        """Both eyes: the upper lids' edges lift by ``upper_lift``, the lower lids rise by ``lower_lift`` (face units).

        The upper lid retracts under its fold: its second and crease rows
        follow by ``lift_row2_follow`` and ``lift_row3_follow``; the skin below
        the lower lid follows it harmonically.  The eye corners stay put.
        """
        cfg, g = self.config, self._groups
        cons: dict[int, np.ndarray] = {}
        free = []
        for side in ("l", "r"):
            upper, lower, row2 = g.lids[side]
            w = self._lid_profile(upper)
            for k in range(len(upper)):
                cons[int(upper[k])] = np.array([0.0, -upper_lift * w[k]])
                cons[int(lower[k])] = np.array([0.0, -lower_lift * w[k]]) if 0 < k < len(upper) - 1 else np.zeros(2)
            for k, i in enumerate(row2):
                cons[int(i)] = np.array([0.0, -cfg.lift_row2_follow * upper_lift * w[k + 1]])
            for k, i in enumerate(self._lid_row3(side)):
                cons[int(i)] = np.array([0.0, -cfg.lift_row3_follow * upper_lift * w[k + 1]])
            free.append(g.eye_below[side])
        free = np.concatenate(free)
        return self._fill(cons, np.setdiff1d(np.flatnonzero(self._skin), free), free)

    def _squint_field(self, lower: float) -> np.ndarray:
        """Both upper lids' edges come down by ``lower`` (face units) in a smile's squint (AU6).

        The lash band slides down whole (the second row follows by
        ``lid_row2_follow``, as in a blink); the crease row and everything above
        it stay, so the brows and the lid fold do not move.  The eye corners stay put.
        """
        cfg, g = self.config, self._groups
        cons: dict[int, np.ndarray] = {}
        free = []
        for side in ("l", "r"):
            upper, lower_lid, row2 = g.lids[side]
            w = self._lid_profile(upper)
            for k in range(len(upper)):
                cons[int(upper[k])] = np.array([0.0, lower * w[k]])
            for k, i in enumerate(row2):
                cons[int(i)] = np.array([0.0, cfg.lid_row2_follow * lower * w[k + 1]])
            free.append(g.eye_below[side])
        free = np.concatenate(free)
        return self._fill(cons, np.setdiff1d(np.flatnonzero(self._skin), free), free)

    def _gaze_fields(self) -> tuple[np.ndarray, np.ndarray]:
        """(gaze_x, gaze_y) fields: the eyeball centre nodes travel; for gaze_y the upper lids ride along.

        The renderer (``facemap/look/eyes.py``) reads the iris offset from the centre
        node, so the travel is the iris's travel.  Both eyes turn together
        (conjugate gaze).
        """
        cfg, f0 = self.config, self._f0
        gx = np.zeros((self._n, 2))
        if getattr(self, "_opaque_lenses", False):
            # behind dark lenses the eyes do not show: turning them would only move the lenses' reflections
            return gx, gx.copy()
        for side, (centre, _, _) in eyeball_parts(self.wireframe).items():
            opening = self.wireframe.group(f"eye_{side}_opening")
            half_w = 0.5 * float(np.ptp(f0[opening, 0]))
            gx[centre] = (cfg.gaze_travel_x * half_w, 0.0)
        # looking down the lids lower with the cornea, looking up they lift: one linear field
        gy = self._lid_field(-cfg.gaze_lid_follow * cfg.gaze_travel_y, 0.0)
        for centre, _, _ in eyeball_parts(self.wireframe).values():
            gy[centre] = (0.0, cfg.gaze_travel_y)
        return gx, gy

    def _lid_close_fields(self, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What a blink does per unit of lid gap left by the other controls.

        Returns (upper (P,), lower (P,), nodes (K,), psi (K, P), rest gap (P, 2) pixels):
        a blink ``b`` adds ``b * psi @ delta`` to the nodes, ``delta`` being each
        lid pair's gap change from the rest gap (not counting the blink's own).
        Pair k's unit field moves like the blink field: the upper edge by
        ``1 - beta_k``, the lower by ``-beta_k``, the second and crease rows by
        their follow shares, the skin below the lid harmonically.
        """
        cfg, g = self.config, self._groups
        upper, lower, row2 = g.lids[side]
        row3 = self._lid_row3(side)
        beta = self._lid_meeting_shares(upper, lower, row2, cfg.blink_lower_share)
        rigid = self._rigid  # a glasses frame's nodes (none without glasses) stay put, as in _fill
        free = np.setdiff1d(g.eye_below[side], rigid)
        fixed = np.setdiff1d(np.flatnonzero(self._skin), free)
        cols = []
        for k in range(1, len(upper) - 1):
            cons = {int(i): np.zeros(1) for i in np.r_[upper, lower, row2, row3]}
            cons[int(upper[k])] = np.array([1.0 - beta[k]])
            cons[int(lower[k])] = np.array([-beta[k]])
            cons[int(row2[k - 1])] = np.array([cfg.lid_row2_follow * (1.0 - beta[k])])
            if len(row3):
                cons[int(row3[k - 1])] = np.array([cfg.lid_row3_follow * (1.0 - beta[k])])
            for i in np.intersect1d(rigid, np.fromiter(cons.keys(), dtype=np.int64)):
                cons[int(i)] = np.zeros(1)
            ci = np.fromiter(cons.keys(), dtype=np.int64, count=len(cons))
            fx = np.setdiff1d(fixed, ci)
            known = np.r_[ci, fx]
            vals = np.r_[np.concatenate(list(cons.values())), np.zeros(len(fx))][:, None]
            cols.append(self._harmonic(known, vals, np.setdiff1d(free, ci))[:, 0])
        psi = np.stack(cols, axis=1)
        nodes = np.flatnonzero(np.abs(psi).max(axis=1) > 0)
        p0 = self.rest.astype(np.float64)
        g0 = (p0[lower[1:-1]] - p0[upper[1:-1]]).astype(np.float32)
        return upper[1:-1], lower[1:-1], nodes, psi[nodes].astype(np.float32), g0


def eyeball_parts(wireframe: Wireframe) -> dict[str, tuple[int, np.ndarray, np.ndarray]]:
    """Each eyeball fan's nodes: ``{side: (centre, upper ring, lower ring)}``.

    The centre is the fan's hub (the node inside every fan triangle); the
    upper ring is the ring nodes above the hub along the face's v axis (the
    rig moves them with the upper lid), the lower ring the others, which only
    ever move rigidly with the head: the renderer measures the eyeball's
    frame on them.
    """
    fr = face_frame(wireframe)
    out = {}
    for side in ("l", "r"):
        tris = wireframe.layer(f"eyeball_{side}")
        ids, counts = np.unique(tris, return_counts=True)
        centre = int(ids[np.argmax(counts)])
        if counts.max() != len(tris):
            raise ValueError(f"cannot rig this wireframe: eyeball_{side} must be a fan about one hub node")
        ring = ids[ids != centre].astype(np.int64)
        v = fr.to_face(wireframe.nodes[ring])[:, 1] - fr.to_face(wireframe.nodes[centre])[1]
        # a small tolerance keeps the ring's corner nodes (at the hub's height) in the rigid half
        eps = 0.01
        out[side] = (centre, ring[v < -eps], ring[v >= -eps])
    return out
