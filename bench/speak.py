"""Speak benchmark: a ~10 s sentence on the bundled face, at 512x512 and 1280x720.

Prints the time in TTS, timeline (control track), rendering and encoding,
the whole run as a multiple of real time, and the audio-video offset
measured from the output file itself: the mouth's opening in the decoded
frames (darkness inside the fitted mouth) cross-correlated with the decoded
audio's envelope; a positive offset means the picture lags the sound.

Run: ``python bench/speak.py``.

``--whole-process`` times the command as a user runs it instead: ``facemap
speak`` at 512x512 and 1280x720 and ``facemap render PHOTO --fit fit.json``
(the start-up), each run ``--runs`` times in fresh processes after one
warm-up (which stores the photo's fit and compiles the modules' bytecode), beside a bare
``moderngl.create_standalone_context(backend="egl")`` process; with
``--baseline DIR`` (another checkout, e.g. a ``git worktree`` of an older
commit) the same commands of that checkout run alternately with these, so
both see the same machine load.  ``--photo PATH`` times another face than the
bundled astronaut, e.g. a close-up whose face fills the frame
(``~/.cache/facemap/corpus/audrey.jpg``: most of each frame is redrawn).  It ends with one JSON line
``{"realtime_x": {"512x512": ..., "1280x720": ...}, "startup_s": ...,
"stages_ms_per_frame": {...}}`` (and ``"baseline": {...}`` alike), medians.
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

from facemap.video.export import decode_audio  # noqa: E402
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


def _timed(cmd: list[str], cwd: Path, env: dict) -> float:
    import subprocess

    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:4])}... failed: {r.stderr.strip()[-500:]}")
    return dt


def _stages(checkout: Path, size, env: dict, photo: Path = PHOTO) -> dict:
    """Per-frame stage times of one in-process render_video run of ``checkout`` (ms per frame)."""
    import subprocess

    code = f"""
import json, sys, time
sys.path.insert(0, {str(checkout)!r})
from facemap.face import load_photo_and_fit
from facemap.speech import synthesize
from facemap.speech.rest import RestEnds, pad_audio, rest_ends
from facemap.video import RenderTimes, VideoSettings, render_video
photo, fit = load_photo_and_fit({str(photo)!r})
s = synthesize({TEXT!r})
r = rest_ends(s.timeline, fps={FPS}, audio_ms=s.duration, rest=RestEnds(None, None))
t = RenderTimes()
t0 = time.perf_counter()
render_video({str(Path(tempfile.gettempdir()) / 'facemap-bench-stages.mp4')!r}, photo, fit, r.track,
             duration_ms=r.duration_ms, audio=pad_audio(s.audio, s.sample_rate, r.lead_in),
             sample_rate=s.sample_rate, settings=VideoSettings(fps={FPS}, size={tuple(size)!r}), times=t)
wall = time.perf_counter() - t0
n = t.frames
out = dict(frames=n, wall=wall * 1e3 / n, render=t.render * 1e3 / n, encode_wait=t.encode_wait * 1e3 / n)
for k in ("setup", "encoder_cpu", "pixels"):
    if hasattr(t, k):
        out[k] = getattr(t, k) * (1e3 if k == "setup" else 1e3 / n if k == "encoder_cpu" else 1 / n)
