"""What one batch worker process keeps between jobs, and how it runs one.

A worker (a process of the local pool, or a Dask worker) holds one offscreen
GL context, the faces it has loaded (photo, fit and rig), the detector
networks once used, and a speech fork server (``speechfork``: each job's
speech is made as a fresh process makes it); all of them are reused for
every job it runs.  A face's rig (``facemap.rig.Rig``, seconds to set
up) comes from the rig cache (``facemap.rig.cache``): the first job of a
photo sets it up and stores it, before the photo's other jobs start, and
every other worker on the machine loads it in milliseconds.
:func:`state` gives the calling thread's
:class:`Worker` (GL contexts are current per thread; a Dask worker started
with ``--nthreads 1`` has one).
"""

from __future__ import annotations

import hashlib
import os
import threading
import time
from pathlib import Path

from ..errors import REPORTED
from ..face import Face, load_photo_and_fit
from .jobs import Job
from .make import StageTimes, make_video

__all__ = ["Worker", "state", "JobFailure", "is_transient", "one_line", "file_sha256"]


class JobFailure(Exception):
    """A job that failed in a worker: ``message`` (one line) and whether a retry may succeed."""

    def __init__(self, message: str, transient: bool) -> None:
        super().__init__(message)
        self.message = message
        self.transient = transient

    def __reduce__(self):  # picklable across processes (Dask ships it to the client)
        return (JobFailure, (self.message, self.transient))


def is_transient(e: BaseException) -> bool:
    """Whether running the job again may go differently.

    Problems of the job's input (no face, corrupt audio, a malformed file,
    text with nothing to say: ``FacemapError`` and ``ValueError``) fail the
    same way every time; anything else (ffmpeg or the GL failing, an
    ``OSError``, a dying worker) may not.
    """
    from render.errors import RenderError

    from ..video.export import ExportError

    if isinstance(e, (ExportError, RenderError)):
        return True
    return not isinstance(e, (*REPORTED, ValueError))


