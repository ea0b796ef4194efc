"""Each job's speech made as in a fresh process, without starting one: a fork server.

espeak-ng keeps state from one synthesis to the next inside a process (the
phase of its pitch flutter runs on; ``facemap.speech.tts`` now loads the
library afresh for each utterance, which drops it), and pocketsphinx adapts
across utterances.  ``facemap speak``
synthesises once per process.  For a batch job to give the very video
``speak`` gives, its speech must come from the state a fresh process has.

:class:`SpeechForks` starts one helper process (``python -m
facemap.batch.speechfork``) that imports the speech modules, initialises
espeak-ng and then never speaks itself: for each job it forks, the child
makes the job's speech (:func:`facemap.batch.make.say`) from that untouched
state, sends it back and exits.  A fork costs about 10 ms.  The helper is
single-threaded, so forking it is safe; it is a plain subprocess, so a Dask
worker (a daemon process) may start one too.

Frames on the pipes are an 8-byte big-endian length and a pickle.
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading

__all__ = ["SpeechForks"]

_LEN = struct.Struct(">Q")


def _send(f, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    f.write(_LEN.pack(len(data)) + data)
    f.flush()


def _recv(f):
    head = f.read(_LEN.size)
    if len(head) < _LEN.size:
        raise EOFError("the speech helper closed its pipe")
    (n,) = _LEN.unpack(head)
    data = f.read(n)
    if len(data) < n:
        raise EOFError("the speech helper closed its pipe mid-answer")
    return pickle.loads(data)


class SpeechForks:
    """A client of one speech fork server (started on first use, restarted if it dies)."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._lock = threading.Lock()

    def _start(self) -> subprocess.Popen:
        env = dict(os.environ)
        # The checkout's packages first, as in the process that starts the helper.
        env["PYTHONPATH"] = os.pathsep.join(p for p in [*sys.path, env.get("PYTHONPATH", "")] if p)
        return subprocess.Popen([sys.executable, "-m", "facemap.batch.speechfork"], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, env=env)

    def say(self, job):
        """``facemap.batch.make.say(job)`` as a fresh process would make it; its exceptions are raised here."""
        with self._lock:
            for attempt in (1, 2):
                if self._proc is None or self._proc.poll() is not None:
                    self._proc = self._start()
                try:
                    _send(self._proc.stdin, job)
                    ok, value = _recv(self._proc.stdout)
                    break
                except (EOFError, OSError, pickle.UnpicklingError):
                    self.close()
                    if attempt == 2:
                        raise RuntimeError("the speech helper process died") from None
        if not ok:
            raise value
        return value

    def close(self) -> None:
        p, self._proc = self._proc, None
        if p is None:
            return
        for f in (p.stdin, p.stdout):
            try:
                f.close()
            except OSError:
                pass
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _serve() -> None:
    """The helper: initialise, then fork one child per request."""
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # stray prints go to stderr, not into the answers
    inp = sys.stdin.buffer
    from . import make  # noqa: F401  - import everything the children need once, here
    from ..speech import recognition  # noqa: F401
    from ..speech import tts  # noqa: F401  (espeak-ng is loaded fresh for each utterance: nothing to warm)
    while True:
        try:
            job = _recv(inp)
        except EOFError:
            return
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: make the speech from the untouched state, answer, exit
            os.close(r)
            with os.fdopen(w, "wb") as f:
                try:
                    answer = (True, make.say(job))
                except BaseException as e:  # noqa: BLE001 - every failure goes back to the caller
                    answer = (False, e)
                try:
                    _send(f, answer)
                except Exception as e:  # noqa: BLE001 - e.g. an exception that does not pickle
                    _send(f, (False, RuntimeError(f"{type(e).__name__}: {e}")))
            os._exit(0)
        os.close(w)
        with os.fdopen(r, "rb") as f:
            try:
                answer = _recv(f)
            except EOFError:
                answer = (False, RuntimeError("the speech child process died"))
        os.waitpid(pid, 0)
        _send(out, answer)


if __name__ == "__main__":
    _serve()
