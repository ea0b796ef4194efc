"""Pure timeline passes: phoneme maps, timelines, visemes, coarticulation, blinks, idle, glue."""

from __future__ import annotations

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES, CONTROLS
from facemap.speech import (
    IDLE_AMPLITUDE,
    MOUTH_CONTROLS,
    PHONEME_VISEMES,
    SHAPE_VISEMES,
    VISEME_POSES,
    BlinkSchedule,
    ControlTrack,
    MouthShape,
    Phoneme,
    PhonemeTimeline,
    ShapeTimeline,
    Timed,
    Timeline,
    UnknownPhonemeError,
    Viseme,
    VisemeTimeline,
    add_blinks,
    articulation_track,
    blink_schedule,
    coarticulate,
    control_track,
    frame_times,
    from_arpabet,
    from_espeak,
    from_ipa,
    idle_motion,
    mouth_cues,
    ms_to_samples,
    samples_to_ms,
    to_visemes,
)

P = Phoneme
col = CONTROL_NAMES.index


def tl(*rows):
    return PhonemeTimeline.from_tuples(rows)


# --- phonemes ---------------------------------------------------------------------------


def test_phoneme_set_is_cmu_39_plus_silences():
    names = {p.value for p in Phoneme}
    assert len(names) == 41
    assert {"SIL", "SP", "AA", "ZH", "NG", "DH"} <= names
    assert P.AA.is_vowel and not P.B.is_vowel and P.SP.is_silence


@pytest.mark.parametrize(
    "sym, want",
    [("AH0", P.AH), ("iy1", P.IY), (" OW2 ", P.OW), ("sil", P.SIL), ("", P.SIL), ("sp", P.SP), ("spn", P.SIL), ("+NSN+", P.SIL)],
)
def test_from_arpabet(sym, want):
    assert from_arpabet(sym) is want


def test_from_arpabet_unknown_is_a_clear_error():
    with pytest.raises(UnknownPhonemeError, match="unknown ARPAbet phoneme 'XX'"):
        from_arpabet("XX")


@pytest.mark.parametrize(
    "ipa, want",
    [
        ("ˈaɪ", (P.AY,)),
        ("tʃ", (P.CH,)),
        ("t͡ʃ", (P.CH,)),
        ("dʒ", (P.JH,)),
        ("ʊɹ", (P.UH, P.R)),
        ("ɛɹ", (P.EH, P.R)),
        ("ɚ", (P.ER,)),
        ("ˈɜː", (P.ER,)),
        ("ɔ̃", (P.AO,)),  # French nasal: the base vowel
        ("ç", (P.HH,)),  # precomposed letter kept whole
        ("y", (P.UW,)),  # rounded lips
        ("θ", (P.TH,)),
        ("ŋ", (P.NG,)),
        ("tʰ", (P.T,)),
        ("a.i", (P.AA, P.IY)),  # a syllable break splits a would-be diphthong
        ("ˈ", ()),
    ],
)
def test_from_ipa(ipa, want):
    assert from_ipa(ipa) == want


def test_from_ipa_unknown_is_an_error_unless_a_fallback_is_given():
    with pytest.raises(UnknownPhonemeError, match=r"unknown IPA symbol 'ǀ' \(U\+01C0\)"):
        from_ipa("ǀa")
    assert from_ipa("ǀa", fallback=P.AH) == (P.AH, P.AA)


@pytest.mark.parametrize(
    "mn, want",
    [("'O:", (P.AO,)), ("a#", (P.AH,)), ("tS", (P.CH,)), ("D", (P.DH,)), (",oU", (P.OW,)), ("e@", (P.EH, P.R)),
     ("_:", (P.SIL,)), ("_|", (P.SP,)), ("3:", (P.ER,)), ("0", (P.AA,))],
)
def test_from_espeak(mn, want):
    assert from_espeak(mn) == want


def test_from_espeak_unknown_is_a_clear_error():
    with pytest.raises(UnknownPhonemeError, match="unknown espeak-ng English phoneme mnemonic 'Q~'"):
        from_espeak("Q~")


