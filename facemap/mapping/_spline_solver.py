"""Private solver behind :mod:`facemap.mapping.registration`.

Everything here works in one pyramid level's pixels.  The unknowns are the
``(dx, dy)`` displacements of the vertices of a bilinear spline on a regular
grid.  The Levenberg-Marquardt normal equations are sparse with a fixed
pattern, and because the grid is regular that pattern is a band.  So the
system is assembled straight into LAPACK's symmetric band storage
(``scipy.sparse`` builds the constant thin-plate operator, the per-iteration
data part is scattered with precomputed band positions) and solved with a
banded Cholesky (``spbsv``, float32): about 1 ms on a 26 x 26 grid, 5-10x faster than
SuperLU (``scipy.sparse.linalg.splu``/``spsolve``) on the same matrix.

Notation: a level image is ``h x w`` pixels, the grid spacing is ``s`` pixels,
there are ``cy x cx`` cells (``ceil(h/s) x ceil(w/s)``) and ``gy x gx``
vertices (one more each way).  Vertex ``(i, j)`` sits at pixel ``x = j*s,
y = i*s``; ``field[r, c]`` is the displacement at ``x = c, y = r``.  Pixels of
the last row/column of cells that lie past the image are zero-weight padding.
"""

from __future__ import annotations

import contextlib
import ctypes
import threading
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

# ---------------------------------------------------------------------------
# BLAS threads
#
# Every BLAS/LAPACK call here is small (a 26 x 26 grid).  With OpenBLAS's own
# thread pools (numpy and scipy each bundle one) competing with OpenCV's on a
# 2-core machine those calls ran about 5x slower than single-threaded, and a
# whole registration took 170 ms instead of 35.  So the solver runs with
# OpenBLAS at one thread and puts the previous count back afterwards.  That is
# process-wide while it lasts.  The OpenBLAS copies already mapped into the
# process are found through /proc/self/maps (Linux); elsewhere threadpoolctl
# is used if installed, else nothing is changed.

_BLAS_LOCK = threading.Lock()
_BLAS_DEPTH = 0
_BLAS_SAVED: list = []


@lru_cache(maxsize=1)
def _openblas_controls() -> tuple:
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.rsplit("/", 1)[-1].lower()})
    except OSError:
        return ()
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for pre in ("", "scipy_"):
            for suf in ("", "64_", "_64"):
                get = getattr(lib, f"{pre}openblas_get_num_threads{suf}", None)
                put = getattr(lib, f"{pre}openblas_set_num_threads{suf}", None)
                if get is not None and put is not None:
                    get.restype = ctypes.c_int
                    get.argtypes = []
                    put.argtypes = [ctypes.c_int]
                    out.append((get, put))
    return tuple(out)


@lru_cache(maxsize=1)
def _threadpoolctl_controller():
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:
        return None
    return ThreadpoolController()


@contextlib.contextmanager
def single_threaded_blas():
    """Run the block with OpenBLAS at one thread; re-entrant and thread-safe."""
    global _BLAS_DEPTH
    controls = _openblas_controls()
    if not controls:
        ctl = _threadpoolctl_controller()
        with ctl.limit(limits=1, user_api="blas") if ctl is not None else contextlib.nullcontext():
            yield
        return
    with _BLAS_LOCK:
        if _BLAS_DEPTH == 0:
            _BLAS_SAVED[:] = [(put, get()) for get, put in controls]
            for put, _ in _BLAS_SAVED:
                put(1)
        _BLAS_DEPTH += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS_DEPTH -= 1
            if _BLAS_DEPTH == 0:
                for put, n in _BLAS_SAVED:
                    put(n)


# ---------------------------------------------------------------------------
# Tunables that are not part of the public API (measured with
# bench/registration.py; see the notes at each use).

_INTERP = cv2.INTER_CUBIC  # warping the moving image
_NORM_SIGMA = 2.0  # "normalized" data: Gaussian window, level pixels
_NORM_EPS = 0.05  # "normalized" data: floor of the local standard deviation
_COARSEST_BLUR = 1.0  # Gaussian sigma, px, on the coarsest level's images (when levels > 1)
_MU_START = 1e-3  # LM damping, relative to the diagonal of J^T W J
_MU_MIN = 1e-7
_MU_DOWN = 0.1  # after an accepted step
_MU_UP = 4.0  # after a rejected step ...
_MU_REJECT = 1.0  # ... to at least this, so that the retry is really shorter
_MAX_TRIES = 4  # solves per iteration before the level gives up
_FLOOR = 1e-6  # damping floor, relative to the mean diagonal
_SEEN = 0.05  # vertices with less data than this (relative) do not gate convergence

