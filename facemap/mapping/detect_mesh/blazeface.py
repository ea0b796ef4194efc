"""BlazeFace short range: face boxes and six keypoints, the whole image and windows over it (see :mod:`facemap.mapping.detect_mesh`)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ._nets import _run


#: BlazeFace's 6 keypoints, in its output order.  "right" is the subject's
#: right, which is on the image's left in a photo.
KEYPOINT_NAMES = ("right_eye", "left_eye", "nose_tip", "mouth_centre", "right_ear_tragion", "left_ear_tragion")

# --- BlazeFace short range: the options of MediaPipe's
# face_detection_short_range graph (SsdAnchorsCalculator and
# TensorsToDetectionsCalculator), which the network was trained with.
_DET_SIZE = 128
_DET_STRIDES = (8, 16, 16, 16)
_DET_SCORE_CLIP = 100.0  # logits are clipped to +-100 before the sigmoid
_DET_MIN_SCORE = 0.5
_DET_NMS_IOU = 0.3
# The zoomed windows of the fallback pass show the net many more face-sized
# patterns (badges, prints) than one whole-image pass, so its detections must
# be surer: 0.75 keeps real faces (0.8-0.95 seen) and drops such patterns
# (about 0.55).
_DET_MIN_SCORE_TILED = 0.75
# The multi-scale window pass: the finest windows show the smallest face
# searched for with its outer eye corners this many input pixels apart (the
# net scores faces >= 0.89 from 12 on, the six development faces measured);
# detections reaching more than this fraction of a window past its inner
# edge are cut faces.
_WIN_MIN_EYE = 14.0
_WIN_EDGE_TOL = 0.02
# Whole-image detections whose box spans fewer input pixels than this are
# detected again in a window _REFINE_ZOOM times their box (so spanning about
# 32 input pixels).
_REFINE_BELOW = 20.0
_REFINE_ZOOM = 4.0
# When the largest whole-image face spans fewer input pixels than this
# (the pass sees faces down to about 10; portraits span 18-53), smaller
# faces may be there unseen and the window pass runs as well.
_ALSO_WINDOWS_BELOW = 15.0
#: Default smallest face :func:`detect_faces` searches for: outer-eye-corner
#: distance, pixels.
MIN_EYE_DISTANCE = 40.0


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class FaceBox:
    """One BlazeFace detection, in image pixels.

    Attributes
    ----------
    box : tuple of 4 float
        ``(x, y, w, h)``: top-left corner and size of the face box, pixels.
        BlazeFace's box spans roughly brows to chin and ear to ear (no hair).
    score : float
        Detection confidence in [0, 1].
    keypoints : ndarray of shape (6, 2), float32
        ``(x, y)`` pixels of the points named in :data:`KEYPOINT_NAMES`
        (subject's right eye, left eye, nose tip, mouth centre, right and left
        ear tragion).  Read-only.
    """

    box: tuple[float, float, float, float]
    score: float
    keypoints: np.ndarray

    @property
    def area(self) -> float:
        """Box area in square pixels."""
        return self.box[2] * self.box[3]


# ---------------------------------------------------------------------------
# BlazeFace


def _anchors() -> np.ndarray:
    """SSD anchor centres of the short-range model, shape (896, 2), in [0, 1].

    MediaPipe's SsdAnchorsCalculator with num_layers 4, strides 8, 16, 16, 16,
    aspect ratio 1 plus one interpolated anchor per layer, offset 0.5 and
    fixed anchor size: consecutive layers of equal stride share one grid, so
    there are 2 anchors per cell at stride 8 and 6 per cell at stride 16.
    With ``fixed_anchor_size`` every anchor's width and height is 1 and only
    the centres matter.
    """
    out = []
    i = 0
    while i < len(_DET_STRIDES):
        stride = _DET_STRIDES[i]
        j = i
        while j < len(_DET_STRIDES) and _DET_STRIDES[j] == stride:
            j += 1
        per_cell = 2 * (j - i)
        n = -(-_DET_SIZE // stride)  # ceil
        ys, xs = np.mgrid[0:n, 0:n]
        c = np.stack([(xs + 0.5) / n, (ys + 0.5) / n], axis=-1).reshape(-1, 1, 2)
        out.append(np.repeat(c, per_cell, axis=1).reshape(-1, 2))
        i = j
    return np.concatenate(out).astype(np.float32)


_ANCHORS = _anchors()


def _check_image(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise ValueError(f"image must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {image.dtype}")
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3) BGR or (H, W) grey, got shape {image.shape}")
    if min(image.shape[:2]) < 8:
        raise ValueError(f"image of {image.shape[1]}x{image.shape[0]} pixels is too small to hold a face")
    # OpenCV needs C-contiguous data (a flipped or sliced view is not).
    return np.ascontiguousarray(image)


def _letterbox(image: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit `image` into a black ``size x size`` square, centred.

    Returns the square, ``scale`` (2,) and ``pad`` (2,): input point ``p``
    (pixel-corner convention) lands at ``p * scale + pad`` in the square.
    """
    h, w = image.shape[:2]
    return _bars(_shrunk(image, size), size, w, h)


