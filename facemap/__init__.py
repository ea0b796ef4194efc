"""facemap: map a frontal face photo onto a DECface-style wireframe and animate it.

Public API: ``fit(image) -> Fit`` (``facemap.mapping.fitting``), ``register(fixed, moving)
-> Registration`` (``facemap.mapping.registration``), ``Wireframe`` and
``default_wireframe()``, ``load_image``.  Coordinates everywhere are image
pixels, x right, y down, origin top-left (``facemap.types``).
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from ._version import __version__  # noqa: F401 - facemap.__version__

_EXPORTS = {
    "fit": "facemap.mapping.fitting",
    "FitConfig": "facemap.mapping.fitting",
    "Fit": "facemap.store.fitfile",
    "load_fit": "facemap.store.fitfile",
    "save_fit": "facemap.store.fitfile",
    "register": "facemap.mapping.registration",
    "Registration": "facemap.mapping.registration",
    "Wireframe": "facemap.types",
    "Landmarks": "facemap.types",
    "default_wireframe": "facemap.wireframe",
    "load_image": "facemap.image",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    # Lazy, so `facemap --help` does not pay for OpenCV and SciPy imports.
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'facemap' has no attribute {name!r}")
    return getattr(import_module(mod), name)


class _Provider:
    """What the renderer (``render``, which imports nothing from facemap) asks the app for.

    Registered with :func:`render.scene.provide` on import: a photo's look
    (:mod:`facemap.look`, stored by :mod:`facemap.store.lookcache`), the face's scale and the rig's poses (:mod:`facemap.rig`).
    """

    def look(self, photo_bgr, mesh, irises):
        # stored per photo and wireframe: measuring it costs a still more than its drawing
        from .store.lookcache import cached_look

        return cached_look(photo_bgr, mesh, irises)

    def scale(self, mesh) -> float:
        from .rig import face_frame

        return float(face_frame(mesh).scale)

    def rig(self, mesh):
        from .rig import Rig

        return Rig(mesh)

    def poses(self):
        from .rig import POSES

        return POSES


def _provide() -> None:
    from render.scene import provide

    provide(_Provider())


_provide()
