"""One face loader: a photo, its fit and its rig as one :class:`Face`, for every command, the kiosk and batch.

:func:`load_photo_and_fit` reads a photo and its fit.json (or the stored fit, or
fits it); :func:`load_face` adds the rig (stored or new, :func:`facemap.rig.cached_rig`).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import FacemapError

if TYPE_CHECKING:
    from .rig import Rig
    from .store.fitfile import Fit

__all__ = ["Face", "load_face", "load_photo_and_fit"]


@dataclass(frozen=True, eq=False)
class Face:
    """A photo, its fit and its rig: what a command, the kiosk or a batch worker draws.

    Attributes
    ----------
    photo : ndarray of shape (H, W, 3), uint8
        BGR (OpenCV order), top row first.
    fit : Fit
        Its fitted wireframe (photo pixels) and landmarks.
    rig : Rig or None
        Poses ``fit.wireframe``; None where the loader was not asked for one
        (a batch worker sets up rigs per fit, :meth:`facemap.batch.worker.Worker.rig`).
    hit : bool or None
        The fit came from the fit cache (True), was just made (False), or
        from a fit.json given with the photo (None).
    seconds : float
        How long loading (and fitting) took.
    path : Path or None
        The fit.json the fit was read from.
    """

    photo: np.ndarray
    fit: Fit
    rig: Rig | None = None
    hit: bool | None = None
    seconds: float = 0.0
    path: Path | None = None


def load_photo_and_fit(photo_path: str | os.PathLike, fit_path: str | os.PathLike | None = None, *,
                       quiet: bool = False, refit: bool = False, face: int = 0):
    """(photo (H, W, 3) uint8 BGR, Fit) from a photo and its fit.json, or a stored or new fit.

    A fit.json must belong to a photo of the same size (``FacemapError``
    otherwise); its border ring is re-tiled near the face
    (:data:`facemap.wireframe.SURROUND_REACH`).  Without ``fit_path`` the fit comes from
    :func:`facemap.store.fitcache.cached_fit`: a fit stored for this photo's content
    (or a matching ``PHOTO_STEM.fit.json`` beside it) is loaded, otherwise the
    photo is fitted and the fit stored; ``refit`` forces a new fit.  Notes of
    a new fit (several faces ...) go to stderr unless ``quiet``.  ``face``
    picks the photo's face (0, the largest, then by size); a fit.json made
    from another face of the photo is a ``FacemapError``.
    """
    from .store.fitfile import load_fit
    from .image import load_image
    from .wireframe import SURROUND_REACH, retile_surround

    if fit_path:
        photo = load_image(photo_path)
        h, w = photo.shape[:2]
        fit = load_fit(fit_path)
        if (fit.width, fit.height) != (w, h):
            raise FacemapError(f"{fit_path} was fitted to a {fit.width}x{fit.height} photo, but {photo_path} "
                               f"is {w}x{h}")
        made = fit.source.get("face", "0")
        if face and made != str(face):
            raise FacemapError(f"{fit_path} was fitted to face {made} of the photo, not face {face}")
    else:
        from .store.fitcache import cached_fit

        c = cached_fit(photo_path, refit=refit, quiet=quiet, face=face)
        photo, fit = c.photo, c.fit
        h, w = photo.shape[:2]
    # the border ring near the face (older fit files have it on the photo's frame): the photo
    # beyond it is a still backdrop, which keeps what a frame changes near the face
    wf = retile_surround(fit.wireframe, w, h, reach=SURROUND_REACH)
    # a glasses frame in the photo becomes the wireframe's ``glasses`` group, which the rig keeps
    # rigid (and its cache key holds, as it holds every group)
    from .store.lookcache import cached_glasses

    fit = dataclasses.replace(fit, wireframe=cached_glasses(photo, wf))
    return photo, fit


def load_face(photo_path: str | os.PathLike, fit_path: str | os.PathLike | None = None, *,
              quiet: bool = False, refit: bool = False, face: int = 0) -> Face:
    """The :class:`Face` of a photo: :func:`load_photo_and_fit` and the stored (or a new) rig."""
    from .rig.cache import cached_rig

    photo, fit = load_photo_and_fit(photo_path, fit_path, quiet=quiet, refit=refit, face=face)
    return Face(photo, fit, cached_rig(fit.wireframe))
