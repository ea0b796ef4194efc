"""Batch throughput: 20 short jobs over 2 photos, on 1 and 2 local workers and a 2-worker Dask LocalCluster.

    python bench/batch.py [--jobs 20] [--size 256x256] [--fps 25]

Each configuration starts from empty fit, rig and look caches (so each fits the
two photos and sets up their rigs once, and loads them from the caches for
the other 18 jobs; ``$FACEMAP_CACHE`` is set to the configuration's own) and an
empty output folder.  The local runs' times include starting the worker
processes (as ``facemap batch`` does); the cluster is started first and its
start-up is reported apart (on a real cluster it is already running).
Prints one JSON line: jobs per minute of each configuration, the fit
cache's misses and hits, the speed-up of 2 local workers over 1, where
the workers' time went (seconds summed over jobs, per stage), and an account
(``account``): when each worker took its first job (its start-up), the share
of the workers' time spent in jobs, the photos' first fits and rig set-ups,
and a warm job's stages (medians); with the cores one worker keeps busy
(``cores_busy``: CPU seconds of the workers and their children over the wall
time), two workers on two cores can be at most ``2 / cores_busy`` times as fast.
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
    import threading

    from facemap.batch import run_batch

    out = work / f"out-{label}"
    out.mkdir()
    _fresh_cache(work, label)
    events: list[tuple[float, str, dict]] = []
    lock = threading.Lock()
    c0 = _child_cpu()
    t0 = time.perf_counter()

    def on_event(kind, job, info):
        with lock:
            events.append((time.perf_counter() - t0, kind, dict(info, output=job.output)))

    result = run_batch(jobs, out, replace(config, cache_dir=str(work / f"cache-{label}" / "fits")), on_event=on_event)
    seconds = time.perf_counter() - t0
    s = result.summary
    if s.failed:
        raise SystemExit(f"{label}: {s.failed} jobs failed: " + "; ".join(r.error for r in result.records if r.error))
    cpu = _child_cpu() - c0
    res = {"seconds": round(seconds, 2), "jobs_per_min": round(60.0 * s.done / seconds, 1),
           "fits_made": s.fits_made, "fit_hits": s.fit_hits, "stage_seconds": _stages(result.records),
           "account": _account(result.records, events, seconds)}
    if cpu > 0:  # worker processes (and their ffmpeg and speech children), once they have exited
        res["worker_cpu_s"] = round(cpu, 2)
        res["cores_busy"] = round(cpu / seconds, 2)
    return res


def _account(records, events, seconds: float) -> dict:
    """Where a configuration's time went, per job (medians) and per worker.

    ``first_job_at_s``: when each worker took its first job (process start, imports and GL context,
    or the cluster's first hand-over), median over workers; ``busy_share``: the workers' time in jobs
    over workers x wall; ``cold_s``: fit and rig set-up of each photo's first job (summed);
    ``warm_job_s``: a job whose fit and rig were stored, median per stage (``other``: the job's
    seconds less its stages: loading the face, hashing the video, the worker's messages).
    """
    import statistics

    first: dict = {}
    for t, kind, info in events:
        if kind == "started" and info.get("worker") not in first:
            first[info.get("worker")] = t
    in_jobs = sum(r.seconds for r in records)
    warm = [r for r in records if r.fit == "hit"]
    keys = ("speech", "setup", "render", "encode", "encoder_cpu")
    per = {k: statistics.median(float(r.stages.get(k, 0.0)) for r in warm) for k in keys} if warm else {}
    if warm:
        per["job"] = statistics.median(r.seconds for r in warm)
        per["other"] = statistics.median(r.seconds - sum(float(r.stages.get(k, 0.0)) for k in
                                                         ("speech", "fit", "rig", "render", "encode")) for r in warm)
    workers = max(1, len(first))
    return {"workers": len(first), "first_job_at_s": round(statistics.median(first.values()), 3) if first else None,
            "busy_share": round(in_jobs / (workers * seconds), 2),
            "cold_s": round(sum(float(r.stages.get("fit", 0.0)) + float(r.stages.get("rig", 0.0))
                                for r in records if r.fit == "miss"), 3),
            "warm_jobs": len(warm), "warm_job_s": {k: round(v, 4) for k, v in per.items()}}


def _account_line(label: str, r: dict) -> str:
    """The account of one configuration, in words (stderr; the JSON line stays last on stdout)."""
    a, w = r["account"], r["account"]["warm_job_s"]
    line = (f"{label}: {r['jobs_per_min']} jobs/min; first job at {a['first_job_at_s']} s (worker start-up), workers "
            f"{a['busy_share']:.0%} of the time in jobs, cold fits + rigs {a['cold_s']} s")
    if w:
        line += (f"; a warm job {w['job'] * 1e3:.0f} ms: speech {w['speech'] * 1e3:.0f}, set-up {w['setup'] * 1e3:.0f}, "
                 f"render {w['render'] * 1e3:.0f}, encode {w['encode'] * 1e3:.0f} (ffmpeg CPU {w['encoder_cpu'] * 1e3:.0f}), "
                 f"other {w['other'] * 1e3:.0f}")
    if "cores_busy" in r:
        line += f"; {r['cores_busy']} cores busy"
    return line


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
        for k in ("local_1", "local_2", "dask_2"):
            print(_account_line(k, res[k]), file=sys.stderr)
        print(json.dumps(res))
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
