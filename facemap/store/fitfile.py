"""The result of fitting the wireframe to a photo, and its JSON file (``fit.json``).

fit.json (version 1)
--------------------
``format``: ``"facemap-fit"``; ``version``: 1; ``width``, ``height``: the photo's
size in pixels (after EXIF rotation); ``nodes``: N x 2 node positions (image
pixels, x right, y down, origin top-left); ``triangles``: M x 3 node indices;
``layers``: name -> triangle indices; ``groups``: name -> node indices;
``ibug68_nodes``: 68 node indices; ``ibug68``: 68 x 2 positions of those nodes;
``features``: name -> [x, y] of the detected eye/brow/mouth centres;
``detector``, ``init``, ``registered``: how the fit was made; ``timings_ms``:
stage -> milliseconds; ``residual_before``, ``residual_after``: registration's
mean squared intensity difference (0-1 scale) before and after; ``notes``: text;
``source`` (optional): ``photo_sha256``, ``key`` and ``face`` (see ``Fit.source``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import FacemapError
from ..types import FEATURE_NAMES, Landmarks, Wireframe

FORMAT = "facemap-fit"
VERSION = 1


class FitFileError(FacemapError, ValueError):
    """A fit.json that cannot be read; the message names the file and the problem."""


@dataclass(frozen=True, eq=False)
class Fit:
    """A wireframe fitted to one photo.

    Attributes
    ----------
    wireframe : Wireframe
        Nodes in the photo's pixels (this is the rest pose for animation).
    width, height : int
        Photo size in pixels.
    landmarks : Landmarks or None
        What the detector found (None when loaded from a file).
    features : ndarray of shape (5, 2)
        Detected eye_l, eye_r, brow_l, brow_r, mouth centres.
    detector, init : str
        Backend and initialisation used (``classic``/``mesh``, ``affine``/``landmarks``).
    registered : bool
        Whether the spline registration refined the nodes.
    timings_ms : mapping of str to float
        Per-stage wall time.
    residual_before, residual_after : float
        Registration data term before and after (NaN when not registered).
    notes : tuple of str
        Remarks of the fit (several faces found, the face upside down or
        turned away, ...).
    source : mapping of str to str
        What the fit was made from: ``photo_sha256`` (the photo file's
        SHA-256), for cached fits ``key`` (see :mod:`facemap.fitcache`), and
        ``face``, the face's number in the photo (``--face N``; absent for
        face 0, the largest).
    """

    wireframe: Wireframe
    width: int
    height: int
    features: np.ndarray
    detector: str = "classic"
    init: str = "affine"
    registered: bool = False
    timings_ms: Mapping[str, float] = field(default_factory=dict)
    residual_before: float = float("nan")
    residual_after: float = float("nan")
    landmarks: Landmarks | None = None
    notes: tuple[str, ...] = ()
    source: Mapping[str, str] = field(default_factory=dict)

    @property
    def nodes(self) -> np.ndarray:
        return self.wireframe.nodes

    @property
    def ibug68(self) -> np.ndarray:
        """Positions (68, 2) of the iBUG landmark nodes."""
        return self.wireframe.ibug_points()

    def to_json(self) -> dict:
        w = self.wireframe
        return {
            "format": FORMAT,
            "version": VERSION,
            "width": int(self.width),
            "height": int(self.height),
            "nodes": np.round(w.nodes.astype(np.float64), 3).tolist(),
            "triangles": w.triangles.tolist(),
            "layers": {k: v.tolist() for k, v in w.layers.items()},
            "groups": {k: v.tolist() for k, v in w.groups.items()},
            "ibug68_nodes": w.ibug68.tolist(),
            "ibug68": np.round(w.ibug_points().astype(np.float64), 3).tolist(),
            "features": {n: [round(float(x), 3) for x in p] for n, p in zip(FEATURE_NAMES, self.features)},
            "detector": self.detector,
            "init": self.init,
            "registered": bool(self.registered),
            "timings_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
            "residual_before": _num(self.residual_before),
            "residual_after": _num(self.residual_after),
            "notes": list(self.notes),
            **({"source": dict(self.source)} if self.source else {}),
        }


def _num(x: float) -> float | None:
    return None if not np.isfinite(x) else round(float(x), 6)


def save_fit(fit: Fit, path: str | os.PathLike) -> Path:
    """Write ``fit`` as JSON atomically (a temporary file renamed into place)."""
    from ..files import write_atomic

    return write_atomic(path, json.dumps(fit.to_json(), separators=(",", ":")))


def load_fit(path: str | os.PathLike) -> Fit:
    """Read a fit.json written by :func:`save_fit`; ``FitFileError`` on anything wrong."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise FitFileError(f"{path}: no such fit file") from None
    except OSError as e:
        raise FitFileError(f"{path}: cannot read the fit file ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise FitFileError(f"{path}: not a JSON fit file (not UTF-8 text: a photo or another binary file?)") from None
    except RecursionError:
        raise FitFileError(f"{path}: not a JSON fit file (nested too deeply)") from None
    except json.JSONDecodeError as e:
        raise FitFileError(f"{path}: not a JSON fit file (line {e.lineno}, column {e.colno}: {e.msg})") from None
    return fit_from_json(d, path)


def fit_from_json(d, path: str | os.PathLike = "fit.json") -> Fit:
    """The Fit in a parsed fit.json ``d`` (``path`` names it in errors); ``FitFileError`` on anything wrong."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise FitFileError(f"{path}: not a facemap fit file (format must be {FORMAT!r})")
    if d.get("version") != VERSION:
        raise FitFileError(f"{path}: unsupported fit file version {d.get('version')!r}")
    try:
        wf = Wireframe(
            nodes=np.asarray(d["nodes"], dtype=np.float32),
            triangles=np.asarray(d["triangles"], dtype=np.int32),
            layers={k: np.asarray(v, dtype=np.int32) for k, v in d["layers"].items()},
            groups={k: np.asarray(v, dtype=np.int32) for k, v in d["groups"].items()},
            ibug68=np.asarray(d["ibug68_nodes"], dtype=np.int32),
        )
        feats = np.asarray([d["features"][n] for n in FEATURE_NAMES], dtype=np.float32)
        width, height = int(d["width"]), int(d["height"])
    except (KeyError, TypeError, ValueError, OverflowError) as e:
        raise FitFileError(f"{path}: malformed fit file ({type(e).__name__}: {e})") from None
    if not (0 < width <= 100_000 and 0 < height <= 100_000):
        raise FitFileError(f"{path}: photo size {width}x{height} is out of range")
    if not np.all(np.isfinite(feats)):
        raise FitFileError(f"{path}: a feature position is not finite")
    try:
        return Fit(
            wireframe=wf,
            width=width,
            height=height,
            features=feats,
            detector=str(d.get("detector", "classic")),
            init=str(d.get("init", "affine")),
            registered=bool(d.get("registered", False)),
            timings_ms=dict(d.get("timings_ms", {})),
            residual_before=float("nan") if d.get("residual_before") is None else float(d["residual_before"]),
            residual_after=float("nan") if d.get("residual_after") is None else float(d["residual_after"]),
            notes=tuple(d.get("notes", ())),
            source={str(k): str(v) for k, v in (d.get("source") or {}).items()},
        )
    except (KeyError, TypeError, ValueError) as e:
        raise FitFileError(f"{path}: malformed fit file ({type(e).__name__}: {e})") from None
