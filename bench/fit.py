"""Fit benchmark on the six development faces: NME and per-stage time per configuration.

Faces: ``tests/data/`` (four photos and 68 dlib-predicted landmarks for
all six) plus ``skimage.data.astronaut()`` and matplotlib's Grace Hopper.
NME = mean point distance / outer-eye-corner distance (points 36, 45), over
all 68 points and over the inner 51 (17-67).

Configurations: classic detector + affine, the patent (classic detector,
affine, registration), mesh + affine, mesh + affine + registration, mesh + landmarks, mesh + landmarks +
registration (the default).

``--loo`` also measures registration against leave-person-out composites
(the faces of the other people and their mirrors; both photos of Biden and
of Obama are left out together), since the bundled composite contains the
astronaut and Grace Hopper.

Run: ``python bench/fit.py [--loo] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from facemap.mapping.features import nme  # noqa: E402
from facemap.mapping.fitting import FitConfig, Reference, fit, load_reference  # noqa: E402

FACES = ROOT / "tests" / "data"

CONFIGS = {
    "classic+affine": FitConfig(detector="classic", init="affine", register=False),
    "classic+affine+reg (patent)": FitConfig(detector="classic", init="affine", register=True),
    "mesh+affine": FitConfig(detector="mesh", init="affine", register=False),
    "mesh+affine+reg": FitConfig(detector="mesh", init="affine", register=True),
    "mesh+landmarks": FitConfig(detector="mesh", init="landmarks", register=False),
    "mesh+landmarks+reg (default)": FitConfig(detector="mesh", init="landmarks", register=True),
}
STAGES = ("load", "detect", "init", "crop", "register", "apply", "total")


def load_faces(shared: Path = FACES):
    """[(name, bgr, ibug68 (68, 2))] for the six development faces."""
    d = json.loads((shared / "dlib68.json").read_text())
    out = []
    for k, v in d.items():
        if k.startswith("skimage:"):
            import skimage.data

            img = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
        elif k.startswith("matplotlib:"):
            import matplotlib.cbook

            img = cv2.imread(str(matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)))
        else:
            img = cv2.imread(str(shared / k))
        out.append((k, img, np.asarray(v["ibug68"], dtype=np.float64)))
    return out


def _person(name: str) -> str:
    return name.split(":")[-1].split(".")[0].rstrip("0123456789")


def loo_reference(faces, skip: str) -> Reference:
    from facemap.mapping.composite import build_composite

    imgs = [f[1] for f in faces if _person(f[0]) != _person(skip)]
    c = build_composite(imgs, mirror=True)
    return Reference(gray=cv2.cvtColor(c.image, cv2.COLOR_BGR2GRAY), wireframe=c.wireframe)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--loo", action="store_true", help="also register against leave-one-out composites")
    ap.add_argument("--repeat", type=int, default=3, help="timing repeats per face (median reported)")
    ap.add_argument("--size", type=int, default=512, help="also time the default fit on photos resized to this")
    args = ap.parse_args()
    faces = load_faces()
    ref = load_reference()
    results = {}
    for cname, cfg in CONFIGS.items():
        rows = []
        for name, img, truth in faces:
            runs = [fit(img, config=cfg, reference=ref) for _ in range(args.repeat)]
            f = runs[-1]
            t = {s: float(np.median([r.timings_ms.get(s, 0.0) for r in runs])) for s in STAGES}
            rows.append((name, nme(f.ibug68, truth), nme(f.ibug68, truth, slice(17, 68)), t))
        results[cname] = rows
    if args.loo:
        for cname in ("mesh+affine+reg", "mesh+landmarks+reg (default)"):
            cfg = CONFIGS[cname]
            rows = []
            for name, img, truth in faces:
                f = fit(img, config=cfg, reference=loo_reference(faces, name))
                rows.append((name, nme(f.ibug68, truth), nme(f.ibug68, truth, slice(17, 68)), dict(f.timings_ms)))
            results[cname + " [leave-person-out composite]"] = rows
        base = "mesh+affine"
        rows = []
        for name, img, truth in faces:
            f = fit(img, config=CONFIGS[base], reference=loo_reference(faces, name))
            rows.append((name, nme(f.ibug68, truth), nme(f.ibug68, truth, slice(17, 68)), dict(f.timings_ms)))
        results[base + " [leave-person-out composite]"] = rows

    summary = {}
    for cname, rows in results.items():
        print(f"\n== {cname}")
        print(f"{'face':26s} {'NME68':>7s} {'NME51':>7s} " + " ".join(f"{s:>8s}" for s in STAGES))
        for name, n68, n51, t in rows:
            print(f"{name:26s} {n68:7.4f} {n51:7.4f} " + " ".join(f"{t.get(s, 0.0):8.1f}" for s in STAGES))
        m68 = float(np.mean([r[1] for r in rows]))
        m51 = float(np.mean([r[2] for r in rows]))
        mt = float(np.mean([r[3].get("total", 0.0) for r in rows]))
        print(f"{'mean':26s} {m68:7.4f} {m51:7.4f}   total {mt:.1f} ms")
        summary[cname] = {"nme68": round(m68, 4), "nme51": round(m51, 4), "total_ms": round(mt, 1)}

    # Whole fit on a 512x512 photo (the target is per 512x512 photo).
    sq = []
    for _name, img, _ in faces:
        h, w = img.shape[:2]
        s = args.size / max(h, w)
        small = cv2.resize(img, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
        canvas = np.full((args.size, args.size, 3), 127, np.uint8)
        y0, x0 = (args.size - small.shape[0]) // 2, (args.size - small.shape[1]) // 2
        canvas[y0:y0 + small.shape[0], x0:x0 + small.shape[1]] = small
        ts = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            fit(canvas, reference=ref)
            ts.append((time.perf_counter() - t0) * 1000)
        sq.append(float(np.median(ts)))
    print(f"\ndefault fit on {args.size}x{args.size} photos: median per face "
          + ", ".join(f"{t:.1f}" for t in sq) + f" ms; mean {np.mean(sq):.1f} ms")
    summary[f"default_fit_ms_{args.size}"] = round(float(np.mean(sq)), 1)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
