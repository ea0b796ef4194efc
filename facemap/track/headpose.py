"""The driver's head pose relative to its neutral frame: shift and roll in the image, turn and nod in depth.

* **Shift and roll.**  A least-squares similarity (Umeyama 1991) of the
  driver's stable iBUG points (eye corners, nose bridge and base) maps the
  neutral frame's landmarks onto this frame's: its rotation is the roll, the
  motion of the neutral's eye midpoint (in the neutral's face units) the shift.
* **Turn and nod.**  Face Mesh gives every vertex a depth (``z``, pixels,
  smaller nearer the camera).  A rigid 3D fit (Kabsch / Umeyama with scale) of
  the stable vertices (forehead, nose bridge and tip, eye corners, cheeks;
  not the jaw or the mouth) between the neutral and this frame gives the
  head's rotation; where the neutral's forward direction (towards the camera)
  goes under it gives the yaw (towards the image's right, +) and the pitch
  (down, +), in degrees, as the rig's ``head_yaw`` and ``head_pitch`` count them.

All five go through the inverse of the rig's own response (:func:`head_response`,
measured by posing the head controls on the target and measuring the poses
as the driver is measured), a bounded 5 x 5 solve: the rig's turn shifts
the eye midpoint a little, and the shift controls take that back.

References
----------
S. Umeyama, "Least-squares estimation of transformation parameters between
two point patterns", IEEE PAMI 13(4), 1991.
W. Kabsch, "A solution for the best rotation to relate two sets of vectors",
Acta Crystallographica A32, 1976.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HEAD_CONTROLS", "STABLE", "STABLE_MESH", "head_response", "rotation_3d", "similarity", "turn_angles"]

#: The controls the head pose drives, in the order of :func:`head_response`'s rows and columns.
HEAD_CONTROLS: tuple[str, ...] = ("head_dx", "head_dy", "head_roll", "head_yaw", "head_pitch")
#: iBUG points of the head similarity: nose bridge and base, eye corners.
STABLE = np.array([27, 28, 29, 30, 31, 33, 35, 36, 39, 42, 45])
#: Face Mesh vertices of the rigid 3D fit: the forehead and the midline down to the nose tip, the
#: eye corners, the cheekbones; nothing the jaw, the lips or the brows move.
STABLE_MESH = np.array([10, 151, 9, 8, 168, 6, 197, 195, 5, 4, 1, 33, 133, 362, 263, 50, 280, 117, 346,
                        123, 352, 67, 297, 109, 338, 108, 337, 69, 299])


def similarity(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares similarity ``dst ~ s R src + t`` (Umeyama 1991).

    Parameters
    ----------
    src, dst : ndarray of shape (K, D)
        D = 2 or 3.

    Returns
    -------
    s : float
    R : ndarray of shape (D, D)
        A rotation (no reflection).
    t : ndarray of shape (D,)

    References
    ----------
    Umeyama, IEEE PAMI 13(4), 1991.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    cov = b.T @ a / len(src)
    u, sv, vt = np.linalg.svd(cov)
    S = np.eye(src.shape[1])
    S[-1, -1] = np.sign(np.linalg.det(u @ vt)) or 1.0
    R = u @ S @ vt
    var = (a ** 2).sum() / len(src)
    s = float((sv * np.diag(S)).sum() / max(var, 1e-12))
    return s, R, md - s * R @ ms


def rotation_3d(neutral: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """The head's rotation (3, 3) from the neutral's stable mesh vertices to this frame's.

    Parameters
    ----------
    neutral, frame : ndarray of shape (K, 3)
        ``STABLE_MESH`` vertices (x, y, z) in pixels, x right, y down, z away
        from the camera.
    """
    return similarity(neutral, frame)[1]


def turn_angles(R: np.ndarray) -> tuple[float, float]:
    """(yaw, pitch) in degrees of a head rotation ``R`` (3, 3), image axes (x right, y down, z away).

    The neutral face looks along -z (at the camera); ``R`` turns that
    direction to ``f``: the yaw is its turn towards +x (the image's right),
    the pitch towards +y (down), each against the remaining -z.
    """
    f = np.asarray(R, dtype=np.float64) @ np.array([0.0, 0.0, -1.0])
    return float(np.degrees(np.arctan2(f[0], -f[2]))), float(np.degrees(np.arctan2(f[1], -f[2])))


def head_response(rig, ibug: np.ndarray, frame) -> np.ndarray:
    """5 x 5: (eye-mid shift u, v in face units, roll, yaw, pitch in degrees) per unit of ``HEAD_CONTROLS``.

    Each control is posed alone at a small step on the target; the shift and
    roll are measured as the driver's are (the similarity of the stable
    points, :data:`STABLE`), the yaw and the pitch are the rig's own turn
    (``turn_limit`` times the control: the rig turns by what it is told).

    Parameters
    ----------
    rig : facemap.rig.Rig
    ibug : ndarray of shape (68,), int
        The rig's iBUG node indices.
    frame : facemap.rig.FaceFrame
        The target's rest face frame.
    """
    from ..rig.control import CONTROL_NAMES, N_CONTROLS

    steps = {"head_dx": 0.1, "head_dy": 0.1, "head_roll": 5.0, "head_yaw": 5.0, "head_pitch": 5.0}
    batch = np.zeros((len(HEAD_CONTROLS) + 1, N_CONTROLS), np.float32)
    for j, n in enumerate(HEAD_CONTROLS):
        batch[j + 1, CONTROL_NAMES.index(n)] = steps[n]
    f = [frame.to_face(p[ibug]) for p in rig.pose_many(batch)]
    origin = 0.5 * (f[0][36] + f[0][45])
    m = np.zeros((5, 5))
    for j, n in enumerate(HEAD_CONTROLS):
        s, R, t = similarity(f[0][STABLE], f[j + 1][STABLE])
        m[:2, j] = (s * R @ origin + t - origin) / steps[n]
        m[2, j] = np.degrees(np.arctan2(R[1, 0], R[0, 0])) / steps[n]
    m[3, 3] = m[4, 4] = getattr(rig, "turn_limit", 1.0)
    return m
