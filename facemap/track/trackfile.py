"""Control tracks as JSON: one performance, replayable on any face.

The format (``"format": "facemap-controls"``, version 2)::

    {
      "format": "facemap-controls",
      "version": 2,
      "fps": 24.0,                       # frames per second, 1-120
      "controls": ["jaw_open", ...],     # column names, a subset of facemap.controls.CONTROL_NAMES
      "detail_points": [0, 1, ...],      # optional: the iBUG landmarks of the shape detail
      "frames": [[0.0, ...], ...],       # one row per frame, one value per column, within the control's range
      "detail": [[0.0012, ...], ...]     # optional, with detail_points: one row per frame, x0, y0, x1, y1, ...
    }

Frame ``i`` is shown at ``i / fps`` seconds.  Controls not listed are at
rest; listed ones must be known and their values finite and within their
ranges (``facemap.controls.CONTROLS``).  The shape detail
(:mod:`facemap.rig.detail`) is what the controls leave of a tracked driver's
landmarks, in face units (eye distances along the eye line and towards the
chin), each within ``DETAIL_MAX``; its points must be
``facemap.rig.detail.DETAIL_POINTS``.  Version 1 files (no detail) are read
too.  Values are written with 4 decimals.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..rig.control import CONTROL_NAMES, CONTROLS, N_CONTROLS
from ..rig.detail import DETAIL_MAX, DETAIL_POINTS
from ..errors import FacemapError

__all__ = ["ControlFrames", "TrackFileError", "format_track", "parse_track", "read_track", "write_track"]

FORMAT = "facemap-controls"
VERSION = 2
_READS = (1, 2)


class TrackFileError(FacemapError):
    """A control track file is missing, not JSON, or not a valid track."""


@dataclass(frozen=True, eq=False)
class ControlFrames:
    """A control vector per video frame.

    Attributes
    ----------
    fps : float
        Frames per second, 1-120.
    values : ndarray of shape (F, C), float32
        Controls per frame, ``CONTROL_NAMES`` order, F >= 1.
    detail : ndarray of shape (F, K, 2), float32, optional
        Each frame's shape detail: offsets of ``facemap.rig.detail.DETAIL_POINTS``
        beyond the controls, face units, within ``DETAIL_MAX``
        (``Rig.pose_many(..., detail=)``); None: the controls alone.
    """

    fps: float
    values: np.ndarray
    detail: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.fps, (int, float)) and 1 <= self.fps <= 120):
            raise ValueError(f"fps must be 1-120, got {self.fps!r}")
        v = np.asarray(self.values, dtype=np.float32)
        if v.ndim != 2 or v.shape[1] != N_CONTROLS or len(v) < 1:
            raise ValueError(f"values must have shape (F, {N_CONTROLS}) with F >= 1, got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("values contain NaN or infinite numbers")
        v.setflags(write=False)
        object.__setattr__(self, "values", v)
        if self.detail is not None:
            d = np.asarray(self.detail, dtype=np.float32)
            if d.shape != (len(v), len(DETAIL_POINTS), 2):
                raise ValueError(f"detail must have shape ({len(v)}, {len(DETAIL_POINTS)}, 2), got {d.shape}")
            if not np.all(np.isfinite(d)) or np.abs(d).max() > DETAIL_MAX + 1e-4:
                raise ValueError(f"detail must be finite offsets within {DETAIL_MAX} face units")
            d.setflags(write=False)
            object.__setattr__(self, "detail", d)
        object.__setattr__(self, "fps", float(self.fps))

    def __len__(self) -> int:
        return len(self.values)

    @property
    def duration_ms(self) -> float:
        """``F * 1000 / fps``, milliseconds."""
        return len(self.values) * 1000.0 / self.fps

    def control_track(self):
        """As a ``facemap.speech.ControlTrack`` whose sample ``i`` is at ``round(i * 1000 / fps)`` ms.

        ``facemap.video.render_video`` samples frame ``i`` at exactly that
        time, so frame ``i`` of the video shows row ``i``.
        """
        from ..speech.track import ControlTrack

        t = np.round(np.arange(len(self.values)) * (1000.0 / self.fps)).astype(np.int64)
        return ControlTrack(times=t, values=self.values)


def format_track(track: ControlFrames) -> str:
    """The JSON text of a track (see the module's notes)."""
    rows = [[round(float(x), 4) for x in row] for row in track.values]
    body = {"format": FORMAT, "version": VERSION, "fps": track.fps, "controls": list(CONTROL_NAMES)}
    if track.detail is not None:
        body["detail_points"] = list(DETAIL_POINTS)
    head = json.dumps(body)[:-1]
    text = head + ', "frames": [\n' + ",\n".join(json.dumps(r) for r in rows) + "\n]"
    if track.detail is not None:
        det = [[round(float(x), 4) for x in row.ravel()] for row in track.detail]
        text += ', "detail": [\n' + ",\n".join(json.dumps(r) for r in det) + "\n]"
    return text + "}\n"


def write_track(path: str | os.PathLike, track: ControlFrames) -> Path:
    """Write a track file atomically (nothing is left half-written)."""
    from ..files import write_atomic

    return write_atomic(path, format_track(track))


def parse_track(text: str, name: str = "track") -> ControlFrames:
    """A track from its JSON text.

    Raises
    ------
    TrackFileError
        Not JSON, another format or version, bad fps, unknown control,
        rows of the wrong length, or values non-finite or out of range.
    """
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise TrackFileError(f"{name}: not a JSON control track ({e.msg} at line {e.lineno})") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise TrackFileError(f"{name}: not a control track (\"format\" must be \"{FORMAT}\")")
    if d.get("version") not in _READS:
        raise TrackFileError(f"{name}: control track version {d.get('version')!r} is not supported "
                             f"(only {', '.join(map(str, _READS))})")
    fps = d.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (1 <= fps <= 120):
        raise TrackFileError(f"{name}: \"fps\" must be a number 1-120, got {fps!r}")
    names = d.get("controls")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise TrackFileError(f"{name}: \"controls\" must be a list of control names")
    unknown = [n for n in names if n not in CONTROLS]
    if unknown:
        raise TrackFileError(f"{name}: unknown control {unknown[0]!r}; known: {', '.join(CONTROL_NAMES)}")
    if len(set(names)) != len(names):
        raise TrackFileError(f"{name}: a control is listed twice in \"controls\"")
    frames = d.get("frames")
    if not isinstance(frames, list) or not frames:
        raise TrackFileError(f"{name}: \"frames\" must be a non-empty list of rows")
    out = np.tile(np.array([CONTROLS[n][0] for n in CONTROL_NAMES], np.float32), (len(frames), 1))
    cols = [CONTROL_NAMES.index(n) for n in names]
    for i, row in enumerate(frames):
        if (not isinstance(row, list) or len(row) != len(names)
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in row)):
            raise TrackFileError(f"{name}: frame {i} must be a list of {len(names)} numbers")
        for j, (n, x) in enumerate(zip(names, row)):
            lo, hi = CONTROLS[n][1], CONTROLS[n][2]
            if not math.isfinite(x) or not (lo - 1e-4 <= x <= hi + 1e-4):
                raise TrackFileError(f"{name}: frame {i}: {n} = {x} is outside its range {lo:g} to {hi:g}")
            out[i, cols[j]] = min(max(x, lo), hi)
    return ControlFrames(fps=float(fps), values=out, detail=_parse_detail(d, len(frames), name))


