"""Timeline files: read and write Rhubarb, Moho, Papagayo and Praat TextGrid.

Formats (name: file, what it holds; all are read and written):

- ``tsv``: Rhubarb Lip Sync TSV (.tsv), mouth shapes A-H, X; the last line
  marks the end.
- ``xml``: Rhubarb Lip Sync XML (.xml), mouth shapes with start and end.
- ``json``: Rhubarb Lip Sync JSON (.json), the same as XML.
- ``dat``: Moho switch data (.dat, ``MohoSwitch1``), 1-based frame + shape,
  as Rhubarb letters or Preston Blair names (MBP, etc, AI ...).
- ``pgo``: Papagayo project (.pgo), voices/phrases/words/phonemes in
  frames, with Preston Blair shapes or ARPAbet phonemes.
- ``textgrid``: Praat TextGrid (.TextGrid), long or short text format, the
  "phones" tier of Montreal Forced Aligner output (ARPAbet or IPA labels).

Reading gives a ``ShapeTimeline`` (mouth shapes) or a ``PhonemeTimeline``;
both are gap-free from 0, gaps in a file being the idle mouth (X) or silence
(SIL).  Writing a ``PhonemeTimeline`` to a shape format converts it with
``mouth_cues`` first.  Times are milliseconds; files in seconds are parsed
as decimals (no float rounding), files in frames are converted at the
file's (or the given) frame rate and rounded to the nearest millisecond, and
written back to the nearest frame, so read -> write -> read is exact.

A malformed file raises ``TimelineFormatError`` whose message starts with
``file:line:``.

References
----------
.. [1] Rhubarb Lip Sync README, "Output formats" and ``DatExporter.cpp``,
   https://github.com/DanielSWolf/rhubarb-lip-sync
.. [2] Papagayo ``LipsyncDoc.py`` (Lost Marble; Papagayo-NG), the .pgo layout.
.. [3] P. Boersma and D. Weenink, Praat, "TextGrid file formats",
   https://www.fon.hum.uva.nl/praat/manual/TextGrid_file_formats.html
.. [4] Montreal Forced Aligner, output TextGrids (words and phones tiers).
"""

from __future__ import annotations

import bisect
import json
import os
import re
from decimal import ROUND_HALF_UP, Decimal, InvalidOperation
from pathlib import Path
from typing import Callable, Union
from xml.parsers import expat
from xml.sax.saxutils import escape

from .errors import TimelineFormatError, UnknownPhonemeError
from .phonemes import Phoneme, from_arpabet, from_ipa
from .shapes import PRESTON_BLAIR, MouthShape, ShapeTimeline, mouth_cues, shape_from_name
from .timeline import PhonemeTimeline, Timed

__all__ = [
    "TIMELINE_FORMATS",
    "detect_format",
    "read_timeline",
    "parse_timeline",
    "write_timeline",
    "format_timeline",
    "parse_json_expressions",
    "read_expressions_of",
]

AnyTimeline = Union[PhonemeTimeline, ShapeTimeline]

TIMELINE_FORMATS: tuple[str, ...] = ("tsv", "xml", "json", "dat", "pgo", "textgrid")
_BY_EXTENSION = {
    ".tsv": "tsv",
    ".xml": "xml",
    ".json": "json",
    ".dat": "dat",
    ".pgo": "pgo",
    ".textgrid": "textgrid",
}
_X = MouthShape.X


# --- helpers ---------------------------------------------------------------

def _seconds_to_ms(text: str | Decimal | int | float, source: str, line: int | None) -> int:
    try:
        d = text if isinstance(text, Decimal) else Decimal(str(text).strip())
    except InvalidOperation:
        raise TimelineFormatError(source, line, f"expected a time in seconds, got {str(text)!r}") from None
    if not d.is_finite() or d < 0:
        raise TimelineFormatError(source, line, f"time must be a finite number of seconds >= 0, got {text}")
    return int((d * 1000).to_integral_value(rounding=ROUND_HALF_UP))


def _ms_to_seconds(ms: int, decimals: int) -> str:
    s = f"{ms // 1000}.{ms % 1000:03d}"
    return s[: len(s) - (3 - decimals)] if decimals < 3 else s


def _decimals(times) -> int:
    # Rhubarb writes centiseconds; keep that look unless it would lose time.
    return 2 if all(t % 10 == 0 for t in times) else 3


