"""The bad-input table: every way a user can hand facemap something it cannot use.

Each row runs the command line in-process (``facemap.cli.main(argv)``) or
sends an HTTP request to a kiosk, and checks what a user would see:

* bad input: a non-zero exit (1, or 2 for a usage error) or a 4xx status,
  exactly one line on stderr (or in the JSON ``error``) that names the
  problem, no traceback, and nothing left in the output folder (no output,
  no temporary file);
* valid input that looks odd (grey, RGBA, 16-bit, CMYK, EXIF-rotated
  photos; 8 kHz, 96 kHz, stereo audio; ...): exit 0 and the output written.

Inputs are made here, small: one fit (of the astronaut's face) is shared
through ``--fit``, rows prefer ``facemap phonemes`` and ``facemap fit
--no-register`` to rendering videos, and texts are short.  The table's size
is asserted (at least 200 rows) and printed by ``test_table_size``.
"""

from __future__ import annotations

import http.client
import io
import json
import os
import socket
import struct
import wave
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

# ------------------------------------------------------------------ the rows


@dataclass(frozen=True)
class Row:
    """One CLI case.

    ``argv`` holds ``{in}`` (the inputs folder), ``{fit}`` (the shared fit),
    ``{photo}`` (the photo it belongs to) and ``{out}`` (an empty output
    folder); ``expect`` is a substring (or a tuple of substrings: the file and
    the problem) of the one error line, or ``None`` when the input is valid and the command must succeed, writing ``writes``
    (names under ``{out}``).
    """

    id: str
    argv: tuple[str, ...]
    expect: str | tuple[str, ...] | None
    writes: tuple[str, ...] = ()
    rc: int = 1
    check: str | None = None  # name of an extra check on a success row

    def __post_init__(self) -> None:
        if self.expect is None and not self.writes:
            raise ValueError(f"{self.id}: a success row must name what it writes")


ROWS: list[Row] = []


def bad(id, argv, expect, rc=1):
    ROWS.append(Row(id, tuple(argv), expect, rc=rc))


def good(id, argv, writes, check=None):
    ROWS.append(Row(id, tuple(argv), None, writes=tuple(writes), check=check))


SPEAK = ("speak", "{photo}", "Hi.", "--fit", "{fit}", "-o", "{out}/x.mp4")

# ---- images: every command that reads a photo

BAD_IMAGES = {
    "missing.png": "no such file",
    "empty.png": "not an image file",
    "text.jpg": "not an image file",
    "html.png": "not an image file",
    "soi_garbage.jpg": "image",
    "truncated.jpg": "corrupt or truncated image",
    "truncated.png": "corrupt or truncated image",
    "bad_crc.png": "corrupt or truncated image",
    "truncated.bmp": "image",
    "one_pixel.png": "too small",
    "tall_strip.png": "too small",
    "huge_header.png": "too large",
    "big_header.png": "too large",
    "dir.png": "is a directory",
    "noface.png": "no face found",
    "noise.png": "no face found",
    "face_cut_off.png": "no face found",
}
GOOD_IMAGES = {  # name -> (width, height) of the photo as a person sees it
    "face.png": (256, 256),
    "face.jpg": (256, 256),
    "face.bmp": (256, 256),
    "face.tiff": (256, 256),
    "grey.jpg": (256, 256),
    "grey.png": (256, 256),
    "grey16.png": (256, 256),
    "rgb16.png": (256, 256),
    "rgba.png": (256, 256),
    "rgba_half_transparent.png": (256, 256),
    "palette.png": (256, 256),
    "cmyk.jpg": (256, 256),
    "exif_rotated.jpg": (200, 256),
    "png_named.jpg": (256, 256),
    "two_faces.png": (512, 256),
    "face_at_edge.png": (256, 256),
}

for name, msg in BAD_IMAGES.items():
    faceless = msg == "no face found"
    named = ("{in}/" + name, msg)  # every message names the photo
    bad(f"image-fit-{name}", ["fit", "{in}/" + name, "-o", "{out}/fit.json", "--no-register"], named)
    bad(f"image-composite-{name}", ["composite", "{in}/" + name, "-o", "{out}/ref", "--no-mirror"], named)
    if faceless:  # fitted now: the face is looked for
        bad(f"image-speak-{name}", ["speak", "{in}/" + name, "Hi.", "-o", "{out}/x.mp4"], named)
    else:  # (with a --fit, a face-less photo is the fit's business: its size decides)
        bad(f"image-speak-{name}", ["speak", "{in}/" + name, "Hi.", "--fit", "{fit}", "-o", "{out}/x.mp4"], named)
        bad(f"image-render-{name}", ["render", "{in}/" + name, "--fit", "{fit}", "-o", "{out}/x.png"], named)
bad("image-composite-second-of-three-faceless",
    ["composite", "{in}/face.png", "{in}/noface.png", "{in}/face.jpg", "-o", "{out}/ref", "--no-mirror"],
    "{in}/noface.png: no face found")
# the other commands that read a photo: a missing one is the same one line
for _cmd, _rest in (("sheet", ["-o", "{out}/s.png"]), ("faces", []), ("view", []), ("play", ["Hi."]),
                    ("edit", ["-o", "{out}/e.json"]), ("export-web", ["Hi.", "-o", "{out}/web"])):
    bad(f"image-{_cmd}-missing.png", [_cmd, "{in}/missing.png", *_rest], ("{in}/missing.png", "no such file"))
# puppet: a missing driver video, or none
bad("puppet-missing-driver", ["puppet", "{photo}", "{in}/missing.mp4", "-o", "{out}/p.mp4"],
    ("{in}/missing.mp4", "no such driver video"))
bad("puppet-no-driver", ["puppet", "{photo}", "-o", "{out}/p.mp4"], "give a DRIVER video")
for name, size in GOOD_IMAGES.items():
    good(f"image-fit-{name}", ["fit", "{in}/" + name, "-o", "{out}/fit.json", "--no-register"], ["fit.json"],
         check=f"fit_size:{size[0]}x{size[1]}")

# ---- texts

BAD_TEXTS = {
    "empty": ("", "text is empty"),
    "spaces": ("   \t\n  ", "text is empty"),
    "dots": ("...", "nothing to say"),
    "ellipsis": ("\u2026", "nothing to say"),
    "dashes": ("--- ---", "nothing to say"),
    "commas": (",,, ;;;", "nothing to say"),
    "brackets": ("()[]{}", "nothing to say"),
    "cjk-stops": ("\u3002\u3001", "nothing to say"),
    "controls": ("\x01\x02\x03\x07", "nothing to say"),
    "nul-only": ("\x00\x00", "nothing to say"),
    "emoji": ("\U0001f600", "nothing to say"),  # issue 21: no letter or digit
    "emoji-row": ("\U0001f600\U0001f44d\u2764\ufe0f \U0001f389", "nothing to say"),
    "symbols": ("# % & * + = ~", "nothing to say"),
    "tag-and-emoji": ("[smile] \U0001f600", "nothing to say"),
    "arrows-and-math": ("\u2192 \u2211 \u221e", "nothing to say"),
    "100kB": ("word " * 20_000, "over the limit of"),
    "file-100kB": ("@{in}/text_100k.txt", "over the limit of"),
    "file-2MB": ("@{in}/text_2M.txt", "larger than"),
    "file-missing": ("@{in}/nope.txt", "cannot read text"),
    "file-binary": ("@{in}/binary.txt", "cannot read text"),
    "file-empty": ("@{in}/empty.txt", "text is empty"),
}
GOOD_TEXTS = {
    "plain": "Hello there.",
    "mixed-scripts": "Hello \u041f\u0440\u0438\u0432\u0435\u0442 \u4f60\u597d \u0645\u0631\u062d\u0628\u0627",
    "controls-in-words": "Hello\x00 wor\x07ld\x1b.",
    "digits": "12345",
    "emoji-in-words": "Well done \U0001f44d",
    "file": "@{in}/text_ok.txt",
}
for name, (text, msg) in BAD_TEXTS.items():
    bad(f"text-phonemes-{name}", ["phonemes", text, "-o", "{out}/c.tsv"], msg)
    bad(f"text-speak-{name}", ["speak", "{photo}", text, "--fit", "{fit}", "-o", "{out}/x.mp4"], msg)
