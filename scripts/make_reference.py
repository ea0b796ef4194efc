"""Regenerate the bundled composite reference face in assets/reference/.

Inputs: the two public-domain portraits that ship inside installable
packages (see assets/README): NASA's portrait of Eileen Collins
(``skimage.data.astronaut()``) and the US Navy portrait of Grace Hopper
(matplotlib's ``sample_data/grace_hopper.jpg``), each with its mirror image.
Run: ``python scripts/make_reference.py`` (needs the mesh models:
``python scripts/fetch_models.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def public_domain_faces():
    import matplotlib.cbook
    import skimage.data

    astronaut = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
    hopper = cv2.imread(str(matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)))
    return [astronaut, hopper], ["skimage.data.astronaut", "matplotlib grace_hopper.jpg"]


def main() -> None:
    from facemap.mapping.composite import build_composite, save_composite

    images, names = public_domain_faces()
    comp = build_composite(images, names=names, mirror=True, detector="mesh")
    out = save_composite(comp, ROOT / "assets" / "reference")
    print(f"wrote {out}: composite of {len(comp.sources)} faces")


if __name__ == "__main__":
    main()
