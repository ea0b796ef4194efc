"""Frames drawn through their dirty rectangles equal full renders, pixel for pixel."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, CONTROLS, controls
from facemap.rig import Rig

ROOT = Path(__file__).resolve().parents[1]
PHOTO = ROOT / "assets" / "faces" / "astronaut.jpg"


@pytest.fixture(scope="module")
def face():
    from facemap.face import load_photo_and_fit

    photo, fit = load_photo_and_fit(PHOTO, quiet=True)
    return photo, fit, Rig(fit.wireframe)


def _poses(rig, n=24, seed=3):
    """Rest, single controls and seeded random mixtures of all controls (head motion at idle scale)."""
    rng = np.random.default_rng(seed)
    lo = np.array([v[1] for v in CONTROLS.values()], np.float32)
    hi = np.array([v[2] for v in CONTROLS.values()], np.float32)
    head = [CONTROL_NAMES.index(k) for k in ("head_dx", "head_dy", "head_roll")]
    out = [controls(), controls(jaw_open=0.6), controls(blink_l=1.0), controls(lip_close=1.0, jaw_open=0.3)]
    for _ in range(n):
        c = (lo + (hi - lo) * rng.random(len(lo))) * (rng.random(len(lo)) < 0.5)
        c[head] *= 0.05
        out.append(c.astype(np.float32))
    return rig.pose_many(np.stack(out))


@pytest.mark.parametrize("size,msaa,fmt", [((512, 512), 0, "rgba"), ((512, 512), 0, "yuv420p"),
                                           ((640, 360), 0, "yuv420p"), ((360, 480), 4, "rgba")])
def test_damaged_frames_equal_full_renders(gl, face, size, msaa, fmt):
    from render.frames import DamagedFrames, rgba_to_yuv420p
    from render.offscreen import OffscreenRenderer

    photo, fit, rig = face
    poses = _poses(rig)
    with OffscreenRenderer(photo, fit.wireframe, size=size, msaa=msaa, context=gl) as a, \
            OffscreenRenderer(photo, fit.wireframe, size=size, msaa=msaa, context=gl) as b:
        frames = DamagedFrames(a, pixel_format=fmt, buffers=3)
        held = []  # a consumer may hold the last `buffers` frames: they must stay intact
        for k, nodes in enumerate(poses):
            full = b.render(nodes).copy()
            ref = rgba_to_yuv420p(full) if fmt == "yuv420p" else full
            got = frames.render(nodes)
            assert np.array_equal(got, ref), f"pose {k}: {np.count_nonzero(got != ref)} values differ"
            held.append((got, ref))
            held = held[-3:]
            for g, r in held:
                assert np.array_equal(g, r)
        assert frames.damage.rect(rig.rest) is None  # rest draws nothing
        assert frames.pixels_drawn < 0.6 * len(poses) * size[0] * size[1]


@pytest.mark.parametrize("fmt", ["rgba", "yuv420p"])
def test_render_many_equals_render_one_by_one(gl, face, fmt):
    """Frames made in a stream (each drawn and flushed before the one before is pasted) are the frames
    render() makes one by one, rest frames among them, and each stays intact for `buffers` frames."""
    from render.frames import DamagedFrames
    from render.offscreen import OffscreenRenderer

    photo, fit, rig = face
    poses = list(_poses(rig, n=10))
    poses[3:3] = [rig.rest, rig.rest]  # frames at rest draw nothing: the stream must skip them in step
    poses.append(rig.rest)
    with OffscreenRenderer(photo, fit.wireframe, size=(320, 240), context=gl) as a, \
            OffscreenRenderer(photo, fit.wireframe, size=(320, 240), context=gl) as b:
        one, many = DamagedFrames(a, pixel_format=fmt, buffers=3), DamagedFrames(b, pixel_format=fmt, buffers=3)
        held = []
        for k, got in enumerate(many.render_many(iter(poses))):
            ref = one.render(poses[k]).copy()
            assert np.array_equal(got, ref), f"pose {k}"
            held = (held + [(got, ref)])[-3:]
            for g, r in held:
                assert np.array_equal(g, r)
        assert k == len(poses) - 1 and many.frames == len(poses)
        assert list(many.render_many(iter([]))) == []


def test_dirty_rect_stays_near_the_face(gl, face):
    """The jaw and the head move only the face and the band around it; a blink only the eye."""
    from render.dirty import Damage
    from render.renderer import Renderer

    photo, fit, rig = face
    r = Renderer(gl.ctx, photo, fit.wireframe)
    try:
        d = Damage(r, (512, 512))
        band = fit.wireframe.nodes[fit.wireframe.group("border")]
        x0, y0 = band.min(axis=0)
        x1, y1 = band.max(axis=0)
        for c in (controls(jaw_open=1.0), controls(head_dx=0.01, head_roll=0.5)):
            x, y, w, h = d.rect(rig.pose(c))
            assert x >= x0 - 3 and y >= y0 - 3 and x + w <= x1 + 3 and y + h <= y1 + 3
            assert w * h < 0.4 * 512 * 512
        eye = fit.wireframe.nodes[fit.wireframe.group("eye_l_opening")].mean(axis=0)
        x, y, w, h = d.rect(rig.pose(controls(blink_l=1.0)))  # the lid rows reach up to the brow
        assert x <= eye[0] <= x + w and y <= eye[1] <= y + h and w * h < 0.02 * 512 * 512
    finally:
        r.release()


def test_dirty_rect_kept_between_frames_equals_a_fresh_one(gl, face):
    """A Damage reused frame after frame (it keeps the node sets of the last moved-node pattern)
    gives each pose the rectangle a new Damage gives it, when the pattern changes from frame to
    frame, comes back, or stays with other positions."""
    from render.dirty import Damage
    from render.renderer import Renderer

    photo, fit, rig = face
    poses = list(_poses(rig, n=12))
    rng = np.random.default_rng(5)
    base = poses[5]
    for _ in range(6):  # the same moved nodes, moved elsewhere; then a few nodes only
        poses.append(base + rng.normal(0, 0.3, base.shape).astype(np.float32) * (base != rig.rest))
    few = rig.rest.copy()
    few[rng.choice(len(few), 3, replace=False)] += 1.5
    poses += [few, poses[6], few, rig.rest, few]
    r = Renderer(gl.ctx, photo, fit.wireframe)
    try:
        kept = Damage(r, (512, 512), even=True)
        for k, p in enumerate(poses):
            assert kept.rect(p) == Damage(r, (512, 512), even=True).rect(p), f"pose {k}"
    finally:
        r.release()


def test_queued_yuv_encoding_decodes_like_rgba(tmp_path, face, gl):
    """The encoder fed I420 frames through its queue writes the video an RGBA feed gives (to x264's
    rounding of the colour conversion), every frame in order."""
    from facemap.video.export import write_mp4
    from render.frames import rgba_to_yuv420p
    from render.offscreen import OffscreenRenderer

    photo, fit, rig = face
    poses = _poses(rig, n=10)
    with OffscreenRenderer(photo, fit.wireframe, size=(256, 256), context=gl) as r:
        rgba = [r.render(p).copy() for p in poses]
    yuv = [rgba_to_yuv420p(f) for f in rgba]
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    write_mp4(a, iter(rgba), fps=10, size=(256, 256), n_frames=len(rgba), crf=0)
    stats: dict = {}
    write_mp4(b, iter(yuv), fps=10, size=(256, 256), n_frames=len(yuv), crf=0, queue=3, stats=stats)
    assert stats["encoder_cpu_s"] > 0 and stats["wait_s"] >= 0

    def decode(p):
        from facemap.video.export import ffmpeg_exe

        raw = subprocess.run([ffmpeg_exe(), "-v", "error", "-i", str(p), "-f", "rawvideo", "-pix_fmt", "rgb24", "-"],
                             capture_output=True, check=True).stdout
        return np.frombuffer(raw, np.uint8).reshape(-1, 256, 256, 3).astype(np.int16)

    da, db = decode(a), decode(b)
    assert da.shape == db.shape == (len(rgba), 256, 256, 3)
    # lossless x264 of the same picture; only the RGB -> YUV rounding differs (OpenCV's vs swscale's)
    assert np.abs(da - db).mean() < 1.5
    # frame order kept: each decoded frame is nearest its own source
    src = np.stack(rgba)[..., :3].astype(np.int16)
    for k in range(len(src)):
        errs = [np.abs(db[k] - s).mean() for s in src]
        assert int(np.argmin(errs)) == k or errs[k] <= min(errs) + 1e-9


def test_close_up_with_idle_sway_equals_full_renders(gl):
    """A close-up (the face fills the frame) under idle sway, which moves nearly every node in every
    frame, then rest and small motions: its big rectangles and the small ones after them (each
    buffer restored only where the new rectangle does not reach) still give full renders exactly,
    letterboxed at 1280x720 and at 512x512."""
    from facemap._paths import corpus_dir
    from tests._corpus import corpus_still, require_models

    from facemap.face import load_photo_and_fit
    from facemap.rig.cache import cached_rig
    from facemap.speech.idle import idle_motion
    from render.frames import DamagedFrames, rgba_to_yuv420p
    from render.offscreen import OffscreenRenderer

    require_models()
    corpus_still("audrey.jpg")  # skips as missing test data without it
    photo, fit = load_photo_and_fit(corpus_dir() / "audrey.jpg", quiet=True)
    rig = cached_rig(fit.wireframe)
    t = np.arange(12) * 1000.0 / 30 * 7  # 12 frames, 0.23 s apart: the sway's rectangles differ
    sway = idle_motion(t, seed=4)
    jaw = 0.5 * (1 + np.sin(t / 150.0))
    poses = rig.pose_many(np.stack([controls(jaw_open=float(j), **{k: float(v[i]) for k, v in sway.items()})
                                    for i, j in enumerate(jaw)]).astype(np.float32))
    moved = [np.mean(np.any(p != rig.rest, axis=1)) for p in poses]
    assert min(moved) > 0.5  # the head moves: most nodes differ from rest in every frame
    # then rest, a blink alone and sway again: buffers holding a big rectangle get a small one or none
    poses = np.concatenate([poses[:6], rig.pose_many(np.stack([controls(), controls(blink_l=1.0),
                                                               controls(jaw_open=0.3)]).astype(np.float32)),
                            poses[6:]])
    for size in ((512, 512), (1280, 720)):
        with OffscreenRenderer(photo, fit.wireframe, size=size, context=gl) as a, \
                OffscreenRenderer(photo, fit.wireframe, size=size, context=gl) as b:
            frames = DamagedFrames(a, pixel_format="yuv420p", buffers=2)
            rects = set()
            for k, nodes in enumerate(poses):
                ref = rgba_to_yuv420p(b.render(nodes).copy())
                got = frames.render(nodes)
                assert np.array_equal(got, ref), f"{size} frame {k}: {np.count_nonzero(got != ref)} values differ"
                rects.add(frames.damage.rect(nodes))
            assert None in rects and len(rects) >= 3  # the rectangles did change from frame to frame


@pytest.mark.parametrize("a,b", [((0, 0, 10, 10), None), ((0, 0, 10, 10), (2, 2, 4, 4)), ((0, 0, 10, 10), (8, 8, 6, 6)),
                                 ((4, 4, 6, 6), (0, 0, 20, 20)), ((0, 0, 4, 4), (6, 6, 2, 2)),
                                 ((2, 0, 8, 6), (0, 2, 6, 8))])
def test_outside_covers_exactly_a_less_b(a, b):
    from render.frames import _outside

    def mask(r, parts=None):
        m = np.zeros((24, 24), int)
        for x, y, w, h in parts if parts is not None else [r]:
            m[y:y + h, x:x + w] += 1
        return m

    parts = _outside(a, b)
    got = mask(None, parts)
    want = mask(a) * (1 - (mask(b) if b is not None else 0))
    assert np.array_equal(got, want)  # every pixel of a outside b exactly once, nothing else
