"""Fit the wireframe to a photo: US patent 6,016,148 (Kang & Waters), step by step.

1. Detect eyes, brows and mouth (and, with the ``mesh`` detector, 68 landmarks).
2. Place the reference wireframe (the composite face's) on the target:
   ``init="affine"``: the patent's least-squares shift + scale in x and y from
   the reference's features to the detected ones;  ``init="landmarks"``: a
   thin-plate spline through all 68 corresponding landmarks.
3. Crop the target around brows, eyes and mouth plus a margin, equalize,
   resize to 200 x 200; the reference is sampled into the same crop through
   the step-2 map (for the affine that *is* a crop of the reference by the
   same box logic, since a shift + scale maps boxes onto boxes).
4. Register the two crops with spline-based registration (Szeliski &
   Coughlan) and move each node by the displacement at its position.  Near
   nodes that a landmark already fixes the displacement is faded out: across
   different people intensity registration finds wrong correspondences
   (``shared/research/registration-across-people.md``), so it only refines
   the nodes between landmarks.
5. Map crop coordinates back to the photo and re-tile the border ring onto
   the photo's frame.

A face rolled more than :data:`LEVEL_ABOVE` degrees (the ``mesh`` detector
finds faces at any roll, upside down too) is fitted on a copy of the photo
turned about the face so that its eye line is level, as the crop and the
registration expect; the nodes are then turned back, so that the fit is in
the photo's own pixels (a rotation keeps every triangle's orientation, so the
mesh is as fold-free as the level fit), and the border ring is re-tiled on
the photo's frame.  A face turned (yawed) more than :data:`YAW_NOTE_ABOVE`
degrees is still fitted, with a note: its far side is compressed.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from .._paths import REFERENCE
from ._runtime import keep_heap, single_threaded_cv
from .affine import AxisAffine
from .crop import CropBox, feature_box
from .detect import DETECTORS, detect
from .features import features_from_ibug68, yaw_from_ibug68
from ..errors import FeatureError
from ..store.fitfile import Fit
from ..image import load_image
from ..types import Features, Landmarks, Wireframe
from ..warp import ThinPlateSpline
from ..wireframe import SURROUND_REACH, load_wireframe, retile_surround

INITS = ("affine", "landmarks")
#: Faces whose eye line is rolled more than this (degrees) are fitted levelled.
LEVEL_ABOVE = 15.0
#: Faces turned more than this (degrees, :func:`facemap.mapping.features.yaw_from_ibug68`) get a note.
YAW_NOTE_ABOVE = 40.0


@dataclass(frozen=True)
class FitConfig:
    """Tunables of :func:`fit`; every field is checked.

    Attributes
    ----------
    detector : {"mesh", "classic"}
    init : {"affine", "landmarks"} or None
        None picks ``landmarks`` when the detector measured them, else ``affine``.
    register : bool
        Refine with spline-based registration (patent step 470).
    spacing : int
        Control-vertex spacing at 200 x 200, pixels.
    levels : int
        Pyramid levels of the registration.
    smoothness : float
        Weight of the smoothness term between neighbouring control vertices.
    data : str
        Registration data term (``intensity``, ``gradient``, ``normalized``).
    margin_px : float
        Crop margin at a 100-px eye distance (scaled with the face).
    protect : float
        Radius, in eye distances, around landmark-fixed nodes within which the
        registration's displacement fades to zero (``landmarks`` init only).
    max_shift : float
        Largest registration displacement applied to any node, eye distances.
    rtol : float
        The finest registration level stops once a step lowers its energy by
        less than this fraction (``register(rtol=...)``); 0 runs its full
        count.  The coarser levels always run theirs: stopping them at 1-2 %
        moved the registered nodes by up to 0.04-0.06 eye distances (on the
        corpus and the development faces), while stopping the finest at 3 %
        (2.0 of its 3 iterations on average) moved them at most 0.0033
        (95th percentile 0.0004) and left the NME unchanged.
    """

    detector: str = "mesh"
    init: str | None = None
    register: bool = True
    spacing: int = 8
    levels: int = 3
    smoothness: float = 300.0
    data: str = "normalized"
    margin_px: float = 20.0
    protect: float = 0.25
    max_shift: float = 0.15
    rtol: float = 0.03

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise ValueError(f"detector must be one of {DETECTORS}, got {self.detector!r}")
        if self.init is not None and self.init not in INITS:
            raise ValueError(f"init must be one of {INITS} or None, got {self.init!r}")
        if not (2 <= self.spacing <= 50):
            raise ValueError(f"spacing must be 2-50 px, got {self.spacing}")
        if not (1 <= self.levels <= 5):
            raise ValueError(f"levels must be 1-5, got {self.levels}")
        if self.smoothness < 0 or self.margin_px < 0 or self.protect < 0 or self.max_shift < 0:
            raise ValueError("smoothness, margin_px, protect and max_shift must be >= 0")
        if not 0 <= self.rtol < 1:
            raise ValueError(f"rtol must be in [0, 1), got {self.rtol}")


@dataclass(frozen=True, eq=False)
class Reference:
    """The composite reference face and its wireframe.

    Attributes
    ----------
    gray : ndarray of shape (H, W), uint8
    wireframe : Wireframe
        Nodes in the reference image's pixels.
    """

    gray: np.ndarray
    wireframe: Wireframe

    @property
    def features(self) -> np.ndarray:
        return features_from_ibug68(self.wireframe.ibug_points())


def load_reference(directory: str | os.PathLike | None = None) -> Reference:
    """Load ``face.png`` + ``face.json`` from a composite directory (default: bundled)."""
    d = Path(directory) if directory is not None else REFERENCE
    return _load_reference(str(d))


@lru_cache(maxsize=4)
def _load_reference(d: str) -> Reference:
    img = cv2.imread(str(Path(d) / "face.png"), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise FileNotFoundError(f"{d}: no reference face.png (run scripts/make_reference.py)")
    return Reference(gray=img, wireframe=load_wireframe(Path(d) / "face.json"))


def fit(image, *, config: FitConfig | None = None, reference: Reference | None = None, face: int = 0,
        **kw) -> Fit:
    """Fit the wireframe to a face in ``image`` (the largest by default).

    Parameters
    ----------
    image : path or ndarray of shape (H, W, 3), uint8 BGR
        Anything :func:`facemap.image.load_image` reads.
    config : FitConfig, optional
        Or pass its fields as keywords (``fit(img, detector="classic")``).
    reference : Reference, optional
        Composite reference face; default the bundled one.
    face : int, optional
        Which face: 0 (default) the largest, then by size, as
        :func:`facemap.mapping.detect_mesh.find_faces` lists them
        (``facemap faces PHOTO``).  A face at any roll, or upside down, is
        fitted the right way up.

    Raises
    ------
    facemap.errors.NoFaceFound
        No face; :class:`facemap.errors.FaceIndexError` when there are fewer
        faces than `face` asks for.
    facemap.errors.FeatureError
        The features found cannot be a face's.

    Returns
    -------
    Fit
        Wireframe nodes in the photo's pixels, landmarks, per-stage timings in
        ms (``load``, ``detect``, ``init``, ``crop``, ``register``, ``apply``,
        ``total``) and registration residuals.

    References
    ----------
    Kang & Waters, US patent 6,016,148, "Automated mapping of facial images to
    animation wireframes topologies", 2000.
    R. Szeliski and J. Coughlan, "Spline-based image registration", IJCV 22(3), 1997.
    """
    cfg = config if config is not None else FitConfig(**kw)
    if config is not None and kw:
        raise ValueError("pass either config= or keyword fields, not both")
    ref = reference if reference is not None else load_reference()
    # OpenCV's pool costs more than it gains on a fit's small images, and a heap that hands its top back
    # to the kernel faults it all in again on the next fit (see facemap.mapping._runtime)
    keep_heap()
    with single_threaded_cv():
        return _fit(image, cfg, ref, face)


def _fit(image, cfg: FitConfig, ref: Reference, face: int) -> Fit:
    times: dict[str, float] = {}
    t_all = time.perf_counter()

    t = time.perf_counter()
    bgr = load_image(image)
    h, w = bgr.shape[:2]
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    times["load"] = _ms(t)

    t = time.perf_counter()
    lm_photo = detect(bgr, detector=cfg.detector, face=face)
    # a rolled face is fitted on a levelled copy of the photo (see the module's notes)
    level = _Level.of(lm_photo, w, h)
    if level is not None:
        gray = level.warp(gray)
    lm = lm_photo if level is None else level.landmarks(lm_photo)
    times["detect"] = _ms(t)

    t = time.perf_counter()
    init = cfg.init or ("landmarks" if lm.ibug68 is not None else "affine")
    if init == "landmarks" and lm.ibug68 is None:
        raise ValueError(f"init='landmarks' needs 68 landmarks; the {lm.scheme} detector gives only features")
    ref_nodes = ref.wireframe.nodes.astype(np.float64)
    if init == "affine":
        fwd = AxisAffine.from_estimate(ref.features, lm.features.points, np.maximum(lm.features.confidence, 0.05))
        back = fwd.inverse()
    else:
        fwd = ThinPlateSpline.from_estimate(ref.wireframe.ibug_points(), lm.ibug68, smoothing=1e-3)
        back = ThinPlateSpline.from_estimate(lm.ibug68, ref.wireframe.ibug_points(), smoothing=1e-3)
    nodes = fwd(ref_nodes)
    times["init"] = _ms(t)

    res_before = res_after = float("nan")
    registered = False
    if cfg.register:
        t = time.perf_counter()
        box = feature_box(lm.features.points, margin_px=cfg.margin_px)
        target_crop = _sample_equalized(gray, box.pixel_centres(), _blur_for(box))
        ref_pos = _dense_map(back, box)
        ref_crop = _sample_equalized(ref.gray, ref_pos, _ref_blur(ref_pos))
        times["crop"] = _ms(t)

        t = time.perf_counter()
        from .registration import register

        reg = register(ref_crop, target_crop, spacing=cfg.spacing, levels=cfg.levels,
                       smoothness=cfg.smoothness, data=cfg.data, rtol=(0.0,) * (cfg.levels - 1) + (cfg.rtol,))
        times["register"] = _ms(t)
        res_before, res_after = reg.residual_before, reg.residual_after

        t = time.perf_counter()
        nodes = _apply_field(nodes, reg.field, box, ref.wireframe, lm, init, cfg)
        registered = True
        times["apply"] = _ms(t)

    from .contours import curve_lips

    nodes, notes = _fold_free(curve_lips(nodes, ref.wireframe), ref.wireframe)
    if level is not None:
        nodes = level.to_photo(nodes)
    # in the photo's frame, after turning back: the ring must tile the photo's own border
    wf = retile_surround(ref.wireframe.with_nodes(nodes.astype(np.float32)), w, h, reach=SURROUND_REACH)
    times["total"] = _ms(t_all)
    return Fit(
        wireframe=wf, width=w, height=h, features=lm_photo.features.points, detector=lm.scheme, init=init,
        registered=registered, timings_ms=times, residual_before=res_before, residual_after=res_after,
        landmarks=lm_photo, notes=lm_photo.notes + notes + _pose_notes(lm_photo),
    )


def _pose_notes(lm: Landmarks) -> tuple[str, ...]:
    """Notes on a face fitted but upside down, lying on its side or turned away."""
    notes = []
    roll = _roll_deg(lm.features.points)
    if abs(roll) > 135:
        notes.append("the face is upside down; it was fitted the right way up")
    elif abs(roll) > 45:
        notes.append(f"the face is rolled {roll:.0f} degrees; it was fitted levelled")
    if lm.ibug68 is not None:
        yaw = yaw_from_ibug68(lm.ibug68)
        if abs(yaw) > YAW_NOTE_ABOVE:
            side = "right" if yaw > 0 else "left"
            notes.append(f"the face is turned about {abs(yaw):.0f} degrees to the image's {side}; "
                         "its far side is compressed (a frontal photo fits best)")
    return tuple(notes)


def _roll_deg(features: np.ndarray) -> float:
    """Angle of the eye line (image-left eye to image-right eye as upright), degrees, y down."""
    v = np.asarray(features[1], np.float64) - np.asarray(features[0], np.float64)
    return float(np.degrees(np.arctan2(v[1], v[0])))


@dataclass(frozen=True, eq=False)
class _Level:
    """The photo turned about a face so that its eye line is level.

    Attributes
    ----------
    matrix : ndarray of shape (2, 3)
        Photo pixels -> levelled pixels (pixel-corner coordinates, x right, y down).
    size : tuple of 2 int
        ``(width, height)`` of the levelled canvas: the whole turned photo.
    """

    matrix: np.ndarray
    size: tuple[int, int]

    @classmethod
    def of(cls, lm: Landmarks, w: int, h: int) -> _Level | None:
        """The levelling of `lm`'s face, or None when it is within :data:`LEVEL_ABOVE` degrees of level."""
        roll = _roll_deg(lm.features.points)
        if abs(roll) <= LEVEL_ABOVE:
            return None
        t = np.radians(-roll)
        c, s = np.cos(t), np.sin(t)
        r = np.array([[c, -s], [s, c]])
        centre = lm.features.points.astype(np.float64).mean(axis=0)
        corners = (np.array([[0, 0], [w, 0], [0, h], [w, h]], float) - centre) @ r.T
        lo, hi = np.floor(corners.min(0)), np.ceil(corners.max(0))
        # p -> r (p - centre) - lo: the whole turned photo on a canvas from (0, 0)
        m = np.hstack([r, (-r @ centre - lo)[:, None]])
        return cls(matrix=m, size=(int(hi[0] - lo[0]), int(hi[1] - lo[1])))

    def warp(self, image: np.ndarray) -> np.ndarray:
        """`image` (photo pixels) resampled onto the levelled canvas, edge pixels repeated."""
        a, t = self.matrix[:, :2], self.matrix[:, 2]
        cv_m = np.hstack([a, (t + a.sum(axis=1) * 0.5 - 0.5)[:, None]])  # pixel corners -> OpenCV's centres
        return cv2.warpAffine(image, cv_m, self.size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def to_level(self, p: np.ndarray) -> np.ndarray:
        return np.asarray(p, np.float64) @ self.matrix[:, :2].T + self.matrix[:, 2]

    def to_photo(self, p: np.ndarray) -> np.ndarray:
        a, t = self.matrix[:, :2], self.matrix[:, 2]
        return (np.asarray(p, np.float64) - t) @ a  # a is a rotation: its inverse is its transpose

    def landmarks(self, lm: Landmarks) -> Landmarks:
        """`lm` in the levelled canvas's pixels."""
        x, y, bw, bh = lm.features.face_box
        box = self.to_level(np.array([[x, y], [x + bw, y], [x, y + bh], [x + bw, y + bh]]))
        lo, hi = box.min(0), box.max(0)
        feats = Features(points=self.to_level(lm.features.points), confidence=lm.features.confidence,
                         face_box=(lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]))
        return Landmarks(
            features=feats,
            ibug68=None if lm.ibug68 is None else self.to_level(lm.ibug68),
            points=None if lm.points is None else self.to_level(lm.points),
            scheme=lm.scheme, n_faces=lm.n_faces, notes=lm.notes,
        )


