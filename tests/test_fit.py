"""The mapping measured on real people, and its behaviour on bad input.

NME = mean point distance / outer-eye-corner distance, against dlib-predicted
landmarks of ../shared/faces (a silver standard whose own noise is about
0.03).  Measured with the default (mesh + landmarks + registration), see
bench/fit.py: mean 0.043 over 68 points, 0.033 over the inner 51, worst face
0.059 / 0.038.  The classic patent path (Haar cascades + projections + affine +
registration) measured 0.097 / 0.066 (0.111 / 0.082 without registration).
"""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from facemap.errors import FeatureError, NoFaceFound
from facemap.mapping.features import nme
from facemap.mapping.fitting import FitConfig, fit
from facemap.store.fitfile import load_fit
from facemap.wireframe import validate

from _faces import ROOT, astronaut_bgr, shared_faces


@pytest.fixture(scope="module")
def faces():
    return shared_faces()


def test_default_fit_nme_on_six_faces(faces):
    n68, n51 = [], []
    for name, img, truth in faces:
        f = fit(img)
        assert f.detector == "mesh" and f.init == "landmarks" and f.registered
        assert validate(f.wireframe) == [], name
        n68.append(nme(f.ibug68, truth))
        n51.append(nme(f.ibug68, truth, slice(17, 68)))
    assert np.mean(n68) < 0.05, n68
    assert np.mean(n51) < 0.038, n51
    assert max(n51) < 0.045, n51


def test_patent_path_classic_affine_registration(faces):
    cfg = FitConfig(detector="classic", init="affine", register=True)
    errs, unregistered = [], []
    for _name, img, truth in faces:
        f = fit(img, config=cfg)
        assert f.detector == "classic" and f.init == "affine"
        assert f.residual_after < f.residual_before
        errs.append(nme(f.ibug68, truth, slice(17, 68)))
        unregistered.append(nme(fit(img, detector="classic", register=False).ibug68, truth, slice(17, 68)))
    assert np.mean(errs) < 0.08, errs
    assert np.mean(errs) < np.mean(unregistered) - 0.005, (errs, unregistered)


def test_registration_improves_affine_placement(faces):
    """Registration against the composite moves the patent's affine placement towards the truth.

    Measured (bench/fit.py): inner-51 NME 0.065 -> 0.059 with the bundled
    composite, 0.067 -> 0.051 with leave-person-out composites.
    """
    before, after = [], []
    for _name, img, truth in faces:
        before.append(nme(fit(img, detector="mesh", init="affine", register=False).ibug68, truth, slice(17, 68)))
        after.append(nme(fit(img, detector="mesh", init="affine", register=True).ibug68, truth, slice(17, 68)))
    assert np.mean(after) < np.mean(before) - 0.003, (before, after)


def test_convergence_stop_keeps_the_fixed_count_nodes(faces):
    """The default fit stops its finest registration level on convergence (FitConfig.rtol = 0.03);
    against the full fixed count (rtol=0) every node lies within 0.01 eye distances (measured
    at most 0.0033 on the corpus and these faces) and the landmarks' NME is the same."""
    for name, img, truth in faces:
        a, b = fit(img), fit(img, rtol=0.0)
        iod = np.linalg.norm(b.ibug68[45] - b.ibug68[36])
        d = np.linalg.norm(a.nodes - b.nodes, axis=1) / iod
        assert d.max() < 0.01, (name, d.max())
        assert abs(nme(a.ibug68, truth) - nme(b.ibug68, truth)) < 1e-3, name
        assert a.residual_after < a.residual_before


