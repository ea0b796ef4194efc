import numpy as np
import pytest

from facemap.mapping.affine import AxisAffine
from facemap.mapping.crop import CropBox, feature_box
from facemap.warp import ThinPlateSpline, piecewise_affine_map


def test_axis_affine_exact_on_synthetic_features():
    rng = np.random.default_rng(1)
    src = rng.uniform(0, 500, (5, 2))
    true = AxisAffine(1.3, 0.8, -12.5, 40.25)
    est = AxisAffine.from_estimate(src, true(src))
    assert (est.sx, est.sy, est.tx, est.ty) == pytest.approx((1.3, 0.8, -12.5, 40.25), abs=1e-9)
    assert np.allclose(est.inverse()(est(src)), src)


def test_axis_affine_least_squares_with_noise_and_weights():
    rng = np.random.default_rng(2)
    src = rng.uniform(0, 500, (40, 2))
    true = AxisAffine(2.0, 1.5, 3.0, -4.0)
    dst = true(src) + rng.normal(0, 0.5, src.shape)
    est = AxisAffine.from_estimate(src, dst, weights=np.ones(40))
    assert est.sx == pytest.approx(2.0, abs=0.01) and est.ty == pytest.approx(-4.0, abs=1.0)


def test_axis_affine_errors():
    with pytest.raises(ValueError, match="spread in y"):
        AxisAffine.from_estimate(np.array([[0, 1], [2, 1]]), np.array([[0, 0], [1, 1]]))
    with pytest.raises(ValueError, match="at least 2"):
        AxisAffine.from_estimate(np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="positive"):
        AxisAffine(-1, 1, 0, 0)


def test_tps_interpolates_landmarks_and_reproduces_affine():
    rng = np.random.default_rng(3)
    src = rng.uniform(0, 200, (20, 2))
    A = np.array([[1.1, 0.2], [-0.1, 0.9]])
    dst = src @ A.T + [5, -3]
    tps = ThinPlateSpline.from_estimate(src, dst)
    q = rng.uniform(0, 200, (50, 2))
    assert np.allclose(tps(q), q @ A.T + [5, -3], atol=1e-6)
    bent = dst + rng.normal(0, 3, dst.shape)
    assert np.allclose(ThinPlateSpline.from_estimate(src, bent)(src), bent, atol=1e-6)


def test_piecewise_affine_map_identity_and_shift():
    nodes = np.array([[0, 0], [64, 0], [64, 64], [0, 64]], float)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    mx, my, inside = piecewise_affine_map(nodes + [3, 2], nodes, tris, (64, 64))
    yy, xx = np.mgrid[0:64, 0:64]
    assert inside[1:-1, 1:-1].all()
    assert np.allclose(mx[inside], xx[inside] + 3, atol=1e-4)
    assert np.allclose(my[inside], yy[inside] + 2, atol=1e-4)


def test_crop_box_round_trip_and_margin_scales_with_face():
    f = np.array([[100, 100], [200, 100], [100, 70], [200, 70], [150, 210]], float)
    b1 = feature_box(f)
    b2 = feature_box(f * 2)
    assert np.allclose(b1.from_crop(b1.to_crop(f)), f)
    # twice the face, twice the box: the margin is in face units
    assert (b2.x1 - b2.x0) == pytest.approx(2 * (b1.x1 - b1.x0))
    with pytest.raises(ValueError, match="empty"):
        CropBox(10, 10, 5, 20)


def test_thin_plate_spline_equals_scipys():
    """The numpy solve is the system scipy's RBFInterpolator solves (same kernel, affine part, smoothing)."""
    from scipy.interpolate import RBFInterpolator

    from facemap.warp import ThinPlateSpline

    rng = np.random.default_rng(7)
    src = rng.uniform(0, 500, (68, 2))
    dst = src + rng.normal(0, 5, (68, 2))
    q = rng.uniform(-50, 550, (2000, 2))
    for s in (0.0, 1e-3, 1.0):
        ref = q + RBFInterpolator(src, dst - src, kernel="thin_plate_spline", smoothing=s)(q)
        np.testing.assert_allclose(ThinPlateSpline.from_estimate(src, dst, smoothing=s)(q), ref, atol=1e-6)
    # interpolates exactly without smoothing
    np.testing.assert_allclose(ThinPlateSpline.from_estimate(src, dst)(src), dst, atol=1e-8)


