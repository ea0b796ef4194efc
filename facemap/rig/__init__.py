"""DECface-style animation rig: a control vector in, node positions out.

The rig is built once per fitted wireframe (its nodes are the rest pose).  At
construction it turns each control into a per-node displacement field, scaled
by the face's inter-ocular distance and oriented along the face's own axes
(the eye line and its perpendicular), so posing a frame is a small matrix
product plus three cheap nonlinear terms:

* ``lip_close`` moves the inner upper and lower lip contours onto each other.
  How far they must travel depends on what the other controls did to the gap,
  so its field is bilinear: ``lip_close * Phi @ gap(controls)``, with the gap
  itself linear in the controls.  At ``lip_close=1`` the lips do not just
  touch: they press ``lip_seal`` past each other, so no pixel of the mouth
  interior can show between two coincident edges.
* ``head_dx``, ``head_dy``, ``head_roll`` move the whole face rigidly, falling
  off smoothly across the surround to the border ring, which never moves.
* ``blink_l``, ``blink_r`` close the lid gap the other controls leave (a
  surprised face still closes its eyes; a squint does not cross the lids):
  bilinear like ``lip_close``.

Expressions (``brow_raise``, ``brow_frown``, ``smile``, ``sad``, ``surprise``,
``anger``, ``disgust``) are Waters-style muscles: each pulls the features it
inserts on (brows, lids, lip corners, nose wings) and drags the skin of its
region harmonically, so they add to each other and to the speech controls.
Blends pull on the muscles they share (surprise on ``brow_raise`` and
``jaw_open``, anger on ``brow_frown``, disgust on ``upper_lip_raise``; a smile
leaves ``lip_width`` only what the corners have left), each sum saturating at
full contraction.  ``gaze_x``, ``gaze_y`` move the eyeball fans' hubs (the
renderer moves the photo's iris by them, ``facemap/look/eyes.py``) and, vertically,
the upper lids with the cornea.

Rules (after K. Waters and T. Levergood, "DECface: an automatic lip-synchronization
algorithm for synthetic faces", DEC CRL 93/4, 1993): the jaw drops, and the
chin, the jaw line, the lower lip, the lower teeth and the lower mouth cavity
follow with a smooth falloff (the cheeks partly, nothing above the nose); the
mouth corners follow the jaw part way; the lower teeth move rigidly with the
jaw; the upper teeth never move relative to the skull; a blink slides the
upper lid's lash band (the edge row and the second lid row above it) down onto
the lower lid nearly rigidly, the lower lid rising a little to meet it, while
the crease row under the brow, the brows' hair above it and the eyeballs stay
put; a glasses frame found in the photo (``glasses`` group) moves only with the
head, its lenses' lids and eyes still blinking and looking behind it; a
smile pulls the mouth corners up and out.

Smooth falloffs are harmonic interpolants: given the displacement of the
driven nodes, the remaining skin nodes of a control's region take the
weighted average of their neighbours (edge weights 1/length), i.e. the
solution of a discrete Laplace equation on the mesh.  That keeps the fields as
smooth as the mesh allows and avoids the sharp gradients that fold triangles.
Where the photo leaves little room between the face and the image border, the
jaw, lip, head and expression amplitudes are scaled down at construction
(in that order, each with the ones before it in force) so that no skin
triangle folds anywhere in the control ranges; a rest mesh that is already
folded, or a face that no limit makes safe, is a :class:`FaceNotAnimatable`
error rather than a crash.

Coordinates follow ``facemap.types``: image pixels, x right, y down.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .assembly import Rig
    from .cache import cached_rig, rig_key
    from .config import RigConfig
    from .control import CONTROL_NAMES, CONTROLS, N_CONTROLS, clip, controls, neutral
    from .expressions import EXPRESSION_POSES, GAZE_POSES
    from .frame import FaceFrame, face_frame
    from .indices import _EXPRESSION_ROWS, _I, _SHARED_FROM, POSES  # noqa: F401 - the private rows: web.bundle, tests
    from .lids import eyeball_parts
    from .limits import FaceNotAnimatable, _corner_controls  # noqa: F401 - _corner_controls: tests

# Which module defines each name: imported on first use, so that a command that only reads the
# controls (a still at rest, ``facemap render --help``) does not pay for the rig's assembly and cache.
_EXPORTS = {
    "Rig": "assembly", "cached_rig": "cache", "rig_key": "cache", "RigConfig": "config",
    "CONTROL_NAMES": "control", "CONTROLS": "control", "N_CONTROLS": "control", "clip": "control",
    "controls": "control", "neutral": "control", "EXPRESSION_POSES": "expressions", "GAZE_POSES": "expressions",
    "FaceFrame": "frame", "face_frame": "frame", "_EXPRESSION_ROWS": "indices", "_I": "indices",
    "_SHARED_FROM": "indices", "POSES": "indices", "eyeball_parts": "lids", "FaceNotAnimatable": "limits",
    "_corner_controls": "limits",
}

__all__ = ["Rig", "RigConfig", "FaceNotAnimatable", "FaceFrame", "face_frame", "eyeball_parts", "POSES",
           "CONTROLS", "CONTROL_NAMES", "N_CONTROLS", "controls", "neutral", "clip",
           "EXPRESSION_POSES", "GAZE_POSES", "cached_rig", "rig_key"]


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'facemap.rig' has no attribute {name!r}")
    value = getattr(import_module(f".{mod}", __name__), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