print(json.dumps(out))
"""
    r = subprocess.run([sys.executable, "-c", code], cwd=checkout, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"stages of {checkout} failed: {r.stderr.strip()[-800:]}")
    d = json.loads(r.stdout.strip().splitlines()[-1])
    if "setup" in d:
        d["setup_ms"] = d.pop("setup")
    if "pixels" in d:
        d["dirty_share"] = d.pop("pixels") / (size[0] * size[1])
    return {k: round(v, 3) for k, v in d.items()}


def whole_process(runs: int, baseline: Path | None, photo: Path = PHOTO) -> None:
    import os

    env = dict(os.environ)
    # as a user's install runs: modules load from compiled bytecode (written by the warm-up runs
    # below), not compiled from source each time, as they are where PYTHONDONTWRITEBYTECODE is set
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    speech_s = synthesize(TEXT).duration / 1000.0
    sizes = {"512x512": [], "1280x720": ["--size", "1280x720"]}
    checkouts = {"this": ROOT}
    if baseline is not None:
        checkouts["baseline"] = baseline.resolve()
    results: dict = {name: {"speak_s": {k: [] for k in sizes}, "render_s": []} for name in checkouts}
    bare: list[float] = []
    bare_cmd = [sys.executable, "-c", "import numpy, cv2, moderngl; moderngl.create_standalone_context(backend='egl')"]
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        env["FACEMAP_CACHE"] = str(d / "cache")
        fits = {}
        for name, co in checkouts.items():
            fits[name] = d / f"fit-{name}.json"
            _timed([sys.executable, "-m", "facemap", "fit", str(photo), "-o", str(fits[name])], co, env)
            for extra in sizes.values():  # warm-up: stores the fit, fills the OS caches
                _timed([sys.executable, "-m", "facemap", "speak", str(photo), TEXT, "-o", str(d / "w.mp4"), *extra],
                       co, env)
            _timed([sys.executable, "-m", "facemap", "render", str(photo), "--fit", str(fits[name]), "-o",
                    str(d / "w.png")], co, env)
        for _ in range(runs):
            bare.append(_timed(bare_cmd, d, env))
            for name, co in checkouts.items():  # alternately, so both see the same load
                for label, extra in sizes.items():
                    results[name]["speak_s"][label].append(_timed(
                        [sys.executable, "-m", "facemap", "speak", str(photo), TEXT, "-o", str(d / "o.mp4"), *extra],
                        co, env))
                results[name]["render_s"].append(_timed(
                    [sys.executable, "-m", "facemap", "render", str(photo), "--fit", str(fits[name]), "-o",
                     str(d / "o.png")], co, env))
        out: dict = {}
        for name, co in checkouts.items():
            r = results[name]
            entry = {
                "realtime_x": {k: round(speech_s / float(np.median(v)), 2) for k, v in r["speak_s"].items()},
                "speak_s": {k: round(float(np.median(v)), 3) for k, v in r["speak_s"].items()},
                "startup_s": round(float(np.median(r["render_s"])), 3),
                "stages_ms_per_frame": {k: _stages(co, tuple(int(x) for x in k.split("x")), env, photo)
                                        for k in sizes},
            }
            out[name] = entry
    bare_s = round(float(np.median(bare)), 3)
    for name, e in out.items():
        print(f"{name}: " + ", ".join(f"{k} {v}x real time ({e['speak_s'][k]} s)" for k, v in e["realtime_x"].items())
              + f"; render start-up {e['startup_s']} s ({e['startup_s'] / bare_s:.2f}x a bare EGL context, {bare_s} s)")
        for k, st in e["stages_ms_per_frame"].items():
            print(f"   {k} per frame: " + ", ".join(f"{a} {b}" for a, b in st.items()))
    line = dict(out["this"], photo=photo.name, speech_s=round(speech_s, 2), bare_context_s=bare_s, runs=runs)
    if "baseline" in out:
        line["baseline"] = out["baseline"]
    print(json.dumps(line))


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--whole-process", action="store_true", help="time the CLI as a user runs it")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--baseline", type=Path, help="another checkout to time alternately (with --whole-process)")
    ap.add_argument("--photo", type=Path, default=PHOTO,
                    help="the face (default the bundled astronaut; a close-up such as the corpus's audrey.jpg "
                         "fills the frame, so most of each frame is redrawn)")
    args = ap.parse_args()
    if args.whole_process:
        if not args.photo.is_file():
            raise SystemExit(f"{args.photo}: no such photo")
        whole_process(args.runs, args.baseline, args.photo.resolve())
        return
    photo = load_image(args.photo)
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
