"""Tests of facemap.mapping.registration (spline-based registration, patent step 470).

Synthetic warps: a true field ``t`` is drawn on the fixed image's pixels and the
moving image is made so that ``moving(x + t(x)) = fixed(x)``: for each moving
pixel ``y`` the fixed-image point ``x`` with ``x + t(x) = y`` is found by the
fixed-point iteration ``x <- y - t(x)`` and ``moving(y) = fixed(x)``.  Both
images are cut from a larger, already equalised crop so that no border
replication reaches the region where errors are measured.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

SIZE = 200
MARGIN = 32
GEN_INTERP = cv2.INTER_LANCZOS4
CENTRAL = slice(20, 180)  # inner 160 x 160 where the endpoint error is measured

# Brows-to-chin boxes (row, col, side) in the source photos, checked by eye.
FACE_BOXES = {"astronaut": (72, 162, 124), "grace_hopper": (150, 172, 190)}


@functools.lru_cache(maxsize=None)
def _source(name: str) -> np.ndarray:
    if name == "astronaut":
        import skimage.data
        from skimage.color import rgb2gray

        return np.round(rgb2gray(skimage.data.astronaut()) * 255).astype(np.uint8)
    import matplotlib.cbook

    path = matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FileNotFoundError(path)
    return img


@functools.lru_cache(maxsize=None)
def face(name: str) -> np.ndarray:
    """``(SIZE + 2*MARGIN)^2`` uint8 histogram-equalised face crop with margin."""
    r0, c0, n = FACE_BOXES[name]
    big = SIZE + 2 * MARGIN
    m = n * MARGIN / SIZE
    src = _source(name).astype(np.float32)
    # Resample the box grown by the margin; blur first if that shrinks it.
    scale = n / SIZE
    src = cv2.GaussianBlur(src, (0, 0), max(0.5 * scale, 0.01)) if scale > 1 else src
    # dst pixel centre (x + 0.5) maps to src (x + 0.5) * scale + origin
    ox, oy = c0 - m + 0.5 * scale - 0.5, r0 - m + 0.5 * scale - 0.5
    a = np.array([[scale, 0, ox], [0, scale, oy]], np.float32)
    flags = cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP
    crop = cv2.warpAffine(src, a, (big, big), flags=flags, borderMode=cv2.BORDER_REFLECT)
    return cv2.equalizeHist(np.clip(np.round(crop), 0, 255).astype(np.uint8))


def true_field(seed: int, peak: float, n: int = SIZE + 2 * MARGIN, sigma: float = 20.0) -> np.ndarray:
    """``(n, n, 2)`` smooth field: affine of a few percent plus smoothed noise.

    Scaled so that the largest displacement over the inner ``SIZE`` square is
    ``peak`` pixels; the affine part is half the size of the non-rigid part.
    """
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float64) - MARGIN - (SIZE - 1) / 2
    th, sc, sh = rng.uniform(-1, 1, 3) * (0.03, 0.03, 0.02)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    a = rot @ np.array([[1 + sc, sh], [0, 1 + sc]]) - np.eye(2)
    aff = np.stack([a[0, 0] * xx + a[0, 1] * yy, a[1, 0] * xx + a[1, 1] * yy], -1)
    k = int(3 * sigma)
    noise = rng.standard_normal((2, n + 2 * k, n + 2 * k))
    rnd = np.stack([gaussian_filter(noise[i], sigma)[k : k + n, k : k + n] for i in range(2)], -1)
    inner = (slice(MARGIN, MARGIN + SIZE), slice(MARGIN, MARGIN + SIZE))
    aff /= np.linalg.norm(aff[inner], axis=-1).max()
    rnd /= np.linalg.norm(rnd[inner], axis=-1).max()
    f = 0.5 * aff + rnd
    return f * (peak / np.linalg.norm(f[inner], axis=-1).max())


@functools.lru_cache(maxsize=None)
def synthetic_pair(name: str, peak: float, seed: int):
    """(fixed, moving, true): uint8 ``(SIZE, SIZE)`` images and the float32
    ``(SIZE, SIZE, 2)`` field with ``moving(x + true(x)) = fixed(x)``.

    The moving image is resampled with Lanczos-4 (not the bicubic the
    registrar uses, so as not to flatter it) and rounded to uint8.  OpenCV
    quantises resampling positions to 1/32 px, an error floor of about 0.01 px
    common to every method.
    """
    big = face(name)
    n = big.shape[0]
    t = true_field(seed, peak, n).astype(np.float32)
    mesh = np.dstack(np.meshgrid(np.arange(n, dtype=np.float32), np.arange(n, dtype=np.float32)))
    src = mesh.copy()  # for each moving pixel y, the fixed point x with x + t(x) = y
    for _ in range(50):  # x <- y - t(x): a contraction, as |grad t| << 1
        src = mesh - cv2.remap(t, src, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    moving = cv2.remap(big.astype(np.float32), src, None, GEN_INTERP, borderMode=cv2.BORDER_REFLECT)
    moving = np.clip(np.round(moving), 0, 255).astype(np.uint8)
    inner = (slice(MARGIN, MARGIN + SIZE), slice(MARGIN, MARGIN + SIZE))
    return big[inner].copy(), moving[inner].copy(), t[inner].copy()


def epe(est: np.ndarray, true: np.ndarray) -> float:
    """Mean endpoint error (px) over the central region."""
    d = est[CENTRAL, CENTRAL] - true[CENTRAL, CENTRAL]
    return float(np.linalg.norm(d, axis=-1).mean())


# ---------------------------------------------------------------------------
# Imports of the code under test come after the helpers so that
# bench/registration.py can import the helpers alone.

from facemap.mapping import _spline_solver as S  # noqa: E402
from facemap.mapping.registration import DATA_KINDS, Registration, default_iterations, register, sample_field  # noqa: E402

FACES = tuple(FACE_BOXES)


def test_synthetic_pair_direction():
    """The generator's convention: warping moving by the true field gives back fixed."""
    f, m, t = synthetic_pair("grace_hopper", 8.0, 0)
    mesh = np.dstack(np.meshgrid(np.arange(SIZE, dtype=np.float32), np.arange(SIZE, dtype=np.float32)))
    back = cv2.remap(m.astype(np.float32), mesh + t, None, cv2.INTER_CUBIC)
    wrong = cv2.remap(m.astype(np.float32), mesh - t, None, cv2.INTER_CUBIC)
    err = lambda a: np.abs(a - f)[CENTRAL, CENTRAL].mean()  # noqa: E731
    assert err(back) < 0.25 * err(wrong)
    assert err(back) < 6.0  # grey levels; what is left is resampling of fine texture
    peak = np.linalg.norm(t, axis=-1).max()
    assert peak == pytest.approx(8.0, rel=1e-5)


