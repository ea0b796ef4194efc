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
renderer moves the photo's iris by them, ``render/eyes.py``) and, vertically,
the upper lids with the cornea.

Rules (after K. Waters and T. Levergood, "DECface: an automatic lip-synchronization
algorithm for synthetic faces", DEC CRL 93/4, 1993): the jaw drops, and the
chin, the jaw line, the lower lip, the lower teeth and the lower mouth cavity
follow with a smooth falloff (the cheeks partly, nothing above the nose); the
mouth corners follow the jaw part way; the lower teeth move rigidly with the
jaw; the upper teeth never move relative to the skull; a blink slides the
upper lid's lash band (the edge row and the second lid row above it) down onto
the lower lid nearly rigidly, the crease row under the brow part way, the lower
lid rising a little to meet it, while the eyeballs and the brows stay put; a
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

from dataclasses import dataclass, fields

import numpy as np

from .controls import CONTROL_NAMES, CONTROLS, N_CONTROLS, clip, controls
from .errors import FacemapError
from .expressions import EXPRESSION_POSES, GAZE_POSES
from .types import Wireframe, signed_areas

__all__ = ["Rig", "RigConfig", "FaceNotAnimatable", "FaceFrame", "face_frame", "eyeball_parts", "POSES"]

_I = {name: k for k, name in enumerate(CONTROL_NAMES)}


class FaceNotAnimatable(FacemapError):
    """The fitted face cannot be posed without folding its mesh, whatever the control limits."""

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


@dataclass(frozen=True)
class FaceFrame:
    """The face's own axes in the image.

    Attributes
    ----------
    origin : ndarray of shape (2,)
        Midpoint of the outer eye corners (iBUG 36 and 45), pixels.
    u : ndarray of shape (2,)
        Unit vector along the eye line, towards the image's right.
    v : ndarray of shape (2,)
        Unit vector perpendicular to ``u``, towards the chin.
    scale : float
        Inter-ocular distance (outer eye corners), pixels: the unit of every
        rig distance.
    """

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    scale: float

    def to_face(self, points: np.ndarray) -> np.ndarray:
        """Image pixels (..., 2) -> face units (..., 2): (along u, along v) / scale."""
        q = np.asarray(points, dtype=np.float64) - self.origin
        return np.stack([q @ self.u, q @ self.v], axis=-1) / self.scale

    def to_image(self, d: np.ndarray) -> np.ndarray:
        """Face-unit displacements (..., 2) -> image-pixel displacements (..., 2)."""
        d = np.asarray(d, dtype=np.float64)
        return self.scale * (d[..., 0:1] * self.u + d[..., 1:2] * self.v)


def face_frame(wireframe: Wireframe) -> FaceFrame:
    """The face frame of a wireframe's current nodes (see :class:`FaceFrame`)."""
    p = wireframe.nodes.astype(np.float64)
    a, b = p[wireframe.ibug68[36]], p[wireframe.ibug68[45]]
    d = b - a
    s = float(np.hypot(*d))
    if not s > 1e-6:
        raise ValueError("the wireframe's outer eye corners coincide; cannot rig it")
    u = d / s
    return FaceFrame(origin=0.5 * (a + b), u=u, v=np.array([-u[1], u[0]]), scale=s)


@dataclass(frozen=True)
class RigConfig:
    """Amplitudes of the rig, in inter-ocular units unless stated otherwise.

    Attributes
    ----------
    jaw_drop : float
        Forward part of the chin's travel at ``jaw_open=1``: the jaw turns by the
        angle ``theta`` with ``sin(theta) * jaw_depth_chin = jaw_drop``.  Seen from
        the front the chin drops by a little less (``jaw_drop`` minus its rise on
        the arc, ``(1 - cos(theta))`` times its height below the pivot).
    jaw_pivot : float
        Height of the jaw joints' axis (in front of the ears) below the eye line.
    jaw_depth_chin, jaw_depth_angle : float
        Depth of the mandible in front of the joints' axis at the chin and at the
        jaw angles (iBUG 4/12); in between a parabola across the face (a U seen
        from above).  Each jaw-borne node drops by ``depth * sin(theta)`` minus its
        rise on the arc, so the jaw angles move much less than the chin.
    corner_follow : float
        Fraction of the jaw drop that the mouth corners follow, in [0, 1].
    lip_width : float
        Outward (``lip_width=+1``) or inward (-1) travel of each mouth corner.
    round_in : float
        Inward travel of each corner at ``lip_round=1``.
    round_protrude : float
        How much the outer lip contours thicken at ``lip_round=1`` (lips pushed forward).
    upper_raise : float
        Lift of the inner upper lip at ``upper_lip_raise=1``.
    lower_drop : float
        Drop of the inner lower lip at ``lower_lip_drop=1``.
    smile_out, smile_up : float
        Travel of each mouth corner outwards and upwards at ``smile=1``.
    close_upper_share : float
        Share of the lip gap closed by the upper lip at ``lip_close=1``, in [0, 1].
    blink_lower_share : float
        Share of the lid gap closed by the lower lid rising, in [0, 1).
    lid_row2_follow : float
        Fraction of the lid edge's travel that the second lid row follows, in [0, 1].
        Near 1 the lash band between them (the lash line and the skin just
        above it) slides over the eyeball keeping its height, so the closed
        lid shows the photo's lid skin and a sharp lash line, not a smear.
    lid_row3_follow : float
        Fraction of the lid edge's travel that the crease row (third lid row,
        a third of the way up to the brow line; absent from older wireframes)
        follows, in [0, 1].  The closing lid's stretch is shared by the crease
        skin between rows 2 and 3 (about 1.7x at 0.6) and the skin from row 3
        up to the brow line (about 1.3x), which stays put: concentrated in the
        crease alone (a small value) the stretched skin shows streaks.
    head_roll_pivot : float
        Head roll pivot below the eye line (along v), inter-ocular units.
    lip_seal : float
        How far the inner lip contours pass each other at ``lip_close=1``
        (pressed lips), inter-ocular units.
    min_area_ratio : float
        Smallest allowed ratio of a skin triangle's posed to rest area when the
        jaw and head amplitudes are limited for a cramped photo, in (0, 1): the
        jaw alone may go down to twice this, jaw and head together to this.
    brow_up : float
        Lift of the brows at ``brow_raise=1`` (frontalis, AU1+2).
    frown_down, frown_in : float
        Drop of the brows and pull of their inner ends towards the midline at
        ``brow_frown=1`` (corrugator supercilii, AU4); both fall off towards the
        brows' outer ends.
    cheek_up, squint : float
        At ``smile=1``: lift of the cheeks (zygomatic major drags them, AU6) and
        of the lower lids (orbicularis oculi, pars palpebralis: the slight squint
        of a felt smile).
    sad_down, sad_brow : float
        At ``sad=1``: drop of the mouth corners (depressor anguli oris, AU15) and
        lift of the brows' inner ends (frontalis, medial part, AU1).
    surprise_lid : float
        Lift of the upper lids at ``surprise=1`` (levator palpebrae, AU5).
    surprise_brow, surprise_jaw : float
        What ``surprise=1`` adds to ``brow_raise`` (AU1+2) and to ``jaw_open``
        (AU26), in [0, 1]; each sum saturates at 1 (one muscle, one full
        contraction).
    anger_lid, anger_lower_lid, anger_press : float
        At ``anger=1``: lift of the upper lids (the glare, AU5), lift of the
        lower lids (lid tightener, AU7), and how much the lower lip's red thins as
        the lips press (AU23/24).
    anger_brow : float
        What ``anger=1`` adds to ``brow_frown`` (AU4), in [0, 1], saturating at 1.
    disgust_lip : float
        What ``disgust=1`` adds to ``upper_lip_raise`` (the same muscle, levator
        labii superioris, AU10), in [0, 1], saturating at 1.
    disgust_nose : float
        Lift of the nose wings at ``disgust=1`` (levator labii superioris
        alaeque nasi, AU9); the cheeks beside the nose follow.
    gaze_travel_x : float
        Travel of each eyeball's centre at ``gaze_x=+-1``, as a share of its eye
        opening's half-width, in [0, 1].
    gaze_travel_y : float
        Travel of each eyeball's centre at ``gaze_y=+-1``, inter-ocular units.
    gaze_lid_follow : float
        Share of the vertical gaze travel that the upper lid's edge follows
        (the lid rides on the cornea: it lifts for an upward look and lowers for a
        downward one), in [0, 1].
    lift_row2_follow, lift_row3_follow : float
        Share of an upper lid edge's lift (surprise, anger, an upward look) that
        the second and the crease row follow, in [0, 1]: the lid retracts under
        its fold, so the skin column up to the brow shortens evenly instead of
        the lash band folding.
    """

    jaw_drop: float = 0.35
    jaw_pivot: float = 0.3
    jaw_depth_chin: float = 1.0
    jaw_depth_angle: float = 0.15
    corner_follow: float = 0.4
    lip_width: float = 0.07
    round_in: float = 0.09
    round_protrude: float = 0.03
    upper_raise: float = 0.06
    lower_drop: float = 0.08
    smile_out: float = 0.07
    smile_up: float = 0.06
    close_upper_share: float = 0.4
    blink_lower_share: float = 0.15
    lid_row2_follow: float = 0.97
    lid_row3_follow: float = 0.6
    head_roll_pivot: float = 0.7
    lip_seal: float = 0.004
    min_area_ratio: float = 0.2
    brow_up: float = 0.065
    frown_down: float = 0.045
    frown_in: float = 0.035
    cheek_up: float = 0.035
    squint: float = 0.012
    sad_down: float = 0.05
    sad_brow: float = 0.06
    surprise_brow: float = 1.0
    surprise_lid: float = 0.022
    surprise_jaw: float = 0.3
    anger_lid: float = 0.008
    anger_lower_lid: float = 0.014
    anger_press: float = 0.012
    anger_brow: float = 0.9
    disgust_lip: float = 0.8
    disgust_nose: float = 0.022
    gaze_travel_x: float = 0.42
    gaze_travel_y: float = 0.03
    gaze_lid_follow: float = 0.6
    lift_row2_follow: float = 0.85
    lift_row3_follow: float = 0.6

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"RigConfig.{f.name} must be a finite number, got {v!r}")
        if not 0.0 <= self.lip_seal <= 0.05:
            raise ValueError(f"RigConfig.lip_seal must be in [0, 0.05] inter-ocular units, got {self.lip_seal}")
        for name in ("jaw_drop", "lip_width", "round_in", "round_protrude", "upper_raise", "lower_drop",
                     "smile_out", "smile_up"):
            v = getattr(self, name)
            if not 0.0 <= v <= 0.6:
                raise ValueError(f"RigConfig.{name} must be in [0, 0.6] inter-ocular units, got {v}")
        # expression travel: a tenth of the eye distance is already a grimace; beyond it the
        # fields would fold the skin between the brows and the lids whatever the limits do
        for name in ("brow_up", "frown_down", "frown_in", "cheek_up", "squint", "sad_down", "sad_brow",
                     "surprise_lid", "anger_lid", "anger_lower_lid", "anger_press",
                     "disgust_nose", "gaze_travel_y"):
            v = getattr(self, name)
            if not 0.0 <= v <= 0.15:
                raise ValueError(f"RigConfig.{name} must be in [0, 0.15] inter-ocular units, got {v}")
        for name in ("corner_follow", "close_upper_share", "lid_row2_follow", "lid_row3_follow", "surprise_jaw",
                     "surprise_brow", "anger_brow", "disgust_lip", "gaze_travel_x", "gaze_lid_follow", "lift_row2_follow", "lift_row3_follow"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"RigConfig.{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 < self.jaw_depth_chin <= 3.0 or not self.jaw_drop < self.jaw_depth_chin:
            raise ValueError(f"RigConfig.jaw_depth_chin must be in (jaw_drop, 3], got {self.jaw_depth_chin}")
        if not 0.0 <= self.jaw_depth_angle <= self.jaw_depth_chin:
            raise ValueError(f"RigConfig.jaw_depth_angle must be in [0, jaw_depth_chin], got {self.jaw_depth_angle}")
        if not -0.5 <= self.jaw_pivot <= 1.0:
            raise ValueError(f"RigConfig.jaw_pivot must be in [-0.5, 1] inter-ocular units, got {self.jaw_pivot}")
        if not 0.0 <= self.blink_lower_share < 1.0:
            raise ValueError(f"RigConfig.blink_lower_share must be in [0, 1), got {self.blink_lower_share}")
        if not 0.0 < self.min_area_ratio < 1.0:
            raise ValueError(f"RigConfig.min_area_ratio must be in (0, 1), got {self.min_area_ratio}")


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class Rig:
    """Poses a fitted wireframe from control vectors.

    Parameters
    ----------
    wireframe : Wireframe
        The fitted wireframe; its nodes are the rest pose.  Its surround should
        already be tiled for the photo (:func:`facemap.wireframe.retile_surround`).
    config : RigConfig, optional
        Amplitudes.

    Attributes
    ----------
    rest : ndarray of shape (N, 2), float32
        Rest-pose node positions, pixels.
    frame : FaceFrame
        The face's axes; ``frame.scale`` is the inter-ocular distance in pixels.
    lip_limit, jaw_limit, head_limit : float
        Factors in (0, 1] applied to the lip (width, round, upper raise, lower
        drop), jaw and head amplitudes so that no skin triangle folds on this
        photo at any corner of those controls' box (1 unless the face is
        cramped by the border).
    expression_limit : float
        The same for the expressions (not the gaze): every corner of each
        region's controls keeps its skin triangles at half the fold budget, or
        half what the speech controls alone leave (1 on most photos).
    eyeballs : dict
        :func:`eyeball_parts` of the wireframe: each fan's hub (carries the
        gaze), upper ring (rides with the lid) and lower ring (rigid).

    References
    ----------
    K. Waters, "A muscle model for animating three-dimensional facial
    expression", SIGGRAPH 1987, Computer Graphics 21(4), 17-24.
    """

    def __init__(self, wireframe: Wireframe, config: RigConfig | None = None) -> None:
        self.config = cfg = config or RigConfig()
        self.wireframe = wf = wireframe
        self.frame = fr = face_frame(wf)
        p0 = wf.nodes.astype(np.float64)
        self.rest = wf.nodes.copy()
        n = wf.n_nodes
        self._n = n
        self._f0 = f0 = fr.to_face(p0)
        g = self._groups = _RigGroups(wf)
        self._skin_tris = wf.triangles[np.concatenate([wf.layers["skin"], wf.layers["surround"]])]
        self._skin_rest_area = signed_areas(p0, self._skin_tris)
        skin = np.zeros(n, bool)
        skin[self._skin_tris.ravel()] = True
        self._skin = skin
        self._lap = _laplacian(p0, self._skin_tris, n)

        # Mouth reference: centre and half-widths of the outer and inner contours (face units).
        s_out = self._lip_parameter(g.upper_outer, g.lower_outer)
        s_in = self._lip_parameter(g.upper_inner, g.lower_inner)
        self._s = np.zeros(n)
        self._s[s_out[0]] = s_out[1]
        self._s[s_in[0]] = s_in[1]
        self._mouth_centre = f0[np.r_[g.upper_outer, g.lower_outer]].mean(axis=0)
        half_w = 0.5 * (f0[g.upper_outer[-1], 0] - f0[g.upper_outer[0], 0])
        self._t = (f0[:, 0] - 0.5 * (f0[g.upper_outer[-1], 0] + f0[g.upper_outer[0], 0])) / half_w
        self._v_nose = float(f0[wf.ibug68[33], 1])
        self._peri = 0.75  # share of the lips' travel the perioral ring takes in the lip controls

        bases = np.zeros((N_CONTROLS, n, 2))
        bases[_I["jaw_open"]], jaw_arc = self._jaw_field()
        for name, fn in (("lip_width", self._lip_width_field), ("lip_round", self._lip_round_field),
                         ("upper_lip_raise", self._upper_raise_field), ("lower_lip_drop", self._lower_drop_field),
                         ("smile", self._smile_field)):
            bases[_I[name]] = fn()
        bases[_I["blink_l"]] = self._blink_field("l")
        bases[_I["blink_r"]] = self._blink_field("r")
        for name, field in self._expression_fields().items():
            bases[_I[name]] = field
        phi = self._lip_close_fields()  # (N, P) scalar, pixels per pixel of gap

        # The cavity rides on the lips: its nodes move as fixed combinations of lip nodes.
        cav = self._cavity_map()  # (n_cav_nodes, N)
        img = fr.to_image(bases)  # (C, N, 2) pixels
        img[:, g.cavity] = np.einsum("cn,knd->kcd", cav, img)
        jaw_arc = fr.to_image(jaw_arc)  # (N, 2) pixels at jaw_open=1, scaled by jaw_open**2
        jaw_arc[g.cavity] = cav @ jaw_arc
        self._jaw_arc_full = jaw_arc
        phi[g.cavity] = cav @ phi
        self._phi = phi.astype(np.float32)
        self._pairs_up, self._pairs_lo = g.lip_pairs
        # pressed lips: closing aims past contact by lip_seal along the face's downward axis,
        # tapering to nothing at the corners, where the lips are thin and meet anyway
        taper = 1.0 - self._s[self._pairs_up] ** 2
        self._seal = (cfg.lip_seal * fr.scale * taper[:, None] * fr.v[None, :]).astype(np.float32)

        # The eyeball fans: the centre node carries the gaze (the renderer reads the iris offset
        # from it); the upper half of the ring rides with the upper lid's edge in every control but
        # the blinks, so a lid that lifts (surprise, an upward look) never uncovers the fan's edge.
        self.eyeballs = eyeball_parts(wf)
        not_blink = np.array([k for k in range(N_CONTROLS) if k not in (_I["blink_l"], _I["blink_r"])])
        for side, (centre, upper_ring, _) in self.eyeballs.items():
            lid = g.lids[side][0]
            nearest = lid[np.argmin(np.linalg.norm(p0[upper_ring, None] - p0[None, lid], axis=2), axis=1)]
            img[np.ix_(not_blink, upper_ring)] = img[np.ix_(not_blink, nearest)]
        # Blinks close the lid gap that the other controls leave (bilinear, as lip_close does).
        self._lid_close = {side: self._lid_close_fields(side) for side in ("l", "r")}

        self._bases_full = img
        self._head_w = self._head_weights()
        self._pivot = fr.origin + fr.scale * cfg.head_roll_pivot * fr.v
        self.lip_limit = 1.0
        self.jaw_limit = 1.0
        self.head_limit = 1.0
        self.expression_limit = 1.0
        self._check_rest()
        # the limits in order: each is found with those before it in force, and the speech
        # controls (lips, jaw) take their share of the fold budget before the head and expressions
        budget = self.config.min_area_ratio
        # the jaw first, with the lips' own shapes off (lip_close, which only closes what the others
        # leave, stays): it may use half the fold budget; then the lips on top of it, then the head
        self.lip_limit = 0.0
        self._set_bases(img)
        self.jaw_limit = self._ratio_limit(self._jaw_ratio, min(0.9, 2.0 * budget))
        self._set_bases(img)
        self.lip_limit = self._ratio_limit(self._lip_ratio, budget)
        self._set_bases(img)
        self.head_limit = self._ratio_limit(self._head_ratio, budget)
        self.expression_limit = self._expression_limit()
        self._set_bases(img)
        self._check_limits()

    # ------------------------------------------------------------------ public

    def pose(self, controls: np.ndarray) -> np.ndarray:
        """Node positions for one control vector.

        Parameters
        ----------
        controls : array_like of shape (C,)
            In ``facemap.controls.CONTROL_NAMES`` order; values are clipped to range.

        Returns
        -------
        ndarray of shape (N, 2), float32
            Node positions, image pixels.
        """
        c = np.asarray(controls, dtype=np.float32)
        if c.shape != (N_CONTROLS,):
            raise ValueError(f"controls must have shape ({N_CONTROLS},), got {c.shape}")
        return self.pose_many(c[None])[0]

    def pose_many(self, controls: np.ndarray) -> np.ndarray:
        """Node positions for F control vectors at once.

        Parameters
        ----------
        controls : array_like of shape (F, C)

        Returns
        -------
        ndarray of shape (F, N, 2), float32
        """
        c = np.asarray(controls, dtype=np.float32)
        if c.ndim != 2 or c.shape[1] != N_CONTROLS:
            raise ValueError(f"controls must have shape (F, {N_CONTROLS}), got {c.shape}")
        c = clip(c)
        f = c.shape[0]
        if np.any(c[:, _SHARED_FROM]):
            c = self._shared_muscles(c)
        p = (c @ self._bases).reshape(f, self._n, 2)
        p += self.rest
        # the jaw turns on an arc: each jaw-borne node rises by (1 - cos(theta)) times its height
        # below the pivot, ~ jaw_open**2 (sin(theta) is linear in jaw_open)
        jaw = c[:, _I["jaw_open"]]
        if np.any(jaw):
            p += (jaw * jaw)[:, None, None] * self._jaw_arc
        # blinks: close whatever lid gap the expressions and the gaze left (bilinear term); the
        # linear blink field already closes the rest gap
        for side in ("l", "r"):
            b = c[:, _I["blink_" + side]]
            if np.any(b):
                up, lo, idx, psi, g0 = self._lid_close[side]
                delta = p[:, lo] - p[:, up] - (1.0 - b)[:, None, None] * g0  # (F, P, 2)
                p[:, idx] += b[:, None, None] * (psi @ delta)  # (K, P) @ (F, P, 2): a small matmul
        # lip_close: close the gap left by everything else (bilinear term).
        gap = p[:, self._pairs_lo] - p[:, self._pairs_up] + self._seal  # (F, P, 2)
        p += c[:, _I["lip_close"], None, None] * np.einsum("np,fpd->fnd", self._phi, gap)
        return self._apply_head(p, c)

    def jaw_opening(self, controls: np.ndarray) -> np.ndarray:
        """The jaw's opening (F,) in [0, 1] for control vectors (F, C): ``jaw_open`` plus surprise's share."""
        c = clip(np.asarray(controls, dtype=np.float32))
        return self._shared_muscles(c)[:, _I["jaw_open"]]

    def _shared_muscles(self, c: np.ndarray) -> np.ndarray:
        """Controls (F, C) with the blends' shares moved onto the muscles they share.

        Surprise lifts the brows with the frontalis (``brow_raise``) and drops
        the jaw (``jaw_open``, by ``surprise_jaw``); anger lowers them with the
        corrugator (``brow_frown``); disgust lifts the upper lip with the
        levator labii (``upper_lip_raise``); a smile's corners already go as wide
        as they can, so ``lip_width`` widens them only by what ``smile`` leaves
        (``lip_width <= 1 - smile``; narrowing is untouched).  A muscle cannot pull past its full
        contraction, so each sum saturates at 1: a surprised face that also
        raises its brows does not fold its forehead, and the jaw's arc, its
        fold limit and the lower teeth's rigid turn hold for the sum.
        """
        c = c.copy()
        sur, ang, dis = c[:, _I["surprise"]], c[:, _I["anger"]], c[:, _I["disgust"]]
        c[:, _I["lip_width"]] = np.minimum(c[:, _I["lip_width"]], 1.0 - c[:, _I["smile"]])
        c[:, _I["upper_lip_raise"]] = np.minimum(c[:, _I["upper_lip_raise"]] + self.config.disgust_lip * dis, 1.0)
        c[:, _I["jaw_open"]] = np.minimum(c[:, _I["jaw_open"]] + self.config.surprise_jaw * sur, 1.0)
        c[:, _I["brow_raise"]] = np.minimum(c[:, _I["brow_raise"]] + self.config.surprise_brow * sur, 1.0)
        c[:, _I["brow_frown"]] = np.minimum(c[:, _I["brow_frown"]] + self.config.anger_brow * ang, 1.0)
        return c

    # ------------------------------------------------------------- head motion

    def _apply_head(self, p: np.ndarray, c: np.ndarray) -> np.ndarray:
        fr, lim = self.frame, self.head_limit
        t = lim * fr.scale * (c[:, _I["head_dx"], None] * fr.u + c[:, _I["head_dy"], None] * fr.v)  # (F, 2)
        theta = lim * np.deg2rad(c[:, _I["head_roll"]].astype(np.float64))  # (F,)
        w = self._head_w
        if not (np.any(t) or np.any(theta)):
            return p.astype(np.float32, copy=False)
        ang = theta[:, None] * w[None]  # (F, N): the roll fades out with the weight
        cs, sn = np.cos(ang), np.sin(ang)
        q = p - self._pivot
        out = np.empty_like(p, dtype=np.float64)
        out[..., 0] = cs * q[..., 0] - sn * q[..., 1]
        out[..., 1] = sn * q[..., 0] + cs * q[..., 1]
        out += self._pivot + w[None, :, None] * t[:, None, :]
        return out.astype(np.float32)

    def _head_weights(self) -> np.ndarray:
        """1 on and inside the face outline (and every interior layer), harmonic to 0 at the border."""
        g, p0 = self._groups, self.wireframe.nodes.astype(np.float64)
        inside = _inside_polygon(p0, p0[g.face_outline])
        inside[g.face_outline] = True
        inside |= ~self._skin
        known = np.flatnonzero(inside | np.isin(np.arange(self._n), g.border))
        vals = np.where(inside[known], 1.0, 0.0)[:, None]
        free = np.setdiff1d(np.flatnonzero(self._skin), known)
        w = self._harmonic(known, vals, free)[:, 0]
        w[~self._skin] = 1.0
        return np.clip(w, 0.0, 1.0)

    # ------------------------------------------------------------ field design

    def _lip_parameter(self, upper: np.ndarray, lower: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position along a lip contour pair: -1 at the image-left corner, +1 at the right."""
        idx = np.unique(np.r_[upper, lower])
        u = self._f0[idx, 0]
        a, b = self._f0[upper[0], 0], self._f0[upper[-1], 0]
        return idx, np.clip((u - 0.5 * (a + b)) / (0.5 * (b - a)), -1.0, 1.0)

    def _fill(self, cons: dict[int, np.ndarray], fixed: np.ndarray, free: np.ndarray) -> np.ndarray:
        """Harmonic field (N, 2): ``cons`` node -> face-unit displacement, ``fixed`` nodes 0."""
        ci = np.fromiter(cons.keys(), dtype=np.int64, count=len(cons))
        fixed = np.setdiff1d(fixed, ci)
        free = np.setdiff1d(np.setdiff1d(free, ci), fixed)
        known = np.r_[ci, fixed]
        vals = np.vstack([np.asarray(list(cons.values()), dtype=np.float64).reshape(-1, 2),
                          np.zeros((len(fixed), 2))])
        return self._harmonic(known, vals, free)

    def _harmonic(self, known: np.ndarray, vals: np.ndarray, free: np.ndarray) -> np.ndarray:
        out = np.zeros((self._n, vals.shape[1]))
        out[known] = vals
        if len(free):
            lap = self._lap
            a = lap[np.ix_(free, free)]
            b = -lap[np.ix_(free, known)] @ vals
            out[free] = np.linalg.solve(a, b)
        return out

    def _skin_idx(self, mask: np.ndarray) -> np.ndarray:
        return np.flatnonzero(mask & self._skin)

    def _lip_cons(self, fn_upper_inner, fn_lower_inner, fn_upper_outer, fn_lower_outer,
                  perioral: float | None = None) -> dict[int, np.ndarray]:
        """Constraints on the four lip contours from functions ``fn(s, t)``.

        ``s`` runs from -1 to 1 between each contour's own corners (so vertical
        profiles vanish or agree at the corners); ``t`` is the horizontal offset
        from the mouth centre in outer half-widths, the same for all contours
        (so horizontal moves ``a * t`` scale the mouth uniformly, without
        squeezing the lip between the inner and outer corners).

        With ``perioral`` set, the ring of skin around the lips is driven too, at
        that fraction of its nearest outer-lip node's travel: left free, the
        skin next to a moving mouth corner would take all the strain.
        """
        g, s, t = self._groups, self._s, self._t
        cons: dict[int, np.ndarray] = {}
        # lower contours first so the shared corner nodes take the upper contours' value
        # (both give the same value at s = +-1 by construction)
        for idx, fn in ((g.lower_outer, fn_lower_outer), (g.lower_inner, fn_lower_inner),
                        (g.upper_outer, fn_upper_outer), (g.upper_inner, fn_upper_inner)):
            for i in idx:
                cons[int(i)] = np.asarray(fn(s[i], t[i]), dtype=np.float64)
        if perioral is not None:
            outer = np.r_[g.upper_outer, g.lower_outer]
            f0 = self._f0
            for i in g.perioral:
                j = outer[np.argmin(np.linalg.norm(f0[outer] - f0[i], axis=1))]
                cons[int(i)] = perioral * cons[int(j)]
        return cons

    def _mouth_region(self) -> tuple[np.ndarray, np.ndarray]:
        """(free, fixed) skin nodes for the lip controls: around the mouth, below the nose."""
        g, f0 = self._groups, self._f0
        near = np.linalg.norm(f0 - self._mouth_centre, axis=1) < 0.95
        below = f0[:, 1] > self._v_nose - 0.05
        blocked = np.zeros(self._n, bool)
        blocked[np.r_[g.nose, g.eyes_all, g.jaw, g.margin, g.border]] = True
        free = self._skin_idx(near & below & ~blocked)
        fixed = np.setdiff1d(np.flatnonzero(self._skin), free)
        return free, fixed

    def _jaw_field(self) -> tuple[np.ndarray, np.ndarray]:
        """The jaw's rotation, (linear, arc) fields (N, 2) in face units: pose += jaw * linear + jaw**2 * arc.

        The mandible turns by ``theta`` about the joints' axis (``jaw_pivot`` below the
        eye line).  A jaw-borne node at depth ``z`` in front of the axis and height
        ``y`` moves, seen from the front, by ``z sin(theta) - (y - y_pivot)(1 - cos(theta))``
        down the face: ``sin(theta) = jaw_open * sin(theta_1)`` gives the linear part,
        ``1 - cos(theta) ~ jaw_open**2 * (1 - cos(theta_1))`` the arc (exact at 0 and 1).
        The depth is a parabola across the face, ``jaw_depth_chin`` at the centre line
        down to ``jaw_depth_angle`` at the jaw angles (iBUG 4/12) and beyond.

        Jaw-borne: the chin, the jaw outline (fading in from the nose line to the jaw
        angle, so nothing above the nose moves), the lower lip and, part way, the
        mouth corners, and the lower teeth (rigidly: a foreshortened rotation, an
        affine map).  Both lower lip contours take the same share at the same
        horizontal position, so the lower lip keeps its height and its texture.
        The rest of the skin below the nose (cheeks, neck, surround) is a harmonic
        fill to the image border, so the neck under the chin follows part way and
        the stretch spreads over the chin, the jaw line and the neck.
        """
        cfg, g, f0, ib = self.config, self._groups, self._f0, self.wireframe.ibug68
        c = cfg.corner_follow
        sin1 = cfg.jaw_drop / cfg.jaw_depth_chin
        rise1 = 1.0 - np.sqrt(1.0 - sin1 * sin1)
        x_mid = float(self._mouth_centre[0])
        half = max(0.5 * float(f0[ib[12], 0] - f0[ib[4], 0]), 0.1)  # jaw angle to centre line
        bowl = np.clip(1.0 - ((f0[:, 0] - x_mid) / half) ** 2, 0.0, 1.0)
        depth = cfg.jaw_depth_angle + (cfg.jaw_depth_chin - cfg.jaw_depth_angle) * bowl
        lin = depth * sin1  # (N,) per unit jaw_open
        arc = -(f0[:, 1] - cfg.jaw_pivot) * rise1  # (N,) at jaw_open=1, times jaw_open**2

        # the lower lip's share of the jaw's motion by horizontal position: 1 at the centre, c from
        # the inner corners out (so the thin corners of the lips move as one piece)
        t = self._t
        t_in = max(0.5 * float(t[g.lower_inner[-1]] - t[g.lower_inner[0]]), 0.2)

        def share(tt, outer=False):
            inner = 1.0 - (1.0 - c) * min((tt / t_in) ** 2, 1.0)
            if not outer:
                return inner
            # the outer contour keeps a little more drop towards the corners (the thin corner
            # stays unfolded when the closing lips pull the lower lip up), half way to a share
            # by the outer contour's own position
            return 0.5 * (inner + 1.0 - (1.0 - c) * min(tt * tt, 1.0))

        cons_l: dict[int, np.ndarray] = {}
        cons_a: dict[int, np.ndarray] = {}

        def put(i, w):
            cons_l[int(i)] = np.array([0.0, w * lin[i]])
            cons_a[int(i)] = np.array([0.0, w * arc[i]])

        # the jaw line: most at the chin, fading in below the nose line, none at or above it
        v_angle = max(float(f0[[ib[4], ib[12]], 1].mean()), self._v_nose + 0.05)
        wj = _smoothstep(self._v_nose, v_angle, f0[g.jaw, 1])
        for i, w in zip(g.jaw, wj):
            put(i, w)
        chin = self.wireframe.groups.get("chin", np.zeros(0, np.int64))
        for i in chin:
            if int(i) not in cons_l and f0[i, 1] > self._v_nose:
                put(i, 1.0)
        # the lips ride on the front of the mandible (the chin's depth), the lower lip and the
        # skin just below it by a share by horizontal position, the same for the inner and
        # outer contour, so the lower lip keeps its height
        front = cfg.jaw_drop

        def put_front(i, w, at=None):
            at = i if at is None else at
            cons_l[int(i)] = np.array([0.0, w * front])
            cons_a[int(i)] = np.array([0.0, w * arc[at]])

        v_corners = float(f0[[g.upper_outer[0], g.upper_outer[-1]], 1].mean())
        for i in g.perioral:
            if f0[i, 1] > v_corners and abs(t[i]) < 0.8 * t_in:  # below the lower lip, not beside the corners
                put_front(i, share(t[i], True))
        for idx, outer in ((g.lower_outer, True), (g.lower_inner, False)):
            for i in idx:
                put_front(i, share(t[i], outer))
        # upper contours: only their corners go down with the jaw, by the corner's share
        for idx in (g.upper_outer, g.upper_inner):
            s = self._s[idx]
            for k, i in enumerate(idx):
                corner = idx[0] if s[k] < 0 else idx[-1]
                put_front(i, s[k] * s[k] * share(t[corner]), at=corner)
        above = self._skin & (f0[:, 1] <= self._v_nose)
        fixed = np.r_[np.flatnonzero(above), g.nose, g.eyes_all, g.border]
        free = self._skin_idx(~above)
        out_l = self._fill(cons_l, fixed, free)
        out_a = self._fill(cons_a, fixed, free)
        # the lower teeth turn rigidly with the mandible, at the depth of the chin's centre line
        lt = g.lower_teeth
        out_l[lt] = (0.0, cfg.jaw_drop)
        out_a[lt, 0] = 0.0
        out_a[lt, 1] = arc[lt]
        return out_l, out_a

    def _lip_width_field(self) -> np.ndarray:
        a = self.config.lip_width
        f = lambda s, t: (a * t, 0.0)  # noqa: E731 - the mouth widens about its centre
        return self._fill(self._lip_cons(f, f, f, f, perioral=self._peri), *self._mouth_region()[::-1])

    def _lip_round_field(self) -> np.ndarray:
        cfg = self.config
        a, pr = cfg.round_in, cfg.round_protrude
        cons = self._lip_cons(
            lambda s, t: (-a * t, -0.5 * pr * (1 - s * s)),
            lambda s, t: (-a * t, 0.8 * pr * (1 - s * s)),
            lambda s, t: (-a * t, -pr * (1 - s * s)),
            lambda s, t: (-a * t, 1.2 * pr * (1 - s * s)),
            perioral=self._peri,
        )
        return self._fill(cons, *self._mouth_region()[::-1])

    def _upper_raise_field(self) -> np.ndarray:
        r = self.config.upper_raise
        z = lambda s, t: (0.0, 0.0)  # noqa: E731
        cons = self._lip_cons(lambda s, t: (0.0, -r * (1 - s * s)), z, lambda s, t: (0.0, -0.65 * r * (1 - s * s)), z,
                               perioral=self._peri)
        return self._fill(cons, *self._mouth_region()[::-1])

    def _lower_drop_field(self) -> np.ndarray:
        d = self.config.lower_drop
        z = lambda s, t: (0.0, 0.0)  # noqa: E731
        cons = self._lip_cons(z, lambda s, t: (0.0, d * (1 - s * s)), z, lambda s, t: (0.0, 0.6 * d * (1 - s * s)),
                               perioral=self._peri)
        return self._fill(cons, *self._mouth_region()[::-1])

    def _smile_field(self) -> np.ndarray:
        cfg = self.config
        # mostly the corners; the lift by horizontal position t (shared by all four contours), not by
        # each contour's own s: nodes above each other rise together, so the thin wedge between
        # the inner and outer lip corners is carried, not squashed (by s it folded on fitted faces)
        f = lambda s, t: (cfg.smile_out * t * abs(t), -cfg.smile_up * min(t * t, 1.0))  # noqa: E731
        return self._fill(self._lip_cons(f, f, f, f, perioral=self._peri), *self._mouth_region()[::-1])

    def _blink_field(self, side: str) -> np.ndarray:
        cfg, g, f0 = self.config, self._groups, self._f0
        upper, lower, row2 = g.lids[side]
        beta = self._lid_meeting_shares(upper, lower, row2, cfg.blink_lower_share)
        gap = f0[lower] - f0[upper]  # per edge node, face units
        cons: dict[int, np.ndarray] = {int(upper[0]): np.zeros(2), int(upper[-1]): np.zeros(2)}
        for k in range(1, len(upper) - 1):
            cons[int(upper[k])] = (1.0 - beta[k]) * gap[k]
            cons[int(lower[k])] = -beta[k] * gap[k]
        for k, i in enumerate(row2):
            cons[int(i)] = cfg.lid_row2_follow * (1.0 - beta[k + 1]) * gap[k + 1]
        for k, i in enumerate(self._lid_row3(side)):
            cons[int(i)] = cfg.lid_row3_follow * (1.0 - beta[k + 1]) * gap[k + 1]
        # the canthi stay put: the corner fans' bounds on the meeting shares assume so
        free = g.eye_below[side]
        fixed = np.setdiff1d(np.flatnonzero(self._skin), free)
        return self._fill(cons, fixed, free)

    def _lid_row3(self, side: str) -> np.ndarray:
        """The crease row above the lash band, one node over each second-row node (empty in older wireframes)."""
        row3 = self.wireframe.groups.get(f"eye_{side}_upper_lid_row3")
        if row3 is None:
            return np.zeros(0, np.int64)
        row3 = np.asarray(row3, np.int64)
        if len(row3) != len(self._groups.lids[side][2]):
            raise ValueError(f"cannot rig this wireframe: eye_{side}_upper_lid_row3 must have one node "
                             "over each node of the second lid row")
        return row3

    def _lid_meeting_shares(self, upper: np.ndarray, lower: np.ndarray, row2: np.ndarray,
                            default: float) -> np.ndarray:
        """Share of each lid gap closed by the lower lid, (len(upper),).

        The lids meet at ``M = (1 - b) * lower + b * upper``.  Next to the eye
        corners the skin fan around the corner only stays unfolded if ``M`` keeps
        to the right side of the edges joining the corner to the skin beyond it
        (the canthus): each such triangle gives a linear bound on ``b``, and the
        default share is clipped into the bounds.
        """
        p = self.wireframe.nodes.astype(np.float64)
        side = next(s for s, rows in self._groups.lids.items() if rows[0][0] == upper[0])
        moving = set(np.r_[upper[1:-1], lower[1:-1], row2, self._lid_row3(side)].tolist())
        tris = self._skin_tris
        keep = self.config.min_area_ratio
        out = np.full(len(upper), default)
        for k in range(1, len(upper) - 1):
            lo_b, hi_b = 0.0, 1.0
            for node in (upper[k], lower[k]):
                for t in tris[(tris == node).any(axis=1)]:
                    others = [int(i) for i in t if i != node]
                    if any(i in moving for i in others):
                        continue
                    pts = p[t].copy()
                    j = int(np.flatnonzero(t == node)[0])
                    rest_area = _tri_area(pts)
                    pts[j] = p[lower[k]]
                    a0 = _tri_area(pts)
                    pts[j] = p[upper[k]]
                    a1 = _tri_area(pts) - a0  # area(b) = a0 + b * a1
                    need = keep * rest_area
                    if abs(a1) < 1e-12:
                        continue
                    bound = (need - a0) / a1
                    if a1 > 0:
                        lo_b = max(lo_b, bound)
                    else:
                        hi_b = min(hi_b, bound)
            out[k] = np.clip(default, lo_b, hi_b) if lo_b <= hi_b else 0.5 * (lo_b + hi_b)
        return out

    def _lip_close_fields(self) -> np.ndarray:
        """Scalar fields (N, P): displacement per unit gap of each inner-lip pair."""
        cfg, g, s = self.config, self._groups, self._s
        up, lo = g.lip_pairs
        a = cfg.close_upper_share
        free, fixed = self._mouth_region()
        s_pairs = s[up]
        # hat functions over the pairs, zero at the corners, interpolate onto the outer contours
        knots = np.r_[-1.0, s_pairs, 1.0]
        phis = []
        for k in range(len(up)):
            e = np.zeros(len(knots))
            e[k + 1] = 1.0
            cons: dict[int, np.ndarray] = {}
            for i in g.lower_outer:
                cons[int(i)] = np.array([-0.5 * (1 - a) * np.interp(s[i], knots, e), 0.0])
            for i in g.upper_outer:
                cons[int(i)] = np.array([0.5 * a * np.interp(s[i], knots, e), 0.0])
            for i in np.r_[g.upper_inner, g.lower_inner]:
                cons[int(i)] = np.zeros(2)
            cons[int(up[k])] = np.array([a, 0.0])
            cons[int(lo[k])] = np.array([-(1.0 - a), 0.0])
            phis.append(self._fill(cons, fixed, free)[:, 0])
        return np.stack(phis, axis=1)

    def _cavity_map(self) -> np.ndarray:
        """(n_cavity, N): each cavity ring node rides on the lips, between the inner and outer contours.

        A ring node at rest sits between its closest points on the inner and
        the outer lip contour of its half of the mouth, a fraction ``b`` of the
        way out.  Posed, it stays that fraction of the way between the same two
        contour points (each interpolated between its two contour nodes), so it
        stays inside the lip and the ring keeps covering the lips' opening.
        """
        g, p0 = self._groups, self.wireframe.nodes.astype(np.float64)
        m = np.zeros((len(g.cavity), self._n))
        ring = []
        for r, c in enumerate(g.cavity):
            if c in g.cavity_centre:
                continue
            upper = c in g.cavity_upper
            inner = g.upper_inner if upper else g.lower_inner
            outer = g.upper_outer if upper else g.lower_outer
            wi, qi = _closest_on_polyline(p0, inner, p0[c])
            wo, qo = _closest_on_polyline(p0, outer, p0[c])
            span = np.linalg.norm(qo - qi)
            b = float(np.clip(np.linalg.norm(p0[c] - qi) / span, 0.0, 1.0)) if span > 1e-9 else 0.5
            for (j, w) in wi:
                m[r, j] += (1.0 - b) * w
            for (j, w) in wo:
                m[r, j] += b * w
            ring.append(r)
        for r, c in enumerate(g.cavity):
            if c in g.cavity_centre:
                m[r] = m[ring].mean(axis=0)
        return m

    # ------------------------------------------------------------ expressions

    def _expression_fields(self) -> dict[str, np.ndarray]:
        """The expression and gaze controls' displacement fields (N, 2), face units at the control's maximum.

        Each is one muscle (group) of Waters' model: a linear muscle pulls the
        skin at its insertion along its fibres, and the pull falls off
        smoothly through the skin it drags (Waters 1987).  Here the insertion's
        travel is prescribed on the nodes of the features the muscle moves (a
        brow, a lid, the lips), and the falloff is the harmonic fill over the
        region the muscle reaches; the rest of the skin stays put.  The fields
        are linear, so they add to each other and to the speech controls.
        ``surprise``'s jaw share goes through ``jaw_open`` (:meth:`jaw_opening`).

        References
        ----------
        K. Waters, "A muscle model for animating three-dimensional facial
        expression", SIGGRAPH 1987, Computer Graphics 21(4), 17-24.
        P. Ekman and W. V. Friesen, *Facial Action Coding System*, 1978 (the AU
        numbers in the comments).
        """
        cfg = self.config
        up_lift = lambda m: (0.0, -1.0)  # noqa: E731 - the whole brow, along -v
        out: dict[str, np.ndarray] = {}
        # frontalis (AU1+2): the brows and the forehead above them slide up; the hairline stays
        out["brow_raise"] = self._brow_field(up_lift, cfg.brow_up)
        # corrugator (AU4): brows down and drawn together, most at the inner ends
        frown = lambda m: (cfg.frown_in * (1.0 - m), cfg.frown_down * (1.0 - 0.5 * m))  # noqa: E731
        out["brow_frown"] = self._brow_field(frown, 1.0)
        # zygomatic major (AU12, the old smile field) with the cheeks and lower lids lifting (AU6)
        out["smile"] = self._smile_field() + self._cheek_field(cfg.cheek_up, cfg.squint)
        # depressor anguli oris (AU15): the corners down; the inner brows up (AU1), the "sad brows"
        # by horizontal position t like the smile, so the lip corners' thin wedge is carried
        sad_mouth = lambda s, t: (0.0, cfg.sad_down * min(t * t, 1.0))  # noqa: E731
        inner_up = lambda m: (0.15 * (1.0 - m) ** 2, -(1.0 - m) ** 2)  # noqa: E731
        out["sad"] = (self._fill(self._lip_cons(sad_mouth, sad_mouth, sad_mouth, sad_mouth, perioral=self._peri),
                                 *self._mouth_region()[::-1])
                      + self._brow_field(inner_up, cfg.sad_brow))
        # surprise: the upper lids wide (levator palpebrae, AU5); its brows (AU1+2) and its jaw
        # (AU26) go through brow_raise and jaw_open (_shared_muscles)
        out["surprise"] = self._lid_field(cfg.surprise_lid, 0.0)
        # anger: a glare (AU5) with tensed lower lids (AU7), lips pressed thin and narrowed
        # (AU23/24: the outer contours come in towards the inner ones, which stay); its brows
        # (AU4) go through brow_frown (_shared_muscles)
        pr = cfg.anger_press
        # the lower lip's red is pressed up and thin (AU24 pushes it against the upper); the upper
        # lip keeps its height, which upper_lip_raise already thins for F and V; the thin lip
        # corners keep their shape: the pressing falls off as (1 - s^2)^2
        press_lo = lambda s, t: (-0.3 * pr * t, -pr * (1 - s * s) ** 2)  # noqa: E731
        narrow = lambda s, t: (-0.3 * pr * t, 0.0)  # noqa: E731
        out["anger"] = (self._lid_field(cfg.anger_lid, cfg.anger_lower_lid)
                        + self._fill(self._lip_cons(narrow, narrow, narrow, press_lo, perioral=self._peri),
                                     *self._mouth_region()[::-1]))
        out["disgust"] = self._disgust_field(cfg.disgust_nose)
        out["gaze_x"], out["gaze_y"] = self._gaze_fields()
        return out

    def _brow_field(self, fn, amount: float) -> np.ndarray:
        """Both brows moved by ``amount * fn(m)`` = (towards the midline, along v), m = 0 at the inner end, 1 outer.

        The forehead above and the lid crease below follow harmonically; the
        hairline, the face outline, the lids' edges and second rows, the eye
        corners and everything below the eye line stay put.
        """
        g, f0, wf = self._groups, self._f0, self.wireframe
        cons: dict[int, np.ndarray] = {}
        for side, inward in (("l", 1.0), ("r", -1.0)):
            # the brow's own row; the skin above it (brow_*_upper) is free, so the forehead's
            # compression is spread from the brow to the hairline
            nodes = wf.group(f"brow_{side}").astype(np.int64)
            u = f0[nodes, 0]
            inner, outer = (u.max(), u.min()) if inward > 0 else (u.min(), u.max())
            m = np.clip((u - inner) / (outer - inner), 0.0, 1.0)
            for i, mm in zip(nodes, m):
                d_in, d_v = fn(float(mm))
                cons[int(i)] = amount * np.array([inward * d_in, d_v])
        keep = np.r_[g.face_outline, g.margin, g.border, g.nose, g.eye_canthi["l"], g.eye_canthi["r"],
                     *(np.r_[g.lids[s][0], g.lids[s][1], g.lids[s][2], g.eye_below[s]] for s in ("l", "r"))]
        movable = self._skin & (f0[:, 1] < 0.0)
        movable[keep] = False
        free = np.flatnonzero(movable)
        return self._fill(cons, np.setdiff1d(np.flatnonzero(self._skin), free), free)

    def _lid_profile(self, lid: np.ndarray) -> np.ndarray:
        """(K,) 1 - s^2 along a corner-to-corner lid row, s = -1 .. 1 by position along the eye line."""
        u = self._f0[lid, 0]
        s = (u - 0.5 * (u[0] + u[-1])) / (0.5 * (u[-1] - u[0]))
        return np.clip(1.0 - s * s, 0.0, 1.0)

    def _lid_field(self, upper_lift: float, lower_lift: float) -> np.ndarray:
        """Both eyes: the upper lids' edges lift by ``upper_lift``, the lower lids rise by ``lower_lift`` (face units).

        The upper lid retracts under its fold: its second and crease rows
        follow by ``lift_row2_follow`` and ``lift_row3_follow``; the skin below
        the lower lid follows it harmonically.  The eye corners stay put.
        """
        cfg, g = self.config, self._groups
        cons: dict[int, np.ndarray] = {}
        free = []
        for side in ("l", "r"):
            upper, lower, row2 = g.lids[side]
            w = self._lid_profile(upper)
            for k in range(len(upper)):
                cons[int(upper[k])] = np.array([0.0, -upper_lift * w[k]])
                cons[int(lower[k])] = np.array([0.0, -lower_lift * w[k]]) if 0 < k < len(upper) - 1 else np.zeros(2)
            for k, i in enumerate(row2):
                cons[int(i)] = np.array([0.0, -cfg.lift_row2_follow * upper_lift * w[k + 1]])
            for k, i in enumerate(self._lid_row3(side)):
                cons[int(i)] = np.array([0.0, -cfg.lift_row3_follow * upper_lift * w[k + 1]])
            free.append(g.eye_below[side])
        free = np.concatenate(free)
        return self._fill(cons, np.setdiff1d(np.flatnonzero(self._skin), free), free)

    def _cheek_field(self, cheek_up: float, squint: float) -> np.ndarray:
        """The smile's cheeks: the cheek nodes above the mouth corners lift (and spread a little),
        the lower lids rise by ``squint`` (orbicularis oculi); the skin between follows."""
        g, f0, wf = self._groups, self._f0, self.wireframe
        v_corner = float(f0[np.r_[wf.group("mouth_corner_l"), wf.group("mouth_corner_r")], 1].mean())
        cons: dict[int, np.ndarray] = {}
        for side, out_sign in (("l", -1.0), ("r", 1.0)):
            upper, lower, _ = g.lids[side]
            w = self._lid_profile(upper)
            for k in range(1, len(lower) - 1):
                cons[int(lower[k])] = np.array([0.0, -squint * w[k]])
            for i in wf.group(f"cheek_{side}"):
                if f0[i, 1] < v_corner:
                    cons[int(i)] = cheek_up * np.array([0.3 * out_sign, -1.0])
        lips = np.r_[g.upper_outer, g.lower_outer, g.upper_inner, g.lower_inner, g.perioral]
        keep = np.r_[g.face_outline, g.margin, g.border, g.nose, g.jaw, lips, g.eyes_all]
        movable = self._skin & (f0[:, 1] > 0.0) & (f0[:, 1] < v_corner + 0.1)
        movable[keep] = False
        movable[np.r_[g.eye_below["l"], g.eye_below["r"]]] = True
        free = np.flatnonzero(movable)
        return self._fill(cons, np.setdiff1d(np.flatnonzero(self._skin), free), free)

    def _disgust_field(self, nose: float) -> np.ndarray:
        """Levator labii alaeque nasi (AU9): the nose wings rise and the cheeks beside the nose follow;
        the lips (their lift goes through ``upper_lip_raise``), the eyes and everything above stay."""
        g, f0, wf = self._groups, self._f0, self.wireframe
        cons: dict[int, np.ndarray] = {}
        v_bridge = float(f0[wf.ibug68[30], 1])  # nose tip's top: the bridge above it stays
        for i in g.nose:
            if f0[i, 1] > v_bridge:
                # wings (off the midline) rise most, the tip least
                off = min(abs(float(f0[i, 0])) / 0.16, 1.0)
                cons[int(i)] = np.array([0.0, -nose * (0.3 + 0.7 * off)])
        lips = np.r_[g.upper_outer, g.lower_outer, g.upper_inner, g.lower_inner]
        band = self._skin & (f0[:, 1] > float(f0[np.r_[g.eye_below["l"], g.eye_below["r"]], 1].max()))
        band &= f0[:, 1] < float(f0[lips, 1].min())
        band[np.r_[g.face_outline, g.margin, g.border, g.jaw, g.eyes_all, g.nose, lips]] = False
        free = np.flatnonzero(band)
        return self._fill(cons, np.setdiff1d(np.flatnonzero(self._skin), free), free)

    def _gaze_fields(self) -> tuple[np.ndarray, np.ndarray]:
        """(gaze_x, gaze_y) fields: the eyeball centre nodes travel; for gaze_y the upper lids ride along.

        The renderer (``render/eyes.py``) reads the iris offset from the centre
        node, so the travel is the iris's travel.  Both eyes turn together
        (conjugate gaze).
        """
        cfg, g, f0 = self.config, self._groups, self._f0
        gx = np.zeros((self._n, 2))
        for side, (centre, _, _) in eyeball_parts(self.wireframe).items():
            opening = self.wireframe.group(f"eye_{side}_opening")
            half_w = 0.5 * float(np.ptp(f0[opening, 0]))
            gx[centre] = (cfg.gaze_travel_x * half_w, 0.0)
        # looking down the lids lower with the cornea, looking up they lift: one linear field
        gy = self._lid_field(-cfg.gaze_lid_follow * cfg.gaze_travel_y, 0.0)
        for side, (centre, _, _) in eyeball_parts(self.wireframe).items():
            gy[centre] = (0.0, cfg.gaze_travel_y)
        return gx, gy

    def _lid_close_fields(self, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What a blink does per unit of lid gap left by the other controls.

        Returns (upper (P,), lower (P,), nodes (K,), psi (K, P), rest gap (P, 2) pixels):
        a blink ``b`` adds ``b * psi @ delta`` to the nodes, ``delta`` being each
        lid pair's gap change from the rest gap (not counting the blink's own).
        Pair k's unit field moves like the blink field: the upper edge by
        ``1 - beta_k``, the lower by ``-beta_k``, the second and crease rows by
        their follow shares, the skin below the lid harmonically.
        """
        cfg, g = self.config, self._groups
        upper, lower, row2 = g.lids[side]
        row3 = self._lid_row3(side)
        beta = self._lid_meeting_shares(upper, lower, row2, cfg.blink_lower_share)
        free = g.eye_below[side]
        fixed = np.setdiff1d(np.flatnonzero(self._skin), free)
        cols = []
        for k in range(1, len(upper) - 1):
            cons = {int(i): np.zeros(1) for i in np.r_[upper, lower, row2, row3]}
            cons[int(upper[k])] = np.array([1.0 - beta[k]])
            cons[int(lower[k])] = np.array([-beta[k]])
            cons[int(row2[k - 1])] = np.array([cfg.lid_row2_follow * (1.0 - beta[k])])
            if len(row3):
                cons[int(row3[k - 1])] = np.array([cfg.lid_row3_follow * (1.0 - beta[k])])
            ci = np.fromiter(cons.keys(), dtype=np.int64, count=len(cons))
            fx = np.setdiff1d(fixed, ci)
            known = np.r_[ci, fx]
            vals = np.r_[np.concatenate(list(cons.values())), np.zeros(len(fx))][:, None]
            cols.append(self._harmonic(known, vals, np.setdiff1d(free, ci))[:, 0])
        psi = np.stack(cols, axis=1)
        nodes = np.flatnonzero(np.abs(psi).max(axis=1) > 0)
        p0 = self.rest.astype(np.float64)
        g0 = (p0[lower[1:-1]] - p0[upper[1:-1]]).astype(np.float32)
        return upper[1:-1], lower[1:-1], nodes, psi[nodes].astype(np.float32), g0

    # ------------------------------------------------------------ fold safety

    def _set_bases(self, img: np.ndarray) -> None:
        b = img.copy()
        b[_I["jaw_open"]] *= self.jaw_limit
        b[_LIP_ROWS] *= self.lip_limit
        b[_EXPRESSION_ROWS] *= self.expression_limit
        self._bases = b.reshape(N_CONTROLS, -1).astype(np.float32)
        # the arc's term goes with the square of the angle's sine, so with the square of the limit
        self._jaw_arc = (self.jaw_limit ** 2 * self._jaw_arc_full).astype(np.float32)

    def _min_area_ratio(self, c: np.ndarray) -> float:
        return float(self._area_ratios(c).min())

    def _area_ratios(self, c: np.ndarray) -> np.ndarray:
        """Smallest posed-to-rest area ratio of any skin triangle, per control vector (F,)."""
        p = self.pose_many(c)
        # only triangles with a moving corner can change area (most of the skin stays put
        # for any one region's controls): a few times less work for the checks
        moved = np.any(p != self.rest, axis=(0, 2))
        sel = moved[self._skin_tris].any(axis=1)
        if not sel.any():
            return np.ones(len(p))
        q = p[:, self._skin_tris[sel]]  # (F, T, 3, 2): one gather
        e1, e2 = q[:, :, 1] - q[:, :, 0], q[:, :, 2] - q[:, :, 0]
        area = 0.5 * (e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0])
        r = (area / self._skin_rest_area[sel]).min(axis=1)
        # a pose that is not finite is as bad as a fold (never a silent pass of a NaN comparison)
        return np.where(np.isfinite(r), r, -np.inf)

    def _check_rest(self) -> None:
        """A rest mesh with a folded or collapsed skin triangle has no fold-free pose: say so."""
        a = self._skin_rest_area
        bad = int(np.count_nonzero(~(a > 1e-6)))
        if bad or not np.all(np.isfinite(self.rest)):
            raise FaceNotAnimatable(f"this face's fitted mesh is folded at rest ({bad} skin triangles with no "
                                    "positive area): it cannot be animated; refit it or correct it with facemap edit")

    def _jaw_ratio(self, lim: float) -> float:
        self.jaw_limit = lim
        self._set_bases(self._bases_full)
        return self._min_area_ratio(_corner_controls(["jaw_open"], ["lip_close", "lower_lip_drop"]))

    def _lip_ratio(self, lim: float) -> float:
        # the lips' shapes on top of the jaw (whose limit is already set): every corner of the mouth's
        # speech controls (the thin triangles at the mouth corners and the chin's band are the first to go)
        self.lip_limit = lim
        self._set_bases(self._bases_full)
        return self._min_area_ratio(_corner_controls([], ["jaw_open"] + _LIP_CORNERS))

    def _head_ratio(self, lim: float) -> float:
        self.head_limit = lim
        return self._min_area_ratio(_corner_controls(["head_dx", "head_dy", "head_roll"], ["jaw_open"],
                                                    with_zero=True))

    def _ratio_limit(self, ratio, threshold: float, steps: int = 14) -> float:
        """Largest factor in [0, 1] at which ``ratio(factor)`` (the smallest area ratio) keeps ``threshold``.

        Where even factor 0 leaves less than the threshold (the controls before
        this one took the budget), the bound is half of what factor 0 leaves; where
        factor 0 leaves nothing (a fold this knob cannot undo) the amplitude is left
        alone and :meth:`_check_limits` decides.
        """
        if ratio(1.0) >= threshold:
            return 1.0
        r0 = ratio(0.0)
        if not r0 > 0.0:
            ratio(1.0)
            return 1.0
        bound = min(threshold, 0.5 * r0)
        return self._safe_limit(lambda lim: ratio(lim) >= bound, steps)

    def _region_corners(self) -> tuple[np.ndarray, np.ndarray]:
        """Every corner of the eye region's and the mouth region's controls, (E, C) and (M, C)."""
        # each region's controls at every corner together (the fields are local, so regions that
        # share no skin cannot fold each other); tests/test_expressions.py checks all 20 together
        eyes = _corner_controls([], ["brow_raise", "brow_frown", "sad", "surprise", "anger", "smile", "disgust",
                                     "gaze_y", "blink_l"])
        eyes[:, _I["blink_r"]] = eyes[:, _I["blink_l"]]
        mouth = _corner_controls([], ["smile", "sad", "anger", "disgust", "surprise", "jaw_open", "lip_close",
                                      "lip_round", "lip_width", "upper_lip_raise", "lower_lip_drop"])
        return eyes, mouth

    def _expression_limit(self) -> float:
        """The expression fold limit: bisection on the corners that come close, then checked on all."""
        eyes, mouth = self._region_corners()
        c = np.vstack([eyes, mouth])

        def ratios(cc: np.ndarray) -> np.ndarray:
            # each set on its own: a set's moving triangles are fewer than both sets' together
            if len(cc) == len(c):
                return np.concatenate([self._area_ratios(cc[:len(eyes)]), self._area_ratios(cc[len(eyes):])])
            return self._area_ratios(cc)

        r = ratios(c)
        # half the fold budget, or half what the speech controls alone leave (their corners, the
        # vectors with no expression, take the thin lip corners close to the budget on some photos);
        # the speech limits keep that positive, and where they could not (_check_limits says so)
        # the expressions still get a positive bound rather than none
        speech = ~c[:, _EXPRESSION_ROWS].any(axis=1)
        need = 0.5 * min(self.config.min_area_ratio, float(r[speech].min()))
        if not need > 0.0:
            need = 0.5 * self.config.min_area_ratio
        if r.min() >= need:
            return 1.0
        # the bisection poses only the corners that came within 3x of the bound at full amplitude
        # (a few dozen of the 2560): a smaller amplitude moves every node less
        close = c[r < 3.0 * need]

        def ok(lim: float, cc: np.ndarray = close) -> bool:
            self.expression_limit = lim
            self._set_bases(self._bases_full)
            return bool(ratios(cc).min() >= need)

        lim = self._safe_limit(ok, steps=6)
        while lim > 1e-3 and not ok(lim, c):  # the rest of the corners, once
            lim *= 0.8
        if not ok(lim, c):
            lim = 0.0
            ok(lim, c)
        return lim

    def _check_limits(self) -> None:
        """The limits found must leave every region's corners unfolded; a face where no limit can is an error."""
        eyes, mouth = self._region_corners()
        head = _corner_controls(["head_dx", "head_dy", "head_roll"], ["jaw_open"], with_zero=True)
        worst = min(float(self._area_ratios(cc).min()) for cc in (eyes, mouth, head))
        if not worst > _FOLD_FLOOR:
            raise FaceNotAnimatable(
                f"this face cannot be animated without folding its mesh (smallest posed-to-rest triangle area "
                f"ratio {worst:.3f} with every control limited): the face is too close to the photo's edge "
                "or its fit is distorted; try a photo with more room around the face")

    @staticmethod
    def _safe_limit(ok, steps: int = 14) -> float:
        """Largest factor in (0, 1] for which ``ok`` holds, by ``steps`` of bisection (1 if it already holds)."""
        if ok(1.0):
            return 1.0
        if not ok(0.0):
            ok(1.0)  # this knob cannot help; leave the amplitude alone
            return 1.0
        lo, hi = 0.0, 1.0
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        ok(lo)
        return lo


