import json
import subprocess
import sys

import cv2
import numpy as np

from facemap.mapping.composite import build_composite
from facemap.mapping.features import features_from_ibug68
from facemap.mapping.fitting import load_reference
from facemap.wireframe import load_wireframe, validate

from _faces import ROOT, astronaut_bgr, hopper_bgr


def test_composite_is_the_mean_shape_and_symmetric_with_mirrors():
    c = build_composite([astronaut_bgr(), hopper_bgr()], names=["a", "h"], mirror=True)
    assert c.image.shape == (512, 512, 3)
    assert c.sources == ("a", "a (mirrored)", "h", "h (mirrored)")
    assert validate(c.wireframe) == []
    # mirrored copies make the mean shape left-right symmetric about the eyes' midline
    p = c.wireframe.ibug_points()
    f = features_from_ibug68(p)
    mid = 0.5 * (f[0, 0] + f[1, 0])
    iod = np.linalg.norm(f[1] - f[0])
    assert abs((f[0, 0] + f[1, 0]) / 2 - mid) < 1e-6
    assert abs((mid - f[0, 0]) - (f[1, 0] - mid)) < 0.01 * iod
    assert abs(f[0, 1] - f[1, 1]) < 0.01 * iod
    # and the face in the image is nearly symmetric too (mirror about the eyes' midline)
    M = np.float32([[-1, 0, 2 * mid - 1], [0, 1, 0]])  # x -> 2 mid - x, in remap pixel coordinates
    mirrored = cv2.warpAffine(c.image, M, (512, 512), flags=cv2.INTER_LINEAR)
    face = np.zeros((512, 512), np.uint8)
    cv2.fillPoly(face, [c.wireframe.nodes[c.wireframe.group("face_outline")].astype(np.int32)], 1)
    diff = np.abs(c.image.astype(int) - mirrored.astype(int))[face.astype(bool)]
    assert diff.mean() < 6, diff.mean()  # measured 4.6 (the detector is not exactly mirror-symmetric)


def test_bundled_reference_matches_its_script():
    ref = load_reference()
    c = build_composite([astronaut_bgr(), hopper_bgr()], mirror=True)
    assert np.abs(ref.wireframe.nodes - c.wireframe.nodes).max() < 0.01
    gray = cv2.cvtColor(c.image, cv2.COLOR_BGR2GRAY)
    assert np.abs(ref.gray.astype(int) - gray).mean() < 1.0


def test_cli_composite_writes_reference_usable_by_fit(tmp_path):
    a, h = tmp_path / "a.png", tmp_path / "h.jpg"
    cv2.imwrite(str(a), astronaut_bgr())
    cv2.imwrite(str(h), hopper_bgr())
    out = tmp_path / "ref"
    r = subprocess.run([sys.executable, "-m", "facemap", "composite", str(a), str(h), "-o", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in out.iterdir()} == {"face.png", "face.json", "sources.json"}
    assert len(json.loads((out / "sources.json").read_text())["sources"]) == 4
    assert validate(load_wireframe(out / "face.json")) == []
    fj = tmp_path / "fit.json"
    r = subprocess.run([sys.executable, "-m", "facemap", "fit", str(a), "-o", str(fj), "--reference", str(out)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    bad = subprocess.run([sys.executable, "-m", "facemap", "composite", str(tmp_path / "none.jpg"), "-o",
                          str(tmp_path / "x")], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode != 0 and "no such file" in bad.stderr and not (tmp_path / "x").exists()
