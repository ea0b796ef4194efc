"""``facemap puppet`` as a whole process: is it real time at the driver's size, and is the sound in sync?

Usage: python bench/puppet.py [--video franck.mp4] [--frames 300]

Makes a driver of the video's first N frames with a click track muxed in (a
1 ms click every 0.5 s; franck.mp4 itself is silent), fits its first frame
and rigs it once (a 2-frame puppet run fills the fit and rig caches, as on
a second run), then times
``facemap puppet FIRST.png DRIVER.mp4 -o OUT.mp4`` as a subprocess: wall
time over the driver's duration is the real-time factor (< 1 is faster than
real time).  Sync: the output's sound is cross-correlated with the driver's;
the lag is reported in ms and in frames.
"""

from __future__ import annotations

import argparse
import os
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--video", default=str(Path.home() / ".cache/facemap/corpus/franck.mp4"))
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", help="resize the driver (and so the photo, its first frame) to WxH")
    a = ap.parse_args()
    d = Path(tempfile.mkdtemp(prefix="bench-puppet-"))
    frames = list(read_video_frames(a.video, max_frames=a.frames))
    if a.size:
        sw, sh = (int(v) for v in a.size.split("x"))
        frames = [cv2.resize(f, (sw, sh), interpolation=cv2.INTER_CUBIC) for f in frames]
    fps = cv2.VideoCapture(a.video).get(cv2.CAP_PROP_FPS)
    h, w = frames[0].shape[:2]
    cv2.imwrite(str(d / "first.png"), frames[0])
    sr = 16000
    n = round(len(frames) / fps * sr)
    clicks = np.zeros(n, np.int16)
    for k in range(0, n, sr // 2):
        clicks[k:k + 16] = 20000
    with wave.open(str(d / "clicks.wav"), "wb") as wf:
        wf.setnchannels(1)
        wf.setsampwidth(2)
        wf.setframerate(sr)
        wf.writeframes(clicks.tobytes())
    drv = d / "driver.mp4"
    subprocess.run([ffmpeg_exe(), "-loglevel", "error", "-y", "-i", a.video, "-i", str(d / "clicks.wav"),
                    "-frames:v", str(len(frames)), *(["-vf", f"scale={w}:{h}"] if a.size else []), "-map", "0:v:0", "-map", "1:a:0", "-c:v", "libx264",
                    "-preset", "veryfast", "-c:a", "aac", str(drv)], check=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "facemap"]
    warm = subprocess.run(cmd + ["puppet", str(d / "first.png"), str(drv), "--frames", "2", "-o",
                                 str(d / "warm.mp4")], env=env, capture_output=True, text=True, check=False)
    if warm.returncode != 0:  # fills the fit and rig caches: the timed run is a second run's
        raise SystemExit(warm.stderr)
    out = d / "out.mp4"
    t0 = time.perf_counter()
    r = subprocess.run(cmd + ["puppet", str(d / "first.png"), str(drv), "-o", str(out)], env=env,
                       capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(r.stderr)
    a_in, _ = decode_audio(drv, sr)
    a_out, _ = decode_audio(out, sr)
    m = min(len(a_in), len(a_out))
    x, y = a_in[:m].astype(float), a_out[:m].astype(float)
    lags = np.arange(-sr // 10, sr // 10)
    cc = [np.dot(x[max(0, -k):m - max(0, k)], y[max(0, k):m - max(0, -k)]) for k in lags]
    lag_ms = 1000.0 * lags[int(np.argmax(cc))] / sr
    dur = len(frames) / fps
    la = os.getloadavg()
    print(f"facemap puppet: {len(frames)} frames {w}x{h} at {fps:g} fps ({dur:.1f} s): wall {wall:.1f} s, "
          f"{wall / dur:.2f} x real time ({len(frames) / wall:.1f} frames/s); sound lag {lag_ms:+.1f} ms "
          f"({lag_ms * fps / 1000:+.2f} frames); load {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}")
    print(r.stdout.strip())


if __name__ == "__main__":
    main()
