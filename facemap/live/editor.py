"""Fit editor: drag wireframe nodes with the mouse to correct a fit, save it.

The geometry is pure functions (testable without a window):

* ``Letterbox``: the photo drawn as large as fits in the window, centred,
  aspect kept; maps window pixels <-> image pixels.
* ``pick_node``: the node nearest a point, within a radius (window pixels,
  because that is what the hand aims in).
* ``move_node``: a new ``Wireframe`` with one node moved (``with_nodes``),
  clamped to the photo.

``EditorState`` holds the edit (current wireframe, undo stack, drag) and has
one handler per input event (``on_press``, ``on_drag``, ``on_release``,
``on_key``); the window code only forwards events to it, so tests drive the
same handlers with synthetic calls.  ``S`` saves ``fit.json`` atomically
(``facemap.store.fitfile.save_fit`` writes a temporary file and renames it).

The border ring (the nodes on the image frame, which keep the mesh covering
the whole photo) is not editable.

Coordinates: image pixels as in ``facemap.types``; window pixels likewise
(x right, y down, origin top-left of the window's drawable area).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..store.fitfile import Fit, save_fit
from ..types import Wireframe, signed_areas

__all__ = [
    "Letterbox",
    "letterbox",
    "pick_node",
    "move_node",
    "folded_triangles",
    "editable_nodes",
    "EditorState",
    "EditorWindow",
    "PICK_RADIUS",
]

#: Default pick radius, window pixels.
PICK_RADIUS = 12.0


@dataclass(frozen=True)
class Letterbox:
    """Where a ``image_size`` photo lands in a ``view_size`` window.

    The rectangle is the renderer's own (``render.mesh.letterbox``: the
    largest of the photo's aspect, centred, rounded to whole pixels), so a
    node is picked exactly where it is drawn.

    Attributes
    ----------
    image_size, view_size : tuple of int
        (width, height) in pixels.
    rect : tuple of int
        (x, y, width, height) of the photo in the window, y from the top.
    scale : tuple of float
        Window pixels per image pixel along x and y (equal up to rounding).
    """

    image_size: tuple[int, int]
    view_size: tuple[int, int]
    rect: tuple[int, int, int, int] = field(init=False)
    scale: tuple[float, float] = field(init=False)

    def __post_init__(self) -> None:
        from render.mesh import letterbox as _rect

        for name in ("image_size", "view_size"):
            v = getattr(self, name)
            if len(v) != 2 or any(isinstance(x, bool) or int(x) != x or x < 1 for x in v):
                raise ValueError(f"{name} must be (width, height) of positive integers, got {v!r}")
            object.__setattr__(self, name, (int(v[0]), int(v[1])))
        r = tuple(int(x) for x in _rect(self.image_size, self.view_size))
        object.__setattr__(self, "rect", r)
        object.__setattr__(self, "scale", (r[2] / self.image_size[0], r[3] / self.image_size[1]))

    @property
    def offset(self) -> tuple[float, float]:
        """Window position (x, y) of the photo's top-left corner."""
        return float(self.rect[0]), float(self.rect[1])

    def to_image(self, points) -> np.ndarray:
        """Window pixels -> image pixels; (2,) or (N, 2) float64."""
        p = np.asarray(points, dtype=np.float64)
        return (p - np.asarray(self.offset)) / np.asarray(self.scale)

    def to_view(self, points) -> np.ndarray:
        """Image pixels -> window pixels; (2,) or (N, 2) float64."""
        p = np.asarray(points, dtype=np.float64)
        return p * np.asarray(self.scale) + np.asarray(self.offset)

    def contains(self, point) -> bool:
        """Whether a window point lies on the photo (not on a letterbox bar)."""
        x, y = np.asarray(point, dtype=np.float64)
        r = self.rect
        return bool(r[0] <= x <= r[0] + r[2] and r[1] <= y <= r[1] + r[3])


