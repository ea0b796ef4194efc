"""The same batch on a Dask distributed cluster (``pip install 'facemap[cluster]'``).

The coordinator reads every input file once and sends the bytes: cluster
workers share no disk with it.  The task graph is

* one **fit task** per distinct photo (and fit.json): it loads the fit from
  the worker machine's fit cache or fits the photo and stores it there,
  sets up the face's rig in that machine's rig cache (``facemap.rig.cache``:
  the other workers on the machine load it), and returns the photo's bytes
  with its fit.json; the scheduler moves that
  result to whichever workers need it, so each photo is fitted once per
  batch (again only if the worker holding the result dies);
* one **render task** per job, depending on its photo's fit task: it makes
  the video in a temporary folder on the worker (with the worker's one GL
  context, ``facemap.batch.worker.state``) and returns the video's bytes,
  which the coordinator writes atomically into the output directory.

A worker that dies mid-job is the scheduler's to handle: it reschedules the
task on another worker (up to ``distributed.scheduler.allowed-failures``
times, 3 by default, then ``KilledWorker``).  A task failing with a
transient error is submitted once more; a problem of the job's input is
recorded at once.  Each render task logs a ``started`` event (its worker's
address and pid) on a topic the coordinator subscribes to, for the report
and the attempts count.
"""

from __future__ import annotations

import os
import tempfile
import uuid
from dataclasses import replace
from pathlib import Path

from ..errors import FacemapError
from ..files import write_atomic
from .jobs import beside
from .book import Book

__all__ = ["run_cluster", "connect"]


def _import_distributed():
    try:
        import distributed
    except ModuleNotFoundError:
        raise FacemapError("--scheduler needs Dask distributed: pip install 'facemap[cluster]'") from None
    return distributed


def connect(address: str, *, timeout: float = 20.0):
    """A ``distributed.Client`` of the scheduler at ``address``; ``FacemapError`` if it cannot be reached."""
    distributed = _import_distributed()
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        raise FacemapError(f"cannot reach the Dask scheduler at {address} ({' '.join(str(e).split())})") from None


def _renamed(message: str, tmpdir: Path, origin: dict[str, str]) -> str:
    """``message`` with the worker's temporary file names put back to the job's own."""
    for tmp_name, name in origin.items():
        message = message.replace(str(tmpdir / tmp_name), name)
    return message.replace(str(tmpdir) + os.sep, "")


def _fit_task(digest: str, name: str, photo: bytes, fit_json: bytes | None, cache_dir: str | None) -> tuple:
    """On a worker: (digest, name, photo bytes, fit.json text, cache hit) for one photo."""
    from .worker import JobFailure, is_transient, one_line, state

    w = state(cache_dir)
    with tempfile.TemporaryDirectory(prefix="facemap-fit-") as d:
        d = Path(d)
        p = d / Path(name).name
        p.write_bytes(photo)
        origin = {p.name: name}
        f = None
        if fit_json is not None:
            f = d / "given.fit.json"
            f.write_bytes(fit_json)
            origin[f.name] = "the job's fit.json"
        try:
            face = w.face(p, f, remember=False)  # a temporary path: the render tasks keep it by digest
            text = face.path.read_text()  # the fit.json as stored: the render tasks read it as a local job does
            w.rig(face)  # set up once here, into this machine's rig cache, before the render tasks start
        except Exception as e:
            raise JobFailure(_renamed(one_line(e), d, origin), is_transient(e)) from None
    return digest, name, photo, text, face.hit


def _render_task(job, face: tuple, inputs: dict[str, tuple[str, bytes, dict]], topic: str, index: int,
                 cache_dir: str | None) -> tuple:
    """On a worker: (video bytes, figures) of one job.

    ``inputs``: field -> (the job's file name, its bytes, {name: bytes} of the
    files read beside it, e.g. a timeline's expression track).
    """
    from distributed import get_worker

    from .worker import JobFailure, is_transient, one_line, state

    try:
        worker = get_worker()
        worker.log_event(topic, {"index": index, "pid": os.getpid(), "worker": worker.address})
    except ValueError:  # not on a Dask worker (run directly): nothing to tell
        pass
    digest, name, photo, fit_text, hit = face
    w = state(cache_dir)  # the fit tasks' worker state: one GL context, one set of faces
    with tempfile.TemporaryDirectory(prefix="facemap-job-") as d:
        d = Path(d)
        origin, changes = {}, {}
        for field_name, (orig, data, extra) in inputs.items():
            folder = d / field_name  # the file keeps its name, and the files beside it theirs
            folder.mkdir()
            p = folder / Path(orig).name
            p.write_bytes(data)
            for side_name, side_data in extra.items():
                (folder / side_name).write_bytes(side_data)
            origin[f"{field_name}{os.sep}{p.name}"] = orig
            changes[field_name] = p
        local = replace(job, **changes)
        out = d / f"video{Path(job.output).suffix}"
        try:
            f = w.face_from_bytes(digest, name, photo, fit_text, d)
            res = w.run(local, out, face=f)
        except JobFailure as e:
            raise JobFailure(_renamed(e.message, d, origin), e.transient) from None
        except Exception as e:  # pragma: no cover - Worker.run wraps everything in JobFailure
            raise JobFailure(_renamed(one_line(e), d, origin), is_transient(e)) from None
        res["fit_hit"] = hit
        return out.read_bytes(), res


