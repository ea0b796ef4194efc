"""facemap's OpenGL renderer (moderngl): the fitted, posed face drawn from the photo.

* :class:`Renderer` draws into any framebuffer of a context (:mod:`render.renderer`).
* :class:`OffscreenRenderer` / :func:`render_frame` render to arrays (:mod:`render.offscreen`).
* :class:`FaceWindow` shows it in a glfw window (:mod:`render.window`).
* :mod:`render.context` makes every context (EGL, OSMesa, glfw); ``FACEMAP_GL`` picks one.
* :mod:`facemap.cli.render` adds ``facemap render`` and ``facemap view``.

Photos are (H, W, 3) uint8 **BGR** arrays (OpenCV's order), as
:func:`facemap.image.load_image` returns them; frames come back as
(H, W, 4) uint8 RGBA, top row first.
"""

from __future__ import annotations

from importlib import import_module

# Lazy, so the application can register its provider (render.scene) without paying for
# moderngl and OpenCV; the window pulls in glfw only when asked for.
_EXPORTS = {
    "GLContext": "context", "create_offscreen": "context", "create_window": "context",
    "GLBackendError": "errors", "RenderError": "errors", "ShaderError": "errors",
    "build_mesh": "mesh", "letterbox": "mesh", "view": "mesh",
    "OffscreenRenderer": "offscreen", "render_frame": "offscreen",
    "load_program": "programs", "Renderer": "renderer", "FaceWindow": "window",
    "Look": "scene", "Mesh": "scene", "provide": "scene",
}

__all__ = [
    "Renderer", "OffscreenRenderer", "render_frame", "FaceWindow",
    "GLContext", "create_offscreen", "create_window",
    "RenderError", "GLBackendError", "ShaderError",
    "load_program", "build_mesh", "letterbox", "view", "Look", "Mesh", "provide",
]


def __getattr__(name: str):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'render' has no attribute {name!r}")
    return getattr(import_module(f".{mod}", __name__), name)