# (dy, dx) of a cell's four control vertices, and the 10 unordered pairs of them.
_CORNERS = ((0, 0), (0, 1), (1, 0), (1, 1))
_PAIRS = tuple((a, b) for a in range(4) for b in range(a, 4))


# ---------------------------------------------------------------------------
# Grid


def _second_difference(n: int) -> sp.csr_matrix:
    if n < 3:
        return sp.csr_matrix((0, n))
    return sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n), format="csr")


def _first_difference(n: int) -> sp.csr_matrix:
    return sp.diags([-1.0, 1.0], [0, 1], shape=(n - 1, n), format="csr")


def _interp_matrix(n: int, s: int, g: int) -> np.ndarray:
    """Dense ``(n, g)`` linear-interpolation weights of points ``i / s`` on nodes ``0..g-1``."""
    x = np.arange(n, dtype=np.float64) / s
    i = np.minimum(np.floor(x).astype(np.intp), g - 2)
    t = x - i
    m = np.zeros((n, g))
    m[np.arange(n), i] = 1.0 - t
    m[np.arange(n), i + 1] = t
    return m


@dataclass(frozen=True, eq=False)
class Grid:
    """Constant per-level data: interpolation, cell tables, band layout."""

    h: int
    w: int
    s: int
    cy: int
    cx: int
    gy: int
    gx: int
    n: int  # unknowns: 2 per vertex, x and y interleaved
    kd: int  # half bandwidth of the normal matrix
    order: np.ndarray  # (gy*gx,) grid-flat index of the k-th vertex of the unknown vector
    wy: np.ndarray  # (h, gy) float32 bilinear weights of pixel rows on vertex rows
    wx_t: np.ndarray  # (gx, w) float32 the same for columns, transposed
    pair_w: np.ndarray  # (10, s*s) products of two corner weights, per pixel of a cell
    corner_w: np.ndarray  # (4, s*s) corner weights, per pixel of a cell
    mat_pos: np.ndarray  # (36*ncell,) flat positions in the band array
    mat_pair: np.ndarray  # (36,) which corner pair feeds each band entry of a cell
    mat_comp: np.ndarray  # (36,) which of xx, xy, yy feeds it
    rhs_pos: np.ndarray  # (8*ncell,) unknown index of (corner, component)
    bend: sp.csr_matrix  # (n, n) thin-plate bending operator, unknown order
    bend_band: np.ndarray  # (kd+1, n) the same in lower band storage
    mesh: np.ndarray  # (h, w, 2) float32 pixel (x, y)


