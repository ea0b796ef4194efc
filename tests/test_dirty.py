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
