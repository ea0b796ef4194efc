"""Contact sheet (``facemap.sheet``, ``facemap sheet``): cells, crops, labels, errors.

Nothing here depends on how a pose looks, only on what must hold for any
renderer: different shapes differ where they differ (mouth or eyes), the rest
cell is the rest render's crop, every cell has a label.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from facemap.cli.main import main
from facemap.store.fitfile import Fit, save_fit
from facemap.sheet import BACKGROUND, MIN_CELL, contact_sheet, face_box, layout, sheet_poses

pytestmark = pytest.mark.gl

CELL_W = 160
N_CELLS = len(sheet_poses()) + 1  # + the photo cell


@pytest.fixture(scope="module")
def face(astronaut_face):
    photo, wf = astronaut_face
    return photo, Fit(wireframe=wf, width=photo.shape[1], height=photo.shape[0], features=np.zeros((5, 2)))


@pytest.fixture(scope="module")
def sheet(face, gl_context):
    photo, fit = face
    gl_context.make_current()
    img = contact_sheet(photo, fit, cell_width=CELL_W, msaa=0, context=gl_context)
    return img, layout(N_CELLS, cell_width=CELL_W)


def _cells(img, lay):
    cw, ch = lay.cell
    out = {}
    for k, (label, _) in enumerate([*sheet_poses(), ("photo", None)]):
        x, y = lay.origin(k)
        out[label.split()[0]] = (img[y:y + ch, x:x + cw].astype(np.float64),
                                 img[y + ch:y + ch + lay.label_height, x:x + cw].astype(np.float64))
    return out


def _region(fit, lay, groups, pad=4):
    """The box of some node groups in cell pixels."""
    x0, y0, x1, y1 = face_box(fit)
    k = lay.cell[0] / (x1 - x0)
    wf = fit.wireframe
    p = wf.nodes[np.concatenate([wf.group(g) for g in groups.split()])]
    a = np.floor((p.min(axis=0) - (x0, y0)) * k).astype(int) - pad
    b = np.ceil((p.max(axis=0) - (x0, y0)) * k).astype(int) + pad
    return slice(max(a[1], 0), b[1]), slice(max(a[0], 0), b[0])


def _mad(a, b, region=(slice(None), slice(None))):
    return float(np.abs(a[region] - b[region]).mean())


def test_layout_and_labels(sheet):
    img, lay = sheet
    assert img.dtype == np.uint8 and img.shape == (lay.size[1], lay.size[0], 3)
    assert (lay.columns, lay.rows) == (4, 3) and lay.cell == (CELL_W, 200)
    cells = _cells(img, lay)
    assert list(cells) == ["A", "B", "C", "D", "E", "F", "G", "H", "X", "blink", "smile", "photo"]
    strips = [s for _, s in cells.values()]
    for label, (_, strip) in cells.items():
        ink = (np.abs(strip - np.array(BACKGROUND)).max(axis=2) > 60).mean()
        assert 0.02 < ink < 0.5, (label, ink)  # text there, and not a filled box
    for i in range(len(strips)):
        for j in range(i + 1, len(strips)):
            assert np.abs(strips[i] - strips[j]).max() > 100, (i, j)  # each label its own text
    # the gutters are background
    assert (img[:lay.gap] == BACKGROUND).all() and (img[:, :lay.gap] == BACKGROUND).all()


def test_cells_differ_where_the_shapes_differ(sheet, face):
    img, lay = sheet
    _, fit = face
    cells = {k: c for k, (c, _) in _cells(img, lay).items()}
    mouth = _region(fit, lay, "lips")
    eyes = _region(fit, lay, "eye_l_upper_lid eye_l_lower_lid eye_r_upper_lid eye_r_lower_lid")
    assert _mad(cells["A"], cells["D"], mouth) > 10.0  # closed vs wide open
    shapes = ["A", "B", "C", "D", "E", "F", "G", "H", "X"]
    vec = dict((label.split()[0], v) for label, v in sheet_poses())
    for i, a in enumerate(shapes):
        for b in shapes[i + 1:]:
            if np.abs(vec[a] - vec[b]).max() > 0.05:
                assert _mad(cells[a], cells[b], mouth) > 2.0, (a, b)
    assert _mad(cells["smile"], cells["X"], mouth) > 2.0
    # a blink changes the eyes, not the mouth
    assert _mad(cells["blink"], cells["X"], mouth) < 0.5
    assert _mad(cells["blink"], cells["X"], eyes) > 5.0


def test_rest_cell_is_the_rest_render_cropped(sheet, face, gl_context):
    """Tolerance: the sheet renders at the cell's scale, the reference at the photo's and is then
    resampled, so textured pixels differ by interpolation: mean < 2/255, mouth box < 3/255."""
    from render.offscreen import OffscreenRenderer

    img, lay = sheet
    photo, fit = face
    gl_context.make_current()
    with OffscreenRenderer(photo, fit.wireframe, context=gl_context) as r:
        rest = r.render(None)[..., :3].copy()
    gl_context.make_current()
    x0, y0, x1, y1 = face_box(fit)
    cw, ch = lay.cell
    kx, ky = cw / (x1 - x0), ch / (y1 - y0)
    m = np.array([[kx, 0, -x0 * kx + 0.5 * kx - 0.5], [0, ky, -y0 * ky + 0.5 * ky - 0.5]])
    ref = cv2.warpAffine(rest, m, (cw, ch), flags=cv2.INTER_LINEAR, borderValue=BACKGROUND).astype(np.float64)
    cells = _cells(img, lay)
    x = cells["X"][0]
    assert _mad(x, ref) < 2.0
    assert _mad(x, ref, _region(fit, lay, "lips")) < 3.0
    # the crop holds the whole face: brows to chin inside the cell
    p = fit.wireframe.nodes[fit.wireframe.ibug68]
    assert x0 < p[:, 0].min() and p[:, 0].max() < x1 and y0 < p[17:27, 1].min() and p[8, 1] < y1
    # the photo cell shows the crop box (green) on the photo
    photo_cell = cells["photo"][0]
    green = (photo_cell[..., 1] > 180) & (photo_cell[..., 0] < 120) & (photo_cell[..., 2] < 150)
    assert green.sum() > 50


def test_sheet_size_and_bad_inputs(face, gl_context):
    photo, fit = face
    gl_context.make_current()
    img = contact_sheet(photo, fit, size=(400, 360), msaa=0, context=gl_context)
    assert img.shape == (360, 400, 3)
    with pytest.raises(ValueError, match=f"too small.*at least {MIN_CELL}x{MIN_CELL}"):
        contact_sheet(photo, fit, size=(200, 150), context=gl_context)
    with pytest.raises(ValueError, match="the fit is for a 256x256 photo, but the photo is 300x256"):
        contact_sheet(np.zeros((256, 300, 3), np.uint8), fit, context=gl_context)
    with pytest.raises(ValueError, match="cell_width"):
        contact_sheet(photo, fit, cell_width=10, context=gl_context)
    gl_context.make_current()


@pytest.fixture
def files(tmp_path, face, gl_context):
    photo, fit = face
    p = tmp_path / "face.png"
    cv2.imwrite(str(p), photo)
    fj = tmp_path / "fit.json"
    save_fit(fit, fj)
    yield p, fj
    gl_context.make_current()


def test_cli_sheet(files, tmp_path, capsys):
    p, fj = files
    out = tmp_path / "sheet.png"
    assert main(["sheet", str(p), "--fit", str(fj), "-o", str(out), "--size", "480x420", "--msaa", "0"]) == 0
    img = cv2.imread(str(out))
    assert img.shape == (420, 480, 3)
    assert "480x420" in capsys.readouterr().out
    assert sorted(f.name for f in tmp_path.iterdir()) == ["face.png", "fit.json", "sheet.png"]  # atomic


@pytest.mark.parametrize("case, message", [
    ("missing", "no such file"),
    ("other-size", "256x256"),
    ("extension", "a sheet is written as .png"),
    ("small", "too small"),
])
def test_cli_sheet_errors(files, tmp_path, capsys, case, message):
    p, fj = files
    out = tmp_path / "s.png"
    args = ["sheet", str(p), "--fit", str(fj), "-o", str(out), "--msaa", "0"]
    if case == "missing":
        args[1] = str(tmp_path / "nope.png")
    elif case == "other-size":
        big = tmp_path / "big.png"
        cv2.imwrite(str(big), np.zeros((300, 300, 3), np.uint8))
        args[1] = str(big)
    elif case == "extension":
        out = tmp_path / "s.gif"
        args[5] = str(out)
    elif case == "small":
        args += ["--size", "120x100"]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert message in err, err
    assert err.strip().count("\n") == 0, err
    assert not out.exists()
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".")]
