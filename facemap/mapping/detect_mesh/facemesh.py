"""Learned face detection and 468-point face mesh: MediaPipe's models run by OpenCV DNN.

Two TensorFlow Lite networks from MediaPipe (fetched by
``python scripts/fetch_models.py``, see :mod:`facemap.mapping.models`) are run with
``cv2.dnn.readNetFromTFLite``; mediapipe itself is not needed.  The pre- and
post-processing re-implements what MediaPipe's ``face_detection_short_range``
and ``face_landmark_front`` graphs do around the networks:

BlazeFace, short range
    The image is letterboxed (scaled to fit, centred, black bars) into a
    128 x 128 RGB tensor in [-1, 1].  The net scores 896 SSD anchors (a 16 x 16
    grid at stride 8 with 2 anchors per cell, and an 8 x 8 grid at stride 16
    with 6) and regresses 16 numbers per anchor: box centre offset, box size,
    and 6 keypoints, in input pixels relative to the anchor centre.  Scores
    are sigmoids of clipped logits; overlapping boxes are merged by MediaPipe's
    weighted non-maximum suppression (score-weighted mean of every box that
    overlaps the best one by IoU > 0.3).

Face Mesh
    A square crop around the face, rotated so that the eye line is horizontal
    and 1.5 times the size of the face box (as MediaPipe does), is resampled to
    192 x 192 RGB in [0, 1].  The net returns 468 points ``(x, y, z)`` in crop
    pixels and a face-presence logit.  The first crop comes from the
    detector's box and eye keypoints; by default the crop is then recomputed
    once from the mesh itself (eye corners 33 and 263 for the angle, the
    extent of the points in the eye-levelled frame for the box, again times
    1.5), as MediaPipe's tracker derives the next video frame's crop from the
    landmarks; it is tighter and steadier than the detector's coarse box.
    Points are mapped back to image pixels through the inverse of the crop's
    affine map.  Faces cut by the photo's border are handled by repeating
    edge pixels in the crop.

Turned and upside-down faces
    BlazeFace is trained on upright faces.  Shown one lying on its side or
    upside down it often still fires, with a low score (0.5-0.84 measured on
    the corpus stills turned by 90, 180 and 270 degrees) and keypoints of an
    upright face placed on the chin and nose, and the mesh net then fits an
    upright face there, with a plausible-looking geometry and presence
    score.  Upright portraits score 0.83-0.99.  So a detection scoring below
    :data:`_SURE_UPRIGHT` (0.85), or whose mesh is turned more than 60
    degrees or fails the face-geometry check in its own frame, is looked at
    again in a window around it turned by 90, 180 and 270 degrees; of the
    meshes the net confirms whose eyes, brows and mouth make a face in their
    own frame, the one whose detection scored highest wins (the right way up
    scored 0.88-0.95 where a wrong turn scored 0.83).  When the photo as it
    is shows no face at all, the three turned copies are searched whole.
    A turned detection is mapped back to the photo and meshed there: the
    mesh crop is levelled by the eye line anyway, so every result is in the
    photo's own pixels.

Coordinates follow :mod:`facemap.types`: ``(x, y)`` image pixels, x right,
y down, origin at the top-left corner of the top-left pixel.

References
----------
Bazarevsky et al. 2019, "BlazeFace: Sub-millisecond Neural Face Detection on
Mobile GPUs", arXiv:1907.05047.
Kartynnik et al. 2019, "Real-time Facial Surface Geometry from Monocular
Video on Mobile GPUs", arXiv:1907.06724.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ...errors import NoFaceFound
from ..mesh_ibug import N_MESH, ibug68_from_mesh
from ._nets import _run
from .blazeface import (
    KEYPOINT_NAMES, _DET_MIN_SCORE, _DET_SIZE, MIN_EYE_DISTANCE, _ro, FaceBox, _bars, _check_image,
    _detect_square, _faces_from, _face_lists, _check_args, _shrunk, detect_faces
)

__all__ = [
    "FaceBox",
    "MeshResult",
    "detect_faces",
    "detect_mesh",
    "find_faces",
    "KEYPOINT_NAMES",
    "N_MESH",
]

# --- Face Mesh: options of MediaPipe's face_landmark_front graph.
_MESH_SIZE = 192
_ROI_SCALE = 1.5  # crop side = 1.5 x the long side of the face box
_MESH_MIN_SCORE = 0.5  # face-presence probability below which the crop holds no face
# Eye-corner vertices MediaPipe uses to level the re-crop (outer corners:
# 33 on the image's left, 263 on the image's right).
_EYE_L, _EYE_R = 33, 263

# --- Turned faces (see the module's notes): detections scoring below this
# are checked on turned copies; so are meshes rolled more than _SIDEWAYS
# degrees.  The window searched around a detection is _TURN_WINDOW times its
# box's long side.
_SURE_UPRIGHT = 0.85
_SIDEWAYS = 60.0
_TURN_WINDOW = 2.5


@dataclass(frozen=True, eq=False)
class MeshResult:
    """The Face Mesh of the largest face in an image.

    Attributes
    ----------
    points : ndarray of shape (468, 2), float32
        Mesh vertices ``(x, y)`` in image pixels (x right, y down), in
        MediaPipe's vertex order (see :mod:`facemap.mapping.mesh_ibug` for named
        groups).  Read-only.
    z : ndarray of shape (468,), float32
        Relative depth of each vertex in the same pixel scale as x; smaller
        is nearer the camera.  Its origin is arbitrary (the crop's reference
        plane), so only differences are meaningful.  Read-only.
    ibug68 : ndarray of shape (68, 2), float32
        The 68 iBUG 300-W landmarks derived from `points` by
        :func:`facemap.mapping.mesh_ibug.ibug68_from_mesh`.  Read-only.
    face_box : tuple of 4 float
        ``(x, y, w, h)`` BlazeFace box of this face, pixels.
    score : float
        Face Mesh face-presence probability in [0, 1] for the final crop.
    n_faces : int
        Number of faces the detector found (in the pass that found this one).
    detector_score : float
        BlazeFace's confidence in [0, 1] for the detection that was meshed.
    turn : int
        Quarter turns (counterclockwise on screen, 0-3) of the copy of the
        photo on which that detection was made; 0 for a face found as the
        photo is.  The points are in the photo's pixels whatever it is.
    index : int
        The face's index among the faces found: 0 is the largest, then by
        size.
    """

    points: np.ndarray
    z: np.ndarray
    ibug68: np.ndarray
    face_box: tuple[float, float, float, float]
    score: float
    n_faces: int
    detector_score: float = 1.0
    turn: int = 0
    index: int = 0


# ---------------------------------------------------------------------------
# Face Mesh


@dataclass(frozen=True)
class _Roi:
    """A square crop: centre (pixels), side (pixels), rotation (radians).

    `angle` is the eye line's angle in the image (y down, so positive is
    clockwise on screen); the crop is rotated by -angle to level the eyes.
    """

    cx: float
    cy: float
    size: float
    angle: float

    def to_crop(self, out: int) -> np.ndarray:
        """2x3 affine map from image pixels to crop pixels of an ``out``-square."""
        s = out / self.size
        c, si = np.cos(self.angle), np.sin(self.angle)
        # crop = s * R(-angle) (p - centre) + out/2
        a = np.array([[c, si], [-si, c]]) * s
        t = np.array([out / 2, out / 2]) - a @ [self.cx, self.cy]
        return np.hstack([a, t[:, None]])


def _roi_from_detection(face: FaceBox) -> _Roi:
    x, y, w, h = face.box
    e0, e1 = face.keypoints[0].astype(float), face.keypoints[1].astype(float)
    angle = float(np.arctan2(e1[1] - e0[1], e1[0] - e0[0]))
    return _Roi(x + w / 2, y + h / 2, max(w, h) * _ROI_SCALE, angle)


def _roi_from_mesh(points: np.ndarray) -> _Roi:
    p = points.astype(np.float64)
    d = p[_EYE_R] - p[_EYE_L]
    angle = float(np.arctan2(d[1], d[0]))
    c, s = np.cos(angle), np.sin(angle)
    # Extent in the eye-levelled frame, not the image axes: MediaPipe takes
    # the axis-aligned box, which grows with head roll and makes the crop
    # (and so the result) depend on how the photo is rotated.
    q = p @ np.array([[c, -s], [s, c]])  # rows: R(-angle) p
    lo, hi = q.min(0), q.max(0)
    mid = (lo + hi) / 2
    centre = np.array([[c, -s], [s, c]]) @ mid
    return _Roi(float(centre[0]), float(centre[1]), float(max(hi - lo) * _ROI_SCALE), angle)


def _corner_to_cv(m: np.ndarray) -> np.ndarray:
    """Re-express a 2x3 affine between pixel-corner coordinates (facemap's and
    the networks' convention: pixel (0, 0) spans [0, 1]) in OpenCV's
    pixel-centre coordinates (pixel (0, 0) is at 0), which warpAffine uses."""
    a, t = m[:, :2], m[:, 2]
    return np.hstack([a, (t + a.sum(axis=1) * 0.5 - 0.5)[:, None]])


def _crop(image: np.ndarray, roi: _Roi, out: int) -> tuple[np.ndarray, np.ndarray]:
    """Resample the ROI to an ``out x out`` image; also the image->crop affine.

    Both the ROI and the returned affine use pixel-corner coordinates.
    """
    m = roi.to_crop(out)
    m_src, src = m, image
    shrink = out / roi.size
    if shrink < 0.5:
        # Bilinear warping skips pixels when shrinking by more than 2x: shrink
        # the ROI's neighbourhood with area averaging first, to about twice
        # the crop's resolution, then warp that.
        half = roi.size * 0.75  # covers the rotated square (sqrt(2)/2 < 0.75)
        h, w = image.shape[:2]
        x0, y0 = max(0, int(roi.cx - half)), max(0, int(roi.cy - half))
        x1, y1 = min(w, int(np.ceil(roi.cx + half))), min(h, int(np.ceil(roi.cy + half)))
        if x1 > x0 and y1 > y0:
            sw = max(1, round((x1 - x0) * 2 * shrink))
            sh = max(1, round((y1 - y0) * 2 * shrink))
            src = cv2.resize(image[y0:y1, x0:x1], (sw, sh), interpolation=cv2.INTER_AREA)
            fx, fy = sw / (x1 - x0), sh / (y1 - y0)
            # image point = sub point / f + (x0, y0), corners to corners
            pre = np.array([[1 / fx, 0, x0], [0, 1 / fy, y0], [0, 0, 1]])
            m_src = m @ pre
    # Where the crop reaches past the photo, edge pixels are repeated rather
    # than painted black, so a face cut by the border gets no false dark edge.
    crop = cv2.warpAffine(
        src, _corner_to_cv(m_src), (out, out),
        flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE,
    )
    return crop, m


def _mesh_once(image: np.ndarray, roi: _Roi) -> tuple[np.ndarray, np.ndarray, float]:
    crop, m = _crop(image, roi, _MESH_SIZE)
    rgb = cv2.cvtColor(crop, cv2.COLOR_BGR2RGB)
    blob = (rgb.astype(np.float32) * (1.0 / 255.0)).transpose(2, 0, 1)[None]
    outs = _run("face_landmark", np.ascontiguousarray(blob))
    lm = next(o for o in outs if o.size == N_MESH * 3).reshape(N_MESH, 3).astype(np.float64)
    flag = float(next(o for o in outs if o.size == 1).reshape(()))
    score = float(1.0 / (1.0 + np.exp(-np.clip(flag, -80.0, 80.0))))
    # Crop pixels -> image pixels through the inverse affine.  The net's
    # x, y are in 192-pixel crop units with the origin at the crop's top-left
    # corner (MediaPipe normalises them by the crop size), i.e. pixel-corner
    # coordinates like the affine.
    inv = cv2.invertAffineTransform(m)
    xy = lm[:, :2] @ inv[:, :2].T + inv[:, 2]
    # z is in the same crop units as x; scale it to image pixels.
    z = lm[:, 2] * (roi.size / _MESH_SIZE)
    return xy, z, score


def _turned_points(p: np.ndarray, k: int, h: int, w: int) -> np.ndarray:
    """Points (N, 2) of a copy turned by ``np.rot90(image, k)`` mapped back to the ``h x w`` image.

    ``np.rot90`` turns counterclockwise on screen; in pixel-corner
    coordinates a point ``(x, y)`` of the image lands at ``(y, w - x)`` after
    one quarter turn, ``(w - x, h - y)`` after two and ``(h - y, x)`` after
    three.
    """
    p = np.asarray(p, dtype=np.float64)
    x, y = p[..., 0], p[..., 1]
    k %= 4
    if k == 0:
        return p.copy()
    if k == 1:
        return np.stack([w - y, x], axis=-1)
    if k == 2:
        return np.stack([w - x, h - y], axis=-1)
    return np.stack([y, h - x], axis=-1)


def _face_back(face: FaceBox, k: int, h: int, w: int, off=(0.0, 0.0)) -> FaceBox:
    """`face`, found on a copy turned `k` quarter turns of an ``h x w`` image, in that image's pixels (+ `off`)."""
    x, y, bw, bh = face.box
    corners = _turned_points(np.array([[x, y], [x + bw, y + bh]]), k, h, w)
    lo, hi = corners.min(0) + off, corners.max(0) + off
    kps = _turned_points(face.keypoints, k, h, w) + off
    return FaceBox(box=(float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1])),
                   score=face.score, keypoints=_ro(kps.astype(np.float32)))