def eyeball_parts(wireframe: Wireframe) -> dict[str, tuple[int, np.ndarray, np.ndarray]]:
    """Each eyeball fan's nodes: ``{side: (centre, upper ring, lower ring)}``.

    The centre is the fan's hub (the node inside every fan triangle); the
    upper ring is the ring nodes above the hub along the face's v axis (the
    rig moves them with the upper lid), the lower ring the others, which only
    ever move rigidly with the head: the renderer measures the eyeball's
    frame on them.
    """
    fr = face_frame(wireframe)
    out = {}
    for side in ("l", "r"):
        tris = wireframe.layer(f"eyeball_{side}")
        ids, counts = np.unique(tris, return_counts=True)
        centre = int(ids[np.argmax(counts)])
        if counts.max() != len(tris):
            raise ValueError(f"cannot rig this wireframe: eyeball_{side} must be a fan about one hub node")
        ring = ids[ids != centre].astype(np.int64)
        v = fr.to_face(wireframe.nodes[ring])[:, 1] - fr.to_face(wireframe.nodes[centre])[1]
        # a small tolerance keeps the ring's corner nodes (at the hub's height) in the rigid half
        eps = 0.01
        out[side] = (centre, ring[v < -eps], ring[v >= -eps])
    return out


def _corner_controls(main: list[str], others: list[str], with_zero: bool = False) -> np.ndarray:
    """Control vectors at the extremes of ``main`` (all at their max, or with -max/0/max) x corners of ``others``."""
    def levels(name: str, zero: bool) -> list[float]:
        _, lo, hi = CONTROLS[name]
        vals = [lo, hi] + ([0.0] if zero and lo < 0 < hi else [])
        return sorted(set(vals))

    grids = [levels(n, with_zero) if with_zero else [CONTROLS[n][2]] for n in main] + [levels(n, False) for n in others]
    mesh = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, len(grids))
    out = np.zeros((len(mesh), N_CONTROLS), np.float32)
    for k, n in enumerate(main + others):
        out[:, _I[n]] = mesh[:, k]
    return out


