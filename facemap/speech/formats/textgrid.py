"""Praat TextGrid (.TextGrid): interval tiers of phonemes."""

from __future__ import annotations

import bisect
import re
from decimal import Decimal

from ..errors import TimelineFormatError, UnknownPhonemeError
from ..phonemes import Phoneme, from_arpabet, from_ipa
from ..timeline import PhonemeTimeline
from ._common import AnyTimeline, _seconds_to_ms, _ms_to_seconds, _contiguous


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
