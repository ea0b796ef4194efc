"""Group photos (issue 18 part 4): ``facemap faces`` and ``--face N``.

Three corpus portraits pasted side by side at different sizes make one
photo; each ``--face N`` must fit the face it names, as the portrait alone
is fitted (mapped by the paste's offset and scale).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from _corpus import corpus_still, require_models

from facemap.cli.main import main
from facemap.mapping.features import nme

# (still, height in the group photo); 0 is the largest
PASTES = (("audrey_crop.jpg", 360), ("kim1_crop.jpg", 260), ("obama4_crop.jpg", 190))



@pytest.fixture(scope="module")
def group(tmp_path_factory):
    """(path of the group photo, [(x, y, w, h, scale, still name)] of each paste, largest first)."""
    require_models()
    canvas = np.full((420, 900, 3), 200, np.uint8)
    x, rects = 20, []
    for name, height in PASTES:
        im = corpus_still(name)
        k = height / im.shape[0]
        im = cv2.resize(im, (round(im.shape[1] * k), height), interpolation=cv2.INTER_AREA)
        canvas[30:30 + height, x:x + im.shape[1]] = im
        rects.append((x, 30, im.shape[1], height, k, name))
        x += im.shape[1] + 30
    path = tmp_path_factory.mktemp("group") / "group.png"
    cv2.imwrite(str(path), canvas)
    return path, rects


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FACEMAP_CACHE", str(tmp_path / "cache"))


def test_faces_lists_three_and_draws_numbered_boxes(group, tmp_path, capsys):
    path, rects = group
    out = tmp_path / "numbered.png"
    assert main(["faces", str(path), "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith("3 faces"), lines
    rows = [ln.split() for ln in lines[1:4]]
    assert [r[0] for r in rows] == ["0:", "1:", "2:"]
    # each listed box lies on its paste (centre inside the rectangle), largest first
    for r, (x, y, w, h, _, _) in zip(rows, rects):
        bx, by = (float(v) for v in r[2].split(","))
        bw, bh = (float(v) for v in r[3].split("x"))
        assert x <= bx + bw / 2 <= x + w and y <= by + bh / 2 <= y + h, (r, (x, y, w, h))
        assert 0.5 <= float(r[-1]) <= 1.0  # confidence
    eyes = [float(r[5]) for r in rows]
    assert eyes == sorted(eyes, reverse=True), eyes
    photo, drawn = cv2.imread(str(path)), cv2.imread(str(out))
    assert drawn.shape == photo.shape
    # the boxes are drawn in yellow on each face, and nowhere else is changed
    changed = np.any(drawn != photo, axis=2)
    assert changed.mean() < 0.2
    for x, y, w, h, _, _ in rects:
        assert changed[y:y + h, x:x + w].any()


@pytest.mark.parametrize("index", [0, 1, 2])
def test_face_option_fits_the_face_it_names(group, tmp_path, index, capsys):
    from facemap.mapping.fitting import fit

    path, rects = group
    out = tmp_path / "f.json"
    assert main(["fit", str(path), "--face", str(index), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "3 faces found" in err
    d = json.loads(out.read_text())
    p = np.asarray(d["ibug68"], np.float64)
    x, y, w, h, k, name = rects[index]
    assert np.all((p[:, 0] >= x) & (p[:, 0] <= x + w) & (p[:, 1] >= y) & (p[:, 1] <= y + h + 0.02 * h))
    alone = fit(corpus_still(name))
    want = alone.ibug68.astype(np.float64) * k + [x, y]
    assert nme(p, want) < 0.08, nme(p, want)
    assert d["source"].get("face", "0") == str(index)


def test_out_of_range_face_is_a_one_line_error(group, capsys):
    path, _ = group
    assert main(["fit", str(path), "--face", "3", "-o", "/tmp/never-written.json"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("facemap: error: "), err
    assert "3 faces found" in err and "0 to 2" in err, err
    assert not Path("/tmp/never-written.json").exists()


def test_out_of_range_face_on_a_command_using_the_fit_cache(group, tmp_path, capsys):
    """render (and every command that fits through the cache) names the photo and how many faces it has."""
    path, _ = group
    assert main(["render", str(path), "--face", "7", "-o", str(tmp_path / "r.png")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and "3 faces found" in err, err


@pytest.mark.parametrize("bad", ["-1", "two"])
def test_malformed_face_is_a_usage_error(group, bad, capsys):
    path, _ = group
    with pytest.raises(SystemExit) as e:
        main(["fit", str(path), f"--face={bad}", "-o", "/tmp/never-written.json"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--face" in err, err


@pytest.mark.parametrize("command", ["fit", "render", "sheet", "speak", "lipsync", "animate", "view", "play",
                                     "kiosk", "edit", "export-web"])
def test_every_fitting_command_takes_face(command):
    from facemap.cli.main import build_parser

    p = build_parser()._subparsers._group_actions[0].choices[command]
    assert any(a.dest == "face" for a in p._actions), command


def test_cache_key_has_the_face_and_face_0_keeps_the_old_key(group):
    from facemap.store.fitcache import fit_key

    d = "ab" * 32
    assert fit_key(d) == fit_key(d, None, 0)
    assert len({fit_key(d, None, 0), fit_key(d, None, 1), fit_key(d, None, 2)}) == 3


def test_cached_fits_of_different_faces_are_kept_apart(group, tmp_path):
    from facemap.store.fitcache import cached_fit, sidecar_path

    path, rects = group
    cache = tmp_path / "fits"
    a = cached_fit(path, directory=cache, quiet=True, face=1)
    b = cached_fit(path, directory=cache, quiet=True, face=2)
    assert not a.hit and not b.hit and a.path != b.path
    again = cached_fit(path, directory=cache, quiet=True, face=1)
    assert again.hit and again.path == a.path
    assert np.allclose(again.fit.ibug68, a.fit.ibug68)
    x1, x2 = rects[1][0], rects[2][0]
    assert x1 <= a.fit.ibug68[:, 0].mean() < x2 <= b.fit.ibug68[:, 0].mean()
    # a face-0 fit.json beside the photo is not taken for face 1
    side = sidecar_path(path)
    assert main(["fit", str(path), "-o", str(side)]) == 0
    try:
        c = cached_fit(path, directory=tmp_path / "other", quiet=True, face=1)
        assert not c.hit
        c0 = cached_fit(path, directory=tmp_path / "other", quiet=True)
        assert c0.hit and c0.path == side
    finally:
        side.unlink()


def test_fit_file_of_another_face_is_refused(group, tmp_path):
    from facemap.errors import FacemapError
    from facemap.face import load_photo_and_fit

    path, _ = group
    out = tmp_path / "f1.json"
    assert main(["fit", str(path), "--face", "1", "-o", str(out)]) == 0
    _, f = load_photo_and_fit(path, out, face=1)
    assert f.source["face"] == "1"
    with pytest.raises(FacemapError, match="face 1 of the photo, not face 2"):
        load_photo_and_fit(path, out, face=2)


def test_fit_face_argument_is_checked():
    from facemap.mapping.fitting import fit

    img = corpus_still("audrey_crop.jpg")
    for bad in (-1, 1.5, True, "0"):
        with pytest.raises(ValueError, match="face must be an integer"):
            fit(img, face=bad)
