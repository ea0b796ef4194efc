"""The patent's global affine: shift and scale in x and y, fitted by least squares."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AxisAffine:
    """``x' = sx * x + tx``, ``y' = sy * y + ty`` (no rotation or shear).

    Attributes
    ----------
    sx, sy : float
        Scales in x and y.
    tx, ty : float
        Shifts in pixels.
    """

    sx: float
    sy: float
    tx: float
    ty: float

    def __post_init__(self) -> None:
        vals = (self.sx, self.sy, self.tx, self.ty)
        if not all(np.isfinite(v) for v in vals):
            raise ValueError(f"affine parameters must be finite, got {vals}")
        if self.sx <= 0 or self.sy <= 0:
            raise ValueError(f"scales must be positive, got sx={self.sx}, sy={self.sy}")

    @classmethod
    def from_estimate(cls, src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> "AxisAffine":
        """Least-squares fit mapping ``src`` (K, 2) onto ``dst`` (K, 2).

        x and y decouple, so each is a weighted 1-D linear regression.
        ``ValueError`` if fewer than 2 points or the points do not spread in
        x or in y.

        References
        ----------
        US patent 6,016,148 (Kang & Waters), claims 3-4.
        """
        src = np.asarray(src, dtype=np.float64)
        dst = np.asarray(dst, dtype=np.float64)
        if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2:
            raise ValueError(f"src and dst must both be (K, 2), got {src.shape} and {dst.shape}")
        if len(src) < 2:
            raise ValueError("at least 2 point pairs are needed")
        w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
        if w.shape != (len(src),) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError("weights must be K non-negative values, not all zero")
        params = []
        for ax in (0, 1):
            a, b = src[:, ax], dst[:, ax]
            ma, mb = np.average(a, weights=w), np.average(b, weights=w)
            var = np.average((a - ma) ** 2, weights=w)
            if var < 1e-9:
                raise ValueError(f"the points do not spread in {'xy'[ax]}; scale is undetermined")
            s = np.average((a - ma) * (b - mb), weights=w) / var
            params.append((s, mb - s * ma))
        (sx, tx), (sy, ty) = params
        return cls(float(sx), float(sy), float(tx), float(ty))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        return np.c_[self.sx * p[:, 0] + self.tx, self.sy * p[:, 1] + self.ty]

    def inverse(self) -> "AxisAffine":
        return AxisAffine(1 / self.sx, 1 / self.sy, -self.tx / self.sx, -self.ty / self.sy)

    def matrix(self) -> np.ndarray:
        """The 2 x 3 matrix of this map (for cv2.warpAffine)."""
        return np.array([[self.sx, 0, self.tx], [0, self.sy, self.ty]], dtype=np.float64)