def _closest_on_polyline(p: np.ndarray, idx: np.ndarray, q: np.ndarray) -> tuple[list[tuple[int, float]], np.ndarray]:
    """Closest point to ``q`` on the polyline through nodes ``idx``: ([(node, weight), (node, weight)], point)."""
    best = (np.inf, None, None)
    for a, b in zip(idx[:-1], idx[1:]):
        d = p[b] - p[a]
        t = float(np.clip(np.dot(q - p[a], d) / max(np.dot(d, d), 1e-12), 0.0, 1.0))
        x = p[a] + t * d
        dist = float(np.linalg.norm(q - x))
        if dist < best[0]:
            best = (dist, [(int(a), 1.0 - t), (int(b), t)], x)
    return best[1], best[2]


def _tri_area(p: np.ndarray) -> float:
    return 0.5 * float((p[1, 0] - p[0, 0]) * (p[2, 1] - p[0, 1]) - (p[1, 1] - p[0, 1]) * (p[2, 0] - p[0, 0]))


def _laplacian(p: np.ndarray, tris: np.ndarray, n: int) -> np.ndarray:
    """Dense graph Laplacian (N, N) of the triangles' edges, weights 1/length (max principle holds)."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e.sort(axis=1)
    e = np.unique(e, axis=0)
    w = 1.0 / np.maximum(np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1), 1e-6)
    lap = np.zeros((n, n))
    lap[e[:, 0], e[:, 1]] = -w
    lap[e[:, 1], e[:, 0]] = -w
    lap[np.arange(n), np.arange(n)] = -lap.sum(axis=1)
    return lap


def _inside_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test, (N,) bool."""
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    cond = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (np.sum(cond & (x < xc), axis=1) % 2) == 1


