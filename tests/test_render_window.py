"""The glfw window under Xvfb: frames drawn by the same renderer, keys, resizing, injected clock, clean close."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES
from facemap.rig import POSES, Rig
from render import OffscreenRenderer
from render.mesh import letterbox

pytestmark = [pytest.mark.gl, pytest.mark.window]


class FakeClock:
    """A clock the test moves by hand."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def mad(a, b) -> float:
    return float(np.abs(a[..., :3].astype(float) - b[..., :3].astype(float)).mean())


@pytest.fixture
def window(xvfb_display, astronaut_face, gl_context):
    from render.window import FaceWindow

    photo, wf = astronaut_face
    clock = FakeClock()
    win = FaceWindow(photo, wf, size=(256, 256), clock=clock, vsync=False, transition=0.5)
    win.test_clock = clock
    yield win
    win.close()
    gl_context.make_current()  # hand the session context back to the other GL tests


def offscreen(gl_context, photo, wf, nodes=None, size=(256, 256)):
    with OffscreenRenderer(photo, wf, size=size, context=gl_context) as r:
        return r.render(nodes).copy()


def test_window_draws_the_face(window, astronaut_face, gl_context):
    photo, wf = astronaut_face
    assert window.run(max_frames=5) == 5 and window.frames == 5
    shot = window.snapshot()
    assert shot.shape == (256, 256, 4)
    assert window._gl.ctx.error == "GL_NO_ERROR"
    # the window shows what the offscreen renderer draws (shader- vs GL-side sRGB encoding aside)
    assert mad(shot, offscreen(gl_context, photo, wf)) < 1.0


def test_keys_pick_poses_and_the_clock_drives_the_easing(window, astronaut_face, gl_context):
    import glfw

    photo, wf = astronaut_face
    rig = Rig(wf)
    window.handle_key(glfw.KEY_2)
    assert window.pose_name == "jaw-open"
    half = window.nodes_at(window.test_clock.t + 0.25)
    window.test_clock.t += 1.0  # past the 0.5 s transition
    window.run(max_frames=2)
    np.testing.assert_allclose(window.nodes_at(window.test_clock.t), rig.pose(POSES["jaw-open"]), atol=1e-4)
    assert 0 < np.abs(half - rig.rest).max() < np.abs(rig.pose(POSES["jaw-open"]) - rig.rest).max()
    shot = window.snapshot()
    assert mad(shot, offscreen(gl_context, photo, wf, rig.pose(POSES["jaw-open"]))) < 1.0
    window.handle_key(glfw.KEY_W)
    assert window.overlay
    with_lines = window.snapshot()
    assert mad(with_lines, shot) > 2.0
    window.handle_key(glfw.KEY_W)
    assert not window.overlay


def test_frame_source_hook_overrides_the_pose(window, astronaut_face):
    rig = Rig(astronaut_face[1])
    seen = []

    def source(t):
        seen.append(t)
        return rig.pose(POSES["blink"]) if t >= 1.0 else None

    window.frame_source = source
    window.test_clock.t = 2.0
    window.run(max_frames=3)
    assert seen and all(t == 2.0 for t in seen)
    np.testing.assert_allclose(window.nodes_at(2.0), rig.pose(POSES["blink"]))
    np.testing.assert_allclose(window.nodes_at(0.5), rig.rest)  # None -> the key-selected pose


def test_run_for_uses_the_injected_clock(window):
    clock = window.test_clock

    def source(t):
        clock.t += 0.1  # each frame advances the fake time
        return None

    window.frame_source = source
    shown = window.run(run_for=1.0)
    assert 9 <= shown <= 11


def test_resize_keeps_the_aspect(window):
    import glfw

    glfw.set_window_size(window.window, 400, 200)
    for _ in range(50):  # the X server applies the size asynchronously
        window.step()
        if window.framebuffer_size == (400, 200):
            break
    assert window.framebuffer_size == (400, 200)
    shot = window.snapshot()
    x, y, w, h = letterbox((256, 256), (400, 200))
    assert (x, w) == (100, 200)
    assert np.all(shot[:, :x - 1, :3] == 0) and np.all(shot[:, x + w + 1:, :3] == 0)
    assert shot[:, x + 2:x + w - 2, :3].mean() > 40


def test_escape_closes_cleanly(window):
    import glfw

    window.run(max_frames=2)
    window.handle_key(glfw.KEY_ESCAPE)
    assert window.should_close
    assert window.run(max_frames=10) == 0
    window.close()
    window.close()  # twice is fine
    assert window.should_close


def test_view_command_under_xvfb(xvfb_display, tmp_path, astronaut_face, gl_context):
    import cv2

    from facemap.cli.main import main
    from facemap.store.fitfile import Fit, save_fit

    photo, wf = astronaut_face
    p = tmp_path / "face.png"
    cv2.imwrite(str(p), photo)
    save_fit(Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2))), tmp_path / "fit.json")
    assert main(["view", str(p), "--fit", str(tmp_path / "fit.json"), "--frames", "3", "--msaa", "0"]) == 0
    gl_context.make_current()


def _full_draw(window, nodes):
    """A whole-frame draw of ``nodes`` into a fresh colour buffer of the canvas's format, read back."""
    ctx = window._gl.ctx
    w, h = window.framebuffer_size
    tex = ctx.texture((w, h), 4)
    fbo = ctx.framebuffer([tex])
    try:
        window.renderer.draw(fbo, nodes, size=(w, h), on_screen=True, srgb_target=False, clear=True)
        out = np.frombuffer(fbo.read(components=4, alignment=1), np.uint8).reshape(h, w, 4)
        return out[::-1].copy()
    finally:
        fbo.release()
        tex.release()


def test_redrawing_only_what_changed_shows_the_full_frame(window, astronaut_face):
    """Each frame redraws only the dirty rectangles (this pose's and the last one's) into the canvas,
    and the back buffer gets the whole canvas: pixel for pixel a full draw, even when the back
    buffer held garbage (its contents are undefined after a swap)."""
    photo, wf = astronaut_face
    rig = Rig(wf)
    rng = np.random.default_rng(11)
    poses = [POSES["rest"], POSES["jaw-open"], POSES["blink"], POSES["rest"], POSES["smile"]]
    head = [k for k, name in enumerate(CONTROL_NAMES) if name.startswith("head_")]
    for p in list(poses):
        c = np.where(rng.random(len(p)) < 0.3, rng.random(len(p)), 0).astype(np.float32) * 0.6
        c[head] = 0.0  # the head moves the whole face and its band: most of this small window
        poses.append(c)
    ctx = window._gl.ctx
    shown = {"nodes": None}
    window.frame_source = lambda t: shown["nodes"]
    for k, c in enumerate(poses):
        shown["nodes"] = rig.pose(c)
        ctx.screen.use()
        ctx.screen.clear(1.0, 0.0, 1.0, 1.0)  # garbage where the canvas copy must write
        got = window.snapshot()
        ref = _full_draw(window, shown["nodes"])
        assert np.array_equal(got[..., :3], ref[..., :3]), f"pose {k}: {np.count_nonzero(got != ref)} differ"
    w, h = window.framebuffer_size
    assert 0 < window.pixels_drawn < 0.8 * (len(poses) - 1) * w * h  # most frames redrew a part only
