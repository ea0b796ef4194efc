"""Animation controls: the few numbers that pose a face at one instant.

A control vector is an ndarray of shape (C,), float32, in the order of
``CONTROL_NAMES``.  Speech (visemes, coarticulation, blinks, idle motion)
produces control tracks; ``facemap.rig`` turns a control vector into node
positions scaled to the fitted face.  Distances are in units of the face's
inter-ocular distance (outer eye corners), so one pose fits every photo size.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

#: name -> (neutral value, lowest, highest)
CONTROLS: dict[str, tuple[float, float, float]] = {
    "jaw_open": (0.0, 0.0, 1.0),  # 1 = jaw fully dropped (about 0.35 eye distances at the chin)
    "lip_width": (0.0, -1.0, 1.0),  # +1 = corners pulled wide (EE), -1 = narrowed (OO)
    "lip_round": (0.0, 0.0, 1.0),  # 1 = lips rounded and pushed forward (O, U, W)
    "upper_lip_raise": (0.0, 0.0, 1.0),  # 1 = upper lip lifted off the teeth (F, V, S)
    "lower_lip_drop": (0.0, 0.0, 1.0),  # 1 = lower lip curled down, showing lower teeth
    "lip_close": (0.0, 0.0, 1.0),  # 1 = lips pressed together whatever the jaw does (P, B, M)
    "smile": (0.0, 0.0, 1.0),  # 1 = corners up and out, cheeks lifted, a slight squint (AU12+6)
    "blink_l": (0.0, 0.0, 1.0),  # 1 = image-left upper lid fully down
    "blink_r": (0.0, 0.0, 1.0),  # 1 = image-right upper lid fully down
    "head_dx": (0.0, -1.0, 1.0),  # idle head shift, eye distances
    "head_dy": (0.0, -1.0, 1.0),
    "head_roll": (0.0, -30.0, 30.0),  # idle head roll, degrees
    # Expressions (issue 12), each one muscle group of Waters' (1987) model or
    # a FACS-like blend of them, posed as a displacement field in face units.
    # 0 is rest for all of them, so a speech track that never names them
    # leaves the face as before; they add to the speech controls (a smiling
    # face still says "oo").
    "brow_raise": (0.0, 0.0, 1.0),  # 1 = both brows up, forehead lifts (frontalis, AU1+2)
    "brow_frown": (0.0, 0.0, 1.0),  # 1 = brows down and drawn together (corrugator, AU4)
    "sad": (0.0, 0.0, 1.0),  # 1 = mouth corners down (depressor anguli oris, AU15), inner brows up (AU1)
    "surprise": (0.0, 0.0, 1.0),  # 1 = brows up, upper lids wide (AU5), jaw a little open (AU26)
    "anger": (0.0, 0.0, 1.0),  # 1 = brows down and in, lids tense, lips pressed (AU4+5+7+23)
    "disgust": (0.0, 0.0, 1.0),  # 1 = upper lip and nose wings raised (levator labii, AU9+10)
    # Gaze, in image terms so a caller need not know which eye is which:
    # +1 = the irises at the image-right end of their travel (the face looks
    # toward the viewer's right); -1 the image-left end.
    "gaze_x": (0.0, -1.0, 1.0),
    # +1 = looking down in the image (irises low, upper lids lower a little);
    # -1 = looking up (irises high, upper lids lift).
    "gaze_y": (0.0, -1.0, 1.0),
    # Head turn and nod (issue 19), degrees, a 2.5D rotation on a generic head depth
    # (facemap/rig/turn.py); appended last so every earlier control keeps its index in saved tracks.
    "head_yaw": (0.0, -30.0, 30.0),  # + = the nose turns towards the image's right
    "head_pitch": (0.0, -20.0, 20.0),  # + = a nod down (the face looks down)
}
CONTROL_NAMES: tuple[str, ...] = tuple(CONTROLS)
N_CONTROLS = len(CONTROL_NAMES)


def neutral() -> np.ndarray:
    """The rest-pose control vector, shape (C,)."""
    return np.array([v[0] for v in CONTROLS.values()], dtype=np.float32)


def controls(values: Mapping[str, float] | None = None, **kw: float) -> np.ndarray:
    """Build a control vector from names; unknown names raise ``ValueError``.

    >>> controls(jaw_open=0.5)[CONTROL_NAMES.index("jaw_open")]
    np.float32(0.5)
    """
    out = neutral()
    merged = dict(values or {}, **kw)
    for k, v in merged.items():
        if k not in CONTROLS:
            raise ValueError(f"unknown control {k!r}; known: {', '.join(CONTROL_NAMES)}")
        out[CONTROL_NAMES.index(k)] = float(v)
    return clip(out)


def clip(vec: np.ndarray) -> np.ndarray:
    """Clip each control (..., C) to its range."""
    lo = np.array([v[1] for v in CONTROLS.values()], dtype=np.float32)
    hi = np.array([v[2] for v in CONTROLS.values()], dtype=np.float32)
    return np.clip(np.asarray(vec, dtype=np.float32), lo, hi)