for name, text in GOOD_TEXTS.items():
    good(f"text-phonemes-{name}", ["phonemes", text, "-o", "{out}/c.tsv"], ["c.tsv"])
for name, opts, msg, rc in [
    ("unknown-voice", ["--voice", "zz-zz"], "unknown espeak-ng voice 'zz-zz'", 1),
    ("empty-voice", ["--voice", ""], "voice must be", 1),
    ("slow-rate", ["--rate", "10"], "argument --rate: must be a whole number 80-450 words per minute", 2),
    ("fast-rate", ["--rate", "5000"], "argument --rate: must be a whole number 80-450", 2),
]:
    bad(f"text-phonemes-{name}", ["phonemes", "Hi.", *opts, "-o", "{out}/c.tsv"], msg, rc=rc)
    bad(f"text-speak-{name}", [*SPEAK, *opts], msg, rc=rc)
bad("text-speak-rate-not-a-number", [*SPEAK, "--rate", "fast"], "argument --rate: must be a whole number", rc=2)
bad("text-kiosk-unknown-voice", ["kiosk", "{photo}", "--fit", "{fit}", "--voice", "qq-qq", "--headless",
                                 "--no-http", "--no-sound"], "unknown espeak-ng voice 'qq-qq'")

# ---- timeline files: each format, truncated and corrupted at every line (from the writers)

TIMELINE_EXT = {"tsv": "tsv", "xml": "xml", "json": "json", "dat": "dat", "pgo": "pgo", "textgrid": "TextGrid"}


def _timeline_texts() -> dict[str, str]:
    """Each format's file of a short utterance, as ``facemap.speech``'s writers write it."""
    from facemap.speech import TIMELINE_FORMATS, Phoneme, PhonemeTimeline, format_timeline

    tl = PhonemeTimeline.from_tuples([(0, 40, Phoneme.SIL), (40, 160, Phoneme.B), (160, 300, Phoneme.AA),
                                      (300, 420, Phoneme.B), (420, 560, Phoneme.EY), (560, 620, Phoneme.T),
                                      (620, 700, Phoneme.SIL)])
    return {f: format_timeline(tl, f, fps=24, sound_file="x.wav") for f in TIMELINE_FORMATS}


