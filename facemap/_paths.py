"""Where facemap's bundled files live (assets/, shaders/), installed or from a checkout."""

from __future__ import annotations

import os
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent


def _locate(name: str) -> Path:
    # A checkout (or editable install) has assets/ and shaders/ beside the package;
    # an installed wheel has them inside it, as facemap/assets and facemap/shaders.
    here = _ROOT / name
    if here.is_dir():
        return here
    return Path(__file__).resolve().parent / name


ASSETS = _locate("assets")
SHADERS = _locate("shaders")
WIREFRAME = ASSETS / "wireframe" / "face.json"
REFERENCE = ASSETS / "reference"


def model_dir() -> Path:
    """Cache directory of downloaded model files (``FACEMAP_MODELS`` overrides)."""
    env = os.environ.get("FACEMAP_MODELS")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "facemap" / "models"


def corpus_dir() -> Path:
    """Cache directory of the fetched face corpus (``FACEMAP_CORPUS`` overrides).

    ``scripts/fetch_faces.py`` fills it, flat: ``corpus_dir() / "audrey.jpg"``,
    ``corpus_dir() / "franck.mp4"``; default ``$XDG_CACHE_HOME/facemap/corpus``
    (``~/.cache/facemap/corpus``).
    """
    env = os.environ.get("FACEMAP_CORPUS")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "facemap" / "corpus"
