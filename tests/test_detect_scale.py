"""Small faces: both detectors on the six development faces pasted, small, into a large scene.

The set is built here, in memory, and nothing is written to disk: each of the
six faces (``../shared/faces`` with its dlib-predicted 68 landmarks, the
astronaut from ``skimage.data``, Grace Hopper from matplotlib) is scaled so
that its outer eye corners (iBUG points 36 and 45) are ``eye_px`` apart and
blended, through a feathered ellipse around its face box, into a 1024 x 817
synthetic cluttered background (seeded noise at several scales, soft-edged
shapes, bands of skimage's grass, gravel and brick textures).

A face counts as found when the detector's largest face has its eyes within
``TOL`` (0.25) outer-eye distances of the truth: the outer eye corners
(ibug68 36 and 45) for ``mesh``; for ``classic``, which gives eye centres, the
centres of the six eye landmarks of each eye.

Measured (``bench/detect_recall.py --seeds 3``): the mesh detector finds
every face at 40, 60, 90 and 140 px; the classic one 94 % at 40 and 60 px,
all from 90 px (see ``CLASSIC_MIN_RECALL``).

The helpers come before the imports of the code under test so that
``bench/detect_recall.py`` can import them alone.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
import pytest

from _faces import shared_faces

SCENE_SIZE = (1024, 817)  # (width, height), the lectern photo
EYE_SIZES = (40, 60, 90, 140)  # outer-eye-corner distances, pixels
TOL = 0.25  # eye error allowed, in outer-eye distances


def background(size: tuple[int, int] = SCENE_SIZE, seed: int = 0) -> np.ndarray:
    """A face-free cluttered scene, the same for the same `seed` (a new copy each call).

    Parameters
    ----------
    size : tuple of 2 int
        ``(width, height)`` in pixels.
    seed : int
        Seed of the random generator.

    Returns
    -------
    ndarray of shape (height, width, 3), uint8
        BGR image: coloured noise at 4 scales, 40 soft-edged rectangles and
        ellipses, and 3 bands of real texture (skimage's grass, gravel, brick).
    """
    return _background(tuple(size), int(seed)).copy()


@lru_cache(maxsize=8)
def _background(size: tuple[int, int], seed: int) -> np.ndarray:
    import skimage.data

    w, h = size
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w, 3), np.float32)
    for cell, amp in ((256, 70.0), (64, 40.0), (16, 20.0), (4, 10.0)):
        n = rng.normal(0, 1, (h // cell + 2, w // cell + 2, 3)).astype(np.float32)
        img += amp * cv2.resize(n, (w + 2 * cell, h + 2 * cell), interpolation=cv2.INTER_CUBIC)[cell:cell + h, cell:cell + w]
    img += rng.uniform(60, 180, 3).astype(np.float32)
    for _ in range(40):
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        ax = (int(rng.uniform(10, 160)), int(rng.uniform(10, 160)))
        ellipse, angle = rng.random() < 0.5, float(rng.uniform(0, 180))
        sigma = float(rng.uniform(0.7, 4))
        colour = rng.uniform(0, 255, 3).astype(np.float32)
        # drawn and blurred in the shape's own neighbourhood only
        r = max(ax) + int(3 * sigma) + 2
        x0, y0, x1, y1 = max(0, c[0] - r), max(0, c[1] - r), min(w, c[0] + r), min(h, c[1] + r)
        if x1 <= x0 or y1 <= y0:
            continue
        layer = np.zeros((y1 - y0, x1 - x0), np.float32)
        cl = (c[0] - x0, c[1] - y0)
        if ellipse:
            cv2.ellipse(layer, cl, ax, angle, 0, 360, 1.0, -1)
        else:
            cv2.rectangle(layer, (cl[0] - ax[0], cl[1] - ax[1]), (cl[0] + ax[0], cl[1] + ax[1]), 1.0, -1)
        a = 0.8 * cv2.GaussianBlur(layer, (0, 0), sigma)[..., None]
        img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - a) + a * colour
    for tex in (skimage.data.grass(), skimage.data.gravel(), skimage.data.brick()):
        y0 = int(rng.uniform(0, h - 160))
        band = cv2.resize(tex, (w, 160)).astype(np.float32)[..., None] * rng.uniform(0.5, 1.2, 3).astype(np.float32)
        img[y0:y0 + 160] = 0.5 * img[y0:y0 + 160] + 0.5 * band
    out = np.clip(img, 0, 255).astype(np.uint8)
    out.setflags(write=False)
    return out


def paste_face(scene: np.ndarray, face: np.ndarray, ibug68: np.ndarray, eye_px: float, centre: tuple[float, float]):
    """Blend `face` into `scene`, scaled so its outer eye corners are `eye_px` apart.

    Parameters
    ----------
    scene : ndarray of shape (H, W, 3), uint8
        Modified in place.
    face : ndarray of shape (h, w, 3), uint8
        The source photo.
    ibug68 : ndarray of shape (68, 2)
        Its landmarks, ``(x, y)`` pixels.
    eye_px : float
        Wanted distance of points 36 and 45 in `scene`, pixels.
    centre : tuple of 2 float
        Where the landmarks' centroid lands in `scene`, pixels.

    Returns
    -------
    ndarray of shape (68, 2), float64
        The landmarks in `scene`'s pixels.
    """
    g = np.asarray(ibug68, np.float64)
    k = eye_px / float(np.linalg.norm(g[45] - g[36]))
    c = g.mean(0)
    # the head and some hair and neck: 1.6 x 2.1 landmark extents around the centroid
    ext = g.max(0) - g.min(0)
    half = np.array([0.95 * ext[0], 1.25 * ext[1]])
    x0, y0 = np.floor(c - half).astype(int)
    x1, y1 = np.ceil(c + half).astype(int)
    hs, ws = face.shape[:2]
    x0, y0, x1, y1 = max(0, x0), max(0, y0), min(ws, x1), min(hs, y1)
    patch = face[y0:y1, x0:x1]
    pw, ph = max(1, round((x1 - x0) * k)), max(1, round((y1 - y0) * k))
    patch = cv2.resize(patch, (pw, ph), interpolation=cv2.INTER_AREA if k < 1 else cv2.INTER_CUBIC)
    # the patch's scale per axis after rounding; pixel-corner convention
    kx, ky = pw / (x1 - x0), ph / (y1 - y0)
    cx, cy = (c[0] - x0) * kx, (c[1] - y0) * ky
    mask = np.zeros((ph, pw), np.float32)
    cv2.ellipse(mask, (round(cx), round(cy)), (max(1, round(half[0] * kx * 0.85)), max(1, round(half[1] * ky * 0.85))),
                0, 0, 360, 1.0, -1)
    mask = cv2.GaussianBlur(mask, (0, 0), max(1.0, 0.06 * pw))[..., None]
    ox, oy = round(centre[0] - cx), round(centre[1] - cy)
    H, W = scene.shape[:2]
    sx0, sy0, sx1, sy1 = max(0, ox), max(0, oy), min(W, ox + pw), min(H, oy + ph)
    if sx1 > sx0 and sy1 > sy0:
        p = patch[sy0 - oy:sy1 - oy, sx0 - ox:sx1 - ox].astype(np.float32)
        m = mask[sy0 - oy:sy1 - oy, sx0 - ox:sx1 - ox]
        s = scene[sy0:sy1, sx0:sx1].astype(np.float32)
        scene[sy0:sy1, sx0:sx1] = np.clip(s * (1 - m) + p * m + 0.5, 0, 255).astype(np.uint8)
    return (g - [x0, y0]) * [kx, ky] + [ox, oy]


def small_face_set(sizes=EYE_SIZES, scene_size: tuple[int, int] = SCENE_SIZE, seed: int = 0):
    """[(name, eye_px, scene (H, W, 3) uint8, ibug68 (68, 2) in the scene)]: each face at each size, one per scene.

    The face lies at a seeded random place, wholly inside the scene.
    """
    faces = shared_faces()
    bg = background(scene_size, seed)
    rng = np.random.default_rng(seed + 1)
    out = []
    for name, img, g in faces:
        ext = g.max(0) - g.min(0)
        for px in sizes:
            k = px / float(np.linalg.norm(g[45] - g[36]))
            margin = 1.3 * ext * k
            c = (rng.uniform(margin[0], scene_size[0] - margin[0]), rng.uniform(margin[1], scene_size[1] - margin[1]))
            scene = bg.copy()
            out.append((name, px, scene, paste_face(scene, img, g, px, c)))
    return out


def eye_error(lm, truth: np.ndarray) -> float:
    """Larger of the two eyes' errors, in outer-eye distances of `truth`.

    `lm` is a ``facemap.types.Landmarks``: the mesh backend is scored on the
    outer eye corners (ibug68 36, 45), the classic one (eye centres only) on
    the centres of the six landmarks of each eye.
    """
    iod = float(np.linalg.norm(truth[45] - truth[36]))
    if lm.ibug68 is not None:
        pred, ref = np.asarray(lm.ibug68, np.float64)[[36, 45]], truth[[36, 45]]
    else:
        pred = np.asarray(lm.features.points, np.float64)[:2]
        ref = np.stack([truth[36:42].mean(0), truth[42:48].mean(0)])
    return float(np.linalg.norm(pred - ref, axis=1).max() / iod)


def recall_rows(detector: str, items):
    """[(name, eye_px, found: bool, error or None, ms)] of ``facemap.mapping.detect.detect`` on `items`."""
    import time

    from facemap.errors import FacemapError
    from facemap.mapping.detect import detect

    rows = []
    for name, px, scene, truth in items:
        t = time.perf_counter()
        try:
            lm = detect(scene, detector=detector)
        except FacemapError:
            lm = None
        ms = (time.perf_counter() - t) * 1000
        err = None if lm is None else eye_error(lm, truth)
        rows.append((name, px, err is not None and err <= TOL, err, ms))
    return rows


def recall_table(rows) -> dict:
    """{eye_px: (found, total)} of `recall_rows` output."""
    out: dict = {}
    for _, px, ok, _, _ in rows:
        f, n = out.get(px, (0, 0))
        out[px] = (f + int(ok), n + 1)
    return out


# ---------------------------------------------------------------------------
# Imports of the code under test come after the helpers so that
# bench/detect_recall.py can import the helpers alone.

from facemap.errors import NoFaceFound  # noqa: E402
from facemap.mapping import detect_mesh as dm  # noqa: E402
from facemap.mapping.detect import detect  # noqa: E402
from facemap.mapping.models import MODEL_FILES, ModelsMissing, model_path  # noqa: E402

# What the classic detector honestly reaches.  bench/detect_recall.py
# --seeds 3 (18 faces per size): 40 px 17/18, 60 px 17/18, 90 and 140 px
# 18/18 (before the multi-scale Haar pass: 6, 14, 16 and 17 of 18).  Its
# misses are a face the Haar pass does not find and faces it finds whose eyes
# the projections place wrongly (a turned head's ear taken for an eye, a box
# off-centre).  The mesh detector: 18/18 at every size (before: 15, 17, 18,
# 18).  Tested here on this set (seed 0) at 40 px, where the second Haar
# pass matters, with one miss of six allowed; 60 px is left to the bench to
# keep this test fast; 90 and 140 px go through the first pass, as portraits do.
CLASSIC_MIN_RECALL = {40: 5 / 6}


def require_models() -> None:
    problem = None
    try:
        for name in MODEL_FILES:
            model_path(name)
    except ModelsMissing as exc:
        problem = str(exc)
    if problem is not None:
        pytest.fail(problem, pytrace=False)


@pytest.fixture(scope="module")
def face_set():
    return small_face_set()


def _table_text(rows) -> str:
    return "\n".join(f"{n:26s} {px:4d} px  {'found' if ok else 'MISSED'}  err {e if e is None else round(e, 3)}"
                     for n, px, ok, e, _ in rows)


def test_the_set_is_what_it_says(face_set):
    """Six faces x four sizes, eye distances as asked, faces inside a 1024 x 817 scene."""
    assert len(face_set) == 6 * len(EYE_SIZES)
    for _, px, scene, truth in face_set:
        assert scene.shape == (SCENE_SIZE[1], SCENE_SIZE[0], 3)
        assert abs(np.linalg.norm(truth[45] - truth[36]) - px) < 0.02 * px
        assert truth.min() >= 0 and np.all(truth.max(0) < SCENE_SIZE)


def test_mesh_finds_every_face_from_40_px(face_set):
    require_models()
    rows = recall_rows("mesh", face_set)
    assert all(ok for _, _, ok, _, _ in rows), _table_text(rows)


def test_classic_recall_by_size(face_set):
    rows = recall_rows("classic", [it for it in face_set if it[1] in CLASSIC_MIN_RECALL])
    table = recall_table(rows)
    for px, want in CLASSIC_MIN_RECALL.items():
        found, n = table[px]
        assert found / n >= want - 1e-9, (px, found, n, _table_text(rows))


@pytest.mark.parametrize("detector", ["mesh", "classic"])
def test_background_alone_has_no_face(detector):
    """The windows of the small-face passes find nothing in the face-free scene."""
    if detector == "mesh":
        require_models()
    # "no face found", not "face-like regions ... the mesh does not see a face":
    # the detector itself found nothing
    with pytest.raises(NoFaceFound, match="no (frontal )?face found"):
        detect(background(seed=3), detector=detector)


@pytest.mark.parametrize("detector", ["mesh", "classic"])
def test_two_small_faces_give_the_larger_and_a_note(detector):
    if detector == "mesh":
        require_models()
    faces = {n: (img, g) for n, img, g in shared_faces()}
    # 1600 x 1200: both faces are small for the mesh's whole-image pass, which
    # would otherwise count only the larger (see detect_mesh._face_lists)
    scene = background((1600, 1200), seed=5)
    small = paste_face(scene, *faces["obama.jpg"], 40, (400, 400))
    large = paste_face(scene, *faces["skimage:astronaut"], 90, (1150, 750))
    lm = detect(scene, detector=detector)
    assert lm.n_faces == 2
    assert any("2 faces found; using the largest" in n for n in lm.notes), lm.notes
    assert eye_error(lm, large) <= TOL, eye_error(lm, small)


def test_portrait_takes_the_whole_image_pass_only(monkeypatch):
    """A portrait costs one detector pass (plus the refinement of a small box), as before."""
    require_models()
    import skimage.data

    calls = []
    real = dm.blazeface._detect_window
    monkeypatch.setattr(dm.blazeface, "_detect_window", lambda *a: calls.append(a[1:5]) or real(*a))
    real_square = dm.facemesh._detect_square  # the turned search's passes
    monkeypatch.setattr(dm.facemesh, "_detect_square", lambda *a: calls.append("turned") or real_square(*a))
    dm.detect_mesh(cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR))
    assert len(calls) <= 2, calls
    assert calls[0] == (0, 0, 512, 512)


def test_window_grid_covers_the_photo_at_each_scale():
    h, w = 817, 1024
    sides = dm.blazeface._window_sides(h, w, 40.0)
    assert sides == sorted(sides, reverse=True)
    assert sides[0] >= max(h, w) / 2 and 40.0 * 128 / sides[-1] >= 14 - 1e-6
    assert all(a / b <= 2 + 1e-9 for a, b in zip(sides, sides[1:]))
    for side in sides:
        wins = dm.blazeface._tiles(h, w, side)
        cover = np.zeros((h, w), bool)
        for x0, y0, x1, y1 in wins:
            cover[y0:y1, x0:x1] = True
        assert cover.all()
        # any square of half a window lies wholly inside one window
        rng = np.random.default_rng(side)
        for _ in range(200):
            q = side // 2
            x, y = rng.integers(0, w - q), rng.integers(0, h - q)
            assert any(x0 <= x and y0 <= y and x + q <= x1 and y + q <= y1 for x0, y0, x1, y1 in wins)
    assert dm.blazeface._window_sides(300, 200, 40.0) == []  # the whole-image pass sees such faces already


def test_min_eye_distance_must_be_positive():
    require_models()
    with pytest.raises(ValueError, match="min_eye_distance"):
        dm.detect_faces(background(), min_eye_distance=0)
    from facemap.mapping.detect_classic import detect_classic

    with pytest.raises(ValueError, match="min_eye_distance"):
        detect_classic(background(), min_eye_distance=-1)
