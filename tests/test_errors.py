"""Errors that tell the truth: a bug inside facemap is an internal error (exit 3, traceback in a file),
not a one-line complaint about the user's input; SIGTERM and SIGHUP stop a command as Ctrl-C does."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Run the CLI in a child whose internals are patched to fail the way a bug does.
_BUGGY = """
import sys
import facemap.speech.tts as tts
def broken(*a, **k):
    raise {exc}("zero-size array to reduction operation minimum which has no identity")
tts._timeline = broken
from facemap.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


def _run(code: str, args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir(exist_ok=True)
    return subprocess.run([sys.executable, "-c", code, *args], check=False, capture_output=True, text=True, env=env,
                          cwd=tmp_path, timeout=120)


@pytest.mark.parametrize("exc", ["ValueError", "IndexError", "RuntimeError"])
def test_a_bug_is_an_internal_error_with_a_traceback_file(tmp_path, exc):
    out = tmp_path / "out"
    out.mkdir()
    r = _run(_BUGGY.format(exc=exc), ["phonemes", "Hello.", "-o", str(out / "c.tsv")], tmp_path)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 3, r.stderr
    assert len(lines) == 1, r.stderr
    line = lines[0]
    assert line.startswith("facemap: internal error (") and f"{exc}: zero-size array" in line, line
    assert "this is a bug in facemap" in line and "Traceback" not in r.stderr
    m = re.search(r"traceback in (\S+)$", line)
    assert m, line
    tb = Path(m.group(1))
    assert tb.parent == tmp_path / "tmp" and tb.name.startswith("facemap-crash-")
    text = tb.read_text()
    assert text.startswith("facemap phonemes Hello.")
    assert "Traceback (most recent call last)" in text and "in broken" in text
    assert f"{exc}: zero-size array" in text
    assert list(out.iterdir()) == []  # nothing written half-way


def test_bad_input_is_still_a_one_line_error(tmp_path):
    """The same child, unpatched: an input problem (a ValueError subclass too) stays exit 1, no traceback file."""
    r = _run("import sys\nfrom facemap.cli.main import main\nsys.exit(main(sys.argv[1:]))",
             ["phonemes", "...", "-o", str(tmp_path / "c.tsv")], tmp_path)
    assert r.returncode == 1, r.stderr
    assert r.stderr.startswith("facemap: error: ") and "nothing to say" in r.stderr
    assert "internal error" not in r.stderr and list((tmp_path / "tmp").iterdir()) == []


def test_usage_errors_found_after_parsing_exit_2(capfd):
    from facemap.cli.main import main

    rc = main(["batch", "jobs.jsonl", "-o", "out", "--workers", "2", "--scheduler", "tcp://x:8786"])
    err = capfd.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert err.startswith("facemap batch: error: --workers is for the local pool") and "--help" in err


def test_the_rate_option_takes_what_espeak_takes():
    from facemap.cli.args import words_per_minute
    from facemap.speech.tts import RATE_RANGE

    lo, hi = RATE_RANGE
    assert words_per_minute(str(lo)) == lo and words_per_minute(str(hi)) == hi
    for text in (str(lo - 1), str(hi + 1), "1.5", "fast"):
        with pytest.raises(Exception, match="80-450 words per minute"):
            words_per_minute(text)


def test_a_broken_pipe_ends_quietly(tmp_path):
    """``facemap voices | head -1``: no "Broken pipe" error, 128 + SIGPIPE."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first line
    try:
        p = subprocess.run([sys.executable, "-m", "facemap", "voices"], check=False, stdout=w, stderr=subprocess.PIPE, env=env,
                           cwd=tmp_path, timeout=60)
    finally:
        os.close(w)
    assert p.returncode == 141 and p.stderr.decode() == "", (p.returncode, p.stderr)
