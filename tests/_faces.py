"""Test data: the six development faces (four photos and their dlib landmarks in tests/data)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from _corpus import skip_data_missing

ROOT = Path(__file__).resolve().parents[1]
FACES = ROOT / "tests" / "data"


def astronaut_bgr() -> np.ndarray:
    import skimage.data

    return cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)


def hopper_bgr() -> np.ndarray:
    import matplotlib.cbook

    return cv2.imread(str(matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)))


def shared_faces():
    """[(name, bgr, ibug68 (68, 2))] of the six faces (``tests/data/dlib68.json``).

    Skips as missing test data (a failure under ``CI=true``) if tests/data is absent.
    """
    f = FACES / "dlib68.json"
    if not f.exists():
        skip_data_missing(f"development faces not found at {FACES}")
    out = []
    for k, v in json.loads(f.read_text()).items():
        if k == "skimage:astronaut":
            img = astronaut_bgr()
        elif k == "matplotlib:grace_hopper":
            img = hopper_bgr()
        else:
            img = cv2.imread(str(FACES / k))
        out.append((k, img, np.asarray(v["ibug68"], dtype=np.float64)))
    return out


def fitted_shared_faces():
    """{name: (photo BGR, wireframe, Rig)} for the six faces, fitted with the default fit.

    Names drop the key's prefix and extension (``obama``, ``astronaut``, ...).
    """
    from facemap.mapping.fitting import fit
    from facemap.rig import Rig
    from facemap.wireframe import retile_surround

    out = {}
    for name, img, _ in shared_faces():
        wf = retile_surround(fit(img).wireframe, img.shape[1], img.shape[0])
        out[name.split(":")[-1].removesuffix(".jpg")] = (img, wf, Rig(wf))
    return out
