"""CLI commands that make the face speak: ``speak``, ``lipsync``, ``animate``, ``phonemes``.

Every phoneme source (text to speech, recorded speech, timeline files) gives
a timeline; the same pass chain turns it into a control track and the same
renderer and encoder make the MP4.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .args import add_fit_options, parse_size, read_text_arg, video_path
from ..errors import FacemapError


def _video_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--output", required=True, type=video_path,
                   help="video to write: .mp4 (or .mov, .mkv, .m4v), H.264 + AAC")
    add_fit_options(p)
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    p.add_argument("--size", type=parse_size, help="video size WxH (default: the photo's, up to 1920x1080)")
    p.add_argument("--msaa", type=int, choices=(0, 4), default=0, help="multisample anti-aliasing")
    p.add_argument("--no-blinks", action="store_true", help="do not blink")
    p.add_argument("--no-idle", action="store_true", help="no idle head motion")
    p.add_argument("--seed", type=int, default=0, help="seed of blinks and idle motion")
    p.add_argument("--cues", type=cues_path,
                   help="also write the mouth cues (.tsv, .json or .dat), timed as in the video")
    p.add_argument("--lead-in", type=int, metavar="MS", help="rest before the speech, ms (default 100, "
                   "at least two frames)")
    p.add_argument("--tail", type=int, metavar="MS", help="rest after the mouth has settled, ms (default 200, "
                   "at least two frames)")


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("speak", help="a video of the face saying TEXT (text to speech)",
                       description="Synthesize TEXT with espeak-ng and render the photo's face saying it, "
                                   "to an MP4 with sound.")
    p.add_argument("photo")
    p.add_argument("text", help="what to say (or @FILE to read it from a file)")
    p.add_argument("--voice", default="en-us", help="espeak-ng voice (default en-us), e.g. en, de, fr, en-us+f3")
    p.add_argument("--rate", type=int, default=175, help="words per minute (default 175)")
    _video_args(p)
    p.set_defaults(func=_cmd_speak)

    p = sub.add_parser("lipsync", help="a video of the face saying a recorded SPEECH file",
                       description="Find the phonemes of a recording (forced alignment with --text, "
                                   "phoneme recognition without) and render the face saying it.")
    p.add_argument("photo")
    p.add_argument("speech", help="WAV (or any audio ffmpeg reads)")
    p.add_argument("--text", help="transcript of the recording (or @FILE)")
    _video_args(p)
    p.set_defaults(func=_cmd_lipsync)

    p = sub.add_parser("animate", help="a video of the face following a timeline file",
                       description="Render the face following a Rhubarb (tsv/xml/json), Moho (.dat), "
                                   "Papagayo (.pgo) or Praat TextGrid timeline.")
    p.add_argument("photo")
    p.add_argument("--timeline", required=True, help="timeline file")
    p.add_argument("--audio", help="sound to put in the video")
    p.add_argument("--timeline-fps", type=float, default=24.0, help="frame rate of a Moho .dat (default 24)")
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
    p.add_argument("--rate", type=int, default=175)
    p.add_argument("-o", "--output", required=True, type=cues_path,
                   help="cues file (.tsv .json .xml .dat .pgo .TextGrid)")
    p.add_argument("--fps", type=float, default=24.0, help="frame rate of .dat/.pgo output")
    p.set_defaults(func=_cmd_phonemes)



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
    from ..files import load_photo_and_fit

    return load_photo_and_fit(args.photo, args.fit, refit=args.refit)


def _render(args, face, timeline, audio, sample_rate, duration_ms) -> None:
    from tqdm import tqdm

    from ..speech.rest import RestEnds, pad_audio, rest_ends
    from ..video import VideoSettings, render_video

    settings = VideoSettings(fps=args.fps, size=args.size, msaa=args.msaa)
    # Rest at both ends: the speech starts after the lead-in, the video ends a tail after the mouth settles.
    rested = rest_ends(timeline, fps=args.fps, audio_ms=duration_ms, rest=RestEnds(args.lead_in, args.tail),
                       blinks=not args.no_blinks, idle=not args.no_idle, seed=args.seed)
    track, timeline, duration_ms = rested.track, timeline.shifted(rested.lead_in), rested.duration_ms
    if audio is not None:
        audio = pad_audio(audio, sample_rate, rested.lead_in)
    bar = tqdm(total=None, unit="frame", desc="rendering", file=sys.stderr, disable=None, leave=False)

    def progress(done, total):
        bar.total = total
        bar.update(done - bar.n)

    try:
        render_video(args.output, *face, track, duration_ms=duration_ms, audio=audio,
                     sample_rate=sample_rate, settings=settings, progress=progress)
    finally:
        bar.close()
    if args.cues:
        _write_cues(args.cues, timeline, fps=args.fps)
    print(f"wrote {args.output} ({duration_ms / 1000:.2f} s at {args.fps:g} fps)")


def _cmd_speak(args) -> int:
    from ..speech import synthesize

    text = read_text_arg(args.text)
    speech = synthesize(text, voice=args.voice, rate=args.rate)  # before fitting: bad text fails fast
    face = _face(args)
    _render(args, face, speech.timeline, speech.audio, speech.sample_rate, speech.duration)
    return 0


def _cmd_lipsync(args) -> int:
    from ..speech import recognize_file

    speech = recognize_file(args.speech, read_text_arg(args.text))
    face = _face(args)
    _render(args, face, speech.timeline, speech.audio, speech.sample_rate, speech.duration)
    return 0


def _cmd_animate(args) -> int:
    from ..speech import read_audio, read_timeline, samples_to_ms

    timeline = read_timeline(args.timeline, fps=args.timeline_fps)
    audio = rate = None
    duration = timeline.end
    if args.audio:
        audio, rate = read_audio(args.audio)
        duration = max(duration, samples_to_ms(len(audio), rate))
    if duration <= 0:
        raise FacemapError(f"{args.timeline}: the timeline is empty")
    face = _face(args)
    _render(args, face, timeline, audio, rate, duration)
    return 0


def _cmd_phonemes(args) -> int:
    from ..speech import recognize_file, synthesize

    if args.transcript is not None and args.audio is None:
        raise FacemapError("--text is the transcript of --audio; to speak a text give it as TEXT")
    if args.text is None and args.audio is None:
        raise FacemapError("give a TEXT to speak or --audio WAV to analyse")
    if args.transcript is not None and args.text is not None:
        raise FacemapError("give the transcript of --audio once: as --text or as TEXT, not both")
    if args.audio:
        transcript = args.transcript if args.transcript is not None else args.text
        speech = recognize_file(args.audio, read_text_arg(transcript))
    else:
        speech = synthesize(read_text_arg(args.text), voice=args.voice, rate=args.rate)
    _write_cues(args.output, speech.timeline, fps=args.fps, sound_file=args.audio or "")
    print(f"wrote {args.output} ({len(speech.timeline)} phonemes, {speech.duration / 1000:.2f} s)")
    return 0


def _write_cues(path: str, timeline, *, fps: float, sound_file: str = "") -> None:
    from ..files import write_atomic
    from ..speech import detect_format, format_timeline

    text = format_timeline(timeline, detect_format(Path(path)), fps=fps, sound_file=sound_file)
    write_atomic(path, text)