# --- timelines ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, match",
    [((1.5, 3, P.B), "integer number of milliseconds"), ((0, 2.0, P.B), "integer"), ((True, 3, P.B), "integer"),
     ((-1, 3, P.B), ">= 0"), ((5, 5, P.B), "must be after start"), ((5, 3, P.B), "must be after start")],
)
def test_timed_validation(args, match):
    with pytest.raises(ValueError, match=match):
        Timed(*args)


def test_timed_accepts_numpy_integers():
    t = Timed(np.int64(3), np.int32(9), P.B)
    assert (type(t.start), t.duration, t.middle) == (int, 6, 6.0)


def test_timeline_is_sorted_non_overlapping_and_typed():
    with pytest.raises(ValueError, match="before the previous item ends"):
        tl((0, 20, P.B), (10, 30, P.AA))
    with pytest.raises(ValueError, match="before the previous item ends"):
        tl((50, 60, P.B), (0, 30, P.AA))
    with pytest.raises(ValueError, match="holds 'AA'; a PhonemeTimeline holds Phoneme values"):
        PhonemeTimeline.from_tuples([(0, 10, "AA")])
    with pytest.raises(ValueError, match="not a Timed"):
        PhonemeTimeline(((0, 10, P.AA),))


def test_timeline_is_tuple_like():
    t = tl((0, 10, P.SIL), (10, 40, P.B), (50, 90, P.AA))
    assert len(t) == 3 and t[1].value is P.B and list(t)[2].end == 90
    assert isinstance(t[1:], PhonemeTimeline) and len(t[1:]) == 2
    assert (t.start, t.end) == (0, 90)
    assert t.at(10) is P.B and t.at(45) is None and t.at(89) is P.AA and t.at(90) is None
    assert t == tl((0, 10, P.SIL), (10, 40, P.B), (50, 90, P.AA))
    assert not t.is_contiguous() and t.filled(P.SIL, end=100).is_contiguous()
    assert t.starts.tolist() == [0, 10, 50] and t.ends.dtype == np.int64
    assert str(t.without_silence()) == "B[10-40] AA[50-90]"


def test_timeline_passes():
    t = tl((10, 20, P.SIL), (20, 30, P.SIL), (30, 40, P.M))
    assert t.merged() == tl((10, 30, P.SIL), (30, 40, P.M))
    assert t.filled(P.SP, start=0, end=50)[0] == Timed(0, 10, P.SP)
    assert t.shifted(5)[0].start == 15
    assert t.clipped(15, 35) == tl((15, 20, P.SIL), (20, 30, P.SIL), (30, 35, P.M))
    assert PhonemeTimeline.from_onsets([0, 10, 10, 25], [P.SIL, P.B, P.AA, P.M], end=40) == tl(
        (0, 10, P.SIL), (10, 25, P.AA), (25, 40, P.M)
    )
    assert Timeline.from_tuples([(0, 5, "anything")]).values == ("anything",)


def test_sample_ms_conversion_is_exact_integer_rounding():
    assert samples_to_ms(22050, 22050) == 1000
    assert samples_to_ms(11, 22050) == 0 and samples_to_ms(12, 22050) == 1  # 0.499 ms, 0.544 ms
    assert samples_to_ms(286, 22050) == 13
    assert ms_to_samples(13, 22050) == 287
    with pytest.raises(ValueError):
        samples_to_ms(1, 0)


# --- visemes and mouth shapes ---------------------------------------------------------


def test_at_least_twelve_distinct_visemes_each_a_valid_pose():
    assert len(VISEME_POSES) >= 12 and set(VISEME_POSES) == set(Viseme)
    targets = {tuple(np.round(p.target, 3)) for p in VISEME_POSES.values()}
    assert len(targets) == len(VISEME_POSES)  # no two postures alike
    for v, pose in VISEME_POSES.items():
        vec = pose.control_vector()
        for name, x in zip(MOUTH_CONTROLS, pose.target):
            lo, hi = CONTROLS[name][1:]
            assert lo <= x <= hi, (v, name)
            assert vec[col(name)] == pytest.approx(x)
        assert np.all(pose.dominance > 0) and np.all(pose.rate_before > 0)


