"""The five patent features (eye, brow and mouth centres) from 68 iBUG points."""

from __future__ import annotations

import numpy as np

# iBUG 300-W index ranges of each feature, in FEATURE_NAMES order
FEATURE_IBUG = (range(36, 42), range(42, 48), range(17, 22), range(22, 27), range(48, 60))


def features_from_ibug68(points: np.ndarray) -> np.ndarray:
    """Eye_l, eye_r, brow_l, brow_r and mouth centres (5, 2) from (68, 2) points."""
    p = np.asarray(points, dtype=np.float64)
    if p.shape != (68, 2):
        raise ValueError(f"expected (68, 2) iBUG points, got {p.shape}")
    return np.array([p[list(r)].mean(axis=0) for r in FEATURE_IBUG])


#: Depth of the nose tip in front of the jaw's sides (iBUG 1-3 and 13-15), in
#: units of half the jaw width there: Face Mesh's depth on 41 frontal-ish
#: corpus stills and development faces gives 1.31-1.57, mean 1.47 (about
#: 10 cm in front of a 14 cm-wide jaw, as anthropometry has it).
NOSE_DEPTH = 1.47


def yaw_from_ibug68(points: np.ndarray) -> float:
    """Head yaw, degrees, from the nose tip's place between the jaw contour's sides.

    In the eye-levelled frame, ``a`` is the nose tip's (iBUG 30) offset from
    the midpoint of the jaw's sides (means of iBUG 1-3 and 13-15) over half
    the distance between them.  For a head turned by ``yaw`` about a vertical
    axis, seen from far away, the jaw's sides (at depth ``z_j``) and the nose
    tip (``NOSE_DEPTH`` half-widths in front of them) move by ``z sin(yaw)``
    while the half-width shrinks to ``W cos(yaw)``, so
    ``a = NOSE_DEPTH tan(yaw)`` and ``yaw = atan(a / NOSE_DEPTH)``.

    Parameters
    ----------
    points : ndarray of shape (68, 2)
        iBUG 300-W landmarks, pixels (x right, y down), at any roll.

    Returns
    -------
    float
        Degrees in (-90, 90): positive when the nose is on the image's right
        of the jaw's midpoint (the face turned towards the image's right,
        the subject's left), 0 for a frontal face.

    Examples
    --------
    >>> import numpy as np
    >>> p = np.zeros((68, 2)); p[[1, 2, 3], 0] = -50; p[[13, 14, 15], 0] = 50
    >>> p[36], p[45] = (-30, -40), (30, -40)
    >>> round(yaw_from_ibug68(p), 6)
    0.0
    >>> p[30, 0] = 50 * NOSE_DEPTH * np.tan(np.radians(25))
    >>> round(yaw_from_ibug68(p), 6)
    25.0
    """
    p = np.asarray(points, dtype=np.float64)
    if p.shape != (68, 2) or not np.all(np.isfinite(p)):
        raise ValueError(f"expected (68, 2) finite iBUG points, got shape {p.shape}")
    v = p[45] - p[36]
    n = float(np.linalg.norm(v))
    if n == 0:
        raise ValueError("the outer eye corners coincide")
    c, s = v / n
    x = p @ np.array([c, s])  # coordinate along the eye line
    left, right = x[[1, 2, 3]].mean(), x[[13, 14, 15]].mean()
    half = 0.5 * (right - left)
    if half <= 0:
        raise ValueError("the jaw's sides are swapped or coincide")
    a = (x[30] - 0.5 * (left + right)) / half
    return float(np.degrees(np.arctan(a / NOSE_DEPTH)))


def nme(pred: np.ndarray, truth: np.ndarray, idx=None) -> float:
    """Normalised mean error: mean point distance over the outer-eye-corner distance (36-45)."""
    pred = np.asarray(pred, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    norm = np.linalg.norm(truth[36] - truth[45])
    sel = slice(None) if idx is None else idx
    return float(np.linalg.norm(pred[sel] - truth[sel], axis=1).mean() / norm)


def check_face_geometry(features: np.ndarray, *, max_roll: float | None = 30.0) -> None:
    """Raise ``FeatureError`` when eye/brow/mouth centres (5, 2) cannot be one face.

    The bounds are wide anthropometric ranges (Farkas 1994), in units of the
    eye-centre distance ``d``, measured in the face's own frame (x along the
    eye line from the image-left eye, y perpendicular, "down" towards the
    mouth): the eye line within `max_roll` degrees of horizontal; both brows
    above their eyes by 0.08-0.8 d; the mouth below the eye line by 0.6-1.8 d
    and within 0.5 d of the eyes' midline.

    Parameters
    ----------
    features : ndarray of shape (5, 2)
        Eye_l, eye_r, brow_l, brow_r and mouth centres, pixels (x right, y down).
    max_roll : float or None, optional
        Largest roll of the eye line, degrees (default 30: an upright face);
        None accepts any roll, which makes the check one of the face's own
        frame only (eyes above the mouth there, however the photo is turned).
        "Image-left eye" then means the eye on the left when the face is
        turned upright, so an upside-down face is a face, not one with its
        eyes swapped.
    """
    from ..errors import FeatureError

    f = np.asarray(features, dtype=np.float64)
    if f.shape != (5, 2) or not np.all(np.isfinite(f)):
        raise FeatureError("features must be five finite points")
    el, er, bl, br, m = f
    v = er - el
    d = float(np.linalg.norm(v))
    if d < 4 or (max_roll is not None and v[0] <= 0):
        raise FeatureError("the two eyes coincide or are swapped")
    ang = np.degrees(np.arctan2(v[1], v[0]))
    if max_roll is not None and abs(ang) > max_roll:
        raise FeatureError(f"the eye line is tilted {ang:.0f} degrees; an upright face is needed")
    # measure in the face's own frame (x along the eye line, y down)
    c, s = v / d
    R = np.array([[c, s], [-s, c]])
    mid = 0.5 * (el + er)
    el_, er_, bl_, br_, m_ = ((p - mid) @ R.T / d for p in f)
    for name, b, e in (("left", bl_, el_), ("right", br_, er_)):
        up = e[1] - b[1]
        if not (0.08 <= up <= 0.8):
            raise FeatureError(f"the {name} brow lies {up:.2f} eye distances above its eye; a face has 0.15-0.5")
    if not (0.6 <= m_[1] <= 1.8):
        raise FeatureError(f"the mouth lies {m_[1]:.2f} eye distances below the eyes; a face has 0.9-1.4")
    if abs(m_[0]) > 0.5:
        raise FeatureError(f"the mouth is {abs(m_[0]):.2f} eye distances off the face's midline")
