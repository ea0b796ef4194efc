"""Looks kept by their photo and wireframe: a photo's mouth and eye layers are measured once.

:func:`facemap.look.look_of` (the mouth interior's mask and colours, the eyes'
sclera and iris layers) costs a still more than anything else it does after
its imports (about 0.1-0.15 s on two cores).  It depends only on the photo's
pixels, the fitted wireframe, the irises and the code that measures it, so it
is stored under ``$FACEMAP_CACHE/looks/<key>.pickle`` (beside the fits and
rigs) and loaded the next time.  :func:`cached_glasses` does the same for the
glasses a photo's frame shows (:func:`facemap.look.glasses.with_glasses`, about
35 ms of a still), stored as plain node indices (JSON).

The key hashes the photo's array, the wireframe's arrays, the irises and the
source of every module the look is measured with (``facemap/look/``,
``facemap/rig/``, ``facemap/types.py``, ``render/scene.py``): an edited look
never meets an old stored one.  As with the rigs (:mod:`facemap.rig.cache`),
only files owned by this user are loaded, since a pickle runs code when loaded.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..files import read_cached_pickle, write_cached_pickle
from . import cache_root

__all__ = ["cached_look", "cached_glasses", "look_key"]

_PACKAGE = Path(__file__).resolve().parents[1]


@lru_cache(maxsize=1)
def _code_digest() -> str:
    # what look_of runs: the look and rig packages (face frame, eyeballs), the types and render.scene's Look
    files = [*sorted((_PACKAGE / "look").glob("*.py")), *sorted((_PACKAGE / "rig").glob("*.py")),
             _PACKAGE / "types.py", _PACKAGE.parent / "render" / "scene.py"]
    h = hashlib.sha256()
    for f in files:
        h.update(f"{f.parent.name}/{f.name}".encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _update(h, a) -> None:
    a = np.ascontiguousarray(a)
    h.update(str((a.dtype.str, a.shape)).encode())
    h.update(a.tobytes())


def look_key(photo_bgr: np.ndarray, wireframe, irises: np.ndarray | None = None) -> str:
    """Hex key of the look of ``photo_bgr`` (H, W, 3) uint8 under ``wireframe`` and ``irises`` (2, 3) or None."""
    h = hashlib.sha256(_code_digest().encode())
    _update(h, photo_bgr)
    for a in (wireframe.nodes, wireframe.triangles, wireframe.ibug68):
        _update(h, a)
    for table in (wireframe.layers, wireframe.groups):
        for k in sorted(table):
            h.update(k.encode())
            _update(h, np.asarray(table[k], np.int64))
    if irises is None:
        h.update(b"no irises")
    else:
        _update(h, np.asarray(irises, np.float64))
    return h.hexdigest()


def _directory(directory) -> Path:
    return Path(directory) if directory is not None else cache_root() / "looks"


def cached_look(photo_bgr: np.ndarray, wireframe, irises: np.ndarray | None = None, *,
                directory: str | os.PathLike | None = None):
    """The look of ``photo_bgr`` under ``wireframe``: loaded if stored, else measured and stored.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    wireframe : Wireframe
        Fitted to the photo; its nodes are the rest pose.
    irises : ndarray of shape (2, 3), optional
        Per eye the iris centre (x, y) and radius, photo pixels.
    directory : path, optional
        Cache directory (default ``$FACEMAP_CACHE/looks``).

    Returns
    -------
    render.scene.Look
        Equal in every array and number to ``facemap.look.look_of(photo_bgr, wireframe, irises)``.
    """
    photo = np.asarray(photo_bgr)
    key = look_key(photo, wireframe, irises)
    path = _directory(directory) / f"{key}.pickle"
    state = read_cached_pickle(path, key)
    if state is not None and "look" in state:
        return state["look"]
    from ..look import look_of

    look = look_of(photo, wireframe, irises)
    write_cached_pickle(path, {"key": key, "look": look}, "the look")
    return look


#: the groups :func:`facemap.look.glasses.with_glasses` adds (its GROUP and OPAQUE_GROUP; tests/test_glasses.py
#: holds them equal): named here so that a stored answer is read without importing the glasses finder
_GLASSES_GROUPS = ("glasses", "glasses_opaque")


def cached_glasses(photo_bgr: np.ndarray, wireframe, *, directory: str | os.PathLike | None = None):
    """``with_glasses(photo_bgr, wireframe)``: the groups it adds loaded if stored, else found and stored.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    wireframe : Wireframe
        Fitted to the photo.
    directory : path, optional
        Cache directory (default ``$FACEMAP_CACHE/looks``).

    Returns
    -------
    Wireframe
        Equal to :func:`facemap.look.glasses.with_glasses`'s: ``wireframe`` itself
        when the photo shows no frame, else a copy with the groups ``glasses``
        (and ``glasses_opaque``).  Stored as JSON lists of node indices (no
        pickle: any owner's file may be read; JSON, not ``.npz``, so that a still
        does not import ``zipfile`` for a few hundred numbers).
    """
    from ..errors import FacemapError
    from ..types import Wireframe

    if _GLASSES_GROUPS[0] in wireframe.groups:
        return wireframe
    photo = np.asarray(photo_bgr)
    key = look_key(photo, wireframe, None)
    path = _directory(directory) / f"glasses-{key}.json"
    n = len(wireframe.nodes)
    try:
        stored = json.loads(path.read_bytes())
        if stored["key"] == key:
            added = {name: np.asarray(stored[name], np.int32) for name in _GLASSES_GROUPS if name in stored}
            if all(a.ndim == 1 and np.all((a >= 0) & (a < n)) for a in added.values()):
                if not added:
                    return wireframe
                return Wireframe(wireframe.nodes, wireframe.triangles, wireframe.layers,
                                 {**wireframe.groups, **added}, wireframe.ibug68)
    except (OSError, ValueError, KeyError, TypeError):
        pass  # missing, unreadable or stale: look again
    from ..look.glasses import with_glasses

    out = with_glasses(photo, wireframe)
    added_lists = {name: np.asarray(out.groups[name]).astype(int).tolist()
                   for name in _GLASSES_GROUPS if name in out.groups}
    try:
        from ..files import write_atomic

        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({"key": key, **added_lists}).encode())
    except (OSError, FacemapError) as e:
        print(f"facemap: note: cannot store the glasses in {path.parent} ({e})", file=sys.stderr)
    return out
