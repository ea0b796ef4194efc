"""dlib's HOG face detector and 68-point shape predictor, the benches' reference landmarker.

From the ``bench`` extra: ``pip install 'facemap[bench]'`` (``dlib-bin`` and
``face-recognition-models``, which ships ``shape_predictor_68_face_landmarks.dat``).
"""

from __future__ import annotations

import cv2
import numpy as np


def dlib_models():
    """(detector, shape predictor), or None when dlib or its models are not installed."""
    try:
        import dlib
        import face_recognition_models
    except ImportError:
        return None
    return dlib.get_frontal_face_detector(), dlib.shape_predictor(face_recognition_models.pose_predictor_model_location())


def dlib_landmarks(models, bgr: np.ndarray) -> np.ndarray | None:
    """dlib's 68 points (68, 2) float64, pixels, of the largest face dlib's HOG finds (upsampled once); None if none."""
    det, pred = models
    rgb = np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    faces = det(rgb, 1)
    if len(faces) == 0:
        return None
    face = max(faces, key=lambda r: r.width() * r.height())
    s = pred(rgb, face)
    return np.array([(s.part(i).x, s.part(i).y) for i in range(68)], np.float64)
