"""Rows of the control vector that the rig's parts share (``facemap.controls`` order)."""

from __future__ import annotations

import numpy as np

from .control import CONTROL_NAMES, controls
from .expressions import EXPRESSION_POSES, GAZE_POSES

_I = {name: k for k, name in enumerate(CONTROL_NAMES)}
# controls that pull on another control's muscle (Rig._shared_muscles)
_SHARED_FROM = [_I["surprise"], _I["anger"], _I["disgust"], _I["smile"]]
# the controls whose amplitudes the expression fold limit scales (Rig.expression_limit); not the gaze,
# whose lid travel is small and folds nothing on its own (its corners are checked with the rest)
_EXPRESSION_ROWS = [_I[n] for n in ("smile", "brow_raise", "brow_frown", "sad", "surprise", "anger", "disgust")]
# the lip controls the lip fold limit scales (Rig.lip_limit); lip_close is relative (it closes whatever
# gap the others leave), so it is checked at its corners but never scaled
_LIP_ROWS = [_I[n] for n in ("lip_width", "lip_round", "upper_lip_raise", "lower_lip_drop")]
_LIP_CORNERS = ["lip_close", "lower_lip_drop", "lip_width", "lip_round", "upper_lip_raise"]
# below this posed-to-rest area ratio a triangle counts as folded or collapsed (a pixel-thin sliver
# that shows the texture smeared); tests/test_expressions.py holds every face to it
_FOLD_FLOOR = 0.02

#: Named control vectors (shape (C,), float32) used by the CLI and the viewer.
POSES: dict[str, np.ndarray] = {
    "rest": controls(),
    "jaw-open": controls(jaw_open=0.8, upper_lip_raise=0.6, lower_lip_drop=0.5),
    "smile": controls(smile=1.0, lip_width=0.4),
    "blink": controls(blink_l=1.0, blink_r=1.0),
    **EXPRESSION_POSES,
    **GAZE_POSES,
}
