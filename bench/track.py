"""Tracking speed: frames per second of ``facemap.track.Tracker`` on a driver video.

Usage: python bench/track.py [VIDEO] [--frames N] [--size WxH]

Frames are read first (decoding is not timed), resized to --size (default
640x480), then tracked; prints fps of the whole loop and the share of frames
that ran the detector.  Run with the machine's load in mind (``uptime``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]  # keep `import render` the package
sys.path.insert(0, str(ROOT))

from facemap.track import Tracker, TrackerConfig
from facemap.track.tracker import read_video_frames


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("video", nargs="?", default=str(Path.home() / ".cache/facemap/corpus/franck.mp4"))
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--no-gaze", action="store_true")
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.split("x"))
    frames = [cv2.resize(f, (w, h), interpolation=cv2.INTER_LINEAR)
              for f in read_video_frames(a.video, max_frames=a.frames)]
    tr = Tracker(TrackerConfig(gaze=not a.no_gaze))
    tr.step(frames[0])  # load the nets
    tr.reset()
    t0 = time.perf_counter()
    det = 0
    lost = 0
    for f in frames:
        r = tr.step(f)
        if r is None:
            lost += 1
        elif r.detected:
            det += 1
    dt = time.perf_counter() - t0
    print(f"load: {os.getloadavg()[0]:.2f} (1-min), cv2 threads {cv2.getNumThreads()}")
    print(f"{len(frames)} frames at {w}x{h}: {len(frames) / dt:.1f} fps ({1000 * dt / len(frames):.1f} ms/frame), "
          f"detector on {det}, lost {lost}")


if __name__ == "__main__":
    main()
