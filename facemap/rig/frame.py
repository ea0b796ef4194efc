"""The face's own axes: the eye line and its perpendicular, scaled by the eye distance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import Wireframe


@dataclass(frozen=True)
class FaceFrame:
    """The face's own axes in the image.

    Attributes
    ----------
    origin : ndarray of shape (2,)
        Midpoint of the outer eye corners (iBUG 36 and 45), pixels.
    u : ndarray of shape (2,)
        Unit vector along the eye line, towards the image's right.
    v : ndarray of shape (2,)
        Unit vector perpendicular to ``u``, towards the chin.
    scale : float
        Inter-ocular distance (outer eye corners), pixels: the unit of every
        rig distance.
    """

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    scale: float

    def to_face(self, points: np.ndarray) -> np.ndarray:
        """Image pixels (..., 2) -> face units (..., 2): (along u, along v) / scale."""
        q = np.asarray(points, dtype=np.float64) - self.origin
        return np.stack([q @ self.u, q @ self.v], axis=-1) / self.scale

    def to_image(self, d: np.ndarray) -> np.ndarray:
        """Face-unit displacements (..., 2) -> image-pixel displacements (..., 2)."""
        d = np.asarray(d, dtype=np.float64)
        return self.scale * (d[..., 0:1] * self.u + d[..., 1:2] * self.v)


def face_frame(wireframe: Wireframe) -> FaceFrame:
    """The face frame of a wireframe's current nodes (see :class:`FaceFrame`)."""
    p = wireframe.nodes.astype(np.float64)
    a, b = p[wireframe.ibug68[36]], p[wireframe.ibug68[45]]
    d = b - a
    s = float(np.hypot(*d))
    if not s > 1e-6:
        raise ValueError("the wireframe's outer eye corners coincide; cannot rig it")
    u = d / s
    return FaceFrame(origin=0.5 * (a + b), u=u, v=np.array([-u[1], u[0]]), scale=s)
