"""The commands' progress bars: on a terminal, after a second of work, unless ``--quiet``."""

from __future__ import annotations

import sys

#: Commands that take ``--quiet`` (long work with a bar).
PROGRESS_COMMANDS = ("speak", "lipsync", "animate", "export-web", "sheet")
#: Seconds of work before a bar shows (a quick command prints none).
DELAY_S = 1.0
#: Seconds between redraws at most.
MIN_INTERVAL_S = 0.1


def progress_bar(args, *, unit: str, desc: str, total: int | None = None):
    """A ``tqdm`` bar on stderr (frames, rate, ETA), or a silent one.

    Silent when stderr is not a terminal (a pipe, a log, a service) or with
    ``--quiet``; shown only once the work has taken ``DELAY_S``.  Call it as
    ``bar.update_to(done, total)`` and close it (it is a context manager).
    """
    from tqdm import tqdm

    quiet = getattr(args, "quiet", False) or not _is_terminal(sys.stderr)
    bar = tqdm(total=total, unit=unit, desc=desc, file=sys.stderr, disable=quiet, leave=False, delay=DELAY_S,
               mininterval=MIN_INTERVAL_S, dynamic_ncols=True)

    def update_to(done: int, total: int | None = None) -> None:
        if total is not None and bar.total != total:
            bar.total = total
        bar.update(done - bar.n)

    bar.update_to = update_to
    return bar


def _is_terminal(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # replaced or closed
        return False