# Past these the untangled mesh is no longer the face the detector found: the landmarks cross each
# other (a mask, a drawing, a detection on something that is not a face), so the fit is refused.
_MAX_BLEND = 0.5
_MAX_LANDMARK_SHIFT = 0.3  # eye distances


def _fold_free(nodes: np.ndarray, wf: Wireframe) -> tuple[np.ndarray, tuple[str, ...]]:
    """Nodes with no folded skin triangle (:func:`contours.untangle`), and a note if any had to be undone."""
    from .contours import untangle

    u = untangle(nodes, wf)
    if u.blend > _MAX_BLEND or u.landmark_shift > _MAX_LANDMARK_SHIFT:
        raise FeatureError(f"the landmarks found do not form a face that can be meshed ({u.folded} triangles "
                           f"folded; undoing them moves a landmark {u.landmark_shift:.2f} eye distances)")
    if not u.folded:
        return u.nodes, ()
    return u.nodes, (f"{u.folded} folded triangles of the fit undone (landmarks moved up to "
                     f"{u.landmark_shift:.2f} eye distances)",)


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0


def _dense_map(back, box: CropBox) -> np.ndarray:
    """``back`` evaluated at every crop pixel centre: (S, S, 2) float32, image pixels.

    Evaluated exactly at every pixel: a thin-plate spline through the 68
    landmarks bends too sharply between the closely spaced lip landmarks to be
    interpolated from a coarser grid (on the corpus, bilinear from a 2-px grid
    was off by up to 3.7 px and Catmull-Rom from it by up to 2.6 px, next to
    closed lips), so :meth:`facemap.warp.ThinPlateSpline.grid32` evaluates it
    on the crop's pixel grid in float32 (within 0.004 px of float64 on the
    corpus), with OpenBLAS held at one thread (its spinning pool took 4x the
    CPU time on these small matmuls).
    """
    from ._spline_solver import single_threaded_blas

    if isinstance(back, ThinPlateSpline):
        with single_threaded_blas():
            return back.grid32(*box.pixel_axes())
    pts = box.pixel_centres()
    return np.asarray(back(pts.reshape(-1, 2)), np.float32).reshape(pts.shape)


