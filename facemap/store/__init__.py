"""What facemap keeps on disk: fit files (:mod:`.fitfile`) and the fit cache (:mod:`.fitcache`).

The rig cache sits with the rig (:mod:`facemap.rig.cache`), beside the fits; atomic file
writes are :mod:`facemap.files`.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_root"]


def cache_root() -> Path:
    """Where facemap's caches live: ``$FACEMAP_CACHE``, else ``$XDG_CACHE_HOME/facemap`` (``~/.cache/facemap``).

    The fits, rigs and looks each have a folder in it.  Here rather than in
    :mod:`.fitcache`, so that a still reading a stored look and rig does not
    import the fit cache.
    """
    env = os.environ.get("FACEMAP_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "facemap"