@lru_cache(maxsize=16)
def make_grid(h: int, w: int, s: int) -> Grid:
    """The grid of an ``h x w`` level at spacing ``s`` (cached: built once per size)."""
    cy, cx = -(-h // s), -(-w // s)
    gy, gx = cy + 1, cx + 1
    nv = gy * gx
    n = 2 * nv
    # Number vertices along the shorter side first: the band is about two
    # vertex rows (thin plate) each side of the diagonal, so this keeps it narrow.
    vid = np.arange(nv).reshape(gy, gx) if gx <= gy else np.arange(nv).reshape(gx, gy).T
    order = np.argsort(vid.ravel())
    inner = min(gx, gy)
    kd = min(4 * inner + 1 if max(gx, gy) >= 3 else 2 * inner + 3, n - 1)

    t = np.arange(s, dtype=np.float64) / s
    w1 = (1.0 - t, t)
    corner_w = np.stack([np.outer(w1[dy], w1[dx]).ravel() for dy, dx in _CORNERS])
    pair_w = np.stack([corner_w[a] * corner_w[b] for a, b in _PAIRS])

    ci, cj = np.mgrid[0:cy, 0:cx]
    cv = np.stack([vid[ci + dy, cj + dx].ravel() for dy, dx in _CORNERS])  # (4, ncell)

    # Lower band storage: A[i, j] (i >= j) lives at flat (i - j) * n + j.  For
    # a == b only one of the two off-diagonal (x, y) entries is in the band.
    pos, pairs, comps = [], [], []
    for k, (a, b) in enumerate(_PAIRS):
        pq = ((0, 0), (1, 1), (1, 0)) if a == b else ((0, 0), (0, 1), (1, 0), (1, 1))
        for p, q in pq:
            ii, jj = 2 * cv[a] + p, 2 * cv[b] + q
            r, c = np.maximum(ii, jj), np.minimum(ii, jj)
            pos.append((r - c) * n + c)
            pairs.append(k)
            comps.append(0 if (p, q) == (0, 0) else 2 if (p, q) == (1, 1) else 1)
    mat_pos = np.concatenate(pos)
    rhs_pos = np.concatenate([2 * cv[a] + p for a in range(4) for p in range(2)])

    # Thin-plate bending energy sum(u_xx^2 + 2 u_xy^2 + u_yy^2) dA on the
    # vertex grid.  Its null space is the affine maps, so a global scale,
    # rotation or shear costs nothing and is not shrunk towards zero, as a
    # membrane (first-difference) term would.
    iy, ix = sp.identity(gy, format="csr"), sp.identity(gx, format="csr")
    dxx = sp.kron(iy, _second_difference(gx))
    dyy = sp.kron(_second_difference(gy), ix)
    dxy = sp.kron(_first_difference(gy), _first_difference(gx))
    bend1 = ((dxx.T @ dxx + dyy.T @ dyy + 2.0 * (dxy.T @ dxy)) / float(s * s)).tocsr()
    bend1 = bend1[order][:, order]
    bend = sp.kron(bend1, sp.identity(2), format="csr")
    bend.eliminate_zeros()  # sp.diags/kron store explicit zeros outside the band
    coo = bend.tocoo()
    low = coo.row >= coo.col
    band = np.zeros((kd + 1, n))
    band[coo.row[low] - coo.col[low], coo.col[low]] = coo.data[low]

    mesh = np.dstack(np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)))
    g = Grid(
        h=h, w=w, s=s, cy=cy, cx=cx, gy=gy, gx=gx, n=n, kd=kd, order=order,
        wy=_interp_matrix(h, s, gy).astype(np.float32),
        wx_t=np.ascontiguousarray(_interp_matrix(w, s, gx).T.astype(np.float32)),
        pair_w=pair_w.astype(np.float32), corner_w=corner_w.astype(np.float32),
        mat_pos=mat_pos, mat_pair=np.array(pairs), mat_comp=np.array(comps),
        rhs_pos=rhs_pos, bend=bend, bend_band=band, mesh=mesh,
    )  # fmt: skip
    for a in (g.order, g.wy, g.wx_t, g.pair_w, g.corner_w, g.mat_pos, g.mat_pair, g.mat_comp, g.rhs_pos,
              g.bend_band, g.mesh):  # fmt: skip
        a.setflags(write=False)
    return g


def to_vector(grid: Grid, control: np.ndarray) -> np.ndarray:
    """``(gy, gx, 2)`` control displacements -> ``(n,)`` unknown vector."""
    return control.reshape(-1, 2)[grid.order].astype(np.float64).ravel()


def to_control(grid: Grid, u: np.ndarray) -> np.ndarray:
    """``(n,)`` unknown vector -> ``(gy, gx, 2)`` control displacements."""
    out = np.empty((grid.gy * grid.gx, 2), dtype=np.float64)
    out[grid.order] = u.reshape(-1, 2)
    return out.reshape(grid.gy, grid.gx, 2)


