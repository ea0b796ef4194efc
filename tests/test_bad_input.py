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
    "emoji": "\U0001f600",
    "digits": "12345",
    "file": "@{in}/text_ok.txt",
}
for name, (text, msg) in BAD_TEXTS.items():
    bad(f"text-phonemes-{name}", ["phonemes", text, "-o", "{out}/c.tsv"], msg)
    bad(f"text-speak-{name}", ["speak", "{photo}", text, "--fit", "{fit}", "-o", "{out}/x.mp4"], msg)
for name, text in GOOD_TEXTS.items():
    good(f"text-phonemes-{name}", ["phonemes", text, "-o", "{out}/c.tsv"], ["c.tsv"])
for name, opts, msg in [
    ("unknown-voice", ["--voice", "zz-zz"], "unknown espeak-ng voice 'zz-zz'"),
    ("empty-voice", ["--voice", ""], "voice must be"),
    ("slow-rate", ["--rate", "10"], "rate must be"),
    ("fast-rate", ["--rate", "5000"], "rate must be"),
]:
    bad(f"text-phonemes-{name}", ["phonemes", "Hi.", *opts, "-o", "{out}/c.tsv"], msg)
    bad(f"text-speak-{name}", [*SPEAK, *opts], msg)
bad("text-speak-rate-not-a-number", [*SPEAK, "--rate", "fast"], "invalid int value", rc=2)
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
    "text.wav": "not a readable WAV file",
    "corrupt_header.wav": "not a readable WAV file",
    "garbage.mp3": "not a readable audio file",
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

    from facemap.fitfile import Fit, save_fit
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
    if row.argv[0] == "kiosk":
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
    from facemap.fitfile import Fit
    from facemap.live.audio_out import WallOutput
    from facemap.live.kiosk import Face, KioskConfig, KioskSession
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


# Commands with no row of their own, and where their bad input is checked instead.
_NOT_IN_TABLE = {
    "batch": "a job list's problems are all reported at once (tests/test_batch.py)",
}


def test_table_covers_every_command_and_route(astronaut_face):
    """Every command of the CLI, and every route of the kiosk's API, has rows here (or says where instead)."""
    from facemap.cli.main import build_parser
    from facemap.fitfile import Fit
    from facemap.live.audio_out import WallOutput
    from facemap.live.kiosk import Face, KioskSession
    from facemap.live.kiosk_app import build_app
    from facemap.rig import Rig

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    commands = set(sub.choices)
    in_table = {r.argv[0] for r in ROWS}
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