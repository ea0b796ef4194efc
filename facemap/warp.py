"""Warps between meshes and smooth maps, computed on the CPU with OpenCV.

A backward map ``(map_x, map_y)`` of shape (H, W) gives, for each output pixel
centre, the source position to sample (``cv2.remap`` convention: pixel (r, c)
is at x = c, y = r, i.e. integer coordinates are pixel centres).  Callers
holding facemap's pixel coordinates (centres at +0.5) subtract 0.5 before
sampling with remap.
"""

from __future__ import annotations

import cv2
import numpy as np


def triangle_index_map(nodes: np.ndarray, triangles: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32 map of the triangle covering each pixel centre, -1 outside."""
    h, w = shape
    ids = np.full((h, w), -1, dtype=np.int32)
    # fillPoly on an int32 image writes the index exactly; shift for subpixel accuracy
    shift = 4
    p = np.round((np.asarray(nodes, dtype=np.float64) - 0.5) * (1 << shift)).astype(np.int32)
    for k, t in enumerate(np.asarray(triangles)):
        cv2.fillPoly(ids, [p[t].reshape(-1, 1, 2)], int(k), lineType=cv2.LINE_8, shift=shift)
    return ids


def piecewise_affine_map(src_nodes: np.ndarray, dst_nodes: np.ndarray, triangles: np.ndarray,
                         shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Backward map from a mesh at ``dst_nodes`` to the same mesh at ``src_nodes``.

    Parameters
    ----------
    src_nodes, dst_nodes : ndarray of shape (N, 2)
        Node positions (facemap pixels) in the source image and the output.
    triangles : ndarray of shape (M, 3)
    shape : (H, W) of the output.

    Returns
    -------
    map_x, map_y : ndarray of shape (H, W), float32
        Source positions in ``cv2.remap`` convention.
    inside : ndarray of shape (H, W), bool
        Pixels covered by a triangle.
    """
    h, w = shape
    tri = np.asarray(triangles)
    ids = triangle_index_map(dst_nodes, tri, shape)
    yy, xx = np.mgrid[0:h, 0:w]
    inside = ids >= 0
    k = ids[inside]
    px = xx[inside] + 0.5
    py = yy[inside] + 0.5
    d = np.asarray(dst_nodes, dtype=np.float64)[tri]  # (M, 3, 2)
    s = np.asarray(src_nodes, dtype=np.float64)[tri]
    a, b, c = d[k, 0], d[k, 1], d[k, 2]
    v0, v1 = b - a, c - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    det = np.where(np.abs(det) < 1e-12, 1e-12, det)
    rx, ry = px - a[:, 0], py - a[:, 1]
    l1 = (rx * v1[:, 1] - ry * v1[:, 0]) / det
    l2 = (v0[:, 0] * ry - v0[:, 1] * rx) / det
    l0 = 1 - l1 - l2
    sp = l0[:, None] * s[k, 0] + l1[:, None] * s[k, 1] + l2[:, None] * s[k, 2]
    map_x = np.full((h, w), -1, dtype=np.float32)
    map_y = np.full((h, w), -1, dtype=np.float32)
    map_x[inside] = sp[:, 0] - 0.5
    map_y[inside] = sp[:, 1] - 0.5
    return map_x, map_y, inside


def warp_mesh(image: np.ndarray, src_nodes: np.ndarray, dst_nodes: np.ndarray, triangles: np.ndarray,
              shape: tuple[int, int], *, border_value=0) -> np.ndarray:
    """Warp ``image`` so the mesh at ``src_nodes`` lands on ``dst_nodes`` (piecewise affine)."""
    mx, my, inside = piecewise_affine_map(src_nodes, dst_nodes, triangles, shape)
    out = cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    out[~inside] = border_value
    return out


class ThinPlateSpline:
    """Thin-plate spline through point pairs: a smooth map of the plane.

    The map is ``p + sum_k w_k phi(|p - src_k|) + a0 + A p`` with
    ``phi(r) = r**2 log r``: the kernel weights and the affine part solve one
    (K + 3) x (K + 3) linear system (71 x 71 for the 68 iBUG landmarks), the
    same system as ``scipy.interpolate.RBFInterpolator(kernel="thin_plate_spline")``,
    solved here with numpy because importing ``scipy.interpolate`` costs more
    (about 0.6-0.9 s) than everything else a command does before it draws.
    ``smoothing`` > 0 relaxes exact interpolation where landmarks are noisy.

    References
    ----------
    F. L. Bookstein, "Principal warps: thin-plate splines and the
    decomposition of deformations", IEEE PAMI 11(6), 1989.
    """

    def __init__(self, centres: np.ndarray, weights: np.ndarray, affine: np.ndarray,
                 shift: np.ndarray, scale: float) -> None:
        self._centres = centres    # (K, 2) source points
        self._weights = weights    # (K, 2) kernel weights
        self._affine = affine      # (3, 2) on [1, (p - shift) / scale]
        self._shift = shift
        self._scale = scale

    @staticmethod
    def _kernel(r: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(r > 0, r * r * np.log(np.where(r > 0, r, 1.0)), 0.0)

    @classmethod
    def from_estimate(cls, src: np.ndarray, dst: np.ndarray, *, smoothing: float = 0.0) -> "ThinPlateSpline":
        """Fit the spline taking ``src`` (K, 2) to ``dst`` (K, 2); ``smoothing`` >= 0."""
        src = np.asarray(src, dtype=np.float64)
        dst = np.asarray(dst, dtype=np.float64)
        if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2:
            raise ValueError(f"src and dst must both be (K, 2), got {src.shape} and {dst.shape}")
        if len(src) < 3:
            raise ValueError("a thin-plate spline needs at least 3 point pairs")
        if not (np.all(np.isfinite(src)) and np.all(np.isfinite(dst))):
            raise ValueError("points must be finite")
        if not smoothing >= 0:
            raise ValueError(f"smoothing must be >= 0, got {smoothing}")
        k = len(src)
        # the affine part on centred, scaled coordinates keeps the system well conditioned
        lo, hi = src.min(axis=0), src.max(axis=0)
        shift = (lo + hi) / 2
        scale = float(max(np.max(hi - lo) / 2, 1e-12))
        poly = np.hstack([np.ones((k, 1)), (src - shift) / scale])
        # per coordinate: the same sums as np.linalg.norm(..., axis=2), several times faster than its reduce over pairs
        dx, dy = src[:, 0, None] - src[None, :, 0], src[:, 1, None] - src[None, :, 1]
        r = np.sqrt(dx * dx + dy * dy)
        lhs = np.zeros((k + 3, k + 3))
        lhs[:k, :k] = cls._kernel(r) + smoothing * np.eye(k)
        lhs[:k, k:] = poly
        lhs[k:, :k] = poly.T
        rhs = np.zeros((k + 3, 2))
        rhs[:k] = dst - src
        try:
            sol = np.linalg.solve(lhs, rhs)
        except np.linalg.LinAlgError:
            raise ValueError("the points do not determine a thin-plate spline (collinear or repeated)") from None
        return cls(src, sol[:k], sol[k:], shift, scale)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Map points (P, 2) -> (P, 2), float64 (any leading shape ``(..., 2)`` is kept)."""
        return self._evaluate(points, np.float64)

    def map32(self, points: np.ndarray) -> np.ndarray:
        """Map points ``(..., 2)`` -> ``(..., 2)`` float32, about 2x faster than :meth:`__call__`.

        For dense grids (the fit's 200 x 200 crop map).  The kernel sums of
        the centres with small weights run in float32, those of the few
        centres with large weights (closely spaced landmarks that the map
        pulls apart, e.g. closed lips) in float64: a float32 term errs by
        about 1e-7 of its weight (in scaled units), so the float32 ones are
        chosen to keep the summed error near 0.01 px within the centres'
        extent (it grows with the kernel far outside).  Against the float64
        evaluation, over a face's crop: at most 0.004 px on the corpus's face maps, 0.003 px on
        lips pressed shut (``tests/test_affine_tps.py`` holds it under 0.02 px).

        Parameters
        ----------
        points : ndarray of shape (..., 2)
            ``(x, y)`` in the source's pixels.

        Returns
        -------
        ndarray of shape (..., 2), float32
            The mapped points, pixels.
        """
        return self._evaluate(points, np.float32)

    def grid32(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Map the grid of points ``(xs[j], ys[i])`` -> ``(len(ys), len(xs), 2)`` float32.

        The same values as :meth:`map32` of the grid's points, computed about
        4x faster (the fit's 200 x 200 crop map: about 2.5 ms instead of 10):
        on a grid the squared distance to a centre is a sum of a per-column
        and a per-row term, so it costs one addition per point and centre
        instead of a small matrix product (which OpenBLAS runs slowly with an
        inner dimension of 4), and the logarithm is OpenCV's vectorised one.
        The split between float32 and float64 centres is :meth:`map32`'s;
        the squared distances come out more exact (no cancellation of
        ``|u|^2 + |c|^2 - 2 u.c``).

        Parameters
        ----------
        xs : ndarray of shape (W,)
            Column ``x`` positions in the source's pixels.
        ys : ndarray of shape (H,)
            Row ``y`` positions in the source's pixels.

        Returns
        -------
        ndarray of shape (H, W, 2), float32
            ``out[i, j]`` is the map of ``(xs[j], ys[i])``, pixels.
        """
        xs = np.asarray(xs, dtype=np.float64)
        ys = np.asarray(ys, dtype=np.float64)
        if xs.ndim != 1 or ys.ndim != 1:
            raise ValueError(f"xs and ys must be 1-D, got shapes {xs.shape} and {ys.shape}")
        ux = (xs - self._shift[0]) / self._scale
        uy = (ys - self._shift[1]) / self._scale
        c = (self._centres - self._shift) / self._scale
        c2 = (c * c).sum(axis=1)
        w = self._weights * self._scale**2
        a = self._affine
        # (p + a0 + u @ A + const) splits into a per-column and a per-row part
        col = np.outer(xs, [1.0, 0.0]) + np.outer(ux, a[1])
        row = np.outer(ys, [0.0, 1.0]) + np.outer(uy, a[2])
        out = row[:, None, :] + (col + a[0] + np.log(self._scale) * (c2 @ w))[None, :, :]
        for dt, idx in self._groups(w, np.float32):
            if len(idx):
                out += self._kernel_sum_grid(ux, uy, c[idx], w[idx], dt)
        return out.astype(np.float32)

    @staticmethod
    def _groups(w: np.ndarray, dtype) -> list:
        """[(dtype, centre indices)]: all in float64, or (for float32) the centres whose weights add up to
        at most :data:`_F32_WEIGHT` in float32 and the rest in float64."""
        if dtype == np.float64:
            return [(np.float64, np.arange(len(w)))]
        size = np.abs(w).sum(axis=1)
        order = np.argsort(size)
        n32 = int(np.searchsorted(np.cumsum(size[order]), _F32_WEIGHT, side="right"))
        return [(np.float32, order[:n32]), (np.float64, order[n32:])]

    @staticmethod
    def _kernel_sum_grid(ux, uy, c, w, dt) -> np.ndarray:
        """``sum_k w_k phi(|u - c_k|)`` on the grid ``(ux[j], uy[i])``: (H, W, 2), computed in ``dt``."""
        dx2 = np.square(ux[:, None] - c[None, :, 0]).astype(dt)  # (W, K)
        dy2 = np.square(uy[:, None] - c[None, :, 1]).astype(dt)  # (H, K)
        # a point on a centre: phi(0) = 0 either way, and no log(0); adding tiny to a zero term
        # leaves every other sum as it is
        np.maximum(dy2, np.finfo(dt).tiny, out=dy2)
        wk = (0.5 * w).astype(dt)
        nx, k = dx2.shape
        out = np.empty((len(uy), nx, 2), dtype=dt)
        rows = max(1, 4096 // nx)  # blocks of about 4096 points stay in cache
        for i in range(0, len(uy), rows):
            d2 = (dy2[i:i + rows, None, :] + dx2[None, :, :]).reshape(-1, k)
            lg = cv2.log(d2)
            lg *= d2
            np.matmul(lg, wk, out=out[i:i + rows].reshape(-1, 2))
        return out

    def _evaluate(self, points: np.ndarray, dtype) -> np.ndarray:
        # On u = (p - shift) / scale the kernel is phi(scale |u - c|) = scale^2 (phi(|u - c|) +
        # log(scale) |u - c|^2); the weights sum to 0 and are orthogonal to the centres (the side
        # conditions), so the |u - c|^2 part adds the constant log(scale) scale^2 sum_k w_k |c_k|^2.
        # With squared distances from one matmul, [u, |u|^2, 1] . [-2c, 1, |c|^2], phi = d2 log(d2) / 2.
        p = np.asarray(points, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError(f"points must have shape (..., 2), got {p.shape}")
        flat = p.reshape(-1, 2)
        u = (flat - self._shift) / self._scale
        c = (self._centres - self._shift) / self._scale
        c2 = (c * c).sum(axis=1)
        w = self._weights * self._scale**2
        out = (flat + self._affine[0] + u @ self._affine[1:] + np.log(self._scale) * (c2 @ w))
        for dt, idx in self._groups(w, dtype):
            if len(idx):
                out += self._kernel_sum(u, c[idx], c2[idx], w[idx], dt)
        return out.astype(dtype).reshape(p.shape)

    @staticmethod
    def _kernel_sum(u, c, c2, w, dt) -> np.ndarray:
        """``sum_k w_k phi(|u - c_k|)`` (P, 2) float64, computed in ``dt``."""
        a = np.empty((len(u), 4), dtype=dt)
        a[:, :2] = u
        a[:, 2] = (u * u).sum(axis=1)
        a[:, 3] = 1.0
        b = np.vstack([-2.0 * c.T, np.ones(len(c)), c2]).astype(dt)
        wk = (0.5 * w).astype(dt)
        tiny = np.finfo(dt).tiny
        out = np.empty((len(u), 2), dtype=dt)
        # in blocks that stay in cache, so a dense grid needs no (P, K) matrix of it all at once
        step = 4096
        for i in range(0, len(u), step):
            d2 = a[i:i + step] @ b
            np.maximum(d2, tiny, out=d2)  # rounding can take a centre's own distance below 0
            lg = np.log(d2)
            lg *= d2
            np.matmul(lg, wk, out=out[i:i + step])
        return out


#: Summed |weight| (pixels, on the spline's scaled coordinates) of the centres whose kernel terms
#: :meth:`ThinPlateSpline.map32` sums in float32: at about 1e-7 of it per unit of kernel, their error
#: stays near 0.01 px.
_F32_WEIGHT = 2.0e4
