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

``--corpus`` instead times the default fit against dlib's HOG detector (upsampled once) + 68-point
shape predictor on the same photos, in one run: the :data:`PORTRAITS` of the fetched corpus
(``facemap._paths.corpus_dir()``) and the six development faces.  Per photo: facemap's per-stage
milliseconds (best of ``--repeat`` wall times, warm, in process; ``cpu`` is the best process CPU
time, all threads), dlib's best wall time, their ratio, and NME68 against dlib's landmarks (for
the development faces against ``tests/data/dlib68.json``, the test's truth).  Each ``--tree DIR``
(default: this checkout) is measured in a worker process of its own that imports that tree's
``facemap``; the trees and dlib take turns photo by photo, so that they share the machine's load.
With two trees the largest node difference between them is shown too (eye distances, face nodes).

Measured 2026-12-19 (load average 5-7 on the 2 cores, best of 5), main before issue 22's fit work
against after: on the 16 portraits the median fit went from 296 to 145 ms wall (137 to 68 ms CPU)
against dlib's 78 ms, ratio 3.69 -> 1.86 (CPU 3.51 -> 1.83); per stage crop 97 -> 29 ms, register
104 -> 35 ms, detect 41 -> 39 ms; NME unchanged (development faces 0.0427 / 0.0325, max 0.038).

Issue 22's second round (2026-12-20) looked at the portraits still near 2x.  joconde, average2 and
walter2 (BlazeFace 0.83-0.84) and terminator (0.73) are detections below the 0.85 that an upright
face must score, so their detect stage pays the turned search (three more BlazeFace passes, +7-9 ms);
picasso, queen20 and bill-murray are the smallest photos (190x208 to 252x220), where dlib is fastest
(16-21 ms) while the fit's cost hardly depends on the photo's size.  What cost time everywhere was
not the algorithm: numpy's axis-0 reduce of an (N, 2) array (2 ms in the crop), the dense TPS map
through a matrix product with an inner dimension of 4 (10 ms; now :meth:`facemap.warp.ThinPlateSpline.grid32`,
3 ms), glibc handing the heap's top back to the kernel after each fit, so that the next one faulted
every page in again (register 11.5 -> 16-17 ms under load; :mod:`facemap.mapping._runtime`), and
OpenCV's thread pool on these small images.  The results are bit-identical but for the dense map
(within 0.004 px of float64, as before), which moves face nodes by at most 0.0004 eye distances.
Measured 2026-12-20 (load average 3.0 on the 2 cores, best of 5), main before this round against
after: on the 16 portraits the median fit went from 42.0 to 31.8 ms (CPU 42.1 to 31.8) against
dlib's 27.7 ms, ratio median 1.70 -> 1.22, max 2.38 -> 1.81 (picasso; joconde 2.37 -> 1.80); per stage
crop 12.4 -> 4.7 ms, register 12.9 -> 12.2 ms, detect 13.5 -> 11.9 ms, apply 1.2 -> 0.6 ms; NME
unchanged (portraits 0.0396 / 0.0312 against dlib, development faces 0.0427 / 0.0325).

Run: ``python bench/fit.py [--loo] [--repeat 3]``, or
``python bench/fit.py --corpus [--tree OLD --tree NEW] [--repeat 5]``.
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
# a --worker imports the facemap of the tree it measures
sys.path.insert(0, sys.argv[2] if len(sys.argv) == 3 and sys.argv[1] == "--worker" else str(ROOT))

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


#: Corpus portraits of ``--corpus``: the cropped portraits in which dlib's HOG finds a face.
PORTRAITS = (
    "Justin-Bieber2_crop.jpg", "audrey_crop.jpg", "average2_crop.jpg", "bill-murray-snl_crop.jpg",
    "cage2_crop.jpg", "chuck_crop.jpg", "fragrance-George-Clooney-main_crop.jpg", "joconde_crop.jpg",
    "kim1_crop.jpg", "obama4_crop.jpg", "picasso_drawing_crop.jpg", "queen20_crop.jpg", "ri_1_crop.jpg",
    "sean_guru2_crop.jpg", "terminator_crop.jpg", "walter2_crop.jpg",
)
CORPUS_STAGES = ("detect", "init", "crop", "register", "apply", "total")


def _worker(tree: str) -> None:
    """``--worker``: fit photos named on stdin (``name<TAB>repeat``), one JSON line each on stdout."""
    import facemap

    tree_fit, tree_ref = fit, load_reference

    if Path(facemap.__file__).resolve().parents[1] != Path(tree).resolve():
        raise SystemExit(f"bench/fit.py worker: imported facemap from {facemap.__file__}, not from {tree}")
    images = {n: img for n, img, _ in _corpus_photos()}
    ref = tree_ref()
    tree_fit(images["skimage:astronaut"], reference=ref)  # warm: models, caches
    for line in sys.stdin:
        name, rep = line.rstrip("\n").split("\t")
        img = images[name]
        walls, cpus, stages = [], [], []
        for _ in range(int(rep)):
            t0, c0 = time.perf_counter(), time.process_time()
            f = tree_fit(img, reference=ref)
            walls.append((time.perf_counter() - t0) * 1000)
            cpus.append((time.process_time() - c0) * 1000)
            stages.append(f.timings_ms)
        best = {s: min(t.get(s, 0.0) for t in stages) for s in CORPUS_STAGES}
        best["wall"], best["cpu"] = min(walls), min(cpus)
        face = np.setdiff1d(np.arange(f.wireframe.n_nodes),
                            np.concatenate([f.wireframe.group("border"), f.wireframe.group("margin")]))
        print(json.dumps({"ms": best, "ibug68": np.asarray(f.ibug68).tolist(),
                          "face_nodes": np.asarray(f.nodes)[face].tolist()}), flush=True)


def _corpus_photos():
    """[(name, BGR, truth (68, 2) or None)]: :data:`PORTRAITS`, then the six development faces (with truth)."""
    try:
        from facemap._paths import corpus_dir
    except ImportError:  # a tree from before the corpus was fetched: its default place
        import os

        def corpus_dir() -> Path:
            return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "facemap" / "corpus"

    out = []
    for n in PORTRAITS:
        img = cv2.imread(str(corpus_dir() / n))
        if img is None:
            raise SystemExit(f"bench/fit.py: {corpus_dir() / n} is missing; run scripts/fetch_faces.py")
        out.append((n, img, None))
    return out + load_faces()


def _dlib_models():
    from _dlib import dlib_models

    models = dlib_models()
    if models is None:
        raise SystemExit("bench/fit.py --corpus needs dlib (pip install 'facemap[bench]')")
    return models


def corpus_main(trees: list[str], repeat: int) -> None:
    import os
    import subprocess

    photos = _corpus_photos()
    from _dlib import dlib_landmarks

    models = _dlib_models()
    workers = []
    for tree in trees:
        env = dict(os.environ, PYTHONPATH=tree)
        workers.append(subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker", tree],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env))
    load = os.getloadavg()
    print(f"# load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores; best of {repeat}")
    for i, t in enumerate(trees):
        print(f"# tree {i}: {t}")
    cols = " ".join(f"{s[:5]:>6s}" for s in CORPUS_STAGES)
    print(f"{'photo':30s} {'tree':>4s} {cols} {'cpu':>6s} {'dlib':>6s} {'ratio':>6s} {'r_cpu':>6s} {'nme68':>6s} {'nme51':>6s}"
          + ("  max node diff (iod)" if len(trees) == 2 else ""))
    rows = {i: [] for i in range(len(trees))}
    for name, img, truth in photos:
        results = [None] * len(trees)
        dl, dl_cpu = [], []
        for _ in range(repeat):  # take turns, one fit or one dlib call at a time
            t0, c0 = time.perf_counter(), time.process_time()
            live = dlib_landmarks(models, img)
            dl.append((time.perf_counter() - t0) * 1000)
            dl_cpu.append((time.process_time() - c0) * 1000)
            for i, w in enumerate(workers):
                w.stdin.write(f"{name}\t1\n")
                w.stdin.flush()
                r = json.loads(w.stdout.readline())
                if results[i] is not None:
                    r["ms"] = {k: min(v, results[i]["ms"][k]) for k, v in r["ms"].items()}
                results[i] = r
        ref68 = truth if truth is not None else live
        d_ms, d_cpu = min(dl), min(dl_cpu)
        for i, r in enumerate(results):
            p68 = np.asarray(r["ibug68"])
            e68 = nme(p68, ref68) if ref68 is not None else float("nan")
            e51 = nme(p68, ref68, slice(17, 68)) if ref68 is not None else float("nan")
            extra = ""
            if len(trees) == 2 and i == 1:
                a, b = (np.asarray(x["face_nodes"]) for x in results)
                iod = np.linalg.norm(p68[45] - p68[36])
                extra = f"  {np.linalg.norm(a - b, axis=1).max() / iod:.4f}"
            ms = r["ms"]
            rows[i].append((name, ms, d_ms, e68, e51, truth is not None, d_cpu))
            print(f"{name[:30]:30s} {i:4d} " + " ".join(f"{ms[s]:6.1f}" for s in CORPUS_STAGES)
                  + f" {ms['cpu']:6.1f} {d_ms:6.1f} {ms['total'] / d_ms:6.2f} {ms['cpu'] / d_cpu:6.2f}"
                  f" {e68:6.4f} {e51:6.4f}{extra}", flush=True)
    for w in workers:
        w.stdin.close()
        w.wait()
    load = os.getloadavg()  # the machine is shared: say what the run met, start and end
    print(f"# load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print()
    print("ratio: facemap's total over dlib's, best wall times; r_cpu: process CPU times (facemap's all threads, "
          "dlib's one)")
    summary = {}
    for i, rs in rows.items():
        dev = [r for r in rs if r[5]]
        por = [r for r in rs if not r[5]]
        s = {}
        for label, sel in (("portraits", por), ("dev", dev)):
            s[label] = {
                "median_ms": {st: round(float(np.median([r[1][st] for r in sel])), 1) for st in CORPUS_STAGES},
                "median_cpu_ms": round(float(np.median([r[1]["cpu"] for r in sel])), 1),
                "median_dlib_ms": round(float(np.median([r[2] for r in sel])), 1),
                "ratio_median": round(float(np.median([r[1]["total"] / r[2] for r in sel])), 2),
                "ratio_max": round(float(np.max([r[1]["total"] / r[2] for r in sel])), 2),
                "cpu_ratio_median": round(float(np.median([r[1]["cpu"] / r[6] for r in sel])), 2),
                "nme68_mean": round(float(np.nanmean([r[3] for r in sel])), 4),
                "nme51_mean": round(float(np.nanmean([r[4] for r in sel])), 4),
                "nme51_max": round(float(np.nanmax([r[4] for r in sel])), 4),
            }
            v = s[label]
            print(f"tree {i} {label} ({len(sel)}): median per stage {v['median_ms']} ms, cpu {v['median_cpu_ms']}; "
                  f"dlib median {v['median_dlib_ms']} ms; ratio median {v['ratio_median']} (max {v['ratio_max']}), "
                  f"cpu ratio median {v['cpu_ratio_median']}; NME68 {v['nme68_mean']} NME51 {v['nme51_mean']} "
                  f"(max {v['nme51_max']})")
        summary[trees[i]] = s
    print(json.dumps(summary))


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        _worker(sys.argv[2])
        return
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--corpus", action="store_true", help="default fit against dlib on corpus portraits + dev faces")
    ap.add_argument("--tree", action="append", help="with --corpus: a checkout to measure (repeatable)")
    ap.add_argument("--loo", action="store_true", help="also register against leave-one-out composites")
    ap.add_argument("--repeat", type=int, default=3, help="timing repeats per face (median reported)")
    ap.add_argument("--size", type=int, default=512, help="also time the default fit on photos resized to this")
    args = ap.parse_args()
    if args.corpus:
        corpus_main([str(Path(t).resolve()) for t in (args.tree or [ROOT])], args.repeat)
        return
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
