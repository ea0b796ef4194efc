"""Calibrations kept by their face: how the tracker sees a face is measured once.

:func:`facemap.track.retarget.face_calibration` renders the face in some
thirty poses and tracks each render (detector, mesh and iris nets on every
one): a few seconds before a ``facemap puppet`` draws its first frame, as
long as a ten-second driver takes to track.  The result depends only on the
photo, its fitted wireframe (the rig's key, :func:`facemap.rig.cache.rig_key`,
which covers the rig's code too) and the code that renders and tracks, so it
is stored under ``$FACEMAP_CACHE/calibrations/<key>.npz`` (plain arrays, no
pickle) and loaded the next time.  The key hashes the rig's key, the photo's
pixels and the source of ``facemap/track/``, ``facemap/mapping/`` (the nets'
pre- and post-processing) and ``render/`` (the renders); an edit to any of
them measures afresh.
"""

from __future__ import annotations

import hashlib
import io
import os
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

from .retarget import Calibration, face_calibration

__all__ = ["cached_calibration", "calibration_key"]

_ROOT = Path(__file__).resolve().parents[2]


@lru_cache(maxsize=1)
def _code_digest() -> str:
    h = hashlib.sha256()
    for folder in ("facemap/track", "facemap/mapping", "render"):
        for f in sorted((_ROOT / folder).rglob("*")):
            if f.is_file() and f.suffix in (".py", ".glsl", ".vert", ".frag"):
                h.update(str(f.relative_to(_ROOT)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()


def calibration_key(photo_bgr: np.ndarray, wireframe) -> str:
    """Hex key of the calibration of ``photo_bgr`` fitted with ``wireframe``, under this code."""
    from ..rig.cache import rig_key

    h = hashlib.sha256(_code_digest().encode())
    h.update(rig_key(wireframe).encode())
    a = np.ascontiguousarray(photo_bgr)
    h.update(str((a.dtype, a.shape)).encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _directory(directory) -> Path:
    from ..store.fitcache import cache_dir

    return Path(directory) if directory is not None else cache_dir().parent / "calibrations"


def cached_calibration(photo_bgr: np.ndarray, fit, rig, *, context=None,
                       directory: str | os.PathLike | None = None) -> Calibration:
    """:func:`face_calibration` of this face: loaded if stored, else measured and stored.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    fit : facemap.fitfile.Fit
    rig : facemap.rig.Rig
        The rig of ``fit.wireframe``.
    context : render.context.GLContext, optional
        Draw with this context (when measuring).
    directory : path, optional
        Cache directory (default ``$FACEMAP_CACHE/calibrations``).

    Returns
    -------
    Calibration
        Equal in every array to ``face_calibration(photo_bgr, fit, rig)``.
    """
    key = calibration_key(photo_bgr, fit.wireframe)
    path = _directory(directory) / f"{key}.npz"
    try:
        if path.stat().st_uid == os.getuid():
            with np.load(path, allow_pickle=False) as z:
                if str(z["key"]) == key:
                    return Calibration(bias=z["bias"], closed_ear=z["closed_ear"],
                                       ear_slope=z["ear_slope"] if z["ear_slope"].size else None,
                                       gaze_scale=z["gaze_scale"] if z["gaze_scale"].size else None)
    except (OSError, KeyError, ValueError, EOFError):
        pass  # missing, unreadable or stale: measure again
    cal = face_calibration(photo_bgr, fit, rig, context=context)
    try:
        from ..files import write_atomic

        buf = io.BytesIO()
        empty = np.zeros(0)
        np.savez(buf, key=np.array(key), bias=cal.bias, closed_ear=cal.closed_ear,
                 ear_slope=empty if cal.ear_slope is None else cal.ear_slope,
                 gaze_scale=empty if cal.gaze_scale is None else cal.gaze_scale)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, buf.getvalue())
    except Exception as e:  # noqa: BLE001 - a cache must never fail the command
        print(f"facemap: note: cannot store the calibration in {path.parent} ({e})", file=sys.stderr)
    return cal
