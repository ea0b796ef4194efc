"""The patent's feature detector (steps 410-430): eyes, eyebrows and mouth.

A Haar cascade (Viola & Jones, shipped with OpenCV) finds the face box and
eye candidates; anthropometric proportions of the face box say where each
feature may be; within those windows the features are located by the line
(projection) method: eyes are the darkest blobs of the upper face, each brow
is the darkest horizontal band above its eye, the mouth is the darkest
horizontal line (the gap between the lips) of the lower face.  Candidates
that contradict face geometry raise :class:`FeatureError`.

References
----------
P. Viola and M. Jones, "Rapid object detection using a boosted cascade of
simple features", CVPR 2001.
R. Brunelli and T. Poggio, "Face recognition: features versus templates",
IEEE PAMI 15(10), 1993 (integral projections for eyes, brows and mouth).
L. G. Farkas, "Anthropometry of the head and face", 1994 (proportions).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from ..errors import FeatureError, NoFaceFound
from .features import check_face_geometry
from ..types import Features, Landmarks

WORK_SIDE = 640  # the first detection pass runs on the photo scaled so its longer side is at most this
#: Default smallest face searched for: outer-eye-corner distance, photo pixels.
MIN_EYE_DISTANCE = 40.0
# The Haar face box (frontalface_default and alt2) is 1.55-2.4 outer-eye
# distances wide (median 1.95; the six development faces at 40-90 px), and
# the cascades find boxes reliably from about 30 px (their window is 24).
_BOX_PER_EYE = 1.5
_FINE_MIN_BOX = 30.0
_CASCADE_WINDOW = 24
# When the first pass's largest face is less than this times its smallest
# box, faces too small for it may be there too: the second pass runs as well.
_ALSO_FINE_BELOW = 1.5


@lru_cache(maxsize=None)
def _cascade(name: str) -> cv2.CascadeClassifier:
    c = cv2.CascadeClassifier(cv2.data.haarcascades + name)
    if c.empty():
        raise RuntimeError(f"OpenCV cascade {name} could not be loaded")
    return c


def _first_pass_min_side(gray_shape: tuple[int, ...]) -> int:
    return max(_CASCADE_WINDOW, int(0.12 * min(gray_shape[:2])))


def _cascade_boxes(eq: np.ndarray, name: str, neighbours: int, factor: float, lo: int, hi: int | None) -> list:
    kw = {"minSize": (lo, lo)}
    if hi is not None:
        kw["maxSize"] = (int(hi), int(hi))
    faces = _cascade(name).detectMultiScale(eq, scaleFactor=factor, minNeighbors=neighbours, **kw)
    return [tuple(int(v) for v in f) for f in faces]


def _default_boxes(eq: np.ndarray, lo: int, hi: int | None) -> list:
    return _cascade_boxes(eq, "haarcascade_frontalface_default.xml", 6, 1.08, lo, hi)


def _alt2_boxes(eq: np.ndarray, lo: int, hi: int | None) -> list:
    return _cascade_boxes(eq, "haarcascade_frontalface_alt2.xml", 3, 1.05, lo, hi)


def _confirmed(eq: np.ndarray, box) -> bool:
    """Whether the second cascade (alt2) also sees a face of about `box`'s size there.

    The default cascade finds faces the more reliably, alt2 has the fewer
    false detections in clutter (none in 48 cluttered scenes where the
    default cascade had 33), so a default box is confirmed by running alt2
    on the box's neighbourhood alone (cheap) for faces 0.7-1.45 its size.
    """
    x, y, w, h = box
    H, W = eq.shape[:2]
    x0, y0, x1, y1 = max(0, x - w // 2), max(0, y - h // 2), min(W, x + w + w // 2), min(H, y + h + h // 2)
    lo = max(_CASCADE_WINDOW, int(0.7 * w))
    if x1 - x0 < lo or y1 - y0 < lo:
        return False
    near = _alt2_boxes(eq[y0:y1, x0:x1], lo, int(np.ceil(1.45 * w)))
    return any(_iou(box, (bx + x0, by + y0, bw, bh)) >= 0.3 for bx, by, bw, bh in near)


def _search(gray: np.ndarray, lo: int, hi: int | None) -> tuple[list, bool]:
    """Face boxes of `gray` with sides from `lo` to `hi` px and whether they are confirmed.

    The default cascade's boxes that alt2 confirms (see :func:`_confirmed`);
    else alt2's own boxes over the whole range; else, unconfirmed, the
    default cascade's boxes.  Largest first, overlaps (IoU >= 0.3) dropped.
    """
    eq = cv2.equalizeHist(gray)
    found = _default_boxes(eq, lo, hi)
    boxes = [b for b in found if _confirmed(eq, b)]
    if not boxes:
        boxes = _alt2_boxes(eq, lo, hi)
    ok = bool(boxes)
    if not ok:
        boxes = found
    return sorted(_suppress(boxes), key=lambda b: -b[2] * b[3]), ok


def detect_face_boxes(
    gray: np.ndarray, *, min_side: int | None = None, max_side: int | None = None
) -> list[tuple[int, int, int, int]]:
    """Frontal face boxes found by OpenCV's Haar cascades.

    Parameters
    ----------
    gray : ndarray of shape (H, W), uint8
        The (scaled) photo in grey.
    min_side, max_side : int, optional
        Smallest and largest box side searched, pixels of `gray`; by default
        from ``max(24, 0.12 * min(H, W))`` up.

    Returns
    -------
    list of tuple of 4 int
        ``(x, y, w, h)`` in `gray`'s pixels, largest first, boxes overlapping
        a larger one by IoU >= 0.3 dropped: the frontalface_default boxes
        that the alt2 cascade confirms, else alt2's boxes, else the
        unconfirmed default boxes.
    """
    lo = _first_pass_min_side(gray.shape) if min_side is None else max(_CASCADE_WINDOW, int(min_side))
    return _search(gray, lo, max_side)[0]


def _suppress(boxes):
    keep = []
    for b in sorted(boxes, key=lambda b: -b[2] * b[3]):
        if all(_iou(b, k) < 0.3 for k in keep):
            keep.append(b)
    return keep


def _iou(a, b):
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    ix = max(0, min(ax + aw, bx + bw) - max(ax, bx))
    iy = max(0, min(ay + ah, by + bh) - max(ay, by))
    inter = ix * iy
    return inter / float(aw * ah + bw * bh - inter)


def _scaled(image_bgr: np.ndarray, s: float) -> np.ndarray:
    if s == 1:
        return image_bgr
    h0, w0 = image_bgr.shape[:2]
    size = (max(1, round(w0 * s)), max(1, round(h0 * s)))
    return cv2.resize(image_bgr, size, interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)


def _fine_pass(image_bgr: np.ndarray, s: float, gray: np.ndarray, min_eye_distance: float):
    """Boxes too small for the first pass: ``(boxes, confirmed, scale)``.

    Boxes are in pixels of the photo scaled by `scale`: the first pass's
    scale `s`, or larger (an upscaled copy where the photo is small) when at
    `s` the smallest face, ``_BOX_PER_EYE * min_eye_distance`` wide, would
    span fewer than 30 pixels.  Only boxes from that size up to a little
    above the first pass's smallest are searched.  No boxes when the first
    pass already covered such faces.
    """
    smallest = _BOX_PER_EYE * min_eye_distance  # photo pixels
    covered = _first_pass_min_side(gray.shape) / s  # the first pass's smallest box, photo pixels
    if smallest >= covered:
        return [], False, s
    s2 = max(s, _FINE_MIN_BOX / smallest)
    g2 = gray if s2 == s else cv2.cvtColor(_scaled(image_bgr, s2), cv2.COLOR_BGR2GRAY)
    lo = max(_CASCADE_WINDOW, int(0.9 * smallest * s2))
    hi = int(np.ceil(1.25 * covered * s2))
    boxes, ok = _search(g2, lo, hi)
    return boxes, ok, s2


def _first_features(image_bgr: np.ndarray, boxes: list, s: float, sf: float):
    """Features of the first of `boxes` (in the photo scaled by `s`) that holds a face's.

    They are located in the photo scaled by `sf`.  Returns ``(points (5, 2)
    in photo pixels, confidences (5,), face box (x, y, w, h) in photo
    pixels)``; raises the first box's FeatureError if none holds them.
    """
    src = _scaled(image_bgr, sf)
    src_gray = cv2.cvtColor(src, cv2.COLOR_BGR2GRAY)
    first_error = None
    for b in boxes:
        try:
            pts, conf = _features_in_box(src, src_gray, tuple(v * sf / s for v in b), sf)
        except FeatureError as e:
            first_error = first_error or e
            continue
        return pts, conf, tuple(np.array(b) / s)
    raise first_error


def detect_classic(image_bgr: np.ndarray, *, min_eye_distance: float = MIN_EYE_DISTANCE) -> Landmarks:
    """Detect both eyes, both brows and the mouth on the largest face.

    The Haar cascades first search the photo scaled to at most 640 pixels
    (WORK_SIDE) for faces at least 0.12 of its short side, which is all a
    portrait costs.  Boxes of the frontalface_default cascade count when
    the alt2 cascade, run on the box's neighbourhood, confirms them (see
    :func:`detect_face_boxes`).  If that pass confirms no face, a second one
    searches the faces smaller than that, down to outer eye corners
    `min_eye_distance` apart (at the same scale, or upscaled where such a
    face would span fewer than 30 pixels), and locates the features in the
    full-resolution photo; it also runs, and its faces are counted too, when
    the largest face of the first pass is less than 1.5 times that pass's
    smallest box.  Unconfirmed boxes are used only when neither
    pass confirms any.  Boxes are tried largest first until one holds a
    face's features.

    Parameters
    ----------
    image_bgr : ndarray of shape (H, W, 3), uint8
        The photo in OpenCV's BGR channel order.
    min_eye_distance : float, optional
        Smallest face searched for: distance of the outer eye corners, photo
        pixels (default 40).

    Returns
    -------
    Landmarks
        ``features`` in image pixels with confidences; ``scheme="classic"``;
        ``n_faces`` counts the boxes of the pass used.

    Raises
    ------
    ValueError
        `min_eye_distance` is not positive.
    NoFaceFound
        No frontal face in the photo.
    FeatureError
        The features found contradict the geometry of a face, in every box.
    """
    if not float(min_eye_distance) > 0:
        raise ValueError(f"min_eye_distance must be > 0 pixels, got {min_eye_distance}")
    h0, w0 = image_bgr.shape[:2]
    s = min(1.0, WORK_SIDE / max(h0, w0))
    small = _scaled(image_bgr, s)
    gray = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY)
    min_side = _first_pass_min_side(gray.shape)
    boxes, ok = _search(gray, min_side, None)
    s_box = sf = s
    near_limit = ok and max(b[2] for b in boxes) < _ALSO_FINE_BELOW * min_side
    if not ok or near_limit:
        fine, fine_ok, s2 = _fine_pass(image_bgr, s, gray, min_eye_distance)
        if near_limit and fine_ok:
            # The largest face is near the first pass's smallest, so smaller
            # ones may be there unseen: count them too.
            k = s / s2
            merged = _suppress(boxes + [tuple(v * k for v in b) for b in fine])
            boxes, sf = sorted(merged, key=lambda b: -b[2] * b[3]), max(1.0, s2)
        elif not ok and (fine_ok or (fine and not boxes)):
            # Small faces: features from the full-resolution photo (or the
            # upscaled one), where the eyes span more than a few pixels.
            boxes, s_box, sf = fine, s2, max(1.0, s2)
    if not boxes:
        raise NoFaceFound("no frontal face found in the photo")
    pts_img, conf, face_box = _first_features(image_bgr, boxes, s_box, sf)
    notes = ()
    if len(boxes) > 1:
        notes = (f"{len(boxes)} faces found; using the largest",)
    feats = Features(points=pts_img, confidence=conf, face_box=face_box)
    return Landmarks(features=feats, scheme="classic", n_faces=len(boxes), notes=notes)


def _features_in_box(small: np.ndarray, gray: np.ndarray, box, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Features (5, 2) in photo pixels and confidences (5,) for face `box` of `gray`.

    `small` and `gray` are the photo scaled by `s` (BGR and grey); `box` is
    ``(x, y, w, h)`` in their pixels.
    """
    x, y, w, h = box
    # Work on the face alone at a fixed size so every threshold is in face units.
    side = 200
    pad = 0.15
    bx0, by0 = x - pad * w, y - pad * h
    scale = side / ((1 + 2 * pad) * w)
    # one scale in x and y keeps pixels square; warpAffine has no area filter, so blur first
    M = np.array([[scale, 0, -bx0 * scale], [0, scale, -by0 * scale]], dtype=np.float64)
    sigma = 0.5 * (1 / scale - 1) if scale < 1 else 0.0
    src = cv2.GaussianBlur(gray, (0, 0), sigma) if sigma > 0.3 else gray
    face = cv2.warpAffine(src, M, (side, round((1 + 2 * pad) * h * scale)), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
    red = None
    if not _is_gray(small):
        cr = cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb)[:, :, 1]
        cr = cv2.GaussianBlur(cr, (0, 0), sigma) if sigma > 0.3 else cr
        red = cv2.warpAffine(cr, M, (face.shape[1], face.shape[0]), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
    pts, conf = _features_in_face(face, pad, red)
    # back to the photo: pixel indices of the working image, then facemap's
    # pixel-centre convention (+0.5), then the photo's scale
    inv = cv2.invertAffineTransform(M)
    pts_small = pts @ inv[:, :2].T + inv[:, 2]
    return (pts_small + 0.5) / s, conf


def _is_gray(bgr: np.ndarray) -> bool:
    b, g_, r = (bgr[::4, ::4, i].astype(np.int16) for i in range(3))
    return int(np.abs(b - g_).max()) <= 2 and int(np.abs(r - g_).max()) <= 2


def _features_in_face(face: np.ndarray, pad: float, red: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Feature centres (5, 2) and confidences (5,) in the 200-px face image."""
    H, W = face.shape
    fw = W / (1 + 2 * pad)  # face box width in this image
    ox = oy = pad * fw  # face box origin
    g = cv2.GaussianBlur(cv2.equalizeHist(face), (0, 0), 1.5).astype(np.float32)

    def fx(u):
        return ox + u * fw

    def fy(v):
        return oy + v * fw

    # Eyes: the pair of cascade candidates that best fits a face (level, 0.3-0.55
    # face widths apart, similar sizes, centred, at the eye line); per side, the
    # darkest blob where the pair is missing.
    cands = _cascade("haarcascade_eye.xml").detectMultiScale(
        cv2.equalizeHist(face), scaleFactor=1.05, minNeighbors=3, minSize=(int(0.12 * fw), int(0.12 * fw)),
        maxSize=(int(0.4 * fw), int(0.4 * fw)))
    boxes = [(np.array([bx + bw / 2, by + bh / 2]), float(bw)) for bx, by, bw, bh in cands
             if fy(0.22) <= by + bh / 2 <= fy(0.55)]
    best_pair, best_cost = None, np.inf
    for a, sa in boxes:
        for b, sb in boxes:
            if b[0] <= a[0]:
                continue
            d = float(np.linalg.norm(b - a)) / fw
            if not 0.28 <= d <= 0.6:
                continue
            cost = (abs(b[1] - a[1]) / (d * fw) + abs(d - 0.42) + 0.25 * abs(np.log(sa / sb))
                    + 2 * abs(0.5 * (a[0] + b[0]) - fx(0.5)) / fw + abs(0.5 * (a[1] + b[1]) - fy(0.40)) / fw)
            if cost < best_cost:
                best_pair, best_cost = (a, b), cost
    # one candidate alone fixes its side, and the eye line's height for the other
    single = None
    if best_pair is None:
        near = [(abs(c[1] - fy(0.40)) + abs(abs(c[0] - fx(0.5)) - 0.21 * fw), c) for c, _ in boxes
                if 0.1 * fw <= abs(c[0] - fx(0.5)) <= 0.32 * fw]
        if near:
            single = min(near, key=lambda t: t[0])[1]
    eyes, confs = [], []
    for k, side_u in enumerate(((0.1, 0.5), (0.5, 0.9))):
        if best_pair is not None:
            eyes.append(best_pair[k].astype(np.float64))
            confs.append(float(np.clip(0.95 - best_cost, 0.3, 0.95)))
            continue
        if single is not None and (single[0] < fx(0.5)) == (k == 0):
            eyes.append(single.astype(np.float64))
            confs.append(0.6)
            continue
        expect = np.array([fx(0.5 * (side_u[0] + side_u[1]) + (0.02 if k == 0 else -0.02)), fy(0.40)])
        if single is not None:
            # mirror the found eye about the face box's centre line; the darkest
            # blob there is as often a brow or a shadow as the eye
            eyes.append(np.array([2 * fx(0.5) - single[0], single[1]], dtype=np.float64))
            confs.append(0.3)
            continue
        # no eye found at all (glasses, shadow): the face box's proportions
        eyes.append(expect.astype(np.float64))
        confs.append(0.15)
    eye_l, eye_r = eyes
    iod = float(np.linalg.norm(eye_r - eye_l))
    if not (0.25 * fw <= iod <= 0.65 * fw):
        raise FeatureError(f"eyes found {iod / fw:.2f} face widths apart; a face has 0.3-0.5")
    tilt = np.degrees(np.arctan2(eye_r[1] - eye_l[1], eye_r[0] - eye_l[0]))
    if abs(tilt) > 25:
        raise FeatureError(f"the eye line is tilted {tilt:.0f} degrees; only near-upright faces are supported")

    # Brows: a dark horizontal band above each eye (horizontal integral projection),
    # preferring the band nearest the usual brow height (about 0.3 eye distances up).
    brows = []
    for e in (eye_l, eye_r):
        x0, x1 = int(e[0] - 0.22 * iod), int(e[0] + 0.22 * iod)
        y0, y1 = int(e[1] - 0.45 * iod), int(e[1] - 0.14 * iod)
        x0, x1, y0, y1 = max(0, x0), min(W, x1), max(0, y0), min(H, y1)
        prof = g[y0:y1, x0:x1].mean(axis=1)
        prof = np.convolve(prof, np.ones(3) / 3, mode="same")
        offs = (e[1] - (y0 + np.arange(len(prof)))) / iod
        score = (np.median(prof) - prof) / 255.0 - 0.5 * np.abs(offs - 0.27)
        k = int(np.argmax(score[1:-1])) + 1 if len(prof) > 2 else 0
        depth = float(np.median(prof) - prof[k]) / 255.0
        brows.append((np.array([e[0], y0 + k], dtype=np.float64), float(np.clip(depth * 4, 0.1, 0.9))))

    # Mouth: the lips are the reddest, darkest horizontal band below the nose
    # (mouth map after Hsu et al.); on gray photos darkness alone.
    mid = 0.5 * (eye_l + eye_r)
    x0, x1 = int(mid[0] - 0.4 * iod), int(mid[0] + 0.4 * iod)
    y0, y1 = int(mid[1] + 0.88 * iod), int(min(H, mid[1] + 1.45 * iod))
    x0, x1 = max(0, x0), min(W, x1)
    if y1 - y0 < 5:
        raise FeatureError("the mouth would lie outside the face")
    region = g[y0:y1, x0:x1]
    dark = (np.median(region) - region) / 255.0
    lip = np.zeros_like(dark)
    if red is not None:
        cr = red[y0:y1, x0:x1]
        lip = np.clip((cr - np.median(cr)) / (cr.std() + 1e-6), 0, None) * 0.15
    m = np.clip(dark, 0, None) + lip
    prof = m.mean(axis=1)
    prof = np.convolve(prof, np.ones(5) / 5, mode="same")
    offs = (y0 + np.arange(len(prof)) - mid[1]) / iod
    score = prof - 0.3 * np.abs(offs - 1.1)
    k = int(np.argmax(score[2:-2])) + 2
    band = m[max(0, k - 4):k + 5].mean(axis=0)
    wts = np.clip(band - np.median(band), 0, None)
    cxm = x0 + (np.sum(wts * np.arange(len(band))) / wts.sum() if wts.sum() > 0 else len(band) / 2)
    mouth = np.array([0.3 * cxm + 0.7 * mid[0], y0 + k], dtype=np.float64)
    mconf = float(np.clip(prof[k] * 4, 0.1, 0.9))
    drop = (mouth[1] - mid[1]) / iod
    if not (0.7 <= drop <= 1.5):
        raise FeatureError(f"the mouth lies {drop:.2f} eye distances below the eyes; a face has 0.8-1.3")

    pts = np.array([eye_l, eye_r, brows[0][0], brows[1][0], mouth], dtype=np.float64)
    check_face_geometry(pts)
    conf = np.array([confs[0], confs[1], brows[0][1], brows[1][1], mconf], dtype=np.float32)
    return pts, conf
