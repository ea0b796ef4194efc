"""Test data fetched at set-up: the face corpus (``scripts/fetch_faces.py``), and the one way tests skip for missing data.

A test whose data is absent calls :func:`skip_data_missing`; its reason starts
with :data:`DATA_MISSING`, and ``tests/conftest.py`` turns such a skip into a
failure when ``CI=true`` (CI has run ``scripts/setup.sh``, so missing data
there is a broken set-up, not a machine without it).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from facemap._paths import corpus_dir  # noqa: E402

#: The start of every skip reason that means "this test's data is not on this machine".
DATA_MISSING = "test data missing: "

MANIFEST = ROOT / "scripts" / "faces.sha256"
VIDEO = "franck.mp4"
_FETCH = "run scripts/fetch_faces.py (scripts/setup.sh does)"


def skip_data_missing(what: str) -> None:
    """Skip the calling test because its data is absent; `what` says which and how to get it.

    Under ``CI=true`` the suite's conftest reports this as a failure instead.
    """
    pytest.skip(DATA_MISSING + what)


def corpus_names() -> list[str]:
    """Every file name the pinned manifest (``scripts/faces.sha256``) lists, in its (sorted) order."""
    return [line.split("  ", 1)[1] for line in MANIFEST.read_text().splitlines() if line.strip()]


def _require(names: list[str]) -> Path:
    root = corpus_dir()
    missing = [n for n in names if not (root / n).is_file()]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        skip_data_missing(f"face corpus incomplete in {root} ({missing[0]}{more} absent); {_FETCH}")
    return root


def corpus_stills() -> list[Path]:
    """The corpus's stills (40: ``*.jpg`` and ``average.png``), sorted by name; ``franck.mp4`` excluded.

    Skips as missing test data when any of them is absent (names only are
    checked here; ``scripts/fetch_faces.py --check`` verifies the hashes).
    """
    names = [n for n in corpus_names() if n != VIDEO]
    root = _require(names)
    return [root / n for n in names]


def corpus_video() -> Path:
    """``franck.mp4``: 200 s of one person talking, 360 x 288 at 24 frames/s (H.264, no sound); skips when absent."""
    return _require([VIDEO]) / VIDEO


def corpus_still(name: str):
    """The corpus still called ``name`` as a BGR image; skips as missing test data when it is absent."""
    import cv2

    p = corpus_dir() / name
    img = cv2.imread(str(p)) if p.is_file() else None
    if img is None:
        skip_data_missing(f"corpus still {p} not found; {_FETCH}")
    return img


def require_models() -> None:
    """Skip as missing test data unless BlazeFace and Face Mesh are fetched (scripts/fetch_models.py)."""
    from facemap.mapping.models import ModelsMissing, model_path

    try:
        model_path("face_detection_short_range")
        model_path("face_landmark")
    except ModelsMissing as e:
        skip_data_missing(str(e))
