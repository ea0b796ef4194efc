"""Argument types shared by the CLI commands."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import FacemapError

MAX_TEXT_FILE = 1_000_000  # bytes


def parse_size(text: str) -> tuple[int, int]:
    """``"1280x720"`` -> (1280, 720); argparse-friendly errors."""
    try:
        w, h = (int(v) for v in text.lower().replace("*", "x").split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 1280x720, got {text!r}") from None
    if not (0 < w <= 8192 and 0 < h <= 8192):
        raise argparse.ArgumentTypeError(f"size {w}x{h} out of range (1..8192 per side)")
    return w, h


def read_text_arg(arg: str | None) -> str | None:
    """A text argument as given, or the contents of FILE for ``@FILE``."""
    if arg is None or not arg.startswith("@"):
        return arg
    p = Path(arg[1:])
    try:
        if p.stat().st_size > MAX_TEXT_FILE:
            raise FacemapError(f"{p}: text file is larger than {MAX_TEXT_FILE} bytes")
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise FacemapError(f"{p}: cannot read text ({e})") from None


def video_path(text: str) -> str:
    """An output video path whose extension names a container for H.264 + AAC (argparse type)."""
    from ..export import ExportError, check_video_path

    try:
        check_video_path(text)
    except ExportError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def face_index(text: str) -> int:
    """``--face N``: an integer >= 0 (argparse type); whether the photo has that many faces is checked by the fit."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--face must be a face number (0 is the largest), got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"--face must be 0 or more (0 is the largest face), got {n}")
    return n


def add_face_option(p) -> None:
    """``--face N``: which face of a group photo to fit."""
    p.add_argument("--face", type=face_index, default=0, metavar="N",
                   help="which face to fit: 0 (default) is the largest, then by size (see facemap faces PHOTO)")


def add_fit_options(p) -> None:
    """``--fit FILE``, ``--refit`` and ``--face N`` on a command that needs the photo's fit."""
    p.add_argument("--fit", help="fit.json for the photo (default: the fit stored for this photo, "
                                 "or a new one)")
    p.add_argument("--refit", action="store_true",
                   help="fit the photo again even if a fit is stored for it (and store the new one)")
    add_face_option(p)

