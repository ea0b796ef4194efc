"""``facemap render`` and ``facemap view``: the renderer's subcommands.

``facemap render PHOTO [--fit fit.json] -o frame.png [--size WxH] [--pose NAME] [--controls N=V,...] [--wireframe]``
    One posed frame to an image file (written atomically: temp file + rename);
    ``--controls`` overrides entries of the ``--pose`` vector by name.
``facemap sheet PHOTO [--fit fit.json] -o sheet.png [--size WxH | --expressions]``
    The contact sheet (``facemap.sheet``): the face in every mouth shape, blink and smile;
    with ``--expressions``, in every expression and gaze direction.
``facemap view PHOTO [--fit fit.json] [--size WxH]``
    The face in a window (W: wireframe, 1-4: poses, Esc/Q: quit).

Without ``--fit`` the wireframe is fitted to the photo first (``facemap.fit``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from facemap.cli.args import SIZE_HELP, add_fit_options, parse_size
from facemap.rig.control import CONTROL_NAMES, CONTROLS
from facemap.errors import FacemapError

from render.errors import RenderError

__all__ = ["add_commands", "parse_size", "parse_controls", "load_photo_and_wireframe", "write_image",
           "encode_image"]

_POSE_NAMES = ("rest", "jaw-open", "smile", "blink", "sad", "surprised", "angry", "disgusted", "brows-up", "frown",
               "look-left", "look-right", "look-up", "look-down")




def _gl_args(p, *, backend: bool = True) -> None:
    """The OpenGL options the rendering commands share."""
    # The lip and lid edges, the only geometric edges inside the photo, are anti-aliased by the
    # edge strips (render/fringe.py, tested against supersampling): a jaw-open frame with and without
    # 4x MSAA differs by 0.005/255 on average, and MSAA costs the first frame about 50 ms.
    p.add_argument("--msaa", type=int, choices=(0, 2, 4, 8), default=0,
                   help="multisample anti-aliasing samples (default 0: the lip and lid edges are smoothed anyway)")
    if backend:
        p.add_argument("--backend", choices=("egl", "osmesa", "glfw"),
                       help="OpenGL context (default: $FACEMAP_GL or the first that works)")

def add_commands(sub: argparse._SubParsersAction) -> None:
    """Register ``render`` and ``view`` on the ``facemap`` argument parser's subparsers."""
    r = sub.add_parser("render", help="render one posed frame of the fitted face to an image",
                       description="Render the photo's face, fitted and posed, to an image file (PNG/JPEG).")
    r.add_argument("photo", help="the photo (JPEG, PNG, BMP, TIFF)")
    add_fit_options(r)
    r.add_argument("-o", "--output", required=True, help="image to write (.png, .jpg, ...)")
    r.add_argument("--size", type=parse_size, help=f"output size {SIZE_HELP} (default: the photo's); letterboxed")
    r.add_argument("--pose", choices=_POSE_NAMES, default="rest", help="pose to render (default: rest)")
    r.add_argument("--controls", metavar="NAME=VALUE,...",
                   help="set controls by name over the --pose, e.g. jaw_open=0.3,lip_close=1 (names and ranges: "
                        + ", ".join(f"{k} {lo:g}..{hi:g}" for k, (_, lo, hi) in CONTROLS.items()) + ")")
    r.add_argument("--wireframe", action="store_true", help="draw the mesh over the face")
    _gl_args(r)
    r.set_defaults(func=_cmd_render)

    c = sub.add_parser("sheet", help="contact sheet: the face in every mouth shape, blink and smile",
                       description="Render the photo's fitted face, cropped, in each Rhubarb mouth shape (A-H, X), "
                                   "blinking and smiling, with the photo and its landmarks, labelled, on one image. "
                                   "Check a fit with it before deploying a face.")
    c.add_argument("photo", help="the photo (JPEG, PNG, BMP, TIFF)")
    add_fit_options(c)
    c.add_argument("-o", "--output", required=True, help="image to write (.png; .jpg also works)")
    c.add_argument("--size", type=parse_size, help=f"sheet size {SIZE_HELP} (default: 240-pixel-wide cells)")
    c.add_argument("--expressions", action="store_true",
                   help="the expression sheet instead: rest, the six expressions, the brows, the four gaze "
                        "directions and a half blink (facemap.sheet.expression_sheet)")
    _gl_args(c)
    c.set_defaults(func=_cmd_sheet)

    v = sub.add_parser("view", help="show the fitted face in a window",
                       description="Show the photo's face in a window. Keys: W wireframe, 1-4 poses "
                                   "(rest, jaw-open, smile, blink), Esc/Q quit.")
    v.add_argument("photo", help="the photo (JPEG, PNG, BMP, TIFF)")
    add_fit_options(v)
    v.add_argument("--size", type=parse_size, help=f"initial window size {SIZE_HELP}")
    _gl_args(v, backend=False)
    v.add_argument("--frames", type=int, default=None, help=argparse.SUPPRESS)  # for tests: stop after N frames
    v.set_defaults(func=_cmd_view)


