"""What a batch leaves in its output directory besides the videos.

``OUTDIR/report.jsonl``
    One JSON object a job, in the list's order: ``line``, ``output``,
    ``status`` (``done``, ``skipped``: already made by an earlier run, or
    ``failed``), ``seconds``, ``attempts``, ``error`` (null unless failed),
    ``fit`` (``hit``: loaded from the fit cache, ``miss``: fitted by this
    job, ``file``: the job's own fit.json), ``job_hash``, ``stages``
    (seconds per stage), ``worker``.
``OUTDIR/.facemap-batch/<output>.json``
    Beside each finished video, written after it: the job's hash and the
    video's SHA-256.  ``--resume`` skips a job whose video exists with that
    SHA-256 and whose hash is the one recorded.

All are written atomically (``facemap.files.write_atomic``).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..files import write_atomic
from .jobs import REPORT_NAME, STATE_DIR, Job

__all__ = ["JobRecord", "Summary", "marker_path", "is_done", "write_marker", "clear_marker", "write_report",
           "summarize"]


@dataclass
class JobRecord:
    """The outcome of one job (one line of report.jsonl)."""

    line: int
    output: str
    status: str = "pending"
    seconds: float = 0.0
    attempts: int = 0
    error: str | None = None
    fit: str | None = None
    job_hash: str = ""
    stages: dict = field(default_factory=dict)
    worker: str | None = None

    def as_json(self) -> str:
        d = asdict(self)
        d["seconds"] = round(self.seconds, 3)
        return json.dumps(d, separators=(", ", ": "))


def marker_path(outdir: Path, output: str) -> Path:
    """Where the finished-video record of ``output`` lives."""
    return outdir / STATE_DIR / f"{output}.json"


def is_done(outdir: Path, job: Job, job_hash: str) -> bool:
    """Whether ``job``'s video exists, is the one recorded, and was made from a job of this hash."""
    from .worker import file_sha256

    video = outdir / job.output
    try:
        rec = json.loads(marker_path(outdir, job.output).read_text())
        if not isinstance(rec, dict) or rec.get("job_hash") != job_hash:
            return False
        if not video.is_file() or video.stat().st_size != rec.get("bytes"):
            return False
        return file_sha256(video) == rec.get("sha256")
    except (OSError, ValueError):
        return False


def write_marker(outdir: Path, job: Job, job_hash: str, sha256: str, size: int) -> None:
    """Record ``job``'s finished video (after the video itself is in place)."""
    write_atomic(marker_path(outdir, job.output),
                 json.dumps({"job_hash": job_hash, "sha256": sha256, "bytes": int(size), "line": job.line}),
                 mkdir=True)


def clear_marker(outdir: Path, job: Job) -> None:
    """Forget ``job``'s record before making its video again."""
    marker_path(outdir, job.output).unlink(missing_ok=True)


def write_report(outdir: Path, records: list[JobRecord]) -> Path:
    """Write ``OUTDIR/report.jsonl``, one line a job in ``records``' order."""
    return write_atomic(outdir / REPORT_NAME, "".join(r.as_json() + "\n" for r in records))


@dataclass(frozen=True)
class Summary:
    """Counts and figures of a finished batch."""

    jobs: int
    done: int
    skipped: int
    failed: int
    seconds: float
    fits_made: int
    fit_hits: int

    @property
    def jobs_per_minute(self) -> float:
        """Jobs made (done) per minute of the batch's wall time."""
        return 60.0 * self.done / self.seconds if self.seconds > 0 else 0.0

    def line(self, outdir: os.PathLike | str) -> str:
        """The one-line summary the command prints."""
        parts = [f"{self.done} done"]
        if self.skipped:
            parts.append(f"{self.skipped} skipped (already made)")
        parts.append(f"{self.failed} failed")
        rate = f" ({self.jobs_per_minute:.1f} jobs/min)" if self.done else ""
        return (f"batch: {_count(self.jobs, 'job')}: {', '.join(parts)} in {self.seconds:.1f} s{rate}; "
                f"{'fit' if self.fits_made + self.fit_hits == 1 else 'fits'}: {self.fits_made} made, "
                f"{self.fit_hits} from the cache; report: {Path(outdir) / REPORT_NAME}")


def _count(n: int, noun: str) -> str:
    """``1 job``, ``2 jobs``, ``0 jobs``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def summarize(records: list[JobRecord], seconds: float) -> Summary:
    """A :class:`Summary` of ``records``."""
    count = lambda **kw: sum(all(getattr(r, k) == v for k, v in kw.items()) for r in records)  # noqa: E731
    return Summary(jobs=len(records), done=count(status="done"), skipped=count(status="skipped"),
                   failed=count(status="failed"), seconds=seconds, fits_made=count(fit="miss"),
                   fit_hits=count(fit="hit"))