def _separable(wy: np.ndarray, wx_t: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``out[i, j, :] = sum_ab wy[i, a] c[a, b, :] wx_t[b, j]`` as two matmuls that
    leave the result interleaved ``(dx, dy)`` and contiguous."""
    ny, nx = wy.shape[0], wx_t.shape[1]
    v = (c.transpose(0, 2, 1) @ wx_t).transpose(0, 2, 1)  # (a, nx, 2)
    return (wy @ v.reshape(c.shape[0], nx * 2)).reshape(ny, nx, 2)


def dense_field(grid: Grid, control: np.ndarray) -> np.ndarray:
    """Per-pixel ``(h, w, 2)`` float32 ``(dx, dy)`` of a ``(gy, gx, 2)`` control grid."""
    return _separable(grid.wy, grid.wx_t, control.astype(np.float32))


def upsample_control(control: np.ndarray, fine: Grid) -> np.ndarray:
    """Coarse-level control grid -> the next finer level's (same spacing in level
    pixels, so twice as dense; displacements doubled).  Exact for the bilinear
    basis: fine vertex ``j`` sits at coarse grid coordinate ``j / 2``, because
    ``cv2.pyrDown`` puts coarse pixel ``i`` over fine pixel ``2 i``."""
    gyc, gxc = control.shape[:2]
    ry = _interp_matrix(fine.gy, 2, gyc)
    rx = _interp_matrix(fine.gx, 2, gxc)
    return 2.0 * _separable(ry, np.ascontiguousarray(rx.T), np.asarray(control, dtype=np.float64))


def pyramid(img: np.ndarray, levels: int) -> list[np.ndarray]:
    """``levels`` images, finest first, each ``cv2.pyrDown`` of the one before."""
    out = [img]
    for _ in range(levels - 1):
        out.append(cv2.pyrDown(out[-1], borderType=cv2.BORDER_REPLICATE))
    return out


# ---------------------------------------------------------------------------
# Data images


def gradients(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference x and y derivatives (per pixel), float32.

    Measured against Sobel and Scharr: the unsmoothed difference gives lower
    endpoint error and no rejected steps at the finest level.
    """
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=1, scale=0.5, borderType=cv2.BORDER_REPLICATE)
    return gx, gy


def data_channels(img: np.ndarray, kind: str, blur: float = 0.0) -> np.ndarray:
    """The data images of one level, ``(h, w, C)`` float32, after an optional
    Gaussian blur of sigma ``blur`` px."""
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur, borderType=cv2.BORDER_REPLICATE)
    if kind == "intensity":
        return img[..., None]
    if kind == "gradient":
        # Vectors rather than magnitude: two channels that keep the edge
        # direction and so constrain both displacement components (the
        # magnitude measured worse).  No pre-blur: 0.5-2 px measured worse.
        gx, gy = gradients(img)
        return np.dstack([gx, gy])
    if kind == "normalized":
        mean = cv2.GaussianBlur(img, (0, 0), _NORM_SIGMA, borderType=cv2.BORDER_REPLICATE)
        d = img - mean
        var = cv2.GaussianBlur(d * d, (0, 0), _NORM_SIGMA, borderType=cv2.BORDER_REPLICATE)
        # The floor keeps flat regions (noise only) from being blown up.
        return (d / np.sqrt(var + _NORM_EPS**2))[..., None].astype(np.float32)
    raise ValueError(f"unknown data kind {kind!r}")


@dataclass(frozen=True, eq=False)
class LevelData:
    fixed: np.ndarray  # (h, w, C)
    fixed_gx: np.ndarray  # (h, w, C)
    fixed_gy: np.ndarray  # (h, w, C)
    moving_stacks: tuple  # per channel an (h, w, 3) array: moving, its d/dx, d/dy
    weight: np.ndarray  # (h, w) data weight, already divided by the stiffness scale
    channels: int


def level_data(
    fixed: np.ndarray, moving: np.ndarray, weight: np.ndarray, kind: str, blur: float = 0.0
) -> LevelData:
    f = data_channels(fixed, kind, blur)
    m = data_channels(moving, kind, blur)
    c = f.shape[2]
    fgx, fgy, mgx, mgy = (np.empty_like(f) for _ in range(4))
    for k in range(c):
        fgx[..., k], fgy[..., k] = gradients(f[..., k])
        mgx[..., k], mgy[..., k] = gradients(m[..., k])
    # Divide the data term by half the mean squared gradient (of both images:
    # the ESM Jacobian is their mean), so that its per-pixel stiffness
    # averages 1 whatever the data kind and contrast and one smoothness value
    # means about the same for all of them.  Flat images keep scale 1.
    wsum = max(float(weight.sum()), 1e-12)
    sq = fgx * fgx + fgy * fgy + mgx * mgx + mgy * mgy
    g2 = 0.5 * float(np.einsum("ij,ijc->", weight, sq)) / wsum
    scale = 2.0 / g2 if g2 > 1e-12 else 1.0
    # One remap per channel: OpenCV's cubic remap takes at most 4 channels.
    stacks = tuple(np.ascontiguousarray(np.dstack([m[..., k], mgx[..., k], mgy[..., k]])) for k in range(c))
    return LevelData(f, fgx, fgy, stacks, (weight * scale).astype(np.float32), c)


