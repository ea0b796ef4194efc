"""Where facemap's downloaded network files are, and whether they are the right ones.

facemap's learned face detector and landmarker (``facemap.mapping.detect_mesh``) and its
iris finder (``facemap.mapping.iris``) run three of Google MediaPipe's TensorFlow Lite
models through OpenCV's DNN module.
The models are not in the repository: ``python scripts/fetch_models.py``
takes them out of the MediaPipe wheel on PyPI (Apache-2.0) and puts them in
:func:`facemap._paths.model_dir` (``$FACEMAP_MODELS``, else
``~/.cache/facemap/models``), together with MediaPipe's licence and a NOTICE.

Every file is pinned by its SHA-256, so a truncated download, a different
MediaPipe release or a tampered file is refused instead of giving subtly
different landmarks.

References
----------
Bazarevsky et al. 2019, "BlazeFace: Sub-millisecond Neural Face Detection on
Mobile GPUs", arXiv:1907.05047.
Kartynnik et al. 2019, "Real-time Facial Surface Geometry from Monocular
Video on Mobile GPUs", arXiv:1907.06724.
Ablavatski et al. 2020, "Real-time Pupil Tracking from Monocular Video for
Digital Puppetry", arXiv:2006.11341.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Mapping

from .._paths import model_dir
from ..errors import FacemapError

__all__ = [
    "MODEL_FILES",
    "MEDIAPIPE_VERSION",
    "WHEEL_MEMBERS",
    "LICENSE_MEMBER",
    "FETCH_COMMAND",
    "ModelsMissing",
    "model_path",
    "sha256_file",
    "missing_models",
]

#: The MediaPipe release the models are taken from.  Changing it changes the
#: files, so the hashes below must be recomputed with it.
MEDIAPIPE_VERSION = "0.10.21"

#: name -> (file name in the model directory, SHA-256 of its bytes)
MODEL_FILES: Mapping[str, tuple[str, str]] = {
    "face_detection_short_range": (
        "face_detection_short_range.tflite",
        "bbff11cebd1eb27a1e004cae0b0e63ec8c551cbf34a4451148b4908b8db3eca8",
    ),
    "face_landmark": (
        "face_landmark.tflite",
        "1055cb9d4a9ca8b8c688902a3a5194311138ba256bcc94e336d8373a5f30c814",
    ),
    "iris_landmark": (
        "iris_landmark.tflite",
        "d1744d2a09c25f501d39eba4faff47e53ecca8852c5ce19bce8eeac39357521f",
    ),
}

#: name -> path of the model inside the MediaPipe wheel.
WHEEL_MEMBERS: Mapping[str, str] = {
    "face_detection_short_range": "mediapipe/modules/face_detection/face_detection_short_range.tflite",
    "face_landmark": "mediapipe/modules/face_landmark/face_landmark.tflite",
    "iris_landmark": "mediapipe/modules/iris_landmark/iris_landmark.tflite",
}

#: The wheel's licence file (Apache-2.0), copied next to the models as LICENSE.
LICENSE_MEMBER = f"mediapipe-{MEDIAPIPE_VERSION}.dist-info/LICENSE"

#: What a user types to get the models (the README's setup step runs the same).
FETCH_COMMAND = "python scripts/fetch_models.py"


class ModelsMissing(FacemapError, RuntimeError):
    """A model file is absent or is not the pinned one; the message says how to fetch it.

    It is a ``RuntimeError`` (the environment, not the caller, is at fault) and
    a ``FacemapError``, so the CLI prints the message and exits non-zero.
    """


# (resolved path, size, mtime_ns) -> True, for files whose hash already
# matched in this process: hashing 1.2 MB on every call would cost ~2 ms, and
# keying on size and mtime still notices a file replaced in between.
_VERIFIED: dict[tuple[str, int, int], bool] = {}


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes, as 64 lowercase hex digits."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _how_to_fetch(directory: Path) -> str:
    return (
        f"Fetch them with `{FETCH_COMMAND}` from the facemap checkout (the README's "
        f"setup step); it downloads the mediapipe=={MEDIAPIPE_VERSION} wheel from PyPI "
        f"with pip and puts the models in {directory} "
        "(set FACEMAP_MODELS, or pass --dest, to use another folder)."
    )


def _check(name: str, directory: Path) -> tuple[Path, str | None]:
    """The model's path and ``None`` if it is usable, else a reason in words."""
    filename, sha = MODEL_FILES[name]
    path = directory / filename
    try:
        st = path.stat()
    except FileNotFoundError:
        return path, f"{path} does not exist"
    except OSError as exc:
        return path, f"{path} cannot be read ({exc.strerror or exc})"
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if _VERIFIED.get(key):
        return path, None
    try:
        got = sha256_file(path)
    except OSError as exc:
        return path, f"{path} cannot be read ({exc.strerror or exc})"
    if got != sha:
        return path, f"{path} is not the expected file (SHA-256 {got[:16]}..., expected {sha[:16]}...)"
    _VERIFIED[key] = True
    return path, None


def model_path(name: str) -> Path:
    """Path of a verified model file.

    Parameters
    ----------
    name : str
        A key of :data:`MODEL_FILES` (``"face_detection_short_range"``,
        ``"face_landmark"`` or ``"iris_landmark"``).

    Returns
    -------
    Path
        The file in :func:`facemap._paths.model_dir`; its SHA-256 matched the
        pinned one (checked once per process per file version).

    Raises
    ------
    ValueError
        `name` is not a known model.
    ModelsMissing
        The file is absent, unreadable or has the wrong hash; the message
        says how to fetch the models.
    """
    if name not in MODEL_FILES:
        raise ValueError(f"unknown model {name!r}; known: {', '.join(MODEL_FILES)}")
    directory = model_dir()
    path, problem = _check(name, directory)
    if problem is not None:
        raise ModelsMissing(f"MediaPipe model {name!r} is missing: {problem}. {_how_to_fetch(directory)}")
    return path


def missing_models(directory: str | os.PathLike | None = None) -> dict[str, str]:
    """Models that are absent or wrong in `directory` (default: the model dir).

    Returns
    -------
    dict
        name -> reason in words; empty when every model is present and verified.
    """
    d = model_dir() if directory is None else Path(directory)
    out = {}
    for name in MODEL_FILES:
        _, problem = _check(name, d)
        if problem is not None:
            out[name] = problem
    return out