def test_viseme_postures_are_what_they_say():
    pose = {v: dict(zip(MOUTH_CONTROLS, p.target)) for v, p in VISEME_POSES.items()}
    assert pose[Viseme.MBP]["lip_close"] == 1.0
    assert pose[Viseme.FV]["upper_lip_raise"] > 0.3
    assert pose[Viseme.OO]["lip_round"] > 0.8 and pose[Viseme.OO]["lip_width"] < 0
    assert pose[Viseme.EE]["lip_width"] > 0.6
    assert pose[Viseme.AA]["jaw_open"] == max(p["jaw_open"] for p in pose.values())
    assert all(x == 0 for x in pose[Viseme.REST].values())


def test_every_phoneme_and_shape_has_a_viseme():
    assert set(PHONEME_VISEMES) == set(Phoneme)
    assert set(SHAPE_VISEMES) == set(MouthShape)
    assert PHONEME_VISEMES[P.AY] == (Viseme.AA, Viseme.EE)


def test_to_visemes_splits_diphthongs_and_fills_rest():
    v = to_visemes(tl((100, 200, P.AY), (200, 250, P.T)), end=300)
    assert isinstance(v, VisemeTimeline)
    assert [(x.start, x.end, x.value) for x in v] == [
        (0, 100, Viseme.REST), (100, 160, Viseme.AA), (160, 200, Viseme.EE), (200, 250, Viseme.TD), (250, 300, Viseme.REST)
    ]
    shapes = ShapeTimeline.from_tuples([(0, 50, MouthShape.A), (50, 90, MouthShape.D)])
    assert to_visemes(shapes).values == (Viseme.MBP, Viseme.AA)
    with pytest.raises(TypeError):
        to_visemes([1, 2])


def test_mouth_cues_follow_rhubarb():
    cues = mouth_cues(tl((50, 100, P.HH), (100, 300, P.AY), (300, 400, P.SIL)), end=450)
    assert cues.is_contiguous() and cues.start == 0 and cues.end == 450
    assert [(c.start, c.end, c.value.value) for c in cues] == [
        (0, 50, "X"), (50, 100, "C"), (100, 220, "D"), (220, 300, "B"), (300, 450, "X")
    ]
    assert mouth_cues(tl((0, 80, P.M), (80, 160, P.B))).values == (MouthShape.A,)  # merged


# --- coarticulation ----------------------------------------------------------------------


def _mouth(timeline, t):
    out = coarticulate(to_visemes(timeline), np.asarray(t, dtype=float))
    return {n: out[:, i] for i, n in enumerate(MOUTH_CONTROLS)}


def test_bilabial_closes_the_lips_even_between_open_vowels():
    # A short M (40 ms) squeezed between two long AAs: the jaw wants to be
    # open on both sides, the lips must still meet at the M's middle.
    t = tl((0, 200, P.AA), (200, 240, P.M), (240, 440, P.AA))
    m = _mouth(t, [100, 220, 340])
    assert m["lip_close"][1] >= 0.95
    assert m["lip_close"][0] < 0.05 and m["lip_close"][2] < 0.05
    assert m["jaw_open"][0] > 0.7 and m["jaw_open"][2] > 0.7


def test_lingual_consonant_takes_its_vowels_shape():
    # Coarticulation: T has little say over the lips, so it is rounded
    # between UWs and spread between IYs.
    round_ctx = _mouth(tl((0, 150, P.UW), (150, 210, P.T), (210, 360, P.UW)), [180])
    spread_ctx = _mouth(tl((0, 150, P.IY), (150, 210, P.T), (210, 360, P.IY)), [180])
    assert round_ctx["lip_round"][0] > 0.5 and spread_ctx["lip_round"][0] < 0.1
    assert spread_ctx["lip_width"][0] > 0.4 and round_ctx["lip_width"][0] < -0.2


