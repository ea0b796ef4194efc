"""Still benchmark: ``facemap render PHOTO --fit fit.json`` beside a bare EGL start, in fresh processes.

Each run times, in this order, a bare ``import numpy, cv2, moderngl`` plus
``moderngl.create_standalone_context(backend="egl")`` process, then ``facemap
render PHOTO --fit fit.json -o out.png`` of this checkout (and, with
``--baseline DIR``, of that checkout: alternately, so both see the same
machine load), for each photo (the bundled face and, when cached, the
corpus's ``audrey.jpg``).  One warm-up first fits each photo, compiles the
modules' bytecode (into a temporary ``PYTHONPYCACHEPREFIX``, so that a
read-only baseline tree gets bytecode too, as a user's install has) and
stores the rig.  The stills of both checkouts are compared byte for byte.

Run: ``python bench/still.py [--runs 15] [--baseline /work/base]``.  Prints
the medians per checkout and photo, as a multiple of the bare start; the
median of each round's still over that round's bare start (steadier when the
load drifts); the same for CPU time (user + system, the subprocesses the bare
start's ``ldconfig`` runs included); and one JSON line.

Measured 2026-12-19 (load average 8.4 on the 2 cores, 11 runs), issue 22's start before against
after (the stored look, one CLI module per command): bare start 0.626 s; astronaut 1.133 -> 0.926 s
(1.81x -> 1.48x the bare start), audrey 1.414 -> 0.980 s (2.26x -> 1.57x); stills byte-identical.

Measured 2026-12-20 (load average 2.8, 21 runs), the starting commit against helper h22still's
(a plain JPEG read by OpenCV, no Pillow, numpy.ma or ldconfig subprocess, the EGL display
initialised beside the imports, the frame encoded while the context is released): bare start
0.254 s; astronaut 0.384 -> 0.353 s (1.51x -> 1.39x; per round 1.65x -> 1.49x; CPU 1.57x -> 1.37x),
audrey 0.431 -> 0.355 s (1.70x -> 1.40x; per round 1.83x -> 1.63x; CPU 1.71x -> 1.47x); stills
byte-identical.  Under callgrind (load-free instruction counts): bare 655 M, astronaut 1323 -> 1077 M,
audrey 1429 -> 1152 M.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BARE = "import numpy, cv2, moderngl; moderngl.create_standalone_context(backend='egl')"


def _photos() -> dict[str, Path]:
    photos = {"astronaut": ROOT / "assets" / "faces" / "astronaut.jpg"}
    audrey = Path(os.environ.get("FACEMAP_CORPUS", Path.home() / ".cache" / "facemap" / "corpus")) / "audrey.jpg"
    if audrey.exists():
        photos["audrey"] = audrey
    return photos


_CPU: list[float] = []  # the CPU seconds (user + system) of each _timed command, in order


def _timed(cmd: list[str], cwd: Path, env: dict) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    _CPU.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:5])}... failed: {r.stderr.strip()[-500:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--baseline", type=Path, help="another checkout to time alternately with this one")
    a = ap.parse_args()
    checkouts = {"this": ROOT}
    if a.baseline is not None:
        checkouts["baseline"] = a.baseline.resolve()
    photos = _photos()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        env = dict(os.environ)
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(d / "pycache")
        env["FACEMAP_CACHE"] = str(d / "cache")
        fits: dict = {}
        for name, co in checkouts.items():
            cenv = dict(env, PYTHONPATH=str(co))
            for p, photo in photos.items():
                fits[name, p] = d / f"fit-{name}-{p}.json"
                _timed([sys.executable, "-m", "facemap", "fit", str(photo), "-o", str(fits[name, p])], co, cenv)
                for _ in range(2):  # warm-up: bytecode, the stored rig, the OS caches
                    _timed([sys.executable, "-m", "facemap", "render", str(photo), "--fit", str(fits[name, p]),
                            "-o", str(d / f"{name}-{p}.png")], co, cenv)
        same = {p: (d / f"this-{p}.png").read_bytes() == (d / f"baseline-{p}.png").read_bytes()
                for p in photos} if "baseline" in checkouts else {}
        bare: list[float] = []
        bare_cpu: list[float] = []
        times: dict = {(n, p): [] for n in checkouts for p in photos}
        cpu: dict = {(n, p): [] for n in checkouts for p in photos}
        for _ in range(a.runs):
            bare.append(_timed([sys.executable, "-c", BARE], d, env))
            bare_cpu.append(_CPU[-1])
            for p, photo in photos.items():
                for name, co in checkouts.items():
                    times[name, p].append(_timed(
                        [sys.executable, "-m", "facemap", "render", str(photo), "--fit", str(fits[name, p]),
                         "-o", str(d / "o.png")], co, dict(env, PYTHONPATH=str(co))))
                    cpu[name, p].append(_CPU[-1])
    bare_s = float(np.median(bare))
    out: dict = {"bare_s": round(bare_s, 3), "runs": a.runs, "load": os.getloadavg()[0]}
    print(f"bare EGL start {bare_s:.3f} s (median of {a.runs}); load {os.getloadavg()[0]:.2f}")
    for name in checkouts:
        out[name] = {}
        for p in photos:
            m = float(np.median(times[name, p]))
            # under load the medians drift apart: each round's still against that round's bare start too
            paired = float(np.median(np.array(times[name, p]) / np.array(bare)))
            c = float(np.median(np.array(cpu[name, p]) / np.array(bare_cpu)))
            out[name][p] = round(m, 3)
            out[name][p + "_paired"] = round(paired, 3)
            out[name][p + "_cpu"] = round(c, 3)
            print(f"{name:8s} {p:10s} still {m:.3f} s = {m / bare_s:.2f}x the bare start "
                  f"(per round {paired:.2f}x; CPU time {c:.2f}x)")
    if same:
        out["byte_identical"] = same
        print("stills byte-identical to the baseline's: " + ", ".join(f"{p} {s}" for p, s in same.items()))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
