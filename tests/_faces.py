"""Test data: the six development faces (read in place from ../shared/faces)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_FACES = ROOT.parent / "shared" / "faces"


def astronaut_bgr() -> np.ndarray:
    import skimage.data

    return cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)


def hopper_bgr() -> np.ndarray:
    import matplotlib.cbook

    return cv2.imread(str(matplotlib.cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)))


def shared_faces():
    """[(name, bgr, ibug68 (68, 2))]; skips with the reason if ../shared/faces is absent."""
    f = SHARED_FACES / "dlib68.json"
    if not f.exists():
        pytest.skip(f"development faces not found at {SHARED_FACES}")
    out = []
    for k, v in json.loads(f.read_text()).items():
        if k == "skimage:astronaut":
            img = astronaut_bgr()
        elif k == "matplotlib:grace_hopper":
            img = hopper_bgr()
        else:
            img = cv2.imread(str(SHARED_FACES / k))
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