TIMELINES = _timeline_texts()
# Free-text lines a corruption does not break: a Papagayo file's sound file name, voice name, and the
# voice's and phrase's text are whatever the user typed.
_FREE_TEXT = {("pgo", 2), ("pgo", 6), ("pgo", 7), ("pgo", 9)}
CORRUPT = "<@#corrupt\x01 line>"
TIMELINE_CASES: dict[str, str] = {}  # file name -> content
for fmt, text in TIMELINES.items():
    lines = text.rstrip("\n").split("\n")
    ext = TIMELINE_EXT[fmt]
    for k in range(1, len(lines) + 1):
        trunc = "\n".join(lines[:k - 1] + [lines[k - 1][:len(lines[k - 1]) // 2]])
        corrupt = "\n".join(lines[:k - 1] + [CORRUPT] + lines[k:]) + "\n"
        for kind, content in (("truncated", trunc), ("corrupted", corrupt)):
            name = f"{fmt}-{kind}-at-line-{k:02d}.{ext}"
            TIMELINE_CASES[name] = content
            argv = ["animate", "{photo}", "--fit", "{fit}", "--timeline", "{in}/tl/" + name, "-o", "{out}/x.mp4",
                    "--size", "64x64", "--fps", "8"]
            if kind == "corrupted" and (fmt, k) in _FREE_TEXT:
                good(f"timeline-{name}", argv, ["x.mp4"])
            else:
                bad(f"timeline-{name}", argv, name)  # the message names the file (and the line)
for name, content, msg in [
    ("empty.tsv", "", "empty.tsv"),
    ("blank.json", "\n\n", "blank.json"),
    ("utf16.tsv", None, None),  # with its byte-order mark: read
    ("latin1.tsv", None, "not UTF-8"),
    ("unknown.txt", "hello\nworld\n", "unknown timeline format"),
    ("no_extension", "0.00\tX\n0.20\tB\n0.40\tX\n", None),
    ("binary.dat", None, "binary.dat"),
]:
    if content is not None:
        TIMELINE_CASES[name] = content
    argv = ["animate", "{photo}", "--fit", "{fit}", "--timeline", "{in}/tl/" + name, "-o", "{out}/x.mp4",
            "--size", "64x64", "--fps", "8"]
    if msg is None:
        good(f"timeline-{name}", argv, ["x.mp4"])  # sniffed (time<TAB>shape is TSV), UTF-16 with a BOM
    else:
        bad(f"timeline-{name}", argv, msg)
bad("timeline-missing", ["animate", "{photo}", "--fit", "{fit}", "--timeline", "{in}/tl/none.tsv", "-o",
                         "{out}/x.mp4"], "none.tsv")

# ---- audio

BAD_AUDIO = {
    "missing.wav": "no such audio file",
    "empty.wav": "the file is empty",
    "text.wav": "holds no audio: it is text",
    "corrupt_header.wav": "not a readable WAV file",
    "garbage.mp3": "not an audio file we can read",
    "silence.wav": "silent",
    "header_claims_1h.wav": "over the limit of 10 minutes",
    "sparse_1h.wav": "over the limit of 10 minutes",
    "rate_100hz.wav": "out of range",
    "no_samples.wav": "holds no audio samples",
}
GOOD_AUDIO = ["speech_22k.wav", "speech_8k.wav", "speech_96k.wav", "speech_stereo.wav", "speech_8bit.wav",
              "speech_24bit.wav", "speech_float.wav", "speech.flac"]
for name, msg in BAD_AUDIO.items():
    named = ("{in}/" + name, msg)
    bad(f"audio-phonemes-{name}", ["phonemes", "--audio", "{in}/" + name, "-o", "{out}/c.tsv"], named)
    bad(f"audio-align-{name}", ["phonemes", "--audio", "{in}/" + name, "--text", "Hello there.", "-o",
                                "{out}/c.tsv"], named)
    bad(f"audio-lipsync-{name}", ["lipsync", "{photo}", "{in}/" + name, "--fit", "{fit}", "-o", "{out}/x.mp4"],
        named)
for name in GOOD_AUDIO:
    good(f"audio-phonemes-{name}", ["phonemes", "--audio", "{in}/" + name, "-o", "{out}/c.tsv"], ["c.tsv"],
         check="speech_cues")
good("audio-align-documented-form", ["phonemes", "--audio", "{in}/speech_22k.wav", "--text", "Hello there.",
                                     "-o", "{out}/c.json"], ["c.json"], check="speech_cues")
good("audio-align-positional-transcript", ["phonemes", "Hello there.", "--audio", "{in}/speech_22k.wav",
                                           "-o", "{out}/c.tsv"], ["c.tsv"], check="speech_cues")
bad("audio-text-without-audio", ["phonemes", "--text", "Hello.", "-o", "{out}/c.tsv"], "--text is the transcript")
bad("audio-transcript-twice", ["phonemes", "Hi.", "--audio", "{in}/speech_22k.wav", "--text", "Hi.", "-o",
                               "{out}/c.tsv"], "not both")
bad("audio-nothing", ["phonemes", "-o", "{out}/c.tsv"], "give a TEXT")

# ---- fit files: every command that takes --fit

BAD_FITS = {
    "missing.json": "no such fit file",
    "empty.json": "not a JSON fit file",
    "not_json.json": "not a JSON fit file",
    "truncated.json": "not a JSON fit file",
    "list.json": "not a facemap fit file",
    "wrong_format.json": "not a facemap fit file",
    "wireframe_file.json": "not a facemap fit file",
    "version_9.json": "unsupported fit file version",
    "no_nodes.json": "malformed fit file",
    "nan_nodes.json": "NaN",
    "inf_nodes.json": "NaN",
    "null_nodes.json": "malformed fit file",
    "nodes_3d.json": "malformed fit file",
    "bad_triangles.json": "malformed fit file",
    "bad_width.json": "malformed fit file",
    "zero_size.json": "out of range",
    "nan_features.json": "not finite",
    "deep.json": "not a JSON fit file",
    "other_photo.json": "was fitted to a 512x256 photo",
    "fitdir.json": "cannot read the fit file",
}
for name, msg in BAD_FITS.items():
    named = ("{in}/fits/" + name, msg)
    bad(f"fit-speak-{name}", ["speak", "{photo}", "Hi.", "--fit", "{in}/fits/" + name, "-o", "{out}/x.mp4"], named)
    bad(f"fit-render-{name}", ["render", "{photo}", "--fit", "{in}/fits/" + name, "-o", "{out}/x.png"], named)
    bad(f"fit-kiosk-{name}", ["kiosk", "{photo}", "--fit", "{in}/fits/" + name, "--headless", "--no-http",
                              "--no-sound", "--record", "{out}/k.mp4"], named)

# ---- outputs: where and what

bad("out-missing-dir-phonemes", ["phonemes", "Hi.", "-o", "{out}/new/dir/c.tsv"], "does not exist")
bad("out-missing-dir-speak", ["speak", "{photo}", "Hi.", "--fit", "{fit}", "-o", "{out}/new/x.mp4"],
    "{out}/new does not exist")
bad("out-missing-dir-fit", ["fit", "{photo}", "-o", "{out}/new/fit.json", "--no-register"], "does not exist")
bad("out-missing-dir-overlay", ["fit", "{photo}", "-o", "{out}/fit.json", "--overlay", "{out}/new/o.png",
                                "--no-register"], "{out}/new does not exist")
bad("out-missing-dir-render", ["render", "{photo}", "--fit", "{fit}", "-o", "{out}/new/x.png"], "does not exist")
bad("out-missing-dir-composite", ["composite", "{photo}", "-o", "{out}/new/ref"], "{out}/new does not exist")
bad("out-missing-dir-kiosk-record", ["kiosk", "{photo}", "--fit", "{fit}", "--headless", "--no-http",
                                     "--no-sound", "--record", "{out}/new/k.mp4"], "does not exist")
bad("out-missing-dir-cues", [*SPEAK[:-1], "{out}/x.mp4", "--cues", "{out}/new/c.tsv"], "{out}/new does not exist")
bad("out-file-as-dir", ["phonemes", "Hi.", "-o", "{in}/text_ok.txt/c.tsv"], "is not a directory")
bad("out-is-a-directory", ["fit", "{photo}", "-o", "{in}/tl", "--no-register"], "is a directory")
for ext in ("avi", "webm", "gif", "mp3"):
    bad(f"out-speak-.{ext}", ["speak", "{photo}", "Hi.", "--fit", "{fit}", "-o", "{out}/x." + ext],
        f"cannot write a .{ext} file", rc=2)
bad("out-speak-no-extension", ["speak", "{photo}", "Hi.", "--fit", "{fit}", "-o", "{out}/x"],
    "without an extension", rc=2)
bad("out-lipsync-.avi", ["lipsync", "{photo}", "{in}/speech_22k.wav", "-o", "{out}/x.avi"], ".avi", rc=2)
bad("out-kiosk-record-.avi", ["kiosk", "{photo}", "--record", "{out}/k.avi"], ".avi", rc=2)
bad("out-phonemes-.mp4", ["phonemes", "Hi.", "-o", "{out}/c.mp4"], "cannot tell the timeline format", rc=2)
bad("out-cues-.txt", [*SPEAK, "--cues", "{out}/c.txt"], "cannot tell the timeline format", rc=2)
bad("usage-missing-output", ["phonemes", "Hi."], "required", rc=2)
bad("usage-unknown-option", ["phonemes", "Hi.", "-o", "{out}/c.tsv", "--bogus"], "unrecognized", rc=2)
bad("usage-bad-size", [*SPEAK, "--size", "12xab"], "size must look like", rc=2)
good("out-mkdir-phonemes", ["phonemes", "Hi.", "-o", "{out}/new/dir/c.tsv", "--mkdir"], ["new/dir/c.tsv"])
good("out-mkdir-fit", ["fit", "{photo}", "-o", "{out}/a/fit.json", "--overlay", "{out}/b/o.png", "--mkdir",
                       "--no-register"], ["a/fit.json", "b/o.png"])
good("out-speak-.mkv", [*SPEAK[:-1], "{out}/x.mkv", "--size", "64x64", "--fps", "8"], ["x.mkv"],
     check="container:matroska")
good("out-speak-.mov", [*SPEAK[:-1], "{out}/x.mov", "--size", "64x64", "--fps", "8"], ["x.mov"],
     check="container:mov")


# ---- issue 21 (and 18, part 6): errors in our words, one --size rule, arguments before devices

RENDER = ("render", "{photo}", "--fit", "{fit}", "-o", "{out}/x.png")
bad("i21-seed-negative", [*SPEAK, "--seed", "-1"], "argument --seed: must be a whole number 0-4294967295", rc=2)
bad("i21-seed-not-a-number", [*SPEAK, "--seed", "x"], "argument --seed", rc=2)
bad("i21-lipsync-photo-as-speech", ["lipsync", "{photo}", "{in}/face.jpg", "--fit", "{fit}", "-o", "{out}/x.mp4"],
    ("{in}/face.jpg", "holds no audio: it is a JPEG image"))
bad("i21-audio-text-file", ["phonemes", "--audio", "{in}/text_ok.txt", "-o", "{out}/c.tsv"],
    ("{in}/text_ok.txt", "holds no audio: it is text"))
bad("i21-audio-silent-video", ["phonemes", "--audio", "{in}/silent_video.mp4", "-o", "{out}/c.tsv"],
    ("{in}/silent_video.mp4", "holds no audio: the file has no sound track"))
bad("i21-audio-directory", ["phonemes", "--audio", "{in}/tl", "-o", "{out}/c.tsv"], "is a directory")
for name in ("mp3_named.wav", "flac_named.dat", "ogg_named.txt", "m4a_named.bin"):  # by content, not by name
    good(f"i21-audio-by-content-{name}", ["phonemes", "--audio", "{in}/" + name, "-o", "{out}/c.tsv"], ["c.tsv"],
         check="speech_cues")
bad("i21-render-read-only-dir", [*RENDER[:-1], "/sys/out.png"], "/sys/out.png: cannot write in the directory /sys")
bad("i21-speak-output-in-proc", [*SPEAK[:-1], "/proc/x.mp4"], "/proc/x.mp4: cannot write in the directory /proc")
bad("i21-unknown-voice-says-run-voices", ["phonemes", "Hi.", "--voice", "zz-zz", "-o", "{out}/c.tsv"],
    "run 'facemap voices' for the list")
bad("i21-voices-no-match", ["voices", "no-such-language"], "no espeak-ng voice matches 'no-such-language'")
bad("i21-size-too-big", [*SPEAK, "--size", "8000x8000"], "argument --size: size 8000x8000 is out of range", rc=2)
bad("i21-size-too-small", [*RENDER, "--size", "8x8"], "16x16 to 3840x2160", rc=2)
bad("i21-size-zero", [*SPEAK, "--size", "0x100"], "out of range", rc=2)
bad("i21-size-negative", [*SPEAK, "--size", "-100x100"], "size", rc=2)
bad("i21-size-three-numbers", [*SPEAK, "--size", "10x10x10"], "size must look like", rc=2)
good("i21-size-odd-video-rounded", [*SPEAK, "--size", "65x49", "--fps", "8"], ["x.mp4"], check="video_size:64x48")
good("i21-size-odd-image-rendered", [*RENDER, "--size", "65x49"], ["x.png"], check="image_size:65x49")
bad("i21-fps-zero", [*SPEAK, "--fps", "0"], "argument --fps: must be a number 1-120", rc=2)
bad("i21-fps-nan", [*SPEAK, "--fps", "nan"], "argument --fps", rc=2)
bad("i21-fps-huge", [*SPEAK, "--fps", "1e9"], "argument --fps", rc=2)
bad("i21-lead-in-negative", [*SPEAK, "--lead-in", "-5"], "argument --lead-in", rc=2)
bad("i21-lead-in-one-frame", [*SPEAK, "--lead-in", "10"], "--lead-in 10 ms is 1 frame(s) at 30 fps", rc=2)
bad("i21-tail-too-long", [*SPEAK, "--tail", "99999999"], "argument --tail", rc=2)
bad("i21-expression-ramp-negative", [*SPEAK, "--expression-ramp", "-1"], "argument --expression-ramp", rc=2)
bad("i21-timeline-fps-zero", ["animate", "{photo}", "--fit", "{fit}", "--timeline", "{in}/tl/no_extension",
                              "--timeline-fps", "0", "-o", "{out}/x.mp4"], "argument --timeline-fps", rc=2)
bad("i21-phonemes-fps-zero", ["phonemes", "Hi.", "-o", "{out}/c.dat", "--fps", "0"], "argument --fps", rc=2)
bad("i21-pgo-fractional-fps", ["phonemes", "Hi.", "-o", "{out}/c.pgo", "--fps", "23.5"], "whole frame rates",
    rc=2)
bad("i21-cues-pgo-fractional-fps", [*SPEAK, "--cues", "{out}/c.pgo", "--fps", "29.97"], "whole frame rates", rc=2)
bad("i21-kiosk-port-out-of-range", ["kiosk", "{photo}", "--fit", "{fit}", "--port", "70000", "--headless"],
    "argument --port: must be a whole number 0-65535", rc=2)
bad("i21-kiosk-port-negative", ["kiosk", "{photo}", "--fit", "{fit}", "--port", "-1", "--headless"],
    "argument --port", rc=2)
bad("i21-kiosk-all-interfaces-hint", ["kiosk", "{photo}", "--fit", "{fit}", "--host", "0.0.0.0", "--headless",
                                      "--no-sound"], "pass --allow-remote and a token")
bad("i21-kiosk-record-fps-zero", ["kiosk", "{photo}", "--record", "{out}/k.mp4", "--record-fps", "0"],
    "argument --record-fps", rc=2)
bad("i21-kiosk-max-queue-zero", ["kiosk", "{photo}", "--max-queue", "0"], "argument --max-queue", rc=2)
bad("i21-kiosk-latency-negative", ["kiosk", "{photo}", "--latency", "-1"], "argument --latency", rc=2)
bad("i21-batch-workers-with-scheduler", ["batch", "{in}/text_ok.txt", "-o", "{out}", "--workers", "2",
                                         "--scheduler", "tcp://127.0.0.1:8786"], "--workers is for the local pool",
    rc=2)
bad("i21-sheet-size-too-small-for-cells", ["sheet", "{photo}", "--fit", "{fit}", "-o", "{out}/s.png", "--size",
                                           "40x40"], "is too small")


# ---- invented: what a new user tried (issue 21's "at least 30 of your own")

bad("new-size-comma", [*SPEAK, "--size", "640,480"], "size must look like 1280x720", rc=2)
good("new-size-capital-x", [*SPEAK, "--size", "64X48", "--fps", "8"], ["x.mp4"], check="video_size:64x48")
bad("new-fps-inf", [*SPEAK, "--fps", "inf"], "got 'inf'", rc=2)
good("new-output-upper-case-extension", [*SPEAK[:-1], "{out}/x.MP4", "--size", "64x48", "--fps", "8"], ["x.MP4"])
bad("new-output-is-a-folder", [*SPEAK[:-1], "{out}/"], "is a directory; name a video file in it", rc=2)
bad("new-output-empty", [*SPEAK[:-1], ""], "the output path is empty", rc=2)
bad("new-output-dev-null", [*SPEAK[:-1], "/dev/null"], "without an extension", rc=2)
bad("new-text-from-dev-null", ["phonemes", "@/dev/null", "-o", "{out}/c.tsv"], "text is empty")
bad("new-text-from-a-folder", ["phonemes", "@{in}/tl", "-o", "{out}/c.tsv"], "is a directory, not a text file")
bad("new-text-file-not-utf8", ["phonemes", "@{in}/binary.txt", "-o", "{out}/c.tsv"], "not UTF-8 text")
bad("new-voice-with-a-space", ["phonemes", "Hi.", "--voice", "en us", "-o", "{out}/c.tsv"], "run 'facemap voices'")
bad("new-rate-zero", [*SPEAK, "--rate", "0"], "argument --rate", rc=2)
bad("new-tag-intensity-5", ["phonemes", "[smile 5] Hi.", "-o", "{out}/c.tsv"], "intensity must be 0-1, got 5")
bad("new-unknown-tag", ["phonemes", "[dance] Hi.", "-o", "{out}/c.tsv"], "unknown tag [dance]")
bad("new-cues-named-like-the-video", [*SPEAK, "--cues", "{out}/x.mp4"], "cannot tell the timeline format", rc=2)
bad("new-photo-as-fit", [*SPEAK[:3], "--fit", "{in}/face.jpg", "-o", "{out}/x.mp4"], "not a JSON fit file")
bad("new-seed-too-big", [*SPEAK, "--seed", "99999999999999"], "0-4294967295", rc=2)
bad("new-msaa-2-for-a-video", [*SPEAK, "--msaa", "2"], "invalid choice", rc=2)
bad("new-controls-out-of-range", [*RENDER, "--controls", "jaw_open=2"], "jaw_open takes 0 to 1")
bad("new-unknown-pose", [*RENDER, "--pose", "dance"], "invalid choice: 'dance'", rc=2)
bad("new-sheet-gif", ["sheet", "{photo}", "--fit", "{fit}", "-o", "{out}/s.gif"], "a sheet is written as .png")
bad("new-sheet-expressions-with-size", ["sheet", "{photo}", "--fit", "{fit}", "-o", "{out}/s.png", "--expressions",
                                        "--size", "800x600"], "do not go together")
bad("new-photo-as-timeline", ["animate", "{photo}", "--fit", "{fit}", "--timeline", "{in}/face.jpg", "-o",
                              "{out}/x.mp4"], "face.jpg")
bad("new-photo-as-animate-audio", ["animate", "{photo}", "--fit", "{fit}", "--timeline", "{in}/tl/no_extension",
                                   "--audio", "{in}/face.jpg", "-o", "{out}/x.mp4"], "holds no audio")
bad("new-tags-in-transcript", ["lipsync", "{photo}", "{in}/speech_22k.wav", "--fit", "{fit}", "--text",
                               "[smile] Hello there.", "-o", "{out}/x.mp4"], "the transcript has the tag [smile]")
bad("new-photo-as-expressions", ["lipsync", "{photo}", "{in}/speech_22k.wav", "--fit", "{fit}", "--expressions",
                                 "{in}/face.jpg", "-o", "{out}/x.mp4"], "face.jpg")
good("new-upper-case-cues-extension", ["phonemes", "Hi.", "-o", "{out}/c.TSV"], ["c.TSV"])
bad("new-empty-transcript", ["phonemes", "--audio", "{in}/speech_22k.wav", "--text", "", "-o", "{out}/c.tsv"],
    "no words to align")
bad("new-wrong-transcript", ["phonemes", "--audio", "{in}/speech_22k.wav", "--text",
                             "Elephants never forget their old friends in the savanna at night.", "-o",
                             "{out}/c.tsv"], "does it say what the recording says?")
bad("new-kiosk-fps-zero", ["kiosk", "{photo}", "--fps", "0"], "argument --fps", rc=2)
bad("new-kiosk-cors-star", ["kiosk", "{photo}", "--fit", "{fit}", "--cors", "*", "--headless", "--no-sound"],
    "--cors takes one origin")
bad("new-kiosk-short-token", ["kiosk", "{photo}", "--fit", "{fit}", "--token", "short", "--allow-remote", "--host",
                              "0.0.0.0", "--headless", "--no-sound"], "at least 12 printable characters")
bad("new-kiosk-fit-without-photo", ["kiosk", "--fit", "{fit}"], "give a PHOTO")
# kiosk --mirror: a camera video that is not there, or not a video
_MIRROR = ["kiosk", "{photo}", "--fit", "{fit}", "--headless", "--no-http", "--no-sound", "--mirror", "--camera"]
bad("h19-kiosk-mirror-missing-camera-video", [*_MIRROR, "{in}/missing.mp4"], ("{in}/missing.mp4", "no such video"))
bad("h19-kiosk-mirror-unreadable-camera-video", [*_MIRROR, "{in}/not_a_video.mp4"],
    ("cannot open video file", "{in}/not_a_video.mp4"))
bad("new-batch-photo-as-job-list", ["batch", "{in}/face.jpg", "-o", "{out}"], "not UTF-8 text")
good("new-text-after-the-options", ["phonemes", "-o", "{out}/c.tsv", "Hello there."], ["c.tsv"])
bad("new-two-texts", ["phonemes", "-o", "{out}/c.tsv", "Hello", "there"], "unrecognized arguments: there", rc=2)
bad("new-export-web-no-text", ["export-web", "{photo}", "--fit", "{fit}", "-o", "{out}/web"], "give a TEXT to say")
bad("new-no-command", [], "required", rc=2)
bad("new-speak-nothing-given", ["speak"], "required", rc=2)
bad("new-overlay-as-text-file", ["fit", "{photo}", "-o", "{out}/f.json", "--overlay", "{out}/o.txt",
                                 "--no-register"], "cannot write an overlay image of type '.txt'")
bad("new-lead-in-float", [*SPEAK, "--lead-in", "1e3"], "argument --lead-in", rc=2)
bad("new-voice-a-path", ["phonemes", "Hi.", "--voice", "../../../etc/passwd", "-o", "{out}/c.tsv"],
    "unknown espeak-ng voice")
bad("new-controls-empty", [*RENDER, "--controls", ""], "--controls is empty")
bad("new-photo-and-text-swapped", ["speak", "Hi.", "{photo}", "-o", "{out}/x.mp4"], "Hi.: no such file")
bad("new-transcript-from-dev-null", ["phonemes", "--audio", "{in}/speech_22k.wav", "--text", "@/dev/null", "-o",
                                     "{out}/c.tsv"], "no words to align")
good("new-smallest-video", [*SPEAK, "--size", "16x16", "--fps", "1"], ["x.mp4"], check="video_size:16x16")


# ------------------------------------------------------------------ the inputs


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def _png_header_only(w: int, h: int) -> bytes:
    """A PNG that claims ``w`` x ``h`` (RGB) with one tiny data chunk: big on paper, 60 bytes on disk."""
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", zlib.compress(b"\0" * 64))
            + _png_chunk(b"IEND", b""))


def _wav_bytes(samples: np.ndarray, rate: int, *, width: int = 2) -> bytes:
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        a = np.asarray(samples)
        w.setnchannels(1 if a.ndim == 1 else a.shape[1])
        w.setsampwidth(width)
        w.setframerate(rate)
        w.writeframes(a.tobytes())
    return buf.getvalue()


def _wav_header(n_frames: int, rate: int) -> bytes:
    """A 16-bit mono PCM WAV header for ``n_frames`` samples."""
    data = n_frames * 2
    return (b"RIFF" + struct.pack("<I", 36 + data) + b"WAVE" + b"fmt " + struct.pack("<IHHIIHH", 16, 1, 1, rate,
            rate * 2, 2, 16) + b"data" + struct.pack("<I", data))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, astronaut_face, astronaut):
    """The inputs folder: photos, texts, timelines, audio, fit files; and the shared fit and its photo."""
    import cv2
    from PIL import Image

    from facemap.store.fitfile import Fit, save_fit
    from facemap.speech import synthesize
    from facemap.speech.audio import resample

    d = tmp_path_factory.mktemp("inputs")
    face, wf = astronaut_face
    rgb = Image.fromarray(np.ascontiguousarray(face[:, :, ::-1]))

    # photos
    cv2.imwrite(str(d / "face.png"), face)
    cv2.imwrite(str(d / "face.jpg"), face)
    cv2.imwrite(str(d / "face.bmp"), face)
    rgb.save(d / "face.tiff")
    grey = cv2.cvtColor(face, cv2.COLOR_BGR2GRAY)
    cv2.imwrite(str(d / "grey.jpg"), grey)
    cv2.imwrite(str(d / "grey.png"), grey)
    Image.fromarray(grey.astype(np.uint16) * 257).save(d / "grey16.png")
    cv2.imwrite(str(d / "rgb16.png"), face.astype(np.uint16) * 257)
    rgba = np.dstack([face[:, :, ::-1], np.full(face.shape[:2], 255, np.uint8)])
    Image.fromarray(rgba, "RGBA").save(d / "rgba.png")
    rgba[:40, :, 3] = 0  # the top band see-through (composited on white)
    Image.fromarray(rgba, "RGBA").save(d / "rgba_half_transparent.png")
    rgb.quantize(256).save(d / "palette.png")
    rgb.convert("CMYK").save(d / "cmyk.jpg", quality=95)
    tall = Image.fromarray(np.ascontiguousarray(face[:, 28:228, ::-1]))  # 200 x 256, stored on its side:
    side = tall.transpose(Image.Transpose.ROTATE_90)  # pixels 256 x 200, EXIF says "turn 90 degrees clockwise"
    exif = Image.Exif()
    exif[0x0112] = 6
    side.save(d / "exif_rotated.jpg", exif=exif.tobytes(), quality=95)
    rgb.save(d / "png_named.jpg", format="PNG")
    cv2.imwrite(str(d / "two_faces.png"), np.hstack([face, face]))
    big, _ = astronaut
    cv2.imwrite(str(d / "face_at_edge.png"), np.ascontiguousarray(big[12:268, 170:426]))  # eye 25 px from the edge
    cv2.imwrite(str(d / "face_cut_off.png"), np.ascontiguousarray(big[12:268, 240:496]))  # more than half outside
    cv2.imwrite(str(d / "noface.png"), np.full((256, 256, 3), 128, np.uint8))
    cv2.imwrite(str(d / "noise.png"), np.random.default_rng(0).integers(0, 256, (256, 256, 3), dtype=np.uint8))
    (d / "empty.png").write_bytes(b"")
    (d / "text.jpg").write_text("this is not a photo\n")
    (d / "not_a_video.mp4").write_text("this is not a video\n")
    (d / "html.png").write_text("<html><body>404 not found</body></html>\n")
    (d / "soi_garbage.jpg").write_bytes(b"\xff\xd8\xff" + bytes(range(256)) * 8)
    jpg = (d / "face.jpg").read_bytes()
    (d / "truncated.jpg").write_bytes(jpg[: len(jpg) * 2 // 5])
    png = (d / "face.png").read_bytes()
    (d / "truncated.png").write_bytes(png[: len(png) // 2])
    k = png.index(b"IDAT") + 40
    (d / "bad_crc.png").write_bytes(png[:k] + bytes([png[k] ^ 0xFF]) + png[k + 1:])
    bmp = (d / "face.bmp").read_bytes()
    (d / "truncated.bmp").write_bytes(bmp[:200])
    cv2.imwrite(str(d / "one_pixel.png"), np.zeros((1, 1, 3), np.uint8))
    cv2.imwrite(str(d / "tall_strip.png"), np.zeros((2000, 10, 3), np.uint8))
    (d / "huge_header.png").write_bytes(_png_header_only(20000, 20000))
    (d / "big_header.png").write_bytes(_png_header_only(9000, 9000))
    (d / "dir.png").mkdir()

    # the shared fit (the conftest's placement on the 256 x 256 face) and one of another photo
    fit = Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2), np.float32))
    save_fit(fit, d / "fit.json")

    # texts
    (d / "text_ok.txt").write_text("Hello from a file.\n")
    (d / "text_100k.txt").write_text("word " * 20_000)
    with open(d / "text_2M.txt", "wb") as f:
        f.truncate(2_000_000)
    (d / "binary.txt").write_bytes(b"\xff\xfe\x00\x81" * 10)
    (d / "empty.txt").write_text("")

    # timelines
    tl = d / "tl"
    tl.mkdir()
    for name, content in TIMELINE_CASES.items():
        (tl / name).write_text(content, encoding="utf-8")
    (tl / "utf16.tsv").write_bytes("0.00\tX\n0.10\tB\n0.30\tX\n".encode("utf-16"))
    (tl / "latin1.tsv").write_bytes("0.00\tX\n0.10\tB\n# caf\u00e9\n".encode("latin-1"))
    (tl / "binary.dat").write_bytes(bytes(range(256)))

    # audio
    sp = synthesize("Hello there.")
    a, sr = sp.audio, sp.sample_rate
    (d / "speech_22k.wav").write_bytes(_wav_bytes(a, sr))
    (d / "speech_8k.wav").write_bytes(_wav_bytes(resample(a, sr, 8000), 8000))
    (d / "speech_96k.wav").write_bytes(_wav_bytes(resample(a, sr, 96000), 96000))
    (d / "speech_stereo.wav").write_bytes(_wav_bytes(np.stack([a, a // 2], axis=1), sr))
    (d / "speech_8bit.wav").write_bytes(_wav_bytes(((a.astype(np.int32) >> 8) + 128).astype(np.uint8), sr,
                                                   width=1))
    a32 = a.astype(np.int32) << 16
    b24 = np.stack([(a32 >> 8) & 255, (a32 >> 16) & 255, (a32 >> 24) & 255], axis=1).astype(np.uint8)
    (d / "speech_24bit.wav").write_bytes(_wav_24(b24, sr))
    from scipy.io import wavfile

    wavfile.write(d / "speech_float.wav", sr, (a / 32768.0).astype(np.float32))
    import subprocess

    import imageio_ffmpeg

    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(d / "speech_22k.wav"),
                    str(d / "speech.flac")], check=True)
    ff = imageio_ffmpeg.get_ffmpeg_exe()
    for name, fmt in (("mp3_named.wav", "mp3"), ("flac_named.dat", "flac"), ("ogg_named.txt", "ogg"),
                      ("m4a_named.bin", "ipod")):  # encoded audio under another format's name
        subprocess.run([ff, "-v", "error", "-i", str(d / "speech_22k.wav"), "-f", fmt, str(d / name)], check=True)
    subprocess.run([ff, "-v", "error", "-f", "lavfi", "-i", "color=c=red:s=64x64:d=1", "-c:v", "libx264",
                    "-pix_fmt", "yuv420p", str(d / "silent_video.mp4")], check=True)
    (d / "empty.wav").write_bytes(b"")
    (d / "text.wav").write_text("not audio at all\n")
    (d / "corrupt_header.wav").write_bytes(b"RIFF\x10\x00\x00\x00WAVEfmt \xff\xff\xff\xff" + bytes(64))
    (d / "garbage.mp3").write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8)))
    (d / "silence.wav").write_bytes(_wav_bytes(np.zeros(16000, np.int16), 16000))
    (d / "header_claims_1h.wav").write_bytes(_wav_header(3600 * 16000, 16000) + bytes(2000))
    with open(d / "sparse_1h.wav", "wb") as f:  # a real hour of silence, as a sparse file (no disk used)
        f.write(_wav_header(3600 * 16000, 16000))
        f.truncate(44 + 3600 * 16000 * 2)
    (d / "rate_100hz.wav").write_bytes(_wav_bytes(a[:4000], 100))
    (d / "no_samples.wav").write_bytes(_wav_bytes(np.zeros(0, np.int16), 16000))

    # fit files
    fits = d / "fits"
    fits.mkdir()
    good_json = json.loads((d / "fit.json").read_text())

    def put(name, obj):
        (fits / name).write_text(obj if isinstance(obj, str) else json.dumps(obj))

    def changed(**kw):
        return {**good_json, **kw}

    put("empty.json", "")
    put("not_json.json", "nodes: 1, 2, 3\n")
    put("truncated.json", (d / "fit.json").read_text()[:5000])
    put("list.json", [1, 2, 3])
    put("wrong_format.json", changed(format="something-else"))
    put("wireframe_file.json", {"nodes": good_json["nodes"], "triangles": good_json["triangles"]})
    put("version_9.json", changed(version=9))
    put("no_nodes.json", {k: v for k, v in good_json.items() if k != "nodes"})
    nodes = [list(p) for p in good_json["nodes"]]
    nodes[17][0] = float("nan")
    put("nan_nodes.json", json.dumps(changed(nodes=nodes)))  # json writes NaN, as Python's json reads it
    nodes[17][0] = float("inf")
    put("inf_nodes.json", json.dumps(changed(nodes=nodes)))
    put("null_nodes.json", changed(nodes=None))
    put("nodes_3d.json", changed(nodes=[p + [0.0] for p in good_json["nodes"]]))
    put("bad_triangles.json", changed(triangles=[[0, 1, 100000]] + good_json["triangles"][1:]))
    put("bad_width.json", changed(width="wide"))
    put("zero_size.json", changed(width=0, height=0))
    feats = dict(good_json["features"])
    feats["mouth"] = [float("nan"), 1.0]
    put("nan_features.json", json.dumps(changed(features=feats)))
    put("deep.json", "[" * 100_000 + "]" * 100_000)
    put("other_photo.json", changed(width=512, height=256))
    (fits / "fitdir.json").mkdir()
    return d


def _wav_24(b24: np.ndarray, rate: int) -> bytes:
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(3)
        w.setframerate(rate)
        w.writeframes(b24.tobytes())
    return buf.getvalue()


# ------------------------------------------------------------------ running a row


def _fill(arg: str, inputs: Path, out: Path) -> str:
    return (arg.replace("{in}", str(inputs)).replace("{fit}", str(inputs / "fit.json"))
            .replace("{photo}", str(inputs / "face.png")).replace("{out}", str(out)))


def _listing(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


def run_cli(argv: list[str], capfd) -> tuple[int, str]:
    """``facemap.cli.main(argv)`` in-process: (exit status, stderr)."""
    from facemap.cli.main import main

    capfd.readouterr()
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse: usage errors
        rc = e.code if isinstance(e.code, int) else 1
    return rc, capfd.readouterr().err


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_cli_row(row, inputs, tmp_path, capfd, monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO(""))  # a kiosk that got this far reads nothing and ends
    out = tmp_path / "out"
    out.mkdir()
    argv = [_fill(a, inputs, out) for a in row.argv]
    if row.argv[:1] == ("kiosk",):
        argv.append("--exit-on-eof")
    rc, err = run_cli(argv, capfd)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    if row.expect is None:
        assert rc == 0, err
        for name in row.writes:
            assert (out / name).is_file(), _listing(out)
        assert not [p for p in _listing(out) if Path(p).name.startswith(".")], _listing(out)  # no temp files
        _extra_check(row, out, err)
        return
    expects = row.expect if isinstance(row.expect, tuple) else (row.expect,)
    assert rc == row.rc, err
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{err}"
    for expect in expects:
        assert _fill(expect, inputs, out) in lines[0], lines[0]
    assert lines[0].startswith("facemap"), lines[0]
    assert _listing(out) == [], f"left behind: {_listing(out)}"


def _extra_check(row: Row, out: Path, err: str) -> None:
    if row.check is None:
        return
    kind, _, arg = row.check.partition(":")
    if kind == "fit_size":
        d = json.loads((out / "fit.json").read_text())
        assert f"{d['width']}x{d['height']}" == arg  # the photo as a person sees it (EXIF applied)
    elif kind == "speech_cues":
        from facemap.speech import read_timeline

        name = row.writes[0]
        tl = read_timeline(out / name)
        assert len(tl) >= 2 and tl.end > 300  # found speech in it (a second of "Hello there.")
    elif kind == "container":
        import subprocess

        import imageio_ffmpeg

        r = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(out / row.writes[0])],
                           capture_output=True, text=True)
        assert f"Input #0, {arg}" in r.stderr, r.stderr[-500:]
        assert "h264" in r.stderr and "aac" in r.stderr
    elif kind == "video_size":
        from facemap.video.export import probe

        v = probe(out / row.writes[0])["video"]
        assert f"{v['width']}x{v['height']}" == arg
    elif kind == "image_size":
        import cv2

        h, w = cv2.imread(str(out / row.writes[0])).shape[:2]
        assert f"{w}x{h}" == arg
    else:
        raise ValueError(f"unknown check {row.check!r}")