@pytest.mark.parametrize("peak", [4.0, 8.0, 16.0])
@pytest.mark.parametrize("name", FACES)
def test_recovers_known_warp(name, peak):
    f, m, t = synthetic_pair(name, peak, 0)
    r = register(f, m, spacing=8)
    e = epe(r.field, t)
    assert e < 0.3, f"{name} peak {peak}: mean endpoint error {e:.3f} px"
    # Measured 0.02-0.06 px; a looser regression bound than that, tighter than the spec.
    assert e < 0.12
    assert r.residual_after < r.residual_before
    assert r.field.shape == (SIZE, SIZE, 2) and r.field.dtype == np.float32
    assert r.control.shape == (26, 26, 2) and r.control.dtype == np.float32


@pytest.mark.parametrize("data", ["gradient", "normalized"])
def test_other_data_terms_recover_warp(data):
    f, m, t = synthetic_pair("astronaut", 8.0, 1)
    r = register(f, m, data=data)
    assert epe(r.field, t) < 0.3
    assert r.residual_after < 0.5 * r.residual_before


def test_translation_sign():
    """A pure shift pins the direction: moving(x + (3, -2)) = fixed(x) gives field (3, -2)."""
    big = face("astronaut")
    k = MARGIN
    fixed = big[k : k + SIZE, k : k + SIZE]
    # moving[r, c] = fixed[r + 2, c - 3], so moving[r - 2, c + 3] = fixed[r, c]
    moving = big[k + 2 : k + 2 + SIZE, k - 3 : k - 3 + SIZE]
    r = register(fixed, moving)
    mean = r.field[CENTRAL, CENTRAL].reshape(-1, 2).mean(axis=0)
    np.testing.assert_allclose(mean, [3.0, -2.0], atol=0.05)
    assert np.abs(r.field[CENTRAL, CENTRAL] - [3.0, -2.0]).max() < 0.3