@dataclass(frozen=True, eq=False)
class _Hit:
    """A detection the mesh net confirmed: its (photo-frame) box, mesh and the copy's turn."""

    face: FaceBox
    xy: np.ndarray
    z: np.ndarray
    score: float
    turn: int


def _roll_deg(xy: np.ndarray) -> float:
    d = xy[_EYE_R] - xy[_EYE_L]
    return float(np.degrees(np.arctan2(d[1], d[0])))


def _sane(xy: np.ndarray) -> bool:
    """Whether a mesh's eyes, brows and mouth make a face in the mesh's own frame (any roll)."""
    from ...errors import FeatureError
    from ..features import check_face_geometry, features_from_ibug68

    try:
        check_face_geometry(features_from_ibug68(ibug68_from_mesh(xy.astype(np.float32))), max_roll=None)
    except FeatureError:
        return False
    return True


def _turn_square(image: np.ndarray, face: FaceBox):
    """The window around `face` that :func:`_turned_near` searches, shrunk for BlazeFace once for
    all three turns: ``(x0, y0, x1, y1, picture)`` (:func:`.blazeface._shrunk`), or None when too small."""
    h, w = image.shape[:2]
    x, y, bw, bh = face.box
    cx, cy = x + bw / 2, y + bh / 2
    half = 0.5 * _TURN_WINDOW * max(bw, bh)
    x0, y0 = max(0, int(cx - half)), max(0, int(cy - half))
    x1, y1 = min(w, int(np.ceil(cx + half))), min(h, int(np.ceil(cy + half)))
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    return x0, y0, x1, y1, _shrunk(image[y0:y1, x0:x1], _DET_SIZE)