def _frame_to_ms(frame: int, fps: float) -> int:
    return int((Decimal(frame) * 1000 / Decimal(str(fps))).to_integral_value(rounding=ROUND_HALF_UP))


def _ms_to_frame(ms: int, fps: float) -> int:
    return int((Decimal(ms) * Decimal(str(fps)) / 1000).to_integral_value(rounding=ROUND_HALF_UP))


def _check_fps(fps: float) -> float:
    if isinstance(fps, bool) or not (isinstance(fps, (int, float)) and 0 < fps <= 1000):
        raise ValueError(f"fps must be a number in (0, 1000], got {fps!r}")
    return fps


# Names that only exist as Preston Blair names (E is also a Rhubarb letter).
_PB_ONLY = {"mbp", "etc", "ai", "o", "u", "wq", "fv", "l", "rest"}
# Preston Blair names that are not ARPAbet (L and rest are in Papagayo's CMU set too).
_PB_NOT_ARPABET = {"mbp", "etc", "ai", "o", "u", "wq", "fv", "e"}


def _shape_parser(labels: list[str]) -> Callable[[str], MouthShape]:
    """Letters or Preston Blair names, decided once per file (E means different things)."""
    if any(lab.lower() in _PB_ONLY for lab in labels):
        pb = {v.lower(): k for k, v in PRESTON_BLAIR.items()} | {"wq": MouthShape.F}

        def parse(lab: str) -> MouthShape:
            try:
                return pb[lab.lower()]
            except KeyError:
                raise UnknownPhonemeError(
                    f"unknown Preston Blair mouth shape {lab!r}; expected one of "
                    "AI, E, etc, FV, L, MBP, O, rest, U, WQ"
                ) from None

        return parse
    return shape_from_name


def _contiguous(rows: list[tuple[int, int, object, int]], fill, source: str, end: int | None = None, cls=ShapeTimeline):
    """Rows (start, end, value, line) -> gap-free timeline from 0, errors naming the line."""
    out: list[Timed] = []
    pos = 0
    for s, e, v, line in rows:
        if e <= s:
            continue  # under a millisecond, or zero frames: nothing to show
        if s < pos:
            raise TimelineFormatError(source, line, f"cue at {s} ms overlaps the previous one, which ends at {pos} ms")
        if s > pos:
            out.append(Timed(pos, s, fill))
        out.append(Timed(s, e, v))
        pos = e
    if end is not None and end > pos:
        out.append(Timed(pos, end, fill))
    return cls(tuple(out))


def _shapes_of(timeline: AnyTimeline) -> ShapeTimeline:
    if isinstance(timeline, PhonemeTimeline):
        return mouth_cues(timeline)
    if isinstance(timeline, ShapeTimeline):
        return timeline.filled(_X, start=0, end=timeline.end)
    raise TypeError(f"expected a PhonemeTimeline or ShapeTimeline, got {type(timeline).__name__}")


def _lines(text: str) -> list[str]:
    return text.lstrip("\ufeff").splitlines()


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
    from .expression import expression_entries

    body = ",\n".join(f"    {e}" for e in expression_entries(expressions))
    return ',\n  "expressions": [\n' + body + "\n  ]"


def parse_json_expressions(text: str, source: str = "<string>"):
    """The ``expressions`` array of a JSON timeline as an ``ExpressionTrack`` (empty if it has none).

    Raises
    ------
    TimelineFormatError
        A malformed entry, naming ``source`` and its line.
    """
    from .expression import ExpressionTrack, expressions_from_entries

    try:
        doc = json.loads(text.lstrip("\ufeff"))
    except json.JSONDecodeError as e:
        raise TimelineFormatError(source, e.lineno, f"not valid JSON: {e.msg}") from None
    if not isinstance(doc, dict) or "expressions" not in doc:
        return ExpressionTrack()
    return expressions_from_entries(doc["expressions"], _json_cue_lines(text, "expressions"), source)


