"""The rig: every control's field assembled at construction, a frame posed by a matrix product."""

from __future__ import annotations

import numpy as np

from .control import N_CONTROLS, clip
from .detail import DETAIL_POINTS, _ShapeDetail
from ..types import Wireframe, signed_areas
from .config import RigConfig
from .frame import face_frame
from .harmonic import _HarmonicFills, _inside_polygon, _laplacian, _RigGroups
from .indices import _I, _SHARED_FROM
from .lids import _LidFields, eyeball_parts
from .limits import _FoldLimits
from .mouth import _MouthFields
from .muscles import _MuscleFields
from .turn import _HeadTurn


class Rig(_HarmonicFills, _MouthFields, _LidFields, _MuscleFields, _HeadTurn, _FoldLimits, _ShapeDetail):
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
    lip_limit, jaw_limit, head_limit, turn_limit : float
        Factors in (0, 1] applied to the lip (width, round, upper raise, lower
        drop), jaw, head (shift and roll) and turn (yaw and pitch) amplitudes so
        that no skin triangle folds on this photo at any corner of those
        controls' box (1 unless the face is cramped by the border).  The turn's
        is found last, with the head's corners in force, so the shift and roll
        keep the range they had before the turn existed.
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
        self._rigid = self._rigid_nodes()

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
        for side, (_centre, upper_ring, _) in self.eyeballs.items():
            lid = g.lids[side][0]
            nearest = lid[np.argmin(np.linalg.norm(p0[upper_ring, None] - p0[None, lid], axis=2), axis=1)]
            img[np.ix_(not_blink, upper_ring)] = img[np.ix_(not_blink, nearest)]
        # Blinks close the lid gap that the other controls leave (bilinear, as lip_close does).
        self._lid_close = {side: self._lid_close_fields(side) for side in ("l", "r")}

        self._bases_full = img
        self._head_w = self._head_weights()
        self._pivot = fr.origin + fr.scale * cfg.head_roll_pivot * fr.v
        self._depth = self._node_depth()
        self.lip_limit = 1.0
        self.jaw_limit = 1.0
        self.head_limit = 1.0
        self._turn_lim: float | None = None  # found on first use (turn_limit): most tracks never turn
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

    def pose_many(self, controls: np.ndarray, *, detail: np.ndarray | None = None) -> np.ndarray:
        """Node positions for F control vectors at once.

        Parameters
        ----------
        controls : array_like of shape (F, C)
        detail : array_like of shape (F, K, 2), optional
            Offsets of the iBUG landmarks ``facemap.rig.detail.DETAIL_POINTS``
            (K of them) beyond what the controls pose, face units (along the
            eye line, towards the chin), in the face's own frame (before the
            head's motion): what a tracked driver's face does that the
            controls cannot say (:mod:`facemap.rig.detail`).  Each is clipped
            to ``DETAIL_MAX``; a frame whose detail would fold a skin triangle
            gets less of it.  None or zeros: the controls' pose, bit for bit.

        Returns
        -------
        ndarray of shape (F, N, 2), float32
        """
        c = np.asarray(controls, dtype=np.float32)
        if c.ndim != 2 or c.shape[1] != N_CONTROLS:
            raise ValueError(f"controls must have shape (F, {N_CONTROLS}), got {c.shape}")
        if detail is None:
            return self._pose(c, None)
        d = np.asarray(detail, dtype=np.float32)
        if d.shape != (len(c), len(DETAIL_POINTS), 2):
            raise ValueError(f"detail must have shape ({len(c)}, {len(DETAIL_POINTS)}, 2), got {d.shape}")
        if not np.all(np.isfinite(d)):
            raise ValueError("detail contains NaN or infinite numbers")
        return self._pose_detailed(clip(c), d)

    @property
    def turn_limit(self) -> float:
        """Factor in [0, 1] applied to ``head_yaw`` and ``head_pitch`` so that no skin triangle folds
        at any corner of the turn with the head's and the mouth's controls (0: this face does not
        turn).  Found on first use and kept: speech never turns the head, so a rig built for it
        does not pay the search (about 1,600 posed corners)."""
        lim = self._turn_lim
        if lim is None:  # two threads may both search: they find the same value
            lim = self._turn_lim = self._turn_limit(self.config.min_area_ratio)
        return lim

    def _pose(self, c: np.ndarray, turn_limit: float | None) -> np.ndarray:
        """:meth:`pose_many` of checked controls (F, C) float32, the turn at ``turn_limit`` (None: the rig's)."""
        c = clip(c)
        return self._apply_head(self._pose_face(c), c, turn_limit)

    def _pose_face(self, c: np.ndarray) -> np.ndarray:
        """The face's own pose (F, N, 2) of clipped controls (F, C): everything but the head's motion."""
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
        return p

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

    # ------------------------------------------------------------- rigid glasses

    def _rigid_nodes(self) -> np.ndarray:
        """Nodes (K,) int64 a glasses frame covers (``glasses`` group), less the eyes' moving parts.

        The lids' edges, the lash band's second row, the crease row and the
        eyeball fans stay free: a blink or a look still happens behind clear
        lenses (their triangles hold the eye seen through the glass, not the
        frame), and a lid that lifts (surprise, anger, an upward look) folds
        nothing against a held crease row.  A blink leaves the crease row
        still anyway (``lid_row3_follow``); only the lifts move it, and a top
        rim as low as the crease bends by that much.  Behind dark lenses
        (``glasses_opaque``) they are held too.
        """
        wf, g = self.wireframe, self._groups
        self._opaque_lenses = False
        if not self.config.rigid_glasses or "glasses" not in wf.groups:
            return np.zeros(0, np.int64)
        eyes = [wf.layer(f"eyeball_{s}").ravel() for s in ("l", "r")]
        eyes += [np.r_[g.lids[s][0], g.lids[s][1], g.lids[s][2], self._lid_row3(s)] for s in ("l", "r")]
        rigid = np.setdiff1d(wf.group("glasses").astype(np.int64), np.concatenate(eyes).astype(np.int64))
        if "glasses_opaque" in wf.groups:
            # dark lenses hide the eyes: their lids hold still too (and the gaze, _gaze_fields)
            self._opaque_lenses = True
            rigid = np.union1d(rigid, wf.group("glasses_opaque").astype(np.int64))
        return rigid[self._skin[rigid]]

    def _fill(self, cons: dict[int, np.ndarray], fixed: np.ndarray, free: np.ndarray) -> np.ndarray:
        """:meth:`_HarmonicFills._fill` with a glasses frame's nodes held at 0 in every field."""
        rigid = self._rigid
        if len(rigid):
            drop = set(rigid.tolist())
            cons = {i: v for i, v in cons.items() if i not in drop}
            fixed = np.union1d(fixed, rigid)
        return super()._fill(cons, fixed, free)

    # ------------------------------------------------------------- head motion

    def _apply_head(self, p: np.ndarray, c: np.ndarray, turn_limit: float | None = None) -> np.ndarray:
        # the turn first (about the rest face's axes), then the roll and the shift of the turned face;
        # a zero turn leaves p untouched, so a track without one poses as before, bit for bit
        if np.any(c[:, _I["head_yaw"]]) or np.any(c[:, _I["head_pitch"]]):
            p = self._turn(p, c, self.turn_limit if turn_limit is None else turn_limit)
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
