"""What the renderer is given: plain arrays and per-frame uniforms, behind small protocols.

``render`` imports nothing from the application.  It draws:

* a **mesh** (:class:`Mesh`): rest node positions ``nodes`` (N, 2) float in
  photo pixels (x right, y down, origin at the photo's top-left corner, pixel
  centres at +0.5), triangle index arrays by layer (``layer(name)`` -> (K, 3)
  int) and node index arrays by group (``group(name)`` -> (K,) int);
  ``facemap.types.Wireframe`` is one;
* a **look** (:class:`Look`): the mouth interior's and the eyes' textures,
  rest geometry and per-frame uniforms, measured on the photo by the
  application (``facemap.look``), and the face's scale;
* per frame, the posed node positions (N, 2), same pixels.

Those pixels are converted to GL's clip space in one place,
:func:`render.mesh.view` (the ``u_view`` transform every program applies).

Where a caller gives a mesh but no look (``OffscreenRenderer(photo, wireframe)``),
the renderer asks the **provider** the application registered with
:func:`provide` (``facemap`` registers one when it is imported): the look of a
photo, the face's scale and, for :class:`render.window.FaceWindow`'s number
keys, a rig and its poses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Protocol

import numpy as np

from .errors import RenderError

__all__ = ["Mesh", "Poser", "MouthLook", "EyeLook", "Look", "Provider", "provide", "provider"]


class Mesh(Protocol):
    """A fitted mesh: rest nodes (N, 2) photo pixels, triangles by layer, node indices by group."""

    nodes: np.ndarray
    layers: Mapping[str, np.ndarray]

    def layer(self, name: str) -> np.ndarray: ...

    def group(self, name: str) -> np.ndarray: ...


class MouthLook(Protocol):
    """The mouth interior's per-photo arrays (see ``facemap.look.mouth.MouthLook``)."""

    box: tuple[int, int, int, int]  # (x0, y0, w, h) photo pixels that ``mask`` covers
    mask: np.ndarray  # (h, w, 4) uint8
    origin: np.ndarray  # (2,) mouth units' origin, photo pixels
    axes: np.ndarray  # (2, 2) rows u, v
    unit: float  # pixels per mouth unit
    mid: np.ndarray  # (3,) the lips' rest meeting line
    colours: Mapping[str, np.ndarray]  # linear RGB "lip", "teeth", "skin"
    pressed: np.ndarray | None  # (h, w, 4) uint8 sRGB: the box with pressed lips' inner edges filled, or None

    def frame_uniforms(self, nodes: np.ndarray) -> dict: ...


class EyeLook(Protocol):
    """The eyes' per-photo layers (see ``facemap.look.eyes.EyeLook``)."""

    sclera: np.ndarray  # (h, w, 4) uint8 sRGB atlas, both eyes
    iris: np.ndarray  # (h, w, 4) uint8 sRGB atlas
    boxes: np.ndarray  # (2, 4) each eye's box, photo pixels
    atlas_x: np.ndarray  # (2,) each eye's x offset in the atlas, texels

    @property
    def atlas_size(self) -> tuple[int, int]: ...

    def frame_uniforms(self, nodes: np.ndarray) -> dict: ...


@dataclass(frozen=True, eq=False)
class Look:
    """Per-photo input of the mouth and eye programs.

    Attributes
    ----------
    mouth : MouthLook
    eyes : EyeLook
    scale : float
        The face's scale at rest (the inter-ocular distance), photo pixels.
    """

    mouth: MouthLook
    eyes: EyeLook
    scale: float


class Poser(Protocol):
    """Poses a mesh: a control vector -> node positions (N, 2), photo pixels."""

    def pose(self, controls: np.ndarray) -> np.ndarray: ...


class Provider(Protocol):
    """What the application computes for the renderer from a mesh and its photo."""

    def look(self, photo_bgr: np.ndarray, mesh: Mesh, irises: np.ndarray | None) -> Look: ...

    def scale(self, mesh: Mesh) -> float: ...

    def rig(self, mesh: Mesh) -> Poser: ...

    def poses(self) -> Mapping[str, np.ndarray]: ...


_PROVIDER: list[Provider] = []


def provide(p: Provider) -> None:
    """Register the application's :class:`Provider` (the last one registered is used)."""
    _PROVIDER[:] = [p]


def provider() -> Provider:
    """The registered :class:`Provider`; :class:`RenderError` when there is none."""
    if not _PROVIDER:
        raise RenderError("no look for this mesh: pass look=... (render.scene.Look), or import facemap, "
                          "which provides one")
    return _PROVIDER[0]