def read_expressions_of(path: str | os.PathLike, format: str | None = None):
    """The expression track that goes with a timeline file, empty if none.

    A JSON timeline holds it in its ``expressions`` array; any other format
    in the file beside it, ``NAME.expr.tsv`` for ``NAME.tsv`` / ``NAME.dat``
    ... (``facemap.speech.expression``).  A file that is itself an
    ``.expr.tsv`` has no other track.
    """
    from .expression import EXPR_SUFFIX, ExpressionTrack, read_expressions

    p = Path(path)
    if p.name.lower().endswith(EXPR_SUFFIX):
        return ExpressionTrack()
    try:
        fmt = format.lower() if format else detect_format(p, p.read_text(encoding="utf-8-sig", errors="replace"))
    except OSError:
        return ExpressionTrack()
    if fmt == "json":
        return parse_json_expressions(_decode(p.read_bytes()), p.name)
    side = p.with_name(p.stem + EXPR_SUFFIX)
    return read_expressions(side) if side.is_file() else ExpressionTrack()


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


# --- Papagayo ----------------------------------------------------------------

class _LineReader:
    def __init__(self, text: str, source: str) -> None:
        self.lines = _lines(text)
        while self.lines and not self.lines[-1].strip():
            self.lines.pop()
        self.i = 0
        self.source = source

    def next(self, what: str) -> tuple[str, int]:
        if self.i >= len(self.lines):
            raise TimelineFormatError(self.source, len(self.lines) + 1, f"file ends where {what} was expected")
        self.i += 1
        return self.lines[self.i - 1].strip(), self.i

    def int(self, what: str) -> tuple[int, int]:
        s, n = self.next(what)
        if not re.fullmatch(r"-?\d+", s):
            raise TimelineFormatError(self.source, n, f"expected {what} (an integer), got {s!r}")
        return int(s), n


def _parse_pgo(text: str, source: str, *, voice: int = 0, **_) -> AnyTimeline:
    r = _LineReader(text, source)
    head, n = r.next("the header")
    if not head.lower().startswith("lipsync version"):
        raise TimelineFormatError(source, n, f"expected the header 'lipsync version 1', got {head!r}")
    r.next("the sound file path")
    fps, n = r.int("the frame rate")
    if fps <= 0:
        raise TimelineFormatError(source, n, f"frame rate must be positive, got {fps}")
    duration, _n = r.int("the duration in frames")
    n_voices, n = r.int("the number of voices")
    if not 0 <= voice < n_voices:
        raise TimelineFormatError(source, n, f"voice {voice} asked for, but the file has {n_voices} voice(s)")
    # (frame, label, line) per phoneme, and each word's end frame (inclusive).
    words: list[tuple[list[tuple[int, str, int]], int, int]] = []
    for v in range(n_voices):
        r.next("the voice name")
        r.next("the voice text")
        n_phrases, _ = r.int("the number of phrases")
        for _p in range(n_phrases):
            r.next("the phrase text")
            r.int("the phrase start frame")
            r.int("the phrase end frame")
            n_words, _ = r.int("the number of words")
            for _w in range(n_words):
                s, wn = r.next("a word line")
                parts = s.split()
                if len(parts) < 4 or not all(re.fullmatch(r"-?\d+", x) for x in parts[-3:]):
                    raise TimelineFormatError(source, wn, f"expected 'word start end phoneme-count', got {s!r}")
                w_start, w_end, n_ph = (int(x) for x in parts[-3:])
                phs = []
                for _k in range(n_ph):
                    s, pn = r.next("a phoneme line")
                    pp = s.split()
                    if len(pp) != 2 or not re.fullmatch(r"-?\d+", pp[0]):
                        raise TimelineFormatError(source, pn, f"expected 'frame phoneme', got {s!r}")
                    if phs and int(pp[0]) < phs[-1][0]:
                        raise TimelineFormatError(source, pn, f"phoneme frame {pp[0]} is before the previous one")
                    phs.append((int(pp[0]), pp[1], pn))
                if v == voice:
                    words.append((phs, w_end, wn))
    labels = [lab for phs, _, _ in words for _, lab, _ in phs]
    # Preston Blair shapes if any name is one, else Papagayo-NG's ARPAbet set.
    if any(lab.lower() in _PB_NOT_ARPABET for lab in labels) or not labels:
        shape = _shape_parser(labels + ["rest"])
        conv, fill, cls = shape, _X, ShapeTimeline
    else:

        def conv(lab: str) -> Phoneme:
            return Phoneme.SIL if lab.lower() == "rest" else from_arpabet(lab)

        fill, cls = Phoneme.SIL, PhonemeTimeline
    rows = []
    for phs, w_end, _wn in words:
        for k, (frame, lab, pn) in enumerate(phs):
            stop = phs[k + 1][0] if k + 1 < len(phs) else w_end + 1  # end frame is inclusive
            try:
                value = conv(lab)
            except UnknownPhonemeError as e:
                raise TimelineFormatError(source, pn, str(e)) from None
            rows.append((_frame_to_ms(frame, fps), _frame_to_ms(stop, fps), value, pn))
    return _contiguous(rows, fill, source, end=_frame_to_ms(duration, fps), cls=cls)


