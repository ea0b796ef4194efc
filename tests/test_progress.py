"""Progress bars: on a terminal (frames, rate, ETA) after a second of work; nothing in a pipe or with --quiet."""

from __future__ import annotations

import argparse
import io

import pytest

from facemap.cli import progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _run(monkeypatch, stream, *, quiet=False, delay=0.0):
    monkeypatch.setattr(progress, "DELAY_S", delay)
    monkeypatch.setattr(progress, "MIN_INTERVAL_S", 0.0)
    monkeypatch.setattr("sys.stderr", stream)
    with progress.progress_bar(argparse.Namespace(quiet=quiet), unit="frame", desc="rendering") as bar:
        for k in range(1, 51):
            bar.update_to(k, 50)
    return stream.getvalue()


def test_a_terminal_gets_frames_rate_and_eta(monkeypatch):
    out = _run(monkeypatch, _Terminal())
    assert "rendering" in out and "50/50" in out and "frame/s" in out and "<" in out  # elapsed<remaining


@pytest.mark.parametrize("stream,quiet", [(io.StringIO(), False), (_Terminal(), True)], ids=["pipe", "--quiet"])
def test_nothing_in_a_pipe_or_with_quiet(monkeypatch, stream, quiet):
    assert _run(monkeypatch, stream, quiet=quiet) == ""


def test_quick_work_shows_no_bar(monkeypatch):
    assert _run(monkeypatch, _Terminal(), delay=3600.0) == ""


def test_the_long_commands_take_quiet():
    from facemap.cli.main import build_parser

    ap = build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    for name in progress.PROGRESS_COMMANDS:
        assert any(a.dest == "quiet" for a in sub.choices[name]._actions), name
