"""Fits kept by the photo's content: a photo is fitted once, whichever command needs it.

A fit depends on the photo's bytes, the bundled wireframe and composite
reference face, the fit options, which face of the photo was fitted (0, the
largest, unless ``--face N``) and this version of facemap; all of them go
into one key (:func:`fit_key`; face 0 adds nothing to it, so the keys of
fits made before faces were numbered still hold).  A fit made by a command is stored as
``fit.json`` under ``$FACEMAP_CACHE/fits/<key>.json`` (default
``~/.cache/facemap``), and a later command on the same photo loads it
instead of fitting again (about 0.2-0.4 s saved, and with it the detector
models' import and load).

A fit.json *beside* the photo (``PHOTO_STEM.fit.json``, as
``facemap fit photo.jpg -o photo.fit.json`` writes it) is used too, but only
when it was made from this very photo: its ``source.photo_sha256`` must match
(and its ``source.face``, absent for face 0, the face asked for).
facemap never writes beside the photo itself (photo folders may be read-only
or shared); new fits go to the cache.

>>> c = cached_fit("photo.jpg")        # fits and stores, or loads
>>> c.hit, c.path                       # (False, .../fits/3fa9....json) the first time
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._paths import REFERENCE, WIREFRAME
from ..errors import FacemapError

if TYPE_CHECKING:
    from .fitfile import Fit

#: Bumped whenever a change to the fitting makes older cached fits wrong.
CACHE_FORMAT = 3  # 3: fits are untangled (no folded skin triangle)

__all__ = ["CachedFit", "cache_dir", "cached_fit", "fit_key", "photo_digest", "sidecar_path"]


def cache_dir() -> Path:
    """Directory of cached fits: ``$FACEMAP_CACHE/fits`` (default ``~/.cache/facemap/fits``)."""
    from . import cache_root

    return cache_root() / "fits"


def photo_digest(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a photo file's bytes.

    Raises ``FacemapError`` naming the file when it cannot be read.
    """
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except FileNotFoundError:
        raise FacemapError(f"{path}: no such file") from None
    except OSError as e:
        raise FacemapError(f"{path}: cannot read ({e.strerror or e})") from None
    return h.hexdigest()


@lru_cache(maxsize=1)
def _assets_digest() -> str:
    # The wireframe and the composite reference shape every fit; a regenerated
    # asset must not be matched with fits made from the old one.
    from .._version import __version__

    h = hashlib.sha256(f"facemap {__version__} cache {CACHE_FORMAT}\n".encode())
    for p in [WIREFRAME, *sorted(Path(REFERENCE).glob("*"))]:
        if p.is_file():
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _config_text(config) -> str:
    from ..mapping.fitting import FitConfig

    cfg = config if config is not None else FitConfig()
    return json.dumps(dataclasses.asdict(cfg), sort_keys=True, default=str)


def fit_key(digest: str, config=None, face: int = 0) -> str:
    """Cache key (hex) of a photo digest under the fit options ``config`` (FitConfig or None) for face ``face``.

    Face 0 (the largest) adds nothing to the key, so that its keys are those
    of fits made before faces were numbered.
    """
    h = hashlib.sha256()
    parts = (digest, _assets_digest(), _config_text(config)) + ((f"face {int(face)}",) if face else ())
    for part in parts:
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def sidecar_path(photo_path: str | os.PathLike) -> Path:
    """Where a fit.json beside a photo is looked for: ``PHOTO_STEM.fit.json``."""
    p = Path(photo_path)
    return p.with_name(p.stem + ".fit.json")


@dataclass(frozen=True, eq=False)
class CachedFit:
    """A photo and its fit, and where the fit came from.

    Attributes
    ----------
    photo : ndarray of shape (H, W, 3), uint8
        The photo, BGR.
    fit : Fit
    hit : bool
        True when the fit was loaded (cache or sidecar), False when fitted now.
    path : Path or None
        The fit.json loaded or stored (None if storing failed).
    digest : str
        SHA-256 of the photo file.
    """

    photo: np.ndarray
    fit: Fit
    hit: bool
    path: Path | None
    digest: str


