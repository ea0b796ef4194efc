"""Eyes that look: the iris found in the photo, moved inside the eye opening, per-frame uniforms.

Drawn by ``shaders/eye.glsl`` on the eyeball fans, before the skin, so only
the (posed) eye openings show it.  Every pixel is computed in the eyeball's
rest frame (a least-squares affine map from the posed to the rest positions
of the fan's lower ring, which only moves rigidly with the head) from two
layers over a small box around each eye:

* the *sclera* layer: the photo's eye with its iris painted out (inpainted
  from the whites around it) and, outside the rest opening, the whites
  extended, so a lid that lifts (surprise, an upward look) uncovers eyeball,
  not lid skin; its alpha is the rest opening (feathered by a pixel);
* the *iris* layer: the photo's iris disc, its part hidden under the lids
  painted in from the visible part, alpha the disc (a pixel of feather).

The iris is sampled at ``rest - shift``, the shift read from the fan's centre
node (the rig moves it by the gaze, :func:`facemap.rig.eyeball_parts`).  With
no shift the opening shows the photo's own pixels exactly (the shader mixes
the layers in only as the shift grows over its first pixel), so the rest pose
stays the photo.

Per photo (:func:`eye_look`): the layers as two small sRGB textures (both
eyes side by side), the iris given by the caller (centre and radius per eye:
``facemap.mapping.iris.irises_for`` runs MediaPipe's iris model) or, where
none is given (the model not installed), found as the darkest disc in each
opening.
Per frame (:meth:`EyeLook.frame_uniforms`): each eye's posed -> rest map, its
iris shift and the layers' mix.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from facemap.rig import eyeball_parts, face_frame
from facemap.types import Wireframe

from .mouth import _poly_mask, _srgb_to_linear, _to_rest

__all__ = ["EyeLook", "eye_look", "Iris", "find_iris", "IRIS_TO_OPENING"]

#: Iris radius / eye opening width (corner to corner): the iris is about 11.7 mm across
#: (Hashemi et al. 2015, white-to-white) and the palpebral fissure about 28-30 mm long.
IRIS_TO_OPENING = 0.2
# Box around each eye opening, in eye distances (plus 0.3 opening widths): room for the iris's travel
# and the lids' lift.
_PAD = 0.08
# Atlas gap between the two eyes' boxes, texels (no sample of one eye reads the other's texels).
_GAP = 4
# Below this darkness contrast (0..1 luma) between the disc and the whites there is no iris to move.
_MIN_CONTRAST = 0.06


@dataclass(frozen=True)
class Iris:
    """An iris found in the photo: centre (x, y) and radius, rest photo pixels; contrast 0..1."""

    centre: np.ndarray
    radius: float
    contrast: float


def find_iris(gray: np.ndarray, opening: np.ndarray, radius: float) -> Iris:
    """The darkest disc of ``radius`` in the eye opening.

    Parameters
    ----------
    gray : ndarray of shape (h, w), float
        Luma 0..1 of a box around the eye.
    opening : ndarray of shape (h, w), bool
        The eye opening in that box.
    radius : float
        The anatomical guess of the iris radius, pixels (from the opening's
        width: :data:`IRIS_TO_OPENING`); the radius returned is refined on the
        limbus, 0.8 to 1.4 times it.

    Returns
    -------
    Iris
        In box pixels; ``contrast`` is the whites' median luma less the disc's
        mean (a closed or shaded eye gives about 0).

    Notes
    -----
    The darkness is counted over the disc's visible part only (lids hide the
    top and bottom of most irises), the opening shrunk by an eighth of its
    height so that the lash line and the lids' shadow along its edge do not
    count: a convolution with the disc.  Centres are kept where at least a
    quarter of the disc shows.
    """
    r = max(float(radius), 1.0)
    # the lash line and the lids' shadow (dark, along the opening's edge) are left out: the
    # opening shrunk by an eighth of its height
    rows = np.flatnonzero(opening.any(axis=1))
    e = max(1, int(round(0.12 * (rows.max() - rows.min() + 1)))) if len(rows) else 1
    inner = cv2.erode(opening.astype(np.uint8), np.ones((2 * e + 1, 2 * e + 1), np.uint8)).astype(bool)
    if inner.sum() < 4:
        inner = opening
    vis = inner.astype(np.float32)
    k = int(np.ceil(r))
    yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
    disc = ((xx * xx + yy * yy) <= r * r).astype(np.float32)
    dark = (1.0 - gray.astype(np.float32)) * vis
    num = cv2.filter2D(dark, -1, disc, borderType=cv2.BORDER_CONSTANT)
    den = cv2.filter2D(vis, -1, disc, borderType=cv2.BORDER_CONSTANT)
    ok = (den >= 0.25 * disc.sum()) & inner
    if not ok.any():
        ys, xs = np.nonzero(opening) if opening.any() else (np.array([gray.shape[0] // 2]), np.array([gray.shape[1] // 2]))
        return Iris(np.array([xs.mean(), ys.mean()]), r, 0.0)
    # darkness summed over the visible disc (per full disc): the dark iris wins over a thin
    # dark rim, which a mean over a sliver of visible disc would favour
    score = np.where(ok, num / disc.sum(), -np.inf)
    y, x = np.unravel_index(int(np.argmax(score)), score.shape)
    # the radius: where the visible darkness drops most from just inside to just outside the rim
    # (the limbus), among 0.8 .. 1.4 times the anatomical guess
    # and the height: the darkness sum favours centres low in the opening when the upper lid hides
    # the iris's top, so the centre may also move up or down on the limbus
    cols = np.arange(gray.shape[1])[None]
    best = (-np.inf, r, y)
    for yc in y + np.arange(-int(0.5 * r), int(0.5 * r) + 1):
        dist = np.hypot(cols - x, np.arange(gray.shape[0])[:, None] - yc)
        for rr in r * np.linspace(0.8, 1.4, 13):
            band_in = inner & (dist > rr - 1.5) & (dist <= rr)
            band_out = inner & (dist > rr) & (dist <= rr + 1.5)
            if band_in.sum() < 3 or band_out.sum() < 3:
                continue
            step = float(gray[band_out].mean() - gray[band_in].mean())
            if step > best[0]:
                best = (step, rr, yc)
    r, y = float(best[1]), int(best[2])
    dist = np.hypot(cols - x, np.arange(gray.shape[0])[:, None] - y)
    inside = dist <= 1.3 * r
    whites = opening & ~inside
    white = float(np.median(gray[whites])) if whites.sum() > 3 else float(gray[opening].max())
    return Iris(np.array([float(x), float(y)]), r, white - float(gray[inner & (dist <= r)].mean()))


@dataclass(frozen=True, eq=False)
class EyeLook:
    """Per-photo data of the eyes (both eyes: index 0 is the image-left eye, 1 the right).

    Attributes
    ----------
    boxes : ndarray of shape (2, 4), int
        Each eye's box ``(x0, y0, w, h)`` in photo pixels.
    atlas_x : ndarray of shape (2,), int
        Where each box starts in the atlas (x, texels; both start at row 0).
    sclera, iris : ndarray of shape (H, W, 4), uint8
        The two layers, sRGB colour and linear alpha (see the module docstring).
    irises : list of Iris
        In photo pixels; ``radius`` 0 where no iris was found (nothing moves).
    centre, rigid : per eye
        The fan's centre node and the lower-ring nodes the eye's frame is fitted on.
    travel : ndarray of shape (2, 2)
        Per eye, the iris shift along the eye line (pixels, + image right) that
        keeps its centre a radius inside the opening's corners: (lowest, highest).
        The gaze is relative to the photo's own (0 = where the photo looks), so
        an iris the photo already shows in a corner goes no further that way.
    axis : ndarray of shape (2,)
        The eye line's unit vector (the face frame's u).
    """

    boxes: np.ndarray
    atlas_x: np.ndarray
    sclera: np.ndarray
    iris: np.ndarray
    irises: list
    centre: np.ndarray
    rigid: list
    rest: np.ndarray
    travel: np.ndarray
    axis: np.ndarray

    def __post_init__(self) -> None:
        # the posed -> rest maps are least-squares fits against fixed rest positions
        pinv = [np.linalg.pinv(np.c_[self.rest[r], np.ones(len(r))]) for r in self.rigid]
        object.__setattr__(self, "_pinv", pinv)

    @property
    def atlas_size(self) -> tuple[int, int]:
        return int(self.sclera.shape[1]), int(self.sclera.shape[0])

    def frame_uniforms(self, nodes: np.ndarray) -> dict:
        """Uniform values for one pose (node positions (N, 2), pixels)."""
        p = np.asarray(nodes, np.float64)
        maps = np.zeros((2, 3, 3), np.float32)
        shift = np.zeros((2, 2), np.float32)
        mix = np.zeros(2, np.float32)
        for k, (rigid, c) in enumerate(zip(self.rigid, self.centre)):
            if np.array_equal(p[rigid], self.rest[rigid]):
                to_rest = np.eye(3)  # exactly: the rest pose must sample the photo exactly as the skin does
            else:
                to_rest = _to_rest(p[rigid], self._pinv[k])
            s = to_rest[:2, :2] @ p[c] + to_rest[:2, 2] - self.rest[c]
            if self.irises[k].radius <= 0:
                s[:] = 0.0
            along = float(s @ self.axis)
            s += (np.clip(along, *self.travel[k]) - along) * self.axis  # stays inside the corners
            maps[k] = to_rest.T  # GL's column-major order
            shift[k] = s
            # the layers take over from the photo's own pixels over the first pixel of travel,
            # smoothly (zero slope at rest), so a frame is a continuous function of the gaze
            x = min(float(np.hypot(*s)), 1.0)
            mix[k] = x * x * (3.0 - 2.0 * x)
        return {"u_eye_to_rest": maps, "u_iris_shift": shift, "u_eye_mix": mix}


def _linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055) * 255.0


def _membrane(values: np.ndarray, unknown: np.ndarray, domain: np.ndarray, iters: int = 200) -> np.ndarray:
    """``values`` (h, w, 3) with the ``unknown`` pixels relaxed towards the harmonic (membrane)
    fill of the others, neighbours counted only inside ``domain`` (the eye opening: the lids do
    not bleed in, their edge is a free boundary).

    Jacobi iterations from the given values (the rows' interpolation, close already), so the
    rows' own noise, which would show as streaks, is smoothed across them.

    References
    ----------
    Perez, Gangnet & Blake 2003, "Poisson image editing", SIGGRAPH (the membrane interpolant
    with a zero guidance field).
    """
    if not unknown.any():
        return values
    v = values.copy()
    dom = domain.astype(np.float64)
    pad = lambda a: np.pad(a, [(1, 1), (1, 1)] + [(0, 0)] * (a.ndim - 2))  # noqa: E731
    dp = pad(dom)
    count = dp[:-2, 1:-1] + dp[2:, 1:-1] + dp[1:-1, :-2] + dp[1:-1, 2:]
    ok = unknown & (count > 0)
    for _ in range(iters):
        vp = pad(v * dom[..., None])
        total = vp[:-2, 1:-1] + vp[2:, 1:-1] + vp[1:-1, :-2] + vp[1:-1, 2:]
        v[ok] = total[ok] / count[ok][:, None]
    return v


def _eye_layers(photo: np.ndarray, opening: np.ndarray, iris: Iris, found: bool) -> tuple[np.ndarray, np.ndarray]:
    """(sclera RGBA, iris RGBA) uint8 of one eye box (BGR in, RGB out)."""
    h, w = opening.shape
    rgb = np.ascontiguousarray(photo[..., ::-1])
    dist_out = cv2.distanceTransform((~opening).astype(np.uint8), cv2.DIST_L2, 3)
    # 1 up to 1.5 px outside the rest opening, so no filtered sample inside it reads less than 1
    # (there the photo shows at rest, exactly), then a pixel of feather; the lids cover this rim at rest
    open_a = np.clip(2.5 - dist_out, 0.0, 1.0)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64) + 0.0
    d = np.hypot(xx - iris.centre[0], yy - iris.centre[1])
    disc = d <= iris.radius + 1.0
    # the whites: median of the bright visible pixels away from the iris, linear light
    away = opening & ~(d <= 1.4 * iris.radius) if found else opening
    pool = rgb[away] if away.sum() > 3 else rgb[opening] if opening.any() else rgb.reshape(-1, 3)
    pl = pool.astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    white = _srgb_to_linear(np.median(pool[pl >= np.quantile(pl, 0.7)], axis=0))

    # sclera: where the iris was, and past the rest opening (the eyeball a lifted lid uncovers),
    # the whites, a little shaded (the lids shade the eyeball); the seams softened over a couple
    # of pixels.  (Inpainting from the few visible whites of a small eye drew in lid skin.)
    hole = ((d <= 1.12 * iris.radius + 1.5) if found else np.zeros_like(opening)) | ~opening  # the soft limbus too
    lin = _srgb_to_linear(rgb)
    # the eyeball under a lid is in its shade: the whites a lifted lid uncovers darker than the open ones
    shade = np.where(opening, 0.92, 0.4)
    shade = cv2.GaussianBlur(shade, (0, 0), 1.0)
    fill = white[None, None, :] * shade[..., None]
    if found:
        # where the iris was: each row's whites on either side of it, interpolated across (keeps
        # the photo's shading of the whites under the lids, and its tint)
        fill = fill.copy()
        # from a pixel inside the opening's edge (the lash shadow would streak the rows), then
        # blurred a little across the rows
        keep = cv2.erode(opening.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~hole
        done, todo = [], []
        for y in range(h):
            xs = np.flatnonzero(keep[y])
            gap = np.flatnonzero(hole[y] & opening[y])
            if len(gap) == 0:
                continue
            if len(xs) == 0:
                todo.append((y, gap))
                continue
            fill[y, gap] = np.stack([np.interp(gap, xs, lin[y, xs, c]) for c in range(3)], axis=-1)
            done.append(y)
        # rows the iris fills from lid to lid (no whites beside it: a large iris, a narrow eye): the
        # nearest row that has whites, continued up or down, rather than one flat colour
        if done:
            rows = np.array(done)
            for y, gap in todo:
                near = int(rows[np.argmin(np.abs(rows - y))])
                fill[y, gap] = fill[near, gap]
        # the caruncle and the lashes' shadow (the darkest fifth of the whites) are no whites to fill
        # from: relaxed too, so the fill takes the whites' colour, not a grey between them and the pink
        kl = lin[keep] @ np.array([0.2126, 0.7152, 0.0722])
        dark = np.zeros_like(keep)
        if kl.size > 10:
            dark[keep] = kl < np.quantile(kl, 0.2)
        fill = np.where(dark[..., None], white[None, None, :] * 0.92, fill)
        fill = _membrane(fill, (hole & opening & ~keep) | dark, opening)
        fill = np.where(hole[..., None], cv2.GaussianBlur(fill, (0, 0), 1.2), fill)
    soft = cv2.GaussianBlur(hole.astype(np.float64), (0, 0), 1.0)[..., None]
    soft = np.maximum(soft, hole[..., None])
    lin = lin * (1 - soft) + fill * soft
    sclera = np.dstack([_linear_to_srgb(lin), open_a * 255.0])

    # iris: the photo's disc, its hidden part painted in from the visible part (never from the whites)
    iris_rgb = rgb.copy()
    vis = disc & opening
    if found and vis.sum() > 3:
        med = np.median(rgb[vis], axis=0)
        iris_rgb[~disc] = med.astype(np.uint8)
        hidden = disc & ~opening
        if hidden.any():
            iris_rgb = cv2.inpaint(iris_rgb, hidden.astype(np.uint8), 3, cv2.INPAINT_TELEA)
        alpha = np.clip(iris.radius + 0.5 - d, 0.0, 1.0)
    else:
        alpha = np.zeros((h, w))
    iris_layer = np.dstack([iris_rgb.astype(np.float64), alpha * 255.0])
    return (np.round(sclera).astype(np.uint8), np.round(iris_layer).astype(np.uint8))


def _check_irises(irises) -> np.ndarray:
    a = np.asarray(irises, np.float64)
    if a.shape != (2, 3) or not np.all(np.isfinite(a)):
        raise ValueError(f"irises must be (2, 3) finite numbers (x, y, radius per eye), got shape {a.shape}")
    if np.any(a[:, 2] < 0):
        raise ValueError(f"iris radii must be >= 0 pixels, got {a[:, 2].tolist()}")
    return a


def eye_look(photo_bgr: np.ndarray, wireframe: Wireframe, irises: np.ndarray | None = None) -> EyeLook:
    """Measure a photo's eyes for the eye shader (see the module docstring).

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    wireframe : Wireframe
        Fitted to the photo; its nodes are the rest pose.
    irises : ndarray of shape (2, 3), optional
        Per eye (0 the image-left one) the iris centre ``(x, y)`` and radius,
        photo pixels, as found in the photo (``facemap.mapping.iris``); a
        radius of 0 on either eye keeps both still (closed or hidden eyes).
        None: the darkest disc in each opening (:func:`find_iris`).

    Raises
    ------
    ValueError
        ``irises`` is not (2, 3) finite numbers with radii >= 0.
    """
    given = None if irises is None else _check_irises(irises)
    wf = wireframe
    nodes = wf.nodes.astype(np.float64)
    h, w = photo_bgr.shape[:2]
    scale = face_frame(wf).scale
    parts = eyeball_parts(wf)
    boxes, layers, irises, centres, rigid, found_iris = [], [], [], [], [], []
    for k, side in enumerate(("l", "r")):
        centre, upper_ring, lower_ring = parts[side]
        opening_pts = nodes[wf.group(f"eye_{side}_opening")]
        ring = nodes[np.r_[upper_ring, lower_ring]]
        width = float(np.ptp(opening_pts[:, 0]))
        # room for the whole iris disc (its top and bottom hide under the lids) and its travel
        pad = _PAD * scale + 0.3 * width
        lo = np.minimum(opening_pts.min(axis=0), ring.min(axis=0)) - pad
        hi = np.maximum(opening_pts.max(axis=0), ring.max(axis=0)) + pad
        x0, y0 = (int(np.clip(np.floor(v), 0, m - 1)) for v, m in zip(lo, (w, h)))
        x1 = int(np.clip(np.ceil(hi[0]), x0 + 1, w))
        y1 = int(np.clip(np.ceil(hi[1]), y0 + 1, h))
        off = np.array([x0, y0], np.float64)
        crop = photo_bgr[y0:y1, x0:x1]
        opening = _poly_mask(opening_pts, crop.shape[:2], off)
        gray = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY).astype(np.float64) / 255.0
        width = float(np.linalg.norm(opening_pts[np.argmax(opening_pts[:, 0])] - opening_pts[np.argmin(opening_pts[:, 0])]))
        if given is None:
            iris = find_iris(cv2.GaussianBlur(gray, (0, 0), 0.7), opening, IRIS_TO_OPENING * width)
        else:
            r = float(given[k, 2])
            # the model's iris: "contrast" 1 (there is one to move) or 0 (the gaze is off)
            iris = Iris(given[k, :2] - off, r if r > 0 else IRIS_TO_OPENING * width, 1.0 if r > 0 else 0.0)
        found_iris.append((crop, opening, iris, off))
        boxes.append((x0, y0, x1 - x0, y1 - y0))
        centres.append(centre)
        rigid.append(lower_ring)
    # the eyes turn together: both move if either shows a clear iris (a shaded eye's darkest disc
    # is still its iris), neither if neither does
    found = max(i.contrast for _, _, i, _ in found_iris) >= _MIN_CONTRAST
    if given is not None:
        found = bool(np.all(given[:, 2] > 0))
    axis = face_frame(wf).u
    travel = []
    for (crop, opening, iris, off), side in zip(found_iris, ("l", "r")):
        layers.append(_eye_layers(crop, opening, iris, found))
        irises.append(Iris(iris.centre + off, iris.radius if found else 0.0, iris.contrast))
        u = nodes[wf.group(f"eye_{side}_opening")] @ axis
        c = float((iris.centre + off) @ axis)
        travel.append((min(0.0, u.min() + iris.radius - c), max(0.0, u.max() - iris.radius - c)))
    boxes = np.array(boxes, np.int64)
    ah = int(boxes[:, 3].max())
    aw = int(boxes[0, 2] + _GAP + boxes[1, 2])
    atlas_x = np.array([0, boxes[0, 2] + _GAP], np.int64)
    sclera = np.zeros((ah, aw, 4), np.uint8)
    iris_atlas = np.zeros((ah, aw, 4), np.uint8)
    for k, (sc, ir) in enumerate(layers):
        bh, bw = sc.shape[:2]
        sclera[:bh, atlas_x[k]:atlas_x[k] + bw] = sc
        iris_atlas[:bh, atlas_x[k]:atlas_x[k] + bw] = ir
    return EyeLook(boxes=boxes, atlas_x=atlas_x, sclera=sclera, iris=iris_atlas, irises=irises,
                   centre=np.array(centres, np.int64), rigid=rigid, rest=nodes,
                   travel=np.array(travel, np.float64), axis=np.asarray(axis, np.float64))