# ---------------------------------------------------------------------------
# Levenberg-Marquardt on one level


def warp(grid: Grid, d: LevelData, control: np.ndarray):
    """Warp the moving stacks by ``control``.

    Returns ``warped`` (h, w, 3C: value, d/dx, d/dy per channel), the residual
    (h, w, C), the squared residual summed over channels (h, w) and ``inside``
    (h, w) bool: pixels whose warped position lies in the moving image.
    """
    m = grid.mesh + dense_field(grid, control)
    # Cubic: against bilinear it halved the endpoint error (0.09 -> 0.05 px),
    # also on pairs generated with Lanczos or bilinear resampling.
    parts = [cv2.remap(st, m, None, _INTERP, borderMode=cv2.BORDER_REPLICATE) for st in d.moving_stacks]
    warped = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=-1)
    r = warped[..., 0::3] - d.fixed
    r2 = r[..., 0] * r[..., 0] if d.channels == 1 else np.einsum("ijc,ijc->ij", r, r)
    # one pass over the interleaved map (the same bounds, inclusive, as four comparisons: 2.5x faster)
    inside = cv2.inRange(m, (0.0, 0.0), (float(grid.w - 1), float(grid.h - 1))) != 0
    return warped, r, r2, inside


def _linearise(grid: Grid, d: LevelData, warped: np.ndarray, r: np.ndarray, w: np.ndarray):
    """Band-stored ``J^T W J`` and the vector ``J^T W r`` of the data term; ``w`` (h, w)."""
    h, wd, s = grid.h, grid.w, grid.s
    # ESM Jacobian: the mean of the fixed and the warped moving gradients is
    # second-order accurate, so fewer iterations than either one alone.
    jx = 0.5 * (d.fixed_gx + warped[..., 1::3])
    jy = 0.5 * (d.fixed_gy + warped[..., 2::3])
    pad = np.zeros((5, grid.cy * s, grid.cx * s), dtype=np.float32)
    view = pad[:, :h, :wd]
    if d.channels == 1:
        jx, jy, r = jx[..., 0], jy[..., 0], r[..., 0]
        wjx, wjy = w * jx, w * jy
        np.multiply(wjx, jx, out=view[0])
        np.multiply(wjx, jy, out=view[1])
        np.multiply(wjy, jy, out=view[2])
        np.multiply(wjx, r, out=view[3])
        np.multiply(wjy, r, out=view[4])
    else:
        wjx, wjy = w[..., None] * jx, w[..., None] * jy
        for k, (a, b) in enumerate(((wjx, jx), (wjx, jy), (wjy, jy), (wjx, r), (wjy, r))):
            np.einsum("ijc,ijc->ij", a, b, out=view[k])
    # Every pixel of a cell has the same four vertices, so per-cell sums of
    # (pixel product x corner-weight product) give all of a cell's entries.
    ncell = grid.cy * grid.cx
    cells = pad.reshape(5, grid.cy, s, grid.cx, s).transpose(2, 4, 0, 1, 3).reshape(s * s, 5 * ncell)
    k = (grid.pair_w @ cells[:, : 3 * ncell]).reshape(len(_PAIRS), 3, ncell)
    vals = k[grid.mat_pair, grid.mat_comp]  # (36, ncell)
    band = np.bincount(grid.mat_pos, weights=vals.ravel(), minlength=(grid.kd + 1) * grid.n)
    rhs = (grid.corner_w @ cells[:, 3 * ncell :]).reshape(4, 2, ncell)
    grad = np.bincount(grid.rhs_pos, weights=rhs.ravel(), minlength=grid.n)
    return band.reshape(grid.kd + 1, grid.n), grad


def normal_equations(grid: Grid, d: LevelData, control: np.ndarray, smoothness: float):
    """The undamped Gauss-Newton system at ``control`` as ``scipy.sparse``:
    ``(A (n, n) csr, b (n,))`` with ``A step = -b``.  For tests and inspection;
    the solver itself stays in band storage."""
    u = to_vector(grid, control)
    warped, r, _, inside = warp(grid, d, control)
    band, grad = _linearise(grid, d, warped, r, d.weight * inside)
    band = band + smoothness * grid.bend_band
    diags = [band[k, : grid.n - k] for k in range(grid.kd + 1)]
    low = sp.diags(diags, [-k for k in range(grid.kd + 1)], shape=(grid.n, grid.n), format="csr")
    a = low + sp.triu(low.T, k=1, format="csr")
    return a.tocsr(), grad + smoothness * (grid.bend @ u)


