"""Head turn (yaw) and nod (pitch): a 2.5D rotation of the rest face on a generic head depth.

The photo is flat, so the turn needs a depth per node.  It is a generic head,
in face units (eye distance 1, ``z`` towards the camera, 0 at the eye line's
midpoint): a rounded surface ``R ((1 + (u/A)^2 + ((v - v0)/B)^2)^-1/2 - 1)``
(the cheeks and forehead recede, the sides by about a quarter of the eye
distance at the face outline, and the slope never steepens past 0.4, so a
turn folds no cheek) plus the nose, a Gaussian ridge over the bridge and the
tip (``nose_depth`` at the tip).  The interior layers (mouth cavity, teeth,
eyeball fans) take the depth of the skin over them, so they ride with their
lips and lids.  Each node takes the depth where it is posed (not where it was
at rest), so the turn is one smooth map of the image plane.

``head_yaw`` turns (u, z) about a vertical axis ``turn_depth`` behind the eye
line (the neck), ``head_pitch`` turns (v, z) about a horizontal one at the same
depth and ``head_roll_pivot`` below the eye line; the view is orthographic.
The displacement fades out to the border with the head weight, as the roll
does.  Positive yaw turns the nose towards the image's right, positive
pitch nods the face down.
"""

from __future__ import annotations

import numpy as np

from .indices import _I

# the generic head's half-axes in face units: the ellipsoid-like profile's width across the face
# (the outline sits at about +-0.9) and height (eye line to chin about 1.4), centred between the eyes
# and the mouth
_HEAD_A, _HEAD_B, _HEAD_V0 = 1.0, 1.4, 0.4
# the nose ridge: half-widths across (u) and along (v) the face, its top a little above the tip
_NOSE_SU, _NOSE_SV, _NOSE_UP = 0.16, 0.25, 0.08
# the turn's reach: beyond this (in the head's half-axes) a node turns as the head's edge does, so the
# hair and the background around the face move with its edge, fading out to the border (as a shift
# does), instead of turning as if the plane were a head of their own (soft: r / (1 + r^K)^(1/K))
_REACH_K = 4.0


