"""``facemap puppet`` as a whole process: is it real time at the driver's size, and is the sound in sync?

Usage: python bench/puppet.py [--video franck.mp4] [--frames 300] [--runs 1] [--baseline DIR]

Makes a driver of the video's first N frames with a sound of its own
picture: a 220 Hz tone whose loudness, frame by frame, is the driver's mouth
opening (the darkness inside its tracked mouth), plus a 1 ms click every
0.5 s; franck.mp4 itself is silent.  Its first frame is the photo, fitted
and rigged once (a 2-frame puppet run fills the fit, rig and calibration
caches, as on a second run).  Then
``facemap puppet FIRST.png DRIVER.mp4 -o OUT.mp4`` runs as a subprocess,
``--runs`` times (with ``--baseline DIR``, another checkout such as
``/work/base``, its command runs alternately with this one's, so both see
the same load):

* wall time over the driver's duration is the real-time factor (< 1 is
  faster than real time), and the process's CPU time (user + system) over
  the duration says how many cores real time needs;
* sound: the output's sound cross-correlated with the driver's (the clicks:
  the lag in ms);
* picture against sound: the output's mouth (darkness inside the same mouth
  region, the photo being the driver's first frame) cross-correlated with
  the output's sound envelope, frame by frame: the lag in frames (+: the
  picture late), what a viewer sees.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
import wave
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]  # keep `import render` the package
sys.path.insert(0, str(ROOT))

import cv2

from facemap.video.export import decode_audio, ffmpeg_exe
from facemap.track.tracker import read_video_frames


def _mouth_mask(frame: np.ndarray) -> np.ndarray:
    """(H, W) bool: the tracked mouth of ``frame`` (the inner and outer lips' hull), a little dilated."""
    from facemap.track import Tracker, TrackerConfig

    t = Tracker(TrackerConfig(gaze=False)).step(frame)
    if t is None:
        raise SystemExit("no face in the driver's first frame")
    m = np.zeros(frame.shape[:2], np.uint8)
    cv2.fillPoly(m, [cv2.convexHull(t.ibug68[48:68].astype(np.int32))], 1)
    return cv2.dilate(m, np.ones((5, 5), np.uint8)).astype(bool)


def _mouth_signal(frames, mask: np.ndarray) -> np.ndarray:
    return np.array([255.0 - float(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)[mask].mean()) for f in frames])


def _envelope(a: np.ndarray, sr: int, fps: float, n: int) -> np.ndarray:
    per = sr / fps
    return np.array([np.sqrt(np.mean(a[int(i * per):int((i + 1) * per)].astype(np.float64) ** 2) + 1e-9)
                     for i in range(n)])


def _best_lag(video: np.ndarray, audio: np.ndarray, max_lag: int = 8) -> int:
    """Lag (frames) maximising the correlation of the two signals; + means the picture later."""
    v = (video - video.mean()) / (video.std() + 1e-9)
    a = (audio - audio.mean()) / (audio.std() + 1e-9)
    best, best_c = 0, -np.inf
    for lag in range(-max_lag, max_lag + 1):
        c = np.dot(v[lag:], a[:len(a) - lag]) if lag >= 0 else np.dot(v[:lag], a[-lag:])
        c /= len(a) - abs(lag)
        if c > best_c:
            best, best_c = lag, c
    return best


