"""Text to speech with espeak-ng, through ctypes: audio plus exact phoneme times.

``espeakng_loader`` ships ``libespeak-ng`` and its data directory; this module
loads the library with ``ctypes``, initialises it once per process in
``AUDIO_OUTPUT_SYNCHRONOUS`` mode with phoneme events enabled, and
synthesises through a callback that collects the samples and the
``espeakEVENT_PHONEME`` events.  Each event's ``sample`` field is the exact
sample index where the phoneme starts (its ``audio_position`` is the same,
truncated to milliseconds), so the timeline is sample-exact before the one
rounding to milliseconds.

espeak-ng keeps its voice, rate and callback in global state, so every call
holds one process-wide lock from setting the voice to the last sample; and
it keeps state between syntheses that no call resets, so each utterance gets
the library freshly loaded (``_Espeak``): one text, voice and rate give the
same samples every time, in any process, in any order.

References
----------
.. [1] espeak-ng, ``src/include/espeak-ng/speak_lib.h`` (the API used here)
   and ``espeak_ng.h`` (``espeak_ng_SetPhonemeEvents``),
   https://github.com/espeak-ng/espeak-ng
"""

from __future__ import annotations

import contextlib
import ctypes
import threading
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .audio import Speech
from .errors import SpeechError, TextError, VoiceError
from .phonemes import Phoneme, from_espeak, from_ipa
from .timeline import PhonemeTimeline, Timed, Timeline, samples_to_ms

__all__ = [
    "synthesize",
    "synthesize_detail",
    "Synthesis",
    "Mark",
    "Word",
    "phonemize",
    "espeak_version",
    "list_voices",
    "MAX_TEXT_CHARS",
    "DEFAULT_VOICE",
    "RATE_RANGE",
]

#: Longest text ``synthesize`` accepts, characters.  One call holds the
#: global espeak lock for its whole duration; a cap keeps a stray paste of a
#: book from freezing every other speaker for minutes (5000 chars is about
#: five minutes of speech).
MAX_TEXT_CHARS = 5000
DEFAULT_VOICE = "en-us"
#: Words per minute espeak-ng accepts (its espeakRATE_MINIMUM..MAXIMUM).
RATE_RANGE = (80, 450)

# speak_lib.h constants
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INIT_PHONEME_EVENTS = 0x0001
_INIT_DONT_EXIT = 0x8000  # return errors instead of calling exit()
_POS_CHARACTER = 1
_CHARS_UTF8 = 1
_SSML = 0x10  # espeakSSML: the text holds SSML tags (<mark name="..."/>)
_EVENT_LIST_TERMINATED = 0
_EVENT_WORD = 1
_EVENT_MARK = 3
_EVENT_PHONEME = 7
_EVENT_SAMPLERATE = 8
_EE_OK = 0
_EE_NOT_FOUND = 2
_PARAM_RATE = 1
_PARAM_PITCH = 3
_BUFFER_MS = 200  # callback granularity; only affects how often it is called


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    # espeak_EVENT from speak_lib.h, in declaration order.
    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),
        ("length", ctypes.c_int),
        ("audio_position", ctypes.c_int),  # ms, truncated
        ("sample", ctypes.c_int),  # exact sample index
        ("user_data", ctypes.c_void_p),
        ("id", _EventId),
    ]


class _Voice(ctypes.Structure):
    _fields_ = [
        ("name", ctypes.c_char_p),
        ("languages", ctypes.c_char_p),
        ("identifier", ctypes.c_char_p),
        ("gender", ctypes.c_ubyte),
        ("age", ctypes.c_ubyte),
        ("variant", ctypes.c_ubyte),
        ("xx1", ctypes.c_ubyte),
        ("score", ctypes.c_int),
        ("spare", ctypes.c_void_p),
    ]


_SynthCallback = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event))


class _Job:
    """What one synthesis collects; the callback appends to the current job."""

    def __init__(self) -> None:
        self.chunks: list[np.ndarray] = []
        self.events: list[tuple[int, bytes]] = []
        self.marks: list[tuple[int, str]] = []  # (sample, name) of each SSML <mark>
        self.words: list[tuple[int, int, int]] = []  # (sample, text position (1-based chars), length)
        self.error: BaseException | None = None


