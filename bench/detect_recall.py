"""Small-face recall of both detectors: the six development faces pasted, small, into a large scene.

The set is the one ``tests/test_detect_scale.py`` builds (its helpers are
imported from there): each face scaled so that its outer eye corners (iBUG
36, 45) are ``--sizes`` pixels apart, blended into a seeded synthetic
cluttered scene of ``--scene`` pixels, one face per scene at a seeded random
place; ``--seeds`` scenes per face and size.  A face is found when the
detector's largest face has its eyes within 0.25 outer-eye distances of the
truth (mesh: outer eye corners; classic: eye centres, against the centres of
the six eye landmarks).  Time is ``facemap.mapping.detect.detect``'s, per
scene.

Prints a table by size and, last, one JSON line::

    {"scene": [1024, 817], "seeds": 1, "mesh": {"40": {"found": 6, "n": 6, "recall": 1.0, "ms": 120.3}, ...}, "classic": {...}}

Run: ``python bench/detect_recall.py [--sizes 40 60 90 140] [--seeds 1] [--scene 1024x817]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_detect_scale import EYE_SIZES, SCENE_SIZE, recall_rows, small_face_set  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(EYE_SIZES), help="outer-eye distances, px")
    ap.add_argument("--seeds", type=int, default=1, help="scenes per face and size (seeds 0..N-1)")
    ap.add_argument("--scene", default=f"{SCENE_SIZE[0]}x{SCENE_SIZE[1]}", help="scene size WxH")
    ap.add_argument("--detectors", nargs="+", default=["mesh", "classic"], choices=["mesh", "classic"])
    ap.add_argument("-v", "--verbose", action="store_true", help="one line per miss")
    a = ap.parse_args(argv)
    scene = tuple(int(v) for v in a.scene.lower().split("x"))
    items = [it for seed in range(a.seeds) for it in small_face_set(tuple(a.sizes), scene, seed)]
    out: dict = {"scene": list(scene), "seeds": a.seeds, "sizes": a.sizes}
    for det in a.detectors:
        rows = recall_rows(det, items)
        print(f"\n== {det}  ({len(items) // len(a.sizes)} faces per size, scene {scene[0]}x{scene[1]})")
        print(f"{'eye px':>7} {'found':>7} {'recall':>7} {'ms mean':>8} {'ms max':>7}   misses")
        res = {}
        for px in a.sizes:
            r = [x for x in rows if x[1] == px]
            found = sum(x[2] for x in r)
            ms = [x[4] for x in r]
            misses = ", ".join(f"{x[0]}({'none' if x[3] is None else f'{x[3]:.2f}'})" for x in r if not x[2])
            print(f"{px:7d} {found:3d}/{len(r):<3d} {found / len(r):7.2f} {np.mean(ms):8.1f} {np.max(ms):7.1f}   {misses}")
            res[str(px)] = {"found": found, "n": len(r), "recall": round(found / len(r), 4), "ms": round(float(np.mean(ms)), 1)}
        out[det] = res
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