def _make_driver(a, d: Path):
    frames = list(read_video_frames(a.video, max_frames=a.frames))
    if a.size:
        sw, sh = (int(v) for v in a.size.split("x"))
        frames = [cv2.resize(f, (sw, sh), interpolation=cv2.INTER_CUBIC) for f in frames]
    fps = cv2.VideoCapture(a.video).get(cv2.CAP_PROP_FPS)
    h, w = frames[0].shape[:2]
    cv2.imwrite(str(d / "first.png"), frames[0])
    mask = _mouth_mask(frames[0])
    mouth = _mouth_signal(frames, mask)
    loud = np.clip((mouth - mouth.min()) / max(float(np.ptp(mouth)), 1e-6), 0, 1)
    sr = 16000
    n = round(len(frames) / fps * sr)
    t = np.arange(n) / sr
    amp = np.interp(t, (np.arange(len(frames)) + 0.5) / fps, loud)
    sound = 12000.0 * amp * np.sin(2 * np.pi * 220.0 * t)
    for k in range(0, n, sr // 2):
        sound[k:k + 16] = 20000
    with wave.open(str(d / "sound.wav"), "wb") as wf:
        wf.setnchannels(1)
        wf.setsampwidth(2)
        wf.setframerate(sr)
        wf.writeframes(np.clip(sound, -32767, 32767).astype(np.int16).tobytes())
    drv = d / "driver.mp4"
    subprocess.run([ffmpeg_exe(), "-loglevel", "error", "-y", "-i", a.video, "-i", str(d / "sound.wav"),
                    "-frames:v", str(len(frames)), *(["-vf", f"scale={w}:{h}"] if a.size else []), "-map", "0:v:0",
                    "-map", "1:a:0", "-c:v", "libx264", "-preset", "veryfast", "-c:a", "aac", str(drv)], check=True)
    return drv, len(frames), fps, (w, h), mask, sr


def _run(root: Path, d: Path, drv: Path, out: Path) -> tuple[float, float]:
    """(wall s, CPU s) of one ``facemap puppet`` of ``root``'s checkout."""
    env = dict(os.environ, PYTHONPATH=str(root))
    cmd = [sys.executable, "-m", "facemap", "puppet", str(d / "first.png"), str(drv), "-o", str(out), "-q"]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd=str(root), capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{root}: {r.stderr}")
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _sync(drv: Path, out: Path, mask: np.ndarray, sr: int, fps: float, n: int) -> tuple[float, int]:
    """(the output's sound lag behind the driver's, ms; the output's picture lag behind its sound, frames)."""
    a_in, _ = decode_audio(drv, sr)
    a_out, _ = decode_audio(out, sr)
    m = min(len(a_in), len(a_out))
    x, y = a_in[:m].astype(float), a_out[:m].astype(float)
    lags = np.arange(-sr // 10, sr // 10)
    cc = [np.dot(x[max(0, -k):m - max(0, k)], y[max(0, k):m - max(0, -k)]) for k in lags]
    lag_ms = 1000.0 * lags[int(np.argmax(cc))] / sr
    shown = _mouth_signal(read_video_frames(out), mask)
    return lag_ms, _best_lag(shown[:n], _envelope(a_out, sr, fps, len(shown[:n])))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--video", default=str(Path.home() / ".cache/facemap/corpus/franck.mp4"))
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", help="resize the driver (and so the photo, its first frame) to WxH")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--baseline", type=Path, help="another checkout whose puppet runs alternately with this one's")
    a = ap.parse_args()
    d = Path(tempfile.mkdtemp(prefix="bench-puppet-"))
    drv, n, fps, (w, h), mask, sr = _make_driver(a, d)
    dur = n / fps
    trees = [("this", ROOT)] + ([("baseline", a.baseline.resolve())] if a.baseline else [])
    for _, root in trees:  # fills the fit, rig (and calibration) caches: the timed runs are second runs
        env = dict(os.environ, PYTHONPATH=str(root))
        warm = subprocess.run([sys.executable, "-m", "facemap", "puppet", str(d / "first.png"), str(drv), "--frames",
                               "2", "-o", str(d / "warm.mp4")], env=env, cwd=str(root), capture_output=True,
                              text=True, check=False)
        if warm.returncode != 0:
            raise SystemExit(warm.stderr)
    results: dict[str, list] = {name: [] for name, _ in trees}
    for k in range(a.runs):
        for name, root in (trees if k % 2 == 0 else trees[::-1]):
            out = d / f"out-{name}-{k}.mp4"
            wall, cpu = _run(root, d, drv, out)
            lag_ms, av = _sync(drv, out, mask, sr, fps, n)
            results[name].append((wall, cpu, lag_ms, av, os.getloadavg()[0]))
    print(f"facemap puppet: {n} frames {w}x{h} at {fps:g} fps ({dur:.1f} s), {a.runs} run(s) each")
    for name, root in trees:
        r = np.array(results[name])
        wall, cpu = float(np.median(r[:, 0])), float(np.median(r[:, 1]))
        print(f"  {name} ({root}): wall {wall:.1f} s = {wall / dur:.2f} x real time ({n / wall:.1f} frames/s); "
              f"CPU {cpu:.1f} s = {cpu / dur:.2f} cores for real time; sound lag {r[0, 2]:+.1f} ms; "
              f"picture vs sound {int(r[0, 3]):+d} frames; load {', '.join(f'{v:.1f}' for v in r[:, 4])}")


if __name__ == "__main__":
    main()
