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

from .context import GLContext, create_offscreen, create_window
from .errors import GLBackendError, RenderError, ShaderError
from .mesh import build_mesh, letterbox, view
from .offscreen import OffscreenRenderer, render_frame
from .programs import load_program
from .renderer import Renderer

__all__ = [
    "Renderer", "OffscreenRenderer", "render_frame", "FaceWindow",
    "GLContext", "create_offscreen", "create_window",
    "RenderError", "GLBackendError", "ShaderError",
    "load_program", "build_mesh", "letterbox", "view",
]


def __getattr__(name: str):
    # the window pulls in glfw; import it only when asked for
    if name == "FaceWindow":
        from .window import FaceWindow

        return FaceWindow
    raise AttributeError(f"module 'render' has no attribute {name!r}")
