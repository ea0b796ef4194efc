"""CLI commands that make the face speak: ``speak``, ``lipsync``, ``animate``, ``phonemes``.

Every phoneme source (text to speech, recorded speech, timeline files) gives
a timeline; the same pass chain turns it into a control track and the same
renderer and encoder make the MP4.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .args import (VIDEO_SIZE_HELP, add_fit_options, number, parse_video_size, read_text_arg,
                   seed, video_path, words_per_minute)
from ..errors import FacemapError, UsageError


def _video_args(p: argparse.ArgumentParser, *, output: bool = True) -> None:
    """The options of a clip (``export-web`` takes them too, with its own ``-o``)."""
    if output:
        p.add_argument("-o", "--output", required=True, type=video_path,
                       help="video to write: .mp4 (or .mov, .mkv, .m4v), H.264 + AAC")
    add_fit_options(p)
    p.add_argument("--fps", type=number(1, 120, unit="frames per second"), default=30.0,
                   help="frames per second, 1-120 (default 30)")
    p.add_argument("--size", type=parse_video_size,
                   help=f"video size {VIDEO_SIZE_HELP} (default: the photo's, up to 1920x1080)")
    p.add_argument("--msaa", type=int, choices=(0, 4), default=0, help="multisample anti-aliasing")
    p.add_argument("--no-blinks", action="store_true", help="do not blink")
    p.add_argument("--no-idle", action="store_true", help="no idle head motion or idle gaze")
    p.add_argument("--motion", choices=("none", "subtle", "lively"), default="subtle",
                   help="head, brow and eye motion besides the mouth: none (no idle or speech motion), "
                        "subtle (default) or lively")
    p.add_argument("--expression-ramp", type=number(0, 10_000, integer=True, unit="ms"), default=250, metavar="MS",
                   help="time an expression ([smile] ...) takes to come and go, ms (default 250)")
    p.add_argument("--seed", type=seed, default=0, help="seed of blinks, idle and speech motion (0 to 2**32-1)")
    p.add_argument("--cues", type=cues_path,
                   help="also write the mouth cues (.tsv, .json or .dat), timed as in the video "
                        "(expressions: in the .json, or in NAME.expr.tsv beside the others)")
    p.add_argument("--lead-in", type=number(0, 10_000, integer=True, unit="ms"), metavar="MS", help="rest before the speech, ms (default 100, "
                   "at least two frames)")
    p.add_argument("--tail", type=number(0, 10_000, integer=True, unit="ms"), metavar="MS", help="rest after the mouth has settled, ms (default 200, "
                   "at least two frames)")


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("speak", help="a video of the face saying TEXT (text to speech)",
                       description="Synthesize TEXT with espeak-ng and render the photo's face saying it, "
                                   "to an MP4 with sound. Inline tags set expressions where they stand: "
                                   "[smile] [sad] [surprise] [angry] [disgust] [raise brows] [frown] [neutral] "
                                   "[look left|right|up|down|at me], optional intensity [smile 0.5]; [[ is a "
                                   "literal [.")
    p.add_argument("photo")
    p.add_argument("text", help="what to say, with optional [tags] (or @FILE to read it from a file)")
    p.add_argument("--voice", default="en-us", help="espeak-ng voice (default en-us), e.g. en, de, fr, en-us+f3")
    p.add_argument("--rate", type=words_per_minute, default=175, help="words per minute (default 175)")
    _video_args(p)
    p.set_defaults(func=_cmd_speak)

    p = sub.add_parser("lipsync", help="a video of the face saying a recorded SPEECH file",
                       description="Find the phonemes of a recording (forced alignment with --text, "
                                   "phoneme recognition without) and render the face saying it.")
    p.add_argument("photo")
    p.add_argument("speech", help="WAV (or any audio ffmpeg reads)")
    p.add_argument("--text", help="transcript of the recording (or @FILE)")
    p.add_argument("--expressions", help="expression track to follow (.expr.tsv, or a .json timeline's)")
    _video_args(p)
    p.set_defaults(func=_cmd_lipsync)

    p = sub.add_parser("animate", help="a video of the face following a timeline file",
                       description="Render the face following a Rhubarb (tsv/xml/json), Moho (.dat), "
                                   "Papagayo (.pgo) or Praat TextGrid timeline.")
    p.add_argument("photo")
    p.add_argument("--timeline", help="timeline file")
    p.add_argument("--controls", metavar="TRACK.json", help="a control track instead of a timeline (facemap "
                                                             "puppet --controls-out): replayed frame for frame at its fps")
    p.add_argument("--no-detail", action="store_true",
                   help="with --controls: replay the controls alone, without the track's shape detail")
    p.add_argument("--audio", help="sound to put in the video")
    p.add_argument("--timeline-fps", type=number(1, 1000, unit="frames per second"), default=24.0,
                   help="frame rate of a Moho .dat (default 24)")
    p.add_argument("--expressions", help="expression track (.expr.tsv); default: the .json timeline's "
                                         "\"expressions\", or NAME.expr.tsv beside the timeline if there is one")
    _video_args(p)
    p.set_defaults(func=_cmd_animate)

    p = sub.add_parser("phonemes", help="mouth cues of a text or a recording, as a timeline file",
                       description="Write the mouth cues of TEXT (text to speech) or of --audio "
                                   "(recognition, or alignment with --text) as Rhubarb TSV/JSON/XML, Moho .dat, "
                                   "Papagayo .pgo or TextGrid, chosen by the output's extension.")
    p.add_argument("text", nargs="?", help="text to speak (or @FILE); with --audio, its transcript")
    p.add_argument("--audio", help="recording to analyse instead of a text")
    p.add_argument("--text", dest="transcript", help="what --audio says (aligns instead of recognising; or @FILE)")
    p.add_argument("--voice", default="en-us")
    p.add_argument("--rate", type=words_per_minute, default=175)
    p.add_argument("-o", "--output", required=True, type=cues_path,
                   help="cues file (.tsv .json .xml .dat .pgo .TextGrid); the [tags] of TEXT go into a .json's "
                        "\"expressions\", else into NAME.expr.tsv beside it (a NAME.expr.tsv output: only them)")
    p.add_argument("--fps", type=number(1, 1000, unit="frames per second"), default=24.0,
                   help="frame rate of .dat/.pgo output (default 24; whole for .pgo)")
    p.set_defaults(func=_cmd_phonemes)

    p = sub.add_parser("voices", help="list the espeak-ng voices --voice takes",
                       description="List the installed espeak-ng voices: the code --voice takes (add +f3, +m2 "
                                   "... for a variant, e.g. en-us+f3), the voice's name and its file.")
    p.add_argument("filter", nargs="?", help="only voices whose code or name contains this (e.g. en, german)")
    p.set_defaults(func=_cmd_voices)



def cues_path(text: str) -> str:
    """An output timeline path whose extension names a format (argparse type)."""
    from ..speech import detect_format

    try:
        detect_format(Path(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text}: cannot tell the timeline format from the extension; "
                                         "name it .tsv, .xml, .json, .dat, .pgo or .TextGrid") from None
    return text


def _face(args):
    """(photo BGR, Fit) for the command's PHOTO and --fit."""
    from ..face import load_photo_and_fit

    return load_photo_and_fit(args.photo, args.fit, refit=args.refit, face=args.face)


