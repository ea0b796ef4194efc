"""A glfw window showing the face, drawn by the same :class:`render.Renderer`.

Keys: ``W`` toggles the wireframe overlay, ``1``-``4`` pick the poses
(rest, jaw-open, smile, blink; the face eases into the new pose), ``Esc`` or
``Q`` quits.  Resizing keeps the photo's aspect (letterboxed).

The loop is driven by an injected clock (a callable returning seconds) and an
optional per-frame hook returning the node positions, so a player can drive
the face from its audio position::

    win = FaceWindow(photo, wf, clock=player.position,
                     frame_source=lambda t: rig.pose(track.at(t)))
    win.run()
"""

from __future__ import annotations

import time
from typing import Callable, Mapping

import numpy as np

from .context import create_window
from .errors import RenderError
from .renderer import Renderer
from .scene import Look, Mesh, provider

__all__ = ["FaceWindow", "POSE_KEYS"]

_GL_BACK, _GL_PACK_ALIGNMENT, _GL_RGBA, _GL_UNSIGNED_BYTE = 0x0405, 0x0D05, 0x1908, 0x1401

#: Number keys -> pose names, in key order.
POSE_KEYS = ("rest", "jaw-open", "smile", "blink")


class FaceWindow:
    """A window with the photo's face in it.

    Parameters
    ----------
    photo : ndarray of shape (H, W, 3), uint8
        **BGR** (OpenCV order).
    wireframe : render.scene.Mesh
        Fitted to ``photo``; its nodes are the rest pose.
    size : (width, height), optional
        Initial window size; default the photo's, shrunk to fit 1280 x 720.
    title : str
    msaa : int
        Multisample count of the window (0: off).
    rig : object with ``pose(controls) -> (N, 2) nodes``, optional
        Poses for the number keys; default the registered provider's
        (:func:`render.scene.provider`: ``facemap.rig.Rig(wireframe)``).
    poses : mapping of str to control vectors, optional
        Default the provider's (:data:`facemap.rig.POSES`); keys ``1``-``4`` pick :data:`POSE_KEYS`.
    clock : callable () -> float, optional
        Current time in seconds (default ``time.perf_counter``); drives pose
        easing and is passed to ``frame_source``.
    frame_source : callable (t) -> ndarray of shape (N, 2) or None, optional
        Called once per frame with the clock's time; returns node positions
        (photo pixels), or None to show the key-selected pose.
    transition : float
        Seconds to ease from one key-selected pose to the next.
    vsync : bool
        Wait for the display's refresh on each swap.
    visible : bool
        Show the window (tests may hide it).
    dirty : bool
        Redraw only what changed since the last frame (see :meth:`draw`);
        False draws every frame whole (for comparison: the picture is the same).
    irises : ndarray of shape (2, 3), optional
        Per eye the iris centre (x, y) and radius, photo pixels (see
        :class:`render.renderer.Renderer`).
    look : render.scene.Look, optional
        See :class:`render.renderer.Renderer`.
    """

    def __init__(self, photo: np.ndarray, wireframe: Mesh, *, size: tuple[int, int] | None = None,
                 title: str = "facemap", msaa: int = 0, rig=None,
                 poses: Mapping[str, np.ndarray] | None = None, clock: Callable[[], float] | None = None,
                 frame_source: Callable[[float], np.ndarray | None] | None = None, transition: float = 0.25,
                 vsync: bool = True, visible: bool = True, dirty: bool = True,
                 irises: np.ndarray | None = None, look: Look | None = None) -> None:
        if transition < 0:
            raise ValueError(f"transition must be >= 0 seconds, got {transition}")
        photo = np.asarray(photo)
        if photo.ndim != 3:
            raise RenderError(f"photo must be an (H, W, 3) uint8 BGR array, got shape {photo.shape}")
        if size is None:
            h, w = photo.shape[:2]
            s = min(1.0, 1280 / w, 720 / h)
            size = (max(1, round(w * s)), max(1, round(h * s)))
        self.clock = clock or time.perf_counter
        self.frame_source = frame_source
        self.transition = float(transition)
        self.overlay = False
        self.frames = 0
        self.pixels_drawn = 0  # drawn again after the first frame (the dirty rectangles' area)
        self._msaa = int(msaa)
        self._dirty = bool(dirty)
        self._canvas: dict | None = None
        self._closed = False
        self._gl = create_window(int(size[0]), int(size[1]), title=title, samples=msaa, visible=visible,
                                 vsync=vsync)
        self.window = self._gl.window
        try:
            self.renderer = Renderer(self._gl.ctx, photo, wireframe, irises=irises, look=look)
            self.rig = rig or provider().rig(wireframe)
            self.poses = dict(poses or provider().poses())
            missing = [k for k in POSE_KEYS if k not in self.poses]
            if missing:
                raise ValueError(f"poses lack {', '.join(missing)} (needed for keys 1-{len(POSE_KEYS)})")
            self._pose_from = self._pose_to = np.asarray(self.poses["rest"], np.float32)
            self._pose_t0 = -np.inf
            self.pose_name = "rest"
            import glfw

            self._glfw = glfw
            glfw.set_key_callback(self.window, self._on_key)
        except BaseException:
            self.close()
            raise

    # ---------------------------------------------------------------- input

    def _on_key(self, window, key, scancode, action, mods) -> None:
        if action == self._glfw.PRESS:
            self.handle_key(key)

    def handle_key(self, key: int) -> None:
        """React to a glfw key code as if it had been pressed."""
        glfw = self._glfw
        if key in (glfw.KEY_ESCAPE, glfw.KEY_Q):
            glfw.set_window_should_close(self.window, True)
        elif key == glfw.KEY_W:
            self.overlay = not self.overlay
        elif glfw.KEY_1 <= key < glfw.KEY_1 + len(POSE_KEYS):
            self.set_pose(POSE_KEYS[key - glfw.KEY_1])

    def set_pose(self, name: str) -> None:
        """Ease from the pose shown now to pose ``name`` over ``transition`` seconds."""
        if name not in self.poses:
            raise KeyError(f"no pose {name!r}; known: {', '.join(self.poses)}")
        now = self.clock()
        self._pose_from = self._controls_at(now)
        self._pose_to = np.asarray(self.poses[name], np.float32)
        self._pose_t0 = now
        self.pose_name = name

    def _controls_at(self, t: float) -> np.ndarray:
        if self.transition <= 0:
            return self._pose_to
        a = float(np.clip((t - self._pose_t0) / self.transition, 0.0, 1.0))
        a = a * a * (3 - 2 * a)  # ease in and out
        return (1 - a) * self._pose_from + a * self._pose_to

    # ---------------------------------------------------------------- frame

    @property
    def should_close(self) -> bool:
        return self._closed or bool(self._glfw.window_should_close(self.window))

    @property
    def framebuffer_size(self) -> tuple[int, int]:
        """Current size of the window's framebuffer in pixels."""
        w, h = self._glfw.get_framebuffer_size(self.window)
        return int(w), int(h)

    def nodes_at(self, t: float) -> np.ndarray:
        """Node positions (N, 2) shown at time ``t``: the frame source's, else the eased pose."""
        nodes = self.frame_source(t) if self.frame_source is not None else None
        if nodes is None:
            nodes = self.rig.pose(self._controls_at(t))
        return nodes

    def draw(self) -> None:
        """Draw the current frame into the back buffer (no swap).

        The frame is kept in a canvas (an offscreen colour buffer the size of
        the window) and only what changed since the last frame is drawn again
        (:mod:`render.dirty`: the rectangles of this pose and the last one),
        then the canvas is copied to the back buffer, whose contents a swap
        leaves undefined.  The picture is that of a full draw, pixel for pixel.
        With the overlay or multisampling every frame is drawn whole.
        """
        self._gl.make_current()
        w, h = self.framebuffer_size
        if w == 0 or h == 0:  # minimised
            return
        ctx = self._gl.ctx
        nodes = self.nodes_at(self.clock())
        if self.overlay or self._msaa or not self._dirty:
            self._release_canvas()
            self.renderer.draw(ctx.screen, nodes, size=(w, h), on_screen=True,
                               srgb_target=False, overlay=self.overlay, clear=True)
            return
        from .dirty import Damage, union

        c = self._canvas
        if c is None or c["size"] != (w, h):
            self._release_canvas()
            tex = ctx.texture((w, h), 4)
            fbo = ctx.framebuffer([tex])
            c = self._canvas = {"size": (w, h), "tex": tex, "fbo": fbo, "rect": None,
                                "damage": Damage(self.renderer, (w, h), on_screen=True)}
            self.renderer.draw(fbo, nodes, size=(w, h), on_screen=True, srgb_target=False, clear=True)
            c["rect"] = c["damage"].rect(nodes)
        else:
            rect = c["damage"].rect(nodes)
            todo = union(rect, c["rect"])  # the last pose's pixels must go back to rest as well
            if todo is not None:
                c["fbo"].scissor = todo
                try:
                    self.renderer.draw(c["fbo"], nodes, size=(w, h), on_screen=True, srgb_target=False,
                                       clear=False)
                finally:
                    c["fbo"].scissor = None
            c["rect"] = rect
            self.pixels_drawn += 0 if todo is None else todo[2] * todo[3]
        ctx.copy_framebuffer(ctx.screen, c["fbo"])

    def _release_canvas(self) -> None:
        c, self._canvas = getattr(self, "_canvas", None), None
        if c is not None:
            c["fbo"].release()
            c["tex"].release()

    def step(self) -> bool:
        """Handle events, draw and show one frame; False once the window should close."""
        self._glfw.poll_events()
        if self.should_close:
            return False
        self.draw()
        self._glfw.swap_buffers(self.window)
        self.frames += 1
        return True

    def run(self, *, max_frames: int | None = None, run_for: float | None = None) -> int:
        """Show frames until the window is closed (or ``max_frames`` / ``run_for`` seconds by the clock).

        Returns
        -------
        int
            Frames shown.  The window stays open; call :meth:`close`.
        """
        if max_frames is not None and max_frames < 0:
            raise ValueError(f"max_frames must be >= 0, got {max_frames}")
        start, shown = self.clock(), 0
        while max_frames is None or shown < max_frames:
            if run_for is not None and self.clock() - start >= run_for:
                break
            if not self.step():
                break
            shown += 1
        return shown

    def snapshot(self) -> np.ndarray:
        """Draw the current frame and read the back buffer: (H, W, 4) uint8 RGBA, top row first."""
        self.draw()
        w, h = self.framebuffer_size
        out = np.empty((h, w, 4), np.uint8)
        self._gl.ctx.screen.use()
        # moderngl's read of the default framebuffer selects a colour attachment, which
        # framebuffer 0 does not have (GL_INVALID_OPERATION); read GL_BACK directly instead.
        gl = self._gl_read_functions()
        gl["glReadBuffer"](_GL_BACK)
        gl["glPixelStorei"](_GL_PACK_ALIGNMENT, 1)
        gl["glReadPixels"](0, 0, w, h, _GL_RGBA, _GL_UNSIGNED_BYTE, out.ctypes.data)
        return out[::-1].copy()

    def _gl_read_functions(self) -> dict:
        if not hasattr(self, "_read_fns"):
            import ctypes

            get = self._glfw.get_proc_address
            u, i, p = ctypes.c_uint, ctypes.c_int, ctypes.c_void_p
            # cast: glfw hands the address back as an int (its stub says c_void_p); cast takes either
            self._read_fns = {
                "glReadBuffer": ctypes.cast(get("glReadBuffer"), ctypes.CFUNCTYPE(None, u)),
                "glPixelStorei": ctypes.cast(get("glPixelStorei"), ctypes.CFUNCTYPE(None, u, i)),
                "glReadPixels": ctypes.cast(get("glReadPixels"), ctypes.CFUNCTYPE(None, i, i, i, i, u, u, p)),
            }
        return self._read_fns

    def close(self) -> None:
        """Free the renderer and destroy the window; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            if getattr(self, "renderer", None) is not None and not self._gl.released:
                self._gl.make_current()
                self._release_canvas()
                self.renderer.release()
        finally:
            self._gl.release()

    def __enter__(self) -> "FaceWindow":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
