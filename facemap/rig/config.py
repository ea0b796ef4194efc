"""The rig's amplitudes and shares, checked on construction."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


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
        follows in a blink, in [0, 1].  The skin from the crease row up to the
        brow row stretches by the crease row's travel, and the brow's hair
        fills most of that band (the brow row sits on the hair's top edge, and
        the band is only 0.08-0.2 eye distances tall on the corpus): any travel
        drags hair onto the closing lid.  So by default the crease row stays
        and the closed lid is the lash band (slid down whole) over the crease
        skin between the second row and the crease, stretched; the brows'
        texture does not move at all.
    rigid_glasses : bool
        Keep a glasses frame rigid: the nodes of the wireframe's ``glasses``
        group (the frame found in the photo, :func:`facemap.look.glasses.with_glasses`)
        move only with the head in every control, but for the lids' rows and
        the eyeballs, which still blink and look behind clear lenses (behind
        dark ones, the ``glasses_opaque`` group, they are held too).  Brows the
        frame holds stay; the skin above them still lifts.  Without the group
        it changes nothing.
    head_roll_pivot : float
        Head roll pivot below the eye line (along v), inter-ocular units; the
        nod's (``head_pitch``) axis is at this height too.
    turn_depth : float
        Depth of the turn's and the nod's axes (``head_yaw``, ``head_pitch``)
        behind the eye line, inter-ocular units, in [0, 3].  A real head turns
        about the neck, about 1 behind; seen orthographically that is this
        turn plus a shift across the image of ``(1 - turn_depth) sin(yaw)``,
        which ``head_dx`` and ``head_dy`` already move (the retargeting solves
        them together).  About the cheeks' depth the turn itself hardly shifts
        the face, so on a cramped photo it does not share the shift's fold
        budget (on the corpus 1.0 would leave it a fifth of its range).
    nose_depth : float
        Height of the generic head's nose tip over its cheeks, inter-ocular
        units, in [0, 0.5]: what makes a turn move the nose across the face.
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
    lid_row3_follow: float = 0.0
    rigid_glasses: bool = True
    head_roll_pivot: float = 0.7
    turn_depth: float = 0.25
    nose_depth: float = 0.2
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
        if not isinstance(self.rigid_glasses, bool):
            raise ValueError(f"RigConfig.rigid_glasses must be True or False, got {self.rigid_glasses!r}")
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
        if not 0.0 <= self.turn_depth <= 3.0:
            raise ValueError(f"RigConfig.turn_depth must be in [0, 3] inter-ocular units, got {self.turn_depth}")
        if not 0.0 <= self.nose_depth <= 0.5:
            raise ValueError(f"RigConfig.nose_depth must be in [0, 0.5] inter-ocular units, got {self.nose_depth}")
        if not 0.0 < self.min_area_ratio < 1.0:
            raise ValueError(f"RigConfig.min_area_ratio must be in (0, 1), got {self.min_area_ratio}")
