"""The learned backend: BlazeFace + Face Mesh through OpenCV DNN, and the 468 -> 68 table.

Tests that need the MediaPipe models FAIL (not skip) with the ModelsMissing
message when they are absent: run ``python scripts/fetch_models.py`` first
(CI does).  Only the accuracy test skips, and only when the development
faces (``tests/data``) are not there.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import shutil
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from facemap.mapping import detect_mesh as dm
from facemap.mapping import mesh_ibug, models
from facemap.errors import FacemapError, NoFaceFound
from facemap.mapping.mesh_ibug import IBUG68_MIRROR, MESH_GROUPS, MESH_MIRROR, MESH_TO_IBUG68, ibug68_from_mesh
from facemap.mapping.models import MODEL_FILES, ModelsMissing, model_path

ROOT = Path(__file__).resolve().parents[1]
FACES = ROOT / "tests" / "data"

# Measured on the six development faces with this table (see the module
# docstring of facemap.mapping.mesh_ibug); the limits leave a margin for OpenCV/CPU
# numerical differences, not for a worse table.
#   face                 NME-68   NME-inner-51
#   biden.jpg            0.0357   0.0264
#   obama.jpg            0.0395   0.0343
#   obama2.jpg           0.0406   0.0296
#   biden2.jpg           0.0439   0.0366
#   skimage:astronaut    0.0372   0.0307
#   grace_hopper         0.0590   0.0380
#   mean                 0.0427   0.0326
NME51_MAX_PER_FACE = 0.042
NME51_MAX_MEAN = 0.036
NME68_MAX_PER_FACE = 0.065
NME68_MAX_MEAN = 0.047


def require_models() -> None:
    """Fail the calling test with the how-to-fetch message if the models are not installed."""
    problem = None
    try:
        for name in MODEL_FILES:
            model_path(name)
    except ModelsMissing as exc:
        problem = str(exc)
    if problem is not None:
        pytest.fail(problem, pytrace=False)


def astronaut_bgr() -> np.ndarray:
    import skimage.data

    return cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)


def hopper_bgr() -> np.ndarray:
    import matplotlib.cbook

    with matplotlib.cbook.get_sample_data("grace_hopper.jpg") as f:
        data = np.frombuffer(f.read(), np.uint8)
    return cv2.imdecode(data, cv2.IMREAD_COLOR)


def nme(pred: np.ndarray, ref: np.ndarray, sel=slice(None)) -> float:
    """Mean point distance over `sel`, divided by the outer-eye-corner distance (36-45)."""
    iod = np.linalg.norm(ref[36] - ref[45])
    return float(np.linalg.norm(pred[sel] - ref[sel], axis=1).mean() / iod)


# ---------------------------------------------------------------------------
# models and fetching


def test_models_load_and_run_through_opencv_dnn():
    require_models()
    det = dm._nets._net("face_detection_short_range")
    mesh = dm._nets._net("face_landmark")
    assert isinstance(det, cv2.dnn.Net) and isinstance(mesh, cv2.dnn.Net)
    assert dm._nets._net("face_landmark") is mesh  # loaded once, cached
    rng = np.random.default_rng(0)
    outs = dm._nets._run("face_detection_short_range", rng.uniform(-1, 1, (1, 3, 128, 128)).astype(np.float32))
    assert sorted(o.shape for o in outs) == [(1, 896, 1), (1, 896, 16)]
    outs = dm._nets._run("face_landmark", rng.uniform(0, 1, (1, 3, 192, 192)).astype(np.float32))
    assert sorted(o.size for o in outs) == [1, 468 * 3]


def test_anchor_grid_matches_the_896_outputs():
    a = dm.blazeface._ANCHORS
    assert a.shape == (896, 2)
    # 16x16 cells x 2 anchors at stride 8, then 8x8 cells x 6 anchors at stride 16
    assert np.allclose(a[0], [0.5 / 16, 0.5 / 16]) and np.allclose(a[1], a[0])
    assert np.allclose(a[512], [0.5 / 8, 0.5 / 8]) and np.allclose(a[512:518], a[512])
    assert np.all((a > 0) & (a < 1))


def test_missing_models_raise_with_how_to_fetch(monkeypatch, tmp_path):
    monkeypatch.setenv("FACEMAP_MODELS", str(tmp_path))
    monkeypatch.setattr(dm._nets, "_NETS", {})  # force a fresh load from the empty folder
    with pytest.raises(ModelsMissing) as info:
        model_path("face_landmark")
    msg = str(info.value)
    assert "python scripts/fetch_models.py" in msg and str(tmp_path) in msg
    assert isinstance(info.value, RuntimeError) and isinstance(info.value, FacemapError)
    with pytest.raises(ModelsMissing, match="fetch_models.py"):
        dm.detect_mesh(np.zeros((64, 64, 3), np.uint8))
    # A file with the right name but other bytes is refused too.
    (tmp_path / MODEL_FILES["face_landmark"][0]).write_bytes(b"not a model")
    with pytest.raises(ModelsMissing, match="not the expected file"):
        model_path("face_landmark")
    with pytest.raises(ValueError):
        model_path("no_such_model")


def _fetch_module():
    spec = importlib.util.spec_from_file_location("fetch_models", ROOT / "scripts" / "fetch_models.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fetch_is_idempotent_and_refuses_wrong_bytes(tmp_path, capsys):
    require_models()
    fm = _fetch_module()
    assert callable(fm.main)
    # Already installed: nothing is downloaded or rewritten.
    dest = tmp_path / "ok"
    dest.mkdir()
    for name, (filename, _) in MODEL_FILES.items():
        shutil.copy(model_path(name), dest / filename)
    (dest / "LICENSE").write_text("x")
    (dest / "NOTICE").write_text("x")
    assert fm.main(["--dest", str(dest)]) == 0
    assert "already present" in capsys.readouterr().out
    # A wheel whose members have other bytes: error, exit 1, nothing written.
    wheel = tmp_path / f"mediapipe-{models.MEDIAPIPE_VERSION}-fake.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        for member in models.WHEEL_MEMBERS.values():
            z.writestr(member, b"tampered")
        z.writestr(models.LICENSE_MEMBER, "Apache")
    bad = tmp_path / "bad"
    assert fm.main(["--dest", str(bad), "--wheel", str(wheel)]) == 1
    err = capsys.readouterr().err
    assert "SHA-256" in err and hashlib.sha256(b"tampered").hexdigest() in err
    assert not any(p.suffix == ".tflite" for p in bad.iterdir())


# ---------------------------------------------------------------------------
# the correspondence


def test_correspondence_covers_68_points_with_valid_vertices():
    assert len(MESH_TO_IBUG68) == 68
    idx, w = mesh_ibug.ibug68_weights()
    assert idx.shape == w.shape == (68, 2)
    assert np.all((idx >= 0) & (idx < 468))
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1.0)
    # Every blend mixes at most a few distinct vertices, each with real weight.
    for e in MESH_TO_IBUG68:
        if not isinstance(e, int):
            assert 2 <= len(e) <= 3 and len({v for v, _ in e}) == len(e)
            assert all(0.1 <= wt <= 0.9 for _, wt in e)
    for name, chain in MESH_GROUPS.items():
        assert all(0 <= v < 468 for v in chain), name
    # Fixed anatomical anchors: eye corners, mouth corners, chin, nose tip.
    assert [MESH_TO_IBUG68[i] for i in (36, 39, 42, 45, 48, 54, 8, 30)] == [33, 133, 362, 263, 61, 291, 152, 4]


def test_correspondence_is_left_right_symmetric():
    idx, w = mesh_ibug.ibug68_weights()
    assert sorted(IBUG68_MIRROR) == list(range(68))
    for i in range(68):
        j = IBUG68_MIRROR[i]
        mine = {(MESH_MIRROR[v], round(x, 6)) for v, x in zip(idx[i], w[i]) if x > 0}
        theirs = {(v, round(x, 6)) for v, x in zip(idx[j], w[j]) if x > 0}
        assert mine == theirs, (i, j)


def test_ibug68_from_mesh_weights_and_errors():
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 100, (468, 2))
    out = ibug68_from_mesh(p)
    assert out.shape == (68, 2) and out.dtype == np.float32
    assert np.allclose(out[36], p[33]) and np.allclose(out[17], (p[70] + p[46]) / 2)
    assert ibug68_from_mesh(rng.uniform(0, 1, (468, 3))).shape == (68, 3)
    with pytest.raises(ValueError):
        ibug68_from_mesh(p[:400])
    bad = p.copy()
    bad[5] = np.nan
    with pytest.raises(ValueError):
        ibug68_from_mesh(bad)


# ---------------------------------------------------------------------------
# detection and mesh on real faces


def test_mesh_on_astronaut():
    require_models()
    img = astronaut_bgr()
    faces = dm.detect_faces(img)
    assert len(faces) == 1 and faces[0].score > 0.8
    x, y, w, h = faces[0].box
    assert 150 < x < 210 and 50 < y < 110 and 70 < w < 120
    r = dm.detect_mesh(img)
    assert r.points.shape == (468, 2) and r.points.dtype == np.float32
    assert r.z.shape == (468,) and r.ibug68.shape == (68, 2)
    assert r.n_faces == 1 and r.score > 0.9
    assert not r.points.flags.writeable
    with pytest.raises(AttributeError):
        r.score = 0.0  # frozen
    # Image conventions: vertex 33 (iBUG 36) is on the image's left, the chin
    # below the nose, and the nose tip is the nearest vertex to the camera.
    assert r.points[33, 0] < r.points[263, 0]
    assert r.points[152, 1] > r.points[4, 1] > r.points[168, 1]
    assert int(np.argmin(r.z)) in (1, 4, 5, 19, 44, 274)
    # The re-crop moves points by well under a tenth of the eye distance.
    r1 = dm.detect_mesh(img, recrop=False)
    iod = np.linalg.norm(r.points[33] - r.points[263])
    assert np.linalg.norm(r1.points - r.points, axis=1).mean() < 0.1 * iod


@pytest.mark.parametrize("angle", [20.0, -20.0])
def test_mesh_rotates_with_the_face(angle):
    """In-plane rotation by 20 degrees about the face centre moves every
    vertex with it: mean error < 0.015 and max < 0.05 of the eye distance
    (about 0.9 and 3 pixels here; measured 0.2-0.4 and 0.5-1.3 pixels)."""
    require_models()
    img = astronaut_bgr()
    ref = dm.detect_mesh(img)
    c = ref.points.mean(axis=0)
    # OpenCV's rotation uses pixel-centre coordinates, facemap pixel corners.
    m = cv2.getRotationMatrix2D((float(c[0]) - 0.5, float(c[1]) - 0.5), angle, 1.0)
    rot = cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REFLECT)
    got = dm.detect_mesh(rot)
    want = (ref.points - 0.5) @ m[:, :2].T + m[:, 2] + 0.5
    iod = np.linalg.norm(ref.points[33] - ref.points[263])
    err = np.linalg.norm(got.points - want, axis=1)
    assert err.mean() < 0.015 * iod, (err.mean(), iod)
    assert err.max() < 0.05 * iod, (err.max(), iod)


def test_blank_and_noise_images_have_no_face():
    require_models()
    for img in (np.zeros((240, 320, 3), np.uint8), np.full((200, 200, 3), 255, np.uint8),
                np.random.default_rng(2).integers(0, 256, (256, 256, 3), dtype=np.uint8)):
        with pytest.raises(NoFaceFound):
            dm.detect_mesh(img)
        assert dm.detect_faces(img) == []


def test_small_face_found_by_the_window_pass():
    require_models()
    img = astronaut_bgr()
    big = np.full((1280, 1280, 3), 128, np.uint8)  # face is ~7 % of the side
    big[:512, :512] = img
    r = dm.detect_mesh(big)
    r0 = dm.detect_mesh(img)
    iod = np.linalg.norm(r0.points[33] - r0.points[263])
    assert np.linalg.norm(r.points - r0.points, axis=1).mean() < 0.03 * iod


def test_bad_arguments_raise_value_error():
    require_models()
    with pytest.raises(ValueError):
        dm.detect_mesh([[0, 0, 0]])
    with pytest.raises(ValueError):
        dm.detect_mesh(np.zeros((64, 64, 3), np.float32))
    with pytest.raises(ValueError):
        dm.detect_faces(np.zeros((64, 64, 4), np.uint8))
    with pytest.raises(ValueError):
        dm.detect_faces(np.zeros((4, 64, 3), np.uint8))
    with pytest.raises(ValueError):
        dm.detect_faces(np.zeros((64, 64, 3), np.uint8), min_score=1.5)


def test_nme_against_dlib_on_the_development_faces():
    """NME (mean distance / outer-eye-corner distance) of ibug68_from_mesh
    against dlib's predictions, over all 68 points and the inner 51 (17-67)."""
    require_models()
    f = FACES / "dlib68.json"
    if not f.exists():
        pytest.skip(f"test data missing: development faces not found at {FACES}")
    ref = json.loads(f.read_text())
    rows = []
    for key, v in ref.items():
        if key == "skimage:astronaut":
            img = astronaut_bgr()
        elif key == "matplotlib:grace_hopper":
            img = hopper_bgr()
        else:
            img = cv2.imread(str(FACES / key))
        assert img is not None, key
        g = np.asarray(v["ibug68"], dtype=np.float64)
        r = dm.detect_mesh(img)
        rows.append((key, nme(r.ibug68, g), nme(r.ibug68, g, slice(17, 68))))
    table = "\n".join(f"{k:26s} NME68 {a:.4f}  inner51 {b:.4f}" for k, a, b in rows)
    assert len(rows) == 6, table
    n68 = np.array([a for _, a, _ in rows])
    n51 = np.array([b for _, _, b in rows])
    assert np.all(n51 < NME51_MAX_PER_FACE), table
    assert n51.mean() < NME51_MAX_MEAN, table
    assert np.all(n68 < NME68_MAX_PER_FACE), table
    assert n68.mean() < NME68_MAX_MEAN, table
