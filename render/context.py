"""Every OpenGL context facemap makes is made here.

Three kinds, all giving a :class:`moderngl.Context` wrapped in :class:`GLContext`:

``egl``
    Offscreen through EGL (Mesa's llvmpipe on a machine without a GPU); needs
    ``libEGL`` and a Mesa driver (``apt install libegl1 libgl1-mesa-dri``).
``osmesa``
    Offscreen through Mesa's OSMesa, for machines without EGL
    (``apt install libosmesa6``).  glcontext has no OSMesa backend, so a small
    ctypes loader below creates the context and hands moderngl its functions.
``glfw``
    A window (or, offscreen, a hidden one) through glfw; needs a display
    (X11 or Wayland; ``xvfb-run`` provides one on a server).

Offscreen contexts pick the first that works of egl, osmesa, glfw; the
environment variable ``FACEMAP_GL`` (``egl|osmesa|glfw``) or a ``backend=``
argument (which wins) names one instead.  All contexts are OpenGL 3.3 core or
newer.

Several contexts may live in one process; moderngl calls go to the *current*
one, so code that owns a context calls :meth:`GLContext.make_current` before
drawing with it.
"""

from __future__ import annotations

import ctypes
import os
import threading
import warnings
from typing import Callable

import moderngl

from .errors import GLBackendError

__all__ = ["GLContext", "BACKENDS", "ENV_VAR", "create_offscreen", "rasterise_in_calling_thread", "create_window", "backend_order",
           "bind_default_framebuffer", "warm_egl"]

BACKENDS = ("egl", "osmesa", "glfw")
ENV_VAR = "FACEMAP_GL"
GL_REQUIRE = 330

# The GLContext this module last made current, per thread (GL currency is per thread).
_state = threading.local()

_HOWTO = {
    "egl": "install Mesa's EGL and drivers (apt install libegl1 libgl1-mesa-dri)",
    "osmesa": "install Mesa's off-screen library (apt install libosmesa6)",
    "glfw": "glfw needs a display: set DISPLAY, or run under xvfb-run (apt install xvfb)",
}


class GLContext:
    """An OpenGL context and whatever keeps it alive.

    Attributes
    ----------
    ctx : moderngl.Context
    backend : str
        ``egl``, ``osmesa`` or ``glfw``.
    window : glfw window handle or None
        The window of a ``glfw`` context.
    """

    def __init__(self, ctx: moderngl.Context, backend: str, *, window=None,
                 on_release: Callable[[], None] | None = None, unbind: Callable[[], None] | None = None) -> None:
        self.ctx = ctx
        self.backend = backend
        self.window = window
        self._on_release = on_release
        self._unbind = unbind
        self._released = False
        _state.current = self  # every maker returns its context current

    def make_current(self) -> None:
        """Make this the thread's current context (cheap when it already is)."""
        if self._released:
            raise GLBackendError(f"the {self.backend} OpenGL context has been released")
        if _current() is not self:
            # Different APIs (EGL, GLX under glfw, OSMesa) share Mesa's dispatch in one thread but
            # each keeps its own idea of what is current: release the previous context through its
            # own API, and never trust EGL's early-out, or a later switch goes to a dead context
            # (or, for GLX, the X server refuses it with BadAccess).
            _unbind_current()
            if self.backend == "egl":
                _egl_unbind()
        # moderngl's __enter__ reaches the backend's make-current (glcontext's, or our loaders')
        self.ctx.__enter__()
        _state.current = self

    def __enter__(self) -> "GLContext":
        self.make_current()
        return self

    def __exit__(self, *exc) -> None:
        # Leave the context current: switching back and forth costs more than it saves.
        return None

    @property
    def released(self) -> bool:
        return self._released

    def release(self) -> None:
        """Free the context (and its window); safe to call twice."""
        if self._released:
            return
        self._released = True
        if _current() is self:
            # unbind through the context's own API before destroying it: a destroyed context
            # left current confuses the next API to bind one (GLX then fails with BadAccess)
            if self._unbind is not None:
                try:
                    self._unbind()
                except Exception:
                    pass
            _state.current = None
        try:
            self.ctx.release()
        finally:
            if self._on_release is not None:
                self._on_release()

    def __repr__(self) -> str:
        state = "released" if self._released else self.ctx.info.get("GL_RENDERER", "?")
        return f"<GLContext {self.backend}: {state}>"


def bind_default_framebuffer(ctx: moderngl.Context) -> None:
    """Bind framebuffer 0, e.g. before releasing the bound FBO.

    moderngl re-binds the framebuffer it last bound after creating another
    one; if that one has been deleted the re-bind is GL_INVALID_OPERATION.
    """
    screen = getattr(ctx, "screen", None)
    (screen if screen is not None else ctx.detect_framebuffer(0)).use()


