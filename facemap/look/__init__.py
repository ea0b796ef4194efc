"""The photo's look: what the renderer's mouth and eye shaders need, measured on the photo (CPU).

:func:`mouth_look` (the mouth interior's mask, split and colours) and :func:`eye_look`
(the iris and sclera layers) turn a photo and its fitted wireframe into plain arrays and
per-frame uniforms; ``render`` draws them.
"""

from __future__ import annotations

from .eyes import EyeLook, Iris, eye_look, find_iris
from .mouth import LIP_POINTS, MouthLook, mouth_look

__all__ = ["EyeLook", "Iris", "eye_look", "find_iris", "LIP_POINTS", "MouthLook", "mouth_look"]
