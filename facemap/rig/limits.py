"""Fold limits: each control's range scaled per face so that no skin triangle folds at any corner."""

from __future__ import annotations

import numpy as np

from .control import CONTROLS, N_CONTROLS
from ..errors import FacemapError
from .indices import _EXPRESSION_ROWS, _FOLD_FLOOR, _I, _LIP_CORNERS, _LIP_ROWS


# a turn limit below this leaves a face that turns by under 3 degrees at full yaw, and one cramped enough
# that its slivers (joconde's jaw line at an open, wide, smiling and sad mouth: 0.04) fold at corners
# the limit's own do not reach: such a face does not turn at all
_MIN_TURN = 0.1


class FaceNotAnimatable(FacemapError):
    """The fitted face cannot be posed without folding its mesh, whatever the control limits."""


class _FoldLimits:
    """Mixin of :class:`Rig`: the lip, jaw, head and expression limits and their checks."""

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

    def _area_ratios(self, c: np.ndarray, *, turn_limit: float | None = None) -> np.ndarray:
        """Smallest posed-to-rest area ratio of any skin triangle, per control vector (F,).

        ``turn_limit`` poses the turn at that limit instead of the rig's (a trial of :meth:`_turn_limit`).
        """
        p = self._pose(np.asarray(c, dtype=np.float32), turn_limit)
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

    def _turn_limit(self, threshold: float) -> float:
        """The turn's fold limit, as :meth:`_ratio_limit` finds one, on the corners that come close.

        The corners are the turn's and the nod's (with 0) at every corner of the head's shift and
        roll (already limited), and at every corner of the mouth's speech controls and the smile.
        The turn is one smooth map of the image plane (:meth:`_HeadTurn._posed_depth`), so it
        folds no triangle a pose has made thin; what it does is stretch and squeeze by its own
        slope, most at the surround (where it fades out, as the shift does) and on the nose's
        sides over the upper lip.  Those with the turn at 0 give what a zero limit leaves; the
        bisection poses only the corners within 1.5x of the bound at full amplitude, then checks all.
        Each trial limit is passed to the posing, never stored on the rig: ``Rig.turn_limit``
        finds it on first use, from whichever thread, and other threads pose meanwhile.
        A face whose corners fold even with the turn at 0, or below the fold floor at the limit
        found, does not turn (0).
        """
        c = self._turn_corners()
        turned = (c[:, _I["head_yaw"]] != 0) | (c[:, _I["head_pitch"]] != 0)
        r = self._area_ratios(c, turn_limit=1.0)
        if r.min() >= threshold:
            return 1.0
        r0 = float(r[~turned].min())  # what the turn at 0 leaves: those rows do not depend on it
        if not r0 > _FOLD_FLOOR:
            return 0.0  # a fold this knob cannot undo
        bound = min(threshold, 0.5 * r0)
        close = c[turned & (r < 1.5 * bound)]

        def ok(lim: float) -> bool:
            return bool(self._area_ratios(close, turn_limit=lim).min() >= bound)

        def worst(lim: float) -> float:  # every corner, at this limit
            return float(self._area_ratios(c, turn_limit=lim).min())

        lim = self._safe_limit(ok, steps=7)
        w = worst(lim)  # the rest of the corners, once
        while lim > 1e-3 and not w >= bound:
            lim *= 0.8
            w = worst(lim)
        if not w >= bound or lim < _MIN_TURN or not w > _FOLD_FLOOR:
            return 0.0
        return lim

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

    def _turn_corners(self) -> np.ndarray:
        """The corners :meth:`_turn_limit` holds fold-free, (K, C): the head's, and the turn's with the mouth's."""
        mouth = _corner_controls(["head_yaw", "head_pitch"], ["jaw_open", "smile"] + _LIP_CORNERS, with_zero=True)
        return np.vstack([_head_corners(), mouth])

    def _check_limits(self) -> None:
        """The limits found must leave every region's corners unfolded; a face where no limit can is an error."""
        eyes, mouth = self._region_corners()
        # (the turn's corners are held by its own limit, found on first use: Rig.turn_limit)
        worst = min(float(self._area_ratios(cc).min()) for cc in (eyes, mouth))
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


def _head_corners() -> np.ndarray:
    """Every corner (and the middle) of the head's shift, roll, turn and nod, with the jaw shut and open."""
    return _corner_controls(["head_dx", "head_dy", "head_roll", "head_yaw", "head_pitch"], ["jaw_open"],
                            with_zero=True)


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
