"""The local pool: N worker processes on this machine, each with one GL context, fed job by job.

The coordinator (the ``facemap batch`` process) sends each idle worker the
next job that may run and watches every worker's pipe and process sentinel:

* **Fitted once.**  The first job of a photo (without its own fit.json)
  fits it and sets up its rig, storing both in the caches; other jobs of
  that photo wait until the worker reports them stored, then load them.
  If that fit fails for good (no face), the photo's other jobs fail with the
  same message without running.
* **Faces stay with a worker.**  An idle worker takes a job of a face it
  has loaded first (photo, fit and rig), then one of a face no other worker
  has, then any.
* **A dying worker** (killed, out of memory, a crash in the GL driver) is
  seen by its sentinel: its job is tried once more on another worker (a
  replacement process is started) and the dead worker's temporary files are
  removed.  A job that fails with a transient error is retried the same way;
  a problem of the job's input is not.
* **Atomic outputs.**  A worker renders into its own folder under
  ``OUTDIR/.facemap-batch/tmp/`` (through a temporary file and a rename, as
  every facemap video) and renames the finished video into place.

Workers are started with the ``spawn`` method (no GL or thread state is
inherited) and ignore SIGINT: on Ctrl-C the coordinator stops them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import signal
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path

from .book import Book

__all__ = ["run_local"]


def _worker_main(conn, tmpdir: str, cache_dir: str | None) -> None:
    """A worker process: run the jobs sent on ``conn`` until it sends None or closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the coordinator decides
    signal.signal(signal.SIGHUP, signal.SIG_IGN)

    def stop(signum, frame):  # the coordinator's terminate(): unwind, so ffmpeg and the temp files go
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Interrupted(signum)

    signal.signal(signal.SIGTERM, stop)
    from ..errors import Interrupted
    from .worker import JobFailure, state

    w = state(cache_dir)
    tmp = Path(tmpdir)
    try:
        while True:
            try:
                msg = conn.recv()
            except EOFError:
                break
            if msg is None:
                break
            i, job, final = msg
            conn.send(("started", i, os.getpid()))
            out = tmp / f"job-{i}{Path(job.output).suffix}"
            try:
                res = w.run(job, out, fitted=lambda hit, i=i: conn.send(("fitted", i, hit)))
                Path(final).parent.mkdir(parents=True, exist_ok=True)
                os.replace(out, final)
                conn.send(("done", i, res))
            except JobFailure as e:
                out.unlink(missing_ok=True)
                conn.send(("failed", i, e.message, e.transient))
    except Interrupted:  # terminated: the job's temporary files are gone; nothing more to say
        pass
    finally:
        w.close()


@dataclass
class _Proc:
    """One worker process as the coordinator sees it."""

    name: str
    proc: object
    conn: object
    tmpdir: Path
    job: int | None = None
    faces: set = field(default_factory=set)  # faces (photo keys) it has loaded


