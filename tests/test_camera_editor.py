"""Live face from a camera (a video file stands in for it) and the fit editor.

Editor geometry is tested as pure functions; one window test drags a node
through the editor's own glfw callbacks, called with synthetic arguments.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from facemap.live.camera import Camera, CameraConfig, CameraError, LiveFace, parse_source
from facemap.live.editor import (
    EditorState,
    editable_nodes,
    folded_triangles,
    letterbox,
    move_node,
    pick_node,
)
from facemap.store.fitfile import Fit, load_fit


@pytest.fixture(scope="module")
def fit_obj(astronaut):
    photo, wf = astronaut
    return Fit(wireframe=wf, width=photo.shape[1], height=photo.shape[0], features=np.zeros((5, 2), np.float32))


@pytest.fixture(scope="module")
def video(astronaut, tmp_path_factory):
    """A 6-frame MP4 of the astronaut (public domain), shifting 4 px right a frame."""
    import cv2

    from facemap.video.export import write_mp4

    photo, _ = astronaut
    rgb = cv2.cvtColor(photo, cv2.COLOR_BGR2RGB)
    frames = [np.ascontiguousarray(np.roll(rgb, 4 * k, axis=1)) for k in range(6)]
    path = tmp_path_factory.mktemp("camera") / "face.mp4"
    write_mp4(path, iter(frames), fps=10, size=(512, 512), n_frames=6)
    return path


# ------------------------------------------------------------------ camera


def test_parse_source(tmp_path):
    assert parse_source("0") == 0 and parse_source(2) == 2
    f = tmp_path / "v.mp4"
    f.write_bytes(b"x")
    assert parse_source(str(f)) == str(f)
    with pytest.raises(CameraError, match="no such video file"):
        parse_source(str(tmp_path / "none.mp4"))
    with pytest.raises(CameraError, match=">= 0"):
        parse_source(-1)
    with pytest.raises(ValueError, match="max_tries"):
        CameraConfig(max_tries=0)


def test_video_file_stands_in_for_a_camera(video):
    with Camera(str(video)) as cam:
        a = cam.grab()
        assert a.shape == (512, 512, 3) and a.dtype == np.uint8
        for _ in range(5):
            cam.grab()
        again = cam.grab()  # the 7th frame: the video starts over
        assert cam.frames_read == 7
        assert np.abs(again.astype(int) - a.astype(int)).mean() < 3


def test_camera_that_cannot_open():
    class Closed:
        def __init__(self, src):
            pass

        def isOpened(self):  # noqa: N802 - OpenCV's name
            return False

    with pytest.raises(CameraError, match="cannot open camera 7"):
        Camera(7, capture_factory=Closed)


def test_live_face_fits_and_refits(video):
    live = LiveFace(Camera(str(video)))
    try:
        photo, fit = live.capture()
        assert fit.wireframe.n_nodes > 0 and (fit.width, fit.height) == (512, 512)
        got = []
        done = threading.Event()
        assert live.refit_async(lambda p, f: (got.append((p, f)), done.set()))
        assert not live.refit_async(lambda p, f: None)  # one refit at a time
        assert done.wait(20)
        p2, f2 = got[0]
        # The next frame is shifted 4 px right, and so is the new fit.
        dx = np.median(f2.wireframe.ibug_points()[:, 0] - fit.wireframe.ibug_points()[:, 0])
        assert dx == pytest.approx(4, abs=1.5)
    finally:
        live.close()


def test_live_face_without_a_face_gives_a_clear_error(tmp_path):
    from facemap.video.export import write_mp4

    path = tmp_path / "blank.mp4"
    write_mp4(path, iter([np.full((128, 128, 3), 90, np.uint8)] * 3), fps=10, size=(128, 128), n_frames=3)
    live = LiveFace(Camera(str(path), config=CameraConfig(max_tries=2)))
    with pytest.raises(CameraError, match="no face found in 2 frames"):
        live.capture()
    live.close()


@pytest.mark.window
def test_kiosk_window_refits_from_the_camera_on_f(xvfb_display, video):
    import glfw

    from facemap.live.clocks import WallOutput
    from facemap.face import Face
    from facemap.live.kiosk import KioskConfig, KioskSession, run_window
    from facemap.rig import Rig

    live = LiveFace(Camera(str(video)))
    photo, fit = live.capture()
    s = KioskSession(Face(photo, fit, Rig(fit.wireframe)), WallOutput(), config=KioskConfig(idle=False))
    stop = threading.Event()
    seen = {}

    def refit():
        live.refit_async(lambda p, f: s.set_face(Face(p, f, Rig(f.wireframe))))

    def on_frame(win, press, n):
        if n == 2:
            press(glfw.KEY_F)
            seen["t0"] = time.monotonic()
        if len(s.faces) == 2 and "swapped" not in seen:
            seen["swapped"] = n
        if "swapped" in seen and n >= seen["swapped"] + 3:
            seen["rest"] = win.renderer.mesh.rest.copy()
            press(glfw.KEY_Q)
        if time.monotonic() - seen.get("t0", time.monotonic()) > 20:
            stop.set()

    try:
        run_window(s, stop=stop, size=(256, 256), fps=30, keys={glfw.KEY_F: refit}, on_frame=on_frame)
    finally:
        s.close()
        live.close()
    assert "swapped" in seen, "the refit never arrived"
    np.testing.assert_allclose(seen["rest"], s.faces[1].fit.wireframe.nodes)  # the window draws the new face


# ------------------------------------------------------------------ editor


def test_letterbox_maps_window_and_image_pixels():
    lb = letterbox((200, 100), (400, 400))  # wide photo in a square window: bars top and bottom
    assert lb.rect == (0, 100, 400, 200) and lb.scale == (2.0, 2.0)
    p = np.array([[0, 0], [200, 100], [37.5, 12.25]])
    np.testing.assert_allclose(lb.to_image(lb.to_view(p)), p)
    np.testing.assert_allclose(lb.to_view([100, 50]), [200, 200])
    assert lb.contains((10, 150)) and not lb.contains((10, 50))
    tall = letterbox((100, 300), (640, 480))  # bars left and right
    assert tall.rect == (240, 0, 160, 480)
    np.testing.assert_allclose(tall.to_view([[0, 0], [100, 300]]), [[240, 0], [400, 480]])
    with pytest.raises(ValueError, match="view_size"):
        letterbox((10, 10), (0, 10))


def test_letterbox_matches_the_renderer():
    from render.mesh import view

    for img, win in [((512, 512), (1280, 720)), ((640, 480), (333, 777)), ((1000, 563), (800, 600))]:
        lb = letterbox(img, win)
        x, y_gl, w, h = view(img, win, on_screen=True).viewport
        assert (lb.rect[0], win[1] - lb.rect[1] - lb.rect[3], lb.rect[2], lb.rect[3]) == (x, y_gl, w, h)


def test_pick_node_nearest_within_radius():
    nodes = np.array([[10, 10], [20, 10], [100, 100]], np.float32)
    assert pick_node(nodes, (12, 11), radius=5) == 0
    assert pick_node(nodes, (16, 10), radius=5) == 1
    assert pick_node(nodes, (15, 10), radius=5) == 0  # a tie goes to the lower index
    assert pick_node(nodes, (50, 50), radius=5) is None
    assert pick_node(nodes, (12, 11), radius=10, candidates=np.array([1, 2])) == 1
    assert pick_node(nodes, (12, 11), radius=5, candidates=np.array([], int)) is None
    with pytest.raises(ValueError, match="radius"):
        pick_node(nodes, (0, 0), radius=0)


def test_move_node_makes_a_new_wireframe(fit_obj):
    wf = fit_obj.wireframe
    before = wf.nodes.copy()
    moved = move_node(wf, 5, (123.5, 67.25))
    assert moved is not wf
    np.testing.assert_array_equal(wf.nodes, before)  # the original is unchanged
    np.testing.assert_allclose(moved.nodes[5], [123.5, 67.25])
    np.testing.assert_array_equal(np.delete(moved.nodes, 5, 0), np.delete(before, 5, 0))
    assert moved.triangles is wf.triangles or np.array_equal(moved.triangles, wf.triangles)
    clamped = move_node(wf, 5, (-40, 9999), bounds=(512, 512))
    np.testing.assert_allclose(clamped.nodes[5], [0, 512])
    with pytest.raises(ValueError, match="node index"):
        move_node(wf, wf.n_nodes, (0, 0))
    with pytest.raises(ValueError, match="position"):
        move_node(wf, 0, (np.nan, 1))


def test_border_ring_is_not_editable_and_folds_are_found(fit_obj):
    wf = fit_obj.wireframe
    ed = editable_nodes(wf)
    assert not np.isin(wf.group("border"), ed).any() and len(ed) == wf.n_nodes - len(wf.group("border"))
    assert len(folded_triangles(wf)) == 0
    # Drag a mouth corner far across the face: triangles turn over.
    corner = int(wf.ibug68[48])
    far = wf.nodes[int(wf.ibug68[54])] + np.array([30, 0])
    assert len(folded_triangles(move_node(wf, corner, far))) > 0


def test_editor_state_drag_undo_save(fit_obj, tmp_path):
    msgs = []
    out = tmp_path / "sub" / "fixed.json"
    out.parent.mkdir()  # writers do not make missing directories (the CLI's --mkdir does)
    st = EditorState(fit_obj, (1024, 768), out_path=out, on_message=msgs.append)  # scale 1.5, bars left/right
    i = int(fit_obj.wireframe.ibug68[30])  # nose tip
    p_img = fit_obj.wireframe.nodes[i].astype(np.float64)
    p_win = st.box.to_view(p_img)
    assert st.on_press(*(p_win + [3, -2])) == i
    st.on_drag(*(p_win + [15, 30]))
    st.on_release(*(p_win + [15, 30]))
    np.testing.assert_allclose(st.wireframe.nodes[i], p_img + np.array([15, 30]) / 1.5, atol=1e-4)
    assert st.dirty and st.selected is None
    assert st.on_press(5, 5) is None  # a letterbox bar: nothing to pick
    st.on_drag(500, 500)
    assert st.wireframe.nodes[i] == pytest.approx(p_img + np.array([10, 20]), abs=1e-4)  # no drag without a node
    assert st.on_key("S") == "save"
    saved = load_fit(out)
    np.testing.assert_allclose(saved.wireframe.nodes[i], p_img + [10, 20], atol=1e-3)
    assert "edited by hand" in saved.notes and not st.dirty and msgs[-1].startswith("saved")
    assert [p.name for p in out.parent.iterdir()] == ["fixed.json"]  # atomic: no temp file left
    assert st.on_key("u") == "undo"
    np.testing.assert_allclose(st.wireframe.nodes[i], p_img)
    assert st.on_key("U") is None  # nothing more to undo
    with pytest.raises(ValueError, match="no output file"):
        EditorState(fit_obj, (100, 100)).save()


@pytest.mark.window
def test_editor_window_drag_a_node_with_the_mouse(xvfb_display, astronaut, fit_obj, tmp_path):
    import glfw

    from facemap.live.editor import EditorWindow

    photo, _ = astronaut
    out = tmp_path / "fixed.json"
    with EditorWindow(photo, fit_obj, out, size=(640, 480)) as ed:
        assert ed.step()
        box = ed.state.box
        assert box.rect == (80, 0, 480, 480)
        i = int(fit_obj.wireframe.ibug68[8])  # chin
        start = box.to_view(fit_obj.wireframe.nodes[i])
        end = start + np.array([0.0, 18.0])  # 18 window px = 19.2 image px down
        w = ed.win.window
        ed.on_cursor(w, *start)
        ed.on_mouse_button(w, glfw.MOUSE_BUTTON_LEFT, glfw.PRESS, 0)
        assert ed.state.selected == i
        ed.on_cursor(w, *(start + [0, 9]))
        assert ed.step()
        ed.on_cursor(w, *end)
        ed.on_mouse_button(w, glfw.MOUSE_BUTTON_LEFT, glfw.RELEASE, 0)
        assert ed.step()
        want = fit_obj.wireframe.nodes[i] + np.array([0, 18 / 0.9375])
        np.testing.assert_allclose(ed.state.wireframe.nodes[i], want, atol=1e-3)
        # The window now draws the edited wireframe as the rest pose (the photo does not move).
        np.testing.assert_allclose(ed.win.renderer.mesh.rest[i], want, atol=1e-3)
        snap = ed.win.snapshot()
        assert snap.shape == (480, 640, 4)
        ed.on_key(w, glfw.KEY_S, 0, glfw.PRESS, 0)
        ed.on_key(w, glfw.KEY_Q, 0, glfw.PRESS, 0)
        assert not ed.step()
    np.testing.assert_allclose(load_fit(out).wireframe.nodes[i], want, atol=1e-3)


def test_edit_cli_errors(tmp_path, capsys):
    from facemap.cli.main import main

    assert main(["edit", str(tmp_path / "missing.jpg"), "-o", str(tmp_path / "x.json")]) == 1
    assert "missing.jpg: no such file" in capsys.readouterr().err
