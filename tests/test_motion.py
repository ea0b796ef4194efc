"""Speech-driven motion: seeded, on the stressed syllables, turns between phrases, blinks at pauses, --motion."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, neutral
from facemap.speech import Phoneme, PhonemeTimeline, synthesize_detail
from facemap.speech.blinks import blink_schedule
from facemap.speech.motion import MotionConfig, accents, pauses, speech_motion
from facemap.speech.pipeline import control_track
from facemap.speech.rest import rest_ends

TEXT = ("Welcome to the museum of natural history. The dinosaurs are on the first floor, "
        "and the minerals are downstairs. Enjoy your visit!")
_I = {n: i for i, n in enumerate(CONTROL_NAMES)}


@pytest.fixture(scope="module")
def syn():
    return synthesize_detail(TEXT)


def _rested(syn, **kw):
    sp = syn.speech
    return rest_ends(sp.timeline, fps=30, audio_ms=sp.duration, accent=accents(sp.timeline, stress=syn.stress), **kw)


def test_espeak_reports_stress_on_vowels(syn):
    st = syn.stress
    assert len(st) >= 8 and {1, 2} >= set(st.values) and 1 in st.values
    for it in st:  # each stressed span starts a vowel of the timeline
        assert syn.speech.timeline.at(it.start).is_vowel


def test_same_seed_same_motion_other_seed_differs(syn):
    a = _rested(syn, motion=MotionConfig("lively"), seed=4).track.values
    b = _rested(syn, motion=MotionConfig("lively"), seed=4).track.values
    c = _rested(syn, motion=MotionConfig("lively"), seed=5).track.values
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.05


def test_same_text_same_motion_across_syntheses():
    # espeak-ng varies its timing by a few ms from call to call; the motion follows it, decisions unchanged
    one, two = synthesize_detail(TEXT), synthesize_detail(TEXT)
    t = np.arange(0, min(one.speech.duration, two.speech.duration), 10)
    m1 = speech_motion(t, one.speech.timeline, accents(one.speech.timeline, stress=one.stress), seed=1,
                       config=MotionConfig("lively"))
    m2 = speech_motion(t, two.speech.timeline, accents(two.speech.timeline, stress=two.stress), seed=1,
                       config=MotionConfig("lively"))
    for k in m1:
        amp = max(np.abs(m1[k]).max(), 1e-9)
        assert np.abs(m1[k] - m2[k]).max() <= 0.25 * amp, k


def test_motion_none_is_exactly_the_old_track_without_idle(syn):
    sp = syn.speech
    old = rest_ends(sp.timeline, fps=30, audio_ms=sp.duration, idle=False, seed=2)
    new = rest_ends(sp.timeline, fps=30, audio_ms=sp.duration, motion=MotionConfig("none"), seed=2)
    np.testing.assert_array_equal(new.track.values, old.track.values)
    np.testing.assert_array_equal(new.track.times, old.track.times)
    ct_old = control_track(sp.timeline, fps=30, idle=False, seed=2)
    ct_new = control_track(sp.timeline, fps=30, motion=MotionConfig("none"), seed=2)
    np.testing.assert_array_equal(ct_new.values, ct_old.values)


def test_no_motion_option_is_exactly_the_old_default(syn):
    sp = syn.speech
    a = rest_ends(sp.timeline, fps=30, audio_ms=sp.duration, seed=2)
    b = rest_ends(sp.timeline, fps=30, audio_ms=sp.duration, seed=2, motion=None, expressions=None)
    np.testing.assert_array_equal(a.track.values, b.track.values)


def test_nods_and_brows_fall_on_stressed_syllables(syn):
    tl = syn.speech.timeline
    acc = accents(tl, stress=syn.stress)
    t = np.arange(0, tl.end, 5)
    m = speech_motion(t, tl, acc, seed=0, config=MotionConfig("lively"))
    assert m["head_dy"].max() > 0.01 and m["brow_raise"].max() > 0.3
    # every local peak of the nod lies near an accented vowel
    dy = m["head_dy"]
    peaks = [i for i in range(1, len(dy) - 1) if dy[i] > dy[i - 1] and dy[i] >= dy[i + 1] and dy[i] > 0.004]
    assert peaks
    starts = acc.starts
    for i in peaks:
        assert np.min(np.abs(starts - t[i])) <= 300, t[i]
    # brows are up only around primary accents
    up = t[m["brow_raise"] > 0.05]
    primary = np.array([a.start for a in acc if a.value == 1.0])
    assert all(np.min(np.abs(primary - x)) <= 700 for x in up)


def test_head_turns_change_at_phrase_boundaries(syn):
    tl = syn.speech.timeline
    ps = pauses(tl)
    assert len(ps) >= 2  # two full stops and a comma
    t = np.arange(0, tl.end + 1000, 5)
    m = speech_motion(t, tl, accents(tl, stress=syn.stress), seed=3, config=MotionConfig("lively"))
    dx = m["head_dx"]
    moving = np.abs(np.diff(dx)) > 1e-6
    edges = np.concatenate([[tl.starts[0]], [p.end for p in ps]])
    for i in np.flatnonzero(moving):  # the pose moves only within a turn's 600 ms around a boundary or the end
        near = np.min(np.abs(edges - 250 - t[i])) <= 600 or t[i] >= tl.without_silence().end
        assert near, t[i]
    assert dx[-1] == 0


def test_levels_scale_the_motion(syn):
    tl = syn.speech.timeline
    t = np.arange(0, tl.end, 5)
    acc = accents(tl, stress=syn.stress)
    sub = speech_motion(t, tl, acc, seed=0, config=MotionConfig("subtle"))
    liv = speech_motion(t, tl, acc, seed=0, config=MotionConfig("lively"))
    non = speech_motion(t, tl, acc, seed=0, config=MotionConfig("none"))
    assert all(not np.any(v) for v in non.values())
    assert np.abs(liv["head_dy"]).max() > np.abs(sub["head_dy"]).max()
    with pytest.raises(ValueError, match="motion must be one of none, subtle, lively"):
        MotionConfig("wild")


def test_accents_from_duration_and_energy_without_stress_marks(syn):
    sp = syn.speech
    acc = accents(sp.timeline, audio=sp.audio, sample_rate=sp.sample_rate)
    assert 3 <= len(acc) <= len([it for it in sp.timeline if it.value.is_vowel]) // 2
    st = syn.stress.starts
    near = [np.min(np.abs(st - a.start)) <= 150 for a in acc]
    assert np.mean(near) >= 0.6  # mostly where espeak-ng put the stress


def test_blinks_come_at_pauses_and_the_plain_schedule_is_unchanged():
    plain = blink_schedule(60_000, seed=9)
    assert blink_schedule(60_000, seed=9, pauses=[1000, 5000], pause_prob=0.0) == plain
    gaps = list(range(2000, 58_000, 3000))
    sched = blink_schedule(60_000, seed=9, pauses=gaps, pause_prob=1.0)
    at_pause = [b for b in sched if any(0 <= b.start - g <= 100 for g in gaps)]
    assert len(at_pause) >= len(gaps) - 1
    starts = sched.starts
    assert np.all(np.diff(starts) > 400)  # refractory kept
    with pytest.raises(ValueError, match="pause_prob"):
        blink_schedule(1000, pauses=[1], pause_prob=2)


def test_motion_keeps_the_rest_ends(syn):
    r = _rested(syn, motion=MotionConfig("lively"), seed=1, idle_scale=2.0)
    v = r.track.sample(r.frame_times)
    for k in (0, 1, -2, -1):
        np.testing.assert_array_equal(v[k], neutral())
    assert np.abs(v[:, _I["gaze_x"]]).max() > 0  # the eyes did move in between


def test_shape_timelines_get_motion_too():
    from facemap.speech import MouthShape, ShapeTimeline

    sh = ShapeTimeline.from_tuples([(0, 100, MouthShape.X), (100, 180, MouthShape.B), (180, 520, MouthShape.D),
                                    (520, 600, MouthShape.B), (600, 700, MouthShape.C), (700, 1200, MouthShape.X),
                                    (1200, 1300, MouthShape.B), (1300, 1500, MouthShape.C), (1500, 1700, MouthShape.X)])
    acc = accents(sh)
    assert [a.start for a in acc] == [180]
    assert [(p.start, p.end) for p in pauses(sh)] == [(700, 1200)]


def test_pauses_are_inside_the_speech():
    tl = PhonemeTimeline.from_tuples([(0, 400, Phoneme.SIL), (400, 500, Phoneme.AA), (500, 700, Phoneme.SIL),
                                      (700, 800, Phoneme.AA), (800, 1500, Phoneme.SIL)])
    assert [(p.start, p.end) for p in pauses(tl)] == [(500, 700)]


def test_expressions_at_the_very_end_still_end_at_rest(syn):
    from facemap.speech.expression import ExpressionTrack

    sp = syn.speech
    ex = ExpressionTrack.from_tuples([(0, "smile", 1.0), (sp.duration, "gaze_x", -0.6), (sp.duration, "anger", 1)])
    r = _rested(syn, motion=MotionConfig("lively"), seed=1, expressions=ex, expression_ramp=250)
    v = r.track.sample(r.frame_times)
    for k in (0, 1, -2, -1):
        np.testing.assert_array_equal(v[k], neutral())
    assert v[:, _I["smile"]].max() == pytest.approx(1.0)
    # the look at the very end is seen: it arrives and holds before the end ramps it out
    gx = v[:, _I["gaze_x"]]
    assert np.count_nonzero(gx < -0.59) * 1000 / 30 >= 250 and r.frame_times[-1] > r.lead_in + sp.duration + 700


def test_cli_bad_motion_options_fail_before_any_work(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "x.mp4"
    for extra, msg in ((["--expression-ramp", "-5"], "argument --expression-ramp: must be a whole number 0-10000 ms"),
                       (["--motion", "wild"], "invalid choice: 'wild'")):
        r = subprocess.run([sys.executable, "-m", "facemap", "speak", "assets/faces/astronaut.jpg", "Hi.", "-o",
                            str(out), *extra], cwd=root, capture_output=True, text=True, timeout=300)
        assert r.returncode in (1, 2) and msg in r.stderr and r.stderr.strip().count("\n") == 0, r.stderr
        assert not out.exists()