# ------------------------------------------------------------------ HTTP


@dataclass(frozen=True)
class Req:
    id: str
    method: str
    path: str
    body: object = None  # JSON-able, or bytes sent as they are
    status: int = 400
    expect: str = ""
    headers: dict = field(default_factory=dict)


REQS = [
    Req("say-not-json", "POST", "/say", b"{not json", 400, "not valid JSON"),
    Req("say-json-list", "POST", "/say", b"[1, 2]", 400, "JSON object"),
    Req("say-json-string", "POST", "/say", b'"hello"', 400, "JSON object"),
    Req("say-empty-body", "POST", "/say", b"", 400, "JSON object"),
    Req("say-not-utf8", "POST", "/say", b"\xff\xfe{}", 400, "not valid JSON"),
    Req("say-deeply-nested", "POST", "/say", b"[" * 30000 + b"]" * 30000, 400, "not valid JSON"),
    Req("say-no-text", "POST", "/say", {"txt": "hi"}, 400, "missing 'text'"),
    Req("say-empty-text", "POST", "/say", {"text": ""}, 400, "empty"),
    Req("say-blank-text", "POST", "/say", {"text": " \t\n"}, 400, "empty"),
    Req("say-punctuation", "POST", "/say", {"text": "..."}, 400, "nothing to say"),
    Req("say-controls", "POST", "/say", {"text": "\u0001\u0002"}, 400, "nothing to say"),
    Req("say-emoji", "POST", "/say", {"text": "\U0001f600"}, 400, "nothing to say"),
    Req("say-emoji-with-tag", "POST", "/say", {"text": "[smile] \U0001f600\U0001f389"}, 400, "nothing to say"),
    Req("say-symbols", "POST", "/say", {"text": "# * ~"}, 400, "nothing to say"),
    Req("say-ok-emoji-in-words", "POST", "/say", {"text": "Hi \U0001f600"}, 202),
    Req("say-ok-digits", "POST", "/say", {"text": "42"}, 202),
    Req("say-text-number", "POST", "/say", {"text": 5}, 400, "must be a string"),
    Req("say-text-null", "POST", "/say", {"text": None}, 400, "must be a string"),
    Req("say-text-list", "POST", "/say", {"text": ["a"]}, 400, "must be a string"),
    Req("say-unknown-voice", "POST", "/say", {"text": "hi", "voice": "xx-nope"}, 400, "unknown espeak-ng voice"),
    Req("say-voice-number", "POST", "/say", {"text": "hi", "voice": 3}, 400, "voice must be"),
    Req("say-voice-shell", "POST", "/say", {"text": "hi", "voice": "en; rm -rf /"}, 400, "voice must be"),
    Req("say-rate-string", "POST", "/say", {"text": "hi", "rate": "fast"}, 400, "rate"),
    Req("say-rate-low", "POST", "/say", {"text": "hi", "rate": 10}, 400, "rate"),
    Req("say-rate-high", "POST", "/say", {"text": "hi", "rate": 100000}, 400, "rate"),
    Req("say-rate-bool", "POST", "/say", {"text": "hi", "rate": True}, 400, "rate"),
    Req("say-rate-float", "POST", "/say", {"text": "hi", "rate": 1e999}, 400, "rate"),
    Req("say-text-too-long", "POST", "/say", {"text": "x" * 301}, 413, "over the limit of 300"),
    Req("say-body-too-large", "POST", "/say", b"{" + b" " * (64 * 1024 + 1) + b"}", 413, "body is"),
    Req("say-bad-length", "POST", "/say", b"{}", 400, "bad Content-Length", {"Content-Length": "-5"}),
    Req("say-chunked", "POST", "/say", b"", 411, "chunked", {"Transfer-Encoding": "chunked"}),
    Req("stop-clear-string", "POST", "/stop", {"clear": "yes"}, 400, "'clear' must be"),
    Req("stop-not-json", "POST", "/stop", b"{bad", 400, "not valid JSON"),
    Req("unknown-path", "GET", "/nope", None, 404, "no such endpoint"),
    Req("unknown-post-path", "POST", "/nope", {}, 404, "no such endpoint"),
    Req("unknown-utterance", "GET", "/status/u999", None, 404, "u999"),
    Req("get-say", "GET", "/say", None, 405, "takes POST"),
    Req("put-say", "PUT", "/say", {}, 405, "use GET or POST"),
    Req("delete-say", "DELETE", "/say", None, 405, "use GET or POST"),
    Req("post-health", "POST", "/health", {}, 405, "takes GET"),
    Req("post-status", "POST", "/status", {}, 405, "takes GET"),
    Req("say-ok", "POST", "/say", {"text": "Hello."}, 202),
    Req("say-ok-mixed-scripts", "POST", "/say", {"text": "Hello \u041f\u0440\u0438\u0432\u0435\u0442"}, 202),
    Req("say-ok-voice-rate", "POST", "/say", {"text": "Bonjour.", "voice": "fr", "rate": 150}, 202),
]


