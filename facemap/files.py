"""Shared file plumbing: atomic writes, and a photo with its fit."""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
from pathlib import Path


from .errors import FacemapError


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    A reader never sees a half-written file, and a failure leaves no file at all.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=path.suffix, dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode("utf-8") if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_photo_and_fit(photo_path: str | os.PathLike, fit_path: str | os.PathLike | None = None, *,
                       quiet: bool = False):
    """(photo (H, W, 3) uint8 BGR, Fit) from a photo and its fit.json, or a fit made now.

    A fit.json must belong to a photo of the same size (``FacemapError``
    otherwise); its border ring is re-tiled onto the photo's frame if it does
    not cover it.  Notes of a new fit (several faces ...) go to stderr unless
    ``quiet``.
    """
    from .fitfile import load_fit
    from .image import load_image
    from .wireframe import retile_surround

    photo = load_image(photo_path)
    h, w = photo.shape[:2]
    if fit_path:
        fit = load_fit(fit_path)
        if (fit.width, fit.height) != (w, h):
            raise FacemapError(f"{fit_path} was fitted to a {fit.width}x{fit.height} photo, but {photo_path} "
                               f"is {w}x{h}")
    else:
        from .mapping.fitting import fit as fit_photo

        fit = fit_photo(photo)
        if not quiet:
            for n in fit.notes:
                print(f"facemap: note: {n}", file=sys.stderr)
    b = fit.wireframe.nodes[fit.wireframe.group("border")]
    if not (b[:, 0].min() <= 0 and b[:, 1].min() <= 0 and b[:, 0].max() >= w and b[:, 1].max() >= h):
        fit = dataclasses.replace(fit, wireframe=retile_surround(fit.wireframe, w, h))
    return photo, fit


__all__ = ["write_atomic", "load_photo_and_fit"]
