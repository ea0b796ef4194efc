"""espeak-ng TTS through ctypes: real synthesis, real phoneme events."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES
from facemap.speech import (
    MAX_TEXT_CHARS,
    Phoneme,
    PhonemeTimeline,
    Speech,
    TextError,
    VoiceError,
    control_track,
    espeak_version,
    list_voices,
    phonemize,
    samples_to_ms,
    synthesize,
)

P = Phoneme
col = CONTROL_NAMES.index
BILABIALS = {P.P, P.B, P.M}
#: jaw_open at the middle of an open vowel (AA) must be at least this.
OPEN_JAW = 0.6


@pytest.fixture(scope="module")
def bob():
    return synthesize("Bob bought a map.")


def test_speech_has_audio_and_a_timeline(bob):
    assert isinstance(bob, Speech) and isinstance(bob.timeline, PhonemeTimeline)
    assert bob.audio.dtype == np.int16 and bob.audio.ndim == 1
    assert bob.sample_rate == 22050
    assert np.abs(bob.audio.astype(int)).max() > 3000  # it says something
    said = [t.value for t in bob.timeline.without_silence()]
    assert said == [P.B, P.AA, P.B, P.B, P.AO, P.T, P.AH, P.M, P.AE, P.P]


def test_timeline_is_monotone_non_overlapping_and_spans_the_audio(bob):
    tl = bob.timeline
    starts, ends = tl.starts, tl.ends
    assert np.all(ends > starts)
    assert np.all(starts[1:] >= ends[:-1]) and tl.is_contiguous()
    assert tl.start == 0
    assert abs(tl.end - samples_to_ms(bob.audio.size, bob.sample_rate)) <= 2
    assert abs(tl.end - 1000 * bob.audio.size / bob.sample_rate) <= 2


def test_bilabials_close_the_lips_and_open_vowels_open_the_jaw(bob):
    track = control_track(bob.timeline, step=10, blinks=False, idle=False)
    bil = [t for t in bob.timeline if t.value in BILABIALS]
    assert len(bil) == 5
    for t in bil:
        assert track.sample(t.middle)[col("lip_close")] >= 0.95, t
    aa = [t for t in bob.timeline if t.value is P.AA]
    assert aa
    for t in aa:
        v = track.sample(t.middle)
        assert v[col("jaw_open")] > OPEN_JAW, t
        assert v[col("lip_close")] < 0.05


def test_bilabials_hold_with_blinks_idle_and_video_frame_rates():
    sp = synthesize("Maybe Pam bombed the bumpy map, but Bob made more money.")
    track = control_track(sp.timeline, step=5, seed=3)
    for t in sp.timeline:
        if t.value in BILABIALS:
            assert track.sample(t.middle)[col("lip_close")] >= 0.95, t


def test_ipa_and_espeak_mnemonics_give_the_same_phonemes():
    text = "She sees the thin red fox, which jumped over the lazy dog's church. Yes, I know you're there!"
    a = synthesize(text, symbols="ipa").timeline
    b = synthesize(text, symbols="espeak").timeline
    assert [t.value for t in a] == [t.value for t in b]


@pytest.mark.parametrize(
    "voice, text, expect",
    [
        ("de", "Guten Morgen", {P.G, P.UW, P.T, P.N, P.M, P.AO}),
        ("fr", "Bonjour Marie", {P.B, P.ZH, P.UW, P.M, P.AA, P.IY}),
        ("es", "Hola, buenos días", {P.L, P.AA, P.B, P.N, P.S, P.DH, P.IY}),  # días: intervocalic ð
        ("en-gb-x-rp", "Hello there", {P.HH, P.L, P.DH}),
    ],
)
def test_other_languages(voice, text, expect):
    sp = synthesize(text, voice=voice)
    said = {t.value for t in sp.timeline}
    assert expect <= said, said
    assert sp.timeline.is_contiguous() and abs(sp.timeline.end - sp.duration) <= 2


def test_rate_changes_duration():
    slow = synthesize("Bob bought a map.", rate=100)
    fast = synthesize("Bob bought a map.", rate=300)
    assert slow.duration > 1.8 * fast.duration


@pytest.mark.parametrize("text", ["", "   ", "\n\t "])
def test_empty_text_is_an_error(text):
    with pytest.raises(TextError, match="text is empty"):
        synthesize(text)


def test_huge_text_is_an_error_naming_the_limit():
    with pytest.raises(TextError, match=rf"over the limit of {MAX_TEXT_CHARS}"):
        synthesize("la " * 2000)


def test_unknown_voice_is_an_error_naming_it():
    with pytest.raises(VoiceError, match="unknown espeak-ng voice 'no-such-voice'"):
        synthesize("hello", voice="no-such-voice")
    with pytest.raises(ValueError):  # VoiceError is a ValueError
        synthesize("hello", voice="")
    assert synthesize("hello").timeline  # and the engine still works


def test_bad_rate_is_an_error():
    with pytest.raises(VoiceError, match="rate must be 80-450"):
        synthesize("hello", rate=20)


def test_concurrent_calls_are_serialised():
    """Four threads synthesising at once each get what one call alone gets: espeak-ng's state is not shared."""
    texts = ["One two three.", "Four five six seven."]
    alone = [synthesize(t) for t in texts]
    results: dict[int, Speech] = {}

    def speak(i):
        results[i] = synthesize(texts[i % 2])

    threads = [threading.Thread(target=speak, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert sorted(results) == [0, 1, 2, 3]
    for i, sp in results.items():
        ref = alone[i % 2]
        assert [t.value for t in sp.timeline.without_silence()] == [t.value for t in ref.timeline.without_silence()]
        # the length of its own text (espeak-ng's varies by a few per cent a call; the other text's is 75 % longer)
        assert sp.audio.size == pytest.approx(ref.audio.size, rel=0.05)
        assert abs(sp.timeline.end - sp.duration) <= 2


def test_phonemize_and_info():
    assert phonemize("map") == (P.M, P.AE, P.P)
    assert espeak_version().count(".") == 2
    voices = list_voices()
    assert len(voices) > 50 and any("en-US" in v for v in voices)