def _format_pgo(timeline: AnyTimeline, *, fps: float = 24.0, sound_file: str = "", **_) -> str:
    fps = _check_fps(fps)
    if int(fps) != fps:
        raise ValueError(f"Papagayo stores whole frame rates; got fps={fps}")
    fps = int(fps)
    if isinstance(timeline, ShapeTimeline):
        tl = timeline.filled(_X, start=0, end=timeline.end)
        rest = lambda v: v is _X  # noqa: E731
        label = lambda v: PRESTON_BLAIR[v]  # noqa: E731
    elif isinstance(timeline, PhonemeTimeline):
        tl = timeline.filled(Phoneme.SIL, start=0, end=timeline.end)
        rest = lambda v: v.is_silence  # noqa: E731
        label = lambda v: v.value  # noqa: E731
    else:
        raise TypeError(f"expected a PhonemeTimeline or ShapeTimeline, got {type(timeline).__name__}")
    # Papagayo has words, we have runs of speech between rests: one word per run.
    runs: list[list[Timed]] = []
    for it in tl:
        if rest(it.value):
            if runs and runs[-1]:
                runs.append([])
            continue
        if not runs:
            runs.append([])
        runs[-1].append(it)
    runs = [r for r in runs if r]
    word_lines: list[str] = []
    bounds: list[tuple[int, int]] = []
    for k, run in enumerate(runs, 1):
        frames: list[tuple[int, str]] = []
        for it in run:
            f = _ms_to_frame(it.start, fps)
            if frames and frames[-1][0] == f:
                frames[-1] = (f, label(it.value))  # the earlier one lasts under a frame
            else:
                frames.append((f, label(it.value)))
        w_start = frames[0][0]
        w_end = max(_ms_to_frame(run[-1].end, fps) - 1, frames[-1][0])
        bounds.append((w_start, w_end))
        word_lines.append(f"\t\t\tw{k} {w_start} {w_end} {len(frames)}")
        word_lines += [f"\t\t\t\t{f} {lab}" for f, lab in frames]
    text = " ".join(f"w{k}" for k in range(1, len(runs) + 1))
    duration = max(_ms_to_frame(tl.end, fps), bounds[-1][1] + 1 if bounds else 0)
    out = ["lipsync version 1", sound_file, str(fps), str(duration), "1", "\tVoice 1", f"\t{text}"]
    if runs:
        out += ["\t1", f"\t\t{text}", f"\t\t{bounds[0][0]}", f"\t\t{bounds[-1][1]}", f"\t\t{len(runs)}"]
        out += word_lines
    else:
        out += ["\t0"]
    return "\n".join(out) + "\n"


# --- Praat TextGrid ----------------------------------------------------------

_TG_TOKEN = re.compile(
    r'(?P<str>"(?:[^"]|"")*")'
    r"|(?P<flag><[A-Za-z]+>)"
    r"|(?P<index>\[[^\]\n]*\])"
    r"|(?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
    # A label word is followed by more label (=, :, [1], a word, or a flag as
    # in "tiers? <exists>"); a bare word before the line ends is a bad value.
    r"|(?P<word>[A-Za-z_][A-Za-z_0-9]*\??(?![A-Za-z_0-9?])(?=[ \t]*(?:[=:\[<]|[A-Za-z_])))"
    r"|(?P<badword>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<punct>[=:])"
    r"|(?P<comment>!.*)"
    r"|(?P<space>\s+)"
    r"|(?P<bad>.)",
)