def one_line(e: BaseException) -> str:
    """The error's message on one line (prefixed with its type unless it is facemap's own)."""
    msg = " ".join(str(e).split()) or type(e).__name__
    if isinstance(e, OSError) and not isinstance(e, REPORTED) and e.strerror:
        msg = f"{e.filename}: {e.strerror}" if e.filename else e.strerror
    return msg if isinstance(e, (*REPORTED, ValueError)) else f"{type(e).__name__}: {msg}"


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes."""
    from ..mapping.models import sha256_file

    return sha256_file(path)


class Worker:
    """One worker's reusable state: a GL context and the faces it has loaded.

    Parameters
    ----------
    cache_dir : path, optional
        Fit cache directory (default: ``facemap.store.fitcache.cache_dir()``).
    """

    def __init__(self, cache_dir: str | os.PathLike | None = None) -> None:
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        # rigs beside the fits, as facemap.rig.cache keeps them (None: its default, $FACEMAP_CACHE/rigs)
        self.rig_dir = None if cache_dir is None else Path(cache_dir).parent / "rigs"
        self._gl = None
        self._faces: dict[tuple, Face] = {}
        self._rigs: dict[int, tuple] = {}  # id(fit) -> (fit, Rig): the fit is kept so its id stays its own
        # (id(fit), size, msaa) -> (fit, GL context, OffscreenRenderer), the most recently used last
        self._renderers: dict[tuple, tuple] = {}
        self.jobs_run = 0
        self._speech = None

    @property
    def speech(self):
        """The worker's :class:`~facemap.batch.speechfork.SpeechForks` (each job's speech from a fresh state)."""
        from .speechfork import SpeechForks

        if self._speech is None:
            self._speech = SpeechForks()
        return self._speech

    @property
    def gl(self):
        """The worker's offscreen GL context, made on first use."""
        from render.context import create_offscreen, rasterise_in_calling_thread

        if self._gl is None or self._gl.released:
            # as render_video does (bench/batch.py, 2 workers: 218 jobs/min against 201 without)
            rasterise_in_calling_thread()
            self._gl = create_offscreen()
        return self._gl

    def face(self, photo: str | os.PathLike, fit: str | os.PathLike | None = None, *,
             remember: bool = True) -> Face:
        """The photo and its fit: the job's fit.json, else the cached fit (fitted and stored on a miss).

        The video is always drawn from the fit as stored in fit.json (node
        positions rounded to 1/1000 px), whether it was just made or loaded,
        so every job of a photo renders the same face.  With ``remember``
        the face is kept for the worker's later jobs of the photo.
        """
        key = (str(photo), None if fit is None else str(fit), None if self.cache_dir is None else str(self.cache_dir))
        if key in self._faces:
            f = self._faces[key]
            return Face(f.photo, f.fit, hit=True if f.hit is not None else None, seconds=0.0, path=f.path)
        t0 = time.perf_counter()
        if fit is not None:
            img, ft = load_photo_and_fit(photo, fit, quiet=True)
            hit, path = None, Path(fit)
        else:
            from ..store.fitcache import cached_fit

            c = cached_fit(photo, directory=self.cache_dir, quiet=True)
            hit, path = c.hit, c.path
            if path is None:
                raise OSError(f"cannot store the fit of {photo} in the fit cache")
            img, ft = load_photo_and_fit(photo, path, quiet=True)
        f = Face(img, ft, hit=hit, seconds=time.perf_counter() - t0, path=path)
        if remember:
            self._faces[key] = f
        return f

    def face_from_bytes(self, digest: str, name: str, photo: bytes, fit_json: str, tmpdir: Path) -> Face:
        """The face of a photo and fit.json sent as bytes (a Dask worker has no shared disk)."""
        key = ("bytes", digest, hashlib.sha256(fit_json.encode()).hexdigest())
        if key in self._faces:
            f = self._faces[key]
            return Face(f.photo, f.fit, hit=True, seconds=0.0)
        t0 = time.perf_counter()
        p, f = tmpdir / Path(name).name, tmpdir / "fit.json"
        p.write_bytes(photo)
        f.write_text(fit_json)
        img, ft = load_photo_and_fit(p, f, quiet=True)
        face = self._faces[key] = Face(img, ft, hit=True, seconds=time.perf_counter() - t0)
        return face

    def run(self, job: Job, output: str | os.PathLike, *, fitted=None, face: Face | None = None) -> dict:
        """Make ``job``'s video at ``output`` (atomically); the job's figures as a dict.

        Parameters
        ----------
        fitted : callable(hit), optional
            Called once the face and its rig are loaded (and stored), before
            the speech and the render: the coordinator then lets the photo's
            other jobs start.
        face : Face, optional
            The face to draw, already loaded (default :meth:`face` of the job's photo).

        Returns
        -------
        dict
            ``fit_hit`` (bool, or None for a job with its own fit.json),
            ``stages`` (seconds per stage), ``sha256`` and ``bytes`` of the
            video, ``pid``.

        Raises
        ------
        JobFailure
            Whatever went wrong, on one line, and whether it may be transient.
        """
        st = StageTimes()
        try:
            if face is None:
                face = self.face(job.photo, job.fit)
            st.fit = face.seconds
            rig = self.rig(face, st)
            if fitted is not None:
                fitted(face.hit)  # the fit and the rig are stored: the photo's other jobs may start
            spoken = self.speech.say(job)  # as a fresh process makes it (see facemap.batch.speechfork)
            make_video(job, face.photo, face.fit, output, spoken=spoken, context=self.gl, rig=rig,
                       renderer=self.renderer(face, job), times=st)
        except Exception as e:
            raise JobFailure(one_line(e), is_transient(e)) from e
        self.jobs_run += 1
        return {"fit_hit": face.hit, "stages": st.as_dict(), "sha256": file_sha256(output),
                "bytes": os.path.getsize(output), "pid": os.getpid()}

    def rig(self, face: Face, times: StageTimes | None = None):
        """The ``facemap.rig.Rig`` of ``face``'s fit: kept by this worker, else from the rig cache (set up once)."""
        from ..rig.cache import cached_rig

        key = id(face.fit)
        if key not in self._rigs or self._rigs[key][0] is not face.fit:
            t0 = time.perf_counter()
            self._rigs[key] = (face.fit, cached_rig(face.fit.wireframe, directory=self.rig_dir))
            if times is not None:
                times.extra["rig"] = round(time.perf_counter() - t0, 4)
        return self._rigs[key][1]

    def renderer(self, face: Face, job: Job):
        """An offscreen renderer of ``face`` at ``job``'s size and msaa, kept for the worker's later jobs.

        Its programs are compiled, and llvmpipe's shader code generated at
        its first frame, once per face and size rather than once per job: at
        a short job's size that is a fifth of the job's CPU time
        (``bench/batch.py``).  The :data:`KEPT_RENDERERS` most recently used are kept.
        """
        from ..video.frames import open_renderer, output_size

        size = output_size(face.fit, job.size)
        key = (id(face.fit), size, job.msaa)
        gl = self.gl
        kept = self._renderers.pop(key, None)
        if kept is not None and (kept[0] is not face.fit or kept[1] is not gl):  # another fit, or a new context
            kept[2].close()
            kept = None
        if kept is None:
            kept = (face.fit, gl, open_renderer(face.photo, face.fit, size, job.msaa, context=gl))
        self._renderers[key] = kept
        while len(self._renderers) > KEPT_RENDERERS:
            self._renderers.pop(next(iter(self._renderers)))[2].close()
        return kept[2]

    def close(self) -> None:
        for kept in self._renderers.values():
            kept[2].close()
        self._renderers.clear()
        if self._gl is not None and not self._gl.released:
            self._gl.release()
        self._gl = None
        if self._speech is not None:
            self._speech.close()
        self._speech = None


#: Offscreen renderers a worker keeps (GL textures of a photo each, 8 bytes a pixel and a smaller copy).
KEPT_RENDERERS = 4

_local = threading.local()


def state(cache_dir: str | os.PathLike | None = None) -> Worker:
    """This thread's :class:`Worker` (made on first use; a new one if ``cache_dir`` changed)."""
    w = getattr(_local, "worker", None)
    want = None if cache_dir is None else Path(cache_dir)
    if w is None or w.cache_dir != want:
        if w is not None:
            w.close()
        w = _local.worker = Worker(want)
    return w
