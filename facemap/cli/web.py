"""``facemap export-web``: the talking face as a folder any browser plays, offline.

``facemap export-web PHOTO (TEXT | --audio WAV [--text ...] | --timeline FILE [--audio WAV]) -o DIR``

The clip is made by the commands of :mod:`facemap.cli.speech` themselves
(``speak`` for a TEXT, ``lipsync`` for ``--audio``, ``animate`` for
``--timeline``: the same phoneme sources, tags, motion and rest ends), which
hand it to this module instead of the video encoder;
:mod:`facemap.web.export` writes the folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import FacemapError
from .args import words_per_minute


def add_commands(sub: argparse._SubParsersAction) -> None:
    from .speech import _video_args

    p = sub.add_parser("export-web", help="a folder that plays the face saying TEXT (or a recording) in a browser",
                       description="Write DIR/index.html and its scripts: the photo's face saying TEXT "
                                   "(espeak-ng, [tags] as for speak), a recording (--audio, aligned with --text) "
                                   "or a timeline (--timeline), drawn by WebGL2 with the sound through Web Audio. "
                                   "It opens from a web server or straight from the disk (file://), offline.")
    p.add_argument("photo")
    p.add_argument("text", nargs="?", help="what to say, with optional [tags] (or @FILE); with --audio give "
                                           "its transcript as --text")
    p.add_argument("--audio", help="a recording to lip-sync (with --timeline: the sound to play)")
    p.add_argument("--text", dest="transcript", help="transcript of --audio (or @FILE): aligns instead of recognising")
    p.add_argument("--timeline", help="a timeline file (Rhubarb, Moho, Papagayo, TextGrid) to follow")
    p.add_argument("--timeline-fps", type=float, default=24.0, help="frame rate of a Moho .dat (default 24)")
    p.add_argument("--expressions", help="expression track (.expr.tsv) for --audio or --timeline")
    p.add_argument("--voice", default="en-us", help="espeak-ng voice (default en-us)")
    p.add_argument("--rate", type=words_per_minute, default=175, help="words per minute (default 175)")
    p.add_argument("-o", "--output", required=True, help="folder to write (index.html and its scripts)")
    _video_args(p, output=False)  # --fps (the track's rate), --size (the page's canvas), motion, rest ends ...
    p.set_defaults(func=_cmd_export_web)


def _cmd_export_web(args) -> int:
    from . import speech
    from ..files import check_output

    check_output(args.output, mkdir=args.mkdir, directory=True)  # before any slow work
    if args.timeline:
        if args.text is not None or args.transcript is not None:
            raise FacemapError("--timeline says what is said; give no TEXT or --text with it")
        command = speech._cmd_animate
    elif args.audio:
        if args.text is not None:
            raise FacemapError("with --audio, give its transcript as --text, not as TEXT")
        args.speech, args.text = args.audio, args.transcript
        command = speech._cmd_lipsync
    else:
        if args.transcript is not None:
            raise FacemapError("--text is the transcript of --audio; to speak a text give it as TEXT")
        if args.text is None:
            raise FacemapError("give a TEXT to say, --audio WAV to lip-sync or --timeline FILE to follow")
        if args.expressions is not None:
            raise FacemapError("--expressions goes with --audio or --timeline; a TEXT sets them with [tags]")
        command = speech._cmd_speak
    args.deliver = _write_folder
    return command(args)


def _write_folder(args, face, rested, audio, sample_rate) -> None:
    """Where the speech commands would encode a video: the player folder."""
    from ..web.export import export_web

    photo, fit = face
    try:
        source = Path(args.photo).read_bytes()
    except OSError:
        source = None
    lead = 0 if audio is None else int(round(rested.lead_in * sample_rate / 1000))
    from .progress import progress_bar

    with progress_bar(args, unit="step", desc="export-web") as bar:
        res = export_web(args.output, photo, fit, rested, audio=audio, sample_rate=sample_rate, size=args.size,
                         photo_source=source, speech_samples=None if audio is None else len(audio) - lead,
                         mkdir=args.mkdir, progress=bar.update_to)
    ref = res.photo_bytes + res.audio_bytes
    print(f"wrote {res.path}/index.html ({res.duration_ms / 1000:.2f} s): {res.total_bytes / 1024:.0f} kB, "
          f"{res.ratio:.2f}x the photo and sound ({ref / 1024:.0f} kB)")
