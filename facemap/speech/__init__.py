"""facemap.speech: what is said, when, and what the face does meanwhile.

Phoneme sources (espeak-ng TTS, pocketsphinx alignment/recognition, timeline
files) all produce a ``PhonemeTimeline`` (or, for mouth-cue files, a
``ShapeTimeline``); pure passes turn it into a ``ControlTrack`` of control
vectors (``facemap.rig.control``) for ``facemap.rig``::

    speech = synthesize("Bob bought a map.")
    track = control_track(speech.timeline, fps=30, seed=0)
    track.sample(500)          # control vector (C,) at 0.5 s

Every time is an integer number of milliseconds (see
``facemap.speech.timeline``).

Modules: ``phonemes`` (ARPAbet ``Phoneme`` and maps from IPA/espeak-ng),
``timeline`` (``Timed``, ``Timeline``, ``PhonemeTimeline``), ``shapes``
(Rhubarb ``MouthShape``, ``mouth_cues``), ``visemes`` (``Viseme`` poses),
``coarticulation`` (Cohen-Massaro dominance blending), ``track``
(``ControlTrack``), ``blinks``, ``idle``, ``pipeline`` (``control_track``),
``audio`` (``Speech``, file reading), ``tts`` (espeak-ng), ``recognition``
(pocketsphinx), ``formats`` (Rhubarb/Moho/Papagayo/TextGrid files),
``tags`` (inline ``[smile]`` tags), ``expression`` (expression tracks,
``speak``: tagged text timed by SSML marks), ``motion`` (speech-driven
nods, brows, turns; ``--motion``), ``gaze`` (saccades, fixations,
pursuit), ``errors``.
"""

from __future__ import annotations

from .audio import Speech, dither, read_audio, resample, to_mono_int16, write_wav
from .blinks import BlinkSchedule, add_blinks, blink_curve, blink_schedule
from .closure import close_bilabials
from .coarticulation import articulation_track, coarticulate, dominance
from .errors import (
    AlignmentError,
    AudioError,
    NoSpeechError,
    SpeechError,
    TextError,
    TimelineFormatError,
    UnknownPhonemeError,
    VoiceError,
)
from .formats import (
    TIMELINE_FORMATS,
    detect_format,
    format_timeline,
    parse_timeline,
    read_timeline,
    write_timeline,
)
from .idle import IDLE_AMPLITUDE, add_idle, idle_motion
from .phonemes import (
    ESPEAK_EN_TO_ARPABET,
    IPA_TO_ARPABET,
    SILENCES,
    VOWELS,
    Phoneme,
    from_arpabet,
    from_espeak,
    from_ipa,
)
from .expression import DEFAULT_RAMP, ExpressionEvent, ExpressionTrack, Said, add_expressions, speak
from .gaze import GazeConfig, Pursuit, PursuitConfig, add_gaze, gaze_schedule
from .motion import MOTION_LEVELS, MotionConfig, accents, add_speech_motion
from .pipeline import control_track
from .tags import TagError, parse_tags
from .recognition import align, recognize, recognize_file
from .shapes import PRESTON_BLAIR, MouthShape, ShapeTimeline, mouth_cues, phoneme_shapes, shape_from_name
from .timeline import PhonemeTimeline, Timed, Timeline, ms_to_samples, samples_to_ms
from .track import ControlTrack, frame_times
from .tts import (DEFAULT_VOICE, MAX_TEXT_CHARS, RATE_RANGE, Synthesis, espeak_version, list_voices, phonemize,
                  synthesize, synthesize_detail)
from .visemes import (
    MOUTH_CONTROLS,
    PHONEME_VISEMES,
    SHAPE_VISEMES,
    VISEME_POSES,
    Viseme,
    VisemePose,
    VisemeTimeline,
    to_visemes,
)

__all__ = [
    # phonemes
    "Phoneme", "VOWELS", "SILENCES", "from_arpabet", "from_ipa", "from_espeak",
    "IPA_TO_ARPABET", "ESPEAK_EN_TO_ARPABET",
    # timelines
    "Timed", "Timeline", "PhonemeTimeline", "samples_to_ms", "ms_to_samples",
    # mouth shapes and visemes
    "MouthShape", "ShapeTimeline", "mouth_cues", "phoneme_shapes", "shape_from_name", "PRESTON_BLAIR",
    "Viseme", "VisemePose", "VisemeTimeline", "VISEME_POSES", "PHONEME_VISEMES", "SHAPE_VISEMES",
    "MOUTH_CONTROLS", "to_visemes",
    # passes
    "dominance", "coarticulate", "articulation_track", "close_bilabials",
    "BlinkSchedule", "blink_schedule", "blink_curve", "add_blinks",
    "idle_motion", "add_idle", "IDLE_AMPLITUDE",
    "ControlTrack", "frame_times", "control_track",
    # expressions, gaze, speech motion
    "parse_tags", "TagError", "speak", "Said", "ExpressionEvent", "ExpressionTrack", "add_expressions", "DEFAULT_RAMP",
    "GazeConfig", "gaze_schedule", "add_gaze", "Pursuit", "PursuitConfig",
    "MotionConfig", "MOTION_LEVELS", "accents", "add_speech_motion",
    # sources
    "Speech", "synthesize", "synthesize_detail", "Synthesis", "phonemize", "list_voices", "espeak_version",
    "DEFAULT_VOICE", "MAX_TEXT_CHARS", "RATE_RANGE",
    "align", "recognize", "recognize_file",
    "read_audio", "write_wav", "resample", "dither", "to_mono_int16",
    # files
    "TIMELINE_FORMATS", "detect_format", "read_timeline", "parse_timeline", "write_timeline", "format_timeline",
    # errors
    "SpeechError", "UnknownPhonemeError", "VoiceError", "TextError", "AudioError",
    "NoSpeechError", "AlignmentError", "TimelineFormatError",
]
