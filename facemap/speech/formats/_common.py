"""What the timeline formats share: time conversions, shape labels, contiguous timelines."""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Decimal, InvalidOperation
from typing import Callable, Union

from ..errors import TimelineFormatError, UnknownPhonemeError
from ..shapes import PRESTON_BLAIR, MouthShape, ShapeTimeline, mouth_cues, shape_from_name
from ..timeline import PhonemeTimeline, Timed


AnyTimeline = Union[PhonemeTimeline, ShapeTimeline]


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