def _closed_lips_maps():
    """(back, box): the fit's target -> reference thin-plate map for a face with its lips pressed shut.

    The target is the bundled reference's 68 landmarks, scaled 1.3x, turned 5 degrees, with each
    inner-lip point of the upper lip (61-63) 0.3 px from its partner on the lower lip (67-65):
    the sharpest bend the fit's map meets (the corpus's closed-lip faces).
    """
    from facemap.mapping.features import features_from_ibug68
    from facemap.mapping.fitting import load_reference

    ref = load_reference().wireframe.ibug_points().astype(np.float64)
    a = np.radians(5.0)
    rot = 1.3 * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    tgt = ref @ rot.T + [40.0, -20.0]
    for up, lo in ((61, 67), (62, 66), (63, 65)):
        mid = (tgt[up] + tgt[lo]) / 2
        tgt[up], tgt[lo] = mid - [0, 0.15], mid + [0, 0.15]
    back = ThinPlateSpline.from_estimate(tgt, ref, smoothing=1e-3)
    return back, feature_box(features_from_ibug68(tgt))


def test_tps_map32_within_a_tenth_of_a_pixel_of_float64():
    """The crop's dense map (float32, :meth:`ThinPlateSpline.map32`) against the float64 evaluation:
    under 0.02 px at every crop pixel (0.003 px measured), also where closed lips bend the map sharply
    (all in float32 that was 0.37 px off)."""
    from facemap.mapping.fitting import _dense_map

    back, box = _closed_lips_maps()
    full = back(box.pixel_centres())
    dense = _dense_map(back, box)
    assert dense.shape == (box.size, box.size, 2) and dense.dtype == np.float32
    err = np.linalg.norm(dense - full, axis=2)
    assert err.max() < 0.02, err.max()
    # the bend is real: the map's step between neighbouring crop pixels varies several-fold here
    step = np.linalg.norm(np.diff(full, axis=0), axis=2)
    assert step.max() > 3 * np.median(step)
    rng = np.random.default_rng(11)
    q = rng.uniform([box.x0, box.y0], [box.x1, box.y1], (5000, 2))  # off the pixel grid
    assert np.abs(back.map32(q) - back(q)).max() < 0.02


def test_tps_grid32_is_the_map_of_the_grid_points():
    """:meth:`ThinPlateSpline.grid32` on a non-square grid (so that rows and columns cannot be swapped
    unseen): ``out[i, j]`` is the float64 map of ``(xs[j], ys[i])`` within 0.02 px, next to closed lips."""
    back, box = _closed_lips_maps()
    xs = np.linspace(box.x0, box.x1, 37)
    ys = np.linspace(box.y0, box.y1, 23)
    g = back.grid32(xs, ys)
    assert g.shape == (23, 37, 2) and g.dtype == np.float32
    pts = np.stack(np.meshgrid(xs, ys), axis=-1)
    assert np.abs(g - back(pts)).max() < 0.02
    with pytest.raises(ValueError, match="1-D"):
        back.grid32(pts, ys)


def test_tps_call_keeps_leading_shape_and_rejects_bad_points():
    back, box = _closed_lips_maps()
    pts = box.pixel_centres()[:3, :4]
    assert back(pts).shape == (3, 4, 2) and back.map32(pts).shape == (3, 4, 2)
    np.testing.assert_allclose(back(pts).reshape(-1, 2), back(pts.reshape(-1, 2)), atol=1e-9)
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        back(np.zeros((4, 3)))
