"""Talking face end to end: speech -> controls -> rig -> GL frames -> MP4 with sound."""

import json
import subprocess
import sys
import wave

import cv2
import numpy as np
import pytest

from facemap.rig.control import CONTROL_NAMES
from facemap.video.export import frame_count, probe
from facemap.mapping.fitting import fit
from facemap.rig import Rig
from facemap.speech import Phoneme, control_track, synthesize, write_wav

from _faces import ROOT, astronaut_bgr

BILABIALS = {Phoneme.P, Phoneme.B, Phoneme.M}
FPS = 30


@pytest.fixture(scope="module")
def face():
    img = astronaut_bgr()
    return img, fit(img)


@pytest.fixture(scope="module")
def speech():
    return synthesize("Bob bought a map, and papa made a big pot of hot apple mash.")


def _lip_gap(wf, nodes):
    """Mean vertical gap (px) between the inner upper and lower lip, corners excluded."""
    up = nodes[wf.group("upper_lip_inner")[2:-2]]
    lo = nodes[wf.group("lower_lip_inner")[2:-2]]
    return float(np.mean(lo[:, 1] - up[:, 1]))


def _mouth_dark_fraction(rgba, wf, rest_nodes, rest_rgba):
    """Share of the lips' box darker than 0.35x the rest frame's median there (mostly skin).

    The open mouth's cavity is shaded, not black (below 0.35x the skin's luminance, as
    ``tests/test_render.py`` holds it), so the threshold follows the face's own brightness.
    """
    lips = rest_nodes[wf.group("lips")]
    x0, y0 = lips.min(axis=0).astype(int) - 2
    x1, y1 = lips.max(axis=0).astype(int) + 2
    g = cv2.cvtColor(rgba[y0:y1, x0:x1, :3], cv2.COLOR_RGB2GRAY).astype(np.float64)
    skin = float(np.median(cv2.cvtColor(rest_rgba[y0:y1, x0:x1, :3], cv2.COLOR_RGB2GRAY)))
    return float((g < 0.35 * skin).mean())


def test_bilabials_close_and_open_vowels_open_on_nodes_and_frames(face, speech, gl):
    from render.offscreen import OffscreenRenderer

    img, f = face
    wf = f.wireframe
    rig = Rig(wf)
    track = control_track(speech.timeline, fps=FPS, blinks=False, idle=False)
    iod = np.linalg.norm(f.ibug68[45] - f.ibug68[36])
    mids = {"closed": [], "open": []}
    for seg in speech.timeline:
        mid = (seg.start + seg.end) // 2
        if seg.value in BILABIALS:
            mids["closed"].append(mid)
        elif seg.value == Phoneme.AA and seg.end - seg.start >= 60:
            mids["open"].append(mid)
    assert len(mids["closed"]) >= 8 and len(mids["open"]) >= 2
    with OffscreenRenderer(img, wf, context=gl) as r:
        rest = r.render(wf.nodes)
        closed_dark, open_dark = [], []
        for t in mids["closed"]:
            nodes = rig.pose(track.sample(t))
            assert _lip_gap(wf, nodes) <= 0.01 * iod, t
            closed_dark.append(_mouth_dark_fraction(r.render(nodes), wf, wf.nodes, rest))
        for t in mids["open"]:
            nodes = rig.pose(track.sample(t))
            assert _lip_gap(wf, nodes) >= 0.15 * iod, t
            open_dark.append(_mouth_dark_fraction(r.render(nodes), wf, wf.nodes, rest))
    # closed lips show no mouth cavity; open vowels show a lot of it
    assert max(closed_dark) < 0.02, closed_dark
    assert min(open_dark) > 0.10, open_dark


def test_mp4_frames_streams_and_durations(face, speech, tmp_path):
    from facemap.video import VideoSettings, render_video

    img, f = face
    track = control_track(speech.timeline, fps=FPS)
    out = tmp_path / "s.mp4"
    render_video(out, img, f, track, duration_ms=speech.duration, audio=speech.audio,
                 sample_rate=speech.sample_rate, settings=VideoSettings(fps=FPS, size=(320, 240)))
    info = probe(out)
    n = frame_count(speech.duration, FPS)
    assert info["video"]["frames"] == n
    assert info["video"]["codec"].startswith("h264")
    assert (info["video"]["width"], info["video"]["height"]) == (320, 240)
    assert abs(info["video"]["duration"] - info["audio"]["duration"]) <= 1.0 / FPS
    assert abs(info["audio"]["duration"] - speech.duration / 1000) <= 1.0 / FPS + 0.03


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "facemap", *args], capture_output=True, text=True, cwd=ROOT)


