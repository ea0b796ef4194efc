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

import os
import re
from pathlib import Path

from ..errors import TimelineFormatError
from ._common import AnyTimeline
from .rhubarb_tsv import _parse_tsv, _format_tsv
from .rhubarb_xml import _parse_xml, _format_xml
from .rhubarb_json import _parse_json, _format_json, parse_json_expressions
from .moho import _parse_dat, _format_dat
from .papagayo import _parse_pgo, _format_pgo
from .textgrid import _parse_textgrid, _format_textgrid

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


TIMELINE_FORMATS: tuple[str, ...] = ("tsv", "xml", "json", "dat", "pgo", "textgrid")
_BY_EXTENSION = {
    ".tsv": "tsv",
    ".xml": "xml",
    ".json": "json",
    ".dat": "dat",
    ".pgo": "pgo",
    ".textgrid": "textgrid",
}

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


def read_expressions_of(path: str | os.PathLike, format: str | None = None):
    """The expression track that goes with a timeline file, empty if none.

    A JSON timeline holds it in its ``expressions`` array; any other format
    in the file beside it, ``NAME.expr.tsv`` for ``NAME.tsv`` / ``NAME.dat``
    ... (``facemap.speech.expression``).  A file that is itself an
    ``.expr.tsv`` has no other track.
    """
    from ..expression import EXPR_SUFFIX, ExpressionTrack, read_expressions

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
