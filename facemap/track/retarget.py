"""Retargeting: a driver's landmarks -> the rig's controls on another (or the same) face.

For each frame:

1. **Head.**  :mod:`facemap.track.headpose`: a similarity of the driver's
   stable points gives the head shift and roll, a rigid 3D fit of Face Mesh's
   stable vertices (with their depth) the turn and the nod, all through the
   inverse of the rig's own head response.  What the rig's turn does to the
   landmarks (the nose across the face) is taken off the expression's target.
2. **Expression.**  The frame's landmarks, brought back by the inverse
   similarity, minus the neutral's, are the driver's displacements in face
   units.  The rig's 68 iBUG nodes are posed at small steps of every
   expression control (jaw, lips, smile, expressions, brows, blinks) on the
   target, giving the Jacobian ``J`` (136 x K) in the target's face units; the
   controls solve ``min |W (J c - d)|^2 + |L c|^2`` within their bounds
   (:func:`scipy.optimize.lsq_linear`), with region weights ``W`` and a small
   ridge ``L`` (larger on the blended expressions, which overlap the base
   controls).  The rig is near-linear; one re-linearisation at the first
   solution takes up what is not (lip limits, the bilinear lid and lip gaps).
   The blinks come from the eyes' aspect ratios instead (Face Mesh hardly
   closes its lids), scaled by the ratio the tracker reports for the
   target's own closed eyes.  :func:`calibrate` measures, on renders of the
   target, how the tracker sees it, and the fit then models that.
3. **Gaze.**  The dark-blob offsets of the tracker, relative to the
   neutral's, over the rig's iris travel (``gaze_x``, ``gaze_y`` posed on the
   target), less a dead zone of 0.15; held while an eye is less than 85 %
   as open as at neutral (the lid moves the blob).
4. **Filter.**  A One Euro filter per control (:mod:`facemap.track.filters`).

Distances are in eye distances (outer eye corners), so a driver of any size
and distance drives a face of any size.

References
----------
S. Umeyama, "Least-squares estimation of transformation parameters between
two point patterns", IEEE PAMI 13(4), 1991.
P. B. Stark and R. L. Parker, "Bounded-Variable Least-Squares: an Algorithm
and Applications", Computational Statistics 10, 1995 (``lsq_linear``'s BVLS).
G. Casiez, N. Roussel and D. Vogel, "1 Euro Filter", CHI 2012.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear

from ..rig.control import CONTROL_NAMES, CONTROLS, N_CONTROLS
from ..rig import face_frame
from ..rig.detail import DETAIL_MAX, DETAIL_POINTS
from .eyes import LOOK_DOWN, gaze_scale, iris_shown, look_down_frames
from .filters import OneEuroConfig, one_euro
from .headpose import HEAD_CONTROLS, STABLE as _STABLE, head_response, rotation_3d, similarity, turn_angles
from .tracker import DriverError, DriverTrack

__all__ = ["FIT_CONTROLS", "HEAD_CONTROLS", "Calibration", "RetargetConfig", "Retargeter", "blink_from_ear", "calibrate",
           "face_calibration", "retarget", "retarget_detailed", "similarity"]

#: Controls solved from the landmarks' non-rigid motion.
#: The blends surprise, anger and disgust are left out: on landmarks they are sums of these
#: (brow_raise + jaw_open, brow_frown + lip_close, upper_lip_raise), so fitting them too only
#: makes the solution ambiguous.
FIT_CONTROLS: tuple[str, ...] = ("jaw_open", "lip_width", "lip_round", "upper_lip_raise", "lower_lip_drop",
                                 "lip_close", "smile", "blink_l", "blink_r", "brow_raise", "brow_frown", "sad")
_BLENDS = ("sad", "surprise", "anger", "disgust", "brow_frown")
#: The lip shapers, each moving a few lip points a little and overlapping the jaw on landmarks.
_SHAPERS = ("lip_width", "lip_round", "upper_lip_raise", "lower_lip_drop", "lip_close")
_I = {n: i for i, n in enumerate(CONTROL_NAMES)}
_LO = np.array([CONTROLS[n][1] for n in CONTROL_NAMES])
_HI = np.array([CONTROLS[n][2] for n in CONTROL_NAMES])


def _region_weights() -> np.ndarray:
    w = np.ones(68)
    w[0:17] = 0.5  # jaw line: follows the jaw, but Face Mesh places it loosely
    w[[0, 1, 15, 16]] = 0.2
    w[27:36] = 0.3  # nose: nearly rigid
    w[48:60] = 1.5  # outer lips
    w[60:68] = 2.0  # inner lips: the mouth's opening
    w[[37, 38, 40, 41, 43, 44, 46, 47]] = 3.0  # lids: a few pixels that say all about a blink
    return w


@dataclass(frozen=True)
class RetargetConfig:
    """How landmarks become controls.

    Attributes
    ----------
    neutral_frame : int
        Driver frame taken as its neutral face (>= 0).
    ridge : float
        Ridge weight on every fitted control (>= 0), face units per control.
    blend_ridge : float
        Ridge weight on sad and brow_frown, which overlap the base controls
        and each other (brow_frown against brow_raise) (>= 0).
    shaper_ridge : float
        Ridge weight on the lip shapers (width, round, upper raise, lower
        drop, close), whose landmark motion is small and overlaps the jaw's
        (>= 0): the jaw explains what it can.
    step : float
        Control step of the finite-difference Jacobian (0 < step <= 0.2).
    iterations : int
        Linearisations of the rig per frame (1-4).
    head : bool
        Retarget head shift and roll (else they stay 0).
    turn : bool
        Retarget the head's turn and nod too (``head_yaw``, ``head_pitch``;
        where the driver's mesh depth is known), with ``head``.
    gaze : bool
        Retarget gaze from the tracker's dark-blob offsets (else 0).
    gaze_gain : float
        Multiplier of the measured iris offset (> 0): the dark blob moves
        less than the iris, which the lids cut.
    filter : OneEuroConfig or None
        Smoothing; None passes the raw solutions.
    detail : bool
        Keep what the controls leave of the jaw line's, the nose's and the
        mouth's landmarks as the frame's shape detail
        (:mod:`facemap.rig.detail`), filtered like the controls; else the
        controls alone.
    """

    neutral_frame: int = 0
    ridge: float = 0.01
    blend_ridge: float = 0.2
    shaper_ridge: float = 0.3
    step: float = 0.1
    iterations: int = 2
    head: bool = True
    turn: bool = True
    gaze: bool = True
    gaze_gain: float = 1.0
    filter: OneEuroConfig | None = field(default_factory=OneEuroConfig)
    detail: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.neutral_frame, int) and self.neutral_frame >= 0):
            raise ValueError(f"neutral_frame must be an integer >= 0, got {self.neutral_frame!r}")
        if not (self.ridge >= 0 and self.blend_ridge >= 0 and self.shaper_ridge >= 0):
            raise ValueError("ridge, blend_ridge and shaper_ridge must be >= 0")
        if not 0 < self.step <= 0.2:
            raise ValueError(f"step must be in (0, 0.2], got {self.step}")
        if not (isinstance(self.iterations, int) and 1 <= self.iterations <= 4):
            raise ValueError(f"iterations must be 1-4, got {self.iterations!r}")
        if not self.gaze_gain > 0:
            raise ValueError(f"gaze_gain must be > 0, got {self.gaze_gain}")


#: The tracker's eye aspect ratio of a closed eye over an open one, without calibration
#: (Face Mesh never closes its lids: measured 0.61-0.62 on rendered franck_02159 blinks).
CLOSED_EAR_RATIO = 0.62
_BLINK_DEADZONE = 0.2
_GAZE_DEADZONE = 0.15  # gaze control units
_TURN_DEADZONE = 1.0  # degrees of the measured turn and nod
#: The shape detail's channel unit for the One Euro filter, face units (about a jaw line's travel in a nod)
DETAIL_SCALE = 0.2


@dataclass(frozen=True, eq=False)
class Calibration:
    """How the tracker sees one target face (:func:`calibrate`).

    Attributes
    ----------
    bias : ndarray of shape (136, K)
        Tracked minus rig landmarks, face units per unit of each of
        ``FIT_CONTROLS`` (K of them), rows (x0, y0, x1, y1, ...).
    closed_ear : ndarray of shape (2,)
        Eye aspect ratio of the closed eyes over the open ones, as tracked
        (image-left, image-right eye), in (0, 1).
    ear_slope : ndarray of shape (K, 2), optional
        Change of each eye's tracked aspect ratio (over the rest's) per unit
        of each fitted control other than the blinks (a smile squints):
        what a frame's other controls explain is not taken for a blink.
    gaze_scale : ndarray of shape (2,), optional
        The iris offset the tracker reports of the target's renders at
        ``gaze_x = 0.8`` and ``gaze_y = 0.8``, over what the rig moves its
        irises (the iris model sees a rendered iris move less than it does),
        in [0.1, 2]; the measured gaze is divided by it.
    """

    bias: np.ndarray
    closed_ear: np.ndarray
    ear_slope: np.ndarray | None = None
    gaze_scale: np.ndarray | None = None

    def __post_init__(self) -> None:
        k = len(FIT_CONTROLS)
        if np.shape(self.bias) != (136, k):
            raise ValueError(f"bias must have shape (136, {k}), got {np.shape(self.bias)}")
        ce = np.asarray(self.closed_ear, dtype=np.float64)
        if ce.shape != (2,) or not np.all((ce > 0) & (ce < 0.95)):
            raise ValueError(f"closed_ear must be 2 ratios in (0, 0.95), got {self.closed_ear}")
        if self.gaze_scale is not None:
            gs = np.asarray(self.gaze_scale, dtype=np.float64)
            if gs.shape != (2,) or not np.all((gs >= 0.1) & (gs <= 2.0)):
                raise ValueError(f"gaze_scale must be 2 ratios in [0.1, 2], got {self.gaze_scale}")


def blink_from_ear(ear: np.ndarray, neutral_ear: np.ndarray, closed_ratio: np.ndarray) -> np.ndarray:
    """Blink controls from eye aspect ratios.

    ``b = (1 - ear / neutral_ear) / (1 - closed_ratio)`` (0 at the neutral's
    openness, 1 at the tracked openness of a closed eye), less a dead zone
    of 0.2 (rescaled so 1 stays 1), clipped to [0, 1], and squared: a
    laugh's squint narrows the eye from below, which the rig's lids cannot
    show (a blink lowers the upper lid), so a partial narrowing shows as a
    little lid lowering (half way: a quarter) and only a closing eye as a blink.

    Parameters
    ----------
    ear, neutral_ear, closed_ratio : ndarray of shape (2,)
        Eye aspect ratios of this frame and of the neutral, and the closed
        eye's ratio over the open one (image-left, image-right).

    Returns
    -------
    ndarray of shape (2,)
        ``blink_l``, ``blink_r``.

    References
    ----------
    Soukupova & Cech 2016, "Real-Time Eye Blink Detection using Facial Landmarks".
    """
    e = np.asarray(ear, float) / np.maximum(np.asarray(neutral_ear, float), 1e-6)
    b = (1.0 - e) / (1.0 - np.asarray(closed_ratio, float))
    return np.clip((b - _BLINK_DEADZONE) / (1.0 - _BLINK_DEADZONE), 0.0, 1.0) ** 2


class Retargeter:
    """Controls for one target rig from one driver's neutral landmarks.

    Parameters
    ----------
    rig : facemap.rig.Rig
        The target face's rig.
    neutral : ndarray of shape (68, 2)
        The driver's neutral landmarks, pixels.
    config : RetargetConfig, optional
    neutral_gaze : ndarray of shape (2, 2), optional
        The tracker's gaze offsets at the neutral frame (eye widths).
    calibration : Calibration, optional
        How the tracker sees the target (:func:`calibrate`): the fit then
        models what the tracker would report, ``rig(c) + bias @ c``, and the
        blinks use the target's closed-eye ratio.
    neutral_mesh : ndarray of shape (K, 3), optional
        The neutral's ``STABLE_MESH`` vertices with depth (``TrackedFrame.mesh3d``):
        with a frame's, the head's turn and nod are measured.
    """

    def __init__(self, rig, neutral: np.ndarray, config: RetargetConfig | None = None,
                 neutral_gaze: np.ndarray | None = None, calibration: Calibration | None = None,
                 neutral_mesh: np.ndarray | None = None) -> None:
        self.rig = rig
        self.neutral_mesh = None if neutral_mesh is None else np.asarray(neutral_mesh, np.float64)
        self.calibration = calibration
        self.config = config or RetargetConfig()
        self.neutral = np.asarray(neutral, dtype=np.float64)
        if self.neutral.shape != (68, 2) or not np.all(np.isfinite(self.neutral)):
            raise ValueError(f"neutral must be finite landmarks of shape (68, 2), got {self.neutral.shape}")
        self.neutral_gaze = np.zeros((2, 2)) if neutral_gaze is None else np.asarray(neutral_gaze, float)
        d = self.neutral[45] - self.neutral[36]
        self._scale = float(np.hypot(*d))
        if self._scale < 4.0:
            raise ValueError("the driver's neutral face is too small (eye corners under 4 px apart)")
        self._u = d / self._scale
        self._v = np.array([-self._u[1], self._u[0]])
        self._origin = 0.5 * (self.neutral[36] + self.neutral[45])
        self._ibug = np.asarray(rig.wireframe.ibug68)
        self._frame = face_frame(rig.wireframe)
        self._fit = np.array([_I[n] for n in FIT_CONTROLS])
        w = np.repeat(np.sqrt(_region_weights()), 2)
        self._w = w
        cf = self.config
        ridge = np.array([cf.blend_ridge if n in _BLENDS else cf.shaper_ridge if n in _SHAPERS else cf.ridge
                          for n in FIT_CONTROLS])
        self._ridge = np.diag(ridge)
        self._rest = self._face(rig.pose_many(np.zeros((1, N_CONTROLS), np.float32))[0])
        self._rest_jacobian: tuple[np.ndarray, np.ndarray] | None = None
        self._head_m = head_response(rig, self._ibug, self._frame)
        self._gaze_travel = self._gaze_response()
        # the driver's eye width over its eye distance, per eye, for the gaze's units
        self._eye_w = np.array([np.hypot(*(self.neutral[39] - self.neutral[36])),
                                np.hypot(*(self.neutral[45] - self.neutral[42]))]) / self._scale

    # --- the target's responses -------------------------------------------------
    def _face(self, nodes: np.ndarray) -> np.ndarray:
        """Rig nodes (N, 2) -> iBUG nodes in the target's rest face units, (68, 2)."""
        return self._frame.to_face(nodes[self._ibug])

    def _jacobian(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pose of c in face units (68, 2), J (136, K)) at the control vector c (C,)."""
        h = self.config.step
        k = len(self._fit)
        batch = np.repeat(c[None].astype(np.float32), k + 1, axis=0)
        sign = np.where(c[self._fit] + h <= _HI[self._fit], 1.0, -1.0)
        batch[np.arange(1, k + 1), self._fit] += (sign * h).astype(np.float32)
        poses = self.rig.pose_many(batch)
        f = self._frame.to_face(poses[:, self._ibug])  # (k + 1, 68, 2), all poses at once
        J = ((f[1:] - f[0]).reshape(k, -1) / (sign * h)[:, None]).T
        return f[0], J

    def _turn_offset(self, c: np.ndarray) -> np.ndarray:
        """(68, 2): what the rig's turn alone (c's yaw and pitch) does to its landmarks, as the driver's are seen.

        The driver's landmarks are brought back by their own similarity, which
        leaves a turn's parallax (the nose across the eyes, the far cheek
        narrowed); the rig's turn, brought back the same way, is that part,
        so the expression controls do not take it for a mouth's shape.
        """
        turn = np.zeros((1, N_CONTROLS), np.float32)
        turn[0, [_I["head_yaw"], _I["head_pitch"]]] = c[[_I["head_yaw"], _I["head_pitch"]]]
        f = self._face(self.rig.pose_many(turn)[0])
        s, R, t = similarity(self._rest[_STABLE], f[_STABLE])
        return (f - t) @ R / s - self._rest

    def _gaze_response(self) -> np.ndarray:
        """(2,): the irises' travel in face units at gaze_x = 1 (along u) and gaze_y = 1 (along v)."""
        from ..rig import eyeball_parts

        hubs = [c for c, _, _ in eyeball_parts(self.rig.wireframe).values()]
        batch = np.zeros((3, N_CONTROLS), np.float32)
        batch[1, _I["gaze_x"]] = 1.0
        batch[2, _I["gaze_y"]] = 1.0
        p = [self._frame.to_face(q[hubs]).mean(0) for q in self.rig.pose_many(batch)]
        tx, ty = (p[1] - p[0])[0], (p[2] - p[0])[1]
        return np.array([tx if abs(tx) > 1e-4 else 0.1, ty if abs(ty) > 1e-4 else 0.05])

    # --- per frame --------------------------------------------------------------
    def solve(self, ibug68: np.ndarray, gaze: np.ndarray | None = None, ear: np.ndarray | None = None,
              neutral_ear: np.ndarray | None = None, iris: np.ndarray | None = None,
              neutral_iris: np.ndarray | None = None, mesh: np.ndarray | None = None) -> np.ndarray:
        """The unfiltered control vector (C,) of one driver frame (:meth:`solve_with_target`'s first part)."""
        return self.solve_with_target(ibug68, gaze, ear, neutral_ear, iris, neutral_iris, mesh)[0]

    def detail(self, target: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """The shape detail (K, 2) float32 a frame's ``target`` leaves beside the ``controls`` (C,) shown with it.

        What the tracker would see of the target face at the controls'
        expression (their fitted controls, the head at rest) is taken from
        ``target`` at ``facemap.rig.detail.DETAIL_POINTS`` (face units),
        clipped to ``DETAIL_MAX``: posed with the controls
        (``Rig.pose_many(..., detail=)``), the target's landmarks land where
        the driver's were.  Zeros unless ``config.detail``.
        """
        out = np.zeros((len(DETAIL_POINTS), 2), np.float32)
        if not self.config.detail:
            return out
        fit = self._fit
        cur = np.zeros(N_CONTROLS, np.float32)
        cur[fit] = np.asarray(controls, np.float32)[fit]
        pose = self._face(self.rig.pose_many(cur[None])[0]).reshape(-1)
        if self.calibration is not None:
            pose = pose + self.calibration.bias @ cur[fit]
        left = (np.asarray(target, np.float64).reshape(-1) - pose).reshape(68, 2)[list(DETAIL_POINTS)]
        return np.clip(left, -DETAIL_MAX, DETAIL_MAX).astype(np.float32)

    def solve_with_target(self, ibug68: np.ndarray, gaze: np.ndarray | None = None, ear: np.ndarray | None = None,
                          neutral_ear: np.ndarray | None = None, iris: np.ndarray | None = None,
                          neutral_iris: np.ndarray | None = None,
                          mesh: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The unfiltered control vector of one driver frame, and the landmarks it was fitted to.

        Parameters
        ----------
        ibug68 : ndarray of shape (68, 2)
            The frame's landmarks, pixels.
        gaze : ndarray of shape (2, 2), optional
            The tracker's gaze offsets (eye widths).
        ear, neutral_ear : ndarray of shape (2,), optional
            Eye aspect ratios of this frame and the neutral: with them the
            blinks come from the ratio (:func:`blink_from_ear`) rather than
            the landmark fit, and gaze is not measured through a lid more
            than 85 % open (unless ``iris`` says the iris shows).
        iris, neutral_iris : ndarray of shape (2,), optional
            The dark area showing in each eye of this frame and the neutral
            (``TrackedFrame.iris``): where the iris shows (``IRIS_SHOWN``)
            the eyes' narrowing is a look-down's (the upper lid follows the
            iris), not a blink, and the gaze is measured through it.
        mesh : ndarray of shape (K, 3), optional
            The frame's ``STABLE_MESH`` vertices with depth: with the
            neutral's, the turn and the nod (``head_yaw``, ``head_pitch``).

        Returns
        -------
        controls : ndarray of shape (C,), float32
            In ``CONTROL_NAMES`` order, within the controls' ranges.
        target : ndarray of shape (68, 2), float64
            Where the target face's iBUG landmarks should be as the tracker
            would see them, the target's rest face units, the head's motion
            and turn taken off: what the expression controls were fitted to
            (:meth:`detail` gives what they leave of it).
        """
        cfg = self.config
        p = np.asarray(ibug68, dtype=np.float64)
        s, R, t = similarity(self.neutral[_STABLE], p[_STABLE])
        c = np.zeros(N_CONTROLS)
        if cfg.head:
            o = s * R @ self._origin + t - self._origin
            shift = np.array([o @ self._u, o @ self._v]) / self._scale
            meas = np.array([shift[0], shift[1], np.degrees(np.arctan2(R[1, 0], R[0, 0])), 0.0, 0.0])
            use = np.arange(3)
            if cfg.turn and mesh is not None and self.neutral_mesh is not None:
                # Face Mesh's depth jitters by a degree or so on a still head: shrink that away
                ang = np.array(turn_angles(rotation_3d(self.neutral_mesh, mesh)))
                meas[3:] = np.sign(ang) * np.clip(np.abs(ang) - _TURN_DEADZONE, 0.0, None)
                use = np.arange(5)
            hi = np.array([_I[n] for n in HEAD_CONTROLS])[use]
            c[hi] = lsq_linear(self._head_m[np.ix_(use, use)], meas[use], bounds=(_LO[hi], _HI[hi])).x
        back = (p - t) @ R / s  # R^T (p - t) / s, row-wise
        q = back - self._origin
        d = np.stack([q @ self._u, q @ self._v], axis=1) / self._scale  # the frame, neutral's face units
        q0 = self.neutral - self._origin
        d0 = np.stack([q0 @ self._u, q0 @ self._v], axis=1) / self._scale
        target = self._rest + (d - d0)  # where the target's nodes should be, target face units
        if c[_I["head_yaw"]] or c[_I["head_pitch"]]:
            target -= self._turn_offset(c)
        fit = self._fit
        cur = np.zeros(N_CONTROLS)
        for it in range(cfg.iterations):
            if it == 0 and self._rest_jacobian is None:  # every frame starts at rest: the same Jacobian
                self._rest_jacobian = self._jacobian(cur.astype(np.float32))
            pose, J = self._rest_jacobian if it == 0 else self._jacobian(cur.astype(np.float32))
            pose = pose.reshape(-1)
            if self.calibration is not None:  # what the tracker would see of the target at cur
                pose = pose + self.calibration.bias @ cur[fit]
                J = J + self.calibration.bias
            r = target.reshape(-1) - pose
            A = np.vstack([J * self._w[:, None], self._ridge])
            b = np.concatenate([r * self._w, -self._ridge @ cur[fit]])
            sol = lsq_linear(A, b, bounds=(_LO[fit] - cur[fit], _HI[fit] - cur[fit]), method="bvls")
            cur[fit] = np.clip(cur[fit] + sol.x, _LO[fit], _HI[fit])
        c[fit] = cur[fit]
        if ear is not None and neutral_ear is not None:
            # the lids from the eyes' aspect ratio: the landmark fit sees a blink only as far as
            # Face Mesh closes its lids, which is not far
            cal = self.calibration
            ratio = cal.closed_ear if cal is not None else np.full(2, CLOSED_EAR_RATIO)
            base = np.asarray(neutral_ear, dtype=np.float64)
            if cal is not None and cal.ear_slope is not None:
                # the openness the other controls leave (a smile's squint), blinks excluded
                others = cur[fit].copy()
                others[[FIT_CONTROLS.index("blink_l"), FIT_CONTROLS.index("blink_r")]] = 0.0
                base = base * np.clip(1.0 + others @ cal.ear_slope, 0.5, 1.5)
            c[_I["blink_l"]], c[_I["blink_r"]] = blink_from_ear(ear, base, ratio)
        shown = iris_shown(iris, neutral_iris)  # 0: the iris covered, 1: it shows; None: not measured
        if shown is not None:
            # a narrowing through which the iris still shows is the lid following a look-down
            c[[_I["blink_l"], _I["blink_r"]]] *= 1.0 - shown
        if cfg.gaze and gaze is not None:
            open_ = True
            if shown is not None:
                open_ = shown >= 0.5
            elif ear is not None and neutral_ear is not None:
                open_ = bool(np.all(np.asarray(ear) > 0.85 * np.asarray(neutral_ear)))
            if open_:
                off = (np.asarray(gaze) - self.neutral_gaze) * self._eye_w[:, None]  # face units
                g = cfg.gaze_gain * off.mean(0) / self._gaze_travel
                # the blob's jitter is a sizeable part of the small travel: shrink it away
                g = np.sign(g) * np.clip(np.abs(g) - _GAZE_DEADZONE, 0.0, None)
                if self.calibration is not None and self.calibration.gaze_scale is not None:
                    # what is left, scaled back to the rig's travel (after the dead zone: the
                    # jitter is the tracker's, and so is the dead zone)
                    g = g / self.calibration.gaze_scale
                c[_I["gaze_x"]], c[_I["gaze_y"]] = g[0], g[1]
            else:
                c[_I["gaze_x"]] = c[_I["gaze_y"]] = np.nan  # held from the last open frame
        return c, target


#: Calibration poses: (control, value) pairs posed together, each row one render.
_CAL_POSES: tuple[tuple[tuple[str, float], ...], ...] = tuple(
    ((n, a),) for a in (0.4, 0.8) for n in FIT_CONTROLS
) + ((("jaw_open", 0.6), ("smile", 0.6)), (("jaw_open", 0.6), ("lip_round", 0.6)),
     (("jaw_open", 0.5), ("lip_close", 1.0)), (("jaw_open", 0.6), ("lip_width", 0.6)),
     (("blink_l", 1.0), ("blink_r", 1.0)), (("smile", 0.6), ("lip_close", 0.8)))


def calibrate(rig, render, *, config: RetargetConfig | None = None) -> np.ndarray:
    """The tracker's bias on a target face, measured on the face's own renders.

    Face Mesh regresses towards an average face: on a rendered face whose
    mouth opens by 54 px it reports about 50, a chin drop of 39 px as 35, and
    a closed eye (aspect ratio 0) as 0.2.  A fit of the rig's own nodes to
    such landmarks finds the jaw too shut and the lids too open, and trades
    the missing part for other controls.  The bias is measured here: the
    target is rendered at rest, at each fitted control alone (values 0.4 and
    0.8) and at a few pairs; every render is tracked, and ``B`` is the linear
    least-squares fit of (tracked landmarks - rig nodes) displacements
    against the controls.  :class:`Retargeter` then fits ``rig(c) + B c``,
    what the tracker would report of the target at ``c``, to the driver's
    tracked landmarks: both sides are seen through the same tracker.

    Parameters
    ----------
    rig : facemap.rig.Rig
        The target face's rig.
    render : callable
        ``render(nodes (N, 2)) -> (H, W, 3) uint8 BGR``: the target posed at
        ``nodes``, e.g. through ``render.offscreen.OffscreenRenderer``.
    config : RetargetConfig, optional
        Unused except for validation (kept so the call matches ``retarget``).

    Returns
    -------
    Calibration
        ``B`` (face units per control unit) and the tracked closed-eye ratio.

    Raises
    ------
    DriverError
        The tracker does not see the target's rendered face at rest.
    """
    from .tracker import Tracker

    fit = [_I[n] for n in FIT_CONTROLS]
    truth = np.zeros((len(_CAL_POSES) + 1, N_CONTROLS), np.float32)
    for i, pose in enumerate(_CAL_POSES):
        for n, v in pose:
            truth[i + 1, _I[n]] = v
    nodes = rig.pose_many(truth)
    frame = face_frame(rig.wireframe)
    ibug = np.asarray(rig.wireframe.ibug68)
    tracker = Tracker()
    rows = []
    for i, p in enumerate(nodes):
        tracker.reset()
        t = tracker.step(render(p))
        if t is None:
            if i == 0:
                raise DriverError("the tracker does not see the target face's own render; cannot calibrate")
            continue
        rows.append((i, frame.to_face(t.ibug68).reshape(-1) - frame.to_face(p[ibug]).reshape(-1), t.ear))
    _, e0, ear0 = rows[0]
    X = np.stack([truth[i, fit] for i, _, _ in rows[1:]])  # (S, K)
    E = np.stack([e - e0 for _, e, _ in rows[1:]])  # (S, 136): the tracker's error, rest's removed
    shut = [ear for i, _, ear in rows if truth[i, _I["blink_l"]] == 1.0 and truth[i, _I["blink_r"]] == 1.0]
    closed = np.clip(shut[0] / np.maximum(ear0, 1e-6), 0.05, 0.9) if shut else np.full(2, CLOSED_EAR_RATIO)
    lam = 1e-3
    k = len(fit)
    A = np.vstack([X, np.sqrt(lam) * np.eye(k)])
    Y = np.vstack([E, np.zeros((k, E.shape[1]))])
    # the eyes' openness against the controls (blinks' columns left out: they define closed_ear)
    R = np.stack([ear / np.maximum(ear0, 1e-6) - 1.0 for _, _, ear in rows[1:]])  # (S, 2)
    Xo = X.copy()
    Xo[:, [FIT_CONTROLS.index("blink_l"), FIT_CONTROLS.index("blink_r")]] = 0.0
    keep = (X[:, FIT_CONTROLS.index("blink_l")] == 0) & (X[:, FIT_CONTROLS.index("blink_r")] == 0)
    slope = np.linalg.lstsq(np.vstack([Xo[keep], np.sqrt(lam) * np.eye(k)]),
                            np.vstack([R[keep], np.zeros((k, 2))]), rcond=None)[0]
    scale = gaze_scale(rig, render, tracker, nodes[rows[0][0]], Retargeter)
    return Calibration(bias=np.linalg.lstsq(A, Y, rcond=None)[0].T, closed_ear=closed, ear_slope=slope,
                       gaze_scale=scale)


def retarget(rig, driver: DriverTrack, config: RetargetConfig | None = None,
             calibration: np.ndarray | None = None) -> np.ndarray:
    """The control track of a whole driver performance on a target rig.

    Parameters
    ----------
    rig : facemap.rig.Rig
    driver : DriverTrack
    config : RetargetConfig, optional
    calibration : Calibration, optional
        How the tracker sees the target (:func:`calibrate`); without it the tracker's
        bias (mouth and lids seen less open than they are) stays in.

    Returns
    -------
    ndarray of shape (F, C), float32
        One control vector per driver frame, ``CONTROL_NAMES`` order, filtered
        and within the controls' ranges (:func:`retarget_detailed` gives the
        shape detail too).

    Raises
    ------
    DriverError
        ``config.neutral_frame`` is past the driver's end or shows no face.
    """
    return retarget_detailed(rig, driver, config, calibration)[0]


def retarget_detailed(rig, driver: DriverTrack, config: RetargetConfig | None = None,
                      calibration: Calibration | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`retarget`, and each frame's shape detail.

    Returns
    -------
    controls : ndarray of shape (F, C), float32
        As :func:`retarget`.
    detail : ndarray of shape (F, K, 2), float32
        Each frame's :meth:`Retargeter.detail` beside its filtered controls
        (what they leave of the frame's landmarks), filtered like them; zeros
        unless ``config.detail``.
    """
    cfg = config or RetargetConfig()
    n = len(driver)
    k = cfg.neutral_frame
    if k >= n:
        raise DriverError(f"--neutral-frame {k} is past the driver's last frame ({n - 1})")
    if not driver.found[k]:
        raise DriverError(f"the driver's neutral frame {k} shows no face; choose another --neutral-frame")
    mesh = driver.mesh3d if driver.mesh3d is not None else [None] * n
    rt = Retargeter(rig, driver.ibug68[k], cfg, neutral_gaze=driver.gaze[k], calibration=calibration,
                    neutral_mesh=mesh[k])
    iris = driver.iris if driver.iris is not None else [None] * n
    solved = [rt.solve_with_target(driver.ibug68[i], driver.gaze[i], driver.ear[i], driver.ear[k], iris[i],
                                   iris[k], mesh[i]) for i in range(n)]
    raw = np.stack([c for c, _ in solved])
    # a narrowing longer than a blink is the lids following a look-down: half-lowered lids, low irises
    down = look_down_frames(raw[:, [_I["blink_l"], _I["blink_r"]]], driver.fps)
    raw[np.ix_(down, [_I["blink_l"], _I["blink_r"]])] = np.minimum(raw[np.ix_(down, [_I["blink_l"], _I["blink_r"]])],
                                                                   LOOK_DOWN["lid"])
    raw[down, _I["gaze_y"]] = LOOK_DOWN["gaze"]
    for j in (_I["gaze_x"], _I["gaze_y"]):  # hold gaze through closed eyes
        col = raw[:, j]
        last = 0.0
        for i in range(n):
            if np.isnan(col[i]):
                col[i] = last
            else:
                last = col[i]
    if cfg.filter is not None:
        raw = one_euro(raw, driver.fps, cfg.filter, scale=_HI - _LO)
    shown = np.clip(raw, _LO, _HI).astype(np.float32)
    # what the shown (filtered) controls leave of each frame, filtered in turn
    detail = np.stack([rt.detail(t, c) for (_, t), c in zip(solved, shown)])
    if cfg.detail and cfg.filter is not None:
        detail = one_euro(detail.reshape(n, -1), driver.fps, cfg.filter, scale=DETAIL_SCALE).reshape(detail.shape)
    return shown, np.clip(detail, -DETAIL_MAX, DETAIL_MAX).astype(np.float32)


def face_calibration(photo_bgr: np.ndarray, fit, rig, *, context=None) -> Calibration:
    """How the tracker sees this face: :func:`facemap.track.retarget.calibrate` on its own renders.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    fit : facemap.fitfile.Fit
    rig : facemap.rig.Rig
        The rig of ``fit.wireframe``.
    context : render.context.GLContext, optional
        Draw with this context instead of making one.
    """
    import cv2

    from render.offscreen import OffscreenRenderer

    with OffscreenRenderer(photo_bgr, fit.wireframe, context=context) as r:
        return calibrate(rig, lambda nodes: cv2.cvtColor(r.render(nodes), cv2.COLOR_RGBA2BGR))