def _load_matching(path: Path, digest: str, key: str | None, shape, face: int = 0) -> object | None:
    """The Fit in ``path`` if it belongs to this photo (and key, and face), else None; never raises."""
    from .fitfile import FitFileError, fit_from_json

    try:
        d = json.loads(path.read_text())  # read and parsed once: this is on every command's start
        source = d.get("source") or {}
    except (OSError, ValueError, AttributeError, RecursionError):
        return None
    if not isinstance(source, dict) or source.get("photo_sha256") != digest:
        return None
    if key is not None and source.get("key") != key:
        return None
    if source.get("face", "0") != str(face):
        return None
    try:
        fit = fit_from_json(d, path)
    except FitFileError:
        return None
    if (fit.width, fit.height) != (shape[1], shape[0]):
        return None
    return fit


def cached_fit(photo_path: str | os.PathLike, *, refit: bool = False, config=None,
               directory: str | os.PathLike | None = None, quiet: bool = False, face: int = 0) -> CachedFit:
    """Load the photo and its fit from the cache (or a matching sidecar), or fit it and store it.

    Parameters
    ----------
    photo_path : path
        The photo.
    refit : bool
        Fit again even if a stored fit matches (and replace the stored one).
    config : FitConfig, optional
        Fit options; part of the key, so different options never share a fit.
    directory : path, optional
        Cache directory instead of :func:`cache_dir`.
    quiet : bool
        Do not print a new fit's notes (several faces, ...) to stderr.
    face : int
        Which face: 0 (the largest, default), then by size (``facemap faces``).

    Returns
    -------
    CachedFit

    Raises
    ------
    NoFaceFound, FeatureError
        With the photo's path in the message, as :func:`facemap.fit` raises them
        (:class:`facemap.errors.FaceIndexError` when there are fewer faces than `face` asks for).
    ValueError
        `face` is not an integer >= 0.
    """
    from ..mapping.detect_mesh import check_face_index

    face = check_face_index(face)
    from .fitfile import load_fit, save_fit
    from ..image import load_image

    photo = load_image(photo_path)  # first: its errors name a bad photo best
    digest = photo_digest(photo_path)
    key = fit_key(digest, config, face)
    store = Path(directory) / f"{key}.json" if directory is not None else cache_dir() / f"{key}.json"
    if not refit:
        side = sidecar_path(photo_path)
        # a sidecar was made by the user with options of their choice: the photo must match, not the key
        for path, need_key in ((store, key), (side, None)):
            if path.is_file():
                fit = _load_matching(path, digest, need_key, photo.shape, face)
                if fit is not None:
                    _print_notes(fit, quiet)
                    return CachedFit(photo, fit, True, path, digest)

    from ..errors import FeatureError, NoFaceFound
    from ..mapping.fitting import fit as fit_photo

    try:
        fit = fit_photo(photo, config=config, face=face)
    except (NoFaceFound, FeatureError) as e:
        raise type(e)(f"{photo_path}: {e}") from None
    _print_notes(fit, quiet)
    fit = with_source(fit, digest, key, face)
    try:
        store.parent.mkdir(parents=True, exist_ok=True)
        save_fit(fit, store)
        # the fit as stored (node positions to fit.json's 3 decimals), so that the first command
        # on a photo makes exactly what every later one, loading it, makes
        fit = dataclasses.replace(load_fit(store), landmarks=fit.landmarks)
    except (OSError, FacemapError, ValueError) as e:
        # A cache that cannot be written costs a refit next time, nothing more.
        print(f"facemap: note: cannot store the fit in {store.parent} ({e}); it will be fitted again next time",
              file=sys.stderr)
        store = None
    return CachedFit(photo, fit, False, store, digest)


def _print_notes(fit, quiet: bool) -> None:
    if not quiet:
        for n in fit.notes:
            print(f"facemap: note: {n}", file=sys.stderr)


def with_source(fit, digest: str, key: str | None = None, face: int = 0):
    """``fit`` marked as made from face ``face`` of the photo with SHA-256 ``digest`` (``source`` in fit.json).

    Face 0 is not written (``source.face`` is absent), as in fits made before faces were numbered.
    """
    return dataclasses.replace(fit, source={"photo_sha256": digest, **({"key": key} if key else {}),
                                            **({"face": str(int(face))} if face else {})})