@pytest.fixture(scope="module")
def kiosk_server(astronaut_face):
    """A kiosk session (wall clock, no sound, not ticking: what is queued stays queued) behind a real server."""
    from facemap.store.fitfile import Fit
    from facemap.live.clocks import WallOutput
    from facemap.face import Face
    from facemap.live.kiosk import KioskConfig, KioskSession
    from facemap.live.kiosk_http import make_server
    from facemap.rig import Rig

    photo, wf = astronaut_face
    fit = Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2), np.float32))
    s = KioskSession(Face(photo, fit, Rig(wf)), WallOutput(), config=KioskConfig(max_text_chars=300, max_queue=100))
    srv = make_server(s, "127.0.0.1", 0).start()
    yield s, srv
    srv.close()
    s.close()


def _send(srv, req: Req):
    host, port = srv.server_address[:2]
    if req.headers.get("Transfer-Encoding") or "Content-Length" in req.headers:
        # http.client would fix the headers up: write the request by hand.
        body = req.body if isinstance(req.body, bytes) else json.dumps(req.body).encode()
        head = f"{req.method} {req.path} HTTP/1.1\r\nHost: x\r\n" + "".join(
            f"{k}: {v}\r\n" for k, v in req.headers.items()) + "Connection: close\r\n\r\n"
        with socket.create_connection((host, port), timeout=10) as sock:
            sock.sendall(head.encode() + body)
            r = http.client.HTTPResponse(sock)
            r.begin()
            return r.status, r.read(), r.getheader("Content-Type")
    c = http.client.HTTPConnection(host, port, timeout=10)
    data = None if req.body is None else req.body if isinstance(req.body, bytes) else json.dumps(req.body).encode()
    c.request(req.method, req.path, body=data, headers={"Content-Type": "application/json"} if data else {})
    r = c.getresponse()
    out = r.status, r.read(), r.getheader("Content-Type")
    c.close()
    return out