def _tg_tokens(text: str, source: str) -> list[tuple[str, str, int]]:
    """(kind, value, line) tokens; long and short TextGrids give the same stream.

    In the long format every value is preceded by a label (``xmin =``,
    ``intervals [3]:``); Praat itself reads by skipping such text to the next
    number, string or flag, and so does this.
    """
    nl = [m.start() for m in re.finditer("\n", text)]
    out = []
    for m in _TG_TOKEN.finditer(text):
        kind = m.lastgroup
        if kind in ("index", "word", "punct", "comment", "space"):
            continue
        line = bisect.bisect_right(nl, m.start()) + 1
        if kind == "bad":
            raise TimelineFormatError(source, line, f"unexpected character {m.group()!r}")
        if kind == "badword":
            raise TimelineFormatError(source, line, f"unexpected text {m.group()!r} where a value belongs")
        val = m.group()
        if kind == "str":
            val = val[1:-1].replace('""', '"')
        out.append((kind, val, line))
    return out


class _TokenReader:
    def __init__(self, tokens, source):
        self.t, self.i, self.source = tokens, 0, source

    def take(self, kind: str, what: str):
        if self.i >= len(self.t):
            last = self.t[-1][2] if self.t else 1
            raise TimelineFormatError(self.source, last, f"file ends where {what} was expected")
        k, v, line = self.t[self.i]
        if k != kind:
            shown = f'"{v}"' if k == "str" else v
            raise TimelineFormatError(self.source, line, f"expected {what}, got {shown}")
        self.i += 1
        return v, line

    def num(self, what):
        v, line = self.take("num", what)
        return Decimal(v), line

    def int(self, what):
        v, line = self.take("num", what)
        if not re.fullmatch(r"\d+", v):
            raise TimelineFormatError(self.source, line, f"expected {what} (a count), got {v}")
        return int(v), line


def _tg_phonemes(label: str) -> tuple[Phoneme, ...]:
    try:
        return (from_arpabet(label),)
    except UnknownPhonemeError:
        pass
    phs = from_ipa(label)  # MFA's IPA acoustic models label phones in IPA
    if not phs:
        raise UnknownPhonemeError(f"unknown phone label {label!r}")
    return phs