def _turned_near(image: np.ndarray, face: FaceBox, k: int, square=None) -> FaceBox | None:
    """BlazeFace on a window around `face` turned `k` quarter turns: the detection nearest `face`, photo pixels.

    The window's shrunk picture (:func:`_turn_square`, or `square` when the caller made it once for
    the three turns) is what is turned, not the photo's window: the net's input is the same (shrinking
    and turning commute, but for a rounding of 1 in about 1e-4 of the pixels) at a fifth less of the cost.
    """
    square = _turn_square(image, face) if square is None else square
    if square is None:
        return None
    x0, y0, x1, y1, small = square
    tw, th = (x1 - x0, y1 - y0) if k % 2 == 0 else (y1 - y0, x1 - x0)  # the turned window's size
    sq, scale, pad = _bars(np.ascontiguousarray(np.rot90(small, k)), _DET_SIZE, tw, th)
    b, kp, s = _detect_square(sq, _DET_MIN_SCORE)
    # as _detect_window would have it on the turned window, then back to the photo
    b = (b - np.tile(pad, 2)) / np.tile(scale, 2)
    kp = (kp - pad) / scale
    found = [_face_back(f, k, y1 - y0, x1 - x0, (x0, y0)) for f in _faces_from(b, kp, s)]
    x, y, bw, bh = face.box
    cx, cy = x + bw / 2, y + bh / 2
    reach = 0.5 * max(bw, bh)
    near = [f for f in found
            if np.hypot(f.box[0] + f.box[2] / 2 - cx, f.box[1] + f.box[3] / 2 - cy) <= reach]
    return max(near, key=lambda f: f.score) if near else None