def _check_motion_args(args) -> None:
    """Bad --expression-ramp, --lead-in or --tail (for the --fps) fails before any work."""
    from ..speech.expression import _MAX_RAMP
    from ..speech.rest import RestEnds

    if not 0 <= args.expression_ramp <= _MAX_RAMP:
        raise UsageError(f"--expression-ramp must be 0-{_MAX_RAMP} ms, got {args.expression_ramp}")
    for option, value in (("--lead-in", args.lead_in), ("--tail", args.tail)):
        if value is None:
            continue
        try:
            RestEnds(**{option[2:].replace("-", "_"): value}).resolve(args.fps)
        except ValueError as e:  # the checks of these two numbers alone
            raise UsageError(str(e).replace(f"{option[2:]} of", option, 1)) from None
    _check_pgo_fps(getattr(args, "cues", None), args.fps)


def _check_pgo_fps(path: str | None, fps: float) -> None:
    """A Papagayo file stores whole frame rates: refuse ``--fps 29.97`` for a .pgo before any work."""
    if path is not None and Path(path).suffix.lower() == ".pgo" and fps != int(fps):
        raise UsageError(f"{path}: a Papagayo .pgo file stores whole frame rates; --fps {fps:g} is not one")


def _render(args, face, timeline, audio, sample_rate, duration_ms, *, expressions=None, accent=None) -> None:
    """Make the clip and write it: the video, or whatever ``args.deliver`` does with it (``export-web``)."""
    from ..video import VideoSettings, render_video
    from .progress import progress_bar

    settings = VideoSettings(fps=args.fps, size=args.size, msaa=args.msaa)
    rested, timeline, expressions, audio = rested_clip(args, timeline, audio, sample_rate, duration_ms,
                                                       expressions=expressions, accent=accent)
    track, duration_ms = rested.track, rested.duration_ms
    deliver = getattr(args, "deliver", None)
    if deliver is not None:
        deliver(args, face, rested, audio, sample_rate)
        if args.cues:
            _write_cues(args.cues, timeline, fps=args.fps, expressions=expressions)
        return
    with progress_bar(args, unit="frame", desc="rendering") as bar:
        render_video(args.output, *face, track, duration_ms=duration_ms, audio=audio,
                     sample_rate=sample_rate, settings=settings, progress=bar.update_to)
    if args.cues:
        _write_cues(args.cues, timeline, fps=args.fps, expressions=expressions)
    print(f"wrote {args.output} ({duration_ms / 1000:.2f} s at {args.fps:g} fps)")


