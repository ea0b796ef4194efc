"""Run a checked job list: skip what is made, hand the rest to the local pool or Dask, report.

>>> jobs = load_jobs("jobs.jsonl")
>>> result = run_batch(jobs, "out", workers=2)                        # local processes
>>> result = run_batch(jobs, "out", scheduler="tcp://10.0.0.5:8786")  # a Dask cluster
>>> print(result.summary.line("out"))
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from .book import Book, EventHook
from .jobs import STATE_DIR, Job, job_hash
from .report import JobRecord, Summary, clear_marker, is_done, summarize, write_report

__all__ = ["BatchConfig", "BatchResult", "run_batch"]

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
