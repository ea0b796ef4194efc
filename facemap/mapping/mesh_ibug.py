"""MediaPipe Face Mesh (468 vertices) to iBUG 300-W (68 points), and named vertex groups.

The correspondence
------------------
:data:`MESH_TO_IBUG68` gives, for each of the 68 iBUG 300-W points (jaw 0-16,
brows 17-26, nose 27-35, eyes 36-47, outer lips 48-59, inner lips 60-67;
"left" = the image's left, so 36 is the outer corner of the eye on the
image's left, which is the subject's right eye and mesh vertex 33), either
one mesh vertex or a fixed weighted mean of two vertices.

Where it comes from.  The starting point was the 68-vertex subset that is
widely used in public code to turn Face Mesh output into dlib-style
landmarks (it picks the mesh vertex nearest each iBUG point; e.g. jaw
``162, 234, 93, 58, 172, ...``, brows ``70/71, 63, 105, 66, 107``, eyes
``33, 160, 158, 133, 153, 144``, mouth ``61, 39, 37, 0, ...``).  Each entry
was then checked against the 300-W markup's definitions of the points,
using the geometry of MediaPipe's canonical face model
(``canonical_face_model.obj``, Apache-2.0) seen from the front, and
changed where the single vertex is not the anatomical point:

* Jaw (0-16): 300-W spaces the 17 jaw points evenly along the face contour
  from the ear at eye-corner height (0, 16) to the chin (8).  Vertex 162 of
  the common table is at brow height, so 0/16 are 127/356 (at the outer eye
  corners' height in the canonical model), 8 is 152 (menton), and 1-7 are
  placed at equal arc length along the face-oval vertices 127-234-93-132-58-
  172-136-150-149-176-148-152 of the canonical face, as the weighted mean of
  the two oval vertices they fall between (weights rounded to 0.1).
* Brows (17-26): 17/26 are the tail tips and 21/22 the inner heads of the
  brows, which lie between the mesh's upper and lower brow contours, so they
  are the mean of the two contours' end vertices (70 and 46, 107 and 55, and
  their mirrors); 18-20 are evenly spaced between them along the upper
  contour (63-105-66-107).
* Nose: the bridge 27-30 runs evenly from the nasion between the eyes (168)
  to the pronasale (4, the most anterior vertex of the canonical model);
  28 and 29 are blends of the bridge vertices 6/197 and 195/5 at even
  spacing.  The base 31-35 is the mesh's nostril-base line 98-97-2-326-327
  (alar base, between, subnasale); the common table's 75/305 lie inside the
  nostrils.
* Eyes (36-47): the eye-contour vertices nearest 1/3 and 2/3 of each lid's
  length (160, 158 / 144, 153 and mirrors); corners 33, 133, 362, 263.
* Lips: corners 61/291 (outer) and 78/308 (inner), centres 0/17 and 13/14,
  the cupid's-bow peaks 37/267 (50/52), 49/53 half way between corner and
  peak (mean of 40 and 39, and mirrors), 55-59 and 61-63, 65-67 at even
  spacing along the mesh's lip contours (the common table's 82/87 for 61/67
  sit next to the centre vertex, not half way).

The weights are fixed numbers derived from the canonical model, not fitted
to any labelled photo; the result was checked by eye on overlays of the mesh,
this table and dlib's 68 points.  On the six frontal development photos
with dlib-predicted landmarks (``../shared/faces``) the NME (mean distance
over the outer-eye-corner distance) is 0.026-0.038 on the inner 51 points
(mean 0.033) and 0.036-0.059 on all 68 (mean 0.043), comparable to dlib's
own 0.03-0.05 against manual annotation (``tests/test_detect_mesh.py``).
The jaw is the least well defined part (0.055-0.12: the two trace the
cheek silhouette differently, and dlib's jaw is unreliable under hair or a
collar), hence the separate inner-51 figure.
The table is left-right symmetric: mirroring a face maps each entry onto its
iBUG mirror (checked by the tests with :data:`MESH_MIRROR`).

Vertex groups
-------------
The named groups (:data:`MESH_GROUPS`) are ordered chains of vertex indices
taken from MediaPipe's ``FACEMESH_*`` connection sets
(``mediapipe/python/solutions/face_mesh_connections.py``, Apache-2.0),
ordered from the image's left to its right (or, for closed loops, clockwise
on screen starting at the top), named with the image's left/right like
:mod:`facemap.types` (``eye_l`` is MediaPipe's ``RIGHT_EYE``).

References
----------
Kartynnik et al. 2019, "Real-time Facial Surface Geometry from Monocular
Video on Mobile GPUs", arXiv:1907.06724 (Face Mesh topology).
Sagonas et al. 2016, "300 Faces In-The-Wild Challenge: database and
results", Image and Vision Computing 47 (the 68-point markup).
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Mapping, Union

import numpy as np

__all__ = [
    "N_MESH",
    "MESH_TO_IBUG68",
    "IBUG68_MIRROR",
    "MESH_GROUPS",
    "MESH_MIRROR",
    "ibug68_weights",
    "ibug68_from_mesh",
]

N_MESH = 468

Entry = Union[int, tuple[tuple[int, float], ...]]


def _mix(*pairs: tuple[int, float]) -> tuple[tuple[int, float], ...]:
    return tuple(pairs)


#: iBUG point -> mesh vertex, or ((vertex, weight), ...) with weights summing to 1.
MESH_TO_IBUG68: tuple[Entry, ...] = (
    # jaw 0-16: ear at eye height -> chin -> ear, even arc length along the oval
    127,
    _mix((234, 0.8), (93, 0.2)),
    _mix((93, 0.7), (132, 0.3)),
    _mix((132, 0.7), (58, 0.3)),
    _mix((58, 0.6), (172, 0.4)),
    _mix((172, 0.2), (136, 0.8)),
    _mix((150, 0.6), (149, 0.4)),
    _mix((176, 0.6), (148, 0.4)),
    152,
    _mix((400, 0.6), (377, 0.4)),
    _mix((379, 0.6), (378, 0.4)),
    _mix((397, 0.2), (365, 0.8)),
    _mix((288, 0.6), (397, 0.4)),
    _mix((361, 0.7), (288, 0.3)),
    _mix((323, 0.7), (361, 0.3)),
    _mix((454, 0.8), (323, 0.2)),
    356,
    # brow on the image's left 17-21: tail tip, upper contour, inner head
    _mix((70, 0.5), (46, 0.5)),
    63,
    _mix((105, 0.7), (66, 0.3)),
    _mix((66, 0.6), (107, 0.4)),
    _mix((107, 0.5), (55, 0.5)),
    # brow on the image's right 22-26: inner head ... tail tip
    _mix((336, 0.5), (285, 0.5)),
    _mix((296, 0.6), (336, 0.4)),
    _mix((334, 0.7), (296, 0.3)),
    293,
    _mix((300, 0.5), (276, 0.5)),
    # nose bridge 27-30: nasion -> pronasale
    168,
    _mix((6, 0.4), (197, 0.6)),
    _mix((195, 0.6), (5, 0.4)),
    4,
    # nose base 31-35: alar base, between, subnasale, between, alar base
    98,
    97,
    2,
    326,
    327,
    # eye on the image's left 36-41: outer corner, upper lid, inner corner, lower lid
    33,
    160,
    158,
    133,
    153,
    144,
    # eye on the image's right 42-47: inner corner, upper lid, outer corner, lower lid
    362,
    385,
    387,
    263,
    373,
    380,
    # outer lips 48-59: corner, upper lip to the other corner, lower lip back
    61,
    _mix((40, 0.5), (39, 0.5)),
    37,
    0,
    267,
    _mix((270, 0.5), (269, 0.5)),
    291,
    321,
    _mix((314, 0.7), (405, 0.3)),
    17,
    _mix((84, 0.7), (181, 0.3)),
    91,
    # inner lips 60-67: corner, upper lip, corner, lower lip
    78,
    81,
    13,
    311,
    308,
    402,
    14,
    178,
)

#: iBUG point -> its mirror image point (left-right swap), as in 300-W flipping.
IBUG68_MIRROR: tuple[int, ...] = (
    tuple(range(16, -1, -1))
    + tuple(range(26, 16, -1))
    + (27, 28, 29, 30, 35, 34, 33, 32, 31)
    + (45, 44, 43, 42, 47, 46, 39, 38, 37, 36, 41, 40)
    + (54, 53, 52, 51, 50, 49, 48, 59, 58, 57, 56, 55)
    + (64, 63, 62, 61, 60, 67, 66, 65)
)


def _chain(*v: int) -> tuple[int, ...]:
    return tuple(v)


#: Named mesh-vertex chains (image-left to image-right, or clockwise loops).
MESH_GROUPS: Mapping[str, tuple[int, ...]] = MappingProxyType(
    {
        # Closed loop, clockwise on screen from the top of the forehead.
        "face_oval": _chain(
            10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377,
            152, 148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109,
        ),
        # Lower part of the oval, ear at eye height to ear through the chin.
        "jaw": _chain(127, 234, 93, 132, 58, 172, 136, 150, 149, 176, 148, 152,
                      377, 400, 378, 379, 365, 397, 288, 361, 323, 454, 356),
        # Eye on the image's left (MediaPipe RIGHT_EYE): outer corner 33 -> inner corner 133.
        "eye_l_upper": _chain(33, 246, 161, 160, 159, 158, 157, 173, 133),
        "eye_l_lower": _chain(33, 7, 163, 144, 145, 153, 154, 155, 133),
        # Eye on the image's right (MediaPipe LEFT_EYE): inner corner 362 -> outer corner 263.
        "eye_r_upper": _chain(362, 398, 384, 385, 386, 387, 388, 466, 263),
        "eye_r_lower": _chain(362, 382, 381, 380, 374, 373, 390, 249, 263),
        # Brows: upper and lower contour, tail -> head on the left, head -> tail on the right.
        "brow_l_upper": _chain(70, 63, 105, 66, 107),
        "brow_l_lower": _chain(46, 53, 52, 65, 55),
        "brow_r_upper": _chain(336, 296, 334, 293, 300),
        "brow_r_lower": _chain(285, 295, 282, 283, 276),
        # Lips, corner to corner.
        "lips_outer_upper": _chain(61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291),
        "lips_outer_lower": _chain(61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291),
        "lips_inner_upper": _chain(78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308),
        "lips_inner_lower": _chain(78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308),
        # Nose: bridge top to tip, tip down the columella, nostril base, and
        # the outline of the nose wings and tip (MediaPipe's FACEMESH_NOSE).
        "nose_bridge": _chain(168, 6, 197, 195, 5, 4),
        "nose_columella": _chain(4, 1, 19, 94, 2),
        "nose_base": _chain(98, 97, 2, 326, 327),
        "nose_outline": _chain(98, 64, 48, 115, 220, 45, 4, 275, 440, 344, 278, 294, 327),
    }
)


def _mirror_pairs() -> dict[int, int]:
    # Left-right pairs read off the groups: the left chain reversed is the
    # right chain, the loop is symmetric about its top (10) and bottom (152).
    m: dict[int, int] = {}

    def pair(a, b):
        for x, y in zip(a, b):
            m[x] = y
            m[y] = x

    g = MESH_GROUPS
    oval = g["face_oval"]
    pair(oval[1:18], oval[35:18:-1])
    for v in (10, 152):
        m[v] = v
    pair(g["eye_l_upper"], g["eye_r_upper"][::-1])
    pair(g["eye_l_lower"], g["eye_r_lower"][::-1])
    pair(g["brow_l_upper"], g["brow_r_upper"][::-1])
    pair(g["brow_l_lower"], g["brow_r_lower"][::-1])
    for k in ("lips_outer_upper", "lips_outer_lower", "lips_inner_upper", "lips_inner_lower",
              "nose_base", "nose_outline"):
        c = g[k]
        pair(c, c[::-1])
    for k in ("nose_bridge", "nose_columella"):
        for v in g[k]:
            m[v] = v
    return m


#: mesh vertex -> its left-right mirror vertex, for every vertex in MESH_GROUPS.
MESH_MIRROR: Mapping[int, int] = MappingProxyType(_mirror_pairs())


def ibug68_weights() -> tuple[np.ndarray, np.ndarray]:
    """The correspondence as arrays: vertex indices and weights, both (68, 2).

    Entries with one vertex have weights ``(1, 0)`` and repeat the index.
    """
    idx = np.zeros((68, 2), dtype=np.intp)
    w = np.zeros((68, 2), dtype=np.float64)
    for i, e in enumerate(MESH_TO_IBUG68):
        if isinstance(e, int):
            idx[i] = e
            w[i] = (1.0, 0.0)
        else:
            for j, (v, wt) in enumerate(e):
                idx[i, j] = v
                w[i, j] = wt
    return idx, w


_IDX, _W = ibug68_weights()


def ibug68_from_mesh(points468: np.ndarray) -> np.ndarray:
    """The 68 iBUG 300-W landmarks of a Face Mesh.

    Parameters
    ----------
    points468 : array_like of shape (468, D), D = 2 or 3
        Mesh vertices in MediaPipe's order, in any units (image pixels for
        :class:`facemap.mapping.detect_mesh.MeshResult`).  With D = 3 the depth is
        combined with the same weights.

    Returns
    -------
    ndarray of shape (68, D), float32
        Landmarks in the same units, iBUG order (jaw 0-16, brows 17-26, nose
        27-35, eyes 36-47, lips 48-67; 36 is on the image's left).

    Raises
    ------
    ValueError
        `points468` does not have shape (468, 2) or (468, 3), or is not finite.

    References
    ----------
    Sagonas et al. 2016, "300 Faces In-The-Wild Challenge: database and
    results", Image and Vision Computing 47.
    """
    p = np.asarray(points468, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] != N_MESH or p.shape[1] not in (2, 3):
        raise ValueError(f"points468 must have shape (468, 2) or (468, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points468 contains NaN or infinite values")
    out = (p[_IDX] * _W[:, :, None]).sum(axis=1)
    return out.astype(np.float32)
