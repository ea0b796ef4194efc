"""The iris of each eye, found by MediaPipe's iris model run with OpenCV DNN.

MediaPipe Iris (``iris_landmark.tflite``, fetched by ``python
scripts/fetch_models.py``, see :mod:`facemap.mapping.models`) is run with
``cv2.dnn.readNetFromTFLite``; mediapipe itself is not needed.  The
pre- and post-processing re-implements MediaPipe's ``iris_landmark_cpu`` and
``iris_landmark_landmarks_to_roi`` graphs:

* the crop is a square centred between the eye's two corners (iBUG 36/39 and
  42/45, which are Face Mesh's 33/133 and 362/263), rotated so that the corners
  are level, 2.3 times the corner distance on a side (MediaPipe takes 2.3 times
  the corners' axis-aligned box, the same for a level eye), resampled to
  64 x 64 RGB in [0, 1], edge pixels repeated past the photo;
* the model is trained on the image-left eye only: the image-right eye's crop
  is flipped horizontally, and its points flipped back;
* the net returns 71 eye points ``(x, y, z)`` (0-8 the lower lid from corner to
  corner, 9-15 the upper lid between them, then a halo and the brow) and 5
  iris points (the centre, then four on the limbus), in 64-pixel crop units
  with the origin at the crop's top-left corner; they go back to photo pixels
  through the inverse of the crop's affine map.

The net has no confidence output.  Whether an eye is open and shows an iris is
decided from the model's lid contour and the photo's pixels (see
:func:`find_irises`, Notes).

Coordinates follow :mod:`facemap.types`: ``(x, y)`` image pixels, x right,
y down, origin at the top-left corner of the top-left pixel.

References
----------
Ablavatski et al. 2020, "Real-time Pupil Tracking from Monocular Video for
Digital Puppetry", arXiv:2006.11341.
Hashemi et al. 2015, "White-to-white corneal diameter distribution in an adult
population", J. Curr. Ophthalmol. 27:21-24.
"""

from __future__ import annotations

import functools
import hashlib
import threading
import warnings
from dataclasses import dataclass

import cv2
import numpy as np

from .detect_mesh.facemesh import _corner_to_cv
from .models import ModelsMissing, model_path

__all__ = [
    "EyeIris",
    "Irises",
    "find_irises",
    "irises_for",
    "MIN_OPENNESS",
    "MIN_CONTRAST",
    "MIN_VISIBLE",
    "MAX_DEPTH",
    "CROP_SCALE",
]

#: The crop's side over the corner distance (MediaPipe's RectTransformationCalculator scale).
CROP_SCALE = 2.3
_SIZE = 64
_N_EYE = 71
_N_IRIS = 5
#: iBUG 300-W indices of each eye's corners, the pair pointing image-right: image-left eye
#: (outer 36, inner 39), image-right eye (inner 42, outer 45).
_CORNERS = ((36, 39), (42, 45))

#: An eye is open when its lids are apart by at least this share of its width (corner to
#: corner, the model's lid contour, measured across the levelled eye).  Measured on the six
#: development faces and the 38 corpus stills that fit: open eyes 0.15-0.42 (0.15 and 0.18 a
#: squint, ``franck_02888``), closed ones 0.00-0.12 (``franck_03979``, ``franck_04000``); the
#: renderer's blink 1 gives 0.03-0.12 where its lids meet.
MIN_OPENNESS = 0.14
#: ... and the opening's whites (luma, 75th percentile, outside 1.2 iris radii) are brighter
#: than the iris (mean luma inside 0.8 radii) by this share of the whites: open eyes measure
#: 0.24-0.89 (0.24 the squint, 0.25 a pencil drawing), a painted mask's eyes (the iris lighter
#: than its surround) -0.41, a skull mask's 0.00, a dark lens 0.16.
MIN_CONTRAST = 0.2
#: ... and the iris centre sits between the lids: at most this far down from the upper lid to
#: the lower (0 on the upper lid, 1 on the lower, across the levelled eye, at the centre).
#: The upper lid covers the iris's top, so open eyes measure 0.29-0.60; behind sunglasses the
#: model puts the iris on or under the lower lid (0.80 and 1.25 on ``terminator_crop.jpg``).
MAX_DEPTH = 0.7
#: ... and at least this share of the iris disc shows between the lids (a found iris mostly
#: hidden under a drooping lid has too little to move).
MIN_VISIBLE = 0.25