class _Espeak:
    """A freshly loaded espeak-ng library, for one utterance (made and closed under the lock).

    espeak-ng keeps state from one synthesis to the next that no call resets
    (the phase of its pitch flutter, a ``static`` inside ``wavegen.c``'s
    ``AdvanceParameters``; ``espeak_Terminate`` and ``espeak_Initialize``
    leave it), so a second synthesis of a text in a process used to come out
    a few samples off the first.  Each utterance therefore gets the library
    as a new process has it: loaded (``dlopen``), initialised, used, then
    terminated and unloaded (``dlclose``), which drops its static data.  That
    costs about 8 ms.
    """

    def __init__(self) -> None:
        import espeakng_loader

        lib = ctypes.CDLL(espeakng_loader.get_library_path())
        lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        lib.espeak_Initialize.restype = ctypes.c_int
        lib.espeak_SetSynthCallback.argtypes = [_SynthCallback]
        lib.espeak_SetSynthCallback.restype = None
        lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
        lib.espeak_SetVoiceByName.restype = ctypes.c_int
        lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
        lib.espeak_SetParameter.restype = ctypes.c_int
        lib.espeak_Synth.argtypes = [
            ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int,
            ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_uint), ctypes.c_void_p,
        ]
        lib.espeak_Synth.restype = ctypes.c_int
        lib.espeak_ng_SetPhonemeEvents.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.espeak_ng_SetPhonemeEvents.restype = ctypes.c_int
        lib.espeak_Info.argtypes = [ctypes.POINTER(ctypes.c_char_p)]
        lib.espeak_Info.restype = ctypes.c_char_p
        lib.espeak_ListVoices.argtypes = [ctypes.POINTER(_Voice)]
        lib.espeak_ListVoices.restype = ctypes.POINTER(ctypes.POINTER(_Voice))
        data = espeakng_loader.get_data_path().encode()
        rate = lib.espeak_Initialize(_AUDIO_OUTPUT_SYNCHRONOUS, _BUFFER_MS, data, _INIT_PHONEME_EVENTS | _INIT_DONT_EXIT)
        if rate <= 0:
            raise SpeechError(f"espeak-ng failed to initialise (data at {data.decode()})")
        self.lib = lib
        self.sample_rate = int(rate)
        self.job: _Job | None = None
        # Keep the ctypes callback object alive as long as the library may call it.
        self._callback = _SynthCallback(self._on_synth)
        lib.espeak_SetSynthCallback(self._callback)

    def close(self) -> None:
        """Terminate espeak-ng and unload the library, so the next ``_Espeak`` starts from its initial state."""
        import _ctypes

        lib, self.lib = self.lib, None
        if lib is None:
            return
        lib.espeak_Terminate()
        _ctypes.dlclose(lib._handle)

    def _on_synth(self, wav, n, events) -> int:
        job = self.job
        if job is None:
            return 0
        try:
            if wav and n > 0:
                job.chunks.append(np.frombuffer(ctypes.string_at(wav, 2 * n), dtype=np.int16).copy())
            i = 0
            while events[i].type != _EVENT_LIST_TERMINATED:
                ev = events[i]
                if ev.type == _EVENT_PHONEME:
                    job.events.append((int(ev.sample), bytes(ev.id.string)))
                elif ev.type == _EVENT_MARK:
                    # id.name points into espeak-ng's memory only during this call: copy it now.
                    name = ev.id.name
                    job.marks.append((int(ev.sample), name.decode("utf-8", "replace") if name else ""))
                elif ev.type == _EVENT_WORD:
                    job.words.append((int(ev.sample), int(ev.text_position), int(ev.length)))
                elif ev.type == _EVENT_SAMPLERATE and ev.id.number > 0:
                    self.sample_rate = int(ev.id.number)
                i += 1
        except BaseException as e:  # noqa: BLE001 - must not unwind through C
            job.error = e
            return 1  # tells espeak-ng to stop
        return 0


_lock = threading.Lock()  # one espeak-ng in the process at a time (its API is global state)


@contextlib.contextmanager
def _engine():
    """A fresh espeak-ng (``_Espeak``) under the process-wide lock, closed after."""
    with _lock:
        eng = _Espeak()
        try:
            yield eng
        finally:
            eng.close()


def espeak_version() -> str:
    """The espeak-ng library version, e.g. ``"1.52.0"``."""
    with _engine() as eng:
        return eng.lib.espeak_Info(None).decode()