def test_anticipatory_rounding_starts_before_the_rounded_segment():
    t = tl((0, 300, P.SIL), (300, 400, P.S), (400, 600, P.UW))
    m = _mouth(t, [350])
    assert m["lip_round"][0] > 0.15  # S already rounding towards the UW


def test_blend_is_a_weighted_mean_so_it_stays_within_targets():
    t = tl((0, 100, P.AA), (100, 150, P.B), (150, 300, P.IY), (300, 400, P.W), (400, 500, P.SIL))
    out = coarticulate(to_visemes(t), np.arange(0, 500, 5))
    tg = np.stack([p.target for p in VISEME_POSES.values()])
    assert np.all(out >= tg.min(0) - 1e-6) and np.all(out <= tg.max(0) + 1e-6)


def test_coarticulation_checks_its_arguments():
    v = to_visemes(tl((0, 100, P.AA)))
    with pytest.raises(ValueError, match="plateau"):
        coarticulate(v, np.arange(10), plateau=2)
    with pytest.raises(ValueError, match="sorted"):
        coarticulate(v, np.array([5, 1]))
    far = coarticulate(v, np.array([1e7]))  # far from every segment: rest
    assert np.all(far == 0)


# --- control tracks ---------------------------------------------------------------------


def test_frame_times():
    assert frame_times(100, step=25).tolist() == [0, 25, 50, 75, 100]
    assert frame_times(101, step=25).tolist()[-1] == 125
    assert frame_times(100, fps=30).tolist() == [0, 33, 67, 100]
    assert frame_times(0).tolist() == [0]
    with pytest.raises(ValueError):
        frame_times(100, fps=30, step=10)


def test_control_track_validates_and_interpolates():
    names = CONTROL_NAMES
    v = np.zeros((3, len(names)), np.float32)
    v[:, col("jaw_open")] = [0.0, 1.0, 0.5]
    tr = ControlTrack(np.array([0, 10, 30]), v)
    assert tr.sample(5)[col("jaw_open")] == pytest.approx(0.5)
    assert tr.sample([20, -5, 99])[:, col("jaw_open")] == pytest.approx([0.75, 0.0, 0.5])
    assert tr.sample(5).shape == (len(names),) and tr.sample([1, 2]).dtype == np.float32
    assert not tr.values.flags.writeable
    with pytest.raises(ValueError, match="strictly increasing"):
        ControlTrack(np.array([0, 10, 10]), v)
    with pytest.raises(ValueError, match="shape"):
        ControlTrack(np.array([0, 10]), v)
    with pytest.raises(ValueError, match="NaN"):
        ControlTrack(np.array([0, 10, 30]), np.full_like(v, np.nan))
    with pytest.raises(ValueError, match="no control 'nose'"):
        tr.column("nose")
    clipped = tr.with_columns(jaw_open=np.array([2.0, -1.0, 0.5]))
    assert clipped.column("jaw_open").tolist() == [1.0, 0.0, 0.5]


# --- blinks and idle motion ----------------------------------------------------------------


def test_blink_schedule_is_seeded_reproducible():
    a = blink_schedule(60_000, seed=7)
    assert isinstance(a, BlinkSchedule)
    assert a == blink_schedule(60_000, seed=7)
    assert a != blink_schedule(60_000, seed=8)


def test_blink_rate_and_durations_over_a_long_span():
    minutes = 30
    s = blink_schedule(minutes * 60_000, seed=0)
    rate = len(s) / minutes
    assert 13.5 <= rate <= 16.5
    d = np.array([b.duration for b in s])
    assert d.min() >= 100 and d.max() <= 200
    gaps = s.starts[1:] - s.ends[:-1]
    assert gaps.min() >= 400  # never a double blink


def test_blink_schedule_arguments():
    with pytest.raises(ValueError, match="rate"):
        blink_schedule(1000, rate=0)
    with pytest.raises(ValueError, match="too high"):
        blink_schedule(1000, rate=200)
    assert len(blink_schedule(50)) == 0


