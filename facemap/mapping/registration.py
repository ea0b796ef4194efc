"""Spline-based image registration (Szeliski & Coughlan), step 470 of the patent.

The displacement field is a bilinear spline: control vertices on a regular
grid ``spacing`` pixels apart, each pixel's displacement a fixed bilinear
combination of the four vertices of its cell.  The vertex displacements
minimise the squared difference between the fixed image and the warped moving
image plus a thin-plate bending energy of the grid, by Levenberg-Marquardt on
sparse (banded) normal equations, coarse to fine over an image pyramid with
the control grid refined, and its displacements doubled, between levels.

Field convention
----------------
A field is an ``(H, W, 2)`` float32 array of ``(dx, dy)`` displacements in
pixels, x to the right and y down.  ``field[r, c]`` is the displacement *at the
point* ``x = c, y = r``: array indices are point coordinates, with no
half-pixel offset.  :mod:`facemap.types` puts the centre of pixel ``(r, c)`` at
``(c + 0.5, r + 0.5)``; to look a field up at such points pass
``points - 0.5`` to :func:`sample_field`.  The displacement values are the
same in both conventions.

:func:`register` returns the field with ``moving(x + field(x)) ~= fixed(x)``:
the point ``p`` of the fixed image corresponds to ``p + field(p)`` in the
moving image.  OpenCV's optical flow ``calc(fixed, moving)`` uses the same
convention.

Why a bilinear rather than a cubic B-spline basis: each pixel touches 4
vertices instead of 16, so the normal matrix has a 9- rather than a 49-point
data stencil and assembly and the banded solve are several times cheaper;
refining the grid between levels is exact; and the bilinear approximation
error of the synthetic face warps in ``bench/registration.py`` at spacing 8
(about 0.01-0.05 px for 4-16 px peaks) is below the error the image data
leaves.  The thin-plate smoothness, unlike a membrane, does not penalise
affine maps, so a global scale or rotation is not biased towards zero.

References
----------
.. [1] R. Szeliski and J. Coughlan, "Spline-based image registration",
   International Journal of Computer Vision 22(3):199-218, 1997.
.. [2] US patent 6,016,148, step 470.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from . import _spline_solver as _s

__all__ = ["DATA_KINDS", "Registration", "default_iterations", "register", "sample_field"]

#: Accepted values of ``register(..., data=...)``.
DATA_KINDS = ("intensity", "gradient", "normalized")


def default_iterations(levels: int) -> tuple[int, ...]:
    """Default maximum Levenberg-Marquardt iterations per level, coarsest first.

    3 at full resolution, 4 at half, 8 at every coarser level: ``(8, 4, 3)``
    for 3 levels.  Coarse iterations are cheap and fix the large
    displacements; the finest ones are a quarter of the time each.
    """
    return tuple([8] * max(levels - 2, 0) + [4, 3])[-levels:]


@dataclass(frozen=True, eq=False)
class Registration:
    """The result of :func:`register`.

    Attributes
    ----------
    field : ndarray of shape (H, W, 2), float32
        ``(dx, dy)`` in pixels with ``moving(x + field(x)) ~= fixed(x)``;
        ``field[r, c]`` belongs to the point ``x = c, y = r``.
    control : ndarray of shape (Gy, Gx, 2), float32
        Control-vertex displacements ``(dx, dy)`` in pixels at the finest
        level; vertex ``(i, j)`` sits at ``x = j * spacing, y = i * spacing``,
        ``Gy = ceil(H / spacing) + 1``, ``Gx = ceil(W / spacing) + 1`` (the last
        row and column may lie past the image).
    spacing : int
        Control-vertex spacing in pixels at the finest level.
    residual_before, residual_after : float
        Weighted mean squared difference of the data images, over pixels and
        channels, with a zero field and with ``field``; for ``data="intensity"``
        in squared intensity on the 0-1 scale.  ``residual_after`` leaves out
        pixels that ``field`` maps outside the moving image.
    iterations : int
        Levenberg-Marquardt iterations (linearisations) over all levels.
    """

    field: np.ndarray
    control: np.ndarray
    spacing: int
    residual_before: float
    residual_after: float
    iterations: int

    def __post_init__(self) -> None:
        for name in ("field", "control"):
            a = np.array(getattr(self, name), dtype=np.float32)
            if a.ndim != 3 or a.shape[2] != 2:
                raise ValueError(f"{name} must have shape (rows, cols, 2), got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "spacing", int(self.spacing))
        object.__setattr__(self, "residual_before", float(self.residual_before))
        object.__setattr__(self, "residual_after", float(self.residual_after))
        object.__setattr__(self, "iterations", int(self.iterations))


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _as_image(img, name: str) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2D (H, W) grayscale array, got shape {a.shape}")
    if a.dtype == np.uint8:
        return a.astype(np.float32) * np.float32(1.0 / 255.0)
    if not np.issubdtype(a.dtype, np.floating):
        raise ValueError(f"{name} must be uint8 (0-255) or float (0-1), got dtype {a.dtype}")
    a = a.astype(np.float32)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


def _schedule(iterations, levels: int) -> tuple[int, ...]:
    if iterations is None:
        return default_iterations(levels)
    if _is_int(iterations):
        its = (int(iterations),) * levels
    else:
        try:
            its = tuple(iterations)
        except TypeError:
            raise ValueError(f"iterations must be an int or a sequence of ints, got {iterations!r}") from None
        if not all(_is_int(i) for i in its):
            raise ValueError(f"iterations must be integers, got {iterations!r}")
        if len(its) != levels:
            raise ValueError(f"iterations needs one count per level, coarsest first: levels={levels}, got {len(its)}")
        its = tuple(int(i) for i in its)
    if any(i < 0 for i in its):
        raise ValueError(f"iterations must be >= 0, got {iterations!r}")
    return its


def register(
    fixed: np.ndarray,
    moving: np.ndarray,
    *,
    spacing: int = 8,
    levels: int = 3,
    iterations: int | Sequence[int] | None = None,
    smoothness: float = 20.0,
    data: str = "intensity",
    weight: np.ndarray | None = None,
    tol: float = 0.01,
    rtol: float | Sequence[float] = 0.0,
) -> Registration:
    """Register ``moving`` onto ``fixed`` with a smooth spline displacement field.

    Parameters
    ----------
    fixed, moving : ndarray of shape (H, W)
        Grayscale images, uint8 (0-255, scaled to 0-1) or float (taken as
        0-1).  The shorter side must be at least ``spacing * 2**(levels-1)``
        pixels.
    spacing : int, keyword-only
        Control-vertex spacing in pixels (>= 2).  The same in every pyramid
        level's own pixels, so ``spacing * 2**k`` full-resolution pixels at
        level k.
    levels : int, keyword-only
        Pyramid levels (>= 1; 1 = full resolution only), each coarser one
        ``cv2.pyrDown`` of the one before.  With 3 at 200x200, synthetic
        warps of up to 24 px peak were recovered (EPE < 0.3 px); at 32 px
        about half were not, and a fourth level did not help.
    iterations : int or sequence of int or None, keyword-only
        Maximum Levenberg-Marquardt iterations per level: one count for every
        level, or one per level, coarsest first.  None:
        :func:`default_iterations`, ``(8, 4, 3)`` for 3 levels.
    smoothness : float, keyword-only
        Weight (>= 0) of the thin-plate bending energy of the displacement,
        integrated over the image in level pixels, against the data term
        normalised to an average per-pixel stiffness of 1 (so the same value
        suits every ``data`` kind and image contrast).  Larger is smoother.
    data : {"intensity", "gradient", "normalized"}, keyword-only
        What is compared: the intensities; their central-difference gradient
        vectors (two channels), which ignore additive lighting changes; or
        intensities normalised by a local mean and standard deviation
        (Gaussian window of sigma 2 level pixels), which ignore local gain and
        offset.
    weight : ndarray of shape (H, W), optional, keyword-only
        Non-negative per-pixel weight of the data term, e.g. 0 on a border or
        outside a face mask.  Default all ones.
    tol : float, keyword-only
        A level stops early once no control vertex that the data reaches
        moves more than ``tol`` pixels (of that level) in an iteration.
    rtol : float or sequence of float, keyword-only
        A level also stops early once an accepted step lowers the level's
        energy (below) by less than ``rtol`` times its value: one value for
        every level or one per level, coarsest first; 0 (default) leaves only
        ``tol`` and the iteration count.

    Returns
    -------
    Registration
        ``field`` ``(H, W, 2)`` float32 in pixels with
        ``moving(x + field(x)) ~= fixed(x)`` (see the module docstring for
        the coordinates), ``control``, the residuals and the iteration count.

    Raises
    ------
    ValueError
        If an image is not 2D, has a dtype other than uint8/float or holds
        NaN/inf; the two shapes differ; the images are too small for
        ``spacing`` and ``levels``; a tunable is out of range; or ``weight``
        has the wrong shape, is negative, not finite or zero everywhere.

    Notes
    -----
    Energy on each level, in that level's pixels::

        E(u) = sum_x w(x) |D_m(x + u(x)) - D_f(x)|^2 / g
             + smoothness * sum_v (d_xx u^2 + 2 d_xy u^2 + d_yy u^2) / spacing^2

    with ``D`` the data images, ``g`` half the weighted mean squared gradient
    of ``D_f`` and ``D_m`` and ``d`` second differences of the vertex
    displacements.  Pixels warped outside the moving image are left out.
    Each iteration linearises with the mean of the fixed and warped moving
    gradients (ESM), damps the diagonal (Marquardt) and keeps a step only if
    it lowers ``E``.  The moving image is resampled bicubically.  The
    coarsest level's images are blurred (Gaussian, sigma 1 px) to widen the
    capture range.  OpenBLAS is held at one thread during the call (its
    thread pool fights OpenCV's on these small problems); see
    :mod:`facemap.mapping._spline_solver`.

    Speed (2 cores, 200x200, defaults): about 17 ms per call once the grids
    for that image size are built (``make_grid`` caches them; a new size
    costs about 10 ms more once); ``data="gradient"`` about 30 ms.  The
    banded solve grows as the fourth power of the side: 400x400 takes about
    100 ms.

    References
    ----------
    .. [1] R. Szeliski and J. Coughlan, "Spline-based image registration",
       International Journal of Computer Vision 22(3):199-218, 1997.
    .. [2] S. Benhimane and E. Malis, "Real-time image-based tracking of planes
       using efficient second-order minimization", IROS 2004 (ESM).
    """
    f = _as_image(fixed, "fixed")
    m = _as_image(moving, "moving")
    if f.shape != m.shape:
        raise ValueError(f"fixed and moving must have the same shape, got {f.shape} and {m.shape}")
    if not _is_int(spacing) or spacing < 2:
        raise ValueError(f"spacing must be an integer >= 2 pixels, got {spacing!r}")
    if not _is_int(levels) or levels < 1:
        raise ValueError(f"levels must be an integer >= 1, got {levels!r}")
    spacing, levels = int(spacing), int(levels)
    need = spacing * 2 ** (levels - 1)
    if min(f.shape) < need:
        raise ValueError(
            f"images of {f.shape[0]}x{f.shape[1]} px are too small for spacing={spacing} and "
            f"levels={levels}: the shorter side must be at least {need} px"
        )
    its = _schedule(iterations, levels)
    if not isinstance(smoothness, numbers.Real) or not np.isfinite(smoothness) or smoothness < 0:
        raise ValueError(f"smoothness must be a finite number >= 0, got {smoothness!r}")
    if not isinstance(tol, numbers.Real) or not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol must be a finite number >= 0 pixels, got {tol!r}")
    rtols = _rtols(rtol, levels)
    if not isinstance(data, str) or data not in DATA_KINDS:
        raise ValueError(f"data must be one of {DATA_KINDS}, got {data!r}")
    if weight is None:
        wt = np.ones(f.shape, dtype=np.float32)
    else:
        wt = np.asarray(weight, dtype=np.float32)
        if wt.shape != f.shape:
            raise ValueError(f"weight must have the images' shape {f.shape}, got {wt.shape}")
        if not np.all(np.isfinite(wt)) or wt.min() < 0:
            raise ValueError("weight must be finite and non-negative")
        if not wt.max() > 0:
            raise ValueError("weight is zero everywhere")
    with _s.single_threaded_blas():
        return _register(f, m, wt, spacing, levels, its, float(smoothness), data, float(tol), rtols)


def _rtols(rtol, levels: int) -> tuple[float, ...]:
    vals = (rtol,) * levels if isinstance(rtol, numbers.Real) else tuple(rtol) if np.iterable(rtol) else (rtol,)
    if len(vals) != levels:
        raise ValueError(f"rtol needs one value per level, coarsest first: levels={levels}, got {len(vals)}")
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not np.isfinite(v) or not 0 <= v < 1:
            raise ValueError(f"rtol must be a finite number in [0, 1) (or one per level), got {rtol!r}")
    return tuple(float(v) for v in vals)


def _register(f, m, wt, spacing, levels, its, smoothness, data, tol, rtols) -> Registration:
    fp, mp, wp = _s.pyramid(f, levels), _s.pyramid(m, levels), _s.pyramid(wt, levels)
    control = None
    total = 0
    for lev in range(levels - 1, -1, -1):
        h, w = fp[lev].shape
        grid = _s.make_grid(h, w, spacing)
        # Blurring the coarsest level widens the capture range for the largest
        # displacements: it removed the one local-minimum failure (0.9 px) in
        # 150 synthetic 16 px warps with data="intensity".
        blur = _s._COARSEST_BLUR if lev == levels - 1 and lev > 0 else 0.0
        d = _s.level_data(fp[lev], mp[lev], wp[lev], data, blur)
        control = np.zeros((grid.gy, grid.gx, 2)) if control is None else _s.upsample_control(control, grid)
        control, stats = _s.solve_level(
            grid, d, control, iterations=its[levels - 1 - lev], smoothness=smoothness, tol=tol,
            rtol=rtols[levels - 1 - lev],
        )
        total += stats.iterations
    # The last level is full resolution: its grid and data images are the answer's.
    r0 = np.stack([st[..., 0] for st in d.moving_stacks], axis=-1) - d.fixed
    w_sum = float(wt.sum()) * d.channels
    residual_before = float(np.einsum("ij,ijc,ijc->", wt, r0, r0)) / w_sum
    # the finest level's last warp is at the returned control already
    _, _, r2, inside = stats.final if stats.final is not None else _s.warp(grid, d, control)
    w_in = wt * inside
    residual_after = float(np.vdot(w_in, r2)) / max(float(w_in.sum()) * d.channels, 1e-12)
    return Registration(
        field=_s.dense_field(grid, control),
        control=control,
        spacing=spacing,
        residual_before=residual_before,
        residual_after=residual_after,
        iterations=total,
    )


def sample_field(field: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinearly interpolate a displacement field at arbitrary points.

    Parameters
    ----------
    field : ndarray of shape (H, W, 2)
        ``(dx, dy)`` in pixels; ``field[r, c]`` is the value at the point
        ``x = c, y = r`` (array indices, no half-pixel offset: for points in
        the pixel-centre convention of :mod:`facemap.types` pass
        ``points - 0.5``).
    points : ndarray of shape (N, 2)
        ``(x, y)`` positions in pixels.  Points outside ``[0, W-1] x [0, H-1]``
        take the value at the nearest point of that rectangle.

    Returns
    -------
    ndarray of shape (N, 2), float32
        The displacement at each point, in pixels; ``points + result`` are the
        corresponding points of the moving image.

    Raises
    ------
    ValueError
        If ``field`` is not ``(H, W, 2)`` or ``points`` not ``(N, 2)`` finite.

    References
    ----------
    .. [1] R. Szeliski and J. Coughlan, "Spline-based image registration",
       IJCV 22(3):199-218, 1997 (the field is bilinear between vertices too).
    """
    f = np.asarray(field)
    if f.ndim != 3 or f.shape[2] != 2 or f.shape[0] < 1 or f.shape[1] < 1:
        raise ValueError(f"field must have shape (H, W, 2), got {f.shape}")
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points contain NaN or infinite values")
    h, w = f.shape[:2]
    x = np.clip(p[:, 0], 0.0, w - 1.0)
    y = np.clip(p[:, 1], 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.intp), max(w - 2, 0))
    y0 = np.minimum(np.floor(y).astype(np.intp), max(h - 2, 0))
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    tx = (x - x0)[:, None]
    ty = (y - y0)[:, None]
    f = f.astype(np.float64, copy=False)
    top = f[y0, x0] * (1.0 - tx) + f[y0, x1] * tx
    bottom = f[y1, x0] * (1.0 - tx) + f[y1, x1] * tx
    return (top * (1.0 - ty) + bottom * ty).astype(np.float32)
