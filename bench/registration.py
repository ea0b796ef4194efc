"""Benchmark: spline registration vs OpenCV DIS and DeepFlow on synthetic face warps.

For each face (astronaut, Grace Hopper: 200x200 histogram-equalised crops),
each peak displacement (4, 8, 16 px) and a few seeds, a known smooth warp (a
global affine of a few percent plus smoothed noise, tests/test_registration.py)
makes the moving image with ``moving(x + true(x)) = fixed(x)``.  Every method
is asked for a field with that convention (OpenCV ``calc(fixed, moving)``
returns exactly that), and is scored by the mean endpoint error over the
central 160x160 pixels and by wall time per registration (median of
``--repeat`` runs, after one warm-up run; the table's summary rows give the
mean EPE and the median of those medians).  ``floor`` is the EPE of the best
least-squares bilinear spline at spacing 8 to the true field: what the
spline basis alone costs.

Usage::

    .venv/bin/python bench/registration.py [--seeds 2] [--repeat 5] [--only spline,dis,deepflow]
        [--data intensity|gradient|normalized] [--smoothness S]

Prints a table, then one JSON line with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from facemap.mapping.registration import register  # noqa: E402
from test_registration import FACE_BOXES, epe, synthetic_pair  # noqa: E402

PEAKS = (4, 8, 16)


def _spline(**kw):
    return lambda f, m: register(f, m, **kw).field


def _dis():
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    return lambda f, m: dis.calc(f, m, None)


def _deepflow():
    deep = cv2.optflow.createOptFlow_DeepFlow()
    return lambda f, m: deep.calc(f, m, None)


# Factories: each OpenCV object is made once, outside the timing.
METHODS = {"spline": _spline, "dis": _dis, "deepflow": _deepflow}


def bilinear_floor(true: np.ndarray, spacing: int = 8) -> float:
    """EPE of the least-squares best bilinear spline (spacing 8) to ``true``:
    what the basis alone costs, whatever the data."""
    from facemap.mapping import _spline_solver as S

    h, w = true.shape[:2]
    g = S.make_grid(h, w, spacing)
    py = np.linalg.pinv(g.wy.astype(np.float64))
    px = np.linalg.pinv(g.wx_t.T.astype(np.float64))
    fit = np.stack([g.wy @ (py @ true[..., k] @ px.T) @ g.wx_t for k in range(2)], axis=-1)
    return epe(fit, true)


def _time(fn, f, m, repeat):
    out = fn(f, m)  # warm-up: caches, thread pools, first-call allocations
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(f, m)
        ts.append(time.perf_counter() - t0)
    return out, 1e3 * float(np.median(ts))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", default=",".join(METHODS))
    ap.add_argument("--data", default="intensity", help="register(data=...) for the spline method")
    ap.add_argument("--smoothness", type=float, default=None, help="register(smoothness=...); default: its default")
    args = ap.parse_args(argv)
    methods = [k for k in args.only.split(",") if k]
    for k in methods:
        if k not in METHODS:
            ap.error(f"unknown method {k!r}; choose from {', '.join(METHODS)}")

    spline_kw = {"data": args.data}
    if args.smoothness is not None:
        spline_kw["smoothness"] = args.smoothness
    fns = {k: METHODS[k](**spline_kw) if k == "spline" else METHODS[k]() for k in methods}
    rows = []
    for name in FACE_BOXES:
        for peak in PEAKS:
            for seed in range(args.seeds):
                f, m, t = synthetic_pair(name, float(peak), seed)
                row = {"face": name, "peak": peak, "seed": seed, "bilinear_floor": round(bilinear_floor(t), 4)}
                for k in methods:
                    fld, ms = _time(fns[k], f, m, args.repeat)
                    row[k] = {"epe": round(epe(fld, t), 4), "ms": round(ms, 2)}
                rows.append(row)

    cols = "".join(f" | {k + ' EPE px':>15s} {k + ' ms':>12s}" for k in methods)
    print(f"{'face':13s} {'peak':>4s} {'seed':>4s} {'floor':>6s}{cols}")
    for r in rows:
        cells = "".join(f" | {r[k]['epe']:15.3f} {r[k]['ms']:12.1f}" for k in methods)
        print(f"{r['face']:13s} {r['peak']:4d} {r['seed']:4d} {r['bilinear_floor']:6.3f}{cells}")
    summary = {}
    print()
    print(f"{'summary':13s} {'peak':>4s}            " + "".join(f" | {k + ' EPE px':>15s} {k + ' ms':>12s}" for k in methods))
    for peak in PEAKS + ("all",):
        sel = [r for r in rows if peak == "all" or r["peak"] == peak]
        s = {}
        for k in methods:
            s[k] = {
                "epe_mean": round(float(np.mean([r[k]["epe"] for r in sel])), 4),
                "epe_max": round(float(np.max([r[k]["epe"] for r in sel])), 4),
                "ms_median": round(float(np.median([r[k]["ms"] for r in sel])), 2),
            }
        summary[str(peak)] = s
        cells = "".join(f" | {s[k]['epe_mean']:15.3f} {s[k]['ms_median']:12.1f}" for k in methods)
        print(f"{'mean/median':13s} {str(peak):>4s}            {cells}")
    info = {
        "spline_kw": spline_kw,
        "cpu_count": os.cpu_count(),
        "cv2_threads": cv2.getNumThreads(),
        "python": platform.python_version(),
        "opencv": cv2.__version__,
        "numpy": np.__version__,
    }
    print(json.dumps({"bench": "registration", "info": info, "summary": summary, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