def test_add_blinks_closes_both_lids_only_during_blinks():
    sched = BlinkSchedule.from_tuples([(100, 200, 1.0), (1000, 1150, 1.0)])
    track = articulation_track(tl((0, 2000, P.SIL)), frame_times(2000, step=10))
    out = add_blinks(track, sched)
    bl, br = out.column("blink_l"), out.column("blink_r")
    assert np.array_equal(bl, br)
    assert bl.max() == pytest.approx(1.0)
    inside = np.zeros(len(out), bool)
    for b in sched:
        inside |= (out.times >= b.start) & (out.times < b.end)
    assert np.all(bl[~inside] == 0) and bl[inside].max() == pytest.approx(1.0)
    assert np.all(out.column("jaw_open") == track.column("jaw_open"))


def test_idle_motion_is_slight_smooth_and_seeded():
    t = np.arange(0, 120_000, 10)
    m = idle_motion(t, seed=3)
    assert set(m) == {"head_dx", "head_dy", "head_roll"}
    for k, x in m.items():
        assert np.abs(x).max() <= IDLE_AMPLITUDE[k] + 1e-6
        assert np.abs(x).max() > 0.3 * IDLE_AMPLITUDE[k]  # it does move
        # smooth: at most 0.5 Hz, so a 10 ms step moves < 2*pi*0.5*amp*0.01
        assert np.abs(np.diff(x)).max() <= 2 * np.pi * 0.5 * IDLE_AMPLITUDE[k] * 0.01 + 1e-6
    again = idle_motion(t, seed=3)
    assert all(np.array_equal(m[k], again[k]) for k in m)
    assert not np.array_equal(m["head_dx"], idle_motion(t, seed=4)["head_dx"])
    assert all(np.all(v == 0) for v in idle_motion(t, seed=3, scale=0).values())


# --- the glue ---------------------------------------------------------------------------------


def test_control_track_chains_the_passes():
    t = tl((0, 100, P.SIL), (100, 180, P.B), (180, 400, P.AA), (400, 480, P.M), (480, 700, P.SIL))
    tr = control_track(t, fps=30, seed=1)
    assert tr.names == CONTROL_NAMES and tr.times[0] == 0 and tr.times[-1] >= 700
    again = control_track(t, fps=30, seed=1)
    assert np.array_equal(tr.values, again.values)
    bare = control_track(t, step=10, blinks=False, idle=False)
    for k in ("blink_l", "blink_r", "head_dx", "head_dy", "head_roll", "smile"):
        assert np.all(bare.column(k) == 0)
    assert bare.sample(140)[col("lip_close")] >= 0.95
    assert bare.sample(290)[col("jaw_open")] > 0.7
    idle_only = control_track(t, step=10, blinks=False, idle=True, seed=1)
    assert np.abs(idle_only.column("head_roll")).max() > 0
    assert np.array_equal(idle_only.column("jaw_open"), bare.column("jaw_open"))


@pytest.mark.realtime
def test_control_track_accepts_mouth_cues_and_long_input_fast():
    import time

    cues = ShapeTimeline.from_tuples([(0, 50, MouthShape.X), (50, 270, MouthShape.D), (270, 470, MouthShape.A)])
    tr = control_track(cues, step=10, blinks=False, idle=False)
    assert tr.sample(160)[col("jaw_open")] > 0.7 and tr.sample(370)[col("lip_close")] > 0.95
    # Five minutes of 80 ms phonemes at 100 frames/s: linear in length, fast.
    rng = np.random.default_rng(0)
    phones = [p for p in Phoneme]
    rows = [(i * 80, (i + 1) * 80, phones[k]) for i, k in enumerate(rng.integers(0, len(phones), 3750))]
    long = PhonemeTimeline.from_tuples(rows)
    t0 = time.perf_counter()
    tr = control_track(long, step=10, seed=0)
    # Measured 0.3-0.8 s; the bound catches a quadratic pass (100x), not a busy machine (2-5x).
    assert time.perf_counter() - t0 < 30.0
    assert len(tr) == 30_001