@dataclass(frozen=True, eq=False)
class EyeIris:
    """One eye as the iris model sees it.

    Attributes
    ----------
    centre : ndarray of shape (2,), float64
        The iris centre (x, y), photo pixels.
    radius : float
        The iris radius, photo pixels: the mean distance of the model's four
        limbus points from the centre.
    lids : ndarray of shape (16, 2), float64
        The eye opening, photo pixels: the model's lower lid from corner to
        corner (9 points), then its upper lid back from the second corner's
        side (7 points), a closed polygon.
    openness : float
        The lids' largest gap across the eye over the corner distance.
    contrast : float
        The opening's whites' luma (75th percentile, outside 1.2 radii) less
        the visible iris's (mean, inside 0.8 radii), over the whites' (0 where
        too few pixels show).
    depth : float
        Where the iris centre sits between the lids at its place along the
        eye: 0 on the upper lid, 1 on the lower.
    visible : float
        Share of the iris disc inside the opening, 0..1.
    """

    centre: np.ndarray
    radius: float
    lids: np.ndarray
    openness: float
    contrast: float
    visible: float
    depth: float

    def __post_init__(self) -> None:
        c = np.array(self.centre, np.float64).reshape(-1)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"centre must be 2 finite numbers, got {self.centre!r}")
        lids = np.array(self.lids, np.float64)
        if lids.shape != (16, 2):
            raise ValueError(f"lids must have shape (16, 2), got {lids.shape}")
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"radius must be positive, got {self.radius}")
        c.setflags(write=False)
        lids.setflags(write=False)
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "lids", lids)

    @property
    def why_not_open(self) -> str | None:
        """None for an open eye showing its iris, else the reason in words."""
        if self.openness < MIN_OPENNESS:
            return f"closed (lids {self.openness:.2f} of the eye's width apart, under {MIN_OPENNESS})"
        if self.contrast < MIN_CONTRAST:
            return f"no iris to see (whites {self.contrast:.0%} brighter than the iris, under {MIN_CONTRAST:.0%})"
        if not -0.1 <= self.depth <= MAX_DEPTH:
            return f"no iris between the lids (its centre at {self.depth:.2f} of the way down, not in -0.1..{MAX_DEPTH}: sunglasses?)"
        if self.visible < MIN_VISIBLE:
            return f"iris hidden ({self.visible:.0%} of it between the lids, under {MIN_VISIBLE:.0%})"
        return None

    @property
    def is_open(self) -> bool:
        return self.why_not_open is None


@dataclass(frozen=True, eq=False)
class Irises:
    """Both eyes of a face: index 0 the image-left eye, 1 the image-right eye.

    Attributes
    ----------
    eyes : tuple of EyeIris
    gaze : bool
        Whether the gaze may move the irises: both eyes open (a closed or
        hidden eye turns it off for the face, with a note).
    notes : tuple of str
        Why the gaze is off, in words; empty when it is on.
    """

    eyes: tuple[EyeIris, EyeIris]
    gaze: bool
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.eyes) != 2:
            raise ValueError(f"eyes must hold 2 eyes, got {len(self.eyes)}")

    def as_array(self) -> np.ndarray:
        """(2, 3) float64: per eye ``(x, y, radius)``, photo pixels; radius 0 where the gaze is off.

        The form :func:`facemap.look.eyes.eye_look` takes.  Both eyes get the mean of the two
        radii: irises are one size (11.7 +- 0.5 mm, Hashemi et al. 2015) and the model's
        radius of one eye varies by about 10 % with the crop, more than two eyes of one face
        differ in the photo.
        """
        r = float(np.mean([e.radius for e in self.eyes])) if self.gaze else 0.0
        return np.array([[*e.centre, r] for e in self.eyes], np.float64)


