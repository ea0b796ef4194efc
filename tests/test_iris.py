"""The iris of every open eye (issue 18): MediaPipe's iris model, closed or hidden eyes, the gaze it drives."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from _faces import fitted_shared_faces, shared_faces
from facemap.rig.control import controls
from facemap.mapping import iris as iris_mod
from facemap.mapping.iris import MIN_OPENNESS, find_irises, irises_for
from facemap.mapping.models import ModelsMissing, model_path
from facemap.quality import polygon_mask


def _require_model() -> None:
    try:
        model_path("iris_landmark")
    except ModelsMissing as exc:
        pytest.fail(str(exc), pytrace=False)


@pytest.fixture(scope="module")
def faces():
    _require_model()
    return shared_faces()


@pytest.fixture(scope="module")
def fitted():
    _require_model()
    return fitted_shared_faces()


def _shifted(img: np.ndarray, d: tuple[float, float]) -> np.ndarray:
    """The image moved by d = (dx, dy) pixels (edge pixels repeated)."""
    m = np.float32([[1, 0, d[0]], [0, 1, d[1]]])
    return cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)


def test_the_centre_moves_with_the_photo(faces):
    # ground truth 1: the photo and its landmarks moved together by a sub-pixel shift: the
    # crops sample the same eye, so the centres move by the shift (the pixel convention holds);
    # the shifted photo is resampled twice (shift, crop), which moves the answer by up to 0.45 px
    rng = np.random.default_rng(18)
    for name, img, ib in faces[:3]:
        base = find_irises(img, ib)
        d = rng.uniform(-4, 4, 2)
        moved = find_irises(_shifted(img, d), ib + d)
        for e0, e1 in zip(base.eyes, moved.eyes):
            assert np.hypot(*(e1.centre - e0.centre - d)) < 0.6, (name, e0.centre, e1.centre, d)
            assert e1.radius == pytest.approx(e0.radius, abs=0.3)


def test_the_centre_follows_an_eye_moved_under_fixed_corners(faces):
    # ground truth 2: the eye moved inside the crop (the photo shifted by 6 % of the eye's width
    # across or 4 % down, the landmarks kept where they were): the model finds the iris where it
    # went.  Measured: median 0.2 px, worst 1.1 px (biden2, a 73 px wide eye, 0.4 of a model pixel)
    errors = []
    for name, img, ib in faces:
        base = find_irises(img, ib)
        w = np.linalg.norm(ib[45] - ib[42])
        for d in ((0.06 * w, 0.0), (-0.06 * w, 0.0), (0.0, 0.04 * w)):
            moved = find_irises(_shifted(img, d), ib)
            for e0, e1 in zip(base.eyes, moved.eyes):
                err = np.hypot(*(e1.centre - e0.centre - d))
                assert err < 1.3, (name, d, e0.centre, e1.centre, err)
                errors.append(err)
    assert np.median(errors) < 0.5, np.median(errors)


def test_irises_sit_in_the_eye_openings_of_the_six_faces(faces):
    for name, img, ib in faces:
        found = find_irises(img, ib)
        assert found.gaze and not found.notes, (name, found.notes)
        for k, eye in enumerate(found.eyes):
            ring = ib[36 + 6 * k:42 + 6 * k]
            width = float(np.linalg.norm(ring[3] - ring[0]))
            # inside the opening: dlib's six-point ring, which cuts across the lids' curves, grown by
            # a tenth of the eye's width
            inside = polygon_mask(ring, img.shape[:2])
            out = cv2.distanceTransform((~inside).astype(np.uint8), cv2.DIST_L2, 3)
            x, y = np.floor(eye.centre).astype(int)
            assert out[y, x] <= 0.1 * width, (name, k, eye.centre, out[y, x])
            # near dlib's eye centroid (the iris may look aside: a third of the eye's width)
            assert np.hypot(*(eye.centre - ring.mean(axis=0))) < 0.33 * width, (name, k)
            # an iris is about 11.7 mm across, the eye about 30 mm: a radius of 0.15-0.3 widths
            assert 0.15 * width < eye.radius < 0.3 * width, (name, k, eye.radius, width)
            assert eye.openness > 1.3 * MIN_OPENNESS and eye.is_open, (name, k, eye)
        # the two eyes' irises agree in size (one face, one distance)
        assert found.eyes[0].radius == pytest.approx(found.eyes[1].radius, rel=0.2), name


def test_the_right_eye_is_the_left_eye_mirrored(faces):
    # the model knows image-left eyes only: a mirrored photo swaps the eyes and mirrors the centres
    name, img, ib = faces[0]
    w = img.shape[1]
    flipped = np.ascontiguousarray(img[:, ::-1])
    ibf = ib.copy()
    ibf[:, 0] = w - ib[:, 0]
    # iBUG's eyes swap sides under a mirror: 36..41 <-> 45..42 (corner order kept)
    perm = np.arange(68)
    perm[36:42] = [45, 44, 43, 42, 47, 46]
    perm[42:48] = [39, 38, 37, 36, 41, 40]
    a = find_irises(img, ib)
    b = find_irises(flipped, ibf[perm])
    for k in range(2):
        mirrored = np.array([w - b.eyes[1 - k].centre[0], b.eyes[1 - k].centre[1]])
        assert np.hypot(*(a.eyes[k].centre - mirrored)) < 0.5, (k, a.eyes[k].centre, mirrored)


def _sunglasses(img: np.ndarray, ib: np.ndarray, seed: int) -> np.ndarray:
    """Dark lenses over both eyes: noisy near-black ellipses 1.6 eye widths wide, a glint on each."""
    rng = np.random.default_rng(seed)
    out = img.copy()
    for k in range(2):
        ring = ib[36 + 6 * k:42 + 6 * k]
        c = ring.mean(axis=0)
        w = float(np.linalg.norm(ring[3] - ring[0]))
        m = np.zeros(img.shape[:2], np.uint8)
        cv2.ellipse(m, (int(c[0]), int(c[1])), (int(0.8 * w), int(0.5 * w)), 0, 0, 360, 1, -1)
        lens = np.clip(rng.normal(18, 4, img.shape), 0, 255).astype(np.uint8)
        out[m.astype(bool)] = lens[m.astype(bool)]
        cv2.circle(out, (int(c[0] - 0.3 * w), int(c[1] - 0.2 * w)), max(1, int(0.05 * w)), (230, 230, 230), -1)
    return out


def test_sunglasses_turn_the_gaze_off_with_a_note(faces):
    for i, (name, img, ib) in enumerate(faces):
        found = find_irises(_sunglasses(img, ib, seed=i), ib)
        assert not found.gaze, (name, found.eyes)
        assert found.notes and all("gaze is off" in n for n in found.notes), name
        assert np.all(found.as_array()[:, 2] == 0)


@pytest.mark.gl
def test_closed_eyes_turn_the_gaze_off_with_a_note(gl_context, fitted):
    # closed eyes made by the renderer: the photo posed with the lids shut (blink 1).  On obama2 and
    # grace_hopper the posed lids leave a slit (obama2 shows a line of white under the lid), which
    # the model reads as a narrowed open eye; on the other four the lids meet.
    from render.offscreen import OffscreenRenderer

    _require_model()
    off = []
    for name, (img, wf, rig) in fitted.items():
        rest = find_irises(img, wf.ibug_points())
        with OffscreenRenderer(img, wf, context=gl_context) as r:
            shut = r.render(rig.pose(controls(blink_l=1, blink_r=1)))[..., 2::-1].copy()
            wink = r.render(rig.pose(controls(blink_l=1)))[..., 2::-1].copy()
        found = find_irises(shut, wf.ibug_points())
        for e0, e1 in zip(rest.eyes, found.eyes):
            # the model sees them close (or, on biden2's narrow eye, no iris left between them); the
            # closed lid is the lash band over the stretched crease skin (the brows' hair stays,
            # RigConfig.lid_row3_follow), which the model reads as up to 0.70 of grace_hopper's opening
            assert e1.openness < 0.75 * e0.openness or not e1.is_open, (name, e0.openness, e1.openness)
        if found.gaze:
            continue
        off.append(name)
        assert found.notes and all("gaze is off" in n for n in found.notes), (name, found.notes)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            arr = irises_for(shut, wf)
        assert np.all(arr[:, 2] == 0)
        assert [str(w.message) for w in caught if w.category is UserWarning] == list(found.notes), name
        # one eye shut is enough to keep both still: the note names the image-left eye
        one = find_irises(wink, wf.ibug_points())
        assert not one.gaze and [n.split(" eye ")[0] for n in one.notes] == ["image-left"], (name, one.notes)
    assert len(off) >= 4, off
    assert {"biden", "obama"} <= set(off), off
    gl_context.make_current()


@pytest.mark.gl
def test_gaze_moves_a_large_share_of_every_eye_on_the_six_faces(gl_context, fitted):
    # with the model's irises, gaze_x=1 changes much of each eye opening on every face (biden's
    # eyes, where the darkest-disc search found nothing to move, included)
    from render.offscreen import OffscreenRenderer

    _require_model()
    for name, (img, wf, rig) in fitted.items():
        with OffscreenRenderer(img, wf, context=gl_context, irises=irises_for(img, wf)) as r:
            rest = r.render(None)[..., :3].astype(int)
            right = r.render(rig.pose(controls(gaze_x=1)))[..., :3].astype(int)
        for s in ("l", "r"):
            m = polygon_mask(wf.nodes[wf.group(f"eye_{s}_opening")], rest.shape[:2])
            changed = (np.abs(rest - right).max(axis=-1) > 8) & m
            assert changed.sum() > 0.3 * m.sum(), (name, s, changed.sum() / m.sum())
    gl_context.make_current()


@pytest.mark.gl
def test_no_iris_keeps_the_eyes_still(gl_context, fitted):
    from render.offscreen import OffscreenRenderer

    img, wf, rig = next(iter(fitted.values()))
    off = irises_for(img, wf)
    off[:, 2] = 0.0
    with OffscreenRenderer(img, wf, context=gl_context, irises=off) as r:
        assert all(i.radius == 0 for i in r.renderer.eyes.irises)
        a = r.render(rig.pose(controls(blink_l=0.2)))
        b = r.render(rig.pose(controls(blink_l=0.2, gaze_x=1)))
    assert np.array_equal(a, b)
    gl_context.make_current()


def test_bad_input_is_refused(faces, fitted):
    from facemap.look.eyes import eye_look

    name, img, ib = faces[0]
    with pytest.raises(ValueError, match="68 finite"):
        find_irises(img, ib[:60])
    with pytest.raises(ValueError, match="uint8"):
        find_irises(img.astype(np.float32), ib)
    same = ib.copy()
    same[39] = same[36]
    with pytest.raises(ValueError, match="coincide"):
        find_irises(img, same)
    photo, wf, _ = next(iter(fitted.values()))
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        eye_look(photo, wf, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=">= 0"):
        eye_look(photo, wf, [[1, 1, -1], [2, 2, 3]])


def test_a_missing_model_falls_back_with_a_warning(monkeypatch, tmp_path, faces):
    monkeypatch.setenv("FACEMAP_MODELS", str(tmp_path))
    monkeypatch.setattr(iris_mod, "_net", iris_mod._net.__wrapped__)  # no cached net
    name, img, ib = faces[0]
    with pytest.raises(ModelsMissing, match="fetch_models.py"):
        find_irises(img, ib)

    class _Wf:
        def ibug_points(self):
            return ib

    with pytest.warns(RuntimeWarning, match="darkest disc"):
        assert irises_for(img, _Wf()) is None


def test_an_upside_down_face_keeps_its_irises_and_its_gaze(faces):
    # ground truth: the photo and its landmarks turned by 180 degrees (whole pixels, exact): the
    # irises are found at the turned centres and the eyes still count as open (the lids are
    # measured down the face, from the eyes towards the mouth, not down the photo)
    for name, img, ib in faces[:3]:
        h, w = img.shape[:2]
        base = find_irises(img, ib)
        turned = find_irises(cv2.rotate(img, cv2.ROTATE_180), np.array([w, h]) - ib)
        assert base.gaze and turned.gaze, (name, turned.notes)
        for e0, e1 in zip(base.eyes, turned.eyes):
            assert np.hypot(*((np.array([w, h]) - e1.centre) - e0.centre)) < 1.0, name
            assert e1.depth == pytest.approx(e0.depth, abs=0.1)