class _RigGroups:
    """The node groups the rig needs, checked once with messages naming what is missing."""

    def __init__(self, wf: Wireframe) -> None:
        def grp(name: str) -> np.ndarray:
            try:
                return wf.group(name).astype(np.int64)
            except KeyError as e:
                raise ValueError(f"cannot rig this wireframe: {e.args[0]}") from None

        self.jaw = grp("jaw")
        self.face_outline = grp("face_outline")
        self.nose = grp("nose")
        self.margin = grp("margin")
        self.perioral = grp("perioral")
        self.border = grp("border")
        self.upper_outer, self.lower_outer = grp("upper_lip_outer"), grp("lower_lip_outer")
        self.upper_inner, self.lower_inner = grp("upper_lip_inner"), grp("lower_lip_inner")
        self.lower_teeth = grp("lower_teeth")
        self.cavity = grp("mouth_cavity")
        self.cavity_upper = set(grp("mouth_cavity_upper").tolist())
        self.cavity_centre = set(grp("mouth_cavity_center").tolist())
        if len(self.upper_inner) != len(self.lower_inner) or self.upper_inner[0] != self.lower_inner[0] \
                or self.upper_inner[-1] != self.lower_inner[-1]:
            raise ValueError("cannot rig this wireframe: inner lip contours must run corner to corner "
                             "with the same number of nodes and shared corners")
        # pairs of facing inner-lip nodes (the corners are shared and need no closing)
        self.lip_pairs = (self.upper_inner[1:-1], self.lower_inner[1:-1])
        self.lids, self.eye_below, self.eye_canthi = {}, {}, {}
        eyes = []
        for s in ("l", "r"):
            up, lo, r2 = grp(f"eye_{s}_upper_lid"), grp(f"eye_{s}_lower_lid")[::-1], grp(f"eye_{s}_upper_lid_row2")
            if len(up) != len(lo) or up[0] != lo[0] or up[-1] != lo[-1] or len(r2) != len(up) - 2:
                raise ValueError(f"cannot rig this wireframe: eye_{s} lid rows must run corner to corner "
                                 "with shared corners and a second row two nodes shorter")
            self.lids[s] = (up, lo, r2)
            self.eye_below[s], self.eye_canthi[s] = grp(f"eye_{s}_below"), grp(f"eye_{s}_canthi")
            eyes += [up, lo, r2, self.eye_below[s], self.eye_canthi[s], grp(f"brow_{s}"), grp(f"eyeball_{s}")]
        self.eyes_all = np.unique(np.concatenate(eyes))