def _parse_textgrid(text: str, source: str, *, tier: str = "phones", **_) -> PhonemeTimeline:
    r = _TokenReader(_tg_tokens(text.lstrip("\ufeff"), source), source)
    ftype, line = r.take("str", 'File type = "ooTextFile"')
    if ftype != "ooTextFile":
        raise TimelineFormatError(source, line, f'expected File type = "ooTextFile", got "{ftype}"')
    oclass, line = r.take("str", 'Object class = "TextGrid"')
    if oclass != "TextGrid":
        raise TimelineFormatError(source, line, f'expected Object class = "TextGrid", got "{oclass}"')
    r.num("xmin")
    xmax, _ = r.num("xmax")
    flag, line = r.take("flag", "tiers? <exists>")
    n_tiers = 0
    if flag == "<exists>":
        n_tiers, _ = r.int("the number of tiers")
    found = None
    names = []
    for _k in range(n_tiers):
        cls, cline = r.take("str", 'a tier class ("IntervalTier" or "TextTier")')
        name, _ = r.take("str", "a tier name")
        r.num("tier xmin")
        r.num("tier xmax")
        count, _ = r.int("the number of intervals or points")
        names.append(name)
        if cls == "IntervalTier":
            rows = []
            for _j in range(count):
                a, aline = r.num("interval xmin")
                b, _ = r.num("interval xmax")
                lab, lline = r.take("str", "interval text")
                rows.append((a, b, lab, aline, lline))
            want = tier.lower()
            if found is None and (name.lower() == want or name.lower().endswith(" - " + want)):
                found = rows
        elif cls in ("TextTier", "PointTier"):
            for _j in range(count):
                r.num("point time")
                r.take("str", "point mark")
        else:
            raise TimelineFormatError(source, cline, f'unknown tier class "{cls}"')
    if found is None:
        raise TimelineFormatError(
            source, None, f"no interval tier named {tier!r}; tiers: {', '.join(repr(n) for n in names) or 'none'}"
        )
    out_rows = []
    for a, b, lab, aline, lline in found:
        s, e = _seconds_to_ms(a, source, aline), _seconds_to_ms(b, source, aline)
        if e < s:
            raise TimelineFormatError(source, aline, f"interval ends ({b} s) before it starts ({a} s)")
        try:
            phs = _tg_phonemes(lab)
        except UnknownPhonemeError as err:
            raise TimelineFormatError(source, lline, str(err)) from None
        cuts = [s + (e - s) * k // len(phs) for k in range(len(phs) + 1)]
        out_rows += [(cuts[k], cuts[k + 1], ph, aline) for k, ph in enumerate(phs)]
    return _contiguous(out_rows, Phoneme.SIL, source, end=_seconds_to_ms(xmax, source, None), cls=PhonemeTimeline)


def _tg_label(p: Phoneme) -> str:
    return "" if p is Phoneme.SIL else "sp" if p is Phoneme.SP else p.value


def _format_textgrid(timeline: AnyTimeline, *, tier: str = "phones", **_) -> str:
    if not isinstance(timeline, PhonemeTimeline):
        raise TypeError(f"a TextGrid holds phonemes; got a {type(timeline).__name__}")
    tl = timeline.filled(Phoneme.SIL, start=0, end=timeline.end)
    end = _ms_to_seconds(tl.end, 3)
    out = [
        'File type = "ooTextFile"',
        'Object class = "TextGrid"',
        "",
        "xmin = 0 ",
        f"xmax = {end} ",
        "tiers? <exists> ",
        "size = 1 ",
        "item []: ",
        "    item [1]:",
        '        class = "IntervalTier" ',
        f'        name = "{tier}" ',
        "        xmin = 0 ",
        f"        xmax = {end} ",
        f"        intervals: size = {len(tl)} ",
    ]
    for k, it in enumerate(tl, 1):
        out += [
            f"        intervals [{k}]:",
            f"            xmin = {_ms_to_seconds(it.start, 3)} ",
            f"            xmax = {_ms_to_seconds(it.end, 3)} ",
            f'            text = "{_tg_label(it.value)}" ',
        ]
    return "\n".join(out) + "\n"


# --- dispatch ----------------------------------------------------------------

_PARSERS = {
    "tsv": _parse_tsv,
    "xml": _parse_xml,
    "json": _parse_json,
    "dat": _parse_dat,
    "pgo": _parse_pgo,
    "textgrid": _parse_textgrid,
}
_FORMATTERS = {
    "tsv": _format_tsv,
    "xml": _format_xml,
    "json": _format_json,
    "dat": _format_dat,
    "pgo": _format_pgo,
    "textgrid": _format_textgrid,
}


def _sniff(text: str) -> str | None:
    head = text.lstrip("\ufeff \t\r\n")[:200]
    if head.startswith("MohoSwitch1"):
        return "dat"
    if head.lower().startswith("lipsync version"):
        return "pgo"
    if re.match(r'File type\s*=\s*"ooTextFile"|"ooTextFile"', head):
        return "textgrid"
    if head.startswith("<"):
        return "xml"
    if head.startswith("{"):
        return "json"
    if re.match(r"[0-9.]+\s+\S+\s*(\n|$)", head):
        return "tsv"
    return None


def detect_format(path: str | os.PathLike, text: str | None = None) -> str:
    """The timeline format of a file, from its extension or else its content.

    Parameters
    ----------
    path : str or path-like
        A known extension (.tsv .xml .json .dat .pgo .TextGrid) decides.
    text : str, optional
        The file's content, sniffed when the extension is unknown (.txt,
        none): the ``MohoSwitch1`` / ``lipsync version`` / ``ooTextFile``
        headers, ``<`` for XML, ``{`` for JSON, ``time<TAB>shape`` for TSV.

    Raises
    ------
    TimelineFormatError
        If neither tells.
    """
    ext = Path(path).suffix.lower()
    if ext in _BY_EXTENSION:
        return _BY_EXTENSION[ext]
    fmt = _sniff(text) if text is not None else None
    if fmt is None:
        raise TimelineFormatError(
            str(path), None, f"unknown timeline format; expected one of {', '.join(TIMELINE_FORMATS)}"
        )
    return fmt


def _decode(data: bytes) -> str:
    # Praat writes UTF-16 TextGrids when a label needs it.
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        return data.decode("utf-16")
    return data.decode("utf-8-sig")


def parse_timeline(
    text: str,
    format: str,
    *,
    source: str = "<string>",
    fps: float = 24.0,
    tier: str = "phones",
    voice: int = 0,
) -> AnyTimeline:
    """Parse timeline text in a named format (see the module table).

    Parameters
    ----------
    text : str
    format : str
        One of ``TIMELINE_FORMATS``.
    source : str
        Name used in error messages.
    fps : float
        Frame rate of a Moho ``.dat`` (Papagayo files carry their own).
    tier : str
        TextGrid tier to read (``"phones"``; MFA's ``"speaker - phones"``
        also matches).
    voice : int
        Papagayo voice to read (0-based).

    Returns
    -------
    ShapeTimeline or PhonemeTimeline

    Raises
    ------
    TimelineFormatError
        On malformed text, naming ``source`` and the line.
    """
    fmt = format.lower()
    if fmt not in _PARSERS:
        raise ValueError(f"unknown format {format!r}; expected one of {', '.join(TIMELINE_FORMATS)}")
    return _PARSERS[fmt](text, source, fps=fps, tier=tier, voice=voice)


def read_timeline(
    path: str | os.PathLike,
    *,
    format: str | None = None,
    fps: float = 24.0,
    tier: str = "phones",
    voice: int = 0,
) -> AnyTimeline:
    """Read a timeline file; the format comes from ``format``, the extension or the content.

    See ``parse_timeline`` for the parameters.  Error messages name the file
    by its base name and the line, e.g. ``cues.tsv:3: expected 'time<TAB>shape'``.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise TimelineFormatError(p.name, None, f"cannot read the file: {e.strerror or e}") from None
    try:
        text = _decode(data)
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise TimelineFormatError(p.name, line, "not UTF-8 text") from None
    fmt = format.lower() if format else detect_format(p, text)
    return parse_timeline(text, fmt, source=p.name, fps=fps, tier=tier, voice=voice)


def format_timeline(
    timeline: AnyTimeline,
    format: str,
    *,
    fps: float = 24.0,
    preston_blair: bool = False,
    sound_file: str = "",
    tier: str = "phones",
    expressions=None,
) -> str:
    """Render a timeline as text in a named format.

    Parameters
    ----------
    timeline : PhonemeTimeline or ShapeTimeline
        Phonemes are turned into mouth cues for the shape formats.
    format : str
        One of ``TIMELINE_FORMATS``.
    fps : float
        Frame rate of ``dat`` and ``pgo`` output (whole for ``pgo``).
    preston_blair : bool
        ``dat``: write Preston Blair names (MBP, etc, AI ...) instead of
        letters, as Rhubarb's ``--datUsePrestonBlair``.
    sound_file : str
        Audio path recorded in ``xml``/``json`` metadata and ``pgo``.
    tier : str
        TextGrid tier name.
    expressions : ExpressionTrack, optional
        ``json``: written as its ``expressions`` array (after ``mouthCues``;
        nothing is added when empty, so the file stays plain Rhubarb JSON).
        The other formats have no place for it: write it beside them with
        ``facemap.speech.expression.write_expressions``.
    """
    fmt = format.lower()
    if fmt not in _FORMATTERS:
        raise ValueError(f"unknown format {format!r}; expected one of {', '.join(TIMELINE_FORMATS)}")
    if expressions and fmt != "json":
        raise ValueError(f"a {fmt} timeline has no place for expressions; write them to a {'.expr.tsv'} beside it")
    extra = {"expressions": expressions} if fmt == "json" else {}
    return _FORMATTERS[fmt](timeline, fps=fps, preston_blair=preston_blair, sound_file=sound_file, tier=tier,
                            **extra)


def write_timeline(
    path: str | os.PathLike,
    timeline: AnyTimeline,
    *,
    format: str | None = None,
    fps: float = 24.0,
    preston_blair: bool = False,
    sound_file: str = "",
    tier: str = "phones",
) -> None:
    """Write a timeline file; the format comes from ``format`` or the extension.

    See ``format_timeline`` for the parameters.
    """
    p = Path(path)
    fmt = format.lower() if format else _BY_EXTENSION.get(p.suffix.lower())
    if fmt is None:
        raise ValueError(f"cannot tell the format from {p.name!r}; pass format= one of {', '.join(TIMELINE_FORMATS)}")
    text = format_timeline(timeline, fmt, fps=fps, preston_blair=preston_blair, sound_file=sound_file, tier=tier)
    p.write_text(text, encoding="utf-8")