def rested_clip(args, timeline, audio, sample_rate, duration_ms, *, expressions=None, accent=None):
    """The clip every command here makes of a timeline, with the command's options:
    (RestedTrack, timeline, expressions, audio), the last three delayed by the lead-in
    (:func:`facemap.speech.rest.rested_clip`)."""
    from ..speech.rest import RestEnds
    from ..speech.rest import rested_clip as clip

    c = clip(timeline, audio, sample_rate, duration_ms, fps=args.fps, rest=RestEnds(args.lead_in, args.tail),
             blinks=not args.no_blinks, idle=not args.no_idle, seed=args.seed, motion=args.motion,
             expressions=expressions, accent=accent, expression_ramp=args.expression_ramp)
    return c.rested, c.timeline, c.expressions, c.audio


def _cmd_speak(args) -> int:
    from ..speech.expression import speak
    from ..speech.motion import accents

    _check_motion_args(args)
    text = read_text_arg(args.text)
    said = speak(text, voice=args.voice, rate=args.rate)  # before fitting: bad text or tags fail fast
    speech = said.speech
    face = _face(args)
    _render(args, face, speech.timeline, speech.audio, speech.sample_rate, speech.duration,
            expressions=said.expressions, accent=accents(speech.timeline, stress=said.synthesis.stress))
    return 0


def _expressions_arg(path):
    from ..speech.expression import ExpressionTrack, read_expressions
    from ..speech.formats import parse_json_expressions

    if path is None:
        return ExpressionTrack()
    if Path(path).suffix.lower() == ".json":
        try:
            text = Path(path).read_text(encoding="utf-8-sig")
        except (OSError, UnicodeDecodeError) as e:
            raise FacemapError(f"{Path(path).name}: cannot read the file ({e})") from None
        return parse_json_expressions(text, Path(path).name)
    return read_expressions(path)


def _transcript(arg):
    """A transcript argument; inline tags are refused (the recording says what it says: use --expressions)."""
    from ..speech.tags import has_tags, parse_tags

    text = read_text_arg(arg)
    if text is not None and has_tags(text):
        tags = parse_tags(text).tags
        if tags:
            raise FacemapError(f"the transcript has the tag {tags[0].text}: tags go with text to speak; for a "
                               "recording give the expressions as --expressions FILE (.expr.tsv)")
    return text


def _cmd_lipsync(args) -> int:
    from ..speech import recognize_file

    _check_motion_args(args)
    expressions = _expressions_arg(args.expressions)
    speech = recognize_file(args.speech, _transcript(args.text))
    face = _face(args)
    _render(args, face, speech.timeline, speech.audio, speech.sample_rate, speech.duration,
            expressions=expressions)
    return 0


