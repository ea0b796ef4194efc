"""One text, one waveform: espeak-ng's state does not leak from one synthesis into the next."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from facemap.speech import synthesize
from facemap.speech.tts import synthesize_detail, voice_table

TEXT = "Hello there, how are you today?"
OTHERS = ["One.", "The quick brown fox jumps over the lazy dog.", "Bonjour tout le monde.", "A", "Numbers 1 2 3."]


def test_one_text_five_times_between_other_texts_gives_the_same_samples():
    first = synthesize(TEXT)
    for k, other in enumerate(OTHERS):
        synthesize(other, voice="fr" if other.startswith("Bonjour") else "en-us", rate=120 + 40 * k)
        again = synthesize(TEXT)
        np.testing.assert_array_equal(again.audio, first.audio)
        assert again.timeline == first.timeline


def test_the_same_samples_as_a_fresh_process():
    """What this process (after whatever ran before) says is what a new process says first."""
    code = ("import sys, hashlib\nfrom facemap.speech import synthesize\n"
            f"sys.stdout.write(hashlib.sha256(synthesize({TEXT!r}).audio.tobytes()).hexdigest())")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    fresh = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    import hashlib

    synthesize("Something else first.")
    assert hashlib.sha256(synthesize(TEXT).audio.tobytes()).hexdigest() == fresh.stdout


def test_details_repeat_too():
    a = synthesize_detail(TEXT)
    synthesize("Other words.")
    b = synthesize_detail(TEXT)
    assert a.words == b.words and a.stress == b.stress


def test_voice_table_lists_what_voice_takes():
    voices = voice_table()
    codes = {v.language for v in voices}
    assert {"en-us", "de", "fr", "en"} <= codes and len(voices) > 50
    us = next(v for v in voices if v.language == "en-us")
    assert "English" in us.name and us.identifier
    for code in ("de", "fr", "en-gb-scotland", us.language):  # each listed code is a voice synthesize accepts
        assert synthesize("a", voice=code).audio.size > 0