def _resolve(image: np.ndarray, face: FaceBox, turn: int = 0) -> _Hit | None:
    """`face` meshed the right way up, or None when the mesh net sees no face there.

    A sure upright detection (score >= :data:`_SURE_UPRIGHT`, mesh within
    :data:`_SIDEWAYS` degrees of level and a face in its own frame) is taken
    as it is.  Otherwise the window around it is detected again turned by
    90, 180 and 270 degrees, and of the confirmed meshes that make a face in
    their own frame the best-scoring detection wins (when none does, the
    best-scoring confirmed mesh, so that the caller's geometry check names
    the problem).
    """
    xy, z, s = _mesh_once(image, _roi_from_detection(face))
    hits = [_Hit(face, xy, z, s, turn)] if s >= _MESH_MIN_SCORE else []
    if hits and face.score >= _SURE_UPRIGHT and abs(_roll_deg(xy)) <= _SIDEWAYS and _sane(xy):
        return hits[0]
    square = _turn_square(image, face)
    turned = [(f, k) for k in (1, 2, 3) if (f := _turned_near(image, face, k, square)) is not None]
    # The best-scoring detection of those the mesh net confirms as a face in its own frame wins (the
    # first in this order on a tie, as max() keeps it): meshed best first, the first such one is the
    # winner and the lower-scoring ones need no mesh.  Only when none is a face are all meshed.
    candidates = sorted([(face, turn), *turned] if hits else turned, key=lambda c: -c[0].score)
    for f, k in candidates:
        if hits and f is face:
            hit = hits[0]
        else:
            xy, z, s = _mesh_once(image, _roi_from_detection(f))
            if s < _MESH_MIN_SCORE:
                continue
            hit = _Hit(f, xy, z, s, k)  # k != turn: the photo itself was turned
            hits.append(hit)
        if _sane(hit.xy):
            return hit
    return max(hits, key=lambda hit: hit.face.score) if hits else None


