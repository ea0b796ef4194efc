"""Named expression and gaze poses: control vectors for the CLI, the contact sheet and tests.

Each pose sets a few of ``facemap.controls``' expression controls (the muscle
fields of ``facemap.rig``, after Waters 1987) to a typical full expression of
one of the six basic emotions (Ekman & Friesen's FACS prototypes, reduced to
the action units the 2D rig has), or a gaze direction.

References
----------
K. Waters, "A muscle model for animating three-dimensional facial
expression", SIGGRAPH 1987, Computer Graphics 21(4), 17-24.
P. Ekman and W. V. Friesen, *Facial Action Coding System*, 1978.
"""

from __future__ import annotations

import numpy as np

from .control import controls

__all__ = ["EXPRESSION_POSES", "GAZE_POSES"]

#: name -> control vector (C,), float32.  Full expressions (FACS prototypes).
EXPRESSION_POSES: dict[str, np.ndarray] = {
    "happy": controls(smile=1.0),                                   # AU6+12
    "sad": controls(sad=1.0),                                       # AU1+4(light)+15
    "surprised": controls(surprise=1.0),                            # AU1+2+5+26
    "angry": controls(anger=1.0),                                   # AU4+5+7+23
    "disgusted": controls(disgust=1.0),                             # AU9+10
    "brows-up": controls(brow_raise=1.0),                           # AU1+2
    "frown": controls(brow_frown=1.0),                              # AU4
}

#: name -> control vector (C,), float32: the eyes at the ends of their travel, in image terms.
GAZE_POSES: dict[str, np.ndarray] = {
    "look-left": controls(gaze_x=-1.0),   # irises to the image's left
    "look-right": controls(gaze_x=1.0),
    "look-up": controls(gaze_y=-1.0),
    "look-down": controls(gaze_y=1.0),
}
