"""facemap.batch: many talking-face videos from one job list, on this machine or a Dask cluster.

>>> from facemap.batch import BatchConfig, load_jobs, run_batch
>>> jobs = load_jobs("jobs.csv")              # every problem of every line, or the jobs
>>> result = run_batch(jobs, "out", BatchConfig(workers=2))
>>> result.summary.done, result.summary.failed

Modules: ``jobs`` (the job list: fields, checks, job hash), ``make`` (one
job's video, as ``facemap speak`` makes it), ``worker`` (what a worker
process keeps: one GL context, loaded faces), ``local`` (the process pool),
``cluster`` (Dask distributed), ``report`` (report.jsonl, resume markers,
the summary), ``runner`` (``run_batch``).
"""

from __future__ import annotations

from .jobs import JOB_FIELDS, Job, JobError, JobListError, job_hash, load_jobs, parse_jobs
from .make import make_video, say
from .report import JobRecord, Summary
from .book import MAX_ATTEMPTS
from .runner import BatchConfig, BatchResult, run_batch

__all__ = ["Job", "JobError", "JobListError", "JOB_FIELDS", "load_jobs", "parse_jobs", "job_hash",
           "make_video", "say", "JobRecord", "Summary", "BatchConfig", "BatchResult", "run_batch",
           "MAX_ATTEMPTS"]
