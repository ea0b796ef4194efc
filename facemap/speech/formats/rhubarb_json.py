"""Rhubarb Lip Sync JSON (.json): mouth cues, and facemap's expressions beside them."""

from __future__ import annotations

import json
from decimal import Decimal

from ..errors import TimelineFormatError, UnknownPhonemeError
from ..shapes import ShapeTimeline
from ._common import AnyTimeline, _X, _seconds_to_ms, _ms_to_seconds, _decimals, _shape_parser, _contiguous, _shapes_of


# --- Rhubarb JSON ------------------------------------------------------------

def _json_cue_lines(text: str, key: str | None = None) -> list[int]:
    """Line of each object directly inside an array inside the top object (the cues).

    With ``key``, only the objects of the top object's array of that name.
    """
    lines: list[int] = []
    stack: list[str] = []
    line = 1
    in_str = esc = False
    buf: list[str] = []
    last = None  # the last string at the top level: the key of the array that follows
    array_key = None
    for ch in text:
        if ch == "\n":
            line += 1
        if in_str:
            if esc:
                esc = False
                buf.append(ch)
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
                if len(stack) == 1:
                    last = "".join(buf)
            else:
                buf.append(ch)
        elif ch == '"':
            in_str = True
            buf = []
        elif ch in "[{":
            if ch == "[" and len(stack) == 1:
                array_key = last
            if ch == "{" and len(stack) == 2 and stack[-1] == "[" and (key is None or array_key == key):
                lines.append(line)
            stack.append(ch)
        elif ch in "]}" and stack:
            stack.pop()
    return lines


def _parse_json(text: str, source: str, **_) -> ShapeTimeline:
    try:
        doc = json.loads(text.lstrip("\ufeff"), parse_float=Decimal)
    except json.JSONDecodeError as e:
        raise TimelineFormatError(source, e.lineno, f"not valid JSON: {e.msg}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("mouthCues"), list):
        raise TimelineFormatError(source, 1, 'expected an object with a "mouthCues" array')
    cue_lines = _json_cue_lines(text, "mouthCues")
    items = doc["mouthCues"]
    labels = [str(c.get("value", "")) for c in items if isinstance(c, dict)]
    parse = _shape_parser(labels)
    rows = []
    for i, c in enumerate(items):
        n = cue_lines[i] if i < len(cue_lines) else None
        if not isinstance(c, dict) or not {"start", "end", "value"} <= c.keys():
            raise TimelineFormatError(source, n, 'each mouth cue needs "start", "end" and "value"')
        if isinstance(c["start"], bool) or isinstance(c["end"], bool) or not isinstance(c["value"], str):
            raise TimelineFormatError(source, n, "start and end must be numbers, value a string")
        s = _seconds_to_ms(c["start"], source, n)
        e = _seconds_to_ms(c["end"], source, n)
        if e < s:
            raise TimelineFormatError(source, n, f"cue ends ({c['end']} s) before it starts ({c['start']} s)")
        try:
            rows.append((s, e, parse(c["value"]), n))
        except UnknownPhonemeError as err:
            raise TimelineFormatError(source, n, str(err)) from None
    return _contiguous(rows, _X, source)


def _format_json(timeline: AnyTimeline, *, sound_file: str = "", expressions=None, **_) -> str:
    cues = _shapes_of(timeline)
    d = _decimals([c.start for c in cues] + [cues.end])
    # Written by hand to keep Rhubarb's layout and its fixed decimals (0.00).
    body = ",\n".join(
        f'    {{ "start": {_ms_to_seconds(c.start, d)}, "end": {_ms_to_seconds(c.end, d)}, "value": "{c.value.value}" }}'
        for c in cues
    )
    return (
        "{\n"
        '  "metadata": {\n'
        f'    "soundFile": {json.dumps(sound_file)},\n'
        f'    "duration": {_ms_to_seconds(cues.end, d)}\n'
        "  },\n"
        '  "mouthCues": [\n'
        f"{body}\n"
        "  ]" + _json_expressions(expressions) + "\n"
        "}\n"
    )


def _json_expressions(expressions) -> str:
    """``,\n  "expressions": [...]`` for a non-empty expression track, else nothing (plain Rhubarb)."""
    if not expressions:
        return ""
    from ..expression import expression_entries

    body = ",\n".join(f"    {e}" for e in expression_entries(expressions))
    return ',\n  "expressions": [\n' + body + "\n  ]"


def parse_json_expressions(text: str, source: str = "<string>"):
    """The ``expressions`` array of a JSON timeline as an ``ExpressionTrack`` (empty if it has none).

    Raises
    ------
    TimelineFormatError
        A malformed entry, naming ``source`` and its line.
    """
    from ..expression import ExpressionTrack, expressions_from_entries

    try:
        doc = json.loads(text.lstrip("\ufeff"))
    except json.JSONDecodeError as e:
        raise TimelineFormatError(source, e.lineno, f"not valid JSON: {e.msg}") from None
    if not isinstance(doc, dict) or "expressions" not in doc:
        return ExpressionTrack()
    return expressions_from_entries(doc["expressions"], _json_cue_lines(text, "expressions"), source)