def test_cli_speak_lipsync_animate_phonemes(tmp_path, speech):
    photo = str(ROOT / "assets" / "faces" / "astronaut.jpg")
    fitj = tmp_path / "fit.json"
    assert _cli("fit", photo, "-o", str(fitj)).returncode == 0
    out = tmp_path / "hi.mp4"
    r = _cli("speak", photo, "Hello there.", "-o", str(out), "--fit", str(fitj), "--size", "256x256",
             "--cues", str(tmp_path / "hi.json"))
    assert r.returncode == 0, r.stderr
    info = probe(out)
    assert "audio" in info and info["video"]["width"] == 256
    cues = json.loads((tmp_path / "hi.json").read_text())
    assert cues["mouthCues"] and cues["mouthCues"][0]["start"] == 0

    wav = tmp_path / "speech.wav"
    write_wav(wav, speech.audio, speech.sample_rate)
    r = _cli("lipsync", photo, str(wav), "--text", "Bob bought a map, and papa made a big pot of hot apple mash.",
             "-o", str(tmp_path / "ls.mp4"), "--fit", str(fitj), "--size", "128x128")
    assert r.returncode == 0, r.stderr
    # the speech plus the rest lead-in (100 ms) and tail (200 ms, after the mouth settles)
    assert probe(tmp_path / "ls.mp4")["audio"]["duration"] >= speech.duration / 1000 + 0.28

    tsv = tmp_path / "cues.tsv"
    r = _cli("phonemes", "--audio", str(wav), "-o", str(tsv))
    assert r.returncode == 0, r.stderr
    lines = tsv.read_text().splitlines()
    assert len(lines) > 5 and all(len(l.split("\t")) == 2 for l in lines)
    r = _cli("animate", photo, "--timeline", str(tsv), "--audio", str(wav), "-o", str(tmp_path / "an.mp4"),
             "--fit", str(fitj), "--size", "128x128")
    assert r.returncode == 0, r.stderr
    from facemap.speech import read_timeline
    from facemap.speech.rest import rest_ends

    expect = rest_ends(read_timeline(tsv), fps=30, audio_ms=speech.duration).n_frames
    assert probe(tmp_path / "an.mp4")["video"]["frames"] == expect


def test_cli_bad_speech_inputs(tmp_path):
    photo = str(ROOT / "assets" / "faces" / "astronaut.jpg")
    out = tmp_path / "x.mp4"
    silent = tmp_path / "silent.wav"
    with wave.open(str(silent), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(16000)
        w.writeframes(np.zeros(16000, np.int16).tobytes())
    (tmp_path / "bad.wav").write_bytes(b"RIFF\x00\x00\x00\x00WAVEjunk")
    (tmp_path / "bad.tsv").write_text("0.00\tA\nnot a cue line\n")
    cases = [
        (("speak", photo, "   ", "-o", str(out)), "empty"),
        (("speak", photo, "x" * 6000, "-o", str(out)), "characters"),
        (("speak", photo, "Hi.", "--voice", "no-such-voice", "-o", str(out)), "unknown espeak-ng voice"),
        (("lipsync", photo, str(silent), "-o", str(out)), "silent"),
        (("lipsync", photo, str(tmp_path / "bad.wav"), "-o", str(out)), "bad.wav"),
        (("animate", photo, "--timeline", str(tmp_path / "bad.tsv"), "-o", str(out)), "bad.tsv:2"),
    ]
    for args, msg in cases:
        r = _cli(*args)
        assert r.returncode != 0, args
        assert msg in r.stderr, (args, r.stderr)
        assert "Traceback" not in r.stderr
        assert not out.exists()
    assert not list(tmp_path.glob(".export-*"))


def test_closure_pass_pins_every_bilabial_and_keeps_a_frame_closed(speech):
    track = control_track(speech.timeline, fps=FPS, blinks=False, idle=False)
    k = CONTROL_NAMES.index("lip_close")
    frames = np.arange(0, speech.duration, 1000 / FPS)
    for seg in speech.timeline:
        if seg.value in BILABIALS:
            mid = (seg.start + seg.end) / 2
            assert track.sample(round(mid))[k] == 1.0
            near = frames[np.abs(frames - mid) <= 500 / FPS]
            assert max(track.sample(t)[k] for t in near) == 1.0
