"""MediaPipe's face detector and Face Mesh on OpenCV's DNN module: faces, then 468 landmarks per face.

:mod:`.blazeface` finds faces (BlazeFace short range: boxes and six keypoints, the whole
image and windows over it); :mod:`.facemesh` meshes them (Face Mesh: 468 points, turned
faces searched, the 68 iBUG points derived) and holds the notes on both; :mod:`._nets`
loads the two networks once per process.
"""

from __future__ import annotations

from ..mesh_ibug import N_MESH
from .blazeface import KEYPOINT_NAMES, MIN_EYE_DISTANCE, FaceBox, detect_faces
from .facemesh import MeshResult, check_face_index, detect_mesh, find_faces

__all__ = ["FaceBox", "MeshResult", "detect_faces", "detect_mesh", "find_faces", "check_face_index",
           "KEYPOINT_NAMES", "MIN_EYE_DISTANCE", "N_MESH"]
