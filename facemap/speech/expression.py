"""Expression tracks: timed targets of the expression and gaze controls, and the pass that ramps to them.

An ``ExpressionTrack`` is a sorted list of ``ExpressionEvent(time, control,
value)``: at ``time`` (integer ms) ``control`` starts to move from wherever
it is to ``value``, over the ramp time (a raised cosine, so it starts and
arrives with zero speed), and then holds there until the next event for that
control.  A new event during a ramp starts from the value reached, so
nothing jumps.  Inline tags give such events (``facemap.speech.tags``,
``speak``); timeline files carry them (the JSON timeline's ``expressions``
array, the ``.expr.tsv`` file below); ``add_expressions`` writes them into a
control track.

The TSV file (``NAME.expr.tsv``)::

    # facemap expressions 1
    time_ms	control	value
    0	smile	1
    1772	smile	0
    1772	gaze_x	-0.6

One event a line: integer milliseconds, a control of
``EXPRESSION_CONTROLS``, a value within that control's range
(``facemap.rig.control``), separated by tabs (or spaces); times never
decrease; ``#`` lines and blank lines are ignored; the header line is
optional.  A malformed line raises ``TimelineFormatError`` naming the file and
the line.

References
----------
.. [1] K. Waters, "A muscle model for animating three-dimensional facial
   expression", SIGGRAPH 1987 (the controls these events drive).
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from facemap.rig.control import CONTROLS

from .errors import TimelineFormatError
from .tags import EXPRESSION_CONTROLS, TaggedText, parse_tags
from .track import ControlTrack

__all__ = ["ExpressionEvent", "ExpressionTrack", "expression_curves", "add_expressions", "DEFAULT_RAMP",
           "tag_events", "Said", "speak", "format_expressions", "parse_expressions", "read_expressions",
           "write_expressions", "EXPR_SUFFIX", "expression_entries", "expressions_from_entries", "mark_times"]

#: Default time an expression takes to reach its target, ms (``--expression-ramp``).
DEFAULT_RAMP = 250
#: Suffix of the expression TSV beside a timeline file (``cues.tsv`` -> ``cues.expr.tsv``).
EXPR_SUFFIX = ".expr.tsv"
_HEADER = "# facemap expressions 1"
_MAX_RAMP = 10_000


@dataclass(frozen=True)
class ExpressionEvent:
    """At ``time`` ms, ``control`` starts ramping to ``value``.

    Attributes
    ----------
    time : int
        Milliseconds, >= 0.
    control : str
        One of ``EXPRESSION_CONTROLS``.
    value : float
        Target, within the control's range.
    """

    time: int
    control: str
    value: float

    def __post_init__(self) -> None:
        if isinstance(self.time, bool) or not isinstance(self.time, numbers.Integral) or self.time < 0:
            raise ValueError(f"time must be a whole number of milliseconds >= 0, got {self.time!r}")
        if self.control not in EXPRESSION_CONTROLS:
            raise ValueError(f"unknown expression control {self.control!r}; expected one of "
                             f"{', '.join(EXPRESSION_CONTROLS)}")
        v = float(self.value)
        _, lo, hi = CONTROLS[self.control]
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"{self.control} must be {lo:g} to {hi:g}, got {self.value!r}")
        object.__setattr__(self, "time", int(self.time))
        object.__setattr__(self, "value", v)


@dataclass(frozen=True)
class ExpressionTrack:
    """Expression events in time order (events at one time keep their order).

    Attributes
    ----------
    events : tuple of ExpressionEvent
    """

    events: tuple[ExpressionEvent, ...] = ()

    def __post_init__(self) -> None:
        ev = tuple(self.events)
        for i, e in enumerate(ev):
            if not isinstance(e, ExpressionEvent):
                raise ValueError(f"event {i} is not an ExpressionEvent: {e!r}")
            if i and e.time < ev[i - 1].time:
                raise ValueError(f"event {i} at {e.time} ms is before the previous one ({ev[i - 1].time} ms)")
        object.__setattr__(self, "events", ev)

    def __len__(self) -> int:
        return len(self.events)

    def __iter__(self):
        return iter(self.events)

    def __bool__(self) -> bool:
        return bool(self.events)

    @classmethod
    def from_tuples(cls, rows: Iterable[tuple[int, str, float]]) -> "ExpressionTrack":
        return cls(tuple(ExpressionEvent(t, c, v) for t, c, v in rows))

    def shifted(self, dt: int) -> "ExpressionTrack":
        """Every event ``dt`` ms later."""
        return ExpressionTrack(tuple(ExpressionEvent(e.time + int(dt), e.control, e.value) for e in self.events))

    @property
    def controls(self) -> tuple[str, ...]:
        """The controls named, in ``EXPRESSION_CONTROLS`` order."""
        named = {e.control for e in self.events}
        return tuple(c for c in EXPRESSION_CONTROLS if c in named)


def _ease(u: np.ndarray) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(u, 0.0, 1.0))


def _check_ramp(ramp: int) -> int:
    if isinstance(ramp, bool) or not isinstance(ramp, numbers.Integral) or not 0 <= ramp <= _MAX_RAMP:
        raise ValueError(f"expression ramp must be 0-{_MAX_RAMP} ms, got {ramp!r}")
    return int(ramp)


def expression_curves(times: np.ndarray, track: ExpressionTrack, *, ramp: int = DEFAULT_RAMP) -> dict[str, np.ndarray]:
    """Each named control's value over ``times`` (rest before its first event).

    Parameters
    ----------
    times : array_like of shape (F,)
        Milliseconds, increasing.
    track : ExpressionTrack
    ramp : int
        Milliseconds from an event to its target (0: a step).

    Returns
    -------
    dict of str to ndarray of shape (F,), float32
        Only the controls the track names; each starts at its neutral value.
    """
    ramp = _check_ramp(ramp)
    t = np.asarray(times, dtype=np.float64)
    out: dict[str, np.ndarray] = {}
    for c in track.controls:
        v = np.full(t.shape, CONTROLS[c][0], dtype=np.float64)
        evs = [e for e in track.events if e.control == c]
        cur = CONTROLS[c][0]  # value at the start of the current segment
        prev_t, prev_from, prev_to = None, cur, cur
        for k, e in enumerate(evs):
            if prev_t is not None:  # value reached by the previous ramp when this one starts
                cur = prev_from + (prev_to - prev_from) * float(_ease((e.time - prev_t) / ramp if ramp else 1.0))
            end = evs[k + 1].time if k + 1 < len(evs) else math.inf
            sel = (t >= e.time) & (t < end)
            u = (t[sel] - e.time) / ramp if ramp else np.ones(int(sel.sum()))
            v[sel] = cur + (e.value - cur) * _ease(u)
            prev_t, prev_from, prev_to = e.time, cur, e.value
        out[c] = v.astype(np.float32)
    return out


def add_expressions(track: ControlTrack, expressions: ExpressionTrack, *, ramp: int = DEFAULT_RAMP) -> ControlTrack:
    """Add the expression curves to ``track``'s columns (then clip to the controls' ranges).

    Expressions add to what is there (a smile on top of the speech's lip
    shapes, a ``[look left]`` on top of the idle gaze).  An empty track
    returns ``track`` itself.
    """
    if not expressions:
        return track
    curves = expression_curves(track.times, expressions, ramp=ramp)
    return track.with_columns(**{c: track.column(c) + v - CONTROLS[c][0] for c, v in curves.items()})


# --------------------------------------------------------------- tags + TTS


def tag_events(tagged: TaggedText, times: Sequence[int]) -> ExpressionTrack:
    """Expression events of ``tagged``'s tags, tag ``k`` at ``times[k]`` ms."""
    if len(times) != len(tagged.tags):
        raise ValueError(f"{len(tagged.tags)} tags but {len(times)} times")
    rows = []
    last = 0
    target = {c: CONTROLS[c][0] for c in EXPRESSION_CONTROLS}
    for tag, t in zip(tagged.tags, times):
        last = max(last, int(t))  # marks come in text order; never let rounding reorder them
        for c, v in tag.settings:
            if v != target[c]:  # an event that changes nothing is left out
                rows.append((last, c, v))
                target[c] = v
    return ExpressionTrack.from_tuples(rows)


