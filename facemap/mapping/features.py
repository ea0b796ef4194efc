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


def nme(pred: np.ndarray, truth: np.ndarray, idx=None) -> float:
    """Normalised mean error: mean point distance over the outer-eye-corner distance (36-45)."""
    pred = np.asarray(pred, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    norm = np.linalg.norm(truth[36] - truth[45])
    sel = slice(None) if idx is None else idx
    return float(np.linalg.norm(pred[sel] - truth[sel], axis=1).mean() / norm)


def check_face_geometry(features: np.ndarray) -> None:
    """Raise ``FeatureError`` when eye/brow/mouth centres (5, 2) cannot be one upright face.

    The bounds are wide anthropometric ranges (Farkas 1994), in units of the
    eye-centre distance ``d``: the eye line within 30 degrees of horizontal;
    both brows above their eyes by 0.08-0.8 d; the mouth below the eye line
    by 0.6-1.8 d and within 0.5 d of the eyes' midline.
    """
    from ..errors import FeatureError

    f = np.asarray(features, dtype=np.float64)
    if f.shape != (5, 2) or not np.all(np.isfinite(f)):
        raise FeatureError("features must be five finite points")
    el, er, bl, br, m = f
    v = er - el
    d = float(np.linalg.norm(v))
    if d < 4 or v[0] <= 0:
        raise FeatureError("the two eyes coincide or are swapped")
    ang = np.degrees(np.arctan2(v[1], v[0]))
    if abs(ang) > 30:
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
