"""Patent steps 440-460: crop around brows, eyes and mouth, equalize, resize.

The box is the bounding box of the brows, eyes and mouth plus a margin.  The
patent's margin is 20 pixels; facemap scales it with the face so the crop
holds the same part of every face whatever the photo's resolution:
``margin = margin_px * iod / 100``, i.e. 20 px for a face whose eye centres
are 100 px apart (the patent's scale), 40 px at 200 px.  The features are
centres, so the box first extends each to its extent: eyes +-0.3 iod
sideways (the eye corners), brows 0.1 iod up, mouth 0.15 iod down.  The same
logic is used on the reference and the target.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

CROP_SIZE = 200


@dataclass(frozen=True)
class CropBox:
    """An axis-aligned box in image pixels, mapped onto a ``size`` x ``size`` crop.

    Attributes
    ----------
    x0, y0, x1, y1 : float
        Box corners in image pixels.
    size : int
        Side of the crop in pixels.
    """

    x0: float
    y0: float
    x1: float
    y1: float
    size: int = CROP_SIZE

    def __post_init__(self) -> None:
        if not (self.x1 > self.x0 and self.y1 > self.y0):
            raise ValueError(f"empty crop box {self}")
        if self.size < 16:
            raise ValueError(f"crop size must be at least 16, got {self.size}")

    @property
    def scale(self) -> tuple[float, float]:
        return self.size / (self.x1 - self.x0), self.size / (self.y1 - self.y0)

    def to_crop(self, points: np.ndarray) -> np.ndarray:
        """Image pixels (N, 2) -> crop pixels."""
        sx, sy = self.scale
        p = np.asarray(points, dtype=np.float64)
        return np.c_[(p[:, 0] - self.x0) * sx, (p[:, 1] - self.y0) * sy]

    def from_crop(self, points: np.ndarray) -> np.ndarray:
        """Crop pixels (N, 2) -> image pixels."""
        sx, sy = self.scale
        p = np.asarray(points, dtype=np.float64)
        return np.c_[p[:, 0] / sx + self.x0, p[:, 1] / sy + self.y0]

    def pixel_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Image ``x`` (size,) of the crop's pixel-centre columns and ``y`` (size,) of its rows."""
        # the same arithmetic as from_crop, one row and one column of it
        sx, sy = self.scale
        c = np.arange(self.size, dtype=np.float64) + 0.5
        return c / sx + self.x0, c / sy + self.y0

    def pixel_centres(self) -> np.ndarray:
        """Image positions (size, size, 2) of the crop's pixel centres."""
        xs, ys = self.pixel_axes()
        out = np.empty((self.size, self.size, 2))
        out[..., 0] = xs[None, :]
        out[..., 1] = ys[:, None]
        return out


def feature_box(features: np.ndarray, *, margin_px: float = 20.0, size: int = CROP_SIZE) -> CropBox:
    """The crop box around eye_l, eye_r, brow_l, brow_r, mouth centres (5, 2)."""
    f = np.asarray(features, dtype=np.float64)
    if f.shape != (5, 2):
        raise ValueError(f"features must be (5, 2), got {f.shape}")
    iod = float(np.linalg.norm(f[1] - f[0]))
    if iod <= 1:
        raise ValueError("eye centres coincide")
    ext = np.array([
        [-0.3, 0.0], [0.3, 0.0], [-0.25, -0.1], [0.25, -0.1], [0.0, 0.15],
    ]) * iod
    pts = np.vstack([f + ext, f - ext * [1, 0]])
    m = margin_px * iod / 100.0
    x0, y0 = pts.min(axis=0) - m
    x1, y1 = pts.max(axis=0) + m
    return CropBox(float(x0), float(y0), float(x1), float(y1), size)


def crop_equalized(gray: np.ndarray, box: CropBox) -> np.ndarray:
    """Crop ``gray`` to ``box``, resize to ``box.size`` square, histogram-equalize."""
    sx, sy = box.scale
    # facemap pixel coords -> remap coords differ by half a pixel on both sides
    M = np.array([[sx, 0, -box.x0 * sx - 0.5 + 0.5 * sx], [0, sy, -box.y0 * sy - 0.5 + 0.5 * sy]])
    inter = cv2.INTER_AREA if min(sx, sy) < 1 else cv2.INTER_LINEAR
    c = cv2.warpAffine(gray, M, (box.size, box.size), flags=inter, borderMode=cv2.BORDER_REPLICATE)
    return cv2.equalizeHist(c)


def remap_equalized(gray: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """Sample ``gray`` at image positions (S, S, 2) (facemap pixels) and equalize."""
    p = positions.astype(np.float32) - 0.5
    c = cv2.remap(gray, p[..., 0], p[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return cv2.equalizeHist(c)
