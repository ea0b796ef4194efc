"""``facemap render`` and ``facemap view``: the renderer's subcommands.

``facemap render PHOTO [--fit fit.json] -o frame.png [--size WxH] [--pose NAME] [--wireframe]``
    One posed frame to an image file (written atomically: temp file + rename).
``facemap view PHOTO [--fit fit.json] [--size WxH]``
    The face in a window (W: wireframe, 1-4: poses, Esc/Q: quit).

Without ``--fit`` the wireframe is fitted to the photo first (``facemap.fit``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from facemap.cli.args import parse_size
from facemap.errors import FacemapError

from render.errors import RenderError

__all__ = ["add_commands", "parse_size", "load_photo_and_wireframe", "write_image"]

_POSE_NAMES = ("rest", "jaw-open", "smile", "blink")



def add_commands(sub: argparse._SubParsersAction) -> None:
    """Register ``render`` and ``view`` on the ``facemap`` argument parser's subparsers."""
    r = sub.add_parser("render", help="render one posed frame of the fitted face to an image",
                       description="Render the photo's face, fitted and posed, to an image file (PNG/JPEG).")
    r.add_argument("photo", help="the photo (JPEG, PNG, BMP, TIFF)")
    r.add_argument("--fit", help="fit.json from 'facemap fit' (default: fit the photo now)")
    r.add_argument("-o", "--output", required=True, help="image to write (.png, .jpg, ...)")
    r.add_argument("--size", type=parse_size, help="output size WxH (default: the photo's); letterboxed")
    r.add_argument("--pose", choices=_POSE_NAMES, default="rest", help="pose to render (default: rest)")
    r.add_argument("--wireframe", action="store_true", help="draw the mesh over the face")
    r.add_argument("--msaa", type=int, choices=(0, 2, 4, 8), default=4, help="anti-aliasing samples (default 4)")
    r.add_argument("--backend", choices=("egl", "osmesa", "glfw"), help="OpenGL context (default: $FACEMAP_GL "
                   "or the first that works)")
    r.set_defaults(func=_cmd_render)

    v = sub.add_parser("view", help="show the fitted face in a window",
                       description="Show the photo's face in a window. Keys: W wireframe, 1-4 poses "
                                   "(rest, jaw-open, smile, blink), Esc/Q quit.")
    v.add_argument("photo", help="the photo (JPEG, PNG, BMP, TIFF)")
    v.add_argument("--fit", help="fit.json from 'facemap fit' (default: fit the photo now)")
    v.add_argument("--size", type=parse_size, help="initial window size WxH")
    v.add_argument("--msaa", type=int, choices=(0, 2, 4, 8), default=4, help="anti-aliasing samples (default 4)")
    v.add_argument("--frames", type=int, default=None, help=argparse.SUPPRESS)  # for tests: stop after N frames
    v.set_defaults(func=_cmd_view)


def load_photo_and_wireframe(photo_path: str, fit_path: str | None):
    """The photo (H, W, 3) uint8 BGR and a wireframe fitted to it (from ``fit_path`` or fitted now)."""
    from facemap.files import load_photo_and_fit  # lazily: fitting loads the detectors

    photo, fit = load_photo_and_fit(photo_path, fit_path)
    return photo, fit.wireframe


def write_image(path: str | os.PathLike, rgba: np.ndarray) -> Path:
    """Write an (H, W, 4) RGBA frame to ``path`` atomically; the format follows the extension."""
    import cv2

    path = Path(path)
    ext = path.suffix.lower() or ".png"
    bgr = cv2.cvtColor(np.ascontiguousarray(rgba), cv2.COLOR_RGBA2BGR)
    try:
        ok, buf = cv2.imencode(ext, bgr)
    except cv2.error:
        ok = False
    if not ok:
        raise RenderError(f"{path}: cannot write images of type {ext!r} (use .png or .jpg)")
    from facemap.files import write_atomic

    return write_atomic(path, buf.tobytes())


def _cmd_render(args: argparse.Namespace) -> int:
    from facemap.rig import POSES, Rig

    from render.offscreen import OffscreenRenderer

    photo, wf = load_photo_and_wireframe(args.photo, args.fit)
    nodes = Rig(wf).pose(POSES[args.pose]) if args.pose != "rest" else None
    with OffscreenRenderer(photo, wf, size=args.size, msaa=args.msaa, backend=args.backend) as r:
        rgba = r.render(nodes, overlay=args.wireframe)
        out = write_image(args.output, rgba)
        w, h = r.size
        backend = r.backend
    print(f"rendered {args.pose} {w}x{h} ({backend}) -> {out}")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from render.window import FaceWindow

    photo, wf = load_photo_and_wireframe(args.photo, args.fit)
    if args.frames is not None and args.frames < 0:
        raise FacemapError("--frames must be >= 0")
    with FaceWindow(photo, wf, size=args.size, msaa=args.msaa, title=f"facemap - {Path(args.photo).name}") as win:
        win.run(max_frames=args.frames)
    return 0