@dataclass(frozen=True, eq=False)
class Said:
    """A tagged text spoken: the speech, its expression events and what espeak-ng reported.

    Attributes
    ----------
    speech : Speech
    expressions : ExpressionTrack
        Each tag's events at its mark's time (ms from the first sample).
    tagged : TaggedText
    synthesis : Synthesis
        Marks (one per tag, named ``t0``, ``t1`` ...), words, stress.
    """

    speech: object
    expressions: ExpressionTrack
    tagged: TaggedText
    synthesis: object


def speak(text: str, *, voice: str = "en-us", rate: int = 175, pitch: int | None = None) -> Said:
    """Say ``text`` with its inline tags taken out and timed by SSML marks.

    Parameters
    ----------
    text : str
        What to say, with tags (``facemap.speech.tags``).
    voice, rate, pitch
        As for ``synthesize``.

    Returns
    -------
    Said
        Without tags, the speech is exactly ``synthesize(text)``'s.

    Raises
    ------
    TagError
        An unknown or malformed tag (before anything is synthesised).
    TextError
        Nothing to say once the tags are out.
    """
    from .errors import TextError
    from .tts import check_speakable, synthesize_detail

    tagged = parse_tags(text)
    if not tagged.tags:
        syn = synthesize_detail(tagged.spoken, voice=voice, rate=rate, pitch=pitch)
        return Said(syn.speech, ExpressionTrack(), tagged, syn)
    if not tagged.spoken.strip():
        raise TextError(f"text {text[:40]!r} has only tags: there is nothing to say")
    check_speakable(tagged.spoken)
    ssml, ends = tagged.ssml_marks()
    syn = synthesize_detail(ssml, voice=voice, rate=rate, pitch=pitch, ssml=True)
    return Said(syn.speech, tag_events(tagged, mark_times(syn, ends)), tagged, syn)


