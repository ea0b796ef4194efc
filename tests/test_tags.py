"""Inline tags: parsing, never spoken, timed at their SSML marks (real espeak-ng), errors, the CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES
from facemap.speech import synthesize
from facemap.speech.expression import speak
from facemap.speech.rest import rest_ends
from facemap.speech.tags import EMOTIONS, LOOK_AMOUNT, TagError, parse_tags

ROOT = Path(__file__).resolve().parents[1]
FRAME_MS = 1000 / 30


def _sounds(timeline):
    return [it.value for it in timeline if not it.value.is_silence]


# ------------------------------------------------------------------ parsing


def test_tags_come_out_of_the_text_with_their_positions():
    t = parse_tags("[smile] Welcome to the museum! [neutral] The exit is on your left. [look left]")
    assert t.spoken == " Welcome to the museum!  The exit is on your left. "
    assert [tag.position for tag in t.tags] == [0, 24, len(t.spoken)]
    assert t.tags[0].settings[-1] == ("smile", 1.0)
    assert ("smile", 0.0) in t.tags[1].settings and ("gaze_x", 0.0) in t.tags[1].settings
    assert t.tags[2].settings == (("gaze_x", -LOOK_AMOUNT), ("gaze_y", 0.0))


@pytest.mark.parametrize("tag, control, value", [
    ("[smile 0.5]", "smile", 0.5), ("[Happy]", "smile", 1.0), ("[angry]", "anger", 1.0),
    ("[anger 0.25]", "anger", 0.25), ("[raise brows]", "brow_raise", 1.0), ("[brow_raise 0.3]", "brow_raise", 0.3),
    ("[frown]", "brow_frown", 1.0), ("[ surprise ]", "surprise", 1.0), ("[disgust]", "disgust", 1.0),
    ("[sad .5]", "sad", 0.5),
])
def test_each_tag_sets_its_control(tag, control, value):
    (t,) = parse_tags(f"{tag} hi").tags
    assert dict(t.settings)[control] == value


def test_an_emotion_ends_the_others_and_brows_combine():
    (t,) = parse_tags("[sad] x").tags
    assert dict(t.settings) == {**{e: 0.0 for e in EMOTIONS if e != "sad"}, "sad": 1.0}
    (t,) = parse_tags("[frown] x").tags
    assert t.settings == (("brow_frown", 1.0),)


@pytest.mark.parametrize("where, dx, dy", [("left", -1, 0), ("right", 1, 0), ("up", 0, -1), ("down", 0, 1),
                                           ("center", 0, 0), ("at me", 0, 0)])
def test_look_directions_are_the_viewers(where, dx, dy):
    (t,) = parse_tags(f"[look {where}] x").tags
    assert dict(t.settings) == {"gaze_x": dx * LOOK_AMOUNT, "gaze_y": dy * LOOK_AMOUNT}


def test_empty_brackets_are_text():
    assert parse_tags("a [] b [ ] c") == parse_tags("a [[] b [[ ] c")
    assert not parse_tags("()[]{}").tags


def test_double_bracket_is_a_literal_bracket():
    t = parse_tags("Array [[0] is [smile] first")
    assert t.spoken == "Array [0] is  first" and len(t.tags) == 1 and t.tags[0].position == 13


@pytest.mark.parametrize("text, match", [
    ("[smlie] hi", r"unknown tag \[smlie\]"),
    ("[look sideways] hi", r"unknown tag \[look sideways\]: look where"),
    ("[smile 2] hi", r"tag \[smile 2\]: intensity must be 0-1"),
    ("[smile -1] hi", r"intensity must be a number"),
    ("hi [smile", r"has no closing \]"),
    ("hi [smile [sad] x", r"has no closing \]"),
])
def test_bad_tags_are_errors_naming_them(text, match):
    with pytest.raises(TagError, match=match):
        parse_tags(text)


def test_ssml_escapes_the_words_and_marks_each_tag():
    t = parse_tags('Tom & "Jerry" <b> [smile] ok')
    ssml, ends = t.ssml_marks()
    assert ssml == '<speak>Tom &amp; "Jerry" &lt;b&gt; <mark name="t0"/> ok</speak>'
    assert ssml[:ends[0]].endswith('<mark name="t0"/>')


# ------------------------------------------------------------------ timing with espeak-ng


def _first_sound_at_or_after(timeline, t):
    """Start of the first sound starting after ``t`` less a frame (a mark may come a few ms before it)."""
    return next(it.start for it in timeline if not it.value.is_silence and it.start > t - FRAME_MS)


@pytest.mark.parametrize("text", [
    "[smile] Welcome to the museum! [neutral] The exit is on your left, [look left] just there.",
    "Is this the museum? [surprise] It is; [sad] the cafe is closed.",
    "The dinosaurs [raise brows] are on the first floor, and the [frown] minerals are downstairs!",
])
def test_tags_are_timed_at_their_marks_and_never_spoken(text):
    said = speak(text)
    plain = synthesize(parse_tags(text).spoken)
    # never spoken: the same sounds as the text without the tags ("smile" is not said)
    assert _sounds(said.speech.timeline) == _sounds(plain.timeline)
    marks = said.synthesis.marks
    assert [m.name for m in marks] == [f"t{k}" for k in range(len(said.tagged.tags))]
    times = sorted({e.time for e in said.expressions})
    assert times == sorted({m.ms for m in marks})
    sr = said.speech.sample_rate
    for m in marks:
        # the event is the mark's sample, rounded to the millisecond
        assert abs(m.ms - m.sample * 1000 / sr) <= 0.5
        # ... and within one frame of the first phoneme of the word after the tag
        if m.ms > 0:
            assert abs(_first_sound_at_or_after(said.speech.timeline, m.ms) - m.ms) <= FRAME_MS, m


def test_a_tag_after_a_full_stop_takes_the_next_words_start():
    # espeak-ng drops a <mark> right after a full stop; the word event stands in for it.
    said = speak("[smile] Hello there. [look left] Goodbye.")
    assert [m.name for m in said.synthesis.marks] == ["t0"]
    look = next(e for e in said.expressions if e.control == "gaze_x")
    goodbye = said.synthesis.words[-1]
    assert look.time == goodbye.ms
    assert abs(_first_sound_at_or_after(said.speech.timeline, look.time) - look.time) <= FRAME_MS
    assert said.speech.timeline.at(look.time - 50).is_silence  # it sits in the pause, not in "there"


def test_in_the_video_an_expression_starts_at_its_frame():
    said = speak("Welcome! [smile] Enjoy the museum.")
    (ev,) = said.expressions.events
    r = rest_ends(said.speech.timeline, fps=30, audio_ms=said.speech.duration, expressions=said.expressions)
    smile = r.track.sample(r.frame_times)[:, CONTROL_NAMES.index("smile")]
    t = r.frame_times - r.lead_in
    assert np.all(smile[t <= ev.time] == 0)
    first = int(np.flatnonzero(smile > 0)[0])
    assert t[first] - ev.time <= FRAME_MS
    assert smile.max() > 0.99 and smile[-2:].max() == 0  # full smile, gone at the end


def test_only_tags_is_nothing_to_say():
    from facemap.speech import TextError

    with pytest.raises(TextError, match="only tags"):
        speak("[smile] [look left]")


def test_text_without_tags_speaks_as_before():
    # espeak-ng itself varies a few ms from call to call, so compare what is said and how long
    said = speak("Bob bought a map.")
    plain = synthesize("Bob bought a map.")
    assert [it.value for it in said.speech.timeline] == [it.value for it in plain.timeline]
    assert abs(said.speech.duration - plain.duration) <= 20 and not said.expressions


# ------------------------------------------------------------------ CLI


def _facemap(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "facemap", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


def test_cli_unknown_tag_is_one_line_exit_1_and_nothing_written(tmp_path):
    out = tmp_path / "x.mp4"
    r = _facemap("speak", "assets/faces/astronaut.jpg", "[smile] Hi [grin] there", "-o", str(out))
    assert r.returncode == 1
    assert r.stderr.strip().count("\n") == 0 and "unknown tag [grin]" in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_cli_phonemes_writes_expressions_beside_a_tsv_and_inside_a_json(tmp_path):
    text = "[smile] Hello there! [look left] Goodbye."
    r = _facemap("phonemes", text, "-o", str(tmp_path / "c.tsv"))
    assert r.returncode == 0, r.stderr
    side = (tmp_path / "c.expr.tsv").read_text()
    assert side.splitlines()[0] == "# facemap expressions 1" and "\tsmile\t1" in side and "\tgaze_x\t-0.6" in side
    rh = (tmp_path / "c.tsv").read_text()
    assert "smile" not in rh and rh.splitlines()[-1].endswith("\tX")  # the Rhubarb file is plain Rhubarb
    r = _facemap("phonemes", text, "-o", str(tmp_path / "c.json"))
    assert r.returncode == 0, r.stderr
    import json

    doc = json.loads((tmp_path / "c.json").read_text())
    assert [e["control"] for e in doc["expressions"]] == ["smile", "gaze_x"]


def test_cli_tags_in_a_transcript_are_refused(tmp_path):
    from facemap.speech import write_wav

    sp = synthesize("Hello there.")
    wav = tmp_path / "hello.wav"
    write_wav(wav, sp.audio, sp.sample_rate)
    out = tmp_path / "x.tsv"
    r = _facemap("phonemes", "--audio", str(wav), "--text", "[smile] Hello there.", "-o", str(out))
    assert r.returncode == 1 and "the transcript has the tag [smile]" in r.stderr and not out.exists()