@pytest.mark.parametrize("req", REQS, ids=[r.id for r in REQS])
def test_http_row(req, kiosk_server):
    s, srv = kiosk_server
    before = s.status()["queue"]
    status, raw, ctype = _send(srv, req)
    assert ctype == "application/json"
    body = json.loads(raw)
    assert status == req.status, body
    if status >= 400:
        assert set(body) == {"error"} and req.expect in body["error"], body
        assert "\n" not in body["error"] and "Traceback" not in body["error"]
        assert s.status()["queue"] == before  # nothing queued
    else:
        assert body["id"].startswith("u") and s.status()["queue"] == before + 1


# ------------------------------------------------------------------ output files' mode


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_outputs_get_the_mode_a_normal_write_gives(inputs, tmp_path, capfd, umask, mode):
    """Atomic writes (fit.json, overlay, cues) and exports (MP4) are not mkstemp's 0600."""
    old = os.umask(umask)
    try:
        rc, err = run_cli(["fit", str(inputs / "face.png"), "-o", str(tmp_path / "fit.json"), "--overlay",
                           str(tmp_path / "overlay.png"), "--no-register"], capfd)
        assert rc == 0, err
        rc, err = run_cli(["speak", str(inputs / "face.png"), "Hi.", "--fit", str(inputs / "fit.json"), "-o",
                           str(tmp_path / "hi.mp4"), "--cues", str(tmp_path / "hi.tsv"), "--size", "64x64",
                           "--fps", "8"], capfd)
        assert rc == 0, err
        rc, err = run_cli(["composite", str(inputs / "face.png"), "-o", str(tmp_path / "ref"), "--no-mirror"], capfd)
        assert rc == 0, err
    finally:
        os.umask(old)
    files = ["fit.json", "overlay.png", "hi.mp4", "hi.tsv", "ref/face.png", "ref/face.json", "ref/sources.json"]
    got = {f: oct((tmp_path / f).stat().st_mode & 0o777) for f in files}
    assert got == {f: oct(mode) for f in files}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.json", "hi.mp4", "hi.tsv", "overlay.png", "ref"]


