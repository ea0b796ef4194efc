"""Feature detection behind one interface: ``detect(image, detector=...)``.

Backends
--------
``mesh`` (default)
    BlazeFace box, then MediaPipe Face Mesh (468 points) through OpenCV DNN;
    gives all 68 iBUG landmarks (``facemap.mapping.detect_mesh``).
``classic``
    The patent-style detector: Haar cascades for face and eye candidates,
    projections for eyes, brows and mouth (``facemap.mapping.detect_classic``).

When the mesh models have not been fetched, ``mesh`` falls back to
``classic`` with a warning that says how to fetch them.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import NoFaceFound
from .features import check_face_geometry, features_from_ibug68
from ..types import Features, Landmarks

DETECTORS = ("mesh", "classic")


def detect(image_bgr: np.ndarray, *, detector: str = "mesh", face: int = 0) -> Landmarks:
    """Find a face's features (and landmarks, where the backend has them).

    Parameters
    ----------
    image_bgr : ndarray of shape (H, W, 3), uint8
    detector : {"mesh", "classic"}
    face : int, optional
        Which face: 0 (default) is the largest, then by size
        (:func:`facemap.mapping.detect_mesh.find_faces` lists them).  The
        ``classic`` detector has only face 0.

    Returns
    -------
    Landmarks
        ``scheme`` says which backend actually ran (``classic`` after a fallback).
        With ``mesh`` the face may be at any roll or upside down; points are
        in the photo's pixels.
    """
    from .detect_mesh import check_face_index

    if detector not in DETECTORS:
        raise ValueError(f"unknown detector {detector!r}; choose one of {', '.join(DETECTORS)}")
    face = check_face_index(face)
    if detector == "classic":
        from .detect_classic import detect_classic

        if face:
            raise ValueError("the classic detector finds only the largest face (face 0); use the mesh detector")
        return detect_classic(image_bgr)
    from .models import ModelsMissing

    try:
        return _detect_mesh(image_bgr, face)
    except ModelsMissing as e:
        if face:
            raise ValueError(f"{e}\n(face {face} needs the mesh detector)") from None
        warnings.warn(f"{e}\nFalling back to the classic detector.", RuntimeWarning, stacklevel=2)
        from .detect_classic import detect_classic

        lm = detect_classic(image_bgr)
        return Landmarks(lm.features, lm.ibug68, lm.points, lm.scheme, lm.n_faces,
                         lm.notes + ("mesh models missing: used the classic detector",))


def _detect_mesh(image_bgr: np.ndarray, face: int = 0) -> Landmarks:
    from .detect_mesh import detect_mesh

    r = detect_mesh(image_bgr, face=face)
    # any roll: the fit levels the face (facemap.mapping.fitting)
    check_face_geometry(features_from_ibug68(r.ibug68), max_roll=None)
    feats = Features(
        points=features_from_ibug68(r.ibug68),
        confidence=np.full(5, float(np.clip(r.score, 0, 1)), dtype=np.float32),
        face_box=tuple(float(v) for v in r.face_box),
    )
    if face:
        notes = (f"{r.n_faces} faces found; using face {face} (0 is the largest)",)
    else:
        notes = (f"{r.n_faces} faces found; using the largest",) if r.n_faces > 1 else ()
    return Landmarks(features=feats, ibug68=r.ibug68, points=r.points, scheme="mesh", n_faces=r.n_faces, notes=notes)


__all__ = ["detect", "DETECTORS", "NoFaceFound"]