def test_fit_agrees_through_known_transform():
    img = astronaut_bgr()
    ang, s, t = np.radians(6.0), 0.85, np.array([40.0, -25.0])
    c, si = np.cos(ang) * s, np.sin(ang) * s
    M = np.array([[c, -si, t[0]], [si, c, t[1]]])
    # facemap pixel coords are remap coords + 0.5; build the warp in facemap coords
    Mf = M.copy()
    Mf[:, 2] += M[:, :2] @ [0.5, 0.5] - [0.5, 0.5]
    warped = cv2.warpAffine(img, Mf, (512, 512), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    a = fit(img)
    b = fit(warped)
    face = np.setdiff1d(np.arange(a.wireframe.n_nodes),
                        np.concatenate([a.wireframe.group("border"), a.wireframe.group("margin")]))
    expect = a.nodes[face] @ M[:, :2].T + M[:, 2]
    iod = np.linalg.norm(b.ibug68[45] - b.ibug68[36])
    err = np.linalg.norm(b.nodes[face] - expect, axis=1) / iod
    assert err.mean() < 0.02, err.mean()
    assert np.percentile(err, 95) < 0.05


def test_no_face_raises():
    rng = np.random.default_rng(0)
    with pytest.raises(NoFaceFound, match="no .*face"):
        fit(np.full((300, 300, 3), 128, np.uint8))
    with pytest.raises(NoFaceFound):
        fit(rng.integers(0, 256, (300, 400, 3), dtype=np.uint8))
    with pytest.raises(NoFaceFound):
        fit(np.full((300, 300, 3), 128, np.uint8), detector="classic")


def test_fit_runs_opencv_single_threaded_and_puts_the_count_back():
    """A fit holds OpenCV at one thread (its pool costs more than it gains on the fit's small images)
    and restores the caller's count afterwards, also when the fit raises; the fit is the same as with
    OpenCV's pool (bit-identical nodes).  On Linux the heap thresholds are fixed once
    (:mod:`facemap.mapping._runtime`)."""
    from facemap.mapping import _runtime
    from facemap.mapping.detect_mesh import _nets, blazeface, facemesh

    img = astronaut_bgr()
    seen = []
    run = _nets._run

    def spy(name, blob):
        seen.append(cv2.getNumThreads())
        return run(name, blob)

    before = cv2.getNumThreads()
    cv2.setNumThreads(2)
    try:
        blazeface._run = facemesh._run = spy
        a = fit(img)
        assert seen and set(seen) == {1}
        assert cv2.getNumThreads() == 2
        with pytest.raises(NoFaceFound):
            fit(np.full((300, 300, 3), 128, np.uint8))
        assert cv2.getNumThreads() == 2
        with _runtime.single_threaded_cv():
            with _runtime.single_threaded_cv():  # re-entrant
                assert cv2.getNumThreads() == 1
            assert cv2.getNumThreads() == 1
        assert cv2.getNumThreads() == 2
    finally:
        blazeface._run = facemesh._run = run
        cv2.setNumThreads(before)
    # the same fit outside the context, OpenCV's pool in use
    from facemap.mapping.fitting import _fit, load_reference

    b = _fit(img, FitConfig(), load_reference(), 0)
    np.testing.assert_array_equal(a.nodes, b.nodes)
    if sys.platform.startswith("linux"):  # glibc's heap thresholds were fixed by the first fit
        assert _runtime.keep_heap() and _runtime._HEAP_SET == [True]


def test_several_faces_takes_largest_and_says_so():
    a = astronaut_bgr()[0:300, 80:380]
    small = cv2.resize(a, (240, 240), interpolation=cv2.INTER_AREA)
    canvas = np.full((320, 580, 3), 200, np.uint8)
    canvas[10:310, 0:300] = a
    canvas[40:280, 320:560] = small
    f = fit(canvas)
    assert any("2 faces found; using the largest" in n for n in f.notes), f.notes
    alone = np.full_like(canvas, 200)
    alone[10:310, 0:300] = a
    ref = fit(alone)
    assert np.abs(f.ibug68 - ref.ibug68).max() < 1.0


@pytest.mark.parametrize("change, msg", [
    ({4: (150, 60)}, "mouth lies"),         # mouth above the eyes
    ({1: (101, 100)}, "coincide"),          # both eyes in one place
    ({1: (180, 190)}, "tilted"),            # eye line at 40 degrees
    ({2: (100, 140)}, "brow lies"),         # brow below its eye
    ({4: (260, 200)}, "midline"),           # mouth far to one side
])
def test_features_contradicting_face_geometry(change, msg):
    from facemap.mapping.features import check_face_geometry

    good = np.array([[100, 100], [200, 100], [100, 70], [200, 70], [150, 210]], float)
    check_face_geometry(good)
    bad = good.copy()
    for k, v in change.items():
        bad[k] = v
    with pytest.raises(FeatureError, match=msg):
        check_face_geometry(bad)


def test_config_validation():
    with pytest.raises(ValueError, match="detector"):
        FitConfig(detector="dlib")
    with pytest.raises(ValueError, match="spacing"):
        FitConfig(spacing=0)
    with pytest.raises(ValueError, match="rtol"):
        FitConfig(rtol=1.0)
    with pytest.raises(ValueError, match="needs 68 landmarks"):
        fit(astronaut_bgr(), detector="classic", init="landmarks")


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "facemap", *args], capture_output=True, text=True, cwd=ROOT, **kw)


def test_cli_fit_writes_json_and_overlay(tmp_path):
    out, ov = tmp_path / "fit.json", tmp_path / "ov.png"
    r = _cli("fit", str(ROOT / "assets" / "faces" / "astronaut.jpg"), "-o", str(out), "--overlay", str(ov))
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    for k in ("width", "height", "nodes", "triangles", "groups", "ibug68", "timings_ms"):
        assert k in d
    assert (d["width"], d["height"]) == (512, 512)
    assert np.asarray(d["ibug68"]).shape == (68, 2)
    assert set(d["timings_ms"]) >= {"detect", "init", "crop", "register", "apply", "total"}
    f = load_fit(out)
    assert np.allclose(f.ibug68, np.asarray(d["ibug68"]), atol=1e-3)
    overlay = cv2.imread(str(ov))
    assert overlay.shape == (512, 512, 3)
    photo = cv2.imread(str(ROOT / "assets" / "faces" / "astronaut.jpg"))
    assert np.abs(overlay.astype(int) - photo).mean() > 2  # lines were drawn


def test_cli_bad_inputs_exit_nonzero_and_write_nothing(tmp_path):
    out = tmp_path / "fit.json"
    (tmp_path / "text.jpg").write_text("not an image")
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((200, 200, 3), 90, np.uint8))
    for photo, msg in ((tmp_path / "none.jpg", "no such file"), (tmp_path / "text.jpg", "not an image"),
                       (tmp_path / "blank.png", "no face found")):
        r = _cli("fit", str(photo), "-o", str(out))
        assert r.returncode != 0
        assert msg in r.stderr and r.stderr.count("error:") == 1, r.stderr
        assert "Traceback" not in r.stderr
        assert not out.exists()
    assert list(tmp_path.glob(".fit-*")) == []