def mark_times(syn, ends: Sequence[int]) -> list[int]:
    """The time of each tag's mark, ms: its mark event, else the start of the next word.

    espeak-ng (1.52) drops a ``<mark>`` that follows a full stop (it reports
    the ones after ``!``, ``?``, ``,``, ``;`` and inside sentences, at the
    first sample of the next word); such a tag takes the next word's start
    from the word events, which is where its mark would have been.  A tag
    after the last word takes the end of the last sound.

    Parameters
    ----------
    syn : Synthesis
        Of ``TaggedText.ssml_marks()[0]``.
    ends : sequence of int
        ``TaggedText.ssml_marks()[1]``.
    """
    by_name: dict[str, int] = {}
    for m in syn.marks:
        by_name.setdefault(m.name, m.ms)
    sound = [it for it in syn.speech.timeline if not it.value.is_silence]
    last = sound[-1].end if sound else syn.speech.duration
    out = []
    for k, end in enumerate(ends):
        t = by_name.get(f"t{k}")
        if t is None:
            nxt = [w.ms for w in syn.words if w.text_position > end]
            t = nxt[0] if nxt else last
        out.append(int(t))
    return out


# --------------------------------------------------------------- files


def format_expressions(track: ExpressionTrack) -> str:
    """The TSV text of ``track`` (module docstring), header included."""
    lines = [_HEADER, "time_ms\tcontrol\tvalue"]
    lines += [f"{e.time}\t{e.control}\t{_num(e.value)}" for e in track.events]
    return "\n".join(lines) + "\n"


