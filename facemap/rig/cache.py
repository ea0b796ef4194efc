"""Rigs kept by their wireframe: a face's rig is set up once, whichever command needs it.

Setting up a :class:`facemap.rig.Rig` solves its harmonic fields and checks
every control's range for folded triangles on this face, which costs far
more than anything else a command does before its first frame.  The result
depends only on the fitted wireframe, the rig's configuration and the rig's
code, so it is stored under ``$FACEMAP_CACHE/rigs/<key>.pickle`` (beside the
fits of :mod:`facemap.store.fitcache`) and loaded the next time.

The key hashes the wireframe's arrays and groups (the ``glasses`` group of a
frame found in the photo among them, :mod:`facemap.look.glasses`), the
configuration (``rigid_glasses`` included) and the source of the
``facemap/rig/`` package (its controls included): an edited rig never meets
an old stored one, nor a face's rig with glasses the same face's without.
Only files owned by this user are loaded (a pickle runs code when loaded, so
a cache others can write to is not trusted).
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

from ..files import read_cached_pickle, write_cached_pickle
from ..store import cache_root

__all__ = ["cached_rig", "rig_key"]


@lru_cache(maxsize=1)
def _code_digest() -> str:
    h = hashlib.sha256()
    # every module of the rig package (the controls included), in a fixed order
    files = sorted(Path(__file__).parent.glob("*.py"))
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def rig_key(wireframe, config=None) -> str:
    """Hex key of a rig for ``wireframe`` under ``config`` (RigConfig or None) and this rig code."""
    import numpy as np

    h = hashlib.sha256(_code_digest().encode())
    h.update(repr(config).encode())
    wf = wireframe
    for a in (wf.nodes, wf.triangles, wf.ibug68):
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    for table in (wf.layers, wf.groups):
        for k in sorted(table):
            h.update(k.encode())
            h.update(np.ascontiguousarray(table[k], np.int64).tobytes())
    return h.hexdigest()


def _directory(directory) -> Path:
    return Path(directory) if directory is not None else cache_root() / "rigs"


def cached_rig(wireframe, config=None, *, directory: str | os.PathLike | None = None):
    """The rig of ``wireframe``: loaded if stored, else set up and stored.

    Parameters
    ----------
    wireframe : Wireframe
        Fitted to a photo (surround tiled), as :class:`facemap.rig.Rig` takes it.
    config : RigConfig, optional
    directory : path, optional
        Cache directory (default ``$FACEMAP_CACHE/rigs``).

    Returns
    -------
    Rig
        Equal in every array to ``Rig(wireframe, config)``.
    """
    from .assembly import Rig

    key = rig_key(wireframe, config)
    path = _directory(directory) / f"{key}.pickle"
    state = read_cached_pickle(path, key)
    if state is not None:
        try:
            rig = Rig.__new__(Rig)
            rig.__dict__.update(state["attributes"])
            rig.wireframe = wireframe  # the key holds it: the same arrays the rig was set up on
            return rig
        except (KeyError, TypeError, ValueError, AttributeError):
            pass  # not a rig's state: set it up again
    rig = Rig(wireframe, config)
    # the rig's own arrays; the wireframe (its frozen tables do not pickle) is the caller's
    attributes = {k: v for k, v in vars(rig).items() if v is not wireframe}
    write_cached_pickle(path, {"key": key, "attributes": attributes}, "the rig")
    return rig
