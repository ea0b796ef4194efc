"""The two TFLite networks (BlazeFace short range, Face Mesh), loaded once per process."""

from __future__ import annotations

import threading

import cv2
import numpy as np

from ..models import model_path


# ---------------------------------------------------------------------------
# networks, loaded once per process

_NETS: dict[str, cv2.dnn.Net] = {}
# cv2.dnn.Net objects are not safe to share between threads mid-forward; one
# lock per net keeps concurrent callers correct (the nets take a few ms).
_LOCK = threading.Lock()
_NET_LOCKS = {"face_detection_short_range": threading.Lock(), "face_landmark": threading.Lock()}


def _net(name: str) -> cv2.dnn.Net:
    with _LOCK:
        net = _NETS.get(name)
        if net is None:
            path = model_path(name)  # raises ModelsMissing with the how-to-fetch message
            net = cv2.dnn.readNetFromTFLite(str(path))
            _NETS[name] = net
        return net


def _run(name: str, blob: np.ndarray) -> list[np.ndarray]:
    net = _net(name)
    with _NET_LOCKS[name]:
        net.setInput(blob)
        outs = net.forward(net.getUnconnectedOutLayersNames())
        return [np.array(o, dtype=np.float32, copy=True) for o in outs]
