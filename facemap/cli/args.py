"""Argument types shared by the CLI commands."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import FacemapError

MAX_TEXT_FILE = 1_000_000  # bytes


#: The one ``--size`` rule: each side at least 16, at most 3840 wide and 2160 high.
SIZE_MIN = 16
SIZE_MAX = (3840, 2160)
SIZE_HELP = (f"WxH, {SIZE_MIN}x{SIZE_MIN} to {SIZE_MAX[0]}x{SIZE_MAX[1]}")
VIDEO_SIZE_HELP = SIZE_HELP + " (an odd side is rounded down to even, as H.264 needs)"


def parse_size(text: str) -> tuple[int, int]:
    """``"1280x720"`` -> (1280, 720), inside the one size rule (``SIZE_HELP``); argparse type."""
    try:
        w, h = (int(v) for v in text.lower().replace("*", "x").split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 1280x720, got {text!r}") from None
    if not (SIZE_MIN <= w <= SIZE_MAX[0] and SIZE_MIN <= h <= SIZE_MAX[1]):
        raise argparse.ArgumentTypeError(f"size {w}x{h} is out of range: give {SIZE_HELP}")
    return w, h


def parse_video_size(text: str) -> tuple[int, int]:
    """``parse_size`` for a video: an odd side is rounded down to even, with a note on stderr."""
    w, h = parse_size(text)
    even = (w // 2 * 2, h // 2 * 2)
    if even != (w, h):
        print(f"facemap: note: --size {w}x{h} rounded to {even[0]}x{even[1]} (H.264 needs even sides)",
              file=sys.stderr)
    return even


def number(lo: float, hi: float, *, integer: bool = False, unit: str = ""):
    """An argparse type: a finite number (``integer``: a whole one) from ``lo`` to ``hi``.

    argparse puts the option's name before the message
    (``argument --fps: must be 1-120 frames per second, got '0'``).
    """
    def parse(text: str):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            v = None
        if v is None or math.isnan(v) or not lo <= v <= hi:
            kind = "a whole number" if integer else "a number"
            bounds = f"{int(lo)}-{int(hi)}" if integer else f"{lo:g}-{hi:g}"
            raise argparse.ArgumentTypeError(f"must be {kind} {bounds}{' ' + unit if unit else ''}, got {text!r}")
        return v

    parse.__name__ = "integer" if integer else "number"
    return parse


#: ``--seed``: what NumPy's generators take, kept to 32 bits.
seed = number(0, 2**32 - 1, integer=True)
#: ``--rate``: words per minute espeak-ng takes (``facemap.speech.tts.RATE_RANGE``).
words_per_minute = number(80, 450, integer=True, unit="words per minute")


def read_text_arg(arg: str | None) -> str | None:
    """A text argument as given, or the contents of FILE for ``@FILE``."""
    if arg is None or not arg.startswith("@"):
        return arg
    p = Path(arg[1:])
    if p.is_dir():
        raise FacemapError(f"{p}: is a directory, not a text file (@FILE reads the text from FILE)")
    try:
        if p.stat().st_size > MAX_TEXT_FILE:
            raise FacemapError(f"{p}: text file is larger than {MAX_TEXT_FILE} bytes")
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FacemapError(f"{p}: cannot read text: no such file (@FILE reads the text from FILE)") from None
    except UnicodeDecodeError:
        raise FacemapError(f"{p}: cannot read text: the file is not UTF-8 text") from None
    except OSError as e:
        raise FacemapError(f"{p}: cannot read text ({e.strerror or e})") from None


def video_path(text: str) -> str:
    """An output video path whose extension names a container for H.264 + AAC (argparse type)."""
    from ..video.export import ExportError, check_video_path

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

