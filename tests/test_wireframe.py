import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from facemap.types import signed_areas
from facemap.wireframe import default_wireframe, load_wireframe, retile_surround, validate, warp_triangles

REQUIRED_GROUPS = [
    "face_outline", "forehead", "brow_l", "brow_r", "nose", "cheek_l", "cheek_r", "jaw", "chin",
    "upper_lip_outer", "upper_lip_inner", "lower_lip_outer", "lower_lip_inner", "mouth_corners",
    "upper_teeth", "lower_teeth", "border", "margin", "mouth_opening", "mouth_cavity",
] + [f"eye_{s}_{p}" for s in "lr" for p in ("upper_lid", "upper_lid_row2", "lower_lid", "opening")] + [
    "eyeball_l", "eyeball_r"]


def test_template_validates():
    wf = default_wireframe()
    assert validate(wf) == []
    assert wf.n_nodes >= 250
    for g in REQUIRED_GROUPS:
        assert len(wf.group(g)) > 0, g
    assert sorted(wf.layers) == sorted(["skin", "surround", "mouth_cavity", "upper_teeth", "lower_teeth",
                                        "eyeball_l", "eyeball_r"])


def test_ibug_map_complete_and_on_contours():
    wf = default_wireframe()
    assert len(set(wf.ibug68.tolist())) == 68
    jaw = set(wf.group("jaw").tolist())
    assert all(int(i) in jaw for i in wf.ibug68[0:17])
    assert set(wf.ibug68[36:42].tolist()) <= set(wf.group("eye_l_opening").tolist())
    assert set(wf.ibug68[42:48].tolist()) <= set(wf.group("eye_r_opening").tolist())
    assert set(wf.ibug68[60:68].tolist()) == set(wf.group("mouth_opening")[::4].tolist())
    # curved lips: at least 16 segments along each inner lip, 24 along each outer one
    assert len(wf.group("upper_lip_inner")) - 1 >= 16 and len(wf.group("lower_lip_inner")) - 1 >= 16
    assert len(wf.group("upper_lip_outer")) - 1 >= 24 and len(wf.group("lower_lip_outer")) - 1 >= 24
    p = wf.ibug_points()
    assert p[36, 0] < p[39, 0] < p[42, 0] < p[45, 0]  # image-left eye first


def _inside(poly, pts):
    c = poly.astype(np.float32).reshape(-1, 1, 2)
    return np.array([cv2.pointPolygonTest(c, (float(x), float(y)), False) > 0 for x, y in pts])


def test_eyes_and_mouth_are_holes_with_own_interiors():
    wf = default_wireframe()
    skin = wf.layer("skin")
    cent = wf.nodes[skin].mean(axis=1)
    for hole, interior in (("eye_l_opening", "eyeball_l"), ("eye_r_opening", "eyeball_r"),
                           ("mouth_opening", "mouth_cavity")):
        poly = wf.nodes[wf.group(hole)]
        assert not _inside(poly, cent).any(), f"skin triangle inside {hole}"
        own = wf.layer(interior)
        assert _inside(poly, wf.nodes[own].mean(axis=1)).any()
        # interior layers use their own nodes, so lids and lips can move over them
        assert not set(np.unique(own).tolist()) & set(np.unique(skin).tolist())


def test_dense_at_eyes_and_mouth():
    wf = default_wireframe()
    e = wf.edges()
    length = np.linalg.norm(wf.nodes[e[:, 0]] - wf.nodes[e[:, 1]], axis=1)
    feat = set(wf.group("eye_l_opening").tolist()) | set(wf.group("lips").tolist())
    near = np.array([a in feat and b in feat for a, b in e])
    face = set(wf.group("forehead").tolist()) | set(wf.group("cheek_l").tolist())
    far = np.array([a in face or b in face for a, b in e])
    assert np.median(length[near]) < 0.5 * np.median(length[far])


@pytest.mark.parametrize("size", [(512, 512), (970, 2204), (2000, 600), (300, 300)])
def test_retile_covers_any_photo_without_flips(size):
    wf = default_wireframe()
    w, h = size
    s = 0.6 * min(w, h) / 512
    moved = wf.with_nodes(wf.nodes * s + np.array([0.5 * w - 256 * s, 0.3 * h - 100 * s]))
    out = retile_surround(moved, w, h)
    assert validate(out) == []
    b = out.nodes[out.group("border")]
    assert b[:, 0].min() <= 0 and b[:, 1].min() <= 0 and b[:, 0].max() >= w and b[:, 1].max() >= h


def test_warp_triangles_tile_frame_once():
    wf = default_wireframe()
    t = warp_triangles(wf)
    a = signed_areas(wf.nodes, t)
    assert np.all(a > 0)
    assert a.sum() == pytest.approx(512 * 512, rel=1e-6)


def test_generator_is_deterministic(tmp_path, monkeypatch):
    from facemap._paths import WIREFRAME

    out = subprocess.run([sys.executable, "-c",
                          "import json,sys; sys.path.insert(0,'scripts'); import make_wireframe as m; "
                          "print(json.dumps(m.build(), separators=(',', ':')))"],
                         capture_output=True, text=True, check=True, cwd=WIREFRAME.parents[2])
    assert json.loads(out.stdout) == json.loads(WIREFRAME.read_text())


def test_with_nodes_leaves_original():
    wf = default_wireframe()
    moved = wf.with_nodes(wf.nodes + 1)
    assert np.allclose(moved.nodes - wf.nodes, 1)
    with pytest.raises(ValueError, match="shape"):
        wf.with_nodes(wf.nodes[:10])


def test_bad_wireframe_file(tmp_path):
    p = tmp_path / "w.json"
    p.write_text(json.dumps({"format": "something"}))
    with pytest.raises(ValueError, match="not a facemap-wireframe"):
        load_wireframe(p)