def _parse_detail(d: dict, n: int, name: str) -> np.ndarray | None:
    """The ``detail`` rows (n, K, 2) of a parsed track, or None; ``TrackFileError`` if malformed."""
    if "detail" not in d and "detail_points" not in d:
        return None
    if d.get("version") == 1:
        raise TrackFileError(f"{name}: a version 1 control track has no \"detail\"")
    if d.get("detail_points") != list(DETAIL_POINTS):
        raise TrackFileError(f"{name}: \"detail_points\" must be the iBUG points "
                             f"{', '.join(map(str, DETAIL_POINTS))}, with \"detail\"")
    rows = d.get("detail")
    k = 2 * len(DETAIL_POINTS)
    if not isinstance(rows, list) or len(rows) != n:
        raise TrackFileError(f"{name}: \"detail\" must be a list of {n} rows, one per frame")
    out = np.zeros((n, k), np.float32)
    for i, row in enumerate(rows):
        if (not isinstance(row, list) or len(row) != k
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in row)):
            raise TrackFileError(f"{name}: detail row {i} must be a list of {k} numbers")
        if not all(math.isfinite(x) and abs(x) <= DETAIL_MAX + 1e-4 for x in row):
            raise TrackFileError(f"{name}: detail row {i} has an offset that is not a number within "
                                 f"{DETAIL_MAX} face units")
        out[i] = row
    return np.clip(out, -DETAIL_MAX, DETAIL_MAX).reshape(n, len(DETAIL_POINTS), 2)


def read_track(path: str | os.PathLike) -> ControlFrames:
    """Read a track file (``TrackFileError`` if it is missing, unreadable or invalid)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TrackFileError(f"{path}: no such control track") from None
    except (OSError, UnicodeDecodeError) as e:
        raise TrackFileError(f"{path}: cannot read the control track ({e})") from None
    return parse_track(text, str(path))