def run_cluster(book: Book, address: str, *, cache_dir: str | None) -> None:
    """Run ``book.pending`` on the Dask cluster at ``address`` (see the module's notes)."""
    distributed = _import_distributed()
    from .worker import JobFailure

    client = connect(address)
    run_id = uuid.uuid4().hex[:12]
    topic = f"facemap-batch-{run_id}"
    futures: dict = {}

    def on_start(event) -> None:
        _, msg = event
        i = msg.get("index")
        if isinstance(i, int) and 0 <= i < len(book.jobs):
            book.started(i, pid=msg.get("pid"), worker=str(msg.get("worker")))

    try:
        client.subscribe_topic(topic, on_start)
        def read(p: Path) -> bytes:
            try:
                return p.read_bytes()
            except OSError as e:
                raise FacemapError(f"{p}: cannot read ({e.strerror or e})") from None

        from .worker import file_sha256

        fit_futures: dict[tuple, object] = {}
        first_of: dict[tuple, int] = {}
        tries: dict[int, int] = {}
        inputs_of: dict[int, dict] = {}

        def submit(i: int):
            job = book.jobs[i]
            key = (str(job.photo), None if job.fit is None else str(job.fit))
            if key in fit_futures and fit_futures[key].status == "error":
                del fit_futures[key]  # a transient failure of the fit: fit again
            if key not in fit_futures:
                digest = file_sha256(job.photo)
                fit_futures[key] = client.submit(
                    _fit_task, digest, str(job.photo), read(job.photo),
                    None if job.fit is None else read(job.fit), cache_dir,
                    key=f"facemap-fit-{digest[:16]}-{run_id}-{len(fit_futures)}", pure=False)
                first_of[key] = i
            if i not in inputs_of:
                inputs_of[i] = {n: (str(getattr(job, n)), read(getattr(job, n)),
                                    {s.name: read(s) for s in beside(job, n)})
                                for n in ("audio", "timeline") if getattr(job, n) is not None}
            tries[i] = tries.get(i, 0) + 1
            fut = client.submit(_render_task, replace(job, photo=Path(job.photo.name), fit=None),
                                fit_futures[key], inputs_of[i], topic, i, cache_dir,
                                key=f"facemap-job-{job.line}-{run_id}-{tries[i]}", pure=False)
            futures[fut.key] = (i, key)
            return fut

        ac = distributed.as_completed([submit(i) for i in book.pending], loop=client.loop)
        for fut in ac:
            i, key = futures.pop(fut.key)
            job = book.jobs[i]
            if fut.status == "finished":
                try:
                    video, res = fut.result()
                    write_atomic(book.outdir / job.output, video, mkdir=True)
                except Exception as e:  # noqa: BLE001 - a result that cannot be fetched or written
                    _fail_or_retry(book, i, f"{type(e).__name__}: {' '.join(str(e).split())}", True, tries,
                                   lambda i=i: ac.add(submit(i)))
                else:
                    if job.fit is not None:
                        fit = "file"
                    else:
                        fit = ("hit" if res["fit_hit"] else "miss") if first_of[key] == i else "hit"
                    book.done(i, res, fit)
            else:
                e = fut.exception()
                if isinstance(e, JobFailure):
                    msg, transient = e.message, e.transient
                elif isinstance(e, distributed.KilledWorker):
                    msg, transient = (f"the job's Dask worker died {book.records[i].attempts or 1} time(s) "
                                      f"(KilledWorker: {' '.join(str(e).split())})"), False
                else:
                    msg, transient = f"{type(e).__name__}: {' '.join(str(e).split())}", True
                if not book.records[i].attempts:
                    book.records[i].attempts = 1
                _fail_or_retry(book, i, msg, transient, tries, lambda i=i: ac.add(submit(i)))
            if book.records[i].status in ("done", "failed"):
                inputs_of.pop(i, None)  # the job's audio and timeline bytes are no longer needed here
            fut.release()
    finally:
        try:
            client.unsubscribe_topic(topic)
        except Exception:  # noqa: BLE001 - the client may already be gone
            pass
        client.close()


def _fail_or_retry(book: Book, i: int, msg: str, transient: bool, tries: dict, resubmit) -> None:
    if book.may_retry(transient, tries.get(i, 0)):
        book.retry(i, msg)
        resubmit()
    else:
        book.failed(i, msg)