def letterbox(image_size: tuple[int, int], view_size: tuple[int, int]) -> Letterbox:
    """``Letterbox(image_size, view_size)``.

    >>> lb = letterbox((200, 100), (400, 400))
    >>> lb.rect, lb.scale
    ((0, 100, 400, 200), (2.0, 2.0))
    >>> lb.to_image((200.0, 200.0)).tolist()
    [100.0, 50.0]
    """
    return Letterbox(tuple(image_size), tuple(view_size))


def editable_nodes(wireframe: Wireframe) -> np.ndarray:
    """Indices of the nodes the editor may move (all but the border ring), shape (K,)."""
    mask = np.ones(wireframe.n_nodes, bool)
    if "border" in wireframe.groups:
        mask[wireframe.groups["border"]] = False
    return np.flatnonzero(mask)


def pick_node(nodes: np.ndarray, point, radius: float = PICK_RADIUS,
              candidates: np.ndarray | None = None) -> int | None:
    """The node nearest ``point`` if it is within ``radius``.

    Parameters
    ----------
    nodes : ndarray of shape (N, 2)
        Node positions, in the same pixels as ``point`` (window pixels for picking).
    point : array_like of shape (2,)
    radius : float
        Largest distance accepted, pixels (> 0).
    candidates : ndarray of shape (K,), optional
        Only these node indices may be picked.

    Returns
    -------
    int or None
        Node index; ties go to the lower index.
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive number of pixels, got {radius}")
    p = np.asarray(nodes, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"nodes must have shape (N, 2), got {p.shape}")
    idx = np.arange(len(p)) if candidates is None else np.asarray(candidates, dtype=np.intp)
    if idx.size == 0:
        return None
    d = np.hypot(*(p[idx] - np.asarray(point, dtype=np.float64)).T)
    k = int(np.argmin(d))
    return int(idx[k]) if d[k] <= radius else None


def move_node(wireframe: Wireframe, index: int, position, *, bounds: tuple[int, int] | None = None) -> Wireframe:
    """A copy of ``wireframe`` with node ``index`` at ``position`` (image pixels).

    Parameters
    ----------
    wireframe : Wireframe
    index : int
    position : array_like of shape (2,)
        New (x, y), image pixels.
    bounds : (width, height), optional
        Clamp the position into ``[0, width] x [0, height]``.

    Returns
    -------
    Wireframe
        ``wireframe`` is unchanged.
    """
    if isinstance(index, bool) or int(index) != index or not 0 <= index < wireframe.n_nodes:
        raise ValueError(f"node index must be 0-{wireframe.n_nodes - 1}, got {index!r}")
    xy = np.asarray(position, dtype=np.float64).reshape(-1)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(f"position must be a finite (x, y), got {position!r}")
    if bounds is not None:
        xy = np.clip(xy, 0.0, np.asarray(bounds, dtype=np.float64))
    nodes = wireframe.nodes.copy()
    nodes[int(index)] = xy
    return wireframe.with_nodes(nodes)


def folded_triangles(wireframe: Wireframe) -> np.ndarray:
    """Indices of triangles turned over (signed area <= 0): a drag went too far."""
    return np.flatnonzero(signed_areas(wireframe.nodes, wireframe.triangles) <= 0)


class EditorState:
    """An edit in progress: the wireframe, a drag, undo, save.

    Parameters
    ----------
    fit : Fit
        The fit being corrected; its wireframe is the starting point.
    view_size : (width, height)
        Window drawable size, pixels (``resize`` when it changes).
    out_path : path, optional
        Where ``S`` saves.
    radius : float
        Pick radius, window pixels.
    on_message : callable taking str, optional
        Status lines (saved, nothing picked ...); the window shows them in its title.
    """

    def __init__(self, fit: Fit, view_size: tuple[int, int], *, out_path: str | os.PathLike | None = None,
                 radius: float = PICK_RADIUS, on_message: Callable[[str], None] | None = None) -> None:
        self.fit = fit
        self.wireframe = fit.wireframe
        self.image_size = (int(fit.width), int(fit.height))
        self.box = letterbox(self.image_size, view_size)
        self.out_path = None if out_path is None else Path(out_path)
        self.radius = float(radius)
        self.on_message = on_message or (lambda m: None)
        self.selected: int | None = None  # node being dragged
        self.hover: int | None = None
        self.undo_stack: list[Wireframe] = []
        self.dirty = False
        self.saved_path: Path | None = None
        self._editable = editable_nodes(self.wireframe)

    def resize(self, view_size: tuple[int, int]) -> None:
        self.box = letterbox(self.image_size, view_size)

    def _pick(self, xy_view) -> int | None:
        return pick_node(self.box.to_view(self.wireframe.nodes), xy_view, self.radius, self._editable)

    # --------------------------------------------------------------- events

    def on_press(self, x: float, y: float) -> int | None:
        """Mouse button down at window (x, y): grab the nearest node, if any."""
        i = self._pick((x, y))
        self.selected = i
        if i is not None:
            self.undo_stack.append(self.wireframe)
        return i

    def on_drag(self, x: float, y: float) -> None:
        """Mouse moved to window (x, y): move the grabbed node there (or just hover)."""
        if self.selected is None:
            self.hover = self._pick((x, y))
            return
        pos = self.box.to_image((x, y))
        self.wireframe = move_node(self.wireframe, self.selected, pos, bounds=self.image_size)
        self.dirty = True

    def on_release(self, x: float, y: float) -> None:
        """Mouse button up: drop the node where it is."""
        if self.selected is not None:
            self.on_drag(x, y)
            n = len(folded_triangles(self.wireframe))
            if n:
                self.on_message(f"node {self.selected}: {n} triangle(s) folded; drag it back or undo (U)")
        self.selected = None

    def undo(self) -> bool:
        if not self.undo_stack:
            return False
        self.wireframe = self.undo_stack.pop()
        self.dirty = True
        return True

    def on_key(self, key: str) -> str | None:
        """A key by name (``"S"``, ``"U"`` ...); returns the action taken, if any."""
        k = key.upper()
        if k == "S":
            self.save()
            return "save"
        if k in ("U", "Z"):
            return "undo" if self.undo() else None
        return None

    # ----------------------------------------------------------------- save

    def edited_fit(self) -> Fit:
        """The fit with the edited wireframe (and a note saying so)."""
        notes = tuple(self.fit.notes)
        if "edited by hand" not in notes:
            notes += ("edited by hand",)
        return dataclasses.replace(self.fit, wireframe=self.wireframe, notes=notes)

    def save(self, path: str | os.PathLike | None = None) -> Path:
        """Write the edited fit atomically to ``path`` (or ``out_path``)."""
        target = Path(path) if path is not None else self.out_path
        if target is None:
            raise ValueError("no output file for the edited fit (give -o FILE)")
        out = save_fit(self.edited_fit(), target)
        self.dirty = False
        self.saved_path = out
        self.on_message(f"saved {out}")
        return out


# ------------------------------------------------------------------ window


class EditorWindow:
    """``EditorState`` in a glfw window: the photo, the wireframe over it, the mouse.

    The photo is drawn undistorted with the edited wireframe as its rest pose
    (the renderer is rebuilt, about 10 ms, whenever the wireframe changed
    since the last frame), and the wireframe overlay shows where every node
    sits.  Left button drags a node; ``S`` saves, ``U`` undoes, ``W`` toggles
    the overlay, ``Q``/``Esc`` quits.

    Parameters
    ----------
    photo : ndarray of shape (H, W, 3), uint8 BGR
    fit : Fit
    out_path : path
        Where ``S`` saves the corrected fit.
    size : (W, H), optional
        Window size; default the photo's, shrunk to 1280 x 720.
    visible : bool
    """

    def __init__(self, photo: np.ndarray, fit: Fit, out_path: str | os.PathLike, *,
                 size: tuple[int, int] | None = None, visible: bool = True) -> None:
        import glfw

        from render.window import FaceWindow

        self._glfw = glfw
        self.photo = photo
        from facemap.mapping.iris import irises_for

        self.win = FaceWindow(photo, fit.wireframe, size=size, title="facemap edit", visible=visible,
                              frame_source=lambda t: self.state.wireframe.nodes,
                              irises=irises_for(photo, fit.wireframe))
        self.win.overlay = True
        self.state = EditorState(fit, self.win.framebuffer_size, out_path=out_path, on_message=self._message)
        self._drawn = fit.wireframe
        self.message = ""
        self._cursor: tuple[float, float] | None = None  # last cursor position, framebuffer pixels
        w = self.win.window
        glfw.set_mouse_button_callback(w, self.on_mouse_button)
        glfw.set_cursor_pos_callback(w, self.on_cursor)
        glfw.set_key_callback(w, self.on_key)
        self._title()

    # glfw callbacks (tests call them directly with synthetic arguments)

    def _to_fb(self, x: float, y: float) -> tuple[float, float]:
        # Cursor positions are in screen coordinates; the framebuffer may be
        # larger (HiDPI), and the letterbox is in framebuffer pixels.
        ww, wh = self._glfw.get_window_size(self.win.window)
        fw, fh = self.win.framebuffer_size
        return x * fw / max(ww, 1), y * fh / max(wh, 1)

    def on_mouse_button(self, window, button, action, mods) -> None:
        glfw = self._glfw
        if button != glfw.MOUSE_BUTTON_LEFT:
            return
        if self._cursor is None:
            self._cursor = self._to_fb(*glfw.get_cursor_pos(self.win.window))
        x, y = self._cursor
        if action == glfw.PRESS:
            i = self.state.on_press(x, y)
            self._message(f"node {i}" if i is not None else "no node here")
        elif action == glfw.RELEASE:
            self.state.on_release(x, y)
            self._title()

    def on_cursor(self, window, x: float, y: float) -> None:
        self._cursor = self._to_fb(x, y)
        self.state.on_drag(*self._cursor)

    def on_key(self, window, key, scancode, action, mods) -> None:
        glfw = self._glfw
        if action != glfw.PRESS:
            return
        if key == glfw.KEY_S:
            self.state.on_key("S")
        elif key in (glfw.KEY_U, glfw.KEY_Z):
            self.state.on_key("U")
        else:
            self.win.handle_key(key)  # W overlay, Q / Esc quit
        self._title()

    def _message(self, m: str) -> None:
        self.message = m
        self._title()

    def _title(self) -> None:
        mark = "*" if self.state.dirty else ""
        self._glfw.set_window_title(self.win.window, f"facemap edit{mark}: {self.message}"[:200])

    # frames

    def _sync_renderer(self) -> None:
        wf = self.state.wireframe
        if wf is self._drawn:
            return
        from render.renderer import Renderer

        # The edited nodes are the new rest pose (texture coordinates), so the
        # photo stays put and only the wireframe moves.
        self.win._gl.make_current()
        from facemap.mapping.iris import irises_for

        new = Renderer(self.win._gl.ctx, self.photo, wf, irises=irises_for(self.photo, wf))
        old, self.win.renderer = self.win.renderer, new
        old.release()
        self._drawn = wf

    def step(self) -> bool:
        """Handle events and draw one frame; False when the window should close."""
        self.state.resize(self.win.framebuffer_size)
        self._sync_renderer()
        return self.win.step()

    def run(self, fps: float = 60.0) -> Path | None:
        """Until closed; returns the path last saved (None if never)."""
        import time

        period = 1.0 / fps
        while self.step():
            time.sleep(period)
        if self.state.dirty:
            import sys

            print("facemap: warning: closed with unsaved changes (press S to save)", file=sys.stderr)
        return self.state.saved_path

    def close(self) -> None:
        self.win.close()

    def __enter__(self) -> "EditorWindow":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
