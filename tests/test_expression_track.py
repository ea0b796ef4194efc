"""Expression tracks: the ramp pass, the TSV and JSON files (round trips, errors naming the line), animate."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES
from facemap.speech import Phoneme, PhonemeTimeline, TimelineFormatError, format_timeline, parse_timeline
from facemap.speech.expression import (
    ExpressionEvent,
    ExpressionTrack,
    add_expressions,
    expression_curves,
    format_expressions,
    parse_expressions,
    read_expressions,
)
from facemap.speech.formats import parse_json_expressions, read_expressions_of
from facemap.speech.pipeline import control_track

ROOT = Path(__file__).resolve().parents[1]
TL = PhonemeTimeline.from_tuples([(0, 100, Phoneme.SIL), (100, 300, Phoneme.M), (300, 900, Phoneme.AA),
                                  (900, 1500, Phoneme.SIL)])
EXPR = ExpressionTrack.from_tuples([(100, "smile", 1.0), (600, "gaze_x", -0.6), (700, "smile", 0.0),
                                    (700, "brow_raise", 0.35), (1200, "gaze_x", 0.0)])


def test_ramps_start_at_the_event_reach_the_target_and_hold():
    t = np.arange(0, 1500, 5)
    c = expression_curves(t, EXPR, ramp=200)
    s = c["smile"]
    assert np.all(s[t <= 100] == 0) and s[t == 105][0] > 0
    assert np.allclose(s[(t >= 300) & (t < 700)], 1.0)
    assert np.allclose(s[t >= 900], 0.0) and np.all(np.diff(s[(t >= 700) & (t <= 900)]) <= 0)
    assert np.allclose(c["gaze_x"][(t >= 800) & (t < 1200)], -0.6)
    assert np.allclose(c["brow_raise"][t >= 900], 0.35)
    assert set(c) == {"smile", "gaze_x", "brow_raise"}


def test_a_new_target_mid_ramp_starts_from_where_the_ramp_got_no_jump():
    ex = ExpressionTrack.from_tuples([(0, "sad", 1.0), (100, "sad", 0.0)])
    t = np.arange(0, 600, 1)
    s = expression_curves(t, ex, ramp=400)["sad"]
    assert np.max(np.abs(np.diff(s))) < 0.01  # smooth across the retarget
    assert 0.1 < s[100] < 0.2 and s[-1] == 0  # 100 ms into a 400 ms raised cosine: 0.146


def test_zero_ramp_is_a_step_and_bad_ramps_are_errors():
    s = expression_curves(np.array([99, 100, 101]), ExpressionTrack.from_tuples([(100, "anger", 0.5)]), ramp=0)
    assert s["anger"].tolist() == [0.0, 0.5, 0.5]
    for bad in (-1, 10_001, 2.5, True):
        with pytest.raises(ValueError, match="expression ramp"):
            expression_curves(np.array([0]), EXPR, ramp=bad)


def test_expressions_add_to_the_speech_track_and_an_empty_track_changes_nothing():
    base = control_track(TL, step=10, blinks=False, idle=False)
    assert add_expressions(base, ExpressionTrack()) is base
    with_e = control_track(TL, step=10, blinks=False, idle=False, expressions=EXPR)
    mouth = [CONTROL_NAMES.index(n) for n in ("jaw_open", "lip_close", "lip_round")]
    np.testing.assert_array_equal(with_e.values[:, mouth], base.values[:, mouth])
    assert with_e.sample(500)[CONTROL_NAMES.index("smile")] == pytest.approx(1.0)


@pytest.mark.parametrize("kw, match", [
    (dict(time=-1, control="smile", value=1), "time must be"),
    (dict(time=1.5, control="smile", value=1), "time must be"),
    (dict(time=0, control="jaw_open", value=1), "unknown expression control 'jaw_open'"),
    (dict(time=0, control="smile", value=1.5), "smile must be 0 to 1"),
    (dict(time=0, control="gaze_x", value=float("nan")), "gaze_x must be -1 to 1"),
])
def test_bad_events_are_value_errors(kw, match):
    with pytest.raises(ValueError, match=match):
        ExpressionEvent(**kw)


def test_events_must_be_in_time_order():
    with pytest.raises(ValueError, match="before the previous"):
        ExpressionTrack.from_tuples([(100, "smile", 1), (50, "sad", 1)])


# ------------------------------------------------------------------ files


def test_tsv_round_trip_is_exact():
    ex = ExpressionTrack.from_tuples([(0, "smile", 1.0), (17, "gaze_x", -0.123456789), (17, "gaze_y", 0.6),
                                      (4000, "smile", 0.0)])
    text = format_expressions(ex)
    assert text.splitlines()[:3] == ["# facemap expressions 1", "time_ms\tcontrol\tvalue", "0\tsmile\t1"]
    assert parse_expressions(text) == ex
    assert format_expressions(parse_expressions(text)) == text


def test_tsv_reader_takes_spaces_comments_and_no_header():
    assert parse_expressions("# hi\n\n10  smile  0.5\n20 sad 1\n") == \
        ExpressionTrack.from_tuples([(10, "smile", 0.5), (20, "sad", 1.0)])


@pytest.mark.parametrize("body, line, match", [
    ("0\tsmile\n", 3, "expected 'time_ms<TAB>control<TAB>value'"),
    ("0.5\tsmile\t1\n", 3, "whole number of milliseconds"),
    ("-5\tsmile\t1\n", 3, "whole number of milliseconds"),
    ("0\tgrin\t1\n", 3, "unknown expression control 'grin'"),
    ("0\tsmile\tlots\n", 3, "value must be a number"),
    ("0\tsmile\t3\n", 3, "smile must be 0 to 1"),
    ("100\tsmile\t1\n50\tsad\t1\n", 4, "before the previous line's"),
])
def test_malformed_tsv_names_the_file_and_line(tmp_path, body, line, match):
    p = tmp_path / "talk.expr.tsv"
    p.write_text("# facemap expressions 1\ntime_ms\tcontrol\tvalue\n" + body)
    with pytest.raises(TimelineFormatError, match=rf"^talk\.expr\.tsv:{line}: .*{match}"):
        read_expressions(p)


def test_json_timeline_carries_the_track_and_stays_rhubarb_without_one():
    plain = format_timeline(TL, "json")
    assert format_timeline(TL, "json", expressions=ExpressionTrack()) == plain
    assert '"expressions"' not in plain
    text = format_timeline(TL, "json", expressions=EXPR)
    assert text.startswith(plain[: plain.rindex("]")])  # the Rhubarb part is unchanged
    assert parse_timeline(text, "json") == parse_timeline(plain, "json")  # Rhubarb readers see the same cues
    doc = json.loads(text)
    assert doc["expressions"][0] == {"time_ms": 100, "control": "smile", "value": 1}
    assert parse_json_expressions(text) == EXPR
    assert parse_json_expressions(plain) == ExpressionTrack()


def test_json_expression_errors_name_the_entrys_line():
    text = format_timeline(TL, "json", expressions=EXPR).replace('"control": "brow_raise"', '"control": "brows"')
    line = next(i for i, l in enumerate(text.splitlines(), 1) if '"brows"' in l)
    with pytest.raises(TimelineFormatError, match=rf"^cues\.json:{line}: unknown expression control 'brows'"):
        parse_json_expressions(text, "cues.json")


def test_the_track_is_found_beside_a_timeline_or_inside_its_json(tmp_path):
    (tmp_path / "a.tsv").write_text(format_timeline(TL, "tsv"))
    assert read_expressions_of(tmp_path / "a.tsv") == ExpressionTrack()
    (tmp_path / "a.expr.tsv").write_text(format_expressions(EXPR))
    assert read_expressions_of(tmp_path / "a.tsv") == EXPR
    (tmp_path / "b.json").write_text(format_timeline(TL, "json", expressions=EXPR))
    assert read_expressions_of(tmp_path / "b.json") == EXPR


def test_animate_reads_the_track_back_and_refuses_a_malformed_one(tmp_path):
    tsv = tmp_path / "cues.tsv"
    tsv.write_text(format_timeline(TL, "tsv"))
    (tmp_path / "cues.expr.tsv").write_text("# facemap expressions 1\n0\tsmile\t1\n10\tsmile\n")
    out = tmp_path / "x.mp4"
    r = subprocess.run([sys.executable, "-m", "facemap", "animate", "assets/faces/astronaut.jpg", "--timeline",
                        str(tsv), "-o", str(out), "--size", "64x64"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 1 and r.stderr.strip() == \
        "facemap: error: cues.expr.tsv:3: expected 'time_ms<TAB>control<TAB>value', got '10\\tsmile'"
    assert not out.exists()
