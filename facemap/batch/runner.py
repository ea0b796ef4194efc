"""Run a checked job list: skip what is made, hand the rest to the local pool or Dask, report.

>>> jobs = load_jobs("jobs.jsonl")
>>> result = run_batch(jobs, "out", workers=2)                        # local processes
>>> result = run_batch(jobs, "out", scheduler="tcp://10.0.0.5:8786")  # a Dask cluster
>>> print(result.summary.line("out"))
"""

from __future__ import annotations

import os
import shutil
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .jobs import STATE_DIR, Job, job_hash
from .report import JobRecord, Summary, clear_marker, is_done, summarize, write_marker, write_report

__all__ = ["BatchConfig", "BatchResult", "run_batch", "Book", "MAX_ATTEMPTS"]

#: Tries a job gets when its failure may be transient (a dying worker, ffmpeg or GL failing).
MAX_ATTEMPTS = 2

#: on_event(kind, job, info): kind is "started" (info: pid, attempt, worker), "retry" (error),
#: "done" (seconds, fit) or "failed" (error).  Called from the coordinator's threads.
EventHook = Callable[[str, Job, dict], None]


@dataclass(frozen=True)
class BatchConfig:
    """How to run a batch.

    Attributes
    ----------
    workers : int or None
        Local worker processes (default: the number of cores, at most the
        number of jobs); ignored with ``scheduler``.
    scheduler : str or None
        Address of a Dask distributed scheduler (``tcp://HOST:8786``).
    resume : bool
        Skip jobs whose video an earlier run made from the same job.
    cache_dir : path or None
        Fit cache directory (default ``$FACEMAP_CACHE/fits``); on a cluster,
        each worker machine's own.
    progress : bool or None
        Show a progress bar on stderr (None: only on a terminal).
    """

    workers: int | None = None
    scheduler: str | None = None
    resume: bool = False
    cache_dir: str | None = None
    progress: bool | None = None

    def __post_init__(self) -> None:
        if self.workers is not None and (isinstance(self.workers, bool) or not isinstance(self.workers, int)
                                         or not 1 <= self.workers <= 1024):
            raise ValueError(f"workers must be 1-1024, got {self.workers!r}")
        if self.scheduler is not None and (not isinstance(self.scheduler, str) or not self.scheduler.strip()):
            raise ValueError(f"scheduler must be an address such as tcp://HOST:8786, got {self.scheduler!r}")

    def local_workers(self, n_jobs: int) -> int:
        """Processes to start for ``n_jobs`` jobs."""
        n = self.workers if self.workers is not None else (os.cpu_count() or 1)
        return max(1, min(n, n_jobs))


@dataclass(frozen=True)
class BatchResult:
    """``records`` (one a job, in the list's order) and their ``summary``."""

    records: list
    summary: Summary


class Book:
    """The coordinator's books: job records, markers, the progress bar and the event hook.

    Both backends call :meth:`started`, :meth:`done`, :meth:`retry` and
    :meth:`failed`; they may do so from more than one thread.
    """

    def __init__(self, outdir: Path, jobs: list[Job], records: list[JobRecord], hashes: list[str],
                 pending: list[int], *, on_event: EventHook | None, progress: bool | None) -> None:
        from tqdm import tqdm

        self.outdir, self.jobs, self.records, self.hashes = outdir, jobs, records, hashes
        self.pending = pending
        self._on_event = on_event
        self._lock = threading.RLock()
        self._t0: dict[int, float] = {}
        self.bar = tqdm(total=len(pending), unit="job", desc="batch", file=sys.stderr, dynamic_ncols=True,
                        disable=None if progress is None else not progress, smoothing=0.1)

    def _event(self, kind: str, i: int, info: dict) -> None:
        if self._on_event is not None:
            self._on_event(kind, self.jobs[i], info)

    def started(self, i: int, *, pid: int | None, worker: str) -> None:
        with self._lock:
            r = self.records[i]
            r.attempts += 1
            r.worker = worker
            self._t0.setdefault(i, time.perf_counter())
            attempt = r.attempts
        self._event("started", i, {"pid": pid, "attempt": attempt, "worker": worker})

    def retry(self, i: int, error: str) -> None:
        self._event("retry", i, {"error": error, "attempt": self.records[i].attempts})

    def done(self, i: int, result: dict, fit: str | None) -> None:
        with self._lock:
            r = self.records[i]
            write_marker(self.outdir, self.jobs[i], self.hashes[i], result["sha256"], result["bytes"])
            r.status, r.error, r.fit, r.stages = "done", None, fit, result.get("stages", {})
            r.seconds = time.perf_counter() - self._t0.get(i, time.perf_counter())
            r.attempts = max(r.attempts, 1)
            self.bar.update(1)
        self._event("done", i, {"seconds": r.seconds, "fit": fit})

    def failed(self, i: int, error: str) -> None:
        with self._lock:
            r = self.records[i]
            r.status, r.error = "failed", error
            r.seconds = max(0.0, time.perf_counter() - self._t0.get(i, time.perf_counter()))
            self.bar.update(1)
            self.bar.set_postfix_str(f"{sum(x.status == 'failed' for x in self.records)} failed")
        self._event("failed", i, {"error": error})

    def close(self) -> None:
        self.bar.close()


def run_batch(jobs: list[Job], outdir: str | os.PathLike, config: BatchConfig = BatchConfig(), *,
              on_event: EventHook | None = None) -> BatchResult:
    """Make every job's video in ``outdir``; failures are recorded, never raised.

    Parameters
    ----------
    jobs : list of Job
        Checked jobs (:func:`facemap.batch.load_jobs`); outputs distinct.
    outdir : path
        An existing directory.
    config : BatchConfig
    on_event : callable(kind, job, info), optional
        Told when a job starts (with the worker's pid), is retried, is done
        or has failed.

    Returns
    -------
    BatchResult
        With ``OUTDIR/report.jsonl`` written.

    Raises
    ------
    FacemapError
        The Dask scheduler cannot be reached, or ``distributed`` is not installed.
    """
    outdir = Path(outdir)
    t0 = time.perf_counter()
    memo: dict[Path, str] = {}
    hashes = [job_hash(j, digests=memo) for j in jobs]
    records = [JobRecord(line=j.line, output=j.output, job_hash=h) for j, h in zip(jobs, hashes)]
    pending = []
    for i, j in enumerate(jobs):
        if config.resume and is_done(outdir, j, hashes[i]):
            records[i].status = "skipped"
        else:
            pending.append(i)
    if pending:
        for i in pending:
            clear_marker(outdir, jobs[i])
        book = Book(outdir, jobs, records, hashes, pending, on_event=on_event, progress=config.progress)
        tmp = outdir / STATE_DIR / "tmp"
        shutil.rmtree(tmp, ignore_errors=True)  # a killed run's leftovers
        try:
            if config.scheduler:
                from .cluster import run_cluster

                run_cluster(book, config.scheduler, cache_dir=config.cache_dir)
            else:
                from .local import run_local

                photo_keys = {i: (None if jobs[i].fit is not None else memo[jobs[i].photo]) for i in pending}
                run_local(book, tmp, workers=config.local_workers(len(pending)), cache_dir=config.cache_dir,
                          photo_keys=photo_keys)
        finally:
            book.close()
            shutil.rmtree(tmp, ignore_errors=True)
    write_report(outdir, records)
    return BatchResult(records, summarize(records, time.perf_counter() - t0))