def _num(v: float) -> str:
    """Shortest text that reads back as exactly ``v`` (``1`` for 1.0)."""
    r = repr(float(v))
    return r[:-2] if r.endswith(".0") else r


def _event(t, c, v, source: str, line: int | None) -> ExpressionEvent:
    try:
        return ExpressionEvent(t, c, v)
    except ValueError as e:
        raise TimelineFormatError(source, line, str(e)) from None


_INT = re.compile(r"^\d+$")
_FLOAT = re.compile(r"^[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?$")


def parse_expressions(text: str, *, source: str = "<string>") -> ExpressionTrack:
    """Parse the TSV text of an expression track.

    Raises
    ------
    TimelineFormatError
        ``source:line: ...`` for the first malformed line.
    """
    events: list[ExpressionEvent] = []
    for n, raw in enumerate(text.lstrip("\ufeff").splitlines(), 1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split("\t") if "\t" in s else s.split()
        parts = [p.strip() for p in parts]
        if parts == ["time_ms", "control", "value"]:
            continue
        if len(parts) != 3:
            raise TimelineFormatError(source, n, f"expected 'time_ms<TAB>control<TAB>value', got {s!r}")
        t, c, v = parts
        if not _INT.match(t):
            raise TimelineFormatError(source, n, f"time must be a whole number of milliseconds >= 0, got {t!r}")
        if not _FLOAT.match(v):
            raise TimelineFormatError(source, n, f"value must be a number, got {v!r}")
        e = _event(int(t), c, float(v), source, n)
        if events and e.time < events[-1].time:
            raise TimelineFormatError(source, n, f"time {e.time} ms is before the previous line's ({events[-1].time} ms)")
        events.append(e)
    return ExpressionTrack(tuple(events))


def read_expressions(path) -> ExpressionTrack:
    """Read an ``.expr.tsv`` file; errors name the file (its base name) and the line."""
    from pathlib import Path

    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8-sig")
    except OSError as e:
        raise TimelineFormatError(p.name, None, f"cannot read the file: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise TimelineFormatError(p.name, None, "not UTF-8 text") from None
    return parse_expressions(text, source=p.name)


def write_expressions(path, track: ExpressionTrack) -> None:
    """Write ``track`` as TSV (atomically, see ``facemap.files.write_atomic``)."""
    from facemap.files import write_atomic

    write_atomic(path, format_expressions(track))


def expression_entries(track: ExpressionTrack) -> list[str]:
    """The JSON objects of the timeline file's ``expressions`` array, one text per event."""
    import json

    return [f'{{ "time_ms": {e.time}, "control": {json.dumps(e.control)}, "value": {_num(e.value)} }}'
            for e in track.events]


def expressions_from_entries(items, lines: Sequence[int], source: str) -> ExpressionTrack:
    """The ``expressions`` array of a JSON timeline (parsed), errors naming the entry's line."""
    if not isinstance(items, list):
        raise TimelineFormatError(source, None, '"expressions" must be an array')
    events: list[ExpressionEvent] = []
    for i, it in enumerate(items):
        n = lines[i] if i < len(lines) else None
        if not isinstance(it, dict) or not {"time_ms", "control", "value"} <= it.keys():
            raise TimelineFormatError(source, n, 'each expression needs "time_ms", "control" and "value"')
        t, c, v = it["time_ms"], it["control"], it["value"]
        if isinstance(t, bool) or not isinstance(t, int):
            raise TimelineFormatError(source, n, f"time_ms must be a whole number of milliseconds, got {t!r}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) and type(v).__name__ != "Decimal":
            raise TimelineFormatError(source, n, f"value must be a number, got {v!r}")
        if not isinstance(c, str):
            raise TimelineFormatError(source, n, f"control must be a string, got {c!r}")
        e = _event(t, c, float(v), source, n)
        if events and e.time < events[-1].time:
            raise TimelineFormatError(source, n, f"time {e.time} ms is before the previous entry's ({events[-1].time} ms)")
        events.append(e)
    return ExpressionTrack(tuple(events))
