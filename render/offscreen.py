"""Render posed faces to arrays, without a window.

>>> with OffscreenRenderer(photo_bgr, fit.wireframe, size=(1280, 720), msaa=4) as r:
...     rgba = r.render(rig.pose(controls))      # (720, 1280, 4) uint8, top row first

The renderer owns an sRGB target (and a 4x multisample one when asked),
reused frame after frame; each frame is read back into one preallocated
array, so a long render allocates nothing per frame.
"""

from __future__ import annotations

from typing import Callable

import moderngl
import numpy as np

from .context import GLContext, bind_default_framebuffer, create_offscreen
from .errors import RenderError
from .renderer import GL_SRGB8_ALPHA8, Renderer
from .scene import Look, Mesh

__all__ = ["OffscreenRenderer", "render_frame", "MAX_SIZE"]

#: Largest output side accepted (GL limits may be lower).
MAX_SIZE = 8192


def _gl_flush(ctx: moderngl.Context) -> Callable[[], None] | None:
    """``glFlush`` of ``ctx``'s GL, through the loader moderngl was given (None if it has none)."""
    import ctypes

    loader = getattr(getattr(ctx, "mglo", None), "_context", None)
    try:
        addr = loader.load_opengl_function("glFlush") if loader is not None else 0
    except Exception:
        return None
    return ctypes.CFUNCTYPE(None)(addr) if addr else None


def _check_size(size, photo_shape) -> tuple[int, int]:
    if size is None:
        return int(photo_shape[1]), int(photo_shape[0])
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise RenderError(f"size must be (width, height), got {size!r}") from None
    if not (0 < w <= MAX_SIZE and 0 < h <= MAX_SIZE):
        raise RenderError(f"output size {w}x{h} out of range (1..{MAX_SIZE} per side)")
    return w, h


