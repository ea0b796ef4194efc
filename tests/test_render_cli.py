"""``facemap render``: frames to files through the real CLI, atomically, with clear errors."""

from __future__ import annotations

import argparse

import cv2
import numpy as np
import pytest

from facemap.cli.main import main
from facemap.store.fitfile import Fit, save_fit
from facemap.cli.render import parse_size, write_image

pytestmark = pytest.mark.gl


@pytest.fixture
def files(tmp_path, astronaut_face, gl_context):
    photo, wf = astronaut_face
    p = tmp_path / "face.png"
    cv2.imwrite(str(p), photo)
    fit = tmp_path / "fit.json"
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2))), fit)
    yield p, fit, photo
    gl_context.make_current()


def read_rgb(path) -> np.ndarray:
    img = cv2.imread(str(path))
    assert img is not None, path
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def test_render_rest_and_poses(files, tmp_path, capsys):
    photo_path, fit, photo = files
    out = tmp_path / "out" / "rest.png"  # in a directory --mkdir makes
    assert main(["render", str(photo_path), "--fit", str(fit), "-o", str(out), "--msaa", "0", "--mkdir"]) == 0
    rest = read_rgb(out)
    assert rest.shape == (256, 256, 3)
    assert np.abs(rest.astype(int) - cv2.cvtColor(photo, cv2.COLOR_BGR2RGB)).mean() <= 2.0
    assert "rest 256x256" in capsys.readouterr().out
    frames = {}
    for pose in ("jaw-open", "smile", "blink"):
        o = tmp_path / f"{pose}.png"
        assert main(["render", str(photo_path), "--fit", str(fit), "-o", str(o), "--pose", pose]) == 0
        frames[pose] = read_rgb(o)
        # a blink moves the lids alone (the crease row and the brows stay, RigConfig.lid_row3_follow)
        assert np.abs(frames[pose].astype(int) - rest.astype(int)).mean() > (0.15 if pose == "blink" else 0.3), pose
    # nothing but the output is left in the directory (temp file renamed into place)
    assert sorted(f.name for f in tmp_path.iterdir() if f.is_file()) == \
        sorted(["face.png", "fit.json", "jaw-open.png", "smile.png", "blink.png"])


def test_render_size_and_wireframe(files, tmp_path):
    photo_path, fit, _ = files
    out = tmp_path / "wide.jpg"
    assert main(["render", str(photo_path), "--fit", str(fit), "-o", str(out), "--size", "640x360",
                 "--wireframe"]) == 0
    img = read_rgb(out)
    assert img.shape == (360, 640, 3)
    assert img[:, :100].max() < 40  # letterbox bar (JPEG noise aside)
    assert (img[..., 1].astype(int) - img[..., 0].astype(int) > 80).mean() > 0.01  # green mesh lines


def test_render_errors(files, tmp_path, capsys):
    photo_path, fit, _ = files
    assert main(["render", str(tmp_path / "missing.png"), "--fit", str(fit), "-o", str(tmp_path / "a.png")]) == 1
    assert "no such file" in capsys.readouterr().err
    assert main(["render", str(photo_path), "--fit", str(fit), "-o", str(tmp_path / "a.xyz")]) == 1
    assert "cannot write images of type '.xyz'" in capsys.readouterr().err
    assert not list(tmp_path.glob(".facemap-*"))
    big = tmp_path / "big.png"
    cv2.imwrite(str(big), np.zeros((300, 300, 3), np.uint8))
    assert main(["render", str(big), "--fit", str(fit), "-o", str(tmp_path / "b.png")]) == 1
    assert "256x256" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["render", str(photo_path), "-o", str(tmp_path / "c.png"), "--size", "wide"])
    assert "1280x720" in capsys.readouterr().err


def test_parse_size_and_atomic_write(tmp_path):
    assert parse_size("1280x720") == (1280, 720)
    assert parse_size("64X48") == (64, 48)
    for bad in ("0x10", "10", "axb", "99999x10"):
        with pytest.raises(argparse.ArgumentTypeError, match="size"):
            parse_size(bad)
    p = write_image(tmp_path / "x.png", np.full((4, 6, 4), 200, np.uint8))
    assert read_rgb(p).shape == (4, 6, 3)


def test_render_controls_override_the_pose(files, tmp_path, capsys):
    from facemap.rig.control import controls
    from facemap.rig import Rig
    from render.offscreen import OffscreenRenderer

    photo_path, fit, photo = files
    base = ["render", str(photo_path), "--fit", str(fit), "--msaa", "0"]
    out = {}
    for name, extra in [("rest", []), ("jaw", ["--controls", "jaw_open=0.5"]),
                        ("sealed", ["--controls", " jaw_open = 0.3 , lip_close=1 "]),
                        ("smile0", ["--pose", "smile", "--controls", "smile=0"])]:
        o = tmp_path / f"{name}.png"
        assert main([*base, "-o", str(o), *extra]) == 0, name
        out[name] = read_rgb(o).astype(int)
    assert "jaw_open=0.3 lip_close=1" in capsys.readouterr().out
    assert np.abs(out["jaw"] - out["rest"]).mean() > 0.3
    # --pose gives the base vector, --controls overrides entries: smile with smile=0 is its lip_width alone
    from facemap.face import load_photo_and_fit

    wf = load_photo_and_fit(photo_path, fit)[1].wireframe  # as the command loads it (surround near the face)
    with OffscreenRenderer(photo, wf, msaa=0) as r:
        ref = cv2.cvtColor(r.render(Rig(wf).pose(controls(lip_width=0.4)))[..., :3], cv2.COLOR_RGB2BGR)
        sealed = r.render(Rig(wf).pose(controls(jaw_open=0.3, lip_close=1.0)))[..., :3].astype(int)
    assert np.abs(out["smile0"] - cv2.cvtColor(ref, cv2.COLOR_BGR2RGB).astype(int)).max() <= 1
    assert np.abs(out["sealed"] - sealed).max() <= 1


@pytest.mark.parametrize("spec, message", [
    ("jaw_opn=0.3", "unknown control 'jaw_opn'; known: jaw_open, lip_width"),
    ("jaw_open", "'jaw_open' is not NAME=VALUE"),
    ("jaw_open=", "'jaw_open=' is not NAME=VALUE"),
    ("jaw_open=0.3,,lip_close=1", "'' is not NAME=VALUE"),
    ("", "--controls is empty"),
    ("jaw_open=wide", "jaw_open='wide' is not a number; jaw_open takes 0 to 1"),
    ("jaw_open=nan", "jaw_open='nan' is not a number; jaw_open takes 0 to 1"),
    ("lip_close=inf", "lip_close='inf' is not a number; lip_close takes 0 to 1"),
    ("jaw_open=1.5", "jaw_open=1.5 is out of range; jaw_open takes 0 to 1"),
    ("lip_width=-2", "lip_width=-2 is out of range; lip_width takes -1 to 1"),
    ("head_roll=45", "head_roll=45 is out of range; head_roll takes -30 to 30"),
    ("smile=1,smile=0", "smile is given twice"),
])
def test_render_controls_errors(files, tmp_path, capsys, spec, message):
    photo_path, fit, _ = files
    o = tmp_path / "bad.png"
    assert main(["render", str(photo_path), "--fit", str(fit), "-o", str(o), "--controls", spec]) == 1
    err = capsys.readouterr().err
    assert message in err, err
    assert err.strip().count("\n") == 0, err  # one line
    assert not o.exists()
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".")]
