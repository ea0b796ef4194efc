"""Rhubarb Lip Sync TSV (.tsv): mouth shapes A-H, X."""

from __future__ import annotations


from ..errors import TimelineFormatError, UnknownPhonemeError
from ..shapes import ShapeTimeline
from ._common import AnyTimeline, _X, _seconds_to_ms, _ms_to_seconds, _decimals, _shape_parser, _contiguous, _shapes_of, _lines


# --- Rhubarb TSV -------------------------------------------------------------

def _parse_tsv(text: str, source: str, **_) -> ShapeTimeline:
    cues: list[tuple[int, str, int]] = []
    for n, raw in enumerate(_lines(text), 1):
        if not raw.strip():
            continue
        parts = raw.strip().split("\t") if "\t" in raw else raw.split()
        if len(parts) != 2:
            raise TimelineFormatError(source, n, f"expected 'time<TAB>shape', got {raw.strip()!r}")
        t = _seconds_to_ms(parts[0], source, n)
        if cues and t < cues[-1][0]:
            raise TimelineFormatError(source, n, f"time {parts[0]} s is before the previous line's")
        cues.append((t, parts[1].strip(), n))
    if not cues:
        raise TimelineFormatError(source, 1, "no mouth cues: expected lines of 'time<TAB>shape'")
    parse = _shape_parser([c[1] for c in cues])
    rows = []
    for i, (t, lab, n) in enumerate(cues):
        try:
            shape = parse(lab)
        except UnknownPhonemeError as e:
            raise TimelineFormatError(source, n, str(e)) from None
        if i + 1 < len(cues):  # the last line only marks the end (Rhubarb writes X there)
            rows.append((t, cues[i + 1][0], shape, n))
    return _contiguous(rows, _X, source, end=cues[-1][0])


def _format_tsv(timeline: AnyTimeline, **_) -> str:
    cues = _shapes_of(timeline)
    d = _decimals([c.start for c in cues] + [cues.end])
    lines = [f"{_ms_to_seconds(c.start, d)}\t{c.value.value}" for c in cues]
    lines.append(f"{_ms_to_seconds(cues.end, d)}\tX")
    return "\n".join(lines) + "\n"