def run_local(book: Book, tmp_root: Path, *, workers: int, cache_dir: str | None,
              photo_keys: dict[int, str | None]) -> None:
    """Run ``book.pending`` on ``workers`` local processes (see the module's notes).

    Parameters
    ----------
    book : Book
    tmp_root : Path
        Folder for the workers' temporary files (inside the output directory).
    workers : int
    cache_dir : path or None
        Fit cache directory for the workers.
    photo_keys : dict
        Job index -> the photo's SHA-256 (None for a job with its own fit.json).
    """
    ctx = mp.get_context("spawn")
    queue: deque[int] = deque(book.pending)
    tries: dict[int, int] = {i: 0 for i in book.pending}
    fits: dict[str, object] = {}  # photo key -> "fitting" | "ready" | ("failed", message)
    fit_owner: dict[str, int] = {}
    fit_of: dict[int, str] = {}  # job -> "hit" | "miss" | "file"
    procs: list[_Proc] = []
    serial = [0]
    # Replacement processes allowed in all: a worker that dies at start-up every time must not loop forever.
    respawns = [len(book.pending) + workers]

    def spawn() -> None:
        serial[0] += 1
        name = f"local-{serial[0]}"
        d = tmp_root / name
        d.mkdir(parents=True, exist_ok=True)
        parent, child = ctx.Pipe(duplex=True)
        p = ctx.Process(target=_worker_main, args=(child, str(d), cache_dir), name=f"facemap-batch-{name}",
                        daemon=True)
        p.start()
        child.close()
        procs.append(_Proc(name, p, parent, d))

    def finish_fail(i: int, msg: str, transient: bool) -> None:
        key = photo_keys.get(i)
        if key is not None and fits.get(key) == "fitting" and fit_owner.get(key) == i:
            fits[key] = None if transient else ("failed", msg)  # transient: the next job of the photo fits it
        if book.may_retry(transient, tries[i]):
            book.retry(i, msg)
            queue.appendleft(i)
        else:
            book.failed(i, msg)

    def face_of(i: int) -> str:
        key = photo_keys.get(i)
        return key if key is not None else f"file:{book.jobs[i].photo}:{book.jobs[i].fit}"

    def next_job(p: _Proc) -> int | None:
        """The queued job ``p`` should run next, or None while every queued job waits for a fit.

        A job waits while another worker fits its photo.  Of the others, a
        job of a face ``p`` has loaded comes first (its rig is made: setting
        one up costs seconds), then a face no worker has loaded, then any.
        """
        others = set().union(*(q.faces for q in procs if q is not p))
        best = None
        for i in list(queue):
            key = photo_keys.get(i)
            st = fits.get(key) if key is not None else "ready"
            if isinstance(st, tuple):  # the photo's fit failed for good: so does this job
                queue.remove(i)
                book.failed(i, st[1])
                continue
            if st == "fitting":
                continue
            face = face_of(i)
            rank = 0 if face in p.faces else 1 if face not in others else 2
            if best is None or rank < best[0]:
                best = (rank, i)
                if rank == 0:
                    break
        if best is None:
            return None
        i = best[1]
        key = photo_keys.get(i)
        if key is not None and fits.get(key) is None:
            fits[key] = "fitting"
            fit_owner[key] = i
        queue.remove(i)
        p.faces.add(face_of(i))
        return i

    def remove(p: _Proc) -> None:
        procs.remove(p)
        try:
            p.conn.close()
        except OSError:
            pass
        shutil.rmtree(p.tmpdir, ignore_errors=True)

    try:
        for _ in range(workers):
            spawn()
        while queue or any(p.job is not None for p in procs):
            for p in procs:
                if p.job is None and p.proc.is_alive():
                    i = next_job(p)
                    if i is None:
                        break
                    tries[i] += 1
                    p.job = i
                    p.conn.send((i, book.jobs[i], str(book.outdir / book.jobs[i].output)))
            ready = wait([p.conn for p in procs] + [p.proc.sentinel for p in procs])
            for p in list(procs):
                if p.conn in ready:
                    try:
                        while p.conn.poll():
                            msg = p.conn.recv()
                            kind, i = msg[0], msg[1]
                            if kind == "started":
                                book.started(i, pid=msg[2], worker=p.name)
                            elif kind == "fitted":
                                key = photo_keys.get(i)
                                if key is not None:
                                    fits[key] = "ready"
                                fit_of[i] = "file" if msg[2] is None else "hit" if msg[2] else "miss"
                            elif kind == "done":
                                p.job = None
                                book.done(i, msg[2], fit_of.get(i))
                            elif kind == "failed":
                                p.job = None
                                finish_fail(i, msg[2], msg[3])
                    except (EOFError, OSError):
                        pass  # the process died: its sentinel says so below
                if not p.proc.is_alive():
                    p.proc.join()
                    code = p.proc.exitcode
                    how = f"was killed by signal {-code}" if code is not None and code < 0 else f"exited ({code})"
                    remove(p)
                    if p.job is not None:
                        finish_fail(p.job, f"worker process {p.proc.pid} {how} while running the job", True)
                    if queue and respawns[0] > 0:
                        respawns[0] -= 1
                        spawn()
            if queue and not procs:
                for i in list(queue):
                    book.failed(i, "every worker process died; see the errors above")
                queue.clear()
    except BaseException:  # interrupted (Ctrl-C, SIGTERM, SIGHUP): stop the jobs now, not when they end
        for p in procs:
            p.proc.terminate()
        raise
    finally:
        for p in procs:
            try:
                p.conn.send(None)
            except OSError:
                pass
        for p in procs:
            p.proc.join(timeout=10)
            if p.proc.is_alive():
                p.proc.terminate()
                p.proc.join(timeout=5)
        for p in list(procs):
            remove(p)