def test_matches_opencv_flow_convention():
    """OpenCV's DIS ``calc(fixed, moving)`` and ours agree on a warp (same convention)."""
    f, m, t = synthetic_pair("grace_hopper", 4.0, 1)
    flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(f, m, None)
    ours = register(f, m).field
    assert epe(flow, t) < 1.0  # OpenCV itself reads the pair the same way
    assert epe(ours, flow) < epe(-ours, flow)


def test_identical_images_give_zero_field():
    f = synthetic_pair("astronaut", 4.0, 0)[0]
    r = register(f, f.copy())
    assert np.abs(r.field).max() < 1e-3
    assert r.residual_before == 0.0 and r.residual_after == 0.0


def test_uint8_and_float_inputs_agree():
    f, m, _ = synthetic_pair("astronaut", 4.0, 1)
    a = register(f, m)
    b = register(f.astype(np.float32) / 255.0, m.astype(np.float64) / 255.0)
    np.testing.assert_allclose(a.field, b.field, atol=1e-3)


def test_weight_ignores_a_corrupted_region():
    """Zero weight over a patch of garbage: the field there is interpolated
    from around it instead of being dragged by the garbage."""
    f, m, t = synthetic_pair("grace_hopper", 8.0, 1)
    m = m.copy()
    m[85:115, 85:115] = np.random.default_rng(7).integers(0, 256, (30, 30), dtype=np.uint8)
    w = np.ones(f.shape, np.float32)
    w[75:125, 75:125] = 0.0  # the patch plus the 8 px the warp can move it
    patch = (slice(85, 115), slice(85, 115))
    plain = np.linalg.norm(register(f, m).field - t, axis=-1)[patch].mean()
    weighted = register(f, m, weight=w)
    assert np.linalg.norm(weighted.field - t, axis=-1)[patch].mean() < 0.6  # measured 0.36
    assert plain > 1.0  # measured 5 px: the weight is what helps
    assert epe(weighted.field, t) < 0.1


def test_non_square_odd_size():
    f, m, t = synthetic_pair("grace_hopper", 4.0, 0)
    r = register(f[:187, :161], m[:187, :161])
    assert r.field.shape == (187, 161, 2)
    assert r.control.shape == (25, 22, 2)
    d = np.linalg.norm(r.field - t[:187, :161], axis=-1)[20:167, 20:141].mean()
    assert d < 0.3


def test_result_is_frozen_and_read_only():
    f, m, _ = synthetic_pair("astronaut", 4.0, 0)
    r = register(f, m, iterations=1)
    assert isinstance(r, Registration)
    with pytest.raises(AttributeError):
        r.spacing = 4
    with pytest.raises(ValueError):
        r.field[0, 0, 0] = 1.0
    assert r.iterations <= 3 and r.spacing == 8


def test_iteration_schedule():
    assert default_iterations(3) == (8, 4, 3)
    assert default_iterations(1) == (3,)
    assert default_iterations(4) == (8, 8, 4, 3)
    f, m, _ = synthetic_pair("astronaut", 4.0, 0)
    assert register(f, m, iterations=0).iterations == 0
    assert register(f, m, iterations=(2, 1, 1), tol=0.0).iterations <= 4