def load_photo_and_wireframe(photo_path: str, fit_path: str | None, refit: bool = False, face: int = 0):
    """The photo (H, W, 3) uint8 BGR and a wireframe fitted to it (from ``fit_path`` or fitted now)."""
    from facemap.face import load_photo_and_fit  # lazily: fitting loads the detectors

    photo, fit = load_photo_and_fit(photo_path, fit_path, refit=refit, face=face)
    return photo, fit.wireframe


def parse_controls(text: str) -> dict[str, float]:
    """``"jaw_open=0.3,lip_close=1"`` -> ``{"jaw_open": 0.3, "lip_close": 1.0}``, checked.

    Names are those of ``facemap.rig.control.CONTROLS``; each value must be a
    finite number inside the control's range.  Any other input raises
    ``FacemapError`` with a one-line message naming the control and its range.
    """
    out: dict[str, float] = {}
    pairs = [p.strip() for p in str(text).split(",")]
    if not any(pairs):
        raise FacemapError("--controls is empty; give NAME=VALUE pairs, e.g. jaw_open=0.3,lip_close=1")
    for pair in pairs:
        name, eq, value = (v.strip() for v in pair.partition("="))
        if not eq or not name or not value:
            raise FacemapError(f"--controls: {pair!r} is not NAME=VALUE (e.g. jaw_open=0.3)")
        if name not in CONTROLS:
            raise FacemapError(f"--controls: unknown control {name!r}; known: {', '.join(CONTROLS)}")
        _, lo, hi = CONTROLS[name]
        try:
            x = float(value)
        except ValueError:
            x = None
        if x is None or not np.isfinite(x):
            raise FacemapError(f"--controls: {name}={value!r} is not a number; {name} takes {lo:g} to {hi:g}")
        if not lo <= x <= hi:
            raise FacemapError(f"--controls: {name}={value} is out of range; {name} takes {lo:g} to {hi:g}")
        if name in out:
            raise FacemapError(f"--controls: {name} is given twice")
        out[name] = x
    return out


def write_image(path: str | os.PathLike, rgba: np.ndarray, *, png_compression: int | None = None) -> Path:
    """Write an (H, W, 4) RGBA frame to ``path`` atomically; the format follows the extension.

    ``png_compression`` (0-9) trades a PNG's size for encoding time (OpenCV's default otherwise).
    """
    from facemap.files import write_atomic

    return write_atomic(path, encode_image(path, rgba, png_compression=png_compression))


def encode_image(path: str | os.PathLike, rgba: np.ndarray, *, png_compression: int | None = None) -> bytes:
    """The file :func:`write_image` writes for ``rgba`` (H, W, 4) at ``path``: its bytes, in the extension's format."""
    import cv2

    path = Path(path)
    ext = path.suffix.lower() or ".png"
    bgr = cv2.cvtColor(np.ascontiguousarray(rgba), cv2.COLOR_RGBA2BGR)
    params = [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)] if png_compression is not None and ext == ".png" \
        else []
    try:
        ok, buf = cv2.imencode(ext, bgr, params)
    except cv2.error:
        ok = False
    if not ok:
        raise RenderError(f"{path}: cannot write images of type {ext!r} (use .png or .jpg)")
    return buf.tobytes()


class _Encoding:
    """:func:`encode_image` in a thread of its own (OpenCV's encoder lets go of the GIL), its bytes from :meth:`result`.

    A still encodes its frame while the renderer releases its GL objects and
    context, instead of after.
    """

    def __init__(self, path: str | os.PathLike, rgba: np.ndarray) -> None:
        import threading

        self._out: bytes | None = None
        self._error: BaseException | None = None
        # the renderer's own read-back buffer: releasing the renderer leaves it, and nothing draws into it again
        self._thread = threading.Thread(target=self._run, args=(path, rgba), name="facemap-encode")
        self._thread.start()

    def _run(self, path, rgba) -> None:
        try:
            self._out = encode_image(path, rgba)
        except BaseException as e:  # noqa: BLE001 - raised again in the caller's thread
            self._error = e

    def result(self) -> bytes:
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._out is not None
        return self._out