class OffscreenRenderer:
    """Draws a photo's face posed by node positions and reads it back.

    Parameters
    ----------
    photo : ndarray of shape (H, W, 3), uint8
        **BGR** (OpenCV order), top row first.
    wireframe : render.scene.Mesh
        Fitted to ``photo``; its nodes are the rest pose.
    size : (width, height), optional
        Output size; default the photo's.  A different aspect is letterboxed
        (black bars), the face scaled to fit.
    msaa : {0, 2, 4, 8}
        Multisample anti-aliasing samples (0: off); at most the GL's limit.
    backend : {"egl", "osmesa", "glfw"}, optional
        Offscreen context to create (see :mod:`render.context`); ignored when
        ``context`` is given.
    context : GLContext or moderngl.Context, optional
        Draw with an existing context instead of making one; it is not released
        by :meth:`close`.
    overlay : bool
        Default for :meth:`render`'s ``overlay`` (wireframe lines over the face).
    irises : ndarray of shape (2, 3), optional
        Per eye the iris centre (x, y) and radius, photo pixels (see
        :class:`render.renderer.Renderer`).
    """

    def __init__(self, photo: np.ndarray, wireframe: Mesh, *, size: tuple[int, int] | None = None,
                 msaa: int = 0, backend: str | None = None, context: GLContext | moderngl.Context | None = None,
                 overlay: bool = False, irises: np.ndarray | None = None, look: Look | None = None) -> None:
        photo = np.asarray(photo)
        self.size = _check_size(size, photo.shape)
        if msaa not in (0, 2, 4, 8):
            raise RenderError(f"msaa must be 0, 2, 4 or 8 samples, got {msaa!r}")
        self.msaa = int(msaa)
        self.overlay = bool(overlay)
        self._owns = context is None
        if context is None:
            self._gl = create_offscreen(backend)
        elif isinstance(context, GLContext):
            self._gl = context
        else:
            self._gl = GLContext(context, "external")
        self._closed = False
        self._flush: Callable[[], None] | None = None
        self._objects: list = []
        self.renderer: Renderer | None = None
        try:
            self._gl.make_current()
            ctx = self.ctx
            if self.msaa > ctx.max_samples:
                raise RenderError(f"msaa={self.msaa} exceeds this GL's limit of {ctx.max_samples} samples")
            limit = int(ctx.info.get("GL_MAX_RENDERBUFFER_SIZE", MAX_SIZE))
            if max(self.size) > limit:
                raise RenderError(f"output size {self.size[0]}x{self.size[1]} exceeds this GL's limit {limit}")
            self.renderer = Renderer(ctx, photo, wireframe, irises=irises, look=look)
            w, h = self.size
            # sRGB colour buffers: the GL encodes linear shader output, and resolves in linear light.
            # (Textures, not renderbuffers: moderngl's renderbuffers ignore internal_format.)
            self._color = self._keep(ctx.texture((w, h), 4, internal_format=GL_SRGB8_ALPHA8))
            self._fbo = self._keep(ctx.framebuffer([self._color]))
            if self.msaa:
                self._ms_color = self._keep(ctx.texture((w, h), 4, samples=self.msaa,
                                                        internal_format=GL_SRGB8_ALPHA8))
                self._draw_fbo = self._keep(ctx.framebuffer([self._ms_color]))
            else:
                self._draw_fbo = self._fbo
            self._out = np.empty((h, w, 4), np.uint8)
        except BaseException:
            self.close()
            raise

    def _keep(self, obj):
        self._objects.append(obj)
        return obj

    @property
    def ctx(self) -> moderngl.Context:
        return self._gl.ctx

    @property
    def backend(self) -> str:
        return self._gl.backend

    @property
    def rest(self) -> np.ndarray:
        """Rest-pose node positions (N, 2), photo pixels."""
        if self.renderer is None:
            raise RenderError("OffscreenRenderer is closed")
        return self.renderer.mesh.rest

    def draw(self, nodes: np.ndarray | None = None, *, overlay: bool | None = None,
             interior_probe: tuple[float, float, float] | None = None,
             rect: tuple[int, int, int, int] | None = None) -> None:
        """Draw a frame into the target without reading it back (see :meth:`read`).

        ``rect`` (x, y, w, h, readback pixels, top row first) limits drawing to
        that rectangle (a scissor: the viewport and transform stay those of the
        whole frame, so the pixels inside are those of a full draw); the
        target keeps its old pixels outside it.
        """
        if self._closed or self.renderer is None:
            raise RenderError("OffscreenRenderer is closed")
        self._gl.make_current()
        ctx = self.ctx
        fbos = {self._draw_fbo, self._fbo}
        if rect is not None:
            for f in fbos:  # a framebuffer applies its scissor when used; offscreen, GL rows are readback rows
                f.scissor = tuple(int(v) for v in rect)
        try:
            # a scissored frame keeps the letterbox bars of the target's first frame: a clear would
            # ignore the scissor (moderngl clears by viewport) and wipe the whole target
            self.renderer.draw(self._draw_fbo, nodes, size=self.size, srgb_target=True,
                               overlay=self.overlay if overlay is None else overlay, interior_probe=interior_probe,
                               clear=False if rect is not None else None)
            if self.msaa:
                ctx.copy_framebuffer(self._fbo, self._draw_fbo)  # the scissor limits the resolve too
        finally:
            if rect is not None:
                for f in fbos:
                    f.scissor = None

    def read(self, out: np.ndarray | None = None, *, rect: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Read the last drawn frame, (H, W, 4) uint8 RGBA, top row first.

        With ``rect`` (x, y, w, h) only that rectangle is read, into an array
        of shape (h, w, 4) (``out`` must have that shape).  Without ``out`` the
        result is the renderer's own buffer, overwritten by the next read:
        copy it to keep it.
        """
        if rect is not None:
            x, y, w, h = (int(v) for v in rect)
            buf = np.empty((h, w, 4), np.uint8) if out is None else out
            if buf.shape != (h, w, 4) or buf.dtype != np.uint8 or not buf.flags.c_contiguous:
                raise RenderError(f"out must be a C-contiguous uint8 array of shape {(h, w, 4)}")
            self._fbo.read_into(buf, viewport=(x, y, w, h), components=4, alignment=1)
            return buf
        buf = self._out if out is None else out
        if buf.shape != self._out.shape or buf.dtype != np.uint8 or not buf.flags.c_contiguous:
            raise RenderError(f"out must be a C-contiguous uint8 array of shape {self._out.shape}")
        self._fbo.read_into(buf, components=4, alignment=1)
        return buf

    def render(self, nodes: np.ndarray | None = None, *, overlay: bool | None = None,
               out: np.ndarray | None = None, interior_probe: tuple[float, float, float] | None = None) -> np.ndarray:
        """Draw the face posed at ``nodes`` and read it back.

        Parameters
        ----------
        nodes : ndarray of shape (N, 2), optional
            Node positions, photo pixels; default the rest pose.
        overlay : bool, optional
            Wireframe lines over the face (default: the constructor's choice).
        out : ndarray of shape (H, W, 4), uint8, optional
            Where to read the frame into.
        interior_probe : (r, g, b), optional
            Paint the mouth interior flat (see :meth:`render.renderer.Renderer.draw`).

        Returns
        -------
        ndarray of shape (H, W, 4), uint8
            RGBA, top row first (the photo's orientation).  Without ``out``
            this is a buffer reused by the next call: copy it to keep it.
        """
        self.draw(nodes, overlay=overlay, interior_probe=interior_probe)
        return self.read(out)

    def finish(self) -> None:
        """Wait for the GL to finish drawing (for timing)."""
        self.ctx.finish()

    def flush(self) -> None:
        """Hand the commands drawn so far to the GL without waiting for them (``glFlush``).

        With rasteriser threads (llvmpipe's ``LP_NUM_THREADS`` at least 1)
        the frame is then rasterised while the caller goes on (a :meth:`read`
        waits for it); without them llvmpipe rasterises here, in the caller's
        thread, what the read would have.  moderngl has no flush: the entry
        point comes from the context's own loader; where there is none this
        does nothing (the read then flushes).
        """
        if self._flush is None:
            self._gl.make_current()
            self._flush = _gl_flush(self.ctx) or (lambda: None)
        self._flush()

    def close(self) -> None:
        """Free the GL objects (and the context, if this renderer made it); safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            if not self._gl.released:
                self._gl.make_current()
                bind_default_framebuffer(self.ctx)  # our FBO may be the bound one
                if self.renderer is not None:
                    self.renderer.release()
                while self._objects:
                    self._objects.pop().release()
        finally:
            if self._owns:
                self._gl.release()

    def __enter__(self) -> "OffscreenRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            if not self._closed and self._owns:
                self.close()
        except Exception:
            pass


def render_frame(photo: np.ndarray, wireframe: Mesh, nodes: np.ndarray | None = None, *,
                 size: tuple[int, int] | None = None, msaa: int = 0, overlay: bool = False,
                 backend: str | None = None, context: GLContext | moderngl.Context | None = None,
                 irises: np.ndarray | None = None, look: Look | None = None) -> np.ndarray:
    """Render one frame: (H, W, 4) uint8 RGBA, top row first (a fresh array).

    See :class:`OffscreenRenderer` for the parameters; ``photo`` is BGR.
    """
    with OffscreenRenderer(photo, wireframe, size=size, msaa=msaa, backend=backend, context=context,
                           overlay=overlay, irises=irises, look=look) as r:
        return r.render(nodes).copy()