def head_clamp(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Face-unit points (a, b) pulled radially inside the head's outline (half-axes A, B about (0, v0)), softly."""
    r = np.sqrt((a / _HEAD_A) ** 2 + ((b - _HEAD_V0) / _HEAD_B) ** 2)
    s = (1.0 + r ** _REACH_K) ** (-1.0 / _REACH_K)
    return a * s, _HEAD_V0 + (b - _HEAD_V0) * s


def head_shape(nose_tip: np.ndarray, nose: float, radius: float = 1.0) -> list[float]:
    """:func:`head_depth`'s and :func:`head_clamp`'s numbers, flat (the page's copy):
    ``[A, B, v0, radius, nose u, nose v, su, sv, nose, K]``."""
    return [_HEAD_A, _HEAD_B, _HEAD_V0, float(radius), float(nose_tip[0]), float(nose_tip[1] - _NOSE_UP),
            _NOSE_SU, _NOSE_SV, float(nose), _REACH_K]


def head_depth(f0: np.ndarray, nose_tip: np.ndarray, nose: float, radius: float = 1.0) -> np.ndarray:
    """The generic head's depth at face-unit points.

    Parameters
    ----------
    f0 : ndarray of shape (N, 2)
        Points in face units (along the eye line, towards the chin).
    nose_tip : ndarray of shape (2,)
        The nose tip (iBUG 30), face units.
    nose : float
        Height of the nose tip over the cheeks, face units.
    radius : float
        The head's depth from the eye line to where its sides go (the profile's
        far limit), face units.

    Returns
    -------
    ndarray of shape (N,)
        Depth towards the camera, face units, 0 at the eye line's midpoint (about).
    """
    a, b = f0[:, 0], f0[:, 1]
    r2 = (a / _HEAD_A) ** 2 + ((b - _HEAD_V0) / _HEAD_B) ** 2
    z = radius * (1.0 / np.sqrt(1.0 + r2) - 1.0)
    du = (a - nose_tip[0]) / _NOSE_SU
    dv = (b - (nose_tip[1] - _NOSE_UP)) / _NOSE_SV
    return z + nose * np.exp(-0.5 * (du * du + dv * dv))


class _HeadTurn:
    """Mixin of :class:`Rig`: the yaw and pitch of the posed nodes on the generic head's depth."""

    def _node_depth(self) -> np.ndarray:
        """Depth (N,) of every node at rest, face units (:meth:`_posed_depth` of the rest face).

        Also sets up the teeth's planes: each row of teeth is rigid (the renderer
        draws it by one affine map of the rest teeth), so it takes a plane, the best
        fit of the head's depth over its rest nodes, and a turn moves it by an
        affine map too.
        """
        f0 = self._f0
        self._nose_tip = f0[self.wireframe.ibug68[30]].copy()
        self._teeth_planes: list[tuple[np.ndarray, np.ndarray]] = []
        z = head_depth(f0, self._nose_tip, self.config.nose_depth)
        for name in ("upper_teeth", "lower_teeth"):
            if name in self.wireframe.groups:
                idx = self.wireframe.group(name).astype(np.int64)
                a = np.c_[f0[idx], np.ones(len(idx))]
                self._teeth_planes.append((idx, np.linalg.lstsq(a, z[idx], rcond=None)[0]))
        return self._posed_depth(f0[None, :, 0], f0[None, :, 1])[0]

    def _posed_depth(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Depth (F, N) at the posed nodes' face-unit positions ``a``, ``b`` (F, N).

        The depth is the head's where each node *is*, not where it was at rest: the
        turn is then one smooth map of the image plane, the same for every node,
        so nodes a pose brings together (pressed lips, a closed lid, the thin
        triangles at a stretched mouth's corners) turn alike and fold nothing;
        only the map's own stretch (its slope, at most ~0.8 on the nose's
        sides) changes their areas.
        """
        z = head_depth(np.stack([a, b], axis=-1).reshape(-1, 2), self._nose_tip, self.config.nose_depth)
        z = z.reshape(a.shape)
        for idx, coef in self._teeth_planes:
            z[:, idx] = a[:, idx] * coef[0] + b[:, idx] * coef[1] + coef[2]
        return z

    def _turn(self, p: np.ndarray, c: np.ndarray, lim: float) -> np.ndarray:
        """Posed nodes (F, N, 2) turned by the controls' (F, C) yaw and pitch times ``lim`` (float64 out)."""
        fr = self.frame
        yaw = lim * np.deg2rad(c[:, _I["head_yaw"]].astype(np.float64))[:, None]  # (F, 1)
        pitch = lim * np.deg2rad(c[:, _I["head_pitch"]].astype(np.float64))[:, None]
        q = (p - fr.origin) / fr.scale
        a, b = q @ fr.u, q @ fr.v  # (F, N) face units
        ca, cb = head_clamp(a, b)
        for idx, _ in self._teeth_planes:  # the teeth are well inside the head, and rigid: not pulled in
            ca[:, idx], cb[:, idx] = a[:, idx], b[:, idx]
        a, b = ca, cb
        lever = self._posed_depth(a, b) + self.config.turn_depth  # in front of the axes
        cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
        # the displacements written so that a zero angle gives exactly 0 (a row of a batch that
        # does not turn poses bit for bit as it would alone)
        lever1 = lever * cy - a * sy
        da = a * (cy - 1.0) + lever * sy
        db = (b - self.config.head_roll_pivot) * (cp - 1.0) + lever1 * sp
        w = self._head_w[None]
        return p + fr.scale * ((w * da)[..., None] * fr.u + (w * db)[..., None] * fr.v)
