"""The photo's look: what the renderer's mouth and eye shaders need, measured on the photo (CPU).

:func:`mouth_look` (the mouth interior's mask, split and colours) and :func:`eye_look`
(the iris and sclera layers) turn a photo and its fitted wireframe into plain arrays and
per-frame uniforms; ``render`` draws them.
"""

from __future__ import annotations

import numpy as np

from render.scene import Look

from ..rig import face_frame
from ..types import Wireframe
from .eyes import EyeLook, Iris, eye_look, find_iris
from .mouth import LIP_POINTS, MouthLook, mouth_look

__all__ = ["EyeLook", "Iris", "eye_look", "find_iris", "LIP_POINTS", "MouthLook", "mouth_look", "look_of"]


def look_of(photo_bgr: np.ndarray, wireframe: Wireframe, irises: np.ndarray | None = None) -> Look:
    """Everything the renderer draws the mouth and eyes from, measured on ``photo_bgr`` (H, W, 3) uint8.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    wireframe : Wireframe
        Fitted to the photo; its nodes are the rest pose.
    irises : ndarray of shape (2, 3), optional
        Per eye the iris centre (x, y) and radius, photo pixels (see :func:`eye_look`).
    """
    photo = np.asarray(photo_bgr)
    return Look(mouth=mouth_look(photo, wireframe), eyes=eye_look(photo, wireframe, irises),
                scale=float(face_frame(wireframe).scale))