def _hits(image: np.ndarray, min_eye_distance: float, upto: int | None):
    """The confirmed faces, in index order: (hits, n_detected, unconfirmed detections).

    The first candidate list (see :func:`_face_lists`) with a face the mesh
    confirms gives them; with `upto`, resolving stops once face `upto` is
    found.  When no list of the photo as it is has one, the photo turned by
    180, 90 and 270 degrees is searched, and the turn whose first face scores
    highest gives them (the search stops at a sure one, >= :data:`_SURE_UPRIGHT`).
    """
    tried: list[FaceBox] = []

    def resolved(faces: list[FaceBox], turn: int) -> list[_Hit]:
        out = []
        for f in faces:
            hit = _resolve(image, f, turn)
            if hit is not None:
                out.append(hit)
                if upto is not None and len(out) > upto:
                    break
        return out

    for faces in _face_lists(image, _DET_MIN_SCORE, min_eye_distance):
        hits = resolved(faces, 0)
        if hits:
            return hits, len(faces), tried
        tried += [f for f in faces if f not in tried]
    h, w = image.shape[:2]
    best = None
    for k in (2, 1, 3):  # upside down first: a face on its side is often seen as the photo is
        turned = np.ascontiguousarray(np.rot90(image, k))
        for faces in _face_lists(turned, _DET_MIN_SCORE, min_eye_distance):
            back = [_face_back(f, k, h, w) for f in faces]
            hits = resolved(back, k)
            if hits:
                if best is None or hits[0].face.score > best[0][0].face.score:
                    best = (hits, len(faces))
                break
            tried += back
        if best is not None and best[0][0].face.score >= _SURE_UPRIGHT:
            break  # a sure detection: wrong turns scored at most 0.84
    if best is not None:
        return best[0], best[1], tried
    return [], 0, tried


def _no_face(image: np.ndarray, tried: list[FaceBox], min_eye_distance: float) -> NoFaceFound:
    h, w = image.shape[:2]
    if not tried:
        return NoFaceFound(
            f"no face found in the {w}x{h} image (searched down to faces with the outer eye "
            f"corners {min_eye_distance:.0f} px apart); use a photo with a frontal face"
        )
    return NoFaceFound(
        f"{len(tried)} face-like region(s) detected (best confidence {max(f.score for f in tried):.2f}) "
        "but the face mesh does not see a face in any; use a clearer frontal photo"
    )


def _result(image: np.ndarray, hit: _Hit, index: int, n_faces: int, recrop: bool) -> MeshResult:
    xy, z, score = hit.xy, hit.z, hit.score
    if recrop:
        xy2, z2, score2 = _mesh_once(image, _roi_from_mesh(xy))
        # Keep the first pass should the re-crop's presence score drop.
        if score2 >= _MESH_MIN_SCORE:
            xy, z, score = xy2, z2, score2
    pts = xy.astype(np.float32)
    return MeshResult(
        points=_ro(pts),
        z=_ro(z.astype(np.float32)),
        ibug68=_ro(ibug68_from_mesh(pts)),
        face_box=hit.face.box,
        score=score,
        n_faces=n_faces,
        detector_score=float(hit.face.score),
        turn=hit.turn,
        index=index,
    )