@pytest.mark.parametrize("name", FACES)
def test_convergence_stop_matches_fixed_count(name):
    """Stopping the finest level once a step gains less than 3 % (the fit's default) gives the field
    of the full count to within 0.01 px mean and 0.3 px worst (inner region; measured 0.003 and
    0.16) and the same accuracy, in fewer iterations; on known warps of 8 px peak, seeded."""
    f, m, t = synthetic_pair(name, 8.0, 2)
    its = (8, 4, 6)  # a finest count the stop can cut short
    fixed = register(f, m, iterations=its, tol=0.0)
    stop = register(f, m, iterations=its, tol=0.0, rtol=(0.0, 0.0, 0.03))
    assert stop.iterations < fixed.iterations
    d = np.linalg.norm(stop.field - fixed.field, axis=-1)[CENTRAL, CENTRAL]
    assert d.mean() < 0.01 and d.max() < 0.3, (d.mean(), d.max())
    assert epe(stop.field, t) < 0.12
    # an rtol too large stops after one step and must show: that is what the bound above measures
    one = register(f, m, iterations=its, tol=0.0, rtol=(0.0, 0.0, 0.99))
    assert one.iterations == fixed.iterations - its[-1] + 1


def test_rtol_validation():
    f, m, _ = synthetic_pair("astronaut", 4.0, 0)
    for bad, msg in ((1.0, "rtol must be"), (-0.1, "rtol must be"), ((0.1, 0.1), "one value per level"),
                     (float("nan"), "rtol must be"), (True, "rtol must be")):
        with pytest.raises(ValueError, match=msg):
            register(f, m, rtol=bad)


# ---------------------------------------------------------------------------
# Solver pieces


def _basis(h, w, s):
    """Explicit (h*w, gy*gx) bilinear basis, vertex (i, j) at column i*gx + j."""
    g = S.make_grid(h, w, s)
    return np.kron(S._interp_matrix(h, s, g.gy), S._interp_matrix(w, s, g.gx)), g


