"""Rhubarb Lip Sync XML (.xml): mouth cues."""

from __future__ import annotations

from xml.parsers import expat
from xml.sax.saxutils import escape

from ..errors import TimelineFormatError, UnknownPhonemeError
from ..shapes import ShapeTimeline
from ._common import AnyTimeline, _X, _seconds_to_ms, _ms_to_seconds, _decimals, _shape_parser, _contiguous, _shapes_of


# --- Rhubarb XML -------------------------------------------------------------

def _parse_xml(text: str, source: str, **_) -> ShapeTimeline:
    stack: list[str] = []
    cues: list[tuple[dict, int, list[str]]] = []
    seen_root: list[str] = []
    parser = expat.ParserCreate()

    def start(name, attrs):
        if not stack:
            seen_root.append(name)
            if name != "rhubarbResult":
                raise TimelineFormatError(source, parser.CurrentLineNumber, f"expected <rhubarbResult>, got <{name}>")
        if name == "mouthCue":
            if stack[-1:] != ["mouthCues"]:
                raise TimelineFormatError(source, parser.CurrentLineNumber, "<mouthCue> outside <mouthCues>")
            cues.append((dict(attrs), parser.CurrentLineNumber, []))
        stack.append(name)

    def end(name):
        stack.pop()

    def chars(data):
        if stack and stack[-1] == "mouthCue":
            cues[-1][2].append(data)

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(text.lstrip("\ufeff"), True)
    except expat.ExpatError as e:
        raise TimelineFormatError(source, e.lineno, f"not well-formed XML: {expat.ErrorString(e.code)}") from None
    if not seen_root:
        raise TimelineFormatError(source, 1, "no <rhubarbResult> element")
    parse = _shape_parser(["".join(c[2]).strip() for c in cues])
    rows = []
    for attrs, n, chunks in cues:
        if "start" not in attrs or "end" not in attrs:
            raise TimelineFormatError(source, n, "<mouthCue> needs start and end attributes")
        s = _seconds_to_ms(attrs["start"], source, n)
        e = _seconds_to_ms(attrs["end"], source, n)
        if e < s:
            raise TimelineFormatError(source, n, f"cue ends ({attrs['end']} s) before it starts ({attrs['start']} s)")
        try:
            rows.append((s, e, parse("".join(chunks).strip()), n))
        except UnknownPhonemeError as err:
            raise TimelineFormatError(source, n, str(err)) from None
    return _contiguous(rows, _X, source)


def _format_xml(timeline: AnyTimeline, *, sound_file: str = "", **_) -> str:
    cues = _shapes_of(timeline)
    d = _decimals([c.start for c in cues] + [cues.end])
    out = [
        '<?xml version="1.0" encoding="utf-8"?>',
        "<rhubarbResult>",
        "  <metadata>",
        f"    <soundFile>{escape(sound_file)}</soundFile>",
        f"    <duration>{_ms_to_seconds(cues.end, d)}</duration>",
        "  </metadata>",
        "  <mouthCues>",
    ]
    out += [
        f'    <mouthCue start="{_ms_to_seconds(c.start, d)}" end="{_ms_to_seconds(c.end, d)}">{c.value.value}</mouthCue>'
        for c in cues
    ]
    out += ["  </mouthCues>", "</rhubarbResult>"]
    return "\n".join(out) + "\n"