def list_voices() -> list[str]:
    """Identifiers of the installed voices (``"gmw/en-US"`` ...), sorted.

    ``synthesize`` takes a voice *name* as espeak-ng resolves it: a language
    code (``"en-us"``, ``"de"``, ``"fr"``), optionally with a variant
    (``"en-us+f3"``).
    """
    with _engine() as eng:
        arr = eng.lib.espeak_ListVoices(None)
        out = []
        i = 0
        while arr[i]:
            v = arr[i].contents
            out.append((v.identifier or v.name or b"").decode("utf-8", "replace"))
            i += 1
    return sorted(out)


@dataclass(frozen=True)
class VoiceInfo:
    """One installed espeak-ng voice.

    Attributes
    ----------
    language : str
        What ``voice=`` takes to choose it, e.g. ``"en-us"`` (add ``+f3`` ... for a variant): the
        voice file's name, lower case.
    name : str
        Its name, e.g. ``"English (America)"``.
    identifier : str
        espeak-ng's file name of it, e.g. ``"gmw/en-US"``.
    """

    language: str
    name: str
    identifier: str


def voice_table() -> list[VoiceInfo]:
    """Every installed voice, sorted by language code (what ``facemap voices`` prints)."""
    with _engine() as eng:
        arr = eng.lib.espeak_ListVoices(None)
        out = []
        i = 0
        while arr[i]:
            v = arr[i].contents
            ident = (v.identifier or b"").decode("utf-8", "replace")
            # espeak_SetVoiceByName finds a voice by its file's name, in any case: "gmw/en-US" -> "en-us"
            out.append(VoiceInfo(ident.rsplit("/", 1)[-1].lower(), (v.name or b"").decode("utf-8", "replace"),
                                 ident))
            i += 1
    return sorted(out, key=lambda v: (v.language, v.identifier))


#: Where a voice error sends the user.
VOICES_HINT = "run 'facemap voices' for the list"


def check_speakable(text: str) -> None:
    """``TextError`` unless ``text`` has a letter or a digit (emoji, punctuation, symbols alone: nothing to say).

    The texts given to ``synthesize`` and, with their tags taken out, to
    ``facemap.speech.expression.speak`` and the kiosk's ``/say`` pass this.
    """
    if not any(ch.isalnum() for ch in text):
        shown = text if len(text) <= 40 else text[:37] + "..."
        raise TextError(f"text {shown!r} has nothing to say: no letter or digit to speak")


def _check_text(text: str, ssml: bool = False) -> bytes:
    if not isinstance(text, str):
        raise TextError(f"text must be a str, got {type(text).__name__}")
    if not text.strip():
        raise TextError("text is empty: there is nothing to say")
    if len(text) > MAX_TEXT_CHARS:
        raise TextError(
            f"text is {len(text)} characters, over the limit of {MAX_TEXT_CHARS}; split it into several calls"
        )
    if not ssml:  # (SSML's markup has letters: its caller checks the words)
        check_speakable(text)
    # A NUL would end the C string early and silently drop the rest.
    return text.replace("\x00", " ").encode("utf-8")


def _synth(text: str, voice: str, rate: int, pitch: int | None, ipa: bool,
           ssml: bool = False) -> tuple[np.ndarray, int, "_Job"]:
    data = _check_text(text, ssml)
    if not isinstance(voice, str) or not voice.strip():
        raise VoiceError(f"voice must be a non-empty name such as {DEFAULT_VOICE!r}, got {voice!r}")
    if isinstance(rate, bool) or int(rate) != rate or not RATE_RANGE[0] <= rate <= RATE_RANGE[1]:
        raise VoiceError(f"rate must be {RATE_RANGE[0]}-{RATE_RANGE[1]} words per minute, got {rate!r}")
    if pitch is not None and not 0 <= pitch <= 100:
        raise VoiceError(f"pitch must be 0-100, got {pitch!r}")
    with _engine() as eng:
        lib = eng.lib
        if lib.espeak_SetVoiceByName(voice.encode("utf-8")) != _EE_OK:
            raise VoiceError(f"unknown espeak-ng voice {voice!r}; {VOICES_HINT}")
        lib.espeak_SetParameter(_PARAM_RATE, int(rate), 0)
        if pitch is not None:
            lib.espeak_SetParameter(_PARAM_PITCH, int(pitch), 0)
        lib.espeak_ng_SetPhonemeEvents(1, 1 if ipa else 0)
        job = eng.job = _Job()
        try:
            flags = _CHARS_UTF8 | (_SSML if ssml else 0)
            err = lib.espeak_Synth(data, len(data) + 1, 0, _POS_CHARACTER, 0, flags, None, None)
        finally:
            eng.job = None
        if job.error is not None:
            raise SpeechError(f"espeak-ng synthesis callback failed: {job.error}") from job.error
        if err != _EE_OK:
            raise SpeechError(f"espeak-ng synthesis failed with error {err}")
        sample_rate = eng.sample_rate
    audio = np.concatenate(job.chunks) if job.chunks else np.zeros(0, np.int16)
    return audio.astype(np.int16, copy=False), sample_rate, job