def backend_order(backend: str | None = None) -> tuple[str, ...]:
    """Offscreen backends to try, in order: ``backend``, else ``$FACEMAP_GL``, else all."""
    name = backend if backend is not None else (os.environ.get(ENV_VAR) or None)
    if name is None:
        return BACKENDS
    name = name.strip().lower()
    if name not in BACKENDS:
        src = "backend" if backend is not None else f"${ENV_VAR}"
        raise GLBackendError(f"unknown OpenGL backend {name!r} (from {src}); choose one of {', '.join(BACKENDS)}")
    return (name,)


def rasterise_in_calling_thread() -> None:
    """Ask llvmpipe to rasterise in the drawing thread, for contexts made after this call.

    For frames that are read back and encoded (videos, batch jobs): their dirty
    rectangles are too small to share out, and the encoder wants the other
    core (``bench/export_split.py``: 2.5 against 3.6 ms a frame at 512x512).
    A window keeps the driver's threads (whole frames, nothing else to run).
    llvmpipe reads ``LP_NUM_THREADS`` when a context is made; a user's own
    setting stands.
    """
    os.environ.setdefault("LP_NUM_THREADS", "0")


def create_offscreen(backend: str | None = None) -> GLContext:
    """An offscreen OpenGL 3.3+ context, current on return.

    Parameters
    ----------
    backend : {"egl", "osmesa", "glfw"}, optional
        Overrides ``$FACEMAP_GL``; without either, the first that works.

    Raises
    ------
    GLBackendError
        None of the candidates works; the message says why and what to install.
    """
    order = backend_order(backend)
    problems = []
    for name in order:
        try:
            gl = _MAKERS[name]()
        except GLBackendError as e:
            problems.append(f"  {name}: {e}")
            continue
        gl.make_current()
        return gl
    raise GLBackendError("no usable OpenGL context:\n" + "\n".join(problems))


# ---------------------------------------------------------------------- EGL

_libegl = None


def _current() -> GLContext | None:
    return getattr(_state, "current", None)


def _unbind_current() -> None:
    """Release the context this module last made current, through its own API (before making another)."""
    cur = _current()
    if cur is not None and not cur._released and cur._unbind is not None:
        cur._unbind()
    _state.current = None


def _load_library(name: str, sonames: tuple[str, ...]) -> ctypes.CDLL | None:
    """The shared library ``name``: by its usual sonames first, else where ``ctypes.util.find_library`` finds it.

    The sonames first, since ``find_library`` runs ``ldconfig -p`` (and on a miss
    the compiler) in subprocesses: about 13 ms, which every still paid when it
    released its EGL context.  None when neither finds it.
    """
    for soname in sonames:
        try:
            return ctypes.CDLL(soname)
        except OSError:
            continue
    from ctypes.util import find_library

    path = find_library(name)
    if path is None:
        return None
    try:
        return ctypes.CDLL(path)
    except OSError:
        return None


def _egl_unbind() -> None:
    """Release whatever EGL context is current on this thread (no-op without EGL)."""
    global _libegl
    if _libegl is None:
        lib = _load_library("EGL", ("libEGL.so.1", "libEGL.so"))
        if lib is None:
            _libegl = False
        else:
            _libegl = lib
            _libegl.eglGetCurrentDisplay.restype = ctypes.c_void_p
            _libegl.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
            _libegl.eglMakeCurrent.restype = ctypes.c_uint
    if _libegl:
        dpy = _libegl.eglGetCurrentDisplay()
        if dpy:
            _libegl.eglMakeCurrent(dpy, None, None, None)


#: The libraries glcontext's EGL backend opens, by their sonames (what ``find_library`` names on Linux)
_EGL_SONAMES = {"libgl": "libGL.so.1", "libegl": "libEGL.so.1"}


def _egl_libraries() -> dict[str, str]:
    """glcontext's ``libgl``/``libegl`` arguments: the sonames, where both load.

    Without them glcontext asks ``ctypes.util.find_library`` for each, which
    runs ``ldconfig -p`` in a subprocess twice: about 25 ms of every context
    made (a still's whole start is a few hundred).  Where a soname does not
    load (a system naming them otherwise) glcontext looks them up as before;
    its ``GLCONTEXT_LINUX_LIBGL``/``GLCONTEXT_LINUX_LIBEGL`` settings win either way.
    """
    for soname in _EGL_SONAMES.values():
        try:
            ctypes.CDLL(soname)  # loaded once: glcontext's dlopen of it then costs nothing
        except OSError:
            return {}
    return dict(_EGL_SONAMES)


_EGL_PLATFORM_DEVICE_EXT = 0x313F
_warming: threading.Thread | None = None


