"""The kiosk's render loops: headless (:func:`run_headless`) and in a window (:func:`run_window`)."""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

from ..clocks import TimeSource
from .session import KioskSession
from .utterance import FrameState


# ---------------------------------------------------------------- headless


def run_headless(session: KioskSession, *, fps: float = 30.0, stop: threading.Event,
                 render: Callable[[FrameState], object] | None = None, sleep: Callable[[float], None] = time.sleep,
                 time_source: TimeSource = time.monotonic) -> int:
    """The window-less render loop: tick at ``fps`` until ``stop`` is set.

    Parameters
    ----------
    session : KioskSession
    fps : float
        Frames per second.
    stop : threading.Event
    render : callable taking FrameState, optional
        Draws the frame (offscreen) -- or anything else a frame should cause.
    sleep, time_source : injected for tests.

    Returns
    -------
    int
        Frames drawn.
    """
    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise ValueError(f"fps must be 1-240, got {fps}")
    period = 1.0 / fps
    n = 0
    next_t = time_source()
    while not stop.is_set():
        fs = session.tick()
        if render is not None:
            render(fs)
        n += 1
        next_t += period
        delay = next_t - time_source()
        if delay > 0:
            sleep(delay)
        elif delay < -5 * period:  # fell far behind (machine busy): don't try to catch up in a burst
            next_t = time_source()
    return n


# ------------------------------------------------------------------ window


def run_window(session: KioskSession, *, stop: threading.Event, size: tuple[int, int] | None = None,
               fps: float = 60.0, visible: bool = True, keys: dict | None = None,
               frame_times: list | None = None, on_frame: Callable[[object, Callable, int], None] | None = None) -> int:
    """The kiosk in a glfw window (``render.window.FaceWindow``) until closed or ``stop`` is set.

    Parameters
    ----------
    session : KioskSession
    stop : threading.Event
        Set by signal handlers, the stdin reader; the loop sets it when the window closes.
    size : (W, H), optional
        Window size.
    fps : float
        Most frames per second.
    keys : dict of glfw key -> callable, optional
        Extra keys (``F`` refit); ``Space`` pauses, ``W`` overlay, ``Q``/``Esc`` quit.
    frame_times : list, optional
        Gets the seconds each frame took (events, tick, draw, swap), for benchmarks.
    on_frame : callable (window, press, n), optional
        After each shown frame: the ``FaceWindow``, ``press(key)`` (sends a glfw
        key through the key handling) and the frames shown so far.

    Returns
    -------
    int
        Frames shown.
    """
    import glfw

    from render.renderer import Renderer
    from render.window import FaceWindow

    from ..player import install_keys

    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise ValueError(f"fps must be 1-240, got {fps}")
    face = session.face
    shown_face = [len(session.faces) - 1]
    holder: dict = {}

    def frame_source(t: float) -> np.ndarray:
        fs = session.tick()
        if fs.face != shown_face[0]:
            # A refit arrived during this frame: FaceWindow has already picked its
            # renderer, so pose the face it draws; the swap happens before the next frame.
            return session.faces[shown_face[0]].rig.pose(fs.controls)
        return fs.nodes

    def swap_face() -> None:
        k = len(session.faces) - 1
        if k == shown_face[0]:
            return
        win = holder["win"]
        f = session.faces[k]
        win._gl.make_current()
        from facemap.mapping.iris import irises_for

        new = Renderer(win._gl.ctx, f.photo, f.fit.wireframe, irises=irises_for(f.photo, f.fit.wireframe))
        old, win.renderer = win.renderer, new
        old.release()
        win.rig = f.rig
        shown_face[0] = k

    def toggle_pause() -> None:
        session.resume() if session.paused else session.pause()

    from facemap.mapping.iris import irises_for

    win = FaceWindow(face.photo, face.fit.wireframe, size=size, title="facemap kiosk", rig=face.rig,
                     clock=session.now, frame_source=frame_source, visible=visible, vsync=True,
                     irises=irises_for(face.photo, face.fit.wireframe))
    holder["win"] = win
    try:
        handlers = {glfw.KEY_SPACE: toggle_pause}
        handlers.update(keys or {})
        on_key = install_keys(win, handlers)

        def press(key: int) -> None:
            on_key(win.window, key, 0, glfw.PRESS, 0)
        period = 1.0 / fps
        next_t = time.perf_counter()
        n = 0
        while not stop.is_set():
            swap_face()
            t0 = time.perf_counter()
            if not win.step():
                break
            if frame_times is not None:
                frame_times.append(time.perf_counter() - t0)
            n += 1
            if on_frame is not None:
                on_frame(win, press, n)
            now = time.perf_counter()
            if next_t > now:
                time.sleep(next_t - now)
                next_t += period
            else:
                next_t = max(next_t + period, now - period)
        return n
    finally:
        stop.set()
        win.close()