@lru_cache(maxsize=16)
def _scaled_bend(grid: Grid, smoothness: float) -> tuple[sp.csr_matrix, np.ndarray]:
    """``smoothness`` times the grid's bending operator, sparse and band-stored (cached: the same
    grids and weight come back on every registration of a fit)."""
    band = smoothness * grid.bend_band
    band.setflags(write=False)
    return smoothness * grid.bend, band


@dataclass
class LevelStats:
    """What :func:`solve_level` did: iterations (linearisations), rejected trial steps, the energy
    at the start of the last iteration, whether it stopped converged (a step below ``tol`` or an
    energy decrease below ``rtol``) and the final warp (:func:`warp`'s four results at the returned
    control; None when no iteration ran)."""

    iterations: int = 0
    rejected: int = 0
    energy: float = float("nan")
    converged: bool = False
    final: tuple | None = None


def solve_level(
    grid: Grid,
    d: LevelData,
    control: np.ndarray,
    *,
    iterations: int,
    smoothness: float,
    tol: float,
    rtol: float = 0.0,
) -> tuple[np.ndarray, LevelStats]:
    """Refine ``control`` ``(gy, gx, 2)`` by Levenberg-Marquardt on one level.

    At most ``iterations`` linearisations; the level stops early once a step
    moves no vertex the data reaches by more than ``tol`` pixels, or once an
    accepted step lowers the energy by less than ``rtol`` times its value.
    """
    stats = LevelStats()
    u = to_vector(grid, control)
    lam_bend, lam_band = _scaled_bend(grid, smoothness)
    warped, r, r2, inside = warp(grid, d, control)
    bend_u = lam_bend @ u  # the bending gradient at u, kept from the accepted trial step
    bend_e = float(u @ bend_u)
    mu = _MU_START
    for _ in range(iterations):
        # Pixels warped out of the moving image carry no data (replicated
        # border values have no gradient to follow).  A trial step's energy is
        # taken over the same pixels as the current one, so that pushing
        # pixels out of the image is never a way to lower it.
        wmask = d.weight * inside
        energy = float(np.vdot(wmask, r2)) + bend_e
        stats.energy = energy
        band, grad = _linearise(grid, d, warped, r, wmask)
        grad += bend_u
        diag = band[0].copy()
        mean_diag = max(float(diag.mean()), 1e-12)
        floor = _FLOOR * mean_diag
        # Convergence is judged on vertices the data reaches: one whose pixels
        # all left the image follows the smoothness alone and may keep
        # sliding without changing anything that is measured.
        seen = diag > _SEEN * mean_diag
        band += lam_band
        stats.iterations += 1
        accepted = small = False
        band32 = band.astype(np.float32)
        for _attempt in range(_MAX_TRIES):
            ab = band32.copy()
            ab[0] += (mu * (diag + floor)).astype(np.float32)
            # float32: half the time of dpbsv; the steps differ from float64's by about 1e-6 relative
            _, step, info = lapack.spbsv(ab, (-grad).astype(np.float32), lower=1, overwrite_ab=1, overwrite_b=1)
            step = step.astype(np.float64)
            if info != 0:  # not positive definite: damp harder
                mu = max(mu * _MU_UP, _MU_REJECT)
                continue
            small = float(np.abs(step[seen]).max(initial=0.0)) < tol
            u_new = u + step
            c_new = to_control(grid, u_new)
            w_new, r_new, r2_new, in_new = warp(grid, d, c_new)
            bend_u_new = lam_bend @ u_new
            bend_new = float(u_new @ bend_u_new)
            e_new = float(np.vdot(wmask, r2_new)) + bend_new
            if e_new <= energy:
                accepted = True
                small = small or energy - e_new <= rtol * energy
                u, control, bend_e, bend_u = u_new, c_new, bend_new, bend_u_new
                warped, r, r2, inside = w_new, r_new, r2_new, in_new
                mu = max(mu * _MU_DOWN, _MU_MIN)
                break
            stats.rejected += 1
            if small:  # a rejected step this small: converged
                break
            mu = max(mu * _MU_UP, _MU_REJECT)
        if not accepted or small:
            stats.converged = small
            break
    stats.final = (warped, r, r2, inside) if stats.iterations else None
    return control, stats
