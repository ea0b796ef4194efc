"""How the speaking mouth looks, in numbers, on the six development faces (``tests/data``).

For each face (fitted with the default fit, rendered at the photo's size):

* ``teeth@J``: mean change (0-255) of the upper-teeth area (upper half of the
  photo's inner-lip opening, iBUG 60-67) between ``jaw_open=0`` and
  ``jaw_open=J`` for J = 0.1, 0.3, 0.6.  The upper teeth are fixed to the
  skull, so on a face whose photo shows them this should stay small (target
  at most 12/255).  Only meaningful where the photo's mouth is open
  (``open`` column: rest inner-lip area in squared eye distances).
* ``dark@J``: share of the mouth box (outer lips + 0.1 eye distances) darker
  than 0.6x the photo at ``lip_close=1, jaw_open=J`` (J = 0, 0.3, 0.6, 1):
  cavity leaking through closed lips (target 0).
* ``cavity_px``: most pixels of the mouth interior visible at ``lip_close=1``
  over those jaw values, from two renders with flat interior probes (exact;
  target 0).  ``dark`` also counts lip and skin pixels that moved to where
  the photo was brighter, so on a photo with its mouth open it is not a leak.
* ``cont``: mean change of the mouth box between rest and ``jaw_open=0.001``
  (target at most 0.05/255: no layer switches on abruptly) and ``cont4`` at
  ``jaw_open=0.004``: a continuous frame changes about 4x as much at 4x the
  motion (sub-pixel resampling of the moving skin); a layer that switched on
  would show as a jump already at 0.001.
* ``area``/``aniso``: worst skin-triangle area ratio (min and max) and
  anisotropy at ``jaw_open=1`` with the lips' other controls at their corners.

Ends with one JSON line of the per-face figures and their worst cases.
Run: ``python bench/look.py [--faces DIR]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from facemap import quality as Q  # noqa: E402
from facemap.rig.control import controls  # noqa: E402
from facemap.mapping.fitting import fit  # noqa: E402
from facemap.rig import Rig  # noqa: E402
from facemap.wireframe import retile_surround  # noqa: E402
from render.offscreen import OffscreenRenderer  # noqa: E402

JAW_TEETH = (0.1, 0.3, 0.6)
JAW_DARK = (0.0, 0.3, 0.6, 1.0)


def load_faces(folder: Path):
    import matplotlib.cbook
    import skimage.data

    data = json.loads((folder / "dlib68.json").read_text())
    for key in data:
        if key == "skimage:astronaut":
            img = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
        elif key == "matplotlib:grace_hopper":
            img = cv2.imread(str(matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)))
        else:
            img = cv2.imread(str(folder / key))
        yield key.split(":")[-1].removesuffix(".jpg"), img


def measure(photo: np.ndarray) -> dict:
    f = fit(photo)
    h, w = photo.shape[:2]
    wf = retile_surround(f.wireframe, w, h)
    rig = Rig(wf)
    shape = (h, w)
    teeth = Q.upper_teeth_mask(wf, shape)
    box = Q.mouth_box_mask(wf, shape)
    rgb = cv2.cvtColor(photo, cv2.COLOR_BGR2RGB)
    out: dict = {"open": round(Q.mouth_opening(wf), 4)}
    with OffscreenRenderer(photo, wf) as r:
        rest = r.render(rig.pose(controls())).copy()
        for j in JAW_TEETH:
            img = r.render(rig.pose(controls(jaw_open=j)))
            out[f"teeth@{j}"] = round(Q.mean_abs_diff(rest, img, teeth), 2)
        leak = 0
        for j in JAW_DARK:
            pose = rig.pose(controls(jaw_open=j, lip_close=1.0))
            img = r.render(pose)
            out[f"dark@{j}"] = round(Q.dark_fraction(img, rgb, box), 5)
            leak = max(leak, int(Q.interior_pixels(r, pose).sum()))
        out["cavity_px"] = leak
        img = r.render(rig.pose(controls(jaw_open=0.001)))
        out["cont"] = round(Q.mean_abs_diff(rest, img, box), 4)
        img = r.render(rig.pose(controls(jaw_open=0.004)))
        out["cont4"] = round(Q.mean_abs_diff(rest, img, box), 4)
    skin = np.vstack([wf.layer("skin"), wf.layer("surround")])
    worst_lo, worst_hi, worst_an = np.inf, 0.0, 0.0
    for lld in (0.0, 1.0):
        for lc in (0.0, 1.0):
            for ulr in (0.0, 1.0):
                p = rig.pose(controls(jaw_open=1.0, lower_lip_drop=lld, lip_close=lc, upper_lip_raise=ulr))
                area, an = Q.stretch(rig.rest, p, skin)
                worst_lo, worst_hi, worst_an = min(worst_lo, area.min()), max(worst_hi, area.max()), max(worst_an, an.max())
    out["area_min"], out["area_max"], out["aniso"] = round(float(worst_lo), 3), round(float(worst_hi), 3), round(float(worst_an), 2)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=Path, default=ROOT / "tests" / "data")
    args = ap.parse_args()
    rows = {name: measure(img) for name, img in load_faces(args.faces)}
    cols = ["open"] + [f"teeth@{j}" for j in JAW_TEETH] + [f"dark@{j}" for j in JAW_DARK] + ["cavity_px", "cont", "cont4", "area_min",
                                                                                             "area_max", "aniso"]
    print(f"{'face':<14}" + "".join(f"{c:>11}" for c in cols))
    for name, r in rows.items():
        print(f"{name:<14}" + "".join(f"{r[c]:>11}" for c in cols))
    open_faces = [r for r in rows.values() if r["open"] >= 0.02]
    worst = {
        "teeth_max_open_faces": max((max(r[f"teeth@{j}"] for j in JAW_TEETH) for r in open_faces), default=None),
        "dark_max": max(max(r[f"dark@{j}"] for j in JAW_DARK) for r in rows.values()),
        "cavity_px_max": max(r["cavity_px"] for r in rows.values()),
        "cont_max": max(r["cont"] for r in rows.values()),
        "area_min": min(r["area_min"] for r in rows.values()),
        "area_max": max(r["area_max"] for r in rows.values()),
        "aniso_max": max(r["aniso"] for r in rows.values()),
    }
    print(json.dumps({"faces": rows, "worst": worst}))


if __name__ == "__main__":
    main()
