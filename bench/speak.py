"""Speak benchmark: a ~10 s sentence on the bundled face, at 512x512 and 1280x720.

Prints the time in TTS, timeline (control track), rendering and encoding,
the whole run as a multiple of real time, and the audio-video offset
measured from the output file itself: the mouth's opening in the decoded
frames (darkness inside the fitted mouth) cross-correlated with the decoded
audio's envelope; a positive offset means the picture lags the sound.

Run: ``python bench/speak.py``.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from facemap.export import decode_audio  # noqa: E402
from facemap.mapping.fitting import fit  # noqa: E402
from facemap.image import load_image  # noqa: E402
from facemap.speech import control_track, synthesize  # noqa: E402
from facemap.video import RenderTimes, VideoSettings, render_video  # noqa: E402

TEXT = ("Hello, and welcome to the museum of computing. Today we will look at the first machines, "
        "the people who built them, and the programs that made them useful.")
PHOTO = ROOT / "assets" / "faces" / "astronaut.jpg"
FPS = 30.0


def mouth_signal(path: Path, fitted, size) -> np.ndarray:
    """Per-frame mouth opening: mean darkness inside the rest-pose mouth, scaled to the video."""
    import imageio_ffmpeg

    w, h = size
    s = min(w / fitted.width, h / fitted.height)
    ox, oy = (w - fitted.width * s) / 2, (h - fitted.height * s) / 2
    lips = fitted.wireframe.nodes[fitted.wireframe.group("lips")] * s + [ox, oy]
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [cv2.convexHull(lips.astype(np.int32))], 1)
    m = mask.astype(bool)
    reader = imageio_ffmpeg.read_frames(str(path))
    next(reader)
    vals = []
    for raw in reader:
        f = np.frombuffer(raw, np.uint8).reshape(h, w, 3)
        g = cv2.cvtColor(f, cv2.COLOR_RGB2GRAY)
        vals.append(255.0 - float(g[m].mean()))
    return np.asarray(vals)


def audio_envelope(path: Path, n_frames: int) -> np.ndarray:
    a, sr = decode_audio(path, 16000)
    per = sr / FPS
    env = np.array([np.sqrt(np.mean(a[int(i * per):int((i + 1) * per)].astype(np.float64) ** 2) + 1e-9)
                    for i in range(n_frames)])
    return env


def best_lag(video: np.ndarray, audio: np.ndarray, max_lag: int = 8) -> int:
    """Lag (frames) maximising the correlation of the two signals; + means video later."""
    v = (video - video.mean()) / (video.std() + 1e-9)
    a = (audio - audio.mean()) / (audio.std() + 1e-9)
    best, best_c = 0, -np.inf
    for lag in range(-max_lag, max_lag + 1):
        if lag >= 0:
            c = np.dot(v[lag:], a[:len(a) - lag]) / (len(a) - lag)
        else:
            c = np.dot(v[:lag], a[-lag:]) / (len(a) + lag)
        if c > best_c:
            best, best_c = lag, c
    return best


def run(size, photo, fitted, out_dir: Path) -> dict:
    t0 = time.perf_counter()
    speech = synthesize(TEXT)
    t_tts = time.perf_counter() - t0
    t0 = time.perf_counter()
    track = control_track(speech.timeline, fps=FPS, seed=0)
    t_tl = time.perf_counter() - t0
    times = RenderTimes()
    out = out_dir / f"speak_{size[0]}x{size[1]}.mp4"
    t0 = time.perf_counter()
    render_video(out, photo, fitted, track, duration_ms=speech.duration, audio=speech.audio,
                 sample_rate=speech.sample_rate, settings=VideoSettings(fps=FPS, size=size), times=times)
    t_video = time.perf_counter() - t0
    total = t_tts + t_tl + t_video
    dur = speech.duration / 1000
    vid = mouth_signal(out, fitted, size)
    env = audio_envelope(out, len(vid))
    lag = best_lag(vid, env)
    # the same measure on the intended mouth (the control track itself), to separate
    # the file's offset from how lip motion naturally leads or trails loudness
    jaw = np.array([track.sample(i * 1000 / FPS)[0] for i in range(len(vid))])
    lag_ref = best_lag(jaw, env)
    lag_file = best_lag(vid, jaw)
    return {"size": f"{size[0]}x{size[1]}", "speech_s": round(dur, 2), "tts_s": round(t_tts, 3),
            "timeline_s": round(t_tl, 4), "render_s": round(times.render, 3),
            "encode_s": round(t_video - times.render, 3), "total_s": round(total, 3),
            "x_realtime": round(dur / total, 2), "frames": len(vid),
            "av_offset_frames": lag, "track_vs_audio_frames": lag_ref, "video_vs_track_frames": lag_file}


def main() -> None:
    photo = load_image(PHOTO)
    t0 = time.perf_counter()
    fitted = fit(photo)
    t_fit = time.perf_counter() - t0
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for size in ((512, 512), (1280, 720)):
            rows.append(run(size, photo, fitted, Path(d)))
    print(f"fit (once, first call incl. model load): {t_fit * 1000:.0f} ms")
    cols = ["size", "speech_s", "tts_s", "timeline_s", "render_s", "encode_s", "total_s", "x_realtime",
            "av_offset_frames", "track_vs_audio_frames", "video_vs_track_frames"]
    print(" ".join(f"{c:>14s}" for c in cols))
    for r in rows:
        print(" ".join(f"{str(r[c]):>14s}" for c in cols))
    print("av_offset_frames: mouth darkness in the decoded video vs the decoded audio envelope;"
          " track_vs_audio: the same for the intended jaw track; video_vs_track: decoded mouth vs jaw track")
    print(json.dumps({"speak": rows}))


if __name__ == "__main__":
    main()
