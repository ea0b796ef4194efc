"""facemap: map a frontal face photo onto a DECface-style wireframe and animate it.

Public API: ``fit(image) -> Fit`` (``facemap.mapping.fitting``), ``register(fixed, moving)
-> Registration`` (``facemap.mapping.registration``), ``Wireframe`` and
``default_wireframe()``, ``load_image``.  Coordinates everywhere are image
pixels, x right, y down, origin top-left (``facemap.types``).
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "fit": "facemap.mapping.fitting",
    "FitConfig": "facemap.mapping.fitting",
    "Fit": "facemap.fitfile",
    "load_fit": "facemap.fitfile",
    "save_fit": "facemap.fitfile",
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