def _timeline(events: list[tuple[int, bytes]], n_samples: int, sample_rate: int, ipa: bool) -> PhonemeTimeline:
    """Phoneme events (sample, symbol) -> gap-free timeline over the whole audio."""
    # Each phoneme lasts from its event to the next one; the last ("_", the
    # end pause) runs to the end of the audio.  Zero-length events (several
    # at one sample, e.g. a pause mark at a word start) are dropped.
    marks: list[tuple[int, tuple[Phoneme, ...]]] = []
    for sample, raw in events:
        sym = raw.decode("utf-8", "ignore")  # an 8-byte name can cut a UTF-8 letter
        if ipa:
            phs = from_ipa(sym, fallback=Phoneme.AH) if sym.strip() else (Phoneme.SIL,)
            phs = phs or (Phoneme.SIL,)
        else:
            phs = from_espeak(sym)
        marks.append((min(max(sample, 0), n_samples), phs))
    rows: list[tuple[int, int, tuple[Phoneme, ...]]] = []
    first = marks[0][0] if marks else n_samples
    if first > 0:
        rows.append((0, first, (Phoneme.SIL,)))
    for i, (s, phs) in enumerate(marks):
        e = marks[i + 1][0] if i + 1 < len(marks) else n_samples
        if e > s:
            rows.append((s, e, phs))
    out: list[Timed[Phoneme]] = []
    for s, e, phs in rows:
        a, b = samples_to_ms(s, sample_rate), samples_to_ms(e, sample_rate)
        # Several phonemes from one symbol ("ʊɹ" -> UH R) share its span evenly.
        cuts = [a + (b - a) * k // len(phs) for k in range(len(phs) + 1)]
        for k, ph in enumerate(phs):
            if cuts[k + 1] <= cuts[k]:
                continue
            if out and out[-1].end == cuts[k] and out[-1].value is ph and ph.is_silence:
                out[-1] = Timed(out[-1].start, cuts[k + 1], ph)  # one pause, not three
            else:
                out.append(Timed(cuts[k], cuts[k + 1], ph))
    return PhonemeTimeline(tuple(out))


def synthesize(
    text: str,
    *,
    voice: str = DEFAULT_VOICE,
    rate: int = 175,
    pitch: int | None = None,
    symbols: Literal["ipa", "espeak"] = "ipa",
) -> Speech:
    """Speak ``text`` with espeak-ng; return the audio and its phoneme timeline.

    Parameters
    ----------
    text : str
        UTF-8 text, at most ``MAX_TEXT_CHARS`` characters.
    voice : str
        espeak-ng voice name: a language code such as ``"en-us"`` (default),
        ``"en"``, ``"de"``, ``"fr"``, optionally ``+variant`` (``"en-us+f3"``).
    rate : int
        Speaking rate, words per minute, within ``RATE_RANGE``.
    pitch : int, optional
        Base pitch 0-100 (espeak-ng's default is 50).
    symbols : {"ipa", "espeak"}
        Which phoneme names to ask espeak-ng for: ``"ipa"`` (default; means
        the same in every language, mapped by ``from_ipa``, unknown letters
        fall back to ``AH``) or ``"espeak"`` (English mnemonics, mapped by
        ``from_espeak``; English voices only).

    Returns
    -------
    Speech
        ``audio`` int16 (S,), ``sample_rate`` (22050 for the bundled voices),
        and a gap-free ``timeline`` from 0 to the end of the audio in ms.

    Raises
    ------
    TextError
        If ``text`` is empty, whitespace, longer than ``MAX_TEXT_CHARS``, or
        has nothing to say (no letter or digit: punctuation, symbols or emoji
        only; or all silence).
    VoiceError
        If the voice is unknown (the message names it) or rate/pitch are out
        of range.
    """
    return synthesize_detail(text, voice=voice, rate=rate, pitch=pitch, symbols=symbols).speech


def synthesize_detail(
    text: str,
    *,
    voice: str = DEFAULT_VOICE,
    rate: int = 175,
    pitch: int | None = None,
    symbols: Literal["ipa", "espeak"] = "ipa",
    ssml: bool = False,
) -> "Synthesis":
    """``synthesize`` with what else espeak-ng reports: marks, words and stress.

    Parameters
    ----------
    text : str
        As for ``synthesize``; with ``ssml`` it is SSML (the caller escapes
        ``<``, ``&`` ... in the words, see ``facemap.speech.tags``).
    voice, rate, pitch, symbols
        As for ``synthesize``.
    ssml : bool
        Pass the text to espeak-ng as SSML (its ``espeakSSML`` flag), so a
        ``<mark name="..."/>`` gives a mark event at the sample where the
        speech reaches it.

    Returns
    -------
    Synthesis
        ``speech`` (the same ``Speech`` ``synthesize`` gives), ``marks``,
        ``words`` and ``stress``.
    """
    if symbols not in ("ipa", "espeak"):
        raise ValueError(f"symbols must be 'ipa' or 'espeak', got {symbols!r}")
    ipa = symbols == "ipa"
    audio, sr, job = _synth(text, voice, rate, pitch, ipa, ssml)
    events = job.events
    if audio.size == 0:
        raise TextError(f"espeak-ng produced no audio for {text[:40]!r}")
    timeline = _timeline(events, audio.size, sr, ipa)
    if all(it.value.is_silence for it in timeline):
        shown = text if len(text) <= 40 else text[:37] + "..."
        raise TextError(f"text {shown!r} has nothing to say: no word or symbol espeak-ng can speak")
    n = audio.size
    marks = tuple(Mark(name, min(max(s, 0), n), samples_to_ms(min(max(s, 0), n), sr)) for s, name in job.marks)
    words = tuple(Word(min(max(s, 0), n), samples_to_ms(min(max(s, 0), n), sr), pos, length)
                  for s, pos, length in job.words)
    return Synthesis(Speech(audio, sr, timeline), marks, words, _stress(events, n, sr))


@dataclass(frozen=True)
class Mark:
    """An SSML ``<mark name="..."/>`` as espeak-ng reached it.

    Attributes
    ----------
    name : str
    sample : int
        Sample index of the event (espeak-ng's ``espeak_EVENT.sample``).
    ms : int
        The same, rounded to milliseconds.
    """

    name: str
    sample: int
    ms: int


@dataclass(frozen=True)
class Word:
    """A word start (``espeakEVENT_WORD``): where in the audio and in the text.

    Attributes
    ----------
    sample, ms : int
        Where its sound starts, samples and milliseconds.
    text_position : int
        1-based character position in the text espeak-ng was given.
    length : int
        Characters.
    """

    sample: int
    ms: int
    text_position: int
    length: int


@dataclass(frozen=True)
class Synthesis:
    """What one espeak-ng call gave.

    Attributes
    ----------
    speech : Speech
    marks : tuple of Mark
        In the order espeak-ng reported them (the order of the text).
    words : tuple of Word
    stress : Timeline of int
        The stressed vowels: 1 = primary stress (espeak-ng's ``ˈ`` / ``'``),
        2 = secondary (``ˌ`` / ``,``), each over its vowel's span, ms.
    """

    speech: Speech
    marks: tuple[Mark, ...]
    words: tuple[Word, ...]
    stress: Timeline


def _stress(events: list[tuple[int, bytes]], n_samples: int, sample_rate: int) -> Timeline:
    """Stressed phoneme events -> Timeline[int] (1 primary, 2 secondary), each to the next event."""
    rows: list[Timed[int]] = []
    for i, (s, raw) in enumerate(events):
        sym = raw.decode("utf-8", "ignore")
        level = 1 if ("ˈ" in sym or "'" in sym) else 2 if ("ˌ" in sym or "," in sym) else 0
        if not level:
            continue
        e = events[i + 1][0] if i + 1 < len(events) else n_samples
        a = samples_to_ms(min(max(s, 0), n_samples), sample_rate)
        b = samples_to_ms(min(max(e, 0), n_samples), sample_rate)
        if b > a and (not rows or a >= rows[-1].end):
            rows.append(Timed(a, b, level))
    return Timeline(tuple(rows))


def phonemize(text: str, *, voice: str = DEFAULT_VOICE) -> tuple[Phoneme, ...]:
    """The phonemes espeak-ng would say for ``text``, silences left out.

    Used to give the forced aligner pronunciations for words its dictionary
    lacks.
    """
    sp = synthesize(text, voice=voice)
    return tuple(it.value for it in sp.timeline if not it.value.is_silence)
