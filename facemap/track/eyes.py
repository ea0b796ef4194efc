"""The eyes beyond the lids' landmarks: a look-down told from a blink, and the tracker's gaze on a rendered face.

A look-down narrows the eye as a half blink does (the upper lid follows
the iris down), so the eye aspect ratio alone takes it for one.  What
differs is the iris: in a look-down it still shows between the lids, in a
blink it is covered.  :func:`iris_shown` compares the dark area the
tracker measures in each eye (``TrackedFrame.iris``,
:func:`facemap.track.tracker.iris_visible`) with the neutral's; the
retargeting then takes a narrowing through which the iris shows for the lid
following the gaze (no blink) and measures the gaze through it.

:func:`gaze_scale` measures, on the target's own renders, how far the
tracker sees the rig's irises move (the iris model sees a rendered iris
move about a third of what it does), so the retargeted gaze is scaled back.
"""

from __future__ import annotations

import numpy as np

__all__ = ["IRIS_SHOWN", "gaze_scale", "iris_shown"]

#: The dark area showing in the less open eye over the neutral's: at or below the first the iris is
#: covered (a blink), at or above the second it shows (a look-down), a linear ramp between.
#: Rendered franck_02159 (tracked): blinks 1.0 and 0.8 give 0.17-0.48, a look-down with the lids half
#: down 0.55-0.76, the eyes straight ahead 0.9-1.
IRIS_SHOWN = (0.4, 0.6)


def iris_shown(iris: np.ndarray | None, neutral_iris: np.ndarray | None) -> float | None:
    """How far the iris shows in the less open eye: 0 covered (a blink), 1 showing; None if not measured.

    Parameters
    ----------
    iris, neutral_iris : ndarray of shape (2,) or None
        The dark area showing in each eye (image-left, image-right) this
        frame and at the neutral, squared eye widths.

    Returns
    -------
    float in [0, 1], or None
        None when either is missing or the neutral shows no dark area (an
        eye too small to measure).

    Examples
    --------
    >>> iris_shown(np.array([0.05, 0.09]), np.array([0.1, 0.1]))
    0.5
    >>> iris_shown(None, np.array([0.1, 0.1])) is None
    True
    """
    if iris is None or neutral_iris is None:
        return None
    n = np.asarray(neutral_iris, dtype=np.float64)
    if n.shape != (2,) or not np.all(n > 0):
        return None
    vis = float(np.min(np.asarray(iris, dtype=np.float64) / n))
    lo, hi = IRIS_SHOWN
    return float(np.clip((vis - lo) / (hi - lo), 0.0, 1.0))


def gaze_scale(rig, render, tracker, rest_nodes: np.ndarray, retargeter, amount: float = 0.8) -> np.ndarray | None:
    """The tracker's gaze of the target's renders at ``gaze_x`` and ``gaze_y`` = ``amount``, per unit.

    Parameters
    ----------
    rig : facemap.rig.Rig
    render : callable
        ``render(nodes (N, 2)) -> (H, W, 3) uint8 BGR`` (as for ``calibrate``).
    tracker : facemap.track.Tracker
    rest_nodes : ndarray of shape (N, 2)
        The rig at rest.
    retargeter : callable
        ``retargeter(rig, neutral (68, 2), neutral_gaze=(2, 2))`` returns a
        ``facemap.track.Retargeter`` (passed in: that module calls this one).
    amount : float
        The gaze posed, in (0, 1].

    Returns
    -------
    ndarray of shape (2,) or None
        (along, across): the retargeted gaze (before its dead zone) over the
        gaze posed, clipped to [0.1, 2]; None if a render shows no face.
    """
    from ..rig.control import CONTROL_NAMES, N_CONTROLS

    tracker.reset()
    t0 = tracker.step(render(rest_nodes))
    if t0 is None:
        return None
    rt = retargeter(rig, t0.ibug68, neutral_gaze=t0.gaze)
    batch = np.zeros((2, N_CONTROLS), np.float32)
    batch[0, CONTROL_NAMES.index("gaze_x")] = batch[1, CONTROL_NAMES.index("gaze_y")] = amount
    got = []
    for j, p in enumerate(rig.pose_many(batch)):
        tracker.reset()
        t = tracker.step(render(p))
        if t is None:
            return None
        off = (t.gaze - t0.gaze) * rt._eye_w[:, None]  # face units, as Retargeter.solve measures it
        got.append(float(off.mean(0)[j] / rt._gaze_travel[j]) / amount)
    return np.clip(np.array(got), 0.1, 2.0)
