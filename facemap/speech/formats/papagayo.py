"""Papagayo (.pgo): voices, phrases, words and their phonemes."""

from __future__ import annotations

import re

from ..errors import TimelineFormatError, UnknownPhonemeError
from ..phonemes import Phoneme, from_arpabet
from ..shapes import PRESTON_BLAIR, ShapeTimeline
from ..timeline import PhonemeTimeline, Timed
from ._common import AnyTimeline, _X, _frame_to_ms, _ms_to_frame, _check_fps, _PB_NOT_ARPABET, _shape_parser, _contiguous, _lines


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
