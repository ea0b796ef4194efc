"""Contact sheet: the fitted face in every mouth shape, to check a fit at a glance.

One image, a grid of labelled cells: the face cropped (brows to below the
chin, with a margin) and rendered in each Rhubarb mouth shape (A-H and X, the
shapes of lip-sync files, posed through the same visemes speech uses), blinking
and smiling, plus the whole photo with the crop box and the 68 fitted
landmarks.  A fit that is off shows as a torn mouth, a lid closing on the
brow, or landmarks beside the features.

``contact_sheet(photo, fit) -> (H, W, 3) uint8 RGB`` renders offscreen and
writes nothing; ``facemap sheet`` (``facemap.cli.render``) writes it to a file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import FacemapError
from .store.fitfile import Fit


class SheetError(FacemapError, ValueError):
    """A sheet that cannot be made of this input: a size too small for its cells, a degenerate fit."""

__all__ = ["SheetLayout", "sheet_poses", "expression_poses", "face_box", "layout", "contact_sheet",
           "expression_sheet", "CELL_ASPECT", "BACKGROUND", "MIN_CELL"]

#: Width / height of a cell's face image.
CELL_ASPECT = 0.8
#: Sheet background and label colours (RGB).
BACKGROUND = (24, 24, 24)
_LABEL = (235, 235, 235)
_BOX = (60, 220, 90)
_DOTS = (255, 200, 40)
#: Smallest face image in a cell, pixels per side.
MIN_CELL = 48
_COLUMNS = 4
_MAX_RENDER = 4096

# What each Rhubarb shape stands for (rhubarb-lip-sync README, "Mouth shapes").
_SHAPE_LABELS = {
    "A": "M B P", "B": "K S T EE", "C": "EH AE", "D": "AA", "E": "AO ER",
    "F": "UW OW W", "G": "F V", "H": "L", "X": "rest",
}


def sheet_poses() -> list[tuple[str, np.ndarray]]:
    """(label, control vector (C,)) for each cell: Rhubarb A-H, X, then blink and smile.

    The shapes go through ``SHAPE_VISEMES`` and ``VISEME_POSES``, the same
    postures a lip-sync file animates the face with.
    """
    from .rig import POSES
    from .speech import SHAPE_VISEMES, VISEME_POSES, MouthShape

    out = []
    for shape in MouthShape:
        vec = VISEME_POSES[SHAPE_VISEMES[shape]].control_vector()
        out.append((f"{shape.value} ({_SHAPE_LABELS[shape.value]})" if shape.value in _SHAPE_LABELS
                    else shape.value, vec))
    out.append(("blink", POSES["blink"].copy()))
    out.append(("smile", POSES["smile"].copy()))
    return out


def expression_poses() -> list[tuple[str, np.ndarray]]:
    """(label, control vector (C,)) for each cell of the expression sheet.

    Rest, the six expressions (``facemap.rig.expressions``), the two brow
    controls alone, the four gaze directions, and a half blink looking right
    (the lids closing over a moved iris).
    """
    from .rig.control import controls
    from .rig.expressions import EXPRESSION_POSES, GAZE_POSES

    out = [("rest", controls())]
    out += [(k, v.copy()) for k, v in EXPRESSION_POSES.items()]
    out += [(k, v.copy()) for k, v in GAZE_POSES.items()]
    out.append(("half blink, right", controls(gaze_x=1.0, blink_l=0.6, blink_r=0.6)))
    return out


def face_box(fit: Fit, *, aspect: float = CELL_ASPECT, margin: float = 0.25) -> tuple[float, float, float, float]:
    """The crop around the face, ``(x0, y0, x1, y1)`` photo pixels (may reach past the photo).

    Brows to chin and jaw side to jaw side, plus room below the chin for the
    open jaw, plus ``margin`` eye distances on every side (in the face's own
    frame, then the photo's axis-aligned box around that), widened or
    heightened to ``aspect`` (width / height) about its centre.
    """
    if not (np.isfinite(aspect) and aspect > 0):
        raise ValueError(f"aspect must be a positive number, got {aspect}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be >= 0, got {margin}")
    wf = fit.wireframe
    p = wf.nodes[wf.ibug68].astype(np.float64)
    iod = float(np.linalg.norm(p[45] - p[36]))
    if not np.all(np.isfinite(p)) or iod <= 0:
        raise SheetError("the fit's landmark nodes are degenerate (eye corners coincide)")
    # measured in the face's own frame (u along the eye line, v down the face), so a rolled or
    # upside-down face gets the same crop as an upright one, turned with it
    u = (p[45] - p[36]) / iod
    v = np.array([-u[1], u[0]])
    a, b = p @ u, p @ v
    a0 = min(a[0:17].min(), a[17:27].min()) - margin * iod
    a1 = max(a[0:17].max(), a[17:27].max()) + margin * iod
    b0 = b[17:27].min() - margin * iod
    b1 = b[8] + 0.35 * iod + margin * iod  # the chin at full jaw_open
    corners = np.array([[a0, b0], [a1, b0], [a0, b1], [a1, b1]]) @ np.array([u, v])
    x0, y0 = corners.min(axis=0)
    x1, y1 = corners.max(axis=0)
    cx, cy, w, h = (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0
    if w / h < aspect:
        w = h * aspect
    else:
        h = w / aspect
    return cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2


@dataclass(frozen=True)
class SheetLayout:
    """Where the cells go.

    Attributes
    ----------
    size : (int, int)
        Sheet (W, H), pixels.
    cell : (int, int)
        A cell's face image (w, h).
    label_height : int
        Height of the label strip under each image.
    gap : int
        Space around and between cells.
    columns, rows : int
    """

    size: tuple[int, int]
    cell: tuple[int, int]
    label_height: int
    gap: int
    columns: int
    rows: int

    def __post_init__(self) -> None:
        if min(self.cell) < MIN_CELL:
            raise SheetError(f"sheet size {self.size[0]}x{self.size[1]} is too small: cells would be "
                             f"{self.cell[0]}x{self.cell[1]}, need at least {MIN_CELL}x{MIN_CELL}")
        if self.label_height < 1 or self.gap < 0 or self.columns < 1 or self.rows < 1:
            raise ValueError("label_height, columns and rows must be positive and gap >= 0")
        w = self.columns * self.cell[0] + (self.columns + 1) * self.gap
        h = self.rows * (self.cell[1] + self.label_height) + (self.rows + 1) * self.gap
        if w > self.size[0] or h > self.size[1]:
            raise SheetError(f"cells of {self.cell[0]}x{self.cell[1]} do not fit a {self.size[0]}x{self.size[1]} "
                             "sheet")

    def origin(self, k: int) -> tuple[int, int]:
        """Top-left (x, y) of cell ``k``'s image (row-major)."""
        r, c = divmod(k, self.columns)
        return (self.gap + c * (self.cell[0] + self.gap),
                self.gap + r * (self.cell[1] + self.label_height + self.gap))


def _label_height(cell_w: int) -> int:
    return max(16, round(0.13 * cell_w))


def layout(n_cells: int, *, size: tuple[int, int] | None = None, cell_width: int = 240,
           aspect: float = CELL_ASPECT) -> SheetLayout:
    """A grid for ``n_cells`` cells, four to a row: cells of ``cell_width`` or filling ``size`` (W, H)."""
    cols = min(_COLUMNS, n_cells)
    rows = math.ceil(n_cells / cols)
    if size is None:
        cw = int(cell_width)
        ch = round(cw / aspect)
        gap = max(2, cw // 40)
        lh = _label_height(cw)
        size = (cols * cw + (cols + 1) * gap, rows * (ch + lh) + (rows + 1) * gap)
        return SheetLayout(size, (cw, ch), lh, gap, cols, rows)
    w, h = (int(v) for v in size)
    gap = max(2, min(w, h) // 160)
    cw = (w - (cols + 1) * gap) // cols
    row_h = (h - (rows + 1) * gap) // rows
    lh = min(_label_height(cw), max(12, row_h // 4))
    return SheetLayout((w, h), (cw, row_h - lh), lh, gap, cols, rows)


def _put_label(sheet: np.ndarray, text: str, x: int, y: int, w: int, h: int) -> None:
    """Centre ``text`` in the strip at (x, y, w, h), as large as fits."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    scale = h / 30.0
    thick = max(1, round(h / 22))
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    if tw > 0.94 * w:
        scale *= 0.94 * w / tw
        (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    org = (x + (w - tw) // 2, y + (h + th) // 2)
    cv2.putText(sheet, text, org, font, scale, _LABEL, thick, cv2.LINE_AA)


def _crop(frame: np.ndarray, box: tuple[float, float, float, float], cell: tuple[int, int]) -> np.ndarray:
    """``box`` (frame pixels) of ``frame`` resampled to ``cell`` (w, h); outside is background."""
    import cv2

    x0, y0, x1, y1 = box
    kx, ky = cell[0] / (x1 - x0), cell[1] / (y1 - y0)
    m = np.array([[kx, 0.0, -x0 * kx + 0.5 * kx - 0.5], [0.0, ky, -y0 * ky + 0.5 * ky - 0.5]])
    # The frame is rendered at the scale of the cell (kx, ky close to 1), so bilinear is enough.
    return cv2.warpAffine(frame, m, cell, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=BACKGROUND)


def _photo_cell(photo_rgb: np.ndarray, fit: Fit, box, cell: tuple[int, int]) -> np.ndarray:
    """The whole photo fitted into a cell, with the crop box and the 68 landmarks drawn on it."""
    import cv2

    from render.mesh import letterbox

    h, w = photo_rgb.shape[:2]
    x, y, tw, th = letterbox((w, h), cell)
    out = np.empty((cell[1], cell[0], 3), np.uint8)
    out[:] = BACKGROUND
    out[y:y + th, x:x + tw] = cv2.resize(photo_rgb, (tw, th), interpolation=cv2.INTER_AREA)
    s = tw / w
    thick = max(1, round(cell[0] / 160))
    p0 = (int(round(x + box[0] * s)), int(round(y + box[1] * s)))
    p1 = (int(round(x + box[2] * s)), int(round(y + box[3] * s)))
    cv2.rectangle(out, p0, p1, _BOX, thick, cv2.LINE_AA)
    wf = fit.wireframe
    for px, py in wf.nodes[wf.ibug68]:
        cv2.circle(out, (int(round(x + px * s)), int(round(y + py * s))), thick, _DOTS, -1, cv2.LINE_AA)
    return out


def contact_sheet(photo_bgr: np.ndarray, fit: Fit, *, size: tuple[int, int] | None = None, cell_width: int = 240,
                  msaa: int = 4, backend: str | None = None, context=None, progress=None) -> np.ndarray:
    """Render the contact sheet of a fitted face.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
        The photo the fit belongs to (BGR, as OpenCV reads it).
    fit : Fit
        Its fit (``fit.width``, ``fit.height`` must be the photo's size).
    size : (int, int), optional
        Sheet (W, H); default: cells ``cell_width`` wide.
    cell_width : int
        Width of each cell's face image when ``size`` is not given.
    msaa : int
        Multisampling of the renders (0, 2, 4 or 8).
    backend, context
        OpenGL context to create, or one to draw with (``render.offscreen``).
    progress : callable(done, total), optional
        Called after each pose is rendered.

    Returns
    -------
    ndarray of shape (H, W, 3), uint8
        RGB.  Cells in row-major order: Rhubarb A-H, X, blink, smile, photo;
        each face image is the same crop (``face_box``) of a frame rendered
        at the photo's aspect.

    Raises
    ------
    ValueError
        If the photo and fit disagree, or ``size`` leaves cells under
        ``MIN_CELL`` pixels.
    """
    import cv2

    photo_bgr = _check_photo(photo_bgr, fit)
    if size is None and not (MIN_CELL <= int(cell_width) <= 2048):
        raise ValueError(f"cell_width must be {MIN_CELL}-2048, got {cell_width}")
    poses = sheet_poses()
    n = len(poses) + 1
    if size is not None:
        lay = layout(n, size=size)
        aspect = lay.cell[0] / lay.cell[1]
    else:
        aspect = CELL_ASPECT
        lay = layout(n, cell_width=cell_width, aspect=aspect)
    box = face_box(fit, aspect=aspect)
    done = [0]

    def one_more() -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], len(poses))

    cells = _render_cells(photo_bgr, fit, poses, lay, aspect, msaa=msaa, backend=backend, context=context,
                          progress=one_more)
    photo_rgb = cv2.cvtColor(photo_bgr, cv2.COLOR_BGR2RGB)
    cells.append(("photo", _photo_cell(photo_rgb, fit, box, lay.cell)))
    return _paste(cells, lay)


def _check_photo(photo_bgr: np.ndarray, fit: Fit) -> np.ndarray:
    photo_bgr = np.asarray(photo_bgr)
    if photo_bgr.ndim != 3 or photo_bgr.shape[2] != 3 or photo_bgr.dtype != np.uint8:
        raise ValueError(f"photo must be (H, W, 3) uint8, got {photo_bgr.shape} {photo_bgr.dtype}")
    ph, pw = photo_bgr.shape[:2]
    if (fit.width, fit.height) != (pw, ph):
        raise ValueError(f"the fit is for a {fit.width}x{fit.height} photo, but the photo is {pw}x{ph}")
    return photo_bgr


def _render_cells(photo_bgr: np.ndarray, fit: Fit, poses, lay: SheetLayout, aspect: float, *, msaa: int,
                  backend, context, margin: float = 0.25, progress=None) -> list[tuple[str, np.ndarray]]:
    """[(label, cell image (h, w, 3) RGB)] of one face in each pose, the same crop (``face_box``) each."""
    from render.mesh import letterbox
    from render.offscreen import OffscreenRenderer

    from .rig import Rig

    ph, pw = photo_bgr.shape[:2]
    box = face_box(fit, aspect=aspect, margin=margin)
    # Render the whole photo at the scale that makes the box one cell, within the GL's limits.
    s = lay.cell[0] / (box[2] - box[0])
    s = min(s, _MAX_RENDER / max(pw, ph))
    rw, rh = max(16, round(pw * s)), max(16, round(ph * s))
    lx, ly, lw, lh = letterbox((pw, ph), (rw, rh))
    sx, sy = lw / pw, lh / ph
    rbox = (lx + box[0] * sx, ly + box[1] * sy, lx + box[2] * sx, ly + box[3] * sy)
    rig = Rig(fit.wireframe)
    cells: list[tuple[str, np.ndarray]] = []
    from .mapping.iris import irises_for

    with OffscreenRenderer(photo_bgr, fit.wireframe, size=(rw, rh), msaa=msaa, backend=backend,
                           context=context, irises=irises_for(photo_bgr, fit.wireframe)) as r:
        for label, vec in poses:
            frame = r.render(rig.pose(vec))[..., :3].copy()
            cells.append((label, _crop(frame, rbox, lay.cell)))
            if progress is not None:
                progress()
    return cells


def _paste(cells: list[tuple[str, np.ndarray]], lay: SheetLayout) -> np.ndarray:
    sheet = np.empty((lay.size[1], lay.size[0], 3), np.uint8)
    sheet[:] = BACKGROUND
    cw, ch = lay.cell
    for k, cell in enumerate(cells):
        if cell is None:  # an empty place in the grid
            continue
        label, img = cell
        x, y = lay.origin(k)
        sheet[y:y + ch, x:x + cw] = img
        _put_label(sheet, label, x, y + ch, cw, lay.label_height)
    return sheet


def expression_sheet(faces, *, cell_width: int = 160, columns: int = 5, msaa: int = 4, backend: str | None = None,
                     context=None, progress=None) -> np.ndarray:
    """The expressions and gaze directions of one or more fitted faces, each face a grid of cells.

    Parameters
    ----------
    faces : sequence of (photo_bgr, fit)
        Each photo (H, W, 3) uint8 BGR and its fit.
    cell_width : int
        Width of each cell's face image, pixels.
    columns : int
        Cells to a row (default 5: the 13 cells of a face in three rows, a
        sheet about as wide as it is high rather than a strip).
    msaa, backend, context
        As for :func:`contact_sheet`.
    progress : callable(done, total), optional
        Called after each cell is rendered.

    Returns
    -------
    ndarray of shape (H, W, 3), uint8
        RGB; each face's cells of :func:`expression_poses`, in order, row by
        row; the next face starts on a new row.

    Examples
    --------
    ``facemap sheet PHOTO --expressions -o sheet.png`` writes one face's.
    """
    faces = list(faces)
    if not faces:
        raise ValueError("expression_sheet needs at least one face")
    if not MIN_CELL <= int(cell_width) <= 2048:
        raise ValueError(f"cell_width must be {MIN_CELL}-2048, got {cell_width}")
    if isinstance(columns, bool) or not isinstance(columns, int) or columns < 1:
        raise ValueError(f"columns must be a positive whole number, got {columns!r}")
    poses = expression_poses()
    cw = int(cell_width)
    ch = round(cw / CELL_ASPECT)
    gap, lh = max(2, cw // 40), _label_height(cw)
    cols = min(columns, len(poses))
    face_rows = -(-len(poses) // cols)
    rows = face_rows * len(faces)
    lay = SheetLayout((cols * cw + (cols + 1) * gap, rows * (ch + lh) + (rows + 1) * gap), (cw, ch), lh, gap,
                      cols, rows)
    total = len(poses) * len(faces)
    done = [0]

    def one_more() -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    cells: list = []
    for photo_bgr, fit in faces:
        # a tight crop: the expressions are in the brows, the lids and the mouth
        cells += _render_cells(_check_photo(photo_bgr, fit), fit, poses, lay, CELL_ASPECT, msaa=msaa,
                               backend=backend, context=context, margin=0.05, progress=one_more)
        cells += [None] * (face_rows * cols - len(poses))  # the rest of the face's last row stays empty
    return _paste(cells, lay)
