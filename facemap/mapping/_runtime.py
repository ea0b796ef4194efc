"""How a fit runs in the process: OpenCV at one thread, and a heap that keeps its pages.

OpenCV at one thread
    Every OpenCV call of a fit is small (a 128 x 128 and two 192 x 192
    network passes, 200 x 200 remaps and blurs), so OpenCV's thread pool
    costs more in hand-offs than it gains: on the 2-core machine the networks'
    passes took 10-15 % less wall time with one thread (2.7 -> 2.35 ms for
    Face Mesh, idle machine), and less CPU; the fits are bit-identical (OpenCV
    splits its work by rows and channels, not within a sum).  The count is
    process-wide while it lasts, as for OpenBLAS in
    :func:`facemap.mapping._spline_solver.single_threaded_blas`.

A heap that keeps its pages (glibc)
    A fit allocates and frees arrays of 0.2-1.1 MB by the hundred (the
    registration's per-iteration images and band matrices, the networks'
    inputs).  With glibc's default, dynamic thresholds the heap's top is
    handed back to the kernel (trimmed) whenever more than about twice the
    largest array freed so far lies unused there, so the next fit faults
    every page in again: on the loaded 2-core machine that took the
    registration from 11.5 to 16-17 ms and the whole fit from 29 to 36 ms
    (corpus portraits, best of 10).  :func:`keep_heap` fixes the thresholds
    once per process at what glibc's dynamic ones reach by themselves after a
    16 MB block has been freed (blocks below 16 MB from the heap, trimmed
    beyond 32 MB unused), so at most that much freed memory stays mapped.
    Elsewhere (another C library) nothing is changed.
"""

from __future__ import annotations

import contextlib
import ctypes
import sys
import threading

import cv2

_LOCK = threading.Lock()
_DEPTH = 0
_SAVED = [1]

# mallopt parameters (glibc's malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_BELOW = 16 << 20
_TRIM_ABOVE = 32 << 20
_HEAP_SET: list[bool] = []


@contextlib.contextmanager
def single_threaded_cv():
    """Run the block with OpenCV at one thread, then put the previous count back; re-entrant and
    thread-safe (the count is restored when the last of overlapping blocks ends)."""
    global _DEPTH
    with _LOCK:
        if _DEPTH == 0:
            _SAVED[0] = cv2.getNumThreads()
            cv2.setNumThreads(1)
        _DEPTH += 1
    try:
        yield
    finally:
        with _LOCK:
            _DEPTH -= 1
            if _DEPTH == 0:
                cv2.setNumThreads(_SAVED[0])


def keep_heap() -> bool:
    """Fix glibc's heap thresholds as the module's notes say (once per process); whether they are set."""
    with _LOCK:
        if not _HEAP_SET:
            _HEAP_SET.append(_set_heap())
        return _HEAP_SET[0]


def _set_heap() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)  # the C library the interpreter runs on
        # glibc only: its thresholds are what the notes are about
        glibc = hasattr(libc, "gnu_get_libc_version")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    if not glibc:
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_BELOW)) and bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_ABOVE))
