"""Expressions as Waters-style muscles: brows, cheeks, lids, nose and upper lip.

References
----------
K. Waters, "A muscle model for animating three-dimensional facial
expression", SIGGRAPH 1987, Computer Graphics 21(4), 17-24.
"""

from __future__ import annotations

import numpy as np

# A felt smile's squint (AU6, orbicularis oculi): the cheek's lift pushes the lower lid up with it,
# by this share of ``cheek_up`` on top of ``squint``, and the upper lid's edge comes down by
# SMILE_UPPER_LID (eye distances; its crease and the brows stay).  Real smiles (franck.mp4 frames
# 41, 66) narrow the opening by a third; ``squint`` alone (0.012) moved the lower lid a pixel.
# (Candidates for RigConfig fields.)
CHEEK_LID_SHARE = 0.4
SMILE_UPPER_LID = 0.01


class _MuscleFields:
    """Mixin of :class:`Rig`: the expression controls' fields."""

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
        out["smile"] = (self._smile_field() + self._cheek_field(cfg.cheek_up, cfg.squint + CHEEK_LID_SHARE * cfg.cheek_up)
                        + self._squint_field(SMILE_UPPER_LID))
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

        The forehead above and the lid crease below follow harmonically; a
        glasses frame's nodes (``Rig._rigid``) stay, and where they hold the
        brow the row above it (``brow_*_upper``) is pulled instead; the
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
            if np.isin(nodes, self._rigid).any() and f"brow_{side}_upper" in wf.groups:
                # a glasses frame holds (part of) the brow still (Rig._fill drops its nodes' travel):
                # the frontalis lifts the skin above the frame instead, so the forehead still moves
                nodes = np.r_[nodes, wf.group(f"brow_{side}_upper").astype(np.int64)]
                u = f0[nodes, 0]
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
