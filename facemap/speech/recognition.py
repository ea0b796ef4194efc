"""Phonemes from recorded speech with pocketsphinx 5: forced alignment or phone recognition.

With a transcript, ``align`` runs pocketsphinx's two-pass forced alignment
(word alignment, then phone alignment inside the words) against the en-US
acoustic model and CMUdict that the ``pocketsphinx`` wheel ships; words the
dictionary lacks get a pronunciation from espeak-ng.  Without one,
``recognize`` runs allphone search with the shipped phone n-gram
(``en-us-phone.lm.bin``): less exact, but needs nothing but the audio.

Both take any sample rate and resample to the model's 16 kHz mono int16,
pad 300 ms of quiet at each end, and add a trace of seeded dither: pocketsphinx normalises its features per
utterance, and exact digital silence (as in synthetic or edited audio)
makes those statistics degenerate.

Both return a ``PhonemeTimeline`` (milliseconds, gap-free from 0 to the end
of the audio); ``recognize_file`` reads a file and returns a ``Speech``.

References
----------
.. [1] D. Huggins-Daines et al., "PocketSphinx: A free, real-time continuous
   speech recognition system for hand-held devices", ICASSP 2006.
.. [2] pocketsphinx 5 Python API, ``Decoder.set_align_text``,
   ``Decoder.set_alignment``, ``Decoder.get_alignment``,
   ``Decoder.add_allphone_file`` (docstrings of the installed package).
"""

from __future__ import annotations

import os
import re

import numpy as np

from .audio import Speech, dither, read_audio, resample
from .errors import AlignmentError, NoSpeechError
from .phonemes import Phoneme, from_arpabet
from .timeline import PhonemeTimeline, Timed, samples_to_ms

__all__ = ["align", "recognize", "recognize_file", "MODEL_RATE", "SILENCE_PEAK"]

#: Sample rate of the en-US acoustic model, Hz.
MODEL_RATE = 16000
#: Audio whose absolute peak (after removing DC) is at or below this many
#: int16 steps (about -50 dBFS) counts as silence.
SILENCE_PEAK = 100
_FRAME_MS = 10  # pocketsphinx's default frame rate is 100/s
# Silence added at both ends before decoding.  The state-level alignment pass
# fails ("Alignment failed in frame N") when speech runs up to the last
# frames and the closing silence word gets no frames; a margin of quiet at
# each end gives the utterance-boundary silences room.  Times are shifted back.
_PAD_MS = 300

def _decoder(kind: str):
    """A fresh decoder for each call.

    Loading costs 0.1-0.2 s, but a reused decoder carries state from the
    previous utterance (feature normalisation, search) that changes later
    results, and in alignment mode can make a good alignment fail, so
    results would depend on call history.  Fresh decoders are also
    thread-safe without a lock.
    """
    from ..extras import require

    ps = require("pocketsphinx")
    Decoder, get_model_path = ps.Decoder, ps.get_model_path

    if kind == "align":
        return Decoder(samprate=MODEL_RATE, lm=None, loglevel="FATAL")
    return Decoder(samprate=MODEL_RATE, allphone=get_model_path("en-us-phone.lm.bin"), loglevel="FATAL")