@pytest.mark.parametrize("shape", [(37, 45), (45, 37), (24, 24)])
def test_band_assembly_matches_explicit_jacobian(shape):
    """Band-stored normal equations == J^T W J + lambda L built from a dense basis,
    and the LAPACK band solve == scipy.sparse.linalg.spsolve."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    from scipy.linalg import lapack

    h, w = shape
    rng = np.random.default_rng(3)
    fixed = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 1.5)
    moving = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 1.5)
    weight = rng.random((h, w)).astype(np.float32)
    b, g = _basis(h, w, 8)
    d = S.level_data(fixed, moving, weight, "intensity")
    control = rng.normal(0, 0.5, (g.gy, g.gx, 2))
    a_sparse, rhs = S.normal_equations(g, d, control, 2.0)

    warped, r, _, inside = S.warp(g, d, control)
    wm = (d.weight * inside).ravel().astype(np.float64)
    jx = 0.5 * (d.fixed_gx[..., 0] + warped[..., 1]).ravel()
    jy = 0.5 * (d.fixed_gy[..., 0] + warped[..., 2]).ravel()
    nv = g.gy * g.gx
    jac = np.zeros((h * w, 2 * nv))
    jac[:, 0::2] = jx[:, None] * b
    jac[:, 1::2] = jy[:, None] * b
    perm = np.concatenate([2 * g.order[:, None], 2 * g.order[:, None] + 1], axis=1).ravel()
    jac = jac[:, perm]  # into the solver's unknown order
    a_dense = jac.T @ (wm[:, None] * jac) + 2.0 * g.bend.toarray()
    np.testing.assert_allclose(a_sparse.toarray(), a_dense, rtol=1e-4, atol=1e-6 * np.abs(a_dense).max())
    grad = jac.T @ (wm * r[..., 0].ravel()) + 2.0 * (g.bend @ S.to_vector(g, control))
    np.testing.assert_allclose(rhs, grad, rtol=1e-4, atol=1e-6 * np.abs(grad).max())

    a_damped = a_sparse + sp.identity(g.n, format="csr") * 1e-3 * a_sparse.diagonal().mean()
    x_sparse = spla.spsolve(a_damped.tocsc(), -rhs)
    band = np.zeros((g.kd + 1, g.n))
    coo = a_damped.tocoo()
    low = coo.row >= coo.col
    band[coo.row[low] - coo.col[low], coo.col[low]] = coo.data[low]
    _, x_band, info = lapack.dpbsv(band, -rhs, lower=1)
    assert info == 0
    np.testing.assert_allclose(x_band, x_sparse, rtol=1e-6, atol=1e-9 * np.abs(x_sparse).max())


def test_thin_plate_leaves_affine_free():
    g = S.make_grid(64, 80, 8)
    yy, xx = np.mgrid[0 : g.gy, 0 : g.gx] * 8.0
    affine = np.dstack([0.03 * xx - 0.02 * yy + 1.5, 0.01 * xx + 0.04 * yy - 2.0])
    u = S.to_vector(g, affine)
    assert abs(u @ (g.bend @ u)) < 1e-9
    bumpy = affine.copy()
    bumpy[3, 4, 0] += 1.0
    v = S.to_vector(g, bumpy)
    assert v @ (g.bend @ v) > 1e-3


def test_upsampled_control_is_the_same_field():
    rng = np.random.default_rng(5)
    coarse = S.make_grid(50, 43, 8)
    fine = S.make_grid(100, 85, 8)
    c = rng.normal(0, 1, (coarse.gy, coarse.gx, 2))
    fc = S.dense_field(coarse, c)
    ff = S.dense_field(fine, S.upsample_control(c, fine))
    # fine pixel 2i sits on coarse pixel i; displacements double
    np.testing.assert_allclose(ff[::2, ::2], 2.0 * fc, atol=1e-5)


def test_dense_field_is_bilinear_in_the_vertices():
    rng = np.random.default_rng(6)
    b, g = _basis(30, 41, 8)
    c = rng.normal(0, 1, (g.gy, g.gx, 2))
    f = S.dense_field(g, c)
    np.testing.assert_allclose(f[..., 0].ravel(), b @ c[..., 0].ravel(), atol=1e-5)
    np.testing.assert_allclose(f[..., 1].ravel(), b @ c[..., 1].ravel(), atol=1e-5)
    # on a vertex the field is that vertex's displacement (rows 0..24, cols 0..40)
    np.testing.assert_allclose(f[::8, ::8], c[:4, :6], atol=1e-6)


def test_blas_threads_restored():
    controls = S._openblas_controls()
    before = [get() for get, _ in controls]
    with S.single_threaded_blas():
        assert all(get() == 1 for get, _ in controls)
        with S.single_threaded_blas():  # re-entrant
            assert all(get() == 1 for get, _ in controls)
        assert all(get() == 1 for get, _ in controls)
    assert [get() for get, _ in controls] == before


# ---------------------------------------------------------------------------
# sample_field


def test_sample_field_exact_on_linear_field():
    h, w = 50, 70
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    field = np.dstack([0.5 + 0.02 * xx - 0.03 * yy, -1.0 + 0.01 * xx + 0.04 * yy]).astype(np.float32)
    rng = np.random.default_rng(11)
    pts = np.column_stack([rng.uniform(0, w - 1, 200), rng.uniform(0, h - 1, 200)])
    pts = np.vstack([pts, [[0, 0], [w - 1, h - 1], [w - 1, 0], [13.0, 7.0]]])
    want = np.column_stack(
        [0.5 + 0.02 * pts[:, 0] - 0.03 * pts[:, 1], -1.0 + 0.01 * pts[:, 0] + 0.04 * pts[:, 1]]
    )
    got = sample_field(field, pts)
    assert got.shape == (len(pts), 2) and got.dtype == np.float32
    np.testing.assert_allclose(got, want, atol=1e-5)
    # index convention: at integer points it reads the array itself
    np.testing.assert_array_equal(sample_field(field, [[13.0, 7.0]])[0], field[7, 13])


def test_sample_field_clamps_outside():
    field = np.zeros((10, 12, 2), np.float32)
    field[..., 0] = np.arange(12)[None, :]
    field[..., 1] = np.arange(10)[:, None]
    got = sample_field(field, [[-5.0, -3.0], [40.0, 4.5], [3.25, 99.0]])
    np.testing.assert_allclose(got, [[0, 0], [11, 4.5], [3.25, 9]], atol=1e-6)


def test_sample_field_moves_points_with_registration():
    f, m, t = synthetic_pair("grace_hopper", 8.0, 0)
    r = register(f, m)
    pts = np.array([[60.0, 70.0], [140.5, 90.25], [100.0, 150.0]])
    np.testing.assert_allclose(sample_field(r.field, pts), sample_field(t, pts), atol=0.3)


@pytest.mark.parametrize(
    "field, points, match",
    [
        (np.zeros((4, 4)), np.zeros((1, 2)), r"field must have shape \(H, W, 2\)"),
        (np.zeros((4, 4, 3)), np.zeros((1, 2)), r"field must have shape \(H, W, 2\)"),
        (np.zeros((4, 4, 2)), np.zeros((2, 3)), r"points must have shape \(N, 2\)"),
        (np.zeros((4, 4, 2)), [[np.nan, 1.0]], "points contain NaN"),
    ],
)
def test_sample_field_validation(field, points, match):
    with pytest.raises(ValueError, match=match):
        sample_field(field, points)


# ---------------------------------------------------------------------------
# register validation

_IMG = np.zeros((64, 64), np.uint8)


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((np.zeros((64, 64, 3), np.uint8), _IMG), {}, r"fixed must be a 2D \(H, W\) grayscale array"),
        ((_IMG, np.zeros(64, np.uint8)), {}, r"moving must be a 2D \(H, W\) grayscale array"),
        ((_IMG, np.zeros((64, 63), np.uint8)), {}, "fixed and moving must have the same shape"),
        ((np.zeros((64, 64), np.int16), _IMG), {}, "fixed must be uint8 .* or float"),
        ((_IMG, np.zeros((64, 64), bool)), {}, "moving must be uint8 .* or float"),
        ((np.full((64, 64), np.nan), _IMG), {}, "fixed contains NaN or infinite"),
        ((_IMG, np.full((64, 64), np.inf, np.float32)), {}, "moving contains NaN or infinite"),
        ((np.zeros((20, 64), np.uint8), np.zeros((20, 64), np.uint8)), {}, r"too small .* at least 32 px"),
        ((_IMG, _IMG), {"levels": 4, "spacing": 16}, r"too small for spacing=16 and levels=4"),
        ((_IMG, _IMG), {"spacing": 1}, "spacing must be an integer >= 2"),
        ((_IMG, _IMG), {"spacing": 8.0}, "spacing must be an integer >= 2"),
        ((_IMG, _IMG), {"levels": 0}, "levels must be an integer >= 1"),
        ((_IMG, _IMG), {"iterations": -1}, "iterations must be >= 0"),
        ((_IMG, _IMG), {"iterations": (3, 3)}, "one count per level"),
        ((_IMG, _IMG), {"iterations": (3, 3, 2.5)}, "iterations must be integers"),
        ((_IMG, _IMG), {"iterations": "many"}, "iterations must be integers"),
        ((_IMG, _IMG), {"smoothness": -1.0}, "smoothness must be a finite number >= 0"),
        ((_IMG, _IMG), {"smoothness": float("nan")}, "smoothness must be a finite number >= 0"),
        ((_IMG, _IMG), {"tol": -0.1}, "tol must be a finite number >= 0"),
        ((_IMG, _IMG), {"data": "mutual_information"}, "data must be one of"),
        ((_IMG, _IMG), {"weight": np.ones((64, 32))}, r"weight must have the images' shape"),
        ((_IMG, _IMG), {"weight": -np.ones((64, 64))}, "weight must be finite and non-negative"),
        ((_IMG, _IMG), {"weight": np.full((64, 64), np.nan)}, "weight must be finite and non-negative"),
        ((_IMG, _IMG), {"weight": np.zeros((64, 64))}, "weight is zero everywhere"),
    ],
)
def test_register_validation(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        register(*args, **kwargs)


def test_register_arguments_are_keyword_only():
    with pytest.raises(TypeError):
        register(_IMG, _IMG, 8)  # type: ignore[misc]


def test_data_kinds_listed():
    assert DATA_KINDS == ("intensity", "gradient", "normalized")