def _shrunk(image: np.ndarray, size: int) -> np.ndarray:
    """`image` resized to fit a ``size`` square, aspect kept: the picture of :func:`_letterbox`."""
    h, w = image.shape[:2]
    k = size / max(h, w)
    nw, nh = max(1, min(size, round(w * k))), max(1, min(size, round(h * k)))
    # INTER_AREA averages every source pixel: a 2000-pixel photo shrunk 16x
    # with bilinear sampling would alias badly.
    return cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA)


def _bars(small: np.ndarray, size: int, w: int, h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_letterbox` of a ``w x h`` image from its :func:`_shrunk` picture `small`."""
    nh, nw = small.shape[:2]
    px, py = (size - nw) // 2, (size - nh) // 2
    sq = cv2.copyMakeBorder(small, py, size - nh - py, px, size - nw - px, cv2.BORDER_CONSTANT, value=(0, 0, 0))
    # cv2.resize maps image corners to corners, so the scale per axis is the
    # rounded size over the original one.
    return sq, np.array([nw / w, nh / h]), np.array([px, py], dtype=float)


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of box `a` (4,) with boxes `b` (N, 4); boxes are (x0, y0, x1, y1)."""
    ix = np.clip(np.minimum(a[2], b[:, 2]) - np.maximum(a[0], b[:, 0]), 0, None)
    iy = np.clip(np.minimum(a[3], b[:, 3]) - np.maximum(a[1], b[:, 1]), 0, None)
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]) - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def _weighted_nms(boxes: np.ndarray, kps: np.ndarray, scores: np.ndarray, iou: float):
    """MediaPipe's WEIGHTED non-maximum suppression.

    The best remaining detection absorbs every remaining one that overlaps
    it by more than `iou`; the merged box and keypoints are the score-weighted
    mean of the group, the score the best one's.  Averaging the group's
    near-duplicate boxes reduces jitter compared with keeping one.
    """
    order = np.argsort(-scores, kind="stable")
    boxes, kps, scores = boxes[order], kps[order], scores[order]
    alive = np.ones(len(scores), bool)
    out = []
    for i in range(len(scores)):
        if not alive[i]:
            continue
        idx = np.flatnonzero(alive)
        group = idx[_iou(boxes[i], boxes[idx]) > iou]
        group = np.union1d(group, [i])
        wts = scores[group][:, None]
        out.append(
            (
                (boxes[group] * wts).sum(0) / wts.sum(),
                (kps[group] * wts[:, :, None]).sum(0) / wts.sum(),
                float(scores[i]),
            )
        )
        alive[group] = False
    return out


def _detect_window(image: np.ndarray, x0: int, y0: int, x1: int, y1: int, min_score: float):
    """BlazeFace on ``image[y0:y1, x0:x1]``, before suppression.

    Returns boxes (N, 4) as ``(x0, y0, x1, y1)``, keypoints (N, 6, 2) and
    scores (N,), in full-image pixels.
    """
    sq, scale, pad = _letterbox(image[y0:y1, x0:x1], _DET_SIZE)
    boxes, kps, score = _detect_square(sq, min_score)
    off = np.array([x0, y0], dtype=float)
    boxes = (boxes - np.tile(pad, 2)) / np.tile(scale, 2) + np.tile(off, 2)
    kps = (kps - pad) / scale + off
    return boxes, kps, score


def _detect_square(sq: np.ndarray, min_score: float):
    """BlazeFace on a letterboxed ``128 x 128`` BGR square, before suppression.

    Returns boxes (N, 4) as ``(x0, y0, x1, y1)``, keypoints (N, 6, 2) and
    scores (N,), in the square's pixels.
    """
    rgb = cv2.cvtColor(sq, cv2.COLOR_BGR2RGB)
    # OpenCV's TFLite importer takes NCHW input; the net wants RGB in [-1, 1].
    blob = (rgb.astype(np.float32) * (2.0 / 255.0) - 1.0).transpose(2, 0, 1)[None]
    outs = _run("face_detection_short_range", np.ascontiguousarray(blob))
    # Identify the two outputs by shape rather than by order.
    reg = next(o for o in outs if o.shape[-1] == 16).reshape(-1, 16)
    logit = next(o for o in outs if o.shape[-1] == 1).reshape(-1)
    if reg.shape[0] != len(_ANCHORS) or logit.shape[0] != len(_ANCHORS):
        raise RuntimeError(f"unexpected BlazeFace output shapes {[o.shape for o in outs]}")
    # float64: exp(100) overflows float32.
    score = 1.0 / (1.0 + np.exp(-np.clip(logit.astype(np.float64), -_DET_SCORE_CLIP, _DET_SCORE_CLIP)))
    keep = np.flatnonzero(score >= min_score)
    reg, score, anc = reg[keep].astype(np.float64), score[keep], _ANCHORS[keep]
    # Regressors are in 128-pixel input units relative to the anchor centre
    # (x before y; anchor size fixed at 1), so anchor + reg/128 is in
    # normalised letterbox units (the caller undoes the letterbox and the window offset).
    r = reg / _DET_SIZE
    cx, cy = r[:, 0] + anc[:, 0], r[:, 1] + anc[:, 1]
    w, h = r[:, 2], r[:, 3]
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    kps = r[:, 4:16].reshape(-1, 6, 2) + anc[:, None, :]
    return boxes * _DET_SIZE, kps * _DET_SIZE, score


def _tiles(h: int, w: int, side: int) -> list[tuple[int, int, int, int]]:
    """Square windows ``(x0, y0, x1, y1)`` of `side` pixels, half a window apart.

    The windows cover the ``h x w`` photo; neighbours overlap by about half a
    window, so any region up to half a window across lies wholly inside one.
    Windows are clipped to the photo (a photo narrower than `side` gets
    windows of its full width).
    """
    t = max(1, int(side))

    def starts(n: int) -> list[int]:
        if n <= t:
            return [0]
        k = int(np.ceil((n - t) / (t / 2))) + 1
        return [round(i * (n - t) / (k - 1)) for i in range(k)]

    return [(x, y, min(w, x + t), min(h, y + t)) for y in starts(h) for x in starts(w)]


def _window_sides(h: int, w: int, min_eye_distance: float) -> list[int]:
    """Window sides of the multi-scale pass, coarse to fine; empty if none is needed.

    The finest window shows a face with outer eye corners `min_eye_distance`
    apart at :data:`_WIN_MIN_EYE` input pixels; the sides between the photo's
    long side and that one are spaced geometrically, at most 2x apart (each
    side finds eye distances over a range of about 5x, so successive levels
    overlap).
    """
    long_side = max(h, w)
    finest = min_eye_distance * _DET_SIZE / _WIN_MIN_EYE
    if finest >= long_side:
        return []  # the whole-image pass already sees such faces large enough
    finest = max(finest, _DET_SIZE / 2)  # below that each window is upscaled > 2x: no new detail
    n = max(1, int(np.ceil(np.log2(long_side / finest) - 1e-9)))
    return [max(1, int(long_side * (finest / long_side) ** (k / n))) for k in range(1, n + 1)]


def _windows(h: int, w: int, min_eye_distance: float) -> list[tuple[int, int, int, int]]:
    """All windows ``(x0, y0, x1, y1)`` of the multi-scale pass, coarse to fine."""
    return [win for side in _window_sides(h, w, min_eye_distance) for win in _tiles(h, w, side)]


def _inside_window(boxes: np.ndarray, win: tuple[int, int, int, int], h: int, w: int) -> np.ndarray:
    """(N,) bool: boxes (N, 4) not cut by an edge of `win` that lies inside the photo.

    A face cut by a window's edge is whole in a neighbouring window (they
    overlap by half) or large enough for a coarser level, and the net's box
    for a half face is a poor box: such detections are dropped.
    """
    x0, y0, x1, y1 = win
    tol = _WIN_EDGE_TOL * max(x1 - x0, y1 - y0)
    ok = np.ones(len(boxes), bool)
    if x0 > 0:
        ok &= boxes[:, 0] >= x0 - tol
    if y0 > 0:
        ok &= boxes[:, 1] >= y0 - tol
    if x1 < w:
        ok &= boxes[:, 2] <= x1 + tol
    if y1 < h:
        ok &= boxes[:, 3] <= y1 + tol
    return ok


def _faces_from(boxes: np.ndarray, kps: np.ndarray, score: np.ndarray) -> list[FaceBox]:
    """Weighted NMS in photo pixels, then FaceBoxes, largest first."""
    faces = []
    # Suppression in image pixels, so that windows' and levels' duplicates
    # merge too (IoU does not depend on the scale).
    for b, k, s in _weighted_nms(boxes, kps, score, _DET_NMS_IOU):
        if b[2] <= b[0] or b[3] <= b[1]:
            continue
        faces.append(
            FaceBox(
                box=(float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])),
                score=s,
                keypoints=_ro(k.astype(np.float32)),
            )
        )
    faces.sort(key=lambda f: -f.area)
    return faces


def _xyxy(face: FaceBox) -> np.ndarray:
    x, y, w, h = face.box
    return np.array([x, y, x + w, y + h])


def _refined(image: np.ndarray, face: FaceBox, min_score: float) -> FaceBox:
    """`face` detected again in a window :data:`_REFINE_ZOOM` times its box, centred on it.

    The best detection there that overlaps `face` (IoU > 0.3) replaces it;
    `face` is kept if there is none.
    """
    h, w = image.shape[:2]
    x, y, bw, bh = face.box
    half = 0.5 * _REFINE_ZOOM * max(bw, bh)
    cx, cy = x + bw / 2, y + bh / 2
    win = (max(0, int(cx - half)), max(0, int(cy - half)),
           min(w, int(np.ceil(cx + half))), min(h, int(np.ceil(cy + half))))
    if win[2] - win[0] < 8 or win[3] - win[1] < 8:
        return face
    near = [f for f in _faces_from(*_detect_window(image, *win, min_score))
            if _iou(_xyxy(face), _xyxy(f)[None])[0] > _DET_NMS_IOU]
    return max(near, key=lambda f: f.score) if near else face


def _whole_pass(image: np.ndarray, min_score: float) -> list[FaceBox]:
    h, w = image.shape[:2]
    faces = _faces_from(*_detect_window(image, 0, 0, w, h, min_score))
    # A face that spans few of the net's input pixels gets a coarse box and
    # eye keypoints (seen: 140 px for a 105 px face, the eye line 12 degrees
    # off), which the mesh does not always recover from: look again, closer.
    small = _REFINE_BELOW * max(h, w) / _DET_SIZE
    faces = [_refined(image, f, min_score) if max(f.box[2], f.box[3]) < small else f for f in faces]
    faces.sort(key=lambda f: -f.area)
    return faces


def _window_pass(image: np.ndarray, min_score: float, min_eye_distance: float) -> list[FaceBox]:
    h, w = image.shape[:2]
    strict = max(float(min_score), _DET_MIN_SCORE_TILED)
    found = []
    for win in _windows(h, w, min_eye_distance):
        b, k, s = _detect_window(image, *win, strict)
        keep = _inside_window(b, win, h, w)
        found.append((b[keep], k[keep], s[keep]))
    if not found:
        return []
    return _faces_from(*(np.concatenate([f[i] for f in found]) for i in range(3)))


def _face_lists(image: np.ndarray, min_score: float, min_eye_distance: float):
    """Candidate face lists, in the order to try them (a lazy generator).

    A whole-image pass with a sure detection (score >= 0.75, all portraits
    score 0.88-0.97) is tried alone, unless its largest box spans fewer than
    :data:`_ALSO_WINDOWS_BELOW` input pixels: then the window pass's faces
    join it.  Otherwise the window pass follows, and
    a weak whole-image detection is kept only as the last resort: at 0.5-0.75
    it is as often a box around a small face and its surroundings as a face.
    """
    whole = _whole_pass(image, min_score)
    sure = any(f.score >= max(float(min_score), _DET_MIN_SCORE_TILED) for f in whole)
    h, w = image.shape[:2]
    if sure and max(max(f.box[2], f.box[3]) for f in whole) >= _ALSO_WINDOWS_BELOW * max(h, w) / _DET_SIZE:
        yield whole
        yield _window_pass(image, min_score, min_eye_distance)
    elif sure:
        # The largest face is near the smallest the whole-image pass sees, so
        # smaller ones may be there unseen: count them with the windows' faces
        # (a face both passes found is the windows' one).
        win = _window_pass(image, min_score, min_eye_distance)
        boxes = [_xyxy(f) for f in win]
        alone = [f for f in whole if not boxes or _iou(_xyxy(f), np.array(boxes)).max() <= _DET_NMS_IOU]
        yield sorted(win + alone, key=lambda f: -f.area)
    else:
        yield _window_pass(image, min_score, min_eye_distance)
    if whole and not sure:
        yield whole


def _check_args(min_score: float, min_eye_distance: float) -> None:
    if not 0.0 < float(min_score) < 1.0:
        raise ValueError(f"min_score must be in (0, 1), got {min_score}")
    if not float(min_eye_distance) > 0.0:
        raise ValueError(f"min_eye_distance must be > 0 pixels, got {min_eye_distance}")


def detect_faces(
    image_bgr: np.ndarray, *, min_score: float = _DET_MIN_SCORE, min_eye_distance: float = MIN_EYE_DISTANCE
) -> list[FaceBox]:
    """Find faces with BlazeFace (short range), small ones too.

    The whole image is letterboxed to the net's 128 x 128 input first.  The
    short-range model is trained for faces that fill a good part of the
    frame (selfies, portraits): it finds a face whose outer eye corners are
    at least about 12 of its input pixels apart, a tenth of the photo's long
    side.  When that pass finds no sure face (score >= 0.75; portraits score
    0.88-0.97), or only faces whose box spans fewer than 15 input pixels
    (so that smaller ones may be there unseen; these faces are kept too),
    the photo is searched again at several scales, in overlapping square windows (half a window apart, each
    letterboxed to 128 x 128), from half the long side down to windows in
    which a face `min_eye_distance` wide spans 14 input pixels, with the
    stricter threshold ``max(min_score, 0.75)``; detections cut by a
    window's inner edge are dropped and the rest are merged across windows
    and scales by weighted non-maximum suppression in photo pixels.  Weak
    whole-image detections are returned only when the windows find nothing:
    they are often a box around a small face and its surroundings.  For a
    1024 x 817 photo that is 26 windows at 2 scales, about 27 times the cost
    of the whole-image pass (which alone is all a portrait costs); the count
    grows with the photo's area over ``min_eye_distance ** 2``.

    Parameters
    ----------
    image_bgr : ndarray of shape (H, W, 3), uint8
        The photo in OpenCV's BGR channel order ((H, W) grey is also accepted).
    min_score : float, optional
        Detection confidence threshold in (0, 1); 0.5 is MediaPipe's.
    min_eye_distance : float, optional
        Smallest face searched for: distance of the outer eye corners,
        photo pixels (default 40).

    Returns
    -------
    list of FaceBox
        Faces in image pixels, largest box first; empty if there are none.

    Raises
    ------
    ValueError
        `image_bgr` is not a uint8 BGR/grey image, `min_score` is not in
        (0, 1) or `min_eye_distance` is not positive.
    facemap.mapping.models.ModelsMissing
        The model files have not been fetched.

    References
    ----------
    Bazarevsky et al. 2019, "BlazeFace: Sub-millisecond Neural Face Detection
    on Mobile GPUs", arXiv:1907.05047.
    """
    image = _check_image(image_bgr)
    _check_args(min_score, min_eye_distance)
    for faces in _face_lists(image, min_score, min_eye_distance):
        if faces:
            return faces
    return []