def _prepare(audio: np.ndarray, sample_rate: int, seed: int) -> np.ndarray:
    a = np.asarray(audio)
    if a.ndim != 1:
        raise ValueError(f"audio must be mono, shape (S,), got {a.shape}")
    if a.dtype != np.int16:
        raise ValueError(f"audio must be int16, got {a.dtype}")
    if isinstance(sample_rate, bool) or int(sample_rate) != sample_rate or sample_rate <= 0:
        raise ValueError(f"sample_rate must be a positive integer, got {sample_rate!r}")
    if a.size < sample_rate // 10:
        raise NoSpeechError(f"audio is only {a.size} samples ({samples_to_ms(a.size, int(sample_rate))} ms): too short to hold speech")
    centred = a.astype(np.float64) - a.mean()
    if np.max(np.abs(centred)) <= SILENCE_PEAK:
        raise NoSpeechError(
            f"no speech found: the audio is silent (peak {np.max(np.abs(centred)):.0f} of 32768, "
            f"at most {SILENCE_PEAK} counts as silence)"
        )
    pad = np.zeros(MODEL_RATE * _PAD_MS // 1000, np.int16)
    return dither(np.concatenate([pad, resample(a, int(sample_rate), MODEL_RATE), pad]), seed=seed)


def _phone(name: str) -> Phoneme:
    try:
        return from_arpabet(name)
    except ValueError:
        return Phoneme.SIL  # noise fillers and anything else non-phonetic


def _finish(rows: list[tuple[int, int, Phoneme]], end: int, what: str) -> PhonemeTimeline:
    """Frame rows -> gap-free timeline over [0, end), gaps and fillers as one SIL each."""
    out: list[Timed[Phoneme]] = []

    def push(s: int, e: int, ph: Phoneme) -> None:
        if ph.is_silence:
            ph = Phoneme.SIL
            if out and out[-1].value is Phoneme.SIL and out[-1].end == s:
                out[-1] = Timed(out[-1].start, e, ph)
                return
        out.append(Timed(s, e, ph))

    pos = 0
    for s, e, ph in rows:
        s, e = max(s, pos), min(e, end)  # the padding is cut off here
        if e <= s:
            continue
        if s > pos:
            push(pos, s, Phoneme.SIL)
        push(s, e, ph)
        pos = e
    if pos < end:
        push(pos, end, Phoneme.SIL)
    tl = PhonemeTimeline(tuple(out))
    if not tl.without_silence():
        raise NoSpeechError(f"no speech found: {what} found only silence and noise")
    return tl


_WORD = re.compile(r"[a-z0-9]+(?:'[a-z0-9]+)*'?")


def _words(transcript: str) -> list[str]:
    # CMUdict is lower case, keeps apostrophes (you're, dog's) and has no
    # punctuation entries, so everything but letters, digits and inner
    # apostrophes separates words.
    t = transcript.lower().replace("\u2019", "'").replace("\u2018", "'")
    return _WORD.findall(t)


def align(
    audio: np.ndarray,
    sample_rate: int,
    transcript: str,
    *,
    seed: int = 0,
) -> PhonemeTimeline:
    """Forced alignment of ``transcript`` to ``audio``: a phoneme timeline.

    Parameters
    ----------
    audio : ndarray of shape (S,), int16
        Mono speech, any sample rate.
    sample_rate : int
        Hz.
    transcript : str
        What is said, English; punctuation is ignored.  Words missing from
        CMUdict are pronounced by espeak-ng (``en-us``).
    seed : int
        Seed of the dither noise.

    Returns
    -------
    PhonemeTimeline
        ARPAbet phonemes (10 ms resolution), SIL in pauses, from 0 to the
        end of the audio.

    Raises
    ------
    NoSpeechError
        If the audio is silent.
    AlignmentError
        If the transcript is empty or cannot be aligned to the audio.
    """
    words = _words(transcript)
    if not words:
        raise AlignmentError(f"transcript {transcript!r} has no words to align")
    pcm = _prepare(audio, sample_rate, seed).tobytes()
    end = samples_to_ms(np.asarray(audio).size, int(sample_rate))
    dec = _decoder("align")
    for w in dict.fromkeys(words):  # first-seen order, not hash order
        if dec.lookup_word(w) is None:
            dec.add_word(w, _pronounce(w), True)
    try:
        dec.set_align_text(" ".join(words))
        dec.start_utt()
        dec.process_raw(pcm, full_utt=True)
        dec.end_utt()
        dec.set_alignment()
        dec.start_utt()
        dec.process_raw(pcm, full_utt=True)
        dec.end_utt()
        alignment = dec.get_alignment()
    except RuntimeError:  # pocketsphinx's own words ("Failed to set up sub-word alignment") say less
        alignment = None
    if alignment is None:
        shown = " ".join(words)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise AlignmentError(f"could not align the transcript {shown!r} to the audio: does it say what the "
                             "recording says? (without --text the speech is recognised instead)")
    rows = [
        (p.start * _FRAME_MS - _PAD_MS, (p.start + p.duration) * _FRAME_MS - _PAD_MS, _phone(p.name))
        for p in alignment.phones()
    ]
    return _finish(rows, end, "alignment")


def _pronounce(word: str) -> str:
    from .tts import phonemize

    try:
        phs = phonemize(word)
    except ValueError as e:
        raise AlignmentError(f"word {word!r} is not in the dictionary and espeak-ng cannot say it: {e}") from None
    if not phs:
        raise AlignmentError(f"word {word!r} is not in the dictionary and has no pronunciation")
    return " ".join(p.value for p in phs)


def recognize(audio: np.ndarray, sample_rate: int, *, seed: int = 0) -> PhonemeTimeline:
    """Phoneme recognition (no transcript): pocketsphinx allphone search.

    Parameters
    ----------
    audio : ndarray of shape (S,), int16
        Mono speech, any sample rate.
    sample_rate : int
        Hz.
    seed : int
        Seed of the dither noise.

    Returns
    -------
    PhonemeTimeline
        From 0 to the end of the audio, 10 ms resolution.

    Raises
    ------
    NoSpeechError
        If the audio is silent or nothing but silence is recognised.
    """
    pcm = _prepare(audio, sample_rate, seed).tobytes()
    end = samples_to_ms(np.asarray(audio).size, int(sample_rate))
    dec = _decoder("allphone")
    dec.start_utt()
    dec.process_raw(pcm, full_utt=True)
    dec.end_utt()
    # Segment frames are inclusive at both ends.
    rows = [
        (s.start_frame * _FRAME_MS - _PAD_MS, (s.end_frame + 1) * _FRAME_MS - _PAD_MS, _phone(s.word))
        for s in dec.seg()
    ]
    return _finish(rows, end, "phoneme recognition")


def recognize_file(path: str | os.PathLike, transcript: str | None = None, *, seed: int = 0) -> Speech:
    """Read an audio file and get its phonemes: aligned if a transcript is given.

    Parameters
    ----------
    path : str or path-like
        WAV, or any format ffmpeg reads.
    transcript : str, optional
        What is said; with it ``align`` is used, without it ``recognize``.
    seed : int
        Seed of the dither noise.

    Returns
    -------
    Speech
        The file's audio (mono int16 at its own rate) and the timeline.

    Raises
    ------
    AudioError
        If the file is missing, corrupt or unreadable.
    NoSpeechError
        If it is silent.
    """
    audio, rate = read_audio(path)
    try:
        if transcript is None:
            tl = recognize(audio, rate, seed=seed)
        else:
            tl = align(audio, rate, transcript, seed=seed)
    except (NoSpeechError, AlignmentError) as e:
        raise type(e)(f"{path}: {e}") from None  # which recording it was
    return Speech(audio, rate, tl)
