"""Batch throughput: 20 short jobs over 2 photos, on 1 and 2 local workers and a 2-worker Dask LocalCluster.

    python bench/batch.py [--jobs 20] [--size 256x256] [--fps 25]

Each configuration starts from empty fit, rig and look caches (so each fits the
two photos and sets up their rigs once, and loads them from the caches for
the other 18 jobs; ``$FACEMAP_CACHE`` is set to the configuration's own) and an
empty output folder.  The local runs' times include starting the worker
processes (as ``facemap batch`` does); the cluster is started first and its
start-up is reported apart (on a real cluster it is already running).
Prints one JSON line: jobs per minute of each configuration, the fit
cache's misses and hits, the speed-up of 2 local workers over 1, and where
the workers' time went (seconds summed over jobs, per stage).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SENTENCES = [
    "Hello there.", "Good morning.", "Welcome to the museum.", "Please follow me.", "This way, please.",
    "Thank you for coming.", "Have a nice day.", "The exhibit opens at nine.", "Look to your left.",
    "Mind the step.", "The tour starts now.", "See you soon.", "Here is the map.", "Ask me anything.",
    "Enjoy the show.", "It is a fine day.", "We close at five.", "Lunch is served.", "The café is upstairs.",
    "Goodbye for now.",
]


def _photos(d: Path) -> list[Path]:
    import cv2
    import matplotlib.cbook

    a = d / "astronaut.jpg"
    shutil.copy(ROOT / "assets" / "faces" / "astronaut.jpg", a)
    h = d / "hopper.jpg"
    shutil.copy(matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False), h)
    assert cv2.imread(str(h)) is not None
    return [a, h]


def _stages(records) -> dict:
    out: dict[str, float] = {}
    for r in records:
        for k, v in r.stages.items():
            out[k] = round(out.get(k, 0.0) + float(v), 3)
    return out


def _run(label: str, jobs, work: Path, config) -> dict:
    from facemap.batch import run_batch

    out = work / f"out-{label}"
    out.mkdir()
    _fresh_cache(work, label)
    c0 = _child_cpu()
    t0 = time.perf_counter()
    result = run_batch(jobs, out, replace(config, cache_dir=str(work / f"cache-{label}" / "fits")))
    seconds = time.perf_counter() - t0
    s = result.summary
    if s.failed:
        raise SystemExit(f"{label}: {s.failed} jobs failed: " + "; ".join(r.error for r in result.records if r.error))
    cpu = _child_cpu() - c0
    res = {"seconds": round(seconds, 2), "jobs_per_min": round(60.0 * s.done / seconds, 1),
           "fits_made": s.fits_made, "fit_hits": s.fit_hits, "stage_seconds": _stages(result.records)}
    if cpu > 0:  # worker processes (and their ffmpeg and speech children), once they have exited
        res["worker_cpu_s"] = round(cpu, 2)
        res["cores_busy"] = round(cpu / seconds, 2)
    return res


def _fresh_cache(work: Path, label: str) -> None:
    # every cache of the configuration's own (the fits and rigs are passed as cache_dir; the looks, which
    # facemap.store.lookcache keeps under $FACEMAP_CACHE, follow the environment the workers inherit)
    os.environ["FACEMAP_CACHE"] = str(work / f"cache-{label}")


def _child_cpu() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=20)
    ap.add_argument("--size", default="256x256")
    ap.add_argument("--fps", type=float, default=25)
    args = ap.parse_args(argv)

    from distributed import LocalCluster

    from facemap.batch import BatchConfig, parse_jobs

    work = Path(tempfile.mkdtemp(prefix="facemap-bench-batch-"))
    try:
        photos = _photos(work)
        lines = [json.dumps({"photo": str(photos[i % 2]), "text": SENTENCES[i % len(SENTENCES)],
                             "size": args.size, "fps": args.fps, "output": f"job{i:03d}.mp4"})
                 for i in range(args.jobs)]
        jobs = parse_jobs("\n".join(lines), source="bench", fmt="jsonl")
        res = {"jobs": len(jobs), "photos": 2, "size": args.size, "fps": args.fps, "cpus": os.cpu_count(),
               "loadavg_before": [round(x, 2) for x in os.getloadavg()]}
        res["local_1"] = _run("local1", jobs, work, BatchConfig(workers=1))
        res["local_2"] = _run("local2", jobs, work, BatchConfig(workers=2))
        _fresh_cache(work, "dask2")  # before its workers start: they inherit the environment
        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, silence_logs=40) as cluster:
            res["dask_cluster_start_s"] = round(time.perf_counter() - t0, 2)
            res["dask_2"] = _run("dask2", jobs, work, BatchConfig(scheduler=cluster.scheduler_address))
        res["speedup_local_2_vs_1"] = round(res["local_2"]["jobs_per_min"] / res["local_1"]["jobs_per_min"], 2)
        res["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
        print(json.dumps(res))
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
