"""Moho switch data (.dat): a frame and a mouth per line."""

from __future__ import annotations

import re

from ..errors import TimelineFormatError, UnknownPhonemeError
from ..shapes import PRESTON_BLAIR, MouthShape, ShapeTimeline
from ._common import AnyTimeline, _X, _frame_to_ms, _ms_to_frame, _check_fps, _shape_parser, _contiguous, _shapes_of, _lines


# --- Moho switch data --------------------------------------------------------

def _parse_dat(text: str, source: str, *, fps: float = 24.0, **_) -> ShapeTimeline:
    fps = _check_fps(fps)
    lines = _lines(text)
    first = next((i for i, l in enumerate(lines) if l.strip()), None)
    if first is None or lines[first].strip() != "MohoSwitch1":
        raise TimelineFormatError(source, (first or 0) + 1, "expected the header 'MohoSwitch1'")
    keys: list[tuple[int, str, int]] = []
    for n, raw in enumerate(lines[first + 1 :], first + 2):
        if not raw.strip():
            continue
        parts = raw.split()
        if len(parts) != 2 or not re.fullmatch(r"\d+", parts[0]):
            raise TimelineFormatError(source, n, f"expected 'frame shape', got {raw.strip()!r}")
        frame = int(parts[0])
        if frame < 1:
            raise TimelineFormatError(source, n, "frame numbers start at 1")
        if keys and frame < keys[-1][0]:
            raise TimelineFormatError(source, n, f"frame {frame} is before the previous key's frame {keys[-1][0]}")
        keys.append((frame, parts[1], n))
    if not keys:
        raise TimelineFormatError(source, first + 1, "no keys after the 'MohoSwitch1' header")
    parse = _shape_parser([k[1] for k in keys])
    rows = []
    for i, (frame, lab, n) in enumerate(keys):
        try:
            shape = parse(lab)
        except UnknownPhonemeError as e:
            raise TimelineFormatError(source, n, str(e)) from None
        if i + 1 < len(keys):  # the last key marks the end, as Rhubarb writes it
            rows.append((_frame_to_ms(frame - 1, fps), _frame_to_ms(keys[i + 1][0] - 1, fps), shape, n))
    return _contiguous(rows, _X, source, end=_frame_to_ms(keys[-1][0] - 1, fps))


def _format_dat(timeline: AnyTimeline, *, fps: float = 24.0, preston_blair: bool = False, **_) -> str:
    fps = _check_fps(fps)
    cues = _shapes_of(timeline)
    name = (lambda s: PRESTON_BLAIR[s]) if preston_blair else (lambda s: s.value)
    keys: list[tuple[int, MouthShape]] = []
    for c in cues:
        frame = 1 + _ms_to_frame(c.start, fps)
        if keys and keys[-1][0] == frame:
            keys[-1] = (frame, c.value)  # the earlier cue is under one frame long
        else:
            keys.append((frame, c.value))
    last = 1 + _ms_to_frame(cues.end, fps)
    if keys and last <= keys[-1][0]:
        last = keys[-1][0] + 1
    lines = ["MohoSwitch1"] + [f"{f} {name(s)}" for f, s in keys] + [f"{last} {name(_X)}"]
    return "\n".join(lines) + "\n"
