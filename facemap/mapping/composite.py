"""A composite reference face: several faces warped to their mean shape and averaged.

Patent claims 1, 2 and 6: the reference the target is registered against is
not one person but an average, which measurably lowers landmark error across
people (``shared/research/registration-across-people.md``: -29 % before any
registration).  Each photo's features are found, the template wireframe is
placed on it (landmark thin-plate spline, or the patent's affine on the
classic detector), all placements are aligned to the template frame by a
similarity (Procrustes on the 68 landmark nodes), their mean is the
composite's shape, and every photo (and, optionally, its mirror image) is
warped piecewise-affinely through the wireframe onto that mean and averaged.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .affine import AxisAffine
from .detect import detect
from .features import features_from_ibug68
from ..errors import FeatureError, ImageError, NoFaceFound
from ..files import check_output
from ..image import load_image
from ..types import Wireframe
from ..warp import ThinPlateSpline, warp_mesh
from ..wireframe import default_wireframe, retile_surround, save_wireframe, warp_triangles

FRAME = 512


@dataclass(frozen=True, eq=False)
class Composite:
    """A composite face.

    Attributes
    ----------
    image : ndarray of shape (512, 512, 3), uint8 BGR
    wireframe : Wireframe
        The mean shape, in the composite's pixels (the reference wireframe).
    sources : tuple of str
        What went into it (``name`` or ``name (mirrored)``).
    """

    image: np.ndarray
    wireframe: Wireframe
    sources: tuple[str, ...]


def place_template(image_bgr: np.ndarray, *, detector: str = "mesh") -> np.ndarray:
    """Template wireframe nodes (N, 2) placed on the face in ``image_bgr``."""
    tpl = default_wireframe()
    lm = detect(image_bgr, detector=detector)
    if lm.ibug68 is not None:
        tps = ThinPlateSpline.from_estimate(tpl.ibug_points(), lm.ibug68, smoothing=1e-3)
        return tps(tpl.nodes)
    aff = AxisAffine.from_estimate(features_from_ibug68(tpl.ibug_points()), lm.features.points)
    return aff(tpl.nodes)


def _similarity(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """2 x 3 least-squares similarity mapping src (K, 2) onto dst (K, 2) (Umeyama)."""
    m, _ = cv2.estimateAffinePartial2D(src.astype(np.float64), dst.astype(np.float64), method=cv2.LMEDS)
    if m is None:
        raise ValueError("could not align the face to the template")
    return m


def build_composite(images: Sequence, *, names: Sequence[str] | None = None, mirror: bool = True,
                    detector: str = "mesh") -> Composite:
    """Build a composite from photos (paths or BGR arrays); see the module docstring."""
    if len(images) == 0:
        raise ValueError("a composite needs at least one photo")
    names = list(names) if names is not None else [str(i) if not isinstance(i, np.ndarray) else f"image{k}"
                                                   for k, i in enumerate(images)]
    tpl = default_wireframe()
    faces, placed, srcs = [], [], []
    for img, name in zip(images, names):
        try:
            bgr = load_image(img)
        except ImageError as e:
            msg = str(e)
            raise ImageError(msg if isinstance(img, (str, os.PathLike)) else f"{name}: {msg}") from None
        variants = [(bgr, name)]
        if mirror:
            variants.append((np.ascontiguousarray(bgr[:, ::-1]), f"{name} (mirrored)"))
        for im, nm in variants:
            try:
                nodes = place_template(im, detector=detector)
            except (NoFaceFound, FeatureError) as e:
                raise type(e)(f"{name}: {e}") from None  # which of the photos it was
            faces.append(im)
            placed.append(nodes)
            srcs.append(nm)
    # Mean shape in the template frame (similarity removes pose and size).
    aligned = []
    for nodes in placed:
        m = _similarity(nodes[tpl.ibug68], tpl.ibug_points())
        aligned.append(nodes @ m[:, :2].T + m[:, 2])
    mean = np.mean(aligned, axis=0)
    # keep the template's margin ring so the surround stays well shaped
    for g in ("margin", "border"):
        mean[tpl.group(g)] = tpl.nodes[tpl.group(g)]
    # the composite's own frame and the source photos' warps tile to the frame as they always did
    # (min_band=0): the reference is an image to register against, never animated
    ref = retile_surround(tpl.with_nodes(mean.astype(np.float32)), FRAME, FRAME, min_band=0.0)
    tris = warp_triangles(ref)
    acc = np.zeros((FRAME, FRAME, 3), np.float64)
    for im, nodes in zip(faces, placed):
        src = retile_surround(tpl.with_nodes(nodes.astype(np.float32)), im.shape[1], im.shape[0], min_band=0.0)
        acc += warp_mesh(im, src.nodes, ref.nodes, tris, (FRAME, FRAME)).astype(np.float64)
    comp = np.clip(acc / len(faces) + 0.5, 0, 255).astype(np.uint8)
    return Composite(image=comp, wireframe=ref, sources=tuple(srcs))


def save_composite(c: Composite, directory: str | os.PathLike) -> Path:
    """Write ``face.png``, ``face.json`` (the reference wireframe) and ``sources.json``.

    Written into a temporary directory first and moved into place, so a
    failure leaves nothing half-written.
    """
    d = check_output(directory, directory=True)  # a missing parent is an error (the CLI's --mkdir)
    tmp = Path(tempfile.mkdtemp(prefix=".composite-", dir=d.parent))
    try:
        if not cv2.imwrite(str(tmp / "face.png"), c.image):
            raise OSError(f"could not write {tmp / 'face.png'}")
        save_wireframe(c.wireframe, tmp / "face.json", (FRAME, FRAME))
        (tmp / "sources.json").write_text(json.dumps({"sources": list(c.sources)}, indent=1) + "\n")
        d.mkdir(exist_ok=True)
        for f in tmp.iterdir():
            os.replace(f, d / f.name)
    finally:
        for f in tmp.glob("*"):
            f.unlink()
        tmp.rmdir()
    return d
