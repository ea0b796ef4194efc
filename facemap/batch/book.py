"""The coordinator's books, shared by the local pool and Dask: records, markers, progress, retries."""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Callable

from .jobs import Job
from .report import JobRecord, write_marker

__all__ = ["Book", "MAX_ATTEMPTS", "EventHook"]

#: Tries a job gets when its failure may be transient (a dying worker, ffmpeg or GL failing).
MAX_ATTEMPTS = 2

#: on_event(kind, job, info): kind is "started" (info: pid, attempt, worker), "retry" (error),
#: "done" (seconds, fit) or "failed" (error).  Called from the coordinator's threads.
EventHook = Callable[[str, Job, dict], None]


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

    def may_retry(self, transient: bool, tries: int) -> bool:
        """The retry rule, for both backends: a failure that may be transient, tried fewer than
        :data:`MAX_ATTEMPTS` times, is tried again."""
        return transient and tries < MAX_ATTEMPTS