def _cmd_render(args: argparse.Namespace) -> int:
    import gc

    # One frame and the command is done: Python's cycle collector would only walk the objects of the
    # modules this imports again and again (about 5% of a still's instructions); on again after it
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _render_still(args)
    finally:
        if collecting:
            gc.enable()


def _render_still(args: argparse.Namespace) -> int:
    from facemap.rig import POSES

    from render.offscreen import OffscreenRenderer

    overrides = parse_controls(args.controls) if args.controls is not None else {}  # before any slow work
    from render.context import warm_egl

    warm_egl(args.backend)  # the GL driver loads while the photo, the fit and the renderer's modules do
    photo, wf = load_photo_and_wireframe(args.photo, args.fit, args.refit, args.face)
    vec = POSES[args.pose].copy()
    for name, x in overrides.items():
        vec[CONTROL_NAMES.index(name)] = x
    nodes = None  # the rest pose: the fitted nodes themselves, no rig needed
    if args.pose != "rest" or overrides:
        from facemap.rig.cache import cached_rig

        nodes = cached_rig(wf).pose(vec)
    # the iris model runs only when the eyes turn (a still at rest shows the photo's own eyes)
    gaze = vec[[CONTROL_NAMES.index("gaze_x"), CONTROL_NAMES.index("gaze_y")]]
    irises = None
    if nodes is not None and np.any(gaze != 0):
        from facemap.mapping.iris import irises_for

        irises = irises_for(photo, wf)
    from facemap.store.lookcache import cached_look

    # the look (what the renderer would ask the provider for) before the context: its reading
    # joins the photo's and the fit's beside the EGL warm-up
    look = cached_look(photo, wf, irises)
    with OffscreenRenderer(photo, wf, size=args.size, msaa=args.msaa, backend=args.backend, irises=irises,
                           look=look) as r:
        encoding = _Encoding(args.output, r.render(nodes, overlay=args.wireframe))
        w, h = r.size
        backend = r.backend
    from facemap.files import write_atomic

    out = write_atomic(args.output, encoding.result())
    what = args.pose + "".join(f" {k}={v:g}" for k, v in overrides.items())
    print(f"rendered {what} {w}x{h} ({backend}) -> {out}")
    return 0


def _cmd_sheet(args: argparse.Namespace) -> int:
    from facemap.face import load_photo_and_fit
    from facemap.sheet import contact_sheet, expression_sheet

    ext = Path(args.output).suffix.lower()
    if ext not in (".png", ".jpg", ".jpeg"):
        raise FacemapError(f"{args.output}: a sheet is written as .png (or .jpg), not {ext or 'no extension'!r}")
    if args.expressions and args.size is not None:
        raise FacemapError("--size and --expressions do not go together (the expression sheet has fixed cells)")
    photo, fit = load_photo_and_fit(args.photo, args.fit, refit=args.refit, face=args.face)
    from facemap.cli.progress import progress_bar

    with progress_bar(args, unit="cell", desc="sheet") as bar:
        if args.expressions:
            rgb = expression_sheet([(photo, fit)], msaa=args.msaa, backend=args.backend, progress=bar.update_to)
        else:
            rgb = contact_sheet(photo, fit, size=args.size, msaa=args.msaa, backend=args.backend,
                                progress=bar.update_to)
    out = write_image(args.output, np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]), png_compression=9)
    print(f"wrote contact sheet {rgb.shape[1]}x{rgb.shape[0]} -> {out}")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from facemap.mapping.iris import irises_for
    from render.window import FaceWindow

    photo, wf = load_photo_and_wireframe(args.photo, args.fit, args.refit, args.face)
    if args.frames is not None and args.frames < 0:
        raise FacemapError("--frames must be >= 0")
    with FaceWindow(photo, wf, size=args.size, msaa=args.msaa, title=f"facemap - {Path(args.photo).name}",
                    irises=irises_for(photo, wf)) as win:
        win.run(max_frames=args.frames)
    return 0