@functools.lru_cache(maxsize=1)
def _net() -> cv2.dnn.Net:
    # raises ModelsMissing with the how-to-fetch message (not cached: lru_cache keeps results only)
    return cv2.dnn.readNetFromTFLite(str(model_path("iris_landmark")))


# cv2.dnn.Net objects are not safe to share between threads mid-forward.
_NET_LOCK = threading.Lock()


def _to_crop(a: np.ndarray, b: np.ndarray, flip: bool) -> np.ndarray:
    """2x3 affine (pixel-corner coordinates) from photo pixels to the 64-pixel crop of corners a -> b."""
    v = b - a
    s = _SIZE / (CROP_SCALE * float(np.hypot(*v)))
    ang = float(np.arctan2(v[1], v[0]))
    co, si = np.cos(ang), np.sin(ang)
    m = np.array([[co, si], [-si, co]]) * s  # level the corners
    if flip:
        m = np.diag([-1.0, 1.0]) @ m
    t = np.full(2, _SIZE / 2) - m @ ((a + b) / 2)
    return np.hstack([m, t[:, None]])


def _run_eye(image: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(71, 2) eye points and (5, 2) iris points, crop pixels, for the crop ``m``."""
    crop = cv2.warpAffine(image, _corner_to_cv(m), (_SIZE, _SIZE), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
    blob = (cv2.cvtColor(crop, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0).transpose(2, 0, 1)[None]
    net = _net()
    with _NET_LOCK:
        net.setInput(np.ascontiguousarray(blob))
        outs = net.forward(net.getUnconnectedOutLayersNames())
    eye = next(o for o in outs if o.size == _N_EYE * 3).reshape(_N_EYE, 3)[:, :2]
    iris = next(o for o in outs if o.size == _N_IRIS * 3).reshape(_N_IRIS, 3)[:, :2]
    return eye.astype(np.float64), iris.astype(np.float64)


def _openness(lids_crop: np.ndarray) -> float:
    """The lids' largest gap across the levelled eye (crop pixels, unflipped or flipped alike)
    over the corner distance."""
    lower = lids_crop[0:9]
    upper = np.r_[lids_crop[0:1], lids_crop[9:16], lids_crop[8:9]]
    x0, x1 = sorted((lower[0, 0], lower[-1, 0]))
    width = float(np.hypot(*(lower[-1] - lower[0])))
    if width <= 0:
        return 0.0
    xs = np.linspace(x0, x1, 33)[1:-1]
    lo = np.interp(xs, *_ascending(lower))
    up = np.interp(xs, *_ascending(upper))
    return float(max(0.0, np.max(lo - up)) / width)


def _depth(lids: np.ndarray, centre: np.ndarray, down: np.ndarray) -> float:
    """Where ``centre`` sits between the lids (0 upper, 1 lower), across the levelled eye.

    ``down`` is the unit vector down the face (from the eyes towards the mouth), so a rolled or
    upside-down face is measured as an upright one.
    """
    a, b = lids[0], lids[8]
    u = (b - a) / max(float(np.hypot(*(b - a))), 1e-9)
    v = np.asarray(down, np.float64)
    lower = lids[0:9]
    upper = np.r_[lids[0:1], lids[9:16][::-1], lids[8:9]]
    cu, cv = (centre - a) @ u, (centre - a) @ v
    lo = np.interp(cu, *_ascending(np.c_[(lower - a) @ u, (lower - a) @ v]))
    up = np.interp(cu, *_ascending(np.c_[(upper - a) @ u, (upper - a) @ v]))
    if lo - up < 1e-6:
        return float("inf") if cv > up else float("-inf")
    return float((cv - up) / (lo - up))


def _ascending(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    o = np.argsort(p[:, 0], kind="stable")
    return p[o, 0], p[o, 1]


def _measure(gray: np.ndarray, lids: np.ndarray, centre: np.ndarray, radius: float) -> tuple[float, float]:
    """(contrast, visible share) of one eye on the photo's luma (0..1)."""
    r = max(radius, 1.0)
    pts = np.r_[lids, [centre - 1.5 * r, centre + 1.5 * r]]
    h, w = gray.shape
    x0, y0 = np.clip(np.floor(pts.min(axis=0)).astype(int) - 2, 0, [w - 1, h - 1])
    x1, y1 = np.clip(np.ceil(pts.max(axis=0)).astype(int) + 2, [x0 + 1, y0 + 1], [w, h])
    g = gray[y0:y1, x0:x1]
    m = np.zeros(g.shape, np.uint8)
    p = np.round((lids - (x0, y0) - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(m, [p.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=4)
    opening = m.astype(bool)
    yy, xx = np.mgrid[y0:y1, x0:x1] + 0.5
    d = np.hypot(xx - centre[0], yy - centre[1])
    disc = d <= r
    visible = float((disc & opening).sum() / max(disc.sum(), 1))
    whites = opening & (d > 1.2 * r)
    seen = opening & (d <= 0.8 * r)
    if whites.sum() < 4 or seen.sum() < 4:
        return 0.0, visible
    white = float(np.percentile(g[whites], 75))
    return (white - float(g[seen].mean())) / max(white, 0.05), visible


def find_irises(image_bgr: np.ndarray, ibug68: np.ndarray, *, refine: int = 2) -> Irises:
    """Find the iris of both eyes with MediaPipe's iris model.

    Parameters
    ----------
    image_bgr : ndarray of shape (H, W, 3), uint8
        The photo, BGR.
    ibug68 : ndarray of shape (68, 2)
        The face's iBUG 300-W landmarks, photo pixels (only the eye corners
        36, 39, 42 and 45 are used: they place the model's crops).
    refine : int
        Passes run again on a crop placed by the previous pass's eye corners
        (0: only the crop from the landmarks).

    Returns
    -------
    Irises
        Both eyes, and whether the gaze may move them (with notes when not).

    Raises
    ------
    ValueError
        The image is not (H, W, 3) uint8, or the landmarks are not (68, 2)
        finite numbers, or an eye's corners coincide.
    ModelsMissing
        The iris model is not installed (the message says how to fetch it).

    Notes
    -----
    An eye counts as open, and its iris as there to move, when all four hold
    (:data:`MIN_OPENNESS`, :data:`MIN_CONTRAST`, :data:`MAX_DEPTH`, :data:`MIN_VISIBLE`):

    * the model's lids are apart by at least 0.14 of the eye's width.  The
      model draws lids on any crop, closed eyes included, and those are
      reliable: open eyes measure 0.15-0.42 and closed ones 0.00-0.12;
    * the opening's whites are brighter than the iris by at least 20 % of
      their luma (a mask's painted eyes, a dark lens fail);
    * the iris centre lies between the lids, no lower than 0.7 of the way
      down.  The model puts an iris in every crop, sunglasses included, but
      behind a dark lens it lands on or under the lower lid;
    * at least a quarter of the iris disc shows between the lids.

    The gaze is off for the face when either eye fails (a note says which and
    why): a closed or hidden eye has no iris of the photo to move, and one eye
    looking about while the other stays still looks wrong.
    """
    if not isinstance(image_bgr, np.ndarray) or image_bgr.dtype != np.uint8 or image_bgr.ndim != 3 \
            or image_bgr.shape[2] != 3:
        raise ValueError(f"image must be an (H, W, 3) uint8 BGR array, got "
                         f"{getattr(image_bgr, 'shape', type(image_bgr).__name__)} "
                         f"{getattr(image_bgr, 'dtype', '')}")
    pts = np.asarray(ibug68, np.float64)
    if pts.shape != (68, 2) or not np.all(np.isfinite(pts)):
        raise ValueError(f"ibug68 must be 68 finite (x, y) points, got shape {pts.shape}")
    image = np.ascontiguousarray(image_bgr)
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(np.float64) / 255.0
    eyes, notes = [], []
    # down the face: across the eye line, towards the mouth (the photo's down only on an upright face)
    line = pts[45] - pts[36]
    down = np.array([-line[1], line[0]]) / max(float(np.hypot(*line)), 1e-9)
    if (pts[48:68].mean(axis=0) - pts[36:48].mean(axis=0)) @ down < 0:
        down = -down
    for k, (i, j) in enumerate(_CORNERS):
        a, b = pts[i], pts[j]
        if np.hypot(*(b - a)) < 1.0:
            raise ValueError(f"eye corners {i} and {j} coincide ({a} and {b})")
        m = _to_crop(a, b, flip=k == 1)
        eye, iris = _run_eye(image, m)
        for _ in range(refine):
            # again on a crop placed by the model's own corners (points 0 and 8; the right eye's
            # are flipped back, so its 8 is the image-left one), as MediaPipe's tracker re-crops
            # from the last frame's landmarks: the crop follows the eye, not the landmarker's guess
            inv = cv2.invertAffineTransform(m)
            c0, c8 = eye[[0, 8]] @ inv[:, :2].T + inv[:, 2]
            shift = (c0 + c8) / 2 - (a + b) / 2
            m = _to_crop(a + shift, b + shift, flip=k == 1)
            eye, iris = _run_eye(image, m)
        inv = cv2.invertAffineTransform(m)
        to_photo = lambda q, inv=inv: q @ inv[:, :2].T + inv[:, 2]  # noqa: E731
        lids_crop = np.r_[eye[0:9], eye[15:8:-1]]
        lids = to_photo(lids_crop)
        ip = to_photo(iris)
        centre = ip[0]
        radius = float(np.mean(np.hypot(*(ip[1:] - centre).T)))
        contrast, visible = _measure(gray, lids, centre, radius)
        e = EyeIris(centre=centre, radius=max(radius, 1e-3), lids=lids, openness=_openness(eye[:16]),
                    contrast=contrast, visible=visible, depth=_depth(lids, centre, down))
        eyes.append(e)
        why = e.why_not_open
        if why is not None:
            notes.append(f"{('image-left', 'image-right')[k]} eye {why}: the gaze is off for this face")
    return Irises(eyes=(eyes[0], eyes[1]), gaze=not notes, notes=tuple(notes))


def irises_for(photo_bgr: np.ndarray, wireframe) -> np.ndarray | None:
    """The irises in the form the renderer takes, or None where the model is missing.

    Parameters
    ----------
    photo_bgr : ndarray of shape (H, W, 3), uint8
    wireframe : Wireframe
        Fitted to the photo (its iBUG nodes place the eye crops).

    Returns
    -------
    ndarray of shape (2, 3) or None
        :meth:`Irises.as_array` (radius 0 where the gaze is off: each note is
        issued as a ``UserWarning``), or None when the iris model is not
        installed (a ``RuntimeWarning`` says how to fetch it; the renderer then
        looks for the darkest disc in each eye itself).
    """
    points = np.ascontiguousarray(wireframe.ibug_points())
    photo = np.ascontiguousarray(photo_bgr)
    try:
        model = str(model_path("iris_landmark"))
        # A batch worker, the kiosk and the editor ask again for every video or face reload of the same
        # photo: the net's six runs cost a job more than its speech and its set-up together.
        key = hashlib.sha256(str((model, photo.dtype.str, photo.shape, points.dtype.str)).encode()
                             + photo.tobytes() + points.tobytes()).digest()
        with _MEMO_LOCK:
            kept = _MEMO.pop(key, None)
            if kept is not None:
                _MEMO[key] = kept  # the most recent last
        if kept is None:
            found = find_irises(photo_bgr, points)
            kept = (found.as_array(), found.notes)
            with _MEMO_LOCK:
                _MEMO[key] = kept
                while len(_MEMO) > _MEMO_SIZE:
                    del _MEMO[next(iter(_MEMO))]
    except ModelsMissing as exc:
        warnings.warn(f"{exc}\nFalling back to the darkest disc in each eye.", RuntimeWarning, stacklevel=2)
        return None
    for note in kept[1]:
        warnings.warn(note, UserWarning, stacklevel=2)
    return kept[0].copy()


# irises_for's last answers, by the photo's pixels and the iBUG points (oldest first)
_MEMO: dict[bytes, tuple[np.ndarray, tuple[str, ...]]] = {}
_MEMO_SIZE = 8
_MEMO_LOCK = threading.Lock()