def _cmd_animate(args) -> int:
    from ..speech import read_audio, read_timeline, samples_to_ms
    from ..speech.formats import read_expressions_of

    if getattr(args, "controls", None):  # export-web borrows this command without the option
        from .puppet import animate_controls

        return animate_controls(args)
    if not args.timeline:
        raise FacemapError("give a --timeline file (or a --controls track)")
    _check_motion_args(args)
    timeline = read_timeline(args.timeline, fps=args.timeline_fps)
    expressions = (_expressions_arg(args.expressions) if args.expressions is not None
                   else read_expressions_of(args.timeline))
    audio = rate = None
    duration = timeline.end
    if args.audio:
        audio, rate = read_audio(args.audio)
        duration = max(duration, samples_to_ms(len(audio), rate))
    if duration <= 0:
        raise FacemapError(f"{args.timeline}: the timeline is empty")
    face = _face(args)
    _render(args, face, timeline, audio, rate, duration, expressions=expressions)
    return 0


def _cmd_phonemes(args) -> int:
    from ..speech import recognize_file
    from ..speech.expression import ExpressionTrack, speak

    _check_pgo_fps(args.output, args.fps)
    if args.transcript is not None and args.audio is None:
        raise FacemapError("--text is the transcript of --audio; to speak a text give it as TEXT")
    if args.text is None and args.audio is None:
        raise FacemapError("give a TEXT to speak or --audio WAV to analyse")
    if args.transcript is not None and args.text is not None:
        raise FacemapError("give the transcript of --audio once: as --text or as TEXT, not both")
    if args.audio:
        transcript = args.transcript if args.transcript is not None else args.text
        speech = recognize_file(args.audio, _transcript(transcript))
        expressions = ExpressionTrack()
    else:
        said = speak(read_text_arg(args.text), voice=args.voice, rate=args.rate)
        speech, expressions = said.speech, said.expressions
    side = _write_cues(args.output, speech.timeline, fps=args.fps, sound_file=args.audio or "",
                       expressions=expressions)
    also = f"; expressions in {side}" if side else ""
    print(f"wrote {args.output} ({len(speech.timeline)} phonemes, {len(expressions)} expression events, "
          f"{speech.duration / 1000:.2f} s{also})")
    return 0


def _cmd_voices(args) -> int:
    from ..speech.tts import voice_table

    voices = voice_table()
    if args.filter:
        key = args.filter.lower()
        voices = [v for v in voices if key in v.language.lower() or key in v.name.lower()]
        if not voices:
            raise FacemapError(f"no espeak-ng voice matches {args.filter!r}; run 'facemap voices' for them all")
    width = max(len(v.language) for v in voices)
    for v in voices:
        print(f"{v.language:<{width}}  {v.name}  ({v.identifier})")
    return 0


def _write_cues(path: str, timeline, *, fps: float, sound_file: str = "", expressions=None) -> str | None:
    """Write the cues (and the expressions); returns the expression file written beside them, if any.

    ``NAME.json`` holds the expressions in its ``"expressions"`` array;
    ``NAME.expr.tsv`` is the expression track alone; any other format gets
    ``NAME.expr.tsv`` beside it when there are expressions.
    """
    from ..files import write_atomic
    from ..speech import detect_format, format_timeline
    from ..speech.expression import EXPR_SUFFIX, ExpressionTrack, format_expressions

    expressions = expressions or ExpressionTrack()
    p = Path(path)
    if p.name.lower().endswith(EXPR_SUFFIX):
        write_atomic(path, format_expressions(expressions))
        return None
    fmt = detect_format(p)
    if fmt == "json" or not expressions:
        write_atomic(path, format_timeline(timeline, fmt, fps=fps, sound_file=sound_file, expressions=expressions))
        return None
    side = p.with_name(p.stem + EXPR_SUFFIX)
    write_atomic(side, format_expressions(expressions))
    write_atomic(path, format_timeline(timeline, fmt, fps=fps, sound_file=sound_file))
    return str(side)
