"""Regenerate the README's pictures: docs/sheet-astronaut.png and docs/sheet-expressions.png.

The contact sheet is the bundled face's (``facemap sheet``); the expression
sheet shows three faces: the bundled astronaut, Barack Obama's official
portrait from ``tests/data/`` (public domain) and Grace Hopper (matplotlib's sample image).

Run: ``python scripts/make_docs.py`` after a change to the look.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import matplotlib.cbook  # noqa: E402

from facemap.face import load_photo_and_fit  # noqa: E402
from facemap.files import write_atomic  # noqa: E402
from facemap.sheet import contact_sheet, expression_sheet  # noqa: E402

FACES = ROOT / "tests" / "data"


def _png(rgb) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise SystemExit("cannot encode PNG")
    return buf.tobytes()


def main() -> None:
    astronaut = ROOT / "assets" / "faces" / "astronaut.jpg"
    photo, fit = load_photo_and_fit(astronaut, quiet=True)
    write_atomic(ROOT / "docs" / "sheet-astronaut.png", _png(contact_sheet(photo, fit, size=(800, 820))))
    faces = [load_photo_and_fit(p, quiet=True) for p in (
        astronaut, FACES / "obama.jpg", Path(matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)))]
    write_atomic(ROOT / "docs" / "sheet-expressions.png", _png(expression_sheet(faces)))
    print("wrote docs/sheet-astronaut.png and docs/sheet-expressions.png")


if __name__ == "__main__":
    main()