def _blur_for(box: CropBox) -> float:
    s = min(box.scale)
    return 0.0 if s >= 1 else 0.5 * (1 / s - 1)


def _ref_blur(pos: np.ndarray) -> float:
    d = np.diff(pos.astype(np.float32, copy=False), axis=1)
    step = float(np.median(np.hypot(d[..., 0], d[..., 1])))
    return 0.0 if step <= 1 else 0.5 * (step - 1)


def _sample_equalized(gray: np.ndarray, positions: np.ndarray, sigma: float) -> np.ndarray:
    """``gray`` blurred (Gaussian, `sigma` px; none below 0.3) and sampled bilinearly at
    `positions` (S, S, 2), image pixels (centres at +0.5), then histogram-equalized: (S, S) uint8.

    Only the part of ``gray`` the positions reach (plus the blur's reach) is
    blurred; the result is the same as blurring all of it.
    """
    p = positions.astype(np.float32) - 0.5
    h, w = gray.shape[:2]
    blur = sigma > 0.3
    # 4 sigma covers OpenCV's kernel for uint8 (radius ~3 sigma); +2 for the bilinear neighbour
    reach = int(np.ceil(4.0 * sigma)) + 2 if blur else 2
    # per coordinate: numpy reduces an (N, 2) array along axis 0 about 30x slower (1 ms here)
    px, py = p[..., 0], p[..., 1]
    lo = np.floor([px.min(), py.min()]).astype(int) - reach
    hi = np.ceil([px.max(), py.max()]).astype(int) + reach + 1
    x0, y0 = min(max(lo[0], 0), w - 1), min(max(lo[1], 0), h - 1)
    x1, y1 = max(min(hi[0], w), x0 + 1), max(min(hi[1], h), y0 + 1)
    src = gray[y0:y1, x0:x1]
    if blur:
        src = cv2.GaussianBlur(src, (0, 0), sigma)
    if x0 or y0:
        p = p - np.array([x0, y0], np.float32)
    c = cv2.remap(src, p[..., 0], p[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return cv2.equalizeHist(c)


def _apply_field(nodes: np.ndarray, field: np.ndarray, box: CropBox, wf: Wireframe, lm: Landmarks,
                 init: str, cfg: FitConfig) -> np.ndarray:
    """Move nodes by the registration field (crop pixels) and map back to the photo."""
    from .registration import sample_field

    c = box.to_crop(nodes)
    d = sample_field(field, c - 0.5).astype(np.float64)  # field[r, c] sits at pixel centre (c+.5, r+.5)
    size = box.size
    # fade out towards the crop's edge, where the field is extrapolated
    edge = np.minimum.reduce([c[:, 0], c[:, 1], size - c[:, 0], size - c[:, 1]])
    wgt = np.clip(edge / (0.1 * size), 0, 1)
    iod = float(np.linalg.norm(lm.features.points[1] - lm.features.points[0]))
    if init == "landmarks" and cfg.protect > 0:
        fixed = box.to_crop(nodes[wf.ibug68])
        # per coordinate: the same sums as np.linalg.norm(..., axis=2), 15x faster than its reduce over pairs
        dx, dy = c[:, 0, None] - fixed[None, :, 0], c[:, 1, None] - fixed[None, :, 1]
        dist = np.sqrt(dx * dx + dy * dy).min(axis=1)
        r = cfg.protect * iod * np.mean(box.scale)
        wgt *= 1 - np.exp(-((dist / r) ** 2))
    # the border ring and margin stay with the global placement
    for g in ("border", "margin"):
        wgt[wf.group(g)] = 0
    d *= wgt[:, None]
    lim = cfg.max_shift * iod * np.mean(box.scale)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where(n > lim, d * lim / np.maximum(n, 1e-9), d)
    return box.from_crop(c + d)