def warm_egl(backend: str | None = None) -> None:
    """Start initialising EGL's display in a thread of its own, for the EGL context made next.

    Initialising the display loads Mesa's driver and LLVM and sets up llvmpipe
    (most of a bare EGL start); the calls go through ctypes, which lets go of
    the GIL, so this runs beside the caller's own imports and file reading.
    The context (:func:`create_offscreen`) then finds the display initialised:
    it waits for this thread first, and asks for the same display glcontext
    does (the first EGL device, or ``$GLCONTEXT_DEVICE_INDEX``'s).  Nothing
    happens unless ``backend`` (or ``$FACEMAP_GL``) leaves EGL first to try.
    Any failure here is silent: the context's own start reports it.  Call it
    after :func:`rasterise_in_calling_thread`, if at all (llvmpipe reads
    ``LP_NUM_THREADS`` when the display is initialised).
    """
    global _warming
    try:
        first = backend_order(backend)[0]
    except GLBackendError:
        return  # create_offscreen says why
    if first != "egl" or _warming is not None:
        return
    _warming = threading.Thread(target=_initialise_egl_display, name="facemap-egl-warm")
    _warming.start()


def _initialise_egl_display() -> None:
    try:
        egl = ctypes.CDLL(_EGL_SONAMES["libegl"])
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        query = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
        platform = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
        if not query or not platform:
            return
        query_devices = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                                         ctypes.POINTER(ctypes.c_int))(query)
        platform_display = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p)(platform)
        devices, count = (ctypes.c_void_p * 32)(), ctypes.c_int(0)
        index = int(os.environ.get("GLCONTEXT_DEVICE_INDEX", "0"))
        if not query_devices(32, devices, ctypes.byref(count)) or not 0 <= index < count.value:
            return
        display = platform_display(_EGL_PLATFORM_DEVICE_EXT, devices[index], None)
        if display:
            egl.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
            egl.eglInitialize(display, None, None)
    except (OSError, ValueError, AttributeError):
        pass


def _wait_for_warming() -> None:
    global _warming
    if _warming is not None:
        _warming.join()
        _warming = None


def _make_egl() -> GLContext:
    _wait_for_warming()
    _unbind_current()
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=GL_REQUIRE, **_egl_libraries())
    except Exception as e:  # glcontext raises plain Exceptions with the EGL error text
        raise GLBackendError(f"EGL context failed ({_one_line(e)}); {_HOWTO['egl']}") from None
    return GLContext(ctx, "egl", unbind=_egl_unbind)


# ------------------------------------------------------------------- OSMesa

# From Mesa's GL/osmesa.h.
_OSMESA_FORMAT = 0x22
_OSMESA_DEPTH_BITS = 0x30
_OSMESA_STENCIL_BITS = 0x31
_OSMESA_PROFILE = 0x33
_OSMESA_CORE_PROFILE = 0x34
_OSMESA_CONTEXT_MAJOR_VERSION = 0x36
_OSMESA_CONTEXT_MINOR_VERSION = 0x37
_GL_RGBA = 0x1908
_GL_UNSIGNED_BYTE = 0x1401


class _OSMesaLoader:
    """The object moderngl expects from a context backend, over libOSMesa.

    moderngl calls ``load_opengl_function(name)`` for each entry point and
    ``__enter__``/``__exit__``/``release`` for context switching.  OSMesa renders
    into a caller-owned buffer; we draw into framebuffer objects, so the
    buffer is a token 16 x 16.
    """

    _SIZE = 16

    def __init__(self) -> None:
        lib = _load_library("OSMesa", ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"))
        if lib is None:
            raise GLBackendError(f"libOSMesa not found; {_HOWTO['osmesa']}")
        self._lib = lib
        lib.OSMesaCreateContextAttribs.restype = ctypes.c_void_p
        lib.OSMesaCreateContextAttribs.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
        lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
        lib.OSMesaMakeCurrent.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_int]
        lib.OSMesaGetProcAddress.restype = ctypes.c_void_p
        lib.OSMesaGetProcAddress.argtypes = [ctypes.c_char_p]
        lib.OSMesaDestroyContext.restype = None
        lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
        attrs = (ctypes.c_int * 13)(
            _OSMESA_FORMAT, _GL_RGBA, _OSMESA_DEPTH_BITS, 0, _OSMESA_STENCIL_BITS, 0,
            _OSMESA_PROFILE, _OSMESA_CORE_PROFILE,
            _OSMESA_CONTEXT_MAJOR_VERSION, 3, _OSMESA_CONTEXT_MINOR_VERSION, 3, 0,
        )
        self._handle = lib.OSMesaCreateContextAttribs(attrs, None)
        if not self._handle:
            raise GLBackendError("OSMesaCreateContextAttribs failed (no OpenGL 3.3 core support in this OSMesa); "
                                 + _HOWTO["osmesa"])
        self._buffer = (ctypes.c_ubyte * (4 * self._SIZE * self._SIZE))()
        self.__enter__()

    def load_opengl_function(self, name: str) -> int:
        return self._lib.OSMesaGetProcAddress(name.encode()) or 0

    def __enter__(self) -> None:
        if not self._lib.OSMesaMakeCurrent(self._handle, self._buffer, _GL_UNSIGNED_BYTE, self._SIZE, self._SIZE):
            raise GLBackendError("OSMesaMakeCurrent failed")

    def __exit__(self, *exc) -> None:
        return None

    def unbind(self) -> None:
        self._lib.OSMesaMakeCurrent(None, None, 0, 0, 0)

    def release(self) -> None:
        if self._handle:
            self._lib.OSMesaDestroyContext(self._handle)
            self._handle = None


