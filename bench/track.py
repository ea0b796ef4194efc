"""Tracking speed: frames per second of ``facemap.track.Tracker`` on a driver video.

Usage: python bench/track.py [VIDEO] [--frames N] [--size WxH] [--no-gaze] [--runs N]

Frames are read first (decoding is not timed), resized to --size (default
640x480), then tracked, each run three ways alternately: one thread doing
everything (``Tracker.step``), and pipelined as ``facemap puppet`` tracks
(``TrackAhead``'s two stages: the mesh of frame i + 1 on one thread while
the iris net measures frame i's gaze on another).  Prints fps and ms a
frame (medians over the runs), the frames that ran the detector, and the
load.  Run with the machine's load in mind (``uptime``).
"""

from __future__ import annotations

import argparse
import os
import queue
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]  # keep `import render` the package
sys.path.insert(0, str(ROOT))

from facemap.track import Tracker, TrackerConfig
from facemap.track.tracker import read_video_frames


def _sequential(frames, gaze: bool) -> tuple[float, int, int]:
    tr = Tracker(TrackerConfig(gaze=gaze))
    tr.step(frames[0])  # load the nets
    tr.reset()
    det = lost = 0
    t0 = time.perf_counter()
    for f in frames:
        r = tr.step(f)
        lost += r is None
        det += r is not None and r.detected
    return time.perf_counter() - t0, det, lost


def _pipelined(frames, gaze: bool) -> tuple[float, int, int]:
    """The mesh on this thread, the iris of the frame before on another (TrackAhead's stages)."""
    tr = Tracker(TrackerConfig(gaze=gaze))
    tr.step(frames[0])
    tr.reset()
    q: queue.Queue = queue.Queue(maxsize=8)
    out = []

    def irises():
        while (item := q.get()) is not None:
            out.append(tr.with_gaze(*item))

    th = threading.Thread(target=irises)
    t0 = time.perf_counter()
    th.start()
    for f in frames:
        q.put((f, tr.step(f, gaze=False)))
    q.put(None)
    th.join()
    dt = time.perf_counter() - t0
    return dt, sum(r is not None and r.detected for r in out), sum(r is None for r in out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("video", nargs="?", default=str(Path.home() / ".cache/facemap/corpus/franck.mp4"))
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--no-gaze", action="store_true")
    ap.add_argument("--runs", type=int, default=1)
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.split("x"))
    frames = [cv2.resize(f, (w, h), interpolation=cv2.INTER_LINEAR)
              for f in read_video_frames(a.video, max_frames=a.frames)]
    ways = {"one thread": _sequential, "pipelined": _pipelined}
    times: dict[str, list[float]] = {k: [] for k in ways}
    loads = []
    for k in range(a.runs):
        for name in (list(ways) if k % 2 == 0 else list(ways)[::-1]):
            dt, det, lost = ways[name](frames, not a.no_gaze)
            times[name].append(dt)
        loads.append(os.getloadavg()[0])
    print(f"{len(frames)} frames at {w}x{h}, gaze {'off' if a.no_gaze else 'on'}, cv2 threads {cv2.getNumThreads()}, "
          f"{a.runs} run(s); detector on {det}, lost {lost}; load {', '.join(f'{v:.1f}' for v in loads)}")
    for name, ts in times.items():
        dt = float(np.median(ts))
        print(f"  {name}: {len(frames) / dt:.1f} fps ({1000 * dt / len(frames):.1f} ms/frame)")


if __name__ == "__main__":
    main()