# Commands with no row of their own, and where their bad input is checked instead (none now).
_NOT_IN_TABLE: dict[str, str] = {}


def test_table_covers_every_command_and_route(astronaut_face):
    """Every command of the CLI, and every route of the kiosk's API, has rows here (or says where instead)."""
    from facemap.cli.main import build_parser
    from facemap.face import Face
    from facemap.live.clocks import WallOutput
    from facemap.live.kiosk import KioskSession
    from facemap.live.kiosk_app import build_app
    from facemap.store.fitfile import Fit
    from facemap.rig import Rig

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    commands = set(sub.choices)
    in_table = {r.argv[0] for r in ROWS if r.argv}  # (one row gives no command at all)
    assert in_table <= commands, in_table - commands
    assert not in_table & set(_NOT_IN_TABLE), "a command with rows is still listed as having none"
    assert commands - in_table == set(_NOT_IN_TABLE), f"commands without rows: {commands - in_table - set(_NOT_IN_TABLE)}"
    # the API's routes (the page's own files and feed are read-only GETs, tested in test_web.py)
    photo, wf = astronaut_face
    fit = Fit(wireframe=wf, width=256, height=256, features=np.zeros((5, 2), np.float32))
    with KioskSession(Face(photo, fit, Rig(wf)), WallOutput()) as s:
        api = {r.path.split("{")[0].rstrip("/") or "/" for r in build_app(s).routes}
    hit = {"/" + q.path.split("/")[1] for q in REQS}
    assert api - {"/login"} <= hit, api - hit  # /login is a form for people (test_web.py)
    # each row once, both kinds of row, and every area the table covers
    assert len({r.id for r in ROWS}) == len(ROWS) and len({r.id for r in REQS}) == len(REQS)
    for area in ("image-", "text-", "timeline-", "audio-", "fit-", "out-"):
        assert any(r.id.startswith(area) and r.expect is not None for r in ROWS), area
    assert any(r.expect is None for r in ROWS) and any(q.status < 400 for q in REQS)
    print(f"\nbad-input table: {len(ROWS)} command-line rows + {len(REQS)} HTTP rows, "
          f"{len(in_table)} of {len(commands)} commands")