def _make_osmesa() -> GLContext:
    _unbind_current()
    loader = _OSMesaLoader()
    try:
        ctx = moderngl.create_context(context=loader, require=GL_REQUIRE)
    except Exception as e:
        loader.release()
        raise GLBackendError(f"OSMesa context unusable ({_one_line(e)}); {_HOWTO['osmesa']}") from None
    return GLContext(ctx, "osmesa", unbind=loader.unbind)


# --------------------------------------------------------------------- glfw

_glfw_users = 0


def _glfw():
    try:
        import glfw
    except ImportError as e:  # the package, or the libglfw it wraps
        raise GLBackendError(f"glfw is not usable ({e}); pip install glfw") from None
    return glfw


def _glfw_acquire():
    global _glfw_users
    glfw = _glfw()
    if _glfw_users == 0:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise GLBackendError(f"no display (DISPLAY is not set); {_HOWTO['glfw']}")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pyGLFW warns on errors; we report them ourselves
            ok = glfw.init()
        if not ok:
            raise GLBackendError(f"glfw.init() failed for DISPLAY={os.environ.get('DISPLAY')!r}; {_HOWTO['glfw']}")
    _glfw_users += 1
    return glfw


def _glfw_release() -> None:
    global _glfw_users
    _glfw_users = max(0, _glfw_users - 1)
    if _glfw_users == 0:
        _glfw().terminate()


class _GlfwLoader:
    """moderngl's backend protocol over a glfw window's context."""

    def __init__(self, glfw, window) -> None:
        self._glfw, self._window = glfw, window

    def load_opengl_function(self, name: str) -> int:
        return self._glfw.get_proc_address(name) or 0

    def __enter__(self) -> None:
        self._glfw.make_context_current(self._window)

    def __exit__(self, *exc) -> None:
        return None

    def release(self) -> None:
        return None


def create_window(width: int, height: int, *, title: str = "facemap", samples: int = 0, visible: bool = True,
                  resizable: bool = True, vsync: bool = True) -> GLContext:
    """A glfw window with an OpenGL 3.3 core context, current on return.

    Parameters
    ----------
    width, height : int
        Window size in screen coordinates.
    samples : int
        Multisample count of the default framebuffer (0 = none).
    visible, resizable, vsync : bool

    Returns
    -------
    GLContext
        ``backend == "glfw"``, ``window`` set; ``release()`` destroys the window.
    """
    glfw = _glfw_acquire()
    _unbind_current()
    try:
        glfw.default_window_hints()
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.SAMPLES, int(samples))
        glfw.window_hint(glfw.VISIBLE, bool(visible))
        glfw.window_hint(glfw.RESIZABLE, bool(resizable))
        glfw.window_hint(glfw.DEPTH_BITS, 0)
        glfw.window_hint(glfw.STENCIL_BITS, 0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            win = glfw.create_window(int(width), int(height), title, None, None)
        if not win:
            raise GLBackendError(f"glfw could not open a {width}x{height} OpenGL 3.3 window; {_HOWTO['glfw']}")
        glfw.make_context_current(win)
        glfw.swap_interval(1 if vsync else 0)
        try:
            ctx = moderngl.create_context(context=_GlfwLoader(glfw, win), require=GL_REQUIRE)
        except Exception as e:
            glfw.destroy_window(win)
            raise GLBackendError(f"the glfw window's OpenGL context is unusable ({_one_line(e)})") from None
    except BaseException:
        _glfw_release()
        raise

    def on_release() -> None:
        glfw.destroy_window(win)
        _glfw_release()

    return GLContext(ctx, "glfw", window=win, on_release=on_release, unbind=lambda: glfw.make_context_current(None))


def _make_glfw_hidden() -> GLContext:
    return create_window(16, 16, title="facemap (offscreen)", visible=False, resizable=False, vsync=False)


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


_MAKERS = {"egl": _make_egl, "osmesa": _make_osmesa, "glfw": _make_glfw_hidden}