def detect_mesh(
    image_bgr: np.ndarray, *, recrop: bool = True, min_eye_distance: float = MIN_EYE_DISTANCE, face: int = 0
) -> MeshResult:
    """Detect a face (the largest by default) and fit MediaPipe's 468-point Face Mesh to it.

    Faces are tried largest first (see :func:`detect_faces`); those whose
    crop the mesh net scores as a face (presence >= 0.5) are counted, and
    face number `face` of them is returned.  When the whole-image pass finds
    faces but the mesh confirms none, the multi-scale window pass is tried
    as well.  Turned and upside-down faces are found the right way up (see
    the module's notes), at any roll.

    Parameters
    ----------
    image_bgr : ndarray of shape (H, W, 3), uint8
        The photo in OpenCV's BGR channel order ((H, W) grey is also accepted).
    recrop : bool, optional
        Run the mesh a second time on a crop computed from the first mesh
        (default).  This costs one more mesh pass (a few ms) and makes the
        result depend much less on the detector's coarse box.
    min_eye_distance : float, optional
        Smallest face searched for: distance of the outer eye corners, photo
        pixels (default 40; see :func:`detect_faces`).
    face : int, optional
        Index of the face: 0 (default) the largest, then by size, as
        :func:`find_faces` lists them.

    Returns
    -------
    MeshResult
        Mesh points (468, 2) and depth (468,) in image pixels, the 68 iBUG
        landmarks, the detector box and scores; ``n_faces`` counts the
        detections of the pass that found the face.

    Raises
    ------
    ValueError
        `image_bgr` is not a uint8 BGR/grey image, `min_eye_distance` is not
        positive or `face` is not an integer >= 0.
    facemap.errors.NoFaceFound
        BlazeFace finds no face, or the mesh net sees no face in any of the
        detected boxes.
    facemap.errors.FaceIndexError
        There are faces, but not as many as `face` asks for.
    facemap.mapping.models.ModelsMissing
        The model files have not been fetched.

    References
    ----------
    Kartynnik et al. 2019, "Real-time Facial Surface Geometry from Monocular
    Video on Mobile GPUs", arXiv:1907.06724.
    """
    from ...errors import FaceIndexError

    image = _check_image(image_bgr)
    _check_args(_DET_MIN_SCORE, min_eye_distance)
    face = check_face_index(face)
    # The faces the mesh net confirms: the detector's box alone can be a
    # face-like pattern, the mesh's presence score is a second opinion.
    hits, n_faces, tried = _hits(image, min_eye_distance, face)
    if not hits:
        raise _no_face(image, tried, min_eye_distance)
    if face >= len(hits):
        raise FaceIndexError(f"face {face} asked for, but {_count(len(hits))} found "
                             f"(faces are numbered 0 to {len(hits) - 1}, largest first)")
    return _result(image, hits[face], face, n_faces, recrop)


def _count(n: int) -> str:
    return "1 face" if n == 1 else f"{n} faces"


def check_face_index(face) -> int:
    """`face` as an int >= 0; ``ValueError`` otherwise (a bool is not an index)."""
    if isinstance(face, bool) or not isinstance(face, (int, np.integer)) or face < 0:
        raise ValueError(f"face must be an integer >= 0 (0 is the largest face), got {face!r}")
    return int(face)


def find_faces(
    image_bgr: np.ndarray, *, recrop: bool = True, min_eye_distance: float = MIN_EYE_DISTANCE
) -> list[MeshResult]:
    """Every face the mesh net confirms, meshed, in the order of :func:`detect_mesh`'s ``face`` index.

    Parameters
    ----------
    image_bgr : ndarray of shape (H, W, 3), uint8
        The photo, BGR ((H, W) grey is also accepted).
    recrop : bool, optional
        As for :func:`detect_mesh`.
    min_eye_distance : float, optional
        Smallest face searched for: outer-eye-corner distance, photo pixels.

    Returns
    -------
    list of MeshResult
        ``index`` 0 (the largest detection) first, then by size; empty when
        there is no face.
    """
    image = _check_image(image_bgr)
    _check_args(_DET_MIN_SCORE, min_eye_distance)
    hits, n_faces, _ = _hits(image, min_eye_distance, None)
    return [_result(image, hit, i, n_faces, recrop) for i, hit in enumerate(hits)]
